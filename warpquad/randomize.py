"""Domain randomisation, action delay and observation noise of the quadcopter tasks.

Everything is drawn per env in the reset kernel (`randomize_airframe`, called by every spawn) from
the env's own RNG, so a seed repeats a run and no host code runs at a reset. With the config's
nominal defaults nothing is drawn and nothing extra is read: the recipe's runs repeat bit for bit.

Where each randomised quantity acts:
- mass and inertia: mujoco-warp's per-world `body_mass`, `body_subtreemass`, `body_inertia`
  (the model is built with one row per world only when they are randomised);
- thrust scale (per env, with a per-motor imbalance), motor time constant, rate-loop gain, body
  drag, centre-of-mass offset, gyro bias: the per-env `Airframe` the controller reads every substep;
- action delay: the controller reads the action of `delay` policy steps ago from a per-env
  history that the step kernel appends to (`push_action`);
- observation noise and gyro bias: added to the observed state (`observe_state`).
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from warpquad.config import RandomizeConfig

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})


@wp.struct
class RandomizeParams:
    """Ranges of the randomisation (scales as [low, high]) and the nominal values they scale."""

    body: bool  # mass or inertia randomised (the model rows are per world)
    airframe: bool  # something the controller reads per env is randomised
    mass: wp.vec2
    inertia: wp.vec2
    thrust: wp.vec2
    motor_imbalance: float
    motor_tau: wp.vec2
    kp: wp.vec2
    drag: wp.vec2
    com_offset: float
    rate_bias: float
    delay_low: int
    delay_high: int
    history: int  # slots of the action history (0: no delay; the buffer then has one unused slot)
    noise: bool
    noise_pos: float
    noise_att: float
    noise_vel: float
    noise_rates: float
    noise_acc: float
    body_id: int
    nominal_mass: float
    nominal_inertia: wp.vec3
    world_subtree_mass: float  # nominal subtree mass of the world body (the whole vehicle)
    hover_speed: float  # normalized rotor speed of hover, the motors' state at a spawn


@wp.struct
class Airframe:
    """Per-env vehicle state and parameters read by the controller (one shard's views)."""

    thrust_scale: wp.array(dtype=wp.vec4)
    tau_scale: wp.array(dtype=float)
    kp_scale: wp.array(dtype=float)
    drag: wp.array(dtype=wp.vec3)  # added to the vehicle's drag
    com_offset: wp.array(dtype=wp.vec3)  # body frame, m
    rate_bias: wp.array(dtype=wp.vec3)  # rad/s
    motor_speed: wp.array(dtype=wp.vec4)  # normalized rotor speeds (motor dynamics)
    thrust_gain: wp.array(dtype=float)  # thrust adaptation: measured / commanded specific force
    prev_vel: wp.array(dtype=wp.vec3)  # thrust adaptation: world linear velocity at the last substep
    prev_accel_cmd: wp.array(dtype=float)  # thrust adaptation: last substep's commanded specific force
    action_delay: wp.array(dtype=int)  # policy steps
    action_history: wp.array3d(dtype=float)  # (envs, slots, 4): action of episode step k in slot k % slots
    episode_length: wp.array(dtype=int)  # the env's counter (EnvBuffers.episode_length)
    body_mass: wp.array2d(dtype=float)  # the model's per-world rows (written only when `body`)
    body_subtreemass: wp.array2d(dtype=float)
    body_inertia: wp.array2d(dtype=wp.vec3)


def randomize_params(rc: RandomizeConfig, body_id: int, mass: float, inertia, subtree: float, hover_speed: float):
    """The kernel constants of a `randomize:` config section."""
    p = RandomizeParams()
    p.body = rc.body
    p.airframe = rc.airframe
    p.mass = wp.vec2(*rc.mass)
    p.inertia = wp.vec2(*rc.inertia)
    p.thrust = wp.vec2(*rc.thrust)
    p.motor_imbalance = rc.motor_imbalance
    p.motor_tau = wp.vec2(*rc.motor_tau)
    p.kp = wp.vec2(*rc.kp)
    p.drag = wp.vec2(*rc.drag)
    p.com_offset = rc.com_offset
    p.rate_bias = rc.rate_bias
    p.delay_low, p.delay_high = rc.action_delay
    p.history = rc.history
    n = rc.obs_noise
    p.noise = n.active
    p.noise_pos, p.noise_att, p.noise_vel, p.noise_rates = n.position, n.attitude, n.velocity, n.rates
    p.noise_acc = n.acceleration
    p.body_id = body_id
    p.nominal_mass = mass
    p.nominal_inertia = wp.vec3(*inertia)
    p.world_subtree_mass = subtree
    p.hover_speed = hover_speed
    return p


def hover_speed(mass: float, gravity: float, max_thrust: float) -> float:
    """Normalized rotor speed (thrust = max_thrust * speed^2) at which four motors carry the weight."""
    return math.sqrt(min(1.0, mass * gravity / (4.0 * max_thrust)))


@wp.func
def randomize_airframe(worldid: int, p: RandomizeParams, af: Airframe, rng_state: wp.uint32) -> wp.uint32:
    """Draw an env's vehicle for a new episode; returns the advanced RNG state.

    Every draw is a `wp.randf` on this function's own `state`: a `wp.func` helper gets a copy of
    the state, so draws inside one do not advance the caller's stream (an earlier version drew
    mass, inertia and thrust from one number that way).

    The motors start at hover speed and the action history is not cleared: the controller reads
    slot k - delay only for k >= delay, and the zero action (hover thrust, no rates) before."""
    state = rng_state
    af.motor_speed[worldid] = wp.vec4(p.hover_speed)
    # A new vehicle: the thrust adaptation starts from nominal and skips its first substep (no
    # command yet to compare with).
    af.thrust_gain[worldid] = 1.0
    af.prev_accel_cmd[worldid] = 0.0
    if p.body:
        m = p.nominal_mass * wp.randf(state, p.mass[0], p.mass[1])
        j = wp.cw_mul(
            p.nominal_inertia,
            wp.vec3(
                wp.randf(state, p.inertia[0], p.inertia[1]),
                wp.randf(state, p.inertia[0], p.inertia[1]),
                wp.randf(state, p.inertia[0], p.inertia[1]),
            ),
        )
        af.body_mass[worldid, p.body_id] = m
        af.body_subtreemass[worldid, p.body_id] = m
        af.body_subtreemass[worldid, 0] = p.world_subtree_mass - p.nominal_mass + m
        af.body_inertia[worldid, p.body_id] = j
    if p.airframe:
        k = wp.randf(state, p.thrust[0], p.thrust[1])
        imb = p.motor_imbalance
        af.thrust_scale[worldid] = k * wp.vec4(
            1.0 + wp.randf(state, -imb, imb),
            1.0 + wp.randf(state, -imb, imb),
            1.0 + wp.randf(state, -imb, imb),
            1.0 + wp.randf(state, -imb, imb),
        )
        af.tau_scale[worldid] = wp.randf(state, p.motor_tau[0], p.motor_tau[1])
        af.kp_scale[worldid] = wp.randf(state, p.kp[0], p.kp[1])
        d0, d1 = p.drag[0], p.drag[1]
        af.drag[worldid] = wp.vec3(wp.randf(state, d0, d1), wp.randf(state, d0, d1), wp.randf(state, d0, d1))
        c = p.com_offset
        af.com_offset[worldid] = wp.vec3(wp.randf(state, -c, c), wp.randf(state, -c, c), wp.randf(state, -c, c))
        r = p.rate_bias
        af.rate_bias[worldid] = wp.vec3(wp.randf(state, -r, r), wp.randf(state, -r, r), wp.randf(state, -r, r))
    if p.delay_high > 0:
        af.action_delay[worldid] = wp.randi(state, p.delay_low, p.delay_high + 1)
    return state


@wp.func
def push_action(worldid: int, step: int, action: wp.array2d(dtype=float), p: RandomizeParams, af: Airframe):
    """Keep episode step `step`'s action for the delayed controller (no-op without a history)."""
    if p.history > 0:
        k = step % p.history
        for i in range(4):
            af.action_history[worldid, k, i] = action[worldid, i]


@wp.func
def delayed_action(worldid: int, action: wp.array2d(dtype=float), af: Airframe) -> wp.vec4:
    """The action the controller flies: this step's, or the one of `delay` steps ago (zero before
    the episode had that many steps)."""
    d = af.action_delay[worldid]
    if d == 0:
        return wp.vec4(action[worldid, 0], action[worldid, 1], action[worldid, 2], action[worldid, 3])
    k = af.episode_length[worldid] - d
    if k < 0:
        return wp.vec4(0.0)
    slot = k % af.action_history.shape[1]
    h = af.action_history
    return wp.vec4(h[worldid, slot, 0], h[worldid, slot, 1], h[worldid, slot, 2], h[worldid, slot, 3])


@wp.func
def observe_state(
    worldid: int, p: RandomizeParams, af: Airframe, rng: wp.array(dtype=wp.uint32), obs: wp.array2d(dtype=float)
):
    """Add the gyro bias and fresh Gaussian noise to the 13-d state slots of `obs` (pos 0-2,
    quat 3-6, lin vel 7-9, rates 10-12)."""
    if p.airframe:
        b = af.rate_bias[worldid]
        for i in range(3):
            obs[worldid, 10 + i] = obs[worldid, 10 + i] + b[i]
    if p.noise:
        state = rng[worldid]
        for i in range(3):
            obs[worldid, i] = obs[worldid, i] + p.noise_pos * wp.randn(state)
            obs[worldid, 7 + i] = obs[worldid, 7 + i] + p.noise_vel * wp.randn(state)
            obs[worldid, 10 + i] = obs[worldid, 10 + i] + p.noise_rates * wp.randn(state)
        for i in range(4):
            obs[worldid, 3 + i] = obs[worldid, 3 + i] + p.noise_att * wp.randn(state)
        rng[worldid] = state


class AirframeArrays:
    """The arrays behind `Airframe` (allocated once, inside the env's device scope)."""

    def __init__(self, n: int, history: int, episode_length: wp.array, model, per_world: bool) -> None:
        self.thrust_scale = wp.array(np.ones((n, 4), np.float32), dtype=wp.vec4)
        self.tau_scale = wp.array(np.ones(n, np.float32), dtype=float)
        self.kp_scale = wp.array(np.ones(n, np.float32), dtype=float)
        self.drag = wp.zeros(n, dtype=wp.vec3)
        self.com_offset = wp.zeros(n, dtype=wp.vec3)
        self.rate_bias = wp.zeros(n, dtype=wp.vec3)
        self.motor_speed = wp.zeros(n, dtype=wp.vec4)
        self.thrust_gain = wp.array(np.ones(n, np.float32), dtype=float)
        self.prev_vel = wp.zeros(n, dtype=wp.vec3)
        self.prev_accel_cmd = wp.zeros(n, dtype=float)
        self.action_delay = wp.zeros(n, dtype=int)
        self.action_history = wp.zeros((n, max(history, 1), 4), dtype=float)
        self.episode_length = episode_length
        self.model = model
        self.per_world = per_world

    def view(self, s) -> Airframe:
        """Shard `s`'s rows (the model's rows only when they are per world)."""
        a = Airframe()
        for name in (
            "thrust_scale",
            "tau_scale",
            "kp_scale",
            "drag",
            "com_offset",
            "rate_bias",
            "motor_speed",
            "thrust_gain",
            "prev_vel",
            "prev_accel_cmd",
            "action_delay",
            "action_history",
            "episode_length",
        ):
            setattr(a, name, s.view(getattr(self, name)))
        m = s.model if self.per_world else self.model
        a.body_mass = m.body_mass
        a.body_subtreemass = m.body_subtreemass
        a.body_inertia = m.body_inertia
        return a
