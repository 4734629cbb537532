"""Track sampling by difficulty level, and the learning-progress curriculum that sets its weights.

The tracks of a multi-track race are grouped into levels (one per `race.generator` section, or
one per `race.tracks` entry) and stored level by level, so level k owns the contiguous track
indices [level_first[k], level_first[k] + level_count[k]). A reset draws a level from the
device array `level_weight`, then a track of it uniformly (`sample_track`, in the spawn kernel).

Every finished episode adds itself and whether it succeeded to its level's counters (one block
per CPU world shard, as the episode statistics). The host reads them once per PPO iteration
(`Curriculum.read`, with the env's other metrics) and, every `interval` iterations
(`Curriculum.end_iteration`, called by the trainer), recomputes the weights from the learning
progress of each level (the UZH idea, "Bridging Performance and Generalization in RL for Agile
Flight"): w_k proportional to |s_k(now) - s_k(previous window)| + floor, s_k the level's success
rate over the window. The weights are written into `level_weight` in place, so the captured step
graph reads them at its next replay without a recapture. 'uniform' keeps every level at 1 / L.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

LEVEL_EPISODES = wp.constant(0)  # columns of a level's counters in a level-statistics block
LEVEL_SUCCESSES = wp.constant(1)
LEVEL_COLUMNS = wp.constant(2)


@wp.struct
class TrackSampler:
    """Levels of the tracks and the weights a reset draws a level by (L levels, T tracks)."""

    level_weight: wp.array(dtype=float)  # L; the host rewrites it in place (need not sum to 1)
    level_first: wp.array(dtype=int)  # L; first track index of the level
    level_count: wp.array(dtype=int)  # L; number of its tracks (>= 1)
    track_level: wp.array(dtype=int)  # T


@wp.func
def sample_track(sampler: TrackSampler, rng: wp.array(dtype=wp.uint32), worldid: int) -> int:
    """A track for env `worldid`: a level drawn by weight (no draw with one level), then one of its
    tracks uniformly (no draw with one track); the env's RNG state advances."""
    state = rng[worldid]
    num_levels = sampler.level_weight.shape[0]
    level = int(0)  # noqa: UP018 (variables that a dynamic loop mutates)
    if num_levels > 1:
        total = float(0.0)  # noqa: UP018
        for k in range(num_levels):
            total += sampler.level_weight[k]
        u = wp.randf(state) * total
        level = num_levels - 1
        acc = float(0.0)  # noqa: UP018
        for k in range(num_levels - 1):
            acc += sampler.level_weight[k]
            if u < acc and level == num_levels - 1:
                level = k
    track = sampler.level_first[level]
    count = sampler.level_count[level]
    if count > 1:
        track += wp.randi(state, 0, count)
    rng[worldid] = state
    return track


@wp.func
def record_level(level_stats: wp.array(dtype=float), level: int, success: bool):
    """Add a finished episode to its level's counters (the shard's block)."""
    wp.atomic_add(level_stats, level * LEVEL_COLUMNS + LEVEL_EPISODES, 1.0)
    if success:
        wp.atomic_add(level_stats, level * LEVEL_COLUMNS + LEVEL_SUCCESSES, 1.0)


def progress_weights(previous: np.ndarray, current: np.ndarray, floor: float) -> np.ndarray:
    """Sampling weights from the change of each level's success rate: |delta| + floor, normalised.
    A level without a rate (NaN: no finished episode) in either window gets only the floor."""
    delta = np.nan_to_num(np.abs(np.asarray(current) - np.asarray(previous)), nan=0.0)
    w = delta + floor
    return w / w.sum()


class Curriculum:
    """The level counters on the device, their host-side windows and the sampling weights.

    Args:
        track_level: Level of each track (tracks ordered level by level).
        num_shards: Counter blocks written in parallel (one per CPU world shard).
        mode: 'progress' (learning progress) or 'uniform' (fixed 1 / L: the ablation).
        interval: Iterations per window (weights are recomputed at the end of each).
        floor: Added to every level's learning progress, so that no level starves.
    """

    def __init__(self, track_level: list[int], num_shards: int, mode: str, interval: int, floor: float) -> None:
        levels = np.asarray(track_level, dtype=np.int64)
        if levels.size == 0 or np.any(np.diff(levels) < 0) or levels[0] != 0 or np.any(np.diff(levels) > 1):
            raise ValueError("tracks must be ordered level by level, levels numbered 0, 1, ... without gaps")
        self.num_levels = int(levels[-1]) + 1
        self.num_shards = num_shards
        self.mode = mode
        self.interval = interval
        self.floor = floor
        counts = np.bincount(levels, minlength=self.num_levels)
        self.weights = np.full(self.num_levels, 1.0 / self.num_levels)
        s = TrackSampler()
        s.level_weight = wp.array(self.weights, dtype=float)
        s.level_first = wp.array(np.concatenate([[0], np.cumsum(counts)[:-1]]), dtype=int)
        s.level_count = wp.array(counts, dtype=int)
        s.track_level = wp.array(levels, dtype=int)
        self.sampler = s
        self.level_stats = wp.zeros(num_shards * self.num_levels * int(LEVEL_COLUMNS), dtype=float)
        self._window = np.zeros((self.num_levels, int(LEVEL_COLUMNS)))  # counts since the last update
        self._previous: np.ndarray | None = None  # the last window's success rates
        self._iterations = 0

    def block(self, shard_index: int) -> wp.array:
        """The counter block a shard's kernels add to."""
        n = self.num_levels * int(LEVEL_COLUMNS)
        return self.level_stats[shard_index * n : (shard_index + 1) * n]

    def counts(self) -> np.ndarray:
        """Episodes and successes per level (L x 2) since the last clearing read (one host copy)."""
        blocks = self.level_stats.numpy().reshape(self.num_shards, self.num_levels, int(LEVEL_COLUMNS))
        return blocks.sum(0).astype(np.float64)

    def read(self, clear: bool = True) -> dict[str, float]:
        """Each level's success rate over the episodes finished since the last clearing read (NaN:
        none) and its current weight, keyed `Curriculum/level_<k>_success` / `_weight`. A clearing
        read moves the counts into the current window."""
        c = self.counts()
        if clear:
            self._window += c
            self.level_stats.zero_()
        out = {}
        for k in range(self.num_levels):
            episodes, successes = c[k, int(LEVEL_EPISODES)], c[k, int(LEVEL_SUCCESSES)]
            out[f"Curriculum/level_{k}_success"] = float(successes / episodes) if episodes > 0 else math.nan
            out[f"Curriculum/level_{k}_weight"] = float(self.weights[k])
        return out

    def end_iteration(self) -> None:
        """Count a finished training iteration; at the end of a window, set the new weights."""
        self._iterations += 1
        if self._iterations % self.interval:
            return
        episodes = self._window[:, int(LEVEL_EPISODES)]
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.where(episodes > 0, self._window[:, int(LEVEL_SUCCESSES)] / episodes, np.nan)
        if self._previous is not None:
            rate = np.where(np.isnan(rate), self._previous, rate)  # an unvisited level keeps its rate
            if self.mode == "progress":
                self.set_weights(progress_weights(self._previous, rate, self.floor))
        self._previous = rate
        self._window[:] = 0.0

    def set_weights(self, weights: np.ndarray) -> None:
        """New level weights, written into the array the spawn kernel reads (no recapture)."""
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.num_levels,) or np.any(w < 0) or not w.sum() > 0:
            raise ValueError(f"need {self.num_levels} non-negative weights with a positive sum, got {w}")
        self.weights = w / w.sum()
        self.sampler.level_weight.assign(self.weights.astype(np.float32))

    def state_dict(self) -> dict:
        """What a resumed run needs to go on sampling as this one would (checkpoints keep it)."""
        return {
            "weights": self.weights.tolist(),
            "window": self._window.tolist(),
            "previous": None if self._previous is None else self._previous.tolist(),
            "iterations": self._iterations,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict()`'s weights, window and iteration count (same number of levels)."""
        weights = np.asarray(state["weights"], dtype=np.float64)
        if weights.shape != (self.num_levels,):
            raise ValueError(f"the checkpoint's curriculum has {weights.size} levels, this task {self.num_levels}")
        self.set_weights(weights)
        self._window = np.asarray(state["window"], dtype=np.float64).reshape(self.num_levels, int(LEVEL_COLUMNS))
        previous = state.get("previous")
        self._previous = None if previous is None else np.asarray(previous, dtype=np.float64)
        self._iterations = int(state["iterations"])
