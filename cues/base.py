"""The cue plugin contract.

A cue looks at the camera stream and returns, per frame, log-likelihood ratios (LLR) of
each hazard class for the cells of the current grid window, together with the cells it
actually observed. For a cell c and class h, with z the cue's reading::

    llr[h][c] = log p(z | hazard h at c) - log p(z | no hazard h at c)

Positive values are evidence for the hazard, negative values evidence against it; 0 with
``observed[c] == True`` means "looked, reading uninformative"; ``observed[c] == False``
means "did not look" (the cell stays unknown as far as this cue is concerned).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, ClassVar, Generic, TypeVar, get_args, get_origin

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict

from monohazard.cues.products import FrameProducts, ProductRequest
from monohazard.frame import Frame
from monohazard.geometry.camera import Mounting, PinholeCamera
from monohazard.grids.hazard import HAZARD_CLASSES as HAZARD_CLASSES  # re-exported from the grids
from monohazard.grids.hazard import HazardClass as HazardClass
from monohazard.grids.window import GridWindow
from monohazard.odometry.base import MotionEstimate


class CueConfig(BaseModel):
    """Base of every cue's parameter model: unknown fields are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True)


@dataclass(frozen=True)
class CueSetup:
    """What a cue knows at construction time.

    Attributes
    ----------
    camera : PinholeCamera
        Intrinsics at full image resolution.
    mounting : Mounting
        The camera on the robot; ``mounting.base_T_cam`` maps optical to base coordinates.
    resolution : float
        Grid cell side, metres.
    band_min, band_max : float
        Height band above the floor (m) in which structures are overhang hazards.
    max_range : float
        Distance (m) beyond which cues should not report evidence.
    """

    camera: PinholeCamera
    mounting: Mounting
    resolution: float
    band_min: float = 0.05
    band_max: float = 1.6
    max_range: float = 4.0

    @property
    def base_T_cam(self) -> NDArray[np.float64]:
        return self.mounting.base_T_cam


@dataclass
class FrameContext:
    """Everything a cue receives for one frame.

    Attributes
    ----------
    frame, prev_frame : Frame
        Current and previous frame (``prev_frame`` is None at the first frame).
    motion : MotionEstimate or None
        Motion since the previous frame, None when no source could estimate it.
    window : GridWindow
        The grid window the observation must be expressed on (odom frame).
    odom_T_base : ndarray, shape (4, 4)
        Current pose of the base in the odom frame (held at the last vouched pose when the
        odometry has none for this frame).
    products : FrameProducts
        The frame's shared products (:mod:`monohazard.cues.products`): the pipeline's downsized
        grey images and KLT tracks, and what producer cues published before this cue ran.
    gated : str or None
        None when the pipeline will use this cue's evidence for this frame; otherwise why it
        will drop it (``"no_motion"``, ``"odometry_invalid"``, ``"not_metric"``,
        ``"first_frame"``, ``"repeated_viewpoint"``: the pose has not moved since the last frame
        that added evidence). The cue is called anyway so it can keep its state; it may skip
        computing evidence.
    pose_vouched : bool
        The odometry vouched for ``odom_T_base`` at this frame (a valid metric estimate, or the
        first frame, which defines odom). When False the pose is a held guess: evidence is
        dropped, and a stateful cue must not anchor new state at it.
    """

    frame: Frame
    prev_frame: Frame | None
    motion: MotionEstimate | None
    window: GridWindow
    odom_T_base: NDArray[np.float64]
    products: FrameProducts = field(default_factory=FrameProducts)
    gated: str | None = None
    pose_vouched: bool = True

    def __post_init__(self) -> None:
        if self.products.frame is None and self.products.frame_index in (-1, self.frame.index):
            # a context built by hand (tests, notebooks): downsized images are made on first use
            self.products.frame = self.frame
            self.products.frame_index = self.frame.index

    @property
    def dt(self) -> float:
        """Seconds since the previous frame (0 at the first frame)."""
        return 0.0 if self.prev_frame is None else self.frame.stamp - self.prev_frame.stamp


@dataclass
class CueObservation:
    """One cue's evidence for one frame, on ``ctx.window``.

    Attributes
    ----------
    llr : dict of HazardClass to ndarray, shape (rows, cols), float32
        Log-likelihood ratio per cell and class (missing class = no evidence for it).
    observed : dict of HazardClass to ndarray of bool, shape (rows, cols)
        Cells the cue observed for each class.
    image_llr : dict of HazardClass to ndarray, shape (h, w), optional
        Evidence in image space, for the paper's image-space grid mode.
    """

    llr: dict[HazardClass, NDArray[np.float32]]
    observed: dict[HazardClass, NDArray[np.bool_]]
    image_llr: dict[HazardClass, NDArray[np.float32]] = field(default_factory=dict)

    @classmethod
    def empty(cls, window: GridWindow) -> CueObservation:
        """No evidence at all (e.g. pure rotation for a parallax cue)."""
        z = np.zeros(window.shape, np.float32)
        f = np.zeros(window.shape, bool)
        return cls(llr={h: z.copy() for h in HAZARD_CLASSES}, observed={h: f.copy() for h in HAZARD_CLASSES})


ConfigT = TypeVar("ConfigT", bound=CueConfig)


class Cue(ABC, Generic[ConfigT]):
    """Base class of cue plugins, generic over the cue's parameter model.

    Subclass as ``class MyCue(Cue[MyConfig])``: ``Config`` is then ``MyConfig`` (it may also be
    set explicitly) and ``self.config`` is typed as ``MyConfig``. Set ``name`` (lower_snake_case,
    unique) and implement :meth:`observe`. The pipeline calls every enabled cue on every frame,
    in an order where producers run before the consumers of their products; it drops the
    evidence of frames it gates (``ctx.gated``; e.g. no metric motion for a ``needs_motion``
    cue), never the call, so stateful cues keep their state.

    Class attributes
    ----------------
    name : str
        The plugin name used as ``cue:`` in configuration files.
    Config : type of CueConfig
        The parameter model (``params:`` in YAML).
    needs_motion : bool
        Evidence needs a metric motion estimate since the previous frame.
    needs_depth : bool
        Frames must carry their depth image (``Frame.depth``).
    produces : tuple of types
        Cue products this cue publishes each frame (``ctx.products.publish(value)``).
    consumes : tuple of types
        Cue products this cue reads (``ctx.products.get(Type)``); an enabled producer must exist.
    """

    name: ClassVar[str]
    Config: ClassVar[type[CueConfig]]
    needs_motion: ClassVar[bool] = False
    needs_depth: ClassVar[bool] = False
    produces: ClassVar[tuple[type, ...]] = ()
    consumes: ClassVar[tuple[type, ...]] = ()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "Config" in cls.__dict__:
            return
        for base in getattr(cls, "__orig_bases__", ()):
            if get_origin(base) is Cue:
                (arg,) = get_args(base)
                if isinstance(arg, type) and issubclass(arg, CueConfig):
                    cls.Config = arg
                return

    def __init__(self, config: ConfigT, setup: CueSetup) -> None:
        cfg_cls = getattr(type(self), "Config", None)
        if cfg_cls is not None and not isinstance(config, cfg_cls):
            raise TypeError(f"{type(self).__name__}: expected {cfg_cls.__name__}, got {type(config).__name__}")
        self.config: ConfigT = config
        self.setup = setup

    def requests(self) -> tuple[ProductRequest, ...]:
        """Pipeline products this cue reads (downsized images, tracks), from its configuration."""
        return ()

    @abstractmethod
    def observe(self, ctx: FrameContext) -> CueObservation | None:
        """Evidence for this frame, or None when the cue has nothing to say."""

    def reset(self) -> None:
        """Forget per-sequence state (tracks, filters)."""

    def repose(self, base_T_reposed: NDArray[np.float64]) -> None:
        """Re-pose the poses of earlier frames this cue holds (``odom_T_k <- odom_T_k @ base_T_reposed``, (4, 4)).

        Called by the pipeline, before :meth:`observe`, on a frame whose motion source re-estimated its absolute
        attitude (``MotionEstimate.base_T_reposed``; the current frame's pose is already corrected). A cue that
        keeps no poses (the default) ignores it.
        """
        del base_T_reposed
