"""Hover task: observation, reward and termination, one thread per env.

Reward (recipe): progress on the potential -|p - target|, orientation -0.2 |q_xyz|,
crash -5 on a terminating crash, alive +0.1 on every non-terminal step.
"""

import warp as wp

from warpquad.kernels.math import in_box, is_finite_row, potential
from warpquad.kernels.reset import hover_spawn
from warpquad.kernels.stats import close_step

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.func
def hover_reward(
    worldid: int,
    # Model:
    target: wp.vec3,
    world_low: wp.vec3,
    world_high: wp.vec3,
    max_episode_steps: int,
    w_progress: float,
    w_orientation: float,
    r_crash: float,
    r_alive: float,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    action_in: wp.array2d(dtype=float),
    # Task state (in and out):
    potential_io: wp.array(dtype=float),
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    distance_sum_io: wp.array(dtype=float),
    # Data out:
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
) -> bool:
    """Reward, termination and episode bookkeeping of one env; returns whether its episode ended."""
    finite = is_finite_row(qpos_in, worldid) and is_finite_row(qvel_in, worldid) and is_finite_row(action_in, worldid)
    steps = episode_length_io[worldid] + 1

    reward = float(0.0)
    dist = float(0.0)
    crashed = not finite
    if finite:
        pos = wp.vec3(qpos_in[worldid, 0], qpos_in[worldid, 1], qpos_in[worldid, 2])
        phi = potential(pos, target)
        dist = -phi
        progress = phi - potential_io[worldid]
        potential_io[worldid] = phi
        q_xyz = wp.vec3(qpos_in[worldid, 4], qpos_in[worldid, 5], qpos_in[worldid, 6])
        reward = w_progress * progress + w_orientation * wp.length(q_xyz)
        crashed = not in_box(pos, world_low, world_high)

    time_out = (not crashed) and steps >= max_episode_steps
    if crashed:
        reward += r_crash
    else:
        reward += r_alive

    return close_step(
        worldid,
        reward,
        dist,
        steps,
        crashed,
        time_out,
        crashed,
        not finite,
        episode_length_io,
        episode_return_io,
        distance_sum_io,
        reward_out,
        time_out_out,
        done_out,
        stats_out,
    )


@wp.kernel
def hover_task(
    # Model:
    target: wp.vec3,
    world_low: wp.vec3,
    world_high: wp.vec3,
    max_episode_steps: int,
    w_progress: float,
    w_orientation: float,
    r_crash: float,
    r_alive: float,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    action_in: wp.array2d(dtype=float),
    # Task state (in and out):
    potential_io: wp.array(dtype=float),
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    distance_sum_io: wp.array(dtype=float),
    # Data out:
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
):
    """Reward and termination only (the env step runs `hover_step`, which also resets and observes)."""
    worldid = wp.tid()
    hover_reward(
        worldid,
        target,
        world_low,
        world_high,
        max_episode_steps,
        w_progress,
        w_orientation,
        r_crash,
        r_alive,
        qpos_in,
        qvel_in,
        action_in,
        potential_io,
        episode_length_io,
        episode_return_io,
        distance_sum_io,
        reward_out,
        time_out_out,
        done_out,
        stats_out,
    )


@wp.func
def hover_obs(
    worldid: int,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    # Data out:
    obs_out: wp.array2d(dtype=float),
):
    """13-d state: position, quaternion w,x,y,z, world linear velocity, body angular velocity."""
    for i in range(7):
        obs_out[worldid, i] = qpos_in[worldid, i]
    for i in range(6):
        obs_out[worldid, 7 + i] = qvel_in[worldid, i]


@wp.kernel
def hover_observation(
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    # Data out:
    obs_out: wp.array2d(dtype=float),
):
    hover_obs(wp.tid(), qpos_in, qvel_in, obs_out)


@wp.kernel
def hover_step(
    # Model (task):
    target: wp.vec3,
    world_low: wp.vec3,
    world_high: wp.vec3,
    max_episode_steps: int,
    w_progress: float,
    w_orientation: float,
    r_crash: float,
    r_alive: float,
    # Model (reset):
    pos_low: wp.vec3,
    pos_high: wp.vec3,
    max_tilt: float,
    max_yaw: float,
    max_lin_vel: float,
    max_ang_vel: float,
    # Data in:
    action_in: wp.array2d(dtype=float),
    # Data in and out (a reset rewrites the state):
    qpos_io: wp.array2d(dtype=float),
    qvel_io: wp.array2d(dtype=float),
    rng_io: wp.array(dtype=wp.uint32),
    # Task state (in and out):
    potential_io: wp.array(dtype=float),
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    distance_sum_io: wp.array(dtype=float),
    # Data out:
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
    obs_out: wp.array2d(dtype=float),
):
    """After the physics substeps, in one launch: reward and termination, the reset of an env
    whose episode ended, and the observation of the (possibly new) state."""
    worldid = wp.tid()
    done = hover_reward(
        worldid,
        target,
        world_low,
        world_high,
        max_episode_steps,
        w_progress,
        w_orientation,
        r_crash,
        r_alive,
        qpos_io,
        qvel_io,
        action_in,
        potential_io,
        episode_length_io,
        episode_return_io,
        distance_sum_io,
        reward_out,
        time_out_out,
        done_out,
        stats_out,
    )
    if done:
        hover_spawn(
            worldid,
            pos_low,
            pos_high,
            max_tilt,
            max_yaw,
            max_lin_vel,
            max_ang_vel,
            target,
            rng_io,
            qpos_io,
            qvel_io,
            potential_io,
            episode_length_io,
            episode_return_io,
            distance_sum_io,
        )
    hover_obs(worldid, qpos_io, qvel_io, obs_out)
