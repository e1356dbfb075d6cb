"""Continuation, stability and bifurcation location (pde_granular.continuation) against
closed forms and independent SciPy computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from pde_granular.continuation import (
    Branch,
    ContinuationSettings,
    SteadyProblem,
    continuation,
    leading_eigenvalues,
    newton,
)
from pde_granular.continuation.adapters import (
    brusselator_problem,
    chute_problem,
    couette_problem,
    model_initial_state,
)
from pde_granular.continuation.bifurcations import hopf_in_parameter
from pde_granular.continuation.jacobian import color_columns, fd_jacobian
from pde_granular.errors import ParameterError


# ------------------------------------------------------------------ building blocks
def test_colored_fd_jacobian_matches_analytic_tridiagonal():
    n = 30
    rng = np.random.default_rng(1)
    u = rng.random(n)
    D = sp.diags([1.0, -2.0, 1.0], [-1, 0, 1], shape=(n, n)).tocsr()

    def f(v):
        return D @ v + np.sin(v) * v**2

    colors = color_columns(D)
    assert colors.max() + 1 == 3  # a tridiagonal pattern needs three colours
    J = fd_jacobian(f, u, D, colors).toarray()
    exact = D.toarray() + np.diag(np.cos(u) * u**2 + 2 * u * np.sin(u))
    assert np.max(np.abs(J - exact)) < 1e-9


def test_arpack_shift_invert_matches_dense_eigenvalues():
    pb = brusselator_problem(a=1.0, n=80, D=0.5)
    u = np.concatenate([np.full(80, 1.0), np.full(80, 1.7)])
    u += 1e-2 * np.sin(np.arange(160))
    J = pb.J(u, 1.7)
    lam_a = leading_eigenvalues(J, 8, method="arpack")
    lam_d = np.linalg.eigvals(J.toarray())
    for v in lam_a:  # every ARPACK eigenvalue is one of the dense ones
        assert np.min(np.abs(lam_d - v)) < 1e-9
    # and they are the 8 nearest the shift 0
    nearest = np.sort(np.abs(lam_d))[:8]
    np.testing.assert_allclose(np.sort(np.abs(lam_a)), nearest, rtol=1e-9)


def test_newton_and_bad_input():
    pb = SteadyProblem(lambda x, p: x**3 - p, 1)
    r = newton(pb, np.array([1.0]), 8.0)
    assert r.converged and abs(r.u[0] - 2.0) < 1e-12
    with pytest.raises(ParameterError):
        SteadyProblem(lambda x, p: x, 0)
    with pytest.raises(ParameterError):
        continuation(pb, np.array([1.0]), 8.0, ds=10.0, ds_max=1.0)
    with pytest.raises(ParameterError):
        continuation(pb, np.array([1.0]), 8.0, direction=2)


# ------------------------------------------------------------------ folds and Hopf points
def test_fold_of_normal_form_located_at_zero():
    """x' = p − x²: fold at p = 0, x = 0; x > 0 stable, x < 0 unstable."""
    pb = SteadyProblem(lambda x, p: p - x**2, 1, param_name="p")
    br = continuation(pb, np.array([1.0]), 1.0, direction=-1, ds=0.1, p_max=1.5)
    folds = br.points("fold")
    assert len(folds) == 1
    assert abs(folds[0].param) < 1e-12 and abs(folds[0].u[0]) < 1e-6
    x = br.states[:, 0]
    assert np.all(br.n_unstable[x > 1e-3] == 0) and np.all(br.n_unstable[x < -1e-3] == 1)
    assert np.min(br.param) > -1e-12  # the branch turned back at the fold


@pytest.mark.parametrize("a", [1.0, 1.5])
def test_brusselator_ode_hopf_to_1e_8(a):
    """Hopf of the Brusselator at b = 1 + a² with frequency a."""
    pb = brusselator_problem(a=a)
    br = continuation(pb, np.array([a, 1.0 / a]), 1.0, ds=0.1, ds_max=0.3, p_max=1 + a * a + 1)
    hopf = br.points("hopf")
    assert len(hopf) == 1
    assert abs(hopf[0].param - (1 + a * a)) < 1e-8
    assert abs(hopf[0].frequency - a) < 1e-8
    assert br.n_unstable[0] == 0 and br.n_unstable[-1] == 2


def test_brusselator_pde_hopf_with_arpack():
    """The uniform Hopf of the diffusive Brusselator (100 unknowns, shift-invert
    Arnoldi, coloured FD Jacobian) is the ODE's b = 1 + a², frequency a."""
    a = 1.0
    pb = brusselator_problem(a=a, n=50, D=1.0)
    u0 = np.concatenate([np.full(50, a), np.full(50, 1.0 / a)])
    br = continuation(pb, u0, 1.0, ds=0.1, ds_max=0.3, p_max=2.5, eig_method="arpack", n_eig=6)
    h = br.first("hopf")
    assert h is not None
    assert abs(h.param - 2.0) < 1e-8 and abs(h.frequency - 1.0) < 1e-8
    h2 = hopf_in_parameter(pb, u0 * 1.01, 1.5, 2.5, method="arpack", n_eig=6)
    assert abs(h2.param - 2.0) < 1e-8


def test_branch_hdf5_roundtrip(tmp_path):
    pb = brusselator_problem(a=1.0)
    pb.observables = {"u": lambda y, b: y[0]}
    br = continuation(pb, np.array([1.0, 1.0]), 1.0, ds=0.2, ds_max=0.3, p_max=2.5)
    path = br.save(tmp_path / "b.h5")
    br2 = Branch.load(path)
    np.testing.assert_array_equal(br2.param, br.param)
    np.testing.assert_array_equal(br2.eigenvalues, br.eigenvalues)
    np.testing.assert_array_equal(br2.states, br.states)
    assert br2.first("hopf").param == br.first("hopf").param
    assert br2.first("hopf").frequency == br.first("hopf").frequency
    d = br2.to_dict()
    assert d["special"][0]["kind"] == "hopf" and "states" not in d
    assert len(d["observables"]["u"]) == len(br)


# ------------------------------------------------------------------ model adapters
def test_chute_adapter_is_the_model_rate_on_the_stretched_grid():
    import pde

    from pde_granular.pdes.order_parameter import OrderParameterPDE

    n, h, delta = 16, 7.3, 0.8
    pb = chute_problem(delta, n)
    xi = -1 + (np.arange(n) + 0.5) / n
    u = 1 - np.exp(-3 * (xi + 1)) + 0.01 * np.sin(7 * xi)
    eq = OrderParameterPDE(delta=delta)
    ref = eq.evolution_rate(pde.ScalarField(pde.CartesianGrid([[-h, 0.0]], n), u)).data
    np.testing.assert_allclose(pb.F(u, h), ref, rtol=0, atol=1e-12)


def test_static_chute_eigenvalues():
    """ρ ≡ 1: the discrete eigenvalues are δ − 1 − (4/dz²) sin²((k+½)π dz/(2h)) exactly
    and tend to δ − 1 − π²/(4h²) (k = 0) at second order."""
    delta, h = 0.8, 6.0
    errs = []
    for n in (20, 40, 80):
        pb = chute_problem(delta, n)
        lam = np.sort(np.linalg.eigvals(pb.J(np.ones(n), h).toarray()).real)[::-1]
        dz = h / n
        k = np.arange(4)
        exact_discrete = delta - 1 - 4 / dz**2 * np.sin((k + 0.5) * math.pi * dz / (2 * h)) ** 2
        np.testing.assert_allclose(lam[:4], exact_discrete, rtol=0, atol=1e-8)
        errs.append(abs(lam[0] - (delta - 1 - math.pi**2 / (4 * h * h))))
    assert 3.8 < errs[0] / errs[1] < 4.2 and 3.8 < errs[1] / errs[2] < 4.2


def test_chute_fold_converges_to_existence_thickness():
    """The fold of the discrete branch → h_s(δ) (Eq. hmin) at second order."""
    from pde_granular.theory import existence_thickness, stationary_profiles

    delta = 0.8
    hs = existence_thickness(delta)
    h0 = 1.6 * hs
    prof = stationary_profiles(delta, h0)[0]
    errs = []
    for n in (16, 32):
        pb = chute_problem(delta, n)
        xi = -1 + (np.arange(n) + 0.5) / n
        br = continuation(
            pb,
            np.interp(xi * h0, prof.z, prof.rho),
            h0,
            direction=-1,
            ds=0.2,
            ds_max=0.5,
            p_max=h0 * 1.0001,
            detect_hopf=False,
            n_eig=3,
        )
        fold = br.first("fold")
        assert fold is not None
        errs.append(fold.param - hs)
        k = fold.index
        assert np.all(br.n_unstable[: k + 1] == 0) and np.all(br.n_unstable[k + 1 :] == 1)
    assert errs[0] < 0 and errs[1] < 0 and 3.7 < errs[0] / errs[1] < 4.3


def test_couette_hopf_matches_independent_eigen_computation():
    """W_H of the discrete Couette model (dz = 0.5, L = 40) against
    scenes.shear.hopf_point (scipy root + dense eigenvalues + brentq to 1e-4)."""
    from pde_granular.scenes.shear import hopf_point

    pb, _grid, start = couette_problem(0.1, 0.01, L=40.0, dz=0.5)
    hp = hopf_in_parameter(pb, start(2.9), 2.8, 3.0)
    assert abs(hp.param - hopf_point(0.1, 0.01, L=40.0, dz=0.5, W_bracket=(2.8, 3.0))) < 2e-4
    assert 0.1 < hp.frequency < 0.13


def test_couette_hopf_against_time_stepping():
    """Time stepping (BDF, exact Jacobian) of the perturbed steady state: the V(0)
    oscillation grows 0.03 below W_H and decays 0.03 above it, at the frequency of the
    Hopf pair (to 2 %)."""
    from pde_granular.pdes.couette import BDF_ATOL, CouettePDE
    from pde_granular.trackers.stick_slip import StickSlipTracker

    pb, grid, start = couette_problem(0.1, 0.01, L=40.0, dz=0.5)
    hp = hopf_in_parameter(pb, start(2.9), 2.8, 3.0)
    growth, freq = {}, {}
    for W in (hp.param - 0.03, hp.param + 0.03):
        eq = CouettePDE(W=W, S0=0.1, Gamma=0.01)
        res = newton(pb, start(W), W)
        st = model_initial_state(eq, grid, kind="stationary")
        st.data[:] = eq.expand(res.u, st.data.shape)
        eq.set_scalars(st, S=res.u[-1] * 1.002)
        tr = StickSlipTracker.for_model(eq, interrupts=0.5)
        eq.solve(
            st,
            t_range=400,
            backend="numba",
            solver="scipy-continuous",
            method="BDF",
            rtol=1e-9,
            atol=BDF_ATOL,
            tracker=[tr],
        )
        v = np.array(tr.V0) - W
        t = 0.5 * np.arange(v.size)
        n = v.size // 3
        growth[W > hp.param] = np.ptp(v[-n:]) / np.ptp(v[:n])
        up = np.where((v[:-1] < 0) & (v[1:] >= 0))[0]
        freq[W > hp.param] = 2 * math.pi / np.mean(np.diff(t[up][1:]))
    assert growth[False] > 1.05 and growth[True] < 0.95, growth
    for f in freq.values():
        assert abs(f - hp.frequency) < 0.02 * hp.frequency


def test_settings_validate():
    with pytest.raises(ParameterError):
        ContinuationSettings(theta=1.5).validate()


# ------------------------------------------------------------------ periodic orbits
def _quintic_hopf(omega=2.0):
    """r' = r(μ + r² − r⁴), θ' = ω in Cartesian form (subcritical Hopf at μ = 0; orbits
    r² = (1 ± √(1+4μ))/2 meet in a fold at μ = −1/4, r² = 1/2)."""

    def F(y, mu):
        x, v = y
        r2 = x * x + v * v
        g = mu + r2 - r2 * r2
        return np.array([g * x - omega * v, g * v + omega * x])

    def J(y, mu):
        x, v = y
        r2 = x * x + v * v
        g = mu + r2 - r2 * r2
        gr = 1.0 - 2.0 * r2
        return np.array(
            [
                [g + 2 * x * x * gr, 2 * x * v * gr - omega],
                [2 * x * v * gr + omega, g + 2 * v * v * gr],
            ]
        )

    return SteadyProblem(
        F, 2, jacobian=J, param_name="mu", param_scale=0.1, dFdp=lambda y, mu: np.array(y, float)
    )


def test_orbit_fold_of_the_quintic_hopf_normal_form():
    """Orbits continued from the Hopf point of the steady continuation: fold at μ = −1/4
    (to 1e-6), period 2π/ω, r² on the inner/outer branch = (1 ∓ √(1+4μ))/2, and the
    nontrivial Floquet multiplier exp(T·2r²(1 − 2r²)) (> 1 inside, < 1 outside)."""
    from pde_granular.continuation.periodic import Shooting, orbit_continuation

    omega = 2.0
    pb = _quintic_hopf(omega)
    steady = continuation(pb, np.zeros(2), 0.2, direction=-1, ds=0.05, p_min=-0.1, max_steps=50)
    hopf = steady.first("hopf")
    assert hopf is not None and abs(hopf.param) < 1e-8 and abs(hopf.frequency - omega) < 1e-8
    sh = Shooting(pb, method="DOP853", rtol=1e-9, atol=1e-12, n_samples=4, substeps=3)
    ob = orbit_continuation(
        pb,
        hopf,
        shooting=sh,
        amplitude=0.05,
        ds=0.2,
        ds_max=0.6,
        max_steps=40,
        stop_after_folds=1,
        steps_after_fold=2,
    )
    fold = ob.first("orbit-fold")
    assert fold is not None
    assert abs(fold.param + 0.25) < 1e-6
    assert abs(2 * math.pi / fold.frequency - math.pi / 1.0) < 1e-8
    assert ob.param[1] < 0  # subcritical: the orbits exist on the side of the stable steady state
    T_exact = 2 * math.pi / omega
    np.testing.assert_allclose(ob.observables["period"], T_exact, rtol=0, atol=1e-8)
    k = fold.index
    for i in range(len(ob)):
        r2 = float(np.sum(ob.states[i][:2] ** 2))
        mu = ob.param[i]
        sign = -1.0 if i <= k else 1.0
        assert abs(r2 - (1 + sign * math.sqrt(max(1 + 4 * mu, 0.0))) / 2) < 1e-7 + 1e-3 * (
            abs(mu + 0.25) < 1e-4
        )
        mult = ob.eigenvalues[i, 0].real
        assert abs(mult - math.exp(T_exact * 2 * r2 * (1 - 2 * r2))) < 2e-5 * max(1.0, mult)
        assert ob.n_unstable[i] == (1 if r2 < 0.5 - 1e-6 else 0) or abs(r2 - 0.5) < 1e-3
    assert ob.n_unstable[-1] == 0 and ob.eigenvalues[-1, 0].real < 1.0


def test_monodromy_of_a_linear_system_is_the_matrix_exponential():
    """u' = A(p)u: M = expm(A T) and ∂φ/∂p = ∫ expm(A(T−s)) A_p expm(A s) u0 ds, for the
    Magnus and the augmented variational integration (stiff A, BDF)."""
    from scipy.linalg import expm

    from pde_granular.continuation.periodic import Shooting

    A0 = np.array([[-50.0, 1.0, 0.0], [0.0, -1.0, 2.0], [0.0, -2.0, -0.1]])
    Ap = np.diag([0.0, 1.0, 1.0])
    pb = SteadyProblem(
        lambda y, p: (A0 + p * Ap) @ y,
        3,
        jacobian=lambda y, p: A0 + p * Ap,
        dFdp=lambda y, p: Ap @ y,
    )
    u0, T, p = np.array([1.0, 0.5, -0.3]), 2.0, 0.2
    A = A0 + p * Ap
    M_exact = expm(A * T)
    # d/dp expm((A0 + p Ap) T) u0 from the block exponential
    B = np.zeros((6, 6))
    B[:3, :3] = B[3:, 3:] = A * T
    B[:3, 3:] = Ap * T
    dp_exact = expm(B)[:3, 3:] @ u0
    for how in ("magnus", "augmented"):
        fl = Shooting(pb, rtol=1e-10, atol=1e-12, variational=how).flow(u0, T, p)
        np.testing.assert_allclose(fl.yT, M_exact @ u0, atol=1e-8)
        np.testing.assert_allclose(fl.M, M_exact, atol=1e-7)
        np.testing.assert_allclose(fl.dp, dp_exact, atol=1e-7)
    with pytest.raises(ParameterError):
        Shooting(pb, variational="fd")
    with pytest.raises(ParameterError):
        Shooting(pb).flow(u0, -1.0, p)


def test_plot_branch_from_file_and_object(tmp_path):
    from pde_granular.continuation import plot_branch

    pb = brusselator_problem(a=1.0)
    br = continuation(pb, np.array([1.0, 1.0]), 1.0, ds=0.2, ds_max=0.3, p_max=2.5)
    path = br.save(tmp_path / "b.h5")
    out = plot_branch(path, tmp_path / "b.png")
    assert out.stat().st_size > 1000
    out2 = plot_branch(br, tmp_path / "c.png", extra=[path])
    assert out2.exists()
    with pytest.raises(ParameterError):
        plot_branch(tmp_path / "missing.h5", tmp_path / "d.png")


@pytest.mark.slow
def test_couette_stick_slip_period_against_time_stepping():
    """The stable stick-slip orbit at W = 3.5 (inside the bistable window, dz = 1):
    period by shooting (log form) against the period of a long BDF run of the u form
    (exact Jacobian, pure relative tolerance) measured from its V(0) = W up-crossings
    (solve_ivp events) after the transient; the shot orbit is stable (all nontrivial
    Floquet multipliers inside the unit circle)."""
    from scipy.integrate import solve_ivp

    from pde_granular.continuation.adapters import couette_log_problem
    from pde_granular.continuation.periodic import Shooting, shoot
    from pde_granular.pdes.couette import BDF_ATOL

    W, dz, L = 3.5, 1.0, 40.0
    pb, grid, start = couette_problem(0.1, 0.01, L=L, dz=dz)
    n = grid.shape[0]
    y0 = start(W)
    y0[:n] *= 30.0  # far from the sliding state (its basin is small): onto the stick-slip cycle
    y0[n] *= 1.3

    def event(t, y):
        return y[n] * np.sum(y[:n]) * dz - W

    event.direction = 1.0
    sol = solve_ivp(
        lambda t, y: pb.F(y, W),
        (0.0, 3000.0),
        y0,
        method="BDF",
        rtol=1e-10,
        atol=BDF_ATOL,
        jac=lambda t, y: pb.J(y, W),
        events=event,
    )
    te = sol.t_events[0]
    assert te.size > 30, "no stick-slip cycle reached"
    periods = np.diff(te[-12:])
    T_run = float(np.mean(periods))
    assert np.ptp(periods) < 1e-5 * T_run  # settled on the cycle
    pl, _, to_log = couette_log_problem(0.1, 0.01, L=L, dz=dz)
    y_end = sol.y_events[0][-1]
    orb = shoot(
        pl, to_log(y_end), T_run * 1.001, W, shooting=Shooting(pl, rtol=1e-9, atol=1e-9), tol=1e-7
    )
    assert abs(orb.T - T_run) < 1e-5 * T_run, (orb.T, T_run)
    assert orb.n_unstable == 0
    assert abs(orb.multipliers[orb.trivial] - 1.0) < 1e-4


@pytest.mark.slow
def test_front_branch_carries_the_existence_limit_as_a_fold(tmp_path):
    """The uphill-front branch as a Branch: its fold is the theory's existence limit
    (the same BVP continuation), the minimum over the branch points lies above it, and it
    survives the HDF5 round trip."""
    from pde_granular.continuation.fronts import front_branch
    from pde_granular.theory.travelling_front import uphill_front_existence_limit

    br = front_branch(0.05, 0.25, h0=5.5)
    ref = uphill_front_existence_limit(0.05, 0.25, h0=5.5)
    fold = br.first("fold")
    assert br.param_name == "delta0" and fold is not None
    assert fold.param == ref["value"] and fold.observables["V"] == ref["V0"]
    assert np.min(br.param) >= fold.param - fold.tolerance
    assert Branch.load(br.save(tmp_path / "f.h5")).first("fold").param == fold.param


def test_plot_command_draws_a_branch_file(tmp_path):
    """`pde-granular plot FILE_branch.h5` draws a stored continuation branch."""
    from pde_granular.cli import main
    from pde_granular.continuation.branch import Branch

    p = np.linspace(-1.0, 1.0, 11)
    br = Branch(
        param_name="p",
        param=p,
        norm=p**2,
        observables={"x": p},
        eigenvalues=np.zeros((11, 1), complex),
        n_unstable=(p > 0).astype(int),
        tangent_p=np.ones(11),
        special=[],
    )
    path = br.save(tmp_path / "toy_branch.h5")
    assert main(["plot", str(path), "--out", str(tmp_path / "b.png")]) == 0
    assert (tmp_path / "b.png").stat().st_size > 5000


def test_drum_hopf_at_low_wall_friction_is_the_first_loss_of_stability():
    """zeta0 = 0.1 (where Newton from the theory profile finds another, unstable steady
    state): drum_hopf's Omega_c on dx = 2 (detected on dx = 4) is where the steady flow, followed by natural
    continuation from a stable Omega in small steps, first gets an unstable eigenvalue
    in its dense spectrum (an independent computation: no arclength, no ARPACK)."""
    from pde_granular.continuation.adapters import drum_problem
    from pde_granular.continuation.boundaries import drum_hopf

    hp = drum_hopf(100.0, zeta0=0.1, dx=2.0, dx_detect=4.0, omega_start=0.05, omega_min=0.015)
    pb, _, start = drum_problem(s0=100.0, zeta0=0.1, dx=2.0)
    u = None
    for om in np.linspace(0.03, hp.param * (1 + 1e-4), 6):
        r = newton(pb, start(om) if u is None else u, om, tol=1e-10)
        assert r.converged
        u = r.u
    lam_hi = np.linalg.eigvals(pb.J(u, hp.param * (1 + 1e-4)).toarray())
    r = newton(pb, u, hp.param * (1 - 1e-4), tol=1e-10)
    lam_lo = np.linalg.eigvals(pb.J(r.u, hp.param * (1 - 1e-4)).toarray())
    assert lam_hi.real.max() < 0 < lam_lo.real.max()
    top = lam_lo[np.argmax(lam_lo.real)]
    assert abs(abs(top.imag) - hp.frequency) < 1e-4
    assert 0.022 < hp.param < 0.025  # the theory-profile start gave 0.0248 (dx=0.5), 0.0274 (0.25)


def test_orbit_fold_at_fixed_periods_of_a_twisted_normal_form():
    """r' = r(μ + r² − r⁴), θ' = ω + c r²: the period 2π/(ω + c r²) varies along the orbit
    branch, μ(T) = (q − ½)² − ¼ with q = (2π/T − ω)/c, so the fold found from three
    orbits at fixed periods (Newton–Krylov, no monodromy) is μ = −1/4 at T = 2π/(ω + c/2)."""
    from pde_granular.continuation.periodic import Shooting, orbit_fold_by_period

    omega, c = 2.0, 1.0

    def F(y, mu):
        x, v = y
        r2 = x * x + v * v
        g, w = mu + r2 - r2 * r2, omega + c * r2
        return np.array([g * x - w * v, g * v + w * x])

    pb = SteadyProblem(F, 2, param_name="mu", param_scale=0.1)
    sh = Shooting(pb, method="DOP853", rtol=1e-11, atol=1e-12, n_samples=4)
    T_fold = 2 * math.pi / (omega + c / 2)
    r = math.sqrt(0.52)  # a guess beside the fold orbit
    fold = orbit_fold_by_period(
        pb, np.array([r, 0.0]), T_fold + 0.01, -0.2499, dT=0.02, shooting=sh, tol=1e-10
    )
    assert abs(fold.param + 0.25) < 1e-8 <= fold.tolerance < 1e-5  # measured 6e-11
    assert abs(2 * math.pi / fold.frequency - T_fold) < 1e-5


def test_couette_boundaries_hopf_paths_agree():
    """couette_boundaries' W_H (continuation of the sliding branch from W = 5) and the
    Newton/Brent path from a guess locate the same discrete Hopf point."""
    from pde_granular.continuation.boundaries import couette_boundaries, couette_hopf

    b = couette_boundaries(0.1, 0.01, dz=1.0, orbits=False)
    h = couette_hopf(0.1, 0.01, dz=1.0, W_guess=2.9)
    assert abs(b["hopf_W"] - h.param) < 1e-8 + b["hopf_W_tolerance"] + h.tolerance
    assert abs(b["hopf_frequency"] - h.frequency) < 1e-7
    with pytest.raises(ParameterError):
        couette_boundaries(dz=3.0)


@pytest.mark.slow
def test_front_folds_in_delta0_and_in_h0_are_one_existence_curve():
    """The two folds of the uphill-front branch (in δ0 at fixed h0, in h0 at fixed δ0)
    are two BVP continuations with different unknowns; at the δ0 fold found for h0 = 5.5
    the h0 fold is h0 = 5.5 again (measured 6e-9) with the same speed V0 (1e-7). ~5 min."""
    from pde_granular.continuation.fronts import front_branch

    fd = front_branch(0.05, 0.25, h0=5.5).first("fold")
    fh = front_branch(0.05, 0.25, delta0=fd.param).first("fold")
    assert abs(fh.param - 5.5) < 1e-6 + fh.tolerance
    assert abs(fh.observables["V"] - fd.observables["V"]) < (
        fh.observables["V0_error"] + fd.observables["V0_error"]
    )
