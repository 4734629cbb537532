#!/usr/bin/env bash
# PPO-settings sweep on one GPU (env steps and wall-clock to the goal, 3 seeds per setting).
# Seeds run 3 at a time on the one GPU: env steps to goal are what this sweep compares; the
# chosen settings' wall-clock is re-measured one run at a time (bench/gpu_suite.sh).
#   bash bench/gpu_sweep.sh hover|race   (writes $OUT/sweep_<task>.txt and .jsonl)
set -uo pipefail
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
DEVICE=${DEVICE:-cuda}
PAR=${PAR:-3}
sweep() {  # task label max_iterations overrides...
  local task=$1 label=$2 iters=$3; shift 3
  local sets=()
  for o in "$@"; do sets+=(--set "$o"); done
  python3 bench/time_to_threshold.py --task "$task" --device "$DEVICE" --parallel "$PAR" --label "$label" \
    --max-iterations "$iters" --json "$OUT/sweep_${task}.jsonl" "${sets[@]}" 2>&1 | grep -v "^Module" \
    | tee -a "$OUT/sweep_${task}.txt"
}
# Warm the kernel cache once, so that parallel runs do not compile the same modules together.
python3 train.py --task "$([ "${1:-hover}" = race ] && echo race_circle || echo hover)" --device "$DEVICE" \
  --max-iterations 1 --log-dir /tmp/warm 2>&1 | tail -1
case "${1:-hover}" in
hover)
  sweep hover "4096 envs, 5x4 (default)" 150
  sweep hover "2048 envs, 5x4" 200 num_envs=2048
  sweep hover "1024 envs, 5x4" 300 num_envs=1024
  sweep hover "2048 envs, 3x4" 200 num_envs=2048 ppo.num_learning_epochs=3
  sweep hover "8192 envs, 5x4" 100 num_envs=8192
  sweep hover "16384 envs, 5x4" 80 num_envs=16384
  sweep hover "16384 envs, 4x2" 80 num_envs=16384 ppo.num_learning_epochs=4 ppo.num_mini_batches=2
  sweep hover "8192 envs, 5x2" 100 num_envs=8192 ppo.num_mini_batches=2
  ;;
race)
  sweep race_circle "4096 envs, 5x16 (default)" 150
  sweep race_circle "2048 envs, 5x16" 300 num_envs=2048
  sweep race_circle "2048 envs, 5x8" 300 num_envs=2048 ppo.num_mini_batches=8
  sweep race_circle "8192 envs, 5x16" 100 num_envs=8192
  sweep race_circle "16384 envs, 5x16" 80 num_envs=16384
  sweep race_circle "16384 envs, 5x8" 80 num_envs=16384 ppo.num_mini_batches=8
  sweep race_circle "8192 envs, 5x8" 100 num_envs=8192 ppo.num_mini_batches=8
  ;;
esac
