"""odometry_diagnose: the absolute pitch of a base pose (the 'valid pitch bias' column, session 7) and the keyframe
columns' re-posing (session 8)."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.bench import odometry_diagnose
from monohazard.bench.odometry_diagnose import _base_pitch, _keyframe_errors
from monohazard.cues.keyframes import KeyframeConfig
from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import make_transform, rot_y, rot_z


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_base_pitch_recovers_the_nod_whatever_the_heading(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(20):
        p = float(rng.uniform(-0.05, 0.05))
        yaw = float(rng.uniform(-np.pi, np.pi))
        # world_T_base = [R_z(yaw) R_y(p) | t]: the base nodding by p about its own y axis
        T = make_transform(rot_z(yaw) @ rot_y(p), rng.normal(size=3))
        assert _base_pitch(T) == pytest.approx(p, abs=1e-12)


def test_base_pitch_sign_matches_the_vo() -> None:
    # positive pitch tilts the base's x axis down (rot_y(p) e_x has z = -sin p), as pitched_base_T_cam's
    T = make_transform(rot_y(0.01), np.zeros(3))
    assert (T[:3, :3] @ np.array([1.0, 0.0, 0.0]))[2] < 0.0
    assert _base_pitch(T) > 0.0


@pytest.mark.parametrize("seed", [0, 1])
def test_keyframe_errors_apply_the_reposing(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """odometry_diagnose's keyframe columns re-pose the held keyframes by base_T_reposed, as the pipeline does: a
    source whose poses before frame ``at`` carry a pitch offset ``-d`` and announce ``R_y(d)`` at ``at`` shows no
    relative-pitch error; without the announcement the references across ``at`` are off by the offset."""
    # (the faked-height column is a 1201-plane search per reference, irrelevant here)
    monkeypatch.setattr(odometry_diagnose, "_faked_height", lambda *a: 0.0)
    rng = np.random.default_rng(seed)
    fps, n, at = 20.0, 40, int(rng.integers(18, 24))
    d = float(rng.uniform(0.008, 0.016))
    phase = rng.uniform(0, 2 * np.pi)
    truth = []
    for k in range(n):
        # a straight drive at 0.7 m/s with a nod
        p = 0.01 * np.sin(2 * np.pi * 1.3 * k / fps + phase)
        truth.append(make_transform(rot_y(p), np.array([0.7 * k / fps, 0.0, 0.0])))
    B_inv = make_transform(rot_y(-d), np.zeros(3))
    # reported: odom_T_k R_y(-d) before the correction, the truth from it on
    poses = [G @ B_inv if k < at else G for k, G in enumerate(truth)]
    C = make_transform(rot_y(d), np.zeros(3))
    reposed: list[np.ndarray | None] = [C if k == at else None for k in range(n)]
    btc = Mounting(height=0.8).base_T_cam
    covs = [np.diag([1e-8] * 6)] * n
    args = (poses, truth, [True] * n, covs, btc, KeyframeConfig())
    with_repose = _keyframe_errors(*args, None, reposed)["clean"]
    without = _keyframe_errors(*args, None, None)["clean"]
    assert len(with_repose) == len(without) > 10
    assert float(np.max(np.abs(with_repose[:, 1]))) < 1e-9
    # the references taken before the correction, seen from after it, are off by d
    assert float(np.max(np.abs(without[:, 1]))) == pytest.approx(d, rel=1e-6)
