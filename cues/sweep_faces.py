"""Occlusion test of the sweep's below-floor readings: a ray that meets a solid surface first sees no drop.

A below-floor reading at a pixel claims that the pixel's ray passes the floor plane at its
floor-crossing range ``r0`` and goes on below it: the floor is missing from ``r0`` on. A
solid reading ``q`` at least ``min_height`` above the floor, at footprint range ``r_q``, seen
in the same bearing (its column or a neighbouring one) and at or above the pixel's row in the
image (farther along the floor), contradicts that claim when ``r0 >= r_q``: the pixel's ray
is steeper than ``q``'s, so at range ``r_q`` it passes below ``q`` and above the floor, i.e.
it meets the face ``q`` stands on (a box's front, a wall, a skirting, a chair) before it can
reach the floor. Such a pixel looks at the face; its below-floor reading is a wrong match.

On train the up-ramp room 1019 shows this (BENCHMARKS.md "Ramp-room false alarms, session 5";
rendered depth at every accepted pixel): of its 5479 below-floor readings after the slope test,
3514 look at a face 0.1-0.8 m tall (the box standing on the ramp, the side wall next to it),
1148 at the floor and 714 at the ramp, and the face readings are the largest source of its
lethal cells (146 of 293 in the room, most readings into them). The textureless interior of
a face matches a deep plane (heights sliding from +0.1 to -0.7 m down a column at one wrong
footprint range) while its edges and top read its true height.

Only readings with a certain footprint count as ``q`` (``certain``: ``sigma_r`` within the
sweep's ``max_footprint_sigma``): a reading near the camera's height has a footprint range
uncertain by ``sigma_r = r sigma_h / (c - h)`` and, read on a far wall, lands metres short
of it, in front of a real drop's lower level. The test does not ask whether ``q`` stands on
the floor: the floor seen under a table top in the same bearing is vetoed too (no drop-off
evidence there from this frame; a drop under a table is seen from nearer, below the top).

All arrays keep the sweep's work-region layout (rows, w): row 0 is the region's top (the
farthest floor); heights are levelled heights above the floor plane (m), ranges horizontal
ranges in the base frame (m), NaN where there is no reading.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def behind_faces(
    height: FloatArray,
    rng: FloatArray,
    r_cross: FloatArray,
    *,
    floor_tolerance: float,
    min_height: float,
    columns: int,
    certain: BoolArray | None = None,
) -> BoolArray:
    """Below-floor readings whose ray meets a solid surface before it crosses the floor.

    With ``r_q`` the footprint ranges of the solid readings (``h >= min_height``, ``certain``)
    in the pixel's column or within ``columns`` columns of it, at or above the pixel's row, the
    pixel at floor-crossing range ``r0`` is behind a face when

        r0 >= min_q r_q

    Parameters
    ----------
    height, rng : ndarray, shape (rows, w)
        Levelled heights (m) and footprint ranges (m); NaN where there is no reading.
    r_cross : ndarray, shape (rows, w)
        Each pixel's floor-crossing range (m; NaN for a ray that never meets the floor).
    floor_tolerance : float
        Readings below ``-floor_tolerance`` (m) are below-floor readings.
    min_height : float
        Least height (m) of a solid reading.
    columns : int
        Half-width (work columns) of the bearing neighbourhood of a solid reading.
    certain : ndarray of bool, shape (rows, w), optional
        Readings whose footprint range is certain enough to be a solid reading (default: all).

    Returns
    -------
    ndarray of bool, shape (rows, w)
        Below-floor readings (``h < -floor_tolerance``) behind a solid reading.
    """
    if height.shape != rng.shape or height.shape != r_cross.shape:
        raise ValueError(
            f"behind_faces: height {height.shape}, rng {rng.shape} and r_cross {r_cross.shape} must share a shape"
        )
    valid = np.isfinite(height) & np.isfinite(rng)
    with np.errstate(invalid="ignore"):
        below = valid & (height < -floor_tolerance)
        solid = valid & (height >= min_height)
    if certain is not None:
        solid &= certain
    out = np.zeros(height.shape, bool)
    if not np.any(below) or not np.any(solid):
        return out
    # only the rows down to the last one with a below-floor reading matter (the minima run from the top and
    # the erosion works within rows, so these rows' values are those of the whole region)
    sl = slice(0, int(np.flatnonzero(below.any(axis=1))[-1]) + 1)
    r_face = nearest_face_range(solid[sl], rng[sl], columns)
    with np.errstate(invalid="ignore"):
        # r0 >= min_q r_q
        out[sl] = below[sl] & (r_cross[sl] >= r_face)
    return out


def nearest_face_range(solid: BoolArray, rng: FloatArray, columns: int) -> NDArray[np.float32]:
    """Per pixel of (rows, w), the least footprint range (m) of the ``solid`` readings at or above its row
    within ``columns`` columns of it (inf: none).

    ``min_q r_q`` over the readings ``q`` in columns ``u - columns .. u + columns`` and rows ``0 .. v``
    (row 0 is the farthest floor of the region: at or above the pixel in the image).
    """
    r_q = np.where(solid, rng, np.inf).astype(np.float32)
    if columns > 0:
        # nearest solid reading over the bearing neighbourhood: min over columns u - k .. u + k
        k = np.ones((1, 2 * columns + 1), np.uint8)
        r_q = np.asarray(cv2.erode(r_q, k, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf), np.float32)
    # the nearest solid reading at or above each row of the column (rows grow toward the camera)
    return np.asarray(np.minimum.accumulate(r_q, axis=0), np.float32)


def occluded_floor(
    height: FloatArray,
    rng: FloatArray,
    *,
    floor_tolerance: float,
    max_height: float,
    columns: int,
    margin: float,
) -> BoolArray:
    """Floor readings whose ray meets a low face first: the foot of a wall read as floor beyond it.

    A floor reading (``|h| <= floor_tolerance``) at footprint range ``r_f`` claims that its ray
    reaches the floor there. A low solid reading ``q`` (``floor_tolerance < h_q < max_height``:
    the lower part of something that stands on the floor, below the overhang band) in the same
    bearing (within ``columns`` columns) and at or above the pixel's row, at footprint range
    ``r_q``, contradicts it when

        r_f >= r_q + margin

    the floor pixel's ray is steeper than ``q``'s, so at range ``r_q`` it passes below ``q`` and
    above the floor: it meets the face ``q`` lies on first. On the standard open_1 drive (no
    furniture; the end wall 1.5-1.95 m ahead fills the bottom of the view) 5,074 floor readings
    lay below the wall's band readings in their columns, all on the wall itself, 0.41-0.51 m
    (q25-q75) beyond the band readings' footprints, with the wall's low readings 0.12-0.18 m
    nearer than them (BENCHMARKS.md "Overhang, session 6"). Under a table top the rays pass
    beneath the top with no low reading in front of the floor they reach.

    Parameters
    ----------
    height, rng : ndarray, shape (rows, w)
        Levelled heights (m) and footprint ranges (m); NaN where there is no reading.
    floor_tolerance : float
        Floor readings lie within this of the floor (m).
    max_height : float
        Low solid readings lie below this (m; the overhang band's lowest reading).
    columns : int
        Half-width (work columns) of the bearing neighbourhood of a low reading.
    margin : float
        How much nearer (m) a low reading must lie than the floor reading to occlude it.

    Returns
    -------
    ndarray of bool, shape (rows, w)
        The occluded floor readings.
    """
    if height.shape != rng.shape:
        raise ValueError(f"occluded_floor: height {height.shape} and rng {rng.shape} must share a shape")
    valid = np.isfinite(height) & np.isfinite(rng)
    with np.errstate(invalid="ignore"):
        floor = valid & (np.abs(height) <= floor_tolerance)
        low = valid & (height > floor_tolerance) & (height < max_height)
    if not np.any(floor) or not np.any(low):
        return np.zeros(height.shape, bool)
    r_face = nearest_face_range(low, rng, columns)
    with np.errstate(invalid="ignore"):
        # r_f >= min_q r_q + margin
        return np.asarray(floor & (rng >= r_face + margin), bool)


def floor_beyond(
    height: FloatArray,
    rng: FloatArray,
    r_cross: FloatArray,
    *,
    floor_tolerance: float,
    columns: int,
    margin: float,
    min_count: int,
    share: float,
    guard_rows: int = 0,
) -> BoolArray:
    """Below-floor readings with the floor read farther along their own ray's underground stretch.

    A below-floor reading at floor-crossing range ``r0`` and footprint range ``r_fp > r0`` claims
    that its ray passes below the floor plane from ``r0`` to ``r_fp``: no solid ground lies
    there in its bearing. A floor reading (``|h| <= floor_tolerance``) in the same bearing (its
    column or within ``columns`` columns), above its row in the image, whose own crossing range
    lies in that stretch, ``r0 + margin < r_q < r_fp - margin``, says the ground is there: the
    ray would have met it. One floor misread on a real lower level must not veto it, so the
    reading is dropped only when the stretch holds at least ``min_count`` floor readings and
    they are at least ``share`` of all readings (any height) there. On a real drop the pixels
    above a lower-level reading see the lower level farther on (below-floor readings) and the
    far floor beyond a pit starts past the pit's far wall, farther than any footprint inside it;
    a floor pixel read at a deep plane (a periodic floor, a dim floor) has the floor all around
    it, read as floor by its neighbours in that stretch.

    Parameters
    ----------
    height, rng : ndarray, shape (rows, w)
        Levelled heights (m) and footprint ranges (m); NaN where there is no reading.
    r_cross : ndarray, shape (rows, w)
        Each pixel's floor-crossing range (m), falling as the row grows (toward the camera);
        NaN for a ray that never meets the floor.
    floor_tolerance : float
        Readings within it (m) are floor; below ``-floor_tolerance`` below-floor readings.
    columns : int
        Half-width (work columns) of the bearing neighbourhood.
    margin : float
        Range margin (m) at both ends of the stretch.
    min_count : int
        Least number of floor readings in the stretch.
    share : float
        Least share of floor readings among the readings in the stretch.
    guard_rows : int
        A floor reading counts only if the pixel this many rows above it (farther) is a floor
        reading too (the sweep's lip guard; 0: every floor reading counts). Past a real lip the
        cost window blends the floor into the lower level over a few rows, and floor and
        below-floor readings interleave there: the guard keeps those floor readings (below-floor
        readings above them) from vetoing the lip's lower level.

    Returns
    -------
    ndarray of bool, shape (rows, w)
        Below-floor readings contradicted by the floor read beyond their floor crossing.
    """
    if height.shape != rng.shape or height.shape != r_cross.shape:
        raise ValueError(
            f"floor_beyond: height {height.shape}, rng {rng.shape} and r_cross {r_cross.shape} must share a shape"
        )
    w = height.shape[1]
    out = np.zeros(height.shape, bool)
    valid = np.isfinite(height) & np.isfinite(rng)
    with np.errstate(invalid="ignore"):
        below = valid & (height < -floor_tolerance) & np.isfinite(r_cross)
        floor = valid & (np.abs(height) <= floor_tolerance)
    if guard_rows > 0:
        above = np.zeros_like(floor)
        above[guard_rows:] = floor[:-guard_rows]
        floor &= above
    if not np.any(below) or not np.any(floor):
        return out
    # integral images (rows + 1, w + 1): I[v, u] = readings in rows < v and columns < u
    i_floor = np.asarray(cv2.integral(floor.astype(np.uint8), sdepth=cv2.CV_32S), np.int32)
    i_all = np.asarray(cv2.integral(valid.astype(np.uint8), sdepth=cv2.CV_32S), np.int32)
    vb, ub = np.nonzero(below)
    lo = r_cross[vb, ub] + margin
    hi = rng[vb, ub] - margin
    # rows whose crossing range lies in (lo, hi): r_cross falls with the row, so they are the block
    # [first row with r_cross < hi, first row with r_cross <= lo). One search for all columns: with
    # -r_cross rising down each column (NaN rays: -inf, never in range) and clipped to (-span, 0], the key
    # u * 2 span - r_cross rises over the column-major flattening, and column u's rows are its block
    n_rows = height.shape[0]
    rc = np.nan_to_num(r_cross, nan=np.inf)
    span = 2.0 * float(np.max(rc[np.isfinite(rc)], initial=1.0)) + 1.0
    neg = np.maximum(-rc, -span)
    key = (np.arange(w)[None, :] * (2.0 * span) + neg).T.reshape(-1)
    base = ub * (2.0 * span)
    v_hi = np.searchsorted(key, base - np.minimum(hi, span), side="right") - ub * n_rows
    v_lo = np.searchsorted(key, base - np.minimum(lo, span), side="left") - ub * n_rows
    v_hi = np.clip(v_hi, 0, n_rows)
    v_lo = np.minimum(np.clip(v_lo, 0, n_rows), vb)
    v_hi = np.minimum(v_hi, v_lo)
    # readings in rows [v_hi, v_lo) and columns u - k .. u + k (clipped to the image)
    u0 = np.maximum(ub - columns, 0)
    u1 = np.minimum(ub + columns + 1, w)

    def box(i: NDArray[np.int32]) -> NDArray[np.int64]:
        return np.asarray(i[v_lo, u1] - i[v_hi, u1] - i[v_lo, u0] + i[v_hi, u0], np.int64)

    n_floor = box(i_floor)
    n_all = box(i_all)
    hit = (hi > lo) & (n_floor >= min_count) & (n_floor >= share * np.maximum(n_all, 1.0))
    out[vb[hit], ub[hit]] = True
    return out
