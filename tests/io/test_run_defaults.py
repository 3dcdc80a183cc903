"""Defaults that cannot mislead: VO fallback, loud no-motion warnings, pictures."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest

from monohazard.cli import main
from monohazard.config import parse_config
from monohazard.fusion.runner import motion_warnings
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.pictures import DROPOFF, map_picture, overlay_picture


def test_default_chain_falls_back_to_vo() -> None:
    kinds = [s.kind for s in parse_config({"version": 1}).config.odometry.sources]
    assert kinds == ["external", "vo"]


def test_motion_warnings_thresholds() -> None:
    assert motion_warnings(100, 10, 2.0) == []
    assert "no motion estimate on 60 of 100 frames" in motion_warnings(100, 60, 2.0)[0]
    assert "the robot never moved (path 0.000 m over 100 frames)" in motion_warnings(100, 0, 0.0)[0]


def test_static_image_folder_says_so_loudly(
    synthetic_sequence: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A plain image folder without poses, external odometry only: every frame without motion."""
    plain = tmp_path / "plain"
    plain.mkdir()
    for k, p in enumerate(sorted((synthetic_sequence / "rgb").iterdir())[:6]):
        shutil.copy(p, plain / f"frame_{k + 1}.png")
    shutil.copy(synthetic_sequence / "camera_info.yaml", plain)
    cfg = tmp_path / "c.yaml"
    cfg.write_text("version: 1\nodometry: {sources: [{kind: external}]}\ncues:\n  - cue: flow_discontinuity\n")
    out = tmp_path / "o"
    assert main(["run", str(plain), "--out", str(out), "--config", str(cfg), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "WARNING: no motion estimate on 6 of 6 frames" in captured.out
    assert "monohazard: WARNING: the robot never moved" in captured.err
    doc = json.loads((out / "run.json").read_text())
    assert len(doc["warnings"]) == 2 and doc["path_length_m"] == 0.0


def test_pictures_have_legend_robot_and_hazards() -> None:
    cam = PinholeCamera.from_fov(160, 120, 65.0)
    mnt = Mounting(height=1.0, pitch=0.2)
    drop = np.full((80, 80), -1, np.int8)
    drop[30:50, 10:70] = 0
    drop[30:50, 60:70] = 100  # lethal 2.0..2.5 m ahead of the robot at the grid centre
    occ = {"dropoff": drop, "overhang": np.where(drop >= 0, 0, -1).astype(np.int8)}
    T = np.eye(4)
    pic = map_picture(occ, 0.05, (-2.0, -2.0), T, mnt, cam, 12.5, path_xy=[(-1.0, 0.0), (0.0, 0.0)], frame=7)
    assert pic.shape == (640, 640, 3)
    assert np.count_nonzero(np.all(pic == DROPOFF, axis=2)) > 100
    ov = overlay_picture(np.full((120, 160, 3), 90, np.uint8), occ, 0.05, (-2.0, -2.0), T, mnt, cam, 12.5, frame=7)
    assert ov.shape == (480, 640, 3)
    red = (ov[..., 2].astype(int) - ov[..., 1].astype(int)) > 60
    assert red[240:, :].any()  # the lethal band projects onto the floor below the horizon
    cv2.imencode(".png", pic)
