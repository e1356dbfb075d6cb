"""Deep granular layers: depth of the fluidized layer z0 and slope parameter δ.

Sec. IV A of Aranson & Tsimring, PRE 65, 061303 (2002); see :class:`DeepLayerPDE`.
The compiled kernels live in :mod:`pde_granular.numerics.deep_layer_kernels` (shared
with the rotating drum, :mod:`pde_granular.pdes.rotating_drum`); the recommended time
stepper is :class:`~pde_granular.numerics.solvers.subcycled_euler.SubcycledEulerSolver`
(py-pde name ``"deep-layer-euler"``).
"""

from __future__ import annotations

import math

import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField

from ..closures import (
    convection_G_definition,
    convection_G_tanh,
    flux_coefficient,
    flux_f,
    source_F,
)
from ..errors import ParameterError, check_finite, check_positive
from ..numerics import deep_layer_kernels as _k
from ..numerics.solvers import subcycled_euler as _subcycled_euler  # noqa: F401 - registers
from ..numerics.stencils import DERIVATIVE, PERIODIC, VALUE, bc_codes
from .base import GranularPDE

__all__ = [
    "DeepLayerPDE",
    "CONVECTION_FORMS",
    "DEFAULT_SPLITTING",
    "SPLITTINGS",
    "positivity_dt",
]

_PI2 = math.pi**2

#: convection coefficient forms: name -> integer code used in the kernels
CONVECTION_FORMS = _k.CONVECTION_CODES
#: sub-step schemes of the "deep-layer-euler" solver: "lie" (first order in the
#: sub-step, the scheme of every stored run) or "strang" (second order)
SPLITTINGS = tuple(_k.SPLITTINGS)
#: the splitting every z0–δ model uses unless told otherwise
DEFAULT_SPLITTING = "lie"


def positivity_dt(
    dx: float,
    mu: float,
    beta: float,
    z0_max: float,
    *,
    dirichlet: bool,
    convection: str = "G1",
    delta_min: float = 0.0,
) -> float:
    """Largest explicit-Euler step that keeps z0 ≥ 0 and the δ diffusion stable.

    Positivity of z0 (all coefficients of the explicit update non-negative): with the
    Dirichlet ghost −z0 the edge cell has weight 1 − dt(3/dx² + 2|v|/dx + max(0, 1−δ)),
    interior cells 1 − dt(2/dx² + |v|/dx + ...). Since F(z0, δ) ≥ (δ−1) z0 − O(z0²)
    near z0 = 0, the reaction removes at most a fraction (1 − δ_min) dt per step.
    Stability of δ_t = c ∂x² f(z0): dt ≤ dx² / (2 c f'(z0_max)), c = μβ/3,
    f' = 3 z0² + 2π². Returns the minimum of both bounds.
    """
    gmax = math.pi**2 / 3 if convection != "none" else 0.0
    vmax = mu * gmax
    k_diff = 3.0 if dirichlet else 2.0
    k_adv = 2.0 if dirichlet else 1.0
    dt_pos = 1.0 / (k_diff / dx**2 + k_adv * vmax / dx + max(0.0, 1.0 - delta_min))
    c = float(flux_coefficient(mu, beta))
    dt_delta = dx**2 / (2.0 * c * (3.0 * z0_max**2 + 2.0 * _PI2))
    return min(dt_pos, dt_delta)


def _normalise_bc(bc):
    """The model's `bc` in py-pde's vocabulary ('neumann' of stored runs → ∂x z0 = 0)."""
    if isinstance(bc, str):
        if bc == "neumann":
            return {"derivative": 0.0}
        if bc == "periodic":
            return "periodic"
        if bc == "dirichlet":
            return {"value": 0.0}
        raise ParameterError(
            f"bc={bc!r}: give a py-pde boundary condition ({{'derivative': 0}}, "
            "{'value': 0}, per side {'x-': ..., 'x+': ...}) or 'periodic'"
        )
    return bc


def _check_bc(bc):
    """Raise ParameterError unless `bc` is periodic or constant values/derivatives."""
    periodic = bc == "periodic"
    grid = CartesianGrid([[0.0, 1.0]], 4, periodic=periodic)
    try:
        bc_codes(grid, bc)
    except Exception as err:  # noqa: BLE001 - py-pde raises several kinds
        raise ParameterError(
            f"bc={bc!r} must be 'periodic' or constant values/derivatives of z0 "
            f"in py-pde's vocabulary ({err})"
        ) from err
    return periodic


class DeepLayerPDE(GranularPDE):
    r"""Avalanches in deep layers: fluidized depth z0(x, t) and slope parameter δ(x, t).

    Eqs. (z0) and (delta) of Sec. IV A:

    .. math::
        \partial_t z_0 &= \partial_x^2 z_0 + F(z_0, \delta) - \mu G(z_0)\,\partial_x z_0 \\
        \partial_t \delta &= \frac{\mu\beta}{3}\,\partial_x^2 f(z_0)

    with F of Eq. (F1) (:func:`~pde_granular.closures.source_F`, series below z0 = ½,
    accurate to ~1e-13 relative), G of Eq. (G1) by default or G from the paper's
    definitions (paper-notes item 4: changes sign at z0 ≈ 2.83, → −π²/3), and
    f(z0) = z0(z0² + 2π²), Eq. (ff). The surface height follows from
    ∂t h = −(μ/3) ∂x f(z0), Eq. (h2), i.e. ∂x h = −(δ − δ0)/β (Eq. beta). x runs
    downhill (the convection velocity μG > 0 points to +x).

    Parameters:
        mu: friction coefficient μ > 0 (paper: 0.2)
        beta: β > 0 of δ = ½ + β(tan φ − tan φ̃0) (paper: 3.15)
        convection: ``"G1"`` (Eq. G1, default), ``"definition"`` (G from the paper's
            definitions) or ``"none"`` (drops the convective term)
        bc: boundary condition of z0 in py-pde's vocabulary. Default
            ``{"derivative": 0}`` on both ends (closed ends: ∂x z0 = 0, so ∂x J = 0 and
            ∫δ dx is conserved); ``"periodic"``; any constant ``{"value": v}`` /
            ``{"derivative": g}``, also per side (``{"x-": ..., "x+": ...}``). δ has no
            condition of its own: its face flux q = −c ∂x f(z0) uses z0's ghost cell.
            The legacy string ``"neumann"`` means ``{"derivative": 0}``.
        splitting: sub-step scheme of the ``"deep-layer-euler"`` solver, ``"lie"``
            (first order), ``"strang"`` (second order) or ``"forward-backward"`` (first
            order, δ flux from the updated z0: sub-steps ∝ dx instead of dx², ~10×
            fewer at z0 ≈ 10); default :data:`DEFAULT_SPLITTING`
        z0_bound: the largest fluidized depth for which :meth:`stable_dt` (the limit of
            plain explicit Euler, state-independent) is computed (default 10)

    Numerics: cell-centred finite differences; the convective term is first-order
    upwind by the sign of G; δ's equation is in flux form, so ∫δ dx changes only by
    the boundary fluxes. Recommended solver: ``solver="deep-layer-euler"``
    (:class:`~pde_granular.numerics.solvers.subcycled_euler.SubcycledEulerSolver`:
    state-dependent sub-steps, exponential Euler for the reaction of z0, z0 ≥ 0 by
    construction, all steps between tracker interrupts in one compiled call). Plain
    explicit Euler keeps z0 ≥ 0 for dt ≤ :meth:`stable_dt` (checked by ``check_dt``).
    A post-step hook clips any negative z0 that another solver might produce and
    accumulates the clipped amount in the solver's ``post_step_data`` (0 in every
    tested run).

    Fields (``field_names``): ``z0``, ``delta``. Initial states (``initial_kinds``):
    ``"bump"``.
    """

    field_names = ("z0", "delta")
    initial_kinds = ("bump",)

    def __init__(
        self,
        mu: float = 0.2,
        beta: float = 3.15,
        *,
        convection: str = "G1",
        bc="default",
        splitting: str = DEFAULT_SPLITTING,
        z0_bound: float = 10.0,
    ):
        """Deep-layer model; the parameters are documented on the class."""
        super().__init__()
        self.mu = check_positive("mu", mu)
        self.beta = check_positive("beta", beta)
        if convection not in CONVECTION_FORMS:
            raise ParameterError(
                f"convection={convection!r} must be one of {', '.join(CONVECTION_FORMS)}"
            )
        if splitting not in SPLITTINGS:
            raise ParameterError(f"splitting={splitting!r} must be one of {', '.join(SPLITTINGS)}")
        self.convection = convection
        self.splitting = splitting
        self.z0_bound = check_positive("z0_bound", z0_bound)
        self.bc = (
            self._default_bc() if isinstance(bc, str) and bc == "default" else _normalise_bc(bc)
        )
        self._periodic = _check_bc(self.bc)
        self._store_spec(
            mu=self.mu,
            beta=self.beta,
            convection=convection,
            bc=self.bc,
            splitting=splitting,
            z0_bound=self.z0_bound,
        )

    @staticmethod
    def _default_bc():
        return {"derivative": 0.0}

    # -- description ------------------------------------------------------------------
    @property
    def expression(self) -> str:
        g = {"G1": "G1(z0)", "definition": "G_def(z0)", "none": "0"}[self.convection]
        return (
            f"d_t z0 = lap(z0) + F(z0, delta) - {self.mu:g}*{g}*d_x z0; "
            f"d_t delta = {self.mu * self.beta / 3:g} * lap(z0*(z0^2 + 2 pi^2))"
        )

    def bc_codes(self, grid) -> tuple[int, float, int, float]:
        """``(lo_kind, lo_value, hi_kind, hi_value)`` of z0's `bc` on `grid` in the
        vocabulary of :mod:`pde_granular.numerics.stencils`."""
        if grid.periodic[0] != self._periodic:
            raise ParameterError(
                f"the grid is {'' if grid.periodic[0] else 'not '}periodic but bc={self.bc!r}: "
                "build it with eq.make_grid()"
            )
        return bc_codes(grid, self.bc)

    def stable_dt(self, grid) -> float:
        """Explicit-Euler step keeping z0 ≥ 0 and δ stable for every state with
        z0 ≤ ``z0_bound`` and δ ≥ 0 on `grid` (:func:`positivity_dt`). The
        ``"deep-layer-euler"`` solver needs no such limit (it sub-steps by the bound of
        the current state)."""
        lo, _, hi, _ = self.bc_codes(grid)
        return positivity_dt(
            float(grid.discretization[0]),
            self.mu,
            self.beta,
            self.z0_bound,
            dirichlet=VALUE in (lo, hi),
            convection=self.convection,
            delta_min=0.0,
        )

    def check_dt(self, dt: float, grid, solver: str = "euler") -> float:
        """As :meth:`GranularPDE.check_dt`, except that the ``"deep-layer-euler"``
        solver takes any outer step dt > 0: it sub-steps by the bound of the current
        state, so :meth:`stable_dt` (the limit of plain explicit Euler) does not apply."""
        if solver == "deep-layer-euler":
            if isinstance(dt, bool) or not math.isfinite(float(dt)):
                raise ParameterError(f"dt={dt!r} must be a finite number > 0")
            return check_positive("dt", float(dt))
        return super().check_dt(dt, grid, solver)

    def _outer_args(self, state):
        """(omega, reg) of the δ equation: 0 and zeros for the open chute."""
        return 0.0, np.zeros(state.grid.shape[0])

    def _noise_args(self):
        """(amplitude, noise_dt, seed) of the additive z0 noise (none here)."""
        return 0.0, 1.0, 0

    def subcycled_arguments(self, state, safety: float = 0.9, splitting: str | None = None):
        """``(fpar, ipar, reg)`` of
        :func:`~pde_granular.numerics.deep_layer_kernels.run_outer_steps` for `state`'s
        grid (the protocol of the ``"deep-layer-euler"`` solver)."""
        splitting = splitting or self.splitting
        if splitting not in SPLITTINGS:
            raise ParameterError(f"splitting={splitting!r} must be one of {', '.join(SPLITTINGS)}")
        grid = state.grid
        lo, lo_val, hi, hi_val = self.bc_codes(grid)
        omega, reg = self._outer_args(state)
        amp, noise_dt, seed = self._noise_args()
        fpar = np.array(
            [
                float(grid.discretization[0]),
                self.mu,
                self.beta,
                float(omega),
                float(safety),
                lo_val,
                hi_val,
                float(amp),
                float(noise_dt),
            ]
        )
        ipar = np.array(
            [CONVECTION_FORMS[self.convection], lo, hi, _k.SPLITTINGS[splitting], int(seed)],
            dtype=np.int64,
        )
        return fpar, ipar, np.ascontiguousarray(reg, dtype=float)

    # -- states -----------------------------------------------------------------------
    def make_grid(self, *, L: float = 1000.0, dx: float = 0.5) -> CartesianGrid:
        """Cell-centred grid on [0, L] with spacing close to `dx` (at least 4 cells;
        periodic when ``bc="periodic"``). Defaults: the chute of Fig. deep_aval."""
        L = check_positive("L", L)
        dx = check_positive("dx", dx)
        n = max(int(round(L / dx)), 4)
        return CartesianGrid([[0.0, L]], n, periodic=self._periodic)

    def initial_state(self, grid: CartesianGrid, kind: str = "bump", **options) -> FieldCollection:
        """Initial state of `kind` on `grid`.

        ``"bump"`` (the only kind): uniform slope ``delta0`` (default 0.75, the paper's
        metastable layer) and a tiny fluidized depth ``z0_background`` (1e-6) plus a
        Gaussian bump of z0, ``bump_amplitude`` (3) · exp(−((x − ``bump_x``)/
        ``bump_width``)²) (bump_x: the middle of the grid, width 10): the localized
        perturbation that triggers an avalanche.
        """
        if kind not in self.initial_kinds:
            raise ParameterError(f"kind={kind!r} must be one of {', '.join(self.initial_kinds)}")
        allowed = {"delta0", "z0_background", "bump_amplitude", "bump_x", "bump_width"}
        unknown = set(options) - allowed
        if unknown:
            raise ParameterError(
                f"unknown options {sorted(unknown)} for kind 'bump' (allowed: {sorted(allowed)})"
            )
        delta0 = check_finite("delta0", options.get("delta0", 0.75))
        z0_background = options.get("z0_background", 1e-6)
        bump_amplitude = options.get("bump_amplitude", 3.0)
        bump_width = options.get("bump_width", 10.0)
        bump_x = options.get("bump_x")
        check_positive("z0_background", z0_background, allow_zero=True)
        check_positive("bump_amplitude", bump_amplitude, allow_zero=True)
        check_positive("bump_width", bump_width)
        x = grid.axes_coords[0]
        if bump_x is None:
            bump_x = 0.5 * (x[0] + x[-1])
        z0 = z0_background + bump_amplitude * np.exp(-(((x - bump_x) / bump_width) ** 2))
        return FieldCollection(
            [
                ScalarField(grid, z0, label="z0"),
                ScalarField(grid, np.full_like(x, delta0), label="delta"),
            ]
        )

    def surface_height(self, state, delta0: float) -> np.ndarray:
        """h(x) − h(x_0) from ∂x h = −(δ − δ0)/β (Eq. beta), trapezoidal."""
        x = state.grid.axes_coords[0]
        slope = -(np.asarray(state[1].data) - delta0) / self.beta
        h = np.concatenate([[0.0], np.cumsum(0.5 * (slope[1:] + slope[:-1]) * np.diff(x))])
        return h

    def check_state(self, state) -> str | None:
        """A negative fluidized depth is unphysical."""
        z0 = np.asarray(state[0].data)
        if np.any(z0 < 0):
            return f"negative fluidized depth z0 (min {z0.min():g})"
        return None

    def jacobian_sparsity(self, state):
        """Pattern of d(rate)/d(z0, δ) on the flattened state [z0, δ]: both rates of cell
        i depend on z0 at i−1, i, i+1 (wrapping when periodic) and on δ at i."""
        from scipy import sparse

        n = state.grid.shape[0]
        T = sparse.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n), format="lil")
        if self._periodic:
            T[0, n - 1] = T[n - 1, 0] = 1.0
        eye = sparse.identity(n)
        return sparse.bmat([[T, eye], [T, eye]]).tocsr()

    # -- right-hand side --------------------------------------------------------------
    def _ghost_np(self, z0, grid):
        lo, lo_val, hi, hi_val = self.bc_codes(grid)
        dx = float(grid.discretization[0])

        def one(kind, value, boundary, far):
            if kind == VALUE:
                return 2.0 * value - boundary
            if kind == DERIVATIVE:
                return boundary + dx * value
            assert kind == PERIODIC
            return far

        return one(lo, lo_val, z0[0], z0[-1]), one(hi, hi_val, z0[-1], z0[0])

    def _rates_numpy(self, z0, delta, gl, gr, inv_dx, extra_delta_rate=0.0):
        """NumPy reference of the kernels (readable; used by evolution_rate)."""
        zz = np.concatenate([[gl], z0, [gr]])
        v = self.mu * {
            "G1": convection_G_tanh,
            "definition": convection_G_definition,
            "none": lambda z: np.zeros_like(z),
        }[self.convection](z0)
        back = (zz[1:-1] - zz[:-2]) * inv_dx
        fwd = (zz[2:] - zz[1:-1]) * inv_dx
        adv = np.where(v >= 0, v * back, v * fwd)
        rz = (zz[2:] - 2 * zz[1:-1] + zz[:-2]) * inv_dx**2 + source_F(z0, delta) - adv
        ff = flux_f(zz)
        q = (
            -float(flux_coefficient(self.mu, self.beta)) * (ff[1:] - ff[:-1]) * inv_dx
        )  # face fluxes
        rd = -(q[1:] - q[:-1]) * inv_dx + extra_delta_rate
        return rz, rd

    def evolution_rate(self, state, t: float = 0):
        z0 = np.asarray(state[0].data, float)
        delta = np.asarray(state[1].data, float)
        inv_dx = 1.0 / state.grid.discretization[0]
        gl, gr = self._ghost_np(z0, state.grid)
        omega, reg = self._outer_args(state)
        rz, rd = self._rates_numpy(z0, delta, gl, gr, inv_dx, omega - reg * delta)
        rate = state.copy()
        rate[0].data[:] = rz
        rate[1].data[:] = rd
        return rate

    def make_evolution_rate(self, state, backend="numba"):
        dx = float(state.grid.discretization[0])
        mu = self.mu
        c = float(flux_coefficient(self.mu, self.beta))
        conv = CONVECTION_FORMS[self.convection]
        lo, lo_val, hi, hi_val = self.bc_codes(state.grid)
        omega, reg = self._outer_args(state)
        reg = np.ascontiguousarray(reg, dtype=float)
        rhs_kernel = _k.rhs_kernel

        def rhs(state_data, t):
            out = np.empty_like(state_data)
            rhs_kernel(state_data, dx, mu, c, conv, lo, lo_val, hi, hi_val, omega, reg, out)
            return out

        return rhs

    def make_post_step_hook(self, state, backend="numba"):
        """Clip negative z0 (safety net for solvers other than ``deep-layer-euler``,
        which does the same inside its compiled loop)."""
        clip_negative = _k.clip_negative

        def hook(state_data, t, post_step_data):
            post_step_data[0] += clip_negative(state_data[0])
            return state_data, post_step_data

        return hook, np.zeros(1)
