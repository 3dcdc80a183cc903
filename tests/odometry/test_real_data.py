"""The VO on the real RealSense lab-floor recording (../shared/data; skipped when absent).

The recording has no poses, so these tests check honesty, not accuracy: every frame whose floor
features moved while the VO reports no measured motion is marked invalid with a reason, and the
chain counts it as a failure. Accuracy figures (rotation against a bearing-vector reference) are
in BENCHMARKS.md, section "Odometry on real and low-resolution frames".
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from monohazard.geometry.camera import Mounting
from monohazard.geometry.transforms import se2_from_se3, se2_params
from monohazard.io.sequence import Sequence
from monohazard.odometry.chain import OdometryChain
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from tests.odometry.vo_bench import CameraEffects, rotation_reference, run_vo, transform_frames, transformed_camera


def test_realsense_frames_without_a_measurement_say_so(realsense_dir: Path) -> None:
    seq = Sequence(realsense_dir)
    camera, mounting = seq.camera(), seq.mounting()
    assert camera is not None and mounting is not None
    vo = VisualOdometry(VisualOdometryConfig(), camera, mounting)
    chain = OdometryChain([vo])
    n_invalid = 0
    for f in seq.frames(stop=30):
        est = chain.update(f)
        if f.index == 0:  # the odom origin: no motion yet
            continue
        assert est is not None
        if not est.valid:
            n_invalid += 1
            assert est.reason, f"frame {f.index}: invalid without a reason"
            assert f"vo: estimate marked invalid ({est.reason})" in chain.status.failures
        elif est.info["floor_flow_px"] > 2.0:
            # a valid estimate whose floor features moved must explain them: its inliers fit within consistency_px
            assert est.info["floor_inliers"] >= vo.config.floor.min_inliers
            assert est.info["smoothed_residual_px"] <= vo.config.consistency_px
    # this floor (polished concrete, reflections, 10-36 px per frame) defeats the VO on most frames
    assert n_invalid > 0 and chain.failures["vo"] == n_invalid


def test_realsense_downscaled_to_416_wide_keeps_a_floor_band(realsense_dir: Path) -> None:
    seq = Sequence(realsense_dir)
    camera, mounting = seq.camera(), seq.mounting()
    assert camera is not None and mounting is not None
    cam = transformed_camera(camera, None, (416, 312))
    frames = list(transform_frames(seq.frames(stop=12), None, (416, 312), CameraEffects(), 0, camera.has_distortion))
    assert frames[0].gray.shape == (312, 416)
    vo = VisualOdometry(VisualOdometryConfig(), cam, mounting)
    assert vo.band.rows > 0.2 * cam.height
    out = [vo.update(f) for f in frames]
    assert all(e.valid or e.reason for e in out)
    assert max(e.info.get("floor_matches", 0.0) for e in out) >= vo.config.floor.min_inliers


@pytest.mark.slow
def test_realsense_valid_frames_follow_the_rotation_of_the_images(realsense_dir: Path) -> None:
    """On the frames the VO vouches for, its heading change agrees with the camera rotation fitted to all tracked
    features (bearing vectors, exact for the pure rotation this recording mostly is), and it does not invent a
    drive: the camera turns on the spot. The frames it cannot trust (polished floor, reflections, 10-46 px per
    frame; the colour intrinsics are derived, not calibrated) are refused with a reason; their increments are the
    motion prior's predictions and are not checked."""
    seq = Sequence(realsense_dir)
    camera, mounting = seq.camera(), seq.mounting()
    assert camera is not None and mounting is not None
    frames = list(seq.frames())
    run = run_vo(frames, camera, mounting, VisualOdometryConfig())
    ref = np.degrees(rotation_reference(frames, camera, mounting.base_T_cam))
    steps = [np.linalg.inv(run.odom_T_base[k - 1]) @ run.odom_T_base[k] for k in range(1, len(frames))]
    yaw = np.degrees([se2_params(se2_from_se3(T))[2] for T in steps])
    valid = run.valid[1:] & np.isfinite(ref)
    assert valid.sum() >= 20
    assert np.sqrt(np.mean((yaw[valid] - ref[valid]) ** 2)) < 0.3
    turning = valid & (np.abs(ref) > 0.5)
    assert turning.sum() >= 5  # some of the vouched frames turn, not only the still ones
    assert sum(float(np.hypot(T[0, 3], T[1, 3])) for T, ok in zip(steps, run.valid[1:], strict=True) if ok) < 0.5
    assert all(v or r for v, r in zip(run.valid[1:], run.reasons[1:], strict=True))


def test_tum_hand_held_excerpt_invents_no_motion() -> None:
    """TUM fr3 long_office_household excerpt (../shared/data; skipped when absent): a hand-held camera ~1.6 m
    above the floor moving 2 cm over its 16 30-Hz frames. Floor parallax is ~0.14 px per frame, below tracking
    noise: the VO must neither invent a drive nor claim a measurement it cannot make."""
    root = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "tum_fr3_long_office_household"
    if not (root / "rgb.txt").exists():
        root = Path("/work/shared/data/tum_fr3_long_office_household")
    if not (root / "rgb.txt").exists():
        pytest.skip("shared TUM data (../shared/data/tum_fr3_long_office_household) not available")
    seq = Sequence(root)
    camera = seq.camera()
    assert camera is not None
    # the mounting of its first frame, from the ground truth (1.6 m, optical axis 27.7 deg below horizontal)
    vo = VisualOdometry(VisualOdometryConfig(), camera, Mounting(height=1.6, pitch=np.radians(27.7)))
    frames = list(seq.frames())
    ests = [vo.update(f) for f in frames]
    gt = [f.world_T_cam for f in frames if f.world_T_cam is not None]
    gt_path = sum(float(np.linalg.norm(b[:3, 3] - a[:3, 3])) for a, b in itertools.pairwise(gt))
    vo_path = sum(float(np.hypot(e.prev_T_curr[0, 3], e.prev_T_curr[1, 3])) for e in ests[1:])
    assert vo_path < gt_path + 0.02, (vo_path, gt_path)
    assert all(e.valid or e.reason for e in ests[1:])
