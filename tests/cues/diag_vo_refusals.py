"""Per-frame trace of the GTSAM VO's refusals against the ground truth (diagnostic, BENCHMARKS.md "VO refusals in
noisy rooms, session 8").

For each frame: which check refused it (the classes of :func:`classify`), the figures that check saw (matches,
floor points, inliers and agreement against their thresholds, flow, disagreement), and how accurate the refused
frame's estimates are against the ground-truth base increment (forward x mm and yaw mrad):

- ``pred``: the increment the VO reports (the motion prior's prediction on a refused frame);
- ``relaxed``: the same frame's tracks fitted ungated with the VO's inlier distance but the count and agreement
  checks relaxed (``min_inliers`` 3, ``min_inlier_ratio`` 0; a separate RNG, so the VO's own run is unchanged):
  what the refused measurement would have been. If it is accurate, the check refused a good fit.

Usage::

    PYTHONPATH=$PWD python3 tests/cues/diag_vo_refusals.py SEQ [SEQ ...] [--set '{...}'] [--frames]
"""

from __future__ import annotations

import argparse
import collections
import json
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np

import monohazard.odometry.visual as visual
from monohazard.geometry.transforms import invert
from monohazard.io.sequence import Sequence
from monohazard.odometry.floor_motion import FloorFit
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig


def classify(reason: str) -> str:
    """The check a refusal reason names (numbers dropped)."""
    r = reason
    if not r:
        return "vouched"
    if "matches in the floor band" in r:
        return "too few matches in band"
    if "matches on the floor within" in r:
        return "too few floor points"
    if "no floor hypothesis inside" in r:
        return "no hypothesis in gate"
    if "floor inliers within" in r:
        return "too few inliers" + (" (gated)" if "gate" in r else "")
    if "floor matches agree" in r:
        return "agreement < ratio" + (" (gated)" if "inside the motion" in r else "")
    if "pitched" in r:
        return "pitch_max"
    if "mounting height" in r:
        return "lift_max"
    if "parallax" in r:
        return "min parallax"
    if "smoothed motion disagrees" in r:
        return "smoother disagreement"
    if "anchor fit disagrees" in r:
        return "anchor disagreement"
    return re.sub(r"[-+0-9.]+", "#", r)[:60]


def _xyaw(T: np.ndarray) -> tuple[float, float]:
    """(forward x m, yaw rad) of an SE(2) (3, 3) or SE(3) (4, 4) increment."""
    if T.shape == (3, 3):
        return float(T[0, 2]), float(np.arctan2(T[1, 0], T[0, 0]))
    return float(T[0, 3]), float(np.arctan2(T[1, 0], T[0, 0]))


def trace(seq_dir: Path, config: VisualOdometryConfig) -> list[dict[str, Any]]:
    """One row per frame after the first (see the module docstring)."""
    seq = Sequence(seq_dir)
    camera, mounting = seq.camera(), seq.mounting()
    if camera is None or mounting is None:
        raise ValueError(f"{seq_dir}: needs camera_info.yaml and mounting.yaml")
    vo = VisualOdometry(config, camera, mounting)
    calls: list[tuple[FloorFit, Any, Any]] = []
    relaxed_rng = np.random.default_rng(7)
    orig = visual.fit_floor_motion

    def spy(
        cam: Any, btc: Any, prev_uv: Any, curr_uv: Any, params: Any, rng: Any, gate: Any, w: Any, **kw: Any
    ) -> FloorFit:
        out = orig(cam, btc, prev_uv, curr_uv, params, rng, gate, w, **kw)
        calls.append((out, params, (cam, btc, prev_uv, curr_uv, w, kw)))
        return out

    visual.fit_floor_motion = spy  # type: ignore[assignment]
    rows: list[dict[str, Any]] = []
    prev_world_T_cam = None
    try:
        for f in seq.frames():
            calls.clear()
            est = vo.update(f)
            row: dict[str, Any] = {"frame": f.index, "check": classify(est.reason), "reason": est.reason}
            row.update(
                {
                    k: est.info.get(k)
                    for k in (
                        "floor_matches",
                        "floor_points",
                        "floor_inliers",
                        "floor_flow_px",
                        "smoothed_residual_px",
                        "inlier_distance_px",
                        "gated_out",
                    )
                }
            )
            gt = None
            if prev_world_T_cam is not None and f.world_T_cam is not None and est.prev_index == f.index - 1:
                gt = mounting.base_T_cam @ invert(prev_world_T_cam) @ f.world_T_cam @ mounting.cam_T_base
                gx, gy = _xyaw(gt)
                px, py = _xyaw(est.prev_T_curr)
                row.update(gt_x_mm=1e3 * gx, pred_dx_mm=1e3 * (px - gx), pred_dyaw_mrad=1e3 * (py - gy))
            prev_world_T_cam = f.world_T_cam
            if calls:
                first, p0, args = calls[0]
                row["first_fit_reason"] = classify(first.reason) if first.motion is None else "fit"
                row["first_thr_px"] = p0.ransac_threshold
                row["n_fits"] = len(calls)
                row["fit_reasons"] = [c[0].reason for c in calls]
                if gt is not None and est.reason:
                    cam, btc, prev_uv, curr_uv, w, kw = args
                    loose = p0.model_copy(update={"min_inliers": 3, "min_inlier_ratio": 0.0})
                    rf = orig(cam, btc, prev_uv, curr_uv, loose, relaxed_rng, None, w, **kw)
                    if rf.motion is not None:
                        rx, ry = _xyaw(rf.motion.prev_T_curr)
                        gx, gy = _xyaw(gt)
                        row.update(
                            relaxed_dx_mm=1e3 * (rx - gx),
                            relaxed_dyaw_mrad=1e3 * (ry - gy),
                            relaxed_inliers=int(rf.motion.inliers.sum()),
                        )
                    # the frame's own fit when it was refused after the fit (pitch, parallax, disagreement, anchor)
                    last = calls[-1][0]
                    if last.motion is not None:
                        fx, fy = _xyaw(last.motion.prev_T_curr)
                        row.update(fit_dx_mm=1e3 * (fx - _xyaw(gt)[0]), fit_dyaw_mrad=1e3 * (fy - _xyaw(gt)[1]))
            rows.append(row)
    finally:
        visual.fit_floor_motion = orig  # type: ignore[assignment]
    return rows


def _rms(v: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")


def summary(rows: list[dict[str, Any]]) -> str:
    """Per-check counts and the accuracy (RMS / median |error|) of the refused frames' estimates."""
    out = []
    by: dict[str, list[dict[str, Any]]] = collections.defaultdict(list)
    for r in rows:
        by[r["check"]].append(r)
    out.append(
        "| check | frames | median matches | median floor pts | median flow px | pred dx RMS mm | pred dyaw RMS mrad "
        "| relaxed fits | relaxed dx RMS mm | relaxed dx median abs mm | relaxed dyaw RMS mrad "
        "| relaxed within 2 mm and 2 mrad "
        "| gt x median mm |"
    )
    out.append("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for k, rs in sorted(by.items(), key=lambda kv: -len(kv[1])):

        def med(key: str, rs: list[dict[str, Any]] = rs) -> float:
            v = [r[key] for r in rs if r.get(key) is not None]
            return float(np.median(v)) if v else float("nan")

        pd = [r["pred_dx_mm"] for r in rs if "pred_dx_mm" in r]
        py = [r["pred_dyaw_mrad"] for r in rs if "pred_dyaw_mrad" in r]
        rd = [r["relaxed_dx_mm"] for r in rs if "relaxed_dx_mm" in r]
        ry = [r["relaxed_dyaw_mrad"] for r in rs if "relaxed_dyaw_mrad" in r]
        good = sum(abs(a) <= 2.0 and abs(b) <= 2.0 for a, b in zip(rd, ry, strict=True))
        out.append(
            f"| {k} | {len(rs)} | {med('floor_matches'):.0f} | {med('floor_points'):.0f} | {med('floor_flow_px'):.1f} "
            f"| {_rms(pd):.1f} | {_rms(py):.1f} | {len(rd)} | {_rms(rd):.1f} "
            f"| {float(np.median(np.abs(rd))) if rd else float('nan'):.1f} | {_rms(ry):.1f} | {good} "
            f"| {med('gt_x_mm'):.1f} |"
        )
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--set", default="{}", help="VisualOdometryConfig fields as JSON")
    ap.add_argument("--frames", action="store_true", help="also print every frame's row")
    a = ap.parse_args(argv)
    config = VisualOdometryConfig.model_validate(json.loads(a.set))
    for s in a.sequences:
        rows = trace(s, config)
        print(f"## {s.name}")
        print(summary(rows))
        if a.frames:
            for r in rows:
                print(
                    json.dumps(
                        {k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items() if k not in ("reason",)}
                    )
                )
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
