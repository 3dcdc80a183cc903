"""A fallback chain of motion sources that keeps one consistent odom frame."""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray

from monohazard.camera import Mounting, PinholeCamera
from monohazard.frame import Frame
from odometry.base import MotionEstimate, OdometrySource
from odometry.config import OdometryConfig
from odometry.errors import OdometryError
from odometry.external import ExternalPoses, ExternalPosesConfig

log = logging.getLogger(__name__)


class OdometryChain:
    """Tries the sources in order each frame and integrates the relative motion.

    The chain, not the sources, owns ``odom_T_base``: it composes each frame's
    ``prev_T_curr`` so the odom frame stays the same when the chain falls back from one
    source to another. When every source fails, :meth:`update` returns None and the
    pose is held (the grids do not move, motion cues give no evidence).
    """

    def __init__(self, sources: list[OdometrySource]) -> None:
        if not sources:
            raise ValueError("OdometryChain: expected at least one source")
        self.sources = sources
        self.failures: dict[str, int] = {s.name: 0 for s in sources}
        self.reset()

    def reset(self) -> None:
        self.odom_T_base: NDArray[np.float64] = np.eye(4)
        self._started = False
        for s in self.sources:
            s.reset()

    def update(self, frame: Frame) -> MotionEstimate | None:
        errors = []
        for src in self.sources:
            try:
                est = src.update(frame)
            except OdometryError as exc:
                self.failures[src.name] = self.failures.get(src.name, 0) + 1
                errors.append(str(exc))
                continue
            if not self._started:
                self._started = True
                self.odom_T_base = np.eye(4)
                prev_T_curr = np.eye(4)
            else:
                prev_T_curr = est.prev_T_curr
                self.odom_T_base = self.odom_T_base @ prev_T_curr
            return MotionEstimate(
                odom_T_base=self.odom_T_base.copy(),
                prev_T_curr=prev_T_curr,
                covariance=est.covariance,
                source=est.source,
                metric=est.metric,
                image_T_previmage=est.image_T_previmage,
                valid=est.valid,
                info=est.info,
            )
        log.debug("frame %d: no motion source succeeded: %s", frame.index, "; ".join(errors))
        return None


def build_odometry(config: OdometryConfig, camera: PinholeCamera, mounting: Mounting) -> OdometryChain:
    """Instantiate the configured sources (in fallback order)."""
    sources: list[OdometrySource] = []
    for sc in config.sources:
        if isinstance(sc, ExternalPosesConfig):
            sources.append(ExternalPoses(sc, mounting))
        else:  # pragma: no cover - the discriminated union makes this unreachable
            raise TypeError(f"no motion source for config {type(sc).__name__}")
    return OdometryChain(sources)
