"""Two PPO updates side by side on the same stored rollouts: rsl-rl's PPO.update against
LeanPPO.update (`--compare lean`), the task's own update with torch's per-tensor Adam (what
rsl-rl's "adam" gets on the CPU) against torch's fused Adam kernel (`--compare fused_adam`), or
the task's own update on torch's default intra-op threads against one thread (`--compare threads`),
or a camera task's update with its frames and convolutions in channels-last memory (the CPU default)
against the contiguous layout rsl-rl allocates (`--compare channels_last`).

Builds the task's trainer, runs warm-up iterations, then per round collects one rollout and times
both updates of it from the same weights, optimizer state and RNG seed, in alternating order (each
update is restored before the other runs). Prints the median update time of each, the ratio, and
the largest weight difference between the two results.

    python bench/update_ab.py --task race_circle --device cpu --rounds 7
    python bench/update_ab.py --task hover --device cpu --compare fused_adam --rounds 15
    python bench/update_ab.py --task hover --device cpu --compare threads --rounds 15
    python bench/update_ab.py --task race_circle_camera --device cpu --compare channels_last --rounds 5
"""

from __future__ import annotations

import argparse
import copy
import statistics
import tempfile
import time

import torch
from rsl_rl.algorithms import PPO

from warpquad.tasks import load_task_config
from warpquad.training import Trainer
from warpquad.training.rsl import frames_channels_last


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="race_circle")
    p.add_argument("--device", default="cpu")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--rounds", type=int, default=7)
    p.add_argument("--warmup", type=int, default=2)
    p.add_argument("--compare", choices=["lean", "fused_adam", "threads", "channels_last", "compile"], default="lean")
    args = p.parse_args()

    extra = ["ppo.lean_update=true"] if args.compare == "lean" else []
    cfg = load_task_config(args.task, [*args.overrides, *extra], device=args.device)
    tr = Trainer(cfg, args.device, tempfile.mkdtemp(), quiet=True)
    alg = tr.alg
    sync = torch.cuda.synchronize if torch.device(tr.device).type == "cuda" else (lambda: None)

    def adam_kernel(fused: bool) -> None:
        # Set after load_state_dict, which restores the saved flag; on the CPU both kernels keep
        # Adam's step count on the CPU, so the loaded state fits either.
        for group in alg.optimizer.param_groups:
            group["fused"] = fused or None

    if args.compare == "lean":
        assert alg._lean(), f"{args.task}: this config takes rsl-rl's update (a CNN, RNN, RND or symmetry)"
        variants = {"rsl_rl": (lambda: None, lambda: PPO.update(alg)), "lean": (lambda: None, alg.update)}
    elif args.compare == "compile":
        assert alg._lean(), f"{args.task}: this config takes rsl-rl's update (a CNN, RNN, RND or symmetry)"
        variants = {
            "eager": (lambda: alg.set_compile_loss(False), alg.update),
            "compiled": (lambda: alg.set_compile_loss(True), alg.update),
        }
    elif args.compare == "fused_adam":
        assert torch.device(tr.device).type == "cpu", "--compare fused_adam: the CPU only"
        variants = {"adam": (lambda: adam_kernel(False), alg.update), "fused": (lambda: adam_kernel(True), alg.update)}
    elif args.compare == "channels_last":
        assert cfg.has_camera and torch.device(tr.device).type == "cpu", "--compare channels_last: a camera task, CPU"

        def contiguous() -> None:
            for cnn in alg.actor.cnns.values():
                cnn.to(memory_format=torch.contiguous_format)
            stored = alg.storage.observations
            for key in list(stored.keys()):
                stored[key] = stored[key].contiguous()

        variants = {
            "contiguous": (contiguous, alg.update),
            "channels_last": (lambda: frames_channels_last(alg), alg.update),
        }
    else:
        assert torch.device(tr.device).type == "cpu", "--compare threads: the CPU only"
        default = torch.get_num_threads()
        variants = {
            f"{default}_threads": (lambda: torch.set_num_threads(default), alg.update),
            "1_thread": (lambda: torch.set_num_threads(1), alg.update),
        }
    names = tuple(variants)  # (reference, candidate), in the order printed
    first, second = names
    for _ in range(args.warmup):
        tr.collect()
        if args.compare == "compile":  # compile in the warm-up, not in a timed round
            t0 = time.perf_counter()
            variants["compiled"][0]()
            tr.update()
            print(f"  a compiled update in the warm-up: {time.perf_counter() - t0:.1f} s")
            continue
        tr.update()

    times: dict[str, list[float]] = {n: [] for n in names}
    diffs, same_lr = [], 0
    for r in range(args.rounds):
        tr.collect()
        steps = alg.storage.step
        state = (alg.actor.state_dict(), alg.critic.state_dict(), alg.optimizer.state_dict(), alg.learning_rate)
        start = copy.deepcopy(state)
        order = list(names)
        if r % 2:
            order.reverse()
        result, lrs = {}, {}
        for name in order:
            prepare, update = variants[name]
            alg.actor.load_state_dict(start[0])
            alg.critic.load_state_dict(start[1])
            alg.optimizer.load_state_dict(start[2])
            prepare()
            alg.learning_rate = start[3]
            alg.storage.step = steps
            torch.manual_seed(r)
            sync()
            t0 = time.perf_counter()
            update()
            sync()
            times[name].append(time.perf_counter() - t0)
            result[name] = [q.detach().clone() for q in alg.actor.parameters()]
            lrs[name] = alg.learning_rate
        same_lr += lrs[first] == lrs[second]
        diffs.append(max(float((a - b).abs().max()) for a, b in zip(result[first], result[second], strict=True)))

    ref, new = statistics.median(times[first]), statistics.median(times[second])
    n = cfg.num_envs * cfg.runner.num_steps_per_env
    print(
        f"{args.task} ({tr.device}, {cfg.num_envs} envs, {cfg.ppo.num_learning_epochs} epochs x "
        f"{cfg.ppo.num_mini_batches} minibatches of {n // cfg.ppo.num_mini_batches}), medians of {args.rounds}:"
    )
    label = {
        "rsl_rl": "rsl-rl PPO.update",
        "lean": "LeanPPO.update",
        "adam": "Adam",
        "fused": "fused Adam",
        "eager": "LeanPPO.update",
        "compiled": "LeanPPO.update, loss compiled",
    }
    first_label, second_label = label.get(first, first), label.get(second, second)
    print(f"  {first_label} {ref:.3f} s   {second_label} {new:.3f} s   ratio {ref / new:.2f}x")
    print("  all: " + ", ".join(f"{n} {[round(t, 3) for t in times[n]]}" for n in names))
    # The two agree to 1e-5 on small rollouts (tests/test_lean_ppo.py). On full-size ones rounding
    # differences grow through Adam's per-weight normalisation (race_circle with ppo.schedule=fixed:
    # up to 1.5e-2 after one update); the adaptive schedule adds threshold flips of the KL, always
    # possible at the first minibatch, whose KL is rounding alone.
    print(
        f"  largest actor weight difference after one update: {max(diffs):.2e} (median {statistics.median(diffs):.2e});"
        f" the same final learning rate in {same_lr} of {args.rounds} rounds"
    )


if __name__ == "__main__":
    main()
