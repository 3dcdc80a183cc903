"""Sensor model shared by the cues that produce 3D points (depth oracle, CNN depth, epipolar depth).

Turns points seen along camera rays, each with a depth std, into drop-off and overhang
log-likelihood ratios on the grid window.

The method, its equations and its measured behaviour: docs/CUES.md (``point_evidence``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field
from scipy.special import ndtr

from monohazard.cues.base import CueObservation, HazardClass
from monohazard.grids.rolling import shift_window_array
from monohazard.grids.window import GridWindow, hazard_cell_means

FloatArray = NDArray[np.float64]


class PointEvidenceConfig(BaseModel):
    """Parameters of :class:`PointEvidenceModel` (LLRs in log-odds units, lengths in m)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    floor_tolerance: float = Field(default=0.05, gt=0, description="|z| below this is floor (m)")
    height_noise: float = Field(default=0.01, ge=0, description="height std added to the depth-derived one (m)")
    floor_llr: float = Field(default=-0.4, le=0, description="drop-off LLR of a floor point")
    below_llr: float = Field(default=1.2, ge=0, description="drop-off LLR along a below-floor ray")
    band_llr: float = Field(default=1.0, ge=0, description="overhang LLR of a point in the height band")
    band_free_llr: float = Field(default=-0.25, le=0, description="overhang LLR of a free ray stretch in the band")
    hazard_fraction: float = Field(
        default=0.2, gt=0, le=1, description="share of hazard readings that keeps a cell's hazard evidence"
    )
    max_range: float = Field(default=4.0, gt=0, description="horizontal range limit (m)")
    range_scale: float = Field(default=6.0, gt=0, description="LLR fades as exp(-(d/range_scale)^2)")
    free_height_tolerance: float = Field(
        default=0.1, ge=0, description="free readings clear a cell only within this of its seen structure heights (m)"
    )
    free_ray_stride: int = Field(default=3, ge=1, description="carve free band space along every n-th ray")
    free_sample_cells: float = Field(default=1.5, gt=0, description="spacing of free-ray samples, in cells")
    max_drop_segment: float = Field(default=1.0, gt=0, description="longest ray stretch marked as missing floor (m)")
    edge_fill: float = Field(
        default=0.0, ge=0, description="widest floor-to-crossing gap back-filled as missing floor (m, 0 = off)"
    )
    edge_fill_margin: float = Field(
        default=0.05, ge=0, description="back-fill starts this far past the last floor point (m)"
    )
    edge_fill_bin_deg: float = Field(default=1.0, gt=0, le=10, description="azimuth bin of the back-fill (deg)")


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

    def contradicts(self, flat: NDArray[np.intp], z: FloatArray, tol: float) -> NDArray[np.bool_]:
        """Whether a free reading at height z in cell ``flat`` says anything: the cell has no seen
        structure, or z lies within ``tol`` of the heights at which structure was seen there."""
        lo = self.lo.reshape(-1)[flat]
        hi = self.hi.reshape(-1)[flat]
        return np.isnan(lo) | ((z >= lo - tol) & (z <= hi + tol))


class PointEvidenceModel:
    """Turns points along camera rays into a :class:`~monohazard.cues.base.CueObservation`."""

    def __init__(self, config: PointEvidenceConfig, band_min: float, band_max: float, resolution: float) -> None:
        self.config = config
        self.band_min = band_min
        self.band_max = band_max
        self.step = 0.5 * resolution
        self.heights = StructureHeights()

    def reset(self) -> None:
        """Forget the remembered structure heights (new sequence)."""
        self.heights = StructureHeights()

    def observe(
        self,
        points_base: FloatArray,
        sigma_depth: FloatArray,
        origin_base: FloatArray,
        window: GridWindow,
        odom_T_base: FloatArray,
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
        """
        c = self.config
        P = np.asarray(points_base, dtype=np.float64)
        o = np.asarray(origin_base, dtype=np.float64).reshape(3)
        ok = np.all(np.isfinite(P), axis=1)
        horiz = np.hypot(P[:, 0] - o[0], P[:, 1] - o[1])
        # A point below the floor counts while its ray's floor crossing (where the evidence goes) is in range.
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = np.where(P[:, 2] < 0, horiz * o[2] / (o[2] - P[:, 2]), horiz)
        ok &= np.minimum(horiz, cross) <= c.max_range
        P = P[ok]
        sd = np.asarray(sigma_depth, dtype=np.float64)[ok]
        horiz = horiz[ok]
        D = P - o
        rng = np.linalg.norm(D, axis=1)
        rng = np.where(rng > 1e-9, rng, 1e-9)
        dir_z = D[:, 2] / rng
        # sigma_h = sigma_d |dir_z| (+) height_noise
        sigma_h = np.sqrt((sd * dir_z) ** 2 + c.height_noise**2)
        z = P[:, 2]
        tau = c.floor_tolerance
        # Range fading: w = exp(-(d / range_scale)^2)
        w = np.exp(-((horiz / c.range_scale) ** 2))
        p_below = ndtr((-tau - z) / sigma_h)
        p_floor = ndtr((tau - z) / sigma_h) - p_below
        p_band = ndtr((self.band_max - z) / sigma_h) - ndtr((self.band_min - z) / sigma_h)

        # Work in odom coordinates from here on: rotate once, then every sample is o + s D.
        R = odom_T_base[:2, :2]
        t = odom_T_base[:2, 3]
        # xy_odom = R xy_base + t (written out: much faster than a (N, 2) matmul)
        P_xy = np.column_stack(
            [R[0, 0] * P[:, 0] + R[0, 1] * P[:, 1] + t[0], R[1, 0] * P[:, 0] + R[1, 1] * P[:, 1] + t[1]]
        )
        D_xy = np.column_stack([R[0, 0] * D[:, 0] + R[0, 1] * D[:, 1], R[1, 0] * D[:, 0] + R[1, 1] * D[:, 1]])
        o_xy = R @ o[:2] + t

        # --- drop-off: floor points (negative) and below-floor ray stretches (positive)
        drop_xy = [P_xy]
        drop_v = [c.floor_llr * p_floor * w]
        drop_hazard = [np.zeros(len(P), bool)]
        below = p_below > 0.5
        if np.any(below):
            Db = D[below]
            # ray o + s D crosses z = 0 at s0 = -o_z / D_z (0 < s0 < 1 for points below the floor)
            s0 = np.clip(-o[2] / np.where(Db[:, 2] < -1e-9, Db[:, 2], -1e-9), 0.0, 1.0)
            horiz_len = np.hypot(Db[:, 0], Db[:, 1])
            seg = (1.0 - s0) * horiz_len
            # missing-floor stretch: from the crossing, at most max_drop_segment long, not beyond max_range
            seg = np.minimum(np.minimum(seg, c.max_drop_segment), np.maximum(c.max_range - s0 * horiz_len, 0.0))
            n = np.maximum(1, np.ceil(seg / self.step).astype(int) + 1)
            idx = np.repeat(np.arange(len(Db)), n)
            k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
            frac = k / np.maximum(n[idx] - 1, 1)
            s = s0[idx] + frac * np.minimum(1.0 - s0[idx], seg[idx] / np.maximum(horiz_len[idx], 1e-9))
            Dxy = D_xy[below]
            xy = o_xy + s[:, None] * Dxy[idx]
            drop_xy.append(xy)
            drop_v.append(c.below_llr * p_below[below][idx] * w[below][idx])
            drop_hazard.append(np.ones(len(idx), bool))
            if c.edge_fill > 0:
                fill = self._edge_fill(D, horiz, p_floor, below, s0, horiz_len, o_xy, D_xy, w, p_below)
                if fill is not None:
                    drop_xy.append(fill[0])
                    drop_v.append(fill[1])
                    drop_hazard.append(np.ones(len(fill[1]), bool))
        drop = self._cells(
            window,
            np.concatenate(drop_xy),
            np.concatenate(drop_v),
            np.concatenate(drop_hazard),
            np.zeros(sum(len(v) for v in drop_v), bool),
        )

        # --- overhang: band points (positive) and free ray stretches inside the band (negative)
        over_xy = [P_xy]
        # a surface point outside the band (e.g. floor) says the ray reached its cell low: weak free evidence
        over_v = [np.where(p_band > 0.5, c.band_llr * p_band, c.band_free_llr * (1.0 - p_band)) * w]
        over_hazard = [p_band > 0.5]
        over_free = [np.zeros(len(P), bool)]
        over_z = [z]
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
            idx = np.repeat(np.arange(len(P)), n)
            k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
            frac = k / np.maximum(n[idx] - 1, 1)
            s = lo[idx] + frac * (hi[idx] - lo[idx])
            over_xy.append(o_xy + s[:, None] * D_xy[idx])
            over_v.append(np.full(idx.size, c.band_free_llr) * w[idx])
            over_hazard.append(np.zeros(idx.size, bool))
            over_free.append(np.ones(idx.size, bool))
            over_z.append(o[2] + s * D[idx, 2])
        oxy = np.concatenate(over_xy)
        ov = np.concatenate(over_v)
        oh = np.concatenate(over_hazard)
        ofree = np.concatenate(over_free)
        oz = np.concatenate(over_z)
        # A free reading (ray stretch, or a surface outside the band) only clears a cell at the heights
        # where structure was seen there: a ray above a table top at 0.9 m says nothing about the top.
        self.heights.align(window)
        rows, cols, inside = window.cell_of(oxy)
        cell_index = rows * window.cols + cols
        self.heights.add(cell_index[inside & oh], oz[inside & oh])
        informative = oh | ~inside | self.heights.contradicts(cell_index, oz, c.free_height_tolerance)
        over = self._cells(window, oxy[informative], ov[informative], oh[informative], ofree[informative])

        return CueObservation(
            llr={HazardClass.DROPOFF: drop[0], HazardClass.OVERHANG: over[0]},
            observed={HazardClass.DROPOFF: drop[1], HazardClass.OVERHANG: over[1]},
        )

    def _edge_fill(
        self,
        D: FloatArray,
        horiz: FloatArray,
        p_floor: FloatArray,
        below: NDArray[np.bool_],
        s0: FloatArray,
        horiz_len: FloatArray,
        o_xy: FloatArray,
        D_xy: FloatArray,
        w: FloatArray,
        p_below: FloatArray,
    ) -> tuple[FloatArray, FloatArray] | None:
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
        idx = np.repeat(np.arange(len(j)), n)
        k = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
        r = start[idx] + (rc - start)[idx] * k / np.maximum(n[idx] - 1, 1)
        src = ib[j]
        xy = o_xy + (r / hl[idx])[:, None] * D_xy[src][idx]
        # llr_drop = below_llr * p_below * w on the back-filled stretch (same as the ray's own stretch)
        v = c.below_llr * p_below[src][idx] * w[src][idx]
        return xy, v

    def _cells(
        self,
        window: GridWindow,
        xy_odom: FloatArray,
        values: FloatArray,
        hazard: NDArray[np.bool_],
        free: NDArray[np.bool_],
    ) -> tuple[NDArray[np.float32], NDArray[np.bool_]]:
        """Per-cell LLR: mean of all readings, or of the hazard readings when they are frequent enough.

        Hazard readings win a cell when they are at least ``hazard_fraction`` of the cell's
        surface readings (``free`` ray-pass samples are not counted there: a ray passing above
        a table top at 0.9 m says nothing about the top at 0.75 m).
        """
        return hazard_cell_means(window, xy_odom, values, hazard, self.config.hazard_fraction, surface=~free)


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
    d = np.asarray(depth, dtype=np.float64)[stride // 2 :: stride, stride // 2 :: stride]
    vs, us = np.mgrid[stride // 2 : depth.shape[0] : stride, stride // 2 : depth.shape[1] : stride]
    ok = np.isfinite(d) & (d > 0)
    z = d[ok]
    u = us[ok].astype(np.float64)
    v = vs[ok].astype(np.float64)
    pts = np.column_stack([(u - cx) / fx * z, (v - cy) / fy * z, z])
    return pts, np.column_stack([u, v])
