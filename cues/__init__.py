"""Cue plugins: each turns the camera stream into per-cell hazard evidence."""

from monohazard.cues.base import (
    HAZARD_CLASSES,
    Cue,
    CueConfig,
    CueObservation,
    CueSetup,
    FrameContext,
    HazardClass,
)

__all__ = ["HAZARD_CLASSES", "Cue", "CueConfig", "CueObservation", "CueSetup", "FrameContext", "HazardClass"]
