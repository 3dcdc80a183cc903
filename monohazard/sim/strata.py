"""The stratified design of the ``validation`` split (scene kind ``stratified``).

A randomized split drawn scene by scene comes out unbalanced (the first validation split,
now ``validation_v1``: 17 of 32 rooms hazard-free, one tiled floor, no shelf). Here the
factors that decide what a figure means are set by construction and everything else is drawn
from the seed as in :func:`monohazard.sim.random_scene.random_scene`:

- **hazard kind x floor family, full cross**: each of the 7 kinds (stairs, curb, ledge,
  platform, table, shelf, hazard-free) meets each of the 6 floor families once:
  ``N_STRATA = 42`` scenes. Design index ``i`` has kind ``HAZARDS[i % 7]`` and floor
  ``FLOOR_FAMILIES[i % 6]`` (7 and 6 are coprime, so ``i = 0..41`` visits every pair once and
  any 7 consecutive scenes cover every kind, any 6 every floor).
- **hazard-free rooms**: each of the 6 look-alikes once (each on another floor); 3 of them are
  a cafe (6-11 chairs and stools, nothing in the overhang band).
- **cycled factors** (``h = i % 7``, ``f = i % 6``): lighting ``(h + f) % 4``, noise level
  ``(h + 2f) % 3``, fps ``(h + 3f) % 5``, image size ``((h + 3f + 1) % 4) // 2``, shadows
  ``((2h + f + 1) % 4) // 2``. Each level appears evenly (counts differ by at most one), every
  level meets every hazard kind and every floor family, and the cycled factors are nearly
  independent of each other (the coefficients minimise the chi-square of their pairwise
  counts over all linear choices with these properties).

The stratum of scene ``seed`` is ``stratum(seed - STRATIFIED_BASE)``; it is recorded in
``scene.json`` (``factors.stratum``).
"""

from __future__ import annotations

from typing import Any

from monohazard.sim.effects import NOISE_LEVELS
from monohazard.sim.random_scene import FLOOR_FAMILIES, HAZARDS, LIGHTINGS, LOOKALIKES

#: Bump when the design changes (part of the render cache key of kind ``stratified``).
STRATA_VERSION = 1

HAZARD_KINDS = HAZARDS  # stairs, curb, ledge, platform, table, shelf, none
FLOORS = FLOOR_FAMILIES  # tiles, planks, carpet, concrete, linoleum, rug
FPS = (10.0, 15.0, 20.0, 25.0, 30.0)
SIZES = ((640, 480), (1280, 720))
#: The hazard-free room on floor f has look-alike ``LOOKALIKES[(f + 3) % 6]`` (this puts
#: ``shadow``, which needs shadows on, where the design has shadows on).

N_STRATA = len(HAZARD_KINDS) * len(FLOORS)
#: Seed of design index 0; the validation split is seeds STRATIFIED_BASE .. STRATIFIED_BASE + 41.
STRATIFIED_BASE = 3000


def stratum(index: int) -> dict[str, Any]:
    """The fixed factors of design index ``index`` (taken modulo :data:`N_STRATA`), JSON-safe."""
    i = int(index) % N_STRATA
    h, f = i % len(HAZARD_KINDS), i % len(FLOORS)
    hazard = HAZARD_KINDS[h]
    width, height = SIZES[((h + 3 * f + 1) % 4) // 2]
    out: dict[str, Any] = {
        "index": i,
        "hazard": hazard,
        "floor": FLOORS[f],
        "lighting": LIGHTINGS[(h + f) % 4],
        "noise": NOISE_LEVELS[(h + 2 * f) % 3],
        "fps": FPS[(h + 3 * f) % 5],
        "width": width,
        "height": height,
        "shadows": ((2 * h + f + 1) % 4) // 2 == 1,
        "lookalike": LOOKALIKES[(f + 3) % 6] if hazard == "none" else None,
        "cafe": hazard == "none" and f % 2 == 0,
    }
    return out


def stratum_of_seed(seed: int) -> dict[str, Any]:
    """The stratum of scene ``seed`` of kind ``stratified``."""
    return stratum(int(seed) - STRATIFIED_BASE)
