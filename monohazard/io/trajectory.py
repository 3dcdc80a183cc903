"""TUM trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from monohazard.errors import GeometryError, InputError
from monohazard.geometry.transforms import from_tum, interpolate, to_tum

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Trajectory:
    """Timed poses ``A_T_B`` (e.g. ``world_T_cam``), stamps strictly increasing.

    Attributes
    ----------
    stamps : ndarray, shape (N,)
        Seconds.
    poses : ndarray, shape (N, 4, 4)
    max_gap : float
        Largest gap (s) across which :meth:`at` interpolates; beyond it there is no pose.
    rejected : tuple of str
        ``"line N: reason"`` of every row the loader refused (non-finite values, a zero or
        non-unit quaternion, a duplicated stamp).
    """

    stamps: NDArray[np.float64]
    poses: NDArray[np.float64]
    max_gap: float = 0.5
    rejected: tuple[str, ...] = ()

    def at(self, query: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Interpolated poses (M, 4, 4) at ``query`` stamps and a mask of valid ones.

        A query is valid when it lies inside the trajectory's time span and the two
        neighbouring samples are at most ``max_gap`` apart (or it hits a sample exactly).
        Invalid entries are NaN.
        """
        q = np.atleast_1d(np.asarray(query, dtype=np.float64))
        out = np.full((q.shape[0], 4, 4), np.nan)
        t = self.stamps
        if t.shape[0] == 0:
            return out, np.zeros(q.shape[0], bool)
        if t.shape[0] == 1:
            ok = np.abs(q - t[0]) < 1e-6
            out[ok] = self.poses[0]
            return out, ok
        inside = (q >= t[0]) & (q <= t[-1])
        k = np.clip(np.searchsorted(t, q), 1, t.shape[0] - 1)
        gap = t[k] - t[k - 1]
        exact = np.isclose(q, t[k]) | np.isclose(q, t[k - 1])
        ok = inside & ((gap <= self.max_gap) | exact)
        if np.any(ok):
            out[ok] = interpolate(t, self.poses, q[ok])
        return out, ok


#: A quaternion whose norm differs from 1 by more than this is refused (not renormalised):
#: rounding to 4 decimals gives ~1e-4; a larger error means a corrupt row.
QUATERNION_NORM_TOLERANCE = 0.01


def load_tum_trajectory(path: str | Path, max_gap: float = 0.5) -> Trajectory:
    """Read a TUM trajectory; out-of-order rows are sorted, duplicate stamps keep the first.

    Rows with NaN / inf values or a quaternion that is zero or not of unit norm (beyond
    :data:`QUATERNION_NORM_TOLERANCE`) are refused one by one, logged at WARNING and listed in
    ``Trajectory.rejected``: a frame near a refused row is interpolated from its neighbours
    when they are within ``max_gap``, otherwise it has no pose (the odometry says so).

    Raises
    ------
    InputError
        Naming the file and line of a row that is not 8 numbers, or when no row is usable.
    """
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except OSError as exc:
        raise InputError(p, f"cannot read trajectory: {exc.strerror}") from exc
    stamps: list[float] = []
    poses: list[NDArray[np.float64]] = []
    rejected: list[str] = []
    lines_kept: list[int] = []
    for n, line in enumerate(lines, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise InputError(p, f"line {n}: expected 8 values 'timestamp tx ty tz qx qy qz qw', got {len(parts)}")
        try:
            vals = [float(x) for x in parts]
        except ValueError as exc:
            raise InputError(p, f"line {n}: not a number ({exc})") from exc
        if not all(np.isfinite(vals)):
            rejected.append(f"line {n}: NaN or inf in pose")
            continue
        qnorm = float(np.linalg.norm(vals[4:8]))
        if abs(qnorm - 1.0) > QUATERNION_NORM_TOLERANCE:
            rejected.append(f"line {n}: quaternion norm {qnorm:.4g} is not 1")
            continue
        try:
            poses.append(from_tum(*vals[1:]))
        except GeometryError as exc:
            rejected.append(f"line {n}: {exc}")
            continue
        stamps.append(vals[0])
        lines_kept.append(n)
    if not stamps:
        raise InputError(p, "no usable poses in trajectory file" + (f" ({rejected[0]})" if rejected else ""))
    t = np.asarray(stamps)
    order = np.argsort(t, kind="stable")
    t = t[order]
    P = np.asarray(poses)[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    rejected += [f"line {lines_kept[i]}: duplicated stamp {t[k]:.6f}" for k, i in enumerate(order) if not keep[k]]
    if rejected:
        log.warning("%s: %d pose row(s) refused: %s", p, len(rejected), "; ".join(rejected[:5]))
    return Trajectory(stamps=t[keep], poses=P[keep], max_gap=max_gap, rejected=tuple(rejected))


def write_tum_trajectory(path: str | Path, stamps: ArrayLike, poses: ArrayLike) -> None:
    """Write poses (N, 4, 4) at stamps (N,) as a TUM trajectory file."""
    t = np.asarray(stamps, dtype=np.float64)
    P = np.asarray(poses, dtype=np.float64)
    with Path(path).open("w") as fh:
        fh.write("# timestamp tx ty tz qx qy qz qw\n")
        for s, T in zip(t, P, strict=True):
            fh.write(f"{s:.6f} " + " ".join(f"{v:.9f}" for v in to_tum(T)) + "\n")
