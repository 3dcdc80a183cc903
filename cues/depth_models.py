"""Single-image depth networks behind one contract, and an ONNX Runtime implementation.

A :class:`DepthModel` maps one BGR image to a dense depth map and declares what that map
means (:class:`DepthKind`):

- ``metric``: depth along the optical axis in metres;
- ``relative``: affine-invariant depth, ``metric = s * pred + b`` for unknown ``s > 0, b``;
- ``inverse_relative``: affine-invariant disparity (MiDaS, Depth Anything),
  ``1 / metric = s * pred + b``.

:class:`OnnxDepthModel` runs an exported network with ONNX Runtime. ``onnxruntime`` is an
optional dependency (``pip install monohazard[cnn]``): it is imported when a model is
constructed, never when this module is imported.

The depth map covers the whole image at the network's output resolution (H', W'); it is
*not* resized back to the image. Callers scale the intrinsics per axis instead (see
:func:`output_camera`).
"""

from __future__ import annotations

import enum
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator

from monohazard.errors import ConfigError
from monohazard.geometry.camera import PinholeCamera

log = logging.getLogger(__name__)

#: ImageNet statistics, what MiDaS / Depth Anything expect after scaling to [0, 1].
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


class DepthKind(str, enum.Enum):
    """What a depth network's output means."""

    METRIC = "metric"
    RELATIVE = "relative"
    INVERSE_RELATIVE = "inverse_relative"


class DepthModelError(ConfigError):
    """A depth model cannot be loaded or does not match its configuration.

    ``source`` is the model file, so the message always names it.
    """


class DepthModelConfig(BaseModel):
    """How to run a depth network (the ``model:`` block of the ``cnn_depth`` cue).

    Attributes
    ----------
    path : str or None
        ONNX file. None (the default) is valid config but the cue refuses to start without it.
    kind : DepthKind
        Meaning of the network output.
    input_size : tuple of int
        (width, height) in pixels the image is resized to before inference.
    pixel_scale : float
        Factor applied to uint8 pixel values before normalisation (1/255 -> [0, 1]).
    mean, std : tuple of 3 floats
        Per-channel normalisation ``x = (pixel * pixel_scale - mean) / std``, in the
        network's channel order.
    channel_order : {"rgb", "bgr"}
        Channel order the network expects (frames are BGR).
    layout : {"nchw", "nhwc"}
        Input tensor layout.
    input_name, output_name : str or None
        Tensor names; None = the model's first input / output.
    intra_op_num_threads : int
        ONNX Runtime threads inside one operator (0 = ORT decides, usually all cores).
    interpolation : {"area", "linear", "cubic"}
        OpenCV resize filter for the image.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    path: str | None = Field(default=None, description="ONNX model file")
    kind: DepthKind = Field(default=DepthKind.INVERSE_RELATIVE, description="metric | relative | inverse_relative")
    input_size: tuple[int, int] = Field(default=(256, 256), description="network input (width, height), px")
    pixel_scale: float = Field(default=1.0 / 255.0, gt=0, description="uint8 -> float factor before mean/std")
    mean: tuple[float, float, float] = Field(default=IMAGENET_MEAN, description="per-channel mean (network order)")
    std: tuple[float, float, float] = Field(default=IMAGENET_STD, description="per-channel std (network order)")
    channel_order: str = Field(default="rgb", pattern="^(rgb|bgr)$", description="channel order the network expects")
    layout: str = Field(default="nchw", pattern="^(nchw|nhwc)$", description="input tensor layout")
    input_name: str | None = Field(default=None, description="input tensor name (None: first input)")
    output_name: str | None = Field(default=None, description="output tensor name (None: first output)")
    intra_op_num_threads: int = Field(default=1, ge=0, le=256, description="ORT intra-op threads (0: ORT default)")
    interpolation: str = Field(default="area", pattern="^(area|linear|cubic)$", description="image resize filter")

    @field_validator("input_size")
    @classmethod
    def _check_size(cls, v: tuple[int, int]) -> tuple[int, int]:
        if not all(8 <= n <= 8192 for n in v):
            raise ValueError(f"expected (width, height) in [8, 8192] px, got {v}")
        return v

    @field_validator("std")
    @classmethod
    def _check_std(cls, v: tuple[float, float, float]) -> tuple[float, float, float]:
        if any(s <= 0 for s in v):
            raise ValueError(f"expected positive values, got {v}")
        return v


@dataclass(frozen=True)
class DepthPrediction:
    """One network output.

    Attributes
    ----------
    depth : ndarray, shape (H', W'), float32
        Raw network output at its own resolution (units given by ``kind``); may contain
        NaN / inf when the network misbehaves -- check :attr:`finite`.
    kind : DepthKind
    """

    depth: NDArray[np.float32]
    kind: DepthKind

    @property
    def finite(self) -> bool:
        """True when every value is finite."""
        return bool(np.all(np.isfinite(self.depth)))


@runtime_checkable
class DepthModel(Protocol):
    """Contract of single-image depth networks."""

    @property
    def kind(self) -> DepthKind:
        """Meaning of :meth:`predict`'s output."""
        ...

    def predict(self, image: NDArray[np.uint8]) -> DepthPrediction:
        """Dense depth of one image.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3), uint8
            BGR colour image (OpenCV order).
        """
        ...


_INTERP = {"area": cv2.INTER_AREA, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC}


class OnnxDepthModel:
    """A depth network exported to ONNX, run on the CPU with ONNX Runtime.

    Parameters
    ----------
    config : DepthModelConfig

    Raises
    ------
    DepthModelError
        No path configured, file missing, not loadable by ONNX Runtime, unknown tensor
        names, or an input shape / type that contradicts the configuration. The message
        names the file and, for shapes, the expected and the actual shape.
    """

    def __init__(self, config: DepthModelConfig) -> None:
        self.config = config
        if config.path is None:
            raise DepthModelError("model.path", "no ONNX model configured (set model.path)")
        path = Path(config.path).expanduser()
        self.path = path
        if not path.is_file():
            raise DepthModelError(path, "ONNX model file not found")
        try:
            import onnxruntime as ort
        except ImportError as exc:
            raise DepthModelError(path, "onnxruntime is not installed (pip install 'monohazard[cnn]')") from exc
        so = ort.SessionOptions()
        so.intra_op_num_threads = config.intra_op_num_threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.log_severity_level = 3  # errors only; ORT's own warnings would flood the run log
        try:
            self._session = ort.InferenceSession(str(path), sess_options=so, providers=["CPUExecutionProvider"])
        except Exception as exc:  # ORT's pybind exceptions derive from Exception only
            raise DepthModelError(path, f"ONNX Runtime cannot load the model: {exc}") from exc
        inputs = self._session.get_inputs()
        outputs = self._session.get_outputs()
        self._input = self._pick(inputs, config.input_name, "input")
        self._output = self._pick(outputs, config.output_name, "output")
        if self._input.type not in ("tensor(float)",):
            raise DepthModelError(
                path, f"input {self._input.name!r}: expected type tensor(float), got {self._input.type}"
            )
        self._check_input_shape(list(self._input.shape))

    # ------------------------------------------------------------------ load-time checks
    def _pick(self, args: list[Any], name: str | None, what: str) -> Any:
        if not args:
            raise DepthModelError(self.path, f"model has no {what}s")
        if name is None:
            return args[0]
        for a in args:
            if a.name == name:
                return a
        known = ", ".join(repr(a.name) for a in args)
        raise DepthModelError(self.path, f"{what} {name!r} not in the model; its {what}s: {known}")

    def expected_input_shape(self) -> tuple[int, int, int, int]:
        """Input tensor shape the configuration implies: (1, 3, H, W) or (1, H, W, 3)."""
        w, h = self.config.input_size
        return (1, 3, h, w) if self.config.layout == "nchw" else (1, h, w, 3)

    def _check_input_shape(self, declared: list[Any]) -> None:
        expected = self.expected_input_shape()
        ok = len(declared) == 4 and all(
            not isinstance(d, int) or d <= 0 or d == e for d, e in zip(declared, expected, strict=False)
        )
        if not ok:
            shown = tuple(d if isinstance(d, int) else str(d) for d in declared)
            raise DepthModelError(
                self.path,
                f"input {self._input.name!r}: expected shape {expected} (layout={self.config.layout}, "
                f"input_size=(W={self.config.input_size[0]}, H={self.config.input_size[1]})), "
                f"model declares {shown}",
            )

    # ------------------------------------------------------------------ inference
    @property
    def kind(self) -> DepthKind:
        return self.config.kind

    def preprocess(self, image: NDArray[np.uint8]) -> NDArray[np.float32]:
        """Network input tensor of one BGR image.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3), uint8
            BGR colour image.

        Returns
        -------
        ndarray, float32, shape (1, 3, h, w) or (1, h, w, 3)
            ``(pixel * pixel_scale - mean) / std`` in the configured channel order and layout,
            (w, h) = ``input_size``.
        """
        c = self.config
        img = np.asarray(image)
        if img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"{self.path}: expected an (H, W, 3) BGR image, got shape {img.shape}")
        x = cv2.resize(img, c.input_size, interpolation=_INTERP[c.interpolation])
        if c.channel_order == "rgb":
            x = x[:, :, ::-1]
        mean = np.asarray(c.mean, np.float32)
        std = np.asarray(c.std, np.float32)
        # x = (pixel * pixel_scale - mean) / std
        t = (x.astype(np.float32) * np.float32(c.pixel_scale) - mean) / std
        t = t.transpose(2, 0, 1) if c.layout == "nchw" else t
        return np.ascontiguousarray(t[None], dtype=np.float32)

    def predict(self, image: NDArray[np.uint8]) -> DepthPrediction:
        """Run the network on one image.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3), uint8
            BGR colour image.

        Returns
        -------
        DepthPrediction
            Output squeezed to (H', W'); NaN / inf are passed through (see ``finite``).

        Raises
        ------
        DepthModelError
            When ONNX Runtime fails or the output is not a single-channel 2D map.
        """
        x = self.preprocess(image)
        try:
            (y,) = self._session.run([self._output.name], {self._input.name: x})
        except Exception as exc:  # ORT's pybind exceptions derive from Exception only
            raise DepthModelError(self.path, f"inference failed: {exc}") from exc
        out = np.asarray(y, dtype=np.float32)
        d = np.squeeze(out)
        if d.ndim != 2:
            raise DepthModelError(
                self.path, f"output {self._output.name!r}: expected a single-channel depth map, got shape {out.shape}"
            )
        return DepthPrediction(depth=d, kind=self.kind)


def output_camera(camera: PinholeCamera, out_width: int, out_height: int) -> PinholeCamera:
    """Intrinsics of a depth map of size (out_height, out_width) covering the full image.

    The image may be resized anisotropically to the network input, so each axis gets its
    own factor (pixel-centre convention, like :meth:`PinholeCamera.scaled`):
    ``fx' = fx * kx``, ``cx' = (cx + 0.5) * kx - 0.5`` with ``kx = W' / W`` (same for y).
    Distortion is dropped (the cue works on the raw image, like the depth oracle).
    """
    kx = out_width / camera.width
    ky = out_height / camera.height
    return PinholeCamera(
        fx=camera.fx * kx,
        fy=camera.fy * ky,
        cx=(camera.cx + 0.5) * kx - 0.5,
        cy=(camera.cy + 0.5) * ky - 0.5,
        width=out_width,
        height=out_height,
    )
