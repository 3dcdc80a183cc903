"""Sensor model shared by the cues with 3D points or per-pixel heights (depth, CNN, epipolar, plane sweep).

Turns points seen along camera rays, each with a depth std, into drop-off and overhang
log-likelihood ratios on the grid window.

The method, its equations and its measured behaviour: docs/CUES.md (``point_evidence``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field
from scipy.special import ndtr

from monohazard.cues.base import CueObservation
from monohazard.cues.depth_surfaces import backproject_depth_grid
from monohazard.grids.evidence import CellEvidence, Readings, cell_evidence, cells_of_base
from monohazard.grids.hazard import HazardClass
from monohazard.grids.rolling import shift_window_array
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class PointEvidenceConfig(BaseModel):
    """Parameters of the 3D sensor model :class:`PointEvidenceModel` (LLRs in log-odds units, lengths in m).

    One config for every 3D cue; the range limit is ``hazard.max_range`` (``CueSetup.max_range``).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    floor_tolerance: float = Field(default=0.05, gt=0, le=0.5, description="|z| below this is floor (m)")
    height_noise: float = Field(default=0.01, ge=0, le=0.5, description="height std added to the depth-derived one (m)")
    floor_llr: float = Field(default=-0.4, ge=-3, le=0, description="drop-off LLR of a floor point")
    below_llr: float = Field(default=1.2, ge=0, le=3, description="drop-off LLR along a below-floor ray")
    band_llr: float = Field(default=1.0, ge=0, le=3, description="overhang LLR of a point in the height band")
    band_free_llr: float = Field(
        default=-0.25, ge=-3, le=0, description="overhang LLR of a free ray stretch in the band"
    )
    hazard_fraction: float = Field(
        default=0.2, gt=0, le=1, description="share of hazard readings that keeps a cell's hazard evidence"
    )
    range_scale: float = Field(default=6.0, gt=0, le=100, description="LLR fades as exp(-(d/range_scale)^2)")
    free_height_tolerance: float = Field(
        default=0.1,
        ge=0,
        le=1,
        description="free readings clear a cell only within this of its seen structure heights (m)",
    )
    free_ray_stride: int = Field(
        default=3, ge=1, le=32, description="carve free band space along every n-th ray (dense: n-th pixel)"
    )
    free_sample_cells: float = Field(default=1.5, gt=0, le=10, description="spacing of free-ray samples, in cells")
    max_drop_segment: float = Field(
        default=1.0, gt=0, le=10, description="longest ray stretch marked as missing floor (m, points)"
    )
    edge_fill: float = Field(
        default=0.0,
        ge=0,
        le=2,
        description="widest floor-to-crossing gap back-filled as missing floor (m, 0 = off)",
    )
    edge_fill_margin: float = Field(
        default=0.05, ge=0, le=1, description="back-fill starts this far past the last floor point (m)"
    )
    edge_fill_bin_deg: float = Field(default=1.0, gt=0, le=10, description="azimuth bin of the back-fill (deg, points)")


def height_classes(
    z: FloatArray, sigma_h: FloatArray, tau: float, band_min: float, band_max: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Probabilities that a surface at height z (std sigma_h) is below the floor, floor, in the band.

    Returns
    -------
    p_below, p_floor, p_band : ndarray, same shape as z
    """
    # p_below = Phi((-tau - z) / sigma_h)
    p_below = ndtr((-tau - z) / sigma_h)
    # p_floor = Phi((tau - z) / sigma_h) - p_below
    p_floor = ndtr((tau - z) / sigma_h) - p_below
    # p_band = Phi((band_max - z) / sigma_h) - Phi((band_min - z) / sigma_h)
    p_band = ndtr((band_max - z) / sigma_h) - ndtr((band_min - z) / sigma_h)
    return p_below, p_floor, p_band


def range_weight(d: FloatArray, range_scale: float) -> FloatArray:
    """Range fading of an LLR at horizontal distance d (m): ``w = exp(-(d / range_scale)^2)``."""
    return np.asarray(np.exp(-((d / range_scale) ** 2)))


def _ray_samples(n: NDArray[np.intp]) -> tuple[NDArray[np.intp], FloatArray]:
    """For n[i] samples on item i: the item index of every sample and its fraction in [0, 1] along it."""
    idx = np.repeat(np.arange(len(n)), n)
    k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
    return idx, k / np.maximum(n[idx] - 1, 1)


class StructureHeights:
    """Per cell of the rolling window: the lowest and highest height (m) at which band structure was seen.

    Moves with the window by whole cells (like the grids). NaN where nothing was seen.
    """

    def __init__(self) -> None:
        self.window: GridWindow | None = None
        self.lo: NDArray[np.float32] = np.zeros((0, 0), np.float32)
        self.hi: NDArray[np.float32] = np.zeros((0, 0), np.float32)

    def align(self, window: GridWindow) -> None:
        w = self.window
        if w is None or w.shape != window.shape or w.resolution != window.resolution:
            self.lo = np.full(window.shape, np.nan, np.float32)
            self.hi = np.full(window.shape, np.nan, np.float32)
        elif (w.origin_i, w.origin_j) != (window.origin_i, window.origin_j):
            di, dj = window.origin_i - w.origin_i, window.origin_j - w.origin_j
            self.lo = np.asarray(shift_window_array(self.lo, di, dj, np.float32(np.nan)), np.float32)
            self.hi = np.asarray(shift_window_array(self.hi, di, dj, np.float32(np.nan)), np.float32)
        self.window = window

    def add(self, flat: NDArray[np.intp], z: FloatArray) -> None:
        np.fmin.at(self.lo.reshape(-1), flat, z.astype(np.float32))
        np.fmax.at(self.hi.reshape(-1), flat, z.astype(np.float32))

    def contradicts(self, flat: NDArray[np.intp], z: FloatArray, tol: float) -> BoolArray:
        """Whether a free reading at height z in cell ``flat`` says anything: the cell has no seen
        structure, or z lies within ``tol`` of the heights at which structure was seen there."""
        lo = self.lo.reshape(-1)[flat]
        hi = self.hi.reshape(-1)[flat]
        return np.isnan(lo) | ((z >= lo - tol) & (z <= hi + tol))

    def informative(
        self, window: GridWindow, odom_T_base: FloatArray, readings: Readings, z: FloatArray, tol: float
    ) -> BoolArray:
        """Record the hazard readings' heights, then: which readings count (all hazard readings, and
        free readings that contradict what was seen in their cell; a ray above a table top at 0.9 m
        says nothing about the top)."""
        self.align(window)
        flat, inside = cells_of_base(window, odom_T_base, readings.xy_base)
        hz = readings.hazard
        self.add(flat[inside & hz], z[inside & hz])
        return np.asarray(hz | ~inside | self.contradicts(flat, z, tol), dtype=bool)


@dataclass(frozen=True)
class PixelHeights:
    """Per-pixel surface heights of one frame (dense 3D cues), all of shape (h, w).

    Attributes
    ----------
    height : ndarray, float64
        Surface height in base (m); only meaningful where ``accepted``.
    sigma_h : ndarray, float64
        Height std (m).
    accepted : ndarray of bool
    rays_base : ndarray, shape (h, w, 3)
        Ray directions in base (not normalised) from the camera centre.
    """

    height: FloatArray
    sigma_h: FloatArray
    accepted: BoolArray
    rays_base: FloatArray


class PointEvidenceModel:
    """The 3D sensor model: points or per-pixel heights -> :class:`~monohazard.cues.base.CueObservation`.

    Parameters
    ----------
    config : PointEvidenceConfig
    band_min, band_max : float
        Overhang height band (m).
    resolution : float
        Grid cell side (m).
    max_range : float
        ``hazard.max_range`` (m), enforced by :func:`monohazard.grids.evidence.cell_evidence`.
    """

    def __init__(
        self, config: PointEvidenceConfig, band_min: float, band_max: float, resolution: float, max_range: float = 4.0
    ) -> None:
        self.config = config
        self.band_min = band_min
        self.band_max = band_max
        self.resolution = resolution
        self.max_range = max_range
        self.step = 0.5 * resolution
        self.heights = StructureHeights()

    def reset(self) -> None:
        """Forget the remembered structure heights (new sequence)."""
        self.heights = StructureHeights()

    def _cells(
        self, window: GridWindow, odom_T_base: FloatArray, readings: Readings, origin: FloatArray
    ) -> CellEvidence:
        return cell_evidence(
            window,
            odom_T_base,
            readings,
            origin_xy=origin[:2],
            max_range=self.max_range,
            hazard_fraction=self.config.hazard_fraction,
        )

    def _observation(
        self, window: GridWindow, odom_T_base: FloatArray, origin: FloatArray, drop: Readings, over: Readings
    ) -> CueObservation:
        d = self._cells(window, odom_T_base, drop, origin)
        o = self._cells(window, odom_T_base, over, origin)
        return CueObservation(
            llr={HazardClass.DROPOFF: d.llr, HazardClass.OVERHANG: o.llr},
            observed={HazardClass.DROPOFF: d.observed, HazardClass.OVERHANG: o.observed},
        )

    # ------------------------------------------------------------------ sparse points
    def observe(
        self,
        points_base: FloatArray,
        sigma_depth: FloatArray,
        origin_base: FloatArray,
        window: GridWindow,
        odom_T_base: FloatArray,
        standing: BoolArray | None = None,
    ) -> CueObservation:
        """Evidence from points.

        Parameters
        ----------
        points_base : ndarray, shape (N, 3)
            Points in the base frame (m). Rows with NaN are ignored.
        sigma_depth : ndarray, shape (N,)
            Std of each point's range along its ray (m).
        origin_base : ndarray, shape (3,)
            Camera centre in the base frame (m).
        window : GridWindow
        odom_T_base : ndarray, shape (4, 4)
        standing : ndarray of bool, shape (N,), optional
            Points on structure that stands on the floor at its own footprint (a wall, a box face:
            the floor seen below it in its image column reaches it). They are obstacles, not
            overhangs: no overhang evidence, as if outside the band.
        """
        c = self.config
        P = np.asarray(points_base, dtype=np.float64).reshape(-1, 3)
        stand = np.zeros(len(P), bool) if standing is None else np.asarray(standing, bool).reshape(-1)
        o = np.asarray(origin_base, dtype=np.float64).reshape(3)
        sd_all = np.asarray(sigma_depth, dtype=np.float64).reshape(-1)
        ok = np.all(np.isfinite(P), axis=1) & np.isfinite(sd_all)
        horiz = np.hypot(P[:, 0] - o[0], P[:, 1] - o[1])
        # A point below the floor counts while its ray's floor crossing (where the evidence goes) is in range.
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = np.where(P[:, 2] < 0, horiz * o[2] / (o[2] - P[:, 2]), horiz)
            ok &= np.minimum(horiz, cross) <= self.max_range
        P = P[ok]
        stand = stand[ok]
        sd = sd_all[ok]
        horiz = horiz[ok]
        D = P - o
        rng = np.linalg.norm(D, axis=1)
        rng = np.where(rng > 1e-9, rng, 1e-9)
        dir_z = D[:, 2] / rng
        # sigma_h = sigma_d |dir_z| (+) height_noise
        sigma_h = np.sqrt((sd * dir_z) ** 2 + c.height_noise**2)
        z = P[:, 2]
        w = range_weight(horiz, c.range_scale)
        p_below, p_floor, p_band = height_classes(z, sigma_h, c.floor_tolerance, self.band_min, self.band_max)
        p_band = np.where(stand, 0.0, p_band)
        drop = self._point_dropoff(P, D, o, horiz, w, p_below, p_floor)
        over, over_z = self._point_overhang(P, D, o, horiz, w, p_band)
        keep = self.heights.informative(window, odom_T_base, over, over_z, c.free_height_tolerance)
        return self._observation(window, odom_T_base, o, drop, over.select(keep))

    def _point_dropoff(
        self,
        P: FloatArray,
        D: FloatArray,
        o: FloatArray,
        horiz: FloatArray,
        w: FloatArray,
        p_below: FloatArray,
        p_floor: FloatArray,
    ) -> Readings:
        """Floor points (negative) and below-floor ray stretches (positive), base frame."""
        c = self.config
        parts = [Readings.of(P[:, :2], c.floor_llr * p_floor * w, False)]
        below = p_below > 0.5
        if np.any(below):
            Db = D[below]
            # ray o + s D crosses z = 0 at s0 = -o_z / D_z (0 < s0 < 1 for points below the floor)
            s0 = np.clip(-o[2] / np.where(Db[:, 2] < -1e-9, Db[:, 2], -1e-9), 0.0, 1.0)
            horiz_len = np.hypot(Db[:, 0], Db[:, 1])
            seg = (1.0 - s0) * horiz_len
            # missing-floor stretch: from the crossing, at most max_drop_segment long, not beyond max_range
            seg = np.minimum(np.minimum(seg, c.max_drop_segment), np.maximum(self.max_range - s0 * horiz_len, 0.0))
            n = np.maximum(1, np.ceil(seg / self.step).astype(int) + 1)
            idx, frac = _ray_samples(n)
            s = s0[idx] + frac * np.minimum(1.0 - s0[idx], seg[idx] / np.maximum(horiz_len[idx], 1e-9))
            xy = o[:2] + s[:, None] * Db[idx, :2]
            parts.append(Readings.of(xy, c.below_llr * p_below[below][idx] * w[below][idx], True))
            if c.edge_fill > 0:
                fill = self._edge_fill(D, horiz, p_floor, below, s0, horiz_len, o, w, p_below)
                if fill is not None:
                    parts.append(fill)
        return Readings.concat(parts)

    def _point_overhang(
        self, P: FloatArray, D: FloatArray, o: FloatArray, horiz: FloatArray, w: FloatArray, p_band: FloatArray
    ) -> tuple[Readings, FloatArray]:
        """Band points (positive), surfaces outside the band and free in-band ray stretches (negative).

        Returns the readings (base frame) and the height (m) of each.
        """
        c = self.config
        # a surface point outside the band (e.g. floor) says the ray reached its cell low: weak free evidence
        v_pt = np.where(p_band > 0.5, c.band_llr * p_band, c.band_free_llr * (1.0 - p_band)) * w
        parts = [Readings.of(P[:, :2], v_pt, p_band > 0.5)]
        heights = [P[:, 2]]
        # ray heights go from o_z at s=0 to z at s=1; the stretch with z(s) in the band, s < 1 - margin
        dz = D[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            s_a = (self.band_min - o[2]) / dz
            s_b = (self.band_max - o[2]) / dz
        lo = np.clip(np.nan_to_num(np.minimum(s_a, s_b), nan=0.0, neginf=0.0, posinf=0.0), 0.0, 1.0)
        hi = np.clip(np.nan_to_num(np.maximum(s_a, s_b), nan=1.0, neginf=1.0, posinf=1.0), 0.0, 1.0)
        flat = np.abs(dz) < 1e-9
        in_band_flat = flat & (o[2] > self.band_min) & (o[2] < self.band_max)
        lo = np.where(flat, 0.0, lo)
        hi = np.where(flat, np.where(in_band_flat, 1.0, 0.0), hi)
        # stop short of the hit point by 2 cells so the hit's own cell is not cleared
        margin = np.minimum(1.0, 4 * self.step / np.maximum(horiz, 1e-9))
        hi = np.minimum(hi, 1.0 - margin)
        length = np.maximum(hi - lo, 0.0) * horiz
        # free stretches are sampled on every free_ray_stride-th ray, free_sample_cells apart
        carve = np.zeros(len(P), bool)
        carve[:: c.free_ray_stride] = True
        spacing = 2 * self.step * c.free_sample_cells
        n = np.where((length > 0) & carve, np.ceil(length / spacing).astype(int) + 1, 0)
        if n.sum() > 0:
            idx, frac = _ray_samples(n)
            s = lo[idx] + frac * (hi[idx] - lo[idx])
            free = Readings.of(
                o[:2] + s[:, None] * D[idx, :2], np.full(idx.size, c.band_free_llr) * w[idx], False, False
            )
            parts.append(free)
            heights.append(o[2] + s * D[idx, 2])
        return Readings.concat(parts), np.concatenate(heights)

    def _edge_fill(
        self,
        D: FloatArray,
        horiz: FloatArray,
        p_floor: FloatArray,
        below: BoolArray,
        s0: FloatArray,
        horiz_len: FloatArray,
        o: FloatArray,
        w: FloatArray,
        p_below: FloatArray,
    ) -> Readings | None:
        """Missing floor between the last floor point and the first below-floor crossing, per azimuth bin.

        A sparse cue sees few points just past a drop edge: the ray that crosses z = 0 nearest to
        the camera in an azimuth bin proves the floor missing there, and the last floor point of
        the bin before that crossing proves it present. The edge lies between them; when the gap
        is at most ``edge_fill``, the stretch from ``r_f + edge_fill_margin`` to the crossing gets
        the below-floor ray's LLR. Bins without a floor point, or with a wider gap, get nothing.
        """
        c = self.config
        az = np.arctan2(D[:, 1], D[:, 0])
        nb = max(1, int(np.ceil(360.0 / c.edge_fill_bin_deg)))
        b = np.clip(((az + np.pi) / (2 * np.pi) * nb).astype(np.intp), 0, nb - 1)
        ib = np.flatnonzero(below)
        r_cross = s0 * horiz_len
        # nearest crossing per bin, and which below point makes it
        cross_min = np.full(nb, np.inf)
        np.minimum.at(cross_min, b[ib], r_cross)
        floor_pt = (p_floor > 0.5) & ~below
        fb = b[floor_pt]
        fr = horiz[floor_pt]
        keep = fr < cross_min[fb]
        r_f = np.full(nb, -np.inf)
        np.maximum.at(r_f, fb[keep], fr[keep])
        first = r_cross <= cross_min[b[ib]]
        j = np.flatnonzero(first)
        if len(j) == 0:
            return None
        bins = b[ib[j]]
        # back-fill stretch [r_f + margin, crossing] along the crossing ray, only where the edge is
        # bracketed closely: crossing - r_f <= edge_fill
        rc = r_cross[j]
        start = r_f[bins] + c.edge_fill_margin
        ok = np.isfinite(r_f[bins]) & (start < rc) & (rc - r_f[bins] <= c.edge_fill)
        j, start, rc = j[ok], start[ok], rc[ok]
        if len(j) == 0:
            return None
        hl = np.maximum(horiz_len[j], 1e-9)
        n = np.ceil((rc - start) / self.step).astype(int) + 1
        idx, frac = _ray_samples(n)
        r = start[idx] + (rc - start)[idx] * frac
        src = ib[j]
        xy = o[:2] + (r / hl[idx])[:, None] * D[src][idx, :2]
        # llr_drop = below_llr * p_below * w on the back-filled stretch (same as the ray's own stretch)
        return Readings.of(xy, c.below_llr * p_below[src][idx] * w[src][idx], True)

    # ------------------------------------------------------------------ dense per-pixel heights
    def observe_pixels(
        self,
        pixels: PixelHeights,
        origin_base: FloatArray,
        window: GridWindow,
        odom_T_base: FloatArray,
        standing_margin: float,
        max_footprint_sigma: float,
    ) -> CueObservation:
        """Evidence from per-pixel heights: the point equations with one reading per pixel.

        Floor pixels are evidence against a drop-off at their footprint, below-floor pixels (risers
        and stairwell walls too) mark missing floor at their ray's floor crossing, a column gap
        floor -> below within ``edge_fill`` is back-filled. A band pixel is overhang evidence at its
        footprint only when the nearest floor pixel below it in its column lies farther than its
        footprint by ``standing_margin + 2 sigma_r`` and ``sigma_r <= max_footprint_sigma`` (a
        table top has floor far behind its edge; a box face reaches the floor at its own
        footprint). Dense readings make ray sampling redundant for drop-offs: neighbouring
        pixels' crossings cover the stretch.

        Parameters
        ----------
        pixels : PixelHeights
        origin_base : ndarray, shape (3,)
            Camera centre in base (m).
        window : GridWindow
        odom_T_base : ndarray, shape (4, 4)
        standing_margin, max_footprint_sigma : float
            Metres.
        """
        c = self.config
        o = np.asarray(origin_base, dtype=np.float64).reshape(3)
        D = pixels.rays_base
        z = pixels.height
        acc = pixels.accepted
        down = D[..., 2] < -1e-9
        with np.errstate(divide="ignore", invalid="ignore"):
            # footprint on the ray at height z: s = (z - o_z) / D_z; floor crossing: s0 = -o_z / D_z
            s_fp = (z - o[2]) / D[..., 2]
            s0 = np.where(down, -o[2] / D[..., 2], np.nan)
        Dh = np.hypot(D[..., 0], D[..., 1])
        r_fp = s_fp * Dh
        r0 = s0 * Dh
        # sigma = sqrt(sigma_h^2 + height_noise^2); class probabilities of the height z
        sig = np.sqrt(np.where(acc, pixels.sigma_h, 1.0) ** 2 + c.height_noise**2)
        zz = np.where(acc, z, 1e3)
        p_below, p_floor, p_band = height_classes(zz, sig, c.floor_tolerance, self.band_min, self.band_max)
        is_floor = acc & down & (p_floor > 0.5)
        is_below = acc & down & (p_below > 0.5)
        is_band = acc & (p_band > 0.5) & ~is_floor

        # ---- drop-off: floor pixels at their cell, below-floor pixels at their ray's floor crossing
        drop_parts: list[Readings] = []
        fill = self._column_edge_fill(is_floor, is_below, r0, p_below, acc)
        for mask, s_at, r_at, v, hz in (
            (is_floor, s_fp, r_fp, c.floor_llr * p_floor, False),
            (is_below, s0, r0, c.below_llr * p_below, True),
            *(((fill[0], s0, r0, fill[1], True),) if fill is not None else ()),
        ):
            xy = o[:2] + s_at[mask][:, None] * D[mask][:, :2]
            # w = exp(-(d / range_scale)^2)
            drop_parts.append(Readings.of(xy, v[mask] * range_weight(r_at[mask], c.range_scale), hz))
        drop = Readings.concat(drop_parts)

        # ---- overhang: band points whose floor below lies beyond them, free floor and free ray stretches
        r_next = next_floor_range(is_floor, np.where(is_floor, r_fp, np.nan))
        with np.errstate(invalid="ignore", divide="ignore"):
            # footprint range r = (c - z) / tan(depression)  =>  sigma_r = r sigma_h / |c - z|
            sig_r = r_fp * sig / np.abs(o[2] - zz)
            # a band point overhangs when the floor below it in the image lies beyond its footprint;
            # the range limit is applied here too because band points feed the structure-height memory
            over_pt = (
                is_band
                & (sig_r <= max_footprint_sigma)
                & (r_next > r_fp + standing_margin + 2.0 * sig_r)
                & (r_fp <= self.max_range)
            )
        free_pt = is_floor & (r_fp <= self.max_range)
        w_b = range_weight(r_fp[over_pt], c.range_scale)
        w_f = range_weight(r_fp[free_pt], c.range_scale)
        band_pts = Readings.of(
            o[:2] + s_fp[over_pt][:, None] * D[over_pt][:, :2], c.band_llr * p_band[over_pt] * w_b, True
        )
        floor_pts = Readings.of(
            o[:2] + s_fp[free_pt][:, None] * D[free_pt][:, :2], c.band_free_llr * (1.0 - p_band[free_pt]) * w_f, False
        )
        st = c.free_ray_stride
        sub = np.zeros_like(free_pt)
        sub[st // 2 :: st, st // 2 :: st] = True
        carve = free_pt & sub
        carved, c_z = self._carve(o, D[carve], s_fp[carve])
        over = Readings.concat([band_pts, floor_pts, carved])
        over_z = np.concatenate([z[over_pt], z[free_pt], c_z])
        keep = self.heights.informative(window, odom_T_base, over, over_z, c.free_height_tolerance)
        return self._observation(window, odom_T_base, o, drop, over.select(keep))

    def _column_edge_fill(
        self,
        is_floor: BoolArray,
        is_below: BoolArray,
        r0: FloatArray,
        p_below: FloatArray,
        acc: BoolArray,
    ) -> tuple[BoolArray, FloatArray] | None:
        """Missing floor between a floor pixel and the below-floor pixel above it in the same column.

        A matching window straddles a drop edge, so the pixels just past it are rarely accepted.
        A column whose nearest accepted pixel below is floor (crossing ``r_f``) and nearest
        accepted pixel above is below-floor (crossing ``r_c``, ``r_c - r_f <= edge_fill``) gets
        the below pixel's LLR at the crossings of the unaccepted pixels in between that lie at
        least ``edge_fill_margin`` past ``r_f``.

        Returns
        -------
        (mask, values) or None
            Pixels to fill (h, w) and their LLR (h, w).
        """
        c = self.config
        if c.edge_fill <= 0:
            return None
        h_img, w_img = is_floor.shape
        lab = is_floor | is_below
        rows = np.arange(h_img)[:, None]
        # nearest labelled row strictly below (larger row) and strictly above (smaller row) of each pixel
        nb = np.minimum.accumulate(np.where(lab, rows, h_img)[::-1], axis=0)[::-1]
        nb = np.vstack([nb[1:], np.full((1, w_img), h_img)])
        na = np.maximum.accumulate(np.where(lab, rows, -1), axis=0)
        na = np.vstack([np.full((1, w_img), -1), na[:-1]])
        gap = ~acc & (nb < h_img) & (na >= 0)
        if not np.any(gap):
            return None
        cols = np.broadcast_to(np.arange(w_img), (h_img, w_img))
        nb_c = np.minimum(nb, h_img - 1)
        na_c = np.maximum(na, 0)
        f_ok = is_floor[nb_c, cols]
        b_ok = is_below[na_c, cols]
        r_f = r0[nb_c, cols]
        r_c = r0[na_c, cols]
        with np.errstate(invalid="ignore"):
            m = gap & f_ok & b_ok & (r_c - r_f <= c.edge_fill) & (r0 >= r_f + c.edge_fill_margin)
        if not np.any(m):
            return None
        return m, c.below_llr * p_below[na_c, cols]

    def _carve(self, o: FloatArray, D: FloatArray, s_fp: FloatArray) -> tuple[Readings, FloatArray]:
        """Samples of the free in-band stretch of floor-pixel rays (readings in base, heights (M,) in m)."""
        c = self.config
        if len(D) == 0:
            return Readings.empty(), np.zeros(0)
        dz = D[:, 2]
        # ray height o_z + s D_z is in the band for s in [s_a, s_b]; stop 2 cells short of the footprint
        s_a = np.clip((self.band_max - o[2]) / dz, 0.0, None)
        s_b = (self.band_min - o[2]) / dz
        Dh = np.maximum(np.hypot(D[:, 0], D[:, 1]), 1e-9)
        s_b = np.minimum(s_b, s_fp - 2 * self.resolution / Dh)
        length = np.maximum(s_b - s_a, 0.0) * Dh
        spacing = self.resolution * c.free_sample_cells
        n = np.where(length > 0, np.ceil(length / spacing).astype(np.intp) + 1, 0)
        if n.sum() == 0:
            return Readings.empty(), np.zeros(0)
        idx, frac = _ray_samples(n)
        s = s_a[idx] + (s_b - s_a)[idx] * frac
        xy = o[:2] + s[:, None] * D[idx, :2]
        # free stretch: band_free_llr exp(-(d / range_scale)^2) at the sample's range d = s |D_xy|
        v = c.band_free_llr * range_weight(s * Dh[idx], c.range_scale)
        return Readings.of(xy, v, False, False), o[2] + s * dz[idx]


def next_floor_range(floor: BoolArray, rng: FloatArray) -> FloatArray:
    """Per pixel, the footprint range of the nearest floor pixel at or below it in its column.

    Parameters
    ----------
    floor : ndarray of bool, shape (h, w)
        Pixels labelled floor.
    rng : ndarray, shape (h, w)
        Horizontal range (m) of each pixel's footprint.

    Returns
    -------
    ndarray, shape (h, w)
        NaN where the column has no floor pixel at or below.
    """
    h, w = floor.shape
    idx = np.where(floor, np.arange(h)[:, None], h)
    # nearest floor row >= v: running minimum from the bottom of the column
    nxt = np.minimum.accumulate(idx[::-1], axis=0)[::-1]
    padded = np.vstack([rng, np.full((1, w), np.nan)])
    return np.asarray(np.take_along_axis(padded, nxt, axis=0), np.float64)


def backproject_depth(
    depth: NDArray[np.floating], fx: float, fy: float, cx: float, cy: float, stride: int
) -> tuple[FloatArray, FloatArray]:
    """Camera-frame points from a depth image sampled every ``stride`` pixels.

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        Depth along the optical axis (m); 0, NaN or inf = no reading.

    Returns
    -------
    points_cam : ndarray, shape (N, 3)
    uv : ndarray, shape (N, 2)
        The pixels they came from.
    """
    grid = backproject_depth_grid(depth, fx, fy, cx, cy, stride)
    vs, us = np.mgrid[stride // 2 : depth.shape[0] : stride, stride // 2 : depth.shape[1] : stride]
    ok = np.isfinite(grid[..., 2])
    return grid[ok], np.column_stack([us[ok], vs[ok]]).astype(np.float64)
