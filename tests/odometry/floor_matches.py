"""Synthetic floor matches between two pitched and lifted cameras (shared by the odometry tests)."""

from __future__ import annotations

import numpy as np

from monohazard.geometry.camera import ground_points
from monohazard.odometry.floor_motion import pitched_base_T_cam


def floor_matches(rig, D, prev, curr, n, rng, noise_px=0.05):
    """Pixels (n, 2) of random floor points seen by the previous and the current camera, each pitched and lifted
    (``prev``, ``curr`` = (pitch rad, lift m)); ``D`` (3, 3) = prev_T_curr of the bases."""
    camera, mounting = rig
    bTc_prev = pitched_base_T_cam(mounting.base_T_cam, *prev)
    bTc_curr = pitched_base_T_cam(mounting.base_T_cam, *curr)
    uv_c = np.column_stack([rng.uniform(20, camera.width - 20, 4 * n), rng.uniform(330, camera.height - 10, 4 * n)])
    a, ok = ground_points(camera, bTc_curr, uv_c)
    a = a[ok][:n, :2]
    uv_c = uv_c[ok][:n]
    b = a @ D[:2, :2].T + D[:2, 2]  # previous base
    cam_T_base = np.linalg.inv(bTc_prev)
    X = np.column_stack([b, np.zeros(len(b)), np.ones(len(b))]) @ cam_T_base.T
    uv_p = np.column_stack([camera.fx * X[:, 0] / X[:, 2] + camera.cx, camera.fy * X[:, 1] / X[:, 2] + camera.cy])
    return uv_p + rng.normal(0, noise_px, uv_p.shape), uv_c + rng.normal(0, noise_px, uv_c.shape)
