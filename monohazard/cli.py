"""The ``monohazard`` command line. Heavy modules are imported inside each command."""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Sequence
from pathlib import Path


def _reader_flags(args: argparse.Namespace) -> dict[str, object]:
    """The reader flags given on the command line (None: not given, the config decides)."""
    keys: tuple[str, ...] = ("format", "image_topic", "camera_info_topic", "depth_topic", "odom_topic")
    keys = (*keys, "odometry", "base_frame", "odom_frame", "camera_frame")
    return {k: getattr(args, k) for k in keys}


def _cmd_run(args: argparse.Namespace) -> int:
    from monohazard.config import default_config_path, load_config
    from monohazard.fusion.runner import run_sequence
    from monohazard.io.readers.prepare import reader_options
    from monohazard.run_outputs import FrameOutputs

    loaded = load_config(args.config or default_config_path())
    fmt, opts = reader_options(loaded, **_reader_flags(args))
    mcap = None if args.mcap is None else (args.mcap if args.mcap != Path("-") else args.out / "hazards")
    with FrameOutputs(
        args.out,
        mcap_path=mcap,
        overlay=args.overlay,
        overlay_every=args.overlay_every,
        path_every=args.path_every,
        path_max_poses=args.path_max_poses,
    ) as outputs:
        summary = run_sequence(
            args.input,
            loaded,
            args.out,
            max_frames=args.max_frames,
            progress=not args.quiet,
            on_frame=outputs if (mcap is not None or args.overlay) else None,
            input_format=fmt,
            reader_options=opts,
            overwrite=args.overwrite,
        )
    first, _, warnings = summary.line().partition("\n")  # the WARNING lines go after the summary
    print(f"monohazard run: {first}; maps in {args.out}" + (f"\n{warnings}" if warnings else ""))
    for w in summary.warnings:
        print(f"monohazard: WARNING: {w}", file=sys.stderr)
    if summary.exit_signal is not None:
        return 128 + summary.exit_signal  # the shell's convention: 130 for SIGINT, 143 for SIGTERM
    return 0


def _cmd_inspect(args: argparse.Namespace) -> int:
    from monohazard.config import load_config
    from monohazard.io.readers.detect import detect_format, open_source
    from monohazard.io.readers.prepare import reader_options

    fmt_cfg, opts = reader_options(load_config(args.config) if args.config else None, **_reader_flags(args))
    fmt = fmt_cfg or detect_format(args.input)
    src = open_source(args.input, fmt, opts)
    try:
        describe = getattr(src, "describe", None)
        lines = list(describe()) if callable(describe) else [f"format: {fmt}", f"frames: {len(src)}"]
        cam = src.camera()
        if cam is not None:
            dist = f", {cam.distortion_model} {list(cam.dist)}" if cam.has_distortion else ", no distortion"
            lines.append(
                f"intrinsics: fx={cam.fx:.2f} fy={cam.fy:.2f} cx={cam.cx:.2f} cy={cam.cy:.2f} "
                f"{cam.width}x{cam.height}{dist}"
            )
        m = src.mounting()
        if m is not None:
            lines.append(
                f"mounting: height {m.height:.3f} m, pitch {m.pitch:.4f}, roll {m.roll:.4f}, yaw {m.yaw:.4f} rad, "
                f"x {m.x:.3f}, y {m.y:.3f} m"
            )
        print(f"{args.input}:")
        for line in lines:
            print(f"  {line}")
    finally:
        close = getattr(src, "close", None)
        if callable(close):
            close()
    return 0


def _add_reader_flags(p: argparse.ArgumentParser) -> None:
    from monohazard.io.readers.detect import FORMATS

    p.add_argument("--format", choices=FORMATS, default=None, help="input format (default: config, else detected)")
    g = p.add_argument_group("bag topics and frames (ROS 1 .bag, ROS 2 .db3 / .mcap)")
    g.add_argument("--image-topic", default=None, help="sensor_msgs/Image or CompressedImage topic")
    g.add_argument("--camera-info-topic", default=None, help="sensor_msgs/CameraInfo topic")
    g.add_argument("--depth-topic", default=None, help="depth Image topic (16UC1 mm / 32FC1 m), for depth_oracle")
    g.add_argument("--odom-topic", default=None, help="nav_msgs/Odometry topic (external poses)")
    g.add_argument(
        "--odometry", choices=("auto", "topic", "tf", "none"), default=None, help="external poses from (default auto)"
    )
    g.add_argument("--base-frame", default=None, help="robot base frame in tf (default base_link)")
    g.add_argument("--odom-frame", default=None, help="odometry frame in tf (default odom)")
    g.add_argument("--camera-frame", default=None, help="camera optical frame in tf (default: the images' frame_id)")


def _whole_number_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type`` for whole numbers >= ``minimum`` (one-line errors naming the value)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"expected a whole number >= {minimum}, got {value}")
        return value

    return parse


_non_negative_int = _whole_number_at_least(0)
_positive_int = _whole_number_at_least(1)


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

    r = sub.add_parser(
        "run", help="run the pipeline over a folder (TUM, images, EuRoC, KITTI), a bag (.bag/.db3/.mcap) or a video"
    )
    r.add_argument("input", type=Path)
    r.add_argument("--config", type=Path, default=None, help="YAML config (default: configs/default.yaml)")
    r.add_argument("--out", type=Path, required=True, help="output folder")
    r.add_argument("--max-frames", type=_non_negative_int, default=None, help="stop after this many frames")
    r.add_argument(
        "--overwrite", action="store_true", help="replace the outputs of an earlier run in --out (default: refuse)"
    )
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument(
        "--mcap",
        type=Path,
        nargs="?",
        const=Path("-"),
        default=None,
        help="write per-frame OccupancyGrid / Path / tf (/ overlay) messages: FILE.mcap, or a folder that "
        "becomes a ROS 2 bag (no value: OUT/hazards/, i.e. hazards_0.mcap + metadata.yaml)",
    )
    r.add_argument("--overlay", action="store_true", help="write overlay/NNNNNN.jpg pictures and maps/hazards.png")
    r.add_argument("--overlay-every", type=_positive_int, default=1, help="overlay picture every N frames")
    r.add_argument(
        "--path-every", type=_positive_int, default=1, help="--mcap: write /hazards/path every N frames (default 1)"
    )
    r.add_argument(
        "--path-max-poses",
        type=_positive_int,
        default=1000,
        help="--mcap: /hazards/path holds the last N poses (default 1000; the message stays bounded)",
    )
    _add_reader_flags(r)
    r.set_defaults(func=_cmd_run)

    i = sub.add_parser("inspect", help="what an input holds: format, topics, frames, camera, mounting, poses")
    i.add_argument("input", type=Path)
    i.add_argument("--config", type=Path, default=None, help="YAML config whose input section applies")
    _add_reader_flags(i)
    i.set_defaults(func=_cmd_inspect)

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
