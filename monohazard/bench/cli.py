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
        help="validation (report; stratified), train (tune), smoke (CI), "
        "validation_v1 / standard / smoke_legacy (legacy)",
    )
    b.add_argument("--jobs", type=int, default=1, help="processes for rendering and scoring (default 1)")
    b.add_argument("--configs", nargs="*", default=None, help="names in configs/bench/ (default: all)")
    b.add_argument("--out", type=Path, default=Path("bench_out"))
    b.add_argument("--cache", type=Path, default=None, help="scene render cache (default ~/.cache/monohazard/scenes)")
    b.add_argument("--threads", type=int, default=1, help="OpenCV threads (default 1: single core; -1: OpenCV default)")
    b.add_argument("--max-scenes", type=int, default=None)
    b.add_argument(
        "--fps",
        type=float,
        nargs="+",
        default=None,
        help="render and score every scene at each of these frame rates (same room, path and look; "
        "suite train_fps does 10 15 30 by itself) and print recall per frame rate",
    )
    b.set_defaults(func=_cmd_bench)

    c = sub.add_parser(
        "calibrate",
        help="fit each cue's per-class weight on a suite (train) and write a fused configuration",
    )
    c.add_argument("--suite", default="train", help="suite to fit on (default train; never validation)")
    c.add_argument("--base", type=Path, default=None, help="config to re-weight (default configs/default.yaml)")
    c.add_argument("--write", type=Path, default=None, help="output (default configs/bench/fused_calibrated.yaml)")
    c.add_argument("--out", type=Path, default=Path("calibrate_out"), help="bench outputs of the single-cue runs")
    c.add_argument("--cache", type=Path, default=None)
    c.add_argument("--jobs", type=int, default=1)
    c.add_argument("--max-scenes", type=int, default=None)
    c.set_defaults(func=_cmd_calibrate)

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
    if args.fps is not None and not all(f > 0 for f in args.fps):
        from monohazard.errors import ConfigError

        raise ConfigError("--fps", f"expected frame rates > 0 Hz, got {args.fps}")
    variants = [{"fps": float(f)} for f in args.fps] if args.fps else None
    results = run_bench(
        args.suite, args.configs, args.out, args.cache, args.threads, args.max_scenes, jobs=args.jobs, variants=variants
    )
    from monohazard.bench.breakdown import breakdown, breakdown_json, format_breakdown, variant_table, worst_factors
    from monohazard.bench.calibration import format_ece, write_calibration

    table = format_table(results, threads=args.threads)
    rows = breakdown(results)
    parts = [table]
    per_fps = variant_table(results, "fps")
    if per_fps:
        parts += ["", f"Drop-off recall per frame rate, same scenes (suite {args.suite}):", "", per_fps]
    if any(r.value != r.config for r in rows):
        parts += ["", f"Per-factor breakdown (suite {args.suite}):", "", format_breakdown(rows)]
        for r in results:
            worst = worst_factors(rows, r.name)
            if worst:
                parts.append(f"\n{r.name}, worst factors: " + "; ".join(worst))
    cal = write_calibration(results, args.out, args.suite)
    if cal["configs"]:
        parts += ["", f"Calibration (suite {args.suite}; reliability diagrams in {args.out / 'calibration'}):", ""]
        parts.append(format_ece(cal))
    text = "\n".join(parts)
    print(text)
    (args.out / "table.md").write_text(text + "\n")
    write_json(results, args.out / "results.json", breakdown_json(rows))
    print(f"\nmonohazard bench: {len(results)} configurations on suite {args.suite!r}; {args.out / 'results.json'}")
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from monohazard.bench.calibration import calibrated_config, fit_weights
    from monohazard.bench.run import BENCH_CONFIGS, run_bench
    from monohazard.errors import ConfigError

    if args.suite in ("validation", "validation_v1"):
        raise ConfigError("--suite", f"calibrating on {args.suite!r} would tune on a reported split; use train")
    from monohazard.config import default_config_path

    base = args.base or default_config_path()
    import yaml

    try:  # the enabled cues (a disabled entry of the base stays as it is)
        cues = [
            str(c.get("cue", c.get("name")))
            for c in yaml.safe_load(base.read_text())["cues"]
            if c.get("enabled", True)
        ]
    except (OSError, KeyError, TypeError, AttributeError) as exc:
        raise ConfigError(base, f"cannot read the cue list: {exc}") from exc
    single = [c for c in cues if (BENCH_CONFIGS / f"{c}.yaml").exists()]
    if not single:
        raise ConfigError(base, f"no single-cue configuration in {BENCH_CONFIGS} for cues {cues}")
    args.out.mkdir(parents=True, exist_ok=True)
    results = run_bench(args.suite, single, args.out, args.cache, 1, args.max_scenes, jobs=args.jobs)
    per_cue = {r.name: r for r in results if r.scenes}
    weights = fit_weights(per_cue)
    n = len(next(iter(per_cue.values())).scenes) if per_cue else 0
    header = (
        f"# {base.stem} with per-class cue weights fitted by `monohazard calibrate --suite {args.suite}`\n"
        f"# (logistic fit of the single-cue final maps on {n} scenes of split '{args.suite}'; never validation).\n"
    )
    target = args.write or BENCH_CONFIGS / "fused_calibrated.yaml"
    target.write_text(calibrated_config(base, weights, header))
    print(f"monohazard calibrate: weights {weights}; wrote {target}")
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
