"""The shared Lucas-Kanade tracker."""

from __future__ import annotations

import cv2
import numpy as np

from monohazard.flow import track_lk


def _texture() -> np.ndarray:
    rng = np.random.default_rng(2)
    return cv2.GaussianBlur(rng.integers(0, 255, (120, 160), dtype=np.uint8), (5, 5), 1.5)


def test_known_shift_is_recovered_and_forward_backward_rejects_occluded_points() -> None:
    src = _texture()
    M = np.float32([[1, 0, 2.5], [0, 1, -1.5]])
    dst = cv2.warpAffine(src, M, (160, 120), borderMode=cv2.BORDER_REFLECT)
    pts = np.array([[40.0, 40.0], [80.0, 60.0], [120.0, 80.0]], np.float32)
    out, ok = track_lk(src, dst, pts, win_size=15, max_level=2, fb_max_error=0.5)
    assert ok.all()
    np.testing.assert_allclose(out - pts, [[2.5, -1.5]] * 3, atol=0.1)
    # a point whose neighbourhood is replaced in dst cannot be tracked back consistently
    dst2 = dst.copy()
    dst2[50:72, 70:92] = np.random.default_rng(9).integers(0, 255, (22, 22), dtype=np.uint8)
    _, ok2 = track_lk(src, dst2, pts, win_size=15, max_level=2, fb_max_error=0.5)
    assert ok2[0] and ok2[2] and not ok2[1]


def test_empty_input() -> None:
    out, ok = track_lk(_texture(), _texture(), np.zeros((0, 2), np.float32), win_size=9, max_level=1)
    assert out.shape == (0, 2) and ok.shape == (0,)
