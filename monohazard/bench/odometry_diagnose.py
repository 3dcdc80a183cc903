"""Per-frame diagnosis of the GTSAM VO on sequences with ground truth: what it refuses and how good the rest is.

Usage::

    python -m monohazard.bench.odometry_diagnose SEQ [SEQ ...] [--set '{"klt_window": 15}']

For each sequence: frames, valid (vouched) increments, the RMS forward (x) and yaw error of the valid
increments against the ground-truth base increments (``groundtruth.txt`` through ``mounting.yaml``, so a
nodding camera's ground truth includes its nod), the same for the refused ones (the motion prior's
predictions), the VO's CPU time per frame (``time.thread_time`` around ``update``) and the most common
refusal reasons (numbers replaced by ``#``). This is the table behind BENCHMARKS.md "Visual odometry,
session 3".
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.geometry.transforms import invert
from monohazard.io.sequence import Sequence
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

FloatArray = NDArray[np.float64]


def _rms(a: FloatArray) -> float:
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


def diagnose(seq_dir: Path, config: VisualOdometryConfig) -> dict[str, object]:
    """Diagnosis of one sequence (see the module docstring); raises ValueError without camera or mounting."""
    seq = Sequence(seq_dir)
    camera, mounting = seq.camera(), seq.mounting()
    if camera is None or mounting is None:
        raise ValueError(f"{seq_dir}: needs camera_info.yaml and mounting.yaml")
    vo = VisualOdometry(config, camera, mounting)
    reasons: collections.Counter[str] = collections.Counter()
    err_valid: list[FloatArray] = []
    err_refused: list[FloatArray] = []
    cpu: list[float] = []
    prev_world_T_cam: FloatArray | None = None
    n = 0
    for f in seq.frames():
        t0 = time.thread_time()
        est = vo.update(f)
        cpu.append(time.thread_time() - t0)
        n += 1
        if prev_world_T_cam is not None and f.world_T_cam is not None and est.prev_index == f.index - 1:
            # true base increment prev_T_curr = base_T_cam cam_prev_T_cam_curr cam_T_base
            gt = mounting.base_T_cam @ invert(prev_world_T_cam) @ f.world_T_cam @ mounting.cam_T_base
            E = est.prev_T_curr
            d = np.array(
                [E[0, 3] - gt[0, 3], np.arctan2(E[1, 0], E[0, 0]) - np.arctan2(gt[1, 0], gt[0, 0])], np.float64
            )
            (err_valid if est.valid else err_refused).append(d)
        if not est.valid and est.reason:
            reasons[re.sub(r"[-+0-9.]+", "#", est.reason)[:100]] += 1
        prev_world_T_cam = f.world_T_cam
    ev = np.array(err_valid).reshape(-1, 2)
    er = np.array(err_refused).reshape(-1, 2)
    return {
        "sequence": seq_dir.name,
        "frames": n,
        "valid": len(ev),
        "valid_x_rms_mm": 1000.0 * _rms(ev[:, 0]),
        "valid_yaw_rms_deg": float(np.degrees(_rms(ev[:, 1]))),
        "refused_x_rms_mm": 1000.0 * _rms(er[:, 0]),
        "cpu_ms_per_frame": 1000.0 * float(np.mean(cpu[1:])) if len(cpu) > 1 else float("nan"),
        "reasons": reasons.most_common(3),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m monohazard.bench.odometry_diagnose", description=__doc__.split("\n")[0]
    )
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--set", default="{}", help="VisualOdometryConfig fields as JSON")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (1 = the single-core target)")
    a = ap.parse_args(argv)
    cv2.setNumThreads(a.threads)
    config = VisualOdometryConfig.model_validate(json.loads(a.set))
    print(
        "| sequence | frames | valid | valid x RMS mm | valid yaw RMS deg | refused x RMS mm | CPU ms/frame "
        "| top reasons |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for s in a.sequences:
        try:
            r = diagnose(s, config)
        except ValueError as exc:
            print(f"| {s.name} | skipped: {exc} |")
            continue
        top = "; ".join(f"{c}x {t}" for t, c in r["reasons"])  # type: ignore[attr-defined]
        print(
            f"| {r['sequence']} | {r['frames']} | {r['valid']} | {r['valid_x_rms_mm']:.1f} "
            f"| {r['valid_yaw_rms_deg']:.3f} "
            f"| {r['refused_x_rms_mm']:.1f} | {r['cpu_ms_per_frame']:.1f} | {top} |",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
