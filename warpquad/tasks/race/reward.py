"""The race reward: the quadcopter terms toward the target gate, the gate rule (sphere or plane),
the target's advance and laps, termination and the episode's race statistics."""

import warp as wp

from warpquad.curriculum import record_episode
from warpquad.env import CRASHED, FINISHED, NON_FINITE, TIME_OUT, EnvBuffers, state_is_finite
from warpquad.gates import (
    GATE_CRASH,
    GATE_PASS,
    TrackTable,
    gate_position,
    segment_gate_event,
    target_pass_margin,
    to_gate_frame,
)
from warpquad.math import in_box, potential, quat_rotate_wxyz
from warpquad.stats import Stat, record_lap
from warpquad.tasks.quad import (
    QuadBuffers,
    QuadParams,
    body_position,
    close_quad_step,
    crash_or_alive,
    pay,
    shaping_reward,
)
from warpquad.tasks.race.config import RaceTerm
from warpquad.tasks.race.types import RaceBuffers, RaceParams

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.func
def race_gate(worldid: int, r: RaceParams, rb: RaceBuffers, track: int, gate: int) -> wp.vec3:
    """Env `worldid`'s gate `gate` of `track` (displaced by its offset when gate_pos_noise > 0)."""
    return gate_position(r.gates, rb.gate_offset, worldid, track, gate)


@wp.func
def race_potential(r: RaceParams, track: int, gate: int, centre: wp.vec3, pos: wp.vec3) -> float:
    """Progress potential toward gate `gate` of `track`, whose (displaced) centre is `centre`: minus
    the distance to it, the offset along the gate's lateral (y) axis scaled by race.progress_lateral
    (1: the recipe's -|p - centre|)."""
    if r.progress_lateral == 1.0:
        return potential(pos, centre)
    local = to_gate_frame(pos, centre, r.gates.world_to_gate[track, gate])
    return -wp.length(wp.vec3(local[0], r.progress_lateral * local[1], local[2]))


@wp.func
def gate_axis_penalty(pos: wp.vec3, centre: wp.vec3, world_to_gate: wp.mat33, width: float, reach: float) -> float:
    """f^2 (1 - exp(-d_n^2 / 2v)) of `reward.gate_axis`: d_n off the gate's axis, f from the distance
    to its plane (1 on the plane, 0 from `reach` on), v = max((1 - f) width / 6, 0.05)."""
    local = to_gate_frame(pos, centre, world_to_gate)
    f = wp.max(1.0 - wp.abs(local[0]) / reach, 0.0)
    v = wp.max((1.0 - f) * width / 6.0, 0.05)
    off_axis = local[1] * local[1] + local[2] * local[2]
    return f * f * (1.0 - wp.exp(-0.5 * off_axis / v))


@wp.func
def record_segment(worldid: int, gates: TrackTable, rb: RaceBuffers, pos: wp.vec3):
    """Plane gates: test the segment from `prev_pos` to `pos` against every gate of the env's track,
    or its event into `gate_event`, keep a pass's `pass_margin`, and move `prev_pos` to `pos`."""
    track = rb.track_index[worldid]
    target = rb.target_gate[worldid]
    p0 = rb.prev_pos[worldid]
    event = segment_gate_event(worldid, gates, rb.gate_offset, track, target, p0, pos)
    if (event & GATE_PASS) != 0:
        rb.pass_margin[worldid] = target_pass_margin(worldid, gates, rb.gate_offset, track, target, p0, pos)
    rb.gate_event[worldid] = rb.gate_event[worldid] | event
    rb.prev_pos[worldid] = pos


@wp.func
def view_angle(worldid: int, env: EnvBuffers, tilt: float, to_gate: wp.vec3) -> float:
    """Angle (rad) between the optical axis of a camera tilted up by `tilt` and `to_gate` (world)."""
    q = wp.vec4(env.qpos[worldid, 3], env.qpos[worldid, 4], env.qpos[worldid, 5], env.qpos[worldid, 6])
    axis = quat_rotate_wxyz(wp.normalize(q), wp.vec3(wp.cos(tilt), 0.0, wp.sin(tilt)))
    d = wp.length(to_gate)
    if d < 1.0e-6:
        return 0.0
    return wp.acos(wp.clamp(wp.dot(axis, to_gate) / d, -1.0, 1.0))


@wp.func
def race_reward(
    worldid: int,
    p: QuadParams,
    r: RaceParams,
    env: EnvBuffers,
    qb: QuadBuffers,
    rb: RaceBuffers,
) -> bool:
    """Reward, gate passing, termination and episode bookkeeping of one env; returns whether it ended."""
    track = rb.track_index[worldid]
    num_gates = r.gates.num_gates[track]
    finite = state_is_finite(worldid, env)
    steps = env.episode_length[worldid] + 1
    passed = rb.gates_passed[worldid]

    reward = float(0.0)
    dist = float(0.0)
    crashed = not finite
    finished = False
    if finite:
        pos = body_position(worldid, env)
        target = rb.target_gate[worldid]
        gate = race_gate(worldid, r, rb, track, target)
        reward = shaping_reward(worldid, p, race_potential(r, track, target, gate, pos), env, qb)
        w_body_rate = p.reward[RaceTerm.BODY_RATE]
        if w_body_rate != 0.0:
            rates = wp.vec3(env.qvel[worldid, 3], env.qvel[worldid, 4], env.qvel[worldid, 5])
            reward += pay(env, worldid, RaceTerm.BODY_RATE, w_body_rate * wp.length(rates))
        w_gate_axis = p.reward[RaceTerm.GATE_AXIS]
        if w_gate_axis != 0.0:
            width = 2.0 * r.gates.half_size[track, target][0]
            axis = gate_axis_penalty(pos, gate, r.gates.world_to_gate[track, target], width, r.gate_axis_range)
            reward += pay(env, worldid, RaceTerm.GATE_AXIS, w_gate_axis * axis)
        w_gate_view = p.reward[RaceTerm.GATE_VIEW]
        if w_gate_view != 0.0:
            reward += pay(
                env, worldid, RaceTerm.GATE_VIEW, w_gate_view * view_angle(worldid, env, r.view_tilt, gate - pos)
            )
        dist = wp.length(pos - gate)
        crashed = not in_box(pos, r.gates.world_low[track], r.gates.world_high[track])
        through = dist < r.gate_radius
        margin = 1.0 - dist / r.gate_radius
        if r.plane_gates:
            # The last substep's segment, then the substeps' events, consumed here.
            record_segment(worldid, r.gates, rb, pos)
            margin = rb.pass_margin[worldid]
            event = rb.gate_event[worldid]
            rb.gate_event[worldid] = 0
            crashed = crashed or (event & GATE_CRASH) != 0
            through = (event & GATE_PASS) != 0
        if not crashed and through:
            reward += pay(env, worldid, RaceTerm.GATE_BONUS, p.reward[RaceTerm.GATE_BONUS])
            w_gate_centre = p.reward[RaceTerm.GATE_CENTRE]
            if w_gate_centre != 0.0:
                reward += pay(env, worldid, RaceTerm.GATE_CENTRE, w_gate_centre * margin)
            passed += 1
            target += 1
            if target == num_gates:
                target = 0
                finished = not r.gates.loop[track]  # an open course is done: a success
            rb.target_gate[worldid] = target
            # Re-base the potential on the new target: no progress jump at the switch.
            qb.potential[worldid] = race_potential(r, track, target, race_gate(worldid, r, rb, track, target), pos)
            if passed % num_gates == 0:
                record_lap(env.stats, float(steps - rb.lap_start[worldid]) * r.step_dt)
                rb.lap_start[worldid] = steps
    rb.gates_passed[worldid] = passed

    time_out = (not crashed) and (not finished) and steps >= p.max_episode_steps
    reward += crash_or_alive(worldid, p, crashed, env)
    outcome = (
        wp.where(crashed, CRASHED, 0)
        | wp.where(finished, FINISHED, 0)
        | wp.where(time_out, TIME_OUT, 0)
        | wp.where(finite, 0, NON_FINITE)
    )
    done = close_quad_step(worldid, reward, dist, steps, outcome, env, qb)
    if done:
        rb.episode_gates[worldid] = passed
        wp.atomic_add(env.stats, Stat.GATES, float(passed))
        wp.atomic_add(env.stats, Stat.LAPS, float(passed // num_gates))
        # Success: a full lap without a crash, or an open course flown to its end.
        success = (not crashed) and (finished or passed >= num_gates)
        record_episode(rb.track_stats, track, success)
    return done
