"""Fixed benchmark suites of rendered scenes and a cache for their renders."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from monohazard.errors import ConfigError
from monohazard.sim.random_scene import RANDOM_VERSION
from monohazard.sim.scenes import SCENE_VERSION, Scene, make_scene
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
#: Train drop-off scenes rendered at 10, 15 and 30 fps (suite ``train_fps``): two curbs (1000,
#: 1002), two ledges (1027, 1039), two stairs (1042, 1063); all 640x480 at 15 fps natively,
#: 39-70 frames, chosen on train for cost (a 30 fps render has twice the frames).
FPS_SEEDS = (1000, 1002, 1027, 1039, 1042, 1063)
FPS_VARIANTS = (10.0, 15.0, 30.0)

#: Scenes of each suite as (kind, seed).
SUITES: dict[str, list[tuple[str, int]]] = {
    # Randomized splits: tune on train only, report on validation (never tuned on).
    "train": [("random", s) for s in TRAIN_SEEDS],
    "validation": [("stratified", s) for s in VALIDATION_SEEDS],
    "smoke": [("random", s) for s in SMOKE_SEEDS],
    "validation_v1": [("random", s) for s in VALIDATION_V1_SEEDS],
    # The same train scenes at several frame rates (SUITE_VARIANTS): is recall independent of fps?
    "train_fps": [("random", s) for s in FPS_SEEDS],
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

#: Suites whose every scene is rendered once per entry (same scene, same path and look; only
#: these render parameters change): name -> render overrides, applied over ``SUITE_RENDER``.
SUITE_VARIANTS: dict[str, list[dict[str, Any]]] = {
    "train_fps": [{"fps": f} for f in FPS_VARIANTS],
}


@dataclass(frozen=True)
class SceneRun:
    """One render of a suite: a scene and its render parameters.

    ``label`` names it in tables and output folders (``random_1000``; with a variant
    ``random_1000_fps10``); ``base`` is the scene's label without the variant;
    ``variant`` holds the overridden parameters (empty without variants).
    """

    kind: str
    seed: int
    render: dict[str, Any]
    variant: dict[str, Any] = field(default_factory=dict)

    @property
    def base(self) -> str:
        return f"{self.kind}_{self.seed}"

    @property
    def label(self) -> str:
        return self.base + "".join(f"_{k}{_short(v)}" for k, v in sorted(self.variant.items()))


def _short(v: Any) -> str:
    return f"{int(v)}" if isinstance(v, float) and v.is_integer() else str(v)


def suite_runs(
    name: str, max_scenes: int | None = None, variants: list[dict[str, Any]] | None = None
) -> list[SceneRun]:
    """The renders of suite ``name``: its first ``max_scenes`` scenes, each once per variant.

    ``variants`` (e.g. ``[{"fps": 10.0}, {"fps": 30.0}]``, the bench's ``--fps``) replaces the
    suite's own ``SUITE_VARIANTS``; every variant's parameters override the suite's render
    parameters and the scene's own camera (its frame rate, ...), nothing else: same room, same
    path, same look. Scenes come first, variants within a scene.
    """
    kw = SUITE_RENDER.get(name, {})
    chosen = variants if variants is not None else SUITE_VARIANTS.get(name, [])
    out: list[SceneRun] = []
    for kind, seed in suite(name)[:max_scenes]:
        if not chosen:
            out.append(SceneRun(kind, seed, dict(kw)))
        for v in chosen:
            out.append(SceneRun(kind, seed, {**kw, **v}, dict(v)))
    return out


#: Bump when the renderer's output changes for the same parameters.
GENERATOR_VERSION = 1


def suite(name: str) -> list[tuple[str, int]]:
    """The (kind, seed) list of suite ``name``; ConfigError naming the known suites."""
    if name not in SUITES:
        raise ConfigError("suite", f"unknown suite {name!r}; known suites: {', '.join(SUITES)}")
    return list(SUITES[name])


def ensure_suite(
    name: str,
    cache_dir: str | Path,
    jobs: int = 1,
    max_scenes: int | None = None,
    variants: list[dict[str, Any]] | None = None,
) -> list[Path]:
    """Render (or reuse) every scene of suite ``name`` (the first ``max_scenes`` only, if given);
    ``jobs`` > 1 renders in processes.

    Returns the sequence folders in the order of :func:`suite_runs` (one per scene and variant).
    Render parameters are ``SUITE_RENDER[name]`` with each variant's overrides.
    """
    runs = suite_runs(name, max_scenes, variants)
    if jobs <= 1:
        return [ensure_scene(r.kind, r.seed, cache_dir, **r.render) for r in runs]
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from monohazard.sim.render import choose_gl_backend

    choose_gl_backend()  # probe once here; the workers inherit $MUJOCO_GL
    with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
        futures = [pool.submit(_ensure_kw, r.kind, r.seed, str(cache_dir), r.render) for r in runs]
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


def resolved_render(scene: Scene, render_kw: dict[str, Any]) -> dict[str, Any]:
    """The render parameters of ``scene``: a randomized scene's own camera (fps, speed, size,
    ...), overridden by the explicit ``render_kw`` (a suite's or a variant's)."""
    if scene.camera:
        from monohazard.sim.random_scene import render_kwargs

        return {**render_kwargs(scene), **render_kw}
    return dict(render_kw)


def cached_scene_dir(kind: str, seed: int, cache_dir: str | Path, **render_kw: Any) -> Path:
    """The cache folder :func:`ensure_scene` would use for (kind, seed, render_kw), without rendering.

    Raises ConfigError naming the folder when that render is not complete in the cache (a
    same-seed frame-rate variant is a different folder and is never returned instead).
    """
    scene = make_scene(kind, seed)
    final = Path(cache_dir) / cache_key(kind, seed, resolved_render(scene, render_kw))
    if not (final / ".complete").exists():
        raise ConfigError(str(final), f"scene {kind} {seed} is not rendered in the cache")
    return final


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
    render_kw = resolved_render(scene, render_kw)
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
