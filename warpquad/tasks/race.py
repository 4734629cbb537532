"""Multi-gate racing (the recipe's stage 3): gate reward, target advance, laps, random-start
resets and the gate observation.

Reward: the quadcopter terms of `quad.py` toward the target gate, plus `gate_bonus` on a pass
without a crash. On a pass the target advances (looping), the potential is re-based on the new
target so that the progress term has no jump; `body_rate` weighs |omega| every step (Swift's
penalty, off by default). The observation (written after the reward in
the same kernel) shows the new gate in that step.

Gate rule (`race.gate_mode`):
- 'sphere' (the recipe): a pass is coming within `gate_radius` of the target gate's centre at the
  end of an env step. Nothing else runs.
- 'plane': `gates.py`'s segment test on every physics substep, so a fast drone cannot skip a gate
  between steps. The control launch of each substep first tests the previous substep's segment
  (`prev_pos` -> position; the first substep's is empty, `prev_pos` being where the last step
  left it), and `race_step` tests the last one before it consumes the or-ed `gate_event`: a
  pass of the target gate, or a crash into any gate's frame. At most one pass per env step: the
  next target only becomes one in `race_step` (two passes in one step would need gates closer
  than the 0.4 m a 20 m/s drone flies in 20 ms).

Many tracks (`race.tracks`, `race.generator`): the gate table holds every track, padded to the
longest; each env flies the track of its `track` index, drawn at every reset from the env's RNG
by the curriculum's level weights (`curriculum.py`), and the reward, the gate test, the crash box,
the observation and the spawn all read that track. With one track nothing is drawn, so the runs
of the single-track tasks repeat bit for bit. An open course ends as a success (terminated, not a
crash, not a time-out) when its last gate is passed; its random starts never begin at the last gate.

A test or tool that places the drones by writing `qpos` must write `prev_pos` too (plane mode).
"""

from dataclasses import dataclass

import numpy as np
import torch
import warp as wp

from warpquad.config import ConfigError, RaceConfig, RaceTaskConfig
from warpquad.curriculum import Curriculum, TrackSampler, record_level, sample_track
from warpquad.env import EnvBuffers, state_is_finite
from warpquad.gates import (
    GATE_CRASH,
    GATE_PASS,
    GateTable,
    detect_gate_crossings,
    gate_corner,
    gate_position,
    gate_table,
    segment_gate_event,
    to_body_frame,
)
from warpquad.math import in_box, potential, quat_from_euler_wxyz
from warpquad.randomize import RandomizeParams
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
)
from warpquad.trackgen import generate_track
from warpquad.tracks import Track, load_track

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

RACE_TERMS = (*QUAD_TERMS, Term.GATE)


@wp.struct
class RaceParams:
    """The tracks, how resets pick one, the gate rule, the spawn ranges and the observation flags."""

    gates: GateTable  # every track's gates, loop flag, start pose and crash box
    sampler: TrackSampler
    step_dt: float
    plane_gates: bool  # gate_mode 'plane' (else 'sphere')
    gate_radius: float
    gate_bonus: float
    w_body_rate: float
    random_start: bool
    start_pose_prob: float
    pos_noise: float
    max_tilt: float
    yaw_noise: float
    max_lin_vel: float
    max_ang_vel: float
    obs_relative_gate: bool
    obs_next_next_gate: bool
    obs_gate_orientation: bool
    obs_gate_frame: bool
    obs_body_velocity: bool
    obs_acceleration: bool
    obs_last_action: bool
    gravity: float  # m/s^2, for the accelerometer


@wp.struct
class RaceBuffers:
    """Per-env race buffers (one shard's views)."""

    track: wp.array(dtype=int)  # the track the env flies this episode (drawn at the reset)
    target_gate: wp.array(dtype=int)
    gates_passed: wp.array(dtype=int)  # in the current episode
    lap_start: wp.array(dtype=int)  # episode step at which the current lap began
    episode_gates: wp.array(dtype=int)  # gates of the last finished episode (survives the reset)
    gate_offset: wp.array2d(dtype=wp.vec3)  # num_envs x max gates displacement (read if pos_noise > 0)
    prev_pos: wp.array(dtype=wp.vec3)  # plane gates: position at the last segment test
    prev_vel: wp.array(dtype=wp.vec3)  # obs_acceleration: world velocity at the last observation
    gate_event: wp.array(dtype=int)  # plane gates: GATE_PASS | GATE_CRASH of this env step so far
    level_stats: wp.array(dtype=float)  # the shard's per-level episode and success counters (not per env)


@wp.func
def race_gate(worldid: int, r: RaceParams, rb: RaceBuffers, track: int, gate: int) -> wp.vec3:
    """Env `worldid`'s gate `gate` of `track` (displaced by its offset when gate_pos_noise > 0)."""
    return gate_position(r.gates, rb.gate_offset, worldid, track, gate)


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
    track = rb.track[worldid]
    num_gates = r.gates.num_gates[track]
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
        gate = race_gate(worldid, r, rb, track, target)
        reward = shaping_reward(worldid, p, pos, gate, env, qb)
        if r.w_body_rate != 0.0:
            rates = wp.vec3(env.qvel[worldid, 3], env.qvel[worldid, 4], env.qvel[worldid, 5])
            reward += pay(env, worldid, Term.BODY_RATE, r.w_body_rate * wp.length(rates))
        dist = wp.length(pos - gate)
        crashed = not in_box(pos, r.gates.world_low[track], r.gates.world_high[track])
        through = dist < r.gate_radius
        if r.plane_gates:
            # The last substep's segment, then the substeps' events, consumed here.
            last = segment_gate_event(worldid, r.gates, rb.gate_offset, track, target, rb.prev_pos[worldid], pos)
            event = rb.gate_event[worldid] | last
            rb.gate_event[worldid] = 0
            rb.prev_pos[worldid] = pos
            crashed = crashed or (event & GATE_CRASH) != 0
            through = (event & GATE_PASS) != 0
        if not crashed and through:
            reward += pay(env, worldid, Term.GATE, r.gate_bonus)
            passed += 1
            target += 1
            if target == num_gates:
                target = 0
                finished = not r.gates.loop[track]  # an open course is done: a success
            rb.target_gate[worldid] = target
            # Re-base the potential on the new target: no progress jump at the switch.
            qb.potential[worldid] = potential(pos, race_gate(worldid, r, rb, track, target))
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
        # Success: a full lap without a crash, or an open course flown to its end.
        success = (not crashed) and (finished or passed >= num_gates)
        record_level(rb.level_stats, r.sampler.track_level[track], success)
    return done


@wp.func
def race_spawn(
    worldid: int,
    r: RaceParams,
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
):
    """A fresh race episode. First the env's track (drawn when there are several). Random start
    gate: spawn at gate i (perturbed; an open course never starts at its last gate), facing gate
    i+1, which is the target, or with probability `start_pose_prob` at the track's start pose.
    Fixed start: the track's start pose (perturbed), target gate 0. With gate_pos_noise, every gate
    of the env is displaced anew first (the spawn then uses the displaced gates)."""
    track = int(0)
    if r.sampler.track_level.shape[0] > 1:  # no draw with one track: the single-track runs repeat
        track = sample_track(r.sampler, env.rng, worldid)
    rb.track[worldid] = track
    num_gates = r.gates.num_gates[track]
    loop = r.gates.loop[track]
    state = env.rng[worldid]
    noise = wp.vec3(
        wp.randf(state, -r.pos_noise, r.pos_noise),
        wp.randf(state, -r.pos_noise, r.pos_noise),
        wp.randf(state, -r.pos_noise, r.pos_noise),
    )
    roll = wp.randf(state, -r.max_tilt, r.max_tilt)
    pitch = wp.randf(state, -r.max_tilt, r.max_tilt)
    dyaw = wp.randf(state, -r.yaw_noise, r.yaw_noise)
    a = r.gates.pos_noise
    if a > 0.0:  # no draws at 0: the recipe's runs repeat
        for k in range(num_gates):
            rb.gate_offset[worldid, k] = wp.vec3(wp.randf(state, -a, a), wp.randf(state, -a, a), wp.randf(state, -a, a))
    target = int(0)
    pos = r.gates.start_pos[track] + noise
    quat = r.gates.start_quat[track]
    from_start_pose = not r.random_start
    if r.random_start and r.start_pose_prob > 0.0:  # no extra draw at 0: the recipe's runs repeat
        from_start_pose = wp.randf(state) < r.start_pose_prob
    if not from_start_pose:
        start = wp.randi(state, 0, wp.where(loop, num_gates, num_gates - 1))
        target = (start + 1) % num_gates
        pos = race_gate(worldid, r, rb, track, start) + noise
        heading = race_gate(worldid, r, rb, track, target) - pos
        quat = quat_from_euler_wxyz(roll, pitch, wp.atan2(heading[1], heading[0]) + dyaw)
    rb.target_gate[worldid] = target
    rb.gates_passed[worldid] = 0
    rb.lap_start[worldid] = 0
    if r.plane_gates:  # the first segment starts at the spawn
        rb.prev_pos[worldid] = pos
        rb.gate_event[worldid] = 0
    target_pos = race_gate(worldid, r, rb, track, target)
    spawn_tail(worldid, pos, quat, r.max_lin_vel, r.max_ang_vel, target_pos, state, env, qb)
    if r.obs_acceleration:  # the first reading: at rest in the spawn's motion (specific force -g)
        rb.prev_vel[worldid] = wp.vec3(env.qvel[worldid, 0], env.qvel[worldid, 1], env.qvel[worldid, 2])
    if r.obs_last_action:
        for i in range(4):
            env.action[worldid, i] = 0.0


@wp.func
def write_vec3(obs: wp.array2d(dtype=float), worldid: int, col: int, v: wp.vec3):
    obs[worldid, col] = v[0]
    obs[worldid, col + 1] = v[1]
    obs[worldid, col + 2] = v[2]


@wp.func
def observe_gate_corners(
    worldid: int,
    col: int,
    track: int,
    gate: int,
    pos: wp.vec3,
    quat: wp.vec4,
    r: RaceParams,
    env: EnvBuffers,
    rb: RaceBuffers,
):
    """The four corners of `gate`'s opening relative to the drone at `pos`, in its body frame
    (attitude `quat`, w,x,y,z): 12 observations from column `col`."""
    centre = race_gate(worldid, r, rb, track, gate)
    gq = r.gates.quat[track, gate]
    hs = r.gates.half_size[track, gate]
    write_vec3(env.obs, worldid, col, to_body_frame(quat, gate_corner(centre, gq, hs, 1.0, 1.0) - pos))
    write_vec3(env.obs, worldid, col + 3, to_body_frame(quat, gate_corner(centre, gq, hs, -1.0, 1.0) - pos))
    write_vec3(env.obs, worldid, col + 6, to_body_frame(quat, gate_corner(centre, gq, hs, -1.0, -1.0) - pos))
    write_vec3(env.obs, worldid, col + 9, to_body_frame(quat, gate_corner(centre, gq, hs, 1.0, -1.0) - pos))


@wp.func
def accelerometer_noise(worldid: int, p: RandomizeParams, rng: wp.array(dtype=wp.uint32)) -> wp.vec3:
    if p.noise_acc == 0.0:  # no draws: runs without it repeat
        return wp.vec3(0.0)
    state = rng[worldid]
    n = p.noise_acc * wp.vec3(wp.randn(state), wp.randn(state), wp.randn(state))
    rng[worldid] = state
    return n


@wp.func
def race_observation(
    worldid: int,
    r: RaceParams,
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
):
    """13-d state + target gate position (16-d, the recipe's); optional extensions after it, in
    this order: the gate after the target (obs_next_next_gate), the target's quaternion w,x,y,z
    (obs_gate_orientation), the body-frame corners of the target's opening and, with
    obs_next_next_gate, of the next gate's (obs_gate_frame), the body-frame linear velocity
    (obs_body_velocity), the accelerometer (obs_acceleration), the step's action
    (obs_last_action). obs_relative_gate makes the gate slots gate - position. The gate after an
    open course's last gate is that gate again."""
    state_observation(worldid, env, qb)
    pos = body_position(worldid, env)
    track = rb.track[worldid]
    target = rb.target_gate[worldid]
    after = target + 1
    if after == r.gates.num_gates[track]:
        after = wp.where(r.gates.loop[track], 0, target)
    g = race_gate(worldid, r, rb, track, target)
    offset = wp.vec3(0.0)
    if r.obs_relative_gate:
        offset = pos
    for i in range(3):
        env.obs[worldid, 13 + i] = g[i] - offset[i]
    col = int(16)
    if r.obs_next_next_gate:
        g2 = race_gate(worldid, r, rb, track, after)
        for i in range(3):
            env.obs[worldid, col + i] = g2[i] - offset[i]
        col += 3
    if r.obs_gate_orientation:
        gq = r.gates.quat[track, target]
        for i in range(4):
            env.obs[worldid, col + i] = gq[i]
        col += 4
    if r.obs_gate_frame or r.obs_body_velocity or r.obs_acceleration:
        quat = wp.vec4(env.qpos[worldid, 3], env.qpos[worldid, 4], env.qpos[worldid, 5], env.qpos[worldid, 6])
        vel = wp.vec3(env.qvel[worldid, 0], env.qvel[worldid, 1], env.qvel[worldid, 2])
        if r.obs_gate_frame:
            observe_gate_corners(worldid, col, track, target, pos, quat, r, env, rb)
            col += 12
            if r.obs_next_next_gate:
                observe_gate_corners(worldid, col, track, after, pos, quat, r, env, rb)
                col += 12
        if r.obs_body_velocity:
            write_vec3(env.obs, worldid, col, to_body_frame(quat, vel))
            col += 3
        if r.obs_acceleration:
            force = (vel - rb.prev_vel[worldid]) / r.step_dt + wp.vec3(0.0, 0.0, r.gravity)
            rb.prev_vel[worldid] = vel
            write_vec3(env.obs, worldid, col, to_body_frame(quat, force) + accelerometer_noise(worldid, qb.dr, env.rng))
            col += 3
    if r.obs_last_action:
        for i in range(4):
            env.obs[worldid, col + i] = env.action[worldid, i]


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
    race_observation(worldid, r, env, qb, rb)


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
    race_observation(worldid, r, env, qb, rb)


def race_tracks(rc: RaceConfig) -> tuple[list[Track], list[int]]:
    """The tracks a race flies and the difficulty level of each, level by level: race.track (one
    track), race.tracks (a level each) or race.generator (a level per section, track j of it
    generated with the section's seed + j)."""
    if rc.generator:
        tracks: list[Track] = []
        levels: list[int] = []
        for k, g in enumerate(rc.generator):
            tracks += [generate_track(g, g.seed + j) for j in range(g.num_tracks)]
            levels += [k] * g.num_tracks
        return tracks, levels
    names = rc.tracks or [rc.track]
    return [load_track(name) for name in names], list(range(len(names)))


@dataclass
class RaceView(QuadView):
    """`QuadView` plus the race buffers."""

    track_index: torch.Tensor
    """The track each env flies in its current episode (index into `RaceEnv.tracks`)."""
    target_gate: torch.Tensor
    gates_passed: torch.Tensor
    lap_start: torch.Tensor
    episode_gates: torch.Tensor
    gate_offset: torch.Tensor
    """Per-env gate displacement (num_envs x max gates x 3, m); zero unless race.gate_pos_noise > 0."""
    prev_pos: torch.Tensor
    """Plane gates: the position the next segment test starts from (num_envs x 3); write it with qpos."""
    prev_vel: torch.Tensor
    """World velocity at the last observation (obs_acceleration)."""
    gate_event: torch.Tensor
    """Plane gates: GATE_PASS | GATE_CRASH flags gathered over the current step's substeps."""


class RaceEnv(QuadEnv):
    """Fly through the gates of a track in order (of one of many tracks, drawn per env and episode);
    16-d observation (state + target gate) and its extensions."""

    cfg: RaceTaskConfig
    view: RaceView
    view_cls = RaceView
    step_kernel = race_step
    reset_kernel = race_reset
    metrics = EPISODE_METRICS + DISTANCE_METRICS + GATE_METRICS + reward_metrics(RACE_TERMS)

    def __init__(self, cfg: RaceTaskConfig, device: str = "cpu", track: Track | None = None) -> None:
        self.tracks, self.track_levels = ([track], [0]) if track is not None else race_tracks(cfg.race)
        self.track = self.tracks[0]
        """The track of a single-track env (of a multi-track one: its first track)."""
        self.num_obs = cfg.race.num_obs
        self.plane_gates = cfg.race.gate_mode == "plane"
        self._track_gates = torch.tensor([len(t.gates) for t in self.tracks], device=device)
        if cfg.reward.body_rate != 0.0:
            self.metrics = self.metrics + reward_metrics((Term.BODY_RATE,))
        super().__init__(cfg, device)

    def _alloc_task_buffers(self) -> None:
        super()._alloc_task_buffers()
        n = self.num_envs
        rc = self.cfg.race
        self._gates = gate_table(self.tracks, rc.gate_border, rc.gate_pos_noise)
        self.curriculum = Curriculum(
            self.track_levels, self.num_shards, rc.curriculum, rc.curriculum_interval, rc.curriculum_floor
        )
        self._track = wp.zeros(n, dtype=int)
        self._target_gate = wp.zeros(n, dtype=int)
        self._gates_passed = wp.zeros(n, dtype=int)
        self._lap_start = wp.zeros(n, dtype=int)
        self._episode_gates = wp.zeros(n, dtype=int)
        self._gate_offset = wp.zeros((n, self.max_gates), dtype=wp.vec3)
        self._prev_pos = wp.zeros(n, dtype=wp.vec3)
        self._prev_vel = wp.zeros(n, dtype=wp.vec3)
        self._gate_event = wp.zeros(n, dtype=int)

    def _make_view(self, **task: torch.Tensor) -> RaceView:
        return super()._make_view(
            track_index=wp.to_torch(self._track),
            target_gate=wp.to_torch(self._target_gate),
            gates_passed=wp.to_torch(self._gates_passed),
            lap_start=wp.to_torch(self._lap_start),
            episode_gates=wp.to_torch(self._episode_gates),
            gate_offset=wp.to_torch(self._gate_offset),
            prev_pos=wp.to_torch(self._prev_pos),
            prev_vel=wp.to_torch(self._prev_vel),
            gate_event=wp.to_torch(self._gate_event),
            **task,
        )

    def _launch_control(self, s: Shard) -> None:
        super()._launch_control(s)
        if self.plane_gates:
            # Before this substep's physics: the previous substep's segment (race_step tests the last).
            detect_gate_crossings(
                self._gates,
                s.data.qpos,
                s.view(self._target_gate),
                s.view(self._gate_offset),
                s.view(self._prev_pos),
                s.view(self._gate_event),
                s.view(self._track),
            )

    # -- tracks and curriculum ---------------------------------------------------------------

    @property
    def num_tracks(self) -> int:
        return len(self.tracks)

    @property
    def max_gates(self) -> int:
        """Gates of the longest track (the padded width of the per-env gate arrays)."""
        return max(len(t.gates) for t in self.tracks)

    @property
    def num_gates(self) -> int:
        """Gates of the track (a single-track env; with many tracks see `env_num_gates`)."""
        if self.num_tracks > 1:
            raise ConfigError(
                f"this env flies {self.num_tracks} tracks, whose gate counts differ per env (env_num_gates); "
                "evaluate one track with play.py --track NAME|FILE"
            )
        return len(self.track.gates)

    @property
    def env_num_gates(self) -> torch.Tensor:
        """Gates of each env's current track (num_envs)."""
        return self._track_gates[self.view.track_index.long()]

    @property
    def track_index(self) -> torch.Tensor:
        """The track each env flies in its current episode (a view; index into `tracks`)."""
        return self.view.track_index

    def episode_stats(self, clear: bool = True) -> dict[str, float]:
        """The task's metrics since the last call, plus (with several tracks) each difficulty level's
        success rate and sampling weight (`Curriculum/level_<k>_success`, `_weight`)."""
        out = super().episode_stats(clear)
        levels = self.curriculum.read(clear)  # always read, so that the counters are cleared
        if self.num_tracks > 1:
            out.update(levels)
        return out

    def end_iteration(self) -> None:
        """Called by the trainer after each PPO iteration: the curriculum's window and weights."""
        self.curriculum.end_iteration()

    def state_dict(self) -> dict:
        """The curriculum's state, which the trainer's checkpoints keep for `--resume`."""
        return {"curriculum": self.curriculum.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        if "curriculum" in state:
            self.curriculum.load_state_dict(state["curriculum"])

    # -- state -------------------------------------------------------------------------------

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

    def gate_positions(self, env_index: int = 0) -> np.ndarray:
        """Where env `env_index` has the gates of its track now (its num_gates x 3, m): the track's
        plus its offsets."""
        track = self.tracks[int(self.track_index[env_index])]
        pos = np.array([g.position for g in track.gates])
        return pos + self.view.gate_offset[env_index, : len(pos)].cpu().numpy()

    @property
    def target(self) -> np.ndarray:
        """Env 0's target gate position (for recording)."""
        return self.gate_positions(0)[int(self.target_gate[0])]

    @property
    def world_box(self) -> tuple[np.ndarray, np.ndarray]:
        """The track's crash box (with many tracks, each has its own: this is the box around all)."""
        low = np.min([t.world_low for t in self.tracks], axis=0)
        high = np.max([t.world_high for t in self.tracks], axis=0)
        return low, high

    def race_params(self) -> RaceParams:
        rc = self.cfg.race
        r = RaceParams()
        r.gates = self._gates
        r.sampler = self.curriculum.sampler
        r.step_dt = self.step_dt
        r.plane_gates = self.plane_gates
        r.gate_radius = rc.gate_radius
        r.gate_bonus = self.cfg.reward.gate_bonus
        r.w_body_rate = self.cfg.reward.body_rate
        r.random_start = rc.start_gate == "random"
        r.start_pose_prob = rc.start_pose_prob
        r.pos_noise = rc.spawn_pos_noise
        r.max_tilt = rc.spawn_max_tilt_rad
        r.yaw_noise = rc.spawn_yaw_noise_rad
        r.max_lin_vel = rc.spawn_max_lin_vel
        r.max_ang_vel = rc.spawn_max_ang_vel
        r.obs_relative_gate = rc.obs_relative_gate
        r.obs_next_next_gate = rc.obs_next_next_gate
        r.obs_gate_orientation = rc.obs_gate_orientation
        r.obs_gate_frame = rc.obs_gate_frame
        r.obs_body_velocity = rc.obs_body_velocity
        r.obs_acceleration = rc.obs_acceleration
        r.obs_last_action = rc.obs_last_action
        r.gravity = self.vehicle.gravity
        return r

    def race_buffers(self, s: Shard) -> RaceBuffers:
        b = RaceBuffers()
        b.track = s.view(self._track)
        b.target_gate = s.view(self._target_gate)
        b.gates_passed = s.view(self._gates_passed)
        b.lap_start = s.view(self._lap_start)
        b.episode_gates = s.view(self._episode_gates)
        b.gate_offset = s.view(self._gate_offset)
        b.prev_pos = s.view(self._prev_pos)
        b.prev_vel = s.view(self._prev_vel)
        b.gate_event = s.view(self._gate_event)
        b.level_stats = self.curriculum.block(s.index)
        return b

    def _task_args(self, s: Shard) -> tuple[list, list]:
        params = [self.quad_params(*self.world_box), self.race_params()]
        return params, [self.env_buffers(s), self.quad_buffers(s), self.race_buffers(s)]
