"""The track of a triangular avalanche (Fig. 4; inset of Fig. stab): its width, its
opening angle ψ and whether the domain cuts it.

    track_width      width along y (periodic) of {h < threshold} per row x, sub-cell
    opening_angle    ψ = 2 atan(½ dW/dx) from a straight-line fit of the width
    track_saturation why the track is cut by the domain ('' if it is not)
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["track_width", "opening_angle", "track_saturation", "TRACK_SIDE_FRACTION"]

#: a track whose lateral extent reaches this fraction of the periodic width Ly feels its
#: periodic images (notes/shallow-chute.md)
TRACK_SIDE_FRACTION = 0.9


def track_width(field, dy: float, threshold: float, below: bool = True) -> np.ndarray:
    """Width along y (periodic, axis 1) of the set field < threshold (or > with
    below=False) in every row x, with sub-cell resolution: between two neighbouring cells
    the crossing is placed by linear interpolation (counting whole cells quantises W to
    2·dy steps, which locked the fitted slope of a 90° track at exactly 2, i.e.
    ψ = 90.0° on every grid). Exact for a field that is linear in y across each edge."""
    f = np.asarray(field, float)
    g = (threshold - f) if below else (f - threshold)  # > 0 inside the set
    a, b = g, np.roll(g, -1, axis=1)  # the segment between cell j and j+1 (periodic)
    inside = np.where((a > 0) & (b > 0), 1.0, 0.0)
    cross = (a > 0) != (b > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(a > 0, a / (a - b), b / (b - a))
    inside = np.where(cross, frac, inside)
    return inside.sum(axis=1) * dy


def opening_angle(h, x, y, h0: float, x_start: float, x_front: float, drop: float = 0.02):
    """Opening angle ψ (degrees) of the track where h < (1−drop)·h0: the width W(x) of
    that region (along y, :func:`track_width`) is fitted linearly between 15 % and 75 % of
    the way from x_start to x_front (the rear edge of the active zone),
    ψ = 2 atan(dW/dx / 2). Returns (ψ, fit error in degrees, why): NaN with the reason if
    the fitted stretch is shorter than 5 cells or the track fills the periodic width
    (≥ 95 % of Ly there)."""
    x, y = np.asarray(x), np.asarray(y)
    dy = y[1] - y[0]
    W = track_width(h, dy, (1 - drop) * h0)
    a = x_start + 0.15 * (x_front - x_start)
    b = x_start + 0.75 * (x_front - x_start)
    sel = (x >= a) & (x <= b) & (W > 0)
    if sel.sum() < 5:
        return (
            math.nan,
            math.nan,
            f"the track between x={a:.4g} and {b:.4g} spans fewer than 5 cells",
        )
    if W[sel].max() >= 0.95 * len(y) * dy:
        return math.nan, math.nan, "the track fills the periodic width in the fitted range"
    coef, cov = np.polyfit(x[sel], W[sel], 1, cov=True)
    slope, se = coef[0], math.sqrt(cov[0, 0])
    psi = math.degrees(2 * math.atan(slope / 2))
    return psi, math.degrees(2 * se / (4 + slope**2) * 2), ""


def track_saturation(A, h, x, y, track, *, h0: float, Lx: float, level: float) -> str:
    """Why the avalanche's track is cut by the domain ('' if it is not): its lateral
    extent (depleted region h < 0.98 h0 or active zone A > level) reaching
    TRACK_SIDE_FRACTION of the periodic width, or the track itself reaching the outflow
    end: the rear edge of the active zone (where the measured track ends) within 10 of
    x = Lx, or the active zone gone at the end of the run (then its track runs out at the
    end). The downhill front leaving the chute does not cut the track behind it.

    A, h: the final fields (x along axis 0, y along axis 1); track = (t, x_rear, x_front).
    """
    dy = y[1] - y[0]
    Ly = len(y) * dy
    w = max(
        float(track_width(h, dy, 0.98 * h0).max()),
        float(track_width(A, dy, level, below=False).max()),
    )
    why = []
    if w >= TRACK_SIDE_FRACTION * Ly:
        why.append(
            f"the track is {w:.4g} wide, ≥ {TRACK_SIDE_FRACTION:g} of the periodic "
            f"width Ly={Ly:g} (it meets its periodic images)"
        )
    _, xu, _ = track
    xu = np.asarray(xu, float)
    if xu.size and (not np.isfinite(xu[-1]) or float(xu[-1]) >= Lx - 10.0):
        why.append(
            f"the track reaches the outflow end x={Lx:g} (the active zone "
            f"{'left the chute' if not np.isfinite(xu[-1]) else 'is at its end'})"
        )
    return "; ".join(why)
