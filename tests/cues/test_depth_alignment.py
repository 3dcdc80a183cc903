"""Floor alignment of relative / inverse-relative depth: recovery of a known scale and shift."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from monohazard.cues.depth_alignment import (
    FloorAligner,
    FloorAlignmentConfig,
    apply_alignment,
    fit_floor_alignment,
    floor_region,
)
from monohazard.cues.depth_models import DepthKind, output_camera
from monohazard.geometry.camera import Mounting, PinholeCamera
from tests.cues.cnn_helpers import render_depth

CAM = PinholeCamera.from_fov(320, 240, 90.0)
MOUNT = Mounting(height=1.0, pitch=np.radians(20.0))
W, H = 160, 120  # depth-map size
CAM_OUT = output_camera(CAM, W, H)
# drop edge chosen so that >= 30 % of the alignment region's pixels look into the drop
DROP_X = 1.4


def to_pred(z: np.ndarray, kind: DepthKind, s: float, b: float) -> np.ndarray:
    """Invert the model: relative z = s p + b, inverse 1/z = s p + b."""
    t = 1.0 / z if kind is DepthKind.INVERSE_RELATIVE else z
    return (t - b) / s


TRUTH = {DepthKind.RELATIVE: (0.37, 0.8), DepthKind.INVERSE_RELATIVE: (0.02, 0.05)}


def drop_fraction(cfg: FloorAlignmentConfig) -> float:
    reg = floor_region(CAM_OUT, MOUNT.base_T_cam, cfg)
    z_true = render_depth(CAM_OUT, MOUNT, drop_x=DROP_X)[reg.rows, reg.cols]
    return float(np.mean(np.abs(z_true - reg.depth) > 0.05 * reg.depth))


def test_floor_region_depth_matches_rendered_floor() -> None:
    cfg = FloorAlignmentConfig()
    reg = floor_region(CAM_OUT, MOUNT.base_T_cam, cfg)
    assert reg.depth.size > 500
    z = render_depth(CAM_OUT, MOUNT, drop_x=None, wall_x=None)
    np.testing.assert_allclose(reg.depth, z[reg.rows, reg.cols], rtol=1e-9)
    # every sample is below the horizon and within the configured range band
    assert np.all(reg.depth > 0)


def test_scene_really_has_thirty_percent_outliers() -> None:
    frac = drop_fraction(FloorAlignmentConfig())
    assert 0.30 <= frac <= 0.45, frac


@pytest.mark.parametrize("kind", [DepthKind.RELATIVE, DepthKind.INVERSE_RELATIVE])
def test_recovers_scale_and_shift_within_one_percent_with_drop_outliers(kind: DepthKind) -> None:
    s, b = TRUTH[kind]
    z = render_depth(CAM_OUT, MOUNT, drop_x=DROP_X, wall_x=8.0)
    pred = to_pred(z, kind, s, b)
    res = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam).fit(pred, kind)
    assert res.ok, res.reason
    assert abs(res.scale / s - 1.0) < 0.01
    assert abs(res.shift / b - 1.0) < 0.01
    assert 0.55 < res.inlier_fraction < 0.70  # the drop pixels (>= 30 %) are rejected
    assert res.residual < 1e-6
    np.testing.assert_allclose(apply_alignment(pred, kind, res), z, rtol=0.01)


@pytest.mark.parametrize("kind", [DepthKind.RELATIVE, DepthKind.INVERSE_RELATIVE])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_alignment_within_one_percent_with_noise_and_outliers(kind: DepthKind, seed: int) -> None:
    """0.5 % per-pixel depth noise plus the >= 30 % drop outliers.

    The scale and the aligned floor depth come back within 1 %. The shift is an intercept
    extrapolated to p = 0, far outside the data for inverse depth (t = 1/z in [0.3, 1.0],
    b = 0.05), so it is checked against the size of the target instead: |db| < 1 % of mean t.
    """
    s, b = TRUTH[kind]
    z = render_depth(CAM_OUT, MOUNT, drop_x=DROP_X, wall_x=8.0)
    z_noisy = z * (1.0 + 0.005 * np.random.default_rng(seed).standard_normal(z.shape))
    pred = to_pred(z_noisy, kind, s, b)
    aligner = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam)
    res = aligner.fit(pred, kind)
    assert res.ok, res.reason
    assert abs(res.scale / s - 1.0) < 0.01
    reg = aligner.region(pred.shape)
    t = 1.0 / reg.depth if kind is DepthKind.INVERSE_RELATIVE else reg.depth
    assert abs(res.shift - b) < 0.01 * float(np.mean(t))
    assert 0.55 < res.inlier_fraction < 0.70
    assert 0.003 < res.residual < 0.008  # ~ the injected noise
    zm = apply_alignment(pred, kind, res)
    floor = np.abs(z - render_depth(CAM_OUT, MOUNT, drop_x=None, wall_x=8.0)) < 1e-9
    rel = np.abs(zm / z - 1.0)[floor & (z < 3.5)]
    assert np.median(rel) < 0.01


def test_plain_least_squares_would_be_biased_by_the_drop() -> None:
    """Guards the test itself: without robustness the drop pixels move the fit by > 1 %."""
    s, b = TRUTH[DepthKind.RELATIVE]
    reg = floor_region(CAM_OUT, MOUNT.base_T_cam, FloorAlignmentConfig())
    z = render_depth(CAM_OUT, MOUNT, drop_x=DROP_X)
    p = to_pred(z, DepthKind.RELATIVE, s, b)[reg.rows, reg.cols]
    A = np.column_stack([p, np.ones_like(p)])
    s_ls, _ = np.linalg.lstsq(A, reg.depth, rcond=None)[0]
    assert abs(s_ls / s - 1.0) > 0.05


def test_deterministic_with_seed() -> None:
    z = render_depth(CAM_OUT, MOUNT, drop_x=DROP_X)
    pred = to_pred(z * (1 + 0.01 * np.random.default_rng(0).standard_normal(z.shape)), DepthKind.RELATIVE, 1.0, 0.0)
    a = FloorAligner(FloorAlignmentConfig(seed=7), CAM, MOUNT.base_T_cam)
    r1, r2 = a.fit(pred, DepthKind.RELATIVE), a.fit(pred, DepthKind.RELATIVE)
    assert r1 == r2


def test_rejects_anticorrelated_prediction() -> None:
    z = render_depth(CAM_OUT, MOUNT)
    res = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam).fit(-z, DepthKind.RELATIVE)
    assert not res.ok
    assert "positive scale" in res.reason


def test_rejects_noise_prediction() -> None:
    pred = np.random.default_rng(1).uniform(0.0, 1.0, (H, W))
    res = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam).fit(pred, DepthKind.RELATIVE)
    assert not res.ok
    assert res.reason


def test_rejects_when_most_of_the_region_is_clutter() -> None:
    z = render_depth(CAM_OUT, MOUNT)
    rng = np.random.default_rng(5)
    clutter = rng.random(z.shape) < 0.7
    z = np.where(clutter, rng.uniform(0.3, 6.0, z.shape), z)
    res = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam).fit(z, DepthKind.RELATIVE)
    assert not res.ok
    assert "inlier" in res.reason


def test_lower_plane_filling_the_region_is_ambiguous() -> None:
    """Known limitation, pinned down: a drop whose lower floor fills most of the near region.

    The lower floor is a plane parallel to the floor, so its depth is the floor depth times
    (h + D) / h at every pixel: affine-invariant depth cannot tell it from the floor, and the
    fit snaps onto it (s = h / (h + D)). Only metric models or a temporal prior on s catch it.
    """
    h, D = 1.0, 0.5
    z = render_depth(CAM_OUT, MOUNT, drop_x=0.9, drop_depth=D)
    res = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam).fit(z, DepthKind.RELATIVE)
    assert res.ok
    assert res.scale == pytest.approx(h / (h + D), rel=1e-6)


def test_rejects_constant_prediction() -> None:
    res = fit_floor_alignment(np.ones(500), np.linspace(1, 3, 500), DepthKind.RELATIVE, FloorAlignmentConfig())
    assert not res.ok
    assert "constant" in res.reason


def test_rejects_too_few_pixels() -> None:
    res = fit_floor_alignment(np.arange(5.0), np.arange(1.0, 6.0), DepthKind.RELATIVE, FloorAlignmentConfig())
    assert not res.ok
    assert "too few" in res.reason


def test_rejects_degenerate_depth_span() -> None:
    cfg = FloorAlignmentConfig(min_depth_ratio=1.3)
    z = np.linspace(2.0, 2.2, 400)
    res = fit_floor_alignment(z, z, DepthKind.RELATIVE, cfg)
    assert not res.ok
    assert "span" in res.reason


def test_nan_predictions_are_ignored() -> None:
    z = np.linspace(0.5, 3.0, 600)
    p = z.copy()
    p[::7] = np.nan
    res = fit_floor_alignment(p, z, DepthKind.RELATIVE, FloorAlignmentConfig())
    assert res.ok
    assert res.n_samples == int(np.isfinite(p).sum())


def test_inverse_alignment_maps_nonpositive_disparity_to_no_reading() -> None:
    z = render_depth(CAM_OUT, MOUNT, wall_x=None)  # sky above the horizon: depth inf
    s, b = TRUTH[DepthKind.INVERSE_RELATIVE]
    pred = to_pred(z, DepthKind.INVERSE_RELATIVE, s, b)
    res = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam).fit(pred, DepthKind.INVERSE_RELATIVE)
    assert res.ok
    zm = apply_alignment(pred, DepthKind.INVERSE_RELATIVE, res)
    assert np.all(np.isnan(zm[~np.isfinite(z)]) | (zm[~np.isfinite(z)] > 1e3))
    fin = np.isfinite(z)
    np.testing.assert_allclose(zm[fin], z[fin], rtol=1e-4)


def test_config_rejects_inverted_ranges() -> None:
    with pytest.raises(ValidationError, match="near_range"):
        FloorAlignmentConfig(min_range=3.0, near_range=2.0)
    with pytest.raises(ValidationError, match="extra"):
        FloorAlignmentConfig(foo=1)  # type: ignore[call-arg]


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    s=st.floats(0.05, 20.0),
    b=st.floats(-2.0, 2.0),
    kind=st.sampled_from([DepthKind.RELATIVE, DepthKind.INVERSE_RELATIVE]),
)
def test_alignment_recovers_any_affine_map(s: float, b: float, kind: DepthKind) -> None:
    z = render_depth(CAM_OUT, MOUNT, drop_x=DROP_X, wall_x=8.0)
    t = 1.0 / z if kind is DepthKind.INVERSE_RELATIVE else z
    res = FloorAligner(FloorAlignmentConfig(), CAM, MOUNT.base_T_cam).fit((t - b) / s, kind)
    assert res.ok, res.reason
    assert res.scale == pytest.approx(s, rel=0.01)
    assert res.shift == pytest.approx(b, rel=0.01, abs=1e-6)
