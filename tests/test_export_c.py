"""The C99 export of the actor: it compiles warning-free and computes what the torch actor computes."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torch import nn

import warpquad
from warpquad.errors import ConfigError
from warpquad.export_c import export_c
from warpquad.tasks import load_task_config
from warpquad.tasks.race import RaceConfig
from warpquad.training import make_runner

CC = shutil.which("cc")
CFLAGS = ["-std=c99", "-O2", "-Wall", "-Werror", "-pedantic"]

# Reads float32 observations (binary) from stdin, prints one line of actions per observation.
MAIN_C = r"""
#include <stdio.h>
#include "warpquad_policy.h"

int main(void)
{
    float obs[WARPQUAD_POLICY_NUM_OBS];
    float action[WARPQUAD_POLICY_NUM_ACTIONS];
    int i;
    while (fread(obs, sizeof(float), WARPQUAD_POLICY_NUM_OBS, stdin) == WARPQUAD_POLICY_NUM_OBS) {
        warpquad_policy(obs, action);
        for (i = 0; i < WARPQUAD_POLICY_NUM_ACTIONS; ++i)
            printf(i ? " %.9e" : "%.9e", action[i]);
        printf("\n");
    }
    return 0;
}
"""


@pytest.fixture(scope="module")
def env():
    return warpquad.make_env("hover", num_envs=8, device="cpu")


def _actor(env, normalization: bool, activation: str = "elu", distribution: str = "gaussian") -> nn.Module:
    """A fresh rsl-rl actor of the hover config, with random biases (rsl-rl zeroes them) and, when it
    normalises, random statistics, so that every term of the C code is exercised."""
    cfg = env.cfg
    policy = dataclasses.replace(
        cfg.policy, obs_normalization=normalization, activation=activation, distribution=distribution
    )
    cfg = dataclasses.replace(cfg, policy=policy)
    actor = make_runner(env, cfg, "cpu").get_inference_policy("cpu")
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for m in actor.mlp:
            if isinstance(m, nn.Linear):
                m.bias.copy_(0.3 * torch.randn(m.bias.shape, generator=gen))
        if normalization:
            n = actor.obs_normalizer
            n._mean.copy_(torch.randn(n._mean.shape, generator=gen))
            n._std.copy_(0.05 + 3.0 * torch.rand(n._std.shape, generator=gen))
    return actor


def _c_actions(out_dir: Path, obs: np.ndarray) -> np.ndarray:
    (out_dir / "main.c").write_text(MAIN_C)
    exe = out_dir / "policy"
    sources = [str(out_dir / "main.c"), str(out_dir / "warpquad_policy.c")]
    build = subprocess.run([CC, *CFLAGS, "-o", str(exe), *sources, "-lm"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr
    run = subprocess.run([str(exe)], input=obs.astype(np.float32).tobytes(), capture_output=True, check=True)
    return np.loadtxt(run.stdout.decode().splitlines(), dtype=np.float64, ndmin=2)


def _max_diff(env, actor: nn.Module, out_dir: Path) -> float:
    paths = export_c(actor, env.cfg, out_dir, "runs/test/model_0.pt")
    assert [p.name for p in paths] == ["warpquad_policy.h", "warpquad_policy.c"]
    obs = np.random.default_rng(0).normal(0.0, 2.0, (1000, env.num_obs)).astype(np.float32)
    with torch.inference_mode():
        expected = actor(TensorDict({"policy": torch.from_numpy(obs)}, batch_size=[len(obs)])).numpy()
    got = _c_actions(out_dir, obs)
    assert got.shape == expected.shape == (1000, 4)
    return float(np.abs(got - expected).max())


needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler ('cc') on PATH to build the exported policy")


@needs_cc
@pytest.mark.parametrize("normalization", [False, True], ids=["plain", "normalised"])
def test_c_policy_matches_torch(env, tmp_path, normalization):
    actor = _actor(env, normalization)
    assert isinstance(actor.obs_normalizer, nn.Identity) != normalization
    assert _max_diff(env, actor, tmp_path) <= 1e-5
    header = (tmp_path / "warpquad_policy.h").read_text()
    assert "#define WARPQUAD_POLICY_NUM_OBS 13" in header and "#define WARPQUAD_POLICY_OBS_QUAT_W 3" in header
    assert "#define WARPQUAD_POLICY_RATE_LIMIT_YAW 3.000000000e+00f" in header  # controller.rate_limit_rad_s
    assert "runs/test/model_0.pt" in header and ("EmpiricalNormalization" in header) == normalization


@needs_cc
@pytest.mark.parametrize("activation", ["tanh", "selu", "gelu", "mish", "softplus", "lrelu"])
def test_c_policy_matches_torch_for_other_activations(env, tmp_path, activation):
    assert _max_diff(env, _actor(env, True, activation), tmp_path) <= 1e-5


@needs_cc
def test_c_policy_matches_torch_for_a_beta_policy(env, tmp_path):
    """policy.distribution: beta: the action is the Beta mean of softplus-shaped parameters."""
    actor = _actor(env, True, distribution="beta")
    assert _max_diff(env, actor, tmp_path) <= 1e-5
    assert "Beta mean" in (tmp_path / "warpquad_policy.c").read_text()


def test_unsupported_layer_is_a_config_error(tmp_path):
    cfg = load_task_config("hover")
    with pytest.raises(ConfigError, match="unsupported layer Dropout"):
        export_c(nn.Sequential(nn.Linear(13, 8), nn.Dropout(0.1), nn.Linear(8, 4)), cfg, tmp_path, "x.pt")
    with pytest.raises(ConfigError, match="takes 5 observations"):
        export_c(nn.Sequential(nn.Linear(5, 4)), cfg, tmp_path, "x.pt")


def test_race_kernel_writes_every_slot_of_the_layout():
    """Width test of RACE_SLOTS: with each observation flag alone, none and all, the observation
    has num_obs columns, and the reset kernel writes every one of them (NaN-filled before)."""
    flags = [f.name for f in dataclasses.fields(RaceConfig) if f.type in (bool, "bool") and f.name.startswith("obs_")]
    needs = {"obs_third_gate": "obs_next_next_gate"}  # a flag that extends another's slots
    combos = [dict.fromkeys(flags, False), dict.fromkeys(flags, True)]
    combos += [{f: True, **({needs[f]: True} if f in needs else {})} for f in flags]
    for on in combos:
        overrides = {f"race__{k}": v for k, v in on.items()}
        env = warpquad.make_env("race_circle", num_envs=8, **overrides)
        assert env.num_obs == env.cfg.race.num_obs == env.view.obs.shape[1], on
        env.view.obs.fill_(float("nan"))
        env.reset()
        assert torch.isfinite(env.view.obs).all(), on
    cfg = load_task_config("race_circle", ["race.obs_next_next_gate=true", "race.obs_gate_orientation=true"])
    names = [s.c_prefix for s in cfg.observation()]
    assert names == ["POS", "QUAT", "VEL", "RATE", "GATE", "NEXT_GATE", "GATE_QUAT"]


def test_header_documents_thrust_adaptation(tmp_path):
    """A policy trained with controller.thrust_adaptation_tau relies on the thrust division, so the
    header says so (and defines the time constant); without it the header does not mention it."""
    actor = nn.Sequential(nn.Linear(13, 4))
    for tau, expected in ((0.0, False), (0.2, True)):
        cfg = load_task_config("hover", [f"controller.thrust_adaptation_tau={tau}"])
        export_c(actor, cfg, tmp_path, "x.pt")
        header = (tmp_path / "warpquad_policy.h").read_text()
        assert ("#define WARPQUAD_POLICY_THRUST_ADAPTATION_TAU_S 2.0" in header) == expected
        assert ("Trained with thrust adaptation" in header) == expected
