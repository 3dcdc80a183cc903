"""A running estimate of the VO's absolute camera pitch over several anchor spans.

Within one anchor span the VO measures the camera's pitch *relative* to the anchor's well; the anchor's own
(absolute) pitch is only weakly observable from one span (2-5 mrad per span on train, and the span's fits share the
anchor's corners, so their information does not add up). :func:`monohazard.odometry.floor_motion.refine_previous_pitch`
measures, for each anchored fit ``i``, the anchor's pitch offset ``d_i = p_anchor,i - p_anchor`` (rad) with a sigma
``s_i``. Applied whole at each renewal (``anchor_pitch_measured`` alone), every renewal restarts the absolute pitch
with a new span's error.

:class:`AbsolutePitchFilter` is a scalar error-state Kalman filter on the chain's absolute pitch error ``e`` (rad;
true pitch minus the VO's, the same for the anchor and the frames measured against it). Its state is only the
variance ``P`` of ``e``: after each correction the expected error is zero.

- start (a restart of the VO): ``P = prior_sigma^2`` (the seat's nod around the mounting's pitch);
- each anchored fit adds ``(d_i, s_i)`` to the current span (:meth:`AbsolutePitchFilter.add`);
- the span's measurement at a renewal: ``z = sum w_i d_i / sum w_i`` with ``w_i = s_i^-2`` and
  ``R = max((sum w_i)^-1, span_sigma^2)`` (the floor because the fits share the anchor's corners);
- optionally first a second measurement of the same error, the premise that the nod is zero-mean on the mounting
  (``z_0`` = minus the VO's running mean pitch, variance ``R_0``): ``c_0 = K_0 z_0``, ``K_0 = P / (P + R_0)``;
- the span is rejected when its measurement is weak (``sqrt(R) > max_span_sigma``), when its fits disagree with
  each other (``sum w_i (d_i - z)^2 / (n - 1) > spread_max^2``: another plane in the band pulls them apart) or
  with the estimate (innovation ``(z - c_0)^2 > gate^2 (P + R)``, once ``P`` is small enough for that to mean
  something);
- an accepted span corrects by ``c = c_0 + K (z - c_0)`` with ``K = P / (P + R)``, ``P <- (1 - K) P``;
- between spans ``P <- P + step_sigma^2`` (the renewal frame's relative pitch to the old anchor) and, when the VO
  pitch moved without a measurement (its decay to the mounting's pitch on unanchored frames), ``P <- P + drift^2``
  with the pitch change applied (:meth:`AbsolutePitchFilter.inflate`), capped at ``prior_sigma^2``.

Renewals then refine the absolute pitch: the first span corrects nearly all of its measured offset, later spans
less and less, so the absolute pitch converges instead of restarting at each renewal
(``tests/odometry/test_pitch_filter.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SpanUpdate:
    """What one renewal did: the correction to add to the VO's pitch (rad), whether the span was used, why not, the
    span's measurement ``z`` and sigma ``sqrt(R)`` (rad; nan without fits), the filter's sigma after (rad), the
    span's fit count and the sigma its fits would give if independent (``(sum w_i)^-1/2``, rad)."""

    correction: float
    accepted: bool
    reason: str
    offset: float
    offset_sigma: float
    sigma_after: float
    fits: int = 0
    independent_sigma: float = float("nan")


class AbsolutePitchFilter:
    """Scalar error-state filter on the VO's absolute pitch over anchor spans (see the module docstring).

    Parameters
    ----------
    prior_sigma : float
        Sigma (rad) of the absolute pitch at a (re)start, and the cap of the filter's sigma.
    span_sigma : float
        Smallest sigma (rad) a span's measurement may claim.
    step_sigma : float
        Sigma (rad) added between two spans.
    gate : float
        Innovation gate in sigmas of ``sqrt(P + R)``.
    spread_max : float
        Largest weighted RMS spread (in units of the fits' own sigmas) of a span's fits around their mean.
    max_span_sigma : float
        A span whose measurement sigma ``sqrt(R)`` (rad) exceeds this corrects nothing (too weak to tell an error
        from another plane in the band).
    min_fits : int
        A span with fewer fits corrects nothing.
    """

    def __init__(
        self,
        prior_sigma: float,
        span_sigma: float,
        step_sigma: float,
        gate: float,
        spread_max: float,
        max_span_sigma: float = float("inf"),
        min_fits: int = 2,
    ) -> None:
        if not (prior_sigma > 0 and span_sigma > 0 and step_sigma >= 0 and gate > 0 and spread_max > 0):
            raise ValueError(
                "AbsolutePitchFilter: prior_sigma, span_sigma, gate and spread_max must be > 0, step_sigma >= 0 "
                f"(got {prior_sigma}, {span_sigma}, {gate}, {spread_max}, {step_sigma})"
            )
        self.prior_sigma = float(prior_sigma)
        self.span_sigma = float(span_sigma)
        self.step_sigma = float(step_sigma)
        self.gate = float(gate)
        self.spread_max = float(spread_max)
        self.max_span_sigma = float(max_span_sigma)
        self.min_fits = int(min_fits)
        self.variance = self.prior_sigma**2
        self._d: list[float] = []
        self._w: list[float] = []
        self.reset()

    @property
    def sigma(self) -> float:
        """Sigma (rad) of the VO's absolute pitch error now."""
        return float(np.sqrt(self.variance))

    def reset(self) -> None:
        """A (re)start: the absolute pitch is the mounting's, ``P = prior_sigma^2``; no span open."""
        self.variance = self.prior_sigma**2
        self.discard_span()

    def discard_span(self) -> None:
        """Forget the current span's fits (its anchor was dropped: they measured an anchor no longer in use)."""
        self._d = []
        self._w = []

    def add(self, offset: float, sigma: float) -> None:
        """One anchored fit's measured anchor-pitch offset ``d_i`` (rad) and its sigma ``s_i`` (rad, > 0)."""
        if np.isfinite(offset) and np.isfinite(sigma) and sigma > 0.0:
            self._d.append(float(offset))
            self._w.append(float(sigma) ** -2)

    def inflate(self, drift: float) -> None:
        """The VO's pitch moved by ``drift`` rad without a measurement: ``P <- min(P + drift^2, prior_sigma^2)``."""
        self.variance = min(self.variance + float(drift) ** 2, self.prior_sigma**2)

    def renew(self, nod_offset: float | None = None, nod_variance: float = float("nan")) -> SpanUpdate:
        """Close the current span: its correction (rad, to add to the VO's pitch) and the filter's new variance.

        ``nod_offset`` (rad) and ``nod_variance`` (rad^2), optional: a second measurement of the same error from the
        premise that the seat's nod is zero-mean on the mounting (minus the VO's running mean pitch), applied first
        (``K_0 = P / (P + R_0)``, ``c_0 = K_0 z_0``); the span's measurement then enters with the innovation
        ``z - c_0``.
        """
        d = np.asarray(self._d, np.float64)
        w = np.asarray(self._w, np.float64)
        self.discard_span()
        P = self.variance
        c0 = 0.0
        if nod_offset is not None and np.isfinite(nod_offset) and nod_variance > 0.0:
            # K_0 = P / (P + R_0) ; c_0 = K_0 z_0 ; P <- (1 - K_0) P
            K0 = P / (P + nod_variance)
            c0 = K0 * float(nod_offset)
            P = (1.0 - K0) * P
        n = len(d)
        correction, accepted, reason = c0, False, f"{n} fits in the span"
        z = R = s_ind = float("nan")
        if n >= self.min_fits:
            # z = sum w_i d_i / sum w_i ; R = max((sum w_i)^-1, span_sigma^2)
            z = float(np.sum(w * d) / np.sum(w))
            s_ind = float(np.sum(w) ** -0.5)
            R = max(s_ind**2, self.span_sigma**2)
            # weighted spread of the fits around their mean, in their own sigmas: sum w_i (d_i - z)^2 / (n - 1)
            spread2 = float(np.sum(w * (d - z) ** 2) / (n - 1))
            if self.max_span_sigma**2 < R:
                reason = "the span's measurement is too weak"
            elif spread2 > self.spread_max**2:
                reason = "the span's fits disagree"
            elif (z - c0) ** 2 > self.gate**2 * (P + R):
                reason = "the span disagrees with the estimate"
            else:
                # K = P / (P + R) ; c = c_0 + K (z - c_0) ; P <- (1 - K) P
                K = P / (P + R)
                correction, accepted, reason = c0 + K * (z - c0), True, ""
                P = (1.0 - K) * P
        update = SpanUpdate(correction, accepted, reason, z, float(np.sqrt(R)), float(np.sqrt(P)), n, s_ind)
        # between spans: P <- P + step_sigma^2 (capped at the prior)
        self.variance = min(P + self.step_sigma**2, self.prior_sigma**2)
        return update


__all__ = ["AbsolutePitchFilter", "SpanUpdate"]
