"""Bias of the multibaseline sweep's sub-plane refinements against cached scenes' rendered depth (diagnostics).

For every sweep of a run of ``configs/bench/fused_multibaseline.yaml`` (or ``--config``) on cached
train scenes, the pixels the sweep accepted with an interior best plane are refined again by each
method of :func:`monohazard.cues.multibaseline_sweep.refine_subplane` (parabola, equiangular,
none) from the same cost volume, levelled like the cue does, and compared with the rendered
depth's world height. Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_subplane_bias.py --seeds 1062,1008 --out /tmp/subplane

Prints, per true-height band and range band, the count, the median and mean error (read minus
true, m), the spread (1.4826 MAD, m) and the median |error| / sigma_h (1 sigma ~ 0.67 if sigma_h
is a calibrated std) for each method, pooled over the scenes. ``--base-z`` compares the sweep's
base-frame z instead of the levelled height (separates the floor plane's tilt from the matching).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.bench.run import default_cache
from monohazard.config import load_config
from monohazard.fusion.runner import run_sequence
from monohazard.io.sequence import Sequence
from monohazard.sim.suites import SUITE_RENDER, cached_scene_dir
from tests.cues.diag_sweep_readings import captured_sweeps, true_work_points

METHODS = ("parabola", "equiangular", "none")
HBANDS = (
    ("floor |z|<2cm", -0.02, 0.02),
    ("below -0.4..-0.02", -0.4, -0.02),
    ("below < -0.4", -9.0, -0.4),
    ("low 0.02-0.4", 0.02, 0.4),
    ("tops 0.4-0.8", 0.4, 0.8),
)
RBANDS = (("r<2", 0.0, 2.0), ("2-3", 2.0, 3.0), ("3-4.5", 3.0, 4.5), ("r>4.5", 4.5, 99.0))


def _refine(vol: mbs.SweepVolume, heights: tuple[float, ...], c: float, cost_noise: float) -> dict[str, Any]:
    n_k = len(heights)
    kb = vol.best
    sel = vol.accepted & (kb > 0) & (kb < n_k - 1)
    r, col = np.nonzero(sel)
    k = kb[r, col]
    cost = vol.cost.astype(np.float64) * vol.unit
    cm, cb, cp = cost[k - 1, r, col], cost[k, r, col], cost[k + 1, r, col]
    q = 1.0 / (c - np.asarray(heights, np.float64))
    out = {}
    for m in METHODS:
        qs, sq = mbs.refine_subplane(cm, cb, cp, q[k - 1], q[k], q[k + 1], m, cost_noise)
        h = np.full(vol.height.shape, np.nan)
        s = np.full(vol.height.shape, np.nan)
        h[r, col] = c - 1.0 / qs
        s[r, col] = sq / qs**2
        out[m] = (replace(vol, height=h), s)
    return out


def run_scene(seed: int, config: Path, out: Path, level: bool = True) -> dict[str, list[np.ndarray]]:
    scene = cached_scene_dir("random", seed, default_cache(), **SUITE_RENDER.get("train", {}))
    seq = Sequence(scene)
    rows: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}

    def on_frame(pipe: Any, res: Any) -> None:
        if "vol" not in captured or seq.groundtruth is None:
            return
        vol, wc = captured.pop("vol"), captured.pop("camera")
        cue = next(cc for cc, _ in pipe.cues if cc.name == "multibaseline_sweep")
        truth = true_work_points(scene, seq, res.stamp, wc, vol.row0)
        if truth is None:
            return
        zt, rng = truth
        args = captured.pop("args")
        btc, heights, cfg = args[4], args[5], args[7]
        c = float(btc[2, 3])
        for m, (v, s) in _refine(vol, heights, c, cfg.cost_noise).items():
            lev = cue.level(v, res.odom_T_base)[0] if level else v
            ok = np.isfinite(lev.height) & np.isfinite(zt)
            rows[m].append(np.stack([lev.height[ok] - zt[ok], zt[ok], rng[ok], s[ok]], 1))

    with captured_sweeps() as captured:
        run_sequence(scene, load_config(config), out / f"{seed}", on_frame=on_frame)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=str, required=True)
    ap.add_argument("--config", type=Path, default=Path("configs/bench/fused_multibaseline.yaml"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_subplane_bias"))
    ap.add_argument("--base-z", action="store_true", help="compare base-frame z, not levelled heights")
    a = ap.parse_args()
    pooled: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
    for seed in (int(x) for x in a.seeds.split(",")):
        for m, r in run_scene(seed, a.config, a.out, level=not a.base_z).items():
            pooled[m].extend(r)
    tabs = {m: np.concatenate(v) if v else np.zeros((0, 4)) for m, v in pooled.items()}
    np.savez(a.out / "errors.npz", **tabs)  # type: ignore[arg-type]
    print(f"{'band':20s} {'range':6s} {'n':>7s} " + " ".join(f"{m[:5]:>5s} med/mean/spr/|e|/s" for m in METHODS))
    for hn, lo, hi in HBANDS:
        for rn, rlo, rhi in (("all", 0.0, 99.0), *RBANDS):
            line = ""
            for m in METHODS:
                t = tabs[m]
                sel = (t[:, 1] >= lo) & (t[:, 1] < hi) & (t[:, 2] >= rlo) & (t[:, 2] < rhi)
                e, s = t[sel, 0], t[sel, 3]
                if len(e) < 30:
                    line = ""
                    break
                med = np.median(e)
                spr = 1.4826 * np.median(np.abs(e - med))
                line += f" {med:+.3f} {e.mean():+.3f} {spr:.3f} {np.median(np.abs(e) / s):.2f}"
            if line:
                print(f"{hn:20s} {rn:6s} {int(sel.sum()):7d}{line}")


if __name__ == "__main__":
    main()
