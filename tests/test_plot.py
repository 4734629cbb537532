"""play.py --plot: the picture of a rollout, and lapplot's drawing on a hand-made trajectory."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.scripts import load_script
from warpquad.lapplot import plot_lap
from warpquad.tasks import load_task_config
from warpquad.tracks import Gate, Track
from warpquad.training import Trainer


def _play_module():
    return load_script("play.py")


@pytest.fixture(scope="module")
def race_checkpoint(tmp_path_factory) -> Path:
    """An untrained race_circle policy: a checkpoint saved before any update."""
    run = tmp_path_factory.mktemp("plot") / "run"
    cfg = load_task_config("race_circle", ["num_envs=4", "runner.num_steps_per_env=4", "runner.max_iterations=1"])
    return Trainer(cfg, "cpu", run, quiet=True).save()


def test_play_writes_the_plot(race_checkpoint, tmp_path, capsys):
    png = tmp_path / "out.png"
    args = ["--checkpoint", str(race_checkpoint), "--steps", "50", "--episodes", "0", "--plot", str(png)]
    assert _play_module().main(args) == 0
    assert f"plot: {png}" in capsys.readouterr().out
    assert png.is_file() and png.stat().st_size > 20_000
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _two_gates() -> Track:
    yaw90 = [np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)]  # gate 1 faces +y
    gates = [Gate([2.0, 0.0, 1.0], size=[1.0, 0.8]), Gate([4.0, 2.0, 1.5], quat=yaw90, size=[1.2, 1.0])]
    return Track(gates, start_position=[0.0, 0.0, 0.2], loop=False, name="two")


def _children(ax, gid: str):
    return [c for c in ax.collections if c.get_gid() == gid]


def test_plot_lap_draws_gates_and_colours_by_speed(tmp_path):
    track = _two_gates()
    # Start -> gate 0 -> gate 1, then a crash and a new episode from the start.
    pts = [np.linspace([0.0, 0.0, 0.2], [2.0, 0.0, 1.0], 11), np.linspace([2.1, 0.1, 1.0], [4.0, 2.0, 1.5], 10)]
    pts.append(np.linspace([4.0, 2.2, 1.5], [4.0, 3.0, 1.5], 5))
    pts.append(np.linspace([0.0, 0.0, 0.2], [1.0, 0.0, 0.6], 5))
    pos = np.concatenate(pts)
    speeds = np.linspace(0.5, 6.0, len(pos))
    passes, crash, reset = [10, 20], 25, 26
    fig = plot_lap(pos, speeds, track, passes=passes, crashes=[crash], resets=[reset], title="two gates")
    top, side = fig.axes[:2]
    for ax in (top, side):
        (gates,) = _children(ax, "gates")
        assert len(gates.get_segments()) == len(track.gates)  # one opening per gate (open course)
        (line,) = _children(ax, "trajectory")
        np.testing.assert_array_equal(line.get_array(), speeds)
        assert len(line.get_segments()) == len(pos)
        # The line breaks at the new episode: the last piece before it ends at its own point.
        np.testing.assert_allclose(line.get_segments()[reset - 1][-1], line.get_segments()[reset - 1][1])
    # Top view: openings across the heading, as wide as the gate.
    seg0, seg1 = _children(top, "gates")[0].get_segments()
    np.testing.assert_allclose(seg0, [[2.0, -0.5], [2.0, 0.5]], atol=1e-9)
    np.testing.assert_allclose(seg1, [[4.6, 2.0], [3.4, 2.0]], atol=1e-9)
    # Side view: gates at their course distance with their vertical extent; passes land on them.
    s0 = np.linalg.norm([2.0, 0.0, 0.8])
    s1 = s0 + np.linalg.norm([2.0, 2.0, 0.5])
    g0, g1 = _children(side, "gates")[0].get_segments()
    np.testing.assert_allclose(g0, [[s0, 0.6], [s0, 1.4]], atol=1e-9)
    np.testing.assert_allclose(g1, [[s1, 1.0], [s1, 2.0]], atol=1e-9)
    along = _children(side, "trajectory")[0].get_segments()
    assert along[10][1][0] == pytest.approx(s0) and along[20][1][0] == pytest.approx(s1)
    assert along[reset][1][0] == pytest.approx(0.0)  # the new episode starts the course again
    assert fig._suptitle.get_text() == "two gates"
    fig.savefig(tmp_path / "two.png")
    assert (tmp_path / "two.png").stat().st_size > 10_000


def test_plot_lap_without_a_track_marks_the_target():
    pos = np.linspace([0.0, 0.0, 0.2], [0.0, 0.0, 1.0], 20)
    fig = plot_lap(pos, np.full(20, 0.3), target=[0.0, 0.0, 1.0])
    top, side = fig.axes[:2]
    assert not _children(top, "gates")
    labels = [c.get_label() for c in top.collections]
    assert "target" in labels and "start" in labels
    np.testing.assert_array_equal(_children(side, "trajectory")[0].get_array(), np.full(20, 0.3))


def test_plot_lap_overlays_the_laps_of_a_loop():
    track = _two_gates()
    track.loop = True
    g0, g1 = (np.array(g.position) for g in track.gates)
    legs = [(np.array(track.start_position), g0), (g0, g1), (g1, g0), (g0, g1)]
    pos = np.concatenate([np.linspace(a, b, 6)[:-1] for a, b in legs] + [[g1]])
    passes = [5, 10, 15, 20]  # gate 0, 1, 0, 1
    fig = plot_lap(pos, np.ones(len(pos)), track, passes=passes)
    side = fig.axes[1]
    (gates,) = _children(side, "gates")
    assert len(gates.get_segments()) == 3  # gates 0, 1 and gate 0 again at the lap's end
    along = np.array([s[1][0] for s in _children(side, "trajectory")[0].get_segments()])
    s0 = np.linalg.norm(g0 - np.array(track.start_position))
    s1 = s0 + np.linalg.norm(g1 - g0)
    np.testing.assert_allclose(along[[5, 10, 15, 20]], [s0, s1, s0, s1])  # the second lap on the first
    np.testing.assert_allclose(along[14], s1 + np.linalg.norm(g0 - g1) * 0.8)
