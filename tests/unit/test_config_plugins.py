"""Configuration validation and the cue plugin registry."""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import pytest

from monohazard.config import load_config, parse_config
from monohazard.cues.base import Cue, CueConfig, CueObservation, FrameContext
from monohazard.cues.errors import PluginError, UnknownCueError
from monohazard.cues.registry import CueRegistry, default_registry
from monohazard.errors import ConfigError

REPO = Path(__file__).resolve().parents[2]


def test_shipped_configs_load() -> None:
    for name in ("default.yaml", "vulcan.yaml"):
        loaded = load_config(REPO / "configs" / name)
        assert loaded.config.version == 1
        assert len(loaded.cue_configs) == len(loaded.config.cues)


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"cues": []}, r"version: field required"),
        ({"version": 2}, r"version: expected 1, got 2"),
        (
            {"version": 1, "grid": {"resolution": -1}},
            r"grid\.resolution: Input should be greater than 0.005 \(got -1\)",
        ),
        ({"version": 1, "grid": {"resolutoin": 0.1}}, r"grid\.resolutoin: Extra inputs are not permitted"),
        (
            {"version": 1, "cues": [{"name": "nope"}]},
            r"cues\[0\]\.name: unknown cue 'nope'; known cues: .*depth_oracle",
        ),
        (
            {"version": 1, "cues": [{"name": "depth_oracle", "params": {"stride": 0}}]},
            r"cues\[0\]\.params\.stride: Input should be greater than or equal to 1 \(got 0\)",
        ),
        (
            {"version": 1, "cues": [{"name": "depth_oracle", "params": {"evidence": {"floor_llr": 1}}}]},
            r"cues\[0\]\.params\.evidence\.floor_llr: Input should be less than or equal to 0",
        ),
        ({"version": 1, "hazard": {"band_min": 2.0, "band_max": 1.0}}, r"hazard: Value error, band_max \(1.0\)"),
        ({"version": 1, "odometry": {"sources": [{"kind": "teleport"}]}}, r"odometry\.sources\[0\]"),
    ],
)
def test_config_errors_name_file_field_and_expectation(doc: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=r"^my\.yaml: " + match):
        parse_config(doc, "my.yaml")


def test_config_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"missing\.yaml: cannot read config"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: [1\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml: not valid YAML"):
        load_config(bad)


class _GoodConfig(CueConfig):
    gain: float = 1.0


class _GoodCue(Cue):
    name = "good_cue"
    Config = _GoodConfig

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        return None


def test_registry_validates_at_registration() -> None:
    reg = CueRegistry()
    reg.register(_GoodCue)
    assert reg.get("good_cue") is _GoodCue

    class NoName(_GoodCue):
        name = "Bad Name"

    with pytest.raises(PluginError, match=r"NoName: expected class attribute name matching"):
        reg.register(NoName)

    class LooseConfig(CueConfig):
        model_config: ClassVar = {"extra": "allow"}  # type: ignore[misc]

    class Loose(_GoodCue):
        name = "loose"
        Config = LooseConfig

    with pytest.raises(PluginError, match=r"Loose: Config must forbid unknown fields"):
        reg.register(Loose)

    class Dup(_GoodCue):
        name = "good_cue"

    with pytest.raises(PluginError, match=r"already registered by"):
        reg.register(Dup)

    class Abstract(Cue):
        name = "abstract_cue"
        Config = _GoodConfig

    with pytest.raises(PluginError, match=r"abstract methods not implemented: observe"):
        reg.register(Abstract)

    with pytest.raises(PluginError, match=r"expected a subclass of monohazard.cues.base.Cue"):
        reg.register(int)  # type: ignore[arg-type]

    with pytest.raises(UnknownCueError, match=r"unknown cue 'x'; known cues: good_cue"):
        reg.get("x")


def test_default_registry_has_builtins() -> None:
    assert "depth_oracle" in default_registry().names()
