"""The wheelchair-like camera path through a scene.

The base drives on the floor (z = 0) at constant speed with a gentle sinusoidal heading
change; the camera rides on it through :class:`monohazard.geometry.camera.Mounting`. Poses are
``world_T_base`` (REP 103 base) and ``world_T_cam`` (OpenCV optical frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from monohazard.errors import ConfigError
from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import make_transform, rot_y, rot_z
from monohazard.sim.scenes import Scene

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CameraPath:
    """Sampled poses of the drive.

    Attributes
    ----------
    stamps : ndarray, shape (N,)
        Seconds from the first frame.
    world_T_base : ndarray, shape (N, 4, 4)
    world_T_cam : ndarray, shape (N, 4, 4)
        OpenCV optical frame of the camera in the world.
    mounting : Mounting
    """

    stamps: FloatArray
    world_T_base: FloatArray
    world_T_cam: FloatArray
    mounting: Mounting

    def __len__(self) -> int:
        return int(self.stamps.shape[0])


#: Time to brake to a stop or to get back to speed, seconds.
RAMP_S = 0.5


def max_frames(scene: Scene, fps: float, speed: float) -> int:
    """Number of frames until the base has driven ``scene.path.travel`` metres."""
    if not scene.path.stops:
        return int(np.floor(scene.path.travel / speed * fps + 1e-9)) + 1
    t, dist = _distance_profile(scene, fps, speed, 20)
    reached = np.nonzero(dist >= scene.path.travel - 1e-9)[0]
    t_end = float(t[reached[0]]) if reached.size else float(t[-1])
    return int(np.floor(t_end * fps + 1e-9)) + 1


def speed_factor(t: FloatArray, stops: tuple[tuple[float, float, float], ...]) -> FloatArray:
    """Fraction (0..1) of the cruise speed at times ``t`` (s): smooth brakes to each stop.

    ``stops`` holds (start s, duration s, turn rad); the base is at rest from start to
    start + duration and brakes / accelerates over :data:`RAMP_S` on either side.
    """
    f = np.ones_like(t)
    for t0, dur, _ in stops:
        before = np.clip((t0 - t) / RAMP_S, 0.0, 1.0)
        after = np.clip((t - (t0 + dur)) / RAMP_S, 0.0, 1.0)
        g = np.maximum(before, after)
        f = np.minimum(f, g * g * (3 - 2 * g))  # smoothstep
    return f


def turn_offset(t: FloatArray, stops: tuple[tuple[float, float, float], ...]) -> FloatArray:
    """Heading offset (rad) of the look-around turns made while standing at each stop."""
    out = np.zeros_like(t)
    for t0, dur, turn in stops:
        inside = (t >= t0) & (t <= t0 + dur)
        out[inside] += turn * np.sin(np.pi * (t[inside] - t0) / dur) ** 2
    return out


def _distance_profile(
    scene: Scene, fps: float, speed: float, sub: int
) -> tuple[FloatArray, FloatArray]:
    p = scene.path
    t_max = p.travel / speed + sum(d for _, d, _ in p.stops) + 2 * RAMP_S * len(p.stops) + 1.0
    t = np.arange(int(np.ceil(t_max * fps * sub)) + 1, dtype=np.float64) / (fps * sub)
    v = speed * speed_factor(t, p.stops)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / (fps * sub))])
    return t, dist


def camera_path(
    scene: Scene,
    *,
    mounting: Mounting,
    fps: float = 15.0,
    speed: float = 0.7,
    n_frames: int | None = None,
) -> CameraPath:
    """Poses of the drive through ``scene``.

    Parameters
    ----------
    scene : Scene
    mounting : Mounting
        The camera on the base (``base_T_cam``).
    fps : float
        Frames per second.
    speed : float
        Forward speed of the base, m/s.
    n_frames : int, optional
        Number of frames. Default and upper bound: as many as fit before the base reaches
        the end of its travel (it never drives closer than the scene's stop gap to the
        first hazard); larger values are clamped.

    Returns
    -------
    CameraPath

    Raises
    ------
    ConfigError
        For a non-positive fps, speed or frame count.
    """
    if not fps > 0:
        raise ConfigError("render", f"fps: expected > 0, got {fps}")
    if not speed > 0:
        raise ConfigError("render", f"speed: expected > 0 m/s, got {speed}")
    n_max = max_frames(scene, fps, speed)
    n = n_max if n_frames is None else min(int(n_frames), n_max)
    if n < 1:
        raise ConfigError("render", f"frames: expected >= 1, got {n_frames}")
    p = scene.path
    stamps = np.arange(n, dtype=np.float64) / fps
    # Integrate the heading on a fine grid (sub-steps per frame), then sample at the stamps.
    sub = 20
    t_fine = np.arange((n - 1) * sub + 1, dtype=np.float64) / (fps * sub)
    omega = 2.0 * np.pi / p.yaw_period
    # Zero-mean heading change: the lateral offset stays within 2 v A / omega of the start.
    yaw_fine = p.heading + p.yaw_amp * np.sin(omega * t_fine + p.yaw_phase)
    dt = 1.0 / (fps * sub)
    v_fine = speed * speed_factor(t_fine, p.stops) if p.stops else np.full_like(t_fine, speed)
    if p.stops:
        yaw_fine = yaw_fine + turn_offset(t_fine, p.stops)
    vx = v_fine * np.cos(yaw_fine)
    vy = v_fine * np.sin(yaw_fine)
    x = p.start_xy[0] + np.concatenate([[0.0], np.cumsum(0.5 * (vx[1:] + vx[:-1]) * dt)])
    y = p.start_xy[1] + np.concatenate([[0.0], np.cumsum(0.5 * (vy[1:] + vy[:-1]) * dt)])
    idx = np.arange(n) * sub
    base_T_cam = mounting.base_T_cam
    world_T_base = np.stack(
        [make_transform(rot_z(float(yaw_fine[i])), [x[i], y[i], 0.0]) for i in idx]
    )
    if p.bob_amp > 0 or p.pitch_wobble > 0:
        # Suspension: the camera bobs and nods on the base in step with the driving speed.
        phase = 2.0 * np.pi * p.bob_freq * stamps
        moving = v_fine[idx] / speed
        bob = p.bob_amp * np.sin(phase) * moving
        nod = p.pitch_wobble * np.sin(0.5 * phase + 1.0) * moving
        base_T_bobbed = np.stack(
            [make_transform(rot_y(float(a)), [0.0, 0.0, float(z)]) for a, z in zip(nod, bob, strict=True)]
        )
        world_T_cam = world_T_base @ base_T_bobbed @ base_T_cam
    else:
        world_T_cam = world_T_base @ base_T_cam
    return CameraPath(
        stamps=stamps, world_T_base=world_T_base, world_T_cam=world_T_cam, mounting=mounting
    )
