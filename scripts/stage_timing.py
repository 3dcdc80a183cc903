"""Per-stage CPU time of the pipeline on rendered scenes: prints a table (ms per frame by stage).

Frames are read and decoded before timing (decoding is excluded, as in the bench), OpenCV and
BLAS run on one thread, and each stage's cost is the calling thread's CPU time
(``time.thread_time``, :class:`monohazard.fusion.timing.StageTimer.cpu`): time spent waiting for
a core on a shared machine is not counted. Wall-clock ms are printed beside it. With several
configurations the runs are interleaved scene by scene and round by round, so that both see
the same load.

Usage (from the repository root)::

    python3 scripts/stage_timing.py --suite standard --configs configs/default.yaml configs/bench/paper.yaml
    python3 scripts/stage_timing.py --scenes ~/.cache/monohazard/scenes/random_1000_* --rounds 3
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from collections import defaultdict  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from monohazard.config import LoadedConfig, load_config  # noqa: E402
from monohazard.frame import Frame  # noqa: E402
from monohazard.fusion.pipeline import HazardPipeline  # noqa: E402
from monohazard.io.sequence import Sequence  # noqa: E402


def suite_dirs(name: str, max_scenes: int | None) -> list[Path]:
    """The cached render folders of the first ``max_scenes`` scenes of suite ``name`` (rendered if missing)."""
    from monohazard.bench.run import default_cache
    from monohazard.sim.suites import SUITE_RENDER, ensure_scene, suite

    scenes = suite(name)[:max_scenes]
    return [ensure_scene(k, s, default_cache(), **SUITE_RENDER.get(name, {})) for k, s in scenes]


def load_frames(scene: Path, max_frames: int | None) -> tuple[Sequence, list[Frame]]:
    seq = Sequence(scene)
    entries = seq.entries[:max_frames]
    return seq, [seq.read(e) for e in entries]


def run_once(loaded: LoadedConfig, seq: Sequence, frames: list[Frame]) -> HazardPipeline:
    """The pipeline after one pass over ``frames`` (its ``timer`` holds the seconds per stage)."""
    camera = loaded.config.camera.resolve(loaded.source, seq.root)
    mounting = loaded.config.mounting.resolve(seq.mounting())
    pipe = HazardPipeline(loaded, camera, mounting)
    for f in frames:
        pipe.process(f)
    return pipe


def save_grids(pipe: HazardPipeline, path: Path) -> None:
    """The final log-odds and observed masks of both layers (to compare code versions cell by cell)."""
    arrays: dict[str, np.ndarray[Any, Any]] = {}
    for h, grid in pipe.grid.logodds.items():
        arrays[f"{h.value}_logodds"] = grid
        arrays[f"{h.value}_observed"] = pipe.grid.observed[h]
    arrays["origin"] = np.array([pipe.grid.window.origin_i, pipe.grid.window.origin_j])
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **arrays)  # type: ignore[arg-type]  # numpy stubs match ** to allow_pickle


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--suite", help="bench suite (standard, train, validation, smoke)")
    src.add_argument("--scenes", nargs="+", type=Path, help="sequence folders")
    ap.add_argument("--max-scenes", type=int, default=None)
    ap.add_argument("--max-frames", type=int, default=None, help="frames per scene")
    ap.add_argument("--configs", nargs="+", default=["configs/default.yaml"], help="YAML configurations")
    ap.add_argument("--rounds", type=int, default=1, help="passes over every scene per configuration")
    ap.add_argument("--save-grids", type=Path, default=None, help="folder for CONFIG/SCENE.npz final grids")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    dirs = suite_dirs(args.suite, args.max_scenes) if args.suite else list(args.scenes)[: args.max_scenes]
    configs = [(Path(c).stem, load_config(Path(c))) for c in args.configs]
    cpu: dict[str, dict[str, float]] = {n: defaultdict(float) for n, _ in configs}
    wall: dict[str, dict[str, float]] = {n: defaultdict(float) for n, _ in configs}
    frames_done = dict.fromkeys(cpu, 0)
    for scene in dirs:
        seq, frames = load_frames(scene, args.max_frames)
        for _ in range(args.rounds):
            for name, loaded in configs:
                pipe = run_once(loaded, seq, frames)
                for k, v in pipe.timer.cpu.items():
                    cpu[name][k] += v
                for k, v in pipe.timer.total.items():
                    wall[name][k] += v
                if args.save_grids is not None:
                    save_grids(pipe, args.save_grids / name / f"{scene.name}.npz")
                frames_done[name] += len(frames)
        print(f"# {scene.name}: {len(frames)} frames x {args.rounds} round(s)", file=sys.stderr)
    stages = sorted({k for n in cpu for k in cpu[n]}, key=lambda k: -max(cpu[n].get(k, 0.0) for n in cpu))
    names = [n for n, _ in configs]
    print(f"scenes: {len(dirs)}, frames per configuration: {frames_done[names[0]]}, OpenCV threads: 1")
    print("ms/frame by stage: CPU (thread_time) / wall")
    print("| stage | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))

    def cell(n: str, k: str) -> str:
        f = max(frames_done[n], 1)
        return f"{1e3 * cpu[n].get(k, 0.0) / f:.2f} / {1e3 * wall[n].get(k, 0.0) / f:.2f}"

    for k in stages:
        print(f"| {k} | " + " | ".join(cell(n, k) for n in names) + " |")
    tot_c = {n: 1e3 * sum(v for k, v in cpu[n].items() if k != "output") / max(frames_done[n], 1) for n in names}
    tot_w = {n: 1e3 * sum(v for k, v in wall[n].items() if k != "output") / max(frames_done[n], 1) for n in names}
    print("| **total** | " + " | ".join(f"{tot_c[n]:.2f} / {tot_w[n]:.2f}" for n in names) + " |")
    fps = [f"{1e3 / tot_c[n]:.1f} / {1e3 / tot_w[n]:.1f}" for n in names]
    print("| **fps** (1000 / total) | " + " | ".join(fps) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
