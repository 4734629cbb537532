"""The rsl-rl `VecEnv`: simulator + Warp task kernels, one captured graph per env step.

One `step(actions)`:
  actions -> action buffer (shared by torch and Warp)
  -> substeps x (controller kernel: action decoding + rate loop, mujoco-warp step)
  -> one post-physics kernel: reward, termination, time-out and episode statistics, the reset
     of envs whose episode ended, the observation
  -> running means of the episode statistics (one thread)
all replayed as one Warp graph (on the CPU, one graph per world shard, replayed by parallel
threads); the returned tensors are copies, so rsl-rl's rollout storage, which keeps the
previous observation across the next step, is never overwritten.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections.abc import Callable

import numpy as np
import torch
import warp as wp
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from warpquad.config import ASSET_DIR, TaskConfig
from warpquad.kernels import cartpole as cartpole_k
from warpquad.kernels import control, reset
from warpquad.kernels import hover as hover_k
from warpquad.kernels import race as race_k
from warpquad.kernels import stats as stats_k
from warpquad.sim import Shard, Simulator, num_cpu_shards
from warpquad.tracks import Track, load_track
from warpquad.vehicle import load_vehicle


def _vec3(v: list[float] | np.ndarray) -> wp.vec3:
    return wp.vec3(float(v[0]), float(v[1]), float(v[2]))


class WarpEnv(VecEnv):
    """Shared machinery of warpquad envs; subclasses provide the task's kernels.

    Args:
        cfg: The resolved task configuration.
        device: Torch device string ("cpu", "cuda", "cuda:0").
    """

    num_obs: int
    num_actions: int

    def __init__(self, cfg: TaskConfig, device: str = "cpu") -> None:
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.physics_dt = cfg.sim.physics_dt
        self.substeps = cfg.sim.substeps
        self.step_dt = self.physics_dt * self.substeps
        self.max_episode_length = int(round(cfg.termination.episode_length_s / self.step_dt))
        shards = num_cpu_shards(self.num_envs, cfg.sim.cpu_threads, cfg.sim.min_worlds_per_thread)
        self.sim = Simulator(self._mjcf(), self.num_envs, device, self.physics_dt, num_shards=shards)
        self.num_shards = len(self.sim.shards)
        self.device = torch.device(device)
        self.wp_device = self.sim.wp_device
        n = self.num_envs

        with wp.ScopedDevice(self.wp_device):
            self._action = wp.zeros((n, self.num_actions), dtype=float)
            self._obs = wp.zeros((n, self.num_obs), dtype=float)
            self._reward = wp.zeros(n, dtype=float)
            self._time_out = wp.zeros(n, dtype=float)
            self._done = wp.zeros(n, dtype=float)
            self._episode_length = wp.zeros(n, dtype=int)
            self._episode_return = wp.zeros(n, dtype=float)
            self._rng = wp.zeros(n, dtype=wp.uint32)
            # One block of statistics per shard: shards run in parallel threads, and the CPU's
            # atomics are plain adds.
            self._stats = wp.zeros(self.num_shards * stats_k.NUM_STATS, dtype=float)
            self._log = wp.zeros(stats_k.NUM_LOG, dtype=float)
            self._alloc_task_buffers()
            wp.launch(reset.rng_init, n, inputs=[cfg.seed], outputs=[self._rng])

        # Torch views (zero-copy) of the Warp buffers.
        self._action_t = wp.to_torch(self._action)
        self._obs_t = wp.to_torch(self._obs)
        self._reward_t = wp.to_torch(self._reward)
        self._time_out_t = wp.to_torch(self._time_out)
        self._done_t = wp.to_torch(self._done)
        self._episode_length_t = wp.to_torch(self._episode_length)
        self._stats_t = wp.to_torch(self._stats).view(self.num_shards, stats_k.NUM_STATS)
        log_t = wp.to_torch(self._log)
        # Running means over the episodes finished since the last `episode_stats()` call.
        self._log_views = {f"/episode/{k}": log_t[i] for i, k in enumerate(stats_k.LOG_NAMES)}

        self.reset()
        self._step_graph = self.sim.capture(self._step_launches, cfg.sim.use_graph, epilogue=self._launch_log)
        # Capturing ran the step (a warm-up to load modules, and on the CPU the capture itself):
        # start from fresh episodes with the RNG re-seeded, so a seed fully determines a run.
        with wp.ScopedDevice(self.wp_device):
            wp.launch(reset.rng_init, n, inputs=[cfg.seed], outputs=[self._rng])
        self._clear_stats()
        self.reset()

    # -- task hooks -------------------------------------------------------------------------

    @abstractmethod
    def _mjcf(self):
        """The MJCF path or compiled MjModel."""

    def _alloc_task_buffers(self) -> None:
        """Allocate task-specific Warp buffers (inside the env's device scope)."""

    # Every launch hook takes the shard of worlds it runs on (None: all of them) and passes
    # `s.view(buffer)` for per-env buffers, so the same code serves one graph or several.

    @abstractmethod
    def _launch_control(self, s: Shard | None = None) -> None:
        """Launch the action -> actuation kernel (once per physics substep)."""

    @abstractmethod
    def _launch_task(self, s: Shard | None = None) -> None:
        """Launch reward/termination; fills reward, time-out and done."""

    @abstractmethod
    def _launch_reset(self, reset_all: bool, s: Shard | None = None) -> None:
        """Launch the masked reset kernel (done envs, or all)."""

    @abstractmethod
    def _launch_observation(self, s: Shard | None = None) -> None:
        """Launch the observation kernel (after resets)."""

    def _launch_post_physics(self, s: Shard) -> None:
        """Everything after the substeps; tasks with a fused kernel launch it instead."""
        self._launch_task(s)
        self._launch_reset(False, s)
        self._launch_observation(s)

    def _stats_of(self, s: Shard) -> wp.array:
        """The shard's block of the statistics array."""
        k = stats_k.NUM_STATS
        i = s.index
        return self._stats[i * k : (i + 1) * k] if self.num_shards > 1 else self._stats

    # -- the step ---------------------------------------------------------------------------

    def _step_launches(self, s: Shard) -> None:
        for _ in range(self.substeps):
            self._launch_control(s)
            self.sim.step(s)
        self._launch_post_physics(s)

    def _launch_log(self) -> None:
        wp.launch(stats_k.episode_log_means, 1, inputs=[self.num_shards, self._stats], outputs=[self._log])

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Advance every env by one policy step (no host synchronisation)."""
        self._action_t.copy_(actions)
        self._step_graph()
        extras = {"time_outs": self._time_out_t.clone(), "log": self._log_views}
        return self._observations(), self._reward_t.clone(), self._done_t.clone(), extras

    def reset(self) -> tuple[TensorDict, dict]:
        """Reset every env."""
        with wp.ScopedDevice(self.wp_device):
            self._launch_reset(True)
            self._launch_observation()
        return self._observations(), {}

    def get_observations(self) -> TensorDict:
        return self._observations()

    def _observations(self) -> TensorDict:
        obs = self._obs_t.clone()
        return TensorDict({"policy": obs, "critic": obs}, batch_size=[self.num_envs], device=self.device)

    # -- counters and statistics -----------------------------------------------------------

    @property
    def episode_length_buf(self) -> torch.Tensor:
        """Steps taken in the current episode, per env (a view of the kernels' own counter)."""
        return self._episode_length_t

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        # rsl-rl assigns this (init_at_random_ep_len): copy into the buffer the kernels read.
        self._episode_length_t.copy_(value)

    def episode_stats(self, clear: bool = True) -> dict[str, float]:
        """Per-episode metrics over the episodes finished since the last call (one host sync)."""
        per_shard = self._stats_t.cpu().numpy().astype(np.float64)
        s = per_shard.sum(axis=0)
        s[stats_k.BEST_LAP] = per_shard[:, stats_k.BEST_LAP].min()
        names = stats_k.STAT_NAMES
        v = {k: float(x) for k, x in zip(names, s, strict=True)}
        n = v["episodes"]
        out = {
            "episodes": n,
            "time_outs": v["time_outs"],
            "crash_rate": v["crashes"] / n if n else math.nan,
            "distance_to_target_mean": v["distance_mean"] / n if n else math.nan,
            "final_distance": v["final_distance"] / v["time_outs"] if v["time_outs"] else math.nan,
            "episode_return": v["return"] / n if n else math.nan,
            "episode_length": v["length"] / n if n else math.nan,
            "nan_resets": v["nan_resets"],
        }
        out.update(self._task_metrics(v))
        if clear:
            self._clear_stats()
        return out

    def reduce_stats(self, reduce: Callable[[torch.Tensor, int], None]) -> None:
        """Apply `reduce(stats, best_lap_column)` in place to the statistics sums (e.g. an
        all-reduce over torchrun ranks) before `episode_stats()` reads them."""
        reduce(self._stats_t, stats_k.BEST_LAP)

    def _task_metrics(self, sums: dict[str, float]) -> dict[str, float]:
        """Task-specific metrics from the statistics sums (none by default)."""
        return {}

    def _clear_stats(self) -> None:
        self._stats_t.zero_()
        self._stats_t[:, stats_k.BEST_LAP] = stats_k.NO_LAP


class CartpoleEnv(WarpEnv):
    """The recipe's stage 1: balance a pole, +1 per alive step, 1,000-step cap."""

    num_obs = 4
    num_actions = 1
    ctrl_scale = 3.0  # the actuator's ctrlrange, as in Gymnasium's InvertedPendulum

    def _mjcf(self):
        return ASSET_DIR / "cartpole.xml"

    def _launch_control(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        wp.launch(
            control.cartpole_force,
            s.n,
            inputs=[self.ctrl_scale, s.view(self._action)],
            outputs=[s.data.ctrl],
        )

    def _launch_task(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        t = self.cfg.termination
        v = s.view
        wp.launch(
            cartpole_k.cartpole_task,
            s.n,
            inputs=[
                t.cartpole_max_angle_rad,
                t.cartpole_max_pos,
                self.max_episode_length,
                s.data.qpos,
                s.data.qvel,
                v(self._action),
            ],
            outputs=[
                v(self._episode_length),
                v(self._episode_return),
                v(self._reward),
                v(self._time_out),
                v(self._done),
                self._stats_of(s),
            ],
        )

    def _launch_reset(self, reset_all: bool, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        v = s.view
        wp.launch(
            reset.cartpole_reset,
            s.n,
            inputs=[self.cfg.reset.cartpole_noise, reset_all, v(self._done)],
            outputs=[v(self._rng), s.data.qpos, s.data.qvel, v(self._episode_length), v(self._episode_return)],
        )

    def _launch_observation(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        wp.launch(cartpole_k.cartpole_observation, s.n, inputs=[s.data.qpos, s.data.qvel], outputs=[s.view(self._obs)])


class QuadEnv(WarpEnv):
    """A quadcopter flown through the CTBR controller; base of the hover and race tasks."""

    num_actions = 4

    def __init__(self, cfg: TaskConfig, device: str = "cpu") -> None:
        self.vehicle = load_vehicle(cfg.vehicle)
        super().__init__(cfg, device)
        self._motor_cmd_t = wp.to_torch(self._motor_cmd)

    def _mjcf(self):
        return self.vehicle.mjm

    def _alloc_task_buffers(self) -> None:
        self._motor_cmd = wp.zeros((self.num_envs, 4), dtype=float)
        # Both quadcopter tasks: progress potential and the per-episode distance sum.
        self._potential = wp.zeros(self.num_envs, dtype=float)
        self._distance_sum = wp.zeros(self.num_envs, dtype=float)

    def _launch_control(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        v, c = self.vehicle, self.cfg.controller
        wp.launch(
            control.ctbr_controller,
            s.n,
            inputs=[
                v.mass,
                v.gravity,
                wp.vec2(*c.f_des_g_range),
                _vec3(c.rate_limit_rad_s),
                v.body_id,
                _vec3(v.inertia),
                v.arm_d,
                v.yaw_torque_coeff,
                v.max_thrust,
                _vec3(c.kp),
                s.data.qpos,
                s.data.qvel,
                s.view(self._action),
            ],
            outputs=[s.data.xfrc_applied, s.view(self._motor_cmd)],
        )

    def _launch_fused(self, kernel: wp.Kernel, s: Shard, model_inputs: list) -> None:
        """The task's fused post-physics kernel: model inputs, the action, then the state, the
        task's episode buffers, the step outputs and the observation (hover_step, race_step)."""
        wp.launch(
            kernel,
            s.n,
            inputs=[*model_inputs, s.view(self._action)],
            outputs=[
                s.data.qpos,
                s.data.qvel,
                s.view(self._rng),
                *self._episode_buffers(s),
                *self._step_outputs(s),
                s.view(self._obs),
            ],
        )

    @property
    def motor_commands(self) -> torch.Tensor:
        """Normalized motor commands of the last substep (num_envs x 4), a view."""
        return self._motor_cmd_t


class HoverEnv(QuadEnv):
    """Fly to a fixed target and stay there; 13-d state observation."""

    num_obs = 13

    @property
    def target(self) -> np.ndarray:
        return np.array(self.cfg.hover.target, dtype=np.float64)

    def _task_inputs(self) -> list:
        r, t = self.cfg.reward, self.cfg.termination
        return [
            _vec3(self.target),
            _vec3(t.world_low),
            _vec3(t.world_high),
            self.max_episode_length,
            r.progress,
            r.orientation,
            r.crash,
            r.alive,
        ]

    def _spawn_inputs(self) -> list:
        rc = self.cfg.reset
        return [
            _vec3(rc.pos_low),
            _vec3(rc.pos_high),
            rc.max_tilt_rad,
            rc.max_yaw_rad,
            rc.max_lin_vel,
            rc.max_ang_vel,
        ]

    def _episode_buffers(self, s: Shard) -> list[wp.array]:
        v = s.view
        return [v(self._potential), v(self._episode_length), v(self._episode_return), v(self._distance_sum)]

    def _step_outputs(self, s: Shard) -> list[wp.array]:
        v = s.view
        return [v(self._reward), v(self._time_out), v(self._done), self._stats_of(s)]

    def _launch_post_physics(self, s: Shard) -> None:
        self._launch_fused(hover_k.hover_step, s, [*self._task_inputs(), *self._spawn_inputs()])

    def _launch_task(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        wp.launch(
            hover_k.hover_task,
            s.n,
            inputs=[*self._task_inputs(), s.data.qpos, s.data.qvel, s.view(self._action)],
            outputs=[*self._episode_buffers(s), *self._step_outputs(s)],
        )

    def _launch_reset(self, reset_all: bool, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        v = s.view
        wp.launch(
            reset.hover_reset,
            s.n,
            inputs=[*self._spawn_inputs(), _vec3(self.target), reset_all, v(self._done)],
            outputs=[v(self._rng), s.data.qpos, s.data.qvel, *self._episode_buffers(s)],
        )

    def _launch_observation(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        wp.launch(hover_k.hover_observation, s.n, inputs=[s.data.qpos, s.data.qvel], outputs=[s.view(self._obs)])


class RaceEnv(QuadEnv):
    """Fly through the gates of a track in order; 16-d observation (state + target gate)."""

    def __init__(self, cfg: TaskConfig, device: str = "cpu", track: Track | None = None) -> None:
        self.track = track if track is not None else load_track(cfg.race.track)
        self.num_obs = cfg.race.num_obs
        super().__init__(cfg, device)
        self._target_gate_t = wp.to_torch(self._target_gate)
        self._gates_passed_t = wp.to_torch(self._gates_passed)
        self._episode_gates_t = wp.to_torch(self._episode_gates)

    def _alloc_task_buffers(self) -> None:
        super()._alloc_task_buffers()
        n = self.num_envs
        self._gate_pos = wp.array([g.position for g in self.track.gates], dtype=wp.vec3)
        self._gate_quat = wp.array([g.quat for g in self.track.gates], dtype=wp.vec4)
        self._target_gate = wp.zeros(n, dtype=int)
        self._gates_passed = wp.zeros(n, dtype=int)
        self._lap_start = wp.zeros(n, dtype=int)
        self._episode_gates = wp.zeros(n, dtype=int)

    def _task_metrics(self, sums: dict[str, float]) -> dict[str, float]:
        n, laps = sums["episodes"], sums["lap_count"]
        return {
            "gates_passed_mean": sums["gates"] / n if n else math.nan,
            "laps_mean": sums["laps"] / n if n else math.nan,
            "laps_completed": laps,
            "lap_time_mean_s": sums["lap_time"] / laps if laps else math.nan,
            "lap_time_best_s": sums["best_lap"] if laps else math.nan,
        }

    @property
    def num_gates(self) -> int:
        return len(self.track.gates)

    @property
    def target_gate(self) -> torch.Tensor:
        """Index of each env's target gate (a view)."""
        return self._target_gate_t

    @property
    def gates_passed(self) -> torch.Tensor:
        """Gates passed in each env's current episode (a view)."""
        return self._gates_passed_t

    @property
    def episode_gates(self) -> torch.Tensor:
        """Gates passed in each env's last finished episode (a view; written when it ends)."""
        return self._episode_gates_t

    @property
    def target(self) -> np.ndarray:
        """Env 0's target gate position (for recording)."""
        return np.array(self.track.gates[int(self._target_gate_t[0])].position)

    def _task_inputs(self) -> list:
        r, rc = self.cfg.reward, self.cfg.race
        return [
            self.track.loop,
            _vec3(self.track.world_low),
            _vec3(self.track.world_high),
            self.max_episode_length,
            self.step_dt,
            rc.gate_radius,
            r.progress,
            r.orientation,
            r.crash,
            r.alive,
            rc.gate_bonus,
        ]

    def _spawn_inputs(self) -> list:
        rc = self.cfg.race
        return [
            rc.start_gate == "random",
            _vec3(self.track.start_position),
            wp.vec4(*self.track.start_quat),
            rc.spawn_pos_noise,
            rc.spawn_max_tilt_rad,
            rc.spawn_yaw_noise_rad,
            rc.spawn_max_lin_vel,
            rc.spawn_max_ang_vel,
        ]

    def _obs_inputs(self) -> list:
        rc = self.cfg.race
        return [rc.obs_relative_gate, rc.obs_next_next_gate, rc.obs_gate_orientation]

    def _episode_buffers(self, s: Shard) -> list[wp.array]:
        v = s.view
        return [
            v(self._target_gate),
            v(self._potential),
            v(self._episode_length),
            v(self._episode_return),
            v(self._distance_sum),
            v(self._gates_passed),
            v(self._lap_start),
        ]

    def _step_outputs(self, s: Shard) -> list[wp.array]:
        v = s.view
        return [v(self._episode_gates), v(self._reward), v(self._time_out), v(self._done), self._stats_of(s)]

    def _launch_post_physics(self, s: Shard) -> None:
        model = [self._gate_pos, self._gate_quat, *self._task_inputs(), *self._spawn_inputs(), *self._obs_inputs()]
        self._launch_fused(race_k.race_step, s, model)

    def _launch_task(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        wp.launch(
            race_k.race_task,
            s.n,
            inputs=[self._gate_pos, *self._task_inputs(), s.data.qpos, s.data.qvel, s.view(self._action)],
            outputs=[*self._episode_buffers(s), *self._step_outputs(s)],
        )

    def _launch_reset(self, reset_all: bool, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        v = s.view
        wp.launch(
            race_k.race_reset,
            s.n,
            inputs=[self._gate_pos, *self._spawn_inputs(), reset_all, v(self._done)],
            outputs=[v(self._rng), s.data.qpos, s.data.qvel, *self._episode_buffers(s)],
        )

    def _launch_observation(self, s: Shard | None = None) -> None:
        s = s or self.sim.whole
        wp.launch(
            race_k.race_observation,
            s.n,
            inputs=[
                self._gate_pos,
                self._gate_quat,
                *self._obs_inputs(),
                s.data.qpos,
                s.data.qvel,
                s.view(self._target_gate),
            ],
            outputs=[s.view(self._obs)],
        )
