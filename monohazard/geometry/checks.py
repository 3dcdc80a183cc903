"""Validators in the style of pytransform3d's ``check_*``: "expected X, got Y"."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from monohazard.errors import GeometryError

FloatArray = NDArray[np.float64]


def check_transform(A2B: ArrayLike, name: str = "transform", tol: float = 1e-6) -> FloatArray:
    """Return ``A2B`` as a float64 (4, 4) rigid transform or raise :class:`GeometryError`.

    Parameters
    ----------
    A2B : array-like, shape (4, 4)
        Homogeneous transform mapping points in frame A to frame B.
    name : str
        Name used in the error message (e.g. ``"base_T_cam"``).
    tol : float
        Tolerance on orthonormality of the rotation block.
    """
    T = np.asarray(A2B, dtype=np.float64)
    if T.shape != (4, 4):
        raise GeometryError(f"{name}: expected shape (4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise GeometryError(f"{name}: expected finite values, got NaN or inf")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol):
        raise GeometryError(f"{name}: expected last row [0, 0, 0, 1], got {T[3].tolist()}")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=tol) or np.linalg.det(R) < 0:
        raise GeometryError(f"{name}: expected a proper rotation block, got det={np.linalg.det(R):.6f}")
    return T


def check_points(points: ArrayLike, dim: int = 3, name: str = "points") -> FloatArray:
    """Return ``points`` as a float64 (N, dim) array or raise :class:`GeometryError`."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != dim:
        raise GeometryError(f"{name}: expected shape (N, {dim}), got {P.shape}")
    return P


def check_covariance(cov: ArrayLike, dim: int, name: str = "covariance") -> FloatArray:
    """Return ``cov`` as a symmetric positive semi-definite (dim, dim) float64 array."""
    C = np.asarray(cov, dtype=np.float64)
    if C.shape != (dim, dim):
        raise GeometryError(f"{name}: expected shape ({dim}, {dim}), got {C.shape}")
    if not np.all(np.isfinite(C)):
        raise GeometryError(f"{name}: expected finite values, got NaN or inf")
    if not np.allclose(C, C.T, atol=1e-9 * max(1.0, float(np.abs(C).max()))):
        raise GeometryError(f"{name}: expected a symmetric matrix")
    if np.linalg.eigvalsh(0.5 * (C + C.T)).min() < -1e-9 * max(1.0, float(np.abs(C).max())):
        raise GeometryError(f"{name}: expected positive semi-definite, got a negative eigenvalue")
    return C
