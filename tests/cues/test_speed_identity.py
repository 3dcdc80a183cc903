"""The fast paths of session 5 ("Speed, session 5" in BENCHMARKS.md) return what the plain code returned.

Each test compares a speed-up with the straightforward computation it replaced, on seeded random
inputs that include ties and the small plane counts where the ends matter.
"""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.cues.flow_discontinuity import FlowDiscontinuityConfig, FlowDiscontinuityCue
from monohazard.cues.multibaseline_sweep import best_and_rival
from monohazard.grids.hazard import HazardClass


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


# ---------------------------------------------------------------- session 6 ("Speed, session 6" in BENCHMARKS.md)


def test_plane_homographies_equal_plane_homography_per_plane() -> None:
    from monohazard.cues.multibaseline_sweep import plane_homographies, plane_homography
    from monohazard.geometry.transforms import make_transform

    rng = np.random.default_rng(61)
    for _ in range(50):
        K = np.array(
            [[rng.uniform(50, 300), 0.0, rng.uniform(50, 150)], [0.0, rng.uniform(50, 300), 99.5], [0, 0, 1.0]]
        )
        w = rng.normal(0.0, 0.1, 3)
        # a small rotation: Rodrigues of w
        th = float(np.linalg.norm(w))
        k = w / th
        Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        R = np.eye(3) + np.sin(th) * Kx + (1 - np.cos(th)) * Kx @ Kx
        refcam_T_cam = make_transform(R, rng.normal(0.0, 0.3, 3))
        n_cam = rng.normal(size=3)
        n_cam /= np.linalg.norm(n_cam)
        d = rng.uniform(-2.3, -0.1, 17)
        got = plane_homographies(K, refcam_T_cam, n_cam, d)
        assert got.shape == (17, 3, 3)
        for i, di in enumerate(d):
            np.testing.assert_array_equal(got[i], plane_homography(K, refcam_T_cam, n_cam, float(di)))


def _next_rows_below(mask: np.ndarray) -> np.ndarray:
    """Nearest mask row at or below each pixel by a running minimum from the bottom (rows: none)."""
    n = mask.shape[0]
    return np.minimum.accumulate(np.where(mask, np.arange(n)[:, None], n)[::-1], axis=0)[::-1]


def _last_rows_above(mask: np.ndarray) -> np.ndarray:
    """Nearest mask row at or above each pixel by a running maximum from the top (-1: none)."""
    n = mask.shape[0]
    return np.maximum.accumulate(np.where(mask, np.arange(n)[:, None], -1), axis=0)


@pytest.mark.parametrize("seed", range(6))
def test_nearest_rows_by_binary_search_equal_running_extrema(seed: int) -> None:
    from monohazard.cues.sweep_surfaces import nearest_rows_at_or_above, nearest_rows_at_or_below

    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 40)), int(rng.integers(1, 30))
    # densities from empty (no pixel: every query answers "none") to full
    mask = rng.random((h, w)) < [0.0, 0.02, 0.2, 0.5, 0.9, 1.0][seed]
    qv, qu = np.nonzero(rng.random((h, w)) < 0.5)
    np.testing.assert_array_equal(nearest_rows_at_or_below(mask, qv, qu), _next_rows_below(mask)[qv, qu])
    np.testing.assert_array_equal(nearest_rows_at_or_above(mask, qv, qu), _last_rows_above(mask)[qv, qu])


def _readings(seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A region's accepted mask, levelled heights, footprint ranges, their stds and rays: floor, band and others."""
    rng = np.random.default_rng(seed)
    h, w = 60, 80
    acc = rng.random((h, w)) < 0.6
    n = int(acc.sum())
    kind = rng.integers(0, 3, n)  # 0 floor, 1 band (a top), 2 something else
    z = np.where(kind == 0, rng.normal(0, 0.02, n), np.where(kind == 1, rng.uniform(0.3, 1.2, n), -0.3))
    r_fp = rng.uniform(0.5, 4.5, n)
    r_fp[rng.random(n) < 0.02] = np.nan
    sig_r = rng.uniform(0.0, 0.4, n)
    az = np.linspace(-0.6, 0.6, w)[None, :] + np.zeros((h, 1))
    rays = np.stack([np.cos(az), np.sin(az), -np.linspace(0.1, 0.8, h)[:, None] + 0 * az], axis=-1)
    return acc, z, r_fp, sig_r, rays


@pytest.mark.parametrize("floor_below", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_overhang_readings_at_the_candidates_equal_the_whole_region_rule(seed: int, floor_below: bool) -> None:
    from monohazard.cues.sweep_surfaces import SweepSurfacesConfig, next_floor_range, overhang_readings

    acc, z, r_fp, sig_r, _ = _readings(seed)
    cfg = SweepSurfacesConfig(floor_below=floor_below)
    kw = dict(floor_tolerance=0.06, standing_margin=0.3, band_max=1.6, max_range=4.0, max_footprint_sigma=0.3)
    got = overhang_readings(acc, z, r_fp, sig_r, config=cfg, **kw)  # type: ignore[arg-type]
    # the code before: next_floor_range over the whole region, the test at every reading
    with np.errstate(invalid="ignore"):
        cand = (z >= cfg.min_height) & (z <= min(cfg.max_height, 1.6)) & (r_fp <= 4.0) & (sig_r <= 0.3)
        floor_img = np.zeros(acc.shape, bool)
        floor_img[acc] = np.abs(z) <= 0.06
    r_img = np.full(acc.shape, np.nan)
    r_img[acc] = r_fp
    r_next = next_floor_range(floor_img, r_img)[acc]
    with np.errstate(invalid="ignore"):
        standing = r_next <= r_fp + 0.3 + 2.0 * sig_r
    if floor_below:
        standing |= ~np.isfinite(r_next)
    ref = cand & ~standing
    assert 0 < ref.sum() < cand.sum()  # some candidates stand on the floor, some do not
    np.testing.assert_array_equal(got, ref)


def _blob_widths_whole_image(
    band_img: np.ndarray, r_img: np.ndarray, azimuth: np.ndarray, close_px: int, slab: float, flag_img: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The image-blob widths as computed before session 6: each slab closed and labelled on the whole region."""
    import cv2

    out, out_share = np.zeros(band_img.shape), np.zeros(band_img.shape)
    k = np.ones((close_px, close_px), np.uint8)
    vi, ui = np.nonzero(band_img)
    rr, az, flag = r_img[vi, ui], azimuth[vi, ui], flag_img[vi, ui].astype(np.float64)
    best, best_share = np.full(vi.size, -1.0), np.zeros(vi.size)
    for shift in (0.0, 0.5):
        idx = np.floor(rr / slab + shift).astype(np.intp)
        for s in np.unique(idx):
            m = np.flatnonzero(idx == s)
            img = np.zeros(band_img.shape, np.uint8)
            img[vi[m], ui[m]] = 1
            n, labels = cv2.connectedComponents(cv2.morphologyEx(img, cv2.MORPH_CLOSE, k), connectivity=8)
            lab = np.asarray(labels, np.intp)[vi[m], ui[m]]
            az_min, az_max = np.full(n, np.inf), np.full(n, -np.inf)
            np.minimum.at(az_min, lab, az[m])
            np.maximum.at(az_max, lab, az[m])
            cnt = np.maximum(np.bincount(lab, minlength=n).astype(np.float64), 1.0)
            r_mean = np.bincount(lab, weights=rr[m], minlength=n) / cnt
            f_mean = np.bincount(lab, weights=flag[m], minlength=n) / cnt
            width = (az_max[lab] - az_min[lab]) * r_mean[lab]
            wider = width > best[m]
            best[m[wider]] = width[wider]
            best_share[m[wider]] = f_mean[lab[wider]]
    out[vi, ui] = best
    out_share[vi, ui] = best_share
    return out, out_share


@pytest.mark.parametrize("close_px", [1, 5, 9])
@pytest.mark.parametrize("seed", range(3))
def test_blob_widths_on_slab_crops_equal_the_whole_image(seed: int, close_px: int) -> None:
    from monohazard.cues.sweep_surfaces import blob_widths

    rng = np.random.default_rng(30 + seed)
    h, w = 70, 90
    # sparse clusters at several ranges, some touching the region's borders
    band = np.zeros((h, w), bool)
    r_img = np.zeros((h, w))
    for _ in range(8):
        v, u = int(rng.integers(-5, h)), int(rng.integers(-5, w))
        dv, du = int(rng.integers(2, 15)), int(rng.integers(2, 25))
        patch = rng.random((dv, du)) < 0.3
        sv, su = slice(max(v, 0), min(v + dv, h)), slice(max(u, 0), min(u + du, w))
        p = patch[: sv.stop - sv.start, : su.stop - su.start]
        band[sv, su] |= p
        r_img[sv, su] = np.where(p, rng.uniform(0.8, 4.0), r_img[sv, su])
    az = np.linspace(-0.7, 0.7, w)[None, :] + rng.normal(0, 1e-3, (h, w))
    flag = rng.random((h, w)) < 0.5
    got = blob_widths(band, r_img, az, close_px, 0.5, flag)
    ref = _blob_widths_whole_image(band, r_img, az, close_px, 0.5, flag)
    assert band.sum() > 100 and np.count_nonzero(got[0] > 0) > 50
    np.testing.assert_array_equal(got[0], ref[0])
    np.testing.assert_array_equal(got[1], ref[1])


def test_wide_band_floor_beneath_flag_equals_next_floor_range() -> None:
    """``beneath`` from each column's last floor row = isfinite(next_floor_range) of the finite ranges."""
    import monohazard.cues.sweep_surfaces as ss

    acc, z, r_fp, _, rays = _readings(5)
    band = (z >= 0.3) & np.isfinite(r_fp)
    cfg = ss.SweepSurfacesConfig(min_band_width=0.3, floor_below_share=0.3)
    got = ss.wide_band_readings(acc, band, z, r_fp, rays, floor_tolerance=0.06, config=cfg)
    seen: list[np.ndarray] = []
    orig = ss.blob_widths

    def spy(*a: object, **k: object) -> tuple[np.ndarray, np.ndarray]:
        seen.append(np.asarray(a[5]))
        return orig(*a, **k)  # type: ignore[arg-type]

    ss.blob_widths = spy  # type: ignore[assignment]
    try:
        again = ss.wide_band_readings(acc, band, z, r_fp, rays, floor_tolerance=0.06, config=cfg)
    finally:
        ss.blob_widths = orig
    floor_img = np.zeros(acc.shape, bool)
    floor_img[acc] = np.abs(z) <= 0.06
    r_img = np.zeros(acc.shape)
    r_img[acc] = np.nan_to_num(r_fp, nan=0.0)
    ref = np.isfinite(ss.next_floor_range(floor_img, np.where(floor_img, r_img, np.nan)))
    assert 0 < ref.sum() < ref.size
    np.testing.assert_array_equal(seen[0], ref)
    np.testing.assert_array_equal(got, again)
    assert 0 < got.sum() < band.sum()


@pytest.mark.parametrize("seed", range(4))
def test_scaled_median_equals_np_median_of_the_scaled_costs(seed: int) -> None:
    from monohazard.cues.multibaseline_sweep import scaled_median

    rng = np.random.default_rng(seed)
    for _ in range(300):
        n = int(rng.integers(1, 500))
        raw = rng.integers(0, int(rng.choice([3, 200, 65536])), n).astype(np.uint16)
        unit = float(rng.uniform(1e-6, 1.0))
        assert scaled_median(raw, unit) == float(np.median(raw.astype(np.float64) * unit))


def test_the_sweep_cue_caches_its_region_ray_terms() -> None:
    from monohazard.cues.base import CueSetup
    from monohazard.cues.multibaseline_sweep import MultiBaselineSweepConfig, MultiBaselineSweepCue
    from monohazard.geometry.camera import Mounting, PinholeCamera

    cam = PinholeCamera(fx=500.0, fy=500.0, cx=319.5, cy=239.5, width=640, height=480)
    cue = MultiBaselineSweepCue(
        MultiBaselineSweepConfig(),
        CueSetup(camera=cam, mounting=Mounting(height=1.0, pitch=np.deg2rad(10.0)), resolution=0.05),
    )
    region = cue.rays_base[cue.row0 :]
    assert 0 < cue.row0 < cue.work.height
    np.testing.assert_array_equal(cue._rays_h(cue.row0), np.hypot(region[..., 0], region[..., 1]))
    np.testing.assert_array_equal(cue._region_azimuth, np.arctan2(region[..., 1], region[..., 0]))
    other = cue.rays_base[cue.row0 + 3 :]
    np.testing.assert_array_equal(cue._rays_h(cue.row0 + 3), np.hypot(other[..., 0], other[..., 1]))


def _slope_support_before(
    height: np.ndarray, rng: np.ndarray, tau: float, cfg: object, remembered: np.ndarray | None
) -> np.ndarray:
    """slope_support as computed before session 6: full-region anchors and anchor heights."""
    import cv2

    from monohazard.cues.sweep_surfaces import nearest_at_or_below

    c = cfg  # SweepSurfacesConfig
    valid = np.isfinite(height) & np.isfinite(rng)
    with np.errstate(invalid="ignore"):
        dh = np.abs(height)
        floor = valid & (dh <= tau)
        cand = valid & ~floor & (dh <= c.max_ramp_height)  # type: ignore[attr-defined]
    k = (1, c.solid_rows)  # type: ignore[attr-defined]
    n_floor = cv2.boxFilter(floor.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    n_valid = cv2.boxFilter(valid.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    sum_h = cv2.boxFilter(np.where(floor, height, 0.0).astype(np.float32), -1, k, normalize=False, borderType=0)
    anchor = floor & (n_floor >= c.solid_fraction * np.maximum(n_valid, 1.0))  # type: ignore[attr-defined]
    h_anchor = sum_h / np.maximum(n_floor, 1.0)
    if remembered is not None:
        with np.errstate(invalid="ignore"):
            seen = cand & (np.abs(height - remembered) <= c.anchor_noise + 0.01)  # type: ignore[attr-defined]
        anchor |= seen
        h_anchor = np.where(seen, remembered, h_anchor)
    a = nearest_at_or_below(anchor)
    vi, ui = np.nonzero(cand)
    av = a[vi, ui]
    ok = av < height.shape[0]
    vi, ui, av = vi[ok], ui[ok], av[ok]
    r_a, h_a = rng[av, ui], h_anchor[av, ui]
    tan_max = float(np.tan(np.radians(c.max_slope_deg)))  # type: ignore[attr-defined]
    cone = np.abs(height[vi, ui] - h_a) <= np.maximum(rng[vi, ui] - r_a, 0.0) * tan_max + c.anchor_noise  # type: ignore[attr-defined]
    support = floor.copy()
    support[vi[cone], ui[cone]] = True
    return support


@pytest.mark.parametrize("with_memory", [False, True])
@pytest.mark.parametrize("seed", range(3))
def test_slope_support_at_the_candidates_equals_the_full_region_rule(seed: int, with_memory: bool) -> None:
    from monohazard.cues.sweep_surfaces import SweepSurfacesConfig, slope_support

    rng_ = np.random.default_rng(70 + seed)
    h, w = 80, 60
    rows = np.arange(h)[:, None] + np.zeros((1, w))
    r_img = 4.5 - 3.0 * rows / h
    # floor near the camera (large rows), a 5 deg ramp and a drop farther on, noise 2 cm, 30 % missing
    height = np.where(rows > 50, 0.0, np.where(rows > 25, 0.087 * (r_img - r_img[50, 0]), -0.25))
    height = height + rng_.normal(0.0, 0.02, (h, w))
    height[rng_.random((h, w)) < 0.3] = np.nan
    remembered = None
    if with_memory:
        remembered = np.where(rng_.random((h, w)) < 0.2, height + rng_.normal(0, 0.01, (h, w)), np.nan)
    cfg = SweepSurfacesConfig()
    got = slope_support(height, r_img, floor_tolerance=0.06, config=cfg, remembered=remembered)
    ref = _slope_support_before(height, r_img, 0.06, cfg, remembered)
    with np.errstate(invalid="ignore"):
        assert np.count_nonzero(ref & (np.abs(height) > 0.06)) > 20  # ramp readings are support: the test bites
    np.testing.assert_array_equal(got, ref)


@pytest.mark.parametrize("seed", range(4))
def test_behind_faces_on_the_rows_down_to_the_last_below_reading_equals_the_whole_region(seed: int) -> None:
    import cv2

    from monohazard.cues.sweep_faces import behind_faces

    rng_ = np.random.default_rng(80 + seed)
    h, w = 70, 50
    height = rng_.choice([-0.3, 0.0, 0.5], size=(h, w), p=[0.2, 0.6, 0.2]) + rng_.normal(0, 0.01, (h, w))
    height[int(rng_.integers(10, h)) :] = 0.0  # no below-floor reading near the camera: rows are skipped
    rng_img = rng_.uniform(0.5, 4.5, (h, w))
    r_cross = rng_.uniform(0.5, 4.5, (h, w))
    certain = rng_.random((h, w)) < 0.8
    got = behind_faces(height, rng_img, r_cross, floor_tolerance=0.06, min_height=0.1, columns=3, certain=certain)
    # the code before: erosion and running minimum over every row
    valid = np.isfinite(height) & np.isfinite(rng_img)
    below, solid = valid & (height < -0.06), valid & (height >= 0.1) & certain
    r_q = cv2.erode(np.where(solid, rng_img, np.inf).astype(np.float32), np.ones((1, 7), np.uint8), borderValue=np.inf)
    ref = below & (r_cross >= np.minimum.accumulate(r_q, axis=0))
    assert 0 < ref.sum() < below.sum()
    np.testing.assert_array_equal(got, ref)


def test_edge_fill_by_binary_search_equals_the_running_extrema() -> None:
    from monohazard.cues.base import CueSetup
    from monohazard.cues.multibaseline_sweep import MultiBaselineSweepConfig, MultiBaselineSweepCue, SweepVolume
    from monohazard.geometry.camera import Mounting, PinholeCamera

    cam = PinholeCamera(fx=500.0, fy=500.0, cx=319.5, cy=239.5, width=640, height=480)
    cue = MultiBaselineSweepCue(
        MultiBaselineSweepConfig(),
        CueSetup(camera=cam, mounting=Mounting(height=1.0, pitch=np.deg2rad(10.0)), resolution=0.05),
    )
    rows_n, w = cue.work.height - cue.row0, cue.work.width
    rng_ = np.random.default_rng(90)
    # floor near the camera, a lower level (-0.3 m) farther on, unaccepted pixels between and scattered
    rows = np.arange(rows_n)[:, None] + np.zeros((1, w), int)
    lip = rng_.integers(rows_n // 4, rows_n // 2, w)[None, :]
    height = np.where(rows >= lip, 0.0, -0.3) + rng_.normal(0, 0.01, (rows_n, w))
    height[(rows >= lip - 4) & (rows < lip + 3)] = np.nan
    height[rng_.random((rows_n, w)) < 0.2] = np.nan
    best = rng_.integers(0, len(cue.planes), (rows_n, w)).astype(np.intp)
    vol = SweepVolume(
        row0=cue.row0,
        height=height,
        sigma_h=np.full((rows_n, w), 0.02),
        best=best,
        cost=np.zeros((1, rows_n, w), np.uint16),
        unit=1.0,
        accepted=np.isfinite(height),
    )
    dropped = rng_.random((rows_n, w)) < 0.1
    got = cue._edge_fill(vol, dropped)
    # the code before: nearest labelled rows strictly below / above from running extrema over the region
    ev = cue.cfg.evidence
    r0 = cue.r_cross[cue.row0 :]
    with np.errstate(invalid="ignore"):
        is_floor, is_below = np.abs(height) <= ev.floor_tolerance, height < -ev.floor_tolerance
    lab = is_floor | is_below
    rr = np.arange(rows_n)[:, None]
    nb = np.minimum.accumulate(np.where(lab, rr, rows_n)[::-1], axis=0)[::-1]
    nb = np.vstack([nb[1:], np.full((1, w), rows_n)])
    na = np.maximum.accumulate(np.where(lab, rr, -1), axis=0)
    na = np.vstack([np.full((1, w), -1), na[:-1]])
    gap = ~lab & (nb < rows_n) & (na >= 0) & np.isfinite(r0)
    gv, gu = np.nonzero(gap)
    fb, fa = nb[gv, gu], na[gv, gu]
    r_f, r_c = r0[fb, gu], r0[fa, gu]
    keep = (
        is_floor[fb, gu]
        & is_below[fa, gu]
        & (r_c - r_f <= ev.edge_fill)
        & (r0[gv, gu] >= r_f + ev.edge_fill_margin)
        & ((cue._plane_heights[best[gv, gu]] < -ev.floor_tolerance) | ev.fill_any_best | dropped[gv, gu])
    )
    assert got is not None and keep.sum() > 50
    m = np.zeros_like(gap)
    m[gv[keep], gu[keep]] = True
    np.testing.assert_array_equal(got[0], m)
    np.testing.assert_array_equal(got[1], height[fa[keep], gu[keep]])
    np.testing.assert_array_equal(got[2], 0.02**2 + ev.height_noise**2)


# session 7 ("Speed, session 7" in BENCHMARKS.md)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_union_cells_equals_chained_union1d(seed: int) -> None:
    from monohazard.cues.multibaseline_sweep import union_cells

    rng = np.random.default_rng(seed)
    n_cells = 400
    for _ in range(50):
        parts = [
            rng.integers(0, n_cells, size=int(rng.integers(0, 60))).astype(np.intp)
            for _ in range(int(rng.integers(1, 4)))
        ]
        ref = parts[0]
        for p in parts[1:]:
            ref = np.union1d(ref, p)
        ref = np.unique(ref)  # a single part: union1d was never called on it, but the result is its unique values
        out = union_cells(n_cells, *parts)
        assert out.dtype == np.intp
        np.testing.assert_array_equal(out, ref)
    assert union_cells(n_cells, np.zeros(0, np.intp), np.zeros(0, np.intp)).size == 0


def test_spread_normalized_fields_equal_the_single_field_formula() -> None:
    import cv2

    from monohazard.cues.flow_field import spread_normalized, spread_normalized_fields

    def reference(values: np.ndarray, conf: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
        """spread_normalized as it was before session 7 (every blur made per field)."""
        v = values.astype(np.float32)
        c = conf.astype(np.float32)
        num = cv2.GaussianBlur(v * c, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
        den = cv2.GaussianBlur(c, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
        one = cv2.GaussianBlur(np.ones_like(c), (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
        with np.errstate(divide="ignore", invalid="ignore"):
            filled = np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)
            filled = np.where(c > 0.5, v, filled)
            density = np.clip(den / np.maximum(one, 1e-6), 0.0, 1.0)
        return filled.astype(np.float64), density.astype(np.float64)

    rng = np.random.default_rng(7)
    for sigma in (0.8, 1.5, 3.0):
        conf = (rng.random((24, 32)) < rng.uniform(0.02, 0.9)).astype(np.float64)
        a, b = rng.normal(0.0, 2.0, (24, 32)), np.abs(rng.normal(0.0, 1.0, (24, 32)))
        (fa, fb), dens = spread_normalized_fields([a, b], conf, sigma)
        for f, v in ((fa, a), (fb, b)):
            ref_f, ref_d = reference(v, conf, sigma)
            np.testing.assert_array_equal(f, ref_f)
            np.testing.assert_array_equal(dens, ref_d)
            single_f, single_d = spread_normalized(v, conf, sigma)
            np.testing.assert_array_equal(single_f, ref_f)
            np.testing.assert_array_equal(single_d, ref_d)


@pytest.mark.parametrize("n", [1, 7, 300, 4000, 20000])
def test_unique_inverse_equals_np_unique(n: int) -> None:
    from monohazard.grids.evidence import unique_inverse

    rng = np.random.default_rng(n)
    n_cells = 240 * 240
    flat = rng.integers(0, n_cells, size=n).astype(np.intp)
    flat[: n // 3] = flat[n // 3 : 2 * (n // 3)]  # repeats
    flat[-1] = n_cells - 1  # the last cell
    cells, idx = unique_inverse(flat, n_cells)
    ref_cells, ref_idx = np.unique(flat, return_inverse=True)
    assert cells.dtype == ref_cells.dtype and idx.dtype == ref_idx.dtype
    np.testing.assert_array_equal(cells, ref_cells)
    np.testing.assert_array_equal(idx, ref_idx)


# ---------------------------------------------------------------------------------------------- session 8


@pytest.mark.parametrize("with_motion", [False, True])
def test_flow_cue_silent_frames_equal_the_dense_chain(with_motion: bool) -> None:
    """Frames the flow cue skips the dense chain for (below_min_density) give what the dense chain gives.

    Grid confidences from a few isolated supported cells (density < min_density everywhere) to clusters
    (density above it): every frame the predicate passes must yield all-zero LLRs and no edge through
    the full chain, with the observation equal to :func:`silent_observation`'s array for array; frames
    just past the threshold must not pass it, and both kinds must occur.
    """
    from monohazard.cues.flow_edges import below_min_density, evidence_from_flow, grid_field, spread_field
    from monohazard.cues.flow_grid_evidence import flow_observation, silent_observation
    from tests.cues.synth import HPlane, Scene, VPlane, frame_pair_context

    ctx, setup = frame_pair_context(Scene(hplanes=[HPlane(0.0)], vplanes=[VPlane(6.0)]), with_motion=with_motion)
    cfg = FlowDiscontinuityConfig()
    cue = FlowDiscontinuityCue(cfg, setup)
    geom = cue.geom
    gh, gw = geom.grid_shape
    prev_T_curr = None if ctx.motion is None else np.asarray(ctx.motion.prev_T_curr, np.float64)
    rng = np.random.default_rng(31 + with_motion)
    silent = loud = 0
    for trial in range(60):
        conf = np.zeros((gh, gw))
        n_blobs = 1 + trial % 6
        side = 1 + trial // 12  # blob side in cells: 1 (isolated cells) .. 5
        for _ in range(n_blobs):
            i, j = int(rng.integers(gh // 2, gh - side + 1)), int(rng.integers(0, gw - side + 1))
            conf[i : i + side, j : j + side] = 1.0
        # floor-like flow (the residual's quiet pixels need it) with noise
        flow = rng.normal(0.0, 0.05, (gh, gw, 2)) + np.array([0.0, 1.0])
        gf = grid_field(flow, conf, prev_T_curr, geom, cfg.min_flow)
        assert gf is not None
        ev = evidence_from_flow(flow, conf, prev_T_curr, geom, cfg)
        assert ev is not None
        if not below_min_density(spread_field(gf, cfg), cfg):
            loud += int(np.any(ev.llr_drop != 0))
            continue
        silent += 1
        assert not np.any(ev.strength) and not np.any(ev.llr_drop) and not np.any(ev.llr_over)
        full = flow_observation(ev, ctx.window, ctx.odom_T_base, prev_T_curr is not None, geom, cfg, setup)
        fast = silent_observation(ctx.window, ctx.odom_T_base, geom, cfg, setup)
        for hz in (HazardClass.DROPOFF, HazardClass.OVERHANG):
            for a, b in ((full.llr[hz], fast.llr[hz]), (full.observed[hz], fast.observed[hz])):
                assert a.dtype == b.dtype
                np.testing.assert_array_equal(a, b)
            assert full.image_llr[hz].dtype == fast.image_llr[hz].dtype
            np.testing.assert_array_equal(full.image_llr[hz], fast.image_llr[hz])
    # both kinds of frame occur, and frames past the threshold carry readings
    assert silent >= 10 and loud >= 10
    # the confidence mask off: edges need no support, the predicate never passes
    unmasked = cfg.model_copy(update={"confidence_mask": False})
    assert not below_min_density(spread_field(gf, unmasked), unmasked)
