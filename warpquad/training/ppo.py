"""PPO with rsl-rl's losses and less work per minibatch, for the small MLP policies of warpquad.

On two CPU cores rsl-rl's update runs its 64x64 networks at 6-7% of the measured matmul peak
(BENCHMARKS.md, issue 22): the time goes to per-minibatch work around the networks. `LeanPPO`
computes the same losses, with the same minibatch draw (one `randperm` reused by every epoch),
the same adaptive learning rate, clipping and normaliser update, and skips what does not change
the result:

- the observations are concatenated and normalised once per update (the normaliser moves only
  after the epochs), and every tensor is gathered once in the order of the update's permutation,
  which every epoch reuses: a minibatch is a contiguous slice, not a TensorDict gather;
- no action is sampled: rsl-rl's update draws one per sample and throws it away (for a Beta that
  is a Dirichlet draw); so the torch RNG stream of later rollouts differs from rsl-rl's;
- the Beta and Gaussian log-probability, entropy and KL are written out in closed form, and the
  old distribution's terms of the KL are computed once per update, not once per minibatch;
- the losses are summed on the device and read once per update;
- optionally (`ppo.compile_loss`), each minibatch's loss is one `torch.compile`d function.

Anything else (a CNN or recurrent model, RND, symmetry, mixed precision) takes rsl-rl's update.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import NamedTuple

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.modules.distribution import BetaDistribution, GaussianDistribution
from torch import nn
from torch.nn import functional as F

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


def _log_beta_fn(
    alpha: torch.Tensor, beta: torch.Tensor, lgamma: Callable[[torch.Tensor], torch.Tensor] = torch.lgamma
) -> torch.Tensor:
    """log B(alpha, beta)."""
    return lgamma(alpha) + lgamma(beta) - lgamma(alpha + beta)


# lgamma and digamma for x >= 1 (rsl-rl's Beta parameters are softplus + 1) in plain arithmetic and
# logs: shifted up by 6, then Stirling's series, within 1e-8 of torch's in float64. Inductor fuses
# and vectorises these, where torch's special functions (and their derivatives, which need the
# trigamma) compile to scalar calls: the Beta terms of a 6,144-sample minibatch, forward and
# backward, 1.3 ms instead of 3.7 ms on 2 CPU cores. Autograd differentiates the series itself.
def lgamma_ge1(x: torch.Tensor) -> torch.Tensor:
    """log Gamma(x) for x >= 1."""
    z = x + 6.0
    r = 1.0 / z
    r2 = r * r
    stirling = (z - 0.5) * torch.log(z) - z + _HALF_LOG_2PI + r * (1.0 / 12.0 - r2 * (1.0 / 360.0 - r2 / 1260.0))
    # log Gamma(x) = log Gamma(x + 6) - log(x (x+1) ... (x+5)), in two products that cannot overflow
    return stirling - torch.log(x * (x + 1.0) * (x + 2.0)) - torch.log((x + 3.0) * (x + 4.0) * (x + 5.0))


def digamma_ge1(x: torch.Tensor) -> torch.Tensor:
    """psi(x) for x >= 1."""
    z = x + 6.0
    r = 1.0 / z
    r2 = r * r
    shift = 1.0 / x + 1.0 / (x + 1.0) + 1.0 / (x + 2.0) + 1.0 / (x + 3.0) + 1.0 / (x + 4.0) + 1.0 / (x + 5.0)
    return torch.log(z) - 0.5 * r - r2 * (1.0 / 12.0 - r2 * (1.0 / 120.0 - r2 / 252.0)) - shift


def beta_old_terms(alpha: torch.Tensor, beta: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The terms of KL(old || new) between Betas that depend on the old distribution only."""
    digammas = torch.digamma(alpha), torch.digamma(beta), torch.digamma(alpha + beta)
    return alpha, beta, _log_beta_fn(alpha, beta), *digammas


def beta_terms(
    raw: torch.Tensor,
    actions: torch.Tensor,
    old: tuple[torch.Tensor, ...],
    scale: float,
    offset: float,
    series: bool = False,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Log-probability of `actions`, entropy and KL(old || new), each summed over the action
    dimensions, of rsl-rl's Beta head: alpha, beta = softplus(raw) + 1 and actions in
    [offset, offset + scale]. `series`: lgamma and digamma by `lgamma_ge1` / `digamma_ge1`
    (for a compiled loss), else torch's."""
    lgamma, digamma = (lgamma_ge1, digamma_ge1) if series else (torch.lgamma, torch.digamma)
    alpha = F.softplus(raw[..., 0, :]) + 1.0
    beta = F.softplus(raw[..., 1, :]) + 1.0
    log_b = _log_beta_fn(alpha, beta, lgamma)
    x = ((actions - offset) / scale).clamp(1e-6, 1.0 - 1e-6)
    log_prob = ((alpha - 1.0) * torch.log(x) + (beta - 1.0) * torch.log1p(-x) - log_b).sum(-1) - x.shape[-1] * math.log(
        scale
    )
    total = alpha + beta
    entropy = (
        log_b - (alpha - 1.0) * digamma(alpha) - (beta - 1.0) * digamma(beta) + (total - 2.0) * digamma(total)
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


class LossHyper(NamedTuple):
    """The constants of one minibatch's PPO loss (a NamedTuple, so a compiled loss guards on them)."""

    clip: float
    value_coef: float
    entropy_coef: float
    clipped_value: bool
    normalize_advantage: bool
    beta_scale: float
    beta_offset: float
    series_gamma: bool


def minibatch_loss(
    actor_mlp: nn.Module,
    critic_mlp: nn.Module,
    actor_in: torch.Tensor,
    critic_in: torch.Tensor,
    actions: torch.Tensor,
    old: tuple[torch.Tensor, ...],
    std: torch.Tensor | None,
    advantages: torch.Tensor,
    old_log_prob: torch.Tensor,
    old_values: torch.Tensor,
    returns: torch.Tensor,
    h: LossHyper,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """rsl-rl's PPO loss of one minibatch: (loss, value loss, surrogate loss, mean entropy, mean
    KL(old || new)). A Beta head when `std` is None, else a Gaussian with that std. One function
    from the networks' inputs to the loss, so that `torch.compile` can fuse all of it."""
    if h.normalize_advantage and advantages.numel() > 1:
        advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    out = actor_mlp(actor_in)
    if std is None:
        log_prob, entropy, kl = beta_terms(out, actions, old, h.beta_scale, h.beta_offset, h.series_gamma)
    else:
        log_prob, entropy, kl = gaussian_terms(out, std, actions, old)
    values = critic_mlp(critic_in)
    ratio = torch.exp(log_prob - old_log_prob)
    surrogate_loss = torch.max(-advantages * ratio, -advantages * ratio.clamp(1.0 - h.clip, 1.0 + h.clip)).mean()
    if h.clipped_value:
        v_clipped = old_values + (values - old_values).clamp(-h.clip, h.clip)
        value_loss = torch.max((values - returns).square(), (v_clipped - returns).square()).mean()
    else:
        value_loss = (returns - values).square().mean()
    entropy_mean = entropy.mean()
    loss = surrogate_loss + h.value_coef * value_loss - h.entropy_coef * entropy_mean
    return loss, value_loss, surrogate_loss, entropy_mean, kl.mean()


@functools.cache
def compiled_minibatch_loss() -> Callable[..., tuple[torch.Tensor, ...]]:
    """`minibatch_loss` through torch.compile, made once per process (dynamo recompiles it for a
    new minibatch size or network on its own)."""
    return torch.compile(minibatch_loss, dynamic=False)


class LeanPPO(PPO):
    """rsl-rl's PPO whose update does less per minibatch (module docstring); same losses.

    `compile_loss` runs each minibatch's loss and its backward through `torch.compile` (inductor):
    the networks, the distribution terms and the losses become a few fused kernels. It compiles on
    the first update (tens of seconds on 2 CPU cores), so it pays on long runs only.
    """

    def __init__(self, *args: object, compile_loss: bool = False, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.set_compile_loss(compile_loss)

    def set_compile_loss(self, on: bool) -> None:
        """Compiled (with the series lgamma / digamma) or eager minibatch loss from the next update."""
        self.compile_loss = on
        self._loss_fn = compiled_minibatch_loss() if on else minibatch_loss
        self._compiled_once = False

    def _minibatch_loss(self, *args: object) -> tuple[torch.Tensor, ...]:
        """The minibatch loss; if compiling it fails (no C++ compiler for inductor, a platform it
        does not support), one line says so and the run goes on with the eager loss."""
        if not self.compile_loss or self._compiled_once:
            return self._loss_fn(*args)
        try:
            out = self._loss_fn(*args)
        except Exception as e:  # the eager call below raises any bug of the loss itself
            reason = (str(e).strip().splitlines() or [""])[0][:200]
            print(f"warning: ppo.compile_loss: torch.compile failed ({type(e).__name__}: {reason}); eager loss instead")
            self.set_compile_loss(False)
            return self._loss_fn(*args)
        self._compiled_once = True
        return out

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
        beta = isinstance(dist, BetaDistribution)
        n = st.num_envs * st.num_transitions_per_env
        indices = torch.randperm(n, requires_grad=False, device=self.device)  # as the storage's generator
        obs = st.observations.flatten(0, 1)
        with torch.no_grad():
            actor_in, critic_in = actor.get_latent(obs), critic.get_latent(obs)  # once, not per minibatch
            old_params = tuple(p.flatten(0, 1) for p in st.distribution_params)
            old = beta_old_terms(*old_params) if beta else old_params
            # Every epoch draws its minibatches from the same permutation: gather each tensor in
            # that order once, and a minibatch is a contiguous slice (no gather per minibatch).
            actor_in, critic_in = actor_in[indices], critic_in[indices]
            old = tuple(t[indices] for t in old)
        actions = st.actions.flatten(0, 1)[indices]
        old_values = st.values.flatten(0, 1)[indices]
        returns = st.returns.flatten(0, 1)[indices]
        old_log_prob = st.actions_log_prob.flatten(0, 1).squeeze(-1)[indices]
        advantages_all = st.advantages.flatten(0, 1).squeeze(-1)[indices]
        sums = torch.zeros(3, device=self.device)  # value, surrogate, entropy

        hyper = LossHyper(
            float(self.clip_param),
            float(self.value_loss_coef),
            float(self.entropy_coef),
            bool(self.use_clipped_value_loss),
            bool(self.normalize_advantage_per_mini_batch),
            float(dist._range_scale) if beta else 1.0,
            float(dist._range_offset) if beta else 0.0,
            self.compile_loss,
        )
        for _ in range(self.num_learning_epochs):
            for i in range(self.num_mini_batches):
                idx = slice(i * n // self.num_mini_batches, (i + 1) * n // self.num_mini_batches)
                std = None if beta else gaussian_std(dist)
                loss, value_loss, surrogate_loss, entropy_mean, kl_mean = self._minibatch_loss(
                    actor.mlp, critic.mlp, actor_in[idx], critic_in[idx], actions[idx],
                    tuple(t[idx] for t in old), std, advantages_all[idx], old_log_prob[idx],
                    old_values[idx], returns[idx], hyper,
                )  # fmt: skip
                if self.desired_kl is not None and self.schedule == "adaptive":
                    self._adapt_learning_rate(kl_mean)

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
