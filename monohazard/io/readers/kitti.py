"""KITTI odometry sequence folders (``times.txt``, ``calib.txt``, ``image_0/`` or ``image_2/``).

- stamps: ``times.txt`` (seconds, one per image, images ``000000.png``, ...);
- intrinsics: the image folder's projection matrix in ``calib.txt`` (``P0:`` for
  ``image_0``, ``P2:`` for ``image_2``; 12 numbers, row-major 3x4), rectified (no distortion);
- poses: ``poses/<sequence>.txt`` next to ``sequences/`` (12 numbers per line,
  ``world_T_cam0``), when present; for ``image_2`` they are moved to camera 2 with P2's
  baseline;
- mounting: KITTI's cameras sit 1.65 m above the road, level: that is the default mounting.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from monohazard.errors import InputError
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.io.readers.base import read_colour_frame
from monohazard.io.trajectory import Trajectory
from monohazard.io.validate import check_stamp_list

KITTI_CAMERA_HEIGHT = 1.65

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class KittiEntry:
    index: int
    stamp: float
    rgb: Path


class KittiSource:
    def __init__(self, path: str | Path) -> None:
        self.root = Path(path)
        self.missing = 0
        times = self.root / "times.txt"
        if not times.exists():
            raise InputError(self.root, "not a KITTI odometry folder: no times.txt")
        self.image_dir = next((self.root / d for d in ("image_2", "image_0") if (self.root / d).is_dir()), None)
        if self.image_dir is None:
            raise InputError(self.root, "no image_0/ or image_2/ folder")
        try:
            stamps = np.loadtxt(times, ndmin=1)
        except ValueError as exc:
            raise InputError(times, f"expected one time (s) per line: {exc}") from exc
        files = [self.image_dir / f"{i:06d}.png" for i in range(len(stamps))]
        present = [(float(s), f) for s, f in zip(stamps, files, strict=True) if f.exists()]
        self.missing = len(files) - len(present)
        self.entries = [KittiEntry(i, s, f) for i, (s, f) in enumerate(present)]
        if not self.entries:
            raise InputError(self.image_dir, f"none of the {len(files)} images listed by times.txt exist")
        for problem in check_stamp_list([e.stamp for e in self.entries], times):
            log.warning("%s: %s (those frames will be skipped)", times, problem)
        self._P = self._read_calib()
        self.groundtruth = self._read_poses()

    def __len__(self) -> int:
        return len(self.entries)

    def _read_calib(self) -> np.ndarray | None:
        p = self.root / "calib.txt"
        if not p.exists():
            return None
        assert self.image_dir is not None
        key = "P2:" if self.image_dir.name == "image_2" else "P0:"
        for line in p.read_text().splitlines():
            if line.startswith(key):
                try:
                    vals = [float(x) for x in line[len(key) :].split()]
                except ValueError as exc:
                    raise InputError(p, f"{key} expected 12 numbers: {exc}") from exc
                if len(vals) != 12:
                    raise InputError(p, f"{key} expected 12 numbers, got {len(vals)}")
                return np.asarray(vals).reshape(3, 4)
        raise InputError(p, f"no {key} line for {self.image_dir.name}")

    def camera(self) -> PinholeCamera | None:
        if self._P is None:
            return None
        img = cv2.imread(str(self.entries[0].rgb), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise InputError(self.entries[0].rgb, "cannot decode image")
        P = self._P
        return PinholeCamera(float(P[0, 0]), float(P[1, 1]), float(P[0, 2]), float(P[1, 2]), img.shape[1], img.shape[0])

    def _read_poses(self) -> Trajectory | None:
        seq = self.root.name
        for cand in (self.root.parent.parent / "poses" / f"{seq}.txt", self.root / "poses.txt"):
            if cand.exists():
                data = np.loadtxt(cand, ndmin=2)
                if data.shape[1] != 12:
                    raise InputError(cand, f"expected 12 numbers per line, got {data.shape[1]}")
                poses = np.tile(np.eye(4), (len(data), 1, 1))
                poses[:, :3, :] = data.reshape(-1, 3, 4)
                if self._P is not None and self.image_dir is not None and self.image_dir.name == "image_2":
                    # P2 = K [I | t] with t = K^-1 P2[:, 3]: camera 2 sits at -t in camera 0's frame
                    cam0_T_cam2 = np.eye(4)
                    cam0_T_cam2[:3, 3] = -np.linalg.solve(self._P[:, :3], self._P[:, 3])
                    poses = poses @ cam0_T_cam2
                n = min(len(poses), len(self.entries))
                stamps = np.array([e.stamp for e in self.entries[:n]])
                return Trajectory(stamps, poses[:n])
        return None

    def mounting(self) -> Mounting | None:
        return Mounting(height=KITTI_CAMERA_HEIGHT)

    def read(self, entry: KittiEntry, with_depth: bool = False) -> Frame:
        return read_colour_frame(entry.rgb, entry.index, entry.stamp, self.groundtruth)

    def describe(self) -> list[str]:
        e = self.entries
        return [
            "format: KITTI odometry folder",
            f"frames: {len(e)} ({self.image_dir}), {e[0].stamp:.3f} .. {e[-1].stamp:.3f} s",
            f"camera: {'calib.txt' if self._P is not None else 'no calib.txt'}",
            f"mounting: KITTI default, {KITTI_CAMERA_HEIGHT} m, level",
            f"external poses: {'poses/<sequence>.txt' if self.groundtruth is not None else 'none'}",
        ]
