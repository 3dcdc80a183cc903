"""``monohazard ros``: the live ROS 1 node's subcommand (wired in by monohazard/cli.py).

Building the parser imports nothing from ROS; rospy is imported when the command runs.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


def add_ros_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add the ``ros`` subcommand to an ``argparse`` subparsers object."""
    p: argparse.ArgumentParser = subparsers.add_parser(
        "ros",
        help="run the live ROS 1 node: image (+ camera_info, odom or tf) in, /hazards/* OccupancyGrids out",
        description=(
            "Live ROS 1 node (docs/ROS.md). After the options, ROS remappings (image:=/camera/image_raw) "
            "and private parameters (_pose_source:=tf, _grid/resolution:=0.1) as for any rospy node."
        ),
    )
    p.add_argument(
        "--config", type=Path, default=None, help="YAML config (default: ~config, else configs/default.yaml)"
    )
    p.add_argument("ros_args", nargs=argparse.REMAINDER, help="remappings name:=value and parameters _name:=value")
    p.set_defaults(func=run_ros)
    return p


def run_ros(args: argparse.Namespace) -> int:
    from monohazard.ros.ros1 import run_node

    return run_node(list(args.ros_args), args.config)
