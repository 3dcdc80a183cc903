"""The first paper's image-space hypothesis grid (section V-E), kept so its system can be compared.

Hypotheses live on a coarse grid over the image. Each frame the accumulated grid is warped
by the image similarity transform between the previous and the current frame (the paper's
SIFT + RANSAC transform), decayed, and the new image-space evidence is added. For the
costmap the grid's cells below the horizon are projected onto the floor through the ground
homography. Its weakness, which the odom-frame grid fixes: the warp is a 2D similarity, so
hypotheses at different depths drift apart as the robot moves.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from cues.base import HAZARD_CLASSES, HazardClass
from grids.window import GridWindow
from monohazard.camera import PinholeCamera, ground_points


class ImageHypothesisGrid:
    """Log-odds per hazard class on an (h, w) grid covering the image.

    Parameters
    ----------
    camera : PinholeCamera
        Full-resolution intrinsics.
    shape : (h, w)
        Grid size in cells; cell (r, c) covers image pixels scaled by (W / w, H / h).
    clamp_min, clamp_max, decay : float
        As in :class:`grids.rolling.GridParams`.
    """

    def __init__(
        self,
        camera: PinholeCamera,
        shape: tuple[int, int] = (60, 80),
        clamp_min: float = -2.0,
        clamp_max: float = 3.5,
        decay: float = 0.05,
    ) -> None:
        self.camera = camera
        self.shape = shape
        self.clamp = (clamp_min, clamp_max)
        self.decay = decay
        self.logodds: dict[HazardClass, NDArray[np.float32]] = {h: np.zeros(shape, np.float32) for h in HAZARD_CLASSES}
        self.sx = shape[1] / camera.width
        self.sy = shape[0] / camera.height

    def warp(self, image_T_previmage: NDArray[np.float64]) -> None:
        """Move the hypotheses with the image transform (3, 3) from the previous to the current frame."""
        S = np.diag([self.sx, self.sy, 1.0])
        # grid_T_prevgrid = S image_T_previmage S^-1
        G = S @ image_T_previmage @ np.linalg.inv(S)
        for h in HAZARD_CLASSES:
            self.logodds[h] = np.asarray(
                cv2.warpAffine(
                    self.logodds[h],
                    G[:2].astype(np.float64),
                    (self.shape[1], self.shape[0]),
                    flags=cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT,
                    borderValue=0.0,
                ),
                dtype=np.float32,
            )

    def integrate(self, hazard: HazardClass, image_llr: NDArray[np.float32]) -> None:
        """Decay, then add evidence given at any resolution (resized to the grid)."""
        ev = cv2.resize(image_llr.astype(np.float32), (self.shape[1], self.shape[0]), interpolation=cv2.INTER_AREA)
        l = self.logodds[hazard]
        # l <- (1 - decay) l + llr, clamped
        l *= 1.0 - self.decay
        l += ev
        np.clip(l, *self.clamp, out=l)

    def project(
        self,
        hazard: HazardClass,
        base_T_cam: NDArray[np.float64],
        window: GridWindow,
        odom_T_base: NDArray[np.float64],
        max_range: float,
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """Project the grid's floor-region cells into the odom window (max log-odds per cell)."""
        h, w = self.shape
        vs, us = np.mgrid[0:h, 0:w]
        uv = np.column_stack([(us.ravel() + 0.5) / self.sx - 0.5, (vs.ravel() + 0.5) / self.sy - 0.5])
        P, valid = ground_points(self.camera, base_T_cam, uv)
        valid &= np.hypot(P[:, 0], P[:, 1]) <= max_range
        xy = P[valid, :2] @ odom_T_base[:2, :2].T + odom_T_base[:2, 3]
        rows, cols, inside = window.cell_of(xy)
        vals = self.logodds[hazard].ravel()[valid][inside]
        out = np.full(window.shape, -np.inf, np.float32)
        np.maximum.at(out, (rows[inside], cols[inside]), vals)
        obs = np.isfinite(out)
        return np.where(obs, out, 0.0).astype(np.float32), obs
