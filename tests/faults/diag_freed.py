"""Which clean lethal drop-off cells a fault frees, where they lie, what evidence made them (diagnostics, not a test).

Renders the fault scene (the ledge, frames 60-99, 160x120; tests/faults/scene.py), runs it clean and
with each chosen fault (``monohazard run``, optionally with ``--config``), and prints per fault the
counts of ``tests.faults.scene.compare`` and, per freed cell, its odom position, its signed distance
to the ledge's drop edge in the world (> 0: on the robot's side, the upper floor; < 0: past the edge)
and the clean / fault log-odds. With ``--trace`` it reruns both and prints every frame in which a
cue sent the first freed cell a non-negligible drop-off LLR (the cue's id, the LLR). A freed cell
well before the edge is a false alarm of the clean run that the faulty run did not make.

Run (from the repository root)::

    MUJOCO_GL=egl PYTHONPATH=. python3 tests/faults/diag_freed.py --faults dark_frames,exposure_jumps --trace
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from monohazard.cues.base import HazardClass
from monohazard.fusion import pipeline as pl
from tests.faults.faults import COMPLETING
from tests.faults.scene import (
    compare,
    copy_sequence,
    edge_distance,
    published_dropoff_cost,
    render_ledge,
    run,
    trim,
    world_T_odom,
)

#: the cue LLRs of the traced cell, (frame index, cue id, llr), filled while tracing
_TRACE: list[tuple[int, str, float]] = []
_ORIG_OBSERVE = pl.HazardPipeline._observe


def freed_cells(seq: Path, clean_out: Path, fault_out: Path) -> list[dict[str, float]]:
    """The clean lethal cells that are free (cost 0) in the faulty run, same odom frame assumed
    (the faults here keep the first frame)."""
    clean, fault = np.load(clean_out / "final.npz"), np.load(fault_out / "final.npz")
    lp = float(clean["lethal_probability"])
    res = float(clean["resolution"])
    r, c = np.nonzero(clean["dropoff_logodds"] >= np.log(lp / (1 - lp)))
    ox, oy = clean["origin_xy"]
    x, y = ox + (c + 0.5) * res, oy + (r + 0.5) * res
    cost = published_dropoff_cost(fault)
    fx, fy = fault["origin_xy"]
    fr, fc = np.floor((y - fy) / res).astype(int), np.floor((x - fx) / res).astype(int)
    inside = (fr >= 0) & (fr < cost.shape[0]) & (fc >= 0) & (fc < cost.shape[1])
    free = np.flatnonzero(inside & (cost[np.clip(fr, 0, cost.shape[0] - 1), np.clip(fc, 0, cost.shape[1] - 1)] == 0))
    w = world_T_odom(seq, clean_out)
    xy_w = (np.column_stack([x[free], y[free]]) @ w[:2, :2].T) + w[:2, 3]
    dist = edge_distance(xy_w)
    return [
        {
            "x": float(x[i]),
            "y": float(y[i]),
            "edge_distance": float(dist[k]),
            "clean": float(clean["dropoff_logodds"][r[i], c[i]]),
            "fault": float(fault["dropoff_logodds"][fr[i], fc[i]]),
        }
        for k, i in enumerate(free)
    ]


def _traced_run(seq: Path, out: Path, xy: tuple[float, float], config: Path | None) -> list[tuple[int, str, float]]:
    """Run once, recording every cue's drop-off LLR at the odom point ``xy``."""

    def observe(self: pl.HazardPipeline, inst: Any, ctx: Any, res: Any, pe: str | None) -> Any:
        obs = _ORIG_OBSERVE(self, inst, ctx, res, pe)
        if obs is not None and HazardClass.DROPOFF in obs.llr:
            rr, cc, ok = ctx.window.cell_of(np.array([xy]))
            if ok[0] and obs.observed[HazardClass.DROPOFF][rr[0], cc[0]]:
                v = float(obs.llr[HazardClass.DROPOFF][rr[0], cc[0]])
                if abs(v) > 0.01:
                    _TRACE.append((ctx.frame.index, inst.id, v))
        return obs

    _TRACE.clear()
    pl.HazardPipeline._observe = observe  # type: ignore[method-assign]
    try:
        run(seq, out, config=config)
    finally:
        pl.HazardPipeline._observe = _ORIG_OBSERVE  # type: ignore[method-assign]
    return list(_TRACE)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--faults", default="", help="comma-separated fault ids (dark_frames, ...); default: all")
    ap.add_argument("--config", type=Path, default=None)
    ap.add_argument("--trace", action="store_true", help="per-frame cue LLRs at the first freed cell")
    ap.add_argument("--work", type=Path, default=None, help="work folder (default: a temporary one)")
    a = ap.parse_args()
    work = a.work or Path(tempfile.mkdtemp(prefix="diag_freed_"))
    scene = work / "ledge"
    if not scene.exists():
        full = render_ledge(work / "ledge_full", work / "textures")
        trim(full, scene)
    chosen = [f for f in COMPLETING if not a.faults or f.name.replace(" ", "_") in a.faults.split(",")]
    clean = run(scene, work / "clean", config=a.config)
    print(f"clean: {clean.run['lethal_cells']['dropoff']} lethal drop-off cells")
    for f in chosen:
        name = f.name.replace(" ", "_")
        seq = work / f"seq_{name}"
        shutil.rmtree(seq, ignore_errors=True)
        copy_sequence(scene, seq)
        f.inject(seq)
        res = run(seq, work / f"out_{name}", config=a.config)
        cells = freed_cells(scene, clean.out, res.out)
        print(f"{name:22s} {compare(clean.out, res.out)}")
        for cell in cells:
            print(
                f"    freed odom ({cell['x']:.3f}, {cell['y']:.3f}) m, {cell['edge_distance']:+.2f} m from the edge"
                f" (> 0: before it), log-odds clean {cell['clean']:+.2f} fault {cell['fault']:+.2f}"
            )
        if a.trace and cells:
            xy = (cells[0]["x"], cells[0]["y"])
            for label, s in (("clean", scene), ("fault", seq)):
                t = _traced_run(s, work / f"trace_{label}_{name}", xy, a.config)
                print(f"    {label} cue LLRs at it (frame, cue, llr): {[(k, c, round(v, 2)) for k, c, v in t]}")


if __name__ == "__main__":
    main()
