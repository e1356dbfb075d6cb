"""FrontTracker: follow a level set of a field along one axis, on the fly.

The speed a tracker reports (:meth:`FrontTracker.speed`) carries the uncertainty of the
straight-line fit only. The discretisation error of the run (grid spacing, time step)
is usually far larger — for the order-parameter front at δ = 0.3 on dx = 0.25 the fit
gives 7.5e-7, the true error against V = (1−2δ)/√2 is 3.6e-4. :func:`speed_by_refinement`
runs the same set-up at three grid spacings and returns a speed whose error bar covers
the discretisation (Richardson extrapolation with the measured order,
:func:`richardson_three_level`).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pde.trackers.base import TrackerBase

from pde_granular.analysis.richardson import RefinedEstimate, richardson_three_level

__all__ = [
    "FrontTracker",
    "RearEdgeTracker",
    "level_crossing",
    "fit_speed",
    "richardson_three_level",
    "RefinedEstimate",
    "speed_by_refinement",
]


def level_crossing(x: np.ndarray, y: np.ndarray, level: float, which: str = "first") -> float:
    """Position where the sampled profile y(x) crosses `level` (linear interpolation).

    `which`: "first" (smallest x) or "last" (largest x) crossing. NaN if none.
    """
    s = np.sign(y - level)
    idx = np.nonzero(s[:-1] * s[1:] <= 0)[0]
    idx = idx[(s[idx] != 0) | (s[idx + 1] != 0)]
    if idx.size == 0:
        return math.nan
    i = idx[0] if which == "first" else idx[-1]
    y0, y1 = y[i], y[i + 1]
    if y1 == y0:
        return float(x[i])
    return float(x[i] + (level - y0) * (x[i + 1] - x[i]) / (y1 - y0))


def fit_speed(times, positions, fit_fraction: float = 0.5) -> tuple[float, float]:
    """Front speed from a straight-line fit over the last `fit_fraction` of the track.

    Returns ``(speed, uncertainty)``. The uncertainty is the larger of the slope's
    standard error and the difference between the slopes fitted to the two halves of
    the window (which measures how far the front still is from steady motion). It is
    the uncertainty of the fit only: it does not contain the discretisation error of
    the run that produced the track (see :func:`speed_by_refinement`).
    """
    t = np.asarray(times, float)
    x = np.asarray(positions, float)
    ok = np.isfinite(x)
    t, x = t[ok], x[ok]
    if t.size < 4:
        return math.nan, math.nan
    n0 = int(round(t.size * (1 - fit_fraction)))
    t, x = t[n0:], x[n0:]
    if t.size < 4:
        return math.nan, math.nan
    A = np.vstack([t, np.ones_like(t)]).T
    coef, res, *_ = np.linalg.lstsq(A, x, rcond=None)
    v = coef[0]
    dof = max(t.size - 2, 1)
    resid = x - A @ coef
    se = math.sqrt(float(resid @ resid) / dof / float(((t - t.mean()) ** 2).sum()))
    h = t.size // 2
    v1 = np.polyfit(t[:h], x[:h], 1)[0] if h >= 2 else v
    v2 = np.polyfit(t[h:], x[h:], 1)[0] if t.size - h >= 2 else v
    return float(v), float(max(se, abs(v2 - v1)))


class FrontTracker(TrackerBase):
    """Record the position of the level set ``field == level`` along `axis`.

    Args:
        level: the level (default ½, the solid/fluid front of the order parameter)
        field: index or label of the field when the state is a FieldCollection
        axis: grid axis along which the front moves
        which: "first" or "last" crossing along the axis
        reduce: how other axes are collapsed for nD fields: "mean", "max" or "min"
        interrupts: py-pde interrupts (simulation-time interval by default)

    After (or during) the run: ``times``, ``positions`` and :meth:`speed`;
    :meth:`series` returns them as arrays (``{"times": ..., "positions": ...}``, NaN where
    the level was not crossed). Composable with any other py-pde tracker.
    """

    def __init__(
        self,
        level: float = 0.5,
        *,
        field=None,
        axis: int = 0,
        which: str = "first",
        reduce: str = "mean",
        interrupts=1.0,
    ):
        super().__init__(interrupts=interrupts)
        if which not in ("first", "last"):
            raise ValueError(f"which must be 'first' or 'last', got {which!r}")
        if reduce not in ("mean", "max", "min"):
            raise ValueError(f"reduce must be 'mean', 'max' or 'min', got {reduce!r}")
        self.level = float(level)
        self.field = field
        self.axis = axis
        self.which = which
        self.reduce = reduce
        self.times: list[float] = []
        self.positions: list[float] = []

    def _select(self, state):
        if self.field is None:
            return state
        if isinstance(self.field, str):
            for f in state:
                if f.label == self.field:
                    return f
            raise KeyError(f"no field labelled {self.field!r}")
        return state[self.field]

    def profile(self, state) -> tuple[np.ndarray, np.ndarray]:
        f = self._select(state)
        data = f.data
        x = f.grid.axes_coords[self.axis]
        if data.ndim > 1:
            other = tuple(i for i in range(data.ndim) if i != self.axis)
            data = getattr(np, self.reduce)(data, axis=other)
        return x, data

    def handle(self, field, t):
        x, y = self.profile(field)
        self.times.append(float(t))
        self.positions.append(level_crossing(x, y, self.level, self.which))

    def series(self) -> dict[str, np.ndarray]:
        """The recorded data: ``{"times": t, "positions": x}`` (1D arrays of equal
        length; x is NaN at samples where the field did not cross the level)."""
        return {
            "times": np.asarray(self.times, float),
            "positions": np.asarray(self.positions, float),
        }

    def reset(self) -> None:
        """Forget the recorded samples (a run restarted from its initial state)."""
        self.times.clear()
        self.positions.clear()

    def speed(self, fit_fraction: float = 0.5, t_min: float | None = None) -> tuple[float, float]:
        """(speed, fit uncertainty) of the front over the last `fit_fraction` of the track
        (times ≥ `t_min`).

        The uncertainty is that of the straight-line fit only (scatter and the slope
        change across the window, :func:`fit_speed`); it does **not** include the
        discretisation error of the run — grid spacing and time step — which is usually
        much larger (order-parameter front, δ = 0.3, dx = 0.25: fit 7.5e-7, true error
        3.6e-4). For an error bar that covers it use :func:`speed_by_refinement`.
        """
        t = np.asarray(self.times)
        x = np.asarray(self.positions)
        if t_min is not None:
            keep = t >= t_min
            t, x = t[keep], x[keep]
        return fit_speed(t, x, fit_fraction)


class RearEdgeTracker(FrontTracker):
    """FrontTracker of the rear (uphill, first) edge of an avalanche, A = `level` along
    axis 0, that ends the run (py-pde's FinishedSimulation) once its fate is clear:

    * ``"top"``: the edge reached x <= `margin` (the front arrived at the top: uphill);
    * ``"decayed"``: max A fell below `decay_fraction`·level (no fluidized region left:
      it decayed or flowed out at the bottom; with decay_fraction = 1 this is the same
      as "no crossing");
    * ``"retreat"``: the edge moved downhill by more than `retreat` from its most uphill
      position (the fluidized region falls back: no uphill front; off by default).

    ``outcome`` is None while the run goes on (or if it reached its end undecided).
    :meth:`series` as for :class:`FrontTracker`.

    Args:
        level: the level of A that defines the edge
        margin: distance from x = 0 that counts as the top of the chute
        retreat: retreat distance that ends the run (default: never)
        decay_fraction: the run ends when max A < decay_fraction·level
        field: the field index of A (default 0)
        interrupts: py-pde interrupts
    """

    def __init__(
        self,
        level: float,
        margin: float,
        *,
        retreat: float = math.inf,
        decay_fraction: float = 0.25,
        field=0,
        interrupts=1.0,
    ):
        super().__init__(level, field=field, which="first", interrupts=interrupts)
        self.margin = float(margin)
        self.retreat = float(retreat)
        self.decay_fraction = float(decay_fraction)
        self.x_min = math.inf
        self.outcome: str | None = None

    def reset(self) -> None:
        super().reset()
        self.x_min = math.inf
        self.outcome = None

    def handle(self, state, t):
        super().handle(state, t)
        x = self.positions[-1]
        if np.isfinite(x):
            self.x_min = min(self.x_min, x)
        if np.isfinite(x) and x <= self.margin:
            self.outcome = "top"
        elif float(self._select(state).data.max()) < self.decay_fraction * self.level:
            self.outcome = "decayed"
        elif np.isfinite(x) and x > self.x_min + self.retreat:
            self.outcome = "retreat"
        if self.outcome is not None:
            from pde.trackers.base import FinishedSimulation

            raise FinishedSimulation(self.outcome)


# ----------------------------------------------------------------------------------
def speed_by_refinement(
    run: Callable[[float], FrontTracker],
    dx: float,
    *,
    ratio: float = 2.0,
    fit_fraction: float = 0.5,
    t_min: float | None = None,
):
    """Front speed with an error bar that covers the discretisation.

    `run(spacing)` sets up and runs the same problem at grid spacing `spacing` (with its
    own stable time step) and returns its :class:`FrontTracker`; it is called at `dx`,
    dx/r and dx/r². Returns ``(estimate, trackers)``: a :class:`RefinedEstimate` of the
    speed at the finest spacing (error: Richardson with the measured order plus the fit
    uncertainty of the finest run) and the three trackers.
    """
    trackers, speeds, fits = [], [], []
    for k in range(3):
        tr = run(dx / ratio**k)
        v, e = tr.speed(fit_fraction=fit_fraction, t_min=t_min)
        trackers.append(tr)
        speeds.append(v)
        fits.append(e)
    est = richardson_three_level(
        speeds, ratio=ratio, noise=max(fits[-1], 0.0) if math.isfinite(fits[-1]) else 0.0
    )
    return est, trackers
