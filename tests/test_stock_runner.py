"""warpquad envs under rsl-rl's own `OnPolicyRunner`: its logger must report each iteration's
episodes, not running means over the whole run."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest
import torch
from rsl_rl.runners import OnPolicyRunner

import warpquad
from warpquad.training import rsl_rl_train_cfg


def _scalars(log_dir) -> dict[str, list[float]]:
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(log_dir))
    acc.Reload()
    return {tag: [e.value for e in acc.Scalars(tag)] for tag in acc.Tags()["scalars"]}


def test_stock_runner_logs_per_iteration_episode_statistics(tmp_path):
    env = warpquad.make_env("hover", num_envs=64, seed=0)
    cfg = env.cfg
    cfg.runner.num_steps_per_env = 16
    train_cfg = rsl_rl_train_cfg(cfg)
    # Independent reference: per-env returns summed from the step outputs, and each step's value
    # as the env defines it (mean over the episodes that ended in that step, else the last one).
    returns = torch.zeros(env.num_envs)
    held = {"episode_return": 0.0, "episode_length": 0.0}
    steps: list[dict[str, float]] = []
    lengths: list[torch.Tensor] = []
    step = env.step

    def recording_step(actions):
        if not lengths:  # the runner has just randomised the episode lengths
            lengths.append(env.episode_length_buf.float().clone())
        obs, rew, done, extras = step(actions)
        returns.add_(rew)
        lengths[0] += 1
        ended = done.bool()
        if ended.any():
            held["episode_return"] = float(returns[ended].mean())
            held["episode_length"] = float(lengths[0][ended].mean())
        returns[ended] = 0.0
        lengths[0][ended] = 0.0
        steps.append(dict(held))
        assert not any("gate" in k or "lap" in k for k in extras["log"])
        return obs, rew, done, extras

    env.step = recording_step
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, train_cfg, log_dir=str(tmp_path), device="cpu")
        runner.learn(3, init_at_random_ep_len=True)
    runner.logger.writer.flush()
    logged = _scalars(tmp_path)
    n = cfg.runner.num_steps_per_env
    for key in ("episode_return", "episode_length"):
        expected = [np.mean([s[key] for s in steps[i * n : (i + 1) * n]]) for i in range(3)]
        got = logged[f"Episode/{key}"]
        np.testing.assert_allclose(got, expected, rtol=1e-4, atol=1e-4)
        assert len(set(np.round(got, 4))) == 3, f"{key} must change from iteration to iteration: {got}"
    assert {"Episode_Reward/progress", "Episode_Reward/crash", "Episode_Reward/alive"} <= set(logged)
    crash = logged["Episode/crash_rate"]
    assert all(0.0 <= c <= 1.0 for c in crash) and max(crash) > 0.0
    assert pytest.approx(sum(len(v) for v in logged.values()) / len(logged)) == 3
