"""The pose-component swap diagnostic (tests/cues/diag_vo_gt_swap.py): its pose algebra and swap names."""

from __future__ import annotations

import numpy as np
import pytest

from tests.cues.diag_vo_gt_swap import COMPONENTS, compose, decompose, parse_swap, planar


@pytest.mark.parametrize("seed", [0, 1])
def test_compose_inverts_decompose_and_one_component_swaps_alone(seed: int) -> None:
    rng = np.random.default_rng(seed)
    a = {k: float(v) for k, v in zip(COMPONENTS, rng.normal(0, [1, 1, 0.02, 1.0, 0.02, 0.01]), strict=True)}
    b = {k: float(v) for k, v in zip(COMPONENTS, rng.normal(0, [1, 1, 0.02, 1.0, 0.02, 0.01]), strict=True)}
    Ta = compose(a)
    back = decompose(Ta)
    for k in COMPONENTS:
        assert back[k] == pytest.approx(a[k], abs=1e-12)
    # odom_T_base with b's pitch only: the other five components are a's, the pitch is b's
    mixed = decompose(compose({k: (b[k] if k == "pitch" else a[k]) for k in COMPONENTS}))
    assert mixed["pitch"] == pytest.approx(b["pitch"], abs=1e-12)
    assert all(mixed[k] == pytest.approx(a[k], abs=1e-12) for k in COMPONENTS if k != "pitch")
    # the planar part keeps x, y, yaw and drops z, pitch, roll
    p = decompose(planar(Ta))
    assert (p["x"], p["y"], p["yaw"]) == pytest.approx((a["x"], a["y"], a["yaw"]), abs=1e-12)
    assert (p["z"], p["pitch"], p["roll"]) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)


def test_swap_names() -> None:
    assert parse_swap("none") == frozenset()
    assert parse_swap("none@vouch") == frozenset()
    assert parse_swap("all@trust") == set(COMPONENTS)
    assert parse_swap("none@trust3") == frozenset()
    assert parse_swap("pitch+z") == {"pitch", "z"}
    assert parse_swap("all") == set(COMPONENTS)
    assert parse_swap("all-x-y@vouch") == {"z", "yaw", "pitch", "roll"}
    with pytest.raises(SystemExit, match="unknown components"):
        parse_swap("pitch+scale")
    with pytest.raises(SystemExit, match="unknown component 'scale'"):
        parse_swap("all-scale")
