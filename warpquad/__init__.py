"""warpquad: quadcopter RL environments on mujoco-warp, trained with rsl-rl."""

from warpquad.config import ConfigError, TaskConfig, load_task_config
from warpquad.tasks import env_from_config, make_env

__all__ = ["ConfigError", "TaskConfig", "env_from_config", "load_task_config", "make_env"]
