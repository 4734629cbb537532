"""The ceiling: a hand-fused, single-kernel Warp quadrotor env step.

One thread per world reads its state once, runs `substeps` x (CTBR rate controller, X mixer
with motor clipping, free rigid-body dynamics with the gyroscopic term, semi-implicit Euler with
a quaternion exponential update) in registers and writes the state back: what one env step
costs when nothing but the quadrotor's own equations is computed. warpquad's env step runs
mujoco-warp's general pipeline instead (~70 kernels per physics step), so this bounds how fast
a specialised simulator could go; it is a benchmark, not a simulator warpquad uses.
"""

from __future__ import annotations

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.func
def _quat_mul_wxyz(a: wp.vec4, b: wp.vec4) -> wp.vec4:
    return wp.vec4(
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    )


@wp.func
def _rotate_wxyz(q: wp.vec4, v: wp.vec3) -> wp.vec3:
    u = wp.vec3(q[1], q[2], q[3])
    return v + 2.0 * wp.cross(u, wp.cross(u, v) + q[0] * v)


@wp.kernel
def fused_quad_step(
    # Model:
    substeps: int,
    dt: float,
    mass: float,
    gravity: float,
    inertia: wp.vec3,
    arm_d: float,
    yaw_coeff: float,
    max_thrust: float,
    kp: wp.vec3,
    # Data in:
    command_in: wp.array(dtype=wp.vec4),
    # Data in/out (state):
    pos_io: wp.array(dtype=wp.vec3),
    vel_io: wp.array(dtype=wp.vec3),
    quat_io: wp.array(dtype=wp.vec4),
    omega_io: wp.array(dtype=wp.vec3),
):
    """One env step: `substeps` physics steps of controller + dynamics in registers."""
    worldid = wp.tid()
    c = command_in[worldid]
    p = pos_io[worldid]
    v = vel_io[worldid]
    q = quat_io[worldid]
    w = omega_io[worldid]
    for _ in range(substeps):
        # Rate loop with feedback linearisation, then the X mixer and motor limits.
        jw = wp.cw_mul(inertia, w)
        u = wp.cw_mul(kp, wp.vec3(c[1], c[2], c[3]) - w) + wp.cross(w, jw)
        thrust = 0.25 * c[0]
        ux = u[0] / (4.0 * arm_d)
        uy = u[1] / (4.0 * arm_d)
        uz = u[2] / (4.0 * yaw_coeff)
        t0 = wp.clamp(thrust - ux - uy + uz, 0.0, max_thrust)
        t1 = wp.clamp(thrust - ux + uy - uz, 0.0, max_thrust)
        t2 = wp.clamp(thrust + ux + uy + uz, 0.0, max_thrust)
        t3 = wp.clamp(thrust + ux - uy - uz, 0.0, max_thrust)
        torque = wp.vec3(arm_d * (-t0 - t1 + t2 + t3), arm_d * (-t0 + t1 + t2 - t3), yaw_coeff * (t0 - t1 + t2 - t3))
        # Free rigid body: body-frame Euler equations, world-frame translation.
        dw = wp.cw_div(torque - wp.cross(w, jw), inertia)
        acc = _rotate_wxyz(q, wp.vec3(0.0, 0.0, (t0 + t1 + t2 + t3) / mass)) - wp.vec3(0.0, 0.0, gravity)
        v = v + acc * dt
        p = p + v * dt
        w = w + dw * dt
        half = 0.5 * dt * w
        angle = wp.length(half)
        s = wp.where(angle > 1.0e-9, wp.sin(angle) / wp.max(angle, 1.0e-9), 1.0)
        q = wp.normalize(_quat_mul_wxyz(q, wp.vec4(wp.cos(angle), s * half[0], s * half[1], s * half[2])))
    pos_io[worldid] = p
    vel_io[worldid] = v
    quat_io[worldid] = q
    omega_io[worldid] = w
