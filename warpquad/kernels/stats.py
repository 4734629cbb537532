"""Layout of the per-run episode statistics array that the task kernels accumulate into.

The task kernel adds one finished episode's figures with atomics; the env reads the sums once
per PPO iteration (outside `step`), so no host sync happens in the hot path.
"""

import warp as wp

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

EPISODES = wp.constant(0)  # finished episodes
CRASHES = wp.constant(1)  # episodes that ended in a terminating crash (non-finite included)
TIME_OUTS = wp.constant(2)  # episodes that reached the time limit
DISTANCE_MEAN = wp.constant(3)  # sum over episodes of the episode's mean distance to target (m)
FINAL_DISTANCE = wp.constant(4)  # sum over time-outs of the distance at the time-out (m)
RETURN = wp.constant(5)  # sum of episode returns
LENGTH = wp.constant(6)  # sum of episode lengths (policy steps)
NAN_RESETS = wp.constant(7)  # envs reset because their state or action went non-finite
NUM_STATS = 8

STAT_NAMES = (
    "episodes",
    "crashes",
    "time_outs",
    "distance_mean",
    "final_distance",
    "return",
    "length",
    "nan_resets",
)


@wp.func
def record_episode(
    stats: wp.array(dtype=float),
    crashed: bool,
    time_out: bool,
    distance_mean: float,
    final_distance: float,
    ep_return: float,
    length: int,
    non_finite: bool,
):
    """Add one finished episode to the run's statistics."""
    wp.atomic_add(stats, EPISODES, 1.0)
    wp.atomic_add(stats, RETURN, ep_return)
    wp.atomic_add(stats, LENGTH, float(length))
    wp.atomic_add(stats, DISTANCE_MEAN, distance_mean)
    if crashed:
        wp.atomic_add(stats, CRASHES, 1.0)
    if time_out:
        wp.atomic_add(stats, TIME_OUTS, 1.0)
        wp.atomic_add(stats, FINAL_DISTANCE, final_distance)
    if non_finite:
        wp.atomic_add(stats, NAN_RESETS, 1.0)


LOG_NAMES = (
    "crash_rate",
    "distance_to_target_mean",
    "final_distance",
    "episode_return",
    "episode_length",
    "nan_resets",
)
NUM_LOG = 6


@wp.kernel
def episode_log_means(
    # Data in:
    stats_in: wp.array(dtype=float),
    # Data out:
    log_out: wp.array(dtype=float),
):
    """Running means over the episodes finished since the statistics were last cleared (one thread)."""
    n = wp.max(stats_in[EPISODES], 1.0)
    log_out[0] = stats_in[CRASHES] / n
    log_out[1] = stats_in[DISTANCE_MEAN] / n
    log_out[2] = stats_in[FINAL_DISTANCE] / wp.max(stats_in[TIME_OUTS], 1.0)
    log_out[3] = stats_in[RETURN] / n
    log_out[4] = stats_in[LENGTH] / n
    log_out[5] = stats_in[NAN_RESETS]
