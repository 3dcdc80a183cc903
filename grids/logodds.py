"""Log-odds arithmetic.

``l = log(p / (1 - p))`` and its inverse ``p = 1 / (1 + exp(-l))``. Bayes' rule for a binary
cell with independent readings is addition: ``l_t = l_{t-1} + llr_t - l_0`` with prior l_0
(monohazard keeps the prior at 0 unless configured, so that ``l_t = l_{t-1} + llr_t``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def logit(p: ArrayLike) -> NDArray[np.float64]:
    """Log-odds of probabilities in (0, 1)."""
    q = np.asarray(p, dtype=np.float64)
    # l = log(p) - log(1 - p), written with log1p for accuracy near 0 and 1
    return np.log(q) - np.log1p(-q)


def sigmoid(l: ArrayLike) -> NDArray[np.float64]:
    """Probability of log-odds (numerically stable for large |l|)."""
    x = np.asarray(l, dtype=np.float64)
    # p = 1 / (1 + exp(-l)), evaluated without overflow on either side
    e = np.exp(-np.abs(x))
    return np.where(x >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def updates_to_flip(l_from: float, llr: float, l_min: float, l_max: float) -> int:
    """Number of identical updates ``llr`` that take a cell clamped at ``l_from`` across 0."""
    if llr == 0:
        raise ValueError("updates_to_flip: llr must be non-zero")
    l = float(np.clip(l_from, l_min, l_max))
    n = 0
    while (l > 0) == (l_from > 0) and n < 10_000:
        l = float(np.clip(l + llr, l_min, l_max))
        n += 1
    return n
