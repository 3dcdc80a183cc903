"""The cnn_depth cue end to end: test-built ONNX models -> aligned depth -> grid evidence."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from monohazard.cues.base import CueObservation, CueSetup, FrameContext, HazardClass
from monohazard.cues.cnn_depth import CnnDepthConfig, CnnDepthCue
from monohazard.cues.depth_models import DepthKind, DepthModelError, output_camera
from monohazard.cues.registry import default_registry
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.grids.window import GridWindow
from tests.cues.cnn_helpers import constant_depth_model, render_depth

CAM = PinholeCamera.from_fov(320, 240, 90.0)
MOUNT = Mounting(height=1.0, pitch=np.radians(20.0))
W, H = 160, 120
CAM_OUT = output_camera(CAM, W, H)
SETUP = CueSetup(camera=CAM, mounting=MOUNT, resolution=0.05)
WINDOW = GridWindow(0.05, 160, 160, -80, -80)  # 8 m x 8 m around the robot
DROP_X = 1.4


def frame(i: int = 0) -> Frame:
    img = np.random.default_rng(i).integers(0, 255, (CAM.height, CAM.width, 3), dtype=np.uint8)
    return Frame(index=i, stamp=0.1 * i, image=img, gray=img[:, :, 1].copy())


def ctx(i: int = 0) -> FrameContext:
    return FrameContext(frame=frame(i), prev_frame=None, motion=None, window=WINDOW, odom_T_base=np.eye(4))


def cue_for(tmp_path: Path, depth: np.ndarray, kind: str, **params: object) -> CnnDepthCue:
    path = constant_depth_model(tmp_path / "m.onnx", depth, W, H)
    doc = {"model": {"path": str(path), "kind": kind, "input_size": [W, H]}, "stride": 1, **params}
    cfg = CnnDepthConfig.model_validate(doc)
    return CnnDepthCue(cfg, SETUP)


def cells(x0: float, x1: float, y0: float, y1: float) -> tuple[slice, slice]:
    """Window index slices (rows along y, cols along x) of a base-frame box (odom = base)."""
    r = WINDOW.resolution
    return (slice(int(np.floor(y0 / r)) + 80, int(np.floor(y1 / r)) + 80),
            slice(int(np.floor(x0 / r)) + 80, int(np.floor(x1 / r)) + 80))


def drop_stats(obs: CueObservation, box: tuple[slice, slice]) -> tuple[np.ndarray, np.ndarray]:
    return obs.llr[HazardClass.DROPOFF][box], obs.observed[HazardClass.DROPOFF][box]


def test_registered_and_disabled_without_model() -> None:
    reg = default_registry()
    assert "cnn_depth" in reg
    cls = reg.get("cnn_depth")
    cfg = cls.Config()  # defaults are valid config ...
    with pytest.raises(DepthModelError, match=r"cnn_depth\.params\.model\.path: .*set params\.model\.path"):
        cls(cfg, SETUP)  # ... but the cue refuses to start without a model


def test_exact_floor_model_gives_floor_evidence(tmp_path: Path) -> None:
    """A metric model that outputs the exact floor depth of the camera (wall at 8 m above the horizon)."""
    z = render_depth(CAM_OUT, MOUNT, drop_x=None, wall_x=8.0).astype(np.float32)
    cue = cue_for(tmp_path, z, "metric")
    depth = cue.metric_depth(frame().image)
    assert depth is not None
    np.testing.assert_allclose(depth[z < 15], z[z < 15], rtol=1e-6)
    obs = cue.observe(ctx())
    assert obs is not None
    llr, seen = drop_stats(obs, cells(1.0, 2.0, -0.5, 0.5))
    assert seen.mean() > 0.9
    assert np.all(llr[seen] < 0)  # floor seen: evidence against drop-off everywhere
    assert not np.any(obs.llr[HazardClass.DROPOFF] > 0)
    assert not np.any(obs.llr[HazardClass.OVERHANG][cells(1.0, 3.0, -0.5, 0.5)] > 0)


@pytest.mark.parametrize("kind", [DepthKind.RELATIVE, DepthKind.INVERSE_RELATIVE])
def test_relative_model_of_a_drop_scene(tmp_path: Path, kind: DepthKind) -> None:
    """Relative output of a scene whose floor ends at x = 1.4 m (30 % of the alignment region)."""
    z = render_depth(CAM_OUT, MOUNT, drop_x=DROP_X, drop_depth=0.3, wall_x=8.0)
    s, b = (0.37, 0.8) if kind is DepthKind.RELATIVE else (0.02, 0.05)
    t = 1.0 / z if kind is DepthKind.INVERSE_RELATIVE else z
    cue = cue_for(tmp_path, (t - b) / s, kind.value)
    obs = cue.observe(ctx())
    assert obs is not None
    res = cue.last_alignment
    assert res is not None and res.ok
    assert res.scale == pytest.approx(s, rel=0.01)
    llr_near, seen_near = drop_stats(obs, cells(1.0, 1.3, -0.3, 0.3))
    llr_far, seen_far = drop_stats(obs, cells(1.6, 2.6, -0.3, 0.3))
    assert seen_near.mean() > 0.8 and seen_far.mean() > 0.8
    assert np.all(llr_near[seen_near] < 0)
    assert np.mean(llr_far[seen_far] > 0) > 0.9
    assert cue.stats == {"frames": 1, "inferred": 1, "nonfinite": 0, "align_failed": 0, "used": 1}


def test_sigma_is_wider_than_the_oracle() -> None:
    from monohazard.cues.depth_oracle import DepthOracleConfig

    assert CnnDepthConfig().sigma_depth_rel > 5 * DepthOracleConfig().sigma_depth_rel


def test_nan_output_gives_no_evidence_and_warns_once(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    z = render_depth(CAM_OUT, MOUNT, wall_x=8.0).astype(np.float32)
    z[10, 10] = np.nan
    cue = cue_for(tmp_path, z, "relative")
    with caplog.at_level(logging.WARNING, logger="monohazard.cues.cnn_depth"):
        assert cue.observe(ctx(0)) is None
        assert cue.observe(ctx(1)) is None
    assert len([r for r in caplog.records if "NaN/inf" in r.getMessage()]) == 1
    assert cue.stats["nonfinite"] == 2


def test_inf_output_gives_no_evidence(tmp_path: Path) -> None:
    z = render_depth(CAM_OUT, MOUNT, wall_x=8.0).astype(np.float32)
    z[0, :] = np.inf
    assert cue_for(tmp_path, z, "metric").observe(ctx()) is None


def test_failed_alignment_gives_no_evidence(tmp_path: Path) -> None:
    noise = np.random.default_rng(0).uniform(0.0, 1.0, (H, W)).astype(np.float32)
    cue = cue_for(tmp_path, noise, "inverse_relative")
    assert cue.observe(ctx()) is None
    assert cue.last_alignment is not None and not cue.last_alignment.ok
    assert cue.stats["align_failed"] == 1


def test_every_n_frames(tmp_path: Path) -> None:
    z = render_depth(CAM_OUT, MOUNT, wall_x=8.0)
    cue = cue_for(tmp_path, z, "relative", every_n_frames=3)
    got = [cue.observe(ctx(i)) is not None for i in range(7)]
    assert got == [True, False, False, True, False, False, True]
    assert cue.stats["inferred"] == 3
    cue.reset()
    assert cue.observe(ctx(7)) is not None


def test_config_rejects_unknown_fields() -> None:
    from pydantic import ValidationError

    with pytest.raises(ValidationError, match="extra"):
        CnnDepthConfig.model_validate({"model": {"path": "x.onnx", "weights": "y"}})
    with pytest.raises(ValidationError, match="every_n_frames"):
        CnnDepthConfig(every_n_frames=0)
