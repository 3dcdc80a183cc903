"""Write a TUM-style test folder as a ROS 1 bag, ROS 2 db3 or ROS 2 MCAP with rosbags.

Topics: /camera/image_raw (Image bgr8 / rgb8 / mono8 / bayer, or CompressedImage png),
/camera/camera_info, /camera/depth/image_raw (16UC1 mm), /tf_static (base_link ->
camera_optical_frame), /odom (nav_msgs/Odometry odom -> base_link, with covariance) and/or
/tf (odom -> base_link).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.io.mcap_output import build_message
from monohazard.io.ros_messages import header_fields, pose_fields
from monohazard.io.sequence import Sequence

CAMERA_FRAME = "camera_optical_frame"


def _image_fields(img: np.ndarray, stamp: float, encoding: str) -> dict[str, Any]:
    if encoding == "rgb8":
        data = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    elif encoding == "mono8":
        data = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif encoding == "bayer_rggb8":
        # sample a BGR image on an RGGB mosaic
        h, w = img.shape[:2]
        data = np.zeros((h, w), np.uint8)
        data[0::2, 0::2] = img[0::2, 0::2, 2]
        data[0::2, 1::2] = img[0::2, 1::2, 1]
        data[1::2, 0::2] = img[1::2, 0::2, 1]
        data[1::2, 1::2] = img[1::2, 1::2, 0]
    else:
        data = img
    h, w = data.shape[:2]
    step = data.strides[0]
    return {
        "header": header_fields(stamp, CAMERA_FRAME),
        "height": h,
        "width": w,
        "encoding": encoding,
        "is_bigendian": 0,
        "step": step,
        "data": np.ascontiguousarray(data).ravel(),
    }


def _camera_info_fields(cam: PinholeCamera, stamp: float) -> dict[str, Any]:
    K = cam.K.ravel()
    D = list(cam.dist) if cam.dist else [0.0] * 5
    P = np.column_stack([cam.K, np.zeros(3)]).ravel()
    R = np.eye(3).ravel()
    return {
        "header": header_fields(stamp, CAMERA_FRAME),
        "height": cam.height,
        "width": cam.width,
        "distortion_model": cam.distortion_model,
        "d": D,
        "D": D,
        "k": K,
        "K": K,
        "r": R,
        "R": R,
        "p": P,
        "P": P,
    }


def write_bag(
    folder: Path,
    out: Path,
    kind: str,
    *,
    encoding: str = "bgr8",
    depth: bool = True,
    odom: str = "topic",
    camera: PinholeCamera | None = None,
    mounting: Mounting | None = None,
    tf_static: bool = True,
) -> Path:
    """Write ``folder`` as ``kind`` (ros1, db3, mcap); returns the path to give ``monohazard run``.

    ``odom``: "topic" (nav_msgs/Odometry on /odom), "tf" (odom -> base_link on /tf) or "none".
    """
    from rosbags.typesys import Stores, get_typestore

    seq = Sequence(folder)
    cam = camera or seq.camera()
    mnt = mounting or seq.mounting()
    assert cam is not None and mnt is not None and seq.groundtruth is not None
    ros1 = kind == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.fielddefs:  # rosbags' Noetic store has no tf2_msgs
        from rosbags.typesys import get_types_from_msg

        ts.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"))
    if ros1:
        from rosbags.rosbag1 import Writer as Writer1

        writer: Any = Writer1(out)
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2

        plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
        writer = Writer2(out, version=9, storage_plugin=plugin)
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    compressed = encoding == "png"
    img_type = "sensor_msgs/msg/CompressedImage" if compressed else "sensor_msgs/msg/Image"
    with writer:
        conns = {
            "img": writer.add_connection("/camera/image_raw", img_type, typestore=ts),
            "info": writer.add_connection("/camera/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts),
        }
        if depth:
            conns["depth"] = writer.add_connection("/camera/depth/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        if tf_static or odom == "tf":
            conns["tf_static"] = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
            conns["tf"] = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        if odom == "topic":
            conns["odom"] = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)

        def put(name: str, msgtype: str, fields: dict[str, Any], stamp: float) -> None:
            msg = build_message(ts, msgtype, fields)
            writer.write(conns[name], round(stamp * 1e9), ser(msg, msgtype))

        t0 = seq.entries[0].stamp
        if tf_static:
            p = pose_fields(mnt.base_T_cam)
            put(
                "tf_static",
                "tf2_msgs/msg/TFMessage",
                {
                    "transforms": [
                        {
                            "header": header_fields(t0, "base_link"),
                            "child_frame_id": CAMERA_FRAME,
                            "transform": {"translation": p["position"], "rotation": p["orientation"]},
                        }
                    ]
                },
                t0,
            )
        cam_T_base = np.linalg.inv(mnt.base_T_cam)
        for e in seq.entries:
            frame = seq.read(e, with_depth=depth)
            s = e.stamp
            world_T_cam, ok = seq.groundtruth.at([s])
            assert ok[0]
            world_T_base = world_T_cam[0] @ cam_T_base
            if odom == "topic":
                cov = np.diag([1e-4, 1e-4, 1e-6, 1e-6, 1e-6, 1e-5]).ravel()
                put(
                    "odom",
                    "nav_msgs/msg/Odometry",
                    {
                        "header": header_fields(s, "odom"),
                        "child_frame_id": "base_link",
                        "pose": {"pose": pose_fields(world_T_base), "covariance": cov},
                    },
                    s,
                )
            elif odom == "tf":
                p = pose_fields(world_T_base)
                put(
                    "tf",
                    "tf2_msgs/msg/TFMessage",
                    {
                        "transforms": [
                            {
                                "header": header_fields(s, "odom"),
                                "child_frame_id": "base_link",
                                "transform": {"translation": p["position"], "rotation": p["orientation"]},
                            }
                        ]
                    },
                    s,
                )
            put("info", "sensor_msgs/msg/CameraInfo", _camera_info_fields(cam, s), s)
            if compressed:
                _, buf = cv2.imencode(".png", frame.image)
                put(
                    "img",
                    img_type,
                    {
                        "header": header_fields(s, CAMERA_FRAME),
                        "format": "png",
                        "data": np.asarray(buf, np.uint8).ravel(),
                    },
                    s,
                )
            else:
                put("img", img_type, _image_fields(frame.image, s, encoding), s)
            if depth and frame.depth is not None:
                mm = np.rint(frame.depth * 1000).astype(np.uint16)
                put(
                    "depth",
                    "sensor_msgs/msg/Image",
                    {
                        "header": header_fields(s, CAMERA_FRAME),
                        "height": mm.shape[0],
                        "width": mm.shape[1],
                        "encoding": "16UC1",
                        "is_bigendian": 0,
                        "step": mm.shape[1] * 2,
                        "data": mm.view(np.uint8).ravel(),
                    },
                    s,
                )
    if kind == "db3":
        return next(out.glob("*.db3"))
    if kind == "mcap":
        return next(out.glob("*.mcap"))
    return out
