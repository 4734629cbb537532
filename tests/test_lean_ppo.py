"""LeanPPO's update against rsl-rl's own PPO.update, from the same rollout, weights and RNG state."""

from __future__ import annotations

import copy
import math

import pytest
import torch
from rsl_rl.algorithms import PPO
from torch.distributions import Beta, Normal, kl_divergence

from warpquad.tasks import load_task_config
from warpquad.training import Trainer
from warpquad.training.ppo import LeanPPO, beta_old_terms, beta_terms, digamma_ge1, gaussian_terms, lgamma_ge1

TINY = ["num_envs=32", "runner.num_steps_per_env=8", "ppo.lean_update=true"]


def snapshot(alg: PPO) -> dict:
    return {
        "actor": copy.deepcopy(alg.actor.state_dict()),
        "critic": copy.deepcopy(alg.critic.state_dict()),
        "optimizer": copy.deepcopy(alg.optimizer.state_dict()),
        "lr": alg.learning_rate,
    }


def _restore(alg: PPO, state: dict, steps: int) -> None:
    alg.actor.load_state_dict(state["actor"])
    alg.critic.load_state_dict(state["critic"])
    alg.optimizer.load_state_dict(state["optimizer"])
    alg.learning_rate = state["lr"]
    for group in alg.optimizer.param_groups:
        group["lr"] = state["lr"]
    alg.storage.step = steps  # clear() only rewinds the cursor: the rollout is still stored


@pytest.mark.parametrize(
    ("task", "extra"),
    [
        ("hover", []),  # Gaussian, scalar std
        ("hover", ["policy.std_type=log", "ppo.use_clipped_value_loss=false"]),
        # Beta, at a fixed step: at the first minibatch old and new policy are equal, and whether the
        # adaptive rule grows the step (KL > 0) is decided by rounding, differently in each code
        ("race_circle", ["ppo.schedule=fixed"]),
        # the same loss through torch.compile (inductor's fused kernels, compiled here once)
        ("race_circle", ["ppo.schedule=fixed", "ppo.compile_loss=true"]),
    ],
)
def test_lean_update_equals_rsl_rl_update(tmp_path, task, extra):
    """Two updates of the same stored rollout: rsl-rl's and the lean one. Same minibatches (the same
    randperm), same losses, same adaptive learning rate, same normaliser: the weights agree to
    float rounding, over 2 updates so that the learning-rate schedule and the normaliser carry.
    race_circle normalises its observations; hover does not."""
    cfg = load_task_config(task, [*TINY, *extra])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    alg = tr.alg
    assert isinstance(alg, LeanPPO) and alg._lean()
    assert alg.compile_loss == cfg.ppo.compile_loss
    tr.collect()
    steps, start = alg.storage.step, snapshot(alg)
    results = []
    for update in (lambda: PPO.update(alg), alg.update):
        _restore(alg, start, steps)
        losses = []
        for k in range(2):  # a second update of the same rollout carries the lr and normaliser on
            alg.storage.step = steps
            torch.manual_seed(k)  # rsl-rl's update also draws discarded actions, which move the RNG
            losses.append(update())
        params = [p.detach().clone() for p in alg.actor.parameters()]
        results.append((losses, params, alg.learning_rate, copy.deepcopy(alg.actor.obs_normalizer.state_dict())))
    (l_ref, p_ref, lr_ref, norm_ref), (l_lean, p_lean, lr_lean, norm_lean) = results
    assert lr_lean == lr_ref
    for a, b in zip(p_ref, p_lean, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)
    for k in norm_ref:
        torch.testing.assert_close(norm_lean[k], norm_ref[k])
    for ref, lean in zip(l_ref, l_lean, strict=True):
        for key in ("value", "surrogate", "entropy"):
            assert lean[key] == pytest.approx(ref[key], rel=1e-4, abs=1e-6), key


def test_closed_form_terms_match_torch_distributions():
    """The Beta and Gaussian log-probability, entropy and KL against torch.distributions."""
    g = torch.Generator().manual_seed(0)
    raw = torch.randn(64, 2, 4, generator=g) * 2.0
    old_raw = raw + 0.3 * torch.randn(64, 2, 4, generator=g)
    alpha, beta = torch.nn.functional.softplus(raw).unbind(-2)
    alpha, beta = alpha + 1.0, beta + 1.0
    a0, b0 = (torch.nn.functional.softplus(old_raw) + 1.0).unbind(-2)
    x = torch.rand(64, 4, generator=g) * 0.98 + 0.01
    actions = x * 2.0 - 1.0  # on (-1, 1)
    ref = Beta(alpha, beta)
    for series in (False, True):  # torch's lgamma / digamma, and the series of the compiled loss
        log_prob, entropy, kl = beta_terms(raw, actions, beta_old_terms(a0, b0), 2.0, -1.0, series)
        torch.testing.assert_close(log_prob, (ref.log_prob(x) - torch.log(torch.tensor(2.0))).sum(-1))
        # the series' entropy sums float32 terms of ~50 that cancel: 1.2e-5 from float64's, torch's 3.7e-6
        torch.testing.assert_close(entropy, ref.entropy().sum(-1), **({"rtol": 1e-5, "atol": 5e-5} if series else {}))
        kl_ref = kl_divergence(Beta(a0, b0), ref).sum(-1)
        torch.testing.assert_close(kl, kl_ref, rtol=1e-4, atol=5e-5 if series else 1e-5)

    mean, old_mean = torch.randn(64, 4, generator=g), torch.randn(64, 4, generator=g)
    std, old_std = torch.rand(4, generator=g) + 0.2, torch.rand(64, 4, generator=g) + 0.2
    log_prob, entropy, kl = gaussian_terms(mean, std, actions, (old_mean, old_std))
    ref = Normal(mean, std)
    torch.testing.assert_close(log_prob, ref.log_prob(actions).sum(-1))
    torch.testing.assert_close(entropy, ref.entropy().sum(-1))
    torch.testing.assert_close(kl, kl_divergence(Normal(old_mean, old_std), ref).sum(-1))


def test_series_gamma_functions_match_torch():
    """lgamma_ge1 / digamma_ge1 and their autograd derivatives (digamma, trigamma) against torch's
    special functions in float64, over the Beta head's range x >= 1 up to 1e6."""
    x = torch.cat(
        [torch.linspace(1.0, 20.0, 20001, dtype=torch.float64), torch.logspace(1.3, 6.0, 500, dtype=torch.float64)]
    )
    x.requires_grad_(True)
    lg, dg = lgamma_ge1(x), digamma_ge1(x)
    ref = torch.lgamma(x.detach())
    assert float(((lg.detach() - ref).abs() / ref.abs().clamp(min=1.0)).max()) < 1e-8
    assert float((dg.detach() - torch.digamma(x.detach())).abs().max()) < 1e-8
    (d_lg,) = torch.autograd.grad(lg.sum(), x)
    (d_dg,) = torch.autograd.grad(dg.sum(), x)
    assert float((d_lg - torch.digamma(x.detach())).abs().max()) < 1e-8
    assert float((d_dg - torch.polygamma(1, x.detach())).abs().max()) < 1e-8
    # float32 at the largest parameter values: finite, as torch's
    big = torch.tensor([1.0e6, 1.0e9], dtype=torch.float32)
    assert torch.isfinite(lgamma_ge1(big)).all() and torch.isfinite(digamma_ge1(big)).all()


def test_compile_failure_falls_back_to_the_eager_loss(tmp_path, monkeypatch, capsys):
    """Where torch.compile cannot build the loss (no C++ compiler for inductor, say), the update
    says so in one line and goes on with the eager loss, and stays eager after."""
    import warpquad.training.ppo as ppo

    def broken(*args):
        raise RuntimeError("InductorError: no working C++ compiler found\nmore detail")

    monkeypatch.setattr(ppo, "compiled_minibatch_loss", lambda: broken)
    cfg = load_task_config("race_circle", [*TINY, "ppo.compile_loss=true"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    alg = tr.alg
    assert alg.compile_loss and alg._loss_fn is broken
    tr.collect()
    losses = alg.update()
    assert all(math.isfinite(v) for v in losses.values())
    out = capsys.readouterr().out
    assert out.count("warning: ppo.compile_loss: torch.compile failed (RuntimeError: InductorError") == 1
    assert not alg.compile_loss and alg._loss_fn is ppo.minibatch_loss
