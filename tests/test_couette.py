"""Couette flow with the boundary-stress ODE (Sec. V A): theory, model, coupling, tracker."""

import math

import numba
import numpy as np
import pytest
from scipy.integrate import quad

from pde_granular.couette import BDF_ATOL, CouettePDE
from pde_granular.errors import ParameterError
from pde_granular.theory.couette import (
    _dip_profile,
    couette_asymptote_stress,
    couette_required_length,
    couette_stationary_profile,
    couette_stationary_stress,
    couette_stationary_velocity,
    couette_stationary_W,
)
from trackers.stick_slip import StickSlipTracker, local_extrema

S0 = 0.1


# ---------------------------------------------------------------------- theory
@pytest.mark.parametrize("W", [0.3, 1.0, 2.0, 5.0])
def test_stationary_relation_against_quadrature(W):
    """W = S ∫(1−ρ) with ρ = Eq. (dip): exact arccosh form vs independent quadrature."""
    S = couette_stationary_stress(W, S0)
    d = S * S - S0 * S0
    integral = quad(lambda z: 1 - _dip_profile(z, d), -np.inf, 0, epsabs=1e-13)[0]
    assert S * integral == pytest.approx(W, rel=1e-9)
    assert couette_stationary_W(S, S0) == pytest.approx(W, rel=1e-9)
    # closed-form velocity profile vs quadrature at one depth
    v = couette_stationary_velocity(-2.0, S, S0)
    assert v == pytest.approx(S * quad(lambda z: 1 - _dip_profile(z, d), -np.inf, -2.0)[0], rel=1e-9)


def test_dip_profile_solves_stationary_equation():
    """ρ'' + ρ(1−ρ)(ρ−δ) = 0 and ρ'(0)=0 for Eq. (dip) (finite differences, h=1e-3)."""
    d, h = 0.6, 1e-3
    z = np.linspace(-10, -0.5, 50)
    r = _dip_profile
    res = (r(z + h, d) - 2 * r(z, d) + r(z - h, d)) / h**2 + r(z, d) * (1 - r(z, d)) * (r(z, d) - d)
    assert np.abs(res).max() < 1e-5  # FD truncation ~h² ρ''''/12 ~ 1e-7
    # ρ_z(0) = 0: the one-sided difference is O(h ρ''(0))
    assert abs(r(-h, d) - r(0.0, d)) / h < 1e-3


def test_limits_and_corrected_asymptote():
    assert couette_stationary_stress(0.0, S0) == pytest.approx(math.sqrt(1 + S0**2))
    assert couette_stationary_stress(50.0, S0) == pytest.approx(math.sqrt(0.5 + S0**2), rel=1e-15)
    # the corrected asymptote converges to the exact curve for large W: relative error of
    # δ−½ between them decreases with W (O(ε) corrections)
    errs = []
    for W in (4.0, 6.0, 8.0):
        S, Sa = couette_stationary_stress(W, S0), couette_asymptote_stress(W, S0)
        errs.append(abs((Sa**2 - S0**2 - 0.5) / (S**2 - S0**2 - 0.5) - 1))
    assert errs[0] > errs[1] > errs[2] and errs[2] < 1e-3
    # S(W) is NOT flat down to W≈0.5 (NOTES.md item 1): S(0.5) is far above S(∞)
    assert couette_stationary_stress(0.5, S0) - math.sqrt(0.5 + S0**2) > 0.25


# ---------------------------------------------------------------------- model
def _grid(L=40.0, dz=0.25):
    return CouettePDE.make_grid(L, dz)


def test_rhs_consistency_and_reduced_forms():
    eq = CouettePDE(W=5, S0=S0, Gamma=0.01, eta=1e-6)
    g = _grid()
    st = eq.make_initial_state(g, kind="stationary", S=0.75)
    rhs = eq.make_pde_rhs(st, backend="numba")
    eq.check_rhs_consistency(rhs, st, tol=1e-10)
    full = rhs(st.data, 0.0)
    y = eq.compress(st.data)
    f = eq.make_reduced_rhs(st)
    np.testing.assert_allclose(f(0.0, y), eq.compress(full), rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(eq.expand(y, st.data.shape), st.data)
    # reduced Jacobian vs central differences (error ~h²·f''' ~ 1e-9)
    J = eq.make_reduced_jacobian(st)(0.0, y).toarray()
    h = 1e-6
    Jfd = np.empty_like(J)
    for j in range(y.size):
        e = np.zeros_like(y)
        e[j] = h
        Jfd[:, j] = (f(0, y + e) - f(0, y - e)) / (2 * h)
    assert np.abs(J - Jfd).max() < 1e-6


def test_steady_state_is_eq_dip():
    """At W=5 the run settles on Eq. (dip) with δ=S²−S0² and the exact S(W).

    Measured (dz=0.25, L=40): |S−S_exact| ≈ 1.1e-6, max|ρ−ρ_dip| ≈ 1e-4 (O(dz²)).
    """
    eq = CouettePDE(W=5, S0=S0, Gamma=0.01)
    g = _grid()
    st = eq.make_initial_state(g, kind="stationary", S=0.75)
    res = eq.solve(st, t_range=1500, backend="numba", solver="scipy-continuous",
                   method="BDF", rtol=1e-8, atol=1e-12, tracker=None)
    S = eq.get_scalars(res)["S"]
    assert S == pytest.approx(couette_stationary_stress(5, S0), abs=1e-5)
    z = g.axes_coords[0]
    assert np.abs(eq.rho(res) - couette_stationary_profile(z, S, S0)).max() < 1e-3
    assert eq.surface_velocity(res) == pytest.approx(5.0, abs=1e-4)
    assert eq.scalar_nonuniformity(res) == 0.0


def _solve_all(solvers):
    eq = CouettePDE(W=2, S0=S0, Gamma=0.01)
    g = _grid(30.0, 0.5)
    st = eq.make_initial_state(g, S=0.9)
    table = {"runge-kutta": dict(dt=0.02),
             "runge-kutta-adaptive": dict(adaptive=True, dt=0.01, tolerance=1e-8),
             "scipy": dict(method="BDF", rtol=1e-9, atol=1e-14),
             "scipy-continuous": dict(method="BDF", rtol=1e-9, atol=1e-14)}
    out = {}
    for name in solvers:
        res = eq.solve(st, t_range=20, backend="numba", solver=name.replace("-adaptive", ""),
                       tracker=None, **table[name])
        assert eq.scalar_nonuniformity(res) < 1e-12
        out[name] = (eq.get_scalars(res)["S"], res[0].data.copy())
    return out


def test_coupling_fixed_step_vs_bdf():
    """S is evolved with the field: fixed-step RK4 (compiled py-pde path) and the
    reduced BDF path agree (RK4 dt=0.02 error ~1e-9; BDF rtol 1e-9)."""
    out = _solve_all(["runge-kutta", "scipy-continuous"])
    (S1, u1), (S2, u2) = out["runge-kutta"], out["scipy-continuous"]
    assert S1 > 0.9  # S really evolved: S' = Γ(W − V0) > 0 while stuck
    assert S2 == pytest.approx(S1, abs=1e-6)
    assert np.abs(u1 - u2).max() < 1e-6


@pytest.mark.slow
def test_coupling_with_fixed_and_adaptive_solvers():
    """S is evolved with the field by every solver (same answer within tolerance)."""
    out = _solve_all(["runge-kutta", "runge-kutta-adaptive", "scipy", "scipy-continuous"])
    ref = out["runge-kutta"]
    for name, (S, u) in out.items():
        assert S == pytest.approx(ref[0], abs=1e-6), name
        assert np.abs(u - ref[1]).max() < 1e-6, name


@pytest.mark.parametrize("solver", ["scipy-continuous", pytest.param("runge-kutta", marks=pytest.mark.slow)])
def test_store_and_resume_gives_same_answer(tmp_path, solver):
    """Run 0→20 uninterrupted vs 0→10 stored, reload the last frame and the model from
    the file, continue 10→20. Fixed-step RK4: identical to round-off; BDF (restarted at
    the resume, rtol=1e-10): within ~1e-9 (tolerance 1e-7)."""
    from pde.storage import FileStorage

    from pde_granular.model_base import GranularPDE
    from pde_granular.runner import read_attributes, simulate

    eq = CouettePDE(W=2, S0=S0, Gamma=0.05)
    g = _grid(30.0, 0.5)
    st = eq.make_initial_state(g, S=1.0, seed=1e-2)
    kw = (dict(dt=0.05, solver="runge-kutta") if solver == "runge-kutta" else
          dict(solver=solver, method="BDF", rtol=1e-10, atol=BDF_ATOL))
    tol = 1e-12 if solver == "runge-kutta" else 1e-7
    full, _ = simulate(eq, st, t_end=20.0, **kw)
    path = tmp_path / "run.h5"
    simulate(eq, st, t_end=10.0, storage=path, store_interval=5.0, **kw)
    attrs = read_attributes(path)
    eq2 = GranularPDE.from_spec(attrs["model"])
    assert isinstance(eq2, CouettePDE) and eq2.Gamma == 0.05
    stored = FileStorage(path, write_mode="readonly")
    assert stored.times[-1] == pytest.approx(10.0)
    last = stored[-1]
    assert eq2.get_scalars(last)["S"] == pytest.approx(eq.get_scalars(full)["S"], abs=1.0)  # sanity
    resumed, _ = simulate(eq2, last, t_start=10.0, t_end=20.0, **kw)
    # same fixed steps -> identical up to round-off
    assert eq2.get_scalars(resumed)["S"] == pytest.approx(eq.get_scalars(full)["S"], abs=tol)
    np.testing.assert_allclose(resumed.data, full.data, atol=tol)
    assert eq2.get_scalars(resumed)["S"] != pytest.approx(eq2.get_scalars(last)["S"], abs=1e-3)


def test_bad_parameters():
    with pytest.raises(ParameterError, match="Gamma"):
        CouettePDE(Gamma=0.0)
    with pytest.raises(ParameterError, match="Gamma"):
        CouettePDE(Gamma=-1.0)
    with pytest.raises(ParameterError, match="W"):
        CouettePDE(W=-1.0)
    with pytest.raises(ParameterError, match="S0"):
        CouettePDE(S0=-0.1)
    eq = CouettePDE(W=5)
    need = eq.required_length(1e-2, floor=10.0)  # ≈ 13 at W=5
    with pytest.raises(ParameterError, match="L=8 is too short"):
        eq.check_length(_grid(8.0))
    assert 10.0 <= need < 40.0
    eq.check_length(_grid(40.0))
    assert couette_required_length(5, S0, 1e-8) > couette_required_length(5, S0, 1e-2)
    with pytest.raises(ParameterError, match="dt"):
        eq.check_dt(0.1, _grid(40.0, 0.25), "euler")
    with pytest.raises(ParameterError, match="W"):
        couette_stationary_stress(-1.0, S0)


# ---------------------------------------------------------------------- tracker
def test_local_extrema_and_tracker_on_synthetic_sawtooth():
    period = 7.0
    t = np.arange(0, 100, 0.05)
    x = np.sin(2 * np.pi * t / period)
    tM, xM, tm, xm = local_extrema(t, x)
    assert np.diff(tM).mean() == pytest.approx(period, rel=1e-3)
    assert xM.mean() == pytest.approx(1.0, abs=1e-4)
    tr = StickSlipTracker(lambda s: s[0], lambda s: s[1], transient=0.2)
    for ti in t:
        # relaxation signal: linear rise of S, a sharp slip
        phase = (ti % period) / period
        S = phase if phase < 0.9 else 9 * (1 - phase)
        tr.handle((abs(S - 0.5), S), ti)
    s = tr.summary()
    assert s["regime"] == "stick-slip"
    assert s["period"] == pytest.approx(period, rel=1e-2)
    steady = StickSlipTracker(lambda s: 2.0, lambda s: 0.7)
    for ti in t:
        steady.handle(None, ti)
    assert steady.summary()["regime"] == "steady"


# ---------------------------------------------------------------------- scenes, scripts
def test_couette_scene_steady_keys_and_error():
    from pde_granular.scenes import run_scene

    r = run_scene("couette", {"W": 5.0, "error_run": False}, quick=True)
    for key in ("regime", "S_mean", "S_stationary_theory", "V0_min", "V0_max",
                "error_estimate", "wall_time_s"):
        assert key in r, key
    assert r["regime"] == "steady"
    # measured 4.2e-6 at dz=0.5 (quick), O(dz²)
    assert r["error_estimate"] < 2e-5
    assert abs(r["S_mean"] - r["S_stationary_theory"]) == pytest.approx(r["error_estimate"])


def test_scene_parameter_errors():
    from pde_granular.scenes import run_scene

    with pytest.raises(ParameterError, match="Gamma"):
        run_scene("couette", {"Gamma": 0.0}, quick=True)
    with pytest.raises(ParameterError, match="too short"):
        run_scene("couette", {"W": 5.0, "L": 8.0}, quick=True)


def test_scripts_tiny(tmp_path):
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "scripts"
    spec = importlib.util.spec_from_file_location("example_couette", root / "example_couette.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    summary, err = mod.main(["--tiny", "--outdir", str(tmp_path)])
    assert (tmp_path / "oscill.png").exists() and (tmp_path / "shear.png").exists()
    assert summary["S_max"] > 1.0 and summary["V0_max"] > 10  # a slip happened
    assert err < 1e-4  # W=5, dz=0.5, t=250: transient not fully over (measured 3.9e-5)


def test_stiff_small_gamma_slips_recur_with_default_solver():
    """Γ=1e-3, W=2: each slip is triggered by an exponentially small remnant of 1−ρ
    (≈1e-119 before the 2nd slip). The default solver (BDF, exact Jacobian, pure
    relative tolerance) must see it: slips recur with period ≈ 880 (measured 877.6).
    With atol=1e-30 the solid never failed again (S grew to 12 by t=6000)."""
    from pde_granular.scenes.shear import _COUETTE_DEFAULTS, _solver_kwargs

    eq = CouettePDE(W=2.0, S0=S0, Gamma=1e-3)
    g = eq.make_grid(60.0, 0.25)
    tr = StickSlipTracker.for_model(eq, interrupts=1.0)
    kw = _solver_kwargs(dict(_COUETTE_DEFAULTS, dz=0.25))
    eq.solve(eq.make_initial_state(g, S=1.0), t_range=2600, backend="numba", tracker=[tr], **kw)
    S = np.array(tr.S)
    slips = np.nonzero((S[1:] < S[:-1] - 0.05) & (S[:-1] > 1.2))[0]
    t = np.array(tr.times)[slips]
    starts = t[np.concatenate([[True], np.diff(t) > 50])]
    assert len(starts) >= 3, starts
    assert np.diff(starts)[-1] == pytest.approx(877.6, rel=0.02)
    assert S.max() < 2.0


@numba.njit(cache=True)
def _toy_rate(c, k, dx, out):
    """c_xx − k c with no-flux walls (cell-centred)."""
    n = c.size
    for i in range(n):
        left = c[i - 1] if i > 0 else c[0]
        right = c[i + 1] if i < n - 1 else c[n - 1]
        out[i] = (left - 2 * c[i] + right) / dx**2 - k * c[i]


def test_ode_coupling_generic_toy_conserves_mass():
    """Reusability: a toy ODECoupledPDE (c_t = c_xx − k c, M' = k∫c, no-flux walls) run
    through the *compiled* py-pde path of ContinuousScipySolver (no reduced rhs given,
    finite-difference Jacobian). ∫c + M is conserved exactly by the model; measured
    drift ~1e-9 at rtol 1e-8."""
    from pde import CartesianGrid

    from pde_granular.ode_coupling import ODECoupledPDE

    class Toy(ODECoupledPDE):
        pde_fields = ("c",)
        ode_scalars = ("M",)
        field_names = ("c", "M")
        k = 0.3

        def field_rates(self, fields, scalars, t):
            return [fields[0].laplace({"derivative": 0}) - self.k * fields[0].data]

        def scalar_rates(self, fields, scalars, t):
            return [self.k * fields[0].integral]

        def make_field_rates(self, state, backend):
            k = self.k
            dx = float(state.grid.discretization[0])

            @numba.njit
            def f(data, sc, t, out):
                _toy_rate(data[0], k, dx, out[0])

            return f

        def make_scalar_rates(self, state, backend):
            integ = state.grid.make_integrator(backend=backend)
            k = self.k

            @numba.njit
            def g(data, sc, t):
                r = np.empty(1)
                r[0] = k * integ(data[0])
                return r

            return g

    eq = Toy()
    grid = CartesianGrid([[0, 10]], 40)
    x = grid.axes_coords[0]
    st = eq.make_state(grid, [np.exp(-((x - 3) ** 2))], {"M": 0.0})
    eq.check_rhs_consistency(eq.make_pde_rhs(st, backend="numba"), st, tol=1e-10)
    total0 = st[0].integral
    res, info = eq.solve(st, t_range=5.0, backend="numba", solver="scipy-continuous",
                         method="BDF", rtol=1e-8, atol=1e-12, tracker=None, ret_info=True)
    assert info["solver"]["compiled_rhs"] and info["solver"]["reduced"]
    M = eq.get_scalars(res)["M"]
    assert M > 0.5 * total0  # most of the mass was absorbed: e^{-1.5}
    assert res[0].integral + M == pytest.approx(total0, rel=1e-6)
    assert res[0].integral == pytest.approx(total0 * math.exp(-0.3 * 5.0), rel=1e-5)


def test_hopf_point_matches_direct_runs():
    """Linear stability (eigenvalues of the exact reduced Jacobian at the Newton steady
    state) gives W_H = 2.8801 at dz=0.5, L=40 (2.8833 at dz=0.125). Direct runs from
    the slightly perturbed steady state: the oscillation of V(0) decays above W_H and
    grows below it."""
    from pde_granular.scenes.shear import hopf_point

    W_H = hopf_point(S0, 0.01, L=40.0, dz=0.5)
    assert W_H == pytest.approx(2.8801, abs=2e-3)
    growth = {}
    for W in (W_H - 0.1, W_H + 0.1):
        eq = CouettePDE(W=W, S0=S0, Gamma=0.01)
        g = eq.make_grid(40.0, 0.5)
        st = eq.make_initial_state(g, kind="stationary")
        eq.set_scalars(st, S=eq.get_scalars(st)["S"] * 1.002)
        tr = StickSlipTracker.for_model(eq, interrupts=0.5)
        eq.solve(st, t_range=600, backend="numba", solver="scipy-continuous", method="BDF",
                 rtol=1e-9, atol=BDF_ATOL, tracker=[tr])
        v = np.array(tr.V0)
        n = len(v) // 3
        growth[W > W_H] = np.ptp(v[-n:]) / np.ptp(v[:n])
    assert growth[True] < 0.8 and growth[False] > 1.25, growth


def test_log_form_same_discrete_model_and_fast_at_small_gamma():
    """CouetteLogPDE (w = ln(1−ρ)) is the u-scheme divided by u: same rates, exact
    reduced Jacobian, and at Γ=1e-3, W=2 the same period as the u form (877.5368 in u,
    877.5370 in w, measured) in ~10× fewer BDF steps (2736 vs 28332)."""
    from pde_granular.couette import CouetteLogPDE

    # η small enough that η e^{−w} (≤ ~1e2 here) does not swamp the FD Jacobian check
    eqw = CouetteLogPDE(W=2.0, S0=S0, Gamma=1e-3, eta=1e-14)
    equ = CouettePDE(W=2.0, S0=S0, Gamma=1e-3, eta=1e-14)
    g = _grid(30.0, 0.5)
    sw, su = eqw.make_initial_state(g, S=1.1), equ.make_initial_state(g, S=1.1)
    np.testing.assert_allclose(np.exp(sw[0].data), su[0].data, rtol=1e-14)
    rw = eqw.evolution_rate(sw).data[0]
    ru = equ.evolution_rate(su).data[0]
    np.testing.assert_allclose(rw * su[0].data, ru, rtol=1e-9, atol=1e-15)  # w_t·u = u_t
    eqw.check_rhs_consistency(eqw.make_pde_rhs(sw, backend="numba"), sw, tol=1e-10)
    f = eqw.make_reduced_rhs(sw)
    y = eqw.compress(sw.data)
    J = eqw.make_reduced_jacobian(sw)(0.0, y).toarray()
    h = 1e-6
    Jfd = np.column_stack([(f(0, y + h * e) - f(0, y - h * e)) / (2 * h) for e in np.eye(y.size)])
    assert (np.abs(J - Jfd) / (1 + np.abs(J))).max() < 1e-6
    # the stiff slow-fast case
    eq = CouetteLogPDE(W=2.0, S0=S0, Gamma=1e-3)
    g = eq.make_grid(60.0, 0.25)
    tr = StickSlipTracker.for_model(eq, interrupts=0.5)
    _, info = eq.solve(eq.make_initial_state(g, S=1.0), t_range=3000, backend="numba",
                       solver="scipy-continuous", method="BDF", rtol=1e-7, atol=1e-7,
                       tracker=[tr], ret_info=True)
    s = tr.summary()
    assert s["regime"] == "stick-slip"
    assert s["period"] == pytest.approx(877.537, abs=0.05)
    assert info["solver"]["steps"] < 6000
