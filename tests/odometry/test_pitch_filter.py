"""The running absolute-pitch estimate over anchor spans (``odometry.pitch_filter.AbsolutePitchFilter``,
``VisualOdometryConfig.anchor_pitch_filter``; BENCHMARKS.md "Visual odometry, session 8"): renewals refine the
absolute pitch instead of restarting it, and a span that disagrees corrects nothing."""

from __future__ import annotations

from types import SimpleNamespace
from typing import cast

import numpy as np
import pytest
from pydantic import ValidationError

from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.odometry.floor_motion import pitched_base_T_cam
from monohazard.odometry.pitch_filter import AbsolutePitchFilter
from monohazard.odometry.visual import VisualOdometry, VisualOdometryConfig
from monohazard.sim.floor_plane import FloorScene, unicycle_trajectory

PRIOR = 0.015  # rad: the seat's nod (anchor_pitch_sigma)
SPAN_NOISE = 0.003  # rad: one span's measurement error (2-5 mrad on train), shared by its fits


def _filter() -> AbsolutePitchFilter:
    return AbsolutePitchFilter(PRIOR, span_sigma=0.002, step_sigma=0.0005, gate=3.0, spread_max=3.0)


def _span(f: AbsolutePitchFilter, error: float, rng: np.random.Generator, n: int = 8) -> None:
    """One span's fits of a chain whose absolute pitch error is ``error`` (rad): a shared error SPAN_NOISE (the
    fits share the anchor's corners) and a small own error each, each fit claiming sigma SPAN_NOISE sqrt(n)."""
    shared = rng.normal(0.0, SPAN_NOISE)
    for _ in range(n):
        f.add(error + shared + rng.normal(0.0, 0.2 * SPAN_NOISE), SPAN_NOISE * np.sqrt(n))


def _drive(seed: int, spans: int, use_filter: bool) -> tuple[list[float], list[float]]:
    """Errors (rad) after each renewal, and the corrections, of a drive started off by a nod ~ N(0, PRIOR):
    with the filter, or restarting at each renewal (the span's offset applied whole, anchor_pitch_measured)."""
    rng = np.random.default_rng(seed)
    e = float(rng.normal(0.0, PRIOR))
    f = _filter()
    errors, corrections = [], []
    for _ in range(spans):
        _span(f, e, rng)
        if use_filter:
            c = f.renew().correction
        else:
            c = float(np.mean(f._d))
            f.discard_span()
        # the VO's pitch += c: the error (true - VO) falls by c; the renewal frame's relative pitch adds a little
        e = e - c + float(rng.normal(0.0, 0.0005))
        errors.append(e)
        corrections.append(c)
    return errors, corrections


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_renewals_refine_the_absolute_pitch(seed: int) -> None:
    """Over 40 drives per seed the filter's error after the 6th renewal is well under one span's noise, while
    restarting at each renewal keeps it at the span's noise; the corrections shrink as the estimate settles."""
    late_f, late_r, first, last = [], [], [], []
    for k in range(40):
        errs_f, corr_f = _drive(1000 * seed + k, 12, True)
        errs_r, _ = _drive(1000 * seed + k, 12, False)
        late_f += errs_f[6:]
        late_r += errs_r[6:]
        first.append(abs(corr_f[0]))
        last.append(abs(corr_f[-1]))
    rms_f = float(np.sqrt(np.mean(np.square(late_f))))
    rms_r = float(np.sqrt(np.mean(np.square(late_r))))
    assert rms_r > 0.8 * SPAN_NOISE
    assert rms_f < 0.6 * rms_r
    assert float(np.mean(last)) < 0.3 * float(np.mean(first))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_filter_sigma_tells_its_error(seed: int) -> None:
    """The reported sigma is neither far over- nor under-confident: mean normalised squared error within [0.2, 3]."""
    z2 = []
    for k in range(60):
        rng = np.random.default_rng(100 * seed + k)
        e = float(rng.normal(0.0, PRIOR))
        f = _filter()
        for _ in range(8):
            _span(f, e, rng)
            e -= f.renew().correction
            z2.append((e / f.sigma) ** 2)
    assert 0.2 < float(np.mean(z2)) < 3.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_span_far_from_the_estimate_is_rejected(seed: int) -> None:
    """Once settled, a span measuring 25 mrad (a raised platform in the floor band: 1013's fits were 20-100 mrad
    off) corrects nothing and leaves the estimate's variance as it was (plus the step); the next good span is
    accepted again."""
    rng = np.random.default_rng(seed)
    f = _filter()
    e = float(rng.normal(0.0, PRIOR))
    for _ in range(6):
        _span(f, e, rng)
        e -= f.renew().correction
    P = f.variance
    _span(f, e + 0.025, rng)
    up = f.renew()
    assert not up.accepted and up.correction == 0.0
    assert up.reason == "the span disagrees with the estimate"
    assert f.variance == pytest.approx(P + 0.0005**2)
    _span(f, e, rng)
    assert f.renew().accepted


def test_a_span_whose_fits_disagree_is_rejected() -> None:
    rng = np.random.default_rng(7)
    f = _filter()
    for k in range(8):
        # fits alternating +-10 mrad, each claiming 2 mrad: five sigmas apart
        f.add((-1) ** k * 0.010 + rng.normal(0.0, 0.0005), 0.002)
    up = f.renew()
    assert not up.accepted and up.correction == 0.0 and up.reason == "the span's fits disagree"


def test_a_weak_span_corrects_nothing_and_too_few_fits_neither() -> None:
    f = AbsolutePitchFilter(PRIOR, 0.002, 0.0005, 3.0, 3.0, max_span_sigma=0.008)
    for _ in range(3):
        f.add(0.02, 0.03)  # sigma 30 / sqrt(3) = 17 mrad > 8
    up = f.renew()
    assert not up.accepted and up.reason == "the span's measurement is too weak"
    f.add(0.005, 0.002)
    up = f.renew()
    assert not up.accepted and up.reason == "1 fits in the span"


def test_the_first_span_corrects_nearly_all_and_the_nod_measurement_pulls() -> None:
    f = _filter()
    for _ in range(5):
        f.add(0.010, 0.004)
    up = f.renew()
    # z = 10 mrad, R = max(4^2 / 5, 2^2) = 4 mrad^2 ; K = 225 / 229
    assert up.correction == pytest.approx(0.010 * 225 / 229, rel=1e-9)
    g = _filter()
    up = g.renew(nod_offset=0.006, nod_variance=0.004**2)  # no span fits: the nod measurement alone
    assert up.correction == pytest.approx(0.006 * 225 / (225 + 16), rel=1e-9)
    assert not up.accepted and g.variance < PRIOR**2


def test_inflate_and_reset() -> None:
    f = _filter()
    for _ in range(4):
        f.add(0.0, 0.002)
    f.renew()
    P = f.variance
    f.inflate(0.003)
    assert f.variance == pytest.approx(P + 0.003**2)
    f.inflate(1.0)
    assert f.variance == pytest.approx(PRIOR**2)  # capped at the prior
    f.renew()
    f.reset()
    assert f.sigma == pytest.approx(PRIOR)


def test_bad_parameters_and_the_option() -> None:
    with pytest.raises(ValueError, match="AbsolutePitchFilter: prior_sigma"):
        AbsolutePitchFilter(0.0, 0.002, 0.0005, 3.0, 3.0)
    with pytest.raises(ValidationError, match="anchor_pitch_filter needs anchor_pitch_measured"):
        VisualOdometryConfig(anchor_pitch_filter=True)
    c = VisualOdometryConfig()
    assert not c.anchor_pitch_filter
    assert VisualOdometryConfig(anchor_pitch_measured=True, anchor_pitch_filter=True).anchor_pitch_filter


@pytest.mark.slow
def test_the_vo_with_the_filter_converges_on_a_nod_that_starts_at_its_peak(
    rig: tuple[PinholeCamera, Mounting], floor_scene: FloorScene
) -> None:
    """A camera nodding 12 mrad at 1.1 Hz that starts at its peak (as train's do: the first frame +1 to +15 mrad):
    the default VO starts at the mounting's pitch and its anchors carry the start error; with anchor_pitch_filter the
    absolute pitch error of the last second is smaller, the filter's sigma falls from its prior, and the renewals
    report their span's measurement."""
    camera, mounting = rig
    stamps, poses = unicycle_trajectory(90, 30.0, seed=5, speed=0.7, turn=0.2)
    nod = 0.012 * np.cos(2 * np.pi * 1.1 * stamps)
    frames = []
    for k, (t, W, p) in enumerate(zip(stamps, poses, nod, strict=True)):
        pitched = SimpleNamespace(base_T_cam=pitched_base_T_cam(mounting.base_T_cam, float(p)))
        g = floor_scene.render(camera, cast(Mounting, pitched), W)  # (render reads only base_T_cam)
        frames.append(Frame(index=k, stamp=float(t), image=np.dstack([g] * 3), gray=g))

    def late_error(config: VisualOdometryConfig) -> tuple[float, list[dict[str, float]]]:
        vo = VisualOdometry(config, camera, mounting)
        ests = [vo.update(f) for f in frames]
        # VO pitch - true pitch (rad) over the vouched frames of the last second
        e = [np.radians(x.info["pitch_deg"]) - nod[k] for k, x in enumerate(ests) if k >= 60 and x.valid]
        assert len(e) > 15
        return float(np.sqrt(np.mean(np.square(e)))), [x.info for x in ests]

    default_rms, _ = late_error(VisualOdometryConfig())
    filt_rms, infos = late_error(
        VisualOdometryConfig(anchor_pitch_measured=True, anchor_pitch_repose=True, anchor_pitch_filter=True)
    )
    # (measured: 10.6 against 1.6 mrad)
    assert filt_rms < 0.7 * default_rms
    sig = [i["pitch_abs_sigma_mrad"] for i in infos if "pitch_abs_sigma_mrad" in i]
    assert sig[0] == pytest.approx(15.0, abs=0.5) and sig[-1] < 8.0
    assert any("pitch_span_offset_mrad" in i for i in infos)
