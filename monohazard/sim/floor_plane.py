"""Synthetic textured-floor sequences for testing and benchmarking the odometry sources.

(Moved here from ``odometry/synthetic.py``: ``odometry/`` holds motion sources only.)

A random multi-scale texture is laid on the world floor and rendered through the floor
homography for each base pose of a non-holonomic (unicycle) trajectory. Nothing is rendered
above the horizon (uniform grey), so only the floor carries features. Sequences can be written
in the TUM layout read by :class:`monohazard.io.sequence.Sequence`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.geometry.camera import Mounting, PinholeCamera, floor_homography, horizon_row
from monohazard.geometry.transforms import se2, se3_from_se2
from monohazard.io.writer import SequenceWriter

FloatArray = NDArray[np.float64]


def floor_texture(size: int, seed: int, contrast: float = 45.0) -> NDArray[np.uint8]:
    """A (size, size) uint8 texture: blurred noise at 1, 3 and 8 px scales, grey 128 +- ``contrast`` (1 sigma)."""
    rng = np.random.default_rng(seed)
    acc = np.zeros((size, size), np.float32)
    for sigma, w in ((1.0, 0.6), (3.0, 1.0), (8.0, 1.2)):
        n = rng.standard_normal((size, size)).astype(np.float32)
        b = cv2.GaussianBlur(n, (0, 0), sigma)
        acc += np.float32(w) * b / np.float32(b.std() + 1e-6)
    acc = (acc - acc.mean()) / (acc.std() + 1e-6)
    return np.asarray(np.clip(128 + contrast * acc, 0, 255), dtype=np.uint8)


@dataclass(frozen=True)
class FloorScene:
    """A textured floor: ``texture`` pixel (col, row) covers world (x0 + res col, y0 + res row).

    Attributes
    ----------
    texture : ndarray, shape (N, N), uint8
    resolution : float
        Metres per texture pixel.
    origin : tuple of float
        World (x, y) of texture pixel (0, 0), metres.
    """

    texture: NDArray[np.uint8]
    resolution: float
    origin: tuple[float, float]

    @classmethod
    def random(
        cls, size_m: float = 16.0, resolution: float = 0.004, seed: int = 0, contrast: float = 45.0
    ) -> FloorScene:
        n = round(size_m / resolution)
        return cls(floor_texture(n, seed, contrast), resolution, (-size_m / 2.0, -size_m / 2.0))

    def render(
        self,
        camera: PinholeCamera,
        mounting: Mounting,
        world_T_base: FloatArray,
        supersample: int = 2,
        noise_sigma: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> NDArray[np.uint8]:
        """Grey image (H, W) of the floor seen from the planar base pose ``world_T_base`` (3, 3).

        ``noise_sigma`` > 0 adds Gaussian sensor noise (grey levels) drawn from ``rng``.
        """
        base_T_cam = mounting.base_T_cam
        s = supersample
        cam_s = camera.scaled(s)
        H = floor_homography(cam_s, base_T_cam)  # base floor (x, y, 1) -> pixels
        world_T_tex = np.array(
            [[self.resolution, 0.0, self.origin[0]], [0.0, self.resolution, self.origin[1]], [0.0, 0.0, 1.0]]
        )
        # pixel ~ H base_T_world world_T_tex tex
        M = H @ np.linalg.inv(world_T_base) @ world_T_tex
        img = cv2.warpPerspective(
            self.texture,
            M,
            (cam_s.width, cam_s.height),
            flags=cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=128,
        )
        rows = np.arange(cam_s.height)
        hz = max(horizon_row(cam_s, base_T_cam, 0.0), horizon_row(cam_s, base_T_cam, cam_s.width - 1.0))
        img[rows <= hz + 2 * s] = 128
        out = cv2.resize(img, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
        if noise_sigma > 0:
            g = rng if rng is not None else np.random.default_rng()
            out = np.clip(out + g.normal(scale=noise_sigma, size=out.shape), 0, 255)
        return np.asarray(out, dtype=np.uint8)


def unicycle_trajectory(
    n: int, fps: float, seed: int, speed: float = 0.8, turn: float = 0.5
) -> tuple[FloatArray, FloatArray]:
    """A smooth non-holonomic trajectory: stamps (n,) s and planar poses ``world_T_base`` (n, 3, 3).

    Speed varies around ``speed`` m/s and the turn rate around zero with amplitude ``turn``
    rad/s (smooth sinusoids with random phases), so accelerations stay bounded.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / fps
    t = np.arange(n) * dt
    ph = rng.uniform(0, 2 * np.pi, 4)
    v = speed * (1.0 + 0.4 * np.sin(2 * np.pi * t / 7.0 + ph[0]) + 0.1 * np.sin(2 * np.pi * t / 2.3 + ph[1]))
    w = turn * (np.sin(2 * np.pi * t / 9.0 + ph[2]) + 0.3 * np.sin(2 * np.pi * t / 3.1 + ph[3]))
    poses = np.zeros((n, 3, 3))
    T = np.eye(3)
    for k in range(n):
        poses[k] = T
        th = w[k] * dt
        # exact arc of constant twist (v, 0, w) over dt
        if abs(th) < 1e-9:
            step = se2(v[k] * dt, 0.0, 0.0)
        else:
            r = v[k] / w[k]
            step = se2(r * np.sin(th), r * (1 - np.cos(th)), th)
        T = T @ step
    return np.asarray(t, dtype=np.float64), poses


def write_sequence(
    folder: str | Path,
    scene: FloorScene,
    camera: PinholeCamera,
    mounting: Mounting,
    stamps: FloatArray,
    world_T_bases: FloatArray,
    start_stamp: float = 1000.0,
    noise_sigma: float = 0.0,
    seed: int = 0,
) -> Path:
    """Render and write a TUM-layout sequence (through :class:`monohazard.io.writer.SequenceWriter`).

    rgb/ grey images, groundtruth.txt = ``world_T_cam``, camera_info.yaml, mounting.yaml.
    """
    writer = SequenceWriter(folder)
    base_T_cam = mounting.base_T_cam
    rng = np.random.default_rng(seed)
    for t, W in zip(stamps, world_T_bases, strict=True):
        img = scene.render(camera, mounting, W, noise_sigma=noise_sigma, rng=rng)
        writer.add(start_stamp + float(t), img, world_T_cam=se3_from_se2(W) @ base_T_cam)
    return writer.close(camera, mounting, {"generator": "monohazard.sim.floor_plane"}, camera_name="synthetic")


def default_rig() -> tuple[PinholeCamera, Mounting]:
    """640x480, 70 degree horizontal FOV, 0.8 m high, tilted 25 degrees down."""
    return PinholeCamera.from_fov(640, 480, 70.0), Mounting(height=0.8, pitch=float(np.radians(25.0)), x=0.3)


__all__ = ["FloorScene", "default_rig", "floor_texture", "unicycle_trajectory", "write_sequence"]
