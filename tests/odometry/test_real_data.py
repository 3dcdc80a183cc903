"""The VO on the real RealSense lab-floor recording (../shared/data; skipped when absent).

The recording has no poses, so these tests check honesty, not accuracy: every frame whose floor
features moved while the VO reports no measured motion is marked invalid with a reason, and the
chain counts it as a failure. Accuracy figures (rotation against a bearing-vector reference) are
in BENCHMARKS.md, section "Odometry on real and low-resolution frames".
"""

from __future__ import annotations

from pathlib import Path

from monohazard.io.sequence import Sequence
from monohazard.odometry.chain import OdometryChain
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from tests.odometry.vo_bench import CameraEffects, transform_frames, transformed_camera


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
