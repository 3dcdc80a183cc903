"""Multi-baseline sweep: plane heights recovered, periodic textures rejected, frame-rate independence."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray
from pydantic import ValidationError

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.cues.base import CueSetup, FrameContext, HazardClass
from monohazard.cues.multibaseline_sweep import (
    QUANT,
    MultiBaselineEvidenceConfig,
    MultiBaselineSweepConfig,
    MultiBaselineSweepCue,
    SweepMask,
    SweepVolume,
    above_planes,
    block_grid_weights,
    camera_planes,
    decide_planes,
    epipolar_gradient,
    fattened_floor,
    local_std,
    multibaseline_sweep,
    normalize,
    off_grid_epipolar_gradient,
    row_runs,
    work_camera,
    work_scale,
)
from monohazard.cues.registry import default_registry
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert, make_transform
from monohazard.grids.window import GridWindow
from monohazard.odometry.base import MotionEstimate
from tests.cues.synth import HPlane, Scene, VPlane, drive_straight, render

CAMERA = PinholeCamera.from_fov(640, 480, 65.0)
MOUNTING = Mounting(height=1.0)
SETUP = CueSetup(camera=CAMERA, mounting=MOUNTING, resolution=0.05)
WINDOW = GridWindow(resolution=0.05, rows=160, cols=160, origin_i=-20, origin_j=-80)
EDGE_X = 4.0
DROP = 0.3
TABLE = (2.4, 3.2, 0.4, 1.2, 0.75)  # x0, x1, y0, y1, top height (a thin top, no legs), left of the path


def _scene() -> Scene:
    x0, x1, y0, y1, zt = TABLE
    return Scene(
        hplanes=[
            HPlane(zt, x0, x1, y0, y1, texture_seed=3),
            HPlane(0.0, -1e3, EDGE_X, texture_seed=1),
            HPlane(-DROP, EDGE_X, 1e3, texture_seed=2),
        ]
    )


def _pose(x: float, axis: int = 0) -> NDArray[np.float64]:
    t = [0.0, 0.0, 0.0]
    t[axis] = x
    return make_transform(np.eye(3), t)


def _keyframe_images(
    scene: Scene, mounting: Mounting, x_cur: float
) -> tuple[dict[float, NDArray[np.uint8]], NDArray[np.float32]]:
    """Images at x_cur and 0.15 / 0.3 / 0.5 m back along x (keyed by x, m) and the depth (m) at x_cur."""
    imgs: dict[float, NDArray[np.uint8]] = {}
    depth = np.zeros((1, 1), np.float32)
    for b in (0.0, 0.15, 0.3, 0.5):
        x = round(x_cur - b, 3)
        imgs[x], d = render(scene, CAMERA, mounting, _pose(x), noise_seed=int(100 * b))
        if b == 0.0:
            depth = d
    return imgs, depth


def _true_heights(depth: NDArray[np.float32], wc: PinholeCamera, row0: int) -> NDArray[np.float64]:
    d = cv2.resize(depth, (wc.width, wc.height), interpolation=cv2.INTER_NEAREST).astype(np.float64)
    vs, us = np.mgrid[0 : wc.height, 0 : wc.width].astype(np.float64)
    rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], axis=-1)
    P = rays * d[..., None] @ MOUNTING.base_T_cam[:3, :3].T + MOUNTING.base_T_cam[:3, 3]
    return np.where(d > 0, P[..., 2], np.nan)[row0:]


def _sweep_at(
    images: dict[float, NDArray[np.uint8]],
    x_cur: float,
    baselines: tuple[float, ...],
    cfg: MultiBaselineSweepConfig,
    axis: int = 0,
) -> tuple[NDArray[np.float64], int, PinholeCamera]:
    vol, cue = _sweep_volume_at(images, x_cur, baselines, cfg, axis)
    return vol.height, cue.row0, cue.work


def _sweep_volume_at(
    images: dict[float, NDArray[np.uint8]],
    x_cur: float,
    baselines: tuple[float, ...],
    cfg: MultiBaselineSweepConfig,
    axis: int = 0,
) -> tuple[SweepVolume, MultiBaselineSweepCue]:
    """The raw sweep volume of the current image against the keyframes ``baselines`` back, and its cue."""
    cue = MultiBaselineSweepCue(cfg, SETUP)
    btc = MOUNTING.base_T_cam
    cur, grad_ok, pairs = _sweep_inputs(images, x_cur, baselines, cfg, cue.work, btc, axis)
    vol = multibaseline_sweep(cur, grad_ok, pairs, cue.work, btc, cue.planes, cue.row0, cfg)
    return vol, cue


def _sweep_inputs(
    images: dict[float, NDArray[np.uint8]],
    x_cur: float,
    baselines: tuple[float, ...],
    cfg: MultiBaselineSweepConfig,
    wc: PinholeCamera,
    btc: NDArray[np.float64],
    axis: int = 0,
) -> tuple[NDArray[np.uint8], NDArray[np.bool_], list[tuple[NDArray[np.uint8], NDArray[np.float64]]]]:
    """Quantised normalised current work image, its texture mask and (keyframe image, key_T_cur camera motion) pairs."""
    size = (wc.width, wc.height)
    gray, cur = normalize(images[x_cur], size, cfg.norm_window, cfg.texture_floor)
    pairs = []
    for b in baselines:
        _, ref = normalize(images[round(x_cur - b, 3)], size, cfg.norm_window, cfg.texture_floor)
        pairs.append((ref, invert(btc) @ invert(_pose(x_cur - b, axis)) @ _pose(x_cur, axis) @ btc))
    grad_ok = epipolar_gradient(gray, wc, pairs[-1][1], cfg.cost_window) >= cfg.min_epipolar_gradient
    return cur, grad_ok, pairs


@pytest.fixture(scope="module")
def drive_images() -> tuple[dict[float, NDArray[np.uint8]], NDArray[np.float32]]:
    return _keyframe_images(_scene(), MOUNTING, 0.6)


def test_recovers_plane_heights(drive_images: tuple[dict[float, NDArray[np.uint8]], NDArray[np.float32]]) -> None:
    imgs, depth = drive_images
    cfg = MultiBaselineSweepConfig()
    h, row0, wc = _sweep_at(imgs, 0.6, (0.15, 0.3, 0.5), cfg)
    truth = _true_heights(depth, wc, row0)
    for z, min_share, tol in ((0.0, 0.8, 0.02), (-DROP, 0.2, 0.03), (TABLE[4], 0.05, 0.04)):
        m = cv2.erode((np.abs(truth - z) < 0.03).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
        vals = h[m]
        ok = np.isfinite(vals)
        assert m.sum() > 30
        assert ok.mean() >= min_share, (z, ok.mean())
        # the median height is within tol of the plane; 90 % of readings within 3 tol
        assert abs(float(np.median(vals[ok])) - z) <= tol
        assert np.percentile(np.abs(vals[ok] - z), 90) <= 3 * tol


def test_lip_guard_drops_the_floor_that_the_cost_window_fattens_past_the_edge(
    drive_images: tuple[dict[float, NDArray[np.uint8]], NDArray[np.float32]],
) -> None:
    """Pixels just past a lip that see the lower level read as floor (the window covers the lip): the guard drops them.

    This is what a comparison of the raw sweep with rendered depth sees on train random_1008
    (85 % of its lower-level readings at floor height, all in a band of rows above the lip): a
    diagnosis must look at the readings after the guard, which are what reach the height filters.
    """
    imgs, depth = drive_images
    cfg = MultiBaselineSweepConfig()
    vol, cue = _sweep_volume_at(imgs, 0.6, (0.15, 0.3, 0.5), cfg)
    truth = _true_heights(depth, cue.work, cue.row0)
    low = truth < -DROP + 0.05
    on_floor = np.abs(truth) < 0.02
    tau = cfg.evidence.floor_tolerance
    with np.errstate(invalid="ignore"):
        raw_wrong = int((low & (np.abs(vol.height) <= tau)).sum())
        raw_floor = int((on_floor & (np.abs(vol.height) <= tau)).sum())
        guarded = cue._guard_lips(vol)
        kept_wrong = int((low & (np.abs(guarded.height) <= tau)).sum())
        kept_floor = int((on_floor & (np.abs(guarded.height) <= tau)).sum())
    assert raw_wrong >= 5  # the fattening is there before the guard
    assert kept_wrong <= raw_wrong // 5
    # the true floor keeps most of its readings, and the lower level keeps its below-floor ones
    assert kept_floor >= 0.8 * raw_floor
    assert np.array_equal(guarded.height[low & (vol.height < -tau)], vol.height[low & (vol.height < -tau)])


def test_a_stairwell_deeper_than_the_drop_planes_is_read_below_the_floor() -> None:
    """A lower level 1.2 m down lies past the old lowest plane (-0.6 m): its cost had no minimum in range.

    Train random_1008 (stairs 1.21 m deep): of the stairwell floor's readings that reached the
    filters, about half read above the floor. With planes down to -1.3 m its cost has a minimum
    in range: most of its pixels are accepted, all below the floor (the old list accepted 8 %).
    """
    scene = Scene(hplanes=[HPlane(0.0, -1e3, 3.0, texture_seed=1), HPlane(-1.2, 3.0, 1e3, texture_seed=2)])
    imgs: dict[float, NDArray[np.uint8]] = {}
    depth = np.zeros((1, 1), np.float32)
    for b in (0.0, 0.15, 0.3, 0.5):
        x = round(0.6 - b, 3)
        imgs[x], d = render(scene, CAMERA, MOUNTING, _pose(x), noise_seed=int(100 * b))
        if b == 0.0:
            depth = d
    cfg = MultiBaselineSweepConfig()
    assert min(cfg.heights) <= -1.2
    vol, cue = _sweep_volume_at(imgs, 0.6, (0.15, 0.3, 0.5), cfg)
    h = cue._guard_lips(vol).height
    low = np.abs(_true_heights(depth, cue.work, cue.row0) + 1.2) < 0.03
    acc = low & np.isfinite(h)
    assert low.sum() > 1000
    assert acc.sum() >= 0.3 * low.sum()
    with np.errstate(invalid="ignore"):
        assert (h[acc] < -0.8).mean() >= 0.95


def test_a_dim_floor_is_still_matched(drive_images: tuple[dict[float, NDArray[np.uint8]], NDArray[np.float32]]) -> None:
    """The drive at 8 % contrast around grey 20 (spot-lit or dusk floors: local std ~0.5 grey levels).

    ``texture_floor`` 1 and ``min_epipolar_gradient`` 0.5 (chosen on train) keep such floors:
    the old 2 / 1 accepted 6 % of the floor and 14 lower-level pixels here, the defaults most of
    both, still at the right heights.
    """
    imgs, depth = drive_images
    rng = np.random.default_rng(5)
    dim = {
        k: np.clip(20 + 0.08 * (v.astype(np.float64) - 128) + rng.normal(0, 0.5, v.shape), 0, 255)
        .round()
        .astype(np.uint8)
        for k, v in imgs.items()
    }
    shares = {}
    for name, cfg in (
        ("old", MultiBaselineSweepConfig(texture_floor=2.0, min_epipolar_gradient=1.0)),
        ("default", MultiBaselineSweepConfig()),
    ):
        vol, cue = _sweep_volume_at(dim, 0.6, (0.15, 0.3, 0.5), cfg)
        truth = _true_heights(depth, cue.work, cue.row0)
        floor, low = np.abs(truth) < 0.02, truth < -DROP + 0.05
        h = vol.height
        with np.errstate(invalid="ignore"):
            acc = floor & np.isfinite(h)
            shares[name] = (acc.sum() / floor.sum(), int((low & (h < -0.1)).sum()))
            if name == "default":
                assert (np.abs(h[acc]) < 0.03).mean() >= 0.95
                assert (h[low & np.isfinite(h)] < -0.1).mean() >= 0.95
    assert shares["default"][0] >= 0.4 > 0.2 >= shares["old"][0]
    assert shares["default"][1] >= max(20 * shares["old"][1], 1000)


def _stripe_images(period: float, ys: list[float]) -> dict[float, NDArray[np.uint8]]:
    """Floor stripes along the x axis, intensity 128 + 70 sin(2 pi y / period) (+ noise), camera at lateral y."""
    out = {}
    rng = np.random.default_rng(7)
    h, w = CAMERA.height, CAMERA.width
    vs, us = np.mgrid[0:h, 0:w]
    uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
    for y in ys:
        odom_T_cam = _pose(y, axis=1) @ MOUNTING.base_T_cam
        d = CAMERA.rays(uv) @ odom_T_cam[:3, :3].T
        o = odom_T_cam[:3, 3]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = -o[2] / d[:, 2]
        Y = o[1] + s * d[:, 1]
        img = np.where(s > 0, 128 + 70 * np.sin(2 * np.pi * Y / period), 128.0)
        img = img + rng.normal(0, 1.0, img.shape)
        out[round(y, 3)] = np.clip(img, 0, 255).astype(np.uint8).reshape(h, w)
    return out


def test_uniqueness_rejects_a_periodic_texture_that_several_baselines_resolve() -> None:
    """Stripes of period P across a sideways motion b: the plane h = P c / (b + P) matches as well as the floor.

    (The keyframe sees the plane-h point of a pixel on the floor at the same distance, shifted
    sideways by b c / (c - h) instead of b: one period more.) With one keyframe the cost curve
    has two equal minima and the uniqueness test must reject the pixels; with three baselines
    the aliases differ and the summed cost picks the floor.
    """
    period, c = 0.25, 1.0
    alias = period * c / (0.3 + period)  # 0.4545 m for b = 0.3
    heights = (-0.6, -0.3, -0.15, -0.06, 0.0, 0.06, 0.15, 0.3, alias, 0.6, 0.7, 0.8)
    cfg = MultiBaselineSweepConfig(heights=heights, rel_cost=0.0)
    imgs = _stripe_images(period, [0.0, -0.15, -0.3, -0.5])
    cue = MultiBaselineSweepCue(cfg, SETUP)
    wc = cue.work
    # rows whose floor point is 2.2 - 3.5 m ahead, the middle half of the columns
    v = np.arange(cue.row0, wc.height)
    r_floor = wc.fy * c / np.maximum(v - wc.cy, 1e-9)
    rows = (r_floor >= 2.2) & (r_floor <= 3.5)
    cols = slice(wc.width // 4, 3 * wc.width // 4)
    one, _, _ = _sweep_at(imgs, 0.0, (0.3,), cfg, axis=1)
    three, _, _ = _sweep_at(imgs, 0.0, (0.15, 0.3, 0.5), cfg, axis=1)
    one_acc = np.isfinite(one[rows, cols])
    three_acc = np.isfinite(three[rows, cols])
    assert one_acc.mean() < 0.1, one_acc.mean()
    assert three_acc.mean() > 0.5, three_acc.mean()
    assert abs(float(np.median(three[rows, cols][three_acc]))) < 0.02


def test_no_evidence_without_gradient_along_the_epipolar_direction() -> None:
    """A pattern constant along the epipolar lines (rays from the epipole) has no usable gradient."""
    cfg = MultiBaselineSweepConfig()
    cue = MultiBaselineSweepCue(cfg, SETUP)
    wc = cue.work
    T = invert(MOUNTING.base_T_cam) @ invert(_pose(0.0)) @ _pose(0.3) @ MOUNTING.base_T_cam
    # forward motion: the epipole is the principal point
    vs, us = np.mgrid[0 : wc.height, 0 : wc.width].astype(np.float64)
    ang = np.arctan2(vs - wc.cy, us - wc.cx)
    rad = np.hypot(vs - wc.cy, us - wc.cx)
    across = (128 + 70 * np.sin(12 * ang)).astype(np.float32)  # constant along each epipolar line
    along = (128 + 70 * np.sin(rad / 2.0)).astype(np.float32)  # varies along them
    far = rad[cue.row0 :] > 40  # away from the epipole, where the angular pattern is resolved
    g_across = epipolar_gradient(across, wc, T, cfg.cost_window)[cue.row0 :][far]
    g_along = epipolar_gradient(along, wc, T, cfg.cost_window)[cue.row0 :][far]
    assert float(np.median(g_across)) < cfg.min_epipolar_gradient
    assert float(np.median(g_along)) > 5 * cfg.min_epipolar_gradient
    # and the sweep accepts nothing on the first pattern
    btc = MOUNTING.base_T_cam
    q = np.clip(128 + QUANT * (across - 128) / 72.0, 0, 255).astype(np.uint8)
    grad_ok = epipolar_gradient(across, wc, T, cfg.cost_window) >= cfg.min_epipolar_gradient
    vol = multibaseline_sweep(q, grad_ok, [(q, T), (q, T)], wc, btc, cue.planes, cue.row0, cfg)
    assert not vol.accepted[far].any()


def _drive(cue: MultiBaselineSweepCue, fps: float, until: float, speed: float = 0.7) -> dict[HazardClass, NDArray]:
    return drive_straight(cue, _scene(), CAMERA, MOUNTING, WINDOW, fps, until, speed, np.float32)


def _drop_recall(total: dict[HazardClass, NDArray]) -> tuple[float, int]:
    xs, ys = WINDOW.centers()
    lethal = total[HazardClass.DROPOFF] > np.log(4.0)
    band = (xs > EDGE_X) & (xs < EDGE_X + 0.3) & (np.abs(ys) < 0.8)
    false = lethal & (xs < EDGE_X - 0.1)
    return float(lethal[band].mean()), int(false.sum())


def _lethal_before(total: dict[HazardClass, NDArray], margin: float) -> int:
    """Lethal drop-off cells more than ``margin`` (m) before the edge."""
    xs, _ = WINDOW.centers()
    return int(((total[HazardClass.DROPOFF] > np.log(4.0)) & (xs < EDGE_X - margin)).sum())


def test_drive_marks_the_drop_and_the_table_top() -> None:
    # a top 25 cm under the camera is read with a footprint std of ~0.15 m: above the default 0.1
    cfg = MultiBaselineSweepConfig.model_validate({"evidence": {"max_footprint_sigma": 0.2}})
    cue = MultiBaselineSweepCue(cfg, SETUP)
    total = _drive(cue, 10.0, 1.2)
    recall, false = _drop_recall(total)
    assert recall >= 0.5, recall
    # the fattened-floor fill (fill_guarded_rows) marks some true floor right before a textured lip
    # seen from 2.8-4 m (the guard's dropped run is true floor there): within 0.3 m of the edge only
    assert _lethal_before(total, 0.3) == 0
    assert false <= 0.4 * recall * 192, (recall, false)
    xs, ys = WINDOW.centers()
    x0, x1, y0, y1, _ = TABLE
    over = total[HazardClass.OVERHANG] > np.log(4.0)
    in_table = (xs >= x0 - 0.05) & (xs <= x1 + 0.05) & (ys >= y0 - 0.05) & (ys <= y1 + 0.05)
    assert over[in_table].sum() >= 10
    assert over[~in_table].sum() <= 0.1 * over[in_table].sum()
    # the ledger: what the grid summed equals the cue's posterior LLR of each cell
    assert np.allclose(total[HazardClass.DROPOFF], cue.ledger[HazardClass.DROPOFF].sent, atol=1e-4)


def test_standstill_and_too_few_keyframes_give_no_evidence() -> None:
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP)
    g, _ = render(_scene(), CAMERA, MOUNTING, _pose(0.0))
    frame = Frame(index=0, stamp=0.0, image=cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), gray=g)
    motion = MotionEstimate(_pose(0.0), np.eye(4), np.eye(6) * 1e-8, "test")
    for _ in range(5):
        assert cue.observe(FrameContext(frame, frame, motion, WINDOW, _pose(0.0))) is None


@pytest.mark.slow
def test_recall_does_not_depend_on_the_frame_rate() -> None:
    """The same drive at 10, 15 and 30 fps: drop-edge recall within 0.05 (issue 12 target)."""
    rec = {}
    for fps in (10.0, 15.0, 30.0):
        cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP)
        total = _drive(cue, fps, 1.2)
        rec[fps], false = _drop_recall(total)
        # the fattened-floor fill's floor marks before a textured lip stay within 0.5 m of it
        assert _lethal_before(total, 0.5) == 0 and false <= 0.5 * rec[fps] * 192, (fps, rec[fps], false)
    assert max(rec.values()) - min(rec.values()) <= 0.05, rec


def test_registered_and_config_errors() -> None:
    assert default_registry().get("multibaseline_sweep") is MultiBaselineSweepCue
    with pytest.raises(ValidationError, match="strictly increasing"):
        MultiBaselineSweepConfig(heights=(0.0, -0.3, 0.5, 0.7))
    with pytest.raises(ValidationError, match=r"below -evidence\.floor_tolerance"):
        MultiBaselineSweepConfig(heights=(0.0, 0.2, 0.5, 0.7))
    with pytest.raises(ValidationError, match="odd sizes"):
        MultiBaselineSweepConfig(cost_window=(4, 5))
    with pytest.raises(ValidationError, match="min_references exceeds"):
        MultiBaselineSweepConfig(min_references=4)
    low = CueSetup(camera=CAMERA, mounting=Mounting(height=0.3), resolution=0.05)
    with pytest.raises(ValueError, match="planes lie below the camera"):
        MultiBaselineSweepCue(MultiBaselineSweepConfig(heights=(-0.3, -0.1, 0.0, 0.25, 0.5, 0.7)), low)
    assert work_camera(CAMERA, (0.5, 0.5)).width == 320


def test_work_rows_follow_the_input_with_work_row_scale() -> None:
    """work_size fixes the work rows at any input; work_row_scale keeps a share of the input's rows."""
    fixed = MultiBaselineSweepConfig()
    share = MultiBaselineSweepConfig(work_row_scale=0.5)
    wide = PinholeCamera.from_fov(1280, 720, 65.0)
    assert work_scale(fixed, 640, 480) == pytest.approx((200 / 640, 0.5))
    assert work_scale(fixed, 1280, 720) == pytest.approx((200 / 1280, 240 / 720))
    # at 640x480 the share 0.5 is the fixed size's 240 rows: the same work camera
    assert work_scale(share, 640, 480) == pytest.approx(work_scale(fixed, 640, 480))
    assert work_scale(share, 1280, 720) == pytest.approx((200 / 1280, 0.5))
    for cam, rows in ((CAMERA, 240), (wide, 360)):
        setup = CueSetup(camera=cam, mounting=MOUNTING, resolution=0.05)
        wc = MultiBaselineSweepCue(share, setup).work
        assert (wc.width, wc.height) == (200, rows)
        # fy_work = fy x rows / input rows (the work camera's vertical px per unit tan angle)
        assert wc.fy == pytest.approx(cam.fy * rows / cam.height)
    assert MultiBaselineSweepCue(fixed, CueSetup(camera=wide, mounting=MOUNTING, resolution=0.05)).work.height == 240
    # capped at 2000 work rows
    assert work_scale(MultiBaselineSweepConfig(work_row_scale=1.0), 640, 4000)[1] == pytest.approx(0.5)
    with pytest.raises(ValidationError, match="greater than 0"):
        MultiBaselineSweepConfig(work_row_scale=0.0)
    with pytest.raises(ValidationError, match="less than or equal to 1"):
        MultiBaselineSweepConfig(work_row_scale=1.5)


def test_lens_distortion_is_removed_on_the_work_image() -> None:
    """The work image is resampled onto the undistorted work pinhole: map(p_u) = distort(p_u)."""
    dist = (-0.25, 0.08, 0.001, -0.001, 0.0)
    cam = PinholeCamera(fx=CAMERA.fx, fy=CAMERA.fy, cx=CAMERA.cx, cy=CAMERA.cy, width=640, height=480, dist=dist)
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(), CueSetup(camera=cam, mounting=MOUNTING, resolution=0.05))
    assert cue._undistort is not None
    wc = cue.work
    m1, m2 = cue._undistort
    fx, fy = cv2.convertMaps(m1, m2, cv2.CV_32FC1)
    rng = np.random.default_rng(1)
    for u, v in rng.uniform([10, 10], [wc.width - 10, wc.height - 10], (20, 2)):
        iu, iv = round(u), round(v)
        x = np.array([[(iu - wc.cx) / wc.fx, (iv - wc.cy) / wc.fy, 1.0]])
        d, _ = cv2.projectPoints(x, np.zeros(3), np.zeros(3), wc.K, np.asarray(dist))
        assert abs(fx[iv, iu] - d[0, 0, 0]) < 0.05 and abs(fy[iv, iu] - d[0, 0, 1]) < 0.05
    plain = MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP)
    assert plain._undistort is None


def _fattened_floor_loops(
    dropped: NDArray[np.bool_], below: NDArray[np.bool_], textured: NDArray[np.bool_], rows: int, reach: int
) -> NDArray[np.bool_]:
    """Reference of :func:`fattened_floor`, run by run in each column."""
    out = np.zeros_like(dropped)
    h, w = dropped.shape
    for c in range(w):
        v = 0
        while v < h:
            if not dropped[v, c]:
                v += 1
                continue
            top = v
            while v < h and dropped[v, c]:
                v += 1
            if top == 0 or textured[max(top - reach, 0), c]:
                continue
            above = [r for r in range(top) if below[r, c]]
            if not above or (top - 1) - above[-1] >= reach:
                out[top : min(v, top + rows), c] = True
    return out


def test_fattened_floor_matches_a_run_by_run_reference() -> None:
    rng = np.random.default_rng(7)
    for _ in range(60):
        h, w = rng.integers(1, 30), rng.integers(1, 6)
        dropped = rng.random((h, w)) < rng.uniform(0.1, 0.8)
        below = ~dropped & (rng.random((h, w)) < rng.uniform(0.0, 0.6))
        textured = rng.random((h, w)) < rng.uniform(0.0, 1.0)
        rows, reach = int(rng.integers(1, 8)), int(rng.integers(1, 8))
        got = fattened_floor(dropped, below, textured, rows, reach)
        assert np.array_equal(got, _fattened_floor_loops(dropped, below, textured, rows, reach))
        # only dropped pixels, never more than `rows` per run, none past a textured pixel
        assert not (got & ~dropped).any()


def _curb_drive(featureless: bool, evidence: MultiBaselineEvidenceConfig) -> tuple[float, int, int]:
    """Drive 1.2 m toward a 15 cm curb whose lower level is featureless (a far wall 1.5 m past the lip)."""
    scene = Scene(
        hplanes=[
            HPlane(0.0, -1e3, EDGE_X, texture_seed=1),
            HPlane(-0.15, EDGE_X, 1e3, texture_seed=2, flat=featureless),
        ],
        vplanes=[VPlane(EDGE_X + 1.5)],
    )
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(evidence=evidence), SETUP)
    total = {h: np.zeros(WINDOW.shape, np.float32) for h in (HazardClass.DROPOFF, HazardClass.OVERHANG)}
    prev = _pose(0.0)
    for i in range(13):
        pose = _pose(0.1 * i)
        g, _ = render(scene, CAMERA, MOUNTING, pose, noise_seed=i)
        frame = Frame(index=i, stamp=i / 7.0, image=cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), gray=g)
        motion = MotionEstimate(pose, invert(prev) @ pose, np.eye(6) * 1e-8, "test")
        obs = cue.observe(FrameContext(frame, frame, motion, WINDOW, pose))
        prev = pose
        if obs is not None:
            for hz in total:
                total[hz] += np.where(obs.observed[hz], obs.llr[hz], 0.0)
    recall, false = _drop_recall(total)
    return recall, false, _lethal_before(total, 0.3)


def test_a_curb_with_a_featureless_lower_level_is_found() -> None:
    """A 15 cm curb whose lower level has no texture (as on train random_1047, 1050, 1036).

    The cost window fattens the textured floor over the lip by half a window (+ the shiftable
    shift) and nothing beyond it matches: the old evidence (fill before the guard, gaps of at
    most 0.6 m) marked none of the edge band. The default fills the top rows of the guard's
    dropped run (``fill_guarded_rows``) and gaps up to 1.2 m.
    """
    old = MultiBaselineEvidenceConfig(fill_guarded_rows=0, edge_fill=0.6)
    r_old, false_old, _ = _curb_drive(True, old)
    r_new, false_new, far_new = _curb_drive(True, MultiBaselineEvidenceConfig())
    assert r_old <= 0.05 and false_old == 0, (r_old, false_old)
    assert r_new >= 0.4, r_new
    assert far_new == 0 and false_new <= 0.2 * r_new * 192, (r_new, false_new)


@pytest.mark.slow
@pytest.mark.xfail(
    strict=True,
    reason="passes on the recall branch alone; after the merge with the slope test (653fdc2) one floor cell before"
    " the flat-lipped curb turns lethal, and with the equiangular refinement (b2cf236) two (session 4 closing note),"
    " both on the featureless curb, 0.10-0.15 m before the lip (x 3.875). Session 6: the cell at y 1.98 is the"
    " provenance case (fills of frames 4-6, then one measured floor reading gated out in frame 7): fill_provenance"
    " fixes it (off: train S1+curbs R 0.556 -> 0.554). The cell at y 0.375 never gets a measured reading: its floor"
    " pixels lie in every frame within the lip guard's 5 rows of the floor's matched end (the lip-straddling pixels"
    " are unmatched, not fattened) and the fattened-floor fill fills those 5 rows (fills of frames 3, 4 and 9, mean"
    " -0.11 m); fill_provenance with fill_guarded_rows 4 passes the test but costs train R 0.556 -> 0.546"
    " (BENCHMARKS.md 'Safety xfails, session 6')",
)
def test_the_texture_condition_keeps_the_floor_before_a_textured_lip() -> None:
    """``fill_guarded_texture``: a dropped run is filled only past a featureless gap (off by default).

    With a textured lower level the window resolves the lip and the dropped run is the true floor
    before it: with the condition no floor cell before the lip is marked, on the featureless curb
    it still finds the band. On train it cost 0.05 recall (BENCHMARKS.md, session 4): off.
    """
    with_texture = MultiBaselineEvidenceConfig(fill_guarded_texture=True)
    r_tex, false_tex, _ = _curb_drive(False, with_texture)
    assert false_tex == 0 and r_tex >= 0.8, (r_tex, false_tex)
    r_flat, false_flat, _ = _curb_drive(True, with_texture)
    assert false_flat == 0 and r_flat >= 0.4, (r_flat, false_flat)


@pytest.mark.slow
def test_fill_provenance_lets_measured_floor_replace_fills_before_a_lip() -> None:
    """``fill_provenance``: a measured floor reading replaces a cell estimate resting on edge fills alone.

    Before a lip the fill (and the fattened-floor fill) put below-floor readings on true floor; a later
    measured floor reading there used to be gated out by them. With provenance fewer floor cells before
    the textured curb stay lethal, and the band past the lip is found as before.
    """
    r_def, false_def, far_def = _curb_drive(False, MultiBaselineEvidenceConfig())
    r_prov, false_prov, far_prov = _curb_drive(False, MultiBaselineEvidenceConfig(fill_provenance=True))
    assert false_prov < false_def and far_prov <= far_def, (false_def, false_prov, far_def, far_prov)
    assert r_prov >= r_def - 0.01, (r_def, r_prov)


def test_hazard_mode_makes_a_lip_cell_with_floor_and_below_readings_lethal() -> None:
    """A 5 cm cell across a lip: every frame brings floor readings and, as often, 15 cm below.

    One Gaussian averages them to about -7 cm, P(below -6 cm) ~ 0.6: never lethal. With
    ``hazard_mode_share`` the below-floor readings keep their own filter, which holds every
    frame of the cell and is confirmed after ``confirm_count`` frames; a floor cell with one
    stray below reading among many floor frames keeps the floor.
    """
    rng = np.random.default_rng(12)
    lethal = float(np.log(0.8 / 0.2))
    for share, expect_lethal in ((0.0, False), (0.5, True)):
        cue = MultiBaselineSweepCue(
            MultiBaselineSweepConfig(evidence=MultiBaselineEvidenceConfig(hazard_mode_share=share)), SETUP
        )
        lip, floor = 1234, 1500
        for i in range(6):
            z_lip = np.concatenate([rng.normal(0.0, 0.01, 4), rng.normal(-0.15, 0.01, 4)])
            z_floor = rng.normal(0.0, 0.01, 4) if i != 2 else np.array([-0.15, 0.0, 0.0, 0.0])
            flat = np.repeat(np.array([lip, floor]), [8, 4])
            cue.update_low(WINDOW, flat, np.concatenate([z_lip, z_floor]), np.full(12, 0.02**2))
        cue.band.align(WINDOW)
        obs = cue._llr(WINDOW, np.array([lip, floor]))
        sent = cue.ledger[HazardClass.DROPOFF].sent.reshape(-1)
        assert obs.observed[HazardClass.DROPOFF].reshape(-1)[lip]
        assert (sent[lip] >= lethal) == expect_lethal, (share, sent[lip])
        assert sent[floor] < 0.0, (share, sent[floor])


def test_face_veto_drops_the_below_floor_readings_behind_a_solid_reading() -> None:
    """``face_min_height``: a pixel whose ray meets a solid reading's range above the floor reads no drop."""
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(evidence={"face_min_height": 0.1}), SETUP)
    n = cue.work.height - cue.row0
    u = cue.work.width // 2
    r0 = cue.r_cross[cue.row0 :, u]
    hb = np.full((n, cue.work.width), np.nan)
    hb[:, u] = -0.3
    s = int(np.argmin(np.abs(r0 - 4.0)))  # a 0.5 m face reading at the row whose floor crossing is 4 m away
    hb[s, u] = 0.5
    sig = np.full(hb.shape, 0.01)
    out = cue.without_faces(hb.copy(), hb, sig, cue.row0)
    # face footprint r_q = r0 (c - 0.5) / c: rows below it whose floor crossing is past r_q are dropped
    r_q = r0[s] * (1.0 - 0.5 / MOUNTING.height)
    rows = np.arange(n)
    hidden = (rows > s) & (r0 >= r_q)
    assert hidden.sum() >= 3
    assert np.isnan(out[hidden, u]).all()
    assert np.isfinite(out[~hidden, u]).all()
    # a face reading with an uncertain footprint (sigma_h 0.2 m) vetoes nothing
    sig[s, u] = 0.2
    assert np.isfinite(cue.without_faces(hb.copy(), hb, sig, cue.row0)[:, u]).all()
    # nor one the sweep marks as no face (a reading on a filled band plane near the camera, band_face_clearance)
    sig[s, u] = 0.01
    solid_ok = np.ones(hb.shape, bool)
    solid_ok[s, u] = False
    assert np.isfinite(cue.without_faces(hb.copy(), hb, sig, cue.row0, solid_ok=solid_ok)[:, u]).all()


def test_only_the_filled_band_planes_near_the_camera_are_no_faces() -> None:
    """``band_face_clearance``: the filled planes within it of the camera's height, never a configured plane."""
    cfg = MultiBaselineSweepConfig(band_q_step=1.0)
    cue = MultiBaselineSweepCue(cfg, SETUP)
    c = MOUNTING.height
    marked = cue._filled_plane
    assert marked is not None
    planes = np.asarray(cue.planes)
    configured = np.isin(planes, np.asarray(cfg.heights))
    assert not marked[configured].any()
    assert np.array_equal(marked[~configured], c - planes[~configured] < cfg.evidence.band_face_clearance)
    assert marked.any() and not marked[~configured].all()  # some filled planes lie nearer, some farther
    # without filled planes, or with the clearance 0, no plane is marked
    assert MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP)._filled_plane is None
    off = MultiBaselineSweepConfig.model_validate({"band_q_step": 1.0, "evidence": {"band_face_clearance": 0.0}})
    assert MultiBaselineSweepCue(off, SETUP)._filled_plane is None


def test_face_veto_keeps_a_curb_before_a_wall() -> None:
    """The far wall past a curb's lower level rises above the floor; the veto must not take the lower level."""
    assert MultiBaselineEvidenceConfig().face_min_height > 0  # the default has the test on
    r_def, false_def, _ = _curb_drive(False, MultiBaselineEvidenceConfig(face_min_height=0.0))
    r_face, false_face, _ = _curb_drive(False, MultiBaselineEvidenceConfig())
    assert r_def >= 0.5, r_def
    assert r_face >= r_def - 0.02 and false_face <= false_def, (r_def, r_face, false_def, false_face)


def test_floor_beyond_drops_a_deep_reading_amid_the_floor_on_the_work_camera() -> None:
    """``floor_beyond_share``: a floor pixel read 0.4 m deep among floor readings reads no drop; a lower level does."""
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(evidence={"floor_beyond_share": 0.5}), SETUP)
    n = cue.work.height - cue.row0
    u = cue.work.width // 2
    r0 = cue.r_cross[cue.row0 :, u]
    hb = np.zeros((n, cue.work.width))
    s = int(np.argmin(np.abs(r0 - 2.5)))  # the pixel whose floor crossing is 2.5 m away
    hb[s, u] = -0.4
    out = cue.without_floor_beyond(hb.copy(), hb, cue.row0)
    assert np.isnan(out[s, u]) and np.isfinite(np.delete(out.reshape(-1), s * cue.work.width + u)).all()
    # the same reading with the lower level beyond it (a drop from 2.5 m on) is kept
    hb[: s + 1] = -0.4
    assert np.isfinite(cue.without_floor_beyond(hb.copy(), hb, cue.row0)).all()


@pytest.mark.slow
def test_floor_beyond_keeps_a_curb() -> None:
    """The test must leave a real curb's lower level (textured or featureless) found.

    Seen from 3-5 m the 15 cm lower level reads at the floor's height at some pixels, and those
    veto some lower-level readings nearer to the camera: with the default's other settings the
    textured curb's recall falls from 0.94 to 0.84 and its false cells before the lip from 118
    to 84, the featureless one's from 0.54 to 0.49 (measured; 0.90 / 0.49 with session 5's
    defaults). Counting only the floor readings the lip guard keeps (``floor_beyond_guard``)
    gives most of it back (0.93), but drops most floor readings of a sparsely matched floor and
    with them the false-alarm cut on train (BENCHMARKS.md "Drop-off recall, session 6"): off.
    """
    on = MultiBaselineEvidenceConfig()
    assert on.floor_beyond_share == 0.5 and not on.floor_beyond_guard  # the default has the test on, unguarded
    guarded = MultiBaselineEvidenceConfig(floor_beyond_guard=True)
    recall = {}
    for featureless, least in ((False, 0.7), (True, 0.4)):
        r_off, false_off, far_off = _curb_drive(featureless, MultiBaselineEvidenceConfig(floor_beyond_share=0.0))
        r_on, false_on, far_on = _curb_drive(featureless, on)
        assert r_on >= least and far_on <= far_off and false_on <= false_off, (featureless, r_off, r_on, false_on)
        assert r_on >= r_off - 0.15, (featureless, r_off, r_on)
        recall[featureless] = (r_off, r_on)
    r_guard, _, _ = _curb_drive(False, guarded)
    (r_tex_off, r_tex_on) = recall[False]
    assert r_tex_on < r_guard - 0.05 and r_guard >= r_tex_off - 0.02, (r_tex_off, r_tex_on, r_guard)


def test_confirm_neighbours_lifts_a_single_sweep_cell_next_to_a_confirmed_edge() -> None:
    """``confirm_neighbours``: a single-sweep below-floor cell beside three confirmed ones is lethal."""
    lethal = float(np.log(0.8 / 0.2))
    rng = np.random.default_rng(5)
    cols = WINDOW.cols
    edge = np.array([1000, 1001, 1002])  # three confirmed lower-level cells in a row
    single = 1001 + cols  # the cell next to the middle one (next row): 3 confirmed 8-neighbours
    lone = 3000  # a single-sweep below cell with no confirmed neighbour
    for k, expect in ((0, False), (3, True), (4, False)):
        cue = MultiBaselineSweepCue(
            MultiBaselineSweepConfig(evidence=MultiBaselineEvidenceConfig(confirm_neighbours=k)), SETUP
        )
        for i in range(3):
            flat = np.concatenate([edge, [single, lone]]) if i == 2 else edge
            z = rng.normal(-0.2, 0.01, flat.size)
            cue.update_low(WINDOW, flat, z, np.full(flat.size, 0.02**2))
        cue.band.align(WINDOW)
        cue._llr(WINDOW, np.concatenate([edge, [single, lone]]))
        sent = cue.ledger[HazardClass.DROPOFF].sent.reshape(-1)
        assert (sent[edge] >= lethal).all()
        assert (sent[single] >= lethal) == expect, (k, sent[single])
        assert sent[lone] < lethal, (k, sent[lone])


def test_confirm_pool_sweeps_lifts_an_edge_read_sparsely_but_not_one_sweeps_blob() -> None:
    """``confirm_pool_sweeps``: an edge whose cells are each reached by one sweep, a different one for each
    neighbour, is lethal once its neighbourhood pools three sweeps; one sweep's misread over a whole blob of
    cells, and a lone cell, stay below lethal; off, nothing is lifted; ``confirm_pool_min_range`` lifts
    only cells read from at least that far."""
    lethal = float(np.log(0.8 / 0.2))
    rng = np.random.default_rng(11)
    cols = WINDOW.cols
    edge = np.array([2000, 2001, 2002, 2003, 2004])  # one cell per sweep, side by side
    blob = np.array([5000 + dr * cols + dc for dr in range(3) for dc in range(3)])  # all in one sweep
    lone = 8000
    # the edge's cells lie 4.5-4.6 m from a camera at the odom origin (cell 2000: x 3.025, y -3.375 m)
    cam = np.zeros(2)
    cases = ((0, 1, 0.0, False), (3, 1, 0.0, True), (6, 1, 0.0, False), (5, 2, 0.0, True), (3, 1, 4.0, True))
    for sweeps, radius, min_range, expect in (*cases, (3, 1, 5.0, False)):
        ev = MultiBaselineEvidenceConfig(
            confirm_pool_sweeps=sweeps, confirm_pool_radius=radius, confirm_pool_min_range=min_range
        )
        cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(evidence=ev), SETUP)
        for i, cell in enumerate(edge):
            flat = np.concatenate([[cell], blob, [lone]]) if i == 0 else np.array([cell])
            # a floor reading elsewhere each sweep: the sweep count moves on regardless
            flat = np.concatenate([flat, [9000]])
            z = np.concatenate([rng.normal(-0.25, 0.01, flat.size - 1), [0.0]])
            cue.update_low(WINDOW, flat, z, np.full(flat.size, 0.02**2), odom_xy_cam=cam)
        near = cue.below_sweeps.near.reshape(-1)
        if sweeps > 0:
            assert near[edge].min() > 4.4 and near[edge].max() < 4.7 and np.isinf(near[9000]), near[edge]
        cue.band.align(WINDOW)
        cue._llr(WINDOW, np.concatenate([edge, blob, [lone, 9000]]))
        sent = cue.ledger[HazardClass.DROPOFF].sent.reshape(-1)
        assert (cue.low.n.reshape(-1)[edge] == 1).all()
        # radius 1: the middle three pool three sweeps each (the ends two); radius 2: the middle one pools five
        mid = edge[1:4] if radius == 1 else edge[2:3]
        assert (sent[mid] >= lethal).all() == expect, (sweeps, radius, sent[edge])
        assert (sent[blob] < lethal).all() and sent[lone] < lethal, (sweeps, sent[blob], sent[lone])
        assert sent[9000] <= 0.0
    with pytest.raises(ValueError, match="confirm_pool_radius"):
        MultiBaselineEvidenceConfig(confirm_pool_radius=0)


def test_sweep_mask_pools_distinct_sweeps_of_member_neighbours_like_a_brute_force_count() -> None:
    """``SweepMask.pooled_at`` against a per-cell loop: members only, the window's border, the height tolerance."""
    rng = np.random.default_rng(3)
    win = GridWindow(resolution=0.05, rows=30, cols=40, origin_i=-20, origin_j=-15)
    mask = SweepMask()
    for _ in range(40):  # more sweeps than bits: sweeps 32 apart share one
        mask.mark(win, rng.integers(0, win.rows * win.cols, 60), np.zeros(2))
    mu = rng.normal(-0.2, 0.05, win.shape).astype(np.float32)
    mu[rng.random(win.shape) < 0.2] = np.nan
    members = rng.random(win.shape) < 0.6
    flat = np.arange(win.rows * win.cols)
    for radius, tol in ((1, 0.0), (2, 0.0), (1, 0.04)):
        got = mask.pooled_at(flat, members, radius, mu, tol)
        for f in rng.choice(flat, 150, replace=False):
            r, c = divmod(int(f), win.cols)
            acc = 0
            for rr in range(max(r - radius, 0), min(r + radius + 1, win.rows)):
                for cc in range(max(c - radius, 0), min(c + radius + 1, win.cols)):
                    if members[rr, cc] and (tol <= 0 or abs(float(mu[rr, cc]) - float(mu[r, c])) <= tol):
                        acc |= int(mask.bits[rr, cc])
            assert got[f] == bin(acc).count("1"), (radius, tol, r, c)
    # a cell's least reading range: the camera at the origin, cell (0, 0) centred at (-0.975, -0.725) m
    mask.mark(win, np.array([0, 0]), np.zeros(2))
    assert abs(float(mask.near[0, 0]) - np.hypot(0.975, 0.725)) < 1e-5
    assert mask.count == 41 and int(mask.bits[0, 0]) & (1 << (40 % 32))


def test_camera_planes_fill_the_band_evenly_in_inverse_distance() -> None:
    heights = MultiBaselineSweepConfig().heights
    # off: the configured heights below the camera's clearance, unchanged
    assert camera_planes(heights, 0.81, 0.1, 0.3, 1.1, 0.0) == tuple(h for h in heights if h < 0.71)
    for c, step in ((0.61, 1.0), (0.81, 2.0), (1.0, 1.5), (1.36, 2.0)):
        planes = camera_planes(heights, c, 0.1, 0.3, 1.1, step)
        top = min(1.1, c - 0.1)
        assert bool(np.all(np.diff(planes) > 0))
        assert abs(planes[-1] - top) < 1e-9
        assert set(h for h in heights if h < c - 0.1) <= set(planes)
        # every gap from the highest plane below 0.3 m to the top is at most `step` in q = 1 / (c - h)
        q = 1.0 / (c - np.asarray([h for h in planes if h >= max(h for h in planes if h < 0.3)]))
        assert np.diff(q).max() <= step + 1e-9, (c, np.diff(q))
    # a camera lower than the filled band's start: nothing added
    assert camera_planes(heights, 0.35, 0.1, 0.3, 1.1, 1.0) == tuple(h for h in heights if h < 0.25)


@pytest.mark.parametrize(("camera_height", "top"), [(0.81, 0.66), (0.61, 0.40)])
def test_a_top_just_below_the_camera_is_read_only_with_the_filled_band(camera_height: float, top: float) -> None:
    """Train 1031 (0.66 m tables, 0.81 m camera) and 1003 (0.40 m shelf, 0.61 m camera): the fixed heights
    have no plane above the top, its best plane is the highest one and such a reading is dropped."""
    mounting = Mounting(height=camera_height)
    setup = CueSetup(camera=CAMERA, mounting=mounting, resolution=0.05)
    scene = Scene(hplanes=[HPlane(top, 1.7, 2.7, -0.6, 0.6, texture_seed=3), HPlane(0.0, -1e3, 1e3, texture_seed=1)])
    x_cur = 0.6
    imgs, depth = _keyframe_images(scene, mounting, x_cur)
    btc = mounting.base_T_cam
    read = {}
    for step in (0.0, 2.0):
        cfg = MultiBaselineSweepConfig(band_q_step=step)
        cue = MultiBaselineSweepCue(cfg, setup)
        wc = cue.work
        size = (wc.width, wc.height)
        cur, grad_ok, pairs = _sweep_inputs(imgs, x_cur, (0.15, 0.3, 0.5), cfg, wc, btc)
        vol = multibaseline_sweep(cur, grad_ok, pairs, wc, btc, cue.planes, cue.row0, cfg)
        d = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST).astype(np.float64)
        vs, us = np.mgrid[0 : wc.height, 0 : wc.width].astype(np.float64)
        rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], axis=-1)
        z_true = np.where(d > 0, (rays * d[..., None] @ btc[:3, :3].T + btc[:3, 3])[..., 2], np.nan)[cue.row0 :]
        on_top = np.abs(z_true - top) < 0.01
        assert on_top.sum() > 1000
        h = vol.height[on_top]
        read[step] = h[np.isfinite(h)]
    assert read[0.0].size <= 0.01 * on_top.sum()
    assert read[2.0].size >= 0.04 * on_top.sum(), read[2.0].size
    assert abs(float(np.median(read[2.0])) - top) <= 0.01
    assert np.percentile(np.abs(read[2.0] - top), 90) <= 0.03


def test_filled_band_planes_leave_the_floor_side_readings_as_they_were(
    drive_images: tuple[dict[float, NDArray[np.uint8]], NDArray[np.float32]],
) -> None:
    imgs, depth = drive_images
    base, _ = _sweep_volume_at(imgs, 0.6, (0.15, 0.3, 0.5), MultiBaselineSweepConfig())
    cfg = MultiBaselineSweepConfig(band_q_step=1.0)
    filled, cue = _sweep_volume_at(imgs, 0.6, (0.15, 0.3, 0.5), cfg)
    assert len(cue.planes) > len(MultiBaselineSweepConfig().heights) - 2  # planes were added (0.95, 1.1 skipped)
    extra = base.row0 - filled.row0
    assert extra >= 0
    h0 = base.height
    h1 = filled.height[extra:]
    floor_side = np.isfinite(h0) & (h0 < cfg.band_fill_from)
    assert floor_side.sum() > 1000
    # decided by the configured planes alone: the same readings, bit for bit
    assert np.array_equal(h1[floor_side], h0[floor_side])
    # the table top (0.75 m) is read at least as often and as well
    truth = _true_heights(depth, cue.work, base.row0)
    on_top = np.abs(truth - TABLE[4]) < 0.01
    r0, r1 = h0[on_top], h1[on_top]
    assert np.isfinite(r1).sum() >= np.isfinite(r0).sum()
    assert abs(float(np.nanmedian(r1)) - TABLE[4]) <= 0.02


def test_filled_planes_evaluated_on_the_band_rows_alone_give_the_dense_sweep_bit_for_bit(
    drive_images: tuple[dict[float, NDArray[np.uint8]], NDArray[np.float32]],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The filled planes' costs only on the rows holding a textured band pixel (with the filters' reach) change
    no reading, best plane of a textured pixel or cost a band pixel's decision reads."""
    imgs, _ = drive_images
    cfg = MultiBaselineSweepConfig(band_q_step=1.0)
    runs_seen: list[list[tuple[int, int]]] = []
    real_runs = mbs.row_runs

    def spy(rows: NDArray[np.bool_], reach: int) -> list[tuple[int, int]]:
        out = real_runs(rows, reach)
        runs_seen.append(out)
        return out

    monkeypatch.setattr(mbs, "row_runs", spy)
    sparse, cue = _sweep_volume_at(imgs, 0.6, (0.15, 0.3, 0.5), cfg)
    n_rows = sparse.height.shape[0]
    covered = sum(b - a for a, b in runs_seen[0])
    assert 0 < covered < n_rows  # the scene has rows without a band pixel (the floor near the camera)
    # the dense reference: every row one run
    monkeypatch.setattr(mbs, "row_runs", lambda rows, reach: [(0, rows.size)])
    dense, _ = _sweep_volume_at(imgs, 0.6, (0.15, 0.3, 0.5), cfg)
    assert np.array_equal(sparse.height, dense.height, equal_nan=True)
    assert np.array_equal(sparse.sigma_h, dense.sigma_h, equal_nan=True)
    tex = dense.textured
    assert tex is not None
    assert np.array_equal(sparse.best[tex], dense.best[tex])
    for a, b in runs_seen[0]:
        assert np.array_equal(sparse.cost[:, a:b], dense.cost[:, a:b])
    # outside the runs the filled planes hold no cost (the largest value), the configured planes theirs
    k_fill = [k for k, h in enumerate(cue.planes) if h not in cfg.heights]
    outside = np.ones(n_rows, bool)
    for a, b in runs_seen[0]:
        outside[a:b] = False
    assert k_fill and (sparse.cost[k_fill][:, outside] == np.iinfo(np.uint16).max).all()
    k_cfg = [k for k, h in enumerate(cue.planes) if h in cfg.heights]
    assert np.array_equal(sparse.cost[k_cfg], dense.cost[k_cfg])


def test_row_runs_join_marked_rows_whose_filter_reaches_overlap() -> None:
    rows = np.zeros(40, bool)
    rows[[3, 4, 14, 15, 30]] = True
    # reach 5: rows 4 and 14 have 9 unmarked rows between them (<= 2 x 5): one run; 15 and 30 have 14: two
    assert row_runs(rows, 5) == [(3, 16), (30, 31)]
    assert row_runs(rows, 0) == [(3, 5), (14, 16), (30, 31)]
    assert row_runs(np.zeros(5, bool), 3) == []


def test_filled_planes_are_no_rivals_for_a_floor_pixel() -> None:
    configured = (-0.3, -0.1, 0.0, 0.15, 0.4, 0.63)
    heights = (-0.3, -0.1, 0.0, 0.15, 0.4, 0.5, 0.56, 0.63, 0.67)  # 0.5, 0.56, 0.67 filled in
    # pixel 0: floor, its configured minimum at 0.0 m with a filled plane (0.56 m) matching by chance;
    # pixel 1: a top at 0.66 m, best among the configured planes at the highest one (0.63 m)
    cost = np.array(
        [
            [90, 80],
            [60, 70],
            [20, 60],
            [60, 50],
            [70, 40],
            [70, 30],
            [15, 20],
            [80, 10],
            [90, 5],
        ],
        np.uint16,
    )
    kb, c1, c2, k_lo, k_hi, interior, c1_med = decide_planes(cost, heights, configured, 0.3)
    # the floor pixel is decided by the configured planes: best 0.0 m, rival the configured 0.4 m
    # (70, not the filled 0.56 m at 15), refined between -0.1 and 0.15 m
    assert heights[kb[0]] == 0.0 and c1[0] == 20 and c2[0] == 70
    assert (heights[k_lo[0]], heights[k_hi[0]]) == (-0.1, 0.15) and interior[0]
    # the top by all planes: best the filled 0.67 m (the highest: no refinement, not interior)
    assert heights[kb[1]] == 0.67 and c1[1] == 5 and not interior[1]
    assert list(c1_med) == [20, 10]  # the configured planes' best costs
    # without filled planes: best_and_rival over all of them
    kb_all, c1_all, *_ = decide_planes(cost, heights, heights, 0.3)
    assert heights[kb_all[0]] == 0.56 and c1_all[0] == 15


def test_ray_max_gap_keeps_far_missing_floor_rays_within_the_gap() -> None:
    """The ray stride follows the range: rays at most ray_max_gap apart across the view at the floor crossing."""
    wide = PinholeCamera.from_fov(1280, 720, 85.0)
    cfg = MultiBaselineSweepConfig.model_validate({"evidence": {"ray_stride": 3, "ray_max_gap": 0.05}})
    cue = MultiBaselineSweepCue(cfg, CueSetup(camera=wide, mounting=MOUNTING, resolution=0.05))
    w = cue.work.width
    fx = cue.work.fx  # work px per unit tan angle: neighbouring columns' rays lie r0 / fx apart at range r0
    at = np.arange(3 * w, dtype=np.intp)  # three work rows of accepted points, all columns
    for r0, stride in ((0.8, 3), (1.6, 3), (2.5, 2), (4.0, 1)):
        kept = cue._ray_columns(at, np.full(at.size, r0), 3, 0.05)
        cols = np.flatnonzero(kept[:w])
        gap = int(np.diff(cols).max())
        assert gap == stride, (r0, gap)
        assert gap * r0 / fx <= 0.05 or gap == 1
        # every row keeps the same columns (the stride is by column, not by the order of the points)
        assert np.array_equal(kept[:w], kept[w : 2 * w])
    # a point without a floor crossing (NaN range) keeps its ray
    assert cue._ray_columns(np.array([1], np.intp), np.array([np.nan]), 3, 0.05).all()
    with pytest.raises(ValidationError, match="less than or equal to 1"):
        MultiBaselineEvidenceConfig(ray_max_gap=2.0)
    with pytest.raises(ValidationError, match="greater than or equal to 0"):
        MultiBaselineEvidenceConfig(drop_max_range=-1.0)


def test_texture_threshold_follows_the_light_with_texture_reference_grey() -> None:
    """The texture threshold scales with the work region's mean grey level, bounded below; off by default."""
    off = MultiBaselineSweepCue(MultiBaselineSweepConfig(min_epipolar_gradient=0.25), SETUP)
    cfg = MultiBaselineSweepConfig(min_epipolar_gradient=0.25, texture_reference_grey=64.0, texture_min_scale=0.6)
    cue = MultiBaselineSweepCue(cfg, SETUP)
    h, w = cue.size[1], cue.size[0]
    rng = np.random.default_rng(7)
    for mean, expected in ((128.0, 0.25), (64.0, 0.25), (48.0, 0.25 * 48 / 64), (20.0, 0.25 * 0.6)):
        gray = (mean + rng.normal(0.0, 2.0, (h, w))).astype(np.float32)
        assert cue.texture_threshold(gray) == pytest.approx(expected, rel=0.01), mean
        assert off.texture_threshold(gray) == 0.25
    # only the region of interest counts: a bright sky above row0 does not raise a dim floor's threshold
    gray = np.full((h, w), 20.0, np.float32)
    gray[: cue.row0] = 250.0
    assert cue.texture_threshold(gray) == pytest.approx(0.25 * 0.6)
    with pytest.raises(ValidationError, match="greater than 0"):
        MultiBaselineSweepConfig(texture_min_scale=0.0)


def test_local_std_is_the_box_std_and_separates_a_one_level_staircase_from_a_texture() -> None:
    """``local_std`` is the grey levels' std over the box; a floor whose texture is one 8-bit step (1003's dark
    carpet) stays under 1 grey level, a texture of a few levels does not; the option is validated."""
    rng = np.random.default_rng(11)
    g = rng.integers(0, 40, (30, 24)).astype(np.float32)
    win = (5, 9)
    s = local_std(g, win)
    for v, u in ((10, 7), (15, 12), (20, 16)):
        box = g[v - 4 : v + 5, u - 2 : u + 3]
        assert s[v, u] == pytest.approx(float(box.std()), abs=1e-3)
    # a smooth light ramp quantised to whole grey levels: 13, 13, 13, 14, 14, 14, ... (1-level steps)
    u = np.arange(60, dtype=np.float32)
    stair = np.floor(13.0 + u / 7.0)[None, :].repeat(40, 0).astype(np.float32)
    textured = stair + rng.integers(-3, 4, stair.shape).astype(np.float32)
    assert float(local_std(stair, win)[5:-5, 5:-5].max()) < 1.0
    assert float(np.median(local_std(textured, win))) > 1.0
    assert MultiBaselineSweepConfig().min_local_std == 0.0
    with pytest.raises(ValidationError, match="greater than or equal to 0"):
        MultiBaselineSweepConfig(min_local_std=-1.0)


def test_min_local_std_keeps_a_textured_drop() -> None:
    """The synthetic scene's textures are several grey levels deep: ``min_local_std`` 1 keeps the drop's recall."""
    base = _drop_recall(_drive(MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP), 10.0, 1.2))
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(min_local_std=1.0), SETUP)
    with_std = _drop_recall(_drive(cue, 10.0, 1.2))
    assert with_std[0] >= base[0] - 0.05, (base, with_std)
    assert with_std[1] <= base[1]
    # a threshold above every texture's std leaves nothing
    none = _drive(MultiBaselineSweepCue(MultiBaselineSweepConfig(min_local_std=50.0), SETUP), 10.0, 1.2)
    assert not (none[HazardClass.DROPOFF] > np.log(4.0)).any()


def test_block_gate_drops_a_jpeg_block_grid_texture_and_keeps_a_real_one() -> None:
    """``texture_block`` 8: a texture that is only 8 x 8 blocks of one or two grey levels (a JPEG-flattened dark
    carpet, 1003) passes the epipolar-gradient threshold but has no off-grid gradient; a real texture of the same
    depth keeps most of its gradient; the weights remove the work rows / columns that straddle a block boundary."""
    rng = np.random.default_rng(5)
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(texture_block=8), SETUP)
    assert cue._block_weights is not None
    assert MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP)._block_weights is None
    wx, wy = cue._block_weights
    # 480 -> 240 rows: a block is 4 work rows, the difference of rows 4k+3 / 4k+4 straddles the boundary
    assert [float(v) for v in wy[:8, 0]] == [1, 1, 1, 0, 1, 1, 1, 0]
    # 640 -> 200 columns: a block is 2.5 work columns, 3 of every 5 differences straddle one
    assert float(wx[0].mean()) == pytest.approx(0.4, abs=0.02)
    size = cue.size
    blocks = 13.0 + rng.integers(0, 2, (60, 80)).astype(np.float32)
    grid_src = np.kron(blocks, np.ones((8, 8), np.float32)).astype(np.uint8)
    smooth = cv2.GaussianBlur(rng.normal(0, 1, (480, 640)), (0, 0), 2.0)
    real_src = np.clip(13.0 + 3.0 * smooth, 0, 255).astype(np.uint8)
    refcam_T_cam = make_transform(np.eye(3), np.array([0.0, 0.2, -0.4]))
    thr = 0.15  # the default's texture threshold in a dark room (0.25 x texture_min_scale 0.6)
    for src, blocky in ((grid_src, True), (real_src, False)):
        gray = np.asarray(cv2.resize(src, size, interpolation=cv2.INTER_AREA), np.float32)
        full = epipolar_gradient(gray, cue.work, refcam_T_cam, (5, 7))[10:-10, 10:-10]
        off = off_grid_epipolar_gradient(gray, (wx, wy), cue.work, refcam_T_cam, (5, 7))[10:-10, 10:-10]
        assert float(np.mean(full >= thr)) > 0.3, float(np.mean(full >= thr))
        if blocky:
            assert float(np.mean(off >= thr)) < 0.02, float(np.mean(off >= thr))
        else:
            kept, passed = float(np.mean(off >= thr)), float(np.mean(full >= thr))
            assert kept > 0.8 * passed, (kept, passed)
    # the same block texture with all weights 1 is not gated (the weights are what gates it)
    gray = np.asarray(cv2.resize(grid_src, size, interpolation=cv2.INTER_AREA), np.float32)
    ones = (np.ones_like(wx), np.ones_like(wy))
    assert float(np.mean(off_grid_epipolar_gradient(gray, ones, cue.work, refcam_T_cam, (5, 7)) >= thr)) > 0.5
    w2 = block_grid_weights(np.zeros((2, 2), np.float32), np.zeros((2, 2), np.float32), 8, (1.0, 1.0))
    assert w2[0].shape == (2, 1) and w2[1].shape == (1, 2)
    # 1280x720 -> 200x240: a block is 1.25 work columns (every column difference would straddle one: not gated)
    # and 2.67 work rows (62 % of the row differences straddle one)
    u = np.repeat(np.arange(200, dtype=np.float32)[None, :], 240, 0)
    v = np.repeat(np.arange(240, dtype=np.float32)[:, None], 200, 1)
    s_x, s_y = 200 / 1280, 240 / 720
    hd = block_grid_weights((u + 0.5) / s_x - 0.5, (v + 0.5) / s_y - 0.5, 8, (s_x, s_y))
    assert float(hd[0].min()) == 1.0
    assert float(hd[1].mean()) == pytest.approx(0.38, abs=0.02)
    with pytest.raises(ValidationError, match="greater than or equal to 0"):
        MultiBaselineSweepConfig(texture_block=-1)


def test_glr_drop_test_makes_a_tight_shallow_step_lethal_and_keeps_floor_and_wide_cells() -> None:
    """``drop_test: glr``: a cell read 6 cm low frame after frame (a 6 cm step, reading spread 1 cm) is lethal;

    the tail test needs P(support < -6 cm) >= 0.8, about -8.5 cm with the 3 cm systematic std, and
    does not mark it. A floor cell (spread 2 cm) stays negative under both, and a cell with one
    wide reading at the same height is not lethal under either.
    """
    rng = np.random.default_rng(7)
    lethal = float(np.log(0.8 / 0.2))
    sent = {}
    for test in ("tail", "glr"):
        cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(evidence={"drop_test": test}), SETUP)
        step, floor, wide = 1234, 1500, 1700
        for i in range(6):
            z = np.concatenate([rng.normal(-0.062, 0.01, 4), rng.normal(0.0, 0.02, 4)])
            flat = np.repeat(np.array([step, floor]), [4, 4])
            r = np.full(8, 0.02**2)
            if i == 0:
                flat, z, r = np.append(flat, wide), np.append(z, -0.062), np.append(r, 0.1**2)
            cue.update_low(WINDOW, flat, z, r)
        cue.band.align(WINDOW)
        cue._llr(WINDOW, np.array([step, floor, wide]))
        led = cue.ledger[HazardClass.DROPOFF].sent.reshape(-1)
        sent[test] = (float(led[step]), float(led[floor]), float(led[wide]))
    assert sent["tail"][0] < lethal <= sent["glr"][0], sent
    assert sent["tail"][1] < 0 and sent["glr"][1] < 0, sent
    assert sent["tail"][2] < lethal and sent["glr"][2] < lethal, sent


def test_above_planes_are_even_in_inverse_distance_from_the_camera_clearance_up() -> None:
    c = 0.6
    h_all = np.asarray(above_planes(c, 0.1, 1.2, 1.0))
    assert np.all(np.diff(h_all) > 0)
    h = h_all[h_all <= 1.2 + 1e-9]
    assert h[0] == pytest.approx(0.7) and h[-1] == pytest.approx(1.2)
    q = 1.0 / (c - h)
    gaps = np.diff(q)
    # q = 1 / (c - h) from -10 to -1.667 /m: 9 even steps of at most 1 /m
    assert gaps.size == 9 and np.allclose(gaps, gaps[0]) and gaps[0] <= 1.0
    # guard planes toward the horizon: the same step while q <= -0.25 /m, then q = -0.1 /m (10 m above)
    q_guard = 1.0 / (c - h_all[h.size :])
    assert np.allclose(q_guard, [-1.667 + 0.926, -0.1], atol=1e-3)
    assert above_planes(c, 0.1, 0.7, 1.0) == ()
    assert above_planes(c, 0.1, 0.65, 1.0) == ()


def test_above_top_must_be_within_range() -> None:
    with pytest.raises(ValidationError, match="above_top"):
        MultiBaselineSweepConfig(above_top=-0.1)
    with pytest.raises(ValidationError, match="above_q_step"):
        MultiBaselineSweepConfig(above_q_step=0.0)


def test_an_underside_above_the_camera_is_read_only_with_planes_above_it() -> None:
    """Train 1026 / 1056: tops above a 0.75-0.94 m camera; the sweep's planes all lie below the camera,
    so their undersides, seen on the rows above the horizon, give no reading without ``above_top``."""
    c, top = 0.6, 0.8
    mounting = Mounting(height=c)
    setup = CueSetup(camera=CAMERA, mounting=mounting, resolution=0.05)
    scene = Scene(hplanes=[HPlane(top, 1.7, 2.7, -0.6, 0.6, texture_seed=3), HPlane(0.0, -1e3, 1e3, texture_seed=1)])
    x_cur = 0.6
    imgs, depth = _keyframe_images(scene, mounting, x_cur)
    btc = mounting.base_T_cam
    off = MultiBaselineSweepCue(MultiBaselineSweepConfig(), setup)
    assert off.rows_above == 0 and off.planes_above == ()
    assert all(h < c for h in off.planes)
    cfg = MultiBaselineSweepConfig(above_top=1.2)
    cue = MultiBaselineSweepCue(cfg, setup)
    assert cue.rows_above > 0 and cue.planes_above[0] > c
    wc = cue.work
    size = (wc.width, wc.height)
    cur, grad_ok, pairs = _sweep_inputs(imgs, x_cur, (0.15, 0.3, 0.5), cfg, wc, btc)
    d = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST).astype(np.float64)
    vs, us = np.mgrid[0 : wc.height, 0 : wc.width].astype(np.float64)
    rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], axis=-1)
    z_true = np.where(d > 0, (rays * d[..., None] @ btc[:3, :3].T + btc[:3, 3])[..., 2], np.nan)
    on_top = np.abs(z_true - top) < 0.01
    assert on_top.sum() > 1000
    # every underside pixel lies above the horizon, in the rows the planes above are swept on
    assert not on_top[cue.rows_above :].any()
    below = multibaseline_sweep(cur, grad_ok, pairs, wc, btc, off.planes, off.row0, cfg)
    assert not np.isfinite(below.height[on_top[off.row0 :]]).any()
    vol = multibaseline_sweep(cur, grad_ok, pairs, wc, btc, cue.planes_above, 0, cfg, cue.rows_above, cue.planes_above)
    assert vol.height.shape == (cue.rows_above, wc.width)
    h = vol.height[on_top[: cue.rows_above]]
    h = h[np.isfinite(h)]
    assert h.size >= 0.3 * on_top.sum(), h.size
    assert abs(float(np.median(h)) - top) <= 0.01
    assert np.percentile(np.abs(h - top), 90) <= 0.03


@pytest.mark.slow
def test_drive_marks_an_underside_above_the_camera_and_leaves_the_drop_off_as_it_was() -> None:
    """The table top of the drive scene (0.75 m) above a 0.6 m camera: overhang cells on it only with
    the planes above the camera; the drop-off evidence the same bit for bit."""
    mounting = Mounting(height=0.6)
    setup = CueSetup(camera=CAMERA, mounting=mounting, resolution=0.05)
    xs, ys = WINDOW.centers()
    x0, x1, y0, y1, _ = TABLE
    in_table = (xs >= x0 - 0.05) & (xs <= x1 + 0.05) & (ys >= y0 - 0.05) & (ys <= y1 + 0.05)
    totals = {}
    for top in (0.0, 1.2):
        cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(above_top=top, above_footprint_sigma=0.4), setup)
        totals[top] = drive_straight(cue, _scene(), CAMERA, mounting, WINDOW, 10.0, 1.2, 0.7, np.float32)
    off, on = (totals[t][HazardClass.OVERHANG] > np.log(4.0) for t in (0.0, 1.2))
    assert off.sum() == 0
    assert on[in_table].sum() >= 0.25 * in_table.sum(), on[in_table].sum()
    assert on[~in_table].sum() <= 0.1 * on[in_table].sum()
    assert np.array_equal(totals[0.0][HazardClass.DROPOFF], totals[1.2][HazardClass.DROPOFF])
