"""The optimised step paths compute exactly what the plain ones do.

- The fused post-physics kernel (reward + reset + observation in one launch) against the
  separate task, masked-reset and observation kernels.
- A CPU env split into world shards stepped by parallel threads against the same env in one
  graph: per env, the arithmetic is the same, so trajectories, rewards and statistics must be
  bit-identical.
"""

from __future__ import annotations

import pytest
import torch

from warpquad.config import load_task_config
from warpquad.env import HoverEnv, RaceEnv, WarpEnv


class UnfusedHover(HoverEnv):
    def _launch_post_physics(self, s) -> None:
        WarpEnv._launch_post_physics(self, s)


class UnfusedRace(RaceEnv):
    def _launch_post_physics(self, s) -> None:
        WarpEnv._launch_post_physics(self, s)


def _rollout(env: WarpEnv, steps: int) -> list[tuple[torch.Tensor, ...]]:
    """Random actions from a fixed generator, with episodes that end early (time-outs and crashes)."""
    gen = torch.Generator().manual_seed(0)
    env.episode_length_buf = torch.randint(0, int(env.max_episode_length), (env.num_envs,), generator=gen)
    out = []
    for _ in range(steps):
        a = torch.rand(env.num_envs, env.num_actions, generator=gen) * 2 - 1
        obs, rew, done, extras = env.step(a)
        out.append((obs["policy"], rew, done, extras["time_outs"]))
    return out


def _assert_same(a: list, b: list) -> None:
    for t, (xa, xb) in enumerate(zip(a, b, strict=True)):
        for i, (u, v) in enumerate(zip(xa, xb, strict=True)):
            assert torch.equal(u, v), f"step {t}, output {i} differs"


@pytest.mark.parametrize(
    ("task", "fused", "unfused"), [("hover", HoverEnv, UnfusedHover), ("race_circle", RaceEnv, UnfusedRace)]
)
def test_fused_step_matches_separate_kernels(task, fused, unfused):
    cfg = load_task_config(task, num_envs=64, seed=2)
    a, b = fused(cfg), unfused(cfg)
    ra, rb = _rollout(a, 120), _rollout(b, 120)
    assert sum(float(x[2].sum()) for x in ra) > 10  # episodes did end, so resets were exercised
    _assert_same(ra, rb)
    assert a.episode_stats() == pytest.approx(b.episode_stats(), nan_ok=True)


@pytest.mark.parametrize("task", ["hover", "race_circle"])
def test_sharded_env_matches_one_graph(task):
    one = load_task_config(task, ["sim.cpu_threads=1"], num_envs=100, seed=5)
    three = load_task_config(task, ["sim.cpu_threads=3", "sim.min_worlds_per_thread=16"], num_envs=100, seed=5)
    cls = HoverEnv if task == "hover" else RaceEnv
    ea, eb = cls(one), cls(three)
    assert ea.num_shards == 1 and eb.num_shards == 3  # 33 + 34 + 33 worlds: uneven shards too
    ra, rb = _rollout(ea, 120), _rollout(eb, 120)
    _assert_same(ra, rb)
    sa, sb = ea.episode_stats(clear=False), eb.episode_stats(clear=False)
    assert sa["episodes"] > 10 and sa == pytest.approx(sb, nan_ok=True)
    # The running means in extras["log"] combine the shards' statistics blocks.
    _, _, _, xa = ea.step(torch.zeros(100, 4))
    _, _, _, xb = eb.step(torch.zeros(100, 4))
    for k in xa["log"]:
        assert float(xa["log"][k]) == pytest.approx(float(xb["log"][k]), rel=1e-5), k
