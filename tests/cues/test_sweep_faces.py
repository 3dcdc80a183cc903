"""Occlusion test of the sweep's below-floor readings (cues/sweep_faces.py)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from monohazard.cues.sweep_faces import behind_faces, occluded_floor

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
