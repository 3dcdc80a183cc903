"""Metric planar motion from floor matches (synthetic projections and rendered floors)."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.geometry.camera import Mounting, PinholeCamera, project_base_points
from monohazard.geometry.transforms import apply, invert, se2, se2_params, se3_from_se2
from monohazard.odometry.image_transform import (
    FloorParams,
    ImageTransform,
    ImageTransformConfig,
    kabsch_2d,
    planar_covariance_ros,
    planar_motion_from_floor,
)


def _floor_matches(
    camera: PinholeCamera, mounting: Mounting, prev_T_curr: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of floor points seen from the previous and the current base pose."""
    pts_prev = np.column_stack([rng.uniform(0.7, 5.0, n), rng.uniform(-2.0, 2.0, n), np.zeros(n)])
    pts_curr = apply(invert(se3_from_se2(prev_T_curr)), pts_prev)
    base_T_cam = mounting.base_T_cam
    uv_prev, f0 = project_base_points(camera, base_T_cam, pts_prev)
    uv_curr, f1 = project_base_points(camera, base_T_cam, pts_curr)
    keep = f0 & f1 & camera.in_image(uv_prev, 2) & camera.in_image(uv_curr, 2)
    return uv_prev[keep], uv_curr[keep]


def test_kabsch_exact() -> None:
    rng = np.random.default_rng(1)
    T = se2(0.3, -0.1, 0.2)
    src = rng.normal(size=(10, 2))
    dst = src @ T[:2, :2].T + T[:2, 2]
    np.testing.assert_allclose(kabsch_2d(src, dst), T, atol=1e-12)


@pytest.mark.parametrize("motion", [(0.05, 0.0, 0.0), (0.04, 0.001, 0.03), (0.0, 0.0, -0.05), (-0.03, 0.0, 0.01)])
def test_recovers_known_motion_noise_free(rig, motion) -> None:
    camera, mounting = rig
    rng = np.random.default_rng(2)
    T = se2(*motion)
    uv0, uv1 = _floor_matches(camera, mounting, T, 200, rng)
    m = planar_motion_from_floor(camera, mounting.base_T_cam, uv0, uv1, FloorParams(), rng)
    assert m is not None
    np.testing.assert_allclose(se2_params(m.prev_T_curr), motion, atol=1e-6)


def test_recovers_motion_with_noise_and_outliers(rig) -> None:
    camera, mounting = rig
    rng = np.random.default_rng(3)
    motion = (0.045, 0.002, 0.02)
    uv0, uv1 = _floor_matches(camera, mounting, se2(*motion), 300, rng)
    uv1 = uv1 + rng.normal(scale=0.3, size=uv1.shape)
    bad = rng.random(len(uv1)) < 0.25
    uv1[bad] += rng.uniform(-30, 30, size=(bad.sum(), 2))
    m = planar_motion_from_floor(camera, mounting.base_T_cam, uv0, uv1, FloorParams(), rng)
    assert m is not None
    x, y, th = se2_params(m.prev_T_curr)
    assert abs(x - motion[0]) < 3e-3 and abs(y - motion[1]) < 3e-3
    assert abs(np.degrees(th - motion[2])) < 0.1
    assert m.inliers[bad].mean() < 0.05
    # the claimed uncertainty covers the error: within 4 sigma
    err = np.array([x, y, th]) - np.array(motion)
    assert np.all(np.abs(err) < 4 * np.sqrt(np.diag(m.covariance)) + 1e-4)
    C = planar_covariance_ros(m.covariance)
    assert C.shape == (6, 6)
    np.testing.assert_allclose(C, C.T)
    assert np.linalg.eigvalsh(C).min() > 0


def test_too_few_floor_matches_is_none(rig) -> None:
    camera, mounting = rig
    rng = np.random.default_rng(4)
    uv0, uv1 = _floor_matches(camera, mounting, se2(0.03, 0, 0), 5, rng)
    assert planar_motion_from_floor(camera, mounting.base_T_cam, uv0, uv1, FloorParams(), rng) is None


@pytest.mark.parametrize("detector", ["sift", "orb", "klt"])
def test_image_transform_metric_on_rendered_floor(rig, floor_sequence, detector) -> None:
    camera, mounting = rig
    frames, poses = floor_sequence
    src = ImageTransform(ImageTransformConfig(detector=detector), camera, mounting)
    errs = []
    for k, f in enumerate(frames[:20]):
        est = src.update(f)
        if k == 0:
            continue
        assert est.metric and est.image_T_previmage is not None
        true = np.array(se2_params(np.linalg.inv(poses[k - 1]) @ poses[k]))
        got = np.array(
            se2_params(
                np.array(
                    [
                        [est.prev_T_curr[0, 0], est.prev_T_curr[0, 1], est.prev_T_curr[0, 3]],
                        [est.prev_T_curr[1, 0], est.prev_T_curr[1, 1], est.prev_T_curr[1, 3]],
                        [0, 0, 1],
                    ]
                )
            )
        )
        errs.append(got - true)
    e = np.abs(np.array(errs))
    assert e[:, :2].max() < 5e-3  # a few mm per frame
    assert np.degrees(e[:, 2]).max() < 0.1


def test_covariance_lifted_to_ros_ordering() -> None:
    C3 = np.array([[4.0, 0.5, 0.1], [0.5, 2.0, 0.2], [0.1, 0.2, 3.0]]) * 1e-6
    C = planar_covariance_ros(C3, sigma_z=1e-3, sigma_rp=2e-3)
    ix = [0, 1, 5]  # x, y, rot_z
    np.testing.assert_allclose(C[np.ix_(ix, ix)], C3)
    np.testing.assert_allclose(np.diag(C)[[2, 3, 4]], [1e-6, 4e-6, 4e-6])
    assert C[0, 5] == C3[0, 2] and C[2, 5] == 0.0
