"""The wheelchair rig of the rendered scenes: level camera 1 m high, floor visible from ~2.1 m.

Synthetic matches (floor, a lower level seen over a drop-off) and a short MuJoCo render.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from monohazard.geometry.camera import Mounting, PinholeCamera, floor_homography, project_base_points
from monohazard.geometry.transforms import apply, invert, se2, se2_params, se3_from_se2
from monohazard.odometry.image_transform import FloorParams, floor_mask, planar_motion_from_floor
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

CAMERA = PinholeCamera.from_fov(640, 480, 65.0)
MOUNTING = Mounting(height=1.0)
TRUE = se2(0.0467, 0.0005, np.radians(0.15))  # one frame at 0.7 m/s, 15 fps, gentle yaw


def _matches(points_prev: np.ndarray, rng: np.random.Generator, noise: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of base-frame points seen before and after the motion TRUE (pixel noise ``noise``)."""
    pts_curr = apply(invert(se3_from_se2(TRUE)), points_prev)
    b = MOUNTING.base_T_cam
    u0, f0 = project_base_points(CAMERA, b, points_prev)
    u1, f1 = project_base_points(CAMERA, b, pts_curr)
    keep = f0 & f1 & CAMERA.in_image(u0, 2) & CAMERA.in_image(u1, 2)
    return (
        u0[keep] + rng.normal(scale=noise, size=u0[keep].shape),
        u1[keep] + rng.normal(scale=noise, size=u1[keep].shape),
    )


def _points(rng: np.random.Generator, n: int, x: tuple[float, float], z: float) -> np.ndarray:
    return np.column_stack([rng.uniform(*x, n), rng.uniform(-0.8, 0.8, n), np.full(n, z)])


def test_floor_homography_is_finite_for_a_level_camera_above_the_base_origin() -> None:
    H = floor_homography(CAMERA, MOUNTING.base_T_cam)
    assert np.all(np.isfinite(H))
    # the floor point 3 m ahead projects to the row cy + f h / 3
    p = H @ np.array([3.0, 0.0, 1.0])
    np.testing.assert_allclose(p[:2] / p[2], [CAMERA.cx, CAMERA.cy + CAMERA.fy / 3.0], atol=1e-9)


def test_level_camera_floor_motion() -> None:
    rng = np.random.default_rng(11)
    uv0, uv1 = _matches(_points(rng, 60, (2.2, 3.4), 0.0), rng)
    m = planar_motion_from_floor(CAMERA, MOUNTING.base_T_cam, uv0, uv1, FloorParams(ransac_threshold=0.5), rng)
    assert m is not None
    err = np.subtract(se2_params(m.prev_T_curr), se2_params(TRUE))
    assert abs(err[0]) < 1e-3 and abs(err[1]) < 1e-3 and abs(err[2]) < np.radians(0.02), err


def test_floor_mask_is_bounded_by_range() -> None:
    m = floor_mask(CAMERA, MOUNTING.base_T_cam, 20.0, max_range=3.5)
    first = int(np.argmax(m[:, 0] > 0))
    # floor 3.5 m ahead (centre column) is at row cy + f h / 3.5; the image corners reach farther
    assert CAMERA.cy + CAMERA.fy / 3.5 - 1 <= first <= CAMERA.cy + CAMERA.fy / 3.5 + 30
    assert m[-1].all() and not m[: first - 1].any()


def _with_lower_level(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """20 floor matches, 60 matches on a level 0.5 m lower seen in the same rows (a stairwell)."""
    floor = _points(rng, 20, (2.2, 3.4), 0.0)
    # a lower-level point p appears on the floor at p h / (h + 0.5): place them 2.3-3.4 m "apparent"
    lower = _points(rng, 60, (2.3 * 1.5, 3.4 * 1.5), -0.5)
    uf0, uf1 = _matches(floor, rng)
    ul0, ul1 = _matches(lower, rng)
    is_floor = np.r_[np.ones(len(uf0), bool), np.zeros(len(ul0), bool)]
    return np.vstack([uf0, ul0]), np.vstack([uf1, ul1]), is_floor


def test_lower_level_wins_without_help_and_loses_to_track_memory_and_the_gate() -> None:
    rng = np.random.default_rng(5)
    uv0, uv1, is_floor = _with_lower_level(rng)
    p = FloorParams(ransac_threshold=0.5)
    b = MOUNTING.base_T_cam
    # the lower level is a rigid set too, moving h / (h + 0.5) = 2/3 as fast: with 3x more matches it wins
    plain = planar_motion_from_floor(CAMERA, b, uv0, uv1, p, np.random.default_rng(0))
    assert plain is not None and abs(plain.prev_T_curr[0, 2] - TRUE[0, 2] * 2 / 3) < 2e-3
    # track memory: floor tracks have been floor inliers before, the lower level's have not
    w = np.where(is_floor, 0.98, 0.02)
    mem = planar_motion_from_floor(CAMERA, b, uv0, uv1, p, np.random.default_rng(0), weights=w)
    assert mem is not None and abs(mem.prev_T_curr[0, 2] - TRUE[0, 2]) < 1e-3
    assert mem.inliers[is_floor].mean() > 0.9 and mem.inliers[~is_floor].mean() < 0.2
    # the motion prior's gate: a prediction at the true speed (sigma 3 mm) excludes the 2/3-speed fit
    pred = (TRUE, np.diag([0.003, 0.003, np.radians(1.0)]) ** 2)
    gated = planar_motion_from_floor(CAMERA, b, uv0, uv1, p, np.random.default_rng(0), prediction=pred)
    assert gated is not None and abs(gated.prev_T_curr[0, 2] - TRUE[0, 2]) < 1e-3
    # the inlier-ratio check: 20 floor matches out of 80 are not enough to trust
    strict = FloorParams(ransac_threshold=0.5, min_inlier_ratio=0.6)
    assert planar_motion_from_floor(CAMERA, b, uv0, uv1, strict, np.random.default_rng(0), prediction=pred) is None


@pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="mujoco not installed")
def test_vo_on_a_rendered_scene(tmp_path: Path) -> None:
    from monohazard.geometry.transforms import se2_from_se3
    from monohazard.io.sequence import Sequence
    from monohazard.sim.render import render_sequence
    from monohazard.sim.scenes import make_scene

    out = render_sequence(
        make_scene("open", 1),
        tmp_path / "open",
        n_frames=12,
        width=320,
        height=240,
        masks=False,
        check=False,
        texture_dir=tmp_path / "textures",
    )
    seq = Sequence(out)
    camera, mounting = seq.camera(), seq.mounting()
    assert camera is not None and mounting is not None
    vo = VisualOdometry(VisualOdometryConfig(), camera, mounting)
    cam_T_base = mounting.cam_T_base
    errs, prev = [], None
    for f in seq.frames():
        est = vo.update(f)
        assert f.world_T_cam is not None
        world_T_base = f.world_T_cam @ cam_T_base
        if prev is not None:
            gt = se2_from_se3(invert(prev) @ world_T_base)
            errs.append(np.subtract(se2_params(se2_from_se3(est.prev_T_curr)), se2_params(gt)))
            assert est.valid
        prev = world_T_base
    rms = np.sqrt(np.mean(np.square(errs), axis=0))
    # ~47 mm per frame: < 2 % forward, 1 mm lateral, 0.02 deg yaw
    assert rms[0] < 1e-3 and rms[1] < 1e-3 and rms[2] < np.radians(0.02), rms
