"""The tasks, one module each (kernels, launches and env class side by side), and `make_env`.

- `quad.py`: what every quadcopter task shares (reward terms, spawn tail, bookkeeping, `QuadEnv`).
- `cartpole.py`, `hover.py`, `race.py`: one task each.
"""

from __future__ import annotations

from typing import Any

from warpquad.config import TaskConfig, load_task_config
from warpquad.env import WarpEnv
from warpquad.tasks.cartpole import CartpoleEnv
from warpquad.tasks.hover import HoverEnv
from warpquad.tasks.race import RaceEnv

ENV_CLASSES: dict[str, type[WarpEnv]] = {"cartpole": CartpoleEnv, "hover": HoverEnv, "race": RaceEnv}


def env_from_config(cfg: TaskConfig, device: str = "cpu") -> WarpEnv:
    """Build the env of a resolved task config."""
    return ENV_CLASSES[cfg.task](cfg, device)


def make_env(task: str, num_envs: int | None = None, device: str = "cpu", **overrides: Any) -> WarpEnv:
    """Create the VecEnv of a task.

    Args:
        task: Task name ("cartpole", "hover", "race_circle", ...) or a path to a task YAML file.
        num_envs: Number of parallel envs; None keeps the YAML's value.
        device: "cpu" or "cuda[:N]" (the YAML's `devices` section for it applies).
        **overrides: Config overrides, dotted keys spelled with "__" (`sim__substeps=2`) or
            top-level keys (`seed=3`).

    Returns:
        The env, an rsl-rl `VecEnv` exposing `step_dt` and `physics_dt` (s).
    """
    kwargs = {k.replace("__", "."): v for k, v in overrides.items()}
    if num_envs is not None:
        kwargs["num_envs"] = num_envs
    cfg = load_task_config(task, device=device, **kwargs)
    return env_from_config(cfg, device)
