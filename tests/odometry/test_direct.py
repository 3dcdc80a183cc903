"""Direct photometric floor alignment (monohazard.odometry.direct, session 5)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera, ground_points
from monohazard.geometry.transforms import se2, se2_params
from monohazard.odometry.direct import (
    DirectFit,
    DirectParams,
    PitchCalibration,
    align_floor,
    floor_warp,
    forward_backward,
    image_pyramid,
)
from monohazard.odometry.floor_motion import floor_band, pitched_base_T_cam, wheelchair_floor
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from monohazard.sim.floor_plane import FloorScene, unicycle_trajectory


def _pitched(mounting: Mounting, pitch: float) -> Mounting:
    return Mounting.from_base_T_cam(pitched_base_T_cam(mounting.base_T_cam, pitch))


@pytest.mark.parametrize("seed", range(6))
def test_floor_warp_maps_floor_points_between_pitched_cameras(rig, seed: int) -> None:
    rng = np.random.default_rng(seed)
    camera, mounting = rig
    T = se2(rng.uniform(-0.1, 0.2), rng.uniform(-0.05, 0.05), rng.uniform(-0.1, 0.1))  # ref_T_curr
    p_ref, p_cur = rng.uniform(-0.02, 0.02, 2)
    uv_c = np.column_stack([rng.uniform(0, camera.width, 200), rng.uniform(300, camera.height, 200)])
    a, ok = ground_points(camera, pitched_base_T_cam(mounting.base_T_cam, p_cur), uv_c)
    assert ok.all()
    # b = ref_T_curr a (reference base) ; uv_ref = K cam_T_base(p_ref) b
    b = a[:, :2] @ T[:2, :2].T + T[:2, 2]
    X = (
        np.column_stack([b, np.zeros(len(b)), np.ones(len(b))])
        @ np.linalg.inv(pitched_base_T_cam(mounting.base_T_cam, p_ref)).T
    )
    uv_r = (X[:, :3] @ camera.K.T)[:, :2] / X[:, 2:3]
    H = floor_warp(camera, mounting.base_T_cam, float(p_ref), float(p_cur), T)
    q = np.column_stack([uv_r, np.ones(len(uv_r))]) @ H.T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:3], uv_c, atol=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_align_floor_recovers_motion_and_pitch(rig, floor_scene: FloorScene, seed: int) -> None:
    camera, mounting = rig
    ref_pyr, cur_pyr, mask, T, p_ref, p_cur = _rendered_pair(rig, floor_scene, seed, noise_seed=100 + seed)
    # started 1 cm, 0.5 deg and 3 mrad of pitch off
    start = T @ se2(-0.01, 0.0, np.radians(0.5))
    params = DirectParams()
    fit = align_floor(ref_pyr, cur_pyr, mask, camera, mounting.base_T_cam, p_ref, start, p_cur + 0.003, params)
    assert fit.ok, fit.reason
    err = np.subtract(se2_params(fit.ref_T_curr), se2_params(T))
    assert np.hypot(err[0], err[1]) < 1e-3 and abs(np.degrees(err[2])) < 0.05
    assert abs(fit.pitch - p_cur) < 3e-4
    sig = np.sqrt(np.diag(fit.covariance))
    # the covariance is honest: the error within 3 sigma, the sigma not absurdly large
    assert abs(err[0]) < 3 * sig[0] + 1e-4 and sig[0] < params.max_sigma_xy


def test_align_floor_refuses_a_textureless_floor(rig) -> None:
    camera, mounting = rig
    rng = np.random.default_rng(0)
    flat = [np.clip(128 + rng.normal(0, 2.0, (camera.height, camera.width)), 0, 255).astype(np.uint8) for _ in "ab"]
    band = floor_band(camera, mounting.base_T_cam, wheelchair_floor())
    fit = align_floor(
        image_pyramid(flat[0], 3),
        image_pyramid(flat[1], 3),
        band.mask,
        camera,
        mounting.base_T_cam,
        0.0,
        se2(0.03, 0.0, 0.0),
        0.0,
        DirectParams(),
    )
    assert not fit.ok
    assert fit.reason


def test_align_floor_needs_an_undistorted_camera(rig) -> None:
    camera, mounting = rig
    distorted = PinholeCamera(
        camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy, (-0.1, 0.01, 0.0, 0.0, 0.0)
    )
    img = np.full((camera.height, camera.width), 128, np.uint8)
    pyr = image_pyramid(img, 3)
    band = floor_band(camera, mounting.base_T_cam, wheelchair_floor())
    with pytest.raises(ValueError, match="distortion"):
        align_floor(pyr, pyr, band.mask, distorted, mounting.base_T_cam, 0.0, np.eye(3), 0.0, DirectParams())


def _vo_run(rig, floor_scene: FloorScene, direct: DirectParams) -> tuple[list[bool], float]:
    """Valid flags and the final position error (m) of the VO on 40 noisy frames whose feature fit always fails."""
    camera, mounting = rig
    stamps, poses = unicycle_trajectory(40, 15.0, seed=7, speed=0.7, turn=0.3)
    rng = np.random.default_rng(1)
    floor = wheelchair_floor().model_copy(update={"min_inliers": 10_000})  # no feature fit ever succeeds
    vo = VisualOdometry(VisualOdometryConfig(floor=floor, direct=direct, noise_thresholds=()), camera, mounting)
    valid: list[bool] = []
    est = None
    for k, (t, W) in enumerate(zip(stamps, poses, strict=True)):
        g = floor_scene.render(camera, mounting, W, noise_sigma=4.0, rng=rng)
        est = vo.update(Frame(index=k, stamp=float(t), image=np.dstack([g] * 3), gray=g))
        valid.append(bool(est.valid))
        assert est.valid or est.reason
    assert est is not None
    true = np.linalg.inv(poses[0]) @ poses[-1]
    return valid, float(np.hypot(est.odom_T_base[0, 3] - true[0, 2], est.odom_T_base[1, 3] - true[1, 2]))


def test_vo_measures_by_direct_alignment_where_features_fail(rig, floor_scene: FloorScene) -> None:
    off, _ = _vo_run(rig, floor_scene, DirectParams(enabled=False))
    assert not any(off[1:])  # without it every frame is refused (and says why)
    on, err = _vo_run(rig, floor_scene, DirectParams(enabled=True, bootstrap=True))
    assert sum(on) >= 0.9 * (len(on) - 1)
    assert err < 0.02  # over 1.8 m


def _rendered_pair(rig, floor_scene: FloorScene, seed: int, noise_seed: int | None = None):  # type: ignore[no-untyped-def]
    """Two noisy renders of the floor 2-6 cm apart with a pitch step; (ref pyramid, current pyramid, band mask,
    true ref_T_curr, reference pitch, current pitch). Image noise from ``noise_seed`` (default 200 + seed)."""
    rng = np.random.default_rng(seed)
    camera, mounting = rig
    T = se2(rng.uniform(0.02, 0.06), rng.uniform(-0.003, 0.003), np.radians(rng.uniform(-1.0, 1.0)))
    p_ref = float(rng.uniform(-0.008, 0.008))
    p_cur = p_ref + float(rng.choice([-1, 1]) * rng.uniform(0.001, 0.003))
    W = se2(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi))
    noise = np.random.default_rng(200 + seed if noise_seed is None else noise_seed)
    ref = floor_scene.render(camera, _pitched(mounting, p_ref), W, noise_sigma=3.0, rng=noise)
    cur = floor_scene.render(camera, _pitched(mounting, p_cur), W @ T, noise_sigma=3.0, rng=noise)
    band = floor_band(camera, mounting.base_T_cam, wheelchair_floor())
    return image_pyramid(ref, 3), image_pyramid(cur, 3), band.mask, T, p_ref, p_cur


@pytest.mark.parametrize("seed", range(2))
def test_forward_backward_keeps_a_right_fit_and_refuses_a_wrong_one(rig, floor_scene: FloorScene, seed: int) -> None:
    camera, mounting = rig
    ref, cur, mask, T, p_ref, p_cur = _rendered_pair(rig, floor_scene, seed)
    params = DirectParams()
    start = T @ se2(-0.01, 0.0, np.radians(0.5))
    fwd = align_floor(ref, cur, mask, camera, mounting.base_T_cam, p_ref, start, p_cur + 0.003, params)
    assert fwd.ok, fwd.reason
    checked, miss = forward_backward(fwd, ref, cur, mask, camera, mounting.base_T_cam, p_ref, start, params)
    assert checked.ok, checked.reason
    assert miss is not None and abs(miss) < params.fb_max_pitch
    # the round trip's miss only adds variance
    assert np.all(np.diag(checked.covariance) >= np.diag(fwd.covariance))
    np.testing.assert_allclose(checked.ref_T_curr, fwd.ref_T_curr)
    # a "fit" 1.5 cm short of the truth (what a wrong basin gives): the backward alignment, started at the same
    # prediction, finds the true motion and the round trip misses by ~1.5 cm
    wrong = replace(fwd, ref_T_curr=T @ se2(-0.015, 0.0, 0.0))
    refused, _ = forward_backward(wrong, ref, cur, mask, camera, mounting.base_T_cam, p_ref, start, params)
    assert not refused.ok
    assert "backward check" in refused.reason


def test_pitch_calibration_scales_the_backward_misses_and_refuses_above_the_limit() -> None:
    rng = np.random.default_rng(3)
    params = DirectParams(fb_pitch_gain=10.0, fb_memory=5.0, max_sigma_pitch=0.002)
    fit = DirectFit(se2(0.03, 0.0, 0.0), 0.0, np.diag([1e-6, 1e-6, 1e-6, 1e-8]), 1000, 0.9, 3.0, 5.0, True, "")
    small = PitchCalibration(params)
    for m in rng.normal(0.0, 1e-4, 30):  # 0.1 mrad misses -> ~1 mrad calibrated sigma
        out = small.check(fit, float(m))
    assert out.ok, out.reason
    assert 0.5e-3 < small.sigma() < 2e-3
    assert out.covariance[3, 3] == pytest.approx(small.sigma() ** 2)
    assert out.covariance[0, 0] == fit.covariance[0, 0]
    large = PitchCalibration(params)
    for m in rng.normal(0.0, 5e-4, 30):  # 0.5 mrad misses -> ~5 mrad: no measurement
        out = large.check(fit, float(m))
    assert not out.ok
    assert "calibrated pitch sigma" in out.reason
    # a failed backward fit (no miss) changes nothing in the running mean
    before = large.mean_square
    large.check(fit, None)
    assert large.mean_square == before


def test_vo_refuses_direct_fits_whose_calibrated_pitch_is_too_uncertain(rig, floor_scene: FloorScene) -> None:
    # a gain so large that any backward pitch miss exceeds max_sigma_pitch: the direct fit measures nothing
    on, _ = _vo_run(
        rig, floor_scene, DirectParams(enabled=True, bootstrap=True, forward_backward=True, fb_pitch_gain=1e6)
    )
    assert not any(on[1:])
