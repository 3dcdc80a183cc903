"""OnnxDepthModel: loading, shape validation and preprocessing, through the real ONNX Runtime."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.cues.depth_models import DepthKind, DepthModel, DepthModelConfig, DepthModelError, OnnxDepthModel
from tests.cues.cnn_helpers import channel_probe_model, constant_depth_model, conv_depth_net, identity_model

W, H = 40, 30


def bgr_image(b: int, g: int, r: int, w: int = 64, h: int = 48) -> np.ndarray:
    img = np.empty((h, w, 3), np.uint8)
    img[:] = (b, g, r)
    return img


def test_import_does_not_load_onnxruntime() -> None:
    code = "import sys, monohazard.cues.cnn_depth, monohazard.cues.depth_models; print('onnxruntime' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_constant_model_roundtrip(tmp_path: Path) -> None:
    depth = np.random.default_rng(0).uniform(0.5, 5.0, (H, W)).astype(np.float32)
    path = constant_depth_model(tmp_path / "c.onnx", depth, W, H)
    m = OnnxDepthModel(DepthModelConfig(path=str(path), kind=DepthKind.METRIC, input_size=(W, H)))
    assert isinstance(m, DepthModel)
    pred = m.predict(bgr_image(1, 2, 3))
    assert pred.kind is DepthKind.METRIC
    assert pred.finite
    assert pred.depth.shape == (H, W) and pred.depth.dtype == np.float32
    np.testing.assert_array_equal(pred.depth, depth)


@pytest.mark.parametrize("layout", ["nchw", "nhwc"])
@pytest.mark.parametrize(("order", "expect_value"), [("rgb", 30), ("bgr", 10)])
def test_preprocessing_order_layout_and_normalisation(
    tmp_path: Path, layout: str, order: str, expect_value: int
) -> None:
    path = channel_probe_model(tmp_path / "p.onnx", W, H, layout=layout, channel=0)
    mean, std = (0.1, 0.2, 0.3), (0.5, 0.25, 0.125)
    cfg = DepthModelConfig(path=str(path), input_size=(W, H), layout=layout, channel_order=order, mean=mean, std=std)
    pred = OnnxDepthModel(cfg).predict(bgr_image(10, 20, 30))
    # x = (pixel * pixel_scale - mean) / std, first channel of the network's order
    np.testing.assert_allclose(pred.depth, (expect_value / 255.0 - mean[0]) / std[0], rtol=1e-6)


def test_image_is_resized_to_input_size(tmp_path: Path) -> None:
    path = channel_probe_model(tmp_path / "p.onnx", W, H)
    cfg = DepthModelConfig(path=str(path), input_size=(W, H), mean=(0, 0, 0), std=(1, 1, 1), pixel_scale=1.0)
    img = np.zeros((300, 400, 3), np.uint8)
    img[:150, :, 2] = 200  # top half red
    pred = OnnxDepthModel(cfg).predict(img)
    assert pred.depth.shape == (H, W)
    assert pred.depth[: H // 2 - 1].min() == pytest.approx(200) and pred.depth[H // 2 + 1 :].max() == 0


def test_missing_file_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "nope" / "midas.onnx"
    with pytest.raises(DepthModelError, match=r"nope[/\\]midas\.onnx: ONNX model file not found"):
        OnnxDepthModel(DepthModelConfig(path=str(missing)))


def test_no_path_is_a_clear_error() -> None:
    with pytest.raises(DepthModelError, match=r"model\.path"):
        OnnxDepthModel(DepthModelConfig())


def test_wrong_input_shape_names_file_expected_and_actual(tmp_path: Path) -> None:
    path = constant_depth_model(tmp_path / "small.onnx", np.ones((H, W)), W, H)
    msg = r"small\.onnx: input 'image': expected shape \(1, 3, 256, 320\).*declares \(1, 3, 30, 40\)"
    with pytest.raises(DepthModelError, match=msg):
        OnnxDepthModel(DepthModelConfig(path=str(path), input_size=(320, 256)))


def test_wrong_layout_is_a_shape_error(tmp_path: Path) -> None:
    path = constant_depth_model(tmp_path / "nchw.onnx", np.ones((H, W)), W, H, layout="nchw")
    with pytest.raises(DepthModelError, match=r"expected shape \(1, 30, 40, 3\).*layout=nhwc"):
        OnnxDepthModel(DepthModelConfig(path=str(path), input_size=(W, H), layout="nhwc"))


def test_symbolic_dimensions_are_accepted(tmp_path: Path) -> None:
    dyn = identity_model(tmp_path / "dyn.onnx", W, H, dims=["batch", 3, "height", "width"])
    m = OnnxDepthModel(DepthModelConfig(path=str(dyn), input_size=(W, H)))
    # three output channels are not a depth map: clear error at predict time
    with pytest.raises(DepthModelError, match=r"dyn\.onnx: output 'depth': expected a single-channel depth map"):
        m.predict(bgr_image(0, 0, 0))


def test_not_an_onnx_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"this is not a protobuf")
    with pytest.raises(DepthModelError, match=r"bad\.onnx: ONNX Runtime cannot load the model"):
        OnnxDepthModel(DepthModelConfig(path=str(bad)))


def test_unknown_tensor_names(tmp_path: Path) -> None:
    path = constant_depth_model(tmp_path / "c.onnx", np.ones((H, W)), W, H)
    with pytest.raises(DepthModelError, match=r"input 'pixel_values' not in the model; its inputs: 'image'"):
        OnnxDepthModel(DepthModelConfig(path=str(path), input_size=(W, H), input_name="pixel_values"))
    with pytest.raises(DepthModelError, match=r"output 'predicted_depth' not in the model; its outputs: 'depth'"):
        OnnxDepthModel(DepthModelConfig(path=str(path), input_size=(W, H), output_name="predicted_depth"))


def test_nan_output_is_flagged_not_raised(tmp_path: Path) -> None:
    d = np.ones((H, W), np.float32)
    d[3, 4] = np.nan
    path = constant_depth_model(tmp_path / "nan.onnx", d, W, H)
    pred = OnnxDepthModel(DepthModelConfig(path=str(path), input_size=(W, H))).predict(bgr_image(0, 0, 0))
    assert not pred.finite


def test_thread_count_reaches_the_session(tmp_path: Path) -> None:
    path = constant_depth_model(tmp_path / "c.onnx", np.ones((H, W)), W, H)
    m = OnnxDepthModel(DepthModelConfig(path=str(path), input_size=(W, H), intra_op_num_threads=2))
    assert m._session.get_session_options().intra_op_num_threads == 2


def test_config_validation() -> None:
    with pytest.raises(ValidationError, match="extra"):
        DepthModelConfig(weights="x.onnx")  # type: ignore[call-arg]
    with pytest.raises(ValidationError, match="8192"):
        DepthModelConfig(input_size=(4, 256))
    with pytest.raises(ValidationError, match="positive"):
        DepthModelConfig(std=(0.2, 0.0, 0.2))
    with pytest.raises(ValidationError, match="channel_order"):
        DepthModelConfig(channel_order="rbg")
    with pytest.raises(ValidationError, match="kind"):
        DepthModelConfig(kind="disparity")  # type: ignore[arg-type]


def test_realistic_size_conv_net_runs(tmp_path: Path) -> None:
    path = conv_depth_net(tmp_path / "conv.onnx", 256, 256)
    m = OnnxDepthModel(DepthModelConfig(path=str(path), input_size=(256, 256)))
    img = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    pred = m.predict(img)
    assert pred.depth.shape == (256, 256)
    assert pred.finite and pred.depth.min() >= 0 and pred.depth.std() > 0
