"""Task kernels and the VecEnv contract: rewards, resets, RNG, time-outs vs crashes, NaN handling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

import warpquad
from warpquad.kernels.hover import hover_task
from warpquad.kernels.stats import NUM_STATS

LEVEL = [1.0, 0.0, 0.0, 0.0]


def _hover_action(env) -> float:
    """Normalized thrust action that commands exactly 1 g."""
    lo, hi = env.cfg.controller.f_des_g_range
    return 2.0 * (1.0 - lo) / (hi - lo) - 1.0


def test_hover_reward_hand_computed():
    """Three hand-built envs: progress + orientation + alive, a crash, and a non-finite state."""
    target = wp.vec3(0.0, 0.0, 1.0)
    q_tilt = [math.cos(0.1), math.sin(0.1), 0.0, 0.0]  # 0.2 rad roll: |q_xyz| = sin(0.1)
    qpos = np.array(
        [
            [0.0, 0.0, 0.5, *q_tilt],  # 0.5 m below target, was 0.7 m away: progress +0.2
            [0.0, 0.0, -0.01, *LEVEL],  # below the floor: crash
            [np.nan, 0.0, 1.0, *LEVEL],  # non-finite
        ],
        dtype=np.float32,
    )
    qvel = np.zeros((3, 6), dtype=np.float32)
    action = np.zeros((3, 4), dtype=np.float32)
    potential = wp.array([-0.7, -1.0, -1.0], dtype=float, device="cpu")
    ep_len = wp.array([5, 5, 5], dtype=int, device="cpu")
    ep_ret = wp.zeros(3, dtype=float, device="cpu")
    dist_sum = wp.zeros(3, dtype=float, device="cpu")
    reward, time_out, done = (wp.zeros(3, dtype=float, device="cpu") for _ in range(3))
    stats = wp.zeros(NUM_STATS, dtype=float, device="cpu")
    wp.launch(
        hover_task,
        3,
        inputs=[
            target,
            wp.vec3(-3.0, -3.0, 0.0),
            wp.vec3(3.0, 3.0, 3.0),
            400,
            1.0,
            -0.2,
            -5.0,
            0.1,
            wp.array(qpos, device="cpu"),
            wp.array(qvel, device="cpu"),
            wp.array(action, device="cpu"),
        ],
        outputs=[potential, ep_len, ep_ret, dist_sum, reward, time_out, done, stats],
        device="cpu",
    )
    r = reward.numpy()
    expected0 = (-0.5 - -0.7) + -0.2 * math.sin(0.1) + 0.1
    assert r[0] == pytest.approx(expected0, abs=1e-6)
    expected1 = (-1.01 - -1.0) + 0.0 - 5.0
    assert r[1] == pytest.approx(expected1, abs=1e-6)
    assert r[2] == pytest.approx(-5.0) and np.isfinite(r).all()
    np.testing.assert_array_equal(done.numpy(), [0, 1, 1])
    np.testing.assert_array_equal(time_out.numpy(), [0, 0, 0])
    assert potential.numpy()[0] == pytest.approx(-0.5)
    s = stats.numpy()
    assert s[0] == 2 and s[1] == 2 and s[7] == 1  # episodes, crashes, nan_resets


def test_masked_reset_changes_only_done_envs(hover_env):
    env = hover_env
    env.reset()
    before_q = env.sim.qpos.clone()
    before_v = env.sim.qvel.clone()
    mask = torch.zeros(env.num_envs)
    mask[::3] = 1.0
    env._done_t.copy_(mask)
    with wp.ScopedDevice("cpu"):
        env._launch_reset(False)
    changed = (env.sim.qpos != before_q).any(dim=1) | (env.sim.qvel != before_v).any(dim=1)
    assert torch.equal(changed, mask.bool())
    # Every reset lands in the spawn box with a unit quaternion.
    rc = env.cfg.reset
    pos = env.sim.qpos[:, :3]
    assert (pos >= torch.tensor(rc.pos_low)).all() and (pos <= torch.tensor(rc.pos_high)).all()
    torch.testing.assert_close(env.sim.qpos[:, 3:7].norm(dim=1), torch.ones(env.num_envs))


def test_rng_differs_across_envs_and_repeats_with_seed():
    a = warpquad.make_env("hover", num_envs=16, seed=3)
    b = warpquad.make_env("hover", num_envs=16, seed=3)
    c = warpquad.make_env("hover", num_envs=16, seed=4)
    qa, qb, qc = (e.sim.qpos.clone() for e in (a, b, c))
    assert torch.equal(qa, qb)
    assert not torch.equal(qa, qc)
    assert len({tuple(row.tolist()) for row in qa}) == 16  # all envs differ
    # Draws advance: a second reset gives new states, identical again across equal seeds.
    a.reset()
    b.reset()
    assert torch.equal(a.sim.qpos, b.sim.qpos) and not torch.equal(a.sim.qpos, qa)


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
    assert all(k.startswith("/") for k in extras["log"])
    # Observation layout: position, quaternion (w first), linear velocity, body rates.
    torch.testing.assert_close(o["policy"][:, :7], env.sim.qpos)
    torch.testing.assert_close(o["policy"][:, 7:], env.sim.qvel)
    # Returned tensors are copies: the next step must not overwrite them.
    o_copy, r_copy = o["policy"].clone(), r.clone()
    env.step(torch.rand(n, 4) * 2 - 1)
    assert torch.equal(o["policy"], o_copy) and torch.equal(r, r_copy)


def test_time_out_vs_crash(hover_env):
    env = hover_env
    env.reset()
    n = env.num_envs
    half = n // 2
    # Level at rest at the target: a hover action flies the full episode (a time-out).
    env.sim.qpos[:] = torch.tensor([0.0, 0.0, 1.0, *LEVEL])
    env.sim.qvel.zero_()
    env.episode_length_buf = torch.full((n,), 390, dtype=torch.int32)
    action = torch.zeros(n, 4)
    action[:, 0] = _hover_action(env)
    action[half:, 0] = -1.0  # zero thrust: these fall and hit the floor first? no: 10 steps is too short
    env.sim.qpos[half:, 2] = 0.01  # start just above the floor instead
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
    env.sim.qpos[:] = torch.tensor([0.0, 0.0, 1.0, *LEVEL])
    env.sim.qvel.zero_()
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
        og, rg, dg, _ = g.step(a)
        oe, re, de, _ = e.step(a)
        assert torch.equal(og["policy"], oe["policy"]) and torch.equal(rg, re) and torch.equal(dg, de)


def test_cartpole_contract():
    env = warpquad.make_env("cartpole", num_envs=4)
    assert env.max_episode_length == 1000 and env.num_actions == 1
    obs = env.get_observations()["policy"]
    assert obs.shape == (4, 4) and obs.abs().max() <= env.cfg.reset.cartpole_noise
    _, r, d, _ = env.step(torch.zeros(4, 1))
    assert torch.equal(r, torch.ones(4)) and not d.any()
