"""Per-cell support-height estimates with variance, moved with the rolling grid.

As ETH's elevation_mapping keeps per cell, each odom cell holds a scalar Gaussian estimate
of the height of the surface that supports it: mean ``mu`` (m, base/floor frame, floor at 0),
variance ``var`` (m^2) and the number of accepted updates ``n``. The layer moves with the
grid window by whole cells (the same integer shift as :mod:`monohazard.grids.rolling`), so
an estimate never gets resampled; cells entering the window are empty (unknown).

Update rule (one scalar Kalman filter per cell)
-----------------------------------------------
Readings of one frame that fall into one cell are not independent (same images, overlapping
windows), so they are first merged into one measurement per cell and frame::

    w_i = 1 / r_i,   z = sum w_i z_i / sum w_i,   r = mean(r_i) + sum w_i (z_i - z)^2 / sum w_i

An empty cell takes ``mu = z, var = max(r, min_std^2)``. Otherwise the Mahalanobis distance
``d2 = (z - mu)^2 / (var + r)`` gates the measurement:

- ``d2 <= gate^2``: Kalman update ``k = var / (var + r)``, ``mu += k (z - mu)``,
  ``var = max((1 - k) var, min_std^2)``, ``n += 1``;
- otherwise the measurement is an outlier: it is not fused, but the cell's estimate is put
  in doubt, ``var += outlier_inflation * (z - mu)^2 / gate^2``. One stray reading barely
  moves the estimate; a surface that really changed (or a first estimate that was wrong)
  passes the gate after a few consistent readings and takes over.

Probabilities read from a cell add ``systematic_std`` to its std: repeated readings of one
error are not independent, so no number of them shrinks the spread below it and a cell's
class probability stays bounded (see :meth:`HeightFilter.probability_below`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field
from scipy.special import ndtr

from monohazard.grids.rolling import shift_window_array
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]


class HeightFilterConfig(BaseModel):
    """Parameters of :class:`HeightFilter` (lengths in m)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    gate: float = Field(default=3.0, gt=0, le=20, description="Mahalanobis gate of a measurement (std units)")
    min_std: float = Field(default=0.01, gt=0, le=1, description="a cell's std never drops below this (m)")
    systematic_std: float = Field(
        default=0.03, ge=0, le=1, description="std added when reading probabilities: errors that repeat (m)"
    )
    outlier_inflation: float = Field(
        default=0.5, ge=0, le=10, description="share of an outlier's squared gate excess added to the variance"
    )


class HeightFilter:
    """Scalar support-height filters on the cells of a rolling odom window.

    Arrays ``mu``, ``var`` (float32, NaN where empty) and ``n`` (int32) have the window's
    shape (rows, cols); row-major cell index ``flat = row * cols + col``.
    """

    def __init__(self, config: HeightFilterConfig | None = None) -> None:
        self.config = config or HeightFilterConfig()
        self.window: GridWindow | None = None
        self.mu: F32 = np.zeros((0, 0), np.float32)
        self.var: F32 = np.zeros((0, 0), np.float32)
        self.n: NDArray[np.int32] = np.zeros((0, 0), np.int32)
        #: frames that brought a measurement to the cell, fused or gated out
        self.seen: NDArray[np.int32] = np.zeros((0, 0), np.int32)

    def reset(self) -> None:
        """Forget every estimate."""
        self.window = None
        self.mu = np.zeros((0, 0), np.float32)
        self.var = np.zeros((0, 0), np.float32)
        self.n = np.zeros((0, 0), np.int32)
        self.seen = np.zeros((0, 0), np.int32)

    def align(self, window: GridWindow) -> None:
        """Follow the grid window: same whole-cell shift as the hazard grids; new cells empty."""
        w = self.window
        if w is None or w.shape != window.shape or w.resolution != window.resolution:
            self.mu = np.full(window.shape, np.nan, np.float32)
            self.var = np.full(window.shape, np.nan, np.float32)
            self.n = np.zeros(window.shape, np.int32)
            self.seen = np.zeros(window.shape, np.int32)
        elif (w.origin_i, w.origin_j) != (window.origin_i, window.origin_j):
            di, dj = window.origin_i - w.origin_i, window.origin_j - w.origin_j
            self.mu = np.asarray(shift_window_array(self.mu, di, dj, np.float32(np.nan)), np.float32)
            self.var = np.asarray(shift_window_array(self.var, di, dj, np.float32(np.nan)), np.float32)
            self.n = np.asarray(shift_window_array(self.n, di, dj, np.int32(0)), np.int32)
            self.seen = np.asarray(shift_window_array(self.seen, di, dj, np.int32(0)), np.int32)
        self.window = window

    def update(self, flat: NDArray[np.intp], z: FloatArray, r: FloatArray) -> NDArray[np.intp]:
        """Fuse one frame's readings.

        Parameters
        ----------
        flat : ndarray of int, shape (N,)
            Row-major cell index of each reading (inside the window).
        z : ndarray, shape (N,)
            Heights (m).
        r : ndarray, shape (N,)
            Measurement variances (m^2), > 0.

        Returns
        -------
        ndarray of int
            The cells that received a measurement this frame (sorted, unique).

        Raises
        ------
        ValueError
            If called before :meth:`align`, with mismatched lengths, or with an index outside the window.
        """
        if self.window is None:
            raise ValueError("HeightFilter.update: call align(window) first")
        flat = np.asarray(flat, np.intp)
        z = np.asarray(z, np.float64)
        r = np.asarray(r, np.float64)
        if not (flat.shape == z.shape == r.shape):
            raise ValueError(f"HeightFilter.update: flat, z, r differ in shape: {flat.shape}, {z.shape}, {r.shape}")
        n_cells = self.window.rows * self.window.cols
        if flat.size and (flat.min() < 0 or flat.max() >= n_cells):
            raise ValueError(f"HeightFilter.update: cell index outside the window of {n_cells} cells")
        ok = np.isfinite(z) & np.isfinite(r) & (r > 0)
        flat, z, r = flat[ok], z[ok], r[ok]
        if flat.size == 0:
            return np.zeros(0, np.intp)
        w = 1.0 / r
        # dense per-cell sums (cheaper than sorting for the many readings of a frame), over the span of
        # touched cells only: local index = flat - first (the same sums, a fraction of the window)
        first = int(flat.min())
        loc = flat - first
        span = int(loc.max()) + 1
        cnt = np.bincount(loc, minlength=span)
        cells_loc = np.flatnonzero(cnt)
        sw = np.bincount(loc, weights=w, minlength=span)
        # z = sum w_i z_i / sum w_i ;  r = mean(r_i) + weighted spread of the z_i
        zc = np.bincount(loc, weights=w * z, minlength=span) / np.maximum(sw, 1e-300)
        spread = np.bincount(loc, weights=w * (z - zc[loc]) ** 2, minlength=span)[cells_loc] / sw[cells_loc]
        rc = np.bincount(loc, weights=r, minlength=span)[cells_loc] / cnt[cells_loc] + spread
        cells = cells_loc + first
        self._fuse(cells, zc[cells_loc], rc)
        return cells

    def _fuse(self, cells: NDArray[np.intp], z: FloatArray, r: FloatArray) -> None:
        c = self.config
        mu = self.mu.reshape(-1)
        var = self.var.reshape(-1)
        n = self.n.reshape(-1)
        m0 = mu[cells].astype(np.float64)
        v0 = var[cells].astype(np.float64)
        empty = ~np.isfinite(m0)
        vmin = c.min_std**2
        with np.errstate(invalid="ignore"):
            d2 = (z - m0) ** 2 / (v0 + r)
        inlier = ~empty & (d2 <= c.gate**2)
        outlier = ~empty & ~inlier
        # k = var / (var + r);  mu += k (z - mu);  var = max((1 - k) var, min_std^2)
        k = np.where(inlier, v0 / (v0 + r), 0.0)
        m1 = np.where(empty, z, np.where(inlier, m0 + k * (z - m0), m0))
        v1 = np.where(empty, np.maximum(r, vmin), np.where(inlier, np.maximum((1.0 - k) * v0, vmin), v0))
        # outlier: var += outlier_inflation (z - mu)^2 / gate^2
        v1 = np.where(outlier, v0 + c.outlier_inflation * (z - m0) ** 2 / c.gate**2, v1)
        mu[cells] = m1.astype(np.float32)
        var[cells] = v1.astype(np.float32)
        n[cells] += (empty | inlier).astype(np.int32)
        self.seen.reshape(-1)[cells] += 1

    def std(self) -> F32:
        """Std (m) used for probabilities: ``sqrt(var + systematic_std^2)``; NaN where empty."""
        return np.asarray(np.sqrt(self.var + np.float32(self.config.systematic_std**2)), np.float32)

    def probability_below(self, height: float) -> F32:
        """``P(support < height) = Phi((height - mu) / std)`` per cell; NaN where empty."""
        with np.errstate(invalid="ignore"):
            p = ndtr((height - self.mu.astype(np.float64)) / self.std().astype(np.float64))
        return np.asarray(np.where(np.isfinite(self.mu), p, np.nan), np.float32)

    def probability_below_at(self, flat: NDArray[np.intp], height: float) -> FloatArray:
        """:meth:`probability_below` of the cells ``flat`` only (N,)."""
        mu = self.mu.reshape(-1)[flat].astype(np.float64)
        s = np.sqrt(self.var.reshape(-1)[flat].astype(np.float64) + self.config.systematic_std**2)
        with np.errstate(invalid="ignore"):
            return np.asarray(ndtr((height - mu) / s), np.float64)

    def probability_between_at(self, flat: NDArray[np.intp], lo: float, hi: float) -> FloatArray:
        """:meth:`probability_between` of the cells ``flat`` only (N,)."""
        mu = self.mu.reshape(-1)[flat].astype(np.float64)
        s = np.sqrt(self.var.reshape(-1)[flat].astype(np.float64) + self.config.systematic_std**2)
        with np.errstate(invalid="ignore"):
            return np.asarray(ndtr((hi - mu) / s) - ndtr((lo - mu) / s), np.float64)

    def probability_between(self, lo: float, hi: float) -> F32:
        """``P(lo <= support <= hi)`` per cell; NaN where empty."""
        with np.errstate(invalid="ignore"):
            mu = self.mu.astype(np.float64)
            s = self.std().astype(np.float64)
            p = ndtr((hi - mu) / s) - ndtr((lo - mu) / s)
        return np.asarray(np.where(np.isfinite(self.mu), p, np.nan), np.float32)


def competing_mode_weight(
    n_mode: NDArray[np.integer], seen: NDArray[np.integer], confirm_count: int, min_share: float
) -> FloatArray:
    """Confidence factor of a cell's competing (hazard) mode, 0 where it is not a mode.

    A cell that straddles a drop's lip sees floor and below-floor readings alike; one Gaussian
    averages them to a height between the two and the hazard is never lethal. A second filter
    fed with the below-floor readings only keeps the hazard hypothesis; it counts as a mode of
    the cell when it holds at least ``min_share`` of the frames that brought the cell any
    reading (``n_mode / seen``) and has fused at least ``confirm_count`` frames (no partial
    weight before: a mode is a claim against the cell's own main estimate)::

        w = 1  if n_mode >= confirm_count and n_mode >= min_share * seen  else 0

    Parameters
    ----------
    n_mode : ndarray of int
        Fused updates of the mode's filter per cell.
    seen : ndarray of int
        Frames that brought the cell's main filter any measurement (same shape).
    confirm_count : int
        Fused frames before the mode counts (>= 1).
    min_share : float
        Least share of the cell's frames the mode must hold, in (0, 1].
    """
    n_mode = np.asarray(n_mode, np.float64)
    seen = np.asarray(seen, np.float64)
    is_mode = (n_mode >= max(confirm_count, 1)) & (n_mode >= min_share * seen)
    return is_mode.astype(np.float64)


class EvidenceLedger:
    """What a cue has already told a log-odds grid, per cell, so that it can send only changes.

    The hazard grids add every LLR they receive. A cue whose belief per cell is a posterior
    (from a :class:`HeightFilter`) sends ``delta = L_now - L_sent`` and records it: the sum the
    grid holds from this cue is then the cue's current posterior log-odds, however often the
    cell was observed (before the grid's smoothing, decay and clamping). Moves with the window.
    """

    def __init__(self) -> None:
        self.window: GridWindow | None = None
        self.sent: F32 = np.zeros((0, 0), np.float32)

    def reset(self) -> None:
        self.window = None
        self.sent = np.zeros((0, 0), np.float32)

    def align(self, window: GridWindow) -> None:
        w = self.window
        if w is None or w.shape != window.shape or w.resolution != window.resolution:
            self.sent = np.zeros(window.shape, np.float32)
        elif (w.origin_i, w.origin_j) != (window.origin_i, window.origin_j):
            di, dj = window.origin_i - w.origin_i, window.origin_j - w.origin_j
            self.sent = np.asarray(shift_window_array(self.sent, di, dj, np.float32(0.0)), np.float32)
        self.window = window

    def changes_at(
        self, flat: NDArray[np.intp], target: FloatArray, eps: float = 1e-3
    ) -> tuple[F32, NDArray[np.bool_]]:
        """As :meth:`changes` for the cells ``flat`` (unique) with targets ``target`` (N,)."""
        sent = self.sent.reshape(-1)
        delta = np.asarray(target, np.float32) - sent[flat]
        moved = np.abs(delta) > eps
        flat, delta = flat[moved], delta[moved]
        sent[flat] += delta
        out = np.zeros(self.sent.shape, np.float32)
        changed = np.zeros(self.sent.shape, bool)
        out.reshape(-1)[flat] = delta
        changed.reshape(-1)[flat] = True
        return out, changed

    def changes(self, target: F32, defined: NDArray[np.bool_], eps: float = 1e-3) -> tuple[F32, NDArray[np.bool_]]:
        """LLR increments (rows, cols) toward ``target`` on ``defined`` cells and the cells that changed."""
        delta = np.where(defined, target - self.sent, 0.0).astype(np.float32)
        changed = defined & (np.abs(delta) > eps)
        delta = np.where(changed, delta, 0.0).astype(np.float32)
        self.sent += delta
        return delta, changed
