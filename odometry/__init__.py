"""Motion sources: external (SLAM) poses, the paper's image transform, smoothed visual odometry."""

from monohazard.odometry.base import MotionEstimate, OdometrySource

__all__ = ["MotionEstimate", "OdometrySource"]
