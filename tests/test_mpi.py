"""Distributed runs (pde_granular.distributed): the surface decomposition, the messages
when the MPI stack is missing, and ``mpiexec -n 2`` runs against the serial answer.

The mpiexec comparisons need the optional extra (``pip install ".[mpi]"``) and are
skipped with the missing parts named otherwise; they compile py-pde's MPI backend on
every rank (about a minute of wall time each), so they are marked slow (.ci/run runs this
file whole after installing the extra)."""

from __future__ import annotations

import os

import numpy as np
import pytest
from pde import ScalarField

from pde_granular import distributed
from pde_granular.distributed import (
    MPIUnavailable,
    missing_mpi_parts,
    require_mpi,
    run_with_mpiexec,
    solve_distributed,
    surface_decomposition,
)
from pde_granular.errors import ParameterError
from pde_granular.pdes.order_parameter import OrderParameterPDE
from pde_granular.pdes.shallow_chute import ShallowChutePDE

MISSING = missing_mpi_parts()
needs_mpi = pytest.mark.skipif(
    bool(MISSING), reason="MPI stack incomplete: missing " + ", ".join(MISSING)
)


def test_mpi_stack_complete_where_required():
    """With PDE_GRANULAR_REQUIRE_MPI=1 (set by .ci/run after installing the extra) a
    missing part fails here instead of skipping the mpiexec comparisons below."""
    if os.environ.get("PDE_GRANULAR_REQUIRE_MPI") != "1":
        pytest.skip("PDE_GRANULAR_REQUIRE_MPI is not set")
    assert not MISSING, "MPI stack incomplete: missing " + ", ".join(MISSING)


# -- decomposition -------------------------------------------------------------------------
def test_surface_decomposition_keeps_columns_whole():
    assert surface_decomposition((64, 16), 1) == [1, 1]
    assert surface_decomposition((64, 16), 2) == [2, 1]
    assert surface_decomposition((64, 16), 3) == [3, 1]
    # 3D: the cut with the smallest exchanged surface; the column axis is never split
    assert surface_decomposition((64, 64, 8), 4) == [2, 2, 1]
    assert surface_decomposition((256, 16, 8), 4) == [4, 1, 1]
    assert surface_decomposition((16, 256, 8), 4) == [1, 4, 1]
    assert surface_decomposition((64, 64, 8), 2) in ([2, 1, 1], [1, 2, 1])


@pytest.mark.parametrize(
    "shape, size, match",
    [((32,), 2, "horizontal axes"), ((3, 64), 2, "cannot split"), ((64, 16), 0, "size")],
)
def test_surface_decomposition_refuses(shape, size, match):
    with pytest.raises(ParameterError, match=match):
        surface_decomposition(shape, size)


# -- what is missing -----------------------------------------------------------------------
def test_missing_parts_are_named(monkeypatch):
    monkeypatch.setattr(distributed.importlib.util, "find_spec", lambda name: None)
    monkeypatch.setattr(distributed, "find_mpiexec", lambda: None)
    parts = distributed.missing_mpi_parts()
    assert len(parts) == 3
    with pytest.raises(MPIUnavailable) as err:
        require_mpi()
    msg = str(err.value)
    for name in ("mpi4py", "numba-mpi", "mpiexec", "[mpi]"):
        assert name in msg


def test_unverified_model_refused_before_any_work():
    eq = ShallowChutePDE(alpha=0.05)
    state = eq.initial_state(eq.make_grid())
    with pytest.raises(ParameterError, match="make_ghost_cell_setter"):
        solve_distributed(eq, state, 1.0, 0.01)


def test_decomposition_must_keep_last_axis(monkeypatch):
    monkeypatch.setattr(distributed, "require_mpi", lambda: None)
    eq = OrderParameterPDE(delta=0.5)
    grid = eq.make_grid(h=4.0, dz=0.5, width=8.0, dx=0.5, periodic=False)
    with pytest.raises(ParameterError, match="last"):
        solve_distributed(eq, ScalarField(grid, 0.5), 0.1, 0.05, decomposition=[1, 2])


# -- mpiexec -n 2 against the serial run -----------------------------------------------------
def _op_problem(periodic: bool):
    bc = {"x": "periodic", "y-": {"value": 1.0}, "y+": {"derivative": 0.0}} if periodic else "auto"
    eq = OrderParameterPDE(delta=0.5, bc=bc)
    grid = eq.make_grid(h=8.0, dz=0.5, width=32.0, dx=0.5, periodic=periodic)
    x, z = grid.cell_coords[..., 0], grid.cell_coords[..., 1]
    # a mode that crosses the cut at x = 16 (and, periodic, the wrap at x = 0 = 32)
    rho = 0.5 + 0.3 * np.sin(2 * np.pi * x / 32 + 0.7) * np.cos(np.pi * z / 16)
    return eq, ScalarField(grid, rho)


@pytest.mark.slow
@needs_mpi
@pytest.mark.parametrize("periodic", [False, True], ids=["neumann-x", "periodic-x"])
def test_order_parameter_2d_on_two_ranks_matches_serial(periodic):
    eq, state = _op_problem(periodic)
    dt, t_range = 0.05, 2.0
    # the serial reference: py-pde's Euler with the model's NumPy right-hand side (an
    # implementation independent of the compiled kernel and of the ghost exchange)
    serial = eq.solve(state, t_range=t_range, dt=dt, solver="euler", backend="numpy", tracker=None)
    par, info = run_with_mpiexec(eq, state, t_range, dt, n=2)
    assert info["ranks"] == 2
    assert info["decomposition"] == [2, 1]  # split over x, columns (z) whole
    assert info["steps"] == round(t_range / dt)
    assert np.max(np.abs(serial.data - state.data)) > 0.05  # the run did something
    np.testing.assert_allclose(par.data, serial.data, rtol=0, atol=1e-12)


@pytest.mark.slow
@needs_mpi
@pytest.mark.parametrize("ndim", [2, 3], ids=["x-xi", "x-y-xi"])
def test_free_surface_chute_on_two_ranks_matches_serial(ndim):
    """The full OP chute with a free surface split over x (columns along ξ whole):
    mpiexec -n 2 gives the serial answer (NumPy right-hand side) to round-off, with the
    h flux crossing the cut."""
    from pde_granular.pdes.free_surface_chute import FreeSurfaceChutePDE

    eq = FreeSurfaceChutePDE(delta0=1.07, beta=0.25, mu=0.4)
    grid = (
        eq.make_grid(L=32.0, nx=32, nz=6)
        if ndim == 2
        else eq.make_grid(L=32.0, nx=16, nz=4, W=8.0, ny=4, periodic_y=True)
    )
    # an avalanche seed on the cut at x = 16 between the two ranks
    state = eq.initial_state(
        grid, kind="static", h0=5.5, bump=0.5, bump_width=4.0, bump_position=16.0
    )
    dt = 0.5 * eq.stable_dt(grid)
    t_range = 40 * dt
    serial = eq.solve(state, t_range=t_range, dt=dt, solver="euler", backend="numpy", tracker=None)
    par, info = run_with_mpiexec(eq, state, t_range, dt, n=2)
    assert info["ranks"] == 2 and info["decomposition"][-1] == 1
    assert np.max(np.abs(serial.data - state.data)) > 1e-6  # the run did something
    np.testing.assert_allclose(par.data, serial.data, rtol=0, atol=1e-12)


@pytest.mark.slow
@needs_mpi
@pytest.mark.parametrize("model", ["order-parameter-2d", "free-surface-3d"])
def test_faces_larger_than_an_eager_message_do_not_deadlock(model):
    """A cut whose face is larger than MPICH's eager shared-memory message (8192 bytes)
    used to hang both ranks in py-pde's blocking send (pde_granular.numerics.halo): the
    ghost exchange must finish, and give the serial answer."""
    from pde_granular.pdes.free_surface_chute import FreeSurfaceChutePDE

    if model == "order-parameter-2d":
        eq = OrderParameterPDE(delta=0.5)
        # 8 columns of 1100 cells: the face of the cut is one column, 8800 bytes
        grid = eq.make_grid(h=550.0, dz=0.5, width=4.0, dx=0.5, periodic=False)
        x, z = grid.cell_coords[..., 0], grid.cell_coords[..., 1]
        state = ScalarField(grid, 0.5 + 0.3 * np.sin(2 * np.pi * x / 4 + 0.7) * np.cos(z / 50))
        dt = 0.05
        face = grid.shape[1]
    else:
        eq = FreeSurfaceChutePDE(delta0=1.07, beta=0.25, mu=0.4)
        # split in x (the smaller cut): the face is ny × nξ = 40 × 30 = 1200 doubles
        grid = eq.make_grid(L=48.0, nx=48, nz=30, W=40.0, ny=40, periodic_y=True)
        state = eq.initial_state(
            grid, kind="static", h0=5.5, bump=0.5, bump_width=4.0, bump_position=24.0
        )
        dt = 0.5 * eq.stable_dt(grid)
        face = grid.shape[1] * grid.shape[2]
    assert 8 * face > 8192  # larger than one eager message
    t_range = 10 * dt
    serial = eq.solve(state, t_range=t_range, dt=dt, solver="euler", backend="numpy", tracker=None)
    par, info = run_with_mpiexec(eq, state, t_range, dt, n=2, timeout=600)
    assert info["decomposition"][0] == 2 and info["decomposition"][-1] == 1
    assert np.max(np.abs(serial.data - state.data)) > 1e-6  # the run did something
    np.testing.assert_allclose(par.data, serial.data, rtol=0, atol=1e-12)
