"""Domain randomisation, motor dynamics, drag, action delay and observation noise, each against an
independent reference: MuJoCo C's mj_step on a re-massed model, a NumPy controller, a hand-shifted
action sequence, the closed-form first-order step response."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

import warpquad
from tests.reference import allocation_matrix, quat_to_mat
from warpquad.errors import ConfigError

WIDE = [
    "randomize.mass=[0.8, 1.2]",
    "randomize.inertia=[0.7, 1.3]",
    "randomize.thrust=[0.85, 1.05]",
    "randomize.motor_imbalance=0.03",
    "randomize.motor_tau=[0.5, 2.0]",
    "randomize.kp=[0.8, 1.2]",
    "randomize.drag=[0.0, 0.01]",
    "randomize.com_offset=0.002",
    "randomize.action_delay=[0, 2]",
    "randomize.rate_bias=0.05",
    "controller.motor_dynamics=true",
]


def _env(overrides, n=64, task="hover", seed=0, **kw):
    return warpquad.make_env(task, num_envs=n, device="cpu", overrides=[f"seed={seed}", *overrides], **kw)


def _drawn(env) -> dict[str, np.ndarray]:
    v = env.view
    b = env.vehicle.body_id
    return {
        "mass": v.body_mass[:, b].numpy().copy(),
        "inertia": v.body_inertia[:, b].numpy().copy(),
        "thrust": v.thrust_scale.numpy().copy(),
        "tau": v.tau_scale.numpy().copy(),
        "kp": v.kp_scale.numpy().copy(),
        "drag": v.drag.numpy().copy(),
        "com": v.com_offset.numpy().copy(),
        "bias": v.rate_bias.numpy().copy(),
        "delay": v.action_delay.numpy().copy(),
    }


def test_randomized_fields_in_range_per_env_resampled_and_seeded():
    env = _env(WIDE)
    m0, j0 = env.vehicle.mass, env.vehicle.inertia
    a = _drawn(env)
    ranges = {
        "mass": (0.8 * m0, 1.2 * m0),
        "thrust": (0.85 * 0.97, 1.05 * 1.03),
        "tau": (0.5, 2.0),
        "kp": (0.8, 1.2),
        "drag": (0.0, 0.01),
        "com": (-0.002, 0.002),
        "bias": (-0.05, 0.05),
        "delay": (0, 2),
    }
    for k, (lo, hi) in ranges.items():
        assert a[k].min() >= lo - 1e-9 and a[k].max() <= hi + 1e-9, k
        assert np.unique(np.round(a[k], 7)).size > 1, f"{k} must differ per env"
    # One thrust scale per vehicle, its motors within the imbalance of each other.
    spread = a["thrust"].max(1) / a["thrust"].min(1)
    assert spread.max() <= 1.03 / 0.97 + 1e-6 and spread.max() > 1.01
    ratio = a["inertia"] / j0
    assert ratio.min() >= 0.7 - 1e-6 and ratio.max() <= 1.3 + 1e-6
    assert set(np.unique(a["delay"])) == {0, 1, 2}
    # The world body's subtree mass follows (MuJoCo's subtree_com depends on it).
    sub = env.sim.model.body_subtreemass.numpy()
    np.testing.assert_allclose(sub[:, 0], a["mass"] + (float(env.vehicle.mjm.body_subtreemass[0]) - m0), rtol=1e-6)

    # A reset redraws every env; the same seed draws the same vehicles.
    env.reset()
    b = _drawn(env)
    assert all(not np.array_equal(a[k], b[k]) for k in a if k != "delay")
    again = _drawn(_env(WIDE))
    for k in a:
        np.testing.assert_array_equal(a[k], again[k])
    other = _drawn(_env(WIDE, seed=1))
    assert not np.array_equal(a["mass"], other["mass"])


def test_nominal_config_draws_nothing_and_keeps_the_recipe_trajectory():
    """Defaults: no per-world model rows, the recipe's state after 20 steps equals an env with
    every range collapsed to its nominal value written out explicitly."""
    base = _env([])
    assert base.sim.model.body_mass.shape[0] == 1
    explicit = _env(["randomize.mass=[1.0, 1.0]", "randomize.action_delay=[0, 0]", "randomize.drag=[0.0, 0.0]"])
    torch.manual_seed(0)
    acts = torch.rand(20, 64, 4) * 2 - 1
    for e in (base, explicit):
        e.reset()
        for t in range(20):
            e.step(acts[t])
    np.testing.assert_array_equal(base.view.qpos.numpy(), explicit.view.qpos.numpy())


def test_mass_and_inertia_act_like_mujoco_c():
    """Per-world masses and inertias in mujoco-warp: the same wrenches move each world as mj_step
    moves a MuJoCo C model holding that world's mass and inertia (mj_setConst for the derived
    subtree masses)."""
    n = 6
    env = _env(["randomize.mass=[0.6, 1.4]", "randomize.inertia=[0.5, 1.5]", "sim.cpu_threads=1"], n=n)
    drawn = _drawn(env)
    b = env.vehicle.body_id
    torch.manual_seed(1)
    action = torch.rand(n, 4) * 0.6 - 0.3
    qpos0 = env.view.qpos.numpy().astype(np.float64).copy()
    qvel0 = env.view.qvel.numpy().astype(np.float64).copy()
    env.step(action)  # 4 substeps; no episode ends in 0.02 s
    # The wrench the controller applied in the last substep is in xfrc_applied; rebuild each
    # substep's wrench with a NumPy controller, re-deriving it from the C state.
    from tests.reference import ctbr

    cfg = env.cfg
    for i in range(n):
        mjm = env.vehicle.mjm.__copy__()
        mjm.opt.timestep = cfg.sim.physics_dt
        mjm.body_mass[b] = drawn["mass"][i]
        mjm.body_inertia[b] = drawn["inertia"][i]
        d = mujoco.MjData(mjm)
        mujoco.mj_setConst(mjm, d)
        d.qpos[:], d.qvel[:] = qpos0[i], qvel0[i]
        for _ in range(cfg.sim.substeps):
            _, f, tau = ctbr(env.vehicle, cfg.controller, d.qpos, d.qvel, action[i].numpy().astype(np.float64))
            d.xfrc_applied[b] = np.concatenate([f, tau])
            mujoco.mj_step(mjm, d)
        np.testing.assert_allclose(env.view.qpos[i].numpy(), d.qpos, atol=2e-5)
        np.testing.assert_allclose(env.view.qvel[i].numpy(), d.qvel, atol=2e-3)
    # And the masses really differ enough to matter: the same action accelerates them differently.
    dv = env.view.qvel[:, 2].numpy() - qvel0[:, 2]
    assert np.ptp(dv) > 1e-3


def test_airframe_wrench_matches_numpy():
    """Thrust scales, CoM offset, drag and gyro bias in the controller, against a NumPy rebuild."""
    n = 16
    env = _env(
        [
            "randomize.thrust=[0.7, 1.1]",
            "randomize.com_offset=0.005",
            "randomize.drag=[0.01, 0.05]",
            "randomize.rate_bias=0.3",
            "randomize.kp=[0.5, 1.5]",
        ],
        n=n,
    )
    v = env.view
    rng = np.random.default_rng(3)
    v.qvel[:] = torch.tensor(rng.uniform(-2, 2, (n, 6)), dtype=torch.float32)
    action = torch.tensor(rng.uniform(-0.5, 0.5, (n, 4)), dtype=torch.float32)
    v.action[:] = action
    qpos, qvel = v.qpos.numpy().astype(np.float64), v.qvel.numpy().astype(np.float64)
    env._launch_control(env.sim.whole)
    xfrc = env.sim.data.xfrc_applied.numpy()[:, env.vehicle.body_id]
    veh, c = env.vehicle, env.cfg.controller
    alloc = allocation_matrix(veh.arm_xy[0], veh.yaw_torque_coeff, veh.arm_xy[1])
    for i in range(n):
        a = np.clip(action[i].numpy(), -1, 1)
        lo, hi = c.f_des_g_range
        thrust = (lo + 0.5 * (a[0] + 1) * (hi - lo)) * veh.gravity * veh.mass
        w = qvel[i, 3:] + v.rate_bias[i].numpy()
        u = np.array(c.kp) * v.kp_scale[i].item() * (a[1:] * np.array(c.rate_limit_rad_s) - w) + np.cross(
            w, veh.inertia * w
        )
        cmd = np.clip(np.linalg.solve(alloc, [thrust, *u]) / veh.max_thrust, 0, 1)
        t = cmd * veh.max_thrust * v.thrust_scale[i].numpy()
        wrench = alloc @ t
        f_body = np.array([0.0, 0.0, wrench[0]])
        tau_body = wrench[1:] - np.cross(v.com_offset[i].numpy(), f_body)
        rot = quat_to_mat(qpos[i, 3:7])
        f_body = f_body - v.drag[i].numpy() * (rot.T @ qvel[i, :3])
        np.testing.assert_allclose(xfrc[i, :3], rot @ f_body, rtol=2e-4, atol=1e-7)
        np.testing.assert_allclose(xfrc[i, 3:], rot @ tau_body, rtol=2e-4, atol=1e-9)


def test_motor_speed_is_a_first_order_lag():
    """A step in the thrust command: the rotor speed follows s_k = s* + (s0 - s*) exp(-k dt / tau)."""
    env = _env(["controller.motor_dynamics=true", "randomize.motor_tau=[1.5, 1.5]", "randomize.thrust=[1.0, 1.0]"], n=4)
    tau = env.vehicle.motor_tau * 1.5
    assert tau > 0
    v = env.view
    s0 = v.motor_speed[0, 0].item()
    np.testing.assert_allclose(
        s0, np.sqrt(env.vehicle.mass * env.vehicle.gravity / (4 * env.vehicle.max_thrust)), rtol=1e-6
    )
    v.qvel.zero_()
    v.action[:] = torch.tensor([1.0, 0.0, 0.0, 0.0])  # full collective, no rates: the same command on every motor
    dt = env.cfg.sim.physics_dt
    for k in range(1, 6):
        env._launch_control(env.sim.whole)
        target = np.sqrt(v.motor_commands[0].numpy().astype(np.float64))
        np.testing.assert_allclose(
            target, np.sqrt(2.0 * env.vehicle.mass * env.vehicle.gravity / (4 * env.vehicle.max_thrust)), rtol=1e-5
        )
        expected = target + (s0 - target) * np.exp(-k * dt / tau)
        np.testing.assert_allclose(v.motor_speed[0].numpy(), expected, rtol=1e-5)
    # And the wrench is the lagged thrust, not the command.
    f = np.linalg.norm(env.sim.data.xfrc_applied.numpy()[0, env.vehicle.body_id, :3])
    np.testing.assert_allclose(f, 4 * env.vehicle.max_thrust * expected**2, rtol=1e-5)


def test_action_reaches_the_motors_exactly_n_steps_late():
    """Delay 2 fed a_0, a_1, ... flies exactly as no delay fed 0, 0, a_0, a_1, ...: the same motor
    commands every step, bit for bit (the spawn state is drawn before the delay)."""
    n, steps, d = 8, 30, 2
    late = _env([f"randomize.action_delay=[{d}, {d}]", "termination.episode_length_s=10"], n=n)
    now = _env(["termination.episode_length_s=10"], n=n)
    assert (late.view.action_delay == d).all()
    torch.manual_seed(2)
    acts = torch.rand(steps, n, 4) * 0.4 - 0.2
    shifted = torch.cat([torch.zeros(d, n, 4), acts[:-d]])
    np.testing.assert_array_equal(late.view.qpos.numpy(), now.view.qpos.numpy())
    for t in range(steps):
        late.step(acts[t])
        now.step(shifted[t])
        np.testing.assert_array_equal(late.view.motor_commands.numpy(), now.view.motor_commands.numpy())
        np.testing.assert_array_equal(late.view.qpos.numpy(), now.view.qpos.numpy())
    assert late.view.motor_commands.std() > 0


def test_observation_noise_and_rate_bias():
    n = 512
    clean = _env([], n=n)
    noisy = _env(["randomize.obs_noise.position=0.1", "randomize.obs_noise.rates=0.2", "randomize.rate_bias=0.5"], n=n)
    o = noisy.view.obs.numpy()
    q = noisy.view.qpos.numpy()
    w = noisy.view.qvel.numpy()[:, 3:]
    pos_err = o[:, :3] - q[:, :3]
    assert 0.08 < pos_err.std() < 0.12 and abs(pos_err.mean()) < 0.02
    rate_err = o[:, 10:13] - w - noisy.view.rate_bias.numpy()
    assert 0.17 < rate_err.std() < 0.23
    np.testing.assert_allclose(o[:, 3:10], np.concatenate([q[:, 3:], noisy.view.qvel.numpy()[:, :3]], 1), atol=1e-7)
    # The noise is fresh every step; without it the observation is the state.
    first = noisy.view.obs.clone()
    noisy.post_physics()
    assert not torch.equal(first[:, :3] - noisy.view.qpos[:, :3], noisy.view.obs[:, :3] - noisy.view.qpos[:, :3])
    np.testing.assert_array_equal(clean.view.obs.numpy()[:, :7], clean.view.qpos.numpy())


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("randomize.mass=[1.2, 0.8]", "randomize.mass"),
        ("randomize.action_delay=[0, -1]", "randomize.action_delay"),
        ("randomize.obs_noise.position=-1", "randomize.obs_noise.position"),
        ("randomize.wind=1", "randomize.wind"),
    ],
)
def test_bad_randomize_values_name_the_key(override, message):
    with pytest.raises(ConfigError, match=message):
        _env([override], n=4)


def test_thrust_adaptation_learns_each_vehicle_and_holds_hover():
    """With `controller.thrust_adaptation_tau` the hover action (1 g) holds a heavier, lighter or
    weaker vehicle: each env's estimate converges to its thrust scale over its mass scale (the
    hand-derived ratio of the specific force bought per commanded newton), and the vertical speed
    stops changing. Without it the same action accelerates them by (ratio - 1) g."""
    over = ["randomize.mass=[0.8, 1.2]", "randomize.thrust=[0.85, 1.1]", "randomize.motor_imbalance=0.0"]
    fly = {}
    for tau in (0.0, 0.1):
        env = _env([*over, f"controller.thrust_adaptation_tau={tau}"], n=16)
        v, b = env.view, env.vehicle.body_id
        ratio = v.thrust_scale[:, 0].numpy() / (v.body_mass[:, b].numpy() / env.vehicle.mass)
        assert ratio.min() < 0.85 and ratio.max() > 1.15  # the draws cover weak and strong vehicles
        np.testing.assert_allclose(v.thrust_gain.numpy(), 1.0)  # every reset starts from nominal
        # Level and at rest in the middle of the box, so that no env drifts out while it adapts.
        v.qpos[:, :7] = torch.tensor([0.0, 0.0, 1.5, 1.0, 0.0, 0.0, 0.0])
        v.qvel.zero_()
        zero = torch.zeros(env.num_envs, 4)
        vz = []
        for _ in range(30):  # 0.6 s at 50 Hz
            env.step(zero)
            vz.append(v.qvel[:, 2].numpy().copy())
        assert (v.episode_length.numpy() == 30).all()  # no env was reset on the way
        fly[tau] = (np.array(vz), ratio, v.thrust_gain.numpy().copy())
    vz, ratio, gain = fly[0.1]
    np.testing.assert_allclose(gain, ratio, rtol=0.02)
    accel = (vz[-1] - vz[-11]) / 0.2  # m/s^2 over the last 0.2 s
    assert np.abs(accel).max() < 0.1
    vz0, ratio0, gain0 = fly[0.0]
    np.testing.assert_allclose(gain0, 1.0)  # off: never updated
    accel0 = (vz0[-1] - vz0[-11]) / 0.2
    np.testing.assert_allclose(accel0, (ratio0 - 1.0) * env.vehicle.gravity, atol=0.15)


def test_randomized_fields_are_drawn_independently():
    """Each field (and each axis) gets its own draw: across 2,048 vehicles the draws of mass,
    inertia axes, thrust, motor tau, gain and drag axes are uncorrelated. (Draws made inside a
    `wp.func` helper once reused one number for mass, inertia and thrust.)"""
    d = _drawn(_env(WIDE, n=2048))
    cols = {
        "mass": d["mass"],
        "inertia_x": d["inertia"][:, 0],
        "inertia_y": d["inertia"][:, 1],
        "inertia_z": d["inertia"][:, 2],
        "thrust": d["thrust"].mean(axis=1),
        "tau": d["tau"],
        "kp": d["kp"],
        "drag_x": d["drag"][:, 0],
        "drag_y": d["drag"][:, 1],
        "com_x": d["com"][:, 0],
        "bias_x": d["bias"][:, 0],
    }
    names = list(cols)
    corr = np.corrcoef(np.stack([cols[k] for k in names]))
    off = np.abs(corr - np.eye(len(names)))
    i, j = np.unravel_index(off.argmax(), off.shape)
    assert off.max() < 0.1, f"{names[i]} and {names[j]} correlate: {corr[i, j]:.3f}"
