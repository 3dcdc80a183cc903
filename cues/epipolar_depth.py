"""Epipolar depth cue: per-feature inverse-depth filters over KLT tracks, with known motion.

Depth from motion as in "Inspecting Monocular Depth Perception" (sections V-C, VII-B): one scalar
EKF per track (vectorised, equal to filterpy update by update); converged features go through
the point sensor model.

The method, its equations and its measured behaviour: docs/CUES.md (``epipolar_depth``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import Field, model_validator

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.cues.motion_geometry import inv2, pixel_covariance, project_inverse_depth
from monohazard.cues.point_evidence import PointEvidenceConfig, PointEvidenceModel
from monohazard.cues.products import ProductRequest, TrackRequest
from monohazard.cues.tracking import TrackerConfig, TrackSet
from monohazard.geometry.transforms import invert

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


#: Point sensor model of the epipolar cue (tuned on the rendered benchmark scenes): KLT depths have
#: heavier tails than a depth camera (floor points near the image bottom sit up to ~0.1 m low), so
#: a wider floor band; sparse points need the back-fill to reach the cells just past a drop edge;
#: weaker, less dominant band evidence because one feature repeats its footprint error every frame.
def _epipolar_evidence() -> PointEvidenceConfig:
    return PointEvidenceConfig(
        floor_tolerance=0.1,
        height_noise=0.02,
        edge_fill=0.5,
        max_drop_segment=1.5,
        band_llr=0.7,
        hazard_fraction=0.4,
    )


class EpipolarDepthConfig(CueConfig):
    """Parameters of the epipolar depth cue."""

    tracker: TrackerConfig = Field(default_factory=TrackerConfig, description="shared KLT tracker")
    sigma_px: float = Field(default=0.7, gt=0, description="tracking noise per position (full-res px)")
    motion_cov_scale: float = Field(default=1.0, ge=0, description="multiplies the motion covariance")
    min_translation: float = Field(default=0.02, ge=0, description="anchor->current translation to start (m)")
    init_rel_sigma: float = Field(default=0.5, gt=0, description="initialise when std(rho)/rho is below this")
    process_noise: float = Field(default=0.002, ge=0, description="relative inverse-depth random walk per frame")
    innovation_gate: float = Field(default=13.8, gt=0, description="chi2 (2 dof) gate on the innovation")
    epipolar_gate: float = Field(default=10.8, gt=0, description="chi2 (1 dof) gate on the off-epipolar residual")
    max_outliers: int = Field(default=3, ge=0, description="rejections tolerated before a feature is dropped")
    min_updates: int = Field(default=3, ge=1, description="updates needed before a feature counts")
    converge_rel_sigma: float = Field(default=0.05, gt=0, description="converged when std(rho)/rho is below this")
    min_depth: float = Field(default=0.3, gt=0, description="nearer points are discarded (m)")
    max_depth: float = Field(default=12.0, gt=0, description="farther points are discarded (m)")
    min_points: int = Field(default=5, ge=1, description="fewer converged points -> no evidence")
    evidence: PointEvidenceConfig = Field(default_factory=_epipolar_evidence, description="point sensor model")

    @model_validator(mode="after")
    def _check(self) -> EpipolarDepthConfig:
        if self.min_depth >= self.max_depth:
            raise ValueError("min_depth must be < max_depth")
        return self


class DepthFilters:
    """Vectorised bank of scalar inverse-depth Kalman filters, one per track id.

    Attributes (all aligned, length N = live features)
    ----------
    ids : int64 (N,)
    anchor : int64 (N,)
        Frame index of the anchor frame.
    ray_a : (N, 3)
        Anchor ray in the anchor camera (z = 1).
    odom_T_cama : (N, 4, 4)
        Anchor camera pose in odom.
    cum_cov_a : (N, 6, 6)
        Cumulative motion covariance at the anchor frame (covariance anchor->b = C_b - C_a).
    rho, P : (N,)
        Inverse depth (1/m; NaN = not initialised) and its variance.
    n_upd, n_out : int64 (N,)
        Accepted updates and rejected measurements.
    """

    def __init__(self) -> None:
        self.clear()

    def clear(self) -> None:
        self.ids = np.zeros(0, np.int64)
        self.anchor = np.zeros(0, np.int64)
        self.ray_a = np.zeros((0, 3))
        self.odom_T_cama = np.zeros((0, 4, 4))
        self.cum_cov_a = np.zeros((0, 6, 6))
        self.rho = np.zeros(0)
        self.P = np.zeros(0)
        self.n_upd = np.zeros(0, np.int64)
        self.n_out = np.zeros(0, np.int64)

    def __len__(self) -> int:
        return int(self.ids.shape[0])

    def keep(self, mask: BoolArray | NDArray[np.intp]) -> None:
        """Keep only the features selected by ``mask`` (boolean mask or index array)."""
        for k in ("ids", "anchor", "ray_a", "odom_T_cama", "cum_cov_a", "rho", "P", "n_upd", "n_out"):
            setattr(self, k, getattr(self, k)[mask])

    def add(
        self, ids: NDArray[np.int64], anchor: int, rays: FloatArray, odom_T_cam: FloatArray, cum_cov: FloatArray
    ) -> None:
        """Start uninitialised filters for new tracks anchored at frame ``anchor``."""
        n = len(ids)
        self.ids = np.concatenate([self.ids, ids])
        self.anchor = np.concatenate([self.anchor, np.full(n, anchor, np.int64)])
        self.ray_a = np.concatenate([self.ray_a, rays])
        self.odom_T_cama = np.concatenate([self.odom_T_cama, np.broadcast_to(odom_T_cam, (n, 4, 4))])
        self.cum_cov_a = np.concatenate([self.cum_cov_a, np.broadcast_to(cum_cov, (n, 6, 6))])
        self.rho = np.concatenate([self.rho, np.full(n, np.nan)])
        self.P = np.concatenate([self.P, np.full(n, np.inf)])
        self.n_upd = np.concatenate([self.n_upd, np.zeros(n, np.int64)])
        self.n_out = np.concatenate([self.n_out, np.zeros(n, np.int64)])


def ekf_update(
    rho: FloatArray, P: FloatArray, Q: FloatArray, y: FloatArray, H: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """One predict + linearised update of N scalar filters with 2-D measurements.

    Parameters
    ----------
    rho, P, Q : ndarray, shape (N,)
        Prior state (1/m), variance and process noise ((1/m)^2).
    y : ndarray, shape (N, 2)
        Innovation ``z - h(rho)`` (px).
    H : ndarray, shape (N, 2)
        ``d h / d rho`` (px m).
    R : ndarray, shape (N, 2, 2)
        Measurement covariance (px^2).

    Returns
    -------
    rho_post, P_post : ndarray, shape (N,)
    d2 : ndarray, shape (N,)
        Innovation Mahalanobis distance ``y^T S^-1 y``.
    d2_perp : ndarray, shape (N,)
        Its part that no change of rho can explain (off the epipolar line).
    """
    # predict: x- = F x (F = 1), P- = F P F^T + Q
    Pm = P + Q
    # S = H P- H^T + R
    S = Pm[:, None, None] * H[:, :, None] * H[:, None, :] + R
    SI = inv2(S)
    SIy = np.einsum("nij,nj->ni", SI, y)
    d2 = np.sum(y * SIy, axis=1)
    # K = P- H^T S^-1   (1 x 2)
    K = Pm[:, None] * np.einsum("ni,nij->nj", H, SI)
    # x = x- + K y
    rho_post = rho + np.sum(K * y, axis=1)
    # P = (1 - K H) P- (1 - K H)^T + K R K^T   (Joseph form, as filterpy)
    I_KH = 1.0 - np.sum(K * H, axis=1)
    P_post = I_KH**2 * Pm + np.einsum("ni,nij,nj->n", K, R, K)
    # off-epipolar part: the innovation minus its best explanation by rho, in the R^-1 metric
    RI = inv2(R)
    RIH = np.einsum("nij,nj->ni", RI, H)
    RIy = np.einsum("nij,nj->ni", RI, y)
    d2_perp = np.sum(y * RIy, axis=1) - np.sum(H * RIy, axis=1) ** 2 / np.maximum(np.sum(H * RIH, axis=1), 1e-18)
    return rho_post, P_post, d2, d2_perp


class EpipolarDepthCue(Cue[EpipolarDepthConfig]):
    """KLT tracks + known motion -> per-feature inverse-depth filters -> 3D points -> evidence."""

    name = "epipolar_depth"
    needs_motion = True

    def __init__(self, config: EpipolarDepthConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.cfg = config
        self.model = PointEvidenceModel(
            config.evidence, setup.band_min, setup.band_max, setup.resolution, setup.max_range
        )
        self.filters = DepthFilters()
        self._base_T_cam = setup.base_T_cam  # the mounting is fixed: computed once
        self._base_T_cam.setflags(write=False)
        self.reset()

    def requests(self) -> tuple[ProductRequest, ...]:
        return (TrackRequest(self.config.tracker),)

    def reset(self) -> None:
        self.filters.clear()
        self._dead = np.zeros(0, np.int64)
        self._source: int | None = None
        self._cum_cov = np.zeros((6, 6))
        self._last_index: int | None = None
        self.last_stats: dict[str, float] = {}

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        tracks = ctx.products.tracks(self.config.tracker)
        motion = ctx.motion
        usable = motion is not None and motion.metric and motion.valid and ctx.gated is None
        gap = self._last_index is None or ctx.frame.index != self._last_index + 1
        if tracks.source != self._source or gap:
            self.filters.clear()
            self._dead = np.zeros(0, np.int64)
            self._source = tracks.source
        self._last_index = ctx.frame.index
        if not ctx.pose_vouched:
            return None  # keep the filters; anchor nothing at a pose the odometry did not vouch for
        if motion is not None:
            self._cum_cov = self._cum_cov + np.asarray(motion.covariance, np.float64) * self.cfg.motion_cov_scale
        self.step(tracks, ctx.frame.index, ctx.odom_T_base, update=usable)
        if not usable:
            return None
        return self.evidence(ctx)

    # ------------------------------------------------------------------ filtering
    def step(self, tracks: TrackSet, index: int, odom_T_base: FloatArray, update: bool = True) -> None:
        """Advance the filters to frame ``index`` with the tracks' current pixels.

        Parameters
        ----------
        tracks : TrackSet
        index : int
            Frame index.
        odom_T_base : ndarray, shape (4, 4)
            Current base pose in odom.
        update : bool
            False when the motion is not usable: only bookkeeping (new and dead tracks).
        """
        c = self.cfg
        F = self.filters
        cam = self.setup.camera
        base_T_cam = self._base_T_cam
        # drop dead tracks and forget dead ids that left the tracker
        alive = np.isin(F.ids, tracks.ids)
        F.keep(alive)
        self._dead = self._dead[np.isin(self._dead, tracks.ids)]
        sorter = np.argsort(tracks.ids, kind="stable")
        pos = sorter[np.searchsorted(tracks.ids, F.ids, sorter=sorter)] if len(F) else np.zeros(0, np.intp)
        odom_T_cam = odom_T_base @ base_T_cam
        if update and len(F):
            uv_b = tracks.uv[pos]
            cam_T_odom = invert(odom_T_cam)
            # one relative pose per feature: camb_T_cama = cam_T_odom @ odom_T_cama
            T_ba = np.matmul(cam_T_odom[None], F.odom_T_cama)
            cov = self._cum_cov[None] - F.cum_cov_a
            moving = np.linalg.norm(T_ba[:, :3, 3], axis=1) >= c.min_translation
            keep = np.ones(len(F), bool)
            g = np.flatnonzero(moving)
            if len(g):
                keep[g] = self._update_group(g, T_ba[g], cov[g], uv_b[g])
            F.keep(keep)
        # new tracks (not filtered yet, not blacklisted) start filters anchored here
        known = np.isin(tracks.ids, F.ids) | np.isin(tracks.ids, self._dead)
        new = ~known
        if np.any(new):
            F.add(tracks.ids[new], index, cam.rays(tracks.uv[new]), odom_T_cam, self._cum_cov)
        order = np.argsort(F.ids, kind="stable")
        F.keep(order)

    def _update_group(self, g: NDArray[np.intp], T_ba: FloatArray, cov: FloatArray, uv_b: FloatArray) -> BoolArray:
        """Initialise or update the filters ``g`` (relative poses ``T_ba`` (n, 4, 4), motion covariances
        ``cov`` (n, 6, 6)); returns the features to keep."""
        c = self.cfg
        F = self.filters
        cam = self.setup.camera
        base_T_cam = self._base_T_cam
        ray = F.ray_a[g]
        rho = F.rho[g].copy()
        P = F.P[g].copy()
        keep = np.ones(len(g), bool)
        # --- initialisation by linear triangulation
        init = ~np.isfinite(rho)
        if np.any(init):
            xb = cam.rays(uv_b[init])
            A = np.cross(xb, np.einsum("nij,nj->ni", T_ba[init, :3, :3], ray[init]))
            B = np.cross(xb, T_ba[init, :3, 3])
            # rho0 = -(x_b x R r_a) . (x_b x t) / |x_b x t|^2
            rho0 = -np.sum(A * B, axis=1) / np.maximum(np.sum(B * B, axis=1), 1e-18)
            pr = project_inverse_depth(cam, T_ba[init], base_T_cam, ray[init], rho0)
            Rm = pixel_covariance(pr.J_motion, cov[init], np.sqrt(2.0) * c.sigma_px)
            # P0 = (H^T R^-1 H)^-1
            info = np.einsum("ni,nij,nj->n", pr.J_rho, inv2(Rm), pr.J_rho)
            P0 = 1.0 / np.maximum(info, 1e-18)
            ok = (rho0 > 1.0 / c.max_depth) & (rho0 < 1.0 / c.min_depth) & (np.sqrt(P0) < c.init_rel_sigma * rho0)
            ii = np.flatnonzero(init)
            rho[ii[ok]] = rho0[ok]
            P[ii[ok]] = P0[ok]
            # they count as the first update
            F.n_upd[g[ii[ok]]] += 1
        # --- EKF update of the others
        upd = ~init & np.isfinite(rho)
        if np.any(upd):
            pr = project_inverse_depth(cam, T_ba[upd], base_T_cam, ray[upd], rho[upd])
            Rm = pixel_covariance(pr.J_motion, cov[upd], c.sigma_px)
            y = uv_b[upd] - pr.uv
            Q = (c.process_noise * rho[upd]) ** 2
            rho_post, P_post, d2, d2_perp = ekf_update(rho[upd], P[upd], Q, y, pr.J_rho, Rm)
            inlier = pr.front & (d2 <= c.innovation_gate) & (d2_perp <= c.epipolar_gate) & np.isfinite(rho_post)
            inlier &= rho_post > 0
            # the anchor pixel's error is one fixed bias, it does not average out over updates:
            # P >= sigma_px^2 / (H^T H)
            P_post = np.maximum(P_post, c.sigma_px**2 / np.maximum(np.sum(pr.J_rho**2, axis=1), 1e-18))
            ui = np.flatnonzero(upd)
            rho[ui[inlier]] = rho_post[inlier]
            P[ui[inlier]] = P_post[inlier]
            F.n_upd[g[ui[inlier]]] += 1
            F.n_out[g[ui[~inlier]]] += 1
        F.rho[g] = rho
        F.P[g] = P
        bad = (F.n_out[g] > c.max_outliers) & (F.n_out[g] > F.n_upd[g])
        if np.any(bad):
            self._dead = np.concatenate([self._dead, F.ids[g[bad]]])
            keep &= ~bad
        return keep

    # ------------------------------------------------------------------ evidence
    def converged(self) -> BoolArray:
        """Mask of converged filters."""
        c = self.cfg
        F = self.filters
        with np.errstate(invalid="ignore"):
            rel = np.sqrt(F.P) / F.rho
        return (
            np.isfinite(F.rho)
            & (F.n_upd >= c.min_updates)
            & (rel < c.converge_rel_sigma)
            & (F.rho > 1.0 / c.max_depth)
            & (F.rho < 1.0 / c.min_depth)
        )

    def points_odom(self, mask: BoolArray) -> tuple[FloatArray, FloatArray]:
        """3D points (M, 3) in odom of the masked filters and their relative depth std (M,)."""
        F = self.filters
        X_cama = F.ray_a[mask] / F.rho[mask, None]
        T = F.odom_T_cama[mask]
        X_odom = np.einsum("nij,nj->ni", T[:, :3, :3], X_cama) + T[:, :3, 3]
        return X_odom, np.sqrt(F.P[mask]) / F.rho[mask]

    def evidence(self, ctx: FrameContext) -> CueObservation:
        """Converged points through the shared point sensor model."""
        conv = self.converged()
        self.last_stats = {"filters": float(len(self.filters)), "converged": float(conv.sum())}
        if conv.sum() < self.cfg.min_points:
            return CueObservation.empty(ctx.window)
        X_odom, rel = self.points_odom(conv)
        base_T_odom = invert(ctx.odom_T_base)
        X_base = X_odom @ base_T_odom[:3, :3].T + base_T_odom[:3, 3]
        origin = self._base_T_cam[:3, 3]
        # sigma_range = range * std(rho) / rho
        sigma = np.linalg.norm(X_base - origin, axis=1) * rel
        return self.model.observe(X_base, sigma, origin, ctx.window, ctx.odom_T_base)
