"""Flow-discontinuity cue: sudden changes of optical flow are depth edges, depth edges are hazards.

The method of "Inspecting Monocular Depth Perception" (sections V-A, VI-C), with the weaknesses
the paper names fixed; with metric motion the field is the inverse-depth residual to the floor.

The method, its equations and its measured behaviour: docs/CUES.md (``flow_discontinuity``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator
from scipy import ndimage

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.products import GrayImageRequest, ProductRequest
from monohazard.flow import track_lk
from monohazard.geometry.camera import PinholeCamera, ground_points, horizon_row
from monohazard.geometry.transforms import invert
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]
BoolArray = NDArray[np.bool_]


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


@dataclass(frozen=True)
class FlowEvidence:
    """Image-space products of one frame (work resolution, shape (h, w) unless noted).

    Attributes
    ----------
    field : ndarray, float32
        Smoothed field (median + Gaussian): flow magnitude (px) or inverse-depth residual (1/m).
    log : ndarray, float32
        Laplacian of Gaussian of ``field``.
    strength : ndarray, float32
        Relative edge strength e at edge pixels, 0 elsewhere.
    density : ndarray, float32
        Support density in [0, 1] (the confidence map).
    p_drop, p_over : ndarray, float32
        Class shares at edge pixels.
    llr_drop, llr_over : ndarray, float32
        Per-pixel LLRs (the sensor model), including the no-edge floor terms.
    residual : bool
        True when ``field`` is the motion-compensated residual.
    """

    field: F32
    log: F32
    strength: F32
    density: F32
    p_drop: F32
    p_over: F32
    llr_drop: F32
    llr_over: F32
    residual: bool


def _sigmoid(x: FloatArray) -> FloatArray:
    return np.asarray(0.5 * (1.0 + np.tanh(0.5 * x)))


def spread_nearest(values: FloatArray, conf: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Paper's spreading: every cell without support takes the value of its nearest supported cell.

    Parameters
    ----------
    values, conf : ndarray, shape (gh, gw)
        Per-cell value and confidence (0 = no support).

    Returns
    -------
    filled : ndarray, shape (gh, gw)
    density : ndarray, shape (gh, gw)
        1 everywhere when any cell has support (nearest neighbour claims full confidence).
    """
    have = conf > 0
    if not np.any(have):
        return np.zeros_like(values), np.zeros_like(values)
    idx = ndimage.distance_transform_edt(~have, return_distances=False, return_indices=True)
    filled = values[idx[0], idx[1]]
    return np.asarray(filled, dtype=np.float64), np.ones_like(values)


def spread_normalized(values: FloatArray, conf: FloatArray, sigma: float) -> tuple[FloatArray, FloatArray]:
    """Normalized convolution: confidence-weighted Gaussian interpolation.

    ``x_hat = (G * (c x)) / (G * c)``, density ``= (G * c) / (G * 1)`` (border-corrected).

    Parameters
    ----------
    values, conf : ndarray, shape (gh, gw)
    sigma : float
        Gaussian sigma in cells.

    Returns
    -------
    filled, density : ndarray, shape (gh, gw)
    """
    v = values.astype(np.float32)
    c = conf.astype(np.float32)
    num = cv2.GaussianBlur(v * c, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    den = cv2.GaussianBlur(c, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    one = cv2.GaussianBlur(np.ones_like(c), (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    with np.errstate(divide="ignore", invalid="ignore"):
        # x_hat = (G*(c x)) / (G*c) where unmeasured; measured cells keep their value
        filled = np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)
        filled = np.where(c > 0.5, v, filled)
        density = np.clip(den / np.maximum(one, 1e-6), 0.0, 1.0)
    return filled.astype(np.float64), density.astype(np.float64)


def median_filter(field: F32, size: int) -> F32:
    """``size`` x ``size`` median, fast: 8-bit quantised ``cv2.medianBlur`` (odd kernels only).

    OpenCV's large-kernel median needs 8-bit data and an odd size, so the field is quantised
    to 255 levels over its range (error <= range/510) and an even ``size`` rounds up to
    ``size + 1`` (10 -> 11, the smallest odd window containing the paper's 10 x 10).
    """
    if size <= 1:
        return field
    k = size if size % 2 == 1 else size + 1
    lo = float(np.min(field))
    hi = float(np.max(field))
    if hi - lo < 1e-12:
        return field
    q = np.round((field - lo) * (255.0 / (hi - lo))).astype(np.uint8)
    m = cv2.medianBlur(q, k)
    return (m.astype(np.float32) * np.float32((hi - lo) / 255.0) + np.float32(lo)).astype(np.float32)


def filter_chain(field: F32, median_size: int, gauss_sigma: float, log_sigma: float) -> tuple[F32, F32]:
    """The paper's chain: median, Gaussian, Laplacian of Gaussian.

    Parameters
    ----------
    field : ndarray, shape (h, w), float32
    median_size : int
        Median window side (px).
    gauss_sigma, log_sigma : float
        Sigmas (px).

    Returns
    -------
    smooth : ndarray, shape (h, w), float32
        After median and Gaussian.
    log : ndarray, shape (h, w), float32
        Laplacian of Gaussian of ``smooth`` (units of field per px^2).
    """
    med = median_filter(field, median_size)
    smooth = cv2.GaussianBlur(med, (0, 0), gauss_sigma, borderType=cv2.BORDER_REPLICATE)
    g = cv2.GaussianBlur(smooth, (0, 0), log_sigma, borderType=cv2.BORDER_REPLICATE)
    # LoG = d2/dx2 + d2/dy2 of the Gaussian-smoothed field
    log = cv2.Laplacian(g, cv2.CV_32F, ksize=1, borderType=cv2.BORDER_REPLICATE)
    return np.asarray(smooth, dtype=np.float32), np.asarray(log, dtype=np.float32)


def log_edges(log: F32, scale: F32, log_sigma: float, blur_sigma: float) -> F32:
    """Relative edge strength at LoG zero crossings.

    A step of height A blurred to a total sigma ``s_t`` has a LoG peak of
    ``A / (s_t^2 sqrt(2 pi e))``; the strength ``e = sqrt(2 pi e) s_t^2 max|LoG| / scale``
    (max within ``log_sigma`` px) is therefore the relative step height ``A / scale`` at
    pixels where the LoG changes sign towards a right or lower neighbour, 0 elsewhere.

    Parameters
    ----------
    log : ndarray, shape (h, w)
    scale : ndarray, shape (h, w)
        Local signal scale (same units as the field), > 0.
    log_sigma : float

    Returns
    -------
    strength : ndarray, shape (h, w), float32
    """
    zc = np.zeros(log.shape, bool)
    sx = (log[:, :-1] * log[:, 1:]) < 0
    sy = (log[:-1, :] * log[1:, :]) < 0
    zc[:, :-1] |= sx
    zc[:, 1:] |= sx
    zc[:-1, :] |= sy
    zc[1:, :] |= sy
    r = max(1, round(log_sigma))
    amp = cv2.dilate(np.abs(log), np.ones((2 * r + 1, 2 * r + 1), np.uint8))
    # e = sqrt(2 pi e) s_t^2 max|LoG| / scale,  s_t^2 = blur_sigma^2 + log_sigma^2
    e = np.float32(np.sqrt(2.0 * np.pi * np.e) * (blur_sigma**2 + log_sigma**2)) * amp / scale
    return np.where(zc, e, 0.0).astype(np.float32)


class _Geometry:
    """Per-pixel geometry of the work image (constant for a mounting)."""

    def __init__(self, camera: PinholeCamera, base_T_cam: FloatArray, step: int) -> None:
        self.camera = camera
        self.base_T_cam = base_T_cam
        h, w = camera.height, camera.width
        vs, us = np.mgrid[0:h, 0:w]
        uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
        self.uv = uv
        floor, valid = ground_points(camera, base_T_cam, uv)
        self.floor_base = floor  # (h*w, 3) floor points in base, NaN above the horizon
        self.floor_valid = valid
        rays_cam = camera.rays(uv)
        self.rays_base = rays_cam @ base_T_cam[:3, :3].T  # (h*w, 3), cam z = 1
        # horizon line v_h(u) (linear in u)
        v0 = horizon_row(camera, base_T_cam, 0.0)
        v1 = horizon_row(camera, base_T_cam, float(w - 1))
        self.horizon = (v0 + (v1 - v0) * (us / max(w - 1, 1))).astype(np.float32)  # (h, w)
        # grid cell centres
        gh, gw = h // step, w // step
        gv, gu = np.mgrid[0:gh, 0:gw]
        self.grid_shape = (gh, gw)
        self.grid_uv = np.column_stack([(gu.ravel() + 0.5) * step - 0.5, (gv.ravel() + 0.5) * step - 0.5]).astype(
            np.float64
        )
        gfloor, gvalid = ground_points(camera, base_T_cam, self.grid_uv)
        self.grid_floor_base = gfloor
        self.grid_floor_valid = gvalid
        self.grid_rays_base = camera.rays(self.grid_uv) @ base_T_cam[:3, :3].T
        # inverse floor depth per pixel (1/m, camera z), floored at 0.05 1/m: the labelling scale
        rho = np.zeros(h * w)
        # floor point in the camera frame: cam_T_base p = R^T (p - t)
        z_cam = ((floor[valid] - base_T_cam[:3, 3]) @ base_T_cam[:3, :3])[:, 2]
        rho[valid] = 1.0 / np.maximum(z_cam, 1e-6)
        self.rho_floor_ref = np.maximum(rho.reshape(h, w), 0.05)
        self.rho_floor_ref32 = self.rho_floor_ref.astype(np.float32)


def predicted_flow_terms(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_T_curr: FloatArray,
    uv: FloatArray,
    floor_base: FloatArray,
    floor_valid: BoolArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Flow (current -> previous pixel) of points at infinity, per unit inverse depth, and of the floor.

    With ``prevcam_T_cam = cam_T_base prev_T_curr base_T_cam`` a point X (current camera frame)
    moves to ``prevcam_T_cam X`` and projects to ``u_prev``; the flow is ``u_prev - u``. Along
    the ray X = Z (x, y, 1) the flow is linearised in the inverse depth rho = 1/Z as
    ``f(rho) = f_inf + rho b``, ``b = f(rho=1) - f_inf``.

    Parameters
    ----------
    camera : PinholeCamera
        Work-resolution camera.
    base_T_cam, prev_T_curr : ndarray, shape (4, 4)
    uv : ndarray, shape (N, 2)
        Current pixels.
    floor_base : ndarray, shape (N, 3)
        Their floor points in the current base frame (NaN above the horizon).
    floor_valid : ndarray of bool, shape (N,)

    Returns
    -------
    f_inf : ndarray, shape (N, 2)
        Flow of a point at infinity (px).
    b : ndarray, shape (N, 2)
        Flow per unit inverse depth (px m).
    rho_floor : ndarray, shape (N,)
        Inverse depth (1/m, camera z) of the floor along each ray; 0 where it does not hit.
    """
    cam_T_base = invert(base_T_cam)
    # prevcam_T_cam = cam_T_base @ prev_T_curr @ base_T_cam
    prevcam_T_cam = cam_T_base @ prev_T_curr @ base_T_cam
    R = prevcam_T_cam[:3, :3]
    t = prevcam_T_cam[:3, 3]
    rays = camera.rays(uv)  # (N, 3), z = 1

    def proj(X: FloatArray) -> FloatArray:
        z = np.where(np.abs(X[:, 2]) > 1e-9, X[:, 2], 1e-9)
        return np.column_stack([camera.fx * X[:, 0] / z + camera.cx, camera.fy * X[:, 1] / z + camera.cy])

    # point at infinity: only the rotation acts, X' ~ R ray
    f_inf = proj(rays @ R.T) - uv
    # rho = 1: X = ray (Z = 1 m), X' = R X + t
    b = proj(rays @ R.T + t) - uv - f_inf
    floor_cam = (floor_base - base_T_cam[:3, 3]) @ base_T_cam[:3, :3]  # cam_T_base applied to base points
    with np.errstate(invalid="ignore", divide="ignore"):
        rho_floor = np.where(floor_valid, 1.0 / np.where(floor_valid, floor_cam[:, 2], 1.0), 0.0)
    return f_inf, b, np.nan_to_num(rho_floor, nan=0.0)


class FlowDiscontinuityCue(Cue[FlowDiscontinuityConfig]):
    """Depth edges from sudden changes of optical flow ("Inspecting Monocular Depth Perception", V-A, VI-C)."""

    name = "flow_discontinuity"
    needs_motion = False

    def __init__(self, config: FlowDiscontinuityConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.cfg = config
        self.scale = config.work_width / setup.camera.width
        self.work_camera = setup.camera.scaled(self.scale)
        self.geom = _Geometry(self.work_camera, setup.base_T_cam, config.grid_step)
        self._prev_key: tuple[int, float] | None = None
        self._prev_small: NDArray[np.uint8] | None = None
        self._dis: cv2.DISOpticalFlow | None = None

    def requests(self) -> tuple[ProductRequest, ...]:
        return (GrayImageRequest(self.work_camera.width, self.work_camera.height),)

    def reset(self) -> None:
        self._prev_key = None
        self._prev_small = None

    # ------------------------------------------------------------------ image preparation
    def _small(self, gray: NDArray[np.uint8]) -> NDArray[np.uint8]:
        w = self.work_camera.width
        h = self.work_camera.height
        img = cv2.resize(gray, (w, h), interpolation=cv2.INTER_AREA)
        if self.cfg.presmooth_sigma > 0:
            img = cv2.GaussianBlur(img, (0, 0), self.cfg.presmooth_sigma)
        return np.asarray(img, dtype=np.uint8)

    # ------------------------------------------------------------------ flow on the grid
    def grid_flow(self, curr: NDArray[np.uint8], prev: NDArray[np.uint8]) -> tuple[FloatArray, FloatArray]:
        """Flow (current -> previous, px) and confidence per grid cell.

        Parameters
        ----------
        curr, prev : ndarray, shape (h, w), uint8
            Work images.

        Returns
        -------
        flow : ndarray, shape (gh, gw, 2)
        conf : ndarray, shape (gh, gw)
            In [0, 1]; 0 = no usable measurement.
        """
        c = self.cfg
        gh, gw = self.geom.grid_shape
        step = c.grid_step
        texture = 255.0 * np.sqrt(np.maximum(cv2.cornerMinEigenVal(curr, 5, ksize=3), 0.0))
        if c.flow_method == "dis":
            if self._dis is None:
                self._dis = cv2.DISOpticalFlow.create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST)
            dense = np.asarray(self._dis.calc(curr, prev, None), dtype=np.float32)  # type: ignore[call-overload]
            crop = dense[: gh * step, : gw * step]
            flow = cv2.resize(crop, (gw, gh), interpolation=cv2.INTER_AREA).astype(np.float64)
            tex = cv2.resize(texture[: gh * step, : gw * step], (gw, gh), interpolation=cv2.INTER_AREA)
            conf = (tex >= c.min_texture).astype(np.float64) if c.min_texture > 0 else np.ones((gh, gw))
            return flow, conf
        if c.features == "grid":
            pts = self.geom.grid_uv.astype(np.float32)
        else:
            corners = cv2.goodFeaturesToTrack(curr, c.max_corners, 0.01, max(2, step // 2), blockSize=5)
            if corners is None:
                return np.zeros((gh, gw, 2)), np.zeros((gh, gw))
            pts = corners.reshape(-1, 2).astype(np.float32)
        nxt, ok = track_lk(
            curr,
            prev,
            pts,
            win_size=c.lk_window,
            max_level=c.lk_levels,
            iterations=10,
            min_eig=c.lk_min_eig,
            fb_max_error=c.fb_max_error if c.forward_backward else None,
        )
        if c.min_texture > 0:
            ui = np.clip(np.round(pts[:, 0]).astype(int), 0, curr.shape[1] - 1)
            vi = np.clip(np.round(pts[:, 1]).astype(int), 0, curr.shape[0] - 1)
            ok &= texture[vi, ui] >= c.min_texture
        d = (nxt - pts).astype(np.float64)
        if c.features == "grid":
            return d.reshape(gh, gw, 2), ok.reshape(gh, gw).astype(np.float64)
        gi = np.clip((pts[:, 1] // step).astype(int), 0, gh - 1)
        gj = np.clip((pts[:, 0] // step).astype(int), 0, gw - 1)
        flat = (gi * gw + gj)[ok]
        n = gh * gw
        cnt = np.bincount(flat, minlength=n).astype(np.float64)
        fx = np.bincount(flat, weights=d[ok, 0], minlength=n)
        fy = np.bincount(flat, weights=d[ok, 1], minlength=n)
        with np.errstate(invalid="ignore", divide="ignore"):
            flow = np.stack([fx / np.maximum(cnt, 1), fy / np.maximum(cnt, 1)], axis=1).reshape(gh, gw, 2)
        return flow, (cnt > 0).astype(np.float64).reshape(gh, gw)

    # ------------------------------------------------------------------ the filter chain + sensor model
    def evidence_from_flow(
        self, flow: FloatArray, conf: FloatArray, prev_T_curr: FloatArray | None
    ) -> FlowEvidence | None:
        """Image-space evidence from grid flow.

        Parameters
        ----------
        flow : ndarray, shape (gh, gw, 2)
            Flow current -> previous (work px) at the grid cell centres.
        conf : ndarray, shape (gh, gw)
            Confidence in [0, 1].
        prev_T_curr : ndarray, shape (4, 4) or None
            Metric motion of the base; None = paper mode (flow magnitude).

        Returns
        -------
        FlowEvidence or None
            None when the frame has no usable flow (no support, or the robot stands still).
        """
        c = self.cfg
        g = self.geom
        gh, gw = g.grid_shape
        have = conf > 0
        if not np.any(have):
            return None
        mag = np.linalg.norm(flow, axis=2)
        if float(np.median(mag[have])) < c.min_flow:
            return None
        residual = prev_T_curr is not None
        if prev_T_curr is not None:
            f_inf, b, rho_floor_g = predicted_flow_terms(
                self.work_camera, g.base_T_cam, prev_T_curr, g.grid_uv, g.grid_floor_base, g.grid_floor_valid
            )
            bb = np.maximum(np.sum(b * b, axis=1), 1e-12)
            # rho = <f - f_inf, b> / |b|^2  (linearised inverse depth, 1/m)
            rho = np.sum((flow.reshape(-1, 2) - f_inf) * b, axis=1) / bb
            # weight by how well the flow constrains rho: |b| in px per 1/m, saturating at 0.5 px m
            conf = conf * np.clip(np.sqrt(bb) / 0.5, 0.0, 1.0).reshape(gh, gw)
            # r = rho - rho_floor (0 on the floor)
            values = (rho - rho_floor_g).reshape(gh, gw)
            unsigned = np.maximum(rho, 0.0).reshape(gh, gw)
        else:
            values = mag
            unsigned = mag
        if c.spreading == "nearest":
            grid_val, grid_den = spread_nearest(values, conf)
            grid_uns, _ = spread_nearest(unsigned, conf)
            interp = cv2.INTER_NEAREST
        else:
            grid_val, grid_den = spread_normalized(values, conf, c.nc_sigma)
            grid_uns, _ = spread_normalized(unsigned, conf, c.nc_sigma)
            interp = cv2.INTER_LINEAR
        h, w = self.work_camera.height, self.work_camera.width
        step = c.grid_step

        def up(a: FloatArray, mode: int) -> F32:
            big = cv2.resize(a.astype(np.float32), (gw * step, gh * step), interpolation=mode)
            out = np.empty((h, w), np.float32)
            out[: gh * step, : gw * step] = big
            out[gh * step :, :] = out[gh * step - 1 : gh * step, :] if gh * step < h else out[gh * step :, :]
            out[:, gw * step :] = out[:, gw * step - 1 : gw * step] if gw * step < w else out[:, gw * step :]
            return out

        field = up(grid_val, interp)
        density = up(grid_den, cv2.INTER_LINEAR)
        uns = up(grid_uns, interp)
        smooth, log = filter_chain(field, c.median_size, c.gauss_sigma, c.log_sigma)
        local = cv2.GaussianBlur(uns, (0, 0), c.gauss_sigma + c.log_sigma, borderType=cv2.BORDER_REPLICATE)
        # scale = local mean + noise floor (px, or 1/m for the residual): weak flow is not trusted
        floor_noise = np.float32(c.noise_floor_rho if residual else c.noise_floor_px * self.cfg.work_width / 160.0)
        strength = log_edges(log, np.maximum(local, 0.0) + floor_noise, c.log_sigma, c.gauss_sigma)
        if c.confidence_mask:
            r = round(3.0 * c.log_sigma + c.median_size / 2.0)
            support = cv2.erode(density, np.ones((2 * r + 1, 2 * r + 1), np.uint8), borderType=cv2.BORDER_REPLICATE)
            strength = np.where(support >= c.min_density, strength, 0.0).astype(np.float32)
        edge = strength > c.edge_threshold

        # sides of each edge: a = field above, b = field below (label_offset px); only edge pixels
        k = c.label_offset
        ev_, eu_ = np.nonzero(edge)
        a64 = smooth[np.maximum(ev_ - k, 0), eu_].astype(np.float64)
        b64 = smooth[np.minimum(ev_ + k, h - 1), eu_].astype(np.float64)
        floor_region = np.arange(h, dtype=np.float32)[:, None] > g.horizon + c.horizon_margin
        in_floor = floor_region[ev_, eu_]
        tau = c.label_tau
        if residual:
            rf = g.rho_floor_ref[ev_, eu_]
            ref = rf * tau
            fref = rf * c.floor_tau
            # p_drop = sigmoid(4 (-a / (tau rho_floor) - 1)) * exp(-(b / (floor_tau rho_floor))^2 / 2)
            p_drop = _sigmoid(4.0 * (-a64 / ref - 1.0)) * np.exp(-0.5 * (b64 / fref) ** 2)
            # p_over = sigmoid(4 (max(a, b) / (tau rho_floor) - 1))
            p_over = _sigmoid(4.0 * (np.maximum(a64, b64) / ref - 1.0))
            p_drop = np.where(in_floor, p_drop, 0.0)
            tot = p_drop + p_over
            scale_p = np.where(tot > 1.0, 1.0 / np.maximum(tot, 1e-9), 1.0)
            p_drop *= scale_p
            p_over *= scale_p
        else:
            mean_ab = np.maximum(0.5 * (a64 + b64), 1e-6)
            # p_drop = sigmoid((b - a) / (tau (a + b) / 2))
            p_d = _sigmoid((b64 - a64) / (tau * mean_ab))
            p_drop = np.where(in_floor, p_d, 0.0)
            p_over = np.where(in_floor, 1.0 - p_d, 1.0)
        # s = 1 - exp(-(e - e_thr) / e_scale)
        s_e = 1.0 - np.exp(-(strength[ev_, eu_].astype(np.float64) - c.edge_threshold) / c.edge_scale)
        d_e = density[ev_, eu_].astype(np.float64)
        llr_drop = np.zeros((h, w), np.float32)
        llr_over = np.zeros((h, w), np.float32)
        # llr_h = L_h s p_h c
        llr_drop[ev_, eu_] = c.dropoff_llr * s_e * p_drop * d_e
        llr_over[ev_, eu_] = c.overhang_llr * s_e * p_over * d_e
        # no-edge pixels: valid floor view without a discontinuity nearby
        near_edge = cv2.dilate(edge.astype(np.uint8), np.ones((2 * k + 1, 2 * k + 1), np.uint8)) > 0
        quiet = floor_region & ~near_edge & (density >= c.min_density)
        if residual:
            floorlike = np.abs(smooth) < g.rho_floor_ref32 * np.float32(c.floor_tau)
            quiet &= floorlike
            llr_over[quiet] = np.float32(c.clear_llr) * density[quiet]
        llr_drop[quiet] = np.float32(c.floor_llr) * density[quiet]
        p_drop_img = np.zeros((h, w), np.float32)
        p_over_img = np.zeros((h, w), np.float32)
        p_drop_img[ev_, eu_] = p_drop
        p_over_img[ev_, eu_] = p_over
        return FlowEvidence(
            field=smooth,
            log=log.astype(np.float32),
            strength=np.where(edge, strength, 0.0).astype(np.float32),
            density=density,
            p_drop=p_drop_img,
            p_over=p_over_img,
            llr_drop=llr_drop,
            llr_over=llr_over,
            residual=residual,
        )

    # ------------------------------------------------------------------ image -> grid
    def to_grid(
        self, ev: FlowEvidence, window: GridWindow, odom_T_base: FloatArray, prev_T_curr: FloatArray | None
    ) -> CueObservation:
        """Map image-space LLRs to grid cells (see the module docstring)."""
        c = self.cfg
        g = self.geom
        h, w = self.work_camera.height, self.work_camera.width
        k = c.label_offset
        max_r = self.setup.max_range
        o = g.base_T_cam[:3, 3]
        llr_d = ev.llr_drop
        llr_o = ev.llr_over
        edge = ev.strength > 0
        ps = c.pixel_stride
        # --- drop-off: edge pixels -> floor points of the rows from the edge up to drop_rows above it
        # (the lip and the unseen drop behind it); quiet pixels -> own floor point
        vv, uu = np.nonzero(edge & (llr_d > 0))
        rows_off = np.array([k]) if c.drop_side == "near" else -np.arange(0, c.drop_rows + 1)
        vb = np.clip(vv[:, None] + rows_off[None, :], 0, h - 1)
        drop_idx = [(vb * w + uu[:, None]).ravel()]
        drop_val = [np.repeat(llr_d[vv, uu].astype(np.float64), len(rows_off))]
        drop_hz = [np.ones(vb.size, bool)]
        qv, qu = np.nonzero(~edge[::ps, ::ps] & (llr_d[::ps, ::ps] != 0))
        qv, qu = qv * ps, qu * ps
        drop_idx.append(qv * w + qu)
        drop_val.append(llr_d[qv, qu].astype(np.float64))
        drop_hz.append(np.zeros(len(qv), bool))
        idx = np.concatenate(drop_idx)
        pts = g.floor_base[idx]
        ok = g.floor_valid[idx] & (np.hypot(pts[:, 0] - o[0], pts[:, 1] - o[1]) <= max_r)
        drop_xy = pts[ok, :2]
        drop = _cells(
            window, odom_T_base, drop_xy, np.concatenate(drop_val)[ok], np.concatenate(drop_hz)[ok], c.hazard_fraction
        )

        # --- overhang
        ov, ou = np.nonzero(edge[:, ::ps] & (llr_o[:, ::ps] > 0))
        ou = ou * ps
        xy_list: list[FloatArray] = []
        val_list: list[FloatArray] = []
        hz_list: list[BoolArray] = []
        if len(ov):
            pix = ov * w + ou
            rays = g.rays_base[pix]
            vals = llr_o[ov, ou].astype(np.float64)
            placed = np.zeros(len(pix), bool)
            if ev.residual and prev_T_curr is not None:
                # depth of the nearer side: rho = field + rho_floor at the side with the larger field
                side_v = np.where(
                    ev.field[np.maximum(ov - k, 0), ou] > ev.field[np.minimum(ov + k, h - 1), ou],
                    np.maximum(ov - k, 0),
                    np.minimum(ov + k, h - 1),
                )
                sp = side_v * w + ou
                fl = g.floor_base[sp]
                fl_cam_z = np.where(g.floor_valid[sp], ((fl - o) @ g.base_T_cam[:3, :3])[:, 2], np.inf)
                rho = ev.field[side_v, ou].astype(np.float64) + np.where(np.isfinite(fl_cam_z), 1.0 / fl_cam_z, 0.0)
                good = rho > 1.0 / max(4.0 * max_r, 1e-3)
                Z = np.where(good, 1.0 / np.maximum(rho, 1e-9), np.nan)
                P = o + Z[:, None] * g.rays_base[sp]
                inband = good & (P[:, 2] >= self.setup.band_min) & (P[:, 2] <= self.setup.band_max)
                inband &= np.hypot(P[:, 0] - o[0], P[:, 1] - o[1]) <= max_r
                xy_list.append(P[inband, :2])
                val_list.append(vals[inband])
                hz_list.append(np.ones(int(inband.sum()), bool))
                placed = good  # a measured depth outside the band is not an overhang
            rest = ~placed
            if np.any(rest):
                xy, v = _band_footprint(
                    o, rays[rest], vals[rest], self.setup.band_min, self.setup.band_max, max_r, self.setup.resolution
                )
                xy_list.append(xy)
                val_list.append(v)
                hz_list.append(np.ones(len(v), bool))
        qv, qu = np.nonzero(~edge[::ps, ::ps] & (llr_o[::ps, ::ps] < 0))
        qv, qu = qv * ps, qu * ps
        if len(qv):
            pts = g.floor_base[qv * w + qu]
            okq = g.floor_valid[qv * w + qu] & (np.hypot(pts[:, 0] - o[0], pts[:, 1] - o[1]) <= max_r)
            xy_list.append(pts[okq, :2])
            val_list.append(llr_o[qv, qu][okq].astype(np.float64))
            hz_list.append(np.zeros(int(okq.sum()), bool))
        if xy_list:
            over = _cells(
                window,
                odom_T_base,
                np.concatenate(xy_list),
                np.concatenate(val_list),
                np.concatenate(hz_list),
                c.hazard_fraction,
            )
        else:
            over = (np.zeros(window.shape, np.float32), np.zeros(window.shape, bool))
        return CueObservation(
            llr={HazardClass.DROPOFF: drop[0], HazardClass.OVERHANG: over[0]},
            observed={HazardClass.DROPOFF: drop[1], HazardClass.OVERHANG: over[1]},
            image_llr={HazardClass.DROPOFF: ev.llr_drop, HazardClass.OVERHANG: ev.llr_over},
        )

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
        ev = self.evidence_from_flow(flow, conf, prev_T_curr)
        if ev is None:
            return None
        return self.to_grid(ev, ctx.window, ctx.odom_T_base, prev_T_curr)


def _band_footprint(
    origin: FloatArray,
    rays: FloatArray,
    values: FloatArray,
    band_min: float,
    band_max: float,
    max_range: float,
    resolution: float,
) -> tuple[FloatArray, FloatArray]:
    """Spread each ray's value evenly over its horizontal footprint inside the height band.

    Parameters
    ----------
    origin : ndarray, shape (3,)
        Camera centre in base (m).
    rays : ndarray, shape (N, 3)
        Ray directions in base.
    values : ndarray, shape (N,)
        LLR L per ray for "the hazard is somewhere on this stretch"; a stretch of n cells gives
        each cell ``log(1 + (exp(L) - 1) / n)``.

    Returns
    -------
    xy : ndarray, shape (M, 2)
        Sample points in base (m).
    v : ndarray, shape (M,)
    """
    horiz = np.hypot(rays[:, 0], rays[:, 1])
    horiz = np.where(horiz > 1e-9, horiz, 1e-9)
    dz = rays[:, 2] / horiz  # height change per horizontal metre
    with np.errstate(divide="ignore", invalid="ignore"):
        # horizontal distance where the ray height o_z + d dz reaches a band limit: d = (z_lim - o_z) / dz
        da = (band_min - origin[2]) / dz
        db = (band_max - origin[2]) / dz
    lo = np.nan_to_num(np.minimum(da, db), nan=0.0, neginf=0.0, posinf=max_range)
    hi = np.nan_to_num(np.maximum(da, db), nan=max_range, neginf=0.0, posinf=max_range)
    inside_now = (origin[2] >= band_min) & (origin[2] <= band_max)
    flat = np.abs(dz) < 1e-9
    lo = np.where(flat, 0.0, np.clip(lo, 0.0, max_range))
    hi = np.where(flat, max_range if inside_now else 0.0, np.clip(hi, 0.0, max_range))
    length = np.maximum(hi - lo, 0.0)
    n = np.where(length > 0, np.ceil(length / resolution).astype(int) + 1, 0)
    if n.sum() == 0:
        return np.zeros((0, 2)), np.zeros(0)
    idx = np.repeat(np.arange(len(rays)), n)
    kk = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
    frac = kk / np.maximum(n[idx] - 1, 1)
    d = lo[idx] + frac * length[idx]
    dirs = rays[idx, :2] / horiz[idx, None]
    # the hazard is in one of the n cells: per cell LR = 1 + (exp(L) - 1) / n
    per_cell = np.log1p(np.expm1(values) / np.maximum(n, 1))
    return origin[:2] + d[:, None] * dirs, per_cell[idx]


def _cells(
    window: GridWindow,
    odom_T_base: FloatArray,
    xy_base: FloatArray,
    values: FloatArray,
    hazard: BoolArray,
    hazard_fraction: float,
) -> tuple[F32, BoolArray]:
    """Per-cell LLR: mean of all readings, or mean of hazard readings when frequent enough.

    Parameters
    ----------
    xy_base : ndarray, shape (N, 2)
        Points in the base frame (m).
    values : ndarray, shape (N,)
    hazard : ndarray of bool, shape (N,)
    """
    if len(xy_base) == 0:
        return np.zeros(window.shape, np.float32), np.zeros(window.shape, bool)
    # p_odom = odom_R_base p_base + odom_t_base
    xy_odom = xy_base @ odom_T_base[:2, :2].T + odom_T_base[:2, 3]
    rows, cols, inside = window.cell_of(xy_odom)
    out = np.zeros(window.shape, np.float32)
    seen = np.zeros(window.shape, bool)
    if not np.any(inside):
        return out, seen
    flat = rows[inside] * window.cols + cols[inside]
    v = values[inside]
    hz = hazard[inside]
    # accumulate over the touched index range only (the window has ~58k cells, a frame touches a few k)
    lo = int(flat.min())
    f = flat - lo
    n = int(f.max()) + 1
    cnt = np.bincount(f, minlength=n)
    tot = np.bincount(f, weights=v, minlength=n)
    hcnt = np.bincount(f[hz], minlength=n)
    htot = np.bincount(f[hz], weights=v[hz], minlength=n)
    touched = np.flatnonzero(cnt)
    c_all, c_hz = cnt[touched], hcnt[touched]
    mean_all = tot[touched] / c_all
    mean_hz = htot[touched] / np.maximum(c_hz, 1)
    use_hz = (c_hz > 0) & (c_hz >= hazard_fraction * c_all)
    out.ravel()[touched + lo] = np.where(use_hz, mean_hz, mean_all)
    seen.ravel()[touched + lo] = True
    return out, seen
