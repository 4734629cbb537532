"""Cart-pole (the recipe's stage 1, Gymnasium's InvertedPendulum shape): +1 per alive step.

The episode ends when the pole tilts past `cartpole.max_angle_rad`, the cart leaves
+-`cartpole.max_pos`, the state or action goes non-finite, or at the time limit (1,000 steps).
"""

import warp as wp

from warpquad.config import ASSET_DIR, CartpoleTaskConfig
from warpquad.env import EnvBuffers, WarpEnv, begin_episode, close_step, state_is_finite
from warpquad.sim import Shard
from warpquad.stats import EPISODE_METRICS, Term, reward_metrics

# Forward-only kernels: no adjoint code to generate and compile.
wp.set_module_options({"enable_backward": False})

CTRL_SCALE = 3.0  # the actuator's ctrlrange, as in Gymnasium's InvertedPendulum


@wp.struct
class CartpoleParams:
    max_angle: float
    max_pos: float
    max_episode_steps: int
    reset_noise: float


@wp.kernel
def cartpole_force(
    # Model:
    ctrl_scale: float,
    # Data in:
    action_in: wp.array2d(dtype=float),
    # Data out:
    ctrl_out: wp.array2d(dtype=float),
):
    """Action in [-1, 1] -> the cart's motor control (a non-finite action pushes nothing)."""
    worldid = wp.tid()
    a = action_in[worldid, 0]
    if not wp.isfinite(a):
        a = 0.0
    ctrl_out[worldid, 0] = wp.clamp(a, -1.0, 1.0) * ctrl_scale


@wp.func
def cartpole_spawn(worldid: int, c: CartpoleParams, env: EnvBuffers):
    """Cart and pole near upright and at rest."""
    state = env.rng[worldid]
    for i in range(2):
        env.qpos[worldid, i] = wp.randf(state, -c.reset_noise, c.reset_noise)
        env.qvel[worldid, i] = wp.randf(state, -c.reset_noise, c.reset_noise)
    env.rng[worldid] = state
    begin_episode(worldid, env)


@wp.func
def cartpole_observation(worldid: int, env: EnvBuffers):
    """Cart position, pole angle, and their velocities."""
    env.obs[worldid, 0] = env.qpos[worldid, 0]
    env.obs[worldid, 1] = env.qpos[worldid, 1]
    env.obs[worldid, 2] = env.qvel[worldid, 0]
    env.obs[worldid, 3] = env.qvel[worldid, 1]


@wp.kernel
def cartpole_step(
    # Model:
    c: CartpoleParams,
    # Env buffers (in and out; a reset rewrites the state):
    env: EnvBuffers,
):
    """After the physics substeps: reward, termination, the reset of a finished env, the observation."""
    worldid = wp.tid()
    finite = state_is_finite(worldid, env)
    steps = env.episode_length[worldid] + 1
    fell = not finite
    if finite:
        fell = wp.abs(env.qpos[worldid, 1]) > c.max_angle or wp.abs(env.qpos[worldid, 0]) > c.max_pos
    time_out = (not fell) and steps >= c.max_episode_steps
    reward = wp.where(fell, 0.0, 1.0)
    env.term_sum[worldid, Term.ALIVE] = env.term_sum[worldid, Term.ALIVE] + reward
    if close_step(worldid, reward, steps, fell, time_out, fell, not finite, 0.0, 0.0, env):
        cartpole_spawn(worldid, c, env)
    cartpole_observation(worldid, env)


@wp.kernel
def cartpole_reset(
    # Model:
    c: CartpoleParams,
    # Env buffers (out):
    env: EnvBuffers,
):
    """A new episode in every env, and its observation (`env.reset()`)."""
    worldid = wp.tid()
    cartpole_spawn(worldid, c, env)
    cartpole_observation(worldid, env)


class CartpoleEnv(WarpEnv):
    """The recipe's stage 1: balance a pole, +1 per alive step, 1,000-step cap."""

    cfg: CartpoleTaskConfig
    num_obs = 4
    num_actions = 1
    step_kernel = cartpole_step
    reset_kernel = cartpole_reset
    metrics = EPISODE_METRICS + reward_metrics((Term.ALIVE,))

    def _mjcf(self):
        return ASSET_DIR / "cartpole.xml"

    def cartpole_params(self) -> CartpoleParams:
        cc = self.cfg.cartpole
        c = CartpoleParams()
        c.max_angle = cc.max_angle_rad
        c.max_pos = cc.max_pos
        c.max_episode_steps = self.max_episode_length
        c.reset_noise = cc.reset_noise
        return c

    def _launch_control(self, s: Shard) -> None:
        wp.launch(cartpole_force, s.n, inputs=[CTRL_SCALE, s.view(self._action)], outputs=[s.data.ctrl])

    def _task_args(self, s: Shard) -> tuple[list, list]:
        return [self.cartpole_params()], [self.env_buffers(s)]
