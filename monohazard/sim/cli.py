"""``monohazard render``: the scene generator's subcommand (wired in by monohazard/cli.py).

Imports of the renderer are lazy so that building the parser needs neither MuJoCo nor GL.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_render_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``render`` subcommand to an ``argparse`` subparsers object.

    The parser's default ``func`` is :func:`run_render` (call ``args.func(args)``; it
    returns the exit code).
    """
    from monohazard.sim.scenes import KINDS

    p: argparse.ArgumentParser = subparsers.add_parser(
        "render",
        help="render a procedural ground-truth scene as a TUM RGB-D style folder",
        description="Render a procedural indoor scene (MuJoCo) with depth, poses and ground truth.",
    )
    p.add_argument("kind", nargs="?", default=None, help=f"scene kind: {', '.join(KINDS)}")
    p.add_argument(
        "--suite",
        default=None,
        help="render (or reuse) every scene of a suite into the cache instead (train, validation, ...)",
    )
    p.add_argument("--jobs", type=int, default=1, help="with --suite: render processes (default 1)")
    p.add_argument("--cache", type=Path, default=None, help="with --suite: cache (default ~/.cache/monohazard/scenes)")
    p.add_argument("--seed", type=int, default=0, help="scene seed (default 0)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default ./KIND_SEED)")
    p.add_argument(
        "--frames", type=int, default=None, help="number of frames (default: whole drive)"
    )
    p.add_argument("--fps", type=float, default=15.0, help="frame rate, Hz (default 15)")
    p.add_argument("--speed", type=float, default=0.7, help="forward speed, m/s (default 0.7)")
    p.add_argument(
        "--height", type=float, default=1.0, help="camera height above the floor, m (default 1.0)"
    )
    p.add_argument(
        "--pitch", type=float, default=0.0, help="downward camera pitch, degrees (default 0)"
    )
    p.add_argument(
        "--hfov", type=float, default=65.0, help="horizontal field of view, degrees (default 65)"
    )
    p.add_argument("--size", default="640x480", help="image size WxH in pixels (default 640x480)")
    p.add_argument("--no-masks", action="store_true", help="do not write per-pixel masks")
    p.set_defaults(func=run_render)
    return p


def run_render(args: argparse.Namespace) -> int:
    """Execute ``monohazard render`` (errors are ConfigError with a clear message)."""
    import time

    from monohazard.errors import ConfigError
    from monohazard.sim.render import render_sequence
    from monohazard.sim.scenes import make_scene

    if args.suite is not None:
        return _render_suite(args.suite, args.cache, args.jobs)
    if args.kind is None:
        raise ConfigError("render", "give a scene kind (e.g. stairs) or --suite NAME")
    scene = make_scene(args.kind, args.seed)
    try:
        w_s, h_s = str(args.size).lower().split("x")
        width, height = int(w_s), int(h_s)
    except ValueError as exc:
        raise ConfigError(
            "--size", f"expected WxH in pixels, e.g. 640x480, got {args.size!r}"
        ) from exc
    out = args.out if args.out is not None else Path(f"{args.kind}_{args.seed}")
    t0 = time.perf_counter()
    path = render_sequence(
        scene,
        out,
        n_frames=args.frames,
        fps=args.fps,
        speed=args.speed,
        camera_height=args.height,
        pitch_deg=args.pitch,
        hfov_deg=args.hfov,
        width=width,
        height=height,
        masks=not args.no_masks,
    )
    n = sum(1 for _ in (path / "rgb").iterdir())
    dt = time.perf_counter() - t0
    print(
        f"wrote {n} frames of {args.kind} seed {args.seed} to {path} "
        f"in {dt:.1f} s ({n / max(dt, 1e-9):.1f} frames/s)"
    )
    return 0


def _render_suite(name: str, cache: Path | None, jobs: int) -> int:
    """Render suite ``name`` into the cache; print wall time, summed per-scene CPU time and the
    depth-residual verdicts. Returns 1 if a scene fails the residual check."""
    import json
    import resource
    import time

    import yaml

    from monohazard.bench.run import default_cache
    from monohazard.sim.suites import ensure_suite, suite_runs

    root = cache or default_cache()
    n_scenes = len(suite_runs(name))  # validates the name; one render per scene and variant
    t0 = time.perf_counter()
    dirs = ensure_suite(name, root, jobs=jobs)
    wall = time.perf_counter() - t0
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    own = resource.getrusage(resource.RUSAGE_SELF)
    cpu_now = children.ru_utime + children.ru_stime + own.ru_utime + own.ru_stime
    cpu_scenes, frames, bad = 0.0, 0, []
    for d in dirs:
        meta = yaml.safe_load((d / "sequence.yaml").read_text())
        cpu_scenes += float(meta.get("render_cpu_seconds") or 0.0)
        frames += int(meta.get("frames", 0))
        res = json.loads((d / "ground_truth" / "depth_residual.json").read_text())
        if not res.get("ok"):
            bad.append(f"{d.name} (p95 {res['residual']['p95']})")
    print(
        f"suite {name}: {n_scenes} scenes, {frames} frames in {root}; this run: wall {wall:.0f} s, "
        f"CPU {cpu_now:.0f} s (this process and its workers; 0 for scenes already cached)"
    )
    print(
        f"summed per-scene render CPU time (sequence.yaml render_cpu_seconds, as recorded when rendered): "
        f"{cpu_scenes:.0f} s = {cpu_scenes / max(frames, 1):.2f} s/frame; "
        f"on 2 idle cores ~{cpu_scenes / 2 / 60:.1f} min"
    )
    print("depth-residual check: " + ("every scene ok (p95 <= 1 cm)" if not bad else "FAILED: " + ", ".join(bad)))
    return 1 if bad else 0
