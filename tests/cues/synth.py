"""Tiny ray-cast renderer of textured planar scenes with known geometry (test helper)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.cues.base import Cue, CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert, make_transform
from monohazard.grids.window import GridWindow
from monohazard.odometry.base import MotionEstimate

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class HPlane:
    """Horizontal rectangle z = height over x in [x0, x1), y in [y0, y1) (odom, m)."""

    height: float
    x0: float = -1e3
    x1: float = 1e3
    y0: float = -1e3
    y1: float = 1e3
    texture_seed: int = 0
    flat: bool = False  # featureless (uniform grey + sensor noise)
    slope_x: float = 0.0  # a ramp: z = height + slope_x (x - x0) (rise per metre of x; 0 = horizontal)


@dataclass(frozen=True)
class VPlane:
    """Vertical wall x = x_pos (odom, m), facing the robot."""

    x_pos: float
    texture_seed: int = 5


@dataclass
class Scene:
    hplanes: list[HPlane] = field(default_factory=list)
    vplanes: list[VPlane] = field(default_factory=list)


def _texture(seed: int, n: int = 256) -> NDArray[np.float32]:
    rng = np.random.default_rng(seed)
    t = rng.random((n, n)).astype(np.float32)
    t = cv2.GaussianBlur(t, (0, 0), 1.2)
    t = (t - t.min()) / (t.max() - t.min())
    return (40 + 180 * t).astype(np.float32)


def _lookup(tex: NDArray[np.float32], x: FloatArray, y: FloatArray) -> NDArray[np.float32]:
    """Bilinear, wrapping texture lookup at continuous texel coordinates."""
    n = tex.shape[0]
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = (x - x0).astype(np.float32)
    fy = (y - y0).astype(np.float32)
    i0 = x0.astype(np.int64) % n
    j0 = y0.astype(np.int64) % n
    i1 = (i0 + 1) % n
    j1 = (j0 + 1) % n
    top = tex[j0, i0] * (1 - fx) + tex[j0, i1] * fx
    bot = tex[j1, i0] * (1 - fx) + tex[j1, i1] * fx
    return np.asarray(top * (1 - fy) + bot * fy, dtype=np.float32)


def render(
    scene: Scene,
    camera: PinholeCamera,
    mounting: Mounting,
    odom_T_base: FloatArray,
    noise_seed: int = 0,
    texel: float = 0.02,
) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
    """Grey image (H, W) uint8 and depth (H, W) float32 (camera z, m) of the scene."""
    h, w = camera.height, camera.width
    vs, us = np.mgrid[0:h, 0:w]
    uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
    odom_T_cam = odom_T_base @ mounting.base_T_cam
    d = camera.rays(uv) @ odom_T_cam[:3, :3].T
    o = odom_T_cam[:3, 3]
    best = np.full(len(uv), np.inf)
    img = np.full(len(uv), 128.0, np.float32)
    rng = np.random.default_rng(noise_seed)
    for p in scene.hplanes:
        with np.errstate(divide="ignore", invalid="ignore"):
            # o_z + s d_z = height + slope_x (o_x + s d_x - x0)
            s = (p.height + p.slope_x * (o[0] - p.x0) - o[2]) / (d[:, 2] - p.slope_x * d[:, 0])
        P = o + s[:, None] * d
        hit = (s > 1e-6) & (P[:, 0] >= p.x0) & (P[:, 0] < p.x1) & (P[:, 1] >= p.y0) & (P[:, 1] < p.y1) & (s < best)
        if not np.any(hit):
            continue
        best = np.where(hit, s, best)
        if p.flat:
            img[hit] = 150.0
        else:
            tex = _texture(p.texture_seed)
            img[hit] = _lookup(tex, P[hit, 0] / texel, P[hit, 1] / texel)
    for q in scene.vplanes:
        with np.errstate(divide="ignore", invalid="ignore"):
            s = (q.x_pos - o[0]) / d[:, 0]
        P = o + s[:, None] * d
        hit = (s > 1e-6) & (s < best)
        if not np.any(hit):
            continue
        best = np.where(hit, s, best)
        tex = _texture(q.texture_seed)
        img[hit] = _lookup(tex, P[hit, 1] / texel, P[hit, 2] / texel)
    img = img + rng.normal(0.0, 1.5, img.shape).astype(np.float32)
    gray = np.clip(img, 0, 255).astype(np.uint8).reshape(h, w)
    depth = np.where(np.isfinite(best), best, 0.0).astype(np.float32).reshape(h, w)  # rays have cam z = 1
    return gray, depth


def default_rig() -> tuple[PinholeCamera, Mounting]:
    return PinholeCamera.from_fov(640, 480, 70.0), Mounting(height=1.0, pitch=np.radians(20.0))


def frame_pair_context(
    scene: Scene,
    step: float = 0.06,
    x0: float = 0.0,
    with_motion: bool = True,
    resolution: float = 0.05,
) -> tuple[FrameContext, CueSetup]:
    """FrameContext for the robot driving ``step`` m forward from odom x = x0."""
    camera, mounting = default_rig()
    odom_T_prev = make_transform(np.eye(3), [x0, 0.0, 0.0])
    odom_T_base = make_transform(np.eye(3), [x0 + step, 0.0, 0.0])
    g0, _ = render(scene, camera, mounting, odom_T_prev, noise_seed=1)
    g1, d1 = render(scene, camera, mounting, odom_T_base, noise_seed=2)
    prev = Frame(index=0, stamp=0.0, image=cv2.cvtColor(g0, cv2.COLOR_GRAY2BGR), gray=g0)
    cur = Frame(index=1, stamp=0.1, image=cv2.cvtColor(g1, cv2.COLOR_GRAY2BGR), gray=g1, depth=d1)
    prev_T_curr = invert(odom_T_prev) @ odom_T_base
    motion = (
        MotionEstimate(odom_T_base=odom_T_base, prev_T_curr=prev_T_curr, covariance=np.eye(6) * 1e-6, source="test")
        if with_motion
        else None
    )
    window = GridWindow(resolution, 120, 120, 0, 0).centered_on(float(odom_T_base[0, 3]), 0.0)
    ctx = FrameContext(frame=cur, prev_frame=prev, motion=motion, window=window, odom_T_base=odom_T_base)
    setup = CueSetup(camera=camera, mounting=mounting, resolution=resolution)
    return ctx, setup


def drive_straight(
    cue: Cue[Any],
    scene: Scene,
    camera: PinholeCamera,
    mounting: Mounting,
    window: GridWindow,
    fps: float,
    until: float,
    speed: float = 0.7,
    dtype: type[np.floating[Any]] = np.float64,
) -> dict[HazardClass, NDArray[Any]]:
    """Drive along odom +x at ``speed`` m/s up to ``until`` m, one rendered frame each 1/``fps`` s,
    with exact poses; returns each class's LLR summed over the frames (observed cells only),
    (rows, cols) of ``window`` in ``dtype``."""
    total = {h: np.zeros(window.shape, dtype) for h in (HazardClass.DROPOFF, HazardClass.OVERHANG)}
    prev = make_transform(np.eye(3), [0.0, 0.0, 0.0])
    for i in range(round(until * fps / speed) + 1):
        pose = make_transform(np.eye(3), [speed * i / fps, 0.0, 0.0])
        g, _ = render(scene, camera, mounting, pose, noise_seed=i)
        frame = Frame(index=i, stamp=i / fps, image=cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), gray=g)
        motion = MotionEstimate(pose, invert(prev) @ pose, np.eye(6) * 1e-8, "test")
        obs: CueObservation | None = cue.observe(FrameContext(frame, frame, motion, window, pose))
        prev = pose
        if obs is not None:
            for h in total:
                total[h] += np.where(obs.observed[h], obs.llr[h], 0.0)
    return total
