"""Odometry plausibility gates and visible failures (odometry/chain.py)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.transforms import make_transform, rot_z
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.chain import OdometryChain, PlausibilityLimits

FPS = 10.0


class Scripted:
    """A motion source that returns prescribed world poses (and validity) per frame."""

    def __init__(self, name: str, poses: dict[int, np.ndarray], invalid: set[int] = frozenset()) -> None:  # type: ignore[assignment]
        self.name = name
        self.poses = poses
        self.invalid = invalid
        self.reset()

    def reset(self) -> None:
        self._prev: np.ndarray | None = None

    def update(self, frame: Frame) -> MotionEstimate:
        pose = self.poses[frame.index]
        prev_T_curr = np.eye(4) if self._prev is None else np.linalg.inv(self._prev) @ pose
        self._prev = pose
        return MotionEstimate(
            odom_T_base=pose,
            prev_T_curr=prev_T_curr,
            covariance=np.zeros((6, 6)),
            source=self.name,
            valid=frame.index not in self.invalid,
        )


def _frames(n: int) -> list[Frame]:
    g = np.zeros((4, 4), np.uint8)
    return [Frame(index=k, stamp=k / FPS, image=np.dstack([g] * 3), gray=g) for k in range(n)]


def _drive(k: int) -> np.ndarray:
    return make_transform(rot_z(0.0), [0.1 * k, 0.0, 0.0])  # 1 m/s


def test_pose_jump_is_rejected_and_removed_from_the_odom_frame(caplog: pytest.LogCaptureFixture) -> None:
    poses = {k: _drive(k) if k < 10 else make_transform(np.eye(3), [0.1 * k + 5.0, 0, 0]) for k in range(20)}
    chain = OdometryChain([Scripted("slam", poses)])
    with caplog.at_level(logging.WARNING):
        results = [chain.update(f) for f in _frames(20)]
    assert results[10] is None  # the jump frame is not vouched for
    assert chain.rejected_jumps["slam"] == 1 and chain.failures["slam"] == 1
    assert (
        "frame 10: odometry source 'slam' failed (1 failures so far): implausible motion since frame 9: pose jump"
        in caplog.text
    )
    # the jump is not integrated: the odom pose follows the real 1 m/s drive
    np.testing.assert_allclose(chain.odom_T_base[0, 3], 1.9, atol=1e-9)


def test_rotation_jump_and_non_finite_motion_are_rejected() -> None:
    poses = {k: _drive(k) for k in range(6)}
    poses[3] = make_transform(rot_z(np.pi / 2), [0.3, 0, 0])
    chain = OdometryChain([Scripted("slam", poses)])
    for f in _frames(3):
        chain.update(f)
    assert chain.update(_frames(4)[3]) is None
    assert "rotation jump of 90.0 deg" in chain.status.failures[0]
    assert PlausibilityLimits().violation(np.full((4, 4), np.nan), 0.1) == "non-finite motion"


def test_invalid_estimates_count_as_failures_and_fall_back(caplog: pytest.LogCaptureFixture) -> None:
    poses = {k: _drive(k) for k in range(10)}
    vo = Scripted("vo", poses, invalid={3, 4, 5})
    slam = Scripted("slam", poses)
    chain = OdometryChain([vo, slam], keep_warm=True)
    with caplog.at_level(logging.WARNING):
        out = [chain.update(f) for f in _frames(10)]
    assert chain.failures["vo"] == 3
    assert [o.source for o in out if o is not None][3:6] == ["slam"] * 3  # the valid fallback is used
    assert "frame 3: odometry source 'vo' failed (1 failures so far): estimate marked invalid" in caplog.text
    np.testing.assert_allclose(chain.odom_T_base, _drive(9), atol=1e-9)


def test_invalid_estimate_without_fallback_is_used_but_flagged() -> None:
    poses = {k: _drive(k) for k in range(6)}
    chain = OdometryChain([Scripted("vo", poses, invalid={2})])
    out = [chain.update(f) for f in _frames(6)]
    assert out[2] is not None and not out[2].valid
    assert chain.failures["vo"] == 1


def test_failure_logging_is_rate_limited(caplog: pytest.LogCaptureFixture) -> None:
    poses = {k: _drive(k) for k in range(250)}
    chain = OdometryChain([Scripted("vo", poses, invalid=set(range(1, 250)))])
    with caplog.at_level(logging.WARNING):
        for f in _frames(250):
            chain.update(f)
    assert chain.failures["vo"] == 249
    assert len(caplog.records) == 1 + 2  # the first, then the 100th and 200th in a row
    assert "still failing (200 frames in a row)" in caplog.records[-1].getMessage()


def test_vo_failures_are_visible_in_run_json(fault_scene: Path, tmp_path: Path) -> None:
    """Every 3rd frame with visual odometry: every VO failure is counted and named per frame."""
    from monohazard.cli import main
    from tests.faults.scene import copy_sequence, rows, write_rows

    seq = copy_sequence(fault_scene, tmp_path / "seq")
    write_rows(seq / "rgb.txt", rows(seq / "rgb.txt")[::3])
    cfg = Path(__file__).resolve().parents[2] / "configs" / "bench" / "fused_vo.yaml"
    assert main(["run", str(seq), "--out", str(tmp_path / "o"), "--config", str(cfg), "--quiet"]) == 0
    run = json.loads((tmp_path / "o" / "run.json").read_text())
    per_frame = [json.loads(ln) for ln in (tmp_path / "o" / "frames.jsonl").read_text().splitlines()]
    not_valid = [r["frame"] for r in per_frame if "skipped" not in r and not r["odometry_valid"]]
    assert run["frames_without_valid_odometry"] == len(not_valid)
    assert sum(run["odometry_failures"].values()) >= len(not_valid) - 1  # frame 0 has no motion by design
    assert all(r["odometry"] == "vo" for r in per_frame if "skipped" not in r)
    if not_valid:
        assert f"{len(not_valid)} frame(s) without valid odometry" in run["faults"]
