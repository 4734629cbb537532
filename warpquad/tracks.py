"""Race tracks: dataclasses, a strict YAML loader and validator, and generators.

A track file lists gates (position, orientation quaternion w,x,y,z, opening size), a start
pose, the world box and whether the course loops. The recipe flies gates as point targets
(pass = within `race.gate_radius` of the centre); orientation and size are kept for the
observation extensions and the Rerun drawing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from warpquad.errors import ConfigError
from warpquad.schema import TRACK_DIR, from_dict, read_yaml


@dataclass
class Gate:
    """One gate."""

    position: list[float]
    """Centre of the opening (m), world frame."""
    quat: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    """Orientation w,x,y,z; the gate's local x axis is the direction of travel through it."""
    size: list[float] = field(default_factory=lambda: [1.5, 1.5])
    """Opening width and height (m)."""


@dataclass
class Track:
    """A course of gates."""

    gates: list[Gate]
    """Gates in the order they are flown."""
    start_position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.2])
    """Start position (m) for fixed-start episodes and play rollouts."""
    start_quat: list[float] = field(default_factory=lambda: [1.0, 0.0, 0.0, 0.0])
    """Start attitude w,x,y,z."""
    world_low: list[float] = field(default_factory=lambda: [-10.0, -10.0, 0.0])
    """Lower corner of the world box (m); leaving the box is a crash."""
    world_high: list[float] = field(default_factory=lambda: [10.0, 10.0, 6.0])
    """Upper corner of the world box (m)."""
    loop: bool = True
    """After the last gate the course continues at the first."""
    name: str = ""
    """Display name (defaults to the file name)."""

    def __post_init__(self) -> None:
        validate_track(self)


def _check_vec(v: list[float], n: int, key: str) -> None:
    if len(v) != n:
        raise ConfigError(f"track: '{key}' needs {n} numbers, got {len(v)}")
    if not all(math.isfinite(x) for x in v):
        raise ConfigError(f"track: '{key}' has a non-finite number")


def _check_quat(q: list[float], key: str) -> None:
    _check_vec(q, 4, key)
    if math.sqrt(sum(x * x for x in q)) < 1e-6:
        raise ConfigError(f"track: '{key}' is a zero-norm quaternion")


def validate_track(t: Track) -> None:
    """Reject tracks the env cannot fly, with a message naming the field."""
    if len(t.gates) < 2:
        raise ConfigError(f"track: needs at least 2 gates, got {len(t.gates)}")
    for i, g in enumerate(t.gates):
        _check_vec(g.position, 3, f"gates[{i}].position")
        _check_quat(g.quat, f"gates[{i}].quat")
        _check_vec(g.size, 2, f"gates[{i}].size")
        if min(g.size) <= 0:
            raise ConfigError(f"track: 'gates[{i}].size' must be positive, got {g.size}")
    _check_vec(t.start_position, 3, "start_position")
    _check_quat(t.start_quat, "start_quat")
    _check_vec(t.world_low, 3, "world_low")
    _check_vec(t.world_high, 3, "world_high")
    if not all(lo < hi for lo, hi in zip(t.world_low, t.world_high, strict=True)):
        raise ConfigError("track: world_low must be below world_high on every axis")


def normalized(q: list[float]) -> list[float]:
    n = math.sqrt(sum(x * x for x in q))
    return [x / n for x in q]


def load_track(name_or_path: str) -> Track:
    """Load cfg/tracks/<name>.yaml or a YAML path."""
    p = Path(name_or_path)
    if p.suffix not in (".yaml", ".yml"):
        p = TRACK_DIR / f"{name_or_path}.yaml"
    if not p.is_file():
        known = ", ".join(sorted(x.stem for x in TRACK_DIR.glob("*.yaml")))
        raise ConfigError(f"unknown track '{name_or_path}' (known: {known})")
    track = from_dict(Track, read_yaml(p), prefix="track.")
    for g in track.gates:
        g.quat = normalized(g.quat)
    track.start_quat = normalized(track.start_quat)
    track.name = track.name or p.stem
    return track


def save_track(track: Track, path: str | Path, comment: str = "") -> None:
    """Write a track in the layout of the shipped files (one flow-style line per gate), so that
    load_track reads back an equal Track: floats are written at full round-trip precision."""
    import yaml

    p = Path(path)
    if p.suffix not in (".yaml", ".yml"):
        raise ConfigError(f"track file '{p}' must end in .yaml or .yml (load_track reads only those)")

    def line(key: str, value: object) -> str:
        style = None if isinstance(value, list) else False  # lists inline, scalars plain
        return yaml.safe_dump({key: value}, default_flow_style=style, sort_keys=False, width=10**6)

    def flow(gate: Gate) -> str:
        d = {"position": gate.position, "quat": gate.quat, "size": gate.size}
        return yaml.safe_dump(d, default_flow_style=True, sort_keys=False, width=10**6).strip()

    text = "".join(f"# {c}\n" if c else "#\n" for c in comment.splitlines())
    text += line("name", track.name) + line("loop", track.loop) + "gates:\n"
    text += "".join(f"  - {flow(g)}\n" for g in track.gates)
    for key in ("start_position", "start_quat", "world_low", "world_high"):
        text += line(key, [float(x) for x in getattr(track, key)])
    try:
        p.write_text(text)
    except OSError as e:
        raise ConfigError(f"cannot write track file '{p}': {e.strerror}") from None


if __name__ == "__main__":  # `python -m warpquad.tracks generate ...`: the generator's command line
    import sys

    from warpquad.trackgen import main

    sys.exit(main())
