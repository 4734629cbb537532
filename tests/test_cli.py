"""Bad input: one clear line on stderr and a non-zero exit, never a traceback."""

from __future__ import annotations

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
    _one_error_line(proc, "unknown config key 'ppo.learnig_rate'")


def test_bad_config_value():
    proc = _run("train.py", "--task", "hover", "--device", "cpu", "--set", "sim.substeps=fast")
    _one_error_line(proc, "'sim.substeps' must be an integer")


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
    from warpquad.config import ConfigError, load_task_config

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
