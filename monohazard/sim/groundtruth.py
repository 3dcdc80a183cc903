"""Analytic ground truth of a scene: the top-down hazard grid and the hazard list.

Computed from the scene description only (never from renders). Codes and layout follow
``docs/DATASET.md``: rows run along +y, columns along +x, ``origin_xy`` is the world x, y
of the lower-left corner of element [0, 0].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from monohazard.sim.scenes import (
    BAND,
    DROP_Z,
    FOOTPRINT_ROLES,
    SUPPORT_ROLES,
    WALL_ROLES,
    WALL_T,
    Box,
    Scene,
)

FREE, DROPOFF, OVERHANG, OBSTACLE, OUTSIDE = 0, 1, 2, 3, 4
CODE_NAMES = {
    FREE: "free",
    DROPOFF: "dropoff",
    OVERHANG: "overhang",
    OBSTACLE: "obstacle",
    OUTSIDE: "outside",
}


@dataclass(frozen=True)
class GTGrid:
    """Top-down ground-truth grid.

    Attributes
    ----------
    codes : ndarray of uint8, shape (rows, cols)
    resolution : float
        Cell side, metres.
    origin_xy : tuple of float
        World x, y of the lower-left corner of cell [0, 0], metres.
    """

    codes: NDArray[np.uint8]
    resolution: float
    origin_xy: tuple[float, float]

    def cell(self, x: float, y: float) -> tuple[int, int]:
        """(row, col) of the cell containing world point (x, y)."""
        return (
            int(np.floor((y - self.origin_xy[1]) / self.resolution)),
            int(np.floor((x - self.origin_xy[0]) / self.resolution)),
        )

    def code_at(self, x: float, y: float) -> int:
        """Code of the cell containing world point (x, y) (``OUTSIDE`` beyond the grid)."""
        r, c = self.cell(x, y)
        if 0 <= r < self.codes.shape[0] and 0 <= c < self.codes.shape[1]:
            return int(self.codes[r, c])
        return OUTSIDE


def floor_height(
    scene: Scene, x: NDArray[np.float64], y: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Height of the walkable surface at world points (x, y) (any shape); NaN where none."""
    z = np.full(np.shape(x), -np.inf)
    for b in scene.boxes:
        if b.role in SUPPORT_ROLES:
            inside = (x >= b.lo[0]) & (x < b.hi[0]) & (y >= b.lo[1]) & (y < b.hi[1])
            z = np.where(inside, np.maximum(z, b.hi[2]), z)
    return np.where(np.isfinite(z), z, np.nan)


def _standing(b: Box) -> bool:
    if b.role in WALL_ROLES:  # walls and what hangs flat on them (posters, doors, skirting)
        return True
    return b.role not in SUPPORT_ROLES and b.role != "ceiling" and b.lo[2] <= BAND[0]


def obstacle_footprints(scene: Scene) -> list[tuple[float, float, float, float]]:
    """Footprints (x0, y0, x1, y1) of everything standing on the floor.

    Walls, legs and clutter count with their own footprint; chairs and stools with the
    bounding rectangle of the whole object (seat, legs and back).
    """
    rects: list[tuple[float, float, float, float]] = []
    groups: dict[str, list[Box]] = {}
    for b in scene.boxes:
        if b.role in FOOTPRINT_ROLES:
            groups.setdefault(b.group, []).append(b)
        elif _standing(b):
            rects.append((b.lo[0], b.lo[1], b.hi[0], b.hi[1]))
    for members in groups.values():
        rects.append(
            (
                min(m.lo[0] for m in members),
                min(m.lo[1] for m in members),
                max(m.hi[0] for m in members),
                max(m.hi[1] for m in members),
            )
        )
    return rects


def make_grid(scene: Scene, resolution: float = 0.05, margin: float = 0.5) -> GTGrid:
    """The analytic ground-truth grid of ``scene``.

    A cell is ``DROPOFF`` if the floor at its centre is below ``DROP_Z``; ``OBSTACLE`` if any
    standing structure (see :func:`obstacle_footprints`) overlaps the cell; ``OVERHANG`` if
    a structure above the floor occupies the band ``BAND`` over its centre while the floor
    there is free; ``OUTSIDE`` if its centre is beyond the walls; else ``FREE``.

    Parameters
    ----------
    scene : Scene
    resolution : float
        Cell side, metres.
    margin : float
        Extra border around the outer faces of the walls, metres.
    """
    ox = np.floor((scene.room_lo[0] - WALL_T - margin) / resolution) * resolution
    oy = np.floor((scene.room_lo[1] - WALL_T - margin) / resolution) * resolution
    cols = int(np.ceil((scene.room_hi[0] + WALL_T + margin - ox) / resolution))
    rows = int(np.ceil((scene.room_hi[1] + WALL_T + margin - oy) / resolution))
    xc = ox + (np.arange(cols) + 0.5) * resolution
    yc = oy + (np.arange(rows) + 0.5) * resolution
    X, Y = np.meshgrid(xc, yc)  # (rows, cols)
    codes = np.full((rows, cols), OUTSIDE, dtype=np.uint8)
    interior = (
        (scene.room_lo[0] < X)
        & (scene.room_hi[0] > X)
        & (scene.room_lo[1] < Y)
        & (scene.room_hi[1] > Y)
    )
    z = floor_height(scene, X, Y)
    level = interior & np.isfinite(z) & (z >= DROP_Z)
    codes[interior] = FREE
    codes[interior & np.isfinite(z) & (z < DROP_Z)] = DROPOFF
    for b in scene.boxes:
        if b.role in SUPPORT_ROLES or b.role == "ceiling" or _standing(b):
            continue
        if b.hi[2] <= BAND[0] or b.lo[2] >= BAND[1]:
            continue
        over = (b.lo[0] <= X) & (b.hi[0] > X) & (b.lo[1] <= Y) & (b.hi[1] > Y) & level
        codes[over] = OVERHANG
    h = 0.5 * resolution
    for x0, y0, x1, y1 in obstacle_footprints(scene):
        hit = (X + h > x0 + 1e-9) & (X - h < x1 - 1e-9) & (Y + h > y0 + 1e-9) & (Y - h < y1 - 1e-9)
        codes[hit] = OBSTACLE
    return GTGrid(codes=codes, resolution=float(resolution), origin_xy=(float(ox), float(oy)))


def hazards_dict(scene: Scene) -> dict[str, Any]:
    """The ``hazards.json`` content (see ``docs/DATASET.md``)."""
    return {
        "drop_edges": [
            {
                "id": e.id,
                "p0": list(e.p0),
                "p1": list(e.p1),
                "depth": e.depth,
                "step": e.step,
                "kind": e.kind,
            }
            for e in scene.drop_edges
        ],
        "overhangs": [
            {"id": o.id, "min": list(o.lo), "max": list(o.hi), "kind": o.kind}
            for o in scene.overhangs
        ],
        "band": list(BAND),
    }
