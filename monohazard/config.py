"""YAML configuration validated by pydantic v2.

Every section forbids unknown fields; every error names the file, the field path
(``cues[1].params.stride``) and what was expected. Cue parameters are validated against
the registered cue's own ``Config`` model, chosen by the entry's ``cue``; only the cues a
file names are loaded.
"""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from monohazard.cues.base import CueConfig, HazardClass
from monohazard.cues.errors import PluginError, UnknownCueError
from monohazard.cues.registry import CueRegistry, default_registry
from monohazard.errors import ConfigError
from monohazard.geometry.camera import Mounting, PinholeCamera, load_camera_info
from monohazard.odometry.config import OdometryConfig

CONFIG_VERSION = 1
CUE_ID_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,63}$")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class CameraSection(_Strict):
    """Intrinsics: ``camera_info`` = a ROS camera_calibration YAML path, or ``"auto"`` (the
    input folder's ``camera_info.yaml``), or inline ``fx, fy, cx, cy, width, height``."""

    camera_info: str | None = "auto"
    fx: float | None = Field(default=None, gt=0)
    fy: float | None = Field(default=None, gt=0)
    cx: float | None = None
    cy: float | None = None
    width: int | None = Field(default=None, gt=0)
    height: int | None = Field(default=None, gt=0)
    dist: list[float] = Field(default_factory=list)

    @model_validator(mode="after")
    def _one_source(self) -> CameraSection:
        inline = [self.fx, self.fy, self.cx, self.cy, self.width, self.height]
        if any(v is not None for v in inline):
            if self.camera_info not in (None, "auto"):
                raise ValueError("give either camera_info or inline intrinsics, not both")
            if any(v is None for v in inline):
                raise ValueError("inline intrinsics need all of fx, fy, cx, cy, width, height")
        return self

    def resolve(self, base: Path, input_dir: Path | None) -> PinholeCamera:
        """The camera, reading the calibration file when needed (relative paths: config file's folder)."""
        if self.fx is not None:
            return PinholeCamera(
                self.fx,
                self.fy or self.fx,
                self.cx or 0.0,
                self.cy or 0.0,
                self.width or 1,
                self.height or 1,
                tuple(self.dist),
            )
        if self.camera_info in (None, "auto"):
            if input_dir is None or not (input_dir / "camera_info.yaml").exists():
                raise ConfigError(
                    base,
                    "camera: 'auto' needs camera_info.yaml in the input folder; none found"
                    + (f" in {input_dir}" if input_dir else ""),
                )
            return load_camera_info(input_dir / "camera_info.yaml")
        p = Path(self.camera_info)
        return load_camera_info(p if p.is_absolute() else base.parent / p)


class MountingSection(_Strict):
    """Camera on the robot (angles in degrees here, radians in :class:`Mounting`).
    ``auto: true`` takes the input folder's ``mounting.yaml`` when it exists."""

    auto: bool = True
    height: float = Field(default=1.0, gt=0, description="optical centre above the floor, m")
    pitch_deg: float = Field(default=0.0, ge=-60, le=60, description="downward tilt, degrees")
    roll_deg: float = Field(default=0.0, ge=-30, le=30)
    yaw_deg: float = Field(default=0.0, ge=-180, le=180)
    x: float = 0.0
    y: float = 0.0

    def resolve(self, input_mounting: Mounting | None) -> Mounting:
        if self.auto and input_mounting is not None:
            return input_mounting
        return Mounting(
            height=self.height,
            pitch=math.radians(self.pitch_deg),
            roll=math.radians(self.roll_deg),
            yaw=math.radians(self.yaw_deg),
            x=self.x,
            y=self.y,
        )


class GridSection(_Strict):
    """The log-odds grids."""

    mode: Literal["odom", "image"] = Field(
        default="odom", description="odom: rolling metric grid; image: the paper's image-space grid"
    )
    resolution: float = Field(default=0.05, gt=0.005, le=1.0, description="cell side, m")
    size: float = Field(default=12.0, gt=0.5, le=200.0, description="window side, m")
    clamp_min: float = Field(default=-2.0, lt=0)
    clamp_max: float = Field(default=3.5, gt=0)
    prior: float = 0.0
    decay: float = Field(default=0.02, ge=0, lt=1)
    smoothing_sigma: float = Field(default=0.7, ge=0, le=10, description="cells")
    motion_blur_threshold: float = Field(default=0.75, ge=0, description="cells; 0 disables")
    lethal_probability: float = Field(default=0.8, gt=0.5, lt=1, description="p at or above which a cell is lethal")
    free_probability: float = Field(
        default=0.45,
        gt=0,
        le=0.5,
        description="p at or below which an observed cell is free; (free_probability, 0.5] is unknown (docs/SAFETY.md)",
    )
    free_margin: float = Field(
        default=0.1,
        ge=0,
        le=1.0,
        description="m; a cell that would be free within this distance of a lethal cell of the same layer is "
        "published as unknown: an edge is located to a cell or two (docs/SAFETY.md, 'Free margin'); 0: off",
    )
    image_grid_shape: tuple[int, int] = (60, 80)
    min_viewpoint_change: float = Field(
        default=0.01,
        ge=0,
        le=1.0,
        description="m; a frame whose pose moved less than this (and turned less than min_viewpoint_turn_deg) since "
        "the last frame whose evidence went into the grids adds no evidence: it is not independent (0: off)",
    )
    min_viewpoint_turn_deg: float = Field(default=0.5, ge=0, le=45, description="deg; see min_viewpoint_change")


class HazardSection(_Strict):
    """What counts as a hazard."""

    band_min: float = Field(default=0.05, ge=0, description="height band bottom above the floor, m")
    band_max: float = Field(default=1.6, gt=0, description="height band top, m")
    max_range: float = Field(default=4.0, gt=0, description="cues ignore readings farther than this, m")

    @model_validator(mode="after")
    def _ordered(self) -> HazardSection:
        if self.band_max <= self.band_min:
            raise ValueError(f"band_max ({self.band_max}) must be above band_min ({self.band_min})")
        return self


class Weights(_Strict):
    dropoff: float = Field(default=1.0, ge=0)
    overhang: float = Field(default=1.0, ge=0)

    def of(self, hazard: HazardClass) -> float:
        return self.dropoff if hazard is HazardClass.DROPOFF else self.overhang


class CueEntry(_Strict):
    """One cue instance: ``cue`` selects the plugin, ``id`` names the instance (default: the
    plugin name; two instances of one plugin need distinct ids); ``params`` are validated by the
    plugin's Config. After :func:`parse_config`, ``params`` hold every field of the Config, defaults
    included (the effective parameters written to ``run.json``).

    ``name:`` is the deprecated spelling of ``cue:`` (configuration files before contract v2);
    it is accepted with a FutureWarning.
    """

    id: str = Field(default="", description="instance name, unique in the file (default: the cue name)")
    cue: str = Field(default="", description="the plugin (see `monohazard cues`)")
    name: str | None = Field(default=None, description="deprecated: use cue")
    enabled: bool = True
    weight: Weights = Field(default_factory=Weights)
    params: dict[str, Any] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _plugin_and_id(self) -> CueEntry:
        if self.name is not None:
            if self.cue and self.cue != self.name:
                raise ValueError(f"give cue ({self.cue!r}) or the deprecated name ({self.name!r}), not both")
            object.__setattr__(self, "cue", self.name)
        if not self.cue:
            raise ValueError("cue: field required (the plugin to run)")
        if not self.id:
            object.__setattr__(self, "id", self.cue)
        if not CUE_ID_RE.match(self.id):
            raise ValueError(f"id: expected letters, digits, '_' or '-' starting with a letter, got {self.id!r}")
        return self


class InputSection(_Strict):
    """How the input is read (bags above all); each field is overridden by the ``monohazard run`` flag of
    the same name (``--image-topic`` ...). None = detected / chosen automatically (docs/DATASET.md)."""

    format: Literal["folder", "ros1", "ros2", "video", "euroc", "kitti"] | None = None
    image_topic: str | None = None
    camera_info_topic: str | None = None
    depth_topic: str | None = None
    odom_topic: str | None = None
    odometry: Literal["auto", "topic", "tf", "none"] = "auto"
    base_frame: str = "base_link"
    odom_frame: str = "odom"
    camera_frame: str | None = None


class OutputSection(_Strict):
    frame_every: int = Field(default=0, ge=0, description="write frames/NNNNNN.npz every N frames (0: never)")
    maps: bool = True
    checkpoint_every: int = Field(
        default=0, ge=0, description="rewrite the final maps and run.json every N frames (0: only at the end)"
    )


class MonohazardConfig(_Strict):
    """The whole configuration file."""

    version: Literal[1]
    input: InputSection = Field(default_factory=InputSection)
    camera: CameraSection = Field(default_factory=CameraSection)
    mounting: MountingSection = Field(default_factory=MountingSection)
    grid: GridSection = Field(default_factory=GridSection)
    hazard: HazardSection = Field(default_factory=HazardSection)
    odometry: OdometryConfig = Field(default_factory=OdometryConfig)
    cues: list[CueEntry] = Field(default_factory=list)
    output: OutputSection = Field(default_factory=OutputSection)


class LoadedConfig:
    """A validated configuration plus each cue entry's parsed parameters (same order as ``config.cues``)."""

    def __init__(self, config: MonohazardConfig, cue_configs: list[CueConfig], source: Path) -> None:
        self.config = config
        self.cue_configs = cue_configs
        self.source = source


def _loc(loc: tuple[int | str, ...]) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out or "(top level)"


def _format(exc: ValidationError, prefix: str = "") -> str:
    msgs = []
    for err in exc.errors():
        loc = _loc(tuple(err["loc"]))
        where = f"{prefix}.{loc}" if prefix and loc != "(top level)" else (prefix or loc)
        got = err.get("input")
        got_s = "" if isinstance(got, dict | list) or got is None else f" (got {got!r})"
        msgs.append(f"{where}: {err['msg']}{got_s}")
    return "; ".join(msgs)


def _non_finite(value: object, where: str) -> str | None:
    """The path of the first NaN / inf float inside a validated model (None when all are finite)."""
    if isinstance(value, float):
        return None if math.isfinite(value) else f"{where}: expected a finite number, got {value}"
    if isinstance(value, BaseModel):
        for name in type(value).model_fields:
            bad = _non_finite(getattr(value, name), f"{where}.{name}" if where else name)
            if bad:
                return bad
    elif isinstance(value, list | tuple):
        for i, item in enumerate(value):
            bad = _non_finite(item, f"{where}[{i}]")
            if bad:
                return bad
    elif isinstance(value, dict):
        for key, item in value.items():
            bad = _non_finite(item, f"{where}.{key}" if where else str(key))
            if bad:
                return bad
    return None


def parse_config(doc: object, source: str | Path = "<config>", registry: CueRegistry | None = None) -> LoadedConfig:
    """Validate a parsed YAML document.

    Raises
    ------
    ConfigError
        Naming ``source``, the field path and what was expected.
    """
    src = Path(source)
    if not isinstance(doc, dict):
        raise ConfigError(src, f"expected a mapping at the top level, got {type(doc).__name__}")
    if "version" not in doc:
        raise ConfigError(src, f"version: field required (this monohazard reads version {CONFIG_VERSION})")
    if doc.get("version") != CONFIG_VERSION:
        raise ConfigError(src, f"version: expected {CONFIG_VERSION}, got {doc.get('version')!r}")
    try:
        cfg = MonohazardConfig.model_validate(doc)
    except ValidationError as exc:
        raise ConfigError(src, _format(exc)) from exc
    # NaN / inf pass pydantic's bounds (an inf weight turns the grid NaN): refuse them everywhere.
    bad = _non_finite(cfg, "")
    if bad:
        raise ConfigError(src, bad)
    reg = registry or default_registry()
    parsed: list[CueConfig] = []
    entries: list[CueEntry] = []
    ids_seen: dict[str, int] = {}
    for i, entry in enumerate(cfg.cues):
        key = "name" if entry.name is not None else "cue"
        if entry.name is not None:
            warnings.warn(
                f"{src}: cues[{i}].name is deprecated, write 'cue: {entry.name}' (and 'id:' to name the instance)",
                FutureWarning,
                stacklevel=2,
            )
        try:
            cls = reg.get(entry.cue)
        except UnknownCueError as exc:
            raise ConfigError(src, f"cues[{i}].{key}: {exc}") from exc
        except PluginError as exc:
            raise ConfigError(src, f"cues[{i}].{key}: {exc}") from exc
        if entry.id in ids_seen:
            raise ConfigError(
                src,
                f"cues[{i}].id: {entry.id!r} is already the id of cues[{ids_seen[entry.id]}]; "
                "give each instance its own id",
            )
        ids_seen[entry.id] = i
        try:
            params = cls.Config.model_validate(entry.params)
        except ValidationError as exc:
            raise ConfigError(src, _format(exc, f"cues[{i}].params")) from exc
        bad = _non_finite(params, f"cues[{i}].params")
        if bad:
            raise ConfigError(src, bad)
        parsed.append(params)
        effective = params.model_dump(mode="json")
        entries.append(entry.model_copy(update={"params": effective, "name": None}))
    cfg = cfg.model_copy(update={"cues": entries})
    return LoadedConfig(cfg, parsed, src)


def load_config(path: str | Path, registry: CueRegistry | None = None) -> LoadedConfig:
    """Read and validate a YAML configuration file."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError(p, f"cannot read config: {exc.strerror}") from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(p, f"not valid YAML: {exc}") from exc
    return parse_config(doc, p, registry)


def default_config_path() -> Path:
    """The ``configs/default.yaml`` shipped with monohazard."""
    here = Path(__file__).resolve().parent
    for cand in (here / "data" / "default.yaml", here.parent / "configs" / "default.yaml"):
        if cand.exists():
            return cand
    raise ConfigError(here / "data" / "default.yaml", "default configuration not found in the installation")
