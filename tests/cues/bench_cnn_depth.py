"""Timing of the cnn_depth stages at a realistic network size (256 x 256), one CPU thread.

Run: ``PYTHONPATH=. python tests/cues/bench_cnn_depth.py`` (numbers go to docs/CNN.md).
``... bench_cnn_depth.py MODEL.onnx WIDTH HEIGHT`` also times your own exported network.
The network is a test-built 4-layer 3x3 conv net (16 channels), far cheaper than MiDaS or
Depth Anything; alignment and evidence costs are those of the real cue.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from monohazard.cues.base import CueSetup, FrameContext
from monohazard.cues.cnn_depth import CnnDepthConfig, CnnDepthCue
from monohazard.cues.depth_alignment import FloorAligner, FloorAlignmentConfig
from monohazard.cues.depth_models import DepthKind, DepthModelConfig, OnnxDepthModel, output_camera
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.grids.window import GridWindow
from tests.cues.cnn_helpers import constant_depth_model, conv_depth_net, render_depth


def timed(fn: object, n: int) -> float:
    """Median ms of n calls."""
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def main(n: int = 30) -> dict[str, float]:
    cam = PinholeCamera.from_fov(640, 480, 90.0)
    mount = Mounting(height=1.0, pitch=np.radians(20.0))
    img = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory() as d:
        net = OnnxDepthModel(DepthModelConfig(path=str(conv_depth_net(Path(d) / "conv.onnx")), input_size=(256, 256)))
        net.predict(img)
        out["preprocess (resize 640x480 -> 256x256, normalise)"] = timed(lambda: net.preprocess(img), n)
        out["conv net 4x(3x3, 16 ch) 256x256, 1 thread"] = timed(lambda: net.predict(img), n)

        cam_out = output_camera(cam, 256, 256)
        z = render_depth(cam_out, mount, drop_x=1.4, wall_x=8.0)
        pred = (1.0 / z - 0.05) / 0.02
        aligner = FloorAligner(FloorAlignmentConfig(), cam, mount.base_T_cam)
        aligner.fit(pred, DepthKind.INVERSE_RELATIVE)
        out["floor alignment (RANSAC 128 + IRLS)"] = timed(lambda: aligner.fit(pred, DepthKind.INVERSE_RELATIVE), n)

        path = constant_depth_model(Path(d) / "const.onnx", pred, 256, 256)
        cfg = CnnDepthConfig.model_validate(
            {"model": {"path": str(path), "kind": "inverse_relative", "input_size": [256, 256]}}
        )
        cue = CnnDepthCue(cfg, CueSetup(camera=cam, mounting=mount, resolution=0.05))
        frame = Frame(index=0, stamp=0.0, image=img, gray=img[:, :, 1].copy())
        ctx = FrameContext(frame=frame, prev_frame=None, motion=None, window=GridWindow(0.05, 160, 160, -80, -80),
                           odom_T_base=np.eye(4))
        assert cue.observe(ctx) is not None
        out["cue.metric_depth with trivial graph (preprocess + run + align)"] = timed(
            lambda: cue.metric_depth(img), n
        )
        out["cue.observe without network (trivial graph; align + backproject + evidence, stride 4)"] = timed(
            lambda: cue.observe(ctx), n
        )
    return out


def bench_file(path: str, w: int, h: int, threads: int = 1, n: int = 10) -> float:
    """Median ms of ``predict`` (preprocess + inference) of an exported network."""
    m = OnnxDepthModel(DepthModelConfig(path=path, input_size=(w, h), intra_op_num_threads=threads))
    img = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    m.predict(img)
    return timed(lambda: m.predict(img), n)


if __name__ == "__main__":
    if len(sys.argv) == 4:
        print(f"{bench_file(sys.argv[1], int(sys.argv[2]), int(sys.argv[3])):8.2f} ms  {sys.argv[1]}, 1 thread")
    else:
        for k, v in main().items():
            print(f"{v:8.2f} ms  {k}")
