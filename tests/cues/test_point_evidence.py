"""The shared point sensor model on hand-placed points."""

from __future__ import annotations

import numpy as np

from monohazard.cues.base import HazardClass
from monohazard.cues.point_evidence import PointEvidenceConfig, PointEvidenceModel
from monohazard.grids.window import GridWindow

O = HazardClass.OVERHANG
D = HazardClass.DROPOFF
WINDOW = GridWindow(0.05, 120, 120, -60, -60)
ORIGIN = np.array([0.0, 0.0, 1.0])


def _model() -> PointEvidenceModel:
    return PointEvidenceModel(PointEvidenceConfig(free_ray_stride=1), 0.05, 1.6, 0.05)


def _cell(x: float, y: float) -> tuple[int, int]:
    r, c, _ = WINDOW.cell_of(np.array([[x, y]]))
    return int(r[0]), int(c[0])


def test_table_top_is_not_cleared_by_rays_passing_above_it() -> None:
    m = _model()
    top = np.array([[2.0, 0.0, 0.75]])
    obs1 = m.observe(top, np.array([0.01]), ORIGIN, WINDOW, np.eye(4))
    assert obs1.llr[O][_cell(2.0, 0.0)] > 0.5
    # next frame: a ray to a wall point at (3.9, 0, 0.9) passes over the table cell at ~0.95 m
    wall = np.array([[3.9, 0.0, 0.9], [3.9, 0.5, 0.02]])
    obs2 = m.observe(wall, np.array([0.01, 0.01]), ORIGIN, WINDOW, np.eye(4))
    r, c = _cell(2.0, 0.0)
    assert not obs2.observed[O][r, c] or obs2.llr[O][r, c] >= 0
    # the same ray does clear a cell where nothing was seen
    r2, c2 = _cell(1.0, 0.0)
    assert obs2.observed[O][r2, c2] and obs2.llr[O][r2, c2] < 0


def test_free_ray_at_the_seen_height_clears_it() -> None:
    m = _model()
    m.observe(np.array([[2.0, 0.0, 0.75]]), np.array([0.01]), ORIGIN, WINDOW, np.eye(4))
    # a ray descending from 1.0 m to a floor point at x = 2.5 crosses x = 2.0 at 0.2 m ... not 0.75
    # a ray to a point at (4.0, 0, 0.5) crosses x = 2.0 at 0.75 m: it contradicts the top
    obs = m.observe(np.array([[4.0, 0.0, 0.5]]), np.array([0.01]), ORIGIN, WINDOW, np.eye(4))
    r, c = _cell(2.0, 0.0)
    assert obs.observed[O][r, c] and obs.llr[O][r, c] < 0


def test_point_below_floor_marks_missing_floor_from_the_crossing() -> None:
    m = _model()
    # camera 1 m high; a point 0.5 m below the floor at x = 3 m: its ray crosses z = 0 at x = 2 m
    obs = m.observe(np.array([[3.0, 0.0, -0.5], [1.5, 0.0, 0.0]]), np.array([0.01, 0.01]), ORIGIN, WINDOW, np.eye(4))
    assert obs.llr[D][_cell(2.05, 0.0)] > 0.5 and obs.llr[D][_cell(2.95, 0.0)] > 0.5
    assert obs.llr[D][_cell(1.5, 0.0)] < 0  # the floor point
    assert not obs.observed[D][_cell(1.8, 0.0)]


def test_window_motion_keeps_remembered_heights_in_place() -> None:
    m = _model()
    m.observe(np.array([[2.0, 0.0, 0.75]]), np.array([0.01]), ORIGIN, WINDOW, np.eye(4))
    moved = GridWindow(0.05, 120, 120, -50, -60)  # the window moved 10 cells along +x
    odom_T_base = np.eye(4)
    odom_T_base[0, 3] = 0.5
    # from the new pose the table (still at odom x = 2.0) is 1.5 m ahead; a ray above it must not clear it
    obs = m.observe(np.array([[3.4, 0.0, 0.9]]), np.array([0.01]), ORIGIN, moved, odom_T_base)
    r, c, _ = moved.cell_of(np.array([[2.0, 0.0]]))
    assert not obs.observed[O][r[0], c[0]] or obs.llr[O][r[0], c[0]] >= 0
