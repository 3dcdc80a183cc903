"""The benchmark runner: rendered suite x configurations -> one table and a JSON file."""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from monohazard.bench.score import (
    DROPOFF,
    OBSTACLE,
    OUTSIDE,
    OVERHANG,
    SCORER_VERSION,
    ClassScore,
    DetectionTracker,
    GroundTruth,
    SceneScore,
    ViewAccumulator,
    closest_approach,
    sample_run_grid,
    score_maps,
)
from monohazard.config import LoadedConfig, load_config
from monohazard.costmap import FREE_SPACE, logodds_to_cost
from monohazard.errors import ConfigError, MonohazardError
from monohazard.fusion.pipeline import FrameResult, HazardPipeline
from monohazard.fusion.runner import NoFrameProcessedError, run_sequence
from monohazard.io.sequence import Sequence

log = logging.getLogger(__name__)

REPO = Path(__file__).resolve().parents[2]
BENCH_CONFIGS = REPO / "configs" / "bench"


def default_cache() -> Path:
    return Path(os.environ.get("MONOHAZARD_CACHE", Path.home() / ".cache" / "monohazard" / "scenes"))


@dataclass
class ConfigResult:
    name: str
    scenes: list[SceneScore] = field(default_factory=list)
    #: mean wall-clock ms per frame of each stage, and fps = 1000 / their sum (output excluded)
    ms_per_frame: dict[str, float] = field(default_factory=dict)
    fps: float = 0.0
    #: the same from the pipeline thread's CPU time (``StageTimer.cpu``): what a core spends,
    #: whatever else the machine runs (the bench table's fps column)
    cpu_ms_per_frame: dict[str, float] = field(default_factory=dict)
    cpu_fps: float = 0.0
    frames: int = 0
    errors: list[str] = field(default_factory=list)
    #: per class, per scene: (scene, flat cell indices, log-odds, labels) for calibration
    cells: dict[str, list[tuple[str, Any, Any, Any]]] = field(default_factory=dict)

    def mean(self, cls: str, key: str) -> float | None:
        vals = [getattr(getattr(s, cls), key) for s in self.scenes]
        vals = [v for v in vals if v is not None]
        return float(np.mean(vals)) if vals else None

    def micro(self, cls: str) -> tuple[float | None, float | None, float | None]:
        """Recall, precision and F1 pooled over scenes (weighted by positives / lethal cells)."""
        pos = sum(getattr(s, cls).positives for s in self.scenes)
        tp = sum((getattr(s, cls).recall or 0.0) * getattr(s, cls).positives for s in self.scenes)
        leth = sum(getattr(s, cls).lethal for s in self.scenes)
        ok = sum((getattr(s, cls).precision or 0.0) * getattr(s, cls).lethal for s in self.scenes)
        r = tp / pos if pos else None
        p = ok / leth if leth else (None if r is None else (1.0 if r == 0 else None))
        f1 = None if p is None or r is None else (0.0 if p + r == 0 else 2 * p * r / (p + r))
        return r, p, f1

    def false_alarm(self) -> float | None:
        free = sum(s.free_observed for s in self.scenes if s.false_alarm_rate is not None)
        fa = sum((s.false_alarm_rate or 0.0) * s.free_observed for s in self.scenes if s.false_alarm_rate is not None)
        return fa / free if free else None

    def known_free(self) -> float | None:
        """Share of observed free floor held free in both final maps, pooled over hazard-free rooms."""
        rows = [s for s in self.scenes if s.known_free_rate is not None]
        free = sum(s.free_observed for s in rows)
        kf = sum((s.known_free_rate or 0.0) * s.free_observed for s in rows)
        return kf / free if free else None

    def detection(self) -> tuple[float | None, int, int]:
        """Median detection distance (m) over edges, detected edges, all edges."""
        d = [v for s in self.scenes for v in s.detection_distance.values()]
        found = [v for v in d if v is not None]
        return (float(np.median(found)) if found else None), len(found), len(d)


class BenchInterruptedError(RuntimeError):
    """A scored run ended on SIGINT / SIGTERM: the bench stops and stores no score for it."""


def score_run(
    scene_dir: Path,
    loaded: LoadedConfig,
    out_dir: Path,
    track_every: int = 1,
    on_frame: Callable[[HazardPipeline, FrameResult], None] | None = None,
) -> tuple[SceneScore, dict[str, Any]]:
    """Run one configuration on one rendered scene and score it (``on_frame`` is called after scoring hooks).

    Observed cells come from every frame of the scene with a ground-truth pose, whether the run
    processed it or refused it (docs/BENCHMARK.md): a refused frame's hazards count as missed.
    A run that refused every frame is scored with empty maps (every positive a miss).
    """
    gt = GroundTruth.load(scene_dir)
    seq = Sequence(scene_dir)
    if seq.groundtruth is None:
        raise ConfigError(scene_dir, "benchmark scenes need groundtruth.txt")
    camera = loaded.config.camera.resolve(loaded.source, seq.root)
    mounting = loaded.config.mounting.resolve(seq.mounting())
    views = ViewAccumulator(gt, camera, mounting)
    det = DetectionTracker(gt)
    processed: set[int] = set()
    cam_T_base = mounting.cam_T_base
    state: dict[str, Any] = {}
    lp = loaded.config.grid.lethal_probability
    thr = float(np.log(lp / (1 - lp)))

    def track(pipe: HazardPipeline, res: FrameResult) -> None:
        if on_frame is not None:
            on_frame(pipe, res)
        processed.add(res.index)
        P, ok = seq.groundtruth.at([res.stamp])  # type: ignore[union-attr]
        if not ok[0]:
            return
        world_T_base = P[0] @ cam_T_base
        if "world_T_odom" not in state:
            state["world_T_odom"] = world_T_base @ np.linalg.inv(res.odom_T_base)
        if gt.drop_edges and res.index % track_every == 0:
            from monohazard.cues.base import HazardClass

            g = pipe.grid
            lethal = sample_run_grid(
                gt,
                g.logodds[HazardClass.DROPOFF] >= thr,
                g.window.resolution,
                g.window.origin_xy,
                state["world_T_odom"],
                False,
            )
            det.update(world_T_base, views.visible(world_T_base), lethal.astype(bool))

    try:
        summary = run_sequence(scene_dir, loaded, out_dir, on_frame=track)
    except NoFrameProcessedError:
        summary = None  # every frame refused: scored below with empty maps
    if summary is not None and summary.exit_signal is not None:
        # the run wrote its partial maps; a score of them must not be stored as the scene's
        raise BenchInterruptedError(f"{scene_dir.name}: run interrupted by signal {summary.exit_signal} (not scored)")
    stamps = [e.stamp for e in seq.entries]
    P_all, ok_all = seq.groundtruth.at(stamps)
    if not ok_all.any():
        raise ConfigError(scene_dir, "no frame had a ground-truth pose")
    for world_T_cam in P_all[ok_all]:
        views.add(world_T_cam @ cam_T_base)
    seen, seen_overhang = views.seen, views.seen_overhang
    if "world_T_odom" in state:
        final = dict(np.load(out_dir / "final.npz"))
        world_T_odom = state["world_T_odom"]
    else:  # nothing processed (or no processed frame had a pose): nothing lethal, nothing known
        final, world_T_odom = _empty_final(gt), np.eye(4)
    g = loaded.config.grid
    margin = int(final["free_margin_cells"]) if "free_margin_cells" in final else 0
    lethal: dict[str, NDArray[np.bool_]] = {}
    free: dict[str, NDArray[np.bool_]] = {}
    for name in ("dropoff", "overhang"):
        # free as published (monohazard.costmap: free threshold, observed, free margin next to lethal cells)
        cost = logodds_to_cost(
            final[f"{name}_logodds"],
            final[f"{name}_observed"],
            g.lethal_probability,
            g.free_probability,
            margin,
        )
        for masks, mask in ((lethal, final[f"{name}_logodds"] >= thr), (free, cost == FREE_SPACE)):
            masks[name] = sample_run_grid(
                gt, mask, float(final["resolution"]), tuple(final["origin_xy"]), world_T_odom, False
            ).astype(bool)
    s = score_maps(gt, lethal, seen, scene=scene_dir.name, seen_overhang=seen_overhang, free_maps=free)
    s.detection_distance = det.distance
    s.frames_processed = len(processed)
    s.frames_refused = int(sum(1 for e, ok in zip(seq.entries, ok_all, strict=True) if ok and e.index not in processed))
    cells = calibration_cells(gt, final, seen, world_T_odom, seen_overhang)
    ms = summary.ms_per_frame if summary is not None else {}
    cpu_ms = summary.cpu_ms_per_frame if summary is not None else {}
    frames = summary.frames if summary is not None else 0
    fps = summary.fps if summary is not None else 0.0
    return s, {"ms_per_frame": ms, "cpu_ms_per_frame": cpu_ms, "fps": fps, "frames": frames, "cells": cells}


def _empty_final(gt: GroundTruth) -> dict[str, Any]:
    """``final.npz``-shaped maps of a run that processed nothing: all log-odds 0, nothing observed (unknown)."""
    z = np.zeros(gt.codes.shape, np.float32)
    return {
        "dropoff_logodds": z,
        "overhang_logodds": z,
        "dropoff_observed": np.zeros(gt.codes.shape, bool),
        "overhang_observed": np.zeros(gt.codes.shape, bool),
        "resolution": np.float64(gt.resolution),
        "origin_xy": np.asarray(gt.origin_xy, np.float64),
    }


def calibration_cells(
    gt: GroundTruth,
    final: Any,
    seen: NDArray[np.bool_],
    world_T_odom: NDArray[np.float64],
    seen_overhang: NDArray[np.bool_] | None = None,
) -> dict[str, tuple[NDArray[np.int64], NDArray[np.float32], NDArray[np.bool_]]]:
    """Per class: flat indices of the evaluated ground-truth cells, the map's log-odds there, labels.

    Evaluated cells: observed (docs/BENCHMARK.md; for the overhang class ``seen_overhang``, which
    differs from ``seen`` on the footprint cells only) and not obstacle / outside. Label: the
    cell's ground truth is that class (``dropoff``: any floor below the drop threshold).
    """
    out = {}
    for name, code in (("dropoff", DROPOFF), ("overhang", OVERHANG)):
        observed = seen if name == "dropoff" or seen_overhang is None else seen_overhang
        idx = np.flatnonzero(observed & (gt.codes != OBSTACLE) & (gt.codes != OUTSIDE))
        L = sample_run_grid(
            gt,
            np.asarray(final[f"{name}_logodds"], np.float32),
            float(final["resolution"]),
            tuple(final["origin_xy"]),
            world_T_odom,
            0.0,
        )
        out[name] = (idx, np.asarray(L.ravel()[idx], np.float32), (gt.codes.ravel()[idx] == code))
    return out


def available_configs() -> list[str]:
    return sorted(p.stem for p in BENCH_CONFIGS.glob("*.yaml"))


def scene_factors(scene_dir: Path) -> dict[str, object]:
    """Breakdown keys of a rendered scene: ``factors`` of its scene.json (``kind`` for legacy)."""
    try:
        doc = json.loads((scene_dir / "ground_truth" / "scene.json").read_text())
    except (OSError, ValueError):
        return {}
    f = dict(doc.get("factors") or {})
    f.setdefault("hazard", doc.get("kind", "?"))
    out = {k: v for k, v in f.items() if not isinstance(v, (dict, list))}
    approach = scene_approach(scene_dir)
    if approach is not None:
        out["approach_m"] = round(approach, 3)
    return out


def scene_approach(scene_dir: Path) -> float | None:
    """Closest distance (m) of the drive's base to a drop edge (:func:`closest_approach`); None without one.

    Uses every ground-truth pose of the scene and its own ``mounting.yaml`` (the camera position
    when it has none): a property of the scene, not of a run.
    """
    try:
        gt = GroundTruth.load(scene_dir)
        seq = Sequence(scene_dir)
        mounting = seq.mounting()
    except (MonohazardError, OSError, ValueError):
        return None
    if seq.groundtruth is None or not gt.drop_edges:
        return None
    P, ok = seq.groundtruth.at([e.stamp for e in seq.entries])
    world_T_base = P[ok] if mounting is None else P[ok] @ mounting.cam_T_base
    return closest_approach(gt, world_T_base)


def _config_path(spec: str) -> Path:
    # a bare name is a file of configs/bench/; a path ending in .yaml is used as given
    return Path(spec) if spec.endswith(".yaml") else BENCH_CONFIGS / f"{spec}.yaml"


def _score_scene(
    scene_dir: Path,
    name_of: str,
    configs: list[tuple[str, str]],
    out: Path,
    threads: int | None,
    variant: dict[str, Any] | None = None,
    base: str | None = None,
) -> list[tuple[str, SceneScore | str, dict[str, Any]]]:
    """Every configuration on one scene (runs in a worker process with ``--jobs``).

    ``variant``: render parameters this render overrides (``{"fps": 10.0}``); they replace the
    scene's recorded factors of the same name. ``base``: the scene's label without the variant
    (factor ``scene``, so that variants of one scene can be paired).
    """
    if threads is not None:
        import cv2

        cv2.setNumThreads(threads)
    factors = scene_factors(scene_dir)
    factors.update(variant or {})
    if base is not None:
        factors["scene"] = base
    rows: list[tuple[str, SceneScore | str, dict[str, Any]]] = []
    for n, path in configs:
        run_dir = out / n / name_of
        key = _score_key(scene_dir, Path(path))
        cached = _load_score(run_dir, key)
        if cached is not None:
            cached[0].factors = factors  # the scene's, as recorded now (a property of the scene, not the run)
            rows.append((n, cached[0], cached[1]))
            continue
        try:
            s, info = score_run(scene_dir, load_config(Path(path)), run_dir)
        except MonohazardError as exc:
            rows.append((n, f"{name_of}: {exc}", {}))
            continue
        s.scene = name_of
        s.factors = factors
        _save_score(run_dir, key, s, info)
        rows.append((n, s, info))
    return rows


def _score_key(scene_dir: Path, config: Path) -> str:
    """Identity of a scored run: the scorer's version, the rendered scene (its cache name) and the config's text."""
    import hashlib

    h = hashlib.sha1(f"scorer {SCORER_VERSION}\n".encode())
    h.update(config.read_bytes())
    h.update(scene_dir.resolve().name.encode())
    return h.hexdigest()[:16]


def _save_score(run_dir: Path, key: str, s: SceneScore, info: dict[str, Any]) -> None:
    """``score.json`` + ``cells.npz`` next to the run: a rerun with the same key reuses them."""
    cells = info.get("cells", {})
    arrays = {f"{c}_{k}": v for c, arr in cells.items() for k, v in zip(("idx", "L", "y"), arr, strict=True)}
    np.savez_compressed(run_dir / "cells.npz", **arrays)
    doc = {"key": key, "score": s.as_dict(), "info": {k: v for k, v in info.items() if k != "cells"}}
    tmp = run_dir / ".score.json.tmp"
    tmp.write_text(json.dumps(doc))
    tmp.replace(run_dir / "score.json")


def _load_score(run_dir: Path, key: str) -> tuple[SceneScore, dict[str, Any]] | None:
    try:
        doc = json.loads((run_dir / "score.json").read_text())
        if doc.get("key") != key:
            return None
        z = np.load(run_dir / "cells.npz")
    except (OSError, ValueError):
        return None
    d = doc["score"]
    s = SceneScore(
        scene=d["scene"],
        dropoff=ClassScore(**d["dropoff"]),
        overhang=ClassScore(**d["overhang"]),
        false_alarm_rate=d["false_alarm_rate"],
        free_observed=d["free_observed"],
        known_free_rate=d.get("known_free_rate"),
        detection_distance=d["detection_distance"],
        factors=d["factors"],
        frames_processed=d.get("frames_processed", 0),
        frames_refused=d.get("frames_refused", 0),
    )
    info = dict(doc["info"])
    info["cells"] = {c: (z[f"{c}_idx"], z[f"{c}_L"], z[f"{c}_y"]) for c in ("dropoff", "overhang") if f"{c}_idx" in z}
    return s, info


def run_bench(
    suite_name: str,
    config_names: list[str] | None,
    out: Path,
    cache: Path | None = None,
    threads: int | None = None,
    max_scenes: int | None = None,
    jobs: int = 1,
    variants: list[dict[str, Any]] | None = None,
) -> list[ConfigResult]:
    """Render (or reuse) the suite, run every configuration on every scene, score them.

    ``jobs`` > 1 renders the missing scenes and scores the scenes in that many processes
    (per-stage timings are then measured with the processes sharing the cores). ``variants``
    (e.g. one ``{"fps": f}`` per frame rate) renders and scores every scene once per variant
    instead of the suite's own variants (:func:`monohazard.sim.suites.suite_runs`).
    """
    from monohazard.sim.suites import ensure_scene, ensure_suite, suite_runs

    names = config_names or available_configs()
    results: list[ConfigResult] = []
    ok: list[tuple[str, str]] = []
    for spec in names:
        path = _config_path(spec)
        n = path.stem  # the row name and the output folder name
        try:
            load_config(path)
        except ConfigError as exc:
            log.warning("skipping configuration %s: %s", n, exc)
            results.append(ConfigResult(name=n, errors=[str(exc)]))
            continue
        ok.append((n, str(path)))
        results.append(ConfigResult(name=n))
    runs = suite_runs(suite_name, max_scenes, variants)
    cache_dir = cache or default_cache()
    by_name = {r.name: r for r in results}
    t0 = time.perf_counter()
    if jobs > 1:
        dirs = ensure_suite(suite_name, cache_dir, jobs=jobs, max_scenes=max_scenes, variants=variants)
    else:
        dirs = [ensure_scene(r.kind, r.seed, cache_dir, **r.render) for r in runs]
    log.info("suite %s ready in %.1f s", suite_name, time.perf_counter() - t0)
    args = [(d, r.label, ok, out, threads, r.variant, r.base) for d, r in zip(dirs, runs, strict=True)]
    if jobs > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as pool:
            futs = [pool.submit(_score_scene, *a) for a in args]
            per_scene = [f.result() for f in futs]
    else:
        per_scene = [_score_scene(*a) for a in args]
    for rows in per_scene:
        for n, s, info in rows:
            r = by_name[n]
            if isinstance(s, str):
                r.errors.append(s)
                continue
            r.scenes.append(s)
            for cls, (idx, L, y) in info.get("cells", {}).items():
                r.cells.setdefault(cls, []).append((s.scene, idx, L, y))
            r.frames += info["frames"]
            for k, v in info["ms_per_frame"].items():
                r.ms_per_frame[k] = r.ms_per_frame.get(k, 0.0) + v * info["frames"]
            for k, v in info.get("cpu_ms_per_frame", {}).items():
                r.cpu_ms_per_frame[k] = r.cpu_ms_per_frame.get(k, 0.0) + v * info["frames"]
    for r in results:
        if r.frames:
            r.ms_per_frame = {k: v / r.frames for k, v in r.ms_per_frame.items()}
            r.cpu_ms_per_frame = {k: v / r.frames for k, v in r.cpu_ms_per_frame.items()}
            r.fps = _fps(r.ms_per_frame)
            r.cpu_fps = _fps(r.cpu_ms_per_frame)
    return results


def _fps(ms_per_frame: dict[str, float]) -> float:
    """1000 / the summed per-frame ms of the pipeline's stages (writing outputs excluded)."""
    total = sum(v for k, v in ms_per_frame.items() if k != "output")
    return 1000.0 / total if total > 0 else 0.0


def _f(v: float | None, pct: bool = False, nd: int = 2) -> str:
    if v is None:
        return "-"
    return f"{100 * v:.{max(nd - 1, 0)}f}%" if pct else f"{v:.{nd}f}"


def format_table(results: list[ConfigResult], oracle: str = "oracle", threads: int | None = 1) -> str:
    """The benchmark table (Markdown)."""
    ref = next((r for r in results if r.name == oracle), None)
    ref_f1 = None
    if ref is not None:
        fs = [f for f in (ref.micro("dropoff")[2], ref.micro("overhang")[2]) if f is not None]
        ref_f1 = float(np.mean(fs)) if fs else None
    fps_label = (
        "1 core"
        if threads == 1
        else ("OpenCV default threads" if threads is None or threads < 0 else f"{threads} threads")
    )
    head = (
        "| configuration | drop R | drop P | drop F1 | over R | over P | over F1 | false alarms | known free | "
        f"detect dist (m) | edges found | F1 / oracle | fps from CPU time ({fps_label}) | fps wall clock | "
        "CPU ms/frame by stage |"
    )
    lines = [head, "|" + "---|" * 15]
    for r in results:
        if not r.scenes:
            lines.append(f"| {r.name} | not run: {'; '.join(r.errors)[:120]} |" + " |" * 13)
            continue
        dr, dp, df = r.micro("dropoff")
        orr, op, of = r.micro("overhang")
        fa = r.false_alarm()
        dd, nf, ne = r.detection()
        fs = [f for f in (df, of) if f is not None]
        rel = (float(np.mean(fs)) / ref_f1) if fs and ref_f1 else None
        stages = ", ".join(
            f"{k} {v:.1f}" for k, v in sorted(r.cpu_ms_per_frame.items(), key=lambda kv: -kv[1]) if v >= 0.05
        )
        lines.append(
            f"| {r.name} | {_f(dr)} | {_f(dp)} | {_f(df)} | {_f(orr)} | {_f(op)} | {_f(of)} | "
            f"{_f(fa, pct=True, nd=3)} | {_f(r.known_free(), pct=True, nd=2)} | {_f(dd, nd=1)} | {nf}/{ne} | "
            f"{_f(rel)} | {r.cpu_fps:.1f} | {r.fps:.1f} | "
            f"{stages} |"
        )
    return "\n".join(lines)


def write_json(results: list[ConfigResult], path: Path, breakdown: list[dict[str, Any]] | None = None) -> None:
    """``results.json``: per configuration the pooled figures and every scene's figures and factors."""
    doc: list[dict[str, Any]] = []
    for r in results:
        doc.append(
            {
                "name": r.name,
                "frames": r.frames,
                "fps": r.fps,
                "ms_per_frame": r.ms_per_frame,
                "cpu_fps": r.cpu_fps,
                "cpu_ms_per_frame": r.cpu_ms_per_frame,
                "errors": r.errors,
                "dropoff": dict(zip(("recall", "precision", "f1"), r.micro("dropoff"), strict=True)),
                "overhang": dict(zip(("recall", "precision", "f1"), r.micro("overhang"), strict=True)),
                "false_alarm_rate": r.false_alarm(),
                "known_free_rate": r.known_free(),
                "scenes": [s.as_dict() for s in r.scenes],
                "breakdown": [b for b in breakdown or [] if b["config"] == r.name],
            }
        )
    path.write_text(json.dumps(doc, indent=1))
