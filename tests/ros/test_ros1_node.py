"""`monohazard ros` against a real ROS 1 master: a rendered scene in, the three grids out.

roscore runs on loopback on a free port; the node and a lockstep test player
(tests/ros/player.py) are separate processes. Lockstep publishing (the next frame only after
the node's grids of the previous one) makes the live run process exactly the frames of the
offline run, so the grids are compared cell for cell, on every frame.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import yaml

from monohazard.config import default_config_path, load_config
from monohazard.costmap import probability_to_occupancy
from monohazard.fusion.runner import run_sequence
from monohazard.grids.logodds import sigmoid
from monohazard.io.maps import read_pgm
from tests.ros.conftest import HEIGHT, N_FRAMES, PITCH_DEG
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
    """The default config (every default cue), writing every frame's grid in the offline run."""
    doc = yaml.safe_load(default_config_path().read_text())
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


def _play(roscore: RosCore, scene: Path, config_file: Path, out: Path, pose_via: str) -> dict[str, np.ndarray]:
    """Start the node, play the scene through it, stop it; returns the player's recording."""
    node_log = out / f"node_{pose_via}.log"
    node_cmd = [
        sys.executable, "-m", "monohazard", "ros", "--config", str(config_file),
        "image:=/camera/image_raw", "camera_info:=/camera/camera_info",
        f"_pose_source:={pose_via}",
        # mounting from parameters (the offline run reads the scene's mounting.yaml)
        "_mounting/auto:=false", f"_mounting/height:={HEIGHT}", f"_mounting/pitch_deg:={PITCH_DEG}",
        "_queue_size:=50",
    ]  # fmt: skip
    with node_log.open("wb") as fh:
        node = subprocess.Popen(
            node_cmd, cwd=REPO, env=roscore.env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True
        )
    try:
        rec = out / f"grids_{pose_via}.npz"
        player = subprocess.run(
            [sys.executable, "-m", "tests.ros.player", "--seq", str(scene), "--out", str(rec), "--pose-via", pose_via],
            cwd=REPO,
            env=roscore.env,
            capture_output=True,
            timeout=120,
        )
        node_tail = node_log.read_text()[-3000:]
        assert player.returncode == 0, f"player: {player.stderr.decode()[-2000:]}\nnode: {node_tail}"
    finally:
        rc = stop_process(node, 15.0)
    text = node_log.read_text()
    assert rc == 0, f"node exited with {rc}: {text[-3000:]}"
    assert f"{N_FRAMES} of {N_FRAMES} images processed" in text and "0 without a pose" in text, text[-3000:]
    return dict(np.load(rec))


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
            expected = probability_to_occupancy(sigmoid(f[f"{h}_logodds"]), f[f"{h}_observed"])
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
