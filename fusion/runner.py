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

from monohazard.costmap import combine_costs, layer_occupancies, logodds_to_cost
from monohazard.cues.base import HAZARD_CLASSES
from monohazard.errors import MonohazardError
from monohazard.fusion.pipeline import FrameResult, HazardPipeline
from monohazard.grids.rolling import HazardGrid
from monohazard.io.maps import write_occupancy_map
from monohazard.io.readers.base import ReaderOptions
from monohazard.io.readers.prepare import open_run_input
from monohazard.io.sequence import FrameReadError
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
    input_format: str = ""
    mounting_source: str = ""
    distortion: str = "none"
    path_length_m: float = 0.0
    warnings: list[str] = field(default_factory=list)
    error: str | None = None

    def line(self) -> str:
        lethal = ", ".join(f"{k} {v}" for k, v in self.lethal_cells.items())
        text = (
            f"{self.frames} frames at {self.fps:.1f} fps; lethal cells: {lethal}; "
            f"skipped {len(self.skipped_frames)}; no motion on {self.frames_without_motion}"
        )
        return text + "".join(f"\nWARNING: {w}" for w in self.warnings)


def motion_warnings(frames: int, frames_without_motion: int, path_length_m: float) -> list[str]:
    """Loud notes for a run whose robot never moved or that had no motion on most frames."""
    out = []
    if frames >= 2 and frames_without_motion > frames // 2:
        out.append(
            f"no motion estimate on {frames_without_motion} of {frames} frames: the motion cues gave no "
            "evidence there and the grid did not move (input without poses and visual odometry failing?)"
        )
    if frames >= 2 and path_length_m < 0.05:
        out.append(
            f"the robot never moved (path {path_length_m:.3f} m over {frames} frames): the maps hold "
            "single-view evidence only; check the odometry sources and the input's poses"
        )
    return out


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
    layers = {h.value: (grid.logodds[h], grid.observed[h]) for h in HAZARD_CLASSES}
    for name, occ in layer_occupancies(layers, lethal_probability).items():
        write_occupancy_map(maps / name, occ, res, origin)
    costs = [logodds_to_cost(grid.logodds[h], grid.observed[h], lethal_probability) for h in HAZARD_CLASSES]
    combined = combine_costs(*costs)
    np.save(maps / "costmap_nav2.npy", combined)


def run_sequence(
    input_dir: str | Path,
    loaded: LoadedConfig,
    out_dir: str | Path,
    *,
    max_frames: int | None = None,
    progress: bool = False,
    on_frame: Callable[[HazardPipeline, FrameResult], None] | None = None,
    input_format: str | None = None,
    reader_options: ReaderOptions | None = None,
) -> RunSummary:
    """Run the pipeline over a sequence folder and write every output into ``out_dir``.

    Frames that cannot be read are skipped (listed in the summary). If the run stops on an
    error, everything computed up to the last good frame is still written, the error is
    recorded in ``run.json`` and re-raised.
    """
    seq = open_run_input(input_dir, loaded, input_format, reader_options)
    cfg = loaded.config
    camera, mounting = seq.camera, seq.mounting  # camera: undistorted pinhole (the reader undistorts frames)
    if not seq.has_poses and cfg.odometry.sources[0].kind == "external" and len(cfg.odometry.sources) == 1:
        log.warning("%s has no poses and odometry.sources is external only: add '- kind: vo'", seq.source.root)
    pipe = HazardPipeline(loaded, camera, mounting)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frames_dir = out / "frames"
    if cfg.output.frame_every:
        frames_dir.mkdir(exist_ok=True)
    summary = RunSummary(input=str(seq.source.root), input_format=seq.format, mounting_source=seq.mounting_source)
    cal = seq.calibrated_camera
    if cal.has_distortion:
        summary.distortion = f"{cal.distortion_model} {list(cal.dist)} (frames undistorted before the pipeline)"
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
        seq.close()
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
    if len(poses) >= 2:
        xyz = np.asarray(poses)[:, :3, 3]
        summary.path_length_m = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
    summary.warnings = motion_warnings(summary.frames, summary.frames_without_motion, summary.path_length_m)
    for w in summary.warnings:
        log.warning("%s", w)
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
