"""Long runs stay bounded: the MCAP ``/hazards/path``, the health record of unhealthy stretches."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from monohazard.errors import ConfigError
from monohazard.fusion.pipeline import MAX_UNHEALTHY_RANGES, FrameResult, HealthCounts
from monohazard.io.mcap_output import McapHazardWriter


def _paths(mcap: Path) -> list[Any]:
    from rosbags.highlevel import AnyReader

    with AnyReader([mcap.parent]) as reader:
        conns = [c for c in reader.connections if c.topic == "/hazards/path"]
        return [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages(connections=conns)]


def test_path_is_written_every_n_frames_and_holds_the_last_poses(tmp_path: Path) -> None:
    occ = {k: np.zeros((4, 5), np.int8) for k in ("dropoff", "overhang", "costmap")}
    w = McapHazardWriter(tmp_path / "bag" / "h.mcap", path_every=3, path_max_poses=4, bag_metadata=True)
    for k in range(10):
        pose = np.eye(4)
        pose[0, 3] = 0.1 * k
        w.write_frame(1.0 + 0.1 * k, occ, 0.05, (0.0, 0.0), pose)
    w.close()
    paths = _paths(tmp_path / "bag" / "h.mcap")
    assert len(paths) == 4  # frames 0, 3, 6, 9
    assert [len(p.poses) for p in paths] == [1, 4, 4, 4]
    xs = [p.pose.position.x for p in paths[-1].poses]
    np.testing.assert_allclose(xs, [0.6, 0.7, 0.8, 0.9])


@pytest.mark.parametrize(
    ("kw", "name"), [({"path_every": 0}, "path_every"), ({"path_max_poses": -1}, "path_max_poses")]
)
def test_path_settings_are_checked(tmp_path: Path, kw: dict[str, int], name: str) -> None:
    with pytest.raises(ConfigError, match=rf"--mcap: {name}: expected an integer >= 1"):
        McapHazardWriter(tmp_path / "h.mcap", **kw)  # type: ignore[arg-type]
    assert not (tmp_path / "h.mcap").exists()


@pytest.mark.parametrize("flag", ["--path-every", "--path-max-poses", "--overlay-every"])
def test_cli_refuses_non_positive_path_options(flag: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from monohazard.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["run", str(tmp_path), "--out", str(tmp_path / "o"), flag, "0"])
    assert exc.value.code == 2
    assert "expected a whole number >= 1, got 0" in capsys.readouterr().err


def _res(index: int, healthy: bool) -> FrameResult:
    return FrameResult(index, index / 15.0, None, np.eye(4), [], pose_vouched=healthy)


def test_unhealthy_ranges_are_bounded() -> None:
    """Every other frame unhealthy over 10,000 frames: the record keeps the latest stretches and counts all."""
    h = HealthCounts()
    for k in range(10_000):
        h.add(_res(k, healthy=k % 2 == 0))
    assert h.unhealthy_frames == 5000 and h.unhealthy_stretches == 5000
    assert len(h.unhealthy_ranges) == MAX_UNHEALTHY_RANGES
    assert (
        h.unhealthy_ranges[-1] == [9999, 9999] and h.unhealthy_ranges[0] == [10_000 - 2 * MAX_UNHEALTHY_RANGES + 1] * 2
    )


def test_unhealthy_ranges_merge_consecutive_frames() -> None:
    h = HealthCounts()
    for k in range(20):
        h.add(_res(k, healthy=k not in (3, 4, 5, 9)))
    assert h.unhealthy_ranges == [[3, 5], [9, 9]] and h.unhealthy_stretches == 2
