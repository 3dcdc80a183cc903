"""map_server maps (YAML + PGM) and per-frame grid archives."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np
import yaml
from numpy.typing import NDArray

from monohazard.errors import InputError


@contextlib.contextmanager
def atomic_output(path: Path) -> Iterator[BinaryIO]:
    """Open a temporary file next to ``path``; on success it is flushed to disk and renamed
    onto ``path`` (``os.replace``, atomic on POSIX). On an exception, or a kill at any moment,
    ``path`` keeps its previous complete content (or stays absent); a kill -9 may leave a
    ``.<name>.tmp-<pid>`` file behind, never a half-written ``path``.
    """
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with tmp.open("wb") as fh:
            yield fh
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through :func:`atomic_output`."""
    with atomic_output(path) as fh:
        fh.write(data)


def write_pgm(path: Path, image: NDArray[np.uint8]) -> None:
    """Binary PGM (P5) of an 8-bit image, row 0 at the top (written atomically)."""
    h, w = image.shape
    with atomic_output(path) as fh:
        fh.write(f"P5\n{w} {h}\n255\n".encode("ascii"))
        fh.write(np.ascontiguousarray(image, dtype=np.uint8).tobytes())


def read_pgm(path: Path) -> NDArray[np.uint8]:
    """Read a binary PGM (P5, maxval 255) written by :func:`write_pgm`.

    The header is ``P5``, width, height, maxval separated by whitespace (``#`` comments allowed),
    then exactly one whitespace byte: pixel bytes that happen to be whitespace (9..13, 32) are
    data, not separators.
    """
    data = path.read_bytes()
    tokens: list[bytes] = []
    i = 0
    while len(tokens) < 4 and i < len(data):
        c = data[i : i + 1]
        if c == b"#":
            while i < len(data) and data[i : i + 1] not in (b"\n", b"\r"):
                i += 1
        elif c.isspace():
            i += 1
        else:
            j = i
            while j < len(data) and not data[j : j + 1].isspace():
                j += 1
            tokens.append(data[i:j])
            i = j
    if len(tokens) < 4 or tokens[0] != b"P5" or tokens[3] != b"255":
        raise InputError(path, "expected a binary PGM (P5) with maxval 255")
    w, h = int(tokens[1]), int(tokens[2])
    pix = np.frombuffer(data[i + 1 : i + 1 + w * h], np.uint8)  # one whitespace byte after maxval
    if pix.size != w * h:
        raise InputError(path, f"truncated PGM: expected {w * h} pixels, got {pix.size}")
    return pix.reshape(h, w)


def write_occupancy_map(
    stem: Path,
    occupancy: NDArray[np.int8],
    resolution: float,
    origin_xy: tuple[float, float],
    frame_id: str = "odom",
) -> Path:
    """Write an OccupancyGrid as a map_server map in ``mode: raw``.

    Raw mode stores the OccupancyGrid value itself in each pixel (0..100, 255 = -1 unknown),
    so ``nav2_map_server`` and ROS 1 ``map_server`` reload exactly the published grid
    (docs/COSTMAP.md). Grid row 0 (lowest y) becomes the bottom PGM row; ``origin`` is the
    lower-left corner in ``frame_id``'s frame. Neither map_server reads a frame from the YAML
    (both publish in their ``frame_id`` parameter, default "map"), so the frame is written as a
    comment that says which parameter to set. Returns the YAML path.
    """
    stem.parent.mkdir(parents=True, exist_ok=True)
    pix = np.where(occupancy < 0, 255, occupancy).astype(np.uint8)
    pgm = stem.with_suffix(".pgm")
    write_pgm(pgm, np.flipud(pix))
    meta = {
        "image": pgm.name,
        "mode": "raw",
        "resolution": float(resolution),
        "origin": [float(origin_xy[0]), float(origin_xy[1]), 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.25,
    }
    header = (
        f"# monohazard hazard map, frame {frame_id!r}: map_server ignores frames in this file; start it\n"
        f"# with the parameter frame_id:={frame_id} (ROS 1: _frame_id:={frame_id}). mode: raw keeps the\n"
        "# OccupancyGrid values (-1 unknown, 0 free, 1..99 graded, 100 lethal); see docs/COSTMAP.md.\n"
    )
    out = stem.with_suffix(".yaml")
    atomic_write_bytes(out, (header + yaml.safe_dump(meta, sort_keys=False)).encode())
    return out


def read_occupancy_map(yaml_path: Path) -> tuple[NDArray[np.int8], float, tuple[float, float]]:
    """Inverse of :func:`write_occupancy_map`: (occupancy, resolution, origin_xy)."""
    meta = yaml.safe_load(yaml_path.read_text())
    if not isinstance(meta, dict) or meta.get("mode") != "raw":
        raise InputError(yaml_path, "expected a map_server YAML with mode: raw")
    pix = np.flipud(read_pgm(yaml_path.parent / str(meta["image"])))
    occ = np.where(pix == 255, -1, pix).astype(np.int8)
    return occ, float(meta["resolution"]), (float(meta["origin"][0]), float(meta["origin"][1]))
