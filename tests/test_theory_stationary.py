"""Tests of pde_granular.theory.stationary (Sec. II–III A) and its scenes.

Every closed form / quadrature is compared with an independent computation: plain
SciPy shooting (solve_ivp on ρ itself, no change of variables), solve_bvp, adaptive
quad, mpmath at 40 digits, finite-difference residuals or eigenvalues. Tolerances are
a few times the measured differences (stated next to each).
"""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from scipy import integrate, linalg, optimize

from pde_granular.closures import growth_rate, quadratic_coefficient
from pde_granular.errors import ParameterError
from pde_granular.scenes import RunContext, run_scene
from pde_granular.theory import (
    decay_length,
    deep_layer_critical_flux,
    deep_layer_flux,
    deep_layer_profile,
    existence_thickness,
    flux_envelope,
    flux_thickness_curve,
    front_speed,
    neutral_thickness,
    stationary_profiles,
    thickness_of_surface_value,
    velocity_profile,
)
from pde_granular.theory import stationary as st

SQ2 = math.sqrt(2.0)


# ---------------------------------------------------------------------------- helpers
def shoot_h(rho0, delta, rtol=1e-13):
    """Independent thickness h(ρ0): integrate ρ'' = ρ(1−ρ)(δ−ρ) from the surface
    (ρ=ρ0, ρ'=0) downward until ρ = 1 (plain variables, no tricks)."""

    def rhs(_, y):
        r = y[0]
        return [y[1], r * (1 - r) * (delta - r)]

    def hit(_, y):
        return y[0] - 1.0

    hit.terminal, hit.direction = True, 1
    sol = integrate.solve_ivp(
        rhs, (0, 400), [rho0, 0.0], method="DOP853", rtol=rtol, atol=1e-14 * rho0, events=hit
    )
    return sol.t_events[0][0] if sol.t_events[0].size else math.inf


def shoot_hs(delta, bracket):
    res = optimize.minimize_scalar(
        lambda r: shoot_h(r, delta),
        bounds=bracket,
        method="bounded",
        options={"xatol": 1e-10 * bracket[1]},
    )
    return res.fun


def mp_h(rho0, delta, dps=40):
    """h(ρ0) of Eq. (hmin) with mpmath tanh-sinh at `dps` digits."""
    mp.mp.dps = dps
    d, r0 = mp.mpf(delta), mp.mpf(rho0)

    def Q(r):  # (P(ρ)−P(ρ0))/(ρ−ρ0), exact polynomial division
        return (
            (r**3 + r * r * r0 + r * r0 * r0 + r0**3) / 2
            - 2 * (d + 1) / 3 * (r * r + r * r0 + r0 * r0)
            + d * (r + r0)
        )

    f = lambda s: 2 * mp.sqrt(1 - r0) / mp.sqrt(Q(r0 + (1 - r0) * s * s))  # noqa: E731
    return float(mp.quad(f, [0, mp.mpf("1e-4"), mp.mpf("0.01"), 0.5, mp.mpf("0.99"), 1]))


# ---------------------------------------------------------------------------- Sec. II
def test_front_speed_solves_travelling_wave():
    # ρ = 1/(1+e^{ξ/√2}), ξ = x − Vt solves −Vρ' = ρ'' + ρ(1−ρ)(ρ−δ) exactly iff
    # V = front_speed(δ); residual by centred differences, O(dξ²) ~ 1e-9
    xi = np.linspace(-15, 15, 3001)
    dxi = xi[1] - xi[0]
    r = 1 / (1 + np.exp(xi / SQ2))
    r1 = np.gradient(r, dxi)
    r2 = np.gradient(r1, dxi)
    for delta in (0.05, 0.3, 0.5, 0.8, 0.95):
        V = front_speed(delta)
        res = -V * r1 - r2 - r * (1 - r) * (r - delta)
        assert np.max(np.abs(res[5:-5])) < 1e-5
        res_wrong = -(V + 0.01) * r1 - r2 - r * (1 - r) * (r - delta)
        assert np.max(np.abs(res_wrong[5:-5])) > 1e-3
    assert front_speed(0.5) == 0.0
    np.testing.assert_allclose(front_speed(np.array([0.1, 0.9])), [0.8 / SQ2, -0.8 / SQ2])


def test_neutral_thickness_is_zero_of_fd_eigenvalue():
    # largest eigenvalue of ∂z² + δ − 1 on (−h, 0), ρ=1 at −h (Dirichlet for 1−ρ), ∂zρ=0 at 0;
    # second-order FD with n=4000: relative error of λ ~ 1e-7
    for delta in (1.2, 2.0, 5.0):
        h = neutral_thickness(delta)
        n = 4000
        dz = h / n  # n cells; Neumann at z=0 by mirror, Dirichlet at z=-h by odd ghost
        main = np.full(n, -2.0 / dz**2)
        main[0] = -1.0 / dz**2  # Neumann (mirror) at the surface
        main[-1] = -3.0 / dz**2  # Dirichlet at the bottom face (cell-centred)
        off = np.full(n - 1, 1.0 / dz**2)
        lam = linalg.eigvalsh_tridiagonal(main, off, select="i", select_range=(n - 1, n - 1))[0]
        assert abs(lam + delta - 1) < 1e-5 * (delta - 1)


# ---------------------------------------------------------------------------- Eq. (hmin)
@pytest.mark.parametrize(
    "delta,rho0",
    [(0.5 + 1e-6, 5e-4), (0.6, 1e-8), (0.6, 0.3), (0.9, 0.7), (1.0, 0.5), (1.5, 0.95), (3.0, 1e-3)],
)
def test_thickness_of_surface_value_vs_mpmath(delta, rho0):
    # measured: < 3e-16 relative (mpmath 40 digits)
    assert thickness_of_surface_value(rho0, delta) == pytest.approx(mp_h(rho0, delta), rel=1e-13)


@pytest.mark.parametrize("delta", [0.55, 0.75, 0.95, 1.3, 1.8])
def test_existence_thickness_vs_shooting(delta):
    # independent: minimum over ρ0 of the shooting distance to ρ=1; measured ≤ 4e-14
    hs, ts = st._h_min(delta)
    rho_s = float(st._surface(delta, np.array([ts]))[0][0])
    ref = shoot_hs(delta, (0.7 * rho_s, min(1.3 * rho_s, 0.999 * st._consts(delta).S)))
    assert existence_thickness(delta) == pytest.approx(ref, rel=1e-10)


@pytest.mark.parametrize("delta", [0.5 + 1e-6, 1 - 1e-6])
def test_existence_thickness_edge_values(delta):
    # extreme parameters, 1e-6 from both ends of the bistable range: accurate, not an
    # error (shooting agrees to 1.2e-10 at δ=½+1e-6, limited by the shooting near the
    # saddles; mpmath to 3e-16)
    hs, ts = st._h_min(delta)
    rho_s = float(st._surface(delta, np.array([ts]))[0][0])
    ref = shoot_hs(delta, (0.8 * rho_s, min(1.2 * rho_s, 0.9999 * st._consts(delta).S)))
    assert existence_thickness(delta) == pytest.approx(ref, rel=1e-9)
    # mpmath at the minimiser
    assert hs == pytest.approx(mp_h(rho_s, delta, dps=50), rel=1e-12)


def test_existence_thickness_log_law():
    # h_s = −√2 ln(δ−½) + C + O(√(δ−½)); numerically C = √2 ln 12 (measured to 2e-12);
    # the correction is ≈ −1.6 √ε (measured), so |h_s − √2 ln(12/ε)| < 2 √ε
    for eps_nominal in (1e-4, 1e-6, 1e-8, 1e-10, 1e-12):
        d = 0.5 + eps_nominal
        eps = d - 0.5  # exact floating-point distance
        diff = existence_thickness(d) - SQ2 * math.log(12.0 / eps)
        assert -2 * math.sqrt(eps) < diff < 0


def test_existence_thickness_equals_hc_for_delta_ge_2():
    for delta in (2.0, 2.5, 4.0):
        assert existence_thickness(delta) == neutral_thickness(delta)
        # h(ρ0) decreases monotonically toward h_c: no thinner flow exists
        rho0 = np.linspace(0.01, 0.999, 60)
        hh = thickness_of_surface_value(rho0, delta)
        assert np.all(np.diff(hh) < 0) and np.all(hh > neutral_thickness(delta))
    # for δ < 2 a bistable band h_s < h < h_c exists
    for delta in (1.2, 1.9):
        assert existence_thickness(delta) < neutral_thickness(delta) * (1 - 1e-6)
    np.testing.assert_allclose(
        existence_thickness([0.6, 3.0]),
        [existence_thickness(0.6), neutral_thickness(3.0)],
        rtol=1e-15,
    )


# ---------------------------------------------------------------------------- profiles
def _bvp_check(delta, h, prof):
    """solve_bvp from a guess 10 % away from our profile; returns (ρ(0), J/μ)."""
    z = np.linspace(-h, 0, 400)
    w_guess = 1.1 * np.interp(z, prof.z, prof.one_minus_rho)
    w_guess = np.clip(w_guess, 0, 1)
    y = np.vstack([1 - w_guess, -np.gradient(w_guess, z)])

    def f(z, y):
        r = y[0]
        return np.vstack([y[1], r * (1 - r) * (delta - r)])

    def bc(ya, yb):
        return np.array([ya[0] - 1.0, yb[1]])

    sol = integrate.solve_bvp(f, bc, z, y, tol=1e-10, max_nodes=200000)
    assert sol.success, sol.message
    J = integrate.quad(
        lambda s: s * s * (1 - sol.sol(s)[0]), -h, 0, epsabs=0, epsrel=1e-12, limit=200
    )[0]
    return sol.sol(0.0)[0], J


@pytest.mark.parametrize(
    "delta,h,nsol", [(0.7, 8.0, 2), (1.5, 2.15, 2), (1.5, 3.0, 1), (3.0, 1.3, 1)]
)
def test_stationary_profiles_vs_solve_bvp(delta, h, nsol):
    profs = stationary_profiles(delta, h)
    assert len(profs) == nsol
    assert [p.stable for p in profs] == [True] + [False] * (nsol - 1)
    if nsol == 2:  # lower branch: smaller ρ(0), larger J
        assert profs[0].rho_surface < profs[1].rho_surface
        assert profs[0].flux_over_mu > profs[1].flux_over_mu
    for p in profs:
        assert p.z[0] == pytest.approx(-h, rel=1e-9) and p.z[-1] == 0.0
        assert p.error_estimate < 1e-7
        np.testing.assert_allclose(1 - p.rho, p.one_minus_rho, atol=1e-13)
        r0, J = _bvp_check(delta, h, p)
        # solve_bvp tol=1e-10: measured agreement ≤ 2.5e-10 on ρ(0), ≤ 2.6e-9 relative on J
        assert r0 == pytest.approx(p.rho_surface, rel=1e-7, abs=1e-9)
        assert J == pytest.approx(p.flux_over_mu, rel=1e-7)
        # J from the returned samples (Simpson) agrees with the integrated J
        Js = integrate.simpson(p.z**2 * p.one_minus_rho, x=p.z)
        assert Js == pytest.approx(p.flux_over_mu, rel=1e-6)


def test_no_profile_below_hs_and_profiles_at_edges():
    assert stationary_profiles(0.7, 0.99 * existence_thickness(0.7)) == []
    assert stationary_profiles(3.0, 0.999 * neutral_thickness(3.0)) == []
    # δ = ½ + 1e-6 and 1 − 1e-6: profiles exist and ρ(0) is the exact root: mpmath gives
    # h(ρ0) = h to 4e-16; the plain shooting, which passes the saddles, only to 1e-7 here
    for delta, h in ((0.5 + 1e-6, 25.0), (1 - 1e-6, 4.0)):
        profs = stationary_profiles(delta, h)
        assert len(profs) == 2
        for p in profs:
            assert mp_h(p.rho_surface, delta, dps=50) == pytest.approx(h, rel=1e-13)
            assert shoot_h(p.rho_surface, delta) == pytest.approx(h, rel=1e-6)
            assert p.error_estimate < 1e-7


def test_bifurcation_just_above_hc():
    # The bifurcation from ρ ≡ 1 at h_c is transcritical: the one-mode amplitude equation
    # (A1), ∂tA = λA + 8(2−δ)/(3π) A², ρ = 1 − A cos(πz/2h), gives the stationary
    # A = 1 − ρ(0) = −λ/c, linear in h − h_c (exact at leading order: the quadratic
    # coefficient is the projection onto the critical mode). Measured relative
    # deviation ≈ 0.5·A, i.e. 2e-6 at h − h_c = 1e-6 h_c.
    for delta, sign in ((3.0, +1), (1.5, -1)):
        hc = neutral_thickness(delta)
        for e in (1e-4, 1e-6):
            h = hc * (1 + sign * e)
            profs = stationary_profiles(delta, h)
            if delta > 2:  # supercritical: a single (stable) branch just above h_c
                assert len(profs) == 1 and profs[0].stable
                p = profs[0]
            else:  # subcritical: the unstable upper branch just below h_c
                assert len(profs) == 2 and not profs[1].stable
                p = profs[1]
            A_theory = -growth_rate(h, delta) / quadratic_coefficient(delta)
            assert 1 - p.rho_surface == pytest.approx(A_theory, rel=5e-3 if e > 1e-5 else 1e-4)
    # just above h_c, 1 < δ < 2: only the lower branch survives
    assert len(stationary_profiles(1.5, neutral_thickness(1.5) * (1 + 1e-6))) == 1


def test_upper_branch_tends_to_deep_layer():
    # the near-surface flow of a very thick layer is Eq. (dip): J → deep_layer_flux(δ)
    # (difference ∝ e^{−h/d_s}: measured 3e-11 relative at h=60, δ=0.75)
    for delta in (0.6, 0.75):
        up = stationary_profiles(delta, 60.0)[1]
        assert up.flux_over_mu == pytest.approx(deep_layer_flux(delta), rel=1e-8)
        z = up.z[up.z > -15]
        np.testing.assert_allclose(
            np.interp(z, up.z, up.one_minus_rho),
            deep_layer_profile(z, delta, complement=True),
            atol=1e-8,
        )


def test_flux_thickness_curve():
    c = flux_thickness_curve(0.7, h_max=12.0, n=15)
    low, up = c["lower"], c["upper"]
    assert low["h"][0] == pytest.approx(c["h_s"], rel=1e-12) and up["h"][0] == pytest.approx(
        c["h_s"]
    )
    assert low["h"][-1] == pytest.approx(12.0, rel=1e-8) and up["h"][-1] == pytest.approx(
        12.0, rel=1e-8
    )
    # the two branches: at equal h, the lower one carries more flux
    for hq in (6.0, 10.0):
        assert np.interp(hq, low["h"], low["flux_over_mu"]) > np.interp(
            hq, up["h"], up["flux_over_mu"]
        )
    # fold: the point at h_s is the minimum flux of the whole curve among these samples
    assert up["flux_over_mu"][-1] < c["deep_flux"]
    # a point of the curve against an independent BVP solution
    i = 7
    p = stationary_profiles(0.7, float(low["h"][i]))[0]
    assert p.flux_over_mu == pytest.approx(low["flux_over_mu"][i], rel=1e-8)
    c2 = flux_thickness_curve(1.5, h_max=6.0, n=10)
    assert c2["upper"]["h"][-1] == neutral_thickness(1.5) and c2["upper"]["flux_over_mu"][-1] == 0
    c3 = flux_thickness_curve(3.0, h_max=3.0, n=10)
    assert c3["upper"] is None and c3["lower"]["h"][0] == neutral_thickness(3.0)


def test_flux_envelope():
    # at the tangent point J(h_e, δ) is stationary in δ: J(δ±ε) − J(δ) = O(ε²), same sign
    delta = 0.8
    h_e, J_e, err = flux_envelope(delta)
    assert 10 < h_e < 20 and err < 1e-4 * h_e
    J = {
        d: stationary_profiles(d, h_e, npts=3)[-1].flux_over_mu
        for d in (delta - 2e-3, delta, delta + 2e-3)
    }
    assert J[delta] == pytest.approx(J_e, rel=1e-10)
    slope = (J[delta + 2e-3] - J[delta - 2e-3]) / 4e-3
    curv = (J[delta + 2e-3] - 2 * J[delta] + J[delta - 2e-3]) / 4e-6
    assert abs(slope) < 1e-3 * abs(curv)  # zero derivative up to the O(ε²) FD error
    # below h_e the upper branch has ∂J/∂δ < 0 (unstable to slope perturbations), above > 0
    for h, sgn in ((0.8 * h_e, -1), (1.3 * h_e, 1)):
        Jp, Jm = (
            stationary_profiles(d, h, npts=3)[-1].flux_over_mu for d in (delta + 1e-3, delta - 1e-3)
        )
        assert np.sign(Jp - Jm) == sgn


# ---------------------------------------------------------------------------- Eq. (dip)
def test_deep_layer_profile_solves_ode():
    for delta in (0.51, 0.7283, 0.95):
        z = np.linspace(-30, 0, 30001)
        dz = z[1] - z[0]
        r = deep_layer_profile(z, delta)
        w = deep_layer_profile(z, delta, complement=True)
        np.testing.assert_allclose(1 - r, w, atol=2e-16)
        res = np.gradient(np.gradient(r, dz), dz) + r * (1 - r) * (r - delta)
        assert np.max(np.abs(res[3:-3])) < 1e-6  # O(dz²) = 1e-6
        # ρ_z(0) = 0 (even in z), ρ(−∞) = 1, exponential tail e^{−|z|/d_s}
        # (the first correction to the tail is relative O(e^{-|z|/d_s}): fit far down)
        zt = np.linspace(-80, -76, 200)
        slope = np.polyfit(zt, np.log(deep_layer_profile(zt, delta, complement=True)), 1)[0]
        assert 1 / slope == pytest.approx(decay_length(delta), rel=1e-6)
    # the far tail does not underflow to a wrong value and has no cancellation
    w = deep_layer_profile(np.array([-600.0, -2000.0]), 0.75, complement=True)
    assert w[0] > 0 and w[1] == 0.0
    assert w[0] == pytest.approx(6 * 0.25 * math.exp(-300) / math.sqrt(1.75 * 0.25), rel=1e-12)


@pytest.mark.parametrize("delta", [0.5 + 1e-6, 0.6, 0.7283, 0.9, 1 - 1e-6])
def test_deep_layer_integrals(delta):
    # paper-notes: ∫(1−ρ) dz = √2 arccosh[(2−δ)/√((δ+1)(δ−½))]; J/μ closed form vs quad
    # (measured ≤ 4e-16 relative)
    w = lambda z: deep_layer_profile(z, delta, complement=True)  # noqa: E731
    ds = 1 / math.sqrt(1 - delta)
    brk = [-50 * ds, -10 * ds, -30.0, -10.0]
    brk = sorted(b for b in brk if b < 0)
    I0 = sum(
        integrate.quad(w, a, b, epsabs=0, epsrel=1e-13, limit=400)[0]
        for a, b in zip([-np.inf] + brk, brk + [0.0])
    )
    J = sum(
        integrate.quad(lambda z: z * z * w(z), a, b, epsabs=0, epsrel=1e-13, limit=400)[0]
        for a, b in zip([-np.inf] + brk, brk + [0.0])
    )
    t = math.acosh((2 - delta) / math.sqrt((delta + 1) * (delta - 0.5)))
    assert I0 == pytest.approx(SQ2 * t, rel=1e-10)
    assert deep_layer_flux(delta) == pytest.approx(J, rel=1e-10)


def test_deep_layer_critical_flux():
    Jc, dc = deep_layer_critical_flux()
    assert dc == pytest.approx(0.7283, abs=5e-5)  # paper-notes: 0.7283…
    d = np.linspace(dc - 0.05, dc + 0.05, 2001)
    J = deep_layer_flux(d)
    assert J.min() >= Jc * (1 - 1e-14)
    assert d[np.argmin(J)] == pytest.approx(dc, abs=1e-4)
    # J ≈ J_c + const (δ−δ_c)² near the minimum (Sec. III A)
    e = np.array([1e-3, 2e-3])
    ratio = (deep_layer_flux(dc + e[1]) - Jc) / (deep_layer_flux(dc + e[0]) - Jc)
    assert ratio == pytest.approx(4.0, rel=1e-2)
    # limits of Eq. (jvsd): J ∝ 1/√(1−δ) for δ → 1
    r = deep_layer_flux(1 - 1e-8) / deep_layer_flux(1 - 1e-6)
    assert r == pytest.approx(10.0, rel=1e-3)


# ---------------------------------------------------------------------------- Eq. (vel)
def test_velocity_profile():
    delta, mu = 0.7, 0.4
    w = lambda z: deep_layer_profile(z, delta, complement=True)  # noqa: E731
    v0 = mu * integrate.quad(lambda z: -z * w(z), -np.inf, 0, epsabs=0, epsrel=1e-13)[0]
    errs = []
    for n in (2001, 4001):
        z = np.linspace(-80, 0, n)
        v = velocity_profile(z, None, mu, one_minus_rho=w(z))
        assert v[0] == 0.0 and np.all(np.diff(v) >= 0)
        errs.append(abs(v[-1] - v0) / v0)
        v_rho = velocity_profile(z, deep_layer_profile(z, delta), mu)
        assert v_rho[-1] == pytest.approx(v[-1], rel=1e-12)
    assert errs[1] < 1e-9 and errs[0] / errs[1] > 10  # fourth order (measured ratio ~16)
    # shallow layer: v(0) = μ ∫ (1−ρ)|z| dz and J = ∫ v dz = μ ∫ z²(1−ρ) dz (Eq. j)
    p = stationary_profiles(1.5, 3.0)[0]
    v = velocity_profile(p.z, p.rho, 1.0)
    assert integrate.simpson(v, x=p.z) == pytest.approx(p.flux_over_mu, rel=1e-6)


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "call,match",
    [
        (lambda: front_speed(1.5), r"delta=1\.5 is outside the allowed range \(0, 1\)"),
        (lambda: front_speed("x"), "delta must be a real number"),
        (lambda: front_speed([0.2, -0.1]), "delta=-0.1"),
        (lambda: neutral_thickness(0.9), r"delta=0\.9 .*\(1, inf\)"),
        (lambda: existence_thickness(0.5), r"delta=0\.5 .*\(0\.5, inf\)"),
        (lambda: existence_thickness(float("nan")), "delta must be finite"),
        (lambda: stationary_profiles(0.7, -1.0), "h=-1"),
        (lambda: stationary_profiles(0.4, 5.0), "delta=0.4"),
        (lambda: stationary_profiles(0.7, 5000.0), "h=5000 is too large"),
        (lambda: stationary_profiles(0.7, 5.0, npts=2), "npts"),
        (lambda: thickness_of_surface_value(0.5, 0.6), "rho0=0.5"),
        (lambda: flux_thickness_curve(0.7, h_max=3.0), "h_max=3"),
        (lambda: deep_layer_profile(1.0, 0.7), "z=1"),
        (lambda: deep_layer_flux(1.0), r"delta=1 .*\(0\.5, 1\)"),
        (lambda: decay_length(0.3), "delta=0.3"),
        (lambda: flux_envelope(0.7), r"delta=0\.7 .*delta_c<delta<1"),
        (lambda: velocity_profile([0, -1, -2], [1, 1, 1], 1.0), "strictly increasing"),
        (lambda: velocity_profile([-2, -1, 0], [1, 1, 1], -1.0), "mu=-1"),
        (lambda: velocity_profile([-2, -1, 0], [1, 1], 1.0), "shape"),
        (lambda: velocity_profile([-2, -1, 0], [1, 1.5, 1], 1.0), "0 <= rho <= 1"),
    ],
)
def test_bad_inputs(call, match):
    with pytest.raises(ParameterError, match=match):
        call()


# ---------------------------------------------------------------------------- scenes
def test_scenes(tmp_path):
    r = run_scene("stability-diagram", {}, RunContext(outdir=tmp_path), quick=True)
    assert len(r["delta"]) == len(r["h_c"]) == len(r["h_s"]) == 60
    assert r["error_estimate"] < 1e-10
    assert r["log_law_constant"] == pytest.approx(SQ2 * math.log(12), abs=1e-8)
    assert (tmp_path / "stability_diagram.png").stat().st_size > 1000
    assert r["status"] == "agrees" and len(r["checks"]) == len(r["check_deltas"])
    # the envelope (∂J/∂δ = 0, seconds per point) is tested in test_flux_envelope
    r = run_scene(
        "flux-thickness",
        {"deltas": [0.55, 0.6, 1.1], "n": 8, "n_envelope": 0},
        RunContext(outdir=tmp_path),
        quick=True,
    )
    assert r["critical_delta"] == pytest.approx(0.7283, abs=5e-5)
    assert r["curve_error_estimate"] < 1e-8 and r["error_estimate"] < 1e-8
    assert len(r["envelope_h"]) == 0 and len(r["curves"][0]["lower_h"]) == 8
    assert len(r["curves"]) == 3 and (tmp_path / "flux_thickness.png").exists()
    assert r["status"] == "agrees"
    assert {c["quantity"] for c in r["checks"]} >= {
        "flux_s(delta=0.55)",
        "critical_delta",
        "deep_flux(delta=0.95)",
    }
    r = run_scene("velocity-profile", {"delta": 0.6}, RunContext(outdir=tmp_path))
    assert r["decay_length"] == pytest.approx(1 / math.sqrt(0.4))
    # the (1+|z|/d)e^{-|z|/d} fit recovers d_s; a pure exponential would be biased by ~4 %
    assert r["fitted_decay_length"] == pytest.approx(r["decay_length"], rel=1e-6)
    assert abs(r["fitted_decay_length_pure_exponential"] / r["decay_length"] - 1) > 0.01
    assert r["error_estimate"] < 1e-5 and r["status"] == "agrees"
    # composite Simpson (even number of intervals): 4th order; the fit's bias falls ∝ the
    # upper edge of the tail window (order 1)
    assert r["surface_velocity_order"] == pytest.approx(4.0, abs=0.1)
    assert r["fit_window_order"] == pytest.approx(1.0, abs=0.15)
    with pytest.raises(ParameterError, match="delta=1.2"):
        run_scene("velocity-profile", {"delta": 1.2}, RunContext())


@pytest.mark.parametrize(
    "name,params,word",
    [
        ("stability-diagram", {"n_delta": 3}, "n_delta"),
        ("stability-diagram", {"check_deltas": [0.4]}, "check_deltas"),
        ("stability-diagram", {"delta_max": 1.0}, "delta_max"),
        ("flux-thickness", {"deltas": [0.6], "h_max": 5.0}, "h_max"),
        ("flux-thickness", {"n_envelope": 2.5}, "n_envelope"),
        ("velocity-profile", {"dz": 0.5}, "dz"),
        ("velocity-profile", {"delta2": 1.0}, "delta2"),
    ],
)
def test_theory_scenes_reject_bad_parameters(name, params, word):
    with pytest.raises(ParameterError, match=word):
        run_scene(name, params, RunContext())


def test_h_reference_error_covers_its_round_off():
    """The scenes' independent h(ρ0): near δ = ½ the plain integrand loses ~ε/ΔP
    (ΔP = P(1) − P(ρ0) → (δ−½)/3); SciPy's quad is then off by 1.4e-10 at δ=½+1e-6 while
    claiming 1.6e-11, so the reference switches to 30-digit mpmath there. Its stated
    error covers its distance to mpmath at 50 digits, at both ends."""
    from pde_granular.scenes.stationary_theory import _h_reference_with_error

    for delta in (0.5 + 1e-6, 0.6, 1 - 1e-6):
        hs, ts = st._h_min(delta)
        ref, err = _h_reference_with_error(delta, ts)
        rho_s = float(st._surface(delta, np.array([ts]))[0][0])
        assert abs(ref - mp_h(rho_s, delta, dps=50)) <= err + 1e-15 * hs
        assert err < 1e-11 * hs


def test_work_precision_script_tiny(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    script = (
        Path(__file__).resolve().parents[1] / "scripts" / "studies" / "work_precision_theory.py"
    )
    proc = subprocess.run(
        [sys.executable, str(script), "--tiny", "--out", str(tmp_path)],
        env=dict(os.environ, MPLBACKEND="Agg"),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "h_s GL" in proc.stdout and (tmp_path / "work_precision_theory.png").exists()
