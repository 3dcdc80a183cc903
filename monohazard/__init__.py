"""monohazard: monocular drop-off and overhang detection fused into log-odds grids."""

__version__ = "0.1.0"
