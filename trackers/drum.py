"""DrumHysteresisTracker: extrema of z0 at the drum centre, regime and avalanche period.

Fig. drum2 of Aranson & Tsimring (2002) plots z0 at the centre of the drum at the
instants where dz0/dt = 0, for a sweep of Ω. This tracker records exactly these points
on the fly: it samples ``signal(state)`` (default: z0 at s = 0) at every interrupt and,
whenever the sampled derivative changes sign, locates the extremum by the parabola
through the last three samples (time and value). Avalanches (the signal rises above
``threshold`` and falls back below ``off_threshold``) are counted by a composed
:class:`trackers.avalanche.AvalancheTracker` on the same signal; the regime is
``"steady"`` when the signal never fell below ``off_threshold`` after ``t_min``,
``"rest"`` when it never exceeded ``threshold`` there, else ``"avalanches"``. The irregularity is the coefficient of variation std/mean of the times
between avalanche onsets.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from pde.trackers.base import TrackerBase

from .avalanche import AvalancheTracker

__all__ = ["DrumHysteresisTracker", "centre_value"]


def centre_value(state, field: int = 0) -> float:
    """Value of field `field` at the grid centre (linear interpolation)."""
    f = state[field]
    x = f.grid.axes_coords[0]
    return float(np.interp(0.5 * (f.grid.axes_bounds[0][0] + f.grid.axes_bounds[0][1]), x,
                           np.asarray(f.data)))


class DrumHysteresisTracker(TrackerBase):
    """Record the extrema of z0 at the drum centre (Fig. drum2) and classify the regime.

    Args:
        signal: ``signal(state) -> float``; default z0 (field 0) at the grid centre
        threshold: an avalanche starts when the signal exceeds this value
        off_threshold: an avalanche ends when the signal falls below this value
            (default threshold/10: quiescent phases of the drum reach z0 ~ 1e-20)
        min_prominence: an extremum is recorded only if it differs from the previous
            recorded extremum by more than this (absolute; 0 records every one)
        interrupts: sampling interval (simulation time) — it resolves the extrema

    Attributes after the run: ``extrema`` (list of ``(t, value, kind)``, kind
    ``"max"``/``"min"``), ``times``/``values`` (the sampled signal), ``avalanches``
    (the composed :class:`AvalancheTracker`).
    """

    def __init__(self, signal: Callable | None = None, *, threshold: float = 1.0,
                 off_threshold: float | None = None, min_prominence: float = 0.0,
                 interrupts=1.0):
        super().__init__(interrupts=interrupts)
        self.signal = signal if signal is not None else centre_value
        if not callable(self.signal):
            raise TypeError("signal must be a callable signal(state) -> float")
        if not threshold > 0:
            raise ValueError(f"threshold={threshold!r} must be > 0")
        off = threshold / 10 if off_threshold is None else off_threshold
        self.min_prominence = float(min_prominence)
        self.avalanches = AvalancheTracker(self.signal, threshold=threshold, off_threshold=off,
                                           interrupts=interrupts)
        self.extrema: list[tuple[float, float, str]] = []
        self.times: list[float] = []
        self.values: list[float] = []

    def initialize(self, field, info=None):
        return super().initialize(field, info)

    def handle(self, field, t: float) -> None:
        value = float(self.signal(field))
        t = float(t)
        self.avalanches.handle(field, t)
        self.times.append(t)
        self.values.append(value)
        if len(self.values) < 3:
            return
        (t0, t1, t2), (y0, y1, y2) = self.times[-3:], self.values[-3:]
        d1, d2 = y1 - y0, y2 - y1
        if d1 == 0.0 or d1 * d2 >= 0.0:
            return
        kind = "max" if d1 > 0 else "min"
        te, ye = _parabola_vertex(t0, t1, t2, y0, y1, y2)
        if self.extrema and abs(ye - self.extrema[-1][1]) <= self.min_prominence:
            return
        self.extrema.append((te, ye, kind))

    # -- analysis ---------------------------------------------------------------------
    def extrema_values(self, t_min: float = -math.inf, kind: str | None = None) -> np.ndarray:
        """Values of the extrema after `t_min` (all, or only ``"max"``/``"min"``)."""
        return np.array([v for (t, v, k) in self.extrema
                         if t >= t_min and (kind is None or k == kind)])

    def regime(self, t_min: float = -math.inf) -> str:
        """``"steady"`` if the signal stayed above ``off_threshold`` for all samples
        after `t_min` (continuous flow), else ``"avalanches"`` (the flow stopped at
        least once: in the drum z0 → 0 between avalanches), ``"rest"`` if it never rose
        above ``threshold`` after `t_min` (no flow in the window: e.g. the printed
        regularization −ζδ, which pins δ ≈ Ω in the bulk — or a window shorter than the
        avalanche period), ``"unknown"`` without samples."""
        t = np.asarray(self.times)
        v = np.asarray(self.values)[t >= t_min]
        if v.size == 0:
            return "unknown"
        if v.min() > self.avalanches.off_threshold:
            return "steady"
        if v.max() < self.avalanches.threshold:
            return "rest"
        return "avalanches"

    def period(self, t_min: float = -math.inf) -> tuple[float, float]:
        """(mean, std) of the time between avalanche onsets after `t_min` (NaN if
        fewer than two / three onsets)."""
        return self.avalanches.period(t_min=t_min)

    def irregularity(self, t_min: float = -math.inf) -> float:
        """Coefficient of variation std/mean of the inter-avalanche times."""
        mean, std = self.period(t_min)
        return std / mean if mean and math.isfinite(mean) and math.isfinite(std) else math.nan

    def summary(self, t_min: float = -math.inf) -> dict:
        mean, std = self.period(t_min)
        return {"regime": self.regime(t_min), "n_avalanches": self.avalanches.onsets(t_min).size,
                "period": mean, "period_std": std, "irregularity": self.irregularity(t_min),
                "extrema": self.extrema_values(t_min).tolist()}


def _parabola_vertex(t0, t1, t2, y0, y1, y2) -> tuple[float, float]:
    """Vertex of the parabola through three points (times shifted by t1 to avoid
    cancellation at large t; falls back to the middle point)."""
    a0, a2 = t0 - t1, t2 - t1
    den = a0 * a2 * (a0 - a2)
    if den == 0.0:
        return t1, y1
    # y = y1 + b τ + a τ²  through (a0, y0), (a2, y2)
    a = ((y0 - y1) * a2 - (y2 - y1) * a0) / den
    b = ((y2 - y1) * a0 * a0 - (y0 - y1) * a2 * a2) / den
    if a == 0.0:
        return t1, y1
    tv = -b / (2 * a)
    if not (min(a0, a2) <= tv <= max(a0, a2)):
        return t1, y1
    return t1 + tv, y1 + b * tv + a * tv * tv
