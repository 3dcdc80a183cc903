"""Rolling odom-frame log-odds grids for the drop-off and overhang classes.

The window follows the robot by whole cells, like costmap_2d's rolling window and
grid_map's ``move``: cells that stay inside keep their values bit for bit (an integer
shift of the arrays, no resampling); cells that leave are forgotten; cells that enter are
unknown. Hazards that left the camera's view are remembered while they remain inside the
window around the robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import gaussian_filter

from monohazard.cues.base import HAZARD_CLASSES, HazardClass
from monohazard.grids.window import GridWindow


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
        Fraction (0..1) by which observed cells with no supporting reading move back toward
        the prior each frame (the paper's decay).
    smoothing_sigma : float
        Std (cells) of the Gaussian applied to each new observation (the paper's
        smoothing of every new prediction); 0 disables.
    motion_blur_threshold : float
        Accumulated odometry position std (cells) at which the grid is blurred by it and the
        accumulator reset; 0 disables motion-uncertainty blurring.
    """

    clamp_min: float = -2.0
    clamp_max: float = 3.5
    prior: float = 0.0
    decay: float = 0.02
    smoothing_sigma: float = 0.7
    motion_blur_threshold: float = 0.75


def _normalized_smooth(values: NDArray[np.float32], mask: NDArray[np.bool_], sigma: float) -> NDArray[np.float32]:
    """Gaussian smoothing restricted to ``mask``: G*(v m) / G*(m) on masked cells, 0 elsewhere."""
    m = mask.astype(np.float32)
    num = gaussian_filter(values * m, sigma, mode="constant", truncate=2.5)
    den = gaussian_filter(m, sigma, mode="constant", truncate=2.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(mask & (den > 1e-6), num / np.maximum(den, 1e-6), 0.0)
    return out.astype(np.float32)


class HazardGrid:
    """Two log-odds layers on a rolling window.

    Parameters
    ----------
    resolution : float
        Cell side (m).
    size : float
        Window side (m); the window is square, centred on the robot.
    params : GridParams
    """

    def __init__(self, resolution: float, size: float, params: GridParams | None = None) -> None:
        n = max(3, round(size / resolution))
        self.params = params or GridParams()
        self.window = GridWindow(resolution, n, n, -(n // 2), -(n // 2))
        self.logodds: dict[HazardClass, NDArray[np.float32]] = {
            h: np.full((n, n), self.params.prior, np.float32) for h in HAZARD_CLASSES
        }
        self.observed: dict[HazardClass, NDArray[np.bool_]] = {h: np.zeros((n, n), bool) for h in HAZARD_CLASSES}
        self._pos_var = 0.0

    # ------------------------------------------------------------------ motion
    def move_to(self, x: float, y: float) -> tuple[int, int]:
        """Recentre the window on odom point (x, y) (m) by whole cells.

        Returns
        -------
        (di, dj) : tuple of int
            The shift of the window origin in cells along x and y.
        """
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
        layers are blurred by it (on observed cells) and the accumulator restarts.
        Returns True when a blur was applied.
        """
        thr = self.params.motion_blur_threshold
        if thr <= 0:
            return False
        self._pos_var += 0.5 * (max(var_x, 0.0) + max(var_y, 0.0))
        sigma_cells = float(np.sqrt(self._pos_var)) / self.window.resolution
        if sigma_cells < thr:
            return False
        for h in HAZARD_CLASSES:
            obs = self.observed[h]
            dev = (self.logodds[h] - self.params.prior).astype(np.float32)
            self.logodds[h] = np.where(
                obs, self.params.prior + _normalized_smooth(dev, obs, sigma_cells), self.logodds[h]
            ).astype(np.float32)
        self._pos_var = 0.0
        return True

    # ------------------------------------------------------------------ evidence
    def integrate(self, hazard: HazardClass, llr: NDArray[np.float32], observed: NDArray[np.bool_]) -> None:
        """Add one frame's fused evidence for a class (already weighted).

        ``l <- clamp(l + G*llr)`` on observed cells, then cells observed with no supporting
        (positive) reading decay toward the prior: ``l <- l0 + (1 - decay) (l - l0)``.
        """
        p = self.params
        if llr.shape != self.window.shape or observed.shape != self.window.shape:
            raise ValueError(
                f"integrate: expected arrays of shape {self.window.shape}, got {llr.shape} and {observed.shape}"
            )
        rows = np.flatnonzero(observed.any(axis=1))
        if rows.size == 0:
            return
        cols = np.flatnonzero(observed.any(axis=0))
        # work on the bounding box of the observed cells, padded by the smoothing kernel's reach
        pad = int(np.ceil(2.5 * p.smoothing_sigma)) + 1
        r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, observed.shape[0])
        c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, observed.shape[1])
        obs = observed[r0:r1, c0:c1]
        sub = llr[r0:r1, c0:c1]
        ev = _normalized_smooth(sub, obs, p.smoothing_sigma) if p.smoothing_sigma > 0 else np.where(obs, sub, 0)
        l = self.logodds[hazard][r0:r1, c0:c1]
        # l_t = clamp(l_{t-1} + llr_t)
        l += ev.astype(np.float32)
        if p.decay > 0:
            no_support = obs & (ev <= 0)
            # l <- l0 + (1 - decay)(l - l0)
            l[no_support] = p.prior + (1.0 - p.decay) * (l[no_support] - p.prior)
        np.clip(l, p.clamp_min, p.clamp_max, out=l)
        self.observed[hazard] |= observed

    def set_observed_values(
        self, hazard: HazardClass, values: NDArray[np.float32], observed: NDArray[np.bool_]
    ) -> None:
        """Overwrite observed cells with externally fused log-odds (the image-space grid mode)."""
        l = self.logodds[hazard]
        l[observed] = np.clip(values[observed], self.params.clamp_min, self.params.clamp_max)
        self.observed[hazard] |= observed


def shift_window_array(a: NDArray[np.generic], di: int, dj: int, fill: np.generic) -> NDArray[np.generic]:
    """Array of the window moved by (di, dj) cells: new[r, c] = old[r + dj, c + di]."""
    out = np.full_like(a, fill)
    rows, cols = a.shape
    if abs(di) >= cols or abs(dj) >= rows:
        return out
    src_r = slice(max(dj, 0), rows + min(dj, 0))
    dst_r = slice(max(-dj, 0), rows + min(-dj, 0))
    src_c = slice(max(di, 0), cols + min(di, 0))
    dst_c = slice(max(-di, 0), cols + min(-di, 0))
    out[dst_r, dst_c] = a[src_r, src_c]
    return out
