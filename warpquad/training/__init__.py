"""Training runs: the PPO loop (`loop`), rsl-rl glue (`rsl`), checkpoints (`checkpoint`) and
what a run writes and prints (`report`). The names below are the package's public API."""

from warpquad.training.checkpoint import (
    CONFIG_FILE,
    CheckpointError,
    checkpoint_config,
    latest_checkpoint,
    load_checkpoint,
    load_weights,
    run_config,
    save_atomic,
)
from warpquad.training.loop import Trainer, goal_reached, goal_window
from warpquad.training.report import describe_device, new_run_dir, plot_curves
from warpquad.training.rsl import make_runner, rsl_rl_train_cfg

__all__ = [
    "CONFIG_FILE",
    "CheckpointError",
    "Trainer",
    "checkpoint_config",
    "describe_device",
    "goal_reached",
    "goal_window",
    "latest_checkpoint",
    "load_checkpoint",
    "load_weights",
    "make_runner",
    "new_run_dir",
    "plot_curves",
    "rsl_rl_train_cfg",
    "run_config",
    "save_atomic",
]
