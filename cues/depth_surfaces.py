"""Surface geometry of a strided depth grid: the floor plane, ramps continuous with it, horizontal band surfaces.

Used by the depth-oracle cue (and any cue with dense 3D points on an image grid) before the
shared point sensor model (:mod:`monohazard.cues.point_evidence`). All points are in the base
frame (m), on a grid of shape (h, w, 3) that keeps the image layout (row 0 = top of the
image, farthest floor); NaN where there is no reading. See docs/CUES.md, "Overhangs and the
oracle's sensor model".
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from monohazard.grids.evidence import cells_of_base
from monohazard.grids.rolling import shift_window_array
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def backproject_depth_grid(
    depth: NDArray[np.floating], fx: float, fy: float, cx: float, cy: float, stride: int
) -> FloatArray:
    """Camera-frame points of every ``stride``-th pixel, in image layout.

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        Depth along the optical axis (m); 0, NaN or inf = no reading.

    Returns
    -------
    ndarray, shape (ceil(H / stride), ceil(W / stride), 3)
        Points in the camera frame (m); NaN where there is no reading.
    """
    d = np.asarray(depth, dtype=np.float64)[stride // 2 :: stride, stride // 2 :: stride]
    vs, us = np.mgrid[stride // 2 : depth.shape[0] : stride, stride // 2 : depth.shape[1] : stride]
    z = np.where(np.isfinite(d) & (d > 0), d, np.nan)
    return np.stack([(us - cx) / fx * z, (vs - cy) / fy * z, z], axis=-1)


def fit_floor_plane(
    points_base: FloatArray,
    *,
    max_range: float,
    max_tilt_deg: float,
    max_offset: float,
    min_points: int = 100,
    min_span: float = 0.5,
) -> FloatArray | None:
    """Robust fit of the floor plane ``z = a x + b y + c`` to base-frame points near z = 0.

    A camera that nods or bobs on its base (suspension) tilts the floor in the base frame: a
    0.5 deg nod moves the floor 3.5 cm at 4 m, which is most of the floor tolerance. Points
    with ``|z| < 0.04`` within ``max_range`` (horizontal) are fitted by least squares, refitted
    three times on the points within 3, 1.5 and 1 cm of the previous plane.

    Returns
    -------
    ndarray (a, b, c) or None
        None when fewer than ``min_points`` inliers remain, their ranges span less than
        ``min_span`` (m), or the plane tilts more than ``max_tilt_deg`` or lies more than
        ``max_offset`` (m) from z = 0 under the camera: then the floor is not trusted to be in
        view (a lower floor filling the image must not become the floor).
    """
    P = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
    r = np.hypot(P[:, 0], P[:, 1])
    with np.errstate(invalid="ignore"):
        sel = (np.abs(P[:, 2]) < 0.04) & (r <= max_range)
    A = np.column_stack([P[sel, 0], P[sel, 1], np.ones(int(sel.sum()))])
    z = P[sel, 2]
    rr = r[sel]
    coef = np.zeros(3)
    for thr in (None, 0.03, 0.015, 0.01):
        if thr is not None:
            keep = np.abs(z - A @ coef) < thr
            A, z, rr = A[keep], z[keep], rr[keep]
        if len(z) < min_points:
            return None
        coef = np.linalg.lstsq(A, z, rcond=None)[0]
    if rr.max() - rr.min() < min_span:
        return None
    if np.degrees(np.arctan(np.hypot(coef[0], coef[1]))) > max_tilt_deg or abs(coef[2]) > max_offset:
        return None
    return np.asarray(coef, dtype=np.float64)


def heights_above_plane(points_base: FloatArray, plane: FloatArray) -> FloatArray:
    """``z - (a x + b y + c)`` of every point (m), same shape as ``points_base[..., 2]``."""
    P = np.asarray(points_base, dtype=np.float64)
    return np.asarray(P[..., 2] - (plane[0] * P[..., 0] + plane[1] * P[..., 1] + plane[2]))


def ramp_support(
    grid_base: FloatArray,
    height: FloatArray,
    origin_base: FloatArray,
    *,
    floor_tolerance: float,
    max_slope_deg: float,
    max_step: float,
    roughness: float = 0.01,
    seed: BoolArray | None = None,
) -> BoolArray:
    """Samples on a support surface continuous with the floor: the floor and gentle ramps from it.

    A sample is support when it is floor (``|height| < floor_tolerance``), or when the sample
    below it in its image column is support and the link between them is a gentle slope: a
    height step ``|dh| <= max_step`` over a horizontal distance g with ``|dh| <= g
    tan(max_slope_deg) + roughness`` (a rendered or tiled ramp is a stair of 5 mm steps). A descending link must
    also be less steep than 0.7 of the ray's own
    slope: across a drop edge the next sample lands on the lower floor beyond the occluded
    stretch, and such a link slopes exactly like the ray (a gentle ramp down is seen at a
    slope well under the ray's). A ramp under 8 deg is floor, not a drop-off or an overhang.

    Parameters
    ----------
    grid_base : ndarray, shape (h, w, 3)
        Points in base (m), image layout; NaN where there is no reading.
    height : ndarray, shape (h, w)
        Height above the floor of each sample (m).
    origin_base : ndarray, shape (3,)
        Camera centre in base (m).
    seed : ndarray of bool, shape (h, w), optional
        Samples known to be support besides the floor (e.g. from :class:`SupportMemory`).

    Returns
    -------
    ndarray of bool, shape (h, w)
    """
    h_rows = grid_base.shape[0]
    valid = np.isfinite(height)
    with np.errstate(invalid="ignore"):
        support = valid & (np.abs(height) < floor_tolerance)
    if seed is not None:
        support |= valid & seed
    tan_max = np.tan(np.radians(max_slope_deg))
    o = np.asarray(origin_base, dtype=np.float64)
    for v in range(h_rows - 2, -1, -1):  # from the image bottom (near floor) upward
        near, far = grid_base[v + 1], grid_base[v]
        g = np.hypot(far[:, 0] - near[:, 0], far[:, 1] - near[:, 1])
        dh = height[v] - height[v + 1]
        ray_slope = (o[2] - height[v]) / np.maximum(np.hypot(far[:, 0] - o[0], far[:, 1] - o[1]), 1e-9)
        # the roughness allowance is capped at 3 deg of extra slope: dense samples must not climb a steep face
        rough = np.minimum(roughness, g * np.tan(np.radians(3.0)))
        with np.errstate(invalid="ignore", divide="ignore"):
            # |dh| <= g tan(max_slope) + roughness; descending: |dh| <= 0.7 g ray_slope + roughness
            ok = (
                support[v + 1]
                & valid[v]
                & (np.abs(dh) <= max_step)
                & (np.abs(dh) <= g * tan_max + rough)
                & ((dh >= 0) | (np.abs(dh) <= 0.7 * ray_slope * g + rough))
            )
        support[v] |= ok
    return support


def horizontal_fill(
    grid_base: FloatArray,
    height: FloatArray,
    candidate: BoolArray,
    origin_base: FloatArray,
    *,
    height_tolerance: float,
    max_gap: float,
    spacing: float,
) -> tuple[FloatArray, NDArray[np.intp]]:
    """Points filling the gap between vertically adjacent samples of one horizontal surface.

    At a grazing view (a table top 15 cm under the camera, a shelf board just above it) one
    image sample covers several grid cells along its ray, but a point reading lands in one
    cell: most of the surface gets no reading at all. Two samples adjacent in an image column
    that are both ``candidate`` (e.g. in the overhang band) lie on one horizontal surface when
    their height differs by at most ``height_tolerance`` and by less than half the ray's slope
    times their distance (across an occlusion edge the next sample lands farther along the
    ray, so the link slopes like the ray); the stretch between them, when shorter than
    ``max_gap``, gets points every ``spacing`` (m) at their mean height.

    Returns
    -------
    points : ndarray, shape (M, 3)
        Filled points in base (m), z = the grid's z (the base-frame height, not ``height``)
        interpolated.
    source : ndarray of int, shape (M,)
        Flat index (``v * w + u``) of the nearer sample each filled point came from.
    """
    o = np.asarray(origin_base, dtype=np.float64)
    near, far = grid_base[1:], grid_base[:-1]
    hn, hf = height[1:], height[:-1]
    g = np.hypot(far[..., 0] - near[..., 0], far[..., 1] - near[..., 1])
    rf = np.hypot(far[..., 0] - o[0], far[..., 1] - o[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ray_slope = np.abs(o[2] - hf) / np.maximum(rf, 1e-9)
        dh = np.abs(hf - hn)
        link = (
            candidate[1:]
            & candidate[:-1]
            & (dh <= height_tolerance)
            & (dh <= 0.5 * ray_slope * g)
            & (g > spacing)
            & (g <= max_gap)
        )
    # the far sample must not lie on a vertical face (a wall behind the surface's far edge can
    # be hit at nearly the surface's height): its own upper neighbour rises at nearly no distance
    up_g = np.hypot(far[1:, :, 0] - far[:-1, :, 0], far[1:, :, 1] - far[:-1, :, 1])
    with np.errstate(invalid="ignore"):
        vertical = (up_g < spacing) & (np.abs(hf[:-1] - hf[1:]) > 0.5 * height_tolerance)
    link[1:] &= ~vertical
    vv, uu = np.nonzero(link)
    if len(vv) == 0:
        return np.zeros((0, 3)), np.zeros(0, np.intp)
    a = near[vv, uu]
    b = far[vv, uu]
    n = np.ceil(g[vv, uu] / spacing).astype(np.intp) - 1  # interior points
    idx = np.repeat(np.arange(len(vv)), n)
    k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n) + 1
    t = k / (n[idx] + 1)
    pts = a[idx] + t[:, None] * (b[idx] - a[idx])
    w = grid_base.shape[1]
    return pts, ((vv + 1) * w + uu)[idx].astype(np.intp)


def plane_to_odom(plane: FloatArray, odom_T_base: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Floor plane ``z = a x + b y + c`` in base -> (unit normal, point) in odom."""
    a, b, c = (float(v) for v in plane)
    n_b = np.array([-a, -b, 1.0]) / np.sqrt(a * a + b * b + 1.0)
    R, t = odom_T_base[:3, :3], odom_T_base[:3, 3]
    return R @ n_b, R @ np.array([0.0, 0.0, c]) + t


def plane_from_odom(normal_odom: FloatArray, point_odom: FloatArray, odom_T_base: FloatArray) -> FloatArray | None:
    """(unit normal, point) in odom -> ``(a, b, c)`` in base; None for a plane not facing up."""
    R, t = odom_T_base[:3, :3], odom_T_base[:3, 3]
    n = R.T @ normal_odom
    p = R.T @ (point_odom - t)
    if n[2] < 0.5:
        return None
    # n . (x, y, z) = n . p  =>  z = (n . p - n_x x - n_y y) / n_z
    return np.array([-n[0] / n[2], -n[1] / n[2], float(n @ p) / n[2]])


class SupportMemory:
    """Per cell of the rolling window: the height (m) of the support surface (floor, ramp) last seen there.

    A frame that sees only a ramp's upper part (the floor it starts from is behind the camera)
    has nothing to connect it to the floor; the cells where earlier frames followed the ramp
    up from the floor seed it. NaN where no support was seen. Moves with the window by whole
    cells (like the grids).
    """

    def __init__(self) -> None:
        self.window: GridWindow | None = None
        self.height: NDArray[np.float32] = np.zeros((0, 0), np.float32)

    def align(self, window: GridWindow) -> None:
        w = self.window
        if w is None or w.shape != window.shape or w.resolution != window.resolution:
            self.height = np.full(window.shape, np.nan, np.float32)
        elif (w.origin_i, w.origin_j) != (window.origin_i, window.origin_j):
            di, dj = window.origin_i - w.origin_i, window.origin_j - w.origin_j
            self.height = np.asarray(shift_window_array(self.height, di, dj, np.float32(np.nan)), np.float32)
        self.window = window

    def lookup(
        self, window: GridWindow, odom_T_base: FloatArray, xy_base: FloatArray
    ) -> tuple[NDArray[np.intp], FloatArray]:
        """Flat cell of each base point (-1 outside the window) and the remembered height (NaN: none)."""
        self.align(window)
        flat, inside = cells_of_base(window, odom_T_base, xy_base.reshape(-1, 2))
        h = np.full(flat.shape, np.nan)
        h[inside] = self.height.reshape(-1)[flat[inside]]
        return np.where(inside, flat, -1), h

    def store(self, flat: NDArray[np.intp], height: FloatArray) -> None:
        ok = flat >= 0
        self.height.reshape(-1)[flat[ok]] = height[ok].astype(np.float32)
