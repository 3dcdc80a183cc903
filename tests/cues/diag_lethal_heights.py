"""What the sweep's low (drop-off) filters hold under a run's lethal drop-off cells (diagnostics, not a test).

Runs a configuration (default ``configs/bench/fused_multibaseline.yaml``) on one cached train scene
and, at the end, reads the sweep cue's low height filter under every lethal drop-off cell of the
grid: a histogram of the filter means (m, levelled: floor at 0) and of the fused-update and seen
counts. In a hazard-free room every such cell is a false alarm (or lies outside the room); deep
means (< -0.6 m) point at wrong deep-plane matches, shallow ones (-0.06..-0.2 m) at floor or ramp
heights read a little low. Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_lethal_heights.py --seed 1019
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

from monohazard.bench.run import default_cache
from monohazard.config import load_config
from monohazard.cues.base import HazardClass
from monohazard.fusion.runner import run_sequence
from monohazard.sim.suites import SUITE_RENDER, cached_scene_dir

BINS = (-9.0, -0.6, -0.3, -0.2, -0.12, -0.06, 0.06, 9.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--config", type=Path, default=Path("configs/bench/fused_multibaseline.yaml"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_lethal_heights"))
    a = ap.parse_args()
    scene = cached_scene_dir("random", a.seed, default_cache(), **SUITE_RENDER.get("train", {}))
    state: dict[str, Any] = {}

    def on_frame(pipe: Any, _res: Any) -> None:
        state["pipe"] = pipe

    run_sequence(scene, load_config(a.config), a.out, on_frame=on_frame)
    pipe = state["pipe"]
    cue = next(c for c, _ in pipe.cues if c.name == "multibaseline_sweep")
    grid = pipe.grid
    lethal = grid.logodds[HazardClass.DROPOFF] >= grid.params.lethal_logodds
    cue.low.align(grid.window)
    mu, n, seen = cue.low.mu[lethal], cue.low.n[lethal], cue.low.seen[lethal]
    hist, _ = np.histogram(mu[np.isfinite(mu)], bins=BINS)
    print(f"{scene.name}: {int(lethal.sum())} lethal drop-off cells, {int(np.isfinite(mu).sum())} with a low estimate")
    ranges = zip(BINS[:-1], BINS[1:], hist.tolist(), strict=True)
    print("  low filter mean (m):", ", ".join(f"[{lo:+.2f}, {hi:+.2f}) {k}" for lo, hi, k in ranges))
    print("  fused updates 0..>=10:", np.bincount(np.minimum(n, 10), minlength=11).tolist())
    print("  frames seen 0..>=10:  ", np.bincount(np.minimum(seen, 10), minlength=11).tolist())


if __name__ == "__main__":
    main()
