"""Attribute the VO's drop-off loss to pose components: run ``fused_vo`` with chosen components of each VO pose
replaced by the ground truth's, one (or all but one) at a time.

Run (from the repository root)::

    PYTHONPATH=. python3 tests/cues/diag_vo_gt_swap.py --seeds 1000,1013 --swaps none pitch all all-pitch \
        --out /tmp/swap [--config fused_vo] [--jobs 2]

A swap names the components taken from the ground truth, joined by ``+`` (``pitch+z``), or ``all-<c>[-<c>]``
for all but those: ``x`` / ``y`` (odom position on the floor), ``z`` (the base's height: the seat's bob, 0 in
the default VO), ``yaw``, ``pitch``, ``roll`` (``odom_T_base = T(x, y, z) R_z(yaw) R_y(pitch) R_x(roll)``).
``none`` is the harness's control (the VO's poses recomposed: it must score as ``fused_vo``). A suffix ``@vouch``
(``all@vouch``, ``none@vouch``) also marks every estimate the VO refused (``valid=False``: the motion prior's
prediction) as vouched, so the sweep uses those frames too (with the VO's covariance of the refused frame, whose pitch
sigma is ``pitch_max``); ``@trust`` does the same and gives those frames the ground-truth source's covariance
(``ExternalPosesConfig``'s 2 mm / 0.5 mrad), so ``all@trust`` is the ground-truth run in the VO's odom frame;
``@trust<N>`` (``none@trust3``) trusts only the first N refused frames of each run of refusals.

The VO's odom frame is the floor-aligned frame under the base at its first estimate (``odom_T_base = planar
[R_y(p) | (0, 0, l)]``, the pitch absolute on the floor); the ground truth is put in the same convention:
``odom_T_base_gt = world_T_odom^-1 world_T_base`` with ``world_T_odom`` the planar (x, y, yaw, z = 0) pose of the
true base at the chain's first estimate, so the true pitch is absolute too. Everything else of the VO's
estimate is kept: which frames it refuses (no estimate, or ``valid=False``), its covariance and info (anchoring),
so ``all`` differs from ``fused_multibaseline`` (ground-truth poses) only by the refusals, the covariance and the
odom frame's first-frame nod. ``prev_T_curr`` is recomposed from the mixed poses (``odom_T_prev^-1 odom_T_curr``).
Only a config without ``anchor_pitch_repose`` (no ``base_T_reposed``) is supported.

The patch is applied in the worker process (spawned), to ``OdometryChain.update``; a diagnostic, not a source.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from monohazard.bench.run import _config_path, _score_scene, default_cache
from monohazard.sim.suites import SUITE_RENDER, cached_scene_dir

FloatArray = NDArray[np.float64]
COMPONENTS = ("x", "y", "z", "yaw", "pitch", "roll")


def parse_swap(swap: str) -> frozenset[str]:
    """The components a swap name takes from the ground truth (see the module docstring; ``@vouch`` aside)."""
    swap = swap.partition("@")[0]
    if swap == "none":
        return frozenset()
    if swap.startswith("all"):
        out = set(COMPONENTS)
        for c in swap.split("-")[1:]:
            if c not in COMPONENTS:
                raise SystemExit(f"diag_vo_gt_swap: unknown component {c!r} in {swap!r}")
            out.discard(c)
        return frozenset(out)
    parts = set(swap.split("+"))
    bad = parts - set(COMPONENTS)
    if bad:
        raise SystemExit(f"diag_vo_gt_swap: unknown components {sorted(bad)} in {swap!r}")
    return frozenset(parts)


def decompose(T: FloatArray) -> dict[str, float]:
    """(4, 4) pose -> x, y, z (m) and ZYX Euler yaw, pitch, roll (rad): ``T = T(x,y,z) R_z R_y R_x``."""
    yaw, pitch, roll = Rotation.from_matrix(T[:3, :3]).as_euler("ZYX")
    return {"x": T[0, 3], "y": T[1, 3], "z": T[2, 3], "yaw": yaw, "pitch": pitch, "roll": roll}


def compose(c: dict[str, float]) -> FloatArray:
    """Inverse of :func:`decompose`."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("ZYX", [c["yaw"], c["pitch"], c["roll"]]).as_matrix()
    T[:3, 3] = [c["x"], c["y"], c["z"]]
    return T


def planar(T: FloatArray) -> FloatArray:
    """The planar part (x, y, yaw; z = 0, no pitch or roll) of a world pose (4, 4)."""
    c = decompose(T)
    return compose({**c, "z": 0.0, "pitch": 0.0, "roll": 0.0})


def install(swap: frozenset[str], vouch: str = "") -> None:
    """Patch ``OdometryChain.update`` in this process to return the mixed poses."""
    from monohazard.odometry.chain import OdometryChain
    from monohazard.odometry.visual import VisualOdometry

    orig = getattr(OdometryChain, "_swap_orig_update", OdometryChain.update)
    OdometryChain._swap_orig_update = orig  # type: ignore[attr-defined]
    orig_reset = getattr(OdometryChain, "_swap_orig_reset", OdometryChain.reset)
    OdometryChain._swap_orig_reset = orig_reset  # type: ignore[attr-defined]

    def reset(self: Any) -> None:
        orig_reset(self)
        self._swap_world_T_odom = None
        self._swap_poses = {}
        self._swap_last = None
        self._swap_refused_run = 0

    def update(self: Any, frame: Any) -> Any:
        est = orig(self, frame)
        if est is None:
            return None
        if est.base_T_reposed is not None:
            raise SystemExit("diag_vo_gt_swap: base_T_reposed (anchor_pitch_repose) is not supported")
        if frame.world_T_cam is None:
            raise SystemExit(f"diag_vo_gt_swap: frame {frame.index} has no ground-truth pose")
        vo = next(s for s in self.sources if isinstance(s, VisualOdometry))
        world_T_base = np.asarray(frame.world_T_cam @ np.linalg.inv(vo.base_T_cam), np.float64)
        if getattr(self, "_swap_world_T_odom", None) is None:
            self._swap_world_T_odom = planar(world_T_base)
            self._swap_poses, self._swap_last = {}, None
        gt = decompose(np.linalg.inv(self._swap_world_T_odom) @ world_T_base)
        mine = decompose(np.asarray(est.odom_T_base, np.float64))
        odom_T_base = compose({k: (gt[k] if k in swap else mine[k]) for k in COMPONENTS})
        ref = est.prev_index if est.prev_index in self._swap_poses else self._swap_last
        # prev_T_curr = odom_T_prev^-1 odom_T_curr
        prev_T_curr = np.eye(4) if ref is None else np.linalg.inv(self._swap_poses[ref]) @ odom_T_base
        self._swap_poses[frame.index] = odom_T_base
        self._swap_last = frame.index
        if len(self._swap_poses) > 400:
            for k in sorted(self._swap_poses)[:100]:
                del self._swap_poses[k]
        self._swap_refused_run = 0 if est.valid else getattr(self, "_swap_refused_run", 0) + 1
        limit = int(vouch[5:]) if vouch.startswith("trust") and vouch[5:] else None
        if vouch and not est.valid and (limit is None or self._swap_refused_run <= limit):
            cov = np.diag([0.002**2] * 3 + [0.0005**2] * 3) if vouch.startswith("trust") else est.covariance
            return replace(est, odom_T_base=odom_T_base, prev_T_curr=prev_T_curr, valid=True, reason="", covariance=cov)
        return replace(est, odom_T_base=odom_T_base, prev_T_curr=prev_T_curr)

    OdometryChain.update = update  # type: ignore[method-assign]
    OdometryChain.reset = reset  # type: ignore[method-assign]


def work(scene_dir: Path, swap: str, cfg_path: str, out: Path) -> list[tuple[str, Any, dict[str, Any]]]:
    """One scene with one swap (in a spawned worker)."""
    install(parse_swap(swap), swap.rpartition("@")[2] if "@" in swap else "")
    return _score_scene(scene_dir, scene_dir.name, [(f"swap_{swap}", cfg_path)], out, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", required=True)
    ap.add_argument("--swaps", nargs="+", required=True)
    ap.add_argument("--config", default="fused_vo")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    for s in a.swaps:
        parse_swap(s)
    src = Path(str(_config_path(a.config))).read_text()
    a.out.mkdir(parents=True, exist_ok=True)
    cfgs = {}
    for s in a.swaps:  # one config text per swap, so the score cache tells them apart
        p = a.out / f"swap_{s}.yaml"
        p.write_text(f"# diag_vo_gt_swap: {a.config} with ground truth for {s}\n{src}")
        cfgs[s] = str(p)
    render = SUITE_RENDER.get("train", {})
    dirs = [cached_scene_dir("random", int(x), default_cache(), **render) for x in a.seeds.split(",")]
    thr = float(np.log(0.8 / 0.2))
    with ProcessPoolExecutor(max_workers=a.jobs, mp_context=mp.get_context("spawn")) as pool:
        futs = {(d, s): pool.submit(work, d, s, cfgs[s], a.out) for s in a.swaps for d in dirs}
        rows = {k: f.result() for k, f in futs.items()}
    summary: dict[str, Any] = {}
    for s in a.swaps:
        t = np.zeros(6)
        per = {}
        for d in dirs:
            name, sc, _ = rows[(d, s)][0]
            if isinstance(sc, str):
                per[d.name[:11]] = sc
                continue
            dr = sc.dropoff
            t[:4] += [(dr.recall or 0.0) * dr.positives, dr.positives, (dr.precision or 0.0) * dr.lethal, dr.lethal]
            fa = None
            if sc.false_alarm_rate is not None and sc.free_observed:
                z = np.load(a.out / name / d.name / "cells.npz")
                fd = int((z["dropoff_L"] >= thr).sum())
                t[4:] += [fd, sc.free_observed]
                fa = 100 * fd / sc.free_observed
            per[d.name[:11]] = {"R": dr.recall, "P": dr.precision, "pos": dr.positives, "FA_pct": fa}
            r = "-" if dr.recall is None else f"{dr.recall:.2f}"
            p = "-" if dr.precision is None else f"{dr.precision:.2f}"
            print(f"swap_{s:20s} {d.name[:11]} drop R {r} P {p} (pos {dr.positives}) FA {fa}")
        r, p = t[0] / max(t[1], 1), t[2] / max(t[3], 1)
        summary[s] = {"R": r, "P": p, "FA_pct": 100 * t[4] / max(t[5], 1), "per": per}
        print(f"TOTAL swap_{s:20s} drop R {r:.3f} P {p:.3f} FA {summary[s]['FA_pct']:.2f} %")
    (a.out / "swap_summary.json").write_text(json.dumps(summary, indent=1, default=float))


if __name__ == "__main__":
    main()
