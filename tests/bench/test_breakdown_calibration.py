"""Per-factor breakdown, reliability / ECE and the weight fit of `monohazard calibrate`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monohazard.bench.breakdown import breakdown, factor_value, format_breakdown, worst_factors
from monohazard.bench.calibration import calibrated_config, fit_weights, reliability
from monohazard.bench.run import ConfigResult
from monohazard.bench.score import ClassScore, SceneScore
from monohazard.cli import main


def _scene(name: str, recall: float, floor: str, height: float) -> SceneScore:
    s = SceneScore(scene=name, factors={"floor": floor, "camera_height": height, "hazard": "stairs"})
    s.dropoff = ClassScore(recall=recall, precision=1.0, positives=100, lethal=int(100 * recall))
    return s


def test_factor_bins() -> None:
    assert factor_value({"camera_height": 0.61}, "camera_height") == "0.6-0.9"
    assert factor_value({"camera_height": 1.5}, "camera_height") == "1.2-1.5"
    assert factor_value({"fps": 15.0}, "fps") == "15"
    assert factor_value({}, "fps") is None
    assert factor_value({"approach_m": 3.1}, "approach_m") == "2.5-4"
    assert factor_value({"approach_m": 0.4}, "approach_m") == "0-1"


def test_breakdown_pools_per_value() -> None:
    r = ConfigResult(name="x")
    r.scenes = [_scene("a", 1.0, "tiles", 0.7), _scene("b", 0.5, "tiles", 1.3), _scene("c", 0.0, "carpet", 1.3)]
    rows = breakdown([r], ("floor", "camera_height"))
    got = {(row.factor, row.value): row.result.micro("dropoff")[0] for row in rows}
    assert got[("floor", "tiles")] == pytest.approx(0.75)
    assert got[("floor", "carpet")] == pytest.approx(0.0)
    assert got[("camera_height", "1.2-1.5")] == pytest.approx(0.25)
    assert "| x | floor | carpet | 1 |" in format_breakdown(rows)
    assert worst_factors(rows, "x", min_scenes=1, n=1)[0].startswith("drop R 0.00 at floor=carpet")


def test_ece_of_calibrated_and_overconfident_maps() -> None:
    rng = np.random.default_rng(0)
    L = rng.normal(0.0, 2.0, 200_000)
    y = rng.random(L.size) < 1.0 / (1.0 + np.exp(-L))
    good = reliability(L, y)
    bad = reliability(4.0 * L, y)  # overconfident
    assert good["ece"] < 0.01 < 0.05 < bad["ece"]
    assert good["coverage"] == 1.0 and len(good["bins"]) == 10
    assert reliability(np.zeros(10), np.zeros(10, bool))["ece"] is None  # no evidence, no ECE


def test_fit_weights_recovers_the_scale() -> None:
    rng = np.random.default_rng(1)
    n = 60_000
    L1 = rng.normal(0.0, 1.5, n)
    L2 = rng.normal(0.0, 1.5, n)  # evidence unrelated to the labels
    y = rng.random(n) < 1.0 / (1.0 + np.exp(-2.0 * L1))
    idx = np.arange(n)

    def res(name: str, L: np.ndarray) -> ConfigResult:
        r = ConfigResult(name=name)
        r.cells = {
            "dropoff": [("s0", idx, L.astype(np.float32), y)],
            "overhang": [("s0", idx, np.zeros(n, np.float32), y)],
        }
        return r

    w = fit_weights({"good": res("good", L1), "noise": res("noise", L2)})
    assert w["good"]["dropoff"] == pytest.approx(2.0, abs=0.1)
    assert w["noise"]["dropoff"] < 0.1
    assert "overhang" not in w["good"]  # no evidence: weight left as configured


def test_calibrated_config_keeps_params(tmp_path: Path) -> None:
    base = tmp_path / "fused.yaml"
    base.write_text(
        "version: 1\nodometry: {sources: [{kind: external}]}\ncues:\n"
        "  - {cue: plane_sweep, weight: {dropoff: 1.0, overhang: 0.0}}\n"
        "  - {name: box_model, params: {every_n_frames: 15}}\n"
    )
    text = calibrated_config(base, {"plane_sweep": {"dropoff": 0.7}}, "# fitted on train\n")
    import yaml

    doc = yaml.safe_load(text)
    assert text.startswith("# fitted on train")
    assert doc["cues"][0]["weight"] == {"dropoff": 0.7, "overhang": 0.0}
    assert doc["cues"][1] == {"name": "box_model", "params": {"every_n_frames": 15}}  # old key still read


@pytest.mark.parametrize("split", ["validation", "validation_v1"])
def test_calibrate_refuses_the_validation_split(capsys: pytest.CaptureFixture[str], split: str) -> None:
    assert main(["calibrate", "--suite", split]) == 1
    assert f"calibrating on '{split}' would tune on a reported split" in capsys.readouterr().err


def test_variant_table_pairs_the_same_scenes_and_is_empty_without_variants() -> None:
    from monohazard.bench.breakdown import variant_table
    from monohazard.bench.run import ConfigResult
    from monohazard.bench.score import ClassScore, SceneScore

    def sc(base: str, fps: float, hit: int) -> SceneScore:
        s = SceneScore(
            scene=f"{base}_fps{fps:g}", dropoff=ClassScore(recall=hit / 10, precision=1.0, positives=10, lethal=hit)
        )
        s.factors = {"fps": fps, "scene": base}
        return s

    paired = ConfigResult(
        name="c", scenes=[sc("a", 10.0, 8), sc("a", 30.0, 2), sc("b", 10.0, 6), sc("b", 30.0, 4), sc("x", 10.0, 10)]
    )
    text = variant_table([paired])
    assert "| c | a | 0.80 | 0.20 | 0.60 |" in text and "| c | x |" not in text  # x has no 30 fps run
    assert "| c | **pooled, 2 scenes** | **0.70** (P 1.00) | **0.30** (P 1.00) | **0.40** |" in text
    unpaired = ConfigResult(name="c", scenes=[sc("a", 10.0, 8), sc("b", 30.0, 2)])
    assert variant_table([unpaired]) == ""
