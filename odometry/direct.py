"""Direct photometric alignment of the floor band: planar motion and pitch from every floor pixel.

Where 150-200 corners fail (low-texture carpet, 3 px sensor noise that scatters Lucas-Kanade tracks by
2-3 px), the floor band still carries thousands of pixels of weak texture. The floor is a known plane
at the mounting's height, so the image motion of the floor between a reference frame and the current
frame is a homography fixed by the planar motion ``ref_T_curr = se2(x, y, yaw)`` and the two cameras'
pitches (:func:`~monohazard.odometry.floor_motion.pitched_base_T_cam`):

``uv_curr ~ H_c(p) ref_T_curr^-1 H_r^-1 uv_ref``

(``H_r``, ``H_c``: floor homographies of the reference and the current camera, the current one pitched by
``p``, the reference's pitch fixed). :func:`align_floor` fits ``theta = (x, y, yaw, p, alpha, beta)`` to
the intensities, ``r_i = (1 + alpha) I_c(w(uv_i; theta)) + beta - I_r(uv_i)`` (``alpha``, ``beta``: gain
and offset, exposure changes), by Gauss-Newton with Huber weights on an image pyramid, coarse to fine,
starting from a prediction. Downsampling averages sensor noise away (a 2x2 box per level halves its
sigma), which is why the coarse levels hold where corners fail.

Its covariance is the Gauss-Newton one, ``s^2 (J^T W J)^-1`` with the robust residual scale ``s``,
inflated by the number of samples per independent pixel (neighbouring samples share the blur of the
pyramid); the fit says whether it can be trusted (:class:`DirectFit`: converged, enough samples, enough
of them agreeing, the motion observable) and the caller decides what to do with it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.geometry.camera import PinholeCamera, floor_homography
from monohazard.geometry.transforms import se2
from monohazard.odometry.floor_motion import pitched_base_T_cam

FloatArray = NDArray[np.float64]


class DirectParams(BaseModel):
    """Direct floor alignment (:func:`align_floor`) and when the VO uses it."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(
        default=False,
        description="measure a frame by direct alignment of the floor band when the floor features give no fit. "
        "Off by default (train, the 14-scene session-4 VO set, session 5): with it (and bootstrap, anchor) drop "
        "F1 0.510 -> 0.565 (R 0.347 -> 0.405, P 0.959 -> 0.935) but false alarms 0.13 -> 0.51 % (carpet 1048: "
        "0.00 -> 2.54 %, the chained direct pitch), and on the real RealSense lab floor (no drop-offs) 0 -> 317 "
        "lethal drop-off cells: its checks do not catch the wrong fits there (neither do forward_backward and "
        "min_sigma_pitch on train: BENCHMARKS.md 'Visual odometry round 2, session 5'); "
        "configs/bench/fused_vo_direct.yaml turns it on",
    )
    frames: bool = Field(
        default=True,
        description="measure a frame whose floor features give no fit against the previous frame (else the direct "
        "alignment is used only against the anchor: train, 14 scenes, session 5: drop R 0.347 as without it, P "
        "0.959 -> 0.871, false alarms 0.13 -> 0.69 %, hazard-free 1006 0.67 -> 5.11 %)",
    )
    anchor: bool = Field(
        default=True,
        description="when the anchor's corners give no fit on a vouched frame, align the anchor's floor band "
        "directly (odometry.anchor): the frame stays anchored instead of taking a new anchor (train, 14 scenes: "
        "false alarms 1.72 -> 0.51 %, carpet 1046 8.16 -> 0.06 %; drop R 0.443 -> 0.405)",
    )
    bootstrap: bool = Field(
        default=True,
        description="also measure frames while the motion prior's gate is not warm (no speed known yet: the fit "
        "starts at the prediction and is not gated). On (train, 11 scenes of the session-4 VO set, session 5, "
        "anchor off): drop R 0.342 with the warm gate only, 0.428 with it (strong-noise drop rooms 1015 0.00 -> "
        "0.37, 1024 0.00 -> 0.05), precision 0.949 -> 0.968",
    )
    levels: tuple[int, ...] = Field(
        default=(3, 2, 1),
        min_length=1,
        description="pyramid levels aligned in turn, coarse to fine (0 = full resolution); the last one's fit "
        "is the measurement",
    )
    iterations: int = Field(default=8, ge=1, le=50, description="Gauss-Newton iterations per level (at most)")
    max_samples: int = Field(default=3000, ge=50, description="floor-band pixels used per level (at most)")
    min_samples: int = Field(default=300, ge=10, description="fewer valid samples than this: no fit")
    estimate_pitch: bool = Field(
        default=True, description="fit the current camera's pitch (else it stays at the starting value)"
    )
    estimate_lift: bool = Field(
        default=False,
        description="also fit the current camera's height change on the base (the seat's bob), with the prior "
        "lift_sigma on its value; the VO sets it from its own estimate_lift. Without it a bob is absorbed by the "
        "pitch, in both directions alike (a forward-backward check cannot see it). With the direct alignment on, "
        "train (14 scenes, session 6): drop F1 0.567 -> 0.526, false alarms 0.51 -> 1.26 % (carpet 1048 2.6 -> "
        "8.5 %): the bob is not what makes the direct fits wrong there",
    )
    lift_sigma: float = Field(
        default=0.01, gt=0, description="prior sigma of the current camera's lift (m; with estimate_lift)"
    )
    by_gradient: bool = Field(
        default=False, description="sample the largest gradients of the band instead of a regular thinning"
    )
    huber_k: float = Field(default=1.345, gt=0, description="Huber threshold in robust residual sigmas")
    min_inlier_ratio: float = Field(
        default=0.7,
        gt=0,
        lt=1,
        description="fraction of the samples within 2.5 robust sigmas of the fit it needs (a lower level, a wall "
        "or furniture in the band misfit)",
    )
    max_sigma_xy: float = Field(
        default=0.004, gt=0, description="a fit whose x or y sigma exceeds this (m) is not a measurement"
    )
    max_sigma_pitch: float = Field(
        default=0.002, gt=0, description="a fit whose pitch sigma exceeds this (rad) is not a measurement"
    )
    step_tol: float = Field(default=2e-4, gt=0, description="converged when a step moves x, y by less (m; rad)")
    forward_backward: bool = Field(
        default=False,
        description="check every fit by the backward alignment (current -> reference, started at the inverse of the "
        "same start, the reference's pitch free): a fit whose round trip misses identity by more than "
        "fb_max_xy / fb_max_pitch is not a measurement, the round trip's miss is added to its variance "
        "(:func:`forward_backward`) and the pitch sigma is calibrated from the misses (fb_pitch_gain). Off: on "
        "train (14 scenes of the session-4 VO set, session 5, with fused_vo_direct) the check alone gave drop R "
        "0.405 -> 0.373, P 0.935 -> 0.913, false alarms 0.51 -> 0.50 %; with the calibration R 0.355, P 0.738, false "
        "alarms 2.63 % (carpet 1048 2.5 -> 18.3 %); it holds the real RealSense floor at 0 lethal cells only with the "
        "calibration, by refusing every direct fit there. The misses are 8-10x smaller than the errors: most wrong "
        "fits are wrong the same way in both directions",
    )
    fb_max_xy: float = Field(
        default=0.003, gt=0, description="round-trip translation miss allowed (m) (:func:`forward_backward`)"
    )
    fb_max_pitch: float = Field(
        default=0.001,
        gt=0,
        description="disagreement allowed between the reference's fixed pitch and the backward fit's estimate of "
        "it (rad) (:func:`forward_backward`)",
    )
    fb_pitch_gain: float = Field(
        default=10.0,
        ge=0,
        description="the calibrated pitch sigma of a direct fit is this times the running RMS of the backward "
        "check's pitch misses (fb_memory fits); a fit whose calibrated sigma exceeds max_sigma_pitch is not a "
        "measurement (0: the fit's own sigma only). Train, session 5 (direct fits of 1048, 1006, 1015, 1024 against "
        "ground truth): the per-frame pitch-step error RMS is 8-10x the RMS pitch miss of the backward check "
        "(1048 2.0 mrad / 0.25, 1015 4.1 / 0.5, 1024 0.56 / 0.08), while the fit's own sigma is 0.2-0.6 mrad "
        "everywhere",
    )
    fb_memory: float = Field(
        default=5.0,
        ge=1,
        description="fits over which the running mean square of the backward pitch misses averages "
        "(ms <- ms + (m^2 - ms) / fb_memory)",
    )
    min_sigma_pitch: float = Field(
        default=0.0,
        ge=0,
        description="a direct measurement's pitch sigma is at least this (rad; 0: the fit's own). The fit's own "
        "pitch sigma is 5-10x smaller than its pitch-step error (train, session 5: 1048 2.0 mrad RMS, 1015 4.1, "
        "1006 1.6 against 0.2-0.6 mrad reported); at or above the sweep's keyframe max_relative_pitch_std "
        "(0.01) the sweep pairs no frames across a direct measurement",
    )
    covariance_inflation: float = Field(
        default=16.0,
        ge=1,
        description="covariance multiplier: the Gauss-Newton covariance treats samples as independent, they are not "
        "(the pyramid's blur, the camera's bob, which the floor model leaves out); 16 makes the sigma match the "
        "per-frame forward error against ground truth (train 1007, 1015, 1019: 1-8 mm RMS for 0.2-1.5 mm raw)",
    )


@dataclass(frozen=True)
class DirectFit:
    """Outcome of :func:`align_floor`.

    Attributes
    ----------
    ref_T_curr : ndarray, shape (3, 3)
        SE(2): current base in the reference base (m, rad).
    pitch : float
        Current camera's pitch relative to the mounting, rad.
    covariance : ndarray, shape (4, 4)
        Of (x, y, yaw, pitch): right perturbation of ``ref_T_curr`` in the current base, m^2 / rad^2.
    samples : int
        Valid samples at the finest level.
    inlier_ratio : float
        Fraction of them within 2.5 robust sigmas.
    residual : float
        Robust residual scale at the solution (intensity, 0-255).
    start_residual : float
        The same at the starting warp.
    converged : bool
    reason : str
        Why the fit is not a measurement ("" when it is one).
    lift : float
        Current camera's height above the mounting height, m (its start unless ``estimate_lift``).
    """

    ref_T_curr: FloatArray
    pitch: float
    covariance: FloatArray
    samples: int
    inlier_ratio: float
    residual: float
    start_residual: float
    converged: bool
    reason: str
    lift: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.reason


def image_pyramid(gray: NDArray[np.uint8], levels: int, highpass: float = 0.0) -> list[NDArray[np.float32]]:
    """Gaussian pyramid (cv2.pyrDown) of ``gray`` as float32, levels 0..``levels``; level L is 2^-L the size.

    With ``highpass`` > 0 every level has its Gaussian blur of sigma ``highpass`` (px of that level)
    subtracted, ``I - G_s * I``: vignetting and uneven lighting are fixed in the image while the floor moves,
    and would pull a direct alignment toward standing still."""
    out = [np.asarray(gray, np.float32)]
    for _ in range(levels):
        out.append(np.asarray(cv2.pyrDown(out[-1]), np.float32))
    if highpass > 0:
        out = [np.asarray(im - cv2.GaussianBlur(im, (0, 0), highpass), np.float32) for im in out]
    return out


def _to_level(uv: FloatArray, level: int) -> FloatArray:
    """Full-resolution pixel coordinates (N, 2) -> level ``level``: u_L = u / 2^L (cv2.pyrDown centres its kernel
    on the even source pixels: level pixel i is source pixel 2 i)."""
    return uv / 2.0**level


def _from_level(uv: FloatArray, level: int) -> FloatArray:
    """Inverse of :func:`_to_level`."""
    return uv * 2.0**level


def floor_warp(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    pitch_ref: float,
    pitch_curr: float,
    ref_T_curr: FloatArray,
    lift_ref: float = 0.0,
    lift_curr: float = 0.0,
) -> FloatArray:
    """Homography (3, 3) reference -> current undistorted pixels of the floor.

    A floor point at ``a`` in the current base is at ``b = ref_T_curr a`` in the reference base, so
    ``uv_curr ~ H_c ref_T_curr^-1 H_r^-1 uv_ref`` (``H`` = :func:`~monohazard.geometry.camera.floor_homography`
    of the pitched and lifted camera, :func:`~monohazard.odometry.floor_motion.pitched_base_T_cam`).
    """
    Hr = floor_homography(camera, pitched_base_T_cam(base_T_cam, pitch_ref, lift_ref), check=False)
    cam_T_base = np.asarray(np.linalg.inv(base_T_cam), np.float64)
    return _warp(camera.K, cam_T_base, np.asarray(np.linalg.inv(Hr), np.float64), pitch_curr, ref_T_curr, lift_curr)


def _warp(
    K: FloatArray, cam_T_base: FloatArray, Hr_inv: FloatArray, pitch: float, ref_T_curr: FloatArray, lift: float = 0.0
) -> FloatArray:
    """:func:`floor_warp` with the reference's inverse floor homography precomputed (the inner loop).

    The current camera pitched by ``p`` and lifted by ``l``: ``cam_T_base(p, l) = cam_T_base [R_y(-p) | -R_y(-p)
    (0, 0, l)]`` (the inverse of ``[R_y(p) | (0, 0, l)]``), and its floor homography ``H_c = K [r1 r2 t]`` of that
    transform.
    """
    c, s = np.cos(pitch), np.sin(pitch)
    Ry_inv = np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
    R = cam_T_base[:3, :3] @ Ry_inv
    # t = cam_R_base (R_y(-p) (0, 0, -l)) + cam_t_base
    t = cam_T_base[:3, 3] - lift * R[:, 2] if lift != 0.0 else cam_T_base[:3, 3]
    Hc = K @ np.column_stack([R[:, 0], R[:, 1], t])
    cy, sy = ref_T_curr[0, 0], ref_T_curr[1, 0]
    x, y = ref_T_curr[0, 2], ref_T_curr[1, 2]
    # ref_T_curr^-1 = [R^T, -R^T t]
    inv = np.array([[cy, sy, -(cy * x + sy * y)], [-sy, cy, sy * x - cy * y], [0.0, 0.0, 1.0]])
    H = Hc @ inv @ Hr_inv
    return np.asarray(H / H[2, 2], dtype=np.float64)


def _project(H: FloatArray, uv: FloatArray) -> FloatArray:
    """``H`` (3, 3) applied to pixels (N, 2)."""
    q = uv @ H[:, :2].T + H[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray(q[:, :2] / q[:, 2:3], dtype=np.float64)


def _warped(
    t: FloatArray, K: FloatArray, cam_T_base: FloatArray, Hr_inv: FloatArray, uv_full: FloatArray, level: int
) -> FloatArray:
    """Reference pixels ``uv_full`` (N, 2, full resolution) warped into the current image at ``level`` under
    ``t`` = (x, y, yaw, pitch, alpha, beta, lift) (:func:`_warp`)."""
    H = _warp(K, cam_T_base, Hr_inv, float(t[3]), se2(float(t[0]), float(t[1]), float(t[2])), float(t[6]))
    return _to_level(_project(H, uv_full), level)


def _sample(img: NDArray[np.float32], uv: FloatArray) -> NDArray[np.float32]:
    """Bilinear samples (N,) of ``img`` at pixels ``uv`` (N, 2) (inside the image: the caller checks)."""
    m = uv.astype(np.float32).reshape(-1, 1, 2)
    return np.asarray(cv2.remap(img, m, None, cv2.INTER_LINEAR).reshape(-1), np.float32)


def _template(
    ref: NDArray[np.float32], mask: NDArray[np.uint8], level: int, max_samples: int, by_gradient: bool
) -> tuple[FloatArray, NDArray[np.float32]]:
    """Sample pixels (N, 2) at ``level`` inside the band mask (full resolution) and their intensities (N,).

    Pixels on a regular grid thinned to at most ``max_samples``, preferring the largest gradients (textureless
    pixels add no information, only residual)."""
    h, w = ref.shape
    m = cv2.resize(mask, (w, h), interpolation=cv2.INTER_NEAREST) > 0
    m[:1, :] = m[-1:, :] = False
    m[:, :1] = m[:, -1:] = False
    gx = cv2.Sobel(ref, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(ref, cv2.CV_32F, 0, 1, ksize=3)
    g = np.hypot(gx, gy)
    vs, us = np.nonzero(m)
    if len(us) > max_samples:
        if by_gradient:
            # keep the max_samples largest gradients (argpartition: O(N))
            keep = np.argpartition(-g[vs, us], max_samples)[:max_samples]
        else:
            # a regular thinning: every k-th band pixel (row-major), k = ceil(N / max_samples)
            keep = np.arange(0, len(us), -(-len(us) // max_samples))
        vs, us = vs[keep], us[keep]
    uv = np.column_stack([us, vs]).astype(np.float64)
    return uv, ref[vs, us]


def align_floor(
    ref_pyr: list[NDArray[np.float32]],
    curr_pyr: list[NDArray[np.float32]],
    mask: NDArray[np.uint8],
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    pitch_ref: float,
    init_ref_T_curr: FloatArray,
    init_pitch: float,
    params: DirectParams,
    lift_ref: float = 0.0,
    init_lift: float = 0.0,
) -> DirectFit:
    """Fit the planar motion and current pitch that align the floor band of two frames (see the module).

    Parameters
    ----------
    ref_pyr, curr_pyr : list of ndarray, each (H / 2^L, W / 2^L) float32
        :func:`image_pyramid` of the reference and the current undistorted image, with at least
        ``max(params.levels) + 1`` levels.
    mask : ndarray, shape (H, W), uint8
        The floor band (full resolution, reference image).
    camera : PinholeCamera
        Without distortion (``camera.pinhole()`` of the undistorted images).
    base_T_cam : ndarray, shape (4, 4)
        The mounting (camera in base, unpitched).
    pitch_ref : float
        The reference camera's pitch relative to the mounting, rad (fixed).
    init_ref_T_curr : ndarray, shape (3, 3)
        Starting planar motion (a prediction), SE(2).
    init_pitch : float
        Starting current pitch, rad.
    params : DirectParams
    lift_ref : float
        The reference camera's height above the mounting height, m (fixed).
    init_lift : float
        Starting current lift, m (fitted with ``params.estimate_lift``, with the prior ``lift / lift_sigma``).

    Returns
    -------
    DirectFit
    """
    if camera.has_distortion:
        raise ValueError(
            f"align_floor: the camera has distortion {camera.dist}: pass undistorted pyramids and camera.pinhole()"
        )
    K = camera.K
    cam_T_base = np.asarray(np.linalg.inv(base_T_cam), np.float64)
    Hr_inv = np.asarray(
        np.linalg.inv(floor_homography(camera, pitched_base_T_cam(base_T_cam, pitch_ref, lift_ref), check=False)),
        np.float64,
    )
    lifted = params.estimate_lift
    npar = 7 if lifted else 6
    theta = np.zeros(7)  # x, y, yaw, p, alpha, beta, lift (the lift is a parameter only with estimate_lift)
    c, s = init_ref_T_curr[0, 0], init_ref_T_curr[1, 0]
    theta[:4] = (init_ref_T_curr[0, 2], init_ref_T_curr[1, 2], np.arctan2(s, c), init_pitch)
    theta[6] = init_lift
    geo = [0, 1, 2, 3, 6] if lifted else [0, 1, 2, 3]
    eps = 1e-4
    info = np.zeros((npar, npar))
    scale = residual0 = float("nan")
    n_valid = 0
    inlier_ratio = 0.0
    converged = False
    for li, level in enumerate(params.levels):
        ref, cur = ref_pyr[level], curr_pyr[level]
        h, w = cur.shape
        uv_l, tmpl = _template(ref, mask, level, params.max_samples, params.by_gradient)
        uv_full = _from_level(uv_l, level)
        gx = np.asarray(cv2.Sobel(cur, cv2.CV_32F, 1, 0, ksize=3) / 8.0, np.float32)
        gy = np.asarray(cv2.Sobel(cur, cv2.CV_32F, 0, 1, ksize=3) / 8.0, np.float32)
        converged = False
        for it in range(params.iterations):
            q0 = _warped(theta, K, cam_T_base, Hr_inv, uv_full, level)
            ok = np.isfinite(q0).all(axis=1) & (q0[:, 0] >= 0) & (q0[:, 0] <= w - 1) & (q0[:, 1] >= 0)
            ok &= q0[:, 1] <= h - 1
            n_valid = int(ok.sum())
            if n_valid < params.min_samples:
                return _failed(
                    theta, n_valid, residual0, f"{n_valid} floor-band pixels stay in view, need {params.min_samples}"
                )
            q = q0[ok]
            Ic = _sample(cur, q).astype(np.float64)
            r = (1.0 + theta[4]) * Ic + theta[5] - tmpl[ok]
            # robust scale s = 1.4826 median |r - median r| ; Huber weights w = min(1, k s / |r|)
            scale = max(1e-3, 1.4826 * float(np.median(np.abs(r - np.median(r)))))
            if li == 0 and it == 0:
                residual0 = scale
            a = np.abs(r)
            wts = np.minimum(1.0, params.huber_k * scale / np.maximum(a, 1e-12))
            inlier_ratio = float(np.mean(a < 2.5 * scale))
            # J_i = (1 + alpha) grad I_c(w_i) . d w_i / d theta_geo | I_c(w_i) | 1 (forward differences in theta)
            G = np.column_stack([_sample(gx, q), _sample(gy, q)]).astype(np.float64)
            J = np.empty((len(q), npar))
            for col, k in enumerate(geo):
                t = theta.copy()
                t[k] += eps
                dq = (_warped(t, K, cam_T_base, Hr_inv, uv_full, level)[ok] - q) / eps
                J[:, col if k < 4 else 6] = (1.0 + theta[4]) * np.sum(G * dq, axis=1)
            J[:, 4] = Ic
            J[:, 5] = 1.0
            if not params.estimate_pitch:
                J[:, 3] = 0.0
            info = (J * wts[:, None]).T @ J
            if not params.estimate_pitch:
                info[3, 3] = 1e12  # the pitch held at its start (a stiff prior)
            g = (J * wts[:, None]).T @ r
            if lifted:
                # the lift's prior l ~ N(0, lift_sigma^2) in the residual's units: (s / lift_sigma) l
                wl = scale / params.lift_sigma
                info[6, 6] += wl * wl
                g[6] += wl * wl * theta[6]
            try:
                # (J^T W J) delta = -J^T W r (Levenberg damping 1e-6 on the diagonal)
                delta = -np.linalg.solve(info + 1e-6 * np.diag(np.diag(info) + 1e-9), g)
            except np.linalg.LinAlgError:
                return _failed(theta, n_valid, residual0, "the direct alignment is singular (no floor texture)")
            theta[:npar] += delta
            if np.all(np.abs(delta[:4]) < params.step_tol) and (not lifted or abs(delta[6]) < params.step_tol):
                converged = True
                break
    ref_T_curr = se2(float(theta[0]), float(theta[1]), float(theta[2]))
    try:
        # Cov = c s^2 (J^T W J)^-1 (marginal of the geometric block)
        cov6 = params.covariance_inflation * scale**2 * np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return _failed(theta, n_valid, residual0, "the direct alignment is singular (no floor texture)")
    cov = np.asarray(cov6[:4, :4], dtype=np.float64)
    reason = ""
    sig = np.sqrt(np.maximum(np.diag(cov), 0.0))
    if not converged:
        reason = "the direct floor alignment did not converge"
    elif inlier_ratio < params.min_inlier_ratio:
        reason = (
            f"{100 * inlier_ratio:.0f}% of the floor pixels fit the direct alignment, need "
            f"{100 * params.min_inlier_ratio:.0f}% (another plane or an obstacle in the floor band)"
        )
    elif max(sig[0], sig[1]) > params.max_sigma_xy or sig[3] > params.max_sigma_pitch:
        reason = (
            f"the direct floor alignment is too uncertain (sigma x {1e3 * sig[0]:.1f} mm, y {1e3 * sig[1]:.1f} mm, "
            f"pitch {1e3 * sig[3]:.2f} mrad): too little floor texture"
        )
    return DirectFit(
        ref_T_curr, float(theta[3]), cov, n_valid, inlier_ratio, scale, residual0, converged, reason, float(theta[6])
    )


def forward_backward(
    fwd: DirectFit,
    ref_pyr: list[NDArray[np.float32]],
    curr_pyr: list[NDArray[np.float32]],
    mask: NDArray[np.uint8],
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    pitch_ref: float,
    init_ref_T_curr: FloatArray,
    params: DirectParams,
) -> tuple[DirectFit, float | None]:
    """``fwd`` (a measurement of :func:`align_floor` from the reference into the current frame) checked by the
    backward alignment, current -> reference.

    The backward fit holds the current camera at ``fwd.pitch`` and estimates the reference's pitch, started at the
    inverse of the forward fit's own start ``init_ref_T_curr`` (3, 3) and at ``pitch_ref`` (rad), on its own
    template (the current frame's floor band, ``mask``), so that it does not inherit the forward fit's basin. For
    a right fit both agree: the round trip ``E = ref_T_curr_fwd curr_T_ref_bwd`` is identity and the backward
    pitch of the reference is ``pitch_ref``. A fit whose round trip misses by more than ``params.fb_max_xy`` (m,
    ``|t(E)|``) or ``params.fb_max_pitch`` (rad, ``|p_bwd - p_ref|``), or whose backward fit is no measurement,
    is returned with a reason; otherwise with the misses added to its variance,
    ``var_x += |t(E)|^2 / 2``, ``var_y += |t(E)|^2 / 2``, ``var_yaw += yaw(E)^2``, ``var_p += (p_bwd - p_ref)^2``
    (the disagreement of two estimates of one quantity bounds their error from below).

    Returns
    -------
    DirectFit
        ``fwd``'s motion and pitch with the checked covariance and reason.
    float or None
        The pitch miss ``p_bwd - p_ref`` (rad), None when either fit is no measurement.
    """
    if not fwd.ok:
        return fwd, None
    bwd = align_floor(
        curr_pyr,
        ref_pyr,
        mask,
        camera,
        base_T_cam,
        fwd.pitch,
        np.asarray(np.linalg.inv(init_ref_T_curr), np.float64),
        pitch_ref,
        params,
    )
    if not bwd.ok:
        return replace(fwd, reason=f"the backward direct floor alignment is no measurement ({bwd.reason})"), None
    # E = ref_T_curr (fwd) curr_T_ref (bwd): identity when both agree
    E = fwd.ref_T_curr @ bwd.ref_T_curr
    miss_xy = float(np.hypot(E[0, 2], E[1, 2]))
    miss_yaw = float(np.arctan2(E[1, 0], E[0, 0]))
    miss_pitch = float(bwd.pitch - pitch_ref)
    if miss_xy > params.fb_max_xy or abs(miss_pitch) > params.fb_max_pitch:
        return replace(
            fwd,
            reason=f"the direct floor alignment fails its backward check (round trip off by {1e3 * miss_xy:.1f} mm, "
            f"the reference's pitch by {1e3 * miss_pitch:+.2f} mrad; limits {1e3 * params.fb_max_xy:.1f} mm, "
            f"{1e3 * params.fb_max_pitch:.2f} mrad)",
        ), miss_pitch
    cov = fwd.covariance.copy()
    cov[np.diag_indices(4)] += np.array([0.5 * miss_xy**2, 0.5 * miss_xy**2, miss_yaw**2, miss_pitch**2])
    return replace(fwd, covariance=cov), miss_pitch


class PitchCalibration:
    """The calibrated pitch sigma of direct fits from the backward check's pitch misses (:func:`forward_backward`).

    ``ms <- ms + (m^2 - ms) / fb_memory`` over the misses ``m`` (rad) of the fits seen, and
    ``sigma = fb_pitch_gain sqrt(ms)`` (rad): on train the direct fits' pitch-step error RMS is 8-10x their
    backward pitch-miss RMS per scene, while a single miss says little about its own fit's error.
    """

    def __init__(self, params: DirectParams) -> None:
        self.params = params
        self.mean_square: float | None = None

    def add(self, miss_pitch: float) -> None:
        """Take one fit's pitch miss (rad)."""
        m2 = miss_pitch**2
        ms = self.mean_square
        self.mean_square = m2 if ms is None else ms + (m2 - ms) / self.params.fb_memory

    def sigma(self) -> float:
        """Calibrated pitch sigma (rad), 0 before any miss."""
        return self.params.fb_pitch_gain * float(np.sqrt(self.mean_square or 0.0))

    def check(self, fit: DirectFit, miss_pitch: float | None) -> DirectFit:
        """``fit`` after :func:`forward_backward` (``miss_pitch`` its pitch miss, rad, or None): the miss taken, and
        the fit's pitch variance raised to the calibrated sigma's square, or a reason when that sigma exceeds
        ``max_sigma_pitch``."""
        if miss_pitch is not None:
            self.add(miss_pitch)
        if not fit.ok or self.params.fb_pitch_gain <= 0:
            return fit
        sig = self.sigma()
        if sig > self.params.max_sigma_pitch:
            return replace(
                fit,
                reason=f"the direct floor alignment's calibrated pitch sigma {1e3 * sig:.2f} mrad ("
                f"{self.params.fb_pitch_gain:g}x the backward checks' RMS pitch miss) exceeds "
                f"{1e3 * self.params.max_sigma_pitch:.2f} mrad",
            )
        cov = fit.covariance.copy()
        cov[3, 3] = max(cov[3, 3], sig**2)
        return replace(fit, covariance=cov)


def _failed(theta: FloatArray, n: int, residual0: float, reason: str) -> DirectFit:
    return DirectFit(
        se2(float(theta[0]), float(theta[1]), float(theta[2])),
        float(theta[3]),
        np.full((4, 4), np.nan),
        n,
        0.0,
        float("nan"),
        residual0,
        False,
        reason,
    )


__all__ = [
    "DirectFit",
    "DirectParams",
    "PitchCalibration",
    "align_floor",
    "floor_warp",
    "forward_backward",
    "image_pyramid",
]
