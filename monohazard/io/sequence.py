"""Reading camera sequences: TUM RGB-D style folders and plain image folders."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml
from numpy.typing import NDArray

from monohazard.errors import ConfigError, InputError
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera, load_camera_info, parse_mounting
from monohazard.io.readers.naming import natural_sorted
from monohazard.io.trajectory import Trajectory, load_tum_trajectory
from monohazard.io.validate import check_camera, check_frame_image, check_mounting, check_stamp_list

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".ppm", ".pgm")


class FrameReadError(InputError):
    """One frame of a sequence could not be read; earlier frames are unaffected."""

    def __init__(self, path: str | Path, index: int, message: str) -> None:
        self.index = index
        super().__init__(path, f"frame {index}: {message}")


@dataclass(frozen=True)
class FrameEntry:
    """Where one frame's data lives (nothing loaded yet)."""

    index: int
    stamp: float
    rgb: Path
    depth: Path | None


def _read_list(path: Path) -> list[tuple[float, str]]:
    """Parse a TUM ``timestamp filename`` list."""
    try:
        lines = path.read_text().splitlines()
    except OSError as exc:
        raise InputError(path, f"cannot read: {exc.strerror}") from exc
    rows: list[tuple[float, str]] = []
    for n, line in enumerate(lines, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.split()
        if len(parts) < 2:
            raise InputError(path, f"line {n}: expected 'timestamp filename', got {s!r}")
        try:
            rows.append((float(parts[0]), parts[1]))
        except ValueError as exc:
            raise InputError(path, f"line {n}: timestamp {parts[0]!r} is not a number") from exc
    return rows


class Sequence:
    """A camera sequence on disk.

    A folder with ``rgb.txt`` is read TUM-style; otherwise every image file in the folder
    (in natural order of the names: ``frame_2`` before ``frame_10``) is a frame, at ``fps``
    from ``sequence.yaml`` (default 30).

    Attributes
    ----------
    root : Path
    entries : list of FrameEntry
    depth_scale : float
        Depth PNG value per metre.
    groundtruth : Trajectory or None
        ``world_T_cam`` if ``groundtruth.txt`` exists.
    """

    def __init__(self, root: str | Path, max_pose_gap: float = 0.5) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            raise InputError(self.root, "input is not a folder")
        meta = self._read_meta()
        self.depth_scale = float(meta.get("depth_scale", 5000.0))
        self.missing = 0
        self.colour: bool | None = None  # set by the first frame read: grey frames in a colour sequence are refused
        fps = float(meta.get("fps", 30.0))
        rgb_list = self.root / "rgb.txt"
        if rgb_list.exists():
            self.entries = self._tum_entries(rgb_list)
        else:
            # natural order: frame_2 before frame_10
            files = natural_sorted([p for p in self.root.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES])
            if not files:
                raise InputError(self.root, "no rgb.txt and no image files (.png, .jpg, ...) in folder")
            self.entries = [FrameEntry(i, i / fps, f, None) for i, f in enumerate(files)]
        if not self.entries:
            raise InputError(rgb_list, "no frames listed")
        gt = self.root / "groundtruth.txt"
        self.groundtruth: Trajectory | None = load_tum_trajectory(gt, max_pose_gap) if gt.exists() else None

    def _read_meta(self) -> dict[str, float]:
        p = self.root / "sequence.yaml"
        if not p.exists():
            return {}
        try:
            doc = yaml.safe_load(p.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(p, f"not valid YAML: {exc}") from exc
        if not isinstance(doc, dict):
            raise ConfigError(p, "expected a mapping")
        out: dict[str, float] = {}
        for key in ("depth_scale", "fps"):
            if key in doc:
                try:
                    out[key] = float(doc[key])
                except (TypeError, ValueError) as exc:
                    raise ConfigError(p, f"{key}: expected a number, got {doc[key]!r}") from exc
                if out[key] <= 0:
                    raise ConfigError(p, f"{key}: expected > 0, got {out[key]}")
        return out

    def _tum_entries(self, rgb_list: Path) -> list[FrameEntry]:
        rgb = _read_list(rgb_list)
        depth_rows: list[tuple[float, str]] = []
        dl = self.root / "depth.txt"
        if dl.exists():
            depth_rows = _read_list(dl)
        dstamps = np.array([s for s, _ in depth_rows])
        entries = []
        # File order is kept: duplicated / backward stamps are gated frame by frame by the runner
        # (monohazard.io.validate.StampGate), never silently re-sorted.
        problems = check_stamp_list([s for s, _ in rgb], rgb_list)
        if problems:
            log.warning("%s: %s (those frames will be skipped)", rgb_list, ", ".join(problems))
        present = [(s, n) for s, n in rgb if (self.root / n).exists()]
        self.missing = len(rgb) - len(present)
        if self.missing:
            log.warning(
                "%s lists %d image(s) that are not in the folder; reading the %d present",
                rgb_list,
                self.missing,
                len(present),
            )
        for i, (stamp, name) in enumerate(present):
            dpath = None
            if len(dstamps):
                k = int(np.argmin(np.abs(dstamps - stamp)))
                if abs(dstamps[k] - stamp) < 0.02:
                    dpath = self.root / depth_rows[k][1]
            entries.append(FrameEntry(i, stamp, self.root / name, dpath))
        return entries

    def __len__(self) -> int:
        return len(self.entries)

    def camera(self) -> PinholeCamera | None:
        """Intrinsics from ``camera_info.yaml`` in the folder, if present."""
        p = self.root / "camera_info.yaml"
        return check_camera(load_camera_info(p), p) if p.exists() else None

    def mounting(self) -> Mounting | None:
        """Mounting from ``mounting.yaml`` in the folder, if present."""
        p = self.root / "mounting.yaml"
        if not p.exists():
            return None
        try:
            doc = yaml.safe_load(p.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(p, f"not valid YAML: {exc}") from exc
        return check_mounting(parse_mounting(doc, p), p)

    def read(self, entry: FrameEntry, with_depth: bool = False) -> Frame:
        """Load one frame.

        Raises
        ------
        FrameReadError
            The image (or depth) file is missing or cannot be decoded.
        """
        if not entry.rgb.exists():
            raise FrameReadError(entry.rgb, entry.index, "file missing")
        raw = cv2.imread(str(entry.rgb), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise FrameReadError(entry.rgb, entry.index, "cannot decode image")
        # 8-bit only; the first decoded frame says whether the sequence is colour (then grey frames are refused)
        if self.colour is None:
            self.colour = raw.ndim == 3 and raw.shape[2] >= 3
        img = check_frame_image(raw, entry.rgb, entry.index, colour=self.colour)
        gray = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        depth: NDArray[np.float32] | None = None
        if with_depth and entry.depth is not None:
            raw = cv2.imread(str(entry.depth), cv2.IMREAD_UNCHANGED)
            if raw is None or raw.ndim != 2:
                raise FrameReadError(entry.depth, entry.index, "cannot decode 16-bit depth PNG")
            depth = raw.astype(np.float32) / np.float32(self.depth_scale)
        pose = None
        if self.groundtruth is not None:
            P, ok = self.groundtruth.at([entry.stamp])
            if ok[0]:
                pose = P[0]
        return Frame(
            index=entry.index,
            stamp=entry.stamp,
            image=np.asarray(img, dtype=np.uint8),
            gray=np.asarray(gray, dtype=np.uint8),
            depth=depth,
            world_T_cam=pose,
            source=str(entry.rgb),
        )

    def describe(self) -> list[str]:
        """Lines for ``monohazard inspect``."""
        e = self.entries
        kind = "TUM RGB-D folder (rgb.txt)" if (self.root / "rgb.txt").exists() else "image folder (natural order)"
        return [
            f"format: {kind}",
            f"frames: {len(e)}, {e[0].stamp:.3f} .. {e[-1].stamp:.3f} s; first {e[0].rgb.name}, last {e[-1].rgb.name}",
            f"depth: {'depth.txt' if any(x.depth for x in e) else 'none'}",
            f"external poses: {'groundtruth.txt' if self.groundtruth is not None else 'none'}",
        ]

    def frames(self, with_depth: bool = False, start: int = 0, stop: int | None = None) -> Iterator[Frame]:
        """Iterate frames in order (loading lazily)."""
        for e in self.entries[start:stop]:
            yield self.read(e, with_depth)
