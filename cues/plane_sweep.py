"""Plane-sweep stereo over horizontal planes: a dense motion cue for drop-offs and overhangs.

Per pixel, the horizontal plane whose homography best explains the image ``baseline_frames``
ago gives the height of the surface seen there; the 3D sensor model (one reading per pixel) turns
those heights into drop-off and overhang evidence.

The method, its equations and its measured behaviour: docs/CUES.md (``plane_sweep``).
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field, field_validator, model_validator

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.cues.cost_minima import running_minima
from monohazard.cues.point_evidence import PixelHeights, PointEvidenceConfig, PointEvidenceModel, next_floor_range
from monohazard.cues.products import GrayImageRequest, ProductRequest
from monohazard.geometry.camera import PinholeCamera
from monohazard.geometry.transforms import invert

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]

__all__ = [
    "PlaneSweepConfig",
    "PlaneSweepCue",
    "SweepResult",
    "next_floor_range",
    "normalize_image",
    "plane_homography",
    "sweep",
]

DEFAULT_HEIGHTS: tuple[float, ...] = (
    -0.8,
    -0.6,
    -0.45,
    -0.3,
    -0.18,
    -0.08,
    0.0,
    0.15,
    0.3,
    0.5,
    0.75,
    0.9,
    1.1,
    1.3,
    1.5,
    2.0,
    2.8,
)
# value given to pixels the warp takes outside the reference image (normalised intensities are ~ +-3)
_OUTSIDE = 50.0


def _sweep_evidence() -> PointEvidenceConfig:
    """The 3D sensor model's settings for the sweep's dense readings (tuned on the rendered standard suite)."""
    return PointEvidenceConfig(
        floor_tolerance=0.08,
        height_noise=0.02,
        floor_llr=-0.3,
        below_llr=0.8,
        band_llr=0.4,
        band_free_llr=-0.15,
        hazard_fraction=0.3,
        free_ray_stride=4,
        edge_fill=0.6,
    )


class PlaneSweepConfig(CueConfig):
    """Parameters of the plane-sweep cue (lengths in m, costs in normalised-intensity units)."""

    heights: tuple[float, ...] = Field(
        default=DEFAULT_HEIGHTS, min_length=3, max_length=40, description="hypothesis plane heights in base (m)"
    )
    baseline_frames: int = Field(default=8, ge=1, le=60, description="reference frame is this many frames back")
    min_baseline: float = Field(default=0.15, ge=0.01, le=5.0, description="least camera translation (m)")
    work_width: int = Field(default=160, ge=64, le=1280, description="width of the downsized images (px)")
    norm_window: int = Field(default=9, ge=3, le=31, description="local normalisation window (odd, px)")
    cost_window: tuple[int, int] = Field(default=(7, 5), description="cost box (width, height), odd px")
    texture_floor: float = Field(default=2.0, gt=0, le=50, description="added to the local std (grey levels)")
    min_texture: float = Field(default=3.0, ge=0, le=100, description="local std below this = unknown (grey)")
    max_cost: float = Field(default=0.6, gt=0, le=3, description="best cost above this = no match")
    rel_cost: float = Field(
        default=1.0,
        ge=0,
        le=20,
        description="best cost above rel_cost x this frame's median best cost = no match (0: off)",
    )
    min_margin: float = Field(default=0.08, ge=0, le=3, description="least cost gap to non-adjacent planes")
    cost_noise: float = Field(default=0.01, gt=0, le=1, description="cost std for the height uncertainty")
    max_sigma_height: float = Field(default=0.15, gt=0, le=2, description="points less certain are dropped (m)")
    standing_margin: float = Field(
        default=0.12, ge=0, le=2, description="band point counts if the floor below is farther by this (m)"
    )
    max_footprint_sigma: float = Field(
        default=0.1, gt=0, le=5, description="band points with a less certain footprint range are dropped (m)"
    )
    camera_clearance: float = Field(default=0.05, gt=0, le=1, description="planes this near the camera are skipped")
    evidence: PointEvidenceConfig = Field(default_factory=_sweep_evidence, description="the 3D sensor model")

    @field_validator("heights")
    @classmethod
    def _sorted(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if any(b <= a for a, b in itertools.pairwise(v)):
            raise ValueError("heights must be strictly increasing")
        return v

    @field_validator("norm_window")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("norm_window must be odd")
        return v

    @field_validator("cost_window")
    @classmethod
    def _odd_box(cls, v: tuple[int, int]) -> tuple[int, int]:
        if any(s < 1 or s > 31 or s % 2 == 0 for s in v):
            raise ValueError("cost_window must be two odd sizes in [1, 31]")
        return v

    @model_validator(mode="after")
    def _check(self) -> PlaneSweepConfig:
        if not any(h < -self.evidence.floor_tolerance for h in self.heights):
            raise ValueError("heights need at least one plane below the floor tolerance")
        if not any(abs(h) <= self.evidence.floor_tolerance for h in self.heights):
            raise ValueError("heights need a floor plane (|h| <= evidence.floor_tolerance)")
        return self


@dataclass(frozen=True)
class _Reference:
    """One entry of the ring buffer: a normalised downsized image and its pose."""

    index: int
    odom_T_base: FloatArray
    image: F32


@dataclass(frozen=True)
class SweepResult:
    """Per-pixel outcome of one sweep on the work image.

    Attributes
    ----------
    height : ndarray, shape (h, w), float64
        Refined surface height in base (m); NaN where not accepted.
    sigma_h : ndarray, shape (h, w), float64
        Height std (m); NaN where not accepted.
    best : ndarray, shape (h, w), int
        Index into the plane heights of the best plane (-1 where no plane applies).
    margin : ndarray, shape (h, w), float32
        Cost gap from the best plane to the best non-adjacent one (inf without a rival).
    accepted : ndarray of bool, shape (h, w)
    """

    height: FloatArray
    sigma_h: FloatArray
    best: NDArray[np.intp]
    margin: F32
    accepted: NDArray[np.bool_]


def normalize_image(gray: NDArray[np.uint8], size: tuple[int, int], window: int, floor: float) -> tuple[F32, F32]:
    """Downsize and locally normalise a grey image.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
    size : (width, height)
        Work size in px.
    window : int
        Odd box size (px) of the local mean and std.
    floor : float
        Added to the std (grey levels) so flat regions are not amplified.

    Returns
    -------
    normalised : ndarray, shape (height, width), float32
        ``(g - mean) / (std + floor)``, dimensionless.
    std : ndarray, shape (height, width), float32
        Local std in grey levels.
    """
    g = cv2.resize(gray, size, interpolation=cv2.INTER_AREA).astype(np.float32)
    mu = cv2.boxFilter(g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    sq = cv2.boxFilter(g * g, -1, (window, window), borderType=cv2.BORDER_REFLECT)
    # std = sqrt(E[g^2] - E[g]^2)
    std = np.sqrt(np.maximum(sq - mu * mu, 0.0))
    # g_n = (g - mean) / (std + floor)
    return np.asarray((g - mu) / (std + floor), np.float32), np.asarray(std, np.float32)


def plane_homography(K: FloatArray, refcam_T_cam: FloatArray, n_cam: FloatArray, d: float) -> FloatArray:
    """Homography (3, 3) taking current pixels to reference pixels for the plane ``n^T X = d``.

    Parameters
    ----------
    K : ndarray, shape (3, 3)
        Intrinsics of the (work-size) images.
    refcam_T_cam : ndarray, shape (4, 4)
        Current camera into the reference camera.
    n_cam : ndarray, shape (3,)
        Plane normal in current camera coordinates (unit).
    d : float
        Plane offset (m), nonzero: ``n^T X = d`` for X on the plane.
    """
    R = refcam_T_cam[:3, :3]
    t = refcam_T_cam[:3, 3]
    K_inv = np.array([[1.0 / K[0, 0], 0.0, -K[0, 2] / K[0, 0]], [0.0, 1.0 / K[1, 1], -K[1, 2] / K[1, 1]], [0, 0, 1.0]])
    # X_ref = R X + t = (R + t n^T / d) X on the plane  =>  H = K (R + t n^T / d) K^-1
    H = K @ (R + np.outer(t, n_cam) / d) @ K_inv
    return np.asarray(H / H[2, 2], np.float64)


def _cost_volume(
    cur_rows: F32,
    ref: F32,
    K: FloatArray,
    refcam_T_cam: FloatArray,
    n_cam: FloatArray,
    offsets: FloatArray,
    r0: int,
    cost_window: tuple[int, int],
) -> F32:
    """Matching cost of every plane for the current-image rows ``r0 .. r0 + len(cur_rows)``.

    Parameters
    ----------
    cur_rows : ndarray, shape (r, w), float32
        Those rows of the normalised current image.
    ref : ndarray, shape (h, w), float32
        Normalised reference image.
    offsets : ndarray, shape (n_k,)
        Plane offsets ``d = h - camera height`` (m), nonzero.

    Returns
    -------
    ndarray, shape (n_k, r * w), float32
    """
    n_rows, w_img = cur_rows.shape
    # warp only the rows that look at this side: dst row v -> full-image row v + r0
    T_roi = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, float(r0)], [0.0, 0.0, 1.0]])
    costs = np.empty((len(offsets), n_rows * w_img), np.float32)
    for j, d in enumerate(offsets):
        Hk = plane_homography(K, refcam_T_cam, n_cam, float(d)) @ T_roi
        warped = cv2.warpPerspective(
            ref,
            Hk,
            (w_img, n_rows),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=_OUTSIDE,
        )
        # C_k = box(|g_n - warp_k(g_n^ref)|)
        costs[j] = cv2.boxFilter(cv2.absdiff(cur_rows, warped), -1, cost_window, borderType=cv2.BORDER_REFLECT).reshape(
            -1
        )
    return costs


def _best_planes(
    C: F32, q: F32, config: PlaneSweepConfig
) -> tuple[NDArray[np.intp], F32, F32, FloatArray, FloatArray, float]:
    """Best plane per pixel, its rival and the refined inverse depth with its std.

    Parameters
    ----------
    C : ndarray, shape (n_k, N), float32
        Cost of each plane (rows, in height order) at each pixel.
    q : ndarray, shape (n_k,), float32
        ``q = 1 / (c - h)`` of each plane (c = camera height).

    Returns
    -------
    kb : ndarray of int, shape (N,)
        Best plane index.
    c1, c2 : ndarray, shape (N,)
        Best cost and the best cost at least two planes away (inf without a rival).
    q_star, sig_h : ndarray, shape (N,)
        Refined q and the height std ``sigma_h = sigma_q / q*^2`` (m).
    thr : float
        This frame's acceptance threshold on c1.
    """
    n_k = C.shape[0]
    cols = np.arange(C.shape[1])
    # prefix / suffix minima over the planes
    pre, suf = running_minima(C)
    c1 = pre[-1]
    # accept matches relative to this frame's typical match quality (image noise varies by
    # camera): c1 <= min(max_cost, rel_cost * median(c1)); rel_cost = 0 keeps max_cost alone
    thr = config.max_cost
    if config.rel_cost > 0 and c1.size:
        thr = min(config.max_cost, config.rel_cost * float(np.median(c1)))
    kb = np.zeros(C.shape[1], np.intp)
    for i in range(n_k - 1, -1, -1):
        kb[C[i] == c1] = i
    km = np.maximum(kb - 1, 0)
    kp = np.minimum(kb + 1, n_k - 1)
    cm = C[km, cols]
    cp = C[kp, cols]
    # rival: the best plane at least two steps from the best one, min(pre[k* - 2], suf[k* + 2])
    inf = np.float32(np.inf)
    c2 = np.minimum(
        np.where(kb >= 2, pre[np.maximum(kb - 2, 0), cols], inf),
        np.where(kb <= n_k - 3, suf[np.minimum(kb + 2, n_k - 1), cols], inf),
    )
    # parabola through (q_{k-1}, c_{k-1}), (q_k, c_k), (q_{k+1}, c_{k+1}) in q = 1 / (c - h)
    cb = c1
    q0, q1, q2 = q[km], q[kb], q[kp]
    inner = (kb > 0) & (kb < n_k - 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        s01 = (cb - cm) / (q1 - q0)
        s12 = (cp - cb) / (q2 - q1)
        # a = (s12 - s01) / (q2 - q0): half the second derivative of the parabola
        a_in = (s12 - s01) / (q2 - q0)
        # vertex where the derivative (s01 at (q0 + q1)/2, slope 2a) vanishes: q* = (q0 + q1)/2 - s01 / (2a)
        q_in = 0.5 * (q0 + q1) - s01 / (2.0 * a_in)
        # one-sided at the ends: a = (c_nb - c_k) / (q_nb - q_k)^2, no shift
        q_nb = np.where(kb == 0, q2, q0)
        c_nb = np.where(kb == 0, cp, cm)
        a_end = (c_nb - cb) / (q_nb - q1) ** 2
        a = np.where(inner, a_in, a_end)
        # refine only inside the match basin (both neighbours matched too): across wide plane gaps
        # the neighbours' costs saturate and a parabola would pull the minimum toward the gap
        basin = inner & (a_in > 0) & (cm <= thr) & (cp <= thr)
        q_star = np.where(basin, np.clip(q_in, np.minimum(q0, q2), np.maximum(q0, q2)), q1)
        # sigma_q = sqrt(cost_noise / a) in the basin, else half the nearer plane gap
        gap = 0.5 * np.minimum(np.where(kb > 0, q1 - q0, np.inf), np.where(kb < n_k - 1, q2 - q1, np.inf))
        sig_q = np.where(basin, np.sqrt(config.cost_noise / np.where(a > 0, a, np.nan)), gap)
        # h = c - 1 / q  =>  sigma_h = sigma_q / q^2
        sig_h = sig_q / q_star**2
    return kb, c1, c2, q_star, sig_h, thr


def sweep(
    cur: F32,
    ref: F32,
    texture: F32,
    camera: PinholeCamera,
    refcam_T_cam: FloatArray,
    base_T_cam: FloatArray,
    heights: tuple[float, ...],
    config: PlaneSweepConfig,
) -> SweepResult:
    """Best horizontal plane per pixel of the current work image.

    Parameters
    ----------
    cur, ref : ndarray, shape (h, w), float32
        Locally normalised current and reference work images.
    texture : ndarray, shape (h, w), float32
        Local std (grey levels) of the current work image.
    camera : PinholeCamera
        Intrinsics at work size.
    refcam_T_cam : ndarray, shape (4, 4)
        Current camera into the reference camera.
    base_T_cam : ndarray, shape (4, 4)
        Camera mounting.
    heights : tuple of float
        Plane heights in base (m), increasing.
    config : PlaneSweepConfig
    """
    h_img, w_img = cur.shape
    K = camera.K
    c = float(base_T_cam[2, 3])
    n_cam = base_T_cam[2, :3].copy()
    vs, us = np.mgrid[0:h_img, 0:w_img]
    # z of each pixel ray in base (camera z = 1): n^T K^-1 [u v 1]
    ray_z = n_cam[0] * (us - camera.cx) / camera.fx + n_cam[1] * (vs - camera.cy) / camera.fy + n_cam[2]
    H = np.asarray(heights, np.float64)
    height = np.full(h_img * w_img, np.nan)
    sigma_h = np.full(h_img * w_img, np.nan)
    best = np.full(h_img * w_img, -1, np.intp)
    margin = np.full(h_img * w_img, np.inf, np.float32)
    ok_tex = (texture >= config.min_texture).reshape(-1)
    for below in (True, False):
        sel = np.flatnonzero((c - config.camera_clearance > H) if below else (c + config.camera_clearance < H))
        if len(sel) < 3:
            continue
        side = (ray_z < -1e-6) if below else (ray_z > 1e-6)
        rows = np.flatnonzero(side.any(axis=1))
        if len(rows) == 0:
            continue
        r0, r1 = int(rows[0]), int(rows[-1]) + 1
        costs = _cost_volume(cur[r0:r1], ref, K, refcam_T_cam, n_cam, H[sel] - c, r0, config.cost_window)
        flat = r0 * w_img + np.arange((r1 - r0) * w_img)
        use = side[r0:r1].reshape(-1) & ok_tex[flat]
        idx = flat[use]
        C = costs[:, use]
        q = (1.0 / (c - H[sel])).astype(np.float32)
        kb, c1, c2, q_star, sig_h, thr = _best_planes(C, q, config)
        best[idx] = sel[kb]
        margin[idx] = c2 - c1
        h_star = c - 1.0 / q_star
        acc = (c1 <= thr) & ((c2 - c1) >= config.min_margin) & np.isfinite(sig_h) & (sig_h <= config.max_sigma_height)
        height[idx[acc]] = h_star[acc]
        sigma_h[idx[acc]] = sig_h[acc]
    shape = (h_img, w_img)
    hh = height.reshape(shape)
    return SweepResult(
        height=hh,
        sigma_h=sigma_h.reshape(shape),
        best=best.reshape(shape),
        margin=margin.reshape(shape),
        accepted=np.isfinite(hh),
    )


class PlaneSweepCue(Cue[PlaneSweepConfig]):
    """Dense drop-off / overhang evidence from horizontal-plane sweep stereo over a known motion."""

    name = "plane_sweep"
    needs_motion = True

    def __init__(self, config: PlaneSweepConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.cfg = config
        cam = setup.camera
        factor = config.work_width / cam.width
        self.work_camera = cam.scaled(factor)
        self.size = (self.work_camera.width, self.work_camera.height)
        self.model = PointEvidenceModel(
            config.evidence, setup.band_min, setup.band_max, setup.resolution, setup.max_range
        )
        self.buffer: deque[_Reference] = deque(maxlen=config.baseline_frames + 1)
        self.last: SweepResult | None = None
        # per-pixel base-frame ray directions (not normalised) of the work image
        wc = self.work_camera
        vs, us = np.mgrid[0 : wc.height, 0 : wc.width].astype(np.float64)
        rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], axis=-1)
        self.rays_base = rays @ setup.base_T_cam[:3, :3].T

    def requests(self) -> tuple[ProductRequest, ...]:
        return (GrayImageRequest(*self.size),)

    def reset(self) -> None:
        self.model.reset()
        self.buffer.clear()
        self.last = None

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        cfg = self.cfg
        cur, tex = normalize_image(ctx.products.gray(*self.size), self.size, cfg.norm_window, cfg.texture_floor)
        pose = np.asarray(ctx.odom_T_base, np.float64)
        ref = self._reference(pose)
        self.buffer.append(_Reference(ctx.frame.index, pose.copy(), cur))
        self.last = None
        if ref is None:
            return None
        base_T_cam = self.setup.base_T_cam
        cam_T_base = invert(base_T_cam)
        # refcam_T_cam = cam_T_base @ refbase_T_base @ base_T_cam, refbase_T_base = inv(odom_T_ref) odom_T_base
        refcam_T_cam = cam_T_base @ invert(ref.odom_T_base) @ pose @ base_T_cam
        res = sweep(cur, ref.image, tex, self.work_camera, refcam_T_cam, base_T_cam, cfg.heights, cfg)
        self.last = res
        return self._evidence(res, ctx)

    def _reference(self, pose: FloatArray) -> _Reference | None:
        """The oldest buffered frame (``baseline_frames`` back when full) if it is far enough."""
        if not self.buffer:
            return None
        ref = self.buffer[0]
        o_ref = (ref.odom_T_base @ self.setup.base_T_cam)[:3, 3]
        o_cur = (pose @ self.setup.base_T_cam)[:3, 3]
        if float(np.linalg.norm(o_cur - o_ref)) < self.cfg.min_baseline:
            return None
        return ref

    def _evidence(self, res: SweepResult, ctx: FrameContext) -> CueObservation:
        """Per-pixel heights -> drop-off and overhang LLRs through the 3D sensor model."""
        return self.model.observe_pixels(
            PixelHeights(res.height, res.sigma_h, res.accepted, self.rays_base),
            self.setup.base_T_cam[:3, 3],
            ctx.window,
            ctx.odom_T_base,
            standing_margin=self.cfg.standing_margin,
            max_footprint_sigma=self.cfg.max_footprint_sigma,
        )
