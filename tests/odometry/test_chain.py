"""The fallback chain: one odom frame across sources, no double-counted motion after a fallback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monohazard.camera import Mounting, PinholeCamera
from monohazard.frame import Frame
from monohazard.io.trajectory import write_tum_trajectory
from monohazard.transforms import invert, make_transform, rot_z
from odometry.chain import OdometryChain, build_odometry
from odometry.config import OdometryConfig
from odometry.external import ExternalPoses, ExternalPosesConfig
from odometry.image_transform import ImageTransform
from odometry.visual import VisualOdometry

MOUNT = Mounting(height=0.8, pitch=0.4)
FPS = 10.0


def truth(t: float) -> np.ndarray:
    return make_transform(rot_z(0.2 * t), [0.8 * t, 0.1 * t * t, 0.0])


def _frames(n: int) -> list[Frame]:
    g = np.zeros((4, 4), np.uint8)
    return [Frame(index=k, stamp=k / FPS, image=np.dstack([g] * 3), gray=g) for k in range(n)]


def _source(tmp_path: Path, name: str, missing: tuple[int, int] | None) -> ExternalPoses:
    k = np.arange(40)
    if missing is not None:
        k = k[(k < missing[0]) | (k > missing[1])]
    stamps = k / FPS
    write_tum_trajectory(tmp_path / name, stamps, np.array([truth(t) for t in stamps]))
    cfg = ExternalPosesConfig(trajectory=tmp_path / name, pose_frame="base", max_gap=0.15)
    return ExternalPoses(cfg, MOUNT)


@pytest.mark.parametrize("keep_warm", [False, True])
def test_fallback_does_not_double_count(tmp_path: Path, keep_warm: bool) -> None:
    """A (gap on frames 10..13) falls back to B; when A returns its motion covers the gap."""
    a = _source(tmp_path, "a.txt", missing=(10, 13))
    b = _source(tmp_path, "b.txt", missing=None)
    chain = OdometryChain([a, b], keep_warm=keep_warm)
    frames = _frames(30)
    results = []
    for f in frames:
        est = chain.update(f)
        results.append(est)
        if est is None:
            continue
        expected = invert(truth(0.0)) @ truth(f.stamp)
        if keep_warm or not 10 <= f.index <= 13:
            # cold B restarts on frame 10 (held pose) and only then follows: inside the gap the
            # pose lags; outside it, and everywhere with keep_warm, it is exact
            np.testing.assert_allclose(chain.odom_T_base, expected, atol=1e-9, err_msg=f"frame {f.index}")
        if f.index == 15:
            assert est.prev_index == 14
    assert chain.failures[a.name] == 4
    if not keep_warm:
        assert results[10] is None  # cold B had no previous frame yet: pose held


def test_chain_relative_motion_is_consistent(tmp_path: Path) -> None:
    chain = OdometryChain([_source(tmp_path, "a.txt", (5, 6)), _source(tmp_path, "b.txt", None)], keep_warm=True)
    prev = None
    for f in _frames(12):
        est = chain.update(f)
        assert est is not None
        if prev is not None:
            np.testing.assert_allclose(prev @ est.prev_T_curr, est.odom_T_base, atol=1e-12)
        prev = est.odom_T_base


def test_build_odometry_from_config() -> None:
    cfg = OdometryConfig.model_validate(
        {"sources": [{"kind": "external"}, {"kind": "vo"}, {"kind": "image_transform", "detector": "klt"}],
         "keep_warm": True})
    chain = build_odometry(cfg, PinholeCamera.from_fov(640, 480, 70.0), MOUNT)
    assert [type(s) for s in chain.sources] == [ExternalPoses, VisualOdometry, ImageTransform]
    assert chain.keep_warm
