"""What every input reader provides."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.io.trajectory import Trajectory


class Entry(Protocol):
    """Where one frame lives (reader-specific, nothing loaded)."""

    @property
    def index(self) -> int: ...

    @property
    def stamp(self) -> float: ...


@runtime_checkable
class FrameSource(Protocol):
    """A lazily read camera sequence.

    Attributes
    ----------
    root : Path
        The input path (folder, bag, video), used in error messages.
    entries : sequence of Entry
        One per frame, in capture order; ``stamp`` in seconds.
    missing : int
        Frames listed by the input but absent.
    groundtruth : Trajectory or None
        ``world_T_cam`` poses the input carries (TUM ``groundtruth.txt``, EuRoC, KITTI).
    """

    @property
    def root(self) -> Path: ...

    @property
    def entries(self) -> Sequence[Any]: ...  # of Entry; each reader's own type

    @property
    def missing(self) -> int: ...

    @property
    def groundtruth(self) -> Trajectory | None: ...

    def __len__(self) -> int: ...

    def camera(self) -> PinholeCamera | None: ...

    def mounting(self) -> Mounting | None: ...

    def read(self, entry: Any, with_depth: bool = False) -> Frame: ...


@dataclass(frozen=True)
class ReaderOptions:
    """How to read an input (the ``--*-topic`` / ``--*-frame`` flags of ``monohazard run``).

    Topic fields left at None are chosen automatically when the bag has exactly one
    candidate (and refused, naming the candidates, when it has several).

    Attributes
    ----------
    image_topic, camera_info_topic, depth_topic, odom_topic : str or None
        Bag topics. ``odom_topic`` is a ``nav_msgs/Odometry`` topic.
    odometry : {"auto", "topic", "tf", "none"}
        External poses from the odometry topic, from tf (``odom_frame`` -> ``base_frame``),
        either (auto: topic if there is one, else tf if it has the pair), or none.
    base_frame : str
        The robot's base frame in tf (REP 105 ``base_link``).
    odom_frame : str
        The odometry frame in tf.
    camera_frame : str or None
        The camera's optical frame in tf; None = the images' ``header.frame_id``.
    """

    image_topic: str | None = None
    camera_info_topic: str | None = None
    depth_topic: str | None = None
    odom_topic: str | None = None
    odometry: str = "auto"
    base_frame: str = "base_link"
    odom_frame: str = "odom"
    camera_frame: str | None = None


def read_colour_frame(path: Path, index: int, stamp: float, groundtruth: Trajectory | None) -> Frame:
    """One colour image file as a :class:`Frame`, with the ground-truth pose at its stamp if any.

    Parameters
    ----------
    path : Path
        Image file (any format OpenCV decodes); read as 8-bit BGR.
    index, stamp : int, float
        Frame index and capture time (s).
    groundtruth : Trajectory or None
        ``world_T_cam`` poses; the frame gets the pose interpolated at ``stamp`` when it is covered.

    Raises
    ------
    FrameReadError
        When the file cannot be decoded (names the file and the frame).
    """
    import cv2
    import numpy as np

    from monohazard.io.sequence import FrameReadError

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FrameReadError(path, index, "cannot decode image")
    gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    pose = None
    if groundtruth is not None:
        P, ok = groundtruth.at([stamp])
        pose = P[0] if ok[0] else None
    return Frame(
        index=index,
        stamp=stamp,
        image=np.asarray(img, np.uint8),
        gray=np.asarray(gray, np.uint8),
        world_T_cam=pose,
        source=str(path),
    )
