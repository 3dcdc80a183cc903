"""Epipolar depth cue: inverse-depth filters on known points, filterpy reference, outliers."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter

from monohazard.cues.base import HazardClass
from monohazard.cues.epipolar_depth import EpipolarDepthConfig, EpipolarDepthCue, ekf_update
from monohazard.geometry.transforms import invert
from tests.cues.motion_synth import MOUNTING, SETUP, WINDOW, cells_mask, context, straight_poses, track_history


def known_points(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    x = rng.uniform(1.0, 4.0, n)
    y = rng.uniform(-1.5, 1.5, n)
    z = rng.choice([0.0, -0.3, 0.75, 1.3], n)
    return np.column_stack([x, y, z])


def true_depth(cue: EpipolarDepthCue, P: np.ndarray) -> np.ndarray:
    """Depth along the anchor camera's optical axis of each filter's point."""
    F = cue.filters
    out = np.empty(len(F))
    for i in range(len(F)):
        cam_T_odom = invert(F.odom_T_cama[i])
        out[i] = (cam_T_odom[:3, :3] @ P[F.ids[i]] + cam_T_odom[:3, 3])[2]
    return out


def run(
    cue: EpipolarDepthCue, P: np.ndarray, poses: list[np.ndarray], noise: float, rng: np.random.Generator, corrupt=None
):  # type: ignore[no-untyped-def]
    obs = None
    for k in range(len(poses)):
        ts = track_history(P, poses, k, 2, noise, rng)
        if corrupt is not None:
            ts = corrupt(k, ts)
        obs = cue.observe(context(k, poses, sigma_t=1e-4, sigma_r=1e-5, tracks=ts))
    return obs


def test_converges_within_two_percent() -> None:
    rng = np.random.default_rng(10)
    P = known_points(rng)
    # the filter's pixel noise matches the synthetic tracks' 0.5 px
    cue = EpipolarDepthCue(EpipolarDepthConfig(converge_rel_sigma=0.01, sigma_px=0.5), SETUP)
    run(cue, P, straight_poses(40, 0.02, lateral=0.005), 0.5, rng)
    conv = cue.converged()
    assert conv.sum() >= 0.6 * len(cue.filters)
    rel = np.abs(1.0 / cue.filters.rho[conv] - true_depth(cue, P)[conv]) / true_depth(cue, P)[conv]
    assert np.median(rel) < 0.01
    assert np.quantile(rel, 0.95) < 0.02


def test_vectorised_filter_matches_filterpy() -> None:
    rng = np.random.default_rng(11)
    n = 6
    rho = rng.uniform(0.2, 1.0, n)
    P = rng.uniform(0.01, 0.1, n)
    kfs = []
    for i in range(n):
        kf = KalmanFilter(dim_x=1, dim_z=2)
        kf.x = np.array([[rho[i]]])
        kf.P = np.array([[P[i]]])
        kf.F = np.eye(1)
        kfs.append(kf)
    for _ in range(10):
        H = rng.normal(0, 30, (n, 2))
        A = rng.normal(0, 0.5, (n, 2, 2))
        R = A @ np.swapaxes(A, 1, 2) + 0.25 * np.eye(2)
        y = rng.normal(0, 1, (n, 2))
        Q = (0.002 * rho) ** 2
        rho_v, P_v, _, _ = ekf_update(rho, P, Q, y, H, R)
        for i, kf in enumerate(kfs):
            kf.predict(Q=np.array([[Q[i]]]))
            # linearised measurement: z_lin = y + H rho-
            z_lin = (y[i] + H[i] * kf.x[0, 0]).reshape(2, 1)
            kf.update(z_lin, R=R[i], H=H[i].reshape(2, 1))
        np.testing.assert_allclose(rho_v, [kf.x[0, 0] for kf in kfs], rtol=1e-10)
        np.testing.assert_allclose(P_v, [kf.P[0, 0] for kf in kfs], rtol=1e-10)
        rho, P = rho_v, P_v


def test_outliers_are_rejected() -> None:
    rng = np.random.default_rng(12)
    P = known_points(rng)
    bad_ids = np.arange(0, 200, 10)

    def corrupt(k: int, ts):  # type: ignore[no-untyped-def]
        # the "bad" tracks jump by 12 px in random directions from frame 8 on (a wrong match / moving object)
        if k < 8:
            return ts
        m = np.isin(ts.ids, bad_ids)
        uv = ts.uv.copy()
        uv[m] += rng.normal(0, 12.0, (int(m.sum()), 2))
        hist = ts.history.copy()
        hist[:, 0] = uv
        return type(ts)(ts.frame_index, ts.source, ts.ids, uv, ts.ages, hist)

    cue = EpipolarDepthCue(EpipolarDepthConfig(converge_rel_sigma=0.01), SETUP)
    run(cue, P, straight_poses(40, 0.02, lateral=0.005), 0.5, rng, corrupt)
    # the bad tracks have been dropped for good, the good ones are still accurate
    assert not np.isin(bad_ids, cue.filters.ids).any()
    assert len(cue._dead) >= 5
    conv = cue.converged()
    rel = np.abs(1.0 / cue.filters.rho[conv] - true_depth(cue, P)[conv]) / true_depth(cue, P)[conv]
    assert conv.sum() > 50 and np.quantile(rel, 0.95) < 0.02


def test_not_metric_gives_nothing_and_state_is_bounded() -> None:
    rng = np.random.default_rng(13)
    P = known_points(rng)
    cue = EpipolarDepthCue(EpipolarDepthConfig(), SETUP)
    poses = straight_poses(10, 0.02)
    for k in range(10):
        ts = track_history(P[: 100 - 5 * k], poses, k, 2, 0.5, rng)  # tracks die over time
        ctx = context(k, poses, tracks=ts)
        ctx.motion = type(ctx.motion)(**{**ctx.motion.__dict__, "metric": False})  # type: ignore[arg-type, misc]
        assert cue.observe(ctx) is None
        assert len(cue.filters) <= len(ts)


def test_points_make_evidence() -> None:
    rng = np.random.default_rng(14)
    # floor x in [1, 2.5]; lower floor (0.4 m down) visible past the edge
    fl = np.column_stack([rng.uniform(1.0, 2.4, 150), rng.uniform(-1, 1, 150), np.zeros(150)])
    lo = np.column_stack([rng.uniform(3.7, 5.0, 80), rng.uniform(-1, 0.5, 80), np.full(80, -0.4)])
    P = np.concatenate([fl, lo])
    cue = EpipolarDepthCue(EpipolarDepthConfig(), SETUP)
    obs = run(cue, P, straight_poses(30, 0.02), 0.5, rng)
    assert obs is not None
    D = obs.llr[HazardClass.DROPOFF]
    assert D[cells_mask(2.7, 3.5, -0.8, 0.3) & obs.observed[HazardClass.DROPOFF]].mean() > 0
    assert D[cells_mask(1.2, 2.3, -1, 1) & obs.observed[HazardClass.DROPOFF]].mean() < 0
    assert MOUNTING.height == 1.0 and WINDOW.resolution == 0.05
