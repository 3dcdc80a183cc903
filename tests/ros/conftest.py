from __future__ import annotations

import os
from pathlib import Path

import pytest
import yaml

N_FRAMES = 30
HEIGHT, PITCH_DEG = 1.0, 5.0  # the default cues map 39 lethal drop-off cells of this drive


@pytest.fixture(scope="session")
def scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The MuJoCo demo scene, 30 frames at 160x120 toward its drop-off (about 3 s to render)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from monohazard.sim.render import render_sequence
    from monohazard.sim.scenes import make_scene

    root = tmp_path_factory.mktemp("ros_scene")
    return render_sequence(
        make_scene("demo", 0),
        root / "demo",
        n_frames=N_FRAMES,
        width=160,
        height=120,
        camera_height=HEIGHT,
        pitch_deg=PITCH_DEG,
        masks=False,
        texture_dir=root / "textures",
    )


def tiny_drive_cues() -> list[dict[str, object]]:
    """The default cue list with the single-pair ``plane_sweep`` in place of ``multibaseline_sweep``.

    These tests compare the live node with the offline run and need lethal cells to compare:
    the default ``multibaseline_sweep`` matches against keyframes 15-50 cm back and marks no drop on
    this 30-frame 160x120 drive (a known low-resolution weakness, BENCHMARKS.md), the plane sweep does.
    """
    from monohazard.config import default_config_path

    cues: list[dict[str, object]] = yaml.safe_load(default_config_path().read_text())["cues"]
    for c in cues:
        if c["cue"] in ("multibaseline_sweep", "plane_sweep"):
            c["enabled"] = c["cue"] == "plane_sweep"
    return cues
