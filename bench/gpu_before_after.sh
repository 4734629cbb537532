#!/usr/bin/env bash
# Env-step throughput of this checkout against a baseline checkout on one GPU, in one call.
#   BASE=.old bash bench/gpu_before_after.sh     # BASE: an earlier commit's warpquad/, bench/, cfg/
# Both sides run the full sweep (1k-1M envs; a crash ends that side's sweep, its log keeps the
# error), then hover and race_circle train to their goal once on the current code. Results go to
# $OUT as they come; SITE is where the GPU-side packages were unpacked (../shared/tools/gpu-wheels.sh).
set -uo pipefail
OUT=${OUT:-/tmp/out}
SITE=${SITE:-/tmp/site}
BASE=${BASE:-.old}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader | tee "$OUT/gpu.txt"
sizes="1024 4096 16384 65536 262144 1048576"
sweep() {  # label dir task
  (cd "$2" && PYTHONPATH="$SITE:$PWD" timeout 280 python3 bench/throughput.py --device cuda --task "$3" \
    --num-envs $sizes --json "$OUT/throughput_$1.jsonl" 2>&1 | grep -v "^Module" | tee -a "$OUT/throughput_$1.txt")
}
sweep after . hover
sweep before "$BASE" hover
export PYTHONPATH="$SITE:$PWD"
for t in ${TTT_TASKS:-hover race_circle}; do
  timeout 150 python3 bench/time_to_threshold.py --task "$t" --device cuda --seeds 0 --json "$OUT/ttt_cuda.jsonl" \
    2>&1 | grep -v "^Module" | tee -a "$OUT/ttt_cuda.txt"
done
