"""Drop-off edge-band recall by the closest distance the drive's camera came to each cell (diagnostics, not a test).

Reads finished benchmark run folders (``<out>/<config>/<scene>/cells.npz``, written by
``tests/cues/bench_dropoff_subset.py`` or ``monohazard bench``) and, for every scorer edge-band
cell (docs/BENCHMARK.md: drop-off cells within 0.3 m behind an edge), the smallest horizontal
distance (m) between its centre and the camera over the scene's ground-truth poses. Prints the
recall (lethal share) per distance bin for each scene, pooled by image size, and pooled. Run
(from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_band_by_range.py /tmp/far7/b1/fused_multibaseline
"""

from __future__ import annotations

import argparse
import itertools
from collections import defaultdict
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from monohazard.bench.run import default_cache
from monohazard.bench.score import GroundTruth
from monohazard.io.sequence import Sequence

#: bin edges of the closest camera-to-cell distance (m)
BINS = (0.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.1)


def band_distances(scene: Path, cells: Path) -> tuple[NDArray[np.float64], NDArray[np.bool_], str]:
    """Closest camera distance (m) and lethal flag of each edge-band cell of one run, and the image size.

    Parameters
    ----------
    scene : Path
        The cached scene folder (ground truth, poses, camera_info.yaml).
    cells : Path
        The run's ``cells.npz`` (``dropoff_idx`` flat ground-truth cells, ``dropoff_y`` labels,
        ``dropoff_L`` final log-odds).

    Returns
    -------
    (distance (n,), lethal (n,), size "WxH")
    """
    z = np.load(cells)
    gt = GroundTruth.load(scene)
    band, _ = gt.edge_band()
    idx = z["dropoff_idx"]
    pos = (z["dropoff_y"] > 0) & band.ravel()[idx]
    seq = Sequence(scene)
    poses = seq.groundtruth
    if poses is None:
        raise ValueError(f"{scene}: no ground-truth poses")
    # world_T_cam of every ground-truth pose: its translation is the camera centre
    world_T_cam = poses.at(poses.stamps)[0]
    cam_xy = np.asarray([T[:2, 3] for T in world_T_cam], np.float64)
    X, Y = gt.centers()
    cx, cy = X.ravel()[idx[pos]], Y.ravel()[idx[pos]]
    # d = min over poses of |cell - camera| (horizontal)
    d = np.min(np.hypot(cx[:, None] - cam_xy[None, :, 0], cy[:, None] - cam_xy[None, :, 1]), axis=1)
    lethal = z["dropoff_L"][pos] >= np.log(4.0)
    cam = seq.camera()
    size = "?" if cam is None else f"{cam.width}x{cam.height}"
    return d, lethal, size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", type=Path, help="configuration folders holding <scene>/cells.npz")
    args = ap.parse_args()
    edges = np.asarray(BINS)
    head = " ".join(f"{a:g}-{b:g}" for a, b in itertools.pairwise(BINS))
    for run in args.runs:
        pooled: dict[str, NDArray[np.float64]] = defaultdict(lambda: np.zeros((len(BINS) - 1, 2)))
        print(f"{run}: recall / cells by closest camera distance (m) {head}")
        for cells in sorted(run.glob("*/cells.npz")):
            scene = default_cache() / cells.parent.name
            d, lethal, size = band_distances(scene, cells)
            if d.size == 0:
                continue
            b = np.digitize(d, edges) - 1
            row = []
            for i in range(len(BINS) - 1):
                m = b == i
                pooled[size][i] += (float(lethal[m].sum()), float(m.sum()))
                pooled["all"][i] += (float(lethal[m].sum()), float(m.sum()))
                row.append(f"{lethal[m].mean():.2f}/{int(m.sum())}" if m.any() else "-")
            print(f"  {cells.parent.name} {size}: " + " ".join(row))
        for key, agg in sorted(pooled.items()):
            cols = " ".join(f"{a / n:.2f}/{int(n)}" if n else "-" for a, n in agg)
            print(f"  pooled {key}: {cols}  (all bins {agg[:, 0].sum() / max(agg[:, 1].sum(), 1):.3f})")


if __name__ == "__main__":
    main()
