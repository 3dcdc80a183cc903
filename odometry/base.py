"""The contract every motion source fulfils.

A source sees each frame once, in order, and returns a :class:`MotionEstimate`: the robot
base's pose in the ``odom`` frame (the base frame at the first processed frame), the motion
since the previous frame, and its uncertainty. The grids move with ``odom_T_base``; the
motion cues use ``prev_T_curr`` (base frame of the previous frame <- current base frame).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from monohazard.frame import Frame

FloatArray = NDArray[np.float64]


#: ``MotionEstimate.info`` key: 1.0 when the pose was measured directly against an earlier vouched frame (the
#: visual odometry's anchor, :mod:`monohazard.odometry.anchor`), so frames refused since that frame do not enter
#: its relative pose to the vouched frames before them (the pipeline then does not pass their covariance on)
INFO_ANCHORED = "anchored"


@dataclass(frozen=True)
class MotionEstimate:
    """Motion of the robot base at one frame.

    Attributes
    ----------
    odom_T_base : ndarray, shape (4, 4)
        Pose of the current base frame in the odom frame.
    prev_T_curr : ndarray, shape (4, 4)
        ``prevbase_T_base``: the current base frame expressed in the previous frame's base.
        Identity at the first frame.
    covariance : ndarray, shape (6, 6)
        Covariance of ``prev_T_curr`` in the current base frame, ROS ordering
        (x, y, z, rot_x, rot_y, rot_z), units m^2 and rad^2.
    source : str
        Name of the source that produced it (``"slam"``, ``"sift"``, ``"vo"``...).
    metric : bool
        False when the translation scale is unknown (then motion cues give no evidence).
    image_T_previmage : ndarray, shape (3, 3), optional
        Image similarity transform mapping previous-frame pixels to current-frame pixels,
        when the source computes one (the paper's SIFT transform); it warps the paper's
        image-space grid.
    valid : bool
        False when the source has no trustworthy motion for this frame (the estimate is then a
        prediction, or a placeholder); ``reason`` says why.
    info : dict of str to float
        Diagnostics (match counts, residuals...).
    prev_index : int
        Index of the frame ``prev_T_curr`` is relative to: the last frame this source
        processed, which is not the previous frame of the sequence when the source was
        skipped (a fallback chain did not call it) or failed in between. -1 = unknown
        (taken as the last frame on which the source returned an estimate). Equal to the
        current frame's index when the source (re)started on this frame and has no motion.
    reason : str
        Why the estimate is not valid, or not metric (empty otherwise), e.g. ``"no floor in
        view: ..."`` or ``"3 floor inliers within 0.5 px, need 8"``; for logs and run reports.
    base_T_reposed : ndarray, shape (4, 4), optional
        A re-posing of the history: the source re-estimated its absolute attitude on this frame
        (the visual odometry's measured anchor pitch) and says that every pose it reported for
        an *earlier* frame now reads ``odom_T_base @ base_T_reposed`` (one constant correction,
        applied on the right: in each earlier base frame). ``odom_T_base`` of this estimate is
        already corrected, and ``prev_T_curr`` is relative to the previous frame's re-posed pose.
        Every stage that holds poses of earlier frames (the odometry chain's history, the
        sweep's keyframes and floor plane, the pipeline's last evidence pose) applies it, so
        relative poses across the correction do not jump (:func:`repose`). None: no correction.
    """

    odom_T_base: FloatArray
    prev_T_curr: FloatArray
    covariance: FloatArray
    source: str
    metric: bool = True
    image_T_previmage: FloatArray | None = None
    valid: bool = True
    info: dict[str, float] = field(default_factory=dict)
    prev_index: int = -1
    reason: str = ""
    base_T_reposed: FloatArray | None = None


def repose(odom_T_base: FloatArray, base_T_reposed: FloatArray | None) -> FloatArray:
    """An earlier frame's pose (4, 4) after a history re-posing (:attr:`MotionEstimate.base_T_reposed`).

    ``odom_T_reposed = odom_T_base @ base_T_reposed``; a copy of ``odom_T_base`` when there is no correction.
    Relative poses between two re-posed frames are the old ones conjugated by the correction,
    ``(P_a C)^-1 (P_b C) = C^-1 (P_a^-1 P_b) C``: their relative rotation angle is unchanged.
    """
    P = np.asarray(odom_T_base, np.float64)
    if base_T_reposed is None:
        return P.copy()
    return np.asarray(P @ np.asarray(base_T_reposed, np.float64), np.float64)


@runtime_checkable
class OdometrySource(Protocol):
    """A motion source. Implementations live in this package and are chosen by config."""

    name: str

    def update(self, frame: Frame) -> MotionEstimate:
        """Consume the next frame and return the motion estimate at its time.

        Raises
        ------
        monohazard.odometry.errors.OdometryError
            When the source cannot give any estimate (e.g. no pose for this stamp and no
            fallback); the pipeline then tries the next source of the fallback chain.
        """
        ...

    def reset(self) -> None:
        """Forget all state (start a new sequence)."""
        ...


def identity_motion(source: str) -> MotionEstimate:
    """The estimate at the first frame: base frame == odom frame, no motion."""
    return MotionEstimate(odom_T_base=np.eye(4), prev_T_curr=np.eye(4), covariance=np.zeros((6, 6)), source=source)
