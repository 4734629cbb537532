"""Task kernels and the VecEnv contract: rewards, resets, RNG, time-outs vs crashes, NaN handling,
per-term reward sums and the per-step log."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

import warpquad
from warpquad.tasks.cartpole import CartpoleTerm

LEVEL = [1.0, 0.0, 0.0, 0.0]


def _hover_action(env) -> float:
    """Normalized thrust action that commands exactly 1 g."""
    lo, hi = env.cfg.controller.f_des_g_range
    return 2.0 * (1.0 - lo) / (hi - lo) - 1.0


def _quat_mul(a: list[float], b: list[float]) -> list[float]:
    """MuJoCo's product of w, x, y, z quaternions (an independent reference for the kernel's frame)."""
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out.tolist()


def test_tilt_penalty_is_blind_to_yaw():
    """`reward.tilt` pays w sin(tilt / 2) for the angle between body z and world z: a pure yaw pays
    nothing (where `orientation` pays sin(yaw / 2)), and a 0.6 rad roll pays the same under any yaw."""
    env = warpquad.make_env("hover", num_envs=4, reward__tilt=-0.3, reward__orientation=0.0)
    v = env.view
    roll = [math.cos(0.3), math.sin(0.3), 0.0, 0.0]
    yaws = [[math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)] for a in (2.5, 1.0, -2.0)]
    quats = [yaws[0], roll, _quat_mul(yaws[1], roll), _quat_mul(roll, yaws[2])]
    v.qpos[:] = torch.tensor([[0.0, 0.0, 1.0, *q] for q in quats])
    v.qvel.zero_()
    v.action.zero_()
    v.potential[:] = -0.0  # at the target: no progress
    v.episode_length[:] = 5
    env.post_physics()
    tilt = v.term_sum[:, 4].numpy()
    np.testing.assert_allclose(tilt, [0.0, -0.3 * math.sin(0.3), -0.3 * math.sin(0.3), -0.3 * math.sin(0.3)], atol=1e-6)
    np.testing.assert_allclose(v.reward.numpy(), tilt + 0.1, atol=1e-6)
    assert not v.term_sum[:, 1].any(), "orientation is off"


def test_hover_reward_hand_computed():
    """Three hand-built envs through the step's own post-physics kernel: progress + orientation +
    alive, a crash, and a non-finite state; per-term sums and episode statistics."""
    w = 2.0  # the progress weight, pinned (not the device's default) and not 1, so that it shows
    env = warpquad.make_env("hover", num_envs=3, reward__progress=w)  # target (0, 0, 1), world box z >= 0
    env.episode_stats()
    v = env.view
    q_tilt = [math.cos(0.1), math.sin(0.1), 0.0, 0.0]  # 0.2 rad roll: |q_xyz| = sin(0.1)
    v.qpos[:] = torch.tensor(
        [
            [0.0, 0.0, 0.5, *q_tilt],  # 0.5 m below target, was 0.7 m away: progress +0.2
            [0.0, 0.0, -0.01, *LEVEL],  # below the floor: crash
            [float("nan"), 0.0, 1.0, *LEVEL],  # non-finite
        ]
    )
    v.qvel.zero_()
    v.action.zero_()
    v.potential[:] = torch.tensor([-0.7, -1.0, -1.0])
    v.episode_length[:] = 5
    env.post_physics()
    r = v.reward.numpy()
    progress0, orientation0 = w * (-0.5 - -0.7), -0.2 * math.sin(0.1)
    assert r[0] == pytest.approx(progress0 + orientation0 + 0.1, abs=1e-6)
    assert r[1] == pytest.approx(w * (-1.01 - -1.0) - 5.0, abs=1e-6)
    assert r[2] == pytest.approx(-5.0) and np.isfinite(r).all()
    np.testing.assert_array_equal(v.done.numpy(), [0, 1, 1])
    np.testing.assert_array_equal(v.time_out.numpy(), [0, 0, 0])
    assert v.potential[0] == pytest.approx(-0.5) and v.episode_length[0] == 6
    # Env 0's running per-term sums (hover: progress, orientation, crash, alive, tilt off); envs 1
    # and 2 were reset (their sums start again at 0).
    np.testing.assert_allclose(v.term_sum[0].numpy(), [progress0, orientation0, 0.0, 0.1, 0.0], atol=1e-6)
    assert not v.term_sum[1:].any()
    s = env.episode_stats()
    assert s["episodes"] == 2 and s["crash_rate"] == 1.0 and s["nan_resets"] == 1
    assert s["episode_return"] == pytest.approx((r[1] + r[2]) / 2, abs=1e-6)
    assert s["Episode_Reward/crash"] == pytest.approx(-5.0)
    assert s["Episode_Reward/progress"] == pytest.approx(w * -0.01 / 2, abs=1e-6)
    assert s["Episode_Reward/alive"] == 0.0 and s["Episode_Reward/orientation"] == 0.0
    assert not any("gate" in k or "lap" in k for k in s), "hover logs no race keys"


def test_masked_reset_changes_only_done_envs():
    env = warpquad.make_env("hover", num_envs=30)
    v = env.view
    v.qpos[:] = torch.tensor([0.0, 0.0, 1.0, *LEVEL])
    v.qvel.zero_()
    v.action.zero_()
    ended = torch.zeros(env.num_envs, dtype=torch.bool)
    ended[::3] = True
    v.qpos[ended, 2] = -0.1  # below the floor: these crash and are reset, the others fly on
    before_q, before_v = v.qpos.clone(), v.qvel.clone()
    env.post_physics()
    changed = (v.qpos != before_q).any(dim=1) | (v.qvel != before_v).any(dim=1)
    assert torch.equal(changed, ended) and torch.equal(v.done.bool(), ended)
    # Every reset lands in the spawn box with a unit quaternion.
    rc = env.cfg.reset
    pos = v.qpos[:, :3]
    assert (pos >= torch.tensor(rc.pos_low)).all() and (pos[ended] <= torch.tensor(rc.pos_high)).all()
    torch.testing.assert_close(v.qpos[:, 3:7].norm(dim=1), torch.ones(env.num_envs))


def test_rng_differs_across_envs_and_repeats_with_seed():
    a = warpquad.make_env("hover", num_envs=16, seed=3)
    b = warpquad.make_env("hover", num_envs=16, seed=3)
    c = warpquad.make_env("hover", num_envs=16, seed=4)
    qa, qb, qc = (e.view.qpos.clone() for e in (a, b, c))
    assert torch.equal(qa, qb)
    assert not torch.equal(qa, qc)
    assert len({tuple(row.tolist()) for row in qa}) == 16  # all envs differ
    # Draws advance: a second reset gives new states, identical again across equal seeds.
    a.reset()
    b.reset()
    assert torch.equal(a.view.qpos, b.view.qpos) and not torch.equal(a.view.qpos, qa)


def test_vecenv_contract(hover_env):
    env = hover_env
    obs, _ = env.reset()
    n = env.num_envs
    assert env.step_dt == pytest.approx(0.02) and env.physics_dt == pytest.approx(0.005)
    assert env.max_episode_length == 400
    assert obs["policy"].shape == (n, 13) and obs["policy"].dtype == torch.float32
    o, r, d, extras = env.step(torch.zeros(n, 4))
    assert r.shape == (n,) and d.shape == (n,) and extras["time_outs"].shape == (n,)
    assert r.dtype == torch.float32
    # Observation layout: position, quaternion (w first), linear velocity, body rates.
    torch.testing.assert_close(o["policy"][:, :7], env.view.qpos)
    torch.testing.assert_close(o["policy"][:, 7:], env.view.qvel)
    # Returned tensors are copies: the next step must not overwrite them.
    o_copy, r_copy = o["policy"].clone(), r.clone()
    log_copy = {k: x.clone() for k, x in extras["log"].items()}
    env.step(torch.rand(n, 4) * 2 - 1)
    assert torch.equal(o["policy"], o_copy) and torch.equal(r, r_copy)
    assert all(torch.equal(extras["log"][k], x) for k, x in log_copy.items())


def test_log_is_the_mean_over_the_episodes_that_ended_in_the_step():
    """extras["log"] holds each step's own episodes (a logger that averages it over an iteration,
    as rsl-rl's does, reports that iteration), and keeps its value through steps where none ended."""
    env = warpquad.make_env("hover", num_envs=8)
    v = env.view
    action = torch.zeros(8, 4)
    action[:, 0] = _hover_action(env)

    def place(crash: list[int], length: int) -> None:
        v.qpos[:] = torch.tensor([0.0, 0.0, 1.0, *LEVEL])
        v.qvel.zero_()
        v.qpos[crash, 2] = -0.5  # below the floor and falling: crash after the substeps
        v.episode_length[:] = length
        v.episode_return[:] = torch.arange(8, dtype=torch.float32)

    place([0, 1], 10)
    _, r, d, ex = env.step(action)
    assert d.tolist() == [1, 1, 0, 0, 0, 0, 0, 0]
    assert float(ex["log"]["crash_rate"]) == 1.0
    assert float(ex["log"]["episode_length"]) == 11.0
    assert float(ex["log"]["episode_return"]) == pytest.approx((0 + 1 + r[0] + r[1]).item() / 2, abs=1e-5)
    place([], 10)  # nothing ends: the log keeps the last step's values
    _, _, d, ex2 = env.step(action)
    assert not d.any() and float(ex2["log"]["crash_rate"]) == 1.0 and float(ex2["log"]["episode_length"]) == 11.0
    place([], 399)  # every env times out
    _, _, d, ex3 = env.step(action)
    assert d.all() and float(ex3["log"]["crash_rate"]) == 0.0 and float(ex3["log"]["episode_length"]) == 400.0
    # episode_stats() covers every episode since its last call: 2 crashes + 8 time-outs.
    s = env.episode_stats()
    assert s["episodes"] == 10 and s["crash_rate"] == pytest.approx(0.2)


def test_time_out_vs_crash(hover_env):
    env = hover_env
    env.reset()
    n = env.num_envs
    half = n // 2
    # Level at rest at the target: a hover action flies the full episode (a time-out).
    env.view.qpos[:] = torch.tensor([0.0, 0.0, 1.0, *LEVEL])
    env.view.qvel.zero_()
    env.episode_length_buf = torch.full((n,), 390, dtype=torch.int32)
    action = torch.zeros(n, 4)
    action[:, 0] = _hover_action(env)
    action[half:, 0] = -1.0  # zero thrust, starting just above the floor: these crash first
    env.view.qpos[half:, 2] = 0.01
    env.episode_stats()
    seen_timeout = torch.zeros(n, dtype=torch.bool)
    seen_crash = torch.zeros(n, dtype=torch.bool)
    for _ in range(10):
        _, r, d, ex = env.step(action)
        seen_timeout |= ex["time_outs"].bool()
        seen_crash |= d.bool() & ~ex["time_outs"].bool()
        assert torch.isfinite(r).all()
    assert seen_timeout[:half].all() and not seen_crash[:half].any()
    assert seen_crash[half:].all() and not seen_timeout[half:].any()
    stats = env.episode_stats()
    assert stats["crash_rate"] == pytest.approx(0.5)
    assert stats["final_distance"] < 0.02  # hovered in place


def test_episode_length_assignment_reaches_kernels(hover_env):
    """rsl-rl's init_at_random_ep_len assigns env.episode_length_buf: the kernels must see it."""
    env = hover_env
    env.reset()
    env.view.qpos[:] = torch.tensor([0.0, 0.0, 1.0, *LEVEL])
    env.view.qvel.zero_()
    env.episode_length_buf = torch.full((env.num_envs,), 399, dtype=torch.int32)
    action = torch.zeros(env.num_envs, 4)
    action[:, 0] = _hover_action(env)
    _, _, d, ex = env.step(action)
    assert ex["time_outs"].all() and d.all()
    assert (env.episode_length_buf == 0).all()  # reset in the same step


def test_nonfinite_action_resets_and_counts(hover_env):
    env = hover_env
    env.reset()
    env.episode_stats()
    action = torch.zeros(env.num_envs, 4)
    action[:5] = float("nan")
    o, r, d, _ = env.step(action)
    assert torch.isfinite(o["policy"]).all() and torch.isfinite(r).all()
    assert d[:5].all()
    assert env.episode_stats()["nan_resets"] == 5


def test_graph_and_eager_agree():
    g = warpquad.make_env("hover", num_envs=8, seed=1)
    e = warpquad.make_env("hover", num_envs=8, seed=1, sim__use_graph=False)
    gen = torch.Generator().manual_seed(0)
    for _ in range(30):
        a = torch.rand(8, 4, generator=gen) * 2 - 1
        og, rg, dg, xg = g.step(a)
        oe, re, de, xe = e.step(a)
        assert torch.equal(og["policy"], oe["policy"]) and torch.equal(rg, re) and torch.equal(dg, de)
        assert all(torch.equal(xg["log"][k], xe["log"][k]) for k in xg["log"])


def test_cartpole_contract():
    env = warpquad.make_env("cartpole", num_envs=4)
    assert env.max_episode_length == 1000 and env.num_actions == 1
    obs = env.get_observations()["policy"]
    assert obs.shape == (4, 4) and obs.abs().max() <= env.cfg.cartpole.reset_noise
    _, r, d, ex = env.step(torch.zeros(4, 1))
    assert torch.equal(r, torch.ones(4)) and not d.any()
    assert torch.equal(env.view.term_sum[:, CartpoleTerm.ALIVE], torch.ones(4))
    assert set(ex["log"]) == {"crash_rate", "episode_return", "episode_length", "nan_resets", "Episode_Reward/alive"}
