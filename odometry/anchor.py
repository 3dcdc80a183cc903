"""Keyframe-anchored floor motion: the current frame measured directly against an earlier anchor frame.

Frame-to-frame increments chain their errors: over the 15-50 cm baselines that the multi-baseline
sweep compares, ten increments good to 0.5 mm and 0.2 mrad each add up to millimetres and
milliradians, and a relative pitch error ``dp`` between two frames fakes a height of ``dp d^2 / b``
for a floor point ``d`` m ahead at baseline ``b`` (2.5 mrad: 7.5 cm at 3 m over 30 cm, train
random_1009). The anchor measures the motion from one anchor frame to the current frame on
the floor band in one step: the anchor image is warped by the predicted floor homography into
the current view, its corners are tracked by Lucas-Kanade into the current image (small residual
motion of an undeformed patch) and the planar motion plus the current camera's pitch are fitted
to those matches (:func:`monohazard.odometry.floor_motion.fit_floor_motion`). The relative pose
of two frames anchored on the same anchor is then the difference of two direct measurements,
whatever lies between them (refused frames included).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.flow import track_lk
from monohazard.geometry.camera import PinholeCamera, floor_homography
from monohazard.odometry.features import detect_in_buckets
from monohazard.odometry.floor_motion import FloorFit, FloorParams, fit_floor_motion, pitched_base_T_cam

FloatArray = NDArray[np.float64]


class AnchorParams(BaseModel):
    """When the VO measures against an anchor frame and when it takes a new one."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(default=True, description="measure each frame against the anchor frame")
    max_travel: float = Field(
        default=0.5, gt=0, description="a new anchor is taken once the camera is this far from the anchor (m)"
    )
    corners: int = Field(default=200, ge=8, le=2000, description="corners detected in the anchor's floor band")
    min_tracked: int = Field(
        default=40, ge=8, description="fewer anchor corners fitted as floor than this: a new anchor is taken"
    )
    thresholds: tuple[float, ...] = Field(
        default=(0.5, 1.0, 2.0),
        min_length=1,
        description="inlier distances tried in turn (px), each with a proportionally larger pixel sigma",
    )
    min_inlier_ratio: float = Field(
        default=0.6, ge=0, lt=1, description="fraction of the tracked anchor corners that must agree"
    )
    agree_xy: float = Field(
        default=0.02,
        gt=0,
        description="an anchored pose farther than this from the frame-to-frame chain (m) is not trusted: one of "
        "the two is wrong and the frame is not vouched for",
    )
    agree_yaw: float = Field(default=0.02, gt=0, description="the same for the heading (rad)")
    rescue: bool = Field(
        default=True,
        description="an anchor fit may vouch for a frame the frame-to-frame chain refused (outside the motion "
        "prior's gate, too few agreeing matches, too little parallax per frame), within the rescue_* limits",
    )
    rescue_max_threshold: float = Field(
        default=2.0,
        gt=0,
        description="largest inlier distance of a rescue (px; 2.0 chosen on train over 1.0: recall 0.39 -> 0.46 on "
        "4 drop scenes, false alarms 0.19 -> 0.34 % on 14 scenes, still below the ground-truth-pose run's)",
    )
    rescue_min_parallax_px: float = Field(
        default=3.0,
        ge=0,
        description="floor parallax a rescue needs over the anchor's baseline (median of the inliers, px): a "
        "hand-held camera creeping 2 cm must not be given a drive",
    )
    rescue_gate: float = Field(
        default=0.05, gt=0, description="a rescued pose lies within this of the chain's prediction (m, and rad)"
    )
    pitch_memory: float = Field(
        default=2.0,
        gt=0,
        description="time constant (s) of the running mean of the anchored pitch; a new anchor's pitch leaves it "
        "out (a seat's nod is zero-mean on the mounting; a wrong absolute pitch scales the floor: 7 mrad = 3 %)",
    )


@dataclass(frozen=True)
class Anchor:
    """An anchor frame: its image, floor corners (raw pixels, (N, 2)), planar pose, camera pitch (rad) and lift (m,
    the camera's height above the mounting's)."""

    index: int
    gray: NDArray[np.uint8]
    uv: FloatArray
    odom_T_planar: FloatArray
    pitch: float
    lift: float = 0.0


@dataclass(frozen=True)
class AnchorFit:
    """The fit of the current frame against the anchor (``fit.motion.prev_T_curr`` = ``anchor_T_curr`` (3, 3)),
    the number of corners tracked, the inlier distance used (px) and the undistorted matches ((n, 2) each)."""

    fit: FloorFit
    tracked: int
    threshold: float
    anchor_uv: FloatArray | None = None
    curr_uv: FloatArray | None = None


def make_anchor(
    index: int,
    gray: NDArray[np.uint8],
    mask: NDArray[np.uint8],
    odom_T_planar: FloatArray,
    pitch: float,
    params: AnchorParams,
    quality: float,
    min_distance: float,
    lift: float = 0.0,
) -> Anchor | None:
    """Detect floor corners (Shi-Tomasi, spread over 4x3 buckets of the band) in ``gray``; None without enough."""
    found = detect_in_buckets(gray, mask, params.corners, (4, 3), quality, min_distance)
    uv = np.concatenate(found, axis=0) if found else np.zeros((0, 2))
    if len(uv) < params.min_tracked:
        return None
    return Anchor(index, gray, uv, np.asarray(odom_T_planar, np.float64).copy(), float(pitch), float(lift))


def fit_to_anchor(
    anchor: Anchor,
    gray: NDArray[np.uint8],
    mask: NDArray[np.uint8],
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    predicted_anchor_T_curr: FloatArray,
    predicted_pitch: float,
    floor: FloorParams,
    params: AnchorParams,
    window: int,
    levels: int,
    rng: np.random.Generator,
    predicted_lift: float = 0.0,
) -> AnchorFit:
    """Track the anchor's corners into ``gray`` through the predicted floor warp and fit the anchor -> current motion.

    The anchor image is warped by ``H = H_curr P^-1 H_anchor^-1`` (``H_*`` = floor homographies at the
    anchor's and the predicted current pitch and lift, ``P`` = ``predicted_anchor_T_curr`` (3, 3)) so that Lucas-Kanade
    only finds the residual motion; the fit then starts again from the raw matches (anchor pixel,
    current pixel), gated by nothing but the inlier distances and ``min_inlier_ratio``.
    """
    H_a = floor_homography(camera, pitched_base_T_cam(base_T_cam, anchor.pitch, anchor.lift), check=False)
    H_c = floor_homography(camera, pitched_base_T_cam(base_T_cam, predicted_pitch, predicted_lift), check=False)
    # uv_curr = H_c P^-1 H_a^-1 uv_anchor (a floor point at q in the current base is at P q in the anchor's)
    H = np.asarray(H_c @ np.linalg.inv(predicted_anchor_T_curr) @ np.linalg.inv(H_a), np.float64)
    H /= H[2, 2]
    h, w = gray.shape
    rows = np.flatnonzero(mask.any(axis=1))
    r0 = max(0, int(rows[0]) - window) if rows.size else 0
    # only the band (plus a window) is needed: warp the rows from r0 down; src(x) = anchor(H^-1 x)
    shift = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -r0], [0.0, 0.0, 1.0]])
    warped = np.asarray(
        cv2.warpPerspective(
            anchor.gray, shift @ H, (w, h - r0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        ),
        np.uint8,
    )
    start = cv2.perspectiveTransform(anchor.uv.reshape(-1, 1, 2), H).reshape(-1, 2)
    inside = (start[:, 0] >= 0) & (start[:, 0] <= w - 1) & (start[:, 1] >= r0) & (start[:, 1] <= h - 1)
    if inside.sum() < params.min_tracked:
        return AnchorFit(FloorFit(None, f"{int(inside.sum())} anchor corners still in view"), 0, float("nan"))
    s_pts = (start[inside] - np.array([0.0, r0])).astype(np.float32)
    q, good = track_lk(warped, gray[r0:], s_pts, win_size=window, max_level=min(levels, 1))
    q = q.astype(np.float64) + np.array([0.0, r0])
    qi = np.clip(q.astype(np.intp), 0, [w - 1, h - 1])
    good &= (q[:, 0] >= 0) & (q[:, 0] <= w - 1) & (q[:, 1] >= 0) & (q[:, 1] <= h - 1)
    good &= mask[qi[:, 1], qi[:, 0]] > 0
    a_uv = anchor.uv[inside][good]
    c_uv = q[good]
    if camera.has_distortion and len(a_uv):
        a_uv = camera.undistort_points(a_uv)
        c_uv = camera.undistort_points(c_uv)
    n = len(a_uv)
    if n < params.min_tracked:
        return AnchorFit(FloorFit(None, f"{n} anchor corners tracked"), n, float("nan"))
    fit = FloorFit(None, "no threshold tried")
    base_thr = floor.ransac_threshold
    for thr in params.thresholds:
        k = thr / base_thr
        p = floor.model_copy(
            update={
                "ransac_threshold": thr,
                "pixel_sigma": floor.pixel_sigma * k,
                "min_inlier_ratio": max(floor.min_inlier_ratio, params.min_inlier_ratio),
                "flow_relative_threshold": 0.0,
            }
        )
        fit = fit_floor_motion(
            camera,
            base_T_cam,
            a_uv,
            c_uv,
            p,
            rng,
            None,
            None,
            pitch_prev=anchor.pitch,
            pitch_curr=predicted_pitch,
            lift_prev=anchor.lift,
            lift_curr=predicted_lift,
        )
        if fit.motion is not None:
            return AnchorFit(fit, n, thr, a_uv, c_uv)
    return AnchorFit(fit, n, float("nan"))


__all__ = ["Anchor", "AnchorFit", "AnchorParams", "fit_to_anchor", "make_anchor"]
