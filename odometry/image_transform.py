"""Motion source: the paper's image transform (sections V-E, VI-A), metric through the floor.

Per frame pair: the front end's matches (:mod:`monohazard.odometry.features`, the paper's Harris +
SIFT by default), the RANSAC similarity ``image_T_previmage`` over the best ``max_pairs`` (100)
matches (:mod:`monohazard.odometry.similarity`), and, when the mounting is known, metric planar
motion from the matches below the horizon (:mod:`monohazard.odometry.floor_motion`). Floor matches
are taken from all mutual matches below the horizon, not only the similarity's inliers: under
forward motion the floor's image motion is a strong homography, so few floor points fit a global
similarity.

The helpers of those modules are re-exported here for existing imports.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import se3_from_se2
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.features import FeatureParams, harris_corners, make_front_end
from monohazard.odometry.floor_motion import (
    FloorParams,
    PlanarMotion,
    fit_floor_motion,
    floor_band,
    floor_mask,
    kabsch_2d,
    planar_covariance_ros,
    planar_motion_from_floor,
    wheelchair_floor,
)
from monohazard.odometry.similarity import similarity_params, similarity_transform

FloatArray = NDArray[np.float64]


class ImageTransformConfig(FeatureParams):
    """The paper's image similarity transform, plus metric planar motion from floor matches."""

    kind: Literal["image_transform"] = "image_transform"
    metric_from_floor: bool = Field(default=True, description="derive metric prev_T_curr from floor matches")
    # The generic floor fit (6 m, 1.5 px), not wheelchair_floor(): this source matches over the whole image, so
    # few of its matches lie within 3.5 m, and descriptor keypoints are too coarse for a 0.5 px threshold.
    floor: FloorParams = Field(default_factory=FloorParams)
    unmetric_sigma: float = Field(default=1.0, gt=0, description="std dev (m, rad) reported when motion is not metric")


class ImageTransform:
    """Motion source: the paper's image similarity, metric through the floor when possible.

    Returns ``image_T_previmage`` every frame. ``prev_T_curr`` is metric (``metric=True``) when
    enough floor matches agree; otherwise it is the identity with ``metric=False`` and the
    covariance ``unmetric_sigma**2`` (motion cues give no evidence).

    Raises
    ------
    OdometryError
        When fewer than ``min_matches`` matches exist or RANSAC finds no similarity; the
        source then re-anchors on this frame (its next motion is relative to it).
    """

    name = "image_transform"

    def __init__(self, config: ImageTransformConfig, camera: PinholeCamera, mounting: Mounting | None) -> None:
        self.config = config
        self.camera = camera
        self.base_T_cam = None if mounting is None else mounting.base_T_cam
        #: the floor fit with the camera's effective range (see :func:`floor_band`)
        self.floor_params = (
            config.floor
            if self.base_T_cam is None
            else config.floor.model_copy(
                update={"max_range": floor_band(camera, self.base_T_cam, config.floor).max_range}
            )
        )
        self.front = make_front_end(config)
        self.reset()

    def reset(self) -> None:
        self.front.reset()
        self._rng = np.random.default_rng(0)
        self._prev_index: int | None = None
        self._odom_T_base: FloatArray = np.eye(4)

    def _undistort(self, uv: FloatArray) -> FloatArray:
        return self.camera.undistort_points(uv) if self.camera.has_distortion and len(uv) else uv

    def update(self, frame: Frame) -> MotionEstimate:
        """Match against the previous frame this source saw and estimate the transform.

        ``prev_T_curr`` is relative to the previous frame this source processed
        (``MotionEstimate.prev_index``).
        """
        cfg = self.config
        prev_uv, curr_uv = self.front.match(frame.gray, None)
        prev_index, self._prev_index = self._prev_index, frame.index
        if prev_index is None:
            self._odom_T_base = np.eye(4)
            return MotionEstimate(
                odom_T_base=np.eye(4),
                prev_T_curr=np.eye(4),
                covariance=np.zeros((6, 6)),
                source=self.name,
                image_T_previmage=np.eye(3),
                prev_index=frame.index,
            )
        if len(prev_uv) < cfg.min_matches:
            raise OdometryError(self.name, frame.index, f"{len(prev_uv)} matches, need {cfg.min_matches}")
        k = min(cfg.max_pairs, len(prev_uv))  # matches arrive sorted best first (sift/orb)
        sim = similarity_transform(
            prev_uv[:k], curr_uv[:k], cfg.ransac_threshold, cfg.ransac_iterations, cfg.ransac_confidence
        )
        if sim is None:
            raise OdometryError(self.name, frame.index, "RANSAC found no similarity transform")
        image_T_previmage, inl = sim
        info = {"matches": float(len(prev_uv)), "similarity_inliers": float(inl.sum())}
        motion = None
        why_not_metric = "metric motion off (metric_from_floor: false)" if not cfg.metric_from_floor else "no mounting"
        if cfg.metric_from_floor and self.base_T_cam is not None:
            fit = fit_floor_motion(
                self.camera,
                self.base_T_cam,
                self._undistort(prev_uv),
                self._undistort(curr_uv),
                self.floor_params,
                self._rng,
            )
            motion, why_not_metric = fit.motion, f"no metric motion from the floor ({fit.reason})"
        if motion is None:
            s = cfg.unmetric_sigma
            return MotionEstimate(
                odom_T_base=self._odom_T_base.copy(),
                prev_T_curr=np.eye(4),
                covariance=np.eye(6) * s * s,
                source=self.name,
                metric=False,
                image_T_previmage=image_T_previmage,
                info=info,
                prev_index=prev_index,
                reason=why_not_metric,
            )
        info["floor_inliers"] = float(motion.inliers.sum())
        info["floor_rms_px"] = motion.rms_px
        prev_T_curr = se3_from_se2(motion.prev_T_curr)
        # odom_T_curr = odom_T_prev prev_T_curr
        self._odom_T_base = self._odom_T_base @ prev_T_curr
        return MotionEstimate(
            odom_T_base=self._odom_T_base.copy(),
            prev_T_curr=prev_T_curr,
            covariance=planar_covariance_ros(motion.covariance),
            source=self.name,
            metric=True,
            image_T_previmage=image_T_previmage,
            info=info,
            prev_index=prev_index,
        )


__all__ = [
    "FeatureParams",
    "FloorParams",
    "ImageTransform",
    "ImageTransformConfig",
    "PlanarMotion",
    "fit_floor_motion",
    "floor_band",
    "floor_mask",
    "harris_corners",
    "kabsch_2d",
    "make_front_end",
    "planar_covariance_ros",
    "planar_motion_from_floor",
    "similarity_params",
    "similarity_transform",
    "wheelchair_floor",
]
