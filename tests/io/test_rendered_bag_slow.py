"""Slow: a MuJoCo-rendered scene through every bag kind with the default monocular cues."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

if importlib.util.find_spec("mujoco") is None:  # do not import it: the GL backend is chosen first
    pytest.skip("mujoco not installed", allow_module_level=True)

from monohazard.cli import main
from monohazard.config import default_config_path
from tests.io.bagwriter import write_bag
from tests.io.test_bag_round_trip import grids


@pytest.mark.slow
def test_rendered_scene_bags_equal_folder(tmp_path: Path) -> None:
    from monohazard.sim.render import render_sequence
    from monohazard.sim.scenes import make_scene

    seq = render_sequence(
        make_scene("demo", 0),
        tmp_path / "scene",
        n_frames=24,
        width=320,
        height=240,
        pitch_deg=8.0,
        texture_dir=tmp_path / "tex",
    )
    cfg = str(default_config_path())
    ref_out = tmp_path / "folder"
    assert main(["run", str(seq), "--out", str(ref_out), "--config", cfg, "--quiet", "--mcap"]) == 0
    ref = grids(ref_out / "hazards")
    assert np.count_nonzero(np.asarray(ref["/hazards/costmap"][-1][1].data) >= 0) > 1000
    for kind, odom in (("ros1", "topic"), ("db3", "tf"), ("mcap", "topic")):
        bag = write_bag(seq, tmp_path / ("s.bag" if kind == "ros1" else f"s_{kind}"), kind, odom=odom, depth=False)
        out = tmp_path / f"run_{kind}"
        assert main(["run", str(bag), "--out", str(out), "--config", cfg, "--quiet", "--mcap"]) == 0
        got = grids(out / "hazards")
        for topic, msgs in ref.items():
            assert len(got[topic]) == len(msgs) == 24
            for (_, a), (_, b) in zip(msgs, got[topic], strict=True):
                np.testing.assert_array_equal(a.data, b.data, err_msg=f"{kind} {topic}")
