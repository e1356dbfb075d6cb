"""StickSlipTracker: extrema, regime, period and amplitude of relaxation oscillations."""

from __future__ import annotations

import functools
import math

import numpy as np
from pde.trackers.base import TrackerBase

from pde_granular.analysis.extrema import parabola_vertex

__all__ = ["StickSlipTracker", "local_extrema", "level_crossings"]


def scalar_of(eq, name: str, state) -> float:
    """The ODE scalar `name` of `state` (``eq.get_scalars(state)[name]``)."""
    return eq.get_scalars(state)[name]


def level_crossings(t, x, level: float, *, direction: int = 1, points: int = 6) -> np.ndarray:
    """Times where the sampled signal x(t) crosses `level` (upwards for ``direction=1``,
    downwards for −1), each refined by a cubic spline through the `points` samples
    around it (error ~ Δt⁴ instead of the Δt² of linear interpolation).

    In Couette flow Ṡ = Γ(W − V(0)): the maxima of S are the upward crossings of V(0)
    through W, found this way to ~1e−3 of a time unit at a sampling interval of 0.5
    (parabolic refinement of the sampled maxima of S: ~3e−2).
    """
    from scipy.interpolate import CubicSpline

    t = np.asarray(t, float)
    g = (np.asarray(x, float) - level) * (1 if direction >= 0 else -1)
    idx = np.nonzero((g[:-1] < 0) & (g[1:] >= 0))[0]
    out = []
    half = max(points // 2, 2)
    for i in idx:
        lo, hi = max(i - half + 1, 0), min(i + half + 1, t.size)
        root = t[i] - g[i] * (t[i + 1] - t[i]) / (g[i + 1] - g[i])  # linear fallback
        if hi - lo >= 4:
            cands = [
                r
                for r in CubicSpline(t[lo:hi], g[lo:hi]).roots(extrapolate=False)
                if t[i] <= r <= t[i + 1]
            ]
            if cands:
                root = min(cands, key=lambda r: abs(r - root))
        out.append(float(root))
    return np.asarray(out)


def local_extrema(t, x, *, rel_prominence: float = 1e-3):
    """Local maxima and minima of a sampled signal, each refined to the vertex of the
    parabola through the sample and its two neighbours
    (:func:`~pde_granular.analysis.extrema.parabola_vertex`; the sample itself where
    the three are collinear).

    Returns ``(t_max, x_max, t_min, x_min)`` as arrays. Extrema that differ from their
    neighbouring opposite extremum by less than `rel_prominence`·(1+|x|) are dropped
    (sampling noise of a steady signal).
    """
    t = np.asarray(t, float)
    x = np.asarray(x, float)
    tmax, xmax, tmin, xmin = [], [], [], []
    for i in range(1, x.size - 1):
        a, b, c = x[i - 1], x[i], x[i + 1]
        is_max = b > a and b >= c
        is_min = b < a and b <= c
        if not (is_max or is_min):
            continue
        tt, xx, _curv = parabola_vertex(t[i - 1 : i + 2], x[i - 1 : i + 2])
        if not math.isfinite(tt):
            tt, xx = t[i], b
        (tmax if is_max else tmin).append(tt)
        (xmax if is_max else xmin).append(xx)
    tmax, xmax, tmin, xmin = map(np.asarray, (tmax, xmax, tmin, xmin))
    if xmax.size and xmin.size:
        scale = rel_prominence * (1.0 + np.abs(x).max())
        if xmax.max() - xmin.min() < scale:
            return (np.empty(0),) * 4
    return tmax, xmax, tmin, xmin


class StickSlipTracker(TrackerBase):
    """Record V(0,t) and S(t) on the fly; classify steady sliding vs stick-slip.

    Args:
        velocity: ``velocity(state) -> float`` (e.g. ``CouettePDE.surface_velocity``)
        stress: ``stress(state) -> float`` (e.g. ``lambda s: eq.get_scalars(s)["S"]``)
        interrupts: sampling interval (simulation time); it must resolve the slip
            events (a few time units long for Γ ≤ 0.01)
        transient: fraction of the record (or, if > 1, a time) discarded before analysis
        rel_tol: the run is `steady` when the peak-to-peak of V(0) after the transient
            is below rel_tol·(1 + mean V(0))

    Use :meth:`for_model` for a model with ``surface_velocity`` and ``get_scalars``.
    After the run: :meth:`summary` (period, amplitudes, extrema, times of the maxima of S
    ``S_max_times``; and a quick regime guess ``steady`` | ``stick-slip``, or
    ``decaying``/``growing`` while the oscillation amplitude still changes by more than
    ×2 across the analysis window). The scenes label the regime with the shared
    classifier (:func:`pde_granular.analysis.classify_regime`) instead, which also
    demands a run long enough for the label.

    Data: :meth:`series` returns ``{"times": t, "V0": V(0, t), "S": S(t)}`` (the
    attributes ``times``, ``V0``, ``S``: the samples at every interrupt).
    """

    def __init__(
        self,
        velocity,
        stress,
        *,
        interrupts=0.5,
        transient: float = 0.5,
        rel_tol: float = 1e-3,
        stress_name: str = "S",
    ):
        super().__init__(interrupts=interrupts)
        self.velocity = velocity
        self.stress = stress
        self.transient = float(transient)
        self.rel_tol = float(rel_tol)
        self.stress_name = stress_name
        self.times: list[float] = []
        self.V0: list[float] = []
        self.S: list[float] = []

    @classmethod
    def for_model(cls, eq, scalar: str = "S", **kwargs) -> StickSlipTracker:
        # a partial of a module-level function, not a lambda: a stored run can rebuild
        # the tracker on resume (pde_granular.runner, resume contract item 4)
        return cls(
            eq.surface_velocity,
            functools.partial(scalar_of, eq, scalar),
            stress_name=scalar,
            **kwargs,
        )

    def series(self) -> dict[str, np.ndarray]:
        """The recorded time series: ``{"times", "V0", "S"}`` (1D arrays of equal length)."""
        return {
            "times": np.asarray(self.times, float),
            "V0": np.asarray(self.V0, float),
            "S": np.asarray(self.S, float),
        }

    def handle(self, field, t):
        if self.times and t <= self.times[-1]:
            return  # a resumed run repeats its start time
        self.times.append(float(t))
        self.V0.append(float(self.velocity(field)))
        self.S.append(float(self.stress(field)))

    def _window(self):
        t = np.asarray(self.times)
        if t.size == 0:
            return slice(0, 0)
        t_cut = self.transient if self.transient > 1 else t[0] + self.transient * (t[-1] - t[0])
        return slice(int(np.searchsorted(t, t_cut)), t.size)

    def summary(self) -> dict:
        """regime, period, amplitudes and extrema (after the transient)."""
        w = self._window()
        t = np.asarray(self.times)[w]
        v = np.asarray(self.V0)[w]
        s = np.asarray(self.S)[w]
        out = {
            "regime": "undetermined",
            "period": math.nan,
            "V0_mean": math.nan,
            "S_mean": math.nan,
            "V0_min": math.nan,
            "V0_max": math.nan,
            "S_min": math.nan,
            "S_max": math.nan,
            "V0_amplitude": math.nan,
            "S_amplitude": math.nan,
            "V0_extrema": [],
            "S_extrema": [],
            "n_periods": 0,
        }
        if t.size < 3:
            return out
        out.update(
            V0_mean=float(v.mean()),
            S_mean=float(s.mean()),
            V0_min=float(v.min()),
            V0_max=float(v.max()),
            S_min=float(s.min()),
            S_max=float(s.max()),
            V0_amplitude=float(0.5 * np.ptp(v)),
            S_amplitude=float(0.5 * np.ptp(s)),
        )
        if np.ptp(v) < self.rel_tol * (1.0 + abs(v.mean())):
            out["regime"] = "steady"
            return out
        tM, xM, tm, xm = local_extrema(t, v, rel_prominence=self.rel_tol)
        out["V0_extrema"] = sorted([*xM.tolist(), *xm.tolist()])
        tSM, xSM, tSm, xSm = local_extrema(t, s, rel_prominence=self.rel_tol)
        out["S_extrema"] = sorted([*xSM.tolist(), *xSm.tolist()])
        # growth of the oscillation: height of the last V0 maximum above the mean
        # relative to the first one (≈1 on a limit cycle)
        trend = 1.0
        if xM.size >= 2:
            vbar = float(v.mean())
            trend = (xM[-1] - vbar) / max(xM[0] - vbar, 1e-300)
        out["amplitude_trend"] = float(trend)
        if trend < 0.5 or trend > 2.0:
            # oscillation still decaying towards sliding (or growing): not a limit cycle
            out["regime"] = "decaying" if trend < 0.5 else "growing"
            if tSM.size >= 2:
                out["period"] = float(np.mean(np.diff(tSM)))
            return out
        if tSM.size >= 2:
            out["period"] = float(np.mean(np.diff(tSM)))
            out["n_periods"] = int(tSM.size - 1)
            out["S_max_times"] = tSM.tolist()
            out["regime"] = "stick-slip"
            # means over whole cycles (first to last maximum of S), time-weighted
            cyc = (t >= tSM[0]) & (t <= tSM[-1])
            if cyc.sum() > 2:
                span = t[cyc][-1] - t[cyc][0]
                out["S_mean"] = float(np.trapezoid(s[cyc], t[cyc]) / span)
                out["V0_mean"] = float(np.trapezoid(v[cyc], t[cyc]) / span)
        elif tM.size >= 2:
            out["period"] = float(np.mean(np.diff(tM)))
            out["n_periods"] = int(tM.size - 1)
            out["regime"] = "stick-slip"
        else:
            out["regime"] = "transient"  # still drifting: run longer
        return out

    def finalize(self, info=None):
        super().finalize(info)
