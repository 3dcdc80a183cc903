"""Built-in sanity check: rendered depth, back-projected with the ground-truth pose and
intrinsics, must land on the scene's analytic box surfaces.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from monohazard.errors import MonohazardError
from monohazard.geometry.camera import PinholeCamera
from monohazard.geometry.transforms import apply
from monohazard.sim.scenes import Scene

#: Residual (95th percentile) above which a rendered sequence is rejected, metres.
MAX_RESIDUAL_P95 = 0.01


class SimCheckError(MonohazardError):
    """The rendered depth does not agree with the scene geometry."""


def backproject(
    camera: PinholeCamera,
    depth_m: NDArray[np.floating[Any]],
    world_T_cam: NDArray[np.float64],
    uv: NDArray[np.int64],
) -> NDArray[np.float64]:
    """World points (N, 3) of pixels ``uv`` (N, 2; column, row) with depth along the optical axis.

    Parameters
    ----------
    camera : PinholeCamera
    depth_m : ndarray, shape (H, W)
        Depth along the optical axis (z of the OpenCV optical frame), metres.
    world_T_cam : ndarray, shape (4, 4)
    uv : ndarray of int, shape (N, 2)
    """
    z = np.asarray(depth_m, dtype=np.float64)[uv[:, 1], uv[:, 0]]
    rays = camera.rays(uv.astype(np.float64))
    return np.asarray(apply(world_T_cam, rays * z[:, None]), dtype=np.float64)


def box_surface_distance(
    points: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Unsigned distance (N,) from points (N, 3) to the surfaces of boxes lo..hi (N, 3 each)."""
    outside = np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)
    inside = np.min(np.minimum(points - lo, hi - points), axis=1)
    return np.asarray(np.where(outside > 0, outside, np.abs(inside)), dtype=np.float64)


@dataclass
class ResidualAccumulator:
    """Collects per-pixel residuals over a sequence.

    Attributes
    ----------
    scene : Scene
    geom_boxes : list of int
        For each MuJoCo geom id, the index of its box in ``scene.boxes``.
    stride : int
        Pixel subsampling step in both directions.
    """

    scene: Scene
    geom_boxes: list[int]
    stride: int = 4
    residuals: list[NDArray[np.float64]] = field(default_factory=list)
    floor_z: list[NDArray[np.float64]] = field(default_factory=list)
    n_frames: int = 0

    def add(
        self,
        camera: PinholeCamera,
        depth_m: NDArray[np.floating[Any]],
        geom_id: NDArray[np.integer[Any]],
        world_T_cam: NDArray[np.float64],
    ) -> None:
        """Add one frame: depth (H, W) in metres (0 = invalid), geom ids (H, W) (-1 = none)."""
        gid = np.asarray(geom_id)
        # Only pixels whose 3x3 neighbourhood shows the same geom (no silhouette edges).
        same = (ndimage.maximum_filter(gid, size=3) == gid) & (
            ndimage.minimum_filter(gid, size=3) == gid
        )
        mask = same & (gid >= 0) & (np.asarray(depth_m) > 0)
        sub = np.zeros_like(mask)
        sub[:: self.stride, :: self.stride] = True
        rows, cols = np.nonzero(mask & sub)
        if rows.size == 0:
            return
        uv = np.column_stack([cols, rows]).astype(np.int64)
        P = backproject(camera, depth_m, world_T_cam, uv)
        idx = np.asarray(self.geom_boxes)[gid[rows, cols]]
        lo = np.array([b.lo for b in self.scene.boxes])[idx]
        hi = np.array([b.hi for b in self.scene.boxes])[idx]
        self.residuals.append(box_surface_distance(P, lo, hi))
        is_floor = np.array([b.role == "floor" for b in self.scene.boxes])[idx]
        top = is_floor & (P[:, 2] > -0.02)
        self.floor_z.append(P[top, 2])
        self.n_frames += 1

    def summary(self) -> dict[str, Any]:
        """``depth_residual.json`` content: median / p95 / max residual (m) and the verdict."""
        r = np.concatenate(self.residuals) if self.residuals else np.zeros(0)
        fz = np.abs(np.concatenate(self.floor_z)) if self.floor_z else np.zeros(0)

        def stats(a: NDArray[np.float64]) -> dict[str, float]:
            if a.size == 0:
                return {"median": float("nan"), "p95": float("nan"), "max": float("nan")}
            return {
                "median": float(np.median(a)),
                "p95": float(np.percentile(a, 95)),
                "max": float(a.max()),
            }

        out: dict[str, Any] = {
            "description": "distance (m) from back-projected depth pixels to their box surface",
            "frames": self.n_frames,
            "pixels": int(r.size),
            "residual": stats(r),
            "floor_abs_z": stats(fz),
            "threshold_p95": MAX_RESIDUAL_P95,
        }
        out["ok"] = bool(r.size > 0 and out["residual"]["p95"] <= MAX_RESIDUAL_P95)
        return out
