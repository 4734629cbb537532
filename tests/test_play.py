"""play.py end to end on a freshly trained (tiny) hover run: metrics, JSON, Rerun file, export."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from warpquad.playback import load_policy
from warpquad.tasks import load_task_config
from warpquad.training import Trainer

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def hover_checkpoint(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("play") / "run"
    cfg = load_task_config("hover", ["num_envs=32", "runner.num_steps_per_env=8", "runner.max_iterations=1"])
    Trainer(cfg, "cpu", run, quiet=True).learn()
    return run / "model_0.pt"


@pytest.mark.slow
def test_play_writes_metrics_recording_and_exports(hover_checkpoint, tmp_path):
    rrd, js = tmp_path / "hover.rrd", tmp_path / "m.json"
    proc = subprocess.run(
        [
            sys.executable,
            "play.py",
            "--checkpoint",
            str(hover_checkpoint),
            "--steps",
            "60",
            "--rrd",
            str(rrd),
            "--json",
            str(js),
            "--export",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert proc.returncode == 0, proc.stderr
    metrics = json.loads(js.read_text())
    assert metrics["steps"] == 60 and metrics["seconds"] == pytest.approx(1.2)
    assert "crash_rate" in metrics and isinstance(metrics["crashed"], bool)
    assert rrd.is_file() and rrd.stat().st_size > 1000
    exported = hover_checkpoint.parent / "exported"
    assert (exported / "policy.onnx").is_file()
    layout = (exported / "observation.txt").read_text().splitlines()
    assert "13 floats" in layout[0] and layout[1].startswith("obs[0..2]") and layout[-1].startswith("obs[10..12]")
    # The TorchScript policy is the deterministic policy.
    jit = torch.jit.load(str(exported / "policy.pt"))
    lp = load_policy(hover_checkpoint, 4, "cpu")
    obs = lp.env.get_observations()
    torch.testing.assert_close(jit(obs["policy"]), lp.policy(obs))


def test_play_flies_and_evaluates_a_cartpole_checkpoint(tmp_path):
    """play.py on the one task without a vehicle: the rollout and the nominal evaluation run, and a
    vehicle perturbation is a one-line error (both used to fail on the missing randomize: section)."""
    run = tmp_path / "run"
    cfg = load_task_config("cartpole", ["num_envs=16", "runner.num_steps_per_env=8", "runner.max_iterations=1"])
    Trainer(cfg, "cpu", run, quiet=True).learn()
    js = tmp_path / "m.json"
    base = [sys.executable, "play.py", "--checkpoint", str(run / "model_0.pt"), "--steps", "40", "--num-envs", "4"]
    proc = subprocess.run([*base, "--episodes", "4", "--json", str(js)], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    ev = json.loads(js.read_text())["evaluation"]["nominal"]
    assert ev["episodes"] == 4 and 0.0 <= ev["success_rate"] <= 1.0
    assert ev["crash_rate"] == 1.0 - ev["success_rate"]  # one episode per env: a fall or a time-out
    assert "max_speed_m_s" not in ev
    bad = subprocess.run([*base, "--episodes", "4", "--perturb", "mass+20"], cwd=ROOT, capture_output=True, text=True)
    assert bad.returncode != 0
    assert bad.stderr.strip().splitlines()[-1].startswith("error: --perturb mass+20: task 'cartpole'")
