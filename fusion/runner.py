"""Running the pipeline over a sequence on disk and writing its outputs."""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from monohazard.costmap import combine_costs, logodds_to_cost, probability_to_occupancy
from monohazard.cues.base import HAZARD_CLASSES
from monohazard.errors import MonohazardError
from monohazard.fusion.pipeline import FrameResult, HazardPipeline
from monohazard.grids.logodds import sigmoid
from monohazard.grids.rolling import HazardGrid
from monohazard.io.maps import write_occupancy_map
from monohazard.io.sequence import FrameReadError, Sequence
from monohazard.io.trajectory import write_tum_trajectory

if TYPE_CHECKING:  # fusion sits below monohazard.config (tests/test_layers.py)
    from monohazard.config import LoadedConfig

log = logging.getLogger(__name__)


@dataclass
class RunSummary:
    """What a run did (also written to ``run.json``)."""

    input: str
    frames: int = 0
    skipped_frames: list[int] = field(default_factory=list)
    frames_without_motion: int = 0
    first_stamp: float | None = None
    wall_seconds: float = 0.0
    fps: float = 0.0
    ms_per_frame: dict[str, float] = field(default_factory=dict)
    lethal_cells: dict[str, int] = field(default_factory=dict)
    observed_cells: dict[str, int] = field(default_factory=dict)
    odometry_failures: dict[str, int] = field(default_factory=dict)
    error: str | None = None

    def line(self) -> str:
        lethal = ", ".join(f"{k} {v}" for k, v in self.lethal_cells.items())
        return (
            f"{self.frames} frames at {self.fps:.1f} fps; lethal cells: {lethal}; "
            f"skipped {len(self.skipped_frames)}; no motion on {self.frames_without_motion}"
        )


def grid_arrays(grid: HazardGrid, lethal_probability: float) -> dict[str, Any]:
    """The grid's layers as the arrays written to ``final.npz`` / ``frames/*.npz``."""
    out: dict[str, Any] = {}
    for h in HAZARD_CLASSES:
        out[f"{h.value}_logodds"] = grid.logodds[h].copy()
        out[f"{h.value}_observed"] = grid.observed[h].copy()
    out["resolution"] = grid.window.resolution
    out["origin_xy"] = np.array(grid.window.origin_xy)
    out["frame_id"] = "odom"
    out["lethal_probability"] = lethal_probability
    return out


def write_maps(grid: HazardGrid, out_dir: Path, lethal_probability: float) -> None:
    """map_server maps of each class and of the combined costmap (OccupancyGrid convention)."""
    maps = out_dir / "maps"
    res, origin = grid.window.resolution, grid.window.origin_xy
    costs = []
    for h in HAZARD_CLASSES:
        p = sigmoid(grid.logodds[h])
        write_occupancy_map(maps / h.value, probability_to_occupancy(p, grid.observed[h]), res, origin)
        costs.append(logodds_to_cost(grid.logodds[h], grid.observed[h], lethal_probability))
    combined = combine_costs(*costs)
    # Combined layer as OccupancyGrid: unknown -1, lethal 100, graded cost scaled to 0..99.
    occ = np.where(combined == 255, -1, np.where(combined == 254, 100, np.rint(combined / 252.0 * 99))).astype(np.int8)
    write_occupancy_map(maps / "costmap", occ, res, origin)
    np.save(maps / "costmap_nav2.npy", combined)


def run_sequence(
    input_dir: str | Path,
    loaded: LoadedConfig,
    out_dir: str | Path,
    *,
    max_frames: int | None = None,
    progress: bool = False,
    on_frame: Callable[[HazardPipeline, FrameResult], None] | None = None,
) -> RunSummary:
    """Run the pipeline over a sequence folder and write every output into ``out_dir``.

    Frames that cannot be read are skipped (listed in the summary). If the run stops on an
    error, everything computed up to the last good frame is still written, the error is
    recorded in ``run.json`` and re-raised.
    """
    seq = Sequence(input_dir)
    cfg = loaded.config
    camera = cfg.camera.resolve(loaded.source, seq.root)
    mounting = cfg.mounting.resolve(seq.mounting())
    pipe = HazardPipeline(loaded, camera, mounting)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames_dir = out / "frames"
    if cfg.output.frame_every:
        frames_dir.mkdir(exist_ok=True)
    summary = RunSummary(input=str(seq.root))
    stamps: list[float] = []
    poses: list[NDArray[np.float64]] = []
    lp = cfg.grid.lethal_probability
    entries = seq.entries[:max_frames]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(entries), unit="frame", leave=False)
    t0 = time.perf_counter()
    try:
        for entry in entries:
            try:
                frame = seq.read(entry, with_depth=pipe.needs_depth)
            except FrameReadError as exc:
                log.warning("%s", exc)
                summary.skipped_frames.append(entry.index)
                continue
            res = pipe.process(frame)
            if summary.first_stamp is None:
                summary.first_stamp = frame.stamp
            stamps.append(frame.stamp)
            poses.append(res.odom_T_base)
            summary.frames += 1
            if cfg.output.frame_every and summary.frames % cfg.output.frame_every == 0:
                arrs = grid_arrays(pipe.grid, lp)
                np.savez_compressed(
                    frames_dir / f"{entry.index:06d}.npz", odom_T_base=res.odom_T_base, stamp=frame.stamp, **arrs
                )
            if on_frame is not None:
                on_frame(pipe, res)
            if bar is not None:
                bar.update(1)
    except MonohazardError as exc:
        summary.error = str(exc)
        raise
    finally:
        if bar is not None:
            bar.close()
        summary.wall_seconds = time.perf_counter() - t0
        summary.fps = summary.frames / summary.wall_seconds if summary.wall_seconds > 0 else 0.0
        _finish(pipe, summary, out, stamps, poses, lp, loaded)
    return summary


def _finish(
    pipe: HazardPipeline,
    summary: RunSummary,
    out: Path,
    stamps: list[float],
    poses: list[NDArray[np.float64]],
    lp: float,
    loaded: LoadedConfig,
) -> None:
    """Write the final maps and the summary (also after an error)."""
    with pipe.timer.stage("output"):
        np.savez_compressed(out / "final.npz", **grid_arrays(pipe.grid, lp))
        if loaded.config.output.maps:
            write_maps(pipe.grid, out, lp)
        if stamps:
            write_tum_trajectory(out / "trajectory.txt", stamps, np.asarray(poses))
    summary.ms_per_frame = pipe.timer.ms_per_frame()
    summary.frames_without_motion = pipe.frames_without_motion
    summary.odometry_failures = dict(pipe.odometry.failures)
    thr = float(np.log(lp / (1 - lp)))
    for h in HAZARD_CLASSES:
        summary.lethal_cells[h.value] = int(np.count_nonzero(pipe.grid.logodds[h] >= thr))
        summary.observed_cells[h.value] = int(np.count_nonzero(pipe.grid.observed[h]))
    doc = asdict(summary)
    doc["config"] = loaded.config.model_dump(mode="json")
    doc["config_file"] = str(loaded.source)
    doc["camera"] = {
        "fx": pipe.camera.fx,
        "fy": pipe.camera.fy,
        "cx": pipe.camera.cx,
        "cy": pipe.camera.cy,
        "width": pipe.camera.width,
        "height": pipe.camera.height,
    }
    doc["mounting"] = asdict(pipe.mounting)
    doc["health"] = pipe.health_summary()  # per-cue gating / failures, odometry sources, unhealthy frames
    (out / "run.json").write_text(json.dumps(doc, indent=2))
