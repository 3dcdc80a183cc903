"""`monohazard ros` against a real ROS 1 master: a rendered scene in, the three grids out.

roscore runs on loopback on a free port; the node and a lockstep test player
(tests/ros/player.py) are separate processes. Lockstep publishing (the next frame only after
the node's grids of the previous one) makes the live run process exactly the frames of the
offline run, so the grids are compared cell for cell, on every frame.
"""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from monohazard.config import default_config_path, load_config
from monohazard.costmap import probability_to_occupancy
from monohazard.fusion.runner import run_sequence
from monohazard.geometry.transforms import from_tum, invert, to_tum
from monohazard.grids.logodds import sigmoid
from monohazard.io.maps import read_pgm
from monohazard.io.sequence import Sequence
from monohazard.ros.core import HazardNodeCore
from tests.ros.conftest import HEIGHT, N_FRAMES, PITCH_DEG, tiny_drive_cues
from tests.ros.rosmaster import RosCore, stop_process

pytestmark = pytest.mark.ros

if os.environ.get("MONOHAZARD_SKIP_ROS_TESTS") == "1":  # explicit opt-out only; CI never sets it
    pytest.skip("MONOHAZARD_SKIP_ROS_TESTS=1", allow_module_level=True)

REPO = Path(__file__).resolve().parents[2]
LAYERS = ("dropoff", "overhang", "costmap")


@pytest.fixture(scope="module")
def roscore(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RosCore]:
    core = RosCore(tmp_path_factory.mktemp("roscore"))
    core.start()
    yield core
    left = core.stop()
    assert not left, f"processes left after roscore stopped: {left}"


@pytest.fixture(scope="module")
def config_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The default config with ``tiny_drive_cues``, writing every frame's grid in the offline run."""
    doc = yaml.safe_load(default_config_path().read_text())
    doc["cues"] = tiny_drive_cues()
    doc["output"] = {"frame_every": 1, "maps": True}
    p = tmp_path_factory.mktemp("ros_cfg") / "live.yaml"
    p.write_text(yaml.safe_dump(doc))
    return p


@pytest.fixture(scope="module")
def offline(scene: Path, config_file: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("offline")
    summary = run_sequence(scene, load_config(config_file), out)
    assert summary.frames == N_FRAMES and summary.frames_without_motion == 0
    return out


@contextlib.contextmanager
def _node(roscore: RosCore, config_file: Path, log: Path, name: str, *extra: str) -> Iterator[subprocess.Popen[bytes]]:
    """The node process for the duration of the block, stopped by SIGINT (SIGKILL after 15 s).

    Each run has its own node name: private parameters stay on the master after a node exits.
    On leaving, the node must have exited 0.
    """
    cmd = [
        sys.executable, "-m", "monohazard", "ros", "--config", str(config_file), f"__name:={name}",
        "image:=/camera/image_raw", "camera_info:=/camera/camera_info",
        # mounting from parameters (the offline run reads the scene's mounting.yaml)
        "_mounting/auto:=false", f"_mounting/height:={HEIGHT}", f"_mounting/pitch_deg:={PITCH_DEG}",
        *extra,
    ]  # fmt: skip
    with log.open("wb") as fh:
        node = subprocess.Popen(
            cmd, cwd=REPO, env=roscore.env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True
        )
    try:
        yield node
    finally:
        rc = stop_process(node, 15.0)
    assert rc == 0, f"node exited with {rc}: {log.read_text()[-3000:]}"


def _player(roscore: RosCore, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run(
        [sys.executable, "-m", "tests.ros.player", *args],
        cwd=REPO,
        env=roscore.env,
        capture_output=True,
        timeout=timeout,
    )


def _play(roscore: RosCore, scene: Path, config_file: Path, out: Path, pose_via: str) -> dict[str, np.ndarray]:
    """Start the node, play the scene through it in lockstep, stop it; returns the player's recording."""
    log = out / f"node_{pose_via}.log"
    rec = out / f"grids_{pose_via}.npz"
    node_args = [f"_pose_source:={pose_via}", "_queue_size:=50", f"_out:={out / 'maps_at_shutdown'}"]
    with _node(roscore, config_file, log, f"monohazard_{pose_via}", *node_args):
        player = _player(roscore, "lockstep", "--seq", str(scene), "--out", str(rec), "--pose-via", pose_via)
        assert player.returncode == 0, f"player: {player.stderr.decode()[-2000:]}\nnode: {log.read_text()[-3000:]}"
    text = log.read_text()
    assert f"{N_FRAMES} of {N_FRAMES} images processed" in text and "0 without a pose; 0 still waiting" in text, text[
        -3000:
    ]
    rec_d = dict(np.load(rec))
    rec_d["out"] = np.array(str(out / "maps_at_shutdown"))
    return rec_d


@pytest.fixture(scope="module", params=["odom", "tf"])
def live(
    request: pytest.FixtureRequest,
    roscore: RosCore,
    scene: Path,
    config_file: Path,
    tmp_path_factory: pytest.TempPathFactory,
) -> dict[str, np.ndarray]:
    return _play(roscore, scene, config_file, tmp_path_factory.mktemp("live"), str(request.param))


def _offline_frames(offline: Path) -> list[np.lib.npyio.NpzFile]:
    files = sorted((offline / "frames").glob("*.npz"))
    assert len(files) == N_FRAMES
    return [np.load(f) for f in files]


def test_every_frame_grids_equal_offline_run(live: dict[str, np.ndarray], offline: Path) -> None:
    frames = _offline_frames(offline)
    stamps = live["stamps"]
    assert len(stamps) == N_FRAMES and np.all(np.diff(stamps) > 0)
    for k, f in enumerate(frames):
        assert round(float(f["stamp"]) * 1e9) == int(stamps[k])
        for h in ("dropoff", "overhang"):
            margin = int(f["free_margin_cells"])
            expected = probability_to_occupancy(
                sigmoid(f[f"{h}_logodds"]), f[f"{h}_observed"], free_margin_cells=margin
            )
            got = live[f"{h}_data"][k]
            assert got.shape == expected.shape
            diff = int(np.count_nonzero(got != expected))
            assert diff == 0, f"frame {k} {h}: {diff} cells differ"
        for layer in LAYERS:
            assert live[f"{layer}_origin"][k] == pytest.approx(f["origin_xy"], abs=1e-9)
            assert live[f"{layer}_resolution"][k] == pytest.approx(float(f["resolution"]))
            assert str(live[f"{layer}_frame_id"][k]) == "odom"
            assert live[f"{layer}_orientation_w"][k] == 1.0


def test_last_grids_equal_offline_maps(live: dict[str, np.ndarray], offline: Path) -> None:
    for layer in LAYERS:
        pix = np.flipud(read_pgm(offline / "maps" / f"{layer}.pgm")).astype(np.int16)
        expected = np.where(pix == 255, -1, pix).astype(np.int8)
        got = live[f"{layer}_data"][-1]
        assert np.array_equal(got, expected), f"{layer}: {np.count_nonzero(got != expected)} cells differ"
        meta = yaml.safe_load((offline / "maps" / f"{layer}.yaml").read_text())
        assert live[f"{layer}_origin"][-1] == pytest.approx(meta["origin"][:2], abs=1e-9)
        # what the node wrote at shutdown (~out) is the same map, as files
        shutdown_pix = read_pgm(Path(str(live["out"])) / "maps" / f"{layer}.pgm")
        assert np.array_equal(shutdown_pix, read_pgm(offline / "maps" / f"{layer}.pgm")), layer
    costmap = live["costmap_data"][-1]
    lethal = int(np.count_nonzero(costmap == 100))
    # the comparison is not vacuous: the scene's drop-off is mapped, and unknown stays unknown
    assert lethal > 5 and np.count_nonzero(costmap == -1) > costmap.size // 4


def test_bad_parameter_is_one_line_error(roscore: RosCore) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "monohazard", "ros", "__name:=monohazard_bad", "_grid_resolution:=0.1"],
        cwd=REPO,
        env=roscore.env,
        capture_output=True,
        timeout=60,
    )
    assert proc.returncode == 1
    err = [ln for ln in proc.stderr.decode().splitlines() if ln.startswith("monohazard: error:")]
    assert len(err) == 1 and "unknown parameter(s) ['grid_resolution']" in err[0], proc.stderr.decode()


def _subscriptions(env: dict[str, str], node: str) -> set[str]:
    """The topics ``node`` has registered subscriptions for on the master (``rosnode info``)."""
    proc = subprocess.run(["rosnode", "info", "-q", node], env=env, capture_output=True, timeout=30)
    topics: set[str] = set()
    section = False
    for line in proc.stdout.decode().splitlines():
        if line.startswith("Subscriptions:"):
            section = True
        elif section and line.startswith(" * "):
            topics.add(line[3:].split(" ")[0])
        elif section:
            break
    return topics


def _wait_for_subscriptions(env: dict[str, str], node: str, topics: set[str], timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not topics <= (got := _subscriptions(env, node)):
        assert time.monotonic() < deadline, f"{node} subscribed only to {sorted(got)} within {timeout} s"
        time.sleep(0.5)


def test_rosbag_play_at_camera_rate(roscore: RosCore, scene: Path, config_file: Path, tmp_path: Path) -> None:
    """``rosbag play`` of the scene (15 fps recorded, played at half rate), the node's default queue.

    Free-running, the subscriber queue may drop images when the node is slower than the
    camera (the machine is shared), and the first image may come before the first
    camera_info, so the reference is the node's core run in-process on exactly the frames the
    node published grids for: equal cell for cell.

    What depended on timing, and how it is held fixed (the test failed in some loaded
    full-suite runs): ``rosbag play`` starts only after the node has registered all three
    subscriptions on the master, and waits 3 s after advertising (``-d 3``) so the node's
    TCP connections exist before the first message (a late odom connection gave images no
    pose, which the in-process reference cannot reproduce); it plays at half rate (``-r 0.5``)
    so fewer images are dropped by the queue; the lower bound on processed images is the
    subscriber queue (5): the newest ``queue_size`` images are never dropped, however slow
    the node is.
    """
    bag = tmp_path / "scene.bag"
    made = _player(roscore, "bag", "--seq", str(scene), "--out", str(bag))
    assert made.returncode == 0, made.stderr.decode()[-2000:]
    rec = tmp_path / "grids.npz"
    log = tmp_path / "node.log"
    last_ns = round(Sequence(scene).entries[-1].stamp * 1e9)
    with _node(roscore, config_file, log, "monohazard_bag"):
        listener = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "tests.ros.player",
                "listen",
                "--out",
                str(rec),
                "--until-stamp",
                str(last_ns),
                "--timeout",
                "60",
            ],
            cwd=REPO,
            env=roscore.env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            start_new_session=True,
        )
        try:
            assert listener.stdout is not None
            assert listener.stdout.readline().strip() == b"ready", (
                listener.stderr.read().decode()[-2000:] if listener.stderr else ""
            )
            _wait_for_subscriptions(
                roscore.env, "/monohazard_bag", {"/camera/image_raw", "/camera/camera_info", "/odom"}
            )
            play = subprocess.run(
                ["rosbag", "play", "-q", "-d", "3", "-r", "0.5", str(bag)],
                env=roscore.env,
                capture_output=True,
                timeout=120,
            )
            assert play.returncode == 0, play.stderr.decode()[-2000:]
            assert listener.wait(90) == 0, listener.stderr.read().decode()[-2000:] if listener.stderr else ""
        finally:
            stop_process(listener, 5.0)
    text = log.read_text()
    live = dict(np.load(rec))
    stamps = [int(s) for s in live["stamps"]]
    m = re.search(r"(\d+) of (\d+) images processed", text)
    assert m is not None, text[-3000:]
    processed, received = int(m.group(1)), int(m.group(2))
    assert "0 without a pose; 0 still waiting for a pose" in text, text[-3000:]
    print(f"rosbag play: node received {received} of {N_FRAMES} images, processed {processed}, published {len(stamps)}")
    # every processed image's grids arrived; at least the subscriber queue's worth (5) was processed
    assert len(stamps) == processed >= 5 and received <= N_FRAMES
    # the node's core, in this process, on exactly the frames the node processed (with every pose, as the
    # node had them): the ROS transport loses and changes nothing. The core itself equals the offline
    # pipeline (the lockstep tests above); starting on a later frame keeps the odom of the first pose.
    seq = Sequence(scene)
    mounting = seq.mounting()
    camera = seq.camera()
    assert mounting is not None and camera is not None
    core = HazardNodeCore.from_parameters(
        {"config": str(config_file), "mounting": {"auto": False, "height": HEIGHT, "pitch_deg": PITCH_DEG}}
    )
    core.set_camera(camera)
    world_T_start = None
    last = None
    for entry in seq.entries:
        frame = seq.read(entry)
        assert frame.world_T_cam is not None
        world_T_base = frame.world_T_cam @ mounting.cam_T_base
        world_T_start = world_T_base if world_T_start is None else world_T_start
        ns = round(entry.stamp * 1e9)
        core.add_pose(ns, from_tum(*to_tum(invert(world_T_start) @ world_T_base)))  # as the odom message carried it
        if ns in stamps:
            out = core.add_image(ns, frame.image, frame.gray)
            assert [o.stamp_ns for o in out] == [ns]
            last = {g.layer: g for g in out[0].grids}
    assert last is not None
    for layer in LAYERS:
        got = live[f"{layer}_data"][-1]
        expected = last[layer].array()
        assert np.array_equal(got, expected), f"{layer}: {np.count_nonzero(got != expected)} cells differ"
        assert live[f"{layer}_origin"][-1] == pytest.approx(last[layer].origin_xyz[:2], abs=1e-12)
    assert np.count_nonzero(live["costmap_data"][-1] == 100) > 5
