"""Sweep: time to a task's goal over a grid of settings and seeds, as a markdown table.

Every combination of the `--grid` axes is trained once per seed with `runner.stop_at_goal=true`
(`time_to_threshold.py`'s runs: a fresh `train.py` process each, one at a time), and the table
gives, per setting, each seed's goal wall-clock and iteration and their medians. Settings are
chosen by time to the goal over seeds, not by throughput; a setting whose seed does not reach
the goal is marked so (its median is not given).

    python bench/sweep.py --task hover --grid num_envs=512,1024 --grid ppo.num_learning_epochs=3,5
    python bench/sweep.py --task hover --grid policy.activation=elu,relu --seeds 0 1 2 --out sweep.md
"""

from __future__ import annotations

import argparse
import itertools
import json
import statistics
import tempfile
from pathlib import Path

try:  # run as a script (bench/ on sys.path) or as a module
    from time_to_threshold import launch, result
except ImportError:
    from bench.time_to_threshold import launch, result


def parse_axis(text: str) -> tuple[str, list[str]]:
    """`key=v1,v2` -> (key, [v1, v2]); a value in brackets keeps its commas (`dims=[32,32],[64,64]`)."""
    key, _, values = text.partition("=")
    out, depth, cur = [], 0, ""
    for ch in values:
        depth += ch == "["
        depth -= ch == "]"
        if ch == "," and depth == 0:
            out.append(cur)
            cur = ""
        else:
            cur += ch
    out.append(cur)
    if not key or not all(out):
        raise SystemExit(f"--grid '{text}' must look like key=value1,value2")
    return key, out


def run_setting(task: str, device: str, seeds: list[int], overrides: list[str], max_iterations: int | None) -> list:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in seeds:
            proc, log = launch(task, device, seed, overrides, max_iterations, Path(tmp))
            proc.wait()
            log.close()
            rows.append(result(Path(tmp), seed))
    return rows


def cell(r: dict) -> str:
    if "error" in r:
        return "error"
    if r["goal_wall_s"] is None:
        return f"not reached ({r['run_wall_s']:.0f} s)"
    return f"{r['goal_wall_s']:.1f} s / it {r['goal_iteration'] + 1}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="hover")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seeds", type=int, nargs="+", default=[0])
    p.add_argument("--grid", action="append", default=[], metavar="KEY=V1,V2", help="one axis of the grid")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE", help="fixed")
    p.add_argument("--max-iterations", type=int, default=None)
    p.add_argument("--out", default=None, help="also write the table to this markdown file")
    p.add_argument("--json", default=None, help="append every setting's rows as JSON lines to this file")
    args = p.parse_args()

    axes = [parse_axis(a) for a in args.grid]
    keys = [k for k, _ in axes]
    header = "| " + " | ".join([*keys, *(f"seed {s}" for s in args.seeds), "median goal s"]) + " |"
    lines = [
        f"{args.task} on {args.device}, fixed: {' '.join(args.overrides) or 'the task file'}; "
        "goal wall-clock (training loop) / goal iteration",
        "",
        header,
        "|" + " --- |" * (len(keys) + len(args.seeds) + 1),
    ]
    print("\n".join(lines), flush=True)
    for values in itertools.product(*(v for _, v in axes)):
        setting = [f"{k}={v}" for k, v in zip(keys, values, strict=True)]
        rows = run_setting(args.task, args.device, args.seeds, args.overrides + setting, args.max_iterations)
        walls = [r.get("goal_wall_s") for r in rows]
        median = f"{statistics.median(walls):.1f}" if all(walls) else "-"
        line = "| " + " | ".join([*values, *(cell(r) for r in rows), median]) + " |"
        lines.append(line)
        print(line, flush=True)
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps({"task": args.task, "overrides": args.overrides + setting, "rows": rows}) + "\n")
    if args.out:
        Path(args.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
