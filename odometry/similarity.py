"""The paper's image similarity transform (section VI-A): RANSAC rotation + uniform scale + shift.

1000 iterations at most, 1.25 px inlier distance, 99 % confidence (``cv2.estimateAffinePartial2D``),
giving ``image_T_previmage`` (3, 3), which maps previous-frame pixels to current-frame pixels.
The similarity has no metric scale (see :mod:`monohazard.odometry.floor_motion`).
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def similarity_transform(
    prev_uv: FloatArray, curr_uv: FloatArray, threshold: float, iterations: int, confidence: float
) -> tuple[FloatArray, BoolArray] | None:
    """RANSAC similarity (rotation, uniform scale, shift) mapping previous to current pixels.

    Parameters
    ----------
    prev_uv, curr_uv : ndarray, shape (N, 2)
        Matched pixels, N >= 2.
    threshold : float
        Inlier distance, px.
    iterations : int
    confidence : float

    Returns
    -------
    (image_T_previmage, inliers) or None
        ``image_T_previmage`` (3, 3) with ``[u v 1]_curr ~ image_T_previmage @ [u v 1]_prev``;
        inlier mask (N,). None when no transform was found.
    """
    if len(prev_uv) < 2:
        return None
    A, inl = cv2.estimateAffinePartial2D(
        prev_uv.astype(np.float32),
        curr_uv.astype(np.float32),
        method=cv2.RANSAC,
        ransacReprojThreshold=threshold,
        maxIters=iterations,
        confidence=confidence,
        refineIters=10,
    )
    if A is None or inl is None:
        return None
    T = np.eye(3)
    T[:2] = A
    return T, inl.ravel().astype(bool)


def similarity_params(image_T_previmage: FloatArray) -> tuple[float, float, float, float]:
    """(scale, rotation rad, shift u px, shift v px) of a (3, 3) similarity."""
    a, b = image_T_previmage[0, 0], image_T_previmage[1, 0]
    scale, angle = float(np.hypot(a, b)), float(np.arctan2(b, a))
    return scale, angle, float(image_T_previmage[0, 2]), float(image_T_previmage[1, 2])


__all__ = ["similarity_params", "similarity_transform"]
