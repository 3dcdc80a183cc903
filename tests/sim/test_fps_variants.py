"""Same-scene frame-rate variants (suite ``train_fps``, ``bench --fps``): only the frame rate changes."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np
import pytest

from monohazard.errors import ConfigError
from monohazard.sim.scenes import make_scene
from monohazard.sim.suites import (
    FPS_SEEDS,
    SUITE_RENDER,
    cache_key,
    cached_scene_dir,
    ensure_scene,
    resolved_render,
    suite_runs,
)

needs_mujoco = pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="mujoco not installed")


def test_train_fps_runs_every_scene_at_each_frame_rate() -> None:
    runs = suite_runs("train_fps")
    assert len(runs) == 3 * len(FPS_SEEDS)
    assert [r.label for r in runs[:3]] == ["random_1000_fps10", "random_1000_fps15", "random_1000_fps30"]
    assert {r.base for r in runs} == {f"random_{s}" for s in FPS_SEEDS}
    assert all(1000 <= r.seed < 1064 for r in runs)  # train only
    assert [r.variant for r in runs[:3]] == [{"fps": 10.0}, {"fps": 15.0}, {"fps": 30.0}]
    assert suite_runs("train", max_scenes=2)[1].label == "random_1001"  # no variants: labels as before
    explicit = suite_runs("smoke", variants=[{"fps": 5.0}])
    assert [r.render for r in explicit] == [{**SUITE_RENDER["smoke"], "fps": 5.0}] * 3


def test_a_variant_changes_only_the_frame_rate_and_the_native_one_reuses_the_train_render() -> None:
    for seed in FPS_SEEDS:
        scene = make_scene("random", seed)
        native = resolved_render(scene, {})
        assert native["fps"] == 15.0  # FPS_SEEDS are 15 fps scenes: their 15 fps run is the train render
        for r in (r for r in suite_runs("train_fps") if r.seed == seed):
            kw = resolved_render(scene, r.render)
            assert {k: v for k, v in kw.items() if k != "fps"} == {k: v for k, v in native.items() if k != "fps"}
            assert kw["fps"] == r.variant["fps"]
            same = cache_key("random", seed, kw) == cache_key("random", seed, native)
            assert same == (r.variant["fps"] == native["fps"])


@needs_mujoco
def test_frame_rate_variants_share_path_and_look(tmp_path: Path) -> None:
    """Two frame rates of one scene: at the stamps both have, the same pose and the same image."""
    slow = ensure_scene("stairs", 1, tmp_path, n_frames=3, fps=2.0, width=96, height=72)
    fast = ensure_scene("stairs", 1, tmp_path, n_frames=5, fps=4.0, width=96, height=72)
    assert slow != fast

    def listing(d: Path) -> dict[str, str]:
        rows = [ln.split() for ln in (d / "rgb.txt").read_text().splitlines() if ln and not ln.startswith("#")]
        return {stamp: name for stamp, name in rows}

    def poses(d: Path) -> dict[str, list[float]]:
        rows = [ln.split() for ln in (d / "groundtruth.txt").read_text().splitlines() if ln and not ln.startswith("#")]
        return {f"{float(r[0]):.6f}": [float(v) for v in r[1:]] for r in rows}

    a, b = listing(slow), listing(fast)
    common = sorted(set(a) & set(b))
    assert common == ["0.000000", "0.500000", "1.000000"] and len(b) == 5
    pa, pb = poses(slow), poses(fast)
    for stamp in common:
        np.testing.assert_allclose(pa[stamp], pb[stamp], atol=1e-4)  # 0.1 mm (path integration steps)
        ia, ib = cv2.imread(str(slow / a[stamp])), cv2.imread(str(fast / b[stamp]))
        assert ia is not None and ib is not None
        assert float(np.mean(np.abs(ia.astype(int) - ib.astype(int)))) < 0.5


@needs_mujoco
def test_cached_scene_dir_finds_only_the_render_asked_for(tmp_path: Path) -> None:
    slow = ensure_scene("stairs", 1, tmp_path, n_frames=3, fps=2.0, width=96, height=72)
    assert cached_scene_dir("stairs", 1, tmp_path, n_frames=3, fps=2.0, width=96, height=72) == slow
    # the same seed at another frame rate is another render, not found in its place
    with pytest.raises(ConfigError, match="stairs 1 is not rendered"):
        cached_scene_dir("stairs", 1, tmp_path, n_frames=3, fps=4.0, width=96, height=72)
