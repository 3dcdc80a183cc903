"""Slow, issue 13's done-when: a distorted rendered scene, run with its distortion coefficients,
scores within 0.02 of the same scene rendered without distortion (default monocular cues,
ground-truth poses, the benchmark's scoring)."""

from __future__ import annotations

import dataclasses
import importlib.util
import shutil
from pathlib import Path

import pytest
import yaml

if importlib.util.find_spec("mujoco") is None:  # do not import it: the GL backend is chosen first
    pytest.skip("mujoco not installed", allow_module_level=True)

PLUMB_BOB = [-0.25, 0.08, 0.001, -0.0005, 0.0]


@pytest.mark.slow
def test_distorted_rendered_scene_scores_like_undistorted(tmp_path: Path) -> None:
    from monohazard.bench.run import score_run
    from monohazard.config import default_config_path, load_config
    from monohazard.sim.render import render_sequence
    from monohazard.sim.scenes import make_scene

    scene = make_scene("stairs", 1)
    kw = {"texture_dir": tmp_path / "tex"}  # the standard suite's render: 640x480, the whole path
    ideal = render_sequence(scene, tmp_path / "ideal", **kw)  # type: ignore[arg-type]
    dist_scene = dataclasses.replace(scene, effects={"distortion": PLUMB_BOB, "seed": 5})
    distorted = render_sequence(dist_scene, tmp_path / "dist", **kw)  # type: ignore[arg-type]
    info = yaml.safe_load((distorted / "camera_info.yaml").read_text())
    assert info["distortion_coefficients"]["data"][:2] == pytest.approx(PLUMB_BOB[:2])
    ignored = tmp_path / "ignored"
    shutil.copytree(distorted, ignored)
    info["distortion_coefficients"]["data"] = [0.0] * 5
    (ignored / "camera_info.yaml").write_text(yaml.safe_dump(info))
    loaded = load_config(default_config_path())
    scores = {
        name: score_run(d, loaded, tmp_path / f"run_{name}")[0]
        for name, d in (("ideal", ideal), ("with_D", distorted), ("ignored_D", ignored))
    }
    f1 = {k: s.dropoff.f1 for k, s in scores.items()}
    print(
        f"rendered distortion: drop-off F1 {f1}; recall/precision "
        f"{ {k: (s.dropoff.recall, s.dropoff.precision) for k, s in scores.items()} }"
    )
    assert f1["ideal"] is not None and f1["ideal"] > 0.3, f1
    assert f1["with_D"] is not None and abs(f1["with_D"] - f1["ideal"]) <= 0.02, f1
    # ignoring the coefficients costs much more: the test can fail (measured 0.58 vs 0.85)
    assert f1["ignored_D"] is not None and f1["ignored_D"] < f1["ideal"] - 0.1, f1
