"""From hazard probabilities to planner values.

Nav2 / costmap_2d cost values (``nav2_costmap_2d/cost_values.hpp``)::

    0       FREE_SPACE
    1..252  graded cost
    253     INSCRIBED_INFLATED_OBSTACLE
    254     LETHAL_OBSTACLE
    255     NO_INFORMATION

Mapping used here, for a hazard probability p of an observed cell, with the lethal
threshold p_L (``grid.lethal_probability``, default 0.8) and the free threshold p_F
(``grid.free_probability``, default 0.45, below the prior 0.5):

- never observed -> 255 (unknown is never free)
- p >= p_L -> 254
- p <= p_F -> 0 (free: the cell has free evidence, at least logit(p_F) = -0.2 in log-odds)
- p_F < p <= 0.5 -> 255 (observed, but with too little free evidence to call it free: a
  cell looked at once or twice from far, l ~ -0.03, is unknown, not free)
- otherwise -> 1 + round(251 (p - 0.5) / (p_L - 0.5)) clipped to 1..252

The band (p_F, 0.5] is map_server's ``free_thresh`` idea (between the thresholds is
unknown): a cell is free only through positive free evidence, never for lack of hazard
evidence (docs/SAFETY.md, "Free needs free evidence").

253 is never produced by this layer: inscribed inflation is the planner's inflation
layer's job.

``nav_msgs/OccupancyGrid`` values are chosen for the StaticLayer of Nav2 and costmap_2d
(``interpretValue``: a value >= ``lethal_cost_threshold`` (default 100) is lethal; with
``trinary_costmap: true`` (default) everything else known is free; otherwise the cost is
``value / lethal_cost_threshold * 254``; -1 is unknown only with ``track_unknown_space:
true``)::

    -1        never observed, or p_F < p <= 0.5 (too little free evidence)
    100       p >= p_L (lethal)
    0         p <= p_F
    1..99     round(100 (p - 0.5) / (p_L - 0.5)) in between

so a lethal cell is lethal under the default StaticLayer settings, and the graded band
reads back as a graded cost with ``trinary_costmap: false``. The combined costmap takes,
per cell, the most severe class: lethal if any class is lethal, otherwise unknown if any
class is unknown, otherwise the larger cost.

Non-finite input is never free: NaN (and -inf) is unknown, +inf is lethal.

**Free margin** (``free_margin_cells`` = m, ``grid.free_margin``): on a 2-D layer, a cell that
would be free but lies within m cells (Chebyshev distance, the (2m+1) x (2m+1) square) of a
lethal cell of the same layer is published as unknown. A drop-off edge is located to a cell or
two (edge fill, smoothing, sub-cell position of the lip), so the layer does not assert free
floor right next to what it calls lethal; the log-odds themselves are not changed, and lethal
cells stay exactly as they are.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import maximum_filter

FREE_SPACE = 0
INSCRIBED = 253
LETHAL = 254
NO_INFORMATION = 255

OCC_UNKNOWN = -1
OCC_FREE = 0
OCC_LETHAL = 100

#: Default free threshold p_F (``grid.free_probability``): p <= p_F is free, (p_F, 0.5] unknown.
FREE_PROBABILITY = 0.45


def _known(P: NDArray[np.float64], observed: ArrayLike) -> NDArray[np.bool_]:
    """Observed cells whose value is usable: NaN and -inf count as never observed."""
    known: NDArray[np.bool_] = np.asarray(observed, dtype=bool) & ~np.isnan(P) & ~np.isneginf(P)
    return known


def free_near_lethal(lethal: NDArray[np.bool_], free: NDArray[np.bool_], margin_cells: int) -> NDArray[np.bool_]:
    """Free cells within ``margin_cells`` (Chebyshev distance) of a lethal cell (module docstring).

    Parameters
    ----------
    lethal, free : ndarray of bool, shape (rows, cols)
        Lethal and free cells of one layer.
    margin_cells : int
        m >= 0; 0 (or a layer that is not 2-D) withholds nothing.

    Returns
    -------
    ndarray of bool, shape (rows, cols)
        The free cells to publish as unknown instead.
    """
    if margin_cells < 0:
        raise ValueError(f"free_margin_cells must be >= 0, got {margin_cells}")
    if margin_cells == 0 or lethal.ndim != 2 or not lethal.any():
        return np.zeros(free.shape, dtype=bool)
    size = 2 * int(margin_cells) + 1
    near = maximum_filter(lethal.astype(np.uint8), size=size, mode="constant", cval=0).astype(bool)
    return np.asarray(near & free, dtype=bool)


def probability_to_cost(
    p: ArrayLike,
    observed: ArrayLike,
    lethal_probability: float = 0.8,
    free_probability: float = FREE_PROBABILITY,
    free_margin_cells: int = 0,
) -> NDArray[np.uint8]:
    """Nav2 cost values (uint8) of probabilities; unobserved cells are NO_INFORMATION.

    NaN and -inf are NO_INFORMATION, +inf (and anything >= ``lethal_probability``) LETHAL;
    FREE_SPACE only at p <= ``free_probability``, NO_INFORMATION in (``free_probability``, 0.5]
    and, for a 2-D layer, within ``free_margin_cells`` of a LETHAL cell (:func:`free_near_lethal`).
    """
    P = np.asarray(p, dtype=np.float64)
    known = _known(P, observed) & ~_weakly_free(P, free_probability)
    span = lethal_probability - 0.5
    Pf = np.where(known & np.isfinite(P), P, 0.5)
    # cost = 1 + round(251 (p - 0.5) / (p_L - 0.5)) in the graded band
    graded = 1 + np.rint(251.0 * (Pf - 0.5) / span)
    cost = np.where(Pf <= 0.5, FREE_SPACE, np.clip(graded, 1, 252))
    cost = np.where((lethal_probability <= Pf) | np.isposinf(P), LETHAL, cost)
    cost = np.where(known, cost, NO_INFORMATION)
    withheld = free_near_lethal(cost == LETHAL, cost == FREE_SPACE, free_margin_cells)
    return np.where(withheld, NO_INFORMATION, cost).astype(np.uint8)


def _weakly_free(P: NDArray[np.float64], free_probability: float) -> NDArray[np.bool_]:
    """Cells in (p_F, 0.5]: observed, but without enough free evidence to be called free."""
    if not 0.0 < free_probability <= 0.5:
        raise ValueError(f"free_probability must be in (0, 0.5], got {free_probability}")
    with np.errstate(invalid="ignore"):
        return np.asarray((free_probability < P) & (P <= 0.5), dtype=bool)


def cost_to_probability(
    cost: ArrayLike, lethal_probability: float = 0.8, free_probability: float = FREE_PROBABILITY
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Inverse of :func:`probability_to_cost` up to quantisation: (p, observed).

    FREE_SPACE maps to ``free_probability`` (the free threshold), LETHAL to ``lethal_probability``.
    """
    c = np.asarray(cost, dtype=np.float64)
    span = lethal_probability - 0.5
    # p = 0.5 + (c - 1) span / 251, nudged inside the band so that 1 and 252 map back exactly
    p = np.where(c == FREE_SPACE, free_probability, 0.5 + np.clip(c - 1, 0.3, 250.7) * span / 251.0)
    p = np.where(c >= LETHAL, lethal_probability, p)
    observed = c != NO_INFORMATION
    return np.where(observed, p, np.nan), observed


def probability_to_occupancy(
    p: ArrayLike,
    observed: ArrayLike,
    lethal_probability: float = 0.8,
    free_probability: float = FREE_PROBABILITY,
    free_margin_cells: int = 0,
) -> NDArray[np.int8]:
    """``nav_msgs/OccupancyGrid`` data values (int8) of probabilities (see the module docstring).

    -1 unknown (also NaN, -inf, and p in (``free_probability``, 0.5]), 100 lethal (p >= p_L,
    +inf), 0 for p <= ``free_probability``, else ``round(100 (p - 0.5) / (p_L - 0.5))``
    clipped to 1..99; for a 2-D layer, free cells within ``free_margin_cells`` of a lethal cell
    are -1 (:func:`free_near_lethal`).
    """
    P = np.asarray(p, dtype=np.float64)
    known = _known(P, observed) & ~_weakly_free(P, free_probability)
    Pf = np.where(known & np.isfinite(P), P, 0.5)
    graded = np.clip(np.rint(100.0 * (Pf - 0.5) / (lethal_probability - 0.5)), 1, 99)
    occ = np.where(Pf <= 0.5, OCC_FREE, graded)
    occ = np.where((lethal_probability <= Pf) | np.isposinf(P), OCC_LETHAL, occ)
    occ = np.where(known, occ, OCC_UNKNOWN)
    withheld = free_near_lethal(occ == OCC_LETHAL, occ == OCC_FREE, free_margin_cells)
    return np.where(withheld, OCC_UNKNOWN, occ).astype(np.int8)


def occupancy_to_cost(occ: ArrayLike) -> NDArray[np.uint8]:
    """Nav2 cost of OccupancyGrid values written by this module (inverse up to quantisation).

    -1 (and any negative value) -> 255, 100 -> 254, 0 -> 0, 1..99 -> ``1 + round(251 (o - 1) / 98)``.
    """
    o = np.asarray(occ, dtype=np.int16)
    graded = 1 + np.rint(251.0 * (np.clip(o, 1, 99) - 1) / 98.0)
    cost = np.where(o <= 0, FREE_SPACE, np.where(o >= OCC_LETHAL, LETHAL, graded))
    return np.where(o < 0, NO_INFORMATION, cost).astype(np.uint8)


def cost_to_occupancy(cost: ArrayLike) -> NDArray[np.int8]:
    """OccupancyGrid values of Nav2 costs: 255 -> -1, 253/254 -> 100, 0 -> 0, 1..252 -> 1..99."""
    c = np.asarray(cost, dtype=np.int16)
    graded = np.clip(1 + np.rint(98.0 * (c - 1) / 251.0), 1, 99)
    occ = np.where(c == FREE_SPACE, OCC_FREE, np.where(c >= INSCRIBED, OCC_LETHAL, graded))
    return np.where(c == NO_INFORMATION, OCC_UNKNOWN, occ).astype(np.int8)


def combine_costs(*costs: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Most severe class per cell: lethal > unknown > max graded cost."""
    stack = np.stack(costs)
    lethal = np.any(stack == LETHAL, axis=0)
    unknown = np.any(stack == NO_INFORMATION, axis=0)
    known_max = np.where(stack == NO_INFORMATION, 0, stack).max(axis=0)
    out = np.where(lethal, LETHAL, np.where(unknown, NO_INFORMATION, known_max))
    return out.astype(np.uint8)


def logodds_to_cost(
    l: ArrayLike,
    observed: ArrayLike,
    lethal_probability: float = 0.8,
    free_probability: float = FREE_PROBABILITY,
    free_margin_cells: int = 0,
) -> NDArray[np.uint8]:
    """Nav2 cost of log-odds: NaN and -inf unknown, +inf lethal, free only at l <= logit(p_F)
    (and outside the free margin, :func:`probability_to_cost`)."""
    L = np.asarray(l, dtype=np.float64)
    return probability_to_cost(
        _logodds_probability(L), observed, lethal_probability, free_probability, free_margin_cells
    )


def logodds_to_occupancy(
    l: ArrayLike,
    observed: ArrayLike,
    lethal_probability: float = 0.8,
    free_probability: float = FREE_PROBABILITY,
    free_margin_cells: int = 0,
) -> NDArray[np.int8]:
    """OccupancyGrid values of log-odds: NaN and -inf unknown, +inf lethal, free only at l <= logit(p_F)
    (and outside the free margin, :func:`probability_to_occupancy`)."""
    L = np.asarray(l, dtype=np.float64)
    return probability_to_occupancy(
        _logodds_probability(L), observed, lethal_probability, free_probability, free_margin_cells
    )


def _logodds_probability(L: NDArray[np.float64]) -> NDArray[np.float64]:
    """p = 1 / (1 + exp(-l)), keeping the non-finite markers: NaN -> NaN, -inf -> -inf, +inf -> +inf.

    Evaluated without overflow on either side (the same function as ``grids.logodds.sigmoid``;
    repeated here so the bottom-floor costmap does not import the grids).
    """
    x = np.nan_to_num(L, nan=0.0, posinf=0.0, neginf=0.0)
    e = np.exp(-np.abs(x))
    p = np.where(x >= 0, 1.0 / (1.0 + e), e / (1.0 + e))
    return np.asarray(np.where(np.isfinite(L), p, L), dtype=np.float64)


def layer_occupancies(
    layers: Mapping[str, tuple[ArrayLike, ArrayLike]],
    lethal_probability: float = 0.8,
    free_probability: float = FREE_PROBABILITY,
    free_margin_cells: int = 0,
) -> dict[str, NDArray[np.int8]]:
    """OccupancyGrid values of every hazard layer plus the combined ``costmap``.

    Parameters
    ----------
    layers : dict
        Layer name (``dropoff``, ``overhang``) -> (log-odds, observed), arrays of one shape.

    Returns
    -------
    dict
        The same names plus ``costmap`` -> int8 arrays (-1, 0..100), the values written to
        ``maps/*.pgm`` and published as ``/hazards/<name>``.
    """
    out: dict[str, NDArray[np.int8]] = {}
    costs = []
    for name, (l, observed) in layers.items():
        out[name] = logodds_to_occupancy(l, observed, lethal_probability, free_probability, free_margin_cells)
        costs.append(logodds_to_cost(l, observed, lethal_probability, free_probability, free_margin_cells))
    out["costmap"] = cost_to_occupancy(combine_costs(*costs))
    return out
