"""``monohazard bench`` and ``monohazard demo`` (imports are lazy)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_bench_parsers(sub: Any) -> None:
    b = sub.add_parser("bench", help="score configurations on a suite of rendered scenes")
    b.add_argument(
        "--suite",
        default="smoke",
        help="validation (report), train (tune), smoke (CI), standard / smoke_legacy (legacy look)",
    )
    b.add_argument("--jobs", type=int, default=1, help="processes for rendering and scoring (default 1)")
    b.add_argument("--configs", nargs="*", default=None, help="names in configs/bench/ (default: all)")
    b.add_argument("--out", type=Path, default=Path("bench_out"))
    b.add_argument("--cache", type=Path, default=None, help="scene render cache (default ~/.cache/monohazard/scenes)")
    b.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1: single core; -1: OpenCV default)")
    b.add_argument("--max-scenes", type=int, default=None)
    b.set_defaults(func=_cmd_bench)

    k = sub.add_parser("soak", help="run many frames of a scene and report memory over time")
    k.add_argument("scene", type=Path, help="a sequence folder (e.g. a rendered scene)")
    k.add_argument("--config", type=Path, default=None, help="default: configs/default.yaml")
    k.add_argument("--frames", type=int, default=10_000)
    k.add_argument("--every", type=int, default=500)
    k.add_argument("--trace-heap", action="store_true", help="also trace the Python heap (slow)")
    k.set_defaults(func=_cmd_soak)

    d = sub.add_parser("demo", help="render the built-in demo scene, run the full pipeline, write maps and a video")
    d.add_argument("--out", type=Path, default=Path("demo_out"))
    d.add_argument("--config", type=Path, default=None, help="default: configs/default.yaml")
    d.add_argument("--frames", type=int, default=None, help="limit the number of frames")
    d.set_defaults(func=_cmd_demo)


def _cmd_bench(args: argparse.Namespace) -> int:
    from monohazard.bench.run import format_table, run_bench, write_json

    args.out.mkdir(parents=True, exist_ok=True)
    results = run_bench(
        args.suite, args.configs, args.out, args.cache, args.threads, args.max_scenes, jobs=args.jobs
    )
    table = format_table(results, threads=args.threads)
    print(table)
    (args.out / "table.md").write_text(table + "\n")
    write_json(results, args.out / "results.json")
    print(f"\nmonohazard bench: {len(results)} configurations on suite {args.suite!r}; {args.out / 'results.json'}")
    return 0


def _cmd_soak(args: argparse.Namespace) -> int:
    from monohazard.bench.soak import format_rows, soak
    from monohazard.config import default_config_path, load_config

    print(
        format_rows(
            soak(
                args.scene, load_config(args.config or default_config_path()), args.frames, args.every, args.trace_heap
            )
        )
    )
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from monohazard.bench.demo import run_demo

    print(run_demo(args.out, args.config, args.frames))
    return 0
