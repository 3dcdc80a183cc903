"""The grids' one evidence path: readings in the base frame -> per-cell evidence on the odom window."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, seed, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from monohazard.geometry.transforms import base_to_odom_xy, invert, make_transform, rot_z
from monohazard.grids.evidence import LLR_LIMIT, EvidenceError, Readings, cell_evidence
from monohazard.grids.window import GridWindow

WINDOW = GridWindow(0.1, 30, 40, -20, -15)
ORIGIN = np.zeros(2)


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    return make_transform(rot_z(yaw), [x, y, 0.0])


def _ev(readings: Readings, pose: np.ndarray | None = None, max_range: float = np.inf, fraction: float = 0.15):
    return cell_evidence(
        WINDOW,
        np.eye(4) if pose is None else pose,
        readings,
        origin_xy=ORIGIN,
        max_range=max_range,
        hazard_fraction=fraction,
    )


def test_matches_a_per_cell_loop() -> None:
    rng = np.random.default_rng(5)
    xy = rng.uniform([-2.5, -2.0], [2.5, 2.0], size=(3000, 2))
    vals = rng.normal(0, 1, 3000)
    hz = rng.random(3000) < 0.1
    T = _pose(0.3, -0.2, 0.4)
    ev = _ev(Readings.of(xy, vals, hz), T)
    rows, cols, inside = WINDOW.cell_of(base_to_odom_xy(T, xy))
    cells = {(int(a), int(b)) for a, b in zip(rows[inside], cols[inside], strict=True)}
    for r, c in cells:
        sel = inside & (rows == r) & (cols == c)
        want = vals[sel & hz].mean() if (sel & hz).sum() >= max(1, 0.15 * sel.sum()) else vals[sel].mean()
        assert ev.observed[r, c]
        assert ev.llr[r, c] == pytest.approx(want, abs=1e-5)
    assert ev.observed.sum() == len(cells)
    assert np.all(ev.llr[~ev.observed] == 0)
    assert ev.readings_used == int(inside.sum())


def test_sparse_and_dense_grouping_agree() -> None:
    rng = np.random.default_rng(9)
    xy = rng.uniform(-1.4, 1.4, (5000, 2))  # dense path: more readings than half the cells
    v = rng.normal(size=5000)
    hz = v > 1.0
    dense = _ev(Readings.of(xy, v, hz), fraction=0.2)
    rows, cols, _ = WINDOW.cell_of(xy)
    flat = rows * WINDOW.cols + cols
    some = rng.choice(np.unique(flat), 12, replace=False)
    sel = np.isin(flat, some)  # ~50 readings: the sparse path
    sparse = _ev(Readings.of(xy[sel], v[sel], hz[sel]), fraction=0.2)
    np.testing.assert_array_equal(sparse.llr.reshape(-1)[some], dense.llr.reshape(-1)[some])
    assert sparse.observed.sum() == 12 and dense.observed.sum() > 500


@seed(11)
@settings(max_examples=80, deadline=None)
@given(
    arrays(np.float64, st.integers(1, 30), elements=st.floats(-4, 4)),
    st.lists(st.booleans(), min_size=30, max_size=30),
    st.floats(0.01, 1.0),
)
def test_readings_in_one_cell_give_the_rule_of_the_cell(values: np.ndarray, hz_list: list[bool], f: float) -> None:
    n = len(values)
    hz = np.array(hz_list[:n])
    xy = np.tile([[0.52, 0.37]], (n, 1))  # all in one cell
    ev = _ev(Readings.of(xy, values, hz), fraction=f)
    assert ev.observed.sum() == 1
    r, c, _ = WINDOW.cell_of(xy[:1])
    n_h = int(hz.sum())
    want = values[hz].mean() if n_h > 0 and n_h >= f * n else values.mean()
    assert ev.llr[r[0], c[0]] == pytest.approx(want, abs=1e-5)


@seed(12)
@settings(max_examples=60, deadline=None)
@given(st.integers(1, 200), st.floats(-3, 3))
def test_readings_one_per_cell_keep_their_own_values(n: int, offset: float) -> None:
    rng = np.random.default_rng(n)
    cells = rng.choice(WINDOW.rows * WINDOW.cols, size=min(n, WINDOW.rows * WINDOW.cols), replace=False)
    x0, y0 = WINDOW.origin_xy
    xy = np.column_stack([x0 + (cells % WINDOW.cols + 0.5) * 0.1, y0 + (cells // WINDOW.cols + 0.5) * 0.1])
    v = rng.normal(size=len(cells)) + offset
    ev = _ev(Readings.of(xy, v, v > 0))
    np.testing.assert_allclose(ev.llr.reshape(-1)[cells], v, atol=1e-6)
    assert ev.observed.sum() == len(cells)


@seed(13)
@settings(max_examples=60, deadline=None)
@given(st.floats(0.2, 3.0), st.floats(-np.pi, np.pi))
def test_max_range_drops_exactly_the_far_readings(max_range: float, yaw: float) -> None:
    rng = np.random.default_rng(3)
    xy = rng.uniform(-1.5, 1.5, (400, 2))
    v = rng.normal(size=400)
    T = _pose(0.1, 0.2, yaw)
    ev = _ev(Readings.of(xy, v, False), T, max_range=max_range)
    near = np.hypot(xy[:, 0], xy[:, 1]) <= max_range
    ref = _ev(Readings.of(xy[near], v[near], False), T)
    np.testing.assert_array_equal(ev.llr, ref.llr)
    np.testing.assert_array_equal(ev.observed, ref.observed)
    assert ev.dropped_out_of_range == int((~near).sum())


def test_non_finite_readings_are_dropped_and_counted_and_huge_ones_clipped() -> None:
    xy = np.array([[0.05, 0.05], [np.nan, 0.0], [0.15, 0.05], [0.25, 0.05], [0.35, np.inf]])
    v = np.array([1.0, 1.0, np.nan, 1e300, 1.0])
    ev = _ev(Readings.of(xy, v, True))
    assert ev.dropped_nonfinite == 3
    assert ev.observed.sum() == 2
    assert np.all(np.isfinite(ev.llr)) and ev.llr.max() == pytest.approx(LLR_LIMIT)


def test_empty_readings_give_an_empty_observation() -> None:
    ev = _ev(Readings.empty())
    assert not ev.observed.any() and not ev.llr.any() and ev.readings_used == 0
    assert len(Readings.concat([])) == 0
    assert len(Readings.of(np.zeros((0, 2)), np.zeros(0))) == 0


def test_zero_readings_are_looked_but_uninformative() -> None:
    ev = _ev(Readings.of([[0.05, 0.05], [0.25, 0.05]], [0.0, -0.3]))
    assert ev.observed.sum() == 2 and ev.informative.sum() == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"max_range": float("nan")}, "max_range must be > 0"),
        ({"max_range": 0.0}, "max_range must be > 0"),
        ({"hazard_fraction": 0.0}, r"hazard_fraction must be in \(0, 1\]"),
        ({"odom_T_base": np.full((4, 4), np.nan)}, "must be finite"),
        ({"origin_xy": (np.inf, 0.0)}, "must be finite"),
    ],
)
def test_evidence_parameter_errors(kwargs: dict[str, object], match: str) -> None:
    args: dict[str, object] = {"odom_T_base": np.eye(4), "origin_xy": (0.0, 0.0), "max_range": 4.0}
    args["hazard_fraction"] = 0.2
    args.update(kwargs)
    with pytest.raises(EvidenceError, match=match):
        cell_evidence(WINDOW, readings=Readings.empty(), **args)  # type: ignore[arg-type]


def test_readings_shape_errors() -> None:
    with pytest.raises(EvidenceError, match=r"expected xy_base \(N, 2\)"):
        Readings.of(np.zeros((3, 2)), np.zeros(4))
    with pytest.raises(EvidenceError, match=r"expected xy_base \(N, 2\)"):
        Readings.of(np.zeros((3, 3)), np.zeros(3))


@seed(14)
@settings(max_examples=100, deadline=None)
@given(
    st.floats(-50, 50),
    st.floats(-50, 50),
    st.floats(-np.pi, np.pi),
    arrays(np.float64, (8, 2), elements=st.floats(-20, 20)),
)
def test_base_to_odom_round_trip(x: float, y: float, yaw: float, xy: np.ndarray) -> None:
    T = _pose(x, y, yaw)
    back = base_to_odom_xy(invert(T), base_to_odom_xy(T, xy))
    np.testing.assert_allclose(back, xy, atol=1e-9)
    # the SE(3) result equals the 4x4 matmul and the planar SE(2) form
    P = np.column_stack([xy, np.zeros(8), np.ones(8)]) @ T.T
    np.testing.assert_allclose(base_to_odom_xy(T, xy), P[:, :2], atol=1e-9)
    T2 = np.array([[T[0, 0], T[0, 1], x], [T[1, 0], T[1, 1], y], [0, 0, 1.0]])
    np.testing.assert_allclose(base_to_odom_xy(T2, xy), P[:, :2], atol=1e-9)
