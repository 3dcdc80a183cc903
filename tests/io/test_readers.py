"""Readers: format detection, natural order, EuRoC, KITTI, video, ROS image encodings, errors."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from monohazard.cli import main
from monohazard.errors import ConfigError, InputError
from monohazard.io.readers import detect_format, open_source
from monohazard.io.readers.images import (
    ImageDecodeError,
    decode_compressed,
    decode_depth,
    decode_image,
)
from monohazard.io.readers.naming import natural_key
from monohazard.io.sequence import Sequence
from tests.io.bagwriter import write_bag


def _img(k: int, shape: tuple[int, int] = (24, 32)) -> np.ndarray:
    rng = np.random.default_rng(k)
    return rng.integers(0, 255, (*shape, 3), dtype=np.uint8)


def test_natural_order(tmp_path: Path) -> None:
    for k in (10, 2, 1, 119, 20):
        cv2.imwrite(str(tmp_path / f"frame_{k}.png"), _img(k))
    seq = Sequence(tmp_path)
    assert [e.rgb.name for e in seq.entries] == [f"frame_{k}.png" for k in (1, 2, 10, 20, 119)]
    assert sorted(["a10", "a9", "A1"], key=natural_key) == ["A1", "a9", "a10"]


def test_detect_format(tmp_path: Path, synthetic_sequence: Path) -> None:
    assert detect_format(synthetic_sequence) == "folder"
    (tmp_path / "v.mp4").write_bytes(b"")
    assert detect_format(tmp_path / "v.mp4") == "video"
    (tmp_path / "x.txt").write_text("")
    with pytest.raises(InputError, match=r"x\.txt: unrecognised input file type '\.txt'"):
        detect_format(tmp_path / "x.txt")
    with pytest.raises(InputError, match="missing: input does not exist"):
        detect_format(tmp_path / "missing")


def _euroc(root: Path, n: int = 5) -> Path:
    cam = root / "mav0" / "cam0"
    (cam / "data").mkdir(parents=True)
    lines = ["#timestamp [ns],filename"]
    for k in range(n):
        t = 1403636579763555584 + k * 50_000_000
        cv2.imwrite(str(cam / "data" / f"{t}.png"), _img(k, (48, 64)))
        lines.append(f"{t},{t}.png")
    (cam / "data.csv").write_text("\n".join(lines) + "\n")
    (cam / "sensor.yaml").write_text(
        "%YAML:1.0\nsensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n"
        "  data: [1, 0, 0, 0.1, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]\n"
        "rate_hz: 20\nresolution: [64, 48]\ncamera_model: pinhole\nintrinsics: [40.0, 41.0, 31.5, 23.5]\n"
        "distortion_model: radial-tangential\ndistortion_coefficients: [-0.28, 0.07, 0.0002, 0.00002]\n"
    )
    gt = root / "mav0" / "state_groundtruth_estimate0"
    gt.mkdir(parents=True)
    rows = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z []"]
    for k in range(2 * n):
        t = 1403636579763555584 + k * 25_000_000
        rows.append(f"{t},{0.01 * k},0,1,1,0,0,0")
    (gt / "data.csv").write_text("\n".join(rows) + "\n")
    return root


def test_euroc_folder(tmp_path: Path) -> None:
    root = _euroc(tmp_path / "MH_01")
    assert detect_format(root) == "euroc"
    src = open_source(root)
    assert len(src) == 5
    assert src.entries[1].stamp - src.entries[0].stamp == pytest.approx(0.05)
    cam = src.camera()
    assert cam is not None and cam.distortion_model == "plumb_bob" and cam.dist[0] == -0.28
    f = src.read(src.entries[2])
    assert f.world_T_cam is not None
    # the image folder given by hand keeps the dataset's stamps and calibration
    by_hand = root / "mav0" / "cam0" / "data"
    assert detect_format(by_hand) == "euroc" and open_source(by_hand).entries[1].stamp == src.entries[1].stamp
    # body moves 0.01 m per 25 ms along x; the camera sits 0.1 m ahead of the body
    assert f.world_T_cam[0, 3] == pytest.approx(0.04 + 0.1)


def _kitti(root: Path, n: int = 4) -> Path:
    seq = root / "sequences" / "07"
    (seq / "image_0").mkdir(parents=True)
    for k in range(n):
        cv2.imwrite(str(seq / "image_0" / f"{k:06d}.png"), cv2.cvtColor(_img(k, (40, 120)), cv2.COLOR_BGR2GRAY))
    (seq / "times.txt").write_text("".join(f"{0.103 * k:e}\n" for k in range(n)))
    P0 = "7.1e+01 0 6.0e+01 0 0 7.1e+01 1.9e+01 0 0 0 1 0"
    (seq / "calib.txt").write_text(f"P0: {P0}\nP1: {P0}\n")
    (root / "poses").mkdir()
    (root / "poses" / "07.txt").write_text("".join(f"1 0 0 0 0 1 0 0 0 0 1 {0.8 * k}\n" for k in range(n)))
    return seq


def test_kitti_folder(tmp_path: Path) -> None:
    seq = _kitti(tmp_path)
    assert detect_format(seq) == "kitti"
    src = open_source(seq)
    assert [round(e.stamp, 3) for e in src.entries] == [0.0, 0.103, 0.206, 0.309]
    cam = src.camera()
    assert cam is not None and (cam.fx, cam.cx, cam.cy, cam.width, cam.height) == (71.0, 60.0, 19.0, 120, 40)
    m = src.mounting()
    assert m is not None and m.height == 1.65
    assert detect_format(seq / "image_0") == "kitti" and len(open_source(seq / "image_0")) == 4
    assert src.read(src.entries[3]).world_T_cam[2, 3] == pytest.approx(2.4)  # type: ignore[index]


def test_video_file_with_stamps(tmp_path: Path) -> None:
    path = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48))
    assert w.isOpened()
    for k in range(6):
        w.write(np.full((48, 64, 3), 40 * k, np.uint8))
    w.release()
    (tmp_path / "camera_info.yaml").write_text(
        yaml.safe_dump(
            {
                "image_width": 64,
                "image_height": 48,
                "camera_matrix": {"data": [60, 0, 31.5, 0, 60, 23.5, 0, 0, 1]},
                "distortion_model": "plumb_bob",
                "distortion_coefficients": {"data": [0, 0, 0, 0, 0]},
            }
        )
    )
    src = open_source(path)
    assert len(src) == 6
    np.testing.assert_allclose([e.stamp for e in src.entries], np.arange(6) * 0.1, atol=1e-6)
    frames = [src.read(e) for e in src.entries]
    assert [round(float(f.gray.mean()) / 40) for f in frames] == [0, 1, 2, 3, 4, 5]
    again = src.read(src.entries[2])  # random access seeks back
    assert round(float(again.gray.mean()) / 40) == 2
    assert src.camera() is not None


@pytest.mark.parametrize("encoding", ["mono8", "bgr8", "rgb8", "rgba8", "bgra8"])
def test_image_encodings(encoding: str) -> None:
    bgr = _img(3)
    conv = {
        "mono8": cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY),
        "bgr8": bgr,
        "rgb8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
        "rgba8": cv2.cvtColor(bgr, cv2.COLOR_BGR2RGBA),
        "bgra8": cv2.cvtColor(bgr, cv2.COLOR_BGR2BGRA),
    }[encoding]
    h, w = conv.shape[:2]
    pad = 8  # rows padded past width x pixel size
    step = conv.strides[0] + pad
    rows = np.zeros((h, step), np.uint8)
    rows[:, : conv.strides[0]] = conv.reshape(h, -1)
    out = decode_image(encoding, h, w, step, rows.ravel())
    expect = cv2.cvtColor(conv, cv2.COLOR_GRAY2BGR) if encoding == "mono8" else bgr
    np.testing.assert_array_equal(out, expect)


def test_bayer_depth_compressed_and_errors() -> None:
    raw = np.tile(np.array([[200, 100], [100, 50]], np.uint8), (8, 8))  # RGGB: R=200, G=100, B=50
    out = decode_image("bayer_rggb8", 16, 16, 16, raw.ravel())
    assert tuple(int(x) for x in out[8, 8]) == (50, 100, 200)
    mm = np.array([[1000, 2500], [0, 65535]], np.uint16)
    np.testing.assert_allclose(decode_depth("16UC1", 2, 2, 4, mm.view(np.uint8).ravel()), mm / 1000.0, rtol=1e-6)
    m = np.array([[1.5, np.nan]], np.float32)
    np.testing.assert_array_equal(decode_depth("32FC1", 1, 2, 8, m.view(np.uint8).ravel()), m)
    _, buf = cv2.imencode(".png", _img(1))
    np.testing.assert_array_equal(decode_compressed("png", buf.ravel()), _img(1))
    with pytest.raises(ImageDecodeError, match="encoding 'yuv422' is not supported"):
        decode_image("yuv422", 2, 2, 4, np.zeros(8, np.uint8))
    with pytest.raises(ImageDecodeError, match="data has 4 bytes, expected step x height = 12"):
        decode_image("bgr8", 2, 2, 6, np.zeros(4, np.uint8))


@pytest.mark.parametrize("encoding", ["rgb8", "mono8", "bayer_rggb8", "png"])
def test_bag_image_kinds_decode(encoding: str, synthetic_sequence: Path, tmp_path: Path) -> None:
    bag = write_bag(synthetic_sequence, tmp_path / "s.bag", "ros1", encoding=encoding, depth=False)
    src = open_source(bag)
    ref = Sequence(synthetic_sequence)
    got = src.read(src.entries[3])
    want = ref.read(ref.entries[3])
    if encoding in ("rgb8", "png"):
        np.testing.assert_array_equal(got.image, want.image)
    elif encoding == "mono8":
        np.testing.assert_array_equal(got.gray, want.gray)
    else:  # demosaicing is lossy: close on average
        assert float(np.abs(got.gray.astype(int) - want.gray.astype(int)).mean()) < 40
    assert got.stamp == pytest.approx(want.stamp, abs=1e-9)


def test_bag_errors_name_the_topic(synthetic_sequence: Path, tmp_path: Path) -> None:
    bag = write_bag(synthetic_sequence, tmp_path / "s.bag", "ros1")
    with pytest.raises(InputError, match=r"s\.bag: image topic '/nope' is not in the bag; topics: /camera/camera_info"):
        open_source(bag, options=_opts(image_topic="/nope"))
    with pytest.raises(InputError, match=r"image topic '/odom' is nav_msgs/msg/Odometry, expected sensor_msgs"):
        open_source(bag, options=_opts(image_topic="/odom"))
    with pytest.raises(InputError, match=r"tf has no 'map' -> 'base_link' transforms"):
        open_source(bag, options=_opts(odometry="tf", odom_frame="map"))
    bad = tmp_path / "broken.bag"
    bad.write_bytes(b"#ROSBAG V2.0\nnot really")
    with pytest.raises(InputError, match=r"broken\.bag: cannot open ros1 bag"):
        open_source(bad)
    # the error reaches the command line as one line naming the file
    assert main(["inspect", str(bad)]) == 1


def test_bag_without_tf_uses_config_mounting(synthetic_sequence: Path, tmp_path: Path) -> None:
    bag = write_bag(synthetic_sequence, tmp_path / "s.bag", "ros1", tf_static=False, odom="none")
    src = open_source(bag)
    assert src.mounting() is None
    assert src.base_poses is None  # type: ignore[attr-defined]


def test_inspect_lists_topics(synthetic_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(synthetic_sequence, tmp_path / "s", "mcap")
    assert main(["inspect", str(bag)]) == 0
    out = capsys.readouterr().out
    for needle in (
        "/camera/image_raw  sensor_msgs/msg/Image  12 messages",
        "mounting: tf base_link -> camera_optical_frame",
        "external poses: topic /odom (nav_msgs/Odometry)",
        "intrinsics: fx=",
    ):
        assert needle in out


def test_camera_auto_error_names_sources(tmp_path: Path) -> None:
    for k in range(3):
        cv2.imwrite(str(tmp_path / f"f{k}.png"), _img(k))
    cfg = tmp_path / "c.yaml"
    cfg.write_text("version: 1\n")
    with pytest.raises(ConfigError, match="camera: 'auto' needs the input's calibration"):
        from monohazard.config import load_config
        from monohazard.io.readers.prepare import open_run_input

        open_run_input(tmp_path, load_config(cfg))
    shutil.rmtree(tmp_path)


def _opts(**kw: object):  # type: ignore[no-untyped-def]
    from monohazard.io.readers.base import ReaderOptions

    return ReaderOptions(**kw)  # type: ignore[arg-type]


def test_odometry_covariance_reaches_the_motion_estimate(synthetic_sequence: Path, tmp_path: Path) -> None:
    from monohazard.config import parse_config
    from monohazard.io.readers.prepare import open_run_input
    from monohazard.odometry.external import ExternalPoses, ExternalPosesConfig

    bag = write_bag(synthetic_sequence, tmp_path / "s.bag", "ros1")
    inp = open_run_input(bag, parse_config({"version": 1}))
    frames = [inp.read(e) for e in inp.entries[:3]]
    assert frames[1].pose_covariance is not None and frames[1].pose_covariance[0, 0] == pytest.approx(1e-4)
    src = ExternalPoses(ExternalPosesConfig(), inp.mounting)
    # an odometry whose x variance grows by 4e-4 m^2 per frame: that is the increment's variance
    grown = [
        f.__class__(**{**f.__dict__, "pose_covariance": np.diag([1e-4 + 4e-4 * k, 1e-4, 0, 0, 0, 0])})
        for k, f in enumerate(frames)
    ]
    est = [src.update(f) for f in grown]
    assert est[2].covariance[0, 0] == pytest.approx(4e-4)
    assert est[2].covariance[1, 1] == pytest.approx(0.002**2)  # no growth: the configured floor
    inp.close()


def test_topics_from_config_and_flags(synthetic_sequence: Path, tmp_path: Path) -> None:
    from monohazard.config import parse_config
    from monohazard.io.readers.prepare import reader_options

    loaded = parse_config({"version": 1, "input": {"image_topic": "/cam/a", "odometry": "tf"}})
    fmt, opts = reader_options(loaded, image_topic=None, odometry="topic", format="ros1")
    assert (fmt, opts.image_topic, opts.odometry, opts.base_frame) == ("ros1", "/cam/a", "topic", "base_link")
    bag = write_bag(synthetic_sequence, tmp_path / "s.bag", "ros1")
    cfg = tmp_path / "c.yaml"
    cfg.write_text("version: 1\ninput: {image_topic: /missing}\n")
    out = tmp_path / "o"
    assert main(["run", str(bag), "--out", str(out), "--config", str(cfg), "--quiet"]) == 1
    with pytest.raises(InputError, match="image topic '/missing' is not in the bag"):
        open_source(bag, options=_opts(image_topic="/missing"))


def test_ros2_bag_folder_and_topic_choice(synthetic_sequence: Path, tmp_path: Path) -> None:
    db3 = write_bag(synthetic_sequence, tmp_path / "b", "db3")
    folder = db3.parent
    assert detect_format(folder) == "ros2"
    src = open_source(folder)
    assert len(src) == 12 and src.camera() is not None
    # the depth topic is recognised by name and not taken as the image topic
    assert src.image_topic == "/camera/image_raw" and src.depth_topic == "/camera/depth/image_raw"  # type: ignore[attr-defined]
    f = src.read(src.entries[5], with_depth=True)
    ref = Sequence(synthetic_sequence)
    want = ref.read(ref.entries[5], with_depth=True)
    assert f.depth is not None and want.depth is not None
    np.testing.assert_allclose(f.depth, want.depth, atol=1e-6)
    with pytest.raises(InputError, match=r"two\.bag: several image topics \(/left/image_raw, /right/image_raw\)"):
        _two_image_topics(synthetic_sequence, tmp_path)


def _two_image_topics(seq: Path, tmp_path: Path) -> None:
    """A bag with two colour image topics and no hint which to use."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    from monohazard.io.mcap_output import build_message
    from tests.io.bagwriter import _image_fields

    ts = get_typestore(Stores.ROS1_NOETIC)
    img = Sequence(seq).read(Sequence(seq).entries[0]).image
    path = tmp_path / "two.bag"
    with Writer(path) as w:
        for topic in ("/left/image_raw", "/right/image_raw"):
            c = w.add_connection(topic, "sensor_msgs/msg/Image", typestore=ts)
            msg = build_message(ts, "sensor_msgs/msg/Image", _image_fields(img, 0.0, "bgr8"))
            w.write(c, 1, ts.serialize_ros1(msg, "sensor_msgs/msg/Image"))
    open_source(path)
