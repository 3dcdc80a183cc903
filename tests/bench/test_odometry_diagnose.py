"""odometry_diagnose's absolute pitch of a base pose (the 'valid pitch bias' column, session 7)."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.bench.odometry_diagnose import _base_pitch
from monohazard.geometry.transforms import make_transform, rot_y, rot_z


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_base_pitch_recovers_the_nod_whatever_the_heading(seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(20):
        p = float(rng.uniform(-0.05, 0.05))
        yaw = float(rng.uniform(-np.pi, np.pi))
        # world_T_base = [R_z(yaw) R_y(p) | t]: the base nodding by p about its own y axis
        T = make_transform(rot_z(yaw) @ rot_y(p), rng.normal(size=3))
        assert _base_pitch(T) == pytest.approx(p, abs=1e-12)


def test_base_pitch_sign_matches_the_vo() -> None:
    # positive pitch tilts the base's x axis down (rot_y(p) e_x has z = -sin p), as pitched_base_T_cam's
    T = make_transform(rot_y(0.01), np.zeros(3))
    assert (T[:3, :3] @ np.array([1.0, 0.0, 0.0]))[2] < 0.0
    assert _base_pitch(T) > 0.0
