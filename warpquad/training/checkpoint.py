"""Checkpoints and run directories: atomic saves, one-line load errors, the saved config."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch
from rsl_rl.algorithms import Distillation

from warpquad.config import TaskConfig
from warpquad.errors import CheckpointError
from warpquad.schema import load_yaml

if TYPE_CHECKING:
    from warpquad.env import WarpEnv

CONFIG_FILE = "config.yaml"


def save_atomic(obj: Any, path: Path) -> None:
    """torch.save to a temporary file, then rename: a crash never leaves a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint, raising CheckpointError with a one-line reason."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises many types for truncated or foreign files
        raise CheckpointError(
            f"could not read checkpoint {path}: {type(e).__name__}: {str(e).splitlines()[0]}"
        ) from None
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt:
        raise CheckpointError(f"{path} is not a warpquad checkpoint (no actor_state_dict)")
    return ckpt


def load_weights(alg: Any, ckpt: dict, path: Path, env: WarpEnv, task: str, optimizer: bool) -> None:
    """Load a checkpoint's actor and critic (and optimizer) into PPO, or its actor as the student
    (and its teacher, if it has one) into Distillation; a shape mismatch is one line."""
    try:
        if isinstance(alg, Distillation):  # our checkpoints name the student 'actor'
            student = {"student_state_dict": ckpt["actor_state_dict"], **ckpt}
            parts = {"student": True, "teacher": "teacher_state_dict" in ckpt, "optimizer": optimizer}
            alg.load(student, parts, strict=True)
        else:
            critic = "critic_state_dict" in ckpt  # a distilled student may come without one
            alg.load(ckpt, {"actor": True, "critic": critic, "optimizer": optimizer}, strict=True)
    except RuntimeError as e:
        raise CheckpointError(
            f"{path} does not fit task '{task}' (obs {env.num_obs}, actions {env.num_actions}): "
            f"{str(e).splitlines()[0]}"
        ) from None


def load_teacher(alg: Any, path: str | Path, env: WarpEnv) -> dict:
    """Load a distillation's teacher (a state policy's actor) and return its checkpoint; a teacher
    that observes something else than this task's critic group is one line."""
    path = Path(path)
    ckpt = load_checkpoint(path)
    try:
        alg.load(ckpt, {"teacher": True}, strict=True)
    except RuntimeError as e:
        width = env.get_observations()["critic"].shape[-1]
        raise CheckpointError(
            f"teacher {path} does not observe this task's critic group ({width} values): {str(e).splitlines()[0]}"
        ) from None
    return ckpt


def latest_checkpoint(run_dir: Path) -> Path:
    """The highest-iteration model_<it>.pt of a run directory."""
    ckpts = sorted(run_dir.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    if not ckpts:
        raise CheckpointError(f"no checkpoint (model_<it>.pt) in {run_dir}")
    return ckpts[-1]


def _config(data: dict) -> TaskConfig:
    # Imported here: the per-task schema dispatch lives in warpquad.config.
    from warpquad.tasks import config_from_dict

    return config_from_dict(data)


def run_config(run_dir: Path) -> TaskConfig:
    """The resolved config saved with a run."""
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        raise CheckpointError(f"{run_dir} has no {CONFIG_FILE}: not a warpquad run directory")
    with open(path) as f:
        return _config(load_yaml(f))


def checkpoint_config(path: Path, ckpt: dict) -> TaskConfig:
    """A checkpoint's resolved config: its run directory's config.yaml, else the copy inside it."""
    if (path.parent / CONFIG_FILE).is_file():
        return run_config(path.parent)
    if "config" in ckpt:
        return _config(ckpt["config"])
    raise CheckpointError(f"{path}: no {CONFIG_FILE} beside it and no config inside")
