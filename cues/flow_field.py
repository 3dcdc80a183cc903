"""Flow computation of the flow-discontinuity cue: work-image geometry, grid flow, spreading."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from monohazard.flow import track_lk
from monohazard.geometry.camera import PinholeCamera, ground_points, horizon_row
from monohazard.geometry.transforms import invert

if TYPE_CHECKING:
    from monohazard.cues.flow_discontinuity import FlowDiscontinuityConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class DisFlow:
    """OpenCV DIS dense flow (ULTRAFAST preset), built once and reused."""

    def __init__(self) -> None:
        self._dis = cv2.DISOpticalFlow.create(cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST)

    def calc(self, curr: NDArray[np.uint8], prev: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Dense flow (h, w, 2) from ``curr`` into ``prev`` (px)."""
        return np.asarray(self._dis.calc(curr, prev, None), dtype=np.float32)  # type: ignore[call-overload]


def small_image(gray: NDArray[np.uint8], camera: PinholeCamera, presmooth_sigma: float) -> NDArray[np.uint8]:
    """Grey image downsized to the work camera (INTER_AREA), then Gaussian-smoothed (px)."""
    img = cv2.resize(gray, (camera.width, camera.height), interpolation=cv2.INTER_AREA)
    if presmooth_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), presmooth_sigma)
    return np.asarray(img, dtype=np.uint8)


class FlowGeometry:
    """Per-pixel geometry of the work image (constant for a mounting)."""

    def __init__(self, camera: PinholeCamera, base_T_cam: FloatArray, step: int) -> None:
        self.camera = camera
        self.base_T_cam = base_T_cam
        h, w = camera.height, camera.width
        vs, us = np.mgrid[0:h, 0:w]
        uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
        self.uv = uv
        floor, valid = ground_points(camera, base_T_cam, uv)
        self.floor_base = floor  # (h*w, 3) floor points in base, NaN above the horizon
        self.floor_xy = np.ascontiguousarray(floor[:, :2])  # (h*w, 2) their x, y (m), contiguous for row gathers
        self.floor_valid = valid
        rays_cam = camera.rays(uv)
        self.rays_base = rays_cam @ base_T_cam[:3, :3].T  # (h*w, 3), cam z = 1
        # horizon line v_h(u) (linear in u)
        v0 = horizon_row(camera, base_T_cam, 0.0)
        v1 = horizon_row(camera, base_T_cam, float(w - 1))
        self.horizon = (v0 + (v1 - v0) * (us / max(w - 1, 1))).astype(np.float32)  # (h, w)
        # grid cell centres
        gh, gw = h // step, w // step
        gv, gu = np.mgrid[0:gh, 0:gw]
        self.grid_shape = (gh, gw)
        self.grid_uv = np.column_stack([(gu.ravel() + 0.5) * step - 0.5, (gv.ravel() + 0.5) * step - 0.5]).astype(
            np.float64
        )
        gfloor, gvalid = ground_points(camera, base_T_cam, self.grid_uv)
        self.grid_floor_base = gfloor
        self.grid_floor_valid = gvalid
        # constants of predicted_flow_terms at the cell centres (the per-frame part is flow_terms)
        self.cam_T_base = invert(base_T_cam)
        self.grid_rays_cam = camera.rays(self.grid_uv)  # (gh*gw, 3), cam z = 1
        self.grid_rays_base = self.grid_rays_cam @ base_T_cam[:3, :3].T
        self.grid_rho_floor = floor_inverse_depth(base_T_cam, gfloor, gvalid)  # (gh*gw,) 1/m, 0 off the floor
        # inverse floor depth per pixel (1/m, camera z), floored at 0.05 1/m: the labelling scale
        rho = np.zeros(h * w)
        # floor point in the camera frame: cam_T_base p = R^T (p - t)
        z_cam = ((floor[valid] - base_T_cam[:3, 3]) @ base_T_cam[:3, :3])[:, 2]
        rho[valid] = 1.0 / np.maximum(z_cam, 1e-6)
        self.rho_floor_ref = np.maximum(rho.reshape(h, w), 0.05)
        self.rho_floor_ref32 = self.rho_floor_ref.astype(np.float32)


def predicted_flow_terms(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_T_curr: FloatArray,
    uv: FloatArray,
    floor_base: FloatArray,
    floor_valid: BoolArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Flow (current -> previous pixel) of points at infinity, per unit inverse depth, and of the floor.

    With ``prevcam_T_cam = cam_T_base prev_T_curr base_T_cam`` a point X (current camera frame)
    moves to ``prevcam_T_cam X`` and projects to ``u_prev``; the flow is ``u_prev - u``. Along
    the ray X = Z (x, y, 1) the flow is linearised in the inverse depth rho = 1/Z as
    ``f(rho) = f_inf + rho b``, ``b = f(rho=1) - f_inf``.

    Parameters
    ----------
    camera : PinholeCamera
        Work-resolution camera.
    base_T_cam, prev_T_curr : ndarray, shape (4, 4)
    uv : ndarray, shape (N, 2)
        Current pixels.
    floor_base : ndarray, shape (N, 3)
        Their floor points in the current base frame (NaN above the horizon).
    floor_valid : ndarray of bool, shape (N,)

    Returns
    -------
    f_inf : ndarray, shape (N, 2)
        Flow of a point at infinity (px).
    b : ndarray, shape (N, 2)
        Flow per unit inverse depth (px m).
    rho_floor : ndarray, shape (N,)
        Inverse depth (1/m, camera z) of the floor along each ray; 0 where it does not hit.
    """
    f_inf, b = flow_terms(camera, invert(base_T_cam), base_T_cam, prev_T_curr, camera.rays(uv), uv)
    return f_inf, b, floor_inverse_depth(base_T_cam, floor_base, floor_valid)


def flow_terms(
    camera: PinholeCamera,
    cam_T_base: FloatArray,
    base_T_cam: FloatArray,
    prev_T_curr: FloatArray,
    rays: FloatArray,
    uv: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """``f_inf`` and ``b`` of :func:`predicted_flow_terms` from precomputed rays (N, 3), camera z = 1."""
    # prevcam_T_cam = cam_T_base @ prev_T_curr @ base_T_cam
    prevcam_T_cam = cam_T_base @ prev_T_curr @ base_T_cam
    R = prevcam_T_cam[:3, :3]
    t = prevcam_T_cam[:3, 3]

    def proj(X: FloatArray) -> FloatArray:
        z = np.where(np.abs(X[:, 2]) > 1e-9, X[:, 2], 1e-9)
        return np.column_stack([camera.fx * X[:, 0] / z + camera.cx, camera.fy * X[:, 1] / z + camera.cy])

    # point at infinity: only the rotation acts, X' ~ R ray
    rotated = rays @ R.T
    f_inf = proj(rotated) - uv
    # rho = 1: X = ray (Z = 1 m), X' = R X + t
    b = proj(rotated + t) - uv - f_inf
    return f_inf, b


def floor_inverse_depth(base_T_cam: FloatArray, floor_base: FloatArray, floor_valid: BoolArray) -> FloatArray:
    """Inverse depth (1/m, camera z) of floor points (N, 3) in base; 0 where ``floor_valid`` is False."""
    floor_cam = (floor_base - base_T_cam[:3, 3]) @ base_T_cam[:3, :3]  # cam_T_base applied to base points
    with np.errstate(invalid="ignore", divide="ignore"):
        rho_floor = np.where(floor_valid, 1.0 / np.where(floor_valid, floor_cam[:, 2], 1.0), 0.0)
    return np.asarray(np.nan_to_num(rho_floor, nan=0.0), np.float64)


def grid_flow(
    curr: NDArray[np.uint8],
    prev: NDArray[np.uint8],
    config: FlowDiscontinuityConfig,
    geom: FlowGeometry,
    dis: DisFlow | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Flow (current -> previous, px) and confidence per grid cell.

    Parameters
    ----------
    curr, prev : ndarray, shape (h, w), uint8
        Work images.
    config : FlowDiscontinuityConfig
    geom : FlowGeometry
        Per-pixel geometry of the work image.
    dis : DisFlow, optional
        The DIS flow engine (built on first use when ``flow_method="dis"``).

    Returns
    -------
    flow : ndarray, shape (gh, gw, 2)
    conf : ndarray, shape (gh, gw)
        In [0, 1]; 0 = no usable measurement.
    """
    c = config
    gh, gw = geom.grid_shape
    step = c.grid_step
    # texture: 255 sqrt(min eigenvalue of the 5 x 5 structure tensor), only when it gates anything
    texture = 255.0 * np.sqrt(np.maximum(cv2.cornerMinEigenVal(curr, 5, ksize=3), 0.0)) if c.min_texture > 0 else None
    if c.flow_method == "dis":
        engine = dis if dis is not None else DisFlow()
        dense = engine.calc(curr, prev)
        crop = dense[: gh * step, : gw * step]
        flow = cv2.resize(crop, (gw, gh), interpolation=cv2.INTER_AREA).astype(np.float64)
        if texture is None:
            return flow, np.ones((gh, gw))
        tex = cv2.resize(texture[: gh * step, : gw * step], (gw, gh), interpolation=cv2.INTER_AREA)
        return flow, (tex >= c.min_texture).astype(np.float64)
    if c.features == "grid":
        pts = geom.grid_uv.astype(np.float32)
    else:
        corners = cv2.goodFeaturesToTrack(curr, c.max_corners, 0.01, max(2, step // 2), blockSize=5)
        if corners is None:
            return np.zeros((gh, gw, 2)), np.zeros((gh, gw))
        pts = corners.reshape(-1, 2).astype(np.float32)
    # points below the texture threshold are rejected whatever LK returns: track only the others
    # (LK treats every point independently, so the tracked ones come out the same)
    textured = np.ones(len(pts), bool)
    if texture is not None:
        ui = np.clip(np.round(pts[:, 0]).astype(int), 0, curr.shape[1] - 1)
        vi = np.clip(np.round(pts[:, 1]).astype(int), 0, curr.shape[0] - 1)
        textured = texture[vi, ui] >= c.min_texture
    nxt = pts.copy()  # untracked points: zero flow, confidence 0
    ok = np.zeros(len(pts), bool)
    ti = np.flatnonzero(textured)
    nxt[ti], ok[ti] = track_lk(
        curr,
        prev,
        pts[ti],
        win_size=c.lk_window,
        max_level=c.lk_levels,
        iterations=10,
        min_eig=c.lk_min_eig,
        fb_max_error=c.fb_max_error if c.forward_backward else None,
    )
    d = (nxt - pts).astype(np.float64)
    if c.features == "grid":
        return d.reshape(gh, gw, 2), ok.reshape(gh, gw).astype(np.float64)
    gi = np.clip((pts[:, 1] // step).astype(int), 0, gh - 1)
    gj = np.clip((pts[:, 0] // step).astype(int), 0, gw - 1)
    flat = (gi * gw + gj)[ok]
    n = gh * gw
    cnt = np.bincount(flat, minlength=n).astype(np.float64)
    fx = np.bincount(flat, weights=d[ok, 0], minlength=n)
    fy = np.bincount(flat, weights=d[ok, 1], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        flow = np.stack([fx / np.maximum(cnt, 1), fy / np.maximum(cnt, 1)], axis=1).reshape(gh, gw, 2)
    return flow, (cnt > 0).astype(np.float64).reshape(gh, gw)


def spread_nearest(values: FloatArray, conf: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Paper's spreading: every cell without support takes the value of its nearest supported cell.

    Parameters
    ----------
    values, conf : ndarray, shape (gh, gw)
        Per-cell value and confidence (0 = no support).

    Returns
    -------
    filled : ndarray, shape (gh, gw)
    density : ndarray, shape (gh, gw)
        1 everywhere when any cell has support (nearest neighbour claims full confidence).
    """
    have = conf > 0
    if not np.any(have):
        return np.zeros_like(values), np.zeros_like(values)
    idx = ndimage.distance_transform_edt(~have, return_distances=False, return_indices=True)
    filled = values[idx[0], idx[1]]
    return np.asarray(filled, dtype=np.float64), np.ones_like(values)


def spread_normalized(values: FloatArray, conf: FloatArray, sigma: float) -> tuple[FloatArray, FloatArray]:
    """Normalized convolution: confidence-weighted Gaussian interpolation.

    ``x_hat = (G * (c x)) / (G * c)``, density ``= (G * c) / (G * 1)`` (border-corrected).

    Parameters
    ----------
    values, conf : ndarray, shape (gh, gw)
    sigma : float
        Gaussian sigma in cells.

    Returns
    -------
    filled, density : ndarray, shape (gh, gw)
    """
    (filled,), density = spread_normalized_fields([values], conf, sigma)
    return filled, density


def spread_normalized_fields(
    fields: list[FloatArray], conf: FloatArray, sigma: float
) -> tuple[list[FloatArray], FloatArray]:
    """:func:`spread_normalized` of several fields with one confidence: ``G * c`` and ``G * 1`` made once.

    Parameters
    ----------
    fields : list of ndarray, shape (gh, gw)
    conf : ndarray, shape (gh, gw)
    sigma : float
        Gaussian sigma in cells.

    Returns
    -------
    filled : list of ndarray, shape (gh, gw)
        Each field's ``x_hat`` (the values :func:`spread_normalized` returns for it).
    density : ndarray, shape (gh, gw)
    """
    c = conf.astype(np.float32)
    den = cv2.GaussianBlur(c, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    one = cv2.GaussianBlur(np.ones_like(c), (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
    out: list[FloatArray] = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for values in fields:
            v = values.astype(np.float32)
            num = cv2.GaussianBlur(v * c, (0, 0), sigma, borderType=cv2.BORDER_CONSTANT)
            # x_hat = (G*(c x)) / (G*c) where unmeasured; measured cells keep their value
            filled = np.where(den > 1e-6, num / np.maximum(den, 1e-6), 0.0)
            filled = np.where(c > 0.5, v, filled)
            out.append(filled.astype(np.float64))
        density = np.clip(den / np.maximum(one, 1e-6), 0.0, 1.0)
    return out, density.astype(np.float64)
