"""Camera effects applied to rendered images (seeded): what a real, cheap camera adds.

Order, as in a camera: motion blur (exposure time x the true image motion from depth and
poses), defocus, lens distortion (plumb_bob, OpenCV's model), vignetting, auto-exposure gain
(drift and jumps), read + shot noise, 8-bit quantisation, JPEG compression.

Lens distortion: ``rgb/`` holds the raw (distorted) image described by ``camera_info.yaml``
(``distortion_model: plumb_bob``, ``D``); ``depth/`` and ``masks/`` stay rectified to the same
``K`` without distortion, as a registered ``image_rect`` depth stream is, so undistorting the
RGB with ``cv2.undistort(img, K, D)`` (new camera matrix = ``K``) aligns it with the depth.
The ideal image is rendered on a larger canvas with the same focal length (:func:`margin_px`)
so that the distorted image has no empty corners.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.geometry.camera import PinholeCamera

FloatArray = NDArray[np.float64]

NOISE_LEVELS = ("none", "mild", "strong")


def draw_effects(rng: np.random.Generator, noise_level: str | None = None) -> dict[str, Any]:
    """Sensor effect parameters (JSON-safe) drawn from ``rng``.

    ``noise_level`` (one of :data:`NOISE_LEVELS`) replaces the drawn level (a stratified
    design); the generator's draws are the same either way, so every other effect is unchanged.
    """
    level = str(NOISE_LEVELS[int(rng.choice(3, p=[0.25, 0.45, 0.3]))])
    by_level = {  # every level's values are drawn, whichever is used
        "none": (0.0, 0.0),
        "mild": (float(rng.uniform(1.0, 2.5)), float(rng.uniform(8.0, 20.0))),
        "strong": (float(rng.uniform(3.0, 6.0)), float(rng.uniform(2.0, 6.0))),
    }
    if noise_level is not None:
        if noise_level not in by_level:
            raise ValueError(f"noise_level: expected one of {NOISE_LEVELS}, got {noise_level!r}")
        level = noise_level
    read, gain = by_level[level]
    dist = None
    if rng.random() < 0.5:
        dist = [
            float(rng.uniform(-0.3, 0.05)),
            float(rng.uniform(-0.02, 0.08)),
            float(rng.uniform(-0.001, 0.001)),
            float(rng.uniform(-0.001, 0.001)),
            0.0,
        ]
    return {
        "noise_level": level,
        "read_sigma": read,
        "shot_gain": gain,
        "defocus_sigma": float(rng.uniform(0.3, 1.2)) if rng.random() < 0.5 else 0.0,
        "exposure_ms": float(rng.uniform(2.0, 20.0)) if rng.random() < 0.6 else 0.0,
        "ae_drift": float(rng.uniform(0.005, 0.03)) if rng.random() < 0.6 else 0.0,
        "ae_jumps_per_s": float(rng.uniform(0.1, 0.4)) if rng.random() < 0.4 else 0.0,
        "vignetting": float(rng.uniform(0.1, 0.45)) if rng.random() < 0.6 else 0.0,
        "jpeg_quality": int(rng.integers(50, 96)) if rng.random() < 0.7 else None,
        "distortion": dist,
        "seed": int(rng.integers(1 << 31)),
    }


def margin_px(camera: PinholeCamera, dist: list[float] | tuple[float, ...]) -> int:
    """Border (pixels, each side) the ideal render needs so that every distorted pixel has data."""
    w, h = camera.width, camera.height
    u = np.concatenate([np.arange(w), np.arange(w), np.zeros(h), np.full(h, w - 1.0)])
    v = np.concatenate([np.zeros(w), np.full(w, h - 1.0), np.arange(h), np.arange(h)])
    und = _undistort(camera, dist, np.column_stack([u, v]).astype(np.float64))
    over = max(
        float(np.max(-und[:, 0])),
        float(np.max(und[:, 0] - (w - 1))),
        float(np.max(-und[:, 1])),
        float(np.max(und[:, 1] - (h - 1))),
        0.0,
    )
    return int(np.ceil(over)) + 2


def _undistort(camera: PinholeCamera, dist: list[float] | tuple[float, ...], uv: FloatArray) -> FloatArray:
    out = cv2.undistortPoints(
        uv.reshape(-1, 1, 2),
        camera.K,
        np.asarray(dist, np.float64),
        P=camera.K,
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-6),
    )
    return np.asarray(out.reshape(-1, 2), dtype=np.float64)


def distortion_maps(
    camera: PinholeCamera, dist: list[float] | tuple[float, ...], margin: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``cv2.remap`` maps: for each distorted pixel, where it lies in the ideal render.

    The ideal render is ``margin`` pixels larger on every side than ``camera`` (same focal
    length, centred).
    """
    vv, uu = np.mgrid[0 : camera.height, 0 : camera.width].astype(np.float64)
    und = _undistort(camera, dist, np.column_stack([uu.ravel(), vv.ravel()]))
    mx = (und[:, 0] + margin).reshape(camera.height, camera.width).astype(np.float32)
    my = (und[:, 1] + margin).reshape(camera.height, camera.width).astype(np.float32)
    return mx, my


def distort_points(camera: PinholeCamera, dist: list[float] | tuple[float, ...], uv: FloatArray) -> FloatArray:
    """Distorted pixel positions (N, 2) of ideal (pinhole) pixel positions ``uv`` (N, 2)."""
    K = camera.K
    xn = (np.asarray(uv, np.float64) - [K[0, 2], K[1, 2]]) / [K[0, 0], K[1, 1]]
    pts = np.column_stack([xn, np.ones(len(xn))])
    out, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, np.asarray(dist, np.float64))
    return np.asarray(out.reshape(-1, 2), dtype=np.float64)


@dataclass
class CameraEffects:
    """Stateful per-sequence effect chain (exposure drift is a random walk over frames).

    Parameters
    ----------
    params : dict
        From :func:`draw_effects` (recorded in ``scene.json``).
    camera : PinholeCamera
        The output camera (distortion coefficients in ``params["distortion"]``).
    fps : float
    """

    params: dict[str, Any]
    camera: PinholeCamera
    fps: float
    margin: int = 0
    rng: np.random.Generator = field(init=False)
    log_gain: float = 0.0
    jump: float = 0.0
    maps: tuple[NDArray[np.float32], NDArray[np.float32]] | None = field(init=False, default=None)
    gains: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(int(self.params.get("seed", 0)))
        d = self.params.get("distortion")
        if d:
            self.maps = distortion_maps(self.camera, d, self.margin)

    def apply(self, rgb_big: NDArray[np.uint8], flow_big: FloatArray | None) -> NDArray[np.uint8]:
        """Effects on one ideal render (H + 2 margin, W + 2 margin, 3) -> camera image (H, W, 3).

        ``flow_big`` (H', W', 2): image motion (pixels) of each ideal pixel over one frame
        interval (None: no motion blur this frame).
        """
        p = self.params
        img = rgb_big.astype(np.float32)
        exp_ms = float(p.get("exposure_ms") or 0.0)
        if exp_ms > 0 and flow_big is not None:
            frac = exp_ms * 1e-3 * self.fps  # fraction of the frame interval the shutter is open
            n = int(np.clip(np.ceil(float(np.percentile(np.abs(flow_big), 99)) * frac), 1, 9))
            if n > 1:
                h, w = img.shape[:2]
                vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
                acc = np.zeros_like(img)
                for s in np.linspace(-0.5, 0.5, n):
                    acc += cv2.remap(
                        img,
                        uu + np.float32(s * frac) * flow_big[..., 0].astype(np.float32),
                        vv + np.float32(s * frac) * flow_big[..., 1].astype(np.float32),
                        cv2.INTER_LINEAR,
                        borderMode=cv2.BORDER_REFLECT,
                    )
                img = acc / np.float32(n)
        sig = float(p.get("defocus_sigma") or 0.0)
        if sig > 0:
            img = np.asarray(cv2.GaussianBlur(img, (0, 0), sig), dtype=np.float32)
        if self.maps is not None:
            img = np.asarray(
                cv2.remap(img, self.maps[0], self.maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE),
                dtype=np.float32,
            )
        elif self.margin:
            m = self.margin
            img = img[m:-m, m:-m]
        h, w = img.shape[:2]
        vig = float(p.get("vignetting") or 0.0)
        if vig > 0:
            yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
            r2 = ((xx - (w - 1) / 2) ** 2 + (yy - (h - 1) / 2) ** 2) / (((w - 1) / 2) ** 2 + ((h - 1) / 2) ** 2)
            img *= (1.0 - vig * r2)[..., None]
        drift = float(p.get("ae_drift") or 0.0)
        if drift > 0:
            self.log_gain = float(np.clip(0.9 * self.log_gain + self.rng.normal(0.0, drift), -0.3, 0.3))
        jumps = float(p.get("ae_jumps_per_s") or 0.0)
        if jumps > 0:
            self.jump *= float(np.exp(-1.0 / (0.5 * self.fps)))  # AE recovers in ~0.5 s
            if self.rng.random() < jumps / self.fps:
                self.jump += float(self.rng.choice([-1, 1]) * self.rng.uniform(0.1, 0.3))
        gain = float(np.exp(self.log_gain + self.jump))
        self.gains.append(gain)
        img *= np.float32(gain)
        read, shot = float(p.get("read_sigma") or 0.0), float(p.get("shot_gain") or 0.0)
        if shot > 0:
            # shot noise: variance = signal / gain (DN); read noise: constant variance
            var = np.clip(img, 0, 255) / np.float32(shot) + np.float32(read**2)
            img = img + self.rng.standard_normal(img.shape).astype(np.float32) * np.sqrt(var)
        elif read > 0:
            img = img + self.rng.normal(0.0, read, img.shape).astype(np.float32)
        out = np.clip(np.round(img), 0, 255).astype(np.uint8)
        q = p.get("jpeg_quality")
        if q is not None:
            ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(q)])
            dec = cv2.imdecode(buf, cv2.IMREAD_COLOR) if ok else None
            if dec is not None:
                out = np.ascontiguousarray(np.asarray(dec)[..., ::-1])
        return np.asarray(out, dtype=np.uint8)


def frame_flow(
    camera: PinholeCamera,
    depth_m: FloatArray,
    cam0_T_cam1: FloatArray,
) -> FloatArray:
    """Image motion (H, W, 2) of every pixel from this frame to the next (pixels).

    ``depth_m`` (H, W) is the depth along the optical axis; ``cam0_T_cam1`` the next camera
    pose in this one's frame. Pixels without depth move as if 10 m away.
    """
    h, w = depth_m.shape
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float32)
    z = np.where(depth_m > 0, depth_m, 10.0).astype(np.float32)
    x = (uu - np.float32(camera.cx)) / np.float32(camera.fx) * z
    y = (vv - np.float32(camera.cy)) / np.float32(camera.fy) * z
    T = np.linalg.inv(cam0_T_cam1).astype(np.float32)  # cam1_T_cam0
    X1 = T[0, 0] * x + T[0, 1] * y + T[0, 2] * z + T[0, 3]
    Y1 = T[1, 0] * x + T[1, 1] * y + T[1, 2] * z + T[1, 3]
    Z1 = np.maximum(T[2, 0] * x + T[2, 1] * y + T[2, 2] * z + T[2, 3], np.float32(1e-3))
    u1 = np.float32(camera.fx) * X1 / Z1 + np.float32(camera.cx)
    v1 = np.float32(camera.fy) * Y1 / Z1 + np.float32(camera.cy)
    return np.asarray(np.stack([u1 - uu, v1 - vv], axis=-1), dtype=np.float64)
