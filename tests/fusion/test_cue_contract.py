"""Cue contract v2 in the pipeline: typed products, named instances, per-frame health, failures."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pydantic import Field

from monohazard.config import LoadedConfig, load_config, parse_config
from monohazard.cues.base import Cue, CueConfig, CueObservation, FrameContext, HazardClass
from monohazard.cues.expected_flow import ExpectedFlowConfig
from monohazard.cues.registry import CueRegistry
from monohazard.errors import ConfigError
from monohazard.frame import Frame
from monohazard.fusion.pipeline import (
    GATE_FIRST_FRAME,
    GATE_NO_MOTION,
    GATE_ODOMETRY_INVALID,
    HazardPipeline,
)
from monohazard.fusion.runner import run_sequence
from monohazard.io.sequence import Sequence
from monohazard.odometry.base import MotionEstimate

REPO = Path(__file__).resolve().parents[2]


# ---------------------------------------------------------------- test cues
class ConstConfig(CueConfig):
    llr: float = Field(default=0.4, description="drop-off LLR written on the cells in front of the robot")
    fail_at: int = Field(default=-1, description="raise TypeError at this frame index (-1: never)")
    nan_at: int = Field(default=-1, description="return NaN evidence at this frame index")


class ConstCue(Cue[ConstConfig]):
    """Writes ``llr`` on the 1 m x 1 m square 2-3 m ahead of the robot; counts its calls."""

    name = "const_test"
    needs_motion = True

    def __init__(self, config: ConstConfig, setup: Any) -> None:
        super().__init__(config, setup)
        self.calls: list[int] = []
        self.gates: list[str | None] = []

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        self.calls.append(ctx.frame.index)
        self.gates.append(ctx.gated)
        if ctx.frame.index == self.config.fail_at:
            raise TypeError("boom")
        obs = CueObservation.empty(ctx.window)
        X, Y = ctx.window.centers()
        x0, y0 = ctx.odom_T_base[0, 3], ctx.odom_T_base[1, 3]
        m = (X - x0 >= 2.0) & (X - x0 < 3.0) & (np.abs(Y - y0) < 0.5)
        val = np.nan if ctx.frame.index == self.config.nan_at else self.config.llr
        obs.llr[HazardClass.DROPOFF][m] = val
        obs.observed[HazardClass.DROPOFF][m] = True
        return obs


@dataclass(frozen=True)
class Marker:
    frame_index: int


class ProducerCue(Cue[CueConfig]):
    name = "producer_test"
    produces = (Marker,)

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        ctx.products.publish(Marker(ctx.frame.index))
        return None


class ConsumerCue(Cue[CueConfig]):
    name = "consumer_test"
    consumes = (Marker,)

    def __init__(self, config: CueConfig, setup: Any) -> None:
        super().__init__(config, setup)
        self.seen: list[int | None] = []

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        m = ctx.products.get(Marker)
        self.seen.append(None if m is None else m.frame_index)
        return None


class SneakyCue(Cue[CueConfig]):
    name = "sneaky_test"

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        ctx.products.publish(Marker(ctx.frame.index))  # not declared in produces
        return None


def registry() -> CueRegistry:
    reg = CueRegistry()
    for cls in (ConstCue, ProducerCue, ConsumerCue, SneakyCue):
        reg.register(cls)
    return reg


def pipeline(seq: Path, cues: list[dict[str, Any]], reg: CueRegistry | None = None) -> HazardPipeline:
    s = Sequence(seq)
    cam, mnt = s.camera(), s.mounting()
    assert cam is not None and mnt is not None
    reg = reg or registry()
    return HazardPipeline(parse_config({"version": 1, "cues": cues}, "t.yaml", registry=reg), cam, mnt, registry=reg)


def frames(seq: Path, n: int = 12) -> list[Frame]:
    return list(Sequence(seq).frames(stop=n))


# ---------------------------------------------------------------- products and order
MOTION_CUES: list[dict[str, Any]] = [
    {"cue": "plane_sweep"},
    {"cue": "epipolar_depth", "weight": {"dropoff": 0.3, "overhang": 0.0}},
    {"cue": "expected_flow", "weight": {"dropoff": 0.3, "overhang": 0.0}},
    {"cue": "flow_discontinuity", "weight": {"dropoff": 0.5, "overhang": 1.0}},
]


def test_yaml_order_does_not_change_the_grids(synthetic_sequence: Path) -> None:
    fr = frames(synthetic_sequence, 8)
    grids = []
    for cues in (MOTION_CUES, MOTION_CUES[::-1]):
        pipe = pipeline(synthetic_sequence, cues)
        for f in fr:
            pipe.process(f)
        grids.append({h: pipe.grid.logodds[h].copy() for h in HazardClass})
        assert len(pipe.products.trackers) == 1  # epipolar_depth and expected_flow share one tracker
    for h in HazardClass:
        np.testing.assert_array_equal(grids[0][h], grids[1][h])


def test_each_tracker_request_gets_what_it_asked(synthetic_sequence: Path) -> None:
    """expected_flow asking for 40 tracks gets at most 40, whatever epipolar_depth asks and wherever it is listed."""
    few = ExpectedFlowConfig().tracker.model_copy(update={"max_tracks": 40}).model_dump()
    cues: list[dict[str, Any]] = [{"cue": "epipolar_depth"}, {"cue": "expected_flow", "params": {"tracker": few}}]
    for order in (cues, cues[::-1]):
        pipe = pipeline(synthetic_sequence, order)
        assert len(pipe.products.trackers) == 2
        ef = next(i.cue for i in pipe.instances if i.id == "expected_flow")
        for f in frames(synthetic_sequence, 3):
            pipe.process(f)
        tracks = pipe.products.build(frames(synthetic_sequence, 4)[3]).tracks(ef.config.tracker)
        assert 0 < len(tracks) <= 40


def test_producers_run_before_consumers_whatever_the_order(synthetic_sequence: Path) -> None:
    pipe = pipeline(synthetic_sequence, [{"cue": "consumer_test"}, {"cue": "producer_test"}])
    assert [i.id for i in pipe.instances] == ["producer_test", "consumer_test"]
    for f in frames(synthetic_sequence, 3):
        pipe.process(f)
    consumer = pipe.instances[1].cue
    assert isinstance(consumer, ConsumerCue)
    assert consumer.seen == [0, 1, 2]


def test_product_declarations_are_checked(synthetic_sequence: Path) -> None:
    with pytest.raises(ConfigError, match=r"t\.yaml: cue 'consumer_test' consumes Marker, which no enabled cue"):
        pipeline(synthetic_sequence, [{"cue": "consumer_test"}])
    with pytest.raises(ConfigError, match=r"cues 'a' and 'b' both produce Marker"):
        pipeline(synthetic_sequence, [{"id": "a", "cue": "producer_test"}, {"id": "b", "cue": "producer_test"}])
    pipe = pipeline(synthetic_sequence, [{"cue": "sneaky_test"}])
    res = pipe.process(frames(synthetic_sequence, 1)[0])
    assert "does not declare it in produces" in res.cues_failed["sneaky_test"]


# ---------------------------------------------------------------- named instances, effective params
def test_two_instances_of_one_cue(synthetic_sequence: Path) -> None:
    cues = [
        {"id": "near", "cue": "const_test", "params": {"llr": 0.2}},
        {"id": "far", "cue": "const_test", "params": {"llr": 0.5}},
    ]
    pipe = pipeline(synthetic_sequence, cues)
    assert sorted(i.id for i in pipe.instances) == ["far", "near"]
    by_id = {i.id: i.cue for i in pipe.instances}
    assert isinstance(by_id["near"], ConstCue) and isinstance(by_id["far"], ConstCue)
    assert (by_id["near"].config.llr, by_id["far"].config.llr) == (0.2, 0.5)
    res = [pipe.process(f) for f in frames(synthetic_sequence, 3)]
    assert res[-1].cues_run == ["far", "near"]
    assert "cue:near" in pipe.timer.ms_per_frame()


def test_instance_ids_and_the_deprecated_name() -> None:
    reg = registry()
    with pytest.raises(ConfigError, match=r"cues\[1\]\.id: 'x' is already the id of cues\[0\]"):
        parse_config({"version": 1, "cues": [{"id": "x", "cue": "const_test"}, {"id": "x", "cue": "const_test"}]},
                     "t.yaml", registry=reg)
    with pytest.raises(ConfigError, match=r"cues\[1\]\.id: 'const_test' is already the id of cues\[0\]"):
        parse_config({"version": 1, "cues": [{"cue": "const_test"}, {"cue": "const_test"}]}, "t.yaml", registry=reg)
    with pytest.raises(ConfigError, match=r"cues\[0\]: Value error, cue: field required"):
        parse_config({"version": 1, "cues": [{"id": "x"}]}, "t.yaml", registry=reg)
    with pytest.raises(ConfigError, match=r"give cue \('const_test'\) or the deprecated name"):
        parse_config({"version": 1, "cues": [{"cue": "const_test", "name": "producer_test"}]}, "t.yaml", registry=reg)
    with pytest.raises(ConfigError, match=r"cues\[0\]\.cue: unknown cue 'nope'"):
        parse_config({"version": 1, "cues": [{"cue": "nope"}]}, "t.yaml", registry=reg)
    with pytest.warns(FutureWarning, match=r"cues\[0\]\.name is deprecated, write 'cue: const_test'"):
        loaded = parse_config({"version": 1, "cues": [{"name": "const_test"}]}, "t.yaml", registry=reg)
    assert (loaded.config.cues[0].id, loaded.config.cues[0].cue) == ("const_test", "const_test")


def test_run_json_has_every_effective_parameter(synthetic_sequence: Path, tmp_path: Path) -> None:
    loaded = load_config(REPO / "configs" / "default.yaml")
    for entry, params in zip(loaded.config.cues, loaded.cue_configs, strict=True):
        assert entry.params == params.model_dump(mode="json")
        assert entry.params  # defaults are spelled out, never {}
    cfg = {"version": 1, "cues": [{"cue": "depth_oracle"}, {"id": "fd", "cue": "flow_discontinuity"}]}
    run_sequence(synthetic_sequence, parse_config(cfg, tmp_path / "c.yaml"), tmp_path / "out", max_frames=3)
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    cues = run["config"]["cues"]
    assert [c["id"] for c in cues] == ["depth_oracle", "fd"]
    assert cues[0]["params"]["stride"] == 6 and "evidence" in cues[0]["params"]
    # the recorded parameters reproduce the run: they validate to the same cue configs
    again = parse_config(run["config"], "run.json")
    assert again.cue_configs == parse_config(cfg, "c.yaml").cue_configs
    assert run["health"]["frames"] == 3 and run["health"]["unhealthy_frames"] == 0
    assert sum(run["health"]["odometry_sources"].values()) == 3 and "none" not in run["health"]["odometry_sources"]


# ---------------------------------------------------------------- per-frame health
class ScriptedOdometry:
    """Wraps the real chain; frames listed in ``none`` get no estimate, in ``invalid`` an invalid one."""

    def __init__(self, chain: Any, none: set[int], invalid: set[int]) -> None:
        self.chain, self.none, self.invalid = chain, none, invalid
        self.failures = chain.failures

    def reset(self) -> None:
        self.chain.reset()

    def update(self, frame: Frame) -> MotionEstimate | None:
        est = self.chain.update(frame)
        if frame.index in self.none:
            return None
        if frame.index in self.invalid and est is not None:
            return replace(est, valid=False)
        return est


def test_every_cue_is_called_every_frame_and_unvouched_poses_write_nothing(synthetic_sequence: Path) -> None:
    pipe = pipeline(synthetic_sequence, [{"cue": "const_test"}])
    pipe.odometry = ScriptedOdometry(pipe.odometry, none={4, 5}, invalid={8})  # type: ignore[assignment]
    cue = pipe.instances[0].cue
    assert isinstance(cue, ConstCue)
    results = []
    for f in frames(synthetic_sequence):
        before = pipe.grid.observed[HazardClass.DROPOFF].sum()
        res = pipe.process(f)
        results.append(res)
        if not res.pose_vouched:
            assert pipe.grid.observed[HazardClass.DROPOFF].sum() == before  # nothing written at a held pose
    assert cue.calls == list(range(12))  # called on every frame, gated or not
    assert results[0].cues_gated == {"const_test": GATE_FIRST_FRAME} and results[0].healthy
    assert results[4].cues_gated == {"const_test": GATE_NO_MOTION} and results[4].odometry_source is None
    assert results[8].cues_gated == {"const_test": GATE_ODOMETRY_INVALID}
    assert [r.healthy for r in results] == [i not in (4, 5, 8) for i in range(12)]
    assert results[3].cues_run == ["const_test"] and results[3].odometry_source is not None
    assert cue.gates[4] == GATE_NO_MOTION  # the cue is told, so it may skip its evidence
    h = pipe.health_summary()
    assert h["unhealthy_ranges"] == [[4, 5], [8, 8]] and h["pose_not_vouched"] == 3
    assert h["cue_gated"]["const_test"] == {GATE_FIRST_FRAME: 1, GATE_NO_MOTION: 2, GATE_ODOMETRY_INVALID: 1}


def test_a_late_odometry_start_defines_odom(synthetic_sequence: Path) -> None:
    """Frames before the chain's first estimate are gated; its first estimate is vouched for, without motion."""
    pipe = pipeline(synthetic_sequence, [{"cue": "const_test"}])
    chain = pipe.odometry

    class LateStart:
        failures = chain.failures

        def reset(self) -> None:
            chain.reset()

        def update(self, frame: Frame) -> MotionEstimate | None:
            return None if frame.index < 3 else chain.update(frame)

    pipe.odometry = LateStart()  # type: ignore[assignment]
    res = [pipe.process(f) for f in frames(synthetic_sequence, 5)]
    assert [r.cues_gated.get("const_test") for r in res] == [GATE_NO_MOTION] * 3 + [GATE_FIRST_FRAME, None]
    assert [r.pose_vouched for r in res] == [False, False, False, True, True]


def test_the_grid_is_told_which_frames_are_healthy(synthetic_sequence: Path) -> None:
    pipe = pipeline(synthetic_sequence, [{"cue": "const_test"}])
    pipe.odometry = ScriptedOdometry(pipe.odometry, none={2}, invalid=set())  # type: ignore[assignment]
    flags: list[tuple[int, bool]] = []
    integrate = pipe.grid.integrate

    def recording(h: HazardClass, llr: Any, observed: Any, healthy: bool = True) -> Any:
        flags.append((len(flags) // 2, healthy))
        return integrate(h, llr, observed, healthy=healthy)

    pipe.grid.integrate = recording  # type: ignore[method-assign]
    for f in frames(synthetic_sequence, 4):
        pipe.process(f)
    assert [ok for _, ok in flags] == [True, True, True, True, False, False, True, True]


def test_a_failing_cue_is_reported_and_the_run_goes_on(
    synthetic_sequence: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    reg = registry()
    cfg = {"version": 1, "cues": [{"id": "bad", "cue": "const_test", "params": {"fail_at": 3, "nan_at": 6}},
                                  {"id": "good", "cue": "const_test"}]}
    loaded: LoadedConfig = parse_config(cfg, tmp_path / "c.yaml", registry=reg)
    seen: list[Any] = []
    import monohazard.fusion.runner as runner

    orig = runner.HazardPipeline
    runner.HazardPipeline = lambda lo, cam, mnt: orig(lo, cam, mnt, registry=reg)  # type: ignore[assignment,misc]
    try:
        with caplog.at_level(logging.WARNING, logger="monohazard.fusion.pipeline"):
            summary = run_sequence(synthetic_sequence, loaded, tmp_path / "out",
                                   on_frame=lambda p, r: seen.append(r))
    finally:
        runner.HazardPipeline = orig  # type: ignore[misc]
    assert summary.frames == 12
    assert seen[3].cues_failed == {"bad": "TypeError: boom"} and seen[3].cues_run == ["good"]
    assert not seen[3].healthy
    assert "NaN or inf" in seen[6].cues_failed["bad"]
    assert "frame 3: cue 'bad' (const_test) failed" in caplog.text
    run = json.loads((tmp_path / "out" / "run.json").read_text())
    assert run["health"]["cue_failures"] == {"bad": 2}
    assert run["health"]["last_failure"]["bad"].startswith("frame 6: ValueError")
    assert run["health"]["unhealthy_ranges"] == [[3, 3], [6, 6]]
