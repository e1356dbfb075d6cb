"""The one model interface (pde_granular/pdes/base.py), checked for every model.

Each check is against something independent of the model's own bookkeeping: the
stability limit refuses an unstable step, the Jacobian pattern covers the nonzeros of a
finite-difference Jacobian of ``evolution_rate``, the compiled right-hand side equals the
NumPy one, a model rebuilt from its spec computes the same rate, ``eq.bc`` is read by
py-pde, and the docstring that ``help()`` shows first is the model's own.
"""

from __future__ import annotations

import inspect
import math
import warnings

import numpy as np
import pytest

from pde_granular.errors import ParameterError
from pde_granular.pdes.base import GranularPDE

# model -> (constructor arguments, a small grid for the Jacobian and compiled-rhs checks)
MODELS = {
    "OrderParameterPDE": ({"delta": 0.8}, {"h": 4.0, "dz": 0.5}),
    "VerticalShearPDE": ({}, {"dz": 5.0}),
    "ShallowChutePDE": ({"alpha": 0.05}, {"L": 20.0, "N": 16}),
    "DeepLayerPDE": ({}, {"L": 20.0, "dx": 1.0}),
    "RotatingDrumPDE": ({}, {"dx": 10.0}),
    "CouettePDE": ({"W": 2.0}, {"L": 8.0, "dz": 0.5}),
    "CouetteLogPDE": ({"W": 2.0}, {"L": 8.0, "dz": 0.5}),
    "FreeSurfaceChutePDE": ({}, {"L": 20.0, "nx": 6, "nz": 4}),
}

# cases where a model does not meet the interface yet: (model, check) -> reason.
# strict: the test fails as soon as the model meets it, so the entry is removed then.
NOT_YET: dict[tuple[str, str], str] = {}


def _model(name):
    from pde_granular import pdes

    kwargs, small = MODELS[name]
    return getattr(pdes, name)(**kwargs), small


def _case(name, check):
    reason = NOT_YET.get((name, check))
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(name, id=name, marks=marks)


def _cases(check):
    return [_case(name, check) for name in MODELS]


def _state_values(state):
    return np.array(state.data, dtype=float, copy=True).ravel()


def _rate_vector(eq, state, values):
    probe = state.copy()
    probe.data[...] = values.reshape(state.data.shape)
    return np.asarray(eq.evolution_rate(probe, 0.0).data, dtype=float).ravel()


def _smooth_state(eq, grid):
    """The default initial state with a smooth perturbation (so that no derivative of
    the rate vanishes by symmetry)."""
    state = eq.initial_state(grid)
    x = np.linspace(0.1, 0.9, state.data.size).reshape(state.data.shape)
    data = np.asarray(state.data, float)
    state.data[...] = data + 1e-3 * (1 + np.abs(data)) * np.sin(7 * x)
    return state


@pytest.mark.parametrize("name", _cases("grid_and_states"))
def test_default_grid_and_every_initial_kind(name):
    eq, _ = _model(name)
    assert eq.initial_kinds, "initial_kinds lists at least the default kind"
    grid = eq.make_grid()  # every argument has a default
    for kind in eq.initial_kinds:
        state = eq.initial_state(grid, kind)
        assert state.grid == grid
        assert np.all(np.isfinite(state.data)), kind
        assert eq.check_state(state) is None, kind
    default = eq.initial_state(grid)
    np.testing.assert_array_equal(default.data, eq.initial_state(grid, eq.initial_kinds[0]).data)
    fields = list(default) if hasattr(default, "fields") else [default]
    assert len(fields) == len(eq.field_names)


@pytest.mark.parametrize("name", _cases("check_dt"))
def test_stable_dt_and_check_dt(name):
    eq, _ = _model(name)
    grid = eq.make_grid()
    lim = eq.stable_dt(grid)
    assert lim > 0
    if math.isfinite(lim):
        assert eq.check_dt(0.5 * lim, grid) == pytest.approx(0.5 * lim)
        with pytest.raises(ParameterError, match="dt"):
            eq.check_dt(10 * lim, grid, solver="euler")
    with pytest.raises(ParameterError, match="dt"):
        eq.check_dt(-1.0, grid)


@pytest.mark.parametrize("name", _cases("jacobian_sparsity"))
def test_jacobian_sparsity_covers_a_finite_difference_jacobian(name):
    eq, small = _model(name)
    state = _smooth_state(eq, eq.make_grid(**small))
    pattern = eq.jacobian_sparsity(state)
    n = state.data.size
    if pattern is None:
        return  # dense: nothing to cover
    assert pattern.shape == (n, n)
    claimed = np.asarray(pattern.todense() if hasattr(pattern, "todense") else pattern) != 0
    values = _state_values(state)
    base = _rate_vector(eq, state, values)
    missing = []
    for j in range(n):
        h = 1e-6 * max(1.0, abs(values[j]))
        shifted = values.copy()
        shifted[j] += h
        column = (_rate_vector(eq, state, shifted) - base) / h
        scale = 1e-6 * max(1.0, float(np.max(np.abs(column))))
        rows = np.flatnonzero(np.abs(column) > scale)
        missing.extend((int(i), j) for i in rows if not claimed[i, j])
    assert not missing, f"{len(missing)} nonzeros outside the pattern, e.g. {missing[:5]}"


@pytest.mark.parametrize("name", _cases("spec"))
def test_spec_round_trip(name):
    import json

    eq, small = _model(name)
    spec = eq.spec()
    spec = json.loads(json.dumps(spec))  # JSON-serialisable, as stored with every run
    back = GranularPDE.from_spec(spec)
    assert type(back) is type(eq)
    assert back.spec() == spec
    state = _smooth_state(eq, eq.make_grid(**small))
    np.testing.assert_array_equal(
        back.evolution_rate(state, 0.0).data, eq.evolution_rate(state, 0.0).data
    )


@pytest.mark.parametrize("name", _cases("bc"))
def test_bc_is_what_py_pde_understands(name):
    """eq.bc in py-pde's vocabulary (one set for the state, or one per field name), the
    package's custom BC names and classes included: py-pde turns it into boundary
    conditions on the model's grid."""
    eq, _ = _model(name)
    grid = eq.make_grid()
    bc = eq.bc
    per_field = isinstance(bc, dict) and bc and set(bc) <= set(eq.field_names)
    for field_bc in bc.values() if per_field else [bc]:
        if isinstance(field_bc, dict):  # axes the grid does not have (y on a 1D grid)
            field_bc = {
                k: v
                for k, v in field_bc.items()
                if not (len(k.rstrip("+-")) == 1 and k.rstrip("+-") not in grid.axes)
            }
        if _is_custom_bc(field_bc):
            continue
        grid.get_boundary_conditions(field_bc)


def _is_custom_bc(value) -> bool:
    from pde.grids.boundaries.local import BCBase

    return isinstance(value, BCBase) and type(value).__module__.startswith("pde_granular")


@pytest.mark.slow  # compiles every model (each model's own tests compare them too)
@pytest.mark.parametrize("name", _cases("compiled_rhs"))
def test_compiled_rhs_equals_evolution_rate(name):
    eq, small = _model(name)
    state = _smooth_state(eq, eq.make_grid(**small))
    expected = np.asarray(eq.evolution_rate(state.copy(), 0.0).data)
    rhs = eq.make_pde_rhs(state, backend="numba")
    got = np.asarray(rhs(state.data, 0.0))
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-10 * scale)


@pytest.mark.parametrize("name", _cases("docstring"))
def test_help_shows_the_models_own_parameters(name):
    eq, _ = _model(name)
    cls = type(eq)
    assert "__doc__" in vars(cls) and cls.__doc__, "an explicit class docstring"
    doc = (inspect.getdoc(cls) or "") + "\n" + (inspect.getdoc(cls.__init__) or "")
    params = [
        p.name
        for p in inspect.signature(cls.__init__).parameters.values()
        if p.name != "self" and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
    ]
    missing = [p for p in params if p not in doc]
    assert not missing, f"constructor arguments not documented: {missing}"
    if "rng" not in params:
        assert "rng" not in doc, "py-pde's inherited text about `rng`"


def _solver_cases():
    from pde_granular.numerics.solvers import SOLVERS

    return list(SOLVERS)


# the model each solver name is run on (OrderParameterPDE unless it needs another)
_SOLVER_MODEL = {"deep-layer-euler": "DeepLayerPDE"}
_COMPILED = (
    "euler",
    "chute-fused-euler",
    "deep-layer-euler",
    "fused-runge-kutta",
    "scipy-kernel",
)


@pytest.mark.parametrize("solver", _solver_cases())
def test_every_solver_name_runs_through_eq_solve(solver):
    """``eq.solve(state, t_range, dt=..., solver=NAME)`` for every name of SOLVERS, on a
    model that supports it, ends near an independent reference: SciPy's solve_ivp (tight
    tolerances) on the model's NumPy right-hand side."""
    from scipy.integrate import solve_ivp

    eq, small = _model(_SOLVER_MODEL.get(solver, "OrderParameterPDE"))
    state = _smooth_state(eq, eq.make_grid(**small))
    t_end, dt = 0.5, 0.2 * min(eq.stable_dt(state.grid), 0.05)
    ref = solve_ivp(
        lambda t, y: _rate_vector(eq, state, y),
        (0.0, t_end),
        _state_values(state),
        method="LSODA",
        rtol=1e-10,
        atol=1e-12,
    ).y[:, -1]
    # py-pde's own steppers on the NumPy backend (nothing to compile); the package's
    # solvers and the re-routed "euler" run their cached compiled kernels
    backend = "auto" if solver in _COMPILED else "numpy"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "explicit" is deprecated in py-pde
        out, info = eq.solve(
            state.copy(),
            t_end,
            dt=dt,
            solver=solver,
            tracker=None,
            backend=backend,
            ret_info=True,
        )
    if solver == "euler":  # the OP model's fused path (fused_solver) takes it
        assert info["solver"]["class"] == "FusedEulerSolver"
    got = _state_values(out)
    scale = max(1.0, float(np.max(np.abs(ref))))
    # first-order steppers at this dt are within ~dt·|ρ_tt|·t_end of the reference
    np.testing.assert_allclose(got, ref, rtol=0, atol=2e-3 * scale)
