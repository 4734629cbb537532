"""Learning: PPO on this stack must actually learn, within a CI-sized budget (CPU)."""

from __future__ import annotations

import json

import pytest
import torch

from warpquad.config import load_task_config
from warpquad.training import CheckpointError, Trainer, latest_checkpoint, load_checkpoint


def test_cartpole_learns_to_balance(tmp_path):
    """The recipe's stage 1: mean episode length >= 950 (of 1,000) within ~1M env steps."""
    cfg = load_task_config("cartpole", ["runner.max_iterations=16", "runner.stop_at_goal=true"])
    trainer = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    summary = trainer.learn()
    lengths = [h["episode_length"] for h in trainer.history]
    assert lengths[0] < 50, "an untrained policy must fall quickly (otherwise the test proves nothing)"
    assert summary["goal"] is not None, f"episode lengths per iteration: {lengths}"
    assert max(lengths) >= 950
    # The run directory holds what the README promises.
    run = tmp_path / "run"
    for name in ("config.yaml", "summary.json", "curves.png"):
        assert (run / name).is_file(), name
    saved = json.loads((run / "summary.json").read_text())
    assert saved["env_steps"] == summary["env_steps"] > 0


def test_hover_crash_rate_falls(tmp_path):
    """Stage 2: crash_rate starts near 1 and falls below 0.5 within a CI budget."""
    cfg = load_task_config(
        "hover",
        [
            "runner.max_iterations=45",
            "runner.stop_at_goal=true",
            "runner.goal_crash_rate=0.3",
            "runner.goal_final_distance=null",
        ],
    )
    trainer = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    trainer.learn()
    crash = [h["crash_rate"] for h in trainer.history]
    assert max(crash[:5]) > 0.8, crash
    assert min(crash) < 0.5, crash


def test_resume_continues_and_init_from_checks_shapes(tmp_path):
    cfg = load_task_config("cartpole", ["num_envs=16", "runner.num_steps_per_env=8", "runner.max_iterations=2"])
    t1 = Trainer(cfg, "cpu", tmp_path / "a", quiet=True)
    t1.learn()
    ckpt_path = latest_checkpoint(tmp_path / "a")
    assert ckpt_path.name == "model_1.pt" and not list((tmp_path / "a").glob("*.tmp"))
    ckpt = load_checkpoint(ckpt_path)
    t2 = Trainer(cfg, "cpu", tmp_path / "a", resume_from=ckpt_path, quiet=True)
    assert t2.iteration == 2 and t2.env_steps == ckpt["env_steps"] == 2 * 16 * 8
    for k, v in t1.alg.get_policy().state_dict().items():
        torch.testing.assert_close(t2.alg.get_policy().state_dict()[k], v)
    t2.learn(1)
    assert latest_checkpoint(tmp_path / "a").name == "model_2.pt"
    assert len(t2.history) == 3
    # A cart-pole policy (4 obs, 1 action) cannot warm-start a hover run (13 obs, 4 actions).
    hover = load_task_config("hover", ["num_envs=8"])
    with pytest.raises(CheckpointError, match="does not fit task 'hover'"):
        Trainer(hover, "cpu", tmp_path / "b", init_from=ckpt_path, quiet=True)


def test_race_circle_learns_to_pass_gates(tmp_path):
    """Stage 3: from ~0 gates (random policy) to >= 1 gate per 8 s episode on the circle track."""
    cfg = load_task_config(
        "race_circle",
        [
            "runner.max_iterations=60",
            "runner.stop_at_goal=true",
            "runner.goal_gates_passed=1.0",
            "runner.goal_crash_rate=null",
        ],
    )
    trainer = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    summary = trainer.learn()
    gates = [h["gates_passed_mean"] for h in trainer.history]
    assert max(gates[:3]) < 0.5, gates
    assert summary["goal"] is not None, gates
    assert "gates_passed_mean" in summary["final_metrics"]
