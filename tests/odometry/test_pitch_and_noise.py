"""The VO under a nodding camera and camera noise (issue 12 item 5).

A wheelchair's camera nods on its seat and suspension: on the bench's randomized scenes by up to
1 deg at 1-2.5 Hz, i.e. 0.05-0.2 deg between frames, which moves every pixel by 0.3-1.4 px at
f = 400 px. A planar (x, y, yaw) floor fit reads that as a forward motion that differs from row to
row, and most floor matches fail its 0.5 px inlier distance. The floor fit now also estimates the
current camera's pitch (4-DOF Gauss-Newton after the RANSAC), and the VO's pose carries it.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from monohazard.frame import Frame
from monohazard.geometry.transforms import se2, se2_params
from monohazard.odometry.floor_motion import fit_floor_motion, pitched_base_T_cam, wheelchair_floor
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from monohazard.sim.floor_plane import unicycle_trajectory
from tests.odometry.floor_matches import floor_matches
from tests.odometry.vo_bench import EFFECTS


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_floor_fit_recovers_a_pitch_step(rig, seed: int) -> None:
    rng = np.random.default_rng(seed)
    camera, mounting = rig
    D = se2(rng.uniform(0.03, 0.07), rng.uniform(-0.003, 0.003), np.radians(rng.uniform(-1.0, 1.0)))
    p0 = np.radians(rng.uniform(-0.6, 0.6))
    p1 = p0 + np.radians(rng.choice([-1, 1]) * rng.uniform(0.1, 0.2))
    prev_uv, curr_uv = floor_matches(rig, D, (p0, 0.0), (p1, 0.0), 120, rng)
    planar_params = wheelchair_floor().model_copy(update={"flow_relative_threshold": 0.0})
    params = planar_params.model_copy(update={"estimate_pitch": True})
    fit = fit_floor_motion(
        camera, mounting.base_T_cam, prev_uv, curr_uv, params, np.random.default_rng(0), pitch_prev=p0
    )
    assert fit.motion is not None, fit.reason
    assert abs(np.degrees(fit.motion.pitch - p1)) < 0.01
    err = np.subtract(se2_params(fit.motion.prev_T_curr), se2_params(D))
    assert np.hypot(err[0], err[1]) < 1e-3 and abs(np.degrees(err[2])) < 0.02
    assert fit.motion.inliers.mean() > 0.9
    # the planar fit cannot explain the pitch step: it fails, or keeps few matches at a wrong motion
    planar = fit_floor_motion(camera, mounting.base_T_cam, prev_uv, curr_uv, planar_params, np.random.default_rng(0))
    if planar.motion is not None:
        perr = np.subtract(se2_params(planar.motion.prev_T_curr), se2_params(D))
        assert planar.motion.inliers.mean() < 0.6 or np.hypot(perr[0], perr[1]) > 5e-3


def _nodding_sequence(rig, floor_scene, effects: str = "none", n: int = 60):
    """Frames at 30 Hz of the synthetic floor from a camera nodding 0.8 deg at 1.3 Hz, the true planar poses
    (n, 3, 3) and the true pitches (n,)."""
    camera, mounting = rig
    stamps, poses = unicycle_trajectory(n, 30.0, seed=5, speed=1.0, turn=0.6)
    nod = np.radians(0.8) * np.sin(2 * np.pi * 1.3 * stamps + 0.5)
    rng = np.random.default_rng(7)
    frames = []
    for k, (t, W, p) in enumerate(zip(stamps, poses, nod, strict=True)):
        pitched = SimpleNamespace(base_T_cam=pitched_base_T_cam(mounting.base_T_cam, float(p)))
        g = EFFECTS[effects].apply(floor_scene.render(camera, pitched, W), rng)
        frames.append(Frame(index=k, stamp=float(t), image=np.dstack([g] * 3), gray=g))
    return frames, poses, nod


def _run(rig, frames, config):
    camera, mounting = rig
    vo = VisualOdometry(config, camera, mounting)
    return [vo.update(f) for f in frames]


def _step_errors_mm(ests, poses):
    """Per-frame translation error (mm) of the valid increments against the true planar increments."""
    out = []
    for k in range(1, len(ests)):
        if ests[k].valid:
            D = np.linalg.inv(poses[k - 1]) @ poses[k]
            E = ests[k].prev_T_curr
            # the estimate's increment carries the pitch; its translation is the planar one to within h sin(dp)
            out.append(1000 * np.hypot(E[0, 3] - D[0, 2], E[1, 3] - D[1, 2]))
    return np.array(out)


def test_vo_follows_a_nodding_camera(rig, floor_scene) -> None:
    frames, poses, nod = _nodding_sequence(rig, floor_scene)
    ests = _run(rig, frames, VisualOdometryConfig())
    valid = np.array([e.valid for e in ests[1:]])
    # 53 of 59 valid with the anchor (session 4), 55 without it: the anchored pitch moves the frame-to-frame
    # fit's start, and two more frames fall outside the prediction gate
    assert valid.mean() > 0.85
    err = _step_errors_mm(ests, poses)
    assert np.median(err) < 1.0
    # the pose carries the camera's pitch: odom_T_base = planar R_y(p)
    est_pitch = np.array([np.arctan2(e.odom_T_base[0, 2], e.odom_T_base[0, 0]) for e in ests])
    # its frame-to-frame steps follow the nod (the absolute value decays to the mounting's with pitch_memory)
    # steps between two measured frames (a refused frame's pitch is a prediction that the next anchored frame
    # corrects; it is not vouched for)
    v = np.array([e.valid for e in ests])
    measured = v[2:] & v[1:-1]
    step_est, step_true = np.degrees(np.diff(est_pitch[1:]))[measured], np.degrees(np.diff(nod[1:]))[measured]
    assert np.sqrt(np.mean((step_est - step_true) ** 2)) < 0.3 * np.sqrt(np.mean(step_true**2))
    # without the pitch estimate the same frames give worse or no measurements
    planar = _run(rig, frames, VisualOdometryConfig(estimate_pitch=False))
    err_planar = _step_errors_mm(planar, poses)
    n_valid_planar = int(sum(e.valid for e in planar[1:]))
    assert n_valid_planar < valid.sum() or np.median(err_planar) > 2 * np.median(err)


@pytest.mark.slow
def test_vo_with_strong_camera_noise_measures_or_says_why(rig, floor_scene) -> None:
    frames, poses, _ = _nodding_sequence(rig, floor_scene, effects="strong")
    ests = _run(rig, frames, VisualOdometryConfig())
    assert all(e.valid or e.reason for e in ests[1:])
    valid = np.array([e.valid for e in ests[1:]])
    assert valid.mean() > 0.5
    err = _step_errors_mm(ests, poses)
    # strong effects: blur 1.2 px, shot + read noise, JPEG 60; a valid increment stays within a few mm
    assert np.percentile(err, 90) < 5.0
