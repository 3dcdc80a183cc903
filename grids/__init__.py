"""Log-odds hazard grids: a rolling odom-frame window, the one evidence path, and the paper's image-space grid."""

from monohazard.grids.evidence import CellEvidence, EvidenceError, Readings, cell_evidence
from monohazard.grids.hazard import HAZARD_CLASSES, HazardClass
from monohazard.grids.window import GridWindow, scatter_sum

__all__ = [
    "HAZARD_CLASSES",
    "CellEvidence",
    "EvidenceError",
    "GridWindow",
    "HazardClass",
    "Readings",
    "cell_evidence",
    "scatter_sum",
]
