#!/usr/bin/env bash
# one-off: install the staged wheels, start issue 25's batch (/tmp/gpu_runs) and issue 24's (/tmp/gpu_cam)
set -u
cp .gpu/p2/* /tmp/stage/ && cd /tmp/stage && mkdir -p /tmp/site && cat warp.txz.* | python3 -c "import sys, tarfile; tarfile.open(fileobj=sys.stdin.buffer, mode='r|xz').extractall('/tmp/site', filter='data')" && python3 -m pip install -q --no-index --no-deps --no-compile --target /tmp/site ./*.whl && cd - || exit 1
export PYTHONPATH=/tmp/site:$PWD
python3 -c "import warp, mujoco_warp, rsl_rl; warp.init()" || exit 1
# an H100 runs these about 1.2x slower than an H200: 1,000 iterations fit the budget there
[[ $(nvidia-smi --query-gpu=name --format=csv,noheader) == *H200* ]] && it=1200 || it=1000
F="--num-envs 16384 --max-iterations ${ITERS:-$it} --set reward.crash=-15.0 --set reward.gate_centre=2.0"
RUNS=/tmp/gpu_runs RUNS_SPEC="G0|race_random_plane|0|$F
G1|race_random_plane|1|$F
G2|race_random_plane|2|$F" STAGE=start DEADLINE=$(( $(date -u +%s) + ${G_WAIT_S:-5} )) bash bench/gpu_session.sh
[[ ${CAM:-1} == 1 ]] || exit 0
RUNS=/tmp/gpu_cam RUNS_SPEC="c0|race_circle_camera|0|--max-iterations 600
c1|race_circle_camera|1|--max-iterations 600
c2|race_circle_camera|2|--max-iterations 600" STAGE=start DEADLINE=$(( $(date -u +%s) + ${WAIT_S:-480} )) bash bench/gpu_session.sh
