"""runner.actor_average_iterations: the flown actor is the mean of the trained actor's last iterates.

The reference is the mean of state dicts recorded after each iteration by the test itself.
"""

from __future__ import annotations

import pytest
import torch

from tests.scripts import load_script
from warpquad.errors import ConfigError
from warpquad.playback import load_policy
from warpquad.tasks import load_task_config
from warpquad.training import Trainer, load_checkpoint
from warpquad.training.average import COUNT_KEY, TRAINED_ACTOR_KEY, ActorAverage

TINY = ["num_envs=16", "runner.num_steps_per_env=8", "runner.max_iterations=4"]


def _copy(sd: dict) -> dict:
    return {k: v.detach().clone() for k, v in sd.items()}


def _assert_state(got: dict, want: dict) -> None:
    assert got.keys() == want.keys()
    for k in want:
        torch.testing.assert_close(got[k], want[k], rtol=1e-6, atol=1e-7, msg=k)


def test_running_mean_is_the_mean_of_the_iterates():
    net = torch.nn.Sequential(torch.nn.Linear(3, 2))
    net.register_buffer("steps", torch.zeros((), dtype=torch.long))
    avg = ActorAverage(net)
    seen = []
    for _ in range(5):
        with torch.no_grad():
            for p in net.parameters():
                p.normal_()
        net.steps += 1
        seen.append(_copy(net.state_dict()))
        avg.update()
    out = avg.state_dict()
    for k in ("0.weight", "0.bias"):
        torch.testing.assert_close(out[k], torch.stack([s[k] for s in seen]).mean(0))
    assert int(out["steps"]) == 5  # integer state is the module's own, not averaged
    assert avg.count == 5


def test_checkpoints_fly_the_average_and_resume_trains_the_iterate(tmp_path):
    cfg = load_task_config("cartpole", [*TINY, "runner.actor_average_iterations=2"])
    tr = Trainer(cfg, "cpu", tmp_path / "run", quiet=True)
    trained = []
    for _ in range(4):
        tr.learn(1)
        trained.append(_copy(tr.alg.get_policy().state_dict()))
    run = tmp_path / "run"
    # Iterations 0 and 1 are outside the window: their checkpoints fly the iterate, as before.
    early = load_checkpoint(run / "model_1.pt")
    assert TRAINED_ACTOR_KEY not in early and COUNT_KEY not in early
    _assert_state(early["actor_state_dict"], trained[1])
    # The last checkpoint flies the mean of iterations 2 and 3 and keeps iteration 3 for --resume.
    last = load_checkpoint(run / "model_3.pt")
    mean = {k: (trained[2][k] + trained[3][k]) / 2 if torch.is_floating_point(v) else v for k, v in trained[3].items()}
    assert last[COUNT_KEY] == 2
    _assert_state(last["actor_state_dict"], mean)
    _assert_state(last[TRAINED_ACTOR_KEY], trained[3])
    diff = max(float((trained[2][k] - trained[3][k]).abs().max()) for k in mean if torch.is_floating_point(mean[k]))
    assert diff > 1e-4, "the iterates must differ, or the test proves nothing"
    # play.py, the evaluation and the export fly the average.
    lp = load_policy(run / "model_3.pt", 4, "cpu")
    _assert_state(_copy(lp.runner.alg.get_policy().state_dict()), mean)
    # --resume from inside the window: training continues from the iterate, the mean from its count.
    t2 = Trainer(cfg, "cpu", run, resume_from=run / "model_2.pt", quiet=True)
    _assert_state(_copy(t2.alg.get_policy().state_dict()), trained[2])
    assert t2.average is not None and t2.average.count == 1
    t2.learn()
    assert t2.iteration == 4 and t2.average.count == 2
    resumed = load_checkpoint(run / "model_3.pt")
    it3 = _copy(t2.alg.get_policy().state_dict())
    want = {k: (trained[2][k] + it3[k]) / 2 if torch.is_floating_point(v) else v for k, v in it3.items()}
    _assert_state(resumed["actor_state_dict"], want)

    # bench/average_checkpoints.py, after the fact: model_2 (the mean of one iterate: iteration 2)
    # and the resumed model_3 (its own mean of iterations 2 and 3) -> (3 * it2 + it3) / 4.
    bench = load_script("bench/average_checkpoints.py")
    out = tmp_path / "mean.pt"
    assert bench.main(["--out", str(out), str(run / "model_2.pt"), str(run / "model_3.pt")]) == 0
    post = load_checkpoint(out)
    want = {k: (3 * trained[2][k] + it3[k]) / 4 if torch.is_floating_point(v) else v for k, v in it3.items()}
    _assert_state(post["actor_state_dict"], want)
    _assert_state(post[TRAINED_ACTOR_KEY], it3)
    assert COUNT_KEY not in post
    assert bench.main(["--out", str(out), str(run / "model_3.pt")]) == 2  # one checkpoint: one-line error

    # --resume to a larger max_iterations (4 -> 6): the saved mean (iterations 2-3) is not of the
    # new last 2, so it restarts; the last checkpoint flies the mean of iterations 4 and 5.
    cfg6 = load_task_config("cartpole", [*TINY[:2], "runner.max_iterations=6", "runner.actor_average_iterations=2"])
    t3 = Trainer(cfg6, "cpu", run, resume_from=run / "model_3.pt", quiet=True)
    assert t3.average is not None and t3.average.count == 0
    late = []
    for _ in range(2):
        t3.learn(1)
        late.append(_copy(t3.alg.get_policy().state_dict()))
    final = load_checkpoint(run / "model_5.pt")
    want = {k: (late[0][k] + late[1][k]) / 2 if torch.is_floating_point(v) else v for k, v in late[1].items()}
    assert final[COUNT_KEY] == 2
    _assert_state(final["actor_state_dict"], want)


def test_bad_average_settings_are_one_line_errors():
    with pytest.raises(ConfigError, match="actor_average_iterations.*must be >= 0"):
        load_task_config("hover", ["runner.actor_average_iterations=-1"])
    with pytest.raises(ConfigError, match="actor_average_iterations.*distillation"):
        load_task_config(
            "race_circle_camera", ["runner.actor_average_iterations=10", "distillation.teacher=teacher.pt"]
        )
