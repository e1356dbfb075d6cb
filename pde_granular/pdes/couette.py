"""Couette shear flow driven through a spring: the OP equation plus the boundary-stress ODE.

Sec. V A of Aranson & Tsimring (2002), Eqs. (op-eq_couette1), (v1), (sigma3).

CouettePDE     state (u = 1−ρ, S); any py-pde solver
CouetteLogPDE  state (w = ln(1−ρ), S); same discrete model, fast with BDF at small Γ
MovingPlateBC  the plate z = 0: ρ_z = 0 (a py-pde Neumann condition on u) and the law
               Ṡ = Γ(W − V(0)) of its stress, V(0) = S∫u dz (Eqs. (v1), (sigma3))
"""

from __future__ import annotations

import math

import numba
import numpy as np
from pde import CartesianGrid
from pde.grids.boundaries.local import NeumannBC

from ..closures import couette_delta, couette_stress_rate, op_reaction_deficit
from ..errors import ParameterError, check_positive, check_range
from ..numerics.stencils import DERIVATIVE, VALUE, bc_codes, laplace_1d, pad_1d
from .ode_coupled import ODECoupledPDE

__all__ = [
    "CouettePDE",
    "CouetteLogPDE",
    "MovingPlateBC",
    "couette_grid",
    "BDF_ATOL",
    "DEFAULT_BC",
    "default_bc",
]


@numba.njit(cache=True)
def _stress_rate_scalar(S, deficit, W, Gamma):
    """The stress law for calls from Python with scalars (SciPy right-hand sides): the
    closure itself, compiled; its dispatch costs ~0.6 µs where the ufunc's costs ~7 µs,
    and the value is the ufunc's to the last bit (tests/test_couette.py)."""
    return couette_stress_rate(S, deficit, W, Gamma)


class MovingPlateBC(NeumannBC):
    """The moving plate at z = 0 (Sec. V A): ρ_z = 0 on the plate, and its stress S obeys
    the boundary ODE Ṡ = Γ(W − V(0)), V(0) = S ∫ (1−ρ) dz (Eqs. (v1), (sigma3)).

    On the field u = 1 − ρ this is py-pde's Neumann condition (``value`` = ∂u/∂z at the
    plate, 0 for the paper's ρ_z = 0): py-pde's operators and the package's stencils
    apply the ordinary Neumann ghost cell. The class carries the plate law — the pulling
    speed `W` and the spring stiffness `Gamma` — and evaluates it
    (:meth:`stress_rate`, through :func:`~pde_granular.closures.couette_stress_rate`);
    :class:`CouettePDE`'s NumPy rate, compiled rate and reduced right-hand side all take
    the stress rate from the instance that ``eq.bc`` creates on the grid.

    In a ``bc`` dict: ``{"type": "moving_plate", "W": 5.0, "Gamma": 0.01}`` (optionally
    ``"value"``); :class:`CouettePDE` fills in W and Γ from its own parameters.
    """

    names = ["moving_plate"]

    def __init__(
        self, grid, axis: int, upper: bool, *, rank: int = 0, value=0.0, W: float, Gamma: float
    ):
        super().__init__(grid, axis, upper, rank=rank, value=value)
        self.W = float(W)
        self.Gamma = float(Gamma)

    @property
    def law(self) -> tuple[float, float]:
        """(W, Γ) of the plate law (the constants of the compiled stress rate)."""
        return self.W, self.Gamma

    def plate_velocity(self, S, deficit):
        """V(0) = S ∫(1−ρ) dz of the plate (Eq. (v1)); `deficit` = ∫(1−ρ) dz."""
        return S * deficit

    def stress_rate(self, S, deficit):
        """Ṡ = Γ(W − S·deficit), Eq. (sigma3) (:func:`~pde_granular.closures.couette_stress_rate`)."""
        return _stress_rate_scalar(S, deficit, self.W, self.Gamma)

    def _repr_value(self):
        return [*super()._repr_value(), f"W={self.W!r}", f"Gamma={self.Gamma!r}"]

    def __str__(self):
        return (
            f'{{"type": "moving_plate", "value": {float(np.asarray(self.value))!r}, '
            f'"W": {self.W!r}, "Gamma": {self.Gamma!r}}}'
        )

    def __eq__(self, other):
        if not isinstance(other, self.__class__):
            return NotImplemented
        return super().__eq__(other) and self.law == other.law

    def _replaced(self, **changes) -> MovingPlateBC:
        """A new plate with the same law and the given attributes changed (None: kept)."""
        kw = dict(
            grid=self.grid, axis=self.axis, upper=self.upper, rank=self.rank, value=self.value
        )
        kw.update({k: v for k, v in changes.items() if v is not None})
        return self.__class__(**kw, W=self.W, Gamma=self.Gamma)

    def copy(self, upper=None, rank=None, value=None):
        return self._replaced(upper=upper, rank=rank, value=value)

    def to_subgrid(self, subgrid):
        return self._replaced(grid=subgrid)

    def get_mathematical_representation(self, field_name: str = "C") -> str:
        return (
            f"{super().get_mathematical_representation(field_name)}; "
            f"d_t S = {self.Gamma:g}*({self.W:g} - S*integral({field_name}))"
        )


def default_bc(W: float, Gamma: float) -> dict:
    """The default ``bc`` of :class:`CouettePDE` at (W, Γ): u = 1 − ρ = 0 at the bottom
    z = −L (ρ = 1) and the moving plate at z = 0 (ρ_z = 0, Ṡ = Γ(W − V(0)))."""
    return {
        "x-": {"value": 0.0},
        "x+": {"type": "moving_plate", "value": 0.0, "W": float(W), "Gamma": float(Gamma)},
    }


#: the default boundary conditions of u = 1 − ρ with the plate's W and Γ left to the model
#: (:func:`default_bc`): ρ = 1 at the bottom z = −L, the moving plate at z = 0
DEFAULT_BC = {"x-": {"value": 0.0}, "x+": {"type": "moving_plate", "value": 0.0}}

#: a small grid on which __init__ checks that ``bc`` can be applied
_CHECK_GRID = CartesianGrid([[-1.0, 0.0]], 4)


def _with_plate(bc: dict, W: float, Gamma: float) -> dict:
    """`bc` with W and Γ of the moving plate filled in (ParameterError if the x+ side is
    not the moving plate or its W, Γ differ from the model's)."""
    if not isinstance(bc, dict) or "x+" not in bc:
        raise ParameterError(
            f"bc={bc!r}: give a dict with the bottom 'x-' and the plate 'x+' "
            '({"type": "moving_plate"})'
        )
    hi = bc["x+"]
    if isinstance(hi, str) and hi == "moving_plate":
        hi = {"type": "moving_plate"}
    if not (isinstance(hi, dict) and hi.get("type") == "moving_plate"):
        raise ParameterError(
            f"bc['x+']={hi!r}: the plate z = 0 is the moving plate whose stress obeys "
            'Ṡ = Γ(W − V(0)): write {"type": "moving_plate", "value": du/dz} (value 0: ρ_z = 0)'
        )
    hi = dict(hi)
    for key, val in (("W", W), ("Gamma", Gamma)):
        if key in hi and float(hi[key]) != val:
            raise ParameterError(
                f"bc['x+'][{key!r}]={hi[key]!r} differs from the model's {key}={val!r}"
            )
        hi[key] = float(val)
    return {**bc, "x+": hi}


#: Absolute tolerance for error-controlled solvers: effectively pure relative control.
#: Each slip is triggered by the exponentially small remnant u = 1−ρ left by the
#: previous one (≈1e−119 before a slip at Γ=1e−3, W=2). With a larger atol the solver
#: does not see the growth of u once δ > 1 — an implicit method with large steps even
#: damps the growing mode — and the solid never fails again (S then grows without
#: bound; observed with atol=1e−30 at Γ=1e−3).
BDF_ATOL = 1e-300


@numba.njit(cache=True)
def _u_rate(u, S, S0, eta, dz, lo_kind, lo_val, hi_kind, hi_val, out):
    """u_zz − u(1−u)(1−u−δ) + η(1−u), δ = S² − S0², with the ghost cells of the boundary
    conditions (the vocabulary of :mod:`pde_granular.numerics.stencils`; default u = 0 at
    z = −L, u_z = 0 at z = 0)."""
    n = u.size
    delta = couette_delta(S, S0)
    full = pad_1d(u, lo_kind, lo_val, hi_kind, hi_val, dz, np.empty(n + 2))
    laplace_1d(full, dz, out)
    for i in range(n):
        out[i] = out[i] + op_reaction_deficit(u[i], delta) + eta * (1.0 - u[i])


@numba.njit(cache=True)
def _deficit(u, dz):
    """∫ u dz by the midpoint rule (= grid.integrate on the 1D Cartesian grid)."""
    acc = 0.0
    for i in range(u.size):
        acc += u[i]
    return acc * dz


@numba.njit(cache=True)
def _identity(a):
    return a


@numba.njit(cache=True)
def _exp(a):
    return np.exp(np.minimum(a, 700.0))


def couette_grid(L: float, dz: float) -> CartesianGrid:
    """Cell-centred grid on −L < z < 0 with spacing ≈ dz (N = round(L/dz) cells)."""
    L = check_positive("L", L)
    dz = check_positive("dz", dz)
    n = max(int(round(L / dz)), 4)
    return CartesianGrid([[-L, 0.0]], n)


class CouettePDE(ODECoupledPDE):
    r"""Couette flow below a plate pulled through a spring (Sec. V A).

    .. math::
        ρ_t &= ρ_{zz} + ρ(1−ρ)(ρ − S² + S_0²)            \quad\text{Eq. (op-eq\_couette1)}\\
        V(z) &= S ∫_{−∞}^{z} (1−ρ)\,dz'                    \quad\text{Eq. (v1)}\\
        \dot S &= Γ\,(W − V(0))                             \quad\text{Eq. (sigma3)}

    on −L < z < 0 with ρ_z(0) = 0 at the plate and ρ = 1 at z = −L (the paper's ρ → 1
    for z → −∞; L must exceed the fluidized depth plus several decay lengths
    1/√(1−δ): :meth:`check_length`, :func:`~pde_granular.theory.couette.couette_required_length`).

    State (``field_names``): ``u`` = 1 − ρ (the fluidity; ``rho(state)`` gives ρ) and
    ``S`` (the scaled boundary stress, a global ODE variable carried as a uniform field,
    :mod:`pde_granular.pdes.ode_coupled`). The state is u, not ρ, because the onset of each
    slip is a delayed loss of stability of the solid ρ=1 (δ crosses 1 slowly): it is
    controlled by an exponentially small remnant 1−ρ ~ e^{−∫(1−δ)dt} left from the
    previous slip, which ρ stored in double precision rounds to exactly 1 below ~1e−16
    (the solid then never fails again and S grows without bound) and which an
    error-controlled solver with rtol on ρ ≈ 1 does not resolve. In u the remnant keeps
    full relative precision, so the threshold is the model's own.
    In u: u_t = u_zz − u(1−u)(1−u−δ) + η(1−u), u(−L)=0, u_z(0)=0, V(0) = S∫u dz.

    The optional η ≥ 0 (default 0 = the paper's model) is a uniform background
    fluidization source (ρ_t gets −ηρ): it keeps u ≥ η/(1−δ) in the solid and so
    fixes the memory of the previous slip at that level (η ≈ 1e−16 mimics a ρ stored
    in double precision).

    Discretisation: second-order finite differences on cell centres (Dirichlet by the
    antisymmetric ghost cell), midpoint rule for the integral. The stationary state is
    Eq. (dip) with δ = S² − S0², W = √2 S arccosh[(2−δ)/√((δ+1)(δ−½))] (paper-notes 1).

    ``CouettePDE(W=5.0, S0=0.1, Gamma=0.01, eta=0.0, *, bc=None)``

    Parameters:
        W: scaled pulling speed (≥ 0)
        S0: φ1/√(φ2²−φ1²) (≥ 0)
        Gamma: spring stiffness Γ = γη (> 0)
        eta: background fluidization source η (≥ 0, default 0)
        bc: boundary conditions of u = 1 − ρ in py-pde's vocabulary; None (default) is
            :func:`default_bc` (W, Γ) = ``{"x-": {"value": 0}, "x+": {"type":
            "moving_plate", "value": 0, "W": W, "Gamma": Γ}}``: ρ = 1 at the bottom
            z = −L and the moving plate at z = 0 (:class:`MovingPlateBC`: ρ_z = 0, a
            Neumann condition for py-pde, and the plate law Ṡ = Γ(W − V(0)) of its stress
            S, carried as the ODE scalar). The bottom may be any constant value or
            derivative; the x+ side must be the moving plate (W and Γ are filled in
            from the model's). ``eq.bc`` is what the NumPy (py-pde ``laplace(bc)``) and
            the compiled right-hand sides apply (the same ghost cells, through
            :func:`~pde_granular.numerics.stencils.bc_codes`), and every right-hand side
            takes Ṡ from the plate's :meth:`MovingPlateBC.stress_rate`.
    """

    field_names = ("u", "S")
    pde_fields = ("u",)
    ode_scalars = ("S",)
    initial_kinds = ("solid", "stationary")

    def __init__(
        self,
        W: float = 5.0,
        S0: float = 0.1,
        Gamma: float = 0.01,
        eta: float = 0.0,
        *,
        bc: dict | None = None,
    ):
        """Couette flow at pulling speed `W` (see the class docstring)."""
        super().__init__()
        self.W = check_positive("W", W, allow_zero=True)
        self.S0 = check_positive("S0", S0, allow_zero=True)
        self.Gamma = check_positive("Gamma", Gamma)
        self.eta = check_range("eta", eta, 0.0, 1e-3)
        self.bc = _with_plate(DEFAULT_BC if bc is None else bc, self.W, self.Gamma)
        self.plate(_CHECK_GRID)  # can py-pde apply it? (ParameterError before any work)
        self._store_spec(W=self.W, S0=self.S0, Gamma=self.Gamma, eta=self.eta, bc=bc)

    def plate(self, grid) -> MovingPlateBC:
        """The moving plate of ``eq.bc`` on `grid` (py-pde's BC object of the x+ side)."""
        try:
            b = grid.get_boundary_conditions(self.bc)[0].high
        except (ValueError, TypeError, KeyError) as err:
            raise ParameterError(f"bc={self.bc!r}: {err}") from None
        if not isinstance(b, MovingPlateBC):  # pragma: no cover - ensured by _with_plate
            raise ParameterError(f"bc={self.bc!r}: the x+ side is not the moving plate")
        return b

    def _bc_codes(self, grid) -> tuple:
        """``eq.bc`` on `grid` in the stencil vocabulary (constant values/derivatives; the
        moving plate is a derivative condition)."""
        plate = self.plate(grid)
        plain = {**self.bc, "x+": {"derivative": float(np.asarray(plate.value))}}
        try:
            codes = bc_codes(grid, plain, axis=0)
        except ValueError as err:
            raise ParameterError(f"bc={self.bc!r}: {err}") from None
        if codes[0] not in (VALUE, DERIVATIVE) or codes[2] not in (VALUE, DERIVATIVE):
            raise ParameterError(f"bc={self.bc!r}: the Couette layer is not periodic")
        return codes

    @property
    def expression(self) -> str:
        return (
            f"d_t u = laplace(u) - u*(1-u)*(1-u - S**2 + {self.S0:g}**2) + {self.eta:g}*(1-u); "
            f"d_t S = {self.Gamma:g}*({self.W:g} - S*integral(u));  u = 1 - rho"
        )

    # ------------------------------------------------------------------ grid & state
    def make_grid(self, *, L: float = 60.0, dz: float = 0.25) -> CartesianGrid:
        """Cell-centred grid on −L < z < 0 with spacing ≈ `dz` (:func:`couette_grid`)."""
        return couette_grid(L, dz)

    def required_length(self, tol: float = 1e-8, floor: float = 60.0) -> float:
        """Layer depth for this W: where the stationary 1−ρ falls to `tol`, at least
        `floor` (room for the slip fronts of the stick-slip regime: at S0=0.1, Γ=0.01,
        W=2 the ρ=½ front reaches z≈−33 during a slip; L=40 changes the period by 6e-4
        relative to L=60)."""
        from ..theory.couette import couette_required_length

        return max(floor, couette_required_length(self.W, self.S0, tol) if self.W > 0 else 0.0)

    def check_length(self, grid, tol: float = 1e-2) -> None:
        """ParameterError if the layer is too short for the stationary state at W:
        the exact 1−ρ must have decayed below `tol` at z = −L (and L ≥ 10)."""
        L = -grid.axes_bounds[0][0]
        need = self.required_length(tol, floor=10.0)
        if L < need:
            raise ParameterError(
                f"L={L:g} is too short for W={self.W:g}, S0={self.S0:g}: the stationary "
                f"fluidized layer needs L >= {need:.4g} (1-rho < {tol:g} at z=-L); "
                f"use e.g. L={math.ceil(self.required_length()):d}"
            )

    def stable_dt(self, grid) -> float:
        """Explicit (Euler) stability limit of the diffusion term, dz²/2."""
        dz = grid.discretization[0]
        return dz * dz / 2.0

    def initial_state(
        self, grid, kind: str = "solid", *, S: float | None = None, seed: float = 1e-3
    ):
        """Initial state on `grid`.

        kind="solid": 1−ρ = seed·exp(z) (a solid layer with a small fluidized seed at
        the plate) and S = 0 unless given (the start-up: stress builds up);
        kind="stationary": the exact stationary profile Eq. (dip) and S(W).
        """
        z = grid.axes_coords[0]
        if kind == "default":
            kind = self.initial_kinds[0]
        if kind == "solid":
            u = check_range("seed", seed, 0.0, 1.0) * np.exp(z)
            S = 0.0 if S is None else S
        elif kind == "stationary":
            from ..theory.couette import couette_stationary_deficit, couette_stationary_state

            if self.W <= 0:
                raise ParameterError("kind='stationary' needs W > 0")
            # in ε = δ − ½: at large W, S rounds to its limit √(½+S0²) while ε does not
            S_st, eps = couette_stationary_state(self.W, self.S0)
            u = couette_stationary_deficit(z, S_st, self.S0, eps=eps)
            S = S_st if S is None else S
        else:
            raise ParameterError(f"kind={kind!r} must be 'solid' or 'stationary'")
        return self.make_state(
            grid, [self._from_u(u)], {"S": check_positive("S", S, allow_zero=True)}
        )

    # ------------------------------------------------------------------ linear stability
    def _u_model(self) -> CouettePDE:
        return CouettePDE(W=self.W, S0=self.S0, Gamma=self.Gamma, eta=self.eta, bc=self.bc)

    def sliding_state(self, grid, *, tol: float = 1e-12, maxiter: int = 40):
        """The discrete stationary sliding state on `grid`: Newton's method on the reduced
        system y = [u_0..u_{n−1}, S] of the u form (exact sparse Jacobian), started from
        Eq. (dip) with the exact S(W).

        Returns ``(u, S, converged)``. Not converged (e.g. for W ≳ 18 at S0=0.1, where
        δ − ½ of the state is below the double-precision resolution of δ = S² − S0²) or
        W = 0 gives ``converged=False``.
        """
        from scipy.sparse.linalg import spsolve

        n = grid.shape[0]
        if self.W <= 0:
            return np.zeros(n), math.nan, False
        m = self._u_model()
        st = m.initial_state(grid, kind="stationary")
        f, J = m.make_reduced_rhs(st), m.make_reduced_jacobian(st)
        y = m.compress(st.data)
        ok = False
        with np.errstate(all="ignore"):
            for _ in range(maxiter):
                dy = spsolve(J(0.0, y), -f(0.0, y))
                if not np.all(np.isfinite(dy)):
                    break
                y = y + dy
                if np.abs(dy).max() <= tol * (1.0 + np.abs(y).max()):
                    ok = bool(
                        np.abs(f(0.0, y)).max() < 1e-8
                        and y[:n].min() >= -1e-12
                        and y[:n].max() <= 1 + 1e-12
                    )
                    break
        return y[:n], float(y[n]), ok

    def relaxation_modes(self, grid, u, S, k: int = 6) -> np.ndarray:
        """The `k` eigenvalues with the largest real parts of the Jacobian of the u form at
        (u = 1−ρ, S), sorted by decreasing real part. At the sliding state, the first one
        decides its linear stability (and its real part the relaxation rate); near a steady
        state, |Ṡ|/|λ_1| estimates the remaining distance of S from it."""
        m = self._u_model()
        st = m.make_state(grid, [np.asarray(u, float)], {"S": float(S)})
        Jm = m.make_reduced_jacobian(st)(0.0, m.compress(st.data))
        size = Jm.shape[0]
        if size <= 600:
            lam = np.linalg.eigvals(Jm.toarray())
        else:
            from scipy.sparse.linalg import eigs

            # shift-invert about 0: the slow modes (the coupled front/stress mode) lie
            # closest to 0; the diffusive modes of the solid have Re λ ≤ −(1−δ)
            lam = eigs(Jm.tocsc(), k=min(max(k, 6), size - 2), sigma=0.0, return_eigenvectors=False)
        lam = lam[np.argsort(-lam.real)]
        return lam[:k]

    # the state field -> u = 1−ρ (overridden by the log form)
    def _u(self, state) -> np.ndarray:
        return state[0].data

    def _from_u(self, u):
        return u

    # ------------------------------------------------------------------ observables
    def rho(self, state) -> np.ndarray:
        """The order parameter ρ = 1 − u."""
        return 1.0 - self._u(state)

    def deficit(self, state) -> float:
        """∫_{−L}^0 (1−ρ) dz (the fluidized depth)."""
        return float(state.grid.integrate(self._u(state)))

    def surface_velocity(self, state) -> float:
        """V(0) = S ∫ (1−ρ) dz, Eq. (v1)."""
        return self.get_scalars(state)["S"] * self.deficit(state)

    def velocity_profile(self, state) -> np.ndarray:
        """V(z) at the cell centres (cumulative midpoint sums of 1−ρ)."""
        u = self._u(state)
        dz = state.grid.discretization[0]
        return self.get_scalars(state)["S"] * (np.cumsum(u) - 0.5 * u) * dz

    def check_state(self, state) -> str | None:
        msg = super().check_state(state)
        if msg:
            return msg
        u = self._u(state)
        if u.min() < -1e-6 or u.max() > 1 + 1e-6:
            return f"rho = 1-u left [0, 1] (u in [{u.min():.3g}, {u.max():.3g}])"
        return None

    # ------------------------------------------------------------------ rates (NumPy)
    def field_rates(self, fields, scalars, t):
        u = fields[0]
        delta = couette_delta(scalars["S"], self.S0)
        lap = u.laplace(bc=self.bc)
        return [lap.data + op_reaction_deficit(u.data, delta) + self.eta * (1 - u.data)]

    def scalar_rates(self, fields, scalars, t):
        deficit = float(fields[0].grid.integrate(self._kernels()[2](fields[0].data)))
        return [self.plate(fields[0].grid).stress_rate(scalars["S"], deficit)]

    # ------------------------------------------------------------------ rates (compiled)
    # the field kernel and the deficit ∫u of the state variable (class-level, cached
    # module kernels: CouetteLogPDE swaps them for the w = ln u versions)
    @staticmethod
    def _kernels():
        return _u_rate, _deficit, _identity

    def _kernel_args(self, grid) -> tuple:
        """Arguments of the field kernel after (field, S): (S0, eta, dz, *bc codes)."""
        return (self.S0, self.eta, float(grid.discretization[0]), *self._bc_codes(grid))

    def make_field_rates(self, state, backend):
        args = self._kernel_args(state.grid)
        kernel = self._kernels()[0]

        @numba.njit
        def field_rates(field_data, scalars, t, out):
            kernel(field_data[0], scalars[0], *args, out[0])

        return field_rates

    def make_scalar_rates(self, state, backend):
        W, Gamma = self.plate(state.grid).law  # the plate law, compiled as constants
        integrate = state.grid.make_integrator(backend=backend)  # all-reduced under MPI
        to_u = self._kernels()[2]

        @numba.njit
        def scalar_rates(field_data, scalars, t):
            r = np.empty(1)
            r[0] = couette_stress_rate(scalars[0], integrate(to_u(field_data[0])), W, Gamma)
            return r

        return scalar_rates

    # ------------------------------------------------------------------ stiff solvers
    def make_reduced_rhs(self, state):
        """Right-hand side of y = [field_0..field_{n−1}, S] from the cached kernels (no
        compile; used by ``solver="scipy-continuous"``)."""
        n = state.grid.shape[0]
        args = self._kernel_args(state.grid)
        dz = args[2]
        stress_rate = self.plate(state.grid).stress_rate
        kernel, deficit, _ = self._kernels()

        def f(t, y):
            out = np.empty(n + 1)
            kernel(y[:n], y[n], *args, out[:n])
            out[n] = stress_rate(y[n], deficit(y[:n], dz))
            return out

        return f

    def make_reduced_jacobian(self, state):
        """Exact sparse Jacobian of the reduced system y = [field_0..field_{n−1}, S] (used
        by ``solver="scipy-continuous"``): tridiagonal field block, dense S column/row."""
        from scipy.sparse import csc_matrix

        n = state.grid.shape[0]
        dz = float(state.grid.discretization[0])
        idx = np.arange(n)
        rows = np.concatenate([idx, idx[1:], idx[:-1], idx, np.full(n, n), [n]])
        cols = np.concatenate([idx, idx[:-1], idx[1:], np.full(n, n), idx, [n]])

        codes = self._bc_codes(state.grid)
        Gamma = self.plate(state.grid).Gamma
        # the CSC structure once: each call only fills the values in CSC order (building
        # the matrix from (row, col) pairs cost 3 ms per call, most of a shooting flow)
        order = np.lexsort((rows, cols))
        template = csc_matrix(
            (np.arange(1, rows.size + 1, dtype=float)[order], (rows[order], cols[order])),
            shape=(n + 1, n + 1),
        )
        template.sort_indices()
        perm = template.data.astype(np.int64) - 1  # CSC slot k holds entry perm[k]

        def jac(t, y):
            vals = np.concatenate(self._jacobian_values(y[:n], y[n], dz, codes, Gamma))
            J = template.copy()
            J.data = vals[perm]
            return J

        return jac

    def _jacobian_values(self, u, S, dz, codes, Gamma):
        """(diagonal, lower, upper, ∂/∂S column, S row, ∂Ṡ/∂S) of the reduced Jacobian
        (`Gamma`: the plate law's Γ)."""
        delta = S * S - self.S0**2
        inv = 1.0 / (dz * dz)
        d = np.full(u.size, -2.0 * inv)
        # ∂(ghost)/∂(boundary cell): −1 for a value, +1 for a derivative condition
        d[0] += -inv if codes[0] == VALUE else inv
        d[-1] += -inv if codes[2] == VALUE else inv
        d -= (1.0 - 2.0 * u) * (1.0 - u - delta) - u * (1.0 - u) + self.eta
        off = np.full(u.size - 1, inv)
        return (
            d,
            off,
            off,
            2.0 * S * u * (1.0 - u),
            np.full(u.size, -Gamma * S * dz),
            [-Gamma * u.sum() * dz],
        )

    def jacobian_sparsity(self, state):
        """Structural nonzeros of the Jacobian (for SciPy's finite-difference Jacobian):
        tridiagonal u block, u–S(cell 0) column, dense S–u block (the integral)."""
        from scipy.sparse import lil_matrix

        n = state.grid.shape[0]
        pat = lil_matrix((2 * n, 2 * n), dtype=np.int8)
        for i in range(n):
            for j in (i - 1, i, i + 1):
                if 0 <= j < n:
                    pat[i, j] = 1
            pat[i, n] = 1
        pat[n:, :n] = 1
        pat[n:, n] = 1
        return pat.tocsc()


# ------------------------------------------------------------------- log form, w = ln u
@numba.njit(cache=True)
def _w_rate(w, S, S0, eta, dz, out):
    """w_t for w = ln u: (u_zz)/u − (1−u)(1−u−δ) + η(1−u)/u, the same finite
    differences as `_u_rate` divided by u (ghost ratios −1 at z=−L, +1 at z=0)."""
    n = w.size
    delta = couette_delta(S, S0)
    inv = 1.0 / (dz * dz)
    for i in range(n):
        # exponents clipped at 700: Newton trial iterates of implicit solvers may wander
        # far; an overflow would abort the run instead of rejecting the trial step
        u = math.exp(min(w[i], 700.0))
        left = math.exp(min(w[i - 1] - w[i], 700.0)) if i > 0 else -1.0
        right = math.exp(min(w[i + 1] - w[i], 700.0)) if i < n - 1 else 1.0
        src = eta * (math.exp(min(-w[i], 700.0)) - 1.0) if eta > 0.0 else 0.0
        out[i] = (left + right - 2.0) * inv - (1.0 - u) * (1.0 - u - delta) + src


@numba.njit(cache=True)
def _exp_deficit(w, dz):
    acc = 0.0
    for i in range(w.size):
        acc += math.exp(min(w[i], 700.0))
    return acc * dz


class CouetteLogPDE(CouettePDE):
    r"""The Couette model of :class:`CouettePDE` in the variable w = ln(1−ρ).

    ``CouetteLogPDE(W=5.0, S0=0.1, Gamma=0.01, eta=0.0, *, bc=None)``: the parameters of
    :class:`CouettePDE`; `bc` must be its default (the ghost ratios below).

    Same equations and the same finite differences (the u-scheme divided by u), so it
    converges to the same discrete solution; only what an error-controlled solver sees
    changes. In the stick phase u decays like e^{−∫(1−δ)dt}: its *relative* rate is
    O(1), so BDF on u (which needs pure relative tolerance, `BDF_ATOL`) must take short
    steps, while w is then a slowly and smoothly varying linear function of t and BDF
    takes long steps. Measured at Γ=1e−3, W=2 (period 877.5): 0.3–0.5 s against 12–36 s
    for u (scripts/studies/work_precision_couette.py --stiff-only). Tolerances on w are absolute
    (atol = rtol is fine).

    .. math::  w_t = e^{−w} u_{zz} − (1−e^{w})(1−e^{w}−δ) + η(e^{−w}−1)

    State (``field_names``): ``w`` = ln(1−ρ) and ``S``. u(−L)=0 is the ghost ratio
    u_ghost/u_0 = −1; needs u > 0 everywhere (ρ < 1), which the dynamics keeps.
    """

    field_names = ("w", "S")
    pde_fields = ("w",)

    @property
    def expression(self) -> str:
        return (
            "d_t w = exp(-w)*laplace(exp(w)) - (1-exp(w))*(1-exp(w) - S**2 + "
            f"{self.S0:g}**2) + {self.eta:g}*(exp(-w)-1); d_t S = {self.Gamma:g}*"
            f"({self.W:g} - S*integral(exp(w)));  w = ln(1 - rho)"
        )

    def _u(self, state) -> np.ndarray:
        return np.exp(state[0].data)

    def _from_u(self, u):
        u = np.asarray(u, float)
        if np.any(u <= 0):
            raise ParameterError("the log form needs 1-rho > 0 everywhere (seed > 0)")
        return np.log(u)

    def check_state(self, state) -> str | None:
        msg = self.check_scalars_uniform(state)
        if msg:
            return msg
        w = state[0].data
        if w.max() > 1e-6:
            return f"rho = 1-exp(w) became negative (max w = {w.max():.3g})"
        return None

    def field_rates(self, fields, scalars, t):
        w = fields[0].data
        out = np.empty_like(w)
        _w_rate(
            np.ascontiguousarray(w),
            scalars["S"],
            self.S0,
            self.eta,
            float(fields[0].grid.discretization[0]),
            out,
        )
        return [out]

    @staticmethod
    def _kernels():
        return _w_rate, _exp_deficit, _exp

    def _kernel_args(self, grid) -> tuple:
        if self._bc_codes(grid) != (VALUE, 0.0, DERIVATIVE, 0.0):
            raise ParameterError(
                f"bc={self.bc!r}: the log form's ghost ratios are those of DEFAULT_BC only"
            )
        return (self.S0, self.eta, float(grid.discretization[0]))

    def _jacobian_values(self, w, S, dz, codes, Gamma):
        delta = S * S - self.S0**2
        inv = 1.0 / (dz * dz)
        u = np.exp(np.minimum(w, 700.0))
        lo = np.exp(np.minimum(w[:-1] - w[1:], 700.0)) * inv  # ∂ rate_i/∂ w_{i−1}
        up = np.exp(np.minimum(w[1:] - w[:-1], 700.0)) * inv  # ∂ rate_i/∂ w_{i+1}
        d = np.zeros(w.size)
        d[1:] -= lo
        d[:-1] -= up
        d += u * (2.0 - 2.0 * u - delta)
        if self.eta > 0:
            d -= self.eta * np.exp(np.minimum(-w, 700.0))
        return (
            d,
            lo,
            up,
            2.0 * S * (1.0 - u),
            -Gamma * S * u * dz,
            [-Gamma * u.sum() * dz],
        )
