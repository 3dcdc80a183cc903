from __future__ import annotations

import numpy as np
import pytest

from monohazard.sim.groundtruth import (
    DROPOFF,
    FREE,
    OBSTACLE,
    OUTSIDE,
    OVERHANG,
    hazards_dict,
    make_grid,
)
from monohazard.sim.scenes import KINDS, make_scene


def test_stairs_codes() -> None:
    s = make_scene("stairs", 1)
    g = make_grid(s)
    e = next(e for e in s.drop_edges if e.p0[0] == e.p1[0])  # the front edge
    x_edge = e.p0[0]
    ym = 0.5 * (e.p0[1] + e.p1[1])
    assert g.code_at(x_edge + 0.3, ym) == DROPOFF  # inside the stair hole
    assert g.code_at(s.room_hi[0] - 0.3, ym) == DROPOFF  # lower floor
    assert g.code_at(x_edge - 0.1, ym) == FREE
    assert g.code_at(*s.path.start_xy) == FREE
    assert g.code_at(s.room_lo[0] - 0.05, 0.0) == OBSTACLE  # wall
    assert g.code_at(s.room_lo[0] - 0.4, 0.0) == OUTSIDE
    assert g.resolution == 0.05


@pytest.mark.parametrize("kind", ["stairs", "ledge", "mixed"])
@pytest.mark.parametrize("seed", range(4))
def test_drop_side_is_left_of_edge(kind: str, seed: int) -> None:
    s = make_scene(kind, seed)
    g = make_grid(s)
    for e in s.drop_edges:
        p0, p1 = np.array(e.p0), np.array(e.p1)
        d = (p1 - p0) / np.linalg.norm(p1 - p0)
        left = np.array([-d[1], d[0]])
        for t in (0.3, 0.5, 0.7):
            m = p0 + t * (p1 - p0)
            assert g.code_at(*(m + 0.1 * left)) == DROPOFF
            assert g.code_at(*(m - 0.1 * left)) in (FREE, OBSTACLE)


def test_table_codes() -> None:
    s = make_scene("table", 1)
    g = make_grid(s)
    top = s.box("table0_top")
    cx, cy = 0.5 * (top.lo[0] + top.hi[0]), 0.5 * (top.lo[1] + top.hi[1])
    assert g.code_at(cx, cy) == OVERHANG  # under the table top
    leg = s.box("table0_leg0")
    assert g.code_at(0.5 * (leg.lo[0] + leg.hi[0]), 0.5 * (leg.lo[1] + leg.hi[1])) == OBSTACLE
    assert g.code_at(top.lo[0] - 0.1, cy) == FREE
    # Overhang area ~ table top area (minus legs), within a cell of tolerance on the border.
    area = (top.hi[0] - top.lo[0]) * (top.hi[1] - top.lo[1])
    n_over = int(np.sum(g.codes == OVERHANG)) * g.resolution**2
    assert abs(n_over - area) < 0.05 * 2 * ((top.hi[0] - top.lo[0]) + (top.hi[1] - top.lo[1]))


def test_shelf_codes() -> None:
    s = make_scene("shelf", 2)
    g = make_grid(s)
    o = s.overhangs[0]
    assert g.code_at(0.5 * (o.lo[0] + o.hi[0]) - 0.02, 0.5 * (o.lo[1] + o.hi[1])) == OVERHANG
    assert g.code_at(o.lo[0] - 0.2, 0.5 * (o.lo[1] + o.hi[1])) == FREE


def test_cafe_hazard_free_chairs_are_obstacles() -> None:
    s = make_scene("cafe", 1)
    g = make_grid(s)
    assert not np.any(g.codes == DROPOFF) and not np.any(g.codes == OVERHANG)
    seats = [b for b in s.boxes if b.name.endswith("_seat")]
    assert len(seats) >= 10
    for b in seats:  # the centre below the seat (between the legs) is obstacle too
        assert g.code_at(0.5 * (b.lo[0] + b.hi[0]), 0.5 * (b.lo[1] + b.hi[1])) == OBSTACLE
    hz = hazards_dict(s)
    assert hz["drop_edges"] == [] and hz["overhangs"] == []


@pytest.mark.parametrize("kind", KINDS)
def test_grid_layout(kind: str) -> None:
    s = make_scene(kind, 0)
    g = make_grid(s)
    assert g.codes.dtype == np.uint8 and set(np.unique(g.codes)) <= {0, 1, 2, 3, 4}
    # Rows along +y, columns along +x.
    r, c = g.cell(s.room_hi[0] - 0.01, s.room_lo[1] + 0.01)
    assert c > g.codes.shape[1] // 2 and r < g.codes.shape[0] // 2
    assert g.codes[0, 0] == OUTSIDE and g.codes[-1, -1] == OUTSIDE
