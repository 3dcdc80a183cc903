"""SE(3) and SE(2) helpers with explicit frame names.

Convention: a variable ``A_T_B`` is a (4, 4) homogeneous transform that maps the
coordinates of a point expressed in frame ``B`` into frame ``A``::

    p_A = A_T_B @ p_B          (homogeneous, shape (4,))
    A_T_C = A_T_B @ B_T_C      (composition chains frame names)

This is the ROS tf reading of ``T_A_B`` ("pose of B in A"); pytransform3d would call it
``B2A``. Planar poses (x, y, yaw) use the same convention with (3, 3) matrices.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation, Slerp

from monohazard.errors import GeometryError
from monohazard.geometry.checks import check_points, check_transform

FloatArray = NDArray[np.float64]


def make_transform(R: ArrayLike, t: ArrayLike) -> FloatArray:
    """Build ``A_T_B`` from rotation ``A_R_B`` (3, 3) and translation ``A_t_B`` (3,) in metres."""
    T = np.eye(4)
    T[:3, :3] = np.asarray(R, dtype=np.float64)
    T[:3, 3] = np.asarray(t, dtype=np.float64).reshape(3)
    return T


def invert(A_T_B: ArrayLike) -> FloatArray:
    """Return ``B_T_A`` for a rigid ``A_T_B`` (4, 4), exactly (R^T, -R^T t)."""
    T = np.asarray(A_T_B, dtype=np.float64)
    R = T[:3, :3]
    t = T[:3, 3]
    return make_transform(R.T, -R.T @ t)


def apply(A_T_B: ArrayLike, points_B: ArrayLike) -> FloatArray:
    """Map points (N, 3) in frame B to frame A: p_A = R p_B + t."""
    T = np.asarray(A_T_B, dtype=np.float64)
    P = check_points(points_B)
    return P @ T[:3, :3].T + T[:3, 3]


def base_to_odom_xy(odom_T_base: ArrayLike, xy_base: ArrayLike) -> FloatArray:
    """Planar points from the base frame into odom: ``xy_odom = odom_R_base[:2, :2] xy_base + odom_t_base[:2]``.

    Parameters
    ----------
    odom_T_base : array-like, shape (4, 4) or (3, 3)
        Pose of the base in odom (SE(3), or planar SE(2)); only its planar part is used.
    xy_base : array-like, shape (N, 2)
        Points in the base frame (m), e.g. footprints on the floor.

    Returns
    -------
    ndarray, shape (N, 2)
        The same points in odom (m).
    """
    T = np.asarray(odom_T_base, dtype=np.float64)
    P = np.asarray(xy_base, dtype=np.float64).reshape(-1, 2)
    t = T[:2, 3] if T.shape == (4, 4) else T[:2, 2]
    R = T[:2, :2]
    # xy_odom = R xy_base + t, written out: much faster than a (N, 2) @ (2, 2) matmul
    return np.column_stack([R[0, 0] * P[:, 0] + R[0, 1] * P[:, 1] + t[0], R[1, 0] * P[:, 0] + R[1, 1] * P[:, 1] + t[1]])


def from_tum(tx: float, ty: float, tz: float, qx: float, qy: float, qz: float, qw: float) -> FloatArray:
    """Transform from a TUM trajectory row (translation in m, unit quaternion x y z w)."""
    q = np.array([qx, qy, qz, qw], dtype=np.float64)
    n = float(np.linalg.norm(q))
    if not np.isfinite(n) or n < 1e-9:
        raise GeometryError(f"quaternion: expected a non-zero finite quaternion, got {q.tolist()}")
    return make_transform(Rotation.from_quat(q / n).as_matrix(), [tx, ty, tz])


def to_tum(A_T_B: ArrayLike) -> tuple[float, float, float, float, float, float, float]:
    """Inverse of :func:`from_tum`: (tx, ty, tz, qx, qy, qz, qw)."""
    T = check_transform(A_T_B)
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return (float(T[0, 3]), float(T[1, 3]), float(T[2, 3]), *map(float, q))  # type: ignore[return-value]


def rot_x(angle: float) -> FloatArray:
    """Rotation matrix (3, 3) about x by ``angle`` radians (right-handed)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> FloatArray:
    """Rotation matrix (3, 3) about y by ``angle`` radians (right-handed)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> FloatArray:
    """Rotation matrix (3, 3) about z by ``angle`` radians (right-handed)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def se2(x: float, y: float, yaw: float) -> FloatArray:
    """Planar ``A_T_B`` (3, 3) for the pose (x, y in m, yaw in rad) of B in A."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def se2_params(A_T_B: ArrayLike) -> tuple[float, float, float]:
    """(x, y, yaw) of a planar (3, 3) transform."""
    T = np.asarray(A_T_B, dtype=np.float64)
    return float(T[0, 2]), float(T[1, 2]), float(np.arctan2(T[1, 0], T[0, 0]))


def se3_from_se2(A_T_B: ArrayLike) -> FloatArray:
    """Lift a planar (3, 3) transform to SE(3) with z = 0, roll = pitch = 0."""
    x, y, yaw = se2_params(A_T_B)
    return make_transform(rot_z(yaw), [x, y, 0.0])


def se2_from_se3(A_T_B: ArrayLike) -> FloatArray:
    """Project an SE(3) transform onto the floor plane: keeps x, y and the heading of B's x axis."""
    T = np.asarray(A_T_B, dtype=np.float64)
    yaw = float(np.arctan2(T[1, 0], T[0, 0]))
    return se2(float(T[0, 3]), float(T[1, 3]), yaw)


def interpolate(stamps: ArrayLike, A_T_Bs: ArrayLike, query: ArrayLike) -> FloatArray:
    """SE(3) interpolation of a trajectory at query stamps.

    Translation is interpolated linearly, rotation by slerp (the usual "decoupled" SE(3)
    interpolation used by TUM/evo tooling).

    Parameters
    ----------
    stamps : array-like, shape (N,)
        Strictly increasing times in seconds.
    A_T_Bs : array-like, shape (N, 4, 4)
        Poses at ``stamps``.
    query : array-like, shape (M,)
        Times inside ``[stamps[0], stamps[-1]]``.

    Returns
    -------
    ndarray, shape (M, 4, 4)
    """
    t = np.asarray(stamps, dtype=np.float64)
    T = np.asarray(A_T_Bs, dtype=np.float64)
    q = np.atleast_1d(np.asarray(query, dtype=np.float64))
    if t.ndim != 1 or T.shape != (t.shape[0], 4, 4):
        raise GeometryError(f"interpolate: expected stamps (N,) and poses (N, 4, 4), got {t.shape} and {T.shape}")
    if t.shape[0] < 2 or np.any(np.diff(t) <= 0):
        raise GeometryError("interpolate: expected at least two strictly increasing stamps")
    if q.min() < t[0] or q.max() > t[-1]:
        raise GeometryError(
            f"interpolate: query {q.min():.6f}..{q.max():.6f} outside trajectory {t[0]:.6f}..{t[-1]:.6f}"
        )
    slerp = Slerp(t, Rotation.from_matrix(T[:, :3, :3]))
    out = np.tile(np.eye(4), (q.shape[0], 1, 1))
    out[:, :3, :3] = slerp(q).as_matrix()
    for k in range(3):
        out[:, k, 3] = np.interp(q, t, T[:, k, 3])
    return out


def log_se3_small(A_T_B: ArrayLike) -> FloatArray:
    """Tangent vector (x, y, z, rx, ry, rz) of a transform: translation and rotation vector.

    This is the ROS covariance ordering used everywhere in monohazard (not GTSAM's,
    which puts rotation first).
    """
    T = np.asarray(A_T_B, dtype=np.float64)
    rv = Rotation.from_matrix(T[:3, :3]).as_rotvec()
    return np.concatenate([T[:3, 3], rv])
