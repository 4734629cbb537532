"""The held-out track set and the generator levels that name a preset (race_random_plane)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.scripts import load_script
from warpquad.errors import ConfigError
from warpquad.schema import from_dict
from warpquad.tasks import load_task_config
from warpquad.tasks.race.config import TrackGeneratorConfig
from warpquad.trackgen import PRESETS, limit_violation, track_limits_report
from warpquad.tracks import load_track


def _make_heldout():
    return load_script("bench/make_heldout.py", register=True)


def test_preset_level_takes_the_preset_and_the_keys_it_sets() -> None:
    level = from_dict(TrackGeneratorConfig, {"preset": "room", "loop": False, "num_tracks": 3}, prefix="g.")
    for key, value in PRESETS["room"].items():
        assert getattr(level, key) == value, key
    assert level.loop is False and level.num_tracks == 3
    level = from_dict(TrackGeneratorConfig, {"preset": "room", "max_spacing": 2.0}, prefix="g.")
    assert level.max_spacing == 2.0 and level.arena == PRESETS["room"]["arena"]


def test_unknown_preset_is_a_one_line_error() -> None:
    with pytest.raises(ConfigError, match=r"race\.generator\[0\]\.preset.*known: cf2"):
        load_task_config("race_random_plane", ["race.generator=[{preset: nope}]"])


def test_heldout_set_is_its_generation_and_never_trained_on() -> None:
    mh = _make_heldout()
    specs = mh.heldout_specs()  # asserts that no held-out seed is a training level's
    levels = load_task_config("race_random_plane", []).race.generator
    trained = {g.seed + j for g in levels for j in range(g.num_tracks)}
    assert len(specs) == 20 and not {seed for _, _, seed in specs} & trained
    shipped = sorted(mh.HELDOUT_DIR.glob("*.yaml"))
    assert [p.stem for p in shipped] == sorted(stem for stem, _, _ in specs)
    for stem, limits, seed in specs:
        track = load_track(str(mh.HELDOUT_DIR / f"{stem}.yaml"))
        assert mh.same_track(track, mh.generate(stem, limits, seed)), stem
        assert limit_violation(track_limits_report(track), limits) is None
    # same_track is not vacuous: a gate moved by 1 mm, or another start, is another track.
    track = load_track(str(mh.HELDOUT_DIR / f"{specs[0][0]}.yaml"))
    moved = load_track(str(mh.HELDOUT_DIR / f"{specs[0][0]}.yaml"))
    moved.gates[1].position[2] += 1e-3
    assert not mh.same_track(track, moved)
    moved = load_track(str(mh.HELDOUT_DIR / f"{specs[0][0]}.yaml"))
    moved.start_position[0] += 1e-3
    assert not mh.same_track(track, moved)
    assert mh.main(["--check"]) == 0


def test_heldout_set_spans_the_distribution() -> None:
    tracks = [load_track(str(p)) for p in sorted(_make_heldout().HELDOUT_DIR.glob("*.yaml"))]
    sizes = [t.gates[0].size[0] for t in tracks]
    rooms = [t for t in tracks if t.name.startswith("room")]
    assert len(rooms) == 6 and all(g.size == [0.4, 0.4] for t in rooms for g in t.gates)
    assert all(np.allclose(np.subtract(t.world_high, t.world_low), [5.0, 3.0, 2.7]) for t in rooms)
    assert min(sizes) == pytest.approx(0.4) and max(sizes) >= 1.2
    assert {t.loop for t in tracks} == {True, False}
    extent = max(max(np.subtract(t.world_high, t.world_low)[:2]) for t in tracks)
    assert extent >= 25.0
