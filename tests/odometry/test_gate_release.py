"""Refusals near the edge (session 6, round 2): the agreement counted on the near floor, and a gate held on a lagging
prediction.

``FloorParams.ratio_near_share``: on the platform room 1013 and the curb 1000 the lower level fills the top of the
floor band near the edge, and a correct fit fails the agreement test (60 % of all matches) although the near floor
agrees; the agreement is counted over the nearest share of the matches (the default is 0.5).

On train scene 1000 (a curb at 15 fps) the VO refused frames 52-56, while the wheelchair accelerated from 6 to 72 mm
per frame, although 88 % of their floor tracks were within 0.5 px of the true motion: the smoother's constant-velocity
prediction lagged (37 mm against 68 mm), and the best fit inside its gate agreed with only 6-15 % of the matches, so
the fit failed the agreement test (``min_inlier_ratio``) instead of being *gated out*, and the gate release never
came. ``FloorParams.ratio_gated_out`` reports that case as gated out.
"""

from __future__ import annotations

import numpy as np
import pytest

from monohazard.geometry.camera import ground_points
from monohazard.geometry.transforms import se2
from monohazard.odometry.floor_motion import fit_floor_motion, wheelchair_floor


def _floor_pixels(rig, D, n, rng, noise_px=0.05, rows=(330.0, None)):
    """Pixels (n, 2) of random floor points in the previous and current image for the base motion ``D`` (3, 3),
    current-image rows in ``rows`` (px; None: the image bottom less 10 px)."""
    camera, mounting = rig
    v1 = camera.height - 10 if rows[1] is None else rows[1]
    uv_c = np.column_stack([rng.uniform(20, camera.width - 20, 4 * n), rng.uniform(rows[0], v1, 4 * n)])
    a, ok = ground_points(camera, mounting.base_T_cam, uv_c)
    a, uv_c = a[ok][:n, :2], uv_c[ok][:n]
    b = a @ D[:2, :2].T + D[:2, 2]
    X = np.column_stack([b, np.zeros(len(b)), np.ones(len(b))]) @ np.linalg.inv(mounting.base_T_cam).T
    uv_p = np.column_stack([camera.fx * X[:, 0] / X[:, 2] + camera.cx, camera.fy * X[:, 1] / X[:, 2] + camera.cy])
    return uv_p + rng.normal(0, noise_px, uv_p.shape), uv_c + rng.normal(0, noise_px, uv_c.shape)


def _mixed(rig, share_true: float, seed: int):
    """Matches of which ``share_true`` follow a 70 mm step and the rest a 35 mm one (the lagging prediction's)."""
    rng = np.random.default_rng(seed)
    n = 120
    k = round(share_true * n)
    p1, c1 = _floor_pixels(rig, se2(0.070, 0.0, 0.0), k, rng)
    p2, c2 = _floor_pixels(rig, se2(0.035, 0.0, 0.0), n - k, rng)
    return np.vstack([p1, p2]), np.vstack([c1, c2])


def _fit(rig, prev_uv, curr_uv, ratio_gated_out: bool = False, inlier_gated_out_free: bool = False):
    camera, mounting = rig
    params = wheelchair_floor().model_copy(
        update={
            "flow_relative_threshold": 0.0,
            "ratio_gated_out": ratio_gated_out,
            "inlier_gated_out_free": inlier_gated_out_free,
            "ratio_near_share": 1.0,
        }
    )
    # the lagging prediction: 35 mm with 3 mm sigma (the prior's acceleration sigma at 15 fps)
    prediction = (se2(0.035, 0.0, 0.0), np.diag([0.003**2, 0.003**2, 0.002**2]))
    return fit_floor_motion(camera, mounting.base_T_cam, prev_uv, curr_uv, params, np.random.default_rng(0), prediction)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_gate_on_a_lagging_prediction_is_reported_as_gated_out(rig, seed: int) -> None:
    prev_uv, curr_uv = _mixed(rig, 0.75, seed)
    plain = _fit(rig, prev_uv, curr_uv, ratio_gated_out=False)
    assert plain.motion is None and not plain.gated_out
    assert "(another plane or an obstacle fills the floor band?)" in plain.reason
    flagged = _fit(rig, prev_uv, curr_uv, ratio_gated_out=True)
    assert flagged.motion is None and flagged.gated_out and flagged.by_ratio
    assert "inside the motion prior's gate (more outside it)" in flagged.reason


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_majority_outside_the_gate_is_not_gated_out(rig, seed: int) -> None:
    # half the matches at each motion: the one outside the gate lacks the agreement too, so nothing is gated out
    prev_uv, curr_uv = _mixed(rig, 0.5, seed)
    flagged = _fit(rig, prev_uv, curr_uv, ratio_gated_out=True)
    assert flagged.motion is None and not flagged.gated_out and not flagged.by_ratio


def _near_and_far(rig, near_true: bool, seed: int):
    """55 matches on the near floor (rows 410 px to the bottom) and 65 farther up (rows 330-380): the true 60 mm step
    on the near ones and a 40 mm one (a lower level read as floor) above, or the other way round."""
    rng = np.random.default_rng(seed)
    true, other = se2(0.060, 0.0, 0.0), se2(0.040, 0.0, 0.0)
    pn, cn = _floor_pixels(rig, true if near_true else other, 55, rng, rows=(410.0, None))
    pf, cf = _floor_pixels(rig, other if near_true else true, 65, rng, rows=(330.0, 380.0))
    return np.vstack([pn, pf]), np.vstack([cn, cf])


def _free_fit(rig, prev_uv, curr_uv, share: float):
    camera, mounting = rig
    params = wheelchair_floor().model_copy(update={"flow_relative_threshold": 0.0, "ratio_near_share": share})
    return fit_floor_motion(camera, mounting.base_T_cam, prev_uv, curr_uv, params, np.random.default_rng(0))


def test_the_default_counts_the_agreement_on_the_nearer_half() -> None:
    assert wheelchair_floor().ratio_near_share == 0.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_lower_level_above_the_near_floor_does_not_refuse_the_fit(rig, seed: int) -> None:
    prev_uv, curr_uv = _near_and_far(rig, near_true=True, seed=seed)
    # all matches: 46 % agree with the true motion, below 60 %
    every = _free_fit(rig, prev_uv, curr_uv, 1.0)
    assert every.motion is None and "floor matches agree" in every.reason
    near = _free_fit(rig, prev_uv, curr_uv, 0.5)
    assert near.motion is not None, near.reason
    assert abs(near.motion.prev_T_curr[0, 2] - 0.060) < 2e-3
    assert near.motion.inliers[:55].mean() > 0.9 and near.motion.inliers[55:].mean() < 0.1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_near_floor_decides_against_a_majority_farther_up(rig, seed: int) -> None:
    # the majority (54 %) farther up agrees on one motion, the near floor (the floor the wheels are on) on another
    prev_uv, curr_uv = _near_and_far(rig, near_true=False, seed=seed)
    near = _free_fit(rig, prev_uv, curr_uv, 0.5)
    assert near.motion is not None, near.reason
    assert abs(near.motion.prev_T_curr[0, 2] - 0.040) < 2e-3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_split_near_floor_is_refused_although_most_matches_agree(rig, seed: int) -> None:
    # near floor (rows 410 px to the bottom): 30 matches at the true 60 mm step, 25 at 40 mm; 65 farther up at 60 mm.
    # 79 % of all matches agree, but only 55 % of the nearer half: refused with the default, accepted over all
    rng = np.random.default_rng(seed)
    true, other = se2(0.060, 0.0, 0.0), se2(0.040, 0.0, 0.0)
    pa, ca = _floor_pixels(rig, true, 30, rng, rows=(410.0, None))
    pb, cb = _floor_pixels(rig, other, 25, rng, rows=(410.0, None))
    pf, cf = _floor_pixels(rig, true, 65, rng, rows=(330.0, 380.0))
    prev_uv, curr_uv = np.vstack([pa, pb, pf]), np.vstack([ca, cb, cf])
    every = _free_fit(rig, prev_uv, curr_uv, 1.0)
    assert every.motion is not None, every.reason
    near = _free_fit(rig, prev_uv, curr_uv, 0.5)
    assert near.motion is None
    assert "of the nearest 50%" in near.reason


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_too_few_inliers_in_the_gate_with_a_majority_outside_is_gated_out_with_the_option(rig, seed: int) -> None:
    # session 8: 114 matches follow the true 70 mm step, 6 the lagging prediction's 35 mm (fewer than min_inliers 8):
    # the gated best fails the inlier count; the ungated best has 114, so the fit is gated out -- but the historical
    # test re-read the gated best and never said so
    prev_uv, curr_uv = _mixed(rig, 0.95, seed)
    plain = _fit(rig, prev_uv, curr_uv, inlier_gated_out_free=False)
    assert plain.motion is None and not plain.gated_out
    assert "floor inliers within" in plain.reason and "gate" not in plain.reason
    fixed = _fit(rig, prev_uv, curr_uv, inlier_gated_out_free=True)
    assert fixed.motion is None and fixed.gated_out and not fixed.by_ratio
    assert "inside the motion prior's gate (more outside it)" in fixed.reason


def test_inlier_gated_out_free_is_off_by_default() -> None:
    assert wheelchair_floor().inlier_gated_out_free is False
