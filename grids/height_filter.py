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

Provenance: measured and inferred readings
------------------------------------------
A reading is *inferred* when a cue interpolated it across pixels it could not match (the
sweep's edge fill gives a gap pixel the height of the below-floor pixel above it), *measured*
otherwise. A frame's readings of a cell are merged as above; the measurement is measured if any
of them is. Each cell keeps a flag ``inferred_only``: its estimate rests on inferred
measurements alone. With ``d2`` as above, a measured ``z`` on an ``inferred_only`` cell with
``d2 > gate^2`` and ``|z| <= refute_band`` (it reads the floor, z = 0, that the inference said was
missing) *replaces* the estimate instead of being gated out::

    mu = z,  var = max(r, min_std^2),  n = 1

Otherwise the rule above applies to both kinds. A measured measurement clears the flag, an
inferred one sets it on an empty cell and leaves it as it was elsewhere. So fills can never gate
out a floor reading, while a measured estimate still gates out inferred readings. With
``refute_band`` 0 or no ``inferred`` mask the update is the plain rule above.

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

    Arrays ``mu``, ``var`` (float32, NaN where empty), ``n`` (int32) and ``inferred_only``
    (bool) have the window's shape (rows, cols); row-major cell index ``flat = row * cols + col``.
    """

    def __init__(self, config: HeightFilterConfig | None = None) -> None:
        self.config = config or HeightFilterConfig()
        self.window: GridWindow | None = None
        self.mu: F32 = np.zeros((0, 0), np.float32)
        self.var: F32 = np.zeros((0, 0), np.float32)
        self.n: NDArray[np.int32] = np.zeros((0, 0), np.int32)
        #: frames that brought a measurement to the cell, fused or gated out
        self.seen: NDArray[np.int32] = np.zeros((0, 0), np.int32)
        #: the cell's estimate rests on inferred measurements only (module docstring, "Provenance")
        self.inferred_only: NDArray[np.bool_] = np.zeros((0, 0), bool)

    def reset(self) -> None:
        """Forget every estimate."""
        self.window = None
        self.mu = np.zeros((0, 0), np.float32)
        self.var = np.zeros((0, 0), np.float32)
        self.n = np.zeros((0, 0), np.int32)
        self.seen = np.zeros((0, 0), np.int32)
        self.inferred_only = np.zeros((0, 0), bool)

    def align(self, window: GridWindow) -> None:
        """Follow the grid window: same whole-cell shift as the hazard grids; new cells empty."""
        w = self.window
        if w is None or w.shape != window.shape or w.resolution != window.resolution:
            self.mu = np.full(window.shape, np.nan, np.float32)
            self.var = np.full(window.shape, np.nan, np.float32)
            self.n = np.zeros(window.shape, np.int32)
            self.seen = np.zeros(window.shape, np.int32)
            self.inferred_only = np.zeros(window.shape, bool)
        elif (w.origin_i, w.origin_j) != (window.origin_i, window.origin_j):
            di, dj = window.origin_i - w.origin_i, window.origin_j - w.origin_j
            self.mu = np.asarray(shift_window_array(self.mu, di, dj, np.float32(np.nan)), np.float32)
            self.var = np.asarray(shift_window_array(self.var, di, dj, np.float32(np.nan)), np.float32)
            self.n = np.asarray(shift_window_array(self.n, di, dj, np.int32(0)), np.int32)
            self.seen = np.asarray(shift_window_array(self.seen, di, dj, np.int32(0)), np.int32)
            self.inferred_only = np.asarray(shift_window_array(self.inferred_only, di, dj, np.bool_(False)), np.bool_)
        self.window = window

    def update(
        self,
        flat: NDArray[np.intp],
        z: FloatArray,
        r: FloatArray,
        inferred: NDArray[np.bool_] | None = None,
        refute_band: float = 0.0,
    ) -> NDArray[np.intp]:
        """Fuse one frame's readings.

        Parameters
        ----------
        flat : ndarray of int, shape (N,)
            Row-major cell index of each reading (inside the window).
        z : ndarray, shape (N,)
            Heights (m).
        r : ndarray, shape (N,)
            Measurement variances (m^2), > 0.
        inferred : ndarray of bool, shape (N,), optional
            The readings a cue inferred rather than measured (module docstring, "Provenance");
            None: all measured.
        refute_band : float
            A measured height within this of the floor (m) replaces an estimate of inferred
            readings only that gates it out; 0: never.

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
        if inferred is not None and np.shape(inferred) != flat.shape:
            raise ValueError(f"HeightFilter.update: inferred has shape {np.shape(inferred)}, readings {flat.shape}")
        n_cells = self.window.rows * self.window.cols
        if flat.size and (flat.min() < 0 or flat.max() >= n_cells):
            raise ValueError(f"HeightFilter.update: cell index outside the window of {n_cells} cells")
        ok = np.isfinite(z) & np.isfinite(r) & (r > 0)
        inf = None if inferred is None else np.asarray(inferred, bool)
        if not ok.all():  # usually every reading is finite: no gathers then
            inf = None if inf is None else inf[ok]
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
        # a cell's measurement is inferred when every reading of it is (None: all measured)
        inferred_cells = None
        if inf is not None and inf.any():
            inferred_cells = np.bincount(loc, weights=~inf, minlength=span)[cells_loc] == 0
        self._fuse(cells, zc[cells_loc], rc, inferred_cells, refute_band)
        return cells

    def _fuse(
        self,
        cells: NDArray[np.intp],
        z: FloatArray,
        r: FloatArray,
        inferred: NDArray[np.bool_] | None = None,
        refute_band: float = 0.0,
    ) -> None:
        c = self.config
        mu = self.mu.reshape(-1)
        var = self.var.reshape(-1)
        n = self.n.reshape(-1)
        only = self.inferred_only.reshape(-1)
        m0 = mu[cells].astype(np.float64)
        v0 = var[cells].astype(np.float64)
        empty = ~np.isfinite(m0)
        vmin = c.min_std**2
        with np.errstate(invalid="ignore"):
            d2 = (z - m0) ** 2 / (v0 + r)
        inlier = ~empty & (d2 <= c.gate**2)
        outlier = ~empty & ~inlier
        fresh = empty
        if refute_band > 0:
            # a measured floor reading that an estimate of inferred readings only gates out replaces it:
            # |z| <= refute_band, d2 > gate^2  =>  mu = z, var = max(r, min_std^2), n = 1
            measured = np.ones(cells.shape, bool) if inferred is None else ~inferred
            refuted = outlier & measured & only[cells] & (np.abs(z) <= refute_band)
            fresh = empty | refuted
            outlier = outlier & ~refuted
        # k = var / (var + r);  mu += k (z - mu);  var = max((1 - k) var, min_std^2)
        k = np.where(inlier, v0 / (v0 + r), 0.0)
        m1 = np.where(fresh, z, np.where(inlier, m0 + k * (z - m0), m0))
        v1 = np.where(fresh, np.maximum(r, vmin), np.where(inlier, np.maximum((1.0 - k) * v0, vmin), v0))
        # outlier: var += outlier_inflation (z - mu)^2 / gate^2
        v1 = np.where(outlier, v0 + c.outlier_inflation * (z - m0) ** 2 / c.gate**2, v1)
        mu[cells] = m1.astype(np.float32)
        var[cells] = v1.astype(np.float32)
        # n: 1 on a fresh estimate, + 1 on an inlier, unchanged on an outlier
        n[cells] = np.where(fresh, 1, n[cells] + inlier.astype(np.int32))
        # inferred_only: cleared by a measured measurement, set on a cell an inferred one starts
        if inferred is None:
            only[cells] = False
        else:
            only[cells] = np.where(inferred, only[cells] | empty, False)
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

    def drop_llr_at(self, flat: NDArray[np.intp], depth: float) -> FloatArray:
        """Generalised log-likelihood ratio "support at least ``depth`` below the floor" : "floor" (N,).

        The cell's estimate ``mu`` with std ``s`` (:meth:`std`: its variance plus ``systematic_std``)
        is tested between the floor, ``h = 0``, and a drop ``h <= -depth`` at its most likely
        height ``h* = min(mu, -depth)``::

            llr = log N(mu; h*, s^2) - log N(mu; 0, s^2) = (mu^2 - (mu - h*)^2) / (2 s^2)

        so ``llr = mu^2 / (2 s^2)`` at or below ``-depth`` and ``-depth (2 mu + depth) / (2 s^2)``
        above it: zero at ``mu = -depth / 2``, and the estimate's own spread decides how far past
        that a cell must read to count (a tight estimate of a 5 cm step does, a wide one does not).
        NaN where the cell is empty.

        Parameters
        ----------
        flat : ndarray of int, shape (N,)
            Row-major cell indices.
        depth : float
            Shallowest drop that is a hazard (m), > 0.
        """
        mu = self.mu.reshape(-1)[flat].astype(np.float64)
        s2 = self.var.reshape(-1)[flat].astype(np.float64) + self.config.systematic_std**2
        h_star = np.minimum(mu, -depth)
        return np.asarray((mu**2 - (mu - h_star) ** 2) / (2.0 * s2), np.float64)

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
