"""Accuracy (evo ATE/RPE) and time per frame of each motion source on TUM-layout sequences.

Usage::

    python -m monohazard.bench.odometry_eval SEQ [SEQ ...] [--sources vo,sift,orb,klt,external] [--max-frames N]
    python -m monohazard.bench.odometry_eval --make-synthetic DIR      # write the synthetic floor sequences

Each source runs alone (inside an :class:`~monohazard.odometry.chain.OdometryChain`, so a failed frame holds
the pose). The estimate ``odom_T_base`` is placed in the world by the first ground-truth pose
(``world_T_base(0) odom_T_base(k)``, no further alignment: odometry must get the scale and the
heading itself) and compared with ``groundtruth.txt`` converted to the base frame through
``mounting.yaml``. Metrics with evo (``evo.core.metrics``): APE translation RMSE (m), RPE
translation and rotation RMSE over 1 frame (mm, deg) and over 30 frames (m, deg).

Sequences without ``mounting.yaml`` (e.g. the hand-held TUM excerpt) have no floor: only the image
similarity is evaluated there, against the ground-truth in-plane rotation of the camera (the
similarity's angle should be minus the rotation about the optical axis), and timed.

evo is a development dependency; it is imported only when this module runs.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import invert
from monohazard.io.sequence import Sequence
from monohazard.odometry.base import OdometrySource
from monohazard.odometry.chain import OdometryChain
from monohazard.odometry.external import ExternalPoses, ExternalPosesConfig
from monohazard.odometry.image_transform import ImageTransform, ImageTransformConfig, similarity_params
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

FloatArray = NDArray[np.float64]
SOURCES = ("vo", "vo_orb", "sift", "orb", "klt", "external", "vo>sift")


def make_sources(name: str, camera: PinholeCamera, mounting: Mounting | None) -> list[OdometrySource]:
    """Sources in fallback order by benchmark name: one source, or ``"vo>sift"`` (VO raising on a tracking
    failure so that the chain falls back to the paper's SIFT transform)."""
    if name == "vo>sift":
        if mounting is None:
            raise ValueError("vo needs mounting.yaml")
        return [
            VisualOdometry(VisualOdometryConfig(on_failure="raise"), camera, mounting),
            make_source("sift", camera, mounting),
        ]
    return [make_source(name, camera, mounting)]


def make_source(name: str, camera: PinholeCamera, mounting: Mounting | None) -> OdometrySource:
    """A source by benchmark name: vo (klt), vo_orb, sift / orb / klt (image transform), external."""
    if name in ("vo", "vo_orb"):
        if mounting is None:
            raise ValueError("vo needs mounting.yaml")
        return VisualOdometry(VisualOdometryConfig(detector="orb" if name == "vo_orb" else "klt"), camera, mounting)
    if name in ("sift", "orb", "klt"):
        return ImageTransform(ImageTransformConfig(detector=name), camera, mounting)  # type: ignore[arg-type]
    if name == "external":
        return ExternalPoses(ExternalPosesConfig(), mounting or Mounting(height=1.0))
    raise ValueError(f"unknown source {name!r}; expected one of {', '.join(SOURCES)}")


@dataclass
class Result:
    sequence: str
    source: str
    frames: int
    failed: int
    ms_per_frame: float
    ate_m: float = float("nan")
    rpe1_mm: float = float("nan")
    rpe1_deg: float = float("nan")
    rpe30_m: float = float("nan")
    rpe30_deg: float = float("nan")
    sim_angle_err_deg: float = float("nan")
    used: str = ""
    with_image_transform: int = 0


def _evo_metrics(
    stamps: FloatArray, est: list[FloatArray], gt_stamps: FloatArray, gt: list[FloatArray]
) -> dict[str, float]:
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    t_est = PoseTrajectory3D(poses_se3=est, timestamps=stamps)
    t_ref = PoseTrajectory3D(poses_se3=gt, timestamps=gt_stamps)
    t_ref, t_est = sync.associate_trajectories(t_ref, t_est, max_diff=0.01)
    out = {}
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((t_ref, t_est))
    out["ate_m"] = ape.get_statistic(metrics.StatisticsType.rmse)
    for delta, key, scale in ((1, "rpe1", 1000.0), (30, "rpe30", 1.0)):
        if t_ref.num_poses <= delta:
            continue
        for rel, suffix, s in (
            (metrics.PoseRelation.translation_part, "_mm" if delta == 1 else "_m", scale),
            (metrics.PoseRelation.rotation_angle_deg, "_deg", 1.0),
        ):
            rpe = metrics.RPE(rel, delta=delta, delta_unit=metrics.Unit.frames, all_pairs=False)
            rpe.process_data((t_ref, t_est))
            out[key + suffix] = s * rpe.get_statistic(metrics.StatisticsType.rmse)
    return out


def run(seq_dir: Path, source: str, max_frames: int | None) -> Result:
    seq = Sequence(seq_dir)
    camera = seq.camera()
    if camera is None:
        raise ValueError(f"{seq_dir}: no camera_info.yaml")
    mounting = seq.mounting()
    chain = OdometryChain(make_sources(source, camera, mounting))
    frames: list[Frame] = list(seq.frames(stop=max_frames))
    stamps, odom_T_bases, times, sim_err = [], [], [], []
    failed = 0
    used: dict[str, int] = {}
    with_sim = 0
    prev_world_T_cam: FloatArray | None = None
    for f in frames:
        t0 = time.perf_counter()
        est = chain.update(f)
        times.append(time.perf_counter() - t0)
        if est is None or not est.valid:
            failed += 1
        if est is not None:
            used[est.source] = used.get(est.source, 0) + 1
            with_sim += est.image_T_previmage is not None
        stamps.append(f.stamp)
        odom_T_bases.append(chain.odom_T_base.copy())
        if (
            est is not None
            and est.image_T_previmage is not None
            and f.world_T_cam is not None
            and prev_world_T_cam is not None
            and est.prev_index == f.index - 1
        ):
            R = (invert(prev_world_T_cam) @ f.world_T_cam)[:3, :3]
            # pixels rotate by minus the camera's rotation about its optical axis
            sim_err.append(similarity_params(est.image_T_previmage)[1] + float(np.arctan2(R[1, 0], R[0, 0])))
        prev_world_T_cam = f.world_T_cam
    res = Result(
        seq_dir.name,
        source,
        len(frames),
        failed,
        1000.0 * float(np.mean(times[1:])),
        used=" ".join(f"{k}:{v}" for k, v in sorted(used.items())),
        with_image_transform=with_sim,
    )
    if sim_err:
        res.sim_angle_err_deg = float(np.degrees(np.sqrt(np.mean(np.square(sim_err)))))
    if mounting is not None and seq.groundtruth is not None:
        cam_T_base = mounting.cam_T_base
        gt_t = seq.groundtruth.stamps
        gt = [P @ cam_T_base for P in seq.groundtruth.poses]
        P0, ok = seq.groundtruth.at([stamps[0]])
        if ok[0]:
            world_T_odom = P0[0] @ cam_T_base
            est_w = [world_T_odom @ T for T in odom_T_bases]
            for k, v in _evo_metrics(np.asarray(stamps), est_w, gt_t, gt).items():
                setattr(res, k, v)
    return res


def make_synthetic(root: Path) -> list[Path]:
    """Write the synthetic floor benchmark sequences (600 frames each, 30 Hz) under ``root``."""
    from monohazard.sim.floor_plane import FloorScene, default_rig, unicycle_trajectory, write_sequence

    camera, mounting = default_rig()
    scenes = {
        "plain": FloorScene.random(size_m=30.0, resolution=0.006, seed=1),
        "faint": FloorScene.random(size_m=30.0, resolution=0.006, seed=4, contrast=12.0),
    }
    out = []
    for name, speed, turn, seed, tex, noise in (
        ("floor_walk", 0.8, 0.5, 1, "plain", 0.0),
        ("floor_fast", 1.6, 0.9, 2, "plain", 0.0),
        ("floor_faint_noisy", 1.0, 0.7, 3, "faint", 3.0),
    ):
        scene = scenes[tex]
        stamps, poses = unicycle_trajectory(600, 30.0, seed=seed, speed=speed, turn=turn)
        centre = 0.5 * (poses[:, :2, 2].min(axis=0) + poses[:, :2, 2].max(axis=0))
        poses[:, :2, 2] -= centre  # keep the path (and the 6 m view) on the 30 m texture
        out.append(write_sequence(root / name, scene, camera, mounting, stamps, poses, noise_sigma=noise, seed=seed))
    return out


def _fmt(v: float, spec: str) -> str:
    return "-" if not np.isfinite(v) else format(v, spec)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m monohazard.bench.odometry_eval", description=__doc__.split("\n")[0])
    ap.add_argument("sequences", nargs="*", type=Path)
    ap.add_argument("--sources", default=",".join(SOURCES))
    ap.add_argument("--max-frames", type=int, default=None)
    ap.add_argument("--make-synthetic", type=Path, default=None, metavar="DIR")
    ap.add_argument("--threads", type=int, default=1, help="OpenCV threads (1 = the single-core target)")
    a = ap.parse_args(argv)
    cv2.setNumThreads(a.threads)
    if a.make_synthetic is not None:
        for p in make_synthetic(a.make_synthetic):
            print(f"wrote {p}")
        return 0
    header = (
        "| sequence | source | frames | failed | ms/frame | ATE m | RPE1 mm | RPE1 deg | RPE30 m | RPE30 deg "
        "| sim angle err deg | frames per source | with image_T_previmage |"
    )
    print(header)
    print("|" + "|".join(["---"] * 13) + "|")
    for seq in a.sequences:
        for src in a.sources.split(","):
            try:
                r = run(seq, src, a.max_frames)
            except ValueError as exc:
                print(f"| {seq.name} | {src} | skipped: {exc} |")
                continue
            print(
                f"| {r.sequence} | {r.source} | {r.frames} | {r.failed} | {r.ms_per_frame:.2f} "
                f"| {_fmt(r.ate_m, '.3f')} | {_fmt(r.rpe1_mm, '.2f')} | {_fmt(r.rpe1_deg, '.3f')} "
                f"| {_fmt(r.rpe30_m, '.3f')} "
                f"| {_fmt(r.rpe30_deg, '.2f')} | {_fmt(r.sim_angle_err_deg, '.3f')} | {r.used} "
                f"| {r.with_image_transform} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
