"""The sweep's slope and overhang tests: ramps are support, a table top is overhang, a box is not."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from pydantic import ValidationError

from monohazard.cues.base import CueSetup, HazardClass
from monohazard.cues.multibaseline_sweep import MultiBaselineSweepConfig, MultiBaselineSweepCue, SpareMemory
from monohazard.cues.sweep_surfaces import (
    SweepSurfacesConfig,
    blob_slopes,
    blob_spreads,
    blob_widths,
    carve_band,
    footprint_range,
    local_floor_reference,
    overhang_readings,
    slope_support,
    wide_band_readings,
)
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert, make_transform
from monohazard.grids.height_filter import HeightFilter
from monohazard.grids.window import GridWindow
from tests.cues.synth import HPlane, Scene, VPlane, drive_straight

FloatArray = NDArray[np.float64]
CAM_H = 1.0
TAU = 0.06
CFG = SweepSurfacesConfig()


def _column(kind: str, n_rows: int = 160, n_cols: int = 40, seed: int = 0) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Heights (m), stds (m) and footprint ranges (m) of a 2D ray cast per image row (row 0 = farthest).

    Rays from a camera ``CAM_H`` above the floor at depression angles spread so that the floor
    footprints span 1.5-4.5 m; every column is the same scene with its own seeded noise (2 cm).
    """
    rng = np.random.default_rng(seed)
    r_floor = np.linspace(4.5, 1.5, n_rows)
    tan_a = CAM_H / r_floor  # ray: z = CAM_H - r tan_a
    h = np.zeros(n_rows)
    r = r_floor.copy()
    if kind in ("ramp_down", "ramp_up"):
        # ramp from r = 2 m at +-5 deg: z = k (r - 2); the ray meets it at CAM_H - r t = k (r - 2)
        k = np.tan(np.radians(5.0)) * (1.0 if kind == "ramp_up" else -1.0)
        rr = (CAM_H + 2.0 * k) / (tan_a + k)
        on = rr > 2.0
        r = np.where(on, rr, r_floor)
        h = np.where(on, k * (rr - 2.0), 0.0)
    elif kind.startswith("drop"):
        depth = float(kind.split("_")[1])
        # floor up to the lip at 3 m, the lower level beyond (the stretch behind the lip is occluded)
        rr = (CAM_H + depth) / tan_a
        lower = r_floor > 3.0
        r = np.where(lower, rr, r_floor)
        h = np.where(lower, -depth, 0.0)
    h_cols = h[:, None] + rng.normal(0.0, 0.02, (n_rows, n_cols))
    r_cols = np.repeat(r[:, None], n_cols, axis=1)
    return h_cols, np.full((n_rows, n_cols), 0.02), r_cols


@pytest.mark.parametrize("kind", ["ramp_down", "ramp_up"])
def test_a_gentle_ramp_from_the_floor_is_support(kind: str) -> None:
    h, _s, r = _column(kind)
    sup = slope_support(h, r, floor_tolerance=TAU, config=CFG)
    # the ramp's readings within max_ramp_height (0.1 m) of the floor
    off_floor = (np.abs(h) > TAU) & (np.abs(h) <= CFG.max_ramp_height)
    assert off_floor.sum() > 300
    # most readings off the floor tolerance are found to be on the ramp (noise: 2 cm per reading)
    assert sup[off_floor].mean() >= 0.7, sup[off_floor].mean()


@pytest.mark.parametrize(("depth", "most"), [(0.1, 0.2), (0.15, 0.05), (0.3, 0.0)])
def test_a_drop_edge_is_outside_the_slope_cone_behind_its_lip(depth: float, most: float) -> None:
    h, _s, r = _column(f"drop_{depth}")
    sup = slope_support(h, r, floor_tolerance=TAU, config=CFG)
    # the lower level is seen from r_lip (c + d) / c on; the drop-off band is the first 0.3 m behind the lip
    r_vis = 3.0 * (CAM_H + depth) / CAM_H
    lower = r > r_vis - 1e-9
    near_lip = lower & (r < r_vis + 0.2)
    assert near_lip.sum() > 200
    # (a 10 cm drop is within 2 cm noise of 8 deg over the occluded stretch: some readings pass)
    assert sup[near_lip].mean() <= most, sup[near_lip].mean()
    # the floor before the lip stays support
    assert sup[~lower & (np.abs(h) <= TAU)].all()


def test_slope_test_off_and_empty_inputs() -> None:
    h, _s, r = _column("ramp_down")
    off = SweepSurfacesConfig(max_slope_deg=0.0)
    # off: the floor readings only
    assert np.array_equal(slope_support(h, r, floor_tolerance=TAU, config=off), np.abs(h) <= TAU)
    nan = np.full((5, 3), np.nan)
    assert not slope_support(nan, nan, floor_tolerance=TAU, config=CFG).any()


def test_the_step_test_keeps_a_shallow_drops_flat_lower_level_out_of_the_ramp_cone() -> None:
    # a 7 cm drop: past (d - anchor_noise) / tan(8 deg) = 0.4 m behind the lip the lower level lies inside the
    # cone from the floor before the lip (the default calls most of it ramp: the test can fail)
    h, _s, r = _column("drop_0.07")
    r_vis = 3.0 * (CAM_H + 0.07) / CAM_H
    far = (r >= r_vis + 0.2) & (r < r_vis + 1.0) & (h < -TAU)
    assert far.sum() > 800
    assert slope_support(h, r, floor_tolerance=TAU, config=CFG)[far].mean() >= 0.7
    # the readings between it and the floor are flat where a ramp would descend: a step, not support
    step = SweepSurfacesConfig(step_readings=16)
    sup = slope_support(h, r, floor_tolerance=TAU, config=step)
    assert sup[far].mean() <= 0.5, sup[far].mean()
    # the floor stays support, and a 5 deg ramp down mostly stays a ramp (2 cm noise per reading)
    assert sup[np.abs(h) <= TAU].all()
    hr, _s, rr = _column("ramp_down")
    off_floor = (np.abs(hr) > TAU) & (np.abs(hr) <= CFG.max_ramp_height)
    assert slope_support(hr, rr, floor_tolerance=TAU, config=step)[off_floor].mean() >= 0.6
    # an up-ramp's readings are above the floor: never a step down
    hu, _s, ru = _column("ramp_up")
    up = (np.abs(hu) > TAU) & (np.abs(hu) <= CFG.max_ramp_height)
    assert np.array_equal(
        slope_support(hu, ru, floor_tolerance=TAU, config=step)[up],
        slope_support(hu, ru, floor_tolerance=TAU, config=CFG)[up],
    )


def test_local_floor_reference_measures_a_low_reading_from_the_floor_next_to_it() -> None:
    # one column: floor read 1.5 cm high (the floor plane's tilt at range) on rows 20-39, a lower level read at
    # -5 cm on rows 0-14 (0.3-0.8 m farther), a second column with no floor at all
    n = 40
    h = np.full((n, 2), np.nan)
    r = np.repeat(np.linspace(3.0, 1.5, n)[:, None], 2, axis=1)
    h[20:, 0] = 0.015
    h[:15, 0] = -0.05
    h[:15, 1] = -0.05
    out = local_floor_reference(h, r, below=0.03, max_gap=0.5, config=CFG)
    gap = r[:15, 0] - r[20, 0]
    near = gap <= 0.5
    assert near.sum() >= 5 and (~near).sum() >= 1
    # h' = h - h_a within max_gap of the anchor; unchanged beyond it, on the floor and without an anchor
    np.testing.assert_allclose(out[:15, 0][near], -0.065, atol=1e-6)
    np.testing.assert_array_equal(out[:15, 0][~near], -0.05)
    np.testing.assert_array_equal(out[20:, 0], 0.015)
    np.testing.assert_array_equal(out[:, 1], h[:, 1])
    assert np.isnan(out[15:20]).all()


def test_footprint_range_of_a_ray() -> None:
    # a ray 45 deg down from 1 m meets z = 0.25 at 0.75 m, whatever its horizontal direction
    D = np.array([[[0.6, 0.8, -1.0]]]) / np.sqrt(2.0)
    r = footprint_range(np.array([[0.25]]), D[..., 2], np.hypot(D[..., 0], D[..., 1]), 1.0)
    assert r[0, 0] == pytest.approx(0.75)


def _cast(
    surfaces: list[tuple[float, float, float]], faces: list[tuple[float, float]]
) -> tuple[FloatArray, FloatArray]:
    """One image column of exact readings: heights and ranges per row (row 0 = farthest).

    ``surfaces`` are horizontal (z, r0, r1); ``faces`` vertical (r, top) rising from the floor.
    """
    r_floor = np.linspace(15.0, 1.5, 300)
    tan_a = CAM_H / r_floor
    best_r = r_floor.copy()
    best_h = np.zeros_like(r_floor)
    for z, r0, r1 in surfaces:
        rr = (CAM_H - z) / tan_a
        hit = (rr >= r0) & (rr <= r1) & (rr < best_r)
        best_r, best_h = np.where(hit, rr, best_r), np.where(hit, z, best_h)
    for rf, top in faces:
        zz = CAM_H - rf * tan_a
        hit = (zz >= 0) & (zz <= top) & (rf < best_r)
        best_r, best_h = np.where(hit, rf, best_r), np.where(hit, zz, best_h)
    return best_h[:, None], best_r[:, None]


def _overhang(h: FloatArray, r: FloatArray) -> NDArray[np.bool_]:
    acc = np.isfinite(h)
    return overhang_readings(
        acc,
        h[acc],
        r[acc],
        np.full(int(acc.sum()), 0.02),
        floor_tolerance=TAU,
        standing_margin=0.12,
        band_max=1.6,
        max_range=4.0,
        max_footprint_sigma=0.2,
        config=CFG,
    )


def test_a_table_top_is_overhang_and_a_box_is_not() -> None:
    # a thin table top at 0.7 m over 2.6-3.4 m: the floor seen below it in the image lies under it
    h, r = _cast([(0.7, 2.6, 3.4)], [])
    over = _overhang(h, r)
    top = np.abs(h[:, 0] - 0.7) < 1e-9
    assert top.sum() >= 5
    assert over[top].all()
    assert not over[~top].any()
    # a box 0.5 m high at 2.6-3.0 m: its front face meets the floor at its own footprint
    h, r = _cast([(0.5, 2.6, 3.0)], [(2.6, 0.5)])
    assert not _overhang(h, r).any()
    # a shelf board at 0.25 m (below min_height) is not an overhang reading of the sweep
    h, r = _cast([(0.25, 2.6, 3.4)], [])
    assert not _overhang(h, r).any()


def _image_rays(n_rows: int = 60, n_cols: int = 200, fx: float = 150.0) -> FloatArray:
    """Base-frame rays (rows, w, 3) of a level camera looking along +x (y to the left, z up)."""
    v, u = np.mgrid[0:n_rows, 0:n_cols].astype(np.float64)
    return np.stack([np.ones_like(u), -(u - n_cols / 2) / fx, -(v + 10.0) / fx], axis=-1)


def _blob(img: FloatArray, az: FloatArray, w: float, c: float, r: float, rows: slice, rng: np.random.Generator) -> None:
    """Mark (with footprint range r, m) a sparse (60 %) blob of readings of a surface w m wide across the view.

    The surface spans azimuths ``c +- w / (2 r)`` (rad): an arc of length w at range r.
    """
    m = np.abs(az - c) <= w / (2 * r)
    m[: rows.start] = False
    m[rows.stop :] = False
    m &= rng.random(m.shape) < 0.6
    img[m] = r


def test_blob_widths_measure_a_stool_a_table_and_keep_a_stool_before_a_wall_apart() -> None:
    rng = np.random.default_rng(3)
    rays = _image_rays()
    az = np.arctan2(rays[..., 1], rays[..., 0])
    r_img = np.full(rays.shape[:2], np.nan)
    _blob(r_img, az, 0.34, 0.2, 2.0, slice(20, 30), rng)  # a stool seat 0.34 m wide at 2 m, left
    _blob(r_img, az, 1.0, -0.35, 2.0, slice(20, 30), rng)  # a table top 1.0 m wide at 2 m, right
    _blob(r_img, az, 1.0, 0.2, 3.2, slice(30, 34), rng)  # a wall band behind the stool, touching it
    band = np.isfinite(r_img)
    width, share = blob_widths(band, np.nan_to_num(r_img), az, 5, 0.5)
    stool = band & (np.abs(r_img - 2.0) < 1e-9) & (az > 0)
    table = band & (np.abs(r_img - 2.0) < 1e-9) & (az < 0)
    wall = band & (np.abs(r_img - 3.2) < 1e-9)
    assert stool.sum() > 50 and table.sum() > 200 and wall.sum() > 50
    # W = (max az - min az) * mean r: the surfaces' widths, to the sparse sampling's few cm
    assert np.all(np.abs(width[stool] - 0.34) < 0.05)
    assert np.all(np.abs(width[table] - 1.0) < 0.05)
    assert np.all(np.abs(width[wall] - 1.0) < 0.05)
    assert np.all(width[~band] == 0)
    assert np.all(share[band] == 1.0)
    # only the wide blobs' readings stay band evidence
    acc = band | (rng.random(band.shape) < 0.2)
    is_band = band[acc]
    z = np.where(band, 0.6, 0.3)[acc]  # the others are neither floor nor band
    r_fp = np.nan_to_num(r_img, nan=1.0)[acc]
    kept = np.zeros(band.shape, bool)
    wide = SweepSurfacesConfig(min_band_width=0.55)
    kept[acc] = wide_band_readings(acc, is_band, z, r_fp, rays, floor_tolerance=TAU, config=wide)
    assert np.array_equal(kept, table | wall)
    # off (0): every band reading stays
    assert np.array_equal(wide_band_readings(acc, is_band, z, r_fp, rays, floor_tolerance=TAU, config=CFG), is_band)


def test_footprint_grid_blobs_join_a_sparse_table_top_and_keep_a_stool_narrow() -> None:
    # a 1.2 m top seen from above over 2.6 -> 1.7 m (rows 10-40), read at 3 % of its pixels (the
    # footprint-sigma test keeps few: train 1051, standard table_1), and a dense stool seat 0.34 m wide at 1 m
    rng = np.random.default_rng(11)
    rays = _image_rays()
    az = np.arctan2(rays[..., 1], rays[..., 0])
    rows = np.arange(az.shape[0])[:, None]
    r_top = np.broadcast_to(2.6 - 0.03 * (rows - 10), az.shape)
    top = (rows >= 10) & (rows < 40) & (np.abs(az + 0.2) <= 0.6 / r_top) & (rng.random(az.shape) < 0.03)
    stool = (rows >= 50) & (rows < 56) & (np.abs(az - 0.3) <= 0.17 / 1.0)
    r_img = np.where(top, r_top, np.where(stool, 1.0, 0.0))
    band = top | stool
    image_w, _ = blob_widths(band, r_img, az, 5, 0.5)
    grid_w, share = blob_widths(band, r_img, az, 5, 0.5, cell=0.1)
    assert top.sum() > 40 and stool.sum() > 100
    # in the image the sparse top falls apart into fragments (the width test dropped it, session 5)
    assert np.median(image_w[top]) < 0.3
    # on the footprint grid it is one blob as wide as the top; the stool stays a stool
    assert np.median(grid_w[top]) > 1.0 and np.all(grid_w[top] < 1.3)
    assert np.all(np.abs(grid_w[stool] - 0.34) < 0.05)
    assert np.all(share[band] == 1.0) and np.all(grid_w[~band] == 0)
    # through wide_band_readings: only the top's readings stay band evidence
    acc = band
    kept = np.zeros(band.shape, bool)
    cfg = SweepSurfacesConfig(min_band_width=0.6, band_blob_cell=0.1)
    z = np.full(int(acc.sum()), 0.7)
    kept[acc] = wide_band_readings(acc, band[acc], z, r_img[acc], rays, floor_tolerance=TAU, config=cfg)
    assert kept.sum() >= 0.8 * top.sum() and not np.any(kept & stool)


def test_blob_slopes_tell_a_top_from_a_wall() -> None:
    # a top at 0.7 m over ranges 1.7-2.6 m (heights +-2 cm) and a wall at 1.6 m read over heights
    # 0.4-0.7 m with +-3 cm footprint scatter (the cafes' end wall, session 5)
    rng = np.random.default_rng(13)
    rays = _image_rays()
    az = np.arctan2(rays[..., 1], rays[..., 0])
    rows = np.arange(az.shape[0])[:, None] + np.zeros(az.shape)
    top = (rows >= 10) & (rows < 40) & (az < -0.1) & (rng.random(az.shape) < 0.3)
    wall = (rows >= 40) & (rows < 60) & (az > 0.1) & (rng.random(az.shape) < 0.3)
    r_img = np.where(top, 2.6 - 0.03 * (rows - 10), np.where(wall, 1.6 + rng.normal(0, 0.03, az.shape), 0.0))
    z_img = np.where(top, 0.7 + rng.normal(0, 0.02, az.shape), np.where(wall, 0.7 - 0.015 * (rows - 40), 0.0))
    band = top | wall
    slope = blob_slopes(band, r_img, z_img, az, 0.1)
    assert np.all(slope[top] < 0.2) and np.all(slope[wall] > 2.0) and np.all(slope[~band] == 0)
    acc = band
    cfg = SweepSurfacesConfig(band_blob_cell=0.1, max_blob_slope=0.5)
    kept = np.zeros(band.shape, bool)
    kept[acc] = wide_band_readings(acc, band[acc], z_img[acc], r_img[acc], rays, floor_tolerance=TAU, config=cfg)
    assert np.array_equal(kept, top)


def test_spare_memory_spares_cells_for_n_sweeps_and_moves_with_the_window() -> None:
    mem = SpareMemory()
    win = GridWindow(resolution=0.05, rows=10, cols=10, origin_i=0, origin_j=0)
    cells = np.array([11, 55])
    mem.mark(win, cells, 3)
    assert list(mem.spared(win, np.array([11, 55, 56]))) == [True, True, False]
    mem.mark(win, np.array([], np.intp), 3)
    mem.mark(win, np.array([], np.intp), 3)
    assert list(mem.spared(win, cells)) == [True, True]
    mem.mark(win, np.array([], np.intp), 3)
    assert not np.any(mem.spared(win, cells))
    # a mark moves with the window: cell (row 5, col 5) is (row 4, col 3) after origin_i += 2, origin_j += 1
    mem.mark(win, np.array([55]), 5)
    moved = GridWindow(resolution=0.05, rows=10, cols=10, origin_i=2, origin_j=1)
    assert list(mem.spared(moved, np.array([4 * 10 + 3, 55]))) == [True, False]
    mem.reset()
    assert not np.any(mem.spared(win, cells))


def test_a_band_blob_needs_free_floor_seen_beneath_it() -> None:
    rng = np.random.default_rng(5)
    rays = _image_rays()
    az = np.arctan2(rays[..., 1], rays[..., 0])
    r_img = np.full(rays.shape[:2], np.nan)
    _blob(r_img, az, 1.0, 0.35, 1.6, slice(30, 60), rng)  # a wall ahead filling the view's bottom: no floor below
    _blob(r_img, az, 1.0, -0.35, 2.0, slice(20, 30), rng)  # a table top with the floor beneath it below its edge
    band = np.isfinite(r_img)
    floor = np.zeros(band.shape, bool)
    floor[35:60] = (az[35:60] < -0.05) & (rng.random((25, az.shape[1])) < 0.5)
    acc = band | floor
    z = np.where(band, 0.6, 0.0)[acc]
    r_fp = np.where(band, np.nan_to_num(r_img), 2.6)[acc]
    cfg = SweepSurfacesConfig(floor_below_share=0.5)
    kept = np.zeros(band.shape, bool)
    kept[acc] = wide_band_readings(acc, band[acc], z, r_fp, rays, floor_tolerance=TAU, config=cfg)
    table = band & (az < 0)
    wall = band & (az > 0)
    assert table.sum() > 100 and wall.sum() > 100
    assert np.array_equal(kept, table)
    # per reading (floor_below): the same here, the wall's columns have no floor reading below
    over = overhang_readings(
        acc,
        z,
        r_fp,
        np.full(z.shape, 0.01),
        floor_tolerance=TAU,
        standing_margin=0.12,
        band_max=1.6,
        max_range=4.0,
        max_footprint_sigma=0.1,
        config=SweepSurfacesConfig(floor_below=True),
    )
    kept[:] = False
    kept[acc] = over
    assert np.array_equal(kept, table)


def test_a_flat_blob_needs_no_floor_beneath_and_a_wall_is_measured_over_all_its_band_readings() -> None:
    # train 1031: a 0.66 m top under a 0.81 m camera hides the floor beyond the view, so its blob has no
    # floor reading below it; an end wall ahead has none either, and reads the heights of all its rows
    rng = np.random.default_rng(21)
    rays = _image_rays()
    az = np.arctan2(rays[..., 1], rays[..., 0])
    rows = np.arange(az.shape[0])[:, None] + np.zeros(az.shape)
    top = (rows >= 20) & (az < -0.1) & (az > -0.6) & (rng.random(az.shape) < 0.4)
    wall = (rows >= 20) & (az > 0.1) & (az < 0.6) & (rng.random(az.shape) < 0.4)
    r_img = np.where(top, 1.45 - 0.006 * (rows - 20), np.where(wall, 1.6 + rng.normal(0, 0.03, az.shape), np.nan))
    z_img = np.where(top, 0.66 + rng.normal(0, 0.005, az.shape), np.where(wall, 0.75 - 0.01 * (rows - 20), np.nan))
    band = top | wall
    acc = band
    z, r_fp = z_img[acc], r_img[acc]
    base = SweepSurfacesConfig(band_blob_cell=0.1, min_band_width=0.6, floor_below_share=0.3)
    flat = SweepSurfacesConfig(band_blob_cell=0.1, min_band_width=0.6, floor_below_share=0.3, flat_blob_spread=0.04)

    def kept(cfg: SweepSurfacesConfig, is_band: NDArray[np.bool_], measure: NDArray[np.bool_] | None) -> NDArray:
        out = np.zeros(band.shape, bool)
        out[acc] = wide_band_readings(
            acc, is_band, z, r_fp, rays, floor_tolerance=TAU, config=cfg, flat_measure=measure
        )
        return out

    assert top.sum() > 300 and wall.sum() > 300
    assert not kept(base, band[acc], None).any()  # no floor beneath either
    assert np.array_equal(kept(flat, band[acc], None), top)
    # the footprint-sigma limit keeps only the wall's rows farthest below the camera (0.35-0.40 m): a
    # narrow slice that looks flat; measured over all its in-band readings it is a face
    slice_ = (top | (wall & (z_img <= 0.40)))[acc]
    assert np.array_equal(kept(flat, slice_, None), top | (wall & (z_img <= 0.40)))
    assert np.array_equal(kept(flat, slice_, band[acc]), top)
    sz, _ = blob_spreads(wall & (z_img <= 0.40), r_img, z_img, az, 0.1, band)
    assert np.all(sz[wall & (z_img <= 0.40)] > 0.1)


def test_a_wall_foot_read_as_floor_is_no_floor_seen_beneath() -> None:
    # the relaxed footprint limit's false alarm (standard open_1, BENCHMARKS.md "Overhang, session 6"): an
    # end wall 1.6 m ahead read in the band, its lower part at 0.15 m, its foot read as floor 0.45 m
    # beyond it; a table top at 2.0 m with the floor seen beneath it at 3.2 m
    rng = np.random.default_rng(23)
    rays = _image_rays()
    az = np.arctan2(rays[..., 1], rays[..., 0])
    r_img = np.full(rays.shape[:2], np.nan)
    _blob(r_img, az, 1.0, 0.35, 1.6, slice(20, 30), rng)  # the wall's band readings, left
    _blob(r_img, az, 1.0, -0.35, 2.0, slice(20, 30), rng)  # the top, right
    band = np.isfinite(r_img)
    low = np.zeros(band.shape, bool)
    low[30:35] = (np.abs(az[30:35] - 0.35) <= 0.5 / 1.6) & (rng.random((5, az.shape[1])) < 0.5)
    floor = np.zeros(band.shape, bool)
    floor[35:60] = (np.abs(az[35:60]) <= 0.6) & (rng.random((25, az.shape[1])) < 0.5)
    wall_side = az > 0
    acc = band | low | floor
    z_img = np.where(band, 0.6, np.where(low, 0.15, 0.0))
    r_all = np.where(band, np.nan_to_num(r_img), np.where(low, 1.62, np.where(wall_side, 2.05, 3.2)))
    z, r_fp = z_img[acc], r_all[acc]
    table = band & ~wall_side
    wall = band & wall_side
    assert table.sum() > 100 and wall.sum() > 100

    def kept(cfg: SweepSurfacesConfig) -> NDArray[np.bool_]:
        out = np.zeros(band.shape, bool)
        out[acc] = wide_band_readings(acc, band[acc], z, r_fp, rays, floor_tolerance=TAU, config=cfg)
        return out

    # the share test alone takes the wall's foot for the floor beneath it (the test can fail)
    assert np.array_equal(kept(SweepSurfacesConfig(floor_below_share=0.5)), band)
    # the floor beneath must lie 0.6 m beyond the reading: the wall's foot (0.45 m) is not, the top's floor is
    assert np.array_equal(kept(SweepSurfacesConfig(floor_below_share=0.5, floor_below_gap=0.6)), table)
    assert np.array_equal(kept(SweepSurfacesConfig(floor_below_share=0.5, floor_below_gap=0.4)), band)
    # the gap applies only to the readings named (the sweep: those only the relaxed footprint limit admits)
    gap = SweepSurfacesConfig(floor_below_share=0.5, floor_below_gap=0.6)
    out = np.zeros(band.shape, bool)
    out[acc] = wide_band_readings(
        acc, band[acc], z, r_fp, rays, floor_tolerance=TAU, config=gap, gap_applies=np.zeros(z.shape, bool)
    )
    assert np.array_equal(out, band)
    out[acc] = wide_band_readings(
        acc, band[acc], z, r_fp, rays, floor_tolerance=TAU, config=gap, gap_applies=np.ones(z.shape, bool)
    )
    assert np.array_equal(out, table)
    # per reading, not per blob: a strict reading of the top in columns without floor below is dropped, the
    # other readings of its blob (not strict) stay
    no_floor_cols = (az < -0.2) & (az > -0.4)
    acc2 = acc & ~(floor & no_floor_cols)
    z2, r2 = z_img[acc2], r_all[acc2]
    strict_img = band & no_floor_cols
    out[:] = False
    out[acc2] = wide_band_readings(
        acc2, band[acc2], z2, r2, rays, floor_tolerance=TAU, config=gap, gap_applies=strict_img[acc2]
    )
    assert strict_img.sum() > 20
    assert np.array_equal(out, band & ~strict_img)
    # the wall's low readings occlude its foot read as floor; nothing occludes the floor under the top
    occ = SweepSurfacesConfig(floor_below_share=0.5, floor_below_occluded=True)
    assert np.array_equal(kept(occ), table)
    # a low reading within occluder_margin of the false floor occludes nothing
    assert np.array_equal(kept(occ.model_copy(update={"occluder_margin": 0.5})), band)


def test_config_errors() -> None:
    with pytest.raises(ValidationError, match="max_slope_deg"):
        SweepSurfacesConfig(max_slope_deg=45.0)
    with pytest.raises(ValidationError, match="solid_rows and band_close_px must be odd"):
        SweepSurfacesConfig(solid_rows=4)
    with pytest.raises(ValidationError, match="band_close_px must be odd"):
        SweepSurfacesConfig(band_close_px=4)
    with pytest.raises(ValidationError, match="extra"):
        MultiBaselineSweepConfig.model_validate({"evidence": {"surfaces": {"slope": 3}}})
    with pytest.raises(ValidationError, match="band_blob_cell"):
        SweepSurfacesConfig(band_blob_cell=-0.1)
    with pytest.raises(ValidationError, match="max_blob_slope needs band_blob_cell > 0"):
        SweepSurfacesConfig(max_blob_slope=0.5)
    with pytest.raises(ValidationError, match="over_free_spare"):
        MultiBaselineSweepConfig.model_validate({"evidence": {"over_free_spare": -1}})
    with pytest.raises(ValidationError, match="band_footprint_sigma"):
        MultiBaselineSweepConfig.model_validate({"evidence": {"band_footprint_sigma": -0.1}})
    with pytest.raises(ValidationError, match="floor_below_gap"):
        SweepSurfacesConfig(floor_below_gap=-0.5)
    with pytest.raises(ValidationError, match="flat_blob_spread needs band_blob_cell > 0"):
        SweepSurfacesConfig(flat_blob_spread=0.04)
    with pytest.raises(ValidationError, match="band_q_step"):
        MultiBaselineSweepConfig(band_q_step=-1.0)
    with pytest.raises(ValidationError, match="step_readings must be even"):
        SweepSurfacesConfig(step_readings=5)
    with pytest.raises(ValidationError, match="local_floor_below"):
        MultiBaselineSweepConfig.model_validate({"evidence": {"local_floor_below": -0.01}})


# ---------------------------------------------------------------- the cue on rendered drives
CAMERA = PinholeCamera.from_fov(640, 480, 65.0)
MOUNTING = Mounting(height=1.0)
SETUP = CueSetup(camera=CAMERA, mounting=MOUNTING, resolution=0.05)
WINDOW = GridWindow(resolution=0.05, rows=160, cols=160, origin_i=-20, origin_j=-80)
RAMP_X = (2.6, 3.6)  # a ramp from the floor to a landing 1 m farther (5 deg: 8.7 cm below the floor)
TABLE = (2.4, 3.2, 0.4, 1.2, 0.5)  # x0, x1, y0, y1, top height (thin top), left of the path


def _pose(x: float) -> FloatArray:
    return make_transform(np.eye(3), [x, 0.0, 0.0])


def _drive(cue: MultiBaselineSweepCue, scene: Scene, until: float, fps: float = 10.0) -> dict[HazardClass, FloatArray]:
    return drive_straight(cue, scene, CAMERA, MOUNTING, WINDOW, fps, until)


def _ramp_scene(slope_deg: float) -> Scene:
    k = np.tan(np.radians(slope_deg))
    x0, x1 = RAMP_X
    return Scene(
        hplanes=[
            HPlane(0.0, -1e3, x0, texture_seed=1),
            HPlane(0.0, x0, x1, texture_seed=2, slope_x=k),
            HPlane(k * (x1 - x0), x1, 1e3, texture_seed=4),
        ]
    )


def _lethal(total: dict[HazardClass, FloatArray], h: HazardClass) -> NDArray[np.bool_]:
    return np.asarray(total[h] > np.log(4.0), bool)


@pytest.mark.slow
def test_a_rendered_down_ramp_gives_no_dropoff_and_no_overhang_evidence() -> None:
    scene = _ramp_scene(-5.0)
    # without the slope test the ramp below -6 cm reads as missing floor (the test can fail)
    off = MultiBaselineSweepConfig.model_validate({"evidence": {"surfaces": {"max_slope_deg": 0.0}}})
    before = _drive(MultiBaselineSweepCue(off, SETUP), scene, 1.2)
    assert _lethal(before, HazardClass.DROPOFF).sum() >= 20
    n_before = _lethal(before, HazardClass.DROPOFF).sum()
    after = _drive(MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP), scene, 1.2)
    # default max_ramp_height 0.1 m: the landing's readings (8.7 cm +- noise) are partly beyond it
    assert _lethal(after, HazardClass.DROPOFF).sum() <= 0.4 * n_before
    assert _lethal(after, HazardClass.OVERHANG).sum() == 0
    deeper = MultiBaselineSweepConfig.model_validate({"evidence": {"surfaces": {"max_ramp_height": 0.15}}})
    after = _drive(MultiBaselineSweepCue(deeper, SETUP), scene, 1.2)
    assert _lethal(after, HazardClass.DROPOFF).sum() <= 0.1 * n_before


@pytest.mark.slow
def test_a_rendered_up_ramp_gives_no_overhang_and_a_table_top_does() -> None:
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP)
    ramp = _drive(cue, _ramp_scene(5.0), 1.2)
    assert _lethal(ramp, HazardClass.OVERHANG).sum() == 0
    assert _lethal(ramp, HazardClass.DROPOFF).sum() == 0
    x0, x1, y0, y1, zt = TABLE
    table = Scene(hplanes=[HPlane(zt, x0, x1, y0, y1, texture_seed=3), HPlane(0.0, texture_seed=1)])
    # driven to 1.2 m of the top: a footprint std under max_footprint_sigma (0.1 m) needs r sigma_h / (c - h) small
    total = _drive(MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP), table, 1.8)
    over = _lethal(total, HazardClass.OVERHANG)
    xs, ys = WINDOW.centers()
    in_table = (xs >= x0 - 0.05) & (xs <= x1 + 0.05) & (ys >= y0 - 0.05) & (ys <= y1 + 0.05)
    assert over[in_table].sum() >= 10
    assert over[~in_table].sum() <= 0.1 * over[in_table].sum()


def test_a_band_cell_seen_through_is_emptied_and_one_seen_as_itself_is_kept() -> None:
    cam = PinholeCamera.from_fov(200, 240, 65.0)
    btc = MOUNTING.base_T_cam
    pose = _pose(0.0)
    band = HeightFilter()
    band.align(WINDOW)
    xs, ys = WINDOW.centers()
    # two cells 2 m ahead with a surface at 0.5 m: where does the ray through (x, y, 0.5) land in the image?
    cells = []
    for y in (0.0, 0.5):
        flat = int(np.argmin(np.hypot(xs - 2.0, ys - y)))
        cells.append(flat)
        band.update(np.array([flat]), np.array([0.5]), np.array([1e-4]))
    cam_T_base = invert(btc)
    row0 = 100
    r_img = np.full((cam.height - row0, cam.width), np.nan)
    pix = []
    for flat in cells:
        P = cam_T_base[:3, :3] @ np.array([xs.reshape(-1)[flat], ys.reshape(-1)[flat], 0.5]) + cam_T_base[:3, 3]
        u, v = round(cam.fx * P[0] / P[2] + cam.cx), round(cam.fy * P[1] / P[2] + cam.cy)
        pix.append((v - row0, u))
    # the first cell's pixel sees the floor 4 m away (through the claimed surface), the second's the surface itself
    r_img[pix[0]] = 4.0
    r_img[pix[1]] = 2.02
    acc = np.isfinite(r_img)
    r_fp = r_img[acc]
    carved = carve_band(
        band, WINDOW, pose, btc, cam, acc, r_fp, np.full(r_fp.shape, 0.05), row0, max_range=4.0, config=CFG
    )
    assert list(carved) == [cells[0]]
    assert not np.isfinite(band.mu.reshape(-1)[cells[0]]) and band.n.reshape(-1)[cells[0]] == 0
    assert np.isfinite(band.mu.reshape(-1)[cells[1]])
    # off: nothing is carved
    off = SweepSurfacesConfig(carve=False)
    assert (
        carve_band(
            band, WINDOW, pose, btc, cam, acc, r_fp, np.full(r_fp.shape, 0.05), row0, max_range=4.0, config=off
        ).size
        == 0
    )


BLOBS = {"evidence": {"surfaces": {"min_band_width": 0.6, "floor_below_share": 0.5}}}


@pytest.mark.slow
def test_a_rendered_wall_ahead_gives_no_overhang_with_the_blob_tests() -> None:
    # driven to 1.4 m of a wall: the bottom of the view is wall, no floor is seen beneath its readings
    # (the session-4 cafe false alarms: the end wall of the drive, read 5-12 cm high, 0.25 m nearer)
    wall = Scene(hplanes=[HPlane(0.0, texture_seed=1)], vplanes=[VPlane(3.2)])
    before = _drive(MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP), wall, 1.8)
    xs, _ys = WINDOW.centers()
    # without the blob tests the wall's readings land on the free floor before it (the test can fail)
    assert _lethal(before, HazardClass.OVERHANG)[xs < 3.1].sum() >= 5
    after = _drive(MultiBaselineSweepCue(MultiBaselineSweepConfig.model_validate(BLOBS), SETUP), wall, 1.8)
    assert _lethal(after, HazardClass.OVERHANG)[xs < 3.1].sum() == 0


NEW_DEFAULT = {
    "evidence": {
        "band_footprint_sigma": 0.2,
        "surfaces": {
            "band_blob_cell": 0.1,
            "min_band_width": 0.6,
            "floor_below_share": 0.3,
            "floor_below_gap": 0.6,
            "floor_below_occluded": True,
        },
    }
}


@pytest.mark.slow
def test_the_band_footprint_limit_moves_the_overhang_layer_only_and_the_wall_stays_out() -> None:
    # driven to 1.4 m of a wall (the cafes' end-wall false alarm, sessions 5-6)
    wall = Scene(hplanes=[HPlane(0.0, texture_seed=1)], vplanes=[VPlane(3.2)])
    xs, _ys = WINDOW.centers()
    base = _drive(MultiBaselineSweepCue(MultiBaselineSweepConfig(), SETUP), wall, 1.8)
    relaxed = MultiBaselineSweepConfig.model_validate({"evidence": {"band_footprint_sigma": 0.3}})
    rel = _drive(MultiBaselineSweepCue(relaxed, SETUP), wall, 1.8)
    # the relaxed band limit admits more band readings (overhang evidence changes) ...
    assert not np.array_equal(base[HazardClass.OVERHANG], rel[HazardClass.OVERHANG])
    # ... and leaves the face test's solid readings, so the drop-off layer, as they were
    assert np.array_equal(base[HazardClass.DROPOFF], rel[HazardClass.DROPOFF])
    # the session-6 default's overhang tests keep the wall out
    new = _drive(MultiBaselineSweepCue(MultiBaselineSweepConfig.model_validate(NEW_DEFAULT), SETUP), wall, 1.8)
    assert _lethal(new, HazardClass.OVERHANG)[xs < 3.1].sum() == 0


def test_a_top_near_camera_height_is_seen_under_and_a_wall_is_not() -> None:
    # train 1031: a 0.66 m top under a 0.81 m camera hides the floor out to 5.4 times its range, so no floor
    # reading lies beyond it in its columns; the rows under its front edge see past it (the low part of the
    # room's far wall, 3.5 m, read at 0.15 m). Below an end wall in the image nothing is farther than the
    # wall: its low part at its own range (1.62 m), the floor in front of it (1.0-1.5 m)
    rng = np.random.default_rng(31)
    rays = _image_rays()
    az = np.arctan2(rays[..., 1], rays[..., 0])
    r_img = np.full(rays.shape[:2], np.nan)
    _blob(r_img, az, 1.0, -0.35, 1.4, slice(20, 30), rng)  # the top, right
    _blob(r_img, az, 1.0, 0.35, 1.6, slice(20, 30), rng)  # the wall's band readings, left
    band = np.isfinite(r_img)
    wall_side = az > 0
    low = np.zeros(band.shape, bool)
    low[30:40] = (np.abs(az[30:40]) <= 0.7) & (rng.random((10, az.shape[1])) < 0.5)
    floor = np.zeros(band.shape, bool)
    floor[45:60] = (np.abs(az[45:60]) <= 0.7) & (rng.random((15, az.shape[1])) < 0.5)
    acc = band | low | floor
    z_img = np.where(band, 0.66 + rng.normal(0, 0.01, band.shape), np.where(low, 0.15, 0.0))
    r_low = np.where(wall_side, 1.62, 3.5 + rng.normal(0, 0.1, band.shape))
    r_all = np.where(band, np.nan_to_num(r_img), np.where(low, r_low, 1.0 + 0.02 * (60 - np.arange(60)[:, None])))
    z, r_fp = z_img[acc], r_all[acc]
    table = band & ~wall_side
    wall = band & wall_side
    assert table.sum() > 100 and wall.sum() > 100
    surf = {"band_blob_cell": 0.1, "min_band_width": 0.6, "floor_below_share": 0.3, "floor_below_gap": 0.6}

    def kept(near: NDArray[np.bool_] | None, clearance: float) -> NDArray[np.bool_]:
        cfg = SweepSurfacesConfig(**surf, near_camera_clearance=clearance)
        out = np.zeros(band.shape, bool)
        out[acc] = wide_band_readings(acc, band[acc], z, r_fp, rays, floor_tolerance=TAU, config=cfg, near_camera=near)
        return out

    near_all = band[acc]
    # no floor 0.6 m beyond either in their columns: both dropped without the option
    assert not kept(None, 0.0).any()
    assert not kept(near_all, 0.0).any()
    # with it the top is seen under, the wall is not
    assert np.array_equal(kept(near_all, 0.25), table)
    # only the readings near the camera's height take the test
    assert not kept(np.zeros(acc.sum(), bool), 0.25).any()
    # the low reading seen under must lie under_gap beyond: 3.5 m is not 2.5 m beyond the top at 1.4 m
    cfg = SweepSurfacesConfig(**surf, near_camera_clearance=0.25, under_gap=2.5)
    assert not wide_band_readings(
        acc, band[acc], z, r_fp, rays, floor_tolerance=TAU, config=cfg, near_camera=near_all
    ).any()
