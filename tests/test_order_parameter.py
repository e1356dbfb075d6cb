"""OrderParameterPDE (Eq. op-eq1a), its scenes and the run guard."""

import math

import h5py
import numpy as np
import pde
import pytest

from pde_granular import OrderParameterPDE, ParameterError, SimulationBlowUp
from pde_granular.runner import simulate
from pde_granular.scenes import RunContext, run_scene
from trackers import FrontTracker


def test_rhs_consistency_1d_and_2d():
    """Compiled and NumPy right-hand sides agree (1D default BCs; 2D with a δ field,
    periodic x and upwinded advection of random sign)."""
    g1 = pde.CartesianGrid([[-8, 0]], 32)
    eq1 = OrderParameterPDE(delta=1.3)
    s1 = eq1.initial_state(g1, "mode", amplitude=0.4)
    eq1.check_rhs_consistency(eq1.make_pde_rhs(s1, backend="numba"), s1, tol=1e-12)

    g2 = pde.CartesianGrid([[0, 16], [-8, 0]], [16, 12], periodic=[True, False])
    rng = np.random.default_rng(3)
    delta = pde.ScalarField(g2, 0.6 + 0.2 * rng.random(g2.shape))
    v = rng.normal(size=(2, *g2.shape))
    eq2 = OrderParameterPDE(delta=delta, velocity=v)
    s2 = eq2.initial_state(g2, "noise", amplitude=0.6, seed=4)
    eq2.check_rhs_consistency(eq2.make_pde_rhs(s2, backend="numba"), s2, tol=1e-12)


@pytest.mark.parametrize("delta", [0.3, 0.02, 0.98])
def test_front_speed_matches_closed_form_within_reported_error(delta):
    """V = (1−2δ)/√2 (Sec. II), also near δ=0 and δ=1; the scene's own error estimate
    (difference to the run at half the grid spacing) must bound the true error."""
    res = run_scene("front", {"delta": delta, "L": 150.0, "t_end": 40.0}, RunContext())
    assert res["front_speed_theory"] == pytest.approx((1 - 2 * delta) / math.sqrt(2))
    err = abs(res["front_speed"] - res["front_speed_theory"])
    assert err <= res["error_estimate"]
    # second-order scheme: the error estimate itself is small at dz=0.25 (measured 2.7e-4 at δ=0.3)
    assert res["error_estimate"] < 3e-3


def test_upwind_advection_transports_a_standing_front():
    """At δ=½ the front does not move (V=0); a uniform velocity v advects it with speed v
    (Dρ/Dt = ∂tρ + v∂xρ). First-order upwinding: error O(dx) — measured 4e-3 at dx=0.1."""
    L, n, vel = 60.0, 600, 0.3
    g = pde.CartesianGrid([[0, L]], n)
    eq = OrderParameterPDE(delta=0.5, velocity=np.full((1, n), vel),
                           bc={"x-": {"derivative": 0}, "x+": {"derivative": 0}})
    s = eq.initial_state(g, "front", position=20.0)
    tr = FrontTracker(0.5, interrupts=1.0)
    simulate(eq, s, 40.0, dt=eq.stable_dt(g), trackers=[tr])
    v, err = tr.speed()
    assert v == pytest.approx(vel, abs=0.01)


def test_2d_uniform_layer_equals_1d_layer():
    """A layer uniform in x evolves exactly as the 1D z problem (same BCs in z)."""
    g1 = pde.CartesianGrid([[-6, 0]], 30)
    g2 = pde.CartesianGrid([[0, 5], [-6, 0]], [5, 30], periodic=[True, False])
    eq = OrderParameterPDE(delta=1.2)
    s1 = eq.initial_state(g1, "mode", amplitude=0.2)
    s2 = pde.ScalarField(g2, np.broadcast_to(s1.data, (5, 30)).copy())
    r1, _ = simulate(eq, s1, 5.0, dt=0.005)
    r2, _ = simulate(eq, s2, 5.0, dt=0.005)
    np.testing.assert_allclose(r2.data, np.broadcast_to(r1.data, (5, 30)), atol=1e-12)
    assert r1.data[0] > 0.95  # bottom stays near the ρ=1 Dirichlet value


def test_blow_up_stops_run_keeps_last_good_state(tmp_path):
    """An unstable explicit step (dt far above dx²/2) blows up; the run stops with a clear
    error, the last good state is kept and stored, and the file stays readable."""
    g = pde.CartesianGrid([[-6, 0]], 60)
    eq = OrderParameterPDE(delta=1.2)
    s = eq.initial_state(g, "mode", amplitude=0.2)
    path = tmp_path / "blow.h5"
    with pytest.raises(SimulationBlowUp) as info:
        simulate(eq, s, 5.0, dt=0.05, storage=path, store_interval=0.05, guard_interval=0.05)
    err = info.value
    assert err.last_good_state is not None and np.all(np.isfinite(err.last_good_state.data))
    with h5py.File(path, "r") as f:
        data, times = f["data"][:], f["times"][:]
    assert np.all(np.isfinite(data[-1])) and times[-1] == pytest.approx(err.t_last_good)
    stored = pde.FileStorage(path, write_mode="readonly")
    assert len(stored) == len(times)


BAD = [
    (lambda: OrderParameterPDE(delta=float("nan")), "delta"),
    (lambda: OrderParameterPDE(delta="x"), "delta"),
    (lambda: OrderParameterPDE(0.5).initial_state(pde.CartesianGrid([[-10, 0]], 4)), "dz"),
    (lambda: OrderParameterPDE(0.5).initial_state(pde.PolarSymGrid(5, 10)), "CartesianGrid"),
    (lambda: OrderParameterPDE(0.5).initial_state(pde.CartesianGrid([[0, 3]] * 3, 6)), "dimension"),
    (lambda: OrderParameterPDE(0.5).check_dt(0.1, pde.CartesianGrid([[0, 10]], 40)), "dt"),
    (lambda: OrderParameterPDE(0.5).initial_state(pde.CartesianGrid([[0, 10]], 40), "lava"), "kind"),
    (lambda: OrderParameterPDE(0.5, velocity=np.ones((2, 40))).stable_dt(
        pde.CartesianGrid([[0, 10]], 40)), "velocity"),
    (lambda: OrderParameterPDE(np.ones(7)).evolution_rate(
        pde.ScalarField(pde.CartesianGrid([[0, 10]], 40), 1.0)), "delta"),
    (lambda: run_scene("front", {"delta": 1.5}), "delta"),
    (lambda: run_scene("front", {"delta": 0.01, "L": 30.0}), "L"),
    (lambda: run_scene("front", {"speed": 1}), "speed"),
    (lambda: run_scene("front", {"L": "long"}), "L"),
    (lambda: run_scene("front", {"solver": "magic"}), "solver"),
    (lambda: run_scene("no-such-scene"), "no-such-scene"),
    (lambda: run_scene("stationary-flow", {"delta": 0.4}), "delta"),
]


@pytest.mark.parametrize("make,word", BAD)
def test_bad_input_gives_clear_error(make, word):
    with pytest.raises(ParameterError) as info:
        make()
    assert word in str(info.value)


def test_stationary_flow_relaxes_to_stable_branch():
    """Time relaxation with py-pde reaches the stable (lower) stationary branch of the
    theory (independent SciPy computation) within the scene's own error estimate."""
    res = run_scene("stationary-flow", {"t_end": 200.0}, RunContext())
    assert abs(res["flux_over_mu"] - res["flux_over_mu_theory"]) <= res["error_estimate"]
    assert abs(res["rho_surface"] - res["rho_surface_theory"]) <= res["rho_surface_error_estimate"] + 1e-6
    assert res["error_estimate"] < 0.02 * res["flux_over_mu_theory"]
