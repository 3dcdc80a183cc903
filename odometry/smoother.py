"""The GTSAM back end of the visual odometry: a fixed-lag smoother over per-frame planar increments.

The graph holds the increments ``D_k = prev_T_curr`` (``gtsam.Pose2``, base frame, x forward,
y left), not the poses, so it stays bounded; the factors (visual measurement, non-holonomic and
constant-velocity wheelchair priors, optional wheel odometry) are described in
:mod:`monohazard.odometry.visual`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.geometry.transforms import se2, se2_params

if TYPE_CHECKING:  # GTSAM (~70 ms to import) is loaded only when a VO source is built
    import gtsam

    from monohazard.odometry.visual import VisualOdometryConfig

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
            if measurement is not None:
                # start at the measurement (the Huber weight is computed at the linearisation point) and keep the
                # vague initial prior from contradicting it: sigma_0 >= 3 |z| per component
                D_guess = _pose2(measurement[0])
                sig0 = np.maximum(sig0, 3.0 * np.abs(np.array(se2_params(measurement[0]))))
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
    def has_increments(self) -> bool:
        """At least one increment was added since the last reset."""
        return self._k >= 0

    @property
    def graph_size(self) -> tuple[int, int]:
        """(non-null factors, variables) currently in the smoother; bounded by the lag."""
        fg = self.smoother.getFactors()
        n = sum(1 for i in range(fg.size()) if fg.at(i) is not None)
        return n, int(self.smoother.calculateEstimate().size())


__all__ = ["MotionPriorParams", "PlanarSmoother"]
