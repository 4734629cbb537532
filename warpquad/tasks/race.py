"""Multi-gate racing (the recipe's stage 3): gate reward, target advance, laps, random-start
resets and the gate observation.

Reward: the quadcopter terms of `quad.py` toward the target gate, plus `gate_bonus` when the drone
comes within `gate_radius` of the target gate without crashing. On a pass the target advances
(looping), the potential is re-based on the new target so that the progress term has no jump, and
the observation (written after the reward in the same kernel) shows the new gate in that step.
"""

from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from warpquad.config import RaceTaskConfig
from warpquad.env import EnvBuffers, state_is_finite
from warpquad.math import potential, quat_from_euler_wxyz
from warpquad.sim import Shard
from warpquad.stats import DISTANCE_METRICS, EPISODE_METRICS, GATE_METRICS, Stat, Term, record_lap, reward_metrics
from warpquad.tasks.quad import (
    QUAD_TERMS,
    QuadBuffers,
    QuadEnv,
    QuadParams,
    QuadView,
    body_position,
    close_quad_step,
    crash_or_alive,
    pay,
    shaping_reward,
    spawn_tail,
    state_observation,
    world_in_box,
)
from warpquad.tracks import Track, load_track

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

RACE_TERMS = (*QUAD_TERMS, Term.GATE)


@wp.struct
class RaceParams:
    """The track, the gate rule, the spawn ranges and the observation flags."""

    gate_pos: wp.array(dtype=wp.vec3)
    gate_quat: wp.array(dtype=wp.vec4)  # w,x,y,z
    loop: bool
    step_dt: float
    gate_radius: float
    gate_bonus: float
    random_start: bool
    start_pose_prob: float
    start_pos: wp.vec3
    start_quat: wp.vec4  # w,x,y,z
    pos_noise: float
    max_tilt: float
    yaw_noise: float
    max_lin_vel: float
    max_ang_vel: float
    obs_relative_gate: bool
    obs_next_next_gate: bool
    obs_gate_orientation: bool


@wp.struct
class RaceBuffers:
    """Per-env race buffers (one shard's views)."""

    target_gate: wp.array(dtype=int)
    gates_passed: wp.array(dtype=int)  # in the current episode
    lap_start: wp.array(dtype=int)  # episode step at which the current lap began
    episode_gates: wp.array(dtype=int)  # gates of the last finished episode (survives the reset)


@wp.func
def race_reward(
    worldid: int,
    p: QuadParams,
    r: RaceParams,
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
) -> bool:
    """Reward, gate passing, termination and episode bookkeeping of one env; returns whether it ended."""
    num_gates = r.gate_pos.shape[0]
    finite = state_is_finite(worldid, env)
    steps = env.episode_length[worldid] + 1
    passed = rb.gates_passed[worldid]

    reward = float(0.0)
    dist = float(0.0)
    crashed = not finite
    finished = False
    if finite:
        pos = body_position(worldid, env)
        target = rb.target_gate[worldid]
        reward = shaping_reward(worldid, p, pos, r.gate_pos[target], env, qb)
        dist = wp.length(pos - r.gate_pos[target])
        crashed = not world_in_box(pos, p)
        if not crashed and dist < r.gate_radius:
            reward += pay(env, worldid, Term.GATE, r.gate_bonus)
            passed += 1
            target += 1
            if target == num_gates:
                target = 0
                finished = not r.loop
            rb.target_gate[worldid] = target
            # Re-base the potential on the new target: no progress jump at the switch.
            qb.potential[worldid] = potential(pos, r.gate_pos[target])
            if passed % num_gates == 0:
                record_lap(env.stats, float(steps - rb.lap_start[worldid]) * r.step_dt)
                rb.lap_start[worldid] = steps
    rb.gates_passed[worldid] = passed

    time_out = (not crashed) and (not finished) and steps >= p.max_episode_steps
    reward += crash_or_alive(worldid, p, crashed, env)
    done = close_quad_step(worldid, reward, dist, steps, crashed or finished, time_out, crashed, not finite, env, qb)
    if done:
        rb.episode_gates[worldid] = passed
        wp.atomic_add(env.stats, Stat.GATES, float(passed))
        wp.atomic_add(env.stats, Stat.LAPS, float(passed // num_gates))
    return done


@wp.func
def race_spawn(
    worldid: int,
    r: RaceParams,
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
):
    """A fresh race episode. Random start gate: spawn at gate i (perturbed), facing gate i+1, which
    is the target, or with probability `start_pose_prob` at the start pose. Fixed start: the
    track's start pose (perturbed), target gate 0."""
    num_gates = r.gate_pos.shape[0]
    state = env.rng[worldid]
    noise = wp.vec3(
        wp.randf(state, -r.pos_noise, r.pos_noise),
        wp.randf(state, -r.pos_noise, r.pos_noise),
        wp.randf(state, -r.pos_noise, r.pos_noise),
    )
    roll = wp.randf(state, -r.max_tilt, r.max_tilt)
    pitch = wp.randf(state, -r.max_tilt, r.max_tilt)
    dyaw = wp.randf(state, -r.yaw_noise, r.yaw_noise)
    target = int(0)
    pos = r.start_pos + noise
    quat = r.start_quat
    from_start_pose = not r.random_start
    if r.random_start and r.start_pose_prob > 0.0:  # no extra draw at 0: the recipe's runs repeat
        from_start_pose = wp.randf(state) < r.start_pose_prob
    if not from_start_pose:
        start = wp.randi(state, 0, num_gates)
        target = (start + 1) % num_gates
        pos = r.gate_pos[start] + noise
        heading = r.gate_pos[target] - pos
        quat = quat_from_euler_wxyz(roll, pitch, wp.atan2(heading[1], heading[0]) + dyaw)
    rb.target_gate[worldid] = target
    rb.gates_passed[worldid] = 0
    rb.lap_start[worldid] = 0
    spawn_tail(worldid, pos, quat, r.max_lin_vel, r.max_ang_vel, r.gate_pos[target], state, env, qb)


@wp.func
def race_observation(
    worldid: int,
    r: RaceParams,
    env: EnvBuffers,
    rb: RaceBuffers,
):
    """13-d state + target gate position (16-d, the recipe's); optional extensions after it:
    gate relative to the drone instead of absolute, the gate after the target, the target's
    orientation quaternion (w,x,y,z)."""
    state_observation(worldid, env)
    pos = body_position(worldid, env)
    target = rb.target_gate[worldid]
    g = r.gate_pos[target]
    offset = wp.vec3(0.0)
    if r.obs_relative_gate:
        offset = pos
    for i in range(3):
        env.obs[worldid, 13 + i] = g[i] - offset[i]
    col = int(16)
    if r.obs_next_next_gate:
        g2 = r.gate_pos[(target + 1) % r.gate_pos.shape[0]]
        for i in range(3):
            env.obs[worldid, col + i] = g2[i] - offset[i]
        col += 3
    if r.obs_gate_orientation:
        gq = r.gate_quat[target]
        for i in range(4):
            env.obs[worldid, col + i] = gq[i]


@wp.kernel
def race_step(
    # Model:
    p: QuadParams,
    r: RaceParams,
    # Env buffers (in and out; a reset rewrites the state):
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
):
    """After the physics substeps, in one launch: reward, gates and termination, the reset of an
    env whose episode ended, and the observation of the (possibly new) state and target."""
    worldid = wp.tid()
    if race_reward(worldid, p, r, env, qb, rb):
        race_spawn(worldid, r, env, qb, rb)
    race_observation(worldid, r, env, rb)


@wp.kernel
def race_reset(
    # Model:
    p: QuadParams,
    r: RaceParams,
    # Env buffers (out):
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
):
    """A new episode in every env, and its observation (`env.reset()`)."""
    worldid = wp.tid()
    race_spawn(worldid, r, env, qb, rb)
    race_observation(worldid, r, env, rb)


@dataclass
class RaceView(QuadView):
    """`QuadView` plus the race buffers."""

    target_gate: torch.Tensor
    gates_passed: torch.Tensor
    lap_start: torch.Tensor
    episode_gates: torch.Tensor


class RaceEnv(QuadEnv):
    """Fly through the gates of a track in order; 16-d observation (state + target gate)."""

    cfg: RaceTaskConfig
    view: RaceView
    view_cls = RaceView
    step_kernel = race_step
    reset_kernel = race_reset
    metrics = EPISODE_METRICS + DISTANCE_METRICS + GATE_METRICS + reward_metrics(RACE_TERMS)

    def __init__(self, cfg: RaceTaskConfig, device: str = "cpu", track: Track | None = None) -> None:
        self.track = track if track is not None else load_track(cfg.race.track)
        self.num_obs = cfg.race.num_obs
        super().__init__(cfg, device)

    def _alloc_task_buffers(self) -> None:
        super()._alloc_task_buffers()
        n = self.num_envs
        self._gate_pos = wp.array([g.position for g in self.track.gates], dtype=wp.vec3)
        self._gate_quat = wp.array([g.quat for g in self.track.gates], dtype=wp.vec4)
        self._target_gate = wp.zeros(n, dtype=int)
        self._gates_passed = wp.zeros(n, dtype=int)
        self._lap_start = wp.zeros(n, dtype=int)
        self._episode_gates = wp.zeros(n, dtype=int)

    def _make_view(self, **task: torch.Tensor) -> RaceView:
        return super()._make_view(
            target_gate=wp.to_torch(self._target_gate),
            gates_passed=wp.to_torch(self._gates_passed),
            lap_start=wp.to_torch(self._lap_start),
            episode_gates=wp.to_torch(self._episode_gates),
            **task,
        )

    @property
    def num_gates(self) -> int:
        return len(self.track.gates)

    @property
    def target_gate(self) -> torch.Tensor:
        """Index of each env's target gate (a view)."""
        return self.view.target_gate

    @property
    def gates_passed(self) -> torch.Tensor:
        """Gates passed in each env's current episode (a view)."""
        return self.view.gates_passed

    @property
    def episode_gates(self) -> torch.Tensor:
        """Gates passed in each env's last finished episode (a view; written when it ends)."""
        return self.view.episode_gates

    @property
    def target(self) -> np.ndarray:
        """Env 0's target gate position (for recording)."""
        return np.array(self.track.gates[int(self.target_gate[0])].position)

    @property
    def world_box(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.track.world_low), np.array(self.track.world_high)

    def race_params(self) -> RaceParams:
        rc = self.cfg.race
        r = RaceParams()
        r.gate_pos = self._gate_pos
        r.gate_quat = self._gate_quat
        r.loop = self.track.loop
        r.step_dt = self.step_dt
        r.gate_radius = rc.gate_radius
        r.gate_bonus = self.cfg.reward.gate_bonus
        r.random_start = rc.start_gate == "random"
        r.start_pose_prob = rc.start_pose_prob
        r.start_pos = wp.vec3(*self.track.start_position)
        r.start_quat = wp.vec4(*self.track.start_quat)
        r.pos_noise = rc.spawn_pos_noise
        r.max_tilt = rc.spawn_max_tilt_rad
        r.yaw_noise = rc.spawn_yaw_noise_rad
        r.max_lin_vel = rc.spawn_max_lin_vel
        r.max_ang_vel = rc.spawn_max_ang_vel
        r.obs_relative_gate = rc.obs_relative_gate
        r.obs_next_next_gate = rc.obs_next_next_gate
        r.obs_gate_orientation = rc.obs_gate_orientation
        return r

    def race_buffers(self, s: Shard) -> RaceBuffers:
        b = RaceBuffers()
        b.target_gate = s.view(self._target_gate)
        b.gates_passed = s.view(self._gates_passed)
        b.lap_start = s.view(self._lap_start)
        b.episode_gates = s.view(self._episode_gates)
        return b

    def _task_args(self, s: Shard) -> tuple[list, list]:
        params = [self.quad_params(*self.world_box), self.race_params()]
        return params, [self.env_buffers(s), self.quad_buffers(s), self.race_buffers(s)]
