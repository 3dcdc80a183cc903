"""The VO under a bobbing camera (session 6).

A wheelchair's seat bobs as well as nods: on the bench's randomized scenes the camera rises and falls by up to
15 mm at 1-2.5 Hz. A floor fit with the pitch but no height change absorbs the bob into the pitch (a height
change ``dz`` scales the floor's image about the horizon; a pitch shifts it), which then carries several mrad of
error over the sweep's baselines. ``FloorParams.estimate_lift`` adds the current camera's height change to the
Gauss-Newton refinement (x, y, yaw, pitch, lift), and ``VisualOdometryConfig.estimate_lift`` carries it into the
VO's pose (``odom_T_base``'s z) and the anchor fits.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.camera import ground_points
from monohazard.geometry.transforms import se2, se2_params
from monohazard.odometry.direct import DirectParams, align_floor, floor_warp, image_pyramid
from monohazard.odometry.floor_motion import fit_floor_motion, floor_band, pitched_base_T_cam, wheelchair_floor
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from monohazard.sim.floor_plane import unicycle_trajectory
from tests.odometry.floor_matches import floor_matches


def test_pitched_base_T_cam_lifts_the_camera(rig) -> None:
    _, mounting = rig
    T = pitched_base_T_cam(mounting.base_T_cam, 0.01, 0.012)
    # the camera centre: R_y(p) t0 + (0, 0, l)
    c, s = np.cos(0.01), np.sin(0.01)
    t0 = mounting.base_T_cam[:3, 3]
    expect = np.array([c * t0[0] + s * t0[2], t0[1], -s * t0[0] + c * t0[2] + 0.012])
    assert np.allclose(T[:3, 3], expect, atol=1e-12)
    assert np.array_equal(pitched_base_T_cam(mounting.base_T_cam, 0.0, 0.0), mounting.base_T_cam)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_floor_fit_recovers_a_lift_step(rig, seed: int) -> None:
    rng = np.random.default_rng(seed)
    camera, mounting = rig
    # an anchor-like baseline: 20-40 cm, a nod and a bob step of a whole swing
    D = se2(rng.uniform(0.2, 0.4), rng.uniform(-0.01, 0.01), np.radians(rng.uniform(-2.0, 2.0)))
    prev = (np.radians(rng.uniform(-0.5, 0.5)), rng.uniform(-0.01, 0.01))
    lift_step = rng.choice([-1, 1]) * rng.uniform(0.01, 0.02)
    curr = (prev[0] + np.radians(rng.uniform(-0.2, 0.2)), prev[1] + lift_step)
    prev_uv, curr_uv = floor_matches(rig, D, prev, curr, 150, rng)
    # the VO's prediction of the current lift (the chain's), 3 mm off; the lift-step prior is centred on it
    predicted_lift = curr[1] + rng.choice([-1, 1]) * 0.003
    base = wheelchair_floor().model_copy(update={"flow_relative_threshold": 0.0, "estimate_pitch": True})
    # (a wide prior on the lift itself: this tests the model, and the lift here reaches 3 cm)
    lifted = base.model_copy(update={"estimate_lift": True, "lift_sigma": 0.05})

    def fit(params):
        f = fit_floor_motion(
            camera,
            mounting.base_T_cam,
            prev_uv,
            curr_uv,
            params,
            np.random.default_rng(0),
            pitch_prev=prev[0],
            pitch_curr=curr[0],
            lift_prev=prev[1],
            lift_curr=predicted_lift,
        )
        assert f.motion is not None, f.reason
        return f.motion

    m = fit(lifted)
    assert abs(m.lift - curr[1]) < 1e-3
    assert abs(m.pitch - curr[0]) < 5e-4
    err = np.subtract(se2_params(m.prev_T_curr), se2_params(D))
    assert np.hypot(err[0], err[1]) < 2e-3
    assert m.inliers.mean() > 0.9
    # without the lift the same matches are explained worse: the pitch absorbs the bob, or fewer matches agree
    p = fit(base)
    assert p.lift == predicted_lift
    perr = np.subtract(se2_params(p.prev_T_curr), se2_params(D))
    assert (
        abs(p.pitch - curr[0]) > 3 * abs(m.pitch - curr[0])
        or np.hypot(perr[0], perr[1]) > 3 * np.hypot(err[0], err[1])
        or p.inliers.mean() < 0.8
    )


def _bobbing_sequence(rig, floor_scene, n: int = 60):
    """Frames at 30 Hz of the synthetic floor from a camera nodding 0.5 deg at 0.9 Hz and bobbing 12 mm at
    1.8 Hz (the randomized scenes' model, sim/path.py), the true planar poses (n, 3, 3), pitches and lifts (n,)."""
    camera, mounting = rig
    stamps, poses = unicycle_trajectory(n, 30.0, seed=5, speed=1.0, turn=0.6)
    phase = 2 * np.pi * 1.8 * stamps
    lift = 0.012 * np.sin(phase)
    nod = np.radians(0.5) * np.sin(0.5 * phase + 1.0)
    frames = []
    for k, (t, W, p, z) in enumerate(zip(stamps, poses, nod, lift, strict=True)):
        moved = SimpleNamespace(base_T_cam=pitched_base_T_cam(mounting.base_T_cam, float(p), float(z)))
        g = floor_scene.render(camera, moved, W)
        frames.append(Frame(index=k, stamp=float(t), image=np.dstack([g] * 3), gray=g))
    return frames, poses, nod, lift


def test_vo_follows_a_bobbing_camera(rig, floor_scene) -> None:
    camera, mounting = rig
    frames, _, nod, lift = _bobbing_sequence(rig, floor_scene)

    def run(config):
        vo = VisualOdometry(config, camera, mounting)
        ests = [vo.update(f) for f in frames]
        v = np.array([e.valid for e in ests])
        # the camera pose the sweep uses: odom_T_cam = odom_T_base base_T_cam (its height and pitch)
        z = np.array([(e.odom_T_base @ mounting.base_T_cam)[2, 3] for e in ests])
        p = np.array([np.arctan2(e.odom_T_base[0, 2], e.odom_T_base[0, 0]) for e in ests])
        return v, z, p

    true_z = np.array(
        [pitched_base_T_cam(mounting.base_T_cam, float(p), float(z))[2, 3] for p, z in zip(nod, lift, strict=True)]
    )
    v, z, p = run(VisualOdometryConfig(estimate_lift=True))
    v0, z0, p0 = run(VisualOdometryConfig())
    assert v.mean() > 0.85
    # relative height and pitch over a sweep baseline (10 frames, ~30 cm), between vouched frames
    k = 10
    both = v[k:] & v[:-k] & v0[k:] & v0[:-k]
    assert both.sum() > 20
    dz_true = (true_z[k:] - true_z[:-k])[both]
    dz_err = (z[k:] - z[:-k])[both] - dz_true
    dz_err0 = (z0[k:] - z0[:-k])[both] - dz_true
    dp_true = (nod[k:] - nod[:-k])[both]
    dp_err = (p[k:] - p[:-k])[both] - dp_true
    dp_err0 = (p0[k:] - p0[:-k])[both] - dp_true

    def rms(a):
        return float(np.sqrt(np.mean(a**2)))

    # the lift follows the bob (without it the camera's height changes only with the estimated pitch) ...
    assert rms(dz_err) < 0.4 * rms(dz_true)
    assert rms(dz_err) < 0.5 * rms(dz_err0)
    # ... and the pitch no longer absorbs it
    assert rms(dp_err) < 0.5 * rms(dp_err0)


@pytest.mark.parametrize("seed", range(3))
def test_floor_warp_maps_floor_points_between_lifted_cameras(rig, seed: int) -> None:
    rng = np.random.default_rng(seed)
    camera, mounting = rig
    T = se2(rng.uniform(-0.1, 0.2), rng.uniform(-0.05, 0.05), rng.uniform(-0.1, 0.1))  # ref_T_curr
    p_ref, p_cur = rng.uniform(-0.02, 0.02, 2)
    l_ref, l_cur = rng.uniform(-0.02, 0.02, 2)
    uv_c = np.column_stack([rng.uniform(0, camera.width, 200), rng.uniform(300, camera.height, 200)])
    a, ok = ground_points(camera, pitched_base_T_cam(mounting.base_T_cam, p_cur, l_cur), uv_c)
    assert ok.all()
    # b = ref_T_curr a (reference base) ; uv_ref = K cam_T_base(p_ref, l_ref) b
    b = a[:, :2] @ T[:2, :2].T + T[:2, 2]
    X = (
        np.column_stack([b, np.zeros(len(b)), np.ones(len(b))])
        @ np.linalg.inv(pitched_base_T_cam(mounting.base_T_cam, p_ref, l_ref)).T
    )
    uv_r = (X[:, :3] @ camera.K.T)[:, :2] / X[:, 2:3]
    H = floor_warp(camera, mounting.base_T_cam, float(p_ref), float(p_cur), T, float(l_ref), float(l_cur))
    q = np.column_stack([uv_r, np.ones(len(uv_r))]) @ H.T
    np.testing.assert_allclose(q[:, :2] / q[:, 2:3], uv_c, atol=1e-6)


@pytest.mark.parametrize("seed", range(2))
def test_align_floor_recovers_a_lift_step(rig, floor_scene, seed: int) -> None:
    rng = np.random.default_rng(seed)
    camera, mounting = rig
    T = se2(rng.uniform(0.02, 0.06), rng.uniform(-0.003, 0.003), np.radians(rng.uniform(-1.0, 1.0)))
    p_ref = float(rng.uniform(-0.008, 0.008))
    p_cur = p_ref + float(rng.choice([-1, 1]) * rng.uniform(0.001, 0.003))
    l_ref = float(rng.uniform(-0.006, 0.006))
    l_cur = l_ref + float(rng.choice([-1, 1]) * rng.uniform(0.006, 0.01))
    W = se2(rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-np.pi, np.pi))
    noise = np.random.default_rng(300 + seed)

    def view(p: float, lift: float):
        return SimpleNamespace(base_T_cam=pitched_base_T_cam(mounting.base_T_cam, p, lift))

    ref = image_pyramid(floor_scene.render(camera, view(p_ref, l_ref), W, noise_sigma=3.0, rng=noise), 3)
    cur = image_pyramid(floor_scene.render(camera, view(p_cur, l_cur), W @ T, noise_sigma=3.0, rng=noise), 3)
    mask = floor_band(camera, mounting.base_T_cam, wheelchair_floor()).mask
    start = T @ se2(-0.01, 0.0, np.radians(0.5))

    def fit(params: DirectParams):
        f = align_floor(ref, cur, mask, camera, mounting.base_T_cam, p_ref, start, p_ref, params, l_ref, l_ref)
        assert f.ok, f.reason
        return f

    lifted = fit(DirectParams(estimate_lift=True))
    assert abs(lifted.lift - l_cur) < 2e-3
    assert abs(lifted.pitch - p_cur) < 5e-4
    err = np.subtract(se2_params(lifted.ref_T_curr), se2_params(T))
    assert np.hypot(err[0], err[1]) < 2e-3
    # without the lift the pitch absorbs the bob (or the motion does)
    plain = fit(DirectParams())
    assert plain.lift == l_ref
    perr = np.subtract(se2_params(plain.ref_T_curr), se2_params(T))
    assert abs(plain.pitch - p_cur) > 2 * abs(lifted.pitch - p_cur) or np.hypot(perr[0], perr[1]) > 2 * np.hypot(
        err[0], err[1]
    )
