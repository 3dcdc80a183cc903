"""The one evidence path of the grids: per-reading LLRs in the base frame -> per-cell evidence in odom.

Every cue hands its readings of a hazard class to :func:`cell_evidence` (OctoMap-style: the
map owns its sensor-model update rule). See docs/CUES.md, "How readings become cells".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from monohazard.geometry.transforms import base_to_odom_xy
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: Largest |LLR| one reading may carry (log-odds units); larger values are clipped to it, so that
#: sums over many readings stay finite. The grid clamps cells to a few units anyway.
LLR_LIMIT = 100.0

#: Smallest |LLR| that counts as evidence: weaker cells are "looked, uninformative" (a cell at
#: l = 1e-30 would read p = 0.5 exactly, i.e. free, in double precision).
MIN_INFORMATIVE_LLR = 1e-6


class EvidenceError(ValueError):
    """Readings or evidence parameters that cannot be turned into cells."""


@dataclass(frozen=True)
class Readings:
    """Readings of one hazard class for one frame, in the base frame.

    Attributes
    ----------
    xy_base : ndarray, shape (N, 2), float64
        Where each reading puts its evidence on the floor plane, base frame (m).
    llr : ndarray, shape (N,), float64
        Log-likelihood ratio of each reading: > 0 for the hazard, < 0 against it (free).
    hazard : ndarray of bool, shape (N,)
        Readings that support the hazard (see :func:`cell_evidence`).
    surface : ndarray of bool, shape (N,)
        Readings that count in the denominator of the hazard fraction (surface hits); ray-pass
        samples ("the ray went through here") are not surface readings.

    Raises
    ------
    EvidenceError
        Arrays of inconsistent shapes.
    """

    xy_base: FloatArray
    llr: FloatArray
    hazard: BoolArray
    surface: BoolArray

    def __post_init__(self) -> None:
        n = self.llr.shape[0] if self.llr.ndim == 1 else -1
        if (
            self.xy_base.ndim != 2
            or self.xy_base.shape[1] != 2
            or n < 0
            or self.xy_base.shape[0] != n
            or self.hazard.shape != (n,)
            or self.surface.shape != (n,)
        ):
            raise EvidenceError(
                "readings: expected xy_base (N, 2), llr (N,), hazard (N,), surface (N,), got "
                f"{self.xy_base.shape}, {self.llr.shape}, {self.hazard.shape}, {self.surface.shape}"
            )

    @classmethod
    def of(
        cls,
        xy_base: ArrayLike,
        llr: ArrayLike,
        hazard: ArrayLike | bool = False,
        surface: ArrayLike | bool = True,
    ) -> Readings:
        """Readings from array-likes; a scalar ``llr``, ``hazard`` or ``surface`` applies to every reading."""
        xy = np.asarray(xy_base, dtype=np.float64)
        if xy.size == 0:
            xy = xy.reshape(0, 2)
        n = xy.shape[0] if xy.ndim == 2 else -1
        v = np.asarray(llr, dtype=np.float64)
        h = np.asarray(hazard, dtype=bool)
        s = np.asarray(surface, dtype=bool)
        if n >= 0:
            v = np.broadcast_to(v, (n,)) if v.ndim == 0 else v
            h = np.broadcast_to(h, (n,)) if h.ndim == 0 else h
            s = np.broadcast_to(s, (n,)) if s.ndim == 0 else s
        return cls(xy, v, h, s)

    @classmethod
    def empty(cls) -> Readings:
        """No readings."""
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool), np.zeros(0, bool))

    @classmethod
    def concat(cls, parts: Sequence[Readings]) -> Readings:
        """All readings of ``parts`` in one set."""
        if not parts:
            return cls.empty()
        return cls(
            np.concatenate([p.xy_base for p in parts]),
            np.concatenate([p.llr for p in parts]),
            np.concatenate([p.hazard for p in parts]),
            np.concatenate([p.surface for p in parts]),
        )

    def __len__(self) -> int:
        return int(self.llr.shape[0])

    def select(self, mask: BoolArray) -> Readings:
        """The readings where ``mask`` (N,) is True."""
        return Readings(self.xy_base[mask], self.llr[mask], self.hazard[mask], self.surface[mask])


@dataclass(frozen=True)
class CellEvidence:
    """One hazard class's evidence of one frame on a window.

    Attributes
    ----------
    llr : ndarray, shape (rows, cols), float32
        Per-cell LLR (0 where no reading).
    observed : ndarray of bool, shape (rows, cols)
        Cells with at least one valid reading ("looked"). A looked-at cell whose LLR is 0 is
        "looked, uninformative": the grid leaves it as it was (it never turns free).
    readings_used : int
        Readings that reached a cell.
    dropped_nonfinite : int
        Readings dropped because their position or LLR was NaN or inf.
    dropped_out_of_range : int
        Readings dropped because they lie farther than ``max_range`` from the sensor.
    """

    llr: NDArray[np.float32]
    observed: BoolArray
    readings_used: int = 0
    dropped_nonfinite: int = 0
    dropped_out_of_range: int = 0

    @property
    def informative(self) -> BoolArray:
        """Cells observed with evidence: ``|llr| >= MIN_INFORMATIVE_LLR``."""
        return np.asarray(self.observed & (np.abs(self.llr) >= MIN_INFORMATIVE_LLR), dtype=bool)


def cells_of_base(window: GridWindow, odom_T_base: ArrayLike, xy_base: ArrayLike) -> tuple[NDArray[np.intp], BoolArray]:
    """Flat cell index (``row * cols + col``) of base-frame floor points on an odom window.

    Parameters
    ----------
    window : GridWindow
    odom_T_base : array-like, shape (4, 4)
    xy_base : array-like, shape (N, 2)
        Points in the base frame (m).

    Returns
    -------
    flat : ndarray of int, shape (N,)
        Only meaningful where ``inside``.
    inside : ndarray of bool, shape (N,)
        Points inside the window (NaN points are outside).
    """
    rows, cols, inside = window.cell_of(base_to_odom_xy(odom_T_base, xy_base))
    return rows * window.cols + cols, inside


def unique_inverse(flat: NDArray[np.intp], n_cells: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """``np.unique(flat, return_inverse=True)`` of cell indices in ``[0, n_cells)``, by a mask and a lookup table.

    The same two arrays (distinct cells ascending; ``cells[idx] == flat``) without a sort: 2-6x
    faster for the 4,000-28,000 readings of a frame on a 240 x 240 window.

    Parameters
    ----------
    flat : ndarray of intp, shape (N,)
        Flat cell indices, each in ``[0, n_cells)``.
    n_cells : int

    Returns
    -------
    cells : ndarray of intp, shape (M,)
    idx : ndarray of intp, shape (N,)
    """
    mask = np.zeros(n_cells, bool)
    mask[flat] = True
    cells = np.flatnonzero(mask)
    # lut[cell] = rank of the cell among the distinct cells
    lut = np.empty(n_cells, np.intp)
    lut[cells] = np.arange(cells.size)
    return cells, lut[flat]


def cell_evidence(
    window: GridWindow,
    odom_T_base: ArrayLike,
    readings: Readings,
    *,
    origin_xy: ArrayLike,
    max_range: float,
    hazard_fraction: float,
) -> CellEvidence:
    """Per-cell evidence of one frame's readings of one hazard class.

    Readings whose position or LLR is not finite are dropped (and counted), so are readings
    farther than ``max_range`` (horizontally) from the sensor at ``origin_xy``; LLRs are clipped
    to +-``LLR_LIMIT``. Readings that fall in one cell are not independent (neighbouring pixels
    see the same surface through the same errors), so a cell gets their mean -- except that a
    thin hazard must not be averaged away by the floor around it: with ``n_h`` hazard readings
    and ``n_s`` surface readings in cell c,

        llr_c = mean(llr_i : i in c, hazard_i)   if n_h > 0 and n_h >= hazard_fraction * n_s
        llr_c = mean(llr_i : i in c)             otherwise

    Parameters
    ----------
    window : GridWindow
        The odom window the evidence is expressed on.
    odom_T_base : array-like, shape (4, 4)
        Pose of the base in odom for this frame.
    readings : Readings
        Positions in the base frame (m).
    origin_xy : array-like, shape (2,)
        Sensor (camera centre) position in the base frame (m).
    max_range : float
        Horizontal range limit (m): cues pass ``hazard.max_range`` (``CueSetup.max_range``);
        ``inf`` only for callers that apply the limit themselves.
    hazard_fraction : float
        In (0, 1].

    Returns
    -------
    CellEvidence

    Raises
    ------
    EvidenceError
        ``max_range`` not > 0, ``hazard_fraction`` outside (0, 1], or a
        non-finite pose / origin.
    """
    if not max_range > 0:  # also rejects NaN
        raise EvidenceError(f"cell_evidence: max_range must be > 0 (inf: no limit), got {max_range}")
    if not (0 < hazard_fraction <= 1):
        raise EvidenceError(f"cell_evidence: hazard_fraction must be in (0, 1], got {hazard_fraction}")
    T = np.asarray(odom_T_base, dtype=np.float64)
    o = np.asarray(origin_xy, dtype=np.float64).reshape(-1)[:2]
    if not (np.all(np.isfinite(T)) and np.all(np.isfinite(o))):
        raise EvidenceError("cell_evidence: odom_T_base and origin_xy must be finite")
    n_cells = window.rows * window.cols
    llr = np.zeros(n_cells, np.float32)
    seen = np.zeros(n_cells, bool)
    xy = readings.xy_base
    v_all = readings.llr
    # horizontal range from the sensor: d^2 = |xy - o|^2 (NaN or inf for non-finite positions)
    dx = xy[:, 0] - o[0]
    dy = xy[:, 1] - o[1]
    d2 = dx * dx + dy * dy
    finite = np.isfinite(v_all) & np.isfinite(d2)
    if not np.all(finite):  # rare: tell huge-but-finite positions (d^2 overflows) from NaN / inf ones
        finite = np.isfinite(v_all) & np.isfinite(xy).all(axis=1)
    with np.errstate(invalid="ignore"):
        in_range = finite & (d2 <= max_range * max_range)
    n_nonfinite = int(len(readings) - np.count_nonzero(finite))
    n_far = int(np.count_nonzero(finite) - np.count_nonzero(in_range))
    used = np.flatnonzero(in_range)
    x, y = xy[used, 0], xy[used, 1]
    R = T[:2, :2]
    # xy_odom = odom_R_base xy_base + odom_t_base, then the window cell (as GridWindow.cell_of)
    fi = np.floor((R[0, 0] * x + R[0, 1] * y + T[0, 3]) / window.resolution) - window.origin_i
    fj = np.floor((R[1, 0] * x + R[1, 1] * y + T[1, 3]) / window.resolution) - window.origin_j
    inside = (fi >= 0) & (fi < window.cols) & (fj >= 0) & (fj < window.rows)
    sel = used[inside]
    flat = (fj[inside] * window.cols + fi[inside]).astype(np.intp)
    if flat.size == 0:
        return CellEvidence(llr.reshape(window.shape), seen.reshape(window.shape), 0, n_nonfinite, n_far)
    v = np.clip(v_all[sel], -LLR_LIMIT, LLR_LIMIT)
    hz = readings.hazard[sel]
    surf = readings.surface[sel]
    # few readings: group over the touched cells only; many: dense counts are cheaper than a sort
    if flat.size < n_cells // 2:
        cells, idx = unique_inverse(flat, n_cells)
    else:
        cells, idx = np.arange(n_cells), flat
    m = len(cells)
    cnt = np.bincount(idx, minlength=m)
    scnt = np.bincount(idx[surf], minlength=m)
    tot = np.bincount(idx, weights=v, minlength=m)
    hcnt = np.bincount(idx[hz], minlength=m)
    htot = np.bincount(idx[hz], weights=v[hz], minlength=m)
    # mean over all readings, or over the hazard readings when n_h >= fraction * n_s
    mean_all = tot / np.maximum(cnt, 1)
    mean_hz = htot / np.maximum(hcnt, 1)
    use_hz = (hcnt > 0) & (hcnt >= hazard_fraction * scnt)
    llr[cells] = np.where(use_hz, mean_hz, mean_all)
    seen[cells] = cnt > 0
    return CellEvidence(llr.reshape(window.shape), seen.reshape(window.shape), int(flat.size), n_nonfinite, n_far)
