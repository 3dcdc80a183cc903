"""Feature front ends of the motion sources: which pixels match between two frames.

- ``"sift"`` (the paper's method, sections V-E, VI-A): Harris corners (structure tensor smoothed
  with a Gaussian of sigma 1.7 px, non-maximum suppression over 2 px, the strongest
  ``max_corners``), upright SIFT descriptors at them (~7 px support radius), mutual nearest
  neighbours by descriptor distance;
- ``"orb"``: FAST + rBRIEF, mutual nearest neighbours by Hamming distance;
- ``"klt"``: Shi-Tomasi corners tracked by pyramidal Lucas-Kanade optical flow, no descriptors;
  tracks persist across frames and carry ids.
"""

from __future__ import annotations

from typing import Any, Literal, Protocol

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.flow import track_lk

FloatArray = NDArray[np.float64]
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
    klt_border: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="tracks whose current position is closer to the image border than this fraction of half the "
        "LK window are dropped (their window reaches past the image; 1 = the whole window inside)",
    )
    klt_redetect: float = Field(
        default=0.5, gt=0, le=1, description="detect new corners when fewer than this fraction of max_corners survive"
    )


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
        return _matched_pixels(prev, uv, desc, cv2.NORM_L2)


def _matched_pixels(
    prev: tuple[FloatArray, NDArray[Any]] | None, uv: FloatArray, desc: NDArray[Any], norm: int
) -> tuple[FloatArray, FloatArray]:
    """Pixels (N, 2) in the previous and the current image of the mutual nearest-neighbour matches."""
    if prev is None or len(prev[0]) == 0 or len(uv) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2))
    ms = _mutual_matches(prev[1], desc, norm)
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
        return _matched_pixels(prev, uv, d, cv2.NORM_HAMMING)


def detect_in_buckets(
    gray: NDArray[np.uint8],
    m: NDArray[np.uint8],
    need: int,
    grid: tuple[int, int],
    quality: float,
    min_distance: float,
) -> list[FloatArray]:
    """Up to ``need`` Shi-Tomasi corners ((k, 2) pixel arrays, one per bucket) spread over ``grid`` = (columns,
    rows) buckets of the rows where the mask ``m`` (uint8, 0 = excluded) is set; each bucket gets an equal share."""
    gc, gr = grid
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
                qualityLevel=quality,
                minDistance=min_distance,
                mask=np.ascontiguousarray(sub),
                blockSize=5,
            )
            if new is not None:
                out.append(new.reshape(-1, 2).astype(np.float64) + np.array([ce[j], re[i]], np.float64))
    return out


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
        return detect_in_buckets(gray, m, need, self.p.klt_grid, self.p.klt_quality, self.p.klt_min_distance)

    def match(
        self, gray: NDArray[np.uint8], mask: NDArray[np.uint8] | None, prev_to_curr: FloatArray | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Track the corners into ``gray``; see :meth:`FrontEnd.match`.

        ``prev_to_curr`` (3, 3), optional: a predicted homography from previous to current pixels
        (e.g. the floor's under the predicted motion). The previous image is warped by it before
        tracking, so Lucas-Kanade only has to find the small residual motion of an undeformed
        patch: without it, a patch of floor stretched by a wide baseline (1 m per frame on a road,
        or a camera tilted at the floor) is tracked with a bias of tenths of a pixel.
        """
        prev_gray, self._prev_gray = self._prev_gray, gray
        if prev_gray is None or len(self._pts) == 0:
            self._detect(gray, mask, np.zeros((0, 1, 2), np.float32), np.zeros(0, np.int64))
            self.last_ids = np.zeros(0, np.int64)
            return np.zeros((0, 2)), np.zeros((0, 2))
        p0 = self._pts
        src, start = prev_gray, p0
        if prev_to_curr is not None:
            # warped(x) = prev(H^-1 x): floor pixels land where the prediction puts them in the current image
            src = np.asarray(
                cv2.warpPerspective(
                    prev_gray,
                    prev_to_curr,
                    (gray.shape[1], gray.shape[0]),
                    flags=cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_REPLICATE,
                ),
                dtype=np.uint8,
            )
            start = cv2.perspectiveTransform(p0.astype(np.float64), prev_to_curr).astype(np.float32)
        q, good = track_lk(
            src,
            gray,
            start,
            win_size=self.p.klt_window,
            max_level=self.p.klt_levels,
            fb_max_error=self.p.klt_max_error if self.p.klt_fb_check else None,
        )
        h, w = gray.shape
        # a track whose window reaches past the image border is matched against extrapolated pixels: drop it
        b = self.p.klt_border * 0.5 * self.p.klt_window
        good &= (q[:, 0] >= b) & (q[:, 0] <= w - 1 - b) & (q[:, 1] >= b) & (q[:, 1] <= h - 1 - b)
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


__all__ = [
    "Detector",
    "FeatureParams",
    "FrontEnd",
    "HarrisSiftFrontEnd",
    "KltFrontEnd",
    "OrbFrontEnd",
    "detect_in_buckets",
    "harris_corners",
    "make_front_end",
]
