"""CNN depth cue: a single-image depth network, aligned to the floor, through the point sensor model.

Per processed frame::

    image --network--> pred (H', W')  --floor alignment (relative kinds)--> metric depth z
          --back-projection--> points in base --PointEvidenceModel--> drop-off / overhang LLR

The depth std grows with depth and with the frame's alignment residual ``r``
(dimensionless, ~ relative depth error on the floor)::

    sigma_d = sigma_depth_abs + (sigma_depth_rel + residual_gain * r) * z

Frames whose prediction is not finite, or whose alignment is rejected, give no evidence
(``observe`` returns None); so do the frames skipped by ``every_n_frames``.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.cues.depth_alignment import AlignmentResult, FloorAligner, FloorAlignmentConfig, apply_alignment
from monohazard.cues.depth_models import (
    DepthKind,
    DepthModel,
    DepthModelConfig,
    DepthModelError,
    OnnxDepthModel,
    output_camera,
)
from monohazard.cues.point_evidence import PointEvidenceConfig, PointEvidenceModel, backproject_depth
from monohazard.geometry.camera import PinholeCamera

log = logging.getLogger(__name__)


class CnnDepthConfig(CueConfig):
    """Parameters of the ``cnn_depth`` cue (lengths in m)."""

    model: DepthModelConfig = Field(default_factory=DepthModelConfig, description="the depth network")
    alignment: FloorAlignmentConfig = Field(default_factory=FloorAlignmentConfig, description="floor alignment")
    align_metric: bool = Field(default=False, description="also floor-align metric models (scale/shift drift)")
    every_n_frames: int = Field(default=1, ge=1, le=1000, description="run the network on every n-th frame")
    stride: int = Field(default=4, ge=1, le=64, description="sample every stride-th depth-map pixel")
    sigma_depth_abs: float = Field(default=0.03, ge=0, description="depth std at 0 m (m)")
    sigma_depth_rel: float = Field(default=0.05, ge=0, description="depth std per metre of depth (oracle: 0.005)")
    residual_gain: float = Field(default=1.0, ge=0, description="extra relative std per unit alignment residual")
    max_depth: float = Field(default=15.0, gt=0, description="depths beyond this are no reading (m)")
    evidence: PointEvidenceConfig = Field(default_factory=PointEvidenceConfig)


class CnnDepthCue(Cue[CnnDepthConfig]):
    """Monocular depth network -> floor-aligned metric depth -> drop-off / overhang evidence.

    Parameters
    ----------
    config : CnnDepthConfig
    setup : CueSetup
    model : DepthModel, optional
        A ready model (tests, Python users). By default an :class:`OnnxDepthModel` is
        built from ``config.model``.

    Raises
    ------
    DepthModelError
        No ``model.path`` configured, the file is missing, or it does not match the config.
    """

    name = "cnn_depth"

    def __init__(self, config: CnnDepthConfig, setup: CueSetup, model: DepthModel | None = None) -> None:
        super().__init__(config, setup)
        self.cfg = config
        if model is None:
            if config.model.path is None:
                raise DepthModelError(
                    "cnn_depth.params.model.path",
                    "cnn_depth needs an ONNX depth network: set params.model.path (see docs/CNN.md)",
                )
            model = OnnxDepthModel(config.model)
        self.depth_model: DepthModel = model
        self.aligner = FloorAligner(config.alignment, setup.camera, setup.base_T_cam)
        self.evidence = PointEvidenceModel(
            config.evidence, setup.band_min, setup.band_max, setup.resolution, setup.max_range
        )
        self._cams: dict[tuple[int, int], PinholeCamera] = {}
        self.last_alignment: AlignmentResult | None = None
        self.last_depth: NDArray[np.float32] | None = None
        self.stats: dict[str, int] = {}
        self.reset()

    def reset(self) -> None:
        """Restart the frame counter and the diagnostics."""
        self._count = 0
        self._warned_nonfinite = False
        self.last_alignment = None
        self.last_depth = None
        self.evidence.reset()
        self.stats = {"frames": 0, "inferred": 0, "nonfinite": 0, "align_failed": 0, "used": 0}

    def _camera(self, shape: tuple[int, int]) -> PinholeCamera:
        key = (int(shape[0]), int(shape[1]))
        if key not in self._cams:
            self._cams[key] = output_camera(self.setup.camera, key[1], key[0])
        return self._cams[key]

    def metric_depth(self, image: NDArray[np.uint8]) -> NDArray[np.float32] | None:
        """Metric depth of one image along the optical axis, or None.

        Parameters
        ----------
        image : ndarray, shape (H, W, 3), uint8
            BGR frame.

        Returns
        -------
        ndarray, shape (H', W'), float32, or None
            Depth in metres at the network's output resolution; NaN = no reading (beyond
            ``max_depth``, or non-positive aligned depth / disparity). None when the network
            output is not finite or the floor alignment is rejected (see
            :attr:`last_alignment` for why).
        """
        self.stats["inferred"] += 1
        pred = self.depth_model.predict(image)
        self.last_alignment = None
        if not pred.finite:
            self.stats["nonfinite"] += 1
            if not self._warned_nonfinite:
                log.warning("cnn_depth: the depth network returned NaN/inf; such frames give no evidence")
                self._warned_nonfinite = True
            return None
        kind = pred.kind
        if kind is DepthKind.METRIC and not self.cfg.align_metric:
            z = np.where(pred.depth > 0, pred.depth, np.nan).astype(np.float32)
        else:
            fit_kind = DepthKind.RELATIVE if kind is DepthKind.METRIC else kind
            res = self.aligner.fit(pred.depth, fit_kind)
            self.last_alignment = res
            if not res.ok:
                self.stats["align_failed"] += 1
                log.debug("cnn_depth: floor alignment rejected: %s", res.reason)
                return None
            z = apply_alignment(pred.depth, fit_kind, res)
        z[~(z <= self.cfg.max_depth)] = np.nan
        return z

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        """Evidence on ``ctx.window``, or None (skipped frame, NaN output, rejected alignment)."""
        self.stats["frames"] += 1
        k = self._count
        self._count += 1
        if k % self.cfg.every_n_frames != 0:
            return None
        z = self.metric_depth(ctx.frame.image)
        self.last_depth = z
        if z is None:
            return None
        cam = self._camera(z.shape)
        pts_cam, _ = backproject_depth(z, cam.fx, cam.fy, cam.cx, cam.cy, self.cfg.stride)
        self.stats["used"] += 1
        if len(pts_cam) == 0:
            return CueObservation.empty(ctx.window)
        base_T_cam = self.setup.base_T_cam
        pts_base = pts_cam @ base_T_cam[:3, :3].T + base_T_cam[:3, 3]
        r = self.last_alignment.residual if self.last_alignment is not None else 0.0
        # sigma_d = a + (b + g r) z
        sigma = self.cfg.sigma_depth_abs + (self.cfg.sigma_depth_rel + self.cfg.residual_gain * r) * pts_cam[:, 2]
        return self.evidence.observe(pts_base, sigma, base_T_cam[:3, 3], ctx.window, ctx.odom_T_base)
