"""Camera model: undistortion in the input layer, distortion models, REP 103 mountings."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from monohazard.errors import ConfigError, GeometryError
from monohazard.geometry.camera import (
    BASE_R_OPTICAL,
    Mounting,
    PinholeCamera,
    Undistorter,
    camera_info_dict,
    load_camera_info,
    parse_mounting,
)
from monohazard.geometry.transforms import make_transform

PLUMB_BOB = (-0.25, 0.08, 0.001, -0.0005, 0.0)
LETHAL_L = float(np.log(0.8 / 0.2))


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.3, 2.0),
    st.floats(-1.0, 1.0),
    st.floats(-0.5, 0.5),
    st.floats(-3.0, 3.0),
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 1.0),
)
def test_mounting_round_trips_through_rep103(
    h: float, pitch: float, roll: float, yaw: float, x: float, y: float
) -> None:
    m = Mounting(height=h, pitch=pitch, roll=roll, yaw=yaw, x=x, y=y)
    T = m.base_T_cam
    q = Rotation.from_matrix(T[:3, :3]).as_quat()
    back = Mounting.from_translation_quaternion(T[:3, 3], q)
    np.testing.assert_allclose(back.base_T_cam, T, atol=1e-9)
    # the same camera given through its REP 103 body frame (camera_link: x forward)
    base_T_link = T @ make_transform(BASE_R_OPTICAL.T, [0, 0, 0])
    np.testing.assert_allclose(Mounting.from_base_T_cam(base_T_link, "body").base_T_cam, T, atol=1e-9)


def test_mounting_yaml_forms(tmp_path: Path) -> None:
    # a level camera 0.8 m up looking forward, as tf2_echo base_link camera_optical_frame prints it
    q = Rotation.from_matrix(BASE_R_OPTICAL).as_quat()
    m = parse_mounting({"translation": [0.1, 0.0, 0.8], "rotation": [float(v) for v in q]}, "m.yaml")
    assert (m.height, m.x) == pytest.approx((0.8, 0.1)) and abs(m.pitch) < 1e-12 and abs(m.yaw) < 1e-12
    with pytest.raises(ConfigError, match=r"m\.yaml: mounting\.rotation: quaternion norm is 2\.000000"):
        parse_mounting({"translation": [0, 0, 1], "rotation": [0, 0, 0, 2]}, "m.yaml")
    with pytest.raises(ConfigError, match=r"m\.yaml: rotation: field required"):
        parse_mounting({"translation": [0, 0, 1]}, "m.yaml")
    with pytest.raises(ConfigError, match=r"unknown field\(s\) \['pitch'\] next to translation/rotation"):
        parse_mounting({"translation": [0, 0, 1], "rotation": [0, 0, 0, 1], "pitch": 1}, "m.yaml")
    with pytest.raises(ConfigError, match=r"mounting\.height: expected > 0 m"):
        parse_mounting({"translation": [0, 0, -1], "rotation": [float(v) for v in q]}, "m.yaml")


def test_distortion_models_and_refusal(tmp_path: Path) -> None:
    cam = PinholeCamera(100, 100, 80, 60, 160, 120, (0.1, -0.02, 0.003, 0.0), "equidistant")
    doc = camera_info_dict(cam)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(doc))
    back = load_camera_info(tmp_path / "c.yaml")
    assert back.distortion_model == "equidistant" and back.dist == cam.dist
    uv = np.array([[5.0, 7.0], [150.0, 110.0], [80.0, 60.0]])
    for c in (cam, PinholeCamera(100, 100, 80, 60, 160, 120, PLUMB_BOB)):
        np.testing.assert_allclose(c.undistort_points(c.distort_points(uv)), uv, atol=1e-4)
    doc["distortion_model"] = "fisheye624"
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r"bad\.yaml: distortion_model: 'fisheye624' is not supported"):
        load_camera_info(tmp_path / "bad.yaml")
    with pytest.raises(GeometryError, match="equidistant distortion needs 4 coefficients, got 5"):
        Undistorter(PinholeCamera(100, 100, 80, 60, 160, 120, PLUMB_BOB, "equidistant"))
    doc["distortion_model"] = "plumb_bob"
    doc["distortion_coefficients"]["data"] = [0.1, 0.2]
    (tmp_path / "short.yaml").write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match=r"short\.yaml: camera: plumb_bob distortion needs 4, 5, 8, 12 or 14"):
        load_camera_info(tmp_path / "short.yaml")


def test_undistorter_inverts_distortion() -> None:
    cam = PinholeCamera(100, 100, 79.5, 59.5, 160, 120, PLUMB_BOB)
    rng = np.random.default_rng(5)
    ideal = cv2.GaussianBlur(rng.integers(0, 255, (120, 160), dtype=np.uint8), (0, 0), 2.0)
    distorted = distort_image(cam, ideal)
    back = Undistorter(cam).image(distorted)
    inner = (slice(20, 100), slice(25, 135))
    err = np.abs(back[inner].astype(float) - ideal[inner].astype(float))
    assert float(err.mean()) < 2.0
    assert float(np.abs(distorted[inner].astype(float) - ideal[inner].astype(float)).mean()) > 5 * float(err.mean())


def distort_image(cam: PinholeCamera, ideal: np.ndarray, nearest: bool = False) -> np.ndarray:
    """What a lens with ``cam.dist`` records of an ideal pinhole image: I_d(u_d) = I(undistort(u_d))."""
    h, w = ideal.shape[:2]
    uu, vv = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    src = cam.undistort_points(np.column_stack([uu.ravel(), vv.ravel()])).reshape(h, w, 2).astype(np.float32)
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return np.asarray(cv2.remap(ideal, src[..., 0], src[..., 1], interp, borderMode=cv2.BORDER_REPLICATE))


def test_frames_reach_the_pipeline_undistorted(synthetic_sequence: Path, tmp_path: Path) -> None:
    """A distorted folder with D in camera_info.yaml: the pipeline gets the ideal image back and
    pinhole intrinsics; with D left out it gets the distorted image."""
    from monohazard.config import load_config
    from monohazard.fusion.runner import run_sequence

    ideal_dir = tmp_path / "ideal"
    shutil.copytree(synthetic_sequence, ideal_dir)
    cam = load_camera_info(ideal_dir / "camera_info.yaml")
    lens = PinholeCamera(cam.fx, cam.fy, cam.cx, cam.cy, cam.width, cam.height, PLUMB_BOB)
    rng = np.random.default_rng(11)
    smooth = cv2.GaussianBlur(rng.integers(0, 255, (cam.height, cam.width, 3), dtype=np.uint8), (0, 0), 2.0)
    for p in (ideal_dir / "rgb").iterdir():
        cv2.imwrite(str(p), smooth)
    info = yaml.safe_load((ideal_dir / "camera_info.yaml").read_text())
    results = {}
    for name, coeffs in (("with_D", list(PLUMB_BOB)), ("ignored_D", [0.0] * 5)):
        d = tmp_path / name
        shutil.copytree(ideal_dir, d)
        for p in (d / "rgb").iterdir():
            cv2.imwrite(str(p), distort_image(lens, smooth))
        info["distortion_coefficients"]["data"] = coeffs
        (d / "camera_info.yaml").write_text(yaml.safe_dump(info))
        cfg = tmp_path / "c.yaml"
        cfg.write_text("version: 1\ncues:\n  - cue: depth_oracle\n")
        seen: list[np.ndarray] = []

        def keep(pipe: Any, _res: Any, seen: list[np.ndarray] = seen) -> None:
            seen.append(pipe.last_frame.image)

        run_sequence(d, load_config(cfg), tmp_path / f"out_{name}", on_frame=keep)
        results[name] = seen[-1]
    inner = (slice(20, 100), slice(25, 135))
    err = {k: float(np.abs(v[inner].astype(float) - smooth[inner].astype(float)).mean()) for k, v in results.items()}
    assert err["with_D"] < 2.0 and err["ignored_D"] > 5 * err["with_D"], err
