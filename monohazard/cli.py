"""The ``monohazard`` command line. Heavy modules are imported inside each command."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from pathlib import Path


def _cmd_run(args: argparse.Namespace) -> int:
    from monohazard.config import default_config_path, load_config
    from monohazard.fusion.runner import run_sequence

    loaded = load_config(args.config or default_config_path())
    summary = run_sequence(
        args.input, loaded, args.out, max_frames=args.max_frames, progress=not args.quiet, overwrite=args.overwrite
    )
    print(f"monohazard run: {summary.line()}; maps in {args.out}")
    if summary.exit_signal is not None:
        return 128 + summary.exit_signal  # the shell's convention: 130 for SIGINT, 143 for SIGTERM
    return 0


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 0, got {value}")
    return value


def _cmd_cues(args: argparse.Namespace) -> int:
    from monohazard.cues.errors import PluginError
    from monohazard.cues.registry import default_registry

    reg = default_registry()
    for name in reg.names():
        try:
            cls = reg.get(name)
        except PluginError as exc:
            print(f"{name}  (broken plugin: {exc})")
            continue
        doc = (cls.__doc__ or "").strip().splitlines()
        print(f"{name}  ({cls.__module__}.{cls.__qualname__}){'  [needs motion]' if cls.needs_motion else ''}")
        if doc:
            print(f"    {doc[0]}")
        for fname, field in cls.Config.model_fields.items():
            default = field.default if field.default_factory is None else "(nested)"
            desc = f"  -- {field.description}" if field.description else ""
            print(f"    {fname}: {default!r}{desc}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="monohazard", description="Monocular drop-off and overhang hazard maps.")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run the pipeline over an image folder or TUM RGB-D style folder")
    r.add_argument("input", type=Path)
    r.add_argument("--config", type=Path, default=None, help="YAML config (default: configs/default.yaml)")
    r.add_argument("--out", type=Path, required=True, help="output folder")
    r.add_argument("--max-frames", type=_non_negative_int, default=None, help="stop after this many frames")
    r.add_argument(
        "--overwrite", action="store_true", help="replace the outputs of an earlier run in --out (default: refuse)"
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)

    c = sub.add_parser("cues", help="list the registered cues and their config fields")
    c.set_defaults(func=_cmd_cues)

    _add_optional(sub)
    return p


def _add_optional(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Sub-commands of the simulator, the benchmark and the ROS node.

    Their parser modules import nothing heavy (MuJoCo, GTSAM, rospy... are imported when a
    command runs), so an ImportError here is a broken installation and is not hidden: a
    sub-command must never vanish silently.
    """
    from monohazard.bench.cli import add_bench_parsers
    from monohazard.ros.cli import add_ros_parser
    from monohazard.sim.cli import add_render_parser

    add_render_parser(sub)
    add_bench_parsers(sub)
    add_ros_parser(sub)


def main(argv: Sequence[str] | None = None) -> int:
    from monohazard.errors import MonohazardError

    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return int(args.func(args))
    except MonohazardError as exc:
        print(f"monohazard: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("monohazard: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
