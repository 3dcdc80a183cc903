"""Tests of the flow-discontinuity cue on synthetic flow fields and rendered planar scenes."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.cues.base import CueObservation, FrameContext, HazardClass
from monohazard.cues.flow_discontinuity import (
    FlowDiscontinuityConfig,
    FlowDiscontinuityCue,
    filter_chain,
    log_edges,
)
from monohazard.cues.registry import CueRegistry
from tests.cues.synth import HPlane, Scene, VPlane, default_rig, frame_pair_context

DROP = Scene(hplanes=[HPlane(0.0, x1=2.5), HPlane(-0.6, x0=2.5, texture_seed=3)], vplanes=[VPlane(6.0)])
TABLE = Scene(
    hplanes=[HPlane(0.75, x0=1.8, x1=2.6, y0=-0.6, y1=0.6, texture_seed=7), HPlane(0.0)], vplanes=[VPlane(6.0)]
)
FLOOR = Scene(hplanes=[HPlane(0.0)], vplanes=[VPlane(6.0)])


def _first_frame(ctx: FrameContext) -> FrameContext:
    assert ctx.prev_frame is not None
    return FrameContext(
        frame=ctx.prev_frame, prev_frame=None, motion=None, window=ctx.window, odom_T_base=ctx.odom_T_base
    )


def test_step_edge_in_flow_magnitude_found_at_the_step() -> None:
    rng = np.random.default_rng(0)
    h, w, v_step = 120, 160, 57
    field = np.where(np.arange(h)[:, None] < v_step, 0.5, 1.5) * np.ones((h, w))
    field = (field + rng.normal(0, 0.02, field.shape)).astype(np.float32)
    smooth, log = filter_chain(field, 10, 2.0, 2.0)
    local = cv2.GaussianBlur(smooth, (0, 0), 4.0)
    e = log_edges(log, local + 0.3, 2.0, 2.0)  # scale = local mean + the cue's noise floor
    rows = np.argmax(e[:, 20:-20], axis=0)
    assert np.all(np.abs(rows - (v_step - 0.5)) <= 1.5)
    # relative step = 1.0 / (mean(0.5, 1.5) + 0.3) = 0.77: the strength is calibrated to it within 30%
    assert 0.54 < float(np.median(e[:, 20:-20].max(axis=0))) < 1.0
    # and nothing above the default threshold away from the step
    thr = FlowDiscontinuityConfig().edge_threshold
    assert float(e[: v_step - 8].max()) < thr
    assert float(e[v_step + 8 :].max()) < thr


def _island_images() -> tuple[np.ndarray, np.ndarray]:
    """Textured image with featureless patches, shifted 8 px (2 work px) between frames."""
    rng = np.random.default_rng(3)
    tex = cv2.GaussianBlur((rng.random((480, 700)) * 255).astype(np.float32), (0, 0), 3.0)
    tex = (tex - tex.min()) / (tex.max() - tex.min()) * 200 + 30
    tex[120:300, 200:420] = 128.0  # featureless patch
    tex[300:440, 480:640] = 128.0
    a = tex[:, 8:648]
    b = tex[:, 0:640]
    noise = [rng.normal(0, 1.5, a.shape) for _ in range(2)]
    prev = np.clip(a + noise[0], 0, 255).astype(np.uint8)
    curr = np.clip(b + noise[1], 0, 255).astype(np.uint8)
    return prev, curr


@pytest.mark.parametrize(("paper", "expect_edges"), [(True, True), (False, False)])
def test_feature_islands(paper: bool, expect_edges: bool) -> None:
    prev, curr = _island_images()
    _, setup = frame_pair_context(FLOOR)
    if paper:
        cfg = FlowDiscontinuityConfig(
            spreading="nearest", confidence_mask=False, use_motion=False, min_texture=0, lk_min_eig=0
        )
    else:
        cfg = FlowDiscontinuityConfig(use_motion=False)
    cue = FlowDiscontinuityCue(cfg, setup)
    small_c, small_p = cue._small(curr), cue._small(prev)
    flow, conf = cue.grid_flow(small_c, small_p)
    ev = cue.evidence_from_flow(flow, conf, None)
    assert ev is not None
    # first patch in work pixels (scale 1/4): rows 30..75, cols 50..105; its border +- 8 px
    border = np.zeros(ev.strength.shape, bool)
    border[22:84, 42:114] = True
    n_edges = int((ev.strength[border] > cfg.edge_threshold).sum())
    if expect_edges:
        assert n_edges > 20
    else:
        assert n_edges == 0


@pytest.mark.parametrize("use_motion", [False, True])
def test_dropoff_labelled_at_the_ledge(use_motion: bool) -> None:
    ctx, setup = frame_pair_context(DROP, with_motion=use_motion)
    cue = FlowDiscontinuityCue(FlowDiscontinuityConfig(), setup)
    assert cue.observe(_first_frame(ctx)) is None
    obs = cue.observe(ctx)
    assert obs is not None
    d = obs.llr[HazardClass.DROPOFF]
    xc, yc = ctx.window.centers()
    hit = d > 0.3
    assert hit.sum() >= 5
    # the ledge is at odom x = 2.5; hazard cells within 0.4 m of it, in front of the camera
    assert np.all(np.abs(xc[hit] - 2.5) < 0.6)
    assert np.median(np.abs(xc[hit] - 2.5)) < 0.3
    # no overhang evidence from a ledge
    assert float(obs.llr[HazardClass.OVERHANG].max()) < 0.2
    # floor in front of the ledge: evidence against a drop-off
    near = (xc > 1.0) & (xc < 1.8) & (np.abs(yc) < 0.3)
    assert float(d[near].mean()) < 0.0


def test_table_labelled_overhang_with_motion() -> None:
    ctx, setup = frame_pair_context(TABLE)
    cue = FlowDiscontinuityCue(FlowDiscontinuityConfig(), setup)
    obs = cue.observe(ctx)
    assert obs is not None
    o = obs.llr[HazardClass.OVERHANG]
    xc, _yc = ctx.window.centers()
    hit = o > 0.2
    assert hit.sum() >= 3
    assert np.all((xc[hit] > 1.6) & (xc[hit] < 3.3))
    assert float(obs.llr[HazardClass.DROPOFF].max()) < 0.3


def test_floor_only_gives_no_hazard() -> None:
    for with_motion in (False, True):
        ctx, setup = frame_pair_context(FLOOR, with_motion=with_motion)
        obs = FlowDiscontinuityCue(FlowDiscontinuityConfig(), setup).observe(ctx)
        assert obs is not None
        assert float(obs.llr[HazardClass.DROPOFF].max()) < 0.3
        assert float(obs.llr[HazardClass.OVERHANG].max()) < 0.3


@pytest.mark.parametrize("method", ["lk", "dis"])
def test_observe_shapes(method: str) -> None:
    ctx, setup = frame_pair_context(DROP)
    cue = FlowDiscontinuityCue(FlowDiscontinuityConfig(flow_method=method), setup)  # type: ignore[arg-type]
    obs = cue.observe(ctx)
    assert isinstance(obs, CueObservation)
    for hc in (HazardClass.DROPOFF, HazardClass.OVERHANG):
        assert obs.llr[hc].shape == ctx.window.shape
        assert obs.llr[hc].dtype == np.float32
        assert obs.observed[hc].dtype == np.bool_
        assert obs.image_llr[hc].shape == (120, 160)
        assert np.all(np.isfinite(obs.llr[hc]))
    assert obs.observed[HazardClass.DROPOFF].any()


def test_config_errors() -> None:
    with pytest.raises(ValidationError, match="work_width"):
        FlowDiscontinuityConfig(work_width=8)
    with pytest.raises(ValidationError, match="extra"):
        FlowDiscontinuityConfig(median=10)  # type: ignore[call-arg]
    with pytest.raises(ValidationError, match="corners"):
        FlowDiscontinuityConfig(flow_method="dis", features="corners")
    with pytest.raises(ValidationError, match="spreading"):
        FlowDiscontinuityConfig(spreading="bilinear")  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="FlowDiscontinuityConfig"):
        from monohazard.cues.box_model import BoxModelConfig

        FlowDiscontinuityCue(BoxModelConfig(), frame_pair_context(FLOOR)[1])


def test_registered() -> None:
    reg = CueRegistry()
    reg.load_builtins()
    assert reg.get("flow_discontinuity") is FlowDiscontinuityCue
    cam, _ = default_rig()
    assert cam.width == 640


def test_dropoff_evidence_behind_the_lip_or_before_it() -> None:
    ctx, setup = frame_pair_context(DROP, with_motion=True)
    xs = {}
    for side in ("far", "near"):
        cue = FlowDiscontinuityCue(FlowDiscontinuityConfig(drop_side=side), setup)  # type: ignore[arg-type]
        obs = cue.observe(ctx)
        assert obs is not None
        d = obs.llr[HazardClass.DROPOFF]
        xc, _ = ctx.window.centers()
        xs[side] = float(np.median(xc[d > 0.3]))
    # the ledge is at x = 2.5: far-side evidence covers the lip and the drop behind it,
    # near-side evidence the last visible floor in front of it
    assert xs["far"] > 2.45
    assert xs["near"] < 2.5
    assert xs["far"] > xs["near"] + 0.1


def test_every_n_frames_keeps_every_nth_pair_and_says_nothing_between() -> None:
    """every_n_frames 2: pairs 2 and 4 give exactly the every-frame cue's observation, pairs 1 and 3 None."""
    ctx, setup = frame_pair_context(DROP)
    every = FlowDiscontinuityCue(FlowDiscontinuityConfig(), setup)
    second = FlowDiscontinuityCue(FlowDiscontinuityConfig(every_n_frames=2), setup)
    kept = 0
    for pair in range(1, 5):
        a, b = every.observe(ctx), second.observe(ctx)
        assert a is not None
        if pair % 2:
            assert b is None
            continue
        assert b is not None
        for hz in (HazardClass.DROPOFF, HazardClass.OVERHANG):
            np.testing.assert_array_equal(a.llr[hz], b.llr[hz])
            np.testing.assert_array_equal(a.observed[hz], b.observed[hz])
        kept += int(np.any(b.observed[HazardClass.DROPOFF]))
    assert kept == 2
    # a reset starts the count again: the first pair after it says nothing
    second.reset()
    assert second.observe(ctx) is None
    with pytest.raises(ValidationError, match="every_n_frames"):
        FlowDiscontinuityConfig(every_n_frames=0)
