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

from monohazard.geometry.camera import PinholeCamera, project_base_points
from monohazard.geometry.transforms import base_to_odom_xy
from monohazard.grids.hazard import HAZARD_CLASSES, HazardClass
from monohazard.grids.window import GridWindow


class ImageHypothesisGrid:
    """Log-odds per hazard class on an (h, w) grid covering the image.

    Parameters
    ----------
    camera : PinholeCamera
        Full-resolution intrinsics.
    shape : (h, w)
        Grid size in cells; cell (r, c) covers image pixels scaled by (W / w, H / h).
    clamp_min, clamp_max, decay : float
        As in :class:`monohazard.grids.rolling.GridParams`.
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
        base_T_cam: NDArray[np.float64],
        window: GridWindow,
        odom_T_base: NDArray[np.float64],
        max_range: float,
    ) -> dict[HazardClass, tuple[NDArray[np.float32], NDArray[np.bool_]]]:
        """Floor projection of every class into the odom window: (log-odds, observed) per class.

        Inverse mapping: each window cell within ``max_range`` of the camera whose centre (on
        the floor) projects into the image reads the image-grid cell under that pixel. Every
        visible cell gets exactly one value; a forward projection of image-grid cell centres
        (one point per 8 x 8 px cell) leaves rows of floor cells unwritten wherever an image
        cell spans more than one floor cell (everywhere closer than ~3 m at 640 x 480).
        """
        h, w = self.shape
        res = window.resolution
        o = base_T_cam[:3, 3]
        # camera position in odom: c = odom_R_base o + odom_t_base
        c_odom = base_to_odom_xy(odom_T_base, o[:2])[0]
        ox, oy = window.origin_xy
        c0 = max(0, int(np.floor((c_odom[0] - max_range - ox) / res)))
        c1 = min(window.cols, int(np.ceil((c_odom[0] + max_range - ox) / res)) + 1)
        r0 = max(0, int(np.floor((c_odom[1] - max_range - oy) / res)))
        r1 = min(window.rows, int(np.ceil((c_odom[1] + max_range - oy) / res)) + 1)
        out = {hz: (np.zeros(window.shape, np.float32), np.zeros(window.shape, bool)) for hz in HAZARD_CLASSES}
        if c1 <= c0 or r1 <= r0:
            return out
        rr, cc = np.mgrid[r0:r1, c0:c1]
        xo = ox + (cc.ravel() + 0.5) * res
        yo = oy + (rr.ravel() + 0.5) * res
        near = np.hypot(xo - c_odom[0], yo - c_odom[1]) <= max_range
        rr, cc, xo, yo = rr.ravel()[near], cc.ravel()[near], xo[near], yo[near]
        # p_base = odom_R_base^T (p_odom - odom_t_base)
        R = odom_T_base[:2, :2]
        dx, dy = xo - odom_T_base[0, 3], yo - odom_T_base[1, 3]
        xb = R[0, 0] * dx + R[1, 0] * dy
        yb = R[0, 1] * dx + R[1, 1] * dy
        uv, front = project_base_points(self.camera, base_T_cam, np.column_stack([xb, yb, np.zeros_like(xb)]))
        ok = front & self.camera.in_image(uv)
        # image-grid cell of pixel (u, v): (floor((v + 0.5) sy), floor((u + 0.5) sx))
        gr = np.clip(np.floor((uv[ok, 1] + 0.5) * self.sy).astype(np.intp), 0, h - 1)
        gc = np.clip(np.floor((uv[ok, 0] + 0.5) * self.sx).astype(np.intp), 0, w - 1)
        rows, cols = rr[ok], cc[ok]
        for hz in HAZARD_CLASSES:
            vals, obs = out[hz]
            vals[rows, cols] = self.logodds[hz][gr, gc]
            obs[rows, cols] = True
        return out
