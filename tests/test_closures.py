"""Closures of Sec. IV: F (Eq. F1), G (Eqs. Gz, G1 and from the definitions), f (Eq. ff).

References are independent: mpmath at 150 digits for F, SciPy `quad` for the integrals
of the ansatz Eq. (front1).
"""

import math

import mpmath as mp
import numba
import numpy as np
import pytest
from scipy.integrate import quad

from pde_granular.closures import (
    F_SERIES_THRESHOLD,
    G_SMALL_Z0_SLOPE,
    convection_G_definition,
    convection_G_tanh,
    flux_f,
    source_F,
    source_F_closed_form,
)
from pde_granular.theory.drum import convection_G_quadrature

SQRT8 = math.sqrt(8.0)


def F_mp(z0, delta):
    """Eq. (F1) in 150-digit arithmetic (no cancellation problem at these digits for
    z0 >= 1e-22: the cancelling terms are ~1/z0² ~ 1e44)."""
    with mp.workdps(150):
        z0 = mp.mpf(z0)
        d = mp.mpf(delta)
        s = mp.exp(mp.sqrt(2) * z0)
        return float(
            6 / (mp.sqrt(2) * (s - 1))
            + (2 * d - 1) / mp.sqrt(2)
            - 2 * z0 / (s - 1) * (3 / (s - 1) + d + 1)
        )


Z_VALUES = np.concatenate(
    [
        np.logspace(-22, -0.5, 40),
        np.linspace(0.45, 0.55, 21),
        np.linspace(0.6, 60.0, 60),
        [100.0, 300.0],
    ]
)


@pytest.mark.parametrize("delta", [-0.5, 0.0, 0.5, 0.75, 0.9999, 1.0, 1.5, 2.0, 3.0])
def test_source_F_relative_accuracy_1e12(delta):
    # Measured worst relative error over this set: 3.6e-14 (z0 just below the series
    # threshold 0.5, δ = 1). Where F has a root in z0 (0.5 < δ < 1) the relative error
    # is ill-conditioned; an absolute floor of 1e-15·(1+|δ|) (round-off of the O(1)
    # terms of Eq. F1) covers the few points near it.
    for z0 in Z_VALUES:
        ref = F_mp(z0, delta)
        val = float(source_F(z0, delta))
        assert abs(val - ref) <= 1e-12 * abs(ref) + 1e-15 * (1 + abs(delta)) * (z0 > 0.5), (
            z0,
            delta,
            val,
            ref,
        )


def test_source_F_tiny_z0_keeps_relative_accuracy():
    # quiescent drum phases: z0 ~ 1e-20; F = (δ−1) z0 to leading order (Eq. Fz)
    for delta in (0.3, 0.99, 1.2):
        for z0 in (1e-20, 1e-100, 1e-300):
            assert float(source_F(z0, delta)) == pytest.approx((delta - 1) * z0, rel=1e-12)
    # at δ = 1 the linear term vanishes: F = (√2/6) z0² (series coefficient a2 + b2)
    assert float(source_F(1e-10, 1.0)) == pytest.approx(math.sqrt(2) / 6 * 1e-20, rel=1e-9)
    assert source_F(0.0, 0.7) == 0.0


def test_closed_form_cancels_but_series_does_not():
    # the printed closed form loses all digits at small z0 (paper-notes), the closure not
    z0, delta = 1e-9, 0.75
    ref = F_mp(z0, delta)
    assert abs(source_F_closed_form(z0, delta) - ref) > 1e-3 * abs(ref)
    assert abs(source_F(z0, delta) - ref) < 1e-14 * abs(ref)


def test_source_F_continuous_across_switch():
    eps = 1e-14  # |F'| < 1, so the true change over 2 eps is < 2e-14
    for delta in (0.0, 0.75, 1.0, 2.0):
        below = float(source_F(F_SERIES_THRESHOLD - eps, delta))
        above = float(source_F(F_SERIES_THRESHOLD + eps, delta))
        assert abs(above - below) < 1e-13 * max(1, abs(above))


def test_source_F_large_z0_limit():
    # Eq. (Fz): F → √2(δ−½); at δ = ½ the exponentially small remainder survives
    assert float(source_F(50.0, 0.8)) == pytest.approx(math.sqrt(2) * 0.3, rel=1e-14)
    ref = F_mp(45.0, 0.5)
    assert ref < 0 and float(source_F(45.0, 0.5)) == pytest.approx(ref, rel=1e-12)


def _u(z, z0):
    """1 − ρ for the ansatz Eq. (front1)."""
    return 0.5 * (math.tanh((z + z0) / SQRT8) - math.tanh((z - z0) / SQRT8))


@pytest.mark.parametrize("z0", [0.05, 0.7, 3.0, 12.0])
def test_flux_f_is_exact_for_the_ansatz(z0):
    # f(z0) = (3/μ) J with J = μ ∫ z² (1−ρ) dz (Eq. j), and z̄ = ∫(1−ρ) dz = z0 (Eq. barz)
    lo = -(z0 + 80.0)
    J, _ = quad(lambda z: z * z * _u(z, z0), lo, 0.0, epsabs=1e-13, epsrel=1e-13, limit=200)
    zbar, _ = quad(lambda z: _u(z, z0), lo, 0.0, epsabs=1e-13, epsrel=1e-13, limit=200)
    assert 3 * J == pytest.approx(float(flux_f(z0)), rel=1e-10)
    assert zbar == pytest.approx(z0, rel=1e-10)


def test_G1_limits():
    # Eq. (Gz): G ≈ 0.5021 z0 for z0 ≪ 1, π²/3 for z0 ≫ 1 — the fit Eq. (G1) has both
    assert G_SMALL_Z0_SLOPE == pytest.approx(0.5021, abs=1e-4)
    assert float(convection_G_tanh(1e-8)) == pytest.approx(G_SMALL_Z0_SLOPE * 1e-8, rel=1e-12)
    assert float(convection_G_tanh(200.0)) == pytest.approx(math.pi**2 / 3, rel=1e-14)


def G_nested_quad(z0):
    """G from the definitions with nested SciPy quad (independent of the Simpson code)."""
    a = 1 / SQRT8
    tp = lambda y: a / math.cosh(a * y) ** 2  # noqa: E731
    du = lambda z: 0.5 * (tp(z + z0) + tp(z - z0))  # ∂_{z0}(1−ρ)  # noqa: E731
    lo = -(z0 + 50.0)
    vx = lambda z: -quad(lambda y: _u(y, z0) * y, lo, z, epsabs=1e-13, epsrel=1e-11, limit=200)[0]  # noqa: E731

    def vz(z):
        return quad(lambda y: (z - y) * y * du(y), lo, z, epsabs=1e-13, epsrel=1e-11, limit=200)[0]

    drho_dz = lambda z: -0.5 * (tp(z + z0) - tp(z - z0))  # noqa: E731
    val, _ = quad(
        lambda z: vx(z) * (-du(z)) + vz(z) * drho_dz(z),
        lo,
        0.0,
        epsabs=1e-12,
        epsrel=1e-11,
        limit=200,
    )
    return -val


@pytest.mark.parametrize("z0", [1.0, 5.0])
def test_G_quadrature_matches_nested_quad(z0):
    # two independent quadratures of the same definition; measured agreement ~1e-12
    assert convection_G_quadrature(z0) == pytest.approx(G_nested_quad(z0), abs=1e-9)


def test_G_quadrature_converged():
    for z0 in (0.5, 2.83, 10.0):
        assert (
            abs(convection_G_quadrature(z0, n=50001) - convection_G_quadrature(z0, n=100001))
            < 1e-11
        )


def test_G_definition_table_matches_quadrature():
    # the stored piecewise-Chebyshev table vs direct quadrature; measured max 5e-13
    rng = np.random.default_rng(4)
    for z0 in np.concatenate([rng.uniform(0, 60, 25), [0.013, 4.999, 5.0, 5.001, 59.99]]):
        assert float(convection_G_definition(z0)) == pytest.approx(
            convection_G_quadrature(z0), abs=2e-12
        ), z0


def test_G_definition_properties():
    # paper-notes item 4: small-z0 slope of Eq. (Gz), sign change near 2.83, → −π²/3
    assert float(convection_G_definition(1e-20)) == pytest.approx(
        G_SMALL_Z0_SLOPE * 1e-20, rel=1e-9
    )
    assert float(convection_G_definition(2.8)) > 0 > float(convection_G_definition(2.86))
    assert float(convection_G_definition(80.0)) == pytest.approx(-(math.pi**2) / 3, rel=1e-12)
    assert float(convection_G_definition(-1.3)) == -float(convection_G_definition(1.3))


def test_closures_callable_from_njit():
    @numba.njit
    def use(z):
        return source_F(z, 0.75) + convection_G_definition(z) + convection_G_tanh(z) + flux_f(z)

    z = 1.7
    ref = (
        float(source_F(z, 0.75))
        + float(convection_G_definition(z))
        + float(convection_G_tanh(z))
        + float(flux_f(z))
    )
    assert use(z) == pytest.approx(ref, rel=1e-15)


def test_G_table_regenerates():
    # the stored table is what build_G_definition_table computes (first segment)
    from pde_granular.closures import G_DEFINITION_TABLE
    from pde_granular.theory.drum import build_G_definition_table

    row = build_G_definition_table(n_segments=1)[0]
    assert np.max(np.abs(row - G_DEFINITION_TABLE[0])) < 1e-12


def test_flux_coefficient_and_couette_laws():
    """μβ/3, δ = S² − S0² and Ṡ = Γ(W − S·∫u), scalars and arrays, and inside njit."""
    from pde_granular.closures import couette_delta, couette_stress_rate, flux_coefficient

    assert flux_coefficient(0.6, 0.25) == pytest.approx(0.05, rel=1e-15)
    assert couette_delta(0.8, 0.1) == pytest.approx(0.63, rel=1e-15)
    S = np.array([0.5, 1.0])
    np.testing.assert_allclose(couette_stress_rate(S, 2.0, 5.0, 0.01), [0.04, 0.03], rtol=1e-14)

    @numba.njit
    def inside(S, deficit):
        return couette_stress_rate(S, deficit, 5.0, 0.01) + flux_coefficient(3.0, 1.0)

    assert inside(1.0, 3.0) == pytest.approx(0.02 + 1.0, rel=1e-14)


def test_closures_import_compiles_nothing():
    """The ufuncs are lazy: importing the module compiles (or loads) no machine code."""
    import subprocess
    import sys

    code = (
        "import pde_granular.closures as c\n"
        "print(sum(len(f.types) for f in (c.op_reaction, c.source_F, c.convection_G_definition)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "0"
