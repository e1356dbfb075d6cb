"""The schemes of the shallow-chute A–h model: the first-order donor-cell / Euler scheme and
the second-order MUSCL (van Leer) / SSP-RK2 scheme (``ShallowChutePDE(scheme=...)``).

The order is measured against the exact speed of the travelling uphill front (SciPy BVP,
``pde_granular.theory.travelling_front``); mass conservation against its exact balance; the
compiled kernels against the NumPy reference and an independent NumPy transcription of the
first-order scheme; the boundary conditions, solver name and model interface directly.
"""

from __future__ import annotations

import numpy as np
import pytest

from pde_granular import ParameterError, ShallowChutePDE
from pde_granular.closures import growth_rate, quadratic_coefficient, slope_delta
from pde_granular.numerics.solvers import SOLVERS
from pde_granular.pdes import shallow_chute as sc
from pde_granular.theory.travelling_front import uphill_front

FIG8 = dict(alpha=0.025, beta=3.15)


def _rear_edge_speed(dx, scheme, L=400.0, xf=350.0, t1=120.0, t2=150.0):
    """Speed of the uphill rear edge (A = 0.1) of a front-triggered 1D avalanche (δ=0.8,
    h0=6, Fig. 8 parameters) between t1 and t2, dt = min(0.01, 0.4 dx²)."""
    eq = ShallowChutePDE(**FIG8, delta0=0.8, scheme=scheme, threads=1)
    grid = ShallowChutePDE.make_grid(L=L, N=int(round(L / dx)))
    x = grid.axes_coords[0]
    s = eq.initial_state(grid, "front", h0=6.0, front_position=xf)

    def edge(A):
        i = int(np.argmax(A > 0.1))
        return x[i - 1] + (0.1 - A[i - 1]) / (A[i] - A[i - 1]) * (x[i] - x[i - 1])

    dt = min(0.01, 0.4 * dx * dx)
    r1 = eq.solve(s, t_range=t1, dt=dt, solver="euler", tracker=None)
    r2 = eq.solve(r1, t_range=t2 - t1, dt=dt, solver="euler", tracker=None)
    return (edge(r1[0].data) - edge(r2[0].data)) / (t2 - t1)


def _random_state(eq, grid, seed=0):
    rng = np.random.default_rng(seed)
    s = eq.initial_state(grid, h0=3.0, A0=0.2, bump_amplitude=0.8, bump_width=3.0)
    s.data[0] += 0.2 * rng.random(grid.shape) - 0.1  # A of both signs
    s.data[1] += 0.3 * rng.random(grid.shape)
    return s


def _grid(dim, nx=40):
    if dim == 1:
        return ShallowChutePDE.make_grid(L=30.0, N=nx)
    return ShallowChutePDE.make_grid(L=60.0, N=2 * nx, Ly=12.0, Ny=16)


# --- order ----------------------------------------------------------------------------------


def test_front_speed_order_against_the_travelling_front():
    # measured: second order 7.4e-3, 8.5e-4, 1.8e-4 at dx = 1, 0.5, 0.25 (orders 3.1, 2.2);
    # first order 2× per halving (order ≈ 1)
    V = uphill_front(**FIG8, delta0=0.8, h0=6.0).V
    e2 = [abs(_rear_edge_speed(dx, "second-order") - V) / V for dx in (1.0, 0.5, 0.25)]
    orders = np.log2(np.array(e2[:-1]) / np.array(e2[1:]))
    assert (orders >= 1.8).all(), (e2, orders)
    assert e2[-1] < 1e-3
    e1 = [abs(_rear_edge_speed(dx, "first-order") - V) / V for dx in (1.0, 0.5)]
    assert 0.7 < np.log2(e1[0] / e1[1]) < 1.4
    assert e2[1] < 0.1 * e1[1]


# --- conservation -----------------------------------------------------------------------------


@pytest.mark.parametrize("dim,threads", [(1, 1), (2, 1), (2, 2)])
def test_second_order_conserves_mass_in_a_closed_chute(dim, threads):
    eq = ShallowChutePDE(
        alpha=0.15,
        beta=0.25,
        delta0=1.2,
        alpha_bar=0.2,
        outflow=False,
        scheme="second-order",
        threads=threads,
    )
    grid = _grid(dim)
    s = _random_state(eq, grid, seed=1)
    final = eq.solve(s, t_range=2.0, dt=0.01, solver="euler", tracker=None)
    assert np.abs(final.data[1] - s.data[1]).max() > 1e-3  # material moved
    assert abs(eq.mass(final) - eq.mass(s)) / eq.mass(s) < 1e-13


def test_second_order_mass_balance_with_influx_and_outflow():
    eq = ShallowChutePDE(alpha=0.15, delta0=1.2, influx=0.3, scheme="second-order")
    grid = _grid(1)
    s = _random_state(eq, grid, seed=2)
    s.data[0] = np.abs(s.data[0])
    rates = eq.evolution_rate(s)
    out = eq.outflux(s)
    assert rates[1].integral == pytest.approx(0.3 - out, abs=1e-12)


# --- NumPy against compiled -----------------------------------------------------------------


def _heun(eq, s, dt, n):
    b = s.copy()
    for _ in range(n):
        u1 = b.copy()
        u1.data += dt * eq.evolution_rate(b).data
        b.data[...] = 0.5 * b.data + 0.5 * (u1.data + dt * eq.evolution_rate(u1).data)
    return b


@pytest.mark.parametrize("dim,threads", [(1, 1), (2, 1), (2, 2)])
@pytest.mark.parametrize(
    "kw",
    [
        dict(alpha=0.05, alpha_bar=0.3, influx=0.2),
        dict(alpha=0.15, delta0=1.2, outflow=False, source=1e-6),
    ],
)
def test_second_order_numpy_and_compiled_agree(dim, threads, kw):
    eq = ShallowChutePDE(**kw, scheme="second-order", threads=threads)
    grid = _grid(dim)
    s = _random_state(eq, grid, seed=3)
    np.testing.assert_allclose(
        eq.make_evolution_rate(s)(s.data, 0.0), eq.evolution_rate(s).data, rtol=0, atol=1e-13
    )
    a = s.copy()
    eq.make_fused_euler_steps(a, 0.01)(a.data, 30)
    np.testing.assert_allclose(a.data, _heun(eq, s, 0.01, 30).data, rtol=0, atol=1e-12)


def test_second_order_threaded_step_equals_serial_bit_for_bit():
    kw = dict(alpha=0.15, delta0=1.2, alpha_bar=0.2, influx=0.1, scheme="second-order")
    grid = ShallowChutePDE.make_grid(L=120.0, N=240, Ly=12.0, Ny=16)
    s = _random_state(ShallowChutePDE(**kw), grid, seed=4)
    res = []
    for threads in (1, 2, 3):
        a = s.copy()
        ShallowChutePDE(**kw, threads=threads).make_fused_euler_steps(a, 0.01)(a.data, 37)
        res.append(a.data)
    assert np.array_equal(res[0], res[1]) and np.array_equal(res[0], res[2])


# --- the first-order path ----------------------------------------------------------------------


def _first_order_rate(eq, A, h, dx):
    """Independent NumPy transcription of the first-order (donor-cell) 1D scheme."""
    Ag = np.concatenate([A[:1], A, A[-1:]])
    hg = np.concatenate([h[:1], h, h[-1:]])
    delta = slope_delta(eq.delta0, eq.beta, (hg[2:] - hg[:-2]) / (2 * dx))
    lap = (Ag[2:] - 2 * A + Ag[:-2]) / dx**2
    u = eq.alpha_bar * h**2 * A
    adv = u * np.where(u >= 0, A - Ag[:-2], Ag[2:] - A) / dx
    rA = growth_rate(h, delta) * A + lap + quadratic_coefficient(delta) * A**2
    rA = rA - 0.75 * A**3 - adv + eq.source
    q = eq.alpha * h**3 * A
    F = np.empty(len(A) + 1)
    F[0] = eq.influx
    F[1:-1] = np.where(A[:-1] + A[1:] >= 0, q[:-1], q[1:])
    F[-1] = (q[-1] if A[-1] > 0 else 0.0) if eq.outflow else 0.0
    return rA, -(F[1:] - F[:-1]) / dx


def test_first_order_path_is_the_donor_cell_euler_scheme():
    assert sc.DEFAULT_SCHEME == "second-order"
    assert ShallowChutePDE(alpha=0.05).scheme == sc.DEFAULT_SCHEME
    eq = ShallowChutePDE(alpha=0.05, alpha_bar=0.3, influx=0.2, source=1e-6, scheme="first-order")
    grid = _grid(1)
    s = _random_state(eq, grid, seed=5)
    A, h = s.data[0].copy(), s.data[1].copy()
    for _ in range(50):
        rA, rh = _first_order_rate(eq, A, h, grid.discretization[0])
        A, h = A + 0.01 * rA, h + 0.01 * rh
    a = s.copy()
    eq.make_fused_euler_steps(a, 0.01)(a.data, 50)
    np.testing.assert_allclose(a.data[0], A, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.data[1], h, rtol=0, atol=1e-12)


def test_named_solver_is_the_fused_step():
    assert SOLVERS["chute-fused-euler"][0] == "explicit-fixed"
    for scheme in ("first-order", "second-order"):
        eq = ShallowChutePDE(alpha=0.05, scheme=scheme)
        s = _random_state(eq, _grid(1), seed=6)
        a = eq.solve(s, t_range=0.5, dt=0.01, solver="euler", tracker=None)
        b = eq.solve(s, t_range=0.5, dt=0.01, solver="chute-fused-euler", tracker=None)
        assert np.array_equal(a.data, b.data)
    with pytest.raises(ParameterError, match="dt=0.5"):  # limit dx²/2 = 0.28
        eq.solve(s, t_range=1.0, dt=0.5, solver="chute-fused-euler")


# --- boundary conditions and the model interface -------------------------------------------


def test_bc_says_what_is_applied():
    eq = ShallowChutePDE(alpha=0.05, influx=0.4)
    assert eq.bc["h"]["x-"] == {"face_flux": 0.4}
    assert eq.bc["h"]["x+"] == "free_outflow"
    assert eq.bc["A"]["x-"] == {"derivative": 0.0}
    closed = ShallowChutePDE(alpha=0.05, outflow=False)
    assert closed.bc["h"]["x+"] == {"face_flux": 0.0}
    for grid in (_grid(1), _grid(2)):
        hb = eq.boundary_conditions(grid)["h"][0]
        assert isinstance(hb.low, sc.ChuteFaceFluxBC) and hb.low.flux == 0.4
        assert isinstance(hb.high, sc.ChuteOutflowBC)
        assert isinstance(closed.boundary_conditions(grid)["h"][0].high, sc.ChuteFaceFluxBC)
    # the h ghost cells the BC classes write are the zero-gradient ones of the kernels
    s = _random_state(eq, _grid(1), seed=7)
    f = s[1].copy()
    f.set_ghost_cells(eq.boundary_conditions(s.grid)["h"])
    assert f._data_full[0] == f.data[0] and f._data_full[-1] == f.data[-1]


def test_model_interface():
    eq = ShallowChutePDE(alpha=0.05)
    grid = eq.make_grid()
    assert grid.shape == (400,) and grid.discretization[0] == 0.5
    with pytest.raises(TypeError):
        ShallowChutePDE.make_grid(100.0, 200)  # keyword-only
    assert eq.initial_kinds[0] == "uniform"
    assert np.all(eq.initial_state(grid).data[1] == 5.5)
    assert eq.initial_state(grid, "front").data[0].max() > 0.9
    assert eq.initial_state(grid, "bump").data[0].max() > 0.9
    with pytest.raises(ParameterError, match="kind"):
        eq.initial_state(grid, 3.0)
    with pytest.raises(ParameterError, match="scheme"):
        ShallowChutePDE(alpha=0.05, scheme="third-order")
    assert eq.stable_dt(grid) == pytest.approx(0.125)
    with pytest.raises(ParameterError, match="stability"):
        eq.check_dt(0.2, grid)
    assert "alpha" in (ShallowChutePDE.__doc__ or "") and "scheme" in ShallowChutePDE.__doc__
    assert ShallowChutePDE.from_spec(
        ShallowChutePDE(alpha=0.05, scheme="second-order").spec()
    ).scheme == ("second-order")


@pytest.mark.parametrize("dim", [1, 2])
@pytest.mark.parametrize("scheme", ["first-order", "second-order"])
def test_jacobian_sparsity_covers_the_jacobian(dim, scheme):
    eq = ShallowChutePDE(alpha=0.15, delta0=1.2, alpha_bar=0.3, influx=0.1, scheme=scheme)
    grid = _grid(dim, nx=10) if dim == 1 else ShallowChutePDE.make_grid(L=10, N=8, Ly=5, Ny=5)
    s = _random_state(eq, grid, seed=8)
    pattern = eq.jacobian_sparsity(s).toarray() != 0
    rate = eq.make_evolution_rate(s)
    y0 = s.data.copy()
    r0 = rate(y0, 0.0).ravel()
    n = y0.size
    assert pattern.shape == (n, n)
    for k in range(n):
        y = y0.copy().ravel()
        y[k] += 1e-6
        col = rate(y.reshape(y0.shape), 0.0).ravel() - r0
        assert not np.any((col != 0) & ~pattern[:, k]), k
