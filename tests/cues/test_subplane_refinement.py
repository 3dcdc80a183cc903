"""Sub-plane refinement of the multibaseline sweep (:func:`refine_subplane`): V-shaped costs at uneven spacing."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.cues.multibaseline_sweep import DEFAULT_HEIGHTS, MultiBaselineSweepConfig, refine_subplane


def _v_costs(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    """Three uneven nodes per sample around a V minimum q_true (slope s, floor c0) in [q0, q2]."""
    q1 = rng.uniform(0.3, 1.5, n)
    q0 = q1 - rng.uniform(0.01, 0.2, n)
    q2 = q1 + rng.uniform(0.01, 0.2, n)
    # the node nearest the true minimum is q1: q_true within the half gaps around q1
    q_true = np.where(
        rng.random(n) < 0.5, q1 - rng.uniform(0, 0.5, n) * (q1 - q0), q1 + rng.uniform(0, 0.5, n) * (q2 - q1)
    )
    s = rng.uniform(0.2, 3.0, n)
    c0 = rng.uniform(0.0, 0.5, n)

    def cost(q: np.ndarray) -> np.ndarray:
        return c0 + s * np.abs(q - q_true)

    return cost(q0), cost(q1), cost(q2), q0, q1, q2, q_true


def test_equiangular_recovers_a_v_minimum_at_uneven_spacing() -> None:
    rng = np.random.default_rng(12)
    cm, cb, cp, q0, q1, q2, q_true = _v_costs(rng, 5000)
    assert np.all(cb <= np.minimum(cm, cp))
    q_eq, sig = refine_subplane(cm, cb, cp, q0, q1, q2, "equiangular", 0.01)
    np.testing.assert_allclose(q_eq, q_true, atol=1e-9)
    assert np.all(np.isfinite(sig)) and np.all(sig > 0)
    # the parabola is biased toward the node on the same V costs; no refinement is worse still
    q_pa, _ = refine_subplane(cm, cb, cp, q0, q1, q2, "parabola", 0.01)
    q_no, _ = refine_subplane(cm, cb, cp, q0, q1, q2, "none", 0.01)
    err_eq, err_pa, err_no = (np.abs(q - q_true) for q in (q_eq, q_pa, q_no))
    assert err_pa.mean() > 100 * max(err_eq.mean(), 1e-12)
    assert err_no.mean() > err_pa.mean()
    np.testing.assert_array_equal(q_no, q1)


def test_every_method_is_exact_at_the_nodes() -> None:
    rng = np.random.default_rng(7)
    n = 2000
    q1 = rng.uniform(0.3, 1.5, n)
    q0, q2 = q1 - rng.uniform(0.01, 0.2, n), q1 + rng.uniform(0.01, 0.2, n)
    s = rng.uniform(0.2, 3.0, n)
    # a V cost with its minimum at q1: exact for the V fit and for no refinement
    cm, cb, cp = s * (q1 - q0), np.zeros(n), s * (q2 - q1)
    for method in ("equiangular", "none"):
        q, _ = refine_subplane(cm, cb, cp, q0, q1, q2, method, 0.01)
        np.testing.assert_allclose(q, q1, atol=1e-9, err_msg=method)
    # the parabola is exact at a node only for a parabolic cost; at uneven spacing a V cost's node
    # minimum moves toward the wider gap
    q, _ = refine_subplane(s * (q1 - q0) ** 2, cb, s * (q2 - q1) ** 2, q0, q1, q2, "parabola", 0.01)
    np.testing.assert_allclose(q, q1, atol=1e-9)
    q, _ = refine_subplane(cm, cb, cp, q0, q1, q2, "parabola", 0.01)
    wide_right = (q2 - q1) > (q1 - q0) * 1.1
    assert np.all(q[wide_right] > q1[wide_right])


def test_the_estimate_stays_between_the_outer_nodes_and_sigma_follows_the_curvature() -> None:
    rng = np.random.default_rng(3)
    n = 3000
    q1 = rng.uniform(0.3, 1.5, n)
    q0, q2 = q1 - rng.uniform(0.01, 0.2, n), q1 + rng.uniform(0.01, 0.2, n)
    cb = rng.uniform(0.0, 0.3, n)
    cm, cp = cb + rng.uniform(0.0, 0.5, n), cb + rng.uniform(0.0, 0.5, n)
    for method in ("parabola", "equiangular"):
        q, sig = refine_subplane(cm, cb, cp, q0, q1, q2, method, 0.01)
        fin = np.isfinite(q)
        assert fin.mean() > 0.99
        assert np.all((q[fin] >= q0[fin] - 1e-12) & (q[fin] <= q2[fin] + 1e-12)), method
        # the std is the parabola's: a sharper cost curve gives a smaller sigma
        _, sig4 = refine_subplane(cb + 4 * (cm - cb), cb, cb + 4 * (cp - cb), q0, q1, q2, method, 0.01)
        ok = np.isfinite(sig) & np.isfinite(sig4)
        np.testing.assert_allclose(sig4[ok], sig[ok] / 2, rtol=1e-9)
    # a flat cost has no curvature: no sigma (the sweep drops the reading)
    _, sig_flat = refine_subplane(cb, cb, cb, q0, q1, q2, "equiangular", 0.01)
    assert np.all(np.isnan(sig_flat))


def test_subplane_option_is_validated() -> None:
    assert MultiBaselineSweepConfig(heights=DEFAULT_HEIGHTS).subplane == "equiangular"
    assert MultiBaselineSweepConfig(subplane="parabola").subplane == "parabola"
    with pytest.raises(ValidationError, match="subplane"):
        MultiBaselineSweepConfig(subplane="cubic")  # type: ignore[arg-type]
