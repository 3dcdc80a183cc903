"""Fixed benchmark suites of rendered scenes and a cache for their renders."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

from monohazard.errors import ConfigError
from monohazard.sim.scenes import SCENE_VERSION, make_scene
from monohazard.sim.textures import TEXTURE_VERSION

#: Scenes of each suite as (kind, seed).
SUITES: dict[str, list[tuple[str, int]]] = {
    # CI: one drop-off, one overhang, one hazard-free scene; rendered short (SUITE_RENDER).
    "smoke": [("stairs", 1), ("table", 1), ("cafe", 1)],
    "standard": [
        ("stairs", 1),
        ("stairs", 2),
        ("stairs", 3),
        ("ledge", 1),
        ("ledge", 2),
        ("table", 1),
        ("table", 2),
        ("shelf", 1),
        ("shelf", 2),
        ("mixed", 1),
        ("mixed", 2),
        ("open", 1),
        ("cafe", 1),
        ("cafe", 2),
    ],
}

#: Render parameters per suite (passed to :func:`ensure_scene`).
SUITE_RENDER: dict[str, dict[str, Any]] = {
    "smoke": {"n_frames": 50},
    "standard": {},
}

#: Bump when the renderer's output changes for the same parameters.
GENERATOR_VERSION = 1


def suite(name: str) -> list[tuple[str, int]]:
    """The (kind, seed) list of suite ``name``; ConfigError naming the known suites."""
    if name not in SUITES:
        raise ConfigError("suite", f"unknown suite {name!r}; known suites: {', '.join(SUITES)}")
    return list(SUITES[name])


def cache_key(kind: str, seed: int, render_kw: dict[str, Any]) -> str:
    """Stable key of a render: kind, seed, parameters and generator versions."""
    doc = {
        "kind": kind,
        "seed": int(seed),
        "render": {k: render_kw[k] for k in sorted(render_kw)},
        "versions": [GENERATOR_VERSION, SCENE_VERSION, TEXTURE_VERSION],
    }
    digest = hashlib.sha1(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:12]
    return f"{kind}_{seed}_{digest}"


def ensure_scene(kind: str, seed: int, cache_dir: str | Path, **render_kw: Any) -> Path:
    """Render scene (kind, seed) into ``cache_dir`` unless an identical render is cached.

    Parameters
    ----------
    kind, seed : str, int
        See :func:`monohazard.sim.scenes.make_scene`.
    cache_dir : str or Path
        Cache root; renders go to ``cache_dir/<kind>_<seed>_<hash>``, textures to
        ``cache_dir/textures``.
    **render_kw
        Keyword arguments of :func:`monohazard.sim.render.render_sequence` (part of the key).

    Returns
    -------
    Path
        The sequence folder (complete: it is renamed into place only after rendering).
    """
    from monohazard.sim.render import render_sequence

    root = Path(cache_dir)
    scene = make_scene(kind, seed)  # validates kind and seed before anything is written
    final = root / cache_key(kind, seed, render_kw)
    if (final / ".complete").exists():
        return final
    tmp = root / f".{final.name}.tmp{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    try:
        render_sequence(scene, tmp, texture_dir=root / "textures", **render_kw)
        (tmp / ".complete").write_text(
            json.dumps({"kind": kind, "seed": seed, "render": render_kw}, default=str)
        )
        if final.exists():  # an incomplete leftover (or a concurrent render finished first)
            if (final / ".complete").exists():
                shutil.rmtree(tmp)
                return final
            shutil.rmtree(final)
        tmp.rename(final)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return final
