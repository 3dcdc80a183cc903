"""The stratified validation design: disjoint seeds, balance by construction, determinism."""

from __future__ import annotations

from collections import Counter
from itertools import combinations

import numpy as np
import pytest

from monohazard.sim.effects import NOISE_LEVELS, draw_effects
from monohazard.sim.groundtruth import DROPOFF, OVERHANG, make_grid
from monohazard.sim.random_scene import FLOOR_FAMILIES, HAZARDS, LIGHTINGS, LOOKALIKES, random_scene
from monohazard.sim.scenes import Scene, make_scene
from monohazard.sim.strata import FPS, N_STRATA, STRATIFIED_BASE, stratum, stratum_of_seed
from monohazard.sim.suites import SUITES, VALIDATION_SEEDS, cache_key

CYCLED = {
    "lighting": LIGHTINGS,
    "noise": NOISE_LEVELS,
    "fps": FPS,
    "size": ("640x480", "1280x720"),
    "shadows": (False, True),
}


@pytest.fixture(scope="module")
def validation() -> list[Scene]:
    return [make_scene(k, s) for k, s in SUITES["validation"]]


def _level(sc: Scene, key: str) -> object:
    return sc.factors[key]


def test_validation_seeds_are_new_and_disjoint() -> None:
    val = {s for _, s in SUITES["validation"]}
    assert {k for k, _ in SUITES["validation"]} == {"stratified"}
    assert len(val) == N_STRATA >= 36 and val == set(VALIDATION_SEEDS)
    for other in ("train", "smoke", "validation_v1"):
        assert not val & {s for _, s in SUITES[other]}, other
    assert min(val) == STRATIFIED_BASE
    # the legacy split keeps its seeds (and so its render cache keys)
    assert SUITES["validation_v1"] == [("random", s) for s in range(2000, 2032)]


def test_hazard_kind_meets_every_floor_family_once(validation: list[Scene]) -> None:
    cells = Counter((sc.factors["hazard"], sc.factors["floor"]) for sc in validation)
    assert set(cells) == {(h, f) for h in HAZARDS for f in FLOOR_FAMILIES}
    assert set(cells.values()) == {1}
    # any 7 consecutive scenes cover every kind, any 6 every floor (--max-scenes prefixes)
    assert {sc.factors["hazard"] for sc in validation[:7]} == set(HAZARDS)
    assert {sc.factors["floor"] for sc in validation[:6]} == set(FLOOR_FAMILIES)


@pytest.mark.parametrize("key", list(CYCLED))
def test_cycled_factor_is_even_and_meets_every_kind_and_floor(validation: list[Scene], key: str) -> None:
    counts = Counter(_level(sc, key) for sc in validation)
    assert set(counts) == set(CYCLED[key])
    assert max(counts.values()) - min(counts.values()) <= 1, counts
    for group in ("hazard", "floor"):
        seen = Counter((sc.factors[group], _level(sc, key)) for sc in validation)
        for g in {sc.factors[group] for sc in validation}:
            assert {lv for (gg, lv) in seen if gg == g} == set(CYCLED[key]), (group, g)


def test_cycled_factors_are_not_confounded(validation: list[Scene]) -> None:
    for a, b in combinations(CYCLED, 2):
        joint = Counter((_level(sc, a), _level(sc, b)) for sc in validation)
        assert len(joint) == len(CYCLED[a]) * len(CYCLED[b]), (a, b, joint)


def test_hazard_free_rooms_cover_each_lookalike_and_a_cafe(validation: list[Scene]) -> None:
    free = [sc for sc in validation if sc.factors["hazard"] == "none"]
    assert sorted(sc.factors["lookalike"] for sc in free) == sorted(LOOKALIKES)
    cafes = [sc for sc in free if sc.factors["cafe"]]
    assert len(cafes) == 3
    for sc in cafes:
        furniture = sc.factors["furniture"]
        assert set(furniture) <= {"chair", "stool"} and sum(furniture.values()) >= 4, furniture
    for sc in free:  # look-alikes and cafes are not hazards
        codes = make_grid(sc).codes
        assert not (codes == DROPOFF).any() and not (codes == OVERHANG).any()
        assert sc.drop_edges == () and sc.overhangs == ()


def test_hazard_rooms_have_their_hazard(validation: list[Scene]) -> None:
    for sc in validation:
        kind = sc.factors["hazard"]
        if kind in ("stairs", "curb", "ledge", "platform"):
            assert sc.drop_edges and (make_grid(sc).codes == DROPOFF).any(), sc.seed
        elif kind in ("table", "shelf"):
            assert sc.overhangs and (make_grid(sc).codes == OVERHANG).any(), sc.seed


def test_scene_records_its_stratum_and_follows_it(validation: list[Scene]) -> None:
    for sc in validation:
        st = stratum_of_seed(sc.seed)
        assert sc.kind == "stratified" and sc.factors["stratum"] == st
        assert (sc.camera["width"], sc.camera["height"]) == (st["width"], st["height"])
        assert sc.camera["fps"] == st["fps"] and sc.effects["noise_level"] == st["noise"]
        assert sc.factors["lighting"] == st["lighting"] and sc.factors["shadows"] == st["shadows"]
        assert sc.factors["floor"] == st["floor"] and sc.factors["hazard"] == st["hazard"]


def test_stratified_scene_is_deterministic_per_seed() -> None:
    for seed in (STRATIFIED_BASE, STRATIFIED_BASE + 13, STRATIFIED_BASE + 41):
        a, b = make_scene("stratified", seed), make_scene("stratified", seed)
        assert a == b and a.factors == b.factors and a.effects == b.effects
        assert cache_key("stratified", seed, {}) == cache_key("stratified", seed, {})
    assert stratum(0) == stratum(N_STRATA) and stratum(0) != stratum(1)
    # a seed's unstratified factors are the same draws: the stratum only replaces its own keys
    free = random_scene(STRATIFIED_BASE + 5)
    fixed = make_scene("stratified", STRATIFIED_BASE + 5)
    assert free.camera["camera_height"] == fixed.camera["camera_height"]
    assert free.camera["pitch_deg"] == fixed.camera["pitch_deg"]
    assert free.factors["walls"] == fixed.factors["walls"]


def test_noise_level_override_keeps_the_other_effects() -> None:
    for seed in range(6):
        drawn = draw_effects(np.random.default_rng(seed))
        for level in NOISE_LEVELS:
            forced = draw_effects(np.random.default_rng(seed), level)
            assert forced["noise_level"] == level
            same = {k: v for k, v in forced.items() if k not in ("noise_level", "read_sigma", "shot_gain")}
            assert same == {k: drawn[k] for k in same}
            assert (forced["read_sigma"] == 0.0) == (level == "none")
    with pytest.raises(ValueError, match="noise_level: expected one of"):
        draw_effects(np.random.default_rng(0), "loud")


def test_drive_keeps_clear_of_hazards_and_furniture(validation: list[Scene]) -> None:
    from monohazard.geometry.camera import Mounting
    from monohazard.sim.groundtruth import obstacle_footprints
    from monohazard.sim.path import camera_path
    from monohazard.sim.random_scene import render_kwargs

    def dist(x: np.ndarray, y: np.ndarray, r: tuple[float, float, float, float]) -> float:
        dx = np.maximum(np.maximum(r[0] - x, x - r[2]), 0.0)
        dy = np.maximum(np.maximum(r[1] - y, y - r[3]), 0.0)
        return float(np.hypot(dx, dy).min())

    for sc in validation:
        kw = render_kwargs(sc)
        m = Mounting(height=kw["camera_height"], pitch=float(np.radians(kw["pitch_deg"])))
        xy = camera_path(sc, mounting=m, fps=kw["fps"], speed=kw["speed"]).world_T_base[:, :2, 3]
        for e in sc.drop_edges:
            r = (min(e.p0[0], e.p1[0]), min(e.p0[1], e.p1[1]), max(e.p0[0], e.p1[0]), max(e.p0[1], e.p1[1]))
            assert dist(xy[:, 0], xy[:, 1], r) >= 0.5, sc.seed
        for r in obstacle_footprints(sc):
            assert dist(xy[:, 0], xy[:, 1], r) >= 0.35, (sc.seed, r)
