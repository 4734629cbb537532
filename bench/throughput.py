"""Env throughput: the full warpquad env step against raw mujoco-warp stepping and the ceiling.

All sides use the same substeps, num_envs and device, and all are replayed Warp graphs: "raw"
is substeps x `mjw.step` of the same MJCF and options with a constant wrench in xfrc_applied;
"env" is `env.step(actions)` (action copy, controller + physics substeps, the fused
task/reset/observation kernel, the returned copies); "fused" is the hand-written single-kernel
quadrotor step of `bench/fused_quad.py` (the ceiling of a specialised simulator). Timings
alternate between the sides, and the table reports medians over repeats.

    python bench/throughput.py --device cpu --num-envs 1024 4096 16384
    python bench/throughput.py --device cuda --num-envs 1024 16384 131072 1048576
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import time
from collections.abc import Callable

import mujoco_warp as mjw
import torch
import warp as wp

import warpquad
from warpquad.sim import Shard, Simulator
from warpquad.tasks.quad import QuadEnv

try:  # run as a script (bench/ on sys.path) or as a module
    from fused_quad import fused_quad_step
except ImportError:
    from bench.fused_quad import fused_quad_step


def _time(fn, iters: int, sync) -> float:
    sync()
    t = time.perf_counter()
    for _ in range(iters):
        fn()
    sync()
    return (time.perf_counter() - t) / iters


def bench(task: str, device: str, num_envs: int, iters: int, repeats: int, overrides: dict) -> dict:
    env = warpquad.make_env(task, num_envs=num_envs, device=device, **overrides)
    sim = env.sim
    actions = torch.zeros(num_envs, env.num_actions, device=env.device)

    # Raw: a second simulator of the same size and shards, substeps x mjw.step, constant hover wrench.
    raw_sim = Simulator(sim.mjm, num_envs, device, env.physics_dt, num_shards=env.num_shards)
    raw_sim.qpos.copy_(env.view.qpos)
    if hasattr(env, "vehicle"):
        xf = wp.to_torch(raw_sim.data.xfrc_applied)
        xf[:, env.vehicle.body_id, 2] = env.vehicle.mass * env.vehicle.gravity

    def raw_launches(s: Shard) -> None:
        for _ in range(env.substeps):
            raw_sim.step(s)

    raw = raw_sim.capture(raw_launches)
    step = lambda: env.step(actions)  # noqa: E731
    sides = {"raw": raw, "env": step}
    if hasattr(env, "vehicle"):
        sides["fused"] = _fused_step(env)
    sync = sim.synchronize
    for _ in range(3):
        for fn in sides.values():
            fn()
    times: dict[str, list[float]] = {k: [] for k in sides}
    for _ in range(repeats):
        for k, fn in sides.items():
            times[k].append(_time(fn, iters, sync))
    med = {k: statistics.median(v) for k, v in times.items()}
    raw_med, env_med = med["raw"], med["env"]
    fused = {}
    if "fused" in med:
        fused = {"fused_env_steps_per_s": num_envs / med["fused"], "env_over_fused_time": env_med / med["fused"]}
    return {
        "task": task,
        "device": device,
        "num_envs": num_envs,
        "substeps": env.substeps,
        "threads": env.num_shards,
        "raw_env_steps_per_s": num_envs / raw_med,
        "env_steps_per_s": num_envs / env_med,
        "physics_steps_per_s": num_envs * env.substeps / env_med,
        "env_over_raw_time": env_med / raw_med,
        **fused,
    }


def _fused_step(env: QuadEnv) -> Callable[[], None]:
    """A graph of the hand-fused quadrotor kernel over the env's batch, hovering from rest.

    The state arrays live in `launch`'s closure, which the captured graph's replay keeps alive
    (`Simulator.capture`): freed under a replaying graph, they were the illegal memory access
    (CUDA error 700) this benchmark hit at 262,144 envs on an H100."""
    v, c, n = env.vehicle, env.cfg.controller, env.num_envs
    with wp.ScopedDevice(env.wp_device):
        command = wp.full(n, wp.vec4(v.mass * v.gravity, 0.0, 0.0, 0.0), dtype=wp.vec4)
        pos = wp.full(n, wp.vec3(0.0, 0.0, 1.0), dtype=wp.vec3)
        vel = wp.zeros(n, dtype=wp.vec3)
        quat = wp.full(n, wp.vec4(1.0, 0.0, 0.0, 0.0), dtype=wp.vec4)
        omega = wp.zeros(n, dtype=wp.vec3)

    def launch() -> None:
        wp.launch(
            fused_quad_step,
            n,
            inputs=[
                env.substeps,
                env.physics_dt,
                v.mass,
                v.gravity,
                wp.vec3(*v.inertia),
                v.arm_d,
                v.yaw_torque_coeff,
                v.max_thrust,
                wp.vec3(*c.kp),
                command,
            ],
            outputs=[pos, vel, quat, omega],
        )

    return env.sim.capture(lambda s: launch())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="hover")
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--iters", type=int, default=20, help="steps per timing")
    p.add_argument("--repeats", type=int, default=5, help="timings per side (median reported)")
    p.add_argument("--threads", type=int, default=None, help="CPU: world shards/threads (default: the config's)")
    p.add_argument("--json", default=None, help="append results as JSON lines to this file")
    args = p.parse_args()
    wp.config.log_level = wp.LOG_WARNING  # no per-module load lines
    wp.init()
    if args.device == "cpu":
        # As in training (training.loop.rollout_threads): idle torch OpenMP workers spin-wait after each
        # op and would steal the cores the env's shards run on.
        torch.set_num_threads(1)
    name = torch.cuda.get_device_name() if args.device.startswith("cuda") else f"cpu ({os.cpu_count()} cores)"
    print(
        f"task {args.task}, device {args.device} [{name}], warp {wp.__version__}, mujoco-warp "
        f"{getattr(mjw, '__version__', '4.x')}, medians of {args.repeats} x {args.iters} steps"
    )
    print(
        f"{'num_envs':>9} | {'threads':>7} | {'raw mjw env-steps/s':>20} | {'env steps/s':>12} | "
        f"{'physics steps/s':>15} | "
        f"env/raw time | {'fused-kernel env-steps/s':>24} | env/fused time"
    )
    for n in args.num_envs:
        overrides = {} if args.threads is None else {"sim__cpu_threads": args.threads}
        r = bench(args.task, args.device, n, args.iters, args.repeats, overrides)
        r["device_name"] = name
        print(
            f"{n:>9} | {r['threads']:>7} | {r['raw_env_steps_per_s']:>20,.0f} | {r['env_steps_per_s']:>12,.0f} | "
            f"{r['physics_steps_per_s']:>15,.0f} | {r['env_over_raw_time']:>11.3f}x | "
            f"{r.get('fused_env_steps_per_s', math.nan):>24,.0f} | {r.get('env_over_fused_time', math.nan):.1f}x",
            flush=True,
        )
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
