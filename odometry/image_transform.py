"""The paper's image transform (sections V-E, VI-A) and planar metric motion from floor matches.

Pipeline per frame pair (``detector="sift"``, the paper's method):

1. Harris corners: structure tensor smoothed with a Gaussian of sigma 1.7 px, non-maximum
   suppression over a radius of 2 px, the strongest ``max_corners`` kept.
2. SIFT descriptors computed at those corners with a support radius of ~7 px (upright).
3. Nearest-neighbour matching by descriptor distance (mutual nearest neighbours), the best
   ``max_pairs`` (100) pairs kept.
4. RANSAC similarity transform: 1000 iterations at most, 1.25 px inlier distance, 99 %
   confidence (``cv2.estimateAffinePartial2D``), giving ``image_T_previmage`` (3, 3) that maps
   previous-frame pixels to current-frame pixels.

The similarity has no metric scale. The floor does: matches below the horizon are mapped to
floor points in the base frame through the floor homography (:func:`monohazard.geometry.camera.ground_points`)
and a 2D rigid transform between the two floor point sets (RANSAC + Kabsch) gives
``prev_T_curr`` in metres (:func:`planar_motion_from_floor`). Floor matches are taken from all
mutual matches below the horizon, not only the similarity's inliers: under forward motion the
floor's image motion is a strong homography, so few floor points fit a global similarity.

Faster front ends, chosen by ``detector``: ``"orb"`` (FAST + rBRIEF, Hamming matching) and
``"klt"`` (Shi-Tomasi corners tracked by pyramidal Lucas-Kanade optical flow, no descriptors).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.errors import GeometryError
from monohazard.flow import track_lk
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera, floor_homography, ground_points, horizon_row
from monohazard.geometry.transforms import se2, se3_from_se2
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.errors import OdometryError

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
Detector = Literal["sift", "orb", "klt"]


class FeatureParams(BaseModel):
    """Front-end parameters shared by the image transform and visual odometry (all in pixels)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    detector: Detector = Field(default="sift", description="sift (paper: Harris + SIFT), orb, or klt (LK tracking)")
    harris_sigma: float = Field(default=1.7, gt=0, description="Gaussian sigma of the Harris structure tensor, px")
    harris_radius: int = Field(default=2, ge=1, description="non-maximum suppression radius, px")
    harris_k: float = Field(default=0.04, gt=0, lt=0.25, description="Harris det - k trace^2 constant")
    max_corners: int = Field(default=500, ge=8, description="strongest corners kept per frame")
    descriptor_radius: float = Field(default=7.0, gt=0, description="SIFT descriptor support radius, px")
    max_pairs: int = Field(default=100, ge=3, description="best matches used for the similarity (paper: 100)")
    ransac_iterations: int = Field(default=1000, ge=1, description="RANSAC iteration cap (paper: 1000)")
    ransac_threshold: float = Field(default=1.25, gt=0, description="RANSAC inlier distance, px (paper: 1.25)")
    ransac_confidence: float = Field(default=0.99, gt=0, lt=1, description="RANSAC confidence (paper: 0.99)")
    orb_levels: int = Field(default=4, ge=1, description="ORB pyramid levels (scale factor 1.2)")
    min_matches: int = Field(default=8, ge=3, description="fewer matches than this is a tracking failure")
    klt_window: int = Field(default=21, ge=5, description="Lucas-Kanade window side, px")
    klt_levels: int = Field(default=3, ge=0, description="Lucas-Kanade pyramid levels above the base image")
    klt_min_distance: float = Field(default=8.0, gt=0, description="min distance between KLT corners, px")
    klt_max_error: float = Field(default=1.0, gt=0, description="forward-backward check tolerance, px")
    klt_fb_check: bool = Field(default=True, description="track back and reject inconsistent tracks (2x cost)")
    klt_quality: float = Field(default=0.005, gt=0, lt=1, description="Shi-Tomasi quality level (fraction of the best)")
    klt_grid: tuple[int, int] = Field(
        default=(1, 1),
        description="detection buckets (columns, rows) over the mask's bounding box; corners are "
        "detected per bucket (quality relative to the bucket's best) so weak textures get features too",
    )
    klt_redetect: float = Field(
        default=0.5, gt=0, le=1, description="detect new corners when fewer than this fraction of max_corners survive"
    )


class FloorParams(BaseModel):
    """Which matches count as floor matches and how the metric planar motion is fitted."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    horizon_margin: float = Field(default=20.0, ge=0, description="floor features start this many px below the horizon")
    max_range: float = Field(default=6.0, gt=0, description="floor points farther than this (m) are ignored")
    ransac_threshold: float = Field(default=1.5, gt=0, description="floor RANSAC inlier distance in the image, px")
    ransac_iterations: int = Field(default=200, ge=1, description="floor RANSAC hypotheses (2-point, vectorised)")
    ransac_points: int = Field(default=100, ge=3, description="hypotheses are scored on at most this many matches")
    min_inliers: int = Field(default=8, ge=3, description="fewer floor inliers than this: no metric motion")
    min_inlier_ratio: float = Field(
        default=0.0,
        ge=0,
        lt=1,
        description="fewer floor inliers than this fraction of the floor-band matches: no "
        "metric motion (a wall or furniture fills the floor band; its bottom rows mimic a faster floor motion)",
    )
    pixel_sigma: float = Field(default=0.5, gt=0, description="feature position noise, px (for the covariance)")
    parallax_weight: bool = Field(
        default=True,
        description="weight each match's RANSAC cost by its floor parallax (d0 / d)^2: near floor "
        "points move most per metre and are the likeliest to be floor (lower or raised planes, walls and furniture "
        "bottoms appear farther up the image)",
    )
    gate_sigmas: float = Field(
        default=3.5,
        gt=0,
        description="with a motion prediction, hypotheses farther than this many sigmas "
        "(Mahalanobis, x y yaw) from it are rejected",
    )


#: Floor-fit defaults for the rendered wheelchair scenes (level camera 1 m high, floor from 2.1 m): beyond
#: ~3.5 m the floor band is dominated by lower levels, walls and furniture bottoms that mimic a floor moving
#: at another speed; rendered KLT/descriptor positions are good to ~0.1 px.
def wheelchair_floor() -> FloorParams:
    """The default floor fit of the motion sources (see above)."""
    return FloorParams(ransac_threshold=0.5, max_range=3.5, min_inlier_ratio=0.6)


class ImageTransformConfig(FeatureParams):
    """The paper's image similarity transform, plus metric planar motion from floor matches."""

    kind: Literal["image_transform"] = "image_transform"
    metric_from_floor: bool = Field(default=True, description="derive metric prev_T_curr from floor matches")
    # The generic floor fit (6 m, 1.5 px), not wheelchair_floor(): this source matches over the whole image, so
    # few of its matches lie within 3.5 m, and descriptor keypoints are too coarse for a 0.5 px threshold.
    floor: FloorParams = Field(default_factory=FloorParams)
    unmetric_sigma: float = Field(default=1.0, gt=0, description="std dev (m, rad) reported when motion is not metric")


# ----------------------------------------------------------------------------------------------
# Harris corners, similarity transform
# ----------------------------------------------------------------------------------------------


def harris_corners(
    gray: NDArray[np.uint8],
    sigma: float,
    radius: int,
    max_corners: int,
    k: float = 0.04,
    mask: NDArray[np.uint8] | None = None,
) -> FloatArray:
    """Harris corners, strongest first.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    sigma : float
        Gaussian sigma (px) integrating the structure tensor.
    radius : int
        Non-maximum suppression radius (px).
    max_corners : int
        How many of the strongest local maxima to return.
    k : float
        Harris constant.
    mask : ndarray, shape (H, W), uint8, optional
        Non-zero where corners are allowed.

    Returns
    -------
    ndarray, shape (N, 2)
        Corner pixels (u, v), N <= max_corners.
    """
    g = gray.astype(np.float32)
    Ix = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3, scale=1.0 / 8.0)
    Iy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3, scale=1.0 / 8.0)
    # M = G_sigma * [Ix^2, IxIy; IxIy, Iy^2]
    Sxx = cv2.GaussianBlur(Ix * Ix, (0, 0), sigma)
    Syy = cv2.GaussianBlur(Iy * Iy, (0, 0), sigma)
    Sxy = cv2.GaussianBlur(Ix * Iy, (0, 0), sigma)
    # R = det(M) - k trace(M)^2
    R = Sxx * Syy - Sxy * Sxy - np.float32(k) * (Sxx + Syy) ** 2
    side = 2 * radius + 1
    local_max = cv2.dilate(R, np.ones((side, side), np.uint8))
    border = max(radius, int(np.ceil(3 * sigma)))
    keep = (local_max <= R) & (R > 0)
    keep[:border] = False
    keep[-border:] = False
    keep[:, :border] = False
    keep[:, -border:] = False
    if mask is not None:
        keep &= mask > 0
    vs, us = np.nonzero(keep)
    if us.size == 0:
        return np.zeros((0, 2))
    resp = R[vs, us]
    if us.size > max_corners:
        top = np.argpartition(-resp, max_corners - 1)[:max_corners]
        us, vs, resp = us[top], vs[top], resp[top]
    order = np.argsort(-resp)
    return np.column_stack([us[order], vs[order]]).astype(np.float64)


def similarity_transform(
    prev_uv: FloatArray, curr_uv: FloatArray, threshold: float, iterations: int, confidence: float
) -> tuple[FloatArray, BoolArray] | None:
    """RANSAC similarity (rotation, uniform scale, shift) mapping previous to current pixels.

    Parameters
    ----------
    prev_uv, curr_uv : ndarray, shape (N, 2)
        Matched pixels, N >= 2.
    threshold : float
        Inlier distance, px.
    iterations : int
    confidence : float

    Returns
    -------
    (image_T_previmage, inliers) or None
        ``image_T_previmage`` (3, 3) with ``[u v 1]_curr ~ image_T_previmage @ [u v 1]_prev``;
        inlier mask (N,). None when no transform was found.
    """
    if len(prev_uv) < 2:
        return None
    A, inl = cv2.estimateAffinePartial2D(
        prev_uv.astype(np.float32),
        curr_uv.astype(np.float32),
        method=cv2.RANSAC,
        ransacReprojThreshold=threshold,
        maxIters=iterations,
        confidence=confidence,
        refineIters=10,
    )
    if A is None or inl is None:
        return None
    T = np.eye(3)
    T[:2] = A
    return T, inl.ravel().astype(bool)


def similarity_params(image_T_previmage: FloatArray) -> tuple[float, float, float, float]:
    """(scale, rotation rad, shift u px, shift v px) of a (3, 3) similarity."""
    a, b = image_T_previmage[0, 0], image_T_previmage[1, 0]
    scale, angle = float(np.hypot(a, b)), float(np.arctan2(b, a))
    return scale, angle, float(image_T_previmage[0, 2]), float(image_T_previmage[1, 2])


# ----------------------------------------------------------------------------------------------
# Planar metric motion from floor matches
# ----------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PlanarMotion:
    """A metric planar motion measurement.

    Attributes
    ----------
    prev_T_curr : ndarray, shape (3, 3)
        SE(2) transform: current base frame in the previous base frame (m, rad).
    covariance : ndarray, shape (3, 3)
        Covariance of (x, y, yaw) as a right perturbation, i.e. in the current base frame
        (GTSAM Pose2 tangent ordering), m^2 and rad^2.
    inliers : ndarray of bool, shape (N,)
        Floor matches consistent with the motion.
    rms_px : float
        RMS image residual of the inliers, px.
    """

    prev_T_curr: FloatArray
    covariance: FloatArray
    inliers: BoolArray
    rms_px: float


def kabsch_2d(src: FloatArray, dst: FloatArray, w: FloatArray | None = None) -> FloatArray:
    """Least-squares 2D rigid transform ``T`` (3, 3) with ``dst ~ R src + t`` (Kabsch/Umeyama, no scale).

    Parameters
    ----------
    src, dst : ndarray, shape (N, 2)
    w : ndarray, shape (N,), optional
        Non-negative weights.
    """
    ww = np.ones(len(src)) if w is None else w
    ws = ww / ww.sum()
    # centroids  mu = sum w_i p_i
    mu_s = ws @ src
    mu_d = ws @ dst
    a = src - mu_s
    b = dst - mu_d
    # theta = atan2(sum w (a x b), sum w (a . b))
    cross = ws @ (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    dot = ws @ (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    th = float(np.arctan2(cross, dot))
    c, s = np.cos(th), np.sin(th)
    # t = mu_d - R mu_s
    t = mu_d - np.array([c * mu_s[0] - s * mu_s[1], s * mu_s[0] + c * mu_s[1]])
    return se2(float(t[0]), float(t[1]), th)


def _apply_h(H: FloatArray, xy: FloatArray) -> FloatArray:
    # [u v w]^T = H [x y 1]^T ; pixel = (u/w, v/w)
    p = xy @ H[:2, :2].T + H[:2, 2]
    w = xy @ H[2, :2] + H[2, 2]
    return np.asarray(p / w[..., None], dtype=np.float64)


def _gate_cost(T_xyth: FloatArray, prediction: tuple[FloatArray, FloatArray] | None) -> FloatArray:
    """Squared Mahalanobis distances (m,) of hypotheses (m, 3) (x, y, yaw) from a prediction (0 without one)."""
    if prediction is None:
        return np.zeros(len(T_xyth))
    P, C = prediction
    px, py, pth = float(P[0, 2]), float(P[1, 2]), float(np.arctan2(P[1, 0], P[0, 0]))
    d = T_xyth - np.array([px, py, pth])
    d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
    # m_i = d_i^T C^-1 d_i
    return np.asarray(np.einsum("ij,jk,ik->i", d, np.linalg.inv(C), d), dtype=np.float64)


def planar_motion_from_floor(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_uv: FloatArray,
    curr_uv: FloatArray,
    params: FloorParams,
    rng: np.random.Generator,
    prediction: tuple[FloatArray, FloatArray] | None = None,
    weights: FloatArray | None = None,
) -> PlanarMotion | None:
    """Metric planar motion from pixel matches on the floor.

    Each pixel is intersected with the floor plane ``z = 0`` of its frame's base; a floor point
    seen at ``p_curr`` in the current base and ``p_prev`` in the previous one satisfies
    ``p_prev = prev_T_curr p_curr``. RANSAC over 2-point hypotheses scores each by the image
    distance between the previous pixels and ``H prev_T_curr p_curr`` (H = floor homography);
    the winner is refined by weighted Kabsch on its inliers.

    Parameters
    ----------
    camera : PinholeCamera
    base_T_cam : ndarray, shape (4, 4)
    prev_uv, curr_uv : ndarray, shape (N, 2)
        Undistorted matched pixels in the previous and current image.
    params : FloorParams
    rng : numpy.random.Generator
        For the RANSAC samples.
    prediction : (prev_T_curr (3, 3), covariance (3, 3)), optional
        Predicted motion (e.g. from a motion model) and its covariance (x, y, yaw): hypotheses
        and the refined fit farther than ``params.gate_sigmas`` from it are rejected.
    weights : ndarray, shape (N,), optional
        Prior weight in [0, 1] of each match being on the floor (e.g. from its track's history);
        multiplies its RANSAC cost.

    Returns
    -------
    PlanarMotion or None
        None when fewer than ``params.min_inliers`` matches agree (within the gate).
    """
    if len(prev_uv) < params.min_inliers:
        return None
    P_prev, ok_p = ground_points(camera, base_T_cam, prev_uv)
    P_curr, ok_c = ground_points(camera, base_T_cam, curr_uv)
    ok = ok_p & ok_c
    ok[ok] &= (np.hypot(P_prev[ok, 0], P_prev[ok, 1]) < params.max_range) & (
        np.hypot(P_curr[ok, 0], P_curr[ok, 1]) < params.max_range
    )
    idx = np.flatnonzero(ok)
    n = idx.size
    if n < params.min_inliers:
        return None
    a = P_curr[idx, :2]
    b = P_prev[idx, :2]
    uv_prev = prev_uv[idx]
    H = floor_homography(camera, base_T_cam)
    m = params.ransac_iterations
    i = rng.integers(0, n, size=m)
    j = (i + rng.integers(1, n, size=m)) % n
    # score the hypotheses on a random subset (cost m x ransac_points), refit on all matches
    sc = rng.choice(n, size=params.ransac_points, replace=False) if n > params.ransac_points else np.arange(n)
    # Two-point rigid hypotheses: theta = angle(b_j - b_i) - angle(a_j - a_i); t = b_i - R a_i
    da = a[j] - a[i]
    db = b[j] - b[i]
    th = np.arctan2(db[:, 1], db[:, 0]) - np.arctan2(da[:, 1], da[:, 0])
    c, s = np.cos(th), np.sin(th)
    tx = b[i, 0] - (c * a[i, 0] - s * a[i, 1])
    ty = b[i, 1] - (s * a[i, 0] + c * a[i, 1])
    # predicted previous floor points (m, n, 2): R a + t
    a_s = a[sc]
    px = c[:, None] * a_s[None, :, 0] - s[:, None] * a_s[None, :, 1] + tx[:, None]
    py = s[:, None] * a_s[None, :, 0] + c[:, None] * a_s[None, :, 1] + ty[:, None]
    uv_pred = _apply_h(H, np.stack([px, py], axis=-1))
    err2 = np.sum((uv_pred - uv_prev[sc][None]) ** 2, axis=-1)
    thr2 = params.ransac_threshold**2
    if params.parallax_weight:
        # floor parallax per metre of motion ~ f h / d^2: w_i = (d_min / d_i)^2 (w = 1 for the nearest match)
        d2 = np.sum(a**2, axis=1)
        w_sc = d2[sc].min() / d2[sc]
    else:
        w_sc = np.ones(sc.size)
    if weights is not None:
        w_sc = w_sc * weights[idx[sc]]
    # weighted MSAC cost: sum_i w_i min(e_i^2, thr^2) + (1 - w_i) thr^2 ; the second term is constant, dropped
    score = np.minimum(err2, thr2) @ w_sc
    gate2 = params.gate_sigmas**2
    in_gate = _gate_cost(np.column_stack([tx, ty, th]), prediction) <= gate2
    if not in_gate.any():
        return None
    score[~in_gate] = np.inf
    best = int(np.argmin(score))
    T = se2(float(tx[best]), float(ty[best]), float(th[best]))
    r2 = np.sum((_apply_h(H, a @ T[:2, :2].T + T[:2, 2]) - uv_prev) ** 2, axis=-1)
    inl = r2 < thr2
    if inl.sum() < params.min_inliers:
        return None
    for _ in range(2):
        # floor position noise grows with range^2: sigma_i ~ sigma_px d_i^2 / (f h)
        rng_m = np.hypot(a[:, 0], a[:, 1])
        w = 1.0 / (1e-3 + rng_m**2) ** 2
        T_new = kabsch_2d(a[inl], b[inl], w[inl])
        if (
            _gate_cost(np.array([[T_new[0, 2], T_new[1, 2], np.arctan2(T_new[1, 0], T_new[0, 0])]]), prediction)[0]
            > gate2
        ):
            break
        pred = a @ T_new[:2, :2].T + T_new[:2, 2]
        r2_new = np.sum((_apply_h(H, pred) - uv_prev) ** 2, axis=-1)
        new_inl = r2_new < thr2
        if new_inl.sum() < params.min_inliers:
            break
        T, r2, inl = T_new, r2_new, new_inl
    if inl.sum() < params.min_inlier_ratio * n:
        return None
    cov = _planar_covariance(T, a[inl], camera, base_T_cam, params.pixel_sigma)
    rms = float(np.sqrt(np.mean(r2[inl]))) if inl.any() else float("nan")
    full = np.zeros(len(prev_uv), bool)
    full[idx[inl]] = True
    return PlanarMotion(prev_T_curr=T, covariance=cov, inliers=full, rms_px=rms)


def _planar_covariance(
    prev_T_curr: FloatArray, a: FloatArray, camera: PinholeCamera, base_T_cam: FloatArray, pixel_sigma: float
) -> FloatArray:
    """Gauss-Newton covariance of the planar motion (right perturbation, Pose2 ordering x, y, yaw).

    Each floor point's position noise is taken isotropic with sigma_i = sigma_px d_i^2 / (f h)
    (range d_i, camera height h, focal f): conservative across the line of sight.
    """
    h = float(base_T_cam[2, 3])
    f = 0.5 * (camera.fx + camera.fy)
    d2 = np.sum((a - base_T_cam[:2, 3]) ** 2, axis=1) + h * h
    sig2 = (pixel_sigma * d2 / (f * h)) ** 2
    # residual r_i = R (exp(delta) a_i) + t - b_i ; J_i = [R, R q_i] with q_i = (-a_iy, a_ix), so
    # J_i^T J_i = [[I, q_i], [q_i^T, |q_i|^2]] (R^T R = I) and info = sum_i J_i^T J_i / sigma_i^2
    w = 1.0 / sig2
    q = np.column_stack([-a[:, 1], a[:, 0]])
    info = np.zeros((3, 3))
    info[0, 0] = info[1, 1] = w.sum()
    info[:2, 2] = info[2, :2] = w @ q
    info[2, 2] = w @ np.sum(q * q, axis=1)
    # Cov = (J^T W J)^-1
    return np.asarray(np.linalg.inv(info + 1e-12 * np.eye(3)), dtype=np.float64)


# ----------------------------------------------------------------------------------------------
# Front ends: sift (paper), orb, klt
# ----------------------------------------------------------------------------------------------


class FrontEnd(Protocol):
    """Feature matching between the previous and the current image."""

    def match(self, gray: NDArray[np.uint8], mask: NDArray[np.uint8] | None) -> tuple[FloatArray, FloatArray]:
        """Consume the next image; return matched pixels (N, 2) in the previous and current image.

        The first call returns empty arrays (no previous image).
        """
        ...

    def reset(self) -> None:
        """Forget the previous image."""
        ...


def _mutual_matches(
    d_prev: NDArray[np.float32] | NDArray[np.uint8], d_curr: NDArray[np.float32] | NDArray[np.uint8], norm: int
) -> list[cv2.DMatch]:
    matcher = cv2.BFMatcher(norm, crossCheck=True)
    return sorted(matcher.match(d_prev, d_curr), key=lambda m: m.distance)


class HarrisSiftFrontEnd:
    """The paper's front end: Harris corners, SIFT descriptors at them, mutual NN matching."""

    def __init__(self, p: FeatureParams) -> None:
        self.p = p
        self.sift = cv2.SIFT_create()  # type: ignore[attr-defined]
        # OpenCV's SIFT descriptor radius is 3 * (size / 2) * sqrt(2) * (4 + 1) / 2 px at octave 0.
        self.kp_size = p.descriptor_radius / (3.0 * 0.5 * np.sqrt(2.0) * 2.5)
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[FloatArray, NDArray[np.float32]] | None = None

    def _features(
        self, gray: NDArray[np.uint8], mask: NDArray[np.uint8] | None
    ) -> tuple[FloatArray, NDArray[np.float32]]:
        uv = harris_corners(gray, self.p.harris_sigma, self.p.harris_radius, self.p.max_corners, self.p.harris_k, mask)
        kps = [cv2.KeyPoint(float(u), float(v), float(self.kp_size), 0.0) for u, v in uv]
        kps2, desc = self.sift.compute(gray, kps)
        if desc is None or not kps2:
            return np.zeros((0, 2)), np.zeros((0, 128), np.float32)
        return np.array([k.pt for k in kps2], dtype=np.float64), np.asarray(desc, np.float32)

    def match(self, gray: NDArray[np.uint8], mask: NDArray[np.uint8] | None) -> tuple[FloatArray, FloatArray]:
        uv, desc = self._features(gray, mask)
        prev, self._prev = self._prev, (uv, desc)
        if prev is None or len(prev[0]) == 0 or len(uv) == 0:
            return np.zeros((0, 2)), np.zeros((0, 2))
        ms = _mutual_matches(prev[1], desc, cv2.NORM_L2)
        qi = np.array([m.queryIdx for m in ms], dtype=np.intp)
        ti = np.array([m.trainIdx for m in ms], dtype=np.intp)
        return prev[0][qi], uv[ti]


class OrbFrontEnd:
    """ORB (oriented FAST + rotated BRIEF), mutual NN matching by Hamming distance."""

    def __init__(self, p: FeatureParams) -> None:
        self.p = p
        self.orb = cv2.ORB_create(nfeatures=p.max_corners, fastThreshold=10, nlevels=p.orb_levels)  # type: ignore[attr-defined]
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[FloatArray, NDArray[np.uint8]] | None = None

    def match(self, gray: NDArray[np.uint8], mask: NDArray[np.uint8] | None) -> tuple[FloatArray, FloatArray]:
        kps, desc = self.orb.detectAndCompute(gray, mask)
        uv = np.array([k.pt for k in kps], dtype=np.float64).reshape(-1, 2)
        d = np.zeros((0, 32), np.uint8) if desc is None else np.asarray(desc, np.uint8)
        prev, self._prev = self._prev, (uv, d)
        if prev is None or len(prev[0]) == 0 or len(uv) == 0:
            return np.zeros((0, 2)), np.zeros((0, 2))
        ms = _mutual_matches(prev[1], d, cv2.NORM_HAMMING)
        qi = np.array([m.queryIdx for m in ms], dtype=np.intp)
        ti = np.array([m.trainIdx for m in ms], dtype=np.intp)
        return prev[0][qi], uv[ti]


class KltFrontEnd:
    """Shi-Tomasi corners tracked frame to frame by pyramidal Lucas-Kanade, forward-backward checked.

    Tracks persist across frames; new corners are detected (in ``mask``) only when fewer than
    half of ``max_corners`` survive, which keeps the per-frame cost low.
    """

    def __init__(self, p: FeatureParams) -> None:
        self.p = p
        self.reset()

    def reset(self) -> None:
        self._prev_gray: NDArray[np.uint8] | None = None
        self._pts = np.zeros((0, 1, 2), np.float32)
        self._ids = np.zeros(0, np.int64)
        self._next_id = 0
        #: track ids of the matches returned by the last :meth:`match` (persist while a corner is tracked)
        self.last_ids = np.zeros(0, np.int64)

    def _detect(
        self,
        gray: NDArray[np.uint8],
        mask: NDArray[np.uint8] | None,
        existing: NDArray[np.float32],
        existing_ids: NDArray[np.int64],
    ) -> None:
        m = np.full(gray.shape, 255, np.uint8) if mask is None else mask.copy()
        for u, v in existing.reshape(-1, 2):
            cv2.circle(m, (int(u), int(v)), int(self.p.klt_min_distance), 0, -1)
        need = self.p.max_corners - len(existing)
        found: list[FloatArray] = [existing.reshape(-1, 2).astype(np.float64)]
        if need > 0:
            found.extend(self._detect_buckets(gray, m, need))
        self._pts = np.concatenate(found, axis=0).astype(np.float32).reshape(-1, 1, 2)
        n_new = len(self._pts) - len(existing)
        self._ids = np.concatenate([existing_ids, self._next_id + np.arange(n_new, dtype=np.int64)])
        self._next_id += n_new

    def _detect_buckets(self, gray: NDArray[np.uint8], m: NDArray[np.uint8], need: int) -> list[FloatArray]:
        """Up to ``need`` new corners, spread over the ``klt_grid`` buckets of the free mask ``m``."""
        gc, gr = self.p.klt_grid
        rows = np.flatnonzero(m.any(axis=1))
        if rows.size == 0:
            return []
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        re = np.linspace(r0, r1, gr + 1).astype(int)
        ce = np.linspace(0, gray.shape[1], gc + 1).astype(int)
        # each bucket gets an equal share of the budget (rounded up)
        per = -(-need // (gc * gr))
        out = []
        for i in range(gr):
            for j in range(gc):
                sub = m[re[i] : re[i + 1], ce[j] : ce[j + 1]]
                if sub.shape[0] < 3 or sub.shape[1] < 3 or not sub.any():
                    continue
                new = cv2.goodFeaturesToTrack(
                    gray[re[i] : re[i + 1], ce[j] : ce[j + 1]],
                    maxCorners=per,
                    qualityLevel=self.p.klt_quality,
                    minDistance=self.p.klt_min_distance,
                    mask=np.ascontiguousarray(sub),
                    blockSize=5,
                )
                if new is not None:
                    out.append(new.reshape(-1, 2).astype(np.float64) + np.array([ce[j], re[i]], np.float64))
        return out

    def match(self, gray: NDArray[np.uint8], mask: NDArray[np.uint8] | None) -> tuple[FloatArray, FloatArray]:
        prev_gray, self._prev_gray = self._prev_gray, gray
        if prev_gray is None or len(self._pts) == 0:
            self._detect(gray, mask, np.zeros((0, 1, 2), np.float32), np.zeros(0, np.int64))
            self.last_ids = np.zeros(0, np.int64)
            return np.zeros((0, 2)), np.zeros((0, 2))
        p0 = self._pts
        q, good = track_lk(
            prev_gray,
            gray,
            p0,
            win_size=self.p.klt_window,
            max_level=self.p.klt_levels,
            fb_max_error=self.p.klt_max_error if self.p.klt_fb_check else None,
        )
        h, w = gray.shape
        good &= (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1)
        if mask is not None:
            qi = np.clip(q.astype(np.intp), 0, [w - 1, h - 1])
            good &= mask[qi[:, 1], qi[:, 0]] > 0
        prev_uv = p0.reshape(-1, 2)[good].astype(np.float64)
        curr_uv = q[good].astype(np.float64)
        survivors = q[good].reshape(-1, 1, 2)
        self.last_ids = self._ids[good]
        if len(survivors) < self.p.klt_redetect * self.p.max_corners:
            self._detect(gray, mask, survivors, self.last_ids)
        else:
            self._pts = survivors.reshape(-1, 1, 2)
            self._ids = self.last_ids
        return prev_uv, curr_uv


def make_front_end(p: FeatureParams) -> HarrisSiftFrontEnd | OrbFrontEnd | KltFrontEnd:
    """The front end selected by ``p.detector``."""
    if p.detector == "sift":
        return HarrisSiftFrontEnd(p)
    if p.detector == "orb":
        return OrbFrontEnd(p)
    return KltFrontEnd(p)


def floor_mask(
    camera: PinholeCamera, base_T_cam: FloatArray, margin: float, max_range: float | None = None
) -> NDArray[np.uint8]:
    """Mask (H, W), 255 on floor rows: ``margin`` px below the horizon (both image corners) and,
    with ``max_range``, no row whose floor point (at the left, centre or right column) is farther
    than ``max_range`` m from the base origin (those rows carry little metric parallax)."""
    m = np.zeros((camera.height, camera.width), np.uint8)
    try:
        r0 = horizon_row(camera, base_T_cam, 0.0)
        r1 = horizon_row(camera, base_T_cam, camera.width - 1.0)
    except GeometryError:  # vertical horizon (camera rolled 90 degrees): no usable floor band
        return m
    start = int(np.clip(np.ceil(max(r0, r1) + margin), 0, camera.height))
    if max_range is not None and start < camera.height:
        v = np.arange(start, camera.height, dtype=np.float64)
        near = np.zeros(v.size, bool)
        for u in (0.0, camera.cx, camera.width - 1.0):
            P, ok = ground_points(camera, base_T_cam, np.column_stack([np.full(v.size, u), v]))
            with np.errstate(invalid="ignore"):
                near |= ok & (np.hypot(P[:, 0], P[:, 1]) < max_range)
        start = int(v[np.argmax(near)]) if near.any() else camera.height
    m[start:] = 255
    return m


def planar_covariance_ros(cov_xyyaw: FloatArray, sigma_z: float = 1e-3, sigma_rp: float = 1e-3) -> FloatArray:
    """Lift a Pose2 covariance (x, y, yaw) to the ROS 6x6 ordering (x, y, z, rx, ry, rz).

    z, roll and pitch, which planar motion does not estimate, get the small variances
    ``sigma_z**2`` and ``sigma_rp**2`` so the matrix stays positive definite.
    """
    C = np.zeros((6, 6))
    ix = [0, 1, 5]  # Pose2 tangent (x, y, theta) -> ROS (x, y, rz)
    C[np.ix_(ix, ix)] = 0.5 * (cov_xyyaw + cov_xyyaw.T)
    C[2, 2] = sigma_z**2
    C[3, 3] = C[4, 4] = sigma_rp**2
    return C


# ----------------------------------------------------------------------------------------------
# The source
# ----------------------------------------------------------------------------------------------


class ImageTransform:
    """Motion source: the paper's image similarity, metric through the floor when possible.

    Returns ``image_T_previmage`` every frame. ``prev_T_curr`` is metric (``metric=True``) when
    enough floor matches agree; otherwise it is the identity with ``metric=False`` and the
    covariance ``unmetric_sigma**2`` (motion cues give no evidence).

    Raises
    ------
    OdometryError
        When fewer than ``min_matches`` matches exist or RANSAC finds no similarity; the
        source then re-anchors on this frame (its next motion is relative to it).
    """

    name = "image_transform"

    def __init__(self, config: ImageTransformConfig, camera: PinholeCamera, mounting: Mounting | None) -> None:
        self.config = config
        self.camera = camera
        self.base_T_cam = None if mounting is None else mounting.base_T_cam
        self.front = make_front_end(config)
        self.reset()

    def reset(self) -> None:
        self.front.reset()
        self._rng = np.random.default_rng(0)
        self._prev_index: int | None = None
        self._odom_T_base: FloatArray = np.eye(4)

    def _undistort(self, uv: FloatArray) -> FloatArray:
        return self.camera.undistort_points(uv) if self.camera.has_distortion and len(uv) else uv

    def update(self, frame: Frame) -> MotionEstimate:
        """Match against the previous frame this source saw and estimate the transform.

        ``prev_T_curr`` is relative to the previous frame this source processed
        (``MotionEstimate.prev_index``).
        """
        cfg = self.config
        prev_uv, curr_uv = self.front.match(frame.gray, None)
        prev_index, self._prev_index = self._prev_index, frame.index
        if prev_index is None:
            self._odom_T_base = np.eye(4)
            return MotionEstimate(
                odom_T_base=np.eye(4),
                prev_T_curr=np.eye(4),
                covariance=np.zeros((6, 6)),
                source=self.name,
                image_T_previmage=np.eye(3),
                prev_index=frame.index,
            )
        if len(prev_uv) < cfg.min_matches:
            raise OdometryError(self.name, frame.index, f"{len(prev_uv)} matches, need {cfg.min_matches}")
        k = min(cfg.max_pairs, len(prev_uv))  # matches arrive sorted best first (sift/orb)
        sim = similarity_transform(
            prev_uv[:k], curr_uv[:k], cfg.ransac_threshold, cfg.ransac_iterations, cfg.ransac_confidence
        )
        if sim is None:
            raise OdometryError(self.name, frame.index, "RANSAC found no similarity transform")
        image_T_previmage, inl = sim
        info = {"matches": float(len(prev_uv)), "similarity_inliers": float(inl.sum())}
        motion = None
        if cfg.metric_from_floor and self.base_T_cam is not None:
            motion = planar_motion_from_floor(
                self.camera, self.base_T_cam, self._undistort(prev_uv), self._undistort(curr_uv), cfg.floor, self._rng
            )
        if motion is None:
            s = cfg.unmetric_sigma
            return MotionEstimate(
                odom_T_base=self._odom_T_base.copy(),
                prev_T_curr=np.eye(4),
                covariance=np.eye(6) * s * s,
                source=self.name,
                metric=False,
                image_T_previmage=image_T_previmage,
                info=info,
                prev_index=prev_index,
            )
        info["floor_inliers"] = float(motion.inliers.sum())
        info["floor_rms_px"] = motion.rms_px
        prev_T_curr = se3_from_se2(motion.prev_T_curr)
        # odom_T_curr = odom_T_prev prev_T_curr
        self._odom_T_base = self._odom_T_base @ prev_T_curr
        return MotionEstimate(
            odom_T_base=self._odom_T_base.copy(),
            prev_T_curr=prev_T_curr,
            covariance=planar_covariance_ros(motion.covariance),
            source=self.name,
            metric=True,
            image_T_previmage=image_T_previmage,
            info=info,
            prev_index=prev_index,
        )


__all__ = [
    "FeatureParams",
    "FloorParams",
    "ImageTransform",
    "ImageTransformConfig",
    "PlanarMotion",
    "floor_mask",
    "harris_corners",
    "kabsch_2d",
    "make_front_end",
    "planar_covariance_ros",
    "planar_motion_from_floor",
    "similarity_params",
    "similarity_transform",
    "wheelchair_floor",
]
