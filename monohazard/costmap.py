"""From hazard probabilities to planner values.

Nav2 / costmap_2d cost values (``nav2_costmap_2d/cost_values.hpp``)::

    0       FREE_SPACE
    1..252  graded cost
    253     INSCRIBED_INFLATED_OBSTACLE
    254     LETHAL_OBSTACLE
    255     NO_INFORMATION

Mapping used here, for a hazard probability p of an observed cell, with the lethal
threshold p_L (default 0.8) and the free threshold p_F = 0.5 (the prior):

- never observed -> 255 (unknown is never free)
- p >= p_L -> 254
- p <= p_F -> 0
- otherwise -> 1 + round(251 (p - p_F) / (p_L - p_F)) clipped to 1..252

253 is never produced by this layer: inscribed inflation is the planner's inflation
layer's job. ``nav_msgs/OccupancyGrid`` values: -1 unknown, else round(100 p), so that
costmap_2d's StaticLayer (``lethal_cost_threshold`` 100 scaled by p_L) reads them back
consistently. The combined costmap takes, per cell, the most severe class: lethal if any
class is lethal, otherwise unknown if any class is unknown, otherwise the larger cost.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from monohazard.grids.logodds import sigmoid

FREE_SPACE = 0
INSCRIBED = 253
LETHAL = 254
NO_INFORMATION = 255


def probability_to_cost(p: ArrayLike, observed: ArrayLike, lethal_probability: float = 0.8) -> NDArray[np.uint8]:
    """Nav2 cost values (uint8) of probabilities; unobserved cells are NO_INFORMATION."""
    P = np.asarray(p, dtype=np.float64)
    obs = np.asarray(observed, dtype=bool)
    span = lethal_probability - 0.5
    # cost = 1 + round(251 (p - 0.5) / (p_L - 0.5)) in the graded band
    graded = 1 + np.rint(251.0 * (P - 0.5) / span)
    cost = np.where(P <= 0.5, FREE_SPACE, np.clip(graded, 1, 252))
    cost = np.where(lethal_probability <= P, LETHAL, cost)
    cost = np.where(obs, cost, NO_INFORMATION)
    return cost.astype(np.uint8)


def cost_to_probability(
    cost: ArrayLike, lethal_probability: float = 0.8
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Inverse of :func:`probability_to_cost` up to quantisation: (p, observed).

    FREE_SPACE maps to 0.5 (the free threshold), LETHAL to ``lethal_probability``.
    """
    c = np.asarray(cost, dtype=np.float64)
    span = lethal_probability - 0.5
    # p = 0.5 + (c - 1) span / 251, nudged inside the band so that 1 and 252 map back exactly
    p = np.where(c == FREE_SPACE, 0.5, 0.5 + np.clip(c - 1, 0.3, 250.7) * span / 251.0)
    p = np.where(c >= LETHAL, lethal_probability, p)
    observed = c != NO_INFORMATION
    return np.where(observed, p, np.nan), observed


def probability_to_occupancy(p: ArrayLike, observed: ArrayLike) -> NDArray[np.int8]:
    """``nav_msgs/OccupancyGrid`` data values: -1 unknown, else round(100 p)."""
    P = np.asarray(p, dtype=np.float64)
    occ = np.where(np.asarray(observed, dtype=bool), np.rint(100.0 * np.clip(P, 0, 1)), -1)
    return occ.astype(np.int8)


def occupancy_to_cost(occ: ArrayLike, lethal_probability: float = 0.8) -> NDArray[np.uint8]:
    """Nav2 cost of OccupancyGrid values, consistent with :func:`probability_to_cost`."""
    o = np.asarray(occ, dtype=np.int16)
    return probability_to_cost(o / 100.0, o >= 0, lethal_probability)


def combine_costs(*costs: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Most severe class per cell: lethal > unknown > max graded cost."""
    stack = np.stack(costs)
    lethal = np.any(stack == LETHAL, axis=0)
    unknown = np.any(stack == NO_INFORMATION, axis=0)
    known_max = np.where(stack == NO_INFORMATION, 0, stack).max(axis=0)
    out = np.where(lethal, LETHAL, np.where(unknown, NO_INFORMATION, known_max))
    return out.astype(np.uint8)


def logodds_to_cost(l: ArrayLike, observed: ArrayLike, lethal_probability: float = 0.8) -> NDArray[np.uint8]:
    """Shortcut: Nav2 cost of log-odds."""
    return probability_to_cost(sigmoid(l), observed, lethal_probability)
