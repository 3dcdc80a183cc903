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
            {"version": 1, "grid": {"free_margin": -0.1}},
            r"grid\.free_margin: Input should be greater than or equal to 0 \(got -0.1\)",
        ),
        (
            {"version": 1, "cues": [{"name": "nope"}]},
            r"cues\[0\]\.name: unknown cue 'nope'; known cues: .*depth_oracle",
        ),
        (
            {"version": 1, "cues": [{"cue": "depth_oracle", "params": {"stride": 0}}]},
            r"cues\[0\]\.params\.stride: Input should be greater than or equal to 1 \(got 0\)",
        ),
        (
            {"version": 1, "cues": [{"cue": "depth_oracle", "params": {"evidence": {"floor_llr": 1}}}]},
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

    with pytest.raises(UnknownCueError, match=r"unknown cue 'x'; known cues: .*good_cue"):
        reg.get("x")


def test_default_registry_has_builtins() -> None:
    assert "depth_oracle" in default_registry().names()


@pytest.fixture()
def broken_plugin(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """An installed distribution whose cue entry point fails to import."""
    site = tmp_path / "site"
    dist = site / "broken_cue_plugin-0.1.dist-info"
    dist.mkdir(parents=True)
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-cue-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[monohazard.cues]\nbroken_cue = broken_cue_mod:BrokenCue\n")
    (site / "broken_cue_mod.py").write_text("raise ImportError('needs libfoo, which is not installed')\n")
    monkeypatch.syspath_prepend(str(site))
    return "broken_cue"


def test_a_broken_plugin_only_breaks_configs_that_name_it(
    broken_plugin: str, synthetic_sequence: Path, tmp_path: Path
) -> None:
    reg = CueRegistry()
    assert broken_plugin in reg.names()  # advertised, not imported
    loaded = parse_config({"version": 1, "cues": [{"cue": "depth_oracle"}]}, tmp_path / "ok.yaml", registry=reg)
    from monohazard.fusion.pipeline import HazardPipeline
    from monohazard.io.sequence import Sequence

    seq = Sequence(synthetic_sequence)
    cam, mnt = seq.camera(), seq.mounting()
    assert cam is not None and mnt is not None
    pipe = HazardPipeline(loaded, cam, mnt, registry=reg)
    assert pipe.process(next(iter(seq.frames(with_depth=True, stop=1)))).cues_run == ["depth_oracle"]
    with pytest.raises(
        ConfigError, match=r"bad\.yaml: cues\[0\]\.cue: cue plugin .*broken_cue.* failed to import: needs libfoo"
    ):
        parse_config({"version": 1, "cues": [{"cue": broken_plugin}]}, tmp_path / "bad.yaml", registry=reg)
    failed = CueRegistry().load_entry_points()
    assert [e.plugin.name for e in failed if hasattr(e.plugin, "name")] == [broken_plugin]


def test_cues_listing_survives_a_broken_plugin(broken_plugin: str, capsys: pytest.CaptureFixture[str]) -> None:
    from monohazard.cli import main

    assert main(["cues"]) == 0
    out = capsys.readouterr().out
    assert f"{broken_plugin}  (broken plugin:" in out and "depth_oracle  (" in out


def test_only_named_cues_are_imported(tmp_path: Path) -> None:
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from monohazard.config import parse_config\n"
        "parse_config({'version': 1, 'cues': [{'cue': 'depth_oracle'}]})\n"
        "print(sorted(m for m in sys.modules if m.startswith('monohazard.cues.')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True).stdout
    loaded = eval(out)
    assert "monohazard.cues.depth_oracle" in loaded
    for other in ("plane_sweep", "flow_discontinuity", "box_model", "cnn_depth", "expected_flow"):
        assert f"monohazard.cues.{other}" not in loaded


def test_cue_config_type_is_inferred_and_checked() -> None:
    assert _GoodCue.Config is _GoodConfig

    class Typed(Cue[_GoodConfig]):
        name = "typed_cue"

        def observe(self, ctx: FrameContext) -> CueObservation | None:
            return None

    assert Typed.Config is _GoodConfig
    with pytest.raises(TypeError, match=r"Typed: expected _GoodConfig, got CueConfig"):
        Typed(CueConfig(), None)  # type: ignore[arg-type]
