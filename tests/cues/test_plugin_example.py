"""The docs/PLUGINS.md example, installed as a real distribution and found through its entry point."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from monohazard.config import parse_config
from monohazard.cues.registry import CueRegistry

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "monohazard-curb-cue"


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(EXAMPLE)], check=True)
    return target


def test_example_is_short() -> None:
    assert len((EXAMPLE / "src" / "curb_cue" / "__init__.py").read_text().splitlines()) < 50


def test_entry_point_plugin_registers_and_runs(installed: Path, synthetic_sequence: Path, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(installed))
    reg = CueRegistry()
    reg.load_builtins()
    reg.load_entry_points()
    assert "dark_floor" in reg.names()
    loaded = parse_config({"version": 1, "cues": [{"cue": "dark_floor", "params": {"threshold": 30}}]},
                          tmp_path / "c.yaml", registry=reg)
    assert CueRegistry().get("dark_floor").Config.__name__ == "DarkFloorConfig"  # loaded by name, lazily
    from monohazard.fusion.pipeline import HazardPipeline
    from monohazard.io.sequence import Sequence

    seq = Sequence(synthetic_sequence)
    cam = seq.camera()
    mnt = seq.mounting()
    assert cam is not None and mnt is not None
    pipe = HazardPipeline(loaded, cam, mnt, registry=reg)
    for frame in seq.frames(stop=3):
        res = pipe.process(frame)
        assert res.cues_run == ["dark_floor"]
    assert pipe.grid.observed[next(iter(pipe.grid.observed))].any()
