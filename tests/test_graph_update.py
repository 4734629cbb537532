"""LeanPPO's graph update (`ppo.graph_update`) against its eager update: on the CPU the same
restructured steps run without capture, on CUDA (skipped here) they are captured and replayed."""

from __future__ import annotations

import copy
import math

import pytest
import torch

from tests.test_lean_ppo import TINY, snapshot  # the same tiny runs and state snapshots
from warpquad.tasks import load_task_config
from warpquad.training import Trainer
from warpquad.training.checkpoint import load_checkpoint, save_atomic
from warpquad.training.ppo import LeanPPO, adapt_learning_rate_

CASES = [
    ("hover", []),  # Gaussian, scalar std, adaptive learning rate
    ("hover", ["policy.std_type=log", "ppo.use_clipped_value_loss=false"]),
    ("race_circle", []),  # Beta, adaptive: on the CPU both rules see the same KLs, bit for bit
]


def _restore(alg: LeanPPO, state: dict, steps: int) -> None:
    """Weights, normalisers and optimizer through the ordinary load paths (the graph optimizer's
    hooks put its tensor lr back); the stored rollout stays (clear() only rewinds the cursor)."""
    alg.actor.load_state_dict(state["actor"])
    alg.critic.load_state_dict(state["critic"])
    alg.optimizer.load_state_dict(state["optimizer"])
    alg.learning_rate = state["lr"]
    alg.storage.step = steps


def _run_updates(alg: LeanPPO, start: dict, steps: int, graph: bool, count: int = 3) -> tuple:
    alg.set_graph_update(graph)
    _restore(alg, start, steps)
    losses, lrs = [], []
    for k in range(count):
        alg.storage.step = steps
        torch.manual_seed(k)
        losses.append(alg.update())
        lrs.append(alg.learning_rate)
    params = [p.detach().clone() for p in [*alg.actor.parameters(), *alg.critic.parameters()]]
    return losses, lrs, params, snapshot(alg)


def _assert_same(ref: tuple, new: tuple, **tol: float) -> None:
    (l_ref, lr_ref, p_ref, s_ref), (l_new, lr_new, p_new, s_new) = ref, new
    assert lr_new == lr_ref
    assert all(isinstance(x, float) for x in lr_new)
    for a, b in zip(p_ref, p_new, strict=True):
        torch.testing.assert_close(b, a, **tol)
    for part in ("actor", "critic"):  # the normalisers too
        for k in s_ref[part]:
            torch.testing.assert_close(s_new[part][k], s_ref[part][k], **tol)
    o_ref, o_new = s_ref["optimizer"], s_new["optimizer"]
    assert [g["lr"] for g in o_new["param_groups"]] == [g["lr"] for g in o_ref["param_groups"]]
    for k, v in o_ref["state"].items():
        for name in ("step", "exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(o_new["state"][k][name].cpu(), v[name].cpu(), **tol)
    for ref_u, new_u in zip(l_ref, l_new, strict=True):
        for key in ("value", "surrogate", "entropy"):
            assert new_u[key] == pytest.approx(ref_u[key], rel=1e-6, abs=1e-7), key


@pytest.mark.parametrize(("task", "extra"), CASES)
def test_restructured_steps_equal_the_eager_update_on_cpu(tmp_path, task, extra):
    """Three updates of the same rollout, eager and with graph_update (on the CPU: the device-side
    lr rule, the static buffers and the tensor-lr Adam, no capture): the same weights, optimizer
    state, normalisers, losses and learning rates, to float rounding (here bit for bit)."""
    cfg = load_task_config(task, [*TINY, *extra, "ppo.graph_update=true"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    alg = tr.alg
    assert isinstance(alg, LeanPPO) and alg.graph_update and not alg.capture
    assert isinstance(alg.optimizer.param_groups[0]["lr"], torch.Tensor)
    tr.collect()
    steps, start = alg.storage.step, snapshot(alg)
    eager = _run_updates(alg, start, steps, graph=False)
    assert isinstance(alg.optimizer.param_groups[0]["lr"], float)
    graph = _run_updates(alg, start, steps, graph=True)
    assert eager[1][-1] != start["lr"], "the adaptive rule should have moved the learning rate"
    _assert_same(eager, graph, rtol=0.0, atol=0.0)


def test_device_lr_rule_matches_the_host_rule(tmp_path):
    """adapt_learning_rate_ against LeanPPO._adapt_learning_rate over KLs that take every branch:
    shrink, grow, keep (in the band, at zero, negative), and both clamps (1e-5 and 1e-2)."""
    cfg = load_task_config("hover", [*TINY, "ppo.desired_kl=0.01"])
    alg = Trainer(cfg, "cpu", tmp_path / "run", quiet=True).alg
    desired = alg.desired_kl
    kls = [0.5, 0.03, 0.0201, 0.02, 0.01, 0.005, 0.0049, 0.0, -1e-3, 1e-9]
    kls += [1.0] * 30  # down to the 1e-5 floor and held there
    kls += [1e-4] * 40  # up to the 1e-2 ceiling and held there
    lr = torch.tensor(1e-3, dtype=torch.float64)
    alg.learning_rate = 1e-3
    host, device = [], []
    for kl in kls:
        kl_t = torch.tensor(kl, dtype=torch.float32)  # the loss's KL is float32
        alg._adapt_learning_rate(kl_t)
        adapt_learning_rate_(lr, kl_t, desired)
        host.append(alg.learning_rate)
        device.append(lr.item())
    assert device == host
    assert host[0] == pytest.approx(1e-3 / 1.5) and host[1] == pytest.approx(1e-3 / 1.5**2)
    assert min(host) == 1e-5 and max(host) == 1e-2
    # by hand: 0.02 (= 2 x desired) and 0.005 (= desired / 2) keep the step, 0.0049 grows it
    assert host[3] == host[2] and host[5] == host[4] and host[6] == pytest.approx(host[5] * 1.5)
    assert host[7] == host[8] == host[6] and host[9] == pytest.approx(host[6] * 1.5)


def test_checkpoints_cross_between_graph_and_eager_runs(tmp_path):
    """A checkpoint written with graph_update loads into an eager run (and into rsl-rl's own Adam),
    and an eager one into a graph run: the saved param groups hold a float lr and no capturable
    flag, the optimizer state and the learning rate come back, and training goes on."""
    cfg = load_task_config("race_circle", [*TINY, "ppo.graph_update=true"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    alg = tr.alg
    tr.collect()
    alg.update()
    path = tmp_path / "graph.pt"
    save_atomic(alg.save(), path)
    ckpt = load_checkpoint(path)
    groups = ckpt["optimizer_state_dict"]["param_groups"]
    assert all(type(g["lr"]) is float and not g["capturable"] for g in groups)
    assert groups[0]["lr"] == alg.learning_rate
    saved_state = copy.deepcopy(ckpt["optimizer_state_dict"]["state"])

    copies = [p.detach().clone().requires_grad_() for g in alg.optimizer.param_groups for p in g["params"]]
    plain = torch.optim.Adam(copies)  # as rsl-rl's PPO builds it
    plain.load_state_dict(copy.deepcopy(ckpt["optimizer_state_dict"]))  # load aliases the tensors
    for p in copies:
        p.grad = torch.ones_like(p)
    plain.step()

    alg.set_graph_update(False)  # an eager run
    alg.learning_rate = -1.0
    alg.load(ckpt, {"actor": True, "critic": True, "optimizer": True}, strict=True)
    assert alg.learning_rate == groups[0]["lr"] and type(alg.optimizer.param_groups[0]["lr"]) is float
    for k, v in saved_state.items():
        got = alg.optimizer.state_dict()["state"][k]
        for name in ("step", "exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(got[name], v[name], rtol=0.0, atol=0.0)
    tr.collect()
    assert all(math.isfinite(x) for x in alg.update().values())

    eager_ckpt = alg.save()  # and back: eager checkpoint into a graph run
    lr = alg.learning_rate
    alg.set_graph_update(True)
    alg.learning_rate = -1.0
    alg.load(eager_ckpt, {"actor": True, "critic": True, "optimizer": True}, strict=True)
    assert alg.learning_rate == lr and isinstance(alg.learning_rate, float)
    assert alg.optimizer.param_groups[0]["lr"] is alg._adam_lr and alg._lr.item() == lr
    tr.collect()
    assert all(math.isfinite(x) for x in alg.update().values())


def test_graph_key_changes_with_what_a_graph_bakes_in(tmp_path):
    """A change of a loss constant (entropy_coef, clip_param), the schedule or the optimizer gives
    another cache key, so a CUDA run recaptures instead of replaying stale constants."""
    cfg = load_task_config("race_circle", [*TINY, "ppo.graph_update=true"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    alg = tr.alg
    tr.collect()
    alg.update()
    batch = alg._static[1]
    key = alg._graph_key(batch, alg._hyper(True), True)
    assert alg._graph_key(batch, alg._hyper(True), True) == key
    for attr, value in [("entropy_coef", 0.5), ("clip_param", 0.1), ("schedule", "fixed"), ("max_grad_norm", 3.0)]:
        old = getattr(alg, attr)
        setattr(alg, attr, value)
        assert alg._graph_key(batch, alg._hyper(True), True) != key, attr
        setattr(alg, attr, old)


@pytest.mark.parametrize(("task", "extra"), CASES)
def test_the_captured_region_reads_no_tensor_on_the_host(tmp_path, monkeypatch, task, extra):
    """What a CUDA graph captures must not sync with the host (a capture fails on the first value
    read). On the CPU, every way to read a tensor's value in Python raises inside the gradient
    steps; only Adam's own step is let through (its CPU path reads the step count, its capturable
    CUDA path does not)."""
    cfg = load_task_config(task, [*TINY, *extra, "ppo.graph_update=true"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    alg = tr.alg
    tr.collect()
    reads = ("item", "tolist", "numpy", "__bool__", "__float__", "__int__", "__index__")
    originals = {name: getattr(torch.Tensor, name) for name in reads}
    armed = [False]

    def guarded(name):
        def read(self, *args, **kwargs):
            if armed[0]:
                raise AssertionError(f"Tensor.{name} inside the captured gradient steps")
            return originals[name](self, *args, **kwargs)

        return read

    for name in reads:
        monkeypatch.setattr(torch.Tensor, name, guarded(name))
    steps, step = alg._gradient_steps, alg.optimizer.step

    def optimizer_step(*args, **kwargs):
        armed[0] = False
        try:
            return step(*args, **kwargs)
        finally:
            armed[0] = True

    def gradient_steps(*args, **kwargs):
        assert kwargs == {"device_lr": True}  # the graph update's steps, not the eager ones
        armed[0] = True
        try:
            return steps(*args, **kwargs)
        finally:
            armed[0] = False

    monkeypatch.setattr(alg.optimizer, "step", optimizer_step)
    monkeypatch.setattr(alg, "_gradient_steps", gradient_steps)
    lr = alg.learning_rate
    losses = alg.update()
    assert all(math.isfinite(x) for x in losses.values())
    if alg.schedule == "adaptive":
        assert alg.learning_rate != lr  # the steps ran, with the device rule


def test_multi_gpu_keeps_the_eager_update(tmp_path):
    """The tasks' default graph_update under torchrun: the all-reduce is not captured, so eager."""
    cfg = load_task_config("hover", TINY)
    alg = Trainer(cfg, "cpu", tmp_path / "run", quiet=True).alg
    alg.is_multi_gpu = True
    alg.set_graph_update(True)
    assert not alg.graph_update and not alg.capture
    assert isinstance(alg.optimizer.param_groups[0]["lr"], float)  # rsl-rl's Adam, as the eager update's


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize(
    ("task", "extra"),
    [
        ("hover", []),
        ("race_circle", ["ppo.schedule=fixed"]),  # Beta: the first minibatch's KL sign is rounding
        ("race_circle", ["ppo.schedule=fixed", "ppo.compile_loss=true"]),  # compiled, then captured
    ],
)
def test_captured_update_equals_the_eager_update_on_cuda(tmp_path, task, extra):
    """On CUDA: update 1 is the eager warm-up, 2 captures and replays, 3 and 4 replay; the weights,
    optimizer state and learning rates follow the eager update's to float rounding (the capturable
    Adam rounds differently from the eager one); a new entropy_coef recaptures."""
    cfg = load_task_config(task, [*TINY, *extra, "ppo.graph_update=true"])
    tr = Trainer(cfg, "cuda", tmp_path / "run", quiet=True)
    alg = tr.alg
    assert alg.capture and alg.optimizer.param_groups[0]["capturable"]
    tr.collect()
    steps, start = alg.storage.step, snapshot(alg)
    eager = _run_updates(alg, start, steps, graph=False, count=4)
    graph = _run_updates(alg, start, steps, graph=True, count=4)
    assert alg._graph is not None
    (l_ref, lr_ref, p_ref, s_ref), (l_new, lr_new, p_new, s_new) = eager, graph
    assert lr_new == pytest.approx(lr_ref, rel=1e-6)
    for a, b in zip(p_ref, p_new, strict=True):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)
    for k, v in s_ref["optimizer"]["state"].items():
        for name in ("step", "exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(s_new["optimizer"]["state"][k][name].cpu(), v[name].cpu(), rtol=1e-3, atol=1e-6)
    for ref_u, new_u in zip(l_ref, l_new, strict=True):
        for key in ("value", "surrogate", "entropy"):
            assert new_u[key] == pytest.approx(ref_u[key], rel=1e-3, abs=1e-5), key
    graph_before = alg._graph
    alg.entropy_coef = alg.entropy_coef * 2.0
    alg.storage.step = steps
    alg.update()  # a new constant: eager warm-up again
    assert alg._graph is None
    alg.storage.step = steps
    alg.update()
    assert alg._graph is not None and alg._graph is not graph_before
