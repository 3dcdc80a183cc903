"""The fast paths of session 5 ("Speed, session 5" in BENCHMARKS.md) return what the plain code returned.

Each test compares a speed-up with the straightforward computation it replaced, on seeded random
inputs that include ties and the small plane counts where the ends matter.
"""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.cues.multibaseline_sweep import best_and_rival


def _reference(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axis-0 argmin, its cost, and the minimum with planes k* - 1..k* + 1 blanked (the code before)."""
    n_k, n_px = cost.shape
    kb = np.argmin(cost, axis=0)
    px = np.arange(n_px)
    c1 = cost[kb, px]
    blanked = cost.copy()
    for kk in (np.maximum(kb - 1, 0), kb, np.minimum(kb + 1, n_k - 1)):
        blanked[kk, px] = np.iinfo(np.uint16).max
    return kb, c1, blanked.min(axis=0)


@pytest.mark.parametrize("n_k", [1, 2, 3, 4, 5, 12])
@pytest.mark.parametrize("levels", [4, 60000])
def test_best_and_rival_equals_argmin_and_blanking(n_k: int, levels: int) -> None:
    rng = np.random.default_rng(100 * n_k + levels)
    # few levels: many ties (the first minimum must win), many levels: the general case
    cost = rng.integers(0, levels, size=(n_k, 5000)).astype(np.uint16)
    before = cost.copy()
    kb, c1, c2 = best_and_rival(cost)
    ref_kb, ref_c1, ref_c2 = _reference(cost)
    assert kb.dtype == np.intp and c1.dtype == np.uint16 and c2.dtype == np.uint16
    np.testing.assert_array_equal(kb, ref_kb)
    np.testing.assert_array_equal(c1, ref_c1)
    np.testing.assert_array_equal(c2, ref_c2)
    np.testing.assert_array_equal(cost, before)  # the volume is not modified


def test_cached_grid_flow_terms_equal_predicted_flow_terms() -> None:
    from monohazard.cues.flow_field import FlowGeometry, flow_terms, predicted_flow_terms
    from monohazard.geometry.camera import PinholeCamera
    from monohazard.geometry.transforms import make_transform

    rng = np.random.default_rng(7)
    camera = PinholeCamera(fx=140.0, fy=140.0, cx=79.5, cy=59.5, width=160, height=120)
    # camera 1 m up, looking along base x, tilted 15 deg down: base_T_cam
    pitch = np.deg2rad(15.0)
    look = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]).T
    tilt = np.array([[np.cos(pitch), 0.0, np.sin(pitch)], [0.0, 1.0, 0.0], [-np.sin(pitch), 0.0, np.cos(pitch)]])
    base_T_cam = make_transform(tilt @ look, np.array([0.0, 0.0, 1.0]))
    geom = FlowGeometry(camera, base_T_cam, 5)
    for _ in range(5):
        yaw = rng.normal(0.0, 0.05)
        rot = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
        prev_T_curr = make_transform(rot, np.array([rng.uniform(0.02, 0.1), rng.normal(0, 0.01), 0.0]))
        f_inf, b, rho = predicted_flow_terms(
            camera, base_T_cam, prev_T_curr, geom.grid_uv, geom.grid_floor_base, geom.grid_floor_valid
        )
        g_inf, g_b = flow_terms(camera, geom.cam_T_base, base_T_cam, prev_T_curr, geom.grid_rays_cam, geom.grid_uv)
        np.testing.assert_array_equal(g_inf, f_inf)
        np.testing.assert_array_equal(g_b, b)
        np.testing.assert_array_equal(geom.grid_rho_floor, rho)
        assert np.count_nonzero(rho > 0) > rho.size // 4  # the floor is in view: the test compares something


def test_height_filter_update_over_the_touched_span_equals_per_cell_sums() -> None:
    from monohazard.grids.height_filter import HeightFilter
    from monohazard.grids.window import GridWindow

    rng = np.random.default_rng(11)
    win = GridWindow(resolution=0.05, rows=60, cols=80, origin_i=0, origin_j=0)
    filt = HeightFilter()
    filt.align(win)
    # readings in a band of rows away from the window's first cell (the span starts past 0)
    flat = rng.integers(30 * 80 + 5, 41 * 80 - 3, size=400).astype(np.intp)
    z = rng.normal(-0.2, 0.05, size=400)
    r = rng.uniform(0.001, 0.01, size=400)
    cells = filt.update(flat, z, r)
    ref_cells = np.unique(flat)
    np.testing.assert_array_equal(cells, ref_cells)
    min_var = filt.config.min_std**2
    for c in ref_cells:
        i = flat == c
        w = 1.0 / r[i]
        # z_c = sum w z / sum w ; r_c = mean(r) + sum w (z - z_c)^2 / sum w ; an empty cell takes (z_c, max(r_c, min))
        zc = np.sum(w * z[i]) / np.sum(w)
        rc = np.mean(r[i]) + np.sum(w * (z[i] - zc) ** 2) / np.sum(w)
        np.testing.assert_allclose(filt.mu.reshape(-1)[c], zc, rtol=1e-6)
        np.testing.assert_allclose(filt.var.reshape(-1)[c], max(rc, min_var), rtol=1e-5)
    untouched = np.setdiff1d(np.arange(win.rows * win.cols), ref_cells)
    assert np.all(filt.n.reshape(-1)[untouched] == 0) and np.all(filt.n.reshape(-1)[ref_cells] == 1)


@pytest.mark.parametrize("tz", [0.3, -0.2, 0.0])
def test_epipolar_gradient_with_broadcast_coordinates_equals_full_grids(tz: float) -> None:
    import cv2

    from monohazard.cues.multibaseline_sweep import epipolar_gradient
    from monohazard.geometry.camera import PinholeCamera
    from monohazard.geometry.transforms import make_transform

    rng = np.random.default_rng(int(10 * tz) + 20)
    cam = PinholeCamera(fx=70.0, fy=105.0, cx=99.5, cy=119.5, width=200, height=240)
    gray = cv2.GaussianBlur((rng.random((240, 200)) * 255).astype(np.float32), (0, 0), 2.0)
    refcam_T_cam = make_transform(np.eye(3), np.array([0.05, -0.02, tz]))
    # the code before: full (h, w) coordinate grids from np.mgrid
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    e = cam.K @ (-refcam_T_cam[:3, 3])
    vs, us = np.mgrid[0:240, 0:200].astype(np.float32)
    if abs(e[2]) > 1e-9 * max(1.0, float(np.linalg.norm(e))):
        dx, dy = us - float(e[0] / e[2]), vs - float(e[1] / e[2])
    else:
        dx, dy = np.full((240, 200), float(e[0]), np.float32), np.full((240, 200), float(e[1]), np.float32)
    g = np.abs(gx * dx + gy * dy) / (np.sqrt(dx * dx + dy * dy) + 1e-6)
    ref = cv2.boxFilter(g.astype(np.float32), -1, (5, 7))
    out = epipolar_gradient(gray, cam, refcam_T_cam, (5, 7))
    assert out.dtype == np.float32 and np.count_nonzero(out) > out.size // 2
    np.testing.assert_array_equal(out, ref)


@pytest.mark.parametrize("seed", range(4))
def test_running_minima_are_the_prefix_and_suffix_minima(seed: int) -> None:
    from monohazard.cues.cost_minima import running_minima

    rng = np.random.default_rng(seed)
    n_k = int(rng.integers(1, 13))
    for cost in (rng.integers(0, 50, (n_k, 97)).astype(np.uint16), rng.random((n_k, 97)).astype(np.float32)):
        lo, hi = running_minima(cost)
        assert lo.dtype == cost.dtype and hi.dtype == cost.dtype
        np.testing.assert_array_equal(lo, np.minimum.accumulate(cost, axis=0))
        np.testing.assert_array_equal(hi, np.minimum.accumulate(cost[::-1], axis=0)[::-1])
