"""Training runs: run directory, rsl-rl PPO, checkpoints, summary.json and the curves PNG.

The loop is rsl-rl's on-policy loop (act -> env.step -> process_env_step, compute_returns,
update) written out here so that a run prints one progress line per iteration, reads the
env's episode metrics once per iteration (the only host sync), saves atomically (periodic,
Ctrl-C, final) and can resume.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
import math
import os
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import torch
import yaml
from rsl_rl.runners import OnPolicyRunner

from warpquad import distributed
from warpquad.config import TaskConfig, from_dict, to_dict
from warpquad.distributed import DistInfo
from warpquad.env import WarpEnv
from warpquad.tasks import env_from_config

CONFIG_FILE = "config.yaml"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable or does not fit the task."""


def rsl_rl_train_cfg(cfg: TaskConfig) -> dict:
    """The rsl-rl 5.x runner configuration of a task."""
    p, pol = cfg.ppo, cfg.policy
    return {
        "num_steps_per_env": cfg.runner.num_steps_per_env,
        "save_interval": cfg.runner.save_interval,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        "algorithm": {
            "class_name": "PPO",
            "learning_rate": p.learning_rate,
            "schedule": p.schedule,
            "desired_kl": p.desired_kl,
            "num_learning_epochs": p.num_learning_epochs,
            "num_mini_batches": p.num_mini_batches,
            "clip_param": p.clip_param,
            "gamma": p.gamma,
            "lam": p.lam,
            "value_loss_coef": p.value_loss_coef,
            "entropy_coef": p.entropy_coef,
            "max_grad_norm": p.max_grad_norm,
            "use_clipped_value_loss": p.use_clipped_value_loss,
        },
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": list(pol.actor_hidden_dims),
            "activation": pol.activation,
            "obs_normalization": pol.obs_normalization,
            "distribution_cfg": {
                "class_name": "GaussianDistribution",
                "init_std": pol.init_std,
                "std_type": pol.std_type,
            },
        },
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": list(pol.critic_hidden_dims),
            "activation": pol.activation,
            "obs_normalization": pol.obs_normalization,
        },
    }


class Runner(OnPolicyRunner):
    """rsl-rl's runner; under torchrun on the CPU its multi-GPU PPO runs over gloo.

    For CUDA ranks rsl-rl itself reads the torchrun environment, checks that the device is
    cuda:LOCAL_RANK and starts NCCL. CPU ranks take the same PPO code path (gradient all-reduce
    after each minibatch, parameter broadcast, learning-rate broadcast) over a gloo group.
    """

    def _configure_multi_gpu(self) -> None:
        info = DistInfo.from_env()
        if not info.enabled or torch.device(self.device).type == "cuda":
            super()._configure_multi_gpu()
            return
        distributed.init_cpu_process_group(info)
        self.gpu_world_size, self.gpu_global_rank, self.gpu_local_rank = info.world_size, info.rank, info.local_rank
        self.is_distributed = True
        self.cfg["multi_gpu"] = {"global_rank": info.rank, "local_rank": info.local_rank, "world_size": info.world_size}


def make_runner(env: WarpEnv, cfg: TaskConfig, device: str) -> OnPolicyRunner:
    """rsl-rl's runner (it builds PPO, the actor and the critic), without its model printout."""
    with contextlib.redirect_stdout(io.StringIO()):
        return Runner(env, rsl_rl_train_cfg(cfg), log_dir=None, device=device)


def save_atomic(obj: Any, path: Path) -> None:
    """torch.save to a temporary file, then rename: a crash never leaves a half-written file."""
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint, raising CheckpointError with a one-line reason."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint not found: {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # torch raises many types for truncated or foreign files
        raise CheckpointError(
            f"could not read checkpoint {path}: {type(e).__name__}: {str(e).splitlines()[0]}"
        ) from None
    if not isinstance(ckpt, dict) or "actor_state_dict" not in ckpt:
        raise CheckpointError(f"{path} is not a warpquad checkpoint (no actor_state_dict)")
    return ckpt


def load_weights(alg: Any, ckpt: dict, path: Path, env: WarpEnv, task: str, optimizer: bool) -> None:
    """Load a checkpoint's actor and critic (and optimizer) into PPO; a shape mismatch is one line."""
    try:
        alg.load(ckpt, {"actor": True, "critic": True, "optimizer": optimizer}, strict=True)
    except RuntimeError as e:
        raise CheckpointError(
            f"{path} does not fit task '{task}' (obs {env.num_obs}, actions {env.num_actions}): "
            f"{str(e).splitlines()[0]}"
        ) from None


def latest_checkpoint(run_dir: Path) -> Path:
    """The highest-iteration model_<it>.pt of a run directory."""
    ckpts = sorted(run_dir.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    if not ckpts:
        raise CheckpointError(f"no checkpoint (model_<it>.pt) in {run_dir}")
    return ckpts[-1]


def run_config(run_dir: Path) -> TaskConfig:
    """The resolved config saved with a run."""
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        raise CheckpointError(f"{run_dir} has no {CONFIG_FILE}: not a warpquad run directory")
    with open(path) as f:
        return from_dict(TaskConfig, yaml.safe_load(f))


def checkpoint_config(path: Path, ckpt: dict) -> TaskConfig:
    """A checkpoint's resolved config: its run directory's config.yaml, else the copy inside it."""
    if (path.parent / CONFIG_FILE).is_file():
        return run_config(path.parent)
    if "config" in ckpt:
        return from_dict(TaskConfig, ckpt["config"])
    raise CheckpointError(f"{path}: no {CONFIG_FILE} beside it and no config inside")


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


@dataclass
class Trainer:
    """One training run of a task (one rank of it under torchrun).

    Args:
        cfg: Resolved task config (saved to the run directory).
        device: Torch/Warp device string; under torchrun `cuda` becomes cuda:LOCAL_RANK.
        run_dir: Where config, TensorBoard logs, checkpoints, summary and curves go (rank 0 only).
        resume_from: Checkpoint to continue (policy, optimizer, iteration, history).
        init_from: Checkpoint whose actor/critic weights warm-start this run.
        dist: This process's rank; read from torchrun's environment by default. Each rank steps
            `cfg.num_envs` envs seeded with `cfg.seed + rank`.
    """

    cfg: TaskConfig
    device: str
    run_dir: Path
    resume_from: Path | None = None
    init_from: Path | None = None
    quiet: bool = False
    history: list[dict] = field(default_factory=list)
    dist: DistInfo = field(default_factory=DistInfo.from_env)

    def __post_init__(self) -> None:
        self.device = self.dist.device(self.device)
        self.quiet = self.quiet or not self.dist.is_main
        seed = self.dist.seed(self.cfg.seed)
        torch.manual_seed(seed)
        if self.cfg.runner.torch_threads > 0:
            torch.set_num_threads(self.cfg.runner.torch_threads)
        self.env: WarpEnv = env_from_config(dataclasses.replace(self.cfg, seed=seed), self.device)
        self.runner = make_runner(self.env, self.cfg, self.device)
        self.alg = self.runner.alg
        self.iteration = 0  # completed iterations = index of the next one
        self.env_steps = 0
        self.wall_s = 0.0
        self.goal: dict | None = None
        if self.resume_from is not None:
            ckpt = self._load(self.resume_from, optimizer=True)
            self.iteration = int(ckpt.get("iter", 0)) + 1
            self.env_steps = int(ckpt.get("env_steps", 0))
            self.wall_s = float(ckpt.get("wall_s", 0.0))
            self.history = list(ckpt.get("history", []))
            self.goal = ckpt.get("goal")
        elif self.init_from is not None:
            self._load(self.init_from, optimizer=False)
        if self.dist.is_main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            with open(self.run_dir / CONFIG_FILE, "w") as f:
                yaml.safe_dump(to_dict(self.cfg), f, sort_keys=False)
        self.writer = None

    @contextlib.contextmanager
    def rollout_threads(self):
        """Policy inference on one torch thread while a sharded CPU env steps.

        The env's shards keep every core busy; torch's idle OpenMP workers spin-wait after each
        inference call and steal those cores (measured: env.step 14 -> 21 ms at 4,096 envs, 2
        shards). The update gets all threads back.
        """
        if self.env.num_shards == 1:
            yield
            return
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            yield
        finally:
            torch.set_num_threads(threads)

    def _load(self, path: Path, optimizer: bool) -> dict:
        ckpt = load_checkpoint(path)
        load_weights(self.alg, ckpt, path, self.env, self.cfg.task, optimizer)
        return ckpt

    # -- checkpoints -----------------------------------------------------------------------

    def save(self, name: str | None = None) -> Path:
        """Write model_<it>.pt (or `name`) atomically (rank 0 only); returns its path."""
        last = max(self.iteration - 1, 0)
        path = self.run_dir / (name or f"model_{last}.pt")
        if not self.dist.is_main:
            return path
        state = self.alg.save()
        state.update(
            iter=self.iteration - 1,
            env_steps=self.env_steps,
            wall_s=self.wall_s,
            history=self.history,
            goal=self.goal,
            config=to_dict(self.cfg),
        )
        save_atomic(state, path)
        return path

    # -- the loop --------------------------------------------------------------------------

    def learn(self, num_iterations: int | None = None) -> dict:
        """Train for `num_iterations` (default: up to runner.max_iterations); returns the summary."""
        # runner.max_iterations is the run's total: a resumed run does what is left of it.
        n_iter = self.cfg.runner.max_iterations - self.iteration if num_iterations is None else num_iterations
        self.writer = _summary_writer(self.run_dir) if self.dist.is_main else None
        # env_steps counts every rank's envs.
        steps_per_iter = self.cfg.runner.num_steps_per_env * self.env.num_envs * self.dist.world_size
        first = self.iteration
        last = first + n_iter
        if first == 0:
            self.env.episode_length_buf = torch.randint_like(
                self.env.episode_length_buf, high=int(self.env.max_episode_length)
            )
        obs = self.env.get_observations().to(self.device)
        self.alg.train_mode()
        if self.dist.enabled:
            self.alg.broadcast_parameters()  # every rank starts from rank 0's weights
        self.env.episode_stats(clear=True)
        interrupted = False
        t_run = time.perf_counter()
        try:
            for it in range(first, last):
                t0 = time.perf_counter()
                with torch.inference_mode(), self.rollout_threads():
                    for _ in range(self.cfg.runner.num_steps_per_env):
                        actions = self.alg.act(obs)
                        obs, rewards, dones, extras = self.env.step(actions)
                        self.alg.process_env_step(obs, rewards, dones, extras)
                    t1 = time.perf_counter()
                    self.alg.compute_returns(obs)
                losses = self.alg.update()
                t2 = time.perf_counter()
                self.iteration = it + 1
                self.env_steps += steps_per_iter
                self.wall_s += t2 - t0
                if self.dist.enabled:
                    # Every rank sees the same metrics, so all take the same goal/stop decision.
                    self.env.reduce_stats(distributed.all_reduce_stats)
                metrics = self.env.episode_stats(clear=True)
                metrics.update(
                    iteration=it,
                    env_steps=self.env_steps,
                    wall_s=self.wall_s,
                    collect_s=t1 - t0,
                    learn_s=t2 - t1,
                    action_std=float(self.alg.get_policy().output_std.mean().detach()),
                    learning_rate=float(self.alg.learning_rate),
                    **{f"loss_{k}": float(v) for k, v in losses.items()},
                )
                self.history.append(metrics)
                self._log(metrics, last, time.perf_counter() - t_run, it - first + 1)
                # Episodes cut short by the random initial lengths end as early time-outs: judge
                # the goal only once every env has lived a full episode length.
                settled = self.env_steps >= self.env.max_episode_length * self.env.num_envs * self.dist.world_size
                window = goal_window(self.cfg, self.history)
                if self.goal is None and settled and goal_reached(self.cfg, window):
                    self.goal = {"iteration": it, "env_steps": self.env_steps, "wall_s": self.wall_s}
                    if self.cfg.runner.stop_at_goal:
                        break
                if (it + 1) % self.cfg.runner.save_interval == 0:
                    self.save()
        except KeyboardInterrupt:
            interrupted = True
            print("\ninterrupted: saving a checkpoint")
        if n_iter <= 0 and not interrupted:
            print(f"nothing to do: {self.iteration} of {self.cfg.runner.max_iterations} iterations already done")
        path = self.save()
        if self.writer:
            self.writer.close()
        summary = self.write_summary(path, interrupted)
        return summary

    def _log(self, m: dict, last_it: int, elapsed: float, done_iters: int) -> None:
        for k, v in m.items():
            if self.writer and isinstance(v, float) and math.isfinite(v) and k not in ("wall_s", "env_steps"):
                self.writer.add_scalar(f"train/{k}", v, m["env_steps"])
        if self.quiet:
            return
        sps = self.cfg.runner.num_steps_per_env * self.env.num_envs * self.dist.world_size
        sps /= m["collect_s"] + m["learn_s"]
        eta = elapsed / done_iters * (last_it - 1 - m["iteration"])
        parts = [
            f"it {m['iteration'] + 1:>4}/{last_it}",
            f"steps {m['env_steps'] / 1e6:6.2f}M",
            f"{sps / 1e3:6.1f}k/s",
            f"eta {eta:5.0f}s",
            f"len {m['episode_length']:6.1f}",
            f"ret {m['episode_return']:7.2f}",
        ]
        if self.cfg.task != "cartpole":
            parts += [
                f"crash {m['crash_rate']:.3f}",
                f"dist {m['distance_to_target_mean']:.3f}",
                f"final {m['final_distance']:.3f}",
            ]
        if "gates_passed_mean" in m:
            parts.append(f"gates {m['gates_passed_mean']:.2f}")
        parts += [f"std {m['action_std']:.2f}", f"collect {m['collect_s']:.2f}s learn {m['learn_s']:.2f}s"]
        if m["nan_resets"]:
            parts.append(f"nan_resets {int(m['nan_resets'])}")
        print(" | ".join(parts), flush=True)

    def write_summary(self, checkpoint: Path, interrupted: bool = False) -> dict:
        last = self.history[-1] if self.history else {}
        gpus = f" x {self.dist.world_size} processes" if self.dist.enabled else ""
        keys = (
            "crash_rate",
            "distance_to_target_mean",
            "final_distance",
            "episode_return",
            "episode_length",
            "gates_passed_mean",
            "laps_mean",
            "laps_completed",
            "lap_time_mean_s",
            "lap_time_best_s",
        )
        summary = {
            "task": self.cfg.task,
            "device": describe_device(self.device) + gpus,
            "num_envs": self.env.num_envs * self.dist.world_size,
            "world_size": self.dist.world_size,
            "iterations": self.iteration,
            "env_steps": self.env_steps,
            "wall_clock_s": round(self.wall_s, 2),
            "final_metrics": {k: last[k] for k in keys if k in last},
            "nan_resets": sum(h.get("nan_resets", 0.0) for h in self.history),
            "goal": self.goal,
            "checkpoint": str(checkpoint),
            "interrupted": interrupted,
        }
        if not self.dist.is_main:
            return summary
        with open(self.run_dir / "summary.json", "w") as f:
            json.dump(_finite(summary), f, indent=2)
        title = f"{self.run_dir.parent.name} ({summary['device']})"
        plot_curves(self.history, self.run_dir / "curves.png", title=title)
        return summary


def _summary_writer(run_dir: Path):
    """TensorBoard writer, or None (with a warning) where tensorboard is not installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        print("warning: tensorboard is not installed; no TensorBoard logs for this run")
        return None
    return SummaryWriter(log_dir=str(run_dir), flush_secs=10)


def _finite(obj: Any) -> Any:
    """JSON has no NaN: replace non-finite floats by None."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def describe_device(device: str) -> str:
    dev = torch.device(device)
    if dev.type == "cuda":
        return f"cuda ({torch.cuda.get_device_name(dev)})"
    return f"cpu ({os.cpu_count()} cores)"


def plot_curves(history: list[dict], path: Path, title: str = "") -> None:
    """Training curves against env steps, like the recipe's figures."""
    try:
        import matplotlib
    except ImportError:
        print("warning: matplotlib is not installed; no curves.png")
        return
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not history:
        return
    steps = [h["env_steps"] / 1e6 for h in history]
    panels = [
        ("crash_rate", "crash_rate"),
        ("distance_to_target_mean", "distance_to_target_mean (m)"),
        ("episode_length", "episode length (steps)"),
        ("episode_return", "episode return"),
    ]
    if "gates_passed_mean" in history[-1]:
        panels[2] = ("gates_passed_mean", "gates_passed_mean (per episode)")
    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.2))
    for ax, (key, label) in zip(axes, panels, strict=True):
        ax.plot(steps, [h.get(key, math.nan) for h in history])
        if key == "distance_to_target_mean" and "gates_passed_mean" not in history[-1]:
            ax.plot(steps, [h.get("final_distance", math.nan) for h in history], label="final_distance")
            ax.legend(fontsize=8)
        ax.set_xlabel("env steps (M)")
        ax.set_title(label, fontsize=10)
        ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def new_run_dir(log_dir: str | Path, task_name: str) -> Path:
    return Path(log_dir) / task_name / datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
