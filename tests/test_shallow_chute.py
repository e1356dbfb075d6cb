"""Tests of the shallow-chute A–h model (Sec. III B–D), its trackers and its theory."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pde
import pytest

from pde_granular import ParameterError, ShallowChutePDE, SimulationBlowUp
from pde_granular.closures import growth_rate, quadratic_coefficient
from pde_granular.runner import simulate
from pde_granular.theory import chute as th
from pde_granular.trackers import AvalancheTracker, FrontTracker

ROOT = Path(__file__).resolve().parents[1]


def _random_state(eq, grid, seed=0):
    rng = np.random.default_rng(seed)
    s = eq.initial_state(grid, h0=3.0, bump_amplitude=0.8, bump_width=3.0)
    s.data[0] += 0.05 * rng.random(grid.shape)
    s.data[1] += 0.5 * rng.random(grid.shape)
    return s


def _small_grid(dim):
    """A 30-long chute of 40 cells (2D: 12 wide, 16 cells)."""
    if dim == 1:
        return ShallowChutePDE.make_grid(L=30, N=40)
    return ShallowChutePDE.make_grid(L=30, N=40, Ly=12, Ny=16)


# --- model: discretisation ---------------------------------------------------------------


@pytest.mark.parametrize("dim", [1, 2])
def test_compiled_rhs_matches_numpy(dim):
    # both implement the same finite-volume scheme; they differ only by round-off
    eq = ShallowChutePDE(alpha=0.15, beta=0.25, delta0=1.2, alpha_bar=0.2, influx=0.05, source=1e-6)
    grid = _small_grid(dim)
    s = _random_state(eq, grid)
    rhs = eq.make_pde_rhs(s, backend="numba")
    eq.check_rhs_consistency(rhs, s, tol=1e-12)
    np.testing.assert_allclose(rhs(s.data, 0.0), eq.evolution_rate(s).data, rtol=0, atol=1e-12)


@pytest.mark.parametrize("dim", [1, 2])
def test_fused_euler_step_equals_pypde_euler(dim):
    # the fused in-place step of the first-order scheme is py-pde's Euler scheme
    # state += dt*rhs without temporaries; the only difference allowed is round-off and the
    # flush of |A| < 1e-100
    kw = dict(alpha=0.15, beta=0.25, delta0=1.2, alpha_bar=0.1, influx=0.02, scheme="first-order")
    grid = _small_grid(dim)
    s = _random_state(ShallowChutePDE(**kw), grid, seed=1)
    a = ShallowChutePDE(**kw).solve(
        s, t_range=2.0, dt=0.02, solver="euler", backend="numba", tracker=None
    )
    b = ShallowChutePDE(**kw, fused=False).solve(
        s, t_range=2.0, dt=0.02, solver="euler", backend="numba", tracker=None
    )
    np.testing.assert_allclose(a.data, b.data, rtol=0, atol=1e-12)


@pytest.mark.parametrize("dim", [1, 2])
def test_fused_second_order_step_is_heun_on_the_rates(dim):
    # the fused step of the second-order scheme is the SSP-RK2 (Heun) step
    # u* = u + dt f(u), u' = (u + u* + dt f(u*))/2 on the compiled second-order rate f
    kw = dict(alpha=0.15, beta=0.25, delta0=1.2, alpha_bar=0.1, influx=0.02, scheme="second-order")
    grid = _small_grid(dim)
    eq = ShallowChutePDE(**kw)
    s = _random_state(eq, grid, seed=1)
    a = eq.solve(s, t_range=2.0, dt=0.02, solver="euler", backend="numba", tracker=None)
    rhs = eq.make_evolution_rate(s)
    u = s.data.copy()
    for _ in range(100):
        v = u + 0.02 * rhs(u, 0.0)
        u = 0.5 * (u + v + 0.02 * rhs(v, 0.0))
    np.testing.assert_allclose(a.data, u, rtol=0, atol=1e-12)


@pytest.mark.parametrize("scheme", ["first-order", "second-order"])
@pytest.mark.parametrize(
    "kw",
    [
        dict(alpha=0.05, beta=0.25, delta0=1.07),
        dict(alpha=0.15, beta=0.25, delta0=1.2, alpha_bar=0.2, influx=0.05, source=1e-6),
        dict(alpha=0.05, outflow=False, influx=0.1),
        dict(alpha=0.05, beta=0.25, delta0=1.07, precision="single"),
    ],
)
def test_1d_kernel_equals_row_kernel(kw, scheme):
    # 1D chutes step with whole-chute loops (`euler_steps_1d`, `euler_steps2_1d`, 4–8×
    # faster than the row kernel, whose inner loops over y have length 1 there); it is the
    # same arithmetic (measured: bit-identical after 2000 steps), checked here to 1e-13
    import pde_granular.numerics.chute_kernels as m

    if kw.get("precision") == "single" and scheme != "first-order":
        # single precision is offered for the first-order scheme only: a clear refusal
        with pytest.raises(ParameterError, match="precision='single'"):
            ShallowChutePDE(**kw, threads=1, scheme=scheme)
        return
    eq = ShallowChutePDE(**kw, threads=1, scheme=scheme)
    grid = ShallowChutePDE.make_grid(L=100.0, N=200)
    s = _random_state(eq, grid, seed=3)
    a = s.copy()
    eq.make_fused_euler_steps(a, 0.01)(a.data, 500)
    prec = kw.get("precision", "double")
    kc, outflow = eq._constants(grid, m.PRECISIONS[prec], 1.0, 0.01, m.A_TINY_OF[prec])
    A, H = s.data[0].reshape(-1, 1).copy(), s.data[1].reshape(-1, 1).copy()
    work = np.empty((6, 202, 3), m.PRECISIONS[prec])
    m.euler_steps(A, H, work, 500, kc, outflow, eq.order, eq.stages)
    assert np.isfinite(a.data).all() and np.abs(a.data[1] - 3.0).max() > 1e-3
    np.testing.assert_allclose(a.data[0], A[:, 0], rtol=0, atol=1e-13)
    np.testing.assert_allclose(a.data[1], H[:, 0], rtol=0, atol=1e-13)


@pytest.mark.parametrize(
    "dim,outflow,precision,scheme",
    [
        (1, True, "double", "first-order"),
        (1, True, "double", "second-order"),
        (2, True, "double", "first-order"),
        (2, True, "double", "second-order"),
        (2, False, "double", "second-order"),
        (2, True, "single", "first-order"),
    ],
)
def test_parallel_fused_step_equals_serial(dim, outflow, precision, scheme):
    # row blocks on threads with overlapped tiling (a sync every `rounds_of` steps, halo
    # rows recomputed): every step is the serial arithmetic, so the result must be
    # bit-identical — also across several solver calls (tracker interrupts), for a row
    # count not divisible by the blocks and a step count not divisible by the round size.
    # (1D second order: the serial path is the whole-chute loop kernel `euler_steps2_1d`,
    # the same formulas in another loop order; fastmath may round them differently:
    # measured ≤ 8.9e-16, checked to 1e-14.)
    kw = dict(
        alpha=0.15,
        beta=0.25,
        delta0=1.2,
        alpha_bar=0.1,
        influx=0.02,
        source=1e-6,
        outflow=outflow,
        precision=precision,
        scheme=scheme,
    )
    grid = (
        ShallowChutePDE.make_grid(L=30, N=41)
        if dim == 1
        else ShallowChutePDE.make_grid(L=30, N=41, Ly=12, Ny=16)
    )
    s = _random_state(ShallowChutePDE(**kw), grid, seed=1)
    a = ShallowChutePDE(**kw, threads=1).solve(
        s, t_range=2.02, dt=0.02, solver="euler", backend="numba", tracker=None
    )
    c = ShallowChutePDE(**kw, threads=3).solve(
        s,
        t_range=2.02,
        dt=0.02,
        solver="euler",
        backend="numba",
        tracker=pde.trackers.CallbackTracker(lambda st, t: None, interrupts=0.3),
    )
    if dim == 1 and scheme == "second-order":
        np.testing.assert_allclose(a.data, c.data, rtol=0, atol=1e-14)
    else:
        np.testing.assert_array_equal(a.data, c.data)


def test_threads_auto_follows_pypde_policy():
    # 'auto' = py-pde's rule for its own compiled operators: all numba threads on grids of
    # at least multithreading_threshold cells (if multithreading is enabled), else 1
    import numba
    from pde.backends import get_backend

    eq = ShallowChutePDE(alpha=0.1)
    backend = get_backend("numba")
    big = ShallowChutePDE.make_grid(L=400, N=1200, Ly=200, Ny=600)
    want = numba.get_num_threads() if backend.use_multithreading() else 1
    assert eq.threads_for(big) == want
    assert eq.threads_for(ShallowChutePDE.make_grid(L=500, N=1000)) == 1
    assert (
        ShallowChutePDE(alpha=0.1, threads=2).threads_for(ShallowChutePDE.make_grid(L=50, N=100))
        == 2
    )
    for bad in (0, 1.5, "many"):
        with pytest.raises(ParameterError, match="threads"):
            ShallowChutePDE(alpha=0.1, threads=bad)


@pytest.mark.parametrize("dim", [1, 2])
def test_closed_chute_conserves_mass(dim):
    # closed top and bottom: Σh dx is conserved by the flux form to round-off, also during
    # an avalanche (α large so that a lot of mass moves)
    eq = ShallowChutePDE(alpha=0.15, beta=0.25, delta0=1.2, outflow=False, influx=0.0)
    grid = (
        ShallowChutePDE.make_grid(L=60, N=120)
        if dim == 1
        else ShallowChutePDE.make_grid(L=60, N=120, Ly=20, Ny=20)
    )
    s = eq.initial_state(
        grid,
        h0=3.0,
        bump_amplitude=1.0,
        bump_width=4.0,
        bump_position=((20.0,) if dim == 1 else (20.0, 10.0)),
    )
    m0 = eq.mass(s)
    final, _ = simulate(eq, s, 40.0, dt=0.02)
    assert np.abs(final[1].data - 3.0).max() > 0.3  # material did move
    assert abs(eq.mass(final) - m0) / m0 < 1e-12


def test_single_precision_error_is_far_below_the_time_step_error():
    # precision="single" runs the same fused step in float32. Its round-off must be
    # negligible against the scheme's own error: here |single − double| is ~1e3× below the
    # change from halving dt (measured 7.5e-7 vs 9.1e-4 in A, 1.2e-4 vs 0.16 in h), so
    # a factor 100 leaves 10× margin. Mass is conserved to float32 round-off only
    # (measured 6.5e-7 relative after these 2000 steps; double: 2e-16). First order only:
    # with the second-order scheme the same comparison gives 2.5e-6 against 8.2e-6 in A, so
    # single precision is refused there.
    kw = dict(alpha=0.15, beta=0.25, delta0=1.2, outflow=False, scheme="first-order")
    grid = ShallowChutePDE.make_grid(L=60, N=120, Ly=20, Ny=20)
    s = ShallowChutePDE(**kw).initial_state(
        grid, h0=3.0, bump_amplitude=1.0, bump_width=4.0, bump_position=(20.0, 10.0)
    )
    run = {}
    for prec, dt in (("double", 0.02), ("single", 0.02), ("double", 0.01)):
        run[prec, dt] = ShallowChutePDE(**kw, precision=prec).solve(
            s, t_range=40.0, dt=dt, solver="euler", tracker=None
        )
    ref = run["double", 0.02]
    assert np.abs(ref[1].data - 3.0).max() > 1.0  # a real avalanche, not a quiet layer
    for i in (0, 1):
        single_err = np.abs(run["single", 0.02].data[i] - ref.data[i]).max()
        dt_err = np.abs(run["double", 0.01].data[i] - ref.data[i]).max()
        assert single_err < 1e-2 * dt_err, (i, single_err, dt_err)
    m0 = ShallowChutePDE.mass(s)
    assert abs(ShallowChutePDE.mass(run["single", 0.02]) / m0 - 1) < 1e-5
    assert abs(ShallowChutePDE.mass(ref) / m0 - 1) < 1e-12
    with pytest.raises(ParameterError, match="precision"):
        ShallowChutePDE(alpha=0.1, precision="half")
    with pytest.raises(ParameterError, match="precision='single' applies only to scheme"):
        ShallowChutePDE(alpha=0.1, precision="single", scheme="second-order")
    with pytest.raises(ParameterError, match="precision='single' applies only"):
        ShallowChutePDE(**kw, precision="single").solve(
            s, t_range=1.0, dt=0.02, solver="runge-kutta", tracker=None
        )


def _fed_chute(J, scheme):
    """(model, state): a 100-long chute fed with J, free outflow, a flowing start."""
    eq = ShallowChutePDE(alpha=0.025, beta=3.15, delta0=1.0, influx=J, source=1e-6, scheme=scheme)
    return eq, eq.initial_state(ShallowChutePDE.make_grid(L=100, N=200), h0=3.0, A0=0.5)


def test_open_chute_mass_balance_is_exact():
    # with influx J and free outflow: M(t+dt) = M(t) + dt (J − F_out) at every Euler step
    # of the first-order scheme
    from pde.trackers import CallbackTracker
    from pde.trackers.interrupts import ConstantInterrupts

    J, dt = 0.4, 0.05
    eq, s = _fed_chute(J, "first-order")
    fl = []
    tr = CallbackTracker(lambda st, t: fl.append(eq.outflux(st)), interrupts=ConstantInterrupts(dt))
    final = eq.solve(s, t_range=300 * dt, dt=dt, solver="euler", backend="numba", tracker=[tr])
    fl = np.asarray(fl[:300])
    assert fl.max() > 0.01
    balance = eq.mass(final) - eq.mass(s) - dt * np.sum(J - fl)
    assert abs(balance) / eq.mass(s) < 1e-12


def test_open_chute_mass_balance_is_exact_at_second_order():
    # SSP-RK2: M(t+dt) = M(t) + dt (J − (F_out(u) + F_out(u*))/2), u* = u + dt f(u) the
    # intermediate stage (rebuilt here from the compiled second-order rate)
    J, dt = 0.4, 0.05
    eq, s = _fed_chute(J, "second-order")
    rhs = eq.make_evolution_rate(s)
    step = eq.make_fused_euler_steps(s, dt)
    u, out = s.copy(), 0.0
    for _ in range(300):
        star = u.copy()
        star.data[:] = u.data + dt * rhs(u.data, 0.0)
        out += 0.5 * dt * (eq.outflux(u) + eq.outflux(star))
        step(u.data, 1)
    assert out > 0.01 * 300 * dt
    balance = eq.mass(u) - eq.mass(s) - (300 * dt * J - out)
    assert abs(balance) / eq.mass(s) < 1e-12


def test_dt_above_diffusion_limit_is_rejected():
    eq = ShallowChutePDE(alpha=0.05)
    grid = ShallowChutePDE.make_grid(L=10, N=20)  # dx = 0.5: limit dx²/2 = 0.125
    s = eq.initial_state(grid, h0=3.0)
    with pytest.raises(ParameterError, match="dt=0.2"):
        eq.solve(s, t_range=1, dt=0.2, solver="euler")


# --- model: physics -------------------------------------------------------------------------


def test_layer_below_hs_stays_static_above_it_flows():
    # δ=1.05: h_s ≈ 3.0 (Eq. hmin), h_c = π/(2√0.05) ≈ 7.0. The same finite perturbation
    # decays on a layer h0 = 2.5 < h_s (it only moves some material near the bump) but
    # triggers an avalanche on h0 = 5.5 in the bistable range h_s < h0 < h_c (cf. Fig. 7)
    eq = ShallowChutePDE(alpha=0.05, beta=0.25, delta0=1.05)
    grid = ShallowChutePDE.make_grid(L=200, N=200)
    x = grid.axes_coords[0]
    far = np.abs(x - 100.0) > 40
    finals = {}
    for h0 in (2.5, 5.5):
        s = eq.initial_state(grid, h0=h0, bump_amplitude=1.0, bump_width=5.0, bump_position=100.0)
        finals[h0], _ = simulate(eq, s, 60.0, dt=0.05)
    assert finals[2.5][0].data.max() < 1e-6
    assert np.abs(finals[2.5][1].data[far] - 2.5).max() < 1e-6
    assert finals[5.5][0].data.max() > 0.5


def test_layer_above_hc_flows_to_fluidized_state():
    # δ=1.2: h_c = π/(2√0.2) ≈ 3.51; at h0 = 4.5 the static layer is linearly unstable and a
    # tiny uniform A grows to the fluidized root A3 of λ + cA − ¾A² (Eq. A_infty).
    # Uniform A and h: the flux is uniform, so only the ends matter (Neumann/closed, β=0).
    eq = ShallowChutePDE(alpha=1e-4, beta=0.0, delta0=1.2, outflow=False)
    grid = ShallowChutePDE.make_grid(L=20, N=20)
    s = eq.initial_state(grid, h0=4.5, A0=1e-4)
    final, _ = simulate(eq, s, 200.0, dt=0.1)
    a3 = th.uphill_front_amplitude(1.2, 4.5)
    # interior cells; the closed end piles up a little material (α small): error ~1e-4
    np.testing.assert_allclose(final[0].data[5:-5], a3, rtol=2e-3)


def test_uphill_front_is_travelling_wave():
    # Fig. 7b parameters: the uphill front A(x + Vt) keeps its shape; after shifting by the
    # fitted speed the profiles at two times agree to a few % of A∞ (grid dx = 1)
    eq = ShallowChutePDE(alpha=0.05, beta=0.25, delta0=1.07)
    grid = ShallowChutePDE.make_grid(L=500, N=500)
    x = grid.axes_coords[0]
    s = eq.initial_state(grid, h0=5.5, bump_amplitude=1.0, bump_width=5.0, bump_position=350.0)
    up = FrontTracker(0.3, field=0, which="first", interrupts=1.0)
    s1, _ = simulate(eq, s, 100.0, dt=0.02, trackers=[up])
    s2, _ = simulate(eq, s1, 150.0, t_start=100.0, dt=0.02, trackers=[up])
    v, verr = up.speed(t_min=60.0)
    assert v < -0.3 and verr < 0.01 * abs(v)  # moves uphill at a steady speed
    x1 = up.positions[up.times.index(100.0)]
    x2 = up.positions[-1]
    win = (x > x1 - 20) & (x < x1 + 20)
    shifted = np.interp(x[win] + (x2 - x1), x, s2[0].data)
    assert np.abs(shifted - s1[0].data[win]).max() < 0.03


def test_unstable_run_stops_with_last_good_state():
    # α huge: as A grows (λ > 0) the flux α h³ A makes the explicit upwind step of h
    # unstable; the guard stops the run (CFL > 1, h <= 0 or NaN) and keeps the last good state
    eq = ShallowChutePDE(alpha=5.0, beta=0.0, delta0=1.8)
    grid = ShallowChutePDE.make_grid(L=40, N=20)  # dx = 2
    s = eq.initial_state(grid, h0=3.0, A0=1e-3)
    with pytest.raises(SimulationBlowUp) as info:
        simulate(eq, s, 60.0, dt=0.2, guard_interval=0.2)
    msg = str(info.value)
    assert "CFL" in msg or "h=" in msg or "finite" in msg
    good = info.value.last_good_state
    assert good is not None and eq.check_state(good) is None
    assert 0 < info.value.t_last_good < 60.0


def test_bad_parameters_raise_clear_errors():
    with pytest.raises(ParameterError, match="alpha"):
        ShallowChutePDE(alpha=-0.1)
    with pytest.raises(ParameterError, match="beta"):
        ShallowChutePDE(alpha=0.1, beta=-1.0)
    with pytest.raises(ParameterError, match="alpha"):
        ShallowChutePDE(beta=0.25)
    with pytest.raises(ParameterError, match="either alpha or mu"):
        ShallowChutePDE(alpha=0.1, mu=0.4)
    with pytest.raises(ParameterError, match="influx"):
        ShallowChutePDE(alpha=0.1, influx=-1)
    eq = ShallowChutePDE(alpha=0.1)
    grid = ShallowChutePDE.make_grid(L=10, N=10)
    with pytest.raises(ParameterError, match="h0"):
        eq.initial_state(grid, h0=0.0)
    s = eq.initial_state(grid, h0=1.0)
    s.data[1, 3] = -0.1
    assert "h=-0.1" in eq.check_state(s)
    with pytest.raises(ParameterError, match="invalid initial state"):
        simulate(eq, s, 1.0, dt=0.01)


def test_mu_sets_alpha_and_alpha_bar():
    eq = ShallowChutePDE(mu=0.4)
    assert eq.alpha == pytest.approx(2 * 0.4 * (math.pi**2 - 8) / math.pi**3)
    assert eq.alpha_bar == pytest.approx(0.4 * (3 * math.pi**2 - 16) / (3 * math.pi**3))
    assert ShallowChutePDE(alpha=0.05).alpha_bar == 0.0  # paper default (NOTES item 11)
    # spec round trip (resume)
    eq2 = ShallowChutePDE.from_spec(eq.spec())
    assert eq2.alpha == eq.alpha and eq2.alpha_bar == eq.alpha_bar


# --- AvalancheTracker ------------------------------------------------------------------------


def _feed(tr, f, t):
    for ti in t:
        tr.handle(f(ti), ti)


def test_avalanche_tracker_periodic_pulses():
    # signal = periodic pulses of period 7 (half-sine bumps); "mass" = −signal integral
    T = 7.0
    f = lambda t: max(math.sin(2 * math.pi * t / T), 0.0)  # noqa: E731
    tr = AvalancheTracker(lambda s: s, threshold=0.5, off_threshold=0.2)
    _feed(tr, f, np.arange(0, 70, 0.01))
    mean, std = tr.period()
    assert mean == pytest.approx(T, abs=0.011) and std < 0.011
    assert tr.regime() == "avalanches"
    e = tr.events[0]
    # onset where sin = 0.5: t = T/12; end where sin = 0.2 on the way down
    assert e.start == pytest.approx(T / 12, abs=0.011)
    assert e.end == pytest.approx(T / 2 - T * math.asin(0.2) / (2 * math.pi), abs=0.011)
    assert e.peak == pytest.approx(1.0, abs=1e-4)
    # trapezoidal ∫ over the event, vs the exact integral of the sine between the crossings
    w = 2 * math.pi / T
    exact = (math.cos(w * e.start) - math.cos(w * e.end)) / w
    assert e.integral == pytest.approx(exact, rel=2e-3)


def test_avalanche_tracker_steady_and_mass():
    tr = AvalancheTracker(lambda s: s, threshold=0.5)
    _feed(tr, lambda t: 1.0, np.arange(0, 10, 0.1))  # always flowing: one open event
    assert tr.regime() == "steady" and tr.events == [] and tr.open_event.truncated
    m = {"v": 10.0}
    tr2 = AvalancheTracker(lambda s: s, threshold=0.5, mass=lambda s: m["v"])
    for t, v in [(0, 0.0), (1, 1.0), (2, 1.0), (3, 0.0)]:
        m["v"] -= v
        tr2.handle(v, t)
    assert tr2.events[0].mass_moved == pytest.approx(1.0)
    with pytest.raises(ValueError):
        AvalancheTracker(lambda s: s, threshold=0.1, off_threshold=0.2)


# --- theory --------------------------------------------------------------------------------


def test_uphill_front_amplitude_is_root():
    for d, h in [(1.07, 5.5), (1.2, 3.0), (0.9, 6.0)]:
        for root in ("upper", "middle"):
            try:
                a = th.uphill_front_amplitude(d, h, root)
            except ParameterError:
                continue
            assert growth_rate(h, d) + quadratic_coefficient(d) * a - 0.75 * a * a == pytest.approx(
                0.0, abs=1e-12
            )
    a3 = th.uphill_front_amplitude(1.07, 5.5)
    assert th.uphill_front_amplitude(1.07, 5.5, "middle") < a3
    with pytest.raises(ParameterError, match="no fluidized"):
        th.uphill_front_amplitude(1.0, 1.0)


def test_single_mode_front_solves_amplitude_equation():
    # on the line (cond0), A0 = A2(1 + tanh(√(3/8) A2 x)) solves A'' + λA + cA² − ¾A³ = 0
    h = 3.0
    d = th.transition_delta_single_mode(h)
    assert th.transition_thickness(d, "single-mode") == pytest.approx(h, rel=1e-12)
    a2 = th.uphill_front_amplitude(d, h, "middle")
    assert 2 * a2 == pytest.approx(th.uphill_front_amplitude(d, h), rel=1e-10)  # A3 = 2 A2
    x = np.linspace(-30, 30, 6001)
    A = th.single_mode_front_profile(x, d, h)
    dx = x[1] - x[0]
    res = (
        (A[2:] - 2 * A[1:-1] + A[:-2]) / dx**2
        + growth_rate(h, d) * A[1:-1]
        + quadratic_coefficient(d) * A[1:-1] ** 2
        - 0.75 * A[1:-1] ** 3
    )
    assert np.abs(res).max() < 1e-6  # O(dx²) of the finite-difference check


def test_transition_lines_agree_and_asymptote():
    # NOTES item 8: Eq. (hd) and Eq. (int6) agree within 1 % for δ ≳ 0.72; item 7: large-h
    # form h ≈ 1/(√2 ε) + ln(1/ε)/√2 + O(1)
    for d in (0.75, 0.9, 1.2, 1.6):
        iv = th.transition_thickness(d, "infinite-viscosity")
        sm = th.transition_thickness(d, "single-mode")
        assert abs(sm - iv) / iv < 0.01
    assert (
        abs(th.transition_thickness(0.65, "single-mode") - th.transition_thickness(0.65))
        / th.transition_thickness(0.65)
        > 0.02
    )
    rest = []
    for eps in (1e-1, 1e-2, 1e-3):
        h = th.transition_thickness(0.5 + eps)
        rest.append(h - (1 / (math.sqrt(2) * eps) + math.log(1 / eps) / math.sqrt(2)))
    assert abs(rest[2] - rest[1]) < abs(rest[1] - rest[0]) < 0.2  # converges to a constant
    with pytest.raises(ParameterError, match="delta"):
        th.transition_thickness(0.55, "single-mode")  # below HD_DELTA_MIN ≈ 0.5530
    with pytest.raises(ParameterError, match="method"):
        th.transition_thickness(1.0, "exact")
    with pytest.raises(ParameterError, match="delta"):
        th.transition_thickness(0.5001)  # outside the computable range: clear error


def test_velocity_gap_validity_range():
    r = th.velocity_gap_small_alpha(1e-4, 0.25, 2.0)
    assert r["validity_parameter"] == pytest.approx(0.04)
    # V0 solves V² − δ̃ d1 V + α d2 = 0 with a double root at the threshold
    dd = r["delta_threshold"] - r["delta_star"]
    assert r["V0"] ** 2 - dd * r["d1"] * r["V0"] + 1e-4 * r["d2"] == pytest.approx(0, abs=1e-14)
    with pytest.raises(ParameterError, match="sqrt"):
        th.velocity_gap_small_alpha(0.05, 0.25, 5.5)  # the paper's Fig. 9 case: 6.8 ≫ 1


# --- scenes and scripts ----------------------------------------------------------------------


def test_uphill_front_speed_converges_to_the_travelling_wave_at_first_order():
    # avalanche-1d's uphill speed: runs in a window moving with the front until the speed
    # has converged, at dx = 2, 1, 0.5 (dt ∝ dx). The exact reference is the travelling
    # front of the same continuum model (SciPy BVP, independent of the time stepper):
    # the errors of the first-order scheme must shrink at about first order (upwind fluxes; measured 0.0338,
    # 0.0207, 0.0114: ratios 1.6, 1.8) and the Richardson estimate from the three must
    # bound the error of the finest
    from pde_granular.analysis.fronts import refined
    from pde_granular.scenes.shallow_chute import _fold_run
    from pde_granular.theory.travelling_front import uphill_front

    V = uphill_front(0.05, 0.25, 1.07, 5.5).V
    speeds = []
    for dx in (2.0, 1.0, 0.5):
        r = _fold_run(
            dict(
                delta=1.07,
                h0=5.5,
                alpha=0.05,
                beta=0.25,
                dx=dx,
                dt=0.02 * dx,
                window=300.0,
                bump=1.0,
                width=5.0,
                level=0.1,
                t_max=3000.0,
                accel_tol=1e-6,
                scheme="first-order",
            )
        )
        assert r["outcome"] == "converged"
        speeds.append(r["speed"])
    err = [abs(s - V) for s in speeds]
    assert err[0] > err[1] > err[2]
    assert 1.4 < err[0] / err[1] < 2.6 and 1.4 < err[1] / err[2] < 2.6
    rich = refined(speeds)  # the measured order, floored and capped at the scheme's order 1
    assert err[2] <= rich["error"] <= 10 * err[2]


def test_moving_window_is_the_long_chute():
    # the fold runs shift the state downhill as the front climbs; cutting off the uniform
    # flowing layer at the bottom must not change the front: the same run in a 300-long
    # window and in a 1000-long one give the same speed (measured: equal to 1e-15)
    from pde_granular.scenes.shallow_chute import _fold_run

    kw = dict(
        delta=1.06,
        h0=5.5,
        alpha=0.05,
        beta=0.25,
        dx=1.0,
        dt=0.02,
        bump=1.0,
        width=5.0,
        level=0.1,
        t_max=1200.0,
        accel_tol=1e-9,
    )
    a = _fold_run(dict(kw, window=300.0))
    b = _fold_run(dict(kw, window=1000.0))
    assert a["t_stop"] == b["t_stop"] == 1200.0  # not decided: both ran to t_max
    assert a["speed"] == pytest.approx(b["speed"], abs=1e-9)


def test_front_below_the_fold_climbs_past_t400_and_collapses():
    # Fig. 9 parameters at dx = 1, first-order scheme (discrete fold δ ≈ 1.05238): 0.0004 below it the front
    # still climbs at t = 400 (a run of fixed length calls it uphill: the old scene's
    # bias) but it is passing the fold's ghost and collapses later; its slowest speed is
    # the fold speed of the BVP (0.3558) to the grid's error (measured 0.3607)
    from pde_granular.analysis.fronts import ghost_vertex
    from pde_granular.scenes.shallow_chute import _fold_run
    from pde_granular.theory.travelling_front import uphill_front_existence_limit

    r = _fold_run(
        dict(
            delta=1.052,
            h0=5.5,
            alpha=0.05,
            beta=0.25,
            dx=1.0,
            dt=0.02,
            window=300.0,
            bump=1.0,
            width=5.0,
            level=0.1,
            t_max=3000.0,
            accel_tol=1e-6,
            scheme="first-order",
        )
    )
    assert r["kind"] == "not-uphill" and r["t_stop"] > 400.0
    climbing_at_400 = [s for t, s, a in r["history"] if 350 <= t <= 400]
    assert climbing_at_400 and min(climbing_at_400) > 0.3
    V0 = uphill_front_existence_limit(0.05, 0.25, h0=5.5, seed=1.07)["V0"]
    assert ghost_vertex(r) == pytest.approx(V0, rel=0.03)
    up = _fold_run(
        dict(
            delta=1.053,
            h0=5.5,
            alpha=0.05,
            beta=0.25,
            dx=1.0,
            dt=0.02,
            window=300.0,
            bump=1.0,
            width=5.0,
            level=0.1,
            t_max=3000.0,
            accel_tol=1e-6,
            scheme="first-order",
        )
    )
    assert up["outcome"] == "converged" and up["speed"] > V0


def test_avalanche_2d_kinds_no_track_no_angle():
    # the 2D runs of avalanche-2d / opening-angle (α=0.015, β=0.25, h0=3, coarse grid):
    # a decaying perturbation is "none", a layer above the neutral curve (λ(h0,δ) > 0) is
    # "unstable-layer" (it fluidizes everywhere) — neither has a track, so ψ is NaN
    # (they used to be reported as "triangular" with ψ = NaN or ψ ≈ −107°); in between
    # the track is triangular with a finite ψ (34° here, 38° at 1200×600)
    from pde_granular.scenes.chute_avalanches_2d import _run_2d

    kinds = {}
    for delta in (1.11, 1.13, 1.28):
        q = dict(
            alpha=0.015,
            beta=0.25,
            delta=delta,
            h0=3.0,
            Lx=400.0,
            Ly=200.0,
            bump=1.0,
            bump_width=5.0,
            level=0.1,
            alpha_bar=0.0,
        )
        r = _run_2d(q, Nx=200, Ny=100, dt=0.15, t_end=250.0)
        kinds[delta] = (r["kind"], r["opening_angle_deg"])
    assert growth_rate(3.0, 1.28) > 0 > growth_rate(3.0, 1.13)
    assert kinds[1.11][0] == "none" and math.isnan(kinds[1.11][1])
    assert kinds[1.28][0] == "unstable-layer" and math.isnan(kinds[1.28][1])
    assert kinds[1.13][0] == "triangular" and 20.0 < kinds[1.13][1] < 60.0


def test_unknown_preset_is_rejected():
    from pde_granular.scenes import run_scene

    with pytest.raises(ParameterError, match="preset"):
        run_scene("avalanche-2d", {"preset": "sideways"}, quick=True)
    with pytest.raises(ParameterError, match="precision"):
        run_scene("avalanche-2d", {"precision": "half"}, quick=True)


def test_example_script_tiny(tmp_path):
    out = subprocess.run(
        [
            sys.executable,
            str(ROOT / "scripts" / "examples" / "shallow_chute.py"),
            "--tiny",
            "--outdir",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr
    assert (tmp_path / "example_shallow_chute.png").exists()


def test_track_width_is_subcell_exact():
    # a Gaussian valley h = 3 − exp(−y²/2s²) cut at 2.94 is 2 s √(2 ln(1/0.06)) wide:
    # counted in whole cells the width jumps in steps of 2·dy; interpolated it converges
    # at second order (the old cell count locked a 90° track at ψ = 90.0° on every grid)
    from pde_granular.analysis.opening_angle import track_width

    for s in (5.0, 7.3, 11.1):
        exact = 2 * s * math.sqrt(2 * math.log(1 / 0.06))
        err = []
        for dy in (1.0, 0.5):
            y = np.arange(-50.0, 50.0, dy) + dy / 2
            h = 3.0 - np.exp(-(y[None, :] ** 2) / (2 * s * s))
            err.append(abs(track_width(h, dy, 2.94)[0] - exact))
        assert err[0] < 0.01 * exact and err[1] < err[0] / 3
    assert track_width(np.full((1, 50), 3.0), 2.0, 2.94)[0] == 0.0
    assert track_width(np.full((1, 50), 2.0), 2.0, 2.94)[0] == pytest.approx(100.0)


def test_saturated_track_gives_no_angle_or_a_larger_domain():
    # δ=1.2, α=0.015 (inset of Fig. stab): the track opens at ≈ 90° and is ≈ 150 wide at
    # t = 250. On a 100-wide chute it meets its periodic images: no angle from that run
    # (NaN with the reason); the scene point enlarges the domain and measures ψ there
    from pde_granular.scenes.chute_avalanches_2d import _opening_angle_point, _run_2d

    q = dict(
        alpha=0.015,
        beta=0.25,
        delta=1.2,
        h0=3.0,
        Lx=400.0,
        Ly=100.0,
        bump=1.0,
        bump_width=5.0,
        level=0.1,
        alpha_bar=0.0,
    )
    r = _run_2d(q, Nx=200, Ny=50, dt=0.15, t_end=250.0)
    assert math.isnan(r["opening_angle_deg"]) and "periodic width" in r["opening_angle_reason"]
    pt = _opening_angle_point((q, 200, 50, 0.15, 250.0))
    assert pt["Ly"] == 200.0 and "enlarged" in pt["reason"]
    assert 80.0 < pt["psi"] < 100.0 and pt["error"] > 0.5  # a real error bar, not 0


@pytest.mark.parametrize(
    "scene_name,over,name",
    [
        ("avalanche-2d", dict(Nx=0), "Nx"),
        ("avalanche-2d", dict(Ny=3), "Ny"),
        ("avalanche-2d", dict(threads=0), "threads"),
        ("avalanche-2d", dict(dt=-1.0), "dt"),
        ("opening-angle", dict(Nx=10), "Nx"),
        ("opening-angle", dict(precision="half"), "precision"),
        ("avalanche-1d", dict(dx=0.0), "dx"),
        ("avalanche-1d", dict(x0=900.0), "x0"),
        ("avalanche-1d", dict(dt=0.5), "dt"),
        ("velocity-gap", dict(deltas=[0.4, 1.1]), "deltas"),
        ("velocity-gap", dict(delta_tol=0.0), "delta_tol"),
        ("velocity-gap", dict(t_end=100.0), "t_end"),
        ("chute-flux", dict(N=0), "N"),
        ("chute-flux", dict(J=-0.1), "J"),
        ("chute-flux", dict(sweep=True, J_min=0.5, J_max=0.4), "J_max"),
        ("transition-line", dict(h_tol=0.0), "h_tol"),
        ("transition-line", dict(decide="guess"), "decide"),
    ],
)
def test_bad_scene_parameters_are_rejected_before_work(scene_name, over, name):
    # each bad value is a ParameterError naming the parameter, raised before any run
    # (avalanche-2d with Nx=0 used to end in a ZeroDivisionError)
    import time

    from pde_granular.scenes import run_scene

    t0 = time.perf_counter()
    with pytest.raises(ParameterError, match=name):
        run_scene(scene_name, over, quick=True)
    assert time.perf_counter() - t0 < 5.0  # no simulation was started


def test_chute_flux_loading_chute_is_not_called_steady():
    """Before the first avalanche has left the chute (J=0.4: outflux starts at t≈430) the
    outflux is far below the influx: the scene must not report 'steady' flow."""
    from pde_granular.scenes import RunContext, run_scene

    res = run_scene("chute-flux", {"J": 0.4, "t_end": 300.0, "workers": 1}, RunContext())
    assert res["outflux_mean"] < 0.5 * 0.4
    assert res["regime"] == "undetermined" and res["regime_reason"]
    assert res["avalanche_period"] is None  # NaN → strict-JSON null: no period measured


def test_chute_flux_period_leaves_out_the_start_up():
    # J=0.4 (Fig. aval_fl), N=500: the onsets of the outflux come at intervals 220 (the
    # start-up), 151.5, then 154.0 … The quick scene used to average the first one in
    # (169.9). Reference: the period of the limit cycle, the last intervals of an
    # independent run three times as long; the scene's period at each resolution must
    # agree with it within the spread the classifier reports, and the start-up value
    # must lie far outside the error bar
    from pde_granular.scenes import run_scene
    from pde_granular.scenes.chute_flux import _flux_eq, _flux_run

    res = run_scene("chute-flux", {"workers": 1}, quick=True)
    assert res["regime"] == "avalanches"
    at_N = next(x for x in res["by_resolution"] if x["N"] == 500)
    p = dict(alpha=0.025, beta=3.15, delta=1.0, source=1e-6, sample_interval=0.5)
    grid = ShallowChutePDE.make_grid(L=500.0, N=500)
    _, tr, _, _ = _flux_run(p, 0.4, _flux_eq(p, 0.4).initial_state(grid, h0=3.0), 0.0, 4500.0, 0.1)
    limit_cycle = float(np.mean(np.diff(tr.onsets())[-5:]))
    assert abs(at_N["period"] - limit_cycle) <= at_N["period_spread"] + 0.5
    assert abs(169.9 - res["avalanche_period"]) > 3 * res["avalanche_period_error"]
    # the period converges in dx: with the second-order scheme N/2, N, 2N differ by less
    # than the error estimate of the finest (measured 148.9, 149.4, 149.6 ± 2.0); the estimate
    # covers the last change with the measured order's margin
    T = [x["period"] for x in res["by_resolution"]]
    assert abs(T[2] - T[1]) <= res["avalanche_period_error"]
    assert abs(T[0] - T[2]) < 0.02 * T[2]


def test_fed_chute_period_law_is_measured_to_enough_intervals():
    # chute-flux sweep, T0_law: each small J runs until 3 intervals after the start-up one
    # (a fixed t_end cannot measure T0 at small J). The result is the model's J^-2 law
    # (notes/chute-flux-period.md), not the paper's 1/J: measured exponent 2.07 at dx=1 both here
    # and with an independent standalone kernel (notes/chute-flux-period-readings.md); 1/J would
    # give a ratio T0(0.05)/T0(0.1) = 2, J^-2 gives 4 — the bound 3 separates them.
    from pde_granular.scenes import load_all
    from pde_granular.scenes.chute_flux import _period_law_point

    load_all()
    p = dict(
        alpha=0.025,
        beta=3.15,
        delta=1.0,
        L=500.0,
        h0=3.0,
        source=1e-6,
        sample_interval=0.5,
        T0_law_intervals=3,
        T0_law_t_max=30000.0,
    )
    T1, s1, n1, t1 = _period_law_point((p, 0.1, 500, 0.1))
    T2, s2, n2, t2 = _period_law_point((p, 0.05, 500, 0.1))
    assert n1 == n2 == 3 and t1 < 30000 and t2 < 30000  # stopped early, enough intervals
    assert s1 < 0.01 * T1 and s2 < 0.01 * T2  # a regular limit cycle at dx=1
    assert T2 / T1 > 3.0
