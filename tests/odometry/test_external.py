"""ExternalPoses: SE(3) interpolation to frame stamps, gaps, out-of-order rows, mounting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import invert, make_transform, rot_z
from monohazard.io.trajectory import write_tum_trajectory
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.external import ExternalPoses, ExternalPosesConfig

MOUNT = Mounting(height=0.8, pitch=0.4, x=0.3)


def truth(t: float) -> np.ndarray:
    """world_T_base: straight line with a constant yaw rate (exactly reproduced by lerp + slerp)."""
    return make_transform(rot_z(0.1 * t), [1.0 * t, 0.5 * t, 0.0])


def _frame(k: int, t: float) -> Frame:
    g = np.zeros((4, 4), np.uint8)
    return Frame(index=k, stamp=t, image=np.dstack([g] * 3), gray=g)


def _write(path: Path, stamps: np.ndarray, shuffle: bool = False) -> Path:
    poses = np.array([truth(t) for t in stamps])
    if shuffle:
        order = np.random.default_rng(0).permutation(len(stamps))
        stamps, poses = stamps[order], poses[order]
    write_tum_trajectory(path, stamps, poses)
    return path


def test_interpolates_between_samples(tmp_path: Path) -> None:
    f = _write(tmp_path / "gt.txt", np.arange(0.0, 3.01, 0.1))
    src = ExternalPoses(ExternalPosesConfig(trajectory=f, pose_frame="base"), MOUNT)
    frame_t = np.arange(0.013, 2.9, 1.0 / 30.0)
    for k, t in enumerate(frame_t):
        est = src.update(_frame(k, t))
        expected = invert(truth(frame_t[0])) @ truth(t)
        np.testing.assert_allclose(est.odom_T_base, expected, atol=1e-6)


def test_gap_raises_then_recovers(tmp_path: Path) -> None:
    stamps = np.arange(0.0, 3.01, 0.1)
    stamps = stamps[(stamps < 1.0) | (stamps > 2.0)]
    f = _write(tmp_path / "gt.txt", stamps)
    src = ExternalPoses(ExternalPosesConfig(trajectory=f, pose_frame="base", max_gap=0.5), MOUNT)
    src.update(_frame(0, 0.5))
    with pytest.raises(OdometryError, match=r"no pose within 0\.5 s"):
        src.update(_frame(1, 1.5))
    est = src.update(_frame(2, 2.5))
    np.testing.assert_allclose(est.prev_T_curr, invert(truth(0.5)) @ truth(2.5), atol=1e-6)


def test_out_of_order_rows_are_sorted(tmp_path: Path) -> None:
    stamps = np.arange(0.0, 2.01, 0.1)
    a = ExternalPoses(ExternalPosesConfig(trajectory=_write(tmp_path / "a.txt", stamps), pose_frame="base"), MOUNT)
    b = ExternalPoses(
        ExternalPosesConfig(trajectory=_write(tmp_path / "b.txt", stamps, True), pose_frame="base"), MOUNT
    )
    for k, t in enumerate(np.arange(0.05, 1.9, 0.07)):
        np.testing.assert_allclose(a.update(_frame(k, t)).odom_T_base, b.update(_frame(k, t)).odom_T_base, atol=1e-9)


def test_camera_poses_apply_mounting() -> None:
    src = ExternalPoses(ExternalPosesConfig(pose_frame="camera"), MOUNT)
    out = []
    for k, t in enumerate([0.0, 0.5]):
        g = np.zeros((4, 4), np.uint8)
        world_T_cam = truth(t) @ MOUNT.base_T_cam
        out.append(src.update(Frame(index=k, stamp=t, image=np.dstack([g] * 3), gray=g, world_T_cam=world_T_cam)))
    np.testing.assert_allclose(out[1].prev_T_curr, invert(truth(0.0)) @ truth(0.5), atol=1e-9)
