"""Multi-baseline plane sweep over horizontal planes with per-cell height filters: drop-offs and overhangs.

The current frame is matched against several earlier keyframes chosen by baseline
(:mod:`monohazard.cues.keyframes`) over horizontal planes below and above the floor; the
costs of all keyframes are summed in the planes' inverse distance (Okutomi & Kanade), a
uniqueness test and an epipolar-gradient test keep only unambiguous heights, and the heights
feed per-cell support-height filters (:mod:`monohazard.grids.height_filter`) whose posteriors,
sent as changes, are the cue's drop-off and overhang evidence.

The method, its equations and its measured behaviour: docs/CUES.md (``multibaseline_sweep``).
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, replace
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.cost_minima import running_minima
from monohazard.cues.floor_plane import FloorPlane, FloorPlaneConfig
from monohazard.cues.keyframes import KeyframeBuffer, KeyframeConfig, Reference
from monohazard.cues.products import GrayImageRequest, ProductRequest
from monohazard.cues.sweep_faces import behind_faces, floor_beyond
from monohazard.cues.sweep_surfaces import (
    SlopeTest,
    SweepSurfacesConfig,
    carve_band,
    column_major_keys,
    footprint_range,
    local_floor_reference,
    nearest_rows_at_or_above,
    nearest_rows_at_or_below,
    overhang_readings,
    wide_band_readings,
)
from monohazard.geometry.camera import PinholeCamera
from monohazard.geometry.transforms import base_to_odom_xy, invert
from monohazard.grids.height_filter import EvidenceLedger, HeightFilter, HeightFilterConfig, competing_mode_weight
from monohazard.grids.rolling import shift_window_array
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]

DEFAULT_HEIGHTS: tuple[float, ...] = (
    -1.3,
    -0.9,
    -0.6,
    -0.3,
    -0.2,
    -0.12,
    -0.06,
    0.0,
    0.06,
    0.15,
    0.27,
    0.4,
    0.63,
    0.72,
    0.8,
    0.95,
    1.1,
)


class MultiBaselineEvidenceConfig(BaseModel):
    """How the height filters' posteriors become LLRs (log-odds units, lengths in m)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    floor_tolerance: float = Field(default=0.06, gt=0, le=0.5, description="support below -this is a drop-off (m)")
    height_noise: float = Field(default=0.02, ge=0, le=0.5, description="std added to each reading's (m)")
    drop_llr_max: float = Field(default=3.0, ge=0, le=10, description="largest drop-off LLR of a cell")
    drop_llr_min: float = Field(default=-1.5, ge=-10, le=0, description="most negative drop-off LLR of a cell")
    over_llr_max: float = Field(default=3.0, ge=0, le=10, description="largest overhang LLR of a cell")
    over_free_llr: float = Field(default=-0.5, ge=-10, le=0, description="overhang LLR of a floor cell")
    over_free_spare: int = Field(
        default=0,
        ge=0,
        le=1000,
        description="a floor cell a band candidate fell in within this many sweeps gets no over_free_llr (0: off)",
    )
    confirm_count: int = Field(default=3, ge=1, le=100, description="updates before a cell's LLR is at full size")
    drop_test: Literal["tail", "glr"] = Field(
        default="tail",
        description="a cell's drop-off LLR: logit P(support < -floor_tolerance) ('tail') or the likelihood ratio"
        " drop (at least drop_depth deep) : floor of its estimate ('glr', HeightFilter.drop_llr_at)",
    )
    drop_depth: float = Field(
        default=0.0, ge=0, le=0.5, description="shallowest drop the 'glr' test looks for (m; 0: floor_tolerance)"
    )
    max_drop_segment: float = Field(default=0.6, ge=0, le=5, description="ray stretch past z=0 marked missing (m)")
    max_footprint_sigma: float = Field(
        default=0.1, gt=0, le=5, description="band readings with a less certain footprint range are dropped (m)"
    )
    band_footprint_sigma: float = Field(
        default=0.0,
        ge=0,
        le=5,
        description="the band readings' footprint-sigma limit (m; 0: max_footprint_sigma). The face test's"
        " solid readings keep max_footprint_sigma",
    )
    standing_margin: float = Field(
        default=0.12, ge=0, le=2, description="band reading counts if the floor below it is farther by this (m)"
    )
    edge_fill: float = Field(
        default=1.2, ge=0, le=3, description="widest floor-to-crossing gap in a column filled as missing floor (m)"
    )
    lip_guard_rows: int = Field(
        default=5, ge=0, le=30, description="a floor reading needs a floor reading this many work rows above it"
    )
    edge_fill_margin: float = Field(default=0.05, ge=0, le=1, description="fill starts this far past the floor (m)")
    fill_guarded_rows: int = Field(
        default=5,
        ge=0,
        le=30,
        description="top (farthest) rows of each lip-guard-dropped run that the edge fill may fill",
    )
    fill_guarded_gap: int = Field(
        default=5,
        ge=1,
        le=200,
        description="a dropped run is filled only if this many work rows above it hold no below-floor reading",
    )
    fill_guarded_texture: bool = Field(
        default=False, description="fill a dropped run only if the pixel fill_guarded_gap rows above it is untextured"
    )
    # off: train S1 + curbs (19 scenes) drop R 0.556 -> 0.554, P 0.993 -> 0.993, false alarms 0.09 % both
    # (BENCHMARKS.md "Safety xfails, session 6")
    fill_provenance: bool = Field(
        default=False,
        description="edge-fill readings are inferred: a measured floor reading replaces a cell estimate of fills alone"
        " instead of being gated out (grids/height_filter.py, 'Provenance')",
    )
    fill_any_best: bool = Field(
        default=False, description="edge fill without the gap pixel's own best plane below the floor"
    )
    hazard_mode_share: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="below-floor readings keep a competing mode holding this share of a cell's frames; 0: off",
    )
    # default 0.1 since session 5, chosen on train (BENCHMARKS.md "Ramp-room false alarms, session 5"):
    # train 39 drop R 0.645 -> 0.644, P 0.983 -> 0.987, drop-off false alarms 0.37 -> 0.19 % (1019
    # 3.59 -> 1.10 %, 1001 1.39 -> 1.20 %, 1017 0.27 -> 0.23 %); the other 24 train scenes R 0.674 -> 0.672,
    # false alarms 0.23 -> 0.22 %
    face_min_height: float = Field(
        default=0.1,
        ge=0,
        le=2,
        description="below-floor readings whose ray meets a reading this high first are dropped"
        " (cues/sweep_faces.py; 0: off)",
    )
    band_face_clearance: float = Field(
        default=0.15,
        ge=0,
        le=1,
        description="readings on a filled band plane (band_q_step) within this of the camera's height (m) are"
        " no solid faces for the face test (0: off, every reading may be one): spurious matches just under a low"
        " camera (read at 0.8-0.9 m within 0.5 m under a 0.95 m camera) hid below-floor readings in train 1053",
    )
    face_columns: int = Field(
        default=5, ge=0, le=20, description="half-width (work columns) of the bearing a solid reading covers"
    )
    # floor_beyond_share 0.5 and confirm_neighbours 3 since session 6, chosen together on train 39
    # (BENCHMARKS.md "Drop-off recall, session 6"): drop R 0.644 -> 0.653, P 0.987 -> 0.989, drop-off false
    # alarms in hazard-free rooms 0.19 -> 0.08 % (1017 0.23 -> 0.00 %, 1006 0.38 -> 0.09 %, 1001 1.20 -> 0.68 %,
    # 1019 1.10 -> 0.56 %)
    local_floor_below: float = Field(
        default=0.0,
        ge=0,
        le=0.5,
        description="readings lower than -this are re-referenced to the floor read next to them in their column"
        " (cues/sweep_surfaces.local_floor_reference; m; 0: off)",
    )
    local_floor_gap: float = Field(
        default=1.0,
        gt=0,
        le=5,
        description="farthest range past its column's floor anchor a reading is re-referenced (m)",
    )
    floor_beyond_share: float = Field(
        default=0.5,
        ge=0,
        le=1,
        description="below-floor readings whose underground ray stretch holds this share of floor readings"
        " farther in the image are dropped (cues/sweep_faces.py floor_beyond; 0: off)",
    )
    floor_beyond_min: int = Field(
        default=3, ge=1, le=1000, description="least floor readings in the stretch for floor_beyond_share"
    )
    floor_beyond_margin: float = Field(
        default=0.05, ge=0, le=1, description="range margin (m) at both ends of the floor_beyond stretch"
    )
    floor_beyond_guard: bool = Field(
        default=False, description="floor_beyond counts only the floor readings the lip guard keeps"
    )
    floor_beyond_columns: int = Field(
        default=2, ge=0, le=20, description="half-width (work columns) of the floor_beyond bearing"
    )
    confirm_neighbours: int = Field(
        default=3,
        ge=0,
        le=8,
        description="a below-floor cell with at least this many confirmed below-floor 8-neighbours counts as"
        " confirmed (0: off)",
    )
    confirm_pool_sweeps: int = Field(
        default=0,
        ge=0,
        le=32,
        description="a below-floor cell whose neighbourhood's below-floor cells got below-floor readings from at least"
        " this many distinct sweeps counts as confirmed (edge evidence pooled across cells; 0: off)",
    )
    confirm_pool_radius: int = Field(
        default=1, ge=1, le=3, description="half-width (cells) of the confirm_pool_sweeps neighbourhood"
    )
    confirm_pool_min_range: float = Field(
        default=0.0,
        ge=0,
        le=20,
        description="confirm_pool_sweeps lifts only cells whose below-floor readings all came from at least this"
        " horizontal range (m) from the camera (0: any range)",
    )
    confirm_pool_height_tol: float = Field(
        default=0.0,
        ge=0,
        le=2,
        description="confirm_pool_sweeps pools only neighbours whose low filter mean lies within this of the cell's"
        " (m; one lower level, not scattered misreads; 0: any below-floor neighbour)",
    )
    confirm_pool_n: int = Field(
        default=0,
        ge=0,
        le=100,
        description="updates a cell confirm_pool_sweeps lifts counts as (0: confirm_count, full size); below it, only"
        " a confident reading reaches the lethal LLR",
    )
    confirm_pool_uncontradicted: bool = Field(
        default=False,
        description="confirm_pool_sweeps lifts only cells whose every frame's measurement was fused (none gated out)",
    )
    drop_max_range: float = Field(
        default=0.0,
        ge=0,
        le=20,
        description="horizontal range (m) of the floor crossings whose readings feed the drop-off height filter"
        " (the low filter's floor and below-floor readings, ray stretches and edge fill alike; 0: hazard.max_range)",
    )
    point_stride: int = Field(default=1, ge=1, le=8, description="readings from every n-th column of accepted pixels")
    ray_stride: int = Field(default=3, ge=1, le=32, description="missing-floor rays of every n-th below-floor point")
    ray_max_gap: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="sampled missing-floor rays lie at most this far apart across the view at their floor crossing"
        " (m): the stride of a point is min(ray_stride, floor(ray_max_gap fx_work / r0)) work columns (0: off, every"
        " ray_stride-th below-floor point in row order)",
    )
    filter: HeightFilterConfig = Field(default_factory=HeightFilterConfig, description="per-cell height filters")
    surfaces: SweepSurfacesConfig = Field(
        default_factory=SweepSurfacesConfig, description="slope (ramp) and overhang tests (cues/sweep_surfaces.py)"
    )


class MultiBaselineSweepConfig(CueConfig):
    """Parameters of the multi-baseline sweep (lengths in m, costs in normalised-intensity units)."""

    heights: tuple[float, ...] = Field(
        default=DEFAULT_HEIGHTS, min_length=4, max_length=48, description="hypothesis plane heights in base (m)"
    )
    keyframes: KeyframeConfig = Field(default_factory=KeyframeConfig, description="keyframes by baseline")
    min_references: int = Field(default=2, ge=1, le=8, description="least keyframes for a sweep")
    work_size: tuple[int, int] = Field(
        default=(200, 240), description="work image size (w, h) px, at most the input's (fixed cost at any input)"
    )
    work_row_scale: float | None = Field(
        default=None,
        gt=0,
        le=1,
        description="work rows = this x the input's rows, in place of work_size's height (None: work_size's)",
    )
    norm_window: tuple[int, int] = Field(default=(5, 9), description="local normalisation box (w, h), odd px")
    cost_window: tuple[int, int] = Field(default=(5, 7), description="cost box (w, h), odd px")
    shiftable_window: tuple[int, int] = Field(
        default=(3, 5), description="min of the box costs over this neighbourhood (w, h), odd px; (1, 1): off"
    )
    texture_floor: float = Field(default=1.0, gt=0, le=50, description="added to the local std (grey levels)")
    truncation: float = Field(default=2.0, gt=0, le=10, description="per-pixel cost cap (normalised units)")
    max_cost: float = Field(default=0.7, gt=0, le=5, description="best cost above this = no match")
    rel_cost: float = Field(default=1.2, ge=0, le=20, description="best cost above this x frame median = no match")
    min_margin: float = Field(default=0.06, ge=0, le=3, description="least cost gap to non-adjacent planes")
    uniqueness: float = Field(default=0.85, gt=0, le=1, description="best cost must be <= this x the rival's")
    min_epipolar_gradient: float = Field(
        default=0.5, ge=0, le=100, description="least mean |gradient . epipolar direction| (grey/px)"
    )
    texture_reference_grey: float = Field(
        default=0.0,
        ge=0,
        le=255,
        description="with > 0, the texture threshold scales with the region's mean grey level g:"
        " min_epipolar_gradient x clip(g / this, texture_min_scale, 1) (a dim room's texture has a"
        " proportionally smaller gradient); 0: off",
    )
    texture_min_scale: float = Field(
        default=0.6, gt=0, le=1, description="least factor texture_reference_grey may put on the texture threshold"
    )
    min_local_std: float = Field(
        default=0.0,
        ge=0,
        le=50,
        description="with > 0, a pixel is matched only where the grey levels' std over the norm_window box is at"
        " least this (grey levels): a texture of one or two 8-bit steps (a dark carpet) is the quantisation's"
        " staircase, which the normalisation stretches to full contrast and which matches at wrong planes"
        " (BENCHMARKS.md 'Carpet misreads in 1003, session 8'); 0: off",
    )
    texture_block: int = Field(
        default=0,
        ge=0,
        le=64,
        description="with > 0, the input's compression block size (px, 8 for JPEG): a pixel is also matched only"
        " where its epipolar gradient without the grey differences that straddle a block boundary (box mean of"
        " the off-grid ones) reaches texture_block_scale x the texture threshold: a texture that is only the"
        " JPEG block grid is fixed to the image and matches at wrong planes (BENCHMARKS.md 'JPEG block gate,"
        " session 8'); 0: off",
    )
    texture_block_scale: float = Field(
        default=1.0, gt=0, le=10, description="factor on the texture threshold for texture_block's off-grid gradient"
    )
    subplane: Literal["parabola", "equiangular", "none"] = Field(
        default="equiangular",
        description="sub-plane refinement in inverse distance: equiangular (V fit, for L1 costs), parabola or none"
        " (equiangular since session 4: less biased on train, BENCHMARKS.md 'Sub-plane refinement, session 4')",
    )
    cost_noise: float = Field(default=0.01, gt=0, le=1, description="cost std for the height uncertainty")
    max_sigma_height: float = Field(default=0.15, gt=0, le=2, description="less certain readings are dropped (m)")
    camera_clearance: float = Field(default=0.1, gt=0, le=1, description="planes this near the camera are skipped")
    band_q_step: float = Field(
        default=0.0,
        ge=0,
        le=50,
        description="most inverse-distance gap (1/m) between band planes from band_fill_from up to a plane at"
        " camera height - camera_clearance (0: the heights as given)",
    )
    band_fill_from: float = Field(
        default=0.3, ge=0, le=3, description="lowest height (m) whose plane gaps band_q_step fills"
    )
    band_fill_to: float = Field(
        default=1.1,
        ge=0,
        le=3,
        description="the filled band's top plane: min(this, camera height - camera_clearance) (m)",
    )
    above_top: float = Field(
        default=0.0,
        ge=0,
        le=3,
        description="highest plane above the camera (m, at most hazard.band_max): planes from camera height +"
        " camera_clearance up to it swept on the rows above the horizon, read as undersides (0: none)",
    )
    above_q_step: float = Field(
        default=1.0, gt=0, le=50, description="most inverse-distance gap (1/m) between the planes above the camera"
    )
    above_footprint_sigma: float = Field(
        default=0.0,
        ge=0,
        le=5,
        description="most footprint std (m) of an underside reading above the camera (0: the band's limit);"
        " a top 0.15 m above the camera seen 2 m away has sigma_r >= 2 x 0.02 / 0.15 = 0.27 m from height_noise alone",
    )
    evidence: MultiBaselineEvidenceConfig = Field(
        default_factory=MultiBaselineEvidenceConfig, description="height filters -> LLRs"
    )
    floor_plane: FloorPlaneConfig = Field(
        default_factory=FloorPlaneConfig, description="heights above the floor of the averaged base attitude"
    )

    @field_validator("heights")
    @classmethod
    def _sorted(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(b <= a for a, b in itertools.pairwise(v)):
            raise ValueError("heights must be strictly increasing")
        return v

    @field_validator("norm_window", "cost_window", "shiftable_window")
    @classmethod
    def _odd_box(cls, v: tuple[int, int]) -> tuple[int, int]:
        if any(s < 1 or s > 31 or s % 2 == 0 for s in v):
            raise ValueError("windows must be two odd sizes in [1, 31]")
        return v

    @field_validator("work_size")
    @classmethod
    def _size(cls, v: tuple[int, int]) -> tuple[int, int]:
        if any(not 32 <= n <= 2000 for n in v):
            raise ValueError("work_size must be two sizes in [32, 2000] px")
        return v

    @model_validator(mode="after")
    def _check(self) -> MultiBaselineSweepConfig:
        tau = self.evidence.floor_tolerance
        if not any(h < -tau for h in self.heights):
            raise ValueError("heights need at least one plane below -evidence.floor_tolerance")
        if not any(abs(h) <= tau for h in self.heights):
            raise ValueError("heights need a floor plane (|h| <= evidence.floor_tolerance)")
        if self.min_references > len(self.keyframes.targets):
            raise ValueError("min_references exceeds the number of keyframe targets")
        return self


@dataclass(frozen=True)
class SweepVolume:
    """Per-pixel outcome of one multi-baseline sweep on the work region of interest.

    Attributes
    ----------
    row0 : int
        Work-image row of the region's first row.
    height, sigma_h : ndarray, shape (rows, w), float64
        Refined height in base (m) and its std (m); NaN where not accepted.
    best : ndarray of int, shape (rows, w)
        Index of the best plane into the plane list used (-1: none).
    cost : ndarray, shape (k, rows, w), uint16
        Box-summed cost per plane; times ``unit`` = mean cost in normalised units.
    unit : float
    accepted : ndarray of bool, shape (rows, w)
    textured : ndarray of bool, shape (rows, w), or None
        Pixels with enough gradient along the epipolar direction (None: not recorded).
    """

    row0: int
    height: FloatArray
    sigma_h: FloatArray
    best: NDArray[np.intp]
    cost: NDArray[np.uint16]
    unit: float
    accepted: NDArray[np.bool_]
    textured: NDArray[np.bool_] | None = None


def work_camera(camera: PinholeCamera, scale: tuple[float, float]) -> PinholeCamera:
    """Intrinsics of the image resized by (sx, sy) (pixel-centre convention)."""
    sx, sy = scale
    w = max(8, round(camera.width * sx))
    h = max(8, round(camera.height * sy))
    sx, sy = w / camera.width, h / camera.height
    return PinholeCamera(
        fx=camera.fx * sx,
        fy=camera.fy * sy,
        cx=(camera.cx + 0.5) * sx - 0.5,
        cy=(camera.cy + 0.5) * sy - 0.5,
        width=w,
        height=h,
    )


def work_scale(config: MultiBaselineSweepConfig, width: int, height: int) -> tuple[float, float]:
    """Resize factors (sx, sy) from an input image of ``width`` x ``height`` px to the work image.

    Columns: ``sx = min(1, w_work / width)`` with ``w_work`` = ``work_size``'s width. Rows: with
    ``work_row_scale`` None, ``sy = min(1, h_work / height)`` (``work_size``'s height, the same
    work rows at any input); otherwise ``sy = work_row_scale`` (the same share of the input's
    rows, so a taller input keeps more work rows, at most 2000).
    """
    sx = min(1.0, config.work_size[0] / width)
    if config.work_row_scale is None:
        return sx, min(1.0, config.work_size[1] / height)
    return sx, min(config.work_row_scale, 2000.0 / height)


#: grey levels of the quantised normalised image per normalised unit (``u8 = 128 + QUANT g_n``)
QUANT = 40.0


def normalize(
    gray: NDArray[np.uint8], size: tuple[int, int], window: tuple[int, int], floor: float
) -> tuple[F32, NDArray[np.uint8]]:
    """Resized grey image (float32, grey levels) and its quantised local normalisation.

    ``g_n = (g - mean) / (std + floor)`` over a ``window`` box; returned as
    ``u8 = clip(128 + QUANT g_n, 0, 255)`` (uint8 warps and differences are several times
    faster than float ones; one grey level is 1/QUANT = 0.025 normalised units).
    """
    if (gray.shape[1], gray.shape[0]) != size:
        gray = np.asarray(cv2.resize(gray, size, interpolation=cv2.INTER_AREA), np.uint8)
    g = gray.astype(np.float32)
    mu = cv2.boxFilter(g, -1, window, borderType=cv2.BORDER_REFLECT)
    sq = cv2.boxFilter(g * g, -1, window, borderType=cv2.BORDER_REFLECT)
    # std = sqrt(E[g^2] - E[g]^2);  g_n = (g - mean) / (std + floor)
    std = np.sqrt(np.maximum(sq - mu * mu, 0.0))
    gn = (g - mu) / (std + floor)
    return g, np.clip(128.0 + QUANT * gn + 0.5, 0, 255).astype(np.uint8)


def local_std(gray: F32, window: tuple[int, int]) -> F32:
    """Std of the grey levels over a ``window`` (w, h) box around each pixel, shape of ``gray`` (h, w), grey levels.

    The same box statistics as :func:`normalize`'s denominator (without its floor).
    """
    mu = cv2.boxFilter(gray, -1, window, borderType=cv2.BORDER_REFLECT)
    sq = cv2.boxFilter(gray * gray, -1, window, borderType=cv2.BORDER_REFLECT)
    # std = sqrt(E[g^2] - E[g]^2)
    return np.asarray(np.sqrt(np.maximum(sq - mu * mu, 0.0)), np.float32)


def plane_homography(K: FloatArray, refcam_T_cam: FloatArray, n_cam: FloatArray, d: float) -> FloatArray:
    """Homography (3, 3) from current to keyframe pixels for the plane ``n^T X = d`` (current camera)."""
    R = refcam_T_cam[:3, :3]
    t = refcam_T_cam[:3, 3]
    # X_ref = R X + t = (R + t n^T / d) X on the plane  =>  H = K (R + t n^T / d) K^-1
    K_inv = np.array([[1.0 / K[0, 0], 0.0, -K[0, 2] / K[0, 0]], [0.0, 1.0 / K[1, 1], -K[1, 2] / K[1, 1]], [0, 0, 1.0]])
    H = K @ (R + np.outer(t, n_cam) / d) @ K_inv
    return np.asarray(H / H[2, 2], np.float64)


def plane_homographies(K: FloatArray, refcam_T_cam: FloatArray, n_cam: FloatArray, d: FloatArray) -> FloatArray:
    """:func:`plane_homography` for several planes at once: shape (n, 3, 3), one per offset ``d`` (n,).

    The same operations element by element (a batched matmul is one 3x3 product per plane), so
    each matrix equals ``plane_homography(K, refcam_T_cam, n_cam, d[i])`` bit for bit.
    """
    R = refcam_T_cam[:3, :3]
    t = refcam_T_cam[:3, 3]
    # H_i = K (R + t n^T / d_i) K^-1, normalised by H_i[2, 2]
    K_inv = np.array([[1.0 / K[0, 0], 0.0, -K[0, 2] / K[0, 0]], [0.0, 1.0 / K[1, 1], -K[1, 2] / K[1, 1]], [0, 0, 1.0]])
    H = K @ (R + np.outer(t, n_cam) / np.asarray(d, np.float64)[:, None, None]) @ K_inv
    return np.asarray(H / H[:, 2:3, 2:3], np.float64)


def epipolar_gradient(gray: F32, camera: PinholeCamera, refcam_T_cam: FloatArray, window: tuple[int, int]) -> F32:
    """Box mean of ``|grad g . e|`` (grey levels per px), e = unit direction from the epipole.

    The epipole is the keyframe's camera centre seen from the current camera,
    ``C = -R^T t`` for ``(R, t) = refcam_T_cam``, ``e = K C``; at infinity (sideways motion)
    the direction is the same everywhere.
    """
    gx = np.asarray(cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3, scale=0.125), np.float32)
    gy = np.asarray(cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3, scale=0.125), np.float32)
    return _epipolar_box_mean(gx, gy, camera, refcam_T_cam, window)


def block_grid_weights(source_x: F32, source_y: F32, block: int, source_scale: tuple[float, float]) -> tuple[F32, F32]:
    """Weights of the work image's forward grey differences: 0 where one straddles a source block boundary, else 1.

    Parameters
    ----------
    source_x, source_y : ndarray of float32, shape (h, w)
        Each work pixel's centre in the (distorted) input image, px (pixel-centre convention).
    block : int
        The input's compression block size (px); boundaries lie at ``u = block k - 0.5``.
    source_scale : tuple of float
        (sx, sy): work px per input px; a work pixel covers ``1 / s`` input px.

    Returns
    -------
    wx : ndarray of float32, shape (h, w - 1)
        Weight of ``g[:, u + 1] - g[:, u]``.
    wy : ndarray of float32, shape (h - 1, w)
        Weight of ``g[v + 1] - g[v]``.

    Notes
    -----
    The difference of two work pixels at input coordinates ``a < b`` reads the input over
    ``(a - r, b + r)``, ``r = 1 / (2 s)`` (half a work pixel in input px); it straddles a boundary
    if one lies strictly inside (0.05 px of slack for the float coordinates):
    ``floor((b + r - 0.05 + 0.5) / B) > floor((a - r + 0.05 + 0.5) / B)``. Along an axis whose block
    is under 2 work px (``B s < 2``) every difference straddles one: that axis keeps weight 1.
    """

    def off_grid(a: F32, b: F32, s: float) -> F32:
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        r = 0.5 / s
        # a boundary u = B k - 0.5 inside (lo - r, hi + r)
        k_hi = np.floor((hi + r - 0.05 + 0.5) / block)
        k_lo = np.floor((lo - r + 0.05 + 0.5) / block)
        return np.asarray(k_hi <= k_lo, np.float32)

    sx, sy = source_scale
    wx = off_grid(source_x[:, :-1], source_x[:, 1:], sx)
    wy = off_grid(source_y[:-1], source_y[1:], sy)
    # a block under 2 work px (block x s < 2: 1280 -> 200 columns) has no difference inside it: that axis is not gated
    if block * sx < 2.0:
        wx = np.ones_like(wx)
    if block * sy < 2.0:
        wy = np.ones_like(wy)
    return wx, wy


def off_grid_epipolar_gradient(
    gray: F32,
    weights: tuple[F32, F32],
    camera: PinholeCamera,
    refcam_T_cam: FloatArray,
    window: tuple[int, int],
) -> F32:
    """:func:`epipolar_gradient` from the grey differences that do not straddle a block boundary.

    Per pixel, ``g_x`` is the weighted mean of its two forward differences (left, right) with
    :func:`block_grid_weights`' ``wx`` (0 if both straddle one), likewise ``g_y``:

        g_x(u) = (w(u-1) d(u-1) + w(u) d(u)) / max(w(u-1) + w(u), 1),  d(u) = g(u+1) - g(u)

    then ``|g . e|`` (grey levels per px) is box-averaged over ``window`` as there.
    """
    wx, wy = weights
    h, w = gray.shape
    dx = (gray[:, 1:] - gray[:, :-1]) * wx
    dy = (gray[1:] - gray[:-1]) * wy
    sx = np.zeros((h, w), np.float32)
    nx = np.zeros((h, w), np.float32)
    sx[:, 1:] += dx
    sx[:, :-1] += dx
    nx[:, 1:] += wx
    nx[:, :-1] += wx
    sy = np.zeros((h, w), np.float32)
    ny = np.zeros((h, w), np.float32)
    sy[1:] += dy
    sy[:-1] += dy
    ny[1:] += wy
    ny[:-1] += wy
    gx = np.asarray(sx / np.maximum(nx, 1.0), np.float32)
    gy = np.asarray(sy / np.maximum(ny, 1.0), np.float32)
    return _epipolar_box_mean(gx, gy, camera, refcam_T_cam, window)


def _epipolar_box_mean(
    gx: F32, gy: F32, camera: PinholeCamera, refcam_T_cam: FloatArray, window: tuple[int, int]
) -> F32:
    """Box mean over ``window`` of ``|(gx, gy) . e|``, e the unit direction from the epipole (see epipolar_gradient)."""
    h, w = gx.shape
    R = refcam_T_cam[:3, :3]
    t = refcam_T_cam[:3, 3]
    C = -R.T @ t
    e = camera.K @ C
    if abs(e[2]) > 1e-9 * max(1.0, float(np.linalg.norm(e))):
        ex, ey = float(e[0] / e[2]), float(e[1] / e[2])
        # pixel coordinates as a row (1, w) and a column (h, 1): the products below broadcast to (h, w)
        dx = np.arange(w, dtype=np.float32)[None, :] - ex
        dy = np.arange(h, dtype=np.float32)[:, None] - ey
    else:
        dx = np.full((h, w), float(e[0]), np.float32)
        dy = np.full((h, w), float(e[1]), np.float32)
    norm = np.sqrt(dx * dx + dy * dy) + 1e-6
    g = np.abs(gx * dx + gy * dy) / norm
    return np.asarray(cv2.boxFilter(g.astype(np.float32), -1, window), np.float32)


def camera_planes(
    heights: tuple[float, ...],
    camera_height: float,
    clearance: float,
    fill_from: float,
    fill_to: float,
    q_step: float,
) -> tuple[float, ...]:
    """The sweep's plane heights for a camera at ``camera_height`` (m, above the base's floor).

    The given ``heights`` below ``c - clearance`` (``c`` the camera height). With ``q_step > 0``
    the band is filled up to the camera: a plane at ``h_top = min(fill_to, c - clearance)`` is added, and every
    gap between consecutive planes at or above ``fill_from`` (with the highest plane below it as
    the gap's lower node) wider than ``q_step`` in the sweep parameter ``q = 1 / (c - h)`` (1/m) is
    split evenly in ``q``:

        q_j = q_a + j (q_b - q_a) / n,  n = ceil((q_b - q_a) / q_step),  h_j = c - 1 / q_j

    Image parallax is close to linear in ``q``, so an even ``q`` step is an even pixel step along
    every ray; fixed heights sample a top 0.1-0.3 m under the camera (a 0.66 m table under a
    0.81 m camera) by one plane or none, and a reading whose best plane is the highest is dropped.

    Parameters
    ----------
    heights : tuple of float
        Configured plane heights (m), strictly increasing.
    camera_height, clearance, fill_from, fill_to : float
        Camera height above the floor, the least plane-to-camera distance, the lowest height
        whose gaps are filled, the highest filled plane (m).
    q_step : float
        Largest gap in ``q`` (1/m); 0 keeps ``heights`` below ``c - clearance`` as they are.

    Returns
    -------
    tuple of float
        Strictly increasing plane heights (m), all below ``c - clearance`` (the added top
        plane at most at it).
    """
    c = camera_height
    kept = [h for h in heights if h < c - clearance]
    h_top = min(fill_to, c - clearance)
    if q_step <= 0 or h_top <= fill_from:
        return tuple(kept)
    below = [h for h in kept if h < fill_from]
    nodes = ([below[-1]] if below else []) + [h for h in kept if fill_from <= h <= h_top]
    if not nodes or h_top - nodes[-1] > 1e-3:
        nodes.append(h_top)
    out = set(kept) | set(nodes)
    for a, b in itertools.pairwise(nodes):
        qa, qb = 1.0 / (c - a), 1.0 / (c - b)
        n = math.ceil((qb - qa) / q_step - 1e-9)
        for j in range(1, n):
            # q_j = q_a + j (q_b - q_a) / n;  h_j = c - 1 / q_j
            out.add(c - 1.0 / (qa + j * (qb - qa) / n))
    return tuple(sorted(out))


def above_planes(camera_height: float, clearance: float, top: float, q_step: float) -> tuple[float, ...]:
    """Plane heights above the camera (m, above the base's floor), evenly spaced in ``q = 1 / (c - h)``.

    From ``h_0 = c + clearance`` up to ``top`` (``c`` the camera height); ``q`` is negative above
    the camera and rises toward 0 (the horizon) with the height:

        q_j = q_0 + j (q_n - q_0) / n,  n = ceil((q_n - q_0) / q_step),  h_j = c - 1 / q_j

    A plane above the camera is seen from below on the rows above the horizon: a table top's or
    shelf board's underside (train 1026, 1056: tops above a 0.75-0.94 m camera).

    Guard planes continue the sequence beyond ``top`` toward the horizon (``q_j`` for ``j > n`` while
    ``q_j <= -0.25`` /m, i.e. up to 4 m above the camera, then one at ``q = -0.1`` /m, 10 m): the
    ceiling and far walls (``q`` near 0) find their minimum there, beyond the band (dropped by the
    height filter, or as a last plane), instead of being refined onto the band's highest planes
    (cafe_1: walls and ceiling 2-3 m high, 3.5-8 m away read 1.1-1.4 m high 0.3-1.7 m away without them).

    Parameters
    ----------
    camera_height, clearance, top : float
        Camera height, the least plane-to-camera distance, the highest plane (m).
    q_step : float
        Largest gap in ``q`` (1/m), > 0.

    Returns
    -------
    tuple of float
        Strictly increasing heights (m), the band's planes then the guard planes; empty when
        ``top <= c + clearance``.
    """
    c = camera_height
    h0 = c + clearance
    if top <= h0:
        return ()
    q0, qn = 1.0 / (c - h0), 1.0 / (c - top)
    n = max(1, math.ceil((qn - q0) / q_step - 1e-9))
    dq = (qn - q0) / n
    # q_j = q_0 + j (q_n - q_0) / n;  h_j = c - 1 / q_j
    qs = [q0 + j * dq for j in range(n + 1)]
    while qs[-1] + dq <= -0.25:
        qs.append(qs[-1] + dq)
    if qs[-1] < -0.1 - 0.25 * dq:
        qs.append(-0.1)
    return tuple(c - 1.0 / q for q in qs)


def refine_subplane(
    cm: FloatArray,
    cb: FloatArray,
    cp: FloatArray,
    q0: FloatArray,
    q1: FloatArray,
    q2: FloatArray,
    method: str,
    cost_noise: float,
) -> tuple[FloatArray, FloatArray]:
    """Sub-plane minimum of a cost sampled at three (unevenly spaced) inverse distances.

    ``cb`` is the least of ``cm, cb, cp`` at ``q0 < q1 < q2``. Returns ``(q*, sigma_q)``. For every
    method ``sigma_q = sqrt(cost_noise / a)`` with ``a`` the leading coefficient of the parabola
    through the three points: the half width of the ``q`` interval where that parabola stays within
    ``cost_noise`` of its minimum (NaN where ``a <= 0``). The curve's sharpness and the plane
    spacing set the uncertainty; the method only places the estimate. On train this std is about
    calibrated for both estimators (median |error| / sigma 0.5-1.1, BENCHMARKS.md "Sub-plane
    refinement, session 4"); the V's own width ``cost_noise / s`` read 3-4x too small there, and
    its noise propagation (``~ 0.7 sigma_cost / s``) would need a separately calibrated cost std.

    - ``parabola``: vertex of the parabola. Biased toward ``q1`` for V-shaped (L1) costs.
    - ``equiangular``: symmetric V (equal and opposite slopes) through the three points
      (Shimizu & Okutomi 2005). The V's slope ``s`` is the larger of the two secant slopes
      (the secant on the side holding the minimum is flatter); the minimum lies on that flatter
      side, where the line of slope ``s`` through the outer point meets the other line.
      Exact for a V cost at any spacing, and at the nodes.
    - ``none``: ``q* = q1``.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        gl, gr = q1 - q0, q2 - q1
        s01 = (cb - cm) / gl  # <= 0
        s12 = (cp - cb) / gr  # >= 0
        # parabola: curvature a = (s12 - s01) / (q2 - q0); vertex where s01 + a (2 q - q0 - q1) = 0
        a = (s12 - s01) / (q2 - q0)
        sig_q = np.sqrt(cost_noise / np.where(a > 0, a, np.nan))
        if method == "none":
            return np.broadcast_to(np.asarray(q1, np.float64), sig_q.shape).copy(), sig_q
        if method == "parabola":
            return np.clip(0.5 * (q0 + q1) - s01 / (2.0 * a), q0, q2), sig_q
        # V of slope s = max(-s01, s12). Minimum toward q2 (-s01 >= s12): the line cb - s (q - q1)
        # meets cp + s (q - q2) at q1 + (s - s12) (q2 - q1) / (2 s); toward q0 (mirror):
        # q1 - (s + s01) (q1 - q0) / (2 s). Both are q1 + (-s01 - s12) gap / (2 s), gap on the flatter side;
        # with cb the least cost the step is at most half that gap (no clip needed)
        right = -s01 >= s12
        s = np.where(right, -s01, s12)
        return q1 + (-s01 - s12) * np.where(right, gr, gl) / (2.0 * s), sig_q


def decide_planes(
    flat_vol: NDArray[np.uint16],
    heights: tuple[float, ...],
    configured_heights: tuple[float, ...],
    fill_from: float,
    need: NDArray[np.bool_] | None = None,
    decided: tuple[NDArray[np.intp], NDArray[np.uint16], NDArray[np.uint16]] | None = None,
) -> tuple[
    NDArray[np.intp],
    NDArray[np.uint16],
    NDArray[np.uint16],
    NDArray[np.intp],
    NDArray[np.intp],
    NDArray[np.bool_],
    NDArray[np.uint16],
]:
    """Best plane, its cost, the rival cost and the refinement neighbours of every pixel.

    Without filled band planes (every plane in ``heights`` is configured) this is
    :func:`best_and_rival` with the neighbours ``k* -+ 1``. With them (``band_q_step``), the
    filled planes only sample the band finer: a pixel whose best *configured* plane lies below
    ``fill_from`` (floor, below-floor and low readings) is decided by the configured planes alone
    (best, rival ``|k - k*| >= 2`` configured planes, configured neighbours), the others by all
    planes; the costs for the frame's ``rel_cost`` median are the configured planes' best costs.

    Parameters
    ----------
    flat_vol : ndarray of uint16, shape (k, N)
        Cost of every plane at every pixel.
    heights : tuple of float
        The plane heights of ``flat_vol`` (m), increasing.
    configured_heights : tuple of float
        The configured heights (``MultiBaselineSweepConfig.heights``, m).
    fill_from : float
        ``band_fill_from`` (m).
    need : ndarray of bool, shape (N,), optional
        The pixels whose decision can matter (the sweep passes the textured ones: no other pixel is
        accepted). Only those not decided by the configured planes are decided by all planes; the
        rest keep the configured planes' decision, so the filled planes' costs need to be valid only
        there (:func:`multibaseline_sweep` evaluates them on the rows that hold such pixels). None:
        every pixel.
    decided : (kb, c1, c2) of :func:`best_and_rival` over the configured planes, optional
        Given when the caller has it already (the same values are computed otherwise).

    Returns
    -------
    kb, c1, c2, k_lo, k_hi, interior, c1_med : ndarray, shape (N,)
        Best plane index into ``heights``, its cost, the rival cost (65535: none), the indices of
        the planes below / above it for the refinement, whether both exist, and the best costs the
        frame's median is taken of.
    """
    n_k = flat_vol.shape[0]
    h = np.asarray(heights, np.float64)
    k_cfg = configured_planes(heights, configured_heights)
    if k_cfg is None:
        kb, c1_raw, c2_raw = best_and_rival(flat_vol)
        return kb, c1_raw, c2_raw, kb - 1, kb + 1, (kb > 0) & (kb < n_k - 1), c1_raw
    kb_o, c1o_raw, c2o_raw = best_and_rival(np.ascontiguousarray(flat_vol[k_cfg])) if decided is None else decided
    n_o = k_cfg.size
    # the configured planes' decision everywhere (per configured best: lookup tables of its plane, neighbours,
    # interior and band flag), then all planes' where the best configured plane is in the band
    j = np.arange(n_o)
    kb = np.take(k_cfg, kb_o)
    c1_raw, c2_raw = c1o_raw.copy(), c2o_raw.copy()
    k_lo = np.take(k_cfg[np.maximum(j - 1, 0)], kb_o)
    k_hi = np.take(k_cfg[np.minimum(j + 1, n_o - 1)], kb_o)
    interior = np.take((j > 0) & (j < n_o - 1), kb_o)
    high = np.take(h[k_cfg] >= fill_from, kb_o)
    px = np.flatnonzero(high if need is None else high & need)
    if px.size:
        kb_a, c1_a, c2_a = best_and_rival(np.take(flat_vol, px, axis=1))
        kb[px], c1_raw[px], c2_raw[px] = kb_a, c1_a, c2_a
        k_lo[px], k_hi[px] = kb_a - 1, kb_a + 1
        interior[px] = (kb_a > 0) & (kb_a < n_k - 1)
    return kb, c1_raw, c2_raw, k_lo, k_hi, interior, c1o_raw


def configured_planes(heights: tuple[float, ...], configured_heights: tuple[float, ...]) -> NDArray[np.intp] | None:
    """Indices into ``heights`` of the configured planes when band planes were filled in among them.

    None when every plane is configured, or fewer than 3 are (then all planes are treated alike:
    :func:`decide_planes` needs a configured best, rival and neighbours).
    """
    configured = np.isin(np.asarray(heights, np.float64), np.asarray(configured_heights, np.float64))
    if configured.all() or configured.sum() < 3:
        return None
    return np.flatnonzero(configured)


def row_runs(rows: NDArray[np.bool_], reach: int) -> list[tuple[int, int]]:
    """Runs ``[a, b)`` from a marked row to a marked row, every marked row in one.

    Consecutive marked rows at most ``2 reach + 1`` apart share a run: the sweep computes each
    run with ``reach`` rows more on both sides, and two such extended runs would overlap.

    Parameters
    ----------
    rows : ndarray of bool, shape (n,)
    reach : int
        Rows (>= 0).

    Returns
    -------
    list of (int, int)
        Increasing, disjoint runs within ``[0, n)``; empty when no row is marked.
    """
    marked = np.flatnonzero(rows)
    if marked.size == 0:
        return []
    # a new run starts where more than 2 reach unmarked rows lie between two marked ones (the extensions do not touch)
    starts = np.flatnonzero(np.diff(marked) > 2 * reach + 1) + 1
    first = np.concatenate([[0], starts])
    last = np.concatenate([starts - 1, [marked.size - 1]])
    return [(int(marked[i]), int(marked[j]) + 1) for i, j in zip(first, last, strict=True)]


def best_and_rival(
    cost: NDArray[np.uint16],
) -> tuple[NDArray[np.intp], NDArray[np.uint16], NDArray[np.uint16]]:
    """Best plane per pixel, its cost, and the best rival cost at least two planes away.

    ``k* = argmin_k cost[k]`` (the first minimum on ties), ``c1 = cost[k*]`` and
    ``c2 = min_{|k - k*| >= 2} cost[k]`` (65535 where no plane is that far). Computed with running
    minima one contiguous plane at a time: ``lo[j] = min(cost[0..j])``, ``hi[j] = min(cost[j..])``,
    ``k*`` = the number of ``j < n_k - 1`` with ``lo[j] > c1``, ``c2 = min(lo[k* - 2], hi[k* + 2])``
    (the same values as an axis-0 argmin and blanking k* - 1..k* + 1, at ~1/5 of the time).

    Parameters
    ----------
    cost : ndarray, shape (n_k, n_px), uint16
        Cost per plane and pixel (not modified).

    Returns
    -------
    kb : ndarray of intp, shape (n_px,)
    c1, c2 : ndarray of uint16, shape (n_px,)
    """
    n_k, n_px = cost.shape
    top = np.iinfo(np.uint16).max
    lo, hi = running_minima(cost)
    c1 = lo[-1].copy()
    # k* < n_k: a uint8 count for up to 256 planes (the config allows 48), comparisons into one preallocated mask
    count = np.zeros(n_px, np.uint8 if n_k <= 256 else np.int32)
    gt = np.empty(n_px, bool)
    for k in range(n_k - 1):
        np.greater(lo[k], c1, out=gt)
        np.add(count, gt, out=count)
    kb = count.astype(np.intp)
    px = np.arange(n_px)
    left = np.where(kb >= 2, lo.reshape(-1)[np.maximum(kb - 2, 0) * n_px + px], top)
    right = np.where(kb <= n_k - 3, hi.reshape(-1)[np.minimum(kb + 2, n_k - 1) * n_px + px], top)
    return kb, c1, np.asarray(np.minimum(left, right), np.uint16)


def scaled_median(raw: NDArray[np.uint16], unit: float) -> float:
    """``np.median(raw * unit)`` of integer costs (float64), from their histogram instead of a float partition.

    ``x -> x unit`` (unit > 0) is monotone in floating point, so the k-th smallest scaled cost is the
    k-th smallest integer cost scaled; the middle one or two are then averaged as ``np.median`` does
    (``np.mean`` of the middle elements), so the value is the same bit for bit.

    Parameters
    ----------
    raw : ndarray of uint16, shape (N,), N >= 1
    unit : float
        Positive scale of one integer step.
    """
    n = raw.size
    cum = np.cumsum(np.bincount(raw))
    # the k-th smallest (0-based) is the first value whose cumulative count exceeds k
    ks = np.array([(n - 1) // 2, n // 2] if n % 2 == 0 else [n // 2])
    middle = np.searchsorted(cum, ks + 1).astype(np.float64) * unit
    return float(np.mean(middle))


def multibaseline_sweep(
    cur: NDArray[np.uint8],
    grad_ok: NDArray[np.bool_],
    refs: list[tuple[NDArray[np.uint8], FloatArray]],
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    heights: tuple[float, ...],
    row0: int,
    config: MultiBaselineSweepConfig,
    row1: int | None = None,
    configured: tuple[float, ...] | None = None,
) -> SweepVolume:
    """Best plane per pixel of the work region ``row0 <= rows < row1`` from several keyframes.

    Parameters
    ----------
    cur : ndarray, shape (h, w), uint8
        Quantised normalised current work image (:func:`normalize`).
    grad_ok : ndarray of bool, shape (h, w)
        Pixels with enough gradient along the epipolar direction.
    refs : list of (image, refcam_T_cam)
        Quantised normalised keyframe work images (h, w) and current camera into keyframe camera (4, 4).
    camera : PinholeCamera
        Work intrinsics.
    base_T_cam : ndarray, shape (4, 4)
    heights : tuple of float
        Plane heights (m), increasing, all below the camera, or all above it (:func:`above_planes`,
        seen on rows above the horizon; then no reading is put at the lowest plane as a deep one).
    row0 : int
        First work row of the region of interest.
    config : MultiBaselineSweepConfig
    row1 : int, optional
        The region's end row (exclusive; default the image's last row + 1).
    configured : tuple of float, optional
        The heights :func:`decide_planes` treats as configured (default ``config.heights``).

    Pixels a plane's warp takes outside a keyframe get the truncated (largest) cost for that
    keyframe: with forward motion current pixels map inward in earlier keyframes, so this
    happens only when turning, at the image sides.
    """
    h_img, w_img = cur.shape
    end = h_img if row1 is None else row1
    n_rows = end - row0
    K = camera.K
    c = float(base_T_cam[2, 3])
    n_cam = base_T_cam[2, :3].copy()
    shift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, float(row0)], [0.0, 0.0, 1.0]])
    cur_roi = np.ascontiguousarray(cur[row0:end])
    n_k = len(heights)
    n_refs = len(refs)
    trunc = min(255 // n_refs, round(config.truncation * QUANT))
    cw, ch = config.cost_window
    # cost in normalised units = box sum / (n_refs * box area * QUANT)
    unit = 1.0 / (n_refs * cw * ch * QUANT)
    vol = np.empty((n_k, n_rows, w_img), np.uint16)
    sw, sh = config.shiftable_window
    shiftable = np.ones((sh, sw), np.uint8) if sw * sh > 1 else None
    acc = np.empty((n_rows, w_img), np.uint8)
    d = np.empty((n_rows, w_img), np.uint8)
    warped = np.empty((n_rows, w_img), np.uint8)
    box = np.empty((n_rows, w_img), np.uint16)
    # every plane's homography of every keyframe at once (work-region rows: @ shift)
    offsets = np.asarray(heights, np.float64) - c
    homs_raw = [plane_homographies(K, refcam_T_cam, n_cam, offsets) for _, refcam_T_cam in refs]
    homs = [H @ shift for H in homs_raw]

    def plane_cost(k: int, a: int, b: int) -> None:
        """``vol[k, a:b]``: plane k's box-summed truncated cost on the region's rows ``a <= v < b``
        (the warps and filters on those rows alone; exact when no row within the filters' reach
        of ``a`` or ``b`` is needed, or ``a`` / ``b`` is the region's edge)."""
        m = b - a
        hs = homs if a == 0 else [H @ np.array([[1.0, 0, 0], [0, 1.0, row0 + a], [0, 0, 1.0]]) for H in homs_raw]
        acc_ab, d_ab, warped_ab, box_ab = acc[:m], d[:m], warped[:m], box[:m]
        acc_ab[:] = 0
        for (img, _), H_ref in zip(refs, hs, strict=True):
            cv2.warpPerspective(
                img,
                H_ref[k],
                (w_img, m),
                dst=warped_ab,
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=0,
            )
            # truncated absolute difference, summed over keyframes (Okutomi & Kanade)
            cv2.absdiff(cur_roi[a:b], warped_ab, dst=d_ab)
            cv2.min(d_ab, trunc, dst=d_ab)
            cv2.add(acc_ab, d_ab, dst=acc_ab)
        if shiftable is None:
            cv2.boxFilter(acc_ab, cv2.CV_16U, (cw, ch), dst=vol[k, a:b], normalize=False, borderType=cv2.BORDER_REFLECT)
            return
        cv2.boxFilter(acc_ab, cv2.CV_16U, (cw, ch), dst=box_ab, normalize=False, borderType=cv2.BORDER_REFLECT)
        # shiftable windows: the best of the windows that contain the pixel (keeps a window from
        # straddling a depth edge, so foreground heights do not spread onto the background)
        cv2.erode(box_ab, shiftable, dst=vol[k, a:b])

    n_px = n_rows * w_img
    flat_vol = vol.reshape(n_k, n_px)
    tex = grad_ok[row0:end].reshape(-1)
    configured_h = config.heights if configured is None else configured
    k_cfg = configured_planes(heights, configured_h)
    decided = None
    if k_cfg is None:
        for k in range(n_k):
            plane_cost(k, 0, n_rows)
    else:
        # filled band planes: the configured planes first; the filled ones only on the rows (with the
        # filters' reach) holding a textured pixel whose best configured plane is in the band: no
        # other pixel is decided by them (decide_planes)
        for k in k_cfg:
            plane_cost(int(k), 0, n_rows)
        decided = best_and_rival(np.ascontiguousarray(flat_vol[k_cfg]))
        h_cfg = np.asarray(heights, np.float64)[k_cfg]
        band_px = (h_cfg[decided[0]] >= config.band_fill_from) & tex
        k_fill = np.setdiff1d(np.arange(n_k), k_cfg)
        vol[k_fill] = np.iinfo(np.uint16).max
        reach = ch // 2 + (sh // 2 if shiftable is not None else 0)
        band_rows: NDArray[np.bool_] = np.asarray(band_px.reshape(n_rows, w_img).any(axis=1), bool)
        for a, b in row_runs(band_rows, reach):
            # the rows a..b plus the reach on both sides, of which a..b are exact
            a_ext, b_ext = max(0, a - reach), min(n_rows, b + reach)
            for k in k_fill:
                plane_cost(int(k), a_ext, b_ext)
                # the reach rows outside a..b were filtered without their outer neighbours: not valid
                vol[k, a_ext:a] = np.iinfo(np.uint16).max
                vol[k, b:b_ext] = np.iinfo(np.uint16).max
    kb, c1_raw, c2_raw, k_lo, k_hi, interior, c1_med = decide_planes(
        flat_vol, heights, configured_h, config.band_fill_from, need=tex, decided=decided
    )
    top = np.iinfo(np.uint16).max
    c1 = c1_raw.astype(np.float64) * unit
    c2 = np.where(c2_raw == top, np.inf, c2_raw.astype(np.float64) * unit)
    thr = float(config.max_cost)
    if config.rel_cost > 0 and np.any(tex):
        # the frame's median best cost follows its noise level
        # (the configured planes' best costs when band planes are filled in: the threshold stays theirs)
        thr = min(thr, config.rel_cost * scaled_median(np.take(c1_med, np.flatnonzero(tex)), unit))
    # cheap tests first; the sub-plane refinement only where they pass
    passed = tex & (c1 <= thr) & ((c2 - c1) >= config.min_margin) & (c1 <= config.uniqueness * c2)
    cand = np.flatnonzero(passed & interior)
    # best at the lowest plane, rising toward the next: a surface at or below it (a deep stairwell).
    # It is reported at the lowest plane's height with the half gap to the next plane as its std.
    deep = np.flatnonzero(passed & (kb == 0) & (flat_vol[min(1, n_k - 1)] > c1_raw))
    if heights[0] > c:
        # planes above the camera: the lowest is the nearest to it, no deep surface lies beyond it
        deep = deep[:0]
    q = 1.0 / (c - np.asarray(heights, np.float64))
    kc, kl, kh = kb[cand], k_lo[cand], k_hi[cand]
    cb = c1[cand]
    # flat gathers (the same elements as flat_vol[kl, cand] and flat_vol[kh, cand], faster)
    cm = np.take(flat_vol, kl * n_px + cand).astype(np.float64) * unit
    cp = np.take(flat_vol, kh * n_px + cand).astype(np.float64) * unit
    q_star, sig_q = refine_subplane(cm, cb, cp, q[kl], q[kc], q[kh], config.subplane, config.cost_noise)
    with np.errstate(divide="ignore", invalid="ignore"):
        # h = c - 1/q  =>  sigma_h = sigma_q / q^2
        sig_h = sig_q / q_star**2
        h_star = c - 1.0 / q_star
        ok = np.isfinite(sig_h) & (sig_h <= config.max_sigma_height)
    height = np.full(n_px, np.nan)
    sigma_h = np.full(n_px, np.nan)
    height[cand[ok]] = h_star[ok]
    sigma_h[cand[ok]] = sig_h[ok]
    height[deep] = heights[0]
    sigma_h[deep] = 0.5 * (heights[1] - heights[0])
    shape = (n_rows, w_img)
    return SweepVolume(
        row0=row0,
        height=height.reshape(shape),
        sigma_h=sigma_h.reshape(shape),
        best=kb.reshape(shape).astype(np.intp),
        cost=vol,
        unit=unit,
        accepted=np.isfinite(height).reshape(shape),
        textured=tex.reshape(shape),
    )


def next_floor_range(floor: NDArray[np.bool_], rng: FloatArray) -> FloatArray:
    """Per pixel, the footprint range (m) of the nearest floor pixel at or below it in its column.

    ``floor`` (h, w) marks floor pixels, ``rng`` (h, w) their footprint ranges; NaN where the
    column has no floor pixel at or below.
    """
    h, w = floor.shape
    idx = np.where(floor, np.arange(h)[:, None], h)
    # nearest floor row >= v: running minimum from the bottom of the column
    nxt = np.minimum.accumulate(idx[::-1], axis=0)[::-1]
    padded = np.vstack([np.where(floor, rng, np.nan), np.full((1, w), np.nan)])
    return np.asarray(np.take_along_axis(padded, nxt, axis=0), np.float64)


def fattened_floor(
    dropped: NDArray[np.bool_], below: NDArray[np.bool_], textured: NDArray[np.bool_], rows: int, reach: int
) -> NDArray[np.bool_]:
    """The first ``rows`` pixels (smallest rows) of the vertical runs of ``dropped`` (h, w) past a featureless gap.

    A run of floor readings that the lip guard dropped is the cost window's fattening of the
    floor past a lip where the lower level beyond it has no texture to match: the pixel ``reach``
    rows above the run (farther) is not ``textured`` and no ``below`` reading lies within
    ``reach`` rows above the run. Where the lower level is textured, the window resolves the lip (the
    heights blend from the lower level to the floor over a few rows) and the dropped readings
    are the true floor just before it: those runs are left out.
    """
    out = np.zeros(dropped.shape, bool)
    dv, du = np.nonzero(dropped)
    if dv.size == 0:
        return out
    # the tests at the dropped pixels only (binary searches per column, sweep_surfaces.nearest_rows_at_or_above).
    # The run containing a dropped pixel starts at the nearest run start at or above it; the last row
    # outside the run is the one before (-1: the run starts at row 0)
    starts = dropped.copy()
    starts[1:] &= ~dropped[:-1]
    last_out = nearest_rows_at_or_above(starts, dv, du) - 1
    top = np.maximum(last_out, 0)
    # nearest below-floor row at or above the run's top (-1: none)
    nb = nearest_rows_at_or_above(below, top, du)
    # texture is tested ``reach`` rows above the run: the lip's own contrast spreads over the
    # gradient box of the pixels right past it
    featureless = ~textured[np.maximum(last_out - reach + 1, 0), du]
    unbounded = (nb < 0) | (last_out - nb >= reach)
    keep = (dv - last_out <= rows) & (last_out >= 0) & unbounded & featureless
    out[dv[keep], du[keep]] = True
    return out


@dataclass(frozen=True)
class _KeyImage:
    """A keyframe's normalised work image."""

    normalized: NDArray[np.uint8]


class MultiBaselineSweepCue(Cue[MultiBaselineSweepConfig]):
    """Drop-off and overhang evidence from a multi-baseline horizontal-plane sweep and per-cell height filters."""

    name = "multibaseline_sweep"
    needs_motion = True

    def __init__(self, config: MultiBaselineSweepConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.cfg = config
        cam = setup.camera
        self.work = work_camera(cam, work_scale(config, cam.width, cam.height))
        self.size = (self.work.width, self.work.height)
        btc = setup.base_T_cam
        c = float(btc[2, 3])
        self.planes = camera_planes(
            config.heights, c, config.camera_clearance, config.band_fill_from, config.band_fill_to, config.band_q_step
        )
        if len(self.planes) < 4:
            raise ValueError(
                f"multibaseline_sweep: only {len(self.planes)} planes lie below the camera at {c:.2f} m "
                f"(camera_clearance {config.camera_clearance}); need at least 4"
            )
        self._plane_heights = np.asarray(self.planes, np.float64)
        # per plane: filled in by band_q_step within band_face_clearance of the camera, whose readings are no
        # solid faces for the face test (None: no such plane)
        filled = ~np.isin(self._plane_heights, np.asarray(config.heights, np.float64))
        filled &= c - self._plane_heights < config.evidence.band_face_clearance
        self._filled_plane: NDArray[np.bool_] | None = filled if filled.any() else None
        # lens distortion: the work image is undistorted onto the work pinhole (same K, no dist);
        # distortion acts on normalised coordinates, so the work-size K with the same coefficients
        # describes the downsized distorted image
        self._undistort: tuple[NDArray[np.int16], NDArray[np.uint16]] | None = None
        if cam.has_distortion:
            Kw = self.work.K
            m1, m2 = cv2.initUndistortRectifyMap(
                Kw, np.asarray(cam.dist, np.float64), None, Kw, self.size, cv2.CV_16SC2
            )
            self._undistort = (np.asarray(m1, np.int16), np.asarray(m2, np.uint16))
        self._block_weights: tuple[F32, F32] | None = None
        if config.texture_block > 0:
            # each work pixel's centre in the distorted work image, then in input px: u_in = (u_w + 0.5) / s - 0.5
            h, w = self.work.height, self.work.width
            if cam.has_distortion:
                fx, fy = cv2.initUndistortRectifyMap(
                    self.work.K, np.asarray(cam.dist, np.float64), None, self.work.K, self.size, cv2.CV_32FC1
                )
                ux, uy = np.asarray(fx, np.float32), np.asarray(fy, np.float32)
            else:
                ux = np.repeat(np.arange(w, dtype=np.float32)[None, :], h, 0)
                uy = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, 1)
            s_x, s_y = w / cam.width, h / cam.height
            src_x = np.asarray((ux + 0.5) / s_x - 0.5, np.float32)
            src_y = np.asarray((uy + 0.5) / s_y - 0.5, np.float32)
            self._block_weights = block_grid_weights(src_x, src_y, config.texture_block, (s_x, s_y))
        self.keyframes: KeyframeBuffer[_KeyImage] = KeyframeBuffer(config.keyframes, btc)
        wc = self.work
        vs, us = np.mgrid[0 : wc.height, 0 : wc.width].astype(np.float64)
        rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], axis=-1)
        self.rays_base = rays @ btc[:3, :3].T
        self._rays_z = np.ascontiguousarray(self.rays_base[..., 2])
        Dz = self.rays_base[..., 2]
        Dh = np.hypot(self.rays_base[..., 0], self.rays_base[..., 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            # horizontal range of the top plane's hit: r = (c - h_top) / (-D_z) |D_xy|
            r_top = np.where(Dz < -1e-9, (c - self.planes[-1]) / -Dz * Dh, np.inf)
        rows = np.flatnonzero((r_top <= setup.max_range).any(axis=1))
        self.row0 = int(rows[0]) if rows.size else wc.height
        # rows only the filled band planes reach within max_range (band_q_step): the configured planes' region
        # starts lower; above it only band readings (>= band_fill_from) count, as nothing else was read there
        cfg_top = max(h for h in config.heights if h < c - config.camera_clearance)
        with np.errstate(divide="ignore", invalid="ignore"):
            r_cfg = np.where(Dz < -1e-9, (c - cfg_top) / -Dz * Dh, np.inf)
        rows_cfg = np.flatnonzero((r_cfg <= setup.max_range).any(axis=1))
        self.row0_configured = int(rows_cfg[0]) if rows_cfg.size else wc.height
        # planes above the camera (above_top): swept on the rows above the horizon whose rays meet the lowest
        # of them within max_range, r = (h_0 - c) / D_z |D_xy|; fewer than 4 planes or no such row: none
        top_above = min(config.above_top, setup.band_max)
        self.planes_above = above_planes(c, config.camera_clearance, top_above, config.above_q_step)
        self.rows_above = 0
        if len(self.planes_above) >= 4:
            with np.errstate(divide="ignore", invalid="ignore"):
                r_lo = np.where(Dz > 1e-9, (self.planes_above[0] - c) / Dz * Dh, np.inf)
            rows_a = np.flatnonzero((r_lo <= setup.max_range).any(axis=1))
            # rows above the horizon are contiguous from the image's top (D_z falls row by row)
            self.rows_above = int(rows_a[-1]) + 1 if rows_a.size else 0
        self.last_above: SweepVolume | None = None
        # pose-independent per-pixel terms of the work region's rays (rows >= row0), made once:
        # |D_xy| and the azimuth atan2(D_y, D_x) (the same expressions the evidence stages evaluated per sweep)
        region = self.rays_base[self.row0 :]
        self._region_rays_h: FloatArray = np.asarray(np.hypot(region[..., 0], region[..., 1]), np.float64)
        self._region_azimuth: FloatArray = np.asarray(np.arctan2(region[..., 1], region[..., 0]), np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            # floor-crossing range of each down-looking pixel: r0 = c / (-D_z) |D_xy|
            self.r_cross = np.where(Dz < -1e-9, c / -Dz * Dh, np.nan)
        self._column_mask = (np.arange(wc.width) % config.evidence.point_stride) == 0
        self.low = HeightFilter(config.evidence.filter)
        self.band = HeightFilter(config.evidence.filter)
        # the below-floor readings alone: a cell's competing hazard mode (competing_mode_weight)
        self.deep = HeightFilter(config.evidence.filter)
        self.ledger = {HazardClass.DROPOFF: EvidenceLedger(), HazardClass.OVERHANG: EvidenceLedger()}
        self.spare = SpareMemory()
        # which sweeps gave each cell below-floor readings (confirm_pool_sweeps)
        self.below_sweeps = SweepMask()
        self.floor = FloorPlane(config.floor_plane)
        self.slope = SlopeTest(config.evidence.surfaces)
        self.last: SweepVolume | None = None
        self.stage_ms: dict[str, float] = {}  # wall ms of the stages of the last run

    def requests(self) -> tuple[ProductRequest, ...]:
        return (GrayImageRequest(*self.size),)

    def reset(self) -> None:
        self.keyframes.reset()
        self.low.reset()
        self.band.reset()
        self.deep.reset()
        for led in self.ledger.values():
            led.reset()
        self.spare.reset()
        self.below_sweeps.reset()
        self.floor.reset()
        self.slope.reset()
        self.last = None
        self.last_above = None

    def repose(self, base_T_reposed: FloatArray) -> None:
        """Re-pose the held keyframes and the floor plane (``MotionEstimate.base_T_reposed``, (4, 4)); the height
        filters and ledgers hold grid cells, which a pitch correction does not move."""
        self.keyframes.repose(base_T_reposed)
        self.floor.repose(base_T_reposed)

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        cfg = self.cfg
        self.last = None
        if not ctx.pose_vouched:
            # a held guess of the pose: no keyframe may be anchored at it, nothing is matched
            return None
        pose = np.asarray(ctx.odom_T_base, np.float64)
        self.floor.track(pose, ctx.frame.stamp)
        cov = None if ctx.motion is None else ctx.motion.covariance
        self.keyframes.advance(pose, cov)
        if ctx.gated is not None or not self.keyframes.due(pose) or self.row0 >= self.work.height:
            return None
        t0 = time.perf_counter()
        small = ctx.products.gray(*self.size)
        if self._undistort is not None:
            small = np.asarray(cv2.remap(small, *self._undistort, interpolation=cv2.INTER_LINEAR), np.uint8)
        gray, cur = normalize(small, self.size, cfg.norm_window, cfg.texture_floor)
        refs = self.keyframes.references(pose)
        self.keyframes.insert(ctx.frame.index, pose, lambda: _KeyImage(cur))
        self.stage_ms = {"normalize": 1e3 * (time.perf_counter() - t0)}
        if len(refs) < cfg.min_references:
            return None
        t1 = time.perf_counter()
        btc = self.setup.base_T_cam
        cam_T_base = invert(btc)
        pairs: list[tuple[NDArray[np.uint8], FloatArray]] = []
        for r in refs:
            # refcam_T_cam = cam_T_base inv(odom_T_refbase) odom_T_base base_T_cam
            pairs.append((r.keyframe.data.normalized, cam_T_base @ invert(r.keyframe.odom_T_base) @ pose @ btc))
        longest = pairs[-1][1]
        grad = epipolar_gradient(gray, self.work, longest, cfg.cost_window)
        threshold = self.texture_threshold(gray)
        grad_ok = grad >= threshold
        if cfg.min_local_std > 0:
            grad_ok &= local_std(gray, cfg.norm_window) >= cfg.min_local_std
        if self._block_weights is not None:
            off_grid = off_grid_epipolar_gradient(gray, self._block_weights, self.work, longest, cfg.cost_window)
            grad_ok &= off_grid >= cfg.texture_block_scale * threshold
        t2 = time.perf_counter()
        vol = multibaseline_sweep(cur, grad_ok, pairs, self.work, btc, self.planes, self.row0, cfg)
        n_band_rows = self.row0_configured - self.row0
        if n_band_rows > 0:
            top_rows = vol.height[:n_band_rows]
            with np.errstate(invalid="ignore"):
                top_rows[~(top_rows >= cfg.band_fill_from)] = np.nan
            vol.sigma_h[:n_band_rows][np.isnan(top_rows)] = np.nan
            vol.accepted[:n_band_rows] = np.isfinite(top_rows)
        self.last = vol
        vol_above = None
        if self.rows_above > 0:
            # undersides seen from below: the planes above the camera on the rows above the horizon
            vol_above = multibaseline_sweep(
                cur, grad_ok, pairs, self.work, btc, self.planes_above, 0, cfg, self.rows_above, self.planes_above
            )
        self.last_above = vol_above
        t3 = time.perf_counter()
        obs = self._evidence(vol, ctx.window, pose, vol_above)
        t4 = time.perf_counter()
        self.stage_ms.update(
            {"epipolar_gradient": 1e3 * (t2 - t1), "sweep": 1e3 * (t3 - t2), "evidence": 1e3 * (t4 - t3)}
        )
        return obs

    def texture_threshold(self, gray: F32) -> float:
        """Least epipolar gradient (grey levels / work px) of a matched pixel in this frame.

        ``min_epipolar_gradient``, or with ``texture_reference_grey`` G > 0 and the mean grey level
        g of the work region (rows >= row0; ``gray`` (h, w) is the resized work image):
        ``min_epipolar_gradient * clip(g / G, texture_min_scale, 1)``: a surface's gradient is its
        albedo contrast times the light on it, so a dim room's texture has a proportionally smaller
        gradient; the lower bound keeps the threshold above the quantisation and noise floor.
        """
        cfg = self.cfg
        if cfg.texture_reference_grey <= 0:
            return float(cfg.min_epipolar_gradient)
        g = float(cv2.mean(gray[self.row0 :])[0])
        # scale = clip(g / G, s_min, 1)
        scale = min(1.0, max(cfg.texture_min_scale, g / cfg.texture_reference_grey))
        return float(cfg.min_epipolar_gradient * scale)

    def references(self, pose: FloatArray) -> list[Reference[_KeyImage]]:
        """The keyframes the current pose would be matched against (diagnostics)."""
        return self.keyframes.references(pose)

    # ------------------------------------------------------------------ evidence
    def _guard_lips(self, vol: SweepVolume) -> SweepVolume:
        """Drop floor readings whose column is not floor ``lip_guard_rows`` rows above them.

        At a drop's lip the cost window of a pixel that sees the lower level still covers the
        lip's floor, and the floor wins: in the image the upper floor "fattens" past the edge by
        about half the window, and those pixels would put floor readings behind the edge, where
        the floor is missing. A floor reading therefore counts only if the pixel ``g`` rows above
        it (farther along the floor) is a floor reading too. The edge fill is computed before
        this guard; the top rows of the runs it drops over a featureless lower level are gaps
        the fill may fill (:func:`fattened_floor`).
        """
        g = self.cfg.evidence.lip_guard_rows
        if g <= 0:
            return vol
        tau = self.cfg.evidence.floor_tolerance
        z = vol.height
        with np.errstate(invalid="ignore"):
            floor = np.abs(z) <= tau
        above = np.zeros_like(floor)
        above[g:] = floor[:-g]
        drop = floor & ~above
        if not np.any(drop):
            return vol
        h = np.where(drop, np.nan, z)
        return replace(vol, height=h, sigma_h=np.where(drop, np.nan, vol.sigma_h), accepted=~np.isnan(h))

    def level(self, vol: SweepVolume, odom_T_base: FloatArray) -> tuple[SweepVolume, FloatArray, float]:
        """Heights above the floor plane (:mod:`monohazard.cues.floor_plane`) in place of base z.

        The sweep's heights are base-frame z of the matched points ``X = o + s D`` with
        ``s = (z - o_z) / D_z``; each becomes the signed distance ``m . X - d`` to the floor.

        Returns
        -------
        (SweepVolume, m, d)
            The volume with levelled heights (footprints unchanged), the floor's unit normal (3,)
            and offset (m) in the base frame.
        """
        m, d = self.floor.in_base(odom_T_base)
        if not self.cfg.floor_plane.enabled:
            return vol, m, d
        o = self.setup.base_T_cam[:3, 3]
        D = self.rays_base[vol.row0 :]
        # X = o + s D with s = (z - o_z) / D_z;  h = m . X - d = (m . o - d) + s (m . D)
        # (whole region at once: NaN heights stay NaN, no gather of the accepted rays)
        with np.errstate(invalid="ignore"):
            height = (float(m @ o) - d) + (vol.height - o[2]) / self._rays_z[vol.row0 :] * (D @ m)
        return replace(vol, height=height), m, d

    def underside_readings(
        self,
        vol: SweepVolume,
        m_floor: FloatArray,
        d_floor: float,
        floor_cols: NDArray[np.intp],
        floor_r: FloatArray,
        max_footprint_sigma: float,
    ) -> tuple[NDArray[np.intp], FloatArray, FloatArray, FloatArray]:
        """Overhang readings of the sweep above the camera (rows ``0 .. rows_above``): undersides.

        A reading at base height ``z_b > c`` has its footprint on its ray at ``s = (z_b - o_z) / D_z``,
        ``r_fp = s |D_xy|``, ``sigma_r = r_fp sigma / |c - z_b|`` (as below the camera); its levelled height
        is ``m . (o + s D) - d``. It counts when ``min_height <= z <= min(max_height, band_max)``, within
        ``max_range`` with ``sigma_r <= max_footprint_sigma``, and the floor is seen *beyond* its
        footprint in its image column: the farthest floor reading of the column (``floor_cols``,
        ``floor_r``: the region's floor readings below the horizon) lies at least
        ``standing_margin + 2 sigma_r`` beyond ``r_fp``, and the nearest at most ``2 sigma_r`` beyond
        it (the floor under the footprint is in view; cafe_1's ceiling was read just above the camera
        0.3-0.9 m ahead, nearer than any floor in view). The floor under a top above the camera is in
        view out to the room's far side; a wall above the camera has its foot, the column's farthest
        floor, at the wall (the matching rule of :func:`~monohazard.cues.sweep_surfaces.overhang_readings`'
        standing test, which looks for the floor below a top in the image, i.e. beyond it). The blob
        width test (``min_band_width``) applies on the readings' own image; the floor-beneath share does
        not (it is this rule).

        Returns
        -------
        at, z, r_fp, sigma_h : ndarray, shape (N,)
            Flat pixel indices into the above region (rows_above, w), levelled heights (m), footprint
            ranges (m) and height stds (m) of the kept readings.
        """
        ev = self.cfg.evidence
        sc = ev.surfaces
        acc = vol.accepted
        if ev.point_stride > 1:
            acc = acc & self._column_mask[None, :]
        at = np.flatnonzero(acc)
        D = self.rays_base[: acc.shape[0]]
        Da = D.reshape(-1, 3)[at]
        o = self.setup.base_T_cam[:3, 3]
        z_b = vol.height.reshape(-1)[at]
        sig = vol.sigma_h.reshape(-1)[at]
        # footprint on the ray at the matched base height: s = (z_b - o_z) / D_z, r_fp = s |D_xy|
        s_fp = (z_b - o[2]) / Da[:, 2]
        r_fp = s_fp * np.hypot(Da[:, 0], Da[:, 1])
        # levelled: z = m . (o + s D) - d
        z = (float(m_floor @ o) - d_floor) + s_fp * (Da @ m_floor)
        # sigma_r = r sigma / |c - z_b|
        sig_r = r_fp * np.sqrt(sig**2 + ev.height_noise**2) / np.abs(o[2] - z_b)
        far = np.full(acc.shape[1], -np.inf)
        np.maximum.at(far, floor_cols, floor_r)
        near = np.full(acc.shape[1], np.inf)
        np.minimum.at(near, floor_cols, floor_r)
        cols = at % acc.shape[1]
        with np.errstate(invalid="ignore"):
            keep = (
                (z >= sc.min_height)
                & (z <= min(sc.max_height, self.setup.band_max))
                & (r_fp <= self.setup.max_range)
                & (sig_r <= max_footprint_sigma)
                & (far[cols] >= r_fp + ev.standing_margin + 2.0 * sig_r)
                & (near[cols] <= r_fp + 2.0 * sig_r)
            )
        if sc.min_band_width > 0 and np.any(keep):
            width_only = sc.model_copy(
                update={"floor_below_share": 0.0, "floor_below_gap": 0.0, "flat_blob_spread": 0.0}
            )
            keep = wide_band_readings(acc, keep, z, r_fp, D, floor_tolerance=ev.floor_tolerance, config=width_only)
        return at[keep], z[keep], r_fp[keep], sig[keep]

    def _evidence(
        self, vol: SweepVolume, window: GridWindow, odom_T_base: FloatArray, vol_above: SweepVolume | None = None
    ) -> CueObservation:
        ev = self.cfg.evidence
        raw = vol.height
        D = self.rays_base[vol.row0 :]
        rays_h = self._rays_h(vol.row0)
        # footprint ranges of the base heights (shared by the slope and face tests)
        fp_range = footprint_range(raw, D[..., 2], rays_h, float(self.setup.base_T_cam[2, 3]))
        vol, m_floor, d_floor = self.level(vol, odom_T_base)
        # slope test (cues/sweep_surfaces.py): readings of a ramp continuous with the floor are no hazard
        h_sup = self.slope.without_ramps(
            vol.height,
            raw,
            D,
            self.setup.base_T_cam[:3, 3],
            window,
            odom_T_base,
            floor_tolerance=ev.floor_tolerance,
            rays_h=rays_h,
            footprints=fp_range,
        )
        if ev.local_floor_below > 0:
            # a low reading's height against the floor read next to it in its column (off at 0)
            h_sup = local_floor_reference(
                h_sup,
                fp_range,
                below=ev.local_floor_below,
                max_gap=ev.local_floor_gap,
                config=ev.surfaces,
            )
        if ev.face_min_height > 0:
            # below-floor readings whose ray meets a solid face first (cues/sweep_faces.py)
            # readings on the filled band planes nearest the camera (band_q_step, band_face_clearance) are no faces
            solid_ok = None if self._filled_plane is None else ~self._filled_plane[vol.best]
            h_sup = self.without_faces(h_sup, raw, vol.sigma_h, vol.row0, footprints=fp_range, solid_ok=solid_ok)
        if ev.floor_beyond_share > 0:
            # below-floor readings with the floor read along their underground stretch (cues/sweep_faces.py)
            h_sup = self.without_floor_beyond(h_sup, raw, vol.row0, footprints=fp_range)
        vol = replace(vol, height=h_sup, accepted=vol.accepted & np.isfinite(h_sup))
        fill, vol = self.fill_and_guard(vol)
        o = self.setup.base_T_cam[:3, 3]
        acc = vol.accepted
        if ev.point_stride > 1:
            # neighbouring pixels fall into the same 5 cm cell (merged there anyway): every n-th column
            acc = acc & self._column_mask[None, :]
        # the accepted pixels' values, row-major (flat gathers: the same elements as boolean indexing)
        at = np.flatnonzero(acc)
        z = vol.height.reshape(-1)[at]
        sig = vol.sigma_h.reshape(-1)[at]
        # np.take along axis 0: the same rows as D.reshape(-1, 3)[at], ~4x faster for (N, 3) gathers
        Da = np.take(D.reshape(-1, 3), at, axis=0)
        # footprint on the ray at the matched base height z_b: s = (z_b - o_z) / D_z
        z_b = raw.reshape(-1)[at]
        s_fp = (z_b - o[2]) / Da[:, 2]
        Dh = rays_h.reshape(-1)[at]
        r_fp = s_fp * Dh
        rvar = sig**2 + ev.height_noise**2
        bmin, bmax = self.setup.band_min, self.setup.band_max
        rng = self.setup.max_range
        # where a ray meets the floor plane m . (o + s D) = d:  s0 = (d - m . o) / (m . D)
        with np.errstate(divide="ignore", invalid="ignore"):
            s_floor = (d_floor - m_floor @ o) / (Da @ m_floor)
        # a below-floor point's evidence starts where its ray crosses the floor: r0 = s0 |D_xy|
        r_cross = np.where(z < 0, s_floor * Dh, r_fp)
        # the drop-off filter's range (evidence.drop_max_range; the hazard section's max_range by default)
        rng_low = ev.drop_max_range if ev.drop_max_range > 0 else rng
        is_low = (z < bmin) & (r_cross <= rng_low) & (r_fp <= 1.5 * rng_low)
        with np.errstate(divide="ignore", invalid="ignore"):
            # footprint range r = (c - z) / tan(depression)  =>  sigma_r = r sigma_h / |c - z|
            sig_r = r_fp * np.sqrt(rvar) / np.abs(o[2] - z_b)

        def band_readings(max_footprint_sigma: float) -> NDArray[np.bool_]:
            """Overhang readings: in the band above min_height, not standing on the floor (cues/sweep_surfaces.py)."""
            return overhang_readings(
                acc,
                z,
                r_fp,
                sig_r,
                floor_tolerance=ev.floor_tolerance,
                standing_margin=ev.standing_margin,
                band_max=bmax,
                max_range=rng,
                max_footprint_sigma=max_footprint_sigma,
                config=ev.surfaces,
            )

        band_sigma = ev.band_footprint_sigma if ev.band_footprint_sigma > 0 else ev.max_footprint_sigma
        is_band = band_readings(band_sigma)
        # the readings only the relaxed limit admits need the floor beneath them floor_below_gap beyond (0: off)
        relaxed = (sig_r > ev.max_footprint_sigma) if band_sigma > ev.max_footprint_sigma else None
        xy_fp = _odom_xy(o, Da, s_fp, odom_T_base)
        if ev.over_free_spare > 0:
            # a top seen above a cell (any band candidate, before the footprint and blob tests) spares the
            # cell the floor evidence of the rays passing beneath it for over_free_spare sweeps
            cand = band_readings(np.inf)
            rows_c, cols_c, in_c = window.cell_of(xy_fp[cand])
            self.spare.mark(window, (rows_c * window.cols + cols_c)[in_c], ev.over_free_spare)
        # blobs: narrower than a table (a stool, a chair), or no floor seen beneath (a wall ahead): no overhang (0: off)
        is_band = wide_band_readings(
            acc,
            is_band,
            z,
            r_fp,
            D,
            floor_tolerance=ev.floor_tolerance,
            config=ev.surfaces,
            azimuth=self._region_azimuth if vol.row0 == self.row0 else None,
            gap_applies=relaxed,
            flat_measure=(
                ((z >= ev.surfaces.min_height) & (z <= bmax) & (r_fp <= rng))
                if ev.surfaces.flat_blob_spread > 0
                else None
            ),
            # the footprint within near_camera_clearance of the camera's height (off at 0)
            near_camera=(
                (o[2] - z_b <= ev.surfaces.near_camera_clearance) if ev.surfaces.near_camera_clearance > 0 else None
            ),
        )
        # below-floor rays: the floor is missing from the floor crossing s0 toward the footprint
        below = is_low & (z < -ev.floor_tolerance)
        il = np.flatnonzero(is_low)
        low_xy = [np.take(xy_fp, il, axis=0)]
        low_z = [z[il]]
        low_r = [rvar[il]]
        # provenance (grids/height_filter.py): the edge fill's readings are inferred, the others measured
        low_inferred = [np.zeros(len(low_z[0]), bool)]
        if ev.ray_stride > 1 and ev.ray_max_gap > 0:
            # neighbouring columns' rays lie r0 / fx_work apart at the floor crossing r0: a stride of k columns
            # leaves gaps of k r0 / fx_work, so k = min(ray_stride, floor(ray_max_gap fx_work / r0)), at least 1
            below &= self._ray_columns(at, r_cross, ev.ray_stride, ev.ray_max_gap)
        elif ev.ray_stride > 1:
            # the rays of neighbouring pixels cross the same cells: sample every ray_stride-th below point
            below &= (np.cumsum(below) % ev.ray_stride) == 0
        if np.any(below) and ev.max_drop_segment > 0:
            ib = np.flatnonzero(below)  # gathers by index: the same elements as [below], faster
            Db = np.take(Da, ib, axis=0)
            s0 = s_floor[ib]
            Dh_b = Dh[ib]
            seg = np.minimum((s_fp[ib] - s0) * Dh_b, ev.max_drop_segment)
            seg = np.minimum(seg, np.maximum(rng_low - s0 * Dh_b, 0.0))
            step = window.resolution
            n = np.where(seg > 0, np.ceil(seg / step).astype(np.intp) + 1, 0)
            idx = np.repeat(np.arange(len(Db)), n)
            k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
            # sample s = s0 + (k / (n - 1)) seg / |D_xy|
            s = s0[idx] + (k / np.maximum(n[idx] - 1, 1)) * seg[idx] / np.maximum(Dh_b[idx], 1e-9)
            low_xy.append(_odom_xy(o, np.take(Db, idx, axis=0), s, odom_T_base))
            low_z.append(z[ib][idx])
            low_r.append(rvar[ib][idx])
            low_inferred.append(np.zeros(idx.size, bool))
        if fill is not None:
            f_mask, f_z, f_r = fill
            Df = np.take(D.reshape(-1, 3), np.flatnonzero(f_mask), axis=0)  # = D[f_mask]
            with np.errstate(divide="ignore", invalid="ignore"):
                s0f = (d_floor - m_floor @ o) / (Df @ m_floor)
            ok = s0f * np.hypot(Df[:, 0], Df[:, 1]) <= rng_low
            low_xy.append(_odom_xy(o, Df[ok], s0f[ok], odom_T_base))
            low_z.append(f_z[ok])
            low_r.append(f_r[ok])
            low_inferred.append(np.ones(int(np.count_nonzero(ok)), bool))
        # (np.compress: the same rows as xy_fp[is_band], faster)
        band_xy, band_z, band_r = np.compress(is_band, xy_fp, axis=0), z[is_band], rvar[is_band]
        if vol_above is not None:
            # undersides above the camera; the floor side is untouched
            floor_at = np.abs(z) <= ev.floor_tolerance
            at_a, z_a, r_a, sig_a = self.underside_readings(
                vol_above,
                m_floor,
                d_floor,
                at[floor_at] % acc.shape[1],
                r_fp[floor_at],
                self.cfg.above_footprint_sigma if self.cfg.above_footprint_sigma > 0 else band_sigma,
            )
            if at_a.size:
                Dab = self.rays_base[: vol_above.height.shape[0]].reshape(-1, 3)[at_a]
                s_a = r_a / np.maximum(np.hypot(Dab[:, 0], Dab[:, 1]), 1e-12)
                band_xy = np.concatenate([band_xy, _odom_xy(o, Dab, s_a, odom_T_base)])
                band_z = np.concatenate([band_z, z_a])
                band_r = np.concatenate([band_r, sig_a**2 + ev.height_noise**2])
        self.low.align(window)
        self.band.align(window)
        updated: list[NDArray[np.intp]] = []
        for filt, xy, zz, rr in (
            (self.low, np.concatenate(low_xy), np.concatenate(low_z), np.concatenate(low_r)),
            (self.band, band_xy, band_z, band_r),
        ):
            rows, cols, inside = window.cell_of(xy)
            ii = np.flatnonzero(inside)  # gathers by index: the same elements as [inside], faster
            flat_in = (rows * window.cols + cols)[ii]
            if filt is self.low:
                inferred = np.concatenate(low_inferred)[ii] if ev.fill_provenance else None
                # the camera's odom position: odom_T_base base_p_cam
                cam_xy = (odom_T_base[:3, :3] @ o + odom_T_base[:3, 3])[:2]
                updated.append(self.update_low(window, flat_in, zz[ii], rr[ii], inferred, cam_xy))
            else:
                updated.append(filt.update(flat_in, zz[ii], rr[ii]))
        # band cells this frame sees through lose their estimate (cues/sweep_surfaces.py)
        carved = carve_band(
            self.band,
            window,
            odom_T_base,
            self.setup.base_T_cam,
            self.work,
            acc,
            r_fp,
            sig_r,
            vol.row0,
            max_range=rng,
            config=ev.surfaces,
        )
        return self._llr(window, union_cells(window.rows * window.cols, updated[0], updated[1], carved))

    def _ray_columns(self, at: NDArray[np.intp], r_cross: FloatArray, stride: int, max_gap: float) -> NDArray[np.bool_]:
        """Which accepted points cast missing-floor rays when rays may lie at most ``max_gap`` apart.

        Parameters
        ----------
        at : ndarray of intp, shape (n,)
            Flat indices of the accepted points into the work region (rows, w).
        r_cross : ndarray, shape (n,)
            Horizontal range (m) of each point's floor crossing from the camera.
        stride : int
            Largest column stride (``ray_stride``).
        max_gap : float
            Largest lateral gap (m) between sampled rays at their floor crossing.

        Returns
        -------
        ndarray of bool, shape (n,)
            True where the point's work column is a multiple of its stride
            ``k = clip(floor(max_gap fx_work / r0), 1, stride)``.
        """
        col = at % self.work.width
        with np.errstate(divide="ignore", invalid="ignore"):
            # k r0 / fx_work <= max_gap  =>  k = floor(max_gap fx_work / r0)
            k = np.floor(max_gap * self.work.fx / np.maximum(np.nan_to_num(r_cross, nan=np.inf), 1e-6))
        k = np.clip(np.nan_to_num(k, nan=1.0), 1, stride).astype(np.intp)
        return np.asarray(col % k == 0, bool)

    def _rays_h(self, row0: int) -> FloatArray:
        """``|D_xy|`` (rows, w) of the rays of the work rows ``>= row0`` (cached for the cue's region)."""
        if row0 == self.row0:
            return self._region_rays_h
        D = self.rays_base[row0:]
        return np.asarray(np.hypot(D[..., 0], D[..., 1]), np.float64)

    def without_faces(
        self,
        height: FloatArray,
        height_base: FloatArray,
        sigma_h: FloatArray,
        row0: int,
        footprints: FloatArray | None = None,
        solid_ok: NDArray[np.bool_] | None = None,
    ) -> FloatArray:
        """Levelled heights (rows, w) without the below-floor readings behind a solid face (NaN there).

        Parameters
        ----------
        height : ndarray, shape (rows, w)
            Levelled heights (m) of the work region; NaN where not accepted.
        height_base : ndarray, shape (rows, w)
            The same readings' base-frame heights (m): their footprints on the rays.
        sigma_h : ndarray, shape (rows, w)
            The readings' height std (m).
        row0 : int
            The work region's first row of the work image.
        footprints : ndarray, shape (rows, w), optional
            ``footprint_range`` of ``height_base`` (m) when already computed.
        solid_ok : ndarray of bool, shape (rows, w), optional
            The readings that may be a solid face (default: all; the sweep passes those not read on a filled
            band plane).
        """
        ev = self.cfg.evidence
        c = float(self.setup.base_T_cam[2, 3])
        rng = (
            footprints
            if footprints is not None
            else footprint_range(height_base, self._rays_z[row0:], self._rays_h(row0), c)
        )
        with np.errstate(invalid="ignore", divide="ignore"):
            # footprint range r = (c - z) / tan(depression)  =>  sigma_r = r sigma_h / |c - z|
            sig_r = rng * np.sqrt(sigma_h**2 + ev.height_noise**2) / np.abs(c - height_base)
            certain = sig_r <= ev.max_footprint_sigma
        if solid_ok is not None:
            certain &= solid_ok
        hidden = behind_faces(
            height,
            rng,
            self.r_cross[row0:],
            floor_tolerance=ev.floor_tolerance,
            min_height=ev.face_min_height,
            columns=ev.face_columns,
            certain=certain,
        )
        return np.where(hidden, np.nan, height)

    def without_floor_beyond(
        self, height: FloatArray, height_base: FloatArray, row0: int, footprints: FloatArray | None = None
    ) -> FloatArray:
        """Levelled heights (rows, w) without the below-floor readings the floor beyond contradicts (NaN there).

        :func:`~monohazard.cues.sweep_faces.floor_beyond` with the evidence config's
        ``floor_beyond_*`` parameters.

        Parameters
        ----------
        height : ndarray, shape (rows, w)
            Levelled heights (m) of the work region; NaN where not accepted.
        height_base : ndarray, shape (rows, w)
            The same readings' base-frame heights (m): their footprints on the rays.
        row0 : int
            The work region's first row of the work image.
        footprints : ndarray, shape (rows, w), optional
            ``footprint_range`` of ``height_base`` (m) when already computed.
        solid_ok : ndarray of bool, shape (rows, w), optional
            The readings that may be a solid face (default: all; the sweep passes those not read on a filled
            band plane).
        """
        ev = self.cfg.evidence
        c = float(self.setup.base_T_cam[2, 3])
        rng = (
            footprints
            if footprints is not None
            else footprint_range(height_base, self._rays_z[row0:], self._rays_h(row0), c)
        )
        hit = floor_beyond(
            height,
            rng,
            self.r_cross[row0:],
            floor_tolerance=ev.floor_tolerance,
            columns=ev.floor_beyond_columns,
            margin=ev.floor_beyond_margin,
            min_count=ev.floor_beyond_min,
            share=ev.floor_beyond_share,
            guard_rows=ev.lip_guard_rows if ev.floor_beyond_guard else 0,
        )
        return np.where(hit, np.nan, height)

    def update_low(
        self,
        window: GridWindow,
        flat: NDArray[np.intp],
        z: FloatArray,
        r: FloatArray,
        inferred: NDArray[np.bool_] | None = None,
        odom_xy_cam: FloatArray | None = None,
    ) -> NDArray[np.intp]:
        """One frame's readings into the low (drop-off) filters; returns the cells updated.

        ``inferred`` (N,) marks the edge fill's readings (None: all measured, the plain filter
        rule): a measured floor reading then replaces a cell estimate of fills alone instead of
        being gated out by it (``fill_provenance``; :mod:`monohazard.grids.height_filter`,
        "Provenance"). With ``hazard_mode_share`` > 0 the below-floor readings also feed the
        competing hazard mode's filter (:func:`~monohazard.grids.height_filter.competing_mode_weight`).
        With ``confirm_pool_sweeps`` > 0 they mark the sweep in :class:`SweepMask`, with the range from the
        camera's odom position ``odom_xy_cam`` (2,) (m; None: not recorded).
        """
        ev = self.cfg.evidence
        self.low.align(window)
        band = ev.floor_tolerance if inferred is not None else 0.0
        cells = self.low.update(flat, z, r, inferred, refute_band=band)
        if ev.hazard_mode_share > 0 or ev.confirm_pool_sweeps > 0:
            with np.errstate(invalid="ignore"):
                deep = np.asarray(z) < -ev.floor_tolerance
            if ev.hazard_mode_share > 0:
                self.deep.align(window)
                self.deep.update(flat[deep], z[deep], r[deep])
            if ev.confirm_pool_sweeps > 0:
                self.below_sweeps.mark(window, flat[deep], odom_xy_cam)
        return cells

    def fill_and_guard(
        self, vol: SweepVolume
    ) -> tuple[tuple[NDArray[np.bool_], FloatArray, FloatArray] | None, SweepVolume]:
        """The edge fill (:meth:`_edge_fill`) and the lip-guarded volume (:meth:`_guard_lips`) of a levelled volume.

        With ``fill_guarded_rows`` > 0 the top rows of the guard's dropped runs that no
        below-floor reading bounds (:func:`fattened_floor`: the floor fattened over a featureless
        lower level) are gaps the fill may fill.
        """
        ev = self.cfg.evidence
        if ev.fill_guarded_rows <= 0:
            return self._edge_fill(vol), self._guard_lips(vol)
        guarded = self._guard_lips(vol)
        with np.errstate(invalid="ignore"):
            below = guarded.height < -ev.floor_tolerance
        if ev.fill_guarded_texture and vol.textured is not None:
            textured = vol.textured
        else:
            textured = np.zeros(vol.accepted.shape, bool)
        fat = fattened_floor(
            vol.accepted & ~guarded.accepted, below, textured, ev.fill_guarded_rows, ev.fill_guarded_gap
        )
        # the fill as before, with the fattened floor as gaps it may fill
        return self._edge_fill(replace(vol, height=np.where(fat, np.nan, vol.height)), fat), guarded

    def _edge_fill(
        self, vol: SweepVolume, dropped: NDArray[np.bool_] | None = None
    ) -> tuple[NDArray[np.bool_], FloatArray, FloatArray] | None:
        """Missing floor between a floor pixel and the below-floor pixel above it in the same column.

        The cost window straddles a drop's lip, so the pixels just past it are rarely accepted.
        A pixel without a floor/below label whose nearest labelled pixel below it (nearer) is
        floor, at floor-crossing range ``r_f``, and whose nearest labelled pixel above it is
        below-floor, at crossing ``r_c`` with ``r_c - r_f <= edge_fill``, gets that below-floor
        pixel's height (and variance) at its own floor crossing, if that lies at least
        ``edge_fill_margin`` past ``r_f`` and the pixel's own best (unaccepted) plane is below
        the floor as well (waived for the ``dropped`` pixels: the lip guard's fattened floor,
        :func:`fattened_floor`, whose best plane is the floor's; and for all with
        ``fill_any_best``).

        Returns
        -------
        (mask, z, r) or None
            Pixels of the region (rows, w), and per filled pixel the height (m) and variance (m^2).
        """
        ev = self.cfg.evidence
        if ev.edge_fill <= 0:
            return None
        z = vol.height
        r0 = self.r_cross[vol.row0 :]
        tau = ev.floor_tolerance
        with np.errstate(invalid="ignore"):
            is_floor = np.abs(z) <= tau
            is_below = z < -tau
        lab = is_floor | is_below
        h_img = z.shape[0]
        rows = np.arange(h_img)[:, None]
        # an unlabelled pixel has a labelled one strictly below (larger row) iff it lies above its column's
        # last labelled row, and strictly above iff it lies below the column's first
        last = np.where(lab, rows, -1).max(axis=0)
        first = np.where(lab, rows, h_img).min(axis=0)
        gap = ~lab & (rows < last[None, :]) & (rows > first[None, :]) & np.isfinite(r0)
        if not np.any(gap):
            return None
        # the tests at the gap pixels only (row-major, as a mask would list them): the nearest labelled rows
        # below (fb) and above (fa) by binary search per column (a gap pixel is not labelled itself)
        gv, gu = np.nonzero(gap)
        # the pixel's own (unaccepted) best plane is below the floor too: tested first, it needs no search
        own = (
            (self._plane_heights[vol.best[gv, gu]] < -tau)
            | ev.fill_any_best
            | (False if dropped is None else dropped[gv, gu])
        )
        gv, gu = gv[own], gu[own]
        keys = column_major_keys(lab)
        fb = nearest_rows_at_or_below(lab, gv, gu, keys)
        fa = nearest_rows_at_or_above(lab, gv, gu, keys)
        r_f = r0[fb, gu]
        r_c = r0[fa, gu]
        with np.errstate(invalid="ignore"):
            keep = (
                is_floor[fb, gu]
                & is_below[fa, gu]
                & (r_c - r_f <= ev.edge_fill)
                & (r0[gv, gu] >= r_f + ev.edge_fill_margin)
            )
        if not np.any(keep):
            return None
        m = np.zeros_like(gap)
        m[gv[keep], gu[keep]] = True
        src = (fa[keep], gu[keep])
        return m, z[src], vol.sigma_h[src] ** 2 + ev.height_noise**2

    def _neighbour_confirmed(self, tau: float, confirm: int, k: int) -> NDArray[np.bool_]:
        """Cells (window shape) below the floor, not yet confirmed, with >= ``k`` confirmed below-floor 8-neighbours.

        A cell is confirmed below when its low filter has fused at least ``confirm`` updates and
        its mean lies below ``-tau`` (m). A drop's edge is a line of cells: the cells right past
        the lip come into view last and are often reached by one sweep only, next to cells
        farther past the lip that many sweeps confirmed.
        """
        mu = self.low.mu
        n = self.low.n
        with np.errstate(invalid="ignore"):
            below = np.nan_to_num(mu, nan=0.0) < -tau
        conf = (below & (n >= confirm)).astype(np.float32)
        # confirmed 8-neighbours: the 3 x 3 sum without the cell itself
        nb = cv2.boxFilter(conf, -1, (3, 3), normalize=False, borderType=cv2.BORDER_CONSTANT) - conf
        return np.asarray(below & (n > 0) & (n < confirm) & (nb >= k), bool)

    def _pool_confirmed(
        self,
        tau: float,
        confirm: int,
        sweeps: int,
        radius: int,
        min_range: float = 0.0,
        height_tol: float = 0.0,
        uncontradicted: bool = False,
    ) -> NDArray[np.bool_]:
        """Cells (window shape) below the floor, not yet confirmed, whose neighbourhood pools >= ``sweeps`` sweeps.

        The neighbourhood is the (2 ``radius`` + 1)^2 cells around the cell whose low filter mean lies
        below ``-tau`` (m); the count is of the distinct sweeps that gave any of them a below-floor
        reading (:meth:`SweepMask.pooled_at`). At range an edge's cells are read by a few pixels each sweep,
        a different few each time: each cell may be reached by one sweep only while its stretch of the
        edge was confirmed by several. A wrong pixel that repeats sweep after sweep in the same cell is
        counted by the cell's own ``n`` as before (``confirm_count``); one sweep's misread, however many
        cells it spans, counts once. With ``min_range`` > 0 only cells whose below-floor readings all came
        from at least that far from the camera (:attr:`SweepMask.near`) are lifted: near the camera the
        sweep reads a surface densely, and a cell reached by one sweep there is not a sparsely read edge.
        With ``height_tol`` > 0 only neighbours whose mean lies within it of the cell's count (one lower
        level); with ``uncontradicted`` only cells none of whose frames' measurements was gated out
        (``seen == n``) are lifted.
        """
        mu = self.low.mu
        n = self.low.n
        with np.errstate(invalid="ignore"):
            below = np.nan_to_num(mu, nan=0.0) < -tau
        lift = np.zeros(below.shape, bool)
        if self.below_sweeps.window is None or self.below_sweeps.bits.shape != below.shape:
            return lift
        cand = below & (n > 0) & (n < confirm)
        if uncontradicted:
            cand &= self.low.seen == n
        if min_range > 0:
            cand &= self.below_sweeps.near >= min_range
        at = np.flatnonzero(cand)
        if at.size:
            count = self.below_sweeps.pooled_at(at, below, radius, mu, height_tol)
            lift.reshape(-1)[at[count >= sweeps]] = True
        return lift

    def _llr(self, window: GridWindow, cells: NDArray[np.intp]) -> CueObservation:
        """Posterior LLR of the cells whose filters changed, sent as changes (module docstring).

        A cell's LLR depends only on its filters, so only the cells updated this run can change.
        """
        ev = self.cfg.evidence
        eps = 1e-6
        lifted = None
        if ev.confirm_neighbours > 0:
            lifted = self._neighbour_confirmed(ev.floor_tolerance, ev.confirm_count, ev.confirm_neighbours)
        pooled = None
        if ev.confirm_pool_sweeps > 0:
            pooled = self._pool_confirmed(
                ev.floor_tolerance,
                ev.confirm_count,
                ev.confirm_pool_sweeps,
                ev.confirm_pool_radius,
                ev.confirm_pool_min_range,
                ev.confirm_pool_height_tol,
                ev.confirm_pool_uncontradicted,
            )
            if ev.confirm_pool_n <= 0 or ev.confirm_pool_n >= ev.confirm_count:
                lifted = pooled if lifted is None else lifted | pooled
                pooled = None
            elif lifted is not None:
                # lifted by confirmed neighbours: confirm_count; by the pool alone: confirm_pool_n
                pooled &= ~lifted
        if lifted is not None or pooled is not None:
            # the cells a newly confirmed neighbour lifts change their LLR without readings of their own
            extra = [np.flatnonzero(m) for m in (lifted, pooled) if m is not None]
            cells = union_cells(self.low.mu.size, cells, *extra)
        n_low = self.low.n.reshape(-1)[cells]
        n_band = self.band.n.reshape(-1)[cells]
        # drop-off: llr = clip(logit P(support < -tau)) * min(1, n / confirm_count)  ('tail'), or the
        # estimate's likelihood ratio drop (h <= -drop_depth) : floor (h = 0) in place of the logit  ('glr')
        depth = ev.drop_depth if ev.drop_depth > 0 else ev.floor_tolerance

        def drop_llr(filt: HeightFilter) -> FloatArray:
            """'tail': logit P(support < -floor_tolerance); 'glr': HeightFilter.drop_llr_at (0 where empty)."""
            if ev.drop_test == "glr":
                return np.asarray(np.nan_to_num(filt.drop_llr_at(cells, depth), nan=0.0), np.float64)
            p = np.clip(np.nan_to_num(filt.probability_below_at(cells, -ev.floor_tolerance), nan=0.5), eps, 1 - eps)
            return np.asarray(np.log(p) - np.log1p(-p), np.float64)

        if lifted is not None:
            # n_eff = confirm_count where at least confirm_neighbours neighbours are confirmed below, or the
            # neighbourhood pools confirm_pool_sweeps sweeps
            n_low = np.where(lifted.reshape(-1)[cells], np.maximum(n_low, ev.confirm_count), n_low)
        if pooled is not None:
            # n_eff = confirm_pool_n where only the pool lifts (a confident reading still reaches drop_llr_max x that)
            n_low = np.where(pooled.reshape(-1)[cells], np.maximum(n_low, ev.confirm_pool_n), n_low)
        conf_low = np.minimum(1.0, n_low / ev.confirm_count)
        drop = np.clip(drop_llr(self.low), ev.drop_llr_min, ev.drop_llr_max) * conf_low
        if ev.hazard_mode_share > 0 and self.deep.window is not None:
            # a cell that sees floor and below-floor readings keeps the hazard as a competing mode
            w_mode = competing_mode_weight(
                self.deep.n.reshape(-1)[cells], self.low.seen.reshape(-1)[cells], ev.confirm_count, ev.hazard_mode_share
            )
            # the mode's filter holds below-floor readings only (a truncated sample): always the tail test
            pm = self.deep.probability_below_at(cells, -ev.floor_tolerance)
            pm = np.clip(np.nan_to_num(pm, nan=0.5), eps, 1 - eps)
            mode = np.clip(np.log(pm) - np.log1p(-pm), 0.0, ev.drop_llr_max) * w_mode
            drop = np.where(w_mode > 0, np.maximum(drop, mode), drop)
        has_low = n_low > 0
        # overhang: p = P(band_min <= support <= band_max) of the band filter
        pb = self.band.probability_between_at(cells, self.setup.band_min, self.setup.band_max)
        pb = np.clip(np.nan_to_num(pb, nan=0.5), eps, 1 - eps)
        conf_band = np.minimum(1.0, n_band / ev.confirm_count)
        mu_low = self.low.mu.reshape(-1)[cells]
        floorish = has_low & (np.abs(np.nan_to_num(mu_low, nan=1.0)) <= ev.floor_tolerance)
        over = np.clip(np.log(pb) - np.log1p(-pb), 0.0, ev.over_llr_max) * conf_band
        has_band = n_band > 0
        free = floorish
        if ev.over_free_spare > 0:
            # floor seen beneath a top seen lately says nothing about the band above it: LLR 0 there
            # (still sent, so that free evidence sent there before is withdrawn)
            free = floorish & ~self.spare.spared(window, cells)
        over = np.where(has_band, over, np.where(free, ev.over_free_llr * conf_low, 0.0))
        led_d = self.ledger[HazardClass.DROPOFF]
        led_o = self.ledger[HazardClass.OVERHANG]
        led_d.align(window)
        led_o.align(window)
        d_delta, d_obs = led_d.changes_at(cells[has_low], drop[has_low])
        sel = has_band | floorish
        o_delta, o_obs = led_o.changes_at(cells[sel], over[sel])
        return CueObservation(
            llr={HazardClass.DROPOFF: d_delta, HazardClass.OVERHANG: o_delta},
            observed={HazardClass.DROPOFF: d_obs, HazardClass.OVERHANG: o_obs},
        )


class SweepMask:
    """Per cell of the rolling window: which of the last 32 sweeps gave it a below-floor reading (bit k % 32),
    and the least horizontal range (m) from the camera at which one did (``near``, inf: none or not recorded).

    ``confirm_pool_sweeps`` counts the distinct sweeps whose below-floor readings fell in a cell's
    neighbourhood: one sweep's error marks every cell it reaches with the same bit, so a one-off
    misread counts once however many cells it spans, while an edge that is read sparsely at range
    (a different few cells each sweep) gathers a bit per sweep. Sweeps 32 apart share a bit (they
    then count once: the count can only be low). Moves with the window by whole cells.
    """

    def __init__(self) -> None:
        self.window: GridWindow | None = None
        self.bits: NDArray[np.uint32] = np.zeros((0, 0), np.uint32)
        self.near: F32 = np.zeros((0, 0), np.float32)
        self.count = 0

    def reset(self) -> None:
        self.window = None
        self.bits = np.zeros((0, 0), np.uint32)
        self.near = np.zeros((0, 0), np.float32)
        self.count = 0

    def align(self, window: GridWindow) -> None:
        w = self.window
        if w is None or w.shape != window.shape or w.resolution != window.resolution:
            self.bits = np.zeros(window.shape, np.uint32)
            self.near = np.full(window.shape, np.inf, np.float32)
        elif (w.origin_i, w.origin_j) != (window.origin_i, window.origin_j):
            di, dj = window.origin_i - w.origin_i, window.origin_j - w.origin_j
            self.bits = np.asarray(shift_window_array(self.bits, di, dj, np.uint32(0)), np.uint32)
            self.near = np.asarray(shift_window_array(self.near, di, dj, np.float32(np.inf)), np.float32)
        self.window = window

    def mark(self, window: GridWindow, flat: NDArray[np.intp], odom_xy_cam: FloatArray | None = None) -> None:
        """Count one sweep and set its bit (sweep index mod 32) on the flat cells ``flat`` (shape (N,)).

        With the camera's odom position ``odom_xy_cam`` (2,) (m), ``near`` keeps per cell the least
        horizontal distance from it to the cell's centre ``((origin_i + col + 1/2) res, (origin_j + row + 1/2) res)``.
        """
        self.align(window)
        bit = np.uint32(1 << (self.count % 32))
        self.count += 1
        if flat.size == 0:
            return
        # the distinct cells (a mask over the window: cheaper than sorting the many readings of a sweep)
        hit = np.zeros(self.bits.size, bool)
        hit[flat] = True
        cells = np.flatnonzero(hit)
        self.bits.reshape(-1)[cells] |= bit
        if odom_xy_cam is None:
            return
        # cell centre in odom: x = (origin_i + col + 0.5) res, y = (origin_j + row + 0.5) res
        x = (window.origin_i + cells % window.cols + 0.5) * window.resolution
        y = (window.origin_j + cells // window.cols + 0.5) * window.resolution
        d = np.hypot(x - float(odom_xy_cam[0]), y - float(odom_xy_cam[1])).astype(np.float32)
        near = self.near.reshape(-1)
        near[cells] = np.minimum(near[cells], d)

    def pooled_at(
        self,
        flat: NDArray[np.intp],
        members: NDArray[np.bool_],
        radius: int,
        mu: F32 | None = None,
        tol: float = 0.0,
    ) -> NDArray[np.int64]:
        """Distinct sweeps in the (2 radius + 1)^2 neighbourhoods of the flat cells ``flat`` (N,), self included.

        ``count = popcount(OR of bits[r', c'] over |r' - r|, |c' - c| <= radius inside the window with
        members[r', c'])`` for each cell (r, c) of ``flat``; with ``mu`` (window shape, m) and ``tol`` > 0
        only neighbours with ``|mu[r', c'] - mu[r, c]| <= tol``. Evaluated at the given cells only.
        """
        rows, cols = self.bits.shape
        r = flat // cols
        c = flat % cols
        bits = self.bits.reshape(-1)
        mem = members.reshape(-1)
        by_height = mu is not None and tol > 0
        m = np.asarray(mu, np.float32).reshape(-1) if mu is not None else None
        m0 = m[flat] if (by_height and m is not None) else None
        acc = np.zeros(flat.shape, np.uint32)
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                rr, cc = r + dr, c + dc
                inside = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
                nb = np.where(inside, rr * cols + cc, 0)
                ok = inside & mem[nb]
                if m is not None and m0 is not None:
                    with np.errstate(invalid="ignore"):
                        ok &= np.abs(m[nb] - m0) <= tol
                acc |= np.where(ok, bits[nb], np.uint32(0))
        return np.asarray(np.bitwise_count(acc), np.int64)


class SpareMemory:
    """Per cell of the rolling window: the sweep count until which the cell gets no free overhang evidence.

    A band candidate seen in a cell (a top seen from above) marks it for ``frames`` sweeps; the
    floor readings of the rays passing beneath the top land in the same cells and must not argue
    against the band above them (``over_free_spare``). Moves with the window by whole cells.
    """

    def __init__(self) -> None:
        self.window: GridWindow | None = None
        self.until: NDArray[np.int64] = np.zeros((0, 0), np.int64)
        self.count = 0

    def reset(self) -> None:
        self.window = None
        self.until = np.zeros((0, 0), np.int64)
        self.count = 0

    def align(self, window: GridWindow) -> None:
        w = self.window
        if w is None or w.shape != window.shape or w.resolution != window.resolution:
            self.until = np.full(window.shape, -1, np.int64)
        elif (w.origin_i, w.origin_j) != (window.origin_i, window.origin_j):
            di, dj = window.origin_i - w.origin_i, window.origin_j - w.origin_j
            self.until = np.asarray(shift_window_array(self.until, di, dj, np.int64(-1)), np.int64)
        self.window = window

    def mark(self, window: GridWindow, flat: NDArray[np.intp], frames: int) -> None:
        """Count one sweep and spare the flat cells ``flat`` (shape (N,)) for the next ``frames`` sweeps."""
        self.align(window)
        self.count += 1
        self.until.reshape(-1)[flat] = self.count + frames - 1

    def spared(self, window: GridWindow, flat: NDArray[np.intp]) -> NDArray[np.bool_]:
        """Which flat cells (shape (N,)) are spared at the current sweep."""
        self.align(window)
        return np.asarray(self.until.reshape(-1)[flat] >= self.count, bool)


def union_cells(n_cells: int, *cells: NDArray[np.integer]) -> NDArray[np.intp]:
    """The sorted union of flat cell indices in ``[0, n_cells)`` (= chained ``np.union1d``, without its sorts).

    Parameters
    ----------
    n_cells : int
        Cells of the window (rows * cols).
    *cells : ndarray of int, shape (N_i,)
        Flat indices (repeats allowed).

    Returns
    -------
    ndarray of intp, shape (M,)
        Every index that occurs in any input, once, ascending.
    """
    mask = np.zeros(n_cells, bool)
    for c in cells:
        mask[c] = True
    return np.flatnonzero(mask)


def _odom_xy(o: FloatArray, D: FloatArray, s: FloatArray, odom_T_base: FloatArray) -> FloatArray:
    """Odom xy (N, 2) of base points ``o + s D`` (D shape (N, 3), s shape (N,))."""
    xy_base = np.column_stack([o[0] + s * D[:, 0], o[1] + s * D[:, 1]])
    return base_to_odom_xy(odom_T_base, xy_base)
