"""The race observation: RACE_SLOTS (config.py) written at the columns the env computed from it."""

import warp as wp

from warpquad.env import EnvBuffers
from warpquad.gates import gate_corner
from warpquad.math import quat_rotate_inv_wxyz
from warpquad.randomize import RandomizeParams
from warpquad.tasks.quad import QuadBuffers, body_position, state_observation
from warpquad.tasks.race.reward import race_gate
from warpquad.tasks.race.types import RaceBuffers, RaceParams

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.func
def write_vec3(obs: wp.array2d(dtype=float), worldid: int, col: int, v: wp.vec3):
    obs[worldid, col] = v[0]
    obs[worldid, col + 1] = v[1]
    obs[worldid, col + 2] = v[2]


@wp.func
def observe_gate_corners(
    worldid: int,
    col: int,
    track: int,
    gate: int,
    pos: wp.vec3,
    quat: wp.vec4,
    r: RaceParams,
    env: EnvBuffers,
    rb: RaceBuffers,
):
    """The four corners of `gate`'s opening relative to the drone at `pos`, in its body frame
    (attitude `quat`, w,x,y,z): 12 observations from column `col`."""
    centre = race_gate(worldid, r, rb, track, gate)
    gq = r.gates.quat[track, gate]
    hs = r.gates.half_size[track, gate]
    write_vec3(env.obs, worldid, col, quat_rotate_inv_wxyz(quat, gate_corner(centre, gq, hs, 1.0, 1.0) - pos))
    write_vec3(env.obs, worldid, col + 3, quat_rotate_inv_wxyz(quat, gate_corner(centre, gq, hs, -1.0, 1.0) - pos))
    write_vec3(env.obs, worldid, col + 6, quat_rotate_inv_wxyz(quat, gate_corner(centre, gq, hs, -1.0, -1.0) - pos))
    write_vec3(env.obs, worldid, col + 9, quat_rotate_inv_wxyz(quat, gate_corner(centre, gq, hs, 1.0, -1.0) - pos))


@wp.func
def next_gate_index(r: RaceParams, track: int, gate: int) -> int:
    """The gate after `gate`: a loop wraps to gate 0, an open course's last gate is followed by itself."""
    after = gate + 1
    if after == r.gates.num_gates[track]:
        after = wp.where(r.gates.loop[track], 0, gate)
    return after


@wp.func
def accelerometer_noise(worldid: int, p: RandomizeParams, rng: wp.array(dtype=wp.uint32)) -> wp.vec3:
    std = p.obs_noise.acceleration
    if std == 0.0:  # no draws: runs without it repeat
        return wp.vec3(0.0)
    state = rng[worldid]
    n = std * wp.vec3(wp.randn(state), wp.randn(state), wp.randn(state))
    rng[worldid] = state
    return n


@wp.func
def race_observation(
    worldid: int,
    r: RaceParams,
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
):
    """The slots of RACE_SLOTS that are on, each at its column in `r.obs` (-1: off): the 13-d
    state, the target gate, then the options. obs_relative_gate makes the gate slots gate -
    position. The gate after an open course's last gate is that gate again."""
    state_observation(worldid, env, qb)
    c = r.obs
    pos = body_position(worldid, env)
    track = rb.track_index[worldid]
    target = rb.target_gate[worldid]
    after = next_gate_index(r, track, target)
    offset = wp.vec3(0.0)
    if r.obs_relative_gate:
        offset = pos
    write_vec3(env.obs, worldid, c.gate, race_gate(worldid, r, rb, track, target) - offset)
    third = next_gate_index(r, track, after)
    if c.next_gate >= 0:
        write_vec3(env.obs, worldid, c.next_gate, race_gate(worldid, r, rb, track, after) - offset)
    if c.third_gate >= 0:
        write_vec3(env.obs, worldid, c.third_gate, race_gate(worldid, r, rb, track, third) - offset)
    if c.world_box >= 0:
        write_vec3(env.obs, worldid, c.world_box, pos - r.gates.world_low[track])
        write_vec3(env.obs, worldid, c.world_box + 3, r.gates.world_high[track] - pos)
    if c.gate_quat >= 0:
        gq = r.gates.quat[track, target]
        for i in range(4):
            env.obs[worldid, c.gate_quat + i] = gq[i]
    if c.gate_corners >= 0 or c.body_vel >= 0 or c.acc >= 0:
        quat = wp.vec4(env.qpos[worldid, 3], env.qpos[worldid, 4], env.qpos[worldid, 5], env.qpos[worldid, 6])
        vel = wp.vec3(env.qvel[worldid, 0], env.qvel[worldid, 1], env.qvel[worldid, 2])
        if c.gate_corners >= 0:
            observe_gate_corners(worldid, c.gate_corners, track, target, pos, quat, r, env, rb)
        if c.next_gate_corners >= 0:
            observe_gate_corners(worldid, c.next_gate_corners, track, after, pos, quat, r, env, rb)
        if c.third_gate_corners >= 0:
            observe_gate_corners(worldid, c.third_gate_corners, track, third, pos, quat, r, env, rb)
        if c.body_vel >= 0:
            write_vec3(env.obs, worldid, c.body_vel, quat_rotate_inv_wxyz(quat, vel))
        if c.acc >= 0:
            force = (vel - rb.acc_prev_vel[worldid]) / r.step_dt + wp.vec3(0.0, 0.0, r.gravity)
            rb.acc_prev_vel[worldid] = vel
            noise = accelerometer_noise(worldid, qb.dr, env.rng)
            write_vec3(env.obs, worldid, c.acc, quat_rotate_inv_wxyz(quat, force) + noise)
    if c.last_action >= 0:
        for i in range(4):
            env.obs[worldid, c.last_action + i] = env.action[worldid, i]
