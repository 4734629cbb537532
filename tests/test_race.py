"""Racing: track loading/validation, the gate reward kernel, random start gates, observations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import warpquad
from warpquad.errors import ConfigError
from warpquad.tracks import load_track

LEVEL = [1.0, 0.0, 0.0, 0.0]


def test_circle_track_matches_recipe():
    t = load_track("circle")
    assert len(t.gates) == 8 and t.loop
    for k, g in enumerate(t.gates):
        th = math.radians(45 * k)
        np.testing.assert_allclose(
            g.position, [3 * math.cos(th), 3 * math.sin(th), 1.5 + 0.5 * math.sin(2 * th)], atol=1e-5
        )
        # Facing the counter-clockwise tangent: the gate's x axis is (-sin th, cos th, 0).
        w, x, y, z = g.quat
        x_axis = [1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)]
        np.testing.assert_allclose(x_axis, [-math.sin(th), math.cos(th), 0.0], atol=1e-5)


def test_split_s_track():
    t = load_track("split_s")
    assert len(t.gates) == 7
    assert t.gates[3].position[:2] == t.gates[4].position[:2]  # the split-S dive
    assert t.world_low == [-10.0, -8.0, 0.05] and t.world_high == [14.0, 9.0, 6.0]


GOOD = """
gates:
  - {position: [0, 0, 1], quat: [1, 0, 0, 0], size: [1, 1]}
  - {position: [2, 0, 1], quat: [1, 0, 0, 0], size: [1, 1]}
"""


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("gates:\n  - {position: [0, 0, 1]}\n", "at least 2 gates"),
        (GOOD.replace("[2, 0, 1]", "[2, .nan, 1]"), "must be finite"),
        (
            GOOD.replace(
                "quat: [1, 0, 0, 0], size: [1, 1]}\n  - {position: [2",
                "quat: [0, 0, 0, 0], size: [1, 1]}\n  - {position: [2",
            ),
            "zero-norm quaternion",
        ),
        (GOOD.replace("size: [1, 1]}\n  - {position: [2", "size: [1, -1]}\n  - {position: [2"), "must be positive"),
        (GOOD + "speed_limit: 3\n", "unknown config key 'track.speed_limit'"),
        (GOOD.replace("position: [2, 0, 1]", "position: [2, 0]"), "needs 3 numbers"),
        ("gates: [[\n", "malformed YAML"),
    ],
)
def test_loader_rejects_malformed_tracks(tmp_path, text, message):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=message):
        load_track(str(p))
    load_track(str(_write(tmp_path, GOOD)))  # and the good one loads


def _write(tmp_path, text):
    p = tmp_path / "good.yaml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def race_env():
    return warpquad.make_env("race_circle", num_envs=64, device="cpu")


def _place(env, pos, vel=(0.0, 0.0, 0.0)):
    env.view.qpos[:] = torch.tensor([*pos, *LEVEL])
    env.view.qvel.zero_()
    env.view.qvel[:, :3] = torch.tensor(vel)


def test_gate_pass_advances_once_without_progress_jump(race_env):
    env = race_env
    env.reset()
    gates = np.array([g.position for g in env.track.gates])
    # Target gate 1 for every env, drone 0.2 m short of it, moving towards it.
    env.target_gate[:] = 1
    start = gates[1] + np.array([0.2, 0.0, 0.0])
    _place(env, start)
    env.view.potential[:] = -0.2
    env.view.episode_length.zero_()
    env.view.gates_passed.zero_()
    lo, hi = env.cfg.controller.f_des_g_range
    hover = 2.0 * (1.0 - lo) / (hi - lo) - 1.0
    action = torch.tensor([[hover, 0.0, 0.0, 0.0]]).repeat(env.num_envs, 1)
    obs, r, d, _ = env.step(action)
    pos = env.view.qpos[:, :3].numpy()
    # Passed (within 0.5 m): bonus once, target advanced to gate 2, observation shows gate 2.
    assert (env.target_gate == 2).all() and (env.gates_passed == 1).all()
    np.testing.assert_allclose(obs["policy"][:, 13:16].numpy(), np.tile(gates[2], (env.num_envs, 1)), atol=1e-6)
    d_old = np.linalg.norm(pos - gates[1], axis=1)
    expected = (-d_old - -0.2) - 0.0 + env.cfg.reward.gate_bonus + env.cfg.reward.alive
    np.testing.assert_allclose(r.numpy(), expected, atol=1e-4)
    # The potential now refers to gate 2: the next step's progress is small, not a jump.
    _, r2, _, _ = env.step(action)
    assert (env.gates_passed == 1).all(), "a pass is counted exactly once"
    d_new = np.linalg.norm(pos - gates[2], axis=1)
    assert d_new.min() > 1.0  # a naive potential would jump by ~ -d_new here
    assert np.abs(r2.numpy() - env.cfg.reward.alive).max() < 0.05


def test_random_start_gates_cover_every_gate():
    env = warpquad.make_env("race_circle", num_envs=512, device="cpu", race__start_pose_prob=0.0)
    targets = env.target_gate.numpy()
    assert set(targets.tolist()) == set(range(env.num_gates))
    gates = np.array([g.position for g in env.track.gates])
    start = (targets - 1) % env.num_gates
    dist = np.linalg.norm(env.view.qpos[:, :3].numpy() - gates[start], axis=1)
    assert dist.max() <= math.sqrt(3) * env.cfg.race.spawn_pos_noise + 1e-5


def test_fixed_start_uses_track_start_pose():
    env = warpquad.make_env("race_circle", num_envs=16, device="cpu", race__start_gate="fixed")
    assert (env.target_gate == 0).all()
    np.testing.assert_allclose(
        env.view.qpos[:, :3].numpy(),
        np.tile(env.track.start_position, (16, 1)),
        atol=env.cfg.race.spawn_pos_noise + 1e-6,
    )


def test_observation_extensions():
    env = warpquad.make_env(
        "race_circle",
        num_envs=8,
        race__obs_relative_gate=True,
        race__obs_next_next_gate=True,
        race__obs_gate_orientation=True,
    )
    obs = env.get_observations()["policy"].numpy()
    assert obs.shape == (8, 23)
    gates = np.array([g.position for g in env.track.gates])
    quats = np.array([g.quat for g in env.track.gates])
    t = env.target_gate.numpy()
    pos = env.view.qpos[:, :3].numpy()
    np.testing.assert_allclose(obs[:, 13:16], gates[t] - pos, atol=1e-5)
    np.testing.assert_allclose(obs[:, 16:19], gates[(t + 1) % 8] - pos, atol=1e-5)
    np.testing.assert_allclose(obs[:, 19:23], quats[t], atol=1e-6)


def test_crash_ends_episode_and_counts_gates(race_env):
    env = race_env
    env.reset()
    env.episode_stats()
    _place(env, [0.0, 0.0, -0.1])  # below the floor
    env.view.gates_passed.fill_(3)
    _, r, d, ex = env.step(torch.zeros(env.num_envs, 4))
    assert d.all() and not ex["time_outs"].any()
    assert (env.episode_gates == 3).all() and (env.gates_passed == 0).all()
    logged = {k: float(v) for k, v in ex["log"].items()}
    assert logged["gates_passed_mean"] == 3.0 and logged["crash_rate"] == 1.0
    assert logged["lap_time_best_s"] == 0.0  # no lap completed (yet: the log starts at 0)
    assert logged["Episode_Reward/crash"] == env.cfg.reward.crash
    s = env.episode_stats()
    assert s["crash_rate"] == 1.0 and s["gates_passed_mean"] == 3.0


def test_lap_is_timed_when_the_last_gate_of_a_lap_is_passed(race_env):
    env = race_env
    env.reset()
    env.episode_stats()
    gates = np.array([g.position for g in env.track.gates])
    env.target_gate[:] = 3
    _place(env, gates[3] + np.array([0.0, 0.0, 0.1]))
    env.view.potential.fill_(-0.1)
    env.view.gates_passed.fill_(env.num_gates - 1)  # this pass completes a lap
    env.view.lap_start.zero_()
    env.episode_length_buf = torch.full((env.num_envs,), 99, dtype=torch.int32)
    lo, hi = env.cfg.controller.f_des_g_range
    action = torch.tensor([[2.0 * (1.0 - lo) / (hi - lo) - 1.0, 0.0, 0.0, 0.0]]).repeat(env.num_envs, 1)
    _, _, _, ex = env.step(action)
    assert (env.gates_passed == env.num_gates).all()
    # 100 policy steps since the episode (and so the lap) started: 2.0 s.
    assert float(ex["log"]["lap_time_best_s"]) == pytest.approx(100 * env.step_dt)
    s = env.episode_stats()
    assert s["laps_completed"] == env.num_envs and s["lap_time_mean_s"] == pytest.approx(2.0)


def test_start_pose_share_of_random_starts():
    """race.start_pose_prob: that share of random-start resets take off from the track's start pose."""
    env = warpquad.make_env("race_circle", num_envs=2000, race__start_pose_prob=0.25)
    start = np.array(env.track.start_position)
    near_start = np.linalg.norm(env.view.qpos[:, :3].numpy() - start, axis=1) <= math.sqrt(3) * 0.1 + 1e-5
    share = near_start.mean()
    assert 0.21 < share < 0.29, share
    assert (env.target_gate.numpy()[near_start] == 0).all()  # a take-off flies to gate 0 first
    # The others start at a gate and target the next one, as without the option.
    gates = np.array([g.position for g in env.track.gates])
    t = env.target_gate.numpy()[~near_start]
    at_gate = np.linalg.norm(env.view.qpos[~near_start, :3].numpy() - gates[(t - 1) % 8], axis=1)
    assert at_gate.max() <= math.sqrt(3) * 0.1 + 1e-5


def test_body_rate_penalty_is_the_weighted_rate_norm():
    """The reward of a spinning drone differs from the same env without the penalty by exactly
    w |omega| of the state after the step, and the term has its own per-episode log (as every
    term of the reward section has, weighted or not)."""
    rewards, rates = [], []
    for w in (0.0, -0.1):
        env = warpquad.make_env("race_circle", num_envs=16, device="cpu", reward__body_rate=w)
        env.reset()
        _place(env, (0.0, 0.0, 1.5))
        env.view.qvel[:, 3:6] = torch.linspace(0.5, 3.0, 16)[:, None] * torch.tensor([1.0, -2.0, 0.5])
        env.view.potential[:] = -float(np.linalg.norm(env.track.gates[0].position - np.array([0.0, 0.0, 1.5])))
        env.target_gate[:] = 0
        _, r, _, _ = env.step(torch.zeros(16, 4))
        rewards.append(r.numpy().copy())
        rates.append(np.linalg.norm(env.view.qvel[:, 3:6].numpy(), axis=1))
        keys = {m.key for m in env.metrics}
        assert "Episode_Reward/body_rate" in keys
    np.testing.assert_allclose(rates[0], rates[1], atol=1e-6)
    assert rates[1].min() > 0.3
    np.testing.assert_allclose(rewards[1] - rewards[0], -0.1 * rates[1], atol=1e-5)


def _step_toward_gate_0(
    env, start: np.ndarray, quats: np.ndarray, vel: np.ndarray | None = None, phi: np.ndarray | None = None
):
    """Reset `env`, place its drones at `start` (world) with attitudes `quats` (w, x, y, z) and linear
    velocity `vel` (zero if None), target gate 0 with its potential (`phi`; None: -|start - gate|),
    and take one zero-action step: the step's rewards."""
    gate = np.array(env.track.gates[0].position)
    env.reset()
    env.view.qpos[:] = torch.tensor(np.concatenate([start, quats], axis=1), dtype=torch.float32)
    env.view.qvel.zero_()
    if vel is not None:
        env.view.qvel[:, :3] = torch.tensor(vel, dtype=torch.float32)
    if env.plane_gates:
        env.view.prev_pos[:] = torch.tensor(start, dtype=torch.float32)
    if phi is None:
        phi = -np.linalg.norm(start - gate, axis=1)
    env.view.potential[:] = torch.tensor(phi)
    env.target_gate[:] = 0
    _, r, dones, _ = env.step(torch.zeros(len(start), 4))
    assert not dones.any()
    return r.numpy().copy()


def _gate_frame(quat) -> np.ndarray:
    """The gate's rotation from MuJoCo's mju_quat2Mat (columns: its axes in the world)."""
    import mujoco

    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.array(quat, dtype=np.float64))
    return rot.reshape(3, 3)


def test_gate_axis_penalty_against_a_numpy_rederivation():
    """reward.gate_axis pays w f^2 (1 - exp(-d_n^2 / 2v)) of the post-step position in the target
    gate's frame (from MuJoCo's mju_quat2Mat of the track's quaternion): 0 on the axis and beyond
    race.gate_axis_range from the plane, the same on both sides of the plane."""
    # Target gate 0 of the circle (1 m opening); drones at points given in the gate's frame.
    local = np.array(
        [[-1.0, 0.3, 0.1], [-0.5, 0.0, 0.0], [-2.0, -0.6, 0.3], [-3.5, 0.5, 0.0], [1.0, 0.4, 0.0], [-0.3, 0.45, -0.2]]
    )
    gate = load_track("circle").gates[0]
    rot = _gate_frame(gate.quat)
    n = 12
    start = np.array(gate.position) + local[np.arange(n) % len(local)] @ rot.T
    w, reach = -0.3, 2.5
    rewards, after = [], []
    for weight in (0.0, w):
        env = warpquad.make_env(
            "race_circle_plane", num_envs=n, device="cpu", reward__gate_axis=weight, race__gate_axis_range=reach
        )
        rewards.append(_step_toward_gate_0(env, start, np.tile(LEVEL, (n, 1))))
        after.append(env.view.qpos[:, :3].numpy().astype(np.float64))
        assert "Episode_Reward/gate_axis" in {m.key for m in env.metrics}
    np.testing.assert_allclose(after[0], after[1], atol=1e-6)
    x = (after[1] - np.array(gate.position)) @ rot  # gate-frame coordinates
    f = np.maximum(1.0 - np.abs(x[:, 0]) / reach, 0.0)
    v = np.maximum((1.0 - f) * 1.0 / 6.0, 0.05)
    expected = w * f**2 * (1.0 - np.exp(-0.5 * (x[:, 1] ** 2 + x[:, 2] ** 2) / v))
    np.testing.assert_allclose(rewards[1] - rewards[0], expected, atol=2e-6)
    assert abs(expected[3]) < 1e-9 and abs(expected[1]) < 1e-4  # beyond reach, on the axis
    assert expected[5] < expected[0] < expected[2] < -1e-3  # off the axis near the plane costs most


def test_progress_lateral_scales_the_offset_off_the_gate_axis():
    """race.progress_lateral = k: the progress potential is -|(x, k y, z)| of the drone's offset in
    the target gate's frame, at the spawn and over a step, so closing on the axis from the side pays
    more than flying at the centre; k = 1 is the recipe's -|p - centre|."""
    # Target gate 0 of the circle; drones at gate-frame offsets, each moving 4 m/s toward the axis
    # line (-y) or toward the gate (+x), one level step.
    local = np.array([[-2.0, 1.5, 0.2], [-1.0, 0.0, 0.0], [-3.0, -2.0, 0.5], [-1.5, 0.8, -0.3]])
    dirs = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    gate = load_track("circle").gates[0]
    rot = _gate_frame(gate.quat)
    n = 8
    x0 = local[np.arange(n) % len(local)]
    start = np.array(gate.position) + x0 @ rot.T
    vel = 4.0 * dirs[np.arange(n) % len(dirs)] @ rot.T

    def phi(x: np.ndarray, k: float) -> np.ndarray:
        return -np.linalg.norm(x * np.array([1.0, k, 1.0]), axis=1)

    k = 3.0
    rewards, after = {}, {}
    for scale in (1.0, k):
        env = warpquad.make_env("race_circle_plane", num_envs=n, device="cpu", race__progress_lateral=scale)
        rewards[scale] = _step_toward_gate_0(env, start, np.tile(LEVEL, (n, 1)), vel, phi(x0, scale))
        after[scale] = env.view.qpos[:, :3].numpy().astype(np.float64)
    np.testing.assert_allclose(after[1.0], after[k], atol=1e-6)
    x1 = (after[k] - np.array(gate.position)) @ rot
    w = env.cfg.reward.progress
    expected = w * ((phi(x1, k) - phi(x0, k)) - (phi(x1, 1.0) - phi(x0, 1.0)))
    np.testing.assert_allclose(rewards[k] - rewards[1.0], expected, atol=2e-5)
    gain = rewards[k] - rewards[1.0]
    assert gain[0] > 0.05 and gain[3] > 0.05  # toward the axis line from the side: more than at k = 1
    assert abs(gain[1]) < 1e-5  # on the axis, k changes nothing

    # The spawn's potential, on each env's target gate.
    env.reset()
    pos = env.view.qpos[:, :3].numpy().astype(np.float64)
    gates = env.track.gates
    targets = env.target_gate.tolist()
    x = np.stack([(pos[i] - np.array(gates[t].position)) @ _gate_frame(gates[t].quat) for i, t in enumerate(targets)])
    np.testing.assert_allclose(env.view.potential.numpy(), phi(x, k), atol=1e-5)


def test_progress_lateral_below_one_is_a_config_error():
    with pytest.raises(ConfigError, match="progress_lateral"):
        warpquad.make_env("race_circle_plane", num_envs=4, device="cpu", race__progress_lateral=0.5)


@pytest.mark.parametrize("mode", ["plane", "sphere"])
def test_gate_centre_pays_the_pass_margin(mode):
    """reward.gate_centre pays w (1 - max(|y| / (w/2), |z| / (h/2))) of the point where a hand-made
    straight flight crosses gate 0 of the circle (1 m opening), or w (1 - d / gate_radius) of a
    sphere pass, once, on the step of the pass, and nothing on a step without one."""
    # Drones 0.05 m before the plane at gate-frame offsets (y, z), flying 5 m/s along the gate's axis:
    # a crossing in a substep's test; the fourth starts 0.09 m back, a crossing in the step's last
    # segment; the last one starts 1 m back and passes nothing in one 0.02 s step.
    local = np.array([[-0.05, 0.0, 0.0], [-0.05, 0.25, 0.0], [-0.05, 0.1, -0.4], [-0.09, -0.3, 0.3], [-1.0, 0.1, 0.0]])
    gate = load_track("circle").gates[0]
    rot = _gate_frame(gate.quat)
    n = len(local)
    start = np.array(gate.position) + local @ rot.T
    vel = np.tile(rot @ np.array([5.0, 0.0, 0.0]), (n, 1))
    w = 2.0
    rewards, passed, after = [], [], []
    for weight in (0.0, w):
        env = warpquad.make_env(
            "race_circle_plane" if mode == "plane" else "race_circle",
            num_envs=n,
            device="cpu",
            reward__gate_centre=weight,
        )
        rewards.append(_step_toward_gate_0(env, start, np.tile(LEVEL, (n, 1)), vel))
        passed.append(env.target_gate.numpy().copy())
        after.append(env.view.qpos[:, :3].numpy().astype(np.float64))
        assert "Episode_Reward/gate_centre" in {m.key for m in env.metrics}
    np.testing.assert_allclose(after[0], after[1], atol=1e-6)
    x = (after[1] - np.array(gate.position)) @ rot  # gate-frame coordinates after the step
    if mode == "plane":
        np.testing.assert_array_equal(passed[1], [1, 1, 1, 1, 0])
        # Where the straight segment start -> after meets x = 0 (gravity bends it by ~1 mm).
        t = local[:, 0] / (local[:, 0] - x[:, 0])
        yz = local[:, 1:] + t[:, None] * (x[:, 1:] - local[:, 1:])
        margin = 1.0 - np.max(np.abs(yz) / 0.5, axis=1)
        np.testing.assert_allclose(margin[:4], [1.0, 0.5, 0.2, 0.4], atol=0.02)
    else:
        d = np.linalg.norm(x, axis=1)
        assert (passed[1][:4] == 1).all() and passed[1][4] == 0  # within 0.5 m of the centre after the step
        margin = 1.0 - d / 0.5
    expected = np.where(passed[1] == 1, w * margin, 0.0)
    np.testing.assert_allclose(rewards[1] - rewards[0], expected, atol=5e-3)


def _accelerometer_env(**kw):
    return warpquad.make_env(
        "race_circle", num_envs=32, device="cpu", race__obs_acceleration=True, race__obs_last_action=True, **kw
    )


def test_accelerometer_and_last_action_observation():
    """The accelerometer slots are R^T ((v1 - v0) / dt + g z) re-derived in NumPy from the
    velocities before and after a step; the last four slots are the step's action (zeros at a
    reset, where the accelerometer reads gravity alone)."""
    from tests.reference import quat_to_mat

    env = _accelerometer_env()
    assert env.num_obs == 16 + 3 + 4
    obs = env.reset()[0]["policy"].numpy()
    np.testing.assert_array_equal(obs[:, -4:], 0.0)
    for k in range(env.num_envs):
        up = quat_to_mat(env.view.qpos[k, 3:7].numpy()).T @ np.array([0.0, 0.0, 9.81])
        np.testing.assert_allclose(obs[k, -7:-4], up, atol=1e-3)
    v0 = env.view.qvel[:, :3].numpy().copy()
    action = torch.rand(env.num_envs, 4) * 2.0 - 1.0
    obs, _, done, _ = env.step(action)
    assert not done.any()
    obs = obs["policy"].numpy()
    v1 = env.view.qvel[:, :3].numpy()
    g = float(-env.vehicle.mjm.opt.gravity[2])
    for k in range(env.num_envs):
        rot = quat_to_mat(env.view.qpos[k, 3:7].numpy())
        expected = rot.T @ ((v1[k] - v0[k]) / env.step_dt + np.array([0.0, 0.0, g]))
        np.testing.assert_allclose(obs[k, -7:-4], expected, atol=2e-3)
    np.testing.assert_allclose(obs[:, -4:], action.numpy(), atol=1e-6)
    # Full collective thrust climbs: the body-z reading exceeds gravity.
    obs, _, _, _ = env.step(torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(env.num_envs, 1))
    obs, _, _, _ = env.step(torch.tensor([[1.0, 0.0, 0.0, 0.0]]).repeat(env.num_envs, 1))
    assert (obs["policy"][:, -5] > 1.2 * g).all()


def test_accelerometer_noise():
    """obs_noise.acceleration: the reading at a reset is gravity in the body frame plus noise of that std."""
    from tests.reference import quat_to_mat

    env = warpquad.make_env(
        "race_circle",
        num_envs=512,
        device="cpu",
        race__obs_acceleration=True,
        randomize__obs_noise__acceleration=0.5,
    )
    obs = env.reset()[0]["policy"].numpy()
    up = np.stack([quat_to_mat(q).T @ np.array([0.0, 0.0, 9.81]) for q in env.view.qpos[:, 3:7].numpy()])
    residual = obs[:, -3:] - up
    assert abs(residual.mean()) < 0.05 and 0.45 < residual.std() < 0.55


def test_gate_view_pays_the_cameras_angle_to_the_gate():
    """reward.gate_view pays w * the angle between the optical axis (body x tilted up by
    camera.tilt_deg, about body y) of the post-step attitude and the direction from the drone to the
    target gate's centre: re-derived from the post-step qpos with MuJoCo's mju_rotVecQuat."""
    import mujoco

    gate = np.array(load_track("circle").gates[0].position)
    offsets = np.array([[-2.0, 0.0, 0.0], [0.0, -2.0, 0.5], [1.5, 1.0, -0.3], [-1.0, 0.5, 1.0]])
    yaw = np.array([0.0, -np.pi / 2, -2.5, 0.4])  # the second faces straight away from the gate
    quats = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)  # w, x, y, z
    n = len(offsets)
    start = gate + offsets
    w, tilt = -0.5, 30.0
    rewards, after = [], []
    for weight in (0.0, w):
        env = warpquad.make_env(
            "race_circle_plane", num_envs=n, device="cpu", reward__gate_view=weight, camera__tilt_deg=tilt
        )
        rewards.append(_step_toward_gate_0(env, start, quats))
        after.append(env.view.qpos.numpy().astype(np.float64))
        assert "Episode_Reward/gate_view" in {m.key for m in env.metrics}
    np.testing.assert_allclose(after[0], after[1], atol=1e-6)
    t = np.radians(tilt)
    expected = []
    for qpos in after[1]:
        axis = np.zeros(3)
        mujoco.mju_rotVecQuat(axis, np.array([np.cos(t), 0.0, np.sin(t)]), qpos[3:7] / np.linalg.norm(qpos[3:7]))
        d = gate - qpos[:3]
        expected.append(w * np.arccos(np.clip(axis @ d / np.linalg.norm(d), -1.0, 1.0)))
    np.testing.assert_allclose(rewards[1] - rewards[0], expected, atol=2e-5)
    # Level, 2 m behind the gate and facing it: the angle is the camera's tilt (the drop in one step aside).
    assert abs(expected[0] - w * t) < 5e-3
    assert min(expected) < 2.0 * w  # the second drone has the gate behind its camera (> 2 rad)
