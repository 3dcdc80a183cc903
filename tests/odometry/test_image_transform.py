"""The paper's image transform: Harris corners, similarity recovery, config errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.frame import Frame
from monohazard.geometry.camera import PinholeCamera
from monohazard.odometry.config import OdometryConfig
from monohazard.odometry.errors import OdometryError
from monohazard.odometry.image_transform import ImageTransform, ImageTransformConfig, harris_corners, similarity_params
from monohazard.odometry.visual import VisualOdometryConfig
from monohazard.sim.floor_plane import floor_texture

CAM = PinholeCamera.from_fov(640, 480, 70.0)


def _frame(k: int, g: np.ndarray) -> Frame:
    return Frame(index=k, stamp=k / 30.0, image=np.dstack([g] * 3), gray=g)


def test_harris_finds_rectangle_corners() -> None:
    img = np.zeros((120, 160), np.uint8)
    img[30:80, 40:120] = 255
    uv = harris_corners(img, sigma=1.7, radius=2, max_corners=4)
    true = np.array([[40, 30], [119, 30], [40, 79], [119, 79]], float)
    d = np.linalg.norm(uv[:, None] - true[None], axis=2)
    assert len(uv) == 4
    assert d.min(axis=0).max() < 2.5


@pytest.mark.parametrize("detector", ["sift", "orb", "klt"])
def test_similarity_recovered_from_warped_texture(detector: str) -> None:
    tex = floor_texture(700, seed=11)[:480, :640].copy()
    angle_deg, scale, shift = 2.0, 1.02, (4.0, -3.0)
    A = cv2.getRotationMatrix2D((320.0, 240.0), angle_deg, scale)  # OpenCV angle: counter-clockwise on screen
    A[:, 2] += shift
    warped = cv2.warpAffine(tex, A, (640, 480), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    src = ImageTransform(ImageTransformConfig(detector=detector, metric_from_floor=False), CAM, None)
    src.update(_frame(0, tex))
    est = src.update(_frame(1, warped))
    assert est.image_T_previmage is not None
    assert not est.metric
    s, th, _, _ = similarity_params(est.image_T_previmage)
    assert s == pytest.approx(scale, abs=3e-3)
    # getRotationMatrix2D's positive angle is a negative rotation in (u right, v down) pixel axes
    assert np.degrees(th) == pytest.approx(-angle_deg, abs=0.1)
    centre = est.image_T_previmage @ np.array([320.0, 240.0, 1.0])
    np.testing.assert_allclose(centre[:2], np.array([320.0, 240.0]) + shift, atol=0.5)


def test_blank_images_raise() -> None:
    src = ImageTransform(ImageTransformConfig(), CAM, None)
    g = np.full((480, 640), 100, np.uint8)
    src.update(_frame(0, g))
    with pytest.raises(OdometryError, match="0 matches, need 8"):
        src.update(_frame(1, g))


def test_config_unknown_detector() -> None:
    with pytest.raises(ValidationError, match=r"detector\n.*'sift', 'orb' or 'klt'"):
        ImageTransformConfig(detector="surf")  # type: ignore[arg-type]


def test_config_rejects_unknown_field_and_bad_values() -> None:
    with pytest.raises(ValidationError, match=r"harris_sigmaa\n.*Extra inputs are not permitted"):
        ImageTransformConfig.model_validate({"harris_sigmaa": 1.7})
    with pytest.raises(ValidationError, match=r"ransac_confidence\n.*less than 1"):
        ImageTransformConfig(ransac_confidence=1.5)
    with pytest.raises(ValidationError, match="on_failure"):
        VisualOdometryConfig.model_validate({"on_failure": "crash"})


def test_config_union_dispatches_on_kind() -> None:
    cfg = OdometryConfig.model_validate(
        {"sources": [{"kind": "vo"}, {"kind": "image_transform", "detector": "orb"}, {"kind": "external"}]}
    )
    assert [type(s).__name__ for s in cfg.sources] == [
        "VisualOdometryConfig",
        "ImageTransformConfig",
        "ExternalPosesConfig",
    ]
    with pytest.raises(ValidationError, match="does not match any of the expected tags"):
        OdometryConfig.model_validate({"sources": [{"kind": "lidar"}]})
