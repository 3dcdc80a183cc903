"""Per-frame ROS 2 messages written to an MCAP file (Foxglove, ``ros2 bag``).

Topics (all stamped with the frame's capture time):

- ``/hazards/dropoff``, ``/hazards/overhang``, ``/hazards/costmap``: ``nav_msgs/OccupancyGrid``
  in ``odom`` (values: docs/COSTMAP.md);
- ``/hazards/path``: ``nav_msgs/Path`` of the last ``path_max_poses`` (default 1000) ``odom_T_base``
  poses, every ``path_every``-th frame (bounded: the message does not grow with the run);
- ``/tf``: odom -> base_link;
- ``/hazards/overlay/compressed``: ``sensor_msgs/CompressedImage`` (JPEG) of the overlay,
  when pictures are on.

Messages are serialized to CDR by rosbags' typestore (real ROS 2 Humble definitions; the
schemas in the file are those ``.msg`` texts, encoding ``ros2msg``). Every message is its
own chunk and the file is flushed after every frame, so a run that is killed leaves every
finished frame on disk (``mcap recover`` restores the index); a run that ends or stops on
an error or Ctrl-C closes the file with its summary, complete up to its last frame.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from monohazard.errors import ConfigError, InputError
from monohazard.io.ros_messages import (
    COMPRESSED_IMAGE,
    HAZARD_TOPICS,
    OCCUPANCY_GRID,
    OVERLAY_TOPIC,
    PATH,
    PATH_TOPIC,
    TF_MESSAGE,
    TF_TOPIC,
    Fields,
    compressed_image_fields,
    hazard_grid_fields,
    path_fields,
    transform_fields,
)


def build_message(typestore: Any, msgtype: str, fields: Fields) -> Any:
    """A rosbags message object of ``msgtype`` from nested field dicts (missing fields: zero / empty)."""
    from rosbags.interfaces import Nodetype

    cls = typestore.types[msgtype]
    kwargs: dict[str, Any] = {}
    for name, (kind, spec) in typestore.fielddefs[msgtype][1]:
        value = fields.get(name)
        if kind == Nodetype.NAME:
            kwargs[name] = build_message(typestore, spec, value or {})
        elif kind in (Nodetype.SEQUENCE, Nodetype.ARRAY) and spec[0][0] == Nodetype.NAME:
            kwargs[name] = [build_message(typestore, spec[0][1], v) for v in (value or [])]
        elif kind in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            base = spec[0][1][0]
            dtype = {"int8": np.int8, "uint8": np.uint8, "float64": np.float64, "float32": np.float32}.get(base)
            if dtype is not None:
                arr = np.asarray(value if value is not None else [], dtype=dtype)
                if kind == Nodetype.ARRAY and value is None:
                    arr = np.zeros(spec[1], dtype=dtype)
                kwargs[name] = arr
            else:
                kwargs[name] = list(value or [])
        else:
            base = spec[0]
            kwargs[name] = (
                value if value is not None else ("" if base == "string" else (False if base == "bool" else 0))
            )
    return cls(**kwargs)


class McapHazardWriter:
    """Writes one frame's hazard grids, path, tf and overlay at a time.

    Parameters
    ----------
    path : Path
        The ``.mcap`` file to create (refused if it exists).
    frame_id, base_frame : str
        Frames of the grids / path and of the robot.
    path_every : int
        Write ``/hazards/path`` every this many frames (>= 1).
    path_max_poses : int
        The path holds the last this many poses (>= 1): its message size and the writer's memory
        stay bounded over a long run.
    bag_metadata : bool
        Also write a rosbag2 ``metadata.yaml`` beside the file when it closes, making its folder
        a ROS 2 bag (``ros2 bag info/play FOLDER`` on every distro); use a folder of its own.
    """

    def __init__(
        self,
        path: str | Path,
        frame_id: str = "odom",
        base_frame: str = "base_link",
        path_every: int = 1,
        bag_metadata: bool = False,
        path_max_poses: int = 1000,
    ):
        from mcap.writer import CompressionType, Writer
        from rosbags.typesys import Stores, get_typestore

        self.path = Path(path)
        for name, value in (("path_every", path_every), ("path_max_poses", path_max_poses)):
            if not (isinstance(value, int) and value >= 1):
                raise ConfigError("--mcap", f"{name}: expected an integer >= 1, got {value!r}")
        if self.path.exists():
            raise InputError(self.path, "MCAP output exists already; not overwriting")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.frame_id, self.base_frame, self.path_every = frame_id, base_frame, path_every
        self.typestore = get_typestore(Stores.ROS2_HUMBLE)
        self._fh = self.path.open("xb")
        self._writer = Writer(self._fh, chunk_size=1, compression=CompressionType.NONE)
        self._writer.start(profile="ros2", library="monohazard")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._stamps: deque[float] = deque(maxlen=path_max_poses)
        self._poses: deque[NDArray[np.float64]] = deque(maxlen=path_max_poses)
        self.frames = 0
        self._closed = False
        self.bag_metadata = bag_metadata
        self._counts: dict[str, int] = {}
        self._types: dict[str, str] = {}
        self._t_min: int | None = None
        self._t_max = 0

    def _channel(self, topic: str, msgtype: str) -> int:
        if topic not in self._channels:
            if msgtype not in self._schemas:
                text = self.typestore.generate_msgdef(msgtype, ros_version=2)[0]
                self._schemas[msgtype] = self._writer.register_schema(msgtype, "ros2msg", text.encode())
            self._channels[topic] = self._writer.register_channel(topic, "cdr", self._schemas[msgtype])
        return self._channels[topic]

    def write(self, topic: str, msgtype: str, fields: Fields, stamp: float) -> None:
        """Serialize one message (CDR) and append it."""
        msg = build_message(self.typestore, msgtype, fields)
        data = self.typestore.serialize_cdr(msg, msgtype)
        ns = round(stamp * 1e9)
        self._writer.add_message(self._channel(topic, msgtype), log_time=ns, data=bytes(data), publish_time=ns)
        self._counts[topic] = self._counts.get(topic, 0) + 1
        self._types[topic] = msgtype
        self._t_min = ns if self._t_min is None else min(self._t_min, ns)
        self._t_max = max(self._t_max, ns)

    def write_frame(
        self,
        stamp: float,
        occupancies: dict[str, NDArray[np.int8]],
        resolution: float,
        origin_xy: tuple[float, float],
        odom_T_base: NDArray[np.float64],
        overlay_bgr: NDArray[np.uint8] | None = None,
    ) -> None:
        """All of one frame's messages, then a flush."""
        for topic, fields in hazard_grid_fields(occupancies, resolution, origin_xy, stamp, self.frame_id).items():
            self.write(topic, OCCUPANCY_GRID, fields, stamp)
        self._stamps.append(stamp)
        self._poses.append(np.asarray(odom_T_base, dtype=np.float64))
        self.write(TF_TOPIC, TF_MESSAGE, transform_fields(odom_T_base, stamp, self.frame_id, self.base_frame), stamp)
        if self.frames % self.path_every == 0:
            self.write(PATH_TOPIC, PATH, path_fields(self._stamps, self._poses, self.frame_id), stamp)
        if overlay_bgr is not None:
            self.write(OVERLAY_TOPIC, COMPRESSED_IMAGE, compressed_image_fields(overlay_bgr, stamp, "camera"), stamp)
        self.frames += 1
        self._fh.flush()

    def close(self) -> None:
        """Write the summary and close (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._writer.finish()  # type: ignore[no-untyped-call]
        self._fh.close()
        if self.bag_metadata:
            self._write_metadata()

    def _write_metadata(self) -> None:
        """rosbag2 ``metadata.yaml`` describing the closed file, in version 5 (Humble's; later rosbag2
        releases read it too): QoS profiles left empty, so ``ros2 bag play`` uses its defaults."""
        import yaml

        start = self._t_min or 0
        duration = max(0, self._t_max - start)
        count = sum(self._counts.values())
        topics = [
            {
                "topic_metadata": {
                    "name": t,
                    "type": self._types[t],
                    "serialization_format": "cdr",
                    "offered_qos_profiles": "",
                },
                "message_count": n,
            }
            for t, n in self._counts.items()
        ]
        info = {
            "version": 5,
            "storage_identifier": "mcap",
            "relative_file_paths": [self.path.name],
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "files": [
                {
                    "path": self.path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": count,
                }
            ],
        }
        meta = self.path.parent / "metadata.yaml"
        meta.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))

    def __enter__(self) -> McapHazardWriter:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


__all__ = ["HAZARD_TOPICS", "McapHazardWriter", "build_message"]
