"""GTSAM-smoothed visual odometry: smoother accuracy and bounded size, failure handling, wheel hook."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.transforms import se2, se2_from_se3, se2_params
from monohazard.odometry.base import INFO_ANCHORED
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.visual import PlanarSmoother, VisualOdometry, VisualOdometryConfig
from monohazard.sim.floor_plane import unicycle_trajectory


def _err(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array(se2_params(np.linalg.inv(b) @ a))


def test_smoother_beats_noisy_measurements_and_stays_bounded() -> None:
    rng = np.random.default_rng(7)
    n, fps = 500, 30.0
    stamps, poses = unicycle_trajectory(n, fps, seed=1, speed=1.0, turn=0.5)
    sm = PlanarSmoother(VisualOdometryConfig(lag=1.0))
    sig = np.array([0.003, 0.003, np.radians(0.3)])
    C = np.diag(sig**2)
    raw_err, sm_err, sizes = [], [], []
    for k in range(1, n):
        true = np.linalg.inv(poses[k - 1]) @ poses[k]
        noise = rng.normal(scale=sig)
        if rng.random() < 0.05:  # outlier: a wrong floor fit
            noise = noise + np.array([rng.choice([-1, 1]) * 0.05, 0.03, np.radians(3.0)])
        z = true @ se2(*noise)
        D, cov = sm.add(float(stamps[k]), 1.0 / fps, (z, C))
        raw_err.append(_err(z, true))
        sm_err.append(_err(D, true))
        assert np.linalg.eigvalsh(cov).min() > 0
        if k % 100 == 0:
            sizes.append(sm.graph_size)
    raw = np.sqrt(np.mean(np.array(raw_err) ** 2, axis=0))
    est = np.sqrt(np.mean(np.array(sm_err) ** 2, axis=0))
    assert np.all(est < 0.5 * raw), (est, raw)
    # bounded graph: about lag * fps keys, 3 factors each, the same at frame 100 and 500
    factors, variables = zip(*sizes, strict=True)
    assert max(variables) <= 1.0 * fps + 3
    assert max(factors) <= 3 * (1.0 * fps + 3) + 5
    assert max(factors) - min(factors) <= 5


def test_smoother_rebase_keeps_estimates_continuous() -> None:
    stamps, poses = unicycle_trajectory(60, 30.0, seed=2)
    cfg = VisualOdometryConfig(rebase_every=10)
    sm = PlanarSmoother(cfg)
    C = np.diag([1e-6, 1e-6, 1e-6])
    for k in range(1, 60):
        true = np.linalg.inv(poses[k - 1]) @ poses[k]
        D, _ = sm.add(float(stamps[k]), 1 / 30.0, (true, C))
        assert np.abs(_err(D, true)).max() < 1e-3
    assert sm.graph_size[1] <= 11


def test_vo_on_rendered_floor(rig, floor_sequence) -> None:
    camera, mounting = rig
    frames, poses = floor_sequence
    vo = VisualOdometry(VisualOdometryConfig(), camera, mounting)
    for f in frames:
        est = vo.update(f)
        assert est.covariance.shape == (6, 6)
        assert np.linalg.eigvalsh(est.covariance).min() >= 0
    true = np.linalg.inv(poses[0]) @ poses[-1]
    e = _err(se2_from_se3(est.odom_T_base), true)
    assert np.hypot(e[0], e[1]) < 0.02  # 2 cm after ~2 m
    assert abs(np.degrees(e[2])) < 0.5
    assert est.valid and est.metric and est.prev_index == len(frames) - 2


def _blank(f: Frame) -> Frame:
    g = np.full_like(f.gray, 128)
    return Frame(index=f.index, stamp=f.stamp, image=np.dstack([g] * 3), gray=g)


def test_tracking_failure_predicts_with_inflated_covariance(rig, floor_sequence) -> None:
    camera, mounting = rig
    frames, poses = floor_sequence
    vo = VisualOdometry(VisualOdometryConfig(), camera, mounting)
    out = [vo.update(f if not 30 <= f.index < 33 else _blank(f)) for f in frames[:36]]
    # frame 33 has no frame-to-frame measurement either (its previous image is blank), but the anchor frame from
    # before the blank ones measures it directly
    assert all(e.valid for e in out[:30]) and not any(e.valid for e in out[30:33]) and out[35].valid
    assert out[33].valid and out[33].info["anchor_rescued"] == 1.0 and out[33].info[INFO_ANCHORED] == 1.0
    e33 = _err(se2_from_se3(out[33].odom_T_base), np.linalg.inv(poses[0]) @ poses[33])
    assert np.hypot(e33[0], e33[1]) < 0.003
    no_anchor = VisualOdometry(VisualOdometryConfig.model_validate({"anchor": {"enabled": False}}), camera, mounting)
    plain = [no_anchor.update(f if not 30 <= f.index < 33 else _blank(f)) for f in frames[:36]]
    assert not any(e.valid for e in plain[30:34]) and plain[35].valid
    var = [e.covariance[0, 0] for e in out]
    assert var[30] > 2 * var[29]
    assert var[29] < var[30] < var[31] < var[32] < var[33]
    assert var[35] < var[30]
    # the prediction is the constant-velocity motion: close to the truth for a smooth path
    e = _err(se2_from_se3(out[31].prev_T_curr), np.linalg.inv(poses[30]) @ poses[31])
    assert np.hypot(e[0], e[1]) < 0.005


def test_tracking_failure_can_raise(rig, floor_sequence) -> None:
    camera, mounting = rig
    frames, _ = floor_sequence
    cfg = VisualOdometryConfig.model_validate({"on_failure": "raise", "anchor": {"enabled": False}})
    vo = VisualOdometry(cfg, camera, mounting)
    for f in frames[:5]:
        vo.update(f)
    with pytest.raises(OdometryError, match=r"'vo', frame 5: floor tracking failed"):
        vo.update(_blank(frames[5]))
    with pytest.raises(OdometryError, match=r"'vo', frame 6: floor tracking failed \(0 matches"):
        vo.update(frames[6])  # the previous image (5) was blank: nothing to track yet
    est = vo.update(frames[7])
    assert est.valid and est.prev_index == 6  # relative to the failed frame: nothing counted twice
    # with the anchor (frame 1) frame 6 is measured against it: no failure to raise
    vo = VisualOdometry(VisualOdometryConfig(on_failure="raise"), camera, mounting)
    for f in frames[:5]:
        vo.update(f)
    with pytest.raises(OdometryError, match=r"'vo', frame 5: floor tracking failed"):
        vo.update(_blank(frames[5]))
    est = vo.update(frames[6])
    assert est.valid and est.info["anchor_rescued"] == 1.0


def test_wheel_odometry_factor_carries_blind_frames(rig, floor_sequence) -> None:
    camera, mounting = rig
    frames, poses = floor_sequence
    vo = VisualOdometry(VisualOdometryConfig(wheel_sigma_xy=0.001, wheel_sigma_yaw=0.001), camera, mounting)
    for f, W in zip(frames, poses, strict=True):
        vo.push_wheel_pose(f.stamp, W)
    for f in frames[:20]:
        est = vo.update(_blank(f))
    assert est.info["wheel"] == 1.0 and not est.valid
    e = _err(se2_from_se3(est.odom_T_base), np.linalg.inv(poses[0]) @ poses[19])
    assert np.hypot(e[0], e[1]) < 0.01


def test_long_gap_restarts(rig, floor_sequence) -> None:
    camera, mounting = rig
    frames, _ = floor_sequence
    vo = VisualOdometry(VisualOdometryConfig(max_frame_gap=0.2), camera, mounting)
    vo.update(frames[0])
    vo.update(frames[1])
    est = vo.update(frames[20])
    assert est.prev_index == 20
    np.testing.assert_allclose(est.prev_T_curr, np.eye(4))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_partial_floor_override_keeps_the_wheelchair_floor_settings(seed: int) -> None:
    """A ``floor:`` mapping that names one field changes that field only; the others stay those of
    ``wheelchair_floor()`` (the agreement check, the inlier distance, the floor range), not FloorParams'."""
    from monohazard.odometry.floor_motion import FloorParams, wheelchair_floor

    base = wheelchair_floor()
    assert base != FloorParams()  # the two default sets differ, so the test can tell them apart
    rng = np.random.default_rng(seed)
    fraction = float(rng.uniform(0.2, 0.6))
    cfg = VisualOdometryConfig.model_validate({"floor": {"min_band_fraction": fraction}})
    assert cfg.floor.min_band_fraction == fraction
    assert cfg.floor.model_dump(exclude={"min_band_fraction"}) == base.model_dump(exclude={"min_band_fraction"})
    # a full FloorParams object is taken as given
    given = FloorParams(ransac_threshold=1.5)
    assert VisualOdometryConfig(floor=given).floor == given
    # a bad field is still named
    with pytest.raises(ValueError, match=r"floor\.ransac_threshold"):
        VisualOdometryConfig.model_validate({"floor": {"ransac_threshold": -1.0}})
