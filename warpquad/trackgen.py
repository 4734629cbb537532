"""Seeded generator of feasible race-gate layouts.

`generate_track(cfg, seed)` builds a course whose spacing, turn, climb and height limits hold by
construction, then measures the finished (rounded) track with `track_limits_report` and retries
with fresh draws from the same seeded stream until every limit and clearance holds, so one seed
always gives one track.

The plan is a chain of stations joined by straight legs. A station is one gate, or a split-S pair
(two gates at the same x, y, flown top then bottom, the course reversing its heading in the
vertical plane as in split_s.yaml gates 3 -> 4). Open courses are a random walk of headings and
climbs. Loops draw their turns so that they sum to a whole number of revolutions (a pair's
reversal counting half a turn), then move turns and leg lengths together, within their bounds,
until the polygon closes, and fit the heights to the climb limit of every leg, the closing leg
included: a random walk with a bolted-on closing leg would rarely meet the limits there.

In an arena (a room whose walls are the crash box) the finished plan is turned about the
vertical to a heading at which it fits the walls: every other limit is invariant under the turn,
so only courses too large in every heading are redrawn, and those with shorter legs each time.

Gates stand upright (yaw-only quaternions) and face the bisector of the incoming and outgoing
legs, so their +x axis points along the path. All gates of a track have one size, gate_size
times a factor drawn per track from gate_scale; the layout's limits hold for the largest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from warpquad.errors import ConfigError
from warpquad.schema import CFG_DIR, from_dict, read_yaml, require
from warpquad.tracks import Gate, Track

_HORIZONTAL_EPS = 1e-6
"""Two gates closer than this in x, y are a vertical (split-S) pair."""
_ROUND = 3
"""Positions are rounded to mm; the limits are checked on the rounded track."""
_INSET = 0.99
"""Sampling stays this far inside the limits, so rounding to mm cannot break them."""
_TURN_SLACK = 0.1
"""A loop's turns close their revolution using at most 90% of their range (not all at the limit)."""
_ARENA_HEADINGS = 90
"""Headings (over half a turn) at which a course is tried against an arena's walls."""
_ARENA_SHRINK = 0.93
"""Each course too large for its arena shrinks the range of the next one's leg lengths by this."""
_ARENA_SLACK = 0.01
"""Plans fit the arena this much (m) inside its margins, so rounding to mm cannot break them."""


@dataclass
class TrackGenConfig:
    """Limits of a generated course. The defaults suit a Crazyflie (the scale of circle.yaml);
    `preset(name)` gives the named limits of PRESETS, from a Crazyflie room to 40 m courses."""

    n_gates: int | list[int] = field(default_factory=lambda: [6, 10])
    """Gate count (a split-S pair counts 2): a value, or an inclusive [low, high] range drawn per track."""
    min_spacing: float = 2.0
    """Least distance (m) between consecutive gates (circle.yaml: 2.3 m)."""
    max_spacing: float = 3.5
    """Largest distance (m) between consecutive gates."""
    height_range: list[float] = field(default_factory=lambda: [0.8, 2.5])
    """Lowest and highest gate centre (m) (circle.yaml: 1.0 to 2.0 m)."""
    max_turn: float = 1.31
    """Largest horizontal heading change at a gate (rad, 75 deg; circle.yaml turns 45 deg). At a
    split-S pair: the deviation from a straight reversal."""
    max_climb: float = 0.35
    """Largest climb or descent angle of a leg between gates (rad, 20 deg; circle.yaml: 12 deg)."""
    gate_size: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """Opening width and height (m), before gate_scale."""
    gate_scale: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """Inclusive [low, high] range of a factor drawn once per track (uniformly) that multiplies
    gate_size for all its gates, so one policy meets many opening sizes. low == high draws no
    number: the tracks stay those of a config without the field. Every limit that depends on the
    gate size holds for the largest gate, gate_size * high."""
    loop: bool = True
    """Closed course (after the last gate comes the first) or an open one."""
    split_s_prob: float = 0.0
    """Chance that a station is a split-S pair, where one fits: not the first or last station, not
    next to another pair, and (loops) far enough from the other pairs to climb back the drop. If
    layouts keep failing, the chance is halved every eighth of max_tries (fewer pairs, not none)."""
    split_s_drop: float = 1.3
    """Height (m) between the top and bottom gate of a split-S pair (split_s.yaml: 1.98 m)."""
    dive_prob: float = 0.0
    """Loops: the chance that a station turning by more than dive_turn_deg is entered in a dive:
    drawn within 0.3 m of the bottom of height_range, the station before it as high as that leg's
    climb allows (split_s's first leg drops 2.63 m to a gate 1.05 m up, then turns 128 degrees;
    without this, 1 of 256 courses at its scale has such a leg: bench/track_motifs.py). 0: the
    heights are drawn without regard to the turns."""
    dive_turn_deg: float = 100.0
    """The least turn (deg, after the gate) of a station that dive_prob may enter in a dive."""
    min_clearance: float = 1.5
    """Least distance (m) from a gate centre to any other gate or leg it is not an end of
    (split-S dives included), so the course never crosses itself through or beside a gate."""
    start_distance: float = 1.3
    """The start pose stands this far (m, horizontally) behind gate 0, facing it; it and its
    take-off line to gate 0 keep a gate size away from every other gate."""
    start_distance_max: float | None = None
    """If set, the start's distance is drawn per track in [start_distance, start_distance_max] (m)."""
    start_bearing_deg: float = 0.0
    """The start's bearing from gate 0 is drawn per track within +-this (deg) of straight behind
    it, and the start pose faces gate 0: a take-off that meets the gate obliquely, as split_s's
    start (7 m out, 31 deg off its gate 0's axis) does. 0: straight behind."""
    start_height: float = 0.2
    """Height (m) of the start pose: on the ground, as in the shipped tracks."""
    world_margin: float = 1.5
    """The world box is the bounding box of gates, split-S dives and start, grown by this (m)
    (with an arena: their least distance to its walls and, for the gates' frames, its ceiling)."""
    floor: float = 0.0
    """Lower z of the world box (m)."""
    arena: list[float] | None = None
    """[x, y, z] size (m) of the room the course is flown in, or None for open air. The course
    (gates, split-S dives, start pose) keeps world_margin from its walls and the gates' frames
    world_margin from its ceiling (floor + z); the room, centred on the course in x, y, is the
    world box (leaving it is a crash), so a policy learns where the walls are."""
    max_tries: int = 5000
    """Layouts drawn before giving up on a config whose limits cannot be met together."""

    def __post_init__(self) -> None:
        lo, hi = self.gate_count_range
        least = 3 if self.loop else 2
        require(least <= lo <= hi, "n_gates", f"needs a count or [low, high] with {least} <= low <= high")
        require(self.min_spacing > 0, "min_spacing", "must be > 0")
        require(self.max_spacing > self.min_spacing, "max_spacing", "must be > min_spacing")
        hr = self.height_range
        require(len(hr) == 2 and hr[0] < hr[1], "height_range", "needs [low, high] with low < high")
        require(0 < self.max_turn < math.pi, "max_turn", "must be in (0, pi) rad")
        require(0 <= self.max_climb < math.pi / 2, "max_climb", "must be in [0, pi/2) rad")
        require(len(self.gate_size) == 2 and min(self.gate_size) > 0, "gate_size", "needs 2 positive sizes")
        gs = self.gate_scale
        require(len(gs) == 2 and 0 < gs[0] <= gs[1], "gate_scale", "needs [low, high] with 0 < low <= high")
        big = self.max_gate_size
        require(0 <= self.split_s_prob <= 1, "split_s_prob", "must be in [0, 1]")
        require(self.split_s_drop > big[1], "split_s_drop", "must exceed the (largest) gate height")
        fits = self.split_s_prob == 0 or self.split_s_drop <= hr[1] - hr[0]
        require(fits, "split_s_drop", "must fit in height_range when split_s_prob > 0")
        require(0 <= self.dive_prob <= 1, "dive_prob", "must be in [0, 1]")
        require(self.dive_prob == 0 or self.loop, "dive_prob", "loops only (an open course draws its heights in order)")
        require(0 < self.dive_turn_deg < 180, "dive_turn_deg", "must be in (0, 180) deg")
        require(self.min_clearance > 0, "min_clearance", "must be > 0")
        require(self.min_clearance >= max(big), "min_clearance", "must be >= the largest gate size")
        require(self.start_distance > 0, "start_distance", "must be > 0")
        far = self.start_distance_max is None or self.start_distance_max >= self.start_distance
        require(far, "start_distance_max", "must be >= start_distance")
        require(0 <= self.start_bearing_deg < 90, "start_bearing_deg", "must be in [0, 90) deg")
        require(self.floor < self.start_height < hr[0], "start_height", "must be above floor, below gates")
        clear = hr[0] - big[1] / 2 > self.floor
        require(clear, "height_range", "the lowest (largest) gate's frame must clear the floor")
        require(self.world_margin >= max(big) / 2, "world_margin", "must be >= half the largest gate")
        require(self.max_tries >= 1, "max_tries", "must be >= 1")
        if self.arena is not None:
            self._check_arena()
        if self.loop and self.split_s_prob == 0:
            need = 2 * math.pi / ((1 - _TURN_SLACK) * _INSET * hi)
            require(self.max_turn >= need, "max_turn", f"a loop of {hi} gates needs >= {need:.3f} rad")

    def _check_arena(self) -> None:
        """Reject rooms no course of the limits can fit (the rest is left to the sampling)."""
        a, m, hr = self.arena, self.world_margin, self.height_range
        require(len(a) == 3 and min(a) > 0, "arena", "needs [x, y, z] with positive sizes")
        inner = (a[0] - 2 * m, a[1] - 2 * m)
        require(min(inner) > 0, "arena", "must be more than 2 world_margin wide on x and y")
        reach = math.hypot(*inner)  # the farthest two points of the course can be apart in x, y
        require(self.min_spacing <= math.hypot(reach, hr[1] - hr[0]), "arena", "too small for min_spacing")
        require(self.start_reach <= reach, "arena", "too small for start_distance")
        top = hr[1] + self.max_gate_size[1] / 2 + m  # the highest frame and its margin
        require(top <= self.floor + a[2], "arena", "too low: height_range high + half a gate + world_margin")

    @property
    def start_reach(self) -> float:
        """The farthest the start pose may stand from gate 0 (m, horizontally)."""
        return self.start_distance if self.start_distance_max is None else self.start_distance_max

    @property
    def max_gate_size(self) -> list[float]:
        """The largest gate a track may draw (width, height): gate_size * gate_scale high."""
        return [s * self.gate_scale[1] for s in self.gate_size]

    @property
    def gate_count_range(self) -> tuple[int, int]:
        """n_gates as an inclusive (low, high) pair."""
        n = self.n_gates
        if isinstance(n, int):
            return n, n
        require(len(n) == 2, "n_gates", "needs a count or [low, high]")
        return int(n[0]), int(n[1])


PRESET_DIR = CFG_DIR / "generators"
"""The named presets, one YAML file each: overrides of the TrackGenConfig defaults, from a Crazyflie
room to 40 m courses, so that one policy can be trained across gate sizes 0.4-1.5 m and arenas
5-40 m (cf2, racer, room, studio, hall, course40; each file's header says what it is)."""


def _read_presets() -> dict[str, dict[str, Any]]:
    return {path.stem: read_yaml(path) for path in sorted(PRESET_DIR.glob("*.yaml"))}


PRESETS: dict[str, dict[str, Any]] = _read_presets()
"""Preset name -> its overrides, as read from PRESET_DIR."""


def preset(name: str, **overrides: Any) -> TrackGenConfig:
    """A fresh TrackGenConfig of the named preset, with keyword overrides."""
    if name not in PRESETS:
        raise ConfigError(f"unknown trackgen preset '{name}' (known: {', '.join(PRESETS)})")
    return from_dict(TrackGenConfig, {**PRESETS[name], **overrides}, prefix="trackgen.")


def yaw_quat(yaw: float) -> list[float]:
    """Upright w,x,y,z quaternion of a heading, normalized to a fixed point so load_track's
    normalization leaves it bit-identical (a saved track loads back equal)."""
    yaw = _wrap(yaw)  # w >= 0
    q = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    for _ in range(8):
        n = math.sqrt(sum(x * x for x in q))
        nq = [x / n for x in q]
        if nq == q:
            break
        q = nq
    return [x + 0.0 for x in q]  # no -0.0


def _heading(v: np.ndarray) -> np.ndarray:
    return np.array([math.cos(v), math.sin(v)]) if np.ndim(v) == 0 else np.stack([np.cos(v), np.sin(v)], -1)


def _bearing(a: np.ndarray, b: np.ndarray) -> float:
    """Yaw (rad) of the horizontal direction from a to b."""
    return math.atan2(float(b[1] - a[1]), float(b[0] - a[0]))


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _gate_yaw(g: Gate) -> float:
    w, _, _, z = g.quat
    return 2 * math.atan2(z, w)


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = 0.0 if not ab.any() else float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def split_s_pairs(track: Track) -> list[tuple[int, int]]:
    """(top, bottom) index pairs: consecutive gates at the same x, y, the first higher."""
    n = len(track.gates)
    last = n if track.loop else n - 1
    out = []
    for i in range(last):
        a, b = track.gates[i].position, track.gates[(i + 1) % n].position
        if math.hypot(a[0] - b[0], a[1] - b[1]) < _HORIZONTAL_EPS and a[2] > b[2]:
            out.append((i, (i + 1) % n))
    return out


def _path(track: Track, pairs: list[tuple[int, int]]) -> tuple[list[np.ndarray], list[set[int]]]:
    """Path nodes (gate centres, plus the apex of each split-S dive, half the drop beyond the top
    gate) and, per segment, the gates it belongs to: its ends, a pair counting as one unit (the
    legs into and out of a pair pass a drop away from its other gate by design)."""
    tops = dict(pairs)
    partner = {**tops, **{b: a for a, b in pairs}}
    nodes: list[np.ndarray] = []
    owner: list[set[int]] = []  # gates a node belongs to
    for i, g in enumerate(track.gates):
        nodes.append(np.array(g.position, dtype=float))
        owner.append({i, partner.get(i, i)})
        if i in tops:
            j = tops[i]
            top, bot = np.array(g.position), np.array(track.gates[j].position)
            r = (top[2] - bot[2]) / 2
            yaw = _gate_yaw(g)
            nodes.append(np.array([top[0] + r * math.cos(yaw), top[1] + r * math.sin(yaw), (top[2] + bot[2]) / 2]))
            owner.append({i, j})
    segs = list(range(len(nodes) if track.loop else len(nodes) - 1))
    seg_owner = [owner[k] | owner[(k + 1) % len(nodes)] for k in segs]
    return nodes, seg_owner


def track_limits_report(track: Track) -> dict[str, Any]:
    """Measured limits of a track, in the terms of TrackGenConfig (angles in rad, lengths in m).

    Legs are the segments between consecutive gates except the vertical one of a split-S pair
    (`pairs`, `pair_drops`). `turn_angles`: horizontal heading change at each gate with a leg on both
    sides (at a pair: deviation of the outgoing leg from a straight reversal of the incoming one).
    `climb_angles`: signed leg slopes. `gate_clearance_min`: least distance between two gates that
    are not consecutive; `path_clearance_min`: least distance from a gate centre to a path segment
    it is not an end of; `start_clearance_min`: least distance from the start pose and its take-off
    line to gate 0 to any other gate. `gate_sizes`: (width, height) of each gate; `gate_bottom`,
    `gate_top`: lowest and highest z of a gate's opening; `course_low`, `course_high`: x, y bounding
    box of gates, split-S dive apexes and start pose; `world_low`, `world_high`: the world box.
    """
    gates = track.gates
    n = len(gates)
    pos = [np.array(g.position, dtype=float) for g in gates]
    pairs = split_s_pairs(track)
    tops = dict(pairs)
    bottoms = {b: a for a, b in pairs}

    def nxt(i: int) -> int | None:
        return (i + 1) % n if track.loop or i + 1 < n else None

    def prv(i: int) -> int | None:
        return (i - 1) % n if track.loop or i > 0 else None

    spacing, climbs = [], []
    for i in range(n):
        j = nxt(i)
        if j is None or tops.get(i) == j:
            continue
        d = pos[j] - pos[i]
        spacing.append(float(np.linalg.norm(d)))
        climbs.append(math.atan2(d[2], math.hypot(d[0], d[1])))

    turns = []
    for i in range(n):
        if i in bottoms:
            continue
        exit_ = tops.get(i, i)
        p, q = prv(i), nxt(exit_)
        if p is None or q is None:
            continue
        h_in = pos[i] - pos[p]
        h_out = pos[q] - pos[exit_]
        if i in tops:
            h_out = -h_out
        ang = math.atan2(h_out[1], h_out[0]) - math.atan2(h_in[1], h_in[0])
        turns.append(abs(_wrap(ang)))

    neighbours = {(i, nxt(i)) for i in range(n)} | {(nxt(i), i) for i in range(n)}
    gate_clear = [
        float(np.linalg.norm(pos[i] - pos[j])) for i in range(n) for j in range(i + 1, n) if (i, j) not in neighbours
    ]
    nodes, seg_owner = _path(track, pairs)
    path_clear = [
        _seg_dist(pos[g], nodes[k], nodes[(k + 1) % len(nodes)])
        for g in range(n)
        for k, owners in enumerate(seg_owner)
        if g not in owners
    ]
    start = np.array(track.start_position, dtype=float)
    start_clear = [_seg_dist(pos[g], start, pos[0]) for g in range(1, n)]
    heights = [float(p[2]) for p in pos]
    sizes = [(float(g.size[0]), float(g.size[1])) for g in gates]
    course = np.array([*(p[:2] for p in nodes), start[:2]])
    inf = math.inf
    return {
        "n_gates": n,
        "loop": track.loop,
        "pairs": pairs,
        "pair_drops": [float(pos[a][2] - pos[b][2]) for a, b in pairs],
        "spacing": spacing,
        "spacing_min": min(spacing, default=inf),
        "spacing_max": max(spacing, default=-inf),
        "turn_angles": turns,
        "turn_max": max(turns, default=0.0),
        "climb_angles": climbs,
        "climb_max": max((abs(c) for c in climbs), default=0.0),
        "heights": heights,
        "height_min": min(heights),
        "height_max": max(heights),
        "gate_clearance_min": min(gate_clear, default=inf),
        "path_clearance_min": min(path_clear, default=inf),
        "start_clearance_min": min(start_clear, default=inf),
        "gate_sizes": sizes,
        "gate_bottom": min(z - h / 2 for z, (_, h) in zip(heights, sizes, strict=True)),
        "gate_top": max(z + h / 2 for z, (_, h) in zip(heights, sizes, strict=True)),
        "course_low": [float(v) for v in course.min(0)],
        "course_high": [float(v) for v in course.max(0)],
        "world_low": [float(v) for v in track.world_low],
        "world_high": [float(v) for v in track.world_high],
    }


def _sizes_ok(report: dict[str, Any], cfg: TrackGenConfig) -> bool:
    """Every gate the same size, within gate_size * gate_scale."""
    sizes = set(report["gate_sizes"])
    (w, h), lo, hi = cfg.gate_size, *cfg.gate_scale
    return len(sizes) == 1 and all(w * lo <= a <= w * hi and h * lo <= b <= h * hi for a, b in sizes)


def _arena_ok(report: dict[str, Any], cfg: TrackGenConfig) -> bool:
    """With an arena: the world box is the room, from the floor up, and the course keeps
    world_margin from its walls and the gates' frames world_margin from its ceiling."""
    if cfg.arena is None:
        return True
    low, high, m = np.array(report["world_low"]), np.array(report["world_high"]), cfg.world_margin
    room = bool(np.allclose(high - low, cfg.arena, rtol=0, atol=1e-9)) and low[2] == cfg.floor
    walls = np.all(report["course_low"] >= low[:2] + m) and np.all(report["course_high"] <= high[:2] - m)
    return room and bool(walls) and report["gate_top"] + m <= high[2]


def limit_violation(report: dict[str, Any], cfg: TrackGenConfig) -> str | None:
    """The first limit of cfg that a measured track breaks, or None."""
    lo, hi = cfg.gate_count_range
    hr = cfg.height_range
    checks = [
        (lo <= report["n_gates"] <= hi, "n_gates"),
        (report["loop"] == cfg.loop, "loop"),
        (report["spacing_min"] >= cfg.min_spacing, "min_spacing"),
        (report["spacing_max"] <= cfg.max_spacing, "max_spacing"),
        (report["turn_max"] <= cfg.max_turn, "max_turn"),
        (report["climb_max"] <= cfg.max_climb, "max_climb"),
        (hr[0] <= report["height_min"] and report["height_max"] <= hr[1], "height_range"),
        (cfg.split_s_prob > 0 or not report["pairs"], "split_s_prob"),
        (all(abs(d - cfg.split_s_drop) < 1e-6 for d in report["pair_drops"]), "split_s_drop"),
        (report["gate_clearance_min"] >= cfg.min_clearance, "min_clearance (gates)"),
        (report["path_clearance_min"] >= cfg.min_clearance, "min_clearance"),
        (report["start_clearance_min"] >= max(cfg.max_gate_size), "start_distance (start near a gate)"),
        (_sizes_ok(report, cfg), "gate_scale"),
        (report["gate_bottom"] > cfg.floor, "height_range (a frame below the floor)"),
        (_arena_ok(report, cfg), "arena"),
    ]
    return next((key for ok, key in checks if not ok), None)


@dataclass
class _Plan:
    """Stations of a course before rounding: x, y, entry height, pair flag and gate yaw, and the
    start pose's x, y (None: start_distance straight behind gate 0)."""

    xy: np.ndarray
    z: np.ndarray
    pair: np.ndarray
    yaw: np.ndarray
    start: np.ndarray | None = None

    def start_xy(self, cfg: TrackGenConfig) -> np.ndarray:
        if self.start is not None:
            return self.start
        return self.xy[0] - cfg.start_distance * _heading(self.yaw[0])


def _place_start(rng: np.random.Generator, cfg: TrackGenConfig, plan: _Plan) -> _Plan:
    """The plan with its start drawn at a bearing and distance from gate 0 (start_bearing_deg,
    start_distance_max); unchanged, and no number drawn, when neither is set."""
    if cfg.start_bearing_deg == 0 and cfg.start_distance_max is None:
        return plan
    bearing = math.radians(cfg.start_bearing_deg) * rng.uniform(-1.0, 1.0)
    d = float(rng.uniform(cfg.start_distance, cfg.start_reach))
    start = plan.xy[0] - d * _heading(plan.yaw[0] + bearing)
    return _Plan(plan.xy, plan.z, plan.pair, plan.yaw, start)


def _pair_gap(cfg: TrackGenConfig) -> int:
    """Least number of legs between two pairs: at least 3 (two gates between: back-to-back
    reversals zigzag over the same ground), and enough to climb back a drop on a loop."""
    per_leg = 0.5 * cfg.max_spacing * math.sin(cfg.max_climb)
    return max(3, math.ceil(cfg.split_s_drop / per_leg) if per_leg > 0 else 10**6)


def _place_pairs(rng: np.random.Generator, cfg: TrackGenConfig, n: int, prob: float) -> list[bool]:
    """Which stations are split-S pairs, for a course of n gates (a pair takes 2)."""
    gap = _pair_gap(cfg)
    flags: list[bool] = []
    gates, last_pair, first_pair = 0, None, None
    while gates < n:
        s = len(flags)
        left = n - gates  # gates still to place, this station included
        ok = s >= 1 and left >= 3 and (last_pair is None or s - last_pair >= gap)
        if ok and cfg.loop:  # legs from here round to the first pair
            ok = (left - 2) + 1 + (s if first_pair is None else first_pair) >= gap
        pair = bool(rng.random() < prob) and ok
        flags.append(pair)
        gates += 2 if pair else 1
        if pair:
            last_pair = s
            first_pair = s if first_pair is None else first_pair
    return flags


def _turn_boxes(cfg: TrackGenConfig, pair: np.ndarray, side: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-station turn bounds. A split-S comes back under its incoming leg, so its deviation from
    a straight reversal must be large enough (to `side`, +-1) to keep the gates before and after it
    min_clearance apart: 2 min_spacing sin(delta/2) >= min_clearance, eased a little because the
    two gates are also a drop apart in height."""
    t_max = cfg.max_turn * _INSET
    need = 2 * math.asin(min(1.0, cfg.min_clearance / (2 * cfg.min_spacing)))
    t_min = min(0.8 * need, 0.75 * t_max)
    lo = np.where(pair, np.where(side > 0, t_min, -t_max), -t_max)
    hi = np.where(pair, np.where(side > 0, t_max, -t_min), t_max)
    return lo, hi


def _climb_bound(cfg: TrackGenConfig, leg: np.ndarray) -> np.ndarray:
    """Largest |dz| of a leg of horizontal length `leg`: the climb angle, and max_spacing in 3-D."""
    by_angle = leg * math.tan(cfg.max_climb * _INSET)
    by_length = np.sqrt(np.maximum((cfg.max_spacing * _INSET) ** 2 - leg**2, 0.0))
    return np.minimum(by_angle, by_length)


def _project(x: np.ndarray, a: np.ndarray, b: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A point of {a x = b} within [lo, hi] near x, by alternating projections (ends on the plane)."""
    pinv = a.T @ np.linalg.inv(a @ a.T)
    for _ in range(60):  # a feasible start converges in well under 60; more rarely helps
        x = x - pinv @ (a @ x - b)
        if np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9):
            break
        x = np.clip(x, lo, hi)
    return x - pinv @ (a @ x - b)


def _close_polygon(
    delta: np.ndarray, leg: np.ndarray, pair: np.ndarray, box: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, np.ndarray] | None:
    """Turns and leg lengths near the drawn ones whose legs sum to zero (the loop closes), within
    their bounds and with the turns' sum kept: projected Gauss-Newton on the 2-D closure gap.

    Closing by the lengths alone (tried first: it is cheap) fails on most split-S loops, whose
    lengths may vary by less than 2x while the turns are far from closing; moving turns and lengths
    together closes them in a few steps. The turn at station 0 swings no leg (the legs' headings are
    counted from station 1's): it takes up the change of the turns' sum.
    """
    d_lo, d_hi, l_lo, l_hi = box
    m = len(leg)
    u = _heading(np.concatenate([[0.0], np.cumsum(delta[1:] + math.pi * pair[1:])]))
    if np.linalg.matrix_rank(u) == 2:
        by_length = _project(leg, u.T, np.zeros(2), l_lo, l_hi)
        if np.all(by_length >= l_lo - 1e-9) and np.all(by_length <= l_hi + 1e-9):
            return delta, np.clip(by_length, l_lo, l_hi)
    lo, hi = np.concatenate([d_lo, l_lo]), np.concatenate([d_hi, l_hi])
    x = np.concatenate([delta, leg])
    scale = float(leg.mean()) ** 2  # a metre of length weighs like a radian of turn
    weight = np.concatenate([np.ones(m), np.full(m, scale)])
    best, since_best = math.inf, 0
    for _ in range(60):
        d, length = x[:m], x[m:]
        heading = np.concatenate([[0.0], np.cumsum(d[1:] + math.pi * pair[1:])])
        u = _heading(heading)
        gap = (length[:, None] * u).sum(0)
        size = float(np.linalg.norm(gap))
        if size < 1e-6:  # a micrometre; the report measures the real closing leg
            return x[:m], x[m:]
        best, since_best = (size, 0) if size < 0.99 * best else (best, since_best + 1)
        if since_best > 8:  # stuck against the bounds
            return None
        perp = np.stack([-u[:, 1], u[:, 0]], -1) * length[:, None]
        jd = np.cumsum(perp[::-1], 0)[::-1].T  # turn j swings every leg from j on
        jd[:, 0] = 0.0
        a = np.vstack([np.hstack([jd, u.T]), np.concatenate([np.ones(m), np.zeros(m)])])
        b = np.concatenate([-gap, [0.0]])
        w = weight.copy()
        for _ in range(2):  # freeze variables at a bound that the step would push past it
            step = w * (a.T @ np.linalg.lstsq((a * w) @ a.T, b, rcond=None)[0])
            stuck = ((x <= lo + 1e-12) & (step < 0)) | ((x >= hi - 1e-12) & (step > 0))
            w[stuck] = 0.0
        step *= min(1.0, 0.3 / max(float(np.abs(step[:m]).max()), 1e-12))  # at most 0.3 rad a turn
        x = x + step
        x[:m] = _project(np.clip(x[:m], d_lo, d_hi), np.ones((1, m)), np.array([x[:m].sum()]), d_lo, d_hi)
        x[m:] = np.clip(x[m:], l_lo, l_hi)
    return None


def _loop_heights(
    rng: np.random.Generator, cfg: TrackGenConfig, pair: np.ndarray, bound: np.ndarray, delta: np.ndarray
) -> np.ndarray | None:
    """Entry (top) heights of a loop's stations: within height_range (a pair's bottom too), each
    leg's climb within `bound`, the closing leg's included. A random start (with dive_prob, some
    sharp turns entered low from high: `delta` is each station's turn) projected onto each leg's
    climb slab in turn (POCS), the slabs a little narrower than the bound so that the sweeps end
    in finitely many steps."""
    drop = cfg.split_s_drop * pair
    lo = cfg.height_range[0] + 0.005 + drop
    hi = np.full(len(pair), cfg.height_range[1] - 0.005)
    z = rng.uniform(lo, hi)
    if cfg.dive_prob > 0:
        # Station i (not of a pair, nor after one) entered from i - 1 over leg i - 1's climb bound.
        sharp = (np.abs(delta) > math.radians(cfg.dive_turn_deg)) & ~pair & ~np.roll(pair, 1)
        dive = sharp & (rng.random(len(pair)) < cfg.dive_prob)
        dive &= ~np.roll(dive, 1)  # no dive into the top of another
        prev = (np.flatnonzero(dive) - 1) % len(pair)
        z[dive] = np.minimum(hi[dive], lo[dive] + rng.uniform(0.0, 0.3, int(dive.sum())))
        z[prev] = np.minimum(hi[prev], z[dive] + 0.95 * bound[prev])
    src, dst = np.arange(len(pair)), (np.arange(len(pair)) + 1) % len(pair)
    for _ in range(100):
        climb = z[dst] - (z[src] - drop[src])
        if np.all(np.abs(climb) <= bound + 1e-9):  # the mm rounding absorbs the 1e-9
            return z
        for i, j in zip(src, dst, strict=True):
            c = z[j] - (z[i] - drop[i])
            excess = c - np.clip(c, -0.95 * bound[i], 0.95 * bound[i])
            z[j] -= excess / 2
            z[i] += excess / 2
        z = np.clip(z, lo, hi)
    return None


def _leg_range(cfg: TrackGenConfig, shrink: float) -> tuple[float, float]:
    """Bounds of the drawn horizontal leg lengths: the spacing limits (inset), the upper one moved
    down to the fraction `shrink` of the range (courses too large for their arena are redrawn
    with shorter legs rather than rejected again and again)."""
    lo, hi = cfg.min_spacing / _INSET, cfg.max_spacing * _INSET
    return (lo, lo + (hi - lo) * shrink) if shrink < 1 else (lo, hi)


def _loop_plan(rng: np.random.Generator, cfg: TrackGenConfig, n: int, prob: float, shrink: float = 1.0) -> _Plan | None:
    pair = np.array(_place_pairs(rng, cfg, n, prob))
    m, npairs = len(pair), int(pair.sum())
    # Turns (beyond a pair's half revolution) must sum to a whole number of revolutions; at most
    # one either way (a loop, or a figure eight), and not so close to the bounds that all turns are
    # forced to the limit. A pair deviates against the loop's sense of turning: the regular turns
    # then sweep the legs through more than half a revolution, without which they cannot close.
    random_side = np.where(rng.random(m) < 0.5, -1.0, 1.0)
    options = []
    for k in range(-2, 3):
        t = -npairs * math.pi + 2 * math.pi * k
        lo, hi = _turn_boxes(cfg, pair, -np.sign(t) * np.ones(m) if abs(t) > 1e-9 else random_side)
        slack = _TURN_SLACK / 2 * (hi.sum() - lo.sum())
        if abs(t) <= 2 * math.pi + 1e-9 and lo.sum() + slack <= t <= hi.sum() - slack:
            options.append((t, lo, hi))
    if not options:
        return None
    target, lo, hi = options[rng.integers(len(options))]
    mean = target / m
    spread = rng.uniform(0.3, 1.0)  # some courses even, some wild
    delta = _project(mean + spread * rng.uniform(lo - mean, hi - mean), np.ones((1, m)), np.array([target]), lo, hi)
    l_lo, l_hi = (np.full(m, b) for b in _leg_range(cfg, shrink))
    closed = _close_polygon(delta, rng.uniform(l_lo, l_hi), pair, (lo, hi, l_lo, l_hi))
    if closed is None:
        return None
    delta, leg = closed
    if np.any(delta < lo - 1e-9) or np.any(delta > hi + 1e-9) or abs(delta.sum() - target) > 1e-9:
        return None
    z = _loop_heights(rng, cfg, pair, _climb_bound(cfg, leg), delta)
    if z is None:
        return None
    turn = delta + math.pi * pair
    heading = rng.uniform(-math.pi, math.pi) + np.concatenate([[0.0], np.cumsum(turn[1:])])  # leg from station i
    dirs = _heading(heading)
    xy = np.concatenate([[np.zeros(2)], np.cumsum(leg[:-1, None] * dirs[:-1], axis=0)])
    yaw = np.roll(heading, 1) + delta / 2  # bisector of incoming and outgoing legs
    return _Plan(xy, z, pair, yaw)


def _open_plan(rng: np.random.Generator, cfg: TrackGenConfig, n: int, prob: float, shrink: float = 1.0) -> _Plan:
    hr0, hr1 = cfg.height_range[0] + 0.005, cfg.height_range[1] - 0.005
    heading = rng.uniform(-math.pi, math.pi)
    xy, z, pairs, yaws = [np.zeros(2)], [rng.uniform(hr0, hr1)], [False], [heading]
    exit_z = z[0]
    gates, since_pair, gap = 1, 1, min(3, _pair_gap(cfg))
    while gates < n:
        leg = rng.uniform(*_leg_range(cfg, shrink))
        bound = float(_climb_bound(cfg, np.array(leg)))
        want_pair = bool(rng.random() < prob)
        top_lo, top_hi = max(hr0 + cfg.split_s_drop, exit_z - bound), min(hr1, exit_z + bound)
        pair = want_pair and n - gates >= 3 and since_pair >= gap - 1 and top_lo <= top_hi
        z_lo, z_hi = (top_lo, top_hi) if pair else (max(hr0, exit_z - bound), min(hr1, exit_z + bound))
        znew = rng.uniform(z_lo, z_hi)
        xy.append(xy[-1] + leg * _heading(heading))
        side = np.array([1.0 if rng.random() < 0.5 else -1.0])
        delta = float(rng.uniform(*(b[0] for b in _turn_boxes(cfg, np.array([pair]), side))))
        last = gates + (2 if pair else 1) >= n
        yaws.append(heading if last else heading + delta / 2)
        heading += delta + (math.pi if pair else 0.0)
        z.append(znew)
        pairs.append(pair)
        exit_z = znew - (cfg.split_s_drop if pair else 0.0)
        gates += 2 if pair else 1
        since_pair = 0 if pair else since_pair + 1
    return _Plan(np.array(xy), np.array(z), np.array(pairs), np.array(yaws))


def _course_points(plan: _Plan, cfg: TrackGenConfig) -> np.ndarray:
    """x, y of everything that must stay world_margin inside the world box's walls: the stations,
    the start pose and the apexes of the split-S dives."""
    start_xy = plan.start_xy(cfg)
    apex = plan.xy[plan.pair] + cfg.split_s_drop / 2 * _heading(plan.yaw[plan.pair])
    return np.vstack([plan.xy, start_xy[None], apex.reshape(-1, 2)])


def _fit_arena(rng: np.random.Generator, cfg: TrackGenConfig, plan: _Plan) -> _Plan | None:
    """The plan turned about the vertical to one of the headings (drawn among 90 over half a turn,
    the room being symmetric, with a random phase and side) at which it fits the arena's walls,
    or None if it fits at none: every limit but the room's is invariant under the turn, so a
    course is rejected only when too large in every heading."""
    assert cfg.arena is not None
    pts = _course_points(plan, cfg)
    inner = np.array(cfg.arena[:2]) - 2 * cfg.world_margin - _ARENA_SLACK
    theta = (rng.uniform() + np.arange(_ARENA_HEADINGS)) * (math.pi / _ARENA_HEADINGS)
    c, s = np.cos(theta)[:, None], np.sin(theta)[:, None]
    px, py = c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1]
    fits = np.flatnonzero((np.ptp(px, 1) <= inner[0]) & (np.ptp(py, 1) <= inner[1]))
    if len(fits) == 0:
        return None
    t = float(theta[fits[rng.integers(len(fits))]]) + math.pi * int(rng.integers(2))
    rot = np.array([[math.cos(t), -math.sin(t)], [math.sin(t), math.cos(t)]])
    start = None if plan.start is None else plan.start @ rot.T
    return _Plan(plan.xy @ rot.T, plan.z, plan.pair, plan.yaw + t, start)


def _r(x: float, nd: int = _ROUND) -> float:
    return round(float(x), nd) + 0.0


def _gate_size(rng: np.random.Generator, cfg: TrackGenConfig) -> list[float]:
    """The gate size of one track: gate_size times a factor drawn in gate_scale (none drawn when
    the range is a point), rounded to mm within the range."""
    lo, hi = cfg.gate_scale
    k = float(rng.uniform(lo, hi)) if hi > lo else lo
    return [min(max(_r(s * k), s * lo), s * hi) for s in cfg.gate_size]


def _build(plan: _Plan, cfg: TrackGenConfig, name: str, size: list[float]) -> Track:
    """Gates (all of `size`), start pose and world box of a plan, centred on the origin in x, y."""
    start_xy = plan.start_xy(cfg)
    pts = _course_points(plan, cfg)
    centre = (pts.min(0) + pts.max(0)) / 2
    gates = []
    for k in range(len(plan.pair)):
        x, y = plan.xy[k] - centre
        gates.append(Gate([_r(x), _r(y), _r(plan.z[k])], yaw_quat(float(plan.yaw[k])), list(size)))
        if plan.pair[k]:
            bottom = _r(_r(plan.z[k]) - cfg.split_s_drop, 6)  # from the rounded top: the drop stays exact
            gates.append(Gate([_r(x), _r(y), bottom], yaw_quat(float(plan.yaw[k]) + math.pi), list(size)))
    sx, sy = start_xy - centre
    start = [_r(sx), _r(sy), float(cfg.start_height)]
    if cfg.arena is None:
        xy_lo, xy_hi = pts.min(0) - centre - cfg.world_margin, pts.max(0) - centre + cfg.world_margin
        z_hi = max(g.position[2] for g in gates) + cfg.world_margin
        low = [math.floor(xy_lo[0] * 10) / 10, math.floor(xy_lo[1] * 10) / 10, float(cfg.floor)]
        high = [math.ceil(xy_hi[0] * 10) / 10, math.ceil(xy_hi[1] * 10) / 10, math.ceil(z_hi * 10) / 10]
    else:  # the room, centred on the course
        ax, ay, az = (float(v) for v in cfg.arena)
        low, high = [-ax / 2, -ay / 2, float(cfg.floor)], [ax / 2, ay / 2, float(cfg.floor) + az]
    return Track(
        gates=gates,
        start_position=start,
        # Facing gate 0 (its yaw when the start is straight behind it).
        start_quat=yaw_quat(float(plan.yaw[0]) if plan.start is None else _bearing(start_xy, plan.xy[0])),
        world_low=low,
        world_high=high,
        loop=cfg.loop,
        name=name,
    )


def generate_track(cfg: TrackGenConfig, seed: int) -> Track:
    """A course meeting every limit of cfg, the same for the same (cfg, seed); named gen_<seed>.

    The gate count and (for a gate_scale range) the gate size are drawn once, then layouts from
    the same numpy Generator seeded with `seed` until one passes `limit_violation`; a config no
    layout can satisfy raises ConfigError after `max_tries`.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"invalid value for 'seed': must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(int(seed))
    lo, hi = cfg.gate_count_range
    n = int(rng.integers(lo, hi + 1))  # drawn once: retries keep the count, so it stays uniform
    size = _gate_size(rng, cfg)  # likewise: the layout's limits hold for the largest size
    reasons: dict[str, int] = {}
    block = max(1, cfg.max_tries // 8)
    shrink = 1.0
    for k in range(cfg.max_tries):
        # Halve the split-S chance every eighth of the tries: a course that cannot fit as many
        # pairs (say 3 in 10 gates at split_s_prob 1) is drawn with fewer rather than not at all.
        prob = cfg.split_s_prob * 0.5 ** (k // block)
        plan = (_loop_plan if cfg.loop else _open_plan)(rng, cfg, n, prob, shrink)
        if plan is None:
            reasons["closure"] = reasons.get("closure", 0) + 1
            continue
        plan = _place_start(rng, cfg, plan)
        if cfg.arena is not None:
            plan = _fit_arena(rng, cfg, plan)
            if plan is None:
                reasons["arena"] = reasons.get("arena", 0) + 1
                shrink *= _ARENA_SHRINK
                continue
        track = _build(plan, cfg, f"gen_{int(seed)}", size)
        bad = limit_violation(track_limits_report(track), cfg)
        if bad is None:
            return track
        reasons[bad] = reasons.get(bad, 0) + 1
    worst = max(reasons, key=reasons.get)
    raise ConfigError(
        f"trackgen: no layout of {n} gates met the limits in {cfg.max_tries} tries (most often '{worst}'); "
        "loosen the config"
    )


__all__ = [
    "PRESETS",
    "TrackGenConfig",
    "generate_track",
    "limit_violation",
    "preset",
    "split_s_pairs",
    "track_limits_report",
    "yaw_quat",
]


def main(argv: list[str] | None = None) -> int:
    """`python -m warpquad.tracks generate --seed S --out FILE`: write a generated course."""
    import argparse

    from warpquad.cli import fail
    from warpquad.tracks import save_track

    parser = argparse.ArgumentParser(prog="python -m warpquad.tracks", description="Race-track tools.")
    sub = parser.add_subparsers(dest="command", required=True)
    gen = sub.add_parser("generate", help="write a seeded random course that meets the preset's limits")
    gen.add_argument("--seed", type=int, required=True, help="the same seed gives the same track")
    gen.add_argument("--out", required=True, help="YAML file to write (then: --set race.track=FILE)")
    gen.add_argument("--gates", type=int, help="number of gates (default: the preset's range)")
    gen.add_argument("--open", action="store_true", help="an open course instead of a loop")
    gen.add_argument(
        "--preset", choices=sorted(PRESETS), default="cf2", help=f"named limits: {', '.join(PRESETS)} (default: cf2)"
    )
    args = parser.parse_args(argv)
    try:
        if Path(args.out).suffix not in (".yaml", ".yml"):
            raise ConfigError(f"--out '{args.out}' must end in .yaml or .yml")
        overrides: dict[str, object] = {"loop": not args.open}
        if args.gates is not None:
            overrides["n_gates"] = args.gates
        track = generate_track(preset(args.preset, **overrides), args.seed)
        cmd = f"--seed {args.seed} --preset {args.preset}"
        cmd += (f" --gates {args.gates}" if args.gates is not None else "") + (" --open" if args.open else "")
        save_track(track, args.out, comment=f"Generated by: python -m warpquad.tracks generate {cmd}")
    except Exception as e:  # noqa: BLE001 - every error ends as one clear line
        return fail(e)
    r = track_limits_report(track)
    kind = "loop" if track.loop else "open"
    print(
        f"wrote {args.out}: {r['n_gates']} gates ({kind}, {len(r['pairs'])} split-S), spacing "
        f"{r['spacing_min']:.2f}-{r['spacing_max']:.2f} m, heights {r['height_min']:.2f}-{r['height_max']:.2f} m, "
        f"{track.gates[0].size[0]:.2f} m gates"
    )
    return 0
