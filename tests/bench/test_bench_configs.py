"""configs/bench/ mirrors configs/default.yaml where a bench configuration says it does."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from monohazard.config import load_config

ROOT = Path(__file__).resolve().parents[2]


def _enabled_cues(path: Path) -> list[dict[str, Any]]:
    cfg = load_config(path).config
    return [e.model_dump(mode="json", exclude={"name"}) for e in cfg.cues if e.enabled]


def test_fused_vo_runs_the_default_cues_with_visual_odometry() -> None:
    default = _enabled_cues(ROOT / "configs" / "default.yaml")
    vo = _enabled_cues(ROOT / "configs" / "bench" / "fused_vo.yaml")
    assert vo == default, "configs/bench/fused_vo.yaml: copy the cues block of configs/default.yaml"
    kinds = [s.kind for s in load_config(ROOT / "configs" / "bench" / "fused_vo.yaml").config.odometry.sources]
    assert kinds == ["vo"]


def test_fused_vo_direct_differs_from_fused_vo_by_the_direct_alignment_only() -> None:
    bench = ROOT / "configs" / "bench"
    direct = bench / "fused_vo_direct.yaml"
    assert _enabled_cues(direct) == _enabled_cues(bench / "fused_vo.yaml"), (
        "configs/bench/fused_vo_direct.yaml: copy the cues block of configs/bench/fused_vo.yaml"
    )
    sources = load_config(direct).config.odometry.sources
    assert [s.kind for s in sources] == ["vo"]
    assert sources[0].model_dump()["direct"]["enabled"] is True
