"""Fail-safe grid semantics, property-based: random valid and invalid evidence never makes a grid
non-finite, never turns unknown or looked-uninformative cells free, and never takes a lethal cell out
of lethal without free evidence of a healthy frame."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, seed, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from monohazard.costmap import FREE_SPACE, NO_INFORMATION, logodds_to_cost
from monohazard.grids.hazard import HazardClass
from monohazard.grids.rolling import GridError, GridParams, HazardGrid

D = HazardClass.DROPOFF
SHAPE = (15, 15)  # HazardGrid(0.1, 1.5)
SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])

any_float = st.floats(allow_nan=True, allow_infinity=True, width=32)
finite_llr = st.floats(-5.0, 5.0, width=32)
llr_arrays = arrays(np.float32, SHAPE, elements=any_float)
finite_arrays = arrays(np.float32, SHAPE, elements=finite_llr)
masks = arrays(np.bool_, SHAPE)
sigmas = st.sampled_from([0.0, 0.7])


def _grid(sigma: float, decay: float = 0.02) -> HazardGrid:
    return HazardGrid(0.1, 1.5, GridParams(smoothing_sigma=sigma, decay=decay))


def _state(g: HazardGrid, values: np.ndarray, known: np.ndarray) -> None:
    p = g.params
    g.logodds[D][:] = np.clip(values, p.clamp_min, p.clamp_max)
    g.observed[D][:] = known


@seed(1)
@SETTINGS
@given(st.lists(st.tuples(llr_arrays, masks, st.booleans()), min_size=1, max_size=6), sigmas)
def test_integrate_never_produces_non_finite_or_leaves_the_clamp(
    frames: list[tuple[np.ndarray, np.ndarray, bool]], sigma: float
) -> None:
    g = _grid(sigma)
    dropped = 0
    for llr, obs, healthy in frames:
        dropped += g.integrate(D, llr, obs, healthy=healthy)
        assert np.all(np.isfinite(g.logodds[D]))
        assert g.logodds[D].min() >= g.params.clamp_min and g.logodds[D].max() <= g.params.clamp_max
    assert dropped == sum(int(np.count_nonzero(o & ~np.isfinite(v))) for v, o, _ in frames)
    assert g.dropped_nonfinite[D] == dropped


@seed(2)
@SETTINGS
@given(finite_arrays, masks, masks, sigmas, st.booleans())
def test_observed_with_zero_evidence_changes_nothing(
    values: np.ndarray, known: np.ndarray, looked: np.ndarray, sigma: float, healthy: bool
) -> None:
    g = _grid(sigma, decay=0.3)
    _state(g, values, known)
    before = g.logodds[D].copy()
    g.integrate(D, np.zeros(SHAPE, np.float32), looked, healthy=healthy)
    np.testing.assert_array_equal(g.logodds[D], before)
    np.testing.assert_array_equal(g.observed[D], known)


def test_a_cue_that_looks_everywhere_and_says_nothing_frees_nothing() -> None:
    g = _grid(0.7)
    for _ in range(20):
        g.integrate(D, np.zeros(SHAPE, np.float32), np.ones(SHAPE, bool))
    cost = logodds_to_cost(g.logodds[D], g.observed[D])
    assert np.all(cost == NO_INFORMATION)


@seed(3)
@SETTINGS
@given(finite_arrays, finite_arrays, masks, sigmas)
def test_free_cells_come_only_from_free_evidence(
    values: np.ndarray, llr: np.ndarray, looked: np.ndarray, sigma: float
) -> None:
    g = _grid(sigma)
    g.integrate(D, np.abs(llr), looked)  # hazard evidence only
    cost = logodds_to_cost(g.logodds[D], g.observed[D])
    assert not np.any(cost == FREE_SPACE)
    assert not np.any(g.observed[D] & ~looked)


@seed(4)
@SETTINGS
@given(finite_arrays, masks, llr_arrays, masks, sigmas)
def test_lethal_stays_lethal_and_nothing_drops_on_unhealthy_frames(
    values: np.ndarray, known: np.ndarray, llr: np.ndarray, looked: np.ndarray, sigma: float
) -> None:
    g = _grid(sigma, decay=0.5)
    _state(g, values, known)
    before = g.logodds[D].copy()
    g.integrate(D, llr, looked, healthy=False)
    assert np.all(g.logodds[D] >= before)


@seed(5)
@SETTINGS
@given(finite_arrays, masks, masks)
def test_lethal_leaves_lethal_only_through_free_evidence(
    values: np.ndarray, known: np.ndarray, looked: np.ndarray
) -> None:
    g = _grid(0.0, decay=0.5)
    _state(g, values, known)
    lethal = g.logodds[D] >= g.params.lethal_logodds
    llr = np.where(looked, 0.01, 0.0).astype(np.float32)  # weak hazard evidence: must not trigger decay
    for _ in range(50):
        g.integrate(D, llr, looked)
        g.integrate(D, np.zeros(SHAPE, np.float32), np.ones(SHAPE, bool))
    assert np.all(g.logodds[D][lethal] >= g.params.lethal_logodds)
    # free evidence of a healthy frame does take it out
    for _ in range(10):
        g.integrate(D, np.full(SHAPE, -1.0, np.float32), np.ones(SHAPE, bool))
    assert np.all(g.logodds[D] < g.params.lethal_logodds)


def test_motion_blur_never_takes_a_cell_out_of_lethal() -> None:
    rng = np.random.default_rng(6)
    g = HazardGrid(0.1, 3.0, GridParams(motion_blur_threshold=0.5))
    g.logodds[D][:] = rng.uniform(-2, 3.5, g.window.shape).astype(np.float32)
    g.observed[D][:] = True
    lethal = g.logodds[D] >= g.params.lethal_logodds
    for _ in range(30):
        g.add_motion_uncertainty(0.05, 0.05)
    assert np.all(g.logodds[D][lethal] >= g.params.lethal_logodds)
    assert np.all(np.isfinite(g.logodds[D]))


@pytest.mark.parametrize("var", [np.nan, np.inf, -np.inf])
def test_non_finite_motion_variance_is_ignored(var: float) -> None:
    g = HazardGrid(0.1, 1.0, GridParams(motion_blur_threshold=0.5))
    g.logodds[D][3, 3] = 1.0
    g.observed[D][:] = True
    assert not g.add_motion_uncertainty(var, 0.01)
    assert g.ignored_variances == 1
    assert g.add_motion_uncertainty(1.0, 1.0)  # a huge but finite variance: capped blur, still finite
    assert np.all(np.isfinite(g.logodds[D]))


@seed(7)
@settings(max_examples=40, deadline=None)
@given(st.integers(-40, 40), st.integers(-40, 40))
def test_shift_round_trip_keeps_cells_bit_for_bit_and_forgets_the_rest(di: int, dj: int) -> None:
    g = HazardGrid(0.05, 1.0)  # 20 x 20 cells: shifts of 20+ cells clear the window
    rng = np.random.default_rng(8)
    vals = rng.normal(size=g.window.shape).astype(np.float32)
    g.logodds[D][:] = vals
    g.observed[D][:] = True
    r = g.window.resolution
    g.move_to(di * r + 1e-6, dj * r + 1e-6)
    g.move_to(1e-6, 1e-6)
    n = g.window.rows
    keep_c = slice(max(di, 0), n + min(di, 0))
    keep_r = slice(max(dj, 0), n + min(dj, 0))
    kept = np.zeros(g.window.shape, bool)
    if abs(di) < n and abs(dj) < n:
        kept[keep_r, keep_c] = True
    np.testing.assert_array_equal(g.logodds[D][kept], vals[kept])
    assert not g.observed[D][~kept].any()
    assert np.all(g.logodds[D][~kept] == g.params.prior)


def test_set_observed_values_drops_non_finite() -> None:
    g = HazardGrid(0.1, 1.0)
    vals = np.full(g.window.shape, 2.0, np.float32)
    vals[0, :3] = [np.nan, np.inf, -np.inf]
    assert g.set_observed_values(D, vals, np.ones(g.window.shape, bool)) == 3
    assert np.all(np.isfinite(g.logodds[D])) and not g.observed[D][0, :3].any()


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"prior": float("nan")}, "prior must be finite"),
        ({"decay": float("inf")}, "decay must be finite"),
        ({"clamp_min": 1.0, "clamp_max": 0.5}, "clamp_min .* must be < clamp_max"),
        ({"prior": 5.0}, "prior 5.0 outside"),
        ({"decay": 1.5}, "decay must be in"),
        ({"smoothing_sigma": -1.0}, "must be >= 0"),
        ({"lethal_probability": 0.4}, "lethal_probability must be in"),
    ],
)
def test_grid_params_errors(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(GridError, match=match):
        GridParams(**kwargs)


@pytest.mark.parametrize(("resolution", "size"), [(0.0, 1.0), (float("nan"), 1.0), (0.1, float("inf"))])
def test_grid_size_errors(resolution: float, size: float) -> None:
    with pytest.raises(GridError, match="resolution and size must be finite"):
        HazardGrid(resolution, size)


def test_empty_and_misshaped_evidence_is_rejected() -> None:
    g = HazardGrid(0.1, 1.0)
    with pytest.raises(GridError, match="expected arrays of shape"):
        g.integrate(D, np.zeros((0, 0), np.float32), np.zeros((0, 0), bool))


@pytest.mark.parametrize("xy", [(np.nan, 0.0), (0.0, np.inf)])
def test_move_to_a_non_finite_position_is_an_error(xy: tuple[float, float]) -> None:
    with pytest.raises(GridError, match="must be finite"):
        HazardGrid(0.1, 1.0).move_to(*xy)


def test_huge_evidence_saturates_at_the_clamp() -> None:
    g = _grid(0.7)
    g.integrate(D, np.full(SHAPE, 3e38, np.float32), np.ones(SHAPE, bool))
    assert np.all(g.logodds[D] == g.params.clamp_max)
    g.integrate(D, np.full(SHAPE, -3e38, np.float32), np.ones(SHAPE, bool))
    assert np.all(g.logodds[D] == g.params.clamp_min)


def test_grids_import_nothing_from_the_floors_above() -> None:
    import subprocess
    import sys

    code = (
        "import sys, monohazard.grids.rolling, monohazard.grids.evidence, monohazard.grids.image_grid\n"
        "bad = [m for m in sys.modules if m.split('.')[:2] in (['monohazard', 'cues'], ['monohazard', 'fusion'],"
        " ['monohazard', 'odometry'], ['monohazard', 'config'])]\n"
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


operations = st.one_of(
    st.tuples(st.just("integrate"), llr_arrays, masks, st.booleans()),
    st.tuples(st.just("move"), st.floats(-3, 3), st.floats(-3, 3)),
    st.tuples(st.just("blur"), any_float, any_float),
)


@seed(9)
@SETTINGS
@given(st.lists(operations, min_size=1, max_size=12))
def test_any_sequence_of_operations_keeps_the_grid_finite_and_lethal_cells_lethal(ops: list[tuple]) -> None:  # type: ignore[type-arg]
    g = HazardGrid(0.1, 1.5, GridParams(motion_blur_threshold=0.5))
    for op in ops:
        lethal = g.logodds[D] >= g.params.lethal_logodds
        if op[0] == "integrate":
            _, llr, obs, healthy = op
            free = obs & np.isfinite(llr) & (llr < 0)
            g.integrate(D, llr, obs, healthy=healthy)
            if not healthy:
                assert np.all(g.logodds[D][lethal] >= g.params.lethal_logodds)
            elif g.params.smoothing_sigma == 0:
                assert np.all(g.logodds[D][lethal & ~free] >= g.params.lethal_logodds)
        elif op[0] == "move":
            g.move_to(op[1], op[2])
        else:
            g.add_motion_uncertainty(op[1], op[2])
            assert np.all(g.logodds[D][lethal] >= g.params.lethal_logodds)
        assert np.all(np.isfinite(g.logodds[D]))
        assert g.params.clamp_min <= g.logodds[D].min() and g.logodds[D].max() <= g.params.clamp_max
