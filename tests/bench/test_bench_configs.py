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
