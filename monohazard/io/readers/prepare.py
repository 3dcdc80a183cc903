"""Everything a run needs from its input: frames, the camera, the mounting, undistortion.

The pipeline always sees an undistorted pinhole image and pinhole intrinsics: frames are
undistorted here, once, through maps computed once (:class:`Undistorter`), so no cue deals
with lens distortion. Depth images are taken as registered and rectified to the same ``K``
(ROS ``depth_registered/image_rect``, the simulator's ``depth/``) and are not remapped.
External poses that a reader gives of the robot base (a bag's odometry or tf) are turned
into the camera poses the odometry expects with the run's mounting.
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from monohazard.errors import ConfigError
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera, Undistorter
from monohazard.io.readers.base import Entry, FrameSource, ReaderOptions
from monohazard.io.readers.detect import detect_format, open_source
from monohazard.io.trajectory import Trajectory

if TYPE_CHECKING:
    from monohazard.config import LoadedConfig

log = logging.getLogger(__name__)


def undistort_frame(frame: Frame, undistorter: Undistorter) -> Frame:
    """The frame with its colour image undistorted and its grey image recomputed from it.

    The one place frames are undistorted (offline readers and the ROS node). Depth stays as it
    is: registered depth is rectified to K (ROS ``image_rect``, the generator's ``depth/``).
    A frame of another size than calibrated is returned as it is, so the size check after
    reading still sees its size (``cv2.remap`` would silently give it the calibration's).
    """
    cam = undistorter.source_camera
    if not undistorter.active or frame.gray.shape != (cam.height, cam.width):
        return frame
    image = np.asarray(undistorter.image(frame.image), np.uint8)
    return dataclasses.replace(frame, image=image, gray=np.asarray(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), np.uint8))


class RunInput:
    """An opened input with the resolved camera and mounting.

    Attributes
    ----------
    source : FrameSource
    format : str
    calibrated_camera : PinholeCamera
        The camera as calibrated (with its distortion).
    camera : PinholeCamera
        What the pipeline uses: the same intrinsics, no distortion.
    mounting : Mounting
    mounting_source : str
        Where the mounting came from (for run.json and ``inspect``).
    """

    def __init__(
        self,
        source: FrameSource,
        fmt: str,
        camera: PinholeCamera,
        mounting: Mounting,
        mounting_source: str,
    ) -> None:
        self.source = source
        self.format = fmt
        self.calibrated_camera = camera
        self.undistorter = Undistorter(camera)
        self.camera = self.undistorter.camera
        self.mounting = mounting
        self.mounting_source = mounting_source
        base_poses: Trajectory | None = getattr(source, "base_poses", None)
        self._base_poses = base_poses

    @property
    def entries(self) -> Any:
        return self.source.entries

    @property
    def has_poses(self) -> bool:
        """Whether the input carries external poses (ground truth, odometry or tf)."""
        return self.source.groundtruth is not None or self._base_poses is not None

    def read(self, entry: Entry, with_depth: bool = False) -> Frame:
        """One frame, undistorted, with its external camera pose when the input has one."""
        frame = undistort_frame(self.source.read(entry, with_depth), self.undistorter)
        if frame.world_T_cam is None and self._base_poses is not None:
            P, ok = self._base_poses.at([frame.stamp])
            if ok[0]:
                # world_T_cam = world_T_base @ base_T_cam
                cov_at = getattr(self.source, "pose_covariance_at", None)
                cov = cov_at(frame.stamp) if callable(cov_at) else None
                frame = dataclasses.replace(frame, world_T_cam=P[0] @ self.mounting.base_T_cam, pose_covariance=cov)
        return frame

    def close(self) -> None:
        close = getattr(self.source, "close", None)
        if callable(close):
            close()


def resolve_camera(loaded: LoadedConfig, source: FrameSource) -> PinholeCamera:
    """The config's camera: inline or a file as given, else (``auto``) the input's own calibration."""
    section = loaded.config.camera
    if section.fx is not None or section.camera_info not in (None, "auto"):
        root = source.root if source.root.is_dir() else None
        return section.resolve(loaded.source, root)
    cam = source.camera()
    if cam is None:
        raise ConfigError(
            loaded.source,
            f"camera: 'auto' needs the input's calibration (camera_info.yaml, CameraInfo topic, sensor.yaml, "
            f"calib.txt); none found in {source.root}: give camera.camera_info or inline intrinsics",
        )
    return cam


def reader_options(loaded: LoadedConfig | None, **flags: object) -> tuple[str | None, ReaderOptions]:
    """(format, ReaderOptions) from the config's ``input`` section, each field overridden by a flag
    that is not None."""
    base: dict[str, object] = loaded.config.input.model_dump() if loaded is not None else {}
    for key, value in flags.items():
        if value is not None:
            base[key] = value
    fmt = base.pop("format", None)
    return (None if fmt is None else str(fmt)), ReaderOptions(**base)  # type: ignore[arg-type]


def open_run_input(
    path: str | Path,
    loaded: LoadedConfig,
    input_format: str | None = None,
    options: ReaderOptions | None = None,
) -> RunInput:
    """Open ``path`` and resolve the camera and the mounting for ``loaded``'s config.

    ``input_format`` / ``options`` None: the config's ``input`` section.
    """
    cfg_format, cfg_options = reader_options(loaded)
    options = options or cfg_options
    fmt = input_format or cfg_format or detect_format(path)
    source = open_source(path, fmt, options)
    camera = resolve_camera(loaded, source)
    input_mounting = source.mounting()
    mounting = loaded.config.mounting.resolve(input_mounting)
    used_input = loaded.config.mounting.auto and input_mounting is not None
    where = {"ros1": "tf", "ros2": "tf", "kitti": "KITTI default"}.get(fmt, "mounting.yaml")
    return RunInput(source, fmt, camera, mounting, f"input ({where})" if used_input else "config")
