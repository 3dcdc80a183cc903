"""Plane-sweep cue on rendered planar scenes with known geometry."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.cues.base import CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.plane_sweep import (
    PlaneSweepConfig,
    PlaneSweepCue,
    next_floor_range,
    normalize_image,
    plane_homography,
    sweep,
)
from monohazard.cues.registry import default_registry
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert, make_transform, rot_z
from monohazard.grids.window import GridWindow
from monohazard.odometry.base import MotionEstimate
from tests.cues.synth import HPlane, Scene, render

CAMERA = PinholeCamera.from_fov(640, 480, 65.0)
MOUNTING = Mounting(height=1.0)
SETUP = CueSetup(camera=CAMERA, mounting=MOUNTING, resolution=0.05)
WINDOW = GridWindow(resolution=0.05, rows=160, cols=160, origin_i=-20, origin_j=-80)
EDGE_X = 4.0
DROP = 0.3
TABLE = (1.6, 2.6, 0.6, 1.4, 0.75)  # x0, x1, y0, y1, height (thin top, no legs), left of the path


def _scene() -> Scene:
    x0, x1, y0, y1, zt = TABLE
    return Scene(
        hplanes=[
            HPlane(zt, x0, x1, y0, y1, texture_seed=3),
            HPlane(0.0, -1e3, EDGE_X, texture_seed=1),
            HPlane(-DROP, EDGE_X, 1e3, texture_seed=2),
        ]
    )


def _frame(index: int, pose: np.ndarray, scene: Scene) -> tuple[Frame, np.ndarray]:
    g, depth = render(scene, CAMERA, MOUNTING, pose, noise_seed=index)
    return Frame(index=index, stamp=index / 15.0, image=cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), gray=g), depth


def _context(frame: Frame, pose: np.ndarray, prev_pose: np.ndarray) -> FrameContext:
    motion = MotionEstimate(
        odom_T_base=pose, prev_T_curr=invert(prev_pose) @ pose, covariance=np.eye(6) * 1e-6, source="test"
    )
    return FrameContext(frame=frame, prev_frame=frame, motion=motion, window=WINDOW, odom_T_base=pose)


def _true_heights(depth: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Base heights of the surface at each work pixel (test ground truth from the renderer)."""
    wc = CAMERA.scaled(size[0] / CAMERA.width)
    d = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST).astype(np.float64)
    vs, us = np.mgrid[0 : size[1], 0 : size[0]].astype(np.float64)
    rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], axis=-1)
    P = rays * d[..., None] @ MOUNTING.base_T_cam[:3, :3].T + MOUNTING.base_T_cam[:3, 3]
    return np.where(d > 0, P[..., 2], np.nan)


@pytest.fixture(scope="module")
def swept() -> tuple[np.ndarray, np.ndarray]:
    """Sweep heights (work image) and true heights for a 0.36 m forward baseline."""
    scene = _scene()
    cfg = PlaneSweepConfig()
    ref_pose = make_transform(np.eye(3), [0.0, 0.0, 0.0])
    pose = make_transform(np.eye(3), [0.36, 0.0, 0.0])
    f0, _ = _frame(0, ref_pose, scene)
    f1, depth = _frame(1, pose, scene)
    wc = CAMERA.scaled(cfg.work_width / CAMERA.width)
    size = (wc.width, wc.height)
    ref, _ = normalize_image(f0.gray, size, cfg.norm_window, cfg.texture_floor)
    cur, tex = normalize_image(f1.gray, size, cfg.norm_window, cfg.texture_floor)
    btc = MOUNTING.base_T_cam
    refcam_T_cam = invert(btc) @ invert(ref_pose) @ pose @ btc
    res = sweep(cur, ref, tex, wc, refcam_T_cam, btc, cfg.heights, cfg)
    return res.height, _true_heights(depth, size)


def _region(h: np.ndarray, truth: np.ndarray, z: float) -> np.ndarray:
    """Accepted sweep heights where the true surface is at height z, with a 2 px margin to other surfaces."""
    m = np.abs(truth - z) < 0.03
    m = cv2.erode(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    vals = h[m]
    assert m.sum() > 30
    return vals[np.isfinite(vals)]


def test_homography_maps_floor_points() -> None:
    btc = MOUNTING.base_T_cam
    pose = make_transform(rot_z(0.05), [0.3, 0.1, 0.0])
    refcam_T_cam = invert(btc) @ pose @ btc  # reference base = odom
    X_base = np.array([[3.0, 0.4, -0.45], [2.5, -0.6, -0.45]])
    H = plane_homography(CAMERA.K, refcam_T_cam, btc[2, :3], -0.45 - btc[2, 3])
    cur = (invert(pose @ btc) @ np.c_[X_base, np.ones(2)].T)[:3].T
    ref = (invert(btc) @ np.c_[X_base, np.ones(2)].T)[:3].T
    uv_cur, _ = CAMERA.project(cur)
    uv_ref, _ = CAMERA.project(ref)
    p = (H @ np.c_[uv_cur, np.ones(2)].T).T
    np.testing.assert_allclose(p[:, :2] / p[:, 2:], uv_ref, atol=1e-6)


def test_floor_picks_zero(swept: tuple[np.ndarray, np.ndarray]) -> None:
    h, truth = swept
    floor = _region(h, truth, 0.0)
    assert abs(np.median(floor)) < 0.03
    assert np.mean(np.abs(floor) < 0.08) > 0.8


def test_lowered_floor_picks_its_height(swept: tuple[np.ndarray, np.ndarray]) -> None:
    h, truth = swept
    low = _region(h, truth, -DROP)
    assert abs(np.median(low) + DROP) < 0.06
    assert np.mean(low < -0.15) > 0.8


def test_table_top_picks_its_height(swept: tuple[np.ndarray, np.ndarray]) -> None:
    h, truth = swept
    top = _region(h, truth, TABLE[4])
    assert abs(np.median(top) - TABLE[4]) < 0.06


def _drive(cue: PlaneSweepCue, poses: list[np.ndarray]) -> list[CueObservation | None]:
    scene = _scene()
    out: list[CueObservation | None] = []
    for k, pose in enumerate(poses):
        frame, _ = _frame(k, pose, scene)
        out.append(cue.observe(_context(frame, pose, poses[max(k - 1, 0)])))
    return out


def test_drive_gives_drop_and_floor_evidence() -> None:
    cue = PlaneSweepCue(PlaneSweepConfig(baseline_frames=4), SETUP)
    poses = [make_transform(np.eye(3), [0.09 * k, 0.0, 0.0]) for k in range(5)]
    obs = _drive(cue, poses)
    assert all(o is None for o in obs[:1])
    last = obs[-1]
    assert last is not None
    X, Y = WINDOW.centers()
    llr = last.llr[HazardClass.DROPOFF]
    seen = last.observed[HazardClass.DROPOFF]
    band = seen & (X > EDGE_X) & (X < EDGE_X + 0.3) & (np.abs(Y) < 0.5)
    floor = seen & (X > 2.2) & (X < EDGE_X - 0.3) & (np.abs(Y) < 0.5)
    assert band.sum() > 20 and floor.sum() > 20
    assert np.mean(llr[band] > 0) > 0.7
    assert np.mean(llr[floor] < 0) > 0.9
    # per-frame evidence stays small: several frames are needed to reach lethal (1.39)
    assert llr.max() <= cue.cfg.evidence.below_llr + 1e-6


def test_pure_rotation_gives_no_evidence() -> None:
    cue = PlaneSweepCue(PlaneSweepConfig(baseline_frames=3), SETUP)
    poses = [make_transform(rot_z(0.03 * k), [0.0, 0.0, 0.0]) for k in range(4)]
    assert all(o is None for o in _drive(cue, poses))


def test_next_floor_range() -> None:
    floor = np.array([[0, 0], [1, 0], [0, 0], [0, 1]], bool)
    rng = np.array([[9.0, 9.0], [3.0, 9.0], [9.0, 9.0], [9.0, 2.0]])
    out = next_floor_range(floor, np.where(floor, rng, np.nan))
    np.testing.assert_allclose(out[:, 0], [3.0, 3.0, np.nan, np.nan])
    np.testing.assert_allclose(out[:, 1], [2.0, 2.0, 2.0, 2.0])


def test_registered() -> None:
    assert "plane_sweep" in default_registry()


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"heights": (0.0, -0.3, 0.5)}, "strictly increasing"),
        ({"heights": (-0.5, -0.3, 0.5)}, "floor plane"),
        ({"heights": (0.0, 0.3, 0.5)}, "below the floor"),
        ({"norm_window": 8}, "odd"),
        ({"cost_window": (6, 5)}, "odd sizes"),
        ({"baseline_frames": 0}, "greater than or equal to 1"),
        ({"work_width": 10}, "greater than or equal to 64"),
        ({"evidence": {"below_llr": -1.0}}, "greater than or equal to 0"),
        ({"bogus": 1}, "Extra inputs are not permitted"),
    ],
)
def test_config_errors(params: dict[str, object], match: str) -> None:
    with pytest.raises(ValidationError, match=match):
        PlaneSweepConfig.model_validate(params)


def test_relative_cost_threshold_only_tightens_and_follows_the_frame() -> None:
    """rel_cost accepts fewer (never more) matches than max_cost alone, and still finds the drop."""
    poses = [make_transform(np.eye(3), [0.09 * k, 0.0, 0.0]) for k in range(5)]
    loose = _drive(PlaneSweepCue(PlaneSweepConfig(baseline_frames=4, rel_cost=0.0), SETUP), poses)[-1]
    tight = _drive(PlaneSweepCue(PlaneSweepConfig(baseline_frames=4, rel_cost=1.2), SETUP), poses)[-1]
    assert loose is not None and tight is not None
    n_loose = int(loose.observed[HazardClass.DROPOFF].sum())
    n_tight = int(tight.observed[HazardClass.DROPOFF].sum())
    assert 0 < n_tight < n_loose
    X, Y = WINDOW.centers()
    band = tight.observed[HazardClass.DROPOFF] & (X > EDGE_X) & (X < EDGE_X + 0.3) & (np.abs(Y) < 0.5)
    assert band.sum() > 5 and np.mean(tight.llr[HazardClass.DROPOFF][band] > 0) > 0.7
