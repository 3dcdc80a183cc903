"""GTSAM-smoothed planar visual odometry for a wheelchair.

Front end: floor features (``detector="klt"`` by default: Shi-Tomasi corners below the horizon
tracked by Lucas-Kanade) give a metric planar motion measurement per frame through the floor
homography (:func:`monohazard.odometry.floor_motion.fit_floor_motion`), taken in the floor band
derived from the camera and its mounting (:func:`monohazard.odometry.floor_motion.floor_band`).

Back end (:mod:`monohazard.odometry.smoother`): a fixed-lag smoother
(``gtsam.IncrementalFixedLagSmoother``, window ``lag`` seconds) over the per-frame motion
increments ``D_k = prev_T_curr`` at frame k (``gtsam.Pose2``, base frame, x forward, y left). The
pose chain ``odom_T_k = odom_T_{k-1} D_k`` is composed outside the graph, so the graph holds only
increments and stays bounded. Factors per frame:

- visual measurement: ``PriorFactorPose2(D_k, z_k)`` with a Huber-robust Gaussian of the
  measurement covariance. This is the ``BetweenFactorPose2(X_{k-1}, X_k, z_k)`` of a pose graph
  written on the increment ``D_k = X_{k-1}^-1 X_k`` (same error, same Jacobian);
- wheelchair motion prior, non-holonomic: ``PriorFactorPose2(D_k, identity)`` with sigmas
  (large, ``sigma_lateral * dt``, large). For a differential drive moving on an arc with constant
  twist (v, 0, w), ``Log(D_k) = (v dt, 0, w dt)``: the lateral tangent component is exactly zero
  (the base origin is assumed on the drive axle);
- wheelchair motion prior, bounded acceleration (constant velocity):
  ``BetweenFactorPose2(D_{k-1}, D_k, Exp((r - 1) Log(D_{k-1})))``, r = dt_k / dt_{k-1}
  (identity at a constant frame rate), sigmas ``accel * dt_k^2``;
- optional wheel odometry: ``PriorFactorPose2(D_k, wheel increment)`` when wheel poses were pushed
  with :meth:`VisualOdometry.push_wheel_pose` around the frame's stamps.

``MotionEstimate.covariance`` is the smoother's marginal covariance of ``D_k`` (Pose2 tangent
x, y, theta in the current base frame) lifted to the ROS 6x6 ordering.

Tracking failure (no floor fit: too few matches or inliers, too few of the band's nearer half agreeing, or no
fit inside the prediction gate): the increment is then given by the motion prior alone. With
``on_failure="predict"`` (default) the source returns that prediction with ``valid=False``, a
``reason`` and its (inflated, by construction) marginal covariance; with ``on_failure="raise"`` it
raises :class:`~monohazard.odometry.errors.OdometryError` with that reason so the chain falls back,
and its next estimate is relative to the failed frame (``prev_index``), so nothing is counted twice.
A measured frame whose smoothed increment disagrees with its own floor inliers by more than
``consistency_px`` is not valid either.

Direct alignment (``direct``, :mod:`monohazard.odometry.direct`, off by default): when the floor
features give no fit, the previous frame's floor band is aligned photometrically into this one
(planar motion and pitch, Gauss-Newton on a pyramid, started at the smoother's prediction), and
when the anchor's corners give no fit on a vouched frame, the anchor's floor band is aligned
directly. A direct fit that does not converge, fits too few of the band's pixels or is too
uncertain is no measurement: the frame stays refused with the feature fit's reason. Optionally
(``direct.forward_backward``, off: it lowered the F1 on train, session 5) each direct fit is checked
by the backward alignment and its pitch sigma calibrated from the backward misses
(:func:`~monohazard.odometry.direct.forward_backward`, :class:`~monohazard.odometry.direct.PitchCalibration`),
and ``direct.min_sigma_pitch`` (0: off) floors the pitch sigma a direct measurement reports.

Camera lift (``estimate_lift``, off by default): the floor fits (frame-to-frame, anchor, direct) also estimate
the current camera's height change on the base (the seat's bob), with priors on its step
(``lift_step_sigma``) and on its value (``lift_sigma``); it decays to the mounting height like the pitch, the
anchor's running mean leaves it out like the pitch's, and ``odom_T_base = planar [R_y(p) | (0, 0, l)]``. On
train (session 6) it halves the feature VO's relative pitch error where the seat bobs but lets a lower level
in the floor band pass for a lifted camera (a plane ``D`` below the floor is the floor seen from ``D``
higher): drop-off F1 with VO 0.513 -> 0.48-0.51 over the prior variants tried, so it stays off.

What keeps it from standing still on cameras other than the rendered wheelchair's (a 416x128
camera 1.65 m above a road, 1 m per frame): the floor band comes from the camera (``floor_band``);
the prediction gate applies only once ``gate_after`` increments were measured, lapses after
``gate_memory`` s without one and is released after ``gate_release`` frames fitted only outside it
(re-seeding the smoother); tracks are followed in the previous image warped by the predicted floor
motion when it deforms an LK window by ``klt_warp_min_deformation`` px or more; while
bootstrapping the inlier distance follows the image motion (``floor.flow_relative_threshold``).
"""

from __future__ import annotations

import bisect
import logging
from collections.abc import Mapping
from dataclasses import replace
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, field_validator, model_validator

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera, Undistorter, floor_homography
from monohazard.geometry.transforms import make_transform, rot_y, se2, se2_from_se3, se2_params, se3_from_se2
from monohazard.odometry.anchor import Anchor, AnchorFit, AnchorParams, fit_to_anchor, make_anchor
from monohazard.odometry.base import INFO_ANCHORED, MotionEstimate
from monohazard.odometry.deblock import deblock, jpeg_blockiness
from monohazard.odometry.direct import (
    DirectFit,
    DirectParams,
    PitchCalibration,
    align_floor,
    forward_backward,
    image_pyramid,
)
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.features import FeatureParams, KltFrontEnd, make_front_end
from monohazard.odometry.floor_motion import (
    FloorFit,
    FloorParams,
    PlanarMotion,
    fit_floor_motion,
    floor_band,
    floor_reprojection_errors,
    pitched_base_T_cam,
    planar_covariance_ros,
    refine_previous_pitch,
    wheelchair_floor,
)
from monohazard.odometry.pitch_filter import AbsolutePitchFilter
from monohazard.odometry.smoother import MotionPriorParams, PlanarSmoother

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


def _pitch_transform(pitch: float, lift: float = 0.0) -> FloatArray:
    """(4, 4) rotation about the base's y axis by ``pitch`` rad and rise by ``lift`` m (the camera's nod and bob on
    the base): ``[R_y(pitch) | (0, 0, lift)]``."""
    return np.asarray(make_transform(rot_y(pitch), np.array([0.0, 0.0, lift])), dtype=np.float64)


def _inverse_pitch_transform(pitch: float, lift: float = 0.0) -> FloatArray:
    """(4, 4) inverse of :func:`_pitch_transform`: ``[R_y(-pitch) | -R_y(-pitch) (0, 0, lift)]``."""
    R = rot_y(-pitch)
    t = np.zeros(3) if lift == 0.0 else -(R @ np.array([0.0, 0.0, lift]))
    return np.asarray(make_transform(R, t), dtype=np.float64)


class VisualOdometryConfig(FeatureParams):
    """GTSAM-smoothed planar visual odometry from floor features."""

    kind: Literal["vo"] = "vo"
    detector: Literal["sift", "orb", "klt"] = Field(default="klt", description="front end (klt is the fast one)")
    max_corners: int = Field(default=150, ge=8, description="floor features tracked")
    klt_window: int = Field(
        default=25, ge=5, description="Lucas-Kanade window side, px (25: chosen on train; tracks on noisy floors)"
    )
    klt_fb_check: bool = Field(default=False, description="forward-backward LK check (floor RANSAC rejects outliers)")
    klt_grid: tuple[int, int] = Field(default=(4, 3), description="detection buckets (columns, rows), floor band")
    klt_predict_warp: bool = Field(
        default=True,
        description="warp the previous image by the floor homography of the predicted motion before tracking "
        "(removes the tracking bias of floor patches stretched by a wide baseline or a tilted camera)",
    )
    klt_warp_min_deformation: float = Field(
        default=0.5,
        ge=0,
        description="warp only when the predicted motion deforms an LK window by at least this much (px, corner "
        "displacement relative to the centre): small deformations track well unwarped, and the warp's resampling "
        "and replicated border cost accuracy",
    )
    deblock_min_blockiness: float | None = Field(
        default=None,
        ge=0,
        description="remove JPEG block artefacts (odometry.deblock) from the VO's images while the running mean of "
        "the floor band's blockiness (step across the 8 px block boundaries over the step elsewhere; 1.00 for "
        "never-compressed images, 2-3.5 on train's JPEG quality 51-79 renders) is at least this; 0 = always, "
        "None (default) = never. Off: on train (session 7) 1.2 took the 14-scene VO set's false alarms 0.10 -> "
        "0.00 % at the same recall (0.460 -> 0.463) but raised the tiles room 1052's 2.30 -> 3.22 %, and the "
        "strong-noise rooms 1015 / 1024 stay refused (BENCHMARKS.md 'Visual odometry, session 7')",
    )
    klt_border: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="drop tracks whose LK window reaches past the image border (fraction of half the window); off "
        "by default: the bottom rows are the nearest, most informative floor, and with klt_predict_warp their "
        "tracks are good",
    )
    floor: FloorParams = Field(default_factory=wheelchair_floor)
    noise_thresholds: tuple[float, ...] = Field(
        default=(1.0, 2.0),
        description="inlier distances (px) tried in turn when the floor fit at floor.ransac_threshold finds too few "
        "agreeing matches: tracks on noisy, compressed or faint floors scatter by 1-2 px; the measurement's pixel "
        "sigma grows in proportion, so its covariance says how good it is",
    )
    noise_max_flow_px: float = Field(
        default=8.0,
        gt=0,
        description="the noise_thresholds are tried only when the floor features moved less than this (median, "
        "px): tracking noise does not grow with the image motion, so an error that appears at larger motions is "
        "a model error (intrinsics, mounting, reflections; the real RealSense floor at 10-46 px per frame)",
    )
    noise_inlier_ratio: float = Field(
        default=0.6,
        ge=0,
        lt=1,
        description="agreement a fit at a noise_thresholds distance needs (fraction of the floor matches): noise "
        "keeps most floor tracks within 2 sigma, while reflections on a polished floor or another plane agree "
        "with a wrong motion only in part",
    )
    estimate_pitch: bool = Field(
        default=True,
        description="estimate the camera's pitch in every frame (suspension nod, bumps) with the planar motion "
        "(FloorParams.estimate_pitch); the pitch is relative to mounting.yaml and decays to it with pitch_memory",
    )
    estimate_lift: bool = Field(
        default=False,
        description="with estimate_pitch, also estimate the camera's height change on the base in every frame (the "
        "seat's bob; FloorParams.estimate_lift), measured against the anchor as the pitch is; it decays to the "
        "mounting's height with pitch_memory and is reported in odom_T_base's z. Off: on train (the 14-scene VO "
        "set, session 6) it halves the sweep references' relative pitch error where the seat bobs (1045 6.5 -> "
        "2.6 mrad, 1006 5.9 -> 3.5) and the false alarms fall (0.11 -> 0.09 %), but a lower level in the floor "
        "band passes for a lifted camera (platform 1013: R 0.30 -> 0.06) and the drop-off F1 falls 0.513 -> "
        "0.503 (BENCHMARKS.md 'Visual odometry, session 6')",
    )
    lift_sigma: float = Field(
        default=0.01,
        gt=0,
        description="prior sigma of the camera's height above the mounting's in each floor fit, m "
        "(FloorParams.lift_sigma)",
    )
    lift_step_sigma: float = Field(
        default=0.005,
        gt=0,
        description="prior sigma of its change against the prediction, m (FloorParams.lift_step_sigma)",
    )
    lift_max: float = Field(
        default=0.04,
        gt=0,
        description="a fit whose camera is farther than this above or below the mounting height (m) is not valid "
        "(with estimate_lift): a seat bobs by up to ~15 mm",
    )
    pitch_max: float = Field(
        default=0.026,
        gt=0,
        description="a fit whose camera pitch is farther than this from the mounting's (rad; 1.5 deg) is not valid: "
        "a seat nods by up to ~1 deg, more means the floor model is absorbing another error",
    )
    pitch_memory: float = Field(
        default=0.7,
        gt=0,
        description="time constant, s, with which the pitch estimate returns to the mounting's (its frame-to-frame "
        "steps are well measured, its absolute value only weakly: the decay bounds its drift)",
    )
    anchor_pitch_measured: bool = Field(
        default=False,
        description="measure the anchor's absolute pitch from each anchored fit (floor_motion.refine_previous_pitch: "
        "the anchor's pitch free) and, at the next anchor, correct the pitch by the information-weighted mean "
        "offset (shrunk by the prior anchor_pitch_sigma) instead of leaving out the running mean of the anchored "
        "pitch. Off, and harmful as it stands: it removes the tiles room 1052's absolute pitch error (-13.7 -> -2.2 "
        "mrad, its false alarms 2.30 -> 0.00 %) but each renewal's correction jumps by the measurement's noise "
        "(~2-5 mrad per fit), which the sweep's references across it read as relative pitch: train VO set false "
        "alarms 0.10 -> 4.4 % (BENCHMARKS.md 'Visual odometry, session 7'); with anchor_pitch_repose the jumps go "
        "(4.4 -> 0.5 %), the per-renewal noise of the absolute pitch stays (BENCHMARKS.md 'Visual odometry round 2, "
        "session 7')",
    )
    anchor_pitch_repose: bool = Field(
        default=False,
        description="announce each anchor renewal's pitch (and lift) correction as MotionEstimate.base_T_reposed, "
        "so the stages holding earlier poses (the chain's history, the sweep's keyframes and floor plane) re-pose "
        "them by the same correction and relative poses across a renewal do not jump; prev_T_curr is then relative "
        "to the previous frame's re-posed pose. Meant for anchor_pitch_measured (whose corrections are large), "
        "applies to the default running-mean correction as well. Off: with anchor_pitch_measured it brings train's "
        "false alarms from 4.4 to 0.5 % (1052 stays 0.00 %) but the VO set's F1 0.586 and false alarms 0.51 % stay "
        "short of fused_vo's 0.621 and 0.10 % (BENCHMARKS.md 'Visual odometry round 2, session 7')",
    )
    anchor_pitch_sigma: float = Field(
        default=0.015,
        gt=0,
        description="prior sigma (rad) of the anchor's pitch offset for anchor_pitch_measured: the seat's nod "
        "(train cameras nod up to ~16 mrad)",
    )
    anchor_pitch_filter: bool = Field(
        default=False,
        description="with anchor_pitch_measured: keep a running estimate of the absolute pitch over the anchor "
        "spans (odometry.pitch_filter.AbsolutePitchFilter, a scalar error-state Kalman filter started at "
        "anchor_pitch_sigma) so that each renewal corrects by K z with K = P / (P + R) (z the span's measured "
        "offset, R its variance, at least anchor_pitch_span_sigma^2) instead of restarting from the prior; weak "
        "spans (anchor_pitch_span_sigma_max), spans whose fits disagree (anchor_pitch_spread_max) or that disagree "
        "with the estimate (anchor_pitch_gate) correct nothing. Off: with anchor_pitch_repose and these defaults "
        "train's VO set F1 0.622 -> 0.670 and false alarms 0.13 -> 0.11 % (1052 2.42 -> 0.00 %), but 1007 0.13 -> "
        "1.18 %, and the neighbouring settings (step sigma 5 mrad, nod sigma 3 or 6 mrad, no nod measurement) give "
        "F1 0.595-0.628 with false alarms 0.26-1.99 % (the bobbing room 1006 0.55-10.5 %): a knife-edge, not a "
        "default (BENCHMARKS.md 'Visual odometry, session 8')",
    )
    anchor_pitch_span_sigma: float = Field(
        default=0.002,
        gt=0,
        description="smallest sigma (rad) one span's measured anchor-pitch offset may claim (anchor_pitch_filter): "
        "the span's fits share the anchor's corners, so their information does not add up",
    )
    anchor_pitch_span_sigma_max: float = Field(
        default=0.015,
        gt=0,
        description="a span whose measured offset has a larger sigma (rad) corrects nothing (anchor_pitch_filter): on "
        "train the spans of the tiles room 1052 measure to 2-5 mrad, those of the platform room 1013, wrong by "
        "20-100 mrad, claim 24-60 mrad",
    )
    anchor_pitch_nod_sigma: float | None = Field(
        default=0.004,
        gt=0,
        description="with anchor_pitch_filter: also take the seat's nod as zero-mean on the mounting (train: the true "
        "nod's mean over a drive is within 1.2 mrad of the mounting's, while it starts at +1 to +15 mrad), each "
        "renewal measuring the absolute pitch error as minus the running mean (anchor_pitch_nod_memory) of the VO's "
        "anchored pitch, kept across renewals (shifted by each correction), with this sigma (rad; inflated by "
        "memory / elapsed while less than a memory has elapsed since the start); None: not used",
    )
    anchor_pitch_nod_memory: float = Field(
        default=2.0, gt=0, description="time constant (s) of the running mean pitch for anchor_pitch_nod_sigma"
    )
    anchor_pitch_step_sigma: float = Field(
        default=0.003,
        ge=0,
        description="sigma (rad) the absolute pitch error gains at each renewal (anchor_pitch_filter): the renewal "
        "frame's pitch relative to the old anchor, and the chain's drift between spans (on train the true error "
        "moves by 2-5 mrad between renewals in 1052; with 1 mrad and an 8 mrad span limit the VO set's F1 was 0.586)",
    )
    anchor_pitch_gate: float = Field(
        default=3.0,
        gt=0,
        description="a span whose offset exceeds this many sigmas of sqrt(P + R) corrects nothing "
        "(anchor_pitch_filter)",
    )
    anchor_pitch_spread_max: float = Field(
        default=3.0,
        gt=0,
        description="a span whose fits scatter around their mean by more than this (weighted RMS, in the fits' own "
        "sigmas) corrects nothing (anchor_pitch_filter): another plane in the floor band pulls them apart",
    )
    anchor: AnchorParams = Field(
        default_factory=AnchorParams,
        description="measure each frame directly against an anchor frame (odometry.anchor): relative poses over "
        "the sweep's baselines without chained per-frame errors",
    )
    direct: DirectParams = Field(
        default_factory=DirectParams,
        description="direct photometric alignment of the floor band (odometry.direct) measures a frame whose floor "
        "features gave no fit, inside the motion prior's warm gate",
    )
    prior: MotionPriorParams = Field(default_factory=MotionPriorParams)
    lag: float = Field(default=1.0, gt=0, description="fixed-lag smoother window, s")
    gate: bool = Field(default=True, description="reject floor fits outside the motion prior's prediction gate")
    gate_after: int = Field(
        default=3,
        ge=0,
        description="the gate applies once this many increments were measured since the (re)start: before, "
        "the prior has not seen the robot's speed (a car at 1 m per frame is far outside a wheelchair's prior)",
    )
    gate_memory: float = Field(
        default=1.0,
        gt=0,
        description="the gate lapses when no increment was measured for this long, s (the constant-velocity "
        "prediction no longer knows the speed); a fit accepted outside the lapsed gate re-seeds the smoother",
    )
    gate_release: int = Field(
        default=2,
        ge=1,
        description="after this many consecutive frames whose floor fits lie only outside the gate, the ungated "
        "fit is taken and re-seeds the smoother: the motion prior is wrong for this platform (a car accelerates "
        "faster than the wheelchair prior allows) and must not hold the estimate still",
    )
    min_parallax_px: float = Field(
        default=1.0,
        ge=0,
        description="a floor fit whose inliers moved less than this (median, px) but more than the inlier "
        "distance is not valid: so little floor parallax cannot tell the floor from a wall or another plane "
        "(a 1.65 m camera whose nearest floor is 6 m away, at 5 cm per frame); below the inlier distance the "
        "robot is taken as standing still",
    )
    consistency_px: float = Field(
        default=2.0,
        gt=0,
        description="a smoothed increment whose median image residual on the floor inliers exceeds this (px) "
        "while they moved more is not valid: the motion prior overrode the measurement",
    )
    track_memory: bool = Field(
        default=True,
        description="weight each KLT track in the floor RANSAC by its history of floor inliers "
        "(keeps the floor winning when a lower level, a wall or furniture fills most of the floor band)",
    )
    track_score_max: float = Field(default=4.0, gt=0, description="clamp of a track's floor log-odds score")
    huber_k: float = Field(default=1.345, gt=0, description="Huber threshold on the whitened visual residual")
    min_sigma_xy: float = Field(default=0.0005, gt=0, description="floor on the visual measurement's x, y sigma, m")
    min_sigma_yaw: float = Field(default=0.0005, gt=0, description="floor on the visual measurement's yaw sigma, rad")
    wheel_sigma_xy: float = Field(default=0.005, gt=0, description="wheel odometry increment sigma, m")
    wheel_sigma_yaw: float = Field(default=0.01, gt=0, description="wheel odometry increment sigma, rad")
    on_failure: Literal["predict", "raise"] = Field(default="predict", description="when floor tracking fails")
    max_frame_gap: float = Field(default=0.5, gt=0, description="a longer gap between frames restarts the source, s")
    rebase_every: int = Field(default=5000, ge=10, description="frames after which the smoother is re-seeded")

    @field_validator("floor", mode="before")
    @classmethod
    def _floor_overrides_wheelchair_floor(cls, value: object) -> object:
        """A partial ``floor:`` mapping overrides :func:`wheelchair_floor`'s settings, the ones this source uses
        when ``floor`` is absent, not the bare :class:`FloorParams` defaults (which would silently switch the
        agreement check off and widen the inlier distance and the floor range)."""
        if isinstance(value, Mapping):
            return {**wheelchair_floor().model_dump(), **value}
        return value

    @model_validator(mode="after")
    def _pitch_filter_needs_measurement(self) -> VisualOdometryConfig:
        if self.anchor_pitch_filter and not self.anchor_pitch_measured:
            raise ValueError("anchor_pitch_filter needs anchor_pitch_measured: true (it filters the measured offsets)")
        return self


class VisualOdometry:
    """Motion source: floor-feature planar VO smoothed by a GTSAM fixed-lag smoother.

    Every estimate says whether it is trustworthy: ``valid=False`` with a ``reason`` when the
    floor gave no measurement (the increment is then the motion prior's prediction), when the
    smoothed increment disagrees with the floor matches it was fitted to, or when no floor is in
    view at all. ``info`` carries the match counts and the median image motion of the floor-band
    matches (``floor_flow_px``): features that moved while the estimate did not is a failure,
    never a silent identity.

    Parameters
    ----------
    config : VisualOdometryConfig
    camera : PinholeCamera
    mounting : Mounting
        The floor homography needs the camera height and tilt.
    """

    name = "vo"

    def __init__(self, config: VisualOdometryConfig, camera: PinholeCamera, mounting: Mounting) -> None:
        self.config = config
        self.camera = camera
        self.base_T_cam = mounting.base_T_cam
        self.band = floor_band(camera, self.base_T_cam, config.floor)
        self.mask = self.band.mask
        #: the floor fit with the camera's effective range (see :func:`floor_band`)
        self.floor_params: FloorParams = config.floor.model_copy(
            update={
                "max_range": self.band.max_range,
                "flow_relative_threshold": 0.0,
                "estimate_pitch": config.estimate_pitch,
                "estimate_lift": config.estimate_pitch and config.estimate_lift,
                "lift_sigma": config.lift_sigma,
                "lift_step_sigma": config.lift_step_sigma,
            }
        )
        #: while bootstrapping (no predicted warp yet) the inlier distance follows the observed motion
        self.bootstrap_floor_params: FloorParams = config.floor.model_copy(
            update={
                "max_range": self.band.max_range,
                "estimate_pitch": config.estimate_pitch,
                "estimate_lift": config.estimate_pitch and config.estimate_lift,
                "lift_sigma": config.lift_sigma,
                "lift_step_sigma": config.lift_step_sigma,
            }
        )
        if self.band.rows == 0:
            log.warning(
                "vo: no floor in view (camera %.2f m high, pitch %.1f deg, %dx%d): every frame will be invalid",
                mounting.height,
                np.degrees(mounting.pitch),
                camera.width,
                camera.height,
            )
        elif self.band.extended:
            log.info(
                "vo: floor band extended to %d rows (floor from %.1f m; configured max_range %.1f m)",
                self.band.rows,
                self.band.max_range,
                config.floor.max_range,
            )
        self._floor_H = floor_homography(camera, self.base_T_cam)
        # a Lucas-Kanade window taller than half the floor band straddles its top (walls, the horizon margin): on a
        # narrow band (416x128 road camera: 26 rows) the window shrinks to that, never below 15 px
        window = min(config.klt_window, max(15, 2 * (self.band.rows // 4) + 1))
        if window != config.klt_window:
            self.config = config = config.model_copy(update={"klt_window": window})
        self.front = make_front_end(config)
        #: the direct alignment fits the lift when the VO estimates it
        self._direct_params = config.direct.model_copy(
            update={
                "estimate_lift": config.estimate_pitch and config.estimate_lift,
                "lift_sigma": config.lift_sigma,
            }
        )
        self.back = PlanarSmoother(config)
        self._undistorter = Undistorter(camera)
        self._wheel_t: list[float] = []
        self._wheel_T: list[FloatArray] = []
        # running mean of the floor band's JPEG blockiness (deblock): a property of the camera, kept over restarts
        self._blockiness: float | None = None
        self.reset()

    def reset(self) -> None:
        self.front.reset()
        self.back.reset()
        self._rng = np.random.default_rng(0)
        self._track_score: dict[int, float] = {}
        self._prev_index: int | None = None
        self._prev_stamp = 0.0
        self._odom_T_base: FloatArray = np.eye(4)
        self._odom_T_planar: FloatArray = np.eye(4)  # odom_T_base without the camera's pitch
        self._measured = 0  # increments measured since the (re)start
        self._gated_run = 0  # consecutive frames whose fits lay only outside the gate
        self._inlier_px = float("nan")  # the inlier distance of the last fit, px (nan: bootstrap, motion-relative)
        self._last_measured_stamp = -np.inf
        self._pitch = 0.0  # rad, the last frame's camera pitch relative to the mounting
        self._prev_anchored_stamp = 0.0
        self._anchor: Anchor | None = None
        self._pitch_mean = 0.0  # rad, running mean (anchor.pitch_memory) of the anchored pitch since the last anchor
        self._lift = 0.0  # m, the last frame's camera height above the mounting's (estimate_lift)
        self._lift_mean = 0.0  # m, running mean of the anchored lift since the last anchor
        # anchor_pitch_measured: sum of w_i (p_anchor,i - anchor pitch) and of w_i = 1 / sigma_i^2 over the span
        self._anchor_offset_sum = 0.0
        self._anchor_offset_info = 0.0
        # anchor_pitch_filter: the running absolute-pitch estimate, and the VO pitch's drift (its decay to the
        # mounting's) since the last anchored frame, rad
        self._pitch_filter: AbsolutePitchFilter | None = None
        if self.config.anchor_pitch_filter:
            c = self.config
            self._pitch_filter = AbsolutePitchFilter(
                c.anchor_pitch_sigma,
                c.anchor_pitch_span_sigma,
                c.anchor_pitch_step_sigma,
                c.anchor_pitch_gate,
                c.anchor_pitch_spread_max,
                c.anchor_pitch_span_sigma_max,
            )
        self._pitch_drift = 0.0
        # anchor_pitch_nod_sigma: running mean of the anchored pitch (shifted by the corrections) and its time, s
        self._nod_mean = 0.0
        self._nod_elapsed = 0.0
        self._nod_stamp: float | None = None
        # anchor_pitch_repose: base_T_reposed of the renewal on the frame being processed (None: no correction)
        self._repose: FloatArray | None = None
        self._prev_gray: NDArray[np.uint8] | None = None  # the previous frame's image (direct alignment)
        self._pitch_calibration = PitchCalibration(self.config.direct)  # the direct fits' calibrated pitch sigma
        self._anchor_pyramid: tuple[int, list[NDArray[np.float32]]] | None = None  # (anchor index, its pyramid)

    # -- wheel odometry hook -------------------------------------------------------------------

    def push_wheel_pose(self, stamp: float, odom_T_base: FloatArray) -> None:
        """Hook for wheel odometry: a planar wheel pose (3, 3) at ``stamp`` (s), in the wheel's odom frame.

        Poses must arrive in time order (older or repeated stamps are ignored); a frame whose
        stamp and whose previous frame's stamp both lie inside the pushed poses gets a
        wheel-odometry factor on its increment (``wheel_sigma_*``).
        """
        if self._wheel_t and stamp <= self._wheel_t[-1]:
            return
        self._wheel_t.append(float(stamp))
        self._wheel_T.append(np.asarray(odom_T_base, dtype=np.float64))
        if len(self._wheel_t) > 2000:
            del self._wheel_t[:1000], self._wheel_T[:1000]

    def _wheel_at(self, t: float) -> FloatArray | None:
        i = bisect.bisect_left(self._wheel_t, t)
        if i < len(self._wheel_t) and abs(self._wheel_t[i] - t) < 1e-9:
            return self._wheel_T[i]
        if i == 0 or i >= len(self._wheel_t):
            return None
        t0, t1 = self._wheel_t[i - 1], self._wheel_t[i]
        x0, y0, a0 = se2_params(self._wheel_T[i - 1])
        x1, y1, a1 = se2_params(self._wheel_T[i])
        s = (t - t0) / (t1 - t0)
        da = float(np.arctan2(np.sin(a1 - a0), np.cos(a1 - a0)))
        # linear interpolation of x, y and heading: q(s) = q0 + s (q1 - q0)
        return se2(x0 + s * (x1 - x0), y0 + s * (y1 - y0), a0 + s * da)

    def _wheel_increment(self, t0: float, t1: float) -> tuple[FloatArray, FloatArray] | None:
        if not self._wheel_t:
            return None
        W0, W1 = self._wheel_at(t0), self._wheel_at(t1)
        if W0 is None or W1 is None:
            return None
        c = self.config
        # wheel increment prev_T_curr = W(t0)^-1 W(t1)
        return np.linalg.inv(W0) @ W1, np.diag([c.wheel_sigma_xy**2, c.wheel_sigma_xy**2, c.wheel_sigma_yaw**2])

    # -- per frame ---------------------------------------------------------------------------

    def _deblocked(self, frame: Frame) -> Frame:
        """The frame with its image's JPEG block artefacts removed when the band's running blockiness says so.

        ``b_k = B_k`` on the first frame, ``b_k = b_{k-1} + (B_k - b_{k-1}) / 5`` after it (a running mean over ~5
        frames, so that the decision does not flicker between consecutive frames); deblocked while
        ``b_k >= deblock_min_blockiness``.
        """
        thr = self.config.deblock_min_blockiness
        if thr is None:
            return frame
        if thr > 0.0:
            b = jpeg_blockiness(frame.gray, self.mask[:, 0] > 0 if self.mask.size else None)
            self._blockiness = b if self._blockiness is None else self._blockiness + (b - self._blockiness) / 5.0
            if self._blockiness < thr:
                return frame
        return replace(frame, gray=deblock(frame.gray))

    def _update_track_scores(
        self, ids: NDArray[np.int64], score: FloatArray, inliers: NDArray[np.bool_] | None
    ) -> None:
        """Floor log-odds per track: +1 when a floor inlier, -1 when not (clamped); tracks not seen are dropped."""
        if inliers is None:  # no trusted fit: keep the scores of the surviving tracks unchanged
            new = score
        else:
            m = self.config.track_score_max
            # s <- clip(s + (+1 if inlier else -1), -m, m)
            new = np.clip(score + np.where(inliers, 1.0, -1.0), -m, m)
        self._track_score = {int(i): float(v) for i, v in zip(ids, new, strict=True)}

    def _restart(self, frame: Frame) -> MotionEstimate:
        self.reset()
        self.front.match(frame.gray, self.mask)
        self._prev_gray = frame.gray
        self._prev_index = frame.index
        self._prev_stamp = frame.stamp
        return MotionEstimate(
            odom_T_base=np.eye(4),
            prev_T_curr=np.eye(4),
            covariance=np.zeros((6, 6)),
            source=self.name,
            prev_index=frame.index,
        )

    def _predicted_floor_warp(self, prediction: FloatArray | None) -> FloatArray | None:
        """Homography (3, 3) previous -> current pixels of the floor under the predicted increment (3, 3), or None.

        A floor point at ``a`` in the current base is at ``b = P a`` in the previous one, so
        ``uv_curr = H_f P^-1 H_f^-1 uv_prev`` (``H_f`` = floor homography).
        """
        cfg = self.config
        if prediction is None or not cfg.klt_predict_warp or not self.back.has_increments or self.band.rows == 0:
            return None
        Hf = floor_homography(self.camera, pitched_base_T_cam(self.base_T_cam, self._pitch, self._lift), check=False)
        H = np.asarray(Hf @ np.linalg.inv(prediction) @ np.linalg.inv(Hf), dtype=np.float64)
        H = H / H[2, 2]
        return H if self._window_deformation_px(H) >= cfg.klt_warp_min_deformation else None

    def _window_deformation_px(self, H: FloatArray) -> float:
        """Largest displacement (px) of an LK window's corners relative to its centre under ``H`` (3, 3), at the
        top, middle and bottom of the floor band (centre column): how much a floor patch deforms between frames."""
        rows = np.flatnonzero(self.mask[:, 0])
        half = 0.5 * self.config.klt_window
        corners = np.array([[-half, -half], [half, -half], [-half, half], [half, half]])
        worst = 0.0
        for v in (rows[0] + half, 0.5 * (rows[0] + rows[-1]), rows[-1] - half):
            c = np.array([[self.camera.cx, float(v)]])
            pts = np.vstack([c, c + corners]).reshape(-1, 1, 2)
            q = cv2.perspectiveTransform(pts, H).reshape(-1, 2)
            # corner motion minus the centre's motion = the patch's deformation
            d = (q[1:] - q[0]) - corners
            worst = max(worst, float(np.max(np.hypot(d[:, 0], d[:, 1]))))
        return worst

    def _matches(self, frame: Frame, prediction: FloatArray | None = None) -> tuple[FloatArray, FloatArray]:
        """Floor-band matches (N, 2) previous -> current frame, undistorted."""
        warp = self._predicted_floor_warp(prediction)
        if isinstance(self.front, KltFrontEnd):
            prev_uv, curr_uv = self.front.match(frame.gray, self.mask, warp)
        else:
            prev_uv, curr_uv = self.front.match(frame.gray, self.mask)
        if self.camera.has_distortion and len(prev_uv):
            prev_uv = self.camera.undistort_points(prev_uv)
            curr_uv = self.camera.undistort_points(curr_uv)
        return prev_uv, curr_uv

    def _track_weights(self, n: int) -> tuple[NDArray[np.int64] | None, FloatArray | None, FloatArray | None]:
        """(track ids, floor log-odds scores, RANSAC weights) of the last matches, or Nones without track memory."""
        ids = getattr(self.front, "last_ids", None) if self.config.track_memory else None
        if ids is None or len(ids) != n:
            return None, None, None
        score = np.array([self._track_score.get(int(i), 0.0) for i in ids])
        # P(floor | track history) = 1 / (1 + exp(-s)), s = floor log-odds (0 for a new track)
        return ids, score, 1.0 / (1.0 + np.exp(-score))

    def _gate_is_warm(self, stamp: float) -> bool:
        """The prediction gate applies: enough increments measured (``gate_after``), the last one recent
        (``gate_memory``)."""
        c = self.config
        return c.gate and self._measured >= c.gate_after and stamp - self._last_measured_stamp <= c.gate_memory

    def _measure(
        self,
        stamp: float,
        flow_px: float,
        prediction: tuple[FloatArray, FloatArray] | None,
        prev_uv: FloatArray,
        curr_uv: FloatArray,
        weights: FloatArray | None,
    ) -> tuple[FloorFit, bool]:
        """The floor fit of this frame and whether the smoother must be re-seeded with it.

        With a warm gate the fit is gated by the smoother's prediction. With a lapsed gate (after a
        restart or a long failure) it is not, and a fit outside the prediction's gate re-seeds the
        smoother: the constant-velocity prior no longer knows the speed and must not pull the
        measurement toward it. After ``gate_release`` consecutive frames whose fits lie only
        outside a warm gate, the ungated fit is taken and re-seeds the smoother too.
        """
        cfg = self.config
        warm = prediction is not None and self._gate_is_warm(stamp)
        self._inlier_px = self.floor_params.ransac_threshold if self._measured >= cfg.gate_after else float("nan")
        # bootstrapping: the tracks were not warped by a prediction, so floor patches stretched by a wide baseline are
        # tracked with a bias that grows with the motion; the inlier distance follows the observed motion
        params = self.floor_params if self._measured >= cfg.gate_after else self.bootstrap_floor_params

        def fit_with(p: FloorParams, gate: tuple[FloatArray, FloatArray] | None) -> FloorFit:
            """The floor fit of this frame's tracks with RANSAC parameters ``p``, gated by ``gate`` (None: ungated)."""
            return fit_floor_motion(
                self.camera,
                self.base_T_cam,
                prev_uv,
                curr_uv,
                p,
                self._rng,
                gate,
                weights,
                pitch_prev=self._pitch,
                lift_prev=self._lift,
            )

        fit = fit_with(params, prediction if warm else None)
        # image noise (sensor noise, JPEG, a dark or faint floor) spreads the tracks of a correct motion beyond the
        # inlier distance: wider ones are tried in turn, each with a proportionally larger pixel sigma (covariance)
        for thr in cfg.noise_thresholds:
            # (a fit gated out by its agreement alone had enough inliers in the gate: wider distances may rescue it)
            if fit.motion is not None or (fit.gated_out and not fit.by_ratio) or thr <= params.ransac_threshold:
                break
            if flow_px > cfg.noise_max_flow_px:
                break
            k = thr / params.ransac_threshold
            wide = params.model_copy(
                update={
                    "ransac_threshold": thr,
                    "pixel_sigma": params.pixel_sigma * k,
                    "min_inlier_ratio": max(params.min_inlier_ratio, cfg.noise_inlier_ratio),
                }
            )
            retry = fit_with(wide, prediction if warm else None)
            if retry.motion is not None or retry.gated_out:
                fit = retry
                self._inlier_px = thr
        reseed = False
        self._gated_run = self._gated_run + 1 if fit.gated_out else 0
        if fit.gated_out and self._gated_run >= cfg.gate_release:
            free = fit_with(params, None)
            if free.motion is not None:
                self._gated_run = 0
                return free, self.back.has_increments
        if fit.motion is not None and prediction is not None and not warm and self.back.has_increments:
            P, C = prediction
            d = np.subtract(se2_params(fit.motion.prev_T_curr), se2_params(P))
            d[2] = np.arctan2(np.sin(d[2]), np.cos(d[2]))
            # outside the lapsed gate: d^T C^-1 d > gate_sigmas^2
            reseed = bool(d @ np.linalg.solve(C, d) > cfg.floor.gate_sigmas**2)
        return fit, reseed

    def _direct(
        self, gray: NDArray[np.uint8], stamp: float, prediction: tuple[FloatArray, FloatArray] | None
    ) -> tuple[FloorFit | None, DirectFit | None]:
        """A floor fit by direct alignment of the previous frame's floor band into ``gray`` (:func:`align_floor`),
        started at the smoother's prediction; None unless the prediction gate is warm (the direct fit never
        bootstraps the speed) and the fit is a measurement inside that gate (``floor.gate_sigmas``)."""
        cfg = self.config
        dp = cfg.direct
        warm = self._gate_is_warm(stamp)
        if (
            not (dp.enabled and dp.frames)
            or self._prev_gray is None
            or prediction is None
            or not (warm or dp.bootstrap)
        ):
            return None, None
        n = max(dp.levels)
        ref = image_pyramid(self._undistorter.image(self._prev_gray), n)
        cur = image_pyramid(self._undistorter.image(gray), n)
        P, C = prediction
        cam = self._undistorter.camera
        df = align_floor(
            ref,
            cur,
            self.mask,
            cam,
            self.base_T_cam,
            self._pitch,
            P,
            self._pitch,
            self._direct_params,
            self._lift,
            self._lift,
        )
        if dp.forward_backward:
            df, miss = forward_backward(df, ref, cur, self.mask, cam, self.base_T_cam, self._pitch, P, dp)
            df = self._pitch_calibration.check(df, miss)
        if not df.ok:
            return None, df
        cov3 = df.covariance[:3, :3].copy()
        cov3[0, 0] = max(cov3[0, 0], cfg.min_sigma_xy**2)
        cov3[1, 1] = max(cov3[1, 1], cfg.min_sigma_xy**2)
        cov3[2, 2] = max(cov3[2, 2], cfg.min_sigma_yaw**2)
        d = np.subtract(se2_params(df.ref_T_curr), se2_params(P))
        d[2] = np.arctan2(np.sin(d[2]), np.cos(d[2]))
        # inside the gate: d^T (C + Cov) ^-1 d <= gate_sigmas^2
        if warm and float(d @ np.linalg.solve(C + cov3, d)) > cfg.floor.gate_sigmas**2:
            return None, df
        motion = PlanarMotion(df.ref_T_curr, cov3, np.zeros(0, dtype=bool), df.residual, df.pitch, df.lift)
        return FloorFit(motion), df

    def _direct_to_anchor(self, a: Anchor, gray: NDArray[np.uint8], pred: FloatArray) -> PlanarMotion | None:
        """The anchor -> current motion by direct alignment of the anchor's floor band (:func:`align_floor`),
        started at the chain's ``pred`` (3, 3) and the current pitch; None unless the fit is a measurement."""
        dp = self.config.direct
        n = max(dp.levels)
        if self._anchor_pyramid is None or self._anchor_pyramid[0] != a.index:
            self._anchor_pyramid = (a.index, image_pyramid(self._undistorter.image(a.gray), n))
        cur = image_pyramid(self._undistorter.image(gray), n)
        df = align_floor(
            self._anchor_pyramid[1],
            cur,
            self.mask,
            self._undistorter.camera,
            self.base_T_cam,
            a.pitch,
            pred,
            self._pitch,
            self._direct_params,
            a.lift,
            self._lift,
        )
        if dp.forward_backward:
            df, miss = forward_backward(
                df,
                self._anchor_pyramid[1],
                cur,
                self.mask,
                self._undistorter.camera,
                self.base_T_cam,
                a.pitch,
                pred,
                dp,
            )
            df = self._pitch_calibration.check(df, miss)
        if not df.ok:
            return None
        return PlanarMotion(
            df.ref_T_curr, df.covariance[:3, :3], np.zeros(0, dtype=bool), df.residual, df.pitch, df.lift
        )

    def _disagreement_px(self, D: FloatArray, fit: FloorFit, prev_uv: FloatArray, curr_uv: FloatArray) -> float:
        """Median image residual (px) of the fit's floor inliers under the smoothed increment ``D`` (3, 3)."""
        if fit.motion is None:
            return 0.0
        inl = fit.motion.inliers
        err = floor_reprojection_errors(
            self.camera,
            self.base_T_cam,
            D,
            prev_uv[inl],
            curr_uv[inl],
            self._pitch,
            fit.motion.pitch,
            self._lift,
            fit.motion.lift,
        )
        return float(np.nanmedian(err)) if np.isfinite(err).any() else 0.0

    def _invalid_reason(
        self,
        fit: FloorFit | None,
        prev_uv: FloatArray,
        curr_uv: FloatArray,
        flow_px: float,
        disagreement_px: float,
    ) -> str:
        """Why this frame's increment is not a measurement ("" when it is one)."""
        cfg = self.config
        if self.band.rows == 0:
            return "no floor in view: the floor band is empty for this camera and mounting"
        if fit is None or fit.motion is None:
            why = fit.reason if fit is not None else "no floor fit"
            flow = f"; floor features moved {flow_px:.1f} px (median)" if len(prev_uv) and flow_px > 0 else ""
            return f"floor tracking failed ({why}){flow}: the increment is the motion prior's prediction"
        if abs(fit.motion.pitch) > cfg.pitch_max:
            return (
                f"the floor fit needs the camera pitched {np.degrees(fit.motion.pitch):+.2f} deg off the mounting "
                f"(limit {np.degrees(cfg.pitch_max):.2f} deg): the floor model does not fit these tracks (wrong "
                "intrinsics or mounting, reflections, another plane)"
            )
        if abs(fit.motion.lift) > cfg.lift_max:
            return (
                f"the floor fit needs the camera {1e3 * fit.motion.lift:+.0f} mm off the mounting height (limit "
                f"{1e3 * cfg.lift_max:.0f} mm): the floor model does not fit these tracks"
            )
        inl = fit.motion.inliers
        moved = float(np.median(np.hypot(*(curr_uv[inl] - prev_uv[inl]).T))) if inl.any() else 0.0
        if self.floor_params.ransac_threshold < moved < cfg.min_parallax_px:
            return (
                f"too little floor parallax: the floor inliers moved {moved:.2f} px (median), need "
                f"{cfg.min_parallax_px:g} px to tell the floor from other planes"
            )
        if disagreement_px > cfg.consistency_px and flow_px > cfg.consistency_px:
            return (
                f"the smoothed motion disagrees with the floor fit (inliers off by {disagreement_px:.1f} px, "
                f"features moved {flow_px:.1f} px): the motion prior overrode the measurement"
            )
        return ""

    def _rescues(self, af: AnchorFit, m: PlanarMotion, pred: FloatArray, flow_px: float) -> bool:
        """Whether the anchor fit ``m`` may vouch for a frame the frame-to-frame chain refused (``pred`` (3, 3): the
        chain's anchor_T_curr, a prediction): a strict inlier distance (``anchor.rescue_max_threshold``), floor
        parallax over the anchor's baseline (``anchor.rescue_min_parallax_px``, median of the inliers) and a pose
        near the prediction (``anchor.rescue_gate``, m and rad). Above the strict inlier distance the frame's floor
        features must have moved less than ``noise_max_flow_px`` (median, px), as for the frame-to-frame noise
        distances: on the real RealSense floor at 10-46 px per frame wider distances admitted wrong motions."""
        ap = self.config.anchor
        if af.anchor_uv is None or af.curr_uv is None or not af.threshold <= ap.rescue_max_threshold:
            return False
        if af.threshold > self.floor_params.ransac_threshold and flow_px > self.config.noise_max_flow_px:
            return False
        inl = m.inliers
        moved = float(np.median(np.hypot(*(af.curr_uv[inl] - af.anchor_uv[inl]).T))) if inl.any() else 0.0
        d = np.subtract(se2_params(m.prev_T_curr), se2_params(pred))
        d[2] = np.arctan2(np.sin(d[2]), np.cos(d[2]))
        near = float(np.hypot(d[0], d[1])) <= ap.rescue_gate and abs(float(d[2])) <= ap.rescue_gate
        return moved >= ap.rescue_min_parallax_px and near

    def _measure_anchor_pitch(self, a: Anchor, af: AnchorFit, m: PlanarMotion) -> None:
        """Add this anchored fit's estimate of the anchor's pitch offset to the span's information-weighted sum.

        ``d_i = p_anchor,i - p_anchor`` with ``p_anchor,i`` from :func:`refine_previous_pitch` (the anchor's pitch
        free under a weak prior of 10 anchor_pitch_sigma, the fit's inliers, its pixel sigma), weight
        ``w_i = 1 / sigma_i^2``.
        """
        if af.anchor_uv is None or af.curr_uv is None or not m.inliers.any():
            return
        fp = self.floor_params
        sigma_px = fp.pixel_sigma * af.threshold / fp.ransac_threshold
        est = refine_previous_pitch(
            self.camera,
            self.base_T_cam,
            af.anchor_uv[m.inliers],
            af.curr_uv[m.inliers],
            m.prev_T_curr,
            a.pitch,
            m.pitch,
            sigma_px,
            10.0 * self.config.anchor_pitch_sigma,  # weak: conditioning only (the prior enters once, at renewal)
            a.lift,
            m.lift,
        )
        if est is None or not est[1] > 0.0:
            return
        if self._pitch_filter is not None:
            self._pitch_filter.add(est[0] - a.pitch, est[1])
        w = 1.0 / est[1] ** 2
        # sum w_i d_i and sum w_i (the prior is added once, at the next anchor)
        self._anchor_offset_sum += w * (est[0] - a.pitch)
        self._anchor_offset_info += w

    def _anchored(
        self, frame: Frame, planar: FloatArray, reason: str, flow_px: float
    ) -> tuple[FloatArray, str, dict[str, float]]:
        """The planar pose (4, 4) measured against the anchor frame, the frame's invalid reason, diagnostics.

        With an anchor, the anchor's corners are fitted into this frame (:func:`fit_to_anchor`); a fit that
        agrees with the frame-to-frame chain (``anchor.agree_xy`` / ``agree_yaw``) replaces the chained pose
        and the pitch; one that disagrees leaves the frame unvouched and drops the anchor. Frames the chain
        refused are not fitted (the anchor never vouches for a frame on its own: on a hand-held camera with
        0.1 px of floor parallax per frame it would invent motion); the next vouched frame is measured against
        the anchor again, so a refused stretch does not enter the relative poses (``INFO_ANCHORED``). A new
        anchor is taken on a vouched frame when there is none, the camera moved ``anchor.max_travel`` from it
        or too few of its corners were fitted; its pitch leaves out the running mean of the anchored pitch.
        """
        ap = self.config.anchor
        info: dict[str, float] = {INFO_ANCHORED: 0.0}
        if not ap.enabled or self.band.rows == 0:
            return planar, reason, info
        a = self._anchor
        had_anchor = a is not None
        renew = a is None
        pred = np.eye(3) if a is None else se2_from_se3(np.linalg.inv(a.odom_T_planar) @ planar)  # anchor_T_curr
        if a is not None and float(np.hypot(pred[0, 2], pred[1, 2])) >= ap.max_travel:
            # the anchor is already a whole anchor span back (fast motion per frame): nothing to gain, take a new one
            a, renew = None, True
        refused = bool(reason)
        if a is not None and (not refused or (ap.rescue and self.band.rows > 0)):
            af = fit_to_anchor(
                a,
                frame.gray,
                self.mask,
                self.camera,
                self.base_T_cam,
                pred,
                self._pitch,
                self.floor_params,
                ap,
                self.config.klt_window,
                self.config.klt_levels,
                self._rng,
                predicted_lift=self._lift,
            )
            m = af.fit.motion
            info["anchor_tracked"] = float(af.tracked)
            if m is not None and refused and not self._rescues(af, m, pred, flow_px):
                m = None
            if m is None and not refused and self.config.direct.enabled and self.config.direct.anchor:
                m = self._direct_to_anchor(a, frame.gray, pred)
                info["anchor_direct"] = float(m is not None)
            if m is None:
                renew = True
            else:
                d = np.subtract(se2_params(m.prev_T_curr), se2_params(pred))
                d[2] = np.arctan2(np.sin(d[2]), np.cos(d[2]))
                info["anchor_dx_mm"] = 1e3 * float(d[0])
                info["anchor_inliers"] = float(m.inliers.sum())
                if not refused and (np.hypot(d[0], d[1]) > ap.agree_xy or abs(d[2]) > ap.agree_yaw):
                    self._anchor = None
                    off = 1e3 * float(np.hypot(d[0], d[1]))
                    why = f"the anchor fit disagrees with the frame-to-frame chain by {off:.0f} mm / "
                    return planar, reason or why + f"{np.degrees(d[2]):+.2f} deg", info
                planar = a.odom_T_planar @ se3_from_se2(m.prev_T_curr)
                self._pitch = m.pitch
                self._pitch_drift = 0.0  # measured against the anchor: its error is the anchor's
                if self._pitch_filter is not None:
                    # running mean over the elapsed time, then over nod_memory: k = dt / min(elapsed, T)
                    if self._nod_stamp is None:
                        self._nod_mean = m.pitch
                    else:
                        dt_a = max(frame.stamp - self._nod_stamp, 0.0)
                        self._nod_elapsed += dt_a
                        if self._nod_elapsed > 0.0:
                            k_n = min(1.0, dt_a / min(self._nod_elapsed, self.config.anchor_pitch_nod_memory))
                            self._nod_mean += k_n * (m.pitch - self._nod_mean)
                    self._nod_stamp = frame.stamp
                if self.config.anchor_pitch_measured and not refused:
                    self._measure_anchor_pitch(a, af, m)
                self._lift = m.lift
                # mean <- mean + (dt / tau) (p - mean): the seat's nod (and bob) is zero-mean on the mounting
                k = min(1.0, (frame.stamp - self._prev_anchored_stamp) / ap.pitch_memory)
                self._pitch_mean += k * (m.pitch - self._pitch_mean)
                self._lift_mean += k * (m.lift - self._lift_mean)
                self._prev_anchored_stamp = frame.stamp
                reason = ""
                info[INFO_ANCHORED] = 1.0
                info["anchor_rescued"] = float(refused)
                moved = float(np.hypot(m.prev_T_curr[0, 2], m.prev_T_curr[1, 2]))
                # (a direct fit has no corners: the anchor is kept until the travel renews it)
                by_direct = bool(info.get("anchor_direct", 0.0))
                renew = moved >= ap.max_travel or (not by_direct and int(m.inliers.sum()) < ap.min_tracked)
        if renew and not reason:
            pitch_0, lift_0 = self._pitch, self._lift  # this frame's pitch and lift before the renewal's correction
            pf = self._pitch_filter
            if pf is not None:
                if had_anchor:
                    nod_sigma = self.config.anchor_pitch_nod_sigma
                    T = self.config.anchor_pitch_nod_memory
                    if nod_sigma is not None and self._nod_elapsed > 0.0:
                        # z_0 = -mean(p) ; R_0 = nod_sigma^2 max(1, T / elapsed)
                        up = pf.renew(-self._nod_mean, nod_sigma**2 * max(1.0, T / self._nod_elapsed))
                    else:
                        up = pf.renew()
                    info["pitch_correction_mrad"] = 1e3 * up.correction
                    info["pitch_span_offset_mrad"] = 1e3 * up.offset
                    info["pitch_span_sigma_mrad"] = 1e3 * up.offset_sigma
                    info["pitch_span_accepted"] = float(up.accepted)
                    info["pitch_span_fits"] = float(up.fits)
                    info["pitch_span_independent_sigma_mrad"] = 1e3 * up.independent_sigma
                    self._pitch += up.correction
                    self._nod_mean += up.correction  # the past pitches read the correction higher too
                else:
                    pf.discard_span()  # (its anchor was dropped)
                # the frames since the last anchored one moved the pitch without a measurement (the decay)
                pf.inflate(self._pitch_drift)
                self._pitch_drift = 0.0
                self._pitch_mean = 0.0
                self._lift -= self._lift_mean
                self._lift_mean = 0.0
            elif had_anchor and self.config.anchor_pitch_measured:
                # offset posterior mean with the prior N(0, sigma_a^2): d = sum w_i d_i / (sum w_i + 1 / sigma_a^2)
                d = self._anchor_offset_sum / (self._anchor_offset_info + self.config.anchor_pitch_sigma**-2)
                info["pitch_correction_mrad"] = 1e3 * d
                self._pitch += d
                self._pitch_mean = 0.0
                self._lift -= self._lift_mean
                self._lift_mean = 0.0
            elif had_anchor:
                # the new anchor's pitch leaves out the old anchor span's mean: within an anchor the relative pitch
                # is measured, its absolute value (which sets the floor's scale) only through this prior
                info["pitch_correction_mrad"] = -1e3 * self._pitch_mean
                self._pitch -= self._pitch_mean
                self._pitch_mean = 0.0
                self._lift -= self._lift_mean
                self._lift_mean = 0.0
            self._anchor_offset_sum = 0.0
            self._anchor_offset_info = 0.0
            if self.config.anchor_pitch_repose and (self._pitch != pitch_0 or self._lift != lift_0):
                # base_T_reposed = N(p_0, l_0)^-1 N(p_1, l_1): this frame's base before -> after the correction,
                # the same constant correction for every earlier frame's pose (their offset is the anchor's)
                self._repose = _inverse_pitch_transform(pitch_0, lift_0) @ _pitch_transform(self._pitch, self._lift)
            self._anchor = make_anchor(
                frame.index,
                frame.gray,
                self.mask,
                planar,
                self._pitch,
                ap,
                self.config.klt_quality,
                self.config.klt_min_distance,
                self._lift,
            )
            if self._anchor is None and self.config.direct.enabled and self.config.direct.anchor:
                # too few corners for the anchor's feature fit: the direct alignment needs none
                self._anchor = Anchor(frame.index, frame.gray, np.zeros((0, 2)), planar.copy(), self._pitch, self._lift)
        return planar, reason, info

    def update(self, frame: Frame) -> MotionEstimate:
        """Track floor features into this frame and smooth the motion since the previous frame.

        The first frame, and a frame more than ``max_frame_gap`` after the previous one (or
        before it), (re)start the source: identity motion with ``prev_index`` = this frame.

        Raises
        ------
        OdometryError
            With ``on_failure="raise"``, when floor tracking fails on this frame; or when
            GTSAM fails (the source then restarts on the next frame).
        """
        cfg = self.config
        frame = self._deblocked(frame)
        if self._prev_index is None or not (0 < frame.stamp - self._prev_stamp <= cfg.max_frame_gap):
            return self._restart(frame)
        dt = frame.stamp - self._prev_stamp
        predicted = self.back.predict(dt)
        prev_uv, curr_uv = self._matches(frame, predicted[0])
        ids, score, weights = self._track_weights(len(prev_uv))
        flow_px = float(np.median(np.hypot(*(curr_uv - prev_uv).T))) if len(prev_uv) else 0.0
        fit, reseed = self._measure(frame.stamp, flow_px, predicted if cfg.gate else None, prev_uv, curr_uv, weights)
        direct: DirectFit | None = None
        if fit.motion is None and self.band.rows > 0 and cfg.gate:
            dfit, direct = self._direct(frame.gray, frame.stamp, predicted)
            if dfit is not None:
                fit = dfit
        self._prev_gray = frame.gray
        meas = fit.motion
        by_direct = meas is not None and direct is not None
        if ids is not None and score is not None:
            self._update_track_scores(ids, score, None if meas is None or by_direct else meas.inliers)
        wheel = self._wheel_increment(self._prev_stamp, frame.stamp)
        if reseed:
            self.back.reset()
        try:
            D, cov3 = self.back.add(
                frame.stamp, dt, None if meas is None else (meas.prev_T_curr, meas.covariance), wheel
            )
        except RuntimeError as exc:  # GTSAM's IndeterminantLinearSystemException and kin
            self._prev_index = None
            raise OdometryError(self.name, frame.index, f"smoother failed ({exc}); restarting") from exc
        prev_index = self._prev_index
        self._prev_index = frame.index
        self._prev_stamp = frame.stamp
        if meas is not None:
            self._measured += 1
            self._last_measured_stamp = frame.stamp
        disagreement = 0.0 if meas is None or by_direct else self._disagreement_px(D, fit, prev_uv, curr_uv)
        # the pitch estimate decays to the mounting's: p <- p_meas exp(-dt / tau) (or the old p without a fit)
        pitch_prev, lift_prev = self._pitch, self._lift
        pitch_undecayed = self._pitch if meas is None else meas.pitch
        self._pitch = pitch_undecayed * float(np.exp(-dt / cfg.pitch_memory))
        # the decay moves the pitch without a measurement (anchor_pitch_filter's drift, cleared when anchored)
        self._pitch_drift += pitch_undecayed - self._pitch
        # the lift likewise: l <- l_meas exp(-dt / tau) (0 without estimate_lift)
        self._lift = (self._lift if meas is None else meas.lift) * float(np.exp(-dt / cfg.pitch_memory))
        # the base pose carries the camera's pitch, as a 6-DOF ground truth does (odom_T_cam = odom_T_base base_T_cam):
        # prev_T_curr = N(p_prev, l_prev)^-1 D N(p_curr, l_curr) with N(p, l) = [R_y(p) | (0, 0, l)] ;
        # odom_T_curr = odom_T_prev prev_T_curr
        prev_planar = self._odom_T_planar
        planar = prev_planar @ se3_from_se2(D)
        reason = self._invalid_reason(fit, prev_uv, curr_uv, flow_px, disagreement)
        self._repose = None
        planar, reason, anchor_info = self._anchored(frame, planar, reason, flow_px)
        self._odom_T_planar = planar
        prev_T_curr = (
            _inverse_pitch_transform(pitch_prev, lift_prev)
            @ np.linalg.inv(prev_planar)
            @ planar
            @ _pitch_transform(self._pitch, self._lift)
        )
        if self._repose is not None:
            # relative to the previous frame's re-posed pose: (odom_T_prev C)^-1 odom_T_curr = C^-1 prev_T_curr
            prev_T_curr = np.linalg.inv(self._repose) @ prev_T_curr
        self._odom_T_base = self._odom_T_planar @ _pitch_transform(self._pitch, self._lift)
        info = {
            "floor_matches": float(len(prev_uv)),
            "floor_points": float(fit.floor_points),
            "floor_inliers": 0.0 if meas is None else float(meas.inliers.sum()),
            "floor_flow_px": flow_px,
            "smoothed_residual_px": disagreement,
            "gated_out": float(fit.gated_out),
            "reseeded": float(reseed),
            "wheel": float(wheel is not None),
            "pitch_deg": float(np.degrees(self._pitch)),
            "lift_mm": 1e3 * self._lift,
            "inlier_distance_px": self._inlier_px,
            "direct": float(by_direct),
            **anchor_info,
        }
        if self._pitch_filter is not None:
            # the absolute pitch's sigma: the filter's, and the unmeasured drift since the last anchored frame
            info["pitch_abs_sigma_mrad"] = 1e3 * float(np.hypot(self._pitch_filter.sigma, self._pitch_drift))
        # a direct fit's pitch sigma is its own, at least direct.min_sigma_pitch (the feature fit's is taken as
        # 1 mrad); a frame anchored by a direct anchor fit carries direct.min_sigma_pitch too
        sigma_pitch = 1e-3
        if by_direct and direct is not None and not anchor_info.get(INFO_ANCHORED, 0.0):
            sigma_pitch = max(1e-3, float(np.sqrt(direct.covariance[3, 3])), cfg.direct.min_sigma_pitch)
        if anchor_info.get(INFO_ANCHORED, 0.0) and anchor_info.get("anchor_direct", 0.0):
            sigma_pitch = max(sigma_pitch, self._pitch_calibration.sigma(), cfg.direct.min_sigma_pitch)
        if meas is None and reason and cfg.on_failure == "raise":  # (a frame rescued by the anchor is measured)
            raise OdometryError(self.name, frame.index, reason)
        return MotionEstimate(
            odom_T_base=self._odom_T_base.copy(),
            prev_T_curr=prev_T_curr,
            # a refused frame's pitch is a prediction: its variance says so (pitch_max, the largest nod believed)
            covariance=planar_covariance_ros(cov3, sigma_rp=cfg.pitch_max if reason else sigma_pitch),
            source=self.name,
            metric=True,
            valid=not reason,
            info=info,
            prev_index=prev_index,
            reason=reason,
            base_T_reposed=None if self._repose is None else self._repose.copy(),
        )


__all__ = ["MotionPriorParams", "PlanarSmoother", "VisualOdometry", "VisualOdometryConfig"]
