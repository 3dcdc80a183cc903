"""Scoring hazard maps against a scene's ground truth (definitions: docs/BENCHMARK.md).

Everything is evaluated on the ground-truth grid (world frame, 5 cm). The run's maps are in
the odom frame; ``world_T_odom`` (the ground-truth base pose at the run's first frame)
places them in the world, and each ground-truth cell reads the run cell under its centre.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import binary_dilation

from monohazard.errors import InputError
from monohazard.geometry.camera import Mounting, PinholeCamera, project_base_points
from monohazard.geometry.transforms import invert

FREE, DROPOFF, OVERHANG, OBSTACLE, OUTSIDE = 0, 1, 2, 3, 4
EDGE_BAND = 0.3  # m behind a drop edge
VIEW_RANGE = 4.0  # m: "observed" = in the camera's view within this range at some frame
#: Version of the scoring rules, part of every stored score's key (``bench.run._score_key``):
#: raise it whenever a change to this module can change a score, so no stale score is reused.
#: 2: observed from every ground-truth pose of the drive (frames the run refused included);
#: an overhang footprint cell is observed when the overhang's surface above it was in view.
SCORER_VERSION = 3


@dataclass(frozen=True)
class GroundTruth:
    """A scene's ground truth as written by the generator (``ground_truth/``)."""

    codes: NDArray[np.uint8]
    resolution: float
    origin_xy: tuple[float, float]
    drop_edges: list[tuple[str, NDArray[np.float64], NDArray[np.float64]]]
    band: tuple[float, float]
    #: (id, min corner, max corner) of every overhanging structure (world, m; ``hazards.json``)
    overhangs: list[tuple[str, NDArray[np.float64], NDArray[np.float64]]] = field(default_factory=list)

    @classmethod
    def load(cls, scene_dir: Path) -> GroundTruth:
        gt = scene_dir / "ground_truth"
        try:
            g = np.load(gt / "grid.npz")
            hz = json.loads((gt / "hazards.json").read_text())
        except OSError as exc:
            raise InputError(gt, f"ground truth missing: {exc}") from exc
        edges = [
            (str(e["id"]), np.asarray(e["p0"], float), np.asarray(e["p1"], float)) for e in hz.get("drop_edges", [])
        ]
        band = tuple(hz.get("band", (0.05, 1.6)))
        overhangs = [
            (str(o["id"]), np.asarray(o["min"], float), np.asarray(o["max"], float)) for o in hz.get("overhangs", [])
        ]
        return cls(
            np.asarray(g["codes"], np.uint8),
            float(g["resolution"]),
            tuple(map(float, g["origin_xy"])),  # type: ignore[arg-type]
            edges,
            (float(band[0]), float(band[1])),
            overhangs,
        )

    def centers(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World x, y of every cell centre, each (rows, cols)."""
        rows, cols = self.codes.shape
        x = self.origin_xy[0] + (np.arange(cols) + 0.5) * self.resolution
        y = self.origin_xy[1] + (np.arange(rows) + 0.5) * self.resolution
        return np.meshgrid(x, y)

    def overhang_surface_points(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Points of the overhanging surfaces above the overhang footprint cells.

        For every ``OVERHANG`` cell under an overhang box of ``hazards.json``: the box's lowest
        and highest height inside the band, at the cell centre (a table top's underside and
        top, a shelf's brackets and board).

        Returns
        -------
        cells : ndarray of int64, shape (N,)
            Flat index of the footprint cell each point belongs to.
        points : ndarray of float64, shape (N, 3)
            World x, y, z (m).
        """
        X, Y = self.centers()
        foot = self.codes == OVERHANG
        cells: list[NDArray[np.int64]] = []
        pts: list[NDArray[np.float64]] = []
        for _, lo, hi in self.overhangs:
            inside = (lo[0] <= X) & (hi[0] > X) & (lo[1] <= Y) & (hi[1] > Y)
            under = foot & inside
            idx = np.flatnonzero(under)
            z0, z1 = max(float(lo[2]), self.band[0]), min(float(hi[2]), self.band[1])
            if not len(idx) or z1 < z0:
                continue
            for z in sorted({z0, z1}):
                cells.append(idx)
                pts.append(np.column_stack([X.ravel()[idx], Y.ravel()[idx], np.full(len(idx), z)]))
        if not cells:
            return np.zeros(0, np.int64), np.zeros((0, 3))
        return np.concatenate(cells), np.concatenate(pts)

    def edge_distance(self, edge: int) -> NDArray[np.float64]:
        """Distance (m) of every cell centre to drop edge ``edge`` (a segment)."""
        X, Y = self.centers()
        _, p0, p1 = self.drop_edges[edge]
        return segment_distance(X, Y, p0, p1)

    def edge_band(self) -> tuple[NDArray[np.bool_], list[NDArray[np.bool_]]]:
        """Drop-off cells within EDGE_BAND of any drop edge, and each edge's own band."""
        per = [(self.codes == DROPOFF) & (self.edge_distance(i) <= EDGE_BAND) for i in range(len(self.drop_edges))]
        union = np.zeros(self.codes.shape, bool)
        for b in per:
            union |= b
        return union, per


def segment_distance(
    X: NDArray[np.float64], Y: NDArray[np.float64], p0: NDArray[np.float64], p1: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance of points (X, Y) to the segment p0-p1."""
    d = p1 - p0
    L2 = float(d @ d) or 1e-12
    t = np.clip(((X - p0[0]) * d[0] + (Y - p0[1]) * d[1]) / L2, 0.0, 1.0)
    return np.asarray(np.hypot(X - (p0[0] + t * d[0]), Y - (p0[1] + t * d[1])), dtype=np.float64)


def closest_approach(gt: GroundTruth, world_T_base: NDArray[np.float64]) -> float | None:
    """Closest distance (m) the robot's base came to any drop edge over a drive (None: no drop edge).

    ``world_T_base``: (N, 4, 4) base poses of the drive in the ground-truth world frame. A drive
    that ends far from its edge cannot see the edge at close range; the breakdown's
    ``approach_m`` factor bins scenes by this distance (docs/BENCHMARK.md).
    """
    if not gt.drop_edges or len(world_T_base) == 0:
        return None
    X, Y = world_T_base[:, 0, 3], world_T_base[:, 1, 3]
    # d = min over frames i and edges e of dist((x_i, y_i), segment p0_e p1_e)
    return float(min(float(segment_distance(X, Y, p0, p1).min()) for _, p0, p1 in gt.drop_edges))


def sample_run_grid(
    gt: GroundTruth,
    values: NDArray[np.generic],
    resolution: float,
    origin_xy: tuple[float, float],
    world_T_odom: NDArray[np.float64],
    fill: float | bool,
) -> NDArray[np.generic]:
    """Run-grid values (odom frame) at every ground-truth cell centre (world frame)."""
    X, Y = gt.centers()
    odom_T_world = invert(world_T_odom)
    xo = odom_T_world[0, 0] * X + odom_T_world[0, 1] * Y + odom_T_world[0, 3]
    yo = odom_T_world[1, 0] * X + odom_T_world[1, 1] * Y + odom_T_world[1, 3]
    c = np.floor((xo - origin_xy[0]) / resolution).astype(int)
    r = np.floor((yo - origin_xy[1]) / resolution).astype(int)
    inside = (r >= 0) & (r < values.shape[0]) & (c >= 0) & (c < values.shape[1])
    out = np.full(X.shape, fill, dtype=values.dtype)
    out[inside] = values[r[inside], c[inside]]
    return out


class ViewAccumulator:
    """Marks ground-truth cells that were in the camera's view within VIEW_RANGE at some pose.

    ``seen``: the cell centre at floor height was inside the image within range.
    ``seen_overhang``: for an overhang footprint cell, the overhang's surface above it (its
    lowest or highest height inside the band, :meth:`GroundTruth.overhang_surface_points`) was;
    a footprint cell under no listed overhang box falls back to ``seen``. Every other cell: ``seen``.
    Feed it every ground-truth pose of the drive (:meth:`add`), not only the frames a run accepted.
    """

    def __init__(self, gt: GroundTruth, camera: PinholeCamera, mounting: Mounting) -> None:
        self.gt = gt
        self.camera = camera
        self.base_T_cam = mounting.base_T_cam
        X, Y = gt.centers()
        self.pts = np.column_stack([X.ravel(), Y.ravel(), np.zeros(X.size)])
        self.seen = np.zeros(gt.codes.shape, bool)
        self._oh_cells, self._oh_pts = gt.overhang_surface_points()
        self._oh_seen = np.zeros(gt.codes.size, bool)
        self._oh_listed = np.zeros(gt.codes.size, bool)
        self._oh_listed[self._oh_cells] = True

    def _visible_points(self, world_T_base: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.bool_]:
        """(N,) world points inside the image and within VIEW_RANGE (horizontal) of the camera."""
        base_T_world = invert(world_T_base)
        P = pts @ base_T_world[:3, :3].T + base_T_world[:3, 3]
        near = np.hypot(P[:, 0] - self.base_T_cam[0, 3], P[:, 1] - self.base_T_cam[1, 3]) <= VIEW_RANGE
        vis = np.zeros(len(P), bool)
        idx = np.nonzero(near & (P[:, 0] > 0))[0]
        if len(idx):
            uv, front = project_base_points(self.camera, self.base_T_cam, P[idx])
            vis[idx] = front & self.camera.in_image(uv)
        return vis

    def visible(self, world_T_base: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Cells (at floor height) inside the image and within range at this pose."""
        return self._visible_points(world_T_base, self.pts).reshape(self.gt.codes.shape)

    def add(self, world_T_base: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Accumulate one ground-truth pose; returns the floor-height visibility at it."""
        v = self.visible(world_T_base)
        self.seen |= v
        if len(self._oh_cells):
            self._oh_seen[self._oh_cells[self._visible_points(world_T_base, self._oh_pts)]] = True
        return v

    @property
    def seen_overhang(self) -> NDArray[np.bool_]:
        """Observed cells for the overhang class (see the class docstring)."""
        flat = np.where(self._oh_listed, self._oh_seen, self.seen.ravel())
        return flat.reshape(self.gt.codes.shape)


@dataclass
class ClassScore:
    recall: float | None = None
    precision: float | None = None
    f1: float | None = None
    positives: int = 0
    lethal: int = 0


@dataclass
class SceneScore:
    scene: str
    dropoff: ClassScore = field(default_factory=ClassScore)
    overhang: ClassScore = field(default_factory=ClassScore)
    false_alarm_rate: float | None = None
    free_observed: int = 0
    #: hazard-free rooms: share of the observed free floor that the final maps hold free in both
    #: layers (the rest is unknown or lethal); None elsewhere or when the free masks were not given
    known_free_rate: float | None = None
    detection_distance: dict[str, float | None] = field(default_factory=dict)
    factors: dict[str, object] = field(default_factory=dict)
    #: frames the run processed / frames with a ground-truth pose that it refused (still observed)
    frames_processed: int = 0
    frames_refused: int = 0

    def as_dict(self) -> dict[str, object]:
        return asdict(self)


def _f1(p: float | None, r: float | None) -> float | None:
    if p is None or r is None:
        return None
    return 0.0 if p + r == 0 else 2 * p * r / (p + r)


def score_maps(
    gt: GroundTruth,
    lethal: dict[str, NDArray[np.bool_]],
    seen: NDArray[np.bool_],
    scene: str = "",
    seen_overhang: NDArray[np.bool_] | None = None,
    free_maps: dict[str, NDArray[np.bool_]] | None = None,
) -> SceneScore:
    """Score final lethal masks (already sampled on the ground-truth grid).

    Parameters
    ----------
    gt : GroundTruth
    lethal : {"dropoff": mask, "overhang": mask}
        Cells marked lethal for each class, on the ground-truth grid.
    seen : ndarray of bool
        Observed cells (in view within 4 m at some ground-truth pose). A cell observed but
        not lethal is a miss, whether the map holds it free or unknown.
    seen_overhang : ndarray of bool, optional
        Observed cells for the overhang class (``ViewAccumulator.seen_overhang``); ``seen``
        when not given.
    free_maps : {"dropoff": mask, "overhang": mask}, optional
        Cells each final map holds free (p <= ``grid.free_probability``), on the ground-truth grid.
        In a hazard-free room, ``known_free_rate`` is the share of observed free floor that is
        free in both layers: what refused input and unknown cells cost the planner. The false-alarm
        rate keeps every observed free cell in its denominator, unknown ones included.
    """
    s = SceneScore(scene=scene)
    band, _ = gt.edge_band()
    care = (gt.codes != OBSTACLE) & (gt.codes != OUTSIDE)
    one_cell = np.ones((3, 3), bool)
    classes = (
        ("dropoff", DROPOFF, band, seen),
        ("overhang", OVERHANG, gt.codes == OVERHANG, seen if seen_overhang is None else seen_overhang),
    )
    for name, code, positives, observed in classes:
        cs = ClassScore()
        pos = positives & observed
        L = lethal[name]
        cs.positives = int(pos.sum())
        if cs.positives:
            cs.recall = float((L & pos).sum() / cs.positives)
        marked = L & care
        cs.lethal = int(marked.sum())
        if cs.lethal:
            near_class = binary_dilation(gt.codes == code, structure=one_cell)
            cs.precision = float((marked & near_class).sum() / cs.lethal)
        elif cs.positives:
            cs.precision = 1.0 if cs.recall == 0 else None
        cs.f1 = _f1(cs.precision, cs.recall)
        setattr(s, name, cs)
    if not band.any() and not (gt.codes == OVERHANG).any():
        floor_seen = (gt.codes == FREE) & seen
        s.free_observed = int(floor_seen.sum())
        if s.free_observed:
            any_lethal = lethal["dropoff"] | lethal["overhang"]
            s.false_alarm_rate = float((any_lethal & floor_seen).sum() / s.free_observed)
            if free_maps is not None:
                both_free = free_maps["dropoff"] & free_maps["overhang"]
                s.known_free_rate = float((both_free & floor_seen).sum() / s.free_observed)
    return s


class DetectionTracker:
    """Per-frame detection distance of each drop edge.

    An edge is detected at the first frame in which at least half of its edge-band cells
    that are visible in that frame are lethal; its distance is the robot's distance to the
    edge segment at that frame.
    """

    def __init__(self, gt: GroundTruth) -> None:
        self.gt = gt
        _, self.bands = gt.edge_band()
        self.distance: dict[str, float | None] = {e[0]: None for e in gt.drop_edges}

    def update(self, world_T_base: NDArray[np.float64], visible: NDArray[np.bool_], lethal: NDArray[np.bool_]) -> None:
        x, y = float(world_T_base[0, 3]), float(world_T_base[1, 3])
        for (eid, p0, p1), band in zip(self.gt.drop_edges, self.bands, strict=True):
            if self.distance[eid] is not None:
                continue
            vb = band & visible
            n = int(vb.sum())
            if n >= 4 and (lethal & vb).sum() >= 0.5 * n:
                self.distance[eid] = float(segment_distance(np.array(x), np.array(y), p0, p1))
