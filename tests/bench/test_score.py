"""The scorer on hand-made grids whose precision and recall are known."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.bench.score import (
    DROPOFF,
    FREE,
    OBSTACLE,
    OVERHANG,
    DetectionTracker,
    GroundTruth,
    closest_approach,
    sample_run_grid,
    score_maps,
)
from monohazard.geometry.transforms import make_transform, rot_z


def _gt(codes: np.ndarray, edges: list | None = None) -> GroundTruth:
    return GroundTruth(codes.astype(np.uint8), 0.05, (0.0, 0.0), edges or [], (0.05, 1.6))


def test_dropoff_recall_and_precision_known() -> None:
    codes = np.zeros((40, 40), np.uint8)
    codes[:, 20:] = DROPOFF  # drop region x >= 1.0 m; edge along x = 1.0
    gt = _gt(codes, [("e", np.array([1.0, 0.0]), np.array([1.0, 2.0]))])
    band, _ = gt.edge_band()
    assert band[:, 20:26].all() and not band[:, 26:].any()  # 0.3 m = 6 cells
    seen = np.ones_like(band)
    lethal = np.zeros_like(band)
    lethal[:20, 20:26] = True  # half of the band
    lethal[:10, 5] = True  # 10 false cells far from any drop-off
    lethal[:10, 19] = True  # 10 cells one cell before the edge: within tolerance
    s = score_maps(gt, {"dropoff": lethal, "overhang": np.zeros_like(lethal)}, seen)
    assert s.dropoff.recall == pytest.approx(0.5)
    assert s.dropoff.precision == pytest.approx((120 + 10) / 140)
    assert s.overhang.recall is None


def test_unobserved_cells_do_not_count_and_obstacles_are_dont_care() -> None:
    codes = np.zeros((20, 20), np.uint8)
    codes[5:10, 5:10] = OVERHANG
    codes[15:, :] = OBSTACLE
    gt = _gt(codes)
    seen = np.zeros((20, 20), bool)
    seen[5:10, 5:8] = True  # 15 of 25 overhang cells were seen
    lethal = np.zeros((20, 20), bool)
    lethal[5:10, 5:7] = True  # 10 correct
    lethal[16:, :] = True  # obstacle cells: ignored
    s = score_maps(gt, {"dropoff": np.zeros_like(lethal), "overhang": lethal}, seen)
    assert s.overhang.recall == pytest.approx(10 / 15)
    assert s.overhang.precision == pytest.approx(1.0)


def test_false_alarm_rate_in_hazard_free_scene() -> None:
    codes = np.full((10, 10), FREE, np.uint8)
    gt = _gt(codes)
    seen = np.zeros((10, 10), bool)
    seen[:, :5] = True
    lethal = np.zeros((10, 10), bool)
    lethal[0, 0] = True
    lethal[0, 9] = True  # not observed: does not count
    s = score_maps(gt, {"dropoff": lethal, "overhang": np.zeros_like(lethal)}, seen)
    assert s.false_alarm_rate == pytest.approx(1 / 50)
    assert s.known_free_rate is None  # no free masks given


def test_known_free_rate_counts_cells_free_in_both_layers_only() -> None:
    codes = np.full((10, 10), FREE, np.uint8)
    gt = _gt(codes)
    seen = np.zeros((10, 10), bool)
    seen[:, :5] = True  # 50 observed free cells
    none = np.zeros((10, 10), bool)
    drop_free = np.zeros((10, 10), bool)
    drop_free[:, :4] = True  # 40 free in the drop-off layer
    drop_free[:, 9] = True  # not observed: does not count
    over_free = np.zeros((10, 10), bool)
    over_free[:6, :] = True  # 30 of those observed free in the overhang layer too: 24
    s = score_maps(
        gt, {"dropoff": none, "overhang": none}, seen, free_maps={"dropoff": drop_free, "overhang": over_free}
    )
    assert s.known_free_rate == pytest.approx(24 / 50)
    assert s.false_alarm_rate == 0.0


def test_known_free_rate_only_in_hazard_free_scenes() -> None:
    codes = np.full((10, 10), FREE, np.uint8)
    codes[5:, :] = DROPOFF
    gt = _gt(codes, [("e", np.array([0.0, 0.25]), np.array([0.5, 0.25]))])
    all_free = np.ones((10, 10), bool)
    s = score_maps(
        gt,
        {"dropoff": ~all_free, "overhang": ~all_free},
        all_free,
        free_maps={"dropoff": all_free, "overhang": all_free},
    )
    assert s.known_free_rate is None and s.false_alarm_rate is None


def test_run_grid_sampling_respects_odom_pose() -> None:
    gt = _gt(np.zeros((40, 40), np.uint8))
    run = np.zeros((20, 20), bool)
    run[0, 0] = True  # odom cell [0, 0] covers odom x, y in [0, 0.05)
    world_T_odom = make_transform(rot_z(np.pi / 2), [1.0, 0.5, 0.0])  # odom x axis = world y
    out = sample_run_grid(gt, run, 0.05, (0.0, 0.0), world_T_odom, False)
    r, c = np.nonzero(out)
    # odom (0.025, 0.025) -> world (1.0 - 0.025, 0.5 + 0.025)
    assert (r.tolist(), c.tolist()) == ([10], [19])


def test_detection_distance_at_half_of_visible_band() -> None:
    codes = np.zeros((40, 60), np.uint8)
    codes[:, 40:] = DROPOFF
    gt = _gt(codes, [("edge", np.array([2.0, 0.0]), np.array([2.0, 2.0]))])
    det = DetectionTracker(gt)
    vis = np.zeros(codes.shape, bool)
    vis[10:30, :] = True
    lethal = np.zeros(codes.shape, bool)
    lethal[10:19, 40:46] = True  # 9 of 20 rows: not yet
    det.update(make_transform(np.eye(3), [0.0, 1.0, 0.0]), vis, lethal)
    assert det.distance["edge"] is None
    lethal[10:20, 40:46] = True  # half
    det.update(make_transform(np.eye(3), [0.5, 1.0, 0.0]), vis, lethal)
    assert det.distance["edge"] == pytest.approx(1.5)


def _table_gt(top: tuple[float, float]) -> GroundTruth:
    """Floor 0..4 m x -1..1 m; a table whose top spans ``top`` (z lo, hi) over x 1.5..2.5 m."""
    codes = np.zeros((40, 80), np.uint8)
    gt0 = GroundTruth(codes, 0.05, (0.0, -1.0), [], (0.05, 1.6))
    X, Y = gt0.centers()
    foot = (X >= 1.5) & (X < 2.5) & (Y >= -0.5) & (Y < 0.5)
    codes[foot] = OVERHANG
    box = ("table0", np.array([1.5, -0.5, top[0]]), np.array([2.5, 0.5, top[1]]))
    return GroundTruth(codes, 0.05, (0.0, -1.0), [], (0.05, 1.6), [box])


def test_overhang_footprint_observed_only_when_the_overhang_is_in_view() -> None:
    """Train 1056: a table top above a low camera pitched down is never in the image while the
    floor under it is; its footprint must not count as observed (a miss nobody could avoid)."""
    from monohazard.bench.score import ViewAccumulator
    from monohazard.geometry.camera import Mounting, PinholeCamera

    camera = PinholeCamera(300.0, 300.0, 159.5, 119.5, 320, 240)  # vertical half-FOV 21.8 deg
    mounting = Mounting(height=0.75, pitch=np.radians(22.0))  # top image row 0.2 deg above horizon
    poses = [make_transform(np.eye(3), [x, 0.0, 0.0]) for x in np.linspace(-1.5, 0.0, 6)]
    for top, expect_seen in (((1.06, 1.10), False), ((0.70, 0.74), True)):
        gt = _table_gt(top)
        views = ViewAccumulator(gt, camera, mounting)
        for world_T_base in poses:
            views.add(world_T_base)
        foot = gt.codes == OVERHANG
        assert views.seen[foot].all()  # the floor under the table is in view either way
        assert views.seen_overhang[foot].any() == expect_seen
        assert (views.seen_overhang[~foot] == views.seen[~foot]).all()
        none = np.zeros(gt.codes.shape, bool)
        s = score_maps(gt, {"dropoff": none, "overhang": none}, views.seen, seen_overhang=views.seen_overhang)
        assert (s.overhang.positives > 0) == expect_seen
        assert (s.overhang.recall == 0.0) if expect_seen else (s.overhang.recall is None)


def test_overhang_footprint_without_a_listed_box_falls_back_to_floor_view() -> None:
    from monohazard.bench.score import ViewAccumulator
    from monohazard.geometry.camera import Mounting, PinholeCamera

    gt = _table_gt((1.06, 1.10))
    gt = GroundTruth(gt.codes, gt.resolution, gt.origin_xy, [], gt.band, [])  # no hazards.json entry
    views = ViewAccumulator(gt, PinholeCamera(300.0, 300.0, 159.5, 119.5, 320, 240), Mounting(0.75, np.radians(22.0)))
    views.add(np.eye(4))
    assert (views.seen_overhang == views.seen).all()


def test_closest_approach_is_the_nearest_pose_to_any_edge() -> None:
    codes = np.zeros((40, 40), np.uint8)
    edges = [("a", np.array([1.0, 0.0]), np.array([1.0, 2.0])), ("b", np.array([0.0, 1.9]), np.array([2.0, 1.9]))]
    drive = np.stack([make_transform(np.eye(3), [x, 0.5, 0.0]) for x in np.linspace(-3.0, -0.4, 14)])
    # the drive ends at x = -0.4: 1.4 m before edge a (b is 1.4 m to the side as well: sqrt(0.4^2 + 1.4^2) > 1.4)
    assert closest_approach(_gt(codes, edges), drive) == pytest.approx(1.4)
    assert closest_approach(_gt(codes, edges), drive[:1]) == pytest.approx(np.hypot(3.0, 1.4))  # b is nearer there
    assert closest_approach(_gt(codes), drive) is None  # no drop edge
    assert closest_approach(_gt(codes, edges), drive[:0]) is None  # no pose
