"""Env throughput: the full warpquad env step against raw mujoco-warp stepping.

Both sides use the same MJCF, options, substeps, num_envs and device, and both are replayed
Warp graphs; "raw" is substeps x `mjw.step` with a constant wrench in xfrc_applied, "env" is
`env.step(actions)` (action copy, controller + physics substeps, task, reset and observation
kernels, the returned copies). Timings alternate between the two, and the table reports
medians over repeats.

    python bench/throughput.py --device cpu --num-envs 1024 4096 16384
    python bench/throughput.py --device cuda --num-envs 1024 16384 131072 1048576
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import mujoco_warp as mjw
import torch
import warp as wp

import warpquad


def _time(fn, iters: int, sync) -> float:
    sync()
    t = time.perf_counter()
    for _ in range(iters):
        fn()
    sync()
    return (time.perf_counter() - t) / iters


def bench(task: str, device: str, num_envs: int, iters: int, repeats: int) -> dict:
    env = warpquad.make_env(task, num_envs=num_envs, device=device)
    sim = env.sim
    actions = torch.zeros(num_envs, env.num_actions, device=env.device)

    # Raw: a separate Data of the same size, substeps x mjw.step, constant hover wrench.
    with wp.ScopedDevice(sim.wp_device):
        raw_data = mjw.make_data(sim.mjm, nworld=num_envs, nconmax=0, njmax=0)
        wp.copy(raw_data.qpos, sim.data.qpos)
        if hasattr(env, "vehicle"):
            xf = wp.to_torch(raw_data.xfrc_applied)
            xf[:, env.vehicle.body_id, 2] = env.vehicle.mass * env.vehicle.gravity

    def raw_launches() -> None:
        for _ in range(env.substeps):
            mjw.step(sim.model, raw_data)

    raw = sim.capture(raw_launches)
    step = lambda: env.step(actions)  # noqa: E731
    sync = sim.synchronize
    for _ in range(3):
        raw()
        step()
    raw_t, env_t = [], []
    for _ in range(repeats):
        raw_t.append(_time(raw, iters, sync))
        env_t.append(_time(step, iters, sync))
    raw_med, env_med = statistics.median(raw_t), statistics.median(env_t)
    return {
        "task": task,
        "device": device,
        "num_envs": num_envs,
        "substeps": env.substeps,
        "raw_env_steps_per_s": num_envs / raw_med,
        "env_steps_per_s": num_envs / env_med,
        "physics_steps_per_s": num_envs * env.substeps / env_med,
        "env_over_raw_time": env_med / raw_med,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="hover")
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-envs", type=int, nargs="+", default=[1024, 4096, 16384])
    p.add_argument("--iters", type=int, default=20, help="steps per timing")
    p.add_argument("--repeats", type=int, default=5, help="timings per side (median reported)")
    p.add_argument("--json", default=None, help="append results as JSON lines to this file")
    args = p.parse_args()
    wp.config.quiet = True
    wp.init()
    name = (
        torch.cuda.get_device_name() if args.device.startswith("cuda") else f"cpu ({torch.get_num_threads()} threads)"
    )
    print(
        f"task {args.task}, device {args.device} [{name}], warp {wp.__version__}, mujoco-warp "
        f"{getattr(mjw, '__version__', '4.x')}, medians of {args.repeats} x {args.iters} steps"
    )
    print(
        f"{'num_envs':>9} | {'raw mjw env-steps/s':>20} | {'env steps/s':>12} | {'physics steps/s':>15} | env/raw time"
    )
    for n in args.num_envs:
        r = bench(args.task, args.device, n, args.iters, args.repeats)
        r["device_name"] = name
        print(
            f"{n:>9} | {r['raw_env_steps_per_s']:>20,.0f} | {r['env_steps_per_s']:>12,.0f} | "
            f"{r['physics_steps_per_s']:>15,.0f} | {r['env_over_raw_time']:.3f}x",
            flush=True,
        )
        if args.json:
            with open(args.json, "a") as f:
                f.write(json.dumps(r) + "\n")


if __name__ == "__main__":
    main()
