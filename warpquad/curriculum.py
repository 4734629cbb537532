"""Track sampling by difficulty level, and the learning-progress curriculum that sets its weights.

The tracks of a multi-track race are grouped into levels (one per `race.generator` section, or
one per `race.tracks` entry) and stored level by level, so level k owns the contiguous track
indices [level_first[k], level_first[k] + level_count[k]). A reset draws a level from the
device array `level_weight`, then a track of it (`sample_track`, in the spawn kernel): uniformly,
or with track sampling 'failures' by the level's cumulative track shares `track_cdf`.

Every finished episode adds itself and whether it succeeded to its track's counters (one block
per CPU world shard, as the episode statistics); a level's counts are the sums over its tracks.
The host reads them once per PPO iteration (`Curriculum.read`, with the env's other metrics)
and, every `interval` iterations (`Curriculum.end_iteration`, called by the trainer), recomputes
the level weights from the learning progress of each level (the UZH idea, "Bridging Performance
and Generalization in RL for Agile Flight"): w_k proportional to |s_k(now) - s_k(previous
window)| + floor, s_k the level's success rate over the window. 'uniform' keeps every level at
1 / L. With track sampling 'failures' (hard-example replay, in the spirit of prioritized level
replay), a level's tracks are drawn in proportion to their recent failure rate plus a floor, so
the courses the policy fails on come back more often: each track's episodes and successes decay by
TRACK_DECAY per window, and its failure rate is Laplace-smoothed, (E - S + 1) / (E + 2), so a
track not yet flown counts as half failed. Weights and shares are written into the device arrays
in place, so the captured step graph reads them at its next replay without a recapture.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

TRACK_EPISODES = wp.constant(0)  # columns of a track's counters in a track-statistics block
TRACK_SUCCESSES = wp.constant(1)
TRACK_COLUMNS = wp.constant(2)
TRACK_DECAY = 0.8
"""What a track's counts keep per curriculum window ('failures'): about five windows of memory,
a few episodes per track at race_random_plane's 2,048 tracks and 4,096 envs."""
TRACK_SAMPLING = ("uniform", "failures")


@wp.struct
class TrackSampler:
    """Levels of the tracks and the weights a reset draws a level by (L levels, T tracks)."""

    level_weight: wp.array(dtype=float)  # L; the host rewrites it in place (need not sum to 1)
    level_first: wp.array(dtype=int)  # L; first track index of the level
    level_count: wp.array(dtype=int)  # L; number of its tracks (>= 1)
    track_level: wp.array(dtype=int)  # T
    track_cdf: wp.array(dtype=float)  # T; per level, the cumulative share of its tracks (the last is 1)
    weighted_tracks: bool  # draw a level's track by track_cdf (track sampling 'failures'), else uniformly


@wp.func
def sample_track(sampler: TrackSampler, rng: wp.array(dtype=wp.uint32), worldid: int) -> int:
    """A track for env `worldid`: a level drawn by weight (no draw with one level), then one of its
    tracks, uniformly or by its share (no draw with one track); the env's RNG state advances."""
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
        if sampler.weighted_tracks:  # the first track whose cumulative share exceeds u (bisection)
            u = wp.randf(state)
            lo = int(track)
            hi = int(track + count - 1)
            while lo < hi:
                mid = (lo + hi) // 2
                if sampler.track_cdf[mid] > u:
                    hi = mid
                else:
                    lo = mid + 1
            track = lo
        else:
            track += wp.randi(state, 0, count)
    rng[worldid] = state
    return track


@wp.func
def record_episode(track_stats: wp.array(dtype=float), track: int, success: bool):
    """Add a finished episode to its track's counters (the shard's block)."""
    wp.atomic_add(track_stats, track * TRACK_COLUMNS + TRACK_EPISODES, 1.0)
    if success:
        wp.atomic_add(track_stats, track * TRACK_COLUMNS + TRACK_SUCCESSES, 1.0)


def progress_weights(previous: np.ndarray, current: np.ndarray, floor: float) -> np.ndarray:
    """Sampling weights from the change of each level's success rate: |delta| + floor, normalised.
    A level without a rate (NaN: no finished episode) in either window gets only the floor."""
    delta = np.nan_to_num(np.abs(np.asarray(current) - np.asarray(previous)), nan=0.0)
    w = delta + floor
    return w / w.sum()


def failure_weights(counts: np.ndarray, floor: float) -> np.ndarray:
    """Track weights from (decayed) episode and success counts (T x 2): the Laplace-smoothed failure
    rate (E - S + 1) / (E + 2) plus floor, so an unflown track weighs 0.5 + floor."""
    episodes, successes = counts[:, 0], counts[:, 1]
    return (episodes - successes + 1.0) / (episodes + 2.0) + floor


def level_cdf(weights: np.ndarray, first: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Per level, the cumulative shares of its tracks' weights (each level's last entry exactly 1)."""
    cdf = np.empty_like(weights, dtype=np.float64)
    for f, n in zip(first, count, strict=True):
        c = np.cumsum(weights[f : f + n])
        cdf[f : f + n] = c / c[-1]
        cdf[f + n - 1] = 1.0
    return cdf


class Curriculum:
    """The track counters on the device, their host-side windows and the sampling weights.

    Args:
        track_level: Level of each track (tracks ordered level by level).
        num_shards: Counter blocks written in parallel (one per CPU world shard).
        mode: 'progress' (learning progress) or 'uniform' (fixed 1 / L: the ablation).
        interval: Iterations per window (weights are recomputed at the end of each).
        floor: Added to every level's learning progress, so that no level starves.
        track_sampling: How a level's track is drawn: 'uniform', or 'failures' (by recent failure
            rate plus `track_floor`).
        track_floor: Added to every track's failure rate ('failures'), so that no solved track starves.
    """

    def __init__(
        self,
        track_level: list[int],
        num_shards: int,
        mode: str,
        interval: int,
        floor: float,
        track_sampling: str = "uniform",
        track_floor: float = 0.1,
    ) -> None:
        levels = np.asarray(track_level, dtype=np.int64)
        if levels.size == 0 or np.any(np.diff(levels) < 0) or levels[0] != 0 or np.any(np.diff(levels) > 1):
            raise ValueError("tracks must be ordered level by level, levels numbered 0, 1, ... without gaps")
        if track_sampling not in TRACK_SAMPLING:
            raise ValueError(f"track sampling must be one of {TRACK_SAMPLING}, got {track_sampling!r}")
        self.num_levels = int(levels[-1]) + 1
        self.num_tracks = levels.size
        self.num_shards = num_shards
        self.mode = mode
        self.interval = interval
        self.floor = floor
        self.track_sampling = track_sampling
        self.track_floor = track_floor
        counts = np.bincount(levels, minlength=self.num_levels)
        self.level_first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.level_count = counts
        self.weights = np.full(self.num_levels, 1.0 / self.num_levels)
        s = TrackSampler()
        s.level_weight = wp.array(self.weights, dtype=float)
        s.level_first = wp.array(self.level_first, dtype=int)
        s.level_count = wp.array(counts, dtype=int)
        s.track_level = wp.array(levels, dtype=int)
        s.track_cdf = wp.array(level_cdf(np.ones(self.num_tracks), self.level_first, counts), dtype=float)
        s.weighted_tracks = track_sampling == "failures"
        self.sampler = s
        self.track_stats = wp.zeros(num_shards * self.num_tracks * int(TRACK_COLUMNS), dtype=float)
        self._window = np.zeros((self.num_levels, int(TRACK_COLUMNS)))  # level counts since the last update
        self._track_window = np.zeros((self.num_tracks, int(TRACK_COLUMNS)))  # track counts since then
        self._track_counts = np.zeros((self.num_tracks, int(TRACK_COLUMNS)))  # decayed ('failures')
        self._previous: np.ndarray | None = None  # the last window's success rates
        self._iterations = 0

    def block(self, shard_index: int) -> wp.array:
        """The counter block a shard's kernels add to."""
        n = self.num_tracks * int(TRACK_COLUMNS)
        return self.track_stats[shard_index * n : (shard_index + 1) * n]

    def track_counts(self) -> np.ndarray:
        """Episodes and successes per track (T x 2) since the last clearing read (one host copy)."""
        blocks = self.track_stats.numpy().reshape(self.num_shards, self.num_tracks, int(TRACK_COLUMNS))
        return blocks.sum(0).astype(np.float64)

    def track_failure(self) -> np.ndarray:
        """Each track's smoothed failure rate over its decayed counts ('failures'; else 0.5 each)."""
        return failure_weights(self._track_counts, 0.0)

    def read(self, clear: bool = True) -> dict[str, float]:
        """Each level's success rate over the episodes finished since the last clearing read (NaN:
        none) and its current weight, keyed `Curriculum/level_<k>_success` / `_weight`; with track
        sampling 'failures' also `Curriculum/tracks_failing`, the share of tracks whose smoothed
        failure rate is above one half. A clearing read moves the counts into the current window."""
        tracks = self.track_counts()
        c = np.add.reduceat(tracks, self.level_first, axis=0)
        if clear:
            self._window += c
            self._track_window += tracks
            self.track_stats.zero_()
        out = {}
        for k in range(self.num_levels):
            episodes, successes = c[k, int(TRACK_EPISODES)], c[k, int(TRACK_SUCCESSES)]
            out[f"Curriculum/level_{k}_success"] = float(successes / episodes) if episodes > 0 else math.nan
            out[f"Curriculum/level_{k}_weight"] = float(self.weights[k])
        if self.track_sampling == "failures":
            out["Curriculum/tracks_failing"] = float(np.mean(self.track_failure() > 0.5))
        return out

    def end_iteration(self) -> None:
        """Count a finished training iteration; at the end of a window, set the new weights."""
        self._iterations += 1
        if self._iterations % self.interval:
            return
        episodes = self._window[:, int(TRACK_EPISODES)]
        with np.errstate(invalid="ignore", divide="ignore"):
            rate = np.where(episodes > 0, self._window[:, int(TRACK_SUCCESSES)] / episodes, np.nan)
        if self._previous is not None:
            rate = np.where(np.isnan(rate), self._previous, rate)  # an unvisited level keeps its rate
            if self.mode == "progress":
                self.set_weights(progress_weights(self._previous, rate, self.floor))
        self._previous = rate
        self._window[:] = 0.0
        if self.track_sampling == "failures":
            self._track_counts = TRACK_DECAY * self._track_counts + self._track_window
            self._write_track_cdf()
        self._track_window[:] = 0.0

    def _write_track_cdf(self) -> None:
        w = failure_weights(self._track_counts, self.track_floor)
        self.sampler.track_cdf.assign(level_cdf(w, self.level_first, self.level_count).astype(np.float32))

    def track_shares(self) -> np.ndarray:
        """Each track's probability of being drawn once its level is (T; from the device's shares)."""
        cdf = self.sampler.track_cdf.numpy().astype(np.float64)
        shares = np.diff(cdf, prepend=0.0)
        shares[self.level_first] = cdf[self.level_first]
        return shares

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
            "track_window": self._track_window.tolist(),
            "track_counts": self._track_counts.tolist(),
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict()`'s weights, windows, track counts and iteration count (same levels
        and tracks; a checkpoint from before per-track counts restores its levels only)."""
        weights = np.asarray(state["weights"], dtype=np.float64)
        if weights.shape != (self.num_levels,):
            raise ValueError(f"the checkpoint's curriculum has {weights.size} levels, this task {self.num_levels}")
        self.set_weights(weights)
        self._window = np.asarray(state["window"], dtype=np.float64).reshape(self.num_levels, int(TRACK_COLUMNS))
        previous = state.get("previous")
        self._previous = None if previous is None else np.asarray(previous, dtype=np.float64)
        self._iterations = int(state["iterations"])
        if "track_counts" in state:
            counts = np.asarray(state["track_counts"], dtype=np.float64)
            if counts.shape != (self.num_tracks, int(TRACK_COLUMNS)):
                have = counts.shape[0]
                raise ValueError(f"the checkpoint's curriculum has {have} tracks, this task {self.num_tracks}")
            self._track_counts = counts
            self._track_window = np.asarray(state["track_window"], dtype=np.float64).reshape(counts.shape)
            if self.track_sampling == "failures":
                self._write_track_cdf()
