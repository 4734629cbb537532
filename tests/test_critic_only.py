"""race.critic_only: slots the critic observes and the actor does not (an asymmetric critic).

The reference is the same env without those slots: the actor's group must equal its observation
bit for bit (the slots change no dynamics), the critic's must be the whole observation, and a
trained actor takes, plays and exports the narrower vector.
"""

from __future__ import annotations

import pytest
import torch

import warpquad
from warpquad.errors import ConfigError
from warpquad.export_c import export_c
from warpquad.playback import load_policy
from warpquad.tasks import load_task_config
from warpquad.training import Trainer

AHEAD = {"race__obs_next_next_gate": True, "race__obs_gate_frame": True}


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["race.critic_only=[obs_gate_mass]"], "'obs_gate_mass' is not an observation flag"),
        (["race.critic_only=[obs_world_box]"], "lists 'obs_world_box', which is not set"),
    ],
)
def test_config_refuses(overrides, message):
    with pytest.raises(ConfigError, match=message):
        load_task_config("race_circle", overrides)


def test_config_refuses_critic_slots_with_the_camera():
    with pytest.raises(ConfigError, match="must be empty with camera.enabled"):
        load_task_config(
            "race_circle_camera", ["race.obs_next_next_gate=true", "race.critic_only=[obs_next_next_gate]"]
        )


def test_actor_sees_the_observation_without_the_critic_slots():
    """Two envs of one seed, one with the third gate for the critic only: the same actions give the
    same actor vectors (the other env's whole observation), and the critic sees 15 more columns."""
    n = 16
    plain = warpquad.make_env("race_splits", num_envs=n, **AHEAD)
    asym = warpquad.make_env(
        "race_splits", num_envs=n, race__obs_third_gate=True, race__critic_only=["obs_third_gate"], **AHEAD
    )
    assert [s.name for s in asym.cfg.actor_slots()] == [s.name for s in plain.cfg.observation()]
    gen = torch.Generator().manual_seed(0)
    obs_p, obs_a = plain.get_observations(), asym.get_observations()
    for _ in range(30):
        torch.testing.assert_close(obs_a["policy"], obs_p["policy"], rtol=0, atol=0)
        torch.testing.assert_close(obs_a["critic"], asym.view.obs, rtol=0, atol=0)
        assert obs_a["critic"].shape[1] == obs_p["policy"].shape[1] + 3 + 12
        action = torch.rand((n, 4), generator=gen) * 2 - 1
        obs_p, obs_a = plain.step(action)[0], asym.step(action)[0]


def test_trains_plays_and_exports_the_actor_vector(tmp_path):
    cfg = load_task_config(
        "race_circle",
        [
            "num_envs=16",
            "runner.num_steps_per_env=4",
            "runner.max_iterations=2",
            "ppo.num_mini_batches=1",
            "race.obs_next_next_gate=true",
            "race.obs_third_gate=true",
            "race.critic_only=[obs_third_gate]",
        ],
    )
    Trainer(cfg, "cpu", tmp_path / "run", quiet=True).learn()
    lp = load_policy(tmp_path / "run" / "model_1.pt", device="cpu", num_envs=4)
    actor_in = 16 + 3  # the recipe's 16 and the next gate
    assert next(p for p in lp.policy.parameters() if p.dim() == 2).shape[1] == actor_in
    obs = lp.env.get_observations()
    assert obs["policy"].shape[1] == actor_in and obs["critic"].shape[1] == actor_in + 3
    assert torch.isfinite(lp.policy(obs)).all()
    paths = export_c(lp.policy, lp.cfg, tmp_path, "x.pt")
    header = next(p for p in paths if p.suffix == ".h").read_text()
    assert "NEXT_GATE_Z" in header and "THIRD_GATE" not in header
