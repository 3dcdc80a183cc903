"""Compare the multibaseline sweep's readings with a cached scene's rendered depth (diagnostics, not a test).

For every sweep of a run of ``configs/bench/multibaseline_sweep.yaml`` (or ``--config``) on one
cached train scene, each accepted pixel's height is compared with the rendered depth's world
height, at two stages: ``raw`` (levelled, before the lip guard) and ``filters`` (after the lip
guard: what reaches the height filters). Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_sweep_readings.py --seed 1008

Prints, per true-height band (true floor, 0.1-0.4 m / 0.4-0.8 m / deeper below it), how many
readings there are and how many read as floor (|h| <= floor_tolerance) or below it. The raw stage
alone overstates the lower levels read as floor: the cost window's fattening of the floor past a
lip (the guard drops it; tests/cues/test_multibaseline_sweep.py).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.bench.run import default_cache
from monohazard.bench.score import GroundTruth, ViewAccumulator
from monohazard.config import LoadedConfig, load_config
from monohazard.fusion.runner import run_sequence
from monohazard.io.sequence import Sequence
from monohazard.sim.suites import SUITE_RENDER, cached_scene_dir

BANDS = (
    ("true floor", -0.02, 0.02),
    ("0.1-0.4 m below", -0.4, -0.1),
    ("0.4-0.8 m below", -0.8, -0.4),
    ("deeper", -9.0, -0.8),
)


MASK_CLASSES = ("floor", "lower floor", "overhang", "obstacle", "other")
"""The rendered mask's classes, by code (codes past the last read as "other")."""


def scene_by_prefix(prefix: str, tool: str) -> Path:
    """The first cached scene folder ``<prefix>_*`` in the default cache (SystemExit naming ``tool`` when none)."""
    found = sorted(default_cache().glob(f"{prefix}_*"))
    if not found:
        raise SystemExit(f"{tool}: no rendered scene {prefix}_* in {default_cache()}")
    return found[0]


def capture_sweep_camera(store: dict[str, Any]) -> None:
    """Patch :func:`monohazard.cues.multibaseline_sweep.multibaseline_sweep` so that every sweep stores its
    work camera in ``store["camera"]`` and its first work row in ``store["row0"]``."""
    orig = mbs.multibaseline_sweep

    def sweep(*args: Any, **kw: Any) -> mbs.SweepVolume:
        vol = orig(*args, **kw)
        store["camera"], store["row0"] = args[3], vol.row0
        return vol

    mbs.multibaseline_sweep = sweep  # type: ignore[assignment]


@contextmanager
def captured_sweeps() -> Iterator[dict[str, Any]]:
    """Patch :func:`monohazard.cues.multibaseline_sweep.multibaseline_sweep` for the ``with`` block: every sweep
    stores its volume in ``store["vol"]``, its work camera in ``store["camera"]`` and all its positional
    arguments in ``store["args"]``; the original function is restored on exit."""
    orig = mbs.multibaseline_sweep
    store: dict[str, Any] = {}

    def wrapped(*args: Any, **kw: Any) -> mbs.SweepVolume:
        vol = orig(*args, **kw)
        store["vol"], store["camera"], store["args"] = vol, args[3], args
        return vol

    mbs.multibaseline_sweep = wrapped  # type: ignore[assignment]
    try:
        yield store
    finally:
        mbs.multibaseline_sweep = orig


def work_mask_classes(scene: Path, stamp: float, wc: Any, row0: int) -> NDArray[np.intp] | None:
    """Rendered mask class (index into :data:`MASK_CLASSES`) of the sweep's work region ``rows >= row0`` at
    frame ``stamp``, shape (rows - row0, w) at the work camera ``wc``'s size; None without a mask image."""
    p = scene / "masks" / f"{stamp:.6f}.png"
    if not p.exists():
        return None
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise SystemExit(f"{p}: not a readable mask image")
    mask = cv2.resize(raw, (wc.width, wc.height), interpolation=cv2.INTER_NEAREST)
    return np.clip(mask[row0:].astype(np.intp), 0, len(MASK_CLASSES) - 1)


def true_work_points(
    scene: Path, seq: Any, stamp: float, wc: Any, row0: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """Rendered truth of the sweep's work region ``rows >= row0`` at frame ``stamp``.

    Returns (true height in the world, m; horizontal range from the camera, m), each
    (rows - row0, w) with NaN where the depth image has no value; None without a depth image.
    """
    p = scene / "depth" / f"{stamp:.6f}.png"
    if not p.exists():
        return None
    world_T_cam, _ok = seq.groundtruth.at([stamp])
    raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if raw is None:
        raise SystemExit(f"{p}: not a readable depth image")
    d_src = raw.astype(np.float32) / seq.depth_scale
    # each work pixel takes the source pixel its centre falls in, u_s = floor((u + 0.5) sx), and the ray of that
    # source pixel's centre in work coordinates, u = (u_s + 0.5) / sx - 0.5 (the work camera is the scaled source
    # camera, PinholeCamera.scaled). cv2.resize's INTER_NEAREST takes floor(u sx) and leaves the work pixel's own ray:
    # half a source pixel off, which put the rendered floor 0.1-0.5 cm below z = 0 at 1-4 m (BENCHMARKS.md
    # "Floor bias at range, session 8").
    sy, sx = d_src.shape[0] / wc.height, d_src.shape[1] / wc.width
    v_src = np.minimum(np.floor((np.arange(row0, wc.height) + 0.5) * sy).astype(np.intp), d_src.shape[0] - 1)
    u_src = np.minimum(np.floor((np.arange(wc.width) + 0.5) * sx).astype(np.intp), d_src.shape[1] - 1)
    d = d_src[np.ix_(v_src, u_src)]
    vs, us = np.meshgrid((v_src + 0.5) / sy - 0.5, (u_src + 0.5) / sx - 0.5, indexing="ij")
    rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], -1)
    pts = rays * d[..., None]
    zt = np.where(d > 0, (pts @ world_T_cam[0][:3, :3].T)[..., 2] + world_T_cam[0][2, 3], np.nan)
    rng = np.where(d > 0, np.hypot(pts[..., 0], pts[..., 2]), np.nan)
    return zt, rng


def train_scene(seed: int) -> Path:
    """The train suite's own render of scene ``random_<seed>`` in the default cache (never a same-seed
    frame-rate variant, which a ``random_<seed>_*`` glob also matches); ConfigError naming the folder
    when it is not rendered."""
    return cached_scene_dir("random", int(seed), default_cache(), **SUITE_RENDER.get("train", {}))


def processed_views(
    gt: GroundTruth, seq: Any, loaded: LoadedConfig, state: dict[str, Any]
) -> tuple[ViewAccumulator, Callable[[Any, Any], None]]:
    """A view accumulator fed from the frames a run *processed*, and its ``on_frame`` hook.

    The hook adds each processed frame's ground-truth pose to the accumulator and stores
    ``state["world_T_odom"]`` (world_T_base @ inv(odom_T_base)) at the first one with a pose, as
    :func:`monohazard.bench.run.score_run` does for the maps; pass it as ``score_run(on_frame=...)``.
    """
    mounting = loaded.config.mounting.resolve(seq.mounting())
    cam_T_base = mounting.cam_T_base
    views = ViewAccumulator(gt, loaded.config.camera.resolve(loaded.source, seq.root), mounting)

    def on_frame(pipe: Any, res: Any) -> None:
        world_T_cam, ok = seq.groundtruth.at([res.stamp])
        if not ok[0]:
            return
        world_T_base = world_T_cam[0] @ cam_T_base
        views.add(world_T_base)
        if "world_T_odom" not in state:
            state["world_T_odom"] = world_T_base @ np.linalg.inv(res.odom_T_base)

    return views, on_frame


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--config", type=Path, default=Path("configs/bench/multibaseline_sweep.yaml"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_sweep_readings"))
    a = ap.parse_args()
    scene = train_scene(a.seed)
    seq = Sequence(scene)
    stats = {stage: np.zeros((len(BANDS), 3), np.int64) for stage in ("raw", "filters")}

    def on_frame(pipe: Any, res: Any) -> None:
        if "vol" not in captured or seq.groundtruth is None:
            return
        vol, wc = captured.pop("vol"), captured.pop("camera")
        cue = next(c for c, _ in pipe.cues if c.name == "multibaseline_sweep")
        tau = cue.cfg.evidence.floor_tolerance
        truth = true_work_points(scene, seq, res.stamp, wc, vol.row0)
        if truth is None:
            return
        zt = truth[0]
        levelled, _, _ = cue.level(vol, res.odom_T_base)
        for stage, v in (("raw", levelled), ("filters", cue._guard_lips(levelled))):
            h = v.height
            with np.errstate(invalid="ignore"):
                for b, (_n, lo, hi) in enumerate(BANDS):
                    m = (zt >= lo) & (zt < hi) & np.isfinite(h)
                    stats[stage][b] += [m.sum(), (m & (np.abs(h) <= tau)).sum(), (m & (h < -tau)).sum()]

    with captured_sweeps() as captured:
        run_sequence(scene, load_config(a.config), a.out, on_frame=on_frame)
    print(scene.name)
    for stage, t in stats.items():
        for (n, _lo, _hi), (tot, fl, below) in zip(BANDS, t, strict=True):
            print(f"{stage:8s} {n:16s} readings {tot:7d}  as floor {fl:7d} ({fl / max(tot, 1):.2f})  below {below:7d}")


if __name__ == "__main__":
    main()
