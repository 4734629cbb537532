"""Oriented gates: the plane-crossing rule (pass, frame crash, obstacles), its substep test, the
gate-frame observation and the per-episode gate displacement, against NumPy re-derivations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

import warpquad
from warpquad.buffers import PerEnv
from warpquad.errors import ConfigError
from warpquad.gates import (
    CROSS_BACKWARD,
    CROSS_FRAME,
    CROSS_NONE,
    CROSS_OPENING,
    GATE_CRASH,
    GATE_PASS,
    classify_crossing,
    crossing_point,
    track_table,
)
from warpquad.sim import Shard
from warpquad.tasks.race.env import detect_gate_crossings
from warpquad.tasks.race.types import RaceBuffers
from warpquad.tracks import Gate, Track

LEVEL = [1.0, 0.0, 0.0, 0.0]
YAW90 = [math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)]  # local +x = world +y
BORDER = 0.1

# Gate 0: 1.0 m wide, 0.6 m high, facing +x; gate 1: 1.5 m square, facing +x; gate 2 faces +y.
TRACK = """
gates:
  - {position: [0, 0, 1], quat: [1, 0, 0, 0], size: [1.0, 0.6]}
  - {position: [3, 0, 1], quat: [1, 0, 0, 0], size: [1.5, 1.5]}
  - {position: [6, 4, 1.5], quat: [0.7071068, 0, 0, 0.7071068], size: [1.0, 0.6]}
start_position: [-2, 0, 1]
world_low: [-10, -10, 0]
world_high: [10, 10, 6]
"""


@pytest.fixture(scope="module")
def track_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("gates") / "three.yaml"
    p.write_text(TRACK)
    return str(p)


@pytest.fixture(scope="module")
def plane_env(track_path):
    return warpquad.make_env(
        "race_circle", num_envs=4, race__track=track_path, race__gate_mode="plane", race__gate_border=BORDER
    )


def _segment(env, p0, p1, target: int, gate_offset=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every env flew p0 -> p1 (its last substep) with `target` the target gate (and its gates
    displaced by `gate_offset`, num_gates x 3); run the step kernel on it. Returns (done,
    gates_passed after, target after); a done env is respawned."""
    env.reset()
    env.episode_stats()
    if gate_offset is not None:
        env.view.gate_offset[:] = torch.tensor(gate_offset, dtype=torch.float32)
    env.target_gate[:] = target
    env.view.prev_pos[:] = torch.tensor(p0, dtype=torch.float32)
    env.view.qpos[:] = torch.tensor([*p1, *LEVEL])
    env.view.qvel.zero_()
    env.view.gate_event.zero_()
    env.view.gates_passed.zero_()
    env.view.episode_length.zero_()
    env.post_physics()
    return env.view.done.numpy().copy(), env.gates_passed.numpy().copy(), env.target_gate.numpy().copy()


def _crashed(env) -> bool:
    return env.episode_stats()["crash_rate"] == 1.0


def test_pass_through_centre(plane_env):
    done, passed, target = _segment(plane_env, [2.9, 0.0, 1.0], [3.1, 0.0, 1.0], target=1)
    assert not done.any() and (passed == 1).all() and (target == 2).all()
    assert (plane_env.view.gate_event == 0).all(), "the step consumes its events"
    np.testing.assert_allclose(plane_env.view.prev_pos.numpy(), [[3.1, 0.0, 1.0]] * 4, atol=1e-6)


def test_opening_is_width_by_height(plane_env):
    """Gate 0 is 1.0 m wide (local y) and 0.6 m high (local z): y = 0.45 is inside, z = 0.35 the frame."""
    done, passed, _ = _segment(plane_env, [-0.1, 0.45, 1.0], [0.1, 0.45, 1.0], target=0)
    assert not done.any() and (passed == 1).all()
    done, passed, _ = _segment(plane_env, [-0.1, 0.0, 1.35], [0.1, 0.0, 1.35], target=0)
    assert done.all() and _crashed(plane_env) and (plane_env.episode_gates == 0).all()


def test_crossing_point_is_interpolated(plane_env):
    """Both ends beside the frame, the crossing itself at the centre: a pass."""
    done, passed, _ = _segment(plane_env, [2.9, -1.0, 1.0], [3.1, 1.0, 1.0], target=1)
    assert not done.any() and (passed == 1).all()


@pytest.mark.parametrize("side", [0.8, -0.8])
def test_frame_is_a_crash(plane_env, side):
    done, passed, _ = _segment(plane_env, [2.9, side, 1.0], [3.1, side, 1.0], target=1)
    assert done.all() and _crashed(plane_env)


def test_backwards_is_no_pass(plane_env):
    done, passed, target = _segment(plane_env, [3.1, 0.0, 1.0], [2.9, 0.0, 1.0], target=1)
    assert not done.any() and (passed == 0).all() and (target == 1).all()


def test_backwards_through_the_frame_is_a_crash(plane_env):
    done, _, _ = _segment(plane_env, [3.1, 0.0, 1.8], [2.9, 0.0, 1.8], target=1)
    assert done.all() and _crashed(plane_env)


@pytest.mark.parametrize(
    ("p0", "p1"),
    [
        ([2.9, 0.9, 1.0], [3.1, 0.9, 1.0]),  # across the plane, outside the frame
        ([2.9, 0.0, 1.9], [3.1, 0.0, 1.9]),  # over the top bar
        ([2.5, 1.0, 1.0], [2.99, 1.0, 1.0]),  # up to the plane beside the gate, not across
    ],
)
def test_beside_the_gate_is_nothing(plane_env, p0, p1):
    done, passed, target = _segment(plane_env, p0, p1, target=1)
    assert not done.any() and (passed == 0).all() and (target == 1).all()


def test_other_gates_are_obstacles(plane_env):
    """Through gate 1's opening with gate 2 the target: neither pass nor crash; through its frame: crash."""
    done, passed, target = _segment(plane_env, [2.9, 0.0, 1.0], [3.1, 0.0, 1.0], target=2)
    assert not done.any() and (passed == 0).all() and (target == 2).all()
    done, _, _ = _segment(plane_env, [2.9, 0.8, 1.0], [3.1, 0.8, 1.0], target=2)
    assert done.all() and _crashed(plane_env)
    # Gate 2 faces +y: crossing it along +y passes, along -y or along +x in front of it does nothing.
    done, passed, _ = _segment(plane_env, [6.0, 3.9, 1.5], [6.0, 4.1, 1.5], target=2)
    assert not done.any() and (passed == 1).all()
    for p0, p1 in (([6.0, 4.1, 1.5], [6.0, 3.9, 1.5]), ([5.9, 3.9, 1.5], [6.1, 3.9, 1.5])):
        done, passed, _ = _segment(plane_env, p0, p1, target=2)
        assert not done.any() and (passed == 0).all()


@pytest.fixture(scope="module")
def fast_envs(track_path):
    """Plane and sphere gates, no gravity: a drone at zero thrust keeps its velocity."""
    envs = {}
    for mode in ("plane", "sphere"):
        env = warpquad.make_env("race_circle", num_envs=4, race__track=track_path, race__gate_mode=mode)
        env.sim.model.opt.gravity.fill_(wp.vec3(0.0, 0.0, 0.0))
        envs[mode] = env
    return envs


@pytest.mark.parametrize("substep", [0, 1, 2, 3])
@pytest.mark.parametrize(("y", "passes"), [(0.6, True), (0.8, False)])
def test_pass_within_a_substep_at_20_m_s(fast_envs, substep, y, passes):
    """At 20 m/s a substep flies 0.1 m: start so that the plane x = 3 is crossed inside substep
    `substep` of one env step, 0.6 m off the centre (the opening is 0.75 m: a pass the 0.5 m
    sphere never sees) or 0.8 m (the frame: a crash)."""
    results = {}
    for mode, env in fast_envs.items():
        assert env.substeps == 4 and env.physics_dt == pytest.approx(0.005)
        env.reset()
        env.episode_stats()
        start = [3.0 - 0.05 - 0.1 * substep, y, 1.0]
        env.target_gate[:] = 1
        env.view.qpos[:] = torch.tensor([*start, *LEVEL])
        env.view.prev_pos[:] = torch.tensor(start)
        env.view.qvel.zero_()
        env.view.qvel[:, 0] = 20.0
        env.view.gates_passed.zero_()
        env.view.episode_length.zero_()
        _, _, done, _ = env.step(torch.tensor([[-1.0, 0.0, 0.0, 0.0]]).repeat(env.num_envs, 1))
        results[mode] = (done.numpy(), env.gates_passed.numpy().copy(), env.episode_stats())
        if not done.any():
            x = env.view.qpos[:, 0].numpy()
            np.testing.assert_allclose(x, start[0] + 0.4, atol=5e-3)  # the step flew 0.4 m
    done, passed, stats = results["plane"]
    if passes:
        assert not done.any() and (passed == 1).all()
    else:
        assert done.all() and stats["crash_rate"] == 1.0
    done, passed, _ = results["sphere"]
    assert not done.any() and (passed == 0).all(), "the sphere rule misses it (and ignores frames)"


@pytest.mark.parametrize(("y", "event"), [(0.0, GATE_PASS), (0.8, GATE_CRASH)])
def test_gate_between_steps_is_not_skipped(plane_env, y, event):
    """Substep segments through gate 1 (forward at local y) and back round it, ending where the
    step began: the step's own endpoints see nothing, the substep tests see the pass (or the
    frame), and the step kernel pays it."""
    env = plane_env
    start = [2.95, y, 1.0]
    _segment(env, start, start, target=1)  # a quiet step at the start: prev_pos there, no event
    s = env.sim.whole
    r, rb = env.race_params, env.race_buffers.view(s)
    path = [[3.05, y, 1.0], [3.05, 1.2, 1.0], [2.95, 1.2, 1.0], start]
    for p in path[:-1]:  # as the substeps' control launches do (the step kernel tests the last)
        env.view.qpos[:, :3] = torch.tensor(p)
        detect_gate_crossings(r.gates, s.data.qpos, rb)
    assert (env.view.gate_event == int(event)).all()
    env.view.qpos[:, :3] = torch.tensor(path[-1])
    env.post_physics()
    if event == GATE_PASS:
        assert not env.view.done.any() and (env.gates_passed == 1).all() and (env.target_gate == 2).all()
    else:
        assert env.view.done.all() and _crashed(env)


def test_plane_gates_test_every_substep(track_path, monkeypatch):
    """The wiring: one crossing launch per physics substep in plane mode, none in sphere mode."""
    from warpquad.tasks.race import env as race

    calls = []
    real = race.detect_gate_crossings
    monkeypatch.setattr(race, "detect_gate_crossings", lambda *a: (calls.append(1), real(*a)))
    for mode in ("sphere", "plane"):
        env = warpquad.make_env(
            "race_circle", num_envs=2, race__track=track_path, race__gate_mode=mode, sim__use_graph=False
        )
        calls.clear()
        env.step(torch.zeros(2, 4))
        assert len(calls) == (env.substeps if mode == "plane" else 0)


def test_plane_gates_on_a_sharded_cpu_batch(track_path):
    """Two world shards (two graphs, each with its rows of every per-env buffer, the gate offsets
    included): env-specific passes and crashes land in the right envs."""
    env = warpquad.make_env(
        "race_circle",
        num_envs=4,
        race__track=track_path,
        race__gate_mode="plane",
        race__gate_pos_noise=0.01,
        sim__cpu_threads=2,
        sim__min_worlds_per_thread=1,
    )
    assert env.num_shards == 2
    env.sim.model.opt.gravity.fill_(wp.vec3(0.0, 0.0, 0.0))
    env.episode_stats()
    env.view.gate_offset.zero_()
    env.view.gate_offset[2:, 1, 1] = 0.8  # gate 1 moved 0.8 m along y in envs 2 and 3
    y = torch.tensor([0.0, 0.8, 0.8, 0.0])
    start = torch.stack([torch.full((4,), 2.85), y, torch.ones(4)], 1)
    env.target_gate[:] = 1
    env.view.qpos[:, :3] = start
    env.view.qpos[:, 3:] = torch.tensor(LEVEL)
    env.view.prev_pos[:] = start
    env.view.qvel.zero_()
    env.view.qvel[:, 0] = 20.0
    env.view.gates_passed.zero_()
    env.view.episode_length.zero_()
    _, _, done, _ = env.step(torch.tensor([[-1.0, 0.0, 0.0, 0.0]]).repeat(4, 1))
    np.testing.assert_array_equal(done.numpy(), [0.0, 1.0, 0.0, 1.0])
    np.testing.assert_array_equal(env.gates_passed.numpy()[[0, 2]], [1, 1])


def test_straight_flight_passes_each_gate_once(tmp_path):
    """A 10 m/s straight line through four gates 2 m apart (no loop): four passes, then the
    episode ends as finished, not crashed."""
    gates = "\n".join(f"  - {{position: [{2 * k}, 0, 1], quat: [1, 0, 0, 0]}}" for k in range(4))
    p = tmp_path / "line.yaml"
    p.write_text(f"gates:\n{gates}\nloop: false\nworld_low: [-5, -5, 0]\nworld_high: [10, 5, 5]\n")
    env = warpquad.make_env(
        "race_circle", num_envs=2, race__track=str(p), race__gate_mode="plane", race__start_gate="fixed"
    )
    env.sim.model.opt.gravity.fill_(wp.vec3(0.0, 0.0, 0.0))
    env.episode_stats()
    start = [-1.0, 0.2, 1.1]
    env.view.qpos[:] = torch.tensor([*start, *LEVEL])
    env.view.prev_pos[:] = torch.tensor(start)
    env.view.qvel.zero_()
    env.view.qvel[:, 0] = 10.0
    action = torch.tensor([[-1.0, 0.0, 0.0, 0.0]]).repeat(2, 1)
    history = []
    for _ in range(40):
        _, _, done, _ = env.step(action)
        history.append(int(env.gates_passed[0]))
        if done.any():
            break
    assert done.all() and (env.episode_gates == 4).all()
    # One pass every 0.2 s (10 steps): each gate counted once, in order.
    assert history[:-1] == sorted(history[:-1]) and max(history[:-1]) == 3
    s = env.episode_stats()
    assert s["crash_rate"] == 0.0 and s["gates_passed_mean"] == 4.0


# -- the geometry against NumPy ----------------------------------------------------------------


@wp.kernel
def _classify_kernel(
    l0: wp.array(dtype=wp.vec3),
    l1: wp.array(dtype=wp.vec3),
    half_size: wp.array(dtype=wp.vec2),
    border: float,
    code_out: wp.array(dtype=int),
    point_out: wp.array(dtype=wp.vec2),
):
    i = wp.tid()
    code_out[i] = classify_crossing(l0[i], l1[i], half_size[i], border)
    if l0[i][0] != l1[i][0]:
        point_out[i] = crossing_point(l0[i], l1[i])


def _numpy_classify(l0, l1, half, border):
    """CROSS_* codes and crossing points, re-derived in float64."""
    fwd = (l0[:, 0] < 0) & (l1[:, 0] >= 0)
    bwd = (l0[:, 0] >= 0) & (l1[:, 0] < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -l0[:, 0] / (l1[:, 0] - l0[:, 0])
    yz = l0[:, 1:] + t[:, None] * (l1[:, 1:] - l0[:, 1:])
    a = np.abs(yz)
    inside = (a <= half).all(1)
    in_outer = (a <= half + border).all(1)
    code = np.full(len(l0), int(CROSS_NONE))
    crossing = fwd | bwd
    code[crossing & in_outer] = int(CROSS_FRAME)
    code[crossing & inside & fwd] = int(CROSS_OPENING)
    code[crossing & inside & bwd] = int(CROSS_BACKWARD)
    # Distance of the crossing point to the nearest edge of either rectangle (ties are float noise).
    margin = np.minimum(np.abs(a - half).min(1), np.abs(a - half - border).min(1))
    return code, yz, crossing, margin


def test_classify_crossing_matches_numpy():
    rng = np.random.default_rng(0)
    n = 20000
    # Inputs rounded to float32 first: the comparison then measures the kernel's arithmetic only.
    l0 = rng.uniform(-1.0, 1.0, (n, 3)).astype(np.float32).astype(np.float64)
    l1 = (l0 + rng.uniform(-1.0, 1.0, (n, 3))).astype(np.float32).astype(np.float64)
    half = rng.uniform(0.2, 0.8, (n, 2)).astype(np.float32).astype(np.float64)
    border = 0.15
    code = wp.zeros(n, dtype=int)
    point = wp.zeros(n, dtype=wp.vec2)
    wp.launch(
        _classify_kernel,
        n,
        inputs=[wp.array(l0, dtype=wp.vec3), wp.array(l1, dtype=wp.vec3), wp.array(half, dtype=wp.vec2), border],
        outputs=[code, point],
    )
    want, yz, crossing, margin = _numpy_classify(l0, l1, half, border)
    clear = margin > 1e-4
    got = code.numpy()
    np.testing.assert_array_equal(got[clear], want[clear])
    np.testing.assert_allclose(point.numpy()[crossing], yz[crossing], atol=2e-5)
    # Every class is exercised.
    assert {int(CROSS_NONE), int(CROSS_OPENING), int(CROSS_BACKWARD), int(CROSS_FRAME)} <= set(got.tolist())


def _quat_rotate(q, v):
    """q v q* for unit quaternions w,x,y,z (float64), written out from the Hamilton product."""
    w, u = q[..., :1], q[..., 1:]
    return (
        v * (w * w - (u * u).sum(-1, keepdims=True)) + 2 * u * (u * v).sum(-1, keepdims=True) + 2 * w * np.cross(u, v)
    )


def _random_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_gate_events_match_numpy():
    """`gate_crossing` on random segments near a track of random gates, against a NumPy
    re-derivation of every gate's classification (pass: target's opening forward; crash: any frame)."""
    rng = np.random.default_rng(1)
    num_gates, n = 5, 4000
    quats = _random_quats(rng, num_gates)
    gates = [
        Gate(position=rng.uniform(-2, 2, 3).tolist(), quat=q.tolist(), size=rng.uniform(0.5, 1.5, 2).tolist())
        for q in quats
    ]
    track = Track(gates=gates)
    border = 0.2
    table = track_table(track, border, 0.0)
    centre = np.array([g.position for g in gates])
    half = np.array([g.size for g in gates]) / 2
    # Segments through the neighbourhood of a random gate, so that most cross some plane.
    near = rng.integers(0, num_gates, n)
    p0 = centre[near] + rng.uniform(-1.2, 1.2, (n, 3))
    p1 = p0 + rng.uniform(-1.0, 1.0, (n, 3))
    target = rng.integers(0, num_gates, n)
    qpos = np.zeros((n, 7))
    qpos[:, :3] = p1
    qpos[:, 3] = 1.0
    with wp.ScopedDevice("cpu"):
        track_stats = wp.zeros(1, dtype=float)
        rb = PerEnv(RaceBuffers, n, shapes={"gate_offset": (1,)}, per_shard={"track_stats": lambda s: track_stats})
    rb.arrays["prev_pos"].assign(p0.astype(np.float32))
    rb.arrays["target_gate"].assign(target.astype(np.int32))
    detect_gate_crossings(table, wp.array(qpos, dtype=float, device="cpu"), rb.view(Shard(0, n, None, None, True)))
    event = rb.arrays["gate_event"]
    want = np.zeros(n, dtype=int)
    clear = np.ones(n, dtype=bool)
    conj = quats * np.array([1, -1, -1, -1])
    for k in range(num_gates):
        l0 = _quat_rotate(conj[k], p0 - centre[k])
        l1 = _quat_rotate(conj[k], p1 - centre[k])
        code, _, crossing, margin = _numpy_classify(l0, l1, half[k], border)
        want |= np.where(code == int(CROSS_FRAME), int(GATE_CRASH), 0)
        want |= np.where((code == int(CROSS_OPENING)) & (target == k), int(GATE_PASS), 0)
        clear &= ~crossing | (margin > 1e-4)
        clear &= (np.abs(l0[:, 0]) > 1e-4) & (np.abs(l1[:, 0]) > 1e-4)
    got = event.numpy()
    np.testing.assert_array_equal(got[clear], want[clear])
    assert (want & int(GATE_PASS)).any() and (want & int(GATE_CRASH)).any() and (want == 0).any()
    np.testing.assert_allclose(rb.arrays["prev_pos"].numpy(), p1, atol=1e-6)  # the next segment starts here


# -- observations ----------------------------------------------------------------------------------


@pytest.mark.parametrize("third", [False, True])
def test_gate_frame_observation_matches_numpy(third):
    """obs_gate_frame: the target's and the next gate's opening corners (and, with obs_third_gate,
    the gate's after that), relative to the drone in its body frame; obs_body_velocity: R^T v.
    Random poses on the split-S track (yawed gates)."""
    n = 32
    env = warpquad.make_env(
        "race_splits",
        num_envs=n,
        race__obs_next_next_gate=True,
        race__obs_third_gate=third,
        race__obs_gate_orientation=True,
        race__obs_gate_frame=True,
        race__obs_body_velocity=True,
    )
    gates_ahead = 3 if third else 2
    assert env.num_obs == 13 + 3 * gates_ahead + 4 + 12 * gates_ahead + 3 == env.view.obs.shape[1]
    rng = np.random.default_rng(2)
    pos = rng.uniform([-8, -6, 1], [12, 7, 5], (n, 3))
    quat = _random_quats(rng, n)
    vel = rng.uniform(-3, 3, (n, 3))
    env.view.qpos[:] = torch.tensor(np.concatenate([pos, quat], 1), dtype=torch.float32)
    env.view.qvel.zero_()
    env.view.qvel[:, :3] = torch.tensor(vel, dtype=torch.float32)
    env.view.episode_length.zero_()
    env.post_physics()
    obs = env.view.obs.numpy()
    # A crashed (respawned) env is observed at its new state: read the state back.
    pos = env.view.qpos[:, :3].numpy().astype(np.float64)
    quat = env.view.qpos[:, 3:7].numpy().astype(np.float64)
    vel = env.view.qvel[:, :3].numpy().astype(np.float64)
    conj = quat * np.array([1, -1, -1, -1])
    centres = np.array([g.position for g in env.track.gates])
    gquats = np.array([g.quat for g in env.track.gates])
    sizes = np.array([g.size for g in env.track.gates])
    target = env.target_gate.numpy()
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])
    ahead = [(target + k) % env.num_gates for k in range(gates_ahead)]  # a loop: the gates wrap
    corners_col = 13 + 3 * gates_ahead + 4
    for slot, gate in enumerate(ahead):
        np.testing.assert_allclose(obs[:, 13 + 3 * slot : 16 + 3 * slot], centres[gate], atol=1e-6)
        for c, (sy, sz) in enumerate(signs):
            local = np.stack([np.zeros(n), sy * sizes[gate, 0] / 2, sz * sizes[gate, 1] / 2], 1)
            corner = centres[gate] + _quat_rotate(gquats[gate], local)
            want = _quat_rotate(conj, corner - pos)
            col = corners_col + 12 * slot + 3 * c
            np.testing.assert_allclose(obs[:, col : col + 3], want, atol=2e-4)
    vel_col = corners_col + 12 * gates_ahead
    np.testing.assert_allclose(obs[:, vel_col : vel_col + 3], _quat_rotate(conj, vel), atol=2e-4)


# -- per-episode gate displacement ---------------------------------------------------------------


def _noisy_env(seed: int = 0, n: int = 64):
    return warpquad.make_env(
        "race_circle",
        num_envs=n,
        seed=seed,
        race__gate_pos_noise=0.3,
        race__obs_next_next_gate=True,
        race__start_pose_prob=0.0,
    )


def test_gate_pos_noise_per_env_and_per_reset():
    env = _noisy_env()
    off = env.view.gate_offset.numpy().copy()
    assert off.shape == (64, env.num_gates, 3)
    assert np.abs(off).max() <= 0.3 and np.abs(off).max() > 0.25
    assert np.unique(off.reshape(64, -1), axis=0).shape[0] == 64, "each env draws its own gates"
    assert np.abs(off - off.mean(0)).max() > 0.1 and np.abs(off - off[:, :1]).max() > 0.1
    env.reset()
    assert np.abs(env.view.gate_offset.numpy() - off).min() > 0.0, "every reset draws anew"
    # Seeded: the same seed repeats the offsets, another seed does not.
    np.testing.assert_array_equal(_noisy_env(0).view.gate_offset.numpy(), off)
    assert not np.allclose(_noisy_env(1).view.gate_offset.numpy(), off)


def test_gate_pos_noise_is_observed_and_spawned_at():
    env = _noisy_env()
    obs = env.get_observations()["policy"].numpy()
    t = env.target_gate.numpy()
    rows = np.arange(env.num_envs)
    gates = np.array([g.position for g in env.track.gates])[None] + env.view.gate_offset.numpy()
    np.testing.assert_allclose(obs[:, 13:16], gates[rows, t], atol=1e-6)
    np.testing.assert_allclose(obs[:, 16:19], gates[rows, (t + 1) % env.num_gates], atol=1e-6)
    np.testing.assert_allclose(env.gate_positions(3), gates[3], atol=1e-6)
    # Random-start spawns sit at the env's displaced start gate.
    start = gates[rows, (t - 1) % env.num_gates]
    dist = np.linalg.norm(env.view.qpos[:, :3].numpy() - start, axis=1)
    assert dist.max() <= math.sqrt(3) * env.cfg.race.spawn_pos_noise + 1e-5
    # The reward's potential refers to the displaced target too.
    np.testing.assert_allclose(
        env.view.potential.numpy(), -np.linalg.norm(env.view.qpos[:, :3].numpy() - gates[rows, t], axis=1), atol=1e-5
    )


@pytest.mark.parametrize("mode", ["plane", "sphere"])
def test_gate_pos_noise_moves_the_gate_rule(track_path, mode):
    """With gate 1 displaced 0.8 m along y, its pass is at the displaced gate (both rules), and the
    nominal centre line runs into its frame (plane rule)."""
    env = warpquad.make_env(
        "race_circle", num_envs=4, race__track=track_path, race__gate_mode=mode, race__gate_pos_noise=0.01
    )
    offset = np.zeros((env.num_gates, 3))
    offset[1, 1] = 0.8
    done, passed, _ = _segment(env, [2.9, 0.8, 1.0], [3.1, 0.8, 1.0], target=1, gate_offset=offset)
    assert not done.any() and (passed == 1).all()
    done, passed, _ = _segment(env, [2.9, 0.0, 1.0], [3.1, 0.0, 1.0], target=1, gate_offset=offset)
    assert (passed == 0).all()
    assert done.all() == (mode == "plane")


def test_no_gate_pos_noise_leaves_gates_in_place(plane_env):
    plane_env.reset()
    assert (plane_env.view.gate_offset == 0).all()


# -- configuration ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("race.gate_mode", "box", "choose from"),
        ("race.gate_border", -0.1, "must be >= 0"),
        ("race.gate_pos_noise", -1.0, "must be >= 0"),
    ],
)
def test_config_rejects_bad_gate_settings(key, value, message):
    with pytest.raises(ConfigError, match=message):
        warpquad.load_task_config("race_circle", **{key: value})


def test_num_obs_of_the_flags():
    cfg = warpquad.load_task_config("race_circle")
    assert cfg.race.num_obs == 16 and cfg.race.gate_mode == "sphere"
    cfg = warpquad.load_task_config("race_circle", **{"race.obs_gate_frame": True})
    assert cfg.race.num_obs == 28
    cfg = warpquad.load_task_config(
        "race_circle", **{"race.obs_gate_frame": True, "race.obs_next_next_gate": True, "race.obs_body_velocity": True}
    )
    assert cfg.race.num_obs == 16 + 3 + 24 + 3
    cfg = warpquad.load_task_config(
        "race_circle", **{"race.obs_gate_frame": True, "race.obs_next_next_gate": True, "race.obs_third_gate": True}
    )
    assert cfg.race.num_obs == 16 + 3 + 3 + 36


def test_third_gate_needs_the_next_gate():
    with pytest.raises(ConfigError, match="obs_third_gate.*obs_next_next_gate"):
        warpquad.load_task_config("race_circle", **{"race.obs_third_gate": True})
