"""Typed task configuration: dataclasses, YAML loading and `--set a.b=c` overrides.

Each task has its own schema (`CartpoleTaskConfig`, `HoverTaskConfig`, `RaceTaskConfig`), holding
only the sections and keys that task reads, so a key the task would ignore is an error rather than
a silent no-op. Loading is strict: an unknown key or a value of the wrong type raises `ConfigError`
with a one-line message that names the key (and the task).

Task files and tracks ship inside the package (`warpquad/cfg/`) and are found through
`importlib.resources`, so a plain (non-editable) install has them; YAML paths work too.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import yaml

from warpquad.errors import ConfigError

CFG_DIR = Path(str(resources.files("warpquad") / "cfg"))
ASSET_DIR = Path(str(resources.files("warpquad") / "assets"))


@dataclass
class SimConfig:
    """Physics stepping."""

    physics_dt: float = 0.005
    """MuJoCo timestep in seconds (one controller + physics substep)."""
    substeps: int = 4
    """Physics substeps per policy step; step_dt = physics_dt * substeps (0.02 s = 50 Hz)."""
    use_graph: bool = True
    """Capture the whole env step as one Warp graph and replay it (False: launch eagerly, for debugging)."""
    cpu_threads: int = 0
    """CPU only: split the worlds into this many shards, each replayed as its own graph by its own
    thread (Warp runs a CPU kernel on one thread). 0: one per core, at most 8; 1: no split."""
    min_worlds_per_thread: int = 256
    """CPU only: fewer worlds than this per shard are not split further (threads cost ~0.1 ms a step)."""

    def __post_init__(self) -> None:
        _require(self.physics_dt > 0, "sim.physics_dt", "must be > 0")
        _require(self.substeps >= 1, "sim.substeps", "must be >= 1")
        _require(self.cpu_threads >= 0, "sim.cpu_threads", "must be >= 0")
        _require(self.min_worlds_per_thread >= 1, "sim.min_worlds_per_thread", "must be >= 1")


@dataclass
class ControllerConfig:
    """CTBR rate loop: u = K_p (w_des - w) + w x (J w), then the mixer."""

    kp: list[float] = field(default_factory=lambda: [1.0e-3, 1.0e-3, 6.0e-4])
    """Proportional rate gain per body axis (roll, pitch, yaw) in N m / (rad/s)."""
    f_des_g_range: list[float] = field(default_factory=lambda: [0.0, 2.0])
    """Collective thrust range in units of g (mass-normalized); action -1 -> low, +1 -> high."""
    rate_limit_rad_s: list[float] = field(default_factory=lambda: [10.0, 10.0, 3.0])
    """Body-rate command range (roll, pitch, yaw) in rad/s; action +-1 -> +-limit."""
    motor_dynamics: bool = False
    """Rotor speeds follow their commands with the vehicle's first-order `motor_tau` (and its
    `min_thrust`); False: ideal motors, thrust = command at once (the recipe)."""
    thrust_adaptation_tau: float = 0.0
    """Time constant (s) of the collective-thrust adaptation; 0: off (the recipe). On, the controller
    estimates per env how much body-z specific force its thrust command buys (an IMU reading beside
    its own command, as PX4's hover-thrust estimator does) and divides the command by that ratio,
    so an action asks for the same acceleration on a heavier, lighter or weaker vehicle."""

    def __post_init__(self) -> None:
        _require(len(self.kp) == 3 and min(self.kp) > 0, "controller.kp", "needs 3 positive gains")
        lo_hi = self.f_des_g_range
        _require(len(lo_hi) == 2 and 0 <= lo_hi[0] < lo_hi[1], "controller.f_des_g_range", "needs [low, high]")
        rl = self.rate_limit_rad_s
        _require(len(rl) == 3 and min(rl) > 0, "controller.rate_limit_rad_s", "needs 3 positive limits")
        _require(self.thrust_adaptation_tau >= 0, "controller.thrust_adaptation_tau", "must be >= 0 (0: off)")


@dataclass
class TerminationConfig:
    """When an episode ends by time."""

    episode_length_s: float = 8.0
    """Time-out after this many seconds (400 policy steps at 50 Hz)."""

    def __post_init__(self) -> None:
        _require(self.episode_length_s > 0, "termination.episode_length_s", "must be > 0")


@dataclass
class HoverTerminationConfig(TerminationConfig):
    """Time-out and the world box of the hover task."""

    world_low: list[float] = field(default_factory=lambda: [-3.0, -3.0, 0.0])
    """Lower corner of the world box; leaving it (or z below it: the floor) is a crash (m)."""
    world_high: list[float] = field(default_factory=lambda: [3.0, 3.0, 3.0])
    """Upper corner of the world box (m)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _require(len(self.world_low) == 3 and len(self.world_high) == 3, "termination.world_low", "need 3 values")
        ordered = all(lo < hi for lo, hi in zip(self.world_low, self.world_high, strict=True))
        _require(ordered, "termination.world_low", "must be below world_high on every axis")


@dataclass
class RewardConfig:
    """Per-step reward terms of the quadcopter tasks (the recipe's hover reward by default)."""

    progress: float = 1.0
    """Weight of potential(t) - potential(t-1), potential = -distance to the target (m)."""
    orientation: float = -0.2
    """Weight of |q_xyz|, the norm of the attitude quaternion's vector part."""
    crash: float = -5.0
    """Reward on a terminating crash."""
    alive: float = 0.1
    """Reward on every non-terminal step."""


@dataclass
class RaceRewardConfig(RewardConfig):
    """The quadcopter reward terms plus the gate bonus and a body-rate penalty."""

    gate_bonus: float = 5.0
    """Reward for passing the target gate."""
    body_rate: float = 0.0
    """Weight of |omega| (rad/s), the body-rate norm, every step (Swift's reward penalises it;
    off in the recipe's tasks). Use a negative weight."""


@dataclass
class SpawnConfig:
    """Random initial states of the hover task, drawn per env in the reset kernel."""

    pos_low: list[float] = field(default_factory=lambda: [-1.0, -1.0, 0.5])
    """Lower corner of the spawn box (m)."""
    pos_high: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.5])
    """Upper corner of the spawn box (m)."""
    max_tilt_rad: float = 0.3
    """Roll and pitch drawn uniformly in +-max_tilt_rad."""
    max_yaw_rad: float = 3.14159
    """Yaw drawn uniformly in +-max_yaw_rad."""
    max_lin_vel: float = 0.5
    """Each linear velocity component uniform in +-max_lin_vel (m/s)."""
    max_ang_vel: float = 1.0
    """Each body rate component uniform in +-max_ang_vel (rad/s)."""

    def __post_init__(self) -> None:
        _require(len(self.pos_low) == 3 and len(self.pos_high) == 3, "reset.pos_low/pos_high", "need 3 values")
        ordered = all(lo <= hi for lo, hi in zip(self.pos_low, self.pos_high, strict=True))
        _require(ordered, "reset.pos_low", "must be <= pos_high")


@dataclass
class HoverConfig:
    """The hover task's target."""

    targets: list[list[float]] = field(default_factory=lambda: [[0.0, 0.0, 1.0], [1.0, -1.0, 1.5], [-1.0, 1.0, 0.5]])
    """Candidate hover targets (m), world frame."""
    target_index: int = 0
    """Which of `targets` this run flies to."""

    def __post_init__(self) -> None:
        _require(all(len(t) == 3 for t in self.targets), "hover.targets", "each target needs 3 values")
        _require(
            0 <= self.target_index < len(self.targets), "hover.target_index", f"must be in [0, {len(self.targets)})"
        )

    @property
    def target(self) -> list[float]:
        return self.targets[self.target_index]


@dataclass
class RaceConfig:
    """Multi-gate racing (the recipe's stage 3), on one track or on many at once."""

    track: str | None = None
    """Track name (warpquad/cfg/tracks/<track>.yaml) or a track YAML path; its world box is the crash box.
    Set one of track, tracks and generator; none of them: circle."""
    tracks: list[str] = field(default_factory=list)
    """Many tracks at once (names or YAML paths), each its own difficulty level; every reset draws
    the env's track (by the curriculum's level weights), and each track's world box is its crash box."""
    generator: list[TrackGeneratorConfig] = field(default_factory=list)
    """Many generated tracks (warpquad.trackgen): one section per difficulty level, each the limits
    of a TrackGenConfig plus num_tracks and seed (track j of a level: generate_track(limits, seed + j))."""
    curriculum: Literal["uniform", "progress"] = "uniform"
    """How resets pick a level: 'uniform' (each level alike, the ablation) or 'progress' (by learning
    progress: the change of the level's success rate over the last curriculum_interval iterations)."""
    curriculum_interval: int = 10
    """PPO iterations per curriculum window (the weights are recomputed at the end of each)."""
    curriculum_floor: float = 0.02
    """Added to every level's learning progress |delta success|, so that no level is dropped."""
    gate_mode: Literal["sphere", "plane"] = "sphere"
    """'sphere' (the recipe): a pass is coming within `gate_radius` of the target gate's centre.
    'plane': a pass is crossing the target gate's plane forward (+x) inside its opening, tested on
    every physics substep's segment; crossing any gate's plane within its frame border is a crash."""
    gate_radius: float = 0.5
    """'sphere' gates: a gate is passed when the drone comes within this distance of its centre (m)."""
    gate_border: float = 0.1
    """'plane' gates: width of the frame around each opening (m); a crossing there is a crash."""
    gate_pos_noise: float = 0.0
    """Per-episode gate displacement, uniform per axis in +- this (m), drawn per env and gate at
    every reset; reward, gate test and observation all see the displaced gates. 0: fixed gates."""
    start_gate: Literal["random", "fixed"] = "random"
    """'random': spawn at a random gate i, target i+1 (the recipe); 'fixed': the track's start pose, target gate 0."""
    start_pose_prob: float = 0.0
    """With 'random' start gates: this fraction of resets spawns at the track's start pose (target
    gate 0) instead, so that the policy also learns the take-off a race, and play.py, begins with."""
    spawn_pos_noise: float = 0.1
    """Spawn position perturbation, uniform per axis in +- this (m)."""
    spawn_max_tilt_rad: float = 0.1
    """Random-start roll and pitch, uniform in +- this."""
    spawn_yaw_noise_rad: float = 0.3
    """Random-start yaw perturbation around the heading to the target gate."""
    spawn_max_lin_vel: float = 0.2
    """Spawn linear velocity, uniform per axis in +- this (m/s)."""
    spawn_max_ang_vel: float = 0.2
    """Spawn body rates, uniform per axis in +- this (rad/s)."""
    obs_relative_gate: bool = False
    """Gate slots hold gate - position instead of absolute gate positions (recipe: absolute)."""
    obs_next_next_gate: bool = False
    """Append the gate after the target (3 more observations)."""
    obs_gate_orientation: bool = False
    """Append the target gate's quaternion w,x,y,z (4 more observations)."""
    obs_gate_frame: bool = False
    """Append the target gate's four opening corners relative to the drone, in the body frame (12
    more; 24 with obs_next_next_gate, which adds the next gate's). Corners in gate coordinates
    (y, z) = (+w/2, +h/2), (-w/2, +h/2), (-w/2, -h/2), (+w/2, -h/2)."""
    obs_body_velocity: bool = False
    """Append the linear velocity in the body frame (3 more)."""
    obs_acceleration: bool = False
    """Append the accelerometer's reading (3 more): the specific force of the last policy step,
    (v_t - v_t-1) / dt + (0, 0, g), in the body frame (m/s^2; +g along body z at rest). With
    obs_last_action a memoryless policy sees what its command did, so it can tell a heavy or weak
    vehicle from a nominal one."""
    obs_last_action: bool = False
    """Append the action of this step (4 more; zeros after a reset)."""

    def __post_init__(self) -> None:
        given = [k for k, v in (("track", self.track), ("tracks", self.tracks), ("generator", self.generator)) if v]
        _require(
            len(given) <= 1,
            "race." + "/".join(given),
            "race.track, race.tracks and race.generator exclude each other: set one "
            "(race.track=null drops a task's track)",
        )
        if not given:
            self.track = "circle"
        _require(all(self.tracks), "race.tracks", "needs track names or YAML paths")
        _require(self.curriculum_interval >= 1, "race.curriculum_interval", "must be >= 1")
        _require(self.curriculum_floor > 0, "race.curriculum_floor", "must be > 0")
        _require(self.gate_radius > 0, "race.gate_radius", "must be > 0")
        _require(0.0 <= self.start_pose_prob <= 1.0, "race.start_pose_prob", "must be in [0, 1]")
        for name in ("spawn_pos_noise", "spawn_max_tilt_rad", "spawn_yaw_noise_rad", "spawn_max_lin_vel"):
            _require(getattr(self, name) >= 0, f"race.{name}", "must be >= 0")
        _require(self.spawn_max_ang_vel >= 0, "race.spawn_max_ang_vel", "must be >= 0")
        _require(self.gate_border >= 0, "race.gate_border", "must be >= 0")
        _require(self.gate_pos_noise >= 0, "race.gate_pos_noise", "must be >= 0")

    @property
    def num_obs(self) -> int:
        gates = 1 + self.obs_next_next_gate
        return (
            13
            + 3 * gates
            + 4 * self.obs_gate_orientation
            + 12 * gates * self.obs_gate_frame
            + 3 * self.obs_body_velocity
            + 3 * self.obs_acceleration
            + 4 * self.obs_last_action
        )


@dataclass
class CartpoleConfig:
    """The cart-pole task (Gymnasium InvertedPendulum shape)."""

    max_angle_rad: float = 0.2
    """The episode ends when |pole angle| exceeds this."""
    max_pos: float = 1.0
    """The episode ends when |cart position| exceeds this (m)."""
    reset_noise: float = 0.01
    """qpos and qvel uniform in +-reset_noise at reset."""

    def __post_init__(self) -> None:
        _require(self.max_angle_rad > 0 and self.max_pos > 0, "cartpole.max_angle_rad/max_pos", "must be > 0")
        _require(self.reset_noise >= 0, "cartpole.reset_noise", "must be >= 0")


@dataclass
class PPOConfig:
    """rsl-rl PPO hyperparameters (passed through to `rsl_rl.algorithms.PPO`)."""

    learning_rate: float = 1.0e-3
    """Adam step size (initial value under the adaptive schedule)."""
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    """'adaptive' scales the learning rate to keep the KL near desired_kl."""
    desired_kl: float = 0.01
    """Target KL for the adaptive schedule."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Minibatches per epoch."""
    clip_param: float = 0.2
    """PPO ratio clip."""
    gamma: float = 0.99
    """Discount factor."""
    lam: float = 0.95
    """GAE lambda."""
    value_loss_coef: float = 1.0
    """Value loss weight."""
    entropy_coef: float = 0.005
    """Entropy bonus weight."""
    max_grad_norm: float = 1.0
    """Gradient norm clip."""
    use_clipped_value_loss: bool = True
    """Clip value updates to +-clip_param (slows critics whose returns are large, e.g. +1 per step)."""


@dataclass
class PolicyConfig:
    """Actor and critic MLPs."""

    actor_hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of the actor."""
    critic_hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of the critic."""
    activation: str = "elu"
    """Activation function name understood by rsl-rl."""
    init_std: float = 1.0
    """Initial action standard deviation (normalized action units)."""
    distribution: Literal["gaussian", "beta"] = "gaussian"
    """Action distribution: a Gaussian (clipped to [-1, 1] by the env) or a Beta on [-1, 1]. A
    Gaussian whose mean sits at a bound flies its deterministic mean with more thrust than its
    clipped samples averaged in training; a Beta's mean is what its samples average."""
    std_type: Literal["scalar", "log"] = "scalar"
    """Parameterize the learnable std directly ('scalar') or as log-std ('log', multiplicative steps)."""
    obs_normalization: bool = True
    """Running mean/std normalization of observations (saved with the policy)."""


@dataclass
class RunnerConfig:
    """Training loop."""

    num_steps_per_env: int = 24
    """Rollout length per env per PPO iteration."""
    max_iterations: int = 100
    """PPO iterations of a run."""
    save_interval: int = 50
    """Write a checkpoint every this many iterations (plus on Ctrl-C and at the end)."""
    torch_threads: int = 0
    """torch.set_num_threads for the update; 0 keeps torch's default."""
    goal_crash_rate: float | None = None
    """Goal: an iteration's crash_rate at or below this (None: no condition)."""
    goal_final_distance: float | None = None
    """Goal: an iteration's final_distance (m, at time-outs) at or below this."""
    goal_episode_length: float | None = None
    """Goal: an iteration's mean episode length (steps) at or above this."""
    goal_gates_passed: float | None = None
    """Goal: an iteration's mean gates passed per episode at or above this (race)."""
    goal_window: int = 3
    """Goal metrics are averaged over at least this many last iterations..."""
    goal_min_episodes: int = 500
    """...and over as many more as it takes to cover this many finished episodes (weighted by
    episodes), so that a small batch, which ends few episodes per iteration, is judged on as
    much evidence as a large one (4,096 envs end ~250 episodes per iteration)."""
    stop_at_goal: bool = False
    """Stop training at the first iteration that meets every goal condition."""


def _range(value: list[float], key: str, low: float = 0.0) -> None:
    _require(len(value) == 2 and low <= value[0] <= value[1], key, f"needs [low, high] with {low} <= low <= high")


@dataclass
class ObservationNoiseConfig:
    """Zero-mean Gaussian noise on the observed state, drawn afresh every policy step (std per slot)."""

    position: float = 0.0
    """m."""
    attitude: float = 0.0
    """Added to each quaternion component (w, x, y, z), unitless."""
    velocity: float = 0.0
    """m/s."""
    rates: float = 0.0
    """rad/s (on top of the per-episode rate bias)."""
    acceleration: float = 0.0
    """m/s^2, on the accelerometer slots (race.obs_acceleration)."""

    def __post_init__(self) -> None:
        for name in ("position", "attitude", "velocity", "rates", "acceleration"):
            _require(getattr(self, name) >= 0, f"randomize.obs_noise.{name}", "must be >= 0")

    @property
    def active(self) -> bool:
        return max(self.position, self.attitude, self.velocity, self.rates, self.acceleration) > 0


@dataclass
class RandomizeConfig:
    """Domain randomisation, resampled per env at every reset in the reset kernel.

    Scales multiply the vehicle's nominal value and are drawn uniformly in [low, high]; the
    defaults are nominal, so the section is off unless a range is widened. The controller keeps
    flying with the nominal mass, inertia and gains: it does not know the randomised vehicle."""

    mass: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """Scale of the body mass (mujoco-warp per-world `body_mass`)."""
    inertia: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """Scale of each diagonal inertia element, drawn per axis (per-world `body_inertia`)."""
    thrust: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """Scale of the motors' thrust (and yaw torque) coefficient, one per env for all four motors."""
    motor_imbalance: float = 0.0
    """Each motor's scale is further multiplied by 1 + uniform(+- this): a few % between motors of
    one vehicle (independent per-motor draws over a wide range make every vehicle lopsided)."""
    motor_tau: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """Scale of the vehicle's motor time constant (needs controller.motor_dynamics)."""
    kp: list[float] = field(default_factory=lambda: [1.0, 1.0])
    """Scale of the rate controller's gains (one per env, all axes)."""
    drag: list[float] = field(default_factory=lambda: [0.0, 0.0])
    """Added linear body drag per axis, N/(m/s), drawn per axis on top of the vehicle's."""
    com_offset: float = 0.0
    """Centre-of-mass offset from the thrust centre, uniform per body axis in +- this (m)."""
    action_delay: list[int] = field(default_factory=lambda: [0, 0])
    """The action reaches the controller this many policy steps late, drawn per episode in [low, high]."""
    max_action_delay: int = 0
    """Length of the per-env action history (>= action_delay's high; raise it to evaluate longer
    delays with the same buffers); 0: action_delay's high."""
    rate_bias: float = 0.0
    """IMU-like gyro bias, uniform per axis in +- this (rad/s), seen by the observation and the
    rate loop alike."""
    obs_noise: ObservationNoiseConfig = field(default_factory=ObservationNoiseConfig)

    def __post_init__(self) -> None:
        for name in ("mass", "inertia", "thrust", "motor_tau", "kp"):
            _range(getattr(self, name), f"randomize.{name}", low=0.01)
        _range(self.drag, "randomize.drag")
        _require(0 <= self.motor_imbalance < 1, "randomize.motor_imbalance", "must be in [0, 1)")
        _require(self.com_offset >= 0, "randomize.com_offset", "must be >= 0")
        _require(self.rate_bias >= 0, "randomize.rate_bias", "must be >= 0")
        d = self.action_delay
        _require(len(d) == 2 and 0 <= d[0] <= d[1], "randomize.action_delay", "needs [low, high] with 0 <= low <= high")
        _require(self.max_action_delay >= 0, "randomize.max_action_delay", "must be >= 0")
        if self.max_action_delay:
            _require(self.max_action_delay >= d[1], "randomize.max_action_delay", "must be >= action_delay's high")

    @property
    def history(self) -> int:
        """Slots of the per-env action history (0: no delay, the controller reads the action)."""
        return self.max_action_delay or self.action_delay[1]

    @property
    def body(self) -> bool:
        """Mass or inertia are randomised (the model's per-world fields are needed)."""
        return self.mass != [1.0, 1.0] or self.inertia != [1.0, 1.0]

    @property
    def airframe(self) -> bool:
        """Anything the controller kernel reads per env is randomised."""
        return (
            self.thrust != [1.0, 1.0]
            or self.motor_imbalance > 0
            or self.motor_tau != [1.0, 1.0]
            or self.kp != [1.0, 1.0]
            or self.drag != [0.0, 0.0]
            or self.com_offset > 0
            or self.rate_bias > 0
        )


# ----------------------------------------------------------------------------------------------
# Task schemas: the common base and one class per env family.


@dataclass
class TaskConfig:
    """What every task has: its env family, batch, seed, stepping and how to train it."""

    task: str = ""
    """Env family (selects the task module and this schema)."""
    num_envs: int = 4096
    """Parallel environments (MuJoCo worlds)."""
    seed: int = 0
    """Seeds torch and the per-env RNG of the reset kernel."""
    sim: SimConfig = field(default_factory=SimConfig)
    termination: TerminationConfig = field(default_factory=TerminationConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    policy: PolicyConfig = field(default_factory=PolicyConfig)
    runner: RunnerConfig = field(default_factory=RunnerConfig)

    def __post_init__(self) -> None:
        _require(self.num_envs >= 1, "num_envs", "must be >= 1")


@dataclass
class CartpoleTaskConfig(TaskConfig):
    """Stage 1 of the recipe: balance a pole."""

    task: Literal["cartpole"] = "cartpole"
    cartpole: CartpoleConfig = field(default_factory=CartpoleConfig)


@dataclass
class QuadTaskConfig(TaskConfig):
    """What the quadcopter tasks share: the vehicle, its rate controller and the reward terms."""

    vehicle: str = "cf2"
    """Vehicle name: warpquad/assets/<vehicle>.xml and <vehicle>.yaml."""
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    randomize: RandomizeConfig = field(default_factory=RandomizeConfig)


@dataclass
class HoverTaskConfig(QuadTaskConfig):
    """Stage 2: fly to a fixed target and stay there."""

    task: Literal["hover"] = "hover"
    termination: HoverTerminationConfig = field(default_factory=HoverTerminationConfig)
    reset: SpawnConfig = field(default_factory=SpawnConfig)
    hover: HoverConfig = field(default_factory=HoverConfig)


@dataclass
class RaceTaskConfig(QuadTaskConfig):
    """Stage 3: fly through the gates of a track (its world box replaces termination's)."""

    task: Literal["race"] = "race"
    reward: RaceRewardConfig = field(default_factory=RaceRewardConfig)
    race: RaceConfig = field(default_factory=RaceConfig)


TASK_SCHEMAS: dict[str, type[TaskConfig]] = {
    "cartpole": CartpoleTaskConfig,
    "hover": HoverTaskConfig,
    "race": RaceTaskConfig,
}


@dataclass
class VehicleConfig:
    """Quadcopter parameters that are not in the MJCF (mass and inertia are read from the MJCF)."""

    arm_length: float
    """Distance from the centre of mass to each motor axis (m); motors sit on the diagonals (X layout)."""
    max_thrust: float
    """Maximum thrust of one motor (N)."""
    yaw_torque_coeff: float
    """Reaction yaw torque per newton of thrust (m): tau_z = c * T."""
    thrust_to_weight: float
    """4 * max_thrust / (m g); checked against the MJCF mass on load."""
    motor_xy: list[float] | None = None
    """Motor offsets along body x and y (m) of a rectangular X frame; None: a square one,
    arm_length / sqrt(2) on both axes. Checked against arm_length."""
    motor_tau: float = 0.0
    """First-order time constant of the rotor speed (s), used with controller.motor_dynamics."""
    min_thrust: float = 0.0
    """Thrust of one motor at its idle speed (N), used with controller.motor_dynamics."""
    drag: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    """Linear body drag along body x, y, z: f = -drag * v_body (N/(m/s))."""
    thrust_coeff: float | None = None
    """Rotor thrust coefficient k_f, T = k_f omega^2 (N/(rad/s)^2); documents the motor model."""
    max_motor_speed: float | None = None
    """Rotor speed at max_thrust (rad/s); with thrust_coeff, checked against max_thrust."""

    def __post_init__(self) -> None:
        for name in ("arm_length", "max_thrust", "yaw_torque_coeff", "thrust_to_weight"):
            _require(getattr(self, name) > 0, f"vehicle.{name}", "must be > 0")
        if self.motor_xy is not None:
            _require(len(self.motor_xy) == 2 and min(self.motor_xy) > 0, "vehicle.motor_xy", "needs [x, y] > 0")
            hyp = math.hypot(*self.motor_xy)
            _require(
                abs(hyp - self.arm_length) <= 0.01 * self.arm_length,
                "vehicle.motor_xy",
                f"its length {hyp:.4g} m disagrees with arm_length",
            )
        _require(self.motor_tau >= 0, "vehicle.motor_tau", "must be >= 0")
        _require(0 <= self.min_thrust < self.max_thrust, "vehicle.min_thrust", "must be in [0, max_thrust)")
        _require(len(self.drag) == 3 and min(self.drag) >= 0, "vehicle.drag", "needs 3 values >= 0")
        if self.thrust_coeff is not None and self.max_motor_speed is not None:
            t = self.thrust_coeff * self.max_motor_speed**2
            _require(
                abs(t - self.max_thrust) <= 0.02 * self.max_thrust,
                "vehicle.thrust_coeff",
                f"thrust_coeff * max_motor_speed^2 = {t:.4g} N disagrees with max_thrust {self.max_thrust}",
            )


# ----------------------------------------------------------------------------------------------
# Loading


def _require(cond: bool, key: str, msg: str) -> None:
    if not cond:
        raise ConfigError(f"invalid value for '{key}': {msg}")


def _convert(value: Any, tp: Any, key: str, task: str | None = None) -> Any:
    """Convert a YAML value to the annotated type, or raise ConfigError naming `key`."""
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"'{key}' must be a mapping, got {type(value).__name__}")
        return from_dict(tp, value, prefix=key + ".", task=task)
    if origin is Literal:
        if value not in typing.get_args(tp):
            raise ConfigError(f"invalid value for '{key}': {value!r} (choose from {list(typing.get_args(tp))})")
        return value
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        return _convert(value, args[0], key)
    if origin is list:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"'{key}' must be a list, got {value!r}")
        (item_tp,) = typing.get_args(tp)
        return [_convert(v, item_tp, f"{key}[{i}]") for i, v in enumerate(value)]
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"'{key}' must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"'{key}' must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"'{key}' must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"'{key}' must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"'{key}' must be a string, got {value!r}")
        return value
    raise ConfigError(f"'{key}': unsupported type {tp}")


def from_dict(cls: type, data: dict, prefix: str = "", task: str | None = None) -> Any:
    """Build dataclass `cls` from a mapping, rejecting unknown keys (`task` names the schema in errors)."""
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    for key in data:
        if key not in names:
            where = f" for task '{task}'" if task else ""
            raise ConfigError(f"unknown config key '{prefix}{key}'{where} (known: {', '.join(sorted(names))})")
    kwargs = {k: _convert(v, hints[k], prefix + k, task) for k, v in data.items()}
    return cls(**kwargs)


def config_from_dict(data: dict) -> TaskConfig:
    """The task config of a mapping, built with the schema of its `task` (cartpole, hover, race)."""
    task = data.get("task")
    if task not in TASK_SCHEMAS:
        raise ConfigError(f"invalid value for 'task': {task!r} (choose from {list(TASK_SCHEMAS)})")
    return from_dict(TASK_SCHEMAS[task], data, task=task)


def to_dict(cfg: Any) -> dict:
    """The resolved config as plain YAML-able data."""
    return dataclasses.asdict(cfg)


def apply_overrides(data: dict, overrides: list[str] | None) -> dict:
    """Apply `a.b=c` overrides (values parsed as YAML) to a raw config mapping in place."""
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"override '{item}' must look like key=value")
        path, raw = item.split("=", 1)
        keys = path.strip().split(".")
        node = data
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override '{path}': '{k}' is not a section")
        node[keys[-1]] = yaml.safe_load(raw)
    return data


def read_yaml(path: Path) -> dict:
    """Read a YAML mapping, turning parse errors into one-line ConfigErrors."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"malformed YAML in {path}: {str(e).splitlines()[0]}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return data


DEVICE_TYPES = ("cpu", "cuda")


def _device_overrides(data: dict, device: str | None, path: Path) -> list[str]:
    """Pop the YAML's `devices:` section; return the overrides for `device`'s type.

    `devices: {cpu: {num_envs: 256}, cuda: {num_envs: 8192}}` holds the settings that were chosen
    per device by measured time to threshold (a small batch wins on 2 CPU cores, a large one on
    a GPU). They apply before the command line's `--set`.
    """
    section = data.pop("devices", None) or {}
    if not isinstance(section, dict) or any(
        k not in DEVICE_TYPES or not isinstance(v, dict) for k, v in section.items()
    ):
        raise ConfigError(f"{path}: 'devices' must map {' / '.join(DEVICE_TYPES)} to key: value overrides")
    if device is None:
        return []
    kind = device.split(":")[0]
    return [f"{k}={yaml.safe_dump(v, default_flow_style=True).strip()}" for k, v in section.get(kind, {}).items()]


def load_task_config(
    task: str, overrides: list[str] | None = None, device: str | None = None, **kwargs: Any
) -> TaskConfig:
    """Load a task by name (warpquad/cfg/<name>.yaml) or YAML path, then apply overrides.

    Args:
        task: Task name such as "hover", or a path to a task YAML file.
        overrides: `a.b=c` strings, applied after the file.
        device: "cpu" or "cuda[:N]": applies the YAML's `devices.<type>` section first
            (None: the file's base settings).
        **kwargs: Top-level or dotted overrides given as Python values (`num_envs=64`).
    """
    path = resolve_task_path(task)
    data = read_yaml(path)
    apply_overrides(data, _device_overrides(data, device, path))
    apply_overrides(data, overrides)
    for key, value in kwargs.items():
        apply_overrides(data, [f"{key}={yaml.safe_dump(value, default_flow_style=True).strip()}"])
    return config_from_dict(data)


def available_tasks() -> list[str]:
    return sorted(p.stem for p in CFG_DIR.glob("*.yaml"))


def resolve_task_path(task: str) -> Path:
    p = Path(task)
    if p.suffix in (".yaml", ".yml"):
        if not p.is_file():
            raise ConfigError(f"task file not found: {task}")
        return p
    path = CFG_DIR / f"{task}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown task '{task}' (available: {', '.join(available_tasks())})")
    return path


def load_vehicle_config(name: str) -> VehicleConfig:
    """Load warpquad/assets/<name>.yaml."""
    path = ASSET_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown vehicle '{name}': {path} not found")
    return from_dict(VehicleConfig, read_yaml(path), prefix="vehicle.")


# ----------------------------------------------------------------------------------------------
# race.generator's sections: TrackGenConfig's limits (imported last: trackgen imports this module,
# and the package imports this module first) plus how many tracks to draw, and from which seed.

from warpquad.trackgen import TrackGenConfig  # noqa: E402


@dataclass
class TrackGeneratorConfig(TrackGenConfig):
    """One difficulty level of generated tracks: the limits of `warpquad.trackgen.TrackGenConfig`
    (its defaults: the cf2 preset) plus the number of tracks and the seed of the first."""

    n_gates: list[int] = field(default_factory=lambda: [6, 10])
    """Inclusive [low, high] gate count (a split-S pair counts 2), drawn per track; [n, n] for n."""
    num_tracks: int = 64
    """Tracks of this level, generated with seeds seed, seed + 1, ..."""
    seed: int = 0
    """Seed of the level's first track."""

    def __post_init__(self) -> None:
        try:
            super().__post_init__()
        except ConfigError as e:  # name the key where it is set
            raise ConfigError(str(e).replace("'trackgen.", "'race.generator.")) from None
        _require(self.num_tracks >= 1, "race.generator.num_tracks", "must be >= 1")
        _require(self.seed >= 0, "race.generator.seed", "must be >= 0")
