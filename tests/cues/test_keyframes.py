"""Keyframes by baseline: the references do not depend on the frame rate."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.cues.keyframes import KeyframeBuffer, KeyframeConfig
from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import make_transform, rot_z

BTC = Mounting(height=1.0).base_T_cam


def _drive(fps: float, speed: float = 0.7, until: float = 1.6, cov: float = 1e-8) -> KeyframeBuffer[int]:
    buf: KeyframeBuffer[int] = KeyframeBuffer(KeyframeConfig(), BTC)
    n = round(until * fps / speed)
    for i in range(n + 1):
        pose = make_transform(np.eye(3), [speed * i / fps, 0.0, 0.0])
        buf.advance(pose, np.eye(6) * cov)
        if buf.due(pose):
            buf.insert(i, pose, lambda i=i: i)  # type: ignore[misc]
    return buf


@pytest.mark.parametrize("fps", [10.0, 15.0, 30.0])
def test_references_follow_the_path_not_the_frame_rate(fps: float) -> None:
    buf = _drive(fps)
    pose = make_transform(np.eye(3), [1.6 + 0.01, 0.0, 0.0])
    refs = buf.references(pose)
    cfg = buf.config
    assert len(refs) == len(cfg.targets)
    step = 0.7 / fps
    # each reference lies within one keyframe spacing (plus one frame of travel) of its target
    for r, target in zip(refs, cfg.targets, strict=True):
        assert abs(r.baseline - target) <= 0.5 * (cfg.spacing + step) + 1e-9
    # keyframes are spaced by travel: at 30 fps every ~3rd frame, at 10 fps every frame
    idx = [kf.index for kf in buf.frames]
    gaps = np.diff(idx) * step
    assert np.all(np.abs(gaps - cfg.spacing) <= 0.5 * step + 1e-9)


def test_baselines_agree_across_frame_rates() -> None:
    pose = make_transform(np.eye(3), [1.61, 0.0, 0.0])
    b = {fps: [r.baseline for r in _drive(fps).references(pose)] for fps in (10.0, 15.0, 30.0)}
    for fps in (15.0, 30.0):
        assert np.allclose(b[fps], b[10.0], atol=0.08)


def test_uncertain_relative_pose_is_not_used() -> None:
    # 3 cm std per frame accumulates far beyond 10 % of any baseline
    buf = _drive(15.0, cov=(0.03**2) / 3)
    assert buf.references(make_transform(np.eye(3), [1.61, 0.0, 0.0])) == []


def test_pure_rotation_gives_no_reference_and_no_keyframe() -> None:
    buf: KeyframeBuffer[int] = KeyframeBuffer(KeyframeConfig(), BTC)
    p0 = make_transform(np.eye(3), [0.0, 0.0, 0.0])
    buf.advance(p0, None)
    buf.insert(0, p0, lambda: 0)
    for k in range(1, 10):
        # rotation about the base z axis moves the camera centre only by the mounting offset (0 here)
        pose = make_transform(rot_z(0.05 * k), [0.0, 0.0, 0.0])
        buf.advance(pose, None)
        assert not buf.due(pose)
        assert buf.references(pose) == []


def test_old_keyframes_are_forgotten_and_reset_clears() -> None:
    buf = _drive(15.0, until=4.0)
    assert buf.path - buf.frames[0].path <= buf.config.forget_path + 1e-9
    buf.reset()
    assert len(buf.frames) == 0 and buf.path == 0.0


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"targets": (0.3, 0.2)}, "strictly increasing"),
        ({"min_baseline": 0.5, "max_baseline": 0.4, "targets": (0.45,)}, "max_baseline must exceed"),
        ({"targets": (0.05, 0.3)}, r"within \[min_baseline, max_baseline\]"),
    ],
)
def test_config_errors(params: dict[str, object], match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        KeyframeConfig(**params)  # type: ignore[arg-type]


def test_keyframes_before_an_uncertain_pitch_are_not_used() -> None:
    # a refused visual-odometry frame reports its pitch as a prediction (sigma ~0.026 rad): the keyframes before it
    # are not used, the ones after it are; ground-truth-like pitch noise (0.5 mrad per frame) keeps every reference
    buf: KeyframeBuffer[int] = KeyframeBuffer(KeyframeConfig(), BTC)
    step_cov = np.diag([4e-6, 4e-6, 4e-6, 2.5e-7, 2.5e-7, 2.5e-7])
    n = round(1.6 * 15 / 0.7)
    for i in range(n + 1):
        pose = make_transform(np.eye(3), [0.7 * i / 15, 0.0, 0.0])
        cov = step_cov.copy()
        if i == n - 6:  # ~0.28 m before the end: one frame whose pitch is unknown
            cov[4, 4] = 0.026**2
        buf.advance(pose, cov)
        if buf.due(pose):
            buf.insert(i, pose, lambda i=i: i)  # type: ignore[misc]
    refs = buf.references(make_transform(np.eye(3), [1.61, 0.0, 0.0]))
    assert refs, "keyframes after the uncertain frame are used"
    assert all(r.keyframe.index >= n - 6 for r in refs)
    assert all(r.keyframe.var_pitch_acc > 0 for r in refs)
    clean = _drive(15.0, cov=4e-6)
    assert len(clean.references(make_transform(np.eye(3), [1.61, 0.0, 0.0]))) == 3


def test_keyframes_from_before_a_gap_in_the_frames_still_serve() -> None:
    """A 1.2 s gap at 0.7 m/s (0.84 m without frames): the first frame after it has the keyframes before it.

    With the former ``max_baseline`` 0.65 m every kept keyframe lay beyond it: the sweep skipped the
    first two keyframes after the gap (gapped_stamps fault test, docs/SAFETY.md).
    """
    buf = _drive(15.0, until=1.0)
    after = make_transform(np.eye(3), [1.0 + 0.84, 0.0, 0.0])
    buf.advance(after, np.eye(6) * 1e-8)
    assert buf.due(after)
    refs = buf.references(after)
    cfg = buf.config
    assert len(refs) == len(cfg.targets)
    assert all(0.84 - 1e-9 <= r.baseline <= cfg.max_baseline for r in refs)
    old = KeyframeBuffer(KeyframeConfig(max_baseline=0.65), BTC)
    old.frames.extend(buf.frames)
    old.path, old.var_acc = buf.path, buf.var_acc
    assert old.references(after) == []
