"""PPO with rsl-rl's losses and less work per minibatch, for the small MLP policies of warpquad.

On two CPU cores rsl-rl's update runs its 64x64 networks at 6-7% of the measured matmul peak
(BENCHMARKS.md, issue 22): the time goes to per-minibatch work around the networks. `LeanPPO`
computes the same losses, with the same minibatch draw (one `randperm` reused by every epoch),
the same adaptive learning rate, clipping and normaliser update, and skips what does not change
the result:

- the observations are concatenated and normalised once per update (the normaliser moves only
  after the epochs), then minibatches index plain tensors instead of TensorDicts;
- no action is sampled: rsl-rl's update draws one per sample and throws it away (for a Beta that
  is a Dirichlet draw); so the torch RNG stream of later rollouts differs from rsl-rl's;
- the Beta and Gaussian log-probability, entropy and KL are written out in closed form, and the
  old distribution's terms of the KL are computed once per update, not once per minibatch;
- the losses are summed on the device and read once per update.

Anything else (a CNN or recurrent model, RND, symmetry, mixed precision) takes rsl-rl's update.
"""

from __future__ import annotations

import math

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.modules.distribution import BetaDistribution, GaussianDistribution
from torch import nn
from torch.nn import functional as F

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def _log_beta_fn(alpha: torch.Tensor, beta: torch.Tensor) -> torch.Tensor:
    """log B(alpha, beta)."""
    return torch.lgamma(alpha) + torch.lgamma(beta) - torch.lgamma(alpha + beta)


def beta_old_terms(alpha: torch.Tensor, beta: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The terms of KL(old || new) between Betas that depend on the old distribution only."""
    digammas = torch.digamma(alpha), torch.digamma(beta), torch.digamma(alpha + beta)
    return alpha, beta, _log_beta_fn(alpha, beta), *digammas


def beta_terms(
    raw: torch.Tensor, actions: torch.Tensor, old: tuple[torch.Tensor, ...], scale: float, offset: float
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Log-probability of `actions`, entropy and KL(old || new), each summed over the action
    dimensions, of rsl-rl's Beta head: alpha, beta = softplus(raw) + 1 and actions in
    [offset, offset + scale]."""
    alpha = F.softplus(raw[..., 0, :]) + 1.0
    beta = F.softplus(raw[..., 1, :]) + 1.0
    log_b = _log_beta_fn(alpha, beta)
    x = ((actions - offset) / scale).clamp(1e-6, 1.0 - 1e-6)
    log_prob = ((alpha - 1.0) * torch.log(x) + (beta - 1.0) * torch.log1p(-x) - log_b).sum(-1) - x.shape[-1] * math.log(
        scale
    )
    total = alpha + beta
    entropy = (
        log_b
        - (alpha - 1.0) * torch.digamma(alpha)
        - (beta - 1.0) * torch.digamma(beta)
        + (total - 2.0) * torch.digamma(total)
    ).sum(-1)
    a0, b0, log_b0, dg_a0, dg_b0, dg_t0 = old
    with torch.no_grad():
        kl = (log_b - log_b0 + (a0 - alpha) * dg_a0 + (b0 - beta) * dg_b0 + (total - a0 - b0) * dg_t0).sum(-1)
    return log_prob, entropy, kl


def gaussian_terms(
    mean: torch.Tensor, std: torch.Tensor, actions: torch.Tensor, old: tuple[torch.Tensor, ...]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Log-probability, entropy and KL(old || new) of a diagonal Gaussian, summed over the action
    dimensions (`std` is one value per dimension, as rsl-rl's state-independent std)."""
    log_std = torch.log(std)
    log_prob = (-0.5 * ((actions - mean) / std).square() - log_std - _HALF_LOG_2PI).sum(-1)
    entropy = (0.5 + _HALF_LOG_2PI + log_std).sum(-1).expand(mean.shape[0])
    old_mean, old_std = old
    with torch.no_grad():
        spread = (old_std.square() + (old_mean - mean).square()) / (2.0 * std.square())
        kl = (log_std - torch.log(old_std) + spread - 0.5).sum(-1)
    return log_prob, entropy, kl


def gaussian_std(dist: GaussianDistribution) -> torch.Tensor:
    """The std of rsl-rl's Gaussian head, clamped as its `update` clamps it."""
    if dist.std_type == "scalar":
        return dist.std_param.clamp(dist.std_range[0], dist.std_range[1])
    return torch.exp(dist.log_std_param.clamp(dist.log_std_range[0], dist.log_std_range[1]))


class LeanPPO(PPO):
    """rsl-rl's PPO whose update does less per minibatch (module docstring); same losses."""

    def _lean(self) -> bool:
        actor, critic = self._raw_actor, self._raw_critic
        return (
            type(actor) is MLPModel
            and type(critic) is MLPModel
            and isinstance(actor.distribution, (BetaDistribution, GaussianDistribution))
            and critic.distribution is None
            and self.rnd is None
            and self.symmetry is None
            and not self.use_mixed_precision
        )

    def update(self) -> dict[str, float]:
        if not self._lean():
            return super().update()
        actor, critic, st = self._raw_actor, self._raw_critic, self.storage
        dist = actor.distribution
        n = st.num_envs * st.num_transitions_per_env
        indices = torch.randperm(n, requires_grad=False, device=self.device)  # as the storage's generator
        obs = st.observations.flatten(0, 1)
        with torch.no_grad():
            actor_in, critic_in = actor.get_latent(obs), critic.get_latent(obs)  # once, not per minibatch
            old_params = tuple(p.flatten(0, 1) for p in st.distribution_params)
            old = beta_old_terms(*old_params) if isinstance(dist, BetaDistribution) else old_params
        actions = st.actions.flatten(0, 1)
        old_values = st.values.flatten(0, 1)
        returns = st.returns.flatten(0, 1)
        old_log_prob = st.actions_log_prob.flatten(0, 1).squeeze(-1)
        advantages_all = st.advantages.flatten(0, 1).squeeze(-1)
        sums = torch.zeros(3, device=self.device)  # value, surrogate, entropy

        for _ in range(self.num_learning_epochs):
            for i in range(self.num_mini_batches):
                idx = indices[i * n // self.num_mini_batches : (i + 1) * n // self.num_mini_batches]
                advantages = advantages_all[idx]
                if self.normalize_advantage_per_mini_batch and advantages.numel() > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                out = actor.mlp(actor_in[idx])
                old_b = tuple(t[idx] for t in old)
                if isinstance(dist, BetaDistribution):
                    log_prob, entropy, kl = beta_terms(out, actions[idx], old_b, dist._range_scale, dist._range_offset)
                else:
                    log_prob, entropy, kl = gaussian_terms(out, gaussian_std(dist), actions[idx], old_b)
                values = critic.mlp(critic_in[idx])

                if self.desired_kl is not None and self.schedule == "adaptive":
                    self._adapt_learning_rate(kl.mean())

                ratio = torch.exp(log_prob - old_log_prob[idx])
                surrogate_loss = torch.max(
                    -advantages * ratio, -advantages * ratio.clamp(1.0 - self.clip_param, 1.0 + self.clip_param)
                ).mean()
                v_old, ret = old_values[idx], returns[idx]
                if self.use_clipped_value_loss:
                    v_clipped = v_old + (values - v_old).clamp(-self.clip_param, self.clip_param)
                    value_loss = torch.max((values - ret).square(), (v_clipped - ret).square()).mean()
                else:
                    value_loss = (ret - values).square().mean()
                entropy_mean = entropy.mean()
                loss = surrogate_loss + self.value_loss_coef * value_loss - self.entropy_coef * entropy_mean

                self.optimizer.zero_grad()
                loss.backward()
                if self.is_multi_gpu:
                    self.reduce_parameters()
                nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
                nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
                self.optimizer.step()
                sums += torch.stack([value_loss.detach(), surrogate_loss.detach(), entropy_mean.detach()])

        self.actor.update_normalization(obs)  # type: ignore[arg-type]
        self.critic.update_normalization(obs)  # type: ignore[arg-type]
        self.storage.clear()
        value, surrogate, entropy = (sums / (self.num_learning_epochs * self.num_mini_batches)).tolist()
        return {"value": value, "surrogate": surrogate, "entropy": entropy}

    def _adapt_learning_rate(self, kl_mean: torch.Tensor) -> None:
        """rsl-rl's adaptive schedule: shrink the step when the KL overshoots, grow it when it undershoots."""
        if self.is_multi_gpu:
            torch.distributed.all_reduce(kl_mean, op=torch.distributed.ReduceOp.SUM)
            kl_mean /= self.gpu_world_size
        if self.gpu_global_rank == 0:
            if kl_mean > self.desired_kl * 2.0:
                self.learning_rate = max(1e-5, self.learning_rate / 1.5)
            elif self.desired_kl / 2.0 > kl_mean > 0.0:
                self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        if self.is_multi_gpu:
            lr = torch.tensor(self.learning_rate, device=self.device)
            torch.distributed.broadcast(lr, src=0)
            self.learning_rate = lr.item()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate
