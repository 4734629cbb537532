"""ppo.beta_floor: LeanPPO's penalty that keeps a Beta head's action dimensions off the flat uniform."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from warpquad.errors import ConfigError
from warpquad.tasks import load_task_config
from warpquad.training import Trainer
from warpquad.training.ppo import LeanPPO, LossHyper, beta_old_terms, minibatch_loss

TINY = ["num_envs=32", "runner.num_steps_per_env=8", "ppo.lean_update=true"]


class Fixed(nn.Module):
    """An 'MLP' whose output is a parameter (the same for every sample)."""

    def __init__(self, out: torch.Tensor) -> None:
        super().__init__()
        self.out = nn.Parameter(out.clone())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.out.expand(x.shape[0], *self.out.shape)


def _loss(raw: torch.Tensor, floor: float | None) -> tuple[torch.Tensor, torch.Tensor, Fixed]:
    n = 6
    actor = Fixed(raw)
    critic = Fixed(torch.zeros(1))
    g = torch.Generator().manual_seed(0)
    x = torch.zeros(n, 3)
    actions = torch.rand(n, raw.shape[-1], generator=g) * 1.8 - 0.9
    alpha, beta = (nn.functional.softplus(raw) + 1.0).unbind(-2)
    old = beta_old_terms(alpha.expand(n, -1), beta.expand(n, -1))
    h = LossHyper(0.2, 1.0, 0.005, True, True, 2.0, -1.0, False, floor)
    out = minibatch_loss(
        actor, critic, x, x, actions, old, None, torch.randn(n, generator=g), torch.zeros(n),
        torch.zeros(n, 1), torch.zeros(n, 1), h,
    )  # fmt: skip
    return out[0], out[5], actor


def test_the_floor_penalty_is_the_hand_computed_one_and_only_moves_collapsed_dimensions():
    """Four dimensions: both raw outputs below the floor (collapsed, twice), one at its bound (alpha
    low, beta high), one well inside. The penalty is (floor - max)^2 over the collapsed two, and its
    gradient raises only the larger raw output of each of them."""
    raw = torch.tensor([[-10.0, -30.0, -40.0, 1.0], [-20.0, -3.0, 25.0, 2.0]])  # alpha row, beta row
    floor = -2.0
    base, zero, _ = _loss(raw, None)
    loss, penalty, actor = _loss(raw, floor)
    want = sum(max(0.0, floor - max(a, b)) ** 2 for a, b in zip(*raw.tolist(), strict=True))  # 8^2 + 1^2
    assert float(zero) == 0.0
    assert float(penalty.detach()) == pytest.approx(want) == pytest.approx(65.0)
    assert float((loss - base).detach()) == pytest.approx(want, rel=1e-5)
    base_again, _, base_actor = _loss(raw, None)
    (grad,) = torch.autograd.grad(loss, actor.out)
    (base_grad,) = torch.autograd.grad(base_again, base_actor.out)
    extra = (grad - base_grad).numpy()
    expect = np.zeros((2, 4))
    expect[0, 0] = -2.0 * 8.0  # alpha of dim 0 (-10 > -20): d/draw (floor - raw)^2
    expect[1, 1] = -2.0 * 1.0  # beta of dim 1 (-3 > -30)
    np.testing.assert_allclose(extra, expect, rtol=1e-5, atol=1e-6)


def test_an_update_lifts_a_collapsed_head_off_the_uniform(tmp_path):
    """A race_circle actor whose output layer gives Beta(1, 1) on every dimension (raw -12: softplus'
    slope 6e-6, so the policy gradient hardly moves it): one update with the floor lifts the raw
    outputs to it, one update without leaves them near where they were."""
    means = {}
    for floor in (None, -2.0):
        cfg = load_task_config("race_circle", [*TINY, *([f"ppo.beta_floor={floor}"] if floor else [])])
        tr = Trainer(cfg, "cpu", tmp_path / str(floor), quiet=True)
        alg = tr.alg
        assert isinstance(alg, LeanPPO) and alg.beta_floor == floor
        last = [m for m in alg.actor.mlp.modules() if isinstance(m, nn.Linear)][-1]
        with torch.no_grad():
            last.weight.zero_()
            last.bias.fill_(-12.0)
        tr.collect()
        obs = alg.storage.observations.flatten(0, 1)
        losses = alg.update()
        assert ("beta_floor" in losses) == (floor is not None)
        with torch.no_grad():
            means[floor] = float(alg.actor.mlp(alg.actor.get_latent(obs)).mean())
    # Adam's normalised steps move a flat head a little (-11.7 here); the floor takes it to -2.0
    assert means[None] < -11.0
    assert means[-2.0] > -2.5


@pytest.mark.parametrize(
    ("task", "extra", "why"),
    [
        ("hover", [], "Beta head"),  # a Gaussian head
        ("race_circle", ["ppo.lean_update=false", "ppo.graph_update=false"], "needs lean_update"),
        ("race_circle", ["ppo.beta_floor=.nan"], "finite"),
    ],
)
def test_a_floor_nothing_would_read_is_an_error(task, extra, why):
    with pytest.raises(ConfigError, match=f"'ppo.beta_floor'.*{why}") as e:
        load_task_config(task, ["ppo.beta_floor=-2.0", *extra])
    assert "\n" not in str(e.value)
