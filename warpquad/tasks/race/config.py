"""The race task's schema, and the observation layout its `obs_*` flags select.

`RACE_SLOTS` is the one statement of the race observation: `race_observation` writes the slots in
this order at the columns `columns(RaceObsColumns, ...)` gives it, `num_obs` is their width, and
the C export's header and `play.py --export`'s docs list them.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Literal

from warpquad.camera import CameraConfig
from warpquad.errors import ConfigError
from warpquad.observation import WXYZ, XYZ, Slot, active, width
from warpquad.schema import require
from warpquad.stats import reward_terms
from warpquad.tasks.quad import QUAD_STATE_SLOTS, QuadTaskConfig, RewardConfig
from warpquad.trackgen import PRESETS, TrackGenConfig

_CORNERS = tuple(f"{k}{axis}" for k in range(4) for axis in XYZ)
_CORNERS_DOC = (
    "opening corners (y, z) = (+w/2, +h/2), (-w/2, +h/2), (-w/2, -h/2), (+w/2, -h/2) in gate coordinates, "
    "minus the position (m), body frame"
)

RACE_SLOTS = (
    *QUAD_STATE_SLOTS,
    Slot("gate", XYZ, "target gate centre (m), world frame (minus the position with obs_relative_gate)"),
    Slot(
        "next_gate",
        XYZ,
        "centre of the gate after the target (an open course's last gate: itself), as the gate slot",
        ("obs_next_next_gate",),
    ),
    Slot(
        "third_gate",
        XYZ,
        "centre of the gate two after the target (an open course's last gate: itself), as the gate slot",
        ("obs_next_next_gate", "obs_third_gate"),
    ),
    Slot("gate_quat", WXYZ, "target gate orientation quaternion w, x, y, z", ("obs_gate_orientation",)),
    Slot("gate_corners", _CORNERS, "target gate's " + _CORNERS_DOC, ("obs_gate_frame",), "GATE_CORNER"),
    Slot(
        "next_gate_corners",
        _CORNERS,
        "the gate after the target's " + _CORNERS_DOC,
        ("obs_gate_frame", "obs_next_next_gate"),
        "NEXT_GATE_CORNER",
    ),
    Slot(
        "third_gate_corners",
        _CORNERS,
        "the gate two after the target's " + _CORNERS_DOC,
        ("obs_gate_frame", "obs_next_next_gate", "obs_third_gate"),
        "THIRD_GATE_CORNER",
    ),
    Slot("body_vel", XYZ, "linear velocity (m/s), body frame", ("obs_body_velocity",)),
    Slot(
        "world_box",
        ("_LOW_X", "_LOW_Y", "_LOW_Z", "_HIGH_X", "_HIGH_Y", "_HIGH_Z"),
        "position minus the crash box's low corner, then its high corner minus the position (m), world frame",
        ("obs_world_box",),
    ),
    Slot(
        "acc",
        XYZ,
        "accelerometer: specific force over the last policy step (m/s^2), body frame, +g up at rest",
        ("obs_acceleration",),
    ),
    Slot("last_action", ("_THRUST", "_ROLL", "_PITCH", "_YAW"), "the previous policy output", ("obs_last_action",)),
)
"""The race observation: the recipe's 13-d state and the target gate (16-d), then the options."""


def track_overrides(track: str) -> list[str]:
    """The overrides of `--track` (train.py, play.py, bench/track_eval.py): this one track replaces
    the task's own (one track, a list or generated ones). The value is quoted so that any name or
    path reads as a string."""
    return [f"race.track={json.dumps(track)}", "race.tracks=[]", "race.generator=[]"]


@dataclass
class TrackGeneratorConfig(TrackGenConfig):
    """One difficulty level of generated tracks: the limits of `warpquad.trackgen.TrackGenConfig`
    (its defaults: the cf2 preset) plus the number of tracks and the seed of the first."""

    n_gates: list[int] = field(default_factory=lambda: [6, 10])
    """Inclusive [low, high] gate count (a split-S pair counts 2), drawn per track; [n, n] for n."""
    preset: str | None = None
    """A named preset (`warpquad/cfg/generators/<name>.yaml`: room, cf2, racer, ...) whose limits this level
    starts from; the keys the level sets override it. None: TrackGenConfig's defaults (cf2)."""
    num_tracks: int = 64
    """Tracks of this level, generated with seeds seed, seed + 1, ..."""
    seed: int = 0
    """Seed of the level's first track."""

    @classmethod
    def expand_dict(cls, data: dict, prefix: str) -> dict:
        """The level's keys over its preset's (the resolved config.yaml then shows every limit)."""
        name = data.get("preset")
        if name is None:
            return data
        if name not in PRESETS:
            raise ConfigError(f"invalid value for '{prefix}preset': '{name}' (known: {', '.join(PRESETS)})")
        base = dict(PRESETS[name])
        if isinstance(base.get("n_gates"), int):
            base["n_gates"] = [base["n_gates"], base["n_gates"]]
        return {**base, **data}

    def __post_init__(self) -> None:
        super().__post_init__()
        require(self.num_tracks >= 1, "num_tracks", "must be >= 1")
        require(self.seed >= 0, "seed", "must be >= 0")


@dataclass
class RaceRewardConfig(RewardConfig):
    """The quadcopter reward terms plus the gate bonus and a body-rate penalty."""

    gate_bonus: float = 5.0
    """Reward for passing the target gate (`RaceTerm.GATE_BONUS`)."""
    body_rate: float = 0.0
    """Weight of |omega| (rad/s), the body-rate norm, every step (Swift's reward penalises it;
    off in the recipe's tasks). Use a negative weight."""
    gate_axis: float = 0.0
    """Weight of the gate-axis penalty f^2 (1 - exp(-d_n^2 / 2v)) every step, the safety reward of
    Song et al. (2023) for oriented gates: d_n is the distance from the target gate's axis (its
    normal through the centre), f = max(1 - d_p / race.gate_axis_range, 0) grows as d_p, the
    distance from the gate's plane, shrinks, and v = max((1 - f) w / 6, 0.05) m^2 narrows with it (w:
    the opening's width). Near the plane and off the axis costs most, so the policy lines up with a
    turned gate before it reaches the gate instead of cutting into its frame. Use a negative weight."""
    gate_centre: float = 0.0
    """Weight of the pass margin, paid at each pass (`RaceTerm.GATE_CENTRE`): plane gates, 1 - max(|y| /
    (w/2), |z| / (h/2)) of the point where the drone crossed the opening (1 through its centre, 0 at
    the frame); sphere gates, 1 - d / race.gate_radius of the pass. Unlike gate_axis it charges nothing
    on the approach, only how close to the frame the pass was. Use a positive weight."""
    gate_view: float = 0.0
    """Weight of the view angle (rad) every step: the angle between the camera's optical axis (body x
    tilted up by camera.tilt_deg, rendered or not) and the direction to the target gate's centre. The
    perception reward of Xing et al. (2024)'s state teacher: a teacher that keeps the gate in the
    camera's view flies states its camera student can see. Use a negative weight."""


RaceTerm = reward_terms("RaceTerm", RaceRewardConfig)
"""The quadcopter terms (`QuadTerm`'s numbers), then GATE_BONUS, BODY_RATE, GATE_AXIS, GATE_CENTRE and GATE_VIEW."""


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
    track_sampling: Literal["uniform", "failures"] = "uniform"
    """How a reset picks a track of the drawn level: 'uniform', or 'failures' (hard-example replay:
    in proportion to the track's recent failure rate plus track_floor, recomputed every
    curriculum_interval iterations, so that the courses the policy fails on come back more often)."""
    track_floor: float = 0.1
    """Added to every track's failure rate with track_sampling 'failures', so that no solved track is dropped."""
    gate_mode: Literal["sphere", "plane"] = "sphere"
    """'sphere' (the recipe): a pass is coming within `gate_radius` of the target gate's centre.
    'plane': a pass is crossing the target gate's plane forward (+x) inside its opening, tested on
    every physics substep's segment; crossing any gate's plane within its frame border is a crash."""
    gate_radius: float = 0.5
    """'sphere' gates: a gate is passed when the drone comes within this distance of its centre (m)."""
    gate_border: float = 0.1
    """'plane' gates: width of the frame around each opening (m); a crossing there is a crash."""
    gate_axis_range: float = 3.0
    """Distance from the target gate's plane (m) within which reward.gate_axis charges."""
    progress_lateral: float = 1.0
    """Scale of the offset along the target gate's lateral axis (its y: horizontal for an upright
    gate) in the progress potential, -|(x, k y, z)| in the gate's frame. 1: the recipe's -|p - centre|;
    above 1, closing on the gate's axis line from the side pays up to k times as much per metre as
    flying at its centre, so a gate met at a sharp turn is approached along its axis. It is still a
    potential: its maximum is the centre, and a leg's total depends only on where it starts and ends.
    Off: at k = 2 on the CPU default it kept the held-out misses and slowed the circle lap
    (BENCHMARKS.md, issue 25)."""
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
    obs_third_gate: bool = False
    """With obs_next_next_gate, also the gate after that (3 more; 12 more corners with
    obs_gate_frame): the line through the next gate is set while passing the target, when a
    two-gate observation does not show where the next gate's exit goes. Off: on the GPU default it
    failed more of the run's own courses on every seed (BENCHMARKS.md, issue 25)."""
    obs_gate_orientation: bool = False
    """Append the target gate's quaternion w,x,y,z (4 more observations)."""
    obs_gate_frame: bool = False
    """Append the target gate's four opening corners relative to the drone, in the body frame (12
    more; 24 with obs_next_next_gate, which adds the next gate's). Corners in gate coordinates
    (y, z) = (+w/2, +h/2), (-w/2, +h/2), (-w/2, -h/2), (+w/2, -h/2)."""
    obs_body_velocity: bool = False
    """Append the linear velocity in the body frame (3 more)."""
    obs_world_box: bool = False
    """Append the distances from the drone to the crash box's six faces (6 more: position -
    world_low, world_high - position, world frame). A generated room's walls are crashes that no
    gate slot shows; with them observed, a policy can tell a 5 x 3 m room from a 40 m course."""
    obs_acceleration: bool = False
    """Append the accelerometer's reading (3 more): the specific force of the last policy step,
    (v_t - v_t-1) / dt + (0, 0, g), in the body frame (m/s^2; +g along body z at rest). With
    obs_last_action a memoryless policy sees what its command did, so it can tell a heavy or weak
    vehicle from a nominal one."""
    obs_last_action: bool = False
    """Append the action of this step (4 more; zeros after a reset)."""
    critic_only: list[str] = field(default_factory=list)
    """`obs_*` flags (each set) whose slots only the critic observes: an asymmetric critic that
    values the state with more than the actor flies on (e.g. [obs_third_gate])."""

    def __post_init__(self) -> None:
        given = [k for k, v in (("track", self.track), ("tracks", self.tracks), ("generator", self.generator)) if v]
        require(
            len(given) <= 1,
            "/".join(given),
            "race.track, race.tracks and race.generator exclude each other: set one "
            "(race.track=null drops a task's track)",
        )
        if not given:
            self.track = "circle"
        require(all(self.tracks), "tracks", "needs track names or YAML paths")
        require(
            self.obs_next_next_gate or not self.obs_third_gate,
            "obs_third_gate",
            "needs race.obs_next_next_gate (the gate it follows)",
        )
        slot_flags = {f for slot in RACE_SLOTS for f in slot.flags}
        for flag in self.critic_only:
            require(
                flag in slot_flags, "critic_only", f"{flag!r} is not an observation flag (one of {sorted(slot_flags)})"
            )
            require(getattr(self, flag), "critic_only", f"lists {flag!r}, which is not set")
        require(self.curriculum_interval >= 1, "curriculum_interval", "must be >= 1")
        require(self.curriculum_floor > 0, "curriculum_floor", "must be > 0")
        require(self.track_floor > 0, "track_floor", "must be > 0")
        require(self.gate_radius > 0, "gate_radius", "must be > 0")
        require(0.0 <= self.start_pose_prob <= 1.0, "start_pose_prob", "must be in [0, 1]")
        for name in ("spawn_pos_noise", "spawn_max_tilt_rad", "spawn_yaw_noise_rad", "spawn_max_lin_vel"):
            require(getattr(self, name) >= 0, f"{name}", "must be >= 0")
        require(self.spawn_max_ang_vel >= 0, "spawn_max_ang_vel", "must be >= 0")
        require(self.gate_border >= 0, "gate_border", "must be >= 0")
        require(self.gate_axis_range > 0, "gate_axis_range", "must be > 0")
        require(self.progress_lateral >= 1.0, "progress_lateral", "must be >= 1")
        require(self.gate_pos_noise >= 0, "gate_pos_noise", "must be >= 0")

    @property
    def num_obs(self) -> int:
        return width(active(RACE_SLOTS, self))


@dataclass
class RaceTaskConfig(QuadTaskConfig):
    """Stage 3: fly through the gates of a track (its world box replaces termination's)."""

    task: Literal["race"] = "race"
    reward: RaceRewardConfig = field(default_factory=RaceRewardConfig)
    """The quadcopter terms plus the gate bonus and the body-rate penalty (`RaceTerm`)."""
    race: RaceConfig = field(default_factory=RaceConfig)
    camera: CameraConfig = field(default_factory=CameraConfig)
    """An FPV gate camera; enabled, the actor flies from its frames and the IMU (no state)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        require(
            not (self.camera.enabled and self.race.critic_only),
            "race.critic_only",
            "must be empty with camera.enabled (the camera's actor sees no gate slot)",
        )
        if self.camera.enabled:
            # The actor's proprioception is read from these slots of the (critic's) observation.
            require(self.race.obs_last_action, "race.obs_last_action", "must be true with camera.enabled")
            require(
                self.race.obs_acceleration or not self.camera.imu,
                "race.obs_acceleration",
                "must be true with camera.imu (the accelerometer)",
            )

    @property
    def has_camera(self) -> bool:
        return self.camera.enabled

    def actor_slots(self) -> list[Slot]:
        """With a camera, what the actor sees beside it: the IMU (gyro, accelerometer) and its last
        action. Else the observation without race.critic_only's slots."""
        if self.camera.enabled:
            names = ("rate", "acc") * self.camera.imu + ("last_action",) * self.camera.last_action
            return [s for s in RACE_SLOTS if s.name in names]
        hidden = set(self.race.critic_only)
        return [s for s in self.observation() if not hidden & set(s.flags)]

    def observation(self) -> list[Slot]:
        return active(RACE_SLOTS, self.race)
