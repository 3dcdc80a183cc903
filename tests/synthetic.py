"""Analytic test scenes: axis-aligned boxes ray-cast exactly, written as TUM-style folders.

Independent of the MuJoCo generator so that the core can be tested with exact geometry.
World frame: z up, floor at z = 0.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import make_transform, rot_z
from monohazard.io.writer import SequenceWriter

Box = tuple[tuple[float, float, float], tuple[float, float, float]]

# Floor at z=0 for x < 3, a 0.5 m drop beyond x = 3; a table top 0.72..0.76 m at x 1.5..2.1.
DROP_X = 3.0
TABLE: Box = ((1.5, 0.6, 0.72), (2.1, 1.4, 0.76))
SCENE: list[Box] = [
    ((-10.0, -5.0, -0.3), (DROP_X, 5.0, 0.0)),  # upper floor slab
    ((DROP_X, -5.0, -0.8), (12.0, 5.0, -0.5)),  # lower floor
    TABLE,
]


def raycast(origins: NDArray[np.float64], dirs: NDArray[np.float64], boxes: list[Box]) -> NDArray[np.float64]:
    """Distance along each ray (N,) to the first box hit (slab method); inf for no hit."""
    best = np.full(len(dirs), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / dirs
        for lo, hi in boxes:
            t1 = (np.asarray(lo) - origins) * inv
            t2 = (np.asarray(hi) - origins) * inv
            tmin = np.nanmax(np.minimum(t1, t2), axis=1)
            tmax = np.nanmin(np.maximum(t1, t2), axis=1)
            hit = (tmax >= tmin) & (tmax > 1e-6)
            t = np.where(tmin > 1e-6, tmin, tmax)
            best = np.where(hit & (t < best), t, best)
    return best


def render_depth(camera: PinholeCamera, world_T_cam: NDArray[np.float64], boxes: list[Box]) -> NDArray[np.float32]:
    """Depth along the optical axis (H, W) in metres; 0 where nothing is hit."""
    vs, us = np.mgrid[0 : camera.height, 0 : camera.width]
    uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
    rays = camera.rays(uv)  # z = 1 in the camera frame
    d_world = rays @ world_T_cam[:3, :3].T
    o = np.broadcast_to(world_T_cam[:3, 3], d_world.shape)
    t = raycast(o, d_world, boxes)  # t along rays with z_cam = 1, so t is the optical depth
    depth = np.where(np.isfinite(t), t, 0.0).reshape(camera.height, camera.width)
    return depth.astype(np.float32)


def write_sequence(
    root: Path,
    n_frames: int = 12,
    speed: float = 0.5,
    fps: float = 10.0,
    camera: PinholeCamera | None = None,
    mounting: Mounting | None = None,
) -> Path:
    """Write a TUM-style folder driving along +x from x=0 toward the drop at DROP_X."""
    cam = camera or PinholeCamera.from_fov(160, 120, 65.0)
    mnt = mounting or Mounting(height=1.0)
    writer = SequenceWriter(root)
    rng = np.random.default_rng(0)
    texture = rng.integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8)
    for k in range(n_frames):
        t = k / fps
        world_T_base = make_transform(rot_z(0.0), [speed * t, 0.0, 0.0])
        world_T_cam = world_T_base @ mnt.base_T_cam
        # one fixed texture plus a little sensor noise per frame (a camera never repeats an image exactly;
        # the runner refuses exact repeats as a frozen camera)
        noisy = np.clip(texture + rng.normal(0.0, 3.0, texture.shape), 0, 255).astype(np.uint8)
        writer.add(t, noisy, render_depth(cam, world_T_cam, SCENE), world_T_cam=world_T_cam)
    return writer.close(cam, mnt, {"fps": fps})
