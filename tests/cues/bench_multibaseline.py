"""Per-stage time of the multibaseline_sweep cue on a rendered sequence, one OpenCV thread.

Run: ``PYTHONPATH=. python tests/cues/bench_multibaseline.py SEQUENCE_DIR [N_FRAMES]`` (e.g. a
scene of the standard suite under ``~/.cache/monohazard/scenes``). Prints, per stage, the median
CPU milliseconds of a run (process CPU time, so other jobs on the machine inflate it less than
wall time), the share of frames on which the cue runs (one keyframe per ``spacing`` of travel),
and the mean cost per frame.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import cv2
import numpy as np

from monohazard.cues.base import CueSetup, FrameContext
from monohazard.cues.multibaseline_sweep import MultiBaselineSweepConfig, MultiBaselineSweepCue
from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import invert
from monohazard.grids.rolling import HazardGrid
from monohazard.io.sequence import Sequence
from monohazard.odometry.base import MotionEstimate


def main(seq_dir: Path, n_frames: int) -> None:
    cv2.setNumThreads(1)
    seq = Sequence(seq_dir)
    camera = seq.camera()
    if camera is None:
        raise SystemExit(f"{seq_dir}: needs camera_info.yaml")
    mounting = seq.mounting() or Mounting(height=1.0)
    cue = MultiBaselineSweepCue(MultiBaselineSweepConfig(), CueSetup(camera, mounting, 0.05))
    grid = HazardGrid(0.05, 12.0)
    if seq.groundtruth is None:
        raise SystemExit(f"{seq_dir}: needs groundtruth.txt for the poses")
    frames = list(seq.frames())[:n_frames]
    P, _ = seq.groundtruth.at([f.stamp for f in frames])
    cam_T_base = mounting.cam_T_base
    first = P[0] @ cam_T_base
    stages: dict[str, list[float]] = {}
    total: list[float] = []
    prev = None
    for frame, world_T_cam in zip(frames, P, strict=True):
        pose = invert(first) @ world_T_cam @ cam_T_base
        grid.move_to(float(pose[0, 3]), float(pose[1, 3]))
        motion = MotionEstimate(pose, np.eye(4) if prev is None else invert(prev) @ pose, np.eye(6) * 1e-8, "gt")
        t0 = time.process_time()
        obs = cue.observe(FrameContext(frame, frame, motion, grid.window, pose))
        dt = 1e3 * (time.process_time() - t0)
        prev = pose
        total.append(dt)
        if obs is None and cue.last is None:
            continue
        for k, v in cue.stage_ms.items():
            stages.setdefault(k, []).append(v)
    runs = len(next(iter(stages.values()), []))
    print(f"{seq_dir.name}: {len(frames)} frames, {camera.width}x{camera.height}, cue ran on {runs} frames")
    print("| stage | median CPU ms per run |")
    print("|---|---|")
    for k, v in stages.items():
        print(f"| {k} | {np.median(v):.2f} |")
    ran = [t for t in total if t > 0.5] or [0.0]
    print(
        f"\nCPU ms per frame, mean over all frames: {np.mean(total):.2f}; "
        f"median over the frames it ran: {np.median(ran):.2f}"
    )


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[2]) if len(sys.argv) > 2 else 150)
