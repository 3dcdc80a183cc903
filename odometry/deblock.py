"""JPEG block artefacts in the VO's input images: how strong they are, and their removal.

A camera (or a frame grabber) that JPEG-compresses its frames quantises every 8x8 pixel block's DCT
coefficients on its own. On a faint floor texture under sensor noise the quantisation leaves the blocks'
mean levels stepping at the block boundaries (columns and rows 8k of the image as stored): a fixed
pattern in image coordinates that does not move with the scene. Shi-Tomasi corners then sit on the block
grid (train 1015, JPEG quality 59: 70 % of the floor corners on a boundary row or column, against 44 % for
uniformly placed corners) and Lucas-Kanade windows lock partly onto it, so the tracks follow neither the
floor nor the noise's white part (BENCHMARKS.md, "Visual odometry, session 7").

:func:`jpeg_blockiness` measures the artefact as the ratio of the mean absolute intensity step across the
block boundaries to the mean step elsewhere (1.00 for an image that was never block-compressed, whatever
its noise: every column pair is alike; 2-3.5 on train's JPEG quality 51-75 renders). :func:`deblock`
removes each boundary's excess step ``delta`` (the step across the boundary minus the mean of the two
steps beside it) by a linear ramp over the four pixels on either side, so the boundary's step becomes its
neighbours' and the block offset is spread over the block instead of sitting at its edge.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

#: JPEG's block side, px
BLOCK = 8


def jpeg_blockiness(gray: NDArray[np.uint8], rows: NDArray[np.bool_] | None = None) -> float:
    """Mean absolute step across the 8 px block boundaries over the mean step elsewhere, both directions.

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
        The image as the camera delivered it (not resized or undistorted: the block grid is at multiples of 8).
    rows : ndarray, shape (H,), bool, optional
        Rows to measure on (the VO's floor band); all rows when None. Fewer than 16 rows or columns: 1.0.

    Returns
    -------
    float
        ``B = (mean_boundary |dI| / mean_interior |dI|)`` averaged over the horizontal and vertical steps
        (``dI_j = I_{j+1} - I_j``; boundary steps are those with ``j = 7 mod 8``). 1.0 on a texture-free image.
    """
    g = np.asarray(gray)
    if rows is not None:
        idx = np.flatnonzero(rows)
        if idx.size == 0:
            return 1.0
        # a contiguous slab keeps the row phase of the block grid (rows idx[0] .. idx[-1])
        lo, hi = int(idx[0]), int(idx[-1]) + 1
        lo -= lo % BLOCK
        g = g[lo:hi]
    h, w = g.shape
    if h < 2 * BLOCK or w < 2 * BLOCK:
        return 1.0
    f = g.astype(np.int16)
    ratios = []
    for d in (np.abs(np.diff(f, axis=1)), np.abs(np.diff(f, axis=0)).T):
        j = np.arange(d.shape[1])
        at = j % BLOCK == BLOCK - 1
        inner = float(d[:, ~at].mean())
        if inner <= 0.0:
            continue
        # B_dir = mean |dI| at j = 7 mod 8 / mean |dI| elsewhere
        ratios.append(float(d[:, at].mean()) / inner)
    return float(np.mean(ratios)) if ratios else 1.0


def _deblock_columns(f: NDArray[np.float32]) -> None:
    """Spread the excess step at every vertical block boundary (columns 8k-1 | 8k) over +-4 px, in place."""
    w = f.shape[1]
    c = np.arange(BLOCK, w - BLOCK // 2 + 1, BLOCK)
    c = c[c + BLOCK // 2 - 1 <= w - 1]
    if c.size == 0:
        return
    # delta = (I_c - I_{c-1}) - ((I_{c-1} - I_{c-2}) + (I_{c+1} - I_c)) / 2   (the step's excess over its neighbours')
    delta = (f[:, c] - f[:, c - 1]) - 0.5 * ((f[:, c - 1] - f[:, c - 2]) + (f[:, c + 1] - f[:, c]))
    half = BLOCK // 2
    for j in range(half):
        # I_{c-1-j} += delta (4 - j) / 8,  I_{c+j} -= delta (4 - j) / 8: the boundary step loses delta, a ramp remains
        wj = np.float32((half - j) / BLOCK)
        f[:, c - 1 - j] += wj * delta
        f[:, c + j] -= wj * delta


def deblock(gray: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """The image with the excess intensity step at every 8 px block boundary spread over its blocks.

    Columns first, then rows (on the column-corrected image). Away from the boundaries' +-4 px nothing
    changes; the correction is antisymmetric about each boundary, so an edge lying on a boundary keeps its
    position (it becomes a ramp over 8 px).

    Parameters
    ----------
    gray : ndarray, shape (H, W), uint8
        As delivered by the camera (the block grid at multiples of 8 px).

    Returns
    -------
    ndarray, shape (H, W), uint8
        Rounded and clipped to 0-255.
    """
    f = np.asarray(gray, np.float32).copy()
    _deblock_columns(f)
    ft = np.ascontiguousarray(f.T)
    _deblock_columns(ft)
    return np.asarray(np.clip(np.rint(ft.T), 0, 255), dtype=np.uint8)


__all__ = ["BLOCK", "deblock", "jpeg_blockiness"]
