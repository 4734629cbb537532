"""Hover (the recipe's stage 2): fly to a fixed target and stay there; 13-d state observation.

Reward: the quadcopter terms of `quad.py` with the target as the potential's goal. An episode ends
by leaving the world box (a crash, the floor included), a non-finite state or action (a crash,
counted in `nan_resets`) or the time limit. A new episode spawns in a random pose of the spawn box.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import warp as wp

from warpquad.buffers import fill, params_struct
from warpquad.config import TerminationConfig
from warpquad.env import CRASHED, NON_FINITE, TIME_OUT, EnvBuffers, state_is_finite
from warpquad.math import in_box, potential, quat_from_euler_wxyz
from warpquad.schema import require
from warpquad.sim import Shard
from warpquad.tasks.quad import (
    QuadBuffers,
    QuadEnv,
    QuadParams,
    QuadTaskConfig,
    body_position,
    close_quad_step,
    crash_or_alive,
    shaping_reward,
    spawn_tail,
    state_observation,
)

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@dataclass
class HoverTerminationConfig(TerminationConfig):
    """Time-out and the world box of the hover task."""

    world_low: list[float] = field(default_factory=lambda: [-3.0, -3.0, 0.0])
    """Lower corner of the world box; leaving it (or z below it: the floor) is a crash (m)."""
    world_high: list[float] = field(default_factory=lambda: [3.0, 3.0, 3.0])
    """Upper corner of the world box (m)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(len(self.world_low) == 3 and len(self.world_high) == 3, "world_low", "need 3 values")
        ordered = all(lo < hi for lo, hi in zip(self.world_low, self.world_high, strict=True))
        require(ordered, "world_low", "must be below world_high on every axis")


@dataclass
class SpawnConfig:
    """Random initial states of the hover task, drawn per env in the reset kernel."""

    pos_low: list[float] = field(default_factory=lambda: [-1.0, -1.0, 0.5])
    """Lower corner of the spawn box (m)."""
    pos_high: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.5])
    """Upper corner of the spawn box (m)."""
    max_tilt_rad: float = 0.3
    """Roll and pitch drawn uniformly in +-max_tilt_rad."""
    max_yaw_rad: float = 3.14159
    """Yaw drawn uniformly in +-max_yaw_rad."""
    max_lin_vel: float = 0.5
    """Each linear velocity component uniform in +-max_lin_vel (m/s)."""
    max_ang_vel: float = 1.0
    """Each body rate component uniform in +-max_ang_vel (rad/s)."""

    def __post_init__(self) -> None:
        require(len(self.pos_low) == 3 and len(self.pos_high) == 3, "pos_low/pos_high", "need 3 values")
        ordered = all(lo <= hi for lo, hi in zip(self.pos_low, self.pos_high, strict=True))
        require(ordered, "pos_low", "must be <= pos_high")


@dataclass
class HoverConfig:
    """The hover task's target."""

    targets: list[list[float]] = field(default_factory=lambda: [[0.0, 0.0, 1.0], [1.0, -1.0, 1.5], [-1.0, 1.0, 0.5]])
    """Candidate hover targets (m), world frame."""
    target_index: int = 0
    """Which of `targets` this run flies to."""

    def __post_init__(self) -> None:
        require(all(len(t) == 3 for t in self.targets), "targets", "each target needs 3 values")
        require(0 <= self.target_index < len(self.targets), "target_index", f"must be in [0, {len(self.targets)})")

    @property
    def target(self) -> list[float]:
        return self.targets[self.target_index]


@dataclass
class HoverTaskConfig(QuadTaskConfig):
    """Stage 2: fly to a fixed target and stay there. `hover:` names the targets, `reset:` draws the
    initial states, and `termination:` sets the episode length and the world box that is a crash."""

    task: Literal["hover"] = "hover"
    termination: HoverTerminationConfig = field(default_factory=HoverTerminationConfig)
    reset: SpawnConfig = field(default_factory=SpawnConfig)
    hover: HoverConfig = field(default_factory=HoverConfig)


HoverParams = params_struct(
    "HoverParams",
    __name__,
    HoverConfig,
    SpawnConfig,
    HoverTerminationConfig,
    doc="Every number, flag and short vector of `hover:`, `reset:` and `termination:` by name "
    "(the spawn ranges and the world box), plus the target.",
    target=wp.vec3,  # hover.targets[hover.target_index]
)


@wp.func
def hover_reward(
    worldid: int,
    p: QuadParams,
    h: HoverParams,
    env: EnvBuffers,
    qb: QuadBuffers,
) -> bool:
    """Reward, termination and episode bookkeeping of one env; returns whether its episode ended."""
    finite = state_is_finite(worldid, env)
    steps = env.episode_length[worldid] + 1
    reward = float(0.0)
    dist = float(0.0)
    crashed = not finite
    if finite:
        pos = body_position(worldid, env)
        reward = shaping_reward(worldid, p, potential(pos, h.target), env, qb)
        dist = wp.length(pos - h.target)
        crashed = not in_box(pos, h.world_low, h.world_high)
    time_out = (not crashed) and steps >= p.max_episode_steps
    reward += crash_or_alive(worldid, p, crashed, env)
    outcome = wp.where(crashed, CRASHED, 0) | wp.where(time_out, TIME_OUT, 0) | wp.where(finite, 0, NON_FINITE)
    return close_quad_step(worldid, reward, dist, steps, outcome, env, qb)


@wp.func
def hover_spawn(
    worldid: int,
    h: HoverParams,
    env: EnvBuffers,
    qb: QuadBuffers,
):
    """A fresh episode: uniform position in the spawn box, random roll/pitch/yaw and velocities."""
    state = env.rng[worldid]
    pos = wp.vec3(
        wp.randf(state, h.pos_low[0], h.pos_high[0]),
        wp.randf(state, h.pos_low[1], h.pos_high[1]),
        wp.randf(state, h.pos_low[2], h.pos_high[2]),
    )
    roll = wp.randf(state, -h.max_tilt_rad, h.max_tilt_rad)
    pitch = wp.randf(state, -h.max_tilt_rad, h.max_tilt_rad)
    yaw = wp.randf(state, -h.max_yaw_rad, h.max_yaw_rad)
    quat = quat_from_euler_wxyz(roll, pitch, yaw)
    spawn_tail(worldid, pos, quat, h.max_lin_vel, h.max_ang_vel, potential(pos, h.target), state, env, qb)


@wp.kernel
def hover_step(
    # Model:
    p: QuadParams,
    h: HoverParams,
    # Env buffers (in and out; a reset rewrites the state):
    env: EnvBuffers,
    qb: QuadBuffers,
):
    """After the physics substeps, in one launch: reward and termination, the reset of an env
    whose episode ended, and the observation of the (possibly new) state."""
    worldid = wp.tid()
    if hover_reward(worldid, p, h, env, qb):
        hover_spawn(worldid, h, env, qb)
    state_observation(worldid, env, qb)


@wp.kernel
def hover_reset(
    # Model:
    p: QuadParams,
    h: HoverParams,
    # Env buffers (out):
    env: EnvBuffers,
    qb: QuadBuffers,
):
    """A new episode in every env, and its observation (`env.reset()`)."""
    worldid = wp.tid()
    hover_spawn(worldid, h, env, qb)
    state_observation(worldid, env, qb)


class HoverEnv(QuadEnv):
    """Fly to a fixed target and stay there; 13-d state observation."""

    cfg: HoverTaskConfig
    step_kernel = hover_step
    reset_kernel = hover_reset

    def _alloc_task_buffers(self) -> None:
        super()._alloc_task_buffers()
        c = self.cfg
        self.hover_params = fill(HoverParams, c.hover, c.reset, c.termination)

    @property
    def target(self) -> np.ndarray:
        return np.array(self.cfg.hover.target, dtype=np.float64)

    @property
    def world_box(self) -> tuple[np.ndarray, np.ndarray]:
        t = self.cfg.termination
        return np.array(t.world_low), np.array(t.world_high)

    def _task_args(self, s: Shard) -> tuple[list, list]:
        return [self.quad_params, self.hover_params], [self.env_buffers.view(s), self.quad_buffers.view(s)]
