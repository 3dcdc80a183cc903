"""The floor plane in odom, from the base's own smoothed attitude: heights above the real floor.

A camera on a moving wheelchair pitches and bobs (a degree and a centimetre are ordinary), and
the odometry reports it: ``odom_T_base`` is tilted against the floor from frame to frame, and the
odom frame itself is the first base pose, tilted by whatever that frame's pitch was. Heights
measured along the current base's z axis are then off by ``r sin(tilt)``: 5 cm at 3 m for one
degree, which is the drop-off tolerance.

The base stands on the floor (the mounting's height is the camera's above it) and its wobble
has no mean, so the floor is the plane through the base origin with the base's *average* up
axis as normal. :class:`FloorPlane` keeps both as exponential averages over time (time
constant ``tau``), in odom::

    alpha = 1 - exp(-dt / tau)
    n <- normalise((1 - alpha) n + alpha z_base)         z_base = odom_R_base e_z
    d <- (1 - alpha) d + alpha n . p_base                 p_base = odom_t_base

and the floor is ``{X_odom : n . X_odom = d}``. A per-frame height is the signed distance of a
point to it.

Started on the first pose alone, that pose keeps the weight ``exp(-t / tau)`` of the whole
past it stands for: its own pitch (the wobble's std is 0.2-0.7 deg on train) tilts the plane
for seconds, 1.4 cm/m at the start of train 1012, 0.8 cm/m 1.3 s later, which is where a drop
is first seen at 2.5-3.5 m. With ``equal_start`` every pose weighs its own
``w_i = exp(-(t - t_i) / tau)`` and the average is normalised by the weights' sum, which the
recursion keeps (``W`` starts at 1)::

    W <- exp(-dt / tau) W + 1,   alpha = 1 / W,   d = n . p_mean

(the mean of the poses so far while ``t << tau``, the plain average's ``alpha`` once
``W -> 1 / (1 - exp(-dt / tau))``; BENCHMARKS.md "Floor bias at range, session 8").

Vision plays no part: the plane cannot follow a sweep's own errors (a fit to the
sweep's floor readings was tried first and learnt their range-dependent bias, train split,
BENCHMARKS.md).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field

from monohazard.odometry.base import repose

FloatArray = NDArray[np.float64]


class FloorPlaneConfig(BaseModel):
    """Parameters of :class:`FloorPlane`."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    enabled: bool = Field(default=True, description="level heights by the averaged floor (False: base z is height)")
    tau: float = Field(default=1.5, gt=0, le=60, description="time constant of the attitude average (s)")
    max_gap: float = Field(default=1.0, gt=0, le=60, description="a longer pause between frames restarts it (s)")
    equal_start: bool = Field(
        default=False,
        description="weigh the first pose as one sample (alpha = 1 / sum of weights), not as the whole past",
    )


class FloorPlane:
    """The floor ``n . X = d`` in odom (see the module docstring)."""

    def __init__(self, config: FloorPlaneConfig | None = None) -> None:
        self.config = config or FloorPlaneConfig()
        self.reset()

    def reset(self) -> None:
        """Forget the average: the next pose defines the floor alone."""
        self.n: FloatArray | None = None
        self.d = 0.0
        self.stamp: float | None = None
        self._last_T: FloatArray | None = None  # the last tracked base pose (repose)
        self._p_mean: FloatArray = np.zeros(3)  # the base positions' average, same alpha (repose)
        self._w = 1.0  # sum of the poses' weights exp(-(t - t_i) / tau) (equal_start)

    def track(self, odom_T_base: FloatArray, stamp: float) -> None:
        """Fold one frame's base pose (4, 4) at ``stamp`` (s) into the average."""
        P = np.asarray(odom_T_base, np.float64)
        z_base = P[:3, 2]
        p = P[:3, 3]
        gap = None if self.stamp is None else stamp - self.stamp
        if self.n is None or gap is None or not 0.0 <= gap <= self.config.max_gap:
            self.n = z_base / np.linalg.norm(z_base)
            self.d = float(self.n @ p)
            self._p_mean = p.copy()
            self._w = 1.0
        else:
            # alpha = 1 - exp(-dt / tau); n <- normalise((1 - alpha) n + alpha z_base); d <- (1 - alpha) d + alpha n . p
            decay = float(np.exp(-gap / self.config.tau))
            alpha = 1.0 - decay
            if self.config.equal_start:
                # W <- exp(-dt / tau) W + 1;  alpha = 1 / W
                self._w = decay * self._w + 1.0
                alpha = 1.0 / self._w
            n = (1.0 - alpha) * self.n + alpha * z_base
            self.n = n / np.linalg.norm(n)
            self.d = (1.0 - alpha) * self.d + alpha * float(self.n @ p)
            # the averaged base position (repose's pivot): p_mean <- (1 - alpha) p_mean + alpha p
            self._p_mean = (1.0 - alpha) * self._p_mean + alpha * p
            if self.config.equal_start:
                # the plane through the averaged base position with the averaged normal: d = n . p_mean
                # (the recursion above mixes the offsets of the early, fast-turning normals)
                self.d = float(self.n @ self._p_mean)
        self.stamp = stamp
        self._last_T = P.copy()

    def repose(self, base_T_reposed: FloatArray) -> None:
        """Move the plane with a history correction of the poses it averaged (``MotionEstimate.base_T_reposed``).

        The correction ``C = [C_R | c]`` acts in each earlier base frame: their up axes turn by ``C_R`` and their
        origins move by ``R_k c``. The plane takes the rotation as seen from the last tracked pose ``P = [R | t]``,
        ``n' = R C_R R^T n``, and keeps passing through the averaged base position moved by ``R c``:
        ``d' = n' . (p_mean + R c) + (d - n . p_mean)``. Exact for poses that share P's heading (a straight
        drive); a turn of ``a`` rad inside the average's time constant leaves the normal off by ~``|C_R angle| a``.
        """
        if self.n is None or self._last_T is None:
            return
        C = np.asarray(base_T_reposed, np.float64)
        R = self._last_T[:3, :3]
        rest = self.d - float(self.n @ self._p_mean)
        # n' = R C_R R^T n ;  p_mean' = p_mean + R c ;  d' = n' . p_mean' + (d - n . p_mean)
        n = R @ C[:3, :3] @ R.T @ self.n
        self.n = n / np.linalg.norm(n)
        self._p_mean = self._p_mean + R @ C[:3, 3]
        self.d = float(self.n @ self._p_mean) + rest
        self._last_T = repose(self._last_T, C)

    def in_base(self, odom_T_base: FloatArray) -> tuple[FloatArray, float]:
        """The floor in the base frame: unit normal ``m`` (3,) and offset ``d_b``, ``m . X_base = d_b``.

        ``X_o = R X_b + t`` in ``n . X_o = d`` gives ``(R^T n) . X_b = d - n . t``. Before any
        pose, or when disabled, the base's own ``z = 0`` plane.
        """
        if not self.config.enabled or self.n is None:
            return np.array([0.0, 0.0, 1.0]), 0.0
        P = np.asarray(odom_T_base, np.float64)
        R, t = P[:3, :3], P[:3, 3]
        return R.T @ self.n, float(self.d - self.n @ t)
