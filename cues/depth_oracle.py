"""Depth-oracle cue: ground-truth (or RGB-D) depth through the shared point sensor model.

It is the benchmark's upper bound: the best this grid and sensor model can do with
perfect per-pixel depth. It reads ``Frame.depth`` (from the input folder's ``depth/``).
Before the point model the strided depth grid is levelled on the floor plane fitted in it,
gentle ramps continuous with the floor are made floor, and horizontal band surfaces seen at
grazing angles are filled between samples (:mod:`monohazard.cues.depth_surfaces`).
"""

from __future__ import annotations

import numpy as np
from pydantic import Field

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.cues.depth_surfaces import (
    SupportMemory,
    backproject_depth_grid,
    fit_floor_plane,
    heights_above_plane,
    horizontal_fill,
    plane_from_odom,
    plane_to_odom,
    ramp_support,
)
from monohazard.cues.point_evidence import PointEvidenceConfig, PointEvidenceModel, next_floor_range


def _oracle_evidence() -> PointEvidenceConfig:
    # exact depth: a free ray clears seen structure only within 3 cm of its height (default 10 cm)
    return PointEvidenceConfig(free_height_tolerance=0.03)


class DepthOracleConfig(CueConfig):
    """Parameters of the depth-oracle cue."""

    stride: int = Field(default=6, ge=1, le=64, description="sample every stride-th pixel")
    sigma_depth_abs: float = Field(default=0.01, ge=0, description="depth std at 0 m (m)")
    sigma_depth_rel: float = Field(default=0.005, ge=0, description="depth std per metre of depth")
    level_floor: bool = Field(default=True, description="measure heights from the floor plane fitted per frame")
    floor_fit_range: float = Field(default=3.0, gt=0, le=20, description="floor-plane fit: points within (m)")
    floor_fit_max_tilt_deg: float = Field(default=1.5, ge=0, le=10, description="largest fitted floor tilt (deg)")
    floor_fit_max_offset: float = Field(default=0.03, ge=0, le=0.5, description="largest fitted floor offset (m)")
    ramp_max_slope_deg: float = Field(
        default=8.0, ge=0, le=30, description="a surface continuous with the floor below this slope is floor (0 = off)"
    )
    ramp_max_step: float = Field(default=0.04, gt=0, le=0.5, description="largest height step between ramp samples (m)")
    ramp_memory_tolerance: float = Field(
        default=0.02, ge=0, le=0.2, description="a sample within this of its cell's remembered ramp height is ramp (m)"
    )
    ramp_roughness: float = Field(default=0.01, ge=0, le=0.1, description="height tolerance of the ramp slope test (m)")
    fill_max_gap: float = Field(
        default=1.0, ge=0, le=5, description="fill horizontal band surfaces between samples up to this gap (m, 0 = off)"
    )
    standing_margin: float = Field(
        default=0.1,
        ge=0,
        le=2,
        description="band samples whose column reaches the floor within this of their footprint stand on it (m)",
    )
    fill_height_tolerance: float = Field(default=0.02, gt=0, le=0.2, description="height difference on one surface (m)")
    evidence: PointEvidenceConfig = Field(default_factory=_oracle_evidence)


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
        self.support_memory = SupportMemory()
        self.floor_odom: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self) -> None:
        self.model.reset()
        self.support_memory = SupportMemory()
        self.floor_odom = None

    def _floor_plane(self, points_base: np.ndarray, odom_T_base: np.ndarray) -> np.ndarray | None:
        """The floor plane of this frame (a, b, c) in base, or None (heights from z = 0 of base).

        Fitted on the frame's points; when the floor is not in view (a ramp or a lower floor
        fills the image), the last fitted plane moved through the odometry (the camera's nod
        and bob since that frame are in ``odom_T_base``).
        """
        cfg = self.cfg
        plane = fit_floor_plane(
            points_base,
            max_range=cfg.floor_fit_range,
            max_tilt_deg=cfg.floor_fit_max_tilt_deg,
            max_offset=cfg.floor_fit_max_offset,
        )
        if plane is not None:
            self.floor_odom = plane_to_odom(plane, odom_T_base)
            return plane
        if self.floor_odom is None:
            return None
        held = plane_from_odom(*self.floor_odom, odom_T_base)
        if held is None or np.degrees(np.arctan(np.hypot(held[0], held[1]))) > 2 * cfg.floor_fit_max_tilt_deg:
            return None
        return held if abs(held[2]) <= 2 * cfg.floor_fit_max_offset else None

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        depth = ctx.frame.depth
        if depth is None:
            return None
        cfg = self.cfg
        cam = self.setup.camera
        grid_cam = backproject_depth_grid(depth, cam.fx, cam.fy, cam.cx, cam.cy, cfg.stride)
        base_T_cam = self.setup.base_T_cam
        grid = grid_cam @ base_T_cam[:3, :3].T + base_T_cam[:3, 3]
        o = np.array(base_T_cam[:3, 3], dtype=np.float64)
        valid = np.all(np.isfinite(grid), axis=-1)
        if not np.any(valid):
            return CueObservation.empty(ctx.window)
        # heights from the floor plane seen in this frame (the camera nods and bobs on its base)
        T = np.asarray(ctx.odom_T_base, dtype=np.float64)
        plane = self._floor_plane(grid[valid], T) if cfg.level_floor else None
        if plane is not None:
            height = heights_above_plane(grid, plane)
            o[2] -= plane[0] * o[0] + plane[1] * o[1] + plane[2]
        else:
            height = grid[..., 2].copy()
        tol = cfg.evidence.floor_tolerance
        if cfg.ramp_max_slope_deg > 0:
            # cells where earlier frames followed a ramp up from the floor seed this frame's ramp
            xy = np.where(valid[..., None], grid[..., :2], 0.0).reshape(-1, 2)
            flat, remembered = self.support_memory.lookup(ctx.window, T, xy)
            flat = np.where(valid.reshape(-1), flat, -1)
            with np.errstate(invalid="ignore"):
                seed = (np.abs(height.reshape(-1) - remembered) < cfg.ramp_memory_tolerance).reshape(height.shape)
            support = ramp_support(
                grid,
                height,
                o,
                floor_tolerance=tol,
                max_slope_deg=cfg.ramp_max_slope_deg,
                max_step=cfg.ramp_max_step,
                roughness=cfg.ramp_roughness,
                seed=seed,
            )
            self.support_memory.store(np.where(support.reshape(-1), flat, -1), height.reshape(-1))
            height = np.where(support, 0.0, height)  # ramps are floor: height 0
        else:
            support = np.zeros(height.shape, bool)
        levelled = np.concatenate([grid[..., :2], height[..., None]], axis=-1)
        sigma = cfg.sigma_depth_abs + cfg.sigma_depth_rel * grid_cam[..., 2]
        with np.errstate(invalid="ignore"):
            band = valid & ~support & (height >= self.setup.band_min) & (height <= self.setup.band_max)
            # structure standing on the floor at its own footprint (walls, box faces, legs) is an
            # obstacle: the floor seen below it in its image column comes up to it, and nothing
            # between them is nearer (a shelf board's top has its nearer front edge below it)
            r = np.hypot(grid[..., 0] - o[0], grid[..., 1] - o[1])
            floor = valid & (np.abs(height) < tol)
            standing = (
                band
                & (next_floor_range(floor, np.where(floor, r, np.nan)) <= r + cfg.standing_margin)
                & (_nearest_below(floor, np.where(valid, r, np.inf)) >= r - cfg.standing_margin)
            )
        if cfg.standing_margin <= 0:
            standing[:] = False
        band &= ~standing
        pts = levelled[valid]
        sig = sigma[valid]
        stand = standing[valid]
        if cfg.fill_max_gap > 0:
            filled, src = horizontal_fill(
                levelled,
                height,
                band,
                o,
                height_tolerance=cfg.fill_height_tolerance,
                max_gap=cfg.fill_max_gap,
                spacing=0.5 * self.setup.resolution,
            )
            if len(filled):
                pts = np.concatenate([pts, filled])
                sig = np.concatenate([sig, sigma.reshape(-1)[src]])
                stand = np.concatenate([stand, np.zeros(len(filled), bool)])
        # sigma_d = a + b d
        return self.model.observe(pts, sig, o, ctx.window, ctx.odom_T_base, standing=stand)


def _nearest_below(floor: np.ndarray, rng: np.ndarray) -> np.ndarray:
    """Per sample, the smallest range (m) of the samples strictly below it in its column, down to the next floor sample.

    ``floor`` (h, w) bool, ``rng`` (h, w) horizontal ranges (inf where no reading); inf where there is
    nothing between a sample and the floor below it.
    """
    h = floor.shape[0]
    out = np.full(rng.shape, np.inf)
    run = np.full(rng.shape[1], np.inf)  # min range since the last floor sample, going up the column
    for v in range(h - 1, -1, -1):
        out[v] = run
        run = np.where(floor[v], np.inf, np.minimum(run, rng[v]))
    return out
