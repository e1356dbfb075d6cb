"""Closures of the theory, written once and shared by every model.

Each function is a numba ufunc (``numba.vectorize``): it broadcasts over NumPy arrays
in plain Python *and* can be called with scalars from inside compiled (njit) right-hand
sides. Equation names refer to the ``\\label``s of Aranson & Tsimring, PRE 65, 061303
(2002); corrections follow ``shared/paper/NOTES.md``.

Contents
--------
op_reaction(rho, delta)          ρ(1−ρ)(ρ−δ)                         Eq. (op-eq1a)
slope_delta(delta0, beta, h_x)   δ = δ0 − β ∂x h                     Eq. (beta)
growth_rate(h, delta)            λ = δ − 1 − π²/(4h²)                Eq. (lambda0)
quadratic_coefficient(delta)     8(2−δ)/(3π)                         Eq. (A1)
alpha_from_mu(mu)                α = 2μ(π²−8)/π³  ≈ 0.1206 μ         Eq. (conser)
alpha_bar_from_mu(mu)            ᾱ = μ(3π²−16)/(3π³) ≈ 0.1463 μ      Eq. (A1)
source_F(z0, delta)              F(z0, δ), stable at small z0        Eq. (F1)
convection_G_tanh(z0)            G(z0), tanh fit (paper default)     Eq. (G1)
flux_f(z0)                       f = z0 (z0² + 2π²)                  Eq. (ff)
couette_delta(S, S0)             δ = S² − S0²                        Eq. (op-eq_couette1)
mohr_coulomb_delta_3d(...)       δ(y) between vertical plates        Eq. (mcc)
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "op_reaction",
    "slope_delta",
    "growth_rate",
    "quadratic_coefficient",
    "alpha_from_mu",
    "alpha_bar_from_mu",
    "source_F",
    "source_F_closed_form",
    "F_SERIES_THRESHOLD",
    "convection_G_tanh",
    "G_SMALL_Z0_SLOPE",
    "flux_f",
    "couette_delta",
    "mohr_coulomb_delta_3d",
]

_PI2 = math.pi**2
_SQRT2 = math.sqrt(2.0)

_vec2 = numba.vectorize(["float64(float64, float64)"], cache=True)
_vec1 = numba.vectorize(["float64(float64)"], cache=True)


@_vec2
def op_reaction(rho, delta):
    """Local term ρ(1−ρ)(ρ−δ) of the order-parameter equation, Eq. (op-eq1a)."""
    return rho * (1.0 - rho) * (rho - delta)


@numba.vectorize(["float64(float64, float64, float64)"], cache=True)
def slope_delta(delta0, beta, h_x):
    """Mohr–Coulomb slope parameter of a chute, δ = δ0 − β ∂x h, Eq. (beta)."""
    return delta0 - beta * h_x


@_vec2
def growth_rate(h, delta):
    """Growth rate of the most dangerous mode, λ(h, δ) = δ − 1 − π²/(4h²), Eq. (lambda0)."""
    return delta - 1.0 - _PI2 / (4.0 * h * h)


@_vec1
def quadratic_coefficient(delta):
    """Coefficient 8(2−δ)/(3π) of A² in the amplitude equation, Eq. (A1)."""
    return 8.0 * (2.0 - delta) / (3.0 * math.pi)


@_vec1
def alpha_from_mu(mu):
    """α = 2μ(π²−8)/π³ of the mass-conservation law, Eq. (conser)."""
    return 2.0 * mu * (_PI2 - 8.0) / math.pi**3


@_vec1
def alpha_bar_from_mu(mu):
    """ᾱ = μ(3π²−16)/(3π³) of the convective term of Eq. (A1) (NOTES.md: needs both
    the v_x ρ_x and v_z ρ_z parts)."""
    return mu * (3.0 * _PI2 - 16.0) / (3.0 * math.pi**3)


# --- F(z0, δ), Eq. (F1) ---------------------------------------------------------------
# The closed form cancels catastrophically for small z0 (two 3/z0 terms cancel,
# NOTES.md). Below F_SERIES_THRESHOLD we use its Taylor series F = Σ (a_k + δ b_k) z0^k,
# coefficients derived symbolically (sympy) from Eq. (F1) itself:
#   F = (δ−1) z0 + (√2/6)(2−δ) z0² − z0³/15 − (√2/180)(2−δ) z0⁴ + z0⁵/210 + …
# The series converges for z0 < 2π/√2 ≈ 4.44; truncated after z0^16 its error at the
# threshold 0.5 is ~1e-14 relative, while the closed form there loses at most ~1e-14.
F_SERIES_THRESHOLD = 0.5
_F_SERIES_A = (-1.0, 0.4714045207910317, -0.06666666666666667, -0.015713484026367724,
               0.004761904761904762, 0.0007482611441127487, -0.00031746031746031746,
               -3.741305720563743e-05, 2.0041686708353376e-05, 1.8895483437190624e-06,
               -1.2174774079535985e-06, -9.565405901171224e-08, 7.194451638896083e-08,
               4.8449957531258006e-09, -4.16523914812119e-09, -2.454390705750143e-10)
_F_SERIES_B = (1.0, -0.23570226039551584, 0.0, 0.007856742013183862, 0.0,
               -0.00037413057205637435, 0.0, 1.8706528602818716e-05, 0.0,
               -9.447741718595312e-07, 0.0, 4.782702950585612e-08, 0.0,
               -2.4224978765629003e-09, 0.0, 1.2271953528750716e-10)
_FA = np.array(_F_SERIES_A)
_FB = np.array(_F_SERIES_B)


@_vec2
def source_F_closed_form(z0, delta):
    """Eq. (F1) as printed (with s = exp(√2 z0)); inaccurate for small z0 — use
    `source_F`. Kept for tests and documentation."""
    sm1 = math.expm1(_SQRT2 * z0)
    return (6.0 / (_SQRT2 * sm1) + (2.0 * delta - 1.0) / _SQRT2
            - 2.0 * z0 / sm1 * (3.0 / sm1 + delta + 1.0))


@_vec2
def source_F(z0, delta):
    """Source term F(z0, δ) of the fluidized-depth equation, Eq. (F1).

    F = 6/(√2(s−1)) + (2δ−1)/√2 − 2z0/(s−1) · (3/(s−1) + δ + 1),  s = exp(√2 z0).
    Limits (Eq. Fz): F ≈ (δ−1) z0 for z0 ≪ 1, F → √2(δ−½) for z0 ≫ 1. Evaluated by
    its Taylor series below ``F_SERIES_THRESHOLD`` (no cancellation), in closed form
    above, and as the exact limit √2(δ−½) once exp(−√2 z0) underflows. F(0) = 0.
    """
    if z0 < F_SERIES_THRESHOLD:
        # Horner scheme in z0 for Σ_{k=1}^{16} (a_k + δ b_k) z0^k
        acc = 0.0
        for k in range(15, -1, -1):
            acc = acc * z0 + (_FA[k] + delta * _FB[k])
        return acc * z0
    if z0 > 40.0:  # e^{-√2·40} ~ 1e-25: closed form equals its limit to round-off
        return (2.0 * delta - 1.0) / _SQRT2
    sm1 = math.expm1(_SQRT2 * z0)
    return (6.0 / (_SQRT2 * sm1) + (2.0 * delta - 1.0) / _SQRT2
            - 2.0 * z0 / sm1 * (3.0 / sm1 + delta + 1.0))


G_SMALL_Z0_SLOPE = (12.0 - _PI2) / (3.0 * _SQRT2)  # ≈ 0.5021, Eq. (Gz)


@_vec1
def convection_G_tanh(z0):
    """Convection coefficient G(z0) = (π²/3) tanh((12−π²) z0 / (π²√2)), Eq. (G1).

    The paper's interpolation (always positive); the deep-layer figures were computed
    with it (NOTES.md item 4).
    """
    return _PI2 / 3.0 * math.tanh((12.0 - _PI2) / (_PI2 * _SQRT2) * z0)


@_vec1
def flux_f(z0):
    """Flux function f(z0) = z0 (z0² + 2π²), Eq. (ff): J = (μ/3) f(z0), Eq. (h2).

    Exact for the ansatz Eq. (front1), not only an interpolation (NOTES.md).
    """
    return z0 * (z0 * z0 + 2.0 * _PI2)


@_vec2
def couette_delta(S, S0):
    """Couette slope parameter δ = S² − S0², Eq. (op-eq_couette1)."""
    return S * S - S0 * S0


@numba.vectorize(["float64(float64, float64, float64, float64, float64, float64, float64)"],
                 cache=True)
def mohr_coulomb_delta_3d(y, P, sigma_xy, phi0, phi1, L, g):
    """δ(y) between two vertical plates from the 3D Mohr–Coulomb condition, Eq. (mcc).

    δ(y) = [ (g²(y+L)² + σ_xy²) / (P² − g²(y+L)² − σ_xy²) − φ0² ] / (φ1² − φ0²),
    from φ = (σ1−σ3)/(2√(σ1σ3)) (Eq. mcc3) with σ_{1,3} = P ± √(g²(y+L)² + σ_xy²).
    Valid while P² > g²(y+L)² + σ_xy² (σ3 > 0); returns inf outside.
    """
    tau2 = g * g * (y + L) * (y + L) + sigma_xy * sigma_xy
    den = P * P - tau2
    if den <= 0.0:
        return math.inf
    return (tau2 / den - phi0 * phi0) / (phi1 * phi1 - phi0 * phi0)
