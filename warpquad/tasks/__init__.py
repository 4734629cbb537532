"""The tasks, each in one place (its schema, kernels, launches and env class), and the registry
that loads a task file with its schema and builds its env.

- `quad.py`: what every quadcopter task shares (schema, reward terms, spawn tail, `QuadEnv`).
- `cartpole.py`, `hover.py`: one task each; `race/`: the race task as a package.
"""

from __future__ import annotations

from typing import Any

from warpquad.config import TaskConfig, load_task_data
from warpquad.config import config_from_dict as _config_from_dict
from warpquad.env import WarpEnv
from warpquad.tasks.cartpole import CartpoleEnv, CartpoleTaskConfig
from warpquad.tasks.hover import HoverEnv, HoverTaskConfig
from warpquad.tasks.race import RaceEnv, RaceTaskConfig

TASK_SCHEMAS: dict[str, type[TaskConfig]] = {
    "cartpole": CartpoleTaskConfig,
    "hover": HoverTaskConfig,
    "race": RaceTaskConfig,
}
"""The schema of each env family (a task file's `task:`)."""
ENV_CLASSES: dict[str, type[WarpEnv]] = {"cartpole": CartpoleEnv, "hover": HoverEnv, "race": RaceEnv}


def config_from_dict(data: dict) -> TaskConfig:
    """The task config of a mapping, built with the schema of its `task` (cartpole, hover, race)."""
    return _config_from_dict(data, TASK_SCHEMAS)


def load_task_config(
    task: str, overrides: list[str] | None = None, device: str | None = None, **kwargs: Any
) -> TaskConfig:
    """Load a task by name (warpquad/cfg/<name>.yaml) or YAML path, then apply overrides.

    Args:
        task: Task name such as "hover", or a path to a task YAML file.
        overrides: `a.b=c` strings, applied after the file.
        device: "cpu" or "cuda[:N]": applies the YAML's `devices.<type>` section first
            (None: the file's base settings).
        **kwargs: Top-level or dotted overrides given as Python values (`num_envs=64`).
    """
    return config_from_dict(load_task_data(task, overrides, device, **kwargs))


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
