"""The node's ROS-free core and message-field conversions (no ROS installation needed)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from monohazard.cli import main
from monohazard.config import default_config_path, load_config, parse_config
from monohazard.cues.base import HazardClass
from monohazard.errors import ConfigError, InputError
from monohazard.frame import Frame
from monohazard.fusion.runner import write_maps
from monohazard.geometry.camera import PinholeCamera, Undistorter
from monohazard.geometry.transforms import invert, se2, se3_from_se2, to_tum
from monohazard.grids.rolling import HazardGrid
from monohazard.io.maps import read_pgm
from monohazard.io.readers.prepare import undistort_frame
from monohazard.io.sequence import Sequence
from monohazard.ros.core import (
    HazardNodeCore,
    NodeSettings,
    PoseBuffer,
    load_node_config,
    merge_overrides,
    split_parameters,
)
from monohazard.ros.fields import (
    camera_from_info,
    decode_image,
    occupancy_layers,
    stamp_seconds,
    transform_from_pose,
)
from tests.ros.conftest import tiny_drive_cues

CAM = PinholeCamera.from_fov(64, 48, 60.0)  # the smallest size check_camera accepts


def _no_cue_config() -> object:
    return parse_config({"version": 1, "cues": []}, "<test>")


def _img(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    bgr = np.random.default_rng(seed).integers(0, 255, (CAM.height, CAM.width, 3), dtype=np.uint8)
    return bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


# ---------------------------------------------------------------- fields
@pytest.mark.parametrize("encoding", ["mono8", "bgr8", "rgb8", "bgra8", "rgba8"])
def test_decode_image_matches_folder_reader(encoding: str) -> None:
    bgr, gray = _img(1)
    src = {
        "mono8": gray,
        "bgr8": bgr,
        "rgb8": bgr[:, :, ::-1],
        "bgra8": cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA),
        "rgba8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA),
    }[encoding]
    h, w = src.shape[:2]
    row = src.reshape(h, -1)
    padded = np.zeros((h, row.shape[1] + 3), np.uint8)  # a step with padding bytes
    padded[:, : row.shape[1]] = row
    got_bgr, got_gray = decode_image(encoding, h, w, padded.shape[1], padded.tobytes())
    if encoding == "mono8":
        assert np.array_equal(got_gray, gray) and np.array_equal(got_bgr[:, :, 1], gray)
    else:
        assert np.array_equal(got_bgr, bgr) and np.array_equal(got_gray, gray)


def test_decode_image_errors_name_the_topic() -> None:
    with pytest.raises(InputError, match=r"/cam/image: image encoding '16UC1' not supported"):
        decode_image("16UC1", 2, 2, 4, bytes(8), "/cam/image")
    with pytest.raises(InputError, match=r"/cam/image: image data has 5 bytes, expected height\*step = 12"):
        decode_image("bgr8", 2, 2, 6, bytes(5), "/cam/image")
    with pytest.raises(InputError, match=r"step 4 is not a valid bgr8 image"):
        decode_image("bgr8", 2, 2, 4, bytes(8), "/cam/image")


def test_pose_round_trip_and_errors() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        T = se3_from_se2(se2(*rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi)))
        T[2, 3] = rng.uniform(-0.1, 0.1)
        tx, ty, tz, qx, qy, qz, qw = to_tum(T)
        assert np.allclose(transform_from_pose((tx, ty, tz), (qx, qy, qz, qw)), T, atol=1e-12)
    with pytest.raises(InputError, match=r"/odom: quaternion: expected a non-zero"):
        transform_from_pose((0, 0, 0), (0, 0, 0, 0), "/odom")
    with pytest.raises(InputError, match=r"/odom: pose: expected 3 finite position"):
        transform_from_pose((np.nan, 0, 0), (0, 0, 0, 1), "/odom")


def test_camera_from_info() -> None:
    K = [100.0, 0, 15.5, 0, 101.0, 11.5, 0, 0, 1]
    cam = camera_from_info(32, 24, K, [0.1, 0, 0, 0, 0], "plumb_bob")
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height) == (100.0, 101.0, 15.5, 11.5, 32, 24)
    assert cam.dist == (0.1, 0, 0, 0, 0) and cam.distortion_model == "plumb_bob"
    assert camera_from_info(32, 24, K, [0.0] * 4, "equidistant").dist == ()  # all-zero coefficients: no distortion
    fisheye = camera_from_info(32, 24, K, [0.1, 0, 0, 0], "equidistant", "ci")
    assert fisheye.distortion_model == "equidistant" and fisheye.dist == (0.1, 0, 0, 0)
    rational = camera_from_info(32, 24, K, [0.1] + [0.0] * 7, "rational_polynomial")
    assert rational.distortion_model == "rational_polynomial" and len(rational.dist) == 8
    with pytest.raises(InputError, match=r"ci: distortion_model: 'kannala' is not supported"):
        camera_from_info(32, 24, K, [0.1, 0, 0, 0], "kannala", "ci")
    with pytest.raises(InputError, match=r"ci: camera: equidistant distortion needs 4 coefficients, got 5"):
        camera_from_info(32, 24, K, [0.1, 0, 0, 0, 0], "equidistant", "ci")
    with pytest.raises(InputError, match=r"ci: distortion_model: empty but distortion coefficients are given"):
        camera_from_info(32, 24, K, [0.1, 0, 0, 0, 0], "", "ci")
    with pytest.raises(InputError, match=r"ci: camera: expected positive focal lengths.*is the camera calibrated"):
        camera_from_info(32, 24, [0.0] * 9, [], "", "ci")
    with pytest.raises(InputError, match=r"ci: K: expected 9 numbers, got 4"):
        camera_from_info(32, 24, [1.0] * 4, [], "", "ci")


def test_stamps_come_back_as_the_decimal_seconds() -> None:
    for k in range(2000):
        t = float(f"{1_700_000_000 + k / 15:.6f}") if k % 2 else float(f"{k / 15:.6f}")
        assert stamp_seconds(round(t * 1e9)) == t


def test_occupancy_layers_equal_written_maps(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    grid = HazardGrid(0.05, 2.0)
    for h in grid.logodds:
        grid.logodds[h] = rng.uniform(-2, 3.5, grid.window.shape).astype(np.float32)
        grid.observed[h] = rng.random(grid.window.shape) < 0.7
    grid.move_to(0.33, -0.71)
    write_maps(grid, tmp_path, 0.8)
    layers = occupancy_layers(grid, 0.8)
    assert set(layers) == {"dropoff", "overhang", "costmap"}
    for name, values in layers.items():
        pix = np.flipud(read_pgm(tmp_path / "maps" / f"{name}.pgm")).astype(np.int16)
        assert np.array_equal(values, np.where(pix == 255, -1, pix)), name
        assert np.any(values == -1) and values.max() >= 90  # unknown and near-lethal cells are both present


# ---------------------------------------------------------------- parameters
def test_split_parameters() -> None:
    settings, overrides = split_parameters({"pose_source": "tf", "grid": {"resolution": 0.1}, "cues": []})
    assert settings.pose_source == "tf" and overrides == {"grid": {"resolution": 0.1}, "cues": []}
    with pytest.raises(ConfigError, match=r"/monohazard: unknown parameter\(s\) \['grid_resolution'\]"):
        split_parameters({"grid_resolution": 0.1}, "/monohazard")
    with pytest.raises(ConfigError, match=r"/monohazard: pose_source: Input should be 'odom', 'tf' or 'none'"):
        split_parameters({"pose_source": "gps"}, "/monohazard")


def test_merge_overrides_merges_mappings_and_replaces_lists() -> None:
    doc = {"grid": {"resolution": 0.05, "size": 12.0}, "cues": [{"name": "a"}, {"name": "b"}]}
    out = merge_overrides(doc, {"grid": {"resolution": 0.1}, "cues": [{"name": "c"}]})
    assert out == {"grid": {"resolution": 0.1, "size": 12.0}, "cues": [{"name": "c"}]}
    assert doc["grid"]["resolution"] == 0.05  # input untouched


def test_load_node_config_names_file_and_field(tmp_path: Path) -> None:
    loaded = load_node_config(None, {"grid": {"resolution": 0.1}, "mounting": {"auto": False, "height": 0.8}})
    assert loaded.config.grid.resolution == 0.1 and loaded.config.grid.size == 12.0
    assert loaded.source == default_config_path()
    with pytest.raises(ConfigError, match=r"default\.yaml \(\+ ROS parameters\): grid\.resolution: Input should be"):
        load_node_config(None, {"grid": {"resolution": 5.0}})
    with pytest.raises(ConfigError, match=r"nope\.yaml: cannot read config"):
        load_node_config(tmp_path / "nope.yaml", {})


def test_configs_the_node_cannot_run() -> None:
    doc = yaml.safe_load(default_config_path().read_text())
    with pytest.raises(ConfigError, match=r"cues\[0\] \(gt\): cue depth_oracle needs depth images"):
        HazardNodeCore.from_parameters({"cues": [{"cue": "depth_oracle", "id": "gt"}]})
    external_only = parse_config({"version": 1, "odometry": {"sources": [{"kind": "external"}]}})
    with pytest.raises(ConfigError, match=r"odometry.sources: only external poses, but pose_source is 'none'"):
        HazardNodeCore(external_only, NodeSettings(pose_source="none"))
    # the default chain falls back to the visual odometry, so the node runs without poses too
    assert doc["odometry"]["sources"] == [{"kind": "external"}, {"kind": "vo"}]
    HazardNodeCore(load_config(default_config_path()), NodeSettings(pose_source="none"))


def test_inline_camera_from_config_needs_no_camera_info() -> None:
    cam = {"camera_info": None, "fx": 40.0, "fy": 40.0, "cx": 31.5, "cy": 23.5, "width": 64, "height": 48}
    core = HazardNodeCore.from_parameters({"camera": cam, "cues": []})
    assert core.camera is not None and core.camera.fx == 40.0
    # the config's camera is checked as the offline runner checks it, naming the config
    with pytest.raises(ConfigError, match=r"default\.yaml \(camera section\): camera_info\.cx: 70\.0 is outside"):
        HazardNodeCore.from_parameters({"camera": {**cam, "cx": 70.0}, "cues": []})


# ---------------------------------------------------------------- poses
def test_pose_buffer_lookup() -> None:
    buf = PoseBuffer(max_gap=0.5)
    assert buf.lookup(0) == ("wait", None)
    buf.add(1_000_000_000, se3_from_se2(se2(1.0, 0.0, 0.0)))
    buf.add(1_200_000_000, se3_from_se2(se2(2.0, 0.0, np.pi / 2)))
    state, P = buf.lookup(1_100_000_000)
    assert state == "ok" and P is not None
    assert P[:3, 3] == pytest.approx([1.5, 0.0, 0.0]) and np.arctan2(P[1, 0], P[0, 0]) == pytest.approx(np.pi / 4)
    state, P = buf.lookup(1_200_000_000)
    assert state == "ok" and P is not None and P[0, 3] == 2.0
    assert buf.lookup(1_200_000_001) == ("wait", None)
    assert buf.lookup(999_999_999) == ("none", None)
    buf.add(2_000_000_000, np.eye(4))  # 0.8 s gap: too large to interpolate
    assert buf.lookup(1_500_000_000) == ("none", None)
    buf.add(1_200_000_000, np.eye(4))  # same stamp replaces
    assert len(buf) == 3 and buf.lookup(1_200_000_000)[1] == pytest.approx(np.eye(4))
    buf.prune(10_000_000_000)
    assert len(buf) == 1 and buf.newest_ns == 2_000_000_000


# ---------------------------------------------------------------- the core on frames
def _core(**settings: object) -> HazardNodeCore:
    return HazardNodeCore(_no_cue_config(), NodeSettings(**settings), CAM)  # type: ignore[arg-type]


def test_images_wait_for_their_pose() -> None:
    core = _core()
    bgr, gray = _img()
    assert core.add_image(100, bgr, gray) == []  # no pose yet: waits
    assert core.add_pose(50, np.eye(4)) == []  # older pose: still waiting for one at/after 100
    out = core.add_pose(150, se3_from_se2(se2(0.1, 0.0, 0.0)))
    assert len(out) == 1 and out[0].had_pose and out[0].stamp_ns == 100
    grids = out[0].grids
    assert [g.layer for g in grids] == ["dropoff", "overhang", "costmap"]
    g = grids[0]
    assert (g.frame_id, g.stamp_ns, g.width, g.height, g.resolution) == ("odom", 100, 240, 240, 0.05)
    assert g.data.dtype == np.int8 and g.data.shape == (240 * 240,) and np.all(g.data == -1)
    assert g.stamp_secs_nsecs == (0, 100) and g.origin_xyzw == (0.0, 0.0, 0.0, 1.0)


def test_dropped_images_are_counted() -> None:
    core = HazardNodeCore(_no_cue_config(), NodeSettings(pose_source="odom", max_pending=1))  # type: ignore[arg-type]
    bgr, gray = _img()
    assert core.add_image(10, bgr, gray) == [] and core.counters.before_camera_info == 1
    core.set_camera(CAM)
    assert not core.set_camera(CAM)  # same calibration: nothing restarts
    assert core.add_image(20, bgr, gray) == []
    assert core.add_image(20, *_img(1)) == [] and core.counters.stamp_rejected == 1
    out = core.add_image(30, *_img(2))  # two waiting, max_pending 1: the oldest goes on without a pose
    assert [o.stamp_ns for o in out] == [20] and not out[0].had_pose and core.counters.without_pose == 1
    assert core.add_image(25, *_img(3)) == [] and core.counters.stamp_rejected == 2


def test_write_outputs(tmp_path: Path) -> None:
    core = _core(max_pending=0)
    assert not core.write_outputs(tmp_path / "o")  # nothing processed: nothing written
    bgr, gray = _img()
    core.add_image(1, bgr, gray)
    assert core.write_outputs(tmp_path / "o")
    assert (tmp_path / "o" / "final.npz").exists() and (tmp_path / "o" / "maps" / "costmap.yaml").exists()


def test_camera_rate_warnings_do_not_flood(caplog: pytest.LogCaptureFixture) -> None:
    core = _core(max_pending=0)
    with caplog.at_level("WARNING", logger="monohazard.ros.core"):
        for k in range(12):
            assert len(core.add_image(k + 1, *_img(k))) == 1
    # the node's own messages (the odometry chain logs its onset of failures on its own logger)
    msgs = [r.getMessage() for r in caplog.records if r.name == "monohazard.ros.core"]
    assert core.counters.without_pose == 12 and len(msgs) == 2, msgs
    assert "no odom pose (odom -> base_link)" in msgs[0] and msgs[1].endswith("(10 so far)")


# ---------------------------------------------------------------- input safeguards (the offline runner's)
def _core_messages(caplog: pytest.LogCaptureFixture) -> list[str]:
    return [r.getMessage() for r in caplog.records if r.name == "monohazard.ros.core" and r.levelname == "WARNING"]


def test_bad_stamps_are_skipped_and_counted(caplog: pytest.LogCaptureFixture) -> None:
    core = _core(max_pending=0)
    with caplog.at_level("WARNING", logger="monohazard.ros.core"):
        assert len(core.add_image(1_000_000_000, *_img(0))) == 1
        assert core.add_image(1_000_000_000, *_img(1)) == []  # duplicated
        assert core.add_image(900_000_000, *_img(2)) == []  # backward
        assert core.add_image(float("nan"), *_img(3)) == []  # non-finite
        assert len(core.add_image(1_100_000_000, *_img(4))) == 1  # later again: processed
    c = core.counters
    assert (c.images, c.processed, c.stamp_rejected) == (5, 2, 3)
    msgs = _core_messages(caplog)
    assert any("frame 1: time stamp 1.000000 duplicates the previous frame's: dropped" in m for m in msgs), msgs


def test_stamp_gate_logs_at_1st_10th_100th(caplog: pytest.LogCaptureFixture) -> None:
    core = _core(max_pending=0)
    core.add_image(1_000_000_000, *_img(0))
    with caplog.at_level("WARNING", logger="monohazard.ros.core"):
        for k in range(12):
            assert core.add_image(500_000_000, *_img(k + 1)) == []
    msgs = [m for m in _core_messages(caplog) if "time stamp" in m]
    assert core.counters.stamp_rejected == 12 and len(msgs) == 2 and msgs[1].endswith("(10 so far)"), msgs


@pytest.mark.parametrize("kind", ["too dark", "over-exposed", "without contrast", "blurred", "repeats frame 5"])
def test_unreadable_images_are_skipped_by_the_quality_gate(kind: str, caplog: pytest.LogCaptureFixture) -> None:
    core = _core(max_pending=0)
    for k in range(6):  # the gate's warm-up: its blur reference is the recent frames' detail
        assert len(core.add_image(k + 1, *_img(k))) == 1
    bgr, gray = _img(10)
    bad = {
        "too dark": (bgr // 30, gray // 30),  # mean grey ~4: lens cap / unlit (dim but textured is processed)
        "over-exposed": (255 - bgr // 12, 255 - gray // 12),
        "without contrast": (np.full_like(bgr, 128), np.full_like(gray, 128)),
        "blurred": (cv2.GaussianBlur(bgr, (0, 0), 3.0), cv2.GaussianBlur(gray, (0, 0), 3.0)),
        "repeats frame 5": _img(5),
    }[kind]
    with caplog.at_level("WARNING", logger="monohazard.ros.core"):
        assert core.add_image(7_000_000, *bad) == []
    assert core.counters.quality_rejected == 1 and core.counters.processed == 6
    msgs = [m for m in _core_messages(caplog) if "dropped" in m]
    assert len(msgs) == 1 and f"frame 6: image {kind}" in msgs[0] and "(stamp 0.007000 s)" in msgs[0], msgs
    assert len(core.add_image(8_000_000, bgr, gray)) == 1  # a good image after it is processed
    assert core.counters.processed == 7


def test_camera_info_is_checked_as_offline() -> None:
    core = _core()
    good = CAM
    with pytest.raises(ConfigError, match=r"/cam/info: camera_info\.cx: 64\.5 is outside the image \(0\.\.63 px\)"):
        core.set_camera(PinholeCamera(50.0, 50.0, 64.5, 23.5, 64, 48), "/cam/info")
    with pytest.raises(ConfigError, match=r"/cam/info: camera_info\.cy: -1\.0 is outside the image"):
        core.set_camera(PinholeCamera(50.0, 50.0, 31.5, -1.0, 64, 48), "/cam/info")
    with pytest.raises(ConfigError, match=r"/cam/info: camera_info\.fx: expected a finite number, got inf"):
        core.set_camera(PinholeCamera(float("inf"), 50.0, 31.5, 23.5, 64, 48), "/cam/info")
    with pytest.raises(ConfigError, match=r"/cam/info: camera_info\.image_width/image_height: 32x24 is below"):
        core.set_camera(PinholeCamera(50.0, 50.0, 15.5, 11.5, 32, 24), "/cam/info")
    with pytest.raises(ConfigError, match=r"camera_info\.distortion_coefficients: expected finite numbers"):
        core.set_camera(PinholeCamera(50.0, 50.0, 31.5, 23.5, 64, 48, (float("nan"), 0.0, 0.0, 0.0, 0.0)), "/c")
    with pytest.raises(ConfigError, match=r"/c: camera_info\.distortion_coefficients: camera: plumb_bob distortion"):
        core.set_camera(PinholeCamera(50.0, 50.0, 31.5, 23.5, 64, 48, (0.1, 0.0, 0.0)), "/c")
    assert core.camera == good  # the refused calibrations changed nothing
    with pytest.raises(InputError, match=r"/cam/info: camera: expected positive focal lengths"):
        camera_from_info(64, 48, [float("nan")] * 9, [], "", "/cam/info")  # non-finite K: refused when decoded


def test_images_of_another_size_are_skipped(caplog: pytest.LogCaptureFixture) -> None:
    core = _core(max_pending=0)
    big = np.zeros((96, 128, 3), np.uint8)
    with caplog.at_level("WARNING", logger="monohazard.ros.core"):
        assert core.add_image(1, big, big[:, :, 0], "/cam/image") == []
        assert len(core.add_image(2, *_img(0))) == 1
    assert core.counters.wrong_size == 1 and core.counters.processed == 1
    msgs = _core_messages(caplog)
    assert any("calibration is 64x48, the sequence's first image is 128x96: dropped" in m for m in msgs), msgs


@pytest.mark.parametrize(
    ("model", "D"),
    [
        ("plumb_bob", [0.12, -0.03, 0.001, 0.002, 0.0]),
        ("rational_polynomial", [0.12, -0.03, 0.001, 0.002, 0.0, 0.01, 0.0, 0.0]),
        ("equidistant", [0.05, 0.01, 0.0, 0.0]),
    ],
)
def test_distorted_frames_are_undistorted_before_the_pipeline(model: str, D: list[float]) -> None:
    K = [CAM.fx, 0, CAM.cx, 0, CAM.fy, CAM.cy, 0, 0, 1]
    calibrated = camera_from_info(CAM.width, CAM.height, K, D, model)
    core = _core(max_pending=0)
    core.set_camera(calibrated)
    assert core.camera == calibrated.pinhole() and not core.camera.has_distortion
    assert core.pipeline is not None
    seen: list[Frame] = []
    process = core.pipeline.process

    def capture(frame: Frame) -> object:
        seen.append(frame)
        return process(frame)

    core.pipeline.process = capture  # type: ignore[method-assign]
    bgr = cv2.GaussianBlur(np.kron(_img(7)[0][:12, :16], np.ones((4, 4, 1), np.uint8)), (0, 0), 1.0)  # smooth texture
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    assert len(core.add_image(1, bgr, gray)) == 1
    expected = Undistorter(calibrated).image(bgr)
    assert np.array_equal(seen[0].image, expected) and not np.array_equal(expected, bgr)
    assert np.array_equal(seen[0].gray, cv2.cvtColor(expected, cv2.COLOR_BGR2GRAY))


def test_undistort_frame_keeps_a_wrongly_sized_frame_for_the_size_check() -> None:
    calibrated = PinholeCamera(CAM.fx, CAM.fy, CAM.cx, CAM.cy, CAM.width, CAM.height, (0.1, 0.0, 0.0, 0.0, 0.0))
    big = np.full((96, 128, 3), 100, np.uint8)
    frame = Frame(index=0, stamp=0.0, image=big, gray=big[:, :, 0])
    assert undistort_frame(frame, Undistorter(calibrated)).image.shape == (96, 128, 3)  # remap would give 48x64


def test_pose_source_none_processes_at_once() -> None:
    loaded = parse_config({"version": 1, "cues": [], "odometry": {"sources": [{"kind": "vo"}]}}, "<t>")
    core = HazardNodeCore(loaded, NodeSettings(pose_source="none"), CAM)
    bgr, gray = _img()
    out = core.add_image(5, bgr, gray)
    assert len(out) == 1 and not out[0].had_pose and core.counters.without_pose == 0


def _run_core(core: HazardNodeCore, seq: Sequence, robot_odom_T_start: np.ndarray) -> dict[str, np.ndarray]:
    mounting = seq.mounting()
    assert mounting is not None
    world_T_start = None
    last = None
    for entry in seq.entries:
        frame = seq.read(entry)
        assert frame.world_T_cam is not None
        world_T_base = frame.world_T_cam @ mounting.cam_T_base
        world_T_start = world_T_base if world_T_start is None else world_T_start
        ns = round(entry.stamp * 1e9)
        core.add_pose(ns, robot_odom_T_start @ invert(world_T_start) @ world_T_base)
        out = core.add_image(ns, frame.image, frame.gray)
        assert len(out) == 1
        last = out[0]
    assert last is not None
    return {g.layer: g for g in last.grids}  # type: ignore[misc]


def _lethal_xy(g: object) -> set[tuple[int, int]]:
    """Lethal cells as odom tiling indices (i along x, j along y)."""
    arr = g.array()  # type: ignore[attr-defined]
    ox, oy = g.origin_xyz[:2]  # type: ignore[attr-defined]
    res = g.resolution  # type: ignore[attr-defined]
    r, c = np.nonzero(arr == 100)
    return {(round(ox / res) + int(cc), round(oy / res) + int(rr)) for rr, cc in zip(r, c, strict=True)}


@pytest.fixture(scope="module")
def start_run(scene: Path) -> dict[str, object]:
    params = {"mounting": {"auto": False, "height": 1.0, "pitch_deg": 5.0}, "cues": tiny_drive_cues()}
    core = HazardNodeCore.from_parameters(params)
    core.set_camera(Sequence(scene).camera())  # type: ignore[arg-type]
    return _run_core(core, Sequence(scene), np.eye(4))


def test_grids_are_in_the_robots_odom_frame(scene: Path, start_run: dict[str, object]) -> None:
    """A robot that starts away from its odom origin: the same hazards, where odom says they are."""
    base = _lethal_xy(start_run["costmap"])
    assert len(base) > 5
    params = {"mounting": {"auto": False, "height": 1.0, "pitch_deg": 5.0}, "cues": tiny_drive_cues()}
    for x, y, yaw in [(-2.0, 3.0, np.pi / 2)]:  # (1.0, -0.5, 0.0) gave IoU 1.000 too
        core = HazardNodeCore.from_parameters(params)
        core.set_camera(Sequence(scene).camera())  # type: ignore[arg-type]
        got = _run_core(core, Sequence(scene), se3_from_se2(se2(x, y, yaw)))
        i0, j0 = round(x / 0.05), round(y / 0.05)
        # tiling index (i, j) of the start frame -> robot odom: rotate by yaw (90 deg maps the tiling onto
        # itself: cell (i, j) -> (-j - 1, i)), then shift by whole cells
        turned = base if yaw == 0.0 else {(-j - 1, i) for i, j in base}
        expected = {(i + i0, j + j0) for i, j in turned}
        lethal = _lethal_xy(got["costmap"])
        iou = len(lethal & expected) / len(lethal | expected)
        print(f"start ({x}, {y}, {yaw:.3f}): lethal IoU {iou:.3f} ({len(lethal)} vs {len(expected)} cells)")
        assert iou >= 0.95, (x, y, yaw, iou, len(lethal), len(expected))  # measured: 1.000
        assert got["costmap"].frame_id == "odom" and got["costmap"].origin_xyzw == (0.0, 0.0, 0.0, 1.0)


def test_hazard_class_names_are_the_layer_names() -> None:
    assert [h.value for h in HazardClass] == ["dropoff", "overhang"]


def test_missing_rospy_is_a_one_line_error(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    monkeypatch.setenv("MONOHAZARD_ROS_PYTHONPATH", str(tmp_path / "no_ros"))
    monkeypatch.setattr(sys, "path", [p for p in sys.path if "dist-packages" not in p])
    monkeypatch.delitem(sys.modules, "rospy", raising=False)
    if importlib.util.find_spec("rospy") is not None:
        pytest.skip("rospy is importable without the system folder here")
    assert main(["ros", "image:=/cam"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot import rospy" in err[0] and "no_ros" in err[0], err
