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
- optionally (`ppo.compile_loss`), each minibatch's loss is one `torch.compile`d function;
- optionally (`ppo.graph_update`), all the update's gradient steps are one CUDA graph (below).

Anything else (a CNN or recurrent model, RND, symmetry, mixed precision) takes rsl-rl's update.
"""

from __future__ import annotations

import functools
import math
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.modules.distribution import BetaDistribution, GaussianDistribution
from torch import nn
from torch.nn import functional as F

from warpquad.errors import ConfigError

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
    beta_floor: float | None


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
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """rsl-rl's PPO loss of one minibatch: (loss, value loss, surrogate loss, mean entropy, mean
    KL(old || new), Beta floor penalty). A Beta head when `std` is None, else a Gaussian with that
    std. One function from the networks' inputs to the loss, so that `torch.compile` can fuse all
    of it."""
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
    if std is None and h.beta_floor is not None:  # ppo.beta_floor: no dimension drifts to the flat uniform
        floor_loss = (h.beta_floor - out.amax(dim=-2)).clamp_min(0.0).square().sum(-1).mean()
        loss = loss + floor_loss
    else:
        floor_loss = torch.zeros((), device=loss.device)
    return loss, value_loss, surrogate_loss, entropy_mean, kl.mean(), floor_loss


@functools.cache
def compiled_minibatch_loss() -> Callable[..., tuple[torch.Tensor, ...]]:
    """`minibatch_loss` through torch.compile, made once per process (dynamo recompiles it for a
    new minibatch size or network on its own)."""
    return torch.compile(minibatch_loss, dynamic=False)


class Samples(NamedTuple):
    """An update's per-sample tensors, one row per stored transition (first dimension)."""

    actor_in: torch.Tensor
    critic_in: torch.Tensor
    actions: torch.Tensor
    old: tuple[torch.Tensor, ...]
    advantages: torch.Tensor
    old_log_prob: torch.Tensor
    old_values: torch.Tensor
    returns: torch.Tensor

    def map(self, fn: Callable[[torch.Tensor], torch.Tensor]) -> Samples:
        """`fn` of every tensor (the old distribution's terms one by one)."""
        return Samples(*(tuple(fn(t) for t in f) if isinstance(f, tuple) else fn(f) for f in self))

    def tensors(self) -> list[torch.Tensor]:
        return [t for f in self for t in (f if isinstance(f, tuple) else (f,))]


# ----------------------------------------------------------------------------------------------
# The graph-captured update (`ppo.graph_update`)
#
# On a GPU the update is launch-bound: race_random_plane's 80 gradient steps of 128x128 MLPs take
# 6.6 ms each while the arithmetic is a small fraction of that. With `graph_update` the steps of
# the whole update (forward, loss, backward, clipping, Adam, the adaptive learning rate) are
# captured once into a `torch.cuda.CUDAGraph` and replayed at every update. A capture must not
# sync with the host and must read and write fixed addresses, hence:
# - the learning rate is a device tensor that a device-side copy of rsl-rl's rule updates in place
#   (`adapt_learning_rate_`) and that Adam (capturable=True) reads; it is read back to the host
#   float `learning_rate` once per update;
# - the per-sample tensors are gathered in the permutation's order, outside the graph, into
#   buffers allocated once per update size (`Samples`), and a minibatch is a fixed slice of them;
# - the first update with a given set of baked-in constants (`_graph_key`) runs the same steps
#   eagerly on a side stream: that is the warm-up torch's capture needs (lazy initialisation,
#   Adam's state, a compiled loss's compilation), and it is a real update, so the training is the
#   eager one's; the next update captures and replays, the ones after replay.
# On the CPU the same steps run eagerly (no capture), with a non-foreach Adam that reads the same
# float64 learning-rate tensor: the same arithmetic as the eager update, bit for bit.


def adapt_learning_rate_(lr: torch.Tensor, kl: torch.Tensor, desired_kl: float) -> None:
    """rsl-rl's adaptive rule (`LeanPPO._adapt_learning_rate`) on the device, in place: shrink the
    step by 1.5 (not below 1e-5) when the KL overshoots twice `desired_kl`, grow it by 1.5 (not
    above 1e-2) when the KL is positive and under half of it. The comparisons are the host rule's
    (a float32 KL against Python floats), and a float64 `lr` divides and multiplies as the host's
    floats do, so both rules give the same sequence."""
    shrink = (lr / 1.5).clamp_min(1e-5)
    grow = (lr * 1.5).clamp_max(1e-2)
    lr.copy_(torch.where(kl > desired_kl * 2.0, shrink, torch.where((kl < desired_kl / 2.0) & (kl > 0.0), grow, lr)))


_GROUP_FLAGS = ("capturable", "foreach", "fused")
_ADAM_KEYS = ("betas", "eps", "weight_decay", "amsgrad", "maximize", "decoupled_weight_decay")


def _portable_state(state: dict[str, Any], lr: float) -> dict[str, Any]:
    """An optimizer state as rsl-rl's own Adam writes it (the float `lr`, not capturable, the step
    counts on the CPU), so that an eager run, or rsl-rl's PPO, loads it."""
    for group in state["param_groups"]:
        group.update(lr=lr, capturable=False, foreach=None, fused=None)
    state["state"] = {
        k: {**v, "step": v["step"].detach().to("cpu", torch.float32)} if torch.is_tensor(v.get("step")) else v
        for k, v in state["state"].items()
    }
    return state


def install_lr_tensor(
    optimizer: torch.optim.Optimizer, lr: torch.Tensor, host_lr: Callable[[], float], on_load: Callable[[float], None]
) -> None:
    """Keep the tensor `lr` in every param group of `optimizer` across checkpoints: saved portably
    with the float `host_lr()`; loaded with this optimizer's own flags (a capturable Adam moves the
    step counts to the device), the saved float handed to `on_load` and `lr` put back."""
    own = [{k: g[k] for k in _GROUP_FLAGS} for g in optimizer.param_groups]

    def after_save(opt: torch.optim.Optimizer, state: dict[str, Any]) -> dict[str, Any]:
        return _portable_state(state, host_lr())

    def before_load(opt: torch.optim.Optimizer, state: dict[str, Any]) -> dict[str, Any]:
        groups = [{**g, "lr": float(g["lr"]), **flags} for g, flags in zip(state["param_groups"], own, strict=True)]
        return {**state, "param_groups": groups}

    def after_load(opt: torch.optim.Optimizer) -> None:
        on_load(float(opt.param_groups[0]["lr"]))
        for group in opt.param_groups:
            group["lr"] = lr

    optimizer.register_state_dict_post_hook(after_save)
    optimizer.register_load_state_dict_pre_hook(before_load)
    optimizer.register_load_state_dict_post_hook(after_load)


def graph_optimizer(old: torch.optim.Optimizer, lr: torch.Tensor, capturable: bool) -> torch.optim.Adam:
    """rsl-rl's Adam (its groups and hyperparameters) reading the tensor `lr`: capturable on CUDA;
    on the CPU (where torch has no capturable Adam) the single-tensor Adam, which takes a tensor lr."""
    if type(old) is not torch.optim.Adam:
        raise ConfigError(f"ppo.graph_update: needs rsl-rl's Adam optimizer, got {type(old).__name__}")
    groups = [{"params": g["params"], **{k: g[k] for k in _ADAM_KEYS if k in g}} for g in old.param_groups]
    new = torch.optim.Adam(groups, lr=lr, capturable=capturable, foreach=None if capturable else False)
    for group in new.param_groups:
        group["lr"] = lr  # one tensor for all groups, written by the rule
    return new


def eager_optimizer(old: torch.optim.Optimizer, lr: float) -> torch.optim.Adam:
    """rsl-rl's own Adam (a float lr, torch's default implementation) over `old`'s groups."""
    groups = [{"params": g["params"], **{k: g[k] for k in _ADAM_KEYS if k in g}} for g in old.param_groups]
    return torch.optim.Adam(groups, lr=lr)


class LeanPPO(PPO):
    """rsl-rl's PPO whose update does less per minibatch (module docstring); same losses.

    `compile_loss` runs each minibatch's loss and its backward through `torch.compile` (inductor):
    the networks, the distribution terms and the losses become a few fused kernels. It compiles on
    the first update (tens of seconds on 2 CPU cores), so it pays on long runs only.

    `graph_update` runs all the update's gradient steps as one CUDA graph (the section above
    `adapt_learning_rate_`); on the CPU the same steps run eagerly. It composes with
    `compile_loss`: the loss compiles in the eager warm-up update, and the graph captures it.
    Multi-GPU training (torchrun) keeps the eager update: its gradient all-reduce is not captured.
    """

    def __init__(
        self,
        *args: object,
        compile_loss: bool = False,
        graph_update: bool = False,
        beta_floor: float | None = None,
        **kwargs: object,
    ) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        self.beta_floor = beta_floor
        self.set_compile_loss(compile_loss)
        # `capture`: replay a CUDA graph (graph_update on CUDA); False runs the same steps eagerly.
        self.graph_update = self.capture = False
        self._static: tuple[tuple, Samples, torch.Tensor] | None = None  # (shapes, buffers, loss sums)
        self._reset_graph()
        self.set_graph_update(graph_update)

    def set_compile_loss(self, on: bool) -> None:
        """Compiled (with the series lgamma / digamma) or eager minibatch loss from the next update."""
        self.compile_loss = on
        self._loss_fn = compiled_minibatch_loss() if on else minibatch_loss
        self._compiled_once = False

    def set_graph_update(self, on: bool) -> None:
        """The graph-captured update (CUDA; the same steps eagerly on the CPU) or the eager one from
        the next update. Rebuilds the optimizer (its state carried over): a capturable Adam reading
        a device learning rate, or rsl-rl's Adam with a float one."""
        on = on and not self.is_multi_gpu  # the gradient all-reduce is not captured: eager steps
        if on == self.graph_update:
            return
        state = self.optimizer.state_dict()  # portable (float lr) if it was a graph optimizer
        if on:
            cuda = torch.device(self.device).type == "cuda"
            self._lr = torch.tensor(float(self.learning_rate), dtype=torch.float64, device=self.device)
            # Adam's capturable foreach path wants the lr in the parameters' dtype; on the CPU the
            # float64 tensor itself gives the eager update's double-precision step size.
            self._adam_lr = self._lr.float() if cuda else self._lr
            optimizer = graph_optimizer(self.optimizer, self._adam_lr, capturable=cuda)
            install_lr_tensor(optimizer, self._adam_lr, lambda: float(self.learning_rate), self._loaded_lr)
        else:
            optimizer = eager_optimizer(self.optimizer, float(self.learning_rate))
        self.optimizer = optimizer
        self.optimizer.load_state_dict(state)
        self.graph_update = on
        self.capture = on and torch.device(self.device).type == "cuda"
        self._reset_graph()

    def _loaded_lr(self, lr: float) -> None:
        """After the graph optimizer loads a state: its learning rate, and a new capture (Adam's
        state tensors are new objects, at new addresses)."""
        self.learning_rate = lr
        self._lr.fill_(lr)
        self._adam_lr.copy_(self._lr)
        self._reset_graph()

    def _reset_graph(self) -> None:
        self._graph: torch.cuda.CUDAGraph | None = None
        self._warm_key: tuple | None = None

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        out = super().load(loaded_dict, load_cfg, strict)
        if self.graph_update:  # rsl-rl reads the optimizer's lr, here the device tensor
            self.learning_rate = float(self._lr) if isinstance(self.learning_rate, torch.Tensor) else self.learning_rate
        return out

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

    def _hyper(self, beta: bool) -> LossHyper:
        dist = self._raw_actor.distribution
        return LossHyper(
            float(self.clip_param),
            float(self.value_loss_coef),
            float(self.entropy_coef),
            bool(self.use_clipped_value_loss),
            bool(self.normalize_advantage_per_mini_batch),
            float(dist._range_scale) if beta else 1.0,
            float(dist._range_offset) if beta else 0.0,
            self.compile_loss,
            self.beta_floor if beta else None,
        )

    def update(self) -> dict[str, float]:
        if not self._lean():
            return super().update()
        actor, critic, st = self._raw_actor, self._raw_critic, self.storage
        beta = isinstance(actor.distribution, BetaDistribution)
        n = st.num_envs * st.num_transitions_per_env
        indices = torch.randperm(n, requires_grad=False, device=self.device)  # as the storage's generator
        obs = st.observations.flatten(0, 1)
        with torch.no_grad():
            old_params = tuple(p.flatten(0, 1) for p in st.distribution_params)
            samples = Samples(
                actor.get_latent(obs),  # once, not per minibatch
                critic.get_latent(obs),
                st.actions.flatten(0, 1),
                beta_old_terms(*old_params) if beta else old_params,
                st.advantages.flatten(0, 1).squeeze(-1),
                st.actions_log_prob.flatten(0, 1).squeeze(-1),
                st.values.flatten(0, 1),
                st.returns.flatten(0, 1),
            )
        hyper = self._hyper(beta)
        if self.graph_update:
            sums = self._graph_steps(samples, indices, hyper, beta)
        else:
            # Every epoch draws its minibatches from the same permutation: gather each tensor in
            # that order once, and a minibatch is a contiguous slice (no gather per minibatch).
            sums = torch.zeros(4, device=self.device)  # value, surrogate, entropy, beta floor
            self._gradient_steps(samples.map(lambda t: t[indices]), sums, hyper, beta, device_lr=False)

        self.actor.update_normalization(obs)  # type: ignore[arg-type]
        self.critic.update_normalization(obs)  # type: ignore[arg-type]
        self.storage.clear()
        value, surrogate, entropy, floor = (sums / (self.num_learning_epochs * self.num_mini_batches)).tolist()
        if self.graph_update:
            self.learning_rate = float(self._lr)
        losses = {"value": value, "surrogate": surrogate, "entropy": entropy}
        return {**losses, "beta_floor": floor} if hyper.beta_floor is not None else losses

    def _gradient_steps(
        self, batch: Samples, sums: torch.Tensor, hyper: LossHyper, beta: bool, device_lr: bool
    ) -> None:
        """All epochs x minibatches on `batch`, the losses summed into `sums`. `device_lr`: the
        learning-rate rule on the device (`adapt_learning_rate_`), so nothing reads a tensor on
        the host: the region a CUDA graph captures; else rsl-rl's host rule (the eager update)."""
        actor, critic = self._raw_actor, self._raw_critic
        dist = actor.distribution
        n = batch.actions.shape[0]
        adaptive = self.desired_kl is not None and self.schedule == "adaptive"
        sums.zero_()
        for _ in range(self.num_learning_epochs):
            for i in range(self.num_mini_batches):
                idx = slice(i * n // self.num_mini_batches, (i + 1) * n // self.num_mini_batches)
                mb = batch.map(lambda t: t[idx])  # noqa: B023 (used at once)
                std = None if beta else gaussian_std(dist)
                loss, value_loss, surrogate_loss, entropy_mean, kl_mean, floor_loss = self._minibatch_loss(
                    actor.mlp, critic.mlp, mb.actor_in, mb.critic_in, mb.actions, mb.old, std,
                    mb.advantages, mb.old_log_prob, mb.old_values, mb.returns, hyper,
                )  # fmt: skip
                if adaptive and device_lr:
                    adapt_learning_rate_(self._lr, kl_mean, self.desired_kl)
                    self._adam_lr.copy_(self._lr)  # Adam's float32 copy on CUDA (on the CPU, itself: a no-op)
                elif adaptive:
                    self._adapt_learning_rate(kl_mean)
                self.optimizer.zero_grad(set_to_none=True)  # a capture's backward allocates the grads in its pool
                loss.backward()
                if self.is_multi_gpu:  # eager steps only: set_graph_update keeps a multi-GPU run eager
                    self.reduce_parameters()
                nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
                nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
                self.optimizer.step()
                sums += torch.stack([value_loss, surrogate_loss, entropy_mean, floor_loss]).detach()

    def _static_buffers(self, samples: Samples) -> tuple[Samples, torch.Tensor]:
        """The update's buffers at fixed addresses, allocated again only for new sizes."""
        shapes = tuple((t.shape, t.dtype) for t in samples.tensors())
        if self._static is None or self._static[0] != shapes:
            self._static = (shapes, samples.map(torch.empty_like), torch.zeros(4, device=self.device))
            self._reset_graph()
        return self._static[1], self._static[2]

    def _graph_key(self, batch: Samples, hyper: LossHyper, beta: bool) -> tuple:
        """What a captured graph bakes in besides its buffers' addresses: a change recaptures."""
        dist = self._raw_actor.distribution
        std = () if beta else (dist.std_type, tuple(dist.std_range), tuple(dist.log_std_range))
        return (
            id(batch), hyper, beta, std, self._loss_fn, self.num_learning_epochs, self.num_mini_batches,
            self.schedule, self.desired_kl, float(self.max_grad_norm), id(self.optimizer),
        )  # fmt: skip

    def _graph_steps(self, samples: Samples, indices: torch.Tensor, hyper: LossHyper, beta: bool) -> torch.Tensor:
        """The update's gradient steps on the static buffers: eagerly on the CPU; on CUDA the warm-up
        (eager, on a side stream), then a capture, then replays. Returns the summed losses."""
        batch, sums = self._static_buffers(samples)
        for buf, src in zip(batch.tensors(), samples.tensors(), strict=True):
            torch.index_select(src, 0, indices, out=buf)
        for group in self.optimizer.param_groups:  # whatever set a float lr, the rule reads the tensor
            group["lr"] = self._adam_lr
        self._lr.fill_(self.learning_rate)
        self._adam_lr.copy_(self._lr)
        if not self.capture:
            self._gradient_steps(batch, sums, hyper, beta, device_lr=True)
            return sums
        key = self._graph_key(batch, hyper, beta)
        if key != self._warm_key:  # new constants: this update is the warm-up, run eagerly
            self._graph = None
            side = torch.cuda.Stream(device=self.device)
            side.wait_stream(torch.cuda.current_stream(self.device))
            with torch.cuda.stream(side), warnings.catch_warnings():
                warnings.filterwarnings("ignore", message=".*capturable=True.*")  # captured from the next update
                self._gradient_steps(batch, sums, hyper, beta, device_lr=True)
            torch.cuda.current_stream(self.device).wait_stream(side)
            self._warm_key = key
            return sums
        if self._graph is None:
            self.optimizer.zero_grad(set_to_none=True)  # the graph's backward allocates the grads in its pool
            graph = torch.cuda.CUDAGraph()
            with torch.cuda.graph(graph):
                self._gradient_steps(batch, sums, hyper, beta, device_lr=True)
            self._graph = graph  # captured, not run: the replay below is this update's steps
        self._graph.replay()
        return sums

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
