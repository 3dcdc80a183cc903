"""Plane-sweep stereo over horizontal planes: a dense motion cue for drop-offs and overhangs.

Per pixel, the horizontal plane whose homography best explains the image ``baseline_frames``
ago gives the height of the surface seen there; a dense version of the point sensor model turns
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
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator
from scipy.special import ndtr

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.point_evidence import StructureHeights
from monohazard.cues.products import GrayImageRequest, ProductRequest
from monohazard.geometry.camera import PinholeCamera
from monohazard.geometry.transforms import invert
from monohazard.grids.window import GridWindow, hazard_cell_means

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]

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


class SweepEvidenceConfig(BaseModel):
    """Dense sensor model of the plane sweep (LLRs per frame in log-odds units, lengths in m).

    The equations follow :mod:`monohazard.cues.point_evidence`, written for one reading per pixel.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    floor_tolerance: float = Field(default=0.08, gt=0, le=0.5, description="|z| below this is floor (m)")
    height_noise: float = Field(default=0.02, ge=0, le=0.5, description="height std added to the sweep's (m)")
    floor_llr: float = Field(default=-0.3, ge=-3, le=0, description="drop-off LLR of a floor pixel at its cell")
    below_llr: float = Field(default=0.8, ge=0, le=3, description="drop-off LLR at a below-floor ray's crossing")
    band_llr: float = Field(default=0.4, ge=0, le=3, description="overhang LLR of a band point at its footprint")
    band_free_llr: float = Field(default=-0.15, ge=-3, le=0, description="overhang LLR of free band space")
    hazard_fraction: float = Field(
        default=0.3, gt=0, le=1, description="share of hazard readings that keeps a cell's hazard evidence"
    )
    max_range: float = Field(default=4.0, gt=0, le=20, description="horizontal range limit (m)")
    range_scale: float = Field(default=6.0, gt=0, le=100, description="LLR fades as exp(-(d/range_scale)^2)")
    free_height_tolerance: float = Field(
        default=0.1, ge=0, le=1, description="free readings clear a cell only within this of its seen heights (m)"
    )
    carve_stride: int = Field(default=4, ge=1, le=32, description="carve free band space along every n-th px ray")
    free_sample_cells: float = Field(default=1.5, gt=0, le=10, description="spacing of free-ray samples (cells)")
    edge_fill: float = Field(
        default=0.6, ge=0, le=2, description="widest floor-to-crossing gap in a column filled as missing floor (m)"
    )
    edge_fill_margin: float = Field(default=0.05, ge=0, le=1, description="fill starts this far past the floor (m)")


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
    evidence: SweepEvidenceConfig = Field(default_factory=SweepEvidenceConfig, description="dense sensor model")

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
        # warp only the rows that look at this side: dst row v -> full-image row v + r0
        T_roi = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, float(r0)], [0.0, 0.0, 1.0]])
        cur_roi = cur[r0:r1]
        n_k = len(sel)
        costs = np.empty((n_k, (r1 - r0) * w_img), np.float32)
        for j, k in enumerate(sel):
            Hk = plane_homography(K, refcam_T_cam, n_cam, float(H[k] - c)) @ T_roi
            warped = cv2.warpPerspective(
                ref,
                Hk,
                (w_img, r1 - r0),
                flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                borderMode=cv2.BORDER_CONSTANT,
                borderValue=_OUTSIDE,
            )
            # C_k = box(|g_n - warp_k(g_n^ref)|)
            costs[j] = cv2.boxFilter(
                cv2.absdiff(cur_roi, warped), -1, config.cost_window, borderType=cv2.BORDER_REFLECT
            ).reshape(-1)
        flat = r0 * w_img + np.arange((r1 - r0) * w_img)
        use = side[r0:r1].reshape(-1) & ok_tex[flat]
        idx = flat[use]
        C = costs[:, use]
        cols = np.arange(C.shape[1])
        # prefix / suffix minima over the planes (row loops: much faster than axis-0 reductions)
        pre = np.empty_like(C)
        suf = np.empty_like(C)
        pre[0] = C[0]
        suf[-1] = C[-1]
        for i in range(1, n_k):
            np.minimum(pre[i - 1], C[i], out=pre[i])
            np.minimum(suf[n_k - i], C[n_k - 1 - i], out=suf[n_k - 1 - i])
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
        best[idx] = sel[kb]
        margin[idx] = c2 - c1
        # parabola through (q_{k-1}, c_{k-1}), (q_k, c_k), (q_{k+1}, c_{k+1}) in q = 1 / (c - h)
        q = (1.0 / (c - H[sel])).astype(np.float32)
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


def next_floor_range(floor: NDArray[np.bool_], rng: FloatArray) -> FloatArray:
    """Per pixel, the footprint range of the nearest floor pixel at or below it in its column.

    Parameters
    ----------
    floor : ndarray of bool, shape (h, w)
        Pixels labelled floor.
    rng : ndarray, shape (h, w)
        Horizontal range (m) of each pixel's footprint.

    Returns
    -------
    ndarray, shape (h, w)
        NaN where the column has no floor pixel at or below.
    """
    h, w = floor.shape
    idx = np.where(floor, np.arange(h)[:, None], h)
    # nearest floor row >= v: running minimum from the bottom of the column
    nxt = np.minimum.accumulate(idx[::-1], axis=0)[::-1]
    padded = np.vstack([rng, np.full((1, w), np.nan)])
    return np.asarray(np.take_along_axis(padded, nxt, axis=0), np.float64)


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
        self.heights = StructureHeights()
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
        self.heights = StructureHeights()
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
        """Per-pixel heights -> drop-off and overhang LLRs on the window (see the module docstring)."""
        cfg = self.cfg
        ev = cfg.evidence
        window = ctx.window
        o = self.setup.base_T_cam[:3, 3]
        D = self.rays_base
        z = res.height
        acc = res.accepted
        down = D[..., 2] < -1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            # footprint on the ray at height z: s = (z - o_z) / D_z; floor crossing: s0 = -o_z / D_z
            s_fp = (z - o[2]) / D[..., 2]
            s0 = np.where(down, -o[2] / D[..., 2], np.nan)
        Dh = np.hypot(D[..., 0], D[..., 1])
        r_fp = s_fp * Dh
        r0 = s0 * Dh
        # sigma = sqrt(sigma_h^2 + height_noise^2); class probabilities of the height z
        sig = np.sqrt(np.where(acc, res.sigma_h, 1.0) ** 2 + ev.height_noise**2)
        tau = ev.floor_tolerance
        zz = np.where(acc, z, 1e3)
        p_below = ndtr((-tau - zz) / sig)
        p_floor = ndtr((tau - zz) / sig) - p_below
        p_band = ndtr((self.setup.band_max - zz) / sig) - ndtr((self.setup.band_min - zz) / sig)
        is_floor = acc & down & (p_floor > 0.5)
        is_below = acc & down & (p_below > 0.5)
        is_band = acc & (p_band > 0.5) & ~is_floor

        # ---- drop-off: floor pixels at their cell, below-floor pixels at their ray's floor crossing
        drop_r: list[FloatArray] = []
        drop_s: list[FloatArray] = []
        drop_m: list[NDArray[np.bool_]] = []
        drop_v: list[FloatArray] = []
        drop_h: list[NDArray[np.bool_]] = []
        for mask, s_at, r_at, v, hz in (
            (is_floor, s_fp, r_fp, ev.floor_llr * p_floor, False),
            (is_below, s0, r0, ev.below_llr * p_below, True),
        ):
            m = mask & (r_at <= ev.max_range)
            drop_s.append(s_at[m])
            drop_m.append(m)
            drop_r.append(r_at[m])
            drop_v.append(v[m])
            drop_h.append(np.full(int(m.sum()), hz))
        fill = self._edge_fill(is_floor, is_below, r0, p_below, acc)
        if fill is not None:
            fm, fv = fill
            m = fm & (r0 <= ev.max_range)
            drop_s.append(s0[m])
            drop_m.append(m)
            drop_r.append(r0[m])
            drop_v.append(fv[m])
            drop_h.append(np.ones(int(m.sum()), bool))
        d_xy = np.concatenate(
            [self._odom_xy(o, D[m], sv, ctx.odom_T_base) for m, sv in zip(drop_m, drop_s, strict=True)]
        )
        rr = np.concatenate(drop_r)
        # range fading: w = exp(-(d / range_scale)^2)
        d_v = np.concatenate(drop_v) * np.exp(-((rr / ev.range_scale) ** 2))
        d_h = np.concatenate(drop_h)
        drop = _cells(window, d_xy, d_v, d_h, np.zeros(len(d_v), bool), ev.hazard_fraction)

        # ---- overhang: band points whose floor below lies beyond them, free floor and free ray stretches
        r_next = next_floor_range(is_floor, np.where(is_floor, r_fp, np.nan))
        with np.errstate(invalid="ignore", divide="ignore"):
            # footprint range r = (c - z) / tan(depression)  =>  sigma_r = r sigma_h / |c - z|
            sig_r = r_fp * sig / np.abs(o[2] - zz)
            # a band point overhangs when the floor below it in the image lies beyond its footprint
            over_pt = (
                is_band
                & (sig_r <= cfg.max_footprint_sigma)
                & (r_next > r_fp + cfg.standing_margin + 2.0 * sig_r)
                & (r_fp <= ev.max_range)
            )
        free_pt = is_floor & (r_fp <= ev.max_range)
        xy_b = self._odom_xy(o, D[over_pt], s_fp[over_pt], ctx.odom_T_base)
        xy_f = self._odom_xy(o, D[free_pt], s_fp[free_pt], ctx.odom_T_base)
        v_b = ev.band_llr * p_band[over_pt] * np.exp(-((r_fp[over_pt] / ev.range_scale) ** 2))
        v_f = ev.band_free_llr * (1.0 - p_band[free_pt]) * np.exp(-((r_fp[free_pt] / ev.range_scale) ** 2))
        carve = free_pt.copy()
        st = ev.carve_stride
        sub = np.zeros_like(carve)
        sub[st // 2 :: st, st // 2 :: st] = True
        carve &= sub
        c_xy, c_z, c_v = self._carve(o, D[carve], s_fp[carve], r_fp[carve], ctx.odom_T_base)
        o_xy = np.concatenate([xy_b, xy_f, c_xy])
        o_v = np.concatenate([v_b, v_f, c_v])
        o_z = np.concatenate([z[over_pt], z[free_pt], c_z])
        o_h = np.concatenate([np.ones(len(v_b), bool), np.zeros(len(v_f) + len(c_v), bool)])
        o_free = np.concatenate([np.zeros(len(v_b) + len(v_f), bool), np.ones(len(c_v), bool)])
        # free readings only clear a cell at the heights where structure was seen there
        self.heights.align(window)
        rows, cols, inside = window.cell_of(o_xy)
        flat = rows * window.cols + cols
        self.heights.add(flat[inside & o_h], o_z[inside & o_h])
        informative = o_h | ~inside | self.heights.contradicts(flat, o_z, ev.free_height_tolerance)
        over = _cells(
            window, o_xy[informative], o_v[informative], o_h[informative], o_free[informative], ev.hazard_fraction
        )
        return CueObservation(
            llr={HazardClass.DROPOFF: drop[0], HazardClass.OVERHANG: over[0]},
            observed={HazardClass.DROPOFF: drop[1], HazardClass.OVERHANG: over[1]},
        )

    def _edge_fill(
        self,
        is_floor: NDArray[np.bool_],
        is_below: NDArray[np.bool_],
        r0: FloatArray,
        p_below: FloatArray,
        acc: NDArray[np.bool_],
    ) -> tuple[NDArray[np.bool_], FloatArray] | None:
        """Missing floor between a floor pixel and the below-floor pixel above it in the same column.

        The cost window straddles a drop edge, so the pixels just past it are rarely accepted.
        A column whose nearest accepted pixel below is floor (crossing ``r_f``) and nearest
        accepted pixel above is below-floor (crossing ``r_c``, ``r_c - r_f <= edge_fill``) gets
        the below pixel's LLR at the crossings of the unaccepted pixels in between that lie at
        least ``edge_fill_margin`` past ``r_f``.

        Returns
        -------
        (mask, values) or None
            Pixels to fill (h, w) and their LLR (h, w).
        """
        ev = self.cfg.evidence
        if ev.edge_fill <= 0:
            return None
        h_img, w_img = is_floor.shape
        lab = is_floor | is_below
        rows = np.arange(h_img)[:, None]
        # nearest labelled row strictly below (larger row) and strictly above (smaller row) of each pixel
        nb = np.minimum.accumulate(np.where(lab, rows, h_img)[::-1], axis=0)[::-1]
        nb = np.vstack([nb[1:], np.full((1, w_img), h_img)])
        na = np.maximum.accumulate(np.where(lab, rows, -1), axis=0)
        na = np.vstack([np.full((1, w_img), -1), na[:-1]])
        gap = ~acc & (nb < h_img) & (na >= 0)
        if not np.any(gap):
            return None
        cols = np.broadcast_to(np.arange(w_img), (h_img, w_img))
        nb_c = np.minimum(nb, h_img - 1)
        na_c = np.maximum(na, 0)
        f_ok = is_floor[nb_c, cols]
        b_ok = is_below[na_c, cols]
        r_f = r0[nb_c, cols]
        r_c = r0[na_c, cols]
        with np.errstate(invalid="ignore"):
            m = gap & f_ok & b_ok & (r_c - r_f <= ev.edge_fill) & (r0 >= r_f + ev.edge_fill_margin)
        if not np.any(m):
            return None
        return m, ev.below_llr * p_below[na_c, cols]

    def _carve(
        self, o: FloatArray, D: FloatArray, s_fp: FloatArray, r_fp: FloatArray, odom_T_base: FloatArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Samples of the free in-band stretch of floor-pixel rays: odom xy (M, 2), height (M,), LLR (M,)."""
        ev = self.cfg.evidence
        bmin, bmax = self.setup.band_min, self.setup.band_max
        if len(D) == 0:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        dz = D[:, 2]
        # ray height o_z + s D_z is in the band for s in [s_a, s_b]; stop 2 cells short of the footprint
        s_a = np.clip((bmax - o[2]) / dz, 0.0, None)
        s_b = (bmin - o[2]) / dz
        Dh = np.maximum(np.hypot(D[:, 0], D[:, 1]), 1e-9)
        s_b = np.minimum(s_b, s_fp - 2 * self.setup.resolution / Dh)
        length = np.maximum(s_b - s_a, 0.0) * Dh
        spacing = self.setup.resolution * ev.free_sample_cells
        n = np.where(length > 0, np.ceil(length / spacing).astype(np.intp) + 1, 0)
        if n.sum() == 0:
            return np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        idx = np.repeat(np.arange(len(D)), n)
        k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
        s = s_a[idx] + (s_b - s_a)[idx] * k / np.maximum(n[idx] - 1, 1)
        xy = self._odom_xy(o, D[idx], s, odom_T_base)
        zs = o[2] + s * dz[idx]
        # free stretch: band_free_llr exp(-(d / range_scale)^2) at the sample's range d = s |D_xy|
        v = ev.band_free_llr * np.exp(-(((s * Dh[idx]) / ev.range_scale) ** 2))
        return xy, zs, v

    @staticmethod
    def _odom_xy(o: FloatArray, D: FloatArray, s: FloatArray, odom_T_base: FloatArray) -> FloatArray:
        """Odom xy (N, 2) of base points ``o + s D`` (D shape (N, 3), s shape (N,))."""
        R = odom_T_base[:2, :2]
        t = odom_T_base[:2, 3]
        x = o[0] + s * D[:, 0]
        y = o[1] + s * D[:, 1]
        # xy_odom = R xy_base + t
        return np.column_stack([R[0, 0] * x + R[0, 1] * y + t[0], R[1, 0] * x + R[1, 1] * y + t[1]])


def _cells(
    window: GridWindow,
    xy: FloatArray,
    values: FloatArray,
    hazard: NDArray[np.bool_],
    free: NDArray[np.bool_],
    hazard_fraction: float,
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Per-cell LLR (rows, cols) and observed mask.

    The shared rule of :func:`monohazard.grids.window.hazard_cell_means`.
    """
    return hazard_cell_means(window, xy, values, hazard, hazard_fraction, surface=~free)
