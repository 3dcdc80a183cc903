"""hazard.max_range is honoured by every cue: the grids' evidence path drops readings beyond it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import cache

import cv2
import numpy as np
import pytest
from numpy.typing import NDArray

from monohazard.cues.base import Cue, CueSetup, FrameContext, HazardClass
from monohazard.cues.box_model import BoxModelConfig, BoxModelCue
from monohazard.cues.cnn_depth import CnnDepthConfig, CnnDepthCue
from monohazard.cues.depth_models import DepthKind, DepthPrediction
from monohazard.cues.depth_oracle import DepthOracleConfig, DepthOracleCue
from monohazard.cues.epipolar_depth import EpipolarDepthConfig, EpipolarDepthCue
from monohazard.cues.expected_flow import ExpectedFlowConfig, ExpectedFlowCue
from monohazard.cues.flow_discontinuity import FlowDiscontinuityConfig, FlowDiscontinuityCue
from monohazard.cues.plane_sweep import PlaneSweepConfig, PlaneSweepCue
from monohazard.cues.products import ProductBuilder
from monohazard.frame import Frame
from monohazard.geometry.transforms import invert, make_transform
from monohazard.grids.window import GridWindow
from monohazard.odometry.base import MotionEstimate
from tests.cues.synth import HPlane, Scene, VPlane, default_rig, render

CAMERA, MOUNTING = default_rig()
WINDOW = GridWindow(0.05, 160, 160, -20, -80)
SCENE = Scene(
    hplanes=[HPlane(0.0, x1=2.6, texture_seed=1), HPlane(-0.4, x0=2.6, texture_seed=2)],
    vplanes=[VPlane(7.0, texture_seed=4)],
)
N_FRAMES = 24
STEP = 0.03


class _DepthFromFrame:
    """A 'network' that returns the rendered depth of the frame it is shown (metric)."""

    def __init__(self) -> None:
        self.depth: NDArray[np.float32] = np.zeros((CAMERA.height, CAMERA.width), np.float32)

    def predict(self, image: NDArray[np.uint8]) -> DepthPrediction:
        return DepthPrediction(depth=self.depth, kind=DepthKind.METRIC)


@cache
def _frames() -> tuple[tuple[Frame, NDArray[np.float64]], ...]:
    out = []
    for k in range(N_FRAMES):
        pose = make_transform(np.eye(3), [STEP * k, 0.0, 0.0])
        g, d = render(SCENE, CAMERA, MOUNTING, pose, noise_seed=k)
        frame = Frame(index=k, stamp=k / 15.0, image=cv2.cvtColor(g, cv2.COLOR_GRAY2BGR), gray=g, depth=d)
        out.append((frame, pose))
    return tuple(out)


def _run(make: Callable[[CueSetup], Cue], max_range: float) -> dict[HazardClass, NDArray[np.bool_]]:
    """Cells each class observed over the drive, and checks every frame's cells against the range."""
    setup = CueSetup(camera=CAMERA, mounting=MOUNTING, resolution=WINDOW.resolution, max_range=max_range)
    cue = make(setup)
    builder = ProductBuilder.for_cues([cue], CAMERA.width, CAMERA.height)
    seen = {h: np.zeros(WINDOW.shape, bool) for h in HazardClass}
    X, Y = WINDOW.centers()
    frames = _frames()
    for k, (frame, pose) in enumerate(frames):
        prev, prev_pose = frames[k - 1] if k else (None, pose)
        motion = MotionEstimate(
            odom_T_base=pose, prev_T_curr=invert(prev_pose) @ pose, covariance=np.eye(6) * 1e-8, source="test"
        )
        if isinstance(cue, CnnDepthCue) and isinstance(cue.depth_model, _DepthFromFrame):
            assert frame.depth is not None
            cue.depth_model.depth = frame.depth
        ctx = FrameContext(
            frame=frame,
            prev_frame=prev,
            motion=motion,
            window=WINDOW,
            odom_T_base=pose,
            products=builder.build(frame),
        )
        obs = cue.observe(ctx)
        if obs is None:
            continue
        cam = (pose @ MOUNTING.base_T_cam)[:2, 3]
        far = np.hypot(X - cam[0], Y - cam[1]) > max_range + WINDOW.resolution  # cell centre vs reading
        for h, m in obs.observed.items():
            assert not np.any(m & far), f"{cue.name} {h.value}: evidence beyond max_range {max_range}"
            seen[h] |= m
    return seen


CUES: dict[str, Callable[[CueSetup], Cue]] = {
    "depth_oracle": lambda s: DepthOracleCue(DepthOracleConfig(), s),
    "cnn_depth": lambda s: CnnDepthCue(CnnDepthConfig(stride=6), s, model=_DepthFromFrame()),
    "plane_sweep": lambda s: PlaneSweepCue(PlaneSweepConfig(baseline_frames=4), s),
    "epipolar_depth": lambda s: EpipolarDepthCue(EpipolarDepthConfig(), s),
    "expected_flow": lambda s: ExpectedFlowCue(ExpectedFlowConfig(), s),
    "flow_discontinuity": lambda s: FlowDiscontinuityCue(FlowDiscontinuityConfig(), s),
    # the box model's evidence is calibrated to 0 by default; non-zero LLRs make its cells visible
    "box_model": lambda s: BoxModelCue(
        BoxModelConfig(every_n_frames=1, dropoff_llr=0.5, floor_llr=-0.1, no_boundary_confidence=1.0), s
    ),
}


@pytest.mark.parametrize("name", sorted(CUES))
def test_max_range_changes_every_cues_output(name: str) -> None:
    near = _run(CUES[name], 1.5)
    full = _run(CUES[name], 4.0)
    n_near = sum(int(m.sum()) for m in near.values())
    n_full = sum(int(m.sum()) for m in full.values())
    assert n_full > 0, f"{name}: no evidence at all in the test drive"
    assert n_near < n_full, f"{name}: max_range 1.5 m observed {n_near} cells, 4.0 m {n_full}"


def test_setup_max_range_is_the_only_range_knob() -> None:
    # the 3D sensor model has no range limit of its own any more: hazard.max_range is the one knob
    from monohazard.cues.point_evidence import PointEvidenceConfig

    assert "max_range" not in PointEvidenceConfig.model_fields
    setup = CueSetup(camera=CAMERA, mounting=MOUNTING, resolution=0.05, max_range=2.0)
    assert PlaneSweepCue(PlaneSweepConfig(), replace(setup)).model.max_range == 2.0
