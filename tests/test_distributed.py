"""torchrun wiring on the CPU: ranks, devices, per-rank seeds, rsl-rl's multi-GPU PPO over gloo,
rank-0-only outputs. (NCCL on several GPUs is exercised by bench/, not here.)"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp

from warpquad.distributed import DistInfo

ROOT = Path(__file__).resolve().parents[1]


def test_dist_info_from_torchrun_environment(monkeypatch):
    for k in ("WORLD_SIZE", "RANK", "LOCAL_RANK"):
        monkeypatch.delenv(k, raising=False)
    assert DistInfo.from_env() == DistInfo(1, 0, 0) and not DistInfo.from_env().enabled
    monkeypatch.setenv("WORLD_SIZE", "4")
    monkeypatch.setenv("RANK", "3")
    monkeypatch.setenv("LOCAL_RANK", "1")
    info = DistInfo.from_env()
    assert info.enabled and not info.is_main and info.seed(10) == 13
    assert info.device("cpu") == "cpu"
    if not torch.cuda.is_available():
        assert info.device("cuda") == "cuda:1"
    with pytest.raises(RuntimeError, match="cuda:1"):
        info.device("cuda:0")
    monkeypatch.setenv("RANK", "4")
    with pytest.raises(RuntimeError, match="bad torchrun environment"):
        DistInfo.from_env()
    assert DistInfo().device("cuda:0") == "cuda:0"  # single process: untouched


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank_main(rank: int, world: int, port: int, run_dir: str, queue) -> None:
    os.environ.update(
        WORLD_SIZE=str(world), RANK=str(rank), LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port)
    )
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    from warpquad.distributed import shutdown_process_group
    from warpquad.tasks import load_task_config
    from warpquad.training import Trainer

    cfg = load_task_config("hover", ["runner.max_iterations=2", "runner.num_steps_per_env=8"], num_envs=32, seed=7)
    tr = Trainer(cfg, "cpu", Path(run_dir))
    first_obs = tr.env.get_observations()["policy"].clone()
    summary = tr.learn()
    params = torch.cat([p.detach().flatten() for p in tr.alg.actor.parameters()])
    # NumPy copies: torch tensors would travel as shared-memory handles that die with this process.
    queue.put((rank, first_obs.numpy(), params.numpy(), summary["env_steps"], tr.runner.is_distributed))
    shutdown_process_group()


@pytest.mark.slow
def test_two_cpu_ranks_share_weights_and_differ_in_envs(tmp_path):
    world, port = 2, _free_port()
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    procs = [ctx.Process(target=_rank_main, args=(r, world, port, str(tmp_path / "run"), queue)) for r in range(world)]
    for p in procs:
        p.start()
    results = dict((r[0], r[1:]) for r in (queue.get(timeout=240) for _ in range(world)))
    for p in procs:
        p.join(timeout=60)
        assert p.exitcode == 0
    (obs0, params0, steps0, dist0), (obs1, params1, steps1, _) = results[0], results[1]
    assert dist0  # rsl-rl's PPO ran its multi-GPU path (gradient all-reduce)
    assert not np.array_equal(obs0, obs1)  # per-rank seeds: different envs
    np.testing.assert_allclose(params0, params1, rtol=0, atol=1e-6)  # one policy, averaged gradients
    assert steps0 == steps1 == 2 * 2 * 32 * 8  # env steps count every rank's envs
    # Rank 0 alone wrote the run directory.
    files = sorted(p.name for p in (tmp_path / "run").iterdir())
    assert "summary.json" in files and "model_1.pt" in files and "config.yaml" in files
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["world_size"] == 2


@pytest.mark.slow
def test_torchrun_launch_prints_once(tmp_path):
    """`torchrun --nproc_per_node=2 train.py --device cpu`: one run directory, one progress line per iteration."""
    cmd = [
        sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2", str(ROOT / "train.py"),
        "--task", "hover", "--device", "cpu", "--num-envs", "32", "--max-iterations", "2",
        "--set", "runner.num_steps_per_env=8", "--log-dir", str(tmp_path),
    ]  # fmt: skip
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    its = [line for line in out.stdout.splitlines() if line.startswith("it ")]
    assert len(its) == 2, out.stdout
    runs = list((tmp_path / "hover").iterdir())
    assert len(runs) == 1
    summary = json.loads((runs[0] / "summary.json").read_text())
    assert summary["world_size"] == 2 and summary["num_envs"] == 64 and summary["env_steps"] == 2 * 64 * 8
