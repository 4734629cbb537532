"""Learning: PPO on this stack must actually learn, within a CI-sized budget (CPU)."""

from __future__ import annotations

import json

import pytest
import torch

from warpquad.tasks import load_task_config
from warpquad.training import CheckpointError, Trainer, latest_checkpoint, load_checkpoint
from warpquad.training.loop import EPISODE_COUNTERS
from warpquad.training.report import log_scalars, progress_line

from .racing import play_race_checkpoint

TINY = ["num_envs=16", "runner.num_steps_per_env=8"]
# race_circle iterations in CI, of the default 150. Training on the CPU repeats bit for bit; with
# the CPU setting of 2026-12-18 (1,024 envs, 8 minibatches, LeanPPO) the config's seed 0 flew
# 28 / 34 / 40 / 49 gates from the start pose after 75 / 100 / 125 / 150 iterations, no crash
# (bar: 21), so 100 leaves a margin (BENCHMARKS.md, issue 22).
RACE_CI_ITERATIONS = 100


@pytest.mark.slow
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


@pytest.mark.slow
def test_hover_reaches_its_goal(tmp_path):
    """Stage 2 as a CPU user trains it (`train.py --task hover --device cpu`: 512 envs): crash_rate
    starts near 1, and the run reaches the task's goal (crash rate <= 0.01 and final distance <=
    0.10 m) within 100 of its 200 iterations. Seeds 0-5 reached it at iterations 46-49 (LeanPPO,
    BENCHMARKS.md, issue 22); the CPU repeats bit for bit on one host, so 100 leaves room for
    another host's (or mujoco-warp release's) rounding."""
    cfg = load_task_config("hover", ["runner.max_iterations=100", "runner.stop_at_goal=true"], device="cpu")
    trainer = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    summary = trainer.learn()
    crash = [h["crash_rate"] for h in trainer.history]
    assert max(crash[:5]) > 0.8, crash
    final = [h["final_distance"] for h in trainer.history]
    assert summary["goal"] is not None, (crash[-5:], final[-5:])
    goal = cfg.runner
    assert crash[-1] <= goal.goal_crash_rate and final[-1] <= goal.goal_final_distance, (crash[-5:], final[-5:])


def test_resume_continues_and_init_from_checks_shapes(tmp_path):
    cfg = load_task_config("cartpole", [*TINY, "runner.max_iterations=2"])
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


@pytest.mark.slow
def test_race_circle_flies_the_track_from_the_start_pose(tmp_path):
    """Stage 3 and the racing issue's bar, on the default race_circle config cut to a CI budget
    (RACE_CI_ITERATIONS of its 150 iterations). The last checkpoint, played as a user plays it
    (`play.py --steps 1200 --episodes 100`), flies >= 21 gates in 24 s from the track's start pose
    without a crash and crashes in <= 5% of 100 deterministic random-start episodes.
    `pytest --full -m full` checks the uncut default runs (tests/test_acceptance.py)."""
    # device="cpu": the `devices.cpu` settings a user's `train.py --device cpu` run trains with.
    cfg = load_task_config("race_circle", [f"runner.max_iterations={RACE_CI_ITERATIONS}"], device="cpu")
    trainer = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    trainer.learn()
    gates = [h["gates_passed_mean"] for h in trainer.history]
    assert max(gates[:3]) < 0.5, f"an untrained policy must pass no gates: {gates[:3]}"
    played = play_race_checkpoint(latest_checkpoint(tmp_path / "run"), tmp_path / "play.json")
    assert played["gates_passed"] >= 21 and not played["crashed"], (played, gates[-10:])
    assert played["evaluation"]["nominal"]["crash_rate"] <= 0.05, played


def test_collect_then_update_advance_rollout_and_policy(tmp_path):
    """The loop's two phases: collect() fills PPO's storage, update() consumes it and moves the policy."""
    cfg = load_task_config("cartpole", TINY)
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    before = [p.detach().clone() for p in tr.alg.actor.parameters()]
    collect_s = tr.collect()
    assert collect_s > 0
    assert tr.alg.storage.step == cfg.runner.num_steps_per_env  # a full rollout is stored
    assert tr.obs is not None  # the rollout goes on from here next iteration
    losses, update_s = tr.update()
    assert update_s > 0 and {"value", "surrogate", "entropy"} <= losses.keys()
    assert tr.alg.storage.step == 0  # consumed
    after = list(tr.alg.actor.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
    # The phases alone keep no books; learn() does.
    assert tr.iteration == 0 and tr.env_steps == 0 and not tr.history
    tr.learn(2)
    per_iter = cfg.num_envs * cfg.runner.num_steps_per_env
    assert [h["env_steps"] for h in tr.history] == [per_iter, 2 * per_iter]
    assert [h["iteration"] for h in tr.history] == [0, 1] and tr.iteration == 2


def test_summary_final_metrics_are_the_env_metrics(tmp_path):
    """summary.json reports every metric the env reports (not a fixed list), minus its counters."""
    cfg = load_task_config("cartpole", [*TINY, "runner.max_iterations=1"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    env_keys = set(tr.env.episode_stats(clear=False)) - set(EPISODE_COUNTERS)
    summary = tr.learn()
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert set(saved["final_metrics"]) == set(summary["final_metrics"]) == env_keys
    assert saved["iterations"] == 1 and (tmp_path / "run" / "model_0.pt").is_file()


def test_report_names_and_progress_line():
    """Grouped metrics keep their TensorBoard name; the progress line shows only reported metrics."""

    class Writer:
        def __init__(self):
            self.tags: dict[str, float] = {}

        def add_scalar(self, tag, value, step):
            self.tags[tag] = value

    m = {
        "iteration": 0,
        "env_steps": 128,
        "wall_s": 1.0,
        "episode_length": 20.0,
        "episode_return": 20.0,
        "Episode_Reward/alive": 20.0,
        "crash_rate": float("nan"),
        "action_std": 1.0,
        "collect_s": 0.5,
        "learn_s": 0.5,
    }
    w = Writer()
    log_scalars(w, m)
    assert w.tags == {
        "train/episode_length": 20.0,
        "train/episode_return": 20.0,
        "Episode_Reward/alive": 20.0,
        "train/action_std": 1.0,
        "train/collect_s": 0.5,
        "train/learn_s": 0.5,
    }
    line = progress_line(m, 10, 128.0, 9.0)
    assert "crash nan" in line and "dist" not in line and "final" not in line and "gates" not in line
    line = progress_line({**m, "gates_passed_mean": 1.5, "nan_resets": 2.0}, 10, 128.0, 9.0)
    assert "gates 1.50" in line and "nan_resets 2" in line
