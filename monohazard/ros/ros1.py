"""The rospy (ROS 1) front end of the hazard node: ``monohazard ros``.

Only message copying lives here; the logic is :class:`~monohazard.ros.core.HazardNodeCore`.

rospy is not on PyPI: Debian/Ubuntu install it for the system Python into
``/usr/lib/python3/dist-packages`` (``python3-rospy``). :func:`import_rospy` appends that
folder (or the folders in ``$MONOHAZARD_ROS_PYTHONPATH``) to the *end* of ``sys.path``, in
this process only, so the project's own numpy/OpenCV/PyYAML keep precedence and only the
ROS packages come from the system. The system Python and the project's must share the
minor version (compiled modules such as ``netifaces``); docs/ROS.md.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from monohazard.errors import MonohazardError
from monohazard.ros.core import FrameOutput, HazardNodeCore
from monohazard.ros.fields import GridFields, camera_from_info, decode_image, transform_from_pose

SYSTEM_ROS_PYTHONPATH = "/usr/lib/python3/dist-packages"
NODE_NAME = "monohazard"
LAYERS = ("dropoff", "overhang", "costmap")


class RosUnavailableError(MonohazardError):
    """rospy (or a message package) cannot be imported."""


def ros_python_paths() -> list[str]:
    """Folders searched for rospy: ``$MONOHAZARD_ROS_PYTHONPATH`` (os.pathsep-separated) or the system's."""
    env = os.environ.get("MONOHAZARD_ROS_PYTHONPATH")
    return [p for p in env.split(os.pathsep) if p] if env else [SYSTEM_ROS_PYTHONPATH]


def import_rospy() -> ModuleType:
    """Import rospy, appending the system ROS folders to ``sys.path`` when needed.

    Raises
    ------
    RosUnavailableError
        Naming the folders searched and the packages to install.
    """
    try:
        import rospy
    except ImportError:
        for p in ros_python_paths():
            if Path(p).is_dir() and p not in sys.path:
                sys.path.append(p)
        try:
            import rospy
        except ImportError as exc:
            version = f"{sys.version_info.major}.{sys.version_info.minor}"
            raise RosUnavailableError(
                f"cannot import rospy ({exc}) with Python {version} from {ros_python_paths()}: install ROS 1 "
                "(Debian: apt-get install ros-core python3-rospy python3-sensor-msgs python3-nav-msgs "
                "python3-tf2-msgs; scripts/setup.sh does) or set MONOHAZARD_ROS_PYTHONPATH"
            ) from exc
    module: ModuleType = rospy
    return module


class RospyLogHandler(logging.Handler):
    """Forwards Python ``logging`` records (the core's warnings) to rospy's log (console and /rosout)."""

    def __init__(self, rospy: Any) -> None:
        super().__init__()
        self.rospy = rospy

    def emit(self, record: logging.LogRecord) -> None:
        msg = f"{record.name}: {record.getMessage()}"
        if record.levelno >= logging.ERROR:
            self.rospy.logerr(msg)
        elif record.levelno >= logging.WARNING:
            self.rospy.logwarn(msg)
        elif record.levelno >= logging.INFO:
            self.rospy.loginfo(msg)
        else:
            self.rospy.logdebug(msg)


def route_logging_to_rospy(rospy: Any) -> None:
    """Send ``monohazard.*`` log records to rospy.

    ``rospy.init_node`` configures logging with ``logging.config.fileConfig``, which disables
    every logger that existed before (the core's module loggers); they are enabled again.
    """
    root = logging.getLogger("monohazard")
    for name, lg in logging.root.manager.loggerDict.items():
        if name.startswith("monohazard") and isinstance(lg, logging.Logger):
            lg.disabled = False
    root.disabled = False
    root.addHandler(RospyLogHandler(rospy))
    root.setLevel(logging.INFO)
    root.propagate = False


class Ros1HazardNode:
    """Subscriptions and publishers around a :class:`HazardNodeCore`.

    Subscribes (relative names, remap them): ``image`` (sensor_msgs/Image), ``camera_info``
    (sensor_msgs/CameraInfo, unless the config gives the intrinsics), ``odom``
    (nav_msgs/Odometry) or ``/tf`` (tf2_msgs/TFMessage). Publishes nav_msgs/OccupancyGrid on
    ``hazards/dropoff``, ``hazards/overhang``, ``hazards/costmap``, one of each per image.
    """

    def __init__(self, rospy: Any, core: HazardNodeCore) -> None:
        from nav_msgs.msg import OccupancyGrid, Odometry
        from sensor_msgs.msg import CameraInfo, Image
        from tf2_msgs.msg import TFMessage

        self.rospy = rospy
        self.core = core
        self.lock = threading.Lock()
        self._grid_type = OccupancyGrid
        self._frame_warned = False
        s = core.settings
        self.publishers = {layer: rospy.Publisher(f"hazards/{layer}", OccupancyGrid, queue_size=2) for layer in LAYERS}
        self.subscribers = [rospy.Subscriber("image", Image, self.on_image, queue_size=s.queue_size, buff_size=2**24)]
        if core.camera is None:
            self.subscribers.append(rospy.Subscriber("camera_info", CameraInfo, self.on_camera_info, queue_size=1))
        if s.pose_source == "odom":
            self.subscribers.append(rospy.Subscriber("odom", Odometry, self.on_odom, queue_size=100))
        elif s.pose_source == "tf":
            self.subscribers.append(rospy.Subscriber("/tf", TFMessage, self.on_tf, queue_size=100))

    # ------------------------------------------------------------------ callbacks
    def on_camera_info(self, msg: Any) -> None:
        topic = self._topic("camera_info")
        try:
            camera = camera_from_info(msg.width, msg.height, msg.K, msg.D, msg.distortion_model, topic)
            with self.lock:
                changed = self.core.set_camera(camera, topic)
        except MonohazardError as exc:
            # refused intrinsics: images stay dropped (counted) until a valid camera_info comes
            self.rospy.logerr_throttle(10.0, str(exc))
            return
        if changed:
            self.rospy.loginfo(
                "monohazard: camera %dx%d fx=%.2f distortion %s",
                camera.width,
                camera.height,
                camera.fx,
                f"{camera.distortion_model} (frames undistorted)" if camera.has_distortion else "none",
            )

    def on_odom(self, msg: Any) -> None:
        s = self.core.settings
        parent, child = msg.header.frame_id.lstrip("/"), msg.child_frame_id.lstrip("/")
        if parent != s.odom_frame or (child and child != s.base_frame):
            self.rospy.logerr_throttle(
                10.0,
                f"{self._topic('odom')}: pose of {child!r} in {parent!r}, expected {s.base_frame!r} in "
                f"{s.odom_frame!r} (set ~odom_frame / ~base_frame): ignored",
            )
            return
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        self._add_pose(msg.header.stamp, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w), self._topic("odom"))

    def on_tf(self, msg: Any) -> None:
        s = self.core.settings
        for tr in msg.transforms:
            if tr.header.frame_id.lstrip("/") == s.odom_frame and tr.child_frame_id.lstrip("/") == s.base_frame:
                t, q = tr.transform.translation, tr.transform.rotation
                self._add_pose(tr.header.stamp, (t.x, t.y, t.z), (q.x, q.y, q.z, q.w), "/tf")

    def _add_pose(self, stamp: Any, position: tuple[float, ...], xyzw: tuple[float, ...], source: str) -> None:
        try:
            odom_T_base = transform_from_pose(position, xyzw, source)
            with self.lock:
                outputs = self.core.add_pose(int(stamp.to_nsec()), odom_T_base)
                self._publish(outputs)
        except MonohazardError as exc:
            self.rospy.logerr_throttle(10.0, f"monohazard: {exc}")

    def on_image(self, msg: Any) -> None:
        topic = self._topic("image")
        try:
            bgr, gray = decode_image(msg.encoding, msg.height, msg.width, msg.step, bytes(msg.data), topic)
            with self.lock:
                outputs = self.core.add_image(int(msg.header.stamp.to_nsec()), bgr, gray, topic)
                self._publish(outputs)
        except MonohazardError as exc:
            # bad input (encoding, size), a cue failing on a frame: that image is lost, the node goes on
            self.rospy.logerr_throttle(10.0, f"monohazard: {exc}")

    # ------------------------------------------------------------------ output
    def _publish(self, outputs: list[FrameOutput]) -> None:
        for out in outputs:
            for g in out.grids:
                self.publishers[g.layer].publish(self.grid_message(g))

    def grid_message(self, g: GridFields) -> Any:
        msg = self._grid_type()
        secs, nsecs = g.stamp_secs_nsecs
        msg.header.stamp = self.rospy.Time(secs, nsecs)
        msg.header.frame_id = g.frame_id
        msg.info.map_load_time = msg.header.stamp
        msg.info.resolution = g.resolution
        msg.info.width, msg.info.height = g.width, g.height
        pos, ori = msg.info.origin.position, msg.info.origin.orientation
        pos.x, pos.y, pos.z = g.origin_xyz
        ori.x, ori.y, ori.z, ori.w = g.origin_xyzw
        msg.data = np.asarray(g.data, dtype=np.int8).tolist()
        return msg

    def _topic(self, name: str) -> str:
        return str(self.rospy.resolve_name(name))

    def write_outputs(self) -> None:
        """The final grids to ``~out`` (at shutdown), under the lock so no frame is half-integrated."""
        out = self.core.settings.out
        if out is None:
            return
        with self.lock:
            try:
                written = self.core.write_outputs(out)
            except OSError as exc:
                self.rospy.logerr(f"monohazard: cannot write the final maps to {out}: {exc}")
                return
        if written:
            self.rospy.loginfo(f"monohazard: final maps written to {out}")
        else:
            self.rospy.logwarn(f"monohazard: no frame processed, nothing written to {out}")

    def summary(self) -> str:
        c = self.core.counters
        return (
            f"monohazard: {c.processed} of {c.images} images processed; dropped {c.before_camera_info} before "
            f"camera_info, {c.stamp_rejected} with a bad stamp (non-finite, duplicated, backward), {c.wrong_size} "
            f"of the wrong size, {c.quality_rejected} by the image-quality gate; {c.without_pose} without a pose; "
            f"{len(self.core.pending)} still waiting for a pose; {c.time_jumps} restart(s) after the time jumped back"
        )


def run_node(argv: list[str], config: Path | None = None) -> int:
    """Start the node (blocks until shutdown). ``argv``: ROS remappings and ``_param:=value`` pairs."""
    rospy = import_rospy()
    rospy.init_node(NODE_NAME, argv=[NODE_NAME, *argv])
    route_logging_to_rospy(rospy)
    params = dict(rospy.get_param("~", {}))
    if config is not None:
        if "config" in params and Path(str(params["config"])) != config:
            raise MonohazardError(f"{rospy.get_name()}: --config {config} and ~config {params['config']} disagree")
        params["config"] = str(config)
    core = HazardNodeCore.from_parameters(params, source=f"{rospy.get_name()} parameters")
    node = Ros1HazardNode(rospy, core)
    rospy.on_shutdown(lambda: rospy.loginfo(node.summary()))
    if core.settings.out is not None:
        rospy.on_shutdown(lambda: node.write_outputs())
    rospy.loginfo(
        "monohazard: publishing %s in %s (poses from %s)",
        ", ".join(rospy.resolve_name(f"hazards/{layer}") for layer in LAYERS),
        core.settings.odom_frame,
        core.settings.pose_source,
    )
    rospy.spin()
    print(node.summary(), file=sys.stderr)
    return 0
