"""The sections every task has (stepping, time-out, PPO, policy, runner), their base schema, and
the loader of task files: `base:` inheritance, per-device settings and `--set a.b=c` overrides.

Each task declares its own schema beside its kernels (`warpquad/tasks/<task>`), holding only the
sections and keys that task reads, so a key the task would ignore is an error rather than a
silent no-op; `warpquad.tasks.load_task_config` loads a task with its schema. Loading is strict:
an unknown key or a value of the wrong type raises `ConfigError` with a one-line message that
names the key (and the task).

A task file may start from another: `base: race_circle` takes that file (itself maybe derived)
and the variant lists only what differs. Mappings merge key by key, anything else (a list, a
value) replaces the base's. A run's resolved `config.yaml` still shows every key.

Task files and tracks ship inside the package (`warpquad/cfg/`) and are found through
`importlib.resources`, so a plain (non-editable) install has them; YAML paths work too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import yaml

from warpquad.errors import ConfigError
from warpquad.schema import CFG_DIR, from_dict, load_yaml, read_yaml, require

if TYPE_CHECKING:
    from warpquad.observation import Slot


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
        require(self.physics_dt > 0, "physics_dt", "must be > 0")
        require(self.substeps >= 1, "substeps", "must be >= 1")
        require(self.cpu_threads >= 0, "cpu_threads", "must be >= 0")
        require(self.min_worlds_per_thread >= 1, "min_worlds_per_thread", "must be >= 1")


@dataclass
class TerminationConfig:
    """When an episode ends by time."""

    episode_length_s: float = 8.0
    """Time-out after this many seconds (400 policy steps at 50 Hz)."""

    def __post_init__(self) -> None:
        require(self.episode_length_s > 0, "episode_length_s", "must be > 0")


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
    lean_update: bool = False
    """rsl-rl's losses with less work per minibatch (`warpquad.training.ppo.LeanPPO`): observations
    normalised once, no discarded action sample, closed-form distribution terms."""
    compile_loss: bool = False
    """With lean_update: each minibatch's loss and its backward through `torch.compile` (inductor),
    compiled on the first update (~30 s on 2 CPU cores, cached on disk after), so for long runs."""
    graph_update: bool = False
    """With lean_update, on CUDA: all of an update's gradient steps (epochs x minibatches: losses,
    backward, clipping, Adam, the adaptive learning rate on the device) captured once into a CUDA
    graph and replayed; the first update (and the first after a change of the constants a graph
    bakes in) runs eagerly as its warm-up, so the training is the eager update's. On the CPU the
    same steps run eagerly (no capture), and so do multi-GPU runs (their all-reduce is not captured).
    Composes with compile_loss."""
    beta_floor: float | None = None
    """With lean_update and a Beta head (alpha, beta = softplus(raw) + 1): a penalty
    (floor - max(raw_alpha, raw_beta))^2 on each action dimension whose two raw outputs are both
    below `floor`, summed over the dimensions and averaged over the minibatch. Where every sampled
    action failed, PPO drives both toward -inf (with or without an entropy bonus): Beta(1, 1), the
    uniform, where softplus passes no gradient and the deterministic action is the midpoint
    (bench/action_collapse.py). The floor keeps the larger one where the gradient still reaches it.
    A dimension at its bound (one raw output low, the other high) is not penalised. On
    race_random_plane's GPU default, -2.0 removed every collapse and left the failure rate as it
    was; on race_random (2 seeds) it cut the crashes 3-4x and slowed the split-S (BENCHMARKS.md).
    None: no penalty."""
    aux_state_epochs: int = 0
    """A camera task's auxiliary loss (`warpquad.training.aux.StatePredictionPPO`): after each
    update, this many passes over the rollout in which the actor's last hidden layer predicts the
    critic's privileged observations through a linear head; 0 turns it off."""

    def __post_init__(self) -> None:
        require(self.lean_update or not self.compile_loss, "compile_loss", "needs lean_update: true")
        require(self.lean_update or not self.graph_update, "graph_update", "needs lean_update: true")
        require(self.aux_state_epochs >= 0, "aux_state_epochs", "must be >= 0")
        require(self.beta_floor is None or math.isfinite(self.beta_floor), "beta_floor", "must be a finite number")
        require(self.lean_update or self.beta_floor is None, "beta_floor", "needs lean_update: true")


@dataclass
class CnnConfig:
    """The actor's image encoder of a task with a camera (rsl-rl's `CNN`: convolutions, each with
    the policy's activation, flattened into the actor's MLP with the 1-D observations)."""

    output_channels: list[int] = field(default_factory=lambda: [16, 32])
    """Channels of each convolution."""
    kernel_size: list[int] = field(default_factory=lambda: [5, 3])
    """Kernel size of each convolution."""
    stride: list[int] = field(default_factory=lambda: [2, 2])
    """Stride of each convolution."""

    def __post_init__(self) -> None:
        n = len(self.output_channels)
        require(n >= 1, "output_channels", "needs at least one layer")
        require(len(self.kernel_size) == n and len(self.stride) == n, "kernel_size/stride", "need one per layer")


@dataclass
class PolicyConfig:
    """Actor and critic MLPs (and the actor's image encoder, with a camera)."""

    actor_hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of the actor."""
    critic_hidden_dims: list[int] = field(default_factory=lambda: [64, 64])
    """Hidden layer widths of the critic."""
    activation: Literal[
        "elu", "selu", "relu", "crelu", "lrelu", "tanh", "sigmoid", "softplus", "gelu", "swish", "mish", "identity"
    ] = "elu"
    """Activation function, by rsl-rl's name ('swish' is SiLU)."""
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
    cnn: CnnConfig = field(default_factory=CnnConfig)
    """The actor's image encoder (read only by tasks with `camera.enabled`)."""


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
    actor_average_iterations: int = 0
    """The policy a checkpoint flies is the uniform mean of the actor's weights after each of the
    run's last this-many iterations (of max_iterations), not the last iterate
    (warpquad/training/average.py); training itself is unchanged. 0: the last iterate."""

    def __post_init__(self) -> None:
        require(self.actor_average_iterations >= 0, "actor_average_iterations", "must be >= 0")


@dataclass
class DistillationConfig:
    """Teacher-student training with rsl-rl's `Distillation` instead of PPO: the actor (the student)
    learns to output a trained policy's actions in the states its own actions lead to (behaviour
    cloning on the student's rollouts, as DAgger). The teacher observes this task's critic group,
    the privileged state, so a state policy teaches a camera policy; PPO can then fine-tune the
    student (`train.py --init-from`), its critic starting from the teacher's."""

    teacher: str | None = None
    """The teacher's checkpoint (model_<it>.pt of a task whose observation is this task's critic
    group, e.g. race_circle_plane_imu for race_circle_camera); None: train with PPO."""
    num_learning_epochs: int = 4
    """Passes over each rollout."""
    gradient_length: int = 8
    """Rollout steps (each all envs) per gradient step; must divide epochs x num_steps_per_env."""
    learning_rate: float = 1.0e-3
    """Adam step size."""
    max_grad_norm: float = 1.0
    """Gradient norm clip."""
    loss_type: Literal["mse", "huber"] = "mse"
    """Behaviour-cloning loss between the student's and the teacher's deterministic actions."""
    num_mini_batches: int = 0
    """0: rsl-rl's batches, one rollout step of every env each (`gradient_length` of them per
    gradient step); N: each epoch shuffles the rollout's steps x envs samples into N minibatches,
    a gradient step each, so that no batch is one instant of every env."""
    teacher_iterations: int = 0
    """DAgger's mixture: at iteration i < this, each env flies the teacher's action at each step with
    probability 1 - i / this (the student's otherwise), so that the first rollouts are whole laps
    instead of the untrained student's crashes; 0: the student flies from the start."""
    dataset_rollouts: int = 1
    """DAgger's aggregated dataset: the update draws its shuffled minibatches from the last N
    rollouts, not the latest alone, so that what the student learnt on the teacher-led flights is
    not overwritten by its own short ones (8 did not stop race_circle_camera's student from
    collapsing, BENCHMARKS.md); 1: the latest rollout. Needs num_mini_batches > 0."""

    def __post_init__(self) -> None:
        require(self.num_learning_epochs >= 1, "num_learning_epochs", "must be >= 1")
        require(self.gradient_length >= 1, "gradient_length", "must be >= 1")
        require(self.learning_rate > 0, "learning_rate", "must be > 0")
        require(self.num_mini_batches >= 0, "num_mini_batches", "must be >= 0")
        require(self.teacher_iterations >= 0, "teacher_iterations", "must be >= 0")
        require(self.dataset_rollouts >= 1, "dataset_rollouts", "must be >= 1")
        require(
            self.dataset_rollouts == 1 or self.num_mini_batches > 0,
            "dataset_rollouts",
            "needs shuffled minibatches (distillation.num_mini_batches > 0)",
        )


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
    distillation: DistillationConfig = field(default_factory=DistillationConfig)

    def __post_init__(self) -> None:
        require(self.num_envs >= 1, "num_envs", "must be >= 1")
        d = self.distillation
        steps = d.num_learning_epochs * self.runner.num_steps_per_env
        require(
            d.teacher is None or steps % d.gradient_length == 0,
            "distillation.gradient_length",
            f"must divide num_learning_epochs x runner.num_steps_per_env ({steps}): no step left out",
        )
        require(
            d.teacher is None or self.runner.actor_average_iterations == 0,
            "runner.actor_average_iterations",
            "averages PPO's actor; a distillation run (distillation.teacher) trains a student",
        )
        require(
            self.has_camera or self.policy.cnn == CnnConfig(),
            "policy.cnn",
            "is read only by a task with a camera (camera.enabled)",
        )
        require(
            not (self.ppo.compile_loss and (self.has_camera or d.teacher is not None)),
            "ppo.compile_loss",
            "compiles LeanPPO's MLP loss; a camera task's CNN actor and a distillation run do not train with it",
        )
        require(
            not (self.ppo.graph_update and (self.has_camera or d.teacher is not None)),
            "ppo.graph_update",
            "captures LeanPPO's MLP update; a camera task's CNN actor and a distillation run do not train with it",
        )
        require(
            self.ppo.beta_floor is None
            or (self.policy.distribution == "beta" and not self.has_camera and d.teacher is None),
            "ppo.beta_floor",
            "is read by LeanPPO's loss of a Beta head (policy.distribution: beta, no camera, no distillation)",
        )
        require(
            self.ppo.aux_state_epochs == 0 or (self.has_camera and d.teacher is None),
            "ppo.aux_state_epochs",
            "is read by PPO on a camera task only (camera.enabled, no distillation.teacher)",
        )

    @property
    def has_camera(self) -> bool:
        """The actor sees camera frames (an observation group 'camera' beside 'policy')."""
        return False

    def observation(self) -> list[Slot]:
        """The observed slots in the order the task writes them (the task's layout, under its flags)."""
        raise NotImplementedError(f"task '{self.task}' declares no observation layout")

    def actor_slots(self) -> list[Slot]:
        """The actor's vector (the group 'policy'), in order: the whole observation unless the task
        keeps some slots for the critic (which always sees `observation()`)."""
        return self.observation()


# ----------------------------------------------------------------------------------------------
# Loading


def config_from_dict(data: dict, schemas: dict[str, type[TaskConfig]]) -> TaskConfig:
    """The task config of a mapping, built with the schema of its `task` (one of `schemas`)."""
    task = data.get("task")
    if task not in schemas:
        raise ConfigError(f"invalid value for 'task': {task!r} (choose from {list(schemas)})")
    return from_dict(schemas[task], data, task=task)


def _list_index(node: list, k: str, path: str) -> int:
    """`k` as an index into the list `node` (`race.generator.1.num_tracks`: the second level)."""
    if not (k.isascii() and k.isdigit()) or int(k) >= len(node):
        raise ConfigError(f"override '{path}': '{k}' is not an index of a {len(node)}-item list")
    return int(k)


def apply_overrides(data: dict, overrides: list[str] | None) -> dict:
    """Apply `a.b=c` overrides (values parsed as YAML) to a raw config mapping in place. A number
    steps into a list: `race.generator.0.num_tracks=512` sets the first level's."""
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"override '{item}' must look like key=value")
        path, raw = item.split("=", 1)
        path = path.strip()
        keys = path.split(".")
        node: Any = data
        for k in keys[:-1]:
            if isinstance(node, list):
                node = node[_list_index(node, k, path)]
            else:
                node = node.setdefault(k, {})
            if not isinstance(node, dict | list):
                raise ConfigError(f"override '{path}': '{k}' is not a section")
        last = keys[-1]
        node[_list_index(node, last, path) if isinstance(node, list) else last] = load_yaml(raw)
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


def merge(base: dict, variant: dict) -> dict:
    """`variant` over `base`: mappings merge key by key, anything else replaces (a new dict)."""
    out = dict(base)
    for k, v in variant.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def read_task_file(path: Path, _chain: tuple[Path, ...] = ()) -> dict:
    """A task file with its `base:` chain resolved (a base names a shipped task or a YAML path,
    relative to the file that names it)."""
    if path.resolve() in _chain:
        names = " -> ".join(p.stem for p in (*_chain, path.resolve()))
        raise ConfigError(f"{path}: 'base' chain loops ({names})")
    data = read_yaml(path)
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ConfigError(f"{path}: 'base' must name a task or a task YAML, got {base!r}")
    if Path(base).suffix in (".yaml", ".yml") and not Path(base).is_absolute():
        base = str(path.parent / base)
    return merge(read_task_file(resolve_task_path(base), (*_chain, path.resolve())), data)


def load_task_data(task: str, overrides: list[str] | None = None, device: str | None = None, **kwargs: Any) -> dict:
    """The raw mapping of a task by name (warpquad/cfg/<name>.yaml) or YAML path: its `base:`
    chain, then the `devices.<type>` section of `device` ("cpu", "cuda[:N]"; None: the file's
    base settings), `overrides` (`a.b=c` strings) and `kwargs` (`num_envs=64`, dotted keys)."""
    path = resolve_task_path(task)
    data = read_task_file(path)
    apply_overrides(data, _device_overrides(data, device, path))
    apply_overrides(data, overrides)
    for key, value in kwargs.items():
        apply_overrides(data, [f"{key}={yaml.safe_dump(value, default_flow_style=True).strip()}"])
    return data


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
