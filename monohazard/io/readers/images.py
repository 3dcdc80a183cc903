"""ROS image payloads to arrays: ``sensor_msgs/Image`` encodings and ``CompressedImage``."""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

COLOUR_ENCODINGS = ("mono8", "bgr8", "rgb8", "bgra8", "rgba8", "mono16", "8UC1", "8UC3")
BAYER_CODES = {
    "bayer_rggb8": cv2.COLOR_BayerRGGB2BGR,
    "bayer_bggr8": cv2.COLOR_BayerBGGR2BGR,
    "bayer_gbrg8": cv2.COLOR_BayerGBRG2BGR,
    "bayer_grbg8": cv2.COLOR_BayerGRBG2BGR,
}
DEPTH_ENCODINGS = ("16UC1", "32FC1")


class ImageDecodeError(ValueError):
    """A payload that cannot be turned into an image; the message says why."""


def _rows(
    data: NDArray[np.uint8], height: int, width: int, step: int, itemsize: int, channels: int
) -> NDArray[np.uint8]:
    row_bytes = width * itemsize * channels
    if step < row_bytes:
        raise ImageDecodeError(f"step {step} is smaller than width x pixel size ({row_bytes})")
    if data.size < step * height:
        raise ImageDecodeError(f"data has {data.size} bytes, expected step x height = {step * height}")
    return np.ascontiguousarray(data[: step * height].reshape(height, step)[:, :row_bytes])


def decode_image(
    encoding: str, height: int, width: int, step: int, data: NDArray[np.uint8], is_bigendian: bool = False
) -> NDArray[np.uint8]:
    """A ``sensor_msgs/Image`` as a BGR uint8 image (H, W, 3).

    Encodings: mono8, 8UC1, mono16 (scaled to 8 bits), bgr8, 8UC3, rgb8, bgra8, rgba8 and the
    four 8-bit Bayer patterns.

    Raises
    ------
    ImageDecodeError
        Unsupported encoding or inconsistent size fields.
    """
    buf = (
        np.frombuffer(bytes(memoryview(data)), dtype=np.uint8)
        if not isinstance(data, np.ndarray)
        else data.view(np.uint8).ravel()
    )
    if encoding in ("mono8", "8UC1"):
        gray = _rows(buf, height, width, step, 1, 1).reshape(height, width)
        return np.asarray(cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    if encoding == "mono16":
        raw = _rows(buf, height, width, step, 2, 1).view(">u2" if is_bigendian else "<u2").reshape(height, width)
        gray8 = (raw.astype(np.uint32) >> 8).astype(np.uint8)
        return np.asarray(cv2.cvtColor(gray8, cv2.COLOR_GRAY2BGR), dtype=np.uint8)
    if encoding in BAYER_CODES:
        raw8 = _rows(buf, height, width, step, 1, 1).reshape(height, width)
        return np.asarray(cv2.cvtColor(raw8, BAYER_CODES[encoding]), dtype=np.uint8)
    channels = {"bgr8": 3, "8UC3": 3, "rgb8": 3, "bgra8": 4, "rgba8": 4}.get(encoding)
    if channels is None:
        raise ImageDecodeError(
            f"encoding {encoding!r} is not supported; expected one of "
            f"{', '.join(COLOUR_ENCODINGS + tuple(BAYER_CODES))} (depth: {', '.join(DEPTH_ENCODINGS)})"
        )
    img = _rows(buf, height, width, step, 1, channels).reshape(height, width, channels)
    if encoding == "rgb8":
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_RGB2BGR), dtype=np.uint8)
    if encoding == "rgba8":
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_RGBA2BGR), dtype=np.uint8)
    if encoding == "bgra8":
        return np.asarray(cv2.cvtColor(img, cv2.COLOR_BGRA2BGR), dtype=np.uint8)
    return img


def decode_depth(
    encoding: str, height: int, width: int, step: int, data: NDArray[np.uint8], is_bigendian: bool = False
) -> NDArray[np.float32]:
    """A depth ``sensor_msgs/Image`` in metres (H, W) float32: 16UC1 is millimetres (REP 118), 32FC1 metres.

    0 and NaN mean no reading.
    """
    buf = (
        np.frombuffer(bytes(memoryview(data)), dtype=np.uint8)
        if not isinstance(data, np.ndarray)
        else data.view(np.uint8).ravel()
    )
    if encoding in ("16UC1", "mono16"):
        raw = _rows(buf, height, width, step, 2, 1).view(">u2" if is_bigendian else "<u2").reshape(height, width)
        return (raw.astype(np.float32) / np.float32(1000.0)).astype(np.float32)
    if encoding == "32FC1":
        f = _rows(buf, height, width, step, 4, 1).view(">f4" if is_bigendian else "<f4").reshape(height, width)
        return np.asarray(f, dtype=np.float32)
    raise ImageDecodeError(f"depth encoding {encoding!r} is not supported; expected 16UC1 (mm) or 32FC1 (m)")


def decode_compressed(fmt: str, data: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """A ``sensor_msgs/CompressedImage`` (jpeg / png) as a BGR uint8 image (H, W, 3)."""
    buf = (
        np.frombuffer(bytes(memoryview(data)), dtype=np.uint8)
        if not isinstance(data, np.ndarray)
        else data.view(np.uint8).ravel()
    )
    if "compressedDepth" in fmt:
        raise ImageDecodeError(f"format {fmt!r} is a depth image; give it as the depth topic")
    img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    if img is None:
        raise ImageDecodeError(f"cannot decode {fmt or 'compressed'} payload of {buf.size} bytes")
    return np.asarray(img, dtype=np.uint8)


def decode_compressed_depth(fmt: str, data: NDArray[np.uint8]) -> NDArray[np.float32]:
    """A ``compressedDepth`` CompressedImage (image_transport: 12-byte header + 16-bit PNG, mm) in metres."""
    buf = (
        np.frombuffer(bytes(memoryview(data)), dtype=np.uint8)
        if not isinstance(data, np.ndarray)
        else data.view(np.uint8).ravel()
    )
    png = buf[12:] if "compressedDepth" in fmt else buf
    raw = cv2.imdecode(png, cv2.IMREAD_UNCHANGED)
    if raw is None or raw.ndim != 2:
        raise ImageDecodeError(f"cannot decode depth payload of format {fmt!r}")
    if raw.dtype == np.uint16:
        return (raw.astype(np.float32) / np.float32(1000.0)).astype(np.float32)
    return np.asarray(raw, dtype=np.float32)
