"""Metric planar motion from floor matches, and the image band where floor matches are taken.

Matches below the horizon are mapped to floor points in the base frame through the floor
homography (:func:`monohazard.geometry.camera.ground_points`); a 2D rigid transform between the
two floor point sets (2-point RANSAC + weighted Kabsch) gives ``prev_T_curr`` in metres
(:func:`fit_floor_motion`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.errors import GeometryError
from monohazard.geometry.camera import PinholeCamera, floor_homography, ground_points, horizon_row
from monohazard.geometry.transforms import make_transform, rot_y, se2, se2_params

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class FloorParams(BaseModel):
    """Which matches count as floor matches and how the metric planar motion is fitted."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    horizon_margin: float = Field(default=20.0, ge=0, description="floor features start this many px below the horizon")
    max_range: float = Field(
        default=6.0,
        gt=0,
        description="floor points farther than this (m) are ignored, unless the floor within it covers less "
        "than min_band_fraction of the image rows (see floor_band)",
    )
    min_band_fraction: float = Field(
        default=0.2,
        ge=0,
        le=1,
        description="the floor band covers at least this fraction of the image rows: when the floor within "
        "max_range is smaller (or not in view: a high camera, a narrow vertical field of view), the range is "
        "extended to the floor at the band's first row",
    )
    ransac_threshold: float = Field(default=1.5, gt=0, description="floor RANSAC inlier distance in the image, px")
    ransac_iterations: int = Field(default=200, ge=1, description="floor RANSAC hypotheses (2-point, vectorised)")
    ransac_points: int = Field(default=100, ge=3, description="hypotheses are scored on at most this many matches")
    min_inliers: int = Field(default=8, ge=3, description="fewer floor inliers than this: no metric motion")
    min_inlier_ratio: float = Field(
        default=0.0,
        ge=0,
        lt=1,
        description="fewer floor inliers than this fraction of the floor-band matches: no "
        "metric motion (a wall or furniture fills the floor band; its bottom rows mimic a faster floor motion)",
    )
    flow_relative_threshold: float = Field(
        default=0.15,
        ge=0,
        description="the inlier distance grows to this fraction of the median image motion of the floor matches "
        "when that is larger than ransac_threshold: the tracking error of a floor patch stretched by a wide "
        "baseline grows with the motion. The visual odometry applies it only while bootstrapping (afterwards it "
        "tracks in an image warped by the predicted floor motion)",
    )
    pixel_sigma: float = Field(
        default=0.5,
        gt=0,
        description="feature position noise, px (for the covariance; scaled like the inlier distance)",
    )
    parallax_weight: bool = Field(
        default=True,
        description="weight each match's RANSAC cost by its floor parallax (d0 / d)^2: near floor "
        "points move most per metre and are the likeliest to be floor (lower or raised planes, walls and furniture "
        "bottoms appear farther up the image)",
    )
    estimate_pitch: bool = Field(
        default=False,
        description="also estimate the camera's pitch about the base's y axis in each frame (suspension nod, a "
        "tilting seat): a 4-DOF Gauss-Newton refinement (x, y, yaw, pitch) after a RANSAC whose inlier distance "
        "allows for pitch_step_max; without it a nod of 0.2 deg between frames (1.4 px at f = 400 px) reads as a "
        "forward motion that differs from row to row and most floor matches fail the inlier distance",
    )
    pitch_step_max: float = Field(
        default=0.004,
        ge=0,
        description="largest pitch change between frames the RANSAC allows for, rad (with estimate_pitch)",
    )
    pitch_step_sigma: float = Field(
        default=0.01,
        gt=0,
        description="prior sigma of the pitch change between frames, rad (regularises a band that cannot tell "
        "pitch from forward motion)",
    )
    estimate_lift: bool = Field(
        default=False,
        description="with estimate_pitch, also estimate the current camera's height change on the base (the seat's "
        "bob, up to ~15 mm): a 5-DOF refinement (x, y, yaw, pitch, lift). A bob the model lacks is absorbed by the "
        "pitch, which is then wrong by several mrad over the sweep's baselines (train, session 6)",
    )
    lift_step_sigma: float = Field(
        default=0.005,
        gt=0,
        description="prior sigma of the camera's height change between frames (or against the predicted height), m",
    )
    lift_sigma: float = Field(
        default=0.01,
        gt=0,
        description="prior sigma of the camera's height above its mounting height, m (a seat bobs by up to ~15 mm "
        "about it): keeps a lift that the floor band cannot tell from forward motion (a level camera whose floor "
        "starts far away) from drifting",
    )
    ratio_near_share: float = Field(
        default=1.0,
        gt=0,
        le=1,
        description="min_inlier_ratio is counted over this share of the floor matches nearest the robot (largest "
        "image rows; 1: all): a lower level or another plane fills the floor band from its top. wheelchair_floor() "
        "uses 0.5 (train, session 6 round 2: drop-off F1 with VO 0.513 -> 0.554)",
    )
    inlier_gated_out_free: bool = Field(
        default=False,
        description="the too-few-inliers test of a gated fit asks whether the best hypothesis WITHOUT the gate has "
        "min_inliers (as its docstring says); off (the historical behaviour): it re-reads the best hypothesis inside "
        "the gate, so a fit held by a lagging prediction there is never reported as gated out. Off: on train (session "
        "8, BENCHMARKS.md 'VO refusals in noisy rooms, session 8') fused_vo's curb 1000 R 0.00 -> 0.25 but the "
        "platform 1013 0.53 -> 0.32, no false alarm rises (1052 2.41 -> 2.14 %)",
    )
    ratio_gated_out: bool = Field(
        default=False,
        description="a fit inside the prediction gate that fails min_inlier_ratio while the best hypothesis outside "
        "the gate has that agreement is reported as gated out (FloorFit.gated_out), so a gate held on a lagging "
        "prediction can be released (VisualOdometryConfig.gate_release). Off: on train (the 14-scene VO set, session "
        "6 round 2) it recovers the accelerating approach to curb 1000 (R 0.00 -> 0.14) and the drop-off F1 with VO "
        "rises 0.554 -> 0.566, but false alarms rise 0.10 -> 0.16 % (strong-noise room 1006 0.52 -> 0.99 %)",
    )
    gate_sigmas: float = Field(
        default=3.5,
        gt=0,
        description="with a motion prediction, hypotheses farther than this many sigmas "
        "(Mahalanobis, x y yaw) from it are rejected",
    )


#: Floor-fit defaults for the rendered wheelchair scenes (level camera 1 m high, floor from 2.1 m): beyond
#: ~3.5 m the floor band is dominated by lower levels, walls and furniture bottoms that mimic a floor moving
#: at another speed; rendered KLT/descriptor positions are good to ~0.1 px. The agreement (60 %) is counted over
#: the nearer half of the matches (ratio_near_share 0.5): on train (the 14-scene VO set, session 6 round 2) the
#: drop-off F1 with VO rises 0.513 -> 0.554 (platform 1013 R 0.30 -> 0.51, stairs 1045 0.44 -> 0.47), false alarms
#: 0.11 -> 0.10 %, RealSense and TUM real-data tests green (BENCHMARKS.md "Visual odometry round 2, session 6"); shares
#: 0.35 / 0.7 gave 0.482 / 0.493, and most of the gain is 1013, whose recall swings with the vouched frames.
def wheelchair_floor() -> FloorParams:
    """The default floor fit of the motion sources (see above)."""
    return FloorParams(ransac_threshold=0.5, max_range=3.5, min_inlier_ratio=0.6, ratio_near_share=0.5)


@dataclass(frozen=True)
class PlanarMotion:
    """A metric planar motion measurement.

    Attributes
    ----------
    prev_T_curr : ndarray, shape (3, 3)
        SE(2) transform: current base frame in the previous base frame (m, rad).
    covariance : ndarray, shape (3, 3)
        Covariance of (x, y, yaw) as a right perturbation, i.e. in the current base frame
        (GTSAM Pose2 tangent ordering), m^2 and rad^2.
    inliers : ndarray of bool, shape (N,)
        Floor matches consistent with the motion.
    rms_px : float
        RMS image residual of the inliers, px.
    pitch : float
        The current camera's pitch about the base's y axis relative to the mounting, rad (0 unless
        ``FloorParams.estimate_pitch``); see :func:`pitched_base_T_cam`.
    lift : float
        The current camera's height above its mounting height, m (the previous one's unless
        ``FloorParams.estimate_lift``); see :func:`pitched_base_T_cam`.
    """

    prev_T_curr: FloatArray
    covariance: FloatArray
    inliers: BoolArray
    rms_px: float
    pitch: float = 0.0
    lift: float = 0.0


def kabsch_2d(src: FloatArray, dst: FloatArray, w: FloatArray | None = None) -> FloatArray:
    """Least-squares 2D rigid transform ``T`` (3, 3) with ``dst ~ R src + t`` (Kabsch/Umeyama, no scale).

    Parameters
    ----------
    src, dst : ndarray, shape (N, 2)
    w : ndarray, shape (N,), optional
        Non-negative weights.
    """
    ww = np.ones(len(src)) if w is None else w
    ws = ww / ww.sum()
    # centroids  mu = sum w_i p_i
    mu_s = ws @ src
    mu_d = ws @ dst
    a = src - mu_s
    b = dst - mu_d
    # theta = atan2(sum w (a x b), sum w (a . b))
    cross = ws @ (a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])
    dot = ws @ (a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    th = float(np.arctan2(cross, dot))
    c, s = np.cos(th), np.sin(th)
    # t = mu_d - R mu_s
    t = mu_d - np.array([c * mu_s[0] - s * mu_s[1], s * mu_s[0] + c * mu_s[1]])
    return se2(float(t[0]), float(t[1]), th)


def _apply_h(H: FloatArray, xy: FloatArray) -> FloatArray:
    # [u v w]^T = H [x y 1]^T ; pixel = (u/w, v/w)
    p = xy @ H[:2, :2].T + H[:2, 2]
    w = xy @ H[2, :2] + H[2, 2]
    return np.asarray(p / w[..., None], dtype=np.float64)


def _gate_cost(T_xyth: FloatArray, prediction: tuple[FloatArray, FloatArray] | None) -> FloatArray:
    """Squared Mahalanobis distances (m,) of hypotheses (m, 3) (x, y, yaw) from a prediction (0 without one)."""
    if prediction is None:
        return np.zeros(len(T_xyth))
    P, C = prediction
    px, py, pth = float(P[0, 2]), float(P[1, 2]), float(np.arctan2(P[1, 0], P[0, 0]))
    d = T_xyth - np.array([px, py, pth])
    d[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
    # m_i = d_i^T C^-1 d_i
    return np.asarray(np.einsum("ij,jk,ik->i", d, np.linalg.inv(C), d), dtype=np.float64)


@dataclass(frozen=True)
class FloorFit:
    """Outcome of one floor fit: the motion, or why there is none.

    Attributes
    ----------
    motion : PlanarMotion or None
        None when the fit failed.
    reason : str
        Why the fit failed (empty when it succeeded), for logs and ``MotionEstimate.reason``.
    gated_out : bool
        The fit failed only because of the prediction gate: without the gate, a hypothesis had
        at least ``min_inliers`` inliers (or, with ``FloorParams.ratio_gated_out``, the agreement that the
        fit inside the gate lacked).
    floor_points : int
        Matches whose two rays meet the floor within the range.
    by_ratio : bool
        ``gated_out`` was set by the agreement test (``FloorParams.ratio_gated_out``): the fit inside the gate
        did find ``min_inliers`` inliers, so wider inlier distances inside the gate may still be tried.
    """

    motion: PlanarMotion | None
    reason: str = ""
    gated_out: bool = False
    floor_points: int = 0
    by_ratio: bool = False


@dataclass(frozen=True)
class _Hypotheses:
    """Two-point rigid hypotheses ``p_prev = R(th) p_curr + (tx, ty)``, each shape (m,)."""

    tx: FloatArray
    ty: FloatArray
    th: FloatArray

    def transform(self, k: int) -> FloatArray:
        return se2(float(self.tx[k]), float(self.ty[k]), float(self.th[k]))

    def params(self) -> FloatArray:
        return np.column_stack([self.tx, self.ty, self.th])


def _floor_correspondences(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_uv: FloatArray,
    curr_uv: FloatArray,
    max_range: float,
    base_T_curr_cam: FloatArray | None = None,
) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    """Indices (n,) of matches on the floor within ``max_range`` in both frames, their floor points (n, 2) in the
    current base (``a``) and in the previous base (``b``), metres (``base_T_curr_cam``: the current camera's
    mounting when it differs from the previous one's ``base_T_cam``)."""
    P_prev, ok_p = ground_points(camera, base_T_cam, prev_uv, check=False)
    P_curr, ok_c = ground_points(
        camera, base_T_cam if base_T_curr_cam is None else base_T_curr_cam, curr_uv, check=False
    )
    ok = ok_p & ok_c
    ok[ok] &= (np.hypot(P_prev[ok, 0], P_prev[ok, 1]) < max_range) & (
        np.hypot(P_curr[ok, 0], P_curr[ok, 1]) < max_range
    )
    idx = np.flatnonzero(ok)
    return idx, P_curr[idx, :2], P_prev[idx, :2]


def _two_point_hypotheses(a: FloatArray, b: FloatArray, m: int, rng: np.random.Generator) -> _Hypotheses:
    """``m`` rigid hypotheses from random pairs (i, j): theta = angle(b_j - b_i) - angle(a_j - a_i); t = b_i - R a_i."""
    n = len(a)
    i = rng.integers(0, n, size=m)
    j = (i + rng.integers(1, n, size=m)) % n
    da = a[j] - a[i]
    db = b[j] - b[i]
    th = np.arctan2(db[:, 1], db[:, 0]) - np.arctan2(da[:, 1], da[:, 0])
    c, s = np.cos(th), np.sin(th)
    tx = b[i, 0] - (c * a[i, 0] - s * a[i, 1])
    ty = b[i, 1] - (s * a[i, 0] + c * a[i, 1])
    return _Hypotheses(tx, ty, th)


def _squared_reprojection_errors(H: FloatArray, hyp: _Hypotheses, a: FloatArray, uv_prev: FloatArray) -> FloatArray:
    """(m, n) squared image distances between the previous pixels and ``H (R a + t)`` for every hypothesis."""
    c, s = np.cos(hyp.th), np.sin(hyp.th)
    # predicted previous floor points (m, n, 2): R a + t
    px = c[:, None] * a[None, :, 0] - s[:, None] * a[None, :, 1] + hyp.tx[:, None]
    py = s[:, None] * a[None, :, 0] + c[:, None] * a[None, :, 1] + hyp.ty[:, None]
    uv_pred = _apply_h(H, np.stack([px, py], axis=-1))
    return np.asarray(np.sum((uv_pred - uv_prev[None]) ** 2, axis=-1), dtype=np.float64)


def _residuals2(H: FloatArray, T: FloatArray, a: FloatArray, uv_prev: FloatArray) -> FloatArray:
    """(n,) squared image residuals of the floor points ``a`` moved by ``T`` against the previous pixels."""
    return np.asarray(np.sum((_apply_h(H, a @ T[:2, :2].T + T[:2, 2]) - uv_prev) ** 2, axis=-1), dtype=np.float64)


def _refine_kabsch(
    T: FloatArray,
    a: FloatArray,
    b: FloatArray,
    uv_prev: FloatArray,
    H: FloatArray,
    params: FloorParams,
    prediction: tuple[FloatArray, FloatArray] | None,
) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Two rounds of weighted Kabsch on the inliers of ``T``; a round is kept only while it stays in the gate
    and keeps ``min_inliers``. Returns (T, squared residuals (n,), inliers (n,))."""
    thr2 = params.ransac_threshold**2
    gate2 = params.gate_sigmas**2
    r2 = _residuals2(H, T, a, uv_prev)
    inl = r2 < thr2
    # floor position noise grows with range^2: sigma_i ~ sigma_px d_i^2 / (f h)  =>  w_i = 1 / d_i^4
    rng_m = np.hypot(a[:, 0], a[:, 1])
    w = 1.0 / (1e-3 + rng_m**2) ** 2
    for _ in range(2):
        T_new = kabsch_2d(a[inl], b[inl], w[inl])
        if _gate_cost(np.array([se2_params(T_new)]), prediction)[0] > gate2:
            break
        r2_new = _residuals2(H, T_new, a, uv_prev)
        new_inl = r2_new < thr2
        if new_inl.sum() < params.min_inliers:
            break
        T, r2, inl = T_new, r2_new, new_inl
    return T, r2, inl


def pitched_base_T_cam(base_T_cam: FloatArray, pitch: float, lift: float = 0.0) -> FloatArray:
    """The camera pose (4, 4) in the base when the camera (with its mount) pitches by ``pitch`` rad about the
    base's y axis and rises by ``lift`` m: ``base_T_cam(p, l) = [R_y(p) | (0, 0, l)] base_T_cam`` (a nodding and
    bobbing seat or suspension)."""
    if pitch == 0.0 and lift == 0.0:
        return base_T_cam
    return np.asarray(make_transform(rot_y(pitch), np.array([0.0, 0.0, lift])) @ base_T_cam, dtype=np.float64)


class _PitchedFloorModel:
    """Image residuals of floor matches under a planar motion and the current camera's pitch (and lift).

    theta = (x, y, yaw, p) or (x, y, yaw, p, l): ``prev_T_curr = se2(x, y, yaw)`` and the current camera pitched by
    ``p`` and lifted by ``l`` (:func:`pitched_base_T_cam`; l = ``lift_curr`` when theta has 4 entries); the previous
    camera's pitch and lift are fixed. A current pixel's ray meets the floor at ``a(p, l)`` (current base), moves to
    ``b = R(yaw) a + t`` (previous base) and is projected into the previous image; the residual is that projection
    minus the previous pixel.
    """

    def __init__(
        self,
        camera: PinholeCamera,
        base_T_cam: FloatArray,
        pitch_prev: float,
        prev_uv: FloatArray,
        curr_uv: FloatArray,
        lift_prev: float = 0.0,
        lift_curr: float = 0.0,
    ) -> None:
        self.K = camera.K
        self.rays = camera.rays(curr_uv)  # (n, 3), z = 1
        self.R0 = base_T_cam[:3, :3]
        self.t0 = base_T_cam[:3, 3]
        self.lift_curr = lift_curr
        prev = pitched_base_T_cam(base_T_cam, pitch_prev, lift_prev)
        self.Rp, self.tp = prev[:3, :3], prev[:3, 3]
        self.prev_uv = prev_uv

    def _project(self, theta: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(residuals (n, 2) px, floor points a (n, 2) in the current base, camera points X (n, 3) in the previous
        camera) at ``theta``; NaN where a ray misses the floor."""
        x, y, yaw, p = (float(v) for v in theta[:4])
        lift = float(theta[4]) if len(theta) > 4 else self.lift_curr
        Ry = rot_y(p)
        d = self.rays @ (Ry @ self.R0).T
        # current camera centre in the current base: R_y(p) t0 + (0, 0, l)
        o = Ry @ self.t0 + np.array([0.0, 0.0, lift])
        with np.errstate(divide="ignore", invalid="ignore"):
            # o_z + s d_z = 0 ; floor point a = o + s d (current base)
            s = np.where(d[:, 2] < -1e-12, -o[2] / d[:, 2], np.nan)
            a = o[:2] + s[:, None] * d[:, :2]
            c, sn = np.cos(yaw), np.sin(yaw)
            # b = R(yaw) a + t, z = 0 (previous base); X_cam = R_prev^T (b - t_prev)
            b = np.column_stack([c * a[:, 0] - sn * a[:, 1] + x, sn * a[:, 0] + c * a[:, 1] + y, np.zeros(len(a))])
            X = (b - self.tp) @ self.Rp
            q = X @ self.K.T
            r = np.asarray(q[:, :2] / q[:, 2:3] - self.prev_uv, dtype=np.float64)
        return r, a, X

    def residuals(self, theta: FloatArray) -> FloatArray:
        """(n, 2) residuals, px (NaN where a ray misses the floor)."""
        return self._project(theta)[0]

    def linearise(self, theta: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(residuals (n, 2), Jacobian (n, 2, len(theta))) at ``theta``: analytic in x, y, yaw, forward differences
        in p (and l).

        uv = (fx X0 / X2 + cx, fy X1 / X2 + cy), X = R_prev^T (b - t_prev), db/dx = e1, db/dy = e2,
        db/dyaw = (-sin(yaw) a0 - cos(yaw) a1, cos(yaw) a0 - sin(yaw) a1, 0).
        """
        r, a, X = self._project(theta)
        fx, fy = self.K[0, 0], self.K[1, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            iz = 1.0 / X[:, 2]
            # d uv / d X (n, 2, 3)
            P = np.zeros((len(X), 2, 3))
            P[:, 0, 0] = fx * iz
            P[:, 0, 2] = -fx * X[:, 0] * iz * iz
            P[:, 1, 1] = fy * iz
            P[:, 1, 2] = -fy * X[:, 1] * iz * iz
        c, sn = np.cos(theta[2]), np.sin(theta[2])
        db = np.zeros((len(X), 3, 3))  # columns: d b / d (x, y, yaw)
        db[:, 0, 0] = 1.0
        db[:, 1, 1] = 1.0
        db[:, 0, 2] = -sn * a[:, 0] - c * a[:, 1]
        db[:, 1, 2] = c * a[:, 0] - sn * a[:, 1]
        # dX/db = R_prev^T
        J = np.empty((len(X), 2, len(theta)))
        J[..., :3] = P @ (self.Rp.T @ db)
        for j in range(3, len(theta)):
            t = theta.copy()
            t[j] += 1e-6
            J[..., j] = (self.residuals(t) - r) / 1e-6
        return r, J


def _refine_pitched(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    T0: FloatArray,
    pitch_prev: float,
    uv_prev: FloatArray,
    uv_curr: FloatArray,
    params: FloorParams,
    loose_threshold: float,
    pitch_init: float | None = None,
    lift_prev: float = 0.0,
    lift_init: float | None = None,
) -> tuple[FloatArray, float, float, float, FloatArray, BoolArray, FloatArray] | None:
    """4-DOF Gauss-Newton (x, y, yaw, pitch), 5-DOF with ``params.estimate_lift`` (+ lift), from the RANSAC winner
    ``T0`` (3, 3), ``pitch_prev`` and ``lift_prev``.

    The first rounds use the matches within ``loose_threshold`` px of ``T0`` (which allowed for the pitch
    step), the later ones the matches within ``params.ransac_threshold`` of the current estimate. Whitened
    least squares: image residuals / pixel_sigma, the pitch-step prior (p - p_0) / pitch_step_sigma, p_0 =
    ``pitch_init`` (the current camera's predicted pitch; default ``pitch_prev``), and with the lift the
    lift-step prior (l - l_0) / lift_step_sigma, l_0 = ``lift_init`` (default ``lift_prev``), and l / lift_sigma.

    Returns (T (3, 3), pitch, lift, lift sigma (m; nan without the lift), squared residuals (n,), inliers (n,),
    covariance (3, 3) of (x, y, yaw) as a right perturbation), or None when fewer than ``min_inliers`` matches
    support it.
    """
    p0 = pitch_prev if pitch_init is None else pitch_init
    l0 = lift_prev if lift_init is None else lift_init
    model = _PitchedFloorModel(camera, base_T_cam, pitch_prev, uv_prev, uv_curr, lift_prev, l0)
    k = 5 if params.estimate_lift else 4
    theta = np.array([*se2_params(T0), p0, l0][:k], dtype=np.float64)
    # prior rows on the pitch step (p - p_0) / sigma_p, the lift step (l - l_0) / sigma_l and the lift itself
    # (l - 0) / sigma_L (the bob is zero-mean on the mounting)
    rows = [(3, p0, params.pitch_step_sigma)]
    if k == 5:
        rows += [(4, l0, params.lift_step_sigma), (4, 0.0, params.lift_sigma)]
    jprior = np.zeros((len(rows), k))
    for i, (j, _, sg) in enumerate(rows):
        jprior[i, j] = 1.0 / sg
    prior_col = np.array([j for j, _, _ in rows])
    centre = np.array([c for _, c, _ in rows])
    prior_sigma = np.array([sg for _, _, sg in rows])
    r = model.residuals(theta)
    e2 = np.sum(r * r, axis=1)
    active = np.nan_to_num(e2, nan=np.inf) < loose_threshold**2
    thr2 = params.ransac_threshold**2
    sig = params.pixel_sigma
    for it in range(3):
        if active.sum() < params.min_inliers:
            return None
        r, J = model.linearise(theta)
        Ja = J[active].reshape(-1, k) / sig
        ra = r[active].reshape(-1) / sig
        rp = (theta[prior_col] - centre) / prior_sigma
        # normal equations: (J^T J + Jp^T Jp) delta = -(J^T r + Jp^T rp)
        info = Ja.T @ Ja + jprior.T @ jprior
        g = Ja.T @ ra + jprior.T @ rp
        try:
            delta = -np.linalg.solve(info, g)
        except np.linalg.LinAlgError:
            return None
        theta = theta + delta
        r = model.residuals(theta)
        e2 = np.nan_to_num(np.sum(r * r, axis=1), nan=np.inf)
        if it >= 1:
            active = e2 < thr2
    inl = e2 < thr2
    if inl.sum() < params.min_inliers or not np.all(np.isfinite(theta)):
        return None
    r, J = model.linearise(theta)
    Ja = J[inl].reshape(-1, k) / sig
    info = Ja.T @ Ja + jprior.T @ jprior
    covk = np.linalg.inv(info + 1e-12 * np.eye(k))
    T = se2(float(theta[0]), float(theta[1]), float(theta[2]))
    # global (x, y, yaw) perturbation -> right perturbation: xi = (R^T dt, dyaw)
    A = np.eye(3)
    A[:2, :2] = T[:2, :2].T
    cov = A @ covk[:3, :3] @ A.T
    lift = float(theta[4]) if k == 5 else l0
    lift_sigma = float(np.sqrt(covk[4, 4])) if k == 5 else float("nan")
    return T, float(theta[3]), lift, lift_sigma, e2, inl, np.asarray(0.5 * (cov + cov.T), dtype=np.float64)


def _msac_scores(
    H: FloatArray,
    hyp: _Hypotheses,
    a: FloatArray,
    uv_prev: FloatArray,
    sc: NDArray[np.intp],
    weights: FloatArray | None,
    params: FloorParams,
) -> FloatArray:
    """Weighted MSAC cost (m,) of every hypothesis on the scoring subset ``sc`` of the floor matches.

    Weights: floor parallax ``(d_min / d_i)^2`` (``parallax_weight``) times the caller's floor prior.
    """
    err2 = _squared_reprojection_errors(H, hyp, a[sc], uv_prev[sc])
    thr2 = params.ransac_threshold**2
    if params.parallax_weight:
        # floor parallax per metre of motion ~ f h / d^2: w_i = (d_min / d_i)^2 (w = 1 for the nearest match)
        d2 = np.sum(a**2, axis=1)
        w_sc = d2[sc].min() / d2[sc]
    else:
        w_sc = np.ones(sc.size)
    if weights is not None:
        w_sc = w_sc * weights[sc]
    # weighted MSAC cost: sum_i w_i min(e_i^2, thr^2) + (1 - w_i) thr^2 ; the second term is constant, dropped
    return np.asarray(np.minimum(err2, thr2) @ w_sc, dtype=np.float64)


def _motion_scaled(params: FloorParams, median_flow_px: float) -> FloorParams:
    """``params`` with the inlier distance (and pixel sigma) raised to ``flow_relative_threshold`` x the median
    image motion when that is larger."""
    thr = params.flow_relative_threshold * median_flow_px
    if thr <= params.ransac_threshold:
        return params
    k = thr / params.ransac_threshold
    return params.model_copy(update={"ransac_threshold": thr, "pixel_sigma": params.pixel_sigma * k})


def fit_floor_motion(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_uv: FloatArray,
    curr_uv: FloatArray,
    params: FloorParams,
    rng: np.random.Generator,
    prediction: tuple[FloatArray, FloatArray] | None = None,
    weights: FloatArray | None = None,
    flow_scale_px: float | None = None,
    pitch_prev: float = 0.0,
    pitch_curr: float | None = None,
    lift_prev: float = 0.0,
    lift_curr: float | None = None,
) -> FloorFit:
    """Metric planar motion from pixel matches on the floor, or the reason there is none.

    Each pixel is intersected with the floor plane ``z = 0`` of its frame's base; a floor point
    seen at ``p_curr`` in the current base and ``p_prev`` in the previous one satisfies
    ``p_prev = prev_T_curr p_curr``. RANSAC over 2-point hypotheses scores each by the image
    distance between the previous pixels and ``H prev_T_curr p_curr`` (H = floor homography);
    the winner is refined by weighted Kabsch on its inliers.

    Parameters
    ----------
    camera : PinholeCamera
    base_T_cam : ndarray, shape (4, 4)
    prev_uv, curr_uv : ndarray, shape (N, 2)
        Undistorted matched pixels in the previous and current image.
    params : FloorParams
        ``max_range`` is used as given (see :func:`floor_band` for the camera's effective range).
    rng : numpy.random.Generator
        For the RANSAC samples.
    prediction : (prev_T_curr (3, 3), covariance (3, 3)), optional
        Predicted motion (e.g. from a motion model) and its covariance (x, y, yaw): hypotheses
        and the refined fit farther than ``params.gate_sigmas`` from it are rejected.
    weights : ndarray, shape (N,), optional
        Prior weight in [0, 1] of each match being on the floor (e.g. from its track's history);
        multiplies its RANSAC cost.
    flow_scale_px : float, optional
        The floor's expected median image motion (px) for ``flow_relative_threshold``, e.g.
        predicted from a motion model; default: the observed median motion of the floor matches.
        A prediction is safer: a wall or furniture filling the floor band moves faster in the
        image than the floor and would loosen the threshold for itself.
    pitch_prev : float
        The previous camera's pitch relative to the mounting, rad (:func:`pitched_base_T_cam`); with
        ``params.estimate_pitch`` the fit also estimates the current camera's (``PlanarMotion.pitch``).
    pitch_curr : float, optional
        The current camera's predicted pitch (rad; default ``pitch_prev``): the RANSAC places the current camera
        there and the pitch-step prior is centred on it (a wide baseline, e.g. to an anchor frame, spans a
        nod's whole swing).
    lift_prev : float
        The previous camera's height above its mounting height, m (:func:`pitched_base_T_cam`); with
        ``params.estimate_pitch`` and ``params.estimate_lift`` the fit also estimates the current camera's
        (``PlanarMotion.lift``).
    lift_curr : float, optional
        The current camera's predicted lift (m; default ``lift_prev``), as ``pitch_curr``.
    """
    need = params.min_inliers
    if len(prev_uv) < need:
        return FloorFit(None, f"{len(prev_uv)} matches in the floor band, need {need}")
    # without pitch estimation both cameras sit at the mounting; with it, the RANSAC takes the current camera at
    # the previous one's pitch and allows the pitch step in its inlier distance (the refinement estimates it)
    pitch_prev = pitch_prev if params.estimate_pitch else 0.0
    lift_prev = lift_prev if params.estimate_pitch else 0.0
    bTc = pitched_base_T_cam(np.asarray(base_T_cam, dtype=np.float64), pitch_prev, lift_prev)
    p_curr = pitch_prev if pitch_curr is None or not params.estimate_pitch else pitch_curr
    l_curr = lift_prev if lift_curr is None or not params.estimate_pitch else lift_curr
    bTc_curr = (
        bTc
        if p_curr == pitch_prev and l_curr == lift_prev
        else pitched_base_T_cam(np.asarray(base_T_cam, np.float64), p_curr, l_curr)
    )
    idx, a, b = _floor_correspondences(camera, bTc, prev_uv, curr_uv, params.max_range, bTc_curr)
    n = idx.size
    if n < need:
        return FloorFit(None, f"{n} matches on the floor within {params.max_range:.1f} m, need {need}", floor_points=n)
    uv_prev = prev_uv[idx]
    observed = float(np.median(np.hypot(*(curr_uv[idx] - uv_prev).T)))
    params = _motion_scaled(params, observed if flow_scale_px is None else flow_scale_px)
    strict = params
    if params.estimate_pitch:
        # a pitch step dp moves every pixel by about f dp: the hypotheses' inlier distance allows for it
        params = params.model_copy(
            update={"ransac_threshold": params.ransac_threshold + camera.fy * params.pitch_step_max}
        )
    H = floor_homography(camera, bTc, check=False)
    hyp = _two_point_hypotheses(a, b, params.ransac_iterations, rng)
    # score the hypotheses on a random subset (cost m x ransac_points), refit on all matches
    sc = rng.choice(n, size=params.ransac_points, replace=False) if n > params.ransac_points else np.arange(n)
    score = _msac_scores(H, hyp, a, uv_prev, sc, None if weights is None else weights[idx], params)
    thr2 = params.ransac_threshold**2
    in_gate = _gate_cost(hyp.params(), prediction) <= params.gate_sigmas**2

    free_best = int(np.argmin(score))  # the best hypothesis without the gate (score is gated below)

    def ungated_support() -> bool:
        # would the best hypothesis without the gate have had enough inliers?
        T_free = hyp.transform(free_best if params.inlier_gated_out_free else int(np.argmin(score)))
        return bool((_residuals2(H, T_free, a, uv_prev) < thr2).sum() >= need)

    if not in_gate.any():
        gated = prediction is not None and ungated_support()
        return FloorFit(None, "no floor hypothesis inside the motion prior's gate", gated_out=gated, floor_points=n)
    free_score = score.copy()
    score[~in_gate] = np.inf
    best = int(np.argmin(score))
    T = hyp.transform(best)
    k = int((_residuals2(H, T, a, uv_prev) < thr2).sum())
    if k < need:
        gated = bool(prediction is not None and not in_gate[int(np.argmin(free_score))] and ungated_support())
        reason = f"{k} floor inliers within {params.ransac_threshold:.2g} px, need {need}"
        if gated:
            reason += " inside the motion prior's gate (more outside it)"
        return FloorFit(None, reason, gated_out=gated, floor_points=n)
    T0 = T
    T, r2, inl = _refine_kabsch(T0, a, b, uv_prev, H, strict, prediction)
    pitch, lift = p_curr, l_curr
    cov: FloatArray | None = None
    if params.estimate_pitch:
        pitched = _refine_pitched(
            camera,
            np.asarray(base_T_cam, dtype=np.float64),
            T0,
            pitch_prev,
            uv_prev,
            curr_uv[idx],
            strict,
            params.ransac_threshold,
            p_curr,
            lift_prev,
            l_curr,
        )
        # the 4-DOF fit replaces the planar one when it explains at least as many matches and stays in the gate
        if (
            pitched is not None
            and pitched[5].sum() >= inl.sum()
            and _gate_cost(np.array([se2_params(pitched[0])]), prediction)[0] <= params.gate_sigmas**2
        ):
            T, pitch, lift, _, r2, inl, cov = pitched
    params = strict
    if inl.sum() < params.min_inliers:
        return FloorFit(
            None, f"{int(inl.sum())} floor inliers within {params.ransac_threshold:.2g} px, need {need}", floor_points=n
        )
    # the agreement is counted over the nearest ratio_near_share of the matches (largest image rows): a lower level
    # or another plane fills the band from the top
    # (with a share of 1 the quantile is the smallest row: every match counts)
    near = uv_prev[:, 1] >= np.quantile(uv_prev[:, 1], 1.0 - params.ratio_near_share)
    agree = float(inl[near].mean())
    if agree < params.min_inlier_ratio:
        # the gate may have held the fit on a lagging prediction (the robot accelerates faster than the prior
        # allows): when the best hypothesis outside the gate has the agreement the gated one lacks, the fit is
        # gated out, and the caller's gate release may take the ungated fit
        gated = False
        if prediction is not None and params.ratio_gated_out:
            free = int(np.argmin(free_score))
            T_free = hyp.transform(free)
            ok_free = _residuals2(H, T_free, a, uv_prev) < thr2
            # the agreement outside the gate is counted as the fit's own (over the nearest ratio_near_share)
            free_agree = float(ok_free[near].mean())
            gated = not in_gate[free] and int(ok_free.sum()) >= need and free_agree >= params.min_inlier_ratio
        return FloorFit(
            None,
            f"{int(inl.sum())} of {n} floor matches agree ({inl.mean():.0%}"
            + (f"; {agree:.0%} of the nearest {params.ratio_near_share:.0%}" if params.ratio_near_share < 1.0 else "")
            + f"), need {params.min_inlier_ratio:.0%}"
            + (
                " inside the motion prior's gate (more outside it)"
                if gated
                else " (another plane or an obstacle fills the floor band?)"
            ),
            gated_out=gated,
            floor_points=n,
            by_ratio=gated,
        )
    if cov is None:
        cov = _planar_covariance(T, a[inl], camera, bTc, params.pixel_sigma)
    rms = float(np.sqrt(np.mean(r2[inl]))) if inl.any() else float("nan")
    full = np.zeros(len(prev_uv), bool)
    full[idx[inl]] = True
    return FloorFit(
        PlanarMotion(prev_T_curr=T, covariance=cov, inliers=full, rms_px=rms, pitch=pitch, lift=lift), floor_points=n
    )


def floor_reprojection_errors(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_T_curr: FloatArray,
    prev_uv: FloatArray,
    curr_uv: FloatArray,
    pitch_prev: float = 0.0,
    pitch_curr: float = 0.0,
    lift_prev: float = 0.0,
    lift_curr: float = 0.0,
) -> FloatArray:
    """Image distance (N,) px between each previous pixel and its current pixel's floor point moved by
    ``prev_T_curr`` (3, 3) and projected; NaN where a ray misses the floor. The cameras may be pitched
    (rad) and lifted (m, :func:`pitched_base_T_cam`)."""
    P_curr, ok = ground_points(camera, pitched_base_T_cam(base_T_cam, pitch_curr, lift_curr), curr_uv, check=False)
    out = np.full(len(curr_uv), np.nan)
    if ok.any():
        H = floor_homography(camera, pitched_base_T_cam(base_T_cam, pitch_prev, lift_prev), check=False)
        out[ok] = np.sqrt(_residuals2(H, prev_T_curr, P_curr[ok, :2], prev_uv[ok]))
    return out


def planar_motion_from_floor(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_uv: FloatArray,
    curr_uv: FloatArray,
    params: FloorParams,
    rng: np.random.Generator,
    prediction: tuple[FloatArray, FloatArray] | None = None,
    weights: FloatArray | None = None,
) -> PlanarMotion | None:
    """:func:`fit_floor_motion` without the reason: the motion, or None when fewer than
    ``params.min_inliers`` matches agree (within the gate)."""
    return fit_floor_motion(camera, base_T_cam, prev_uv, curr_uv, params, rng, prediction, weights).motion


def _planar_covariance(
    prev_T_curr: FloatArray, a: FloatArray, camera: PinholeCamera, base_T_cam: FloatArray, pixel_sigma: float
) -> FloatArray:
    """Gauss-Newton covariance of the planar motion (right perturbation, Pose2 ordering x, y, yaw).

    Each floor point's position noise is taken isotropic with sigma_i = sigma_px d_i^2 / (f h)
    (range d_i, camera height h, focal f): conservative across the line of sight.
    """
    h = float(base_T_cam[2, 3])
    f = 0.5 * (camera.fx + camera.fy)
    d2 = np.sum((a - base_T_cam[:2, 3]) ** 2, axis=1) + h * h
    sig2 = (pixel_sigma * d2 / (f * h)) ** 2
    # residual r_i = R (exp(delta) a_i) + t - b_i ; J_i = [R, R q_i] with q_i = (-a_iy, a_ix), so
    # J_i^T J_i = [[I, q_i], [q_i^T, |q_i|^2]] (R^T R = I) and info = sum_i J_i^T J_i / sigma_i^2
    w = 1.0 / sig2
    q = np.column_stack([-a[:, 1], a[:, 0]])
    info = np.zeros((3, 3))
    info[0, 0] = info[1, 1] = w.sum()
    info[:2, 2] = info[2, :2] = w @ q
    info[2, 2] = w @ np.sum(q * q, axis=1)
    # Cov = (J^T W J)^-1
    return np.asarray(np.linalg.inv(info + 1e-12 * np.eye(3)), dtype=np.float64)


def _first_row_within(camera: PinholeCamera, base_T_cam: FloatArray, rows: FloatArray, max_range: float) -> int:
    """First of ``rows`` (ascending) whose floor point at the left, centre or right column is within ``max_range``
    of the base origin; ``camera.height`` when none is."""
    near = np.zeros(rows.size, bool)
    for u in (0.0, camera.cx, camera.width - 1.0):
        P, ok = ground_points(camera, base_T_cam, np.column_stack([np.full(rows.size, u), rows]))
        with np.errstate(invalid="ignore"):
            near |= ok & (np.hypot(P[:, 0], P[:, 1]) < max_range)
    return int(rows[np.argmax(near)]) if near.any() else camera.height


def floor_mask(
    camera: PinholeCamera, base_T_cam: FloatArray, margin: float, max_range: float | None = None
) -> NDArray[np.uint8]:
    """Mask (H, W), 255 on floor rows: ``margin`` px below the horizon (both image corners) and,
    with ``max_range``, no row whose floor point (at the left, centre or right column) is farther
    than ``max_range`` m from the base origin (those rows carry little metric parallax)."""
    m = np.zeros((camera.height, camera.width), np.uint8)
    start = _horizon_start(camera, base_T_cam, margin)
    if max_range is not None and start < camera.height:
        start = _first_row_within(camera, base_T_cam, np.arange(start, camera.height, dtype=np.float64), max_range)
    m[start:] = 255
    return m


def _horizon_start(camera: PinholeCamera, base_T_cam: FloatArray, margin: float) -> int:
    """First row ``margin`` px below the horizon at both image corners; ``camera.height`` for a vertical horizon
    (camera rolled 90 degrees: no usable floor band)."""
    try:
        r0 = horizon_row(camera, base_T_cam, 0.0)
        r1 = horizon_row(camera, base_T_cam, camera.width - 1.0)
    except GeometryError:
        return camera.height
    return int(np.clip(np.ceil(max(r0, r1) + margin), 0, camera.height))


@dataclass(frozen=True)
class FloorBand:
    """The image rows where floor features are taken, for one camera and mounting.

    Attributes
    ----------
    mask : ndarray, shape (H, W), uint8
        255 on the band's rows.
    max_range : float
        Floor points farther than this (m) are ignored by the fit: the configured range, or the
        range of the floor at the band's first row (centre column) when the band was extended.
    extended : bool
        The configured ``max_range`` left less than ``min_band_fraction`` of the image rows.
    """

    mask: NDArray[np.uint8]
    max_range: float
    extended: bool

    @property
    def rows(self) -> int:
        """Number of rows in the band (0: no floor in view)."""
        return int(self.mask[:, 0].astype(bool).sum()) if self.mask.size else 0


def floor_band(camera: PinholeCamera, base_T_cam: FloatArray, params: FloorParams) -> FloorBand:
    """The floor band of a camera, derived from its intrinsics and mounting.

    Rows start ``horizon_margin`` px below the horizon and where the floor comes within
    ``max_range``; when that leaves fewer than ``min_band_fraction`` of the image rows (a camera
    1.65 m high with a 29 degree vertical field of view sees no floor nearer than 6.3 m, so a
    3.5 m range would leave no row at all), the band grows upward to that fraction (never above
    the horizon margin) and the range becomes the floor's range at its first row.
    """
    h = camera.height
    top = _horizon_start(camera, base_T_cam, params.horizon_margin)
    start = (
        _first_row_within(camera, base_T_cam, np.arange(top, h, dtype=np.float64), params.max_range) if top < h else h
    )
    min_rows = int(np.ceil(params.min_band_fraction * h))
    if h - start >= min_rows or top >= h:
        mask = np.zeros((h, camera.width), np.uint8)
        mask[start:] = 255
        return FloorBand(mask, params.max_range, extended=False)
    start = max(top, h - min_rows)
    P, ok = ground_points(camera, base_T_cam, np.array([[camera.cx, float(start)]]))
    # the centre column's ray at this row can miss the floor (strong roll): then keep the configured range
    rng_at_start = float(np.hypot(P[0, 0], P[0, 1])) if ok[0] else params.max_range
    mask = np.zeros((h, camera.width), np.uint8)
    mask[start:] = 255
    return FloorBand(mask, max(params.max_range, rng_at_start), extended=True)


def planar_covariance_ros(cov_xyyaw: FloatArray, sigma_z: float = 1e-3, sigma_rp: float = 1e-3) -> FloatArray:
    """Lift a Pose2 covariance (x, y, yaw) to the ROS 6x6 ordering (x, y, z, rx, ry, rz).

    z, roll and pitch, which planar motion does not estimate, get the small variances
    ``sigma_z**2`` and ``sigma_rp**2`` so the matrix stays positive definite.
    """
    C = np.zeros((6, 6))
    ix = [0, 1, 5]  # Pose2 tangent (x, y, theta) -> ROS (x, y, rz)
    C[np.ix_(ix, ix)] = 0.5 * (cov_xyyaw + cov_xyyaw.T)
    C[2, 2] = sigma_z**2
    C[3, 3] = C[4, 4] = sigma_rp**2
    return C


def refine_previous_pitch(
    camera: PinholeCamera,
    base_T_cam: FloatArray,
    prev_uv: FloatArray,
    curr_uv: FloatArray,
    prev_T_curr: FloatArray,
    pitch_prev: float,
    pitch_curr: float,
    pixel_sigma: float,
    prior_sigma: float,
    lift_prev: float = 0.0,
    lift_curr: float = 0.0,
    iterations: int = 4,
) -> tuple[float, float] | None:
    """The previous camera's pitch (rad) and its sigma, refined with the motion and the current pitch.

    :func:`fit_floor_motion` holds the previous camera's pitch fixed: over one frame its absolute value is only
    weakly observable. Over a wide baseline (an anchor 0.3-0.5 m back) the floor's parallax fixes it to a few mrad
    (BENCHMARKS.md, "Visual odometry, session 7"). Whitened Gauss-Newton on theta = (x, y, yaw, p_curr, p_prev)
    from the given fit: residuals of :class:`_PitchedFloorModel` with the previous pitch ``p_prev`` / pixel_sigma,
    and the prior row (p_prev - pitch_prev) / prior_sigma; Jacobian by forward differences.

    Parameters
    ----------
    camera, base_T_cam :
        As for :func:`fit_floor_motion`.
    prev_uv, curr_uv : ndarray, shape (N, 2)
        The fit's inlier matches (undistorted pixels).
    prev_T_curr : ndarray, shape (3, 3)
        The fit's planar motion (SE(2), m, rad).
    pitch_prev, pitch_curr : float
        The previous camera's assumed pitch and the fit's current pitch (rad, relative to the mounting).
    pixel_sigma : float
        Pixel sigma of the matches (px).
    prior_sigma : float
        Prior sigma of the previous pitch around ``pitch_prev`` (rad).
    lift_prev, lift_curr : float
        The cameras' lifts (m), held fixed.

    Returns
    -------
    (float, float) or None
        ``(p_prev, sigma_p_prev)`` in rad, or None with fewer than 4 usable matches or a singular system.
    """
    x, y, yaw = se2_params(prev_T_curr)
    theta = np.array([x, y, yaw, pitch_curr, pitch_prev], dtype=np.float64)

    def residuals(t: FloatArray) -> FloatArray:
        model = _PitchedFloorModel(camera, base_T_cam, float(t[4]), prev_uv, curr_uv, lift_prev, lift_curr)
        return np.asarray(model.residuals(t[:4]).reshape(-1), np.float64)

    r = residuals(theta)
    ok = np.isfinite(r)
    if ok.sum() < 8:
        return None
    info = np.eye(5)
    for _ in range(iterations):
        r = residuals(theta)[ok] / pixel_sigma
        J = np.empty((r.size, 5))
        for j in range(5):
            t = theta.copy()
            t[j] += 1e-6
            J[:, j] = (residuals(t)[ok] / pixel_sigma - r) / 1e-6
        # normal equations with the prior row: (J^T J + e5 e5^T / s^2) delta = -(J^T r + e5 (p_prev - p_0) / s^2)
        info = J.T @ J
        info[4, 4] += 1.0 / prior_sigma**2
        g = J.T @ r
        g[4] += (theta[4] - pitch_prev) / prior_sigma**2
        try:
            delta = -np.linalg.solve(info, g)
        except np.linalg.LinAlgError:
            return None
        theta = theta + delta
        if not np.all(np.isfinite(theta)):
            return None
    try:
        cov = np.linalg.inv(info)
    except np.linalg.LinAlgError:
        return None
    return float(theta[4]), float(np.sqrt(max(cov[4, 4], 0.0)))


__all__ = [
    "FloorBand",
    "FloorFit",
    "FloorParams",
    "PlanarMotion",
    "fit_floor_motion",
    "floor_band",
    "floor_mask",
    "floor_reprojection_errors",
    "kabsch_2d",
    "pitched_base_T_cam",
    "planar_covariance_ros",
    "planar_motion_from_floor",
    "refine_previous_pitch",
    "wheelchair_floor",
]
