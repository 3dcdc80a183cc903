"""Poses the robot already has (SLAM, motion capture, wheel odometry) as a motion source."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import invert
from monohazard.io.trajectory import Trajectory, load_tum_trajectory
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.errors import OdometryError


class ExternalPosesConfig(BaseModel):
    """External poses: the frames' own ``groundtruth.txt`` or a TUM file.

    ``pose_frame`` says what the file's poses are of: the camera optical frame
    (``world_T_cam``, TUM's convention) or the robot base (``world_T_base``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    kind: Literal["external"] = "external"
    trajectory: Path | None = Field(default=None, description="TUM file; None = the input folder's groundtruth.txt")
    pose_frame: Literal["camera", "base"] = "camera"
    max_gap: float = Field(default=0.5, gt=0, description="largest pose gap (s) to interpolate across")
    sigma_translation: float = Field(default=0.002, ge=0, description="per-frame translation std, m (SLAM)")
    sigma_rotation: float = Field(default=0.0005, ge=0, description="per-frame rotation std dev, rad")


class ExternalPoses:
    """Motion from externally supplied poses, interpolated to frame stamps (SE(3)).

    ``world_T_base = world_T_cam @ cam_T_base`` when the poses are of the camera.
    """

    name = "external"

    def __init__(self, config: ExternalPosesConfig, mounting: Mounting) -> None:
        self.config = config
        self.cam_T_base = mounting.cam_T_base
        self.trajectory: Trajectory | None = (
            load_tum_trajectory(config.trajectory, config.max_gap) if config.trajectory is not None else None
        )
        self.reset()

    def reset(self) -> None:
        self._world_T_odom: NDArray[np.float64] | None = None
        self._prev_world_T_base: NDArray[np.float64] | None = None
        self._prev_var: NDArray[np.float64] | None = None

    def _pose(self, frame: Frame) -> NDArray[np.float64]:
        if self.trajectory is not None:
            P, ok = self.trajectory.at([frame.stamp])
            if not ok[0]:
                raise OdometryError(
                    self.name, frame.index, f"no pose within {self.config.max_gap} s of stamp {frame.stamp:.6f}"
                )
            pose = P[0]
        elif frame.world_T_cam is not None:
            pose = frame.world_T_cam
        else:
            raise OdometryError(self.name, frame.index, "frame has no pose (no groundtruth.txt entry near its stamp)")
        if self.config.pose_frame == "camera" and (self.trajectory is not None or frame.world_T_cam is not None):
            return np.asarray(pose @ self.cam_T_base)
        return np.asarray(pose)

    def update(self, frame: Frame) -> MotionEstimate:
        world_T_base = self._pose(frame)
        if self._world_T_odom is None or self._prev_world_T_base is None:
            self._world_T_odom = world_T_base
            prev_T_curr = np.eye(4)
        else:
            prev_T_curr = invert(self._prev_world_T_base) @ world_T_base
        self._prev_world_T_base = world_T_base
        s_t, s_r = self.config.sigma_translation, self.config.sigma_rotation
        floor = np.array([s_t**2] * 3 + [s_r**2] * 3)
        var = floor
        if frame.pose_covariance is not None:
            # the input's own pose covariance (e.g. nav_msgs/Odometry): the frame-to-frame increment's
            # variance is the growth of the absolute variance, never below the configured floor
            d = np.diag(np.asarray(frame.pose_covariance, dtype=np.float64))
            if self._prev_var is not None and np.all(np.isfinite(d)):
                var = np.maximum(d - self._prev_var, floor)
            self._prev_var = d
        cov = np.diag(var)
        return MotionEstimate(
            odom_T_base=invert(self._world_T_odom) @ world_T_base,
            prev_T_curr=prev_T_curr,
            covariance=cov,
            source=self.name,
        )


__all__ = ["ExternalPoses", "ExternalPosesConfig"]
