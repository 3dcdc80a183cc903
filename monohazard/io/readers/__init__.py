"""Input readers, one module per concern, all lazy (nothing decoded before :meth:`read`).

- :mod:`.naming` -- natural file order (frame_2 before frame_10)
- :mod:`.images` -- ROS image encodings and CompressedImage payloads to arrays
- :mod:`.rosbag` -- ROS 1 ``.bag``, ROS 2 ``.db3`` / ``.mcap`` / bag folders (rosbags, no ROS install)
- :mod:`.video` -- video files through OpenCV's VideoCapture
- :mod:`.euroc`, :mod:`.kitti` -- the EuRoC MAV and KITTI odometry dataset layouts
- :mod:`.detect` -- which reader a path needs; :func:`open_source`
- :mod:`.prepare` -- the camera, mounting and undistortion a run uses (:func:`open_run_input`)

TUM RGB-D style and plain image folders are read by :class:`monohazard.io.sequence.Sequence`.
"""

from monohazard.io.readers.base import FrameSource, ReaderOptions
from monohazard.io.readers.detect import FORMATS, detect_format, open_source

__all__ = ["FORMATS", "FrameSource", "ReaderOptions", "detect_format", "open_source"]
