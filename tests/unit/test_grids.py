"""Log-odds math, the rolling window and the image-space grid."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st

from monohazard.cues.base import HazardClass
from monohazard.grids.logodds import logit, sigmoid, updates_to_flip
from monohazard.grids.rolling import GridParams, HazardGrid
from monohazard.grids.window import GridWindow, scatter_sum

D = HazardClass.DROPOFF
O = HazardClass.OVERHANG


@seed(20)
@settings(max_examples=200, deadline=None)
@given(st.floats(1e-9, 1 - 1e-9))
def test_logodds_probability_round_trip(p: float) -> None:
    assert sigmoid(logit(p)) == pytest.approx(p, rel=1e-9, abs=1e-15)


@seed(21)
@settings(max_examples=200, deadline=None)
@given(st.floats(-700, 700))
def test_sigmoid_stable(l: float) -> None:
    p = float(sigmoid(l))
    assert 0.0 <= p <= 1.0 and np.isfinite(p)


@seed(22)
@settings(max_examples=50, deadline=None)
@given(st.floats(0.1, 2.0))
def test_clamping_keeps_saturated_cell_flippable(llr: float) -> None:
    lo, hi = -2.0, 3.5
    n = updates_to_flip(1e6, -llr, lo, hi)
    # from the upper clamp 3.5, ceil(3.5 / llr) contrary readings bring it to 0 or below
    assert n <= int(np.ceil(hi / llr)) + 1
    g = HazardGrid(0.1, 1.0, GridParams(clamp_min=lo, clamp_max=hi, decay=0.0, smoothing_sigma=0.0))
    obs = np.ones(g.window.shape, bool)
    for _ in range(100):
        g.integrate(D, np.full(g.window.shape, 2.0, np.float32), obs)
    assert g.logodds[D].max() == pytest.approx(hi)
    for _ in range(n + 1):  # +1 absorbs float32 rounding of the accumulated sum
        g.integrate(D, np.full(g.window.shape, -llr, np.float32), obs)
    assert g.logodds[D].max() <= 0.0


@seed(23)
@settings(max_examples=40, deadline=None)
@given(st.integers(-25, 25), st.integers(-25, 25))
def test_move_by_k_cells_and_back_preserves_cells_inside(di: int, dj: int) -> None:
    g = HazardGrid(0.05, 2.0)
    rng = np.random.default_rng(7)
    vals = rng.normal(size=g.window.shape).astype(np.float32)
    g.logodds[D][:] = vals
    g.observed[D][:] = True
    r = g.window.resolution
    g.move_to(di * r + 1e-6, dj * r + 1e-6)
    g.move_to(1e-6, 1e-6)
    n = g.window.rows
    keep_c = slice(max(di, 0), n + min(di, 0))
    keep_r = slice(max(dj, 0), n + min(dj, 0))
    np.testing.assert_array_equal(g.logodds[D][keep_r, keep_c], vals[keep_r, keep_c])  # bit for bit
    # cells that left and came back are unknown again, never free
    lost = np.ones(g.window.shape, bool)
    lost[keep_r, keep_c] = False
    assert not g.observed[D][lost].any()


def test_window_cell_lookup_and_scatter() -> None:
    w = GridWindow(0.5, 4, 6, -3, -2)
    rows, cols, inside = w.cell_of(np.array([[-1.4, -0.9], [1.49, 0.99], [1.5, 0.0], [np.nan, 0.0]]))
    assert inside.tolist() == [True, True, False, False]
    assert (rows[0], cols[0]) == (0, 0) and (rows[1], cols[1]) == (3, 5)
    s, c = scatter_sum(w, np.array([[0.1, 0.1], [0.2, 0.2], [5.0, 5.0]]), np.array([1.0, 2.0, 9.0]))
    assert s.sum() == pytest.approx(3.0) and c.sum() == 2


def test_decay_acts_with_free_evidence_only() -> None:
    g = HazardGrid(0.1, 1.0, GridParams(decay=0.5, smoothing_sigma=0.0))
    obs = np.ones(g.window.shape, bool)
    g.integrate(D, np.full(g.window.shape, 1.0, np.float32), obs)
    # looked, uninformative: nothing changes
    g.integrate(D, np.zeros(g.window.shape, np.float32), obs)
    assert g.logodds[D].max() == pytest.approx(1.0)
    # free evidence: l <- (1 - decay)(l + llr)
    g.integrate(D, np.full(g.window.shape, -0.2, np.float32), obs)
    assert g.logodds[D].max() == pytest.approx(0.4)


def test_motion_uncertainty_blurs_once_threshold_reached() -> None:
    g = HazardGrid(0.1, 2.0, GridParams(motion_blur_threshold=1.0))
    g.logodds[D][10, 10] = 3.0  # lethal: keeps its value, spreads to its neighbours
    g.logodds[D][5, 5] = 1.0  # graded: blurred down
    g.observed[D][:] = True
    assert not g.add_motion_uncertainty(0.001, 0.001)  # 0.3 cells
    assert g.add_motion_uncertainty(0.02, 0.02)
    assert g.logodds[D][10, 10] == pytest.approx(3.0) and g.logodds[D][10, 11] > 0.0
    assert 0.0 < g.logodds[D][5, 5] < 1.0


def test_integrate_rejects_wrong_shape() -> None:
    g = HazardGrid(0.1, 1.0)
    with pytest.raises(ValueError, match="expected arrays of shape"):
        g.integrate(D, np.zeros((3, 3), np.float32), np.zeros((3, 3), bool))


def test_image_grid_warp_moves_hypotheses() -> None:
    from monohazard.geometry.camera import PinholeCamera
    from monohazard.grids.image_grid import ImageHypothesisGrid

    cam = PinholeCamera.from_fov(640, 480, 65)
    ig = ImageHypothesisGrid(cam, (48, 64))
    ev = np.zeros((48, 64), np.float32)
    ev[30, 20] = 2.0
    ig.integrate(D, ev)
    shift = np.array([[1, 0, 10.0 * 640 / 64], [0, 1, 0], [0, 0, 1]])  # 10 grid cells right
    ig.warp(shift)
    assert ig.logodds[D][30, 30] == pytest.approx(2.0, rel=1e-5)
    assert ig.logodds[D][30, 20] == pytest.approx(0.0, abs=1e-6)


def test_image_grid_projection_covers_every_visible_floor_cell() -> None:
    from monohazard.geometry.camera import Mounting, PinholeCamera, project_base_points
    from monohazard.grids.image_grid import ImageHypothesisGrid

    cam = PinholeCamera.from_fov(640, 480, 65)
    mount = Mounting(height=1.0)
    ig = ImageHypothesisGrid(cam, (60, 80))
    ig.logodds[D][:] = 1.0
    ig.logodds[D][55:, :] = 2.5  # bottom image rows: the nearest floor
    g = HazardGrid(0.05, 12.0)
    odom_T_base = np.eye(4)
    odom_T_base[:2, 3] = [0.3, -0.2]
    out = ig.project(mount.base_T_cam, g.window, odom_T_base, 4.0)
    vals, obs = out[D]
    X, Y = g.window.centers()
    xb, yb = X - 0.3, Y + 0.2
    uv, front = project_base_points(cam, mount.base_T_cam, np.column_stack([xb.ravel(), yb.ravel(), 0 * xb.ravel()]))
    inside = (front & cam.in_image(uv, margin=1.0)).reshape(X.shape) & (np.hypot(xb, yb) <= 3.95)
    assert inside.sum() > 1000
    assert obs[inside].all()  # no gaps, also where one image cell spans several floor cells
    assert not obs[np.hypot(xb, yb) > 4.05].any()
    # the nearest floor (bottom image rows, ~2.1-2.3 m ahead) reads the bottom cells' value
    near = inside & (xb < 2.2)
    assert near.any() and np.allclose(vals[near], 2.5)
    assert np.allclose(vals[inside & (xb > 3.0)], 1.0)
    assert set(out) == {D, O}


@pytest.mark.parametrize("sigma", [0.5, 0.7, 1.3, 4.0])
def test_gaussian_smooth_matches_scipy(sigma: float) -> None:
    """The grid's OpenCV Gaussian is scipy's gaussian_filter(mode="constant", truncate=2.5)."""
    from scipy.ndimage import gaussian_filter

    from monohazard.grids.rolling import gaussian_smooth

    rng = np.random.default_rng(7)
    for shape in [(60, 80), (5, 3), (1, 30)]:
        a = (rng.standard_normal(shape) * (rng.random(shape) > 0.5)).astype(np.float32)
        ref = gaussian_filter(a, sigma, mode="constant", truncate=2.5)
        out = gaussian_smooth(a, sigma)
        assert out.dtype == np.float32 and out.shape == a.shape
        np.testing.assert_allclose(out, ref, rtol=0, atol=1e-6)


def test_shift_window_array_moves_cells_and_fills_the_entering_strips() -> None:
    """new[r, c] = old[r + dj, c + di] where that cell exists, the fill value elsewhere (seeded random shifts)."""
    from monohazard.grids.rolling import shift_window_array

    rng = np.random.default_rng(11)
    for _ in range(300):
        rows, cols = (int(v) for v in rng.integers(1, 10, 2))
        di, dj = (int(v) for v in rng.integers(-11, 12, 2))
        a = rng.random((rows, cols)).astype(np.float32)
        out = shift_window_array(a, di, dj, np.float32(-1.0))
        for r in range(rows):
            for c in range(cols):
                rr, cc = r + dj, c + di
                want = a[rr, cc] if 0 <= rr < rows and 0 <= cc < cols else -1.0
                assert out[r, c] == want


@pytest.mark.parametrize("cells", [-1, 21])
def test_free_margin_cells_out_of_range_is_refused(cells: int) -> None:
    with pytest.raises(ValueError, match=r"free_margin_cells must be in \[0, 20\], got " + str(cells)):
        GridParams(free_margin_cells=cells)
