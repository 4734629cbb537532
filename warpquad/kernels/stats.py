"""Layout of the per-run episode statistics array that the task kernels accumulate into.

The task kernel adds one finished episode's figures with atomics; the env reads the sums once
per PPO iteration (outside `step`), so no host sync happens in the hot path. A sharded CPU env
has one block of NUM_STATS per shard (shards run in parallel threads).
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
GATES = wp.constant(8)  # sum over episodes of gates passed (race)
LAPS = wp.constant(9)  # sum over episodes of laps completed (race)
LAP_TIME = wp.constant(10)  # sum of lap times (s) of completed laps (race)
LAP_COUNT = wp.constant(11)  # completed laps (race)
BEST_LAP = wp.constant(12)  # best lap time (s); cleared to NO_LAP
NUM_STATS = 13
NO_LAP = 1.0e9

STAT_NAMES = (
    "episodes",
    "crashes",
    "time_outs",
    "distance_mean",
    "final_distance",
    "return",
    "length",
    "nan_resets",
    "gates",
    "laps",
    "lap_time",
    "lap_count",
    "best_lap",
)


@wp.func
def close_step(
    worldid: int,
    reward: float,
    dist: float,
    steps: int,
    terminated: bool,
    time_out: bool,
    crashed: bool,
    non_finite: bool,
    # Task state (in and out):
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    distance_sum_io: wp.array(dtype=float),
    # Data out:
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
) -> bool:
    """Shared end of a task kernel: per-env accumulators, the step's outputs and, when the
    episode ends (terminated or timed out), its statistics. Returns whether it ended."""
    ep_return = episode_return_io[worldid] + reward
    dist_sum = distance_sum_io[worldid] + dist
    episode_length_io[worldid] = steps
    episode_return_io[worldid] = ep_return
    distance_sum_io[worldid] = dist_sum
    reward_out[worldid] = reward
    time_out_out[worldid] = wp.where(time_out, 1.0, 0.0)
    done = terminated or time_out
    done_out[worldid] = wp.where(done, 1.0, 0.0)
    if done:
        record_episode(stats_out, crashed, time_out, dist_sum / float(steps), dist, ep_return, steps, non_finite)
    return done


@wp.func
def record_lap(stats: wp.array(dtype=float), lap_time: float):
    """Add one completed lap."""
    wp.atomic_add(stats, LAP_TIME, lap_time)
    wp.atomic_add(stats, LAP_COUNT, 1.0)
    wp.atomic_min(stats, BEST_LAP, lap_time)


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
    "gates_passed_mean",
    "laps_mean",
    "lap_time_mean_s",
    "lap_time_best_s",
)
NUM_LOG = 10


STATS_PER_SHARD = wp.constant(NUM_STATS)


@wp.func
def shard_sum(stats: wp.array(dtype=float), num_shards: int, k: int) -> float:
    """Statistic k summed over the shards' blocks."""
    total = float(0.0)
    for i in range(num_shards):
        total += stats[i * STATS_PER_SHARD + k]
    return total


@wp.kernel
def episode_log_means(
    # Model:
    num_shards: int,
    # Data in:
    stats_in: wp.array(dtype=float),
    # Data out:
    log_out: wp.array(dtype=float),
):
    """Running means over the episodes finished since the statistics were last cleared (one thread).

    Lap times are 0 until a lap is completed."""
    n = wp.max(shard_sum(stats_in, num_shards, EPISODES), 1.0)
    log_out[0] = shard_sum(stats_in, num_shards, CRASHES) / n
    log_out[1] = shard_sum(stats_in, num_shards, DISTANCE_MEAN) / n
    log_out[2] = shard_sum(stats_in, num_shards, FINAL_DISTANCE) / wp.max(
        shard_sum(stats_in, num_shards, TIME_OUTS), 1.0
    )
    log_out[3] = shard_sum(stats_in, num_shards, RETURN) / n
    log_out[4] = shard_sum(stats_in, num_shards, LENGTH) / n
    log_out[5] = shard_sum(stats_in, num_shards, NAN_RESETS)
    log_out[6] = shard_sum(stats_in, num_shards, GATES) / n
    log_out[7] = shard_sum(stats_in, num_shards, LAPS) / n
    laps = shard_sum(stats_in, num_shards, LAP_COUNT)
    best = float(NO_LAP)
    for i in range(num_shards):
        best = wp.min(best, stats_in[i * STATS_PER_SHARD + BEST_LAP])
    log_out[8] = wp.where(laps > 0.0, shard_sum(stats_in, num_shards, LAP_TIME) / wp.max(laps, 1.0), 0.0)
    log_out[9] = wp.where(laps > 0.0, best, 0.0)
