"""Running the pipeline over a sequence on disk and writing its outputs.

Reliability policy (docs/SAFETY.md):

* one bad frame (undecodable, another size, 16-bit, grey in a colour sequence, a non-finite,
  duplicated or backward time stamp, an error inside the pipeline) skips that frame, logged
  at WARNING with the frame and the reason and listed in ``run.json``; the run goes on;
* SIGINT and SIGTERM finish the current frame, write every output and end the run with
  ``ended: "interrupted by SIGTERM"`` (the CLI exits 128 + signal number); a second signal
  of the same kind ends the process at once (the outputs on disk stay complete);
* every output file is written to a temporary file and renamed into place, so a kill -9 at
  any moment leaves each output file either absent or complete; ``run.json`` is written
  first with ``ended: "running"`` and rewritten last, so it tells how the run ended;
* degraded operation (frames skipped, cues that did not run, odometry failures, stamp gaps,
  refused pose rows) is counted in ``run.json``, named in the summary line, and recorded
  per frame in ``frames.jsonl``.
"""

from __future__ import annotations

import io
import json
import logging
import shutil
import signal
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any, TextIO

import numpy as np
from numpy.typing import NDArray

from monohazard.costmap import combine_costs, layer_occupancies, logodds_to_cost
from monohazard.cues.base import HAZARD_CLASSES
from monohazard.errors import ConfigError, MonohazardError, OutputError
from monohazard.frame import Frame
from monohazard.fusion.pipeline import GATE_REPEATED_VIEWPOINT, FrameResult, HazardPipeline
from monohazard.geometry.transforms import to_tum
from monohazard.grids.rolling import HazardGrid
from monohazard.io.maps import atomic_output, atomic_write_bytes, write_occupancy_map
from monohazard.io.readers.base import ReaderOptions
from monohazard.io.readers.prepare import RunInput, open_run_input
from monohazard.io.sequence import FrameReadError
from monohazard.io.validate import (
    FrameRejectedError,
    ImageQualityGate,
    StampGate,
    check_camera,
    check_camera_matches_image,
    keep_ends,
)
from monohazard.odometry.chain import SpeedLimitError

if TYPE_CHECKING:  # fusion sits below monohazard.config (tests/test_layers.py)
    from monohazard.config import LoadedConfig

log = logging.getLogger(__name__)

#: What a run writes into its output folder (``--overwrite`` removes exactly these first).
OUTPUT_NAMES = (
    "run.json",
    "final.npz",
    "trajectory.txt",
    "trajectory.txt.partial",
    "frames.jsonl",
    "frames.jsonl.partial",
    "maps",
    "frames",
    "hazards",  # --mcap bag folder
    "overlay",  # --overlay pictures
)

SIGNAL_NAMES: dict[int, str] = {int(signal.SIGINT): "SIGINT", int(signal.SIGTERM): "SIGTERM"}


#: Odometry sources that measure the pose (SLAM / motion capture / ground truth). A speed-limit
#: stop from one of them means the configured limit does not fit the vehicle: the run stops with
#: the setting named. Every other source estimates motion from the images (VO, image transform):
#: a stretch of over-limit steps there is the estimate going wrong, and the run goes on.
MEASURED_SOURCES = frozenset({"external"})


class NoFrameProcessedError(MonohazardError):
    """Every frame of the input was refused (the reasons are in ``run.json``'s ``skipped``)."""


@dataclass
class RunSummary:
    """What a run did (also written to ``run.json``)."""

    input: str
    frames: int = 0
    #: per-frame lists keep their first and last MAX_LISTED_EACH_END (50) entries
    #: (monohazard.io.validate.keep_ends): memory and run.json stay flat however many frames are
    #: faulty; the ``*_count`` fields count them all
    skipped_frames: list[int] = field(default_factory=list)
    skipped: list[dict[str, Any]] = field(default_factory=list)
    skipped_count: int = 0
    skipped_kinds: dict[str, int] = field(default_factory=dict)
    frames_without_motion: int = 0
    first_stamp: float | None = None
    wall_seconds: float = 0.0
    fps: float = 0.0
    ms_per_frame: dict[str, float] = field(default_factory=dict)  # wall clock per stage
    cpu_ms_per_frame: dict[str, float] = field(default_factory=dict)  # the pipeline thread's CPU time per stage
    lethal_cells: dict[str, int] = field(default_factory=dict)
    observed_cells: dict[str, int] = field(default_factory=dict)
    odometry_failures: dict[str, int] = field(default_factory=dict)
    odometry_rejected_jumps: dict[str, int] = field(default_factory=dict)
    odometry_sources: dict[str, int] = field(default_factory=dict)
    frames_without_valid_odometry: int = 0
    cue_frames: dict[str, int] = field(default_factory=dict)
    frames_degraded: int = 0
    cue_failures: dict[str, int] = field(default_factory=dict)
    stamp_gaps: list[dict[str, float]] = field(default_factory=list)
    stamp_gap_count: int = 0
    longest_stamp_gap: float = 0.0
    dropped_frames: int = 0
    exposure_jumps: list[int] = field(default_factory=list)
    exposure_jump_count: int = 0
    #: stretches of over-limit steps of an estimated odometry source (the run went on; MEASURED_SOURCES)
    speed_limit_stretches: list[str] = field(default_factory=list)
    speed_limit_stretch_count: int = 0
    repeated_viewpoint_frames: int = 0
    refused_pose_rows: list[str] = field(default_factory=list)
    faults: list[str] = field(default_factory=list)
    ended: str = "running"
    exit_signal: int | None = None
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
            f"skipped {self.skipped_count}; no motion on {self.frames_without_motion}"
        )
        if self.faults:
            text += "; DEGRADED: " + "; ".join(self.faults)
        if self.ended != "completed":
            text += f"; run {self.ended}"
        return text + "".join(f"\nWARNING: {w}" for w in self.warnings)

    def skip(self, index: int, reason: str) -> None:
        log.warning("frame %d skipped: %s", index, reason)
        self.skipped_count += 1
        kind = _reason_kind(reason)
        self.skipped_kinds[kind] = self.skipped_kinds.get(kind, 0) + 1
        self.skipped_frames.append(index)
        self.skipped.append({"frame": index, "reason": reason})
        keep_ends(self.skipped_frames)
        keep_ends(self.skipped)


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


def _entry_path(entry: Any) -> Path:
    """What names a frame in messages: its image file, else ``frame N`` (bags, videos)."""
    rgb = getattr(entry, "rgb", None)
    return Path(rgb) if rgb is not None else Path(f"frame {entry.index}")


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
    out["free_probability"] = grid.params.free_probability
    out["free_margin_cells"] = grid.params.free_margin_cells
    return out


def save_npz(path: Path, **arrays: Any) -> None:
    """``np.savez_compressed`` through a temporary file renamed into place."""
    with atomic_output(path) as fh:
        np.savez_compressed(fh, **arrays)


def write_maps(grid: HazardGrid, out_dir: Path, lethal_probability: float) -> None:
    """map_server maps of each class and of the combined costmap (OccupancyGrid convention)."""
    maps = out_dir / "maps"
    res, origin = grid.window.resolution, grid.window.origin_xy
    layers = {h.value: (grid.logodds[h], grid.observed[h]) for h in HAZARD_CLASSES}
    pf, margin = grid.params.free_probability, grid.params.free_margin_cells
    for name, occ in layer_occupancies(layers, lethal_probability, pf, margin).items():
        write_occupancy_map(maps / name, occ, res, origin)
    costs = [logodds_to_cost(grid.logodds[h], grid.observed[h], lethal_probability, pf, margin) for h in HAZARD_CLASSES]
    combined = combine_costs(*costs)
    buf = io.BytesIO()
    np.save(buf, combined)
    atomic_write_bytes(maps / "costmap_nav2.npy", buf.getvalue())


def prepare_output(out: Path, overwrite: bool) -> None:
    """Make ``out`` ready for a run: a fresh folder, or (``overwrite``) one whose earlier outputs are removed.

    Raises
    ------
    OutputError
        ``out`` is a file, cannot be created or written, or holds an earlier run's outputs
        and ``overwrite`` is False.
    """
    if out.exists() and not out.is_dir():
        raise OutputError(out, "--out exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(out, f"cannot create output folder: {exc.strerror}") from exc
    present = [name for name in OUTPUT_NAMES if (out / name).exists()]
    if present and not overwrite:
        raise OutputError(
            out, f"holds the outputs of an earlier run ({', '.join(present)}); use a fresh --out or --overwrite"
        )
    try:
        probe = out / f".monohazard-write-test-{threading.get_ident()}"
        probe.write_bytes(b"")
        probe.unlink()
        for name in present:  # stale files of an earlier run must not sit among the new ones
            target = out / name
            if target.is_dir():
                shutil.rmtree(target)
            else:
                target.unlink()
    except OSError as exc:
        raise OutputError(out, f"output folder is not writable: {exc.strerror}") from exc


class _StopRequest:
    """SIGINT / SIGTERM handlers that ask the frame loop to stop after the current frame."""

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        if self.signum == signum:  # the second identical signal: stop at once, default action
            signal.signal(signum, self._previous.get(signum, signal.SIG_DFL))
            signal.raise_signal(signum)
            return
        self.signum = signum
        log.warning("%s received: finishing the current frame and writing the outputs", SIGNAL_NAMES[signum])

    @contextmanager
    def installed(self) -> Iterator[_StopRequest]:
        if threading.current_thread() is not threading.main_thread():
            yield self  # signal handlers can only be set from the main thread
            return
        for s in SIGNAL_NAMES:
            self._previous[s] = signal.signal(s, self._handle)
        try:
            yield self
        finally:
            for s, h in self._previous.items():
                signal.signal(s, h)


def _resolve_camera(seq: RunInput, loaded: LoadedConfig) -> tuple[Any, str | Path]:
    """The pipeline's camera (checked) and where its calibration came from."""
    cam_cfg = loaded.config.camera
    root = seq.source.root
    if cam_cfg.fx is not None:
        source: str | Path = f"{loaded.source} (camera section)"
    elif cam_cfg.camera_info not in (None, "auto"):
        p = Path(cam_cfg.camera_info)
        source = p if p.is_absolute() else loaded.source.parent / p
    elif root.is_dir() and (root / "camera_info.yaml").exists():
        source = root / "camera_info.yaml"
    else:
        source = f"{root} (its calibration)"
    check_camera(seq.calibrated_camera, source)
    return seq.camera, source


def run_sequence(
    input_dir: str | Path,
    loaded: LoadedConfig,
    out_dir: str | Path,
    *,
    max_frames: int | None = None,
    progress: bool = False,
    on_frame: Callable[[HazardPipeline, FrameResult], None] | None = None,
    overwrite: bool = True,
    max_stamp_gap: float = 1.0,
    input_format: str | None = None,
    reader_options: ReaderOptions | None = None,
) -> RunSummary:
    """Run the pipeline over a sequence folder and write every output into ``out_dir``.

    Frames that cannot be used are skipped (listed in the summary with the reason). SIGINT /
    SIGTERM end the loop after the current frame (``summary.exit_signal`` is set). If the
    run stops on an error, everything computed up to the last good frame is still written,
    the error is recorded in ``run.json`` and re-raised.

    Parameters
    ----------
    overwrite : bool
        Remove an earlier run's outputs from ``out_dir`` first; when False such a folder is
        refused (the CLI's default without ``--overwrite``).
    max_stamp_gap : float
        Seconds between accepted frames beyond which the step is recorded as a gap.
    input_format, reader_options
        How to read ``input_dir`` (folder, bag, video, EuRoC, KITTI: docs/DATASET.md); None =
        the config's ``input`` section, the format detected.
    """
    if max_frames is not None and max_frames < 0:
        raise ConfigError("--max-frames", f"expected a number >= 0, got {max_frames}")
    seq = open_run_input(input_dir, loaded, input_format, reader_options)
    cfg = loaded.config
    # the pipeline's camera is the undistorted pinhole: the input layer undistorts every frame
    camera, camera_source = _resolve_camera(seq, loaded)
    mounting = seq.mounting
    if not seq.has_poses and len(cfg.odometry.sources) == 1 and cfg.odometry.sources[0].kind == "external":
        log.warning("%s has no poses and odometry.sources is external only: add '- kind: vo'", seq.source.root)
    out = Path(out_dir)
    prepare_output(out, overwrite)
    pipe = HazardPipeline(loaded, camera, mounting)
    frames_dir = out / "frames"
    if cfg.output.frame_every:
        frames_dir.mkdir(exist_ok=True)
    summary = RunSummary(input=str(seq.source.root), input_format=seq.format, mounting_source=seq.mounting_source)
    cal = seq.calibrated_camera
    if cal.has_distortion:
        summary.distortion = f"{cal.distortion_model} {list(cal.dist)} (frames undistorted before the pipeline)"
    if seq.source.groundtruth is not None:
        summary.refused_pose_rows = list(getattr(seq.source.groundtruth, "rejected", []))
    writer = _Outputs(pipe, summary, out, loaded, camera_source)
    writer.write_run_json()  # ended: "running" until the run ends
    gate = StampGate(max_gap=max_stamp_gap)
    entries = seq.entries[:max_frames]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(entries), unit="frame", leave=False)
    stop = _StopRequest()
    checkpoint_every = cfg.output.checkpoint_every
    t0 = time.perf_counter()
    try:
        with stop.installed(), (out / "frames.jsonl.partial").open("w") as frame_log:
            for entry in entries:
                if stop.signum is not None:
                    break
                done = _run_frame(seq, pipe, entry, gate, summary, writer, frame_log, camera, camera_source)
                if bar is not None:
                    bar.update(1)
                if done is None:
                    continue
                frame, res = done
                if cfg.output.frame_every and summary.frames % cfg.output.frame_every == 0:
                    save_npz(
                        frames_dir / f"{entry.index:06d}.npz",
                        odom_T_base=res.odom_T_base,
                        stamp=frame.stamp,
                        **grid_arrays(pipe.grid, cfg.grid.lethal_probability),
                    )
                if on_frame is not None:
                    on_frame(pipe, res)
                if checkpoint_every and summary.frames % checkpoint_every == 0:
                    summary.wall_seconds = time.perf_counter() - t0
                    writer.write_all()
        if stop.signum is not None:
            summary.exit_signal = stop.signum
            summary.ended = f"interrupted by {SIGNAL_NAMES[stop.signum]}"
        elif summary.frames == 0 and entries:
            raise NoFrameProcessedError(
                f"{seq.source.root}: no frame could be processed ({len(summary.skipped)} skipped)"
            )
        else:
            summary.ended = "completed"
    except BaseException as exc:
        summary.error = str(exc) if isinstance(exc, MonohazardError) else f"{type(exc).__name__}: {exc}"
        summary.ended = f"error: {summary.error}"
        raise
    finally:
        seq.close()
        if bar is not None:
            bar.close()
        summary.wall_seconds = time.perf_counter() - t0
        summary.fps = summary.frames / summary.wall_seconds if summary.wall_seconds > 0 else 0.0
        summary.stamp_gaps = [{"frame": i, "seconds": round(dt, 6)} for i, dt in gate.gaps]
        summary.stamp_gap_count, summary.longest_stamp_gap = gate.gap_count, round(gate.longest_gap, 6)
        summary.dropped_frames = gate.dropped
        summary.exposure_jumps = list(writer.quality.exposure_jumps)
        summary.exposure_jump_count = writer.quality.exposure_jump_count
        writer.write_all()
        writer.close()
        partial = out / "frames.jsonl.partial"
        if partial.exists():
            partial.replace(out / "frames.jsonl")
    return summary


def _run_frame(
    seq: RunInput,
    pipe: HazardPipeline,
    entry: Any,
    gate: StampGate,
    summary: RunSummary,
    writer: _Outputs,
    frame_log: TextIO,
    camera: Any,
    camera_source: str | Path,
) -> tuple[Frame, FrameResult] | None:
    """One frame: gate, read, check, process, record. None when the frame was skipped."""
    name = _entry_path(entry)
    try:
        gate.check(entry.index, entry.stamp, name)
        frame = seq.read(entry, with_depth=pipe.needs_depth)
    except (FrameReadError, FrameRejectedError) as exc:
        reason = exc.reason if isinstance(exc, FrameRejectedError) else exc.detail.split(": ", 1)[-1]
        summary.skip(entry.index, f"{name.name}: {reason}")
        _log_frame(frame_log, {"frame": entry.index, "skipped": reason})
        return None
    shape = frame.gray.shape
    if shape != (camera.height, camera.width):
        if summary.frames == 0:
            # the first readable frames decide whether the calibration belongs to this sequence:
            # three of them of another size than calibrated is a calibration error, not a bad frame
            writer.size_mismatches += 1
            if writer.size_mismatches >= 3:
                check_camera_matches_image(camera, shape, camera_source)
        reason = f"image is {shape[1]}x{shape[0]}, camera calibration says {camera.width}x{camera.height}"
        summary.skip(entry.index, f"{name.name}: {reason}")
        _log_frame(frame_log, {"frame": entry.index, "skipped": reason})
        return None
    try:
        writer.quality.check(entry.index, frame.gray, name, frame.depth)
    except FrameRejectedError as exc:
        summary.skip(entry.index, f"{name.name}: {exc.reason}")
        _log_frame(frame_log, {"frame": entry.index, "skipped": exc.reason})
        return None
    try:
        res = pipe.process(frame)
    except SpeedLimitError as exc:
        if exc.source_name in MEASURED_SOURCES:
            # not a bad frame: the configured limit does not fit the vehicle; stop with the setting named
            raise ConfigError(writer.loaded.source, f"frame {entry.index}: {exc}") from exc
        # an estimated motion that read too fast 10 times in a row is the estimate going wrong: each of
        # those motions was refused (no evidence placed); restart the cues' keyframes and trackers
        # (their baselines span the wrong stretch) and go on with the next frame
        for cue, _weight in pipe.cues:
            cue.reset()
        pipe.products.reset()
        summary.speed_limit_stretch_count += 1
        summary.speed_limit_stretches.append(f"frame {entry.index}: {exc.detail}")
        keep_ends(summary.speed_limit_stretches)
        summary.skip(entry.index, f"odometry: {exc.source_name} over odometry.max_speed for 10 steps (cues restarted)")
        _log_frame(frame_log, {"frame": entry.index, "skipped": f"odometry: {exc.detail}"})
        return None
    except MonohazardError as exc:
        summary.skip(entry.index, f"pipeline: {exc}")
        _log_frame(frame_log, {"frame": entry.index, "skipped": f"pipeline: {exc}"})
        return None
    if summary.first_stamp is None:
        summary.first_stamp = frame.stamp
    writer.add_pose(frame.stamp, res.odom_T_base)
    summary.frames += 1
    odo = pipe.odometry.status
    source = res.odometry_source or "none"
    summary.odometry_sources[source] = summary.odometry_sources.get(source, 0) + 1
    if not odo.valid:
        summary.frames_without_valid_odometry += 1
    for cue_name in res.cues_run:
        summary.cue_frames[cue_name] = summary.cue_frames.get(cue_name, 0) + 1
    if not res.healthy:
        summary.frames_degraded += 1
    if GATE_REPEATED_VIEWPOINT in res.cues_gated.values():
        summary.repeated_viewpoint_frames += 1
    _log_frame(
        frame_log,
        {
            "frame": entry.index,
            "stamp": frame.stamp,
            "odometry": source,
            "odometry_valid": odo.valid,
            "pose_vouched": res.pose_vouched,
            "odometry_failures": odo.failures,
            "cues": res.cues_run,
            "cues_gated": res.cues_gated,
            "cues_failed": res.cues_failed,
            "cues_silent": res.cues_silent,
            "healthy": res.healthy,
        },
    )
    return frame, res


def _log_frame(fh: TextIO, record: dict[str, Any]) -> None:
    fh.write(json.dumps(record) + "\n")


class _Outputs:
    """Writes the final maps, the trajectory and ``run.json`` (each file atomically)."""

    def __init__(
        self, pipe: HazardPipeline, summary: RunSummary, out: Path, loaded: LoadedConfig, camera_source: str | Path
    ) -> None:
        self.pipe = pipe
        self.summary = summary
        self.out = out
        self.loaded = loaded
        self.camera_source = str(camera_source)
        # the trajectory is streamed to disk (memory stays flat over long runs) and copied into place
        self._trajectory = (out / "trajectory.txt.partial").open("w")
        self._trajectory.write("# timestamp tx ty tz qx qy qz qw\n")
        self._poses = 0
        self._path_length = 0.0  # m, summed frame to frame
        self._last_xyz: NDArray[np.float64] | None = None
        self.size_mismatches = 0
        self.quality = ImageQualityGate()

    def write_all(self) -> None:
        """Maps first, ``run.json`` last: a reader that finds ``ended`` set finds complete maps."""
        pipe, out, lp = self.pipe, self.out, self.loaded.config.grid.lethal_probability
        with pipe.timer.stage("output"):
            save_npz(out / "final.npz", **grid_arrays(pipe.grid, lp))
            if self.loaded.config.output.maps:
                write_maps(pipe.grid, out, lp)
            if self._poses:
                self._trajectory.flush()
                with atomic_output(out / "trajectory.txt") as fh:
                    fh.write((out / "trajectory.txt.partial").read_bytes())
        self._update_counts()
        self.write_run_json()

    def add_pose(self, stamp: float, odom_T_base: NDArray[np.float64]) -> None:
        self._trajectory.write(f"{stamp:.6f} " + " ".join(f"{v:.9f}" for v in to_tum(odom_T_base)) + "\n")
        self._poses += 1
        xyz = odom_T_base[:3, 3].copy()
        if self._last_xyz is not None:
            self._path_length += float(np.linalg.norm(xyz - self._last_xyz))
        self._last_xyz = xyz

    def close(self) -> None:
        self._trajectory.close()
        (self.out / "trajectory.txt.partial").unlink(missing_ok=True)

    def _update_counts(self) -> None:
        s, pipe = self.summary, self.pipe
        lp = self.loaded.config.grid.lethal_probability
        s.ms_per_frame = pipe.timer.ms_per_frame()
        s.cpu_ms_per_frame = pipe.timer.cpu_ms_per_frame()
        s.frames_without_motion = pipe.frames_without_motion
        s.odometry_failures = dict(pipe.odometry.failures)
        s.odometry_rejected_jumps = dict(pipe.odometry.rejected_jumps)
        thr = float(np.log(lp / (1 - lp)))
        for h in HAZARD_CLASSES:
            s.lethal_cells[h.value] = int(np.count_nonzero(pipe.grid.logodds[h] >= thr))
            s.observed_cells[h.value] = int(np.count_nonzero(pipe.grid.observed[h]))
        s.cue_failures = dict(pipe.health.cue_failures)
        s.faults = describe_faults(s)
        s.path_length_m = self._path_length
        s.warnings = motion_warnings(s.frames, s.frames_without_motion, s.path_length_m)

    def write_run_json(self) -> None:
        pipe = self.pipe
        doc = asdict(self.summary)
        doc["config"] = self.loaded.config.model_dump(mode="json")
        doc["config_file"] = str(self.loaded.source)
        doc["camera"] = {
            "fx": pipe.camera.fx,
            "fy": pipe.camera.fy,
            "cx": pipe.camera.cx,
            "cy": pipe.camera.cy,
            "width": pipe.camera.width,
            "height": pipe.camera.height,
            "source": self.camera_source,
        }
        doc["mounting"] = asdict(pipe.mounting)
        doc["health"] = pipe.health_summary()  # per-cue gating / failures, odometry sources, unhealthy frames
        atomic_write_bytes(self.out / "run.json", json.dumps(doc, indent=2).encode())


def describe_faults(s: RunSummary) -> list[str]:
    """One short sentence per kind of degraded operation in the run (empty for a clean run).

    A cue that gave no evidence on a frame by its own schedule (``every_n_frames``, no
    baseline yet) is not a fault; which cues ran on each frame is in ``frames.jsonl`` and the
    per-cue frame counts in ``cue_frames``.
    """
    faults: list[str] = []
    if s.skipped_count:
        kinds = Counter(s.skipped_kinds)
        detail = ", ".join(f"{n} {k}" for k, n in kinds.most_common())
        faults.append(f"{s.skipped_count} frame(s) skipped ({detail})")
    bad_odo = {k: v for k, v in s.odometry_failures.items() if v}
    if bad_odo:
        faults.append("odometry failures: " + ", ".join(f"{k} {v}" for k, v in bad_odo.items()))
    jumps = {k: v for k, v in s.odometry_rejected_jumps.items() if v}
    if jumps:
        faults.append("pose jumps rejected: " + ", ".join(f"{k} {v}" for k, v in jumps.items()))
    if s.frames_without_valid_odometry:
        faults.append(f"{s.frames_without_valid_odometry} frame(s) without valid odometry")
    if s.stamp_gap_count:
        faults.append(f"{s.stamp_gap_count} time-stamp gap(s) (longest {s.longest_stamp_gap:.2f} s)")
    failed = {k: v for k, v in s.cue_failures.items() if v}
    if failed:
        faults.append("cue failures: " + ", ".join(f"{k} {v}" for k, v in failed.items()))
    if s.dropped_frames:
        faults.append(f"~{s.dropped_frames} dropped frame(s) (stamp steps longer than the frame interval)")
    if s.exposure_jump_count:
        faults.append(f"{s.exposure_jump_count} exposure jump(s) (first at frame {s.exposure_jumps[0]})")
    if s.speed_limit_stretch_count:
        faults.append(
            f"{s.speed_limit_stretch_count} stretch(es) of estimated motion over odometry.max_speed "
            f"(motions refused, cues restarted; first: {s.speed_limit_stretches[0]})"
        )
    if s.repeated_viewpoint_frames:
        faults.append(
            f"{s.repeated_viewpoint_frames} frame(s) at a repeated viewpoint (the robot did not move: "
            "no evidence added)"
        )
    if s.refused_pose_rows:
        faults.append(f"{len(s.refused_pose_rows)} pose row(s) refused ({s.refused_pose_rows[0]})")
    return faults


def _reason_kind(reason: str) -> str:
    r = reason.lower()
    for key, kind in (
        ("duplicates", "duplicated stamp"),
        ("before the previous", "backward stamp"),
        ("time stamp is", "non-finite stamp"),
        ("cannot decode", "undecodable"),
        ("file missing", "missing file"),
        ("camera calibration says", "wrong size"),
        ("-bit", "wrong bit depth"),
        ("grey image", "grey"),
        ("no texture", "dark without texture"),
        ("too dark", "dark"),
        ("over-exposed", "over-exposed"),
        ("without contrast", "uniform"),
        ("blurred", "blurred"),
        ("noisy", "noisy"),
        ("repeats frame", "repeated image"),
        ("odometry.max_speed", "odometry over the speed limit"),
        ("pipeline", "pipeline error"),
    ):
        if key in r:
            return kind
    return "other"
