"""The fault scene, rendered once per session, and its clean run."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from tests.faults.scene import RunResult, render_ledge, run, trim


@pytest.fixture(scope="session")
def fault_scene(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Frames 60-99 of the rendered ledge (seed 0), 160x120: the clean input every fault copies."""
    if importlib.util.find_spec("mujoco") is None:  # do not import it: the GL backend is chosen first
        pytest.skip("mujoco not installed")
    root = tmp_path_factory.mktemp("fault_scene")
    full = render_ledge(root / "ledge_full", tmp_path_factory.mktemp("textures"))
    return trim(full, root / "ledge")


@pytest.fixture(scope="session")
def clean_run(fault_scene: Path, tmp_path_factory: pytest.TempPathFactory) -> RunResult:
    result = run(fault_scene, tmp_path_factory.mktemp("clean") / "out")
    assert result.code == 0 and result.run["ended"] == "completed"
    assert result.run["faults"] == [], result.run["faults"]  # the clean run names no fault
    assert result.run["lethal_cells"]["dropoff"] > 1000  # the ledge is found
    return result
