"""Test helpers for the CNN depth cue: small ONNX graphs with known outputs, and rendered depth.

Every model is built with the ``onnx.helper`` API and run through the real ONNX Runtime.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
from numpy.typing import NDArray
from onnx import TensorProto, helper, numpy_helper

from monohazard.geometry.camera import Mounting, PinholeCamera

OPSET = 17
IR_VERSION = 8


def save(graph: onnx.GraphProto, path: Path) -> Path:
    """Check and write a model (opset 17, IR 8: loadable by any onnxruntime >= 1.14)."""
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], ir_version=IR_VERSION)
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def input_info(w: int, h: int, layout: str = "nchw", dims: list[int | str] | None = None) -> onnx.ValueInfoProto:
    shape = dims if dims is not None else ([1, 3, h, w] if layout == "nchw" else [1, h, w, 3])
    return helper.make_tensor_value_info("image", TensorProto.FLOAT, shape)


def constant_depth_model(path: Path, depth: NDArray[np.floating], w: int, h: int, layout: str = "nchw") -> Path:
    """Model whose output is ``depth`` (shape (H', W')) whatever the image: Y = 0 * mean(X) + C."""
    c = np.asarray(depth, np.float32)[None, None]
    nodes = [
        helper.make_node("ReduceMean", ["image"], ["m"], axes=[1, 2, 3], keepdims=1),
        helper.make_node("Mul", ["m", "zero"], ["m0"]),
        helper.make_node("Add", ["m0", "C"], ["depth"]),
    ]
    g = helper.make_graph(
        nodes,
        "constant_depth",
        [input_info(w, h, layout)],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, list(c.shape))],
        initializer=[
            numpy_helper.from_array(c, "C"),
            numpy_helper.from_array(np.zeros((1, 1, 1, 1), np.float32), "zero"),
        ],
    )
    return save(g, path)


def channel_probe_model(path: Path, w: int, h: int, layout: str = "nchw", channel: int = 0) -> Path:
    """Model returning one channel of its (normalised) input: checks order, layout and mean/std."""
    axis = 1 if layout == "nchw" else 3
    nodes = [helper.make_node("Gather", ["image", "idx"], ["depth"], axis=axis)]
    g = helper.make_graph(
        nodes,
        "channel_probe",
        [input_info(w, h, layout)],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, h, w])],
        initializer=[numpy_helper.from_array(np.array(channel, np.int64), "idx")],
    )
    return save(g, path)


def identity_model(path: Path, w: int, h: int, dims: list[int | str] | None = None) -> Path:
    """Y = X (three output channels: not a depth map)."""
    g = helper.make_graph(
        [helper.make_node("Identity", ["image"], ["depth"])],
        "identity",
        [input_info(w, h, dims=dims)],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, dims if dims is not None else [1, 3, h, w])],
    )
    return save(g, path)


def conv_depth_net(path: Path, w: int = 256, h: int = 256, width: int = 16, layers: int = 4, seed: int = 0) -> Path:
    """A small fully-convolutional net (3x3 convs + ReLU, softplus head) of realistic input size."""
    rng = np.random.default_rng(seed)
    nodes, inits = [], []
    prev, cin = "image", 3
    for k in range(layers):
        cout = 1 if k == layers - 1 else width
        wt = (rng.standard_normal((cout, cin, 3, 3)) * np.sqrt(2.0 / (9 * cin))).astype(np.float32)
        inits += [numpy_helper.from_array(wt, f"w{k}"), numpy_helper.from_array(np.zeros(cout, np.float32), f"b{k}")]
        nodes.append(helper.make_node("Conv", [prev, f"w{k}", f"b{k}"], [f"c{k}"], pads=[1, 1, 1, 1]))
        if k < layers - 1:
            nodes.append(helper.make_node("Relu", [f"c{k}"], [f"r{k}"]))
            prev = f"r{k}"
        else:
            prev = f"c{k}"
        cin = cout
    nodes.append(helper.make_node("Softplus", [prev], ["depth"]))
    g = helper.make_graph(
        nodes, "conv_depth", [input_info(w, h)],
        [helper.make_tensor_value_info("depth", TensorProto.FLOAT, [1, 1, h, w])], initializer=inits,
    )
    return save(g, path)


def render_depth(
    camera: PinholeCamera,
    mounting: Mounting,
    drop_x: float | None = None,
    drop_depth: float = 0.3,
    wall_x: float | None = 8.0,
) -> NDArray[np.float64]:
    """Depth along the optical axis (m) of a floor scene, per pixel of ``camera``.

    The floor (z = 0) ends at x = ``drop_x`` (base frame); beyond it the floor is at
    z = -``drop_depth`` (the drop's face looks away from the camera). A wall at x = ``wall_x``
    closes the scene; without it rays above the horizon get depth inf.
    """
    vs, us = np.mgrid[0 : camera.height, 0 : camera.width]
    uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
    T = mounting.base_T_cam
    d = camera.rays(uv) @ T[:3, :3].T  # z_cam = 1, so the ray parameter is the optical depth
    o = T[:3, 3]
    best = np.full(len(uv), np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        s0 = -o[2] / d[:, 2]
        x0 = o[0] + s0 * d[:, 0]
        hit0 = (s0 > 0) & ((drop_x is None) | (x0 < (np.inf if drop_x is None else drop_x)))
        best = np.where(hit0, np.minimum(best, s0), best)
        if drop_x is not None:
            s1 = (-drop_depth - o[2]) / d[:, 2]
            x1 = o[0] + s1 * d[:, 0]
            hit1 = (s1 > 0) & (x1 >= drop_x) & ~hit0
            best = np.where(hit1, np.minimum(best, s1), best)
        if wall_x is not None:
            sw = (wall_x - o[0]) / d[:, 0]
            best = np.where(sw > 0, np.minimum(best, sw), best)
    return best.reshape(camera.height, camera.width)
