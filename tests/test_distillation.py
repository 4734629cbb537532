"""The teacher-student route: a state policy distilled into the camera policy (rsl-rl's Distillation)."""

from __future__ import annotations

import pytest
import torch

from warpquad.errors import CheckpointError, ConfigError
from warpquad.playback import load_policy
from warpquad.tasks import load_task_config
from warpquad.training import Trainer, load_checkpoint

SMALL = ["num_envs=32", "runner.num_steps_per_env=8", "runner.save_interval=1000"]


@pytest.fixture(scope="module")
def teacher(tmp_path_factory) -> str:
    """A state policy whose observation is race_circle_camera's critic group, made decisive: its
    output layer is scaled up and shifted, so its actions are far from a fresh student's."""
    cfg = load_task_config("race_circle_plane_imu", SMALL)
    path = Trainer(cfg, "cpu", tmp_path_factory.mktemp("teacher"), quiet=True).save()
    ckpt = torch.load(path, weights_only=False)
    actor = ckpt["actor_state_dict"]
    last = sorted(k for k in actor if k.startswith("mlp.") and k.endswith(".weight"))[-1]
    gen = torch.Generator().manual_seed(0)
    actor[last] = 10.0 * actor[last] + torch.randn(actor[last].shape, generator=gen)
    torch.save(ckpt, path)
    return str(path)


def _student(tmp_path, teacher: str, *extra: str) -> Trainer:
    cfg = load_task_config(
        "race_circle_camera", [*SMALL, f"distillation.teacher={teacher}", "distillation.gradient_length=4", *extra]
    )
    return Trainer(cfg, "cpu", tmp_path, quiet=True)


def test_the_student_learns_the_teachers_actions(tmp_path, teacher) -> None:
    from rsl_rl.algorithms import Distillation
    from rsl_rl.models import CNNModel

    tr = _student(tmp_path / "s", teacher)
    assert isinstance(tr.alg, Distillation) and isinstance(tr.alg.student, CNNModel) and tr.alg.teacher_loaded
    # The teacher is the checkpoint's actor, and it reads the critic group.
    ckpt = load_checkpoint(teacher)
    for k, v in tr.alg.teacher.state_dict().items():
        torch.testing.assert_close(v, ckpt["actor_state_dict"][k])
    tr.learn(8)
    loss = [h["loss_behavior"] for h in tr.history]
    assert loss[0] > 0.05 and sum(loss[-2:]) / 2 < 0.6 * loss[0], loss
    # The saved student is the policy play.py flies (PPO's runner, no teacher), with the
    # teacher's critic beside it for PPO fine-tuning.
    path = tr.save()
    saved = load_checkpoint(path)
    assert "teacher_state_dict" in saved and "student_state_dict" not in saved
    for k, v in saved["critic_state_dict"].items():
        torch.testing.assert_close(v, ckpt["critic_state_dict"][k])
    lp = load_policy(path, 4, "cpu")
    obs = lp.env.get_observations()
    with torch.inference_mode():
        torch.testing.assert_close(lp.policy(obs), tr.alg.student(obs.to("cpu")))
    ft = load_task_config("race_circle_camera", SMALL)
    tuned = Trainer(ft, "cpu", tmp_path / "ft", init_from=path, quiet=True)
    for k, v in tuned.alg.critic.state_dict().items():
        torch.testing.assert_close(v, ckpt["critic_state_dict"][k])


def test_shuffled_minibatches_learn_the_teachers_actions(tmp_path, teacher) -> None:
    tr = _student(tmp_path, teacher, "distillation.num_mini_batches=4")
    tr.learn(8)
    loss = [h["loss_behavior"] for h in tr.history]
    assert loss[0] > 0.05 and sum(loss[-2:]) / 2 < 0.6 * loss[0], loss


def test_the_aggregated_dataset_keeps_the_last_rollouts(tmp_path, teacher) -> None:
    tr = _student(tmp_path, teacher, "distillation.num_mini_batches=4", "distillation.dataset_rollouts=2")
    seen: list[torch.Tensor] = []
    update = tr.alg.update

    def recording_update() -> dict[str, float]:
        seen.append(tr.alg.storage.privileged_actions.flatten(0, 1).clone())
        return update()

    tr.alg.update = recording_update
    tr.learn(5)
    assert len(seen) == 5 and not torch.equal(seen[-1], seen[-2])
    # The ring holds the last two rollouts' labels (the teacher's actions), whatever their slots.
    kept = tr.alg._data_target
    assert kept is not None and kept.shape == (2, *seen[-1].shape)
    assert {0, 1} == {next(i for i in range(2) if torch.equal(kept[i], s)) for s in seen[-2:]}
    # Their observations are kept beside them: the teacher's actions on them are the labels.
    with torch.inference_mode():
        for i in range(2):
            torch.testing.assert_close(tr.alg.teacher(tr.alg._data_obs[i]), kept[i])
    loss = [h["loss_behavior"] for h in tr.history]
    assert loss[0] > 0.05 and loss[-1] < 0.8 * loss[0], loss


def test_the_teacher_flies_first_then_a_mixture_then_the_student(tmp_path, teacher) -> None:
    tr = _student(tmp_path, teacher, "distillation.teacher_iterations=2", "runner.max_iterations=1")
    obs = tr.env.get_observations()
    with torch.inference_mode():
        student, teacher_actions = tr.alg.student(obs), tr.alg.teacher(obs)
        assert (student - teacher_actions).abs().amin(dim=1).gt(1e-3).all()  # every env tells them apart
        flown = {}
        for updates in (0, 1, 2):
            tr.alg.num_updates = updates
            flown[updates] = tr.alg.act(obs)
            # What the student learns from is always the teacher's action.
            torch.testing.assert_close(tr.alg.transition.privileged_actions, teacher_actions)
            tr.alg.transition.clear()
    torch.testing.assert_close(flown[0], teacher_actions)
    torch.testing.assert_close(flown[2], student)
    by_teacher = (flown[1] == teacher_actions).all(dim=1)
    assert torch.where(by_teacher[:, None], teacher_actions, student).equal(flown[1])
    assert 4 <= int(by_teacher.sum()) <= 28  # about half of 32 envs (beta 0.5)
    # A resumed run goes on with the schedule where it stopped.
    path = tr.learn()["checkpoint"]
    again = Trainer(tr.cfg, "cpu", tmp_path, resume_from=path, quiet=True)
    assert again.alg.num_updates == 1 and again.alg.teacher_share() == 0.5


def test_resume_keeps_student_and_teacher(tmp_path, teacher) -> None:
    tr = _student(tmp_path, teacher, "runner.max_iterations=2")
    path = tr.learn()["checkpoint"]
    again = Trainer(tr.cfg, "cpu", tmp_path, resume_from=path, quiet=True)
    assert again.iteration == 2
    for a, b in zip(again.alg.student.parameters(), tr.alg.student.parameters(), strict=True):
        torch.testing.assert_close(a, b)


def test_a_teacher_of_another_observation_is_one_line(tmp_path) -> None:
    cfg = load_task_config("race_circle_plane", [*SMALL, "runner.max_iterations=1"])
    other = Trainer(cfg, "cpu", tmp_path / "t", quiet=True).learn()["checkpoint"]
    with pytest.raises(CheckpointError, match="does not observe this task's critic group"):
        _student(tmp_path / "s", other)


def test_distillation_config_errors_name_the_key(teacher) -> None:
    with pytest.raises(ConfigError, match="distillation.gradient_length"):
        load_task_config("race_circle_camera", [f"distillation.teacher={teacher}", "distillation.gradient_length=5"])
    with pytest.raises(ConfigError, match="distillation.learning_rate"):
        load_task_config("race_circle_camera", ["distillation.learning_rate=0"])
    with pytest.raises(ConfigError, match="distillation.teacher_iterations"):
        load_task_config("race_circle_camera", ["distillation.teacher_iterations=-1"])
    with pytest.raises(ConfigError, match="distillation.dataset_rollouts.*num_mini_batches"):
        load_task_config("race_circle_camera", ["distillation.dataset_rollouts=4"])
