"""Where one PPO update's time goes, by function (cProfile), and the bare MLP cost beside it.

Builds the task's trainer, runs two warm-up iterations, profiles one `Trainer.update()` (rsl-rl's
`PPO.update`) and prints the functions by their own time; then times a forward + backward + Adam
step of a bare copy of the actor and critic MLPs on one minibatch with each activation, so the
overhead around the networks can be read off.

    python bench/update_profile.py --task race_circle
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import tempfile
import time
from pathlib import Path

import torch

from warpquad.tasks import load_task_config
from warpquad.training import Trainer


def mlp_step_ms(n_obs: int, hidden: list[int], n_act: int, batch: int, activation: type, iters: int = 40) -> float:
    """ms per forward + backward + Adam step of an actor and a critic MLP on one minibatch."""

    def mlp(out: int) -> torch.nn.Sequential:
        dims, layers = [n_obs, *hidden], []
        for a, b in zip(dims[:-1], dims[1:], strict=True):
            layers += [torch.nn.Linear(a, b), activation()]
        return torch.nn.Sequential(*layers, torch.nn.Linear(dims[-1], out))

    actor, critic, x = mlp(n_act), mlp(1), torch.randn(batch, n_obs)
    opt = torch.optim.Adam([*actor.parameters(), *critic.parameters()], 1e-3)

    def step() -> None:
        loss = actor(x).pow(2).mean() + critic(x).pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    for _ in range(5):
        step()
    t = time.perf_counter()
    for _ in range(iters):
        step()
    return (time.perf_counter() - t) / iters * 1e3


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="race_circle")
    p.add_argument("--device", default="cpu")
    p.add_argument("--top", type=int, default=20)
    args = p.parse_args()
    cfg = load_task_config(args.task, device=args.device)
    with tempfile.TemporaryDirectory() as tmp:
        tr = Trainer(cfg, args.device, Path(tmp), quiet=True)
        for _ in range(2):
            tr.collect()
            tr.update()
        tr.collect()
        prof = cProfile.Profile()
        prof.enable()
        _, seconds = tr.update()
        prof.disable()
        n_obs = tr.env.num_obs
    print(f"{args.task}: one PPO update {seconds:.3f} s")
    pstats.Stats(prof).sort_stats("tottime").print_stats(args.top)
    batch = cfg.num_envs * cfg.runner.num_steps_per_env // cfg.ppo.num_mini_batches
    steps = cfg.ppo.num_learning_epochs * cfg.ppo.num_mini_batches
    print(f"bare actor + critic MLPs {cfg.policy.actor_hidden_dims}, minibatch {batch}, x{steps} per update:")
    for act in (torch.nn.ELU, torch.nn.ReLU, torch.nn.SiLU, torch.nn.Tanh):
        ms = mlp_step_ms(n_obs, list(cfg.policy.actor_hidden_dims), 4, batch, act)
        print(f"  {act.__name__:<5} {ms:6.2f} ms per minibatch, {ms * steps / 1e3:.3f} s per update")


if __name__ == "__main__":
    main()
