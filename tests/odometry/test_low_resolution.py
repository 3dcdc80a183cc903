"""The VO on a high, narrow, low-resolution camera (416x128, 1.65 m above a flat road, 1 m per frame).

Before the floor band was derived from the camera, this rig had an empty floor band (the nearest
visible floor is 6.3 m away; the wheelchair fit stopped at 3.5 m), so the VO returned the identity
for every frame; the motion prior's gate then kept it still even with a band. These tests render a
seeded synthetic road with camera effects (tests/odometry/vo_bench.py) and check that it moves, and
that frames without a trustworthy motion say so.
"""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.chain import OdometryChain
from monohazard.odometry.floor_motion import FloorParams, floor_band, floor_mask, wheelchair_floor
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from tests.odometry.vo_bench import EFFECTS, CameraEffects, planar_errors, road_sequence, run_vo

ROAD_CAMERA = PinholeCamera.from_fov(416, 128, 81.0)  # f = 243.5 px, vertical FOV 29 deg (a KITTI-like crop)
ROAD_MOUNTING = Mounting(height=1.65)
WHEELCHAIR_CAMERA = PinholeCamera.from_fov(640, 480, 65.0)


@pytest.fixture(scope="module")
def road() -> tuple[list[Frame], np.ndarray]:
    """60 frames at 10 Hz, ~8 m/s (0.5-1.1 m per frame), mild camera effects (blur, shot/read noise, JPEG 85)."""
    return road_sequence(ROAD_CAMERA, ROAD_MOUNTING, 60, 10.0, 8.0, 0.15, seed=3, effects=EFFECTS["mild"])


def test_floor_band_of_a_high_narrow_camera_is_not_empty() -> None:
    p = wheelchair_floor()
    old = floor_mask(ROAD_CAMERA, ROAD_MOUNTING.base_T_cam, p.horizon_margin, p.max_range)
    assert not old.any()  # the cause of the identity poses: no floor within 3.5 m is in view
    band = floor_band(ROAD_CAMERA, ROAD_MOUNTING.base_T_cam, p)
    assert band.extended and band.rows == int(np.ceil(p.min_band_fraction * ROAD_CAMERA.height))
    first = ROAD_CAMERA.height - band.rows
    # the range is the floor's at the band's first row, centre column: d = f h / (v - cy)
    expect = ROAD_CAMERA.fy * ROAD_MOUNTING.height / (first - ROAD_CAMERA.cy)
    assert band.max_range == pytest.approx(expect, rel=1e-6)
    assert 8.0 < band.max_range < 12.0


def test_floor_band_of_the_wheelchair_rig_is_unchanged() -> None:
    m = Mounting(height=1.0)
    p = wheelchair_floor()
    band = floor_band(WHEELCHAIR_CAMERA, m.base_T_cam, p)
    assert not band.extended and band.max_range == p.max_range
    np.testing.assert_array_equal(band.mask, floor_mask(WHEELCHAIR_CAMERA, m.base_T_cam, 20.0, 3.5))


def test_floor_band_empty_when_the_camera_looks_up() -> None:
    band = floor_band(ROAD_CAMERA, Mounting(height=1.65, pitch=-0.6).base_T_cam, FloorParams())
    assert band.rows == 0


def test_vo_moves_on_a_low_resolution_forward_road(road: tuple[list[Frame], np.ndarray]) -> None:
    frames, poses = road
    run = run_vo(frames, ROAD_CAMERA, ROAD_MOUNTING, VisualOdometryConfig())
    err = planar_errors(run, poses)
    # ~45 m driven; before the fix the VO stood still (scale 0, ATE ~ half the path)
    assert err["path_m"] > 40.0
    assert 0.97 < err["scale"] < 1.03, err
    assert err["ate_m"] < 0.015 * err["path_m"], err  # measured 0.45 m over 47 m (seed 3)
    # every frame that is not valid says why, and most frames are measured
    assert all(r for r, ok in zip(run.reasons, run.valid, strict=True) if not ok)
    assert (~run.valid).sum() <= 15, run.reasons
    # the wheelchair prior's gate cannot follow a car's accelerations: it was released, not obeyed forever
    assert any(i.get("reseeded", 0.0) for i in run.infos)


def test_car_prior_measures_every_frame(road: tuple[list[Frame], np.ndarray]) -> None:
    frames, poses = road
    run = run_vo(
        frames, ROAD_CAMERA, ROAD_MOUNTING, VisualOdometryConfig.model_validate({"prior": {"sigma_accel": 3.0}})
    )
    err = planar_errors(run, poses)
    assert err["ate_m"] < 0.004 * err["path_m"], err  # measured 0.10 m over 47 m
    assert (~run.valid[1:]).sum() <= 3


def test_without_the_camera_derived_band_the_vo_stands_still_and_says_so(road: tuple[list[Frame], np.ndarray]) -> None:
    """The old behaviour (band limited to 3.5 m): identity poses, now flagged on every frame."""
    frames, poses = road
    cfg = VisualOdometryConfig.model_validate({"floor": {**wheelchair_floor().model_dump(), "min_band_fraction": 0.0}})
    run = run_vo(frames[:10], ROAD_CAMERA, ROAD_MOUNTING, cfg)
    assert planar_errors(run, poses[:10])["scale"] == 0.0
    assert not run.valid[1:].any()
    assert all(r.startswith("no floor in view") for r in run.reasons[1:])


def _blank(k: int, shape: tuple[int, int]) -> Frame:
    g = np.full(shape, 90, np.uint8)
    return Frame(index=k, stamp=k / 10.0, image=np.dstack([g] * 3), gray=g)


def test_featureless_sequence_reports_invalid_frames_with_a_reason() -> None:
    frames = [_blank(k, (128, 416)) for k in range(8)]
    chain = OdometryChain([VisualOdometry(VisualOdometryConfig(), ROAD_CAMERA, ROAD_MOUNTING)])
    out = [chain.update(f) for f in frames]
    assert out[0] is not None and out[0].valid  # the first frame: the odom origin
    for e in out[1:]:
        assert e is not None and not e.valid
        assert "floor tracking failed (0 matches in the floor band, need 8)" in e.reason
        assert "motion prior's prediction" in e.reason
    assert chain.failures["vo"] == 7  # counted as failures, each with the VO's reason
    assert "0 matches in the floor band" in chain.status.failures[0]


def test_no_floor_in_view_is_reported(caplog: pytest.LogCaptureFixture) -> None:
    up = Mounting(height=1.65, pitch=-0.6)
    with caplog.at_level("WARNING"):
        vo = VisualOdometry(VisualOdometryConfig(), ROAD_CAMERA, up)
    assert "no floor in view" in caplog.text
    vo.update(_blank(0, (128, 416)))
    e = vo.update(_blank(1, (128, 416)))
    assert not e.valid and e.reason.startswith("no floor in view")


def test_no_floor_in_view_raises_with_on_failure_raise() -> None:
    from monohazard.odometry.errors import OdometryError

    vo = VisualOdometry(VisualOdometryConfig(on_failure="raise"), ROAD_CAMERA, Mounting(height=1.65, pitch=-0.6))
    vo.update(_blank(0, (128, 416)))
    with pytest.raises(OdometryError, match=r"'vo', frame 1: no floor in view"):
        vo.update(_blank(1, (128, 416)))


def test_features_moved_but_no_motion_is_invalid(road: tuple[list[Frame], np.ndarray]) -> None:
    """Road frames with the texture scrambled between frames: features 'move' but no rigid floor motion fits."""
    frames, _ = road
    rng = np.random.default_rng(0)
    vo = VisualOdometry(VisualOdometryConfig(), ROAD_CAMERA, ROAD_MOUNTING)
    out: list[MotionEstimate] = []
    for f in frames[:6]:
        g = f.gray.copy()
        band = slice(ROAD_CAMERA.height - 40, ROAD_CAMERA.height)
        g[band] = rng.permutation(g[band].reshape(-1)).reshape(g[band].shape)
        out.append(vo.update(Frame(index=f.index, stamp=f.stamp, image=np.dstack([g] * 3), gray=g)))
    for e in out[1:]:
        assert not e.valid and e.reason.startswith("floor tracking failed"), e.reason
        np.testing.assert_allclose(e.prev_T_curr, np.eye(4), atol=1e-6)  # the prior's guess, flagged invalid


def test_camera_effects_are_seeded() -> None:
    g = np.tile(np.arange(256, dtype=np.uint8), (32, 1))
    fx = CameraEffects(blur_sigma=1.0, shot_gain=0.2, read_noise=3.0, jpeg_quality=70)
    a = fx.apply(g, np.random.default_rng(4))
    b = fx.apply(g, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    # noise variance ~ shot_gain * I + read^2 on the flat direction (rows are equal before the noise)
    assert 2.0 < float(np.std(a[:, 128].astype(float))) < 12.0
