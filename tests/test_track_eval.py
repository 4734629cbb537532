"""Evaluation on a list of tracks (warpquad.evaluation.evaluate_tracks, bench/track_eval.py).

Tiny one-iteration race checkpoints: they crash on circle and split_s, so two short open courses
built at the start pose give laps (a drop through gates below the take-off) whose times differ
between two policies, to check the specialist ratio against independent evaluations.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

import warpquad.evaluation as evaluation
from tests.scripts import load_script
from warpquad.errors import ConfigError
from warpquad.evaluation import evaluate, evaluate_tracks, expand_tracks, lap_ratio
from warpquad.schema import to_dict
from warpquad.tasks import load_task_config
from warpquad.tracks import Gate, Track, load_track, save_track
from warpquad.training import Trainer

ROOT = Path(__file__).resolve().parent.parent
EPISODE = ["termination.episode_length_s=1.0"]


def _play_track(track: str) -> list[str]:
    """play.py's --track overrides, written out here so the comparison does not reuse the code under test."""
    return [f"race.track={track}", "race.tracks=[]", "race.generator=[]"]


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory) -> tuple[Path, Path]:
    """A one-iteration race_circle checkpoint and a copy with perturbed actor weights (another policy)."""
    base = tmp_path_factory.mktemp("track_eval")
    cfg = load_task_config(
        "race_circle",
        [
            "num_envs=16",
            "runner.num_steps_per_env=4",
            "runner.max_iterations=1",
            "ppo.num_mini_batches=1",
            "ppo.num_learning_epochs=1",
        ],
    )
    Trainer(cfg, "cpu", base / "a", quiet=True).learn()
    shutil.copytree(base / "a", base / "b")
    ck = torch.load(base / "b" / "model_0.pt", weights_only=False)
    gen = torch.Generator().manual_seed(0)
    ck["actor_state_dict"] = {
        k: v + 0.5 * torch.randn(v.shape, generator=gen) if v.is_floating_point() else v
        for k, v in ck["actor_state_dict"].items()
    }
    torch.save(ck, base / "b" / "model_0.pt")
    return base / "a" / "model_0.pt", base / "b" / "model_0.pt"


@pytest.fixture(scope="module")
def drops(tmp_path_factory) -> Path:
    """A folder of two open courses from a start pose 1 m up: gate 1 0.3 m below gate 0 (every
    policy passes both within 2 steps) and 0.6 m below (some falls reach it, at policy-dependent
    times); plus a file that is not a track."""
    d = tmp_path_factory.mktemp("drops")
    for name, drop in (("near", 0.3), ("drop", 0.6)):
        t = Track(
            gates=[Gate([0.0, 0.0, 1.0]), Gate([0.0, 0.0, 1.0 - drop])],
            start_position=[0.0, 0.0, 1.0],
            world_low=[-5.0, -5.0, 0.0],
            world_high=[5.0, 5.0, 3.0],
            loop=False,
            name=name,
        )
        save_track(t, d / f"{name}.yaml")
    (d / "README.txt").write_text("not a track\n")
    return d


def _bench():
    return load_script("bench/track_eval.py")


def test_a_folder_expands_to_its_track_files_sorted(tmp_path, drops):
    (tmp_path / "b.yaml").write_text("x")
    (tmp_path / "a.yml").write_text("x")
    (tmp_path / "c.txt").write_text("x")
    (tmp_path / "sub.yaml").mkdir()  # a folder named like a file is not a track
    got = expand_tracks(["circle", str(tmp_path), str(drops / "near.yaml")])
    assert got == ["circle", str(tmp_path / "a.yml"), str(tmp_path / "b.yaml"), str(drops / "near.yaml")]
    assert expand_tracks([str(drops)]) == [str(drops / "drop.yaml"), str(drops / "near.yaml")]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ConfigError, match="holds no"):
        expand_tracks([str(empty)])


def test_rows_match_evaluate_alone_on_each_track(ckpts, drops):
    gen, _ = ckpts
    ev = evaluate_tracks(gen, ["circle", "split_s", str(drops)], "cpu", episodes=8, episode_s=1.0)
    assert [r["track"] for r in ev["rows"]] == ["circle", "split_s", "drop", "near"]
    assert ev["episode_s"] == pytest.approx(1.0) and ev["episodes"] == 8 and ev["start"] == "pose"
    files = ["circle", "split_s", str(drops / "drop.yaml"), str(drops / "near.yaml")]
    for row, f in zip(ev["rows"], files, strict=True):
        alone = evaluate(gen, "cpu", 8, [*_play_track(f), *EPISODE], start="pose")
        track = load_track(f)
        assert row["file"] == f and row["gates"] == len(track.gates) and row["loop"] == track.loop
        for k in ("success_rate", "gates_per_episode", "crash_rate", "lap_time_mean_s", "lap_time_best_s"):
            assert row[k] == alone[k], (f, k)
        assert row["specialist"] is None and row["lap_ratio"] is None
    near = ev["rows"][3]
    assert near["success_rate"] == 1.0 and near["lap_time_best_s"] is not None  # the course time
    s = ev["summary"]
    rates = [r["success_rate"] for r in ev["rows"]]
    assert s["tracks"] == 4 and s["success_rate_mean"] == pytest.approx(sum(rates) / 4)
    assert s["success_rate_min"] == min(rates) and s["success_rate_min_track"] == "circle"  # first of the zeros
    assert s["lap_ratio_mean"] is None and s["lap_ratio_tracks"] == 0


def test_specialist_ratio_is_the_ratio_of_independent_lap_times(ckpts, drops):
    gen, spec = ckpts
    ev = evaluate_tracks(gen, [str(drops)], "cpu", 8, specialists={"near": spec, "drop": spec}, episode_s=1.0)
    ratios = []
    for row in ev["rows"]:
        f = str(drops / f"{row['track']}.yaml")
        g = evaluate(gen, "cpu", 8, [*_play_track(f), *EPISODE], start="pose")
        sp = evaluate(spec, "cpu", 8, [*_play_track(f), *EPISODE], start="pose")
        assert row["specialist"] == str(spec)
        assert row["specialist_lap_time_best_s"] == sp["lap_time_best_s"]
        assert row["specialist_success_rate"] == sp["success_rate"]
        if g["lap_time_best_s"] is None or sp["lap_time_best_s"] is None:
            assert row["lap_ratio"] is None
        else:
            assert row["lap_ratio"] == pytest.approx(g["lap_time_best_s"] / sp["lap_time_best_s"])
            ratios.append(row["lap_ratio"])
    assert ev["rows"][1]["lap_ratio"] is not None  # 'near': both fly the course
    assert ev["summary"]["lap_ratio_mean"] == pytest.approx(sum(ratios) / len(ratios))
    assert ev["summary"]["lap_ratio_tracks"] == len(ratios)


def test_ratio_arithmetic_and_one_evaluation_per_checkpoint_and_track(ckpts, monkeypatch):
    """With made-up lap times: the ratio is best over best, None where either has no lap, and a
    specialist named for a track listed twice (by name and by file) flies it once."""
    gen, spec = ckpts
    assert lap_ratio(4.0, 3.2) == pytest.approx(1.25)
    assert lap_ratio(None, 3.2) is None and lap_ratio(4.0, None) is None and lap_ratio(None, None) is None
    laps = {(gen, "circle"): (4.0, 4.4), (spec, "circle"): (3.2, 3.3), (gen, "split_s"): (9.0, 9.5)}
    calls = []

    def fake(path, device, episodes, overrides, perturb="nominal", start="random"):
        track = Path(next(o for o in overrides if o.startswith("race.track=")).split("=", 1)[1].strip('"')).stem
        calls.append((Path(path), track))
        best, mean = laps.get((Path(path), track), (None, None))
        return {
            "episode_s": 2.0,
            "success_rate": 0.5 if track == "split_s" else 1.0,
            "gates_per_episode": 3.0,
            "crash_rate": 0.0,
            "laps_per_episode": 1.0,
            "lap_time_best_s": best,
            "lap_time_mean_s": mean,
            "max_speed_m_s": 5.0,
        }

    monkeypatch.setattr(evaluation, "evaluate", fake)
    circle_file = str(ROOT / "warpquad" / "cfg" / "tracks" / "circle.yaml")
    ev = evaluate_tracks(
        gen, ["circle", "split_s", circle_file], "cpu", 4, specialists={"circle": spec, "split_s": spec}
    )
    assert sorted(calls) == sorted({(gen, "circle"), (spec, "circle"), (gen, "split_s"), (spec, "split_s")})
    c, s, c2 = ev["rows"]
    assert c["lap_ratio"] == pytest.approx(4.0 / 3.2) and c["lap_ratio_mean"] == pytest.approx(4.4 / 3.3)
    assert c2["lap_ratio"] == c["lap_ratio"]
    assert s["lap_ratio"] is None and s["specialist_lap_time_best_s"] is None  # the specialist flew no lap
    assert ev["summary"]["lap_ratio_mean"] == pytest.approx(4.0 / 3.2) and ev["summary"]["lap_ratio_tracks"] == 2
    assert ev["summary"]["success_rate_min_track"] == "split_s"
    # A recorded best lap (BENCHMARKS.md's) stands in for a specialist checkpoint: nothing more is flown.
    calls.clear()
    ev = evaluate_tracks(gen, ["circle", "split_s"], "cpu", 4, specialists={"circle": 2.5, "split_s": spec})
    assert sorted(calls) == sorted({(gen, "circle"), (gen, "split_s"), (spec, "split_s")})
    c, s = ev["rows"]
    assert c["lap_ratio"] == pytest.approx(4.0 / 2.5) and c["specialist_lap_time_best_s"] == 2.5
    assert c["lap_ratio_mean"] is None and c["specialist_success_rate"] is None
    with pytest.raises(ConfigError, match="recorded lap must be > 0 s"):
        evaluate_tracks(gen, ["circle"], "cpu", 4, specialists={"circle": 0.0})


def _one_line_error(bench, capsys, args: list[str], match: str) -> None:
    assert bench.main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and match in err[0], err


def test_bad_inputs_are_one_line_errors(ckpts, tmp_path, capsys):
    gen, _ = ckpts
    bench = _bench()
    base = ["--checkpoint", str(gen), "--device", "cpu", "--episodes", "2"]
    _one_line_error(bench, capsys, [*base, "--track", "nowhere"], "unknown track 'nowhere'")
    _one_line_error(bench, capsys, [*base, "--track", "circle", "--specialist", "circle"], "TRACK=CHECKPOINT")
    _one_line_error(bench, capsys, [*base, "--track", "circle", "--specialist", "=x"], "TRACK=CHECKPOINT")
    _one_line_error(bench, capsys, [*base, "--track", "circle", "--specialist", f"split_s={gen}"], "matches no")
    _one_line_error(bench, capsys, [*base, "--track", "circle", "--episodes", "0"], "episodes must be >= 1")
    _one_line_error(bench, capsys, [*base, "--track", "circle", "--specialist", "circle=-1"], "must be > 0 s")
    assert bench.parse_specialists(["circle=2.92", f"split_s={gen}"]) == {"circle": 2.92, "split_s": str(gen)}
    missing = tmp_path / "missing.pt"
    _one_line_error(bench, capsys, [*base, "--track", "circle", "--specialist", f"circle={missing}"], "not found")
    hover = tmp_path / "hover.pt"
    torch.save({"actor_state_dict": {}, "config": to_dict(load_task_config("hover"))}, hover)
    args = ["--checkpoint", str(hover), "--device", "cpu", "--track", "circle"]
    _one_line_error(bench, capsys, args, "needs a race checkpoint")


def test_cli_end_to_end_on_circle_and_split_s(ckpts, tmp_path, capsys):
    gen, spec = ckpts
    out = tmp_path / "tracks.json"
    args = ["--checkpoint", str(gen), "--track", "circle", "--track", "split_s", "--episodes", "4"]
    args += ["--episode-s", "1.5", "--device", "cpu", "--specialist", f"circle={spec}", "--json", str(out)]
    assert _bench().main([*args, "--set", "race.gate_mode=plane"]) == 0
    printed = capsys.readouterr().out.splitlines()
    table = [line for line in printed if line.startswith("|")]
    assert len(table) == 5 and table[2].startswith("| circle | 8 | loop |") and table[3].startswith("| split_s |")
    assert table[4].startswith("| **mean of 2** |") and "race.gate_mode=plane" in printed[0]
    m = json.loads(out.read_text())
    assert [r["track"] for r in m["rows"]] == ["circle", "split_s"] and m["episodes"] == 4
    assert m["episode_s"] == pytest.approx(1.5) and m["overrides"] == ["race.gate_mode=plane"]
    assert m["rows"][0]["specialist"] == str(spec) and m["rows"][1]["specialist"] is None
    assert set(m["summary"]) >= {"success_rate_mean", "success_rate_min", "success_rate_min_track", "lap_ratio_mean"}


# -- many courses at once (--courses) ------------------------------------------------------------

STILL = ["race.spawn_pos_noise=0.0", "race.spawn_max_lin_vel=0.0", "race.spawn_max_ang_vel=0.0"]


@pytest.fixture(scope="module")
def multi_ckpt(tmp_path_factory, drops) -> Path:
    """A one-iteration checkpoint trained on the two drop courses (2 gates, open) and the circle (8
    gates, a loop) at once, each its own level."""
    base = tmp_path_factory.mktemp("courses")
    tracks = f"race.tracks=[{drops / 'near.yaml'}, {drops / 'drop.yaml'}, circle]"
    cfg = load_task_config(
        "race_circle",
        ["num_envs=16", "runner.num_steps_per_env=4", "runner.max_iterations=1", "ppo.num_mini_batches=1"]
        + ["ppo.num_learning_epochs=1", "race.track=null", tracks],
    )
    Trainer(cfg, "cpu", base / "run", quiet=True).learn()
    return base / "run" / "model_0.pt"


def test_course_report_by_hand():
    track = np.array([0, 0, 1, 2, 2, 2, 0])
    success = np.array([1, 0, 1, 0, 0, 1, 1], dtype=bool)
    r = evaluation.course_report(track, success, [0, 0, 1, 1])  # track 3 is never flown
    assert r["success_by_level"] == {0: pytest.approx(3 / 4), 1: pytest.approx(1 / 3)}
    assert r["courses_flown"] == 3
    assert r["courses_below_half"] == pytest.approx(1 / 3)  # track 2 (1 of 3); track 0 holds 2 of 3
    assert r["courses_never"] == 0.0
    assert r["course_episodes"] == [3, 1, 3, 0] and r["course_successes"] == [2, 1, 1, 0]


def test_courses_match_each_course_flown_alone(multi_ckpt, drops):
    """Without spawn noise a deterministic policy flies a course alike in every env: each level's
    success over many envs on both courses is what a single-track evaluation of it gives."""
    many = evaluation.evaluate_courses(multi_ckpt, "cpu", 64, "train", [*STILL, *EPISODE])
    assert many["episodes"] == 64 and many["levels"] == 3 and many["courses_flown"] == 3
    alone = [
        evaluate(multi_ckpt, "cpu", 4, [*STILL, *EPISODE, *_play_track(str(drops / f"{n}.yaml"))], start="pose")
        for n in ("near", "drop")
    ] + [evaluate(multi_ckpt, "cpu", 4, [*STILL, *EPISODE, *_play_track("circle")], start="pose")]
    for k, ev in enumerate(alone):
        assert many["success_by_level"][k] == pytest.approx(ev["success_rate"]), k
    # The near drop: every policy passes both gates, and the open course ends there (its own 2 gates,
    # not the circle's 8); the untrained policy flies no lap of the circle.
    assert alone[0]["success_rate"] == 1.0 and alone[2]["success_rate"] == 0.0
    assert many["courses_below_half"] == pytest.approx(sum(ev["success_rate"] < 0.5 for ev in alone) / 3)


def test_fresh_courses_move_every_generator_seed(ckpts, multi_ckpt, tmp_path, monkeypatch, capsys):
    cfg = load_task_config(
        "race_random",
        ["num_envs=16", "runner.num_steps_per_env=4", "runner.max_iterations=1", "ppo.num_mini_batches=1"]
        + [
            "ppo.num_learning_epochs=1",
            "race.generator=[{num_tracks: 2, seed: 3, loop: false, n_gates: [3, 3]}, {num_tracks: 2, seed: 50}]",
        ],
    )
    Trainer(cfg, "cpu", tmp_path / "gen", quiet=True).learn()
    seen = []
    real = evaluation.evaluate
    monkeypatch.setattr(evaluation, "evaluate", lambda *a, **k: (seen.append(a[3]), real(*a, **k))[1])
    r = evaluation.evaluate_courses(tmp_path / "gen" / "model_0.pt", "cpu", 8, "fresh", [], 0.5)
    assert r["courses"] == "fresh" and r["levels"] == 2 and r["episode_s"] == pytest.approx(0.5)
    off = evaluation.FRESH_SEED_OFFSET
    assert {f"race.generator.0.seed={3 + off}", f"race.generator.1.seed={50 + off}"} <= set(seen[0])
    gen, _ = ckpts
    with pytest.raises(ConfigError, match="trained on one track"):
        evaluation.evaluate_courses(gen, "cpu", 8)
    with pytest.raises(ConfigError, match="needs a checkpoint trained on generated courses"):
        evaluation.evaluate_courses(multi_ckpt, "cpu", 8, "fresh")
    with pytest.raises(ConfigError, match="'train' or 'fresh'"):
        evaluation.evaluate_courses(multi_ckpt, "cpu", 8, "held")
    bench = _bench()
    _one_line_error(bench, capsys, ["--checkpoint", str(gen), "--device", "cpu"], "give --track and/or --courses")


def test_cli_courses_table(multi_ckpt, tmp_path, capsys):
    out = tmp_path / "courses.json"
    args = ["--checkpoint", str(multi_ckpt), "--courses", "train", "--course-episodes", "16", "--episode-s", "1.0"]
    assert _bench().main([*args, "--device", "cpu", "--json", str(out)]) == 0
    table = [line for line in capsys.readouterr().out.splitlines() if line.startswith("|")]
    assert table[0] == "| level | success (train courses) |"
    assert [row.split(" | ")[0] for row in table[2:]] == [
        "| 0",
        "| 1",
        "| 2",
        "| all episodes",
        "| crash rate",
        "| courses below 50%",
        "| courses never flown through",
        "| courses flown",
    ]
    m = json.loads(out.read_text())
    assert "rows" not in m and m["courses"][0]["episodes"] == 16 and m["courses"][0]["courses_flown"] == 3
