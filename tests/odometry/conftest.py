"""Shared fixtures: a synthetic wheelchair rig and a rendered textured-floor sequence."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.sim.floor_plane import FloorScene, default_rig, unicycle_trajectory


@pytest.fixture(scope="session")
def rig() -> tuple[PinholeCamera, Mounting]:
    return default_rig()


@pytest.fixture(scope="session")
def floor_scene() -> FloorScene:
    return FloorScene.random(size_m=12.0, resolution=0.004, seed=3)


@pytest.fixture(scope="session")
def floor_sequence(rig, floor_scene) -> tuple[list[Frame], np.ndarray]:
    """60 rendered frames at 30 Hz and their true planar poses world_T_base (60, 3, 3)."""
    camera, mounting = rig
    stamps, poses = unicycle_trajectory(60, 30.0, seed=5, speed=1.0, turn=0.6)
    frames = []
    for k, (t, W) in enumerate(zip(stamps, poses, strict=True)):
        g = floor_scene.render(camera, mounting, W)
        frames.append(Frame(index=k, stamp=float(t), image=np.dstack([g] * 3), gray=g))
    return frames, poses


@pytest.fixture(scope="session")
def realsense_dir() -> Path:
    """The real RealSense lab-floor recording in ../shared/data beside the repository (skips when absent)."""
    here = Path(__file__).resolve().parents[2]
    for cand in (
        here.parent / "shared" / "data" / "realsense_lab_floor",
        Path("/work/shared/data/realsense_lab_floor"),
    ):
        if (cand / "rgb.txt").exists() and (cand / "mounting.yaml").exists():
            return cand
    pytest.skip("shared RealSense data (../shared/data/realsense_lab_floor) not available")
