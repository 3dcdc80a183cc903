"""Per sweep, the levelled error of a drop's lower level and of the floor at the same range (diagnostics).

For every sweep of a run of ``configs/bench/fused_multibaseline.yaml`` (or ``--config``) on one
cached train scene, the accepted readings of the rendered mask's "lower floor" at least
``--min-distance`` work px from any floor pixel (away from the windows' fattening at the edges)
are compared with the rendered depth's world height, before (base frame) and after the
levelling (:meth:`MultiBaselineSweepCue.level`), next to the floor readings of the same sweep
within 0.3 m of their median range. Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_step_levels.py --seed 1002

Prints one line per sweep: readings, median range (m), median base-frame and levelled errors
(read minus true, m) of the lower level and the levelled error of the floor beside it. An
error shared by both sides is the floor plane's (a step's depth measured against the floor
next to it is free of it); the difference is the lower level's own (BENCHMARKS.md "Curb recall,
session 8").
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.config import load_config
from monohazard.fusion.runner import run_sequence
from monohazard.io.sequence import Sequence
from tests.cues.diag_sweep_readings import captured_sweeps, train_scene, true_work_points, work_mask_classes


def sweep_rows(seed: int, config: Path, out: Path, min_distance: float) -> list[NDArray[np.float64]]:
    """Per sweep, rows ``(base error, levelled error, range, is_lower)`` of the readings compared (m)."""
    scene = train_scene(seed)
    seq = Sequence(scene)
    sweeps: list[NDArray[np.float64]] = []

    def on_frame(pipe: Any, res: Any) -> None:
        if "vol" not in captured or seq.groundtruth is None:
            return
        vol, wc = captured.pop("vol"), captured.pop("camera")
        cue = next(c for c, _ in pipe.cues if c.name == "multibaseline_sweep")
        truth = true_work_points(scene, seq, res.stamp, wc, vol.row0)
        mask = work_mask_classes(scene, res.stamp, wc, vol.row0)
        if truth is None or mask is None or mask.shape != vol.height.shape:
            return
        zt, rng = truth
        lev = cue.level(vol, res.odom_T_base)[0].height
        # distance (work px) of every pixel to the nearest floor-class pixel (class 0)
        dist = cv2.distanceTransform((mask != 0).astype(np.uint8), cv2.DIST_L2, 3)
        ok = np.isfinite(vol.height) & np.isfinite(zt)
        lower = ok & (mask == 1) & (dist >= min_distance)
        floor = ok & (mask == 0)
        sel = lower | floor
        sweeps.append(
            np.column_stack([vol.height[sel] - zt[sel], lev[sel] - zt[sel], rng[sel], lower[sel].astype(np.float64)])
        )

    with captured_sweeps() as captured:
        run_sequence(scene, load_config(config), out / f"{seed}", on_frame=on_frame)
    return sweeps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--config", type=Path, default=Path("configs/bench/fused_multibaseline.yaml"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_step_levels"))
    ap.add_argument("--min-distance", type=float, default=10.0, help="work px from the nearest floor pixel")
    ap.add_argument("--min-readings", type=int, default=100)
    a = ap.parse_args()
    print(f"{'sweep':>5s} {'n':>6s} {'range':>6s} {'lower base':>10s} {'lower lev':>10s} {'floor lev':>10s}")
    for i, t in enumerate(sweep_rows(a.seed, a.config, a.out, a.min_distance)):
        low = t[t[:, 3] > 0]
        if len(low) < a.min_readings:
            continue
        r = float(np.median(low[:, 2]))
        fl = t[(t[:, 3] == 0) & (np.abs(t[:, 2] - r) < 0.3)]
        f_lev = f"{np.median(fl[:, 1]):+10.4f}" if len(fl) else f"{'-':>10s}"
        print(f"{i:5d} {len(low):6d} {r:6.2f} {np.median(low[:, 0]):+10.4f} {np.median(low[:, 1]):+10.4f} {f_lev}")


if __name__ == "__main__":
    main()
