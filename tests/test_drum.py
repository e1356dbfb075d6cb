"""RotatingDrumPDE (Eqs. z00, delta0), the steady profile of Eq. (jj), drum noise,
DrumHysteresisTracker."""

import math

import numpy as np
import pytest

from pde_granular import ParameterError, RotatingDrumPDE
from pde_granular.closures import flux_f
from pde_granular.rotating_drum import counter_normal
from pde_granular.scenes.deep_layer import drum_state, wall_corrected_flux
from pde_granular.theory.drum import (cube_root_profile, depth_from_flux, steady_drum_flux,
                                      steady_drum_profile, steady_delta)
from trackers import DrumHysteresisTracker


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
    eq = RotatingDrumPDE(omega=0.02, s0=30.0, regularization=regularization,
                         convection=convection)
    st = _random_state(eq)
    eq.check_rhs_consistency(eq.make_pde_rhs(st, backend="numba"), st)


def test_regularization_forms():
    eq = RotatingDrumPDE(s0=100.0, zeta0=0.2)
    s = np.array([-100.0, -95.0, 0.0, 99.9])
    r = eq.regularization_rate(s)
    # 'walls' (NOTES.md item 2): 1 − tanh(ζ0(s0−|s|)) = 1 at the walls, ~0 in the bulk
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
    assert np.allclose(0.2 * 3.15 / 3 * flux_f(z), steady_drum_flux(s, 0.004, 100.0),
                       rtol=1e-13, atol=1e-14)
    assert z[0] == 0.0 and z[-1] == 0.0
    # tends to the cube-root law when z0 ≫ √(2π²) (ratio → 1 as Ω grows)
    big = steady_drum_profile(0.0, 0.9, 1000.0) / cube_root_profile(0.0, 0.9, 1000.0)
    assert 0.99 < big < 1.0
    # δ of a uniform steady layer: F(z0, δ*) = 0; → ½ for deep layers
    assert steady_delta(40.0) == pytest.approx(0.5, abs=1e-15)


def test_steady_drum_matches_eq_jj_in_the_bulk():
    # s0 = 50, Ω = 0.1 flows steadily (measured: z0(0) = 7.448 at dx = 1, 7.4505 at
    # dx = 0.5, drift over the last 10 % of t = 800: 0.05). Eq. (jj) ignores the wall
    # regularization, which removes δ near the walls: the flux identity with it,
    # J = Ω(s0²−s²)/2 − ∫ g r δ (wall_corrected_flux), must hold to the residual
    # unsteadiness (measured 0.6 % of Ω s0²/2), the bare Eq. (jj) only to the size of
    # the wall term (measured 6 %).
    from pde_granular.runner import simulate

    eq = RotatingDrumPDE(omega=0.1, s0=50.0)
    st = drum_state(eq, 1.0, "theory")
    final, info = simulate(eq, st, 800.0, dt=0.1, solver="deep-layer-euler")
    s = final.grid.axes_coords[0]
    z0 = final[0].data
    d = final[1].data
    c = 0.2 * 3.15 / 3
    J = c * flux_f(z0)
    scale = 0.5 * 0.1 * 50.0**2
    Jw = wall_corrected_flux(s, d, eq.regularization_rate(s), 0.1, 50.0)
    assert np.max(np.abs(J - Jw)) / scale < 0.015
    bulk = np.abs(s) < 40
    dev = np.max(np.abs(J - steady_drum_flux(s, 0.1, 50.0))[bulk]) / scale
    wall_term = np.max(np.abs(Jw - steady_drum_flux(s, 0.1, 50.0))[bulk]) / scale
    assert dev < wall_term + 0.015
    # the profile: equal to the depth carrying the wall-corrected flux to 0.5 % (measured
    # 0.2 %); the bare Eq. (jj) profile is 3–8 % deeper in the bulk (the wall term)
    zw = depth_from_flux(Jw)
    assert np.max(np.abs(z0 - zw)[bulk] / zw[bulk]) < 0.005
    theory = steady_drum_profile(s, 0.1, 50.0)
    rel = np.abs(z0 - theory)[bulk] / theory[bulk]
    assert 0.01 < rel.max() < 0.1
    assert np.all(z0 >= 0)


def test_quiescent_phases_reach_tiny_z0_and_stay_positive():
    # Ω = 0.004 from rest: an avalanche, then a quiescent phase with z0 ≪ 1e-20
    from trackers import DrumHysteresisTracker
    from pde_granular.runner import simulate

    eq = RotatingDrumPDE(omega=0.004, s0=50.0)
    st = drum_state(eq, 1.0, "rest")
    tr = DrumHysteresisTracker(interrupts=1.0)
    final, info = simulate(eq, st, 600.0, dt=0.1, solver="deep-layer-euler", trackers=[tr])
    v = np.asarray(tr.values)
    assert v.max() > 1.0  # an avalanche happened
    assert 0 < v[np.asarray(tr.times) > 300].min() < 1e-20
    assert np.all(final[0].data >= 0)
    assert info["solver"]["post_step_data"][0] == 0.0  # nothing had to be clipped


def test_noise_is_reproducible_on_resume():
    kw = dict(omega=0.02, s0=30.0, noise=1e-6, seed=7, noise_dt=0.1)
    eq = RotatingDrumPDE(**kw)
    st = drum_state(eq, 1.0, "rest")
    full = eq.solve(st, t_range=(0.0, 20.0), dt=0.1, solver="deep-layer-euler", tracker=None)
    half = eq.solve(st, t_range=(0.0, 10.0), dt=0.1, solver="deep-layer-euler", tracker=None)
    eq2 = RotatingDrumPDE.from_spec(eq.spec())  # as a resumed run would rebuild it
    resumed = eq2.solve(half, t_range=(10.0, 20.0), dt=0.1, solver="deep-layer-euler",
                        tracker=None)
    np.testing.assert_array_equal(full.data, resumed.data)
    other = RotatingDrumPDE(**dict(kw, seed=8)).solve(st, t_range=(0.0, 20.0), dt=0.1,
                                                      solver="deep-layer-euler", tracker=None)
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
    sig = lambda t: 5 * math.exp(-((t % 50 - 25) / 3) ** 2) + 1e-20  # noqa: E731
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
    assert tr.regime() == "avalanches"
    mean, std = tr.period()
    assert mean == pytest.approx(50, abs=0.5) and tr.irregularity() < 0.02
    # steady: small oscillation around 9.9 never drops below the threshold
    tr2 = DrumHysteresisTracker(lambda st: 9.9 + 0.01 * math.sin(holder["t"] / 10), interrupts=1)
    for t in np.arange(0, 300, 1.0):
        holder["t"] = t
        tr2.handle(_Fake(), t)
    assert tr2.regime() == "steady"
    assert math.isnan(tr2.period()[0])
    assert np.allclose(tr2.extrema_values(), 9.9, atol=0.0101)


@pytest.mark.parametrize("kwargs, name", [
    (dict(omega=0.0), "omega"), (dict(omega=-0.01), "omega"), (dict(omega=2.0), "omega"),
    (dict(mu=0.0), "mu"), (dict(beta=-1.0), "beta"), (dict(s0=0.0), "s0"),
    (dict(zeta0=0.0), "zeta0"), (dict(zeta0=float("inf")), "zeta0"),
    (dict(regularization="zeta"), "regularization"), (dict(noise=-1.0), "noise"),
    (dict(noise=1e-8), "noise_dt"), (dict(seed=-1), "seed")])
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

    mod = runpy.run_path("scripts/example_drum.py")
    regimes = mod["main"](["--tiny", "--out", str(tmp_path)])
    assert regimes == {0.004: "avalanches", 0.1: "steady"}
    assert (tmp_path / "drum.png").exists()


@pytest.mark.slow
def test_work_precision_script_tiny(tmp_path):
    import runpy

    mod = runpy.run_path("scripts/work_precision_drum.py")
    drum_rows, deep_rows = mod["main"](["--tiny", "--out", str(tmp_path)])
    # the drum error falls with dx (measured 0.38 at dx=1 vs dx=0.5 reference)
    assert all(r[3] < 1.0 for r in drum_rows)
    assert (tmp_path / "work_precision_drum.png").exists()


@pytest.mark.slow
def test_drum_scenes_quick_keys(tmp_path):
    from pde_granular.scenes import RunContext, run_scene

    ctx = RunContext(outdir=tmp_path, quiet=True)
    r = run_scene("drum", {}, ctx, quick=True)
    for key in ("regime", "avalanche_period", "z0_center", "z0_profile", "z0_profile_theory",
                "error_estimate", "wall_time_s"):
        assert key in r
    assert r["regime"] == "steady"
    # steady quick run (s0=50, Ω=0.1): z0(0) within 3 % of Eq. (jj) (wall term, see notes)
    assert abs(r["z0_center"] / r["z0_center_theory"] - 1) < 0.03
    h = run_scene("drum-hysteresis", {}, ctx, quick=True)
    for key in ("omega", "z0_extrema_up", "z0_extrema_down", "omega_to_steady",
                "omega_to_avalanches", "error_estimate"):
        assert key in h
    assert h["omega_to_avalanches"] < h["omega_to_steady"]  # the hysteresis loop
    assert (tmp_path / "drum2.png").exists()


def test_noise_sets_the_quiescent_floor():
    # without noise the quiescent z0 decays to ≪ 1e-40 (exact decay, no noise floor);
    # with amplitude 1e-18 (z0 ← |z0 + a√dt ξ|) the floor is ~a√dt ≈ 3e-19
    from pde_granular.runner import simulate

    mins = []
    for amp in (0.0, 1e-18):
        eq = RotatingDrumPDE(omega=0.004, s0=50.0, noise=amp, seed=2,
                             noise_dt=0.1 if amp else None)
        tr = DrumHysteresisTracker(interrupts=1.0)
        simulate(eq, drum_state(eq, 1.0, "rest"), 400.0, dt=0.1, solver="deep-layer-euler",
                 trackers=[tr])
        v = np.asarray(tr.values)
        mins.append(v[np.asarray(tr.times) > 250].min())
    assert mins[0] < 1e-40
    assert 1e-21 < mins[1] < 1e-17


def test_printed_regularization_stops_the_flow():
    # NOTES.md item 2: the printed −ζδ acts in the bulk, pins δ near Ω ≪ 1 < 1, so the
    # fluidized layer dies out (no avalanches, no steady flow)
    eq = RotatingDrumPDE(omega=0.1, s0=30.0, regularization="printed")
    tr = DrumHysteresisTracker(interrupts=1.0)
    final = eq.solve(drum_state(eq, 1.0, "theory"), t_range=400.0, dt=0.1,
                     solver="deep-layer-euler", backend="numba", tracker=[tr])
    assert tr.regime(200.0) == "rest"
    s = final.grid.axes_coords[0]
    bulk = np.abs(s) < 10
    assert np.allclose(final[1].data[bulk], 0.1, rtol=1e-3)
