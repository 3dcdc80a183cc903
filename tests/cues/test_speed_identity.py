"""The fast paths of session 5 ("Speed, session 5" in BENCHMARKS.md) return what the plain code returned.

Each test compares a speed-up with the straightforward computation it replaced, on seeded random
inputs that include ties and the small plane counts where the ends matter.
"""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.cues.multibaseline_sweep import best_and_rival


def _reference(cost: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axis-0 argmin, its cost, and the minimum with planes k* - 1..k* + 1 blanked (the code before)."""
    n_k, n_px = cost.shape
    kb = np.argmin(cost, axis=0)
    px = np.arange(n_px)
    c1 = cost[kb, px]
    blanked = cost.copy()
    for kk in (np.maximum(kb - 1, 0), kb, np.minimum(kb + 1, n_k - 1)):
        blanked[kk, px] = np.iinfo(np.uint16).max
    return kb, c1, blanked.min(axis=0)


@pytest.mark.parametrize("n_k", [1, 2, 3, 4, 5, 12])
@pytest.mark.parametrize("levels", [4, 60000])
def test_best_and_rival_equals_argmin_and_blanking(n_k: int, levels: int) -> None:
    rng = np.random.default_rng(100 * n_k + levels)
    # few levels: many ties (the first minimum must win), many levels: the general case
    cost = rng.integers(0, levels, size=(n_k, 5000)).astype(np.uint16)
    before = cost.copy()
    kb, c1, c2 = best_and_rival(cost)
    ref_kb, ref_c1, ref_c2 = _reference(cost)
    assert kb.dtype == np.intp and c1.dtype == np.uint16 and c2.dtype == np.uint16
    np.testing.assert_array_equal(kb, ref_kb)
    np.testing.assert_array_equal(c1, ref_c1)
    np.testing.assert_array_equal(c2, ref_c2)
    np.testing.assert_array_equal(cost, before)  # the volume is not modified
