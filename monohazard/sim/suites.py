"""Fixed benchmark suites of rendered scenes and a cache for their renders."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any

from monohazard.errors import ConfigError
from monohazard.sim.random_scene import RANDOM_VERSION
from monohazard.sim.scenes import SCENE_VERSION, make_scene
from monohazard.sim.strata import N_STRATA, STRATA_VERSION, STRATIFIED_BASE
from monohazard.sim.textures import TEXTURE_VERSION

#: Seeds of the randomized splits (disjoint ranges; docs/SIM.md). Train: kind ``random``, every
#: factor drawn. Validation: kind ``stratified`` (hazard kind x floor family full cross, lighting,
#: noise, fps, size and shadows cycled evenly: :mod:`monohazard.sim.strata`).
TRAIN_SEEDS = range(1000, 1064)
VALIDATION_SEEDS = range(STRATIFIED_BASE, STRATIFIED_BASE + N_STRATA)
#: The first validation split (kind ``random``, drawn unbalanced: 17 of 32 rooms hazard-free),
#: kept as ``validation_v1`` so that its figures stay comparable.
VALIDATION_V1_SEEDS = range(2000, 2032)
#: CI: stairs, a table ahead and a hazard-free room with a dark stripe (all 640x480).
SMOKE_SEEDS = (9008, 9007, 9010)

#: Scenes of each suite as (kind, seed).
SUITES: dict[str, list[tuple[str, int]]] = {
    # Randomized splits: tune on train only, report on validation (never tuned on).
    "train": [("random", s) for s in TRAIN_SEEDS],
    "validation": [("stratified", s) for s in VALIDATION_SEEDS],
    "smoke": [("random", s) for s in SMOKE_SEEDS],
    "validation_v1": [("random", s) for s in VALIDATION_V1_SEEDS],
    # Legacy: the first generator's look, kept so that old figures stay comparable.
    "smoke_legacy": [("stairs", 1), ("table", 1), ("cafe", 1)],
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
    "train": {},
    "validation": {},
    "validation_v1": {},
    "smoke": {"n_frames": 40},
    "smoke_legacy": {"n_frames": 50},
    "standard": {},
}

#: Bump when the renderer's output changes for the same parameters.
GENERATOR_VERSION = 1


def suite(name: str) -> list[tuple[str, int]]:
    """The (kind, seed) list of suite ``name``; ConfigError naming the known suites."""
    if name not in SUITES:
        raise ConfigError("suite", f"unknown suite {name!r}; known suites: {', '.join(SUITES)}")
    return list(SUITES[name])


def ensure_suite(name: str, cache_dir: str | Path, jobs: int = 1, max_scenes: int | None = None) -> list[Path]:
    """Render (or reuse) every scene of suite ``name`` (the first ``max_scenes`` only, if given);
    ``jobs`` > 1 renders in processes.

    Returns the sequence folders in suite order. Render parameters are ``SUITE_RENDER[name]``.
    """
    scenes = suite(name)[:max_scenes]
    kw = SUITE_RENDER.get(name, {})
    if jobs <= 1:
        return [ensure_scene(k, s, cache_dir, **kw) for k, s in scenes]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from monohazard.sim.render import choose_gl_backend

    choose_gl_backend()  # probe once here; the workers inherit $MUJOCO_GL
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(_ensure_kw, k, s, str(cache_dir), kw) for k, s in scenes]
        return [f.result() for f in futures]


def _ensure_kw(kind: str, seed: int, cache_dir: str, kw: dict[str, Any]) -> Path:
    return ensure_scene(kind, seed, cache_dir, **kw)


def cache_key(kind: str, seed: int, render_kw: dict[str, Any]) -> str:
    """Stable key of a render: kind, seed, parameters and generator versions."""
    doc = {
        "kind": kind,
        "seed": int(seed),
        "render": {k: render_kw[k] for k in sorted(render_kw)},
        "versions": [GENERATOR_VERSION, SCENE_VERSION, TEXTURE_VERSION]
        + ([RANDOM_VERSION] if kind == "random" else [])
        + ([RANDOM_VERSION, STRATA_VERSION] if kind == "stratified" else []),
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
    if scene.camera:  # randomized scenes carry their own camera; explicit arguments win
        from monohazard.sim.random_scene import render_kwargs

        render_kw = {**render_kwargs(scene), **render_kw}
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
