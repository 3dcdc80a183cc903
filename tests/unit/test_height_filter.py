"""Per-cell support-height filters: Kalman update, outlier gating, bounded certainty, window moves."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ndtr

from monohazard.grids.height_filter import EvidenceLedger, HeightFilter, HeightFilterConfig, competing_mode_weight
from monohazard.grids.window import GridWindow

WIN = GridWindow(resolution=0.05, rows=20, cols=30, origin_i=-10, origin_j=-10)


def _filter(**kw: float) -> HeightFilter:
    f = HeightFilter(HeightFilterConfig(**kw))
    f.align(WIN)
    return f


def test_converges_to_the_mean_with_shrinking_variance() -> None:
    rng = np.random.default_rng(3)
    f = _filter(min_std=0.001)
    cell = np.array([45])
    for _ in range(200):
        f.update(cell, np.array([-0.2 + rng.normal(0, 0.05)]), np.array([0.05**2]))
    assert abs(float(f.mu.reshape(-1)[45]) + 0.2) < 0.02
    # var ~ r / n for n independent readings
    assert float(f.var.reshape(-1)[45]) == pytest.approx(0.05**2 / 200, rel=0.3)
    assert int(f.n.reshape(-1)[45]) >= 195  # a few 3-sigma readings are gated


def test_readings_of_one_frame_count_once() -> None:
    f = _filter()
    f.update(np.full(50, 7), np.zeros(50), np.full(50, 0.04**2))
    assert int(f.n.reshape(-1)[7]) == 1
    assert float(f.var.reshape(-1)[7]) == pytest.approx(0.04**2, rel=1e-5)


def test_single_outlier_is_gated_and_a_real_change_takes_over() -> None:
    f = _filter()
    cell = np.array([3])
    r = np.array([0.02**2])
    for _ in range(10):
        f.update(cell, np.array([0.0]), r)
    f.update(cell, np.array([-0.4]), r)
    assert abs(float(f.mu.reshape(-1)[3])) < 1e-6  # not fused
    assert float(f.var.reshape(-1)[3]) > 0.02**2  # but the estimate is in doubt
    for _ in range(6):
        f.update(cell, np.array([-0.4]), r)
    assert float(f.mu.reshape(-1)[3]) < -0.3  # the surface really changed


def test_repeated_error_stays_uncertain() -> None:
    """1000 identical readings 3 cm below the drop threshold do not make a cell certain."""
    f = _filter(systematic_std=0.03)
    for _ in range(1000):
        f.update(np.array([0]), np.array([-0.03]), np.array([0.02**2]))
    p = float(f.probability_below(-0.06).reshape(-1)[0])
    # P(support < -0.06) with std >= systematic_std: Phi((-0.06 + 0.03) / 0.03) ~ 0.16 at most
    assert p <= float(ndtr(-0.03 / np.hypot(0.03, 0.01))) + 1e-6
    assert p > 0.05


def test_moves_with_the_window_by_whole_cells() -> None:
    f = _filter()
    f.update(np.array([5 * WIN.cols + 7]), np.array([-0.3]), np.array([1e-4]))
    moved = GridWindow(WIN.resolution, WIN.rows, WIN.cols, WIN.origin_i + 2, WIN.origin_j - 1)
    f.align(moved)
    # tiling cell (origin_i + 7, origin_j + 5) is now at column 5, row 6
    assert float(f.mu[6, 5]) == pytest.approx(-0.3)
    assert int(np.isfinite(f.mu).sum()) == 1
    assert int(f.n[6, 5]) == 1
    far = GridWindow(WIN.resolution, WIN.rows, WIN.cols, WIN.origin_i + 100, WIN.origin_j)
    f.align(far)
    assert not np.isfinite(f.mu).any()


def test_ledger_sends_only_changes_and_sums_to_the_target() -> None:
    led = EvidenceLedger()
    led.align(WIN)
    total = np.zeros(WIN.shape, np.float32)
    rng = np.random.default_rng(0)
    defined = np.zeros(WIN.shape, bool)
    defined[2:8, 3:9] = True
    target = np.zeros(WIN.shape, np.float32)
    for _ in range(5):
        target = rng.normal(0, 1, WIN.shape).astype(np.float32)
        delta, changed = led.changes(target, defined)
        total += delta
        assert not changed[~defined].any()
    assert np.allclose(total[defined], target[defined], atol=1e-5)
    delta, changed = led.changes(target, defined)
    assert not changed.any() and not delta.any()


def test_errors_name_the_problem() -> None:
    f = HeightFilter()
    with pytest.raises(ValueError, match="call align"):
        f.update(np.array([0]), np.array([0.0]), np.array([1.0]))
    f.align(WIN)
    with pytest.raises(ValueError, match="differ in shape"):
        f.update(np.array([0, 1]), np.array([0.0]), np.array([1.0]))
    with pytest.raises(ValueError, match="outside the window"):
        f.update(np.array([WIN.rows * WIN.cols]), np.array([0.0]), np.array([1.0]))


def test_seen_counts_gated_frames_and_moves_with_the_window() -> None:
    f = _filter()
    cell = np.array([45])
    for _ in range(4):
        f.update(cell, np.zeros(1), np.array([0.01**2]))
    f.update(cell, np.array([-0.3]), np.array([0.01**2]))  # gated out: not fused, but seen
    assert int(f.n.reshape(-1)[45]) == 4
    assert int(f.seen.reshape(-1)[45]) == 5
    f.align(GridWindow(resolution=0.05, rows=20, cols=30, origin_i=-9, origin_j=-10))
    assert int(f.seen.reshape(-1)[44]) == 5


def test_competing_mode_counts_only_when_confirmed_and_holding_its_share() -> None:
    n_mode = np.array([0, 2, 3, 3, 6])
    seen = np.array([5, 2, 10, 6, 6])
    w = competing_mode_weight(n_mode, seen, confirm_count=3, min_share=0.5)
    # no mode; too few frames; 3 of 10 frames < half; 3 of 6 = half; all frames
    np.testing.assert_array_equal(w, [0.0, 0.0, 0.0, 1.0, 1.0])


def test_a_measured_floor_reading_replaces_an_estimate_of_fills_alone() -> None:
    """Provenance: edge-fill (inferred) readings cannot gate out a measured floor reading."""
    r = np.array([0.02**2])
    cell = np.array([12])
    for refute in (0.0, 0.06):
        f = _filter()
        for z in (-0.15, -0.2):
            f.update(cell, np.array([z]), r, inferred=np.array([True]))
        assert bool(f.inferred_only.reshape(-1)[12]) and int(f.n.reshape(-1)[12]) == 2
        f.update(cell, np.array([0.0]), r, inferred=np.array([False]), refute_band=refute)
        mu = float(f.mu.reshape(-1)[12])
        if refute == 0.0:
            assert mu < -0.15  # the plain rule: gated out as an outlier
        else:
            # mu = z, var = max(r, min_std^2), n = 1
            assert mu == 0.0 and int(f.n.reshape(-1)[12]) == 1
            assert float(f.var.reshape(-1)[12]) == pytest.approx(0.02**2, rel=1e-5)
        assert not bool(f.inferred_only.reshape(-1)[12])  # a measured reading clears the flag
        assert int(f.seen.reshape(-1)[12]) == 3


def test_fills_stay_gated_by_a_measured_estimate_and_only_floor_readings_refute() -> None:
    r = np.array([0.02**2])
    f = _filter()
    floor, deep = np.array([3]), np.array([4])
    for _ in range(3):
        f.update(floor, np.array([0.0]), r)
    # an inferred -0.2 on a measured floor cell: gated out as before (the estimate only put in doubt)
    f.update(floor, np.array([-0.2]), r, inferred=np.array([True]), refute_band=0.06)
    assert float(f.mu.reshape(-1)[3]) == 0.0 and int(f.n.reshape(-1)[3]) == 3
    assert not bool(f.inferred_only.reshape(-1)[3])
    # a measured reading below the floor does not refute a fill (both say the floor is missing): plain rule
    f.update(deep, np.array([-0.9]), np.array([0.05**2]), inferred=np.array([True]), refute_band=0.06)
    f.update(deep, np.array([-0.11]), r, inferred=np.array([False]), refute_band=0.06)
    assert float(f.mu.reshape(-1)[4]) == pytest.approx(-0.9)
    assert not bool(f.inferred_only.reshape(-1)[4])


def test_a_frame_with_measured_and_inferred_readings_of_a_cell_is_measured() -> None:
    f = _filter()
    flat = np.array([9, 9, 10])
    z = np.array([-0.1, -0.2, -0.2])
    r = np.full(3, 0.02**2)
    cells = f.update(flat, z, r, inferred=np.array([False, True, True]), refute_band=0.06)
    np.testing.assert_array_equal(cells, [9, 10])
    # merged as before: z = sum w z / sum w
    assert float(f.mu.reshape(-1)[9]) == pytest.approx(-0.15, abs=1e-6)
    assert not bool(f.inferred_only.reshape(-1)[9]) and bool(f.inferred_only.reshape(-1)[10])
    moved = GridWindow(WIN.resolution, WIN.rows, WIN.cols, WIN.origin_i - 1, WIN.origin_j)
    f.align(moved)
    assert bool(f.inferred_only.reshape(-1)[11]) and int(np.count_nonzero(f.inferred_only)) == 1
    with pytest.raises(ValueError, match="inferred has shape"):
        f.update(flat, z, r, inferred=np.array([True]))


def test_drop_llr_is_the_likelihood_ratio_of_a_drop_at_least_depth_deep_against_the_floor() -> None:
    """``drop_llr_at``: (mu^2 - (mu - min(mu, -depth))^2) / (2 s^2), s^2 = var + systematic_std^2."""
    f = _filter(min_std=0.001, systematic_std=0.03)
    cells = np.array([1, 2, 3, 4])
    # one reading each, variance 0.01^2: s^2 = 0.01^2 + 0.03^2
    f.update(cells, np.array([0.0, -0.03, -0.045, -0.2]), np.full(4, 0.01**2))
    s2 = 0.01**2 + 0.03**2
    llr = f.drop_llr_at(cells, 0.06)
    # the floor: -depth^2 / (2 s^2); half the depth: 0; between: -depth (2 mu + depth) / (2 s^2); deep: mu^2 / (2 s^2)
    assert llr[0] == pytest.approx(-(0.06**2) / (2 * s2), rel=1e-4)
    assert llr[1] == pytest.approx(0.0, abs=1e-4)
    assert llr[2] == pytest.approx(-0.06 * (2 * -0.045 + 0.06) / (2 * s2), rel=1e-4)
    assert llr[3] == pytest.approx(0.2**2 / (2 * s2), rel=1e-4)
    # an empty cell has no ratio
    assert np.isnan(f.drop_llr_at(np.array([9]), 0.06)[0])
    # a wider estimate of the same height is weaker evidence
    g = _filter(min_std=0.001, systematic_std=0.03)
    g.update(np.array([3]), np.array([-0.045]), np.array([0.1**2]))
    assert 0 < g.drop_llr_at(np.array([3]), 0.06)[0] < llr[2]
