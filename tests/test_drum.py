"""RotatingDrumPDE (Eqs. z00, delta0), the steady profile of Eq. (jj), drum noise,
DrumHysteresisTracker."""

import math

import numpy as np
import pytest

from pde_granular import ParameterError, RotatingDrumPDE
from pde_granular.closures import flux_f
from pde_granular.numerics.noise import counter_normal
from pde_granular.runner import simulate
from pde_granular.scenes.deep_layer import (
    drum_state,
    stepper_fixed_point_error,
    wall_corrected_flux,
)
from pde_granular.theory.drum import (
    cube_root_profile,
    steady_delta,
    steady_drum_bvp,
    steady_drum_flux,
    steady_drum_profile,
)
from pde_granular.trackers import DrumHysteresisTracker


def _random_state(eq, dx=1.0, seed=3):
    rng = np.random.default_rng(seed)
    st = drum_state(eq, dx, "theory")
    st[0].data[:] *= rng.uniform(0.5, 1.5, st[0].data.size)
    st[0].data[::5] = 0.0
    st[1].data[:] += rng.normal(0, 0.1, st[1].data.size)
    return st


@pytest.mark.parametrize("regularization", ["walls", "printed", "none"])
@pytest.mark.parametrize("convection", ["G1", "definition"])
def test_rhs_numpy_matches_numba(regularization, convection):
    eq = RotatingDrumPDE(omega=0.02, s0=30.0, regularization=regularization, convection=convection)
    st = _random_state(eq)
    eq.check_rhs_consistency(eq.make_pde_rhs(st, backend="numba"), st)


def test_regularization_forms():
    eq = RotatingDrumPDE(s0=100.0, zeta0=0.2)
    s = np.array([-100.0, -95.0, 0.0, 99.9])
    r = eq.regularization_rate(s)
    # 'walls' (paper-notes item 2): 1 − tanh(ζ0(s0−|s|)) = 1 at the walls, ~0 in the bulk
    assert r[0] == pytest.approx(1.0) and r[2] < 1e-15
    assert r[1] == pytest.approx(1 - math.tanh(1.0))
    printed = RotatingDrumPDE(s0=100.0, regularization="printed").regularization_rate(s)
    assert printed[2] == pytest.approx(1.0) and printed[0] == 0.0


def test_no_mass_flux_through_walls():
    # z0 = 0 on the wall faces (ghost −z0) and f odd ⇒ J = 0 there exactly
    eq = RotatingDrumPDE(omega=0.02, s0=30.0)
    st = _random_state(eq)
    assert eq.wall_flux(st) == (0.0, 0.0)


def test_steady_profile_theory():
    s = np.linspace(-100, 100, 401)
    z = steady_drum_profile(s, 0.004, 100.0)
    # solves (μβ/3) f(z0) = Ω(s0²−s²)/2 (Eq. jj with the full f); z0(±s0) = 0
    assert np.allclose(
        0.2 * 3.15 / 3 * flux_f(z), steady_drum_flux(s, 0.004, 100.0), rtol=1e-13, atol=1e-14
    )
    assert z[0] == 0.0 and z[-1] == 0.0
    # tends to the cube-root law when z0 ≫ √(2π²) (ratio → 1 as Ω grows)
    big = steady_drum_profile(0.0, 0.9, 1000.0) / cube_root_profile(0.0, 0.9, 1000.0)
    assert 0.99 < big < 1.0
    # δ of a uniform steady layer: F(z0, δ*) = 0; → ½ for deep layers
    assert steady_delta(40.0) == pytest.approx(0.5, abs=1e-15)


def test_bvp_solves_the_unreduced_steady_equations():
    # the BVP eliminates δ algebraically; check the original pair on a fine uniform mesh
    # by finite differences: 0 = z0'' + F − μ G z0' and 0 = Ω + J'' − r δ, J = c f(z0),
    # plus the global balance ∫(Ω − r δ) ds = −[J']_{−s0}^{s0} and z0(±s0) = 0
    from pde_granular.closures import convection_G_tanh, source_F

    om, s0 = 0.1, 50.0
    bvp = steady_drum_bvp(om, s0)
    assert bvp.reference_error < 1e-8
    h = 1e-3
    s = np.linspace(-s0 + 1.0, s0 - 1.0, 20001)
    z = lambda x: bvp.z0_at(x)  # noqa: E731
    c = 0.2 * 3.15 / 3
    zpp = (z(s + h) - 2 * z(s) + z(s - h)) / h**2
    zp = (z(s + h) - z(s - h)) / (2 * h)
    d = bvp.delta_at(s)
    res_z = zpp + source_F(z(s), d) - 0.2 * convection_G_tanh(z(s)) * zp
    J = lambda x: c * flux_f(z(x))  # noqa: E731
    Jpp = (J(s + h) - 2 * J(s) + J(s - h)) / h**2
    r = 1 - np.tanh(0.2 * (s0 - np.abs(s)))
    res_d = om + Jpp - r * d
    assert np.max(np.abs(res_z)) < 1e-4 and np.max(np.abs(res_d)) < 1e-4
    assert abs(bvp.z0_at(-s0)) < 1e-12 and abs(bvp.z0_at(s0)) < 1e-12
    sw = bvp.s
    Jp = lambda x: (J(x + h) - J(x - h)) / (2 * h)  # noqa: E731
    lhs = np.trapezoid(om - (1 - np.tanh(0.2 * (s0 - np.abs(sw)))) * bvp.delta, sw)
    assert lhs == pytest.approx(-(Jp(s0 - h) - Jp(-s0 + h)), rel=1e-4)
    # Eq. (jj) neglects the wall term: it is deeper than the model's steady state
    assert steady_drum_profile(0.0, om, s0) > bvp.center + 0.1


def test_discrete_steady_state_converges_to_bvp_first_order():
    # Newton on the semi-discrete equations at dx = 1, 0.5: the error of z0(0) against
    # the independent SciPy BVP falls at an order between 1 and 2 (first-order upwind
    # convection, second-order diffusion), and the Richardson estimate with p = 1 (the
    # scene's STEADY_ORDER) bounds the dx = 1 error without exceeding it tenfold
    from pde_granular.analysis import richardson_error
    from pde_granular.pdes.rotating_drum import steady_from_theory

    eq = RotatingDrumPDE(omega=0.3, s0=30.0)
    bvp = steady_drum_bvp(0.3, 30.0)
    zc = []
    for dx in (1.0, 0.5):
        st, info = steady_from_theory(eq, dx, bvp=bvp)
        assert info["converged"] and info["residual"] < 1e-10
        zc.append(eq.center_value(st))
    e1, e2 = abs(zc[0] - bvp.center), abs(zc[1] - bvp.center)
    assert 1.0 < np.log2(e1 / e2) < 2.0
    est = richardson_error(zc[0], zc[1], 1.0, of="coarse")
    assert e1 <= est <= 10 * e1


def test_run_relaxes_to_the_discrete_steady_state():
    # started on Eq. (jj), a stable drum (s0 = 20, Ω = 0.3: Re λ1 = −0.024) relaxes to the
    # Newton steady state of its own discretization up to the splitting error of the
    # sub-steps, which is first order in the sub-step: halving the safety factor halves it
    eq = RotatingDrumPDE(omega=0.3, s0=20.0)
    final, info = simulate(
        eq, drum_state(eq, 1.0, "theory"), 700.0, dt=0.1, solver="deep-layer-euler"
    )
    steady, newton = eq.steady_state(final)
    lam = eq.leading_eigenvalues(steady, 1)[0]
    assert newton["converged"] and lam.real < -0.02
    off1 = np.max(np.abs(final[0].data - steady[0].data))
    half = eq.solve(
        final,
        t_range=(700.0, 950.0),
        dt=0.1,
        solver="deep-layer-euler",
        backend="numba",
        tracker=None,
        safety=0.45,
    )
    off2 = np.max(np.abs(half[0].data - steady[0].data))
    assert 1.8 < off1 / off2 < 2.2
    assert off1 < 5e-4  # ≪ the grid error at dx = 1 (2e-2 in max norm)
    assert np.all(final[0].data > 0)


def test_wall_corrected_flux_identity_on_the_bvp():
    # steady: J'' = −Ω + r δ with J(±s0) = 0, so J = Ω(s0²−s²)/2 − ∫ g r δ (the Green's
    # function form of wall_corrected_flux) holds for the BVP solution (midpoint rule,
    # error O(ds²)); the bare Eq. (jj) misses the wall term by several % of Ω s0²/2
    om, s0 = 0.1, 50.0
    bvp = steady_drum_bvp(om, s0)
    eq = RotatingDrumPDE(omega=om, s0=s0)
    s = eq.make_grid(dx=0.25).axes_coords[0]
    J = 0.2 * 3.15 / 3 * flux_f(bvp.z0_at(s))
    Jw = wall_corrected_flux(s, bvp.delta_at(s), eq.regularization_rate(s), om, s0)
    scale = 0.5 * om * s0**2
    assert np.max(np.abs(J - Jw)) / scale < 1e-3
    assert np.max(np.abs(J - steady_drum_flux(s, om, s0))) / scale > 0.02


def test_jacobian_matches_dense_differences():
    eq = RotatingDrumPDE(omega=0.2, s0=12.0)
    st = _random_state(eq)
    st[0].data[:] = np.abs(st[0].data) + 0.1
    J = eq.jacobian(st).toarray()
    rates = eq._discrete_rhs(st.grid)
    y = np.concatenate([st[0].data, st[1].data])
    D = np.empty_like(J)
    for j in range(y.size):
        e = np.zeros_like(y)
        e[j] = 1e-6 * max(1.0, abs(y[j]))
        D[:, j] = (rates(y + e) - rates(y - e)) / (2 * e[j])
    assert np.max(np.abs(J - D)) < 1e-6 * np.max(np.abs(D))


@pytest.mark.slow
def test_hopf_threshold_brackets_a_sign_change_confirmed_by_runs():
    # the steady state loses stability at Ω_H (leading eigenvalue crosses Re λ = 0);
    # time-stepped runs from the perturbed steady state grow below and decay above it at
    # the eigenvalue's rate
    from pde_granular.pdes.rotating_drum import hopf_threshold, steady_from_theory

    h = hopf_threshold(1e-3, 0.5, s0=30.0, rtol=0.01)
    lo, hi = h["bracket"]
    assert lo < h["omega_hopf"] < hi and hi - lo <= 0.011 * hi
    assert h["growth_low"] > 0 > h["growth_high"]
    for om in (0.7 * h["omega_hopf"], 1.5 * h["omega_hopf"]):
        eq = RotatingDrumPDE(omega=om, s0=30.0)
        st, _ = steady_from_theory(eq, 1.0)
        lam = complex(eq.leading_eigenvalues(st, 1)[0])
        zs = eq.center_value(st)
        st[0].data[:] *= 1 + 1e-4 * np.cos(np.pi * st.grid.axes_coords[0] / 60.0)
        rec = []
        from pde.trackers import CallbackTracker

        T = 3.0 / abs(lam.real)
        cb = CallbackTracker(
            lambda s, t: rec.append((t, abs(eq.center_value(s) - zs))), interrupts=0.5
        )
        eq.solve(st, t_range=T, dt=0.1, solver="deep-layer-euler", backend="numba", tracker=[cb])
        r = np.array(rec)
        period = 2 * np.pi / abs(lam.imag)
        first = r[(r[:, 0] > T / 3) & (r[:, 0] < T / 3 + 2 * period), 1].max()
        last = r[r[:, 0] > T - 2 * period, 1].max()
        rate = np.log(last / first) / (T - 2 * period - T / 3)
        assert np.sign(rate) == np.sign(lam.real)
        assert rate == pytest.approx(lam.real, rel=0.3)


@pytest.mark.slow
def test_discrete_steady_state_below_the_threshold_is_unstable_at_the_papers_omega():
    # the paper's Ω = 0.004 at s0 = 100: the steady state exists (Newton, continued from
    # deeper layers) but grows at Re λ1 ≈ +0.06 — the drum avalanches instead
    from pde_granular.pdes.rotating_drum import steady_from_theory

    eq = RotatingDrumPDE(omega=0.004, s0=100.0)
    st, info = steady_from_theory(eq, 1.0)
    assert info["converged"]
    lam = eq.leading_eigenvalues(st, 1)[0]
    assert lam.real > 0.01


def test_quiescent_phases_reach_tiny_z0_and_stay_positive():
    # Ω = 0.004 from rest: an avalanche, then a quiescent phase with z0 ≪ 1e-20. z0 stays
    # positive and finite (nothing clipped), and with the layer at rest (J'' ~ 2π²c z0'' ≈
    # 1e-40) δ at the centre climbs at exactly Ω − r δ (r = 1 − tanh(ζ0 (s0 − ½)) = 5e-9
    # in the two centre cells)
    eq = RotatingDrumPDE(omega=0.004, s0=50.0)
    st = drum_state(eq, 1.0, "rest")
    tr = DrumHysteresisTracker(
        interrupts=1.0,
        aux={"delta": lambda s: float(np.interp(0.0, s.grid.axes_coords[0], s[1].data))},
    )
    final, info = simulate(eq, st, 600.0, dt=0.1, solver="deep-layer-euler", trackers=[tr])
    t = np.asarray(tr.times)
    v = np.asarray(tr.values)
    d = np.asarray(tr.aux_values["delta"])
    assert v.max() > 1.0  # an avalanche happened
    quiet = (t > 300) & (v < 1e-20)
    assert quiet.sum() > 100
    assert np.all(v[quiet] > 0) and np.all(np.isfinite(v))
    assert 0 < v[t > 300].min() < 1e-40
    rate = np.diff(d[quiet]) / np.diff(t[quiet])
    r0 = 1 - math.tanh(0.2 * 49.5)  # wall term in the two centre cells s = ±0.5
    expected = 0.004 - r0 * 0.5 * (d[quiet][1:] + d[quiet][:-1])
    assert np.max(np.abs(rate - expected)) < 1e-11
    assert np.all(final[0].data > 0) and np.all(np.isfinite(final[0].data))
    assert info["solver"]["post_step_data"][0] == 0.0  # nothing had to be clipped


def test_small_z0_uses_the_series_of_F():
    # F(z0, δ) = (δ−1) z0 + O(z0²) (Eq. Fz): the series keeps full relative accuracy at
    # z0 = 1e-25 (the closed form Eq. F1 loses every digit there: 6/(√2(s−1)) and
    # 2z0·3/(s−1)² cancel), and the exponential-Euler step uses F/z0 → δ − 1 exactly
    from pde_granular.closures import source_F, source_F_closed_form

    for z in (1e-25, 1e-60, 1e-300):
        for delta in (0.3, 0.9, 1.4):
            assert source_F(z, delta) / z == pytest.approx(delta - 1, rel=1e-13)
    # the closed form: wrong by its whole value there (relative error ≥ 50 %)
    assert abs(source_F_closed_form(1e-25, 0.9) / 1e-25 + 0.1) > 0.05
    # a uniform quiescent drum interior: z0 ≡ 1e-30 between the walls decays at δ − 1 − k²
    eq = RotatingDrumPDE(omega=1e-9, s0=30.0, regularization="none")
    st = eq.initial_state(eq.make_grid(dx=1.0), delta=0.5, z0=1e-30)
    f = eq.solve(st, t_range=10.0, dt=0.1, solver="deep-layer-euler", backend="numba", tracker=None)
    assert np.all(f[0].data > 0) and np.all(np.isfinite(f[0].data))
    k2 = (np.pi / 60.0) ** 2  # the cos(πs/2s0) mode (discrete: 2(1−cos(π/60))/1)
    kd2 = 2 * (1 - np.cos(np.pi / 60.0))
    amp = eq.center_value(f) / 1e-30
    assert amp == pytest.approx(np.exp((0.5 - 1 - kd2) * 10.0), rel=5e-3)
    assert abs(kd2 - k2) < 1e-5


def test_noise_is_reproducible_on_resume():
    kw = dict(omega=0.02, s0=30.0, noise=1e-6, seed=7, noise_dt=0.1)
    eq = RotatingDrumPDE(**kw)
    st = drum_state(eq, 1.0, "rest")
    full = eq.solve(st, t_range=(0.0, 20.0), dt=0.1, solver="deep-layer-euler", tracker=None)
    half = eq.solve(st, t_range=(0.0, 10.0), dt=0.1, solver="deep-layer-euler", tracker=None)
    eq2 = RotatingDrumPDE.from_spec(eq.spec())  # as a resumed run would rebuild it
    resumed = eq2.solve(half, t_range=(10.0, 20.0), dt=0.1, solver="deep-layer-euler", tracker=None)
    np.testing.assert_array_equal(full.data, resumed.data)
    other = RotatingDrumPDE(**dict(kw, seed=8)).solve(
        st, t_range=(0.0, 20.0), dt=0.1, solver="deep-layer-euler", tracker=None
    )
    assert not np.array_equal(full.data, other.data)
    assert np.all(full[0].data >= 0)


def test_counter_normal_statistics():
    x = np.array([counter_normal(3, n, i) for n in range(200) for i in range(250)])
    # 50 000 samples: mean ± 3σ/√N = ±0.013, variance ± ~0.02
    assert abs(x.mean()) < 0.015
    assert abs(x.var() - 1) < 0.03
    assert counter_normal(3, 5, 2) == counter_normal(3, 5, 2)


class _Fake:
    pass


def test_tracker_extrema_and_regime():
    # synthetic signal: periodic pulses (avalanches) of period 50 with maxima at
    # t = 25 + 50 k, height 5; quiescent value 1e-20 in between
    sig = lambda t: 5 * math.exp(-(((t % 50 - 25) / 3) ** 2)) + 1e-20  # noqa: E731
    holder = {}
    tr = DrumHysteresisTracker(lambda st: sig(holder["t"]), threshold=1.0, interrupts=0.5)
    for t in np.arange(0, 400, 0.5):
        holder["t"] = t
        tr.handle(_Fake(), t)
    maxima = [(t, v) for (t, v, k) in tr.extrema if k == "max"]
    assert len(maxima) == 8
    for t, v in maxima:
        assert (t - 25) % 50 == pytest.approx(0, abs=1e-6)
        assert v == pytest.approx(5, rel=1e-3)
    verdict = tr.classify(timescale=50.0)
    assert verdict.label == "avalanches" and verdict.period == pytest.approx(50, abs=0.5)
    mean, std = tr.period()
    assert mean == pytest.approx(50, abs=0.5) and tr.irregularity() < 0.02
    # fewer than 3 cycles in the second half: no label
    assert tr.classify(t_min=250.0).label == "undetermined"


def test_tracker_extrema_of_a_sinusoid():
    # 9.9 + 0.01 sin(t/10) sampled every 1: the parabola through three samples puts the
    # extrema at t = 10(π/2 + kπ) (5 maxima, 5 minima in [0, 300)) with values 9.9 ± 0.01
    holder = {}
    tr = DrumHysteresisTracker(lambda st: 9.9 + 0.01 * math.sin(holder["t"] / 10), interrupts=1)
    for t in np.arange(0, 300, 1.0):
        holder["t"] = t
        tr.handle(_Fake(), t)
    assert len(tr.extrema) == 10
    for k, (t, v, kind) in enumerate(tr.extrema):
        assert t == pytest.approx(10 * (math.pi / 2 + k * math.pi), abs=0.02)
        assert kind == ("max" if k % 2 == 0 else "min")
        assert v == pytest.approx(9.9 + (0.01 if k % 2 == 0 else -0.01), abs=1e-6)
    assert math.isnan(tr.period()[0])  # never below the avalanche threshold
    # a 0.2 % oscillation over the whole run is not steady (drift tolerance 1e-3)
    assert tr.classify().label == "undetermined"


def test_tracker_regime_steady_rest_and_continuation():
    holder = {}
    # a decaying oscillation around 7.4 (relaxation time 20): steady after 15 time scales
    sig = lambda t: 7.4 + 0.5 * math.exp(-t / 20) * math.sin(t / 3)  # noqa: E731
    tr = DrumHysteresisTracker(
        lambda st: sig(holder["t"]),
        interrupts=1.0,
        aux={"delta": lambda st: 0.5 + 0.1 * math.exp(-holder["t"] / 20)},
    )
    for t in np.arange(0, 300, 1.0):
        holder["t"] = t
        tr.handle(_Fake(), t)
        tr.handle(_Fake(), t)  # a repeated sample (restart of a continued run) is ignored
    assert len(tr.times) == 300 and len(tr.aux_values["delta"]) == 300
    assert tr.classify(timescale=20.0).label == "steady"
    assert tr.classify(timescale=150.0).label == "undetermined"  # run < 3 time scales
    # a layer at rest: z0 decays from 1e-3 to ~1e-130, δ flat
    tr = DrumHysteresisTracker(
        lambda st: 1e-3 * math.exp(-holder["t"]), interrupts=1.0, aux={"delta": lambda st: 0.1}
    )
    for t in np.arange(0, 300, 1.0):
        holder["t"] = t
        tr.handle(_Fake(), t)
    assert tr.regime(timescale=10.0) == "rest"


def test_a_decaying_oscillation_that_never_stops_is_not_avalanches():
    # regular mean crossings without the flow stopping (z0 never below the off threshold):
    # a decaying approach to the steady state is undetermined (with the run length that
    # would reach the drift tolerance), a sustained one is periodic
    from pde_granular.scenes.deep_layer import _oscillation_or_avalanches

    for decay, label in ((300.0, "undetermined"), (math.inf, "periodic")):
        holder = {}
        tr = DrumHysteresisTracker(
            lambda st: (
                7.4
                + 0.3 * math.exp(-holder["t"] / decay) * math.sin(2 * math.pi * holder["t"] / 29.0)
            ),
            interrupts=0.5,
            aux={"delta": lambda st: 0.5},
        )
        for t in np.arange(0, 1500, 0.5):
            holder["t"] = t
            tr.handle(_Fake(), t)
        v = tr.classify(timescale=10.0)
        assert v.label == "avalanches"  # what the periodicity test alone would say
        _oscillation_or_avalanches(v, tr, -math.inf)
        assert v.label == label, v.reason
        assert "never stops" in v.reason or "without stopping" in v.reason


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(omega=0.0), "omega"),
        (dict(omega=-0.01), "omega"),
        (dict(omega=2.0), "omega"),
        (dict(mu=0.0), "mu"),
        (dict(beta=-1.0), "beta"),
        (dict(s0=0.0), "s0"),
        (dict(zeta0=0.0), "zeta0"),
        (dict(zeta0=float("inf")), "zeta0"),
        (dict(regularization="zeta"), "regularization"),
        (dict(noise=-1.0), "noise"),
        (dict(noise=1e-8), "noise_dt"),
        (dict(seed=-1), "seed"),
    ],
)
def test_bad_parameters(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        RotatingDrumPDE(**kwargs)


def test_theory_bad_parameters():
    with pytest.raises(ParameterError, match="omega"):
        steady_drum_profile(0.0, -0.1, 100.0)
    with pytest.raises(ParameterError, match="s0"):
        steady_drum_profile(0.0, 0.1, 0.0)


def test_example_script_tiny(tmp_path):
    import runpy

    mod = runpy.run_path("scripts/examples/drum.py")
    regimes = mod["main"](["--tiny", "--out", str(tmp_path)])
    assert regimes == {0.05: "avalanches", 0.3: "steady"}
    assert (tmp_path / "drum.png").exists()


def test_work_precision_scene_rows_and_orders(tmp_path):
    from pde_granular.scenes import RunContext, run_scene

    res = run_scene(
        "work-precision-drum",
        {"dxs": [1.0], "safeties": [0.9, 0.45], "t_end": 800.0, "scipy": False},
        RunContext(outdir=tmp_path, quiet=True),
    )
    rows = res["work_precision"]
    assert len(rows) == 6  # lie, strang, forward-backward × two safeties
    for r in rows:
        assert {"scheme", "solver", "resolution", "wall_s", "error", "reference"} <= set(r)
        assert r["wall_s"] > 0 and "steady_drum_bvp" in r["reference"]
    lie = [r["error_time"] for r in rows if r["scheme"] == "lie"]
    strang = [r["error_time"] for r in rows if r["scheme"] == "strang"]
    fb = [r["error_time"] for r in rows if r["scheme"] == "forward-backward"]
    # the time-stepping part: first order in the sub-step for Lie and forward-backward,
    # second for Strang
    assert 1.7 < lie[0] / lie[1] < 2.3
    assert 1.7 < fb[0] / fb[1] < 2.3
    assert 3.2 < strang[0] / strang[1] < 4.8
    # against the independent BVP the grid error (first-order upwind, ~4e-3 at dx = 1)
    # dominates both
    assert all(3e-3 < r["error"] < 6e-3 for r in rows)
    assert (tmp_path / "work_precision_drum.png").exists()


@pytest.mark.slow
def test_drum_scenes_quick(tmp_path):
    from pde_granular.scenes import RunContext, run_scene

    ctx = RunContext(outdir=tmp_path, quiet=True)
    r = run_scene("drum", {}, ctx, quick=True)
    for key in (
        "regime",
        "regime_reason",
        "avalanche_period",
        "z0_center",
        "z0_profile",
        "z0_profile_theory",
        "z0_center_bvp",
        "error_estimate",
        "wall_time_s",
        "checks",
        "status",
    ):
        assert key in r
    assert r["regime"] == "steady" and r["status"] == "agrees"
    by = {c["quantity"]: c for c in r["checks"]}
    # z0(0) within its estimate of the BVP, and the estimate not 10× too wide
    c = by["z0_center"]
    assert c["true_error"] <= c["error"] <= 10 * c["true_error"]
    # Eq. (jj) is off by the wall term (its reference_error), 2 % at s0 = 50, Ω = 0.1
    assert by["z0_center_eq_jj"]["reference_error"] == pytest.approx(
        r["z0_center_theory"] - r["z0_center_bvp"]
    )
    h = run_scene("drum-hysteresis", {}, ctx, quick=True)
    for key in (
        "omega",
        "z0_extrema_up",
        "z0_extrema_down",
        "omega_to_steady",
        "omega_to_avalanches",
        "regime_reasons_up",
        "error_estimate",
    ):
        assert key in h
    assert (tmp_path / "drum2.png").exists()


def test_short_drum_run_is_undetermined_not_rest():
    # Ω = 0.004 for 600 time units: δ climbs past 1 in the quiescent phase after the first
    # avalanche and z0 regrows — the run is shorter than 3 rotation times (1 − min δ)/Ω, so
    # the label is undetermined with the reason (formerly "rest")
    from pde_granular.scenes import RunContext, run_scene

    r = run_scene("drum", {"omega": 0.004, "t_end": 600.0}, RunContext(quiet=True), quick=True)
    assert r["regime"] == "undetermined"
    assert "shorter than" in r["regime_reason"] and "delta_center" in r["regime_reason"]
    assert r["status"] == "undetermined"
    assert r["steady_state_growth_rate"] > 0  # and its steady state is unstable


@pytest.mark.parametrize(
    "scene_name, key, value",
    [
        ("drum", "check_dx_factor", 0.0),
        ("drum", "check_dx_factor", -1.0),
        ("drum", "dx", 0.0),
        ("drum", "dx", 5.0),
        ("drum", "omega", 0.0),
        ("drum", "omega", 2.0),
        ("drum", "t_end", -1.0),
        ("drum", "s0", 1.0),
        ("drum", "dt", float("nan")),
        ("drum", "seed", 1.5),
        ("drum", "discard_fraction", 1.0),
        ("drum", "noise", -1e-3),
        ("drum-hysteresis", "n_omega", 1),
        ("drum-hysteresis", "omega_max", 0.0),
        ("drum-timeseries", "omegas", [0.01, -0.02]),
        ("drum-timeseries", "check_dt_factor", 0.0),
        ("drum-profile", "omegas_steady", [1.5]),
        ("drum-profile", "check_dx_factor", 0.0),
        ("deep-avalanche", "check_dx_factor", 0.0),
        ("deep-avalanche", "dx", 0.0),
        ("deep-avalanche", "n_profiles", 1),
        ("deep-avalanche", "trend_spacing", 0.9),
        ("deep-avalanche", "t_end", 0.0),
    ],
)
def test_scene_parameters_validated_before_work(scene_name, key, value):
    # resolve() checks the limits: a bad value is a ParameterError naming the parameter,
    # before any run starts (formerly check_dx_factor=0 failed after the first run)
    from pde_granular.scenes.registry import get_scene

    with pytest.raises(ParameterError, match=key):
        get_scene(scene_name).resolve({key: value}, quick=True)


@pytest.mark.parametrize(
    "scene_name, overrides, match",
    [
        ("drum", {"check_dx_factor": 1.0}, "check_dx_factor"),
        ("drum", {"sample_interval": 50.0, "t_end": 200.0}, "sample_interval"),
        ("drum", {"init": "flat"}, "init"),
        ("drum", {"regularization": "zeta"}, "regularization"),
        ("drum-profile", {"omegas": [], "omegas_steady": []}, "empty"),
        ("drum-timeseries", {"omegas": []}, "omegas"),
        ("deep-avalanche", {"check_dx_factor": 1.0}, "check_dx_factor"),
        ("deep-avalanche", {"bump_x": 2000.0}, "bump_x"),
    ],
)
def test_scene_combinations_rejected_before_work(scene_name, overrides, match, monkeypatch):
    # checks that need several parameters run first thing in the scene: no simulation
    # starts (simulate is replaced by a function that fails the test)
    from pde_granular.scenes import RunContext, deep_layer, run_scene

    def no_run(*a, **k):
        raise AssertionError("a simulation started before the parameters were checked")

    monkeypatch.setattr(deep_layer, "simulate", no_run)
    with pytest.raises(ParameterError, match=match):
        run_scene(scene_name, overrides, RunContext(quiet=True), quick=True)


def test_noise_sets_the_quiescent_floor():
    # without noise the quiescent z0 decays to ≪ 1e-40 (exact decay, no noise floor);
    # with amplitude 1e-18 (z0 ← |z0 + a√dt ξ|) the floor is ~a√dt ≈ 3e-19
    from pde_granular.runner import simulate

    mins = []
    for amp in (0.0, 1e-18):
        eq = RotatingDrumPDE(omega=0.004, s0=50.0, noise=amp, seed=2, noise_dt=0.1 if amp else None)
        tr = DrumHysteresisTracker(interrupts=1.0)
        simulate(
            eq, drum_state(eq, 1.0, "rest"), 400.0, dt=0.1, solver="deep-layer-euler", trackers=[tr]
        )
        v = np.asarray(tr.values)
        mins.append(v[np.asarray(tr.times) > 250].min())
    assert mins[0] < 1e-40
    assert 1e-21 < mins[1] < 1e-17


def test_printed_regularization_stops_the_flow():
    # paper-notes item 2: the printed −ζδ acts in the bulk, pins δ near Ω ≪ 1 < 1, so the
    # fluidized layer dies out (no avalanches, no steady flow)
    eq = RotatingDrumPDE(omega=0.1, s0=30.0, regularization="printed")
    tr = DrumHysteresisTracker(interrupts=1.0)
    final = eq.solve(
        drum_state(eq, 1.0, "theory"),
        t_range=400.0,
        dt=0.1,
        solver="deep-layer-euler",
        backend="numba",
        tracker=[tr],
    )
    assert tr.regime(200.0) == "rest"
    s = final.grid.axes_coords[0]
    bulk = np.abs(s) < 10
    assert np.allclose(final[1].data[bulk], 0.1, rtol=1e-3)


# -- second-order (Strang) splitting ----------------------------------------------------
def _stepper_fixed_point_error(split, dts, t_range=200.0):
    """max |run − discrete steady state| after relaxing from the discrete steady state
    (s0 = 20, Ω = 0.3, dx = 1), one sub-step per outer step (safety = 1, dt below the
    bound): the stepper's own fixed point differs from it by the time-splitting error."""
    from pde_granular.pdes.rotating_drum import steady_from_theory

    eq = RotatingDrumPDE(omega=0.3, s0=20.0)
    st, info = steady_from_theory(eq, 1.0)
    assert info["converged"]
    return [stepper_fixed_point_error(eq, st, split, dt, t_range) for dt in dts]


def test_splitting_order_for_the_steady_profile():
    # the sub-step bound at this steady state is 0.0229: dt = 0.011, 0.0057 stay below it
    dts = (0.0114, 0.0057)
    lie = _stepper_fixed_point_error("lie", dts)
    strang = _stepper_fixed_point_error("strang", dts)
    p_lie = math.log2(lie[0] / lie[1])
    p_strang = math.log2(strang[0] / strang[1])
    assert 0.9 < p_lie < 1.1, lie
    assert 1.8 < p_strang < 2.2, strang
    assert strang[1] < 0.1 * lie[1]


def _avalanche_period(split, dt, t_end=90.0):
    """Time between the first two crossings of z0(0) = 1 from the rest state (s0 = 20,
    Ω = 0.05, below the Hopf threshold 0.147: avalanches), crossings by log-linear
    interpolation of samples every 0.04 (the same sample times at every dt)."""
    from pde.trackers import CallbackTracker

    eq = RotatingDrumPDE(omega=0.05, s0=20.0, splitting=split)
    st = eq.initial_state(eq.make_grid(dx=1.0), "rest")
    rec = []
    tr = CallbackTracker(lambda s, t: rec.append((t, eq.center_value(s))), interrupts=0.04)
    eq.solve(st, t_range=t_end, dt=dt, solver="deep-layer-euler", tracker=tr, safety=1.0)
    t, z = np.array(rec).T
    lz = np.log(z)
    up = np.nonzero((lz[:-1] < 0.0) & (lz[1:] >= 0.0))[0]
    assert up.size >= 2
    tc = t[up] - lz[up] * (t[up + 1] - t[up]) / (lz[up + 1] - lz[up])
    return tc[1] - tc[0]


def test_splitting_order_for_an_avalanche_period():
    # dt ≤ 0.02 stays below the sub-step bound (0.0225 at the avalanche peak z0 ≈ 5.4)
    dts = (0.02, 0.01, 0.005)
    lie = [_avalanche_period("lie", dt) for dt in dts]
    order = math.log2(abs(lie[0] - lie[1]) / abs(lie[1] - lie[2]))
    assert 0.85 < order < 1.15, (lie, order)
    assert 55.0 < lie[-1] < 66.0  # ≈ (1 − δ_min)/Ω plus the avalanche itself
    limit = 2 * lie[2] - lie[1]  # Richardson at the measured first order
    strang = [_avalanche_period("strang", dt) for dt in dts[::2]]
    # Strang's period error at dt = 0.02 is below the 1e-6 floor of the crossing
    # interpolation (its order cannot be resolved above it; the steady-profile test
    # measures 2.0): it changes by < 1e-5 where Lie's changes by ~0.1, and it agrees
    # with the extrapolated Lie period within that extrapolation's own O(dt²) error
    assert abs(strang[0] - strang[1]) < 1e-5, strang
    assert abs(lie[0] - lie[1]) > 0.02
    assert abs(strang[1] - limit) < 2 * abs(lie[1] - lie[2]) ** 2 / abs(lie[0] - lie[1]) + 1e-4


def test_forward_backward_is_first_order_with_sub_steps_proportional_to_dx():
    """The δ flux from the updated z0: stable up to h ≤ dx/√(2 c f' √2) (here ~10× the
    Lie bound dx²/(2 c f')); its fixed point differs from the discrete steady state by
    O(h) with the same constant per unit sub-step as Lie's."""
    from pde_granular.numerics.deep_layer_kernels import stable_substep
    from pde_granular.pdes.rotating_drum import steady_from_theory

    eq = RotatingDrumPDE(omega=0.3, s0=20.0)
    st, info = steady_from_theory(eq, 1.0)
    assert info["converged"]
    args = (st.data, 1.0, eq.mu, eq.beta, 0, True, 1.0)
    h_lie = stable_substep(*args, 0)
    h_fb = stable_substep(*args, 2)
    assert h_fb > 3 * h_lie
    dts = (0.8 * h_fb, 0.4 * h_fb)
    fb = _stepper_fixed_point_error("forward-backward", dts)
    assert 0.9 < math.log2(fb[0] / fb[1]) < 1.1, fb
    lie = _stepper_fixed_point_error("lie", (0.8 * h_lie,))
    assert fb[1] / dts[1] == pytest.approx(lie[0] / (0.8 * h_lie), rel=0.3)


def test_drum_scene_auto_splitting_uses_forward_backward_only_for_steady_flow():
    from pde_granular.scenes import get_scene
    from pde_granular.scenes.deep_layer import _auto_splitting

    p = dict(get_scene("drum").defaults, s0=20.0)
    assert p["splitting"] == "auto"
    assert _auto_splitting(dict(p, omega=0.3)) == "forward-backward"  # above Ω_H = 0.147
    assert _auto_splitting(dict(p, omega=0.05)) == "lie"  # unstable steady state
    assert _auto_splitting(dict(p, omega=0.3, init="rest")) == "lie"
    assert _auto_splitting(dict(p, omega=0.3, noise=1e-18)) == "lie"


def test_drum_scene_repeats_a_forward_backward_run_that_does_not_end_steady(monkeypatch):
    from pde_granular.scenes import RunContext, run_scene
    from pde_granular.scenes import deep_layer as scenes_deep_layer

    # pretend steady flow was expected below the Hopf threshold (s0 = 20, Ω_H = 0.147)
    monkeypatch.setattr(scenes_deep_layer, "_auto_splitting", lambda p: "forward-backward")
    r = run_scene(
        "drum", {"s0": 20.0, "omega": 0.05, "t_end": 300.0}, RunContext(quiet=True), quick=True
    )
    assert r["regime"] != "steady" and r["splitting_used"] == "lie"


def test_forward_backward_keeps_quiescent_phases_positive():
    eq = RotatingDrumPDE(omega=0.02, s0=30.0, splitting="forward-backward")
    st = drum_state(eq, 1.0, "rest")
    f, info = eq.solve(
        st, t_range=400.0, dt=0.1, solver="deep-layer-euler", tracker=None, ret_info=True
    )
    assert np.all(f[0].data >= 0) and np.all(np.isfinite(f.data))
    assert info["solver"]["post_step_data"][0] == 0.0
    # and the uniform decay of a quiescent layer is exact as in the Lie step
    eq = RotatingDrumPDE(omega=1e-9, s0=30.0, regularization="none", splitting="forward-backward")
    st = eq.initial_state(eq.make_grid(dx=1.0), delta=0.5, z0=1e-30)
    f = eq.solve(st, t_range=10.0, dt=0.1, solver="deep-layer-euler", tracker=None)
    kd2 = 2 * (1 - np.cos(np.pi / 60.0))
    assert eq.center_value(f) / 1e-30 == pytest.approx(np.exp((0.5 - 1 - kd2) * 10.0), rel=5e-3)


def test_strang_keeps_quiescent_phases_positive_and_exact():
    # z0 ≡ 1e-30 between the walls decays at δ − 1 − k² (linear: Strang is exact up to
    # its O(h²) splitting of diffusion and decay)
    eq = RotatingDrumPDE(omega=1e-9, s0=30.0, regularization="none", splitting="strang")
    st = eq.initial_state(eq.make_grid(dx=1.0), delta=0.5, z0=1e-30)
    f, info = eq.solve(
        st, t_range=10.0, dt=0.1, solver="deep-layer-euler", tracker=None, ret_info=True
    )
    assert np.all(f[0].data > 0) and np.all(np.isfinite(f[0].data))
    assert info["solver"]["splitting"] == "strang"
    assert info["solver"]["post_step_data"][0] == 0.0
    kd2 = 2 * (1 - np.cos(np.pi / 60.0))
    amp = eq.center_value(f) / 1e-30
    assert amp == pytest.approx(np.exp((0.5 - 1 - kd2) * 10.0), rel=5e-3)
    # and down to 1e-20 and below in a real avalanche cycle
    eq = RotatingDrumPDE(omega=0.02, s0=30.0, splitting="strang")
    st = drum_state(eq, 1.0, "rest")
    f = eq.solve(st, t_range=400.0, dt=0.1, solver="deep-layer-euler", tracker=None)
    assert np.all(f[0].data >= 0)


def test_eq_bc_says_what_is_applied():
    from pde_granular.numerics.stencils import DERIVATIVE, VALUE

    eq = RotatingDrumPDE()
    assert eq.bc == {"value": 0.0}
    grid = eq.make_grid(dx=1.0)
    assert eq.bc_codes(grid) == (VALUE, 0.0, VALUE, 0.0)
    # the compiled rates use exactly this condition: ghost −z0 at the walls
    st = eq.initial_state(grid, delta=0.9, z0=0.5)
    rate = eq.make_pde_rhs(st, backend="numba")(st.data, 0.0)
    z = st[0].data
    lap0 = (z[1] - 2 * z[0] + (-z[0])) / 1.0
    assert rate[0, 0] == pytest.approx(
        lap0
        + float(__import__("pde_granular").closures.source_F(z[0], 0.9))
        - 0.2 * float(__import__("pde_granular").closures.convection_G_tanh(z[0])) * z[0] * 2,
        rel=1e-12,
    )
    from pde_granular import DeepLayerPDE

    deep = DeepLayerPDE()
    assert deep.bc == {"derivative": 0.0}
    assert deep.bc_codes(deep.make_grid()) == (DERIVATIVE, 0.0, DERIVATIVE, 0.0)
    # a stored run's legacy string still rebuilds
    assert DeepLayerPDE(bc="neumann").bc == {"derivative": 0.0}
    with pytest.raises(ParameterError, match="periodic"):
        RotatingDrumPDE(bc="periodic")


def test_model_interface_spellings():
    eq = RotatingDrumPDE(omega=0.05, s0=30.0)
    grid = eq.make_grid()
    assert grid.shape == (60,)
    assert eq.initial_kinds[0] == "rest"
    th = eq.initial_state(grid, "theory")
    assert th[0].data.max() > 1.0
    assert math.isfinite(eq.stable_dt(grid)) and eq.stable_dt(grid) > 0
    assert eq.check_dt(0.5, grid, solver="deep-layer-euler") == 0.5
    with pytest.raises(ParameterError, match="dt"):
        eq.check_dt(1.0, grid, solver="euler")
    pat = eq.jacobian_sparsity(th)
    J = eq.jacobian(th)
    assert pat.shape == J.shape
    assert set(zip(*J.nonzero())) <= set(zip(*pat.nonzero()))
    with pytest.raises(ParameterError, match="kind"):
        eq.initial_state(grid, "bump")
    with pytest.raises(ParameterError, match="L"):
        eq.make_grid(L=10.0)
    assert "Parameters" in (RotatingDrumPDE.__doc__ or "")
    assert "omega" in RotatingDrumPDE.__doc__ and "rng" not in RotatingDrumPDE.__doc__


def test_tracker_series_is_explicit():
    eq = RotatingDrumPDE(omega=0.05, s0=20.0)
    st = eq.initial_state(eq.make_grid(dx=1.0), "theory")
    tr = DrumHysteresisTracker(interrupts=1.0, aux={"delta_center": lambda s: float(s[1].data[20])})
    assert tr.series() == {}
    eq.solve(st, t_range=10.0, dt=0.1, solver="deep-layer-euler", tracker=tr)
    ser = tr.series()
    assert set(ser) == {"times", "values", "delta_center"}
    assert all(v.shape == ser["times"].shape for v in ser.values())
    np.testing.assert_allclose(ser["times"], np.arange(0.0, 10.5, 1.0))
