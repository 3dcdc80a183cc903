"""The hazard classes: one log-odds layer of the grids per class."""

from __future__ import annotations

import enum


class HazardClass(str, enum.Enum):
    """The two hazard layers."""

    DROPOFF = "dropoff"
    OVERHANG = "overhang"


HAZARD_CLASSES: tuple[HazardClass, ...] = (HazardClass.DROPOFF, HazardClass.OVERHANG)
