"""Running minima of a plane-sweep cost volume along the plane axis (shared by both sweeps)."""

from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

_Cost = TypeVar("_Cost", bound=NDArray[np.generic])


def running_minima(cost: _Cost) -> tuple[_Cost, _Cost]:
    """Prefix and suffix minima over the planes: ``lo[j] = min(cost[0..j])``, ``hi[j] = min(cost[j..])``.

    Parameters
    ----------
    cost : ndarray, shape (n_k, n_px)
        Cost per plane (rows, in height order) and pixel; any ordered dtype, not modified.

    Returns
    -------
    lo, hi : ndarray, shape (n_k, n_px), the dtype of ``cost``
        ``lo[-1]`` (= ``hi[0]``) is the best cost per pixel. Computed one contiguous plane row at a
        time, which is much faster than an axis-0 ``minimum.accumulate``.
    """
    n_k = cost.shape[0]
    lo = np.empty_like(cost)
    hi = np.empty_like(cost)
    lo[0] = cost[0]
    hi[-1] = cost[-1]
    for k in range(1, n_k):
        np.minimum(lo[k - 1], cost[k], out=lo[k])
        np.minimum(hi[n_k - k], cost[n_k - 1 - k], out=hi[n_k - 1 - k])
    return lo, hi
