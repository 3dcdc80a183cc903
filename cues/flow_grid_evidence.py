"""Evidence of the flow-discontinuity cue: image-space LLRs -> base-frame readings -> grid cells."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from monohazard.cues.base import CueObservation, CueSetup
from monohazard.cues.flow_edges import FlowEvidence
from monohazard.cues.flow_field import FlowGeometry
from monohazard.grids.evidence import Readings, cell_evidence
from monohazard.grids.hazard import HazardClass
from monohazard.grids.window import GridWindow

if TYPE_CHECKING:
    from monohazard.cues.flow_discontinuity import FlowDiscontinuityConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


def dropoff_readings(ev: FlowEvidence, geom: FlowGeometry, c: FlowDiscontinuityConfig) -> Readings:
    """Drop-off readings: edge pixels at the floor points of the rows from the edge up to ``drop_rows``
    above it (the lip and the unseen drop behind it; ``drop_side="near"``: ``label_offset`` below),
    quiet pixels (every ``pixel_stride``-th) at their own floor point."""
    h, w = geom.camera.height, geom.camera.width
    llr_d = ev.llr_drop
    edge = ev.strength > 0
    ps = c.pixel_stride
    vv, uu = np.nonzero(edge & (llr_d > 0))
    rows_off = np.array([c.label_offset]) if c.drop_side == "near" else -np.arange(0, c.drop_rows + 1)
    vb = np.clip(vv[:, None] + rows_off[None, :], 0, h - 1)
    qv, qu = np.nonzero(~edge[::ps, ::ps] & (llr_d[::ps, ::ps] != 0))
    qv, qu = qv * ps, qu * ps
    idx = np.concatenate([(vb * w + uu[:, None]).ravel(), qv * w + qu])
    values = np.concatenate([np.repeat(llr_d[vv, uu].astype(np.float64), len(rows_off)), llr_d[qv, qu]])
    hazard = np.concatenate([np.ones(vb.size, bool), np.zeros(len(qv), bool)])
    ok = geom.floor_valid[idx]
    # row gathers by np.take along axis 0 (the same rows as fancy indexing, several times faster)
    return Readings.of(np.take(geom.floor_xy, idx[ok], axis=0), values[ok], hazard[ok])


def _measured_overhang(
    ev: FlowEvidence,
    geom: FlowGeometry,
    c: FlowDiscontinuityConfig,
    setup: CueSetup,
    ov: NDArray[np.intp],
    ou: NDArray[np.intp],
    vals: FloatArray,
) -> tuple[Readings, BoolArray]:
    """Overhang edge pixels with a measured depth (motion known): the 3D point of the nearer side.

    Returns the readings of points inside the height band and the mask of pixels whose depth was
    measured (a measured depth outside the band is not an overhang).
    """
    h, w = geom.camera.height, geom.camera.width
    k = c.label_offset
    o = geom.base_T_cam[:3, 3]
    # depth of the nearer side: rho = field + rho_floor at the side with the larger field
    above, below = np.maximum(ov - k, 0), np.minimum(ov + k, h - 1)
    side_v = np.where(ev.field[above, ou] > ev.field[below, ou], above, below)
    sp = side_v * w + ou
    fl = np.take(geom.floor_base, sp, axis=0)
    fl_cam_z = np.where(geom.floor_valid[sp], ((fl - o) @ geom.base_T_cam[:3, :3])[:, 2], np.inf)
    rho = ev.field[side_v, ou].astype(np.float64) + np.where(np.isfinite(fl_cam_z), 1.0 / fl_cam_z, 0.0)
    good = rho > 1.0 / max(4.0 * setup.max_range, 1e-3)
    Z = np.where(good, 1.0 / np.maximum(rho, 1e-9), np.nan)
    # P = o + Z r (rays have camera z = 1)
    P = o + Z[:, None] * np.take(geom.rays_base, sp, axis=0)
    inband = good & (P[:, 2] >= setup.band_min) & (P[:, 2] <= setup.band_max)
    return Readings.of(np.compress(inband, P[:, :2], axis=0), vals[inband], True), good


def overhang_readings(
    ev: FlowEvidence, geom: FlowGeometry, c: FlowDiscontinuityConfig, setup: CueSetup, motion: bool
) -> Readings:
    """Overhang readings: edge pixels (every ``pixel_stride``-th column) at their measured 3D point
    (``motion``) or spread over their ray's in-band footprint; quiet floor pixels at their floor point."""
    w = geom.camera.width
    o = geom.base_T_cam[:3, 3]
    llr_o = ev.llr_over
    edge = ev.strength > 0
    ps = c.pixel_stride
    parts: list[Readings] = []
    ov, ou = np.nonzero(edge[:, ::ps] & (llr_o[:, ::ps] > 0))
    ou = ou * ps
    if len(ov):
        vals = llr_o[ov, ou].astype(np.float64)
        placed = np.zeros(len(ov), bool)
        if ev.residual and motion:
            measured, placed = _measured_overhang(ev, geom, c, setup, ov, ou, vals)
            parts.append(measured)
        rest = ~placed
        if np.any(rest):
            rays = np.take(geom.rays_base, ov[rest] * w + ou[rest], axis=0)
            xy, v = _band_footprint(
                o, rays, vals[rest], setup.band_min, setup.band_max, setup.max_range, setup.resolution
            )
            parts.append(Readings.of(xy, v, True))
    qv, qu = np.nonzero(~edge[::ps, ::ps] & (llr_o[::ps, ::ps] < 0))
    qv, qu = qv * ps, qu * ps
    if len(qv):
        pix = qv * w + qu
        okq = geom.floor_valid[pix]
        parts.append(Readings.of(np.take(geom.floor_xy, pix[okq], axis=0), llr_o[qv, qu][okq], False))
    return Readings.concat(parts)


def flow_observation(
    ev: FlowEvidence,
    window: GridWindow,
    odom_T_base: FloatArray,
    motion: bool,
    geom: FlowGeometry,
    c: FlowDiscontinuityConfig,
    setup: CueSetup,
) -> CueObservation:
    """Both classes' readings through the grids' evidence path (:func:`~monohazard.grids.evidence.cell_evidence`)."""
    o = geom.base_T_cam[:3, 3]
    cells = {
        hz: cell_evidence(
            window, odom_T_base, r, origin_xy=o[:2], max_range=setup.max_range, hazard_fraction=c.hazard_fraction
        )
        for hz, r in (
            (HazardClass.DROPOFF, dropoff_readings(ev, geom, c)),
            (HazardClass.OVERHANG, overhang_readings(ev, geom, c, setup, motion)),
        )
    }
    return CueObservation(
        llr={hz: e.llr for hz, e in cells.items()},
        observed={hz: e.observed for hz, e in cells.items()},
        image_llr={HazardClass.DROPOFF: ev.llr_drop, HazardClass.OVERHANG: ev.llr_over},
    )


def silent_observation(
    window: GridWindow, odom_T_base: FloatArray, geom: FlowGeometry, c: FlowDiscontinuityConfig, setup: CueSetup
) -> CueObservation:
    """:func:`flow_observation` of a frame whose image-space LLRs are all 0 (no edge, no quiet pixel): no reading
    of either class (every cell unobserved, LLR 0) and all-zero image LLRs (work image (h, w)), computed without
    the dense chain (:func:`monohazard.cues.flow_edges.below_min_density` says when this holds)."""
    o = geom.base_T_cam[:3, 3]
    h, w = geom.camera.height, geom.camera.width
    cells = {
        hz: cell_evidence(
            window,
            odom_T_base,
            Readings.empty(),
            origin_xy=o[:2],
            max_range=setup.max_range,
            hazard_fraction=c.hazard_fraction,
        )
        for hz in (HazardClass.DROPOFF, HazardClass.OVERHANG)
    }
    return CueObservation(
        llr={hz: e.llr for hz, e in cells.items()},
        observed={hz: e.observed for hz, e in cells.items()},
        image_llr={hz: np.zeros((h, w), np.float32) for hz in (HazardClass.DROPOFF, HazardClass.OVERHANG)},
    )


def _band_footprint(
    origin: FloatArray,
    rays: FloatArray,
    values: FloatArray,
    band_min: float,
    band_max: float,
    max_range: float,
    resolution: float,
) -> tuple[FloatArray, FloatArray]:
    """Spread each ray's value evenly over its horizontal footprint inside the height band.

    Parameters
    ----------
    origin : ndarray, shape (3,)
        Camera centre in base (m).
    rays : ndarray, shape (N, 3)
        Ray directions in base.
    values : ndarray, shape (N,)
        LLR L per ray for "the hazard is somewhere on this stretch"; a stretch of n cells gives
        each cell ``log(1 + (exp(L) - 1) / n)``.

    Returns
    -------
    xy : ndarray, shape (M, 2)
        Sample points in base (m).
    v : ndarray, shape (M,)
    """
    horiz = np.hypot(rays[:, 0], rays[:, 1])
    horiz = np.where(horiz > 1e-9, horiz, 1e-9)
    dz = rays[:, 2] / horiz  # height change per horizontal metre
    with np.errstate(divide="ignore", invalid="ignore"):
        # horizontal distance where the ray height o_z + d dz reaches a band limit: d = (z_lim - o_z) / dz
        da = (band_min - origin[2]) / dz
        db = (band_max - origin[2]) / dz
    lo = np.nan_to_num(np.minimum(da, db), nan=0.0, neginf=0.0, posinf=max_range)
    hi = np.nan_to_num(np.maximum(da, db), nan=max_range, neginf=0.0, posinf=max_range)
    inside_now = (origin[2] >= band_min) & (origin[2] <= band_max)
    flat = np.abs(dz) < 1e-9
    lo = np.where(flat, 0.0, np.clip(lo, 0.0, max_range))
    hi = np.where(flat, max_range if inside_now else 0.0, np.clip(hi, 0.0, max_range))
    length = np.maximum(hi - lo, 0.0)
    n = np.where(length > 0, np.ceil(length / resolution).astype(int) + 1, 0)
    if n.sum() == 0:
        return np.zeros((0, 2)), np.zeros(0)
    idx = np.repeat(np.arange(len(rays)), n)
    kk = np.arange(idx.size) - np.repeat(np.cumsum(n) - n, n)
    frac = kk / np.maximum(n[idx] - 1, 1)
    d = lo[idx] + frac * length[idx]
    dirs = rays[idx, :2] / horiz[idx, None]
    # the hazard is in one of the n cells: per cell LR = 1 + (exp(L) - 1) / n
    per_cell = np.log1p(np.expm1(values) / np.maximum(n, 1))
    return origin[:2] + d[:, None] * dirs, per_cell[idx]
