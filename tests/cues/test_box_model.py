"""Tests of the box-model cue on drawn box rooms with known boundary lines."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.cues.base import CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.box_model import BoxModelConfig, BoxModelCue, RoomLayout, best_fit_lines, remove_outliers
from monohazard.cues.registry import CueRegistry
from monohazard.frame import Frame
from monohazard.geometry.camera import ground_points
from monohazard.grids.window import GridWindow
from tests.cues.synth import default_rig

H, W = 480, 640


def _room(seed: int, v_left: float, v_right: float, clutter: bool = False) -> np.ndarray:
    """Wall above the line (v_left at u=0 .. v_right at u=639), floor below, noise and a picture frame."""
    rng = np.random.default_rng(seed)
    img = np.zeros((H, W, 3), np.float64)
    vv, uu = np.mgrid[0:H, 0:W]
    line = v_left + (v_right - v_left) * uu / (W - 1)
    img[:] = (180, 200, 210)
    img[vv > line] = (60, 80, 120)
    img += rng.normal(0, 4, img.shape)
    out = np.clip(img, 0, 255).astype(np.uint8)
    if clutter:
        cv2.circle(out, (150, 120), 30, (40, 40, 200), 2)  # curved: must be removed
        cv2.circle(out, (500, 90), 3, (0, 0, 0), -1)  # small blob: removed
    return cv2.GaussianBlur(out, (0, 0), 1.0)


def _setup() -> CueSetup:
    cam, mounting = default_rig()
    return CueSetup(camera=cam, mounting=mounting, resolution=0.05)


@pytest.mark.parametrize(("seed", "v_left", "v_right"), [(0, 300, 280), (1, 330, 330), (2, 270, 310)])
def test_boundary_found_within_a_few_pixels(seed: int, v_left: float, v_right: float) -> None:
    cue = BoxModelCue(BoxModelConfig(), _setup())
    lay = cue.layout(_room(seed, v_left, v_right, clutter=True))
    assert lay.floor_lines, "no floor/wall boundary found"
    u = lay.boundary_uv[:, 0]
    expected = v_left + (v_right - v_left) * u / (W - 1)
    assert np.max(np.abs(lay.boundary_uv[:, 1] - expected)) < 3.0  # full-resolution pixels
    assert lay.confidence > 0.8
    # metric: the wall distance equals the floor distance of the true boundary
    P, ok = ground_points(cue.setup.camera, cue.setup.base_T_cam, np.column_stack([u, expected]))
    true_d = np.hypot(P[:, 0] - cue.setup.base_T_cam[0, 3], P[:, 1] - cue.setup.base_T_cam[1, 3])
    assert np.all(ok)
    assert np.allclose(lay.wall_distance, true_d, rtol=0.08)
    # the box depth is finite on floor and walls and grows towards the boundary on the floor
    col = lay.depth[:, 80]
    assert np.all(np.isfinite(col))
    below = col[lay.floor_mask[:, 80]]
    assert np.all(np.diff(below) <= 1e-6)


def test_outlier_removal_drops_curves_and_blobs() -> None:
    img = np.zeros((120, 160), bool)
    img[60, 10:150] = True  # straight line
    cv2.circle(img.view(np.uint8), (40, 30), 12, 1, 1)  # curve
    img[5:8, 100:103] = True  # 9-pixel blob
    kept = remove_outliers(img, 10, 30, 1.5)
    assert kept[60, 10:150].all()
    assert not kept[5:8, 100:103].any()
    assert kept[15:45, 25:55].sum() < 0.3 * img[15:45, 25:55].sum()


def test_line_search_removes_found_lines() -> None:
    img = np.zeros((120, 160), bool)
    uu = np.arange(160)
    img[np.round(80 - 0.2 * uu).astype(int), uu] = True
    img[30:110, 40] = True
    lines = best_fit_lines(img, BoxModelConfig())
    assert len(lines) == 2
    slopes = sorted(
        abs(float(ln.direction[1] / ln.direction[0])) if abs(ln.direction[0]) > 1e-6 else 1e9 for ln in lines
    )
    assert abs(slopes[0] - 0.2) < 0.02 and slopes[1] > 20


def _ctx(img: np.ndarray) -> FrameContext:
    frame = Frame(index=0, stamp=0.0, image=img, gray=cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
    window = GridWindow(0.05, 120, 120, 0, 0).centered_on(0.0, 0.0)
    return FrameContext(frame=frame, prev_frame=None, motion=None, window=window, odom_T_base=np.eye(4))


def test_observe_shapes_shared_layout_and_every_n() -> None:
    cue = BoxModelCue(BoxModelConfig(every_n_frames=3, dropoff_llr=0.6, floor_llr=-0.1), _setup())
    img = _room(0, 300, 280)
    ctx = _ctx(img)
    obs = cue.observe(ctx)
    assert isinstance(obs, CueObservation)
    assert obs.llr[HazardClass.DROPOFF].shape == ctx.window.shape
    assert obs.llr[HazardClass.DROPOFF].dtype == np.float32
    assert obs.observed[HazardClass.DROPOFF].any()
    # the floor reaches the wall: evidence against drop-offs only
    assert float(obs.llr[HazardClass.DROPOFF].max()) <= 0.0
    lay = ctx.products.get(RoomLayout)
    assert isinstance(lay, RoomLayout)
    ctx2 = _ctx(img)
    assert cue.observe(ctx2) is None
    assert ctx2.products.get(RoomLayout) is lay


def test_floor_that_stops_is_a_dropoff_candidate() -> None:
    img = _room(4, 300, 300)
    # a dark gap (the floor ends at row 380; beyond it: something that is neither floor nor wall)
    img[330:380, 200:440] = (20, 20, 20)
    cue = BoxModelCue(BoxModelConfig(dropoff_llr=0.6, floor_llr=-0.1), _setup())
    ctx = _ctx(img)
    obs = cue.observe(ctx)
    assert obs is not None
    d = obs.llr[HazardClass.DROPOFF]
    assert float(d.max()) > 0.3
    xc, yc = ctx.window.centers()
    P, _ = ground_points(cue.setup.camera, cue.setup.base_T_cam, np.array([[320.0, 381.0]]))
    hit = d > 0.3
    assert np.min(np.hypot(xc[hit] - P[0, 0], yc[hit] - P[0, 1])) < 0.15


def test_config_errors_and_registry() -> None:
    with pytest.raises(ValidationError, match="every_n_frames"):
        BoxModelConfig(every_n_frames=0)
    with pytest.raises(ValidationError, match="max_floor_slope_deg"):
        BoxModelConfig(max_floor_slope_deg=95)
    with pytest.raises(ValidationError, match="extra"):
        BoxModelConfig(slopes=240)  # type: ignore[call-arg]
    reg = CueRegistry()
    reg.load_builtins()
    assert reg.get("box_model") is BoxModelCue
