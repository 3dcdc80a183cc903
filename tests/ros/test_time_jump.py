"""The node's core when the time jumps back (``rosbag play -l`` loops, a clock reset): it restarts."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from monohazard.config import parse_config
from monohazard.geometry.camera import PinholeCamera
from monohazard.geometry.transforms import se2, se3_from_se2
from monohazard.ros.core import HazardNodeCore, NodeSettings

CAM = PinholeCamera.from_fov(64, 48, 60.0)


def _img(seed: int) -> tuple[np.ndarray, np.ndarray]:
    bgr = np.random.default_rng(seed).integers(0, 255, (CAM.height, CAM.width, 3), dtype=np.uint8)
    return bgr, cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)


def _core(**settings: object) -> HazardNodeCore:
    loaded = parse_config({"version": 1, "cues": []}, "<test>")
    return HazardNodeCore(loaded, NodeSettings(**settings), CAM)  # type: ignore[arg-type]


def _play(core: HazardNodeCore, t0: float, n: int, seed: int) -> list[object]:
    """n frames at 15 fps from t0 s: a pose (x = 0.05 m per frame from 0) then the image at the same stamp."""
    out: list[object] = []
    for k in range(n):
        ns = round((t0 + k / 15.0) * 1e9)
        out += core.add_pose(ns, se3_from_se2(se2(0.05 * k, 0.0, 0.0)))
        out += core.add_image(ns, *_img(seed + k))
    return out


def test_a_looping_bag_restarts_the_grids_and_is_processed_again(caplog: pytest.LogCaptureFixture) -> None:
    core = _core()
    first = _play(core, 100.0, 20, 0)
    pipe = core.pipeline
    assert len(first) == 20 and core.counters.stamp_rejected == 0
    with caplog.at_level("WARNING", logger="monohazard.ros.core"):
        second = _play(core, 100.0, 20, 100)  # the bag starts again at its first stamp
    c = core.counters
    assert len(second) == 20 and c.stamp_rejected == 0 and c.time_jumps == 1 and c.processed == 40
    assert core.pipeline is not pipe  # fresh grids and odometry
    # the first frame of the new loop has the new loop's first pose, not one of the old loop's
    res = second[0].result  # type: ignore[attr-defined]
    assert second[0].had_pose and abs(res.odom_T_base[0, 3]) < 1e-9  # type: ignore[attr-defined]
    assert abs(second[-1].result.odom_T_base[0, 3] - 0.95) < 1e-6  # type: ignore[attr-defined]
    msgs = [r.getMessage() for r in caplog.records if r.name == "monohazard.ros.core"]
    assert any("image stamp jumped back 1.267 s (bag loop or clock reset?)" in m for m in msgs), msgs


def test_a_small_backward_step_is_dropped_not_a_restart() -> None:
    core = _core(max_pending=0)
    assert len(core.add_image(10_000_000_000, *_img(0))) == 1
    pipe = core.pipeline
    assert core.add_image(9_500_000_000, *_img(1)) == []  # 0.5 s back: below time_jump_reset (1 s)
    assert core.counters.stamp_rejected == 1 and core.counters.time_jumps == 0 and core.pipeline is pipe


def test_time_jump_reset_is_a_node_setting() -> None:
    core = _core(max_pending=0, time_jump_reset=0.25)
    core.add_image(10_000_000_000, *_img(0))
    assert len(core.add_image(9_500_000_000, *_img(1))) == 1  # 0.5 s back > 0.25 s: a new recording
    assert core.counters.time_jumps == 1 and core.counters.stamp_rejected == 0


def test_time_jump_reset_must_be_positive() -> None:
    from monohazard.errors import ConfigError
    from monohazard.ros.core import split_parameters

    with pytest.raises(ConfigError, match=r"~: time_jump_reset: Input should be greater than 0"):
        split_parameters({"time_jump_reset": 0})
