"""Deep layers and the rotating drum (Sec. IV): steady drum profile, G from definitions.

* :func:`steady_drum_flux` — J(s) = Ω(s0² − s²)/2, Eq. (jj) (the steady bulk balance of
  Eq. (delta0) without the wall regularization).
* :func:`steady_drum_profile` — z0(s) from (μβ/3) f(z0) = J(s) with the full
  f(z0) = z0(z0² + 2π²), Eq. (ff) (NOTES.md item 2: the cube-root law is only its
  large-z0 limit), solved in closed form (trigonometric/hyperbolic Cardano).
* :func:`cube_root_profile` — the large-z0 law z0 = (3Ω/(2μβ))^{1/3}(s0² − s²)^{1/3}.
* :func:`steady_delta` — δ such that F(z0, δ) = 0 (F is linear in δ), the slope of a
  uniform steady fluidized layer of depth z0.
* :func:`convection_G_quadrature` — G(z0) from the paper's definitions by quadrature
  (NOTES.md items 3, 4), and :func:`build_G_definition_table`, which regenerates the
  Chebyshev table of :func:`pde_granular.closures.convection_G_definition`.
"""

from __future__ import annotations

import math

import numpy as np

from ..closures import source_F
from ..errors import check_positive, check_range

__all__ = ["steady_drum_flux", "depth_from_flux", "steady_drum_profile", "cube_root_profile", "steady_delta",
           "convection_G_quadrature", "build_G_definition_table"]

_PI2 = math.pi**2


def _check(omega, mu, beta, s0):
    check_range("omega", omega, 0.0, 1.0, low_inclusive=False)
    check_positive("mu", mu)
    check_positive("beta", beta)
    check_positive("s0", s0)


def steady_drum_flux(s, omega: float, s0: float) -> np.ndarray:
    """J(s) = Ω(s0² − s²)/2 for |s| ≤ s0, Eq. (jj) (0 outside)."""
    s = np.asarray(s, float)
    return np.where(np.abs(s) <= s0, 0.5 * omega * (s0**2 - s**2), 0.0)


def depth_from_flux(J, mu: float = 0.2, beta: float = 3.15) -> np.ndarray:
    """z0 ≥ 0 with (μβ/3) z0 (z0² + 2π²) = J (J ≥ 0; negative J gives 0).

    The cubic z0³ + p z0 = q (p = 2π² > 0) has one real root,
    z0 = 2√(p/3) sinh[asinh((3q/2p)√(3/p))/3] — free of cancellation for small q.
    """
    check_positive("mu", mu)
    check_positive("beta", beta)
    q = 3.0 / (mu * beta) * np.clip(np.asarray(J, float), 0.0, None)
    p = 2.0 * _PI2
    return 2.0 * np.sqrt(p / 3.0) * np.sinh(np.arcsinh(1.5 * q / p * np.sqrt(3.0 / p)) / 3.0)


def steady_drum_profile(s, omega: float, s0: float = 100.0, mu: float = 0.2,
                        beta: float = 3.15) -> np.ndarray:
    """Steady fluidized depth z0(s) solving (μβ/3) z0 (z0² + 2π²) = Ω(s0² − s²)/2.

    Eq. (jj) with the full f of Eq. (ff), solved by :func:`depth_from_flux`.
    """
    _check(omega, mu, beta, s0)
    return depth_from_flux(steady_drum_flux(s, omega, s0), mu, beta)


def cube_root_profile(s, omega: float, s0: float = 100.0, mu: float = 0.2,
                      beta: float = 3.15) -> np.ndarray:
    """Large-z0 limit z0 = (3Ω/(2μβ))^{1/3} (s0² − s²)^{1/3} (text after Eq. jj)."""
    _check(omega, mu, beta, s0)
    s = np.asarray(s, float)
    return np.cbrt(1.5 * omega / (mu * beta) * np.clip(s0**2 - s**2, 0.0, None))


def steady_delta(z0) -> np.ndarray:
    """δ with F(z0, δ) = 0 (F of Eq. F1 is linear in δ: F = a(z0) + δ b(z0))."""
    z0 = np.asarray(z0, float)
    a = source_F(z0, 0.0)
    b = source_F(z0, 1.0) - a
    return -a / b


def convection_G_quadrature(z0: float, n: int = 100001, depth: float = 60.0) -> float:
    """G(z0) from the paper's definitions, by quadrature.

    For ρ = 1 − [tanh((z+z0)/√8) − tanh((z−z0)/√8)]/2 (Eq. front1):
    v_x(z) = −μ ∫_{−∞}^z (1−ρ) z' dz' (Eq. vel1),
    v_z(z) = μ ∂x z0 ∫_{−∞}^z dz' ∫_{−∞}^{z'} ζ ∂_{z0}(1−ρ(ζ)) dζ (Eq. vz with the
    NOTES.md item-3 correction), and the convective integral of Eq. (barz1),
    ∫ (v_x ∂x ρ + v_z ∂z ρ) dz = −μ G(z0) ∂x z0, gives
    G = −(1/μ) ∫_{−∞}^0 [v_x ∂_{z0}ρ + (v_z/∂x z0) ∂_z ρ] dz.
    Composite Simpson on [−(z0 + depth), 0] with `n` points (cumulative Simpson for
    the inner integrals); the integrands decay like e^{−|z|/√2}. Error ~1e-13 at the
    defaults (halving the step changes G by < 1e-12).
    """
    from scipy.integrate import cumulative_simpson, simpson

    z0 = float(z0)
    a = 1.0 / math.sqrt(8.0)
    z = np.linspace(-(abs(z0) + depth), 0.0, n)
    tp = lambda y: a / np.cosh(a * y) ** 2  # noqa: E731
    u = 0.5 * (np.tanh(a * (z + z0)) - np.tanh(a * (z - z0)))  # 1 − ρ
    du_dz0 = 0.5 * (tp(z + z0) + tp(z - z0))  # ∂_{z0}(1 − ρ)
    drho_dz = -0.5 * (tp(z + z0) - tp(z - z0))
    vx = -cumulative_simpson(u * z, x=z, initial=0.0)  # per unit μ
    inner = cumulative_simpson(z * du_dz0, x=z, initial=0.0)
    vz = cumulative_simpson(inner, x=z, initial=0.0)  # per unit μ ∂x z0
    return float(-simpson(vx * (-du_dz0) + vz * drho_dz, x=z))


def build_G_definition_table(n_segments: int = 12, width: float = 5.0, n_coef: int = 24,
                             n: int = 100001) -> np.ndarray:
    """Piecewise Chebyshev coefficients of G (segment 0: of G/z0) as stored in
    :data:`pde_granular.closures.G_DEFINITION_TABLE` (takes ~5 s)."""
    from numpy.polynomial import chebyshev as C

    rows = []
    k = np.arange(n_coef)
    x = np.cos(np.pi * (k + 0.5) / n_coef)
    for j in range(n_segments):
        z = j * width + (x + 1.0) * width / 2.0
        vals = np.array([convection_G_quadrature(zi, n=n) for zi in z])
        if j == 0:
            vals = vals / z
        rows.append(C.chebfit(x, vals, n_coef - 1))
    return np.array(rows)
