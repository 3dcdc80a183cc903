"""The built wheel installs one top-level package, ``monohazard`` (issue 10: no ``cues``/``grids``/... on sys.path)."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SKIP = shutil.ignore_patterns(".git", "__pycache__", "build", "dist", "*.egg-info", ".mypy_cache", ".ruff_cache",
                              ".pytest_cache", "out", "runs")


def test_wheel_has_monohazard_as_its_only_top_level_package(tmp_path: Path) -> None:
    src = tmp_path / "src"
    shutil.copytree(REPO, src, symlinks=True, ignore=SKIP)  # keep the worktree clean (setuptools writes build/)
    pip = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
    subprocess.run(
        [*pip, "-w", str(tmp_path), str(src)],
        check=True,
        timeout=300,
    )
    (wheel,) = tmp_path.glob("monohazard-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    top = {n.split("/")[0] for n in names if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert top == {"monohazard"}
    # the symlinked top-level folders are inside the package, as files
    for mod in ("cues/base.py", "cues/products.py", "grids/rolling.py", "fusion/pipeline.py", "odometry/chain.py"):
        assert f"monohazard/{mod}" in names
