"""Shallow granular chute: the single-mode amplitude A and the layer thickness h.

Sec. III B–D of Aranson & Tsimring, PRE 65, 061303 (2002); see :class:`ShallowChutePDE`.
The boundary conditions of h at the chute's ends are mass fluxes through the end faces,
written as the py-pde BC classes :class:`ChuteFaceFluxBC` (a prescribed flux: the influx J
at x = 0, or a closed face) and :class:`ChuteOutflowBC` (free outflow at x = L); the
compiled kernels are in :mod:`pde_granular.numerics.chute_kernels`.
"""

from __future__ import annotations

import numba
import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField
from pde.backends import get_backend
from pde.grids.boundaries.local import ConstBC1stOrderBase

from ..closures import (
    alpha_bar_from_mu,
    alpha_from_mu,
    growth_rate,
    quadratic_coefficient,
    slope_delta,
)
from ..errors import ParameterError, check_finite, check_positive, check_range
from ..numerics import chute_kernels as ck
from ..numerics.solvers.fused_euler import FusedEulerSolver
from ..numerics.stencils import DERIVATIVE, bc_codes
from .base import GranularPDE

__all__ = [
    "ShallowChutePDE",
    "ChuteFaceFluxBC",
    "ChuteOutflowBC",
    "DEFAULT_SCHEME",
    "SCHEMES",
    "A_TINY",
    "PRECISIONS",
]

#: the schemes of the model: (order of the face reconstruction, stages of the fused time
#: step): donor cell + forward Euler, or MUSCL (van Leer) + SSP-RK2 (Heun)
SCHEMES = {"first-order": (1, 1), "second-order": (2, 2)}
#: the scheme a model gets when `scheme` is not given
DEFAULT_SCHEME = "second-order"

A_TINY = ck.A_TINY
PRECISIONS = ck.PRECISIONS


def _zero_gradient_ghost(bc):
    index = bc.grid.shape[bc.axis] - 1 if bc.upper else 0
    const = np.zeros_like(np.asarray(bc.value, dtype=float))
    return (const, np.ones_like(const), index)


class ChuteFaceFluxBC(ConstBC1stOrderBase):
    """h at a chute end: the mass flux through the end face is prescribed.

    ``{"face_flux": J}``: at x = 0 (``"x-"``) the flux J ≥ 0 enters the chute (the paper's
    "flux introduced via the boundary condition"; 0 = a closed top); at x = L (``"x+"``)
    only 0 (a closed end) is supported by the model. The face flux enters the
    finite-volume update of h directly (so Σh·dx changes by exactly J·dt per step);
    for the centred ∂x h of δ (Eq. beta) the ghost cell repeats the boundary cell
    (zero gradient, the stencils' ``DERIVATIVE`` rule with value 0)."""

    names = ["face_flux"]

    @property
    def flux(self) -> float:
        """The prescribed flux through the face (positive downhill, along +x)."""
        return float(self.value)

    def get_virtual_point_data(self):
        return _zero_gradient_ghost(self)

    def get_mathematical_representation(self, field_name: str = "C") -> str:
        axis_name = self.grid.axes[self.axis]
        return (
            f"flux α{field_name}³A = {self.value} through the face @ {axis_name}={self.axis_coord}"
        )


class ChuteOutflowBC(ConstBC1stOrderBase):
    """h at the chute's lower end x = L: free outflow (``"free_outflow"``).

    The flux through the end face is the donor-cell flux α h³ A of the last cell where
    A > 0 (material flowing out) and 0 where A ≤ 0 (nothing flows back in); the ghost
    cell of h repeats the last cell (zero gradient) for ∂x h in δ. No value is taken."""

    names = ["free_outflow"]

    def get_virtual_point_data(self):
        return _zero_gradient_ghost(self)

    def get_mathematical_representation(self, field_name: str = "C") -> str:
        axis_name = self.grid.axes[self.axis]
        return f"free outflow of {field_name} @ {axis_name}={self.axis_coord}"


def _vanleer(a, b):
    """van Leer limited slope (NumPy): 2ab/(a+b) where ab > 0, else 0."""
    p = a * b
    out = np.zeros_like(p)
    m = p > 0
    out[m] = 2 * p[m] / (a[m] + b[m])
    return out


class ShallowChutePDE(GranularPDE):
    r"""Single-mode A–h model of a shallow granular chute, Eqs. (A1), (conser), (beta).

    .. math::
        \partial_t A &= \lambda(h,\delta) A + \nabla_\perp^2 A + \frac{8(2-\delta)}{3\pi}A^2
                        - \tfrac34 A^3 - \bar\alpha h^2 A\,\partial_x A  \qquad \text{(A1)}\\
        \partial_t h &= -\partial_x(\alpha h^3 A) \qquad \text{(conser)},\qquad
        \lambda = \delta - 1 - \frac{\pi^2}{4h^2}\ \text{(lambda0)},\qquad
        \delta = \delta_0 - \beta\,\partial_x h\ \text{(beta)}

    A(x[,y],t) is the amplitude of the most dangerous mode ρ = 1 − A cos(πz/2h) (Eq. form1)
    and h the layer thickness; x runs downhill (not periodic), y across (periodic, 2D only).
    State: a ``FieldCollection`` ``[A, h]`` (``field_names``).

    Numerics: cell-centred finite volumes. h is updated in flux form with upwind face
    fluxes α h³ A, so Σh·dx changes only by the boundary fluxes (round-off in a closed
    chute). ``scheme="first-order"`` takes the donor cell's flux (the paper-era scheme,
    first order in dx); ``scheme="second-order"`` extrapolates the upwind cell's α h³ A to
    the face with a van Leer limited slope (MUSCL) and takes ∂x A of the convective term
    from limited face values too (second order in dx where the solution is smooth;
    :mod:`pde_granular.numerics.chute_kernels`). The default is :data:`DEFAULT_SCHEME`.
    Boundary conditions (:attr:`bc`, py-pde vocabulary): A has ∂x A = 0 at both ends; h
    has the mass flux ``influx`` = J through the face at x = 0 (:class:`ChuteFaceFluxBC`)
    and free outflow at x = L (:class:`ChuteOutflowBC`, ``outflow=True``) or a closed
    face (``{"face_flux": 0}``); ∂x h in δ is central with zero-gradient ghosts; y is
    periodic (2D). Explicit steps need dt ≤ dx²/(2·dim) (:meth:`stable_dt`, checked by
    :meth:`check_dt` in :meth:`solve` and in the runner).
    With ``solver="euler"`` and a fixed dt, :meth:`solve` runs all steps between two
    tracker interrupts in one compiled call (solver ``"chute-fused-euler"``,
    :meth:`make_fused_euler_steps`: the same
    Euler scheme on padded ping-pong arrays, row blocks on several threads for large
    grids; see ``scripts/benchmarks/shallow_chute_step.py`` for its speed against py-pde's
    generic ``pde.PDE``). That step sets |A| < 1e-100
    (``A_TINY``) to 0: decaying and diffusing amplitudes otherwise fill the grid with
    subnormal numbers, which made the arithmetic ~3× slower; a shift of 1e-100 in A is far
    below round-off of any observable.

    Parameters
    ----------
        alpha: α of Eq. (conser) (> 0); give either `alpha` or `mu`
        beta: β of Eq. (beta) (>= 0)
        delta0: δ0, the unperturbed slope parameter
        alpha_bar: ᾱ of the convective term of Eq. (A1). Default 0 (the paper neglects it;
            paper-notes item 11: the paper's velocity-gap figures match the model without it);
            with `mu` and no `alpha_bar` it is ᾱ(μ) = 0.146 μ.
        mu: μ = g sinφ/η; sets α = 0.12 μ and ᾱ = 0.146 μ as in the paper
        influx: J fed through the face at x = 0 (>= 0; 0 = closed top)
        outflow: free outflow at x = L (True) or a closed end (False)
        source: small constant source s added to the A equation (>= 0, default 0). A = 0 is
            an exact fixed point; s plays the role of weak noise that lets a layer that
            becomes unstable (λ > 0) start flowing (used by the chute-flux scene).
        fused: use the fused Euler step in :meth:`solve` (default True)
        threads: row blocks of the fused step run in parallel on this many numba threads.
            ``"auto"`` (default) follows py-pde's own policy for its compiled operators:
            all numba threads if ``pde.config["backend.numba.multithreading"]`` allows it
            and the grid has at least ``backend.numba.multithreading_threshold`` cells
            (65 536 by default; so the paper's 1200×600 grid is stepped on both cores
            here, 1D chutes on one), else 1. An integer forces that many (1 is the most
            robust choice on a machine shared with other jobs).
        precision: arithmetic of the fused Euler step: ``"double"`` (default, float64) or
            ``"single"`` (float32 work arrays and constants: about twice the cell-steps per
            second, ``scripts/benchmarks/shallow_chute_step.py``). The state, the trackers, the
            rates and every other solver stay float64. Single precision conserves mass only
            to float32 round-off (3e-7…7e-7 relative after 2000–4000 steps, instead of
            1e-16), and changes A, h, front speeds and ψ by ~1/400 of the discretisation
            error (``notes/chute-single-precision.md``; tested). Amplitudes |A| < 1e-30 are set to 0.
            Only with ``scheme="first-order"`` (a ParameterError otherwise: float32 round-off
            is as large as the second-order scheme's time error).
        scheme: ``"first-order"`` (donor-cell fluxes, forward Euler fused step) or
            ``"second-order"`` (MUSCL fluxes with the van Leer limiter, two-stage SSP-RK2
            fused step; py-pde's own solvers integrate its second-order rate with their own
            time scheme); default :data:`DEFAULT_SCHEME`. Both conserve h to round-off.
    """

    field_names = ("A", "h")
    #: ``uniform``: h = h0, A = A0 (plus the optional bump/front options of any kind);
    #: ``bump``: a Gaussian bump of A (default height 1); ``front``: a tanh front of A
    #: (default height 1)
    initial_kinds = ("uniform", "bump", "front")

    def __init__(
        self,
        alpha: float | None = None,
        beta: float = 0.25,
        delta0: float = 1.0,
        *,
        alpha_bar: float | None = None,
        mu: float | None = None,
        influx: float = 0.0,
        outflow: bool = True,
        source: float = 0.0,
        fused: bool = True,
        threads: int | str = "auto",
        precision: str = "double",
        scheme: str | None = None,
    ):
        """Build the model; the parameters are described in the class docstring."""
        super().__init__()
        if mu is not None:
            if alpha is not None:
                raise ParameterError("give either alpha or mu, not both (alpha = 0.12 mu)")
            mu = check_positive("mu", mu)
            alpha_v = float(alpha_from_mu(mu))
            alpha_bar_v = float(alpha_bar_from_mu(mu)) if alpha_bar is None else alpha_bar
        else:
            if alpha is None:
                raise ParameterError("alpha (or mu) is required, e.g. alpha=0.05")
            alpha_v = alpha
            alpha_bar_v = 0.0 if alpha_bar is None else alpha_bar
        self.alpha = check_positive("alpha", alpha_v, why="α = 0.12 μ > 0 of Eq. (conser)")
        self.alpha_bar = check_positive("alpha_bar", alpha_bar_v, allow_zero=True)
        self.beta = check_positive(
            "beta", beta, allow_zero=True, why="β = 1/(φ1−φ0) >= 0 of Eq. (beta)"
        )
        self.delta0 = check_range("delta0", delta0, -10.0, 10.0)
        self.influx = check_positive("influx", influx, allow_zero=True)
        if not isinstance(outflow, (bool, np.bool_)):
            raise ParameterError(f"outflow must be True or False, got {outflow!r}")
        self.outflow = bool(outflow)
        self.source = check_positive("source", source, allow_zero=True)
        self.fused = bool(fused)
        if threads != "auto":
            if isinstance(threads, str) or check_range("threads", threads, 1, 64) != int(threads):
                raise ParameterError(
                    f"threads must be 'auto' or an integer in [1, 64], got {threads!r}"
                )
            threads = int(threads)
        self.threads = threads
        if precision not in PRECISIONS:
            raise ParameterError(
                f"precision must be one of {sorted(PRECISIONS)}, got {precision!r}"
            )
        self.precision = precision
        scheme = DEFAULT_SCHEME if scheme is None else scheme
        if scheme not in SCHEMES:
            raise ParameterError(f"scheme must be one of {sorted(SCHEMES)}, got {scheme!r}")
        if precision == "single" and scheme != "first-order":
            # measured: float32 round-off of a 2D avalanche (t = 40, dt = 0.02) is 2.5e-6 in
            # A against 8.2e-6 for halving dt with SSP-RK2 — as large as the scheme's error
            raise ParameterError(
                f"precision='single' applies only to scheme='first-order' (float32 round-off "
                f"is as large as the second-order scheme's error); got scheme={scheme!r}"
            )
        self.scheme = scheme
        self.order, self.stages = SCHEMES[scheme]
        self.mu = mu
        self._store_spec(
            alpha=alpha,
            beta=beta,
            delta0=delta0,
            alpha_bar=alpha_bar,
            mu=mu,
            influx=influx,
            outflow=outflow,
            source=source,
            fused=fused,
            threads=threads,
            precision=precision,
            scheme=scheme,
        )

    # -- boundary conditions ----------------------------------------------------------
    @property
    def bc(self) -> dict:
        """The boundary conditions applied, per field, in py-pde's vocabulary (the
        ``"y"`` entry applies on 2D grids, whose y axis is periodic)."""
        h_hi = "free_outflow" if self.outflow else {"face_flux": 0.0}
        return {
            "A": {"x-": {"derivative": 0.0}, "x+": {"derivative": 0.0}, "y": "periodic"},
            "h": {"x-": {"face_flux": self.influx}, "x+": h_hi, "y": "periodic"},
        }

    def _bc_on(self, grid, field: str) -> dict:
        bc = dict(self.bc[field])
        if grid.dim == 1:
            del bc["y"]
        return bc

    def boundary_conditions(self, grid) -> dict:
        """``{"A": ..., "h": ...}``: py-pde boundary-condition objects of :attr:`bc` on `grid`."""
        return {f: grid.get_boundary_conditions(self._bc_on(grid, f)) for f in ("A", "h")}

    def _face_rules(self, grid) -> tuple[float, bool]:
        """(J_in, outflow) of the compiled kernels, read from the BC objects of h, after
        checking that the ghost rules are the ones the padded kernels implement (∂x = 0
        ghosts of A and h in x)."""
        if bc_codes(grid, self._bc_on(grid, "A"), axis=0) != (DERIVATIVE, 0.0, DERIVATIVE, 0.0):
            raise ParameterError("the chute kernels need ∂x A = 0 at both ends")
        hb = self.boundary_conditions(grid)["h"][0]
        for b in (hb.low, hb.high):
            const, factor, _ = b.get_virtual_point_data()
            if np.any(np.asarray(const) != 0) or np.any(np.asarray(factor) != 1):
                raise ParameterError(f"{b!r}: the chute kernels need a zero-gradient ghost of h")
        if not isinstance(hb.low, ChuteFaceFluxBC):
            raise ParameterError(f"h at x=0 must be a ChuteFaceFluxBC, got {hb.low!r}")
        if isinstance(hb.high, ChuteOutflowBC):
            outflow = True
        elif isinstance(hb.high, ChuteFaceFluxBC) and hb.high.flux == 0.0:
            outflow = False
        else:
            raise ParameterError(f"h at x=L must be free outflow or a closed face, got {hb.high!r}")
        return hb.low.flux, outflow

    # -- description --------------------------------------------------------------------
    @property
    def expression(self) -> str:
        conv = f" - {self.alpha_bar:g}*h**2*A*d_dx(A)" if self.alpha_bar else ""
        src = f" + {self.source:g}" if self.source else ""
        d = f"({self.delta0:g} - {self.beta:g}*d_dx(h))"
        return (
            f"d_t(A) = (delta - 1 - pi**2/(4*h**2))*A + laplace(A) + 8*(2-delta)/(3*pi)*A**2"
            f" - 3/4*A**3{conv}{src},  delta = {d};  "
            f"d_t(h) = -d_dx({self.alpha:g}*h**3*A)  [influx J={self.influx:g} at x=0, "
            f"{'free outflow' if self.outflow else 'closed'} at x=L]"
        )

    # -- grids and states -----------------------------------------------------------------
    @staticmethod
    def make_grid(
        *, L: float = 200.0, N: int = 400, Ly: float | None = None, Ny: int | None = None
    ) -> CartesianGrid:
        """1D grid [0, L] with N cells, or 2D [0, L]×[0, Ly] with N×Ny cells (y periodic).
        Defaults: L = 200, N = 400 (dx = 0.5), 1D."""
        L = check_positive("L", L)
        N = int(check_range("N", N, 3, 1e8))
        if Ly is None:
            if Ny is not None:
                raise ParameterError("Ny needs Ly (the cross-slope length)")
            return CartesianGrid([[0.0, L]], [N], periodic=[False])
        Ly = check_positive("Ly", Ly)
        Ny = int(check_range("Ny", Ny, 1, 1e8))
        return CartesianGrid([[0.0, L], [0.0, Ly]], [N, Ny], periodic=[False, True])

    def _check_grid(self, grid) -> None:
        if not isinstance(grid, CartesianGrid) or grid.dim not in (1, 2):
            raise ParameterError(
                "ShallowChutePDE needs a 1D or 2D CartesianGrid (use ShallowChutePDE.make_grid)"
            )
        if grid.periodic[0]:
            raise ParameterError("the downhill axis x must not be periodic")
        if grid.dim == 2 and not grid.periodic[1]:
            raise ParameterError("the cross-slope axis y must be periodic")

    def initial_state(
        self,
        grid,
        kind: str = "uniform",
        *,
        h0: float = 5.5,
        A0: float = 0.0,
        bump_amplitude: float | None = None,
        bump_position=None,
        bump_width: float = 5.0,
        front_amplitude: float | None = None,
        front_position=None,
        front_width: float = 5.0,
    ) -> FieldCollection:
        """An initial state of `kind` (one of :attr:`initial_kinds`): a uniform layer
        h = `h0` (default 5.5) with amplitude `A0`, plus an optional Gaussian bump of A
        (the paper's localized perturbation) of height `bump_amplitude` and width
        `bump_width` at `bump_position` (x or (x, y); default x = L/4, y = Ly/2), and/or
        an optional front: A += `front_amplitude`·½[1 + tanh((x − x_f)/`front_width`)],
        i.e. the layer below x_f = `front_position` (default L/4) fluidized — the
        trigger whose rear edge climbs wherever an uphill front exists
        (:func:`pde_granular.theory.uphill_front_existence_limit`). ``kind="bump"`` /
        ``"front"`` only change the default of `bump_amplitude` / `front_amplitude` from
        0 to 1."""
        if kind not in self.initial_kinds:
            raise ParameterError(
                f"kind={kind!r}: the initial state kinds are {', '.join(self.initial_kinds)} "
                "(the thickness is the keyword h0=)"
            )
        if bump_amplitude is None:
            bump_amplitude = 1.0 if kind == "bump" else 0.0
        if front_amplitude is None:
            front_amplitude = 1.0 if kind == "front" else 0.0
        self._check_grid(grid)
        h0 = check_positive("h0", h0)
        A0 = check_positive("A0", A0, allow_zero=True)
        bump_amplitude = check_finite("bump_amplitude", bump_amplitude)
        bump_width = check_positive("bump_width", bump_width)
        front_amplitude = check_positive("front_amplitude", front_amplitude, allow_zero=True)
        front_width = check_positive("front_width", front_width)
        A = np.full(grid.shape, A0)
        (x0, x1), *rest = grid.axes_bounds
        coords = np.meshgrid(*grid.axes_coords, indexing="ij")
        if bump_amplitude:
            if bump_position is None:
                pos = [x0 + 0.25 * (x1 - x0)] + [0.5 * (a + b) for a, b in rest]
            else:
                pos = list(np.atleast_1d(bump_position).astype(float))
                if len(pos) != grid.dim:
                    raise ParameterError(f"bump_position needs {grid.dim} coordinate(s)")
            r2 = sum((c - p) ** 2 for c, p in zip(coords, pos))
            bump = bump_amplitude * np.exp(-r2 / (2 * bump_width**2))
            A = A + np.where(np.abs(bump) < A_TINY, 0.0, bump)
        if front_amplitude:
            xf = x0 + 0.25 * (x1 - x0) if front_position is None else float(front_position)
            step = front_amplitude * 0.5 * (1.0 + np.tanh((coords[0] - xf) / front_width))
            A = A + np.where(step < A_TINY, 0.0, step)
        return FieldCollection(
            [ScalarField(grid, A, label="A"), ScalarField(grid, np.full(grid.shape, h0), label="h")]
        )

    def check_state(self, state, dt: float | None = None) -> str | None:
        """A message if `state` is not finite or h ≤ 0 somewhere, or (given the Euler step
        `dt`) if the advective CFL number exceeds 1; else None."""
        h = state[1].data
        if not np.all(np.isfinite(state.data)):
            return "A or h is not finite (NaN/inf)"
        hmin = float(h.min())
        if hmin <= 0.0:
            i = np.unravel_index(int(np.argmin(h)), h.shape)
            return f"the layer thickness h={hmin:g} <= 0 at cell {tuple(int(k) for k in i)}"
        if dt:
            return self.check_step(state, dt)
        return None

    def check_step(self, state, dt: float) -> str | None:
        """The advective CFL condition of the explicit Euler step `dt` on `state` (a
        message if violated, else None); the fused Euler solver checks it after every
        compiled call, :meth:`check_state` with its `dt` argument."""
        cfl = self.cfl_number(state, dt)
        if cfl > 1.0:
            return (
                f"the advective CFL number max(3αh²|A| + ᾱh²|A|)·dt/dx = {cfl:.4g} > 1 "
                f"(dt={dt:g}): the explicit upwind step is unstable; reduce dt"
            )
        return None

    def cfl_number(self, state, dt: float) -> float:
        """Advective Courant number max(3αh²|A| + ᾱh²|A|)·dt/dx of a state (the upwind
        Euler step of h needs it <= 1)."""
        a = np.abs(state[0].data)
        h = state[1].data
        v = (3.0 * self.alpha + self.alpha_bar) * h * h * a
        return float(v.max() * dt / state.grid.discretization[0])

    # -- diagnostics ----------------------------------------------------------------------
    def outflux(self, state) -> float:
        """Flux leaving at x = L per unit width (mean over y): α h³ A of the last cell."""
        if not self.outflow:
            return 0.0
        a = state[0].data[-1]
        h = state[1].data[-1]
        return float(np.mean(self.alpha * h**3 * np.maximum(a, 0.0)))

    @staticmethod
    def mass(state) -> float:
        """Total mass ∫ h dx (dy)."""
        return float(state[1].integral)

    # -- right-hand side ------------------------------------------------------------------
    def _kernel_args(self, grid):
        self._check_grid(grid)
        J_in, outflow = self._face_rules(grid)
        dx = grid.discretization[0]
        inv_dy2 = 1.0 / grid.discretization[1] ** 2 if grid.dim == 2 else 0.0
        return (
            float(dx),
            float(inv_dy2),
            self.alpha,
            self.alpha_bar,
            self.beta,
            self.delta0,
            J_in,
            outflow,
            self.source,
        )

    def _constants(self, grid, dtype, c0, c1, tiny):
        """(`kc`, outflow): the constants vector of the kernel `_rows` for this model on
        `grid` in `dtype` ((c0, c1) = (0, 1) for the rate, (1, dt) for an Euler step)."""
        dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow, source = self._kernel_args(grid)
        return ck.kernel_constants(
            dtype, c0, c1, tiny, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, source
        ), outflow

    def evolution_rate(self, state, t: float = 0):
        """NumPy reference implementation of the same finite-volume scheme (ghost cells
        from the py-pde BC objects of :attr:`bc`, face fluxes from the h BC classes)."""
        grid = state.grid
        dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow, source = self._kernel_args(grid)
        bcs = self.boundary_conditions(grid)
        full = []
        for k, name in enumerate(("A", "h")):
            f = state[k].copy()
            f.set_ghost_cells(bcs[name])
            full.append(f._data_full if grid.dim == 2 else np.repeat(f._data_full[:, None], 3, 1))
        Ag, hg = full[0][:, 1:-1], full[1][:, 1:-1]  # x ghosts, interior y
        A, h = Ag[1:-1], hg[1:-1]
        lap = (Ag[2:] - 2 * A + Ag[:-2]) / dx**2
        if grid.dim == 2:
            lap = lap + (full[0][1:-1, 2:] - 2 * A + full[0][1:-1, :-2]) * inv_dy2
        delta = slope_delta(delta0, beta, (hg[2:] - hg[:-2]) / (2 * dx))
        rate_A = growth_rate(h, delta) * A + lap + quadratic_coefficient(delta) * A**2 - 0.75 * A**3
        if alpha_bar:
            u = alpha_bar * h**2 * A
            back = Ag[1:-1] - Ag[:-2]
            fwd = Ag[2:] - Ag[1:-1]
            if self.order == 2:  # differences of the upwind MUSCL face values of A
                sA = np.zeros_like(Ag)
                sA[1:-1] = _vanleer(back, fwd)
                back = back + 0.5 * (sA[1:-1] - sA[:-2])
                fwd = fwd - 0.5 * (sA[2:] - sA[1:-1])
            rate_A = rate_A - u * np.where(u >= 0, back, fwd) / dx
        rate_A = rate_A + source
        q = alpha * hg**3 * Ag  # α h³ A with ghosts
        if self.order == 2:
            s = _vanleer(q[1:-1] - q[:-2], q[2:] - q[1:-1])
            qr, ql = q[1:-1] + 0.5 * s, q[1:-1] - 0.5 * s  # face values right/left of a cell
            inner = np.where(A[:-1] + A[1:] >= 0, qr[:-1], ql[1:])
        else:
            inner = np.where(A[:-1] + A[1:] >= 0, q[1:-2], q[2:-1])
        first = np.full((1, A.shape[1]), J_in)
        last = np.where(A[-1:] > 0, q[-2:-1], 0.0) if outflow else np.zeros((1, A.shape[1]))
        F = np.concatenate([first, inner, last])
        rate_h = -(F[1:] - F[:-1]) / dx
        if grid.dim == 1:
            rate_A, rate_h = rate_A[:, 0], rate_h[:, 0]
        return FieldCollection(
            [ScalarField(grid, rate_A, label="A"), ScalarField(grid, rate_h, label="h")]
        )

    def make_evolution_rate(self, state, backend="numba"):
        """Compiled right-hand side (plain function calling the cached numba kernel; always
        in double precision, whatever `precision` says)."""
        kc, outflow = self._constants(state.grid, np.float64, 0.0, 1.0, 0.0)
        order = self.order
        rates = ck.rates

        if state.grid.dim == 1:  # (nx,) fields as (nx, 1) arrays (py-pde jits rhs)

            def rhs(state_data, t):
                out = np.empty_like(state_data)
                rates(
                    state_data[0][:, None],
                    state_data[1][:, None],
                    out[0][:, None],
                    out[1][:, None],
                    kc,
                    outflow,
                    order,
                )
                return out
        else:

            def rhs(state_data, t):
                out = np.empty_like(state_data)
                rates(state_data[0], state_data[1], out[0], out[1], kc, outflow, order)
                return out

        return rhs

    def threads_for(self, grid) -> int:
        """Number of threads the fused step uses on `grid` (resolves ``threads="auto"``
        with py-pde's multithreading policy, see the class docstring)."""
        if self.threads != "auto":
            return self.threads
        backend = get_backend("numba")
        if backend.use_multithreading() and grid.num_cells >= backend._config_parameter(
            "multithreading_threshold"
        ):
            return max(1, numba.get_num_threads())
        return 1

    def make_fused_euler_steps(self, state, dt: float):
        """``advance(state_data, steps)``: `steps` in-place explicit Euler steps
        ``data += dt·rate(data)`` of the model's scheme in one compiled call (row blocks on
        `threads` numba threads if threads > 1), computed in `precision` (the state stays
        float64). This is what ``solve(..., solver="euler", dt=dt)`` runs (through the
        solver ``"chute-fused-euler"``)."""
        dtype = PRECISIONS[self.precision]
        kc, outflow = self._constants(
            state.grid, dtype, 1.0, float(dt), ck.A_TINY_OF[self.precision]
        )
        nblocks = min(self.threads_for(state.grid), state.grid.shape[0])
        order, stages = self.order, self.stages

        nx, ny = (state.grid.shape + (1,))[:2]
        if state.grid.dim == 1 and nblocks == 1:  # whole-chute loops
            if order == 2:
                work2 = np.empty((9, nx + 2), dtype)

                def advance(state_data, steps):
                    ck.euler_steps2_1d(
                        state_data[0], state_data[1], work2, int(steps), kc, outflow, stages
                    )
                    return state_data

                return advance
            work1 = np.empty((5, nx + 2), dtype)

            def advance(state_data, steps):
                ck.euler_steps_1d(state_data[0], state_data[1], work1, int(steps), kc, outflow)
                return state_data

            return advance

        # reused by every call of this stepper: the serial ping-pong needs two padded pairs,
        # the threaded step one shared pair (plus a private ping-pong per block)
        pair_arrays = 4 if stages == 1 else 6  # (+ the intermediate stage of SSP-RK2)
        work = np.empty((pair_arrays if nblocks == 1 else 2, nx + 2, ny + 2), dtype)
        if nblocks > 1:
            priv = np.empty((nblocks, pair_arrays, nx + 2, ny + 2), dtype)
            # ≤ 25 % redundant rows (a step's radius is order·stages rows)
            rounds_of = max(1, min(32, nx // (4 * nblocks * order * stages)))

        def advance(state_data, steps):
            A, H = ck.as_2d(state_data)
            if nblocks > 1:
                ck.euler_steps_parallel(
                    A, H, work, priv, int(steps), kc, outflow, nblocks, rounds_of, order, stages
                )
            else:
                ck.euler_steps(A, H, work, int(steps), kc, outflow, order, stages)
            return state_data

        return advance

    # -- the model interface ------------------------------------------------------------
    def stable_dt(self, grid) -> float:
        """Explicit diffusion limit dx²/(2·dim) of the A equation (smallest spacing)."""
        return float(min(grid.discretization) ** 2 / (2 * grid.dim))

    def jacobian_sparsity(self, state):
        """Sparsity pattern of d(rate)/d(state) on the flattened ``[A, h]`` state: every
        field couples to both fields within `order` cells in x (the flux stencil) and one
        cell in y (the periodic Laplacian); a superset of the exact pattern."""
        import scipy.sparse as sp

        grid = state.grid
        nx = grid.shape[0]
        r = self.order
        bx = sp.diags([np.ones(nx - abs(k)) for k in range(-r, r + 1)], range(-r, r + 1))
        if grid.dim == 2:
            ny = grid.shape[1]
            by = sp.diags([1.0, 1.0, 1.0], [-1, 0, 1], shape=(ny, ny), format="lil")
            if ny > 2:
                by[0, ny - 1] = by[ny - 1, 0] = 1
            elif ny == 2:
                by = sp.lil_matrix(np.ones((2, 2)))
            cell = sp.kron(bx, by)
        else:
            cell = bx
        return sp.kron(np.ones((2, 2)), cell, format="csr")

    #: :meth:`solve` checks a fixed dt of an explicit solver with :meth:`check_dt`
    solve_checks_dt = True
    #: stored runs written before `scheme` existed ran the first-order scheme
    spec_defaults_before = {"scheme": "first-order"}

    def fused_solver(self, state, solver, dt, backend, **kwargs) -> str | None:
        """``"chute-fused-euler"`` (the fused in-place Euler step, same scheme) for
        ``solver="euler"`` (fused=True) or ``"chute-fused-euler"`` with a fixed dt on
        the numba or auto backend, else None; refuses ``"chute-fused-euler"`` and
        ``precision`` other than double where the fused step cannot run (hook of
        :meth:`~pde_granular.pdes.base.GranularPDE.solve`, which also checks dt)."""
        self._check_grid(state.grid)
        use_fused = ((self.fused and solver == "euler") or solver == FusedEulerSolver.name) and (
            dt is not None and not kwargs.get("adaptive", False) and backend in ("auto", "numba")
        )
        if solver == FusedEulerSolver.name and not use_fused:
            raise ParameterError(
                f"solver {solver!r} needs a fixed dt, adaptive=False and backend 'auto'/'numba'"
            )
        if self.precision != "double" and not use_fused:
            raise ParameterError(
                f"precision={self.precision!r} applies only to the fused explicit Euler step "
                f"(solver='euler' with a fixed dt, fused=True, backend 'auto' or 'numba'); "
                f"got solver={solver!r}, dt={dt!r}, fused={self.fused}, backend={backend!r}. "
                f"Use precision='double' for other solvers"
            )
        return FusedEulerSolver.name if use_fused else None
