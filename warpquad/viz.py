"""Rerun recordings of rollouts (imported only by play)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr


class RerunRecorder:
    """Logs the vehicle's pose and trajectory, the target, actions and motor commands.

    Args:
        rrd: Write the recording to this .rrd file (or None).
        spawn: Open a Rerun viewer and stream to it.
        step_dt: Policy step (s), for the time axis.
    """

    def __init__(self, rrd: str | Path | None, spawn: bool, step_dt: float) -> None:
        self.rec = rr.RecordingStream("warpquad")
        if spawn:
            self.rec.spawn()
        if rrd is not None:
            self.rec.save(str(rrd))
        self.step_dt = step_dt
        self.trail: list[list[float]] = []
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    def log_world_box(self, low: list[float], high: list[float]) -> None:
        lo, hi = np.array(low), np.array(high)
        self.rec.log(
            "world/box",
            rr.Boxes3D(centers=[(lo + hi) / 2], half_sizes=[(hi - lo) / 2], colors=[(120, 120, 120)]),
            static=True,
        )

    def log_target(self, target: np.ndarray) -> None:
        self.rec.log("world/target", rr.Points3D([target], radii=0.05, colors=[(255, 60, 60)]))

    def log_step(
        self,
        step: int,
        pos: np.ndarray,
        quat_wxyz: np.ndarray,
        action: np.ndarray,
        motor_cmd: np.ndarray | None,
        reward: float,
    ) -> None:
        self.rec.set_time("time", duration=step * self.step_dt)
        w, x, y, z = (float(v) for v in quat_wxyz)
        self.rec.log("world/vehicle", rr.Transform3D(translation=pos, quaternion=rr.Quaternion(xyzw=[x, y, z, w])))
        self.rec.log(
            "world/vehicle/body", rr.Boxes3D(half_sizes=[[0.05, 0.05, 0.01]], colors=[(40, 120, 255)]), static=True
        )
        self.trail.append([float(v) for v in pos])
        self.rec.log("world/trajectory", rr.LineStrips3D([self.trail], colors=[(40, 200, 120)], radii=0.005))
        for i, name in enumerate(("f_des", "w_roll", "w_pitch", "w_yaw")[: len(action)]):
            self.rec.log(f"action/{name}", rr.Scalars(float(action[i])))
        if motor_cmd is not None:
            for i, u in enumerate(motor_cmd):
                self.rec.log(f"motor/m{i + 1}", rr.Scalars(float(u)))
        self.rec.log("reward", rr.Scalars(reward))

    def new_episode(self) -> None:
        self.trail = []

    def close(self) -> None:
        self.rec.flush()
