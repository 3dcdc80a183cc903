"""Camera, mounting and floor geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monohazard.errors import ConfigError, GeometryError
from monohazard.geometry.camera import (
    Mounting,
    PinholeCamera,
    floor_homography,
    ground_points,
    horizon_row,
    load_camera_info,
    paper_level_depth,
    project_base_points,
)
from monohazard.geometry.transforms import (
    apply,
    from_tum,
    interpolate,
    invert,
    se2,
    se2_from_se3,
    se2_params,
    se3_from_se2,
    to_tum,
)

CAM = PinholeCamera.from_fov(640, 480, 65.0)


def test_level_mounting_axes() -> None:
    base_T_cam = Mounting(height=1.0).base_T_cam
    # optical axis (cam z) points along base x, image right (cam x) along base -y, down along -z
    np.testing.assert_allclose(base_T_cam[:3, 2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(base_T_cam[:3, 0], [0, -1, 0], atol=1e-12)
    np.testing.assert_allclose(base_T_cam[:3, 1], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(base_T_cam[:3, 3], [0, 0, 1.0])


def test_positive_pitch_looks_down() -> None:
    base_T_cam = Mounting(height=1.0, pitch=math.radians(10)).base_T_cam
    assert base_T_cam[2, 2] < 0  # optical axis has a downward component
    assert horizon_row(CAM, base_T_cam) < CAM.cy


@settings(max_examples=60, deadline=None)
@given(
    u=st.floats(0, 639),
    v=st.floats(260, 479),
    h=st.floats(0.3, 2.0),
    pitch=st.floats(-0.05, 0.4),
    roll=st.floats(-0.1, 0.1),
    yaw=st.floats(-0.3, 0.3),
    x=st.floats(-0.5, 0.5),
)
def test_ground_projection_round_trip(
    u: float, v: float, h: float, pitch: float, roll: float, yaw: float, x: float
) -> None:
    base_T_cam = Mounting(height=h, pitch=pitch, roll=roll, yaw=yaw, x=x).base_T_cam
    P, valid = ground_points(CAM, base_T_cam, np.array([[u, v]]))
    if not valid[0]:
        return
    assert abs(P[0, 2]) < 1e-12
    uv, front = project_base_points(CAM, base_T_cam, P)
    assert front[0]
    # pixel round trip, then metric: re-intersecting the reprojected pixel lands within 1e-9 m
    P2, _ = ground_points(CAM, base_T_cam, uv)
    assert np.linalg.norm(P2 - P) < 1e-9 * max(1.0, float(np.linalg.norm(P)))
    np.testing.assert_allclose(uv[0], [u, v], atol=1e-6)


@pytest.mark.parametrize("pitch", [0.0, 0.1])
def test_floor_homography_matches_projection(pitch: float) -> None:
    base_T_cam = Mounting(height=1.1, pitch=pitch).base_T_cam  # pitch 0: H[2, 2] is exactly 0
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(1, 6, 50), rng.uniform(-2, 2, 50), np.zeros(50)])
    uv, _ = project_base_points(CAM, base_T_cam, pts)
    H = floor_homography(CAM, base_T_cam)
    assert np.all(np.isfinite(H))
    q = np.column_stack([pts[:, :2], np.ones(50)]) @ H.T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:], uv, atol=1e-8)


def test_floor_homography_finite_for_level_camera_above_base_origin() -> None:
    # camera straight above the base origin: H[2, 2] (the origin's projective depth) is 0
    base_T_cam = Mounting(height=1.0).base_T_cam
    H = floor_homography(CAM, base_T_cam)
    assert np.all(np.isfinite(H))
    rng = np.random.default_rng(2)
    pts = np.column_stack([rng.uniform(1, 6, 50), rng.uniform(-2, 2, 50), np.zeros(50)])
    uv, _ = project_base_points(CAM, base_T_cam, pts)
    q = np.column_stack([pts[:, :2], np.ones(50)]) @ H.T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:], uv, atol=1e-8)


def test_paper_formula_agrees_with_general_code_once_corrected() -> None:
    cam = PinholeCamera.from_fov(640, 480, 65.0)
    rows = np.arange(250, 480)
    uv = np.column_stack([np.full(rows.shape, cam.cx), rows.astype(float)])
    P, valid = ground_points(cam, Mounting(height=1.0).base_T_cam, uv)
    assert valid.all()
    # the paper's v counts from the image's top edge: pixel centre row r is at r + 0.5
    z = paper_level_depth(rows + 0.5, cam.height, cam.vfov, 1.0)
    np.testing.assert_allclose(z, P[:, 0], rtol=1e-12)
    # as printed (without the factor V) the formula is off by the image height
    printed = 1.0 / ((2 * (rows + 0.5) - cam.height) * math.tan(cam.vfov / 2))
    np.testing.assert_allclose(printed * cam.height, P[:, 0], rtol=1e-12)


def test_paper_formula_above_horizon_is_nan() -> None:
    assert np.isnan(paper_level_depth(np.array([100.0]), 480, 0.8, 1.0)[0])


def test_bad_intrinsics_and_mounting_are_rejected() -> None:
    with pytest.raises(GeometryError, match="expected positive focal lengths"):
        PinholeCamera(0, 1, 0, 0, 10, 10)
    with pytest.raises(GeometryError, match=r"mounting\.height: expected > 0"):
        Mounting(height=-1.0)
    with pytest.raises(GeometryError, match=r"base_T_cam: expected shape \(4, 4\)"):
        ground_points(CAM, np.eye(3), np.zeros((1, 2)))


def test_camera_info_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    import yaml

    from monohazard.geometry.camera import camera_info_dict

    p = tmp_path / "ci.yaml"
    cam = PinholeCamera(500, 501, 320, 240, 640, 480, (0.1, 0.0, 0.0, 0.0, 0.0))
    p.write_text(yaml.safe_dump(camera_info_dict(cam)))
    assert load_camera_info(p) == cam
    p.write_text("image_width: 640\n")
    with pytest.raises(ConfigError, match=r"ci.yaml: missing field 'image_height'"):
        load_camera_info(p)


def test_real_tum_camera_info(tum_dir) -> None:  # type: ignore[no-untyped-def]
    cam = load_camera_info(tum_dir / "camera_info.yaml")
    assert (cam.width, cam.height) == (640, 480)
    assert 500 < cam.fx < 600


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=7, max_size=7))
def test_se3_inverse_and_tum_round_trip(v: list[float]) -> None:
    q = np.array(v[3:]) + np.array([0, 0, 0, 4.0])
    T = from_tum(v[0], v[1], v[2], *q)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(from_tum(*to_tum(T)), T, atol=1e-12)
    p = np.array([[0.3, -0.2, 1.0]])
    np.testing.assert_allclose(apply(invert(T), apply(T, p)), p, atol=1e-12)


def test_se2_round_trip_and_interpolation() -> None:
    T = se2(1.0, -2.0, 0.3)
    assert se2_params(T) == pytest.approx((1.0, -2.0, 0.3))
    np.testing.assert_allclose(se2_from_se3(se3_from_se2(T)), T, atol=1e-12)
    A = se3_from_se2(se2(0, 0, 0))
    B = se3_from_se2(se2(2, 0, 0.4))
    mid = interpolate([0.0, 1.0], np.stack([A, B]), [0.5])[0]
    assert se2_params(se2_from_se3(mid)) == pytest.approx((1.0, 0.0, 0.2))
    with pytest.raises(GeometryError, match="outside trajectory"):
        interpolate([0.0, 1.0], np.stack([A, B]), [2.0])


def test_floor_homography_unchecked_equals_checked_and_the_check_still_refuses() -> None:
    rng = np.random.default_rng(5)
    for _ in range(5):
        base_T_cam = Mounting(height=float(rng.uniform(0.5, 1.5)), pitch=float(rng.uniform(-0.3, 0.3))).base_T_cam
        np.testing.assert_array_equal(floor_homography(CAM, base_T_cam, check=False), floor_homography(CAM, base_T_cam))
    bad = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(GeometryError, match="base_T_cam"):
        floor_homography(CAM, bad)


def test_ground_points_unchecked_equals_checked_and_the_check_still_refuses() -> None:
    rng = np.random.default_rng(6)
    for _ in range(5):
        base_T_cam = Mounting(height=float(rng.uniform(0.5, 1.5)), pitch=float(rng.uniform(0.05, 0.4))).base_T_cam
        uv = np.column_stack([rng.uniform(0, 640, 50), rng.uniform(200, 480, 50)])
        P0, ok0 = ground_points(CAM, base_T_cam, uv)
        P1, ok1 = ground_points(CAM, base_T_cam, uv, check=False)
        np.testing.assert_array_equal(P1, P0)
        np.testing.assert_array_equal(ok1, ok0)
        assert ok0.any()
    with pytest.raises(GeometryError, match="base_T_cam"):
        ground_points(CAM, np.diag([2.0, 1.0, 1.0, 1.0]), np.zeros((1, 2)))
