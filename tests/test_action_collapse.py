"""bench/action_collapse.py: a Beta policy's collapse to the uniform, and the crashes after it.

A one-iteration race_circle checkpoint (Beta actions) is the policy that does not collapse. A copy
whose actor's output layer is set to a bias of -100 is the one that always does (alpha = beta = 1
on every dimension, at every step). The crash count is checked against warpquad.evaluation's own
episode accounting of the same deterministic rollouts.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import torch

from tests.scripts import load_script
from warpquad.evaluation import evaluate
from warpquad.playback import load_policy
from warpquad.tasks import load_task_config
from warpquad.training import Trainer

EPISODE = ["race.start_gate=fixed", "termination.episode_length_s=1.0"]


@pytest.fixture(scope="module")
def tool():
    return load_script("bench/action_collapse.py")


@pytest.fixture(scope="module")
def ckpts(tmp_path_factory) -> tuple[Path, Path]:
    """A one-iteration race_circle checkpoint, and a copy whose actor always outputs Beta(1, 1)."""
    base = tmp_path_factory.mktemp("collapse")
    cfg = load_task_config(
        "race_circle",
        ["num_envs=16", "runner.num_steps_per_env=4", "runner.max_iterations=1", "ppo.num_mini_batches=1"],
    )
    Trainer(cfg, "cpu", base / "a", quiet=True).learn()
    shutil.copytree(base / "a", base / "b")
    ck = torch.load(base / "b" / "model_0.pt", weights_only=False)
    actor = ck["actor_state_dict"]
    last = max((k for k in actor if k.endswith(".bias")), key=lambda k: int(k.split(".")[-2]))
    actor[last] = torch.full_like(actor[last], -100.0)
    actor[last.replace(".bias", ".weight")] = torch.zeros_like(actor[last.replace(".bias", ".weight")])
    torch.save(ck, base / "b" / "model_0.pt")
    return base / "a" / "model_0.pt", base / "b" / "model_0.pt"


def test_collapse_mask_by_hand(tool):
    raw = torch.full((3, 2, 4), -50.0)  # softplus(-50) ~ 2e-22: alpha = beta = 1
    raw[1, 0, 2] = 0.0  # softplus(0) = log 2: one dimension still has a preference
    raw[2, 1, 3] = -6.0  # softplus(-6) = 2.5e-3 > 1e-3
    assert tool.collapse_mask(raw, 1e-3).tolist() == [True, False, False]
    assert tool.collapse_mask(raw, 3e-3).tolist() == [True, False, True]


def test_a_policy_that_always_collapses_and_one_that_does_not(tool, ckpts):
    fresh, dead = ckpts
    r = tool.collapse_stats(load_policy(fresh, 8, "cpu", EPISODE))
    assert r["collapsed_step_share"] == 0.0 and r["crashes_after_collapse"] == 0 and r["no_crash_collapsed"] == 0
    lp = load_policy(dead, 8, "cpu", EPISODE)
    r = tool.collapse_stats(lp, min_steps=3)
    assert r["collapsed_step_share"] == 1.0
    # Every episode collapses from its first step: each crash is after a collapse, each survivor collapsed.
    assert r["crashes_after_collapse"] == r["crashes"]
    assert r["no_crash_collapsed"] == r["no_crash"] == r["episodes"] - r["crashes"]
    # The collapsed policy's deterministic action is the range's midpoint on every dimension.
    obs, _ = lp.env.reset()
    with torch.inference_mode():
        assert torch.allclose(lp.policy(obs), torch.zeros(8, 4), atol=1e-6)
    if r["crashes"]:
        assert r["lead_s_p25"] <= r["lead_s_median"] <= r["lead_s_p75"] <= r["episode_s"]


@pytest.mark.parametrize("which", [0, 1])
def test_crashes_match_the_evaluation_of_the_same_rollouts(tool, ckpts, which):
    """The same deterministic episodes, counted by warpquad.evaluation.run_episodes."""
    ckpt = ckpts[which]
    r = tool.collapse_stats(load_policy(ckpt, 8, "cpu", EPISODE))
    ev = evaluate(ckpt, "cpu", 8, ["termination.episode_length_s=1.0"], start="pose")
    assert r["crashes"] == round(ev["crash_rate"] * 8)


def test_cli_writes_json_and_refuses_bad_input(tool, ckpts, tmp_path, capsys):
    out = tmp_path / "c.json"
    args = ["--checkpoint", str(ckpts[1]), "--track", "circle", "--episodes", "4", "--episode-s", "0.5"]
    assert tool.main([*args, "--device", "cpu", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["episodes"] == 4 and r["collapsed_step_share"] == 1.0
    assert "crashes:" in capsys.readouterr().out
    assert tool.main([*args, "--device", "cpu", "--min-steps", "0"]) != 0
    err = capsys.readouterr().err.strip()
    assert "--min-steps" in err and "\n" not in err
