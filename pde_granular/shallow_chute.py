"""Shallow granular chute: the single-mode amplitude A and the layer thickness h.

Sec. III B–D of Aranson & Tsimring, PRE 65, 061303 (2002); see :class:`ShallowChutePDE`.
"""

from __future__ import annotations


import numba
import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField
from pde.solvers import EulerSolver

from .closures import (alpha_bar_from_mu, alpha_from_mu, growth_rate, quadratic_coefficient,
                       slope_delta)
from .errors import ParameterError, check_finite, check_positive, check_range
from .model_base import GranularPDE

__all__ = ["ShallowChutePDE"]


# ---------------------------------------------------------------------------------------
# Compiled kernels (module level, cached). Data layout: data[0] = A, data[1] = h, both of
# shape (nx, ny); 1D runs use ny = 1 and inv_dy2 = 0. x (axis 0) runs downhill and is not
# periodic; y (axis 1) is periodic.
#
# One row i (fixed x) is computed from the *old* rows i-1, i, i+1 (radius-1 stencil):
#   faces: F_{i+1/2} = α h³ A of the upwind cell (sign of A_i + A_{i+1}); F_{-1/2} = J_in,
#          F_{N-1/2} = α h³ A of the last cell (free outflow) or 0 (closed)
#   h_t  = −(F_{i+1/2} − F_{i−1/2}) / dx                         (finite volume, Eq. conser)
#   δ    = δ0 − β (h_{i+1} − h_{i−1}) / (2dx)                     (Eq. beta; h_{−1}=h_0, h_N=h_{N−1})
#   A_t  = λ(h,δ) A + ∇²A + c(δ) A² − ¾A³ − ᾱ h² A ∂x A + s       (Eq. A1; ∂x A upwind,
#          Neumann ends in x, periodic in y)
# ---------------------------------------------------------------------------------------

A_TINY = 1e-100  # |A| below this is set to 0 after each fused Euler step (see class doc)


@numba.njit(cache=True)
def _face_flux(alpha, hl, al, hr, ar):
    """Upwind flux α h³ A through the face between cells l and r."""
    if al + ar >= 0.0:
        return alpha * hl * hl * hl * al
    return alpha * hr * hr * hr * ar


@numba.njit(cache=True, inline="always")
def _cell_rate_A(a, am, ap, ajm, ajp, h, hm, hp, inv_dx, inv_dx2, inv_dy2, alpha_bar, beta,
                 delta0, source):
    """A_t of one cell from its neighbours (m/p: x−/x+, jm/jp: y−/y+)."""
    d = slope_delta(delta0, beta, 0.5 * (hp - hm) * inv_dx)
    lap = (ap - 2.0 * a + am) * inv_dx2 + (ajp - 2.0 * a + ajm) * inv_dy2
    r = growth_rate(h, d) * a + lap + quadratic_coefficient(d) * a * a - 0.75 * a * a * a + source
    if alpha_bar != 0.0:
        u = alpha_bar * h * h * a
        if u >= 0.0:
            r -= u * (a - am) * inv_dx
        else:
            r -= u * (ap - a) * inv_dx
    return r


@numba.njit(cache=True, inline="always")
def _row_update(i, nx, ny, Am, A0, Ap, hm, h0, hp, Fl, Fr, outA, outH, c0, c1, inv_dx, inv_dx2,
                inv_dy2, alpha, alpha_bar, beta, delta0, outflow, source):
    """Row i: outA = c0·A0 + c1·A_t, outH = c0·h0 + c1·h_t from the old rows (m = i−1, 0 = i,
    p = i+1) and the left-face fluxes Fl; the right-face fluxes are written to Fr.
    (c0, c1) = (1, dt) is an Euler step, (0, 1) the rate."""
    if i < nx - 1:
        for j in range(ny):
            al = A0[j]
            ar = Ap[j]
            if al + ar >= 0.0:
                Fr[j] = alpha * h0[j] * h0[j] * h0[j] * al
            else:
                Fr[j] = alpha * hp[j] * hp[j] * hp[j] * ar
    elif outflow:
        for j in range(ny):
            Fr[j] = alpha * h0[j] * h0[j] * h0[j] * A0[j] if A0[j] > 0.0 else 0.0
    else:
        for j in range(ny):
            Fr[j] = 0.0
    if ny == 1:
        outA[0] = c0 * A0[0] + c1 * _cell_rate_A(A0[0], Am[0], Ap[0], A0[0], A0[0], h0[0], hm[0],
                                                 hp[0], inv_dx, inv_dx2, inv_dy2, alpha_bar,
                                                 beta, delta0, source)
    else:
        outA[0] = c0 * A0[0] + c1 * _cell_rate_A(A0[0], Am[0], Ap[0], A0[ny - 1], A0[1], h0[0],
                                                 hm[0], hp[0], inv_dx, inv_dx2, inv_dy2,
                                                 alpha_bar, beta, delta0, source)
        for j in range(1, ny - 1):
            outA[j] = c0 * A0[j] + c1 * _cell_rate_A(A0[j], Am[j], Ap[j], A0[j - 1], A0[j + 1],
                                                     h0[j], hm[j], hp[j], inv_dx, inv_dx2,
                                                     inv_dy2, alpha_bar, beta, delta0, source)
        j = ny - 1
        outA[j] = c0 * A0[j] + c1 * _cell_rate_A(A0[j], Am[j], Ap[j], A0[j - 1], A0[0], h0[j],
                                                 hm[j], hp[j], inv_dx, inv_dx2, inv_dy2,
                                                 alpha_bar, beta, delta0, source)
    if c0 != 0.0:  # an Euler step: flush |A| < A_TINY to 0 (avoids slow subnormals)
        for j in range(ny):
            if abs(outA[j]) < A_TINY:
                outA[j] = 0.0
    for j in range(ny):
        outH[j] = c0 * h0[j] - c1 * (Fr[j] - Fl[j]) * inv_dx


@numba.njit(cache=True)
def _sweep_rows(A, H, outA, outH, i0, i1, prevA, prevH, lastA, lastH, Fl, c0, c1, fused,
                inv_dx, inv_dx2, inv_dy2, alpha, alpha_bar, beta, delta0, outflow, source):
    """Update rows i0 … i1−1 in order. prevA/H: old row i0−1 (or its ghost), lastA/H: old
    row i1 (or its ghost), Fl: flux through the face i0−1/2. Results go to A, H
    (fused=True, in place) or to outA, outH.

    The rows are copied into C-contiguous buffers (rotating old rows i−1, i, i+1) and the
    new row is computed into a buffer before it is stored: py-pde hands the state over as a
    layout-'A' array, on which numba does not vectorize the inner loops (1.65× slower)."""
    nx, ny = A.shape
    prevA = prevA.copy()
    prevH = prevH.copy()
    Fl = Fl.copy()
    curA = np.empty(ny)
    curH = np.empty(ny)
    nxtA = np.empty(ny)
    nxtH = np.empty(ny)
    oA = np.empty(ny)
    oH = np.empty(ny)
    Fr = np.empty(ny)
    for j in range(ny):
        curA[j] = A[i0, j]
        curH[j] = H[i0, j]
    for i in range(i0, i1):
        if i + 1 < i1:
            for j in range(ny):
                nxtA[j] = A[i + 1, j]
                nxtH[j] = H[i + 1, j]
        else:
            nxtA[:] = lastA
            nxtH[:] = lastH
        _row_update(i, nx, ny, prevA, curA, nxtA, prevH, curH, nxtH, Fl, Fr, oA, oH, c0, c1,
                    inv_dx, inv_dx2, inv_dy2, alpha, alpha_bar, beta, delta0, outflow, source)
        if fused:
            for j in range(ny):
                A[i, j] = oA[j]
                H[i, j] = oH[j]
        else:
            for j in range(ny):
                outA[i, j] = oA[j]
                outH[i, j] = oH[j]
        prevA, curA, nxtA = curA, nxtA, prevA
        prevH, curH, nxtH = curH, nxtH, prevH
        Fl, Fr = Fr, Fl


@numba.njit(cache=True)
def _sweep(A, H, outA, outH, dt, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow,
           source, fused):
    """Rates (fused=False: outA, outH = rates) or one in-place Euler step (fused=True:
    A, H += dt·rate, outA/outH unused) on (nx, ny) arrays, row by row with O(ny) buffers."""
    nx, ny = A.shape
    inv_dx = 1.0 / dx
    c0, c1 = (1.0, dt) if fused else (0.0, 1.0)
    ghost_lo_A = A[0].copy()  # Neumann / zero-gradient ghost rows
    ghost_lo_H = H[0].copy()
    ghost_hi_A = A[nx - 1].copy()
    ghost_hi_H = H[nx - 1].copy()
    _sweep_rows(A, H, outA, outH, 0, nx, ghost_lo_A, ghost_lo_H, ghost_hi_A, ghost_hi_H,
                np.full(ny, J_in), c0, c1, fused, inv_dx, inv_dx * inv_dx, inv_dy2, alpha,
                alpha_bar, beta, delta0, outflow, source)


@numba.njit(cache=True, parallel=True)
def _sweep_parallel(A, H, dt, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow,
                    source, nblocks):
    """In-place Euler step like `_sweep(fused=True)`, split into `nblocks` blocks of rows
    processed in parallel; the old halo rows of each block are saved first."""
    nx, ny = A.shape
    inv_dx = 1.0 / dx
    bounds = np.linspace(0, nx, nblocks + 1).astype(np.int64)
    # halo: old row below each block (i0−1) and old row above it (i1), both unmodified yet
    loA = np.empty((nblocks, ny))
    loH = np.empty((nblocks, ny))
    hiA = np.empty((nblocks, ny))
    hiH = np.empty((nblocks, ny))
    Fl = np.empty((nblocks, ny))
    for b in range(nblocks):
        i0, i1 = bounds[b], bounds[b + 1]
        im = i0 - 1 if i0 > 0 else 0
        ih = i1 if i1 < nx else nx - 1
        loA[b] = A[im]
        loH[b] = H[im]
        hiA[b] = A[ih]
        hiH[b] = H[ih]
        for j in range(ny):
            Fl[b, j] = J_in if i0 == 0 else _face_flux(alpha, H[im, j], A[im, j], H[i0, j],
                                                       A[i0, j])
    for b in numba.prange(nblocks):
        _sweep_rows(A, H, A, H, bounds[b], bounds[b + 1], loA[b], loH[b], hiA[b], hiH[b],
                    Fl[b], 1.0, dt, True, inv_dx, inv_dx * inv_dx, inv_dy2, alpha, alpha_bar,
                    beta, delta0, outflow, source)


class _FusedEulerSolver(EulerSolver):
    """Fixed-step explicit Euler whose single step is the model's fused in-place kernel.

    Used automatically by :meth:`ShallowChutePDE.solve` for ``solver="euler"`` with a
    fixed ``dt`` (what ``eq.solve(state, t_range, dt=dt, solver="euler")`` gives). It is
    the same scheme as py-pde's Euler step ``state += dt * rhs(state)``, without the
    temporaries of the rate array (results agree to round-off, see the tests).
    """

    name = ""  # not registered under a solver name (keeps py-pde's "euler" untouched)

    def _make_single_step_fixed_dt(self, state, dt):
        if self.pde.is_sde or self.adaptive:  # pragma: no cover - guarded in solve()
            return super()._make_single_step_fixed_dt(state, dt)
        return self.pde.make_fused_euler_step(state, dt)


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

    Numerics: cell-centred finite volumes. h is updated in flux form with upwind
    (donor-cell) face fluxes α h³ A, so Σh·dx changes only by the boundary fluxes (round-off
    in a closed chute); an optional fixed influx ``influx`` = J enters through the face at
    x = 0 (the paper's "flux introduced via the boundary condition"), ``outflow=True`` lets
    the material leave freely at x = L (else that face is closed). ∂x h in δ is central
    (zero-gradient ghosts), ∇²A has Neumann ends in x and is periodic in y, the convective
    term is upwinded. Explicit steps need dt ≤ dx²/(2·dim) (checked by :meth:`solve`).
    With ``solver="euler"`` and a fixed dt, :meth:`solve` uses a fused in-place step (the
    same Euler scheme, several times faster on large grids). That step sets |A| < 1e-100
    (``A_TINY``) to 0: decaying and diffusing amplitudes otherwise fill the grid with
    subnormal numbers, which made the arithmetic ~3× slower; a shift of 1e-100 in A is far
    below round-off of any observable.

    Args:
        alpha: α of Eq. (conser) (> 0); give either `alpha` or `mu`
        beta: β of Eq. (beta) (>= 0)
        delta0: δ0, the unperturbed slope parameter
        alpha_bar: ᾱ of the convective term of Eq. (A1). Default 0 (the paper neglects it;
            NOTES.md item 11: the paper's velocity-gap figures match the model without it);
            with `mu` and no `alpha_bar` it is ᾱ(μ) = 0.146 μ.
        mu: μ = g sinφ/η; sets α = 0.12 μ and ᾱ = 0.146 μ as in the paper
        influx: J fed through the face at x = 0 (>= 0; 0 = closed top)
        outflow: free outflow at x = L (True) or a closed end (False)
        source: small constant source s added to the A equation (>= 0, default 0). A = 0 is
            an exact fixed point; s plays the role of weak noise that lets a layer that
            becomes unstable (λ > 0) start flowing (used by the chute-flux scene).
        fused: use the fused Euler step in :meth:`solve` (default True)
        threads: > 1 runs the fused step on that many row blocks in parallel (numba
            threads; on a loaded 2-core machine 1 is usually fastest)
    """

    field_names = ("A", "h")

    def __init__(self, alpha: float | None = None, beta: float = 0.25, delta0: float = 1.0, *,
                 alpha_bar: float | None = None, mu: float | None = None, influx: float = 0.0,
                 outflow: bool = True, source: float = 0.0, fused: bool = True,
                 threads: int = 1):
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
        self.beta = check_positive("beta", beta, allow_zero=True,
                                   why="β = 1/(φ1−φ0) >= 0 of Eq. (beta)")
        self.delta0 = check_range("delta0", delta0, -10.0, 10.0)
        self.influx = check_positive("influx", influx, allow_zero=True)
        if not isinstance(outflow, (bool, np.bool_)):
            raise ParameterError(f"outflow must be True or False, got {outflow!r}")
        self.outflow = bool(outflow)
        self.source = check_positive("source", source, allow_zero=True)
        self.fused = bool(fused)
        threads = check_range("threads", threads, 1, 64)
        if threads != int(threads):
            raise ParameterError(f"threads must be an integer >= 1, got {threads!r}")
        self.threads = int(threads)
        self.mu = mu
        self._store_spec(alpha=alpha, beta=beta, delta0=delta0, alpha_bar=alpha_bar, mu=mu,
                         influx=influx, outflow=outflow, source=source, fused=fused,
                         threads=threads)

    # -- description --------------------------------------------------------------------
    @property
    def expression(self) -> str:
        conv = f" - {self.alpha_bar:g}*h**2*A*d_dx(A)" if self.alpha_bar else ""
        src = f" + {self.source:g}" if self.source else ""
        d = f"({self.delta0:g} - {self.beta:g}*d_dx(h))"
        return (f"d_t(A) = (delta - 1 - pi**2/(4*h**2))*A + laplace(A) + 8*(2-delta)/(3*pi)*A**2"
                f" - 3/4*A**3{conv}{src},  delta = {d};  "
                f"d_t(h) = -d_dx({self.alpha:g}*h**3*A)  [influx J={self.influx:g} at x=0, "
                f"{'free outflow' if self.outflow else 'closed'} at x=L]")

    # -- grids and states -----------------------------------------------------------------
    @staticmethod
    def make_grid(L: float, N: int, Ly: float | None = None, Ny: int | None = None) -> CartesianGrid:
        """1D grid [0, L] with N cells, or 2D [0, L]×[0, Ly] with N×Ny cells (y periodic)."""
        L = check_positive("L", L)
        N = int(check_range("N", N, 3, 1e8))
        if Ly is None:
            return CartesianGrid([[0.0, L]], [N], periodic=[False])
        Ly = check_positive("Ly", Ly)
        Ny = int(check_range("Ny", Ny, 1, 1e8))
        return CartesianGrid([[0.0, L], [0.0, Ly]], [N, Ny], periodic=[False, True])

    def _check_grid(self, grid) -> None:
        if not isinstance(grid, CartesianGrid) or grid.dim not in (1, 2):
            raise ParameterError("ShallowChutePDE needs a 1D or 2D CartesianGrid "
                                 "(use ShallowChutePDE.make_grid)")
        if grid.periodic[0]:
            raise ParameterError("the downhill axis x must not be periodic")
        if grid.dim == 2 and not grid.periodic[1]:
            raise ParameterError("the cross-slope axis y must be periodic")

    def initial_state(self, grid, h0: float, A0: float = 0.0, *, bump_amplitude: float = 0.0,
                      bump_position=None, bump_width: float = 5.0) -> FieldCollection:
        """Uniform layer h = h0 with amplitude A0, plus an optional Gaussian bump of A
        (the paper's localized perturbation) of height `bump_amplitude` and width
        `bump_width` at `bump_position` (x or (x, y); default x = L/4, y = Ly/2)."""
        self._check_grid(grid)
        h0 = check_positive("h0", h0)
        A0 = check_positive("A0", A0, allow_zero=True)
        bump_amplitude = check_finite("bump_amplitude", bump_amplitude)
        bump_width = check_positive("bump_width", bump_width)
        A = np.full(grid.shape, A0)
        if bump_amplitude:
            (x0, x1), *rest = grid.axes_bounds
            if bump_position is None:
                pos = [x0 + 0.25 * (x1 - x0)] + [0.5 * (a + b) for a, b in rest]
            else:
                pos = list(np.atleast_1d(bump_position).astype(float))
                if len(pos) != grid.dim:
                    raise ParameterError(f"bump_position needs {grid.dim} coordinate(s)")
            r2 = sum((c - p) ** 2 for c, p in zip(np.meshgrid(*grid.axes_coords, indexing="ij"), pos))
            bump = bump_amplitude * np.exp(-r2 / (2 * bump_width**2))
            A = A + np.where(np.abs(bump) < A_TINY, 0.0, bump)
        return FieldCollection([ScalarField(grid, A, label="A"),
                                ScalarField(grid, np.full(grid.shape, h0), label="h")])

    def check_state(self, state) -> str | None:
        h = state[1].data
        if not np.all(np.isfinite(state.data)):
            return "A or h is not finite (NaN/inf)"
        hmin = float(h.min())
        if hmin <= 0.0:
            i = np.unravel_index(int(np.argmin(h)), h.shape)
            return f"the layer thickness h={hmin:g} <= 0 at cell {tuple(int(k) for k in i)}"
        dt = getattr(self, "_dt", None)
        if dt:
            cfl = self.cfl_number(state, dt)
            if cfl > 1.0:
                return (f"the advective CFL number max(3αh²|A| + ᾱh²|A|)·dt/dx = {cfl:.4g} > 1 "
                        f"(dt={dt:g}): the explicit upwind step is unstable; reduce dt")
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
        dx = grid.discretization[0]
        inv_dy2 = 1.0 / grid.discretization[1] ** 2 if grid.dim == 2 else 0.0
        return (float(dx), float(inv_dy2), self.alpha, self.alpha_bar, self.beta,
                self.delta0, self.influx, self.outflow, self.source)

    def evolution_rate(self, state, t: float = 0):
        """NumPy reference implementation of the same finite-volume scheme."""
        grid = state.grid
        dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow, source = self._kernel_args(grid)
        A = state[0].data
        h = state[1].data
        if grid.dim == 1:
            A, h = A[:, None], h[:, None]
        # ghost rows (Neumann / zero-gradient)
        Ag = np.concatenate([A[:1], A, A[-1:]])
        hg = np.concatenate([h[:1], h, h[-1:]])
        lap = (Ag[2:] - 2 * A + Ag[:-2]) / dx**2
        lap = lap + (np.roll(A, -1, axis=1) - 2 * A + np.roll(A, 1, axis=1)) * inv_dy2
        delta = slope_delta(delta0, beta, (hg[2:] - hg[:-2]) / (2 * dx))
        rate_A = (growth_rate(h, delta) * A + lap + quadratic_coefficient(delta) * A**2
                  - 0.75 * A**3)
        if alpha_bar:
            u = alpha_bar * h**2 * A
            back = (A - Ag[:-2]) / dx
            fwd = (Ag[2:] - A) / dx
            rate_A = rate_A - u * np.where(u >= 0, back, fwd)
        rate_A = rate_A + source
        J = alpha * h**3 * A
        inner = np.where(A[:-1] + A[1:] >= 0, J[:-1], J[1:])
        first = np.full((1, A.shape[1]), J_in)
        last = (np.where(A[-1:] > 0, J[-1:], 0.0) if outflow else np.zeros((1, A.shape[1])))
        F = np.concatenate([first, inner, last])
        rate_h = -(F[1:] - F[:-1]) / dx
        if grid.dim == 1:
            rate_A, rate_h = rate_A[:, 0], rate_h[:, 0]
        return FieldCollection([ScalarField(grid, rate_A, label="A"),
                                ScalarField(grid, rate_h, label="h")])

    def make_evolution_rate(self, state, backend="numba"):
        """Compiled right-hand side (plain function calling the cached numba kernel)."""
        args = self._kernel_args(state.grid)
        dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow, source = args
        one_d = state.grid.dim == 1

        if one_d:
            def rhs(state_data, t):
                out = np.empty_like(state_data)
                _sweep(state_data[0][:, None], state_data[1][:, None], out[0][:, None],
                       out[1][:, None], 0.0, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in,
                       outflow, source, False)
                return out
        else:
            def rhs(state_data, t):
                out = np.empty_like(state_data)
                _sweep(state_data[0], state_data[1], out[0], out[1], 0.0, dx, inv_dy2, alpha,
                       alpha_bar, beta, delta0, J_in, outflow, source, False)
                return out

        return rhs

    def make_fused_euler_step(self, state, dt: float):
        """One in-place explicit Euler step ``data += dt·rate(data)`` (a plain function
        ``step(state_data, t) -> state_data`` that the numba backend compiles)."""
        args = self._kernel_args(state.grid)
        dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow, source = args
        dt = float(dt)
        nblocks = min(self.threads, state.grid.shape[0])
        if state.grid.dim == 1:
            def step(state_data, t):
                A, H = state_data[0][:, None], state_data[1][:, None]
                _sweep(A, H, A, H, dt, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in,
                       outflow, source, True)
                return state_data
        elif nblocks > 1:
            def step(state_data, t):
                _sweep_parallel(state_data[0], state_data[1], dt, dx, inv_dy2, alpha,
                                alpha_bar, beta, delta0, J_in, outflow, source, nblocks)
                return state_data
        else:
            def step(state_data, t):
                A, H = state_data[0], state_data[1]
                _sweep(A, H, A, H, dt, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in,
                       outflow, source, True)
                return state_data

        return step

    # -- solving ----------------------------------------------------------------------------
    def max_stable_dt(self, grid) -> float:
        """Explicit diffusion limit dx²/(2·dim) of the A equation (smallest spacing)."""
        return float(min(grid.discretization) ** 2 / (2 * grid.dim))

    def solve(self, state, t_range, dt=None, tracker="auto", *, backend="auto",
              solver="euler", ret_info=False, **kwargs):
        """py-pde ``solve``; validates dt and, for ``solver="euler"`` with a fixed dt on
        the numba backend, uses the fused in-place Euler step (same scheme)."""
        self._check_grid(state.grid)
        if dt is not None and solver in ("euler", "runge-kutta", "rk", "explicit",
                                         "adams-bashforth", "explicit_mpi"):
            dt = check_positive("dt", dt)
            lim = self.max_stable_dt(state.grid)
            if dt > lim * (1 + 1e-12):
                raise ParameterError(f"dt={dt:g} exceeds the explicit stability limit "
                                     f"dx²/(2·dim)={lim:g} of the A equation")
        self._dt = dt if solver in ("euler", "runge-kutta", "rk", "adams-bashforth") else None
        use_fused = (self.fused and solver == "euler" and dt is not None
                     and not kwargs.get("adaptive", False) and backend in ("auto", "numba"))
        if use_fused:
            solver = _FusedEulerSolver
            backend = "numba"
            kwargs.setdefault("adaptive", False)
        return super().solve(state, t_range, dt=dt, tracker=tracker, backend=backend,
                             solver=solver, ret_info=ret_info, **kwargs)
