"""Surface tests on the multi-baseline sweep's per-pixel heights: ramps are support, table tops overhang.

The sweep (:mod:`monohazard.cues.multibaseline_sweep`) reads one height per accepted work
pixel; its evidence stage files them into a below-band (``low``) and a band height filter.
Two readings need the shape of the surface around them, not their height alone:

- **Slope test** (:func:`slope_support`). A ramp reads as a sequence of horizontal planes: a
  down-ramp below the floor tolerance looks like missing floor, an up-ramp in the overhang
  band like a low overhang. A reading whose height stays within the cone of gentle slopes
  (``max_slope_deg``, up or down) from the floor seen nearer in its image column lies on a
  support surface continuous with the floor: floor-like, neither drop-off nor overhang. A
  drop's lower level lies outside the cone just past the lip.
- **Overhang test** (:func:`overhang_readings`). A reading counts as overhang evidence when it
  lies in ``[min_height, max_height]`` above the floor, its footprint is certain enough, it is
  not support, and it does not stand on the floor: the nearest floor reading below it in its
  image column lies beyond its footprint (a table top hides the floor beneath it, so the floor
  seen next lies under or behind it), not at it (a wall, a box, a chair's front, any vertical
  face rising from the floor: an obstacle the 2D LIDAR sees).

What the sweep can and cannot observe of a horizontal surface: its planes stop
``camera_clearance`` below the camera (a surface near the camera's height is seen edge-on:
its parallax against the neighbouring planes vanishes and its footprint range is uncertain by
``sigma_r = r sigma_h / (c - h)``); a surface above the camera is seen only from below (its
underside), which the sweep's planes do not cover. Table tops from ``min_height`` up to about
``c - 0.15`` m are read from above.

All arrays keep the sweep's work-region layout (rows, w): row 0 is the region's top (the
farthest floor); heights are levelled heights above the floor plane (m), ranges horizontal
footprint ranges in the base frame (m), NaN where there is no reading.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from monohazard.cues.depth_surfaces import SupportMemory
from monohazard.cues.sweep_faces import occluded_floor
from monohazard.geometry.camera import PinholeCamera
from monohazard.geometry.transforms import invert
from monohazard.grids.height_filter import HeightFilter
from monohazard.grids.window import GridWindow

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


class SweepSurfacesConfig(BaseModel):
    """Parameters of the sweep's slope and overhang tests (lengths in m, angles in degrees)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    max_slope_deg: float = Field(
        default=8.0, ge=0, le=30, description="a surface rising or falling less from the floor is support (0: off)"
    )
    anchor_noise: float = Field(
        default=0.015, ge=0, le=0.3, description="height tolerance of the slope test at its floor anchor (m)"
    )
    max_ramp_height: float = Field(
        default=0.1, ge=0, le=1, description="readings farther from the floor than this are never support (m)"
    )
    solid_rows: int = Field(default=7, ge=1, le=31, description="odd rows of the window of a solid floor anchor")
    solid_fraction: float = Field(
        default=0.6, ge=0, le=1, description="least share of floor among the readings of an anchor's window"
    )
    step_readings: int = Field(
        default=0,
        ge=0,
        le=40,
        description="readings between a below-floor ramp candidate and its anchor that test it for a flat lower"
        " level (a step; even, 0: off)",
    )
    step_noise: float = Field(
        default=0.01, ge=0, le=0.2, description="descent short of a ramp's over those readings that makes a step (m)"
    )
    ramp_as_floor: bool = Field(
        default=True, description="support readings off the floor tolerance read as floor (else they are dropped)"
    )
    min_height: float = Field(default=0.3, ge=0, le=2, description="lowest overhang reading above the floor (m)")
    max_height: float = Field(
        default=1.6, ge=0, le=3, description="highest overhang reading above the floor (m; at most hazard.band_max)"
    )
    carve_margin: float = Field(
        default=0.3, ge=0, le=5, description="a band cell seen through by a reading this much farther is emptied (m)"
    )
    carve: bool = Field(default=True, description="empty band cells the current frame sees through")
    floor_below: bool = Field(
        default=False,
        description="a band reading needs a floor reading below it in its image column (free floor seen beneath)",
    )
    floor_below_share: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="least share of a band blob's readings with a floor reading below them in their column (0: off)",
    )
    min_band_width: float = Field(
        default=0.0,
        ge=0,
        le=5,
        description="band readings count only in image blobs at least this wide across the view (m; 0: off)",
    )
    band_close_px: int = Field(
        default=5, ge=1, le=31, description="odd closing kernel (work px) joining a blob's band readings"
    )
    band_slab: float = Field(
        default=0.5, gt=0, le=5, description="range slab (m) within which band readings form one blob"
    )
    band_blob_cell: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="form blobs on a footprint grid of this cell (m; 3x3 closing) instead of in the image (0: image)",
    )
    max_blob_slope: float = Field(
        default=0.0,
        ge=0,
        le=10,
        description="footprint-grid blobs with std(height) / std(range) above this are a vertical face (0: off)",
    )
    flat_blob_spread: float = Field(
        default=0.0,
        ge=0,
        le=0.5,
        description="footprint-grid blobs whose heights' std is at most this (m) are a horizontal surface and need"
        " no floor seen beneath (0: off)",
    )
    near_camera_clearance: float = Field(
        default=0.0,
        ge=0,
        le=1,
        description="band readings whose footprint lies within this of the camera's height (m) count as floor seen"
        " beneath when a low reading in their column below them lies under_gap beyond their footprint (0: off)",
    )
    under_gap: float = Field(
        default=0.6,
        ge=0,
        le=5,
        description="how far beyond a near-camera band reading's footprint the low reading seen under it must lie (m)",
    )

    floor_below_gap: float = Field(
        default=0.0,
        ge=0,
        le=5,
        description="band readings the gap applies to (the sweep: those only band_footprint_sigma admits) need"
        " a floor reading below them at least this far beyond their footprint (m; 0: off)",
    )
    floor_below_occluded: bool = Field(
        default=False,
        description="floor readings behind a low face (cues/sweep_faces.occluded_floor) are no floor seen beneath",
    )
    occluder_margin: float = Field(
        default=0.1, ge=0, le=2, description="a low reading this much nearer than a floor reading occludes it (m)"
    )
    occluder_columns: int = Field(
        default=5, ge=0, le=20, description="half-width (work columns) of the bearing a low occluding reading covers"
    )

    @model_validator(mode="after")
    def _slope_needs_grid(self) -> SweepSurfacesConfig:
        if self.max_blob_slope > 0 and self.band_blob_cell <= 0:
            raise ValueError("max_blob_slope needs band_blob_cell > 0 (footprint-grid blobs)")
        if self.flat_blob_spread > 0 and self.band_blob_cell <= 0:
            raise ValueError("flat_blob_spread needs band_blob_cell > 0 (footprint-grid blobs)")
        if self.step_readings % 2:
            raise ValueError(f"step_readings must be even (a near and a far half), got {self.step_readings}")
        return self

    @field_validator("solid_rows", "band_close_px")
    @classmethod
    def _odd(cls, v: int) -> int:
        if v % 2 == 0:
            raise ValueError("solid_rows and band_close_px must be odd")
        return v


def footprint_range(height_base: FloatArray, rays_z: FloatArray, rays_h: FloatArray, cam_z: float) -> FloatArray:
    """Horizontal range (m) of each reading's footprint on its ray.

    ``X = o + s D`` meets base height ``z`` at ``s = (z - o_z) / D_z``; the range is ``s |D_xy|``.

    Parameters
    ----------
    height_base : ndarray, shape (rows, w)
        The sweep's matched base-frame heights (m, before levelling); NaN where not accepted.
    rays_z, rays_h : ndarray, shape (rows, w)
        Each pixel's ray in base: vertical component ``D_z`` and horizontal length ``|D_xy|``.
    cam_z : float
        Camera centre height in base (m).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.asarray((height_base - cam_z) / rays_z * rays_h, np.float64)


def slope_support(
    height: FloatArray,
    rng: FloatArray,
    *,
    floor_tolerance: float,
    config: SweepSurfacesConfig,
    remembered: FloatArray | None = None,
) -> BoolArray:
    """Readings on a support surface continuous with the floor: the floor and gentle ramps from it.

    A reading is support when it is floor (``|h| <= floor_tolerance``), or when it lies within
    the cone of gentle slopes from its column's floor: with ``r_a`` the footprint range of the
    nearest *solid* floor reading at or below it in its image column (nearer to the camera) and
    ``h_a`` the mean height of the floor readings in that anchor's window,

        |h - h_a| <= max(r - r_a, 0) tan(max_slope) + anchor_noise   and   |h| <= max_ramp_height

    A solid floor reading is a floor reading whose ``solid_rows`` window in its column holds at
    least ``solid_fraction`` floor among its readings: one noisy lower-level reading read as
    floor does not anchor the cone. A ramp under ``max_slope_deg`` (going up or down) stays in
    the cone everywhere; a drop's lower level lies outside it for ``(d - anchor_noise) /
    tan(max_slope)`` past the lip (0.6 m for a 10 cm curb at 8 deg), which covers the lip's
    band and its missing-floor rays; readings farther past it may fall inside (the lip is what
    the drop-off layer must mark). The noise of single readings (2-4 cm) makes a link test
    between neighbouring readings (the depth oracle's ``ramp_support``) break on every ramp.

    A frame that sees only a ramp's lower part (the floor it starts from is already out of view)
    has no floor to anchor on: a reading within ``anchor_noise + 1 cm`` of the support height
    remembered for its cell (``remembered``, from earlier frames: :class:`SlopeTest`) anchors
    the cone too, at that height.

    With ``step_readings`` > 0 a below-floor candidate inside the cone is still no support when
    the readings between it and its anchor are flat where a ramp would descend
    (:func:`_steps_from_anchor`): a ramp descends continuously, a step's lower level is flat
    past its lip. The remembered support then anchors only candidates with no solid floor
    reading below them in their column: once remembered, a step's lower level would otherwise
    anchor itself in every later frame (on train 1002 the memory kept 14405 of 17010 below-floor
    lower-level readings on the ramp, 13865 without it).

    Parameters
    ----------
    height, rng : ndarray, shape (rows, w)
        Levelled heights (m) and footprint ranges (m); NaN where there is no reading.
    remembered : ndarray, shape (rows, w), optional
        Support height (m) remembered for each reading's cell; NaN where none.

    Returns
    -------
    ndarray of bool, shape (rows, w)
    """
    valid = np.isfinite(height) & np.isfinite(rng)
    with np.errstate(invalid="ignore"):
        dh = np.abs(height)
        floor = valid & (dh <= floor_tolerance)
        # only readings off the floor and within max_ramp_height can be ramp
        cand = valid & ~floor & (dh <= config.max_ramp_height)
    if config.max_slope_deg <= 0 or not np.any(cand):
        return floor
    k = (1, config.solid_rows)
    n_floor = cv2.boxFilter(floor.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    n_valid = cv2.boxFilter(valid.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    h0 = np.where(floor, height, 0.0).astype(np.float32)
    sum_h = cv2.boxFilter(h0, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    anchor = floor & (n_floor >= config.solid_fraction * np.maximum(n_valid, 1.0))
    seen: BoolArray | None = None
    floor_anchor = anchor.copy() if config.step_readings > 0 else None
    if remembered is not None:
        with np.errstate(invalid="ignore"):
            seen = cand & (np.abs(height - remembered) <= config.anchor_noise + 0.01)
        anchor |= seen
    # the anchor of each candidate: nearest solid floor (or remembered support) reading at or below it
    # (nearest_at_or_below at the candidates only)
    vi, ui = np.nonzero(cand)
    av = nearest_rows_at_or_below(anchor, vi, ui)
    if floor_anchor is not None:
        # with the step test the remembered support anchors only columns without floor below the candidate
        # (a ramp's lower part seen without its start): a step remembered once would anchor itself
        av_floor = nearest_rows_at_or_below(floor_anchor, vi, ui)
        av = np.where(av_floor < height.shape[0], av_floor, av)
    ok = av < height.shape[0]
    vi, ui, av = vi[ok], ui[ok], av[ok]
    r_a = rng[av, ui]
    # the anchor's height: its window's mean floor height, or the remembered support height (at the anchors only)
    h_a = sum_h[av, ui] / np.maximum(n_floor[av, ui], 1.0)
    if seen is not None and remembered is not None:
        h_a = np.where(seen[av, ui], remembered[av, ui], h_a)
    hc, rc = height[vi, ui], rng[vi, ui]
    tan_max = float(np.tan(np.radians(config.max_slope_deg)))
    # |h - h_a| <= max(r - r_a, 0) tan(max_slope) + anchor_noise
    cone = np.abs(hc - h_a) <= np.maximum(rc - r_a, 0.0) * tan_max + config.anchor_noise
    if config.step_readings > 0:
        cone &= ~_steps_from_anchor(height, rng, vi, ui, av, h_a, r_a, config)
    support = floor.copy()
    support[vi[cone], ui[cone]] = True
    return support


def local_floor_reference(
    height: FloatArray,
    rng: FloatArray,
    *,
    below: float,
    max_gap: float,
    config: SweepSurfacesConfig,
) -> FloatArray:
    """Heights below ``-below`` re-referenced to the floor read next to them in their image column.

    The levelled heights carry the floor plane's residual tilt, which grows with range (on the
    6 cm curb of train 1002 the floor at 2.7-3.3 m reads 1.2-1.8 cm high in the same frames as
    the lower level beyond it, BENCHMARKS.md "Curb recall, session 8"). A step's depth is the
    difference between its two sides, which the same frame sees at nearly the same range: with
    ``h_a`` the mean height of the floor readings (``|h| <= below``) in the window of the nearest
    solid one at or below the reading in its column (solid as in :func:`slope_support`) at
    footprint range ``r_a``,

        h' = h - h_a   where h < -below and 0 <= r - r_a <= max_gap,   else h' = h

    Readings without such an anchor keep their height.

    Parameters
    ----------
    height, rng : ndarray, shape (rows, w)
        Levelled heights (m) and footprint ranges (m); NaN where there is no reading.
    below : float
        Readings lower than ``-below`` are re-referenced, readings within ``below`` of 0 anchor them (m).
    max_gap : float
        Farthest footprint range past its anchor a reading is re-referenced at (m).

    Returns
    -------
    ndarray, shape (rows, w)
    """
    valid = np.isfinite(height) & np.isfinite(rng)
    with np.errstate(invalid="ignore"):
        floor = valid & (np.abs(height) <= below)
        cand = valid & (height < -below)
    if not np.any(cand) or not np.any(floor):
        return height
    k = (1, config.solid_rows)
    n_floor = cv2.boxFilter(floor.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    n_valid = cv2.boxFilter(valid.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
    sum_h = cv2.boxFilter(
        np.where(floor, height, 0.0).astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT
    )
    anchor = floor & (n_floor >= config.solid_fraction * np.maximum(n_valid, 1.0))
    vi, ui = np.nonzero(cand)
    av = nearest_rows_at_or_below(anchor, vi, ui)
    ok = av < height.shape[0]
    vi, ui, av = vi[ok], ui[ok], av[ok]
    gap = rng[vi, ui] - rng[av, ui]
    near = (gap >= 0) & (gap <= max_gap)
    vi, ui, av = vi[near], ui[near], av[near]
    h_a = sum_h[av, ui].astype(np.float64) / np.maximum(n_floor[av, ui].astype(np.float64), 1.0)
    out = height.copy()
    # h' = h - h_a
    out[vi, ui] = height[vi, ui] - h_a
    return out


def _steps_from_anchor(
    height: FloatArray,
    rng: FloatArray,
    vi: NDArray[np.intp],
    ui: NDArray[np.intp],
    av: NDArray[np.intp],
    h_a: FloatArray,
    r_a: FloatArray,
    config: SweepSurfacesConfig,
) -> BoolArray:
    """Which below-floor candidates inside the ramp cone lie on a flat lower level (a step), not on a ramp.

    A ramp from the anchor ``(r_a, h_a)`` to the candidate ``(r, h)`` descends at the mean rate
    ``s = (h_a - h) / (r - r_a)`` all along; a step's lower level is flat past its lip. The
    ``m = step_readings`` readings nearer than the candidate and farther than its anchor in its
    column (rows ``vi + 1 .. av - 1``, the nearest first) split into a near half and a far half
    with median heights ``h_n, h_f`` and median ranges ``r_n, r_f``; the stretch between them
    descends ``dh = h_n - h_f`` where a ramp descends ``s (r_f - r_n)``. A step is

        s (r_f - r_n) - dh > step_noise   and   h < 0

    (medians of ``m / 2`` readings keep single readings' 2-4 cm noise from breaking a ramp).
    Candidates with fewer than ``m`` such readings are not tested (they stay support).

    Parameters
    ----------
    height, rng : ndarray, shape (rows, w)
        Levelled heights and footprint ranges (m); NaN where there is no reading.
    vi, ui, av : ndarray of intp, shape (M,)
        Candidate rows and columns, and the rows of their anchors (``av >= vi``).
    h_a, r_a : ndarray, shape (M,)
        The anchors' heights and ranges (m).

    Returns
    -------
    ndarray of bool, shape (M,)
    """
    n = height.shape[0]
    m = config.step_readings
    valid = np.isfinite(height) & np.isfinite(rng)
    keys = column_major_keys(valid)
    out = np.zeros(vi.shape, bool)
    if keys.size == 0 or vi.size == 0:
        return out
    # the readings nearer than the candidate in its column: the keys u n + v just after the candidate's
    pos = np.searchsorted(keys, ui * n + vi, side="right")
    idx = pos[:, None] + np.arange(m)[None, :]
    kk = keys[np.minimum(idx, keys.size - 1)]
    inside = (idx < keys.size) & (kk // n == ui[:, None]) & (kk % n < av[:, None])
    full = inside.all(axis=1)
    if not np.any(full):
        return out
    sel = np.flatnonzero(full)
    vv = kk[sel] % n
    uu = np.broadcast_to(ui[sel, None], vv.shape)
    hh, rr = height[vv, uu], rng[vv, uu]
    half = m // 2
    # near half: the readings nearest the camera (the last ones, largest rows); far half: next to the candidate
    h_f, r_f = np.median(hh[:, :half], axis=1), np.median(rr[:, :half], axis=1)
    h_n, r_n = np.median(hh[:, m - half :], axis=1), np.median(rr[:, m - half :], axis=1)
    hc, rc = height[vi[sel], ui[sel]], rng[vi[sel], ui[sel]]
    with np.errstate(invalid="ignore", divide="ignore"):
        # mean descent rate of a ramp from the anchor: s = (h_a - h) / (r - r_a)
        rate = (h_a[sel] - hc) / np.maximum(rc - r_a[sel], 1e-3)
        # s (r_f - r_n) - (h_n - h_f) > step_noise
        step = (rate * np.maximum(r_f - r_n, 0.0) - (h_n - h_f) > config.step_noise) & (hc < 0)
    out[sel] = step
    return out


def nearest_at_or_below(mask: BoolArray) -> NDArray[np.intp]:
    """Per pixel of (rows, w), the row of the nearest ``mask`` pixel at or below it in its column (rows: none)."""
    n = mask.shape[0]
    idx = np.where(mask, np.arange(n)[:, None], n)
    return np.asarray(np.minimum.accumulate(idx[::-1], axis=0)[::-1], np.intp)


def ramp_readings(height: FloatArray, support: BoolArray, floor_tolerance: float, as_floor: bool) -> FloatArray:
    """Heights with the support readings off the floor tolerance put on the floor (0 m) or removed (NaN).

    As floor (the depth oracle's rule): a ramp is floor for both layers, and its readings count
    against the drop-off evidence of its cells. Removed: they are neither, so a misjudged drop's
    lower level is never reported as free floor, but a few readings outside the cone of a ramp
    are then the only evidence of its cells.
    """
    with np.errstate(invalid="ignore"):
        off = support & (np.abs(height) > floor_tolerance)
    return np.asarray(np.where(off, 0.0 if as_floor else np.nan, height), np.float64)


def next_floor_range(floor: BoolArray, rng: FloatArray) -> FloatArray:
    """Per pixel, the footprint range (m) of the nearest floor reading at or below it in its column (NaN: none).

    ``floor`` (rows, w) marks floor readings, ``rng`` (rows, w) their footprint ranges.
    """
    n, w = floor.shape
    idx = np.where(floor, np.arange(n)[:, None], n)
    nxt = np.minimum.accumulate(idx[::-1], axis=0)[::-1]
    padded = np.vstack([np.where(floor, rng, np.nan), np.full((1, w), np.nan)])
    return np.asarray(np.take_along_axis(padded, nxt, axis=0), np.float64)


def column_major_keys(mask: BoolArray) -> NDArray[np.intp]:
    """The ``mask`` pixels (rows, w) as sorted column-major keys ``u rows + v`` (the flat indices of ``mask.T``)."""
    return np.flatnonzero(np.ascontiguousarray(mask.T))


def _nearest_rows_in_column(
    mask: BoolArray, qv: NDArray[np.intp], qu: NDArray[np.intp], keys: NDArray[np.intp] | None, *, below: bool
) -> NDArray[np.intp]:
    """Row of the nearest ``mask`` pixel at or below (``below``) or at or above each query pixel in its column.

    Binary search over the column-major keys ``u rows + v`` of the ``mask`` pixels: below, the first
    key at or after the query's (none: ``rows``); above, the last key at or before it (none: -1); the
    hit is the answer if it lies in the query's column ``[u rows, (u + 1) rows)``.

    Parameters
    ----------
    mask : ndarray of bool, shape (rows, w)
    qv, qu : ndarray of int, shape (M,)
        Query rows and columns.
    keys : ndarray of intp or None
        ``column_major_keys(mask)`` when the caller has them.
    below : bool
        Search downwards (increasing rows) if True, upwards if False.

    Returns
    -------
    ndarray of intp, shape (M,)
    """
    n = mask.shape[0]
    none = n if below else -1
    key = column_major_keys(mask) if keys is None else keys
    col0 = np.asarray(qu, np.intp) * n
    q = col0 + np.asarray(qv, np.intp)
    if key.size == 0:
        return np.full(q.shape, none, np.intp)
    if below:
        pos = np.searchsorted(key, q, side="left")
        hit = key[np.minimum(pos, key.size - 1)]
        found = (pos < key.size) & (hit < col0 + n)
    else:
        pos = np.searchsorted(key, q, side="right") - 1
        hit = key[np.maximum(pos, 0)]
        found = (pos >= 0) & (hit >= col0)
    return np.asarray(np.where(found, hit - col0, none), np.intp)


def nearest_rows_at_or_below(
    mask: BoolArray, qv: NDArray[np.intp], qu: NDArray[np.intp], keys: NDArray[np.intp] | None = None
) -> NDArray[np.intp]:
    """Row of the nearest ``mask`` pixel at or below each query pixel ``(qv, qu)`` in its column (rows: none).

    The value :func:`nearest_at_or_below` has at the query pixels, found by a binary search over
    the ``mask`` pixels in column-major order (key ``u rows + v``) instead of a running minimum
    over the whole image: the first key at or after the query's is the answer if it lies in the
    same column.

    Parameters
    ----------
    mask : ndarray of bool, shape (rows, w)
    qv, qu : ndarray of int, shape (M,)
        Query rows and columns.
    keys : ndarray of intp, optional
        ``column_major_keys(mask)`` when the caller has them.

    Returns
    -------
    ndarray of intp, shape (M,)
    """
    return _nearest_rows_in_column(mask, qv, qu, keys, below=True)


def nearest_rows_at_or_above(
    mask: BoolArray, qv: NDArray[np.intp], qu: NDArray[np.intp], keys: NDArray[np.intp] | None = None
) -> NDArray[np.intp]:
    """Row of the nearest ``mask`` pixel at or above each query pixel ``(qv, qu)`` in its column (-1: none).

    The mirror of :func:`nearest_rows_at_or_below`: the last column-major key at or before the query's.

    Parameters
    ----------
    mask : ndarray of bool, shape (rows, w)
    qv, qu : ndarray of int, shape (M,)
        Query rows and columns.
    keys : ndarray of intp, optional
        ``column_major_keys(mask)`` when the caller has them.

    Returns
    -------
    ndarray of intp, shape (M,)
    """
    return _nearest_rows_in_column(mask, qv, qu, keys, below=False)


def overhang_readings(
    accepted: BoolArray,
    z: FloatArray,
    r_fp: FloatArray,
    sig_r: FloatArray,
    *,
    floor_tolerance: float,
    standing_margin: float,
    band_max: float,
    max_range: float,
    max_footprint_sigma: float,
    config: SweepSurfacesConfig,
) -> BoolArray:
    """Which accepted readings are overhang evidence (the band filter's readings).

    A reading counts when ``min_height <= z <= min(max_height, band_max)``, its footprint lies within
    ``max_range`` with ``sigma_r <= max_footprint_sigma``, and it does not stand on the floor:
    the nearest floor reading below it in its image column must lie at least
    ``standing_margin + 2 sigma_r`` beyond its footprint (a table top or shelf board: the floor
    seen next to it in the image lies under or behind it). A column with no floor reading below
    does not disprove an overhang (the surface may fill the view down to the region's bottom)
    unless ``floor_below``: then the floor must be seen beneath (a wall 1.5 m ahead fills the
    view's bottom of a 1 m camera, whose nearest floor in view lies 2.1 m away; the floor beneath
    a table top's front edge is seen just below it in the image wherever the edge is in view).

    Parameters
    ----------
    accepted : ndarray of bool, shape (rows, w)
        The readings ``z``, ``r_fp``, ``sig_r`` come from, in row-major order.
    z : ndarray, shape (N,)
        Levelled heights (m), N = ``accepted.sum()``; support readings already at 0.
    r_fp, sig_r : ndarray, shape (N,)
        Footprint range (m) and its std (m).

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    with np.errstate(invalid="ignore"):
        cand = (
            (z >= config.min_height)
            & (z <= min(config.max_height, band_max))
            & (r_fp <= max_range)
            & (sig_r <= max_footprint_sigma)
        )
    if standing_margin <= 0 or not np.any(cand):
        return np.asarray(cand, bool)
    floor_img = np.zeros(accepted.shape, bool)
    r_img = np.full(accepted.shape, np.nan)
    # scatters by flat index (the same pixels, row-major, as boolean-mask assignment; several times faster)
    at = np.flatnonzero(accepted)
    with np.errstate(invalid="ignore"):
        floor_img.reshape(-1)[at] = np.abs(z) <= floor_tolerance
    r_img.reshape(-1)[at] = r_fp
    # the next floor range (next_floor_range) at the candidates only: elsewhere the result is False anyway
    ci = np.flatnonzero(cand)
    cv, cu = np.divmod(at[ci], accepted.shape[1])
    row = nearest_rows_at_or_below(floor_img, cv, cu)
    r_next = np.where(row < accepted.shape[0], r_img[np.minimum(row, accepted.shape[0] - 1), cu], np.nan)
    with np.errstate(invalid="ignore"):
        standing = r_next <= r_fp[ci] + standing_margin + 2.0 * sig_r[ci]
    if config.floor_below:
        # free floor seen beneath: a column without a floor reading below (a wall filling the view's bottom) is out
        standing |= ~np.isfinite(r_next)
    out = np.asarray(cand, bool).copy()
    out[ci] = ~standing
    return out


def blob_widths(
    band_img: BoolArray,
    r_img: FloatArray,
    azimuth: FloatArray,
    close_px: int,
    slab: float,
    flag_img: BoolArray | None = None,
    cell: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Per band reading, the width across the view (m) of the blob of band readings it belongs to.

    The band readings of one surface are sparse (texture, grazing angles): a morphological
    closing with a ``close_px`` square joins them into blobs (8-connected). Readings at very
    different ranges are different objects even where they touch in the image (a stool before a
    wall): blobs are formed within range slabs ``[k T, (k + 1) T)`` of ``T = slab`` m, and again
    within the slabs shifted by ``T / 2``; a reading keeps the wider of its two blobs. A blob's
    width is its span of ray azimuths times its readings' mean footprint range,

        W = (max(az) - min(az)) * mean(r)

    the arc length across the view at that range (a face seen off-axis reads up to ``cos`` of
    its bearing narrower), which the image columns measure well whatever the footprint's range
    bias (a grazing top read high lands nearer, not wider). A table top seen from above spans
    several slabs in range, each as wide as the table.

    Parameters
    ----------
    band_img : ndarray of bool, shape (rows, w)
        The band readings of the work region.
    r_img : ndarray, shape (rows, w)
        Footprint range (m) of each reading (read where ``band_img``; finite there).
    azimuth : ndarray, shape (rows, w)
        Each pixel's ray azimuth in the base frame, ``atan2(D_y, D_x)`` (rad).
    close_px : int
        Odd side of the closing's square kernel (work px).
    slab : float
        Range slab thickness T (m).
    flag_img : ndarray of bool, shape (rows, w), optional
        A per-reading flag whose share over each reading's (wider) blob is returned.
    cell : float
        With ``cell`` > 0 the blobs are formed on the readings' footprints instead of in the
        image: the base-frame footprints ``(r cos az, r sin az)`` on a grid of ``cell`` m, a 3x3
        closing, 8-connected (no range slabs: the grid separates ranges); the width is the
        lateral extent across the blob's mean bearing ``a_m``, ``max(y') - min(y')`` with
        ``y' = r sin(az - a_m)``. A table top's readings
        are sparse in the image (the footprint test keeps a few per image patch, session 5) but
        cover its footprint.

    Returns
    -------
    width : ndarray, shape (rows, w)
        Blob width (m) at each band reading; 0 elsewhere.
    share : ndarray, shape (rows, w)
        Share of the blob's readings with ``flag_img`` at each band reading (1 without
        ``flag_img``); 0 elsewhere.
    """
    out = np.zeros(band_img.shape)
    out_share = np.zeros(band_img.shape)
    if not np.any(band_img):
        return out, out_share
    k = np.ones((close_px, close_px), np.uint8)
    vi, ui = np.nonzero(band_img)
    rr = r_img[vi, ui]
    az = azimuth[vi, ui]
    flag = np.ones(vi.size) if flag_img is None else flag_img[vi, ui].astype(np.float64)
    best = np.full(vi.size, -1.0)
    best_share = np.zeros(vi.size)
    if cell > 0:
        lab, n = _grid_labels(rr, az, cell)
        cnt = np.maximum(np.bincount(lab, minlength=n).astype(np.float64), 1.0)
        # lateral offset across the blob's mean bearing a_m: y' = r sin(az - a_m); W = max(y') - min(y')
        # (a top spanning ranges is as wide as its footprint, not as its nearest arc scaled to the mean range)
        a_m = np.arctan2(
            np.bincount(lab, weights=np.sin(az), minlength=n), np.bincount(lab, weights=np.cos(az), minlength=n)
        )
        lat = rr * np.sin(az - a_m[lab])
        lat_min = np.full(n, np.inf)
        lat_max = np.full(n, -np.inf)
        np.minimum.at(lat_min, lab, lat)
        np.maximum.at(lat_max, lab, lat)
        out[vi, ui] = (lat_max - lat_min)[lab]
        out_share[vi, ui] = (np.bincount(lab, weights=flag, minlength=n) / cnt)[lab]
        return out, out_share
    # each slab's closing and labelling on its readings' bounding box with a margin of close_px + 1:
    # the closing's dilation reaches close_px // 2 px, so within that margin the crop is the whole
    # image's result (past it both are 0) and the components are the same pixel sets (labels may be
    # numbered differently; only the grouping is used)
    pad = close_px + 1
    rows_img, cols_img = band_img.shape
    for shift in (0.0, 0.5):
        idx = np.floor(rr / slab + shift).astype(np.intp)
        for s in np.unique(idx):
            m = np.flatnonzero(idx == s)
            vm, um = vi[m], ui[m]
            v0, u0 = max(int(vm.min()) - pad, 0), max(int(um.min()) - pad, 0)
            v1, u1 = min(int(vm.max()) + pad + 1, rows_img), min(int(um.max()) + pad + 1, cols_img)
            img = np.zeros((v1 - v0, u1 - u0), np.uint8)
            img[vm - v0, um - u0] = 1
            n, labels = cv2.connectedComponents(cv2.morphologyEx(img, cv2.MORPH_CLOSE, k), connectivity=8)
            lab = np.asarray(labels, np.intp)[vm - v0, um - u0]
            az_min = np.full(n, np.inf)
            az_max = np.full(n, -np.inf)
            np.minimum.at(az_min, lab, az[m])
            np.maximum.at(az_max, lab, az[m])
            cnt = np.maximum(np.bincount(lab, minlength=n).astype(np.float64), 1.0)
            r_mean = np.bincount(lab, weights=rr[m], minlength=n) / cnt
            f_mean = np.bincount(lab, weights=flag[m], minlength=n) / cnt
            # W = (max az - min az) * mean r   (every label in lab has at least one reading)
            width = (az_max[lab] - az_min[lab]) * r_mean[lab]
            wider = width > best[m]
            best[m[wider]] = width[wider]
            best_share[m[wider]] = f_mean[lab[wider]]
    out[vi, ui] = best
    out_share[vi, ui] = best_share
    return out, out_share


def _grid_labels(rr: FloatArray, az: FloatArray, cell: float) -> tuple[NDArray[np.intp], int]:
    """Blob label (N,) of readings at footprint range ``rr`` (m) and azimuth ``az`` (rad) on a grid of ``cell`` m.

    The footprints ``(r cos az, r sin az)`` in the base frame on the grid, a 3x3 closing,
    8-connected components; returns the labels and their count.
    """
    # i = floor(r cos(az) / cell), j = floor(r sin(az) / cell)
    gi = np.floor(rr * np.cos(az) / cell).astype(np.intp)
    gj = np.floor(rr * np.sin(az) / cell).astype(np.intp)
    gi -= gi.min() - 1
    gj -= gj.min() - 1
    grid = np.zeros((int(gi.max()) + 2, int(gj.max()) + 2), np.uint8)
    grid[gi, gj] = 1
    n, labels = cv2.connectedComponents(
        cv2.morphologyEx(grid, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)), connectivity=8
    )
    return np.asarray(labels, np.intp)[gi, gj], int(n)


def blob_slopes(
    band_img: BoolArray, r_img: FloatArray, z_img: FloatArray, azimuth: FloatArray, cell: float
) -> FloatArray:
    """Per band reading, ``std(z) / std(r)`` over its footprint-grid blob (:func:`blob_widths` with ``cell``).

    A table top or shelf board seen from above reads one height over a span of footprint
    ranges (ratio near 0); a vertical face (the end wall of a drive, read a few cm high, so
    nearer) reads a span of heights at one range (ratio large).

    Parameters
    ----------
    band_img : ndarray of bool, shape (rows, w)
        Band readings.
    r_img, z_img : ndarray, shape (rows, w)
        Footprint range (m) and levelled height (m), read where ``band_img``.
    azimuth : ndarray, shape (rows, w)
        Ray azimuths in the base frame (rad).
    cell : float
        Footprint grid cell (m), > 0.

    Returns
    -------
    ndarray, shape (rows, w)
        The ratio at each band reading (inf for a blob without range spread); 0 elsewhere.
    """
    sz, sr = blob_spreads(band_img, r_img, z_img, azimuth, cell)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(sr > 0, sz / sr, np.inf)
    return np.where(band_img, ratio, 0.0)


def blob_spreads(
    band_img: BoolArray,
    r_img: FloatArray,
    z_img: FloatArray,
    azimuth: FloatArray,
    cell: float,
    measure_img: BoolArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Per band reading, ``(std(z), std(r))`` over its footprint-grid blob (m; 0 elsewhere).

    The blobs are those of ``band_img | measure_img`` on the footprint grid and the spreads are
    measured over the ``measure_img`` readings of each (default: the band readings). A horizontal
    top reads one height (``std(z)`` of a few mm on train 1031's 0.66 m tables with the band planes
    filled, ``band_q_step``); a vertical face reads the heights of all its rows at one range. Measure
    a face over all its in-band readings, not only those the footprint-sigma limit keeps: that limit
    keeps the rows farthest below the camera, a narrow slice of heights (an end wall then looks flat).

    Parameters
    ----------
    band_img : ndarray of bool, shape (rows, w)
        Band readings.
    r_img, z_img : ndarray, shape (rows, w)
        Footprint range (m) and levelled height (m), read where ``band_img`` or ``measure_img``.
    azimuth : ndarray, shape (rows, w)
        Ray azimuths in the base frame (rad).
    cell : float
        Footprint grid cell (m), > 0.
    measure_img : ndarray of bool, shape (rows, w), optional
        The readings the spreads are measured over (default ``band_img``).

    Returns
    -------
    std_z, std_r : ndarray, shape (rows, w)
        At the band readings.
    """
    out_z, out_r = np.zeros(band_img.shape), np.zeros(band_img.shape)
    if not np.any(band_img):
        return out_z, out_r
    meas = band_img if measure_img is None else measure_img
    both = band_img | meas
    vi, ui = np.nonzero(both)
    rr, zz = r_img[vi, ui], z_img[vi, ui]
    lab, n = _grid_labels(rr, azimuth[vi, ui], cell)
    w = meas[vi, ui].astype(np.float64)
    cnt = np.maximum(np.bincount(lab, weights=w, minlength=n), 1.0)

    def std(v: FloatArray) -> FloatArray:
        # std = sqrt(E[v^2] - E[v]^2) per blob, over the measured readings (weight w = 1)
        m = np.bincount(lab, weights=w * v, minlength=n) / cnt
        return np.asarray(np.sqrt(np.maximum(np.bincount(lab, weights=w * v * v, minlength=n) / cnt - m * m, 0.0)))

    on_band = band_img[vi, ui]
    out_z[vi[on_band], ui[on_band]] = std(zz)[lab[on_band]]
    out_r[vi[on_band], ui[on_band]] = std(rr)[lab[on_band]]
    return out_z, out_r


def wide_band_readings(
    accepted: BoolArray,
    is_band: BoolArray,
    z: FloatArray,
    r_fp: FloatArray,
    rays_base: FloatArray,
    *,
    floor_tolerance: float,
    config: SweepSurfacesConfig,
    azimuth: FloatArray | None = None,
    gap_applies: BoolArray | None = None,
    flat_measure: BoolArray | None = None,
    near_camera: BoolArray | None = None,
) -> BoolArray:
    """The band readings of blobs at least ``min_band_width`` wide with free floor seen beneath them.

    Two blob tests (:func:`blob_widths`), each off at 0:

    - width: a stool's seat (0.30-0.36 m square) or one chair's seat and back (0.38-0.46 m)
      are obstacles the 2D LIDAR sees on their own legs; a table (0.6 m and wider) and a wall
      shelf (0.8 m and longer) are wider across the view from any side but the shortest.
      Readings of blobs narrower than ``min_band_width`` are no overhang evidence.
    - floor beneath: at least ``floor_below_share`` of the blob's readings have a floor reading
      below them in their image column (:func:`next_floor_range`). A wall filling the bottom of
      the view (a 1 m camera sees no floor nearer than 2.1 m) has none; a table top has the
      floor beneath it below its front edge, a wall shelf the wall's foot wherever that is in
      view (the per-reading test, ``floor_below``, loses a shelf's readings near the camera).
      Two conditions on that floor reading, each off by default: with ``floor_below_occluded``
      no low reading of a face may stand in front of it
      (:func:`~monohazard.cues.sweep_faces.occluded_floor`), and with ``floor_below_gap`` each
      of the readings ``gap_applies`` names needs a floor reading of its own below it, at least
      that far beyond its footprint (``r_below >= r_fp + floor_below_gap``; per reading, not
      only a blob share: they would ride along in a blob the others pass), and one without it
      counts against its blob's share. An end wall 1.5-2 m ahead has its
      foot read as floor 0.4-0.5 m beyond its band readings, with its lower part read at
      0.1-0.3 m in front of that "floor"; a table top has the floor it hides 0.7-2.5 m beyond
      (BENCHMARKS.md "Overhang, session 6").

    Parameters
    ----------
    accepted : ndarray of bool, shape (rows, w)
        The region pixels the readings come from, in row-major order.
    is_band : ndarray of bool, shape (N,)
        Band readings (:func:`overhang_readings`), N = ``accepted.sum()``.
    z, r_fp : ndarray, shape (N,)
        Levelled heights (m) and footprint ranges (m).
    rays_base : ndarray, shape (rows, w, 3)
        Each region pixel's ray in the base frame.
    azimuth : ndarray, shape (rows, w), optional
        ``atan2(D_y, D_x)`` of ``rays_base`` (rad) when the caller has it (the same values).
    gap_applies : ndarray of bool, shape (N,), optional
        The band readings ``floor_below_gap`` applies to (default: all). The sweep passes the
        readings whose footprint sigma exceeds ``max_footprint_sigma``, the ones only the relaxed
        ``band_footprint_sigma`` admits.
    flat_measure : ndarray of bool, shape (N,), optional
        The readings over which ``flat_blob_spread`` measures a blob's height spread
        (:func:`blob_spreads`; default: the band readings). The sweep passes every reading in the
        band within range, whatever its footprint sigma.

    near_camera : ndarray of bool, shape (N,), optional
        The band readings whose footprint lies within ``near_camera_clearance`` of the camera's
        height (the sweep passes them when the option is on; default: none).

    With ``near_camera_clearance`` a near-camera band reading also counts as floor seen beneath
    (for its blob's share and for ``floor_below_gap``) when a low reading (levelled height in
    ``[-floor_tolerance, min_height)``) at or below it in its image column has a footprint at
    least ``under_gap`` beyond its own: the view under a top's front edge. A top ``c - h`` under
    the camera hides the floor out to ``r c / (c - h)`` (beyond the view for a top 0.15 m under a
    0.81 m camera), but the rows under its front edge see past it (the floor or the walls behind
    the table, low); nothing in the image below a wall is farther than the wall.

    With ``flat_blob_spread`` a blob whose heights spread by at most that (std, m) is a horizontal
    surface and needs no floor seen beneath: a top a little under the camera hides the floor out
    to ``r c / (c - h)``, beyond the view (train 1031: 0.66 m tops under a 0.81 m camera, 5.4 times
    the top's range).

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    if (config.min_band_width <= 0 and config.floor_below_share <= 0 and config.max_blob_slope <= 0) or not np.any(
        is_band
    ):
        return is_band
    # scatters / gathers by flat index (the same pixels, row-major, as boolean-mask indexing; several times faster)
    at = np.flatnonzero(accepted)
    band_img = np.zeros(accepted.shape, bool)
    band_img.reshape(-1)[at] = is_band
    r_img = np.zeros(accepted.shape)
    r_img.reshape(-1)[at] = np.nan_to_num(r_fp, nan=0.0)
    floor_img = np.zeros(accepted.shape, bool)
    with np.errstate(invalid="ignore"):
        floor_img.reshape(-1)[at] = np.abs(z) <= floor_tolerance
    if config.floor_below_occluded:
        # a wall's foot read as floor beyond it is not the floor seen beneath a top
        z_occ = np.full(accepted.shape, np.nan)
        z_occ.reshape(-1)[at] = z
        floor_img &= ~occluded_floor(
            z_occ,
            np.where(accepted, r_img, np.nan),
            floor_tolerance=floor_tolerance,
            max_height=config.min_height,
            columns=config.occluder_columns,
            margin=config.occluder_margin,
        )
    strict = np.zeros(accepted.shape, bool)
    if config.floor_below_gap > 0:
        r_below = next_floor_range(floor_img, np.where(floor_img, r_img, np.nan))
        beneath = np.isfinite(r_below)
        # the strict readings: each needs its own floor beneath, r_below >= r_fp + floor_below_gap (the floor
        # seen under a surface, not a face's foot read as floor just beyond it)
        strict.reshape(-1)[at] = True if gap_applies is None else gap_applies
        with np.errstate(invalid="ignore"):
            far = r_below >= r_img + config.floor_below_gap
        # a strict reading without it counts against its blob's share (a face's readings dilute the blob of a top
        # they join) and is dropped itself
        beneath &= ~strict | far
    else:
        # a floor reading at or below in the column (what np.isfinite(next_floor_range(...)) says, r_img being
        # finite): the row is at most the column's last floor row
        rows_idx = np.arange(accepted.shape[0])[:, None]
        last_floor = np.where(floor_img, rows_idx, -1).max(axis=0)
        beneath = rows_idx <= last_floor[None, :]
    if azimuth is None:
        azimuth = np.arctan2(rays_base[..., 1], rays_base[..., 0])
    if near_camera is not None and config.near_camera_clearance > 0:
        # the view under a top's front edge: a low reading below the reading in its column, under_gap beyond it,
        # r_under(v, u) = max{r_fp(v', u) : v' >= v, -floor_tolerance <= z(v', u) < min_height}
        z_all = np.full(accepted.shape, np.nan)
        z_all.reshape(-1)[at] = z
        with np.errstate(invalid="ignore"):
            low = accepted & (z_all >= -floor_tolerance) & (z_all < config.min_height) & (r_img > 0)
        r_low = np.where(low, r_img, -np.inf)
        r_under = np.maximum.accumulate(r_low[::-1], axis=0)[::-1]
        near_img = np.zeros(accepted.shape, bool)
        near_img.reshape(-1)[at] = near_camera
        beneath = beneath | (near_img & band_img & (r_under >= r_img + config.under_gap))
    width, share = blob_widths(
        band_img, r_img, azimuth, config.band_close_px, config.band_slab, beneath, config.band_blob_cell
    )
    floor_ok = (share >= config.floor_below_share) & (~strict | beneath)
    if config.flat_blob_spread > 0:
        # a horizontal surface (one height over its blob) needs no floor seen beneath: a top a little under the
        # camera hides the floor out to r c / (c - h), beyond the view (train 1031: 0.66 m tops, 0.81 m camera)
        z_img = np.zeros(accepted.shape)
        z_img[accepted] = np.nan_to_num(z)
        meas_img = None
        if flat_measure is not None:
            meas_img = np.zeros(accepted.shape, bool)
            meas_img[accepted] = flat_measure
        sz, _ = blob_spreads(band_img, r_img, z_img, azimuth, config.band_blob_cell, meas_img)
        floor_ok |= band_img & (sz <= config.flat_blob_spread)
    keep = (width >= config.min_band_width) & floor_ok
    if config.max_blob_slope > 0:
        # a vertical face's blob: its heights spread more than its ranges
        z_img = np.zeros(accepted.shape)
        z_img.reshape(-1)[at] = np.nan_to_num(z)
        keep &= blob_slopes(band_img, r_img, z_img, azimuth, config.band_blob_cell) <= config.max_blob_slope
    return np.asarray(is_band & np.take(keep, at), bool)


class SlopeTest:
    """The slope test of the sweep's readings, with a per-cell memory of the support heights seen.

    Call :meth:`without_ramps` once per sweep; :meth:`reset` forgets the memory (a
    :class:`~monohazard.cues.depth_surfaces.SupportMemory`, moved with the grid window).
    """

    def __init__(self, config: SweepSurfacesConfig) -> None:
        self.config = config
        self.memory = SupportMemory()

    def reset(self) -> None:
        self.memory = SupportMemory()

    def without_ramps(
        self,
        height: FloatArray,
        height_base: FloatArray,
        rays_base: FloatArray,
        cam_origin: FloatArray,
        window: GridWindow,
        odom_T_base: FloatArray,
        *,
        floor_tolerance: float,
        rays_h: FloatArray | None = None,
        footprints: FloatArray | None = None,
    ) -> FloatArray:
        """The sweep's levelled heights without the readings of ramps continuous with the floor.

        Parameters
        ----------
        height : ndarray, shape (rows, w)
            Levelled heights (m) of the work region; NaN where not accepted.
        height_base : ndarray, shape (rows, w)
            The same readings' base-frame heights before levelling (m): their footprints.
        rays_base : ndarray, shape (rows, w, 3)
            Each region pixel's ray in the base frame.
        cam_origin : ndarray, shape (3,)
            Camera centre in base (m).
        window : GridWindow
            The grid window (cells of the memory).
        odom_T_base : ndarray, shape (4, 4)
        rays_h : ndarray, shape (rows, w), optional
            ``|D_xy|`` of ``rays_base`` when the caller has it (the same values).
        footprints : ndarray, shape (rows, w), optional
            :func:`footprint_range` of ``height_base`` (m) when the caller has it.

        Returns
        -------
        ndarray, shape (rows, w)
            Heights (m); support readings (:func:`slope_support`) off the floor tolerance at 0 (or NaN,
            ``ramp_as_floor`` false).
        """
        cfg = self.config
        if cfg.max_slope_deg <= 0:
            return height
        Dh = rays_h if rays_h is not None else np.hypot(rays_base[..., 0], rays_base[..., 1])
        o = np.asarray(cam_origin, np.float64)
        rng = footprints if footprints is not None else footprint_range(height_base, rays_base[..., 2], Dh, float(o[2]))
        with np.errstate(invalid="ignore"):
            dh = np.abs(height)
            # the readings that can be ramp (off the floor, within max_ramp_height): the memory's only users
            cand = np.isfinite(rng) & (dh > floor_tolerance) & (dh <= cfg.max_ramp_height)
        # footprint of each candidate in base: o_xy + s D_xy with s = r / |D_xy|
        # gathers / scatters by flat index: the same elements, row-major, as [cand] (several times faster)
        ci = np.flatnonzero(cand)
        D_c = np.take(rays_base.reshape(-1, 3), ci, axis=0)
        s = np.take(rng, ci) / np.maximum(np.take(Dh, ci), 1e-9)
        xy = np.column_stack([o[0] + s * D_c[:, 0], o[1] + s * D_c[:, 1]])
        flat, h_mem = self.memory.lookup(window, odom_T_base, xy)
        remembered = np.full(height.shape, np.nan)
        remembered.reshape(-1)[ci] = h_mem
        support = slope_support(height, rng, floor_tolerance=floor_tolerance, config=cfg, remembered=remembered)
        keep = np.take(support, ci)
        self.memory.store(flat[keep], np.take(height, ci)[keep])
        return ramp_readings(height, support, floor_tolerance, cfg.ramp_as_floor)


def seen_through(
    band: HeightFilter,
    window: GridWindow,
    odom_T_base: FloatArray,
    base_T_cam: FloatArray,
    camera: PinholeCamera,
    row0: int,
    r_img: FloatArray,
    sig_r_img: FloatArray,
    *,
    max_range: float,
    margin: float,
) -> NDArray[np.intp]:
    """Band cells whose surface the current frame sees through (free-space carving).

    The band filter's estimate of a cell says "a surface at height mu over this cell". The
    current camera's ray through that point ``(x, y, mu)`` (projected into the work image, row
    ``v >= row0``) meets the surface itself if it is there; if instead that pixel's reading lies
    farther than the cell, ``r_pix > r_cell + margin + 2 sigma_r``, the ray passed through the
    point: the estimate is wrong (a far floor read high, a footprint thrown past an obstacle's
    edge). A real table top is seen as itself along every ray through it.

    Parameters
    ----------
    band : HeightFilter
        The band filter, aligned with ``window``.
    r_img, sig_r_img : ndarray, shape (rows, w)
        The frame's reading per region pixel: footprint range (m) and its std (m); NaN where none.
    camera : PinholeCamera
        Work-image intrinsics.

    Returns
    -------
    ndarray of int
        Flat indices of the cells seen through (unique).
    """
    mu = band.mu.reshape(-1)
    cells = np.flatnonzero(np.isfinite(mu))
    if cells.size == 0:
        return cells
    xs, ys = window.centers()
    X = np.column_stack([xs.reshape(-1)[cells], ys.reshape(-1)[cells]])
    base_T_odom = invert(odom_T_base)
    xb = base_T_odom[0, 0] * X[:, 0] + base_T_odom[0, 1] * X[:, 1] + base_T_odom[0, 3]
    yb = base_T_odom[1, 0] * X[:, 0] + base_T_odom[1, 1] * X[:, 1] + base_T_odom[1, 3]
    o = base_T_cam[:3, 3]
    r_cell = np.hypot(xb - o[0], yb - o[1])
    near = r_cell <= max_range
    cells, xb, yb, r_cell = cells[near], xb[near], yb[near], r_cell[near]
    # point in the camera: cam_T_base (x_b, y_b, mu); pixel u = fx X / Z + cx, v = fy Y / Z + cy
    cam_T_base = invert(base_T_cam)
    P = np.column_stack([xb, yb, mu[cells].astype(np.float64)]) @ cam_T_base[:3, :3].T + cam_T_base[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = np.rint(camera.fx * P[:, 0] / P[:, 2] + camera.cx)
        v = np.rint(camera.fy * P[:, 1] / P[:, 2] + camera.cy)
    n_rows, w = r_img.shape
    inside = (P[:, 2] > 0.1) & (u >= 0) & (u < w) & (v >= row0) & (v < row0 + n_rows)
    cells, r_cell = cells[inside], r_cell[inside]
    vi, ui = v[inside].astype(np.intp) - row0, u[inside].astype(np.intp)
    r_pix, s_pix = r_img[vi, ui], sig_r_img[vi, ui]
    with np.errstate(invalid="ignore"):
        through = r_pix > r_cell + margin + 2.0 * s_pix
    # cells came from flatnonzero and were only masked since: already ascending and unique
    return np.asarray(cells[through], dtype=np.intp)


def forget(band: HeightFilter, cells: NDArray[np.intp]) -> None:
    """Empty the estimates of ``cells`` (flat indices) of a height filter."""
    band.mu.reshape(-1)[cells] = np.nan
    band.var.reshape(-1)[cells] = np.nan
    band.n.reshape(-1)[cells] = 0


def carve_band(
    band: HeightFilter,
    window: GridWindow,
    odom_T_base: FloatArray,
    base_T_cam: FloatArray,
    camera: PinholeCamera,
    accepted: BoolArray,
    r_fp: FloatArray,
    sig_r: FloatArray,
    row0: int,
    *,
    max_range: float,
    config: SweepSurfacesConfig,
) -> NDArray[np.intp]:
    """Empty the band cells this frame sees through (:func:`seen_through`); returns their flat indices.

    ``accepted`` (rows, w) marks the region pixels whose footprint ranges ``r_fp`` and stds
    ``sig_r`` (N,) are given, in row-major order.
    """
    if not config.carve:
        return np.zeros(0, np.intp)
    r_img = np.full(accepted.shape, np.nan)
    s_img = np.full(accepted.shape, np.nan)
    at = np.flatnonzero(accepted)  # flat-index scatters: the same pixels as r_img[accepted] = r_fp, faster
    r_img.reshape(-1)[at] = r_fp
    s_img.reshape(-1)[at] = sig_r
    cells = seen_through(
        band,
        window,
        odom_T_base,
        base_T_cam,
        camera,
        row0,
        r_img,
        s_img,
        max_range=max_range,
        margin=config.carve_margin,
    )
    forget(band, cells)
    return cells
