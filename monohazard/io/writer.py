"""The one writer of sequence folders (TUM RGB-D layout, docs/DATASET.md).

Every generator of datasets (the MuJoCo scenes of :mod:`monohazard.sim.render`, the synthetic
floor sequences of :mod:`monohazard.sim.floor_plane`, the analytic test scenes) writes through
:class:`SequenceWriter`, so the folder layout, file names, stamp format and depth encoding are
defined once:

- ``rgb/<stamp>.png`` (+ ``rgb.txt``): colour (H, W, 3, RGB order in memory) or grey (H, W);
- ``depth/<stamp>.png`` (+ ``depth.txt``): 16-bit PNG, depth along the optical axis in units
  of 1 / ``depth_scale`` metres (0 = no reading);
- ``masks/<stamp>.png`` (+ ``masks.txt``): per-pixel ground-truth codes (uint8);
- ``groundtruth.txt``: ``world_T_cam`` (OpenCV optical frame) per stamp, TUM format;
- ``camera_info.yaml`` (ROS camera_calibration + ``D``), ``mounting.yaml``, ``sequence.yaml``.

Stamps are written as ``%.6f`` seconds, both in file names and in the lists.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from monohazard.geometry.camera import Mounting, PinholeCamera, camera_info_dict
from monohazard.geometry.transforms import to_tum


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file renamed into place."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


_LISTS = {
    "rgb": "# color images\n# timestamp filename\n",
    "depth": "# depth maps (16-bit PNG, 1/depth_scale m)\n# timestamp filename\n",
    "masks": "# per-pixel ground-truth codes (grid codes)\n# timestamp filename\n",
}


def write_camera_info(path: Path, camera: PinholeCamera, name: str = "camera") -> None:
    """``camera_info.yaml``: ROS camera_calibration fields plus the CameraInfo ``D`` list.

    ``distortion_model`` is ``plumb_bob``; ``D`` = ``distortion_coefficients.data`` =
    (k1, k2, p1, p2, k3) of OpenCV, zero for an ideal pinhole.
    """
    info = camera_info_dict(camera, name)
    info["D"] = [float(d) for d in (camera.dist or (0.0, 0.0, 0.0, 0.0, 0.0))]
    atomic_write_text(path, yaml.safe_dump(info, sort_keys=False))


def mounting_dict(mounting: Mounting) -> dict[str, float]:
    """``mounting.yaml`` content (metres, radians)."""
    return {
        "height": mounting.height,
        "pitch": mounting.pitch,
        "roll": mounting.roll,
        "yaw": mounting.yaw,
        "x": mounting.x,
        "y": mounting.y,
    }


class SequenceWriter:
    """Writes one sequence folder frame by frame; :meth:`close` writes the lists and metadata.

    Parameters
    ----------
    root : str or Path
        Created if missing. PNGs already in its ``rgb/``, ``depth/`` and ``masks/`` are removed
        (no stale frames from an earlier, longer run).
    depth_scale : float
        Depth PNG units per metre (1000: millimetres).
    """

    def __init__(self, root: str | Path, depth_scale: float = 1000.0) -> None:
        self.root = Path(root)
        self.depth_scale = float(depth_scale)
        self.lines: dict[str, list[str]] = {"rgb": [], "depth": [], "masks": []}
        self.poses: list[tuple[str, NDArray[np.float64]]] = []
        self.root.mkdir(parents=True, exist_ok=True)
        for sub in ("rgb", "depth", "masks"):
            d = self.root / sub
            if d.is_dir():
                for old in d.glob("*.png"):
                    old.unlink()

    def _image(self, sub: str, stamp: str, img: NDArray[Any]) -> None:
        (self.root / sub).mkdir(exist_ok=True)
        if not cv2.imwrite(str(self.root / sub / f"{stamp}.png"), img):
            raise OSError(f"{self.root / sub / stamp}.png: cannot write the image")
        self.lines[sub].append(f"{stamp} {sub}/{stamp}.png")

    def add(
        self,
        stamp: float,
        rgb: NDArray[np.uint8],
        depth_m: NDArray[np.floating[Any]] | None = None,
        mask: NDArray[np.uint8] | None = None,
        world_T_cam: NDArray[np.float64] | None = None,
    ) -> NDArray[np.float64] | None:
        """Write one frame.

        Parameters
        ----------
        stamp : float
            Seconds.
        rgb : ndarray of uint8, shape (H, W, 3) RGB or (H, W) grey
        depth_m : ndarray, shape (H, W), optional
            Depth along the optical axis, metres (non-finite or beyond the PNG range: 0).
        mask : ndarray of uint8, shape (H, W), optional
        world_T_cam : ndarray, shape (4, 4), optional
            Ground-truth pose of the optical frame.

        Returns
        -------
        ndarray or None
            The depth as stored (quantised, metres), if a depth was given.
        """
        s = f"{stamp:.6f}"
        img = np.asarray(rgb)
        self._image("rgb", s, img[..., ::-1] if img.ndim == 3 else img)
        stored = None
        if depth_m is not None:
            d = np.round(np.asarray(depth_m, np.float64) * self.depth_scale)
            d[~np.isfinite(d) | (d > 65535) | (d < 0)] = 0
            d16 = d.astype(np.uint16)
            self._image("depth", s, d16)
            stored = d16.astype(np.float64) / self.depth_scale
        if mask is not None:
            self._image("masks", s, np.asarray(mask, np.uint8))
        if world_T_cam is not None:
            self.poses.append((s, np.asarray(world_T_cam, np.float64)))
        return stored

    def add_mask(self, stamp: float, mask: NDArray[np.uint8]) -> None:
        """Write the ground-truth code image (H, W) of a frame already added."""
        self._image("masks", f"{stamp:.6f}", np.asarray(mask, np.uint8))

    def close(
        self,
        camera: PinholeCamera,
        mounting: Mounting | None = None,
        meta: dict[str, Any] | None = None,
        camera_name: str = "camera",
    ) -> Path:
        """Write the lists, ``groundtruth.txt``, ``camera_info.yaml``, ``mounting.yaml`` and
        ``sequence.yaml`` (``depth_scale`` + ``meta``); returns the folder."""
        for sub, lines in self.lines.items():
            if lines:
                atomic_write_text(self.root / f"{sub}.txt", _LISTS[sub] + "".join(ln + "\n" for ln in lines))
        if self.poses:
            atomic_write_text(
                self.root / "groundtruth.txt",
                "# world_T_cam (OpenCV optical frame)\n# timestamp tx ty tz qx qy qz qw\n"
                + "".join(s + " " + " ".join(f"{v:.9f}" for v in to_tum(T)) + "\n" for s, T in self.poses),
            )
        write_camera_info(self.root / "camera_info.yaml", camera, camera_name)
        if mounting is not None:
            atomic_write_text(self.root / "mounting.yaml", yaml.safe_dump(mounting_dict(mounting), sort_keys=False))
        doc: dict[str, Any] = {"depth_scale": self.depth_scale, "frames": len(self.lines["rgb"])}
        doc.update(meta or {})
        atomic_write_text(self.root / "sequence.yaml", yaml.safe_dump(doc, sort_keys=False))
        return self.root
