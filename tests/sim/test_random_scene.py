"""Randomized scenes: every factor drawn from the seed, ranges, look-alikes, camera effects."""

from __future__ import annotations

import importlib.util
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from monohazard.geometry.camera import Mounting, PinholeCamera, load_camera_info
from monohazard.io.writer import write_camera_info
from monohazard.sim.effects import CameraEffects, distort_points, distortion_maps, draw_effects, margin_px
from monohazard.sim.groundtruth import DROPOFF, OVERHANG, hazards_dict, make_grid, obstacle_footprints
from monohazard.sim.path import camera_path
from monohazard.sim.random_scene import (
    FLOOR_FAMILIES,
    HAZARDS,
    LIGHTINGS,
    LOOKALIKES,
    draw_camera,
    factor_rng,
    random_scene,
    render_kwargs,
)
from monohazard.sim.scenes import make_scene
from monohazard.sim.suites import SUITES, TRAIN_SEEDS, VALIDATION_SEEDS

SEEDS = range(240)


@pytest.fixture(scope="module")
def scenes() -> dict[int, object]:
    return {s: make_scene("random", s) for s in SEEDS}


def test_every_factor_is_a_function_of_the_seed(scenes: dict[int, object]) -> None:
    for s in (0, 7, 123):
        a, b = random_scene(s), random_scene(s)
        assert a == b and a.factors == b.factors and a.camera == b.camera and a.effects == b.effects
    keys = random_scene(0).factors.keys()
    for key in ("hazard", "floor", "walls", "lighting", "shadows", "fps", "speed", "camera_height", "noise"):
        assert key in keys
        assert len({str(sc.factors[key]) for sc in scenes.values()}) >= 2, key  # type: ignore[attr-defined]


def test_factor_groups_are_independent() -> None:
    # Each group has its own generator: the camera of a seed does not depend on other groups.
    assert draw_camera(5) == random_scene(5).camera
    g1, g2 = factor_rng(5, "floor").random(4), factor_rng(5, "camera").random(4)
    assert not np.allclose(g1, g2)
    assert np.allclose(factor_rng(5, "floor").random(4), g1)


def test_ranges_and_coverage(scenes: dict[int, object]) -> None:
    seen: Counter[str] = Counter()
    for sc in scenes.values():
        f, c = sc.factors, sc.camera  # type: ignore[attr-defined]
        seen.update(
            [f"floor:{f['floor']}", f"light:{f['lighting']}", f"hazard:{f['hazard']}", f"look:{f['lookalike']}"]
        )
        assert 10 <= c["fps"] <= 30 and 0.2 <= c["speed"] <= 1.2
        assert 0.6 <= c["camera_height"] <= 1.5 and 0 <= c["pitch_deg"] <= 30 and 55 <= c["hfov_deg"] <= 90
        assert (c["width"], c["height"]) in ((640, 480), (1280, 720))
        if f["floor"] == "tiles":
            assert 0.10 <= f["floor_detail"]["tile_m"] <= 0.60
        if f["hazard"] == "stairs":
            assert 1 <= f["steps"] <= 12 and 0.10 <= f["riser"] <= 0.20
        if f["hazard"] == "curb":
            assert 0.05 < f["drop"] <= 0.20
        lk = f["lookalike_detail"]
        if "ramp_deg" in lk:
            assert lk["ramp_deg"] < 8.0
        if "threshold_h" in lk:
            assert lk["threshold_h"] < 0.02
        assert sc.path.travel <= 3.5  # type: ignore[attr-defined]
        if sc.effects["distortion"]:  # type: ignore[attr-defined]
            # invertible over the image: the ideal render needs a bounded margin
            pin = PinholeCamera.from_fov(c["width"], c["height"], c["hfov_deg"])
            assert margin_px(pin, sc.effects["distortion"]) <= 0.3 * c["width"]  # type: ignore[attr-defined]
    for fam in FLOOR_FAMILIES:
        assert seen[f"floor:{fam}"] > 0, fam
    for light in LIGHTINGS:
        assert seen[f"light:{light}"] > 0, light
    for hz in HAZARDS:
        assert seen[f"hazard:{hz}"] > 0, hz
    for lk_ in LOOKALIKES:
        assert seen[f"look:{lk_}"] > 0, lk_


@pytest.mark.parametrize("lookalike", LOOKALIKES)
def test_lookalikes_have_no_true_hazards(scenes: dict[int, object], lookalike: str) -> None:
    picked = [sc for sc in scenes.values() if sc.factors["lookalike"] == lookalike][:3]  # type: ignore[attr-defined]
    assert picked
    for sc in picked:
        codes = make_grid(sc).codes  # type: ignore[arg-type]
        assert not (codes == DROPOFF).any() and not (codes == OVERHANG).any()
        hz = hazards_dict(sc)  # type: ignore[arg-type]
        assert hz["drop_edges"] == [] and hz["overhangs"] == []


def test_hazard_scenes_have_their_hazard(scenes: dict[int, object]) -> None:
    for sc in scenes.values():
        kind = sc.factors["hazard"]  # type: ignore[attr-defined]
        codes = make_grid(sc).codes  # type: ignore[arg-type]
        if kind in ("stairs", "curb", "ledge", "platform"):
            assert sc.drop_edges and (codes == DROPOFF).any()  # type: ignore[attr-defined]
        if kind in ("table", "shelf"):
            assert sc.overhangs and (codes == OVERHANG).any()  # type: ignore[attr-defined]


def _rect_distance(x: np.ndarray, y: np.ndarray, r: tuple[float, float, float, float]) -> np.ndarray:
    dx = np.maximum(np.maximum(r[0] - x, x - r[2]), 0.0)
    dy = np.maximum(np.maximum(r[1] - y, y - r[3]), 0.0)
    return np.asarray(np.hypot(dx, dy))


@pytest.mark.parametrize("seed", range(0, 240, 7))
def test_drive_keeps_clear(scenes: dict[int, object], seed: int) -> None:
    sc = scenes[seed]
    kw = render_kwargs(sc)  # type: ignore[arg-type]
    m = Mounting(height=kw["camera_height"], pitch=float(np.radians(kw["pitch_deg"])))
    path = camera_path(sc, mounting=m, fps=kw["fps"], speed=kw["speed"])  # type: ignore[arg-type]
    xy = path.world_T_base[:, :2, 3]
    assert len(path) <= 140
    for e in sc.drop_edges:  # type: ignore[attr-defined]
        r = (min(e.p0[0], e.p1[0]), min(e.p0[1], e.p1[1]), max(e.p0[0], e.p1[0]), max(e.p0[1], e.p1[1]))
        assert _rect_distance(xy[:, 0], xy[:, 1], r).min() >= 0.5
    for r in obstacle_footprints(sc):  # type: ignore[arg-type]
        assert _rect_distance(xy[:, 0], xy[:, 1], r).min() >= 0.35, r


def test_stops_and_turns_move_the_camera() -> None:
    seed = next(s for s in SEEDS if random_scene(s).camera["turn_deg"] != 0.0)
    sc = random_scene(seed)
    kw = render_kwargs(sc)
    path = camera_path(sc, mounting=Mounting(height=1.0), fps=kw["fps"], speed=kw["speed"])
    step = np.linalg.norm(np.diff(path.world_T_base[:, :2, 3], axis=0), axis=1)
    assert step.min() < 1e-3 * kw["speed"]  # it stands still at the stop
    yaw = np.arctan2(path.world_T_base[:, 1, 0], path.world_T_base[:, 0, 0])
    assert np.ptp(yaw) > np.radians(8.0)


def test_splits_are_disjoint() -> None:
    train = {s for k, s in SUITES["train"]}
    val = {s for k, s in SUITES["validation"]}
    smoke = {s for k, s in SUITES["smoke"]}
    assert len(train) >= 60 and len(val) >= 30 and 1 <= len(smoke) <= 4
    assert not (train & val) and not (train & smoke) and not (val & smoke)
    assert set(TRAIN_SEEDS) == train and set(VALIDATION_SEEDS) == val
    assert "standard" in SUITES


# --------------------------------------------------------------------------- lens distortion


def _distorted_camera(seed: int) -> PinholeCamera:
    rng = np.random.default_rng(seed)
    eff = draw_effects(rng)
    while not eff["distortion"]:
        eff = draw_effects(rng)
    base = PinholeCamera.from_fov(640, 480, 80.0)
    return PinholeCamera(base.fx, base.fy, base.cx, base.cy, 640, 480, tuple(eff["distortion"]))


@pytest.mark.parametrize("seed", range(5))
def test_distortion_round_trips_through_camera_info(tmp_path: Path, seed: int) -> None:
    cam = _distorted_camera(seed)
    path = tmp_path / "camera_info.yaml"
    write_camera_info(path, cam)
    doc = yaml.safe_load(path.read_text())
    assert doc["distortion_model"] == "plumb_bob" and len(doc["D"]) == 5
    K = np.asarray(doc["camera_matrix"]["data"], float).reshape(3, 3)
    D = np.asarray(doc["D"], float)
    assert np.allclose(D, cam.dist) and np.allclose(load_camera_info(path).dist, cam.dist)
    rng = np.random.default_rng(seed)
    uv = np.column_stack([rng.uniform(0, 639, 300), rng.uniform(0, 479, 300)])
    # ideal -> distorted (the model) -> undistorted with what camera_info.yaml says
    d = distort_points(cam, cam.dist, uv)
    back = cv2.undistortPoints(
        d.reshape(-1, 1, 2), K, D, P=K, criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-8)
    ).reshape(-1, 2)
    assert np.abs(back - uv).max() < 0.01
    assert np.abs(d - uv).max() > 1.0  # the distortion is not negligible


def test_distorted_image_matches_the_model() -> None:
    """A dot rendered at an ideal pixel appears where the plumb_bob model puts it."""
    cam = _distorted_camera(1)
    m = margin_px(cam, cam.dist)
    big = np.zeros((480 + 2 * m, 640 + 2 * m, 3), np.uint8)
    ideal = np.array([[90.0, 70.0], [560.0, 420.0], [320.0, 240.0]])
    for u, v in ideal:
        cv2.circle(big, (round(u + m), round(v + m)), 3, (255, 255, 255), -1)
    eff = CameraEffects({"distortion": list(cam.dist), "seed": 0}, cam, 15.0, m)
    img = eff.apply(big, None)[..., 0].astype(float)
    expect = distort_points(cam, cam.dist, ideal)
    for e in expect:
        u0, v0 = round(e[0]), round(e[1])
        win = img[v0 - 8 : v0 + 9, u0 - 8 : u0 + 9]
        vv, uu = np.mgrid[v0 - 8 : v0 + 9, u0 - 8 : u0 + 9]
        assert win.sum() > 0
        c = np.array([(uu * win).sum(), (vv * win).sum()]) / win.sum()
        assert np.abs(c - e).max() < 0.7
    mx, my = distortion_maps(cam, cam.dist, m)
    assert mx.min() >= 0 and my.min() >= 0 and mx.max() <= 640 + 2 * m - 1 and my.max() <= 480 + 2 * m - 1


def test_effects_are_seeded_and_change_the_image() -> None:
    cam = PinholeCamera.from_fov(160, 120, 70.0)
    img = np.full((120, 160, 3), 120, np.uint8)
    img[:, ::8] = 30
    p = {
        "read_sigma": 2.0,
        "shot_gain": 5.0,
        "defocus_sigma": 0.8,
        "vignetting": 0.3,
        "ae_drift": 0.02,
        "ae_jumps_per_s": 0.0,
        "jpeg_quality": 70,
        "distortion": None,
        "seed": 4,
    }
    a = CameraEffects(dict(p), cam, 15.0).apply(img, None)
    b = CameraEffects(dict(p), cam, 15.0).apply(img, None)
    assert np.array_equal(a, b)
    assert np.abs(a.astype(int) - img).mean() > 1.0
    assert a[55:65, 81:87].astype(int).mean() > a[1:5, 1:7].astype(int).mean()  # vignetting darkens corners


needs_mujoco = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="mujoco not installed")


@needs_mujoco
@pytest.mark.slow
def test_rendered_random_scene_passes_the_depth_check(tmp_path: Path, texture_dir: Path) -> None:
    from monohazard.sim.render import render_sequence

    seed = next(
        s for s in SEEDS if random_scene(s).effects["distortion"] and random_scene(s).factors["hazard"] == "stairs"
    )
    sc = random_scene(seed)
    kw = {**render_kwargs(sc), "width": 160, "height": 120}
    out = render_sequence(sc, tmp_path / "r", n_frames=4, texture_dir=texture_dir, **kw)
    info = yaml.safe_load((out / "camera_info.yaml").read_text())
    assert np.allclose(info["D"], sc.effects["distortion"])
    assert (out / "ground_truth" / "effects.json").exists()
    assert "factors" in (out / "ground_truth" / "scene.json").read_text()
