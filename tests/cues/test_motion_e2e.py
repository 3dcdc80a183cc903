"""End to end on rendered images: textured floor with a 0.3 m step down, real KLT tracker, both cues."""

from __future__ import annotations

import time

import numpy as np

from monohazard.cues.base import HazardClass
from monohazard.cues.epipolar_depth import EpipolarDepthConfig, EpipolarDepthCue
from monohazard.cues.expected_flow import ExpectedFlowConfig, ExpectedFlowCue
from monohazard.cues.products import ProductBuilder
from monohazard.frame import Frame
from tests.cues.motion_synth import SETUP, WINDOW, cells_mask, context, make_texture, render_step, straight_poses

EDGE_X = 2.6


def test_step_down_on_rendered_images() -> None:
    rng = np.random.default_rng(20)
    tex = make_texture(rng)
    poses = straight_poses(36, 0.5 / 30)  # 0.5 m/s at 30 fps
    ef = ExpectedFlowCue(ExpectedFlowConfig(), SETUP)
    ep = EpipolarDepthCue(EpipolarDepthConfig(), SETUP)
    # the pipeline's shared products, built once per frame for both cues (one tracker: equal settings)
    builder = ProductBuilder.for_cues([ef, ep], SETUP.camera.width, SETUP.camera.height)
    assert len(builder.trackers) == 1
    acc = {name: {h: np.zeros(WINDOW.shape) for h in HazardClass} for name in ("ef", "ep")}
    times: dict[str, list[float]] = {"ef": [], "ep": []}
    for k in range(len(poses)):
        gray = render_step(tex, poses[k], EDGE_X, 0.3)
        ctx = context(k, poses, sigma_t=1e-3, sigma_r=2e-4)
        ctx.frame = Frame(index=k, stamp=k / 30.0, image=np.dstack([gray] * 3), gray=gray)
        ctx.products = builder.build(ctx.frame)
        for name, cue in (("ef", ef), ("ep", ep)):
            t0 = time.perf_counter()
            obs = cue.observe(ctx)
            times[name].append(time.perf_counter() - t0)
            if obs is not None:
                for h in HazardClass:
                    acc[name][h] += obs.llr[h]
    assert len(ctx.products.tracks(ef.config.tracker)) > 150  # the tracker keeps a few hundred tracks
    drop_cells = cells_mask(EDGE_X + 0.1, EDGE_X + 0.6, -0.6, 0.6)
    floor_cells = cells_mask(1.3, EDGE_X - 0.3, -0.6, 0.6)
    for name in ("ef", "ep"):
        D = acc[name][HazardClass.DROPOFF]
        d_obs = D[drop_cells][D[drop_cells] != 0]
        f_obs = D[floor_cells][D[floor_cells] != 0]
        assert len(d_obs) > 10 and len(f_obs) > 10, name
        assert np.mean(d_obs > 0) > 0.8, name
        assert np.mean(f_obs < 0) > 0.9, name
    print({k: f"{1000 * np.median(v[5:]):.2f} ms" for k, v in times.items()})
