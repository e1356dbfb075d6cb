"""One classifier for the regime of a run: steady / periodic / avalanches / rest /
undetermined, from stated criteria.

Criteria (all from the recorded observables, never from the run's length alone):

* **steady** — over the last stretch of the run (``tail`` of its duration) every
  observable changes by less than ``drift_tol`` (relative to its scale), *and* the run
  lasted at least ``min_timescales`` relaxation times (``timescale``, e.g. 1/|λ| or the
  slowest period the scene expects) when the scene states one;
* **rest** — steady, and the activity (e.g. the fluidized depth) stays below
  ``rest_level`` over that stretch;
* **periodic** (or the scene's name for it, e.g. ``avalanches``) — the primary
  observable crosses its mean upwards at least ``min_cycles`` + 1 times in the second
  half of the run with periods that differ by less than ``period_tol`` (relative), and
  — when ``amplitude_tol`` is given — its amplitude does not decay: the swing of the
  last cycle is at least 1 − ``amplitude_tol`` of the first one's (a damped oscillation
  is not a periodic regime). The swing ratio is always recorded (``decay``) so that a
  scene with its own rule for damped oscillations can apply it;
* **undetermined** — anything else, with the reason (a drift, too few cycles, a run
  shorter than the stated time scale).
"""

from __future__ import annotations

import dataclasses

import numpy as np

__all__ = ["RegimeVerdict", "classify_regime", "mean_crossings"]


@dataclasses.dataclass
class RegimeVerdict:
    """The label and the evidence behind it."""

    label: str
    reason: str
    period: float | None = None
    period_spread: float | None = None
    cycles: int = 0
    drift: dict = dataclasses.field(default_factory=dict)
    run_length: float = 0.0
    timescale: float | None = None
    #: swing of the last cycle over the first one's (second half of the run)
    decay: float | None = None

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def mean_crossings(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Times where `y` crosses its mean upwards (linear interpolation)."""
    y = np.asarray(y, float) - np.mean(y)
    idx = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    frac = -y[idx] / (y[idx + 1] - y[idx])
    return t[idx] + frac * (t[idx + 1] - t[idx])


def _scale(y: np.ndarray, floor: float) -> float:
    return max(float(np.max(np.abs(y))) if y.size else 0.0, floor)


def classify_regime(
    t,
    observables: dict,
    *,
    timescale: float | None = None,
    min_timescales: float = 3.0,
    tail: float = 0.25,
    drift_tol: float = 1e-3,
    scale_floor: float = 1e-12,
    activity=None,
    rest_level: float | None = None,
    periodic_label: str = "periodic",
    min_cycles: int = 3,
    period_tol: float = 0.1,
    amplitude_tol: float | None = None,
) -> RegimeVerdict:
    """Classify a run from its recorded observables.

    Args:
        t: times of the records (increasing)
        observables: name → values at `t`; the first one is the primary observable
            whose oscillation decides a periodic regime
        timescale: the slowest time scale of the dynamics (relaxation time, expected
            period); a steady or rest label needs a run of `min_timescales` of them
        tail: fraction of the run (at its end) over which the drift is measured
        drift_tol: largest relative change over the tail that counts as steady
        scale_floor: absolute scale below which an observable counts as zero
        activity: values at `t` that must stay below `rest_level` for ``rest``
        periodic_label: the label of a regular oscillation (``avalanches`` for a drum)
        min_cycles: complete cycles needed in the second half of the run
        period_tol: largest relative spread (max − min)/mean of the periods
        amplitude_tol: largest relative decay of the swing from the first to the last
            cycle of the second half (None: not tested, only recorded as ``decay``)
    """
    t = np.asarray(t, float)
    if t.ndim != 1 or t.size < 4:
        return RegimeVerdict("undetermined", f"only {t.size} records; at least 4 are needed")
    T = float(t[-1] - t[0])
    obs = {k: np.asarray(v, float) for k, v in observables.items()}
    for k, v in obs.items():
        if v.shape != t.shape:
            raise ValueError(f"observable {k!r} has shape {v.shape}, times have {t.shape}")
        if not np.all(np.isfinite(v)):
            return RegimeVerdict("undetermined", f"{k} is not finite", run_length=T)
    in_tail = t >= t[-1] - tail * T
    drift = {}
    for k, v in obs.items():
        vt = v[in_tail]
        drift[k] = float(np.ptp(vt)) / _scale(v, scale_floor)
    verdict = RegimeVerdict("undetermined", "", drift=drift, run_length=T, timescale=timescale)
    short = timescale is not None and T < min_timescales * timescale
    steady = all(d <= drift_tol for d in drift.values())
    if steady:
        if short:
            verdict.reason = (
                f"observables are flat over the last {tail:.0%} of the run, but the "
                f"run (T={T:.4g}) is shorter than {min_timescales:g} × the time "
                f"scale {timescale:.4g}"
            )
            return verdict
        if activity is not None and rest_level is not None:
            act = np.asarray(activity, float)[in_tail]
            if np.max(np.abs(act)) <= rest_level:
                verdict.label = "rest"
                verdict.reason = (
                    f"drift ≤ {drift_tol:g} and activity ≤ {rest_level:g} over the "
                    f"last {tail:.0%} of T={T:.4g}"
                )
                return verdict
        verdict.label = "steady"
        verdict.reason = (
            f"every observable drifts ≤ {drift_tol:g} over the last {tail:.0%} of T={T:.4g}"
        )
        return verdict
    # periodic: regular upward mean crossings of the primary observable in the second half
    name = next(iter(obs))
    second = t >= t[0] + 0.5 * T
    ts, ys = t[second], obs[name][second]
    crossings = mean_crossings(ts, ys) if ts.size > 3 else np.array([])
    periods = np.diff(crossings)
    verdict.cycles = int(periods.size)
    if periods.size >= min_cycles:
        mean = float(np.mean(periods))
        spread = float(np.ptp(periods) / mean)
        verdict.period, verdict.period_spread = mean, spread
        swings = [
            float(np.ptp(ys[(ts >= a) & (ts <= b)])) for a, b in zip(crossings[:-1], crossings[1:])
        ]
        decay = swings[-1] / swings[0] if swings[0] > 0 else 1.0
        verdict.decay = decay
        if spread <= period_tol and amplitude_tol is not None and decay < 1.0 - amplitude_tol:
            verdict.reason = (
                f"{periods.size} cycles of {name}, but the oscillation decays (swing "
                f"of the last cycle {decay:.3g} × the first's)"
            )
            return verdict
        if spread <= period_tol:
            verdict.label = periodic_label
            verdict.reason = (
                f"{periods.size} cycles of {name} in the second half of the run, "
                f"period {mean:.4g} (spread {spread:.2g} ≤ {period_tol:g})"
            )
            return verdict
        verdict.reason = (
            f"{periods.size} cycles of {name} but their periods spread by "
            f"{spread:.2g} > {period_tol:g}"
        )
        return verdict
    worst = max(drift, key=drift.get)
    verdict.reason = (
        f"not steady ({worst} changes by {drift[worst]:.3g} > {drift_tol:g} over the "
        f"last {tail:.0%} of the run) and only {periods.size} complete cycles of "
        f"{name} in its second half (≥ {min_cycles} needed)"
    )
    if short:
        verdict.reason += (
            f"; the run (T={T:.4g}) is shorter than {min_timescales:g} × {timescale:.4g}"
        )
    return verdict
