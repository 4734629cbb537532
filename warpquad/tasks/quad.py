"""What every quadcopter task shares: its schema (vehicle, controller, reward weights,
randomisation), the recipe's reward terms, the spawn tail, the 13-d state observation and the
episode bookkeeping, as @wp.funcs, and `QuadEnv`, their base env.

Reward terms (recipe): progress = potential(t) - potential(t-1) with potential = -|p - target|,
orientation = w_orientation |q_xyz|, crash on a terminating crash, alive on every other step; and
tilt = w_tilt |q_xy| = w_tilt sin(tilt / 2), the attitude's angle from level, blind to yaw (off in
the recipe).
A term is a field of the task's reward section: the field is its weight, `stats.reward_terms`
numbers the section's fields (`QuadTerm` here, `RaceTerm` for race), the kernels read the weight
as `QuadParams.reward[term]`, and `pay` sums the term per episode for `Episode_Reward/<term>`,
which every term of the section is logged as.
"""

from __future__ import annotations

from abc import abstractmethod
from dataclasses import dataclass, field

import numpy as np
import torch
import warp as wp

from warpquad.buffers import fill
from warpquad.config import TaskConfig
from warpquad.control import ControllerConfig, ctbr_control, ctbr_params
from warpquad.env import EnvBuffers, WarpEnv, begin_episode, close_step
from warpquad.observation import WXYZ, XYZ, Slot
from warpquad.randomize import (
    Airframe,
    ControllerState,
    RandomizeConfig,
    RandomizeParams,
    add_state_noise,
    push_action,
    randomize_airframe,
    randomize_params,
)
from warpquad.sim import Shard
from warpquad.stats import DISTANCE_METRICS, EPISODE_METRICS, Metric, reward_terms
from warpquad.vehicle import load_vehicle

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@dataclass
class RewardConfig:
    """Per-step reward terms of the quadcopter tasks (the recipe's hover reward by default); each
    field is the weight of the term of its name (`QuadTerm`)."""

    progress: float = 1.0
    """Weight of potential(t) - potential(t-1), potential = -distance to the target (m)."""
    orientation: float = -0.2
    """Weight of |q_xyz|, the norm of the attitude quaternion's vector part."""
    crash: float = -5.0
    """Reward on a terminating crash."""
    alive: float = 0.1
    """Reward on every non-terminal step."""
    tilt: float = 0.0
    """Weight of |q_xy| = sin(tilt / 2), the tilt of the body z axis from world z: unlike
    `orientation`, blind to yaw (a heading means nothing on tracks of random heading). Off in the
    recipe; use a negative weight."""


QuadTerm = reward_terms("QuadTerm", RewardConfig)
"""PROGRESS, ORIENTATION, CRASH, ALIVE, TILT: the terms the shared functions below pay."""


QUAD_STATE_SLOTS = (
    Slot("pos", XYZ, "position (m), world frame (z up)"),
    Slot("quat", WXYZ, "attitude quaternion w, x, y, z (body to world)"),
    Slot("vel", XYZ, "linear velocity (m/s), world frame"),
    Slot("rate", XYZ, "body rates roll, pitch, yaw (rad/s), body frame (x forward, y left, z up)"),
)
"""The recipe's 13-d state (free-joint qpos and qvel), the first columns of every quadcopter
task's observation (`state_observation`)."""


@dataclass
class QuadTaskConfig(TaskConfig):
    """What the quadcopter tasks share: the vehicle, its rate controller and the reward terms."""

    vehicle: str = "cf2"
    """Vehicle name: warpquad/assets/<vehicle>.xml and <vehicle>.yaml."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    randomize: RandomizeConfig = field(default_factory=RandomizeConfig)

    def observation(self) -> list[Slot]:
        return list(QUAD_STATE_SLOTS)


@wp.struct
class QuadParams:
    """What the quadcopter task kernels share: the reward weights and the time limit."""

    reward: wp.array(dtype=float)  # weight of each of the task's reward terms (its reward section, by term)
    max_episode_steps: int


@wp.struct
class QuadBuffers:
    """Per-env buffers of the quadcopter tasks (one shard's views), the vehicle and controller
    state, and the randomisation that every spawn draws them from."""

    potential: wp.array(dtype=float)
    distance_sum: wp.array(dtype=float)
    af: Airframe
    cs: ControllerState
    dr: RandomizeParams


@wp.func
def pay(env: EnvBuffers, worldid: int, term: int, value: float) -> float:
    """A reward term's value, added to its per-episode sum."""
    env.term_sum[worldid, term] = env.term_sum[worldid, term] + value
    return value


@wp.func
def body_position(worldid: int, env: EnvBuffers) -> wp.vec3:
    return wp.vec3(env.qpos[worldid, 0], env.qpos[worldid, 1], env.qpos[worldid, 2])


@wp.func
def shaping_reward(
    worldid: int,
    p: QuadParams,
    phi: float,
    env: EnvBuffers,
    qb: QuadBuffers,
) -> float:
    """Progress, the advance of the potential to `phi` (e.g. `potential(pos, target)`), plus the
    orientation and tilt penalties."""
    progress = phi - qb.potential[worldid]
    qb.potential[worldid] = phi
    qx, qy, qz = env.qpos[worldid, 4], env.qpos[worldid, 5], env.qpos[worldid, 6]
    # |q_xy| is yaw-free: for q = yaw * tilt about a horizontal axis, q_x^2 + q_y^2 = sin^2(tilt / 2).
    return (
        pay(env, worldid, QuadTerm.PROGRESS, p.reward[QuadTerm.PROGRESS] * progress)
        + pay(env, worldid, QuadTerm.ORIENTATION, p.reward[QuadTerm.ORIENTATION] * wp.length(wp.vec3(qx, qy, qz)))
        + pay(env, worldid, QuadTerm.TILT, p.reward[QuadTerm.TILT] * wp.sqrt(qx * qx + qy * qy))
    )


@wp.func
def crash_or_alive(worldid: int, p: QuadParams, crashed: bool, env: EnvBuffers) -> float:
    if crashed:
        return pay(env, worldid, QuadTerm.CRASH, p.reward[QuadTerm.CRASH])
    return pay(env, worldid, QuadTerm.ALIVE, p.reward[QuadTerm.ALIVE])


@wp.func
def close_quad_step(
    worldid: int,
    reward: float,
    dist: float,
    steps: int,
    outcome: int,
    env: EnvBuffers,
    qb: QuadBuffers,
) -> bool:
    """`close_step` with the distance statistics (and the action kept for a delayed controller);
    returns whether the episode ended."""
    push_action(worldid, steps - 1, env.action, qb.dr, qb.cs)
    dist_sum = qb.distance_sum[worldid] + dist
    qb.distance_sum[worldid] = dist_sum
    return close_step(worldid, reward, steps, outcome, dist_sum / float(steps), dist, env)


@wp.func
def spawn_tail(
    worldid: int,
    pos: wp.vec3,
    quat: wp.vec4,
    max_lin_vel: float,
    max_ang_vel: float,
    phi: float,
    rng_state: wp.uint32,
    env: EnvBuffers,
    qb: QuadBuffers,
):
    """The end of every quadcopter spawn: the pose, random velocities, the episode's vehicle, the
    RNG state written back, the potential `phi` of the spawn on its target and zeroed episode counters."""
    state = rng_state
    for i in range(3):
        env.qpos[worldid, i] = pos[i]
        env.qvel[worldid, i] = wp.randf(state, -max_lin_vel, max_lin_vel)
        env.qvel[worldid, 3 + i] = wp.randf(state, -max_ang_vel, max_ang_vel)
    for i in range(4):
        env.qpos[worldid, 3 + i] = quat[i]
    state = randomize_airframe(worldid, qb.dr, qb.af, qb.cs, state)
    env.rng[worldid] = state
    begin_episode(worldid, env)
    qb.potential[worldid] = phi
    qb.distance_sum[worldid] = 0.0


@wp.func
def state_observation(worldid: int, env: EnvBuffers, qb: QuadBuffers):
    """Write the recipe's 13-d state (QUAD_STATE_SLOTS): position, quaternion w,x,y,z, world
    linear velocity, body rates, with the configured gyro bias and noise."""
    for i in range(7):
        env.obs[worldid, i] = env.qpos[worldid, i]
    for i in range(6):
        env.obs[worldid, 7 + i] = env.qvel[worldid, i]
    add_state_noise(worldid, qb.dr, qb.af, env.rng, env.obs)


class QuadEnv(WarpEnv):
    """A quadcopter flown through the CTBR controller; base of the hover and race tasks."""

    cfg: QuadTaskConfig
    num_actions = 4
    terms = QuadTerm
    task_metrics: tuple[Metric, ...] = EPISODE_METRICS + DISTANCE_METRICS

    def __init__(self, cfg: QuadTaskConfig, device: str = "cpu") -> None:
        self.vehicle = load_vehicle(cfg.vehicle)
        rc = cfg.randomize
        self.ctbr = ctbr_params(
            self.vehicle, cfg.controller, cfg.sim.physics_dt, randomized=rc.airframe, delayed=rc.history > 0
        )
        super().__init__(cfg, device)

    def _per_world_model_fields(self) -> tuple[str, ...]:
        return ("body_mass", "body_subtreemass", "body_inertia") if self.cfg.randomize.body else ()

    def _mjcf(self):
        return self.vehicle.mjm

    def _alloc_task_buffers(self) -> None:
        rc = self.cfg.randomize
        model = self.sim.model

        def model_rows(name: str):  # a shard's rows when they are per world, else the one row
            return lambda s: getattr(s.model if rc.body else model, name)

        self.airframe = self._declare(
            Airframe,
            ones=("thrust_scale", "tau_scale", "kp_scale"),
            per_shard={f: model_rows(f) for f in ("body_mass", "body_subtreemass", "body_inertia")},
        )
        self.controller = self._declare(
            ControllerState,
            shapes={"motor_commands": (4,), "action_history": (max(rc.history, 1), 4)},
            ones=("thrust_gain",),
            given={"episode_length": self.env_buffers.arrays["episode_length"]},
        )
        self.randomize = randomize_params(rc, self.vehicle)
        self.quad_buffers = self._declare(
            QuadBuffers,
            per_shard={"af": self.airframe.view, "cs": self.controller.view, "dr": lambda s: self.randomize},
        )
        weights = [getattr(self.cfg.reward, t.name.lower()) for t in self.terms]
        self.quad_params = fill(
            QuadParams, reward=wp.array(weights, dtype=float), max_episode_steps=self.max_episode_length
        )

    def _extra_views(self) -> dict[str, torch.Tensor]:
        model = self.sim.model  # num_envs x nbody when randomised, else 1 x nbody
        return {"body_mass": wp.to_torch(model.body_mass), "body_inertia": wp.to_torch(model.body_inertia)}

    def _launch_control(self, s: Shard) -> None:
        action = s.view(self.env_buffers.arrays["action"])
        ctbr_control(self.ctbr, s.data, action, self.airframe.view(s), self.controller.view(s))

    @property
    def motor_commands(self) -> torch.Tensor:
        """Normalized motor commands of the last substep (num_envs x 4), a view."""
        return self.view.motor_commands

    @property
    @abstractmethod
    def world_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the box whose exit is a crash (m)."""
