"""The racing issue's bar on the uncut default runs: `pytest --full -m full` (~35 min on 2 CPU cores).

Each default race run's last checkpoint, played as a user plays it, flies the 24 s rollout from
the track's start pose without a crash, passing at least the bar's gates, and crashes in <= 5% of
100 deterministic random-start episodes. CI runs the cut race_circle version of this
(tests/test_training.py); these take the whole default budget."""

from __future__ import annotations

import pytest

from warpquad.tasks import load_task_config
from warpquad.training import Trainer, latest_checkpoint

from .racing import play_race_checkpoint


@pytest.mark.full
@pytest.mark.slow
@pytest.mark.parametrize(("task", "min_gates"), [("race_circle", 21), ("race_splits", 12)])
def test_default_race_run_flies_the_track_from_the_start_pose(task, min_gates, tmp_path):
    cfg = load_task_config(task, device="cpu")  # what `train.py --task T --device cpu` trains
    Trainer(cfg, "cpu", tmp_path / "run", quiet=True).learn()
    checkpoint = latest_checkpoint(tmp_path / "run")
    assert checkpoint.name == f"model_{cfg.runner.max_iterations - 1}.pt"
    played = play_race_checkpoint(checkpoint, tmp_path / "play.json")
    assert played["gates_passed"] >= min_gates and not played["crashed"], played
    assert played["evaluation"]["nominal"]["crash_rate"] <= 0.05, played
