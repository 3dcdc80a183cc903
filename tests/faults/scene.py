"""The fault-injection scene: frames 60-99 of the rendered ledge (seed 0) at 160x120, and helpers
to copy it, break it, run it and compare the result with the clean run.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from monohazard.cli import main
from monohazard.costmap import logodds_to_cost

FIRST, LAST = 60, 100  # the frames of the rendered drive that see the ledge
SIZE = (160, 120)


def render_ledge(root: Path, texture_dir: Path, size: tuple[int, int] = SIZE) -> Path:
    """Render the whole ledge drive (once per session: ~6 s at 160x120)."""
    from monohazard.sim.render import render_sequence
    from monohazard.sim.scenes import make_scene

    return render_sequence(
        make_scene("ledge", 0), root, width=size[0], height=size[1], masks=False, texture_dir=texture_dir
    )


def rows(path: Path) -> list[list[str]]:
    """Data rows of a TUM list file (comments dropped)."""
    return [ln.split() for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("#")]


def write_rows(path: Path, data: list[list[str]]) -> None:
    path.write_text("".join(" ".join(r) + "\n" for r in data))


def trim(src: Path, dst: Path, first: int = FIRST, last: int = LAST) -> Path:
    """Copy frames ``first..last-1`` of ``src`` (images, depth, poses, calibration) to ``dst``."""
    dst.mkdir(parents=True)
    for name in ("camera_info.yaml", "mounting.yaml", "sequence.yaml", "groundtruth.txt"):
        shutil.copy(src / name, dst / name)
    for listing in ("rgb.txt", "depth.txt"):
        keep = rows(src / listing)[first:last]
        for _stamp, rel in keep:
            (dst / rel).parent.mkdir(exist_ok=True)
            shutil.copy(src / rel, dst / rel)
        write_rows(dst / listing, keep)
    return dst


def copy_sequence(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def frame_paths(seq: Path) -> list[Path]:
    return [seq / rel for _s, rel in rows(seq / "rgb.txt")]


@dataclass
class RunResult:
    code: int
    out: Path
    run: dict[str, Any]
    stdout: str

    @property
    def final(self) -> Any:
        return np.load(self.out / "final.npz")


def run(seq: Path, out: Path, config: Path | None = None, capsys: Any = None) -> RunResult:
    """``monohazard run`` through the CLI (as a user would)."""
    args = ["run", str(seq), "--out", str(out), "--quiet"]
    if config is not None:
        args += ["--config", str(config)]
    code = main(args)
    text = capsys.readouterr().out if capsys is not None else ""
    doc = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    return RunResult(code, out, doc, text)


def _odom_poses(out: Path) -> dict[float, NDArray[np.float64]]:
    from monohazard.geometry.transforms import from_tum

    return {round(float(r[0]), 4): from_tum(*map(float, r[1:])) for r in rows(out / "trajectory.txt")}


LETHAL, UNKNOWN = 254, 255


@dataclass
class Comparison:
    """What became of the clean run's lethal drop-off cells in a faulty run."""

    clean_lethal: int
    lethal: int
    unknown: int
    graded: int
    free: int
    free_interior: int  # free cells among those whose 8 neighbours were lethal in the clean run too
    #: free cells that were clean false alarms: their centre lies more than one cell before the ledge's
    #: true drop edge, on the upper floor (only counted when ``compare`` is given the scene; else 0)
    free_false_alarm: int = 0

    def __str__(self) -> str:
        return (
            f"of {self.clean_lethal} clean lethal cells: lethal {self.lethal}, unknown {self.unknown}, "
            f"graded {self.graded}, free {self.free} (interior {self.free_interior}, "
            f"clean false alarms {self.free_false_alarm})"
        )


def world_T_odom(seq: Path, out: Path) -> NDArray[np.float64]:
    """``world_T_odom = world_T_cam (first run stamp) cam_T_base inv(odom_T_base)`` of a run of the ledge."""
    from monohazard.geometry.camera import Mounting
    from monohazard.geometry.transforms import from_tum, invert

    traj = rows(out / "trajectory.txt")
    stamp, odom_T_base = traj[0][0], from_tum(*map(float, traj[0][1:]))
    gt = {r[0]: from_tum(*map(float, r[1:])) for r in rows(seq / "groundtruth.txt")}
    cam_T_base = Mounting(height=1.0).cam_T_base  # the ledge's mounting.yaml: height 1 m, no tilt
    return np.asarray(gt[stamp] @ cam_T_base @ invert(odom_T_base), np.float64)


def edge_distance(xy_world: NDArray[np.float64]) -> NDArray[np.float64]:
    """Signed distance (m) of world points (N, 2) to the ledge's true drop edge, > 0 on the robot's start side."""
    from monohazard.sim.scenes import make_scene

    scene = make_scene("ledge", 0)
    e = scene.drop_edges[0]
    p0, p1 = np.asarray(e.p0), np.asarray(e.p1)
    d = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([-d[1], d[0]])
    sign = np.sign((np.asarray(scene.path.start_xy) - p0) @ n)
    return np.asarray(sign * ((xy_world - p0) @ n), np.float64)


def published_dropoff_cost(final: Any) -> NDArray[np.uint8]:
    """Nav2 cost of a run's ``final.npz`` drop-off layer, as the run published it (its own
    lethal / free thresholds and free margin)."""
    return logodds_to_cost(
        final["dropoff_logodds"],
        final["dropoff_observed"],
        float(final["lethal_probability"]),
        float(final["free_probability"]),
        int(final["free_margin_cells"]) if "free_margin_cells" in final else 0,
    )


def compare(clean_out: Path, fault_out: Path, scene: Path | None = None) -> Comparison:
    """Sample the faulty run's drop-off cost at the clean run's lethal cells (matched in the world
    through a time stamp both runs processed, so a run that skipped its first frame still lines up).

    With ``scene`` (the clean run's sequence), freed cells whose centre lies more than one cell
    before the ledge's true drop edge are counted as clean false alarms (``free_false_alarm``).
    """
    from monohazard.geometry.transforms import invert

    clean, fault = np.load(clean_out / "final.npz"), np.load(fault_out / "final.npz")
    lp = float(clean["lethal_probability"])
    thr = float(np.log(lp / (1 - lp)))
    res = float(clean["resolution"])
    lethal = clean["dropoff_logodds"] >= thr
    r, c = np.nonzero(lethal)
    interior = cv2.erode(lethal.astype(np.uint8), np.ones((3, 3), np.uint8), borderValue=0)[r, c].astype(bool)
    ox, oy = clean["origin_xy"]
    pts = np.column_stack([ox + (c + 0.5) * res, oy + (r + 0.5) * res, np.zeros(len(r)), np.ones(len(r))])
    tc, tf = _odom_poses(clean_out), _odom_poses(fault_out)
    common = sorted(set(tc) & set(tf))
    if common:
        s = common[0]
        faultodom_T_cleanodom = tf[s] @ invert(tc[s])
    else:  # no common stamp (e.g. a re-timed sequence): same first frame, same odom frame
        faultodom_T_cleanodom = np.eye(4)
    q = pts @ faultodom_T_cleanodom.T
    cost = published_dropoff_cost(fault)
    fres = float(fault["resolution"])
    fx, fy = fault["origin_xy"]
    col = np.floor((q[:, 0] - fx) / fres).astype(int)
    row = np.floor((q[:, 1] - fy) / fres).astype(int)
    inside = (row >= 0) & (row < cost.shape[0]) & (col >= 0) & (col < cost.shape[1])
    vals = np.full(len(q), UNKNOWN, np.int64)
    vals[inside] = cost[row[inside], col[inside]]
    freed = vals == 0
    false_alarm = 0
    if scene is not None and freed.any():
        xy_w = pts[freed][:, :2] @ world_T_odom(scene, clean_out)[:2, :2].T + world_T_odom(scene, clean_out)[:2, 3]
        false_alarm = int(np.sum(edge_distance(xy_w) > res))
    return Comparison(
        clean_lethal=len(q),
        lethal=int(np.sum(vals == LETHAL)),
        unknown=int(np.sum(vals == UNKNOWN)),
        graded=int(np.sum((vals > 0) & (vals < LETHAL))),
        free=int(np.sum(vals == 0)),
        free_interior=int(np.sum((vals == 0) & interior)),
        free_false_alarm=false_alarm,
    )
