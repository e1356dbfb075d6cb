"""Couette shear flow (Sec. V A) and 3D vertical-plate shear (Sec. V B): closed forms.

Stationary Couette flow: the order parameter is the deep-layer dip profile Eq. (dip)
with δ = S² − S0² (Eq. op-eq_couette1), and the boundary stress ODE (sigma3) is at rest
when W = V(0) = S ∫_{−∞}^0 (1−ρ) dz. With t = arccosh[(2−δ)/√((δ+1)(δ−½))] the integral
is exactly √2·t (NOTES.md item 1), so

    W = √2 S arccosh[(2−δ)/√((δ+1)(δ−½))],    ½ < δ < 1,

monotone from W=0 at δ=1 (S=√(1+S0²)) to W→∞ at δ→½ (S→√(½+S0²)). The paper's
large-W asymptote Eq. (lvl) has the wrong argument; the corrected form is
W ≈ −(S/√2) ln[(S² − S0² − ½)/6].

3D shear (Sec. V B): WKB for the linearised OP equation around ρ=1 (for 1−ρ, NOTES.md
item 9): 1−ρ ∝ exp[−∫_y^{y_f} √(1−δ(y')) dy'], whose Gaussian coefficient, expanded at
the fluid/solid front y_f (where the tail starts, δ(y_f) ≈ ½), is
δ'(y_f) / (4√(1−δ(y_f))).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..errors import ParameterError, check_positive, check_range

__all__ = [
    "couette_stationary_W",
    "couette_stationary_stress",
    "couette_stationary_eps",
    "couette_asymptote_W",
    "couette_asymptote_stress",
    "couette_stationary_profile",
    "couette_stationary_deficit",
    "couette_stationary_velocity",
    "couette_required_length",
    "wkb_gaussian_coefficient",
]

_SQRT2 = math.sqrt(2.0)


def _dip_deficit(z, delta):
    """1 − ρ of Eq. (dip) (ρ_z(0)=0, ρ(−∞)=1, ½ < δ < 1, z ≤ 0), no cancellation:
    1−ρ = 6(1−δ)E / [A(1+E²) + 2(2−δ)E], E = exp(−√(1−δ)|z|), A = √((δ+1)(δ−½)).

    Uses ``theory.stationary.deep_layer_profile(z, δ, complement=True)`` (the shared
    implementation of Eq. dip) when it is available, else the same formula here.
    """
    try:
        from .stationary import deep_layer_profile  # type: ignore[attr-defined]
    except ImportError:  # pragma: no cover - shared module not present
        deep_layer_profile = None
    if deep_layer_profile is not None:
        return deep_layer_profile(z, delta, complement=True)
    z = np.asarray(z, float)
    A = math.sqrt((delta + 1.0) * (delta - 0.5))
    E = np.exp(-math.sqrt(1.0 - delta) * np.abs(z))
    return 6.0 * (1.0 - delta) * E / (A * (1.0 + E * E) + 2.0 * (2.0 - delta) * E)


def _dip_profile(z, delta):
    """ρ(z) of Eq. (dip) (see :func:`_dip_deficit`)."""
    return 1.0 - _dip_deficit(z, delta)


def _deficit_integral(delta: float) -> float:
    """∫_{−∞}^0 (1−ρ) dz of Eq. (dip) = √2 arccosh[(2−δ)/√((δ+1)(δ−½))]."""
    return _SQRT2 * math.acosh((2.0 - delta) / math.sqrt((delta + 1.0) * (delta - 0.5)))


def _check_S(S, S0):
    S0 = check_positive("S0", S0, allow_zero=True)
    lo, hi = math.sqrt(0.5 + S0 * S0), math.sqrt(1.0 + S0 * S0)
    S = check_range("S", S, lo, hi, low_inclusive=False,
                    why="stationary sliding needs ½ < δ = S²−S0² ≤ 1")
    return S, S0


def couette_stationary_W(S, S0):
    """Pulling speed W of the stationary sliding state with boundary stress S (exact).

    W = S ∫(1−ρ) dz = √2 S arccosh[(2−δ)/√((δ+1)(δ−½))], δ = S² − S0².
    """
    S, S0 = _check_S(S, S0)
    delta = S * S - S0 * S0
    if delta >= 1.0:
        return 0.0
    return S * _deficit_integral(delta)


def _W_of_eps(eps: float, S0: float) -> float:
    """W(δ−½ = eps) of the stationary relation; eps may be far below double resolution of δ."""
    S = math.sqrt(0.5 + S0 * S0 + eps)
    x = (1.5 - eps) / math.sqrt((1.5 + eps) * eps)
    return _SQRT2 * S * (math.log(x) + math.log1p(math.sqrt(1.0 - 1.0 / (x * x))))


def couette_stationary_eps(W, S0) -> float:
    """ε = δ − ½ = S² − S0² − ½ of the stationary state at pulling speed W > 0.

    Solved in log ε, so that large W (ε ~ 6 exp(−√2 W/S), e.g. 1e−44 at W=50, far below
    the double-precision resolution of δ itself) stays accurate.
    """
    S0 = check_positive("S0", S0, allow_zero=True)
    W = check_positive("W", W)
    lo, hi = -740.0, math.log(0.5)
    if _W_of_eps(math.exp(lo), S0) < W:
        raise ParameterError(f"W={W:g} is outside the range of the stationary relation (W < "
                             f"{_W_of_eps(math.exp(lo), S0):.4g} in double precision)")
    u = brentq(lambda u: _W_of_eps(math.exp(u), S0) - W, lo, hi, xtol=1e-14, maxiter=300)
    return math.exp(u)


def couette_stationary_stress(W, S0):
    """Exact stationary boundary stress S(W) of Couette flow (inverse of
    :func:`couette_stationary_W`); vectorised over W. S(0)=√(1+S0²), S(∞)=√(½+S0²)."""
    S0 = check_positive("S0", S0, allow_zero=True)
    Ws = np.atleast_1d(np.asarray(W, float))
    out = np.empty_like(Ws)
    for i, w in enumerate(Ws):
        w = check_positive("W", w, allow_zero=True)
        eps = 0.5 if w == 0.0 else couette_stationary_eps(w, S0)
        out[i] = math.sqrt(0.5 + S0 * S0 + eps)
    return out if np.ndim(W) else float(out[0])


def couette_asymptote_W(S, S0):
    """Corrected large-W asymptote (NOTES.md item 1, Eq. lvl corrected):
    W ≈ −(S/√2) ln[(S² − S0² − ½)/6], valid for δ → ½."""
    S, S0 = _check_S(S, S0)
    return -(S / _SQRT2) * math.log((S * S - S0 * S0 - 0.5) / 6.0)


def couette_asymptote_stress(W, S0):
    """S(W) from the corrected asymptote, solved for S (vectorised over W > 0).

    In ε = S²−S0²−½: W = −(S/√2) ln(ε/6), solved by brentq in ln ε ∈ (−740, ln 6).
    """
    S0 = check_positive("S0", S0, allow_zero=True)
    Ws = np.atleast_1d(np.asarray(W, float))
    out = np.empty_like(Ws)
    for i, w in enumerate(Ws):
        w = check_positive("W", w)

        def f(u):
            return -(math.sqrt(0.5 + S0 * S0 + math.exp(u)) / _SQRT2) * (u - math.log(6.0)) - w

        out[i] = math.sqrt(0.5 + S0 * S0 + math.exp(brentq(f, -740.0, math.log(6.0), xtol=1e-14)))
    return out if np.ndim(W) else float(out[0])


def couette_stationary_profile(z, S, S0):
    """Stationary ρ(z) of Couette flow: Eq. (dip) with δ = S² − S0² (z ≤ 0)."""
    S, S0 = _check_S(S, S0)
    return _dip_profile(z, S * S - S0 * S0)


def couette_stationary_deficit(z, S, S0):
    """1 − ρ(z) of the stationary state (exponentially small tail kept accurately)."""
    S, S0 = _check_S(S, S0)
    return _dip_deficit(z, S * S - S0 * S0)


def couette_stationary_velocity(z, S, S0):
    """Stationary V(z) = S ∫_{−∞}^z (1−ρ) dz' of Eq. (v1), in closed form (z ≤ 0).

    With 1−ρ = c/(A cosh(kz) + B), c = 3(1−δ), B = 2−δ, B² − A² = 9(1−δ)/2:
    ∫_z^0 (1−ρ) = 2c/(k√(B²−A²)) · artanh(r tanh(k|z|/2)), r = √((B−A)/(B+A)),
    and the total 2√2 artanh(r) = √2 arccosh(B/A) (the relation of NOTES.md item 1).
    """
    S, S0 = _check_S(S, S0)
    d = S * S - S0 * S0
    z = np.asarray(z, float)
    A = math.sqrt((d + 1.0) * (d - 0.5))
    B = 2.0 - d
    k = math.sqrt(1.0 - d)
    c = 3.0 * (1.0 - d)
    r = math.sqrt((B - A) / (B + A))
    pref = 2.0 * c / (k * math.sqrt(B * B - A * A))
    total = pref * math.atanh(r)
    part = pref * np.arctanh(r * np.tanh(k * np.abs(z) / 2.0))
    return S * (total - part)


def couette_required_length(W, S0, tol: float = 1e-8):
    """Depth L at which the stationary 1−ρ of Eq. (dip) has fallen to `tol`.

    1−ρ(−L) = 3(1−δ)/(A cosh(kL)+2−δ) = tol. Truncating the layer at z=−L with ρ=1
    changes V(0) by O(tol/k) (k = √(1−δ), the inverse decay length).
    """
    tol = check_range("tol", tol, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    W = check_positive("W", W, allow_zero=True)
    if W == 0.0:
        return 0.0
    eps = couette_stationary_eps(W, S0)
    d = 0.5 + eps
    A = math.sqrt((1.5 + eps) * eps)
    k = math.sqrt(0.5 - eps)
    arg = (3.0 * (0.5 - eps) / tol - (1.5 + eps)) / A
    return math.acosh(arg) / k if arg > 1.0 else 0.0


def wkb_gaussian_coefficient(delta_f, ddelta_f):
    """Gaussian coefficient c of 1−ρ ∝ exp[−b s − c s²], s = y_f − y (distance into
    the solid from the front y_f): c = δ'(y_f) / (4√(1−δ(y_f))) (Sec. V B, NOTES item 9)."""
    delta_f = check_range("delta_f", delta_f, high=1.0, high_inclusive=False)
    return ddelta_f / (4.0 * math.sqrt(1.0 - delta_f))
