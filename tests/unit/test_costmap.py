"""Probability -> Nav2 cost / OccupancyGrid mapping and map files."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from monohazard.costmap import (
    LETHAL,
    NO_INFORMATION,
    combine_costs,
    cost_to_probability,
    occupancy_to_cost,
    probability_to_cost,
    probability_to_occupancy,
)
from monohazard.io.maps import read_occupancy_map, write_occupancy_map


def test_cost_mapping_monotone_and_never_inscribed() -> None:
    p = np.linspace(0, 1, 10001)
    c = probability_to_cost(p, np.ones_like(p, bool))
    assert np.all(np.diff(c.astype(int)) >= 0)
    assert c[0] == 0 and c[-1] == LETHAL
    assert 253 not in c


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
    assert occ.tolist() == [10, -1]
    assert occupancy_to_cost(occ).tolist() == [0, NO_INFORMATION]
    # combined: unknown in one class beats free in the other; lethal beats unknown
    a = np.array([0, 0, 254], np.uint8)
    b = np.array([0, 255, 255], np.uint8)
    assert combine_costs(a, b).tolist() == [0, 255, 254]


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
