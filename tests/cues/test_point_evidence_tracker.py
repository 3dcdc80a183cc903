"""Point sensor model back-fill of drop edges, and the tracker's per-row feature quota."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.cues.base import HazardClass
from monohazard.cues.point_evidence import PointEvidenceConfig, PointEvidenceModel
from monohazard.cues.tracking import FeatureTracker, TrackerConfig
from monohazard.frame import Frame
from tests.cues.motion_synth import WINDOW, cells_mask

ORIGIN = np.array([0.0, 0.0, 1.0])


def edge_scene(rng: np.random.Generator, last_floor: float) -> tuple[np.ndarray, np.ndarray]:
    """Floor points up to ``last_floor`` m ahead, then points 0.4 m below the floor whose rays
    cross z = 0 from 3.1 m on (a drop edge between last_floor and 3.1 m), in a +-5 deg fan."""
    n = 60
    az = rng.uniform(-0.09, 0.09, n)
    r_floor = rng.uniform(2.2, last_floor, n)
    floor = np.column_stack([r_floor * np.cos(az), r_floor * np.sin(az), np.zeros(n)])
    az_b = rng.uniform(-0.09, 0.09, n)
    # a point at height -0.4 whose ray crosses z = 0 at r_c lies at r_c * 1.4
    r_c = rng.uniform(3.1, 3.6, n)
    r_b = r_c * 1.4
    below = np.column_stack([r_b * np.cos(az_b), r_b * np.sin(az_b), np.full(n, -0.4)])
    # floor points at exactly last_floor in every bin, so the gap is known
    az_e = np.linspace(-0.09, 0.09, 12)
    edge = np.column_stack([last_floor * np.cos(az_e), last_floor * np.sin(az_e), np.zeros(12)])
    return np.vstack([floor, edge, below]), np.full(2 * n + 12, 0.01)


def drop_llr(edge_fill: float, last_floor: float) -> np.ndarray:
    rng = np.random.default_rng(30)
    P, sd = edge_scene(rng, last_floor)
    model = PointEvidenceModel(PointEvidenceConfig(edge_fill=edge_fill), 0.05, 1.6, WINDOW.resolution)
    obs = model.observe(P, sd, ORIGIN, WINDOW, np.eye(4))
    return np.where(obs.observed[HazardClass.DROPOFF], obs.llr[HazardClass.DROPOFF], 0.0)


def test_back_fill_reaches_the_edge_only_when_bracketed() -> None:
    gap = cells_mask(2.95, 3.05, -0.2, 0.2)  # between the last floor point (2.9 m) and the crossings
    floor = cells_mask(2.2, 2.85, -0.2, 0.2)
    off = drop_llr(0.0, 2.9)
    on = drop_llr(0.5, 2.9)
    assert np.sum(off[gap] > 0) == 0
    assert np.sum(on[gap] > 0) >= 4
    assert np.sum(on[floor] > 0) == 0  # never before the last floor point
    # a wide gap (floor seen only up to 2.4 m) is not filled
    wide = drop_llr(0.5, 2.4)
    assert np.sum(wide[cells_mask(2.5, 3.05, -0.2, 0.2)] > 0) == 0


def test_row_weights_shift_tracks_between_rows() -> None:
    rng = np.random.default_rng(31)
    img = (rng.random((240, 320)) * 255).astype(np.uint8)
    img = np.asarray(np.kron(img, np.ones((2, 2))), np.uint8)
    frame = Frame(index=0, stamp=0.0, image=np.dstack([img] * 3), gray=img)
    rows: dict[str, np.ndarray] = {}
    for name, w in (("equal", (1.0,) * 6), ("low", (0.0, 0.0, 0.0, 1.0, 1.0, 1.0))):
        tr = FeatureTracker(TrackerConfig(max_tracks=300, row_weights=w))
        ts = tr.update(frame)
        rows[name] = ts.uv[:, 1]
    assert np.mean(rows["equal"] < 240) > 0.35
    assert np.all(rows["low"] >= 240 - 2)
    assert len(rows["low"]) > 200


def test_row_weights_are_validated() -> None:
    with pytest.raises(ValidationError, match="row_weights needs grid_rows = 6 values"):
        TrackerConfig(row_weights=(1.0, 1.0))
    with pytest.raises(ValidationError, match="positive sum"):
        TrackerConfig(row_weights=(0.0,) * 6)
