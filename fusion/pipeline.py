"""The per-frame pipeline: motion -> move grids -> shared products -> cues -> gated, weighted evidence -> grids.

::

    frame --> odometry chain --> MotionEstimate (odom_T_base, prev_T_curr, covariance, valid, metric)
          --> HazardGrid.move_to(odom_T_base)  (whole-cell shift of the rolling window)
          --> ProductBuilder.build(frame)      (downsized images, KLT tracks: once, for all cues)
          --> every enabled cue instance, producers before consumers:
                observe(FrameContext) -> CueObservation (LLR per cell/class) or None
          --> gate: drop the evidence of a frame whose pose the odometry did not vouch for
              (every cue), and of a frame without metric motion for ``needs_motion`` cues
          --> sum_k w_k,h * llr_k,h  over the cues k that were not gated, per class h
          --> HazardGrid.integrate (smooth, add, decay, clamp)

A cue that raises (anything) is reported with its id and the frame index, logged at WARNING,
counted, reset, and contributes nothing to that frame; the run goes on. See docs/ARCHITECTURE.md,
"Per-frame health", for the policy.

Refused motion: the covariance of the frames whose pose was not vouched for is summed and added to
the covariance of the next vouched frame's motion as the cues see it (``FrameContext.motion``), so a
cue that skipped the refused frames (the multi-baseline sweep's keyframe buffer) learns that its
older references are connected to the current frame only through predictions (not when the source
measured the pose against a vouched frame from before the refused ones: ``odometry.base.INFO_ANCHORED``).

History re-posing: an estimate with ``MotionEstimate.base_T_reposed`` (the visual odometry re-estimated its
absolute pitch) is passed to every cue's ``repose`` before the cues run, so the poses they hold of earlier
frames (the sweep's keyframes and floor plane) take the same correction as the current pose.

In ``grid.mode: image`` the cues' image-space evidence feeds the paper's image-space grid,
warped by the motion's image similarity transform, and its floor projection is written
into the odom grid on frames with a vouched pose.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from monohazard.cues.base import HAZARD_CLASSES, Cue, CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.errors import ProductError
from monohazard.cues.products import FrameProducts, ProductBuilder
from monohazard.cues.registry import CueRegistry, default_registry
from monohazard.errors import ConfigError, InputError
from monohazard.frame import Frame
from monohazard.fusion.timing import StageTimer
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.grids.image_grid import ImageHypothesisGrid
from monohazard.grids.rolling import GridParams, HazardGrid
from monohazard.odometry.base import INFO_ANCHORED, MotionEstimate, repose
from monohazard.odometry.chain import OdometryChain, build_odometry

if TYPE_CHECKING:  # the validated configuration is handed in; fusion sits below monohazard.config
    from monohazard.config import LoadedConfig, Weights

log = logging.getLogger(__name__)

#: Why a frame's evidence was dropped (FrameResult.cues_gated values).
GATE_NO_MOTION = "no_motion"  # no motion source gave an estimate: the pose is held, not known
GATE_ODOMETRY_INVALID = "odometry_invalid"  # the source marked its estimate invalid (a prediction)
GATE_NOT_METRIC = "not_metric"  # the motion has no metric scale: the pose is held
GATE_FIRST_FRAME = "first_frame"  # needs_motion cue, no motion since a previous frame yet
GATE_REPEATED_VIEWPOINT = "repeated_viewpoint"  # the pose has not moved since the last frame that added evidence
POSE_GATES = (GATE_NO_MOTION, GATE_ODOMETRY_INVALID, GATE_NOT_METRIC)


@dataclass
class FrameResult:
    """What one processed frame produced, and how healthy it was.

    Attributes
    ----------
    index, stamp : int, float
        The frame.
    motion : MotionEstimate or None
        The odometry chain's estimate (None: no source succeeded).
    odom_T_base : ndarray, shape (4, 4)
        Pose used for the frame (held at the last vouched pose when ``pose_vouched`` is False).
    cues_run : list of str
        Ids of the cue instances whose evidence went into the grids.
    cues_gated : dict of str to str
        Id -> reason the pipeline dropped that cue's evidence (``GATE_*``); the cue was still called.
    cues_failed : dict of str to str
        Id -> ``"ExceptionType: message"`` of the cue instances that raised or returned malformed
        evidence; they contributed nothing to this frame.
    cues_silent : list of str
        Ids of the cue instances that were called, not gated, and had nothing to say (None).
    odometry_source : str or None
        Name of the motion source that produced ``motion`` (None: no source).
    pose_vouched : bool
        The odometry vouched for the pose: a valid metric estimate, or the frame that defines odom.
    """

    index: int
    stamp: float
    motion: MotionEstimate | None
    odom_T_base: NDArray[np.float64]
    cues_run: list[str]
    cues_gated: dict[str, str] = field(default_factory=dict)
    cues_failed: dict[str, str] = field(default_factory=dict)
    cues_silent: list[str] = field(default_factory=list)
    odometry_source: str | None = None
    pose_vouched: bool = True

    @property
    def healthy(self) -> bool:
        """The pose was vouched for and no cue failed: the frame's evidence, free or hazard, is trustworthy.

        The grids use it to decide which frames may lower a lethal cell (``HazardGrid.integrate(healthy=...)``).
        """
        return self.pose_vouched and not self.cues_failed


@dataclass
class CueInstance:
    """One configured cue: its instance id, the cue object and its fusion weights."""

    id: str
    cue: Cue[Any]
    weight: Weights


#: ``HealthCounts.unhealthy_ranges`` keeps the latest this many stretches (memory stays flat).
MAX_UNHEALTHY_RANGES = 100


@dataclass
class HealthCounts:
    """Run totals of the per-frame health (written to ``run.json`` as ``health``).

    ``unhealthy_ranges`` holds the latest ``MAX_UNHEALTHY_RANGES`` stretches of consecutive
    unhealthy frames ([first, last] frame index); ``unhealthy_stretches`` counts them all.
    """

    frames: int = 0
    unhealthy_frames: int = 0
    pose_not_vouched: int = 0
    unhealthy_stretches: int = 0
    unhealthy_ranges: list[list[int]] = field(default_factory=list)
    cue_failures: dict[str, int] = field(default_factory=dict)
    cue_gated: dict[str, dict[str, int]] = field(default_factory=dict)
    cue_evidence_frames: dict[str, int] = field(default_factory=dict)
    odometry_sources: dict[str, int] = field(default_factory=dict)
    last_failure: dict[str, str] = field(default_factory=dict)

    def add(self, res: FrameResult) -> None:
        self.frames += 1
        src = res.odometry_source or "none"
        self.odometry_sources[src] = self.odometry_sources.get(src, 0) + 1
        if not res.pose_vouched:
            self.pose_not_vouched += 1
        if not res.healthy:
            self.unhealthy_frames += 1
            r = self.unhealthy_ranges
            if r and r[-1][1] == res.index - 1:
                r[-1][1] = res.index
            else:
                r.append([res.index, res.index])
                self.unhealthy_stretches += 1
                if len(r) > MAX_UNHEALTHY_RANGES:
                    del r[0]
        for cid in res.cues_run:
            self.cue_evidence_frames[cid] = self.cue_evidence_frames.get(cid, 0) + 1
        for cid, why in res.cues_gated.items():
            g = self.cue_gated.setdefault(cid, {})
            g[why] = g.get(why, 0) + 1
        for cid, why in res.cues_failed.items():
            self.cue_failures[cid] = self.cue_failures.get(cid, 0) + 1
            self.last_failure[cid] = f"frame {res.index}: {why}"


def order_cues(instances: list[CueInstance], source: str | Path = "<config>") -> list[CueInstance]:
    """Producers before consumers, ties by id: the configuration's order never matters.

    Raises
    ------
    ConfigError
        A consumed product without an enabled producer, two producers of one product, or a cycle.
    """
    producer: dict[type, str] = {}
    for inst in instances:
        for kind in type(inst.cue).produces:
            if kind in producer:
                raise ConfigError(
                    source, f"cues {producer[kind]!r} and {inst.id!r} both produce {kind.__name__}; enable one of them"
                )
            producer[kind] = inst.id
    deps: dict[str, set[str]] = {}
    for inst in instances:
        need = set()
        for kind in type(inst.cue).consumes:
            if kind not in producer:
                raise ConfigError(source, f"cue {inst.id!r} consumes {kind.__name__}, which no enabled cue produces")
            need.add(producer[kind])
        need.discard(inst.id)
        deps[inst.id] = need
    by_id = {inst.id: inst for inst in instances}
    out: list[CueInstance] = []
    done: set[str] = set()
    while len(out) < len(instances):
        ready = sorted(i for i in by_id if i not in done and deps[i] <= done)
        if not ready:
            cycle = ", ".join(sorted(i for i in by_id if i not in done))
            raise ConfigError(source, f"cue products form a cycle between {cycle}")
        for i in ready:
            out.append(by_id[i])
            done.add(i)
    return out


class HazardPipeline:
    """Runs the configured odometry and cues over frames and keeps the hazard grids.

    Parameters
    ----------
    loaded : LoadedConfig
        Validated configuration (see :func:`monohazard.config.load_config`).
    camera : PinholeCamera
    mounting : Mounting
    registry : CueRegistry, optional
        Defaults to the process-wide registry.
    """

    def __init__(
        self, loaded: LoadedConfig, camera: PinholeCamera, mounting: Mounting, registry: CueRegistry | None = None
    ) -> None:
        cfg = loaded.config
        self.config = cfg
        self.camera = camera
        self.mounting = mounting
        reg = registry or default_registry()
        g = cfg.grid
        self.grid = HazardGrid(
            g.resolution,
            g.size,
            GridParams(
                clamp_min=g.clamp_min,
                clamp_max=g.clamp_max,
                prior=g.prior,
                decay=g.decay,
                smoothing_sigma=g.smoothing_sigma,
                motion_blur_threshold=g.motion_blur_threshold,
                lethal_probability=g.lethal_probability,
                free_probability=g.free_probability,
                free_margin_cells=int(np.ceil(g.free_margin / g.resolution - 1e-9)),
            ),
        )
        self.image_grid = (
            ImageHypothesisGrid(camera, g.image_grid_shape, g.clamp_min, g.clamp_max, max(g.decay, 0.05))
            if g.mode == "image"
            else None
        )
        setup = CueSetup(
            camera=camera,
            mounting=mounting,
            resolution=g.resolution,
            band_min=cfg.hazard.band_min,
            band_max=cfg.hazard.band_max,
            max_range=cfg.hazard.max_range,
        )
        instances = [
            CueInstance(entry.id, reg.get(entry.cue)(params, setup), entry.weight)
            for entry, params in zip(cfg.cues, loaded.cue_configs, strict=True)
            if entry.enabled
        ]
        self.instances = order_cues(instances, loaded.source)
        self.products = ProductBuilder.for_cues([i.cue for i in self.instances], camera.width, camera.height)
        self.odometry: OdometryChain = build_odometry(cfg.odometry, camera, mounting)
        self.timer = StageTimer()
        self.needs_depth = any(i.cue.needs_depth for i in self.instances)
        self._prev: Frame | None = None
        self.odom_T_base: NDArray[np.float64] = np.eye(4)
        self.frames_without_motion = 0
        self.health = HealthCounts()
        self._evidence_pose: NDArray[np.float64] | None = None  # odom_T_base of the last frame that added evidence
        self._unvouched_cov: NDArray[np.float64] | None = None  # summed motion covariance of unvouched frames

    @property
    def cues(self) -> list[tuple[Cue[Any], Weights]]:
        """The enabled cues with their weights, in the order they run."""
        return [(i.cue, i.weight) for i in self.instances]

    @property
    def last_frame(self) -> Frame | None:
        """The most recently processed frame."""
        return self._prev

    def reset(self) -> None:
        self.odometry.reset()
        self.products.reset()
        for inst in self.instances:
            inst.cue.reset()
        self._prev = None
        self._evidence_pose = None
        self._unvouched_cov = None

    def _repeats_viewpoint(self) -> bool:
        """The pose moved less than ``grid.min_viewpoint_change`` m and turned less than
        ``grid.min_viewpoint_turn_deg`` since the last frame whose evidence went into the grids.

        Evidence from an unchanged viewpoint is not independent of the evidence already added
        (a standing robot's frames differ only by sensor noise), so such a frame adds none
        (docs/SAFETY.md, "Repeated viewpoints")."""
        g, ref = self.config.grid, self._evidence_pose
        if ref is None or (g.min_viewpoint_change <= 0 and g.min_viewpoint_turn_deg <= 0):
            return False
        # ref_T_curr = odom_T_ref^-1 odom_T_curr: its translation and rotation angle
        ref_T_curr = np.linalg.solve(ref, self.odom_T_base)
        moved = float(np.linalg.norm(ref_T_curr[:3, 3]))
        turned = float(np.degrees(np.arccos(np.clip((np.trace(ref_T_curr[:3, :3]) - 1.0) / 2.0, -1.0, 1.0))))
        return moved < g.min_viewpoint_change and turned < g.min_viewpoint_turn_deg

    def health_summary(self) -> dict[str, Any]:
        """Run totals of the per-frame health (for ``run.json``)."""
        from dataclasses import asdict

        doc = asdict(self.health)
        doc["cues"] = [{"id": i.id, "cue": type(i.cue).name} for i in self.instances]
        return doc

    def _pose_gate(self, motion: MotionEstimate | None, frame: Frame) -> tuple[str | None, bool]:
        """(reason the pose is not vouched for or None, whether the odometry has no motion since a previous frame)."""
        if motion is None:
            return GATE_NO_MOTION, True
        # the chain's first estimate (prev_index -1: no previous frame) defines odom: vouched, but no motion yet
        start = motion.prev_index is None or motion.prev_index < 0 or motion.prev_index == frame.index
        if not motion.valid:
            return GATE_ODOMETRY_INVALID, start
        if not motion.metric and not start:
            return GATE_NOT_METRIC, start
        return None, start or self._prev is None

    def process(self, frame: Frame) -> FrameResult:
        """Process one frame; the grids are updated in place.

        Raises
        ------
        InputError
            When the image size differs from the camera calibration.
        """
        if frame.gray.shape != (self.camera.height, self.camera.width):
            raise InputError(
                frame.source,
                f"frame {frame.index}: image is {frame.gray.shape[1]}x{frame.gray.shape[0]}, "
                f"camera calibration says {self.camera.width}x{self.camera.height}",
            )
        t = self.timer
        with t.stage("odometry"):
            motion = self.odometry.update(frame)
        if motion is not None:
            self.odom_T_base = motion.odom_T_base
            if motion.base_T_reposed is not None:
                self._repose(motion.base_T_reposed)
        else:
            self.frames_without_motion += 1
        pose_gate, no_motion_yet = self._pose_gate(motion, frame)
        view_gate = GATE_REPEATED_VIEWPOINT if pose_gate is None and self._repeats_viewpoint() else None
        with t.stage("grid_move"):
            self.grid.move_to(float(self.odom_T_base[0, 3]), float(self.odom_T_base[1, 3]))
            if motion is not None and self._prev is not None:
                self.grid.add_motion_uncertainty(float(motion.covariance[0, 0]), float(motion.covariance[1, 1]))
        product_error: str | None = None
        with t.stage("products"):
            try:
                products = self.products.build(frame)
            except Exception as exc:
                product_error = f"{type(exc).__name__}: {exc}"
                log.warning("frame %d: shared products failed (%s); trackers restart", frame.index, product_error)
                self.products.reset()
                products = FrameProducts(frame.index, frame=frame)
        cue_motion = motion
        if motion is not None and pose_gate is not None:
            # sum the covariance of refused frames: C_refused = sum_k C_k
            c = np.asarray(motion.covariance, np.float64)
            self._unvouched_cov = c if self._unvouched_cov is None else self._unvouched_cov + c
        elif motion is not None and self._unvouched_cov is not None:
            # first vouched frame after refused ones: the cues see C_k + C_refused, unless the source measured this
            # pose against a vouched frame from before them (INFO_ANCHORED)
            if not motion.info.get(INFO_ANCHORED, 0.0):
                cue_motion = replace(motion, covariance=np.asarray(motion.covariance, np.float64) + self._unvouched_cov)
            self._unvouched_cov = None
        ctx = FrameContext(
            frame=frame,
            prev_frame=self._prev,
            motion=cue_motion,
            window=self.grid.window,
            odom_T_base=self.odom_T_base,
            products=products,
            pose_vouched=pose_gate is None,
        )
        res = FrameResult(
            frame.index,
            frame.stamp,
            motion,
            self.odom_T_base.copy(),
            [],
            odometry_source=None if motion is None else motion.source,
            pose_vouched=pose_gate is None,
        )
        fused = {h: np.zeros(self.grid.window.shape, np.float32) for h in HAZARD_CLASSES}
        seen = {h: np.zeros(self.grid.window.shape, bool) for h in HAZARD_CLASSES}
        image_ev: dict[HazardClass, NDArray[np.float32]] = {}
        for inst in self.instances:
            cue = inst.cue
            gate = pose_gate or view_gate or (GATE_FIRST_FRAME if cue.needs_motion and no_motion_yet else None)
            obs = self._observe(inst, replace(ctx, gated=gate), res, product_error)
            if gate is not None:
                res.cues_gated[inst.id] = gate
                continue
            if inst.id in res.cues_failed:
                continue
            if obs is None:
                res.cues_silent.append(inst.id)
                continue
            res.cues_run.append(inst.id)
            for h in HAZARD_CLASSES:
                w = inst.weight.of(h)
                if h in obs.llr and w > 0:
                    # fused_h = sum_k w_k,h llr_k,h  (over the cue's observed cells only)
                    llr = np.asarray(obs.llr[h], np.float32)
                    np.add(fused[h], np.float32(w) * llr, out=fused[h], where=obs.observed[h])
                    seen[h] |= obs.observed[h]
                if h in obs.image_llr and w > 0:
                    ev = w * obs.image_llr[h]
                    image_ev[h] = ev if h not in image_ev else image_ev[h] + cv_resize_like(ev, image_ev[h])
        with t.stage("grid_update"):
            if self.image_grid is None:
                # only a healthy frame may take a cell out of lethal
                for h in HAZARD_CLASSES:
                    self.grid.integrate(h, fused[h], seen[h], healthy=res.healthy)
            else:
                self._update_image_grid(motion, image_ev, project=res.pose_vouched)
        if res.cues_run and res.pose_vouched:
            self._evidence_pose = self.odom_T_base.copy()
        self._prev = frame
        t.frames += 1
        self.health.add(res)
        return res

    def _repose(self, base_T_reposed: NDArray[np.float64]) -> None:
        """Pass a history re-posing (``MotionEstimate.base_T_reposed``) to every pose-holding stage: each cue's
        :meth:`~monohazard.cues.base.Cue.repose` and the last evidence pose. The grids are not moved: they follow
        the base's x, y, which a pitch correction leaves in place (its lift part moves z by millimetres)."""
        for inst in self.instances:
            inst.cue.repose(base_T_reposed)
        if self._evidence_pose is not None:
            self._evidence_pose = repose(self._evidence_pose, base_T_reposed)

    def _observe(
        self, inst: CueInstance, ctx: FrameContext, res: FrameResult, product_error: str | None
    ) -> CueObservation | None:
        """Call one cue; any exception or malformed observation is recorded in ``res`` (None returned)."""
        cue = inst.cue
        before = ctx.products.published_types()
        try:
            with self.timer.stage(f"cue:{inst.id}"):
                obs = cue.observe(ctx)
            extra = ctx.products.published_types() - before - set(type(cue).produces)
            if extra:
                names = ", ".join(sorted(k.__name__ for k in extra))
                raise ProductError(names, f"published by {inst.id!r}, which does not declare it in produces")
            if obs is not None:
                self._check(obs)
        except Exception as exc:
            why = f"{type(exc).__name__}: {exc}"
            if product_error is not None and isinstance(exc, ProductError):
                why = f"shared products failed: {product_error}"
            res.cues_failed[inst.id] = why
            log.warning(
                "frame %d: cue %r (%s) failed, no evidence from it this frame: %s",
                ctx.frame.index,
                inst.id,
                type(cue).name,
                why,
            )
            try:
                cue.reset()
            except Exception as reset_exc:
                log.warning(
                    "frame %d: cue %r: reset after the failure also failed: %s", ctx.frame.index, inst.id, reset_exc
                )
            return None
        return obs

    def _update_image_grid(
        self, motion: MotionEstimate | None, image_ev: dict[HazardClass, NDArray[np.float32]], project: bool
    ) -> None:
        ig = self.image_grid
        if ig is None:
            return
        if motion is not None and motion.image_T_previmage is not None:
            ig.warp(motion.image_T_previmage)
        for h in HAZARD_CLASSES:
            if h in image_ev:
                ig.integrate(h, image_ev[h])
        if not project:
            return  # the pose is not vouched for: the projection would land at the wrong place
        projected = ig.project(
            self.mounting.base_T_cam, self.grid.window, self.odom_T_base, self.config.hazard.max_range
        )
        for h, (vals, obs) in projected.items():
            self.grid.set_observed_values(h, vals, obs)

    def _check(self, obs: CueObservation) -> None:
        """Raise ValueError when an observation is not on the window or not finite on observed cells."""
        shape = self.grid.window.shape
        for h, arr in obs.llr.items():
            if arr.shape != shape or obs.observed.get(h) is None or obs.observed[h].shape != shape:
                raise ValueError(f"{h.value}: expected llr and observed of shape {shape}, got {arr.shape}")
            if not np.all(np.isfinite(arr[obs.observed[h]])):
                raise ValueError(f"{h.value}: NaN or inf log-likelihood ratio on observed cells")


def cv_resize_like(a: NDArray[np.float32], like: NDArray[np.float32]) -> NDArray[np.float32]:
    """Resize image-space evidence ``a`` to the shape of ``like``."""
    if a.shape == like.shape:
        return a
    import cv2

    return np.asarray(cv2.resize(a, (like.shape[1], like.shape[0]), interpolation=cv2.INTER_AREA), dtype=np.float32)
