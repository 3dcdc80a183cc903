"""Smoke tests of `monohazard bench` and `monohazard demo` on tiny real renders."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from monohazard.cli import main


@pytest.fixture()
def tiny_suite(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> Path:
    import monohazard.sim.suites as suites

    monkeypatch.setitem(suites.SUITES, "tiny", [("stairs", 1)])
    monkeypatch.setitem(suites.SUITE_RENDER, "tiny", {"n_frames": 6, "width": 160, "height": 120})
    monkeypatch.setenv("MONOHAZARD_CACHE", str(tmp_path / "cache"))
    return tmp_path


def test_bench_prints_table_and_json(tiny_suite: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tiny_suite / "bench"
    assert main(["bench", "--suite", "tiny", "--configs", "oracle", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| configuration |" in text and "| oracle |" in text
    res = json.loads((out / "results.json").read_text())
    assert res[0]["name"] == "oracle" and res[0]["frames"] == 6
    assert res[0]["cpu_fps"] > 0 and set(res[0]["cpu_ms_per_frame"]) == set(res[0]["ms_per_frame"])
    assert "| fps from CPU time (1 core) | fps wall clock | CPU ms/frame by stage |" in text
    assert res[0]["scenes"][0]["scene"] == "stairs_1"
    assert res[0]["scenes"][0]["factors"]["hazard"] == "stairs"
    assert (out / "calibration.json").exists() and (out / "calibration" / "oracle.png").stat().st_size > 0
    assert "drop ECE" in text


def test_bench_unknown_suite_is_one_line_error(tiny_suite: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "--suite", "nope", "--configs", "oracle", "--out", str(tiny_suite / "b")]) == 1
    assert "unknown suite 'nope'" in capsys.readouterr().err


def test_demo_writes_maps_video_and_summary(tiny_suite: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tiny_suite / "demo"
    assert main(["demo", "--out", str(out), "--frames", "4"]) == 0
    assert (out / "overlay.mp4").stat().st_size > 0
    assert (out / "final_map.png").exists() and (out / "run" / "maps" / "costmap.yaml").exists()
    assert "drop edges first detected" in capsys.readouterr().out


def test_bench_accepts_a_config_path(tiny_suite: Path) -> None:
    import shutil

    cfg = tiny_suite / "elsewhere" / "my_oracle.yaml"
    cfg.parent.mkdir()
    shutil.copy(Path(__file__).resolve().parents[2] / "configs" / "bench" / "oracle.yaml", cfg)
    out = tiny_suite / "bench"
    assert main(["bench", "--suite", "tiny", "--configs", str(cfg), "--out", str(out)]) == 0
    assert json.loads((out / "results.json").read_text())[0]["name"] == "my_oracle"
    assert (out / "my_oracle" / "stairs_1" / "final.npz").exists()


def test_bench_rerun_reuses_stored_scores(tiny_suite: Path) -> None:
    out = tiny_suite / "bench"
    assert main(["bench", "--suite", "tiny", "--configs", "oracle", "--out", str(out)]) == 0
    first = json.loads((out / "results.json").read_text())
    stored = out / "oracle" / "stairs_1" / "score.json"
    mtime = stored.stat().st_mtime_ns
    (out / "oracle" / "stairs_1" / "final.npz").unlink()  # not needed when the score is stored
    assert main(["bench", "--suite", "tiny", "--configs", "oracle", "--out", str(out)]) == 0
    assert stored.stat().st_mtime_ns == mtime
    again = json.loads((out / "results.json").read_text())
    assert again[0]["dropoff"] == first[0]["dropoff"] and again[0]["scenes"] == first[0]["scenes"]


def test_interrupted_run_is_not_stored_as_a_score(tiny_suite: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A run ended by SIGTERM writes partial maps; the bench must not score and cache them."""
    import signal

    import monohazard.bench.run as bench_run
    from monohazard.sim.suites import ensure_suite

    real = bench_run.run_sequence

    def interrupted(*args: object, **kw: object) -> object:
        summary = real(*args, **kw)  # type: ignore[arg-type]
        summary.exit_signal = int(signal.SIGTERM)
        return summary

    monkeypatch.setattr(bench_run, "run_sequence", interrupted)
    scene = ensure_suite("tiny", tiny_suite / "cache")[0]
    out = tiny_suite / "bench"
    cfg = str(bench_run.BENCH_CONFIGS / "oracle.yaml")
    with pytest.raises(bench_run.BenchInterruptedError, match=r"stairs_1_\w+: run interrupted by signal 15"):
        bench_run._score_scene(scene, "stairs_1", [("oracle", cfg)], out, 1)
    assert not (out / "oracle" / "stairs_1" / "score.json").exists()


def _refusing_gate(first_refused: int) -> type:
    """An input gate that refuses every frame from ``first_refused`` on (like a dark room)."""
    from monohazard.io.validate import FrameRejectedError, ImageQualityGate

    class Refusing(ImageQualityGate):
        def check(self, index: int, gray: object, source: object, depth: object = None) -> None:  # type: ignore[override]
            if index >= first_refused:
                raise FrameRejectedError(str(source), index, "image too dark (test)")
            super().check(index, gray, source, depth)  # type: ignore[arg-type]

    return Refusing


def test_refused_frames_still_count_as_observed(tiny_suite: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Frames the run refused shrink nothing: their cells are observed, their hazards missed.

    A run that refused every frame is scored (every positive a miss), not dropped as an error.
    """
    import monohazard.bench.run as bench_run
    import monohazard.fusion.runner as runner
    import monohazard.sim.suites as suites

    # 8 frames 0.35 m apart: the drive comes within 4 m of the stairs
    monkeypatch.setitem(suites.SUITE_RENDER, "tiny", {"n_frames": 8, "fps": 2.0, "width": 160, "height": 120})
    scene = suites.ensure_suite("tiny", tiny_suite / "cache")[0]
    cfg = str(bench_run.BENCH_CONFIGS / "oracle.yaml")
    full = bench_run._score_scene(scene, "stairs_1", [("oracle", cfg)], tiny_suite / "full", 1)[0][1]
    assert not isinstance(full, str) and full.dropoff.positives > 0 and full.frames_refused == 0
    monkeypatch.setattr(runner, "ImageQualityGate", _refusing_gate(2))
    part = bench_run._score_scene(scene, "stairs_1", [("oracle", cfg)], tiny_suite / "part", 1)[0][1]
    assert not isinstance(part, str)
    assert (part.frames_processed, part.frames_refused) == (2, 6)
    assert part.dropoff.positives == full.dropoff.positives
    assert part.free_observed == full.free_observed
    monkeypatch.setattr(runner, "ImageQualityGate", _refusing_gate(0))
    none = bench_run._score_scene(scene, "stairs_1", [("oracle", cfg)], tiny_suite / "none", 1)[0][1]
    assert not isinstance(none, str), none
    assert (none.frames_processed, none.frames_refused) == (0, 8)
    assert none.dropoff.positives == full.dropoff.positives and none.dropoff.recall == 0.0
    assert none.dropoff.lethal == 0


def test_stored_score_key_names_the_scorer_version(tiny_suite: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A score stored by another scorer version is not reused."""
    import monohazard.bench.run as bench_run

    cfg = bench_run.BENCH_CONFIGS / "oracle.yaml"
    scene = tiny_suite / "scene_abc"
    key = bench_run._score_key(scene, cfg)
    monkeypatch.setattr(bench_run, "SCORER_VERSION", bench_run.SCORER_VERSION + 1)
    assert bench_run._score_key(scene, cfg) != key


def test_bench_fps_variants_score_the_same_scene_per_frame_rate(
    tiny_suite: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tiny_suite / "bench"
    assert main(["bench", "--suite", "tiny", "--configs", "oracle", "--fps", "2", "4", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "Drop-off recall per frame rate, same scenes (suite tiny):" in text
    assert "| configuration | scene | drop R at fps 2 | drop R at fps 4 | spread |" in text
    assert "| oracle | stairs_1 |" in text and "| oracle | **pooled, 1 scenes** |" in text
    scenes = json.loads((out / "results.json").read_text())[0]["scenes"]
    assert [(s["scene"], s["factors"]["fps"], s["factors"]["scene"]) for s in scenes] == [
        ("stairs_1_fps2", 2.0, "stairs_1"),
        ("stairs_1_fps4", 4.0, "stairs_1"),
    ]
    assert main(["bench", "--suite", "tiny", "--configs", "oracle", "--fps", "0", "--out", str(out)]) == 1
    assert "--fps: expected frame rates > 0 Hz, got [0.0]" in capsys.readouterr().err


def test_bench_table_fps_comes_from_cpu_time_and_wall_clock_is_labelled() -> None:
    """Under load the wall clock counts time spent waiting for a core; the fps column must not."""
    from monohazard.bench.run import ConfigResult, _fps, format_table
    from monohazard.bench.score import SceneScore

    r = ConfigResult(name="cfg", scenes=[SceneScore(scene="s")], frames=10)
    r.ms_per_frame = {"cue:a": 30.0, "grid": 10.0, "output": 100.0}  # waited for a core
    r.cpu_ms_per_frame = {"cue:a": 7.5, "grid": 2.5, "output": 5.0}
    r.fps, r.cpu_fps = _fps(r.ms_per_frame), _fps(r.cpu_ms_per_frame)
    row = format_table([r]).splitlines()[2]
    assert "| 100.0 | 25.0 | cue:a 7.5, output 5.0, grid 2.5 |" in row
