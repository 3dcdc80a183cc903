"""Discontinuity detection of the flow-discontinuity cue: the field, the paper's filter chain, edges and labels."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.cues.flow_field import FlowGeometry, flow_terms, spread_nearest, spread_normalized_fields

if TYPE_CHECKING:
    from monohazard.cues.flow_discontinuity import FlowDiscontinuityConfig

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]
BoolArray = NDArray[np.bool_]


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


@dataclass(frozen=True)
class GridField:
    """The scalar field on the flow grid, before spreading (shape (gh, gw)).

    Attributes
    ----------
    values : ndarray
        Flow magnitude (px), or inverse-depth residual to the floor (1/m) when ``residual``.
    unsigned : ndarray
        Its unsigned scale (magnitude, or positive inverse depth), for the edge-strength normaliser.
    conf : ndarray
        Confidence in [0, 1].
    residual : bool
    """

    values: FloatArray
    unsigned: FloatArray
    conf: FloatArray
    residual: bool


def _sigmoid(x: FloatArray) -> FloatArray:
    return np.asarray(0.5 * (1.0 + np.tanh(0.5 * x)))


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


def grid_field(
    flow: FloatArray, conf: FloatArray, prev_T_curr: FloatArray | None, geom: FlowGeometry, min_flow: float
) -> GridField | None:
    """The field that is filtered: flow magnitude, or with metric motion the inverse-depth residual.

    Parameters
    ----------
    flow : ndarray, shape (gh, gw, 2)
        Flow current -> previous (work px) at the grid cell centres.
    conf : ndarray, shape (gh, gw)
        Confidence in [0, 1].
    prev_T_curr : ndarray, shape (4, 4) or None
        Metric motion of the base; None = paper mode (flow magnitude).
    geom : FlowGeometry
    min_flow : float
        Median flow (px) below which the frame says nothing.

    Returns
    -------
    GridField or None
        None when the frame has no usable flow (no support, or the robot stands still).
    """
    gh, gw = geom.grid_shape
    have = conf > 0
    if not np.any(have):
        return None
    mag = np.linalg.norm(flow, axis=2)
    if float(np.median(mag[have])) < min_flow:
        return None
    if prev_T_curr is None:
        return GridField(mag, mag, conf, False)
    # predicted_flow_terms at the cell centres, its motion-independent parts cached in geom
    f_inf, b = flow_terms(geom.camera, geom.cam_T_base, geom.base_T_cam, prev_T_curr, geom.grid_rays_cam, geom.grid_uv)
    rho_floor_g = geom.grid_rho_floor
    bb = np.maximum(np.sum(b * b, axis=1), 1e-12)
    # rho = <f - f_inf, b> / |b|^2  (linearised inverse depth, 1/m)
    rho = np.sum((flow.reshape(-1, 2) - f_inf) * b, axis=1) / bb
    # weight by how well the flow constrains rho: |b| in px per 1/m, saturating at 0.5 px m
    conf = conf * np.clip(np.sqrt(bb) / 0.5, 0.0, 1.0).reshape(gh, gw)
    # r = rho - rho_floor (0 on the floor)
    values = (rho - rho_floor_g).reshape(gh, gw)
    unsigned = np.maximum(rho, 0.0).reshape(gh, gw)
    return GridField(values, unsigned, conf, True)


def _upsample(a: FloatArray, shape: tuple[int, int], step: int, mode: int) -> F32:
    """Grid array (gh, gw) -> work image (h, w): resize by ``step``, replicate into the remainder."""
    h, w = shape
    gh, gw = a.shape
    big = cv2.resize(a.astype(np.float32), (gw * step, gh * step), interpolation=mode)
    out = np.empty((h, w), np.float32)
    out[: gh * step, : gw * step] = big
    out[gh * step :, :] = out[gh * step - 1 : gh * step, :] if gh * step < h else out[gh * step :, :]
    out[:, gw * step :] = out[:, gw * step - 1 : gw * step] if gw * step < w else out[:, gw * step :]
    return out


def label_edges(
    a: FloatArray, b: FloatArray, in_floor: BoolArray, rho_floor: FloatArray | None, c: FlowDiscontinuityConfig
) -> tuple[FloatArray, FloatArray]:
    """Drop-off and overhang shares (p_drop, p_over) of edge pixels from the field above (a) and below (b).

    ``rho_floor`` (the floor's inverse depth at the pixels) selects the residual-field rule; None
    the magnitude-field rule (module docstring of :mod:`monohazard.cues.flow_discontinuity`).
    """
    tau = c.label_tau
    if rho_floor is not None:
        ref = rho_floor * tau
        fref = rho_floor * c.floor_tau
        # p_drop = sigmoid(4 (-a / (tau rho_floor) - 1)) * exp(-(b / (floor_tau rho_floor))^2 / 2)
        p_drop = _sigmoid(4.0 * (-a / ref - 1.0)) * np.exp(-0.5 * (b / fref) ** 2)
        # p_over = sigmoid(4 (max(a, b) / (tau rho_floor) - 1))
        p_over = _sigmoid(4.0 * (np.maximum(a, b) / ref - 1.0))
        p_drop = np.where(in_floor, p_drop, 0.0)
        tot = p_drop + p_over
        scale_p = np.where(tot > 1.0, 1.0 / np.maximum(tot, 1e-9), 1.0)
        return p_drop * scale_p, p_over * scale_p
    mean_ab = np.maximum(0.5 * (a + b), 1e-6)
    # p_drop = sigmoid((b - a) / (tau (a + b) / 2))
    p_d = _sigmoid((b - a) / (tau * mean_ab))
    return np.where(in_floor, p_d, 0.0), np.where(in_floor, 1.0 - p_d, 1.0)


def evidence_from_flow(
    flow: FloatArray,
    conf: FloatArray,
    prev_T_curr: FloatArray | None,
    geom: FlowGeometry,
    c: FlowDiscontinuityConfig,
) -> FlowEvidence | None:
    """Image-space evidence from grid flow: field -> spreading -> filter chain -> edges -> labels -> LLRs.

    Parameters
    ----------
    flow : ndarray, shape (gh, gw, 2)
        Flow current -> previous (work px) at the grid cell centres.
    conf : ndarray, shape (gh, gw)
        Confidence in [0, 1].
    prev_T_curr : ndarray, shape (4, 4) or None
        Metric motion of the base; None = paper mode (flow magnitude).
    geom : FlowGeometry
        Geometry of the work image.
    c : FlowDiscontinuityConfig

    Returns
    -------
    FlowEvidence or None
        None when the frame has no usable flow (no support, or the robot stands still).
    """
    gf = grid_field(flow, conf, prev_T_curr, geom, c.min_flow)
    if gf is None:
        return None
    return dense_evidence(spread_field(gf, c), geom, c)


@dataclass(frozen=True)
class SpreadField:
    """The grid field after spreading (shape (gh, gw)): what the dense chain of :func:`dense_evidence` starts from.

    Attributes
    ----------
    values, unsigned : ndarray, float64
        Spread field and its unsigned scale (:class:`GridField`).
    density : ndarray, float64
        Support density in [0, 1] per grid cell.
    interp : int
        OpenCV interpolation that takes ``values`` and ``unsigned`` to the work image.
    residual : bool
    """

    values: FloatArray
    unsigned: FloatArray
    density: FloatArray
    interp: int
    residual: bool


def spread_field(gf: GridField, c: FlowDiscontinuityConfig) -> SpreadField:
    """Spreading of the grid field into feature-poor cells (``c.spreading``: nearest or normalized convolution)."""
    if c.spreading == "nearest":
        grid_val, grid_den = spread_nearest(gf.values, gf.conf)
        grid_uns, _ = spread_nearest(gf.unsigned, gf.conf)
        return SpreadField(grid_val, grid_uns, grid_den, cv2.INTER_NEAREST, gf.residual)
    # spread_normalized of both fields, the confidence's blurs made once
    (grid_val, grid_uns), grid_den = spread_normalized_fields([gf.values, gf.unsigned], gf.conf, c.nc_sigma)
    return SpreadField(grid_val, grid_uns, grid_den, cv2.INTER_LINEAR, gf.residual)


def below_min_density(sf: SpreadField, c: FlowDiscontinuityConfig) -> bool:
    """True when :func:`dense_evidence` can only return all-zero LLRs and no edge: every grid cell's density is
    below ``min_density`` and the confidence mask is on.

    The work-image density is the grid density interpolated linearly (weights >= 0 summing to 1), so no pixel
    exceeds the largest cell (up to float32 rounding: the test keeps a relative margin of 1e-4); the mask's
    support, an erosion of it, is no larger. So no edge passes the mask and no quiet pixel reaches
    ``min_density``: every LLR is 0 (the flow cue's textureless-floor frames, train 1027).
    """
    if not c.confidence_mask or c.min_density <= 0:
        return False
    return float(np.max(sf.density)) * (1.0 + 1e-4) < c.min_density


def dense_evidence(sf: SpreadField, geom: FlowGeometry, c: FlowDiscontinuityConfig) -> FlowEvidence:
    """The dense part of :func:`evidence_from_flow`: upsampling, filter chain, edges, labels, LLRs (work image)."""
    residual = sf.residual
    grid_val, grid_uns, grid_den, interp = sf.values, sf.unsigned, sf.density, sf.interp
    h, w = geom.camera.height, geom.camera.width
    field = _upsample(grid_val, (h, w), c.grid_step, interp)
    density = _upsample(grid_den, (h, w), c.grid_step, cv2.INTER_LINEAR)
    uns = _upsample(grid_uns, (h, w), c.grid_step, interp)
    smooth, log = filter_chain(field, c.median_size, c.gauss_sigma, c.log_sigma)
    local = cv2.GaussianBlur(uns, (0, 0), c.gauss_sigma + c.log_sigma, borderType=cv2.BORDER_REPLICATE)
    # scale = local mean + noise floor (px, or 1/m for the residual): weak flow is not trusted
    floor_noise = np.float32(c.noise_floor_rho if residual else c.noise_floor_px * c.work_width / 160.0)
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
    floor_region = np.arange(h, dtype=np.float32)[:, None] > geom.horizon + c.horizon_margin
    p_drop, p_over = label_edges(
        a64, b64, floor_region[ev_, eu_], geom.rho_floor_ref[ev_, eu_] if residual else None, c
    )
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
        floorlike = np.abs(smooth) < geom.rho_floor_ref32 * np.float32(c.floor_tau)
        quiet &= floorlike
    # flat-index scatters (the same pixels as llr[quiet] = ..., faster)
    qi = np.flatnonzero(quiet)
    d_q = np.take(density, qi)
    if residual:
        llr_over.reshape(-1)[qi] = np.float32(c.clear_llr) * d_q
    llr_drop.reshape(-1)[qi] = np.float32(c.floor_llr) * d_q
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
