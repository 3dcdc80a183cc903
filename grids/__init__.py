"""Log-odds hazard grids: a rolling odom-frame window and the paper's image-space grid."""

from monohazard.grids.window import GridWindow, scatter_sum

__all__ = ["GridWindow", "scatter_sum"]
