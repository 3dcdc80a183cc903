"""Procedural indoor scenes as plain data, built from a kind and a seed.

World frame: z up, metres; the robot's floor has its top at z = 0 and the robot drives
along +x from near the origin. Every solid is an axis-aligned box, so the ground truth
(:mod:`monohazard.sim.groundtruth`) is computed exactly from this description, never from
renders. A drop-off is a real hole in the robot-level floor with a lower level (stair treads
or a lower floor) below it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from monohazard.errors import ConfigError
from monohazard.sim.textures import TextureSpec

SCENE_VERSION = 1

#: Height band above the floor in which a structure is an overhang, metres.
BAND = (0.05, 1.6)
#: A floor surface below this height is a drop-off, metres.
DROP_Z = -0.05

#: Walkable surfaces (tops of these boxes are floor).
SUPPORT_ROLES = frozenset({"floor", "lower_floor", "tread"})
#: Groups whose whole footprint counts as obstacle (chairs, stools, benches).
FOOTPRINT_ROLES = frozenset({"chair", "stool", "bench"})
#: Flat things on a wall (posters, doors, skirting boards): standing structure like the wall.
WALL_ROLES = frozenset({"wall", "decor"})

WALL_T = 0.15

XY = tuple[float, float]
XYZ = tuple[float, float, float]


@dataclass(frozen=True)
class Box:
    """An axis-aligned solid box.

    Attributes
    ----------
    name : str
        Unique name (also the MuJoCo geom name).
    lo, hi : tuple of float
        Minimum and maximum corners in the world frame, metres.
    role : str
        ``floor`` (robot level), ``lower_floor``, ``tread``, ``wall``, ``ceiling``,
        ``table_top``, ``leg``, ``shelf``, ``bracket``, ``clutter``, ``chair``, ``stool``.
    material : str
        Key into :attr:`Scene.materials`.
    group : str
        The object the box belongs to (e.g. ``table0``, ``chair3``).
    """

    name: str
    lo: XYZ
    hi: XYZ
    role: str
    material: str
    group: str = ""

    @property
    def center(self) -> XYZ:
        return (
            0.5 * (self.lo[0] + self.hi[0]),
            0.5 * (self.lo[1] + self.hi[1]),
            0.5 * (self.lo[2] + self.hi[2]),
        )

    @property
    def half(self) -> XYZ:
        return (
            0.5 * (self.hi[0] - self.lo[0]),
            0.5 * (self.hi[1] - self.lo[1]),
            0.5 * (self.hi[2] - self.lo[2]),
        )


@dataclass(frozen=True)
class DropEdge:
    """A boundary segment of the robot-level floor beyond which the floor drops.

    The drop side is to the left of ``p0 -> p1`` (seen from above, z up).

    Attributes
    ----------
    id : str
    p0, p1 : tuple of float
        World x, y of the segment ends, metres.
    depth : float
        Greatest fall height beyond the edge (total depth of the lower level), metres.
    step : float
        Height of the first drop right beyond the edge (one riser for stairs), metres.
    kind : str
        ``stairs`` or ``ledge``.
    """

    id: str
    p0: XY
    p1: XY
    depth: float
    step: float
    kind: str


@dataclass(frozen=True)
class Overhang:
    """A structure in the height band above free floor (table top, shelf).

    Attributes
    ----------
    id : str
    lo, hi : tuple of float
        Axis-aligned bounds in the world frame, metres.
    kind : str
        ``table`` or ``shelf``.
    """

    id: str
    lo: XYZ
    hi: XYZ
    kind: str


@dataclass(frozen=True)
class PathSpec:
    """The robot's drive through the scene (see :mod:`monohazard.sim.path`).

    Attributes
    ----------
    start_xy : tuple of float
        Base position at the first frame, world metres.
    heading : float
        Mean heading, radians from world +x.
    travel : float
        Distance the base may drive along the path before it must stop, metres. Chosen so
        that it stops at least ``stop_gap`` before the first hazard it heads for.
    yaw_amp : float
        Amplitude of the sinusoidal heading change, radians.
    yaw_period : float
        Period of the heading change, seconds.
    yaw_phase : float
        Phase of the heading change, radians.
    hazard_distance : float
        Distance from the start to the first hazard on the path along the heading
        (inf in hazard-free scenes), metres.
    """

    start_xy: XY
    heading: float
    travel: float
    yaw_amp: float
    yaw_period: float
    yaw_phase: float
    hazard_distance: float
    bob_amp: float = 0.0
    bob_freq: float = 1.5
    pitch_wobble: float = 0.0
    stops: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class Light:
    """A MuJoCo light (see the MJCF ``light`` element).

    Attributes
    ----------
    name : str
    pos : tuple of float
        World position, metres.
    dir : tuple of float
        Direction the light points (need not be normalised).
    diffuse : float
        Grey diffuse intensity.
    specular : float
        Grey specular intensity (highlights on glossy materials).
    directional : bool
    castshadow : bool
    cutoff : float
        Spot cone half-angle, degrees (ignored for directional lights).
    attenuation : tuple of float
        Constant, linear, quadratic attenuation.
    """

    name: str
    pos: XYZ
    dir: XYZ
    diffuse: float
    specular: float = 0.0
    directional: bool = False
    castshadow: bool = False
    cutoff: float = 180.0
    attenuation: XYZ = (1.0, 0.0, 0.0)


@dataclass(frozen=True)
class Scene:
    """A complete scene description.

    Attributes
    ----------
    kind, seed : str, int
        What :func:`make_scene` was called with.
    room_lo, room_hi : tuple of float
        Inner faces of the walls (x, y), metres.
    ceiling_z : float
        Height of the ceiling's lower face, metres.
    boxes : tuple of Box
    materials : dict of str to TextureSpec
    drop_edges : tuple of DropEdge
    overhangs : tuple of Overhang
    path : PathSpec
    """

    kind: str
    seed: int
    room_lo: XY
    room_hi: XY
    ceiling_z: float
    boxes: tuple[Box, ...]
    materials: dict[str, TextureSpec]
    drop_edges: tuple[DropEdge, ...]
    overhangs: tuple[Overhang, ...]
    path: PathSpec
    version: int = SCENE_VERSION
    lights: tuple[Light, ...] = ()
    ambient: float = 0.55
    shadows: bool = False
    emissive: tuple[str, ...] = ()
    factors: dict[str, object] = field(default_factory=dict)
    camera: dict[str, object] = field(default_factory=dict)
    effects: dict[str, object] = field(default_factory=dict)

    @property
    def hazard_free(self) -> bool:
        return not self.drop_edges and not self.overhangs

    def box(self, name: str) -> Box:
        """The box called ``name`` (KeyError if there is none)."""
        for b in self.boxes:
            if b.name == name:
                return b
        raise KeyError(name)


# --------------------------------------------------------------------------- builder

_FLOOR_COLOURS = [
    (0.62, 0.52, 0.42),
    (0.55, 0.55, 0.58),
    (0.70, 0.62, 0.50),
    (0.45, 0.40, 0.35),
    (0.60, 0.66, 0.60),
]
_WALL_COLOURS = [
    (0.85, 0.82, 0.75),
    (0.75, 0.80, 0.85),
    (0.80, 0.75, 0.70),
    (0.70, 0.78, 0.70),
    (0.88, 0.86, 0.84),
]
_WOOD_COLOURS = [(0.60, 0.42, 0.25), (0.72, 0.55, 0.35), (0.45, 0.30, 0.20), (0.80, 0.68, 0.50)]
_BRIGHT_COLOURS = [
    (0.75, 0.30, 0.25),
    (0.25, 0.45, 0.70),
    (0.30, 0.60, 0.35),
    (0.80, 0.70, 0.25),
    (0.55, 0.35, 0.60),
]


@dataclass
class _Builder:
    kind: str
    seed: int
    rng: np.random.Generator
    boxes: list[Box] = field(default_factory=list)
    materials: dict[str, TextureSpec] = field(default_factory=dict)
    drop_edges: list[DropEdge] = field(default_factory=list)
    overhangs: list[Overhang] = field(default_factory=list)
    # Footprints (x0, y0, x1, y1) nothing else may be placed on.
    taken: list[tuple[float, float, float, float]] = field(default_factory=list)
    counter: dict[str, int] = field(default_factory=dict)

    def uniform(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def pick(self, options: list[tuple[float, float, float]]) -> tuple[float, float, float]:
        c = options[int(self.rng.integers(len(options)))]
        jitter = self.rng.uniform(-0.05, 0.05, 3)
        r, g, b = (float(np.clip(v + j, 0.05, 0.95)) for v, j in zip(c, jitter, strict=True))
        return (r, g, b)

    def material(
        self, name: str, pattern: str, rgb: tuple[float, float, float], tile_m: float
    ) -> str:
        # Small objects (tile under half a metre) get a smaller PNG: same texel size.
        size = 512 if tile_m >= 0.5 else 256
        self.materials[name] = TextureSpec(
            pattern=pattern, rgb=rgb, seed=int(self.rng.integers(1 << 30)), tile_m=tile_m, size=size
        )
        return name

    def new_id(self, prefix: str) -> str:
        k = self.counter.get(prefix, 0)
        self.counter[prefix] = k + 1
        return f"{prefix}{k}"

    def add(self, name: str, lo: XYZ, hi: XYZ, role: str, material: str, group: str = "") -> Box:
        if not all(h > lo_ for lo_, h in zip(lo, hi, strict=True)):
            raise ValueError(f"box {name}: empty extent {lo} .. {hi}")
        b = Box(name=name, lo=lo, hi=hi, role=role, material=material, group=group)
        self.boxes.append(b)
        return b

    def free(self, x0: float, y0: float, x1: float, y1: float, gap: float = 0.15) -> bool:
        return all(
            x1 + gap <= a0 or x0 - gap >= a1 or y1 + gap <= b0 or y0 - gap >= b1
            for a0, b0, a1, b1 in self.taken
        )


def _room(
    b: _Builder,
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    height: float,
    z_bottom: float,
    hole: tuple[float, float, float, float] | None,
) -> None:
    """Walls, ceiling and the robot-level floor (top at z = 0) minus an optional hole."""
    floor = b.material(
        "floor",
        str(b.rng.choice(["tiles", "noise", "wood", "speckle"])),
        b.pick(_FLOOR_COLOURS),
        b.uniform(0.6, 1.0),
    )
    wall = b.material(
        "wall", str(b.rng.choice(["noise", "speckle"])), b.pick(_WALL_COLOURS), b.uniform(0.6, 1.0)
    )
    ceil = b.material("ceiling", "speckle", b.pick(_WALL_COLOURS), 0.8)
    pieces: list[tuple[float, float, float, float]] = []
    if hole is None:
        pieces.append((x0, y0, x1, y1))
    else:
        hx0, hy0, hx1, hy1 = hole
        pieces.append((x0, y0, hx0, y1))
        if hx1 < x1:
            pieces.append((hx1, y0, x1, y1))
        if hy0 > y0:
            pieces.append((hx0, y0, hx1, hy0))
        if hy1 < y1:
            pieces.append((hx0, hy1, hx1, y1))
    for i, (a0, c0, a1, c1) in enumerate(pieces):
        if a1 - a0 > 1e-6 and c1 - c0 > 1e-6:
            b.add(f"floor{i}", (a0, c0, z_bottom), (a1, c1, 0.0), "floor", floor, "floor")
    t = WALL_T
    b.add("wall_xmin", (x0 - t, y0 - t, z_bottom), (x0, y1 + t, height), "wall", wall, "walls")
    b.add("wall_xmax", (x1, y0 - t, z_bottom), (x1 + t, y1 + t, height), "wall", wall, "walls")
    b.add("wall_ymin", (x0, y0 - t, z_bottom), (x1, y0, height), "wall", wall, "walls")
    b.add("wall_ymax", (x0, y1, z_bottom), (x1, y1 + t, height), "wall", wall, "walls")
    b.add(
        "ceiling",
        (x0 - t, y0 - t, height),
        (x1 + t, y1 + t, height + 0.1),
        "ceiling",
        ceil,
        "ceiling",
    )


def _hole_edges(
    b: _Builder,
    hole: tuple[float, float, float, float],
    room: tuple[float, float, float, float],
    depth: float,
    step: float,
    kind: str,
) -> None:
    """Drop edges along the hole's sides that border robot-level floor (CCW: drop on the left)."""
    hx0, hy0, hx1, hy1 = hole
    x0, y0, x1, y1 = room
    eps = 1e-6
    # CCW around the hole keeps the hole (the drop side) on the left.
    if hy0 > y0 + eps:
        b.drop_edges.append(DropEdge(b.new_id("edge"), (hx0, hy0), (hx1, hy0), depth, step, kind))
    if hx1 < x1 - eps:
        b.drop_edges.append(DropEdge(b.new_id("edge"), (hx1, hy0), (hx1, hy1), depth, depth, kind))
    if hy1 < y1 - eps:
        b.drop_edges.append(DropEdge(b.new_id("edge"), (hx1, hy1), (hx0, hy1), depth, step, kind))
    if hx0 > x0 + eps:
        b.drop_edges.append(DropEdge(b.new_id("edge"), (hx0, hy1), (hx0, hy0), depth, step, kind))


def _stairs(
    b: _Builder,
    hole: tuple[float, float, float, float],
    z_bottom: float,
    n: int,
    riser: float,
    tread: float,
) -> None:
    """Stairs going down along +x inside ``hole``; the last step is the lower floor."""
    hx0, hy0, hx1, hy1 = hole
    mat = b.material(
        "stairs",
        str(b.rng.choice(["wood", "noise", "tiles"])),
        b.pick(_FLOOR_COLOURS + _WOOD_COLOURS),
        b.uniform(0.5, 0.8),
    )
    low = b.material(
        "lower_floor",
        str(b.rng.choice(["tiles", "noise", "speckle"])),
        b.pick(_FLOOR_COLOURS),
        b.uniform(0.6, 1.0),
    )
    for k in range(1, n):
        b.add(
            f"tread{k}",
            (hx0 + (k - 1) * tread, hy0, z_bottom),
            (hx0 + k * tread, hy1, -k * riser),
            "tread",
            mat,
            "stairs",
        )
    b.add(
        "lower_floor",
        (hx0 + (n - 1) * tread, hy0, z_bottom),
        (hx1, hy1, -n * riser),
        "lower_floor",
        low,
        "stairs",
    )


def _table(b: _Builder, x0: float, y0: float, lx: float, ly: float, height: float) -> None:
    g = b.new_id("table")
    mat = b.material(f"{g}_wood", "wood", b.pick(_WOOD_COLOURS), b.uniform(0.5, 0.8))
    th = b.uniform(0.03, 0.05)
    leg = b.uniform(0.035, 0.05)
    inset = b.uniform(0.03, 0.08)
    top = b.add(f"{g}_top", (x0, y0, height - th), (x0 + lx, y0 + ly, height), "table_top", mat, g)
    for i, (cx, cy) in enumerate(
        [
            (x0 + inset, y0 + inset),
            (x0 + lx - inset - leg, y0 + inset),
            (x0 + inset, y0 + ly - inset - leg),
            (x0 + lx - inset - leg, y0 + ly - inset - leg),
        ]
    ):
        b.add(f"{g}_leg{i}", (cx, cy, 0.0), (cx + leg, cy + leg, height - th), "leg", mat, g)
    b.overhangs.append(Overhang(g, top.lo, top.hi, "table"))
    b.taken.append((x0, y0, x0 + lx, y0 + ly))


def _shelf(b: _Builder, lo_xy: XY, hi_xy: XY, height: float, wall_side: str) -> None:
    """A wall shelf board, top at ``height``, over lo_xy..hi_xy; brackets on the wall side."""
    g = b.new_id("shelf")
    mat = b.material(
        f"{g}_board",
        str(b.rng.choice(["wood", "noise"])),
        b.pick(_WOOD_COLOURS + _BRIGHT_COLOURS),
        b.uniform(0.4, 0.7),
    )
    th = b.uniform(0.02, 0.035)
    (x0, y0), (x1, y1) = lo_xy, hi_xy
    board = b.add(f"{g}_board", (x0, y0, height - th), (x1, y1, height), "shelf", mat, g)
    zb = height - th - b.uniform(0.12, 0.2)
    t = 0.02
    if wall_side in ("xmin", "xmax"):
        for i, yb in enumerate((y0 + 0.05, y1 - 0.05 - t)):
            xa, xb = (
                (x1 - 0.8 * (x1 - x0), x1) if wall_side == "xmax" else (x0, x0 + 0.8 * (x1 - x0))
            )
            b.add(f"{g}_bracket{i}", (xa, yb, zb), (xb, yb + t, height - th), "bracket", mat, g)
    else:
        for i, xb_ in enumerate((x0 + 0.05, x1 - 0.05 - t)):
            ya, yb = (
                (y1 - 0.8 * (y1 - y0), y1) if wall_side == "ymax" else (y0, y0 + 0.8 * (y1 - y0))
            )
            b.add(f"{g}_bracket{i}", (xb_, ya, zb), (xb_ + t, yb, height - th), "bracket", mat, g)
    b.overhangs.append(Overhang(g, (x0, y0, zb), board.hi, "shelf"))
    # A second board above the band now and then (not an overhang for a 1.6 m band).
    if b.rng.random() < 0.5:
        h2 = height + b.uniform(0.5, 0.6)
        b.add(f"{g}_board_upper", (x0, y0, h2 - th), (x1, y1, h2), "shelf", mat, g)
    b.taken.append((x0, y0, x1, y1))


def _chair(b: _Builder, cx: float, cy: float, stool: bool) -> None:
    g = b.new_id("stool" if stool else "chair")
    role = "stool" if stool else "chair"
    mat = b.material(
        f"{g}_mat",
        str(b.rng.choice(["wood", "noise"])),
        b.pick(_WOOD_COLOURS + _BRIGHT_COLOURS),
        b.uniform(0.3, 0.5),
    )
    s = b.uniform(0.30, 0.36) if stool else b.uniform(0.38, 0.46)
    h = b.uniform(0.6, 0.78) if stool and b.rng.random() < 0.6 else b.uniform(0.43, 0.48)
    th = 0.03
    leg = b.uniform(0.022, 0.035)
    x0, y0 = cx - s / 2, cy - s / 2
    b.add(f"{g}_seat", (x0, y0, h - th), (x0 + s, y0 + s, h), role, mat, g)
    for i, (lx, ly) in enumerate(
        [(x0, y0), (x0 + s - leg, y0), (x0, y0 + s - leg), (x0 + s - leg, y0 + s - leg)]
    ):
        b.add(f"{g}_leg{i}", (lx, ly, 0.0), (lx + leg, ly + leg, h - th), role, mat, g)
    if stool:
        r = 0.02
        b.add(
            f"{g}_rung",
            (x0 + leg, y0 + leg, 0.25),
            (x0 + s - leg, y0 + leg + r, 0.25 + r),
            role,
            mat,
            g,
        )
    else:
        top = h + b.uniform(0.38, 0.48)
        side = int(b.rng.integers(4))
        t = 0.025
        lo_b, hi_b = [
            ((x0, y0, h), (x0 + t, y0 + s, top)),
            ((x0 + s - t, y0, h), (x0 + s, y0 + s, top)),
            ((x0, y0, h), (x0 + s, y0 + t, top)),
            ((x0, y0 + s - t, h), (x0 + s, y0 + s, top)),
        ][side]
        b.add(f"{g}_back", lo_b, hi_b, role, mat, g)
    b.taken.append((x0, y0, x0 + s, y0 + s))


def _clutter(
    b: _Builder,
    n: int,
    area: tuple[float, float, float, float],
    avoid: list[tuple[float, float, float, float]],
) -> None:
    """Up to ``n`` boxes on the floor inside ``area``, away from ``avoid`` and taken spots."""
    ax0, ay0, ax1, ay1 = area
    placed = 0
    for _ in range(40 * n):
        if placed >= n:
            break
        sx, sy = b.uniform(0.2, 0.6), b.uniform(0.2, 0.6)
        sz = b.uniform(0.2, 0.8)
        if ax1 - ax0 <= sx or ay1 - ay0 <= sy:
            return
        x0 = b.uniform(ax0, ax1 - sx)
        y0 = b.uniform(ay0, ay1 - sy)
        rect = (x0, y0, x0 + sx, y0 + sy)
        if not b.free(*rect, gap=0.2):
            continue
        if any(
            not (rect[2] <= a0 or rect[0] >= a1 or rect[3] <= c0 or rect[1] >= c1)
            for a0, c0, a1, c1 in avoid
        ):
            continue
        g = b.new_id("clutter")
        mat = b.material(
            f"{g}_mat",
            str(b.rng.choice(["noise", "tiles", "speckle"])),
            b.pick(_BRIGHT_COLOURS + _WOOD_COLOURS),
            b.uniform(0.3, 0.6),
        )
        b.add(g, (x0, y0, 0.0), (x0 + sx, y0 + sy, sz), "clutter", mat, g)
        b.taken.append(rect)
        placed += 1


def _path(b: _Builder, start_y: float, hazard_x: float, stop_gap: float) -> PathSpec:
    """Drive along +x from x = 0; stop ``stop_gap`` before ``hazard_x`` (the first hazard)."""
    return PathSpec(
        start_xy=(0.0, start_y),
        heading=0.0,
        travel=max(hazard_x - stop_gap, 0.5),
        yaw_amp=float(np.radians(b.uniform(2.0, 4.0))),
        yaw_period=b.uniform(5.0, 9.0),
        yaw_phase=b.uniform(0.0, 2 * np.pi),
        hazard_distance=hazard_x,
    )


def _corridor(x1: float, y: float = 0.0, half: float = 0.8) -> tuple[float, float, float, float]:
    return (-1.0, y - half, x1, y + half)


# --------------------------------------------------------------------------- kinds


def _drop_scene(b: _Builder, stairs: bool) -> Scene:
    hx0 = b.uniform(5.8, 7.0)
    if stairs:
        n = int(b.rng.integers(3, 7))
        riser = b.uniform(0.15, 0.19)
        tread = b.uniform(0.26, 0.30)
        depth = n * riser
        step = riser
        x1 = hx0 + (n - 1) * tread + b.uniform(1.5, 2.5)
    else:
        depth = b.uniform(0.15, 0.5)
        step = depth
        n, riser, tread = 1, depth, 0.0
        x1 = hx0 + b.uniform(2.0, 3.0)
    full = b.rng.random() < 0.5
    if full:
        y0 = -b.uniform(1.5, 2.2)
        y1 = b.uniform(1.5, 2.2)
        hy0, hy1 = y0, y1
    else:
        w = b.uniform(1.8, 2.6)
        c = b.uniform(-0.3, 0.3)
        hy0, hy1 = c - w / 2, c + w / 2
        y0 = hy0 - b.uniform(0.8, 1.6)
        y1 = hy1 + b.uniform(0.8, 1.6)
    x0 = -1.0
    z_bottom = -depth - 0.1
    hole = (hx0, hy0, x1, hy1)
    height = b.uniform(2.5, 3.0)
    _room(b, x0, x1, y0, y1, height, z_bottom, hole)
    if stairs:
        _stairs(b, hole, z_bottom, n, riser, tread)
    else:
        low = b.material(
            "lower_floor",
            str(b.rng.choice(["tiles", "noise", "speckle"])),
            b.pick(_FLOOR_COLOURS),
            b.uniform(0.6, 1.0),
        )
        b.add("lower_floor", (hx0, hy0, z_bottom), (x1, hy1, -depth), "lower_floor", low, "ledge")
    _hole_edges(b, hole, (x0, y0, x1, y1), depth, step, "stairs" if stairs else "ledge")
    b.taken.append((hx0 - 0.3, hy0 - 0.3, x1, hy1 + 0.3))
    _clutter(
        b, int(b.rng.integers(2, 6)), (x0 + 0.05, y0 + 0.05, hx0 - 0.3, y1 - 0.05), [_corridor(hx0)]
    )
    return _finish(
        b, (x0, y0), (x1, y1), height, _path(b, b.uniform(-0.1, 0.1), hx0, b.uniform(0.6, 1.0))
    )


def _table_scene(b: _Builder) -> Scene:
    tx0 = b.uniform(5.8, 7.0)
    lx, ly = b.uniform(0.7, 1.2), b.uniform(1.0, 1.8)
    ty0 = b.uniform(-0.3, 0.3) - ly / 2
    x0, x1 = -1.0, tx0 + lx + b.uniform(1.0, 2.0)
    y0, y1 = ty0 - b.uniform(1.0, 2.0), ty0 + ly + b.uniform(1.0, 2.0)
    height = b.uniform(2.5, 3.0)
    _room(b, x0, x1, y0, y1, height, -0.1, None)
    _table(b, tx0, ty0, lx, ly, b.uniform(0.7, 0.8))
    _clutter(
        b, int(b.rng.integers(2, 6)), (x0 + 0.05, y0 + 0.05, x1 - 0.05, y1 - 0.05), [_corridor(tx0)]
    )
    return _finish(
        b, (x0, y0), (x1, y1), height, _path(b, b.uniform(-0.1, 0.1), tx0, b.uniform(0.6, 1.0))
    )


def _shelf_scene(b: _Builder) -> Scene:
    x1 = b.uniform(6.3, 7.5)
    depth = b.uniform(0.25, 0.4)
    length = b.uniform(1.2, 2.5)
    c = b.uniform(-0.3, 0.3)
    x0 = -1.0
    y0, y1 = c - length / 2 - b.uniform(0.8, 1.8), c + length / 2 + b.uniform(0.8, 1.8)
    height = b.uniform(2.5, 3.0)
    _room(b, x0, x1, y0, y1, height, -0.1, None)
    _shelf(b, (x1 - depth, c - length / 2), (x1, c + length / 2), b.uniform(1.1, 1.4), "xmax")
    _clutter(
        b, int(b.rng.integers(2, 5)), (x0 + 0.05, y0 + 0.05, x1 - 0.05, y1 - 0.05), [_corridor(x1)]
    )
    return _finish(
        b,
        (x0, y0),
        (x1, y1),
        height,
        _path(b, b.uniform(-0.1, 0.1), x1 - depth, b.uniform(0.6, 1.0)),
    )


def _mixed_scene(b: _Builder) -> Scene:
    """Staircase ahead, a table on the left and a wall shelf on the right of the path."""
    hx0 = b.uniform(9.0, 9.8)
    n = int(b.rng.integers(3, 7))
    riser, tread = b.uniform(0.15, 0.19), b.uniform(0.26, 0.30)
    depth = n * riser
    x0, x1 = -1.0, hx0 + (n - 1) * tread + b.uniform(1.5, 2.5)
    y0, y1 = -b.uniform(1.4, 1.7), b.uniform(2.4, 2.8)
    z_bottom = -depth - 0.1
    hole = (hx0, y0, x1, y1)
    height = b.uniform(2.6, 3.0)
    _room(b, x0, x1, y0, y1, height, z_bottom, hole)
    _stairs(b, hole, z_bottom, n, riser, tread)
    _hole_edges(b, hole, (x0, y0, x1, y1), depth, riser, "stairs")
    b.taken.append((hx0 - 0.3, y0, x1, y1))
    tx0 = b.uniform(5.0, 6.0)
    ty0 = b.uniform(0.9, 1.1)
    _table(
        b,
        tx0,
        ty0,
        b.uniform(0.7, 1.1),
        min(b.uniform(0.8, 1.2), y1 - ty0 - 0.3),
        b.uniform(0.7, 0.8),
    )
    sx0 = b.uniform(5.5, 6.5)
    _shelf(
        b,
        (sx0, y0),
        (sx0 + b.uniform(1.2, 2.0), y0 + b.uniform(0.25, 0.35)),
        b.uniform(1.1, 1.4),
        "ymin",
    )
    _clutter(
        b,
        int(b.rng.integers(1, 4)),
        (x0 + 0.05, y0 + 0.05, hx0 - 0.3, y1 - 0.05),
        [_corridor(hx0, half=0.7)],
    )
    return _finish(b, (x0, y0), (x1, y1), height, _path(b, 0.0, hx0, b.uniform(0.6, 0.9)))


def _open_scene(b: _Builder) -> Scene:
    x0, x1 = -1.0, b.uniform(7.0, 10.0)
    y0, y1 = -b.uniform(2.0, 3.0), b.uniform(2.0, 3.0)
    height = b.uniform(2.5, 3.0)
    _room(b, x0, x1, y0, y1, height, -0.1, None)
    # A few boxes along the walls, well away from the drive.
    _clutter(
        b,
        int(b.rng.integers(0, 4)),
        (x0 + 0.05, y0 + 0.05, x1 - 0.05, y1 - 0.05),
        [_corridor(x1, half=1.2)],
    )
    path = _path(b, b.uniform(-0.1, 0.1), x1, b.uniform(1.2, 1.6))
    return _finish(b, (x0, y0), (x1, y1), height, _replace_hazard(path))


def _cafe_scene(b: _Builder) -> Scene:
    x0, x1 = -1.0, b.uniform(8.0, 11.0)
    y0, y1 = -b.uniform(2.5, 3.5), b.uniform(2.5, 3.5)
    height = b.uniform(2.6, 3.0)
    _room(b, x0, x1, y0, y1, height, -0.1, None)
    aisle = 0.75
    spacing = b.uniform(0.9, 1.2)
    for gx in np.arange(0.8, x1 - 0.4, spacing):
        for gy in np.arange(y0 + 0.4, y1 - 0.3, spacing):
            cx = float(gx + b.uniform(-0.2, 0.2))
            cy = float(gy + b.uniform(-0.2, 0.2))
            r = 0.25
            if abs(cy) < aisle + r or b.rng.random() < 0.15:
                continue
            if not (x0 + r + 0.05 < cx < x1 - r - 0.05 and y0 + r + 0.05 < cy < y1 - r - 0.05):
                continue
            if not b.free(cx - r, cy - r, cx + r, cy + r, gap=0.1):
                continue
            _chair(b, cx, cy, stool=bool(b.rng.random() < 0.4))
    path = _path(b, b.uniform(-0.05, 0.05), x1, b.uniform(1.2, 1.6))
    return _finish(b, (x0, y0), (x1, y1), height, _replace_hazard(path))


def _replace_hazard(p: PathSpec) -> PathSpec:
    return PathSpec(
        p.start_xy, p.heading, p.travel, p.yaw_amp, p.yaw_period, p.yaw_phase, float("inf")
    )


def _finish(b: _Builder, lo: XY, hi: XY, height: float, path: PathSpec) -> Scene:
    return Scene(
        kind=b.kind,
        seed=b.seed,
        room_lo=lo,
        room_hi=hi,
        ceiling_z=height,
        boxes=tuple(b.boxes),
        materials=dict(b.materials),
        drop_edges=tuple(b.drop_edges),
        overhangs=tuple(b.overhangs),
        path=path,
    )


_KINDS: dict[str, Callable[[_Builder], Scene]] = {
    "stairs": lambda b: _drop_scene(b, stairs=True),
    "ledge": lambda b: _drop_scene(b, stairs=False),
    "table": _table_scene,
    "shelf": _shelf_scene,
    "mixed": _mixed_scene,
    "demo": _mixed_scene,
    "open": _open_scene,
    "cafe": _cafe_scene,
}

#: Scene kinds :func:`make_scene` knows (``random``: :mod:`monohazard.sim.random_scene`;
#: ``stratified``: the same with the design of :mod:`monohazard.sim.strata`).
KINDS: tuple[str, ...] = (*_KINDS, "random", "stratified")
#: Kinds without drop-offs or overhangs (false-alarm checks).
HAZARD_FREE_KINDS = frozenset({"open", "cafe"})


def make_scene(kind: str, seed: int) -> Scene:
    """Build the scene of ``kind`` from ``seed`` (deterministic).

    Parameters
    ----------
    kind : str
        One of :data:`KINDS`. ``demo`` is the built-in demo (a ``mixed`` scene:
        staircase ahead, table and wall shelf beside the path).
    seed : int
        Any non-negative integer.

    Raises
    ------
    ConfigError
        For an unknown kind (the message lists the known ones) or a negative seed.
    """
    if kind not in KINDS:
        raise ConfigError("scene", f"unknown scene kind {kind!r}; known kinds: {', '.join(KINDS)}")
    if int(seed) < 0:
        raise ConfigError("scene", f"seed: expected a non-negative integer, got {seed}")
    if kind == "random":
        from monohazard.sim.random_scene import random_scene

        return random_scene(int(seed))
    if kind == "stratified":
        from monohazard.sim.random_scene import random_scene
        from monohazard.sim.strata import stratum_of_seed

        return random_scene(int(seed), stratum_of_seed(int(seed)), kind="stratified")
    salt = sum((i + 1) * ord(c) for i, c in enumerate("mixed" if kind == "demo" else kind))
    rng = np.random.default_rng([int(seed), salt, SCENE_VERSION])
    return _KINDS[kind](_Builder(kind=kind, seed=int(seed), rng=rng))
