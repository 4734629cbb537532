"""What every quadcopter task shares: the CTBR-controlled vehicle, the recipe's reward terms,
the spawn tail and the episode bookkeeping, as @wp.funcs, and `QuadEnv`, their base env.

Reward terms (recipe): progress = potential(t) - potential(t-1) with potential = -|p - target|,
orientation = w_orientation |q_xyz|, crash on a terminating crash, alive on every other step.
Each term is paid through `pay`, which also sums it per episode for `Episode_Reward/<term>`.
"""

from abc import abstractmethod
from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from warpquad.config import QuadTaskConfig
from warpquad.control import ctbr_control, ctbr_params
from warpquad.env import EnvBuffers, EnvView, WarpEnv, begin_episode, close_step
from warpquad.math import in_box, potential
from warpquad.randomize import (
    Airframe,
    AirframeArrays,
    RandomizeParams,
    hover_speed,
    observe_state,
    push_action,
    randomize_airframe,
    randomize_params,
)
from warpquad.sim import Shard
from warpquad.stats import DISTANCE_METRICS, EPISODE_METRICS, Term, reward_metrics
from warpquad.vehicle import load_vehicle

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

QUAD_TERMS = (Term.PROGRESS, Term.ORIENTATION, Term.CRASH, Term.ALIVE)


@wp.struct
class QuadParams:
    """Reward weights and termination constants shared by the quadcopter tasks."""

    world_low: wp.vec3
    world_high: wp.vec3
    max_episode_steps: int
    w_progress: float
    w_orientation: float
    r_crash: float
    r_alive: float


@wp.struct
class QuadBuffers:
    """Per-env buffers of the quadcopter tasks (one shard's views), and the randomisation that
    every spawn draws them from."""

    potential: wp.array(dtype=float)
    distance_sum: wp.array(dtype=float)
    af: Airframe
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
    pos: wp.vec3,
    target: wp.vec3,
    env: EnvBuffers,
    qb: QuadBuffers,
) -> float:
    """Progress toward `target` (the potential advances) plus the orientation penalty."""
    phi = potential(pos, target)
    progress = phi - qb.potential[worldid]
    qb.potential[worldid] = phi
    q_xyz = wp.vec3(env.qpos[worldid, 4], env.qpos[worldid, 5], env.qpos[worldid, 6])
    return pay(env, worldid, Term.PROGRESS, p.w_progress * progress) + pay(
        env, worldid, Term.ORIENTATION, p.w_orientation * wp.length(q_xyz)
    )


@wp.func
def crash_or_alive(worldid: int, p: QuadParams, crashed: bool, env: EnvBuffers) -> float:
    if crashed:
        return pay(env, worldid, Term.CRASH, p.r_crash)
    return pay(env, worldid, Term.ALIVE, p.r_alive)


@wp.func
def close_quad_step(
    worldid: int,
    reward: float,
    dist: float,
    steps: int,
    terminated: bool,
    time_out: bool,
    crashed: bool,
    non_finite: bool,
    env: EnvBuffers,
    qb: QuadBuffers,
) -> bool:
    """`close_step` with the distance statistics (and the action kept for a delayed controller);
    returns whether the episode ended."""
    push_action(worldid, steps - 1, env.action, qb.dr, qb.af)
    dist_sum = qb.distance_sum[worldid] + dist
    qb.distance_sum[worldid] = dist_sum
    return close_step(
        worldid, reward, steps, terminated, time_out, crashed, non_finite, dist_sum / float(steps), dist, env
    )


@wp.func
def spawn_tail(
    worldid: int,
    pos: wp.vec3,
    quat: wp.vec4,
    max_lin_vel: float,
    max_ang_vel: float,
    target: wp.vec3,
    rng_state: wp.uint32,
    env: EnvBuffers,
    qb: QuadBuffers,
):
    """The end of every quadcopter spawn: the pose, random velocities, the episode's vehicle, the
    RNG state written back, the potential on the new target and zeroed episode counters."""
    state = rng_state
    for i in range(3):
        env.qpos[worldid, i] = pos[i]
        env.qvel[worldid, i] = wp.randf(state, -max_lin_vel, max_lin_vel)
        env.qvel[worldid, 3 + i] = wp.randf(state, -max_ang_vel, max_ang_vel)
    for i in range(4):
        env.qpos[worldid, 3 + i] = quat[i]
    state = randomize_airframe(worldid, qb.dr, qb.af, state)
    env.rng[worldid] = state
    begin_episode(worldid, env)
    qb.potential[worldid] = potential(pos, target)
    qb.distance_sum[worldid] = 0.0


@wp.func
def state_observation(worldid: int, env: EnvBuffers, qb: QuadBuffers):
    """The recipe's 13-d state: position, quaternion w,x,y,z, world linear velocity, body rates
    (with the configured gyro bias and noise)."""
    for i in range(7):
        env.obs[worldid, i] = env.qpos[worldid, i]
    for i in range(6):
        env.obs[worldid, 7 + i] = env.qvel[worldid, i]
    observe_state(worldid, qb.dr, qb.af, env.rng, env.obs)


@wp.func
def world_in_box(pos: wp.vec3, p: QuadParams) -> bool:
    return in_box(pos, p.world_low, p.world_high)


@dataclass
class QuadView(EnvView):
    """`EnvView` plus the quadcopter buffers."""

    potential: torch.Tensor
    """Progress potential of the current target (-distance, m)."""
    motor_commands: torch.Tensor
    """Normalized motor commands of the last substep (num_envs x 4)."""
    motor_speed: torch.Tensor
    """Normalized rotor speeds (motor dynamics; num_envs x 4)."""
    thrust_gain: torch.Tensor
    """Thrust adaptation: each env's estimate of measured / commanded body-z specific force."""
    thrust_scale: torch.Tensor
    """Per-motor thrust scale of each env's episode (num_envs x 4)."""
    tau_scale: torch.Tensor
    kp_scale: torch.Tensor
    drag: torch.Tensor
    com_offset: torch.Tensor
    rate_bias: torch.Tensor
    action_delay: torch.Tensor
    body_mass: torch.Tensor
    """The model's body masses (num_envs x nbody when randomised, else 1 x nbody)."""
    body_inertia: torch.Tensor


class QuadEnv(WarpEnv):
    """A quadcopter flown through the CTBR controller; base of the hover and race tasks."""

    cfg: QuadTaskConfig
    view: QuadView
    view_cls = QuadView
    num_actions = 4
    metrics = EPISODE_METRICS + DISTANCE_METRICS + reward_metrics(QUAD_TERMS)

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
        n = self.num_envs
        self._motor_cmd = wp.zeros((n, 4), dtype=float)
        self._potential = wp.zeros(n, dtype=float)
        self._distance_sum = wp.zeros(n, dtype=float)
        self._airframe = AirframeArrays(
            n, self.cfg.randomize.history, self._episode_length, self.sim.model, self.cfg.randomize.body
        )
        v = self.vehicle
        self._randomize = randomize_params(
            self.cfg.randomize,
            v.body_id,
            v.mass,
            v.inertia,
            float(v.mjm.body_subtreemass[0]),
            hover_speed(v.mass, v.gravity, v.max_thrust),
        )

    def quad_params(self, world_low, world_high) -> QuadParams:
        r = self.cfg.reward
        p = QuadParams()
        p.world_low = wp.vec3(*world_low)
        p.world_high = wp.vec3(*world_high)
        p.max_episode_steps = self.max_episode_length
        p.w_progress = r.progress
        p.w_orientation = r.orientation
        p.r_crash = r.crash
        p.r_alive = r.alive
        return p

    def quad_buffers(self, s: Shard) -> QuadBuffers:
        b = QuadBuffers()
        b.potential = s.view(self._potential)
        b.distance_sum = s.view(self._distance_sum)
        b.af = self._airframe.view(s)
        b.dr = self._randomize
        return b

    def _launch_control(self, s: Shard) -> None:
        ctbr_control(self.ctbr, s.data, s.view(self._action), self._airframe.view(s), s.view(self._motor_cmd))

    def _make_view(self, **task) -> QuadView:
        af = self._airframe
        return super()._make_view(
            potential=wp.to_torch(self._potential),
            motor_commands=wp.to_torch(self._motor_cmd),
            motor_speed=wp.to_torch(af.motor_speed),
            thrust_gain=wp.to_torch(af.thrust_gain),
            thrust_scale=wp.to_torch(af.thrust_scale),
            tau_scale=wp.to_torch(af.tau_scale),
            kp_scale=wp.to_torch(af.kp_scale),
            drag=wp.to_torch(af.drag),
            com_offset=wp.to_torch(af.com_offset),
            rate_bias=wp.to_torch(af.rate_bias),
            action_delay=wp.to_torch(af.action_delay),
            body_mass=wp.to_torch(self.sim.model.body_mass),
            body_inertia=wp.to_torch(self.sim.model.body_inertia),
            **task,
        )

    @property
    def motor_commands(self) -> torch.Tensor:
        """Normalized motor commands of the last substep (num_envs x 4), a view."""
        return self.view.motor_commands

    @property
    @abstractmethod
    def world_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper corners of the box whose exit is a crash (m)."""
