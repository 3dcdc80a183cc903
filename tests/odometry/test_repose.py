"""The history re-posing contract (``MotionEstimate.base_T_reposed``, ``VisualOdometryConfig.anchor_pitch_repose``;
BENCHMARKS.md "Visual odometry round 2, session 7"): a source that re-estimates its absolute pitch re-poses every
earlier pose by one correction, and the stages that hold poses (the chain's history, the sweep's keyframes and
floor plane) apply it, so relative poses across the correction do not jump."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from monohazard.config import parse_config
from monohazard.cues.base import Cue, CueConfig, CueObservation, FrameContext
from monohazard.cues.floor_plane import FloorPlane
from monohazard.cues.keyframes import KeyframeBuffer, KeyframeConfig
from monohazard.cues.registry import CueRegistry
from monohazard.frame import Frame
from monohazard.fusion.pipeline import HazardPipeline
from monohazard.geometry.transforms import invert, make_transform, rot_y, rot_z
from monohazard.io.sequence import Sequence
from monohazard.odometry.base import MotionEstimate, repose
from monohazard.odometry.chain import OdometryChain
from monohazard.odometry.visual import VisualOdometryConfig

FPS = 20.0
BIAS = 0.0137  # rad: the tiles room 1052's absolute pitch error (BENCHMARKS.md "Visual odometry, session 7")
BASE_T_CAM = make_transform(rot_y(0.4), np.array([0.2, 0.0, 0.8]))


def _truth(n: int, seed: int, turn: float = 0.0) -> list[np.ndarray]:
    """odom_T_base (4, 4) of a drive at 0.7 m/s with a random nod (up to ~16 mrad), optionally turning (rad/s)."""
    rng = np.random.default_rng(seed)
    phase, amp = rng.uniform(0, 2 * np.pi), rng.uniform(0.008, 0.016)
    out, x, y, yaw = [], 0.0, 0.0, 0.0
    for k in range(n):
        pitch = amp * np.sin(2 * np.pi * 1.3 * k / FPS + phase)
        out.append(make_transform(rot_z(yaw) @ rot_y(pitch), np.array([x, y, 0.0])))
        x, y, yaw = x + 0.7 / FPS * np.cos(yaw), y + 0.7 / FPS * np.sin(yaw), yaw + turn / FPS
    return out


def _pitch_between(a: np.ndarray, b: np.ndarray) -> float:
    """Relative pitch (rad) of a_T_b = a^-1 b: the rotation about y, atan2(R_02, R_00)."""
    R = (invert(a) @ b)[:3, :3]
    return float(np.arctan2(R[0, 2], R[0, 0]))


def _biased(poses: list[np.ndarray]) -> list[np.ndarray]:
    """What a source with a constant pitch offset -BIAS reports: odom_T_base R_y(-BIAS)."""
    B_inv = make_transform(rot_y(-BIAS), np.zeros(3))
    return [P @ B_inv for P in poses]


def test_repose_helper_conjugates_relative_poses() -> None:
    rng = np.random.default_rng(3)
    a = make_transform(rot_z(rng.uniform(-1, 1)) @ rot_y(0.01), rng.normal(size=3))
    b = make_transform(rot_z(rng.uniform(-1, 1)) @ rot_y(-0.02), rng.normal(size=3))
    C = make_transform(rot_y(BIAS), np.array([0.0, 0.0, 0.004]))
    # (a C)^-1 (b C) = C^-1 (a^-1 b) C
    assert np.allclose(invert(repose(a, C)) @ repose(b, C), invert(C) @ invert(a) @ b @ C, atol=1e-12)
    assert np.array_equal(repose(a, None), a) and repose(a, None) is not a


def test_keyframes_reposed_give_the_true_relative_pitch() -> None:
    """Keyframes taken on biased poses, the current pose corrected: without re-posing the sweep's relative pitch is
    off by the whole correction, with it it is the true one (every seed)."""
    C = make_transform(rot_y(BIAS), np.zeros(3))
    for seed in range(3):
        truth = _truth(30, seed)
        seen = _biased(truth)
        plain = KeyframeBuffer(KeyframeConfig(), BASE_T_CAM)
        fixed = KeyframeBuffer(KeyframeConfig(), BASE_T_CAM)
        for k in range(29):
            for buf in (plain, fixed):
                buf.advance(seen[k], None)
                if buf.due(seen[k]):
                    buf.insert(k, seen[k], lambda: None)
        fixed.repose(C)
        cur = truth[29]  # the source's corrected pose
        for buf in (plain, fixed):
            buf.advance(cur, None)
        refs_plain, refs_fixed = plain.references(cur), fixed.references(cur)
        assert len(refs_fixed) == len(refs_plain) >= 2
        for rp, rf in zip(refs_plain, refs_fixed, strict=True):
            true_rel = _pitch_between(truth[rf.keyframe.index], cur)
            assert abs(_pitch_between(rf.keyframe.odom_T_base, cur) - true_rel) < 1e-9
            assert np.allclose(rf.keyframe.odom_T_base, truth[rf.keyframe.index], atol=1e-12)
            assert abs(_pitch_between(rp.keyframe.odom_T_base, cur) - true_rel) > 0.9 * BIAS
        # the last step is measured from the re-posed last pose: the camera's true travel, not the correction's
        # camera shift (0.8 m above the base x 13.7 mrad)
        step = float(np.linalg.norm(fixed.camera_position(cur) - fixed.camera_position(truth[28])))
        assert abs(fixed.last_step - step) < 1e-9
        assert abs(plain.last_step - step) > 5e-3


def test_floor_plane_reposed_matches_the_true_poses_floor() -> None:
    """The floor plane averaged from biased poses, re-posed, is the plane averaged from the true poses (exact on a
    straight drive, within ~BIAS x the turn inside the average's 1.5 s on a turning one, 0.3 rad/s); not re-posed it
    is tilted by the bias."""
    C = make_transform(rot_y(BIAS), np.zeros(3))
    for seed, turn, tol in ((0, 0.0, 1e-9), (1, 0.0, 1e-9), (2, 0.3, 0.5 * BIAS)):
        truth = _truth(40, seed, turn)
        seen = _biased(truth)
        ref, plain, fixed = FloorPlane(), FloorPlane(), FloorPlane()
        for k in range(39):
            ref.track(truth[k], k / FPS)
            plain.track(seen[k], k / FPS)
            fixed.track(seen[k], k / FPS)
        fixed.repose(C)
        for fp in (ref, plain, fixed):
            fp.track(truth[39], 39 / FPS)
        m_ref, d_ref = ref.in_base(truth[39])
        m_fix, d_fix = fixed.in_base(truth[39])
        m_plain, _ = plain.in_base(truth[39])
        assert float(np.arccos(np.clip(m_fix @ m_ref, -1, 1))) < tol
        assert abs(d_fix - d_ref) < 1e-3
        assert float(np.arccos(np.clip(m_plain @ m_ref, -1, 1))) > 0.9 * BIAS


class _Corrects:
    """A source that reports biased poses, corrects its pitch on frame ``at`` (announcing base_T_reposed), and
    after it measures each frame against the frame three back (an anchor-like reference)."""

    name = "vo"

    def __init__(self, truth: list[np.ndarray], at: int, announce: bool) -> None:
        self.truth, self.at, self.announce = truth, at, announce
        self.seen = _biased(truth)

    def _pose(self, k: int, now: int) -> np.ndarray:
        return self.truth[k] if now >= self.at and (k >= self.at or self.announce) else self.seen[k]

    def update(self, frame: Frame) -> MotionEstimate:
        k = frame.index
        ref = k - 1 if k <= self.at else k - 3
        P = self._pose(k, k)
        return MotionEstimate(
            odom_T_base=P,
            prev_T_curr=invert(self._pose(ref, k)) @ P if k else np.eye(4),
            covariance=np.eye(6) * 1e-6,
            source=self.name,
            prev_index=ref if k else 0,
            base_T_reposed=make_transform(rot_y(BIAS), np.zeros(3)) if self.announce and k == self.at else None,
        )

    def reset(self) -> None:
        pass


def test_chain_reposes_its_history() -> None:
    """With the correction announced the chain's poses follow the source's (true) ones after it, also for estimates
    relative to frames from before the correction; its re-posed history gives the true earlier poses. (The chain's
    odom is its first pose: poses compare as seen[0]^-1 X.)"""
    truth = _truth(20, 5)
    o_T_s = invert(_biased(truth)[0])
    g = np.zeros((4, 4), np.uint8)
    chain = OdometryChain([_Corrects(truth, 10, announce=True)])
    got = []
    for k in range(20):
        est = chain.update(Frame(index=k, stamp=k / FPS, image=np.dstack([g] * 3), gray=g))
        assert est is not None
        got.append(est)
        assert (est.base_T_reposed is not None) == (k == 10)
    for k in range(10, 20):
        assert np.allclose(got[k].odom_T_base, o_T_s @ truth[k], atol=1e-9)
    for k in range(10):
        assert np.allclose(got[k].odom_T_base, o_T_s @ _biased(truth)[k], atol=1e-9)
        assert np.allclose(chain._history[k][0], o_T_s @ truth[k], atol=1e-9)
    # the step across the correction has the true relative pitch
    assert abs(_pitch_between(np.eye(4), got[10].prev_T_curr) - _pitch_between(truth[9], truth[10])) < 1e-9


def test_a_silent_correction_jumps_the_relative_pitch() -> None:
    """The same source correcting without the announcement: the chain's step across the correction carries the
    whole correction as relative pitch (what the sweep read as a jump before the contract)."""
    truth = _truth(20, 5)
    g = np.zeros((4, 4), np.uint8)
    chain = OdometryChain([_Corrects(truth, 10, announce=False)])
    got = [chain.update(Frame(index=k, stamp=k / FPS, image=np.dstack([g] * 3), gray=g)) for k in range(11)]
    est = got[10]
    assert est is not None and est.base_T_reposed is None
    jump = _pitch_between(np.eye(4), est.prev_T_curr) - _pitch_between(truth[9], truth[10])
    assert abs(jump - BIAS) < 1e-9


def test_the_option_is_off_by_default() -> None:
    assert VisualOdometryConfig().anchor_pitch_repose is False


class _RecordReposeConfig(CueConfig):
    pass


class _RecordRepose(Cue[_RecordReposeConfig]):
    """Records, in order, the frames it observes and the corrections it is asked to re-pose by."""

    name = "record_repose_test"

    def __init__(self, config: _RecordReposeConfig, setup: Any) -> None:
        super().__init__(config, setup)
        self.events: list[tuple[str, Any]] = []

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        self.events.append(("observe", ctx.frame.index))
        return None

    def repose(self, base_T_reposed: np.ndarray) -> None:
        self.events.append(("repose", np.asarray(base_T_reposed).copy()))


class _ScriptedRepose:
    """The real chain, with a history correction announced on frame ``at``."""

    name = "scripted"

    def __init__(self, chain: Any, at: int, C: np.ndarray) -> None:
        self.chain, self.at, self.C = chain, at, C
        self.failures = chain.failures

    def reset(self) -> None:
        self.chain.reset()

    def update(self, frame: Frame) -> MotionEstimate | None:
        est = self.chain.update(frame)
        if est is None or frame.index != self.at:
            return est
        return replace(est, base_T_reposed=self.C)


def test_pipeline_passes_the_correction_to_the_cues_before_they_observe(synthetic_sequence: Path) -> None:
    s = Sequence(synthetic_sequence)
    cam, mnt = s.camera(), s.mounting()
    assert cam is not None and mnt is not None
    reg = CueRegistry()
    reg.register(_RecordRepose)
    pipe = HazardPipeline(
        parse_config({"version": 1, "cues": [{"cue": "record_repose_test"}]}, "t.yaml", registry=reg),
        cam,
        mnt,
        registry=reg,
    )
    C = make_transform(rot_y(BIAS), np.zeros(3))
    pipe.odometry = _ScriptedRepose(pipe.odometry, 6, C)  # type: ignore[assignment]
    for f in s.frames(stop=10):
        pipe.process(f)
    cue = pipe.instances[0].cue
    assert isinstance(cue, _RecordRepose)
    kinds = [e[0] for e in cue.events]
    assert kinds.count("repose") == 1
    i = kinds.index("repose")
    assert np.array_equal(cue.events[i][1], C)
    # re-posed once, on frame 6, before frame 6's observation
    assert cue.events[i - 1] == ("observe", 5) and cue.events[i + 1] == ("observe", 6)
