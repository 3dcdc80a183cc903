"""The image-quality gate on synthetic frames: dim but textured frames are processed, frames too
dark to read (lens cap, or dim without texture) are refused, slow motion in a dim room is not a
repeat. Thresholds were chosen on train scenes and the fault scene (BENCHMARKS.md, "Benchmark
fidelity, session 4")."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from monohazard.io.validate import FrameRejectedError, ImageQualityGate, textured_fraction


def _scene(seed: int, shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    """A bright textured frame (float grey levels): blobs of several sizes, mean ~100."""
    rng = np.random.default_rng(seed)
    f = np.zeros(shape, np.float32)
    for sigma in (1.0, 3.0, 8.0):
        f += cv2.GaussianBlur(rng.normal(0.0, 1.0, shape).astype(np.float32), (0, 0), sigma) * sigma * 60
    return 100.0 + f


def _dim(f: np.ndarray, gain: float) -> np.ndarray:
    return np.clip(np.round(f * gain), 0, 255).astype(np.uint8)


def test_textured_fraction_counts_pixels_by_local_std() -> None:
    flat = np.full((60, 80), 20.0, np.float32)
    assert textured_fraction(flat, 5, 1.0) == 0.0
    checker = flat + 3.0 * ((np.indices((60, 80)).sum(axis=0) % 2) - 0.5)  # +-1.5 grey levels: std 1.5
    assert textured_fraction(checker, 5, 1.0) > 0.9
    half = flat.copy()
    half[:, :40] = checker[:, :40]
    assert textured_fraction(half, 5, 1.0) == pytest.approx(0.5, abs=0.05)


def test_dim_textured_frames_are_processed() -> None:
    """Mean grey ~20 (a dim room, like train 1053 / 1059): not a fault."""
    gate = ImageQualityGate()
    base = _scene(1)
    for k in range(8):
        frame = _dim(np.roll(base, 2 * k, axis=1), 0.2)
        assert 15 < frame.mean() < 25
        gate.check(k, frame, "dim.png")  # raises if refused


def test_lens_cap_is_too_dark() -> None:
    gate = ImageQualityGate()
    frame = _dim(_scene(2), 0.05)  # mean ~5, still some texture
    with pytest.raises(FrameRejectedError, match=r"dark\.png: frame 0: image too dark \(mean grey \d\.\d < 10\)"):
        gate.check(0, frame, "dark.png")


def test_dim_frame_without_texture_is_refused() -> None:
    """Mean grey ~15 with texture on 2 % of the pixels (train 1004-like, darker): unreadable."""
    gate = ImageQualityGate()
    frame = np.full((120, 160), 15, np.uint8)
    frame[:, :80] = 16  # one step edge: the pixels next to it are textured
    frame[10:14, 10:14] = 40
    frame[100:104, 140:144] = 0
    with pytest.raises(
        FrameRejectedError,
        match=r"f\.png: frame 0: image too dark to read: no texture \(mean grey 15\.\d, [0-4]\.\d % of pixels "
        r"with local std >= 1 grey level < 5 %\)",
    ):
        gate.check(0, frame, "f.png")


def _low_contrast(f: np.ndarray, gain: float, level: float = 18.0) -> np.ndarray:
    return np.clip(np.round(level + (f - 100.0) * gain), 0, 255).astype(np.uint8)


def test_slow_motion_in_a_dim_room_is_not_a_repeat_but_a_frozen_camera_is() -> None:
    """Mean grey 18, std 3: one pixel of motion changes the 64x48 thumbnail by ~0.4 grey levels,
    under the 0.5 a well-lit frame (std >= 16) must change by; the threshold scales with contrast."""
    gate = ImageQualityGate()
    base = _scene(3)
    gate.check(0, _low_contrast(base, 0.1), "a.png")
    moved = _low_contrast(np.roll(base, 1, axis=1), 0.1)
    gate.check(1, moved, "b.png")
    with pytest.raises(FrameRejectedError, match=r"c\.png: frame 2: image repeats frame 1"):
        gate.check(2, moved.copy(), "c.png")


def test_bright_uniform_frame_is_still_refused() -> None:
    gate = ImageQualityGate()
    with pytest.raises(FrameRejectedError, match=r"image without contrast \(grey std 0\.00 < 3\)"):
        gate.check(0, np.full((120, 160), 128, np.uint8), "u.png")


def _jpeg(frame: np.ndarray, quality: int) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return np.asarray(cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE), np.uint8)


def test_dim_blur_reference_is_stable_on_quantized_frames() -> None:
    """The detail ratio is a mean, not a median: on a dim, smooth, compressed frame most residuals
    are under a grey level and their median moves 4x with the compression (train 1033 lost 47 of
    103 frames as "blurred"); a really blurred frame is still refused."""
    gate = ImageQualityGate()
    smooth = cv2.GaussianBlur(_scene(4), (0, 0), 4.0)
    rng = np.random.default_rng(5)
    for k in range(20):
        frame = _low_contrast(np.roll(smooth, 3 * k, axis=0) + rng.normal(0, 5.0, smooth.shape), 0.15, 24.0)
        gate.check(k, _jpeg(frame, 40 if k % 2 else 90), f"{k}.png")
    blurred = cv2.GaussianBlur(_low_contrast(np.roll(smooth, 63, axis=0), 0.15, 24.0), (0, 0), 3.0)
    with pytest.raises(FrameRejectedError, match=r"blur\.png: frame 21: image (blurred|too dark to read: no texture)"):
        gate.check(21, blurred, "blur.png")


def test_session3_parameters_reproduce_the_old_refusals() -> None:
    """``SESSION3_GATE`` is the comparison baseline of BENCHMARKS.md: it refuses what the old gate did."""
    from monohazard.io.validate import SESSION3_GATE

    dim = _dim(_scene(1), 0.2)
    with pytest.raises(FrameRejectedError, match=r"image too dark \(mean grey \d+\.\d < 25\)"):
        ImageQualityGate(**SESSION3_GATE).check(0, dim, "dim.png")
    old = ImageQualityGate(**SESSION3_GATE)
    base = _scene(3)
    old.check(0, _low_contrast(base, 0.1, 26.0), "a.png")
    with pytest.raises(FrameRejectedError, match=r"image repeats frame 0"):
        old.check(1, _low_contrast(np.roll(base, 1, axis=1), 0.1, 26.0), "b.png")


def test_detail_ratio_in_reused_buffers_equals_the_allocating_formula() -> None:
    """The gate's detail ratio r = mean |I - G_1 * I| / mean (computed in buffers kept between frames,
    "Speed, session 7") is the value of the plain expression, bit for bit, also after a size change."""
    gate = ImageQualityGate()
    expected: list[float] = []
    for i, shape in enumerate([(240, 320)] * 3 + [(120, 160)] * 2 + [(240, 320)]):
        gray = _dim(_scene(40 + i, shape), 1.0)
        gate.check(i, gray, "test")
        f = gray.astype(np.float32)
        # the expression the buffers replaced
        detail = float(np.mean(np.abs(f - cv2.GaussianBlur(f, (0, 0), 1.0))))
        expected.append(detail / max(float(f.mean()), 1.0))
        assert gate._ratios == expected
