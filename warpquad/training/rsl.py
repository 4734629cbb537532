"""rsl-rl glue: the runner configuration of a task and the runner that builds PPO (or Distillation)."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path
from typing import Any

import torch
from rsl_rl.algorithms import Distillation
from rsl_rl.runners import OnPolicyRunner
from tensordict import TensorDict
from torch import nn

from warpquad import distributed
from warpquad.config import TaskConfig
from warpquad.distributed import DistInfo
from warpquad.env import WarpEnv
from warpquad.errors import ConfigError
from warpquad.training.aux import StatePredictionPPO
from warpquad.training.ppo import LeanPPO


def _actor_cfg(cfg: TaskConfig) -> dict:
    """The actor of a task (PPO's actor, or the student of a distillation)."""
    pol = cfg.policy
    actor: dict = {"class_name": "MLPModel"}
    if cfg.has_camera:  # frames through rsl-rl's CNN, joined with the 1-D group in the MLP
        c = pol.cnn
        actor = {
            "class_name": "CNNModel",
            "cnn_cfg": {
                "output_channels": list(c.output_channels),
                "kernel_size": list(c.kernel_size),
                "stride": list(c.stride),
                "activation": pol.activation,
                "flatten": True,
            },
        }
    return {
        **actor,
        "hidden_dims": list(pol.actor_hidden_dims),
        "activation": pol.activation,
        "obs_normalization": pol.obs_normalization,
        "distribution_cfg": (
            {"class_name": "GaussianDistribution", "init_std": pol.init_std, "std_type": pol.std_type}
            if pol.distribution == "gaussian"
            else {"class_name": "BetaDistribution", "action_range": (-1.0, 1.0)}
        ),
    }


def _critic_cfg(cfg: TaskConfig) -> dict:
    pol = cfg.policy
    return {
        "class_name": "MLPModel",
        "hidden_dims": list(pol.critic_hidden_dims),
        "activation": pol.activation,
        "obs_normalization": pol.obs_normalization,
    }


class Distill(Distillation):
    """rsl-rl's Distillation, rolling out the student's deterministic actions (plain DAgger), with
    an optional teacher mixture in the first iterations and optional shuffled minibatches.

    Behaviour cloning fits only the action mean: a Beta's concentration, hence its sampling noise,
    stays where it started (std ~0.4 of the action range), and with sampled actions every rollout
    crashed (crash rate 1.0 over 100 iterations, BENCHMARKS.md); the deterministic policy is also
    the one that flies in play.py.
    """

    def __init__(
        self,
        *args: Any,
        num_mini_batches: int = 0,
        teacher_iterations: int = 0,
        dataset_rollouts: int = 1,
        **kwargs: Any,
    ) -> None:
        super().__init__(*args, **kwargs)
        self.num_mini_batches = num_mini_batches
        self.teacher_iterations = teacher_iterations
        self.dataset_rollouts = dataset_rollouts
        # DAgger's aggregated dataset: the last `dataset_rollouts` rollouts (observations and the
        # teacher's actions), a ring allocated at the first update; not checkpointed.
        self._data_obs: TensorDict | None = None
        self._data_target: torch.Tensor | None = None
        self._data_filled = 0

    def teacher_share(self) -> float:
        """The probability that an env flies the teacher's action this iteration (DAgger's beta)."""
        if self.teacher_iterations == 0:
            return 0.0
        return max(0.0, 1.0 - self.num_updates / self.teacher_iterations)

    def act(self, obs: TensorDict) -> torch.Tensor:
        student = self.student(obs).detach()
        teacher = self.teacher(obs).detach()
        self.transition.actions = student
        self.transition.privileged_actions = teacher
        self.transition.observations = obs
        beta = self.teacher_share()
        if beta == 0.0:
            return student
        flies_teacher = torch.rand(student.shape[0], 1, device=student.device) < beta
        return torch.where(flies_teacher, teacher, student)

    def update(self) -> dict[str, float]:
        if self.num_mini_batches == 0:
            return super().update()
        # Shuffled minibatches over the whole rollout (a feed-forward student has no hidden state).
        self.num_updates += 1
        obs = self.storage.observations.flatten(0, 1)
        target = self.storage.privileged_actions.flatten(0, 1)
        rollout, current = target.shape[0], obs
        if self.dataset_rollouts > 1:
            obs, target = self._aggregate(obs, target)
        size = rollout // self.num_mini_batches
        total = torch.zeros((), device=target.device)
        for _ in range(self.num_learning_epochs):
            # One rollout's worth of samples per epoch, drawn from every kept rollout: the same
            # gradient steps as without the dataset.
            order = torch.randperm(target.shape[0], device=target.device)[:rollout]
            for k in range(self.num_mini_batches):
                idx = order[k * size : (k + 1) * size]
                loss = self.loss_fn(self.student(obs[idx]), target[idx])
                self.optimizer.zero_grad()
                loss.backward()
                if self.is_multi_gpu:
                    self.reduce_parameters()
                if self.max_grad_norm:
                    nn.utils.clip_grad_norm_(self.student.parameters(), self.max_grad_norm)
                self.optimizer.step()
                total += loss.detach()
        self.student.update_normalization(current)
        self.storage.clear()
        return {"behavior": float(total) / (self.num_learning_epochs * self.num_mini_batches)}

    def _aggregate(self, obs: TensorDict, target: torch.Tensor) -> tuple[TensorDict, torch.Tensor]:
        """Write this rollout over the oldest one kept; the kept rollouts, flattened."""
        k = self.dataset_rollouts
        if self._data_obs is None:
            self._data_obs = obs.unsqueeze(0).expand(k, *obs.shape).clone()
            self._data_target = target.unsqueeze(0).expand(k, *target.shape).clone()
        assert self._data_target is not None
        slot = self.num_updates % k
        self._data_obs[slot] = obs
        self._data_target[slot] = target
        self._data_filled = min(self._data_filled + 1, k)
        n = self._data_filled
        return self._data_obs[:n].flatten(0, 1), self._data_target[:n].flatten(0, 1)


def teacher_config(cfg: TaskConfig) -> TaskConfig:
    """The resolved config of the run the distillation's teacher checkpoint comes from."""
    from warpquad.training.checkpoint import checkpoint_config, load_checkpoint

    path = Path(cfg.distillation.teacher)
    return checkpoint_config(path, load_checkpoint(path))


def rsl_rl_train_cfg(cfg: TaskConfig) -> dict:
    """The rsl-rl 5.x runner configuration of a task: PPO, or Distillation with a teacher."""
    p = cfg.ppo
    actor_groups = ["policy", "camera"] if cfg.has_camera else ["policy"]
    common = {"num_steps_per_env": cfg.runner.num_steps_per_env, "save_interval": cfg.runner.save_interval}
    d = cfg.distillation
    if d.teacher is not None:
        teacher = teacher_config(cfg)
        if teacher.has_camera:
            raise ConfigError(f"distillation.teacher {d.teacher}: the teacher must be a state policy (no camera)")
        return {
            **common,
            "obs_groups": {"student": actor_groups, "teacher": ["critic"]},
            "algorithm": {
                "class_name": Distill,
                "num_learning_epochs": d.num_learning_epochs,
                "gradient_length": d.gradient_length,
                "learning_rate": d.learning_rate,
                "max_grad_norm": d.max_grad_norm,
                "loss_type": d.loss_type,
                "num_mini_batches": d.num_mini_batches,
                "teacher_iterations": d.teacher_iterations,
                "dataset_rollouts": d.dataset_rollouts,
            },
            "student": _actor_cfg(cfg),
            "teacher": _actor_cfg(teacher),
        }
    return {
        **common,
        "obs_groups": {"actor": actor_groups, "critic": ["critic"]},
        "algorithm": {
            # a CNN actor takes rsl-rl's update under LeanPPO too, so the auxiliary loss comes first
            "class_name": StatePredictionPPO if p.aux_state_epochs else LeanPPO if p.lean_update else "PPO",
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
            **({"aux_state_epochs": p.aux_state_epochs} if p.aux_state_epochs else {}),
            **(
                {"compile_loss": p.compile_loss, "graph_update": p.graph_update, "beta_floor": p.beta_floor}
                if p.lean_update and not p.aux_state_epochs
                else {}
            ),
        },
        "actor": _actor_cfg(cfg),
        "critic": _critic_cfg(cfg),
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
        runner = Runner(env, rsl_rl_train_cfg(cfg), log_dir=None, device=device)
    if cfg.has_camera and torch.device(device).type == "cpu":
        frames_channels_last(runner.alg)
    return runner


def frames_channels_last(alg: Any) -> None:
    """Keep the actor's convolutions and the stored frames in channels-last memory (each pixel's
    k frames side by side), where oneDNN's CPU convolutions run faster: race_circle_camera's update
    1.22x (BENCHMARKS.md, issue 24). The values, their shapes and the checkpoints are unchanged.
    The minibatch gather keeps the stored layout, so the update's convolutions get it as well."""
    model = alg.student if isinstance(alg, Distillation) else alg.actor
    for cnn in model.cnns.values():
        cnn.to(memory_format=torch.channels_last)
    stored = alg.storage.observations
    for key in list(stored.keys()):
        buf = stored[key]
        if buf.dim() == 5:  # steps x envs x C x H x W: the same shape over (steps, envs, H, W, C) memory
            stored[key] = buf.permute(0, 1, 3, 4, 2).contiguous().permute(0, 1, 4, 2, 3)
