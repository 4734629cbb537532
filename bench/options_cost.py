"""What an env option costs per env step, measured side by side with the option off.

Each variant is a full env (same task, num_envs and device) built with its overrides; timings of
`env.step` alternate between the variants over `--repeats` rounds, and the table reports each
variant's median step time and its ratio to the first (the baseline). The default variants are
the domain randomisation of race_circle_dr (everything on, and each part alone).

    python bench/options_cost.py --device cpu --num-envs 4096
    python bench/options_cost.py --device cuda --num-envs 4096 65536 --json out.jsonl
    python bench/options_cost.py --variant "plane=race.gate_mode=plane" --variant "dr=@race_circle_dr"
    python bench/options_cost.py --task race_circle_camera --num-envs 1024 4096 --set camera.enabled=false \
        --variant "camera=camera.enabled=true"       # the FPV camera's cost (every variant gets --set)
    python bench/options_cost.py --task race_random --tracks 1 4 1024 4096
                            # many tracks: race_random on the circle alone (T = 1), then its
                            # generator levels scaled to T tracks in all
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import torch
import yaml

import warpquad
from warpquad.config import resolve_task_path
from warpquad.evaluation import section_overrides
from warpquad.schema import read_yaml
from warpquad.tasks import load_task_config
from warpquad.training.loop import rollout_threads

DR_PARTS = {
    "motors": ["controller.motor_dynamics=true"],
    "body": ["randomize.mass=[0.75, 1.25]", "randomize.inertia=[0.8, 1.2]"],
    "airframe": ["randomize.thrust=[0.85, 1.15]", "randomize.kp=[0.8, 1.2]", "randomize.drag=[0.0, 0.005]"],
    "delay": ["randomize.action_delay=[0, 2]"],
    "noise": ["randomize.obs_noise.position=0.02", "randomize.obs_noise.rates=0.1"],
    "thrust adaptation": ["controller.thrust_adaptation_tau=0.2"],
}


def dr_overrides() -> list[str]:
    """race_circle_dr's randomize and controller sections as overrides of race_circle."""
    data = read_yaml(resolve_task_path("race_circle_dr"))
    return section_overrides({k: data[k] for k in ("controller", "randomize")})


def parse_variant(text: str) -> tuple[str, list[str]]:
    """'label=key=value,key=value' or 'label=@race_circle_dr'."""
    label, _, rest = text.partition("=")
    if rest == "@race_circle_dr":
        return label, dr_overrides()
    return label, [o for o in rest.split(",") if o]


def track_variants(task: str, counts: list[int]) -> list[tuple[str, list[str]]]:
    """The task's generator levels scaled to T tracks in all (T = 1: the circle track alone)."""
    levels = read_yaml(resolve_task_path(task)).get("race", {}).get("generator", [])
    if not levels:
        raise SystemExit(f"--tracks needs a task with race.generator levels ('{task}' has none)")
    out = []
    for t in counts:
        if t == 1:
            out.append(("T=1 (circle)", ["race.generator=[]", "race.track=circle"]))
            continue
        scaled = [{**lv, "num_tracks": max(1, t // len(levels))} for lv in levels]
        total = sum(lv["num_tracks"] for lv in scaled)
        out.append((f"T={total}", ["race.generator=" + yaml.safe_dump(scaled, default_flow_style=True).strip()]))
    return out


def run(
    task: str,
    device: str,
    num_envs: int,
    variants: list[tuple[str, list[str]]],
    iters: int,
    repeats: int,
    common: list[str] = (),
):
    envs = []
    for _, overrides in variants:
        cfg = load_task_config(task, device=device, overrides=[f"num_envs={num_envs}", *common, *overrides])
        envs.append(warpquad.env_from_config(cfg, device))
    actions = torch.zeros(num_envs, 4, device=envs[0].device)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    times: list[list[float]] = [[] for _ in envs]
    for env in envs:  # warm-up
        for _ in range(5):
            env.step(actions)
    for _ in range(repeats):
        for i, env in enumerate(envs):
            sync()
            with rollout_threads(env):  # torch's threads as a training rollout sets them
                t = time.perf_counter()
                for _ in range(iters):
                    env.step(actions)
                sync()
                times[i].append((time.perf_counter() - t) / iters)
    med = [statistics.median(t) for t in times]
    return [
        {"task": task, "device": device, "num_envs": num_envs, "variant": v, "step_ms": 1e3 * m, "x_off": m / med[0]}
        for (v, _), m in zip(variants, med, strict=True)
    ]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="race_circle")
    p.add_argument("--device", default="cpu")
    p.add_argument("--num-envs", type=int, nargs="+", default=[4096])
    p.add_argument("--variant", action="append", default=None, help="label=key=value,... (repeatable); first: 'off'")
    p.add_argument("--tracks", type=int, nargs="+", default=None, help="compare T tracks in all (first: baseline)")
    p.add_argument("--iters", type=int, default=20)
    p.add_argument("--repeats", type=int, default=15)
    p.add_argument("--json", default=None)
    p.add_argument("--set", action="append", default=[], help="key=value applied to every variant, 'off' included")
    args = p.parse_args()
    variants = [("off", [])]
    if args.tracks:
        variants = track_variants(args.task, args.tracks)
    elif args.variant:
        variants += [parse_variant(v) for v in args.variant]
    else:
        dr = dr_overrides()
        variants += [("dr (race_circle_dr)", dr), ("dr, no adaptation", [*dr, "controller.thrust_adaptation_tau=0.0"])]
        variants += list(DR_PARTS.items())
    print(f"{'envs':>8} {'variant':>22} {'step ms':>9} {'x off':>7}")
    for n in args.num_envs:
        for row in run(args.task, args.device, n, variants, args.iters, args.repeats, args.set):
            print(f"{n:>8} {row['variant']:>22} {row['step_ms']:>9.3f} {row['x_off']:>7.3f}")
            if args.json:
                with open(args.json, "a") as f:
                    f.write(json.dumps(row) + "\n")


if __name__ == "__main__":
    main()
