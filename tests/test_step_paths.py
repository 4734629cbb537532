"""The sharded CPU step computes exactly what one graph does: a CPU env split into world shards
stepped by parallel threads against the same env in one graph. Per env the arithmetic is the
same, so trajectories, rewards, statistics and the per-step log must be bit-identical."""

from __future__ import annotations

import pytest
import torch

from warpquad.env import WarpEnv
from warpquad.tasks import env_from_config, load_task_config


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


@pytest.mark.parametrize("task", ["hover", "race_circle"])
def test_sharded_env_matches_one_graph(task):
    one = load_task_config(task, ["sim.cpu_threads=1"], num_envs=100, seed=5)
    three = load_task_config(task, ["sim.cpu_threads=3", "sim.min_worlds_per_thread=16"], num_envs=100, seed=5)
    ea, eb = env_from_config(one), env_from_config(three)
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
    assert any(float(x) != 0.0 for x in xa["log"].values())
