"""Task files that inherit (`base:`), key paths in errors, parameters and reward terms declared by
their config fields, and a library as quiet as its CLI."""

from __future__ import annotations

import dataclasses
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


@pytest.mark.parametrize("path", sorted((ROOT / "bench" / "configs").glob("*.yaml")), ids=lambda p: p.stem)
def test_bench_configs_load(path):
    """The configs BENCHMARKS.md trains with still load on top of the task files they name (a key
    the schema no longer has, or a base that moved, is a ConfigError)."""
    load_task_config(str(path))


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
        ("policy.activation=silu", "'policy.activation'"),  # rsl-rl calls it 'swish'
    ],
)
def test_a_schema_check_names_the_key_where_the_file_sets_it(override, key):
    """Schemas name a field by its own name; the loader adds the section's path."""
    with pytest.raises(ConfigError, match=key):
        load_task_config("race_circle", [override])


def test_exponent_floats_are_numbers_as_in_yaml_1_2(tmp_path):
    """`2e-3` is a float on the command line and in a file (PyYAML alone reads it, and `1.5e1`, as a
    string, as YAML 1.1 does, and the learning rate's check then refused it); an int field still wants an
    integer, and a word stays a string."""
    cfg = load_task_config("hover", ["ppo.learning_rate=2e-3", "reward.crash=-1E+1", "reward.alive=1.5e1"])
    assert (cfg.ppo.learning_rate, cfg.reward.crash, cfg.reward.alive) == (0.002, -10.0, 15.0)
    assert load_task_config("hover", ["reward.alive=.5e1"]).reward.alive == 5.0
    variant = _write(tmp_path / "v.yaml", "base: hover\nppo:\n  learning_rate: 5e-4\n")
    assert load_task_config(str(variant)).ppo.learning_rate == 0.0005
    with pytest.raises(ConfigError, match="'num_envs' must be an integer, got 1000.0"):
        load_task_config("hover", ["num_envs=1e3"])
    with pytest.raises(ConfigError, match="must be a number, got '2e'"):
        load_task_config("hover", ["ppo.learning_rate=2e"])


def test_an_override_steps_into_a_list_by_index():
    """`race.generator.1.num_tracks` sets the second generator level's and nothing else; an index
    past the list's end or a name where a list is are one-line errors naming the override."""
    base = to_dict(load_task_config("race_random"))
    overrides = ["race.generator.1.num_tracks=64", "race.generator.2.gate_size.0=1.2"]
    cfg = to_dict(load_task_config("race_random", overrides))
    assert cfg["race"]["generator"][1]["num_tracks"] == 64
    assert cfg["race"]["generator"][2]["gate_size"] == [1.2, 1.5]
    cfg["race"]["generator"][1]["num_tracks"] = base["race"]["generator"][1]["num_tracks"]
    cfg["race"]["generator"][2]["gate_size"] = base["race"]["generator"][2]["gate_size"]
    assert cfg == base
    for bad, why in [
        ("race.generator.4.seed=1", "'4' is not an index of a 4-item list"),
        ("race.generator.first.seed=1", "'first' is not an index"),
        ("race.generator.0.seed.x=1", "'seed' is not a section"),
    ]:
        with pytest.raises(ConfigError, match=why) as e:
            load_task_config("race_random", [bad])
        assert bad.split("=")[0] in str(e.value) and "\n" not in str(e.value)


@pytest.mark.parametrize(
    ("task", "extra", "why"),
    [
        ("cartpole", [], "needs lean_update"),  # cart-pole trains with rsl-rl's update
        ("hover", ["ppo.lean_update=false"], "needs lean_update"),
        ("race_circle_camera", [], "CNN actor"),  # a CNN actor takes rsl-rl's update
    ],
)
def test_a_compiled_loss_where_nothing_would_compile_it_is_an_error(task, extra, why):
    """ppo.compile_loss compiles LeanPPO's MLP loss: set where that loss is not trained, it is an
    error naming the key, not a silent no-op."""
    with pytest.raises(ConfigError, match=f"'ppo.compile_loss'.*{why}"):
        load_task_config(task, [*extra, "ppo.compile_loss=true"])


@pytest.mark.parametrize(
    ("task", "extra", "why"),
    [
        ("cartpole", [], "needs lean_update"),  # rsl-rl's update has no graph
        ("hover", ["ppo.lean_update=false"], "needs lean_update"),
        ("race_circle_camera", ["ppo.lean_update=true"], "CNN actor"),  # a CNN actor takes rsl-rl's update
    ],
)
def test_a_graph_update_where_nothing_would_capture_it_is_an_error(task, extra, why):
    """ppo.graph_update captures LeanPPO's MLP update: set without it, it is an error naming the key."""
    with pytest.raises(ConfigError, match=f"'ppo.graph_update'.*{why}") as e:
        load_task_config(task, [*extra, "ppo.graph_update=true"])
    assert "\n" not in str(e.value)
    # hover's default, on both devices: LeanPPO with the captured update (eager steps on the CPU)
    for device in ("cpu", "cuda"):
        assert load_task_config("hover", device=device).ppo.graph_update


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


def test_every_number_flag_and_vector_of_a_section_is_a_parameter():
    """A config field is a kernel parameter of its name, filled by name (one line per parameter)."""
    from warpquad.buffers import fill
    from warpquad.tasks.race.config import RaceConfig
    from warpquad.tasks.race.types import RaceParams

    rc = RaceConfig(gate_radius=0.37, spawn_max_tilt_rad=0.21, obs_last_action=True, curriculum_interval=7)
    for f in dataclasses.fields(RaceConfig):
        kind = type(getattr(rc, f.name))
        assert (f.name in RaceParams.vars) == (kind in (bool, int, float)), f.name
    nested = {name: RaceParams.vars[name].type() for name in ("gates", "sampler", "obs")}
    p = fill(RaceParams, rc, step_dt=0.02, plane_gates=False, random_start=True, gravity=9.81, view_tilt=0.35, **nested)
    assert p.gate_radius == pytest.approx(0.37) and p.spawn_max_tilt_rad == pytest.approx(0.21)
    assert p.obs_last_action and p.curriculum_interval == 7


def test_short_lists_are_vectors_and_extras_override():
    import warp as wp

    from warpquad.buffers import fill, params_struct

    @dataclasses.dataclass
    class Section:
        gain: float = 1.0
        box: list[float] = dataclasses.field(default_factory=lambda: [0.0, 1.0, 2.0])
        delay: list[int] = dataclasses.field(default_factory=lambda: [0, 3])
        table: list[list[float]] = dataclasses.field(default_factory=lambda: [[1.0]])
        mode: str = "a"

    S = params_struct("S", __name__, Section, doc="test", gain=int, extra=wp.vec2)
    assert set(S.vars) == {"gain", "box", "delay", "extra"}
    assert S.vars["box"].type == wp.vec3 and S.vars["delay"].type == wp.vec2i and S.vars["gain"].type is wp.int32
    s = fill(S, Section(box=[4.0, 5.0, 6.0]), gain=2, extra=(1.0, 2.0))
    assert tuple(s.box) == (4.0, 5.0, 6.0) and tuple(s.delay) == (0, 3) and s.gain == 2


def test_reward_terms_are_the_fields_of_the_reward_section_and_extensions_keep_the_base_numbers():
    from warpquad.stats import MAX_TERMS, reward_terms
    from warpquad.tasks.quad import QuadTerm, RewardConfig
    from warpquad.tasks.race.config import RaceRewardConfig, RaceTerm

    assert [t.name.lower() for t in RaceTerm] == [f.name for f in dataclasses.fields(RaceRewardConfig)]
    assert all(RaceTerm[t.name] == t for t in QuadTerm)

    @dataclasses.dataclass
    class Extended(RewardConfig):
        jerk: float = -0.1

    terms = reward_terms("T", Extended)
    assert terms.JERK == len(QuadTerm) and terms.ALIVE == QuadTerm.ALIVE
    too_many = dataclasses.make_dataclass("Big", [(f"w{i}", float, 0.0) for i in range(MAX_TERMS + 1)])
    with pytest.raises(TypeError, match="reward terms"):
        reward_terms("Big", too_many)
