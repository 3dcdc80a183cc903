"""Synthetic scenes for the motion-cue tests: known points, known motion, rendered floors."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.cues.base import CueSetup, FrameContext
from monohazard.cues.products import FrameProducts
from monohazard.cues.tracking import TrackerConfig, TrackSet
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert, make_transform, rot_z
from monohazard.grids.window import GridWindow
from monohazard.odometry.base import MotionEstimate

FloatArray = NDArray[np.float64]

CAMERA = PinholeCamera.from_fov(640, 480, 70.0)
MOUNTING = Mounting(height=1.0, pitch=0.30)
SETUP = CueSetup(camera=CAMERA, mounting=MOUNTING, resolution=0.05, band_min=0.05, band_max=1.6, max_range=4.0)
# odom x in [-1, 7), y in [-4, 4)
WINDOW = GridWindow(resolution=0.05, rows=160, cols=160, origin_i=-20, origin_j=-80)


def straight_poses(n: int, step: float, lateral: float = 0.0) -> list[FloatArray]:
    """Base poses in odom moving forward by ``step`` m per frame (optionally sideways too)."""
    return [make_transform(np.eye(3), [k * step, k * lateral, 0.0]) for k in range(n)]


def rotating_poses(n: int, yaw_step: float) -> list[FloatArray]:
    """Base poses turning in place (camera centre above the base origin: pure rotation)."""
    return [make_transform(rot_z(k * yaw_step), [0.0, 0.0, 0.0]) for k in range(n)]


def project(points_odom: FloatArray, odom_T_base: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Pixels of odom points in the camera at ``odom_T_base`` and an in-image mask."""
    cam_T_odom = invert(odom_T_base @ MOUNTING.base_T_cam)
    X = points_odom @ cam_T_odom[:3, :3].T + cam_T_odom[:3, 3]
    uv, front = CAMERA.project(X)
    return uv, front & CAMERA.in_image(uv, margin=2.0)


def occluded(
    points_odom: FloatArray, odom_T_base: FloatArray, rects: list[tuple[int, float, tuple[float, float, float, float]]]
) -> NDArray[np.bool_]:
    """Points hidden behind axis-aligned rectangles ``(axis, value, (a0, a1, b0, b1))``.

    A rectangle lies in the plane ``coord[axis] = value`` and spans the other two coordinates
    (in increasing axis order) over ``[a0, a1] x [b0, b1]``.
    """
    o = (odom_T_base @ MOUNTING.base_T_cam)[:3, 3]
    hidden = np.zeros(len(points_odom), bool)
    D = points_odom - o
    for axis, value, (a0, a1, b0, b1) in rects:
        others = [i for i in range(3) if i != axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (value - o[axis]) / D[:, axis]
        X = o + s[:, None] * D
        hit = (s > 1e-6) & (s < 1 - 1e-3)
        hit &= (X[:, others[0]] >= a0) & (X[:, others[0]] <= a1) & (X[:, others[1]] >= b0) & (X[:, others[1]] <= b1)
        hidden |= hit
    return hidden


def track_history(
    points_odom: FloatArray,
    poses: list[FloatArray],
    k: int,
    K: int,
    noise_px: float,
    rng: np.random.Generator,
    rects: list[tuple[int, float, tuple[float, float, float, float]]] | None = None,
) -> TrackSet:
    """Tracks of ``points_odom`` at frame k with K positions of history (noise per observation)."""
    N = len(points_odom)
    hist = np.full((N, K, 2), np.nan)
    for j in range(K):
        if k - j < 0:
            break
        uv, ok = project(points_odom, poses[k - j])
        if rects:
            ok &= ~occluded(points_odom, poses[k - j], rects)
        uv = uv + rng.normal(0.0, noise_px, uv.shape)
        hist[ok, j] = uv[ok]
    vis = np.isfinite(hist[:, 0, 0])
    ids = np.flatnonzero(vis).astype(np.int64)
    return TrackSet(
        frame_index=k,
        source=-1,
        ids=ids,
        uv=hist[vis, 0].copy(),
        ages=np.full(len(ids), K, np.int64),
        history=hist[vis],
    )


class SyntheticTracks(FrameProducts):
    """Products whose tracks are given (synthetic), whatever tracker settings the cue asks for."""

    def __init__(self, frame: Frame, tracks: TrackSet | None) -> None:
        super().__init__(frame.index, frame=frame)
        self._given = tracks

    def tracks(self, tracker: TrackerConfig) -> TrackSet:
        if self._given is None:
            return super().tracks(tracker)
        return self._given


def context(
    k: int,
    poses: list[FloatArray],
    sigma_t: float = 1e-3,
    sigma_r: float = 1e-4,
    tracks: TrackSet | None = None,
) -> FrameContext:
    """FrameContext for frame k with a metric motion estimate from the true poses (and synthetic ``tracks``)."""
    img = np.zeros((CAMERA.height, CAMERA.width, 3), np.uint8)
    frame = Frame(index=k, stamp=k / 30.0, image=img, gray=img[:, :, 0])
    prev = None if k == 0 else Frame(index=k - 1, stamp=(k - 1) / 30.0, image=img, gray=img[:, :, 0])
    prev_T_curr = np.eye(4) if k == 0 else invert(poses[k - 1]) @ poses[k]
    cov = np.diag([sigma_t**2] * 3 + [sigma_r**2] * 3)
    motion = MotionEstimate(odom_T_base=poses[k], prev_T_curr=prev_T_curr, covariance=cov, source="test")
    return FrameContext(
        frame=frame,
        prev_frame=prev,
        motion=motion,
        window=WINDOW,
        odom_T_base=poses[k],
        products=SyntheticTracks(frame, tracks),
    )


def cells_mask(xmin: float, xmax: float, ymin: float, ymax: float) -> NDArray[np.bool_]:
    """Window cells whose centres lie in an odom box."""
    X, Y = WINDOW.centers()
    return np.asarray((xmin <= X) & (xmax > X) & (ymin <= Y) & (ymax > Y))


# ---------------------------------------------------------------- rendering a floor with a step down
def make_texture(rng: np.random.Generator, size: int = 2400) -> NDArray[np.uint8]:
    """Random blob texture (uint8) for a 12 m x 12 m area at 200 px/m."""
    t = rng.random((size // 4, size // 4)).astype(np.float32)
    t = cv2.resize(t, (size, size), interpolation=cv2.INTER_CUBIC)
    fine = cv2.GaussianBlur(rng.random((size, size)).astype(np.float32), (0, 0), 1.5)
    t = 0.5 * t + 0.5 * (fine - fine.min()) / (fine.max() - fine.min())
    t = (t - t.min()) / (t.max() - t.min())
    return np.asarray(np.clip(t * 255, 0, 255), np.uint8)


def render_step(
    texture: NDArray[np.uint8], odom_T_base: FloatArray, edge_x: float, drop: float, px_per_m: float = 200.0
) -> NDArray[np.uint8]:
    """Grey image of a textured floor (z = 0 for x < edge_x) with a lower floor (z = -drop) beyond.

    The odom frame is the world; texture pixel (col, row) = ((x + 6) px_per_m, (y + 6) px_per_m).
    """
    odom_T_cam = odom_T_base @ MOUNTING.base_T_cam
    v, u = np.mgrid[0 : CAMERA.height, 0 : CAMERA.width].astype(np.float64)
    rays = np.stack([(u - CAMERA.cx) / CAMERA.fx, (v - CAMERA.cy) / CAMERA.fy, np.ones_like(u)], axis=-1)
    d = rays @ odom_T_cam[:3, :3].T
    o = odom_T_cam[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = -o[2] / d[..., 2]
        s1 = (-drop - o[2]) / d[..., 2]
    x0 = o[0] + s0 * d[..., 0]
    upper = (d[..., 2] < 0) & (x0 < edge_x)
    s = np.where(upper, s0, s1)
    hit = d[..., 2] < 0
    X = o[0] + s * d[..., 0]
    Y = o[1] + s * d[..., 1]
    # the lower floor uses the texture shifted so the two levels do not look alike
    off = np.where(upper, 0.0, 1.3)
    mx = ((X + 6.0 + off) * px_per_m).astype(np.float32)
    my = ((Y + 6.0) * px_per_m).astype(np.float32)
    img = cv2.remap(texture, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    img = np.where(hit, img, 128).astype(np.uint8)
    return np.asarray(img)
