from __future__ import annotations

import argparse
import importlib.util
from collections import Counter
from pathlib import Path

import pytest

from monohazard.errors import ConfigError
from monohazard.sim.cli import add_render_parser
from monohazard.sim.scenes import HAZARD_FREE_KINDS, KINDS
from monohazard.sim.suites import SUITES, cache_key, ensure_scene, suite

needs_mujoco = pytest.mark.skipif(
    importlib.util.find_spec("mujoco") is None, reason="mujoco not installed"
)


def test_suites_content() -> None:
    std = Counter(k for k, _ in SUITES["standard"])
    assert len(SUITES["standard"]) >= 12
    assert (
        2 <= std["stairs"] <= 3
        and std["ledge"] == 2
        and std["table"] == 2
        and std["shelf"] == 2
        and std["mixed"] == 2
    )
    assert sum(std[k] for k in HAZARD_FREE_KINDS) >= 3 and std["cafe"] >= 1
    assert 2 <= len(SUITES["smoke_legacy"]) <= 3 and any(
        k in HAZARD_FREE_KINDS for k, _ in SUITES["smoke_legacy"]
    )
    assert all(k in KINDS for s in SUITES.values() for k, _ in s)
    with pytest.raises(ConfigError, match=r"unknown suite 'huge'.*train, validation, smoke"):
        suite("huge")


def test_cache_key_depends_on_everything() -> None:
    a = cache_key("stairs", 1, {"n_frames": 5})
    assert a == cache_key("stairs", 1, {"n_frames": 5})
    assert (
        len(
            {
                a,
                cache_key("stairs", 2, {"n_frames": 5}),
                cache_key("stairs", 1, {"n_frames": 6}),
                cache_key("ledge", 1, {"n_frames": 5}),
            }
        )
        == 4
    )


@needs_mujoco
def test_ensure_scene_renders_once(tmp_path: Path) -> None:
    kw = {"n_frames": 2, "width": 64, "height": 48}
    p = ensure_scene("open", 1, tmp_path, **kw)
    assert (p / ".complete").exists() and len(list((p / "rgb").iterdir())) == 2
    first = (p / "rgb.txt").stat().st_mtime_ns
    assert ensure_scene("open", 1, tmp_path, **kw) == p
    assert (p / "rgb.txt").stat().st_mtime_ns == first  # reused, not re-rendered
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".")]  # no temp leftovers
    with pytest.raises(ConfigError, match="known kinds"):
        ensure_scene("volcano", 1, tmp_path, **kw)


def _parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(prog="monohazard")
    add_render_parser(root.add_subparsers(dest="command"))
    return root


def test_cli_unknown_kind() -> None:
    args = _parser().parse_args(["render", "volcano", "--out", "x"])
    with pytest.raises(
        ConfigError, match=r"unknown scene kind 'volcano'; known kinds: stairs, ledge, table"
    ):
        args.func(args)


def test_cli_bad_size(tmp_path: Path) -> None:
    args = _parser().parse_args(["render", "open", "--size", "big", "--out", str(tmp_path)])
    with pytest.raises(ConfigError, match="WxH"):
        args.func(args)


@needs_mujoco
def test_cli_render(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "t"
    args = _parser().parse_args(
        [
            "render",
            "table",
            "--seed",
            "3",
            "--out",
            str(out),
            "--frames",
            "2",
            "--size",
            "64x48",
            "--height",
            "0.9",
            "--pitch",
            "4",
        ]
    )
    assert args.func(args) == 0
    assert "wrote 2 frames" in capsys.readouterr().out
    assert (out / "groundtruth.txt").exists() and (out / "ground_truth" / "grid.npz").exists()


@needs_mujoco
@pytest.mark.slow
def test_smoke_suite_full_size(tmp_path: Path) -> None:
    """The CI suite renders at full size with a sub-centimetre depth residual."""
    import json

    from monohazard.sim.suites import ensure_suite

    paths = ensure_suite("smoke", tmp_path, jobs=3)
    assert len(paths) == len(SUITES["smoke"])
    for p in paths:
        res = json.loads((p / "ground_truth" / "depth_residual.json").read_text())
        assert res["ok"] and res["residual"]["p95"] < 0.002
        assert 20 <= len(list((p / "rgb").iterdir())) <= 40  # SUITE_RENDER["smoke"], clamped to the drive


def test_cli_needs_a_kind_or_a_suite() -> None:
    args = _parser().parse_args(["render"])
    with pytest.raises(ConfigError, match="give a scene kind"):
        args.func(args)
    args = _parser().parse_args(["render", "--suite", "huge"])
    with pytest.raises(ConfigError, match="unknown suite 'huge'"):
        args.func(args)


@needs_mujoco
def test_cli_render_suite_reports_cpu_time_and_residuals(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import yaml

    from monohazard.sim import suites

    monkeypatch.setitem(suites.SUITES, "tiny", [("open", 1), ("table", 2)])
    monkeypatch.setitem(suites.SUITE_RENDER, "tiny", {"n_frames": 2, "width": 64, "height": 48})
    args = _parser().parse_args(["render", "--suite", "tiny", "--cache", str(tmp_path)])
    assert args.func(args) == 0
    out = capsys.readouterr().out
    assert "suite tiny: 2 scenes, 4 frames" in out and "every scene ok" in out
    for p in tmp_path.glob("*_*_*"):
        meta = yaml.safe_load((p / "sequence.yaml").read_text())
        assert meta["render_cpu_seconds"] > 0.0


@needs_mujoco
def test_ensure_suite_renders_only_the_first_scenes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from monohazard.sim import suites

    monkeypatch.setitem(suites.SUITES, "tiny", [("open", 1), ("table", 2)])
    monkeypatch.setitem(suites.SUITE_RENDER, "tiny", {"n_frames": 2, "width": 64, "height": 48})
    dirs = suites.ensure_suite("tiny", tmp_path, max_scenes=1)
    assert [d.name.split("_")[0] for d in dirs] == ["open"]
    assert sorted(p.name.split("_")[0] for p in tmp_path.glob("*_*_*")) == ["open"]
