from __future__ import annotations

import numpy as np
import pytest

from monohazard.errors import ConfigError
from monohazard.geometry.camera import Mounting
from monohazard.sim.groundtruth import obstacle_footprints
from monohazard.sim.path import camera_path
from monohazard.sim.scenes import HAZARD_FREE_KINDS, KINDS, SUPPORT_ROLES, make_scene


def test_unknown_kind_lists_known_ones() -> None:
    with pytest.raises(
        ConfigError, match=r"unknown scene kind 'stair'.*known kinds: stairs, ledge"
    ):
        make_scene("stair", 0)


def test_negative_seed() -> None:
    with pytest.raises(ConfigError, match="seed"):
        make_scene("open", -1)


def test_demo_exists_and_has_all_hazards() -> None:
    s = make_scene("demo", 0)
    assert s.drop_edges and {o.kind for o in s.overhangs} == {"table", "shelf"}
    assert any(b.role == "tread" for b in s.boxes)


@pytest.mark.parametrize("kind", KINDS)
def test_deterministic_and_seed_dependent(kind: str) -> None:
    assert make_scene(kind, 3) == make_scene(kind, 3)
    assert make_scene(kind, 3).boxes != make_scene(kind, 4).boxes


@pytest.mark.parametrize("seed", range(12))
def test_stairs_dimensions(seed: int) -> None:
    s = make_scene("stairs", seed)
    levels = sorted({round(b.hi[2], 9) for b in s.boxes if b.role in SUPPORT_ROLES})
    risers = np.diff(levels)
    assert 3 <= len(risers) <= 6
    assert np.all((risers >= 0.15) & (risers <= 0.19))
    treads = [b for b in s.boxes if b.role == "tread"]
    assert all(0.26 <= b.hi[0] - b.lo[0] <= 0.30 for b in treads)
    assert all(b.hi[1] - b.lo[1] >= 1.8 for b in treads)  # wide


@pytest.mark.parametrize("seed", range(8))
def test_heights_of_hazards(seed: int) -> None:
    ledge = make_scene("ledge", seed)
    assert 0.15 <= ledge.drop_edges[0].depth <= 0.5
    table = make_scene("table", seed)
    assert 0.7 <= table.overhangs[0].hi[2] <= 0.8
    shelf = make_scene("shelf", seed)
    assert 1.1 <= shelf.overhangs[0].hi[2] <= 1.4
    for s in (ledge, table, shelf):
        assert 2.5 <= s.ceiling_z <= 3.0


def _rect_distance(
    x: np.ndarray, y: np.ndarray, r: tuple[float, float, float, float]
) -> np.ndarray:
    dx = np.maximum(np.maximum(r[0] - x, x - r[2]), 0.0)
    dy = np.maximum(np.maximum(r[1] - y, y - r[3]), 0.0)
    return np.asarray(np.hypot(dx, dy))


@pytest.mark.parametrize("kind", [k for k in KINDS if k not in ("random", "stratified")])
@pytest.mark.parametrize("seed", range(6))
def test_path_starts_far_and_never_reaches_a_hazard(kind: str, seed: int) -> None:
    s = make_scene(kind, seed)
    path = camera_path(s, mounting=Mounting(height=1.0), fps=15.0, speed=0.7)
    xy = path.world_T_base[:, :2, 3]
    cam_xy = path.world_T_cam[:, :2, 3]
    hazards = [
        (min(e.p0[0], e.p1[0]), min(e.p0[1], e.p1[1]), max(e.p0[0], e.p1[0]), max(e.p0[1], e.p1[1]))
        for e in s.drop_edges
    ]
    hazards += [(o.lo[0], o.lo[1], o.hi[0], o.hi[1]) for o in s.overhangs]
    if kind in HAZARD_FREE_KINDS:
        assert not hazards
    else:
        first = min(_rect_distance(xy[:1, 0], xy[:1, 1], r)[0] for r in hazards)
        assert first >= 5.0
    for r in hazards:
        assert _rect_distance(xy[:, 0], xy[:, 1], r).min() >= 0.6
        assert _rect_distance(cam_xy[:, 0], cam_xy[:, 1], r).min() >= 0.6
    # The drive keeps clear of everything standing on the floor (robot half-width ~0.35 m).
    for r in obstacle_footprints(s):
        assert _rect_distance(xy[:, 0], xy[:, 1], r).min() >= 0.35, r
