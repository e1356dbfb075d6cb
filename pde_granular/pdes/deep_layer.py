"""Deep granular layers: depth of the fluidized layer z0 and slope parameter δ.

Sec. IV A of Aranson & Tsimring, PRE 65, 061303 (2002); see :class:`DeepLayerPDE`.
The compiled kernels here (``z0_rate_row``, ``delta_flux_rate``) are shared with the
rotating drum (:mod:`pde_granular.pdes.rotating_drum`).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField
from pde.solvers import EulerSolver

from ..closures import convection_G_definition, convection_G_tanh, flux_f, source_F
from ..errors import ParameterError, check_finite, check_positive
from .base import GranularPDE

__all__ = [
    "DeepLayerPDE",
    "SubcycledEulerSolver",
    "CONVECTION_FORMS",
    "z0_rates",
    "positivity_dt",
    "stable_substep",
    "exp_euler_substep",
    "advance_outer_step",
]

_PI2 = math.pi**2

#: convection coefficient forms: name -> integer code used in the kernels
CONVECTION_FORMS = {"G1": 0, "definition": 1, "none": 2}


# ---------------------------------------------------------------------------------------
# Compiled kernels. Cell-centred grid x_i, spacing dx; ghost values gl, gr (left/right)
# carry the boundary conditions: Dirichlet z0 = 0 on the face -> ghost = −z0_edge;
# Neumann -> ghost = z0_edge; periodic -> the opposite edge.
#   z0_t = (z0_{i+1} − 2 z0_i + z0_{i−1})/dx² + F(z0_i, δ_i) − v_i D z0,  v_i = μ G(z0_i)
#   (D z0 the first-order upwind difference by the sign of v_i), Eq. (z0)/(z00).
#   δ_t  = −(q_{i+1/2} − q_{i−1/2})/dx,   q_{i+1/2} = −c (f(z0_{i+1}) − f(z0_i))/dx
#   (flux form of δ_t = c ∂x² f(z0), Eq. (delta) with c = μβ/3; f is odd, so the
#   Dirichlet ghost gives f = 0, i.e. zero mass flux J, on the wall face).
# ---------------------------------------------------------------------------------------


@numba.njit(cache=True)
def _G(z0, conv):
    if conv == 0:
        return convection_G_tanh(z0)
    if conv == 1:
        return convection_G_definition(z0)
    return 0.0


@numba.njit(cache=True)
def z0_transport(z0, gl, gr, inv_dx, mu, conv, out):
    """Diffusion and upwind convection of z0, ∂x² z0 − μ G(z0) ∂x z0, into `out`."""
    n = z0.size
    inv_dx2 = inv_dx * inv_dx
    for i in range(n):
        zm = z0[i - 1] if i > 0 else gl
        zp = z0[i + 1] if i < n - 1 else gr
        zc = z0[i]
        v = mu * _G(zc, conv)
        if v >= 0.0:
            adv = v * (zc - zm) * inv_dx
        else:
            adv = v * (zp - zc) * inv_dx
        out[i] = (zp - 2.0 * zc + zm) * inv_dx2 - adv


@numba.njit(cache=True)
def z0_rates(z0, delta, gl, gr, inv_dx, mu, conv, out):
    """Rate of z0 (Eq. z0) for all cells into `out`, ghosts `gl`, `gr`."""
    z0_transport(z0, gl, gr, inv_dx, mu, conv, out)
    for i in range(z0.size):
        out[i] += source_F(z0[i], delta[i])


@numba.njit(cache=True)
def delta_flux_rate(z0, gl, gr, inv_dx, c, out):
    """out_i = c ∂x² f(z0) in flux form: −(q_{i+1/2} − q_{i−1/2})/dx, ghosts gl, gr."""
    n = z0.size
    inv_dx2 = inv_dx * inv_dx
    fl = flux_f(gl)
    fc = flux_f(z0[0])
    for i in range(n):
        fr = flux_f(z0[i + 1]) if i < n - 1 else flux_f(gr)
        out[i] = c * (fr - 2.0 * fc + fl) * inv_dx2
        fl = fc
        fc = fr


@numba.njit(cache=True)
def _ghosts(z0, bc):
    """Ghost values for bc: 0 Neumann, 1 periodic, 2 Dirichlet z0 = 0 on the faces."""
    n = z0.size
    if bc == 0:
        return z0[0], z0[n - 1]
    if bc == 1:
        return z0[n - 1], z0[0]
    return -z0[0], -z0[n - 1]


@numba.njit(cache=True)
def _rhs_kernel(data, inv_dx, mu, c, conv, bc, omega, reg, out):
    """Full rates: Eq. (z0)/(z00) into out[0], Eq. (delta)/(delta0) into out[1]."""
    z0 = data[0]
    gl, gr = _ghosts(z0, bc)
    z0_rates(z0, data[1], gl, gr, inv_dx, mu, conv, out[0])
    delta_flux_rate(z0, gl, gr, inv_dx, c, out[1])
    for i in range(z0.size):
        out[1, i] += omega - reg[i] * data[1, i]


@numba.njit(cache=True)
def clip_negative(z0):
    """Set negative entries to 0 and return the removed amount (safety net only)."""
    removed = 0.0
    for i in range(z0.size):
        if z0[i] < 0.0:
            removed -= z0[i]
            z0[i] = 0.0
    return removed


@numba.njit(cache=True)
def exp_euler_substep(data, h, gl, gr, inv_dx, mu, c, conv, omega, reg, tmp):
    """One sub-step of length h: exponential Euler for the reaction of z0, explicit Euler
    for its transport and for δ.

    z0_i ← z0_i exp(h φ_i) + h T_i with φ_i = F(z0_i, δ_i)/z0_i (→ δ_i − 1 at z0 = 0) and
    T_i the diffusion and upwind convection; δ_i ← δ_i + h (c ∂x² f(z0) + Ω − r_i δ_i).
    The reaction factor is exact for the linear decay of quiescent phases (z0 ~ 1e-20
    keeps its relative accuracy: no O(φ² h) error per step in log z0), and z0 stays ≥ 0
    when h obeys :func:`stable_substep`.
    """
    z0 = data[0]
    delta = data[1]
    n = z0.size
    delta_flux_rate(z0, gl, gr, inv_dx, c, tmp[1])
    z0_transport(z0, gl, gr, inv_dx, mu, conv, tmp[0])
    for i in range(n):
        zc = z0[i]
        phi = source_F(zc, delta[i]) / zc if zc > 0.0 else delta[i] - 1.0
        z0[i] = zc * math.exp(h * phi) + h * tmp[0, i]
        delta[i] += h * (tmp[1, i] + omega - reg[i] * delta[i])


@numba.njit(cache=True)
def advance_outer_step(data, dt, inv_dx, mu, beta, conv, bc, omega, reg, safety, tmp):
    """Advance by dt with sub-steps h = min(remaining, stable_substep(state)); returns
    the number of sub-steps. The sequence is a pure function of the state."""
    c = mu * beta / 3.0
    remaining = dt
    k = 0
    while remaining > 0.0:
        h = stable_substep(data, inv_dx, mu, beta, conv, bc == 2, safety)
        if h >= remaining * (1.0 - 1e-12):
            h = remaining
        gl, gr = _ghosts(data[0], bc)
        exp_euler_substep(data, h, gl, gr, inv_dx, mu, c, conv, omega, reg, tmp)
        remaining -= h
        k += 1
    return k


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
    c = mu * beta / 3.0
    dt_delta = dx**2 / (2.0 * c * (3.0 * z0_max**2 + 2.0 * _PI2))
    return min(dt_pos, dt_delta)


@numba.njit(cache=True)
def stable_substep(data, inv_dx, mu, beta, conv, dirichlet, safety):
    """Largest explicit-Euler step for the *current* state that keeps z0 ≥ 0 and the
    δ equation stable (the state-dependent version of :func:`positivity_dt`).

    Positivity: every weight of the explicit update of z0 is non-negative when
    h (k_d/dx² + k_a max|v|/dx + max(0, −min F/z0)) ≤ 1 (k_d = 3, k_a = 2 at a
    Dirichlet wall, else 2, 1; F/z0 → δ − 1 at z0 = 0). Stability of δ:
    h ≤ dx²/(2 c f'(max z0)), c = μβ/3. Returns `safety` times the minimum.
    """
    z0 = data[0]
    delta = data[1]
    zmax = 0.0
    vmax = 0.0
    react = 0.0
    for i in range(z0.size):
        z = z0[i]
        if z > zmax:
            zmax = z
        v = abs(mu * _G(z, conv))
        if v > vmax:
            vmax = v
        if z > 0.0:
            r = -source_F(z, delta[i]) / z
        else:
            r = 1.0 - delta[i]
        if r > react:
            react = r
    kd = 3.0 if dirichlet else 2.0
    ka = 2.0 if dirichlet else 1.0
    h_pos = 1.0 / (kd * inv_dx * inv_dx + ka * vmax * inv_dx + react)
    c = mu * beta / 3.0
    h_delta = 1.0 / (2.0 * c * (3.0 * zmax * zmax + 2.0 * _PI2) * inv_dx * inv_dx)
    return safety * min(h_pos, h_delta)


class SubcycledEulerSolver(EulerSolver):
    """Fixed outer step, state-dependent positivity-preserving sub-steps inside.

    py-pde name ``"deep-layer-euler"``. Each outer step `dt` (the step that trackers,
    post-step hooks and the drum noise see) is split into sub-steps
    h ≤ :func:`stable_substep` (recomputed from the current state before every
    sub-step), each an exponential-Euler step for the reaction of z0 and an explicit
    Euler step for the rest (:func:`exp_euler_substep`): z0 ≥ 0 and stability hold by
    construction, quiescent phases (z0 ~ 1e-20) keep their relative accuracy and run at
    the outer step, avalanches (z0 ~ 10, stiff δ flux) take as many sub-steps as they
    need. The sub-step sequence is a pure function of the state, so a run resumed at an
    outer step reproduces the uninterrupted run exactly. Needs a PDE with
    ``make_outer_stepper(state, safety)`` (DeepLayerPDE, RotatingDrumPDE). First order
    in time.
    """

    name = "deep-layer-euler"

    def __init__(self, pde, *, backend="auto", safety: float = 0.9, **kwargs):
        kwargs.pop("adaptive", None)
        if kwargs:
            raise ParameterError(f"deep-layer-euler: unknown options {sorted(kwargs)}")
        super().__init__(pde, backend=backend, adaptive=False)
        if not 0 < safety <= 1:
            raise ParameterError(f"safety={safety:g} must be in (0, 1]")
        self.safety = float(safety)

    def _make_single_step_fixed_dt(self, state, dt):
        outer = self.pde.make_outer_stepper(state, self.safety)

        def single_step(state_data, t):
            outer(state_data, dt)
            return state_data

        return single_step


class DeepLayerPDE(GranularPDE):
    r"""Avalanches in deep layers: fluidized depth z0(x, t) and slope parameter δ(x, t).

    Eqs. (z0) and (delta) of Sec. IV A:

    .. math::
        \partial_t z_0 &= \partial_x^2 z_0 + F(z_0, \delta) - \mu G(z_0)\,\partial_x z_0 \\
        \partial_t \delta &= \frac{\mu\beta}{3}\,\partial_x^2 f(z_0)

    with F of Eq. (F1) (:func:`~pde_granular.closures.source_F`, series below z0 = ½,
    accurate to ~1e-13 relative), G of Eq. (G1) by default (``convection="G1"``) or G
    from the paper's definitions (``"definition"``, paper-notes item 4: changes sign at
    z0 ≈ 2.83, → −π²/3; ``"none"`` drops the term), and f(z0) = z0(z0² + 2π²),
    Eq. (ff). The surface height follows from ∂t h = −(μ/3) ∂x f(z0), Eq. (h2), i.e.
    ∂x h = −(δ − δ0)/β (Eq. beta). x runs downhill (the convection velocity μG > 0
    points to +x).

    Numerics: cell-centred finite differences; the convective term is first-order
    upwind by the sign of G; δ's equation is in flux form, so ∫δ dx changes only by
    the boundary fluxes (zero for ``bc="neumann"``: closed ends, ∂x z0 = 0 = ∂x J; or
    ``"periodic"``). Recommended solver: ``solver="deep-layer-euler"``
    (:class:`SubcycledEulerSolver`: state-dependent sub-steps, exponential Euler for
    the reaction of z0, z0 ≥ 0 by construction). Plain explicit Euler keeps z0 ≥ 0 for
    dt ≤ :meth:`max_dt` (checked by :meth:`check_dt`). A post-step hook clips any
    negative z0 that another solver might produce and accumulates the clipped amount
    in the solver's ``post_step_data`` (0 in every tested run).

    Fields (``field_names``): ``z0``, ``delta``.
    """

    field_names = ("z0", "delta")

    def __init__(
        self, mu: float = 0.2, beta: float = 3.15, *, convection: str = "G1", bc: str = "neumann"
    ):
        super().__init__()
        self.mu = check_positive("mu", mu)
        self.beta = check_positive("beta", beta)
        if convection not in CONVECTION_FORMS:
            raise ParameterError(
                f"convection={convection!r} must be one of {', '.join(CONVECTION_FORMS)}"
            )
        if bc not in ("neumann", "periodic"):
            raise ParameterError(f"bc={bc!r} must be 'neumann' or 'periodic'")
        self.convection = convection
        self.bc = bc
        self._store_spec(mu=self.mu, beta=self.beta, convection=convection, bc=bc)

    # -- description ------------------------------------------------------------------
    @property
    def expression(self) -> str:
        g = {"G1": "G1(z0)", "definition": "G_def(z0)", "none": "0"}[self.convection]
        return (
            f"d_t z0 = lap(z0) + F(z0, delta) - {self.mu:g}*{g}*d_x z0; "
            f"d_t delta = {self.mu * self.beta / 3:g} * lap(z0*(z0^2 + 2 pi^2))"
        )

    @property
    def _bc_code(self) -> int:
        return {"neumann": 0, "periodic": 1}[self.bc]

    def max_dt(self, dx: float, z0_max: float, delta_min: float = 0.0) -> float:
        """Explicit-Euler bound keeping z0 ≥ 0 and δ stable (see :func:`positivity_dt`)."""
        return positivity_dt(
            dx,
            self.mu,
            self.beta,
            z0_max,
            dirichlet=self._bc_code == 2,
            convection=self.convection,
            delta_min=delta_min,
        )

    def _outer_args(self, state):
        """(omega, reg) of the δ equation: 0 and zeros for the open chute."""
        return 0.0, np.zeros(state.grid.shape[0])

    def make_outer_stepper(self, state, safety: float = 0.9):
        """Compiled ``advance(state_data, dt)`` doing one outer step of
        :class:`SubcycledEulerSolver`."""
        inv_dx = 1.0 / state.grid.discretization[0]
        mu, beta = self.mu, self.beta
        conv = CONVECTION_FORMS[self.convection]
        bc = self._bc_code
        omega, reg = self._outer_args(state)
        reg = np.ascontiguousarray(reg, dtype=float)
        safety = float(safety)
        n = state.grid.shape[0]

        @numba.njit
        def advance(data, dt):
            tmp = np.empty((2, n))
            return advance_outer_step(data, dt, inv_dx, mu, beta, conv, bc, omega, reg, safety, tmp)

        return advance

    def check_dt(self, dt: float, dx: float, z0_max: float, delta_min: float = 0.0) -> float:
        """Raise ParameterError if `dt` exceeds :meth:`max_dt`; return dt."""
        dt = check_positive("dt", dt)
        bound = self.max_dt(dx, z0_max, delta_min)
        if dt > bound:
            raise ParameterError(
                f"dt={dt:g} is too large for dx={dx:g}, z0_max={z0_max:g}: explicit Euler "
                f"needs dt <= {bound:.4g} (z0 >= 0 and stable diffusion of delta)"
            )
        return dt

    # -- states -----------------------------------------------------------------------
    def make_grid(self, L: float, dx: float) -> CartesianGrid:
        L = check_positive("L", L)
        dx = check_positive("dx", dx)
        n = max(int(round(L / dx)), 4)
        return CartesianGrid([[0.0, L]], n, periodic=self.bc == "periodic")

    def initial_state(
        self,
        grid: CartesianGrid,
        *,
        delta0: float,
        z0_background: float = 1e-6,
        bump_amplitude: float = 3.0,
        bump_x: float | None = None,
        bump_width: float = 10.0,
    ) -> FieldCollection:
        """Uniform slope δ0 and a tiny fluidized depth plus a Gaussian bump of z0 at
        `bump_x` (the localized perturbation that triggers an avalanche)."""
        delta0 = check_finite("delta0", delta0)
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
        z0 = np.asarray(state[0].data)
        if np.any(z0 < 0):
            return f"negative fluidized depth z0 (min {z0.min():g})"
        return None

    # -- right-hand side --------------------------------------------------------------
    def _ghost_np(self, z0):
        if self._bc_code == 0:
            return z0[0], z0[-1]
        if self._bc_code == 1:
            return z0[-1], z0[0]
        return -z0[0], -z0[-1]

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
        q = -(self.mu * self.beta / 3.0) * (ff[1:] - ff[:-1]) * inv_dx  # face fluxes
        rd = -(q[1:] - q[:-1]) * inv_dx + extra_delta_rate
        return rz, rd

    def evolution_rate(self, state, t: float = 0):
        z0 = np.asarray(state[0].data, float)
        delta = np.asarray(state[1].data, float)
        inv_dx = 1.0 / state.grid.discretization[0]
        gl, gr = self._ghost_np(z0)
        omega, reg = self._outer_args(state)
        rz, rd = self._rates_numpy(z0, delta, gl, gr, inv_dx, omega - reg * delta)
        rate = state.copy()
        rate[0].data[:] = rz
        rate[1].data[:] = rd
        return rate

    def make_evolution_rate(self, state, backend="numba"):
        inv_dx = 1.0 / state.grid.discretization[0]
        mu = self.mu
        c = self.mu * self.beta / 3.0
        conv = CONVECTION_FORMS[self.convection]
        bc = self._bc_code
        omega, reg = self._outer_args(state)
        reg = np.ascontiguousarray(reg, dtype=float)

        def rhs(state_data, t):
            out = np.empty_like(state_data)
            _rhs_kernel(state_data, inv_dx, mu, c, conv, bc, omega, reg, out)
            return out

        return rhs

    def make_post_step_hook(self, state, backend="numba"):
        """Clip negative z0 (safety net; with dt <= max_dt nothing is clipped)."""

        def hook(state_data, t, post_step_data):
            post_step_data[0] += clip_negative(state_data[0])
            return state_data, post_step_data

        return hook, np.zeros(1)
