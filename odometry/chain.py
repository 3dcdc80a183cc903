"""A fallback chain of motion sources that keeps one consistent odom frame."""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert
from monohazard.odometry.base import MotionEstimate, OdometrySource
from monohazard.odometry.config import OdometryConfig
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.external import ExternalPoses, ExternalPosesConfig
from monohazard.odometry.image_transform import ImageTransform, ImageTransformConfig
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

log = logging.getLogger(__name__)


class OdometryChain:
    """Tries the sources in order each frame and integrates the relative motion.

    The chain, not the sources, owns ``odom_T_base``: it keeps the pose it gave every recent
    frame and places each estimate on the pose of the frame the estimate is relative to
    (``MotionEstimate.prev_index``, else the last frame on which that source returned an
    estimate)::

        odom_T_curr = odom_T_ref @ ref_T_curr

    so a source that was skipped or failed on some frames (while another source moved the
    pose) re-anchors instead of double-counting the motion the other source already
    integrated. A non-metric estimate (``metric=False``: the image transform without floor
    matches) holds the pose. A source whose estimate has no usable reference (its first estimate after
    the chain started, or a reference older than ``history`` frames) counts as failed for
    that frame. When every source fails, :meth:`update` returns None and the pose is held
    (the grids do not move, motion cues give no evidence).

    Parameters
    ----------
    sources : list of OdometrySource
        In fallback order.
    keep_warm : bool
        Also run the sources after the one used on each frame (at their cost) so a fallback
        source (e.g. visual odometry) keeps tracking and can take over immediately.
    history : int
        Frames whose pose is kept for re-anchoring.
    """

    def __init__(self, sources: list[OdometrySource], keep_warm: bool = False, history: int = 1000) -> None:
        if not sources:
            raise ValueError("OdometryChain: expected at least one source")
        self.sources = sources
        self.keep_warm = keep_warm
        self.history_size = history
        self.failures: dict[str, int] = {s.name: 0 for s in sources}
        #: frames on which the used source returned an estimate with ``valid=False`` (a prediction), per source
        self.invalid: dict[str, int] = {s.name: 0 for s in sources}
        self.reset()

    def reset(self) -> None:
        self.odom_T_base: NDArray[np.float64] = np.eye(4)
        self._started = False
        self._history: dict[int, NDArray[np.float64]] = {}
        self._last_ok: dict[int, int] = {}  # id(source) -> last frame index it returned an estimate for
        self._last_frame = -1
        for s in self.sources:
            s.reset()

    def _remember(self, index: int) -> None:
        self._history[index] = self.odom_T_base.copy()
        while len(self._history) > self.history_size:
            del self._history[next(iter(self._history))]

    def _reference(self, src: OdometrySource, est: MotionEstimate, index: int) -> int | None:
        ref = est.prev_index if est.prev_index >= 0 else self._last_ok.get(id(src))
        self._last_ok[id(src)] = index
        return ref

    def update(self, frame: Frame) -> MotionEstimate | None:
        errors = []
        result: MotionEstimate | None = None
        for src in self.sources:
            if result is not None and not self.keep_warm:
                break
            try:
                est = src.update(frame)
            except OdometryError as exc:
                if result is None:
                    self.failures[src.name] = self.failures.get(src.name, 0) + 1
                    errors.append(str(exc))
                continue
            ref = self._reference(src, est, frame.index)
            est_image_T_previmage = est.image_T_previmage
            if result is not None:
                continue  # kept warm only
            if not self._started:
                self._started = True
                self.odom_T_base = np.eye(4)
                prev_T_curr = np.eye(4)
            elif ref is None or ref == frame.index:
                errors.append(f"{src.name}: (re)started on this frame, no motion yet")
                continue
            elif ref not in self._history:
                errors.append(f"{src.name}: motion relative to frame {ref}, which is no longer in the history")
                continue
            else:
                if ref != self._last_frame:
                    est_image_T_previmage = None  # relative to an older image: cannot warp frame to frame
                if est.metric:
                    # odom_T_curr = odom_T_ref @ ref_T_curr ;  prev_T_curr = odom_T_prev^-1 @ odom_T_curr
                    odom_T_curr = self._history[ref] @ est.prev_T_curr
                    prev_T_curr = invert(self.odom_T_base) @ odom_T_curr
                    self.odom_T_base = odom_T_curr
                else:
                    # no metric motion (a placeholder identity): hold the pose. Placing the placeholder on an
                    # older reference would rewind the motion other sources integrated since then.
                    prev_T_curr = np.eye(4)
            result = MotionEstimate(
                odom_T_base=self.odom_T_base.copy(),
                prev_T_curr=prev_T_curr,
                covariance=est.covariance,
                source=est.source,
                metric=est.metric,
                image_T_previmage=est_image_T_previmage,
                valid=est.valid,
                info=est.info,
                prev_index=self._last_frame,
                reason=est.reason,
            )
            if not est.valid:
                self.invalid[src.name] = self.invalid.get(src.name, 0) + 1
        if self._started:
            self._remember(frame.index)
            self._last_frame = frame.index
        if result is None:
            log.debug("frame %d: no motion source succeeded: %s", frame.index, "; ".join(errors))
        return result


def build_odometry(config: OdometryConfig, camera: PinholeCamera, mounting: Mounting) -> OdometryChain:
    """Instantiate the configured sources (in fallback order)."""
    sources: list[OdometrySource] = []
    for sc in config.sources:
        if isinstance(sc, ExternalPosesConfig):
            sources.append(ExternalPoses(sc, mounting))
        elif isinstance(sc, ImageTransformConfig):
            sources.append(ImageTransform(sc, camera, mounting))
        elif isinstance(sc, VisualOdometryConfig):
            sources.append(VisualOdometry(sc, camera, mounting))
        else:  # pragma: no cover - the discriminated union makes this unreachable
            raise TypeError(f"no motion source for config {type(sc).__name__}")
    return OdometryChain(sources, keep_warm=config.keep_warm)
