#!/usr/bin/env bash
# Issue 24 on one GPU, in two back-to-back calls on a warm machine (each writes to $OUT as it goes):
#   STAGE=start   the FPV camera's cost per env step (off vs on, 4,096 and 16,384 envs), then three
#                 default race_circle_camera runs (seeds 0-2) started side by side in their own
#                 process sessions, so they outlive the call; it watches them for WATCH_S seconds
#                 (or until the epoch second DEADLINE).
#   STAGE=collect waits for the runs (at most WAIT_S seconds, then stops them with SIGINT),
#                 evaluates each seed's last checkpoint deterministically (24 s from the start pose; 100 random-start and 100 perturbed
#                 start-pose episodes) and packs logs, summaries and evaluations into $OUT/seeds.tgz.
# A run still going after TRAIN_S seconds is stopped with SIGINT, which saves its checkpoint.
#   OUT=/tmp/out STAGE=start bash bench/gpu_camera_seeds.sh
set -uo pipefail
out=${OUT:-/tmp/out}
runs=${RUNS:-/tmp/gpu_seeds}
mkdir -p "$out" "$runs"
export PYTHONUNBUFFERED=1
progress() {  # the last PPO iteration line of each run
  for s in 0 1 2; do
    printf 'seed %s: %s\n' "$s" "$(grep -a '^it ' "$runs/train_$s.log" 2>/dev/null | tail -1)"
    tail -3 "$runs/train_$s.log" 2>/dev/null
  done
}
running() { pgrep -f "train.py --task race_circle_camera" > /dev/null; }

case ${STAGE:-start} in
start)
  nvidia-smi --query-gpu=name,memory.total --format=csv,noheader > "$out/gpu.txt"
  timeout "${COST_S:-240}" python bench/options_cost.py --task race_circle_camera --device cuda --num-envs 4096 16384 \
    --set camera.enabled=false --variant camera=camera.enabled=true --iters 50 --repeats 7 \
    --json "$out/cost.jsonl" > "$out/cost.txt" 2>&1
  date -u +%s > "$runs/t0"
  for s in 0 1 2; do
    setsid nohup timeout -s INT "${TRAIN_S:-800}" python train.py --task race_circle_camera --device cuda \
      --seed "$s" --log-dir "$runs/seed$s" > "$runs/train_$s.log" 2>&1 < /dev/null &
  done
  end=${DEADLINE:-$(( $(date -u +%s) + ${WATCH_S:-300} ))}
  while running && (( $(date -u +%s) < end )); do sleep 15; progress > "$out/progress.txt"; done
  progress > "$out/progress.txt"
  cat "$out/cost.txt" "$out/progress.txt"
  ;;
collect)
  end=$(( $(date -u +%s) + ${WAIT_S:-420} ))
  while running && (( $(date -u +%s) < end )); do sleep 10; progress > "$out/progress.txt"; done
  pkill -INT -f "train.py --task race_circle_camera"  # runs still going save their checkpoint and stop
  while running; do sleep 2; done
  echo "trainings ended $(( $(date -u +%s) - $(cat "$runs/t0") )) s after their start" > "$out/progress.txt"
  progress >> "$out/progress.txt"
  for s in 0 1 2; do
    ckpt=$(ls -t "$runs"/seed$s/race_circle_camera/*/model_*.pt 2>/dev/null | head -1)
    [[ -n "$ckpt" ]] || continue
    echo "seed $s: $ckpt" >> "$out/progress.txt"
    python play.py --checkpoint "$ckpt" --device cuda --steps 1200 > "$runs/play_$s.txt" 2>&1
    for start in random pose; do
      python play.py --checkpoint "$ckpt" --device cuda --steps 1200 --num-envs 100 --episodes 100 \
        --start "$start" --json "$runs/eval_${start}_$s.json" > "$runs/eval_${start}_$s.txt" 2>&1
    done
  done
  (cd "$runs" && tar czf "$out/seeds.tgz" --exclude='*.pt' . && tar czf "$out/last_checkpoints.tgz" \
    $(for s in 0 1 2; do ls -t seed$s/race_circle_camera/*/model_*.pt 2>/dev/null | head -1; done))
  cat "$out/progress.txt"; tail -n 4 "$runs"/play_*.txt "$runs"/eval_*.txt
  ;;
esac
