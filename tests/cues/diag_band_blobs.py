"""What the multibaseline sweep's overhang readings fall on, blob by blob (diagnostics, not a test).

Runs a configuration with the sweep's overhang evidence (default
``configs/bench/fused_sweep_overhang.yaml``) on cached scenes and, for every sweep, labels each of
its band readings (``sweep_surfaces.overhang_readings``) with the rendered mask class it hits
(floor / lower floor / overhang / obstacle: walls, legs, chairs, stools / other) and the width of
its image blob (``sweep_surfaces.blob_widths``: closing, 8-connected, within range slabs). Prints
first, over the rendered overhang pixels of the work region, how many the sweep read, how many
of those it read within ``HEIGHT_OK`` of the rendered height, how many were band readings and how
many of those the blob tests kept (the stage funnel), and how many each per-reading test (range,
footprint sigma, standing) dropped, with the quartiles of the heights and footprint sigmas read there. Then
per class in how many frames it was hit and by how many readings, the share of readings in blobs
at least W m wide across the view for a few W (the numbers that choose
``surfaces.min_band_width``), and the quartiles of the readings' footprint range, rendered height
and range, and read-minus-rendered height. Run (from the
repository root)::

    PYTHONPATH=. python3 tests/cues/diag_band_blobs.py --scenes random_1032 cafe_1
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import numpy as np

import monohazard.cues.multibaseline_sweep as mbs
from monohazard.config import load_config
from monohazard.cues.sweep_surfaces import blob_widths
from monohazard.fusion.runner import run_sequence
from monohazard.io.sequence import Sequence
from tests.cues.diag_sweep_readings import MASK_CLASSES as CLASSES
from tests.cues.diag_sweep_readings import capture_sweep_camera, scene_by_prefix, true_work_points, work_mask_classes

WIDTHS = (0.3, 0.4, 0.5, 0.55, 0.6, 0.7)
HEIGHT_OK = 0.05  # a reading within this of the rendered height (m) reads the top's height


def _img(accepted: Any, v: Any) -> Any:
    out = np.zeros(accepted.shape, bool)
    out[accepted] = v
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", nargs="+", required=True, help="cache folder prefixes, e.g. random_1032 cafe_1")
    ap.add_argument("--config", type=Path, default=Path("configs/bench/fused_sweep_overhang.yaml"))
    ap.add_argument("--close-px", type=int, default=5)
    ap.add_argument("--slab", type=float, default=0.5)
    ap.add_argument("--cell", type=float, default=0.0, help="footprint-grid blobs of this cell (m; 0: image blobs)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/diag_band_blobs"))
    a = ap.parse_args()
    orig_wide, orig_over = mbs.wide_band_readings, mbs.overhang_readings  # type: ignore[attr-defined]
    captured: dict[str, Any] = {}

    def over(accepted: Any, z: Any, *args: Any, **kw: Any) -> Any:
        captured["z"] = z
        captured["over"] = (args, kw)
        return orig_over(accepted, z, *args, **kw)

    def wide(accepted: Any, is_band: Any, z: Any, r_fp: Any, rays_base: Any, **kw: Any) -> Any:
        band_img = np.zeros(accepted.shape, bool)
        band_img[accepted] = is_band
        r_img = np.zeros(accepted.shape)
        r_img[accepted] = np.nan_to_num(r_fp, nan=0.0)
        az = np.arctan2(rays_base[..., 1], rays_base[..., 0])
        z_img = np.full(accepted.shape, np.nan)
        z_img[accepted] = captured.pop("z")
        (r_o, sig_o), kw_o = captured.pop("over")
        # which per-reading test drops a reading: range, footprint sigma, standing (each alone)
        r_i = np.full(accepted.shape, np.nan)
        r_i[accepted] = r_o
        s_i = np.full(accepted.shape, np.nan)
        s_i[accepted] = sig_o
        no_stand = orig_over(accepted, z, r_o, sig_o, **{**kw_o, "standing_margin": 0.0})
        captured["tests"] = (
            r_i > kw_o["max_range"],
            s_i > kw_o["max_footprint_sigma"],
            _img(accepted, no_stand & ~is_band),
            s_i,
        )
        captured["blobs"] = (
            band_img,
            blob_widths(band_img, r_img, az, a.close_px, a.slab, cell=a.cell)[0],
            r_img,
            z_img,
            accepted,
        )
        kept = orig_wide(accepted, is_band, z, r_fp, rays_base, **kw)
        captured["kept"] = _img(accepted, kept)
        return kept

    capture_sweep_camera(captured)
    mbs.wide_band_readings = wide  # type: ignore[attr-defined]
    mbs.overhang_readings = over  # type: ignore[attr-defined]
    for prefix in a.scenes:
        scene = scene_by_prefix(prefix, "diag_band_blobs")
        # per class: [blobs, readings, readings in blobs >= W for each W]
        stats = np.zeros((len(CLASSES), 2 + len(WIDTHS)), np.int64)
        widths: dict[int, list[float]] = {c: [] for c in range(len(CLASSES))}
        ranges: dict[int, list[float]] = {c: [] for c in range(len(CLASSES))}
        true_h: dict[int, list[float]] = {c: [] for c in range(len(CLASSES))}
        true_r: dict[int, list[float]] = {c: [] for c in range(len(CLASSES))}
        bias: dict[int, list[float]] = {c: [] for c in range(len(CLASSES))}
        seq = Sequence(scene)
        # frames with overhang px, overhang px, read, read at >= 0.3 m, band readings, read within
        # HEIGHT_OK of the rendered height, band readings kept by the blob tests
        cover = np.zeros(7, np.int64)
        cover_cols = np.zeros(2, np.int64)  # image columns with overhang px, with band readings on them
        zs: list[float] = []
        fails = np.zeros(3, np.int64)  # read overhang px beyond max_range, sigma_r too wide, standing on the floor
        sigs: list[float] = []

        def on_frame(
            pipe: Any,
            res: Any,
            scene: Path = scene,
            stats: Any = stats,
            widths: Any = widths,
            ranges: Any = ranges,
            true_h: Any = true_h,
            true_r: Any = true_r,
            bias: Any = bias,
            seq: Any = seq,
            cover: Any = cover,
            cover_cols: Any = cover_cols,
            zs: Any = zs,
            fails: Any = fails,
            sigs: Any = sigs,
        ) -> None:
            if "blobs" not in captured:
                return
            band_img, width, r_img, z_img, accepted = captured.pop("blobs")
            kept = captured.pop("kept")
            wc, row0 = captured["camera"], captured["row0"]
            code = work_mask_classes(scene, res.stamp, wc, row0)
            if code is None:
                return
            # overhang pixels of the region: how many the sweep read at all, how many in the band
            top = code == CLASSES.index("overhang")
            if np.any(top):
                zt = z_img[top & accepted]
                with np.errstate(invalid="ignore"):
                    inband = int(np.sum(zt >= 0.3))
                truth_top = true_work_points(scene, seq, res.stamp, wc, row0)
                ok_h = 0
                if truth_top is not None:
                    with np.errstate(invalid="ignore"):
                        ok_h = int(np.sum(np.abs(z_img - truth_top[0])[top & accepted] <= HEIGHT_OK))
                cover[:] += [
                    1,
                    int(top.sum()),
                    int((top & accepted).sum()),
                    inband,
                    int((top & band_img).sum()),
                    ok_h,
                    int((top & kept).sum()),
                ]
                cols = np.flatnonzero(np.any(top, axis=0))
                cover_cols[:] += [cols.size, np.flatnonzero(np.any(top & band_img, axis=0)).size]
                zs.extend(zt[np.isfinite(zt)].tolist())
                far, wide_sig, stood, s_i = captured.pop("tests")
                tr = top & accepted
                fails[:] += [int((tr & far).sum()), int((tr & wide_sig).sum()), int((tr & stood).sum())]
                sigs.extend(s_i[tr][np.isfinite(s_i[tr])].tolist())
            if not np.any(band_img):
                return
            wd, cls = width[band_img], code[band_img]
            truth = true_work_points(scene, seq, res.stamp, wc, row0)
            # per reading: the class it hit and its blob's width
            for c in np.unique(cls):
                m = cls == c
                stats[c, 0] += 1
                stats[c, 1] += int(m.sum())
                stats[c, 2:] += [int((wd[m] >= w).sum()) for w in WIDTHS]
                widths[int(c)].extend(wd[m].tolist())
                ranges[int(c)].extend(r_img[band_img][m].tolist())
                if truth is not None:
                    true_h[int(c)].extend(truth[0][band_img][m].tolist())
                    bias[int(c)].extend((z_img[band_img][m] - truth[0][band_img][m]).tolist())
                    true_r[int(c)].extend(truth[1][band_img][m].tolist())

        run_sequence(scene, load_config(a.config), a.out / scene.name, on_frame=on_frame)
        print(
            f"{scene.name}: frames with overhang px {cover[0]}, overhang px {cover[1]}, read by the sweep "
            f"{cover[2]}, read >= 0.3 m {cover[3]}, read within {HEIGHT_OK:.2f} m of the rendered height "
            f"{cover[5]}, band readings {cover[4]}, kept by the blob tests {cover[6]}; columns with overhang px "
            f"{cover_cols[0]}, with band readings on them {cover_cols[1]}"
        )
        print(f"  read overhang px failing: range {fails[0]}, footprint sigma {fails[1]}, standing (alone) {fails[2]}")
        if sigs:
            print(
                "  footprint sigma on overhang px q10/25/50/75/90 (m):",
                " ".join(f"{v:.2f}" for v in np.percentile(sigs, [10, 25, 50, 75, 90])),
            )
        if zs:
            qz = np.percentile(zs, [10, 25, 50, 75, 90])
            print("  heights read on overhang px q10/25/50/75/90 (m):", " ".join(f"{v:.2f}" for v in qz))
        print(scene.name, "  share of readings in blobs at least W m wide:", " ".join(f"{w:.2f}" for w in WIDTHS))
        for c, name in enumerate(CLASSES):
            if stats[c, 0] == 0:
                continue
            share = " ".join(f"{v / stats[c, 1]:.2f}" for v in stats[c, 2:])
            q = np.percentile(widths[c], [25, 50, 75])
            print(
                f"  {name:12s} frames {stats[c, 0]:5d} readings {stats[c, 1]:6d}  width q25/50/75 "
                f"{q[0]:.2f}/{q[1]:.2f}/{q[2]:.2f} m  share: {share}"
            )
            qr = np.percentile(ranges[c], [25, 50, 75])
            th = np.nanpercentile(true_h[c], [25, 50, 75]) if true_h[c] else [np.nan] * 3
            tr = np.nanpercentile(true_r[c], [25, 50, 75]) if true_r[c] else [np.nan] * 3
            hb = np.nanpercentile(bias[c], [25, 50, 75]) if bias[c] else [np.nan] * 3
            print(
                f"    footprint range q25/50/75 {qr[0]:.2f}/{qr[1]:.2f}/{qr[2]:.2f} m; rendered height "
                f"{th[0]:.2f}/{th[1]:.2f}/{th[2]:.2f} m, range {tr[0]:.2f}/{tr[1]:.2f}/{tr[2]:.2f} m; "
                f"read - rendered height {hb[0]:+.3f}/{hb[1]:+.3f}/{hb[2]:+.3f} m"
            )


if __name__ == "__main__":
    main()
