"""Surface geometry of depth grids (floor plane, ramps, grazing horizontal surfaces) and the oracle that uses it."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.cues.base import HazardClass
from monohazard.cues.depth_oracle import DepthOracleConfig, DepthOracleCue
from monohazard.cues.depth_surfaces import (
    SupportMemory,
    fit_floor_plane,
    heights_above_plane,
    horizontal_fill,
    plane_from_odom,
    plane_to_odom,
    ramp_support,
)
from monohazard.geometry.transforms import make_transform, rot_y, rot_z
from monohazard.grids.window import GridWindow
from tests.cues.synth import HPlane, Scene, VPlane, frame_pair_context

O = HazardClass.OVERHANG
D = HazardClass.DROPOFF


def _column(profile, cam_h: float = 1.0, n: int = 120, el_min: float = -40.0, el_max: float = -2.0) -> np.ndarray:
    """One image column as a (n, 1, 3) base grid: rays from (0, 0, cam_h) down the x axis hitting z = profile(x).

    Row 0 is the shallowest ray (farthest), like an image. Solved by marching each ray.
    """
    pts = np.full((n, 1, 3), np.nan)
    for i, el in enumerate(np.linspace(el_max, el_min, n)):
        d = np.array([np.cos(np.radians(el)), 0.0, np.sin(np.radians(el))])
        s = np.arange(0.0, 12.0, 0.0005)
        P = s[:, None] * d + np.array([0.0, 0.0, cam_h])
        hit = np.flatnonzero(P[:, 2] <= profile(P[:, 0]))
        if len(hit):
            pts[i, 0] = P[hit[0]]
    return pts


def _ramp(angle_deg: float, x0: float = 2.0, rise: float | None = None):
    t = np.tan(np.radians(angle_deg))

    def z(x: np.ndarray) -> np.ndarray:
        h = np.clip((x - x0) * t, min(0.0, -abs(rise or 9.0)), abs(rise or 9.0))
        return np.where(x < x0, 0.0, h)

    return z


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_floor_plane_fit_recovers_a_nodding_camera(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pitch = np.radians(rng.uniform(-0.8, 0.8))
    off = rng.uniform(-0.015, 0.015)
    xy = np.column_stack([rng.uniform(0.6, 4.0, 3000), rng.uniform(-1.5, 1.5, 3000)])
    # floor seen from a base pitched by `pitch` and bobbed by `off`: z = -tan(pitch) x + off
    floor = np.column_stack([xy, -np.tan(pitch) * xy[:, 0] + off + rng.normal(0, 0.002, 3000)])
    table = np.column_stack([rng.uniform(2.0, 2.6, 400), rng.uniform(-0.3, 0.3, 400), np.full(400, 0.72)])
    plane = fit_floor_plane(np.vstack([floor, table]), max_range=3.0, max_tilt_deg=1.5, max_offset=0.03)
    assert plane is not None
    h = heights_above_plane(floor, plane)
    assert np.percentile(np.abs(h), 95) < 0.006
    assert abs(np.median(heights_above_plane(table, plane)) - (0.72 + np.tan(pitch) * 2.3 - off)) < 0.01


def test_floor_plane_fit_refuses_a_lower_floor_filling_the_view() -> None:
    rng = np.random.default_rng(3)
    lower = np.column_stack([rng.uniform(0.6, 3.0, 2000), rng.uniform(-1, 1, 2000), np.full(2000, -0.035)])
    assert fit_floor_plane(lower, max_range=3.0, max_tilt_deg=1.5, max_offset=0.03) is None
    assert fit_floor_plane(lower[:50] * [1, 1, 0], max_range=3.0, max_tilt_deg=1.5, max_offset=0.03) is None


def test_plane_round_trip_through_odom() -> None:
    rng = np.random.default_rng(4)
    plane = np.array([0.01, -0.004, 0.012])
    odom_T_base = make_transform(rot_z(rng.uniform(-3, 3)) @ rot_y(0.01), rng.uniform(-2, 2, 3))
    back = plane_from_odom(*plane_to_odom(plane, odom_T_base), odom_T_base)
    assert back is not None and np.allclose(back, plane, atol=1e-9)


@pytest.mark.parametrize(
    ("profile", "is_floor_beyond"),
    [
        (_ramp(6.0, rise=0.12), True),  # gentle ramp up, then a plateau
        (_ramp(-4.0, rise=0.09), True),  # gentle ramp down
        (_ramp(14.0, rise=0.12), False),  # too steep: not a ramp
        (lambda x: np.where(x < 2.0, 0.0, -0.08), False),  # 8 cm curb down
    ],
)
def test_slope_test_makes_gentle_ramps_floor_and_nothing_else(profile, is_floor_beyond: bool) -> None:
    g = _column(profile)
    h = g[..., 2]
    s = ramp_support(g, h, np.array([0.0, 0.0, 1.0]), floor_tolerance=0.05, max_slope_deg=8.0, max_step=0.04)
    beyond = np.isfinite(h) & (g[..., 0] > 2.0) & (np.abs(h) >= 0.05) & (g[..., 0] < 6.0)
    assert beyond.sum() >= 3
    if is_floor_beyond:
        assert s[beyond].all()
    else:
        assert not s[beyond].any()


def test_support_memory_seeds_a_ramp_whose_foot_is_out_of_view() -> None:
    window = GridWindow(0.05, 100, 100, -50, -50)
    mem = SupportMemory()
    xy = np.array([[1.0, 0.0], [1.5, 0.0], [9.0, 9.0]])
    flat, h = mem.lookup(window, np.eye(4), xy)
    assert flat[2] == -1 and np.isnan(h).all()
    mem.store(flat, np.array([0.06, 0.08, 0.0]))
    # the robot moves 0.5 m forward: the window follows, the remembered heights stay in place
    T = make_transform(np.eye(3), [0.5, 0.0, 0.0])
    _, h2 = mem.lookup(window.centered_on(0.5, 0.0), T, np.array([[0.5, 0.0], [1.0, 0.0]]))
    assert np.allclose(h2, [0.06, 0.08])


def test_horizontal_fill_covers_a_grazing_table_top_but_not_an_occlusion_edge() -> None:
    # table top at 0.85 m from x = 2.0 to 3.0, wall behind it at x = 3.4; camera at 1.0 m
    def profile(x: np.ndarray) -> np.ndarray:
        return np.where((x >= 2.0) & (x < 3.0), 0.85, np.where(x >= 3.4, 5.0, 0.0))

    g = _column(profile, n=60)
    h = g[..., 2]
    band = np.isfinite(h) & (h > 0.05) & (h < 1.6)
    pts, src = horizontal_fill(g, h, band, np.array([0.0, 0.0, 1.0]), height_tolerance=0.02, max_gap=1.0, spacing=0.025)
    assert len(pts) > 0 and len(src) == len(pts)
    assert np.all((pts[:, 0] >= 1.99) & (pts[:, 0] <= 3.01)) and np.allclose(pts[:, 2], 0.85, atol=0.005)
    top = g[np.isclose(h, 0.85, atol=0.002)][:, 0]
    cells = np.unique(np.floor(np.concatenate([top, pts[:, 0]]) / 0.05))
    cells_points_only = np.unique(np.floor(top / 0.05))
    assert len(cells) >= 0.9 * (top.max() - top.min()) / 0.05 > len(cells_points_only)


def _oracle_overhang(scene: Scene, **params: object) -> tuple[np.ndarray, np.ndarray, GridWindow]:
    ctx, setup = frame_pair_context(scene, step=0.05, x0=0.0)
    cue = DepthOracleCue(DepthOracleConfig(**params), setup)  # type: ignore[arg-type]
    obs = cue.observe(ctx)
    assert obs is not None
    return obs.llr[O], obs.llr[D], ctx.window


def _cells(window: GridWindow, x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
    r0, c0, _ = window.cell_of(np.array([[x0, y0]]))
    r1, c1, _ = window.cell_of(np.array([[x1, y1]]))
    return slice(int(r0[0]), int(r1[0])), slice(int(c0[0]), int(c1[0]))


def test_oracle_marks_a_grazing_table_top_across_its_footprint() -> None:
    # camera 1.0 m high, 20 deg down; table top 20 cm below it, 1.6-2.6 m ahead: 4 sample rows
    scene = Scene(hplanes=[HPlane(0.0), HPlane(0.80, 1.6, 2.6, -0.4, 0.4)])
    llr, _, win = _oracle_overhang(scene)
    rows, cols = _cells(win, 1.65, 2.55, -0.35, 0.35)
    covered = float(np.mean(llr[rows, cols] > 0.3))
    llr_off, _, _ = _oracle_overhang(scene, fill_max_gap=0.0)
    covered_off = float(np.mean(llr_off[rows, cols] > 0.3))
    assert covered > 0.7 and covered > covered_off + 0.3, (covered, covered_off)


def test_oracle_treats_a_gentle_ramp_as_floor() -> None:
    # a ramp up at ~5 deg made of 5 mm steps (as the scene generator builds it), to a 9 cm plateau
    steps = [HPlane(0.0)] + [HPlane(0.005 * (k + 1), 2.0 + 0.005 * k / np.tan(np.radians(5.0))) for k in range(18)]
    llr_o, llr_d, win = _oracle_overhang(Scene(hplanes=steps))
    rows, cols = _cells(win, 2.0, 2.95, -1.0, 1.0)
    assert not np.any(llr_o[rows, cols] > 0) and not np.any(llr_d[rows, cols] > 0)
    # the slope test alone keeps it off the overhang layer: without it (and without the standing test,
    # which also sees the ramp rise from the floor at its own footprint) the ramp is overhang
    llr_ramp_only, _, _ = _oracle_overhang(Scene(hplanes=steps), standing_margin=0.0)
    assert not np.any(llr_ramp_only[rows, cols] > 0)
    llr_off, _, _ = _oracle_overhang(Scene(hplanes=steps), ramp_max_slope_deg=0.0, standing_margin=0.0)
    assert np.count_nonzero(llr_off[rows, cols] > 0) > 50


def test_oracle_gives_no_overhang_to_a_wall_standing_on_the_floor() -> None:
    wall = Scene(hplanes=[HPlane(0.0)], vplanes=[VPlane(2.5)])
    llr, _, win = _oracle_overhang(wall)
    rows, cols = _cells(win, 2.3, 2.6, -1.0, 1.0)
    assert not np.any(llr[rows, cols] > 0)
    llr_off, _, _ = _oracle_overhang(wall, standing_margin=0.0)
    assert np.count_nonzero(llr_off[rows, cols] > 0) > 10
