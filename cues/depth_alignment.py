"""Per-frame alignment of relative depth to the floor seen near the robot.

A monocular network gives depth up to an unknown affine map. The camera's height and
attitude fix the metric depth of every floor pixel, so the pixels the ground homography
says *should* be floor (below the horizon, between ``min_range`` and ``near_range`` of the
camera) determine the map -- provided most of them really are floor. Drop-off, obstacle
and robot-body pixels in that region are not, so the fit is robust: RANSAC on pairs of
pixels, then Huber IRLS on the inliers, both with a fixed seed.

Model
-----
For a floor pixel with known metric depth ``z`` (along the optical axis) and prediction
``p`` the target is ``t = z`` for ``relative`` and ``t = 1 / z`` for ``inverse_relative``
depth, and ``t = s p + b``. Residuals are relative, ``r = (s p + b - t) / t``, which for
both kinds is (to first order) the relative depth error ``dz / z``, so one threshold
serves both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from monohazard.cues.depth_models import DepthKind, output_camera
from monohazard.geometry.camera import PinholeCamera, ground_points
from monohazard.geometry.transforms import invert

FloatArray = NDArray[np.float64]


class FloorAlignmentConfig(BaseModel):
    """Parameters of :func:`fit_floor_alignment` and :class:`FloorAligner` (lengths in m)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    min_range: float = Field(default=0.3, ge=0, description="nearest floor used, horizontal distance from camera (m)")
    near_range: float = Field(default=3.0, gt=0, description="farthest floor used (m)")
    bottom_margin: float = Field(default=0.0, ge=0, lt=1, description="ignore this share of rows at the bottom")
    sample_stride: int = Field(default=4, ge=1, le=64, description="sample every n-th depth-map pixel")
    ransac_iterations: int = Field(default=128, ge=1, le=10000, description="RANSAC pair samples")
    inlier_threshold: float = Field(default=0.05, gt=0, description="|relative depth error| of an inlier")
    huber_delta: float = Field(default=0.02, gt=0, description="Huber knee of the IRLS refinement (relative)")
    irls_iterations: int = Field(default=10, ge=0, le=100, description="IRLS refinement steps")
    min_inliers: int = Field(default=30, ge=2, description="fewest inliers of an accepted fit")
    min_inlier_fraction: float = Field(default=0.4, gt=0, le=1, description="smallest accepted inlier share")
    max_residual: float = Field(default=0.04, gt=0, description="largest accepted inlier RMS relative residual")
    min_depth_ratio: float = Field(default=1.3, ge=1, description="inlier max/min floor depth (else s, b degenerate)")
    seed: int = Field(default=0, description="RANSAC seed (every frame starts from it)")

    @model_validator(mode="after")
    def _ranges(self) -> FloorAlignmentConfig:
        if self.near_range <= self.min_range:
            raise ValueError(f"near_range ({self.near_range}) must exceed min_range ({self.min_range})")
        return self


@dataclass(frozen=True)
class AlignmentResult:
    """Outcome of one floor alignment.

    Attributes
    ----------
    ok : bool
        The fit passed every acceptance test; only then use ``scale`` and ``shift``.
    scale, shift : float
        ``s`` and ``b`` of ``t = s p + b`` (``t`` = metric depth, or inverse depth in 1/m).
    inlier_fraction : float
        Share of floor-region samples within ``inlier_threshold``.
    residual : float
        RMS relative residual of the inliers (dimensionless, ~ relative depth error).
    n_samples, n_inliers : int
    reason : str
        Why the fit was rejected ("" when ``ok``).
    """

    ok: bool
    scale: float
    shift: float
    inlier_fraction: float
    residual: float
    n_samples: int
    n_inliers: int
    reason: str = ""


@dataclass(frozen=True)
class FloorRegion:
    """Depth-map pixels expected to see floor, and their metric floor depth.

    Attributes
    ----------
    rows, cols : ndarray of int, shape (N,)
        Pixel indices in the depth map.
    depth : ndarray, shape (N,)
        Depth along the optical axis (m) of the floor at those pixels.
    """

    rows: NDArray[np.intp]
    cols: NDArray[np.intp]
    depth: FloatArray


def floor_region(camera: PinholeCamera, base_T_cam: FloatArray, cfg: FloorAlignmentConfig) -> FloorRegion:
    """Sampled pixels of ``camera`` whose rays meet the floor within the configured ranges.

    Parameters
    ----------
    camera : PinholeCamera
        Intrinsics of the depth map (see :func:`monohazard.cues.depth_models.output_camera`).
    base_T_cam : ndarray, shape (4, 4)
    cfg : FloorAlignmentConfig
    """
    st = cfg.sample_stride
    vs, us = np.mgrid[st // 2 : camera.height : st, st // 2 : camera.width : st]
    keep_rows = vs < camera.height * (1.0 - cfg.bottom_margin)
    vs, us = vs[keep_rows], us[keep_rows]
    uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
    P, valid = ground_points(camera, base_T_cam, uv)
    o = base_T_cam[:3, 3]
    horiz = np.hypot(P[:, 0] - o[0], P[:, 1] - o[1])
    with np.errstate(invalid="ignore"):
        sel = valid & (horiz >= cfg.min_range) & (horiz <= cfg.near_range)
    cam_T_base = invert(base_T_cam)
    # floor depth along the optical axis: z_cam of the floor point in the optical frame
    z = P[sel] @ cam_T_base[2, :3] + cam_T_base[2, 3]
    return FloorRegion(rows=vs.ravel()[sel].astype(np.intp), cols=us.ravel()[sel].astype(np.intp), depth=z)


def _fail(
    reason: str,
    n: int,
    s: float = float("nan"),
    b: float = float("nan"),
    frac: float = 0.0,
    res: float = float("nan"),
    n_in: int = 0,
) -> AlignmentResult:
    return AlignmentResult(False, s, b, frac, res, n, n_in, reason)


def _weighted_line(p: FloatArray, t: FloatArray, w: FloatArray) -> tuple[float, float]:
    """Minimise sum w_i ((s p_i + b - t_i) / t_i)^2 over (s, b)."""
    # rows [p_i, 1] / t_i and right-hand side t_i / t_i = 1, each scaled by sqrt(w_i)
    sw = np.sqrt(w) / t
    A = np.column_stack([p * sw, sw])
    sol, *_ = np.linalg.lstsq(A, t * sw, rcond=None)
    return float(sol[0]), float(sol[1])


def fit_floor_alignment(
    pred: FloatArray, floor_depth: FloatArray, kind: DepthKind, cfg: FloorAlignmentConfig
) -> AlignmentResult:
    """Robust affine fit of predictions to known floor depth.

    Parameters
    ----------
    pred : ndarray, shape (N,)
        Network output at floor-region pixels (non-finite entries are dropped).
    floor_depth : ndarray, shape (N,)
        Metric floor depth along the optical axis at the same pixels (m, > 0).
    kind : DepthKind
        ``relative`` or ``metric`` fit ``z = s p + b``; ``inverse_relative`` fits
        ``1 / z = s p + b``.
    cfg : FloorAlignmentConfig

    Returns
    -------
    AlignmentResult
    """
    p = np.asarray(pred, dtype=np.float64).ravel()
    z = np.asarray(floor_depth, dtype=np.float64).ravel()
    ok = np.isfinite(p) & np.isfinite(z) & (z > 0)
    p, z = p[ok], z[ok]
    n = p.size
    if n < cfg.min_inliers:
        return _fail(f"too few floor-region pixels ({n} < {cfg.min_inliers})", n)
    # target: t = z (relative, metric) or t = 1 / z (inverse_relative)
    t = 1.0 / z if kind is DepthKind.INVERSE_RELATIVE else z
    thr = cfg.inlier_threshold

    # --- RANSAC on pixel pairs, MSAC score sum_i min(r_i^2, thr^2)
    rng = np.random.default_rng(cfg.seed)
    i = rng.integers(0, n, cfg.ransac_iterations)
    j = rng.integers(0, n, cfg.ransac_iterations)
    dp = p[i] - p[j]
    spread = float(np.ptp(p))
    good = np.abs(dp) > 1e-6 * max(spread, 1e-12)
    if not np.any(good):
        return _fail("prediction is constant over the floor region", n)
    i, j, dp = i[good], j[good], dp[good]
    # two samples fix the line: s = (t_i - t_j) / (p_i - p_j), b = t_i - s p_i
    s_c = (t[i] - t[j]) / dp
    b_c = t[i] - s_c * p[i]
    pos = s_c > 0
    if not np.any(pos):
        return _fail("no candidate with positive scale (prediction anti-correlated with floor depth)", n)
    s_c, b_c = s_c[pos], b_c[pos]
    # r = (s p + b - t) / t, for every candidate (K, N)
    r = (s_c[:, None] * p[None, :] + b_c[:, None] - t[None, :]) / t[None, :]
    cost = np.minimum(r * r, thr * thr).sum(axis=1)
    k = int(np.argmin(cost))
    s, b = float(s_c[k]), float(b_c[k])

    # --- IRLS with a Huber loss on the current inliers
    for _ in range(cfg.irls_iterations):
        r1 = (s * p + b - t) / t
        inl = np.abs(r1) < thr
        if inl.sum() < 2:
            break
        a = np.abs(r1[inl])
        # Huber weight: 1 inside the knee, delta / |r| outside
        w = np.where(a <= cfg.huber_delta, 1.0, cfg.huber_delta / np.maximum(a, 1e-12))
        s_new, b_new = _weighted_line(p[inl], t[inl], w)
        converged = abs(s_new - s) <= 1e-10 * abs(s) and abs(b_new - b) <= 1e-10 * max(abs(b), abs(s))
        s, b = s_new, b_new
        if converged:
            break

    r_fin = (s * p + b - t) / t
    inl = np.abs(r_fin) < thr
    n_in = int(inl.sum())
    frac = n_in / n
    res = float(np.sqrt(np.mean(r_fin[inl] ** 2))) if n_in else float("nan")
    if s <= 0 or not np.isfinite(s) or not np.isfinite(b):
        return _fail(f"non-positive scale s={s:.4g}", n, s, b, frac, res, n_in)
    if n_in < cfg.min_inliers:
        return _fail(f"too few inliers ({n_in} < {cfg.min_inliers})", n, s, b, frac, res, n_in)
    if frac < cfg.min_inlier_fraction:
        return _fail(f"inlier fraction {frac:.2f} < {cfg.min_inlier_fraction}", n, s, b, frac, res, n_in)
    if not res <= cfg.max_residual:
        return _fail(f"inlier residual {res:.3f} > {cfg.max_residual}", n, s, b, frac, res, n_in)
    zi = z[inl]
    ratio = float(zi.max() / zi.min())
    if ratio < cfg.min_depth_ratio:
        return _fail(
            f"inliers span too little depth (max/min {ratio:.2f} < {cfg.min_depth_ratio})", n, s, b, frac, res, n_in
        )
    return AlignmentResult(True, s, b, frac, res, n, n_in)


def apply_alignment(pred: NDArray[np.floating], kind: DepthKind, result: AlignmentResult) -> NDArray[np.float32]:
    """Metric depth (m) from a prediction and an accepted alignment.

    Parameters
    ----------
    pred : ndarray, shape (H', W')
    kind : DepthKind
    result : AlignmentResult
        Must be ``ok``.

    Returns
    -------
    ndarray, shape (H', W'), float32
        Depth along the optical axis; NaN where the aligned depth (or disparity) is not
        positive, i.e. no reading.
    """
    p = np.asarray(pred, dtype=np.float64)
    # t = s p + b
    t = result.scale * p + result.shift
    with np.errstate(divide="ignore", invalid="ignore"):
        # relative: z = t;  inverse_relative: z = 1 / t (t <= 0 is "at or beyond infinity")
        z = 1.0 / t if kind is DepthKind.INVERSE_RELATIVE else t
    return np.where(np.isfinite(z) & (z > 0), z, np.nan).astype(np.float32)


class FloorAligner:
    """Aligns whole depth maps; caches the floor region per depth-map size.

    Parameters
    ----------
    cfg : FloorAlignmentConfig
    camera : PinholeCamera
        Full-resolution intrinsics of the image the network saw.
    base_T_cam : ndarray, shape (4, 4)
    """

    def __init__(self, cfg: FloorAlignmentConfig, camera: PinholeCamera, base_T_cam: FloatArray) -> None:
        self.cfg = cfg
        self.camera = camera
        self.base_T_cam = np.asarray(base_T_cam, dtype=np.float64)
        self._regions: dict[tuple[int, int], FloorRegion] = {}

    def region(self, shape: tuple[int, int]) -> FloorRegion:
        """Floor region of a depth map of ``shape`` = (H', W')."""
        key = (int(shape[0]), int(shape[1]))
        if key not in self._regions:
            cam = output_camera(self.camera, key[1], key[0])
            self._regions[key] = floor_region(cam, self.base_T_cam, self.cfg)
        return self._regions[key]

    def fit(self, pred: NDArray[np.floating], kind: DepthKind) -> AlignmentResult:
        """Fit ``s, b`` on the floor region of ``pred`` (shape (H', W'))."""
        reg = self.region(pred.shape[:2])
        return fit_floor_alignment(np.asarray(pred)[reg.rows, reg.cols], reg.depth, kind, self.cfg)
