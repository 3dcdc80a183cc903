"""Box-model cue: the IDE-3D room box (Ripke & Lee, "IDE-3D: Predicting Indoor Depth Utilizing
Geometric and Monocular Cues", CSCI 2016), made metric.

Finds floor/wall boundary lines in one image, builds the room box and its metric depth
(:class:`RoomLayout`), and emits drop-off evidence where the floor colour stops short of the box.

The method, its equations and its measured behaviour: docs/CUES.md (``box_model``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import Field

from monohazard.cues.base import Cue, CueConfig, CueObservation, CueSetup, FrameContext
from monohazard.geometry.camera import ground_points, horizon_row
from monohazard.grids.evidence import Readings, cell_evidence
from monohazard.grids.hazard import HazardClass
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
F32 = NDArray[np.float32]
BoolArray = NDArray[np.bool_]


class BoxModelConfig(CueConfig):
    """Parameters of the box-model cue (pixels are work-image pixels)."""

    work_width: int = Field(default=160, ge=32, le=1280, description="width of the downsized work image (px)")
    every_n_frames: int = Field(default=5, ge=1, le=1000, description="run the model every n-th frame")
    sobel_threshold: float = Field(default=6.0, gt=0, description="gradient magnitude threshold (grey levels/px)")
    colour_threshold: float = Field(default=12.0, gt=0, description="CIELAB distance between neighbours (8-bit Lab)")
    edge_combine: Literal["and", "or"] = Field(default="and", description="combine Sobel and colour edges")
    min_component: int = Field(default=10, ge=1, description="smallest connected component kept (px), paper: 10")
    linear_run: int = Field(default=30, ge=4, description="piece width for the straightness test (px), paper: 30")
    line_tolerance: float = Field(default=1.5, gt=0, le=10, description="straightness / inlier distance (px)")
    n_slopes: int = Field(default=240, ge=8, le=3600, description="slopes tried per seed, paper: 240")
    max_seeds: int = Field(default=48, ge=1, le=5000, description="seed pixels evaluated per round")
    max_lines: int = Field(default=6, ge=1, le=50, description="lines extracted per image")
    min_line_support: int = Field(default=25, ge=2, description="inlier pixels a line needs")
    max_floor_slope_deg: float = Field(default=70.0, gt=0, lt=90, description="steeper lines are wall corners")
    floor_band_rows: int = Field(default=8, ge=2, description="bottom rows that define the floor colour")
    floor_colour_sigma: float = Field(default=3.0, gt=0, description="floor colour match, in floor-colour stds")
    min_gap_px: float = Field(default=4.0, ge=0, description="floor ending this far short of the box is a gap")
    # Defaults calibrated on the rendered standard suite (docs/CUES.md): per reading, a candidate is
    # not more frequent on drop-off edge cells than on free floor (empirical LLR ~ -0.1), and "floor
    # reaches the wall" is not rarer there (~ +0.5), so both carry no evidence until the edge and
    # line stages find real room boundaries; set them > 0 / < 0 for rooms with plain walls.
    dropoff_llr: float = Field(default=0.0, ge=0, description="drop-off LLR of a floor that stops short")
    floor_llr: float = Field(default=0.0, le=0, description="drop-off LLR of floor that reaches the wall")
    no_boundary_confidence: float = Field(default=0.2, ge=0, le=1, description="confidence with no visible boundary")
    pixel_stride: int = Field(default=4, ge=1, le=32, description="row/column stride of floor samples")
    hazard_fraction: float = Field(
        default=0.2, gt=0, le=1, description="share of hazard readings that wins a cell (the grids' per-cell rule)"
    )


@dataclass(frozen=True)
class BoxLine:
    """A line found by the best-fit search, in work-image pixels.

    Attributes
    ----------
    point : ndarray, shape (2,)
        A point (u, v) on the line.
    direction : ndarray, shape (2,)
        Unit direction (du, dv).
    support : int
        Inlier edge pixels.
    extent : ndarray, shape (2, 2)
        End points (u, v) of the inliers along the line.
    """

    point: FloatArray
    direction: FloatArray
    support: int
    extent: FloatArray

    def row_at(self, u: FloatArray) -> FloatArray:
        """Row of the line at columns ``u`` (inf for vertical lines)."""
        du, dv = self.direction
        if abs(du) < 1e-9:
            return np.full(np.shape(u), np.inf)
        return np.asarray(self.point[1] + (u - self.point[0]) * dv / du)


@dataclass(frozen=True)
class RoomLayout:
    """The box model of the room for one frame (published as a cue product: ``ctx.products.get(RoomLayout)``).

    Attributes
    ----------
    frame_index : int
        Frame the model was computed on.
    scale : float
        Work-image pixels per full-resolution pixel.
    floor_mask : ndarray of bool, shape (h, w)
        Work-resolution pixels below the floor boundary.
    boundary_uv : ndarray, shape (K, 2)
        Floor/wall boundary polyline in full-resolution pixels (u, v), one vertex per sampled column.
    wall_distance : ndarray, shape (K,)
        Horizontal distance (m, base frame) from the camera to the wall at each vertex; NaN where
        the boundary is the horizon (no wall found).
    depth : ndarray, shape (h, w), float32
        Box-model depth along the optical axis (m, work resolution); NaN where unknown.
    lines : list of BoxLine
        All lines, work-image pixels.
    floor_lines : list of int
        Indices into ``lines`` of the floor/wall boundaries.
    confidence : float
        Share of columns whose boundary is backed by line inliers (0..1).
    """

    frame_index: int
    scale: float
    floor_mask: BoolArray
    boundary_uv: FloatArray
    wall_distance: FloatArray
    depth: F32
    lines: list[BoxLine]
    floor_lines: list[int]
    confidence: float


def edge_map(bgr: NDArray[np.uint8], cfg: BoxModelConfig) -> BoolArray:
    """Sobel edges combined with colour-similarity edges.

    Parameters
    ----------
    bgr : ndarray, shape (h, w, 3), uint8

    Returns
    -------
    edges : ndarray of bool, shape (h, w)
    """
    gray = cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY).astype(np.float32)
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
    # |grad I| = sqrt(gx^2 + gy^2) / 8  (the 3x3 Sobel of a ramp of slope g is 8 g)
    sob = np.sqrt(gx * gx + gy * gy) * 0.125 > cfg.sobel_threshold
    lab = cv2.cvtColor(bgr, cv2.COLOR_BGR2LAB).astype(np.float32)
    col = np.zeros(gray.shape, bool)
    # colour distance between neighbours: ||Lab(p) - Lab(q)||
    dxc = np.linalg.norm(lab[:, 1:] - lab[:, :-1], axis=2) > cfg.colour_threshold
    dyc = np.linalg.norm(lab[1:] - lab[:-1], axis=2) > cfg.colour_threshold
    # mark both neighbours so the edge is centred on the colour boundary
    col[:, :-1] |= dxc
    col[:, 1:] |= dxc
    col[:-1] |= dyc
    col[1:] |= dyc
    return (sob & col) if cfg.edge_combine == "and" else (sob | col)


def remove_outliers(edges: BoolArray, min_component: int, linear_run: int, tol: float) -> BoolArray:
    """Drop small components and the non-straight pieces of the others.

    Parameters
    ----------
    edges : ndarray of bool, shape (h, w)
    min_component : int
        Components with fewer pixels are removed.
    linear_run : int
        Components are cut into pieces this wide (along their main axis); each piece must be straight.
    tol : float
        Largest allowed minor principal standard deviation of a piece (px).

    Returns
    -------
    kept : ndarray of bool, shape (h, w)
    """
    n, labels, stats, _ = cv2.connectedComponentsWithStats(edges.astype(np.uint8), connectivity=8)
    if n <= 1:
        return np.zeros_like(edges)
    labels = np.asarray(labels, dtype=np.intp)
    stats = np.asarray(stats, dtype=np.intp)
    vv, uu = np.nonzero(labels)
    lab = labels[vv, uu]
    area = stats[:, cv2.CC_STAT_AREA]
    big = area[lab] >= min_component
    vv, uu, lab = vv[big], uu[big], lab[big]
    if len(lab) == 0:
        return np.zeros_like(edges)
    # piece = (component, position along the component's wider bounding-box side // linear_run)
    wide = stats[lab, cv2.CC_STAT_WIDTH] >= stats[lab, cv2.CC_STAT_HEIGHT]
    along = np.where(wide, uu - stats[lab, cv2.CC_STAT_LEFT], vv - stats[lab, cv2.CC_STAT_TOP])
    piece = lab.astype(np.int64) * 4096 + along // linear_run
    uniq, inv = np.unique(piece, return_inverse=True)
    u = uu.astype(np.float64)
    v = vv.astype(np.float64)
    cnt = np.bincount(inv).astype(np.float64)
    su, sv = np.bincount(inv, u), np.bincount(inv, v)
    suu, svv, suv = np.bincount(inv, u * u), np.bincount(inv, v * v), np.bincount(inv, u * v)
    mu, mv = su / cnt, sv / cnt
    cuu = suu / cnt - mu * mu
    cvv = svv / cnt - mv * mv
    cuv = suv / cnt - mu * mv
    # minor eigenvalue of [[cuu, cuv], [cuv, cvv]] = (tr - sqrt(tr^2 - 4 det)) / 2
    tr = cuu + cvv
    det = cuu * cvv - cuv * cuv
    minor = 0.5 * (tr - np.sqrt(np.maximum(tr * tr - 4.0 * det, 0.0)))
    straight = (np.sqrt(np.maximum(minor, 0.0)) <= tol) & (cnt >= min(min_component, 3))
    keep = straight[inv]
    out = np.zeros_like(edges)
    out[vv[keep], uu[keep]] = True
    del uniq
    return out


def best_fit_lines(edges: BoolArray, cfg: BoxModelConfig) -> list[BoxLine]:
    """The paper's best-fit line search, vectorised over slopes (see the module docstring).

    Parameters
    ----------
    edges : ndarray of bool, shape (h, w)
        Edge pixels after outlier removal.

    Returns
    -------
    list of BoxLine
        In order of extraction (largest support first).
    """
    vv, uu = np.nonzero(edges)
    P = np.column_stack([uu, vv]).astype(np.float64)
    alive = np.ones(len(P), bool)
    lines: list[BoxLine] = []
    K = cfg.n_slopes
    for _ in range(cfg.max_lines):
        idx = np.nonzero(alive)[0]
        if len(idx) < cfg.min_line_support:
            break
        Q = P[idx]
        seeds = idx[np.linspace(0, len(idx) - 1, min(cfg.max_seeds, len(idx))).astype(int)]
        best = (-1, -1, -1.0)
        for s in seeds:
            d = Q - P[s]
            r = np.hypot(d[:, 0], d[:, 1])
            far = r > 2.0
            # slope angle of the line seed -> pixel, folded to [0, pi)
            phi = np.mod(np.arctan2(d[far, 1], d[far, 0]), np.pi)
            b = np.minimum((phi * (K / np.pi)).astype(int), K - 1)
            hist = np.bincount(b, minlength=K).astype(np.float64)
            # a line of slope k collects its own bin and the two neighbouring ones
            tot = hist + np.roll(hist, 1) + np.roll(hist, -1)
            k = int(np.argmax(tot))
            if tot[k] > best[2]:
                best = (int(s), k, float(tot[k]))
        s, k, score = best
        if score < cfg.min_line_support:
            break
        theta = (k + 0.5) * np.pi / K
        direction = np.array([np.cos(theta), np.sin(theta)])
        normal = np.array([-direction[1], direction[0]])
        # distance of every live pixel to the line through the seed: |n . (p - p_s)|
        dist = np.abs((P[idx] - P[s]) @ normal)
        # the slope bin is ~0.75 deg wide: take a wide band first, then refit twice on tighter bands
        inl = idx[dist <= 2.0 * max(cfg.line_tolerance, 1.0)]
        if len(inl) < cfg.min_line_support:
            alive[s] = False
            continue
        for _refit in range(3):
            fit = cv2.fitLine(P[inl].astype(np.float32), cv2.DIST_HUBER, 0, 0.01, 0.01).reshape(-1)
            dvec = np.array([fit[0], fit[1]], dtype=np.float64)
            pt = np.array([fit[2], fit[3]], dtype=np.float64)
            nrm = np.array([-dvec[1], dvec[0]])
            dist2 = np.abs((P[idx] - pt) @ nrm)
            inl = idx[dist2 <= cfg.line_tolerance]
            if len(inl) < cfg.min_line_support:
                break
        if len(inl) < cfg.min_line_support:
            alive[s] = False
            continue
        tpos = (P[inl] - pt) @ dvec
        extent = np.vstack([pt + tpos.min() * dvec, pt + tpos.max() * dvec])
        lines.append(BoxLine(point=pt, direction=dvec, support=len(inl), extent=extent))
        alive[inl] = False
    return lines


class BoxModelCue(Cue[BoxModelConfig]):
    """IDE-3D box model: floor/wall boundaries -> metric room box -> 'floor that stops' evidence."""

    name = "box_model"
    needs_motion = False
    produces = (RoomLayout,)

    def __init__(self, config: BoxModelConfig, setup: CueSetup) -> None:
        super().__init__(config, setup)
        self.cfg = config
        self.scale = config.work_width / setup.camera.width
        self.work_camera = setup.camera.scaled(self.scale)
        cam = self.work_camera
        base_T_cam = setup.base_T_cam
        h, w = cam.height, cam.width
        vs, us = np.mgrid[0:h, 0:w]
        uv = np.column_stack([us.ravel(), vs.ravel()]).astype(np.float64)
        self._floor_base, self._floor_valid = ground_points(cam, base_T_cam, uv)
        rays_cam = cam.rays(uv)
        self._rays_base = rays_cam @ base_T_cam[:3, :3].T  # cam z = 1 -> depth = ray parameter
        v0 = horizon_row(cam, base_T_cam, 0.0)
        v1 = horizon_row(cam, base_T_cam, float(w - 1))
        self._horizon = v0 + (v1 - v0) * np.arange(w) / max(w - 1, 1)  # (w,)
        self._count = 0
        self._layout: RoomLayout | None = None

    def reset(self) -> None:
        self._count = 0
        self._layout = None

    def layout(self, bgr_full: NDArray[np.uint8], frame_index: int = 0) -> RoomLayout:
        """Run the box model on a full-resolution BGR image."""
        cfg = self.cfg
        cam = self.work_camera
        h, w = cam.height, cam.width
        small = np.asarray(cv2.resize(bgr_full, (w, h), interpolation=cv2.INTER_AREA), dtype=np.uint8)
        edges = remove_outliers(edge_map(small, cfg), cfg.min_component, cfg.linear_run, cfg.line_tolerance)
        lines = best_fit_lines(edges, cfg)
        cols = np.arange(w, dtype=np.float64)
        hz = self._horizon
        max_slope = np.tan(np.radians(cfg.max_floor_slope_deg))
        floor_ids: list[int] = []
        rows = []
        for i, ln in enumerate(lines):
            du, dv = ln.direction
            if abs(du) < 1e-9 or abs(dv / du) > max_slope:
                continue
            r = ln.row_at(cols)
            mid = 0.5 * (ln.extent[0] + ln.extent[1])
            if mid[1] <= np.interp(mid[0], cols, hz) + 1.0:
                continue  # ceiling/wall boundary
            floor_ids.append(i)
            rows.append(np.where(r > hz + 1.0, r, -np.inf))
        if rows:
            R = np.vstack(rows)
            owner = np.argmax(R, axis=0)
            vbox = R[owner, np.arange(w)]
            has = np.isfinite(vbox) & (vbox < h)
            vbox = np.where(has, vbox, hz + 1.0)
            vbox = np.where(vbox >= h, h - 1.0, vbox)
        else:
            owner = np.zeros(w, int)
            has = np.zeros(w, bool)
            vbox = hz + 1.0
        # boundary support: columns within some floor line's inlier extent
        support = np.zeros(w, bool)
        for j, i in enumerate(floor_ids):
            ext = lines[i].extent
            lo, hi = int(np.floor(ext[:, 0].min())), int(np.ceil(ext[:, 0].max()))
            sel = (owner == j) & has
            sel[: max(lo, 0)] = False
            sel[min(hi + 1, w) :] = False
            support |= sel
        confidence = float(support.mean()) if floor_ids else 0.0
        vgrid = np.arange(h, dtype=np.float64)[:, None]
        floor_mask = vgrid > vbox[None, :]
        # --- metric depth: floor from the ground plane, walls from vertical planes through floor lines
        depth = np.full(h * w, np.nan)
        fm = floor_mask.ravel() & self._floor_valid
        # depth along the optical axis of a floor point = ray parameter s (rays have cam z = 1)
        o = self.setup.base_T_cam[:3, 3]
        rz = self._rays_base[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            depth[fm] = -o[2] / rz[fm]
        wall_dist = np.full(w, np.nan)
        for j, i in enumerate(floor_ids):
            ln = lines[i]
            ends = np.vstack([ln.extent[0], ln.extent[1]])
            Pf, ok = ground_points(cam, self.setup.base_T_cam, ends)
            if not np.all(ok):
                continue
            t = Pf[1, :2] - Pf[0, :2]
            if np.linalg.norm(t) < 1e-6:
                continue
            n = np.array([-t[1], t[0]]) / np.linalg.norm(t)
            # wall plane: n . (x - P0) = 0 (vertical); ray o + s d hits it at s = n.(P0 - o) / n.d
            colsel = (owner == j) & has
            pix = (~floor_mask & colsel[None, :]).ravel()
            d = self._rays_base[pix, :2]
            with np.errstate(divide="ignore", invalid="ignore"):
                s = (n @ (Pf[0, :2] - o[:2])) / (d @ n)
            depth[pix] = np.where(s > 0, s, np.nan)
            cs = np.nonzero(colsel)[0]
            vb = vbox[cs]
            Pb, okb = ground_points(cam, self.setup.base_T_cam, np.column_stack([cs.astype(float), vb]))
            wall_dist[cs] = np.where(okb, np.hypot(Pb[:, 0] - o[0], Pb[:, 1] - o[1]), np.nan)
        step = max(1, w // 32)
        ks = np.arange(0, w, step)
        boundary_uv = np.column_stack([(ks + 0.5) / self.scale - 0.5, (vbox[ks] + 0.5) / self.scale - 0.5])
        return RoomLayout(
            frame_index=frame_index,
            scale=self.scale,
            floor_mask=floor_mask,
            boundary_uv=boundary_uv,
            wall_distance=wall_dist[ks],
            depth=depth.reshape(h, w).astype(np.float32),
            lines=lines,
            floor_lines=floor_ids,
            confidence=confidence,
        )

    def _evidence(
        self, small_bgr: NDArray[np.uint8], lay: RoomLayout, window: GridWindow, odom_T_base: FloatArray
    ) -> CueObservation:
        cfg = self.cfg
        h, w = lay.floor_mask.shape
        lab = cv2.cvtColor(small_bgr, cv2.COLOR_BGR2LAB).astype(np.float32)
        band = lab[h - cfg.floor_band_rows :].reshape(-1, 3)
        mu = band.mean(axis=0)
        sd = np.maximum(band.std(axis=0), 2.0)
        # floor-likeness: ||(Lab - mu) / sd|| < k
        z = np.linalg.norm((lab - mu) / sd, axis=2) < cfg.floor_colour_sigma
        z = cv2.morphologyEx(z.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 1), np.uint8)) > 0
        # v_end: highest row of the run of floor pixels that starts at the bottom
        notfloor = ~z[::-1]
        first = np.where(notfloor.any(axis=0), np.argmax(notfloor, axis=0), h)
        v_end = (h - first).astype(np.float64)  # first floor row counted from the top
        vbox = (lay.boundary_uv[:, 1] + 0.5) * lay.scale - 0.5
        ucols = (lay.boundary_uv[:, 0] + 0.5) * lay.scale - 0.5
        vbox_full = np.interp(np.arange(w), ucols, vbox)
        conf = lay.confidence if lay.floor_lines else cfg.no_boundary_confidence
        conf = max(conf, cfg.no_boundary_confidence) if lay.floor_lines else conf
        near_line = np.zeros(w, bool)
        for ln in lay.lines:
            r = ln.row_at(np.arange(w, dtype=np.float64))
            near_line |= np.abs(r - v_end) <= cfg.line_tolerance + 1.0
        gap = v_end - vbox_full
        cand = (gap > cfg.min_gap_px) & ~near_line & (v_end < h - 1)
        reach = np.abs(gap) <= cfg.min_gap_px
        o = self.setup.base_T_cam[:3, 3]
        xy: list[FloatArray] = []
        val: list[FloatArray] = []
        hz_: list[BoolArray] = []
        cu = np.nonzero(cand)[0][:: max(1, cfg.pixel_stride // 2)]
        if len(cu):
            pix = np.minimum(v_end[cu].astype(int) + 1, h - 1) * w + cu
            P = self._floor_base[pix]
            ok = self._floor_valid[pix]
            xy.append(P[ok, :2])
            val.append(np.full(int(ok.sum()), cfg.dropoff_llr * conf))
            hz_.append(np.ones(int(ok.sum()), bool))
        vv, uu = np.mgrid[0 : h : cfg.pixel_stride, 0 : w : cfg.pixel_stride]
        sel = reach[uu] & (vv > v_end[uu]) & z[vv, uu]
        pix = (vv[sel] * w + uu[sel]).ravel()
        if len(pix):
            P = self._floor_base[pix]
            ok = self._floor_valid[pix]
            xy.append(P[ok, :2])
            val.append(np.full(int(ok.sum()), cfg.floor_llr * conf))
            hz_.append(np.zeros(int(ok.sum()), bool))
        readings = Readings.concat([Readings.of(p, v, hz) for p, v, hz in zip(xy, val, hz_, strict=True)])
        drop = cell_evidence(
            window,
            odom_T_base,
            readings,
            origin_xy=o[:2],
            max_range=self.setup.max_range,
            hazard_fraction=cfg.hazard_fraction,
        )
        img = np.zeros((h, w), np.float32)
        if len(cu):
            img[np.minimum(v_end[cu].astype(int), h - 1), cu] = cfg.dropoff_llr * conf
        return CueObservation(
            llr={HazardClass.DROPOFF: drop.llr},
            observed={HazardClass.DROPOFF: drop.observed, HazardClass.OVERHANG: np.zeros(window.shape, bool)},
            image_llr={HazardClass.DROPOFF: img},
        )

    def observe(self, ctx: FrameContext) -> CueObservation | None:
        run = self._count % self.cfg.every_n_frames == 0
        self._count += 1
        if not run:
            if self._layout is not None:
                ctx.products.publish(self._layout)
            return None
        lay = self.layout(ctx.frame.image, ctx.frame.index)
        self._layout = lay
        ctx.products.publish(lay)
        small = np.asarray(
            cv2.resize(
                ctx.frame.image, (self.work_camera.width, self.work_camera.height), interpolation=cv2.INTER_AREA
            ),
            dtype=np.uint8,
        )
        return self._evidence(small, lay, ctx.window, ctx.odom_T_base)
