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
    p.add_argument("kind", help=f"scene kind: {', '.join(KINDS)}")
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
