"""Time to threshold: wall-clock and env steps until a task's goal, over seeds.

Runs `train.py --set runner.stop_at_goal=true` once per seed (a fresh process each, kernel
cache warm after the first) and reads the goal from each run's summary.json. The goal is the
task's `runner.goal_*` (hover: crash_rate <= 0.01 and final_distance <= 0.10 m; race_circle:
gates_passed_mean >= 3.71 and crash_rate <= 0.05; 3-iteration means, judged once every env
lived a full episode). Wall-clock is the training loop from the runner's start (env build and
kernel load excluded). Prints one row per seed and the median.

    python bench/time_to_threshold.py --task hover --device cpu --seeds 0 1 2
    python bench/time_to_threshold.py --task race_circle --device cuda --set num_envs=16384 --label 16k

`--parallel N` runs N seeds at once (a sweep of settings on a big machine: env steps to goal
are unaffected, wall-clock is inflated by the sharing and should be re-measured alone).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def launch(task: str, device: str, seed: int, overrides: list[str], max_iterations: int | None, log_dir: Path):
    cmd = [sys.executable, str(ROOT / "train.py"), "--task", task, "--device", device, "--seed", str(seed)]
    cmd += ["--log-dir", str(log_dir / f"seed{seed}"), "--set", "runner.stop_at_goal=true"]
    if max_iterations is not None:
        cmd += ["--max-iterations", str(max_iterations)]
    for o in overrides:
        cmd += ["--set", o]
    log = open(log_dir / f"seed{seed}.log", "w")  # noqa: SIM115 - closed by the caller
    return subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, cwd=ROOT), log


def result(log_dir: Path, seed: int) -> dict:
    summaries = list((log_dir / f"seed{seed}").glob("*/*/summary.json"))
    if not summaries:
        tail = (log_dir / f"seed{seed}.log").read_text().strip().splitlines()[-1:]
        return {"seed": seed, "error": tail[0] if tail else "no output"}
    s = json.loads(summaries[0].read_text())
    g = s["goal"]
    return {
        "seed": seed,
        "device_name": s["device"],
        "goal_env_steps": g["env_steps"] if g else None,
        "goal_wall_s": g["wall_s"] if g else None,
        "goal_iteration": g["iteration"] if g else None,
        "run_env_steps": s["env_steps"],
        "run_wall_s": s["wall_clock_s"],
        "final_metrics": s["final_metrics"],
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="hover")
    p.add_argument("--device", default="cpu")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--max-iterations", type=int, default=None)
    p.add_argument("--parallel", type=int, default=1, help="seeds run at once (sweeps only)")
    p.add_argument("--label", default="", help="name of this setting in the table")
    p.add_argument("--json", default=None, help="append the result as a JSON line to this file")
    args = p.parse_args()

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        log_dir = Path(tmp)
        pending = list(args.seeds)
        running: list = []
        t0 = time.perf_counter()
        while pending or running:
            while pending and len(running) < args.parallel:
                seed = pending.pop(0)
                running.append(
                    (seed, *launch(args.task, args.device, seed, args.overrides, args.max_iterations, log_dir))
                )
            seed, proc, log = running.pop(0)
            proc.wait()
            log.close()
            rows.append(result(log_dir, seed))
        elapsed = time.perf_counter() - t0

    label = args.label or " ".join(args.overrides) or "default"
    print(
        f"{args.task} on {args.device} [{rows[0].get('device_name', '?')}], setting: {label}, "
        f"{'parallel ' + str(args.parallel) if args.parallel > 1 else 'one run at a time'}"
    )
    print(f"{'seed':>4} | {'goal env steps':>14} | {'goal wall s':>11} | {'iters':>5} | final metrics")
    for r in rows:
        if "error" in r:
            print(f"{r['seed']:>4} | error: {r['error']}")
            continue
        fm = {k: round(v, 3) for k, v in r["final_metrics"].items() if isinstance(v, float)}
        steps = f"{r['goal_env_steps'] / 1e6:.2f}M" if r["goal_env_steps"] else "not reached"
        wall = f"{r['goal_wall_s']:.1f}" if r["goal_wall_s"] else f">{r['run_wall_s']:.0f}"
        it = r["goal_iteration"] + 1 if r["goal_iteration"] is not None else "-"
        print(f"{r['seed']:>4} | {steps:>14} | {wall:>11} | {it:>5} | {fm}")
    reached = [r for r in rows if r.get("goal_wall_s")]
    med = {}
    if len(reached) == len(rows):
        med = {
            "median_goal_env_steps": statistics.median(r["goal_env_steps"] for r in rows),
            "median_goal_wall_s": statistics.median(r["goal_wall_s"] for r in rows),
        }
        print(
            f"median: {med['median_goal_env_steps'] / 1e6:.2f}M env steps, {med['median_goal_wall_s']:.1f} s "
            f"({len(rows)} seeds, {elapsed:.0f} s for the whole benchmark)"
        )
    else:
        print(f"goal reached in {len(reached)} of {len(rows)} seeds")
    if args.json:
        with open(args.json, "a") as f:
            f.write(
                json.dumps(
                    {
                        "task": args.task,
                        "device": args.device,
                        "label": label,
                        "overrides": args.overrides,
                        "parallel": args.parallel,
                        "rows": rows,
                        **med,
                    }
                )
                + "\n"
            )


if __name__ == "__main__":
    main()
