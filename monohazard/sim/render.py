"""Render a scene with MuJoCo and write it as a TUM RGB-D style folder (docs/DATASET.md).

MuJoCo is imported lazily, inside the functions that need it. The OpenGL backend is taken
from ``$MUJOCO_GL`` if set; otherwise ``egl`` is probed (in a subprocess, since the backend is
fixed when mujoco is imported) and ``osmesa`` is the fallback.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from monohazard.errors import ConfigError
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.io.writer import SequenceWriter
from monohazard.sim.check import MAX_RESIDUAL_P95, ResidualAccumulator, SimCheckError
from monohazard.sim.effects import CameraEffects, frame_flow, margin_px
from monohazard.sim.groundtruth import (
    DROPOFF,
    FREE,
    OBSTACLE,
    OUTSIDE,
    OVERHANG,
    hazards_dict,
    make_grid,
)
from monohazard.sim.mjcf import scene_xml
from monohazard.sim.path import CameraPath, camera_path
from monohazard.sim.scenes import (
    BAND,
    DROP_Z,
    FOOTPRINT_ROLES,
    SUPPORT_ROLES,
    WALL_ROLES,
    Box,
    Scene,
)
from monohazard.sim.textures import default_cache_dir

GENERATOR_VERSION = 1

#: ``mujoco_R_optical``: MuJoCo cameras look along -z with y up; OpenCV along +z with y down.
MJCAM_R_OPTICAL = np.diag([1.0, -1.0, -1.0])

_PROBE = (
    "import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco/>'); "
    "mujoco.Renderer(m, 8, 8).close()"
)


def mask_code(box: Box) -> int:
    """Per-pixel mask code of a box's surface.

    0 robot-level floor, 1 floor below it (stairs, lower floor), 2 overhanging structure
    (in the band, not standing on the floor), 3 standing structure (walls, legs, clutter,
    chairs), 4 anything else (ceiling, structure entirely above the band).
    """
    if box.role == "floor":
        return FREE
    if box.role in SUPPORT_ROLES:
        return DROPOFF
    if box.role == "ceiling":
        return OUTSIDE
    if box.role in FOOTPRINT_ROLES or box.role in WALL_ROLES or box.lo[2] <= BAND[0]:
        return OBSTACLE
    if box.hi[2] > BAND[0] and box.lo[2] < BAND[1]:
        return OVERHANG
    return OUTSIDE


def choose_gl_backend() -> str:
    """Pick the offscreen GL backend (sets ``$MUJOCO_GL`` before mujoco is imported)."""
    if os.environ.get("MUJOCO_GL"):
        return os.environ["MUJOCO_GL"]
    if "mujoco" in sys.modules:
        raise ConfigError(
            "MUJOCO_GL",
            "mujoco was imported before monohazard.sim could choose an offscreen GL backend; "
            "set MUJOCO_GL=egl (or osmesa) in the environment, or import monohazard.sim first",
        )
    errors = []
    for backend in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=backend)
        if backend == "osmesa":
            env["PYOPENGL_PLATFORM"] = "osmesa"
        try:
            res = subprocess.run(
                [sys.executable, "-c", _PROBE],
                env=env,
                capture_output=True,
                timeout=120,
                check=False,
            )
        except (OSError, subprocess.TimeoutExpired) as exc:
            errors.append(f"{backend}: {exc}")
            continue
        if res.returncode == 0:
            os.environ["MUJOCO_GL"] = backend
            if backend == "osmesa":
                os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
            return backend
        errors.append(f"{backend}: {res.stderr.decode(errors='replace').strip().splitlines()[-1:]}")
    raise ConfigError(
        "MUJOCO_GL", "no offscreen OpenGL backend works (tried egl, osmesa): " + "; ".join(errors)
    )


def _mujoco() -> Any:
    choose_gl_backend()
    try:
        import mujoco
    except ImportError as exc:
        raise ConfigError(
            "monohazard.sim", "rendering needs MuJoCo: pip install 'monohazard[sim]'"
        ) from exc
    return mujoco


def fovy_deg(camera: PinholeCamera) -> float:
    """MuJoCo ``fovy`` (vertical field of view, degrees) of a centred square-pixel camera."""
    return float(np.degrees(2.0 * np.arctan(0.5 * camera.height / camera.fy)))


def mujoco_cam_pose(
    world_T_cam: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """MuJoCo camera ``pos`` (3,) and ``quat`` (w, x, y, z) for an optical-frame pose (4, 4)."""
    world_R_mjcam = world_T_cam[:3, :3] @ MJCAM_R_OPTICAL
    x, y, z, w = Rotation.from_matrix(world_R_mjcam).as_quat()
    return world_T_cam[:3, 3].copy(), np.array([w, x, y, z])


class SceneRenderer:
    """Offscreen renderer of one scene: RGB, depth along the optical axis and geom ids.

    Parameters
    ----------
    scene : Scene
    camera : PinholeCamera
        Square pixels, principal point at the image centre (MuJoCo's pinhole model).
    texture_dir : Path, optional
        Texture cache (default: ``default_cache_dir() / "textures"``).
    """

    def __init__(
        self, scene: Scene, camera: PinholeCamera, texture_dir: Path | None = None
    ) -> None:
        if (
            abs(camera.fx - camera.fy) > 1e-6 * camera.fx
            or abs(camera.cx - (camera.width - 1) / 2) > 1e-6
            or abs(camera.cy - (camera.height - 1) / 2) > 1e-6
        ):
            raise ConfigError(
                "render", "camera: MuJoCo renders square pixels with a centred principal point"
            )
        self.mj = _mujoco()
        self.scene = scene
        self.camera = camera
        tex = texture_dir if texture_dir is not None else default_cache_dir() / "textures"
        self.model = self.mj.MjModel.from_xml_string(
            scene_xml(scene, tex, camera.width, camera.height, fovy_deg(camera))
        )
        self.data = self.mj.MjData(self.model)
        self.renderer = self.mj.Renderer(self.model, camera.height, camera.width)
        names = {b.name: i for i, b in enumerate(scene.boxes)}
        self.geom_boxes = [
            names[self.mj.mj_id2name(self.model, self.mj.mjtObj.mjOBJ_GEOM, g)]
            for g in range(self.model.ngeom)
        ]

    def close(self) -> None:
        self.renderer.close()

    def __enter__(self) -> SceneRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def render(
        self, world_T_cam: NDArray[np.float64]
    ) -> tuple[NDArray[np.uint8], NDArray[np.float32], NDArray[np.int32]]:
        """Render one view.

        Parameters
        ----------
        world_T_cam : ndarray, shape (4, 4)
            Pose of the OpenCV optical frame in the world.

        Returns
        -------
        rgb : ndarray of uint8, shape (H, W, 3)
        depth : ndarray of float32, shape (H, W)
            Depth along the optical axis (optical-frame z), metres. MuJoCo's renderer
            linearises the OpenGL depth buffer, which is the planar eye-space depth, not the
            distance along the ray (checked by :mod:`monohazard.sim.check`).
        geom_id : ndarray of int32, shape (H, W)
            MuJoCo geom id per pixel, -1 for none.
        """
        pos, quat = mujoco_cam_pose(world_T_cam)
        self.model.cam_pos[0] = pos
        self.model.cam_quat[0] = quat
        self.mj.mj_forward(self.model, self.data)
        r = self.renderer
        r.update_scene(self.data, camera=0)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().astype(np.float32)
        r.disable_depth_rendering()
        r.enable_segmentation_rendering()
        seg = r.render()
        r.disable_segmentation_rendering()
        geom = np.where(seg[..., 1] == int(self.mj.mjtObj.mjOBJ_GEOM), seg[..., 0], -1).astype(
            np.int32
        )
        return rgb, depth, geom

    def mask(
        self,
        geom_id: NDArray[np.int32],
        depth_m: NDArray[np.float64],
        world_T_cam: NDArray[np.float64],
        camera: PinholeCamera | None = None,
    ) -> NDArray[np.uint8]:
        """Per-pixel ground-truth codes (H, W) of what each pixel shows (grid codes)."""
        lut = np.array(
            [mask_code(self.scene.boxes[i]) for i in self.geom_boxes] + [OUTSIDE], dtype=np.uint8
        )
        out = lut[np.where(geom_id >= 0, geom_id, len(self.geom_boxes))]
        # The vertical faces of the robot-level floor at a hole are part of the drop.
        floor = np.isin(
            geom_id,
            [g for g, i in enumerate(self.geom_boxes) if self.scene.boxes[i].role == "floor"],
        )
        if floor.any():
            rows, cols = np.nonzero(floor)
            cam = camera if camera is not None else self.camera
            rays = cam.rays(np.column_stack([cols, rows]).astype(np.float64))
            z_world = (rays * depth_m[rows, cols][:, None]) @ world_T_cam[2, :3] + world_T_cam[2, 3]
            out[rows[z_world < DROP_Z], cols[z_world < DROP_Z]] = DROPOFF
        return np.asarray(out, dtype=np.uint8)


def render_sequence(
    scene: Scene,
    out_dir: str | Path,
    *,
    n_frames: int | None = None,
    fps: float = 15.0,
    speed: float = 0.7,
    camera_height: float = 1.0,
    pitch_deg: float = 0.0,
    hfov_deg: float = 65.0,
    width: int = 640,
    height: int = 480,
    masks: bool = True,
    check: bool = True,
    texture_dir: Path | None = None,
) -> Path:
    """Render ``scene`` along its path and write the sequence folder (docs/DATASET.md).

    Parameters
    ----------
    scene : Scene
    out_dir : str or Path
        Created if missing; PNGs already in its ``rgb/``, ``depth/`` and ``masks/`` are
        removed first, other files of the same names are overwritten.
    n_frames : int, optional
        Default: the whole path up to its stop before the first hazard (more is clamped).
    fps : float
        Frame rate, Hz.
    speed : float
        Forward speed, m/s.
    camera_height : float
        Optical centre above the floor, metres.
    pitch_deg : float
        Downward tilt of the optical axis, degrees.
    hfov_deg : float
        Horizontal field of view, degrees.
    width, height : int
        Image size, pixels.
    masks : bool
        Also write ``masks/`` (per-pixel ground-truth codes of what each pixel shows).
    check : bool
        Raise :class:`~monohazard.sim.check.SimCheckError` if the depth residual's 95th
        percentile exceeds 1 cm (``ground_truth/depth_residual.json`` is written either way).
    texture_dir : Path, optional
        Texture cache.

    Returns
    -------
    Path
        The sequence folder.
    """
    if not 1.0 < hfov_deg < 170.0:
        raise ConfigError("render", f"hfov_deg: expected 1..170 degrees, got {hfov_deg}")
    if width < 8 or height < 8:
        raise ConfigError(
            "render", f"image size: expected at least 8x8 pixels, got {width}x{height}"
        )
    out = Path(out_dir)
    camera = PinholeCamera.from_fov(width, height, hfov_deg)
    mounting = Mounting(height=camera_height, pitch=float(np.radians(pitch_deg)))
    path: CameraPath = camera_path(
        scene, mounting=mounting, fps=fps, speed=speed, n_frames=n_frames
    )
    writer = SequenceWriter(out, depth_scale=1000.0)
    (out / "ground_truth").mkdir(parents=True, exist_ok=True)
    acc: ResidualAccumulator
    t_start, cpu_start = time.perf_counter(), time.process_time()
    effects: CameraEffects | None = None
    render_camera = camera
    margin = 0
    raw_dist = scene.effects.get("distortion") if scene.effects else None
    dist = [float(d) for d in raw_dist] if isinstance(raw_dist, list) and raw_dist else None
    if scene.effects:
        if dist:
            margin = margin_px(camera, dist)
            render_camera = PinholeCamera(
                fx=camera.fx,
                fy=camera.fy,
                cx=camera.cx + margin,
                cy=camera.cy + margin,
                width=camera.width + 2 * margin,
                height=camera.height + 2 * margin,
            )
        effects = CameraEffects(dict(scene.effects), camera, fps, margin)
    crop = (slice(margin, margin + camera.height), slice(margin, margin + camera.width))
    with SceneRenderer(scene, render_camera, texture_dir) as rend:
        acc = ResidualAccumulator(scene, rend.geom_boxes)
        for k in range(len(path)):
            world_T_cam = path.world_T_cam[k]
            rgb_big, depth_big, geom_big = rend.render(world_T_cam)
            depth, geom = depth_big[crop], geom_big[crop]
            if effects is not None:
                flow = None
                if len(path) > 1 and effects.params.get("exposure_ms"):
                    j0, j1 = (k, k + 1) if k + 1 < len(path) else (k - 1, k)
                    flow = frame_flow(
                        render_camera,
                        depth_big.astype(np.float64),
                        np.linalg.inv(path.world_T_cam[j0]) @ path.world_T_cam[j1],
                    )
                rgb = effects.apply(rgb_big, flow)
            else:
                rgb = rgb_big
            t = float(path.stamps[k])
            depth_q = writer.add(t, rgb, depth, world_T_cam=world_T_cam)
            assert depth_q is not None
            acc.add(camera, depth_q, geom, world_T_cam)
            if masks:
                writer.add_mask(t, rend.mask(geom, depth_q, world_T_cam, camera))
    elapsed, cpu = time.perf_counter() - t_start, time.process_time() - cpu_start
    out_camera = PinholeCamera(
        fx=camera.fx,
        fy=camera.fy,
        cx=camera.cx,
        cy=camera.cy,
        width=camera.width,
        height=camera.height,
        dist=tuple(dist) if dist else (),
    )
    writer.close(
        out_camera,
        mounting,
        {
            "fps": float(fps),
            "frames": len(path),
            "generator": "monohazard.sim",
            "generator_version": GENERATOR_VERSION,
            "scene": {"kind": scene.kind, "seed": scene.seed},
            "speed": float(speed),
            "render_seconds": round(elapsed, 3),
            "render_cpu_seconds": round(cpu, 3),  # this process, all threads (wall time under load misleads)
        },
        camera_name="monohazard_sim",
    )
    if effects is not None:
        (out / "ground_truth" / "effects.json").write_text(
            json.dumps(
                {
                    "params": _finite(scene.effects),
                    "exposure_gain": [round(g, 5) for g in effects.gains],
                    "render_margin_px": margin,
                    "note": "rgb/ is raw (distorted per camera_info.yaml D); depth/, masks/ are "
                    "rectified to K",
                },
                indent=1,
            )
        )
    grid = make_grid(scene)
    np.savez_compressed(
        out / "ground_truth" / "grid.npz",
        codes=grid.codes,
        resolution=np.float64(grid.resolution),
        origin_xy=np.asarray(grid.origin_xy),
    )
    (out / "ground_truth" / "hazards.json").write_text(json.dumps(hazards_dict(scene), indent=1))
    scene_doc = asdict(scene)
    scene_doc["render"] = {
        "distortion": list(dist) if dist else None,
        "n_frames": len(path),
        "fps": fps,
        "speed": speed,
        "camera_height": camera_height,
        "pitch_deg": pitch_deg,
        "hfov_deg": hfov_deg,
        "width": width,
        "height": height,
        "generator_version": GENERATOR_VERSION,
    }
    (out / "ground_truth" / "scene.json").write_text(
        json.dumps(_finite(scene_doc), indent=1, allow_nan=False)
    )
    summary = acc.summary()
    (out / "ground_truth" / "depth_residual.json").write_text(
        json.dumps(_finite(summary), indent=1, allow_nan=False)
    )
    if check and not summary["ok"]:
        raise SimCheckError(
            f"{out}: back-projected depth misses the scene surfaces: p95 residual "
            f"{summary['residual']['p95']:.4f} m > {MAX_RESIDUAL_P95} m "
            "(see ground_truth/depth_residual.json)"
        )
    return out


def _finite(o: Any) -> Any:
    """JSON-safe copy: tuples become lists, non-finite floats become None."""
    if isinstance(o, dict):
        return {str(k): _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, np.generic):
        return _finite(o.item())
    if isinstance(o, float) and not np.isfinite(o):
        return None
    return o
