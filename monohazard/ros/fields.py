"""ROS message fields <-> numpy, without importing ROS.

Front ends (rospy, rclpy) copy message attributes into these functions and copy the
returned plain values back into messages, so every conversion is tested without a ROS
installation. Field names follow the ROS message definitions
(``sensor_msgs/Image``, ``sensor_msgs/CameraInfo``, ``geometry_msgs/Pose``,
``nav_msgs/OccupancyGrid``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.costmap import layer_occupancies
from monohazard.cues.base import HAZARD_CLASSES
from monohazard.errors import GeometryError, InputError
from monohazard.geometry.camera import PinholeCamera, distortion_from_ros
from monohazard.geometry.transforms import from_tum
from monohazard.grids.rolling import HazardGrid

FloatArray = NDArray[np.float64]

# encoding -> (channels, OpenCV conversion to BGR or None when already BGR / grey)
_ENCODINGS: dict[str, tuple[int, int | None]] = {
    "mono8": (1, cv2.COLOR_GRAY2BGR),
    "8UC1": (1, cv2.COLOR_GRAY2BGR),
    "bgr8": (3, None),
    "8UC3": (3, None),
    "rgb8": (3, cv2.COLOR_RGB2BGR),
    "bgra8": (4, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, cv2.COLOR_RGBA2BGR),
}


def stamp_seconds(stamp_ns: int) -> float:
    """Seconds of an integer nanosecond stamp.

    ``ns / 1e9`` is correctly rounded, so a stamp written as ``round(t * 1e9)`` from a
    decimal time ``t`` (e.g. a TUM ``rgb.txt`` line) comes back as the same double.
    """
    return int(stamp_ns) / 1e9


def decode_image(
    encoding: str, height: int, width: int, step: int, data: bytes, source: str = "image"
) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """Decode ``sensor_msgs/Image`` fields into (BGR (H, W, 3) uint8, grey (H, W) uint8).

    The grey image is ``cv2.cvtColor(bgr, COLOR_BGR2GRAY)``, exactly what the folder reader
    computes from a decoded PNG, so a frame gives the same grey image from either input.

    Raises
    ------
    InputError
        Naming ``source`` (the topic), for an unsupported encoding or a size that does not
        match ``height * step``.
    """
    if encoding not in _ENCODINGS:
        raise InputError(source, f"image encoding {encoding!r} not supported; expected one of {sorted(_ENCODINGS)}")
    channels, conversion = _ENCODINGS[encoding]
    if height <= 0 or width <= 0 or step < width * channels:
        raise InputError(source, f"image {width}x{height} with step {step} is not a valid {encoding} image")
    if len(data) != height * step:
        raise InputError(source, f"image data has {len(data)} bytes, expected height*step = {height * step}")
    rows = np.frombuffer(data, np.uint8).reshape(height, step)[:, : width * channels]
    pix = np.ascontiguousarray(rows.reshape(height, width, channels) if channels > 1 else rows)
    bgr = pix if conversion is None else cv2.cvtColor(pix, conversion)
    gray = pix if channels == 1 else cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)
    return np.asarray(bgr, dtype=np.uint8), np.asarray(gray, dtype=np.uint8)


def transform_from_pose(
    position: Sequence[float], orientation_xyzw: Sequence[float], source: str = "pose"
) -> FloatArray:
    """``parent_T_child`` (4, 4) of a ``geometry_msgs/Pose`` or ``Transform`` (m, unit quaternion x y z w).

    Raises
    ------
    InputError
        Naming ``source`` when the quaternion is zero or a value is not finite.
    """
    vals = [float(v) for v in (*position, *orientation_xyzw)]
    if len(vals) != 7 or not all(np.isfinite(vals)):
        raise InputError(source, f"pose: expected 3 finite position and 4 finite quaternion values, got {vals}")
    try:
        return from_tum(*vals)
    except GeometryError as exc:
        raise InputError(source, str(exc)) from exc


def camera_from_info(
    width: int,
    height: int,
    K: Sequence[float],
    D: Sequence[float],
    distortion_model: str,
    source: str = "camera_info",
) -> PinholeCamera:
    """The calibrated camera of ``sensor_msgs/CameraInfo`` fields (``K`` row-major 3x3, ``D``).

    The distortion is read as the bag reader reads it (:func:`distortion_from_ros`): plumb_bob,
    rational_polynomial or equidistant; the node undistorts every frame with it. The intrinsics
    are checked (:func:`~monohazard.io.validate.check_camera`) when the core takes the camera.

    Raises
    ------
    InputError
        Naming ``source`` for a zero focal length or size (an uncalibrated camera publishes
        all-zero ``K``), an unsupported distortion model, or a coefficient count the model
        does not take.
    """
    k = [float(v) for v in K]
    if len(k) != 9:
        raise InputError(source, f"K: expected 9 numbers, got {len(k)}")
    try:
        model, dist = distortion_from_ros(distortion_model, [float(v) for v in D])
    except GeometryError as exc:
        raise InputError(source, str(exc)) from exc
    try:
        return PinholeCamera(
            fx=k[0], fy=k[4], cx=k[2], cy=k[5], width=int(width), height=int(height), dist=dist, distortion_model=model
        )
    except GeometryError as exc:
        raise InputError(source, f"{exc} (is the camera calibrated?)") from exc


@dataclass(frozen=True)
class GridFields:
    """The fields of one ``nav_msgs/OccupancyGrid``.

    Attributes
    ----------
    layer : str
        ``dropoff``, ``overhang`` or ``costmap`` (published on ``/hazards/<layer>``).
    stamp_ns : int
        ``header.stamp`` (nanoseconds): the stamp of the image the grid includes.
    frame_id : str
        ``header.frame_id`` (the odom frame).
    resolution : float
        ``info.resolution``, m per cell.
    width, height : int
        ``info.width`` (cells along x), ``info.height`` (cells along y).
    origin_xyz : tuple of float
        ``info.origin.position``: odom coordinates (m) of the corner of cell (0, 0).
    origin_xyzw : tuple of float
        ``info.origin.orientation``; always the identity (the grid is axis-aligned in odom).
    data : ndarray, shape (height * width,), int8
        Row-major, row 0 at the lowest y: -1 unknown, 0..100 occupancy.
    """

    layer: str
    stamp_ns: int
    frame_id: str
    resolution: float
    width: int
    height: int
    origin_xyz: tuple[float, float, float]
    origin_xyzw: tuple[float, float, float, float]
    data: NDArray[np.int8]

    @property
    def stamp_secs_nsecs(self) -> tuple[int, int]:
        """``header.stamp`` as (secs, nsecs) for ROS 1 / (sec, nanosec) for ROS 2."""
        return divmod(int(self.stamp_ns), 1_000_000_000)

    def array(self) -> NDArray[np.int8]:
        """``data`` as (height, width), row 0 at the lowest y."""
        return self.data.reshape(self.height, self.width)


def occupancy_layers(grid: HazardGrid, lethal_probability: float) -> dict[str, NDArray[np.int8]]:
    """OccupancyGrid values (rows, cols) int8 of each class and of the combined costmap.

    The same values ``monohazard run`` writes to ``maps/*.pgm`` (``mode: raw``); kept in
    this one function so the mapping can follow :mod:`monohazard.costmap` in one place.
    """
    layers = {h.value: (grid.logodds[h], grid.observed[h]) for h in HAZARD_CLASSES}
    return layer_occupancies(layers, lethal_probability, grid.params.free_probability, grid.params.free_margin_cells)


def grid_fields(grid: HazardGrid, lethal_probability: float, stamp_ns: int, frame_id: str) -> list[GridFields]:
    """The three OccupancyGrid messages (dropoff, overhang, costmap) of the grid's current state."""
    win = grid.window
    ox, oy = win.origin_xy
    return [
        GridFields(
            layer=name,
            stamp_ns=int(stamp_ns),
            frame_id=frame_id,
            resolution=float(win.resolution),
            width=int(win.cols),
            height=int(win.rows),
            origin_xyz=(float(ox), float(oy), 0.0),
            origin_xyzw=(0.0, 0.0, 0.0, 1.0),
            data=np.ascontiguousarray(values, dtype=np.int8).ravel(),
        )
        for name, values in occupancy_layers(grid, lethal_probability).items()
    ]
