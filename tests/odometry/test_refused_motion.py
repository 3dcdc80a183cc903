"""How a refused motion reaches the cues: the covariance of refused frames is passed on to the next vouched frame."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from monohazard.config import parse_config
from monohazard.cues.base import Cue, CueConfig, CueObservation, FrameContext
from monohazard.cues.registry import CueRegistry
from monohazard.frame import Frame
from monohazard.fusion.pipeline import HazardPipeline
from monohazard.io.sequence import Sequence
from monohazard.odometry.base import INFO_ANCHORED, MotionEstimate


class _RecordConfig(CueConfig):
    pass


class _RecordCue(Cue[_RecordConfig]):
    """Records the motion covariance each frame's context carries; writes nothing."""

    name = "record_motion_test"
    needs_motion = True

    def __init__(self, config: _RecordConfig, setup: Any) -> None:
        super().__init__(config, setup)
        self.cov: dict[int, np.ndarray] = {}

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        if ctx.motion is not None:
            self.cov[ctx.frame.index] = np.asarray(ctx.motion.covariance)
        return None


class _Scripted:
    """The real chain with some frames marked invalid (each with pitch variance 0.03^2) and some anchored."""

    name = "scripted"

    def __init__(self, chain: Any, invalid: set[int], anchored: set[int]) -> None:
        self.chain, self.invalid, self.anchored = chain, invalid, anchored
        self.failures = chain.failures

    def reset(self) -> None:
        self.chain.reset()

    def update(self, frame: Frame) -> MotionEstimate | None:
        est = self.chain.update(frame)
        if est is None:
            return None
        cov = np.diag([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6])
        if frame.index in self.invalid:
            cov[4, 4] = 0.03**2
            return replace(est, valid=False, covariance=cov, reason="scripted")
        info = {INFO_ANCHORED: 1.0} if frame.index in self.anchored else {}
        return replace(est, covariance=cov, info=info)


def _run(seq: Path, invalid: set[int], anchored: set[int]) -> dict[int, np.ndarray]:
    s = Sequence(seq)
    cam, mnt = s.camera(), s.mounting()
    assert cam is not None and mnt is not None
    reg = CueRegistry()
    reg.register(_RecordCue)
    pipe = HazardPipeline(
        parse_config({"version": 1, "cues": [{"cue": "record_motion_test"}]}, "t.yaml", registry=reg),
        cam,
        mnt,
        registry=reg,
    )
    pipe.odometry = _Scripted(pipe.odometry, invalid, anchored)  # type: ignore[assignment]
    for f in s.frames(stop=12):
        pipe.process(f)
    cue = pipe.instances[0].cue
    assert isinstance(cue, _RecordCue)
    return cue.cov


def test_refused_frames_covariance_reaches_the_next_vouched_frame(synthetic_sequence: Path) -> None:
    cov = _run(synthetic_sequence, invalid={4, 5}, anchored=set())
    assert np.isclose(cov[3][4, 4], 1e-6) and np.isclose(cov[4][4, 4], 0.03**2)  # refused frames as reported
    # frame 6 (first vouched after 4, 5): its own variance plus both refused ones
    assert np.isclose(cov[6][4, 4], 1e-6 + 2 * 0.03**2)
    assert np.isclose(cov[6][0, 0], 3e-6)
    assert np.isclose(cov[7][4, 4], 1e-6)  # passed on once


def test_an_anchored_pose_is_not_charged_with_the_refused_frames(synthetic_sequence: Path) -> None:
    cov = _run(synthetic_sequence, invalid={4, 5}, anchored={6})
    assert np.isclose(cov[6][4, 4], 1e-6)
