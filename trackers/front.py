"""FrontTracker: follow a level set of a field along one axis, on the fly."""

from __future__ import annotations

import math

import numpy as np
from pde.trackers.base import TrackerBase

__all__ = ["FrontTracker", "level_crossing", "fit_speed"]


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
    the window (which measures how far the front still is from steady motion).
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

    After (or during) the run: ``times``, ``positions`` and :meth:`speed`.
    Composable with any other py-pde tracker.
    """

    def __init__(self, level: float = 0.5, *, field=None, axis: int = 0, which: str = "first",
                 reduce: str = "mean", interrupts=1.0):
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

    def speed(self, fit_fraction: float = 0.5, t_min: float | None = None) -> tuple[float, float]:
        """(speed, uncertainty) of the front over the steady part of the track."""
        t = np.asarray(self.times)
        x = np.asarray(self.positions)
        if t_min is not None:
            keep = t >= t_min
            t, x = t[keep], x[keep]
        return fit_speed(t, x, fit_fraction)
