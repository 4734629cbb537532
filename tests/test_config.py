"""Task files that inherit (`base:`), key paths in errors, and a library as quiet as its CLI."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from warpquad.config import read_task_file, resolve_task_path
from warpquad.errors import ConfigError
from warpquad.schema import to_dict
from warpquad.tasks import load_task_config

ROOT = Path(__file__).resolve().parent.parent


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_a_variant_is_its_base_plus_what_it_lists(tmp_path):
    """A variant of race_circle that changes one nested key and one list: everything else
    resolves as race_circle's, and the run's resolved config shows every key."""
    variant = _write(
        tmp_path / "v.yaml",
        "base: race_circle\nreward:\n  alive: 0.0\npolicy:\n  actor_hidden_dims: [32]\n",
    )
    base, derived = to_dict(load_task_config("race_circle")), to_dict(load_task_config(str(variant)))
    assert derived["reward"]["alive"] == 0.0 and derived["policy"]["actor_hidden_dims"] == [32]
    assert derived["reward"]["gate_bonus"] == base["reward"]["gate_bonus"] == 5.0  # merged, not replaced
    derived["reward"]["alive"], derived["policy"]["actor_hidden_dims"] = base["reward"]["alive"], [64, 64]
    assert derived == base


def test_a_chain_of_bases_and_relative_paths(tmp_path):
    _write(tmp_path / "a.yaml", "base: race_splits\nseed: 5\n")
    b = _write(tmp_path / "b.yaml", "base: a.yaml\nnum_envs: 8\n")
    cfg = load_task_config(str(b))
    assert (cfg.seed, cfg.num_envs, cfg.race.track, cfg.reward.alive) == (5, 8, "split_s", 0.0)
    assert "base" not in read_task_file(b)


def test_shipped_variants_say_what_they_change():
    """race_splits is race_circle on another track with its reward and length: its file says so."""
    text = resolve_task_path("race_splits").read_text()
    assert "base: race_circle" in text and "ppo:" not in text
    splits, circle = to_dict(load_task_config("race_splits")), to_dict(load_task_config("race_circle"))
    assert splits["ppo"] == circle["ppo"] and splits["race"]["track"] == "split_s"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("base: no_such_task\n", "unknown task 'no_such_task'"),
        ("base: [race_circle]\n", "'base' must name a task"),
        ("base: loop.yaml\n", "'base' chain loops"),
    ],
)
def test_bad_bases_are_one_line_errors(tmp_path, text, message):
    path = _write(tmp_path / "loop.yaml", text)
    with pytest.raises(ConfigError, match=message) as e:
        load_task_config(str(path))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("sim.substeps=0", "'sim.substeps'"),
        ("race.spawn_max_tilt_rad=-1", "'race.spawn_max_tilt_rad'"),
        ("randomize.obs_noise.rates=-1", "'randomize.obs_noise.rates'"),
        ("controller.kp=[1, 2]", "'controller.kp'"),
    ],
)
def test_a_schema_check_names_the_key_where_the_file_sets_it(override, key):
    """Schemas name a field by its own name; the loader adds the section's path."""
    with pytest.raises(ConfigError, match=key):
        load_task_config("race_circle", [override])


def _run(code: str, **env: str) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "WARPQUAD_VERBOSE"} | env
    return subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=600, env=environ
    )


def test_the_library_is_quiet_and_can_be_made_verbose():
    """make_env from Python prints nothing of Warp's (no banner, no module-load lines), as train.py
    does; WARPQUAD_VERBOSE=1 brings Warp's own log back."""
    code = "import warpquad; warpquad.make_env('hover', num_envs=4)"
    quiet = _run(code)
    assert quiet.returncode == 0, quiet.stderr
    assert quiet.stdout == "" and "Module " not in quiet.stderr and "initialized" not in quiet.stderr
    loud = _run(code, WARPQUAD_VERBOSE="1")
    assert loud.returncode == 0 and "Warp " in loud.stdout + loud.stderr and "Module " in loud.stdout + loud.stderr
