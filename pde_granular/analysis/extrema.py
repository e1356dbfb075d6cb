"""The extremum of sampled data: the vertex of a parabola (the one extremum finder).

``parabola_vertex(x, y)`` fits y = c0 + c1 (x − x̄) + c2 (x − x̄)² by least squares (for
three points: the parabola through them) and returns its vertex. The abscissae are
shifted by their mean x̄ before the fit, so that samples at large x (late times) do not
lose digits to cancellation.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["parabola_vertex"]


def parabola_vertex(x, y, *, inside: bool = True) -> tuple[float, float, float]:
    """Vertex of the least-squares parabola through the points (x, y) (≥ 3 of them).

    Returns ``(x_vertex, y_vertex, curvature)`` with curvature = 2·c2 (< 0 at a maximum,
    > 0 at a minimum). NaN (all three) when there are fewer than three finite points,
    the points are collinear (c2 = 0) or, with `inside` (default), the vertex lies
    outside [min x, max x] (an extrapolated extremum is no extremum of the data).
    """
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    nan = (math.nan, math.nan, math.nan)
    if x.size < 3 or np.ptp(x) == 0.0:
        return nan
    xm = float(x.mean())
    c2, c1, c0 = np.polyfit(x - xm, y, 2)
    if c2 == 0.0:
        return nan
    s = -c1 / (2.0 * c2)
    xv = xm + s
    if inside and not (x.min() <= xv <= x.max()):
        return nan
    return float(xv), float(c0 + c1 * s + c2 * s * s), float(2.0 * c2)
