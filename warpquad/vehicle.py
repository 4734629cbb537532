"""The quadcopter: its MJCF and the parameters the controller needs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from warpquad.errors import ConfigError
from warpquad.schema import ASSET_DIR, from_dict, read_yaml, require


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
            require(getattr(self, name) > 0, f"{name}", "must be > 0")
        if self.motor_xy is not None:
            require(len(self.motor_xy) == 2 and min(self.motor_xy) > 0, "motor_xy", "needs [x, y] > 0")
            hyp = math.hypot(*self.motor_xy)
            require(
                abs(hyp - self.arm_length) <= 0.01 * self.arm_length,
                "motor_xy",
                f"its length {hyp:.4g} m disagrees with arm_length",
            )
        require(self.motor_tau >= 0, "motor_tau", "must be >= 0")
        require(0 <= self.min_thrust < self.max_thrust, "min_thrust", "must be in [0, max_thrust)")
        require(len(self.drag) == 3 and min(self.drag) >= 0, "drag", "needs 3 values >= 0")
        if self.thrust_coeff is not None and self.max_motor_speed is not None:
            t = self.thrust_coeff * self.max_motor_speed**2
            require(
                abs(t - self.max_thrust) <= 0.02 * self.max_thrust,
                "thrust_coeff",
                f"thrust_coeff * max_motor_speed^2 = {t:.4g} N disagrees with max_thrust {self.max_thrust}",
            )


def load_vehicle_config(name: str) -> VehicleConfig:
    """Load warpquad/assets/<name>.yaml."""
    path = ASSET_DIR / f"{name}.yaml"
    if not path.is_file():
        raise ConfigError(f"unknown vehicle '{name}': {path} not found")
    return from_dict(VehicleConfig, read_yaml(path), prefix="vehicle.")


@dataclass
class Vehicle:
    """Everything the CTBR controller kernel needs, in SI units."""

    mjm: mujoco.MjModel
    """Compiled MJCF (one free body named after the vehicle)."""
    body_id: int
    """Index of the airframe body in the model."""
    mass: float
    """kg, from the MJCF."""
    inertia: np.ndarray
    """Diagonal inertia (kg m^2), from the MJCF."""
    arm_length: float
    """m, centre of mass to motor axis."""
    max_thrust: float
    """N per motor."""
    yaw_torque_coeff: float
    """m: reaction yaw torque per newton of thrust."""
    gravity: float
    """m/s^2, from the MJCF."""
    motor_tau: float = 0.0
    """s, first-order rotor-speed time constant (with controller.motor_dynamics)."""
    min_thrust: float = 0.0
    """N per motor at idle speed (with controller.motor_dynamics)."""
    drag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """N/(m/s), linear body drag along body x, y, z."""

    motor_xy: tuple[float, float] | None = None
    """m, motor offsets along body x and y (None: square X frame)."""

    @property
    def arm_d(self) -> float:
        """Motor offset along body x and y of a square X frame (m)."""
        return self.arm_length / math.sqrt(2.0)

    @property
    def arm_xy(self) -> tuple[float, float]:
        """Motor offsets along body x and y (m)."""
        return self.motor_xy if self.motor_xy is not None else (self.arm_d, self.arm_d)


def load_vehicle(name: str) -> Vehicle:
    """Load warpquad/assets/<name>.xml and <name>.yaml and check that they agree."""
    params = load_vehicle_config(name)
    mjm = mujoco.MjModel.from_xml_path(str(ASSET_DIR / f"{name}.xml"))
    body_id = mujoco.mj_name2id(mjm, mujoco.mjtObj.mjOBJ_BODY, name)
    if body_id < 0:
        raise ConfigError(f"vehicle '{name}': the MJCF has no body named '{name}'")
    mass = float(mjm.body_mass[body_id])
    gravity = float(-mjm.opt.gravity[2])
    ratio = 4.0 * params.max_thrust / (mass * gravity)
    if abs(ratio - params.thrust_to_weight) > 0.01 * params.thrust_to_weight:
        raise ConfigError(
            f"vehicle '{name}': thrust_to_weight {params.thrust_to_weight} disagrees with "
            f"4 * max_thrust / (m g) = {ratio:.3f}"
        )
    return Vehicle(
        mjm=mjm,
        body_id=body_id,
        mass=mass,
        inertia=np.array(mjm.body_inertia[body_id], dtype=np.float64),
        arm_length=params.arm_length,
        max_thrust=params.max_thrust,
        yaw_torque_coeff=params.yaw_torque_coeff,
        gravity=gravity,
        motor_tau=params.motor_tau,
        min_thrust=params.min_thrust,
        drag=tuple(params.drag),
        motor_xy=tuple(params.motor_xy) if params.motor_xy is not None else None,
    )
