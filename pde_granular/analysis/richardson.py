"""Error estimates from runs at two resolutions (Richardson)."""

from __future__ import annotations

import dataclasses
import math

__all__ = ["richardson_error", "richardson_three_level", "RefinedEstimate"]


def richardson_error(
    coarse: float,
    fine: float,
    order: float,
    *,
    ratio: float = 2.0,
    of: str = "fine",
    safety: float = 1.0,
) -> float:
    """Error estimate from a run at spacing Δ (`coarse`) and Δ/`ratio` (`fine`).

    For an error C Δ^p, the fine run's error is |fine − coarse| / (ratio^p − 1) and the
    coarse run's error ratio^p times that. `order` is the *measured* order p of the
    scheme for this quantity; `safety` ≥ 1 widens the estimate for a pre-asymptotic
    regime.

    Args:
        of: ``"fine"`` or ``"coarse"``: whose error to return
    """
    if order <= 0 or ratio <= 1:
        raise ValueError("order must be > 0 and ratio > 1")
    diff = abs(fine - coarse)
    k = ratio**order
    err_fine = diff / (k - 1.0)
    err = err_fine if of == "fine" else err_fine * k
    return safety * err


@dataclasses.dataclass
class RefinedEstimate:
    """A quantity computed at spacings Δ, Δ/r, Δ/r² with an error bar for the finest.

    Attributes:
        value: the value at the finest spacing
        error: bound on |value − (its Δ → 0 limit)|: Richardson with the measured order
            (times `safety`) plus the noise of the finest value
        order: the measured order p = log(|d₁|/|d₂|)/log r (NaN if not measurable)
        extrapolated: the Richardson extrapolation to Δ → 0 (NaN if not measurable)
        values: the three values, coarse to fine
        note: how the error was obtained when the order could not be used
    """

    value: float
    error: float
    order: float
    extrapolated: float
    values: tuple
    note: str = ""
    safety: float = 1.25
    noise: float = 0.0

    def error_of(self, level: int) -> float:
        """Error bound of ``values[level]`` (0 = coarsest, 2 = finest, = ``error``):
        `safety` × |value − extrapolated| + noise, or, when the order could not be
        used, |value − finest| plus the fallback bound of the finest."""
        v = float(self.values[level])
        if level == len(self.values) - 1:
            return self.error
        if math.isfinite(self.extrapolated) and not self.note:
            return self.safety * abs(v - self.extrapolated) + self.noise
        return abs(v - float(self.values[-1])) + self.error


def richardson_three_level(
    values, *, ratio: float = 2.0, noise: float = 0.0, safety: float = 1.25, order_range=(0.5, 6.0)
) -> RefinedEstimate:
    """Error of the finest of three values at spacings Δ, Δ/r, Δ/r² from the *measured*
    order of convergence.

    With d₁ = v₂ − v₁ and d₂ = v₃ − v₂, an error C Δ^p gives p = log(d₁/d₂)/log r and
    the finest value's error |d₂|/(r^p − 1); it is multiplied by `safety` (1.25, as in
    the grid-convergence index for three grids) and `noise` (the values' own
    uncertainty, e.g. a fit's) is added. When the order cannot be measured — the
    differences at the noise level, of opposite sign, not shrinking, or p outside
    `order_range` (pre-asymptotic) — the estimate falls back to the larger difference
    |d₁| or |d₂| (plus noise) and `note` says why.
    """
    v1, v2, v3 = (float(v) for v in values)
    d1, d2 = v2 - v1, v3 - v2
    noise = float(noise) if math.isfinite(noise) else 0.0
    nan = math.nan
    vals = (v1, v2, v3)
    kw = {"safety": safety, "noise": noise}
    if not all(math.isfinite(v) for v in vals):
        return RefinedEstimate(v3, nan, nan, nan, vals, "a value is not finite", **kw)
    if max(abs(d1), abs(d2)) <= 2.0 * noise:
        return RefinedEstimate(
            v3,
            max(abs(d1), abs(d2)) + noise,
            nan,
            nan,
            vals,
            "differences between the levels at the noise level",
            **kw,
        )
    if d2 == 0.0 or d1 * d2 < 0.0 or abs(d2) >= abs(d1):
        return RefinedEstimate(
            v3,
            max(abs(d1), abs(d2)) + noise,
            nan,
            nan,
            vals,
            "not in the asymptotic range (differences "
            f"{d1:.3g}, {d2:.3g} do not shrink monotonically)",
            **kw,
        )
    p = math.log(abs(d1) / abs(d2)) / math.log(ratio)
    lo, hi = order_range
    ext = v3 + d2 / (ratio**p - 1.0)
    if not lo <= p <= hi:
        return RefinedEstimate(
            v3,
            abs(d2) + noise,
            p,
            ext,
            vals,
            f"measured order {p:.3g} outside [{lo:g}, {hi:g}]: "
            "the error is bounded by the last difference",
            **kw,
        )
    err = safety * abs(d2) / (ratio**p - 1.0) + noise
    return RefinedEstimate(v3, err, p, ext, vals, "", **kw)
