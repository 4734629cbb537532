"""Robustness sets and the batched evaluation of play.py (warpquad/evaluation.py)."""

from __future__ import annotations

import math

import pytest
import torch

import warpquad
from warpquad.config import apply_overrides
from warpquad.errors import ConfigError
from warpquad.evaluation import PERTURBATIONS, perturbation_overrides, run_episodes
from warpquad.schema import to_dict
from warpquad.tasks import config_from_dict, env_from_config, load_task_config


def _env_under(perturb: str, base: list[str] | None = None, n: int = 16):
    cfg = load_task_config("hover", num_envs=n)
    data = apply_overrides(to_dict(cfg), base or [])
    cfg = config_from_dict(data)
    data = apply_overrides(to_dict(cfg), perturbation_overrides(perturb, cfg))
    return env_from_config(config_from_dict(data), "cpu")


def test_named_sets_apply_to_every_env_and_replace_the_training_randomisation():
    trained_with = ["randomize.mass=[0.5, 1.5]", "randomize.obs_noise.position=0.3"]
    env = _env_under("mass+20", trained_with)
    m0 = env.vehicle.mass
    masses = env.view.body_mass[:, env.vehicle.body_id]
    torch.testing.assert_close(masses, torch.full_like(masses, 1.2 * m0))
    assert env.cfg.randomize.obs_noise.position == 0.0  # the training's noise is gone
    env = _env_under("thrust-15")
    assert (env.view.thrust_scale == 0.85).all()
    env = _env_under("motor_tau_x2")
    assert env.cfg.controller.motor_dynamics and (env.view.tau_scale == 2.0).all()
    env = _env_under("delay_20ms")
    assert (env.view.action_delay == 1).all()  # one 50 Hz step
    env = _env_under("nominal", trained_with)
    assert env.sim.model.body_mass.shape[0] == 1
    assert set(PERTURBATIONS) >= {"nominal", "mass+20", "mass-20", "thrust-15", "motor_tau_x2", "delay_20ms", "noise"}


def test_a_perturbation_file_and_bad_names(tmp_path):
    f = tmp_path / "gusty.yaml"
    f.write_text("randomize:\n  drag: [0.01, 0.02]\n  obs_noise: {velocity: 0.2}\n")
    cfg = load_task_config("hover")
    over = perturbation_overrides(str(f), cfg)
    assert "randomize.drag=[0.01, 0.02]" in over and "randomize.obs_noise.velocity=0.2" in over
    with pytest.raises(ConfigError, match="unknown perturbation 'windy'"):
        perturbation_overrides("windy", cfg)
    bad = tmp_path / "bad.yaml"
    bad.write_text("reward: {crash: 0}\n")
    with pytest.raises(ConfigError, match="unknown section 'reward'"):
        perturbation_overrides(str(bad), cfg)


def test_episode_outcomes_are_counted_one_per_env():
    """Hand-known outcomes from level spawns at rest: zero action holds 1 g (no crash in a 1 s
    episode); full-down thrust falls from 0.5-1.5 m within it (every env crashes)."""
    still = {f"reset__{k}": 0.0 for k in ("max_tilt_rad", "max_lin_vel", "max_ang_vel")}
    env = warpquad.make_env("hover", num_envs=32, device="cpu", termination__episode_length_s=1.0, **still)
    spawned: list[torch.Tensor] = []

    def hold_policy(obs):
        if not spawned:  # the first call sees the reset's spawns
            spawned.append(env.view.qpos[:, :3].clone())
        return torch.zeros(32, 4)

    hold = run_episodes(env, hold_policy)
    assert hold["episodes"] == 32 and hold["crash_rate"] == 0.0 and hold["success_rate"] == 1.0
    # Held still, every quad ends its episode about where it spawned.
    target = torch.tensor(env.cfg.hover.target)
    assert hold["final_distance_mean"] == pytest.approx(float((spawned[0] - target).norm(dim=1).mean()), abs=0.05)
    fall = run_episodes(env, lambda obs: torch.tensor([[-1.0, 0.0, 0.0, 0.0]]).expand(32, 4))
    assert fall["crash_rate"] == 1.0 and fall["success_rate"] == 0.0
    assert math.isnan(fall["final_distance_mean"])  # no episode timed out
    assert fall["max_speed_m_s"] > hold["max_speed_m_s"]


def test_race_crashes_are_counted_by_first_gate():
    """A policy that dives (full-down thrust) when its first target is gate 0-3 and holds
    otherwise: those gates' episodes all crash, the others none, and the overall rate is their
    weighted mean."""
    env = warpquad.make_env("race_circle", num_envs=64, device="cpu", termination__episode_length_s=1.0)
    start: list[torch.Tensor] = []

    def policy(obs):
        if not start:
            start.append(env.target_gate.long().clone())  # the first call sees the reset's spawns
        dive = (start[0] < 4).float()
        return torch.stack([-dive, *[torch.zeros(64)] * 3], dim=1)

    ev = run_episodes(env, policy)
    counts = torch.bincount(start[0], minlength=8)
    by_gate = ev["crash_rate_by_first_gate"]
    assert set(by_gate) == {g for g in range(8) if counts[g] > 0}
    assert all(by_gate[g] == (1.0 if g < 4 else 0.0) for g in by_gate), by_gate
    assert ev["crash_rate"] == pytest.approx(float(counts[:4].sum()) / 64)
