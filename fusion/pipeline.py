"""The per-frame pipeline: motion -> move grids -> cues -> weighted evidence -> grids.

::

    frame --> odometry chain --> MotionEstimate (odom_T_base, prev_T_curr, covariance)
          --> HazardGrid.move_to(odom_T_base)  (whole-cell shift of the rolling window)
          --> each enabled cue: observe(FrameContext) -> CueObservation (LLR per cell/class)
          --> sum_k w_k,h * llr_k,h  over cues k, per class h
          --> HazardGrid.integrate (smooth, add, decay, clamp)

In ``grid.mode: image`` the cues' image-space evidence feeds the paper's image-space grid,
warped by the motion's image similarity transform, and its floor projection is written
into the odom grid each frame.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from monohazard.config import LoadedConfig, Weights
from monohazard.cues.base import HAZARD_CLASSES, Cue, CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.errors import CueRuntimeError
from monohazard.cues.registry import CueRegistry, default_registry
from monohazard.frame import Frame
from monohazard.fusion.timing import StageTimer
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.grids.image_grid import ImageHypothesisGrid
from monohazard.grids.rolling import GridParams, HazardGrid
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.chain import OdometryChain, build_odometry

log = logging.getLogger(__name__)


@dataclass
class FrameResult:
    """What one processed frame produced."""

    index: int
    stamp: float
    motion: MotionEstimate | None
    odom_T_base: NDArray[np.float64]
    cues_run: list[str]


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
        self.cues: list[tuple[Cue, Weights]] = []
        for entry, params in zip(cfg.cues, loaded.cue_configs, strict=True):
            if entry.enabled:
                self.cues.append((reg.get(entry.name)(params, setup), entry.weight))
        self.odometry: OdometryChain = build_odometry(cfg.odometry, camera, mounting)
        self.timer = StageTimer()
        self.needs_depth = any(c.needs_depth for c, _ in self.cues)
        self._prev: Frame | None = None
        self.odom_T_base: NDArray[np.float64] = np.eye(4)
        self.frames_without_motion = 0

    @property
    def last_frame(self) -> Frame | None:
        """The most recently processed frame."""
        return self._prev

    def reset(self) -> None:
        self.odometry.reset()
        for cue, _ in self.cues:
            cue.reset()
        self._prev = None

    def process(self, frame: Frame) -> FrameResult:
        """Process one frame; the grids are updated in place.

        Raises
        ------
        CueRuntimeError
            When a cue raises: names the cue and the frame.
        """
        if frame.gray.shape != (self.camera.height, self.camera.width):
            from monohazard.errors import InputError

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
        else:
            self.frames_without_motion += 1
        with t.stage("grid_move"):
            self.grid.move_to(float(self.odom_T_base[0, 3]), float(self.odom_T_base[1, 3]))
            if motion is not None and self._prev is not None:
                self.grid.add_motion_uncertainty(float(motion.covariance[0, 0]), float(motion.covariance[1, 1]))
        ctx = FrameContext(
            frame=frame, prev_frame=self._prev, motion=motion, window=self.grid.window, odom_T_base=self.odom_T_base
        )
        fused = {h: np.zeros(self.grid.window.shape, np.float32) for h in HAZARD_CLASSES}
        seen = {h: np.zeros(self.grid.window.shape, bool) for h in HAZARD_CLASSES}
        image_ev: dict[HazardClass, NDArray[np.float32]] = {}
        ran: list[str] = []
        for cue, weight in self.cues:
            if cue.needs_motion and (motion is None or not motion.metric or not motion.valid or self._prev is None):
                continue
            with t.stage(f"cue:{cue.name}"):
                try:
                    obs = cue.observe(ctx)
                except (ValueError, ArithmeticError, IndexError, KeyError, RuntimeError) as exc:
                    raise CueRuntimeError(cue.name, frame.index, f"{type(exc).__name__}: {exc}") from exc
            if obs is None:
                continue
            self._check(cue.name, frame.index, obs)
            ran.append(cue.name)
            for h in HAZARD_CLASSES:
                w = weight.of(h)
                if h in obs.llr and w > 0:
                    # fused_h = sum_k w_k,h llr_k,h
                    fused[h] += w * np.where(obs.observed[h], obs.llr[h], 0.0).astype(np.float32)
                    seen[h] |= obs.observed[h]
                if h in obs.image_llr and w > 0:
                    ev = w * obs.image_llr[h]
                    image_ev[h] = ev if h not in image_ev else image_ev[h] + cv_resize_like(ev, image_ev[h])
        with t.stage("grid_update"):
            if self.image_grid is None:
                for h in HAZARD_CLASSES:
                    self.grid.integrate(h, fused[h], seen[h])
            else:
                self._update_image_grid(motion, image_ev)
        self._prev = frame
        t.frames += 1
        return FrameResult(frame.index, frame.stamp, motion, self.odom_T_base.copy(), ran)

    def _update_image_grid(
        self, motion: MotionEstimate | None, image_ev: dict[HazardClass, NDArray[np.float32]]
    ) -> None:
        ig = self.image_grid
        if ig is None:
            return
        if motion is not None and motion.image_T_previmage is not None:
            ig.warp(motion.image_T_previmage)
        for h in HAZARD_CLASSES:
            if h in image_ev:
                ig.integrate(h, image_ev[h])
        projected = ig.project(
            self.mounting.base_T_cam, self.grid.window, self.odom_T_base, self.config.hazard.max_range
        )
        for h, (vals, obs) in projected.items():
            self.grid.set_observed_values(h, vals, obs)

    def _check(self, name: str, index: int, obs: CueObservation) -> None:
        shape = self.grid.window.shape
        for h, arr in obs.llr.items():
            if arr.shape != shape or obs.observed.get(h) is None or obs.observed[h].shape != shape:
                raise CueRuntimeError(
                    name, index, f"{h.value}: expected llr and observed of shape {shape}, got {arr.shape}"
                )
            if not np.all(np.isfinite(arr[obs.observed[h]])):
                raise CueRuntimeError(name, index, f"{h.value}: NaN or inf log-likelihood ratio on observed cells")


def cv_resize_like(a: NDArray[np.float32], like: NDArray[np.float32]) -> NDArray[np.float32]:
    """Resize image-space evidence ``a`` to the shape of ``like``."""
    if a.shape == like.shape:
        return a
    import cv2

    return np.asarray(cv2.resize(a, (like.shape[1], like.shape[0]), interpolation=cv2.INTER_AREA), dtype=np.float32)
