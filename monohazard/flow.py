"""Sparse optical flow shared by the cues and the odometry: pyramidal Lucas-Kanade with an
optional forward-backward check."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray


def track_lk(
    src: NDArray[np.uint8],
    dst: NDArray[np.uint8],
    points: NDArray[np.floating],
    *,
    win_size: int,
    max_level: int,
    iterations: int = 20,
    epsilon: float = 0.03,
    min_eig: float = 1e-4,
    fb_max_error: float | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
    """Track points from image ``src`` into image ``dst``.

    Parameters
    ----------
    src, dst : ndarray, shape (H, W), uint8
        Grey images.
    points : ndarray, shape (N, 2) or (N, 1, 2)
        Pixel positions (u, v) in ``src``.
    win_size, max_level, iterations, epsilon, min_eig
        OpenCV ``calcOpticalFlowPyrLK`` settings (window side in px, pyramid levels above the
        base, termination by iterations or by a step below ``epsilon`` px, eigenvalue floor).
    fb_max_error : float, optional
        When given, each point is tracked back from ``dst`` into ``src`` and kept only when
        ``|u - LK^-1(LK(u))| < fb_max_error`` (px).

    Returns
    -------
    tracked : ndarray, shape (N, 2), float32
        Positions in ``dst`` (meaningless where not ``ok``).
    ok : ndarray of bool, shape (N,)
    """
    p0 = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 1, 2)
    if len(p0) == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, bool)
    win = (win_size, win_size)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, iterations, epsilon)
    p1, st, _ = cv2.calcOpticalFlowPyrLK(
        src, dst, p0, None, winSize=win, maxLevel=max_level, criteria=crit, minEigThreshold=min_eig
    )
    ok = np.asarray(st).reshape(-1) == 1
    p1 = np.asarray(p1, dtype=np.float32)
    if fb_max_error is not None:
        # back-track only the points the forward pass kept (LK treats every point on its own)
        fwd = np.flatnonzero(ok)
        if len(fwd):
            p0r, st2, _ = cv2.calcOpticalFlowPyrLK(
                dst, src, p1[fwd], None, winSize=win, maxLevel=max_level, criteria=crit, minEigThreshold=min_eig
            )
            # forward-backward error |u - LK^-1(LK(u))|
            fb = np.linalg.norm((p0[fwd] - np.asarray(p0r, np.float32)).reshape(-1, 2), axis=1)
            ok[fwd] = (np.asarray(st2).reshape(-1) == 1) & (fb < fb_max_error)
    return np.asarray(p1, np.float32).reshape(-1, 2), np.asarray(ok, dtype=bool)
