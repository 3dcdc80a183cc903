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
