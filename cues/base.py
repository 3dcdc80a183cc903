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
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict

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
        Current pose of the base in the odom frame.
    shared : dict
        Per-frame products cues share (documented keys: ``"room_layout"`` from the box
        model cue, ``"sparse_flow"`` tracks). Cleared every frame.
    """

    frame: Frame
    prev_frame: Frame | None
    motion: MotionEstimate | None
    window: GridWindow
    odom_T_base: NDArray[np.float64]
    shared: dict[str, Any] = field(default_factory=dict)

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


class Cue(ABC):
    """Base class of cue plugins.

    Subclasses set ``name`` (lower_snake_case, unique), ``Config`` (a :class:`CueConfig`
    subclass; its defaults must be valid) and implement :meth:`observe`.
    ``needs_motion`` cues are skipped (no evidence) on frames without a metric motion
    estimate. ``produces`` lists image-space products the cue writes into ``ctx.shared``.
    """

    name: ClassVar[str]
    Config: ClassVar[type[CueConfig]]
    needs_motion: ClassVar[bool] = False
    needs_depth: ClassVar[bool] = False

    def __init__(self, config: CueConfig, setup: CueSetup) -> None:
        self.config = config
        self.setup = setup

    @abstractmethod
    def observe(self, ctx: FrameContext) -> CueObservation | None:
        """Evidence for this frame, or None when the cue has nothing to say."""

    def reset(self) -> None:  # noqa: B027 - optional hook
        """Forget per-sequence state (tracks, filters)."""
