#!/usr/bin/env bash
# All GPU measurements of a session in one call (the device machine is scarce):
# throughput table, then hover and cart-pole time-to-goal on cuda. Results go to $OUT as they come.
set -uo pipefail
OUT=${OUT:-/tmp/out}
mkdir -p "$OUT"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
python3 bench/throughput.py --device cuda --num-envs 1024 4096 16384 65536 262144 1048576 \
  --json "$OUT/throughput_cuda.jsonl" 2>&1 | grep -v "^Module" | tee "$OUT/throughput_cuda.txt"
python3 bench/throughput.py --task cartpole --device cuda --num-envs 128 4096 \
  --json "$OUT/throughput_cuda.jsonl" 2>&1 | grep -v "^Module" | tee -a "$OUT/throughput_cuda.txt"
for seed in 0 1 2; do
  python3 train.py --task hover --device cuda --seed "$seed" --log-dir "$OUT/runs" --set runner.stop_at_goal=true \
    --max-iterations 150 2>&1 | grep -E "^it|^done|error" | tee "$OUT/hover_cuda_seed$seed.txt" | tail -3
done
python3 train.py --task cartpole --device cuda --log-dir "$OUT/runs" --set runner.stop_at_goal=true \
  --max-iterations 20 2>&1 | grep -E "^it|^done|error" | tee "$OUT/cartpole_cuda.txt" | tail -3
for f in "$OUT"/runs/*/*/summary.json; do echo "$f"; cat "$f"; done > "$OUT/summaries.txt"
rm -rf "$OUT/runs"
