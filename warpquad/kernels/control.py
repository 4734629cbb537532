"""Action -> actuation kernels, run at every physics substep.

`ctbr_controller` closes the recipe's body-rate loop with feedback linearization,
    u = K_p (w_des - w) + w x (J w),
so the closed loop is J dw/dt = K_p (w_des - w). The mixer turns (thrust, u) into four motor
thrusts for an X layout, clips each to [0, max_thrust] and writes the resulting wrench into
`xfrc_applied` (world frame, at the centre of mass), which is cheaper in mujoco-warp than four
motor actuators (see sim.py).

Motor layout (body frame, x forward, y left, z up), d = arm_length / sqrt(2):
    m1 (+d, -d) front-right, m2 (-d, -d) back-right, m3 (-d, +d) back-left, m4 (+d, +d) front-left.
m1 and m3 spin clockwise seen from above (reaction torque +z), m2 and m4 counter-clockwise (-z).
"""

import warp as wp

from warpquad.kernels.math import quat_rotate_wxyz

# Per-motor signs of x, y and of the reaction yaw torque (same order as the layout above).
MOTOR_SX = wp.constant(wp.vec4(1.0, -1.0, -1.0, 1.0))
MOTOR_SY = wp.constant(wp.vec4(-1.0, -1.0, 1.0, 1.0))
MOTOR_SYAW = wp.constant(wp.vec4(1.0, -1.0, 1.0, -1.0))


@wp.func
def denormalize(a: float, lo: float, hi: float) -> float:
    """Map a in [-1, 1] (clipped) to [lo, hi]."""
    a = wp.clamp(a, -1.0, 1.0)
    return lo + 0.5 * (a + 1.0) * (hi - lo)


@wp.func
def mix(thrust: float, torque: wp.vec3, arm_d: float, yaw_coeff: float) -> wp.vec4:
    """Motor thrusts (N, unclipped) that produce `thrust` (N) and body `torque` (N m)."""
    t = wp.vec4(0.0)
    for i in range(4):
        t[i] = (
            0.25 * thrust
            + MOTOR_SY[i] * torque[0] / (4.0 * arm_d)
            - MOTOR_SX[i] * torque[1] / (4.0 * arm_d)
            + MOTOR_SYAW[i] * torque[2] / (4.0 * yaw_coeff)
        )
    return t


@wp.func
def motor_wrench(thrusts: wp.vec4, arm_d: float, yaw_coeff: float) -> wp.spatial_vector:
    """Body-frame (torque, total thrust) packed as (tx, ty, tz, F, 0, 0) of the four motor thrusts."""
    tx = float(0.0)
    ty = float(0.0)
    tz = float(0.0)
    f = float(0.0)
    for i in range(4):
        f += thrusts[i]
        tx += MOTOR_SY[i] * arm_d * thrusts[i]
        ty -= MOTOR_SX[i] * arm_d * thrusts[i]
        tz += MOTOR_SYAW[i] * yaw_coeff * thrusts[i]
    return wp.spatial_vector(tx, ty, tz, f, 0.0, 0.0)


@wp.kernel
def ctbr_controller(
    # Model:
    body_id: int,
    mass: float,
    inertia: wp.vec3,
    gravity: float,
    arm_d: float,
    yaw_coeff: float,
    max_thrust: float,
    kp: wp.vec3,
    f_des_g_range: wp.vec2,
    rate_limit: wp.vec3,
    # Data in:
    qpos_in: wp.array2d(dtype=float),
    qvel_in: wp.array2d(dtype=float),
    action_in: wp.array2d(dtype=float),
    # Data out:
    xfrc_applied_out: wp.array2d(dtype=wp.spatial_vector),
    motor_cmd_out: wp.array2d(dtype=float),
):
    worldid = wp.tid()

    a = wp.vec4(action_in[worldid, 0], action_in[worldid, 1], action_in[worldid, 2], action_in[worldid, 3])
    for i in range(4):
        if not wp.isfinite(a[i]):
            a = wp.vec4(0.0)  # the task kernel resets this env at the end of the step

    f_des_g = denormalize(a[0], f_des_g_range[0], f_des_g_range[1])
    w_des = wp.vec3(a[1] * rate_limit[0], a[2] * rate_limit[1], a[3] * rate_limit[2])
    for i in range(3):
        w_des[i] = wp.clamp(w_des[i], -rate_limit[i], rate_limit[i])

    w = wp.vec3(qvel_in[worldid, 3], qvel_in[worldid, 4], qvel_in[worldid, 5])
    jw = wp.cw_mul(inertia, w)
    u = wp.cw_mul(kp, w_des - w) + wp.cross(w, jw)

    thrusts = mix(f_des_g * gravity * mass, u, arm_d, yaw_coeff)
    for i in range(4):
        cmd = wp.clamp(thrusts[i] / max_thrust, 0.0, 1.0)
        motor_cmd_out[worldid, i] = cmd
        thrusts[i] = cmd * max_thrust

    wrench = motor_wrench(thrusts, arm_d, yaw_coeff)
    q = wp.vec4(qpos_in[worldid, 3], qpos_in[worldid, 4], qpos_in[worldid, 5], qpos_in[worldid, 6])
    force_world = quat_rotate_wxyz(q, wp.vec3(0.0, 0.0, wrench[3]))
    torque_world = quat_rotate_wxyz(q, wp.vec3(wrench[0], wrench[1], wrench[2]))
    # mujoco-warp's xfrc_applied is (force, torque), world frame, at the body's centre of mass.
    xfrc_applied_out[worldid, body_id] = wp.spatial_vector(force_world, torque_world)


@wp.kernel
def cartpole_force(
    # Model:
    ctrl_scale: float,
    # Data in:
    action_in: wp.array2d(dtype=float),
    # Data out:
    ctrl_out: wp.array2d(dtype=float),
):
    worldid = wp.tid()
    a = action_in[worldid, 0]
    if not wp.isfinite(a):
        a = 0.0
    ctrl_out[worldid, 0] = wp.clamp(a, -1.0, 1.0) * ctrl_scale
