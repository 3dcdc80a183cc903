"""Probability -> Nav2 cost / OccupancyGrid mapping and map files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monohazard.costmap import (
    FREE_PROBABILITY,
    FREE_SPACE,
    LETHAL,
    NO_INFORMATION,
    combine_costs,
    cost_to_probability,
    free_near_lethal,
    layer_occupancies,
    logodds_to_cost,
    logodds_to_occupancy,
    occupancy_to_cost,
    probability_to_cost,
    probability_to_occupancy,
)
from monohazard.io.maps import read_occupancy_map, write_occupancy_map


def test_cost_mapping_monotone_and_never_inscribed() -> None:
    p = np.linspace(0, 1, 10001)
    c = probability_to_cost(p, np.ones_like(p, bool))
    band = (p > FREE_PROBABILITY) & (p <= 0.5)
    assert np.all(c[band] == NO_INFORMATION)  # too little free evidence: unknown
    assert np.all(np.diff(c[~band].astype(int)) >= 0)
    assert c[0] == 0 and c[-1] == LETHAL
    assert 253 not in c


@pytest.mark.parametrize(
    ("l", "cost", "occ"),
    [(-0.03, NO_INFORMATION, -1), (0.0, NO_INFORMATION, -1), (-0.19, NO_INFORMATION, -1), (-0.21, 0, 0), (-2.0, 0, 0)],
)
def test_free_needs_free_evidence(l: float, cost: int, occ: int) -> None:
    """A cell seen once or twice from far (l ~ -0.03) is unknown; free from logit(0.45) = -0.2 down."""
    obs = np.array([True])
    assert int(logodds_to_cost(np.array([l]), obs)[0]) == cost
    assert int(logodds_to_occupancy(np.array([l]), obs)[0]) == occ
    layers = layer_occupancies({"dropoff": (np.array([l]), obs), "overhang": (np.array([-2.0]), obs)})
    assert int(layers["costmap"][0]) == occ


def test_free_probability_half_is_the_old_trinary_split() -> None:
    p = np.array([0.3, 0.5, 0.6])
    assert probability_to_cost(p, np.ones(3, bool), 0.8, 0.5).tolist() == [0, 0, 85]


@pytest.mark.parametrize("pf", [0.0, 0.6, float("nan")])
def test_free_probability_outside_range_is_refused(pf: float) -> None:
    with pytest.raises(ValueError, match=r"free_probability must be in \(0, 0\.5\]"):
        probability_to_cost(np.array([0.3]), np.array([True]), 0.8, pf)


def test_special_values_lossless() -> None:
    for cost in (0, 253, 254, 255):
        p, obs = cost_to_probability(np.array([cost]))
        if cost == 253:
            continue  # inscribed is the inflation layer's value, not produced here
        back = probability_to_cost(np.nan_to_num(p), obs)
        assert int(back[0]) == cost
    assert probability_to_cost(np.array([0.9]), np.array([False]))[0] == NO_INFORMATION


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 252))
def test_graded_cost_round_trip(cost: int) -> None:
    p, obs = cost_to_probability(np.array([cost]))
    assert int(probability_to_cost(p, obs)[0]) == cost


def test_unknown_is_never_free() -> None:
    occ = probability_to_occupancy(np.array([0.1, 0.1]), np.array([True, False]))
    assert occ.tolist() == [0, -1]
    assert occupancy_to_cost(occ).tolist() == [0, NO_INFORMATION]
    # combined: unknown in one class beats free in the other; lethal beats unknown
    a = np.array([0, 0, 254], np.uint8)
    b = np.array([0, 255, 255], np.uint8)
    assert combine_costs(a, b).tolist() == [0, 255, 254]


def test_occupancy_values_lethal_graded_free() -> None:
    p = np.array([0.0, 0.5, 0.51, 0.65, 0.79, 0.8, 0.97, 1.0])
    occ = probability_to_occupancy(p, np.ones(p.shape, bool), lethal_probability=0.8)
    assert occ.tolist() == [0, -1, 3, 50, 97, 100, 100, 100]  # p = 0.5: no free evidence, unknown
    cost = occupancy_to_cost(occ)
    np.testing.assert_array_equal(cost == LETHAL, p >= 0.8)
    assert np.all(np.diff(cost[occ >= 0].astype(int)) >= 0)


@pytest.mark.parametrize(
    ("value", "expected_occ", "expected_cost"),
    [(np.nan, -1, NO_INFORMATION), (np.inf, 100, LETHAL), (-np.inf, -1, NO_INFORMATION)],
)
def test_non_finite_log_odds_never_free(value: float, expected_occ: int, expected_cost: int) -> None:
    l = np.array([value, 0.0])
    obs = np.array([True, True])
    assert int(logodds_to_occupancy(l, obs)[0]) == expected_occ
    assert int(logodds_to_cost(l, obs)[0]) == expected_cost
    assert int(probability_to_cost(np.array([value]), np.array([True]))[0]) == expected_cost
    assert int(probability_to_occupancy(np.array([value]), np.array([True]))[0]) == expected_occ
    layers = layer_occupancies({"dropoff": (l, obs), "overhang": (np.zeros(2), obs)})
    assert int(layers["costmap"][0]) == expected_occ


def test_map_server_round_trip(tmp_path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(3)
    occ = rng.integers(-1, 101, (7, 9)).astype(np.int8)
    y = write_occupancy_map(tmp_path / "m", occ, 0.05, (-1.0, 2.5))
    back, res, origin = read_occupancy_map(y)
    np.testing.assert_array_equal(back, occ)
    assert res == 0.05 and origin == (-1.0, 2.5)
    # PGM rows are top-down: the grid's first row (lowest y) is the image's last row
    from monohazard.io.maps import read_pgm

    pix = read_pgm(tmp_path / "m.pgm")
    assert pix[-1, 0] == (255 if occ[0, 0] < 0 else occ[0, 0])


def test_read_rejects_non_raw(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from monohazard.errors import InputError

    (tmp_path / "x.yaml").write_text("image: x.pgm\nmode: trinary\n")
    with pytest.raises(InputError, match="expected a map_server YAML with mode: raw"):
        read_occupancy_map(tmp_path / "x.yaml")


def test_pgm_pixels_that_are_whitespace_bytes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from monohazard.io.maps import read_pgm, write_pgm

    img = np.array([[10, 32, 9], [13, 0, 255]], np.uint8)  # first pixel is a newline byte
    write_pgm(tmp_path / "w.pgm", img)
    np.testing.assert_array_equal(read_pgm(tmp_path / "w.pgm"), img)


@pytest.mark.parametrize("seed", range(5))
def test_free_margin_withholds_only_free_cells_next_to_lethal_ones(seed: int) -> None:
    """Property: with margin m, a free cell within m cells (Chebyshev) of a lethal cell becomes
    unknown; every other value (lethal, graded, unknown, far free) is the margin-0 value."""
    rng = np.random.default_rng(seed)
    p = rng.choice([0.1, 0.3, 0.47, 0.6, 0.9], size=(30, 40), p=[0.5, 0.3, 0.1, 0.05, 0.05])
    observed = rng.random((30, 40)) < 0.9
    m = int(rng.integers(1, 4))
    base = probability_to_cost(p, observed)
    cost = probability_to_cost(p, observed, free_margin_cells=m)
    occ = probability_to_occupancy(p, observed, free_margin_cells=m)
    lr, lc = np.nonzero(base == LETHAL)
    rr, cc = np.mgrid[0:30, 0:40]
    dist = np.full((30, 40), 10**6)
    for r, c in zip(lr, lc, strict=True):
        dist = np.minimum(dist, np.maximum(abs(rr - r), abs(cc - c)))
    withheld = (base == FREE_SPACE) & (dist <= m)
    assert withheld.any()  # the drawn layer tests something
    assert np.array_equal(cost[withheld], np.full(withheld.sum(), NO_INFORMATION))
    assert np.array_equal(cost[~withheld], base[~withheld])
    assert np.array_equal(occ == -1, (probability_to_occupancy(p, observed) == -1) | withheld)
    assert np.array_equal(free_near_lethal(base == LETHAL, base == FREE_SPACE, m), withheld)


def test_free_margin_zero_changes_nothing_and_negative_is_refused() -> None:
    p = np.array([[0.9, 0.1, 0.1]])
    assert np.array_equal(probability_to_cost(p, np.ones_like(p, bool), free_margin_cells=0), [[LETHAL, 0, 0]])
    assert np.array_equal(probability_to_cost(p, np.ones_like(p, bool), free_margin_cells=1), [[LETHAL, 255, 0]])
    with pytest.raises(ValueError, match="free_margin_cells must be >= 0"):
        probability_to_cost(p, np.ones_like(p, bool), free_margin_cells=-1)
