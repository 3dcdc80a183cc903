"""The hazard node's core, without ROS: decoded frames and poses in, grid messages out.

A front end (rospy: :mod:`monohazard.ros.ros1`) only copies message fields::

    camera_info ----------------> HazardNodeCore.set_camera(camera)
    odom / tf (odom -> base) ---> HazardNodeCore.add_pose(stamp_ns, odom_T_base)
    image ----------------------> HazardNodeCore.add_image(stamp_ns, bgr, gray)
                                      -> [FrameOutput(grids=[GridFields x 3])] -> publish

Images wait (at most ``max_pending`` of them) until a pose at or after their stamp has
arrived, so odometry that lags the camera a little still gives every frame its pose. The
pipeline's odom frame is the base at the first processed frame; the core places it on the
robot's own odom frame (:class:`AnchoredOdometry`), so the published grids are
axis-aligned in the ``odom_frame`` the planner uses. The core is not thread-safe: a front
end calls it under one lock.
"""

from __future__ import annotations

import bisect
import copy
import logging
from collections import deque
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
import yaml
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from monohazard.config import LoadedConfig, MonohazardConfig, default_config_path, parse_config
from monohazard.cues.registry import default_registry
from monohazard.errors import ConfigError
from monohazard.frame import Frame
from monohazard.fusion.pipeline import FrameResult, HazardPipeline
from monohazard.fusion.runner import grid_arrays, write_maps
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.geometry.transforms import interpolate, invert, se2_from_se3, se3_from_se2
from monohazard.odometry.base import MotionEstimate
from monohazard.odometry.chain import OdometryChain
from monohazard.odometry.external import ExternalPosesConfig
from monohazard.ros.fields import GridFields, grid_fields, stamp_seconds

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]

# Top-level config sections a ROS parameter may override (``~grid/resolution`` ...).
CONFIG_SECTIONS = tuple(k for k in MonohazardConfig.model_fields if k != "version")


class NodeSettings(BaseModel):
    """The node's own parameters (the rest of ``~`` overrides the config file)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    config: Path | None = Field(default=None, description="YAML config (default: configs/default.yaml)")
    pose_source: Literal["odom", "tf", "none"] = Field(
        default="odom", description="odom: nav_msgs/Odometry on 'odom'; tf: odom_frame -> base_frame on /tf; none"
    )
    odom_frame: str = Field(default="odom", min_length=1, description="frame_id of the published grids")
    base_frame: str = Field(default="base_link", min_length=1, description="robot base frame (on the floor)")
    max_pose_gap: float = Field(default=0.5, gt=0, description="largest gap (s) between poses to interpolate across")
    max_pending: int = Field(default=10, ge=0, description="images kept waiting for a later pose")
    queue_size: int = Field(default=5, ge=1, description="subscriber queue of the image topic")
    out: Path | None = Field(default=None, description="folder for final.npz and maps/ at shutdown (None: none)")


def split_parameters(params: dict[str, Any], source: str = "~") -> tuple[NodeSettings, dict[str, Any]]:
    """Split the node's private parameters into its settings and config-file overrides.

    Raises
    ------
    ConfigError
        For a parameter that is neither a node setting nor a config section, or an
        invalid setting, naming the parameter.
    """
    own = {k: v for k, v in params.items() if k in NodeSettings.model_fields}
    overrides = {k: v for k, v in params.items() if k in CONFIG_SECTIONS}
    unknown = sorted(set(params) - set(own) - set(overrides))
    if unknown:
        raise ConfigError(
            source,
            f"unknown parameter(s) {unknown}; expected node settings {sorted(NodeSettings.model_fields)} "
            f"or config sections {list(CONFIG_SECTIONS)}",
        )
    try:
        settings = NodeSettings.model_validate(own)
    except ValidationError as exc:
        first = exc.errors()[0]
        raise ConfigError(source, f"{'.'.join(str(p) for p in first['loc'])}: {first['msg']}") from exc
    return settings, overrides


def merge_overrides(doc: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """``doc`` with ``overrides`` merged in: mappings merge key by key, anything else (lists too) replaces."""
    out = copy.deepcopy(doc)
    for key, val in overrides.items():
        if isinstance(val, dict) and isinstance(out.get(key), dict):
            out[key] = merge_overrides(out[key], val)
        else:
            out[key] = copy.deepcopy(val)
    return out


def load_node_config(path: Path | None, overrides: dict[str, Any]) -> LoadedConfig:
    """The config file with the ROS parameter overrides applied, validated as one document.

    Errors name the file, ``(+ ROS parameters)`` when overrides were given, and the field.
    """
    p = Path(path) if path is not None else default_config_path()
    try:
        doc = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ConfigError(p, f"cannot read config: {exc.strerror}") from exc
    except yaml.YAMLError as exc:
        raise ConfigError(p, f"not valid YAML: {exc}") from exc
    if not isinstance(doc, dict):
        raise ConfigError(p, f"expected a mapping at the top level, got {type(doc).__name__}")
    merged = merge_overrides(doc, overrides)
    loaded = parse_config(merged, p if not overrides else f"{p} (+ ROS parameters)")
    # relative paths in the file stay relative to the file
    return LoadedConfig(loaded.config, loaded.cue_configs, p)


class PoseBuffer:
    """Stamped ``odom_T_base`` poses, looked up at image stamps.

    Parameters
    ----------
    max_gap : float
        Largest gap (s) between two poses that :meth:`lookup` interpolates across.
    keep : float
        Seconds of poses kept before the newest lookup.
    """

    def __init__(self, max_gap: float, keep: float = 2.0) -> None:
        self.max_gap = max_gap
        self.keep = keep
        self._stamps: list[int] = []
        self._poses: list[FloatArray] = []

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def newest_ns(self) -> int | None:
        return self._stamps[-1] if self._stamps else None

    def add(self, stamp_ns: int, odom_T_base: FloatArray) -> None:
        """Insert a pose (4, 4); a pose with a stamp already held replaces it."""
        i = bisect.bisect_left(self._stamps, stamp_ns)
        pose = np.array(odom_T_base, dtype=np.float64)
        if i < len(self._stamps) and self._stamps[i] == stamp_ns:
            self._poses[i] = pose
        else:
            self._stamps.insert(i, stamp_ns)
            self._poses.insert(i, pose)

    def lookup(self, stamp_ns: int) -> tuple[Literal["ok", "wait", "none"], FloatArray | None]:
        """The pose at ``stamp_ns``.

        Returns ``("ok", pose)`` for a pose at exactly that stamp or interpolated between
        two poses at most ``max_gap`` apart, ``("wait", None)`` when no pose at or after
        the stamp has arrived yet, ``("none", None)`` when the stamp is before the first pose
        or inside a larger gap.
        """
        if not self._stamps or stamp_ns > self._stamps[-1]:
            return "wait", None
        i = bisect.bisect_left(self._stamps, stamp_ns)
        if self._stamps[i] == stamp_ns:
            return "ok", self._poses[i].copy()
        if i == 0:
            return "none", None
        t0, t1 = self._stamps[i - 1], self._stamps[i]
        if (t1 - t0) / 1e9 > self.max_gap:
            return "none", None
        pose = interpolate([0.0, (t1 - t0) / 1e9], [self._poses[i - 1], self._poses[i]], [(stamp_ns - t0) / 1e9])[0]
        return "ok", pose

    def prune(self, before_ns: int) -> None:
        """Drop poses older than ``keep`` seconds before ``before_ns`` (keeping one before it)."""
        cut = bisect.bisect_left(self._stamps, before_ns - int(self.keep * 1e9)) - 1
        if cut > 0:
            del self._stamps[:cut]
            del self._poses[:cut]


class AnchoredOdometry(OdometryChain):
    """The configured odometry chain, with its poses placed in the robot's odom frame.

    The chain's odom frame is the base at the first frame it has a pose for; the anchor
    ``robot_odom_T_chain_odom`` is the planar part (x, y, yaw) of that frame's external pose,
    so ``odom_T_base = anchor @ chain_odom_T_base``. Without an external pose on that frame
    (no odom input) the anchor is the identity: the grids' odom frame is then the base at the
    first frame (docs/ROS.md).
    """

    def __init__(self, chain: OdometryChain, mounting: Mounting) -> None:
        super().__init__(chain.sources, keep_warm=chain.keep_warm, history=chain.history_size)
        self.cam_T_base = mounting.cam_T_base
        self.anchor: FloatArray | None = None

    def reset(self) -> None:
        super().reset()
        self.anchor = None

    def update(self, frame: Frame) -> MotionEstimate | None:
        est = super().update(frame)
        if est is None:
            return None
        if self.anchor is None:
            if frame.world_T_cam is None:
                self.anchor = np.eye(4)
            else:
                odom_T_base = frame.world_T_cam @ self.cam_T_base
                # anchor = planar part of odom_T_base @ chain_odom_T_base^-1
                self.anchor = se3_from_se2(se2_from_se3(odom_T_base @ invert(est.odom_T_base)))
        return replace(est, odom_T_base=self.anchor @ est.odom_T_base)


@dataclass(frozen=True)
class FrameOutput:
    """What one processed image produced: the pipeline's result and the three grids."""

    stamp_ns: int
    had_pose: bool
    result: FrameResult
    grids: list[GridFields]


def _log_counted(count: int, msg: str, *args: object) -> None:
    """Log a warning on its 1st, 10th, 100th... occurrence (a camera-rate condition must not flood the log)."""
    if count > 0 and 10 ** int(np.log10(count)) == count:
        log.warning(msg + (f" ({count} so far)" if count > 1 else ""), *args)


@dataclass
class NodeCounters:
    """Images the node could not use normally (also logged)."""

    images: int = 0
    processed: int = 0
    before_camera_info: int = 0
    stamp_not_increasing: int = 0
    without_pose: int = 0


class HazardNodeCore:
    """The live node's logic: keeps the pipeline, matches images with poses, builds the grids.

    Parameters
    ----------
    loaded : LoadedConfig
        The node's configuration (file + ROS parameter overrides).
    settings : NodeSettings
    camera : PinholeCamera, optional
        The intrinsics when they do not come from ``camera_info`` (the config names a
        file or inline values); otherwise call :meth:`set_camera` with the first
        ``camera_info`` before images are processed.

    Raises
    ------
    ConfigError
        When the configuration cannot run live (a cue needs depth images; ``pose_source:
        none`` with only external poses in the odometry chain).
    """

    def __init__(self, loaded: LoadedConfig, settings: NodeSettings, camera: PinholeCamera | None = None) -> None:
        cfg = loaded.config
        self.loaded = loaded
        self.settings = settings
        self.mounting = cfg.mounting.resolve(None)
        externals = [s for s in cfg.odometry.sources if isinstance(s, ExternalPosesConfig)]
        if settings.pose_source == "none" and len(externals) == len(cfg.odometry.sources):
            raise ConfigError(
                loaded.source,
                "odometry.sources: only external poses, but pose_source is 'none'; add a visual source "
                "(kind: vo) or give the node odometry (pose_source: odom or tf)",
            )
        if settings.pose_source != "none" and not externals:
            log.warning(
                "pose_source %s: the odometry chain has no external source; the poses are unused", settings.pose_source
            )
        registry = default_registry()
        for i, entry in enumerate(cfg.cues):
            if entry.enabled and registry.get(entry.cue).needs_depth:
                raise ConfigError(
                    loaded.source,
                    f"cues[{i}] ({entry.id}): cue {entry.cue} needs depth images, which the ROS node does not "
                    "subscribe to; disable it",
                )
        self.poses = PoseBuffer(settings.max_pose_gap)
        self.pending: deque[tuple[int, NDArray[np.uint8], NDArray[np.uint8], str]] = deque()
        self.counters = NodeCounters()
        self.pipeline: HazardPipeline | None = None
        self._last_stamp_ns: int | None = None
        if camera is not None:
            self.set_camera(camera)

    @classmethod
    def from_parameters(cls, params: dict[str, Any], source: str = "~") -> HazardNodeCore:
        """Build from the node's private parameters (settings + config overrides)."""
        settings, overrides = split_parameters(params, source)
        loaded = load_node_config(settings.config, overrides)
        camera = None
        if loaded.config.camera.camera_info not in (None, "auto") or loaded.config.camera.fx is not None:
            camera = loaded.config.camera.resolve(loaded.source, None)
        return cls(loaded, settings, camera)

    @property
    def camera(self) -> PinholeCamera | None:
        return self.pipeline.camera if self.pipeline is not None else None

    def set_camera(self, camera: PinholeCamera) -> bool:
        """Set the intrinsics (the first ``camera_info``); returns True when they changed.

        A later, different calibration restarts the pipeline (grids cleared) and is logged.
        """
        if self.pipeline is not None and self.pipeline.camera == camera:
            return False
        if self.pipeline is not None:
            log.warning("camera_info changed to %s: the hazard grids restart", camera)
        pipe = HazardPipeline(self.loaded, camera, self.mounting)
        pipe.odometry = AnchoredOdometry(pipe.odometry, self.mounting)
        self.pipeline = pipe
        self._last_stamp_ns = None
        return True

    def write_outputs(self, out_dir: Path) -> bool:
        """Write the grids as ``monohazard run`` does (``final.npz``, ``maps/``); False before any frame."""
        pipe = self.pipeline
        if pipe is None or self.counters.processed == 0:
            return False
        out_dir.mkdir(parents=True, exist_ok=True)
        lp = self.loaded.config.grid.lethal_probability
        np.savez_compressed(out_dir / "final.npz", **grid_arrays(pipe.grid, lp))
        write_maps(pipe.grid, out_dir, lp)
        return True

    def add_pose(self, stamp_ns: int, odom_T_base: FloatArray) -> list[FrameOutput]:
        """Add an ``odom_T_base`` pose (4, 4); returns the outputs of images it released."""
        self.poses.add(int(stamp_ns), odom_T_base)
        return self._drain()

    def add_image(
        self, stamp_ns: int, bgr: NDArray[np.uint8], gray: NDArray[np.uint8], source: str = "image"
    ) -> list[FrameOutput]:
        """Add a decoded image; returns the outputs of every image processed now (in stamp order)."""
        self.counters.images += 1
        if self.pipeline is None:
            self.counters.before_camera_info += 1
            _log_counted(self.counters.before_camera_info, "%s: image before the first camera_info: dropped", source)
            return []
        newest = self.pending[-1][0] if self.pending else self._last_stamp_ns
        if newest is not None and stamp_ns <= newest:
            self.counters.stamp_not_increasing += 1
            _log_counted(
                self.counters.stamp_not_increasing,
                "%s: image stamp %d ns not after the previous image's %d ns: dropped",
                source,
                stamp_ns,
                newest,
            )
            return []
        self.pending.append((int(stamp_ns), bgr, gray, source))
        return self._drain()

    def _drain(self) -> list[FrameOutput]:
        out: list[FrameOutput] = []
        while self.pending:
            stamp_ns, bgr, gray, source = self.pending[0]
            pose: FloatArray | None = None
            if self.settings.pose_source != "none":
                state, pose = self.poses.lookup(stamp_ns)
                if state == "wait" and len(self.pending) <= self.settings.max_pending:
                    break
            self.pending.popleft()
            out.append(self._process(stamp_ns, bgr, gray, source, pose))
        return out

    def _process(
        self, stamp_ns: int, bgr: NDArray[np.uint8], gray: NDArray[np.uint8], source: str, pose: FloatArray | None
    ) -> FrameOutput:
        pipe = self.pipeline
        if pipe is None:  # pragma: no cover - add_image keeps images out until the camera is known
            raise RuntimeError("no camera")
        if pose is None and self.settings.pose_source != "none":
            self.counters.without_pose += 1
            _log_counted(
                self.counters.without_pose,
                "%s: no %s pose (%s -> %s) for the image at %.6f s: processed without one",
                source,
                self.settings.pose_source,
                self.settings.odom_frame,
                self.settings.base_frame,
                stamp_ns / 1e9,
            )
        world_T_cam = None if pose is None else pose @ self.mounting.base_T_cam
        frame = Frame(
            index=self.counters.processed,
            stamp=stamp_seconds(stamp_ns),
            image=bgr,
            gray=gray,
            world_T_cam=world_T_cam,
            source=source,
        )
        result = pipe.process(frame)
        self.counters.processed += 1
        self._last_stamp_ns = stamp_ns
        self.poses.prune(stamp_ns)
        grids = grid_fields(pipe.grid, self.loaded.config.grid.lethal_probability, stamp_ns, self.settings.odom_frame)
        return FrameOutput(stamp_ns, pose is not None, result, grids)
