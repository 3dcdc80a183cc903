"""Bench: the GTSAM visual odometry on real and low-resolution frames (evo ATE / RPE).

Run from the repository root (``-m`` imports this worktree's ``monohazard``; for the figures of an
older commit, export it and run this file with ``PYTHONPATH`` at the export)::

    python3 -m tests.odometry.vo_bench road [--width 416 --height 128 --cam-height 1.65 --speed 8 --fps 10]
        [--frames 200] [--effects none|mild|strong] [--seed 1] [--set '{"floor": {"ransac_threshold": 1.0}}']
    python3 -m tests.odometry.vo_bench seq DIR [DIR ...] [--effects mild] [--crop-rows R0:R1] [--resize WxH]
        [--frames N] [--set JSON]
    python3 -m tests.odometry.vo_bench realsense DIR [--crop-rows R0:R1] [--resize WxH] [--frames N]
    python3 -m tests.odometry.vo_bench tum-floor DIR

``road``: a synthetic road (multi-scale asphalt-like texture with lane marks, nothing above the
horizon) rendered through the exact floor homography for a car-like unicycle path, 4x supersampled.
``seq``: any TUM-layout sequence with ``groundtruth.txt`` and ``mounting.yaml`` (e.g. the rendered
scenes in ``~/.cache/monohazard/scenes``), optionally cropped / resized (the camera follows) and with
camera effects. ``realsense``: the lab-floor recording has no poses; the reference is the camera
rotation fitted to all tracked features (bearing vectors, RANSAC + Kabsch: exact for pure rotation,
which this recording mostly is), compared with the VO's yaw. ``tum-floor``: how much of the TUM
excerpt is floor, from its depth and ground-truth poses.

Metrics with evo: APE translation RMSE (m), RPE over 1 frame (mm, deg), final path-length ratio
VO / truth, invalid frames and their most common reasons. Printed as markdown tables.

Camera effects (seeded, applied to the grey image in this order): Gaussian blur, shot noise
(variance ``shot_gain`` x grey level), read noise (``read_noise`` grey levels), JPEG.
"""

from __future__ import annotations

import argparse
import collections
import itertools
import json
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

import monohazard
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import se2_from_se3, se2_params, se3_from_se2
from monohazard.io.sequence import Sequence
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

try:
    from monohazard.sim.floor_plane import FloorScene, unicycle_trajectory
except ImportError:  # an older tree (before the scene generators moved to monohazard.sim), for "before" figures
    from monohazard.odometry.synthetic import FloorScene, unicycle_trajectory  # type: ignore[no-redef]

FloatArray = NDArray[np.float64]


# ------------------------------------------------------------------------------------------------
# Camera effects
# ------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CameraEffects:
    """Seeded sensor effects on a grey image: blur (px), shot noise (variance per grey level), read noise
    (grey levels, 1 sigma), JPEG quality (0 = none)."""

    blur_sigma: float = 0.0
    shot_gain: float = 0.0
    read_noise: float = 0.0
    jpeg_quality: int = 0

    def apply(self, gray: NDArray[np.uint8], rng: np.random.Generator) -> NDArray[np.uint8]:
        g = gray.astype(np.float32)
        if self.blur_sigma > 0:
            g = cv2.GaussianBlur(g, (0, 0), self.blur_sigma)
        # noise variance = shot_gain * I + read_noise^2
        var = self.shot_gain * np.maximum(g, 0.0) + self.read_noise**2
        if np.any(var > 0):
            g = g + np.sqrt(var) * rng.standard_normal(g.shape).astype(np.float32)
        out = np.clip(np.rint(g), 0, 255).astype(np.uint8)
        if self.jpeg_quality > 0:
            ok, buf = cv2.imencode(".jpg", out, [cv2.IMWRITE_JPEG_QUALITY, int(self.jpeg_quality)])
            if not ok:
                raise RuntimeError("JPEG encoding failed")
            out = np.asarray(cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE), dtype=np.uint8)
        return out


EFFECTS = {
    "none": CameraEffects(),
    "mild": CameraEffects(blur_sigma=0.7, shot_gain=0.1, read_noise=2.0, jpeg_quality=85),
    "strong": CameraEffects(blur_sigma=1.2, shot_gain=0.3, read_noise=4.0, jpeg_quality=60),
}


# ------------------------------------------------------------------------------------------------
# Synthetic road
# ------------------------------------------------------------------------------------------------


def road_texture(size_m: float, resolution: float, seed: int) -> NDArray[np.uint8]:
    """An asphalt-like (N, N) uint8 texture: blurred noise at 8, 20 and 50 cm, grey 110 +- 22, plus dashed
    white lane marks every 3.5 m (15 cm wide, 3 m dashes every 9 m) along world x."""
    rng = np.random.default_rng(seed)
    n = round(size_m / resolution)
    acc = np.zeros((n, n), np.float32)
    for scale_m, w in ((0.08, 0.7), (0.20, 1.0), (0.50, 0.8)):
        z = rng.standard_normal((n, n)).astype(np.float32)
        b = cv2.GaussianBlur(z, (0, 0), scale_m / resolution)
        acc += np.float32(w) * b / np.float32(b.std() + 1e-6)
    acc = (acc - acc.mean()) / (acc.std() + 1e-6)
    tex = np.clip(110 + 22 * acc, 0, 255)
    y = (np.arange(n) * resolution) % 3.5
    x = (np.arange(n) * resolution) % 9.0
    lane_rows = y < 0.15
    dash_cols = x < 3.0
    tex[np.ix_(lane_rows, dash_cols)] = 225
    return np.asarray(tex, dtype=np.uint8)


def road_sequence(
    camera: PinholeCamera,
    mounting: Mounting,
    n: int,
    fps: float,
    speed: float,
    turn: float,
    seed: int,
    effects: CameraEffects,
) -> tuple[list[Frame], FloatArray]:
    """Rendered road frames and their true planar poses world_T_base (n, 3, 3)."""
    stamps, poses = unicycle_trajectory(n, fps, seed=seed, speed=speed, turn=turn)
    lo, hi = poses[:, :2, 2].min(axis=0), poses[:, :2, 2].max(axis=0)
    poses[:, :2, 2] -= 0.5 * (lo + hi)
    size = float(np.max(hi - lo)) + 60.0  # path + 25 m of view on every side
    res = 0.04
    scene = FloorScene(road_texture(size, res, seed), res, (-size / 2.0, -size / 2.0))
    rng = np.random.default_rng(seed + 1000)
    frames = []
    for k, (t, W) in enumerate(zip(stamps, poses, strict=True)):
        g = effects.apply(scene.render(camera, mounting, W, supersample=4), rng)
        frames.append(Frame(index=k, stamp=float(t), image=np.dstack([g] * 3), gray=g))
    return frames, poses


# ------------------------------------------------------------------------------------------------
# Running the VO and scoring it
# ------------------------------------------------------------------------------------------------


@dataclass
class VoRun:
    """Poses (n, 4, 4) odom_T_base per frame, validity, reasons, time."""

    stamps: FloatArray
    odom_T_base: FloatArray
    valid: NDArray[np.bool_]
    reasons: list[str]
    ms_per_frame: float
    infos: list[dict[str, float]]


def run_vo(frames: Iterable[Frame], camera: PinholeCamera, mounting: Mounting, config: VisualOdometryConfig) -> VoRun:
    vo = VisualOdometry(config, camera, mounting)
    stamps, poses, valid, reasons, times, infos = [], [], [], [], [], []
    for f in frames:
        t0 = time.perf_counter()
        est = vo.update(f)
        times.append(time.perf_counter() - t0)
        stamps.append(f.stamp)
        poses.append(est.odom_T_base)
        valid.append(est.valid)
        reasons.append(getattr(est, "reason", ""))
        infos.append(dict(est.info))
    return VoRun(
        np.asarray(stamps),
        np.asarray(poses),
        np.asarray(valid, bool),
        reasons,
        1000.0 * float(np.mean(times[1:])) if len(times) > 1 else float("nan"),
        infos,
    )


def planar_errors(run: VoRun, world_T_base: FloatArray) -> dict[str, float]:
    """evo APE / RPE of the run against planar truth world_T_base (n, 3, 3) (aligned at the first frame only)."""
    from evo.core import metrics
    from evo.core.trajectory import PoseTrajectory3D

    gt = [se3_from_se2(np.linalg.inv(world_T_base[0]) @ W) for W in world_T_base]
    est = list(run.odom_T_base)
    t_ref = PoseTrajectory3D(poses_se3=gt, timestamps=run.stamps)
    t_est = PoseTrajectory3D(poses_se3=est, timestamps=run.stamps)
    out: dict[str, float] = {}
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((t_ref, t_est))
    out["ate_m"] = float(ape.get_statistic(metrics.StatisticsType.rmse))
    for rel, key, s in (
        (metrics.PoseRelation.translation_part, "rpe1_mm", 1000.0),
        (metrics.PoseRelation.rotation_angle_deg, "rpe1_deg", 1.0),
    ):
        rpe = metrics.RPE(rel, delta=1, delta_unit=metrics.Unit.frames, all_pairs=False)
        rpe.process_data((t_ref, t_est))
        out[key] = s * float(rpe.get_statistic(metrics.StatisticsType.rmse))
    gt_len = float(np.sum(np.linalg.norm(np.diff(np.array([g[:2, 3] for g in gt]), axis=0), axis=1)))
    est_len = float(np.sum(np.linalg.norm(np.diff(run.odom_T_base[:, :2, 3], axis=0), axis=1)))
    out["path_m"] = gt_len
    out["scale"] = est_len / gt_len if gt_len > 0 else float("nan")
    return out


def top_reasons(reasons: list[str], k: int = 2) -> str:
    c = collections.Counter(r.split(" (")[0].split(":")[0] for r in reasons if r)
    return "; ".join(f"{n}x {r}" for r, n in c.most_common(k)) or "-"


# ------------------------------------------------------------------------------------------------
# Frame transforms: crop rows, resize (the camera follows), camera effects
# ------------------------------------------------------------------------------------------------


def transformed_camera(
    camera: PinholeCamera, crop: tuple[int, int] | None, size: tuple[int, int] | None
) -> PinholeCamera:
    cam = camera
    if crop is not None:
        r0, r1 = crop
        cam = replace(cam, cy=cam.cy - r0, height=r1 - r0)
    if size is not None:
        sx, sy = size[0] / cam.width, size[1] / cam.height
        cam = PinholeCamera(
            fx=cam.fx * sx,
            fy=cam.fy * sy,
            cx=(cam.cx + 0.5) * sx - 0.5,
            cy=(cam.cy + 0.5) * sy - 0.5,
            width=size[0],
            height=size[1],
            dist=cam.dist,
        )
    return cam


def transform_frames(
    frames: Iterable[Frame],
    crop: tuple[int, int] | None,
    size: tuple[int, int] | None,
    effects: CameraEffects,
    seed: int,
    distorted: bool,
) -> Iterator[Frame]:
    if distorted and (crop is not None or size is not None):
        raise ValueError("crop / resize of a distorted camera is not supported (undistort first)")
    rng = np.random.default_rng(seed)
    for f in frames:
        g = f.gray
        if crop is not None:
            g = g[crop[0] : crop[1]]
        if size is not None:
            g = cv2.resize(g, size, interpolation=cv2.INTER_AREA)
        g = effects.apply(np.ascontiguousarray(g), rng)
        yield Frame(index=f.index, stamp=f.stamp, image=np.dstack([g] * 3), gray=g, world_T_cam=f.world_T_cam)


def _parse_crop(s: str | None) -> tuple[int, int] | None:
    if not s:
        return None
    a, b = s.split(":")
    return int(a), int(b)


def _parse_size(s: str | None) -> tuple[int, int] | None:
    if not s:
        return None
    w, h = s.lower().split("x")
    return int(w), int(h)


# ------------------------------------------------------------------------------------------------
# Real data without poses: rotation reference from bearing vectors
# ------------------------------------------------------------------------------------------------


def rotation_reference(frames: list[Frame], camera: PinholeCamera, base_T_cam: FloatArray, seed: int = 0) -> FloatArray:
    """Yaw increment (rad) of the base per frame pair (n - 1,), from the camera rotation fitted to all
    Lucas-Kanade tracks of the image (bearing vectors, 2-point RANSAC + Kabsch, 0.003 rad inlier angle)."""
    rng = np.random.default_rng(seed)
    R_bc = base_T_cam[:3, :3]
    out = []
    K_inv = np.linalg.inv(camera.K)
    for f0, f1 in itertools.pairwise(frames):
        p0 = cv2.goodFeaturesToTrack(f0.gray, 400, 0.01, 8)
        if p0 is None or len(p0) < 10:
            out.append(np.nan)
            continue
        p1, st, _ = cv2.calcOpticalFlowPyrLK(f0.gray, f1.gray, p0, None, winSize=(21, 21), maxLevel=3)
        ok = st.ravel() == 1
        if ok.sum() < 10:
            out.append(np.nan)
            continue
        a = np.column_stack([p0.reshape(-1, 2)[ok], np.ones(ok.sum())]) @ K_inv.T
        b = np.column_stack([p1.reshape(-1, 2)[ok], np.ones(ok.sum())]) @ K_inv.T
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        best, best_inl = np.eye(3), np.zeros(len(a), bool)
        for _ in range(200):
            ij = rng.choice(len(a), 2, replace=False)
            R = _kabsch3(a[ij], b[ij])
            inl = np.linalg.norm(a @ R.T - b, axis=1) < 0.003
            if inl.sum() > best_inl.sum():
                best, best_inl = R, inl
        R = _kabsch3(a[best_inl], b[best_inl]) if best_inl.sum() >= 3 else best
        # b = R a: camera rotation curr_R_prev; the base rotation prev_R_curr = R_bc R^T R_bc^T
        Rb = R_bc @ R.T @ R_bc.T
        out.append(float(np.arctan2(Rb[1, 0], Rb[0, 0])))
    return np.asarray(out)


def _kabsch3(a: FloatArray, b: FloatArray) -> FloatArray:
    """Rotation R (3, 3) minimising sum |R a_i - b_i|^2."""
    U, _, Vt = np.linalg.svd(b.T @ a)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return np.asarray(U @ D @ Vt, dtype=np.float64)


# ------------------------------------------------------------------------------------------------
# Commands
# ------------------------------------------------------------------------------------------------


def _config(s: str | None) -> VisualOdometryConfig:
    return VisualOdometryConfig.model_validate(json.loads(s) if s else {})


HEADER = (
    "| case | frames | invalid | ms/frame | ATE m | RPE1 mm | RPE1 deg | path m | scale | most common reasons |\n"
    "|---|---|---|---|---|---|---|---|---|---|"
)


def _row(name: str, run: VoRun, err: dict[str, float]) -> str:
    n = len(run.valid)
    return (
        f"| {name} | {n} | {int((~run.valid[1:]).sum())} | {run.ms_per_frame:.1f} | {err['ate_m']:.3f} "
        f"| {err['rpe1_mm']:.1f} | {err['rpe1_deg']:.3f} | {err['path_m']:.1f} | {err['scale']:.3f} "
        f"| {top_reasons(run.reasons)} |"
    )


def cmd_road(a: argparse.Namespace) -> None:
    camera = PinholeCamera.from_fov(a.width, a.height, a.hfov)
    mounting = Mounting(height=a.cam_height, pitch=float(np.radians(a.pitch)))
    frames, poses = road_sequence(camera, mounting, a.frames, a.fps, a.speed, a.turn, a.seed, EFFECTS[a.effects])
    run = run_vo(frames, camera, mounting, _config(a.set))
    name = f"road {a.width}x{a.height} h={a.cam_height} {a.speed} m/s @ {a.fps} Hz effects={a.effects} seed={a.seed}"
    print(_row(name, run, planar_errors(run, poses)), flush=True)


def cmd_seq(a: argparse.Namespace) -> None:
    for d in a.dirs:
        seq = Sequence(d)
        camera, mounting = seq.camera(), seq.mounting()
        if camera is None or mounting is None or seq.groundtruth is None:
            print(f"| {d.name} | skipped: needs camera_info.yaml, mounting.yaml and groundtruth.txt |")
            continue
        crop, size = _parse_crop(a.crop_rows), _parse_size(a.resize)
        cam = transformed_camera(camera, crop, size)
        frames = list(
            transform_frames(seq.frames(stop=a.frames), crop, size, EFFECTS[a.effects], a.seed, camera.has_distortion)
        )
        cam_T_base = mounting.cam_T_base
        wtb = np.array([se2_from_se3(f.world_T_cam @ cam_T_base) for f in frames if f.world_T_cam is not None])
        if len(wtb) != len(frames):
            frames = [f for f in frames if f.world_T_cam is not None]
        run = run_vo(frames, cam, mounting, _config(a.set))
        tag = f"{d.name} {cam.width}x{cam.height} effects={a.effects}"
        print(_row(tag, run, planar_errors(run, wtb)), flush=True)


def cmd_realsense(a: argparse.Namespace) -> None:
    seq = Sequence(a.dir)
    camera, mounting = seq.camera(), seq.mounting()
    if camera is None or mounting is None:
        raise SystemExit(f"{a.dir}: needs camera_info.yaml and mounting.yaml")
    crop, size = _parse_crop(a.crop_rows), _parse_size(a.resize)
    cam = transformed_camera(camera, crop, size)
    frames = list(transform_frames(seq.frames(stop=a.frames), crop, size, EFFECTS[a.effects], a.seed, False))
    run = run_vo(frames, cam, mounting, _config(a.set))
    ref = rotation_reference(frames, cam, mounting.base_T_cam)
    D = [np.linalg.inv(run.odom_T_base[k - 1]) @ run.odom_T_base[k] for k in range(1, len(frames))]
    vo_yaw = np.array([se2_params(se2_from_se3(T))[2] for T in D])
    vo_step = np.array([np.hypot(T[0, 3], T[1, 3]) for T in D])
    ok = np.isfinite(ref)
    d = np.degrees(vo_yaw[ok] - ref[ok])
    flow = np.array([i.get("floor_flow_px", np.nan) for i in run.infos[1:]])
    print(
        "| case | frames | invalid | ms/frame | VO yaw total deg | reference yaw total deg | yaw diff RMS deg/frame "
        "| VO path m | median floor flow px | most common reasons |\n|---|---|---|---|---|---|---|---|---|---|"
    )
    print(
        f"| {a.dir.name} {cam.width}x{cam.height} effects={a.effects} | {len(frames)} | "
        f"{int((~run.valid[1:]).sum())} | {run.ms_per_frame:.1f} | {np.degrees(vo_yaw.sum()):.1f} "
        f"| {np.degrees(ref[ok].sum()):.1f} | {np.sqrt(np.mean(d**2)):.3f} | {vo_step.sum():.2f} "
        f"| {np.nanmedian(flow):.2f} | {top_reasons(run.reasons)} |"
    )


def cmd_tum_floor(a: argparse.Namespace) -> None:
    """Fraction of each TUM frame's valid depth that lies on the floor (world z within 5 cm of the floor)."""
    seq = Sequence(a.dir)
    cam = seq.camera()
    if cam is None:
        raise SystemExit(f"{a.dir}: needs camera_info.yaml")
    zs, rows = [], []
    for f in seq.frames(with_depth=True):
        if f.depth is None or f.world_T_cam is None:
            continue
        v, u = np.nonzero(f.depth > 0)
        z = f.depth[v, u].astype(np.float64)
        P = np.column_stack([(u - cam.cx) / cam.fx * z, (v - cam.cy) / cam.fy * z, z])
        W = P @ f.world_T_cam[:3, :3].T + f.world_T_cam[:3, 3]
        zs.append(W[:, 2])
        rows.append((f.index, W[:, 2], f.world_T_cam, f.depth.size))
    allz = np.concatenate(zs)
    # floor: the lowest well-populated 5 cm bin of world z (at least 0.5 % of the points)
    hist, edges = np.histogram(allz, bins=np.arange(allz.min(), allz.max() + 0.05, 0.05))
    floor_z = float(edges[np.argmax(hist > 0.005 * allz.size)] + 0.025)
    fr = [float(np.mean(np.abs(z - floor_z) < 0.05)) * z.size / n for _, z, _, n in rows]
    heights = [float(T[2, 3] - floor_z) for _, _, T, _ in rows]
    print("| frames | floor z (world) m | camera above floor m | floor pixels (of all) median | max |")
    print("|---|---|---|---|---|")
    print(
        f"| {len(rows)} | {floor_z:.2f} | {np.median(heights):.2f} ({min(heights):.2f}-{max(heights):.2f}) "
        f"| {np.median(fr):.1%} | {max(fr):.1%} |"
    )
    _tum_sparse_geometry(a.dir, floor_z)


def _tum_sparse_geometry(root: Path, floor_z: float) -> None:
    """Camera height above the floor, optical-axis depression and roll of the 1 Hz frames (from the ground truth)."""
    seq = Sequence(root)
    sparse = sorted((root / "sparse_1hz").glob("*.png"))
    if seq.groundtruth is None or not sparse:
        return
    P, ok = seq.groundtruth.at([float(p.stem) for p in sparse])
    rows = []
    for T, good in zip(P, ok, strict=True):
        if not good:
            continue
        z_axis, x_axis = T[:3, 2], T[:3, 0]  # optical axis and image-right axis in the world (z up)
        rows.append((T[2, 3] - floor_z, np.degrees(-np.arcsin(z_axis[2])), np.degrees(np.arcsin(x_axis[2]))))
    a = np.array(rows)
    steps = np.linalg.norm(np.diff(P[ok][:, :3, 3], axis=0), axis=1)
    print("\n| 1 Hz frames | camera above floor m | axis below horizontal deg | roll deg | step m |")
    print("|---|---|---|---|---|")
    print(
        f"| {len(a)} | {a[:, 0].min():.2f}-{a[:, 0].max():.2f} | {a[:, 1].min():.1f}-{a[:, 1].max():.1f} "
        f"| {a[:, 2].min():.1f}-{a[:, 2].max():.1f} | {steps.min():.2f}-{steps.max():.2f} |"
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m tests.odometry.vo_bench", description=__doc__.split("\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    common: list[tuple[tuple[str, ...], dict[str, Any]]] = [
        (("--effects",), {"choices": sorted(EFFECTS), "default": "none"}),
        (("--seed",), {"type": int, "default": 1}),
        (("--set",), {"default": None, "help": "VisualOdometryConfig overrides as JSON"}),
    ]
    r = sub.add_parser("road")
    for k, v in (("--width", 416), ("--height", 128), ("--frames", 200)):
        r.add_argument(k, type=int, default=v)
    for k, f in (("--cam-height", 1.65), ("--pitch", 0.0), ("--hfov", 81.0), ("--speed", 8.0), ("--fps", 10.0)):
        r.add_argument(k, type=float, default=f)
    r.add_argument("--turn", type=float, default=0.15)
    s = sub.add_parser("seq")
    s.add_argument("dirs", nargs="+", type=Path)
    rs = sub.add_parser("realsense")
    rs.add_argument("dir", type=Path)
    for p in (s, rs):
        p.add_argument("--crop-rows", default=None)
        p.add_argument("--resize", default=None)
        p.add_argument("--frames", type=int, default=None)
    for p in (r, s, rs):
        for names, kw in common:
            p.add_argument(*names, **kw)
    t = sub.add_parser("tum-floor")
    t.add_argument("dir", type=Path)
    a = ap.parse_args(argv)
    cv2.setNumThreads(1)
    print(f"<!-- monohazard from {Path(monohazard.__file__).parent} -->")
    commands: dict[str, Callable[[argparse.Namespace], None]] = {
        "road": cmd_road,
        "seq": cmd_seq,
        "realsense": cmd_realsense,
        "tum-floor": cmd_tum_floor,
    }
    if a.cmd in ("road", "seq"):
        print(HEADER)
    commands[a.cmd](a)
    return 0


if __name__ == "__main__":
    sys.exit(main())
