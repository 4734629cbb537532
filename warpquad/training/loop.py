"""The PPO training loop of one run: collect a rollout, update the policy, keep the books.

rsl-rl's on-policy loop (act -> env.step -> process_env_step, compute_returns, update) is
written out here, split into `Trainer.collect()` and `Trainer.update()`, so that a run prints
one progress line per iteration, reads the env's episode metrics once per iteration (the only
host sync), saves atomically (periodic, Ctrl-C/SIGTERM, final), resumes, and so that a profiler
can time the phases of the very loop that trains.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import torch
import yaml
from tensordict import TensorDict

from warpquad import distributed
from warpquad.config import TaskConfig
from warpquad.distributed import DistInfo
from warpquad.env import WarpEnv
from warpquad.schema import to_dict
from warpquad.tasks import env_from_config
from warpquad.training.average import COUNT_KEY, ActorAverage, flown_and_trained, for_training
from warpquad.training.checkpoint import CONFIG_FILE, load_checkpoint, load_teacher, load_weights, save_atomic
from warpquad.training.report import (
    describe_device,
    final_metrics,
    log_scalars,
    progress_line,
    summary_writer,
    write_summary,
)
from warpquad.training.rsl import Distill, make_runner

# Counters of episode_stats() that weight the means (goal window), not metrics of their own.
EPISODE_COUNTERS = ("episodes", "time_outs")


def goal_window(cfg: TaskConfig, history: list[dict]) -> list[dict]:
    """The last iterations the goal is judged on: at least runner.goal_window of them, and
    enough to cover runner.goal_min_episodes finished episodes."""
    r = cfg.runner
    window: list[dict] = []
    episodes = 0.0
    for m in reversed(history):
        window.append(m)
        episodes += m.get("episodes", 0.0)
        if len(window) >= r.goal_window and episodes >= r.goal_min_episodes:
            return window[::-1]
    return []


def goal_reached(cfg: TaskConfig, window: list[dict]) -> bool:
    """Whether the window's metrics meet the task's goal (runner.goal_*).

    Each metric is the episode-weighted mean over the iterations of `window` (final_distance:
    weighted by time-outs), so one lucky iteration (few episodes finished) does not count as
    reaching the goal.
    """
    r = cfg.runner

    def mean(key: str, weight: str = "episodes") -> float:
        pairs = [(m[key], m.get(weight, 1.0)) for m in window if math.isfinite(m.get(key, math.nan))]
        total = sum(w for _, w in pairs)
        return sum(v * w for v, w in pairs) / total if pairs and total > 0 else math.nan

    checks = []
    if r.goal_crash_rate is not None:
        checks.append(mean("crash_rate") <= r.goal_crash_rate)
    if r.goal_final_distance is not None:
        checks.append(mean("final_distance", "time_outs") <= r.goal_final_distance)
    if r.goal_episode_length is not None:
        checks.append(mean("episode_length") >= r.goal_episode_length)
    if r.goal_gates_passed is not None:
        checks.append(mean("gates_passed_mean") >= r.goal_gates_passed)
    return bool(window) and bool(checks) and all(checks)


@contextlib.contextmanager
def rollout_threads(env: WarpEnv) -> Iterator[None]:
    """Policy inference on one torch thread while a sharded CPU env steps.

    The env's shards keep every core busy; torch's idle OpenMP workers spin-wait after each
    inference call and steal those cores (measured: env.step 14 -> 21 ms at 4,096 envs, 2
    shards). The update gets all threads back. Benchmarks of env.step time it the same way.
    """
    if env.num_shards == 1:
        yield
        return
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)


class Trainer:
    """One training run of a task (one rank of it under torchrun).

    Args:
        cfg: Resolved task config (saved to the run directory).
        device: Torch/Warp device string; under torchrun `cuda` becomes cuda:LOCAL_RANK.
        run_dir: Where config, TensorBoard logs, checkpoints, summary and curves go (rank 0 only).
        resume_from: Checkpoint to continue (policy, optimizer, iteration, history).
        init_from: Checkpoint whose actor/critic weights warm-start this run.
        quiet: No progress lines (always quiet on ranks other than 0).
        dist: This process's rank; read from torchrun's environment by default. Each rank steps
            `cfg.num_envs` envs seeded with `cfg.seed + rank`.
    """

    def __init__(
        self,
        cfg: TaskConfig,
        device: str,
        run_dir: Path,
        resume_from: Path | None = None,
        init_from: Path | None = None,
        quiet: bool = False,
        dist: DistInfo | None = None,
    ) -> None:
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.dist = dist if dist is not None else DistInfo.from_env()
        self.device = self.dist.device(device)
        self.quiet = quiet or not self.dist.is_main
        seed = self.dist.seed(cfg.seed)
        torch.manual_seed(seed)
        if cfg.runner.torch_threads > 0:
            torch.set_num_threads(cfg.runner.torch_threads)
        self.env: WarpEnv = env_from_config(dataclasses.replace(cfg, seed=seed), self.device)
        self.runner = make_runner(self.env, cfg, self.device)
        self.alg = self.runner.alg
        # Distillation: the teacher's critic (over the same privileged group) is saved with the
        # student, so PPO fine-tuning (`--init-from`) starts with a trained critic.
        self.teacher_critic: dict | None = None
        if cfg.distillation.teacher is not None:
            teacher = load_teacher(self.alg, cfg.distillation.teacher, self.env)
            self.teacher_critic = teacher.get("critic_state_dict")
        # The flown policy's running mean over the last iterations (runner.actor_average_iterations).
        averaging = cfg.runner.actor_average_iterations > 0 and not isinstance(self.alg, Distill)
        self.average = ActorAverage(self.alg.get_policy()) if averaging else None
        self.history: list[dict] = []
        self.iteration = 0  # completed iterations = index of the next one
        self.env_steps = 0  # every rank's envs
        self.wall_s = 0.0  # collect + update time of the completed iterations
        self.goal: dict | None = None
        # The env's metric names (summary.json reports exactly these); refreshed at every read.
        self.env_metric_keys = self._metric_keys(self.env.episode_stats(clear=False))
        # The rollout's current observations; None until the first collect() starts the rollout.
        self.obs: TensorDict | None = None
        self.writer = None
        if resume_from is not None:
            ckpt = self._load(resume_from, optimizer=True)
            self.iteration = int(ckpt.get("iter", 0)) + 1
            self.env_steps = int(ckpt.get("env_steps", 0))
            self.wall_s = float(ckpt.get("wall_s", 0.0))
            self.history = list(ckpt.get("history", []))
            self.goal = ckpt.get("goal")
            # The saved mean continues only if all its iterates lie in this run's last
            # actor_average_iterations; a resume to a larger max_iterations restarts it there.
            first_averaged = cfg.runner.max_iterations - cfg.runner.actor_average_iterations
            count = int(ckpt.get(COUNT_KEY) or 0)
            if self.average is not None and count and self.iteration - count >= first_averaged:
                self.average.load(ckpt["actor_state_dict"], count)
            if isinstance(self.alg, Distill):  # its teacher mixture goes by rsl-rl's update count
                self.alg.num_updates = self.iteration
            env_state = ckpt.get("env_state")
            if env_state and hasattr(self.env, "load_state_dict"):
                self.env.load_state_dict(env_state)
        elif init_from is not None:
            self._load(init_from, optimizer=False)
        if self.dist.is_main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            with open(self.run_dir / CONFIG_FILE, "w") as f:
                yaml.safe_dump(to_dict(cfg), f, sort_keys=False)

    @property
    def steps_per_iteration(self) -> int:
        """Env steps of one iteration, every rank's envs counted."""
        return self.cfg.runner.num_steps_per_env * self.env.num_envs * self.dist.world_size

    def _load(self, path: Path, optimizer: bool) -> dict:
        """Resume (optimizer=True) continues the trained actor; a warm start takes the flown one."""
        ckpt = load_checkpoint(path)
        load_weights(self.alg, for_training(ckpt) if optimizer else ckpt, path, self.env, self.cfg.task, optimizer)
        return ckpt

    @staticmethod
    def _metric_keys(stats: dict) -> list[str]:
        return [k for k in stats if k not in EPISODE_COUNTERS]

    # -- the two phases of an iteration ----------------------------------------------------

    def _start_rollout(self) -> TensorDict:
        """First collect() of this trainer: spread the episode phases, sync ranks' weights."""
        if self.iteration == 0:
            # Random initial episode lengths, so the envs do not all time out on the same step.
            self.env.episode_length_buf = torch.randint_like(
                self.env.episode_length_buf, high=int(self.env.max_episode_length)
            )
        self.alg.train_mode()
        if self.dist.enabled:
            self.alg.broadcast_parameters()  # every rank starts from rank 0's weights
        return self.env.get_observations().to(self.device)

    def collect(self, mark: Callable[[str], None] | None = None) -> float:
        """Roll out runner.num_steps_per_env steps into PPO's storage and compute the returns.

        Returns the wall time (s). `mark(phase)`, if given, is called as each phase of the
        rollout ends ("policy": act or storing a transition, "env": env.step, "returns": GAE)
        so a profiler can time them (e.g. synchronizing the device first); no host sync here.
        """
        t0 = time.perf_counter()
        obs = self.obs if self.obs is not None else self._start_rollout()
        with torch.inference_mode(), rollout_threads(self.env):
            for _ in range(self.cfg.runner.num_steps_per_env):
                actions = self.alg.act(obs)
                if mark:
                    mark("policy")
                obs, rewards, dones, extras = self.env.step(actions)
                if mark:
                    mark("env")
                self.alg.process_env_step(obs, rewards, dones, extras)
                if mark:
                    mark("policy")
            self.alg.compute_returns(obs)
            if mark:
                mark("returns")
        self.obs = obs
        return time.perf_counter() - t0

    def update(self) -> tuple[dict[str, float], float]:
        """PPO epochs over the collected rollout (which it then clears); the mean losses and the
        wall time (s)."""
        t0 = time.perf_counter()
        losses = self.alg.update()
        return losses, time.perf_counter() - t0

    # -- bookkeeping -----------------------------------------------------------------------

    def _record(self, collect_s: float, update_s: float, losses: dict[str, float]) -> dict:
        """Count the finished iteration and append its metrics to `history` (one host sync)."""
        it = self.iteration
        self.iteration += 1
        self.env_steps += self.steps_per_iteration
        self.wall_s += collect_s + update_s
        if self.dist.enabled:
            # Every rank sees the same metrics, so all take the same goal/stop decision.
            self.env.reduce_stats(distributed.all_reduce_stats)
        metrics = self.env.episode_stats(clear=True)
        self.env_metric_keys = self._metric_keys(metrics)
        # A task that adapts its own sampling between rollouts (the race curriculum) does it here.
        end_iteration = getattr(self.env, "end_iteration", None)
        if end_iteration is not None:
            end_iteration()
        metrics.update(
            iteration=it,
            env_steps=self.env_steps,
            wall_s=self.wall_s,
            collect_s=collect_s,
            learn_s=update_s,
            action_std=self._action_std(),
            learning_rate=float(self.alg.learning_rate),
            **{f"loss_{k}": float(v) for k, v in losses.items()},
        )
        self.history.append(metrics)
        return metrics

    def _fold_average(self) -> None:
        """After each of the run's last runner.actor_average_iterations, fold the actor into the mean."""
        r = self.cfg.runner
        if self.average is not None and self.iteration > r.max_iterations - r.actor_average_iterations:
            self.average.update()

    def _action_std(self) -> float:
        """The policy's mean sampling std; NaN under distillation, whose rollouts do not sample."""
        if self.cfg.distillation.teacher is not None:
            return math.nan
        return float(self.alg.get_policy().output_std.mean().detach())

    def _check_goal(self, metrics: dict) -> bool:
        """Record the first iteration that meets the goal; True on that iteration."""
        # Episodes cut short by the random initial lengths end as early time-outs: judge the
        # goal only once every env has lived a full episode length.
        settled = self.env_steps >= self.env.max_episode_length * self.env.num_envs * self.dist.world_size
        if self.goal is not None or not settled or not goal_reached(self.cfg, goal_window(self.cfg, self.history)):
            return False
        self.goal = {"iteration": metrics["iteration"], "env_steps": self.env_steps, "wall_s": self.wall_s}
        return True

    def _log(self, m: dict, last_it: int, elapsed: float, done_iters: int) -> None:
        log_scalars(self.writer, m)
        if self.quiet:
            return
        sps = self.steps_per_iteration / (m["collect_s"] + m["learn_s"])
        eta = elapsed / done_iters * (last_it - 1 - m["iteration"])
        print(progress_line(m, last_it, sps, eta), flush=True)

    # -- the loop --------------------------------------------------------------------------

    def learn(self, num_iterations: int | None = None) -> dict:
        """Train for `num_iterations` (default: up to runner.max_iterations); returns the summary.

        Ctrl-C (and SIGTERM, which train.py turns into KeyboardInterrupt) ends the run with a
        checkpoint and a summary marked interrupted.
        """
        # runner.max_iterations is the run's total: a resumed run does what is left of it.
        n_iter = self.cfg.runner.max_iterations - self.iteration if num_iterations is None else num_iterations
        self.writer = summary_writer(self.run_dir) if self.dist.is_main else None
        first = self.iteration
        last = first + n_iter
        self.env.episode_stats(clear=True)
        interrupted = False
        t_run = time.perf_counter()
        try:
            while self.iteration < last:
                collect_s = self.collect()
                losses, update_s = self.update()
                metrics = self._record(collect_s, update_s, losses)
                self._fold_average()
                self._log(metrics, last, time.perf_counter() - t_run, self.iteration - first)
                if self._check_goal(metrics) and self.cfg.runner.stop_at_goal:
                    break
                if self.iteration % self.cfg.runner.save_interval == 0:
                    self.save()
        except KeyboardInterrupt:
            interrupted = True
            # A rollout cut short must not leave half-filled storage or stale obs to a later collect().
            self.alg.storage.clear()
            if self.obs is not None:
                self.obs = self.env.get_observations().to(self.device)
            print("\ninterrupted: saving a checkpoint")
        if n_iter <= 0 and not interrupted:
            print(f"nothing to do: {self.iteration} of {self.cfg.runner.max_iterations} iterations already done")
        path = self.save()
        if self.writer:
            self.writer.close()
        return self.write_summary(path, interrupted)

    # -- outputs ---------------------------------------------------------------------------

    def save(self, name: str | None = None) -> Path:
        """Write model_<it>.pt (or `name`) atomically (rank 0 only); returns its path."""
        last = max(self.iteration - 1, 0)
        path = self.run_dir / (name or f"model_{last}.pt")
        if not self.dist.is_main:
            return path
        state = flown_and_trained(self.alg.save(), self.average)
        if "student_state_dict" in state:  # Distillation: the student is the policy play.py flies
            state["actor_state_dict"] = state.pop("student_state_dict")
            if self.teacher_critic is not None:
                state["critic_state_dict"] = self.teacher_critic
        state.update(
            iter=self.iteration - 1,
            env_steps=self.env_steps,
            wall_s=self.wall_s,
            history=self.history,
            goal=self.goal,
            config=to_dict(self.cfg),
        )
        if hasattr(self.env, "state_dict"):  # what the task adapts while it trains (the race curriculum)
            state["env_state"] = self.env.state_dict()
        save_atomic(state, path)
        return path

    def summary(self, checkpoint: Path, interrupted: bool = False) -> dict:
        """The run's summary: size, time, the last iteration's env metrics, goal, checkpoint."""
        procs = f" x {self.dist.world_size} processes" if self.dist.enabled else ""
        return {
            "task": self.cfg.task,
            "device": describe_device(self.device) + procs,
            "num_envs": self.env.num_envs * self.dist.world_size,
            "world_size": self.dist.world_size,
            "iterations": self.iteration,
            "env_steps": self.env_steps,
            "wall_clock_s": round(self.wall_s, 2),
            "final_metrics": final_metrics(self.history, self.env_metric_keys),
            "nan_resets": sum(h.get("nan_resets", 0.0) for h in self.history),
            "goal": self.goal,
            "checkpoint": str(checkpoint),
            "interrupted": interrupted,
        }

    def write_summary(self, checkpoint: Path, interrupted: bool = False) -> dict:
        """The summary; rank 0 also writes summary.json and curves.png."""
        summary = self.summary(checkpoint, interrupted)
        if self.dist.is_main:
            title = f"{self.run_dir.parent.name} ({summary['device']})"
            write_summary(self.run_dir, summary, self.history, title=title)
        return summary
