"""Shared per-frame products: merged requests, one tracker per setting, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.cues.errors import ProductError
from monohazard.cues.products import FrameProducts, GrayImageRequest, ProductBuilder, TrackRequest, downsize
from monohazard.cues.tracking import TrackerConfig
from monohazard.frame import Frame


def frame(i: int, rng: np.random.Generator) -> Frame:
    g = (rng.random((120, 160)) * 255).astype(np.uint8)
    return Frame(index=i, stamp=i / 15, image=np.dstack([g] * 3), gray=g)


def test_equal_requests_share_one_product() -> None:
    rng = np.random.default_rng(0)
    reqs = [GrayImageRequest(80, 60), GrayImageRequest(80, 60), TrackRequest(), TrackRequest(TrackerConfig())]
    b = ProductBuilder(160, 120, reqs)
    assert len(b.trackers) == 1
    assert b.sizes == [(80, 60)]  # the tracker's half-size image is the requested one
    p = b.build(frame(0, rng))
    assert p.frame is not None
    np.testing.assert_array_equal(p.gray(80, 60), downsize(p.frame.gray, 80, 60))
    assert len(p.tracks(TrackerConfig())) > 0
    other = TrackerConfig(max_tracks=40)
    with pytest.raises(ProductError, match=r"product tracks: no tracker with these settings was requested"):
        p.tracks(other)
    two = ProductBuilder(160, 120, [TrackRequest(), TrackRequest(other)])
    assert len(two.trackers) == 2
    assert 0 < len(two.build(frame(0, rng)).tracks(other)) <= 40


def test_product_errors_name_the_product() -> None:
    with pytest.raises(ProductError, match=r"product grey image 0x60: width and height must be positive"):
        GrayImageRequest(0, 60)
    with pytest.raises(ProductError, match=r"product grey image 40x30: not built for this frame \(built: none\)"):
        FrameProducts(3).gray(40, 30)
    b = ProductBuilder(160, 120, [GrayImageRequest(80, 60)])
    g = np.zeros((100, 100), np.uint8)
    with pytest.raises(ProductError, match=r"product frame 7: image is 100x100, products are built for 160x120"):
        b.build(Frame(index=7, stamp=0.0, image=np.dstack([g] * 3), gray=g))


def test_unrequested_sizes_are_made_once_from_the_frame() -> None:
    rng = np.random.default_rng(1)
    f = frame(2, rng)
    p = FrameProducts(2, frame=f)
    a = p.gray(40, 30)
    assert a.shape == (30, 40) and p.gray(40, 30) is a
    assert p.gray(160, 120) is f.gray


def test_requested_images_are_made_on_first_read_once(monkeypatch: pytest.MonkeyPatch) -> None:
    import monohazard.cues.products as products

    calls: list[tuple[int, int]] = []

    def counting(gray: np.ndarray, width: int, height: int) -> np.ndarray:
        calls.append((width, height))
        return downsize(gray, width, height)

    monkeypatch.setattr(products, "downsize", counting)
    b = ProductBuilder(160, 120, [GrayImageRequest(80, 60), GrayImageRequest(40, 30)])
    f = frame(5, np.random.default_rng(5))
    p = b.build(f)
    assert calls == []  # nobody read an image yet: none was made
    a = p.gray(80, 60)
    assert p.gray(80, 60) is a and calls == [(80, 60)]
    np.testing.assert_array_equal(a, downsize(f.gray, 80, 60))
