"""Expected-flow cue on synthetic tracks of planes at known heights under known motion."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.cues.base import HazardClass
from monohazard.cues.expected_flow import ExpectedFlowConfig, ExpectedFlowCue
from tests.cues.motion_synth import SETUP, WINDOW, cells_mask, context, rotating_poses, straight_poses, track_history

RECTS = [
    (0, 2.0, (-1.2, -0.6, 0.0, 0.6)),  # box front face, standing on the floor
    (2, 0.75, (2.0, 2.6, 0.4, 1.2)),  # table top
    (0, 2.5, (-5.0, 5.0, -0.4, 0.0)),  # riser of the step down
]


def scene(rng: np.random.Generator) -> tuple[np.ndarray, dict[str, slice]]:
    def plane(x0: float, x1: float, y0: float, y1: float, z: float, n: int) -> np.ndarray:
        return np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), np.full(n, z)])

    floor = np.concatenate([plane(0.8, 2.5, -1.5, 1.5, 0.0, 150), plane(2.0, 2.5, 0.4, 1.3, 0.0, 40)])
    below = plane(3.7, 5.0, -1.0, 0.3, -0.4, 60)  # lower floor, 0.4 m down past the edge x = 2.5
    table = plane(2.0, 2.6, 0.4, 1.2, 0.75, 40)
    box = np.column_stack([np.full(30, 2.0), rng.uniform(-1.2, -0.6, 30), rng.uniform(0.1, 0.6, 30)])
    return np.concatenate([floor, below, table, box]), {}


def run(
    cue: ExpectedFlowCue, poses: list[np.ndarray], P: np.ndarray, rng: np.random.Generator
) -> dict[HazardClass, np.ndarray]:
    acc = {h: np.zeros(WINDOW.shape) for h in HazardClass}
    for k in range(len(poses)):
        ts = track_history(P, poses, k, cue.config.tracker.history, 0.3, rng, RECTS)
        obs = cue.observe(context(k, poses, tracks=ts))
        if obs is not None:
            for h in HazardClass:
                acc[h] += obs.llr[h]
    return acc


def mean_nonzero(A: np.ndarray, m: np.ndarray) -> float:
    v = A[m]
    v = v[v != 0]
    assert len(v) > 5, "region not observed"
    return float(v.mean())


def test_planes_are_labelled() -> None:
    rng = np.random.default_rng(1)
    P, _ = scene(rng)
    cue = ExpectedFlowCue(ExpectedFlowConfig(), SETUP)
    acc = run(cue, straight_poses(25, 0.02), P, rng)
    D, Ov = acc[HazardClass.DROPOFF], acc[HazardClass.OVERHANG]
    # the missing floor past the edge (where rays to the lower floor cross z = 0) is a drop-off
    assert mean_nonzero(D, cells_mask(2.6, 3.6, -1.0, 0.3)) > 2.0
    # the upper floor is not
    assert mean_nonzero(D, cells_mask(0.8, 2.4, -1.5, 1.5)) < -2.0
    # the table top (floor visible under it) is an overhang; the box standing on the floor much less so
    table = mean_nonzero(Ov, cells_mask(2.0, 2.6, 0.4, 1.2))
    assert table > 2.0
    box = Ov[cells_mask(1.9, 2.1, -1.2, -0.6)]
    assert box.mean() < 0.5 * table
    # open floor carries evidence against overhangs
    assert mean_nonzero(Ov, cells_mask(0.8, 1.9, -1.5, 0.3)) < 0


@pytest.mark.parametrize("min_translation", [0.0, 0.02])
def test_pure_rotation_gives_no_evidence(min_translation: float) -> None:
    rng = np.random.default_rng(2)
    P, _ = scene(rng)
    cue = ExpectedFlowCue(ExpectedFlowConfig(min_translation=min_translation), SETUP)
    acc = run(cue, rotating_poses(20, 0.01), P, rng)
    for h in HazardClass:
        assert np.abs(acc[h]).max() < 1e-6


def test_few_features_invent_nothing() -> None:
    rng = np.random.default_rng(3)
    P, _ = scene(rng)
    cue = ExpectedFlowCue(ExpectedFlowConfig(min_features=15), SETUP)
    acc = run(cue, straight_poses(20, 0.02), P[rng.choice(len(P), 8, replace=False)], rng)
    for h in HazardClass:
        assert np.abs(acc[h]).max() == 0.0


def test_small_motion_is_weak() -> None:
    """Sub-millimetre steps (well inside the motion noise) must not produce confident hazards."""
    rng = np.random.default_rng(4)
    P, _ = scene(rng)
    floor_only = P[P[:, 2] == 0.0]
    cue = ExpectedFlowCue(ExpectedFlowConfig(min_translation=0.0), SETUP)
    acc = {h: np.zeros(WINDOW.shape) for h in HazardClass}
    poses = straight_poses(20, 0.0005)
    for k in range(len(poses)):
        ts = track_history(floor_only, poses, k, 10, 0.5, rng)
        obs = cue.observe(context(k, poses, sigma_t=0.005, tracks=ts))
        if obs is not None:
            for h in HazardClass:
                acc[h] += obs.llr[h]
    assert acc[HazardClass.DROPOFF].max() < 1.0
    assert acc[HazardClass.OVERHANG].max() < 1.0
