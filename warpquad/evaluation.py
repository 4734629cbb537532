"""Batched deterministic evaluation of a checkpoint, nominal or under a perturbation set.

One episode per env, all envs in one batch: gates per episode, success rate (race: a full lap
without a crash; hover: no crash), crash rate, lap times (each lap, best, mean) and max speed. A
perturbation set replaces the checkpoint's `randomize:` section (so a policy trained with
randomisation is judged on the same vehicles as one trained without), and may switch the motor
model on; it is a name from `PERTURBATIONS` or a YAML file with `randomize:` / `controller:`
sections.

`evaluate_tracks` runs the start-pose evaluation on a list of tracks (names, files or folders of
them), one row per track, with the lap time over a specialist checkpoint's where one is given.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import fields
from pathlib import Path

import numpy as np
import torch

from warpquad.config import TaskConfig
from warpquad.errors import ConfigError
from warpquad.randomize import RandomizeConfig
from warpquad.schema import TRACK_DIR, read_yaml
from warpquad.tasks.quad import QuadEnv
from warpquad.tasks.race import RaceEnv
from warpquad.tasks.race.config import track_overrides
from warpquad.tracks import load_track

# name -> overrides, given the checkpoint's config (the delay is a time, the policy rate may vary).
PERTURBATIONS: dict[str, Callable[[TaskConfig], list[str]]] = {
    "nominal": lambda cfg: [],
    "mass+20": lambda cfg: ["randomize.mass=[1.2, 1.2]"],
    "mass-20": lambda cfg: ["randomize.mass=[0.8, 0.8]"],
    "thrust-15": lambda cfg: ["randomize.thrust=[0.85, 0.85]"],
    "motor_tau_x2": lambda cfg: ["controller.motor_dynamics=true", "randomize.motor_tau=[2.0, 2.0]"],
    "delay_20ms": lambda cfg: [_delay_override(cfg, 0.02)],
    "noise": lambda cfg: [
        "randomize.obs_noise.position=0.02",
        "randomize.obs_noise.attitude=0.01",
        "randomize.obs_noise.velocity=0.1",
        "randomize.obs_noise.rates=0.1",
        "randomize.obs_noise.acceleration=0.3",  # read only by policies with the accelerometer
        "randomize.rate_bias=0.05",
    ],
}
"""The robustness sets of `play.py --perturb`: nominal; mass +-20%; thrust -15% on every motor;
motor time constant x2 (with the motor model on); a 20 ms action delay; sensor noise and gyro bias."""


def _delay_override(cfg: TaskConfig, seconds: float) -> str:
    step_dt = cfg.sim.physics_dt * cfg.sim.substeps
    n = max(1, round(seconds / step_dt))
    return f"randomize.action_delay=[{n}, {n}]"


def section_overrides(data: dict, prefix: str = "") -> list[str]:
    """`a.b=c` overrides of nested config sections (a YAML mapping)."""
    out = []
    for k, v in data.items():
        if isinstance(v, dict):
            out += section_overrides(v, f"{prefix}{k}.")
        else:
            out.append(f"{prefix}{k}={v!r}" if isinstance(v, str) else f"{prefix}{k}={v}")
    return out


def perturbation_overrides(name_or_file: str, cfg: TaskConfig) -> list[str]:
    """The config overrides of a perturbation set: the checkpoint's randomisation reset to nominal,
    then the set's own values. A task without a vehicle to perturb (cart-pole) flies only 'nominal'."""
    if not hasattr(cfg, "randomize"):
        if name_or_file == "nominal":
            return []
        raise ConfigError(f"--perturb {name_or_file}: task '{cfg.task}' has no vehicle to perturb (only 'nominal')")
    nominal = RandomizeConfig()
    reset = [f"randomize.{f.name}={getattr(nominal, f.name)}" for f in fields(nominal) if f.name != "obs_noise"]
    reset += [f"randomize.obs_noise.{f.name}=0.0" for f in fields(nominal.obs_noise)]
    if name_or_file in PERTURBATIONS:
        return reset + PERTURBATIONS[name_or_file](cfg)
    path = Path(name_or_file)
    if path.suffix not in (".yaml", ".yml") or not path.is_file():
        known = ", ".join(PERTURBATIONS)
        raise ConfigError(f"unknown perturbation '{name_or_file}' (known: {known}, or a YAML file)")
    data = read_yaml(path)
    extra = set(data) - {"randomize", "controller"}
    if extra:
        raise ConfigError(f"perturbation {path}: unknown section '{sorted(extra)[0]}' (known: controller, randomize)")
    return reset + section_overrides(data)


def start_overrides(cfg: TaskConfig, start: str = "random", perturb: str = "nominal") -> list[str]:
    """The overrides a checkpoint is flown under for evaluation: its randomisation reset to the
    perturbation set `perturb`, and for a race the start: 'random' (random start gates, no
    start-pose take-offs, whatever training mixed in) or 'pose' (the track's start pose, perturbed
    by the spawn noise)."""
    extra = perturbation_overrides(perturb, cfg)
    if cfg.task == "race":
        extra += (
            ["race.start_gate=random", "race.start_pose_prob=0.0"] if start == "random" else ["race.start_gate=fixed"]
        )
    elif start != "random":
        raise ConfigError(f"--start {start} needs a race task (this checkpoint is '{cfg.task}')")
    return extra


OWN_COURSES = ("race.curriculum=uniform", "race.track_sampling=uniform")
"""A multi-course checkpoint flown on its own courses: drawn uniformly over the levels and then over
each level's courses, whatever curriculum or replay it trained with."""


def evaluate(
    path: str | Path,
    device: str,
    episodes: int = 100,
    overrides: list[str] | None = None,
    perturb: str = "nominal",
    start: str = "random",
) -> dict:
    """Run `episodes` deterministic episodes (one per env) of a checkpoint and report them.

    start: 'random' (race: random start gates, no start-pose take-offs, whatever training mixed
    in) or 'pose' (race: the track's start pose, perturbed by the spawn noise)."""
    from warpquad.playback import load_policy
    from warpquad.training import checkpoint_config, load_checkpoint

    path = Path(path)
    cfg = checkpoint_config(path, load_checkpoint(path))
    lp = load_policy(path, episodes, device, [*start_overrides(cfg, start, perturb), *(overrides or [])])
    return run_episodes(lp.env, lp.policy) | {"perturbation": perturb, "start": start}


def race_episode_ends(
    env, new: torch.Tensor, time_outs: torch.Tensor, open_course: torch.Tensor, num_gates: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Of a race's episodes that ended this step (`new`, before the masked reset's counters move on):
    the crashes, and the open courses flown to their last gate, which end as a success. Anything
    else that is not a time-out is a crash."""
    ended = new & ~time_outs
    completed = ended & open_course & (env.episode_gates.long() >= num_gates)
    return ended & ~completed, completed


def run_episodes(env, policy) -> dict:
    """One episode in every env from a fresh reset; per-episode statistics gathered on the device.
    A multi-track race env (race_random's generated courses) flies each env's own track; its
    report adds the success by level and the share of courses flown that failed."""
    n, dev = env.num_envs, env.device
    race = isinstance(env, RaceEnv)
    obs, _ = env.reset()
    env.episode_stats(clear=True)
    first_gate = env.target_gate.long().clone() if race else None  # a random start spawns at the gate before
    if race:  # each env's first episode: its track's gate count and kind (they change at a respawn)
        track = env.track_index.long().clone()
        num_gates = env.env_num_gates.clone()
        open_course = ~env.env_loop
    finished = torch.zeros(n, dtype=torch.bool, device=dev)
    crashed = torch.zeros(n, dtype=torch.bool, device=dev)
    gates = torch.zeros(n, dtype=torch.int64, device=dev)
    max_speed = torch.zeros(n, device=dev)
    laps = torch.zeros(n, dtype=torch.int64, device=dev)
    lap_start = torch.zeros(n, dtype=torch.int64, device=dev)
    lap_times: list[torch.Tensor] = []
    completed = torch.zeros(n, dtype=torch.bool, device=dev)  # open courses flown to the end
    with torch.inference_mode():
        for t in range(env.max_episode_length):
            obs, _, done, extras = env.step(policy(obs))
            live = ~finished
            new = done.bool() & live
            max_speed = torch.where(live, torch.maximum(max_speed, env.view.qvel[:, :3].norm(dim=1)), max_speed)
            if race:
                passed = torch.where(new, env.episode_gates.long(), env.gates_passed.long())
                lap_now = live & (passed // num_gates > laps)
                if bool(lap_now.any()):
                    lap_times.append(((t + 1 - lap_start[lap_now]) * env.step_dt).float())
                    lap_start = torch.where(lap_now, t + 1, lap_start)
                    laps = torch.where(lap_now, passed // num_gates, laps)
                gates = torch.where(new, env.episode_gates.long(), gates)
            if race:
                ended, course = race_episode_ends(env, new, extras["time_outs"].bool(), open_course, num_gates)
                completed |= course
            else:
                ended = new & ~extras["time_outs"].bool()
            crashed |= ended
            finished |= new
    laps_all = torch.cat(lap_times) if lap_times else torch.zeros(0, device=dev)
    out = {
        "episodes": n,
        "episode_s": env.max_episode_length * env.step_dt,
        "crash_rate": float(crashed.float().mean()),
    }
    if isinstance(env, QuadEnv):  # a free body's speed (cart-pole's first velocities are a slider and a hinge)
        out |= {"max_speed_m_s": float(max_speed.max()), "mean_max_speed_m_s": float(max_speed.mean())}
    if race:
        # A full lap (or an open course to its end) without a crash in the episode.
        success = ((laps >= 1) | completed).logical_and(~crashed)
        out |= {
            "gates_per_episode": float(gates.float().mean()),
            "success_rate": float(success.float().mean()),
            "laps_per_episode": float(laps.float().mean()),
            "lap_time_best_s": float(laps_all.min()) if laps_all.numel() else None,
            "lap_time_mean_s": float(laps_all.mean()) if laps_all.numel() else None,
            "lap_times_s": [round(float(x), 3) for x in laps_all[:20]],
            # Where the crashes start: one deterministic failure often owns a single start.
            "crash_rate_by_first_gate": _rate_by_first_gate(first_gate, crashed),
        }
        if env.num_tracks > 1:
            out |= course_report(track.cpu().numpy(), success.cpu().numpy(), env.track_levels)
    else:
        out["success_rate"] = float((~crashed).float().mean())
        # The step kernel records the distance at each time-out before the masked reset moves the
        # quad. Only first episodes time out within the loop (a restart after a crash has less
        # than an episode left), so this is their mean; NaN when every episode crashed.
        stats = env.episode_stats(clear=True)
        if "final_distance" in stats:  # hover's
            out["final_distance_mean"] = stats["final_distance"]
    return out


def course_report(track: np.ndarray, success: np.ndarray, track_level: list[int]) -> dict:
    """Episodes on many courses (each env's track and whether it succeeded): the success rate per
    level, the courses flown, the share of them whose episodes succeeded less than half the time
    (the held-out set's bar, over every course flown), and each course's episodes and successes
    (to compare policies course by course)."""
    levels = np.asarray(track_level)
    episodes = np.bincount(track, minlength=levels.size)
    successes = np.bincount(track, weights=success.astype(float), minlength=levels.size)
    flown = episodes > 0
    rate = successes[flown] / episodes[flown]
    by_level = {}
    for k in range(int(levels.max()) + 1):
        e = episodes[levels == k].sum()
        by_level[k] = float(successes[levels == k].sum() / e) if e > 0 else None
    return {
        "success_by_level": by_level,
        "courses_flown": int(flown.sum()),
        "courses_below_half": float(np.mean(rate < 0.5)),
        "courses_never": float(np.mean(rate == 0.0)),
        "course_episodes": episodes.astype(int).tolist(),
        "course_successes": successes.astype(int).tolist(),
    }


def _rate_by_first_gate(first_gate: torch.Tensor, crashed: torch.Tensor) -> dict[int, float]:
    """Crash rate of the episodes by the gate each first flew to (only gates some episode did)."""
    starts = torch.bincount(first_gate)
    crashes = torch.bincount(first_gate[crashed], minlength=starts.numel())
    return {g: round(float(crashes[g] / starts[g]), 3) for g in range(starts.numel()) if int(starts[g]) > 0}


# -- evaluation on a list of tracks ---------------------------------------------------------------


def expand_tracks(specs: Iterable[str]) -> list[str]:
    """Track names and YAML paths as given, each folder replaced by its *.yaml / *.yml files
    (sorted by name), so that a shipped test set is one argument; an empty folder is an error."""
    out: list[str] = []
    for spec in specs:
        p = Path(spec)
        if p.is_dir():
            files = sorted(f for f in p.iterdir() if f.suffix in (".yaml", ".yml") and f.is_file())
            if not files:
                raise ConfigError(f"track folder '{spec}' holds no *.yaml track files")
            out += [str(f) for f in files]
        else:
            out.append(spec)
    return out


def lap_ratio(generalist_s: float | None, specialist_s: float | None) -> float | None:
    """Generalist's lap time over the specialist's (> 1: slower); None where either flew no lap."""
    if generalist_s is None or specialist_s is None or specialist_s <= 0.0:
        return None
    return generalist_s / specialist_s


def _track_key(spec: str) -> str:
    """One key per track file, so that a name and its path share a cached evaluation."""
    p = Path(spec)
    if p.suffix not in (".yaml", ".yml"):
        p = TRACK_DIR / f"{spec}.yaml"
    return str(p.resolve())


def _check_episodes(episodes: int, episode_s: float | None) -> None:
    """An evaluation's episode count and optional episode length, as one-line errors."""
    if episodes < 1:
        raise ConfigError(f"episodes must be >= 1, got {episodes}")
    if episode_s is not None and not episode_s > 0:
        raise ConfigError(f"episode_s must be > 0, got {episode_s}")


def _race_checkpoint(path: str | Path, role: str) -> None:
    """Refuse a missing or non-race checkpoint before any env is built."""
    from warpquad.training import checkpoint_config, load_checkpoint

    path = Path(path)
    task = checkpoint_config(path, load_checkpoint(path)).task
    if task != "race":
        raise ConfigError(f"{role} {path} is a '{task}' checkpoint: track evaluation needs a race checkpoint")


_ROW_KEYS = (
    "success_rate",
    "gates_per_episode",
    "crash_rate",
    "laps_per_episode",
    "lap_time_mean_s",
    "lap_time_best_s",
    "max_speed_m_s",
)


def evaluate_tracks(
    checkpoint: str | Path,
    tracks: Iterable[str],
    device: str,
    episodes: int = 100,
    overrides: list[str] | None = None,
    specialists: Mapping[str, str | Path | float] | None = None,
    episode_s: float | None = None,
) -> dict:
    """`evaluate(..., start='pose')` of a checkpoint on each track in turn (one batch per track),
    with, where `specialists` names a checkpoint for the track, that specialist's lap times on the
    same track under the same protocol and the ratio of the two.

    tracks: names, YAML paths or folders of YAML files (see `expand_tracks`). specialists: track
    name (its `name:`, or the file's stem, or the spec as given) -> checkpoint, or a float: the
    specialist's best lap in s as recorded earlier under the same protocol. episode_s: sets
    termination.episode_length_s (a split-S lap from the start pose takes longer than the default
    8 s episode). Every evaluation is cached by (checkpoint, track file), so a specialist is flown
    once per track. Returns {"rows": one dict per track, "summary": their means and the worst
    track, and the settings}. The ratio is of best laps: a mean would depend on how many laps each
    policy flew, since the first lap from the start pose includes the take-off."""
    _check_episodes(episodes, episode_s)
    specs = expand_tracks(tracks)
    if not specs:
        raise ConfigError("no track to evaluate")
    loaded = [load_track(s) for s in specs]  # unknown or invalid tracks fail before any flight
    specialists = dict(specialists or {})
    names = {k for s, t in zip(specs, loaded, strict=True) for k in (t.name, Path(s).stem, s)}
    unmatched = sorted(set(specialists) - names)
    if unmatched:
        known = ", ".join(t.name for t in loaded)
        raise ConfigError(f"specialist '{unmatched[0]}' matches no evaluated track (tracks: {known})")
    _race_checkpoint(checkpoint, "checkpoint")
    for ckpt in dict.fromkeys(specialists.values()):
        if isinstance(ckpt, float):
            if not ckpt > 0.0:
                raise ConfigError(f"a specialist's recorded lap must be > 0 s, got {ckpt}")
        else:
            _race_checkpoint(ckpt, "specialist")

    extra = list(overrides or [])
    tail = [] if episode_s is None else [f"termination.episode_length_s={episode_s}"]
    cache: dict[tuple[str, str], dict] = {}

    def flown(ckpt: str | Path, spec: str) -> dict:
        key = (str(Path(ckpt).resolve()), _track_key(spec))
        if key not in cache:
            cache[key] = evaluate(ckpt, device, episodes, [*extra, *track_overrides(spec), *tail], start="pose")
        return cache[key]

    rows = []
    for spec, track in zip(specs, loaded, strict=True):
        ev = flown(checkpoint, spec)
        spec_ckpt = next((specialists[k] for k in (track.name, Path(spec).stem, spec) if k in specialists), None)
        if isinstance(spec_ckpt, float):  # a recorded best lap: no flight, no success rate or mean
            sp = {"success_rate": None, "lap_time_best_s": spec_ckpt, "lap_time_mean_s": None}
        else:
            sp = flown(spec_ckpt, spec) if spec_ckpt is not None else None
        row = {
            "track": track.name,
            "file": spec,
            "gates": len(track.gates),
            "loop": track.loop,
            **{k: ev[k] for k in _ROW_KEYS},
            "specialist": None if spec_ckpt is None else str(spec_ckpt),
            "specialist_success_rate": None if sp is None else sp["success_rate"],
            "specialist_lap_time_best_s": None if sp is None else sp["lap_time_best_s"],
            "specialist_lap_time_mean_s": None if sp is None else sp["lap_time_mean_s"],
            "lap_ratio": None if sp is None else lap_ratio(ev["lap_time_best_s"], sp["lap_time_best_s"]),
            "lap_ratio_mean": None if sp is None else lap_ratio(ev["lap_time_mean_s"], sp["lap_time_mean_s"]),
        }
        rows.append(row)
    any_ev = next(iter(cache.values()))
    return {
        "checkpoint": str(checkpoint),
        "device": device,
        "episodes": episodes,
        "episode_s": any_ev["episode_s"],
        "start": "pose",
        "overrides": extra,
        "rows": rows,
        "summary": summarize_tracks(rows),
    }


FRESH_SEED_OFFSET = 1_000_000
"""Moves every generator level's seed for courses a run never trained on: training levels use
seeds below 100,000 (256-1,024 courses each from a base), the shipped held-out set 900,000-907,999."""


def evaluate_courses(
    checkpoint: str | Path,
    device: str,
    episodes: int = 4096,
    courses: str = "train",
    overrides: list[str] | None = None,
    episode_s: float | None = None,
) -> dict:
    """A checkpoint trained on many courses (race.generator or race.tracks), flown on them at once:
    `episodes` deterministic episodes, one per env, each on a course drawn uniformly over the
    levels and then over the level's courses, from the course's start pose (perturbed). courses:
    'train' (the run's own courses) or 'fresh' (generated courses only: every level's seed moved by
    FRESH_SEED_OFFSET, a new sample of the same distribution). With 2,048 courses and 4,096
    episodes this measures success on the distribution itself, where the 20-course held-out set
    measures it on a few."""
    from warpquad.training import checkpoint_config, load_checkpoint

    if courses not in ("train", "fresh"):
        raise ConfigError(f"courses must be 'train' or 'fresh', got {courses!r}")
    _check_episodes(episodes, episode_s)
    _race_checkpoint(checkpoint, "checkpoint")
    cfg = checkpoint_config(Path(checkpoint), load_checkpoint(Path(checkpoint)))
    levels = cfg.race.generator
    if courses == "fresh" and not levels:
        raise ConfigError(f"--courses fresh needs a checkpoint trained on generated courses ({checkpoint} was not)")
    if not levels and len(cfg.race.tracks) < 2:
        raise ConfigError(f"{checkpoint} was trained on one track: evaluate it with --track")
    extra = list(OWN_COURSES)
    if courses == "fresh":
        extra += [f"race.generator.{k}.seed={g.seed + FRESH_SEED_OFFSET}" for k, g in enumerate(levels)]
    if episode_s is not None:
        extra.append(f"termination.episode_length_s={episode_s}")
    ev = evaluate(checkpoint, device, episodes, [*extra, *(overrides or [])], start="pose")
    levels_flown = len(ev["success_by_level"])
    return {"checkpoint": str(checkpoint), "device": device, "courses": courses, "levels": levels_flown, **ev}


def summarize_tracks(rows: list[dict]) -> dict:
    """Means over the tracks and the worst one: a generalist is judged by its weakest track too."""
    n = len(rows)
    worst = min(rows, key=lambda r: r["success_rate"])  # the first of equals, in the given order
    ratios = [r["lap_ratio"] for r in rows if r["lap_ratio"] is not None]
    return {
        "tracks": n,
        "success_rate_mean": sum(r["success_rate"] for r in rows) / n,
        "success_rate_min": worst["success_rate"],
        "success_rate_min_track": worst["track"],
        "gates_per_episode_mean": sum(r["gates_per_episode"] for r in rows) / n,
        "crash_rate_mean": sum(r["crash_rate"] for r in rows) / n,
        "tracks_with_lap": sum(r["lap_time_best_s"] is not None for r in rows),
        "lap_ratio_mean": sum(ratios) / len(ratios) if ratios else None,
        "lap_ratio_tracks": len(ratios),
    }
