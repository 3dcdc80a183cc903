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

Input safeguards are the offline runner's (``monohazard run``), the same functions: the
camera is refused unless :func:`~monohazard.io.validate.check_camera` accepts it; images of
another size than calibrated (:func:`~monohazard.io.validate.check_camera_matches_image`),
with a non-finite, duplicated or backward stamp (:class:`~monohazard.io.validate.StampGate`)
or that the cues cannot read (:class:`~monohazard.io.validate.ImageQualityGate`: dark,
over-exposed, uniform, blurred, noisy, repeated) are skipped, counted in
:class:`NodeCounters` and logged at WARNING (1st, 10th, 100th... time); frames of a
distorted camera are undistorted (:func:`~monohazard.io.readers.prepare.undistort_frame`)
and the pipeline gets the pinhole camera.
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
from monohazard.errors import ConfigError, GeometryError
from monohazard.frame import Frame
from monohazard.fusion.pipeline import FrameResult, HazardPipeline
from monohazard.fusion.runner import grid_arrays, write_maps
from monohazard.geometry.camera import Mounting, PinholeCamera, Undistorter
from monohazard.geometry.transforms import interpolate, invert, se2_from_se3, se3_from_se2
from monohazard.io.readers.prepare import undistort_frame
from monohazard.io.validate import (
    FrameRejectedError,
    ImageQualityGate,
    StampGate,
    check_camera,
    check_camera_matches_image,
)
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
    time_jump_reset: float = Field(
        default=1.0,
        gt=0,
        description="s; an image or pose stamp this far before the newest one (a bag that loops, a clock reset) "
        "restarts the grids, the odometry and the stamp gate; a smaller backward step is dropped",
    )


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

    def drop_after(self, stamp_ns: int) -> int:
        """Forget the poses later than ``stamp_ns`` (those of a recording before a time jump); returns how many."""
        i = bisect.bisect_right(self._stamps, stamp_ns)
        n = len(self._stamps) - i
        del self._stamps[i:]
        del self._poses[i:]
        return n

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
    stamp_rejected: int = 0  # non-finite, duplicated or backward stamp (StampGate)
    wrong_size: int = 0  # image size is not the calibration's
    quality_rejected: int = 0  # dark, over-exposed, uniform, blurred, noisy, repeated (ImageQualityGate)
    without_pose: int = 0
    time_jumps: int = 0  # stamps jumped back by more than ``time_jump_reset``: the grids restarted


class HazardNodeCore:
    """The live node's logic: keeps the pipeline, matches images with poses, builds the grids.

    Parameters
    ----------
    loaded : LoadedConfig
        The node's configuration (file + ROS parameter overrides).
    settings : NodeSettings
    camera : PinholeCamera, optional
        The calibrated intrinsics (with their distortion) when they do not come from
        ``camera_info`` (the config names a file or inline values); otherwise call
        :meth:`set_camera` with the first ``camera_info`` before images are processed.
    camera_source : str
        Where ``camera`` came from, named in its errors.

    Raises
    ------
    ConfigError
        When the configuration cannot run live (a cue needs depth images; ``pose_source:
        none`` with only external poses in the odometry chain), or for a camera that
        :func:`check_camera` refuses.
    """

    def __init__(
        self,
        loaded: LoadedConfig,
        settings: NodeSettings,
        camera: PinholeCamera | None = None,
        camera_source: str = "camera",
    ) -> None:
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
        self.calibrated_camera: PinholeCamera | None = None
        self.undistorter: Undistorter | None = None
        self.stamp_gate = StampGate()
        self.quality_gate = ImageQualityGate()
        if camera is not None:
            self.set_camera(camera, camera_source)

    @classmethod
    def from_parameters(cls, params: dict[str, Any], source: str = "~") -> HazardNodeCore:
        """Build from the node's private parameters (settings + config overrides)."""
        settings, overrides = split_parameters(params, source)
        loaded = load_node_config(settings.config, overrides)
        camera = None
        if loaded.config.camera.camera_info not in (None, "auto") or loaded.config.camera.fx is not None:
            camera = loaded.config.camera.resolve(loaded.source, None)
        return cls(loaded, settings, camera, f"{loaded.source} (camera section)")

    @property
    def camera(self) -> PinholeCamera | None:
        """The pipeline's camera: the calibration's intrinsics without distortion (frames are undistorted)."""
        return self.pipeline.camera if self.pipeline is not None else None

    def set_camera(self, camera: PinholeCamera, source: str = "camera_info") -> bool:
        """Set the calibrated intrinsics (the first ``camera_info``); returns True when they changed.

        A later, different calibration restarts the pipeline (grids cleared, gates reset) and
        is logged.

        Raises
        ------
        ConfigError
            ``<source>: camera_info.<field>: ...`` for intrinsics :func:`check_camera` refuses
            or distortion coefficients the model does not take; the node keeps its previous
            camera.
        """
        if self.calibrated_camera == camera:
            return False
        check_camera(camera, source)
        try:
            undistorter = Undistorter(camera)
        except GeometryError as exc:
            raise ConfigError(source, f"camera_info.distortion_coefficients: {exc}") from exc
        if self.pipeline is not None:
            log.warning("camera_info changed to %s: the hazard grids restart", camera)
        pipe = HazardPipeline(self.loaded, undistorter.camera, self.mounting)
        pipe.odometry = AnchoredOdometry(pipe.odometry, self.mounting)
        self.pipeline = pipe
        self.calibrated_camera, self.undistorter = camera, undistorter
        self.stamp_gate = StampGate(last=self.stamp_gate.last)  # stamps must still increase
        self.quality_gate = ImageQualityGate()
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
        """Add an ``odom_T_base`` pose (4, 4); returns the outputs of images it released.

        A pose more than ``time_jump_reset`` s before the newest one held starts a new recording
        (a bag that loops): the poses after it are forgotten (the grids restart with the first
        image of the new recording, :meth:`add_image`).
        """
        newest = self.poses.newest_ns
        if newest is not None and stamp_ns < newest - self.settings.time_jump_reset * 1e9:
            n = self.poses.drop_after(int(stamp_ns) + round(self.settings.time_jump_reset * 1e9))
            log.warning(
                "pose stamp jumped back %.3f s (bag loop or clock reset?): %d later poses forgotten",
                (newest - stamp_ns) / 1e9,
                n,
            )
        self.poses.add(int(stamp_ns), odom_T_base)
        return self._drain()

    def _restart_after_time_jump(self, stamp_ns: int, back_s: float) -> None:
        """A new recording (a looped bag, a clock reset): fresh grids, odometry and gates; pending images dropped."""
        self.counters.time_jumps += 1
        log.warning(
            "image stamp jumped back %.3f s (bag loop or clock reset?): the hazard grids, the odometry and the "
            "stamp gate restart (%d restart(s) so far)",
            back_s,
            self.counters.time_jumps,
        )
        self.pending.clear()
        self.poses.drop_after(stamp_ns + round(self.settings.time_jump_reset * 1e9))
        self.stamp_gate = StampGate()
        self.quality_gate = ImageQualityGate()
        if self.pipeline is not None and self.undistorter is not None:
            pipe = HazardPipeline(self.loaded, self.undistorter.camera, self.mounting)
            pipe.odometry = AnchoredOdometry(pipe.odometry, self.mounting)
            self.pipeline = pipe

    def add_image(
        self, stamp_ns: float, bgr: NDArray[np.uint8], gray: NDArray[np.uint8], source: str = "image"
    ) -> list[FrameOutput]:
        """Add a decoded image (stamp in ns); returns the outputs of every image processed now (in stamp order).

        Images before the camera is known, of another size than calibrated, or with a stamp
        :class:`StampGate` refuses (non-finite, not after the previous image's) are dropped
        here; the image-quality gate runs when the image is processed.
        """
        index = self.counters.images
        self.counters.images += 1
        if self.pipeline is None or self.calibrated_camera is None:
            self.counters.before_camera_info += 1
            _log_counted(self.counters.before_camera_info, "%s: image before the first camera_info: dropped", source)
            return []
        try:
            check_camera_matches_image(self.calibrated_camera, gray.shape, source)
        except ConfigError as exc:
            self.counters.wrong_size += 1
            _log_counted(self.counters.wrong_size, "image %d: %s: dropped", index, exc)
            return []
        last, t = self.stamp_gate.last, float(stamp_ns) / 1e9
        if last is not None and np.isfinite(t) and t < last - self.settings.time_jump_reset:
            self._restart_after_time_jump(int(stamp_ns), last - t)
        try:
            self.stamp_gate.check(index, t, source)
        except FrameRejectedError as exc:
            self.counters.stamp_rejected += 1
            _log_counted(self.counters.stamp_rejected, "%s: dropped", exc)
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
            done = self._process(stamp_ns, bgr, gray, source, pose)
            if done is not None:
                out.append(done)
        return out

    def _process(
        self, stamp_ns: int, bgr: NDArray[np.uint8], gray: NDArray[np.uint8], source: str, pose: FloatArray | None
    ) -> FrameOutput | None:
        """Undistort, gate the image quality, process; None when the quality gate refused the image."""
        pipe, undistorter = self.pipeline, self.undistorter
        if pipe is None or undistorter is None:  # pragma: no cover - add_image keeps images out until then
            raise RuntimeError("no camera")
        index = self.counters.processed + self.counters.quality_rejected
        frame = undistort_frame(
            Frame(index=index, stamp=stamp_seconds(stamp_ns), image=bgr, gray=gray, source=source), undistorter
        )
        try:
            self.quality_gate.check(index, frame.gray, source)
        except FrameRejectedError as exc:
            self.counters.quality_rejected += 1
            _log_counted(self.counters.quality_rejected, "%s (stamp %.6f s): dropped", exc, stamp_ns / 1e9)
            return None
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
        frame = replace(frame, index=self.counters.processed, world_T_cam=world_T_cam)
        result = pipe.process(frame)
        self.counters.processed += 1
        self.poses.prune(stamp_ns)
        grids = grid_fields(pipe.grid, self.loaded.config.grid.lethal_probability, stamp_ns, self.settings.odom_frame)
        return FrameOutput(stamp_ns, pose is not None, result, grids)
