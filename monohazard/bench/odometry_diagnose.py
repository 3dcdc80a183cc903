"""Per-frame diagnosis of the GTSAM VO on sequences with ground truth: what it refuses and how good the rest is.

Usage::

    python -m monohazard.bench.odometry_diagnose SEQ [SEQ ...] [--set '{"klt_window": 15}'] [--keyframes]

For each sequence: frames, valid (vouched) increments, the RMS forward (x) and yaw error of the valid
increments against the ground-truth base increments (``groundtruth.txt`` through ``mounting.yaml``, so a
nodding camera's ground truth includes its nod), the same for the refused ones (the motion prior's
predictions), the VO's CPU time per frame (``time.thread_time`` around ``update``) and the most common
refusal reasons (numbers replaced by ``#``). This is the table behind BENCHMARKS.md "Visual odometry,
session 3". Since session 7 also the vouched frames' absolute pitch bias (mean of the VO's camera pitch on the
base minus the true one, ``p = atan2(-R_20, R_22)`` of ``world_T_base``, mrad: the floor's scale follows it,
7 mrad ~ 3 %) and their forward scale (sum of the VO's forward increments over the true ones).

With ``--keyframes`` it also scores what the multi-baseline sweep would see: keyframes every
``spacing`` m of vouched travel (:class:`~monohazard.cues.keyframes.KeyframeBuffer`, fed only vouched
frames, as the sweep is), and for each keyframe-due frame the references' relative camera pose
against the ground truth: forward translation error (mm), pitch error (mrad) and the height error
a floor point 3 m ahead would get from them (``dz = h e_x / d + d e_pitch``, m, the drop-off a
wrong pose fakes), split by whether a refused frame lies between reference and current frame (session 4).
The buffer gets the refused frames' covariance on the next vouched frame unless that frame is anchored, as
in the pipeline, and is re-posed by each frame's ``base_T_reposed`` (``anchor_pitch_repose``) before the frame, as
the pipeline re-poses the sweep's keyframes, so the references are the ones the sweep would use.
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

from monohazard.cues.keyframes import KeyframeBuffer, KeyframeConfig
from monohazard.geometry.transforms import invert
from monohazard.io.sequence import Sequence
from monohazard.odometry.base import INFO_ANCHORED
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

FloatArray = NDArray[np.float64]


def _base_pitch(world_T_base: FloatArray) -> float:
    """Pitch (rad) of a base pose (4, 4) about its y axis in a z-up world: ``R = R_z(yaw) R_y(p)`` gives
    ``p = atan2(-R_20, R_22)`` (positive: x tilted down)."""
    R = np.asarray(world_T_base, np.float64)[:3, :3]
    return float(np.arctan2(-R[2, 0], R[2, 2]))


def _rms(a: FloatArray) -> float:
    return float(np.sqrt(np.mean(a**2))) if a.size else float("nan")


def _faked_height(
    refcam_T_cam_est: FloatArray, refcam_T_cam_true: FloatArray, base_T_cam: FloatArray, d: float
) -> float:
    """Height (m) of the horizontal plane on which a floor point ``d`` m ahead of the current base matches its true
    reference pixel under the estimated relative pose: the drop (< 0) or step a pose error fakes there."""
    btc = np.asarray(base_T_cam, np.float64)
    C = btc[:3, 3]
    F = np.array([d, 0.0, 0.0])
    cam_T_base = invert(btc)

    def project(refcam_T_cam: FloatArray, X_base: FloatArray) -> FloatArray:
        q = refcam_T_cam @ cam_T_base @ np.append(X_base, 1.0)
        return np.asarray(q[:2] / q[2], np.float64)

    target = project(refcam_T_cam_true, F)
    zs = np.linspace(-0.6, 0.6, 1201)
    # the current pixel's ray at height z: X(z) = C + s (F - C), s = (C_z - z) / C_z
    err = [float(np.sum((project(refcam_T_cam_est, C + (C[2] - z) / C[2] * (F - C)) - target) ** 2)) for z in zs]
    return float(zs[int(np.argmin(err))])


def _keyframe_errors(
    poses: list[FloatArray],
    truth: list[FloatArray],
    vouched: list[bool],
    covs: list[FloatArray],
    base_T_cam: FloatArray,
    kf_config: KeyframeConfig,
    anchored: list[bool] | None = None,
    reposed: list[FloatArray | None] | None = None,
) -> dict[str, FloatArray]:
    """Relative-pose errors of the sweep's references (see the module docstring).

    ``reposed[k]`` (4, 4) or None: frame ``k``'s ``MotionEstimate.base_T_reposed``; the buffer's keyframes are
    re-posed by it before frame ``k`` is used, as the pipeline re-poses the sweep's (``Cue.repose``), so the
    references' errors are the ones the sweep sees with ``anchor_pitch_repose``.

    Returns arrays (M, 4) per key ``"clean"`` / ``"gap"``: forward error (m), pitch error (rad),
    the faked height 3 m ahead (m) and the buffer's relative std (m).
    """
    buf: KeyframeBuffer[int] = KeyframeBuffer(kf_config, base_T_cam)
    out: dict[str, list[list[float]]] = {"clean": [], "gap": []}
    last_refused = -1
    pending: FloatArray | None = None
    for k, (P, G, ok, C) in enumerate(zip(poses, truth, vouched, covs, strict=True)):
        if reposed is not None and reposed[k] is not None:
            # odom_T_j <- odom_T_j base_T_reposed for every held keyframe (the pipeline's order: before the cues)
            buf.repose(reposed[k])  # type: ignore[arg-type]
        if not ok:
            # as the pipeline does: refused frames' covariance reaches the next vouched, unanchored frame
            last_refused = k
            pending = C if pending is None else pending + C
            continue
        if pending is not None and not (anchored is not None and anchored[k]):
            C = C + pending
        pending = None
        buf.advance(P, C)
        if not buf.due(P):
            continue
        for r in buf.references(P):
            j = r.keyframe.index
            # refcam_T_cam, estimated and true
            E = invert(base_T_cam) @ invert(r.keyframe.odom_T_base) @ P @ base_T_cam
            T = invert(base_T_cam) @ invert(truth[j]) @ G @ base_T_cam
            # camera axes: z forward, x right, y down; the error in the reference camera's frame
            Err = invert(T) @ E
            e_fwd = float(Err[2, 3])
            e_pitch = float(np.arctan2(Err[1, 2], Err[2, 2]))
            dz = _faked_height(E, T, base_T_cam, 3.0)
            out["gap" if j < last_refused else "clean"].append([e_fwd, e_pitch, dz, r.relative_std])
        buf.insert(k, P, lambda k=k: k)  # type: ignore[misc]
    return {key: np.asarray(v, np.float64).reshape(-1, 4) for key, v in out.items()}


def diagnose(seq_dir: Path, config: VisualOdometryConfig, keyframes: KeyframeConfig | None = None) -> dict[str, object]:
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
    poses: list[FloatArray] = []
    truth: list[FloatArray] = []
    vouched: list[bool] = []
    covs: list[FloatArray] = []
    anchored: list[bool] = []
    reposed: list[FloatArray | None] = []
    pitch_err: list[float] = []  # vouched frames: VO camera pitch - true, rad
    fwd: list[tuple[float, float]] = []  # valid increments: (VO forward, true forward), m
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
            if est.valid:
                fwd.append((float(E[0, 3]), float(gt[0, 3])))
        if not est.valid and est.reason:
            reasons[re.sub(r"[-+0-9.]+", "#", est.reason)[:100]] += 1
        prev_world_T_cam = f.world_T_cam
        if f.world_T_cam is not None and est.valid and "pitch_deg" in est.info:
            pitch_err.append(np.radians(est.info["pitch_deg"]) - _base_pitch(f.world_T_cam @ mounting.cam_T_base))
        if f.world_T_cam is not None:
            poses.append(est.odom_T_base)
            truth.append(f.world_T_cam @ mounting.cam_T_base)
            vouched.append(bool(est.valid))
            covs.append(est.covariance)
            anchored.append(bool(est.info.get(INFO_ANCHORED, 0.0)))
            reposed.append(est.base_T_reposed)
    ev = np.array(err_valid).reshape(-1, 2)
    er = np.array(err_refused).reshape(-1, 2)
    kf: dict[str, object] = {}
    if keyframes is not None and len(poses) == n:
        errs = _keyframe_errors(poses, truth, vouched, covs, mounting.base_T_cam, keyframes, anchored, reposed)
        for key, e in errs.items():
            kf[f"kf_{key}_n"] = len(e)
            kf[f"kf_{key}_fwd_rms_mm"] = 1000.0 * _rms(e[:, 0])
            kf[f"kf_{key}_pitch_rms_mrad"] = 1000.0 * _rms(e[:, 1])
            kf[f"kf_{key}_dz3_rms_cm"] = 100.0 * _rms(e[:, 2])
            kf[f"kf_{key}_dz3_over5cm"] = int((np.abs(e[:, 2]) > 0.05).sum())
            kf[f"kf_{key}_dz3_drops"] = int((e[:, 2] < -0.05).sum())
            kf[f"kf_{key}_dz3_steps"] = int((e[:, 2] > 0.05).sum())
            kf[f"kf_{key}_std_mm"] = 1000.0 * float(np.median(e[:, 3])) if len(e) else float("nan")
    return {
        **kf,
        "sequence": seq_dir.name,
        "frames": n,
        "valid": len(ev),
        "valid_x_rms_mm": 1000.0 * _rms(ev[:, 0]),
        "valid_yaw_rms_deg": float(np.degrees(_rms(ev[:, 1]))),
        "refused_x_rms_mm": 1000.0 * _rms(er[:, 0]),
        "valid_pitch_bias_mrad": 1000.0 * float(np.mean(pitch_err)) if pitch_err else float("nan"),
        # forward scale = sum of the VO's forward increments / sum of the true ones (valid increments)
        "valid_fwd_scale": float(sum(a for a, _ in fwd) / sum(b for _, b in fwd))
        if fwd and sum(b for _, b in fwd)
        else float("nan"),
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
    ap.add_argument(
        "--keyframes", action="store_true", help="also score the sweep's keyframe references (relative poses)"
    )
    a = ap.parse_args(argv)
    cv2.setNumThreads(a.threads)
    config = VisualOdometryConfig.model_validate(json.loads(a.set))
    print(
        "| sequence | frames | valid | valid x RMS mm | valid yaw RMS deg | valid pitch bias mrad "
        "| valid forward scale | refused x RMS mm | CPU ms/frame | top reasons |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for s in a.sequences:
        try:
            r = diagnose(s, config, KeyframeConfig() if a.keyframes else None)
        except ValueError as exc:
            print(f"| {s.name} | skipped: {exc} |")
            continue
        top = "; ".join(f"{c}x {t}" for t, c in r["reasons"])  # type: ignore[attr-defined]
        print(
            f"| {r['sequence']} | {r['frames']} | {r['valid']} | {r['valid_x_rms_mm']:.1f} "
            f"| {r['valid_yaw_rms_deg']:.3f} | {r['valid_pitch_bias_mrad']:+.1f} | {r['valid_fwd_scale']:.3f} "
            f"| {r['refused_x_rms_mm']:.1f} | {r['cpu_ms_per_frame']:.1f} | {top} |",
            flush=True,
        )
        if a.keyframes:
            print("|   keyframes | " + " ".join(f"{k[3:]}={v:.4g}" for k, v in r.items() if k.startswith("kf_")) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
