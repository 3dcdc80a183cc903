"""ROS message fields of monohazard's outputs, as plain nested dicts (no ROS import).

Each function returns the fields of one message, named as in the ROS 2 ``.msg`` files
(``builtin_interfaces/Time`` is ``{"sec", "nanosec"}``; a ROS 1 front end maps
``nanosec`` to ``nsecs`` and ``sec`` to ``secs``). Arrays stay numpy arrays. The MCAP
writer (:mod:`monohazard.io.mcap_output`) turns them into rosbags messages; a rospy /
rclpy node fills its message objects from the same dicts, so every output shares one
definition of the values (:func:`monohazard.costmap.layer_occupancies`).

Conventions: grids are in ``frame_id`` (default ``odom``), row-major with row 0 at the
lowest y (``nav_msgs/OccupancyGrid``), ``info.origin`` the lower-left corner of cell
[0, 0], no rotation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

HAZARD_TOPICS = {"dropoff": "/hazards/dropoff", "overhang": "/hazards/overhang", "costmap": "/hazards/costmap"}
PATH_TOPIC = "/hazards/path"
OVERLAY_TOPIC = "/hazards/overlay/compressed"
TF_TOPIC = "/tf"

OCCUPANCY_GRID = "nav_msgs/msg/OccupancyGrid"
PATH = "nav_msgs/msg/Path"
COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"

Fields = dict[str, Any]


def time_fields(stamp: float) -> Fields:
    """``builtin_interfaces/Time`` of a stamp in seconds (>= 0)."""
    ns = round(float(stamp) * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def header_fields(stamp: float, frame_id: str) -> Fields:
    return {"stamp": time_fields(stamp), "frame_id": frame_id}


def pose_fields(A_T_B: ArrayLike) -> Fields:
    """``geometry_msgs/Pose`` of a (4, 4) transform (quaternion x, y, z, w)."""
    from scipy.spatial.transform import Rotation

    T = np.asarray(A_T_B, dtype=np.float64)
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    return {
        "position": {"x": float(T[0, 3]), "y": float(T[1, 3]), "z": float(T[2, 3])},
        "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]), "w": float(q[3])},
    }


def occupancy_grid_fields(
    occupancy: NDArray[np.int8],
    resolution: float,
    origin_xy: tuple[float, float],
    stamp: float,
    frame_id: str = "odom",
) -> Fields:
    """``nav_msgs/OccupancyGrid`` of an int8 grid (rows, cols) of values -1, 0..100."""
    occ = np.ascontiguousarray(occupancy, dtype=np.int8)
    rows, cols = occ.shape
    origin = np.eye(4)
    origin[0, 3], origin[1, 3] = float(origin_xy[0]), float(origin_xy[1])
    return {
        "header": header_fields(stamp, frame_id),
        "info": {
            "map_load_time": time_fields(stamp),
            "resolution": float(resolution),
            "width": int(cols),
            "height": int(rows),
            "origin": pose_fields(origin),
        },
        "data": occ.ravel(),
    }


def hazard_grid_fields(
    occupancies: Mapping[str, NDArray[np.int8]],
    resolution: float,
    origin_xy: tuple[float, float],
    stamp: float,
    frame_id: str = "odom",
) -> dict[str, Fields]:
    """Topic -> OccupancyGrid fields for ``dropoff``, ``overhang``, ``costmap`` (see :data:`HAZARD_TOPICS`)."""
    return {
        HAZARD_TOPICS[name]: occupancy_grid_fields(occ, resolution, origin_xy, stamp, frame_id)
        for name, occ in occupancies.items()
        if name in HAZARD_TOPICS
    }


def path_fields(stamps: Sequence[float], odom_T_bases: Sequence[ArrayLike], frame_id: str = "odom") -> Fields:
    """``nav_msgs/Path`` of the base poses so far (header stamp: the last pose's)."""
    last = float(stamps[-1]) if len(stamps) else 0.0
    return {
        "header": header_fields(last, frame_id),
        "poses": [
            {"header": header_fields(float(s), frame_id), "pose": pose_fields(T)}
            for s, T in zip(stamps, odom_T_bases, strict=True)
        ],
    }


def transform_fields(parent_T_child: ArrayLike, stamp: float, parent: str, child: str) -> Fields:
    """``tf2_msgs/TFMessage`` with one ``geometry_msgs/TransformStamped``."""
    p = pose_fields(parent_T_child)
    return {
        "transforms": [
            {
                "header": header_fields(stamp, parent),
                "child_frame_id": child,
                "transform": {"translation": p["position"], "rotation": p["orientation"]},
            }
        ]
    }


def compressed_image_fields(bgr: NDArray[np.uint8], stamp: float, frame_id: str, fmt: str = "jpeg") -> Fields:
    """``sensor_msgs/CompressedImage`` of a BGR image (``fmt``: jpeg or png)."""
    ext = ".png" if fmt == "png" else ".jpg"
    ok, buf = cv2.imencode(ext, bgr)
    if not ok:
        raise ValueError(f"cannot encode a {bgr.shape} image as {fmt}")
    return {"header": header_fields(stamp, frame_id), "format": fmt, "data": np.asarray(buf, np.uint8).ravel()}
