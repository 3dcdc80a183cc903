"""Flow-discontinuity cue: sudden changes of optical flow are depth edges, depth edges are hazards.

The method of "Inspecting Monocular Depth Perception" (sections V-A, VI-C), with the weaknesses
the paper names fixed; with metric motion the field is the inverse-depth residual to the floor.

The method, its equations and its measured behaviour: docs/CUES.md (``flow_discontinuity``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.cues.flow_edges import (
    FlowEvidence,
    below_min_density,
    dense_evidence,
    evidence_from_flow,
    filter_chain,
    grid_field,
    log_edges,
    median_filter,
    spread_field,
)
from monohazard.cues.flow_field import (
    DisFlow,
    FlowGeometry,
    grid_flow,
    predicted_flow_terms,
    small_image,
    spread_nearest,
    spread_normalized,
)
from monohazard.cues.flow_grid_evidence import flow_observation, silent_observation
from monohazard.cues.products import GrayImageRequest, ProductRequest
from monohazard.grids.window import GridWindow

__all__ = [
    "FlowDiscontinuityConfig",
    "FlowDiscontinuityCue",
    "FlowEvidence",
    "filter_chain",
    "log_edges",
    "median_filter",
    "predicted_flow_terms",
    "spread_nearest",
    "spread_normalized",
]

FloatArray = NDArray[np.float64]


class FlowDiscontinuityConfig(CueConfig):
    """Parameters of the flow-discontinuity cue (pixels are work-image pixels unless noted).

    ``{spreading: nearest, confidence_mask: false, use_motion: false, min_texture: 0, lk_min_eig: 0}``
    reproduces the paper's pipeline (every grid point keeps the flow LK returns, as in the paper's
    implementation, including near-zero flow in featureless regions); the defaults add the fixes.
    """

    work_width: int = Field(default=160, ge=32, le=1280, description="width of the downsized work image (px)")
    presmooth_sigma: float = Field(default=1.0, ge=0, le=10, description="Gaussian on the grey image before flow (px)")
    flow_method: Literal["lk", "dis"] = Field(default="lk", description="pyramidal Lucas-Kanade (paper) or DIS dense")
    features: Literal["grid", "corners"] = Field(default="grid", description="LK points: regular grid or corners")
    grid_step: int = Field(default=5, ge=2, le=32, description="grid cell side (px); flow is sampled per cell")
    max_corners: int = Field(default=600, ge=10, le=10000, description="corner budget (features=corners)")
    lk_window: int = Field(default=9, ge=3, le=51, description="LK window side (px)")
    lk_levels: int = Field(default=1, ge=0, le=6, description="LK pyramid levels above the base")
    lk_min_eig: float = Field(
        default=1e-4, ge=0, description="cv2 LK minEigThreshold (OpenCV default 1e-4); 0 keeps featureless points"
    )
    forward_backward: bool = Field(default=False, description="reject LK points failing a forward-backward check")
    fb_max_error: float = Field(default=0.5, gt=0, description="forward-backward error limit (px)")
    min_texture: float = Field(
        default=2.0, ge=0, description="texture threshold: 255 sqrt(min eigenvalue), ~grey levels/px; 0 = keep all"
    )
    spreading: Literal["nearest", "normalized_convolution"] = Field(
        default="normalized_convolution", description="how flow reaches feature-poor cells"
    )
    nc_sigma: float = Field(default=1.5, gt=0, le=20, description="normalized-convolution Gaussian (grid cells)")
    confidence_mask: bool = Field(default=True, description="keep only edges with measured support on both sides")
    min_density: float = Field(default=0.35, ge=0, le=1, description="support density required by the mask")
    use_motion: bool = Field(
        default=True, description="with metric motion, filter the inverse-depth residual to the floor"
    )
    min_translation: float = Field(default=0.01, ge=0, description="translation (m) below which motion is not used")
    median_size: int = Field(default=10, ge=1, le=31, description="median window side (px); even sizes round up")
    gauss_sigma: float = Field(default=2.0, gt=0, le=20, description="Gaussian after the median (px)")
    log_sigma: float = Field(default=2.0, gt=0, le=20, description="Laplacian-of-Gaussian sigma (px)")
    edge_threshold: float = Field(default=0.12, ge=0, description="minimum edge strength (relative step of the field)")
    edge_scale: float = Field(default=0.3, gt=0, description="strength above threshold giving 63% of the maximum LLR")
    noise_floor_px: float = Field(default=0.3, gt=0, description="flow noise floor added to the scale (px at 160 wide)")
    noise_floor_rho: float = Field(default=0.04, gt=0, description="inverse-depth noise floor of the residual (1/m)")
    label_offset: int = Field(default=4, ge=1, le=30, description="px above/below an edge where its sides are read")
    label_tau: float = Field(default=0.1, gt=0, le=5, description="relative flow change that makes a label certain")
    floor_tau: float = Field(
        default=0.25, gt=0, le=5, description="residual field: relative inverse-depth error still floor-like"
    )
    drop_side: Literal["near", "far"] = Field(
        default="far", description="drop-off evidence on the lip and behind it (far) or on the floor before it (near)"
    )
    drop_rows: int = Field(default=4, ge=0, le=30, description="far side: rows above the edge that get the evidence")
    horizon_margin: float = Field(default=2.0, ge=0, description="rows below the horizon still treated as horizon")
    min_flow: float = Field(default=0.05, ge=0, description="median flow (px) below which the frame says nothing")
    dropoff_llr: float = Field(default=1.5, ge=0, description="drop-off LLR of a saturated edge")
    overhang_llr: float = Field(default=0.7, ge=0, description="overhang LLR of a saturated edge")
    floor_llr: float = Field(default=-0.1, le=0, description="drop-off LLR of a valid floor pixel with no edge")
    clear_llr: float = Field(default=-0.1, le=0, description="overhang LLR of a floor-consistent ray (motion only)")
    hazard_fraction: float = Field(default=0.15, gt=0, le=1, description="share of hazard readings that wins a cell")
    pixel_stride: int = Field(default=4, ge=1, le=16, description="stride of non-edge pixels mapped to the grid")
    every_n_frames: int = Field(
        default=1,
        ge=1,
        le=30,
        description="flow and evidence on every n-th frame pair only (consecutive frames; the frames between only"
        " keep their work image for the next pair and say nothing); 1: every frame",
    )

    @model_validator(mode="after")
    def _check(self) -> FlowDiscontinuityConfig:
        if self.flow_method == "dis" and self.features == "corners":
            raise ValueError("features='corners' needs flow_method='lk' (DIS is dense)")
        if self.grid_step * 8 > self.work_width:
            raise ValueError(
                f"grid_step={self.grid_step} leaves fewer than 8 cells across work_width={self.work_width}"
            )
        return self


class FlowDiscontinuityCue(Cue[FlowDiscontinuityConfig]):
    """Depth edges from sudden changes of optical flow ("Inspecting Monocular Depth Perception", V-A, VI-C)."""

    name = "flow_discontinuity"
    needs_motion = False

    def __init__(self, config: FlowDiscontinuityConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.cfg = config
        self.scale = config.work_width / setup.camera.width
        self.work_camera = setup.camera.scaled(self.scale)
        self.geom = FlowGeometry(self.work_camera, setup.base_T_cam, config.grid_step)
        self._prev_key: tuple[int, float] | None = None
        self._prev_small: NDArray[np.uint8] | None = None
        self._dis: DisFlow | None = None
        self._pairs = 0  # frame pairs seen since the last reset (every_n_frames)

    def requests(self) -> tuple[ProductRequest, ...]:
        return (GrayImageRequest(self.work_camera.width, self.work_camera.height),)

    def reset(self) -> None:
        self._prev_key = None
        self._prev_small = None
        self._pairs = 0

    def _small(self, gray: NDArray[np.uint8]) -> NDArray[np.uint8]:
        return small_image(gray, self.work_camera, self.cfg.presmooth_sigma)

    def grid_flow(self, curr: NDArray[np.uint8], prev: NDArray[np.uint8]) -> tuple[FloatArray, FloatArray]:
        """Flow (current -> previous, px) and confidence per cell (:func:`monohazard.cues.flow_field.grid_flow`)."""
        if self.cfg.flow_method == "dis" and self._dis is None:
            self._dis = DisFlow()
        return grid_flow(curr, prev, self.cfg, self.geom, self._dis)

    def evidence_from_flow(
        self, flow: FloatArray, conf: FloatArray, prev_T_curr: FloatArray | None
    ) -> FlowEvidence | None:
        """Image-space evidence from grid flow (:func:`monohazard.cues.flow_edges.evidence_from_flow`)."""
        return evidence_from_flow(flow, conf, prev_T_curr, self.geom, self.cfg)

    def to_grid(
        self, ev: FlowEvidence, window: GridWindow, odom_T_base: FloatArray, prev_T_curr: FloatArray | None
    ) -> CueObservation:
        """Image-space LLRs to grid cells (:func:`monohazard.cues.flow_grid_evidence.flow_observation`)."""
        return flow_observation(ev, window, odom_T_base, prev_T_curr is not None, self.geom, self.cfg, self.setup)

    # ------------------------------------------------------------------ the cue API
    def observe(self, ctx: FrameContext) -> CueObservation | None:
        if ctx.prev_frame is None:
            self._prev_key = (ctx.frame.index, ctx.frame.stamp)
            self._prev_small = self._small(ctx.products.gray(self.work_camera.width, self.work_camera.height))
            return None
        curr = self._small(ctx.products.gray(self.work_camera.width, self.work_camera.height))
        key = (ctx.prev_frame.index, ctx.prev_frame.stamp)
        prev = (
            self._prev_small
            if (self._prev_key == key and self._prev_small is not None)
            else self._small(ctx.prev_frame.gray)
        )
        self._prev_key = (ctx.frame.index, ctx.frame.stamp)
        self._prev_small = curr
        self._pairs += 1
        if self._pairs % self.cfg.every_n_frames != 0:
            return None
        flow, conf = self.grid_flow(curr, prev)
        prev_T_curr: FloatArray | None = None
        m = ctx.motion
        if (
            self.cfg.use_motion
            and m is not None
            and m.metric
            and m.valid
            and float(np.linalg.norm(m.prev_T_curr[:3, 3])) >= self.cfg.min_translation
        ):
            prev_T_curr = np.asarray(m.prev_T_curr, dtype=np.float64)
        # evidence_from_flow in its parts: a frame whose support is below min_density everywhere skips the dense
        # chain (the same observation: no reading, all-zero LLRs; BENCHMARKS.md "Speed, session 8")
        gf = grid_field(flow, conf, prev_T_curr, self.geom, self.cfg.min_flow)
        if gf is None:
            return None
        sf = spread_field(gf, self.cfg)
        if below_min_density(sf, self.cfg):
            return silent_observation(ctx.window, ctx.odom_T_base, self.geom, self.cfg, self.setup)
        return self.to_grid(dense_evidence(sf, self.geom, self.cfg), ctx.window, ctx.odom_T_base, prev_T_curr)
