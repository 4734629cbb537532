"""Cart-pole task (the recipe's stage 1): +1 per alive step, 1,000-step cap."""

import warp as wp

from warpquad.kernels.math import is_finite_row
from warpquad.kernels.stats import record_episode

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.kernel
def cartpole_task(
    # Model:
    max_angle: float,
    max_pos: float,
    max_episode_steps: int,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    action_in: wp.array2d(dtype=float),
    # Task state (in and out):
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    # Data out:
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
):
    worldid = wp.tid()
    finite = is_finite_row(qpos_in, worldid) and is_finite_row(qvel_in, worldid) and is_finite_row(action_in, worldid)
    steps = episode_length_io[worldid] + 1
    fell = not finite
    if finite:
        fell = wp.abs(qpos_in[worldid, 1]) > max_angle or wp.abs(qpos_in[worldid, 0]) > max_pos
    time_out = (not fell) and steps >= max_episode_steps
    reward = wp.where(fell, 0.0, 1.0)
    ep_return = episode_return_io[worldid] + reward
    episode_length_io[worldid] = steps
    episode_return_io[worldid] = ep_return
    reward_out[worldid] = reward
    time_out_out[worldid] = wp.where(time_out, 1.0, 0.0)
    done = fell or time_out
    done_out[worldid] = wp.where(done, 1.0, 0.0)
    if done:
        record_episode(stats_out, fell, time_out, 0.0, 0.0, ep_return, steps, not finite)


@wp.kernel
def cartpole_observation(
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    # Data out:
    obs_out: wp.array2d(dtype=float),
):
    """Cart position, pole angle, and their velocities."""
    worldid = wp.tid()
    obs_out[worldid, 0] = qpos_in[worldid, 0]
    obs_out[worldid, 1] = qpos_in[worldid, 1]
    obs_out[worldid, 2] = qvel_in[worldid, 0]
    obs_out[worldid, 3] = qvel_in[worldid, 1]
