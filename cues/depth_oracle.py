"""Depth-oracle cue: ground-truth (or RGB-D) depth through the shared point sensor model.

It is the benchmark's upper bound: the best this grid and sensor model can do with
perfect per-pixel depth. It reads ``Frame.depth`` (from the input folder's ``depth/``).
"""

from __future__ import annotations

from pydantic import Field

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.cues.point_evidence import PointEvidenceConfig, PointEvidenceModel, backproject_depth


class DepthOracleConfig(CueConfig):
    """Parameters of the depth-oracle cue."""

    stride: int = Field(default=6, ge=1, le=64, description="sample every stride-th pixel")
    sigma_depth_abs: float = Field(default=0.01, ge=0, description="depth std at 0 m (m)")
    sigma_depth_rel: float = Field(default=0.005, ge=0, description="depth std per metre of depth")
    evidence: PointEvidenceConfig = Field(default_factory=PointEvidenceConfig)


class DepthOracleCue(Cue[DepthOracleConfig]):
    """Per-pixel depth -> 3D points in base -> drop-off / overhang evidence."""

    name = "depth_oracle"
    needs_depth = True

    def __init__(self, config: DepthOracleConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.cfg = config
        self.model = PointEvidenceModel(
            config.evidence, setup.band_min, setup.band_max, setup.resolution, setup.max_range
        )

    def reset(self) -> None:
        self.model.reset()

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        depth = ctx.frame.depth
        if depth is None:
            return None
        cam = self.setup.camera
        pts_cam, _ = backproject_depth(depth, cam.fx, cam.fy, cam.cx, cam.cy, self.cfg.stride)
        if len(pts_cam) == 0:
            return CueObservation.empty(ctx.window)
        base_T_cam = self.setup.base_T_cam
        pts_base = pts_cam @ base_T_cam[:3, :3].T + base_T_cam[:3, 3]
        # sigma_d = a + b d
        sigma = self.cfg.sigma_depth_abs + self.cfg.sigma_depth_rel * pts_cam[:, 2]
        return self.model.observe(pts_base, sigma, base_T_cam[:3, 3], ctx.window, ctx.odom_T_base)
