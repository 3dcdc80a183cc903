"""Shared KLT feature tracker for the motion cues.

Pyramidal Lucas-Kanade with a forward-backward check on a downsized grey image, Shi-Tomasi
re-detection bucketed on a grid; positions in full-resolution pixels with a per-track history.

The pipeline owns the trackers (:class:`monohazard.cues.products.ProductBuilder`: one per distinct
:class:`TrackerConfig` the enabled cues request); cues read the frame's :class:`TrackSet`
from ``ctx.products.tracks(config)``.

The method, its equations and its measured behaviour: docs/CUES.md (``tracking``).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict, Field, model_validator

from monohazard.flow import track_lk
from monohazard.frame import Frame

FloatArray = NDArray[np.float64]

_tracker_serial = itertools.count(1)


#: Default share of tracks per image sixth, top to bottom: most tracks just below the horizon (the
#: floor 2.5-6 m ahead of a level camera, where drop edges appear), few on the ceiling and upper
#: walls. Tuned on the rendered benchmark scenes.
DEFAULT_ROW_PROFILE = (0.3, 0.6, 1.4, 1.8, 1.3, 0.6)


class TrackerConfig(BaseModel):
    """Parameters of :class:`FeatureTracker` (pixel sizes refer to the downsized image)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    scale: float = Field(default=0.5, gt=0.05, le=1.0, description="image downsizing factor before tracking")
    max_tracks: int = Field(default=500, ge=8, le=5000, description="target number of tracks")
    redetect_fraction: float = Field(default=0.85, gt=0, le=1, description="re-detect below this share of max_tracks")
    grid_cols: int = Field(default=8, ge=1, le=64, description="bucketing grid columns")
    grid_rows: int = Field(default=6, ge=1, le=64, description="bucketing grid rows")
    quality_level: float = Field(default=0.005, gt=0, lt=1, description="Shi-Tomasi quality level")
    min_distance: float = Field(default=6.0, gt=0, description="minimum corner spacing (small px)")
    block_size: int = Field(default=5, ge=3, le=31, description="Shi-Tomasi block size (small px)")
    win_size: int = Field(default=15, ge=5, le=61, description="LK window side (small px)")
    max_level: int = Field(default=2, ge=0, le=6, description="LK pyramid levels above the base")
    fb_threshold: float = Field(default=0.7, gt=0, description="forward-backward error limit (small px)")
    border: int = Field(default=4, ge=0, description="drop tracks closer than this to the border (small px)")
    history: int = Field(default=10, ge=2, le=64, description="positions kept per track (frames)")
    row_weights: tuple[float, ...] | None = Field(
        default=None,
        description="relative share of tracks per bucketing row, top to bottom (grid_rows values; "
        "None = DEFAULT_ROW_PROFILE resampled to grid_rows)",
    )

    @model_validator(mode="after")
    def _check(self) -> TrackerConfig:
        w = self.row_weights
        if w is not None:
            if len(w) != self.grid_rows:
                raise ValueError(f"row_weights needs grid_rows = {self.grid_rows} values, got {len(w)}")
            if min(w) < 0 or sum(w) <= 0:
                raise ValueError("row_weights must be >= 0 with a positive sum")
        return self


@dataclass(frozen=True)
class TrackSet:
    """The tracks at one frame.

    Attributes
    ----------
    frame_index : int
        ``Frame.index`` of the frame they belong to.
    source : int
        Serial number of the tracker that produced them (ids are only unique per source).
    ids : ndarray of int64, shape (N,)
        Track identities (increasing with creation time).
    uv : ndarray, shape (N, 2)
        Current full-resolution pixel positions (u right, v down).
    ages : ndarray of int64, shape (N,)
        Frames since the track was created (0 = detected in this frame).
    history : ndarray, shape (N, K, 2)
        ``history[:, j]`` = position j frames ago (full-res px), NaN where not tracked.
    """

    frame_index: int
    source: int
    ids: NDArray[np.int64]
    uv: FloatArray
    ages: NDArray[np.int64]
    history: FloatArray

    def __len__(self) -> int:
        return int(self.ids.shape[0])


class FeatureTracker:
    """KLT tracker with forward-backward check and grid-bucketed re-detection."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.serial = next(_tracker_serial)
        self._next_id = 0  # never reset: ids stay unique over restarts
        self.reset()

    def reset(self) -> None:
        """Drop every track."""
        K = self.config.history
        self._prev_small: NDArray[np.uint8] | None = None
        self._prev_index: int | None = None
        self._pts = np.zeros((0, 2), np.float32)  # small-image px
        self._ids = np.zeros(0, np.int64)
        self._ages = np.zeros(0, np.int64)
        self._hist = np.zeros((0, K, 2))

    def update(self, frame: Frame, small: NDArray[np.uint8] | None = None) -> TrackSet:
        """Track into ``frame`` (frames must come in order; a gap in ``index`` restarts).

        ``small``: the grey image already downsized to the tracker's size (the pipeline's shared
        image, :class:`monohazard.cues.products.GrayImageRequest`); computed here when None.
        """
        c = self.config
        gray = frame.gray
        h, w = gray.shape[:2]
        sw, sh = max(8, round(w * c.scale)), max(8, round(h * c.scale))
        if small is None:
            small = np.asarray(cv2.resize(gray, (sw, sh), interpolation=cv2.INTER_AREA), np.uint8)
        elif small.shape[:2] != (sh, sw):
            raise ValueError(f"tracker: expected a {sw}x{sh} image, got {small.shape[1]}x{small.shape[0]}")
        sx, sy = w / sw, h / sh
        if self._prev_index is None or frame.index != self._prev_index + 1 or self._prev_small is None:
            self.reset()
        elif len(self._pts) > 0:
            self._track(self._prev_small, small, sw, sh)
        # shift history: slot 0 becomes the current position
        self._hist = np.roll(self._hist, 1, axis=1)
        full = np.column_stack([(self._pts[:, 0] + 0.5) * sx - 0.5, (self._pts[:, 1] + 0.5) * sy - 0.5])
        if len(full):
            self._hist[:, 0] = full
        self._ages = self._ages + 1
        if len(self._pts) < c.redetect_fraction * c.max_tracks:
            self._detect(small, sw, sh, sx, sy)
        self._prev_small = small
        self._prev_index = frame.index
        uv = self._hist[:, 0].copy()
        return TrackSet(
            frame_index=frame.index,
            source=self.serial,
            ids=self._ids.copy(),
            uv=uv,
            ages=self._ages.copy(),
            history=self._hist.copy(),
        )

    def _track(self, prev_small: NDArray[np.uint8], small: NDArray[np.uint8], sw: int, sh: int) -> None:
        c = self.config
        p1f, ok = track_lk(
            prev_small, small, self._pts, win_size=c.win_size, max_level=c.max_level, fb_max_error=c.fb_threshold
        )
        b = c.border
        keep = ok & (p1f[:, 0] >= b) & (p1f[:, 1] >= b) & (p1f[:, 0] <= sw - 1 - b) & (p1f[:, 1] <= sh - 1 - b)
        self._pts = p1f[keep].astype(np.float32)
        self._ids = self._ids[keep]
        self._ages = self._ages[keep]
        self._hist = self._hist[keep]

    def _detect(self, small: NDArray[np.uint8], sw: int, sh: int, sx: float, sy: float) -> None:
        c = self.config
        need = c.max_tracks - len(self._pts)
        if need <= 0:
            return
        mask = np.full((sh, sw), 255, np.uint8)
        b = max(c.border, 1)
        mask[:b] = 0
        mask[-b:] = 0
        mask[:, :b] = 0
        mask[:, -b:] = 0
        r = max(1, round(c.min_distance))
        for x, y in self._pts:
            cv2.circle(mask, (round(float(x)), round(float(y))), r, 0, -1)
        corners = cv2.goodFeaturesToTrack(
            small,
            maxCorners=min(4 * c.max_tracks, 4000),
            qualityLevel=c.quality_level,
            minDistance=c.min_distance,
            mask=mask,
            blockSize=c.block_size,
        )
        if corners is None:
            return
        cand = corners.reshape(-1, 2).astype(np.float32)  # sorted by corner quality
        ncell = c.grid_cols * c.grid_rows
        # per-cell quota: max_tracks * w_row / (sum(w) * grid_cols), equal rows by default
        if c.row_weights is None:
            prof = np.asarray(DEFAULT_ROW_PROFILE)
            w = np.interp(np.linspace(0, 1, c.grid_rows), np.linspace(0, 1, len(prof)), prof)
        else:
            w = np.asarray(c.row_weights, np.float64)
        quota_row = np.ceil(c.max_tracks * w / (w.sum() * c.grid_cols)).astype(np.intp)
        quota = np.repeat(quota_row, c.grid_cols)

        def cell_of(p: NDArray[np.float32]) -> NDArray[np.intp]:
            gx = np.clip((p[:, 0] * c.grid_cols / sw).astype(np.intp), 0, c.grid_cols - 1)
            gy = np.clip((p[:, 1] * c.grid_rows / sh).astype(np.intp), 0, c.grid_rows - 1)
            return np.asarray(gy * c.grid_cols + gx, np.intp)

        have = np.bincount(cell_of(self._pts), minlength=ncell) if len(self._pts) else np.zeros(ncell, np.intp)
        cc = cell_of(cand)
        # rank of each candidate within its cell, in quality order
        order = np.argsort(cc, kind="stable")
        sorted_cells = cc[order]
        first = np.searchsorted(sorted_cells, sorted_cells, side="left")
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order)) - first
        ok = rank < np.maximum(quota[cc] - have[cc], 0)
        new = cand[ok][:need]
        if len(new) == 0:
            return
        n = len(new)
        K = c.history
        hist = np.full((n, K, 2), np.nan)
        hist[:, 0, 0] = (new[:, 0] + 0.5) * sx - 0.5
        hist[:, 0, 1] = (new[:, 1] + 0.5) * sy - 0.5
        self._pts = np.concatenate([self._pts, new])
        self._ids = np.concatenate([self._ids, np.arange(self._next_id, self._next_id + n, dtype=np.int64)])
        self._next_id += n
        self._ages = np.concatenate([self._ages, np.zeros(n, np.int64)])
        self._hist = np.concatenate([self._hist, hist])
