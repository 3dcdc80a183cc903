"""One camera frame as it enters the pipeline."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Frame:
    """A camera frame.

    Attributes
    ----------
    index : int
        Position in the input sequence (0-based); used in error messages.
    stamp : float
        Capture time, seconds.
    image : ndarray, shape (H, W, 3), uint8
        Colour image, BGR (OpenCV order).
    gray : ndarray, shape (H, W), uint8
        Grey-scale image.
    depth : ndarray, shape (H, W), float32, optional
        Metric depth along the optical axis in metres, 0 or NaN where unknown. Only the
        depth-oracle cue reads it.
    world_T_cam : ndarray, shape (4, 4), optional
        External pose of the camera (SLAM or ground truth) in some fixed world frame.
    source : str
        Where the frame came from (file path), for error messages.
    pose_covariance : ndarray, shape (6, 6), optional
        Covariance of the external base pose (``nav_msgs/Odometry.pose.covariance``: x, y, z,
        roll, pitch, yaw; m^2, rad^2) when the input carries one.
    """

    index: int
    stamp: float
    image: NDArray[np.uint8]
    gray: NDArray[np.uint8]
    depth: NDArray[np.float32] | None = None
    world_T_cam: NDArray[np.float64] | None = None
    source: str = ""
    pose_covariance: NDArray[np.float64] | None = None
