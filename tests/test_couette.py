"""Couette flow with the boundary-stress ODE (Sec. V A): theory, model, coupling, tracker."""

import math

import numba
import numpy as np
import pytest
from scipy.integrate import quad

from pde_granular.errors import ParameterError
from pde_granular.pdes.couette import BDF_ATOL, CouettePDE
from pde_granular.theory.couette import (
    _dip_profile,
    couette_asymptote_stress,
    couette_required_length,
    couette_stationary_deficit,
    couette_stationary_dW_dS,
    couette_stationary_profile,
    couette_stationary_state,
    couette_stationary_stress,
    couette_stationary_velocity,
    couette_stationary_W,
)
from pde_granular.trackers.stick_slip import StickSlipTracker, level_crossings, local_extrema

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
    assert v == pytest.approx(
        S * quad(lambda z: 1 - _dip_profile(z, d), -np.inf, -2.0)[0], rel=1e-9
    )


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
    # S(W) is NOT flat down to W≈0.5 (paper-notes item 1): S(0.5) is far above S(∞)
    assert couette_stationary_stress(0.5, S0) - math.sqrt(0.5 + S0**2) > 0.25


@pytest.mark.parametrize("W", [2.0, 20.0, 50.0])
def test_stationary_state_in_eps_form_at_large_W(W):
    """Where S rounds to its limit √(½+S0²) (W ≳ 18), the state is carried by ε = δ−½
    (6e-43 at W=50): profile and velocity from ε against quadrature of the deficit
    1−ρ = 6(½−ε)E/[A(1+E²)+2(3/2−ε)E] (written here from Eq. dip), and dW/dS against a
    difference quotient of the stationary relation."""
    S, eps = couette_stationary_state(W, S0)
    assert S == couette_stationary_stress(W, S0)
    assert 0 < eps < 0.5

    def deficit(z):
        A = math.sqrt((1.5 + eps) * eps)
        E = math.exp(-math.sqrt(0.5 - eps) * abs(z))
        return 6 * (0.5 - eps) * E / (A * (1 + E * E) + 2 * (1.5 - eps) * E)

    for z in (-2.0 * W, -W, -3.0, -0.5):
        assert couette_stationary_deficit(z, S, S0, eps=eps) == pytest.approx(deficit(z), rel=1e-13)
        v = quad(deficit, -np.inf, z, limit=400, epsrel=1e-12, epsabs=0)[0] * S
        assert couette_stationary_velocity(z, S, S0, eps=eps) == pytest.approx(v, rel=1e-9)
    assert couette_stationary_velocity(0.0, S, S0, eps=eps) == pytest.approx(W, rel=1e-12)
    assert couette_stationary_profile(0.0, S, S0, eps=eps) == pytest.approx(
        1 - deficit(0.0), abs=1e-15
    )
    if W > 18:
        # δ = S²−S0² has rounded to ½: without ε the state is not defined (clear error)
        with pytest.raises(ParameterError, match="eps"):
            couette_stationary_profile(-1.0, S, S0)
    else:
        h = 1e-6
        fd = 2 * h / (couette_stationary_stress(W + h, S0) - couette_stationary_stress(W - h, S0))
        assert couette_stationary_dW_dS(W, S0) == pytest.approx(fd, rel=1e-5)


# ---------------------------------------------------------------------- model
def _grid(L=40.0, dz=0.25):
    return CouettePDE().make_grid(L=L, dz=dz)


def test_rhs_consistency_and_reduced_forms():
    eq = CouettePDE(W=5, S0=S0, Gamma=0.01, eta=1e-6)
    g = _grid()
    st = eq.initial_state(g, kind="stationary", S=0.75)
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


def test_plate_stress_rate_is_the_closure_to_the_last_bit():
    """The plate's stress law, called from Python by the SciPy right-hand sides, is the
    closure couette_stress_rate compiled (not a Python copy): the same value to the last
    bit on scalars (a Python copy of Γ(W − S·d) differs by an ulp where the compiled
    closure fuses the multiply-add), and it still broadcasts over arrays."""
    from pde_granular.closures import couette_stress_rate

    rng = np.random.default_rng(3)
    for S, d, W, G in rng.uniform(0.01, 10.0, size=(300, 4)):
        eq = CouettePDE(W=W, S0=0.1, Gamma=G)
        plate = eq.plate(eq.make_grid(L=10.0, dz=0.5))
        assert plate.stress_rate(S, d) == couette_stress_rate(S, d, W, G)
    S = np.array([0.5, 1.0])
    np.testing.assert_array_equal(plate.stress_rate(S, 2.0), couette_stress_rate(S, 2.0, W, G))


def test_steady_state_is_eq_dip():
    """At W=5 the run settles on Eq. (dip) with δ=S²−S0² and the exact S(W).

    Measured (dz=0.25, L=40): |S−S_exact| ≈ 1.1e-6, max|ρ−ρ_dip| ≈ 1e-4 (O(dz²)).
    """
    eq = CouettePDE(W=5, S0=S0, Gamma=0.01)
    g = _grid()
    st = eq.initial_state(g, kind="stationary", S=0.75)
    res = eq.solve(
        st,
        t_range=1500,
        backend="numba",
        solver="scipy-continuous",
        method="BDF",
        rtol=1e-8,
        atol=1e-12,
        tracker=None,
    )
    S = eq.get_scalars(res)["S"]
    assert S == pytest.approx(couette_stationary_stress(5, S0), abs=1e-5)
    z = g.axes_coords[0]
    assert np.abs(eq.rho(res) - couette_stationary_profile(z, S, S0)).max() < 1e-3
    assert eq.surface_velocity(res) == pytest.approx(5.0, abs=1e-4)
    assert eq.scalar_nonuniformity(res) == 0.0


def _solve_all(solvers):
    eq = CouettePDE(W=2, S0=S0, Gamma=0.01)
    g = _grid(30.0, 0.5)
    st = eq.initial_state(g, S=0.9)
    table = {
        "runge-kutta": dict(dt=0.02),
        "runge-kutta-adaptive": dict(adaptive=True, dt=0.01, tolerance=1e-8),
        "scipy": dict(method="BDF", rtol=1e-9, atol=1e-14),
        "scipy-continuous": dict(method="BDF", rtol=1e-9, atol=1e-14),
    }
    out = {}
    for name in solvers:
        res = eq.solve(
            st,
            t_range=20,
            backend="numba",
            solver=name.replace("-adaptive", ""),
            tracker=None,
            **table[name],
        )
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


@pytest.mark.parametrize(
    "solver", ["scipy-continuous", pytest.param("runge-kutta", marks=pytest.mark.slow)]
)
def test_store_and_resume_gives_same_answer(tmp_path, solver):
    """Run 0→20 uninterrupted vs 0→10 stored, reload the last frame and the model from
    the file, continue 10→20. Fixed-step RK4: identical to round-off; BDF (restarted at
    the resume, rtol=1e-10): within ~1e-9 (tolerance 1e-7)."""
    from pde.storage import FileStorage

    from pde_granular.pdes.base import GranularPDE
    from pde_granular.runner import read_attributes, simulate

    eq = CouettePDE(W=2, S0=S0, Gamma=0.05)
    g = _grid(30.0, 0.5)
    st = eq.initial_state(g, S=1.0, seed=1e-2)
    kw = (
        dict(dt=0.05, solver="runge-kutta")
        if solver == "runge-kutta"
        else dict(solver=solver, method="BDF", rtol=1e-10, atol=BDF_ATOL)
    )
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
    # the stored frame is the state of an uninterrupted run at t=10 (same solver calls)
    at10, _ = simulate(eq, st, t_end=10.0, **kw)
    assert eq2.get_scalars(last)["S"] == pytest.approx(eq.get_scalars(at10)["S"], abs=1e-12)
    np.testing.assert_allclose(last.data, at10.data, atol=1e-12)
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


def test_local_extrema_uses_the_parabola_vertex_on_uneven_samples():
    """Each extremum is the vertex of the parabola through the sample and its neighbours
    (analysis.extrema.parabola_vertex), also for unequal spacing: exact for a parabola."""
    t = np.array([0.0, 0.7, 1.9, 2.6, 4.0])
    x = -((t - 1.55) ** 2) + 3.0
    tM, xM, tm, xm = local_extrema(t, x)
    assert tm.size == 0 and tM.size == 1
    assert tM[0] == pytest.approx(1.55, abs=1e-12) and xM[0] == pytest.approx(3.0, abs=1e-12)


# ---------------------------------------------------------------------- regime, errors
def test_regime_classifier_on_synthetic_signals():
    """The Couette regime: shared classifier plus the amplitude of a regular oscillation.
    Flat → steady (only after 3 time scales); constant sawtooth → stick-slip; decaying
    oscillation → decaying; growing → undetermined; a ramp shorter than a cycle →
    undetermined with the reason."""
    from pde_granular.scenes.shear import _regime

    t = np.arange(0.0, 700.0, 0.25)
    flat_S, flat_V = 0.7 + 0 * t, 5.0 + 0 * t
    assert _regime(t, flat_S, flat_V, timescale=30.0)[0] == "steady"
    label, reason, _, _ = _regime(t, flat_S, flat_V, timescale=300.0)
    assert label == "undetermined" and "shorter" in reason
    phase = (t % 50.0) / 50.0
    saw = np.where(phase < 0.9, phase, 9 * (1 - phase))
    assert _regime(t, 0.7 + 0.5 * saw, 5 * (saw < 0.05) + 0.1, timescale=10.0)[0] == "stick-slip"
    osc = np.exp(-t / 300.0) * np.sin(2 * np.pi * t / 50.0)
    assert _regime(t, 0.7 + 0.1 * osc, 5 + osc, timescale=10.0)[0] == "decaying"
    grow = np.exp(t / 300.0) * np.sin(2 * np.pi * t / 50.0)
    assert _regime(t, 0.7 + 0.01 * grow, 5 + grow, timescale=10.0)[0] == "undetermined"
    ramp = 0.7 + 1e-3 * t
    label, reason, _, _ = _regime(t, ramp, 0 * t + 1e-30, timescale=100.0)
    assert label == "undetermined" and "cycles" in reason


def test_grid_error_uses_the_measured_order():
    """Three-grid Richardson: for x(h) = X + C h^p (+ a higher-order term, p ≤ 2) the
    estimate of the error of x(h) bounds it and is within 1.3× (safety factor 1.25); the
    measured order is p; differences that do not decrease give 2 × the larger one."""
    from pde_granular.scenes.shear import _grid_error

    for p_true in (1.0, 2.0):
        x = {h: 1.0 + 0.3 * h**p_true + 0.02 * h ** (p_true + 1) for h in (1.0, 0.5, 0.25)}
        err, order, _ = _grid_error(x[1.0], x[0.5], x[0.25])
        true = abs(x[0.5] - 1.0)
        assert true <= err <= 1.3 * true
        assert order == pytest.approx(p_true, abs=0.15)
        err_f, _, _ = _grid_error(x[1.0], x[0.5], x[0.25], of="fine")
        assert abs(x[0.25] - 1.0) <= err_f <= 1.3 * abs(x[0.25] - 1.0)
    # a measured order above the formal 2 (pre-asymptotic coarse value) is capped at 2:
    # W=3.5, dz=1 (discrete S − S_exact = 7.77e-4, 8.20e-5, 2.11e-5 at dz = 2, 1, 0.5)
    err, order, _ = _grid_error(7.77e-4, 8.20e-5, 2.11e-5)
    assert order > 3 and 8.20e-5 < err < 10 * 8.20e-5
    err, order, how = _grid_error(1.0, 1.1, 1.3)
    assert math.isnan(order) and err == pytest.approx(0.4) and "do not decrease" in how
    # oscillatory convergence (W=4, dz=1: discrete S − S_exact = −1.17e-3, 6.08e-5,
    # 1.55e-5 at dz = 2, 1, 0.5): the finest pair with order 1, bounding 6.08e-5
    err, order, how = _grid_error(-1.17e-3, 6.08e-5, 1.55e-5)
    assert math.isnan(order) and "oscillatory" in how and 6.08e-5 < err < 10 * 6.08e-5


def test_level_crossings_find_slip_times_of_a_smooth_signal():
    """Cubic refinement of the crossings of a sampled signal: error ≪ linear interpolation."""
    t = np.arange(0.0, 60.0, 0.5)
    x = np.sin(2 * np.pi * t / 7.3 + 0.4)
    exact = (np.arange(9) * 7.3) + 7.3 * (1 - 0.4 / (2 * np.pi))
    got = level_crossings(t, x, 0.0)
    exact = exact[(exact > t[0]) & (exact < t[-1])]
    assert got.size == exact.size
    assert np.abs(got - exact).max() < 2e-4


# ---------------------------------------------------------------------- scenes, scripts
def _no_work(monkeypatch):
    """Make any simulation a test failure (validation must come before work)."""
    import pde_granular.scenes.shear as shear

    def fail(*a, **k):
        raise AssertionError("a simulation started before the parameters were validated")

    monkeypatch.setattr(shear, "simulate", fail)


@pytest.mark.parametrize(
    "scene_name,overrides,match",
    [
        ("couette", {"dz": 100.0}, r"dz=100.*\[0\.02, 1\]"),
        ("couette", {"dz": 0.0}, "dz=0"),
        ("couette", {"W": -1.0}, "W=-1"),
        ("couette", {"Gamma": 0.0}, "Gamma=0"),
        ("couette", {"S0": float("nan")}, "S0=nan"),
        ("couette", {"sample": 0.0}, "sample=0"),
        ("couette", {"t_end": 2.0}, "t_end=2 must be at least 20"),
        ("couette", {"solver": "magic"}, "solver='magic'"),
        ("couette", {"form": "x"}, "form='x'"),
        ("couette", {"init": "foam"}, "init='foam'"),
        ("couette", {"W": 0.0, "init": "stationary"}, "needs W > 0"),
        ("couette", {"L": 5.0}, "L=5"),
        ("couette", {"W": 5.0, "L": 12.0}, "too short"),
        ("couette", {"transient": 800.0}, "transient=800"),
        ("couette", {"solver": "euler", "dt": 0.1}, "dt=0.1 exceeds"),
        ("couette-stress", {"W_min": 5.0, "W_max": 4.0}, "W_min=5 must not exceed"),
        ("couette-stress", {"W_step": 0.0}, "W_step=0"),
        ("couette-bifurcation", {"W_max": 500.0}, "W_max=500"),
        ("shear-3d", {"dz": 2.0}, "dz=2"),
        ("shear-3d", {"phi0": 0.7, "phi1": 0.6}, "phi1"),
        ("shear-3d", {"c0": 1.01, "sigma_xy": 80.0}, "P="),
        ("shear-3d", {"u_fit_min": 1e-4, "u_fit_max": 5e-4}, "at least 10"),
    ],
)
def test_bad_scene_parameters_are_rejected_before_any_work(
    monkeypatch, scene_name, overrides, match
):
    from pde_granular.scenes import run_scene

    _no_work(monkeypatch)
    with pytest.raises(ParameterError, match=match):
        run_scene(scene_name, overrides, quick=True)


def test_couette_steady_error_estimate_bounds_the_true_error():
    """W=8 (quick): S_final against the exact stationary S(W). The estimate is a grid
    error from runs at 2·dz and dz/2 with the *measured* order (≈2, never 0 by
    construction) plus relaxation and depth; it must bound the true error and be within
    10× of it (measured: true 2.9e-8, estimate 4.7e-8; W=5: 4.28e-6, 5.3e-6, order 2.01)."""
    from pde_granular.scenes import run_scene

    r = run_scene("couette", {"W": 8.0, "t_end": 500.0, "sample": 0.5}, quick=True)
    assert r["regime"] == "steady" and r["status"] == "agrees"
    d = r["error_details"]
    assert d["dz"] > 0 and 1.3 < d["dz_order"] < 2.5  # W=8: 1.64 (2·dz = 1 pre-asymptotic)
    (rec,) = r["checks"]
    assert rec["true_error"] <= rec["error"] <= 10 * rec["true_error"]
    assert rec["error"] == r["error_estimate"]
    assert rec["reference"] == pytest.approx(couette_stationary_stress(8.0, S0), rel=1e-15)


def test_couette_small_gamma_short_run_is_undetermined():
    """Γ=1e-3, W=2 in 700 time units (period ≈ 700–900 > half the run): S only ramps, so
    the label is undetermined with the reason (no steady label, no check that agrees)."""
    from pde_granular.scenes import run_scene

    r = run_scene("couette", {"Gamma": 1e-3, "dz": 1.0, "sample": 0.5}, quick=True)
    assert r["regime"] == "undetermined"
    assert "cycles" in r["regime_reason"] and "t_end" in r["regime_reason"]
    assert r["S_max"] > 1.3 and r["error_estimate"] is None
    assert r.get("status") != "agrees"


def test_couette_large_W_result_and_figures(tmp_path):
    """W=50: S is √(½+S0²) to all digits (ε = 6e-43). The figures are drawn through
    ctx.save_figure with the ε-form of Eq. (dip) (the rounded S used to make the scene exit
    with an error and lose the result); the result holds a check that agrees."""
    from pde_granular.scenes import RunContext, run_scene

    r = run_scene(
        "couette",
        {"W": 50.0, "t_end": 500.0, "sample": 0.5, "dz": 1.0},
        RunContext(outdir=tmp_path, quiet=True),
        quick=True,
    )
    assert "figure_errors" not in r
    assert (tmp_path / "couette_profiles.png").stat().st_size > 0
    assert r["regime"] == "steady" and r["status"] == "agrees"
    (rec,) = r["checks"]
    assert rec["true_error"] <= rec["error"] <= 10 * rec["true_error"] + 1e-12


def test_couette_figure_failure_keeps_the_result(tmp_path, monkeypatch):
    """A figure that fails to draw is a warning and a ``figure_errors`` entry, not a lost
    result."""
    import pde_granular.theory.couette as th
    from pde_granular.scenes import RunContext, run_scene

    def broken(*a, **k):
        raise ValueError("drawing failed")

    monkeypatch.setattr(th, "couette_stationary_profile", broken)
    with pytest.warns(RuntimeWarning, match="could not be drawn"):
        r = run_scene(
            "couette",
            {"W": 5.0, "t_end": 300.0, "sample": 0.5, "error_run": False},
            RunContext(outdir=tmp_path, quiet=True),
            quick=True,
        )
    assert any("drawing failed" in e for e in r["figure_errors"])
    assert r["regime"] == "steady" and r["S_final"] > 0.7
    assert (tmp_path / "couette_timeseries.png").exists()


def test_scripts_tiny(tmp_path):
    import importlib.util
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "scripts"
    spec = importlib.util.spec_from_file_location(
        "couette_example", root / "examples" / "couette.py"
    )
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    summary, err = mod.main(["--tiny", "--outdir", str(tmp_path)])
    assert (tmp_path / "oscill.png").exists() and (tmp_path / "shear.png").exists()
    assert summary["S_max"] > 1.0 and summary["V0_max"] > 10  # a slip happened
    # W=5, dz=0.5, t=250 against the exact S(W): the O(dz²) error of the discrete steady
    # state is 4.28e-6 (Newton on the same grid, test_sliding_state_converges_at_second_order)
    assert 4e-6 < err < 1e-4


def test_sliding_state_converges_at_second_order():
    """The discrete sliding state (Newton, exact Jacobian) converges to the exact S(W) at
    second order in dz (error ratio 4 per halving, measured 3.97–3.99 at W=5), and its
    slowest eigenvalue converges too (stable at W=5)."""
    eq = CouettePDE(W=5.0, S0=S0, Gamma=0.01)
    S_ex = couette_stationary_stress(5.0, S0)
    errs, lams = [], []
    for dz in (1.0, 0.5, 0.25):
        g = eq.make_grid(L=60.0, dz=dz)
        u, S, ok = eq.sliding_state(g)
        assert ok
        errs.append(S - S_ex)
        lam = eq.relaxation_modes(g, u, S, k=1)[0]
        lams.append(complex(lam.real, abs(lam.imag)))  # one of the complex pair
    assert all(e > 0 for e in errs)
    assert errs[0] / errs[1] == pytest.approx(4.0, rel=0.05)
    assert errs[1] / errs[2] == pytest.approx(4.0, rel=0.03)
    assert all(lam.real < 0 for lam in lams)
    assert abs(lams[2] - lams[1]) < abs(lams[1] - lams[0])


# ---------------------------------------------------------------------- independent references
def _mol_u(y, W, n, dz, Gamma):
    """Method-of-lines rates of the u = 1−ρ form, written here from Eqs. (op-eq_couette1),
    (v1), (sigma3): u_t = u_zz − u(1−u)(1−u−δ), δ = S²−S0²; u(−L)=0 (antisymmetric ghost),
    u_z(0)=0 (symmetric ghost); Ṡ = Γ(W − S Σu dz)."""
    u, S = y[:n], y[n]
    d = S * S - S0 * S0
    ghost = np.concatenate([[-u[0]], u, [u[-1]]])
    out = np.empty(n + 1)
    out[:n] = (ghost[:-2] - 2 * u + ghost[2:]) / dz**2 - u * (1 - u) * (1 - u - d)
    out[n] = Gamma * (W - S * u.sum() * dz)
    return out


def _hopf_reference(Gamma, L, dz):
    """W where the discrete sliding state loses stability, from scipy's root (its own
    finite-difference Jacobian) and eigenvalues of a central-difference Jacobian."""
    from scipy.optimize import brentq, root

    n = int(round(L / dz))
    z = -L + dz * (np.arange(n) + 0.5)

    def growth(W):
        S = couette_stationary_stress(W, S0)
        y0 = np.concatenate([1 - couette_stationary_profile(z, S, S0), [S]])
        sol = root(lambda y: _mol_u(y, W, n, dz, Gamma), y0, method="hybr", tol=1e-13)
        assert sol.success
        h = 1e-7
        J = np.column_stack(
            [
                (_mol_u(sol.x + h * e, W, n, dz, Gamma) - _mol_u(sol.x - h * e, W, n, dz, Gamma))
                / (2 * h)
                for e in np.eye(n + 1)
            ]
        )
        return np.linalg.eigvals(J).real.max()

    return brentq(growth, 2.0, 4.0, xtol=1e-6)


def test_hopf_point_against_independent_linear_stability_and_runs():
    """W_H (loss of stability of sliding) from hopf_point against an independent linear
    stability computation written here (scipy root + finite-difference Jacobian of the
    method-of-lines system); time-stepped runs from the slightly perturbed steady state
    decay above W_H and grow below it (the time-stepping value is bracketed)."""
    from pde_granular.scenes.shear import hopf_point

    W_ref = _hopf_reference(0.01, 40.0, 0.5)
    W_H = hopf_point(S0, 0.01, L=40.0, dz=0.5, xtol=1e-6)
    assert W_H == pytest.approx(W_ref, abs=1e-4)
    growth = {}
    for W in (W_H - 0.1, W_H + 0.1):
        eq = CouettePDE(W=W, S0=S0, Gamma=0.01)
        g = eq.make_grid(L=40.0, dz=0.5)
        st = eq.initial_state(g, kind="stationary")
        eq.set_scalars(st, S=eq.get_scalars(st)["S"] * 1.002)
        tr = StickSlipTracker.for_model(eq, interrupts=0.5)
        eq.solve(
            st,
            t_range=600,
            backend="numba",
            solver="scipy-continuous",
            method="BDF",
            rtol=1e-9,
            atol=BDF_ATOL,
            tracker=[tr],
        )
        v = np.array(tr.V0)
        n = len(v) // 3
        growth[W > W_H] = np.ptp(v[-n:]) / np.ptp(v[:n])
    assert growth[True] < 0.8 and growth[False] > 1.25, growth


def _mol_log_reference(Gamma, T, L=30.0, dz=0.5, W=2.0, rtol=1e-9):
    """Independent SciPy solve_ivp (BDF, analytic sparse Jacobian) of the method-of-lines
    system in w = ln(1−ρ), written here; returns the slip times (V(0) = W upwards)."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq
    from scipy.sparse import csc_matrix

    n = int(round(L / dz))
    i = np.arange(n)
    rows = np.concatenate([i, i[1:], i[:-1], i, np.full(n, n), [n]])
    cols = np.concatenate([i, i[:-1], i[1:], np.full(n, n), i, [n]])

    def rhs(t, y):
        w, S = y[:n], y[n]
        u = np.exp(np.minimum(w, 700.0))
        d = S * S - S0 * S0
        left = np.concatenate([[-1.0], np.exp(np.minimum(w[:-1] - w[1:], 700.0))])
        right = np.concatenate([np.exp(np.minimum(w[1:] - w[:-1], 700.0)), [1.0]])
        return np.concatenate(
            [(left + right - 2) / dz**2 - (1 - u) * (1 - u - d), [Gamma * (W - S * u.sum() * dz)]]
        )

    def jac(t, y):
        w, S = y[:n], y[n]
        u = np.exp(np.minimum(w, 700.0))
        d = S * S - S0 * S0
        lo = np.exp(np.minimum(w[:-1] - w[1:], 700.0)) / dz**2
        up = np.exp(np.minimum(w[1:] - w[:-1], 700.0)) / dz**2
        diag = u * (1 - u - d) + u * (1 - u)
        diag[1:] -= lo
        diag[:-1] -= up
        vals = np.concatenate(
            [diag, lo, up, 2 * S * (1 - u), -Gamma * S * u * dz, [-Gamma * u.sum() * dz]]
        )
        return csc_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))

    z = -L + dz * (i + 0.5)
    y0 = np.concatenate([np.log(1e-3) + z, [1.0]])
    sol = solve_ivp(
        rhs, (0.0, T), y0, method="BDF", rtol=rtol, atol=rtol, jac=jac, dense_output=True
    )
    assert sol.status == 0

    def V(t):
        y = sol.sol(t)
        return y[n] * np.exp(y[:n]).sum(axis=0) * dz

    tt = np.linspace(0.0, T, int(20 * T) + 1)
    g = V(tt) - W
    idx = np.nonzero((g[:-1] < 0) & (g[1:] >= 0))[0]
    return np.array([brentq(lambda t: V(t) - W, tt[k], tt[k + 1], xtol=1e-10) for k in idx])


def _code_slip_times(cls, Gamma, T, L=30.0, dz=0.5, **solver):
    from pde_granular.runner import simulate

    eq = cls(W=2.0, S0=S0, Gamma=Gamma)
    g = eq.make_grid(L=L, dz=dz)
    tr = StickSlipTracker.for_model(eq, interrupts=0.5, transient=0.0)
    _, info = simulate(eq, eq.initial_state(g, S=1.0), t_end=T, trackers=[tr], **solver)
    return level_crossings(tr.times, tr.V0, 2.0), info


def test_slip_times_against_independent_solve_ivp():
    """Γ=0.01, W=2: the slips of the log-form model run by the package (scipy-continuous,
    reduced system, cached kernels) fall at the times of an independent solve_ivp of the
    same method-of-lines system written in this test. Measured agreement 3e-4..7e-4
    (sampling 0.5 with cubic refinement; tolerances 1e-9)."""
    from pde_granular.pdes.couette import CouetteLogPDE

    ref = _mol_log_reference(0.01, 240.0)
    got, _ = _code_slip_times(
        CouetteLogPDE, 0.01, 240.0, solver="scipy-continuous", method="BDF", rtol=1e-9, atol=1e-9
    )
    assert got.size == ref.size >= 3
    assert np.abs(got - ref).max() < 5e-3


@pytest.mark.slow
def test_small_gamma_period_against_independent_solve_ivp():
    """Γ=1e-3, W=2 (each slip triggered by an exponentially small remnant of 1−ρ,
    ≈1e-119): the u form (BDF, pure relative tolerance) and the log form give the slips of
    the independent solve_ivp reference (measured period 686.478 at L=30, dz=0.5; the
    period depends on L here: 877.5 at L=60, dz=0.25, see notes/couette.md), and the log
    form needs far fewer steps. With atol=1e-30 the u form's solid never failed again."""
    from pde_granular.pdes.couette import CouetteLogPDE

    ref = _mol_log_reference(1e-3, 2300.0)
    assert ref.size >= 4
    P_ref = np.diff(ref)[-1]
    w_times, w_info = _code_slip_times(
        CouetteLogPDE, 1e-3, 2300.0, solver="scipy-continuous", method="BDF", rtol=1e-8, atol=1e-8
    )
    u_times, u_info = _code_slip_times(
        CouettePDE, 1e-3, 2300.0, solver="scipy-continuous", method="BDF", rtol=1e-8, atol=BDF_ATOL
    )
    for times in (w_times, u_times):
        assert times.size == ref.size
        assert np.abs(times - ref).max() < 0.05
        assert np.diff(times)[-1] == pytest.approx(P_ref, rel=1e-4)
    steps = [info.get("solver", info)["steps"] for info in (w_info, u_info)]
    assert steps[0] < steps[1]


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

    from pde_granular.pdes.ode_coupled import ODECoupledPDE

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
    res, info = eq.solve(
        st,
        t_range=5.0,
        backend="numba",
        solver="scipy-continuous",
        method="BDF",
        rtol=1e-8,
        atol=1e-12,
        tracker=None,
        ret_info=True,
    )
    assert info["solver"]["compiled_rhs"] and info["solver"]["reduced"]
    M = eq.get_scalars(res)["M"]
    assert M > 0.5 * total0  # most of the mass was absorbed: e^{-1.5}
    assert res[0].integral + M == pytest.approx(total0, rel=1e-6)
    assert res[0].integral == pytest.approx(total0 * math.exp(-0.3 * 5.0), rel=1e-5)


def test_log_form_is_the_same_discrete_model():
    """CouetteLogPDE (w = ln(1−ρ)) is the u-scheme divided by u: same rates (w_t·u = u_t),
    consistent compiled rhs, and an exact reduced Jacobian (against central differences)."""
    from pde_granular.pdes.couette import CouetteLogPDE

    # η small enough that η e^{−w} (≤ ~1e2 here) does not swamp the FD Jacobian check
    eqw = CouetteLogPDE(W=2.0, S0=S0, Gamma=1e-3, eta=1e-14)
    equ = CouettePDE(W=2.0, S0=S0, Gamma=1e-3, eta=1e-14)
    g = _grid(30.0, 0.5)
    sw, su = eqw.initial_state(g, S=1.1), equ.initial_state(g, S=1.1)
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


@pytest.mark.parametrize(
    "bc",
    [
        None,
        {"x-": {"value": 0.05}, "x+": {"type": "moving_plate"}},
        {"x-": {"derivative": 0.0}, "x+": {"type": "moving_plate", "value": 0.02}},
    ],
)
def test_bc_is_what_both_right_hand_sides_apply(bc):
    """eq.bc (py-pde vocabulary, default ρ = 1 at the bottom, the moving plate ρ_z = 0 at
    z = 0) is used by the NumPy rate (py-pde laplace) and the cached kernels alike; the
    exact sparse Jacobian follows it (against central differences)."""
    from pde_granular.pdes.couette import default_bc

    eq = CouettePDE(W=5.0, bc=bc)
    if bc is None:
        assert eq.bc == default_bc(5.0, 0.01)
    else:
        assert eq.bc["x-"] == bc["x-"] and eq.bc["x+"]["type"] == "moving_plate"
    g = eq.make_grid(L=20.0, dz=0.5)
    st = eq.initial_state(g, kind="stationary")
    ref = eq.evolution_rate(st).data
    y = eq.compress(st.data)
    f = eq.make_reduced_rhs(st)
    np.testing.assert_allclose(f(0.0, y)[:-1], ref[0], rtol=0, atol=1e-12)
    assert f(0.0, y)[-1] == pytest.approx(ref[1, 0], abs=1e-14)
    eq.check_rhs_consistency(eq.make_pde_rhs(st, backend="numba"), st, tol=1e-10)
    J = eq.make_reduced_jacobian(st)(0.0, y).toarray()
    h = 1e-6
    for k in (0, 1, g.shape[0] - 1, g.shape[0]):
        e = np.zeros_like(y)
        e[k] = h
        fd = (f(0.0, y + e) - f(0.0, y - e)) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-6, atol=1e-7)


def test_moving_plate_is_a_neumann_condition_for_py_pde():
    """py-pde applies the moving plate as its Neumann condition: the same ghost cell and
    the same Laplacian as {"derivative": v}, for NumPy and compiled operators."""
    from pde import ScalarField
    from pde.grids.boundaries.local import NeumannBC

    from pde_granular.pdes.couette import MovingPlateBC

    bc = {"x-": {"value": 0.0}, "x+": {"type": "moving_plate", "value": 0.3}}
    eq = CouettePDE(W=4.0, Gamma=0.02, bc=bc)
    g = eq.make_grid(L=12.0, dz=0.5)
    plate = eq.plate(g)
    assert isinstance(plate, MovingPlateBC) and isinstance(plate, NeumannBC)
    assert plate.law == (4.0, 0.02)
    u = ScalarField.from_expression(g, "exp(x/3) * (1 + 0.2*sin(2*x))")
    plain = {"x-": {"value": 0.0}, "x+": {"derivative": 0.3}}
    np.testing.assert_allclose(
        u.laplace(bc=eq.bc).data, u.laplace(bc=plain).data, rtol=0, atol=1e-13
    )
    ghosts = []
    for b in (eq.bc, plain):
        u.set_ghost_cells(bc=b)
        ghosts.append(u._data_full[[0, -1]].copy())
    np.testing.assert_array_equal(*ghosts)
    assert plate.copy() == plate and str(plate).startswith('{"type": "moving_plate"')
    assert "d_t S" in plate.get_mathematical_representation("u")


def test_every_right_hand_side_takes_the_stress_rate_from_the_plate():
    """The NumPy rate, the compiled rate, the reduced right-hand side and its Jacobian all
    evaluate Ṡ by the plate object of eq.bc: give the plate another law (bypassing the
    constructor's consistency check) and each of them follows it, Ṡ = Γ'(W' − S∫u)."""
    eq = CouettePDE(W=5.0, Gamma=0.01)
    g = eq.make_grid(L=20.0, dz=0.5)
    st = eq.initial_state(g, kind="stationary")
    S = eq.get_scalars(st)["S"]
    deficit = eq.deficit(st)
    eq.bc = {**eq.bc, "x+": {**eq.bc["x+"], "W": 3.0, "Gamma": 0.05}}
    expect = 0.05 * (3.0 - S * deficit)
    assert eq.evolution_rate(st).data[1, 0] == pytest.approx(expect, rel=1e-12)
    rhs = eq.make_pde_rhs(st, backend="numba")
    assert rhs(st.data, 0.0)[1, 0] == pytest.approx(expect, rel=1e-12)
    y = eq.compress(st.data)
    assert eq.make_reduced_rhs(st)(0.0, y)[-1] == pytest.approx(expect, rel=1e-12)
    J = eq.make_reduced_jacobian(st)(0.0, y).toarray()
    assert J[-1, -1] == pytest.approx(-0.05 * deficit, rel=1e-12)


def test_the_plate_must_be_the_moving_plate_of_the_model():
    with pytest.raises(ParameterError, match="moving plate"):
        CouettePDE(bc={"x-": {"value": 0.0}, "x+": {"derivative": 0.0}})
    with pytest.raises(ParameterError, match="differs from the model"):
        CouettePDE(W=5.0, bc={"x-": {"value": 0.0}, "x+": {"type": "moving_plate", "W": 4.0}})
    eq = CouettePDE(W=2.5, Gamma=0.02, bc={"x-": {"derivative": 0.0}, "x+": "moving_plate"})
    back = CouettePDE.from_spec(eq.spec())
    assert back.bc == eq.bc and back.bc["x+"]["W"] == 2.5


def test_log_form_refuses_other_bcs_and_periodic():
    from pde_granular.pdes.couette import CouetteLogPDE

    g = CouettePDE().make_grid(L=20.0, dz=0.5)
    eq = CouetteLogPDE(W=5.0, bc={"x-": {"value": 0.1}, "x+": {"type": "moving_plate"}})
    with pytest.raises(ParameterError, match="log form"):
        eq.make_reduced_rhs(eq.initial_state(g, kind="stationary"))


def test_stick_slip_tracker_series():
    from pde_granular.runner import simulate

    eq = CouettePDE(W=2.0)
    g = eq.make_grid(L=20.0, dz=0.5)
    tr = StickSlipTracker.for_model(eq, interrupts=0.5)
    simulate(
        eq,
        eq.initial_state(g, S=1.0),
        t_end=5.0,
        trackers=[tr],
        solver="scipy-continuous",
        method="BDF",
        rtol=1e-6,
        atol=BDF_ATOL,
    )
    s = tr.series()
    assert set(s) == {"times", "V0", "S"}
    assert s["times"].shape == s["V0"].shape == s["S"].shape and s["times"].size >= 10
    np.testing.assert_array_equal(s["S"], tr.S)


def test_work_precision_couette_rows():
    """Each row an actual run, its error against the exact S(W): the second-order grid
    error of the scheme (≈ 1.7e-5·dz² at W=5), the same for BDF and Newton."""
    from pde_granular.scenes import run_scene

    res = run_scene(
        "work-precision-couette",
        dict(dzs=[0.5], t_end=60.0, solvers=["scipy-continuous-BDF", "newton"]),
    )
    rows = res["work_precision"]
    assert [r["solver"] for r in rows] == ["scipy-continuous-BDF", "newton"]
    for r in rows:
        assert set(r) >= {"scheme", "solver", "resolution", "wall_s", "error", "reference"}
        assert 0.5 * 1.7e-5 * 0.25 < r["error"] < 2.0 * 1.7e-5 * 0.25
