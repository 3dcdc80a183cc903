"""A complete third-party cue plugin: dark floor patches near the robot read as drop-offs."""

from __future__ import annotations

import numpy as np
from pydantic import Field

from monohazard.cues.base import Cue, CueConfig, CueObservation, FrameContext, HazardClass
from monohazard.geometry.camera import ground_points


class DarkFloorConfig(CueConfig):
    threshold: int = Field(default=40, ge=0, le=255, description="grey level below which a pixel is 'dark'")
    llr: float = Field(default=0.5, gt=0, description="drop-off LLR of a dark floor pixel")
    stride: int = Field(default=16, ge=1)


class DarkFloorCue(Cue[DarkFloorConfig]):
    """Toy cue: very dark pixels below the horizon are drop-off evidence, bright ones against."""

    name = "dark_floor"

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        cfg = self.config  # typed: DarkFloorConfig
        g = ctx.frame.gray[:: cfg.stride, :: cfg.stride]
        vs, us = np.mgrid[0 : g.shape[0], 0 : g.shape[1]] * cfg.stride
        P, ok = ground_points(self.setup.camera, self.setup.base_T_cam, np.column_stack([us.ravel(), vs.ravel()]))
        xy = P[ok, :2] @ ctx.odom_T_base[:2, :2].T + ctx.odom_T_base[:2, 3]
        rows, cols, inside = ctx.window.cell_of(xy)
        llr = np.where(g.ravel()[ok] < cfg.threshold, cfg.llr, -cfg.llr)[inside]
        obs = CueObservation.empty(ctx.window)
        obs.llr[HazardClass.DROPOFF][rows[inside], cols[inside]] = llr
        obs.observed[HazardClass.DROPOFF][rows[inside], cols[inside]] = True
        return obs
