"""Video files (mp4, avi, mkv, ...) through OpenCV's VideoCapture, with their time stamps.

Each frame's stamp is the container's presentation time (``CAP_PROP_POS_MSEC``), read in a
first pass that only grabs (does not decode) frames. Intrinsics come from a
``camera_info.yaml`` or ``<video stem>.yaml`` next to the file, or the config; a
``mounting.yaml`` next to it is used as in a folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from monohazard.errors import ConfigError, InputError
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera, load_camera_info, parse_mounting
from monohazard.io.sequence import FrameReadError
from monohazard.io.trajectory import Trajectory
from monohazard.io.validate import check_camera, check_mounting

VIDEO_SUFFIXES = (".mp4", ".avi", ".mkv", ".mov", ".webm", ".mpg", ".mpeg", ".m4v", ".wmv")


@dataclass(frozen=True)
class VideoEntry:
    index: int
    stamp: float


class VideoSource:
    """A video file as a lazily decoded camera sequence."""

    def __init__(self, path: str | Path) -> None:
        self.root = Path(path)
        self.missing = 0
        self.groundtruth: Trajectory | None = None
        if not self.root.is_file():
            raise InputError(self.root, "video file does not exist")
        cap = cv2.VideoCapture(str(self.root))
        if not cap.isOpened():
            raise InputError(self.root, "OpenCV cannot open this video (unsupported codec or not a video)")
        fps = float(cap.get(cv2.CAP_PROP_FPS)) or 30.0
        stamps: list[float] = []
        while cap.grab():
            ms = float(cap.get(cv2.CAP_PROP_POS_MSEC))
            stamps.append(ms / 1000.0 if ms > 0 or not stamps else len(stamps) / fps)
        cap.release()
        if not stamps:
            raise InputError(self.root, "video has no frames")
        # some backends report the time of the *next* frame after grab(): start at 0
        offset = stamps[0]
        self.entries = [VideoEntry(i, s - offset) for i, s in enumerate(stamps)]
        self.fps = fps
        self._cap: cv2.VideoCapture | None = None
        self._next = 0

    def __len__(self) -> int:
        return len(self.entries)

    def _sidecar(self, *names: str) -> Path | None:
        for n in names:
            p = self.root.parent / n
            if p.exists():
                return p
        return None

    def camera(self) -> PinholeCamera | None:
        p = self._sidecar(f"{self.root.stem}.yaml", "camera_info.yaml")
        return check_camera(load_camera_info(p), p) if p is not None else None

    def mounting(self) -> Mounting | None:
        p = self._sidecar("mounting.yaml")
        if p is None:
            return None
        try:
            return check_mounting(parse_mounting(yaml.safe_load(p.read_text()), p), p)
        except yaml.YAMLError as exc:
            raise ConfigError(p, f"not valid YAML: {exc}") from exc

    def read(self, entry: VideoEntry, with_depth: bool = False) -> Frame:
        if self._cap is None or self._next != entry.index:
            if self._cap is None:
                self._cap = cv2.VideoCapture(str(self.root))
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, entry.index)
        ok, img = self._cap.read()
        self._next = entry.index + 1
        if not ok or img is None:
            raise FrameReadError(self.root, entry.index, "cannot decode video frame")
        img = np.asarray(img if img.ndim == 3 else cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
        img_u8: NDArray[np.uint8] = np.asarray(img, dtype=np.uint8)
        gray = np.asarray(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), dtype=np.uint8)
        return Frame(index=entry.index, stamp=entry.stamp, image=img_u8, gray=gray, source=f"{self.root}#{entry.index}")

    def describe(self) -> list[str]:
        e = self.entries
        return [
            "format: video (OpenCV VideoCapture)",
            f"frames: {len(e)}, {e[0].stamp:.3f} .. {e[-1].stamp:.3f} s (container fps {self.fps:.2f})",
            f"camera: {'sidecar yaml' if self.camera() else 'none next to the file (give camera in the config)'}",
            "external poses: none",
        ]

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None
