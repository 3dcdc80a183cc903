"""Flow-discontinuity cue: sudden changes of optical flow are depth edges, depth edges are hazards.

This is the method of paper 000 ("Inspecting Monocular Depth Perception", sections V-A and
VI-C), with the weaknesses the paper names fixed.

Pipeline (all image work happens on a copy downsized to ``work_width`` pixels)
-----------------------------------------------------------------------------
1. Grey image -> ``cv2.resize`` (INTER_AREA) -> Gaussian (``presmooth_sigma``), as in V-A.
2. Flow *from the current into the previous* image, so that every result lives on current
   pixels (and therefore in the current base frame). ``flow_method="lk"`` (paper): pyramidal
   Lucas-Kanade at points of a regular grid (``features="grid"``, every ``grid_step`` px) or
   at Shi-Tomasi corners (``features="corners"``). ``flow_method="dis"``: OpenCV DIS dense
   flow (ULTRAFAST preset) averaged into the same grid cells.
3. A confidence per grid cell in [0, 1]: LK status, a texture test (the minimum eigenvalue of
   the structure tensor, ``min_texture``), optionally a forward-backward check. Featureless
   cells get confidence 0: LK "tracks" sensor noise there and returns near-zero flow, which
   is what makes the paper's "feature islands" read as depth edges.
4. The scalar field that is filtered:

   - no metric motion (paper): the flow magnitude ``m = |f|`` (px);
   - metric motion known (``use_motion``): the flow is explained by the camera motion
     ``prev_T_curr`` and an inverse depth rho per pixel, linearised as
     ``f = f_inf + rho * b`` with ``f_inf`` the flow of a point at infinity and ``b`` the
     flow change per unit inverse depth (both computed from ``prev_T_curr``, ``base_T_cam``
     and the camera). The field is the inverse depth *residual to the floor*
     ``r = rho - rho_floor`` (1/m), ``rho_floor`` = inverse depth of the floor along the ray
     (0 above the horizon). A safe floor gives ``r = 0`` everywhere: floor flow, including
     floor feature islands, is discounted exactly, and the floor's smooth flow ramp no longer
     feeds the LoG.

5. Spreading to feature-poor cells: ``spreading="nearest"`` (paper: every empty cell takes
   its nearest neighbour's value) or ``"normalized_convolution"``: ``(G * (c x)) / (G * c)``
   with a Gaussian G of ``nc_sigma`` cells, whose denominator is also the *density* of
   support (a confidence map).
6. The paper's filter chain on the field: median ``median_size`` x ``median_size``, Gaussian
   sigma ``gauss_sigma``, Laplacian of Gaussian sigma ``log_sigma`` (work-image pixels).
7. Edges = zero crossings of the LoG whose lobe amplitude is large. The edge strength is made
   dimensionless (relative change of flow):
   ``e = sqrt(2 pi e) (gauss_sigma^2 + log_sigma^2) |LoG| / (local mean of the unsigned signal + noise floor)``,
   i.e. the height of a step relative to the local signal (1 = the flow doubles across it).
   With ``confidence_mask`` edges are kept only where the density is at least
   ``min_density`` over the whole LoG support (both sides of the edge are measured), which
   removes the edges at the borders of feature islands.
8. Drop-off vs overhang, from the smoothed field ``a`` just above and ``b`` just below the
   edge (``label_offset`` px):

   - magnitude field, below the horizon (``horizon_row`` + ``horizon_margin``): flow that
     drops going up the image (``b > a``: a farther surface seen just beyond the floor) is a
     drop-off, ``p_drop = sigmoid((b - a) / (label_tau (a + b)/2))``; flow that rises going up
     (a nearer surface above a farther one: table top over the floor behind it) is an
     overhang, ``p_over = 1 - p_drop``. Above the horizon every depth edge is an overhang
     candidate (``p_over = 1``).
   - residual field (motion known): ``p_drop = sigmoid(4 (-a / (tau rho_floor) - 1))`` (the far
     side is at least tau farther than the floor, relatively) times the
     floor-likeness of the near side ``exp(-(b / (floor_tau rho_floor))^2 / 2)`` (``floor_tau``:
     the floor's own residual scatters by ~10-15 % of rho_floor on rendered scenes); ``p_over`` =
     ``sigmoid(4 (max(a, b) / (tau rho_floor) - 1))`` (something nearer than the floor, i.e.
     above it). The top edge of a box on the floor, which the magnitude rule
     calls a drop-off, has a near side that is not floor and is labelled an obstacle.

Sensor model (image space -> LLR)
---------------------------------
For an edge pixel with strength e, class share p_h and confidence c (the density)::

    s       = 1 - exp(-(e - e_thr) / e_scale)        (saturating strength, 0 at the threshold)
    llr_h   = L_h * s * p_h * c                      (L_drop = dropoff_llr, L_over = overhang_llr)

Valid non-edge pixels below the horizon are "looked at, no discontinuity" and add
``floor_llr`` (<= 0) to the drop-off LLR at their floor point, weighted by c (with motion only
when the pixel is floor-consistent, ``|r| < floor_tau rho_floor``; then they also add
``clear_llr`` <= 0 to the overhang LLR: the ray reached the floor through the height band).
These per-pixel LLRs are ``CueObservation.image_llr`` (work resolution).

Image -> grid
-------------
- Drop-off (``drop_side="far"``, default): the edge row is the lip; the pixels from the edge up
  to ``drop_rows`` rows above it are intersected with the floor plane (``ground_points``): the
  lip and the floor-plane footprint of what is seen behind it (the drop itself, which no floor
  pixel shows), ~0.3 m deep at 3 m. ``drop_side="near"``: the last visible floor, the pixel
  ``label_offset`` px below the edge (0.1-0.5 m in front of the lip: free floor).
- Overhang with motion: the near side's inverse depth gives the 3D point along the ray; if its
  height is in ``[band_min, band_max]`` the LLR goes to its footprint.
- Overhang without motion: the depth is unknown; the hazard is somewhere on the ray's footprint
  while the ray is inside the height band (up to ``max_range``), n cells: each gets
  ``log(1 + (exp(L) - 1) / n)`` (edge pixels of every ``pixel_stride``-th column).
- Per cell and class the pixel LLRs are averaged (neighbouring pixels are not independent),
  except that hazard readings win when they are at least ``hazard_fraction`` of the cell's
  readings (as in :mod:`monohazard.cues.point_evidence`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.cues.flow_edges import FlowEvidence, evidence_from_flow, filter_chain, log_edges, median_filter
from monohazard.cues.flow_field import (
    DisFlow,
    FlowGeometry,
    grid_flow,
    predicted_flow_terms,
    small_image,
    spread_nearest,
    spread_normalized,
)
from monohazard.cues.flow_grid_evidence import flow_observation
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

    @model_validator(mode="after")
    def _check(self) -> FlowDiscontinuityConfig:
        if self.flow_method == "dis" and self.features == "corners":
            raise ValueError("features='corners' needs flow_method='lk' (DIS is dense)")
        if self.grid_step * 8 > self.work_width:
            raise ValueError(
                f"grid_step={self.grid_step} leaves fewer than 8 cells across work_width={self.work_width}"
            )
        return self


class FlowDiscontinuityCue(Cue):
    """Depth edges from sudden changes of optical flow (paper 000, V-A / VI-C), with fixes.

    Writes ``ctx.shared["sparse_flow"]`` = (uv_curr (N, 2), uv_prev (N, 2), conf (N,)) in
    full-resolution pixels when it computed LK flow and nobody else did.
    """

    name = "flow_discontinuity"
    Config = FlowDiscontinuityConfig
    needs_motion = False

    def __init__(self, config: CueConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        if not isinstance(config, FlowDiscontinuityConfig):
            raise TypeError(f"flow_discontinuity: expected FlowDiscontinuityConfig, got {type(config).__name__}")
        self.cfg = config
        self.scale = config.work_width / setup.camera.width
        self.work_camera = setup.camera.scaled(self.scale)
        self.geom = FlowGeometry(self.work_camera, setup.base_T_cam, config.grid_step)
        self._prev_key: tuple[int, float] | None = None
        self._prev_small: NDArray[np.uint8] | None = None
        self._dis: DisFlow | None = None

    def reset(self) -> None:
        self._prev_key = None
        self._prev_small = None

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
            self._prev_small = self._small(ctx.frame.gray)
            return None
        curr = self._small(ctx.frame.gray)
        key = (ctx.prev_frame.index, ctx.prev_frame.stamp)
        prev = (
            self._prev_small
            if (self._prev_key == key and self._prev_small is not None)
            else self._small(ctx.prev_frame.gray)
        )
        self._prev_key = (ctx.frame.index, ctx.frame.stamp)
        self._prev_small = curr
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
        if self.cfg.flow_method == "lk" and "sparse_flow" not in ctx.shared:
            uv = self.geom.grid_uv / self.scale
            ok = conf.reshape(-1) > 0
            ctx.shared["sparse_flow"] = (
                uv[ok],
                (self.geom.grid_uv[ok] + flow.reshape(-1, 2)[ok]) / self.scale,
                conf.reshape(-1)[ok],
            )
        ev = self.evidence_from_flow(flow, conf, prev_T_curr)
        if ev is None:
            return None
        return self.to_grid(ev, ctx.window, ctx.odom_T_base, prev_T_curr)
