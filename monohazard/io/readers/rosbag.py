"""ROS 1 ``.bag`` and ROS 2 ``.db3`` / ``.mcap`` / bag folders, read with rosbags (no ROS install).

What is read:

- images: ``sensor_msgs/Image`` (mono8, bgr8, rgb8, bgra8, rgba8, mono16, Bayer 8-bit) or
  ``sensor_msgs/CompressedImage`` on the image topic; stamps from ``header.stamp``
  (the bag's receive time when the header stamp is 0);
- depth (optional): 16UC1 (mm) / 32FC1 (m) Image or compressedDepth on the depth topic,
  matched to the nearest image stamp within 20 ms;
- intrinsics: the first ``sensor_msgs/CameraInfo`` on the camera_info topic;
- mounting: base_frame -> camera optical frame through ``/tf_static`` (and ``/tf``);
- external poses: ``nav_msgs/Odometry`` (pose and its covariance), or the tf pair
  odom_frame -> base_frame.

Nothing is decoded before it is needed: the first pass reads only the 8 header-stamp bytes
of each image message; frames are decoded one by one, sequentially.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from monohazard.errors import GeometryError, InputError
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera, distortion_from_ros
from monohazard.geometry.transforms import invert, make_transform
from monohazard.io.readers.base import ReaderOptions
from monohazard.io.readers.images import (
    ImageDecodeError,
    decode_compressed,
    decode_compressed_depth,
    decode_depth,
    decode_image,
)
from monohazard.io.sequence import FrameReadError
from monohazard.io.trajectory import Trajectory
from monohazard.io.validate import check_camera, check_mounting, check_stamp_list

log = logging.getLogger(__name__)

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
ODOMETRY = "nav_msgs/msg/Odometry"
TF = "tf2_msgs/msg/TFMessage"
DEPTH_MATCH_S = 0.02


@dataclass(frozen=True)
class BagEntry:
    """One image message: its position among the topic's messages and bag time (ns)."""

    index: int
    stamp: float
    bag_ns: int
    dup: int  # how many earlier messages of the topic share bag_ns


def _field(msg: Any, *names: str) -> Any:
    """The first of ``names`` the message has (ROS 1 CameraInfo says ``K``, ROS 2 ``k``)."""
    for n in names:
        if hasattr(msg, n):
            return getattr(msg, n)
    raise AttributeError(names[0])


def _stamp(header: Any) -> float:
    st = header.stamp
    return float(st.sec) + 1e-9 * float(_field(st, "nanosec", "nsec"))


def _transform_matrix(tr: Any) -> NDArray[np.float64]:
    from scipy.spatial.transform import Rotation

    t, q = tr.translation, tr.rotation
    R = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    return make_transform(R, [t.x, t.y, t.z])


def _pose_matrix(pose: Any) -> NDArray[np.float64]:
    from scipy.spatial.transform import Rotation

    p, q = pose.position, pose.orientation
    R = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
    return make_transform(R, [p.x, p.y, p.z])


def _header_stamp_from_raw(raw: bytes | memoryview, ros2: bool) -> float | None:
    """``header.stamp`` from the first bytes of a serialized message with a Header first.

    ROS 1: seq (uint32), sec (uint32), nsec (uint32), little endian. CDR: a 4-byte
    encapsulation header (byte 1: 1 = little endian), then sec (int32), nanosec (uint32).
    """
    b = bytes(raw[:12])
    if len(b) < 12:
        return None
    order = "little"
    if ros2 and b[1] == 0:
        order = "big"
    sec = int.from_bytes(b[4:8], order, signed=ros2)  # type: ignore[arg-type]
    nsec = int.from_bytes(b[8:12], order)  # type: ignore[arg-type]
    return sec + 1e-9 * nsec


class TfTree:
    """Static transforms ``parent_T_child`` and the path between two frames."""

    def __init__(self) -> None:
        self.edges: dict[tuple[str, str], NDArray[np.float64]] = {}

    def add(self, parent: str, child: str, parent_T_child: NDArray[np.float64]) -> None:
        self.edges.setdefault((parent.lstrip("/"), child.lstrip("/")), parent_T_child)

    def frames(self) -> set[str]:
        return {f for e in self.edges for f in e}

    def lookup(self, target: str, source: str) -> NDArray[np.float64] | None:
        """``target_T_source`` through the tree (edges usable both ways), or None if unconnected."""
        target, source = target.lstrip("/"), source.lstrip("/")
        adj: dict[str, list[tuple[str, NDArray[np.float64]]]] = {}
        for (p, c), T in self.edges.items():
            adj.setdefault(p, []).append((c, T))
            adj.setdefault(c, []).append((p, invert(T)))
        best: dict[str, NDArray[np.float64]] = {target: np.eye(4)}
        queue = deque([target])
        while queue:
            f = queue.popleft()
            for g, f_T_g in adj.get(f, []):
                if g not in best:
                    best[g] = best[f] @ f_T_g
                    queue.append(g)
        return best.get(source)


class RosbagSource:
    """A bag as a lazily read camera sequence (see the module docstring).

    Parameters
    ----------
    path : Path
        ``.bag`` file, ``.db3`` or ``.mcap`` file, or a ROS 2 bag folder (``metadata.yaml``).
    options : ReaderOptions
        Topics and tf frames.

    Raises
    ------
    InputError
        Naming the bag and the topic, frame or field that is missing or malformed.
    """

    def __init__(self, path: str | Path, options: ReaderOptions | None = None) -> None:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore

        self.root = Path(path)
        self.options = options or ReaderOptions()
        self.missing = 0
        self.groundtruth: Trajectory | None = None
        self.base_poses: Trajectory | None = None
        self.pose_covariances: NDArray[np.float64] | None = None
        self.odometry_source = "none"
        self.format = "ros1" if self.root.suffix == ".bag" else "ros2"
        store = Stores.ROS1_NOETIC if self.format == "ros1" else Stores.ROS2_HUMBLE
        try:
            self._reader = AnyReader([self.root], default_typestore=get_typestore(store))
            self._reader.open()
        except (AnyReaderError, FileNotFoundError, OSError, KeyError, ValueError) as exc:
            raise InputError(self.root, f"cannot open {self.format} bag: {exc}") from exc
        self.ros2 = bool(self._reader.is2)
        self.topics: dict[str, tuple[str, int]] = {
            t: (info.msgtype or "?", int(info.msgcount)) for t, info in self._reader.topics.items()
        }
        o = self.options
        self.image_topic = self._choose(o.image_topic, (IMAGE, COMPRESSED), "image", prefer_not="depth")
        self.depth_topic = self._depth_topic(o.depth_topic)
        self.camera_info_topic = self._camera_info_topic(o.camera_info_topic)
        self._camera: PinholeCamera | None = None
        self._camera_frame: str | None = o.camera_frame
        self._tf = TfTree()
        self._read_small_topics()
        self.entries: list[BagEntry] = self._index_images()
        if not self.entries:
            raise InputError(self.root, f"topic {self.image_topic!r}: no messages")
        problems = check_stamp_list([e.stamp for e in self.entries], f"{self.root}:{self.image_topic}")
        if problems:
            log.warning(
                "%s topic %s: %s (those frames will be skipped)", self.root, self.image_topic, ", ".join(problems)
            )
        self._depth_index = self._index_depth() if self.depth_topic else None
        self._entry_pos = {(e.bag_ns, e.dup): e.index for e in self.entries}
        self._cursor: Iterator[tuple[Any, int, bytes]] | None = None
        self._cursor_pos: tuple[str, int, int] | None = None  # (topic, bag_ns, dup) the cursor yields next

    # -- topic choice -----------------------------------------------------------------------
    def _of_type(self, types: tuple[str, ...]) -> list[str]:
        return sorted(t for t, (mt, _) in self.topics.items() if mt in types)

    def _listing(self) -> str:
        return ", ".join(f"{t} ({mt})" for t, (mt, _) in sorted(self.topics.items())) or "none"

    def _choose(self, given: str | None, types: tuple[str, ...], what: str, prefer_not: str = "") -> str:
        cands = self._of_type(types)
        if given is not None:
            if given not in self.topics:
                raise InputError(self.root, f"{what} topic {given!r} is not in the bag; topics: {self._listing()}")
            if self.topics[given][0] not in types:
                raise InputError(
                    self.root, f"{what} topic {given!r} is {self.topics[given][0]}, expected {' or '.join(types)}"
                )
            return given
        if prefer_not and len(cands) > 1:
            narrowed = [t for t in cands if prefer_not not in t]
            cands = narrowed or cands
        if not cands:
            raise InputError(self.root, f"no {what} topic ({' or '.join(types)}) in the bag; topics: {self._listing()}")
        if len(cands) > 1:
            raise InputError(
                self.root,
                f"several {what} topics ({', '.join(cands)}): choose one with --{what.replace(' ', '-')}-topic",
            )
        return cands[0]

    def _depth_topic(self, given: str | None) -> str | None:
        if given is not None:
            return self._choose(given, (IMAGE, COMPRESSED), "depth")
        cands = [t for t in self._of_type((IMAGE, COMPRESSED)) if "depth" in t and t != self.image_topic]
        return cands[0] if len(cands) == 1 else None

    def _camera_info_topic(self, given: str | None) -> str | None:
        if given is not None:
            return self._choose(given, (CAMERA_INFO,), "camera info")
        cands = self._of_type((CAMERA_INFO,))
        if len(cands) <= 1:
            return cands[0] if cands else None
        # the image topic's sibling: /cam/image_raw -> /cam/camera_info
        sibling = self.image_topic.rsplit("/", 1)[0] + "/camera_info"
        if sibling in cands:
            return sibling
        raise InputError(
            self.root, f"several camera info topics ({', '.join(cands)}): choose one with --camera-info-topic"
        )

    def _connections(self, topic: str) -> list[Any]:
        return [c for c in self._reader.connections if c.topic == topic]

    def _deserialize(self, raw: bytes, conn: Any, topic: str) -> Any:
        try:
            return self._reader.deserialize(raw, conn.msgtype)
        except Exception as exc:
            raise InputError(self.root, f"topic {topic!r}: cannot deserialize {conn.msgtype}: {exc}") from exc

    # -- first pass over the small topics ---------------------------------------------------
    def _read_small_topics(self) -> None:
        o = self.options
        tf_topics = [t for t in self._of_type((TF,)) if t.rstrip("/").endswith(("tf", "tf_static"))]
        odom_topics = self._of_type((ODOMETRY,))
        odom_topic = None
        if o.odometry in ("auto", "topic"):
            if o.odom_topic is not None:
                odom_topic = self._choose(o.odom_topic, (ODOMETRY,), "odom")
            elif len(odom_topics) == 1:
                odom_topic = odom_topics[0]
            elif len(odom_topics) > 1:
                raise InputError(
                    self.root, f"several odometry topics ({', '.join(odom_topics)}): choose with --odom-topic"
                )
            elif o.odometry == "topic":
                raise InputError(self.root, f"no nav_msgs/Odometry topic in the bag; topics: {self._listing()}")
        small = [t for t in (self.camera_info_topic, odom_topic, *tf_topics) if t]
        conns = [c for t in small for c in self._connections(t)]
        odom_rows: list[tuple[float, NDArray[np.float64], NDArray[np.float64]]] = []
        tf_odom: list[tuple[float, NDArray[np.float64]]] = []
        odom_child: str | None = None
        base, odom = o.base_frame.lstrip("/"), o.odom_frame.lstrip("/")
        for conn, _, raw in self._reader.messages(connections=conns) if conns else []:
            msg = self._deserialize(raw, conn, conn.topic)
            if conn.topic == self.camera_info_topic:
                if self._camera is None:
                    self._camera = self._camera_from_msg(msg, conn.topic)
                    if self._camera_frame is None and msg.header.frame_id:
                        self._camera_frame = str(msg.header.frame_id).lstrip("/")
            elif conn.topic == odom_topic:
                cov = np.asarray(msg.pose.covariance, dtype=np.float64).reshape(6, 6)
                odom_rows.append((_stamp(msg.header), _pose_matrix(msg.pose.pose), cov))
                odom_child = str(msg.child_frame_id).lstrip("/") or odom_child
            else:
                static = conn.topic.rstrip("/").endswith("tf_static")
                for ts in msg.transforms:
                    parent, child = str(ts.header.frame_id).lstrip("/"), str(ts.child_frame_id).lstrip("/")
                    T = _transform_matrix(ts.transform)
                    if parent == odom and child == base:
                        tf_odom.append((_stamp(ts.header), T))
                    elif static or (parent, child) not in self._tf.edges:
                        self._tf.add(parent, child, T)
        if odom_rows:
            child_T_base = np.eye(4)
            if odom_child and odom_child != base:
                child_T = self._tf.lookup(odom_child, base)
                if child_T is None:
                    raise InputError(
                        self.root,
                        f"topic {odom_topic!r}: child_frame_id {odom_child!r} is not connected to {base!r} in tf",
                    )
                child_T_base = child_T
            self.base_poses = self._trajectory([(s, P @ child_T_base) for s, P, _ in odom_rows])
            by_stamp = {s: c for s, _, c in odom_rows}
            self.pose_covariances = np.stack([by_stamp[s] for s in self.base_poses.stamps])
            self.odometry_source = f"topic {odom_topic} (nav_msgs/Odometry)"
        elif tf_odom and o.odometry in ("auto", "tf"):
            self.base_poses = self._trajectory(tf_odom)
            self.odometry_source = f"tf {odom} -> {base}"
        elif o.odometry == "tf":
            raise InputError(
                self.root, f"tf has no {odom!r} -> {base!r} transforms; frames: {sorted(self._tf.frames())}"
            )

    def _trajectory(self, rows: list[tuple[float, NDArray[np.float64]]]) -> Trajectory:
        rows = sorted(rows, key=lambda r: r[0])
        stamps: list[float] = []
        poses: list[NDArray[np.float64]] = []
        for s, P in rows:
            if stamps and s <= stamps[-1]:
                continue
            stamps.append(s)
            poses.append(P)
        return Trajectory(np.asarray(stamps), np.asarray(poses))

    def pose_covariance_at(self, stamp: float) -> NDArray[np.float64] | None:
        """The odometry pose covariance (6, 6) nearest to ``stamp`` (None without an Odometry topic)."""
        if self.pose_covariances is None or self.base_poses is None or not len(self.base_poses.stamps):
            return None
        k = int(np.argmin(np.abs(self.base_poses.stamps - stamp)))
        return np.asarray(self.pose_covariances[k])

    def _camera_from_msg(self, msg: Any, topic: str) -> PinholeCamera:
        try:
            K = np.asarray(_field(msg, "k", "K"), dtype=np.float64)
            D = np.asarray(_field(msg, "d", "D"), dtype=np.float64)
            model, dist = distortion_from_ros(str(msg.distortion_model), D)
            cam = PinholeCamera(
                float(K[0]), float(K[4]), float(K[2]), float(K[5]), int(msg.width), int(msg.height), dist, model
            )
            return check_camera(cam, f"{self.root}: topic {topic}")
        except (GeometryError, AttributeError, IndexError) as exc:
            raise InputError(self.root, f"topic {topic!r}: CameraInfo: {exc}") from exc

    # -- image index ---------------------------------------------------------------------------
    def _index(self, topic: str) -> list[tuple[float, int, int]]:
        rows: list[tuple[float, int, int]] = []
        last_ns, dup = -1, 0
        for _, t, raw in self._reader.messages(connections=self._connections(topic)):
            s = _header_stamp_from_raw(raw, self.ros2)
            dup = dup + 1 if t == last_ns else 0
            last_ns = t
            rows.append((s if s else t * 1e-9, t, dup))
        return rows

    def _index_images(self) -> list[BagEntry]:
        return [BagEntry(i, s, t, d) for i, (s, t, d) in enumerate(self._index(self.image_topic))]

    def _index_depth(self) -> tuple[NDArray[np.float64], list[tuple[int, int]]]:
        rows = self._index(self.depth_topic) if self.depth_topic else []
        return np.array([r[0] for r in rows]), [(r[1], r[2]) for r in rows]

    # -- frames ---------------------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.entries)

    def camera(self) -> PinholeCamera | None:
        return self._camera

    def camera_frame(self) -> str | None:
        """The optical frame the images are in (``--camera-frame`` or the CameraInfo / image header)."""
        if self._camera_frame is None and self.entries:
            conn, raw = self._message(self.image_topic, self.entries[0].bag_ns, 0)
            fid = str(self._deserialize(raw, conn, self.image_topic).header.frame_id).lstrip("/")
            self._camera_frame = fid or None
        return self._camera_frame

    def base_T_camera(self) -> NDArray[np.float64] | None:
        """base_frame -> camera optical frame from tf, or None if tf does not connect them."""
        cam = self.camera_frame()
        if cam is None or not self._tf.edges:
            return None
        return self._tf.lookup(self.options.base_frame, cam)

    def mounting(self) -> Mounting | None:
        """The mounting from tf (base_frame -> the images' optical frame), or None without tf."""
        T = self.base_T_camera()
        if T is None:
            if self._tf.edges:
                log.warning(
                    "%s: tf does not connect %r to camera frame %r (frames: %s); using the configured mounting",
                    self.root,
                    self.options.base_frame,
                    self.camera_frame(),
                    ", ".join(sorted(self._tf.frames())),
                )
            return None
        where = f"{self.root}: tf {self.options.base_frame} -> {self.camera_frame()}"
        try:
            mounting = Mounting.from_base_T_cam(T, "optical")
        except GeometryError as exc:
            raise InputError(self.root, f"tf {self.options.base_frame} -> {self.camera_frame()}: {exc}") from exc
        return check_mounting(mounting, where)

    def _message(self, topic: str, bag_ns: int, dup: int) -> tuple[Any, bytes]:
        """The ``dup``-th message of ``topic`` at bag time ``bag_ns``; sequential reads reuse one iterator."""
        if self._cursor is not None and self._cursor_pos == (topic, bag_ns, dup):
            try:
                conn, t, raw = next(self._cursor)
            except StopIteration:
                self._cursor = None
            else:
                if t == bag_ns:
                    self._set_next(topic, bag_ns, dup)
                    return conn, raw
        gen = self._reader.messages(connections=self._connections(topic), start=bag_ns)
        seen = 0
        for conn, t, raw in gen:
            if t > bag_ns:
                break
            if t == bag_ns:
                if seen == dup:
                    self._cursor = gen
                    self._set_next(topic, bag_ns, dup)
                    return conn, raw
                seen += 1
        raise InputError(self.root, f"topic {topic!r}: no message at bag time {bag_ns} ns")

    def _set_next(self, topic: str, bag_ns: int, dup: int) -> None:
        """Remember which entry the open iterator yields next (only the image topic is read in order)."""
        pos = self._entry_pos.get((bag_ns, dup)) if topic == self.image_topic else None
        if pos is not None and pos + 1 < len(self.entries):
            e = self.entries[pos + 1]
            self._cursor_pos = (topic, e.bag_ns, e.dup)
        else:
            self._cursor, self._cursor_pos = None, None

    def read(self, entry: BagEntry, with_depth: bool = False) -> Frame:  # type: ignore[override]
        """Decode one frame.

        Raises
        ------
        FrameReadError
            The image (or its depth) cannot be decoded; names the bag, topic and frame.
        """
        conn, raw = self._message(self.image_topic, entry.bag_ns, entry.dup)
        msg = self._deserialize(raw, conn, self.image_topic)
        try:
            if conn.msgtype == COMPRESSED:
                img = decode_compressed(str(msg.format), msg.data)
            else:
                img = decode_image(
                    str(msg.encoding), int(msg.height), int(msg.width), int(msg.step), msg.data, bool(msg.is_bigendian)
                )
        except ImageDecodeError as exc:
            raise FrameReadError(self.root, entry.index, f"topic {self.image_topic!r}: {exc}") from exc
        import cv2

        gray = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
        depth = self._depth(entry) if with_depth and self._depth_index is not None else None
        return Frame(
            index=entry.index,
            stamp=entry.stamp,
            image=img,
            gray=gray,
            depth=depth,
            world_T_cam=None,
            source=f"{self.root}:{self.image_topic}",
        )

    def _depth(self, entry: BagEntry) -> NDArray[np.float32] | None:
        assert self._depth_index is not None and self.depth_topic is not None
        stamps, keys = self._depth_index
        if stamps.size == 0:
            return None
        k = int(np.argmin(np.abs(stamps - entry.stamp)))
        if abs(stamps[k] - entry.stamp) > DEPTH_MATCH_S:
            return None
        conns = self._connections(self.depth_topic)
        bag_ns, dup = keys[k]
        seen = 0
        for conn, _, raw in self._reader.messages(connections=conns, start=bag_ns, stop=bag_ns + 1):
            if seen < dup:
                seen += 1
                continue
            msg = self._deserialize(raw, conn, self.depth_topic)
            try:
                if conn.msgtype == COMPRESSED:
                    return decode_compressed_depth(str(msg.format), msg.data)
                return decode_depth(
                    str(msg.encoding), int(msg.height), int(msg.width), int(msg.step), msg.data, bool(msg.is_bigendian)
                )
            except ImageDecodeError as exc:
                raise FrameReadError(self.root, entry.index, f"topic {self.depth_topic!r}: {exc}") from exc
        return None

    def describe(self) -> list[str]:
        """Lines for ``monohazard inspect``."""
        span = (self.entries[0].stamp, self.entries[-1].stamp)
        lines = [f"format: {self.format} bag", "topics:"]
        for t, (mt, n) in sorted(self.topics.items()):
            lines.append(f"  {t}  {mt}  {n} messages")
        lines += [
            f"image topic: {self.image_topic}  ({len(self.entries)} frames, {span[0]:.3f} .. {span[1]:.3f} s)",
            f"depth topic: {self.depth_topic or '-'}",
            f"camera info topic: {self.camera_info_topic or '- (give camera.camera_info in the config)'}",
            f"camera frame: {self.camera_frame() or '-'}",
        ]
        T = self.base_T_camera()
        lines.append(
            f"mounting: tf {self.options.base_frame} -> {self.camera_frame()}"
            if T is not None
            else "mounting: not in tf (the config's mounting is used)"
        )
        lines.append(f"external poses: {self.odometry_source}")
        return lines

    def close(self) -> None:
        self._reader.close()
