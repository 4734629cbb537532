"""Digests of every task's observations, rewards and dones over seeded random actions.

A refactor that must not change what the env computes is checked by running this before and
after it and comparing the lines: each is the SHA-256 of the float32 bytes of `obs`, `reward`,
`done` and `time_outs` over every step (resets included), per task.

    python bench/step_digest.py                       # every shipped task, 64 envs, 450 steps
    python bench/step_digest.py --tasks hover race_circle --steps 1000 > after.txt
    PYTHONPATH=/tmp/old python bench/step_digest.py > before.txt   # a checkout of the old commit
"""

from __future__ import annotations

import argparse
import hashlib

import torch

import warpquad
from warpquad.config import available_tasks

# Options no shipped task turns on, so that the digests cover them too.
VARIANTS: dict[str, tuple[str, dict]] = {
    "race_circle+obs": (
        "race_circle",
        {
            "race.gate_pos_noise": 0.2,
            "race.obs_relative_gate": True,
            "race.obs_gate_orientation": True,
            "race.obs_acceleration": True,
            "race.obs_last_action": True,
            "reward.body_rate": -0.01,
            "randomize.obs_noise.acceleration": 0.1,
        },
    ),
    "race_plane+tracks": (
        "race_splits_plane",
        {"race.track": None, "race.tracks": ["circle", "split_s"], "race.curriculum": "progress"},
    ),
    "race_circle+fixed": ("race_circle", {"race.start_gate": "fixed", "randomize.action_delay": [1, 2]}),
}


def digest(
    task: str, num_envs: int, steps: int, seed: int, overrides: dict | None = None, skip_log: tuple[str, ...] = ()
) -> dict[str, str]:
    """Per-stream SHA-256 of `steps` env steps of `task` under random actions: uniform in [-1, 1]
    for the first half of the envs (crashes and resets), in [-0.1, 0.1] for the rest (near hover
    and balance, so that episodes also end by time-out)."""
    kwargs = {k.replace(".", "__"): v for k, v in (overrides or {}).items()}
    env = warpquad.make_env(task, num_envs=num_envs, device="cpu", seed=seed, **kwargs)
    gen = torch.Generator().manual_seed(seed)
    hashes = {k: hashlib.sha256() for k in ("obs", "reward", "done", "time_out", "log")}
    scale = torch.ones(num_envs, 1)
    scale[num_envs // 2 :] = 0.1
    obs, _ = env.reset()
    hashes["obs"].update(obs["policy"].numpy().tobytes())
    for _ in range(steps):
        actions = scale * (2.0 * torch.rand(num_envs, env.num_actions, generator=gen) - 1.0)
        obs, reward, done, extras = env.step(actions)
        hashes["obs"].update(obs["policy"].numpy().tobytes())
        hashes["reward"].update(reward.numpy().tobytes())
        hashes["done"].update(done.numpy().tobytes())
        hashes["time_out"].update(extras["time_outs"].numpy().tobytes())
        for key in sorted(set(extras["log"]) - set(skip_log)):
            hashes["log"].update(key.encode() + torch.as_tensor(extras["log"][key]).numpy().tobytes())
    return {k: h.hexdigest()[:16] for k, h in hashes.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="*", help="task or variant names (default: every shipped task and variant)")
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=450)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument("--skip-log", nargs="*", default=[], help="log keys left out of the log digest (renamed ones)")
    args = parser.parse_args()
    for name in args.tasks or [*available_tasks(), *VARIANTS]:
        task, overrides = VARIANTS.get(name, (name, {}))
        d = digest(task, args.num_envs, args.steps, args.seed, overrides, tuple(args.skip_log))
        print(name, " ".join(f"{k}={v}" for k, v in d.items()), flush=True)


if __name__ == "__main__":
    main()
