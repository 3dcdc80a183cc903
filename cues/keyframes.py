"""Keyframes chosen by the distance travelled, not by the frame count.

Motion cues compare the current image with earlier ones. Comparing with the frame ``n``
frames back makes the baseline ``speed * n / fps``: a faster camera sees smaller
parallax and finds less. :class:`KeyframeBuffer` instead keeps a keyframe every
``spacing`` metres of camera travel (odometry poses) and hands the current frame the
keyframes whose baselines lie nearest to fixed targets (``targets``, metres), so what a
cue sees depends on the path, not on the frame rate.

Odometry uncertainty
--------------------
Each frame's motion covariance (:class:`~monohazard.odometry.base.MotionEstimate`,
``prev_T_curr`` in the current base) adds its position variance
``var_step = cov_xx + cov_yy + cov_zz`` (m^2) to an accumulator. Increments are
independent, so the variance of the relative position between a keyframe and the current
frame is ``var_rel = acc_now - acc_keyframe``. A keyframe is used only if
``sqrt(var_rel) <= max_relative_std * baseline``: a reference whose relative pose is
uncertain by more than that fraction of its baseline would bias every depth it gives.

Rotation is accounted the same way with the pitch variance ``cov_ry`` (rad^2): a keyframe is used
only if ``sqrt(var_pitch_rel) <= max_relative_pitch_std`` (rad). A relative pitch error ``e`` between
keyframe and current frame makes a floor point ``d`` m ahead look ``e d^2 / b`` lower or higher
(10 mrad at 3 m over 30 cm: 30 cm), and a refused visual-odometry frame, whose pitch is a prediction,
reports a pitch sigma of ~0.03 rad: keyframes from before it are not used (the pipeline adds the
covariance of refused frames to the next vouched frame's motion, ``fusion.pipeline``).

Keyframes farther back than ``forget_path`` metres of path are dropped, as are all keyframes
after :meth:`KeyframeBuffer.reset`; keyframes whose baseline exceeds ``max_baseline`` are not
used (by default ``max_baseline = forget_path``: after a gap in the frames the keyframes from
before it still serve the long targets).
"""

from __future__ import annotations

import itertools
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Generic, TypeVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from monohazard.odometry.base import repose

FloatArray = NDArray[np.float64]
T = TypeVar("T")


class KeyframeConfig(BaseModel):
    """When keyframes are taken and which ones a frame is compared with (lengths in m)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    spacing: float = Field(default=0.08, gt=0, le=2.0, description="camera travel between keyframes (m)")
    targets: tuple[float, ...] = Field(
        default=(0.15, 0.3, 0.5), min_length=1, max_length=8, description="wanted baselines (m), increasing"
    )
    min_baseline: float = Field(default=0.08, gt=0, le=5.0, description="shorter baselines are not used (m)")
    # 1.5 (= forget_path: any keyframe the buffer keeps may serve) since session 6, was 0.65: after a 1.2 s gap in
    # the frames (0.84 m of travel) every kept keyframe lay beyond 0.65 m, so the sweep skipped the first two
    # keyframes after it and then ran on 0.09-0.37 m baselines only (fault test gapped_stamps: 75 % of the clean
    # hazard lethal -> 86 %); train S1 + curbs (19 scenes): final maps bit-identical (BENCHMARKS.md "Safety xfails,
    # session 6"), since keyframes 8 cm apart always offer one near each target on an unbroken drive
    max_baseline: float = Field(default=1.5, gt=0, le=10.0, description="longer baselines are not used (m)")
    max_relative_std: float = Field(
        default=0.1, gt=0, le=1.0, description="relative-position std allowed, as a fraction of the baseline"
    )
    max_relative_pitch_std: float = Field(
        default=0.01,
        gt=0,
        le=1.0,
        description="relative-pitch std allowed (rad): a keyframe older than a refused visual-odometry frame (pitch "
        "sigma ~0.03 rad) is not used; ground-truth poses (0.5 mrad per frame) stay well within it",
    )
    forget_path: float = Field(default=1.5, gt=0, le=50.0, description="keyframes this far back along the path go (m)")
    capacity: int = Field(default=32, ge=2, le=512, description="most keyframes kept")

    @field_validator("targets")
    @classmethod
    def _increasing(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(b <= a for a, b in itertools.pairwise(v)) or v[0] <= 0:
            raise ValueError("targets must be positive and strictly increasing")
        return v

    @model_validator(mode="after")
    def _check(self) -> KeyframeConfig:
        if self.max_baseline <= self.min_baseline:
            raise ValueError("max_baseline must exceed min_baseline")
        if not (self.min_baseline <= self.targets[0] and self.targets[-1] <= self.max_baseline):
            raise ValueError("targets must lie within [min_baseline, max_baseline]")
        return self


@dataclass(frozen=True)
class Keyframe(Generic[T]):
    """One stored keyframe.

    Attributes
    ----------
    index : int
        Frame index in the sequence.
    odom_T_base : ndarray, shape (4, 4)
        Base pose in odom when the keyframe was taken.
    odom_p_cam : ndarray, shape (3,)
        Camera centre in odom (m).
    path : float
        Camera path length (m) from the start of the sequence to this keyframe.
    var_acc : float
        Accumulated odometry position variance (m^2) at this keyframe.
    data : T
        What the cue stores with it (e.g. a normalised image).
    var_pitch_acc : float
        Accumulated odometry pitch variance (rad^2) at this keyframe.
    """

    index: int
    odom_T_base: FloatArray
    odom_p_cam: FloatArray
    path: float
    var_acc: float
    data: T
    var_pitch_acc: float = 0.0


@dataclass(frozen=True)
class Reference(Generic[T]):
    """A keyframe chosen for the current frame, with its baseline (m) and relative-position std (m)."""

    keyframe: Keyframe[T]
    baseline: float
    relative_std: float


class KeyframeBuffer(Generic[T]):
    """Keyframes every ``spacing`` m of camera travel; references by baseline.

    Parameters
    ----------
    config : KeyframeConfig
    base_T_cam : ndarray, shape (4, 4)
        Camera mounting (the baseline is measured between camera centres).
    """

    def __init__(self, config: KeyframeConfig, base_T_cam: FloatArray) -> None:
        self.config = config
        self.base_p_cam = np.asarray(base_T_cam, np.float64)[:3, 3].copy()
        self.frames: deque[Keyframe[T]] = deque(maxlen=config.capacity)
        self.path = 0.0
        self.var_acc = 0.0
        self.var_pitch_acc = 0.0
        self.last_step = 0.0
        self._last_p: FloatArray | None = None
        self._last_T: FloatArray | None = None  # the last advanced base pose (repose)

    def reset(self) -> None:
        """Forget every keyframe and the path (new sequence, or odometry restarted)."""
        self.frames.clear()
        self.path = 0.0
        self.var_acc = 0.0
        self.var_pitch_acc = 0.0
        self.last_step = 0.0
        self._last_p = None
        self._last_T = None

    def camera_position(self, odom_T_base: FloatArray) -> FloatArray:
        """Camera centre in odom (3,) for a base pose: ``odom_R_base base_p_cam + odom_t_base``."""
        P = np.asarray(odom_T_base, np.float64)
        return np.asarray(P[:3, :3] @ self.base_p_cam + P[:3, 3], np.float64)

    def advance(self, odom_T_base: FloatArray, step_covariance: FloatArray | None) -> None:
        """Account one frame's motion: path length and position variance.

        Parameters
        ----------
        odom_T_base : ndarray, shape (4, 4)
        step_covariance : ndarray, shape (6, 6), optional
            Covariance of this frame's motion increment (ROS order); None adds nothing.
        """
        p = self.camera_position(odom_T_base)
        if self._last_p is not None:
            self.last_step = float(np.linalg.norm(p - self._last_p))
            self.path += self.last_step
        self._last_p = p
        self._last_T = np.asarray(odom_T_base, np.float64).copy()
        if step_covariance is not None:
            cov = np.asarray(step_covariance, np.float64)
            # var_step = cov_xx + cov_yy + cov_zz (position part of the increment's covariance)
            self.var_acc += float(max(np.trace(cov[:3, :3]), 0.0))
            # var_pitch += cov_ry (ROS order x, y, z, rx, ry, rz)
            self.var_pitch_acc += float(max(cov[4, 4], 0.0))

    def repose(self, base_T_reposed: FloatArray) -> None:
        """Re-pose every stored keyframe (and the last frame's camera centre) by a history correction.

        ``odom_T_k <- odom_T_k @ base_T_reposed`` (4, 4) (``MotionEstimate.base_T_reposed``), the camera centre
        recomputed from it; path, variances and payloads are kept. Relative poses between re-posed keyframes and
        a current pose that already carries the correction then do not jump.
        """
        kept = list(self.frames)
        self.frames.clear()
        for kf in kept:
            P = repose(kf.odom_T_base, base_T_reposed)
            self.frames.append(replace(kf, odom_T_base=P, odom_p_cam=self.camera_position(P)))
        if self._last_T is not None:
            self._last_T = repose(self._last_T, base_T_reposed)
            self._last_p = self.camera_position(self._last_T)

    def due(self, odom_T_base: FloatArray) -> bool:
        """Whether this frame is the one nearest to ``spacing`` of travel from the newest keyframe.

        True when ``d + last_step / 2 >= spacing`` (d: camera distance from the newest
        keyframe, last_step: the latest frame's travel), so keyframes lie ``spacing`` apart to
        within half a frame's travel at any frame rate (a plain ``d >= spacing`` would space
        them up to a whole frame's travel too far: 14 cm instead of 8 at 10 fps and 0.7 m/s).
        """
        if not self.frames:
            return True
        d = float(np.linalg.norm(self.camera_position(odom_T_base) - self.frames[-1].odom_p_cam))
        return d > 1e-6 and d + 0.5 * self.last_step >= self.config.spacing

    def references(self, odom_T_base: FloatArray) -> list[Reference[T]]:
        """Keyframes nearest to each target baseline (each used once), shortest baseline first."""
        cfg = self.config
        p = self.camera_position(odom_T_base)
        cands: list[Reference[T]] = []
        for kf in self.frames:
            b = float(np.linalg.norm(p - kf.odom_p_cam))
            std = float(np.sqrt(max(self.var_acc - kf.var_acc, 0.0)))
            pitch_std = float(np.sqrt(max(self.var_pitch_acc - kf.var_pitch_acc, 0.0)))
            # usable: min_baseline <= b <= max_baseline, sqrt(var_rel) <= max_relative_std * b and
            # sqrt(var_pitch_rel) <= max_relative_pitch_std
            if (
                cfg.min_baseline <= b <= cfg.max_baseline
                and std <= cfg.max_relative_std * b
                and pitch_std <= cfg.max_relative_pitch_std
            ):
                cands.append(Reference(kf, b, std))
        chosen: list[Reference[T]] = []
        used: set[int] = set()
        for target in cfg.targets:
            best = None
            for i, r in enumerate(cands):
                if i in used:
                    continue
                if best is None or abs(r.baseline - target) < abs(cands[best].baseline - target):
                    best = i
            if best is not None:
                used.add(best)
                chosen.append(cands[best])
        return sorted(chosen, key=lambda r: r.baseline)

    def insert(self, index: int, odom_T_base: FloatArray, make_data: Callable[[], T]) -> Keyframe[T]:
        """Store the current frame as a keyframe (``make_data`` builds its payload) and prune old ones."""
        P = np.asarray(odom_T_base, np.float64).copy()
        kf = Keyframe(index, P, self.camera_position(P), self.path, self.var_acc, make_data(), self.var_pitch_acc)
        self.frames.append(kf)
        while self.frames and self.path - self.frames[0].path > self.config.forget_path:
            self.frames.popleft()
        return kf
