"""What the sweep's below-floor readings look at, and which of them feed the lethal cells (diagnostics, not a test).

Runs a configuration (default ``configs/bench/fused_multibaseline.yaml``) on one cached train scene.
At every sweep, each below-floor reading that reaches the evidence stage (after the slope and face
tests, before the edge fill) is classed by the rendered depth at its pixel: true floor (|z| < 1 cm),
ramp or skirting (1-10 cm), face (0.1-0.8 m: box fronts, walls, furniture), high (>= 0.8 m) or
truly below the floor. Its missing-floor ray (floor crossing to footprint, at most 0.6 m, as the
cue samples it) is put into world cells of 5 cm; at the end every lethal drop-off cell inside the
room is given the class that sent it most ray samples. It also prints, for the below-floor readings,
how far (work rows up the column, work columns along the row) the nearest face or high pixel lies
(a reading next to one is a matching window straddling an occlusion edge; one far from any is the
floor itself read low), their read heights, floor-crossing ranges and work rows. Run (from the
repository root)::

    PYTHONPATH=. python3 tests/cues/diag_face_readings.py --seed 1019
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.config import load_config
from monohazard.cues.base import HazardClass
from monohazard.fusion.runner import run_sequence
from monohazard.io.sequence import Sequence
from tests.cues.diag_sweep_readings import train_scene, true_work_points

CLASSES = ("floor", "ramp/skirt", "face", "high", "below")


def classify(z_true: NDArray[np.float64]) -> NDArray[np.str_]:
    """Class name of each pixel by its rendered world height (m)."""
    with np.errstate(invalid="ignore"):
        conds = [
            np.abs(z_true) < 0.01,
            (z_true >= 0.01) & (z_true < 0.1),
            (z_true >= 0.1) & (z_true < 0.8),
            z_true >= 0.8,
            z_true < -0.01,
        ]
    return np.asarray(np.select(conds, list(CLASSES), "none"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--config", type=Path, default=Path("configs/bench/fused_multibaseline.yaml"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_face_readings"))
    a = ap.parse_args()
    scene = train_scene(a.seed)
    seq = Sequence(scene)
    if seq.groundtruth is None:
        raise SystemExit(f"diag_face_readings: {scene} has no ground-truth poses")
    gt = seq.groundtruth
    cap: dict[str, Any] = {}
    orig_sweep = mbs.multibaseline_sweep
    orig_fill = mbs.MultiBaselineSweepCue.fill_and_guard

    def sweep(*args: Any, **kw: Any) -> mbs.SweepVolume:
        vol = orig_sweep(*args, **kw)
        cap["raw"], cap["camera"] = vol.height.copy(), args[3]
        return vol

    def fill_and_guard(self: mbs.MultiBaselineSweepCue, vol: mbs.SweepVolume) -> Any:
        cap["height"], cap["row0"] = vol.height.copy(), vol.row0
        return orig_fill(self, vol)

    mbs.multibaseline_sweep = sweep  # type: ignore[assignment]
    mbs.MultiBaselineSweepCue.fill_and_guard = fill_and_guard  # type: ignore[method-assign]
    readings: dict[str, int] = defaultdict(int)
    # per below-floor reading: rows up to the nearest face / high pixel in its column, columns to one in its
    # row (999: none), read height (m), floor-crossing range (m), work row
    context: list[tuple[float, float, float, float, float]] = []
    cells: dict[tuple[int, int], dict[str, int]] = defaultdict(lambda: defaultdict(int))
    state: dict[str, Any] = {}

    def on_frame(pipe: Any, res: Any) -> None:
        state["pipe"] = pipe
        world_T_cam, _ok = gt.at([res.stamp])
        cue = next(c for c, _ in pipe.cues if c.name == "multibaseline_sweep")
        if "world_T_odom" not in state:
            # world_T_odom = world_T_cam cam_T_base base_T_odom
            cam_T_base = np.linalg.inv(cue.setup.base_T_cam)
            state["world_T_odom"] = world_T_cam[0] @ cam_T_base @ np.linalg.inv(res.odom_T_base)
        if "height" not in cap or "raw" not in cap:
            return
        h, row0, raw, wc = cap.pop("height"), cap.pop("row0"), cap.pop("raw"), cap.pop("camera")
        truth = true_work_points(scene, seq, res.stamp, wc, row0)
        if truth is None:
            return
        labels = classify(truth[0])
        vs, us = np.mgrid[row0 : wc.height, 0 : wc.width].astype(np.float64)
        rays_cam = np.stack([(us - wc.cx) / wc.fx, (vs - wc.cy) / wc.fy, np.ones_like(us)], -1)
        R, t = world_T_cam[0][:3, :3], world_T_cam[0][:3, 3]
        D = rays_cam @ R.T
        with np.errstate(invalid="ignore", divide="ignore"):
            # world z = 0 crossing and the footprint at the matched height (ground-truth poses: base z = world z)
            s0 = -t[2] / D[..., 2]
            s_fp = (raw - t[2]) / D[..., 2]
            below = np.isfinite(h) & (h < -cue.cfg.evidence.floor_tolerance)
        Dh = np.hypot(D[..., 0], D[..., 1])
        solid = (labels == "face") | (labels == "high")
        for v, u in zip(*np.nonzero(below), strict=True):
            readings[str(labels[v, u])] += 1
            up = np.flatnonzero(solid[: v + 1, u])
            left, right = np.flatnonzero(solid[v, : u + 1]), np.flatnonzero(solid[v, u:])
            gap_u = min(u - int(left[-1]) if left.size else 999, int(right[0]) if right.size else 999)
            gap_v = v - int(up[-1]) if up.size else 999
            context.append((gap_v, gap_u, float(h[v, u]), float(s0[v, u] * Dh[v, u]), float(v + row0)))
            seg = min((s_fp[v, u] - s0[v, u]) * Dh[v, u], 0.6)
            if not np.isfinite(seg) or seg < 0 or s0[v, u] <= 0:
                continue
            for k in np.linspace(0.0, seg, int(np.ceil(seg / 0.05)) + 1):
                p = t + (s0[v, u] + k / Dh[v, u]) * D[v, u]
                cells[(int(np.floor(p[0] / 0.05)), int(np.floor(p[1] / 0.05)))][str(labels[v, u])] += 1

    run_sequence(scene, load_config(a.config), a.out, on_frame=on_frame)
    grid = state["pipe"].grid
    lethal = grid.logodds[HazardClass.DROPOFF] >= grid.params.lethal_logodds
    xs, ys = grid.window.centers()
    rr, cc = np.nonzero(lethal)
    P = np.column_stack([xs[rr, cc], ys[rr, cc], np.zeros(rr.size), np.ones(rr.size)]) @ state["world_T_odom"].T
    meta = json.loads((scene / "ground_truth" / "scene.json").read_text())
    lo, hi = meta["room_lo"], meta["room_hi"]
    inside = (P[:, 0] > lo[0] + 0.05) & (P[:, 0] < hi[0] - 0.05) & (P[:, 1] > lo[1] + 0.05) & (P[:, 1] < hi[1] - 0.05)
    dominant: dict[str, int] = defaultdict(int)
    for x, y in P[inside, :2]:
        c = cells.get((int(np.floor(x / 0.05)), int(np.floor(y / 0.05))))
        dominant[max(c, key=lambda k: c[k]) if c else "no ray"] += 1
    print(f"{scene.name}: below-floor readings by what they look at: {dict(readings)}")
    if context:
        E = np.asarray(context)
        edges = [0, 3, 6, 10, 20, 40, 1000]
        print(f"  rows up to the nearest face/high pixel (bins {edges}):", np.histogram(E[:, 0], edges)[0].tolist())
        print("  columns to the nearest face/high pixel (same bins):", np.histogram(E[:, 1], edges)[0].tolist())
        q = [10, 50, 90]
        print(
            f"  read height q10/50/90 {np.percentile(E[:, 2], q).round(3).tolist()} m, floor-crossing range"
            f" {np.percentile(E[:, 3], q).round(2).tolist()} m, work row {np.percentile(E[:, 4], q).tolist()}"
        )
    print(f"  {int(lethal.sum())} lethal drop-off cells, {int(inside.sum())} inside the room")
    print(f"  main source of each cell inside the room: {dict(dominant)}")


if __name__ == "__main__":
    main()
