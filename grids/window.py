"""Geometry of the rolling grid window in the odom frame.

The odom plane is tiled by square cells of side ``resolution`` metres; cell (i, j) of the
infinite tiling covers ``x in [i r, (i+1) r)``, ``y in [j r, (j+1) r)``. A window is the
block of ``shape = (rows, cols)`` cells whose array element ``[0, 0]`` is tiling cell
``(origin_i, origin_j)``. Array rows run along +y, columns along +x, so element
``[row, col]`` is tiling cell ``(origin_i + col, origin_j + row)`` -- the same row-major,
origin-at-lower-left layout as ``nav_msgs/OccupancyGrid``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from monohazard.geometry.checks import check_points


@dataclass(frozen=True)
class GridWindow:
    """A window of the odom-frame cell tiling.

    Attributes
    ----------
    resolution : float
        Cell side, metres.
    rows, cols : int
        Window size in cells (rows along y, columns along x).
    origin_i, origin_j : int
        Tiling indices (x, y) of array element [0, 0].
    """

    resolution: float
    rows: int
    cols: int
    origin_i: int
    origin_j: int

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def origin_xy(self) -> tuple[float, float]:
        """Odom coordinates (m) of the lower-left corner of element [0, 0]."""
        return (self.origin_i * self.resolution, self.origin_j * self.resolution)

    def cell_of(self, xy_odom: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        """Array indices of odom points.

        Parameters
        ----------
        xy_odom : array-like, shape (N, 2)
            Points in the odom frame, metres.

        Returns
        -------
        rows, cols : ndarray of int, shape (N,)
            Array indices (only meaningful where ``inside``).
        inside : ndarray of bool, shape (N,)
            Points that fall inside the window (NaN points are outside).
        """
        P = check_points(xy_odom, 2, "xy_odom")
        with np.errstate(invalid="ignore"):
            fi = np.floor(P[:, 0] / self.resolution) - self.origin_i
            fj = np.floor(P[:, 1] / self.resolution) - self.origin_j
            inside = (fi >= 0) & (fi < self.cols) & (fj >= 0) & (fj < self.rows)
        cols = np.where(inside, fi, 0).astype(np.intp)
        rows = np.where(inside, fj, 0).astype(np.intp)
        return rows, cols, inside

    def centers(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Odom x and y (m) of every cell centre, each of shape (rows, cols)."""
        x = (self.origin_i + np.arange(self.cols) + 0.5) * self.resolution
        y = (self.origin_j + np.arange(self.rows) + 0.5) * self.resolution
        return np.meshgrid(x, y)

    def centered_on(self, x: float, y: float) -> GridWindow:
        """The window of the same size whose centre cell contains odom point (x, y)."""
        ci = int(np.floor(x / self.resolution))
        cj = int(np.floor(y / self.resolution))
        return GridWindow(self.resolution, self.rows, self.cols, ci - self.cols // 2, cj - self.rows // 2)


def scatter_sum(
    window: GridWindow, xy_odom: ArrayLike, values: ArrayLike
) -> tuple[NDArray[np.float32], NDArray[np.int32]]:
    """Sum per-point values into window cells.

    Parameters
    ----------
    window : GridWindow
    xy_odom : array-like, shape (N, 2)
    values : array-like, shape (N,)

    Returns
    -------
    sums : ndarray, shape (rows, cols), float32
    counts : ndarray, shape (rows, cols), int32
        Number of points that fell in each cell.
    """
    rows, cols, inside = window.cell_of(xy_odom)
    v = np.asarray(values, dtype=np.float64)
    flat = rows[inside] * window.cols + cols[inside]
    n = window.rows * window.cols
    sums = np.bincount(flat, weights=v[inside], minlength=n).astype(np.float32).reshape(window.shape)
    counts = np.bincount(flat, minlength=n).astype(np.int32).reshape(window.shape)
    return sums, counts
