"""The seeded track generator: limits, presets, determinism, YAML round trip, CLI and config errors."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from warpquad.errors import ConfigError
from warpquad.schema import from_dict
from warpquad.tasks.race.config import RaceConfig, TrackGeneratorConfig
from warpquad.trackgen import (
    PRESETS,
    TrackGenConfig,
    generate_track,
    main,
    preset,
    split_s_pairs,
    track_limits_report,
)
from warpquad.tracks import Track, load_track, save_track

REPO = Path(__file__).resolve().parents[1]
KINDS = [("cf2", True), ("cf2", False), ("racer", True), ("racer", False)]
NEW_KINDS = [(name, loop) for name in PRESETS if name not in ("cf2", "racer") for loop in (True, False)]
SPLIT_KINDS = KINDS + [(name, loop) for name, loop in NEW_KINDS if PRESETS[name].get("split_s_prob", 0) > 0]
BORDER = RaceConfig().gate_border
"""The plane gate mode's frame border (m): every preset's frames, border included, clear the floor."""


def _forward(q: list[float]) -> np.ndarray:
    """The gate's local +x axis in the world frame (quaternion w,x,y,z)."""
    w, x, y, z = q
    return np.array([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)])


def _assert_within_limits(track: Track, cfg: TrackGenConfig) -> None:
    r = track_limits_report(track)
    lo, hi = cfg.gate_count_range
    assert lo <= len(track.gates) <= hi
    assert track.loop is cfg.loop
    assert cfg.min_spacing <= r["spacing_min"] <= r["spacing_max"] <= cfg.max_spacing
    assert r["turn_max"] <= cfg.max_turn
    assert r["climb_max"] <= cfg.max_climb
    assert cfg.height_range[0] <= r["height_min"] <= r["height_max"] <= cfg.height_range[1]
    assert r["gate_clearance_min"] >= cfg.min_clearance
    assert r["path_clearance_min"] >= cfg.min_clearance
    # Every leg is measured: n legs round a loop, n - 1 on an open course, less the pairs' dives.
    assert len(r["spacing"]) == len(track.gates) - (0 if track.loop else 1) - len(r["pairs"])
    # Direct checks of the raw positions, not through the report.
    pos = np.array([g.position for g in track.gates])
    assert pos[:, 2].min() >= cfg.height_range[0] and pos[:, 2].max() <= cfg.height_range[1]
    pairs = set(r["pairs"])
    n = len(pos)
    for i in range(n if track.loop else n - 1):
        j = (i + 1) % n
        if (i, j) not in pairs:
            assert cfg.min_spacing <= np.linalg.norm(pos[j] - pos[i]) <= cfg.max_spacing
    for g in track.gates:
        assert g.quat[1] == 0.0 and g.quat[2] == 0.0  # upright: yaw only
        assert math.isclose(math.hypot(*g.quat), 1.0, abs_tol=1e-12)
    # One gate size per track, gate_size scaled by a factor in gate_scale; frames clear the floor.
    sizes = {tuple(g.size) for g in track.gates}
    assert len(sizes) == 1
    (w, h), (lo_s, hi_s) = sizes.pop(), cfg.gate_scale
    assert cfg.gate_size[0] * lo_s <= w <= cfg.gate_size[0] * hi_s
    assert cfg.gate_size[1] * lo_s <= h <= cfg.gate_size[1] * hi_s
    assert pos[:, 2].min() - h / 2 > cfg.floor
    # Start pose: on the ground, start_distance (up to start_distance_max) behind gate 0, within
    # start_bearing_deg of its axis, facing gate 0, inside the world box.
    start, g0 = np.array(track.start_position), pos[0]
    assert start[2] == cfg.start_height
    to_gate = (g0 - start)[:2]
    assert cfg.start_distance - 2e-3 <= np.linalg.norm(to_gate) <= cfg.start_reach + 2e-3
    assert np.dot(_forward(track.start_quat)[:2], to_gate / np.linalg.norm(to_gate)) > 0.999
    off_axis = math.degrees(
        math.acos(min(1.0, np.dot(_forward(track.gates[0].quat)[:2], to_gate) / np.linalg.norm(to_gate)))
    )
    assert off_axis <= cfg.start_bearing_deg + 0.1
    low, high = np.array(track.world_low), np.array(track.world_high)
    # Split-S dives reach half the drop beyond the top gate, along its facing.
    apex = [
        pos[i, :2] + cfg.split_s_drop / 2 * _forward(track.gates[i].quat)[:2]
        for i in range(n - 1 if not track.loop else n)
        if np.array_equal(pos[i, :2], pos[(i + 1) % n, :2])
    ]
    inner = np.vstack([pos[:, :2], start[:2], *apex])
    assert np.all(inner >= low[:2] + cfg.world_margin - 1e-9)
    assert np.all(inner <= high[:2] - cfg.world_margin + 1e-9)
    assert low[2] == cfg.floor and pos[:, 2].max() + cfg.world_margin <= high[2]
    if cfg.arena is not None:  # the world box is the room, centred on the course
        x, y, z = cfg.arena
        assert list(low) == [-x / 2, -y / 2, cfg.floor] and list(high) == [x / 2, y / 2, cfg.floor + z]
        assert pos[:, 2].max() + h / 2 + cfg.world_margin <= high[2]  # the highest frame under the ceiling


@pytest.mark.parametrize(("name", "loop"), KINDS)
def test_generated_tracks_meet_their_limits(name: str, loop: bool) -> None:
    cfg = preset(name, loop=loop)
    for seed in range(50):
        _assert_within_limits(generate_track(cfg, seed), cfg)


@pytest.mark.parametrize(("name", "loop"), NEW_KINDS)
def test_arena_presets_meet_their_limits(name: str, loop: bool) -> None:
    cfg = preset(name, loop=loop)
    assert cfg.arena is not None
    widths = []
    for seed in range(30):
        t = generate_track(cfg, seed)
        _assert_within_limits(t, cfg)
        low_frame = min(g.position[2] - g.size[1] / 2 for g in t.gates) - BORDER
        assert low_frame > cfg.floor, seed  # the plane mode's frame too
        widths.append(t.gates[0].size[0])
    assert generate_track(cfg, 4) == generate_track(preset(name, loop=loop), 4)
    lo, hi = (cfg.gate_size[0] * k for k in cfg.gate_scale)
    assert max(widths) - min(widths) > 0.4 * (hi - lo)  # one size per track, drawn over the range


def test_presets_cover_sizes_and_scales_continuously() -> None:
    """0.4-1.5 m openings and 5-40 m arenas, with no gap between consecutive presets; every
    preset's frames (with the plane mode's border) clear the floor and fit under the ceiling."""
    cfgs = {name: preset(name) for name in PRESETS}
    ranges = sorted((c.gate_size[0] * c.gate_scale[0], c.max_gate_size[0]) for c in cfgs.values())
    lo, hi = ranges[0]
    for a, b in ranges[1:]:
        assert a <= hi, ranges
        hi = max(hi, b)
    assert lo <= 0.4 and hi >= 1.5
    assert cfgs["room"].arena[:2] == [5.0, 3.0] and cfgs["course40"].arena[:2] == [40.0, 40.0]
    for name, c in cfgs.items():
        h = c.max_gate_size[1]
        assert c.height_range[0] - h / 2 - BORDER > c.floor, name
        if c.arena is not None:
            assert c.height_range[1] + h / 2 + BORDER <= c.floor + c.arena[2], name
            assert c.world_margin >= max(c.max_gate_size) / 2 + BORDER, name  # frames inside the walls
    room = cfgs["room"]
    assert room.gate_size == [0.4, 0.4] and room.start_height <= 0.1  # a Crazyflie, from the floor


@pytest.mark.parametrize("loop", [True, False])
def test_small_room_fits_in_few_tries(loop: bool) -> None:
    """The tightest preset needs no long rejection runs: every seed fits within 60 layouts."""
    cfg = preset("room", loop=loop, max_tries=60)
    for seed in range(20):
        assert generate_track(cfg, seed) == generate_track(preset("room", loop=loop), seed)


def _digest(tracks: list[Track]) -> str:
    """Of everything a track file holds; quaternions to 1e-9 (their last bits follow the BLAS)."""
    data = [
        [t.name, t.loop, [[g.position, [round(q, 9) for q in g.quat], g.size] for g in t.gates]]
        + [t.start_position, [round(q, 9) for q in t.start_quat], t.world_low, t.world_high]
        for t in tracks
    ]
    return hashlib.sha256(json.dumps(data).encode()).hexdigest()[:16]


LEVEL3 = {
    "loop": True,
    "n_gates": [6, 9],
    "min_spacing": 4.0,
    "max_spacing": 13.5,
    "height_range": [0.8, 4.0],
    "max_turn": 2.6,
    "max_climb": 0.4,
    "gate_size": [1.5, 1.5],
    "split_s_prob": 0.3,
    "split_s_drop": 1.98,
    "min_clearance": 3.0,
    "start_distance": 3.0,
    "world_margin": 3.0,
}
"""Level 3 of race_random.yaml (split-S pairs, hairpins)."""


@pytest.mark.parametrize(
    ("name", "overrides", "first_seed", "digest"),
    [
        ("cf2", {}, 0, "830e44676b2a07f4"),
        ("cf2", {"loop": False}, 0, "04408affa711979d"),
        ("racer", {}, 0, "256ce4596ea02783"),
        ("racer", {"loop": False}, 0, "f9735423415210bf"),
        ("cf2", LEVEL3, 30000, "a9de5cedd0a46153"),
    ],
)
def test_point_gate_scale_keeps_earlier_tracks(name: str, overrides: dict, first_seed: int, digest: str) -> None:
    """Digests taken before gate_scale and arena existed: a point gate_scale draws no number and
    no arena changes nothing, so the training sets of existing configs stay the same."""
    cfg = preset(name, **overrides, gate_scale=[1.0, 1.0], arena=None)
    assert _digest([generate_track(cfg, first_seed + s) for s in range(5)]) == digest


@pytest.mark.parametrize("arena", [None, "room"])
def test_oblique_far_starts_meet_their_limits(arena: str | None) -> None:
    """start_bearing_deg and start_distance_max draw each track's start over the whole range, off
    gate 0's axis and facing it (split_s's start is 7 m out, 31 deg off), within every limit."""
    if arena is None:
        cfg = preset("cf2", **LEVEL3, start_distance_max=8.0, start_bearing_deg=45.0)
    else:
        cfg = preset("room", start_distance_max=1.6, start_bearing_deg=40.0)
    bearings, distances = [], []
    for seed in range(30):
        t = generate_track(cfg, 30000 + seed)
        _assert_within_limits(t, cfg)
        to_gate = (np.array(t.gates[0].position) - np.array(t.start_position))[:2]
        axis = _forward(t.gates[0].quat)[:2]
        bearings.append(math.degrees(math.atan2(axis[0] * to_gate[1] - axis[1] * to_gate[0], axis @ to_gate)))
        distances.append(float(np.linalg.norm(to_gate)))
    assert min(bearings) < -0.5 * cfg.start_bearing_deg and max(bearings) > 0.5 * cfg.start_bearing_deg
    assert max(distances) - min(distances) > 0.5 * (cfg.start_reach - cfg.start_distance)


def _dives_into_hairpins(track: Track, drop: float = 2.0, below: float = 1.4, turn_deg: float = 120.0) -> int:
    """Legs (not of a split-S pair) that drop more than `drop` to a gate below `below`, whose next
    leg turns more than `turn_deg` away."""
    p = np.array([g.position for g in track.gates])
    nxt, nxt2 = np.roll(p, -1, 0), np.roll(p, -2, 0)
    v1, v2 = (nxt - p)[:, :2], (nxt2 - nxt)[:, :2]
    paired = (np.linalg.norm(v1, axis=1) < 1e-6) | (np.linalg.norm(v2, axis=1) < 1e-6)
    cos = (v1 * v2).sum(1) / np.maximum(np.linalg.norm(v1, axis=1) * np.linalg.norm(v2, axis=1), 1e-12)
    sharp = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) > turn_deg
    return int(np.sum(~paired & (p[:, 2] - nxt[:, 2] > drop) & (nxt[:, 2] < below) & sharp))


def test_dive_prob_enters_sharp_turns_low_from_high() -> None:
    """dive_prob draws split_s's first-leg motif (a dive of more than 2 m into a low gate, then a
    hairpin), which level-3-like loops almost never hold without it, within every limit."""
    plain = preset("cf2", **LEVEL3)
    diving = preset("cf2", **LEVEL3, dive_prob=1.0)
    seeds = range(30000, 30060)
    without = sum(_dives_into_hairpins(generate_track(plain, s)) > 0 for s in seeds)
    with_dives = 0
    for s in seeds:
        t = generate_track(diving, s)
        _assert_within_limits(t, diving)
        with_dives += _dives_into_hairpins(t) > 0
    assert without <= 1 and with_dives >= 6, (without, with_dives)
    assert _dives_into_hairpins(load_track("split_s")) == 1  # the reference motif
    with pytest.raises(ConfigError, match="'trackgen.dive_prob'.*loops only"):
        preset("cf2", loop=False, dive_prob=0.5)


@pytest.mark.parametrize(("name", "loop"), SPLIT_KINDS)
def test_gates_face_along_the_path(name: str, loop: bool) -> None:
    cfg = preset(name, loop=loop, split_s_prob=0.5)
    for seed in range(25):
        t = generate_track(cfg, seed)
        pos = [np.array(g.position) for g in t.gates]
        n = len(pos)
        for i, g in enumerate(t.gates):
            prev = pos[(i - 1) % n] if loop or i > 0 else pos[i]
            nxt = pos[(i + 1) % n] if loop or i < n - 1 else pos[i]
            assert np.dot(_forward(g.quat), nxt - prev) > 0, (seed, i)


def test_same_seed_same_yaml_other_seeds_differ(tmp_path: Path) -> None:
    cfg = preset("cf2")
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    save_track(generate_track(cfg, 11), a)
    save_track(generate_track(preset("cf2"), 11), b)
    assert a.read_text() == b.read_text()
    layouts = {tuple(tuple(g.position) for g in generate_track(cfg, s).gates) for s in range(10)}
    assert len(layouts) == 10
    assert generate_track(cfg, 3).name == "gen_3"


def test_cli_round_trip_in_process(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "t.yaml"
    assert main(["generate", "--seed", "7", "--out", str(out), "--gates", "8"]) == 0
    assert "8 gates" in capsys.readouterr().out
    loaded = load_track(str(out))
    assert loaded == generate_track(preset("cf2", n_gates=8), 7)  # bit-identical floats
    assert loaded.name == "gen_7" and len(loaded.gates) == 8 and loaded.loop
    # The same layout as the shipped files: comment header, one line per gate.
    text = out.read_text()
    assert text.startswith("# Generated by: python -m warpquad.tracks generate --seed 7")
    assert sum(line.startswith("  - {position: ") for line in text.splitlines()) == 8
    again = tmp_path / "again.yaml"
    save_track(loaded, again, comment=text.splitlines()[0][2:])
    assert again.read_text() == text


def test_cli_arena_preset(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "room.yaml"
    assert main(["generate", "--seed", "2", "--out", str(out), "--preset", "room", "--open"]) == 0
    assert "open" in capsys.readouterr().out
    loaded = load_track(str(out))
    assert loaded == generate_track(preset("room", loop=False), 2)
    assert (loaded.world_low, loaded.world_high) == ([-2.5, -1.5, 0.0], [2.5, 1.5, 2.7])


def test_cli_subprocess_open_racer(tmp_path: Path) -> None:
    out = tmp_path / "open.yaml"
    cmd = [sys.executable, "-m", "warpquad.tracks", "generate", "--seed", "5", "--out", str(out)]
    res = subprocess.run([*cmd, "--open", "--preset", "racer"], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    loaded = load_track(str(out))
    assert loaded.loop is False
    assert loaded == generate_track(preset("racer", loop=False), 5)


@pytest.mark.parametrize(
    ("args", "key"),
    [
        (["--gates", "1"], "trackgen.n_gates"),
        (["--seed", "-3"], "seed"),
    ],
)
def test_cli_bad_arguments_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], key: str
) -> None:
    argv = ["generate", "--seed", "1", "--out", str(tmp_path / "t.yaml"), *args]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and f"'{key}'" in err and "\n" not in err
    assert main(["generate", "--seed", "1", "--out", str(tmp_path / "t.txt")]) == 2
    assert ".yaml" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["generate", "--seed", "1", "--out", str(tmp_path / "t.yaml"), "--preset", "nope"])


def test_open_and_looped_courses() -> None:
    for seed in range(10):
        loop, open_ = generate_track(preset("cf2"), seed), generate_track(preset("cf2", loop=False), seed)
        assert loop.loop and not open_.loop
        # A loop's closing leg is a leg like any other: it obeys the spacing and the turn at gate 0.
        r = track_limits_report(loop)
        closing = np.linalg.norm(np.subtract(loop.gates[0].position, loop.gates[-1].position))
        assert 2.0 <= closing <= 3.5
        assert len(r["turn_angles"]) == len(loop.gates)
        assert len(track_limits_report(open_)["turn_angles"]) == len(open_.gates) - 2


@pytest.mark.parametrize(("name", "loop"), SPLIT_KINDS)
def test_split_s_pairs_follow_the_probability(name: str, loop: bool) -> None:
    cfg = preset(name, loop=loop, split_s_prob=1.0)
    for seed in range(8):
        t = generate_track(cfg, seed)
        pairs = split_s_pairs(t)
        assert pairs, seed
        for top, bottom in pairs:
            a, b = t.gates[top], t.gates[bottom]
            assert bottom == (top + 1) % len(t.gates)  # flown top, then bottom
            assert a.position[:2] == b.position[:2]
            assert a.position[2] - b.position[2] == pytest.approx(cfg.split_s_drop, abs=1e-6)
            assert np.dot(_forward(a.quat), _forward(b.quat)) == pytest.approx(-1.0)  # the reversal
        _assert_within_limits(t, cfg)
    none = preset(name, loop=loop, split_s_prob=0.0)
    assert not any(split_s_pairs(generate_track(none, s)) for s in range(20))


def test_report_measures_the_shipped_tracks() -> None:
    circle = track_limits_report(load_track("circle"))
    assert circle["pairs"] == [] and circle["turn_max"] == pytest.approx(math.pi / 4, abs=1e-5)
    chord = 2 * 3.0 * math.sin(math.pi / 8)  # 3-D legs: the chord and a 0.5 m climb
    assert circle["spacing_min"] == pytest.approx(math.hypot(chord, 0.5), abs=1e-4)
    assert (circle["height_min"], circle["height_max"]) == (1.0, 2.0)
    split = track_limits_report(load_track("split_s"))
    assert split["pairs"] == [(3, 4)] and split["pair_drops"] == [pytest.approx(1.98)]
    assert len(split["spacing"]) == 6  # 7 legs round the loop, less the dive


@pytest.mark.parametrize(
    ("field", "value", "key"),
    [
        ("n_gates", 1, "trackgen.n_gates"),
        ("n_gates", [8, 5], "trackgen.n_gates"),
        ("min_spacing", -1.0, "trackgen.min_spacing"),
        ("max_spacing", 1.0, "trackgen.max_spacing"),
        ("height_range", [2.0, 1.0], "trackgen.height_range"),
        ("max_turn", 4.0, "trackgen.max_turn"),
        ("max_climb", 2.0, "trackgen.max_climb"),
        ("gate_size", [0.0, 1.0], "trackgen.gate_size"),
        ("split_s_prob", 1.5, "trackgen.split_s_prob"),
        ("split_s_drop", 0.5, "trackgen.split_s_drop"),
        ("min_clearance", 0.0, "trackgen.min_clearance"),
        ("start_height", 3.0, "trackgen.start_height"),
        ("world_margin", 0.1, "trackgen.world_margin"),
        ("max_tries", 0, "trackgen.max_tries"),
        ("start_distance_max", 1.0, "trackgen.start_distance_max"),  # below cf2's 1.3 m start_distance
        ("start_bearing_deg", 90.0, "trackgen.start_bearing_deg"),
        ("dive_prob", 1.5, "trackgen.dive_prob"),
        ("dive_turn_deg", 180.0, "trackgen.dive_turn_deg"),
        ("start_bearing_deg", -10.0, "trackgen.start_bearing_deg"),
        ("gate_scale", [1.2, 1.0], "trackgen.gate_scale"),
        ("gate_scale", [0.0, 1.0], "trackgen.gate_scale"),
        ("gate_scale", [1.0], "trackgen.gate_scale"),
        ("gate_scale", [1.0, 1.5], "trackgen.split_s_drop"),  # the largest gate (1.5 m) tops the 1.3 m drop
        ("gate_scale", [1.0, 1.7], "trackgen.split_s_drop"),
        ("arena", [5.0, 3.0], "trackgen.arena"),
        ("arena", [5.0, -3.0, 3.0], "trackgen.arena"),
        ("arena", [3.0, 20.0, 5.0], "trackgen.arena"),  # no room inside cf2's 1.5 m world margin
        ("arena", [20.0, 20.0, 3.5], "trackgen.arena"),  # gates up to 2.5 m need a 4.5 m ceiling
    ],
)
def test_invalid_config_names_the_key(field: str, value: object, key: str) -> None:
    with pytest.raises(ConfigError, match=f"'{key}'") as e:
        preset("cf2", **{field: value})
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"gate_scale": [1.0, 2.5]}, "min_clearance"),  # 1 m gates, 0.9 m apart
        ({"gate_scale": [1.0, 2.2]}, "height_range"),  # a 0.88 m gate 0.42 m up cuts the floor
        ({"world_margin": 0.2}, "world_margin"),  # less than half the largest (0.6 m) gate
        ({"arena": [1.2, 1.2, 2.7]}, "arena"),  # no room for the 0.8 m start distance
        ({"arena": [5.0, 3.0, 2.4]}, "arena"),  # the highest frame 1.8 + 0.3 m up, 0.4 m margin
        ({"min_spacing": 5.0, "max_spacing": 6.0}, "arena"),  # beyond the diagonal, climb included
    ],
)
def test_invalid_room_config_names_the_key(overrides: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=f"'trackgen.{key}'") as e:
        preset("room", **overrides)
    assert "\n" not in str(e.value)


def test_generator_yaml_keys() -> None:
    """gate_scale and arena are race.generator keys, checked as in the task YAML."""
    level = {"num_tracks": 2, "seed": 5, **PRESETS["room"]}
    cfg = from_dict(TrackGeneratorConfig, level, prefix="race.generator[1].")
    assert cfg.arena == [5.0, 3.0, 2.7] and cfg.gate_scale == [1.0, 1.5]
    assert generate_track(cfg, cfg.seed) == generate_track(preset("room"), 5)
    for bad in ({"arena": 5.0}, {"arena": [5.0, 3.0]}, {"gate_scale": [2.0, 1.0]}, {"gate_scale": "big"}):
        with pytest.raises(ConfigError, match=rf"'race\.generator\[1\]\.{next(iter(bad))}") as e:
            from_dict(TrackGeneratorConfig, {**level, **bad}, prefix="race.generator[1].")
        assert "\n" not in str(e.value)


def test_other_errors_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="known: cf2, course40, hall, racer, room, studio"):
        preset("nope")
    with pytest.raises(ConfigError, match="'seed'"):
        generate_track(TrackGenConfig(), -1)
    with pytest.raises(ConfigError, match="met the limits in 20 tries"):
        generate_track(TrackGenConfig(min_clearance=50.0, max_tries=20), 0)
