"""Where the multibaseline sweep loses drop-off edge-band cells, by stage (diagnostics, not a test).

Runs a configuration (default ``fused_multibaseline``) on cached train scenes and, for every
sweep, compares the sweep's work-image pixels with the scene's rendered depth and poses. Run
(from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_dropoff_funnel.py --seeds 1000,1047 --out /tmp/funnel

Three runs per scene (``--modes``):

``measured``
    the cue unchanged; per edge-band cell of the scorer (docs/BENCHMARK.md) the first stage that
    loses it:

    (a) ``not looked at``: no region-of-interest pixel's true ray meets the cell (the true point, or
        for a pixel that sees below the floor, the stretch of its ray from its floor crossing to
        the true point, at most ``max_drop_segment``);
    (b) ``rejected``: pixels look at it, none is accepted (texture, cost, margin, uniqueness,
        sigma) or kept by the lip guard, and no edge-fill pixel covers it;
    (c) ``wrong height``: accepted pixels look at it, none reads below ``-floor_tolerance``;
    (d) ``not lethal``: a below-floor reading looks at it, the final map is not lethal there;
    ``found``: lethal in the final map.

    It also counts, over all pixels that look at an edge-band cell, the first sweep test each
    fails (pixel funnel).
``gt_accepted``
    the sweep's heights replaced by ground-truth heights at the pixels it accepted;
``gt_all``
    ground-truth heights at every region-of-interest pixel with depth;

the rest of the cue (lip guard, edge fill, filters, LLRs, grid) unchanged. ``measured`` ->
``gt_accepted`` is what wrong heights cost, ``gt_accepted`` -> ``gt_all`` what rejections cost,
``gt_all`` -> the oracle what the evidence path and coverage cost.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.bench.run import _config_path, score_run
from monohazard.bench.score import GroundTruth, sample_run_grid
from monohazard.config import load_config
from monohazard.io.sequence import Sequence
from tests.cues.diag_sweep_readings import processed_views, train_scene

#: the unpatched functions (a worker process runs several scenes: patches must not nest)
_ORIG_SWEEP = mbs.multibaseline_sweep
_ORIG_OBSERVE = mbs.MultiBaselineSweepCue.observe
_ORIG_EVIDENCE = mbs.MultiBaselineSweepCue._evidence

STAGES = ("not looked at", "rejected", "wrong height", "not lethal", "found")
PIXEL_TESTS = ("texture", "cost", "margin", "uniqueness", "end plane", "sigma", "lip guard", "accepted")


class _Probe:
    """State shared by the patched cue methods for one run."""

    def __init__(self, scene: Path, mode: str, gt: GroundTruth) -> None:
        self.scene = scene
        self.mode = mode
        self.gt = gt
        self.seq = Sequence(scene)
        self.stamp = 0.0
        self.grad_ok: NDArray[np.bool_] | None = None
        self.thr = 0.0
        band, _ = gt.edge_band()
        self.band = band
        shape = gt.codes.shape
        self.looked = np.zeros(shape, bool)
        self.looked_accepted = np.zeros(shape, bool)
        self.looked_below = np.zeros(shape, bool)
        self.pixels: Counter[str] = Counter()
        self.read_as: Counter[str] = Counter()

    def true_points(self, wc: Any, row0: int) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """World points (rows, w, 3) of the work region's pixels (NaN without depth), camera centre, rays."""
        p = self.scene / "depth" / f"{self.stamp:.6f}.png"
        gtp = self.seq.groundtruth
        assert gtp is not None
        world_T_cam = gtp.at([self.stamp])[0][0]
        shape = (wc.height - row0, wc.width)
        if not p.exists():
            return np.full((*shape, 3), np.nan), world_T_cam[:3, 3], np.zeros((*shape, 3))
        raw = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise SystemExit(f"{p}: not a readable depth image")
        d = raw.astype(np.float64) / self.seq.depth_scale
        # each work pixel takes the source pixel its centre falls in, u_s = floor((u + 0.5) sx), and that source
        # pixel's centre's ray in work coordinates, u = (u_s + 0.5) / sx - 0.5, as
        # tests/cues/diag_sweep_readings.true_work_points (cv2.resize's INTER_NEAREST takes floor(u sx) with the work
        # pixel's own ray: half a source pixel off, the floor 0.1-0.5 cm low at 1-4 m; BENCHMARKS.md "Floor bias at
        # range, session 8")
        sy, sx = d.shape[0] / wc.height, d.shape[1] / wc.width
        v_src = np.minimum(np.floor((np.arange(row0, wc.height) + 0.5) * sy).astype(np.intp), d.shape[0] - 1)
        u_src = np.minimum(np.floor((np.arange(wc.width) + 0.5) * sx).astype(np.intp), d.shape[1] - 1)
        d = d[np.ix_(v_src, u_src)]
        vs, us = np.meshgrid((v_src + 0.5) / sy - 0.5, (u_src + 0.5) / sx - 0.5, indexing="ij")
        rays = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], -1) @ world_T_cam[:3, :3].T
        X = world_T_cam[:3, 3] + rays * np.where(d > 0, d, np.nan)[..., None]
        return X, world_T_cam[:3, 3], rays

    def cells_of(self, xy: NDArray[np.float64]) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.bool_]]:
        res, (ox, oy) = self.gt.resolution, self.gt.origin_xy
        c = np.floor((xy[:, 0] - ox) / res).astype(np.intp)
        r = np.floor((xy[:, 1] - oy) / res).astype(np.intp)
        ok = (r >= 0) & (r < self.gt.codes.shape[0]) & (c >= 0) & (c < self.gt.codes.shape[1])
        return r, c, ok

    def segment_cells(
        self, X: NDArray[np.float64], C: NDArray[np.float64], rays: NDArray[np.float64], seg_max: float, rng: float
    ) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
        """Per pixel index (into X's flat pixels): GT cells its true ray meets (true point + missing floor)."""
        flat = X.reshape(-1, 3)
        Rf = rays.reshape(-1, 3)
        fin = np.isfinite(flat[:, 2])
        pix = [np.flatnonzero(fin)]
        pts = [flat[fin, :2]]
        low = np.flatnonzero(fin & (flat[:, 2] < -0.03))
        if low.size:
            s0 = -C[2] / Rf[low, 2]  # floor crossing of the ray
            x0 = C + s0[:, None] * Rf[low]
            dxy = flat[low, :2] - x0[:, :2]
            L = np.hypot(dxy[:, 0], dxy[:, 1])
            r0 = np.hypot(x0[:, 0] - C[0], x0[:, 1] - C[1])
            keep = r0 <= rng
            low, x0, dxy, L = low[keep], x0[keep], dxy[keep], L[keep]
            seg = np.minimum(L, seg_max)
            n = np.ceil(seg / 0.02).astype(np.intp) + 1
            idx = np.repeat(np.arange(low.size), n)
            k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
            t = (k / np.maximum(n[idx] - 1, 1)) * seg[idx] / np.maximum(L[idx], 1e-9)
            pix.append(low[idx])
            pts.append(x0[idx, :2] + t[:, None] * dxy[idx])
        P = np.concatenate(pix)
        r, c, ok = self.cells_of(np.concatenate(pts))
        return P[ok], r[ok] * self.gt.codes.shape[1] + c[ok]


def _run(scene: Path, config: str, mode: str, out: Path) -> dict[str, Any]:
    cv2.setNumThreads(1)
    gt = GroundTruth.load(scene)
    probe = _Probe(scene, mode, gt)
    orig_sweep, orig_observe, orig_evidence = _ORIG_SWEEP, _ORIG_OBSERVE, _ORIG_EVIDENCE

    def sweep(*args: Any, **kw: Any) -> mbs.SweepVolume:
        probe.grad_ok = args[1]
        return orig_sweep(*args, **kw)

    def observe(self: mbs.MultiBaselineSweepCue, ctx: Any) -> Any:
        probe.stamp = ctx.frame.stamp
        return orig_observe(self, ctx)

    def evidence(
        self: mbs.MultiBaselineSweepCue, vol: mbs.SweepVolume, window: Any, odom_T_base: Any, vol_above: Any = None
    ) -> Any:
        X, C, rays = probe.true_points(self.work, vol.row0)
        gtp = probe.seq.groundtruth
        assert gtp is not None
        world_T_base = gtp.at([probe.stamp])[0][0] @ np.linalg.inv(self.setup.base_T_cam)
        base_T_world = np.linalg.inv(world_T_base)
        # true base-frame z of each pixel's point (the sweep's raw height)
        z_true = X @ base_T_world[2, :3] + base_T_world[2, 3]
        if mode == "measured":
            _record(self, probe, vol, X, C, rays, odom_T_base)
        else:
            sel = vol.accepted if mode == "gt_accepted" else np.ones(vol.accepted.shape, bool)
            sel = sel & np.isfinite(z_true)
            h = np.where(sel, z_true, np.nan)
            sig = np.where(sel, 0.02, np.nan)
            planes = self._plane_heights
            best = np.where(sel, np.abs(np.nan_to_num(z_true)[..., None] - planes).argmin(-1), vol.best)
            vol = mbs.SweepVolume(vol.row0, h, sig, best, vol.cost, vol.unit, sel)
        return orig_evidence(self, vol, window, odom_T_base, vol_above)

    mbs.multibaseline_sweep = sweep  # type: ignore[assignment]
    mbs.MultiBaselineSweepCue.observe = observe  # type: ignore[method-assign]
    mbs.MultiBaselineSweepCue._evidence = evidence  # type: ignore[method-assign,assignment]
    state: dict[str, Any] = {}
    seq = probe.seq
    loaded = load_config(_config_path(config))
    views, on_frame = processed_views(gt, seq, loaded, state)

    run_dir = out / mode / scene.name
    run_dir.mkdir(parents=True, exist_ok=True)
    s, _info = score_run(scene, loaded, run_dir, on_frame=on_frame)
    final = np.load(run_dir / "final.npz")
    thr = float(np.log(0.8 / 0.2))
    lethal = sample_run_grid(
        gt,
        final["dropoff_logodds"] >= thr,
        float(final["resolution"]),
        tuple(final["origin_xy"]),
        state["world_T_odom"],
        False,
    ).astype(bool)
    dr = s.dropoff
    row: dict[str, Any] = {
        "scene": scene.name,
        "mode": mode,
        "positives": dr.positives,
        "recall": dr.recall,
        "precision": dr.precision,
        "lethal": dr.lethal,
    }
    if mode == "measured":
        pos = probe.band & views.seen
        stage = np.full(pos.shape, "", object)
        stage[pos & ~probe.looked] = STAGES[0]
        stage[pos & probe.looked & ~probe.looked_accepted] = STAGES[1]
        stage[pos & probe.looked_accepted & ~probe.looked_below] = STAGES[2]
        stage[pos & probe.looked_below & ~lethal] = STAGES[3]
        stage[pos & lethal] = STAGES[4]  # found wins (flow discontinuity or a neighbour's smoothing)
        row["stages"] = {k: int((stage == k).sum()) for k in STAGES}
        row["pixels"] = dict(probe.pixels)
        row["read_as"] = dict(probe.read_as)
        row["found_not_looked"] = int((pos & lethal & ~probe.looked_below).sum())
    return row


def _record(
    cue: mbs.MultiBaselineSweepCue,
    probe: _Probe,
    vol: mbs.SweepVolume,
    X: NDArray[np.float64],
    C: NDArray[np.float64],
    rays: NDArray[np.float64],
    odom_T_base: NDArray[np.float64],
) -> None:
    """Per-cell looked / accepted / below flags and the pixel funnel of one sweep."""
    ev = cue.cfg.evidence
    cfg = cue.cfg
    tau = ev.floor_tolerance
    pix, cell = probe.segment_cells(X, C, rays, ev.max_drop_segment, cue.setup.max_range)
    band_flat = probe.band.reshape(-1)
    on_band = band_flat[cell]
    pix, cell = pix[on_band], cell[on_band]
    looked = probe.looked.reshape(-1)
    looked[cell] = True
    levelled, _, _ = cue.level(vol, odom_T_base)
    fill, guarded = cue.fill_and_guard(levelled)
    h = guarded.height.reshape(-1)
    kept = np.isfinite(h)
    below = kept & (h < -tau)
    if fill is not None:
        fm = fill[0].reshape(-1)
        kept = kept | fm
        below = below | fm
    probe.looked_accepted.reshape(-1)[cell[kept[pix]]] = True
    probe.looked_below.reshape(-1)[cell[below[pix]]] = True
    # pixel funnel over the unique pixels that look at an edge-band cell
    up = np.unique(pix)
    n_k = vol.cost.shape[0]
    flat = vol.cost.reshape(n_k, -1).astype(np.float64) * vol.unit
    kb = vol.best.reshape(-1)[up]
    c1 = flat[kb, up]
    masked = flat[:, up].copy()
    for dk in (-1, 0, 1):
        masked[np.clip(kb + dk, 0, n_k - 1), np.arange(up.size)] = np.inf
    c2 = masked.min(axis=0)
    assert probe.grad_ok is not None
    tex = probe.grad_ok[vol.row0 :].reshape(-1)
    tex_all = tex
    thr = float(cfg.max_cost)
    if cfg.rel_cost > 0 and np.any(tex_all):
        c1_all = flat.min(axis=0)
        thr = min(thr, cfg.rel_cost * float(np.median(c1_all[tex_all])))
    acc = vol.accepted.reshape(-1)[up]
    lev = levelled.height.reshape(-1)[up]
    grd = guarded.height.reshape(-1)[up]
    fails = [
        ~tex[up],
        c1 > thr,
        (c2 - c1) < cfg.min_margin,
        c1 > cfg.uniqueness * c2,
        (kb == n_k - 1) | (kb == 0),
        ~acc,
        ~np.isfinite(grd),
    ]
    decided = np.zeros(up.size, bool)
    for name, f in zip(PIXEL_TESTS[:-1], fails, strict=True):
        m = f & ~decided
        probe.pixels[name] += int(m.sum())
        decided |= m
    probe.pixels["accepted"] += int((~decided).sum())
    zt = X.reshape(-1, 3)[up, 2]
    with np.errstate(invalid="ignore"):
        ok = ~decided
        probe.read_as["true below, read floor"] += int((ok & (zt < -tau) & (np.abs(grd) <= tau)).sum())
        probe.read_as["true below, read below"] += int((ok & (zt < -tau) & (grd < -tau)).sum())
        probe.read_as["true below, read above"] += int((ok & (zt < -tau) & (grd > tau)).sum())
        probe.read_as["true floor, read floor"] += int((ok & (np.abs(zt) <= tau) & (np.abs(grd) <= tau)).sum())
        probe.read_as["true floor, read below"] += int((ok & (np.abs(zt) <= tau) & (grd < -tau)).sum())
    del lev


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", required=True)
    ap.add_argument("--config", default="fused_multibaseline")
    ap.add_argument("--modes", default="measured,gt_accepted,gt_all")
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_dropoff_funnel"))
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    scenes = [train_scene(int(s)) for s in a.seeds.split(",")]
    modes = a.modes.split(",")
    with ProcessPoolExecutor(max_workers=a.jobs, mp_context=mp.get_context("spawn")) as pool:
        futs = [pool.submit(_run, sc, a.config, m, a.out) for sc in scenes for m in modes]
        rows = [f.result() for f in futs]
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "funnel.json").write_text(json.dumps(rows, indent=1))
    tot: dict[str, list[float]] = {}
    stages: Counter[str] = Counter()
    pixels: Counter[str] = Counter()
    read_as: Counter[str] = Counter()
    for r in rows:
        rc = r["recall"] if r["recall"] is not None else 0.0
        print(
            f"{r['scene'][:11]} {r['mode']:12s} pos {r['positives']:4d} R {rc:.2f} P {r['precision']} "
            + (" ".join(f"{k}={v}" for k, v in r.get("stages", {}).items()))
        )
        t = tot.setdefault(r["mode"], [0.0, 0.0])
        t[0] += rc * r["positives"]
        t[1] += r["positives"]
        stages.update(r.get("stages", {}))
        pixels.update(r.get("pixels", {}))
        read_as.update(r.get("read_as", {}))
    for m, (f, p) in tot.items():
        print(f"TOTAL {m:12s} recall {f / max(p, 1):.3f} ({int(f)}/{int(p)})")
    n = max(sum(stages.values()), 1)
    print("cell funnel (measured):", ", ".join(f"{k} {v} ({v / n:.2f})" for k, v in stages.items()))
    n = max(sum(pixels.values()), 1)
    print("pixel funnel (first failed test):", ", ".join(f"{k} {v} ({v / n:.2f})" for k, v in pixels.items()))
    print("accepted pixels:", dict(read_as))


if __name__ == "__main__":
    main()
