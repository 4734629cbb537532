"""Track evaluation: one checkpoint on a list of tracks, as a markdown table for BENCHMARKS.md.

Per track, N deterministic episodes at once (one per env) from the track's start pose, perturbed
by the spawn noise (`play.py --track T --start pose`'s evaluation): success (a lap, or an open
course to its end, without a crash), gates per episode, crash rate, lap (open: course) time mean
and best, and, where `--specialist TRACK=CKPT` names a checkpoint trained on that track, its best
lap under the same protocol and the generalist's best lap over it (`TRACK=SECONDS` gives a best lap
recorded earlier, e.g. BENCHMARKS.md's 2.92 s on circle and 8.44 s on split_s). The last row holds the means
over the tracks, the worst success and the mean lap ratio.

    python bench/track_eval.py --checkpoint runs/race_random/<run>/model_599.pt --track circle --track split_s \
        --specialist circle=runs/race_circle/<run>/model_149.pt --episode-s 24 --json tracks.json
    python bench/track_eval.py --checkpoint <ckpt> --track warpquad/cfg/tracks/heldout --episodes 100

`--track` takes a name (warpquad/cfg/tracks/<name>.yaml), a YAML path or a folder (all its
*.yaml, sorted); it is repeatable. `--courses train` flies a checkpoint trained on generated
courses (race_random*) on its own courses, `--courses fresh` on a new sample of the same levels
(every generator seed moved on): many episodes at once, one per env, each on a course drawn per
level, from its start pose, reported per level with the share of courses flown that succeed less
than half the time. It measures a generalist on its distribution rather than on 20 courses:

    python bench/track_eval.py --checkpoint <ckpt> --courses train --courses fresh --course-episodes 8192 --episode-s 20
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from warpquad.cli import add_override_argument, fail, pick_device
from warpquad.errors import ConfigError


def parse_specialists(items: list[str]) -> dict[str, str | float]:
    """`NAME=CKPT` or `NAME=SECONDS` pairs -> {NAME: CKPT or a recorded best lap in s}; a malformed
    or repeated name is a one-line error."""
    out: dict[str, str | float] = {}
    for item in items:
        name, sep, ckpt = item.partition("=")
        if not sep or not name or not ckpt:
            raise ConfigError(f"--specialist '{item}' must look like TRACK=CHECKPOINT")
        if name in out:
            raise ConfigError(f"--specialist: track '{name}' given twice")
        try:
            out[name] = float(ckpt)
        except ValueError:
            out[name] = ckpt
    return out


def _pct(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.0f}%"


def _num(x: float | None, fmt: str = ".2f") -> str:
    return "-" if x is None else format(x, fmt)


def markdown_table(result: dict) -> str:
    """One row per track and a summary row, in BENCHMARKS.md's table style."""
    head = [
        "track",
        "gates",
        "course",
        "success",
        "gates / episode",
        "crash",
        "lap mean s",
        "lap best s",
        "specialist best s",
        "lap / specialist's",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in result["rows"]:
        cells = [
            r["track"],
            str(r["gates"]),
            "loop" if r["loop"] else "open",
            _pct(r["success_rate"]),
            _num(r["gates_per_episode"]),
            _pct(r["crash_rate"]),
            _num(r["lap_time_mean_s"]),
            _num(r["lap_time_best_s"]),
            _num(r["specialist_lap_time_best_s"]),
            _num(r["lap_ratio"], ".3f"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    s = result["summary"]
    ratio = _num(s["lap_ratio_mean"], ".3f")
    if s["lap_ratio_mean"] is not None:
        ratio += f" ({s['lap_ratio_tracks']} tracks)"
    cells = [
        f"**mean of {s['tracks']}**",
        "",
        f"{s['tracks_with_lap']} with a lap",
        f"{_pct(s['success_rate_mean'])} (min {_pct(s['success_rate_min'])}: {s['success_rate_min_track']})",
        _num(s["gates_per_episode_mean"]),
        _pct(s["crash_rate_mean"]),
        "",
        "",
        "",
        ratio,
    ]
    lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def courses_table(results: list[dict]) -> str:
    """Success per generator level of each `--courses` evaluation, and their totals."""
    head = ["level", *(f"success ({r['courses']} courses)" for r in results)]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for k in range(results[0]["levels"]):
        lines.append(f"| {k} | " + " | ".join(_pct(r["success_by_level"][k]) for r in results) + " |")
    for label, key in (
        ("all episodes", "success_rate"),
        ("crash rate", "crash_rate"),
        ("courses below 50%", "courses_below_half"),
        ("courses never flown through", "courses_never"),
    ):
        lines.append(f"| {label} | " + " | ".join(_pct(r[key]) for r in results) + " |")
    lines.append("| courses flown | " + " | ".join(str(r["courses_flown"]) for r in results) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--checkpoint", required=True, help="model_<it>.pt of a race run (the generalist)")
    p.add_argument(
        "--track",
        dest="tracks",
        action="append",
        default=[],
        metavar="NAME|FILE|DIR",
        help="a track name, a track YAML file or a folder of them (repeatable)",
    )
    p.add_argument(
        "--courses",
        action="append",
        default=[],
        choices=["train", "fresh"],
        help="a generated-course checkpoint on its own courses (train) or on a new sample of its levels (fresh)",
    )
    p.add_argument("--course-episodes", type=int, default=4096, help="episodes for each --courses, one per env")
    p.add_argument(
        "--specialist",
        action="append",
        default=[],
        metavar="TRACK=CKPT|SECONDS",
        help="a checkpoint trained on this track (its name or file stem), or that checkpoint's best lap in s "
        "as recorded in BENCHMARKS.md: the generalist's best lap is compared to it (repeatable)",
    )
    p.add_argument("--episodes", type=int, default=100, help="deterministic episodes per track, one per env")
    p.add_argument(
        "--episode-s",
        type=float,
        default=None,
        help="episode length in s (default: the checkpoint's termination.episode_length_s)",
    )
    p.add_argument("--device", default=None, help="cpu or cuda[:N] (default: cuda when usable)")
    add_override_argument(p, "for every evaluation, e.g. --set race.gate_mode=plane (repeatable)")
    p.add_argument("--json", default=None, help="also write the rows and the summary to this JSON file")
    args = p.parse_args(argv)
    try:
        from warpquad.evaluation import evaluate_courses, evaluate_tracks

        if not args.tracks and not args.courses:
            raise ConfigError("nothing to evaluate: give --track and/or --courses")
        specialists = parse_specialists(args.specialist)
        device = pick_device(args.device)
        result = {}
        if args.tracks:
            result = evaluate_tracks(
                args.checkpoint, args.tracks, device, args.episodes, args.overrides, specialists, args.episode_s
            )
        result["courses"] = [
            evaluate_courses(args.checkpoint, device, args.course_episodes, c, args.overrides, args.episode_s)
            for c in args.courses
        ]
        if args.json:
            try:
                Path(args.json).write_text(json.dumps(result, indent=2, default=str))
            except OSError as e:
                raise ConfigError(f"cannot write {args.json}: {e.strerror}") from None
    except Exception as e:  # noqa: BLE001
        return fail(e)
    setting = f", {' '.join(args.overrides)}" if args.overrides else ""
    if args.tracks:
        print(
            f"{args.checkpoint}: {result['episodes']} episodes of {result['episode_s']:g} s per track from the "
            f"start pose, on {device}{setting}"
        )
        print(markdown_table(result))
    if result["courses"]:
        c = result["courses"][0]
        print(
            f"{args.checkpoint}: {c['episodes']} episodes of {c['episode_s']:g} s on generated courses, one per env, "
            f"from each course's start pose, on {device}{setting}"
        )
        print(courses_table(result["courses"]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
