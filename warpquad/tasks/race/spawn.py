"""Race resets: the env's track, a random start gate (or the track's start pose), displaced gates."""

import warp as wp

from warpquad.curriculum import sample_track
from warpquad.env import EnvBuffers
from warpquad.math import quat_from_euler_wxyz
from warpquad.tasks.quad import QuadBuffers, spawn_tail
from warpquad.tasks.race.reward import race_gate, race_potential
from warpquad.tasks.race.types import RaceBuffers, RaceParams

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.func
def race_spawn(
    worldid: int,
    r: RaceParams,
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
):
    """A fresh race episode. First the env's track (drawn when there are several). Random start
    gate: spawn at gate i (perturbed; an open course never starts at its last gate), facing gate
    i+1, which is the target, or with probability `start_pose_prob` at the track's start pose.
    Fixed start: the track's start pose (perturbed), target gate 0. With gate_pos_noise, every gate
    of the env is displaced anew first (the spawn then uses the displaced gates)."""
    track = int(0)
    if r.sampler.track_level.shape[0] > 1:  # no draw with one track: the single-track runs repeat
        track = sample_track(r.sampler, env.rng, worldid)
    rb.track_index[worldid] = track
    num_gates = r.gates.num_gates[track]
    loop = r.gates.loop[track]
    state = env.rng[worldid]
    noise = wp.vec3(
        wp.randf(state, -r.spawn_pos_noise, r.spawn_pos_noise),
        wp.randf(state, -r.spawn_pos_noise, r.spawn_pos_noise),
        wp.randf(state, -r.spawn_pos_noise, r.spawn_pos_noise),
    )
    roll = wp.randf(state, -r.spawn_max_tilt_rad, r.spawn_max_tilt_rad)
    pitch = wp.randf(state, -r.spawn_max_tilt_rad, r.spawn_max_tilt_rad)
    dyaw = wp.randf(state, -r.spawn_yaw_noise_rad, r.spawn_yaw_noise_rad)
    a = r.gates.gate_pos_noise
    if a > 0.0:  # no draws at 0: the recipe's runs repeat
        for k in range(num_gates):
            rb.gate_offset[worldid, k] = wp.vec3(wp.randf(state, -a, a), wp.randf(state, -a, a), wp.randf(state, -a, a))
    target = int(0)
    pos = r.gates.start_pos[track] + noise
    quat = r.gates.start_quat[track]
    from_start_pose = not r.random_start
    if r.random_start and r.start_pose_prob > 0.0:  # no extra draw at 0: the recipe's runs repeat
        from_start_pose = wp.randf(state) < r.start_pose_prob
    if not from_start_pose:
        start = wp.randi(state, 0, wp.where(loop, num_gates, num_gates - 1))
        target = (start + 1) % num_gates
        pos = race_gate(worldid, r, rb, track, start) + noise
        heading = race_gate(worldid, r, rb, track, target) - pos
        quat = quat_from_euler_wxyz(roll, pitch, wp.atan2(heading[1], heading[0]) + dyaw)
    rb.target_gate[worldid] = target
    rb.gates_passed[worldid] = 0
    rb.lap_start[worldid] = 0
    if r.plane_gates:  # the first segment starts at the spawn
        rb.prev_pos[worldid] = pos
        rb.gate_event[worldid] = 0
    phi = race_potential(r, track, target, race_gate(worldid, r, rb, track, target), pos)
    spawn_tail(worldid, pos, quat, r.spawn_max_lin_vel, r.spawn_max_ang_vel, phi, state, env, qb)
    if r.obs.acc >= 0:  # the first reading: at rest in the spawn's motion (specific force -g)
        rb.acc_prev_vel[worldid] = wp.vec3(env.qvel[worldid, 0], env.qvel[worldid, 1], env.qvel[worldid, 2])
    if r.obs.last_action >= 0:
        for i in range(4):
            env.action[worldid, i] = 0.0
