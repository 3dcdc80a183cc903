"""How far the sweep's floor fattens past a drop's lip, and what the lip guard keeps of it (diagnostics, not a test).

Runs a configuration (default ``configs/bench/fused_multibaseline.yaml``) on cached train scenes and, for
every sweep, labels each work pixel of the region of interest with the rendered mask's class and, for
the pixels that see the lower level, the number of work rows past the lip (rows up to the nearest
floor-class pixel below it in its column). Per scene it prints, by rows past the lip, how many of
the lower-level readings that reach the height filters (after the slope, face and floor-beyond
tests and the lip guard) read floor (``|h| <= floor_tolerance``) or below it, with their height
quantiles; how many read exactly 0 (the slope test's ramp readings); and the histogram of the
fattened run's extent (per column and sweep, the farthest lower-level pixel read at floor height
before the guard). A run longer than ``lip_guard_rows`` leaves its bottom rows to the guard: their
floor readings land in the cells right past the lip. Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_lip_fattening.py --seeds 1000,1055
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.config import load_config
from monohazard.fusion.runner import run_sequence
from tests.cues.diag_sweep_readings import capture_sweep_camera, train_scene, work_mask_classes

#: rows-past-the-lip bins of the report
PAST_BINS = ((1, 3), (3, 6), (6, 8), (8, 10), (10, 20), (20, 10_000))
FLOOR, LOWER = 0, 1


def rows_past_lip(code: NDArray[np.intp]) -> NDArray[np.intp]:
    """Per pixel (rows, w), the rows down to the nearest floor-class pixel at or below it in its column.

    ``rows`` (the region's height) or more where the column has none below; 0 on floor pixels.
    """
    h = code.shape[0]
    rows = np.arange(h)[:, None]
    idx = np.where(code == FLOOR, rows, 2 * h)
    nxt = np.minimum.accumulate(idx[::-1], axis=0)[::-1]
    return np.asarray(nxt - rows, np.intp)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", required=True, help="comma-separated train seeds")
    ap.add_argument("--config", type=Path, default=Path("configs/bench/fused_multibaseline.yaml"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_lip_fattening"))
    a = ap.parse_args()
    cap: dict[str, Any] = {}
    capture_sweep_camera(cap)
    orig = mbs.MultiBaselineSweepCue.fill_and_guard

    def fill_and_guard(self: mbs.MultiBaselineSweepCue, vol: mbs.SweepVolume) -> Any:
        fill, guarded = orig(self, vol)
        cap["pre"], cap["guarded"], cap["tau"] = vol, guarded, self.cfg.evidence.floor_tolerance
        return fill, guarded

    mbs.MultiBaselineSweepCue.fill_and_guard = fill_and_guard  # type: ignore[method-assign]
    for seed in (int(s) for s in a.seeds.split(",")):
        scene = train_scene(seed)
        # per kept lower-level reading: rows past the lip, height; per column and sweep: fattened extent
        kept: list[NDArray[np.float64]] = []
        extents: list[NDArray[np.intp]] = []

        def on_frame(pipe: Any, res: Any, scene: Path = scene, kept: Any = kept, extents: Any = extents) -> None:
            if "guarded" not in cap:
                return
            pre, guarded, tau = cap.pop("pre"), cap.pop("guarded"), cap.pop("tau")
            cap["last_tau"] = tau
            code = work_mask_classes(scene, res.stamp, cap["camera"], guarded.row0)
            if code is None:
                return
            past = rows_past_lip(code)
            lower = (code == LOWER) & (past < code.shape[0])
            m = lower & np.isfinite(guarded.height)
            kept.append(np.column_stack([past[m], guarded.height[m]]).astype(np.float64))
            with np.errstate(invalid="ignore"):
                fat = lower & (np.abs(pre.height) <= tau) & (past <= 15)
            extents.append(np.where(fat, past, 0).max(axis=0)[fat.any(axis=0)])

        run_sequence(scene, load_config(a.config), a.out / scene.name, on_frame=on_frame)
        t = np.concatenate(kept) if kept else np.zeros((0, 2))
        tau = float(cap.get("last_tau", 0.06))
        print(f"== {scene.name}")
        print(
            f"  lower-level readings kept {len(t)}, as floor {int(np.sum(np.abs(t[:, 1]) <= tau))}, exactly 0 (ramp) "
            f"{int(np.sum(t[:, 1] == 0.0))}, below {int(np.sum(t[:, 1] < -tau))}"
        )
        for lo, hi in PAST_BINS:
            s = t[(t[:, 0] >= lo) & (t[:, 0] < hi), 1]
            if s.size < 10:
                continue
            q = np.percentile(s, [10, 50, 90])
            print(
                f"  rows past lip {lo:3d}-{hi:5d}: n {s.size:7d}  floor {np.mean(np.abs(s) <= tau):.2f}  "
                f"below {np.mean(s < -tau):.2f}  h q10/50/90 {q[0]:+.3f}/{q[1]:+.3f}/{q[2]:+.3f}"
            )
        e = np.concatenate(extents) if extents else np.zeros(0, np.intp)
        hist = np.bincount(e, minlength=13)[1:13].tolist()
        print(f"  fattened run extent (rows past the lip; column-sweeps {e.size}), 1..12: {hist}")


if __name__ == "__main__":
    main()
