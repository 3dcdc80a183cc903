"""Done-when of issue 13: a scene written as ROS 1 bag, ROS 2 db3 and ROS 2 MCAP (with tf and
odometry) runs through ``monohazard run`` and the OccupancyGrid messages it writes, read
back with rosbags, equal those of the folder run of the same frames (and its map files)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from monohazard.cli import main
from monohazard.io.maps import read_occupancy_map
from tests.io.bagwriter import write_bag

CONFIG = "version: 1\ncues:\n  - cue: depth_oracle\n    params: {stride: 2}\n"


def grids(mcap: Path) -> dict[str, list[tuple[int, Any]]]:
    """Topic -> [(log time ns, OccupancyGrid)] read back with rosbags."""
    from rosbags.highlevel import AnyReader

    out: dict[str, list[tuple[int, Any]]] = {}
    with AnyReader([mcap]) as reader:
        conns = [c for c in reader.connections if c.msgtype == "nav_msgs/msg/OccupancyGrid"]
        for conn, t, raw in reader.messages(connections=conns):
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


def run(input_path: Path, out: Path, cfg: Path, *extra: str) -> Path:
    assert main(["run", str(input_path), "--out", str(out), "--config", str(cfg), "--quiet", "--mcap", *extra]) == 0
    return out


@pytest.fixture(scope="module")
def folder_run(synthetic_sequence: Path, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("rt")
    cfg = d / "c.yaml"
    cfg.write_text(CONFIG)
    return run(synthetic_sequence, d / "folder", cfg), cfg


@pytest.mark.parametrize(("kind", "odom"), [("ros1", "topic"), ("db3", "topic"), ("mcap", "tf")])
def test_bag_run_equals_folder_run(
    kind: str, odom: str, synthetic_sequence: Path, folder_run: tuple[Path, Path], tmp_path: Path
) -> None:
    ref_dir, cfg = folder_run
    bag = write_bag(synthetic_sequence, tmp_path / ("scene.bag" if kind == "ros1" else "scene"), kind, odom=odom)
    out = run(bag, tmp_path / "out", cfg)
    ref, got = grids(ref_dir / "hazards"), grids(out / "hazards")
    assert set(got) == {"/hazards/dropoff", "/hazards/overhang", "/hazards/costmap"} == set(ref)
    for topic, ref_msgs in ref.items():
        assert len(got[topic]) == len(ref_msgs) == 12
        for (t_ref, a), (t_got, b) in zip(ref_msgs, got[topic], strict=True):
            assert t_ref == t_got
            assert (a.header.stamp.sec, a.header.stamp.nanosec) == (b.header.stamp.sec, b.header.stamp.nanosec)
            assert a.header.frame_id == b.header.frame_id == "odom"
            assert (a.info.width, a.info.height) == (b.info.width, b.info.height)
            assert a.info.resolution == pytest.approx(b.info.resolution)
            assert a.info.origin.position.x == pytest.approx(b.info.origin.position.x)
            np.testing.assert_array_equal(a.data, b.data)
    # the last message of each class is the map file of the folder run
    for name in ("dropoff", "overhang", "costmap"):
        occ, _, _ = read_occupancy_map(ref_dir / "maps" / f"{name}.yaml")
        last = got[f"/hazards/{name}"][-1][1]
        np.testing.assert_array_equal(np.asarray(last.data).reshape(last.info.height, last.info.width), occ)
    assert np.count_nonzero(np.asarray(got["/hazards/dropoff"][-1][1].data) == 100) > 20
    doc = json.loads((out / "run.json").read_text())
    assert doc["input_format"] == ("ros1" if kind == "ros1" else "ros2")
    assert doc["mounting_source"] == "input (tf)"
    assert doc["warnings"] == []


def test_path_tf_and_overlay_messages(synthetic_sequence: Path, folder_run: tuple[Path, Path], tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    _, cfg = folder_run
    out = run(synthetic_sequence, tmp_path / "o", cfg, "--overlay", "--overlay-every", "6")
    with AnyReader([out / "hazards"]) as reader:
        counts = {t: i.msgcount for t, i in reader.topics.items()}
        path = None
        for conn, _, raw in reader.messages(connections=[c for c in reader.connections if c.topic == "/hazards/path"]):
            path = reader.deserialize(raw, conn.msgtype)
    assert counts["/hazards/path"] == 12 and counts["/tf"] == 12
    assert counts["/hazards/overlay/compressed"] == 2
    assert path is not None and len(path.poses) == 12
    assert path.poses[-1].pose.position.x == pytest.approx(0.5 * 1.1, abs=1e-6)  # 0.5 m/s for 1.1 s
    assert (out / "maps" / "hazards.png").exists()
    assert sorted(p.name for p in (out / "overlay").iterdir()) == ["000000.jpg", "000006.jpg"]


def test_truncated_mcap_keeps_finished_frames(tmp_path: Path) -> None:
    """A killed run (no summary written) still leaves every flushed frame readable."""
    from mcap.stream_reader import StreamReader

    from monohazard.io.mcap_output import McapHazardWriter

    occ = {k: np.zeros((4, 5), np.int8) for k in ("dropoff", "overhang", "costmap")}
    w = McapHazardWriter(tmp_path / "h.mcap")
    for k in range(3):
        w.write_frame(0.1 * k, occ, 0.05, (0.0, 0.0), np.eye(4))
    data = (tmp_path / "h.mcap").read_bytes()  # as a kill would leave it: no footer yet
    w.close()
    import io

    from mcap.records import Message

    n = 0
    try:
        for rec in StreamReader(io.BytesIO(data), skip_magic=False).records:
            n += isinstance(rec, Message)
    except Exception:  # the stream ends mid-file: everything before is intact
        pass
    assert n == 3 * 5  # 3 grids + tf + path per frame


def test_run_stopped_half_way_leaves_a_valid_bag(
    synthetic_sequence: Path, folder_run: tuple[Path, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An unexpected error on frame 5: the MCAP bag is closed with every finished frame."""
    from monohazard.fusion.pipeline import HazardPipeline

    _, cfg = folder_run
    real = HazardPipeline.process

    def failing(self: HazardPipeline, frame: Any) -> Any:
        if frame.index == 5:
            raise RuntimeError("simulated crash")
        return real(self, frame)

    monkeypatch.setattr(HazardPipeline, "process", failing)
    out = tmp_path / "o"
    with pytest.raises(RuntimeError, match="simulated crash"):
        main(["run", str(synthetic_sequence), "--out", str(out), "--config", str(cfg), "--quiet", "--mcap"])
    got = grids(out / "hazards")  # the bag folder opens: metadata.yaml and the MCAP summary were written
    assert [len(v) for v in got.values()] == [5, 5, 5]
    assert json.loads((out / "run.json").read_text())["ended"].startswith("error")
