"""Test player for the live hazard node (run with ROS_MASTER_URI set).

``python3 -m tests.ros.player MODE --out FILE ...``:

- ``lockstep --seq DIR``: publishes the folder frame by frame (camera_info, odom or tf,
  image, one stamp) and publishes the next frame only after the node has published the
  three grids of the previous one, so no frame is dropped and the run is comparable cell
  for cell with an offline run; records the grids to ``FILE`` (npz).
- ``bag --seq DIR``: writes the same messages to a ROS 1 bag ``FILE`` (for ``rosbag play``).
- ``listen``: prints ``ready`` once subscribed to the node's three grids, records every grid
  until the grids of ``--until-stamp`` (the last image's) came, saves ``FILE`` (npz).

Exit 0 on success, 2 on a timeout (naming the frame), 3 when the node never connected.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import invert, to_tum
from monohazard.io.sequence import Sequence
from monohazard.ros.ros1 import LAYERS, import_rospy

IMAGE, INFO, ODOM, TF = "/camera/image_raw", "/camera/camera_info", "/odom", "/tf"


def frame_messages(rospy: Any, seq: Sequence, pose_via: str) -> Iterator[tuple[int, list[tuple[str, Any]]]]:
    """(stamp ns, [(topic, message)]) per frame: camera_info, the pose, the bgr8 image.

    The odometry starts at zero where the robot starts (like wheel odometry), so the
    node's odom frame is the offline run's.
    """
    from geometry_msgs.msg import TransformStamped
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import CameraInfo, Image
    from tf2_msgs.msg import TFMessage

    camera = seq.camera()
    mounting: Mounting | None = seq.mounting()
    assert camera is not None and mounting is not None
    world_T_odom = None
    for entry in seq.entries:
        frame = seq.read(entry)
        assert frame.world_T_cam is not None
        world_T_base = frame.world_T_cam @ mounting.cam_T_base
        world_T_odom = world_T_base if world_T_odom is None else world_T_odom
        tx, ty, tz, qx, qy, qz, qw = to_tum(invert(world_T_odom) @ world_T_base)
        ns = round(entry.stamp * 1e9)
        stamp = rospy.Time(ns // 1_000_000_000, ns % 1_000_000_000)
        info = CameraInfo()
        info.header.stamp, info.header.frame_id = stamp, "camera_optical_frame"
        info.width, info.height = camera.width, camera.height
        info.distortion_model = "plumb_bob"
        info.D = list(camera.dist) or [0.0] * 5
        info.K = [float(v) for v in camera.K.ravel()]
        info.R = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.P = [float(v) for v in np.column_stack([camera.K, np.zeros(3)]).ravel()]
        if pose_via == "odom":
            od = Odometry()
            od.header.stamp, od.header.frame_id, od.child_frame_id = stamp, "odom", "base_link"
            p, q = od.pose.pose.position, od.pose.pose.orientation
            p.x, p.y, p.z, q.x, q.y, q.z, q.w = tx, ty, tz, qx, qy, qz, qw
            pose: tuple[str, Any] = (ODOM, od)
        else:
            # a tf message with an unrelated edge first: the node must pick odom -> base_link
            other = TransformStamped()
            other.header.stamp, other.header.frame_id, other.child_frame_id = stamp, "base_link", "camera_link"
            other.transform.rotation.w = 1.0
            tr = TransformStamped()
            tr.header.stamp, tr.header.frame_id, tr.child_frame_id = stamp, "odom", "base_link"
            t, q = tr.transform.translation, tr.transform.rotation
            t.x, t.y, t.z, q.x, q.y, q.z, q.w = tx, ty, tz, qx, qy, qz, qw
            pose = (TF, TFMessage(transforms=[other, tr]))
        img = Image()
        img.header.stamp, img.header.frame_id = stamp, "camera_optical_frame"
        img.height, img.width = frame.image.shape[:2]
        img.encoding, img.is_bigendian, img.step = "bgr8", 0, frame.image.shape[1] * 3
        img.data = frame.image.tobytes()
        yield ns, [(INFO, info), pose, (IMAGE, img)]


class GridRecorder:
    """Subscribes to the node's three grids and keeps every message by stamp."""

    def __init__(self, rospy: Any) -> None:
        from nav_msgs.msg import OccupancyGrid

        self.got: dict[str, dict[int, Any]] = {layer: {} for layer in LAYERS}
        self.cond = threading.Condition()
        self.last_arrival = 0.0
        self.subs = [
            rospy.Subscriber(f"/hazards/{layer}", OccupancyGrid, self._cb, callback_args=layer, queue_size=1000)
            for layer in LAYERS
        ]

    def _cb(self, msg: Any, layer: str) -> None:
        with self.cond:
            self.got[layer][int(msg.header.stamp.to_nsec())] = msg
            self.last_arrival = time.monotonic()
            self.cond.notify_all()

    def connected(self) -> bool:
        return all(s.get_num_connections() >= 1 for s in self.subs)

    def complete_stamps(self) -> list[int]:
        with self.cond:
            return sorted(set.intersection(*(set(self.got[layer]) for layer in LAYERS)))

    def save(self, path: Path, stamps: list[int]) -> None:
        out: dict[str, Any] = {"stamps": np.array(stamps, np.int64)}
        for layer in LAYERS:
            msgs = [self.got[layer][ns] for ns in stamps]
            out[f"{layer}_data"] = np.array(
                [np.asarray(m.data, np.int8).reshape(m.info.height, m.info.width) for m in msgs]
            )
            out[f"{layer}_origin"] = np.array([[m.info.origin.position.x, m.info.origin.position.y] for m in msgs])
            out[f"{layer}_resolution"] = np.array([m.info.resolution for m in msgs])
            out[f"{layer}_frame_id"] = np.array([m.header.frame_id for m in msgs])
            out[f"{layer}_orientation_w"] = np.array([m.info.origin.orientation.w for m in msgs])
        np.savez(path, **out)


def _wait(cond: Any, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def lockstep(rospy: Any, args: argparse.Namespace) -> int:
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import CameraInfo, Image
    from tf2_msgs.msg import TFMessage

    rec = GridRecorder(rospy)
    types = {IMAGE: Image, INFO: CameraInfo, ODOM: Odometry, TF: TFMessage}
    pubs = {
        t: rospy.Publisher(t, types[t], queue_size=10) for t in (IMAGE, INFO, ODOM if args.pose_via == "odom" else TF)
    }
    if not _wait(lambda: rec.connected() and all(p.get_num_connections() >= 1 for p in pubs.values()), args.timeout):
        print("player: the hazard node never connected", file=sys.stderr)
        return 3
    frames = list(frame_messages(rospy, Sequence(args.seq), args.pose_via))
    # camera_info first, alone: the node drops images until it has the intrinsics
    pubs[INFO].publish(frames[0][1][0][1])
    time.sleep(0.5)
    for k, (ns, msgs) in enumerate(frames):
        for topic, msg in msgs:
            pubs[topic].publish(msg)
        with rec.cond:
            ok = rec.cond.wait_for(lambda ns=ns: all(ns in rec.got[layer] for layer in LAYERS), args.frame_timeout)
        if not ok:
            print(f"player: frame {k} (stamp {ns} ns): grids did not arrive", file=sys.stderr)
            return 2
    rec.save(args.out, [ns for ns, _ in frames])
    return 0


def write_bag(rospy: Any, args: argparse.Namespace) -> int:
    import rosbag

    with rosbag.Bag(str(args.out), "w") as bag:
        for _ns, msgs in frame_messages(rospy, Sequence(args.seq), args.pose_via):
            for topic, msg in msgs:
                stamp = msg.transforms[0].header.stamp if topic == TF else msg.header.stamp
                bag.write(topic, msg, t=stamp)
    return 0


def listen(rospy: Any, args: argparse.Namespace) -> int:
    rec = GridRecorder(rospy)
    if not _wait(rec.connected, args.timeout):
        print("player: the hazard node never connected", file=sys.stderr)
        return 3
    print("ready", flush=True)
    # the newest image is never the one a full subscriber queue drops: wait for its grids
    if not _wait(lambda: args.until_stamp in rec.complete_stamps(), args.timeout):
        print(f"player: no grids for the last stamp {args.until_stamp} ns within {args.timeout} s", file=sys.stderr)
        return 2
    time.sleep(0.5)  # anything published after it would be a bug the test sees
    rec.save(args.out, rec.complete_stamps())
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("mode", choices=["lockstep", "bag", "listen"])
    ap.add_argument("--seq", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--pose-via", choices=["odom", "tf"], default="odom")
    ap.add_argument("--frame-timeout", type=float, default=20.0)
    ap.add_argument("--timeout", type=float, default=30.0, help="connecting, first grid")
    ap.add_argument("--until-stamp", type=int, default=-1, help="listen: stop once the grids of this stamp (ns) came")
    args = ap.parse_args(argv)
    rospy = import_rospy()
    if args.mode == "bag":
        return write_bag(rospy, args)
    rospy.init_node("hazard_player", anonymous=True, disable_signals=True)
    try:
        return lockstep(rospy, args) if args.mode == "lockstep" else listen(rospy, args)
    finally:
        rospy.signal_shutdown("done")


if __name__ == "__main__":
    sys.exit(main())
