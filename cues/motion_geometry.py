"""Geometry shared by the motion cues (expected flow, epipolar depth).

Inverse-depth parametrisation of a feature along its anchor ray, the pixel it predicts under
``b_T_a``, and the predicted-pixel covariance from the motion covariance.

The method, its equations and its measured behaviour: docs/CUES.md (``motion_geometry``).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from monohazard.geometry.camera import PinholeCamera
from monohazard.geometry.transforms import base_to_odom_xy, invert
from monohazard.grids.evidence import Readings, cell_evidence
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MIN_Z = 1e-6


def skew(v: FloatArray) -> FloatArray:
    """Cross-product matrices, shape (N, 3, 3), of vectors ``v`` of shape (N, 3)."""
    S = np.zeros((v.shape[0], 3, 3))
    S[:, 0, 1] = -v[:, 2]
    S[:, 0, 2] = v[:, 1]
    S[:, 1, 0] = v[:, 2]
    S[:, 1, 2] = -v[:, 0]
    S[:, 2, 0] = -v[:, 1]
    S[:, 2, 1] = v[:, 0]
    return S


@dataclass(frozen=True)
class Projection:
    """Predicted pixels of inverse-depth points and their Jacobians.

    Attributes
    ----------
    uv : ndarray, shape (N, 2)
        Predicted pixels in camera b (px).
    J_rho : ndarray, shape (N, 2)
        d uv / d rho (px per 1/m).
    J_motion : ndarray, shape (N, 2, 6)
        d uv / d delta for the motion perturbation delta (x, y, z, rx, ry, rz) in the current base.
    front : ndarray of bool, shape (N,)
        Points in front of camera b.
    """

    uv: FloatArray
    J_rho: FloatArray
    J_motion: FloatArray
    front: BoolArray


def project_inverse_depth(
    camera: PinholeCamera,
    camb_T_cama: FloatArray,
    base_T_cam: FloatArray,
    rays_a: FloatArray,
    rho: FloatArray,
) -> Projection:
    """Project anchored inverse-depth points into camera b, with Jacobians.

    Parameters
    ----------
    camera : PinholeCamera
    camb_T_cama : ndarray, shape (4, 4) or (N, 4, 4)
        Camera a (earlier) into camera b (current), shared or one per point.
    base_T_cam : ndarray, shape (4, 4)
        Camera mounting (optical -> base).
    rays_a : ndarray, shape (N, 3)
        Rays in camera a with z = 1.
    rho : ndarray, shape (N,)
        Inverse depths (1/m) along ``rays_a``.
    """
    if camb_T_cama.ndim == 3:  # one transform per point
        R = camb_T_cama[:, :3, :3]
        t = camb_T_cama[:, :3, 3]
        # X~_b = R r_a + rho t
        Xs = np.einsum("nij,nj->ni", R, rays_a) + rho[:, None] * t
    else:
        R = camb_T_cama[:3, :3]
        t = np.broadcast_to(camb_T_cama[:3, 3], rays_a.shape)
        Xs = rays_a @ R.T + rho[:, None] * t
    z = Xs[:, 2]
    front = z > MIN_Z
    zs = np.where(front, z, MIN_Z)
    fx, fy = camera.fx, camera.fy
    uv = np.column_stack([fx * Xs[:, 0] / zs + camera.cx, fy * Xs[:, 1] / zs + camera.cy])
    # dpi/dX~ = [[fx/z, 0, -fx x/z^2], [0, fy/z, -fy y/z^2]]
    Jpi = np.zeros((len(rho), 2, 3))
    Jpi[:, 0, 0] = fx / zs
    Jpi[:, 0, 2] = -fx * Xs[:, 0] / zs**2
    Jpi[:, 1, 1] = fy / zs
    Jpi[:, 1, 2] = -fy * Xs[:, 1] / zs**2
    J_rho = np.einsum("nij,nj->ni", Jpi, t)
    # Y = base_T_cam applied to the scaled camera-b point: Y = base_R_cam X~ + rho base_t_cam
    base_R_cam = base_T_cam[:3, :3]
    Y = Xs @ base_R_cam.T + rho[:, None] * base_T_cam[:3, 3]
    cam_R_base = base_R_cam.T
    dX = np.zeros((len(rho), 3, 6))
    # dX~/d delta_t = -rho cam_R_base ; dX~/d delta_r = cam_R_base [Y]_x
    dX[:, :, :3] = -rho[:, None, None] * cam_R_base[None]
    dX[:, :, 3:] = cam_R_base[None] @ skew(Y)
    return Projection(uv=uv, J_rho=J_rho, J_motion=Jpi @ dX, front=front)


def camb_T_cama(odom_T_base_a: FloatArray, odom_T_base_b: FloatArray, base_T_cam: FloatArray) -> FloatArray:
    """Camera a into camera b from the two base poses in odom, shape (4, 4)."""
    return invert(base_T_cam) @ invert(odom_T_base_b) @ odom_T_base_a @ base_T_cam


def pixel_covariance(J_motion: FloatArray, cov_motion: FloatArray, sigma_px: float) -> FloatArray:
    """Predicted-pixel covariance ``J Sigma J^T + sigma_px^2 I``, shape (N, 2, 2) (Sigma (6, 6) or (N, 6, 6))."""
    S = J_motion @ cov_motion @ np.swapaxes(J_motion, 1, 2)
    S[:, 0, 0] += sigma_px**2
    S[:, 1, 1] += sigma_px**2
    return S


def inv2(S: FloatArray) -> FloatArray:
    """Inverses of (N, 2, 2) symmetric matrices."""
    a, b, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 1]
    det = np.maximum(a * d - b * b, 1e-18)
    out = np.empty_like(S)
    out[:, 0, 0] = d / det
    out[:, 1, 1] = a / det
    out[:, 0, 1] = -b / det
    out[:, 1, 0] = -b / det
    return out


class PoseHistory:
    """Base poses in odom and per-frame motion covariances for the last frames, by frame index."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._poses: OrderedDict[int, tuple[FloatArray, FloatArray]] = OrderedDict()

    def clear(self) -> None:
        self._poses.clear()

    def add(self, index: int, odom_T_base: FloatArray, covariance: FloatArray) -> None:
        """Record frame ``index`` (covariance = of the motion from the previous frame to this one)."""
        self._poses[index] = (np.asarray(odom_T_base, np.float64), np.asarray(covariance, np.float64))
        while len(self._poses) > self.size:
            self._poses.popitem(last=False)

    def pose(self, index: int) -> FloatArray | None:
        item = self._poses.get(index)
        return None if item is None else item[0]

    def covariance_between(self, index_a: int, index_b: int) -> FloatArray | None:
        """Summed motion covariance of frames a+1..b (6, 6), None if a frame is missing."""
        total = np.zeros((6, 6))
        for k in range(index_a + 1, index_b + 1):
            item = self._poses.get(k)
            if item is None:
                return None
            total += item[1]
        return total


def aggregate_cells(
    window: GridWindow,
    xy_odom: FloatArray,
    values: FloatArray,
    hazard: BoolArray,
    hazard_fraction: float,
) -> tuple[NDArray[np.float32], BoolArray]:
    """Per-cell LLR of readings already in odom, by the grids' rule (:func:`monohazard.grids.evidence.cell_evidence`).

    For callers that work in odom coordinates and apply ``hazard.max_range`` themselves
    (``expected_flow``); new code should pass base-frame :class:`~monohazard.grids.evidence.Readings`
    to ``cell_evidence`` directly.

    Returns
    -------
    llr : ndarray, shape (rows, cols), float32
    observed : ndarray of bool, shape (rows, cols)
    """
    ev = cell_evidence(
        window,
        np.eye(4),
        Readings.of(xy_odom, values, hazard),
        origin_xy=(0.0, 0.0),
        max_range=np.inf,
        hazard_fraction=hazard_fraction,
    )
    return ev.llr, ev.observed


def to_odom_xy(odom_T_base: FloatArray, xy_base: FloatArray) -> FloatArray:
    """Planar points (N, 2) from the base frame into odom (:func:`monohazard.geometry.transforms.base_to_odom_xy`)."""
    return base_to_odom_xy(odom_T_base, xy_base)
