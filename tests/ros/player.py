"""Test player: publishes a sequence folder frame by frame to a live hazard node, records its grids.

Run as ``python3 -m tests.ros.player --seq DIR --out FILE.npz`` with ROS_MASTER_URI set.
Lockstep: each frame (camera_info, odom, image, in that order, one stamp) is published only
after the node has published the three grids of the previous one, so that no frame is
dropped and the run is comparable cell for cell with an offline run. Exit 0 when every
frame's three grids arrived, 2 on a timeout (naming the frame), 3 when the node never
connected.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import invert, to_tum
from monohazard.io.sequence import Sequence
from monohazard.ros.ros1 import LAYERS, import_rospy


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seq", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--pose-via", choices=["odom", "tf"], default="odom")
    ap.add_argument("--frame-timeout", type=float, default=20.0)
    ap.add_argument("--connect-timeout", type=float, default=30.0)
    args = ap.parse_args(argv)

    rospy = import_rospy()
    from geometry_msgs.msg import TransformStamped
    from nav_msgs.msg import OccupancyGrid, Odometry
    from sensor_msgs.msg import CameraInfo, Image
    from tf2_msgs.msg import TFMessage

    rospy.init_node("hazard_player", anonymous=True, disable_signals=True)
    seq = Sequence(args.seq)
    camera = seq.camera()
    mounting: Mounting | None = seq.mounting()
    assert camera is not None and mounting is not None
    got: dict[str, dict[int, Any]] = {layer: {} for layer in LAYERS}
    cond = threading.Condition()

    def on_grid(layer: str) -> Any:
        def cb(msg: Any) -> None:
            with cond:
                got[layer][int(msg.header.stamp.to_nsec())] = msg
                cond.notify_all()

        return cb

    subs = [rospy.Subscriber(f"/hazards/{layer}", OccupancyGrid, on_grid(layer), queue_size=100) for layer in LAYERS]
    pub_img = rospy.Publisher("/camera/image_raw", Image, queue_size=10)
    pub_info = rospy.Publisher("/camera/camera_info", CameraInfo, queue_size=10)
    pub_odom = (
        rospy.Publisher("/odom", Odometry, queue_size=10)
        if args.pose_via == "odom"
        else rospy.Publisher("/tf", TFMessage, queue_size=10)
    )
    deadline = time.monotonic() + args.connect_timeout
    while any(p.get_num_connections() < 1 for p in (pub_img, pub_info, pub_odom)) or any(
        s.get_num_connections() < 1 for s in subs
    ):
        if time.monotonic() > deadline:
            print("player: the hazard node never connected", file=sys.stderr)
            return 3
        time.sleep(0.05)

    def info_msg(stamp: Any) -> Any:
        m = CameraInfo()
        m.header.stamp, m.header.frame_id = stamp, "camera_optical_frame"
        m.width, m.height = camera.width, camera.height
        m.distortion_model = "plumb_bob"
        m.D = list(camera.dist) or [0.0] * 5
        m.K = [float(v) for v in camera.K.ravel()]
        m.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        m.P = [float(v) for v in np.column_stack([camera.K, np.zeros(3)]).ravel()]
        return m

    # camera_info first, alone: the node drops images until it has the intrinsics
    pub_info.publish(info_msg(rospy.Time(0)))
    time.sleep(0.5)
    world_T_odom = None
    stamps: list[int] = []
    for entry in seq.entries:
        frame = seq.read(entry)
        assert frame.world_T_cam is not None
        world_T_base = frame.world_T_cam @ mounting.cam_T_base
        if world_T_odom is None:
            world_T_odom = world_T_base  # wheel odometry starts at zero where the robot starts
        odom_T_base = invert(world_T_odom) @ world_T_base
        ns = round(entry.stamp * 1e9)
        stamp = rospy.Time(ns // 1_000_000_000, ns % 1_000_000_000)
        stamps.append(ns)
        pub_info.publish(info_msg(stamp))
        tx, ty, tz, qx, qy, qz, qw = to_tum(odom_T_base)
        if args.pose_via == "odom":
            od = Odometry()
            od.header.stamp, od.header.frame_id, od.child_frame_id = stamp, "odom", "base_link"
            p, q = od.pose.pose.position, od.pose.pose.orientation
            p.x, p.y, p.z, q.x, q.y, q.z, q.w = tx, ty, tz, qx, qy, qz, qw
            pub_odom.publish(od)
        else:
            # a tf message with an unrelated edge first: the node must pick odom -> base_link
            other = TransformStamped()
            other.header.stamp, other.header.frame_id, other.child_frame_id = stamp, "base_link", "camera_link"
            other.transform.rotation.w = 1.0
            tr = TransformStamped()
            tr.header.stamp, tr.header.frame_id, tr.child_frame_id = stamp, "odom", "base_link"
            t, q = tr.transform.translation, tr.transform.rotation
            t.x, t.y, t.z, q.x, q.y, q.z, q.w = tx, ty, tz, qx, qy, qz, qw
            pub_odom.publish(TFMessage(transforms=[other, tr]))
        img = Image()
        img.header.stamp, img.header.frame_id = stamp, "camera_optical_frame"
        img.height, img.width = frame.image.shape[:2]
        img.encoding, img.is_bigendian, img.step = "bgr8", 0, frame.image.shape[1] * 3
        img.data = frame.image.tobytes()
        pub_img.publish(img)
        with cond:
            ok = cond.wait_for(lambda ns=ns: all(ns in got[layer] for layer in LAYERS), timeout=args.frame_timeout)
        if not ok:
            print(f"player: frame {entry.index} (stamp {ns} ns): grids did not arrive", file=sys.stderr)
            return 2
    out: dict[str, Any] = {"stamps": np.array(stamps, np.int64)}
    for layer in LAYERS:
        msgs = [got[layer][ns] for ns in stamps]
        out[f"{layer}_data"] = np.array(
            [np.asarray(m.data, np.int8).reshape(m.info.height, m.info.width) for m in msgs]
        )
        out[f"{layer}_origin"] = np.array([[m.info.origin.position.x, m.info.origin.position.y] for m in msgs])
        out[f"{layer}_resolution"] = np.array([m.info.resolution for m in msgs])
        out[f"{layer}_frame_id"] = np.array([m.header.frame_id for m in msgs])
        out[f"{layer}_orientation_w"] = np.array([m.info.origin.orientation.w for m in msgs])
    np.savez(args.out, **out)
    rospy.signal_shutdown("done")
    return 0


if __name__ == "__main__":
    sys.exit(main())
