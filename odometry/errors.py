"""Errors of the odometry package."""

from __future__ import annotations

from monohazard.errors import MonohazardError


class OdometryError(MonohazardError):
    """A motion source could not estimate motion for a frame.

    Attributes
    ----------
    source : str
        Name of the source.
    frame_index : int
        The frame that failed (-1 when not frame-specific).
    """

    def __init__(self, source: str, frame_index: int, message: str) -> None:
        self.source = source
        self.frame_index = frame_index
        super().__init__(f"odometry source {source!r}, frame {frame_index}: {message}")
