"""The fallback chain: one odom frame across sources, no double-counted motion after a fallback."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert, make_transform, rot_z
from monohazard.io.trajectory import write_tum_trajectory
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.chain import OdometryChain, build_odometry
from monohazard.odometry.config import OdometryConfig
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.external import ExternalPoses, ExternalPosesConfig
from monohazard.odometry.image_transform import ImageTransform
from monohazard.odometry.visual import VisualOdometry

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
        {
            "sources": [{"kind": "external"}, {"kind": "vo"}, {"kind": "image_transform", "detector": "klt"}],
            "keep_warm": True,
        }
    )
    chain = build_odometry(cfg, PinholeCamera.from_fov(640, 480, 70.0), MOUNT)
    assert [type(s) for s in chain.sources] == [ExternalPoses, VisualOdometry, ImageTransform]
    assert chain.keep_warm


class _NonMetric:
    """A source that sees only some frames and never has metric motion (an image transform without floor)."""

    name = "nonmetric"

    def __init__(self) -> None:
        self.last: int | None = None

    def update(self, frame: Frame) -> MotionEstimate:
        prev, self.last = self.last, frame.index
        return MotionEstimate(
            odom_T_base=np.eye(4),
            prev_T_curr=np.eye(4),
            covariance=np.eye(6),
            source=self.name,
            metric=False,
            prev_index=frame.index if prev is None else prev,
        )

    def reset(self) -> None:
        self.last = None


class _FailsOn:
    """Wraps a source and raises OdometryError on the given frames."""

    def __init__(self, inner: ExternalPoses, bad: set[int]) -> None:
        self.inner, self.bad, self.name = inner, bad, "a"

    def update(self, frame: Frame) -> MotionEstimate:
        est = self.inner.update(frame)
        if frame.index in self.bad:
            raise OdometryError(self.name, frame.index, "test failure")
        return est

    def reset(self) -> None:
        self.inner.reset()


def test_non_metric_fallback_holds_the_pose_instead_of_rewinding(tmp_path: Path) -> None:
    """The fallback last ran on frame 5; on frame 12 its identity placeholder must not rewind to frame 5's pose."""
    a = _FailsOn(_source(tmp_path, "a.txt", missing=None), bad={5, 12})
    chain = OdometryChain([a, _NonMetric()])
    poses = {}
    for f in _frames(20):
        est = chain.update(f)
        if est is not None:
            poses[f.index] = est.odom_T_base
    # frame 12: held at frame 11's pose (not frame 5's)
    np.testing.assert_allclose(poses[12], poses[11], atol=1e-12)
    # A saw frame 12 (then failed): its next motion is 12 -> 13, placed on the held pose (the hold loses 11 -> 12)
    rel = invert(truth(1.2)) @ truth(1.3)
    np.testing.assert_allclose(poses[13], poses[12] @ rel, atol=1e-9)
