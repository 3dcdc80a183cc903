"""The previous (anchor) camera's absolute pitch from a wide-baseline floor fit (floor_motion.refine_previous_pitch,
VisualOdometryConfig.anchor_pitch_measured; BENCHMARKS.md "Visual odometry, session 7")."""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.geometry.transforms import se2
from monohazard.odometry.floor_motion import fit_floor_motion, refine_previous_pitch, wheelchair_floor
from monohazard.odometry.visual import VisualOdometryConfig
from tests.odometry.floor_matches import floor_matches


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wide_baseline_fit_recovers_a_wrong_anchor_pitch(rig, seed: int) -> None:
    rng = np.random.default_rng(seed)
    camera, mounting = rig
    true_prev, true_curr = 0.012, 0.004  # rad, the anchor's and the current camera's nod
    D = se2(0.40, 0.01, 0.02)  # 40 cm from the anchor
    prev_uv, curr_uv = floor_matches(rig, D, (true_prev, 0.0), (true_curr, 0.0), 150, rng, noise_px=0.2)
    assumed = 0.0  # the VO's chained anchor pitch: the mounting's, 12 mrad off
    params = wheelchair_floor().model_copy(update={"ransac_threshold": 2.0, "pixel_sigma": 0.5, "estimate_pitch": True})
    fit = fit_floor_motion(camera, mounting.base_T_cam, prev_uv, curr_uv, params, rng, pitch_prev=assumed)
    assert fit.motion is not None
    m = fit.motion
    # with the anchor's pitch held wrong, the current pitch carries (most of) the offset
    assert abs(m.pitch - true_curr) > 0.005
    # residual sigma of a match with 0.2 px noise on both pixels: 0.2 sqrt(2)
    sigma_px = 0.2 * np.sqrt(2.0)
    est = refine_previous_pitch(
        camera,
        mounting.base_T_cam,
        prev_uv[m.inliers],
        curr_uv[m.inliers],
        m.prev_T_curr,
        assumed,
        m.pitch,
        sigma_px,
        0.15,
    )
    assert est is not None
    p_prev, sigma = est
    # much nearer the truth than the assumed 0 (12 mrad off), and within 3 of its own sigmas (~2.6 mrad here)
    assert abs(p_prev - true_prev) < 6e-3, (p_prev, sigma)
    assert 0.0 < sigma < 4e-3
    assert abs(p_prev - true_prev) < 3.0 * sigma, (p_prev, sigma)


def test_a_strong_prior_holds_the_anchor_pitch(rig) -> None:
    rng = np.random.default_rng(5)
    camera, mounting = rig
    D = se2(0.40, 0.0, 0.0)
    prev_uv, curr_uv = floor_matches(rig, D, (0.012, 0.0), (0.0, 0.0), 150, rng, noise_px=0.2)
    est = refine_previous_pitch(camera, mounting.base_T_cam, prev_uv, curr_uv, D, 0.0, 0.0, 0.2, 1e-5)
    assert est is not None
    assert abs(est[0]) < 1e-4 and est[1] < 1.1e-5


def test_too_few_matches_give_none(rig) -> None:
    camera, mounting = rig
    uv = np.array([[320.0, 400.0], [330.0, 410.0], [300.0, 420.0]])
    assert refine_previous_pitch(camera, mounting.base_T_cam, uv, uv, np.eye(3), 0.0, 0.0, 0.5, 0.1) is None


def test_option_is_off_by_default() -> None:
    assert VisualOdometryConfig().anchor_pitch_measured is False
