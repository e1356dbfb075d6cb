"""DrumHysteresisTracker: extrema of z0 at the drum centre, regime and avalanche period.

Fig. drum2 of Aranson & Tsimring (2002) plots z0 at the centre of the drum at the
instants where dz0/dt = 0, for a sweep of Ω. This tracker records exactly these points
on the fly: it samples ``signal(state)`` (default: z0 at s = 0) at every interrupt and,
whenever the sampled derivative changes sign, locates the extremum by the parabola
through the last three samples (time and value;
:func:`pde_granular.analysis.extrema.parabola_vertex`). Avalanches (the signal rises above
``threshold`` and falls back below ``off_threshold``) are counted by a composed
:class:`trackers.avalanche.AvalancheTracker` on the same signal. Extra series (e.g. δ at
the centre) are recorded with ``aux={name: callable}``. The regime comes from the
package's one classifier, :func:`pde_granular.analysis.classify_regime` (steady / rest /
avalanches / undetermined from the drift of every recorded series over the end of the
run, the number and regularity of the avalanche cycles and the run length against the
time scale the caller states), see :meth:`DrumHysteresisTracker.classify`. The
irregularity is the coefficient of variation std/mean of the times between avalanche
onsets.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pde.trackers.base import TrackerBase

from pde_granular.analysis import classify_regime
from pde_granular.analysis.extrema import parabola_vertex

from .avalanche import AvalancheTracker

__all__ = ["DrumHysteresisTracker", "centre_value"]


def centre_value(state, field: int = 0) -> float:
    """Value of field `field` at the grid centre (linear interpolation)."""
    f = state[field]
    x = f.grid.axes_coords[0]
    return float(
        np.interp(
            0.5 * (f.grid.axes_bounds[0][0] + f.grid.axes_bounds[0][1]), x, np.asarray(f.data)
        )
    )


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
        aux: more series to record, ``{name: f(state) -> float}`` (kept in
            ``aux_values[name]``; they enter the regime classification as observables)

    Attributes after the run: ``extrema`` (list of ``(t, value, kind)``, kind
    ``"max"``/``"min"``), ``times``/``values`` (the sampled signal), ``aux_values``,
    ``avalanches`` (the composed :class:`AvalancheTracker`). The same tracker may be
    passed to consecutive runs (continuation): a sample at a time not later than the
    last one is ignored.
    """

    def __init__(
        self,
        signal: Callable | None = None,
        *,
        threshold: float = 1.0,
        off_threshold: float | None = None,
        min_prominence: float = 0.0,
        interrupts=1.0,
        aux: dict | None = None,
    ):
        super().__init__(interrupts=interrupts)
        self.signal = signal if signal is not None else centre_value
        if not callable(self.signal):
            raise TypeError("signal must be a callable signal(state) -> float")
        if not threshold > 0:
            raise ValueError(f"threshold={threshold!r} must be > 0")
        off = threshold / 10 if off_threshold is None else off_threshold
        self.min_prominence = float(min_prominence)
        self.avalanches = AvalancheTracker(
            self.signal, threshold=threshold, off_threshold=off, interrupts=interrupts
        )
        self.extrema: list[tuple[float, float, str]] = []
        self.times: list[float] = []
        self.values: list[float] = []
        self.aux = dict(aux or {})
        for name, f in self.aux.items():
            if not callable(f):
                raise TypeError(f"aux[{name!r}] must be a callable f(state) -> float")
        self.aux_values: dict[str, list[float]] = {name: [] for name in self.aux}

    def handle(self, field, t: float) -> None:
        t = float(t)
        if self.times and t <= self.times[-1]:
            return  # the restart sample of a continued run
        value = float(self.signal(field))
        self.avalanches.handle(field, t)
        self.times.append(t)
        self.values.append(value)
        for name, f in self.aux.items():
            self.aux_values[name].append(float(f(field)))
        if len(self.values) < 3:
            return
        (t0, t1, t2), (y0, y1, y2) = self.times[-3:], self.values[-3:]
        d1, d2 = y1 - y0, y2 - y1
        if d1 == 0.0 or d1 * d2 >= 0.0:
            return
        kind = "max" if d1 > 0 else "min"
        te, ye, _ = parabola_vertex((t0, t1, t2), (y0, y1, y2))
        if not math.isfinite(te):  # degenerate samples: the middle point is the extremum
            te, ye = t1, y1
        if self.extrema and abs(ye - self.extrema[-1][1]) <= self.min_prominence:
            return
        self.extrema.append((te, ye, kind))

    def series(self) -> dict[str, np.ndarray]:
        """The recorded time series: ``{"times": t, "values": z0 at the centre (or the
        given signal), <aux name>: values, ...}``, 1D arrays of equal length (``{}``
        before the first sample). The extrema (irregularly spaced) are in
        :attr:`extrema`, not here."""
        if not self.times:
            return {}
        out = {
            "times": np.asarray(self.times, float),
            "values": np.asarray(self.values, float),
        }
        for name, vals in self.aux_values.items():
            out[name] = np.asarray(vals, float)
        return out

    # -- analysis ---------------------------------------------------------------------
    def extrema_values(self, t_min: float = -math.inf, kind: str | None = None) -> np.ndarray:
        """Values of the extrema after `t_min` (all, or only ``"max"``/``"min"``)."""
        return np.array(
            [v for (t, v, k) in self.extrema if t >= t_min and (kind is None or k == kind)]
        )

    def classify(
        self,
        t_min: float = -math.inf,
        *,
        timescale: float | None = None,
        rest_level: float = 1e-6,
        period_tol: float = 0.5,
        drift_tol: float = 1e-3,
        min_cycles: int = 3,
        min_timescales: float = 3.0,
    ):
        """Regime of the samples at t >= `t_min` by the shared classifier
        (:func:`pde_granular.analysis.classify_regime`): observables the signal and every
        ``aux`` series, activity the signal (``rest`` needs it below `rest_level` and
        every series flat), ``avalanches`` for ≥ `min_cycles` cycles of the signal in
        the second half whose periods spread by ≤ `period_tol` (avalanche timing in the
        drum is irregular by ~10 %, so the default is wider than the classifier's),
        `timescale`: the slowest time scale the caller knows (the run must last
        `min_timescales` of it). Returns the :class:`RegimeVerdict`."""
        t = np.asarray(self.times, float)
        sel = t >= t_min
        v = np.asarray(self.values, float)[sel]
        obs = {"z0_center": v}
        for name, vals in self.aux_values.items():
            obs[name] = np.asarray(vals, float)[sel]
        return classify_regime(
            t[sel],
            obs,
            timescale=timescale,
            min_timescales=min_timescales,
            drift_tol=drift_tol,
            activity=v,
            rest_level=rest_level,
            periodic_label="avalanches",
            min_cycles=min_cycles,
            period_tol=period_tol,
        )

    def regime(self, t_min: float = -math.inf, **kwargs) -> str:
        """The label of :meth:`classify` (steady / rest / avalanches / undetermined)."""
        return self.classify(t_min, **kwargs).label

    def period(self, t_min: float = -math.inf) -> tuple[float, float]:
        """(mean, std) of the time between avalanche onsets after `t_min` (NaN if
        fewer than two / three onsets)."""
        return self.avalanches.period(t_min=t_min)

    def irregularity(self, t_min: float = -math.inf) -> float:
        """Coefficient of variation std/mean of the inter-avalanche times."""
        mean, std = self.period(t_min)
        return std / mean if mean and math.isfinite(mean) and math.isfinite(std) else math.nan

    def summary(self, t_min: float = -math.inf, **kwargs) -> dict:
        mean, std = self.period(t_min)
        verdict = self.classify(t_min, **kwargs)
        return {
            "regime": verdict.label,
            "regime_reason": verdict.reason,
            "n_avalanches": self.avalanches.onsets(t_min).size,
            "period": mean,
            "period_std": std,
            "irregularity": self.irregularity(t_min),
            "extrema": self.extrema_values(t_min).tolist(),
        }
