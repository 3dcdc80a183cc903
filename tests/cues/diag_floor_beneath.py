"""The floor seen beneath the sweep's band readings: on the floor or on a wall's foot? (diagnostics, not a test).

Runs a configuration on cached scenes and, for every band reading of every sweep (after the
per-reading tests, before the blob tests), finds the nearest floor reading below it in its image
column (the one the blob tests' floor-beneath share counts) and labels both with the rendered
mask class they hit. Per (band class, floor class) prints how many there are, how many the blob
tests kept, the quartiles of the gap ``r_floor - r_band`` (m), the shares that pass gaps of
0.4-0.8 m, and the shares that :func:`monohazard.cues.sweep_faces.occluded_floor` occludes (a
low reading 0.06-0.3 m high at or above the floor reading within 5 columns, nearer by 0 / 0.1 m).
Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_floor_beneath.py --scenes open_1 table_1 random_1062 \
        --config /tmp/relaxed.yaml
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.config import load_config
from monohazard.cues.sweep_faces import occluded_floor
from monohazard.cues.sweep_surfaces import nearest_at_or_below
from monohazard.fusion.runner import run_sequence
from tests.cues.diag_sweep_readings import MASK_CLASSES as CLASSES
from tests.cues.diag_sweep_readings import capture_sweep_camera, scene_by_prefix, work_mask_classes

GAPS = (0.4, 0.5, 0.6, 0.7, 0.8)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", required=True, help="cache folder prefixes, e.g. open_1 random_1062")
    ap.add_argument("--config", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_floor_beneath"))
    a = ap.parse_args()
    orig_wide, orig_over = mbs.wide_band_readings, mbs.overhang_readings  # type: ignore[attr-defined]
    cap: dict[str, Any] = {}

    def over(accepted: Any, z: Any, r_fp: Any, sig_r: Any, **kw: Any) -> Any:
        cap["sig"] = sig_r
        return orig_over(accepted, z, r_fp, sig_r, **kw)

    def wide(accepted: Any, is_band: Any, z: Any, r_fp: Any, rays_base: Any, **kw: Any) -> Any:
        keep = orig_wide(accepted, is_band, z, r_fp, rays_base, **kw)
        img = {}
        for name, v, fill in (("h", z, np.nan), ("r", r_fp, np.nan), ("band", is_band, False), ("keep", keep, False)):
            out = np.full(accepted.shape, fill, bool if fill is False else np.float64)
            out[accepted] = v
            img[name] = out
        cap.pop("sig", None)
        cap["img"] = (img, kw["floor_tolerance"])
        return keep

    capture_sweep_camera(cap)
    mbs.wide_band_readings = wide  # type: ignore[attr-defined]
    mbs.overhang_readings = over  # type: ignore[attr-defined]
    for prefix in a.scenes:
        scene = scene_by_prefix(prefix, "diag_floor_beneath")
        # per band reading: band class, floor class (-1: none), r_band, r_floor, kept, occluded at 0 / 0.1 m
        rows: list[tuple[int, int, float, float, bool, bool, bool]] = []

        def on_frame(pipe: Any, res: Any, scene: Path = scene, rows: Any = rows) -> None:
            if "img" not in cap:
                return
            img, tau = cap.pop("img")
            wc, row0 = cap["camera"], cap["row0"]
            code = work_mask_classes(scene, res.stamp, wc, row0)
            if code is None or not np.any(img["band"]):
                return
            h, r = img["h"], img["r"]
            with np.errstate(invalid="ignore"):
                floor = np.abs(h) <= tau
            nf = nearest_at_or_below(floor)
            occ = [occluded_floor(h, r, floor_tolerance=tau, max_height=0.3, columns=5, margin=m) for m in (0.0, 0.1)]
            vi, ui = np.nonzero(img["band"])
            for v, u in zip(vi, ui, strict=True):
                f = int(nf[v, u])
                has = f < h.shape[0]
                rows.append(
                    (
                        int(code[v, u]),
                        int(code[f, u]) if has else -1,
                        float(r[v, u]),
                        float(r[f, u]) if has else np.nan,
                        bool(img["keep"][v, u]),
                        bool(occ[0][f, u]) if has else False,
                        bool(occ[1][f, u]) if has else False,
                    )
                )

        run_sequence(scene, load_config(a.config), a.out / scene.name, on_frame=on_frame)
        t = np.asarray(rows, np.float64).reshape(-1, 7)
        print(f"== {scene.name}: band readings {len(t)}")
        for bc in np.unique(t[:, 0]).astype(int):
            m = t[:, 0] == bc
            print(f" band on {CLASSES[bc]}: {int(m.sum())}, with floor below {int((m & (t[:, 1] >= 0)).sum())}")
            for fc in np.unique(t[m & (t[:, 1] >= 0), 1]).astype(int):
                mm = m & (t[:, 1] == fc)
                gap = t[mm, 3] - t[mm, 2]
                q = np.percentile(gap, [25, 50, 75])
                print(
                    f"   floor reading on {CLASSES[fc]:11s} n={int(mm.sum()):6d} kept {int(t[mm, 4].sum()):6d}  "
                    f"gap q25/50/75 {q[0]:.2f}/{q[1]:.2f}/{q[2]:.2f} m  gap >= "
                    + " ".join(f"{g}: {np.mean(gap >= g):.2f}" for g in GAPS)
                    + f"  occluded (0 / 0.1 m) {np.mean(t[mm, 5]):.2f} / {np.mean(t[mm, 6]):.2f}"
                )


if __name__ == "__main__":
    main()
