"""The package floors (docs/ARCHITECTURE.md, "Layers"): no import runs from a lower floor up to a higher one.

Every module of the installed tree ``monohazard/`` (the symlinked top-level folders included) is
parsed; each runtime ``import`` / ``from ... import`` of a ``monohazard.*`` module, at module level
or inside a function, must stay on its own floor or go down. Imports under
``if TYPE_CHECKING:`` are annotations only and do not count. A module that belongs to no floor
fails the test: new packages must be placed.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG = REPO / "monohazard"

#: Floors from the bottom up. A module may import modules of its own floor and of lower floors.
FLOORS: list[tuple[str, ...]] = [
    (
        "monohazard.geometry",
        "monohazard.io",
        "monohazard.errors",
        "monohazard.frame",
        "monohazard.flow",
        "monohazard.costmap",
    ),
    ("monohazard.grids",),
    ("monohazard.odometry",),  # motion sources; never the cues
    ("monohazard.cues",),  # may use grids (cells, hazard classes) and odometry (MotionEstimate)
    ("monohazard.fusion",),
    (
        "monohazard.config",
        "monohazard.cli",
        "monohazard.bench",
        "monohazard.sim",
        "monohazard.ros",
        "monohazard.__main__",
        "monohazard",  # the package itself (its __init__)
    ),
]

#: Known violations, each owned by the helper who is removing it: (importer prefix, imported prefix).
#: Empty when every floor is clean. Do not add entries to silence a new violation: fix the import.
KNOWN_VIOLATIONS: set[tuple[str, str]] = set()  # (importer prefix, imported prefix) pairs tolerated for now


def floor_of(module: str) -> int | None:
    best: tuple[int, int] | None = None  # (prefix length, floor)
    for i, names in enumerate(FLOORS):
        for name in names:
            inside = module == name or module.startswith(name + ".")
            if inside and (best is None or len(name) > best[0]):
                best = (len(name), i)
    return None if best is None else best[1]


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _type_checking_lines(tree: ast.Module) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If):
            t = node.test
            name = t.id if isinstance(t, ast.Name) else t.attr if isinstance(t, ast.Attribute) else None
            if name == "TYPE_CHECKING":
                for sub in node.body:
                    for inner in ast.walk(sub):
                        if hasattr(inner, "lineno"):
                            lines.add(inner.lineno)
    return lines


def runtime_imports(path: Path, module: str) -> list[tuple[str, int]]:
    """(imported monohazard module, line) of every runtime import in ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    skip = _type_checking_lines(tree)
    is_pkg = path.name == "__init__.py"
    out: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            out.extend((a.name, node.lineno) for a in node.names if a.name.split(".")[0] == "monohazard")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".") if is_pkg else module.split(".")[:-1]
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] == "monohazard":
                out.append((target, node.lineno))
    return out


def modules() -> list[tuple[str, Path]]:
    found = []
    for root, dirs, files in os.walk(PKG, followlinks=True):  # into the symlinked folders too
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        for name in sorted(files):
            if name.endswith(".py"):
                path = Path(root) / name
                found.append((module_name(path), path))
    assert any(m.startswith("monohazard.grids.") for m, _ in found), "symlinked packages not scanned"
    return found


def violations() -> tuple[list[str], list[str], set[tuple[str, str]]]:
    """(upward imports not in KNOWN_VIOLATIONS, modules on no floor, KNOWN_VIOLATIONS entries that no longer occur)."""
    bad: list[str] = []
    unplaced: list[str] = []
    used: set[tuple[str, str]] = set()
    for mod, path in modules():
        f = floor_of(mod)
        if f is None:
            unplaced.append(mod)
            continue
        for target, line in runtime_imports(path, mod):
            g = floor_of(target)
            if g is None or g <= f:
                continue
            known = {(a, b) for a, b in KNOWN_VIOLATIONS if mod.startswith(a) and target.startswith(b)}
            if known:
                used |= known
                continue
            bad.append(f"{mod} (line {line}) imports {target}: floor {f} -> {g}")
    return bad, unplaced, KNOWN_VIOLATIONS - used


def test_no_import_runs_up_a_floor() -> None:
    bad, unplaced, stale = violations()
    assert not unplaced, f"modules on no floor (add them to FLOORS): {unplaced}"
    assert not bad, "imports from a lower floor up to a higher one:\n" + "\n".join(bad)
    assert not stale, f"fixed, delete these entries from KNOWN_VIOLATIONS in tests/test_layers.py: {sorted(stale)}"


def test_the_check_catches_an_upward_import(tmp_path: Path) -> None:
    """The checker itself: a grids module importing fusion is reported."""
    fake = tmp_path / "monohazard" / "grids"
    fake.mkdir(parents=True)
    f = fake / "leak.py"
    f.write_text("from monohazard.fusion.pipeline import HazardPipeline\nimport monohazard.geometry.camera\n")
    got = runtime_imports(f, "monohazard.grids.leak")
    assert got == [("monohazard.fusion.pipeline", 1), ("monohazard.geometry.camera", 2)]
    assert floor_of("monohazard.grids.leak") == 1 and floor_of("monohazard.fusion.pipeline") == 4
    rel = tmp_path / "monohazard" / "cues" / "x.py"
    rel.parent.mkdir()
    rel.write_text("from ..config import load_config\nfrom . import base\n")
    assert runtime_imports(rel, "monohazard.cues.x") == [("monohazard.config", 1), ("monohazard.cues", 2)]
    tc = tmp_path / "tc.py"
    tc.write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from monohazard.config import X\n")
    assert runtime_imports(tc, "monohazard.fusion.tc") == []


@pytest.mark.parametrize(
    "config",
    [
        "version: 1\nodometry: {sources: [{kind: external}]}\ncues: [{cue: depth_oracle}]\n",
        None,  # configs/default.yaml: SLAM poses
    ],
)
def test_gtsam_is_imported_only_for_the_vo_source(tmp_path: Path, config: str | None) -> None:
    path = tmp_path / "c.yaml"
    if config is None:
        path = REPO / "configs" / "default.yaml"
    else:
        path.write_text(config)
    code = (
        "import sys\n"
        "from monohazard.config import load_config\n"
        "from monohazard.fusion.pipeline import HazardPipeline\n"
        "from monohazard.geometry.camera import Mounting, PinholeCamera\n"
        f"loaded = load_config({str(path)!r})\n"
        "HazardPipeline(loaded, PinholeCamera(500, 500, 320, 240, 640, 480), Mounting(height=1.0))\n"
        "assert 'gtsam' not in sys.modules, 'gtsam imported'\n"
        "from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig\n"
        "VisualOdometry(VisualOdometryConfig(), PinholeCamera(500, 500, 320, 240, 640, 480), Mounting(height=1.0))\n"
        "assert 'gtsam' in sys.modules\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
