"""Where the time of one PPO iteration goes: env stepping, policy inference, returns, update.

Runs the trainer's own phases (`Trainer.collect()` and `Trainer.update()` of
`warpquad.training`) for a few iterations and times the pieces of each: `collect(mark=...)`
reports the end of every act / env.step / process_env_step and of the returns. On CUDA every
phase boundary synchronizes the device so that time is charged to the phase that queued the
work (the synchronizations themselves cost a little, so the sum is slightly above a
free-running iteration of the trainer, which is printed too). Medians over iterations, the
first (warm-up) iterations dropped.

How far the update is from the hardware: the FLOP of one update (matmuls and convolutions,
forward and backward, counted by torch's `FlopCounterMode` on one extra update; elementwise work
is not counted), the FLOP/s that gives at the update's median time, and its fraction of this
device's measured peak (the best of square float32 matmuls timed here with the update's threads).

    python bench/iteration_profile.py --task hover --device cpu
    python bench/iteration_profile.py --task race_circle --device cuda --set num_envs=16384
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch
import warp as wp

from warpquad.tasks import load_task_config
from warpquad.training import Trainer


class PhaseClock:
    """`Trainer.collect(mark=clock)`: charges the time since the previous mark to the phase named."""

    def __init__(self, sync: Callable[[], None]) -> None:
        self.sync = sync
        self.totals: dict[str, float] = {}
        self.t = 0.0

    def start(self) -> None:
        self.sync()
        self.totals = {}
        self.t = time.perf_counter()

    def __call__(self, phase: str) -> None:
        self.sync()
        now = time.perf_counter()
        self.totals[phase] = self.totals.get(phase, 0.0) + now - self.t
        self.t = now


def matmul_peak(device: str, sizes: tuple[int, ...] = (512, 1024, 2048), reps: int = 5) -> float:
    """The best float32 FLOP/s of square matmuls on this device (the update's thread count)."""
    best = 0.0
    for n in sizes:
        a, b = torch.randn(n, n, device=device), torch.randn(n, n, device=device)
        sync = torch.cuda.synchronize if torch.device(device).type == "cuda" else (lambda: None)
        a @ b
        times = []
        for _ in range(reps):
            sync()
            t0 = time.perf_counter()
            a @ b
            sync()
            times.append(time.perf_counter() - t0)
        best = max(best, 2 * n**3 / min(times))
    return best


def update_flop(tr: Trainer) -> int:
    """Matmul and convolution FLOP of one PPO update (forward and backward), on a fresh rollout."""
    from torch.utils.flop_counter import FlopCounterMode

    tr.collect()
    # A compiled loss and a graph replay run the same matmuls; the counter sees them in eager
    # calls only (a graph update's steps run eagerly with `capture` off, the graph kept).
    compiled = getattr(tr.alg, "compile_loss", False)
    captured = getattr(tr.alg, "capture", False)
    if compiled:
        tr.alg.set_compile_loss(False)
    if captured:
        tr.alg.capture = False
    with FlopCounterMode(display=False) as counter:
        tr.update()
    if captured:
        tr.alg.capture = True
    if compiled:
        tr.alg.set_compile_loss(True)
    return int(counter.get_total_flops())


def profile(task: str, device: str, overrides: list[str], iters: int, warmup: int) -> dict:
    cfg = load_task_config(task, overrides, device=device)
    with tempfile.TemporaryDirectory() as tmp:
        tr = Trainer(cfg, device, Path(tmp), quiet=True)
        sync = torch.cuda.synchronize if torch.device(tr.device).type == "cuda" else (lambda: None)
        clock = PhaseClock(sync)
        rows = []
        for it in range(warmup + iters):
            clock.start()
            t0 = clock.t
            tr.collect(mark=clock)
            u0 = time.perf_counter()
            tr.update()
            sync()
            u1 = time.perf_counter()
            tr.env.episode_stats(clear=True)  # the trainer's one host sync per iteration
            t_it = time.perf_counter() - t0
            if it >= warmup:
                rows.append({**clock.totals, "update": u1 - u0, "iteration": t_it})
        flop = update_flop(tr)
        peak = matmul_peak(tr.device)
        # Free-running iterations (no per-phase syncs) of the trainer itself, for comparison.
        tr.learn(num_iterations=warmup + iters)
        free = statistics.median(h["collect_s"] + h["learn_s"] for h in tr.history[warmup:])
    med = {k: statistics.median(r[k] for r in rows) for k in rows[0]}
    n = cfg.num_envs * cfg.runner.num_steps_per_env
    return {
        "task": task,
        "device": device,
        "num_envs": cfg.num_envs,
        "steps_per_env": cfg.runner.num_steps_per_env,
        "mini_batches": cfg.ppo.num_mini_batches,
        "epochs": cfg.ppo.num_learning_epochs,
        "transitions": n,
        "median_s": med,
        "free_running_iteration_s": free,
        "env_steps_per_s_free": n / free,
        "update_flop": flop,
        "update_flop_per_s": flop / med["update"],
        "matmul_peak_flop_per_s": peak,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="hover")
    p.add_argument("--device", default="cpu")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--iters", type=int, default=5)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--json", default=None, help="append the result as a JSON line to this file")
    args = p.parse_args()
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    r = profile(args.task, args.device, args.overrides, args.iters, args.warmup)
    m = r["median_s"]
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else f"cpu, {torch.get_num_threads()} threads"
    print(
        f"{r['task']} on {args.device} [{name}]: {r['num_envs']} envs x {r['steps_per_env']} steps = "
        f"{r['transitions']:,} transitions, {r['epochs']} epochs x {r['mini_batches']} minibatches "
        f"(medians of {args.iters} iterations, s)"
    )
    total = sum(m[k] for k in ("env", "policy", "returns", "update"))
    print(f"{'phase':<22} {'s/iter':>8} {'share':>7}")
    for k, label in (
        ("env", "rollout: env.step"),
        ("policy", "rollout: policy+storage"),
        ("returns", "returns (GAE)"),
        ("update", "PPO update"),
    ):
        print(f"{label:<22} {m[k]:>8.3f} {m[k] / total:>7.1%}")
    print(f"{'sum (synced phases)':<22} {total:>8.3f}")
    print(
        f"{'free-running iteration':<22} {r['free_running_iteration_s']:>8.3f}  "
        f"({r['env_steps_per_s_free'] / 1e3:,.0f}k env steps/s incl. PPO)"
    )
    achieved = r["update_flop_per_s"]
    print(
        f"PPO update: {r['update_flop'] / 1e9:,.1f} GFLOP (matmuls and convolutions) in {m['update']:.3f} s = "
        f"{achieved / 1e9:,.1f} GFLOP/s, {achieved / r['matmul_peak_flop_per_s']:.1%} of this device's "
        f"measured matmul peak ({r['matmul_peak_flop_per_s'] / 1e9:,.1f} GFLOP/s)"
    )
    if args.json:
        r["device_name"] = name
        r["overrides"] = args.overrides
        with open(args.json, "a") as f:
            f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
