"""Steady-state problems of the package's models (one small adapter per model).

Each builder returns a :class:`~.problem.SteadyProblem` whose residual is the model's
own evolution rate on the flat state vector, with the model's sparsity pattern or
analytic Jacobian:

* :func:`chute_problem` — the stationary order-parameter chute layer (Eq. op-eq1 with δ
  fixed) with the thickness h as parameter. A continuation in h needs a fixed grid, so
  z = hξ on ξ ∈ [−1, 0]: F(ρ; h) = ρ_ξξ/h² + ρ(1−ρ)(ρ−δ) with the model's boundary
  conditions (ρ = 1 at the bottom, ρ_ξ = 0 at the surface), its Laplacian (py-pde) and
  its reaction term (:func:`~pde_granular.closures.op_reaction`). On the grid of n cells
  this is exactly :meth:`OrderParameterPDE.evolution_rate` on −h < z < 0 with n cells.
* :func:`couette_problem` — :class:`~pde_granular.pdes.couette.CouettePDE` in its reduced
  form y = [u_0 … u_{n−1}, S] (u = 1 − ρ) with its exact reduced Jacobian; parameter W.
* :func:`drum_problem` — :class:`~pde_granular.pdes.rotating_drum.RotatingDrumPDE`, state
  [z0, δ] (2n values), compiled kernels of ``make_evolution_rate``; parameter Ω.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError, check_positive
from .problem import SteadyProblem

__all__ = [
    "model_grid",
    "model_initial_state",
    "model_sparsity",
    "brusselator_problem",
    "chute_flux",
    "chute_problem",
    "chute_surface_value",
    "couette_log_problem",
    "couette_problem",
    "drum_problem",
]


# ------------------------------------------------------------------ the model interface
# The models' interface (pdes/base.py): keyword-only ``make_grid(**resolution)``,
# ``initial_state(grid, kind=...)``, ``jacobian_sparsity(state)``. These three helpers
# call it, and accept the earlier spellings (positional ``make_grid``,
# ``make_initial_state``, ``jac_sparsity(state)``, ``jacobian_sparsity(grid)``) as well.
def model_grid(model, **resolution):
    """``model.make_grid(**resolution)`` (the one model interface, ``pdes/base.py``)."""
    return model.make_grid(**resolution)


def model_initial_state(model, grid, kind: str | None = None, **options):
    """``model.initial_state(grid, kind=kind, **options)`` (the model's default kind if
    `kind` is None)."""
    args = dict(options) if kind is None else dict(options, kind=kind)
    return model.initial_state(grid, **args)


def model_sparsity(model, state):
    """Sparsity pattern of the model's Jacobian on the flat state
    (``model.jacobian_sparsity(state)``); None if the model gives none."""
    return model.jacobian_sparsity(state)


# ------------------------------------------------------------------ order parameter chute
def chute_surface_value(rho) -> float:
    """ρ(0) from the two cells below the ρ_ξ = 0 surface, (9ρ_N − ρ_{N−1})/8 (second
    order, as the stationary-flow scene)."""
    return float((9.0 * rho[-1] - rho[-2]) / 8.0)


def chute_flux(rho, h) -> float:
    """J/μ = ∫_{−h}^0 z²(1−ρ) dz, Eq. (j), midpoint rule on z = hξ."""
    n = rho.size
    xi = -1.0 + (np.arange(n) + 0.5) / n
    return float(h**3 * np.sum(xi**2 * (1.0 - rho)) / n)


def chute_problem(delta: float, n: int) -> SteadyProblem:
    """F(ρ; h) of the stationary chute layer on n cells in ξ = z/h ∈ [−1, 0].

    Evaluated with the model's compiled stencil (``order_parameter._rhs_1d``, cached
    per machine) at spacing dz = h/n, with the ghost cells of its default boundary
    conditions: ρ = 1 on the bottom face (ghost 2 − ρ_0), ρ_z = 0 on the surface face
    (ghost ρ_{n−1}). Equal to ``OrderParameterPDE(delta).evolution_rate`` on the grid
    −h < z < 0 of n cells (tested), without building a grid (and compiling py-pde's
    operators) for every h.
    """
    from ..pdes.order_parameter import OrderParameterPDE, _rhs_1d

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 4:
        raise ParameterError(f"n={n!r} must be an integer >= 4")
    n = int(n)
    eq = OrderParameterPDE(delta=delta)
    import pde

    grid = pde.CartesianGrid([[-1.0, 0.0]], n)
    d = float(delta)
    dfield = np.full(n, d)
    v = np.zeros((1, 1))

    def F(u, h):
        if not h > 0:
            return np.full(u.shape, np.nan)
        full = np.empty(n + 2)
        full[1:-1] = u
        full[0] = 2.0 - u[0]
        full[-1] = u[-1]
        return _rhs_1d(full, dfield, v, False, h / n, np.empty(n))

    return SteadyProblem(
        residual=F,
        n=n,
        sparsity=model_sparsity(eq, pde.ScalarField(grid, 1.0)),
        param_name="h",
        param_scale=1.0,
        norm=lambda u: float(np.sqrt(np.mean((1.0 - u) ** 2))),
        observables={
            "rho_surface": lambda u, h: chute_surface_value(u),
            "flux_over_mu": lambda u, h: chute_flux(u, h),
        },
        description=f"stationary OP chute layer, delta={d:g}, n={n} cells in z/h",
    )


# ------------------------------------------------------------------ Couette
def couette_problem(
    S0: float = 0.1, Gamma: float = 0.01, L: float = 40.0, dz: float = 0.25, eta: float = 0.0
):
    """(problem, grid, factory): the reduced Couette system y = [u, S] with parameter W.

    The residual at W is ``CouettePDE(W, ...).make_reduced_rhs`` (its cached kernels),
    the Jacobian its ``make_reduced_jacobian`` (exact; independent of W).
    """
    from ..pdes.couette import CouettePDE

    base = CouettePDE(W=1.0, S0=S0, Gamma=Gamma, eta=eta)
    grid = model_grid(base, L=L, dz=dz)
    state = model_initial_state(base, grid)
    n = grid.shape[0]
    dzz = float(grid.discretization[0])

    @lru_cache(maxsize=64)
    def rhs_at(W):
        return CouettePDE(W=W, S0=S0, Gamma=Gamma, eta=eta).make_reduced_rhs(state)

    jac = base.make_reduced_jacobian(state)

    def F(y, W):
        if W < 0:
            return np.full(y.shape, np.nan)
        return rhs_at(float(W))(0.0, y)

    pb = SteadyProblem(
        residual=F,
        n=n + 1,
        sparsity=jac(0.0, np.ones(n + 1)) != 0,
        jacobian=lambda y, W: jac(0.0, y),
        param_name="W",
        param_scale=1.0,
        norm=lambda y: float(y[n]),
        observables={
            "S": lambda y, W: float(y[n]),
            "V0": lambda y, W: float(y[n] * np.sum(y[:n]) * dzz),
            "deficit": lambda y, W: float(np.sum(y[:n]) * dzz),
        },
        dFdp=lambda y, W: np.concatenate([np.zeros(n), [Gamma]]),
        description=f"Couette sliding state, S0={S0:g}, Gamma={Gamma:g}, L={L:g}, dz={dzz:g}",
    )

    def start(W):
        eq = CouettePDE(W=W, S0=S0, Gamma=Gamma, eta=eta)
        return eq.compress(model_initial_state(eq, grid, kind="stationary").data)

    return pb, grid, start


def couette_log_problem(
    S0: float = 0.1, Gamma: float = 0.01, L: float = 40.0, dz: float = 0.25, eta: float = 0.0
):
    """(problem, grid, to_log): the same discrete Couette model in w = ln u
    (:class:`~pde_granular.pdes.couette.CouetteLogPDE`), state y = [w, S], parameter W, with its
    exact reduced Jacobian. For periodic orbits: in the stick phase u is exponentially
    small, and the shooting flow (and its variational equations) is integrated with
    absolute tolerances on w = ln u, i.e. relative ones on u. Steady states, eigenvalues
    (similar matrices, diag(1/u)) and Floquet multipliers (a change of variables) equal
    those of :func:`couette_problem`. ``to_log(y_u)`` maps a u-form state to this form."""
    from ..pdes.couette import CouetteLogPDE

    base = CouetteLogPDE(W=1.0, S0=S0, Gamma=Gamma, eta=eta)
    grid = model_grid(base, L=L, dz=dz)
    n = grid.shape[0]
    state = base.make_state(grid, [np.full(n, -1.0)], {"S": 0.7})
    dzz = float(grid.discretization[0])

    @lru_cache(maxsize=64)
    def rhs_at(W):
        return CouetteLogPDE(W=W, S0=S0, Gamma=Gamma, eta=eta).make_reduced_rhs(state)

    jac = base.make_reduced_jacobian(state)

    def F(y, W):
        if W < 0:
            return np.full(y.shape, np.nan)
        return rhs_at(float(W))(0.0, y)

    def V0(y, W):
        return float(y[n] * np.sum(np.exp(np.minimum(y[:n], 700.0))) * dzz)

    pb = SteadyProblem(
        residual=F,
        n=n + 1,
        sparsity=jac(0.0, np.full(n + 1, -1.0)) != 0,
        jacobian=lambda y, W: jac(0.0, y),
        param_name="W",
        param_scale=1.0,
        norm=lambda y: float(y[n]),
        observables={"S": lambda y, W: float(y[n]), "V0": V0},
        dFdp=lambda y, W: np.concatenate([np.zeros(n), [Gamma]]),
        description=f"Couette (w = ln(1-rho) form), S0={S0:g}, Gamma={Gamma:g}, L={L:g}, "
        f"dz={dzz:g}",
    )

    def to_log(y):
        y = np.asarray(y, float)
        if np.any(y[:n] <= 0):
            raise ParameterError("the log form needs 1 - rho > 0 in every cell")
        return np.concatenate([np.log(y[:n]), y[n:]])

    return pb, grid, to_log


# ------------------------------------------------------------------ rotating drum
def drum_problem(
    s0: float = 100.0,
    mu: float = 0.2,
    beta: float = 3.15,
    zeta0: float = 0.2,
    dx: float = 1.0,
    regularization: str = "walls",
    convection: str = "G1",
):
    """(problem, grid, start): the drum's steady state [z0, δ] with parameter Ω."""
    from ..pdes.rotating_drum import RotatingDrumPDE
    from ..theory.drum import steady_delta, steady_drum_profile

    kw = dict(
        mu=mu, beta=beta, s0=s0, zeta0=zeta0, regularization=regularization, convection=convection
    )
    base = RotatingDrumPDE(omega=0.01, **kw)
    grid = model_grid(base, dx=dx)
    state = model_initial_state(base, grid)
    n = grid.shape[0]
    shape = (2, n)

    @lru_cache(maxsize=64)
    def rhs_at(omega):
        return RotatingDrumPDE(omega=omega, **kw).make_evolution_rate(state)

    def F(y, omega):
        if not 0 < omega < 1:
            return np.full(y.shape, np.nan)
        return rhs_at(float(omega))(y.reshape(shape), 0.0).ravel()

    T = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n))
    I = sp.identity(n)
    pattern = sp.bmat([[T, I], [T, I]]).tocsc()
    s = grid.axes_coords[0]
    dxx = float(grid.discretization[0])
    pb = SteadyProblem(
        residual=F,
        n=2 * n,
        sparsity=pattern,
        param_name="omega",
        param_scale=0.01,
        norm=lambda y: float(np.sqrt(np.mean(y[:n] ** 2))),
        observables={
            "z0_center": lambda y, om: float(np.interp(0.0, s, y[:n])),
            "z0_max": lambda y, om: float(np.max(y[:n])),
            "delta_center": lambda y, om: float(np.interp(0.0, s, y[n:])),
        },
        description=f"rotating drum steady flow, s0={s0:g}, mu={mu:g}, beta={beta:g}, "
        f"zeta0={zeta0:g}, dx={dxx:g}, {regularization}",
    )

    def start(omega):
        z0 = steady_drum_profile(s, omega, s0, mu, beta)
        z0 = np.maximum(z0, 1e-3)
        return np.concatenate([z0, steady_delta(z0)])

    return pb, grid, start


# ------------------------------------------------------------------ reference model
def brusselator_problem(a: float = 1.0, n: int = 1, D: float = 1.0, length: float = 1.0):
    """The Brusselator u_t = a − (b+1)u + u²v + D u_xx, v_t = bu − u²v + D v_xx with
    Neumann ends (n cells; n = 1: the ODE) and parameter b. Its uniform state (a, b/a)
    has a Hopf point at b = 1 + a² with frequency a (for D/length² large enough that
    no Turing or non-uniform Hopf mode comes first). A reference for tests."""
    a = check_positive("a", a)
    if n == 1:

        def F(y, b):
            u, v = y
            return np.array([a - (b + 1) * u + u * u * v, b * u - u * u * v])

        return SteadyProblem(F, 2, param_name="b", description="Brusselator ODE")
    dx = length / n
    L = sp.diags([1.0, -2.0, 1.0], [-1, 0, 1], shape=(n, n), format="lil")
    L[0, 0] = L[n - 1, n - 1] = -1.0
    L = (D / dx**2) * L.tocsr()

    def F(y, b):
        u, v = y[:n], y[n:]
        return np.concatenate([a - (b + 1) * u + u * u * v + L @ u, b * u - u * u * v + L @ v])

    T = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n))
    pattern = sp.bmat([[T, sp.identity(n)], [sp.identity(n), T]])
    return SteadyProblem(
        F, 2 * n, sparsity=pattern, param_name="b", description=f"Brusselator, {n} cells, D={D:g}"
    )
