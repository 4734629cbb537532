"""CTBR controller kernel: NumPy reference, mixer signs, hover hold."""

from __future__ import annotations

import mujoco_warp as mjw
import numpy as np
import pytest
import torch
import warp as wp

import warpquad
from tests.reference import ctbr, random_unit_quats
from warpquad.control import ControllerConfig


def _run_controller(vehicle, ctrl: ControllerConfig, qpos: np.ndarray, qvel: np.ndarray, action: np.ndarray):
    """One substep of the controller kernel (action decoding, rate loop, mixer)."""
    from warpquad.buffers import PerEnv
    from warpquad.control import ctbr_controller, ctbr_params
    from warpquad.randomize import Airframe, ControllerState
    from warpquad.sim import Shard

    n = qpos.shape[0]
    xfrc = wp.zeros((n, 2), dtype=wp.spatial_vector, device="cpu")
    model = mjw.put_model(vehicle.mjm)
    with wp.ScopedDevice("cpu"):
        rows = {f: (lambda s, f=f: getattr(model, f)) for f in ("body_mass", "body_subtreemass", "body_inertia")}
        airframe = PerEnv(Airframe, n, ones=("thrust_scale", "tau_scale", "kp_scale"), per_shard=rows)
        state = PerEnv(
            ControllerState,
            n,
            shapes={"motor_commands": (4,), "action_history": (1, 4)},
            ones=("thrust_gain",),
            given={"episode_length": wp.zeros(n, dtype=int)},
        )
    shard = Shard(0, n, model, None, True)
    wp.launch(
        ctbr_controller,
        n,
        inputs=[
            ctbr_params(vehicle, ctrl),
            wp.array(qpos.astype(np.float32), device="cpu"),
            wp.array(qvel.astype(np.float32), device="cpu"),
            wp.array(action.astype(np.float32), device="cpu"),
            airframe.view(shard),
            state.view(shard),
        ],
        outputs=[xfrc],
        device="cpu",
    )
    return xfrc.numpy()[:, vehicle.body_id], state.arrays["motor_commands"].numpy()


def test_controller_matches_numpy(cf2):
    rng = np.random.default_rng(0)
    n = 256
    ctrl = ControllerConfig()
    qpos = np.concatenate([rng.uniform(-2, 2, (n, 3)), random_unit_quats(rng, n)], axis=1)
    qvel = rng.uniform(-5, 5, (n, 6))
    action = rng.uniform(-1.3, 1.3, (n, 4))  # beyond [-1, 1] too: the controller clips
    xfrc, motor = _run_controller(cf2, ctrl, qpos, qvel, action)
    for i in range(n):
        cmd, force, torque = ctbr(cf2, ctrl, qpos[i], qvel[i], action[i])
        np.testing.assert_allclose(motor[i], cmd, atol=2e-5)
        np.testing.assert_allclose(xfrc[i, :3], force, atol=1e-5)
        np.testing.assert_allclose(xfrc[i, 3:], torque, atol=1e-7)
    # Some motors saturate at both ends, so the clipping path is exercised.
    assert (motor == 0).any() and (motor == 1).any()


def test_controller_nonfinite_action_is_safe(cf2):
    qpos = np.array([[0, 0, 1, 1, 0, 0, 0]], dtype=float)
    qvel = np.zeros((1, 6))
    xfrc, motor = _run_controller(cf2, ControllerConfig(), qpos, qvel, np.array([[np.nan, 0, 0, 0]]))
    assert np.isfinite(xfrc).all() and np.isfinite(motor).all()


@pytest.fixture(scope="module")
def one_substep_env():
    """Steps of one controller + physics substep (the post-physics kernel changes nothing here:
    level flight at 1 m stays in the box and far from the time limit)."""
    return warpquad.make_env("hover", num_envs=4, sim__substeps=1)


def _place_level(env) -> None:
    env.reset()
    env.view.qpos[:, :3] = torch.tensor([0.0, 0.0, 1.0])
    env.view.qpos[:, 3:7] = torch.tensor([1.0, 0.0, 0.0, 0.0])
    env.view.qvel.zero_()
    env.episode_length_buf = torch.zeros(env.num_envs, dtype=torch.int32)


def _one_physics_step(env, action: list[float]) -> np.ndarray:
    """Level, at rest, one controller + physics substep: returns the new body rates."""
    _place_level(env)
    env.step(torch.tensor([action] * env.num_envs))
    return env.view.qvel[0, 3:6].numpy().copy()


def test_positive_rate_commands_accelerate_positively(one_substep_env):
    for axis in range(3):
        action = [0.0, 0.0, 0.0, 0.0]
        action[1 + axis] = 0.5
        w = _one_physics_step(one_substep_env, action)
        assert w[axis] > 1e-3, f"axis {axis}: {w}"
        others = [w[j] for j in range(3) if j != axis]
        assert max(abs(x) for x in others) < 1e-3 * abs(w[axis]) + 1e-6
        # And the opposite command the opposite way.
        action[1 + axis] = -0.5
        assert _one_physics_step(one_substep_env, action)[axis] < -1e-3


def test_hover_thrust_holds_altitude(one_substep_env):
    """f_des = 1 g with zero rates from rest: drift < 1 cm over 1 s."""
    env = one_substep_env
    _place_level(env)
    lo, hi = env.cfg.controller.f_des_g_range
    a_thrust = 2.0 * (1.0 - lo) / (hi - lo) - 1.0
    action = torch.tensor([[a_thrust, 0.0, 0.0, 0.0]] * env.num_envs)
    start = env.view.qpos[:, :3].clone()
    for _ in range(int(round(1.0 / env.physics_dt))):
        _, _, done, _ = env.step(action)
        assert not done.any()
    drift = (env.view.qpos[:, :3] - start).norm(dim=1).max().item()
    assert drift < 0.01, drift
    v = env.vehicle
    np.testing.assert_allclose(env.motor_commands[0].numpy(), v.mass * v.gravity / (4 * v.max_thrust), rtol=1e-4)
