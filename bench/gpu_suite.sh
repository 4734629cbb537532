#!/usr/bin/env bash
# The GPU measurements of a session, in few calls (the device machine is scarce). Results go to
# $OUT as they come.
#   bash bench/gpu_suite.sh throughput   # env vs raw mujoco-warp vs fused kernel, 1k-1M envs; iteration profiles
#   bash bench/gpu_suite.sh hover        # time to threshold, 3 seeds one at a time, per setting; torchrun x1
#   bash bench/gpu_suite.sh race         # the same for race_circle
#   TASKS="race_circle race_splits" bash bench/gpu_suite.sh seeds
#                                        # full default runs, the 3 seeds of a task side by side on the one
#                                        # GPU (their wall times are not time-to-goal figures), then each
#                                        # final checkpoint: play.py's 24 s start-pose rollout and
#                                        # --episodes 100 --perturb all
#   RUNS="race_splits:0 race_splits_racer:0:reward.body_rate=-0.01,runner.max_iterations=800" \
#     bash bench/gpu_suite.sh runs       # as seeds, for any list of task:seed[:overrides] (EVAL=0: train
#                                        # only; TRAIN_S: the seconds before a run is interrupted;
#                                        # RUNDIR, RESUME=1: continue the runs of an earlier call;
#                                        # KEEP="399 599": checkpoints packed into $OUT/runs.tgz)
set -uo pipefail
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader > "$OUT/gpu.txt"
ttt() {  # task label max_iterations overrides...
  local task=$1 label=$2 iters=$3; shift 3
  local sets=()
  for o in "$@"; do sets+=(--set "$o"); done
  python3 bench/time_to_threshold.py --task "$task" --device cuda --label "$label" --max-iterations "$iters" \
    --json "$OUT/ttt_${task}_cuda.jsonl" "${sets[@]}" 2>&1 | grep -v "^Module" | tee -a "$OUT/ttt_${task}_cuda.txt"
}
case "${1:-throughput}" in
throughput)
  python3 bench/throughput.py --device cuda --num-envs 1024 4096 16384 65536 262144 1048576 \
    --json "$OUT/throughput_cuda.jsonl" 2>&1 | grep -v "^Module" | tee "$OUT/throughput_cuda.txt"
  for t in hover race_circle; do
    python3 bench/iteration_profile.py --task "$t" --device cuda --json "$OUT/profile_cuda.jsonl" 2>&1 \
      | grep -v "^Module" | tee -a "$OUT/profile_cuda.txt"
  done
  python3 bench/iteration_profile.py --task hover --device cuda --set num_envs=16384 --set ppo.num_mini_batches=2 \
    --json "$OUT/profile_cuda.jsonl" 2>&1 | grep -v "^Module" | tee -a "$OUT/profile_cuda.txt"
  ;;
hover)
  ttt hover "4096 envs, 5x4 (base)" 150 num_envs=4096
  ttt hover "16384 envs, 5x2" 80 num_envs=16384 ppo.num_mini_batches=2
  ttt hover "8192 envs, 5x2" 100 num_envs=8192 ppo.num_mini_batches=2
  ttt hover "16384 envs, 3x2" 80 num_envs=16384 ppo.num_mini_batches=2 ppo.num_learning_epochs=3
  # torchrun with one process on the one GPU: the distributed launch path end to end.
  timeout 120 python3 -m torch.distributed.run --standalone --nproc_per_node=1 train.py --task hover --device cuda \
    --max-iterations 5 --log-dir /tmp/trun 2>&1 | grep -v "^Module" | tail -4 | tee "$OUT/torchrun_x1.txt"
  ;;
race)
  ttt race_circle "4096 envs, 5x16 (base)" 150 num_envs=4096
  ttt race_circle "16384 envs, 5x8" 80 num_envs=16384 ppo.num_mini_batches=8
  ttt race_circle "8192 envs, 5x8" 100 num_envs=8192 ppo.num_mini_batches=8
  ;;
runs|seeds)
  if [[ $1 == seeds ]]; then
    RUNS=""
    for task in ${TASKS:-race_circle race_circle_dr race_splits}; do
      for seed in ${SEEDS:-0 1 2}; do RUNS+=" $task:$seed"; done
    done
  fi
  export OMP_NUM_THREADS=1  # many processes on 16 cores
  RUNDIR=${RUNDIR:-$OUT/runs}  # RUNDIR outside $OUT (e.g. /tmp/wq_runs) outlives the call on a warm machine
  k=0
  # All runs at once (launch-bound processes share the GPU well); a run still going after
  # TRAIN_S seconds is interrupted (SIGINT: it saves its checkpoint) so that the evaluations fit.
  # RESUME=1: a run whose directory exists in RUNDIR continues from its last checkpoint.
  for r in $RUNS; do  # task:seed[:key=value,key=value]: the run's name is task_s<seed>[_<k>]
    IFS=: read -r task seed sets <<< "$r"
    name=${task}_s$seed args=()
    if [[ -n $sets ]]; then
      name+=_$(( ++k ))
      IFS=, read -ra kv <<< "$sets"
      for o in "${kv[@]}"; do args+=(--set "$o"); done
    fi
    echo "$name: $task seed $seed ${args[*]}" >> "$OUT/runs.txt"
    prev=$(ls -d "$RUNDIR/$name"/*/*/ 2>/dev/null | tail -1)
    if [[ -n ${RESUME:-} && -n $prev ]]; then
      timeout -s INT "${TRAIN_S:-430}" python3 train.py --resume "$prev" --device "${DEVICE:-cuda}" "${args[@]}" \
        >> "$RUNDIR/train_$name.txt" 2>&1 &
    else
      mkdir -p "$RUNDIR"
      timeout -s INT "${TRAIN_S:-430}" python3 train.py --task "$task" --device "${DEVICE:-cuda}" --seed "$seed" "${args[@]}" ${SMOKE:+--max-iterations 1 --num-envs 64} \
        --log-dir "$RUNDIR/$name" > "$RUNDIR/train_$name.txt" 2>&1 &
    fi
  done
  wait
  # $OUT returns at most 8 files of <= 16 MiB: one tarball per task of its logs, summaries, curves
  # and checkpoints (the last of each run and those at the iterations in KEEP, e.g. "399 599").
  for task in $(cd "$RUNDIR" && ls -d */*/ | cut -d/ -f2 | sort -u); do
    (cd "$RUNDIR" && { ls train_"$task"_s*.txt; for d in "$task"_s*/"$task"/*/; do
        ls "$d"summary.json "$d"curves.png "$d"config.yaml 2>/dev/null; ls -v "$d"model_*.pt | tail -1
        for i in ${KEEP:-}; do ls "$d"model_"$i".pt 2>/dev/null; done
      done; } | sort -u | tar czf "$OUT/runs_$task.tgz" -T -)
  done
  grep -h -E "^done:|interrupted" "$RUNDIR"/train_*.txt | cut -c1-200
  [[ ${EVAL:-1} == 0 ]] && exit 0  # the checkpoints come back in $OUT: evaluate them elsewhere
  while read -r name _; do
    name=${name%:}
    run=$(ls -d "$RUNDIR/$name"/*/*/ | tail -1)
    last=$(ls -v "$run"model_*.pt | tail -1)
    python3 play.py --checkpoint "$last" --device "${DEVICE:-cuda}" --steps "${SMOKE:-1200}" --episodes "${SMOKE:-100}" --perturb "${PERTURB:-all}" \
      --json "$OUT/play_$name.json" > "$OUT/play_$name.txt" 2>&1 &
  done < "$OUT/runs.txt"
  wait
  grep -h -E "^done:|gates_passed:|crashed:" "$OUT"/train_*.txt "$OUT"/play_*.txt | cut -c1-160
  ;;
esac
