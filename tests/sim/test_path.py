from __future__ import annotations

import numpy as np
import pytest

from monohazard.errors import ConfigError
from monohazard.geometry.camera import Mounting
from monohazard.sim.path import camera_path, max_frames
from monohazard.sim.scenes import make_scene


def test_camera_height_pitch_and_timing() -> None:
    s = make_scene("stairs", 2)
    m = Mounting(height=1.2, pitch=np.radians(5.0))
    p = camera_path(s, mounting=m, fps=20.0, speed=0.8)
    assert len(p) == max_frames(s, 20.0, 0.8)
    np.testing.assert_allclose(p.world_T_cam[:, 2, 3], 1.2, atol=1e-12)
    np.testing.assert_allclose(p.world_T_base[:, 2, 3], 0.0, atol=1e-12)
    np.testing.assert_allclose(np.diff(p.stamps), 1 / 20.0)
    # Optical axis (cam z) pitched 5 degrees down; image x axis stays horizontal.
    z_axis = p.world_T_cam[:, :3, 2]
    np.testing.assert_allclose(np.degrees(np.arcsin(-z_axis[:, 2])), 5.0, atol=1e-9)
    np.testing.assert_allclose(p.world_T_cam[:, 2, 0], 0.0, atol=1e-12)
    step = np.linalg.norm(np.diff(p.world_T_base[:, :2, 3], axis=0), axis=1)
    np.testing.assert_allclose(step, 0.8 / 20.0, rtol=1e-3)
    yaw = np.arctan2(p.world_T_base[:, 1, 0], p.world_T_base[:, 0, 0])
    assert 0 < np.ptp(yaw) < np.radians(8.5)
    assert np.abs(p.world_T_base[:, 1, 3] - p.world_T_base[0, 1, 3]).max() < 0.25


def test_frames_clamped_and_validated() -> None:
    s = make_scene("table", 0)
    m = Mounting(height=1.0)
    assert len(camera_path(s, mounting=m, n_frames=10**6)) == max_frames(s, 15.0, 0.7)
    assert len(camera_path(s, mounting=m, n_frames=7)) == 7
    with pytest.raises(ConfigError, match="fps"):
        camera_path(s, mounting=m, fps=0.0)
    with pytest.raises(ConfigError, match="frames"):
        camera_path(s, mounting=m, n_frames=0)
