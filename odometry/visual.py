"""GTSAM-smoothed planar visual odometry for a wheelchair.

Front end: floor features (``detector="klt"`` by default: Shi-Tomasi corners below the horizon
tracked by Lucas-Kanade) give a metric planar motion measurement per frame through the floor
homography (:func:`monohazard.odometry.image_transform.planar_motion_from_floor`).

Back end: a fixed-lag smoother (``gtsam.IncrementalFixedLagSmoother``, window ``lag`` seconds)
over the per-frame motion increments ``D_k = prev_T_curr`` at frame k (``gtsam.Pose2``, base
frame, x forward, y left). The pose chain ``odom_T_k = odom_T_{k-1} D_k`` is composed outside the
graph, so the graph holds only increments and stays bounded. Factors per frame:

- visual measurement: ``PriorFactorPose2(D_k, z_k)`` with a Huber-robust Gaussian of the
  measurement covariance. This is the ``BetweenFactorPose2(X_{k-1}, X_k, z_k)`` of a pose graph
  written on the increment ``D_k = X_{k-1}^-1 X_k`` (same error, same Jacobian);
- wheelchair motion prior, non-holonomic: ``PriorFactorPose2(D_k, identity)`` with sigmas
  (large, ``sigma_lateral * dt``, large). For a differential drive moving on an arc with constant
  twist (v, 0, w), ``Log(D_k) = (v dt, 0, w dt)``: the lateral tangent component is exactly zero
  (the base origin is assumed on the drive axle);
- wheelchair motion prior, bounded acceleration (constant velocity):
  ``BetweenFactorPose2(D_{k-1}, D_k, Exp((r - 1) Log(D_{k-1})))``, r = dt_k / dt_{k-1}
  (identity at a constant frame rate), sigmas ``accel * dt_k^2``;
- optional wheel odometry: ``PriorFactorPose2(D_k, wheel increment)`` when wheel poses were pushed
  with :meth:`VisualOdometry.push_wheel_pose` around the frame's stamps.

``MotionEstimate.covariance`` is the smoother's marginal covariance of ``D_k`` (Pose2 tangent
x, y, theta in the current base frame) lifted to the ROS 6x6 ordering.

Tracking failure (fewer than ``floor.min_inliers`` floor matches): the increment is then given by
the motion prior alone. With ``on_failure="predict"`` (default) the source returns that prediction
with ``valid=False`` and its (inflated, by construction) marginal covariance; with
``on_failure="raise"`` it raises :class:`~monohazard.odometry.errors.OdometryError` so the chain falls back,
and its next estimate is relative to the failed frame (``prev_index``), so nothing is counted twice.
"""

from __future__ import annotations

import bisect
from typing import TYPE_CHECKING, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import se2, se2_params, se3_from_se2
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.image_transform import (
    FeatureParams,
    FloorParams,
    floor_mask,
    make_front_end,
    planar_covariance_ros,
    planar_motion_from_floor,
    wheelchair_floor,
)

if TYPE_CHECKING:  # GTSAM (~70 ms to import) is loaded only when a VO source is built
    import gtsam

FloatArray = NDArray[np.float64]

_BIG_SIGMA = 1e3  # "unconstrained" component of a partial prior


class MotionPriorParams(BaseModel):
    """Wheelchair motion prior (all sigmas are 1-sigma)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    sigma_lateral: float = Field(default=0.02, gt=0, description="lateral velocity (non-holonomic), m/s")
    sigma_accel: float = Field(default=0.7, gt=0, description="forward and lateral acceleration, m/s^2")
    sigma_angular_accel: float = Field(default=4.0, gt=0, description="angular acceleration, rad/s^2")
    sigma_speed0: float = Field(default=1.5, gt=0, description="initial speed, m/s")
    sigma_turn_rate0: float = Field(default=1.0, gt=0, description="initial turn rate, rad/s")


class VisualOdometryConfig(FeatureParams):
    """GTSAM-smoothed planar visual odometry from floor features."""

    kind: Literal["vo"] = "vo"
    detector: Literal["sift", "orb", "klt"] = Field(default="klt", description="front end (klt is the fast one)")
    max_corners: int = Field(default=150, ge=8, description="floor features tracked")
    klt_window: int = Field(default=15, ge=5, description="Lucas-Kanade window side, px")
    klt_fb_check: bool = Field(default=False, description="forward-backward LK check (floor RANSAC rejects outliers)")
    klt_grid: tuple[int, int] = Field(default=(4, 3), description="detection buckets (columns, rows), floor band")
    floor: FloorParams = Field(default_factory=wheelchair_floor)
    prior: MotionPriorParams = Field(default_factory=MotionPriorParams)
    lag: float = Field(default=1.0, gt=0, description="fixed-lag smoother window, s")
    gate: bool = Field(default=True, description="reject floor fits outside the motion prior's prediction gate")
    track_memory: bool = Field(
        default=True,
        description="weight each KLT track in the floor RANSAC by its history of floor inliers "
        "(keeps the floor winning when a lower level, a wall or furniture fills most of the floor band)",
    )
    track_score_max: float = Field(default=4.0, gt=0, description="clamp of a track's floor log-odds score")
    huber_k: float = Field(default=1.345, gt=0, description="Huber threshold on the whitened visual residual")
    min_sigma_xy: float = Field(default=0.0005, gt=0, description="floor on the visual measurement's x, y sigma, m")
    min_sigma_yaw: float = Field(default=0.0005, gt=0, description="floor on the visual measurement's yaw sigma, rad")
    wheel_sigma_xy: float = Field(default=0.005, gt=0, description="wheel odometry increment sigma, m")
    wheel_sigma_yaw: float = Field(default=0.01, gt=0, description="wheel odometry increment sigma, rad")
    on_failure: Literal["predict", "raise"] = Field(default="predict", description="when floor tracking fails")
    max_frame_gap: float = Field(default=0.5, gt=0, description="a longer gap between frames restarts the source, s")
    rebase_every: int = Field(default=5000, ge=10, description="frames after which the smoother is re-seeded")


def _pose2(T: FloatArray) -> gtsam.Pose2:
    import gtsam

    x, y, th = se2_params(T)
    return gtsam.Pose2(x, y, th)


def _matrix(p: gtsam.Pose2) -> FloatArray:
    return se2(float(p.x()), float(p.y()), float(p.theta()))


class PlanarSmoother:
    """The GTSAM back end: a fixed-lag smoother over per-frame planar increments ``D_k``.

    Parameters
    ----------
    config : VisualOdometryConfig
        Uses ``prior``, ``lag``, ``huber_k``, ``min_sigma_*``, ``rebase_every``.
    """

    def __init__(self, config: VisualOdometryConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Start a new chain of increments."""
        import gtsam

        self.smoother = gtsam.IncrementalFixedLagSmoother(self.config.lag, gtsam.ISAM2Params())
        self._k = -1
        self._prev_dt = 0.0
        self._last_stamp = 0.0
        self._last_D = gtsam.Pose2()
        self._last_cov = np.zeros((3, 3))
        self._since_rebase = 0

    def _rebase(self) -> None:
        """Re-seed a fresh smoother with the latest increment and its marginal (bounds iSAM2's slot table)."""
        import gtsam

        key = gtsam.symbol("d", self._k)
        cov = self.smoother.marginalCovariance(key)
        D = self.smoother.calculateEstimatePose2(key)
        self.smoother = gtsam.IncrementalFixedLagSmoother(self.config.lag, gtsam.ISAM2Params())
        g = gtsam.NonlinearFactorGraph()
        v = gtsam.Values()
        ts = gtsam.FixedLagSmootherKeyTimestampMap()
        g.add(gtsam.PriorFactorPose2(key, D, gtsam.noiseModel.Gaussian.Covariance(cov)))
        v.insert(key, D)
        ts.insert((key, self._last_stamp))  # type: ignore[no-untyped-call]
        self.smoother.update(g, v, ts)
        self._since_rebase = 0

    def predict(self, dt: float) -> tuple[FloatArray, FloatArray]:
        """The motion prior's prediction of the next increment and its covariance (x, y, yaw).

        Constant twist: ``D_k = Exp(r Log(D_{k-1}))`` (r = dt / dt_{k-1}) with covariance
        ``r^2 P_{k-1} + diag(a dt^2, a dt^2, alpha dt^2)^2`` (P_{k-1} the marginal of ``D_{k-1}``);
        before the first increment: identity with the initial speed / turn-rate sigmas.
        """
        import gtsam

        p = self.config.prior
        if self._k < 0:
            sig0 = np.array([p.sigma_speed0, p.sigma_speed0, p.sigma_turn_rate0]) * dt
            return np.eye(3), np.diag(sig0**2)
        r = dt / self._prev_dt
        D = gtsam.Pose2.Expmap(r * gtsam.Pose2.Logmap(self._last_D))
        q = np.array([p.sigma_accel, p.sigma_accel, p.sigma_angular_accel]) * dt * dt
        # C = r^2 P + Q
        return _matrix(D), r * r * self._last_cov + np.diag(q**2)

    def add(
        self,
        stamp: float,
        dt: float,
        measurement: tuple[FloatArray, FloatArray] | None,
        wheel: tuple[FloatArray, FloatArray] | None = None,
    ) -> tuple[FloatArray, FloatArray]:
        """Add the increment of one frame and return its smoothed estimate.

        Parameters
        ----------
        stamp : float
            Frame time, s.
        dt : float
            Time since the previous frame, s (> 0).
        measurement : (prev_T_curr (3, 3), covariance (3, 3)) or None
            Visual planar motion and its covariance (x, y, yaw; m, rad), None when tracking failed.
        wheel : (prev_T_curr (3, 3), covariance (3, 3)) or None
            Wheel-odometry increment over the same interval.

        Returns
        -------
        prev_T_curr : ndarray, shape (3, 3)
            Smoothed increment.
        covariance : ndarray, shape (3, 3)
            Its marginal covariance (Pose2 tangent x, y, theta, current frame).

        Raises
        ------
        RuntimeError
            From GTSAM when the system is singular (should not happen: the priors constrain every key).
        """
        import gtsam

        cfg = self.config
        p = cfg.prior
        if self._since_rebase >= cfg.rebase_every:
            self._rebase()
        key = gtsam.symbol("d", self._k + 1)
        g = gtsam.NonlinearFactorGraph()
        v = gtsam.Values()
        ts = gtsam.FixedLagSmootherKeyTimestampMap()
        if self._k < 0:
            # first increment: D_1 ~ N(identity, diag(sigma_speed0 dt, sigma_speed0 dt, sigma_turn_rate0 dt)^2)
            D_guess = gtsam.Pose2()
            sig0 = np.array([p.sigma_speed0 * dt, p.sigma_speed0 * dt, p.sigma_turn_rate0 * dt])
            g.add(gtsam.PriorFactorPose2(key, gtsam.Pose2(), gtsam.noiseModel.Diagonal.Sigmas(sig0)))
        else:
            r = dt / self._prev_dt
            # constant twist: D_k = Exp(r Log(D_{k-1}))  =>  D_{k-1}^-1 D_k = Exp((r - 1) Log(D_{k-1}))
            between = gtsam.Pose2.Expmap((r - 1.0) * gtsam.Pose2.Logmap(self._last_D))
            D_guess = self._last_D.compose(between)
            # change of an increment under acceleration a over dt: sigma = a dt^2
            sig_cv = np.array([p.sigma_accel, p.sigma_accel, p.sigma_angular_accel]) * dt * dt
            g.add(
                gtsam.BetweenFactorPose2(
                    gtsam.symbol("d", self._k), key, between, gtsam.noiseModel.Diagonal.Sigmas(sig_cv)
                )
            )
        # non-holonomic: Log(D_k)_y = v_lateral dt ~ N(0, (sigma_lateral dt)^2)
        sig_nh = np.array([_BIG_SIGMA, p.sigma_lateral * dt, _BIG_SIGMA])
        g.add(gtsam.PriorFactorPose2(key, gtsam.Pose2(), gtsam.noiseModel.Diagonal.Sigmas(sig_nh)))
        if measurement is not None:
            z_T, z_C = measurement
            C = z_C + np.diag([cfg.min_sigma_xy**2, cfg.min_sigma_xy**2, cfg.min_sigma_yaw**2])
            noise = gtsam.noiseModel.Robust.Create(
                gtsam.noiseModel.mEstimator.Huber.Create(cfg.huber_k), gtsam.noiseModel.Gaussian.Covariance(C)
            )
            g.add(gtsam.PriorFactorPose2(key, _pose2(z_T), noise))
        if wheel is not None:
            w_T, w_C = wheel
            g.add(gtsam.PriorFactorPose2(key, _pose2(w_T), gtsam.noiseModel.Gaussian.Covariance(w_C)))
        v.insert(key, D_guess)
        ts.insert((key, stamp))  # type: ignore[no-untyped-call]
        self.smoother.update(g, v, ts)
        D = self.smoother.calculateEstimatePose2(key)
        cov = np.asarray(self.smoother.marginalCovariance(key), dtype=np.float64)
        self._k += 1
        self._since_rebase += 1
        self._last_D = D
        self._last_cov = cov
        self._prev_dt = dt
        self._last_stamp = stamp
        return _matrix(D), cov

    @property
    def graph_size(self) -> tuple[int, int]:
        """(non-null factors, variables) currently in the smoother; bounded by the lag."""
        fg = self.smoother.getFactors()
        n = sum(1 for i in range(fg.size()) if fg.at(i) is not None)
        return n, int(self.smoother.calculateEstimate().size())


class VisualOdometry:
    """Motion source: floor-feature planar VO smoothed by a GTSAM fixed-lag smoother.

    Parameters
    ----------
    config : VisualOdometryConfig
    camera : PinholeCamera
    mounting : Mounting
        The floor homography needs the camera height and tilt.
    """

    name = "vo"

    def __init__(self, config: VisualOdometryConfig, camera: PinholeCamera, mounting: Mounting) -> None:
        self.config = config
        self.camera = camera
        self.base_T_cam = mounting.base_T_cam
        self.mask = floor_mask(camera, self.base_T_cam, config.floor.horizon_margin, config.floor.max_range)
        self.front = make_front_end(config)
        self.back = PlanarSmoother(config)
        self._wheel_t: list[float] = []
        self._wheel_T: list[FloatArray] = []
        self.reset()

    def reset(self) -> None:
        self.front.reset()
        self.back.reset()
        self._rng = np.random.default_rng(0)
        self._track_score: dict[int, float] = {}
        self._prev_index: int | None = None
        self._prev_stamp = 0.0
        self._odom_T_base: FloatArray = np.eye(4)

    # -- wheel odometry hook -------------------------------------------------------------------

    def push_wheel_pose(self, stamp: float, odom_T_base: FloatArray) -> None:
        """Hook for wheel odometry: a planar wheel pose (3, 3) at ``stamp`` (s), in the wheel's odom frame.

        Poses must arrive in time order (older or repeated stamps are ignored); a frame whose
        stamp and whose previous frame's stamp both lie inside the pushed poses gets a
        wheel-odometry factor on its increment (``wheel_sigma_*``).
        """
        if self._wheel_t and stamp <= self._wheel_t[-1]:
            return
        self._wheel_t.append(float(stamp))
        self._wheel_T.append(np.asarray(odom_T_base, dtype=np.float64))
        if len(self._wheel_t) > 2000:
            del self._wheel_t[:1000], self._wheel_T[:1000]

    def _wheel_at(self, t: float) -> FloatArray | None:
        i = bisect.bisect_left(self._wheel_t, t)
        if i < len(self._wheel_t) and abs(self._wheel_t[i] - t) < 1e-9:
            return self._wheel_T[i]
        if i == 0 or i >= len(self._wheel_t):
            return None
        t0, t1 = self._wheel_t[i - 1], self._wheel_t[i]
        x0, y0, a0 = se2_params(self._wheel_T[i - 1])
        x1, y1, a1 = se2_params(self._wheel_T[i])
        s = (t - t0) / (t1 - t0)
        da = float(np.arctan2(np.sin(a1 - a0), np.cos(a1 - a0)))
        # linear interpolation of x, y and heading: q(s) = q0 + s (q1 - q0)
        return se2(x0 + s * (x1 - x0), y0 + s * (y1 - y0), a0 + s * da)

    def _wheel_increment(self, t0: float, t1: float) -> tuple[FloatArray, FloatArray] | None:
        if not self._wheel_t:
            return None
        W0, W1 = self._wheel_at(t0), self._wheel_at(t1)
        if W0 is None or W1 is None:
            return None
        c = self.config
        # wheel increment prev_T_curr = W(t0)^-1 W(t1)
        return np.linalg.inv(W0) @ W1, np.diag([c.wheel_sigma_xy**2, c.wheel_sigma_xy**2, c.wheel_sigma_yaw**2])

    # -- per frame ---------------------------------------------------------------------------

    def _update_track_scores(
        self, ids: NDArray[np.int64], score: FloatArray, inliers: NDArray[np.bool_] | None
    ) -> None:
        """Floor log-odds per track: +1 when a floor inlier, -1 when not (clamped); tracks not seen are dropped."""
        if inliers is None:  # no trusted fit: keep the scores of the surviving tracks unchanged
            new = score
        else:
            m = self.config.track_score_max
            # s <- clip(s + (+1 if inlier else -1), -m, m)
            new = np.clip(score + np.where(inliers, 1.0, -1.0), -m, m)
        self._track_score = {int(i): float(v) for i, v in zip(ids, new, strict=True)}

    def _restart(self, frame: Frame) -> MotionEstimate:
        self.reset()
        self.front.match(frame.gray, self.mask)
        self._prev_index = frame.index
        self._prev_stamp = frame.stamp
        return MotionEstimate(
            odom_T_base=np.eye(4),
            prev_T_curr=np.eye(4),
            covariance=np.zeros((6, 6)),
            source=self.name,
            prev_index=frame.index,
        )

    def update(self, frame: Frame) -> MotionEstimate:
        """Track floor features into this frame and smooth the motion since the previous frame.

        The first frame, and a frame more than ``max_frame_gap`` after the previous one (or
        before it), (re)start the source: identity motion with ``prev_index`` = this frame.

        Raises
        ------
        OdometryError
            With ``on_failure="raise"``, when floor tracking fails on this frame; or when
            GTSAM fails (the source then restarts on the next frame).
        """
        cfg = self.config
        if self._prev_index is None or not (0 < frame.stamp - self._prev_stamp <= cfg.max_frame_gap):
            return self._restart(frame)
        dt = frame.stamp - self._prev_stamp
        prev_uv, curr_uv = self.front.match(frame.gray, self.mask)
        if self.camera.has_distortion and len(prev_uv):
            prev_uv = self.camera.undistort_points(prev_uv)
            curr_uv = self.camera.undistort_points(curr_uv)
        prediction = self.back.predict(dt) if cfg.gate else None
        ids = getattr(self.front, "last_ids", None) if cfg.track_memory else None
        weights = None
        if ids is not None and len(ids) == len(prev_uv):
            score = np.array([self._track_score.get(int(i), 0.0) for i in ids])
            # P(floor | track history) = 1 / (1 + exp(-s)), s = floor log-odds (0 for a new track)
            weights = 1.0 / (1.0 + np.exp(-score))
        meas = planar_motion_from_floor(
            self.camera, self.base_T_cam, prev_uv, curr_uv, cfg.floor, self._rng, prediction, weights
        )
        if ids is not None and weights is not None:
            self._update_track_scores(ids, score, None if meas is None else meas.inliers)
        wheel = self._wheel_increment(self._prev_stamp, frame.stamp)
        try:
            D, cov3 = self.back.add(
                frame.stamp, dt, None if meas is None else (meas.prev_T_curr, meas.covariance), wheel
            )
        except RuntimeError as exc:  # GTSAM's IndeterminantLinearSystemException and kin
            self._prev_index = None
            raise OdometryError(self.name, frame.index, f"smoother failed ({exc}); restarting") from exc
        prev_index = self._prev_index
        self._prev_index = frame.index
        self._prev_stamp = frame.stamp
        prev_T_curr = se3_from_se2(D)
        # odom_T_curr = odom_T_prev prev_T_curr
        self._odom_T_base = self._odom_T_base @ prev_T_curr
        n_inl = 0.0 if meas is None else float(meas.inliers.sum())
        info = {"floor_matches": float(len(prev_uv)), "floor_inliers": n_inl, "wheel": float(wheel is not None)}
        if meas is None and cfg.on_failure == "raise":
            raise OdometryError(
                self.name,
                frame.index,
                f"floor tracking failed ({len(prev_uv)} matches, need {cfg.floor.min_inliers} inliers)",
            )
        return MotionEstimate(
            odom_T_base=self._odom_T_base.copy(),
            prev_T_curr=prev_T_curr,
            covariance=planar_covariance_ros(cov3),
            source=self.name,
            metric=True,
            valid=meas is not None,
            info=info,
            prev_index=prev_index,
        )


__all__ = ["MotionPriorParams", "PlanarSmoother", "VisualOdometry", "VisualOdometryConfig"]
