"""Checks at the input boundary: camera_info, mounting, time stamps and decoded frames.

Every check raises a one-line error naming the file (or config section) and the field, so a
bad calibration or a broken recording is refused before it can turn into a wrong map. The
policy each check enforces is documented in docs/SAFETY.md.

* :func:`check_camera` -- intrinsics finite, focal lengths positive, principal point inside
  the image.
* :func:`check_camera_matches_image` -- the calibrated image size is the size of the frames.
* :func:`check_mounting` -- mounting finite, pitch and roll within the range the ground-plane
  geometry supports.
* :class:`StampGate` -- per frame: a time stamp must be finite and strictly after the last
  accepted one (duplicated / backward stamps are rejected, never re-sorted); gaps are reported.
* :func:`check_frame_image` -- the decoded image is 8-bit colour (or what was expected).
* :class:`ImageQualityGate` -- per frame: not too dark, not over-exposed, not uniform, not
  blurred or noisy compared with the recent frames; exposure jumps reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from monohazard.errors import ConfigError, InputError
from monohazard.geometry.camera import Mounting, PinholeCamera

#: Largest downward pitch / roll (degrees) the floor-plane geometry is valid for: beyond it
#: the horizon leaves the image or the camera looks at the sky.
MAX_PITCH_DEG = 60.0
MAX_ROLL_DEG = 30.0
#: Smallest image (width, height) accepted: below it a drop-off edge 3 m ahead spans under a pixel.
MIN_IMAGE_SIZE = (64, 48)


#: Per-frame event lists (stamp gaps, exposure jumps) keep their first and last this many entries;
#: the counts are exact. A run with many faulty frames keeps flat memory.
MAX_LISTED_EACH_END = 50


def keep_ends(items: list[Any], n: int = MAX_LISTED_EACH_END) -> None:
    """Drop the middle of ``items`` in place, keeping its first ``n`` and last ``n`` entries."""
    if len(items) > 2 * n:
        del items[n : len(items) - n]


class FrameRejectedError(InputError):
    """One frame was refused by a check (bad stamp, wrong size, wrong pixel format).

    The run skips the frame and goes on; ``reason`` is what the run records.
    """

    def __init__(self, path: str | Path, index: int, reason: str) -> None:
        self.index = index
        self.reason = reason
        super().__init__(path, f"frame {index}: {reason}")


def _finite(value: float) -> bool:
    return math.isfinite(float(value))


def check_camera(camera: PinholeCamera, source: str | Path) -> PinholeCamera:
    """Refuse intrinsics that cannot describe a real camera.

    Parameters
    ----------
    camera : PinholeCamera
    source : str or Path
        The camera_info file (or config section) the intrinsics came from, named in the error.

    Raises
    ------
    ConfigError
        ``<source>: camera_info.<field>: ...`` for a non-finite value, a focal length <= 0 or
        a principal point outside the image.
    """
    for name in ("fx", "fy", "cx", "cy"):
        v = float(getattr(camera, name))
        if not _finite(v):
            raise ConfigError(source, f"camera_info.{name}: expected a finite number, got {v}")
    for name in ("fx", "fy"):
        if not float(getattr(camera, name)) > 0:
            raise ConfigError(source, f"camera_info.{name}: expected > 0 pixels, got {getattr(camera, name)}")
    if not all(_finite(d) for d in camera.dist):
        raise ConfigError(source, f"camera_info.distortion_coefficients: expected finite numbers, got {camera.dist}")
    if camera.width < MIN_IMAGE_SIZE[0] or camera.height < MIN_IMAGE_SIZE[1]:
        raise ConfigError(
            source,
            f"camera_info.image_width/image_height: {camera.width}x{camera.height} is below the "
            f"{MIN_IMAGE_SIZE[0]}x{MIN_IMAGE_SIZE[1]} minimum (too few pixels to see a drop-off)",
        )
    if not (0.0 <= camera.cx <= camera.width - 1):
        raise ConfigError(source, f"camera_info.cx: {camera.cx} is outside the image (0..{camera.width - 1} px)")
    if not (0.0 <= camera.cy <= camera.height - 1):
        raise ConfigError(source, f"camera_info.cy: {camera.cy} is outside the image (0..{camera.height - 1} px)")
    return camera


def check_camera_matches_image(camera: PinholeCamera, image_shape: tuple[int, ...], source: str | Path) -> None:
    """The calibration's image size must be the size of the sequence's images.

    Raises
    ------
    ConfigError
        Naming the camera_info file and ``image_width`` / ``image_height``.
    """
    h, w = int(image_shape[0]), int(image_shape[1])
    if (w, h) != (camera.width, camera.height):
        raise ConfigError(
            source,
            f"camera_info.image_width/image_height: calibration is {camera.width}x{camera.height}, "
            f"the sequence's first image is {w}x{h}",
        )


def check_mounting(mounting: Mounting, source: str | Path) -> Mounting:
    """Refuse a mounting the ground-plane geometry cannot work with.

    ``pitch`` (downward tilt) must lie within +-60 degrees and ``roll`` within +-30 degrees
    (radians in :class:`Mounting`); every value must be finite.

    Raises
    ------
    ConfigError
        ``<source>: mounting.<field>: ...``.
    """
    for name in ("height", "pitch", "roll", "yaw", "x", "y"):
        v = float(getattr(mounting, name))
        if not _finite(v):
            raise ConfigError(source, f"mounting.{name}: expected a finite number, got {v}")
    for name, limit in (("pitch", MAX_PITCH_DEG), ("roll", MAX_ROLL_DEG)):
        v = float(getattr(mounting, name))
        if abs(math.degrees(v)) > limit:
            raise ConfigError(
                source,
                f"mounting.{name}: {v:.4f} rad ({math.degrees(v):.1f} deg) is outside +-{limit:.0f} deg "
                "(angles in mounting.yaml are radians)",
            )
    if abs(mounting.yaw) > math.pi + 1e-9:
        raise ConfigError(source, f"mounting.yaw: {mounting.yaw} rad is outside +-pi")
    return mounting


@dataclass
class StampGate:
    """Per-frame time-stamp policy.

    A frame is accepted when its stamp is finite and strictly later than the last accepted
    frame's stamp. Duplicated and backward stamps are **rejected** (the frame is skipped and
    named), never re-sorted: re-sorting gives an image the pose of another moment. A forward
    gap larger than ``max_gap`` seconds is accepted but recorded (``gaps``): the odometry's
    plausibility gate scales with the elapsed time, and the summary names the gap. A step
    longer than ``irregular_factor`` x the nominal interval (median of the first intervals)
    counts the frames that are missing (``dropped``).

    Attributes
    ----------
    max_gap : float
        Seconds; a larger step between accepted frames is a gap.
    gaps : list of (int, float)
        (frame index, seconds since the previous accepted frame).
    """

    max_gap: float = 1.0
    last: float | None = None
    irregular_factor: float = 1.5

    def __post_init__(self) -> None:
        self.gaps: list[tuple[int, float]] = []  # the first and last MAX_LISTED_EACH_END
        self.gap_count = 0
        self.longest_gap = 0.0
        self.dropped = 0  # frames missing between accepted frames, from the nominal frame interval
        self._intervals: list[float] = []

    def check(self, index: int, stamp: float, source: str | Path) -> None:
        """Accept the stamp or raise :class:`FrameRejectedError`."""
        if not _finite(stamp):
            raise FrameRejectedError(source, index, f"time stamp is {stamp}")
        if self.last is not None:
            dt = stamp - self.last
            if dt == 0:
                raise FrameRejectedError(source, index, f"time stamp {stamp:.6f} duplicates the previous frame's")
            if dt < 0:
                raise FrameRejectedError(
                    source, index, f"time stamp {stamp:.6f} is {-dt:.3f} s before the previous frame's"
                )
            if dt > self.max_gap:
                self.gap_count += 1
                self.longest_gap = max(self.longest_gap, dt)
                self.gaps.append((index, dt))
                keep_ends(self.gaps)
            if len(self._intervals) >= 5:
                nominal = float(np.median(self._intervals))
                if dt > self.irregular_factor * nominal:
                    self.dropped += max(round(dt / nominal) - 1, 1)
            if len(self._intervals) < 15:
                self._intervals.append(dt)
        self.last = stamp


def check_stamp_list(stamps: list[float], source: str | Path) -> list[str]:
    """Describe the problems of a whole stamp list (for a warning when a sequence is opened).

    Returns one short description per kind of problem (empty when the list is strictly
    increasing and finite). The frames themselves are gated one by one by :class:`StampGate`.
    """
    t = np.asarray(stamps, dtype=np.float64)
    out: list[str] = []
    bad = ~np.isfinite(t)
    if bad.any():
        out.append(f"{int(bad.sum())} non-finite time stamp(s)")
    d = np.diff(t[~bad])
    if (d == 0).any():
        out.append(f"{int((d == 0).sum())} duplicated time stamp(s)")
    if (d < 0).any():
        out.append(f"{int((d < 0).sum())} backward time stamp(s)")
    return out


def check_frame_image(
    raw: NDArray[np.generic], path: str | Path, index: int, colour: bool = True
) -> NDArray[np.uint8]:
    """Check a decoded image (as read with ``cv2.IMREAD_UNCHANGED``) and return it as 8-bit BGR.

    Raises
    ------
    FrameRejectedError
        For an empty image, a pixel type other than 8-bit, or a grey image where colour was
        expected (``colour=True``). Silent conversion would change what the cues see (a 16-bit
        image scaled down is nearly black; a grey one has no colour for the colour cues).
    """
    if raw.size == 0 or raw.ndim not in (2, 3):
        raise FrameRejectedError(path, index, f"decoded image has shape {raw.shape}")
    if raw.dtype != np.uint8:
        raise FrameRejectedError(path, index, f"expected 8-bit pixels, got {raw.dtype} ({raw.dtype.itemsize * 8}-bit)")
    channels = 1 if raw.ndim == 2 else raw.shape[2]
    if channels == 1:
        if colour:
            raise FrameRejectedError(path, index, "grey image where the sequence is colour")
        return np.repeat(raw.reshape(raw.shape[0], raw.shape[1], 1), 3, axis=2)
    if channels == 4:
        return np.ascontiguousarray(raw[:, :, :3])
    if channels != 3:
        raise FrameRejectedError(path, index, f"expected 3 colour channels, got {channels}")
    return np.asarray(raw, dtype=np.uint8)


#: Parameters that make :class:`ImageQualityGate` the gate of session 3 (for A/B comparisons).
SESSION3_GATE: dict[str, Any] = {
    "dark_mean": 25.0,
    "dim_mean": 25.0,
    "repeat_ref_std": 0.0,
    "detail_statistic": "median",
}


def textured_fraction(gray: NDArray[np.floating], window: int, min_std: float) -> float:
    """Fraction of pixels whose grey-level std over a ``window`` x ``window`` box is >= ``min_std``.

    ``gray`` (H, W) in grey levels. The box statistics use reflected borders.
    """
    import cv2

    f = np.asarray(gray, np.float32)
    m = cv2.boxFilter(f, -1, (window, window))
    m2 = cv2.boxFilter(f * f, -1, (window, window))
    var = m2 - m * m  # E[x^2] - E[x]^2, clipped below at 0 against rounding
    return float(np.count_nonzero(var >= min_std * min_std)) / var.size


@dataclass
class ImageQualityGate:
    """Per-frame image health: frames the cues cannot read reliably are refused.

    Measures on the grey image: mean brightness, standard deviation, the textured fraction
    (pixels whose local std over a ``texture_window`` x ``texture_window`` box is at least
    ``texture_std`` grey levels) and the detail ratio ``r = mean |I - G_1 * I| / mean``
    (high-frequency content per unit brightness: exposure invariant, low for blur, high for
    sensor noise). A frame is refused when

    * mean < ``dark_mean`` (lens cap, unlit room) or mean > ``bright_mean`` (over-exposed);
    * it is dim (mean below ``dim_mean``) and less than ``min_textured`` of its pixels are
      textured ("no texture": too dark to read). A dim frame with texture is processed: a dim
      room is not a fault;
    * it is not dim and std < ``min_std`` (a uniform frame: a featureless wall, a blocked lens);
    * after ``warmup`` accepted frames, r < ``blur_ratio`` x or > ``noise_ratio`` x the median r of
      the last ``history`` accepted frames (blurred / noisy). After ``rebaseline`` consecutive
      relative refusals the reference is rebuilt (the scene itself changed).

    A frame identical to the last accepted one (mean absolute difference below ``repeat_mad``
    grey levels, scaled down with the image's contrast for frames of grey std below
    ``repeat_ref_std``: in a dim room a moving camera changes few grey levels; a frozen camera
    driver, or a standing robot with a noiseless camera) is refused too: it carries no new
    information, and integrating it again would count the same evidence twice. A brightness
    step of more than ``exposure_step`` x between accepted frames is not refused but reported
    (``exposure_jumps``).

    ``ImageQualityGate(**SESSION3_GATE)`` is the gate as it was until session 3 (mean grey < 25
    refused as dark, repeat threshold not scaled, median detail ratio), kept for comparisons.
    """

    dark_mean: float = 10.0
    dim_mean: float = 25.0
    texture_std: float = 1.0
    texture_window: int = 5
    min_textured: float = 0.05
    bright_mean: float = 235.0
    min_std: float = 3.0
    blur_ratio: float = 0.4
    noise_ratio: float = 3.0
    exposure_step: float = 1.6
    warmup: int = 5
    history: int = 30
    rebaseline: int = 30
    repeat_mad: float = 0.5
    repeat_ref_std: float = 16.0  # <= 0: no scaling (the session-3 gate)
    detail_statistic: str = "mean"  # or "median" (the session-3 gate)

    def __post_init__(self) -> None:
        self._last_small: NDArray[np.float32] | None = None
        self._last_depth_sum: float | None = None
        self._last_index = -1
        self._ratios: list[float] = []
        self._relative_refusals = 0
        self._last_mean: float | None = None
        self.exposure_jumps: list[int] = []  # the first and last MAX_LISTED_EACH_END
        self.exposure_jump_count = 0
        self._work: tuple[NDArray[np.float32], NDArray[np.float32]] | None = None

    def _buffers(self, shape: tuple[int, ...]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """Two float32 work images of ``shape`` (H, W), reused while the frame size stays the same."""
        if self._work is None or self._work[0].shape != shape:
            self._work = (np.empty(shape, np.float32), np.empty(shape, np.float32))
        return self._work

    def check(
        self, index: int, gray: NDArray[np.uint8], source: str | Path, depth: NDArray[np.float32] | None = None
    ) -> None:
        """Accept the frame (updating the reference) or raise :class:`FrameRejectedError`.

        ``depth`` (when the frame has one) counts as new information: an RGB-D frame whose
        image repeats but whose depth changed is not a repeat.
        """
        import cv2

        f = gray.astype(np.float32)
        mean, std = float(f.mean()), float(f.std())
        if mean < self.dark_mean:
            raise FrameRejectedError(source, index, f"image too dark (mean grey {mean:.1f} < {self.dark_mean:g})")
        if mean > self.bright_mean:
            raise FrameRejectedError(source, index, f"image over-exposed (mean grey {mean:.1f} > {self.bright_mean:g})")
        if mean < self.dim_mean:
            textured = textured_fraction(f, self.texture_window, self.texture_std)
            if textured < self.min_textured:
                raise FrameRejectedError(
                    source,
                    index,
                    f"image too dark to read: no texture (mean grey {mean:.1f}, {100 * textured:.1f} % of pixels "
                    f"with local std >= {self.texture_std:g} grey level < {100 * self.min_textured:g} %)",
                )
        elif std < self.min_std:
            raise FrameRejectedError(source, index, f"image without contrast (grey std {std:.2f} < {self.min_std:g})")
        small = np.asarray(cv2.resize(f, (64, 48), interpolation=cv2.INTER_AREA), dtype=np.float32)
        depth_sum = float(np.nansum(depth)) if depth is not None else None
        same_depth = depth_sum == self._last_depth_sum
        self._last_depth_sum = depth_sum
        if self._last_small is not None and same_depth and small.shape == self._last_small.shape:
            mad = float(np.mean(np.abs(small - self._last_small)))
            scale = min(1.0, std / self.repeat_ref_std) if self.repeat_ref_std > 0 else 1.0
            if mad < self.repeat_mad * scale:
                raise FrameRejectedError(
                    source, index, f"image repeats frame {self._last_index} (mean difference {mad:.2f} grey levels)"
                )
        # mean, not median: in a dim or flat-shaded frame most pixels differ from their blur by
        # under a grey level and the median of the quantized residual jumps between 0 and 1
        # |I - G_1 * I| into buffers kept between frames: the same values as np.abs(f - blur), but a
        # fresh 640x480 float32 result costs ~1 ms more than the arithmetic (allocation, page faults)
        blurred, residual = self._buffers(f.shape)
        cv2.GaussianBlur(f, (0, 0), 1.0, dst=blurred)
        np.subtract(f, blurred, out=residual)
        np.abs(residual, out=residual)
        detail = float(np.median(residual)) if self.detail_statistic == "median" else float(np.mean(residual))
        ratio = detail / max(mean, 1.0)
        if len(self._ratios) >= self.warmup:
            ref = float(np.median(self._ratios))
            why = None
            if ratio < self.blur_ratio * ref:
                why = f"image blurred (detail {ratio / ref:.2f} x the recent frames')"
            elif ratio > self.noise_ratio * ref:
                why = f"image noisy (high-frequency content {ratio / ref:.1f} x the recent frames')"
            if why is not None:
                self._relative_refusals += 1
                if self._relative_refusals < self.rebaseline:
                    raise FrameRejectedError(source, index, why)
                self._ratios.clear()  # the scene changed for good: accept and rebuild the reference
        self._relative_refusals = 0
        self._ratios.append(ratio)
        del self._ratios[: -self.history]
        if self._last_mean is not None and max(mean, self._last_mean) > self.exposure_step * min(mean, self._last_mean):
            self.exposure_jump_count += 1
            self.exposure_jumps.append(index)
            keep_ends(self.exposure_jumps)
        self._last_mean = mean
        self._last_small, self._last_index = small, index
