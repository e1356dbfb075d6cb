"""Deep layers and the rotating drum (Sec. IV): steady drum profile, G from definitions.

* :func:`steady_drum_flux` — J(s) = Ω(s0² − s²)/2, Eq. (jj) (the steady bulk balance of
  Eq. (delta0) without the wall regularization).
* :func:`steady_drum_profile` — z0(s) from (μβ/3) f(z0) = J(s) with the full
  f(z0) = z0(z0² + 2π²), Eq. (ff) (paper-notes item 2: the cube-root law is only its
  large-z0 limit), solved in closed form (trigonometric/hyperbolic Cardano).
* :func:`cube_root_profile` — the large-z0 law z0 = (3Ω/(2μβ))^{1/3}(s0² − s²)^{1/3}.
* :func:`steady_delta` — δ such that F(z0, δ) = 0 (F is linear in δ), the slope of a
  uniform steady fluidized layer of depth z0.
* :func:`steady_drum_bvp` — the steady state of the full drum equations (z00), (delta0)
  *with* the wall regularization and the convection term, by SciPy ``solve_bvp``: the
  independent reference for the simulated steady drum (Eq. jj neglects the wall term
  and is 2 % deeper at the centre for s0 = 50, Ω = 0.1).
* :func:`convection_G_quadrature` — G(z0) from the paper's definitions by quadrature
  (paper-notes items 3, 4), and :func:`build_G_definition_table`, which regenerates the
  Chebyshev table of :func:`pde_granular.closures.convection_G_definition`.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..closures import (
    convection_G_definition,
    convection_G_tanh,
    flux_coefficient,
    source_F,
)
from ..errors import ParameterError, check_positive, check_range

__all__ = [
    "steady_drum_flux",
    "depth_from_flux",
    "steady_drum_profile",
    "cube_root_profile",
    "steady_delta",
    "steady_drum_bvp",
    "DrumSteadyState",
    "convection_G_quadrature",
    "build_G_definition_table",
]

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


def steady_drum_profile(
    s, omega: float, s0: float = 100.0, mu: float = 0.2, beta: float = 3.15
) -> np.ndarray:
    """Steady fluidized depth z0(s) solving (μβ/3) z0 (z0² + 2π²) = Ω(s0² − s²)/2.

    Eq. (jj) with the full f of Eq. (ff), solved by :func:`depth_from_flux`.
    """
    _check(omega, mu, beta, s0)
    return depth_from_flux(steady_drum_flux(s, omega, s0), mu, beta)


def cube_root_profile(
    s, omega: float, s0: float = 100.0, mu: float = 0.2, beta: float = 3.15
) -> np.ndarray:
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


@dataclasses.dataclass
class DrumSteadyState:
    """Steady drum profile from :func:`steady_drum_bvp`.

    Attributes:
        s: the collocation mesh; z0, dz0, delta: the solution on it
        sol: the SciPy ``solve_bvp`` result (``sol.sol(s)`` interpolates z0, z0')
        reference_error: max |z0| change against a solve with a 100× tighter tolerance
            (the accuracy of the reference itself)
    """

    s: np.ndarray
    z0: np.ndarray
    dz0: np.ndarray
    delta: np.ndarray
    sol: object
    reference_error: float
    params: dict

    def z0_at(self, s) -> np.ndarray:
        """z0 at the points `s` (the collocation interpolant, accurate to the tolerance)."""
        return self.sol.sol(np.asarray(s, float))[0]

    def delta_at(self, s) -> np.ndarray:
        """δ at the points `s` (from the algebraic relation of the steady equations)."""
        s = np.asarray(s, float)
        z, zp = self.sol.sol(s)
        return self._delta(s, z, zp)

    @property
    def center(self) -> float:
        """z0 at the drum centre s = 0."""
        return float(self.z0_at(0.0))

    def _delta(self, s, z, zp):
        return _drum_steady_delta(s, z, zp, **self.params)


def _regularization(s, s0, zeta0, regularization):
    zeta = np.tanh(zeta0 * (s0 - np.abs(s)))
    return 1.0 - zeta if regularization == "walls" else zeta


def _G(z, convection):
    if convection == "G1":
        return convection_G_tanh(z)
    if convection == "definition":
        return convection_G_definition(z)
    return np.zeros_like(z)


def _drum_steady_delta(s, z, zp, *, omega, s0, mu, beta, zeta0, regularization, convection):
    """δ from the steady δ equation 0 = Ω + J'' − r δ with J'' = c (f'' z0'² + f' z0''),
    z0'' eliminated with the z0 equation: δ (c f' b + r) = Ω + c f'' z0'² + c f' (μ G z0' − a),
    where F = a(z0) + δ b(z0) (F is linear in δ)."""
    c = float(flux_coefficient(mu, beta))
    a = source_F(z, 0.0)
    b = source_F(z, 1.0) - a
    fp = 3.0 * z * z + 2.0 * _PI2
    r = _regularization(s, s0, zeta0, regularization)
    return (omega + 6.0 * c * z * zp * zp + c * fp * (mu * _G(z, convection) * zp - a)) / (
        c * fp * b + r
    )


def steady_drum_bvp(
    omega: float,
    s0: float = 100.0,
    mu: float = 0.2,
    beta: float = 3.15,
    zeta0: float = 0.2,
    *,
    regularization: str = "walls",
    convection: str = "G1",
    tol: float = 1e-8,
    n: int = 2001,
    refine: bool = True,
) -> DrumSteadyState:
    r"""Steady state of the drum equations (z00), (delta0) with the wall regularization,
    as a boundary-value problem solved by SciPy ``solve_bvp``.

    The steady equations

    .. math::
        0 = z_0'' + F(z_0, \delta) - \mu G(z_0) z_0', \qquad
        0 = \Omega + J'' - r(s)\delta, \quad J = \tfrac{\mu\beta}{3} z_0 (z_0^2 + 2\pi^2),

    with z0(±s0) = 0 (hence J = 0 at the walls) reduce to one second-order ODE for z0:
    F = a(z0) + δ b(z0) is linear in δ and J'' = c(f'' z0'² + f' z0''), so (z0'', δ)
    follow from a 2×2 linear system at every s (:func:`_drum_steady_delta`). The system
    is regular: c f' b + r > 0 (b ≈ z0 → 0 at the walls, where r = 1 − ζ = 1). Without
    regularization (r = 0) δ diverges at the walls (the paper's "anomalous growth of the
    angle"), so ``regularization="none"`` is rejected. Initial guess: Eq. (jj) with the
    full f (:func:`steady_drum_profile`); if that fails (shallow layers, small Ω), the
    solution is continued in Ω (steps ≤ 10 %) from the Ω at which Eq. (jj) gives
    z0(0) = 6.

    Returns a :class:`DrumSteadyState`; its ``reference_error`` is the max change of z0
    against a re-solve at tol/100 (``refine=False``: no re-solve, reference_error NaN).
    Raises ParameterError if the solver does not converge.
    """
    from scipy.integrate import solve_bvp

    _check(omega, mu, beta, s0)
    check_positive("zeta0", zeta0)
    check_range("tol", tol, 1e-14, 1e-3)
    if regularization not in ("walls", "printed"):
        raise ParameterError(
            f"regularization={regularization!r}: the steady BVP needs 'walls' or "
            "'printed' (without the term δ diverges at the walls, where z0 → 0)"
        )
    if convection not in ("G1", "definition", "none"):
        raise ParameterError(f"convection={convection!r} must be 'G1', 'definition' or 'none'")
    params = dict(
        omega=float(omega),
        s0=float(s0),
        mu=float(mu),
        beta=float(beta),
        zeta0=float(zeta0),
        regularization=regularization,
        convection=convection,
    )

    def rhs(s, y):
        z, zp = y
        d = _drum_steady_delta(s, z, zp, **params)
        a = source_F(z, 0.0)
        b = source_F(z, 1.0) - a
        return np.vstack([zp, mu * _G(z, convection) * zp - a - b * d])

    def bc(ya, yb):
        return np.array([ya[0], yb[0]])

    def jj_guess(om):
        s = np.linspace(-s0, s0, int(n))
        z = steady_drum_profile(s, om, s0, mu, beta)
        # z0' of the Eq. (jj) profile: J' = −Ω s = c f'(z0) z0'
        zp = -om * s / (float(flux_coefficient(mu, beta)) * (3.0 * z * z + 2.0 * _PI2))
        return s, np.vstack([z, zp])

    s, y = jj_guess(omega)
    sol = solve_bvp(rhs, bc, s, y, tol=tol, max_nodes=40000)
    if sol.status != 0:
        # continuation in Ω (steps ≤ 10 %) from the Ω at which Eq. (jj) gives z0(0) = 6
        c = float(flux_coefficient(mu, beta))
        om_deep = 2.0 * c * 6.0 * (36.0 + 2.0 * _PI2) / s0**2
        if om_deep > omega:
            s, y = jj_guess(om_deep)
            k = max(1, math.ceil(math.log(om_deep / omega) / math.log(1.1)))
            for j in range(k + 1):
                params["omega"] = om_deep * (omega / om_deep) ** (j / k)
                sol = solve_bvp(rhs, bc, s, y, tol=tol, max_nodes=40000)
                if sol.status != 0:
                    break
                s, y = sol.x, sol.y
            params["omega"] = float(omega)
    if sol.status != 0:
        raise ParameterError(
            f"steady_drum_bvp did not converge for omega={omega:g}, s0={s0:g} "
            f"(tol={tol:g}): {sol.message}"
        )
    sols = [sol]
    if refine:
        s, y = sol.x, sol.y
        sol = solve_bvp(rhs, bc, s, y, tol=tol / 100.0, max_nodes=80000)
        if sol.status != 0:
            raise ParameterError(
                f"steady_drum_bvp: the refined solve (tol={tol / 100:g}) did "
                f"not converge for omega={omega:g}, s0={s0:g}: {sol.message}"
            )
        sols.append(sol)
    fine = sols[-1]
    ref_err = float(np.max(np.abs(sols[0].sol(fine.x)[0] - fine.y[0]))) if refine else math.nan
    z, zp = fine.y
    return DrumSteadyState(
        s=fine.x,
        z0=z,
        dz0=zp,
        delta=_drum_steady_delta(fine.x, z, zp, **params),
        sol=fine,
        reference_error=ref_err,
        params=params,
    )


def convection_G_quadrature(z0: float, n: int = 100001, depth: float = 60.0) -> float:
    """G(z0) from the paper's definitions, by quadrature.

    For ρ = 1 − [tanh((z+z0)/√8) − tanh((z−z0)/√8)]/2 (Eq. front1):
    v_x(z) = −μ ∫_{−∞}^z (1−ρ) z' dz' (Eq. vel1),
    v_z(z) = μ ∂x z0 ∫_{−∞}^z dz' ∫_{−∞}^{z'} ζ ∂_{z0}(1−ρ(ζ)) dζ (Eq. vz with the
    paper-notes item-3 correction), and the convective integral of Eq. (barz1),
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


def build_G_definition_table(
    n_segments: int = 12, width: float = 5.0, n_coef: int = 24, n: int = 100001
) -> np.ndarray:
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
