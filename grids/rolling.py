"""Rolling odom-frame log-odds grids for the drop-off and overhang classes.

The window follows the robot by whole cells, like costmap_2d's rolling window and
grid_map's ``move``: cells that stay inside keep their values bit for bit (an integer
shift of the arrays, no resampling); cells that leave are forgotten; cells that enter are
unknown. Hazards that left the camera's view are remembered while they remain inside the
window around the robot.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.grids.evidence import LLR_LIMIT, MIN_INFORMATIVE_LLR
from monohazard.grids.hazard import HAZARD_CLASSES, HazardClass
from monohazard.grids.logodds import logit
from monohazard.grids.window import GridWindow

log = logging.getLogger(__name__)


class GridError(ValueError):
    """Grid parameters or inputs the grid cannot accept (names the parameter and the value)."""


@dataclass(frozen=True)
class GridParams:
    """Update rule parameters (log-odds units unless said otherwise).

    Attributes
    ----------
    clamp_min, clamp_max : float
        Cell log-odds are clamped to this range (OctoMap's defaults -2, 3.5): a saturated
        cell can always be flipped by a bounded number of contrary readings.
    prior : float
        Log-odds of a never-observed cell.
    decay : float
        Fraction (0..1) by which cells with free evidence move back toward the prior each
        frame (the paper's decay), on top of that evidence.
    smoothing_sigma : float
        Std (cells) of the Gaussian applied to each new observation (the paper's
        smoothing of every new prediction); 0 disables.
    motion_blur_threshold : float
        Accumulated odometry position std (cells) at which the grid is blurred by it and the
        accumulator reset; 0 disables motion-uncertainty blurring.
    lethal_probability : float
        p at or above which a cell is lethal (``grid.lethal_probability``, the costmap's): a
        lethal cell leaves lethal only through free evidence of a healthy frame.
    free_probability : float
        p at or below which an observed cell is free (``grid.free_probability``): a cell is
        free only through free evidence; (free_probability, 0.5] is published as unknown.
    free_margin_cells : int
        Free cells within this many cells (Chebyshev) of a lethal cell of the same layer are
        published as unknown (``grid.free_margin`` / resolution, :mod:`monohazard.costmap`);
        the log-odds are not changed.

    Raises
    ------
    GridError
        A non-finite value, ``clamp_min >= clamp_max``, a prior outside the clamp range, a
        decay outside [0, 1], a negative sigma or threshold, a lethal probability outside
        (0.5, 1) or a free probability outside (0, 0.5].
    """

    clamp_min: float = -2.0
    clamp_max: float = 3.5
    prior: float = 0.0
    decay: float = 0.02
    smoothing_sigma: float = 0.7
    motion_blur_threshold: float = 0.75
    lethal_probability: float = 0.8
    free_probability: float = 0.45
    free_margin_cells: int = 0

    def __post_init__(self) -> None:
        for name in (
            "clamp_min",
            "clamp_max",
            "prior",
            "decay",
            "smoothing_sigma",
            "motion_blur_threshold",
            "lethal_probability",
            "free_probability",
        ):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise GridError(f"grid parameter {name} must be finite, got {value}")
        if not self.clamp_min < self.clamp_max:
            raise GridError(f"grid: clamp_min ({self.clamp_min}) must be < clamp_max ({self.clamp_max})")
        if not self.clamp_min <= self.prior <= self.clamp_max:
            raise GridError(f"grid: prior {self.prior} outside [clamp_min, clamp_max]")
        if not 0.0 <= self.decay <= 1.0:
            raise GridError(f"grid parameter decay must be in [0, 1], got {self.decay}")
        if self.smoothing_sigma < 0 or self.motion_blur_threshold < 0:
            raise GridError("grid parameters smoothing_sigma and motion_blur_threshold must be >= 0")
        if not 0.5 < self.lethal_probability < 1.0:
            raise GridError(f"grid parameter lethal_probability must be in (0.5, 1), got {self.lethal_probability}")
        if not 0.0 < self.free_probability <= 0.5:
            raise GridError(f"grid parameter free_probability must be in (0, 0.5], got {self.free_probability}")
        if not 0 <= self.free_margin_cells <= 20:
            raise GridError(f"grid parameter free_margin_cells must be in [0, 20], got {self.free_margin_cells}")

    @property
    def lethal_logodds(self) -> float:
        """Log-odds of ``lethal_probability``: ``l_L = log(p_L / (1 - p_L))``."""
        return float(logit(self.lethal_probability))


def gaussian_kernel(sigma: float, truncate: float = 2.5) -> NDArray[np.float64]:
    """1-D Gaussian taps ``exp(-x^2 / (2 sigma^2))``, normalised, x in [-r, r], r = int(truncate sigma + 0.5)."""
    radius = int(truncate * float(sigma) + 0.5)
    x = np.arange(-radius, radius + 1)
    phi = np.exp(-0.5 / (float(sigma) * float(sigma)) * x**2)
    return np.asarray(phi / phi.sum(), np.float64)


@functools.lru_cache(maxsize=16)
def _cached_kernel(sigma: float, truncate: float) -> NDArray[np.float64]:
    """:func:`gaussian_kernel` made once per (sigma, truncate) (read-only; 2-4 smoothings a frame use it)."""
    k = gaussian_kernel(sigma, truncate)
    k.setflags(write=False)
    return k


def gaussian_smooth(a: NDArray[np.float32], sigma: float, truncate: float = 2.5) -> NDArray[np.float32]:
    """Gaussian filter of a float32 array, zero outside: ``scipy.ndimage.gaussian_filter(a, sigma,
    mode="constant", truncate=truncate)``, computed the same way (one axis after the other, each pass in
    float64, rounded to float32 in between) with OpenCV's separable filter, about twice as fast."""
    k = _cached_kernel(float(sigma), float(truncate))
    one = np.ones(1)
    # rows (axis 0) first, then columns (axis 1), as scipy's axis order
    t = cv2.sepFilter2D(a.astype(np.float64), cv2.CV_64F, one, k, borderType=cv2.BORDER_CONSTANT).astype(np.float32)
    out = cv2.sepFilter2D(t.astype(np.float64), cv2.CV_64F, k, one, borderType=cv2.BORDER_CONSTANT)
    return np.asarray(out, np.float32).reshape(a.shape)


def _normalized_smooth(values: NDArray[np.float32], mask: NDArray[np.bool_], sigma: float) -> NDArray[np.float32]:
    """Gaussian smoothing restricted to ``mask``: G*(v m) / G*(m) on masked cells, 0 elsewhere."""
    m = mask.astype(np.float32)
    num = gaussian_smooth(values * m, sigma)
    den = gaussian_smooth(m, sigma)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(mask & (den > 1e-6), num / np.maximum(den, 1e-6), 0.0)
    return out.astype(np.float32)


class HazardGrid:
    """Two log-odds layers on a rolling window, with fail-safe semantics.

    A cell is *known* (``observed``) once it received non-zero evidence; a cue that looked at a
    cell and had nothing to say ("observed", LLR 0) leaves it as it was, so unknown never
    turns free. Values are always finite: non-finite evidence is dropped and counted in
    :attr:`dropped_nonfinite`. A lethal cell (``l >= lethal_logodds``) leaves lethal only
    through free (negative) evidence of a healthy frame: neither decay, nor motion blur, nor an
    unhealthy frame lowers it below the lethal level.

    Parameters
    ----------
    resolution : float
        Cell side (m).
    size : float
        Window side (m); the window is square, centred on the robot.
    params : GridParams

    Raises
    ------
    GridError
        ``resolution`` or ``size`` not finite and positive.
    """

    def __init__(self, resolution: float, size: float, params: GridParams | None = None) -> None:
        if not (np.isfinite(resolution) and np.isfinite(size) and resolution > 0 and size > 0):
            raise GridError(f"grid: resolution and size must be finite and > 0, got {resolution} and {size}")
        n = max(3, round(size / resolution))
        self.params = params or GridParams()
        self.window = GridWindow(resolution, n, n, -(n // 2), -(n // 2))
        self.logodds: dict[HazardClass, NDArray[np.float32]] = {
            h: np.full((n, n), self.params.prior, np.float32) for h in HAZARD_CLASSES
        }
        self.observed: dict[HazardClass, NDArray[np.bool_]] = {h: np.zeros((n, n), bool) for h in HAZARD_CLASSES}
        self.dropped_nonfinite: dict[HazardClass, int] = {h: 0 for h in HAZARD_CLASSES}
        self.ignored_variances = 0
        self._pos_var = 0.0

    # ------------------------------------------------------------------ motion
    def move_to(self, x: float, y: float) -> tuple[int, int]:
        """Recentre the window on odom point (x, y) (m) by whole cells.

        Returns
        -------
        (di, dj) : tuple of int
            The shift of the window origin in cells along x and y.

        Raises
        ------
        GridError
            x or y is not finite (the pose must be gated before it reaches the grid).
        """
        if not (np.isfinite(x) and np.isfinite(y)):
            raise GridError(f"move_to: the robot position must be finite, got ({x}, {y})")
        new = self.window.centered_on(x, y)
        di = new.origin_i - self.window.origin_i
        dj = new.origin_j - self.window.origin_j
        if di == 0 and dj == 0:
            return 0, 0
        for h in HAZARD_CLASSES:
            self.logodds[h] = shift_window_array(self.logodds[h], di, dj, np.float32(self.params.prior)).astype(
                np.float32, copy=False
            )
            self.observed[h] = shift_window_array(self.observed[h], di, dj, np.False_).astype(bool, copy=False)
        self.window = new
        return di, dj

    def add_motion_uncertainty(self, var_x: float, var_y: float) -> bool:
        """Fold one frame's odometry position variance (m^2) into the grid.

        Variances accumulate; once their std exceeds ``motion_blur_threshold`` cells the
        layers are blurred by it (on observed cells; the std is capped at a quarter of the
        window) and the accumulator restarts. A lethal cell keeps at least its value: pose
        uncertainty spreads a hazard, it does not dissolve it. Non-finite variances are
        ignored (counted in :attr:`ignored_variances`). Returns True when a blur was applied.
        """
        thr = self.params.motion_blur_threshold
        if thr <= 0:
            return False
        if not (np.isfinite(var_x) and np.isfinite(var_y)):
            self.ignored_variances += 1
            return False
        self._pos_var += 0.5 * (max(var_x, 0.0) + max(var_y, 0.0))
        sigma_cells = min(float(np.sqrt(self._pos_var)) / self.window.resolution, 0.25 * self.window.rows)
        if sigma_cells < thr:
            return False
        l_lethal = np.float32(self.params.lethal_logodds)
        for h in HAZARD_CLASSES:
            obs = self.observed[h]
            l = self.logodds[h]
            dev = (l - self.params.prior).astype(np.float32)
            blurred = np.where(obs, self.params.prior + _normalized_smooth(dev, obs, sigma_cells), l)
            # lethal cells stay at least where they were: l <- max(blur(l), l) where l >= l_L
            out = np.where(l >= l_lethal, np.maximum(blurred, l), blurred).astype(np.float32)
            # the blur is a weighted mean: it stays inside the clamp range up to float rounding
            self.logodds[h] = np.clip(out, self.params.clamp_min, self.params.clamp_max)
        self._pos_var = 0.0
        return True

    # ------------------------------------------------------------------ evidence
    def integrate(
        self,
        hazard: HazardClass,
        llr: NDArray[np.float32],
        observed: NDArray[np.bool_],
        healthy: bool = True,
    ) -> int:
        """Add one frame's fused evidence for a class (already weighted).

        Only *informative* cells change: observed with a finite LLR of at least
        ``MIN_INFORMATIVE_LLR`` in magnitude (observed with LLR 0 = "looked, uninformative": left
        as it was, and an unknown cell stays unknown). With G the Gaussian smoothing
        restricted to the informative cells and l0 the prior::

            l <- clamp(l + G*llr)                        on informative cells
            l <- l0 + (1 - decay) (l - l0)               where the smoothed evidence is <= 0
            l <- max(l, l_prev)                          where l_prev >= l_L and no free evidence

        On an unhealthy frame (``healthy=False``: the pipeline does not vouch for the frame's
        pose or images) only hazard evidence (LLR > 0) is applied and nothing is lowered.
        Non-finite LLRs on observed cells are dropped and counted in :attr:`dropped_nonfinite`.

        Parameters
        ----------
        hazard : HazardClass
        llr : ndarray, shape (rows, cols), float32
        observed : ndarray of bool, shape (rows, cols)
        healthy : bool

        Returns
        -------
        int
            Number of non-finite cells dropped.

        Raises
        ------
        GridError
            Arrays of the wrong shape.
        """
        p = self.params
        if llr.shape != self.window.shape or observed.shape != self.window.shape:
            raise GridError(
                f"integrate: expected arrays of shape {self.window.shape}, got {llr.shape} and {observed.shape}"
            )
        obs_all = np.asarray(observed, dtype=bool)
        finite = np.isfinite(llr)
        n_bad = int(np.count_nonzero(obs_all & ~finite))
        if n_bad:
            self.dropped_nonfinite[hazard] += n_bad
            log.warning("grid %s: dropped %d cells of non-finite evidence", hazard.value, n_bad)
        eps = MIN_INFORMATIVE_LLR
        with np.errstate(invalid="ignore"):
            informative = obs_all & finite & ((llr >= eps) if not healthy else (np.abs(llr) >= eps))
        rows = np.flatnonzero(informative.any(axis=1))
        if rows.size == 0:
            return n_bad
        cols = np.flatnonzero(informative.any(axis=0))
        # work on the bounding box of the informative cells, padded by the smoothing kernel's reach
        pad = int(np.ceil(2.5 * p.smoothing_sigma)) + 1
        r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, informative.shape[0])
        c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, informative.shape[1])
        obs = informative[r0:r1, c0:c1]
        sub = np.clip(np.where(obs, llr[r0:r1, c0:c1], 0.0), -LLR_LIMIT, LLR_LIMIT).astype(np.float32)
        ev = _normalized_smooth(sub, obs, p.smoothing_sigma) if p.smoothing_sigma > 0 else sub
        l = self.logodds[hazard][r0:r1, c0:c1]
        l_prev = l.copy()
        # l_t = clamp(l_{t-1} + llr_t)
        l += ev.astype(np.float32)
        if p.decay > 0:
            no_support = obs & (ev <= 0)
            # l <- l0 + (1 - decay)(l - l0)
            # (the same float32 operations as l[no_support] = ..., without the boolean gather and scatter)
            np.copyto(l, p.prior + (1.0 - p.decay) * (l - p.prior), where=no_support)
        np.clip(l, p.clamp_min, p.clamp_max, out=l)
        # a lethal cell leaves lethal only through free evidence (ev < 0) of a healthy frame
        keep = (l_prev >= np.float32(p.lethal_logodds)) & ~((ev < 0) & healthy)
        np.maximum(l, np.where(keep, l_prev, l), out=l)
        if not healthy:
            np.maximum(l, l_prev, out=l)
        self.observed[hazard] |= informative
        return n_bad

    def set_observed_values(self, hazard: HazardClass, values: NDArray[np.float32], observed: NDArray[np.bool_]) -> int:
        """Overwrite observed cells with externally fused log-odds (the image-space grid mode).

        Non-finite values are dropped (the cell keeps its value) and counted; returns their number.
        """
        l = self.logodds[hazard]
        ok = observed & np.isfinite(values)
        n_bad = int(np.count_nonzero(observed) - np.count_nonzero(ok))
        self.dropped_nonfinite[hazard] += n_bad
        l[ok] = np.clip(values[ok], self.params.clamp_min, self.params.clamp_max)
        self.observed[hazard] |= ok
        return n_bad


def shift_window_array(a: NDArray[np.generic], di: int, dj: int, fill: np.generic) -> NDArray[np.generic]:
    """Array of the window moved by (di, dj) cells: new[r, c] = old[r + dj, c + di], ``fill`` where old has no cell."""
    rows, cols = a.shape
    if abs(di) >= cols or abs(dj) >= rows:
        return np.full_like(a, fill)
    out = np.empty_like(a)
    src_r = slice(max(dj, 0), rows + min(dj, 0))
    dst_r = slice(max(-dj, 0), rows + min(-dj, 0))
    src_c = slice(max(di, 0), cols + min(di, 0))
    dst_c = slice(max(-di, 0), cols + min(-di, 0))
    out[dst_r, dst_c] = a[src_r, src_c]
    # the cells that entered the window: strips of |dj| rows and |di| columns
    out[: dst_r.start] = fill
    out[dst_r.stop :] = fill
    out[:, : dst_c.start] = fill
    out[:, dst_c.stop :] = fill
    return out
