"""Bad input: one clear line on stderr and a non-zero exit, never a traceback."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parent.parent


def _run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
        env={"PATH": "/usr/bin:/bin", "CUDA_VISIBLE_DEVICES": ""},
    )


def _one_error_line(proc: subprocess.CompletedProcess, needle: str) -> None:
    assert proc.returncode != 0
    err = [ln for ln in proc.stderr.splitlines() if ln.startswith("error:")]
    assert len(err) == 1, proc.stderr
    assert needle in err[0], err[0]
    assert "Traceback" not in proc.stderr


def test_unknown_task():
    _one_error_line(_run("train.py", "--task", "hoverr", "--device", "cpu"), "unknown task 'hoverr'")


def test_unknown_config_key():
    proc = _run("train.py", "--task", "hover", "--device", "cpu", "--set", "ppo.learnig_rate=1e-3")
    _one_error_line(proc, "unknown config key 'ppo.learnig_rate' for task 'hover'")


@pytest.mark.parametrize(
    ("task", "override", "message"),
    [
        ("hover", "sim.substeps=fast", "'sim.substeps' must be an integer"),
        ("hover", "termination.episode_length_s=0", "'termination.episode_length_s': must be > 0"),
        ("race_circle", "race.start_gate=middle", "invalid value for 'race.start_gate'"),
        ("hover", "termination.world_low=[5, 5, 5]", "must be below world_high"),
        ("hover", "task=drone", "invalid value for 'task'"),
    ],
)
def test_bad_config_values(task, override, message):
    from warpquad.errors import ConfigError
    from warpquad.tasks import load_task_config

    with pytest.raises(ConfigError, match=message):
        load_task_config(task, [override])


@pytest.mark.parametrize(
    ("task", "override"),
    [
        ("race_circle", "termination.world_high=[1, 1, 1]"),  # the track's box is the world box
        ("race_circle", "reset.max_tilt_rad=0.1"),  # race spawns are race.spawn_*
        ("race_circle", "hover.target_index=1"),
        ("hover", "race.gate_radius=0.3"),
        ("hover", "reward.gate_bonus=1.0"),
        ("cartpole", "controller.kp=[1, 1, 1]"),
        ("cartpole", "vehicle=cf2"),
        ("cartpole", "reward.alive=1.0"),
    ],
)
def test_keys_a_task_does_not_read_are_errors(task, override):
    """One schema per task: a key the task would silently ignore is a one-line error naming the task."""
    from warpquad.errors import ConfigError
    from warpquad.tasks import load_task_config

    key = override.split("=")[0]
    name = "race" if task.startswith("race") else task
    # The message names the key, or its section where the task has no such section.
    section = re.escape(key.split(".")[0])
    with pytest.raises(ConfigError, match=rf"unknown config key '{section}(\.\w+)?' for task '{name}'") as e:
        load_task_config(task, [override])
    assert "\n" not in str(e.value)


def test_keys_each_task_reads_are_accepted():
    from warpquad.tasks import load_task_config

    race = load_task_config("race_circle", ["reward.gate_bonus=2.0", "race.spawn_pos_noise=0.2"])
    assert race.reward.gate_bonus == 2.0 and race.race.spawn_pos_noise == 0.2
    hover = load_task_config("hover", ["termination.world_high=[2, 2, 2]", "reset.max_tilt_rad=0.1"])
    assert hover.termination.world_high == [2, 2, 2] and hover.reset.max_tilt_rad == 0.1
    cart = load_task_config("cartpole", ["cartpole.max_pos=2.0"])
    assert cart.cartpole.max_pos == 2.0


def test_only_the_projects_errors_are_one_line(capsys):
    """Bad input (config, checkpoint, device) is one line; anything else is a bug and keeps its traceback."""
    from warpquad.cli import fail
    from warpquad.errors import CheckpointError, ConfigError, DeviceError

    for err in (ConfigError("bad key"), CheckpointError("no file"), DeviceError("no GPU")):
        assert fail(err) == 2
        assert capsys.readouterr().err == f"error: {err}\n"
    for bug in (RuntimeError("CUDA error 700"), ValueError("shape mismatch"), FileNotFoundError("x")):
        with pytest.raises(type(bug)):
            fail(bug)


def test_a_bug_in_train_keeps_its_traceback():
    """A failure that is not bad input (here: a Warp error raised while the env is built) prints
    Python's traceback, not a one-line 'error:'."""
    proc = _run(
        "-c",
        "import sys, train, warpquad.tasks.quad as q; "
        "q.load_vehicle = lambda name: (_ for _ in ()).throw(RuntimeError('Warp CUDA error 700')); "
        "sys.exit(train.main(['--task', 'hover', '--device', 'cpu', '--num-envs', '4']))",
    )
    assert proc.returncode != 0
    assert "Traceback" in proc.stderr and "Warp CUDA error 700" in proc.stderr
    assert not any(line.startswith("error:") for line in proc.stderr.splitlines())


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without a GPU")
def test_cuda_without_gpu():
    _one_error_line(_run("train.py", "--task", "hover", "--device", "cuda"), "no CUDA GPU")


def test_missing_checkpoint(tmp_path):
    _one_error_line(_run("play.py", "--checkpoint", str(tmp_path / "nope.pt")), "checkpoint not found")


def test_corrupt_checkpoint(tmp_path):
    bad = tmp_path / "model_3.pt"
    bad.write_bytes(b"\x00not a checkpoint" * 10)
    _one_error_line(_run("play.py", "--checkpoint", str(bad)), "could not read checkpoint")
    _one_error_line(_run("train.py", "--resume", str(bad), "--device", "cpu"), "could not read checkpoint")


def test_device_sections(tmp_path):
    """`devices.<type>` applies for that device only, before --set; a bad section is one line."""
    from warpquad.errors import ConfigError
    from warpquad.tasks import load_task_config

    task = tmp_path / "t.yaml"
    task.write_text("task: hover\nnum_envs: 64\ndevices:\n  cpu: {num_envs: 32, ppo.num_mini_batches: 2}\n")
    assert load_task_config(str(task)).num_envs == 64
    cfg = load_task_config(str(task), device="cpu")
    assert cfg.num_envs == 32 and cfg.ppo.num_mini_batches == 2
    assert load_task_config(str(task), device="cuda:1").num_envs == 64
    assert load_task_config(str(task), ["num_envs=16"], device="cpu").num_envs == 16
    task.write_text("task: hover\ndevices:\n  tpu: {num_envs: 32}\n")
    with pytest.raises(ConfigError, match="'devices' must map cpu / cuda"):
        load_task_config(str(task), device="cpu")
    task.write_text("task: hover\ndevices:\n  cpu: {ppo.learnig_rate: 1}\n")
    with pytest.raises(ConfigError, match="unknown config key 'ppo.learnig_rate'"):
        load_task_config(str(task), device="cpu")


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_run_started_in_the_background_saves_on_sigint_and_sigterm(tmp_path, sig):
    """A script's `python train.py ... &` inherits SIGINT ignored from its shell; train.py restores
    it, so `kill -INT` saves a checkpoint there as Ctrl-C does in a terminal, and SIGTERM does too."""
    train = f"{sys.executable} train.py --task hover --device cpu --num-envs 64 --max-iterations 100000"
    train += f" --set runner.num_steps_per_env=8 --set runner.save_interval=100000 --log-dir {tmp_path}"
    proc = subprocess.Popen(
        ["bash", "-c", f"{train} & echo pid $!; wait $!"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env={"PATH": "/usr/bin:/bin", "CUDA_VISIBLE_DEVICES": "", "PYTHONUNBUFFERED": "1"},
    )
    try:
        pid = int(proc.stdout.readline().split()[1])
        lines = []
        for line in proc.stdout:  # wait for the third iteration, then interrupt
            lines.append(line)
            if re.match(r"it\s+3/", line):
                break
        os.kill(pid, sig)
        out = "".join(lines) + proc.communicate(timeout=120)[0]
    finally:
        proc.kill()
    assert "interrupted: saving a checkpoint" in out, out
    assert list(tmp_path.glob("hover/*/model_*.pt")), out
