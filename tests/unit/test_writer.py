"""The one sequence writer round-trips through the sequence reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import make_transform, rot_z
from monohazard.io.sequence import Sequence
from monohazard.io.writer import SequenceWriter


def test_writer_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    cam = PinholeCamera(100.0, 100.0, 31.5, 23.5, 64, 48, (-0.1, 0.01, 0.0, 0.0, 0.0))
    mnt = Mounting(height=0.9, pitch=0.2)
    w = SequenceWriter(tmp_path / "seq")
    rgbs, depths, poses = [], [], []
    for k in range(3):
        rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
        depth = rng.uniform(0.3, 9.0, (48, 64))
        depth[0, 0] = np.nan  # no reading
        pose = make_transform(rot_z(0.1 * k), [0.2 * k, 0.0, 0.9])
        stored = w.add(10.0 + 0.1 * k, rgb, depth, world_T_cam=pose)
        assert stored is not None and stored[0, 0] == 0 and np.abs(stored[1:] - depth[1:]).max() <= 0.0005 + 1e-9
        w.add_mask(10.0 + 0.1 * k, np.full((48, 64), 2, np.uint8))
        rgbs.append(rgb)
        depths.append(stored)
        poses.append(pose)
    root = w.close(cam, mnt, {"fps": 10.0})
    seq = Sequence(root)
    frames = list(seq.frames(with_depth=True))
    assert len(frames) == 3
    for f, rgb, d, P in zip(frames, rgbs, depths, poses, strict=True):
        assert np.array_equal(f.image[..., ::-1], rgb)  # the reader keeps OpenCV's BGR order
        assert f.depth is not None and np.allclose(f.depth, d, atol=1e-6)
        assert f.world_T_cam is not None and np.allclose(f.world_T_cam, P, atol=1e-6)
    assert seq.camera() is not None and np.allclose(seq.camera().dist, cam.dist)  # type: ignore[union-attr]
    assert seq.mounting() == mnt
    info = yaml.safe_load((root / "camera_info.yaml").read_text())
    assert info["distortion_model"] == "plumb_bob" and np.allclose(info["D"], cam.dist)
    assert len((root / "masks.txt").read_text().splitlines()) == 2 + 3


def test_writer_removes_stale_frames(tmp_path: Path) -> None:
    cam = PinholeCamera.from_fov(16, 12, 60.0)
    w = SequenceWriter(tmp_path / "s")
    for k in range(4):
        w.add(float(k), np.zeros((12, 16), np.uint8))
    w.close(cam)
    w = SequenceWriter(tmp_path / "s")
    w.add(0.0, np.zeros((12, 16), np.uint8))
    w.close(cam)
    assert len(list((tmp_path / "s" / "rgb").glob("*.png"))) == 1
