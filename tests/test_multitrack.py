"""Many tracks at once: per-env tracks (gates, reward, crash box, observation, spawn), the track
draw at reset, padding, open-course success, the learning-progress curriculum and its logs, the
race_random task, single-track evaluation of a multi-track policy, and T = 1 as before."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

import warpquad
from tests.scripts import load_script
from warpquad.curriculum import TRACK_DECAY, Curriculum, progress_weights
from warpquad.errors import ConfigError
from warpquad.tasks import load_task_config
from warpquad.trackgen import limit_violation, track_limits_report
from warpquad.tracks import load_track
from warpquad.training import Trainer
from warpquad.training.report import scalar_tag

LEVEL = [1.0, 0.0, 0.0, 0.0]


def _track(positions: list[list[float]], loop: bool, start: list[float], low: list[float], high: list[float]) -> str:
    """Track YAML whose gates face along the path (from the previous gate to the next)."""
    pos = np.array(positions, dtype=float)
    lines = [f"loop: {str(loop).lower()}", "gates:"]
    for k in range(len(pos)):
        prev = pos[k - 1] if (loop or k > 0) else pos[k] - (pos[k + 1] - pos[k])
        nxt = pos[(k + 1) % len(pos)] if (loop or k + 1 < len(pos)) else pos[k] + (pos[k] - pos[k - 1])
        yaw = math.atan2(*(nxt - prev)[1::-1])
        lines.append(f"  - {{position: {pos[k].tolist()}, quat: [{math.cos(yaw / 2)}, 0, 0, {math.sin(yaw / 2)}]}}")
    lines += [f"start_position: {start}", f"world_low: {low}", f"world_high: {high}"]
    return "\n".join(lines) + "\n"


# Track A: 3 gates round the origin in a small box; track B: 6 gates farther out in a box around A's;
# LINE: an open course of four gates in a line.
TRACK_A = _track([[2, 0, 1], [-1, 1.7, 1.5], [-1, -1.7, 1.2]], True, [2, -1.3, 0.2], [-4, -4, 0], [4, 4, 3])
TRACK_B = _track(
    [[12, 0, 2], [15, 3, 2.5], [12, 6, 2], [9, 6, 1.5], [6, 3, 1], [9, 0, 1.5]],
    True,
    [8, 0, 0.2],
    [-5, -5, 0],
    [20, 10, 5],
)
LINE = _track([[0, 0, 1], [2, 0, 1], [4, 0, 1], [6, 0, 1]], False, [-1.3, 0, 0.2], [-5, -5, 0], [10, 5, 4])


@pytest.fixture(scope="module")
def track_files(tmp_path_factory) -> dict[str, str]:
    d = tmp_path_factory.mktemp("tracks")
    out = {}
    for name, text in (("a", TRACK_A), ("b", TRACK_B), ("line", LINE)):
        (d / f"{name}.yaml").write_text(text)
        out[name] = str(d / f"{name}.yaml")
    return out


def _multi(track_files, names, n=64, **kw):
    tracks = [track_files.get(k, k) for k in names]
    return warpquad.make_env("race_circle", num_envs=n, race__track=None, race__tracks=tracks, **kw)


def _gates(env) -> list[np.ndarray]:
    return [np.array([g.position for g in t.gates]) for t in env.tracks]


def pilot(env, obs: torch.Tensor, noise: float = 0.0, gen: torch.Generator | None = None) -> torch.Tensor:
    """A scripted CTBR pilot at 2 m/s straight at the observed target gate (through it, not to a
    stop): tilt the thrust axis toward the wanted acceleration with body rates, hold its length
    with the thrust."""
    pos, q, vel = obs[:, 0:3], obs[:, 3:7], obs[:, 7:10]
    to_gate = obs[:, 13:16] - (0.0 if env.cfg.race.obs_relative_gate else pos)
    dist = to_gate.norm(dim=1, keepdim=True).clamp_min(1e-6)
    acc = 2.5 * (2.0 * to_gate / dist - vel)
    acc[:, 2] += 9.81
    w, x, y, z = q.unbind(1)
    rot = torch.stack(
        [
            torch.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            torch.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            torch.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
    up = rot[:, :, 2]
    rates = 8.0 * torch.einsum("nji,nj->ni", rot, torch.cross(up, acc / acc.norm(dim=1, keepdim=True), dim=1))
    rates[:, 2] = 0.0
    c = env.cfg.controller
    lo, hi = c.f_des_g_range
    a = torch.cat(
        [(2 * ((acc * up).sum(1) / 9.81 - lo) / (hi - lo) - 1)[:, None], rates / torch.tensor(c.rate_limit_rad_s)], 1
    )
    if noise:
        a = a + noise * torch.randn(a.shape, generator=gen)
    return a.clamp(-1.0, 1.0)


def _place(env, pos: np.ndarray, target: np.ndarray | int) -> None:
    """Every env at `pos` (num_envs x 3), level and at rest, with `target` its target gate."""
    env.view.qpos[:, :3] = torch.tensor(pos, dtype=torch.float32)
    env.view.qpos[:, 3:] = torch.tensor(LEVEL)
    env.view.qvel.zero_()
    env.view.prev_pos[:] = env.view.qpos[:, :3]
    env.target_gate[:] = torch.as_tensor(target, dtype=torch.int32)
    env.view.gates_passed.zero_()
    env.view.episode_length.zero_()


# -- per-env tracks ------------------------------------------------------------------------------


def test_envs_on_different_tracks_see_their_own_gates(track_files):
    env = _multi(track_files, ["a", "b"], race__start_pose_prob=0.0, race__obs_next_next_gate=True)
    assert env.num_tracks == 2 and env.max_gates == 6
    gates = _gates(env)
    track = env.track_index.numpy()
    assert set(track.tolist()) == {0, 1}
    target = env.target_gate.numpy()
    own = np.array([gates[t][g] for t, g in zip(track, target, strict=True)])
    nxt = np.array([gates[t][(g + 1) % len(gates[t])] for t, g in zip(track, target, strict=True)])
    obs = env.get_observations()["policy"].numpy()
    np.testing.assert_allclose(obs[:, 13:16], own, atol=1e-6)
    np.testing.assert_allclose(obs[:, 16:19], nxt, atol=1e-6)
    # The spawn: at the start gate of the env's own track; the potential on its own target.
    start = np.array([gates[t][(g - 1) % len(gates[t])] for t, g in zip(track, target, strict=True)])
    pos = env.view.qpos[:, :3].numpy()
    assert np.linalg.norm(pos - start, axis=1).max() <= math.sqrt(3) * 0.1 + 1e-5
    np.testing.assert_allclose(env.view.potential.numpy(), -np.linalg.norm(pos - own, axis=1), atol=1e-5)

    # The reward: every env 0.1 m from gate 1 of track A. Envs on A pass it (bonus, target 2, obs
    # shows A's gate 2); envs on B are far from their own gate 1 and pass nothing.
    env.episode_stats()
    _place(env, np.tile(gates[0][1] + [0.0, 0.0, 0.1], (env.num_envs, 1)), 1)
    env.view.potential[:] = -1.0
    env.post_physics()
    on_a = track == 0
    assert not env.view.done.any()
    np.testing.assert_array_equal(env.gates_passed.numpy(), on_a.astype(np.int32))
    np.testing.assert_array_equal(env.target_gate.numpy(), np.where(on_a, 2, 1))
    r = env.view.reward.numpy()
    bonus = env.cfg.reward.gate_bonus
    np.testing.assert_allclose(r[on_a], (-0.1 + 1.0) + bonus + env.cfg.reward.alive, atol=1e-4)
    d_b = np.linalg.norm(gates[0][1] + [0, 0, 0.1] - gates[1][1])
    np.testing.assert_allclose(r[~on_a], (-d_b + 1.0) + env.cfg.reward.alive, atol=1e-4)
    obs = env.view.obs.numpy()
    np.testing.assert_allclose(obs[on_a, 13:16], np.tile(gates[0][2], (on_a.sum(), 1)), atol=1e-6)
    np.testing.assert_allclose(obs[~on_a, 13:16], np.tile(gates[1][1], ((~on_a).sum(), 1)), atol=1e-6)

    # The crash box is the track's: (10, 0, 2) is outside A's box, inside B's.
    env.reset()
    track = env.track_index.numpy().copy()
    env.episode_stats()
    _place(env, np.tile([10.0, 0.0, 2.0], (env.num_envs, 1)), 0)
    env.post_physics()
    np.testing.assert_array_equal(env.view.done.numpy(), (track == 0).astype(np.float32))
    assert env.episode_stats()["crash_rate"] == 1.0  # every episode that ended was a crash


def test_world_box_observation_is_each_tracks_own_crash_box(track_files):
    """obs_world_box: the distances to the faces of the env's own track's crash box (A's is
    [-4, 4]^2 x [0, 3], B's [-5, 20] x [-5, 10] x [0, 5]), against the boxes as written above."""
    env = _multi(track_files, ["a", "b"], race__start_pose_prob=0.0, race__obs_world_box=True)
    assert env.num_obs == 13 + 3 + 6
    rng = np.random.default_rng(4)
    pos = rng.uniform([-3, -3, 0.5], [3, 3, 2.5], (env.num_envs, 3))  # inside both boxes
    env.view.qpos[:, :3] = torch.tensor(pos, dtype=torch.float32)
    env.view.qvel.zero_()
    env.view.episode_length.zero_()
    env.post_physics()
    pos = env.view.qpos[:, :3].numpy().astype(np.float64)  # a reset env is observed where it respawned
    track = env.track_index.numpy()
    low = np.array([[-4, -4, 0], [-5, -5, 0]], dtype=float)[track]
    high = np.array([[4, 4, 3], [20, 10, 5]], dtype=float)[track]
    obs = env.get_observations()["policy"].numpy()
    assert set(track.tolist()) == {0, 1}
    np.testing.assert_allclose(obs[:, 16:19], pos - low, atol=1e-5)
    np.testing.assert_allclose(obs[:, 19:22], high - pos, atol=1e-5)


def test_track_index_is_drawn_per_env_at_reset_and_seeded(track_files):
    env = _multi(track_files, ["a", "b", "line"], n=1200, seed=3)
    first = env.track_index.numpy().copy()
    counts = np.bincount(first, minlength=3)
    assert counts.min() > 330, counts  # uniform over the three levels (one track each)
    np.testing.assert_array_equal(_multi(track_files, ["a", "b", "line"], n=1200, seed=3).track_index.numpy(), first)
    assert (_multi(track_files, ["a", "b", "line"], n=1200, seed=4).track_index.numpy() != first).mean() > 0.5
    env.reset()
    again = env.track_index.numpy()
    assert 0.5 < (again != first).mean() < 0.8, "a reset draws each env's track anew (2/3 change)"
    # Within a level of several tracks, uniformly: a generator level of 5 tracks.
    gen = warpquad.make_env(
        "race_circle",
        num_envs=1000,
        race__track=None,
        race__generator=[{"num_tracks": 5, "seed": 7, "loop": False, "n_gates": [3, 4]}],
    )
    assert gen.num_tracks == 5 and gen.curriculum.num_levels == 1
    assert np.bincount(gen.track_index.numpy(), minlength=5).min() > 150
    assert [t.name for t in gen.tracks] == [f"gen_{s}" for s in range(7, 12)]


def test_sampling_follows_the_weights_without_a_recapture(track_files):
    """The spawn kernel of the captured step reads the weight array's contents: new weights take
    effect at the next replay."""
    env = _multi(track_files, ["a", "b"], n=256)
    for weights, want in (([1.0, 0.0], 0), ([0.0, 1.0], 1)):
        env.curriculum.set_weights(np.array(weights))
        env.view.qpos[:, 2] = -1.0  # below every floor: every env crashes and respawns in this step
        env.step(torch.zeros(env.num_envs, 4))
        assert (env.track_index == want).all()
    with pytest.raises(ValueError, match="non-negative"):
        env.curriculum.set_weights(np.array([-1.0, 2.0]))


def test_padded_gates_are_never_targeted_or_read(track_files):
    """A 3-gate and a 6-gate track in one table: the short track's rows 3-5 are NaN padding.
    Flown by the scripted pilot (gate noise, both observation slots, plane gates), every target
    stays within its own track, every gate of both gets targeted, and no observation is NaN."""
    env = _multi(
        track_files,
        ["a", "b"],
        n=128,
        race__gate_mode="plane",
        race__gate_pos_noise=0.1,
        race__obs_next_next_gate=True,
        race__obs_gate_frame=True,
    )
    assert np.isnan(env._gates.pos.numpy()[0, 3:]).all()
    counts = np.array([3, 6])
    seen = [set(), set()]
    gen = torch.Generator().manual_seed(0)
    obs = env.get_observations()["policy"]
    for _ in range(300):
        obs = env.step(pilot(env, obs, 0.2, gen))[0]["policy"]
        track, target = env.track_index.numpy(), env.target_gate.numpy()
        assert (target < counts[track]).all()
        assert torch.isfinite(obs).all()
        for t in (0, 1):
            seen[t] |= set(target[track == t].tolist())
    assert seen == [set(range(3)), set(range(6))]
    assert env.episode_stats()["laps_completed"] > 0  # laps round each env's own gate count


def test_gates_ahead_stop_at_an_open_course_end(track_files):
    """obs_third_gate on a loop and an open course: the two gates after the target wrap on the loop
    (A, 3 gates: target 2 sees 0 and 1) and stay at the last gate of the open course (LINE, 4
    gates: target 2 sees 3 and 3)."""
    env = _multi(track_files, ["a", "line"], race__obs_next_next_gate=True, race__obs_third_gate=True)
    track = env.track_index.numpy().copy()
    assert set(track.tolist()) == {0, 1}
    gates = _gates(env)
    far = np.array([[0.0, 0.0, 2.8]])  # inside both boxes, away from every gate
    for target, want in ((2, {0: (2, 0, 1), 1: (2, 3, 3)}), (3, {1: (3, 3, 3)})):
        on = np.isin(track, list(want))
        _place(env, np.tile(far, (env.num_envs, 1)), np.where(track == 0, target % 3, target))
        env.post_physics()
        obs = env.view.obs.numpy()
        for t, ahead in want.items():
            rows = (track == t) & on
            for slot, gate in enumerate(ahead):
                np.testing.assert_allclose(
                    obs[rows, 13 + 3 * slot : 16 + 3 * slot], np.tile(gates[t][gate], (rows.sum(), 1)), atol=1e-6
                )


# -- open courses ------------------------------------------------------------------------------


def test_finished_open_course_ends_as_a_success(track_files):
    env = _multi(track_files, ["line", "a"], n=64, race__start_pose_prob=0.0)
    # Random starts on the open course never begin at its last gate (whose next would be gate 0).
    for _ in range(3):
        env.reset()
        assert (env.target_gate.numpy()[env.track_index.numpy() == 0] != 0).all()
    env.curriculum.read()
    env.episode_stats()
    track = env.track_index.numpy().copy()
    line, a = _gates(env)
    # Each env at the last gate of its own track, targeting it, with every earlier gate passed.
    last = np.array([line[3], a[2]])[track]
    _place(env, last + [0.0, 0.0, 0.1], np.array([3, 2])[track])
    env.view.gates_passed[:] = torch.tensor(np.array([3, 1])[track], dtype=torch.int32)
    env.post_physics()
    on_line = track == 0
    np.testing.assert_array_equal(env.view.done.numpy(), on_line.astype(np.float32))
    assert not env.view.time_out.any()
    np.testing.assert_array_equal(env.episode_gates.numpy()[on_line], 4)
    stats = env.episode_stats()
    assert stats["crash_rate"] == 0.0 and stats["time_outs"] == 0.0 and stats["episodes"] == on_line.sum()
    assert stats["Curriculum/level_0_success"] == 1.0
    # The loop's last gate leads on to its first: no end.
    assert (env.target_gate.numpy()[~on_line] == 0).all() and (env.gates_passed.numpy()[~on_line] == 2).all()


def test_success_needs_a_full_lap_without_a_crash(track_files):
    env = _multi(track_files, ["a", "b"], n=32)
    env.episode_stats()
    env.view.gates_passed[:16] = 6  # a lap on either track, then a crash: no success
    env.view.gates_passed[16:] = 2
    env.view.qpos[:, 2] = -1.0
    env.post_physics()
    s = env.episode_stats()
    assert s["crash_rate"] == 1.0
    assert s["Curriculum/level_0_success"] == 0.0 and s["Curriculum/level_1_success"] == 0.0
    # Time-outs after a lap are successes; without one they are not.
    env.reset()
    env.episode_stats()
    track = env.track_index.numpy()
    env.view.gates_passed[:] = torch.tensor(np.where(track == 0, 3, 5), dtype=torch.int32)  # A: a lap, B: not
    env.episode_length_buf = torch.full((env.num_envs,), env.max_episode_length - 1, dtype=torch.int32)
    env.post_physics()
    s = env.episode_stats()
    assert s["time_outs"] == env.num_envs
    assert s["Curriculum/level_0_success"] == 1.0 and s["Curriculum/level_1_success"] == 0.0


# -- the curriculum ------------------------------------------------------------------------------


def test_progress_weights():
    w = progress_weights(np.array([0.1, 0.5, 0.2]), np.array([0.4, 0.5, math.nan]), floor=0.02)
    np.testing.assert_allclose(w, np.array([0.32, 0.02, 0.02]) / 0.36)
    np.testing.assert_allclose(progress_weights(np.zeros(4), np.zeros(4), 0.05), 0.25)


def _feed(c: Curriculum, episodes: list[float], successes: list[float], per_track: bool = False) -> dict[str, float]:
    """One iteration's finished episodes per level (on its first track) or per track, written into
    the per-track counters as the kernels would (split over the shards), then its read."""
    counts = np.zeros((c.num_tracks, 2))
    rows = np.arange(c.num_tracks) if per_track else c.level_first
    counts[rows] = np.stack([episodes, successes], 1)
    c.track_stats.assign(np.tile(counts.reshape(-1), c.num_shards).astype(np.float32) / c.num_shards)
    return c.read()


def test_curriculum_weights_move_toward_the_level_whose_success_changes():
    c = Curriculum([0, 0, 1, 2], num_shards=2, mode="progress", interval=2, floor=0.02)
    assert c.num_levels == 3 and c.sampler.level_count.numpy().tolist() == [2, 1, 1]
    np.testing.assert_allclose(c.weights, 1 / 3)
    # Window 1 (2 iterations): the baseline; the weights stay uniform.
    for _ in range(2):
        log = _feed(c, [50, 50, 50], [5, 25, 0])
        c.end_iteration()
    assert log["Curriculum/level_0_success"] == pytest.approx(0.1)
    np.testing.assert_allclose(c.weights, 1 / 3)
    # Window 2: level 0 improves (0.1 -> 0.5), level 1 holds at 0.5, level 2 finishes nothing.
    _feed(c, [50, 50, 0], [25, 25, 0])
    c.end_iteration()
    np.testing.assert_allclose(c.weights, 1 / 3)  # not yet: mid-window
    log = _feed(c, [50, 50, 0], [25, 25, 0])
    assert math.isnan(log["Curriculum/level_2_success"])
    c.end_iteration()
    np.testing.assert_allclose(c.weights, np.array([0.42, 0.02, 0.02]) / 0.46)
    np.testing.assert_allclose(c.sampler.level_weight.numpy(), c.weights, rtol=1e-6)  # on the device
    assert c.read()["Curriculum/level_0_weight"] == pytest.approx(0.42 / 0.46)
    # Window 3: level 1 drops (0.5 -> 0.1): learning progress counts forgetting too.
    for _ in range(2):
        _feed(c, [50, 50, 0], [25, 5, 0])
        c.end_iteration()
    np.testing.assert_allclose(c.weights, np.array([0.02, 0.42, 0.02]) / 0.46)
    # The ablation never moves.
    u = Curriculum([0, 1], num_shards=1, mode="uniform", interval=1, floor=0.02)
    for s in (0, 40):
        _feed(u, [50, 50], [s, 0])
        u.end_iteration()
    np.testing.assert_allclose(u.weights, 0.5)


def _failure_shares(counts: np.ndarray, levels: list[list[int]], floor: float) -> np.ndarray:
    """NumPy reference: per level, each track's (E - S + 1) / (E + 2) + floor over the level's sum."""
    e, s = counts[:, 0], counts[:, 1]
    w = (e - s + 1.0) / (e + 2.0) + floor
    out = np.empty_like(w)
    for tracks in levels:
        out[tracks] = w[tracks] / w[tracks].sum()
    return out


def test_failure_sampling_weights_tracks_by_their_decayed_failure_rate():
    c = Curriculum([0, 0, 0, 1, 1], 2, "uniform", interval=2, floor=0.02, track_sampling="failures", track_floor=0.1)
    levels = [[0, 1, 2], [3, 4]]
    np.testing.assert_allclose(c.track_shares(), [1 / 3] * 3 + [1 / 2] * 2, rtol=1e-6)  # nothing flown yet
    assert c.read()["Curriculum/tracks_failing"] == 0.0  # an unflown track counts as half failed, not more
    # Window 1: track 0 always succeeds, track 1 always fails, track 2 unflown; track 3 half, track 4 fails.
    episodes, successes = [4, 4, 0, 2, 3], [4, 0, 0, 1, 0]
    for _ in range(2):
        log = _feed(c, episodes, successes, per_track=True)
        c.end_iteration()
    assert log["Curriculum/level_0_success"] == pytest.approx(0.5)  # the level's counts: its tracks' sums
    window = 2 * np.stack([episodes, successes], 1).astype(float)
    np.testing.assert_allclose(c.track_shares(), _failure_shares(window, levels, 0.1), rtol=1e-5)
    shares = c.track_shares()
    assert shares[1] > shares[2] > shares[0] and shares[4] > shares[3]
    assert c.read()["Curriculum/tracks_failing"] == pytest.approx(2 / 5)  # tracks 1 and 4
    # Window 2: track 0 now fails too; the old counts decay.
    for _ in range(2):
        _feed(c, [3, 0, 0, 0, 0], [0, 0, 0, 0, 0], per_track=True)
        c.end_iteration()
    decayed = TRACK_DECAY * window + 2 * np.array([[3.0, 0.0], [0, 0], [0, 0], [0, 0], [0, 0]])
    np.testing.assert_allclose(c.track_shares(), _failure_shares(decayed, levels, 0.1), rtol=1e-5)
    np.testing.assert_allclose(c.sampler.track_cdf.numpy()[[2, 4]], 1.0)  # each level's last share ends at 1
    np.testing.assert_allclose(c.weights, 0.5)  # the level weights are the level curriculum's ('uniform')
    # Uniform track sampling keeps the shares and the kernel's uniform draw.
    u = Curriculum([0, 0, 1], 1, "uniform", interval=1, floor=0.02)
    _feed(u, [5, 5, 5], [5, 0, 0], per_track=True)
    u.end_iteration()
    assert not u.sampler.weighted_tracks and "Curriculum/tracks_failing" not in u.read()
    np.testing.assert_allclose(u.track_shares(), [0.5, 0.5, 1.0])
    with pytest.raises(ValueError, match="track sampling must be one of"):
        Curriculum([0], 1, "uniform", 1, 0.02, track_sampling="hard")


def test_failure_sampling_draws_each_track_by_its_share():
    """The spawn kernel of the captured step draws a level's track by the shares the host wrote."""
    env = warpquad.make_env(
        "race_circle",
        num_envs=4000,
        race__track=None,
        race__generator=[{"num_tracks": 4, "seed": 7, "loop": False, "n_gates": [3, 4]}, {"num_tracks": 2, "seed": 20}],
        race__track_sampling="failures",
    )
    c = env.curriculum
    counts = np.array([[10.0, 10.0], [10.0, 0.0], [0.0, 0.0], [6.0, 3.0], [8.0, 8.0], [8.0, 0.0]])
    state = c.state_dict()
    c.load_state_dict(state | {"track_counts": counts.tolist()})
    want = 0.5 * _failure_shares(counts, [[0, 1, 2, 3], [4, 5]], env.cfg.race.track_floor)
    for _ in range(3):  # every env crashes and respawns in each step
        env.view.qpos[:, 2] = -1.0
        env.step(torch.zeros(env.num_envs, 4))
        freq = np.bincount(env.track_index.numpy(), minlength=6) / env.num_envs
        np.testing.assert_array_less(np.abs(freq - want), 4 * np.sqrt(want * (1 - want) / env.num_envs))
    with pytest.raises(ValueError, match="6 tracks, this task 2"):
        Curriculum([0, 1], 1, "uniform", 1, 0.02).load_state_dict(c.state_dict())


def test_curriculum_is_logged_by_the_trainer(tmp_path):
    cfg = load_task_config(
        "race_random",
        [
            "num_envs=32",
            "runner.num_steps_per_env=8",
            "runner.max_iterations=2",
            "ppo.num_mini_batches=1",
            "ppo.num_learning_epochs=1",
            "race.curriculum_interval=1",
            "race.generator=[{num_tracks: 2, seed: 0, loop: false, n_gates: [3, 3]}, {num_tracks: 2, seed: 5}]",
        ],
    )
    trainer = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    calls = []
    real = trainer.env.curriculum.end_iteration
    trainer.env.curriculum.end_iteration = lambda: (calls.append(1), real())
    summary = trainer.learn()
    assert len(calls) == 2, "the trainer ends every iteration of the curriculum"
    keys = [f"Curriculum/level_{k}_{what}" for k in (0, 1) for what in ("success", "weight")]
    for h in trainer.history:
        assert set(keys) <= set(h)
    saved = json.loads((tmp_path / "run" / "summary.json").read_text())["final_metrics"]
    assert saved["Curriculum/level_0_weight"] == pytest.approx(summary["final_metrics"]["Curriculum/level_0_weight"])
    assert scalar_tag("Curriculum/level_0_weight") == "Curriculum/level_0_weight"  # its own TensorBoard group


def test_resume_continues_the_curriculum(tmp_path):
    """A checkpoint keeps the curriculum's weights, window and iteration count; --resume restores
    them (a resumed run would otherwise restart from uniform weights)."""
    cfg = load_task_config(
        "race_random",
        [
            "num_envs=32",
            "runner.num_steps_per_env=8",
            "runner.max_iterations=3",
            "ppo.num_mini_batches=1",
            "ppo.num_learning_epochs=1",
            "race.curriculum_interval=2",
            "race.generator=[{num_tracks: 2, seed: 0, loop: false, n_gates: [3, 3]}, {num_tracks: 2, seed: 5}]",
        ],
    )
    t1 = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    t1.learn(2)
    t1.env.curriculum.set_weights(np.array([0.8, 0.2]))  # as if progress had moved them
    t1.env.curriculum._window[:] = [[5.0, 1.0], [7.0, 3.0]]
    t1.env.curriculum._track_counts[:] = [[1.0, 0.0], [2.0, 2.0], [0.5, 0.0], [3.0, 1.0]]
    path = t1.save()
    t2 = Trainer(cfg, "cpu", tmp_path / "run", resume_from=path, quiet=True)
    c1, c2 = t1.env.curriculum, t2.env.curriculum
    np.testing.assert_allclose(c2.weights, [0.8, 0.2])
    np.testing.assert_allclose(c2.sampler.level_weight.numpy(), [0.8, 0.2])
    np.testing.assert_allclose(c2._window, c1._window)
    np.testing.assert_allclose(c2._track_counts, c1._track_counts)
    np.testing.assert_allclose(c2._track_window, c1._track_window)
    np.testing.assert_allclose(c2._previous, c1._previous)
    assert c2._iterations == c1._iterations == 2
    bad = Curriculum([0, 1, 2], 1, "progress", 1, 0.02)
    with pytest.raises(ValueError, match="2 levels, this task 3"):
        bad.load_state_dict(c1.state_dict())


# -- configuration and the race_random task -----------------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"race.tracks": ["circle", "split_s"]}, "race.track/tracks': race.track, race.tracks and race.generator"),
        ({"race.generator": [{"num_tracks": 2}]}, "race.track/generator'"),
        ({"race.track": None, "race.tracks": ["circle"], "race.generator": [{}]}, "race.tracks/generator'"),
        ({"race.track": None, "race.generator": [{"speed": 3}]}, "unknown config key 'race.generator[0].speed'"),
        ({"race.track": None, "race.generator": [{"n_gates": [1, 2]}]}, "'race.generator[0].n_gates'"),
        ({"race.track": None, "race.generator": [{"num_tracks": 0}]}, "'race.generator[0].num_tracks'"),
        ({"race.curriculum": "hardest"}, "choose from"),
        ({"race.curriculum_interval": 0}, "'race.curriculum_interval'"),
        ({"race.track_sampling": "hardest"}, "choose from"),
        ({"race.track_floor": 0.0}, "'race.track_floor'"),
    ],
)
def test_config_rules(overrides, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_task_config("race_circle", **overrides)


def test_default_track_is_circle():
    cfg = load_task_config("race_circle", **{"race.track": None})
    assert cfg.race.track == "circle" and cfg.race.tracks == [] and cfg.race.generator == []


def test_race_random_covers_circle_and_split_s_like_layouts():
    cfg = load_task_config("race_random")
    rc = cfg.race
    assert rc.track is None and not rc.tracks and len(rc.generator) == 4
    assert rc.gate_mode == "sphere" and rc.gate_radius == 0.5 and rc.start_pose_prob > 0
    assert rc.curriculum == "progress" and rc.num_obs == 46
    assert rc.obs_relative_gate and rc.obs_next_next_gate and rc.obs_gate_frame
    # circle meets the limits of level 1, split_s those of level 3 (its split-S dive included).
    assert limit_violation(track_limits_report(load_track("circle")), rc.generator[1]) is None
    assert limit_violation(track_limits_report(load_track("split_s")), rc.generator[3]) is None
    assert any(level.split_s_prob > 0 for level in rc.generator) and any(not level.loop for level in rc.generator)
    # ... but never those tracks themselves: the first tracks of each level are new layouts.
    from warpquad.trackgen import generate_track

    known = [np.array([g.position for g in load_track(n).gates]) for n in ("circle", "split_s")]
    for level in rc.generator:
        for j in range(3):
            pos = np.array([g.position for g in generate_track(level, level.seed + j).gates])
            assert all(p.shape != pos.shape or not np.allclose(p, pos, atol=0.5) for p in known)


# -- single-track evaluation of a multi-track policy ---------------------------------------------


def _play_module():
    return load_script("play.py")


def test_play_evaluates_a_multitrack_checkpoint_on_one_track(tmp_path, capsys):
    cfg = load_task_config(
        "race_random",
        [
            "num_envs=16",
            "runner.num_steps_per_env=4",
            "runner.max_iterations=1",
            "ppo.num_mini_batches=1",
            "ppo.num_learning_epochs=1",
            "race.generator=[{num_tracks: 3, seed: 0, loop: false, n_gates: [3, 4]}, {num_tracks: 2, seed: 9}]",
        ],
    )
    Trainer(cfg, "cpu", tmp_path / "run", quiet=True).learn()
    ckpt = tmp_path / "run" / "model_0.pt"
    play = _play_module()
    out = tmp_path / "eval.json"
    args = ["--checkpoint", str(ckpt), "--steps", "20", "--episodes", "12", "--json", str(out)]
    assert play.main([*args, "--track", "split_s"]) == 0
    m = json.loads(out.read_text())
    assert m["track"] == "split_s"
    ev = m["evaluation"]["nominal"]
    assert ev["episodes"] == 12 and {"gates_per_episode", "success_rate", "crash_rate"} <= set(ev)
    # Without --track: one line naming --track and the many-course evaluation (a lap is of one track).
    assert play.main(args) == 2
    err = capsys.readouterr().err
    assert "play.py --track" in err and "track_eval.py --courses" in err and len(err.strip().splitlines()) == 1


# -- one track: as before -------------------------------------------------------------------------


@pytest.mark.parametrize("task", ["race_circle", "race_splits_racer"])
def test_one_track_from_the_list_flies_like_the_single_track(task):
    """race.tracks = [its track] (one track: no draws) gives the very same rollout, RNG included."""
    base = warpquad.make_env(task, num_envs=64, race__gate_pos_noise=0.1)
    listed = warpquad.make_env(
        task, num_envs=64, race__gate_pos_noise=0.1, race__track=None, race__tracks=[base.cfg.race.track]
    )
    gens = [torch.Generator().manual_seed(1) for _ in range(2)]
    obs = [e.get_observations()["policy"] for e in (base, listed)]
    for _ in range(150):
        out = [e.step(pilot(e, o, 0.4, g)) for e, o, g in zip((base, listed), obs, gens, strict=True)]
        obs = [o[0]["policy"] for o in out]
        torch.testing.assert_close(obs[0], obs[1], rtol=0, atol=0)
        torch.testing.assert_close(out[0][1], out[1][1], rtol=0, atol=0)
        torch.testing.assert_close(out[0][2], out[1][2], rtol=0, atol=0)
    np.testing.assert_array_equal(base.view.rng.numpy(), listed.view.rng.numpy())
    assert (listed.track_index == 0).all() and base.num_gates == listed.num_gates
    assert "Curriculum/level_0_success" not in base.episode_stats()
