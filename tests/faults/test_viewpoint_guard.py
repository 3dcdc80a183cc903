"""Repeated-viewpoint guard: frames from a pose that has not moved since the last frame that added
evidence add none (a standing robot's frames are not independent evidence)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from monohazard.config import parse_config
from monohazard.cues.base import HazardClass
from monohazard.frame import Frame
from monohazard.fusion.pipeline import GATE_REPEATED_VIEWPOINT, HazardPipeline
from monohazard.io.sequence import Sequence
from monohazard.odometry.base import MotionEstimate

D = HazardClass.DROPOFF
CUES = [{"cue": "plane_sweep"}, {"cue": "flow_discontinuity", "weight": {"dropoff": 0.5, "overhang": 1.0}}]


class HeldOdometry:
    """The real chain, with the pose of frame ``hold_from`` repeated (plus ``jitter`` m) on the frames after it."""

    def __init__(self, chain: Any, hold_from: int, jitter: float = 0.0) -> None:
        self.chain, self.hold_from, self.jitter = chain, hold_from, jitter
        self.failures = chain.failures
        self.held: MotionEstimate | None = None

    def reset(self) -> None:
        self.chain.reset()

    def update(self, frame: Frame) -> MotionEstimate | None:
        est = self.chain.update(frame)
        if est is None or frame.index < self.hold_from:
            return est
        if self.held is None:
            self.held = est
            return est
        pose = self.held.odom_T_base.copy()
        pose[0, 3] += self.jitter * (-1) ** frame.index
        return replace(self.held, odom_T_base=pose, prev_index=frame.index - 1)


def _pipeline(seq: Path, grid: dict[str, Any] | None = None) -> HazardPipeline:
    s = Sequence(seq)
    cam, mnt = s.camera(), s.mounting()
    assert cam is not None and mnt is not None
    doc: dict[str, Any] = {"version": 1, "cues": CUES}
    if grid is not None:
        doc["grid"] = grid
    return HazardPipeline(parse_config(doc, "t.yaml"), cam, mnt)


def _run(
    seq: Path, hold_from: int, frames: list[Frame], jitter: float = 0.0, grid: dict[str, Any] | None = None
) -> Any:
    pipe = _pipeline(seq, grid)
    pipe.odometry = HeldOdometry(pipe.odometry, hold_from, jitter)  # type: ignore[assignment]
    results = []
    for f in frames:
        results.append(pipe.process(f))
    return pipe, results


def _frames(seq: Path) -> list[Frame]:
    """The first 6 frames, then frame 5's image again and again (sensor noise sigma 4, seeded) at new stamps."""
    fr = list(Sequence(seq).frames(stop=6))
    rng = np.random.default_rng(14)
    last = fr[-1]
    for k in range(6, 12):
        img = np.clip(last.image + rng.normal(0, 4, last.image.shape), 0, 255).astype(np.uint8)
        gray = np.clip(last.gray + rng.normal(0, 4, last.gray.shape), 0, 255).astype(np.uint8)
        fr.append(replace(last, index=k, stamp=last.stamp + (k - 5) / 15.0, image=img, gray=gray))
    return fr


def test_standing_frames_add_no_evidence(synthetic_sequence: Path) -> None:
    frames = _frames(synthetic_sequence)
    pipe, res = _run(synthetic_sequence, 5, frames)
    stopped, _ = _run(synthetic_sequence, 5, frames[:6])
    assert all(r.cues_gated == {} or GATE_REPEATED_VIEWPOINT not in r.cues_gated.values() for r in res[:6])
    for r in res[6:]:
        assert set(r.cues_gated.values()) == {GATE_REPEATED_VIEWPOINT} and r.cues_run == [] and r.healthy
    np.testing.assert_array_equal(pipe.grid.logodds[D], stopped.grid.logodds[D])
    assert pipe.health_summary()["cue_gated"]["plane_sweep"][GATE_REPEATED_VIEWPOINT] == 6


def test_pose_jitter_below_the_threshold_is_still_the_same_viewpoint(synthetic_sequence: Path) -> None:
    frames = _frames(synthetic_sequence)
    _pipe, res = _run(synthetic_sequence, 5, frames, jitter=0.004)
    assert all(GATE_REPEATED_VIEWPOINT in r.cues_gated.values() for r in res[6:])


def test_guard_off_lets_the_standing_frames_add_evidence(synthetic_sequence: Path) -> None:
    """``min_viewpoint_change: 0`` and ``min_viewpoint_turn_deg: 0`` switch the guard off (the old behaviour)."""
    frames = _frames(synthetic_sequence)
    off = {"min_viewpoint_change": 0.0, "min_viewpoint_turn_deg": 0.0}
    pipe, res = _run(synthetic_sequence, 5, frames, jitter=0.004, grid=off)
    stopped, _ = _run(synthetic_sequence, 5, frames[:6], grid=off)
    assert not any(GATE_REPEATED_VIEWPOINT in r.cues_gated.values() for r in res)
    # the noisy standing frames do change the grid without the guard: the guarded test above can fail
    assert not np.array_equal(pipe.grid.logodds[D], stopped.grid.logodds[D])


def test_a_moving_robot_is_never_gated(synthetic_sequence: Path) -> None:
    fr = list(Sequence(synthetic_sequence).frames(stop=12))
    pipe = _pipeline(synthetic_sequence)
    res = [pipe.process(f) for f in fr]
    assert not any(GATE_REPEATED_VIEWPOINT in r.cues_gated.values() for r in res)


@pytest.mark.parametrize(
    ("grid", "match"),
    [
        ({"min_viewpoint_change": -0.01}, r"t\.yaml: grid\.min_viewpoint_change: Input should be greater than"),
        ({"min_viewpoint_turn_deg": 90}, r"t\.yaml: grid\.min_viewpoint_turn_deg: Input should be less than"),
        ({"free_probability": 0.6}, r"t\.yaml: grid\.free_probability: Input should be less than or equal to 0\.5"),
    ],
)
def test_guard_and_free_threshold_settings_are_checked(grid: dict[str, Any], match: str) -> None:
    from monohazard.errors import ConfigError

    with pytest.raises(ConfigError, match=match):
        parse_config({"version": 1, "grid": grid}, "t.yaml")
