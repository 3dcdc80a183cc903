"""Rendered ground-truth scenes (optional extra ``monohazard[sim]``, needs MuJoCo).

Importing this package does not import MuJoCo; only rendering does.

- :func:`make_scene` -- procedural scene description from (kind, seed)
- :func:`render_sequence` -- render it into a TUM RGB-D style folder (docs/DATASET.md)
- :data:`SUITES`, :func:`ensure_scene` -- benchmark suites and their render cache
"""

from __future__ import annotations

from monohazard.sim.render import render_sequence
from monohazard.sim.scenes import KINDS, Scene, make_scene
from monohazard.sim.suites import SUITES, ensure_scene

__all__ = ["KINDS", "SUITES", "Scene", "ensure_scene", "make_scene", "render_sequence"]
