"""Score configurations on chosen cached train scenes (by seed) and split false alarms by class.

``monohazard bench --max-scenes N`` takes the first N scenes of a split; tuning a factor needs the
scenes that have it. Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/bench_dropoff_subset.py --seeds 1005,1006 \
        --configs fused_multibaseline /tmp/variant.yaml --out /tmp/subset

Scenes must already be rendered in the cache (``monohazard bench --suite train`` renders them);
the scoring is the benchmark's own (``monohazard.bench.run``), and a rerun reuses a scene's
score only if the configuration's text is unchanged (not the code: use a new ``--out`` after a
code change). Prints per scene and pooled drop-off recall / precision (pooled like
``ConfigResult.micro``) and the false alarms of the hazard-free scenes, split into drop-off and
overhang (the benchmark's figure counts either).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from monohazard.bench.run import _config_path, _score_scene, default_cache
from monohazard.errors import ConfigError
from monohazard.sim.suites import SUITE_RENDER, cached_scene_dir


def false_alarm_cells(run_dir: Path, threshold: float) -> tuple[int, int]:
    """Cells of a hazard-free scene's evaluated set at or above the lethal log-odds, (drop-off, overhang)."""
    z = np.load(run_dir / "cells.npz")
    return int((z["dropoff_L"] >= threshold).sum()), int((z["overhang_L"] >= threshold).sum())


def parse_and_score(description: str, tool: str) -> tuple[argparse.Namespace, list[Path], list[list[Any]], float]:
    """The drivers' shared part: parse ``--seeds/--configs/--out/--jobs/--lethal-probability``, find each seed's
    train render, score every configuration on it; returns (args, scene dirs, per-scene rows, lethal log-odds)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument(
        "--seeds", required=True, help="comma-separated train seeds or kind:seed (standard scenes), e.g. 1005,cafe:1"
    )
    ap.add_argument("--configs", nargs="+", required=True, help="names in configs/bench/ or .yaml paths")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--lethal-probability", type=float, default=0.8)
    a = ap.parse_args()
    cache = default_cache()
    dirs = []
    for s in a.seeds.split(","):
        # the train suite's own render (a same-seed frame-rate variant is another folder)
        try:
            kind, _, seed = s.rpartition(":")
            dirs.append(cached_scene_dir(kind or "random", int(seed), cache, **SUITE_RENDER.get("train", {})))
        except ConfigError as exc:
            raise SystemExit(f"{tool}: {exc}") from exc
    cfgs = [(Path(c).stem, str(_config_path(c))) for c in a.configs]
    thr = float(np.log(a.lethal_probability / (1 - a.lethal_probability)))
    with ProcessPoolExecutor(max_workers=a.jobs, mp_context=mp.get_context("spawn")) as pool:
        futs = [pool.submit(_score_scene, d, d.name, cfgs, a.out, 1) for d in dirs]
        rows = [f.result() for f in futs]
    return a, dirs, rows, thr


def main() -> None:
    a, dirs, rows, thr = parse_and_score(__doc__.splitlines()[0], "bench_dropoff_subset")
    tot: dict[str, np.ndarray] = {}
    for d, per in zip(dirs, rows, strict=True):
        for name, s, _info in per:
            if isinstance(s, str):
                print(f"{name:28s} {d.name[:11]} error: {s}")
                continue
            dr = s.dropoff
            t = tot.setdefault(name, np.zeros(7))
            t[:4] += [(dr.recall or 0.0) * dr.positives, dr.positives, (dr.precision or 0.0) * dr.lethal, dr.lethal]
            fa = "-"
            if s.false_alarm_rate is not None and s.free_observed:
                fd, fo = false_alarm_cells(a.out / name / d.name, thr)
                t[4:] += [fd, fo, s.free_observed]
                fa = f"drop {100 * fd / s.free_observed:.2f} % over {100 * fo / s.free_observed:.2f} %"
            r = "-" if dr.recall is None else f"{dr.recall:.2f}"
            p = "-" if dr.precision is None else f"{dr.precision:.2f}"
            print(f"{name:28s} {d.name[:11]} drop R {r} P {p} (pos {dr.positives}, lethal {dr.lethal}) FA {fa}")
    summary = {}
    for name, t in tot.items():
        r, p = t[0] / max(t[1], 1), t[2] / max(t[3], 1)
        fd, fo = 100 * t[4] / max(t[6], 1), 100 * t[5] / max(t[6], 1)
        summary[name] = {"drop_R": r, "drop_P": p, "drop_FA_pct": fd, "over_FA_pct": fo}
        print(f"TOTAL {name:28s} drop R {r:.3f} P {p:.3f}  false alarms: drop-off {fd:.2f} %, overhang {fo:.2f} %")
    (a.out / "subset_summary.json").write_text(json.dumps({"seeds": a.seeds, "summary": summary}, indent=1))


if __name__ == "__main__":
    main()
