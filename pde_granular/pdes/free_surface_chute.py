"""The order-parameter chute with a free surface: Eqs. (op-eq1), (vel), (j), (mass), (beta).

Sec. III of Aranson & Tsimring, PRE 65, 061303 (2002), without the single-mode reduction
of Sec. III B (that is :class:`~pde_granular.pdes.shallow_chute.ShallowChutePDE`); see
:class:`FreeSurfaceChutePDE`.
"""

from __future__ import annotations

import math

import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField

from ..errors import ParameterError, check_finite, check_positive, check_range
from ..numerics.free_surface_kernels import (
    OUTLET_CLOSED,
    OUTLET_FREE,
    OUTLETS_SEAM,
    column_integrals,
    column_limits,
    column_velocity,
    convection_fields,
    euler_steps,
    euler_steps_3d,
    layer_rate,
    padded_layer_rate,
    padded_layer_rate_3d,
)
from ..numerics.halo import make_ghost_cell_setter
from ..numerics.stencils import DERIVATIVE, PERIODIC, bc_codes
from .base import GranularPDE
from .shallow_chute import _vanleer

__all__ = ["FreeSurfaceChutePDE", "OUTLETS", "DEFAULT_SCHEME", "SCHEMES"]

#: the schemes and their order in dx of the h flux: both use second-order central
#: differences of R in (x, ξ) and midpoint column integrals; "central-donor-cell":
#: donor-cell faces of the h flux (first order in dx) + forward Euler; "second-order":
#: MUSCL faces of J (van Leer limiter) + SSP-RK2 (Heun), as the A–h chute's "second-order"
SCHEMES = {"central-donor-cell": 1, "second-order": 2}
#: the default scheme (notes/free-surface-chute.md compares the two)
DEFAULT_SCHEME = "central-donor-cell"

OUTLETS = {"closed": OUTLET_CLOSED, "free": OUTLET_FREE}

#: :meth:`FreeSurfaceChutePDE.run_fused` re-evaluates the stable step every this many
#: steps (the steepening avalanche front raises the mapped operator's stiffness ∝ h_x²)
RECHECK = 20

#: the convective term v·∇ρ of Eq. (op-eq1a): off, as the paper neglects it for shallow layers
DEFAULT_CONVECTION = False

#: boundary conditions of ρ on the (x, ξ) grid: ρ = 1 at the bottom (ξ = 0), ρ_ξ = 0 at
#: the free surface (ξ = 1); x periodic on a periodic grid, else ρ_x = 0
DEFAULT_RHO_BC = {"x": "auto_periodic_neumann", "y-": {"value": 1.0}, "y+": {"derivative": 0.0}}
#: the same on the 3D (x, y, ξ) grid (ξ is py-pde's "z"; y periodic or ρ_y = 0)
DEFAULT_RHO_BC_3D = {
    "x": "auto_periodic_neumann",
    "y": "auto_periodic_neumann",
    "z-": {"value": 1.0},
    "z+": {"derivative": 0.0},
}
#: boundary conditions of h (δ = δ0 − β h_x uses them): periodic or h_x = 0 at the ends
DEFAULT_H_BC = "auto_periodic_neumann"


class FreeSurfaceChutePDE(GranularPDE):
    r"""Order parameter ρ(x, [y,] z, t) in a layer of thickness h(x, [y,] t) on a sticky incline.

    **Equations** (scaled units of Eq. op-eq1a; z up, the bottom at ζ = 0, ζ = z + h the
    height above the bottom, the free surface at ζ = h):

    .. math::
        \partial_t\rho = \nabla^2\rho + \rho(1-\rho)(\rho-\delta),\quad
        \delta = \delta_0 - \beta\,\partial_x h                         \quad (op-eq1, beta)

        \partial_\zeta v_x = \mu (1-\rho)(h-\zeta),\ v_x(0) = 0,\quad
        J = \int_0^h v_x\,d\zeta = \mu\int_0^h (h-\zeta)^2 (1-\rho)\,d\zeta    \quad (vel, j)

        \partial_t h = -\partial_x J                                        \quad (mass)

    with ρ = 1 at the bottom and ρ_z = 0 at the free surface. Eq. (vel) is the paper's
    ∂z v_x = −μ(1−ρ)z with z ∈ [−h, 0] (−z = h − ζ the depth below the surface);
    integrating v_x once more by parts gives Eq. (j), J = μ∫ z²(1−ρ) dz (the paper's
    form is right; for 1 − ρ = A cos(πz/2h) it gives J = αh³A with α = 2μ(π²−8)/π³ of
    Eq. conser, docs/paper-notes.md). J ≥ 0: grains flow downhill (+x). The convective
    term v·∇ρ of Eq. (op-eq1a) is optional (``convection``, off by default as in the
    paper for shallow layers; its relative size is ᾱh² ≈ 0.15 μ h², paper-notes item 11,
    1.8 at μ = 0.4, h = 5.5 — it matters for thick or fast layers).

    **Terrain-following coordinate.** ξ = ζ/h(x, t) ∈ [0, 1] maps the layer on a fixed
    rectangle; ρ(x, ζ, t) = R(x, ξ, t). With ξ_x|ζ = −ξ h_x/h, ξ_ζ = 1/h and
    ξ_t|ζ = −ξ h_t/h:

    .. math::
        \rho_x = R_x - \xi\frac{h_x}{h}R_\xi,\qquad \rho_\zeta = R_\xi/h,

        \nabla^2\rho = R_{xx} - 2\xi\frac{h_x}{h}R_{x\xi}
            + \frac{1+\xi^2 h_x^2}{h^2}R_{\xi\xi}
            + \xi\Big(\frac{2h_x^2}{h^2}-\frac{h_{xx}}{h}\Big)R_\xi,

        \partial_t R|_\xi = \partial_t\rho|_\zeta + \xi\frac{h_t}{h}R_\xi .

    The last term is the ∂t|fixed-ξ correction: a point of fixed ξ moves with the
    surface. It vanishes at the bottom (ξ = 0) and at the surface (R_ξ = 0), so the layer
    gains (h_t > 0) or loses (h_t < 0) material *with the surface value* ρ(x, h): the
    new top of the column is continued with zero slope, the rest is stretched
    uniformly. In ξ, J = μh³∫_0^1 (1−R)(1−ξ)² dξ and v_x = μh²∫_0^ξ (1−R)(1−ξ') dξ'.
    The surface condition is ρ_ζ = 0 (R_ξ = 0): the paper's ρ_z = 0 for a surface of
    small slope (|h_x| ≪ 1, as Eq. beta assumes).

    **3D** (x, y, ξ) grid (``make_grid(W=..., ny=...)``): h(x, y, t), ρ(x, y, ζ, t) =
    R(x, y, ξ, t), ξ = ζ/h; the metric terms of x and y add (a = h_x/h, c = h_y/h):

    .. math::
        \nabla^2\rho = R_{xx} + R_{yy} - 2\xi(a R_{x\xi} + c R_{y\xi})
            + \frac{1 + \xi^2 (h_x^2 + h_y^2)}{h^2} R_{\xi\xi}
            + \xi\Big(\frac{2(h_x^2 + h_y^2)}{h^2} - \frac{h_{xx} + h_{yy}}{h}\Big) R_\xi,

    δ = δ0 − β ∂x h (the incline's slope is along x), and Eq. (mass) *as printed*,
    ∂t h = −∂x J, with J of Eq. (j) per column: the paper argues v_y ≪ v_x (the
    driving force is along x), so the lateral flux of Eq. (mass0) is dropped. y is
    periodic (default) or a wall with ρ_y = h_y = 0. No convection option in 3D.

    **Distributed runs**: :meth:`make_evolution_rate` takes its ghost cells from
    py-pde's ghost-cell setter, so ``solve(..., solver="explicit_mpi",
    decomposition=[n, 1])`` (2D) or ``[n, m, 1]`` (3D) splits the surface directions
    while columns stay whole; :meth:`run_fused` is serial.

    **Discretisation** (``DEFAULT_SCHEME``): cell-centred (x, ξ) grid, second-order
    central differences for every derivative of R (ghost cells from the BCs, also at the
    corners for R_xξ), h_x and h_xx central; column integrals by the midpoint rule
    (second order); ∂t h = −(F_{i+½} − F_{i−½})/dx with donor-cell faces F_{i+½} = J_i
    (flux form: Σ h dx changes only by the boundary fluxes, to round-off). At x = 0 the
    face carries the influx `J_in`; at x = L the outlet is ``"closed"`` (F = 0) or
    ``"free"`` (F = J_{N−1}); a periodic grid wraps. Forward Euler in time.
    ``scheme="second-order"``: the face value is the upwind column's J extrapolated with
    the van Leer limited slope, F_{i+½} = J_i + ½ vanleer(J_i − J_{i−1}, J_{i+1} − J_i)
    (MUSCL; second order in dx where h is smooth, no new extrema at the steep fronts), and
    the fused step is SSP-RK2 (Heun); py-pde's solvers integrate that rate with their own
    stepping. It needs two ghost columns at an MPI seam and is refused under
    ``explicit_mpi``.

    **State layout**: a :class:`~pde.fields.FieldCollection` ``[rho, h]`` of two
    :class:`~pde.fields.ScalarField` on one 2D :class:`~pde.grids.CartesianGrid`
    (x, ξ) = [0, L] × [0, 1] (axis 1, py-pde's "y", is ξ). ``h`` is stored constant along
    ξ (every row of a column holds the column's thickness; its rate is the same on every
    row, so it stays constant under every solver); the model reads column values from
    row 0. Storage, trackers and resume see an ordinary two-field collection;
    ``check_state`` flags an h that is not constant along ξ.

    Parameters
    ----------
    delta0 : float
        δ0, the value of δ of the flat layer (Eq. beta).
    beta : float
        β = 1/(φ1 − φ0) ≥ 0 (Eq. beta).
    mu : float
        μ = g sin φ/η > 0 (Eq. vel); α = 2μ(π²−8)/π³ is the A–h system's flux
        coefficient.
    J_in : float
        influx at the inlet face x = 0 (ignored on a periodic grid), ≥ 0.
    outlet : {"closed", "free"}
        the face x = L: no flux, or free outflow F = J of the last column.
    bc : "auto" or dict
        py-pde BCs of ρ on the (x, ξ) grid; "auto" = ``DEFAULT_RHO_BC`` (ρ = 1 at ξ = 0,
        ρ_ξ = 0 at ξ = 1, x periodic or ρ_x = 0). Values are in the mapped coordinate
        (a derivative is ∂ξ). The x side must be periodic or a zero derivative.
    h_min, h_max : float
        the range of thickness the explicit step limit :meth:`stable_dt` is computed for
        when no state is given; ``check_state`` reports a layer that leaves it.
    convection : bool
        add −v·∇ρ (Eq. op-eq1a) with v_z from incompressibility, ∂x v_x + ∂ζ v_ζ = 0,
        v_ζ(0) = 0. In ξ it is −V R_x + (Q_x/h) R_ξ with V = v_x and Q = ∫_0^ζ v_x dζ'
        (the metric parts cancel; at the surface Q_x = J_x = −h_t, so with the ∂t|ξ
        correction no ρ crosses ξ = 1: the kinematic condition). First-order upwind
        (with either scheme). Default ``DEFAULT_CONVECTION`` (False).
    scheme : {"central-donor-cell", "second-order"}
        the h flux and time step (``SCHEMES``, Discretisation above); default
        ``DEFAULT_SCHEME``.
    """

    field_names = ("rho", "h")
    initial_kinds = ("static", "fluid", "mode", "solid")

    def __init__(
        self,
        delta0: float = 1.2,
        beta: float = 0.25,
        mu: float = 0.4,
        *,
        J_in: float = 0.0,
        outlet: str = "closed",
        bc="auto",
        h_min: float = 1.0,
        h_max: float = 20.0,
        convection: bool = DEFAULT_CONVECTION,
        scheme: str = DEFAULT_SCHEME,
    ):
        """Set the parameters (see the class docstring); nothing is compiled here."""
        super().__init__()
        self.delta0 = check_finite("delta0", delta0)
        self.beta = check_positive("beta", beta, allow_zero=True)
        self.mu = check_positive("mu", mu)
        self.J_in = check_positive("J_in", J_in, allow_zero=True)
        if outlet not in OUTLETS:
            raise ParameterError(f"outlet={outlet!r}; allowed: {', '.join(OUTLETS)}")
        self.outlet = outlet
        self.h_min = check_positive("h_min", h_min)
        self.h_max = check_range("h_max", h_max, self.h_min, 1e4, low_inclusive=False)
        self.bc_spec = bc
        if not isinstance(convection, (bool, np.bool_)):
            raise ParameterError(f"convection must be True or False, got {convection!r}")
        self.convection = bool(convection)
        if scheme not in SCHEMES:
            raise ParameterError(f"scheme={scheme!r}; allowed: {', '.join(SCHEMES)}")
        self.scheme = scheme
        self.order = SCHEMES[scheme]
        self._store_spec(
            delta0=delta0, beta=beta, mu=mu, J_in=J_in, outlet=outlet, bc=bc, h_min=h_min,
            h_max=h_max, convection=self.convection, scheme=scheme,
        )  # fmt: skip

    # -- description ---------------------------------------------------------------
    @property
    def bc(self) -> dict:
        """The BCs that are applied: ``{"rho": ..., "h": ...}`` (py-pde vocabulary)."""
        return {
            "rho": DEFAULT_RHO_BC if self.bc_spec == "auto" else self.bc_spec,
            "h": DEFAULT_H_BC,
        }

    def bc_for(self, grid) -> dict:
        """:attr:`bc` for `grid`: on a 3D (x, y, ξ) grid "auto" is ``DEFAULT_RHO_BC_3D``."""
        out = self.bc
        if grid.num_axes == 3 and self.bc_spec == "auto":
            out["rho"] = DEFAULT_RHO_BC_3D
        return out

    @property
    def expression(self) -> str:
        return (
            f"∂t ρ = ∇²ρ + ρ(1−ρ)(ρ−δ), δ = {self.delta0:g} − {self.beta:g} ∂x h; "
            f"∂t h = −∂x J, J = {self.mu:g} ∫ (h−ζ)²(1−ρ) dζ (mapped to ξ = ζ/h)"
        )

    # -- grid and states -----------------------------------------------------------
    @staticmethod
    def make_grid(
        *,
        L: float = 100.0,
        nx: int = 100,
        nz: int = 16,
        periodic: bool = False,
        W: float | None = None,
        ny: int | None = None,
        periodic_y: bool = True,
    ) -> CartesianGrid:
        """The (x, ξ) grid [0, L] × [0, 1] with nx × nz cells (x periodic if asked); with
        `W` and `ny` the 3D (x, y, ξ) grid [0, L] × [0, W] × [0, 1] (y periodic unless
        ``periodic_y=False``, then ρ_y = h_y = 0 at the side walls)."""
        L = check_positive("L", L)
        nx = int(check_range("nx", nx, 1, 1e7))
        nz = int(check_range("nz", nz, 2, 1e5))
        if (W is None) != (ny is None):
            raise ParameterError("W and ny: give both (a 3D grid) or neither (2D)")
        if W is None:
            return CartesianGrid([[0.0, L], [0.0, 1.0]], [nx, nz], periodic=[bool(periodic), False])
        W = check_positive("W", W)
        ny = int(check_range("ny", ny, 1, 1e7))
        return CartesianGrid(
            [[0.0, L], [0.0, W], [0.0, 1.0]],
            [nx, ny, nz],
            periodic=[bool(periodic), bool(periodic_y), False],
        )

    def _check_grid(self, grid) -> None:
        if not isinstance(grid, CartesianGrid) or grid.num_axes not in (2, 3):
            raise ParameterError(
                "FreeSurfaceChutePDE needs the (x, ξ) or (x, y, ξ) CartesianGrid of "
                f"make_grid, got {type(grid).__name__} with "
                f"{getattr(grid, 'num_axes', '?')} axes"
            )
        if grid.num_axes == 3 and self.convection:
            raise ParameterError("convection: not available on the 3D (x, y, ξ) grid")
        lo, hi = grid.axes_bounds[-1]
        if abs(lo) > 1e-12 or abs(hi - 1.0) > 1e-12 or grid.periodic[-1]:
            raise ParameterError(
                f"the last axis must be ξ ∈ [0, 1], not periodic (got [{lo:g}, {hi:g}])"
            )

    def initial_state(
        self,
        grid,
        kind: str = "static",
        *,
        h0: float = 5.0,
        bump: float = 0.0,
        bump_position: float | None = None,
        bump_width: float = 5.0,
        amplitude: float = 0.05,
        wavenumber: float = 0.0,
        bump_position_y: float | None = None,
    ) -> FieldCollection:
        """Initial states on the (x, ξ) grid, all with h = h0:

        ``static`` the static layer ρ = 1 plus the localized perturbation of the A–h
            scenes, 1 − ρ = A(x) sin(πξ/2) (= A cos(πz/2h), Eq. form1) with the Gaussian
            A = bump·exp(−(x−x0)²/(2 w²)), x0 = `bump_position` (default L/4), w =
            `bump_width` (bump = 0: the unperturbed static layer);
        ``fluid`` the uniformly fluidized start ρ = e^{−hξ} (ρ = 1 at the bottom; in the
            basin of the lower, stable branch of the stationary flows);
        ``mode`` 1 − ρ = `amplitude`·sin(πξ/2)·cos(k x), k = `wavenumber` (the linear
            mode of Eq. lambda0 with an x-mode; not clipped to ρ ≤ 1, so that it stays
            one Fourier mode);
        ``solid`` ρ = 1 and 1 − ρ = `amplitude`·sin(πξ/2) (the δ > 1 start).

        On a 3D (x, y, ξ) grid the ``static`` bump is the round Gaussian
        exp(−((x−x0)² + (y−y0)²)/(2w²)), y0 = `bump_position_y` (default W/2).
        """
        self._check_grid(grid)
        h0 = check_range("h0", h0, 0.0, 1e4, low_inclusive=False)
        x = grid.cell_coords[..., 0]
        xi = grid.cell_coords[..., -1]
        shape = np.sin(0.5 * np.pi * xi)
        if kind == "static":
            bump = check_range("bump", bump, 0.0, 1.0)
            w = check_positive("bump_width", bump_width)
            (x0, x1) = grid.axes_bounds[0]
            pos = x0 + 0.25 * (x1 - x0) if bump_position is None else float(bump_position)
            r2 = (x - pos) ** 2
            if grid.num_axes == 3:
                (y0, y1) = grid.axes_bounds[1]
                py = 0.5 * (y0 + y1) if bump_position_y is None else float(bump_position_y)
                r2 = r2 + (grid.cell_coords[..., 1] - py) ** 2
            A = bump * np.exp(-r2 / (2.0 * w * w))
            rho = 1.0 - A * shape
        elif kind == "fluid":
            rho = np.exp(-h0 * xi)
        elif kind == "mode":
            amplitude = check_range("amplitude", amplitude, 0.0, 1.0)
            k = check_finite("wavenumber", wavenumber)
            rho = 1.0 - amplitude * shape * np.cos(k * x)
        elif kind == "solid":
            amplitude = check_range("amplitude", amplitude, 0.0, 1.0)
            rho = 1.0 - amplitude * shape
        else:
            raise ParameterError(
                f"unknown initial state kind {kind!r}; allowed: {', '.join(self.initial_kinds)}"
            )
        if kind != "mode":
            rho = np.clip(rho, 0.0, 1.0)
        return FieldCollection(
            [
                ScalarField(grid, rho, label="rho"),
                ScalarField(grid, np.full(grid.shape, h0), label="h"),
            ]
        )

    # -- checks ----------------------------------------------------------------------
    def _codes(self, grid):
        """(x_kind, lo_kind, lo_val, hi_kind, hi_val) of the BCs on `grid`."""
        bc = self.bc_for(grid)["rho"]
        try:
            xk, xlv, xhk, xhv = bc_codes(grid, bc, 0)
            lk, lv, hk, hv = bc_codes(grid, bc, grid.num_axes - 1)
            for ax in range(1, grid.num_axes - 1):  # y of a 3D grid
                yk, ylv, yhk, yhv = bc_codes(grid, bc, ax)
                if yk != PERIODIC and not (yk == yhk == DERIVATIVE and ylv == yhv == 0.0):
                    raise ValueError("the y sides of rho must be periodic or a zero derivative")
        except ValueError as err:
            raise ParameterError(f"bc: {err}") from None
        if xk != PERIODIC and not (xk == xhk == DERIVATIVE and xlv == xhv == 0.0):
            raise ParameterError("bc: the x sides of rho must be periodic or a zero derivative")
        return xk, lk, lv, hk, hv

    def stable_dt(self, grid, state=None, safety: float = 0.9) -> float:
        """Explicit-Euler limit on `grid`: `safety`/(2/dx² + 2c/dξ² + |b|/(dx dξ) + 1 +
        |δ|) with c = (1 + h_x²)/h², b = 2|h_x|/h (the mapped Laplacian and the
        reaction), and the donor-cell limit dx/max ∂J/∂h of the h flux.

        ∂J/∂h = 3μh²∫(1−ρ)(1−ξ)²dξ ≤ μh² at fixed ρ(ξ), whatever ρ is. Without `state`:
        for every layer with h_min ≤ h ≤ h_max and |h_x| ≤ 1 (what the runner's
        ``check_dt`` uses). With `state`: the limit for the thickness range and the
        steepest slope of that state, valid while the layer has not moved much —
        :meth:`run_fused` re-evaluates it in every chunk (a sudden fluidization needs
        no re-evaluation: the flux bound holds for any ρ)."""
        self._check_grid(grid)
        if grid.num_axes == 3:
            return self._stable_dt_3d(grid, state, safety)
        dx = grid.discretization[0]
        dxi = 1.0 / grid.shape[1]
        if state is not None:
            R, H = self.columns(state)
            return self._stable_dt_columns(H, dx, dxi, safety, R)
        hx = 1.0
        speed = self.mu * self.h_max**2
        c = (1.0 + hx * hx) / self.h_min**2
        b = 2.0 * hx / self.h_min
        delta_max = abs(self.delta0) + self.beta * hx
        if self.convection:
            delta_max += self.mu * self.h_max**2 * (0.5 / dx + 1.0 / dxi)
        lim = safety / (2.0 / dx**2 + 2.0 * c / dxi**2 + b / (dx * dxi) + 1.0 + delta_max)
        return min(lim, safety * dx / speed) if speed > 0 else lim

    def _stable_dt_3d(self, grid, state, safety) -> float:
        """:meth:`stable_dt` on the (x, y, ξ) grid: 2/dy² and h_y join the 2D bound."""
        if state is None:
            H = np.array([[self.h_min, self.h_max]])
            return self._stable_dt_surface(H, grid, safety, slope=1.0)
        return self._stable_dt_surface(np.asarray(state[1].data[..., 0], float), grid, safety)

    def _stable_dt_surface(self, H, grid, safety, slope=None) -> float:
        """The 3D step limit for the column thicknesses `H` (nx, ny): the coefficients
        c = (1 + |∇h|²)/h² and b = 2|∇h|/h of the mapped operator per column (the
        Gershgorin bound of a row uses its own column's coefficients; a global max of
        |∇h| over a global min of h, as before, was ~5× too strict at an avalanche front),
        or for every layer with h_min ≤ h ≤ h_max and |∇h| ≤ `slope`."""
        dx, dy = grid.discretization[:2]
        dxi = 1.0 / grid.shape[2]
        if not float(H.min()) > 0:
            return 0.0
        if slope is None:
            gx = np.gradient(H, dx, axis=0) if H.shape[0] > 1 else 0 * H
            gy = np.gradient(H, dy, axis=1) if H.shape[1] > 1 else 0 * H
            g = np.hypot(gx, gy)
            c = float(np.max((1.0 + g * g) / (H * H)))
            b = float(np.max(2.0 * g / H))
            g = float(np.max(g))
        else:
            g = slope
            c = (1.0 + g * g) / float(H.min()) ** 2
            b = 2.0 * g / float(H.min())
        hmax = float(H.max())
        delta_max = abs(self.delta0) + self.beta * g
        lim = safety / (
            2.0 / dx**2 + 2.0 / dy**2 + 2.0 * c / dxi**2 + b / (dx * dxi) + b / (dy * dxi)
            + 1.0 + delta_max
        )  # fmt: skip
        return min(lim, safety * dx / (self.mu * hmax**2))

    def _stable_dt_columns(self, H, dx, dxi, safety, R=None) -> float:
        """:meth:`stable_dt` for the column thicknesses `H`, c and b per column (and, with
        convection, the upwind limit of V and Q_x/h of the ρ columns `R`)."""
        if not float(H.min()) > 0:  # (also a NaN)
            return 0.0
        _, hmax, gmax, c, b = column_limits(np.ascontiguousarray(H, dtype=float), dx)
        adv = 0.0
        if self.convection:
            if R is None:  # v_x ≤ μh²/2 and |Q_x/h| ≤ μh² for |h_x| ≤ 1
                adv = self.mu * hmax**2 * (0.5 / dx + 1.0 / dxi)
            else:
                V, Q = convection_fields(R, H, self.mu, np.empty_like(R), np.empty_like(R))
                qx = np.gradient(Q, dx, axis=0) if H.size > 1 else np.zeros_like(Q)
                adv = 2.0 * (
                    float(np.max(np.abs(V))) / dx + float(np.max(np.abs(qx) / H[:, None])) / dxi
                )
        speed = self.mu * hmax**2  # ∂J/∂h = 3μh²I ≤ μh² (I ≤ 1/3)
        delta_max = abs(self.delta0) + self.beta * gmax
        lim = safety / (2.0 / dx**2 + 2.0 * c / dxi**2 + b / (dx * dxi) + 1.0 + delta_max + adv)
        return min(lim, safety * dx / speed)

    def check_state(self, state) -> str | None:
        rho, h = state
        H = h.data
        lo, hi = float(rho.data.min()), float(rho.data.max())
        if lo < -0.5 or hi > 1.5:
            return f"order parameter left its range [0, 1] (min {lo:.3g}, max {hi:.3g})"
        if float(H.min()) < self.h_min or float(H.max()) > self.h_max:
            return (
                f"thickness left [h_min, h_max] = [{self.h_min:g}, {self.h_max:g}] "
                f"(min {H.min():.4g}, max {H.max():.4g}): the step limit was set for that range"
            )
        if np.any(H != H[..., :1]):
            return "h is not constant along ξ (state layout: one thickness per column)"
        return None

    def jacobian_sparsity(self, state):
        """Pattern of d(rate)/d(state) on the flattened (2, nx, nz) state: ρ couples to its
        9-point (x, ξ) neighbourhood and to h of columns i−2 … i+2 (h_x, h_xx, and h_t
        through J of the neighbours), h of column i to all ρ and h of columns i−1, i."""
        import scipy.sparse as sp

        if state.grid.num_axes != 2:
            raise ParameterError("jacobian_sparsity: only on the 2D (x, ξ) grid")
        nx, nz = state.grid.shape
        periodic = state.grid.periodic[0]
        n = nx * nz
        rows, cols = [], []

        def col(i):
            return i % nx if periodic else min(max(i, 0), nx - 1)

        for i in range(nx):
            for j in range(nz):
                r = i * nz + j
                for di in (-1, 0, 1):
                    for dj in (-1, 0, 1):
                        jj = j + dj
                        if 0 <= jj < nz:
                            rows.append(r), cols.append(col(i + di) * nz + jj)
                for di in (-2, -1, 0, 1, 2):  # h of the columns around; ρ of i±1 via h_t
                    for jj in range(nz):
                        rows.append(r), cols.append(n + col(i + di) * nz + jj)
                    if abs(di) <= 1:
                        for jj in range(nz):
                            rows.append(r), cols.append(col(i + di) * nz + jj)
                for di in (-1, 0):
                    for jj in range(nz):
                        rows.append(n + r), cols.append(col(i + di) * nz + jj)
                        rows.append(n + r), cols.append(n + col(i + di) * nz + jj)
        m = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * n, 2 * n))
        m.data[:] = 1.0
        return m

    # -- diagnostics -----------------------------------------------------------------
    @staticmethod
    def columns(state):
        """(R, H): ρ as a C-contiguous (nx, [ny,] nz) array and h per column (nx, [ny])."""
        return (
            np.ascontiguousarray(state[0].data, dtype=float),
            np.ascontiguousarray(state[1].data[..., 0], dtype=float),
        )

    def flux(self, state) -> np.ndarray:
        """J per column, Eq. (j): μ h³ ∫_0^1 (1−ρ)(1−ξ)² dξ (midpoint rule)."""
        R, H = self.columns(state)
        if R.ndim == 3:
            xi = (np.arange(R.shape[2]) + 0.5) / R.shape[2]
            return self.mu * H**3 * np.sum((1.0 - R) * (1.0 - xi) ** 2, axis=2) / R.shape[2]
        return self.mu * H**3 * column_integrals(R, np.empty(H.size))

    def velocity(self, state) -> np.ndarray:
        """v_x(x_i, ξ_j) of Eq. (vel), shape (nx, nz)."""
        R, H = self.columns(state)
        return column_velocity(R, H, self.mu, np.empty_like(R))

    @staticmethod
    def mass(state) -> float:
        """Σ h dx (2D: the grain volume per unit width; 3D: Σ h dx dy, the volume),
        conserved up to boundary fluxes."""
        d = state.grid.discretization[:-1]
        return float(np.sum(state[1].data[..., 0]) * np.prod(d))

    @staticmethod
    def surface_value(state) -> np.ndarray:
        """ρ at the free surface per column (ghost cell of ρ_ξ = 0: the top cell's value;
        second order since the slope vanishes there)."""
        return np.asarray(state[0].data[..., -1], float)

    @staticmethod
    def mode_amplitude(state) -> np.ndarray:
        """Projection of 1 − ρ on the mode sin(πξ/2) = cos(πz/2h) of Eq. (form1):
        A = 2∫_0^1 (1−ρ) sin(πξ/2) dξ per column (the A of the A–h system)."""
        nz = state.grid.shape[-1]
        xi = (np.arange(nz) + 0.5) / nz
        return 2.0 * np.sum((1.0 - state[0].data) * np.sin(0.5 * np.pi * xi), axis=-1) / nz

    # -- right-hand sides --------------------------------------------------------------
    def evolution_rate(self, state: FieldCollection, t: float = 0) -> FieldCollection:
        """NumPy reference: ghost cells from py-pde's BC machinery, the mapped operator
        of the class docstring written with array slices."""
        grid = state.grid
        self._check_grid(grid)
        if grid.num_axes == 3:
            return self._evolution_rate_3d(state, t)
        rho, hf = state
        bc = self.bc
        nx, nz = grid.shape
        dx = grid.discretization[0]
        dxi = 1.0 / nz
        xi = grid.axes_coords[1][None, :]
        r = rho.copy()
        r.set_ghost_cells(bc=bc["rho"], args={"t": t})
        full = r._data_full
        R = full[1:-1, 1:-1]
        r_xx = (full[:-2, 1:-1] - 2 * R + full[2:, 1:-1]) / dx**2
        r_zz = (full[1:-1, :-2] - 2 * R + full[1:-1, 2:]) / dxi**2
        r_z = (full[1:-1, 2:] - full[1:-1, :-2]) / (2 * dxi)
        # ∂x of R_ξ: R_ξ carries the x rule of R (periodic wrap or zero x-derivative)
        dz = ScalarField(grid, r_z)
        dz.set_ghost_cells(bc={"x": "auto_periodic_neumann", "y": "auto_periodic_neumann"})
        dzf = dz._data_full
        r_xz = (dzf[2:, 1:-1] - dzf[:-2, 1:-1]) / (2 * dx)
        hh = hf.copy()
        hh.set_ghost_cells(bc={"x": bc["h"], "y": "auto_periodic_neumann"})
        hfull = hh._data_full[:, 1]  # column values with their x ghosts
        H = hfull[1:-1]
        hx = (hfull[2:] - hfull[:-2]) / (2 * dx)
        hxx = (hfull[2:] - 2 * H + hfull[:-2]) / dx**2
        J = self.mu * H**3 * np.sum((1.0 - R) * (1.0 - xi) ** 2, axis=1) * dxi
        ht = -np.diff(self._faces(J, grid.periodic[0]), axis=0) / dx
        a, b = (hx / H)[:, None], (hxx / H)[:, None]
        delta = (self.delta0 - self.beta * hx)[:, None]
        lap = (
            r_xx
            - 2 * xi * a * r_xz
            + (1.0 / H[:, None] ** 2 + xi**2 * a**2) * r_zz
            + xi * (2 * a**2 - b) * r_z
        )
        rate_r = lap + R * (1 - R) * (R - delta) + xi * (ht / H)[:, None] * r_z
        if self.convection:  # −V R_x + (Q_x/h) R_ξ, upwind (class docstring)
            w_ = 1.0 - R
            cum = np.cumsum(w_ * (1.0 - xi), axis=1) * dxi - w_ * (1.0 - xi) * dxi
            half = 0.5 * dxi * (1.0 - xi + 0.25 * dxi)
            V = self.mu * H[:, None] ** 2 * (cum + w_ * half)
            Q = H[:, None] * (np.cumsum(V, axis=1) * dxi - 0.5 * dxi * V)
            qf = ScalarField(grid, Q)
            qf.set_ghost_cells(bc={"x": "auto_periodic_neumann", "y": "auto_periodic_neumann"})
            w = -(qf._data_full[2:, 1:-1] - qf._data_full[:-2, 1:-1]) / (2 * dx) / H[:, None]
            back_x = (R - full[:-2, 1:-1]) / dx
            fwd_x = (full[2:, 1:-1] - R) / dx
            back_z = (R - full[1:-1, :-2]) / dxi
            fwd_z = (full[1:-1, 2:] - R) / dxi
            rate_r = rate_r - np.where(V > 0, V * back_x, V * fwd_x)
            rate_r = rate_r - np.where(w > 0, w * back_z, w * fwd_z)
        rate_h = np.repeat(ht[:, None], nz, axis=1)
        return FieldCollection(
            [ScalarField(grid, rate_r, label="rho rate"), ScalarField(grid, rate_h, label="h rate")]
        )

    def _faces(self, J, periodic: bool) -> np.ndarray:
        """NumPy face fluxes F_{i+½}, i = −1 … nx−1, of the column fluxes J (nx[, ny]):
        donor cell, or MUSCL with the van Leer slope (``scheme="second-order"``)."""
        F = np.empty((J.shape[0] + 1, *J.shape[1:]))
        if self.order == 2:
            ends = (J[-1:], J[:1]) if periodic else (J[:1], J[-1:])
            Jg = np.concatenate([ends[0], J, ends[1]])
            F[1:] = J + 0.5 * _vanleer(J - Jg[:-2], Jg[2:] - J)
        else:
            F[1:] = J
        if periodic:
            F[0] = F[-1]
        else:
            F[0] = self.J_in
            if self.outlet != "free":
                F[-1] = 0.0
        return F

    def _evolution_rate_3d(self, state: FieldCollection, t: float = 0) -> FieldCollection:
        """NumPy reference on the (x, y, ξ) grid (kernel: ``padded_layer_rate_3d``)."""
        grid = state.grid
        rho, hf = state
        bc = self.bc_for(grid)
        nx, ny, nz = grid.shape
        dx, dy = grid.discretization[:2]
        dxi = 1.0 / nz
        xi = grid.axes_coords[2][None, None, :]
        r = rho.copy()
        r.set_ghost_cells(bc=bc["rho"], args={"t": t})
        full = r._data_full
        R = full[1:-1, 1:-1, 1:-1]
        r_xx = (full[:-2, 1:-1, 1:-1] - 2 * R + full[2:, 1:-1, 1:-1]) / dx**2
        r_yy = (full[1:-1, :-2, 1:-1] - 2 * R + full[1:-1, 2:, 1:-1]) / dy**2
        r_zz = (full[1:-1, 1:-1, :-2] - 2 * R + full[1:-1, 1:-1, 2:]) / dxi**2
        r_z = (full[1:-1, 1:-1, 2:] - full[1:-1, 1:-1, :-2]) / (2 * dxi)
        dz = ScalarField(grid, r_z)  # R_ξ carries the x and y rules of R
        dz.set_ghost_cells(bc="auto_periodic_neumann")
        dzf = dz._data_full
        r_xz = (dzf[2:, 1:-1, 1:-1] - dzf[:-2, 1:-1, 1:-1]) / (2 * dx)
        r_yz = (dzf[1:-1, 2:, 1:-1] - dzf[1:-1, :-2, 1:-1]) / (2 * dy)
        hh = hf.copy()
        hh.set_ghost_cells(bc={"x": bc["h"], "y": "auto_periodic_neumann", "z": "derivative"})
        hfull = hh._data_full[:, :, 1]
        H = hfull[1:-1, 1:-1]
        hx = (hfull[2:, 1:-1] - hfull[:-2, 1:-1]) / (2 * dx)
        hy = (hfull[1:-1, 2:] - hfull[1:-1, :-2]) / (2 * dy)
        hxx = (hfull[2:, 1:-1] - 2 * H + hfull[:-2, 1:-1]) / dx**2
        hyy = (hfull[1:-1, 2:] - 2 * H + hfull[1:-1, :-2]) / dy**2
        J = self.mu * H**3 * np.sum((1.0 - R) * (1.0 - xi) ** 2, axis=2) * dxi
        ht = -np.diff(self._faces(J, grid.periodic[0]), axis=0) / dx
        a, c = (hx / H)[..., None], (hy / H)[..., None]
        b = ((hxx + hyy) / H)[..., None]
        g2 = a**2 + c**2
        delta = (self.delta0 - self.beta * hx)[..., None]
        lap = (
            r_xx
            + r_yy
            - 2 * xi * (a * r_xz + c * r_yz)
            + (1.0 / H[..., None] ** 2 + xi**2 * g2) * r_zz
            + xi * (2 * g2 - b) * r_z
        )
        rate_r = lap + R * (1 - R) * (R - delta) + xi * (ht / H)[..., None] * r_z
        rate_h = np.repeat(ht[..., None], nz, axis=2)
        return FieldCollection(
            [ScalarField(grid, rate_r, label="rho rate"), ScalarField(grid, rate_h, label="h rate")]
        )

    def _kernel_args(self, grid):
        xk, lk, lv, hk, hv = self._codes(grid)
        return (
            grid.discretization[0],
            xk,
            lk,
            lv,
            hk,
            hv,
            self.delta0,
            self.beta,
            self.mu,
            self.J_in,
            OUTLETS[self.outlet],
            1 if self.convection else 0,
            self.order,
        )

    def rate_arrays(self, R, H, grid, mapping: bool = True):
        """The compiled right-hand side on column arrays: (rate of R (nx, [ny,] nz), rate
        of H (nx, [ny])). ``mapping=False`` drops the metric terms (2D, for the tests)."""
        self._check_grid(grid)
        R = np.ascontiguousarray(R, dtype=float)
        H = np.ascontiguousarray(H, dtype=float)
        if grid.num_axes == 3:  # (nx, ny, nz), serial ghost columns (wrap or edge copy)
            if not mapping:
                raise ParameterError("mapping=False: only on the 2D (x, ξ) grid")
            _, lk, lv, hk, hv = self._codes(grid)
            px, py = grid.periodic[0], grid.periodic[1]
            Rp = np.pad(R, [(1, 1), (0, 0), (0, 0)], "wrap" if px else "edge")
            Rp = np.pad(Rp, [(0, 0), (1, 1), (0, 0)], "wrap" if py else "edge")
            Hp = np.pad(H, [(1, 1), (0, 0)], "wrap" if px else "edge")
            Hp = np.pad(Hp, [(0, 0), (1, 1)], "wrap" if py else "edge")
            return padded_layer_rate_3d(
                Rp, Hp, *grid.discretization[:2], lk, lv, hk, hv, self.delta0, self.beta,
                self.mu, self.J_in, 0 if px else 1, OUTLETS_SEAM if px else OUTLETS[self.outlet],
                self.order, np.empty_like(R), np.empty_like(H),
            )  # fmt: skip
        return layer_rate(
            R, H, *self._kernel_args(grid), 1 if mapping else 0, np.empty_like(R), np.empty_like(H)
        )

    def make_evolution_rate(self, state: FieldCollection, backend):
        """Compiled right-hand side for py-pde's solvers on the (2, nx, [ny,] nz) state.

        The ghost cells of ρ and h come from py-pde's own ghost-cell setter
        (``backend.make_ghost_cell_setter(grid.get_boundary_conditions(bc))``), so that
        py-pde's ``solver="explicit_mpi"`` can decompose the surface directions (x, and y
        in 3D): a subgrid's ghost columns are then its neighbours' columns, sent over MPI.
        The ξ axis must stay whole (columns are integrated over the depth): pass
        e.g. ``decomposition=[2, 1]`` (2D) or ``[2, 1, 1]`` / ``[2, 2, 1]`` (3D). The
        influx `J_in` enters only at the true inlet face, the closed outlet only at the true
        outlet face; a seam between subgrids carries the donor-cell flux of the upstream
        column, computed identically on both sides (Σ h dx conserved across ranks). The
        kernels are :func:`~pde_granular.numerics.free_surface_kernels.padded_layer_rate`
        and ``padded_layer_rate_3d`` (the h rate written on every ξ row of its column)."""
        from pde.grids.boundaries.local import _MPIBC

        grid = state.grid
        self._check_grid(grid)
        mesh = getattr(grid, "_mesh", None)
        self._codes(grid if mesh is None else mesh.basegrid)  # validates the BCs
        bc = self.bc_for(grid)
        bcs_rho = grid.get_boundary_conditions(bc["rho"])
        last = grid.num_axes - 1
        if isinstance(bcs_rho[last].low, _MPIBC) or isinstance(bcs_rho[last].high, _MPIBC):
            raise ParameterError(
                "decomposition: the ξ axis must not be split (columns are integrated "
                "over the depth); decompose over the surface directions only"
            )
        lk, lv, hk, hv = bc_codes(grid, bc["rho"], last)
        h_bc = {"x": bc["h"], "y": "auto_periodic_neumann"}
        if grid.num_axes == 3:
            h_bc["z"] = "derivative"
        bcs_h = grid.get_boundary_conditions(h_bc)
        set_rho = make_ghost_cell_setter(backend, bcs_rho)
        set_h = make_ghost_cell_setter(backend, bcs_h)
        wrap = bool(grid.periodic[0])
        sides = [b for ax in range(last) for b in (bcs_rho[ax].low, bcs_rho[ax].high)]
        if self.order == 2 and any(isinstance(b, _MPIBC) for b in sides):
            raise ParameterError(
                "scheme='second-order' under an MPI decomposition: its MUSCL faces need two "
                "ghost columns at a seam (py-pde exchanges one); use 'central-donor-cell'"
            )
        inlet = 0 if (wrap or isinstance(bcs_rho[0].low, _MPIBC)) else 1
        outlet = (
            OUTLETS_SEAM if (wrap or isinstance(bcs_rho[0].high, _MPIBC)) else OUTLETS[self.outlet]
        )
        d0, beta, mu, J_in = self.delta0, self.beta, self.mu, self.J_in
        conv = 1 if self.convection else 0
        order = self.order
        full_shape = tuple(n + 2 for n in grid.shape)
        dx = grid.discretization[0]

        if grid.num_axes == 2:
            nz = grid.shape[1]

            def rhs(state_data, t=0):
                rf = np.empty(full_shape)
                rf[1:-1, 1:-1] = state_data[0]
                set_rho(rf, args={"t": t})
                hf = np.empty(full_shape)
                hf[1:-1, 1:-1] = state_data[1]
                set_h(hf, args={"t": t})
                Rp = np.ascontiguousarray(rf[:, 1:-1])
                Hp = np.ascontiguousarray(hf[:, 1])
                rR = np.empty_like(state_data[0])
                rH = np.empty(state_data.shape[1])
                padded_layer_rate(
                    Rp, Hp, dx, lk, lv, hk, hv, d0, beta, mu, J_in, inlet, outlet, conv, order,
                    rR, rH,
                )  # fmt: skip
                out = np.empty_like(state_data)
                out[0] = rR
                for j in range(nz):
                    out[1, :, j] = rH
                return out

            return rhs

        dy = grid.discretization[1]
        nz = grid.shape[2]

        def rhs3(state_data, t=0):
            rf = np.empty(full_shape)
            rf[1:-1, 1:-1, 1:-1] = state_data[0]
            set_rho(rf, args={"t": t})
            hf = np.empty(full_shape)
            hf[1:-1, 1:-1, 1:-1] = state_data[1]
            set_h(hf, args={"t": t})
            Rp = np.ascontiguousarray(rf[:, :, 1:-1])
            Hp = np.ascontiguousarray(hf[:, :, 1])
            rR = np.empty_like(state_data[0])
            rH = np.empty(state_data.shape[1:3])
            padded_layer_rate_3d(
                Rp, Hp, dx, dy, lk, lv, hk, hv, d0, beta, mu, J_in, inlet, outlet, order, rR, rH
            )
            out = np.empty_like(state_data)
            out[0] = rR
            for j in range(nz):
                out[1, :, :, j] = rH
            return out

        return rhs3

    # -- the fused compiled stepper ------------------------------------------------------
    def run_fused(
        self,
        state: FieldCollection,
        t_end: float,
        dt: float | None = None,
        *,
        chunks: int = 1,
        safety: float = 0.5,
    ):
        """Explicit steps (forward Euler, or SSP-RK2 with ``scheme="second-order"``) from
        `state` to `t_end` in one compiled loop per chunk (the fused step
        :func:`~pde_granular.numerics.free_surface_kernels.euler_steps`),
        `chunks` equal parts of time. The step is `dt` (default: no cap) capped at
        :meth:`stable_dt` (with `safety`) of the current state, re-evaluated every
        ``RECHECK`` steps; the last steps of a chunk are shortened to end on it. The state
        is checked (``check_state``, finite) after each chunk.

        Returns (final state, [(t, state copy) after each chunk], largest dt used)."""
        grid = state.grid
        self._check_grid(grid)
        t_end = check_range("t_end", t_end, 0.0, 1e9)
        if dt is not None:
            dt = check_positive("dt", dt)
        chunks = int(check_range("chunks", chunks, 1, 1e6))
        safety = check_range("safety", safety, 0.0, 0.9, low_inclusive=False)
        R, H = (a.copy() for a in self.columns(state))  # `state` stays untouched
        limit, advance = self._stepper(grid, safety)
        out, t, dt_max, tc = [], 0.0, 0.0, t_end / chunks
        for _ in range(chunks):
            done = 0.0
            while tc - done > 1e-12 * tc:  # re-evaluate the step every RECHECK steps
                lim = limit(R, H)
                if not lim > 0:  # a column lost its thickness: check_state reports it
                    break
                step = lim if dt is None else min(dt, lim)
                rest = tc - done
                n = int(math.ceil(rest / step - 1e-9))
                if n <= RECHECK:
                    step = rest / n
                else:
                    n = RECHECK
                advance(R, H, n, step)
                dt_max = max(dt_max, step)
                done = tc if n * step >= rest else done + n * step
                if not np.all(np.isfinite(H)):
                    break
            t += tc
            snap = self._state_from(grid, R, H)
            msg = self.check_state(snap) if np.all(np.isfinite(R)) else "not finite"
            out.append((t, snap))
            if msg:
                from ..errors import SimulationBlowUp

                raise SimulationBlowUp(f"free-surface chute at t={t:g}: {msg}", t=t)
        return out[-1][1], out, dt_max

    def _stepper(self, grid, safety):
        """(limit(R, H), advance(R, H, n, dt)) of :meth:`run_fused` on `grid`: the stable
        step of the current columns and `n` fused Euler steps in place — ``euler_steps``
        on (x, ξ), ``euler_steps_3d`` on (x, y, ξ) (serial ghosts: wrap or edge copy)."""
        if grid.num_axes == 2:
            args = self._kernel_args(grid)
            dx, dxi = grid.discretization[0], 1.0 / grid.shape[1]

            def limit(R, H):
                return self._stable_dt_columns(H, dx, dxi, safety, R)

            def advance(R, H, n, step):
                euler_steps(R, H, n, step, *args)

            return limit, advance
        _, lk, lv, hk, hv = self._codes(grid)
        dx, dy = grid.discretization[:2]
        px, py = bool(grid.periodic[0]), bool(grid.periodic[1])
        consts = (lk, lv, hk, hv, self.delta0, self.beta, self.mu, self.J_in)

        def limit3(R, H):
            return self._stable_dt_surface(H, grid, safety)

        def advance3(R, H, n, step):
            euler_steps_3d(R, H, n, step, dx, dy, px, py, *consts, OUTLETS[self.outlet], self.order)

        return limit3, advance3

    @staticmethod
    def _state_from(grid, R, H) -> FieldCollection:
        nz = grid.shape[-1]
        return FieldCollection(
            [
                ScalarField(grid, R.copy(), label="rho"),
                ScalarField(grid, np.repeat(H[..., None], nz, axis=-1), label="h"),
            ]
        )
