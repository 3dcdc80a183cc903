"""Why drop-off edge-band cells with below-floor readings end not lethal (diagnostics, not a test).

Runs a configuration (default ``fused_multibaseline``) on cached train scenes and traces, per
odom cell of the multibaseline sweep's low (drop-off) height filter, every frame: the raw
readings that reach the cell (how many read below ``-floor_tolerance``, how many at floor
height), the merged measurement, the gate's verdict (empty / inlier / outlier), the filter
state after it, the drop-off LLR the ledger holds for the cell, and at the end the grid's
final drop-off log-odds. Every scorer edge-band cell (docs/BENCHMARK.md) that got at least one
below-floor reading and is not lethal at the end is assigned the first cause that explains it:

``never below``
    the filter mean never went below ``-floor_tolerance`` (below readings merged with floor
    readings of the same frame, or gated as outliers of a floor estimate);
``pulled back``
    the mean was below at some frame and is not at the end (later floor readings);
``llr small``
    the mean is below at the end but the LLR the ledger sent is under the lethal threshold
    (``confirm_count``, the variance, ``drop_llr_max``);
``grid``
    the ledger sent a lethal LLR but the grid's final log-odds is under the threshold (other
    cues' evidence, smoothing, decay, clamping, or the cell left the window);

Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_below_not_lethal.py --seeds 1050,1000 --out /tmp/below
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import cv2
import numpy as np

import monohazard.cues.multibaseline_sweep as mbs
import monohazard.grids.height_filter as hf
from monohazard.bench.run import _config_path, default_cache, score_run
from monohazard.bench.score import GroundTruth
from monohazard.config import load_config
from monohazard.cues.base import HazardClass
from monohazard.io.sequence import Sequence
from monohazard.sim.suites import SUITE_RENDER, cached_scene_dir
from tests.cues.diag_sweep_readings import processed_views

CAUSES = ("never below", "pulled back", "llr small", "grid", "lethal")
#: the unpatched methods (a worker process runs several scenes: patches must not nest)
_ORIG_UPDATE = hf.HeightFilter.update
_ORIG_LLR = mbs.MultiBaselineSweepCue._llr
_ORIG_EVIDENCE = mbs.MultiBaselineSweepCue._evidence


def _run(scene: Path, config: str, out: Path) -> dict[str, Any]:
    cv2.setNumThreads(1)
    gt = GroundTruth.load(scene)
    band, _ = gt.edge_band()
    seq = Sequence(scene)
    loaded = load_config(_config_path(config))
    tau = 0.06
    state: dict[str, Any] = {"frame": 0, "cue": None}
    # per absolute odom cell (i, j): list of per-frame records
    trace: dict[tuple[int, int], list[dict[str, Any]]] = defaultdict(list)

    def evidence(self: mbs.MultiBaselineSweepCue, vol: Any, window: Any, odom_T_base: Any) -> Any:
        nonlocal tau
        state["cue"] = self
        tau = self.cfg.evidence.floor_tolerance
        state["frame"] += 1
        return _ORIG_EVIDENCE(self, vol, window, odom_T_base)

    def update(self: hf.HeightFilter, flat: Any, z: Any, r: Any, *args: Any, **kw: Any) -> Any:
        cue = state["cue"]
        if cue is None or self is not cue.low or self.window is None:
            return _ORIG_UPDATE(self, flat, z, r, *args, **kw)
        w = self.window
        flat = np.asarray(flat, np.intp)
        z = np.asarray(z, np.float64)
        ok = np.isfinite(z)
        before_mu = self.mu.reshape(-1).copy()
        before_var = self.var.reshape(-1).copy()
        before_n = self.n.reshape(-1).copy()
        cells = _ORIG_UPDATE(self, flat, z, r, *args, **kw)
        n_cells = w.rows * w.cols
        nb = np.bincount(flat[ok & (z < -tau)], minlength=n_cells)
        nf = np.bincount(flat[ok & (np.abs(z) <= tau)], minlength=n_cells)
        cnt = np.bincount(flat[ok], minlength=n_cells)
        zs = np.bincount(flat[ok], weights=z[ok], minlength=n_cells)
        mu, var, n = self.mu.reshape(-1), self.var.reshape(-1), self.n.reshape(-1)
        for c in cells:
            key = (int(w.origin_i + c % w.cols), int(w.origin_j + c // w.cols))
            m0 = float(before_mu[c])
            verdict = "empty" if not np.isfinite(m0) else "inlier" if n[c] > before_n[c] else "outlier"
            rec = {
                "f": state["frame"],
                "nb": int(nb[c]),
                "nf": int(nf[c]),
                "zmean": float(zs[c] / max(cnt[c], 1)),
                "m0": m0,
                "v0": float(before_var[c]),
                "m1": float(mu[c]),
                "v1": float(var[c]),
                "n": int(n[c]),
                "verdict": verdict,
            }
            trace[key].append(rec)
        return cells

    def llr(self: mbs.MultiBaselineSweepCue, window: Any, cells: Any) -> Any:
        obs = _ORIG_LLR(self, window, cells)
        sent = self.ledger[HazardClass.DROPOFF].sent.reshape(-1)
        for c in cells:
            key = (int(window.origin_i + c % window.cols), int(window.origin_j + c // window.cols))
            tr = trace.get(key)
            if tr and tr[-1]["f"] == state["frame"]:
                tr[-1]["sent"] = float(sent[c])
        return obs

    hf.HeightFilter.update = update  # type: ignore[method-assign,assignment]
    mbs.MultiBaselineSweepCue._llr = llr  # type: ignore[method-assign]
    mbs.MultiBaselineSweepCue._evidence = evidence  # type: ignore[method-assign,assignment]
    views, on_frame = processed_views(gt, seq, loaded, state)

    run_dir = out / scene.name
    run_dir.mkdir(parents=True, exist_ok=True)
    s, _info = score_run(scene, loaded, run_dir, on_frame=on_frame)
    final = np.load(run_dir / "final.npz")
    thr = float(np.log(0.8 / 0.2))
    grid = final["dropoff_logodds"]
    res_o = float(final["resolution"])
    ox, oy = (float(v) for v in final["origin_xy"])
    wTo = state["world_T_odom"]
    pos = band & views.seen
    causes: Counter[str] = Counter()
    stats: Counter[str] = Counter()
    examples: list[dict[str, Any]] = []
    for (i, j), tr in trace.items():
        if not any(t["nb"] > 0 for t in tr):
            continue
        # odom centre -> world -> GT cell
        xo, yo = (i + 0.5) * res_o, (j + 0.5) * res_o
        xw = wTo[0, 0] * xo + wTo[0, 1] * yo + wTo[0, 3]
        yw = wTo[1, 0] * xo + wTo[1, 1] * yo + wTo[1, 3]
        gc = int(np.floor((xw - gt.origin_xy[0]) / gt.resolution))
        gr = int(np.floor((yw - gt.origin_xy[1]) / gt.resolution))
        if not (0 <= gr < pos.shape[0] and 0 <= gc < pos.shape[1] and pos[gr, gc]):
            continue
        col, row = int(np.floor((xo - ox) / res_o)), int(np.floor((yo - oy) / res_o))
        g = float(grid[row, col]) if 0 <= row < grid.shape[0] and 0 <= col < grid.shape[1] else float("nan")
        last = tr[-1]
        ever_below = any(t["m1"] < -tau for t in tr)
        sent = last.get("sent", 0.0)
        if g >= thr:
            cause = "lethal"
        elif not ever_below:
            cause = "never below"
        elif last["m1"] >= -tau:
            cause = "pulled back"
        elif sent < thr:
            cause = "llr small"
        else:
            cause = "grid"
        causes[cause] += 1
        for t in tr:
            mixed = t["nb"] > 0 and t["nf"] > 0
            stats[f"{cause}|frames"] += 1
            stats[f"{cause}|below_frames"] += t["nb"] > 0 and t["nf"] == 0
            stats[f"{cause}|floor_frames"] += t["nf"] > 0 and t["nb"] == 0
            stats[f"{cause}|mixed_frames"] += mixed
            stats[f"{cause}|below_outlier"] += t["nb"] > 0 and t["verdict"] == "outlier"
            stats[f"{cause}|below_inlier"] += t["nb"] > 0 and t["verdict"] == "inlier"
        first = next(k for k, t in enumerate(tr) if t["nb"] > 0)
        stats[f"{cause}|floor_first"] += any(t["nf"] > 0 for t in tr[: first + 1])
        stats[f"{cause}|cells"] += 1
        stats[f"{cause}|n={min(last['n'], 5)}"] += 1
        if len(tr) == 1:
            # a cell only one sweep ever reached: when in the run (share of the run's sweeps), how many readings
            stats[f"{cause}|single"] += 1
            stats[f"{cause}|single_late"] += tr[0]["f"] >= 0.8 * state["frame"]
            stats[f"{cause}|single_one_reading"] += tr[0]["nb"] + tr[0]["nf"] <= 2
        if sum(e["cause"] == cause for e in examples) < 4:
            examples.append({"cause": cause, "cell": [i, j], "grid": g, "trace": tr[-25:]})
    (run_dir / "below_trace.json").write_text(json.dumps({"causes": causes, "examples": examples}, indent=1))
    return {
        "scene": scene.name,
        "recall": s.dropoff.recall,
        "positives": s.dropoff.positives,
        "causes": dict(causes),
        "stats": dict(stats),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", required=True)
    ap.add_argument("--config", default="fused_multibaseline")
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_below_not_lethal"))
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    cache = default_cache()
    scenes = [cached_scene_dir("random", int(s), cache, **SUITE_RENDER.get("train", {})) for s in a.seeds.split(",")]
    with ProcessPoolExecutor(max_workers=a.jobs, mp_context=mp.get_context("spawn")) as pool:
        rows = [f.result() for f in [pool.submit(_run, sc, a.config, a.out) for sc in scenes]]
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "below.json").write_text(json.dumps(rows, indent=1))
    causes: Counter[str] = Counter()
    stats: Counter[str] = Counter()
    for r in rows:
        print(f"{r['scene'][:11]} R {r['recall']} causes {r['causes']}")
        causes.update(r["causes"])
        stats.update(r["stats"])
    n = max(sum(causes.values()), 1)
    total = ", ".join(f"{k} {v} ({v / n:.2f})" for k, v in causes.items())
    print("TOTAL (band cells with a below-floor reading):", total)
    for c in CAUSES:
        nc = max(stats.get(f"{c}|cells", 0), 1)
        fr = max(stats.get(f"{c}|frames", 0), 1)
        print(
            f"  {c:12s} cells {stats.get(f'{c}|cells', 0)}: floor reading at/before first below "
            f"{stats.get(f'{c}|floor_first', 0) / nc:.2f}; per frame-update: below-only "
            f"{stats.get(f'{c}|below_frames', 0) / fr:.2f} floor-only {stats.get(f'{c}|floor_frames', 0) / fr:.2f} "
            f"mixed {stats.get(f'{c}|mixed_frames', 0) / fr:.2f}; updates with below readings gated out "
            f"{stats.get(f'{c}|below_outlier', 0)} / fused {stats.get(f'{c}|below_inlier', 0)}; final n (1..5+) "
            + " ".join(str(stats.get(f"{c}|n={k}", 0)) for k in range(1, 6))
        )
        if stats.get(f"{c}|single", 0):
            print(
                f"    reached by one sweep only: {stats[f'{c}|single']}, of which in the run's last fifth "
                f"{stats.get(f'{c}|single_late', 0)}, with at most 2 readings {stats.get(f'{c}|single_one_reading', 0)}"
            )


if __name__ == "__main__":
    main()
