"""Expected-flow room-model cue: does each tracked feature move like the floor, a wall, or neither?

The expected-flow method of "Inspecting Monocular Depth Perception" (sections V-B, VI-B, VII-A):
per KLT track, an inverse-depth measurement under the known motion is scored against floor,
below-floor, object, height-band and room-surface hypotheses.

The method, its equations and its measured behaviour: docs/CUES.md (``expected_flow``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator
from scipy.special import ndtr

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.motion_geometry import (
    PoseHistory,
    aggregate_cells,
    camb_T_cama,
    inv2,
    pixel_covariance,
    project_inverse_depth,
    to_odom_xy,
)
from monohazard.cues.products import ProductRequest, TrackRequest
from monohazard.cues.tracking import TrackerConfig, TrackSet
from monohazard.geometry.camera import ground_points
from monohazard.geometry.transforms import invert

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]
LOG_TINY = -700.0


class RoomPrior(BaseModel):
    """Corridor/room prior for the room-surface hypothesis (base frame, metres).

    The box model's room layout is not used: docs/CUES.md, "expected_flow and the room layout"."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    half_width: float = Field(default=1.5, gt=0.2, description="walls at y = +-half_width (m)")
    ceiling_height: float = Field(default=2.6, gt=1.0, description="ceiling at z = ceiling_height (m)")
    length: float = Field(default=8.0, gt=0.5, description="end wall at x = length (m)")


class ExpectedFlowConfig(CueConfig):
    """Parameters of the expected-flow cue."""

    tracker: TrackerConfig = Field(default_factory=TrackerConfig, description="shared KLT tracker")
    baseline_frames: int = Field(default=8, ge=1, le=63, description="longest baseline (frames back)")
    min_baseline_frames: int = Field(default=1, ge=1, le=63, description="shortest baseline (frames back)")
    min_translation: float = Field(default=0.02, ge=0, description="camera translation needed over the baseline (m)")
    sigma_px: float = Field(default=0.5, gt=0, description="tracking noise per position (full-res px)")
    motion_cov_scale: float = Field(default=1.0, ge=0, description="multiplies the motion covariance")
    floor_tolerance: float = Field(default=0.03, gt=0, description="floor-height std of the floor hypothesis (m)")
    drop_min: float = Field(default=0.05, gt=0, description="shallowest drop of the below-floor hypothesis (m)")
    drop_max: float = Field(default=2.0, gt=0, description="deepest drop of the below-floor hypothesis (m)")
    min_depth: float = Field(default=0.3, gt=0.01, description="nearest structure considered (m)")
    room: RoomPrior = Field(default_factory=RoomPrior, description="corridor prior for rays above the horizon")
    epipolar_gate: float = Field(default=9.0, gt=0, description="chi2 gate on the flow residual (px, Mahalanobis^2)")
    max_rel_sigma: float = Field(default=0.5, gt=0, description="skip features with sigma_rho above this share of rho")
    dominance: float = Field(default=1.0, ge=0, description="log-likelihood margin for 'clearly on an object'")
    llr_clip: float = Field(default=3.0, gt=0, description="per-feature LLR limit")
    evidence_scale: float = Field(default=0.4, gt=0, le=1, description="LLR multiplier (frames share baselines)")
    free_llr: float = Field(default=-0.3, le=0, description="overhang LLR along a floor feature's free ray")
    free_min_height: float = Field(default=0.3, ge=0, description="lowest ray height certified free (m)")
    free_max_height: float = Field(default=0.9, gt=0, description="highest ray height certified free (m)")
    free_below_du: float = Field(default=12.0, gt=0, description="column window of the free-below test (px)")
    free_below_count: int = Field(default=2, ge=1, description="floor features needed under a structure")
    free_below_margin: float = Field(default=0.15, ge=0, description="floor must reach this far past the footprint (m)")
    unsupported_factor: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="overhang LLR factor, no floor below",
    )
    hazard_fraction: float = Field(default=0.2, gt=0, le=1, description="hazard share keeping a cell's hazard")
    min_features: int = Field(default=15, ge=1, description="fewer usable tracks -> no evidence")
    max_range: float = Field(default=4.0, gt=0, description="horizontal range limit (m)")

    @model_validator(mode="after")
    def _check(self) -> ExpectedFlowConfig:
        if self.baseline_frames >= self.tracker.history:
            raise ValueError(f"baseline_frames ({self.baseline_frames}) must be < tracker.history")
        if self.min_baseline_frames > self.baseline_frames:
            raise ValueError("min_baseline_frames must be <= baseline_frames")
        if self.drop_min >= self.drop_max:
            raise ValueError("drop_min must be < drop_max")
        return self


def _log_uniform(rho_hat: FloatArray, sigma: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """log of the density of rho_hat ~ N(rho, sigma^2) with rho ~ U[lo, hi] (empty interval -> LOG_TINY)."""
    width = hi - lo
    ok = width > 1e-12
    mass = ndtr((hi - rho_hat) / sigma) - ndtr((lo - rho_hat) / sigma)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.log(np.maximum(mass, 1e-300)) - np.log(np.where(ok, width, 1.0))
    return np.where(ok, np.maximum(out, LOG_TINY), LOG_TINY)


def _log_gauss(x: FloatArray, mu: FloatArray, var: FloatArray) -> FloatArray:
    return np.asarray(-0.5 * (x - mu) ** 2 / var - 0.5 * np.log(2 * np.pi * var), np.float64)


def _logmeanexp(*terms: FloatArray) -> FloatArray:
    A = np.stack(terms)
    m = A.max(axis=0)
    return np.asarray(m + np.log(np.mean(np.exp(A - m), axis=0)), np.float64)


def room_planes(prior: RoomPrior) -> FloatArray:
    """Room surfaces of the corridor prior as planes ``n . p + d = 0`` in the current base frame, shape (4, 4):
    side walls, ceiling, end wall."""
    return np.array(
        [
            [0.0, -1.0, 0.0, prior.half_width],
            [0.0, 1.0, 0.0, prior.half_width],
            [0.0, 0.0, -1.0, prior.ceiling_height],
            [-1.0, 0.0, 0.0, prior.length],
        ]
    )


def ray_plane_inverse_depth(o: FloatArray, d: FloatArray, planes: FloatArray) -> FloatArray:
    """Inverse of the smallest positive ray parameter s (``p = o + s d``) over the planes, shape (N,).

    0 when no plane is hit in front.
    """
    n = planes[:, :3]
    num = -(o @ n.T + planes[:, 3])  # (M,)
    den = d @ n.T  # (N, M)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = num[None, :] / den
    s = np.where((den != 0) & (s > 1e-6), s, np.inf)
    smin = s.min(axis=1)
    return np.where(np.isfinite(smin), 1.0 / smin, 0.0)


def _planes_in_a(planes_b: FloatArray, odom_T_base_a: FloatArray, odom_T_base_b: FloatArray) -> FloatArray:
    """Planes (M, 4) given in base b expressed in base a: ``n_a = R n_b``, ``d_a = d_b - n_a . t`` (a_T_b = (R, t))."""
    a_T_b = invert(odom_T_base_a) @ odom_T_base_b
    n_a = planes_b[:, :3] @ a_T_b[:3, :3].T
    d_a = planes_b[:, 3] - n_a @ a_T_b[:3, 3]
    return np.column_stack([n_a, d_a])


class ExpectedFlowCue(Cue[ExpectedFlowConfig]):
    """Floor / wall / below / above hypotheses per tracked feature from its flow under known motion."""

    name = "expected_flow"
    needs_motion = True

    def __init__(self, config: ExpectedFlowConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.poses = PoseHistory(config.tracker.history + 1)
        self.max_range = min(config.max_range, setup.max_range)
        self._base_T_cam = setup.base_T_cam  # the mounting is fixed: computed once
        self._base_T_cam.setflags(write=False)
        self.last_stats: dict[str, float] = {}

    def requests(self) -> tuple[ProductRequest, ...]:
        return (TrackRequest(self.config.tracker),)

    def reset(self) -> None:
        self.poses.clear()

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        tracks = ctx.products.tracks(self.config.tracker)
        motion = ctx.motion
        cov = np.zeros((6, 6)) if motion is None else np.asarray(motion.covariance, np.float64)
        self.poses.add(ctx.frame.index, ctx.odom_T_base, cov * self.config.motion_cov_scale)
        if ctx.gated is not None or motion is None or not motion.metric or not motion.valid:
            return None
        return self.evidence(tracks, ctx)

    # ------------------------------------------------------------------ evidence
    def evidence(self, tracks: TrackSet, ctx: FrameContext) -> CueObservation:
        """Evidence from ``tracks`` given the pose history (public for tests with synthetic tracks)."""
        c = self.config
        base_T_cam = self._base_T_cam
        idx_b = ctx.frame.index
        odom_T_base_b = ctx.odom_T_base
        N = len(tracks)
        valid_hist = np.isfinite(tracks.history[:, :, 0]) if N else np.zeros((0, 1), bool)
        # longest baseline j per track with a known pose and enough camera translation
        jsel = np.zeros(N, np.intp)
        origin_b = base_T_cam[:3, 3]
        T_of: dict[int, FloatArray] = {}  # camb_T_cama per baseline j
        for j in range(c.min_baseline_frames, min(c.baseline_frames, tracks.history.shape[1] - 1) + 1):
            pose_a = self.poses.pose(idx_b - j)
            if pose_a is None:
                continue
            T = camb_T_cama(pose_a, odom_T_base_b, base_T_cam)
            if np.linalg.norm(T[:3, 3]) < c.min_translation:
                continue
            T_of[j] = T
            jsel = np.where(valid_hist[:, j], j, jsel)
        planes_b = room_planes(c.room)
        parts: list[dict[str, FloatArray]] = []
        for j in np.unique(jsel[jsel > 0]):
            sel = np.flatnonzero(jsel == j)
            part = self._hypotheses(tracks, sel, int(j), idx_b, odom_T_base_b, planes_b, T_of[int(j)])
            if part is not None:
                parts.append(part)
        self.last_stats = {"tracks": float(N), "usable": 0.0}
        if not parts:
            return CueObservation.empty(ctx.window)
        P = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        usable = int(P["usable"].sum())
        self.last_stats["usable"] = float(usable)
        if usable < c.min_features:
            return CueObservation.empty(ctx.window)
        keep = P["usable"] > 0
        P = {k: v[keep] for k, v in P.items()}
        return self._to_grid(P, ctx, origin_b)

    def _hypotheses(
        self,
        tracks: TrackSet,
        sel: NDArray[np.intp],
        j: int,
        idx_b: int,
        odom_T_base_b: FloatArray,
        planes_b: FloatArray,
        T_ba: FloatArray | None = None,
    ) -> dict[str, FloatArray] | None:
        """Hypothesis log-likelihoods of the tracks ``sel`` over baseline ``j`` (``T_ba``: camb_T_cama, if known)."""
        c = self.config
        cam = self.setup.camera
        base_T_cam = self._base_T_cam
        odom_T_base_a = self.poses.pose(idx_b - j)
        cov = self.poses.covariance_between(idx_b - j, idx_b)
        if odom_T_base_a is None or cov is None:
            return None
        if T_ba is None:
            T_ba = camb_T_cama(odom_T_base_a, odom_T_base_b, base_T_cam)
        uv_a = tracks.history[sel, j]
        uv_b = tracks.history[sel, 0]
        r_a = cam.rays(uv_a)
        # linear triangulation of inverse depth: xb x (R r_a + rho t) = 0
        xb = cam.rays(uv_b)
        A = np.cross(xb, r_a @ T_ba[:3, :3].T)
        B = np.cross(xb, np.broadcast_to(T_ba[:3, 3], xb.shape))
        rho = -np.sum(A * B, axis=1) / np.maximum(np.sum(B * B, axis=1), 1e-18)
        # one Gauss-Newton step in the metric of S = J_m Sigma J_m^T + 2 sigma_px^2 I
        proj = project_inverse_depth(cam, T_ba, base_T_cam, r_a, rho)
        S = pixel_covariance(proj.J_motion, cov, np.sqrt(2.0) * c.sigma_px)
        Si = inv2(S)
        e = uv_b - proj.uv
        SiJ = np.einsum("nij,nj->ni", Si, proj.J_rho)
        info = np.sum(proj.J_rho * SiJ, axis=1)  # J^T S^-1 J, (1/m)^-2 ... px-normalised information on rho
        rho = rho + np.sum(SiJ * e, axis=1) / np.maximum(info, 1e-18)
        proj = project_inverse_depth(cam, T_ba, base_T_cam, r_a, rho)
        e = uv_b - proj.uv
        chi2 = np.einsum("ni,nij,nj->n", e, Si, e)
        sigma = 1.0 / np.sqrt(np.maximum(info, 1e-18))
        # geometry of the ray at frame a, in base_a: p = o + s d, s = 1 / rho
        d = r_a @ base_T_cam[:3, :3].T
        o = base_T_cam[:3, 3]
        oz = o[2]
        dz = d[:, 2]
        below_h = dz < -1e-9
        rho_max = 1.0 / c.min_depth

        def rho_at(z: float) -> FloatArray:
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.asarray(dz / (z - oz), np.float64)

        rho_floor = np.where(below_h, rho_at(0.0), np.nan)
        # floor: Gaussian with the floor-height tolerance mapped through d rho / dz = -d_z / (z - o_z)^2
        var_f = sigma**2 + (dz / oz**2 * c.floor_tolerance) ** 2
        l_floor = np.where(below_h, _log_gauss(rho, rho_floor, var_f), LOG_TINY)
        l_below = np.where(below_h, _log_uniform(rho, sigma, rho_at(-c.drop_max), rho_at(-c.drop_min)), LOG_TINY)
        rho_obj = rho_at(3 * c.floor_tolerance)
        l_above = np.where(below_h, _log_uniform(rho, sigma, rho_obj, np.full_like(rho, rho_max)), LOG_TINY)
        # height band, limited by range: horizontal distance |d_xy| / rho <= max_range
        bmin, bmax = self.setup.band_min, self.setup.band_max
        rho_range = np.hypot(d[:, 0], d[:, 1]) / self.max_range
        above_h = dz > 1e-9
        band_lo = np.where(below_h, rho_at(bmin), np.where(above_h & (bmax > oz), rho_at(bmax), np.inf))
        level = ~below_h & ~above_h
        band_lo = np.where(level & (bmin < oz) & (oz < bmax), 0.0, band_lo)
        band_lo = np.maximum(band_lo, rho_range)
        l_band = _log_uniform(rho, sigma, band_lo, np.full_like(rho, rho_max))
        # low obstacles below the band (ray below horizon) and room surfaces (rays at/above it)
        l_low = np.where(below_h, _log_uniform(rho, sigma, rho_obj, np.maximum(rho_at(bmin), rho_obj)), LOG_TINY)
        planes_a = _planes_in_a(planes_b, odom_T_base_a, odom_T_base_b)
        rho_wall = ray_plane_inverse_depth(o, d, planes_a)
        l_room = np.where(~below_h, _log_uniform(rho, sigma, np.zeros_like(rho), rho_wall), LOG_TINY)
        ref = np.where(below_h, rho_floor, np.maximum(band_lo, 1e-3))
        usable = proj.front & (chi2 <= c.epipolar_gate) & np.isfinite(rho) & (sigma <= c.max_rel_sigma * np.abs(ref))
        # current-frame quantities for placement
        odom_T_cam_a = odom_T_base_a @ base_T_cam
        rho_band = np.clip(rho, np.minimum(band_lo, rho_max), rho_max)
        with np.errstate(divide="ignore", invalid="ignore"):
            X_odom = (r_a / rho_band[:, None]) @ odom_T_cam_a[:3, :3].T + odom_T_cam_a[:3, 3]
        return {
            "usable": usable.astype(np.float64),
            "below_h": below_h.astype(np.float64),
            "l_floor": l_floor,
            "l_below": l_below,
            "l_above": l_above,
            "l_band": l_band,
            "l_low": l_low,
            "l_room": l_room,
            "u": uv_b[:, 0],
            "v": uv_b[:, 1],
            "fx": X_odom[:, 0],
            "fy": X_odom[:, 1],
        }

    def _to_grid(self, P: dict[str, FloatArray], ctx: FrameContext, origin_b: FloatArray) -> CueObservation:
        c = self.config
        cam = self.setup.camera
        base_T_cam = self._base_T_cam
        clip = c.llr_clip
        below_h = P["below_h"] > 0
        uv = np.column_stack([P["u"], P["v"]])
        # --- drop-off at the current ray's floor crossing
        g_base, g_ok = ground_points(cam, base_T_cam, uv)
        horiz = np.hypot(g_base[:, 0] - origin_b[0], g_base[:, 1] - origin_b[1])
        on_object = P["l_above"] > np.maximum(P["l_below"], P["l_floor"]) + c.dominance
        dsel = below_h & g_ok & ~on_object & (horiz <= self.max_range)
        drop = np.clip(P["l_below"] - P["l_floor"], -clip, clip) * c.evidence_scale
        drop_xy = to_odom_xy(ctx.odom_T_base, g_base[dsel, :2])
        drop_llr, drop_obs = aggregate_cells(ctx.window, drop_xy, drop[dsel], drop[dsel] > 0, c.hazard_fraction)
        # --- overhang candidates and the free-below test
        alt = _logmeanexp(P["l_floor"], P["l_below"], P["l_low"], P["l_room"])
        over = np.clip(P["l_band"] - alt, -clip, clip)
        is_floor = below_h & (P["l_floor"] > np.maximum.reduce([P["l_below"], P["l_above"], P["l_band"]]) + c.dominance)
        fp_xy = np.column_stack([P["fx"], P["fy"]])
        cam_odom = ctx.odom_T_base @ base_T_cam
        cam_xy = cam_odom[:2, 3]
        r_fp = np.hypot(fp_xy[:, 0] - cam_xy[0], fp_xy[:, 1] - cam_xy[1])
        g_odom = to_odom_xy(ctx.odom_T_base, np.nan_to_num(g_base[:, :2]))
        r_g = np.hypot(g_odom[:, 0] - cam_xy[0], g_odom[:, 1] - cam_xy[1])
        cand = np.flatnonzero(over > 0)
        fl = np.flatnonzero(is_floor)
        factor = np.ones(len(cand))
        if len(cand):
            if len(fl):
                close_col = np.abs(P["u"][cand, None] - P["u"][None, fl]) <= c.free_below_du
                lower = P["v"][None, fl] > P["v"][cand, None]
                beyond = r_g[None, fl] > r_fp[cand, None] + c.free_below_margin
                supported = np.sum(close_col & lower & beyond, axis=1) >= c.free_below_count
            else:
                supported = np.zeros(len(cand), bool)
            factor = np.where(supported, 1.0, c.unsupported_factor)
        over_v = over.copy()
        over_v[cand] *= factor
        # only positive (hazard) readings at footprints; negative evidence comes from free rays
        osel = np.zeros(len(over_v), bool)
        osel[cand] = factor > 0
        osel &= np.isfinite(fp_xy).all(axis=1) & (r_fp <= self.max_range)
        xy_list = [fp_xy[osel]]
        v_list = [over_v[osel] * c.evidence_scale]
        hz_list = [np.ones(int(osel.sum()), bool)]
        # free stretch of floor features' rays: where the ray passes at heights in
        # [free_min_height, free_max_height] (the heights it certifies free), s in [f0, f1]
        step = 0.5 * self.setup.resolution
        fsel = fl[(r_g[fl] <= self.max_range)]
        oz = float(cam_odom[2, 3] - ctx.odom_T_base[2, 3])
        f0 = max(0.0, 1.0 - min(c.free_max_height, oz) / oz)
        f1 = max(0.0, 1.0 - c.free_min_height / oz)
        if len(fsel) and c.free_llr < 0 and f1 > f0:
            L = (f1 - f0) * r_g[fsel]
            # stop two cells short of the floor point
            L = np.minimum(L, np.maximum(f1 * r_g[fsel] - 4 * step, 0.0) - f0 * r_g[fsel])
            n = np.maximum(np.ceil(L / step).astype(int), 0)
            if n.sum() > 0:
                idx = np.repeat(np.arange(len(fsel)), n)
                k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
                frac = f0 + (k + 0.5) * step / np.maximum(r_g[fsel][idx], 1e-9)
                pts = cam_xy + frac[:, None] * (g_odom[fsel][idx] - cam_xy)
                xy_list.append(pts)
                v_list.append(np.full(idx.size, c.free_llr * c.evidence_scale))
                hz_list.append(np.zeros(idx.size, bool))
        over_llr, over_obs = aggregate_cells(
            ctx.window, np.concatenate(xy_list), np.concatenate(v_list), np.concatenate(hz_list), c.hazard_fraction
        )
        return CueObservation(
            llr={HazardClass.DROPOFF: drop_llr, HazardClass.OVERHANG: over_llr},
            observed={HazardClass.DROPOFF: drop_obs, HazardClass.OVERHANG: over_obs},
        )
