"""Occlusion tests of the sweep's below-floor readings (cues/sweep_faces.py: behind_faces, floor_beyond)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from monohazard.cues.sweep_faces import behind_faces, floor_beyond, occluded_floor

ROWS, W = 10, 16
# floor-crossing range of each row (rows grow toward the camera): 10 m at the top, 5.5 m at the bottom
R_CROSS = np.repeat((10.0 - 0.5 * np.arange(ROWS))[:, None], W, axis=1)


def _column(u_face: int, h_face: float = 0.5, r_face: float = 6.0) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A solid reading at row 2 of column ``u_face``; below-floor readings (-0.3 m) everywhere else."""
    h = np.full((ROWS, W), -0.3)
    rng = R_CROSS + 0.3
    h[2, u_face], rng[2, u_face] = h_face, r_face
    return h, rng


def _veto(h: NDArray[np.float64], rng: NDArray[np.float64], **kw: object) -> NDArray[np.bool_]:
    args: dict[str, object] = {"floor_tolerance": 0.06, "min_height": 0.1, "columns": 2}
    args.update(kw)
    return behind_faces(h, rng, R_CROSS, **args)  # type: ignore[arg-type]


def test_the_rays_between_a_face_and_its_foot_are_vetoed() -> None:
    h, rng = _column(5)
    v = _veto(h, rng)
    # rows below the face reading (nearer) whose ray still crosses the floor behind the face (r0 >= 6 m):
    # rows 3..8 (r0 8.5 .. 6.0); row 9 crosses the floor at 5.5 m, in front of the face; row 1 sees over it
    assert v[:, 5].tolist() == [False, False, False, True, True, True, True, True, True, False]
    # the bearing neighbourhood: columns 3..7 (columns=2), not 2 or 8
    assert v[3, 3:8].all() and not v[3, 2] and not v[3, 8]
    # the solid reading itself is not a below-floor reading; its row's neighbours are behind it
    assert not v[2, 5] and v[2, 3:8].sum() == 4


def test_low_uncertain_or_absent_solid_readings_veto_nothing() -> None:
    h, rng = _column(5, h_face=0.08)
    assert not _veto(h, rng).any()  # under min_height: a ramp or a skirting read low is no face
    h, rng = _column(5)
    certain = np.ones((ROWS, W), bool)
    certain[2, 5] = False
    assert not _veto(h, rng, certain=certain).any()
    assert not _veto(np.full((ROWS, W), -0.3), R_CROSS + 0.3).any()


def test_matches_a_pixel_by_pixel_reference() -> None:
    rs = np.random.default_rng(7)
    h = rs.uniform(-0.6, 0.8, (ROWS, W))
    h[rs.random((ROWS, W)) < 0.3] = np.nan
    rng = R_CROSS * rs.uniform(0.5, 1.2, (ROWS, W))
    cols = 3
    v = _veto(h, rng, columns=cols)
    ref = np.zeros((ROWS, W), bool)
    for r in range(ROWS):
        for u in range(W):
            if not h[r, u] < -0.06:
                continue
            for rq in range(r + 1):
                for uq in range(max(0, u - cols), min(W, u + cols + 1)):
                    if h[rq, uq] >= 0.1 and R_CROSS[r, u] >= rng[rq, uq]:
                        ref[r, u] = True
    assert ref.any() and not ref.all()
    assert np.array_equal(v, ref)


def test_shapes_must_agree() -> None:
    with pytest.raises(ValueError, match="must share a shape"):
        z = np.zeros((3, 4))
        behind_faces(z, z, np.zeros((4, 4)), floor_tolerance=0.06, min_height=0.1, columns=1)


def _occluded(h: NDArray[np.float64], rng: NDArray[np.float64], **kw: object) -> NDArray[np.bool_]:
    args: dict[str, object] = {"floor_tolerance": 0.06, "max_height": 0.3, "columns": 2, "margin": 0.1}
    args.update(kw)
    return occluded_floor(h, rng, **args)  # type: ignore[arg-type]


def test_a_wall_foot_read_as_floor_is_occluded_and_the_floor_under_a_top_is_not() -> None:
    # column 3: an end wall 1.6 m ahead (the standard open_1 drive): band readings (0.5 m) at rows 0-2,
    # its lower part read at 0.15 m at rows 3-5, its foot read as floor 0.4-0.5 m beyond it at rows 6-9;
    # column 12: a table top (0.7 m at 1.8 m, rows 0-3) with the floor seen beneath it at 3.0 m (rows 4-9)
    h = np.full((ROWS, W), np.nan)
    rng = np.full((ROWS, W), np.nan)
    h[0:3, 3], rng[0:3, 3] = 0.5, 1.6
    h[3:6, 3], rng[3:6, 3] = 0.15, 1.62
    h[6:10, 3], rng[6:10, 3] = 0.0, [2.1, 2.07, 2.04, 2.0]
    h[0:4, 12], rng[0:4, 12] = 0.7, 1.8
    h[4:10, 12], rng[4:10, 12] = 0.0, 3.0
    occ = _occluded(h, rng)
    assert occ[6:10, 3].all()
    assert not occ[:, 12].any()
    # the band readings (above max_height) occlude nothing: without the low readings the wall's foot stays
    h_no_low = h.copy()
    h_no_low[3:6, 3] = np.nan
    assert not _occluded(h_no_low, rng).any()
    # a floor reading nearer than the low reading + margin (the floor in front of a face's foot) is not occluded
    rng2 = rng.copy()
    rng2[6:10, 3] = 1.65
    assert not _occluded(h, rng2).any()
    assert _occluded(h, rng2, margin=0.0)[6:10, 3].all()
    # the bearing neighbourhood: the wall's low readings cover columns 1..5 (columns=2), not column 6
    h3, r3 = h.copy(), rng.copy()
    for u in (5, 6):
        h3[6:10, u], r3[6:10, u] = 0.0, 2.1
    o3 = _occluded(h3, r3)
    assert o3[6:10, 5].all() and not o3[6:10, 6].any()


def test_occluded_floor_matches_a_pixel_by_pixel_reference() -> None:
    rs = np.random.default_rng(17)
    h = rs.choice([0.0, 0.02, 0.15, 0.25, 0.5, -0.2], (ROWS, W))
    h[rs.random((ROWS, W)) < 0.3] = np.nan
    rng = rs.uniform(1.0, 3.0, (ROWS, W))
    cols, margin = 3, 0.1
    occ = _occluded(h, rng, columns=cols, margin=margin)
    ref = np.zeros((ROWS, W), bool)
    for r in range(ROWS):
        for u in range(W):
            if not abs(h[r, u]) <= 0.06:
                continue
            for rq in range(r + 1):
                for uq in range(max(0, u - cols), min(W, u + cols + 1)):
                    if 0.06 < h[rq, uq] < 0.3 and rng[r, u] >= rng[rq, uq] + margin:
                        ref[r, u] = True
    assert ref.any() and not ref.all()
    assert np.array_equal(occ, ref)


def test_occluded_floor_shapes_must_agree() -> None:
    with pytest.raises(ValueError, match=r"occluded_floor: .* must share a shape"):
        occluded_floor(np.zeros((3, 4)), np.zeros((4, 4)), floor_tolerance=0.06, max_height=0.3, columns=1, margin=0.1)


# floor_beyond: a camera 1 m up, 60 rows from 5 m (top) to 1 m (bottom) floor-crossing range
FB_ROWS, FB_W, CAM = 60, 12, 1.0
FB_CROSS = np.repeat(np.linspace(5.0, 1.0, FB_ROWS)[:, None], FB_W, axis=1)


def _footprints(h: NDArray[np.float64]) -> NDArray[np.float64]:
    """Footprint ranges of readings at heights ``h`` on the rays of FB_CROSS: r = r0 (c - h) / c."""
    return np.asarray(FB_CROSS * (CAM - h) / CAM, np.float64)


def _beyond(h: NDArray[np.float64], **kw: object) -> NDArray[np.bool_]:
    args: dict[str, object] = {"floor_tolerance": 0.06, "columns": 2, "margin": 0.05, "min_count": 3, "share": 0.5}
    args.update(kw)
    return floor_beyond(h, _footprints(h), FB_CROSS, **args)  # type: ignore[arg-type]


def test_floor_beyond_drops_a_deep_reading_amid_floor_and_keeps_a_lower_level() -> None:
    h = np.zeros((FB_ROWS, FB_W))
    h[40, 5] = -0.5  # a floor pixel read 0.5 m deep: its ray would run under the floor read above it
    out = _beyond(h)
    assert out[40, 5] and out.sum() == 1
    # a curb: rows 0..44 see the lower level 0.2 m down, the rows nearer the camera the upper floor
    curb = np.zeros((FB_ROWS, FB_W))
    curb[:45] = -0.2
    assert not _beyond(curb).any()
    # one floor misread on the lower level does not veto it (min_count), two of three would (share)
    curb[30, 5] = 0.0
    assert not _beyond(curb).any()


def test_floor_beyond_counts_only_the_stretch_and_the_bearing() -> None:
    h = np.full((FB_ROWS, FB_W), np.nan)
    v = 50  # r0 = 1.68 m; at -0.3 m the footprint is 2.18 m: the stretch is rows 38..48 (1.73-2.13 m)
    h[v, 5] = -0.3
    stretch = (FB_CROSS[:, 5] > FB_CROSS[v, 5] + 0.05) & (FB_CROSS[:, 5] < FB_CROSS[v, 5] * 1.3 - 0.05)
    rows = np.flatnonzero(stretch)
    assert rows.min() > 30 and rows.max() < v
    h[rows[:3], 7] = 0.0  # three floor readings two columns over: inside the bearing
    assert _beyond(h)[v, 5]
    assert not _beyond(h, columns=1)[v, 5]
    assert not _beyond(h, min_count=4)[v, 5]
    h2 = np.full((FB_ROWS, FB_W), np.nan)
    h2[v, 5] = -0.3
    h2[rows.min() - 3 : rows.min(), 5] = 0.0  # floor farther than the footprint: a pit's far side
    h2[v + 1 :, 5] = 0.0  # and the floor in front of it
    assert not _beyond(h2).any()
    # the share: three floor readings among more below-floor ones in the stretch keep the reading
    assert rows.size >= 4
    h[rows, 4] = -0.3
    out = _beyond(h)
    assert not out[v, 5]


def test_floor_beyond_matches_a_pixel_by_pixel_reference() -> None:
    rs = np.random.default_rng(11)
    h = rs.choice([0.0, 0.02, -0.04, -0.1, -0.3, -0.6, 0.3], (FB_ROWS, FB_W))
    h[rs.random((FB_ROWS, FB_W)) < 0.3] = np.nan
    rng = _footprints(h)
    cols, m = 2, 0.05
    out = floor_beyond(h, rng, FB_CROSS, floor_tolerance=0.06, columns=cols, margin=m, min_count=3, share=0.5)
    ref = np.zeros((FB_ROWS, FB_W), bool)
    for v in range(FB_ROWS):
        for u in range(FB_W):
            if not h[v, u] < -0.06:
                continue
            lo, hi = FB_CROSS[v, u] + m, rng[v, u] - m
            nf = na = 0
            for vq in range(v):
                for uq in range(max(0, u - cols), min(FB_W, u + cols + 1)):
                    if np.isfinite(h[vq, uq]) and lo <= FB_CROSS[vq, uq] < hi:
                        na += 1
                        nf += abs(h[vq, uq]) <= 0.06
            ref[v, u] = hi > lo and nf >= 3 and nf >= 0.5 * max(na, 1)
    assert ref.any() and not ref.all()
    assert np.array_equal(out, ref)


def test_floor_beyond_shapes_must_agree() -> None:
    with pytest.raises(ValueError, match=r"floor_beyond: .* must share a shape"):
        z = np.zeros((3, 4))
        floor_beyond(z, z, np.zeros((4, 4)), floor_tolerance=0.06, columns=1, margin=0.05, min_count=3, share=0.5)
