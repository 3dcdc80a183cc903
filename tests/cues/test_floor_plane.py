"""Floor plane from the averaged base attitude: the wobble is removed, a drop stays a drop."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from pydantic import ValidationError

from monohazard.cues.base import CueSetup
from monohazard.cues.floor_plane import FloorPlane, FloorPlaneConfig
from monohazard.cues.multibaseline_sweep import MultiBaselineSweepConfig, MultiBaselineSweepCue, SweepVolume
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert, make_transform


def _rot_y(deg: float) -> NDArray[np.float64]:
    a = np.radians(deg)
    return np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])


def _wobbly_drive(
    fps: float, seconds: float, seed: int
) -> tuple[list[NDArray[np.float64]], list[float], NDArray[np.float64]]:
    """odom_T_base of a base driving over a level world floor, pitching +-1 deg at 1.3 Hz and bobbing 1 cm.

    Odom is the first base pose (as the odometry defines it), so it is tilted itself. Returns
    the poses, stamps and ``world_T_odom``.
    """
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi)
    world = []
    stamps = []
    for i in range(round(seconds * fps)):
        t = i / fps
        pitch = 1.0 * np.sin(2 * np.pi * 1.3 * t + phase)
        bob = 0.01 * np.sin(2 * np.pi * 2.1 * t + 2 * phase)
        world.append(make_transform(_rot_y(pitch), [0.7 * t, 0.0, bob]))
        stamps.append(t)
    world_T_odom = world[0]
    return [invert(world_T_odom) @ P for P in world], stamps, world_T_odom


@pytest.mark.parametrize("fps", [10.0, 30.0])
def test_averaged_attitude_gives_heights_above_the_level_floor(fps: float) -> None:
    poses, stamps, world_T_odom = _wobbly_drive(fps, 6.0, seed=int(fps))
    fp = FloorPlane(FloorPlaneConfig())
    odom_T_world = invert(world_T_odom)
    worst_raw, worst_level = 0.0, 0.0
    for P, t in zip(poses, stamps, strict=True):
        fp.track(P, t)
        if t < 3.0:
            continue
        m, d = fp.in_base(P)
        base_T_odom = invert(P)
        for ahead, z in ((1.5, 0.0), (3.0, 0.0), (3.0, -0.15)):
            X_w = world_T_odom @ P @ np.array([ahead, 0.3, 0.0, 1.0])
            X_w[2] = z  # the world point `ahead` m in front of the base, at height z
            X_b = (base_T_odom @ odom_T_world @ X_w)[:3]
            worst_level = max(worst_level, abs(float(m @ X_b - d) - z))
            worst_raw = max(worst_raw, abs(float(X_b[2]) - z))
    assert worst_raw > 0.04  # base z: a degree of pitch at 3 m and the first pose's tilt
    assert worst_level < 0.02, worst_level


def _slope_error(fp: FloorPlane, P: NDArray[np.float64], world_T_odom: NDArray[np.float64]) -> float:
    """|height error| per metre ahead (m/m) of the plane's floor in the base frame against the world's level floor."""
    m, _d = fp.in_base(P)
    world_T_base = world_T_odom @ P
    m_true = world_T_base[:3, :3].T @ np.array([0.0, 0.0, 1.0])
    return abs(float(m[0] - m_true[0]))


def test_equal_start_takes_the_first_poses_pitch_out_of_the_plane_sooner() -> None:
    """The plain average keeps the first pose's pitch at weight exp(-t / tau); equal_start weighs it as one pose.

    Over 20 wobble phases (the first pose's pitch is +-1 deg), 1-3 s after the start (exp(-t / tau) 0.5-0.14).
    """
    err_plain, err_equal = [], []
    for seed in range(20):
        poses, stamps, world_T_odom = _wobbly_drive(15.0, 3.0, seed=seed)
        plain, equal = FloorPlane(FloorPlaneConfig()), FloorPlane(FloorPlaneConfig(equal_start=True))
        for P, t in zip(poses, stamps, strict=True):
            plain.track(P, t)
            equal.track(P, t)
            if t >= 1.0:
                err_plain.append(_slope_error(plain, P, world_T_odom))
                err_equal.append(_slope_error(equal, P, world_T_odom))
    assert np.mean(err_plain) > 0.0025  # the plain average: 0.3 cm per metre ahead on average, 1 cm at 3 m
    assert np.mean(err_equal) < 0.5 * np.mean(err_plain), (np.mean(err_equal), np.mean(err_plain))
    assert max(err_equal) < 0.6 * max(err_plain), (max(err_equal), max(err_plain))


def test_reset_gap_and_disabled() -> None:
    fp = FloorPlane(FloorPlaneConfig(tau=1.0, max_gap=0.5))
    assert np.array_equal(fp.in_base(np.eye(4))[0], [0.0, 0.0, 1.0])
    tilted = make_transform(_rot_y(2.0), [0.0, 0.0, 0.0])
    fp.track(np.eye(4), 0.0)
    fp.track(tilted, 0.1)
    assert fp.n is not None and 0.0 < abs(fp.n[0]) < np.sin(np.radians(2.0)) / 2
    fp.track(tilted, 5.0)  # a long pause: the average restarts at the current pose
    assert np.allclose(fp.n, tilted[:3, 2])
    fp.reset()
    assert fp.n is None
    off = FloorPlane(FloorPlaneConfig(enabled=False))
    off.track(tilted, 0.0)
    m, d = off.in_base(tilted)
    assert np.array_equal(m, [0.0, 0.0, 1.0]) and d == 0.0


CAMERA = PinholeCamera.from_fov(320, 240, 65.0)
MOUNTING = Mounting(height=1.0, pitch=float(np.radians(20.0)))
SETUP = CueSetup(camera=CAMERA, mounting=MOUNTING, resolution=0.05)


def _volume(cue: MultiBaselineSweepCue, odom_T_base: NDArray[np.float64], drop_x: float) -> SweepVolume:
    """Sweep heights (base z) of the odom floor z = 0 with a 0.3 m drop beyond ``drop_x`` (odom)."""
    o = MOUNTING.base_T_cam[:3, 3]
    D = cue.rays_base[cue.row0 :]
    R, t = odom_T_base[:3, :3], odom_T_base[:3, 3]
    o_od = R @ o + t
    D_od = D @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = -o_od[2] / D_od[..., 2]
        X0 = o_od + s0[..., None] * D_od
        s = np.where(X0[..., 0] > drop_x, (-0.3 - o_od[2]) / D_od[..., 2], s0)
    X_b = o + s[..., None] * D
    ok = (s > 0) & np.isfinite(s) & (np.hypot(X_b[..., 0], X_b[..., 1]) < 4.0)
    h = np.where(ok, X_b[..., 2], np.nan)
    shape = h.shape
    return SweepVolume(
        cue.row0, h, np.where(ok, 0.02, np.nan), np.zeros(shape, np.intp), np.zeros((1, *shape), np.uint16), 1.0, ok
    )


@pytest.mark.parametrize("pitch_deg", [-1.2, 0.8])
def test_level_removes_the_pitch_and_keeps_the_drop(pitch_deg: float) -> None:
    """The base has driven level for 2 s and now pitches: levelled heights are 0 and -0.3."""
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP)
    for i in range(20):
        cue.floor.track(make_transform(np.eye(3), [0.07 * i, 0.0, 0.0]), 0.1 * i)
    pose = make_transform(_rot_y(pitch_deg), [1.4, 0.0, 0.0])
    cue.floor.track(pose, 2.0)
    raw = _volume(cue, pose, drop_x=3.6)
    levelled, _, _ = cue.level(raw, pose)
    upper = np.isfinite(raw.height) & (raw.height > -0.2)
    lower = np.isfinite(raw.height) & (raw.height < -0.2)
    assert upper.sum() > 100 and lower.sum() > 100
    assert np.nanmax(np.abs(raw.height[upper])) > 0.03  # the pitch puts the floor up to 5 cm off in base z
    assert np.nanmax(np.abs(levelled.height[upper])) < 0.01
    assert np.nanmax(np.abs(levelled.height[lower] + 0.3)) < 0.012
    off = MultiBaselineSweepCue(MultiBaselineSweepConfig(floor_plane=FloorPlaneConfig(enabled=False)), SETUP)
    same, _, _ = off.level(raw, pose)
    assert same is raw


def test_config_errors() -> None:
    with pytest.raises(ValidationError, match="tau"):
        FloorPlaneConfig(tau=0.0)
    with pytest.raises(ValidationError, match="max_gap"):
        FloorPlaneConfig(max_gap=-1.0)
