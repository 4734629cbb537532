"""Masked resets and the per-env RNG.

Each env owns one uint32 RNG state, seeded from (seed, env index) and advanced in place by
every draw, so envs differ from each other and a run repeats with the same seed.
A draw advances a local copy of the state, which is written back: a uint32 passed as a
@wp.func argument is a copy, so the state travels in its array.
Only envs whose `done` flag is set (or all, with `reset_all`) are touched.
"""

import warp as wp

from warpquad.kernels.math import potential, quat_from_euler_wxyz

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.kernel
def rng_init(
    # Model:
    seed: int,
    # Data out:
    rng_out: wp.array(dtype=wp.uint32),
):
    worldid = wp.tid()
    rng_out[worldid] = wp.rand_init(seed, worldid)


@wp.func
def hover_spawn(
    worldid: int,
    # Model:
    pos_low: wp.vec3,
    pos_high: wp.vec3,
    max_tilt: float,
    max_yaw: float,
    max_lin_vel: float,
    max_ang_vel: float,
    target: wp.vec3,
    # Data out:
    rng_io: wp.array(dtype=wp.uint32),
    qpos_out: wp.array2d(dtype=float),
    qvel_out: wp.array2d(dtype=float),
    potential_out: wp.array(dtype=float),
    episode_length_out: wp.array(dtype=int),
    episode_return_out: wp.array(dtype=float),
    distance_sum_out: wp.array(dtype=float),
):
    """A fresh hover episode for one env: random pose in the spawn box, random velocities."""
    state = rng_io[worldid]
    pos = wp.vec3(
        wp.randf(state, pos_low[0], pos_high[0]),
        wp.randf(state, pos_low[1], pos_high[1]),
        wp.randf(state, pos_low[2], pos_high[2]),
    )
    roll = wp.randf(state, -max_tilt, max_tilt)
    pitch = wp.randf(state, -max_tilt, max_tilt)
    yaw = wp.randf(state, -max_yaw, max_yaw)
    q = quat_from_euler_wxyz(roll, pitch, yaw)
    for i in range(3):
        qpos_out[worldid, i] = pos[i]
        qvel_out[worldid, i] = wp.randf(state, -max_lin_vel, max_lin_vel)
        qvel_out[worldid, 3 + i] = wp.randf(state, -max_ang_vel, max_ang_vel)
    for i in range(4):
        qpos_out[worldid, 3 + i] = q[i]
    rng_io[worldid] = state
    potential_out[worldid] = potential(pos, target)
    episode_length_out[worldid] = 0
    episode_return_out[worldid] = 0.0
    distance_sum_out[worldid] = 0.0


@wp.kernel
def hover_reset(
    # Model:
    pos_low: wp.vec3,
    pos_high: wp.vec3,
    max_tilt: float,
    max_yaw: float,
    max_lin_vel: float,
    max_ang_vel: float,
    target: wp.vec3,
    reset_all: bool,
    # Data in:
    done_in: wp.array(dtype=float),
    # Data out (masked):
    rng_io: wp.array(dtype=wp.uint32),
    qpos_out: wp.array2d(dtype=float),
    qvel_out: wp.array2d(dtype=float),
    potential_out: wp.array(dtype=float),
    episode_length_out: wp.array(dtype=int),
    episode_return_out: wp.array(dtype=float),
    distance_sum_out: wp.array(dtype=float),
):
    worldid = wp.tid()
    if not reset_all and done_in[worldid] == 0.0:
        return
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
        qpos_out,
        qvel_out,
        potential_out,
        episode_length_out,
        episode_return_out,
        distance_sum_out,
    )


@wp.kernel
def cartpole_reset(
    # Model:
    noise: float,
    reset_all: bool,
    # Data in:
    done_in: wp.array(dtype=float),
    # Data out (masked):
    rng_io: wp.array(dtype=wp.uint32),
    qpos_out: wp.array2d(dtype=float),
    qvel_out: wp.array2d(dtype=float),
    episode_length_out: wp.array(dtype=int),
    episode_return_out: wp.array(dtype=float),
):
    worldid = wp.tid()
    if not reset_all and done_in[worldid] == 0.0:
        return
    state = rng_io[worldid]
    for i in range(2):
        qpos_out[worldid, i] = wp.randf(state, -noise, noise)
        qvel_out[worldid, i] = wp.randf(state, -noise, noise)
    rng_io[worldid] = state
    episode_length_out[worldid] = 0
    episode_return_out[worldid] = 0.0
