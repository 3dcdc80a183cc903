"""A fallback chain of motion sources that keeps one consistent odom frame."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from numpy.typing import NDArray

from monohazard.errors import ConfigError
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert
from monohazard.odometry.base import MotionEstimate, OdometrySource, repose
from monohazard.odometry.config import OdometryConfig
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.external import ExternalPoses, ExternalPosesConfig
from monohazard.odometry.image_transform import ImageTransform, ImageTransformConfig
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class PlausibilityLimits:
    """How far the robot can move between two frames; larger steps are rejected as jumps.

    A step from frame ``ref`` to the current frame is plausible when its translation is at
    most ``max_speed * dt + slack_translation`` and its rotation angle at most
    ``max_turn_rate * dt + slack_rotation`` (``dt`` = stamp difference, at least
    ``min_dt``). Defaults fit a powered wheelchair (top speed ~ 2 m/s, on-the-spot turns);
    ``max_speed`` and ``max_turn_rate`` are the config's ``odometry.max_speed`` (m/s) and
    ``odometry.max_turn_rate_deg`` (deg/s). A vehicle that is really faster (a car: 10 m/s)
    trips the limit on every step: after ``max_consecutive_jumps`` steps in a row over the
    speed limit the chain raises :class:`SpeedLimitError` naming ``odometry.max_speed``
    instead of holding the pose for the rest of the run.
    """

    max_speed: float = 3.0
    max_turn_rate: float = 3.5
    slack_translation: float = 0.05
    slack_rotation: float = 0.05
    min_dt: float = 1.0 / 60.0
    max_consecutive_jumps: int = 10

    def violation(self, ref_T_curr: NDArray[np.float64], dt: float) -> str | None:
        """Why the step is implausible (None when it is plausible)."""
        if not np.all(np.isfinite(ref_T_curr)):
            return "non-finite motion"
        dt = max(float(dt), self.min_dt) if np.isfinite(dt) else self.min_dt
        dist = float(np.linalg.norm(ref_T_curr[:3, 3]))
        if dist > self.max_speed * dt + self.slack_translation:
            return (
                f"pose jump of {dist:.2f} m in {dt:.3f} s ({dist / dt:.1f} m/s; odometry.max_speed is "
                f"{self.max_speed:g} m/s)"
            )
        cos_angle = (float(np.trace(ref_T_curr[:3, :3])) - 1.0) / 2.0
        angle = float(np.arccos(np.clip(cos_angle, -1.0, 1.0)))
        if angle > self.max_turn_rate * dt + self.slack_rotation:
            limit = np.degrees(self.max_turn_rate)
            return (
                f"rotation jump of {np.degrees(angle):.1f} deg in {dt:.3f} s (odometry.max_turn_rate_deg is "
                f"{limit:.0f} deg/s)"
            )
        return None

    def speed(self, ref_T_curr: NDArray[np.float64], dt: float) -> float:
        """Translation speed (m/s) of a step, with ``dt`` floored at ``min_dt`` as in :meth:`violation`."""
        dt = max(float(dt), self.min_dt) if np.isfinite(dt) else self.min_dt
        return float(np.linalg.norm(ref_T_curr[:3, 3])) / dt


class SpeedLimitError(ConfigError):
    """Every recent step of a source was faster than ``odometry.max_speed``: the limit does not fit the vehicle."""

    def __init__(self, source_name: str, steps: int, speeds: list[float], limit: float) -> None:
        self.source_name = source_name
        self.speeds = speeds
        median = float(np.median(speeds))
        suggest = min(float(np.ceil(1.5 * max(speeds))), 50.0)
        super().__init__(
            "odometry.max_speed",
            f"{steps} consecutive steps of odometry source {source_name!r} were faster than the limit of "
            f"{limit:g} m/s (median {median:.1f} m/s): the vehicle moves faster than the configured limit; "
            f"raise odometry.max_speed in the config (e.g. to {suggest:g}; at most 50)",
        )


@dataclass
class OdometryStatus:
    """What the chain did on one frame (recorded per frame in ``run.json``).

    Attributes
    ----------
    index : int
        Frame index.
    source : str or None
        Source whose estimate placed the frame; None when no source vouched for it (pose held).
    valid : bool
        True when that estimate is a real measurement (not a prediction or a held pose).
    failures : list of str
        One ``"<source>: <reason>"`` per source that failed or was rejected on this frame.
    """

    index: int
    source: str | None = None
    valid: bool = False
    failures: list[str] = field(default_factory=list)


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

    An estimate that re-poses its source's history (``MotionEstimate.base_T_reposed``, the visual
    odometry's ``anchor_pitch_repose``) re-poses every kept pose first, ``odom_T_k <- odom_T_k C``,
    and is passed on with the correction for the pipeline's pose-holding stages.

    Plausibility (docs/SAFETY.md): a metric step that is non-finite or larger than
    ``limits`` allow for the elapsed time (a relocalisation jump, a corrupt pose) is
    rejected like a failure; the source's next estimate is relative to the rejected frame,
    so a one-off jump is removed from the odom frame instead of being integrated. An
    estimate the source itself marks ``valid=False`` (a prediction after lost tracking) is
    used only when no other source has a valid one, and counts as a failure either way.
    Every failure is counted in :attr:`failures` and logged at WARNING with the frame and
    the source when a source starts failing, then every ``log_every``-th consecutive failure
    (an outage does not flood the log); its recovery is logged at INFO with the outage length.

    Parameters
    ----------
    sources : list of OdometrySource
        In fallback order.
    keep_warm : bool
        Also run the sources after the one used on each frame (at their cost) so a fallback
        source (e.g. visual odometry) keeps tracking and can take over immediately.
    history : int
        Frames whose pose is kept for re-anchoring.
    limits : PlausibilityLimits, optional
    """

    log_every = 100

    def __init__(
        self,
        sources: list[OdometrySource],
        keep_warm: bool = False,
        history: int = 1000,
        limits: PlausibilityLimits | None = None,
    ) -> None:
        if not sources:
            raise ValueError("OdometryChain: expected at least one source")
        self.sources = sources
        self.keep_warm = keep_warm
        self.history_size = history
        self.limits = limits or PlausibilityLimits()
        self.failures: dict[str, int] = {s.name: 0 for s in sources}
        self.rejected_jumps: dict[str, int] = {s.name: 0 for s in sources}
        self._failing: dict[str, int] = {}  # source -> consecutive failed frames (for the log)
        self.status = OdometryStatus(index=-1)
        self.reset()

    def reset(self) -> None:
        self.odom_T_base: NDArray[np.float64] = np.eye(4)
        self._started = False
        self._history: dict[int, tuple[NDArray[np.float64], float]] = {}  # index -> (odom_T_base, stamp)
        self._last_ok: dict[int, int] = {}  # id(source) -> last frame index it returned an estimate for
        self._last_frame = -1
        self._last_step: tuple[NDArray[np.float64], float] | None = None  # (prev_T_curr, dt) of the last valid step
        self._speeding: dict[str, list[float]] = {}  # source -> speeds of its consecutive over-limit steps
        for s in self.sources:
            s.reset()

    def _remember(self, index: int, stamp: float) -> None:
        self._history[index] = (self.odom_T_base.copy(), stamp)
        while len(self._history) > self.history_size:
            del self._history[next(iter(self._history))]

    def _reference(self, src: OdometrySource, est: MotionEstimate, index: int) -> int | None:
        ref = est.prev_index if est.prev_index >= 0 else self._last_ok.get(id(src))
        self._last_ok[id(src)] = index
        return ref

    def _repose(self, base_T_reposed: NDArray[np.float64]) -> None:
        """Re-pose the kept poses by a source's history correction (``MotionEstimate.base_T_reposed``):
        ``odom_T_k <- odom_T_k @ base_T_reposed``."""
        self._history = {k: (repose(P, base_T_reposed), t) for k, (P, t) in self._history.items()}
        self.odom_T_base = repose(self.odom_T_base, base_T_reposed)

    def _fail(self, status: OdometryStatus, name: str, index: int, reason: str) -> None:
        n = self.failures.get(name, 0) + 1
        self.failures[name] = n
        status.failures.append(f"{name}: {reason}")
        run = self._failing.get(name, 0) + 1
        self._failing[name] = run
        if run == 1 or run % self.log_every == 0:
            what = "failed" if run == 1 else f"still failing ({run} frames in a row)"
            log.warning("frame %d: odometry source %r %s (%d failures so far): %s", index, name, what, n, reason)

    def _recovered(self, name: str, index: int) -> None:
        run = self._failing.pop(name, 0)
        if run:
            log.info("frame %d: odometry source %r back after %d failed frame(s)", index, name, run)

    def _place(
        self, src: OdometrySource, est: MotionEstimate, frame: Frame, ref: int | None
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None] | str:
        """(odom_T_curr, prev_T_curr, image_T_previmage) for an estimate, or why it cannot be used."""
        if not self._started:
            return np.eye(4), np.eye(4), est.image_T_previmage
        if ref is None or ref == frame.index:
            return "(re)started on this frame, no motion yet"
        if ref not in self._history:
            return f"motion relative to frame {ref}, which is no longer in the history"
        image_T_previmage = est.image_T_previmage if ref == self._last_frame else None
        if not est.metric:
            # no metric motion (a placeholder identity): hold the pose. Placing the placeholder on an
            # older reference would rewind the motion other sources integrated since then.
            return self.odom_T_base.copy(), np.eye(4), image_T_previmage
        odom_T_ref, ref_stamp = self._history[ref]
        dt = frame.stamp - ref_stamp
        why = self.limits.violation(est.prev_T_curr, dt)
        if why is not None:
            self.rejected_jumps[src.name] = self.rejected_jumps.get(src.name, 0) + 1
            if why.startswith("pose jump"):
                fast = self._speeding.setdefault(src.name, [])
                fast.append(self.limits.speed(est.prev_T_curr, dt))
                if len(fast) >= self.limits.max_consecutive_jumps:
                    del self._speeding[src.name]  # a caller that goes on (the ROS node) starts counting again
                    raise SpeedLimitError(src.name, len(fast), fast, self.limits.max_speed)
            else:
                self._speeding.pop(src.name, None)
            return f"implausible motion since frame {ref}: {why}"
        self._speeding.pop(src.name, None)
        # odom_T_curr = odom_T_ref @ ref_T_curr ;  prev_T_curr = odom_T_prev^-1 @ odom_T_curr
        odom_T_curr = odom_T_ref @ est.prev_T_curr
        return odom_T_curr, invert(self.odom_T_base) @ odom_T_curr, image_T_previmage

    def update(self, frame: Frame) -> MotionEstimate | None:
        status = OdometryStatus(index=frame.index)
        result: MotionEstimate | None = None
        fallback: tuple[MotionEstimate, NDArray[np.float64], NDArray[np.float64]] | None = None
        rejected_jump = False
        for src in self.sources:
            if result is not None and not self.keep_warm:
                break
            try:
                est = src.update(frame)
            except OdometryError as exc:
                if result is None:
                    self._fail(status, src.name, frame.index, str(exc))
                continue
            ref = self._reference(src, est, frame.index)
            if result is not None:
                continue  # kept warm only
            if est.base_T_reposed is not None and self._started:
                # the source re-posed its history: odom_T_k <- odom_T_k C for every kept frame k (and the last
                # pose), so this estimate's prev_T_curr (relative to the re-posed previous frame) places exactly
                self._repose(est.base_T_reposed)
            placed = self._place(src, est, frame, ref)
            if isinstance(placed, str) and placed.startswith("implausible"):
                rejected_jump = True
            if isinstance(placed, str):
                if ref is None or ref == frame.index:
                    status.failures.append(f"{src.name}: {placed}")  # a (re)start is not a failure
                else:
                    self._fail(status, src.name, frame.index, placed)
                continue
            odom_T_curr, prev_T_curr, image_T_previmage = placed
            candidate = MotionEstimate(
                odom_T_base=odom_T_curr.copy(),
                prev_T_curr=prev_T_curr,
                covariance=est.covariance,
                source=est.source,
                metric=est.metric,
                image_T_previmage=image_T_previmage,
                valid=est.valid,
                info=est.info,
                prev_index=self._last_frame,
                reason=est.reason,
                base_T_reposed=est.base_T_reposed,
            )
            if not est.valid:
                why = est.reason or "prediction only, tracking lost"
                self._fail(status, src.name, frame.index, f"estimate marked invalid ({why})")
                if fallback is None:
                    fallback = (candidate, odom_T_curr, prev_T_curr)
                continue
            self._started = True
            self.odom_T_base = odom_T_curr
            result = candidate
            self._recovered(src.name, frame.index)
        if result is None and fallback is not None:
            result, self.odom_T_base, _ = fallback
            self._started = True
        if result is None and rejected_jump and self._last_step is not None and self._last_frame in self._history:
            # The jump frame gets no estimate (no evidence is placed on it), but the robot kept moving: keep the
            # odom pose on the constant-velocity prediction so the next step, relative to this frame, lines up.
            step, step_dt = self._last_step
            dt = frame.stamp - self._history[self._last_frame][1]
            if np.isfinite(dt) and step_dt > 0 and 0 < dt <= 3 * step_dt:
                self.odom_T_base = self.odom_T_base @ step
        elif result is not None and result.valid and result.metric and self._last_frame in self._history:
            self._last_step = (result.prev_T_curr, frame.stamp - self._history[self._last_frame][1])
        if self._started:
            self._remember(frame.index, frame.stamp)
            self._last_frame = frame.index
        if result is not None:
            status.source, status.valid = result.source, result.valid
        self.status = status
        return result


class LazySource:
    """A fallback source built on its first use, so its cost (the VO's GTSAM import and set-up) is only
    paid when the sources before it fail (e.g. the default chain external -> vo on an input with poses)."""

    def __init__(self, name: str, factory: Callable[[], OdometrySource]) -> None:
        self.name = name
        self._factory = factory
        self.source: OdometrySource | None = None

    def update(self, frame: Frame) -> MotionEstimate:
        if self.source is None:
            self.source = self._factory()
        return self.source.update(frame)

    def reset(self) -> None:
        if self.source is not None:
            self.source.reset()


def build_odometry(config: OdometryConfig, camera: PinholeCamera, mounting: Mounting) -> OdometryChain:
    """Instantiate the configured sources (in fallback order); a visual odometry behind another source is
    built lazily unless ``keep_warm`` runs it every frame anyway."""
    sources: list[OdometrySource] = []
    for sc in config.sources:
        if isinstance(sc, VisualOdometryConfig) and sources and not config.keep_warm:
            sources.append(LazySource(VisualOdometry.name, partial(VisualOdometry, sc, camera, mounting)))
            continue
        if isinstance(sc, ExternalPosesConfig):
            sources.append(ExternalPoses(sc, mounting))
        elif isinstance(sc, ImageTransformConfig):
            sources.append(ImageTransform(sc, camera, mounting))
        elif isinstance(sc, VisualOdometryConfig):
            sources.append(VisualOdometry(sc, camera, mounting))
        else:  # pragma: no cover - the discriminated union makes this unreachable
            raise TypeError(f"no motion source for config {type(sc).__name__}")
    limits = PlausibilityLimits(max_speed=config.max_speed, max_turn_rate=float(np.radians(config.max_turn_rate_deg)))
    return OdometryChain(sources, keep_warm=config.keep_warm, limits=limits)
