"""Multi-gate racing: gate reward, target advance, laps, random-start resets and observations.

Reward (recipe): progress on -|p - g_target|, orientation -0.2 |q_xyz|, crash -5, alive +0.1,
plus `gate_bonus` when the drone comes within `gate_radius` of the target gate without
crashing. On a pass the target advances (looping), the potential is reset to the new target
so that the progress term has no jump, and the observation's gate slot (written after this
kernel) shows the new gate in the same step.
"""

import warp as wp

from warpquad.kernels.math import in_box, is_finite_row, potential, quat_from_euler_wxyz
from warpquad.kernels.stats import GATES, LAPS, close_step, record_lap

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.func
def race_reward(
    worldid: int,
    # Model:
    gate_pos: wp.array(dtype=wp.vec3),
    loop: bool,
    world_low: wp.vec3,
    world_high: wp.vec3,
    max_episode_steps: int,
    step_dt: float,
    gate_radius: float,
    w_progress: float,
    w_orientation: float,
    r_crash: float,
    r_alive: float,
    gate_bonus: float,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    action_in: wp.array2d(dtype=float),
    # Task state (in and out):
    target_gate_io: wp.array(dtype=int),
    potential_io: wp.array(dtype=float),
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    distance_sum_io: wp.array(dtype=float),
    gates_passed_io: wp.array(dtype=int),
    lap_start_io: wp.array(dtype=int),
    # Data out:
    episode_gates_out: wp.array(dtype=int),
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
) -> bool:
    """Reward, gate passing, termination and episode bookkeeping of one env; returns whether it ended."""
    num_gates = gate_pos.shape[0]
    finite = is_finite_row(qpos_in, worldid) and is_finite_row(qvel_in, worldid) and is_finite_row(action_in, worldid)
    steps = episode_length_io[worldid] + 1
    passed = gates_passed_io[worldid]

    reward = float(0.0)
    dist = float(0.0)
    crashed = not finite
    finished = False
    if finite:
        pos = wp.vec3(qpos_in[worldid, 0], qpos_in[worldid, 1], qpos_in[worldid, 2])
        target = target_gate_io[worldid]
        phi = potential(pos, gate_pos[target])
        dist = -phi
        q_xyz = wp.vec3(qpos_in[worldid, 4], qpos_in[worldid, 5], qpos_in[worldid, 6])
        reward = w_progress * (phi - potential_io[worldid]) + w_orientation * wp.length(q_xyz)
        potential_io[worldid] = phi
        crashed = not in_box(pos, world_low, world_high)
        if not crashed and dist < gate_radius:
            reward += gate_bonus
            passed += 1
            target += 1
            if target == num_gates:
                target = 0
                finished = not loop
            target_gate_io[worldid] = target
            # Re-base the potential on the new target: no progress jump at the switch.
            potential_io[worldid] = potential(pos, gate_pos[target])
            if passed % num_gates == 0:
                record_lap(stats_out, float(steps - lap_start_io[worldid]) * step_dt)
                lap_start_io[worldid] = steps
    gates_passed_io[worldid] = passed

    time_out = (not crashed) and (not finished) and steps >= max_episode_steps
    if crashed:
        reward += r_crash
    else:
        reward += r_alive

    done = close_step(
        worldid,
        reward,
        dist,
        steps,
        crashed or finished,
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
    if done:
        episode_gates_out[worldid] = passed  # survives the reset, for per-env evaluation
        wp.atomic_add(stats_out, GATES, float(passed))
        wp.atomic_add(stats_out, LAPS, float(passed // num_gates))
    return done


@wp.kernel
def race_task(
    # Model:
    gate_pos: wp.array(dtype=wp.vec3),
    loop: bool,
    world_low: wp.vec3,
    world_high: wp.vec3,
    max_episode_steps: int,
    step_dt: float,
    gate_radius: float,
    w_progress: float,
    w_orientation: float,
    r_crash: float,
    r_alive: float,
    gate_bonus: float,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    action_in: wp.array2d(dtype=float),
    # Task state (in and out):
    target_gate_io: wp.array(dtype=int),
    potential_io: wp.array(dtype=float),
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    distance_sum_io: wp.array(dtype=float),
    gates_passed_io: wp.array(dtype=int),
    lap_start_io: wp.array(dtype=int),
    # Data out:
    episode_gates_out: wp.array(dtype=int),
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
):
    """Reward and termination only (the env step runs `race_step`, which also resets and observes)."""
    race_reward(
        wp.tid(),
        gate_pos,
        loop,
        world_low,
        world_high,
        max_episode_steps,
        step_dt,
        gate_radius,
        w_progress,
        w_orientation,
        r_crash,
        r_alive,
        gate_bonus,
        qpos_in,
        qvel_in,
        action_in,
        target_gate_io,
        potential_io,
        episode_length_io,
        episode_return_io,
        distance_sum_io,
        gates_passed_io,
        lap_start_io,
        episode_gates_out,
        reward_out,
        time_out_out,
        done_out,
        stats_out,
    )


@wp.func
def race_spawn(
    worldid: int,
    # Model:
    gate_pos: wp.array(dtype=wp.vec3),
    random_start: bool,
    start_pos: wp.vec3,
    start_quat: wp.vec4,
    pos_noise: float,
    max_tilt: float,
    yaw_noise: float,
    max_lin_vel: float,
    max_ang_vel: float,
    # Data out:
    rng_io: wp.array(dtype=wp.uint32),
    qpos_out: wp.array2d(dtype=float),
    qvel_out: wp.array2d(dtype=float),
    target_gate_out: wp.array(dtype=int),
    potential_out: wp.array(dtype=float),
    episode_length_out: wp.array(dtype=int),
    episode_return_out: wp.array(dtype=float),
    distance_sum_out: wp.array(dtype=float),
    gates_passed_out: wp.array(dtype=int),
    lap_start_out: wp.array(dtype=int),
):
    """A fresh race episode for one env. Random start gate: spawn at gate i (perturbed), facing
    gate i+1, which is the target. Fixed start: the track's start pose (perturbed), target gate 0.
    """
    num_gates = gate_pos.shape[0]
    state = rng_io[worldid]
    noise = wp.vec3(
        wp.randf(state, -pos_noise, pos_noise),
        wp.randf(state, -pos_noise, pos_noise),
        wp.randf(state, -pos_noise, pos_noise),
    )
    roll = wp.randf(state, -max_tilt, max_tilt)
    pitch = wp.randf(state, -max_tilt, max_tilt)
    dyaw = wp.randf(state, -yaw_noise, yaw_noise)
    target = int(0)
    pos = start_pos + noise
    q = start_quat
    if random_start:
        start = wp.randi(state, 0, num_gates)
        target = (start + 1) % num_gates
        pos = gate_pos[start] + noise
        heading = gate_pos[target] - pos
        q = quat_from_euler_wxyz(roll, pitch, wp.atan2(heading[1], heading[0]) + dyaw)
    for i in range(3):
        qpos_out[worldid, i] = pos[i]
        qvel_out[worldid, i] = wp.randf(state, -max_lin_vel, max_lin_vel)
        qvel_out[worldid, 3 + i] = wp.randf(state, -max_ang_vel, max_ang_vel)
    for i in range(4):
        qpos_out[worldid, 3 + i] = q[i]
    rng_io[worldid] = state
    target_gate_out[worldid] = target
    potential_out[worldid] = potential(pos, gate_pos[target])
    episode_length_out[worldid] = 0
    episode_return_out[worldid] = 0.0
    distance_sum_out[worldid] = 0.0
    gates_passed_out[worldid] = 0
    lap_start_out[worldid] = 0


@wp.kernel
def race_reset(
    # Model:
    gate_pos: wp.array(dtype=wp.vec3),
    random_start: bool,
    start_pos: wp.vec3,
    start_quat: wp.vec4,
    pos_noise: float,
    max_tilt: float,
    yaw_noise: float,
    max_lin_vel: float,
    max_ang_vel: float,
    reset_all: bool,
    # Data in:
    done_in: wp.array(dtype=float),
    # Data out (masked):
    rng_io: wp.array(dtype=wp.uint32),
    qpos_out: wp.array2d(dtype=float),
    qvel_out: wp.array2d(dtype=float),
    target_gate_out: wp.array(dtype=int),
    potential_out: wp.array(dtype=float),
    episode_length_out: wp.array(dtype=int),
    episode_return_out: wp.array(dtype=float),
    distance_sum_out: wp.array(dtype=float),
    gates_passed_out: wp.array(dtype=int),
    lap_start_out: wp.array(dtype=int),
):
    worldid = wp.tid()
    if not reset_all and done_in[worldid] == 0.0:
        return
    race_spawn(
        worldid,
        gate_pos,
        random_start,
        start_pos,
        start_quat,
        pos_noise,
        max_tilt,
        yaw_noise,
        max_lin_vel,
        max_ang_vel,
        rng_io,
        qpos_out,
        qvel_out,
        target_gate_out,
        potential_out,
        episode_length_out,
        episode_return_out,
        distance_sum_out,
        gates_passed_out,
        lap_start_out,
    )


@wp.func
def race_obs(
    worldid: int,
    # Model:
    gate_pos: wp.array(dtype=wp.vec3),
    gate_quat: wp.array(dtype=wp.vec4),
    relative_gate: bool,
    next_next_gate: bool,
    gate_orientation: bool,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    target_gate_in: wp.array(dtype=int),
    # Data out:
    obs_out: wp.array2d(dtype=float),
):
    """13-d state + target gate position (16-d, the recipe's); optional extensions after it:
    gate relative to the drone instead of absolute, the gate after the target, the target's
    orientation quaternion (w,x,y,z)."""
    for i in range(7):
        obs_out[worldid, i] = qpos_in[worldid, i]
    for i in range(6):
        obs_out[worldid, 7 + i] = qvel_in[worldid, i]
    pos = wp.vec3(qpos_in[worldid, 0], qpos_in[worldid, 1], qpos_in[worldid, 2])
    target = target_gate_in[worldid]
    g = gate_pos[target]
    offset = wp.vec3(0.0)
    if relative_gate:
        offset = pos
    for i in range(3):
        obs_out[worldid, 13 + i] = g[i] - offset[i]
    col = int(16)
    if next_next_gate:
        g2 = gate_pos[(target + 1) % gate_pos.shape[0]]
        for i in range(3):
            obs_out[worldid, col + i] = g2[i] - offset[i]
        col += 3
    if gate_orientation:
        gq = gate_quat[target]
        for i in range(4):
            obs_out[worldid, col + i] = gq[i]


@wp.kernel
def race_observation(
    # Model:
    gate_pos: wp.array(dtype=wp.vec3),
    gate_quat: wp.array(dtype=wp.vec4),
    relative_gate: bool,
    next_next_gate: bool,
    gate_orientation: bool,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    target_gate_in: wp.array(dtype=int),
    # Data out:
    obs_out: wp.array2d(dtype=float),
):
    race_obs(
        wp.tid(),
        gate_pos,
        gate_quat,
        relative_gate,
        next_next_gate,
        gate_orientation,
        qpos_in,
        qvel_in,
        target_gate_in,
        obs_out,
    )


@wp.kernel
def race_step(
    # Model (task):
    gate_pos: wp.array(dtype=wp.vec3),
    gate_quat: wp.array(dtype=wp.vec4),
    loop: bool,
    world_low: wp.vec3,
    world_high: wp.vec3,
    max_episode_steps: int,
    step_dt: float,
    gate_radius: float,
    w_progress: float,
    w_orientation: float,
    r_crash: float,
    r_alive: float,
    gate_bonus: float,
    # Model (reset):
    random_start: bool,
    start_pos: wp.vec3,
    start_quat: wp.vec4,
    pos_noise: float,
    max_tilt: float,
    yaw_noise: float,
    max_lin_vel: float,
    max_ang_vel: float,
    # Model (observation):
    relative_gate: bool,
    next_next_gate: bool,
    gate_orientation: bool,
    # Data in:
    action_in: wp.array2d(dtype=float),
    # Data in and out (a reset rewrites the state):
    qpos_io: wp.array2d(dtype=float),
    qvel_io: wp.array2d(dtype=float),
    rng_io: wp.array(dtype=wp.uint32),
    # Task state (in and out):
    target_gate_io: wp.array(dtype=int),
    potential_io: wp.array(dtype=float),
    episode_length_io: wp.array(dtype=int),
    episode_return_io: wp.array(dtype=float),
    distance_sum_io: wp.array(dtype=float),
    gates_passed_io: wp.array(dtype=int),
    lap_start_io: wp.array(dtype=int),
    # Data out:
    episode_gates_out: wp.array(dtype=int),
    reward_out: wp.array(dtype=float),
    time_out_out: wp.array(dtype=float),
    done_out: wp.array(dtype=float),
    stats_out: wp.array(dtype=float),
    obs_out: wp.array2d(dtype=float),
):
    """After the physics substeps, in one launch: reward, gates and termination, the reset of an
    env whose episode ended, and the observation of the (possibly new) state and target."""
    worldid = wp.tid()
    done = race_reward(
        worldid,
        gate_pos,
        loop,
        world_low,
        world_high,
        max_episode_steps,
        step_dt,
        gate_radius,
        w_progress,
        w_orientation,
        r_crash,
        r_alive,
        gate_bonus,
        qpos_io,
        qvel_io,
        action_in,
        target_gate_io,
        potential_io,
        episode_length_io,
        episode_return_io,
        distance_sum_io,
        gates_passed_io,
        lap_start_io,
        episode_gates_out,
        reward_out,
        time_out_out,
        done_out,
        stats_out,
    )
    if done:
        race_spawn(
            worldid,
            gate_pos,
            random_start,
            start_pos,
            start_quat,
            pos_noise,
            max_tilt,
            yaw_noise,
            max_lin_vel,
            max_ang_vel,
            rng_io,
            qpos_io,
            qvel_io,
            target_gate_io,
            potential_io,
            episode_length_io,
            episode_return_io,
            distance_sum_io,
            gates_passed_io,
            lap_start_io,
        )
    race_obs(
        worldid,
        gate_pos,
        gate_quat,
        relative_gate,
        next_next_gate,
        gate_orientation,
        qpos_io,
        qvel_io,
        target_gate_io,
        obs_out,
    )
