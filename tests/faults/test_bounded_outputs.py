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


def test_run_json_lists_of_faulty_frames_stay_bounded() -> None:
    """10,000 skipped frames: run.json keeps the first and last 50 of each list and exact counts."""
    from monohazard.fusion.runner import RunSummary, describe_faults
    from monohazard.io.validate import MAX_LISTED_EACH_END

    s = RunSummary(input="x")
    for k in range(10_000):
        s.skip(k, f"{k}.png: image too dark (mean grey 3.0 < 10)" if k % 2 else f"{k}.png: cannot decode")
    n = MAX_LISTED_EACH_END
    assert s.skipped_count == 10_000 and len(s.skipped) == len(s.skipped_frames) == 2 * n
    assert s.skipped_frames == list(range(n)) + list(range(10_000 - n, 10_000))
    assert s.skipped_kinds == {"undecodable": 5000, "dark": 5000}
    assert "10000 frame(s) skipped (5000 undecodable, 5000 dark)" in describe_faults(s)[0]


def test_gate_event_lists_stay_bounded() -> None:
    from monohazard.io.validate import MAX_LISTED_EACH_END, ImageQualityGate, StampGate

    n = MAX_LISTED_EACH_END
    gate = ImageQualityGate()
    rng = np.random.default_rng(0)
    base = rng.integers(40, 200, (48, 64)).astype(np.uint8)
    for k in range(400):  # brightness alternating x2: an exposure jump on every accepted frame
        gate.check(k, (base // 2 if k % 2 else base).astype(np.uint8), f"{k}.png")
    assert gate.exposure_jump_count == 399 and len(gate.exposure_jumps) == 2 * n
    assert gate.exposure_jumps[:2] == [1, 2] and gate.exposure_jumps[-1] == 399
    stamps = StampGate(max_gap=1.0)
    for k in range(300):
        stamps.check(k, 2.0 * k + (0.5 if k == 150 else 0.0), "rgb.txt")
    assert stamps.gap_count == 299 and len(stamps.gaps) == 2 * n
    assert stamps.longest_gap == pytest.approx(2.5)


def _speeding_pipeline(source: str, frames: set[int]) -> type:
    """A pipeline whose odometry chain stops with SpeedLimitError from ``source`` at ``frames``."""
    from monohazard.fusion.pipeline import HazardPipeline
    from monohazard.odometry.chain import SpeedLimitError

    class Speeding(HazardPipeline):
        def process(self, frame: Any) -> FrameResult:
            if frame.index in frames:
                raise SpeedLimitError(source, 10, [7.0] * 10, 3.0)
            return super().process(frame)

    return Speeding


def test_estimated_motion_over_the_speed_limit_does_not_stop_the_run(
    synthetic_sequence: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A VO that reads 10 steps in a row as too fast is wrong, not the vehicle: the run goes on."""
    import json

    import monohazard.fusion.runner as runner
    from monohazard.config import default_config_path, load_config

    monkeypatch.setattr(runner, "HazardPipeline", _speeding_pipeline("vo", {4}))
    summary = runner.run_sequence(synthetic_sequence, load_config(default_config_path()), tmp_path / "o")
    assert summary.ended == "completed" and summary.frames == 11 and summary.skipped_frames == [4]
    assert summary.speed_limit_stretch_count == 1
    assert "odometry over the speed limit" in summary.skipped_kinds
    doc = json.loads((tmp_path / "o" / "run.json").read_text())
    assert doc["speed_limit_stretches"][0].startswith("frame 4: 10 consecutive steps of odometry source 'vo'")
    assert any("stretch(es) of estimated motion over odometry.max_speed" in f for f in doc["faults"])


def test_measured_poses_over_the_speed_limit_stop_the_run_naming_the_setting(
    synthetic_sequence: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import monohazard.fusion.runner as runner
    from monohazard.config import default_config_path, load_config

    monkeypatch.setattr(runner, "HazardPipeline", _speeding_pipeline("external", {4}))
    match = r"frame 4: odometry\.max_speed: 10 consecutive steps of odometry source 'external'"
    with pytest.raises(ConfigError, match=match):
        runner.run_sequence(synthetic_sequence, load_config(default_config_path()), tmp_path / "o")
