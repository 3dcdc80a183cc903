"""Time per frame of each odometry variant on 640x480 images (one OpenCV thread by default).

Usage::

    python -m monohazard.bench.odometry_timing [--frames 150] [--tum /work/shared/data/tum_fr3_long_office_household]

Prints markdown tables: median and 90th-percentile ms/frame of every front end as the paper's
image transform (``image_transform``, with and without the floor metric step) and as visual
odometry (``vo``: front end + floor fit + GTSAM smoother), on a rendered textured floor and, with
``--tum``, on the real TUM frames (30 Hz excerpt and the 1 Hz wide-baseline set), where it also
reports matches, similarity inliers and the RMS error of the similarity's in-plane rotation
against ground truth.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.frame import Frame
from monohazard.geometry.camera import load_camera_info
from monohazard.geometry.transforms import invert
from monohazard.io.trajectory import load_tum_trajectory
from monohazard.odometry.base import OdometrySource
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.image_transform import ImageTransform, ImageTransformConfig, similarity_params
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from monohazard.sim.floor_plane import FloorScene, default_rig, unicycle_trajectory

DETECTORS = ("sift", "orb", "klt")


def _time(src: OdometrySource, frames: list[Frame]) -> tuple[NDArray[np.float64], list[dict[str, float]], list[int]]:
    """ms per frame (excluding the first), per-frame info, indices of failed frames."""
    times: list[float] = []
    infos: list[dict[str, float]] = []
    fails: list[int] = []
    for f in frames:
        t0 = time.perf_counter()
        try:
            est = src.update(f)
        except OdometryError:
            times.append(time.perf_counter() - t0)
            fails.append(f.index)
            infos.append({})
            continue
        times.append(time.perf_counter() - t0)
        info = dict(est.info)
        if est.image_T_previmage is not None:
            info["angle"] = similarity_params(est.image_T_previmage)[1]
        infos.append(info)
    return 1000.0 * np.asarray(times[1:]), infos, fails


def _row(name: str, ms: NDArray[np.float64], extra: str = "") -> str:
    return f"| {name} | {np.median(ms):.2f} | {np.percentile(ms, 90):.2f} | {extra} |"


def _tum_frames(root: Path, sparse: bool, n: int) -> list[Frame]:
    if sparse:
        files = sorted((root / "sparse_1hz").glob("*.png"))
        stamps = [float(p.stem) for p in files]
    else:
        rows = [ln.split() for ln in (root / "rgb.txt").read_text().splitlines() if ln and not ln.startswith("#")]
        rows = [r for r in rows if (root / r[1]).exists()][:n]
        files = [root / r[1] for r in rows]
        stamps = [float(r[0]) for r in rows]
    gt = load_tum_trajectory(root / "groundtruth.txt")
    out = []
    for k, (p, t) in enumerate(zip(files, stamps, strict=True)):
        img = np.asarray(cv2.imread(str(p), cv2.IMREAD_COLOR), dtype=np.uint8)
        gray = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
        P, ok = gt.at([t])
        out.append(Frame(index=k, stamp=t, image=img, gray=gray, world_T_cam=P[0] if ok[0] else None, source=str(p)))
    return out


def _angle_errors(frames: list[Frame], infos: list[dict[str, float]], fails: list[int]) -> list[float]:
    errs = []
    for k in range(1, len(frames)):
        w0, w1 = frames[k - 1].world_T_cam, frames[k].world_T_cam
        if w0 is None or w1 is None or k in fails or (k - 1) in fails or "angle" not in infos[k]:
            continue
        R = (invert(w0) @ w1)[:3, :3]
        # pixels rotate by minus the camera's rotation about its optical axis
        errs.append(infos[k]["angle"] + float(np.arctan2(R[1, 0], R[0, 0])))
    return errs


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m monohazard.bench.odometry_timing", description="odometry timing table"
    )
    ap.add_argument("--frames", type=int, default=150)
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (1 = the single-core target)")
    ap.add_argument("--tum", type=Path, default=None, help="TUM fr3 excerpt folder")
    a = ap.parse_args(argv)
    cv2.setNumThreads(a.threads)
    camera, mounting = default_rig()
    scene = FloorScene.random(size_m=16.0, resolution=0.005, seed=1)
    stamps, poses = unicycle_trajectory(a.frames, 30.0, seed=1, speed=1.0, turn=0.6)
    frames = []
    for k, (t, W) in enumerate(zip(stamps, poses, strict=True)):
        g = scene.render(camera, mounting, W)
        frames.append(Frame(index=k, stamp=float(t), image=np.dstack([g] * 3), gray=g))
    print(f"## synthetic floor, 640x480, {a.frames} frames, {a.threads} OpenCV thread(s)\n")
    print("| variant | median ms | p90 ms | notes |\n|---|---|---|---|")
    for det in DETECTORS:
        for metric in (False, True):
            cfg = ImageTransformConfig(detector=det, metric_from_floor=metric)  # type: ignore[arg-type]
            ms, infos, fails = _time(ImageTransform(cfg, camera, mounting), frames)
            m = np.mean([i.get("matches", 0) for i in infos[1:]])
            name = f"image_transform {det}" + (" + floor metric" if metric else "")
            print(_row(name, ms, f"{m:.0f} matches, {len(fails)} failures"))
    for det in DETECTORS:
        vcfg = VisualOdometryConfig(detector=det)  # type: ignore[arg-type]
        ms, infos, fails = _time(VisualOdometry(vcfg, camera, mounting), frames)
        inl = np.mean([i.get("floor_inliers", 0) for i in infos[1:]])
        print(_row(f"vo {det}" + (" (default)" if det == "klt" else ""), ms, f"{inl:.0f} floor inliers"))
    if a.tum is not None:
        cam_tum = load_camera_info(a.tum / "camera_info.yaml")
        for sparse in (False, True):
            tf = _tum_frames(a.tum, sparse, 16)
            label = "1 Hz wide-baseline (sparse_1hz)" if sparse else "30 Hz excerpt"
            print(f"\n## TUM fr3 long_office_household, {label}, {len(tf)} frames\n")
            print("| variant | median ms | p90 ms | matches / similarity inliers / in-plane angle RMS error deg |")
            print("|---|---|---|---|")
            for det in DETECTORS:
                cfg = ImageTransformConfig(detector=det, metric_from_floor=False)  # type: ignore[arg-type]
                ms, infos, fails = _time(ImageTransform(cfg, cam_tum, None), tf)
                errs = _angle_errors(tf, infos, fails)
                m = np.mean([i.get("matches", 0) for i in infos[1:]])
                s = np.mean([i.get("similarity_inliers", 0) for i in infos[1:]])
                e = float(np.degrees(np.sqrt(np.mean(np.square(errs))))) if errs else float("nan")
                print(_row(f"image_transform {det}", ms, f"{m:.0f} / {s:.0f} / {e:.3f} ({len(fails)} failures)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
