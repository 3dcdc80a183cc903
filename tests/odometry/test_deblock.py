"""JPEG blockiness and deblocking of the VO's images (odometry.deblock; BENCHMARKS.md "Visual odometry, session 7")."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from monohazard.odometry.deblock import deblock, jpeg_blockiness


def _texture(seed: int, shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    """A faint, smooth floor texture (grey ~60 +- 6) with white sensor noise (sigma 4), uint8."""
    rng = np.random.default_rng(seed)
    base = cv2.GaussianBlur(rng.normal(0.0, 1.0, shape), (0, 0), 3.0)
    img = 60.0 + 6.0 * base / base.std() + rng.normal(0.0, 4.0, shape)
    return np.asarray(np.clip(np.rint(img), 0, 255), np.uint8)


def _jpeg(img: np.ndarray, quality: int) -> np.ndarray:
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
    assert ok
    return np.asarray(cv2.imdecode(buf, cv2.IMREAD_GRAYSCALE), np.uint8)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_blockiness_is_one_without_compression_and_large_with_it(seed: int) -> None:
    img = _texture(seed)
    raw = jpeg_blockiness(img)
    assert abs(raw - 1.0) < 0.05, raw
    q50 = jpeg_blockiness(_jpeg(img, 50))
    assert q50 > 1.5, q50
    # the measure grows as the quality falls
    assert jpeg_blockiness(_jpeg(img, 90)) < q50


@pytest.mark.parametrize("seed", [0, 1])
def test_deblock_removes_the_boundary_steps_and_leaves_the_block_interiors(seed: int) -> None:
    img = _jpeg(_texture(seed), 50)
    out = deblock(img)
    assert out.shape == img.shape and out.dtype == np.uint8
    assert jpeg_blockiness(out) < 1.15 < jpeg_blockiness(img)
    # only the +-4 px around the boundaries change: with 8 px blocks that is every pixel, but the change is small
    # next to the image's contrast and zero on average
    d = out.astype(np.float64) - img.astype(np.float64)
    assert abs(float(d.mean())) < 0.1
    assert float(np.abs(d).mean()) < 0.5 * float(img.std())


def test_deblock_keeps_an_edge_on_a_block_boundary_in_place() -> None:
    img = np.full((64, 64), 50, np.uint8)
    img[:, 32:] = 150  # a vertical step exactly at the boundary between columns 31 | 32
    out = deblock(img).astype(np.float64)
    # the step becomes a ramp, antisymmetric about the boundary: its half-height crossing stays at 31.5
    row = out[20]
    assert row[27] == pytest.approx(50.0, abs=1.0) and row[36] == pytest.approx(150.0, abs=1.0)
    assert row[31] + row[32] == pytest.approx(200.0, abs=1.0)
    assert row[30] < row[31] <= row[32] < row[33]


def test_blockiness_rows_and_small_images() -> None:
    img = _jpeg(_texture(3), 50)
    rows = np.zeros(img.shape[0], bool)
    rows[100:] = True
    assert jpeg_blockiness(img, rows) > 1.5
    assert jpeg_blockiness(img, np.zeros(img.shape[0], bool)) == 1.0
    assert jpeg_blockiness(img[:10, :10]) == 1.0


def test_vo_deblocks_only_when_asked() -> None:
    from monohazard.frame import Frame
    from monohazard.geometry.camera import Mounting, PinholeCamera
    from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig

    cam = PinholeCamera(fx=300.0, fy=300.0, cx=159.5, cy=119.5, width=320, height=240)
    mounting = Mounting(height=1.0, pitch=0.3)
    img = _jpeg(_texture(4), 50)
    frame = Frame(index=0, stamp=0.0, image=cv2.cvtColor(img, cv2.COLOR_GRAY2BGR), gray=img)
    off = VisualOdometry(VisualOdometryConfig(), cam, mounting)
    assert off._deblocked(frame) is frame  # default: never
    on = VisualOdometry(VisualOdometryConfig(deblock_min_blockiness=1.2), cam, mounting)
    assert not np.array_equal(on._deblocked(frame).gray, img)
    clean = _texture(4)
    on2 = VisualOdometry(VisualOdometryConfig(deblock_min_blockiness=1.2), cam, mounting)
    clean_frame = Frame(index=0, stamp=0.0, image=cv2.cvtColor(clean, cv2.COLOR_GRAY2BGR), gray=clean)
    assert np.array_equal(on2._deblocked(clean_frame).gray, clean)
