"""AvalancheTracker: detect avalanche events on the fly from a scalar signal.

General and model independent: the tracker only sees a user function
``signal(state) -> float`` (e.g. the maximum of the amplitude A on a chute, the outflux
at the end of the chute, z0 at the centre of a rotating drum) and, optionally,
``mass(state) -> float`` (e.g. the total mass of the layer). An *event* starts when the
signal rises above ``threshold`` and ends when it falls below ``off_threshold``
(default: ``threshold``; a lower value gives hysteresis against noise).

For every completed event it records (:class:`AvalancheEvent`): ``start``, ``end``,
``duration``, ``peak`` (maximum of the signal), ``t_peak``, ``integral`` (∫ signal dt over
the event, trapezoidal — the mass that left when the signal is an outflux) and
``mass_moved`` (|mass(start) − mass(end)| when `mass` is given, else NaN).

Afterwards (or during the run):

* ``events``: the completed events (an event still running at the end is in
  ``open_event``; an event already running at the first sample is marked
  ``truncated``);
* :meth:`period`: mean and standard deviation of the time between successive onsets;
* :meth:`regime`: ``"avalanches"`` if at least ``min_events`` complete events started
  after ``t_min``, else ``"steady"`` (static or continuously flowing);
* ``times`` / ``values``: the sampled signal (for plots), unless ``keep_history=False``;
  :meth:`series` returns them as arrays, ``{"times": ..., "values": ...}`` (``{}``
  without history);
* :meth:`reset`: forget everything (a run restarted from its initial state).

Example (outflux of a chute)::

    tracker = AvalancheTracker(lambda s: eq.outflux(s), threshold=1e-3,
                               mass=lambda s: s[1].integral, interrupts=0.5)
    eq.solve(state, t_range=2000, dt=0.05, tracker=[tracker])
    mean, std = tracker.period(t_min=500)
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np
from pde.trackers.base import TrackerBase

__all__ = ["AvalancheTracker", "AvalancheEvent"]


@dataclasses.dataclass
class AvalancheEvent:
    """One avalanche: times, strength and transported mass."""

    start: float
    end: float = math.nan
    peak: float = -math.inf
    t_peak: float = math.nan
    integral: float = 0.0
    mass_moved: float = math.nan
    truncated: bool = False  # already running at the first sample

    @property
    def duration(self) -> float:
        return self.end - self.start

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["duration"] = self.duration
        return d


class AvalancheTracker(TrackerBase):
    """Detect events where ``signal(state)`` exceeds a threshold (see module docstring).

    Args:
        signal: ``signal(state) -> float``, evaluated at every interrupt
        threshold: an event starts when the signal rises above this value
        off_threshold: the event ends when the signal drops below this (default
            `threshold`); must be <= `threshold`
        mass: optional ``mass(state) -> float``; its change over an event is
            ``mass_moved``
        min_duration: shorter events are discarded as noise (simulation time)
        keep_history: keep the sampled signal in ``times`` / ``values``
        interrupts: py-pde interrupts (simulation-time interval by default); the event
            times are resolved to this interval
    """

    def __init__(
        self,
        signal: Callable,
        *,
        threshold: float,
        off_threshold: float | None = None,
        mass: Callable | None = None,
        min_duration: float = 0.0,
        keep_history: bool = True,
        interrupts=1.0,
    ):
        super().__init__(interrupts=interrupts)
        if not callable(signal):
            raise TypeError("signal must be a callable signal(state) -> float")
        if mass is not None and not callable(mass):
            raise TypeError("mass must be None or a callable mass(state) -> float")
        self.signal = signal
        self.mass = mass
        self.threshold = float(threshold)
        self.off_threshold = self.threshold if off_threshold is None else float(off_threshold)
        if self.off_threshold > self.threshold:
            raise ValueError(
                f"off_threshold={self.off_threshold:g} must be <= threshold={self.threshold:g}"
            )
        self.min_duration = float(min_duration)
        self.keep_history = keep_history
        self.events: list[AvalancheEvent] = []
        self.open_event: AvalancheEvent | None = None
        self.times: list[float] = []
        self.values: list[float] = []
        self._last: tuple[float, float] | None = None  # (t, value) of the previous sample
        self._mass_start = math.nan

    # -- tracking ---------------------------------------------------------------------
    def handle(self, field, t: float) -> None:
        value = float(self.signal(field))
        t = float(t)
        if self.keep_history:
            self.times.append(t)
            self.values.append(value)
        ev = self.open_event
        if ev is None:
            if value > self.threshold:
                self.open_event = ev = AvalancheEvent(start=t, truncated=self._last is None)
                self._mass_start = float(self.mass(field)) if self.mass is not None else math.nan
                ev.peak, ev.t_peak = value, t
        else:
            if self._last is not None:
                ev.integral += 0.5 * (value + self._last[1]) * (t - self._last[0])
            if value > ev.peak:
                ev.peak, ev.t_peak = value, t
            if value < self.off_threshold:
                ev.end = t
                if self.mass is not None:
                    ev.mass_moved = abs(self._mass_start - float(self.mass(field)))
                if ev.duration >= self.min_duration:
                    self.events.append(ev)
                self.open_event = None
        self._last = (t, value)

    def reset(self) -> None:
        """Forget the samples and events (a run restarted from its initial state)."""
        self.events.clear()
        self.open_event = None
        self.times.clear()
        self.values.clear()
        self._last = None
        self._mass_start = math.nan

    def series(self) -> dict[str, np.ndarray]:
        """The sampled signal: ``{"times": t, "values": signal}`` (1D arrays of equal
        length), or ``{}`` when the tracker keeps no history (``keep_history=False``).
        The events are in ``events`` / :meth:`summary`."""
        if not self.keep_history:
            return {}
        return {
            "times": np.asarray(self.times, float),
            "values": np.asarray(self.values, float),
        }

    # -- analysis ---------------------------------------------------------------------
    def onsets(self, t_min: float = -math.inf) -> np.ndarray:
        """Start times of the complete (not truncated) events starting at t >= t_min."""
        return np.array([e.start for e in self.events if not e.truncated and e.start >= t_min])

    def period(self, t_min: float = -math.inf) -> tuple[float, float]:
        """(mean, standard deviation) of the time between successive onsets after
        `t_min`; NaN when fewer than two onsets (std NaN with fewer than three)."""
        s = self.onsets(t_min)
        if s.size < 2:
            return math.nan, math.nan
        d = np.diff(s)
        return float(d.mean()), float(d.std(ddof=1)) if d.size > 1 else math.nan

    def regime(self, t_min: float = -math.inf, min_events: int = 2) -> str:
        """``"avalanches"`` if at least `min_events` complete events started after
        `t_min`, else ``"steady"``."""
        return "avalanches" if self.onsets(t_min).size >= min_events else "steady"

    def summary(self, t_min: float = -math.inf) -> dict:
        """JSON-ready summary: regime, number of events, period, event list."""
        mean, std = self.period(t_min)
        evs = [e for e in self.events if e.start >= t_min]
        return {
            "regime": self.regime(t_min),
            "n_events": len(evs),
            "period": mean,
            "period_std": std,
            "events": [e.as_dict() for e in evs],
        }
