"""The order-parameter (OP) equation of partially fluidized granular flows.

Aranson & Tsimring (2002), Eq. (op-eq1a) in scaled units (lengths in grain sizes l,
times in τ):

    Dρ/Dt = ∂t ρ + v·∇ρ = ∇²ρ + ρ(1−ρ)(ρ−δ)

ρ = 1 is the solid, ρ = 0 the fluid phase; δ (Eq. delta00) measures the shear stress
relative to the static and dynamic repose angles. For 0 < δ < 1 both phases are
linearly stable and a front connects them, moving toward ρ = 0 with speed
V = (1 − 2δ)/√2 (Sec. II).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField, VectorField
from pde.grids.boundaries.axes import BoundariesBase

from ..closures import op_reaction
from ..errors import ParameterError, check_finite, check_positive
from ..numerics.halo import make_ghost_cell_setter
from ..numerics.stencils import bc_codes, laplace_1d, pad_1d, upwind_difference
from .base import GranularPDE

__all__ = ["OrderParameterPDE", "LayerBoundaries", "LAYER_BC", "front_profile", "FRONT_WIDTH"]

#: width of the exact front ρ = ½(1 + tanh(z/√8)), Eq. (front10)
FRONT_WIDTH = math.sqrt(8.0)


def front_profile(x: np.ndarray, position: float, solid_side: str = "low") -> np.ndarray:
    """Exact solid/fluid front ρ = ½[1 ± tanh((x − position)/√8)], Eq. (front10)."""
    sign = -1.0 if solid_side == "low" else 1.0
    return 0.5 * (1.0 + sign * np.tanh((x - position) / FRONT_WIDTH))


# ----------------------------------------------------------------------------------
# compiled kernels (module level, cached: compiled once per machine, not per solve; the
# model's parameters are arguments, so every instance and every solve reuses them)
# ----------------------------------------------------------------------------------
@numba.njit(cache=True)
def _rhs_1d(full, delta, v, has_v, dx, out):
    """∇²ρ + ρ(1−ρ)(ρ−δ) − v ∂xρ (first-order upwind) on a 1D array with ghost cells."""
    n = out.shape[0]
    laplace_1d(full, dx, out)
    for i in range(n):
        c = full[i + 1]
        r = out[i] + op_reaction(c, delta[i])
        if has_v:
            r -= v[0, i] * upwind_difference(full[i], c, full[i + 2], v[0, i], dx)
        out[i] = r
    return out


@numba.njit(cache=True)
def _rhs_1d_const_bc(state, delta, v, has_v, dx, lo_kind, lo_val, hi_kind, hi_val, out):
    """:func:`_rhs_1d` with the ghost cells of constant boundary conditions set here (the
    vocabulary of :mod:`pde_granular.numerics.stencils`: value, derivative, periodic)."""
    full = pad_1d(state, lo_kind, lo_val, hi_kind, hi_val, dx, np.empty(state.shape[0] + 2))
    return _rhs_1d(full, delta, v, has_v, dx, out)


@numba.njit(cache=True, nogil=True)  # releases the GIL: other threads run meanwhile
def _euler_steps_1d(data, steps, dt, delta, v, has_v, dx, lo_kind, lo_val, hi_kind, hi_val):
    """`steps` explicit Euler steps ρ += dt·rate(ρ) of :func:`_rhs_1d_const_bc` in place:
    py-pde's Euler step, all steps between two tracker interrupts in one call."""
    n = data.shape[0]
    full = np.empty(n + 2)
    rate = np.empty(n)
    for _ in range(steps):
        pad_1d(data, lo_kind, lo_val, hi_kind, hi_val, dx, full)
        _rhs_1d(full, delta, v, has_v, dx, rate)
        for i in range(n):
            data[i] += dt * rate[i]
    return data


@numba.njit(cache=True, nogil=True)
def _rk4_steps_1d(data, steps, dt, delta, v, has_v, dx, lo_kind, lo_val, hi_kind, hi_val):
    """`steps` classical Runge–Kutta steps of :func:`_rhs_1d_const_bc` in place, in py-pde's
    arithmetic (its fixed-step ``"runge-kutta"``): k_i = dt·rate(ρ + c_i k_{i−1}),
    ρ += (k1 + 2k2 + 2k3 + k4)/6 (the rate has no explicit t: constant BCs)."""
    n = data.shape[0]
    full = np.empty(n + 2)
    rate = np.empty(n)
    trial = np.empty(n)
    k = np.empty((4, n))
    for _ in range(steps):
        for stage in range(4):
            if stage == 0:
                src = data
            else:
                c = 1.0 if stage == 3 else 0.5
                for i in range(n):
                    trial[i] = data[i] + c * k[stage - 1, i]
                src = trial
            pad_1d(src, lo_kind, lo_val, hi_kind, hi_val, dx, full)
            _rhs_1d(full, delta, v, has_v, dx, rate)
            for i in range(n):
                k[stage, i] = dt * rate[i]
        for i in range(n):
            data[i] += (k[0, i] + 2 * k[1, i] + 2 * k[2, i] + k[3, i]) / 6
    return data


# Runge–Kutta–Fehlberg 4(5), formula 2 of Fehlberg's Table III: py-pde's coefficients
_A = (0.0, 1 / 4, 3 / 8, 12 / 13, 1.0, 1 / 2)
_B = (
    (1 / 4, 0.0, 0.0, 0.0, 0.0),
    (3 / 32, 9 / 32, 0.0, 0.0, 0.0),
    (1932 / 2197, -7200 / 2197, 7296 / 2197, 0.0, 0.0),
    (439 / 216, -8.0, 3680 / 513, -845 / 4104, 0.0),
    (-8 / 27, 2.0, -3544 / 2565, 1859 / 4104, -11 / 40),
)
_R = (1 / 360, 0.0, -128 / 4275, -2197 / 75240, 1 / 50, 2 / 55)  # error weights
_C = (25 / 216, 0.0, 1408 / 2565, 2197 / 4104, -1 / 5, 0.0)  # 4th-order solution


@numba.njit(cache=True, nogil=True)
def _rkf45_steps_1d(
    data, t_start, t_end, dt_opt, tolerance, dt_min, dt_max, stats,
    delta, v, has_v, dx, lo_kind, lo_val, hi_kind, hi_val,
):  # fmt: skip
    """py-pde's adaptive Runge–Kutta–Fehlberg stepping from `t_start` to `t_end` in place
    (its ``adaptive_stepper`` with its error estimate and ``adjust_dt``, in its arithmetic),
    in one compiled call. `stats` = [count, mean, M2, min, max] of the accepted steps
    (py-pde's OnlineStatistics), updated. Returns (t, next dt, accepted steps, status):
    status 0 done, 1 the step fell below dt_min, 2 the same with a NaN error."""
    n = data.shape[0]
    full = np.empty(n + 2)
    rate = np.empty(n)
    trial = np.empty(n)
    k = np.empty((6, n))
    t = t_start
    steps = 0
    while True:
        dt = max(min(dt_opt, t_end - t), dt_min)
        for s in range(6):
            if s == 0:
                src = data
            else:
                for i in range(n):
                    acc = data[i]
                    for j in range(s):
                        acc = acc + _B[s - 1][j] * k[j, i]
                    trial[i] = acc
                src = trial
            pad_1d(src, lo_kind, lo_val, hi_kind, hi_val, dx, full)
            _rhs_1d(full, delta, v, has_v, dx, rate)
            for i in range(n):
                k[s, i] = dt * rate[i]
        error = 0.0
        nan = False
        for i in range(n):
            e = _R[0] * k[0, i] + _R[2] * k[2, i] + _R[3] * k[3, i] + _R[4] * k[4, i]
            e = abs(e + _R[5] * k[5, i])
            if e != e:
                nan = True
            elif e > error:
                error = e
        error_rel = math.nan if nan else error / tolerance
        if error_rel <= 1:
            for i in range(n):
                data[i] = (
                    data[i] + _C[0] * k[0, i] + _C[2] * k[2, i] + _C[3] * k[3, i] + _C[4] * k[4, i]
                )
            steps += 1
            t += dt
            # py-pde's OnlineStatistics.add(dt)
            stats[3] = min(stats[3], dt)
            stats[4] = max(stats[4], dt)
            d = dt - stats[1]
            stats[0] += 1
            stats[1] += d / stats[0]
            stats[2] += d * (dt - stats[1])
        if t < t_end:
            # py-pde's adjust_dt
            if error_rel < 0.00057665:
                dt *= 4.0
            elif error_rel != error_rel:
                dt *= 0.25
            else:
                dt *= max(0.9 * error_rel**-0.2, 0.1)
            if dt > dt_max:
                dt = dt_max
            elif dt < dt_min:
                return t, dt, steps, 2 if error_rel != error_rel else 1
            dt_opt = dt
        else:
            break
    return t, dt_opt, steps, 0


@numba.njit(cache=True)
def _rhs_2d(full, delta, v, has_v, dx, dy, out):
    """2D version of :func:`_rhs_1d` (axes x, z)."""
    nx, ny = out.shape
    ix2 = 1.0 / (dx * dx)
    iy2 = 1.0 / (dy * dy)
    for i in range(nx):
        for j in range(ny):
            c = full[i + 1, j + 1]
            lap = (full[i, j + 1] - 2.0 * c + full[i + 2, j + 1]) * ix2 + (
                full[i + 1, j] - 2.0 * c + full[i + 1, j + 2]
            ) * iy2
            r = lap + op_reaction(c, delta[i, j])
            if has_v:
                vx = v[0, i, j]
                vz = v[1, i, j]
                r -= vx * upwind_difference(full[i, j + 1], c, full[i + 2, j + 1], vx, dx)
                r -= vz * upwind_difference(full[i + 1, j], c, full[i + 1, j + 2], vz, dy)
            out[i, j] = r
    return out


class LayerBoundaries(BoundariesBase):
    """Boundary conditions of a layer whose last grid axis is the height z, as a py-pde
    boundaries object: ``bottom`` at the lowest z, ``surface`` at the highest, and the
    other axes periodic where the grid is, else ``lateral``.

    The vertical axis is called ``x`` on a 1D grid and ``y`` on a 2D one, so one py-pde
    dict cannot name it for both; py-pde accepts any :class:`~pde.grids.boundaries.axes.
    BoundariesBase` wherever it takes boundary conditions
    (``grid.get_boundary_conditions``, ``field.laplace(bc=...)``) and builds the
    conditions of the grid at hand with :meth:`from_data`, i.e. :meth:`for_grid`.
    """

    def __init__(self, bottom=None, surface=None, lateral=None):
        self.bottom = {"value": 1.0} if bottom is None else bottom
        self.surface = {"derivative": 0.0} if surface is None else surface
        self.lateral = {"derivative": 0.0} if lateral is None else lateral

    def sides(self) -> dict:
        """``{"bottom": ..., "surface": ..., "lateral": ...}`` (the constructor's arguments)."""
        return {"bottom": self.bottom, "surface": self.surface, "lateral": self.lateral}

    def for_grid(self, grid) -> dict:
        """The conditions on `grid` in py-pde's dict vocabulary."""
        names = grid.axes
        bc = {
            name: "periodic" if grid.periodic[ax] else self.lateral
            for ax, name in enumerate(names[:-1])
        }
        bc[names[-1] + "-"] = self.bottom
        bc[names[-1] + "+"] = self.surface
        return bc

    @classmethod
    def from_data(cls, data, grid, rank: int = 0, **kwargs):
        """py-pde's constructor hook: the boundaries of `data` (an instance) on `grid`."""
        return BoundariesBase.from_data(data.for_grid(grid), grid=grid, rank=rank, **kwargs)

    def __eq__(self, other):
        return isinstance(other, LayerBoundaries) and (
            (self.bottom, self.surface, self.lateral)
            == (other.bottom, other.surface, other.lateral)
        )

    __hash__ = None  # mutable dict attributes

    def __repr__(self) -> str:
        return (
            f"LayerBoundaries(bottom={self.bottom!r}, surface={self.surface!r}, "
            f"lateral={self.lateral!r} where not periodic)"
        )


#: the paper's layer conditions (Sec. III): ρ = 1 at the bottom, ρ_z = 0 at the free
#: surface, lateral axes periodic if the grid is, else ρ_x = 0
LAYER_BC = LayerBoundaries()


class OrderParameterPDE(GranularPDE):
    r"""Order-parameter equation, Eq. (op-eq1a):

    .. math::
        \partial_t \rho = \nabla^2 \rho + \rho(1-\rho)(\rho-\delta) - \mathbf{v}\cdot\nabla\rho

    ``OrderParameterPDE(delta=0.5, *, velocity=None, bc="auto", max_dx=1.0)``

    **State** (``field_names``): one :class:`~pde.fields.ScalarField` ρ on a 1D (z) or 2D
    (x, z) :class:`~pde.grids.CartesianGrid` (:meth:`make_grid`); in 2D the *second* axis
    is z (vertical).

    **Boundary conditions**: ``eq.bc`` is what is applied, in py-pde's vocabulary. The
    default (``bc="auto"``) is :data:`LAYER_BC`, a py-pde boundaries object
    (:class:`LayerBoundaries`) that py-pde turns into these conditions on the grid of
    the state (``grid.get_boundary_conditions(eq.bc)``; :meth:`bc_for` gives the dict):

    ====  ==========================================  ==============================
    1D    ``{"x-": {"value": 1}, "x+": {"derivative": 0}}``   ρ = 1 at the bottom z = −h,
                                                        ρ_z = 0 at the free surface z = 0
    2D    ``{"x": "periodic" | {"derivative": 0},``     the same in z; x periodic if the
          ``"y-": {"value": 1}, "y+": {"derivative": 0}}``  grid is, else ρ_x = 0
    ====  ==========================================  ==============================

    (Sec. III). Any other py-pde specification given as `bc` is ``eq.bc`` itself. Both
    right-hand sides apply ``bc_for(grid)``: the NumPy one through py-pde's
    ``laplace(bc)``, the compiled one through
    :func:`~pde_granular.numerics.stencils.bc_codes` (1D constant values/derivatives/
    periodic) or py-pde's ghost-cell setter.

    Parameters:
        delta: δ, a number or a ScalarField/array on the grid (Eq. delta00)
        velocity: optional advection velocity v: a VectorField or a sequence of one
            array per grid axis; the term −v·∇ρ is discretised with first-order
            upwinding. Off (None) unless asked.
        bc: py-pde boundary conditions, a :class:`LayerBoundaries`, or "auto" (or None)
            for :data:`LAYER_BC`
        max_dx: finest length scale check: the grid spacing must not exceed this
            (the front has width √8 ≈ 2.8; the default 1.0 keeps ≥ 3 cells in it)

    With ``solver="euler"`` and a fixed dt on a 1D grid with constant boundary values or
    derivatives, :meth:`solve` runs py-pde's Euler scheme as one cached compiled loop per
    tracker interval (:meth:`fused_solver` names ``"chute-fused-euler"``, which runs
    :meth:`make_fused_euler_steps`; the same arithmetic, nothing is compiled per solve).
    """

    field_names = ("rho",)
    initial_kinds = ("fluid", "solid", "mode", "front", "noise")

    def __init__(self, delta=0.5, *, velocity=None, bc="auto", max_dx: float = 1.0):
        """Order-parameter model with slope parameter `delta` (see the class docstring)."""
        super().__init__()
        if isinstance(delta, (ScalarField, np.ndarray)):
            arr = np.asarray(delta.data if isinstance(delta, ScalarField) else delta, float)
            if not np.all(np.isfinite(arr)):
                raise ParameterError("delta field must be finite everywhere")
            self.delta = delta
        else:
            self.delta = check_finite("delta", delta)
        self.velocity = velocity
        if isinstance(bc, dict) and set(bc) == {"layer"}:  # a stored LayerBoundaries
            bc = LayerBoundaries(**bc["layer"])
        self.bc = LAYER_BC if bc is None or (isinstance(bc, str) and bc == "auto") else bc
        self.max_dx = float(max_dx)
        if isinstance(bc, LayerBoundaries):  # JSON form for the spec
            bc = "auto" if bc == LAYER_BC else {"layer": bc.sides()}
        self._store_spec(delta=delta, velocity=velocity, bc=bc, max_dx=max_dx)

    @property
    def bc_spec(self):
        """The boundary conditions as given to the constructor (``"auto"`` for the
        default)."""
        return self._spec_kwargs["bc"]

    # -- description -------------------------------------------------------------
    @property
    def expression(self) -> str:
        d = "δ(x)" if not isinstance(self.delta, float) else f"{self.delta:g}"
        adv = " - v·∇ρ" if self.velocity is not None else ""
        return f"∇²ρ + ρ(1-ρ)(ρ-{d}){adv}"

    # -- set-up helpers ----------------------------------------------------------
    @staticmethod
    def default_bc(grid: CartesianGrid):
        """Default BCs on `grid`: ρ = 1 at the bottom, ρ_z = 0 at the free surface, x
        periodic if the grid is, else ρ_x = 0 (Sec. III; what :data:`LAYER_BC` applies)."""
        return LAYER_BC.for_grid(grid)

    def bc_for(self, grid):
        """The boundary conditions applied on `grid` (py-pde's dict vocabulary)."""
        return self.bc.for_grid(grid) if isinstance(self.bc, LayerBoundaries) else self.bc

    def make_grid(
        self,
        *,
        h: float = 10.0,
        dz: float = 0.25,
        width: float | None = None,
        dx: float | None = None,
        periodic: bool = True,
    ) -> CartesianGrid:
        """Grid of a layer −h < z < 0 with spacing ≈ `dz` (1D); with `width`, a 2D (x, z)
        grid 0 < x < width of spacing ≈ `dx` (default `dz`), periodic in x if asked."""
        h = check_positive("h", h)
        dz = check_positive("dz", dz)
        nz = max(int(round(h / dz)), 2)
        if width is None:
            return CartesianGrid([[-h, 0.0]], nz)
        width = check_positive("width", width)
        dx = dz if dx is None else check_positive("dx", dx)
        nx = max(int(round(width / dx)), 2)
        return CartesianGrid([[0.0, width], [-h, 0.0]], [nx, nz], periodic=[periodic, False])

    def validate_grid(self, grid) -> None:
        if not isinstance(grid, CartesianGrid):
            raise ParameterError(
                f"OrderParameterPDE needs a CartesianGrid (1D z or 2D x,z), got {type(grid).__name__}"
            )
        if grid.num_axes not in (1, 2):
            raise ParameterError(
                f"grid dimension {grid.num_axes} not supported; allowed: 1 (z) or 2 (x, z)"
            )
        for name, d in zip("xz" if grid.num_axes == 2 else "z", grid.discretization):
            if d > self.max_dx:
                raise ParameterError(
                    f"grid spacing d{name}={d:g} too coarse: the solid/fluid front has width "
                    f"√8≈2.83 and needs d{name} <= max_dx={self.max_dx:g}"
                )

    def stable_dt(self, grid, safety: float = 0.9) -> float:
        """Largest explicit-Euler step: dt ≤ dx²/(2·dim) for diffusion (times `safety`),
        also bounded by the advective CFL limit when a velocity is set."""
        dx = min(grid.discretization)
        dt = safety * dx * dx / (2 * grid.num_axes)
        v = self._velocity_array(grid)
        if v is not None and np.max(np.abs(v)) > 0:
            dt = min(dt, safety * dx / float(np.max(np.abs(v))))
        return dt

    def initial_state(
        self,
        grid,
        kind: str = "fluid",
        *,
        position: float | None = None,
        amplitude: float = 0.1,
        seed: int | None = None,
    ) -> ScalarField:
        """A valid initial ρ on `grid`.

        kind: "solid" (ρ = 1), "fluid" (ρ = e^{−(z−z_bottom)}: ρ = 1 at the bottom, as
        the boundary condition there, and a fluidized bulk ρ < e^{−1} from one unit above
        the bottom up to the surface — it lies in the basin of the stable, lower branch of
        the stationary flows, Sec. III A), "mode" (ρ = 1 − a cos(πz/2h), the most
        dangerous mode, Sec. III A), "front" (exact front at `position` along the last
        axis, solid below), "noise" (solid plus noise of `amplitude`).
        """
        self.validate_grid(grid)
        if kind == "default":
            kind = self.initial_kinds[0]
        z = grid.cell_coords[..., -1]
        zmin, zmax = grid.axes_bounds[-1]
        h = zmax - zmin
        if kind == "solid":
            data = np.ones(grid.shape)
        elif kind == "fluid":
            data = np.exp(-(z - zmin))
        elif kind == "mode":
            data = 1.0 - amplitude * np.cos(0.5 * np.pi * (z - zmax) / h)
        elif kind == "front":
            pos = 0.5 * (zmin + zmax) if position is None else position
            data = front_profile(z, pos, "low")
        elif kind == "noise":
            rng = np.random.default_rng(seed)
            data = np.clip(1.0 - amplitude * rng.random(grid.shape), 0, 1)
        else:
            raise ParameterError(
                f"unknown initial state kind {kind!r}; allowed: solid, fluid, mode, front, noise"
            )
        return ScalarField(grid, data, label="rho")

    def jacobian_sparsity(self, state):
        """Sparsity pattern of the Jacobian of the stencil on the grid of `state` (for
        SciPy's implicit solvers: ``solver="scipy", method="BDF",
        jac_sparsity=eq.jacobian_sparsity(state)``)."""
        import scipy.sparse as sp

        grid = state.grid

        def axis_pattern(n, periodic):
            m = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(n, n), format="lil")
            if periodic and n > 2:
                m[0, n - 1] = m[n - 1, 0] = 1
            return m.tocsr()

        if grid.num_axes == 1:
            return axis_pattern(grid.shape[0], grid.periodic[0])
        nx, nz = grid.shape
        px = axis_pattern(nx, grid.periodic[0])
        pz = axis_pattern(nz, grid.periodic[1])
        return (sp.kron(px, sp.identity(nz)) + sp.kron(sp.identity(nx), pz)).tocsr()

    def _delta_array(self, grid) -> np.ndarray:
        if isinstance(self.delta, float):
            return np.full(grid.shape, self.delta)
        arr = np.asarray(
            self.delta.data if isinstance(self.delta, ScalarField) else self.delta, float
        )
        if arr.shape != grid.shape:
            raise ParameterError(f"delta field has shape {arr.shape}, grid has {grid.shape}")
        return arr

    def _velocity_array(self, grid):
        if self.velocity is None:
            return None
        v = (
            self.velocity.data
            if isinstance(self.velocity, VectorField)
            else np.asarray(self.velocity, float)
        )
        if v.shape != (grid.num_axes, *grid.shape):
            raise ParameterError(
                f"velocity must have shape {(grid.num_axes, *grid.shape)}, got {v.shape}"
            )
        return np.ascontiguousarray(v, dtype=float)

    def _const_bcs_1d(self, grid):
        """(lo_kind, lo_value, hi_kind, hi_value) in the vocabulary of
        :mod:`pde_granular.numerics.stencils` when `grid` is 1D and both sides are constant
        values or derivatives (or periodic); else None."""
        if grid.num_axes != 1:
            return None
        try:
            return bc_codes(grid, self.bc_for(grid), axis=0)
        except ValueError:
            return None

    # -- the semi-discrete stationary problem (1D) -----------------------------------
    def _jacobian_1d(self, rho: np.ndarray, grid):
        """Diagonal and off-diagonal of the (symmetric tridiagonal) Jacobian of the 1D
        right-hand side at `rho`: the stencil with its ghost cells plus ∂f/∂ρ."""
        const = self._const_bcs_1d(grid)
        if const is None or self.velocity is not None or grid.periodic[0]:
            raise ParameterError(
                "the stationary-state tools need a 1D grid, constant value/derivative "
                "boundary conditions and no advection velocity"
            )
        dx = grid.discretization[0]
        delta = self._delta_array(grid)
        inv2 = 1.0 / (dx * dx)
        diag = np.full(rho.shape, -2.0 * inv2) + (-3.0 * rho**2 + 2.0 * (1.0 + delta) * rho - delta)
        diag[0] += -inv2 if const[0] == 0 else inv2
        diag[-1] += -inv2 if const[2] == 0 else inv2
        return diag, np.full(rho.size - 1, inv2)

    def stationary_state(self, state: ScalarField, *, tol: float = 1e-12, max_iter: int = 30):
        """Newton's method for the stationary state of the *semi-discrete* equations
        (the same stencil and ghost cells as the time integration, 1D, no advection),
        started from `state`: the state a converged time run on this grid reaches, if it
        reaches the one nearest to `state`.

        Returns ``(rho_star, info)``; `info` holds ``converged`` (max |Newton step| ≤
        `tol` within `max_iter` steps), ``iterations``, ``first_step`` (max |first Newton
        step|: how far `state` is from it) and ``decay_rate`` γ = −(largest eigenvalue
        of the Jacobian at rho_star): γ > 0 means linearly stable, perturbations decay as
        e^{−γt}.
        """
        from scipy.linalg import solve_banded

        grid = state.grid
        rho = np.array(state.data, dtype=float)
        first, it, converged = math.nan, 0, False
        for it in range(1, max_iter + 1):
            diag, off = self._jacobian_1d(rho, grid)
            ab = np.zeros((3, rho.size))
            ab[0, 1:], ab[1], ab[2, :-1] = off, diag, off
            rate = self._rate_1d(rho, grid)
            try:
                step = solve_banded((1, 1), ab, -rate)
            except (np.linalg.LinAlgError, ValueError):
                break
            if not np.all(np.isfinite(step)):
                break
            rho += step
            size = float(np.max(np.abs(step)))
            if it == 1:
                first = size
            if size <= tol:
                converged = True
                break
        info = {
            "converged": converged,
            "iterations": it,
            "first_step": first,
            "decay_rate": self.decay_rate(rho, grid) if np.all(np.isfinite(rho)) else math.nan,
        }
        return ScalarField(grid, rho, label="rho"), info

    def _rate_1d(self, rho: np.ndarray, grid) -> np.ndarray:
        lo_kind, lo_val, hi_kind, hi_val = self._const_bcs_1d(grid)
        return _rhs_1d_const_bc(
            np.ascontiguousarray(rho, dtype=float),
            self._delta_array(grid),
            np.zeros((1, 1)),
            False,
            grid.discretization[0],
            lo_kind,
            lo_val,
            hi_kind,
            hi_val,
            np.empty(rho.shape),
        )

    def decay_rate(self, rho, grid=None) -> float:
        """γ = −(largest eigenvalue of the Jacobian of the 1D semi-discrete equations at
        `rho`, a ScalarField or an array on `grid`): the slowest relaxation rate near a
        stationary state (γ < 0: unstable)."""
        from scipy.linalg import eigh_tridiagonal

        if isinstance(rho, ScalarField):
            rho, grid = rho.data, rho.grid
        rho = np.asarray(rho, dtype=float)
        diag, off = self._jacobian_1d(rho, grid)
        top = eigh_tridiagonal(
            diag, off, eigvals_only=True, select="i", select_range=(rho.size - 1, rho.size - 1)
        )
        return float(-top[0])

    def check_state(self, state) -> str | None:
        data = state.data
        lo, hi = float(data.min()), float(data.max())
        if lo < -0.5 or hi > 1.5:
            return f"order parameter left its range [0, 1] (min {lo:.3g}, max {hi:.3g})"
        return None

    # -- right-hand sides ----------------------------------------------------------
    def evolution_rate(self, state: ScalarField, t: float = 0) -> ScalarField:
        """NumPy reference implementation of Eq. (op-eq1a)."""
        if isinstance(state, FieldCollection):
            raise TypeError("OrderParameterPDE evolves a single ScalarField")
        grid = state.grid
        self.validate_grid(grid)
        bc = self.bc_for(grid)
        delta = self._delta_array(grid)
        rho = state.data
        rate = state.laplace(bc=bc, args={"t": t}).data + op_reaction(rho, delta)
        v = self._velocity_array(grid)
        if v is not None:
            state = state.copy()
            state.set_ghost_cells(bc=bc, args={"t": t})
            full = state._data_full
            for ax in range(grid.num_axes):
                dx = grid.discretization[ax]
                sl_c = [slice(1, -1)] * grid.num_axes
                sl_m, sl_p = list(sl_c), list(sl_c)
                sl_m[ax] = slice(0, -2)
                sl_p[ax] = slice(2, None)
                back = (full[tuple(sl_c)] - full[tuple(sl_m)]) / dx
                fwd = (full[tuple(sl_p)] - full[tuple(sl_c)]) / dx
                rate -= np.where(v[ax] > 0, v[ax] * back, v[ax] * fwd)
        return ScalarField(grid, rate, label="evolution rate")

    def make_evolution_rate(self, state: ScalarField, backend):
        """Compiled right-hand side: ghost cells from py-pde's BC machinery, then a
        hand-written stencil (Laplacian + reaction + upwind advection). In 1D with
        constant value/derivative or periodic BCs (the defaults) the ghost cells are set
        inside one cached kernel, which saves most of the compile time of a solve."""
        grid = state.grid
        self.validate_grid(grid)
        bcs = grid.get_boundary_conditions(self.bc_for(grid))
        delta = self._delta_array(grid)
        v = self._velocity_array(grid)
        has_v = v is not None
        v = v if has_v else np.zeros((grid.num_axes,) + (1,) * grid.num_axes)
        full_shape = tuple(n + 2 for n in grid.shape)
        const = self._const_bcs_1d(grid)
        if const is not None:  # 1D, constant value/derivative BCs: one cached kernel
            dx = grid.discretization[0]
            lo_kind, lo_val, hi_kind, hi_val = const

            def rhs(state_data, t=0):
                return _rhs_1d_const_bc(
                    state_data,
                    delta,
                    v,
                    has_v,
                    dx,
                    lo_kind,
                    lo_val,
                    hi_kind,
                    hi_val,
                    np.empty_like(state_data),
                )

            return rhs
        set_ghosts = make_ghost_cell_setter(backend, bcs)
        if grid.num_axes == 1:
            dx = grid.discretization[0]

            def rhs(state_data, t=0):
                full = np.empty(full_shape)
                full[1:-1] = state_data
                set_ghosts(full, args={"t": t})
                return _rhs_1d(full, delta, v, has_v, dx, np.empty_like(state_data))

        else:
            dx, dy = grid.discretization

            def rhs(state_data, t=0):
                full = np.empty(full_shape)
                full[1:-1, 1:-1] = state_data
                set_ghosts(full, args={"t": t})
                return _rhs_2d(full, delta, v, has_v, dx, dy, np.empty_like(state_data))

        return rhs

    # -- the fused fixed-step path ----------------------------------------------------
    def _fused_args(self, grid):
        """Arguments of :func:`_euler_steps_1d` after the step count and dt, or None when
        the grid/BCs have no fused loop (2D, or a BC that is not a constant)."""
        const = self._const_bcs_1d(grid)
        if const is None:
            return None
        v = self._velocity_array(grid)
        has_v = v is not None
        v = v if has_v else np.zeros((1, 1))
        return (self._delta_array(grid), v, has_v, float(grid.discretization[0]), *const)

    def _kernel_args(self, state, what: str):
        """:meth:`_fused_args` of `state`'s grid, or a ParameterError naming `what` needs
        a 1D grid with constant BCs (the cached kernels' precondition)."""
        self.validate_grid(state.grid)
        args = self._fused_args(state.grid)
        if args is None:
            raise ParameterError(
                f"the {what} needs a 1D grid with constant value/derivative or periodic "
                "boundary conditions"
            )
        return args

    def make_fused_euler_steps(self, state, dt: float):
        """``advance(data, steps)``: `steps` explicit Euler steps ``data += dt·rate(data)``
        in place, in one cached compiled call (1D, constant BCs; the protocol of
        :class:`~pde_granular.numerics.solvers.fused_euler.FusedEulerSolver`)."""
        args = self._kernel_args(state, "fused Euler loop")
        dt = float(dt)

        def advance(data, steps):
            _euler_steps_1d(data, int(steps), dt, *args)

        return advance

    def make_kernel_rhs(self, state):
        """``rhs(state_data, t)``: the compiled right-hand side as a Python function calling
        the cached kernel :func:`_rhs_1d_const_bc` (1D, constant BCs; the protocol of
        :class:`~pde_granular.numerics.solvers.kernel_scipy.KernelScipySolver`)."""
        args = self._kernel_args(state, "kernel right-hand side")

        def rhs(state_data, t=0):
            return _rhs_1d_const_bc(state_data, *args, np.empty_like(state_data))

        return rhs

    def make_fused_rkf45_stepper(self, state):
        """``advance(data, t_start, t_end, dt, tolerance, dt_min, dt_max, stats) -> (t,
        next dt, steps, status)``: py-pde's adaptive Runge–Kutta–Fehlberg stepping in one
        cached compiled call (1D, constant BCs; the protocol of
        :class:`~pde_granular.numerics.solvers.fused_runge_kutta.FusedRungeKuttaSolver`
        with ``adaptive=True``)."""
        args = self._kernel_args(state, "fused Runge–Kutta loop")

        def advance(data, t_start, t_end, dt, tolerance, dt_min, dt_max, stats):
            return _rkf45_steps_1d(
                data, t_start, t_end, dt, tolerance, dt_min, dt_max, stats, *args
            )

        return advance

    def make_fused_rk4_steps(self, state, dt: float):
        """``advance(data, steps)``: `steps` classical Runge–Kutta steps in place, in one
        cached compiled call (1D, constant BCs; the protocol of
        :class:`~pde_granular.numerics.solvers.fused_runge_kutta.FusedRungeKuttaSolver`)."""
        args = self._kernel_args(state, "fused Runge–Kutta loop")
        dt = float(dt)

        def advance(data, steps):
            _rk4_steps_1d(data, int(steps), dt, *args)

        return advance

    def fused_solver(self, state, solver, dt, backend, **kwargs) -> str | None:
        """``"chute-fused-euler"`` (:meth:`make_fused_euler_steps`, the same scheme) for
        ``solver="euler"`` and ``"fused-runge-kutta"`` (:meth:`make_fused_rk4_steps`) for
        ``solver="runge-kutta"``, with a fixed dt, and ``"scipy-kernel"``
        (:meth:`make_kernel_rhs`) for ``solver="scipy"``, on a 1D grid with constant BCs
        (numba or auto backend), so that nothing is compiled per solve; else None."""
        from ..numerics.solvers.fused_euler import FusedEulerSolver
        from ..numerics.solvers.fused_runge_kutta import FusedRungeKuttaSolver
        from ..numerics.solvers.kernel_scipy import KernelScipySolver

        fused = {"euler": FusedEulerSolver.name, "runge-kutta": FusedRungeKuttaSolver.name}
        if (
            solver == "scipy"
            and backend in ("auto", "numba")
            and isinstance(state, ScalarField)
            and self._fused_args(state.grid) is not None
        ):
            return KernelScipySolver.name
        adaptive = bool(kwargs.get("adaptive", False))
        if (
            solver in fused
            and (dt is not None or adaptive)
            and (not adaptive or solver == "runge-kutta")
            and backend in ("auto", "numba")
            and isinstance(state, ScalarField)
            and self._fused_args(state.grid) is not None
        ):
            return fused[solver]
        return None
