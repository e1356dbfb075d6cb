"""OrderParameterPDE (Eq. op-eq1a), its scenes and the run guard."""

import json
import math

import h5py
import numpy as np
import pde
import pytest

from pde_granular import OrderParameterPDE, ParameterError, SimulationBlowUp
from pde_granular.runner import simulate
from pde_granular.scenes import RunContext, run_scene
from pde_granular.trackers import FrontTracker, richardson_three_level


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


def test_front_speed_error_bar_covers_the_discretisation():
    """V = (1−2δ)/√2 (Sec. II). At dz = 0.25 the fit's uncertainty is ~1e-6 while the true
    error is ~3.6e-4: the fit alone is no error bar. The scene's estimate (runs at dz, dz/2,
    dz/4, Richardson with the measured order) bounds the true error of the finest run
    and is within 3× of it; the measured order is the scheme's 2 (central differences,
    Euler with dt ∝ dz²)."""
    res = run_scene("front", {"delta": 0.3, "L": 100.0, "t_end": 40.0}, RunContext())
    V = (1 - 2 * 0.3) / math.sqrt(2)
    assert res["front_speed_theory"] == pytest.approx(V, rel=1e-15)
    coarse_err = abs(res["front_speed_levels"][0] - V)
    assert res["fit_uncertainty"] < coarse_err / 30
    err = abs(res["front_speed"] - V)
    assert err <= res["error_estimate"] <= 3 * err
    assert res["measured_order"] == pytest.approx(2.0, abs=0.05)
    assert res["status"] == "agrees" and res["checks"][0]["quantity"] == "front_speed"


def test_front_without_refinement_has_no_error_bar():
    """refine=false: the fit uncertainty is not an error bar, so the verdict is
    undetermined (never agrees on the fit alone)."""
    res = run_scene("front", {"refine": False, "L": 60.0, "t_end": 10.0}, RunContext())
    assert res["status"] == "undetermined" and res["error_estimate"] is None
    assert "fit uncertainty" in res["checks"][0]["reason"]


def test_three_level_richardson_uses_the_measured_order():
    """Synthetic values v(Δ) = 1 + 0.3 Δ^p (1 + 0.1 Δ): the measured order is p, the
    error bound covers the finest value's error; non-monotone levels fall back to the
    largest difference."""
    for p in (1.0, 2.0, 4.0):
        vals = [1 + 0.3 * dz**p * (1 + 0.1 * dz) for dz in (0.4, 0.2, 0.1)]
        est = richardson_three_level(vals)
        assert est.order == pytest.approx(p, abs=0.1)
        true = abs(vals[-1] - 1.0)
        assert true <= est.error <= 2 * true
        assert abs(vals[1] - 1.0) <= est.error_of(1) <= 2 * abs(vals[1] - 1.0)
    est = richardson_three_level([1.0, 1.2, 1.1])
    assert est.note and math.isnan(est.order) and est.error == pytest.approx(0.2)


def test_wall_interaction_bound_covers_the_pull_of_the_walls():
    """At δ = ½ + 1e-6 the front barely moves and the ρ_x=0 walls pull it: at dz = 0.25
    the speed in a box of L = 40 (front 10 from the wall) differs from that in L = 120 by
    more than the grid error; the bound 12 e^{−√2 d} covers the difference."""
    from pde_granular.scenes.order_parameter import run_front, wall_interaction_error

    delta = 0.5 + 1e-6
    v_short, _, tr, _ = run_front(delta, 40.0, 0.25, 10.0)
    v_long, _, _, _ = run_front(delta, 120.0, 0.25, 10.0)
    bound = wall_interaction_error(tr, 40.0)
    assert abs(v_short - v_long) > 1e-7
    assert abs(v_short - v_long) <= bound <= 10 * abs(v_short - v_long)


def test_upwind_advection_transports_a_standing_front():
    """At δ=½ the front does not move (V=0); a uniform velocity v advects it with speed v
    (Dρ/Dt = ∂tρ + v∂xρ). First-order upwinding: error O(dx) — measured 4e-3 at dx=0.1."""
    L, n, vel = 60.0, 600, 0.3
    g = pde.CartesianGrid([[0, L]], n)
    eq = OrderParameterPDE(
        delta=0.5,
        velocity=np.full((1, n), vel),
        bc={"x-": {"derivative": 0}, "x+": {"derivative": 0}},
    )
    s = eq.initial_state(g, "front", position=20.0)
    tr = FrontTracker(0.5, interrupts=1.0)
    simulate(eq, s, 40.0, dt=eq.stable_dt(g), trackers=[tr])
    v, err = tr.speed()
    assert v == pytest.approx(vel, abs=0.01)


@pytest.mark.slow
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


class _UncheckedStep(OrderParameterPDE):
    """The model without its time-step check (to drive a real blow-up)."""

    def check_dt(self, dt, grid, solver="euler"):
        return dt


def test_unstable_step_is_refused_before_any_work():
    g = pde.CartesianGrid([[-6, 0]], 60)
    eq = OrderParameterPDE(delta=1.2)
    with pytest.raises(ParameterError, match="dt=0.05"):
        simulate(eq, eq.initial_state(g, "mode", amplitude=0.2), 5.0, dt=0.05)


def test_blow_up_stops_run_keeps_last_good_state(tmp_path):
    """An unstable explicit step (dt far above dx²/2, check bypassed) blows up; the run
    stops with a clear error, the last good state is kept and stored, and the file stays
    readable."""
    g = pde.CartesianGrid([[-6, 0]], 60)
    eq = _UncheckedStep(delta=1.2)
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
    (
        lambda: OrderParameterPDE(0.5).initial_state(pde.CartesianGrid([[0, 10]], 40), "lava"),
        "kind",
    ),
    (
        lambda: OrderParameterPDE(0.5, velocity=np.ones((2, 40))).stable_dt(
            pde.CartesianGrid([[0, 10]], 40)
        ),
        "velocity",
    ),
    (
        lambda: OrderParameterPDE(np.ones(7)).evolution_rate(
            pde.ScalarField(pde.CartesianGrid([[0, 10]], 40), 1.0)
        ),
        "delta",
    ),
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


def test_fluid_initial_state_is_fluid_above_the_solid_bottom():
    """kind="fluid": ρ = 1 at the bottom (its boundary value), fluidized (ρ < e^{-1}) from
    one unit above it to the surface; the reverse profile (ρ≈0 at the bottom, ≈1 at the
    surface) sent every δ < 1 run to the solid state."""
    g = pde.CartesianGrid([[-8, 0]], 80)
    rho = OrderParameterPDE(0.7).initial_state(g, "fluid").data
    z = g.axes_coords[0]
    assert rho[0] > 0.9 and np.all(rho[z > -7] < math.exp(-1)) and rho[-1] < 1e-3
    assert np.all(np.diff(rho) < 0)


def _stable_branch(delta, h):
    from pde_granular.theory import stationary_profiles

    return [s for s in stationary_profiles(delta, h) if s.stable][0]


@pytest.mark.parametrize("delta,h", [(0.7, 8.0), (1.5, 3.0)])
def test_stationary_flow_reaches_the_stable_branch_from_the_fluid_start(delta, h):
    """From the fluid start the layer relaxes to the stable (lower) branch of the
    stationary theory (an independent SciPy computation), for δ < 1 (both phases stable;
    the former reversed start gave J/μ = 6e-13 against 79.3 at δ=0.7, h=8) and δ > 1,
    within the scene's error estimate, which is within 3× of the true error."""
    res = run_scene(
        "stationary-flow", {"delta": delta, "h": h, "t_end": 20.0, "refine": False}, RunContext()
    )
    prof = _stable_branch(delta, h)
    assert res["branch"] == "lower" and res["relaxed"] and res["regime"] == "steady"
    assert res["status"] == "agrees"
    for key, ref, est in (
        ("flux_over_mu", prof.flux_over_mu, "error_estimate"),
        ("rho_surface", prof.rho_surface, "rho_surface_error_estimate"),
    ):
        err = abs(res[key] - ref)
        assert err <= res[est] <= 3 * err
    assert res["measured_order"] == pytest.approx(2.0, abs=0.05)


def test_stationary_flow_on_the_solid_state_disagrees():
    """The guard: a run that ends on the linearly stable solid state ρ≡1 (δ < 1, started
    solid) while a stable flow exists says so and disagrees — never agrees with error 0."""
    res = run_scene(
        "stationary-flow", {"delta": 0.7, "h": 8.0, "t_end": 10.0, "initial": "solid"}, RunContext()
    )
    assert res["branch"] == "solid" and res["flux_over_mu"] < 1e-9
    assert res["status"] == "disagrees"
    assert all(c["status"] == "disagrees" and "solid" in c["reason"] for c in res["checks"])


def test_stationary_flow_that_cannot_relax_is_undetermined():
    """δ = ½ + 1e-6: the stable branch relaxes at γ ≈ 1.9e-6 (the front inside the layer
    is almost neutral), far beyond the cap t_max: undetermined with the reason, no error
    bar that pretends otherwise."""
    res = run_scene(
        "stationary-flow",
        {"delta": 0.5 + 1e-6, "h": 25.0, "t_end": 1.0, "refine": False},
        RunContext(),
    )
    assert res["status"] == "undetermined" and not res["relaxed"]
    assert res["decay_rate"] == pytest.approx(1.93e-6, rel=0.02)
    assert "t_max" in res["checks"][0]["reason"]


def test_stationary_state_and_decay_rate_of_the_discrete_equations():
    """Newton's stationary state of the semi-discrete equations solves them (residual
    ~1e-14) and converges to the theory with the scheme's order 2 in dz; its decay rate
    is the relaxation rate of a time run: the change of J/μ still to come predicted from
    a run stopped at t = 12 matches the change the run then makes (to 2 %)."""
    from pde_granular.scenes.order_parameter import _flux

    delta, h = 1.1, 6.0
    prof = _stable_branch(delta, h)
    errs = []
    for n in (30, 60, 120):
        g = pde.CartesianGrid([[-h, 0]], n)
        eq = OrderParameterPDE(delta=delta)
        fp, info = eq.stationary_state(eq.initial_state(g, "fluid"))
        assert info["converged"] and info["decay_rate"] > 0
        assert np.max(np.abs(eq.evolution_rate(fp).data)) < 1e-11
        errs.append(_flux(fp.data, h) - prof.flux_over_mu)
    assert math.log2(errs[0] / errs[1]) == pytest.approx(2.0, abs=0.02)
    assert math.log2(errs[1] / errs[2]) == pytest.approx(2.0, abs=0.02)
    # the prediction from an unrelaxed state against the time evolution
    g = pde.CartesianGrid([[-h, 0]], 30)
    eq = OrderParameterPDE(delta=delta)
    states = {}
    tr = pde.trackers.CallbackTracker(
        lambda s, t: states.setdefault(round(t), s.copy()), interrupts=[12.0]
    )
    final, _ = simulate(eq, eq.initial_state(g, "fluid"), 60.0, dt=eq.stable_dt(g), trackers=[tr])
    fp, info = eq.stationary_state(states[12])
    predicted = _flux(fp.data, h) - _flux(states[12].data, h)
    actual = _flux(final.data, h) - _flux(states[12].data, h)
    assert abs(actual) > 1e-4 and predicted == pytest.approx(actual, rel=0.02)
    assert info["decay_rate"] == pytest.approx(0.648, abs=0.01)


@pytest.mark.parametrize(
    "params,word",
    [
        ({"delta": 0.5}, "delta"),
        ({"h": -1.0}, "h"),
        ({"dz": 0.0}, "dz"),
        ({"t_max": 10.0}, "t_max"),
        ({"relax_frac": 2.0}, "relax_frac"),
        ({"initial": "lava"}, "initial"),
        ({"dz": 1.0, "h": 4.0}, "cells"),
    ],
)
def test_stationary_flow_rejects_bad_parameters_before_work(params, word):
    with pytest.raises(ParameterError, match=word):
        run_scene("stationary-flow", params)


@pytest.mark.parametrize(
    "bc",
    [
        "auto",
        {"x-": {"derivative": 0.0}, "x+": {"derivative": 0.0}},
        {"x-": {"value": 0.8}, "x+": {"derivative": -0.1}},
    ],
)
def test_fused_euler_loop_is_pypde_euler(bc):
    """eq.solve(solver="euler", dt) runs the cached fused loop; it is py-pde's own Euler
    scheme on the compiled rate (PDEBase.solve, numba backend) to round-off."""
    eq = OrderParameterPDE(delta=0.3, bc=bc)
    grid = pde.CartesianGrid([[-20.0, 0.0]], 64)
    st = eq.initial_state(grid, "front", position=-10.0)
    dt = eq.stable_dt(grid)
    fused, info = eq.solve(st, t_range=2.0, dt=dt, tracker=None, solver="euler", ret_info=True)
    assert info["solver"]["class"] == "FusedEulerSolver"
    ref = pde.PDEBase.solve(
        eq, st, t_range=2.0, dt=dt, tracker=None, solver="euler", backend="numba"
    )
    np.testing.assert_allclose(fused.data, ref.data, rtol=0, atol=1e-13)


def test_interface_spellings():
    """The one model interface: make_grid keyword-only with defaults, initial_kinds,
    jacobian_sparsity(state), check_dt from stable_dt."""
    eq = OrderParameterPDE(delta=0.4)
    g1, g2 = eq.make_grid(), eq.make_grid(h=5.0, dz=0.5, width=4.0)
    assert g1.num_axes == 1 and g2.shape == (8, 10) and g2.periodic == [True, False]
    assert eq.initial_state(g1, "default") == eq.initial_state(g1, eq.initial_kinds[0])
    pat = eq.jacobian_sparsity(eq.initial_state(g2))
    # each cell: itself, two x neighbours (periodic), two z neighbours but one at the z ends
    assert pat.shape == (80, 80) and pat.nnz == 80 * 5 - 2 * 8
    eq.check_dt(eq.stable_dt(g1), g1)
    with pytest.raises(ParameterError, match="dt"):
        eq.check_dt(1.01 * eq.stable_dt(g1), g1)


def test_work_precision_order_parameter_rows():
    """The front speed error of the fused Euler runs falls like dz² (first-order upwind is
    not used: no advection), against the closed form."""
    res = run_scene(
        "work-precision-order-parameter", dict(dzs=[0.5, 0.25], solvers=["euler"], t_end=15.0)
    )
    rows = res["work_precision"]
    assert [r["resolution"] for r in rows] == [0.5, 0.25]
    e1, e2 = rows[0]["error"], rows[1]["error"]
    assert 3.0 < e1 / e2 < 5.0


@pytest.mark.parametrize("width, periodic", [(None, False), (4.0, True), (4.0, False)])
def test_default_bc_is_what_is_applied(width, periodic):
    """eq.bc (the default LAYER_BC) is read by py-pde as the documented layer conditions
    on 1D and 2D grids: ρ = 1 at the bottom, ρ_z = 0 at the surface, x periodic or ρ_x = 0,
    and the Laplacian py-pde computes with it is the one of the explicit dict."""
    eq = OrderParameterPDE(delta=0.4)
    grid = eq.make_grid(h=4.0, dz=0.5, width=width, periodic=periodic)
    if width is None:
        explicit = {"x-": {"value": 1.0}, "x+": {"derivative": 0.0}}
    else:
        lateral = "periodic" if periodic else {"derivative": 0.0}
        explicit = {"x": lateral, "y-": {"value": 1.0}, "y+": {"derivative": 0.0}}
    assert eq.bc_for(grid) == explicit
    assert grid.get_boundary_conditions(eq.bc) == grid.get_boundary_conditions(explicit)
    rng = np.random.default_rng(1)
    state = pde.ScalarField(grid, rng.random(grid.shape))
    np.testing.assert_array_equal(state.laplace(bc=eq.bc).data, state.laplace(bc=explicit).data)
    assert OrderParameterPDE(delta=0.4, bc="auto").bc == eq.bc
    assert eq.spec()["kwargs"]["bc"] == "auto"
    from pde_granular.pdes.base import GranularPDE
    from pde_granular.pdes.order_parameter import LayerBoundaries

    closed = OrderParameterPDE(delta=0.4, bc=LayerBoundaries(bottom={"derivative": 0.0}))
    back = GranularPDE.from_spec(json.loads(json.dumps(closed.spec())))
    assert back.bc == closed.bc and back.bc_for(grid)[grid.axes[-1] + "-"] == {"derivative": 0.0}


def test_runge_kutta_runs_fused_and_equals_py_pdes_stepper():
    """``solve(..., solver="runge-kutta", dt=...)`` on a 1D grid with constant BCs runs the
    cached fused RK4 loop (nothing compiled per solve, tests/test_compile_once.py) and
    gives py-pde's own RK4 (NumPy backend) to round-off."""
    from pde import CartesianGrid, ScalarField

    eq = OrderParameterPDE(delta=0.6)
    grid = CartesianGrid([[0, 10]], 40)
    x = grid.axes_coords[0]
    state = ScalarField(grid, 0.6 + 0.3 * np.sin(0.7 * x))
    kw = dict(t_range=2.0, dt=0.02, solver="runge-kutta", tracker=None)
    fused, info = eq.solve(state.copy(), ret_info=True, **kw)
    assert info["solver"]["class"] == "FusedRungeKuttaSolver"
    assert info["solver"]["steps"] == 100
    ref = eq.solve(state.copy(), backend="numpy", **kw)
    assert np.max(np.abs(ref.data - state.data)) > 0.01  # the run did something
    np.testing.assert_allclose(fused.data, ref.data, rtol=0, atol=1e-13)


def test_scipy_runs_on_the_cached_kernel():
    """``solve(..., solver="scipy")`` on a 1D grid with constant BCs runs py-pde's SciPy
    solver on the cached kernel (nothing compiled per solve) and ends where py-pde's
    own (NumPy right-hand side) does, at the same tolerances."""
    from pde import CartesianGrid, ScalarField

    eq = OrderParameterPDE(delta=0.6)
    grid = CartesianGrid([[0, 10]], 40)
    state = ScalarField(grid, 0.6 + 0.3 * np.sin(0.7 * grid.axes_coords[0]))
    kw = dict(t_range=2.0, solver="scipy", tracker=None, method="BDF", rtol=1e-9, atol=1e-11)
    got, info = eq.solve(state.copy(), ret_info=True, **kw)
    assert info["solver"]["class"] == "KernelScipySolver"
    ref = eq.solve(state.copy(), backend="numpy", **kw)
    assert np.max(np.abs(ref.data - state.data)) > 0.01
    np.testing.assert_allclose(got.data, ref.data, rtol=0, atol=1e-9)


def test_adaptive_runge_kutta_runs_fused_with_py_pdes_steps():
    """``solver="runge-kutta", adaptive=True`` runs py-pde's Runge–Kutta–Fehlberg stepping
    (error estimate, acceptance, adjust_dt) in the cached fused loop: the same number of
    steps, the same step statistics and the same state as py-pde's own stepper."""
    from pde import CartesianGrid, ScalarField

    eq = OrderParameterPDE(delta=0.6)
    grid = CartesianGrid([[0, 10]], 40)
    state = ScalarField(grid, 0.6 + 0.3 * np.sin(0.7 * grid.axes_coords[0]))
    kw = dict(
        t_range=3.0, dt=0.01, solver="runge-kutta", adaptive=True, tolerance=1e-6, ret_info=True
    )
    fused, info = eq.solve(
        state.copy(), tracker=[pde.CallbackTracker(lambda state, t: None, interrupts=0.5)], **kw
    )
    assert info["solver"]["class"] == "FusedRungeKuttaSolver"
    ref, ref_info = eq.solve(
        state.copy(),
        tracker=[pde.CallbackTracker(lambda state, t: None, interrupts=0.5)],
        backend="numpy",
        **kw,
    )
    assert info["solver"]["steps"] == ref_info["solver"]["steps"] > 20
    for key in ("count", "min", "max", "mean"):
        assert info["solver"]["dt_statistics"][key] == pytest.approx(
            ref_info["solver"]["dt_statistics"][key], rel=1e-12
        )
    np.testing.assert_allclose(fused.data, ref.data, rtol=0, atol=1e-13)


def test_adaptive_run_is_not_refused_for_its_first_step_and_resumes_exactly(tmp_path):
    """With ``adaptive=True`` dt is only the first trial step (the error control shortens
    it), so it is not held to the explicit limit; a fixed dt beyond it still is. A stored
    adaptive front run (fused RKF45) resumes to the uninterrupted run exactly — formerly
    ``resume`` refused it, passing the run's last adaptive step as dt."""
    from pde import CartesianGrid, ScalarField

    from pde_granular.cli import main
    from pde_granular.runner import check_resume

    eq = OrderParameterPDE(delta=0.6)
    grid = CartesianGrid([[0, 10]], 40)
    state = ScalarField(grid, 0.6)
    big = 3 * eq.stable_dt(grid)
    eq.solve(state.copy(), t_range=1.0, dt=big, solver="runge-kutta", adaptive=True, tracker=None)
    with pytest.raises(ParameterError, match="stability limit"):
        eq.solve(state.copy(), t_range=1.0, dt=big, solver="runge-kutta", tracker=None)
    path = tmp_path / "front.h5"
    args = ["run", "front", "--quick", "--set", "solver=runge-kutta", "--out", str(path)]
    assert main([*args, "--outdir", str(tmp_path), "--quiet"]) == 0
    r = check_resume(path)
    assert r["ok"] and r["exact"] and r["max_abs_diff"] == 0.0, r
