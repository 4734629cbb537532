"""The race env: its step and reset kernels, and `RaceEnv` (tracks, curriculum, buffers, launches)."""

import math

import numpy as np
import torch
import warp as wp
from tensordict import TensorDict

from warpquad.buffers import fill
from warpquad.camera import CameraBuffers, CameraInputs, FrameHistory, camera_params, render
from warpquad.curriculum import Curriculum
from warpquad.env import EnvBuffers
from warpquad.errors import ConfigError
from warpquad.gates import TrackTable, track_table
from warpquad.observation import columns
from warpquad.sim import Shard
from warpquad.stats import DISTANCE_METRICS, EPISODE_METRICS, GATE_METRICS
from warpquad.tasks.quad import QuadBuffers, QuadEnv, QuadParams
from warpquad.tasks.race.config import RACE_SLOTS, RaceConfig, RaceTaskConfig, RaceTerm
from warpquad.tasks.race.observation import race_observation
from warpquad.tasks.race.reward import race_reward, record_segment
from warpquad.tasks.race.spawn import race_spawn
from warpquad.tasks.race.types import RaceBuffers, RaceObsColumns, RaceParams
from warpquad.trackgen import generate_track
from warpquad.tracks import Track, load_track

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.kernel
def gate_crossing(
    # Model:
    gates: TrackTable,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    # Race buffers (prev_pos, gate_event and pass_margin in and out):
    rb: RaceBuffers,
):
    """Plane gates, before every physics substep: the segment from `prev_pos` to the current
    position against every gate of the env's track; the event is or-ed into `gate_event` (race_step
    consumes it) and `prev_pos` moves to the current position."""
    worldid = wp.tid()
    record_segment(worldid, gates, rb, wp.vec3(qpos_in[worldid, 0], qpos_in[worldid, 1], qpos_in[worldid, 2]))


def detect_gate_crossings(gates: TrackTable, qpos: wp.array, rb: RaceBuffers) -> None:
    """Launch `gate_crossing` over the worlds of `qpos` (a shard's: `rb` its views too)."""
    wp.launch(gate_crossing, qpos.shape[0], inputs=[gates, qpos, rb])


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


class RaceEnv(QuadEnv):
    """Fly through the gates of a track in order (of one of many tracks, drawn per env and episode);
    16-d observation (state + target gate) and its extensions."""

    cfg: RaceTaskConfig
    step_kernel = race_step
    reset_kernel = race_reset
    terms = RaceTerm
    task_metrics = EPISODE_METRICS + DISTANCE_METRICS + GATE_METRICS

    def __init__(self, cfg: RaceTaskConfig, device: str = "cpu", track: Track | None = None) -> None:
        self.tracks, self.track_levels = ([track], [0]) if track is not None else race_tracks(cfg.race)
        self.track = self.tracks[0]
        """The track of a single-track env (of a multi-track one: its first track)."""
        self.plane_gates = cfg.race.gate_mode == "plane"
        self._track_gates = torch.tensor([len(t.gates) for t in self.tracks], device=device)
        self._track_loop = torch.tensor([t.loop for t in self.tracks], device=device)
        super().__init__(cfg, device)

    def _alloc_task_buffers(self) -> None:
        super()._alloc_task_buffers()
        rc = self.cfg.race
        self._gates = track_table(self.tracks, rc.gate_border, rc.gate_pos_noise)
        self.curriculum = Curriculum(
            self.track_levels,
            self.num_shards,
            rc.curriculum,
            rc.curriculum_interval,
            rc.curriculum_floor,
            rc.track_sampling,
            rc.track_floor,
        )
        self.race_buffers = self._declare(
            RaceBuffers,
            shapes={"gate_offset": (self.max_gates,)},
            per_shard={"track_stats": lambda s: self.curriculum.block(s.index)},
        )
        self.race_params = fill(
            RaceParams,
            rc,
            gates=self._gates,
            sampler=self.curriculum.sampler,
            step_dt=self.step_dt,
            plane_gates=self.plane_gates,
            random_start=rc.start_gate == "random",
            obs=columns(RaceObsColumns, RACE_SLOTS, rc),
            gravity=self.vehicle.gravity,
            view_tilt=math.radians(self.cfg.camera.tilt_deg),
        )
        cc, dr = self.cfg.camera, self.cfg.randomize
        if cc.enabled:
            rows = 1 if self.device.type == "cuda" else None  # a thread per image row on a GPU, per image on the CPU
            self.camera_params = camera_params(
                cc, dr.camera_tilt_deg, dr.camera_pixel_noise, dr.camera_dropout, rows_per_thread=rows
            )
            g = (self.max_gates,)
            self.frame_history = FrameHistory(cc.frames, self.wp_device)
            per_shard = {"frame_slot": lambda s: self.frame_history.slot}
            shapes = {
                "gate_rays": g,
                "gate_origin": g,
                "gate_box": g,
                "gate_lines": g,
                "image": (cc.frames, cc.height, cc.width),
            }
            if self.device.type == "cpu":
                # A shard's thread draws its envs one by one: one depth image per shard, which stays in
                # cache. The whole batch (resets) shares shard 0's: it never runs beside a shard.
                scratch = [wp.zeros((1, cc.height, cc.width), dtype=float) for _ in range(self.num_shards)]
                per_shard["depth"] = lambda s: scratch[s.index]
            else:
                shapes["depth"] = (cc.height, cc.width)
            self.camera = self._declare(CameraBuffers, per_shard=per_shard, shapes=shapes)
        self._actor_columns: torch.Tensor | None = None
        if cc.enabled or rc.critic_only:
            # The actor's vector: these columns of the observation (the critic's).
            cols = columns(RaceObsColumns, RACE_SLOTS, rc)
            index = [getattr(cols, s.name) + k for s in self.cfg.actor_slots() for k in range(s.width)]
            self._actor_columns = torch.tensor(index, device=self.device)

    def _launch_control(self, s: Shard) -> None:
        super()._launch_control(s)
        if self.plane_gates:
            # Before this substep's physics: the previous substep's segment (race_step tests the last).
            detect_gate_crossings(self._gates, s.data.qpos, self.race_buffers.view(s))

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        if self.cfg.camera.enabled:
            self.frame_history.advance()
        return super().step(actions)

    def reset(self) -> tuple[TensorDict, dict]:
        if self.cfg.camera.enabled:
            self.frame_history.advance()
        return super().reset()

    def _launch_post_physics(self, s: Shard) -> None:
        super()._launch_post_physics(s)
        self._render(s)

    def _launch_reset(self, s: Shard) -> None:
        super()._launch_reset(s)
        self._render(s)

    def _render(self, s: Shard) -> None:
        """The camera's frame of the state the step (or reset) kernel left, resets included."""
        if self.cfg.camera.enabled:
            env, rb = self.env_buffers.view(s), self.race_buffers.view(s)
            seen = fill(CameraInputs, env, track=rb.track_index, gate_offset=rb.gate_offset)
            render(self.camera_params, self._gates, seen, self.camera.view(s), self.max_gates)

    def _observations(self) -> TensorDict:
        """With a camera: the actor's groups 'policy' (IMU and last action) and 'camera' (frames,
        newest first), and the critic's full state 'critic'. With race.critic_only: 'policy' without
        those slots, 'critic' the whole observation."""
        if self._actor_columns is None:
            return super()._observations()
        obs = self.view.obs
        groups = {"policy": obs[:, self._actor_columns]}
        if self.cfg.camera.enabled:
            groups["camera"] = self.frame_history.ordered(
                self.view.image, lambda fn: self.sim.each_shard(lambda s: fn(s.lo, s.hi))
            )
        groups["critic"] = obs.clone()
        return TensorDict(groups, batch_size=[self.num_envs], device=self.device)

    def camera_frames(self, env_index: int = 0) -> np.ndarray:
        """The frames env `env_index`'s actor sees now (frames x height x width), newest first."""
        return self.view.image[env_index, self.frame_history.order].cpu().numpy()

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
    def env_loop(self) -> torch.Tensor:
        """Whether each env's current track is a loop (num_envs, bool)."""
        return self._track_loop[self.view.track_index.long()]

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

    def _task_args(self, s: Shard) -> tuple[list, list]:
        buffers = [self.env_buffers.view(s), self.quad_buffers.view(s), self.race_buffers.view(s)]
        return [self.quad_params, self.race_params], buffers
