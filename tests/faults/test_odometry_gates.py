"""Odometry plausibility gates and visible failures (odometry/chain.py)."""

from __future__ import annotations

import json
import logging
import re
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


def _car(k: int) -> np.ndarray:
    return make_transform(rot_z(0.0), [1.0 * k, 0.0, 0.0])  # 10 m/s at 10 fps


def test_rejections_name_the_setting() -> None:
    chain = OdometryChain([Scripted("slam", {k: _car(k) for k in range(3)})])
    for f in _frames(3):
        chain.update(f)
    assert chain.status.failures == [
        "slam: implausible motion since frame 1: pose jump of 1.00 m in 0.100 s (10.0 m/s; odometry.max_speed is 3 m/s)"
    ]


def test_a_vehicle_faster_than_max_speed_is_a_clear_error() -> None:
    """A car at 10 m/s: every step is over the 3 m/s limit; the 10th in a row stops with the setting named."""
    from monohazard.odometry.chain import SpeedLimitError

    chain = OdometryChain([Scripted("slam", {k: _car(k) for k in range(22)})])
    frames = _frames(22)
    for f in frames[:10]:
        chain.update(f)  # frame 0 starts odom, frames 1-9: 9 rejections
    with pytest.raises(
        SpeedLimitError,
        match=r"odometry\.max_speed: 10 consecutive steps of odometry source 'slam' "
        r"were faster than the limit of 3 m/s \(median 10\.0 m/s\).*raise odometry\.max_speed",
    ):
        chain.update(frames[10])
    # a caller that goes on (the ROS node logs the error) gets it again after 10 more over-limit steps, no
    # sooner (frame 11's step is relative to the interrupted frame 10, which is not in the history: a failure)
    for f in frames[11:21]:
        assert chain.update(f) is None
    with pytest.raises(SpeedLimitError, match=r"10 consecutive steps"):
        chain.update(frames[21])


def test_raised_max_speed_takes_car_speed() -> None:
    chain = OdometryChain([Scripted("slam", {k: _car(k) for k in range(20)})], limits=PlausibilityLimits(max_speed=15))
    results = [chain.update(f) for f in _frames(20)]
    assert all(r is not None for r in results) and chain.rejected_jumps["slam"] == 0
    np.testing.assert_allclose(chain.odom_T_base[0, 3], 19.0)


def test_isolated_jumps_do_not_add_up_to_the_speed_error() -> None:
    """A relocalisation jump every 5th frame (each rejected once) never makes 10 in a row."""
    poses = {k: make_transform(np.eye(3), [0.1 * k + 5.0 * (k // 5), 0, 0]) for k in range(60)}
    chain = OdometryChain([Scripted("slam", poses)])
    for f in _frames(60):
        chain.update(f)
    assert chain.rejected_jumps["slam"] == 11


def test_car_speed_run_stops_with_a_one_line_error(
    fault_scene: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The ledge drive's poses scaled x20 (14 m/s): the CLI names the setting and the config file; maps written."""
    from tests.faults.scene import copy_sequence, rows, run, write_rows

    seq = copy_sequence(fault_scene, tmp_path / "seq")
    gt = rows(seq / "groundtruth.txt")
    write_rows(seq / "groundtruth.txt", [[r[0], *(str(20 * float(v)) for v in r[1:3]), *r[3:]] for r in gt])
    res = run(seq, tmp_path / "out")
    err = capsys.readouterr().err.strip().splitlines()
    assert res.code == 1 and len(err) == 1, err
    assert re.search(
        r"default\.yaml: frame \d+: odometry\.max_speed: 10 consecutive steps of odometry source "
        r"'external' were faster than the limit of 3 m/s",
        err[0],
    ), err[0]
    assert res.run["ended"].startswith("error: ") and (tmp_path / "out" / "final.npz").exists()
