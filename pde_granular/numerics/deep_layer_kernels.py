"""Compiled kernels of the z0–δ models (deep layers, rotating drum; Sec. IV).

Cell-centred grid x_i, spacing dx; the ghost values gl, gr of z0 carry its boundary
conditions in the vocabulary of :mod:`pde_granular.numerics.stencils` (translated from
the model's py-pde ``bc`` by :func:`~pde_granular.numerics.stencils.bc_codes`):
z0 = 0 on a wall face gives the ghost −z0_edge, ∂x z0 = 0 the ghost z0_edge, periodic
the opposite edge.

  z0_t = (z0_{i+1} − 2 z0_i + z0_{i−1})/dx² + F(z0_i, δ_i) − v_i D z0,  v_i = μ G(z0_i)
  (D z0 the first-order upwind difference by the sign of v_i), Eq. (z0)/(z00);
  δ_t  = −(q_{i+1/2} − q_{i−1/2})/dx + Ω − r_i δ_i,  q_{i+1/2} = −c (f(z0_{i+1}) − f(z0_i))/dx
  (flux form of δ_t = c ∂x² f(z0), Eq. (delta)/(delta0) with c = μβ/3; f is odd, so the
  ghost −z0 gives f = 0, i.e. zero mass flux J, on a wall face).

The three-point differences are written out in the loops (in this evaluation order) and
not through :func:`~pde_granular.numerics.stencils.laplace_1d` /
:func:`~pde_granular.numerics.stencils.upwind_difference`: those group the same sums
differently (division by dx instead of multiplication by 1/dx, the other summation
order), and the avalanche regimes of the drum amplify a round-off difference into a
different avalanche timing, so the stored reference runs would change; the ghost rule
is the shared :func:`~pde_granular.numerics.stencils.ghost`.

Time stepping (:func:`run_outer_steps`, the fused loop of
:class:`~pde_granular.numerics.solvers.subcycled_euler.SubcycledEulerSolver`): each
outer step dt is split into sub-steps h ≤ :func:`stable_substep` (recomputed from the
current state), each either

* ``"lie"`` (first order): exponential Euler for the reaction of z0 and explicit Euler
  for its transport and for δ, in one update (:func:`lie_substep`),
* ``"forward-backward"`` (first order): the same z0 update, then δ with its flux
  c ∂x² f(z0) from the *updated* z0 (:func:`forward_backward_substep`): the coupled
  z0–δ oscillation then limits h ∝ dx instead of the δ-flux bound ∝ dx², or
* ``"strang"`` (second order): R(h/2) T(h) R(h/2) with R the reaction z0' = F(z0, δ)
  at frozen δ by the exponential midpoint rule (z0 ← z0 exp(h φ(z0 e^{hφ(z0)/2})),
  φ = F/z0: positive for any h, second order, exact for the linear decay of quiescent
  phases) and T the transport of z0 and the δ equation by Heun's method (SSP-RK2: a
  convex combination of two explicit Euler steps, so z0 ≥ 0 under the same bound).

After every outer step: the optional noise of the drum (counter-based,
:func:`~pde_granular.numerics.noise.add_reflected_noise`) and the z0 ≥ 0 safety net
(:func:`clip_negative`, the clipped amount summed in the solver's post-step data).
Every model parameter is a runtime argument: one compilation (cached on disk) serves
every instance, grid and solve.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ..closures import convection_G_definition, convection_G_tanh, flux_f, source_F
from .noise import add_reflected_noise
from .stencils import VALUE, ghost

__all__ = [
    "CONVECTION_CODES",
    "SPLITTINGS",
    "FPARAM_NAMES",
    "IPARAM_NAMES",
    "z0_transport",
    "z0_rates",
    "delta_flux_rate",
    "ghosts",
    "rhs_kernel",
    "clip_negative",
    "lie_substep",
    "strang_substep",
    "forward_backward_substep",
    "stable_substep",
    "run_outer_steps",
]

_PI2 = math.pi**2

#: convection coefficient forms: name -> integer code used in the kernels
CONVECTION_CODES = {"G1": 0, "definition": 1, "none": 2}
#: sub-step schemes: name -> integer code
SPLITTINGS = {"lie": 0, "strang": 1, "forward-backward": 2}
#: upper bound of ∂F/∂δ = √2 − 2 z0/(e^{√2 z0} − 1) over z0 ≥ 0 (Eq. F1; → √2 for z0 ≫ 1)
_DF_DDELTA_MAX = math.sqrt(2.0)
#: layout of the float parameter vector of :func:`run_outer_steps`
FPARAM_NAMES = ("dx", "mu", "beta", "omega", "safety", "lo_value", "hi_value", "noise", "noise_dt")
#: layout of the integer parameter vector of :func:`run_outer_steps`
IPARAM_NAMES = ("convection", "lo_kind", "hi_kind", "splitting", "seed")


@numba.njit(cache=True)
def _G(z0, conv):
    if conv == 0:
        return convection_G_tanh(z0)
    if conv == 1:
        return convection_G_definition(z0)
    return 0.0


@numba.njit(cache=True)
def ghosts(z0, lo_kind, lo_val, hi_kind, hi_val, dx):
    """(left, right) ghost values of z0 (see :mod:`pde_granular.numerics.stencils`)."""
    n = z0.size
    return (
        ghost(z0[0], z0[n - 1], lo_kind, lo_val, dx),
        ghost(z0[n - 1], z0[0], hi_kind, hi_val, dx),
    )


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
def rhs_kernel(data, dx, mu, c, conv, lo_kind, lo_val, hi_kind, hi_val, omega, reg, out):
    """Full rates: Eq. (z0)/(z00) into out[0], Eq. (delta)/(delta0) into out[1]."""
    z0 = data[0]
    inv_dx = 1.0 / dx
    gl, gr = ghosts(z0, lo_kind, lo_val, hi_kind, hi_val, dx)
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


@numba.njit(cache=True, inline="always")
def _phi(z, d):
    """Reaction rate per unit depth F(z0, δ)/z0 (→ δ − 1 at z0 = 0)."""
    return source_F(z, d) / z if z > 0.0 else d - 1.0


@numba.njit(cache=True)
def _reaction_half(z0, delta, h):
    """z0 ← z0 exp(h φ(z0 e^{h φ(z0)/2})) at frozen δ: the exponential midpoint rule for
    z0' = F(z0, δ) over h (second order; z0 > 0 stays > 0, z0 = 0 stays 0)."""
    for i in range(z0.size):
        z = z0[i]
        d = delta[i]
        zm = z * math.exp(0.5 * h * _phi(z, d))
        z0[i] = z * math.exp(h * _phi(zm, d))


@numba.njit(cache=True)
def _transport_euler(
    src, dst, h, dx, mu, c, conv, lo_kind, lo_val, hi_kind, hi_val, omega, reg, rate
):
    """dst = src + h L(src), L the transport of z0 and the full δ rate (no reaction)."""
    inv_dx = 1.0 / dx
    z0 = src[0]
    gl, gr = ghosts(z0, lo_kind, lo_val, hi_kind, hi_val, dx)
    z0_transport(z0, gl, gr, inv_dx, mu, conv, rate[0])
    delta_flux_rate(z0, gl, gr, inv_dx, c, rate[1])
    for i in range(z0.size):
        dst[0, i] = z0[i] + h * rate[0, i]
        dst[1, i] = src[1, i] + h * (rate[1, i] + omega - reg[i] * src[1, i])


@numba.njit(cache=True)
def strang_substep(data, h, dx, mu, c, conv, lo_kind, lo_val, hi_kind, hi_val, omega, reg, tmp):
    """One second-order sub-step R(h/2) T(h) R(h/2) (see the module docstring); `tmp`
    has at least 6 rows of the grid size."""
    _reaction_half(data[0], data[1], 0.5 * h)
    u1 = tmp[0:2]
    u2 = tmp[2:4]
    rate = tmp[4:6]
    _transport_euler(
        data, u1, h, dx, mu, c, conv, lo_kind, lo_val, hi_kind, hi_val, omega, reg, rate
    )
    _transport_euler(u1, u2, h, dx, mu, c, conv, lo_kind, lo_val, hi_kind, hi_val, omega, reg, rate)
    for k in range(2):
        for i in range(data.shape[1]):
            data[k, i] = 0.5 * (data[k, i] + u2[k, i])
    _reaction_half(data[0], data[1], 0.5 * h)


@numba.njit(cache=True)
def stable_substep(data, inv_dx, mu, beta, conv, dirichlet, safety, splitting=0):
    """Largest explicit-Euler step for the *current* state that keeps z0 ≥ 0 and the
    δ equation stable (the state-dependent version of the bound in
    :meth:`~pde_granular.pdes.deep_layer.DeepLayerPDE.stable_dt`).

    Positivity: every weight of the explicit update of z0 is non-negative when
    h (k_d/dx² + k_a max|v|/dx + max(0, −min F/z0)) ≤ 1 (k_d = 3, k_a = 2 at a
    Dirichlet wall, else 2, 1; F/z0 → δ − 1 at z0 = 0). Stability of δ:
    h ≤ dx²/(2 c f'(max z0)), c = μβ/3; for the ``"forward-backward"`` sub-step
    (:func:`forward_backward_substep`, δ flux from the updated z0) the coupled z0–δ
    oscillation instead bounds h ≤ dx/√(2 c f'(max z0) max ∂F/∂δ) (∂F/∂δ ≤ √2): a
    bound ∝ dx rather than dx². Returns `safety` times the minimum.
    """
    cache = np.empty((2, data.shape[1]))
    return _bound_and_cache(data, inv_dx, mu, beta, conv, dirichlet, safety, cache, splitting)


@numba.njit(cache=True)
def _bound_and_cache(data, inv_dx, mu, beta, conv, dirichlet, safety, cache, splitting=0):
    """The bound of :func:`stable_substep`; also keeps φ_i = F/z0 (cache[0]) and
    v_i = μG(z0_i) (cache[1]) of the current state for :func:`lie_substep` (each
    evaluated once per sub-step)."""
    z0 = data[0]
    delta = data[1]
    zmax = 0.0
    vmax = 0.0
    react = 0.0
    for i in range(z0.size):
        z = z0[i]
        if z > zmax:
            zmax = z
        v = mu * _G(z, conv)
        cache[1, i] = v
        v = abs(v)
        if v > vmax:
            vmax = v
        if z > 0.0:
            phi = source_F(z, delta[i]) / z
        else:
            phi = delta[i] - 1.0
        cache[0, i] = phi
        r = -phi
        if r > react:
            react = r
    kd = 3.0 if dirichlet else 2.0
    ka = 2.0 if dirichlet else 1.0
    h_pos = 1.0 / (kd * inv_dx * inv_dx + ka * vmax * inv_dx + react)
    c = mu * beta / 3.0
    fprime = 3.0 * zmax * zmax + 2.0 * _PI2
    if splitting == 2:
        # forward-backward, mode z0' = (1 + h a) z0 + h b δ, δ' = δ − h q z0'
        # (q ≤ (4/dx²) c f', b = ∂F/∂δ): |eigenvalues| ≤ 1 iff −2 ≤ h a ≤ 0 and
        # h² q b ≤ 4 + 2 h a; half the positivity bound keeps h a ≥ −1, so h² q b ≤ 2
        h_pos *= 0.5
        h_delta = 1.0 / (inv_dx * math.sqrt(2.0 * c * fprime * _DF_DDELTA_MAX))
    else:
        h_delta = 1.0 / (2.0 * c * fprime * inv_dx * inv_dx)
    return safety * min(h_pos, h_delta)


@numba.njit(cache=True, inline="always")
def _z0_step(z0, h, gl, gr, inv_dx, cache):
    """z0_i ← z0_i exp(h φ_i) + h T_i in place (φ, v from the bound's cache; T the
    diffusion and upwind convection of the values before the step)."""
    n = z0.size
    inv_dx2 = inv_dx * inv_dx
    zm = gl
    for i in range(n):
        zc = z0[i]
        zp = z0[i + 1] if i < n - 1 else gr
        v = cache[1, i]
        if v >= 0.0:
            adv = v * (zc - zm) * inv_dx
        else:
            adv = v * (zp - zc) * inv_dx
        tz = (zp - 2.0 * zc + zm) * inv_dx2 - adv
        z0[i] = zc * math.exp(h * cache[0, i]) + h * tz
        zm = zc


@numba.njit(cache=True, inline="always")
def _delta_step(z0, delta, h, gl, gr, inv_dx, c, omega, reg, rate):
    """δ_i ← δ_i + h (c ∂x² f(z0) + Ω − r_i δ_i) in place, for the given z0 and ghosts
    (`rate`: work row)."""
    delta_flux_rate(z0, gl, gr, inv_dx, c, rate)
    for i in range(z0.size):
        delta[i] += h * (rate[i] + omega - reg[i] * delta[i])


@numba.njit(cache=True)
def lie_substep(data, h, gl, gr, inv_dx, c, omega, reg, cache):
    """One first-order sub-step of length h: exponential Euler for the reaction of z0,
    explicit Euler for its transport and for δ, with φ and v from the bound's cache.

    z0_i ← z0_i exp(h φ_i) + h T_i with φ_i = F(z0_i, δ_i)/z0_i (→ δ_i − 1 at z0 = 0) and
    T_i the diffusion and upwind convection; δ_i ← δ_i + h (c ∂x² f(z0) + Ω − r_i δ_i),
    both from the state before the step (δ first: it needs the old z0, and the z0 update
    uses δ only through the cached φ). The reaction factor is exact for the linear decay
    of quiescent phases (z0 ~ 1e-20 keeps its relative accuracy: no O(φ² h) error per
    step in log z0), and z0 stays ≥ 0 when h obeys :func:`stable_substep`. `cache`: the
    bound's two rows (φ, v) and a work row.
    """
    _delta_step(data[0], data[1], h, gl, gr, inv_dx, c, omega, reg, cache[2])
    _z0_step(data[0], h, gl, gr, inv_dx, cache)


@numba.njit(cache=True)
def forward_backward_substep(
    data, h, inv_dx, c, omega, reg, cache, lo_kind, lo_val, hi_kind, hi_val, dx
):
    """One first-order sub-step with the δ flux taken from the *updated* z0.

    z0_i ← z0_i exp(h φ_i) + h T_i exactly as in :func:`lie_substep` (z0 ≥ 0 under the
    same positivity bound), then δ_i ← δ_i + h (c ∂x² f(z0^new) + Ω − r_i δ_i). Using the
    new z0 in the δ flux (the symplectic, forward-backward ordering) turns the explicit
    limit of the coupled z0–δ oscillation, h ≲ 1/(c f' ∂F/∂δ) (the δ-flux bound
    dx²/(2 c f')), into h ≤ dx/√(2 c f' ∂F/∂δ) (see :func:`stable_substep`), at the same
    cost per sub-step; the fixed point is that of the semi-discrete equations up to
    the O(h) of the exponential factor, as for the Lie sub-step.
    """
    z0 = data[0]
    gl, gr = ghosts(z0, lo_kind, lo_val, hi_kind, hi_val, dx)
    _z0_step(z0, h, gl, gr, inv_dx, cache)
    gl, gr = ghosts(z0, lo_kind, lo_val, hi_kind, hi_val, dx)
    _delta_step(z0, data[1], h, gl, gr, inv_dx, c, omega, reg, cache[2])


@numba.njit(cache=True)
def run_outer_steps(data, t_start, steps, dt, fpar, ipar, reg, post, tmp):
    """`steps` outer steps of length `dt` from time `t_start` (one compiled call between
    tracker interrupts). Returns ``(t_last, substeps)``; ``t_last`` is computed as
    py-pde's fixed-step loop does (start of the last step + dt).

    fpar: :data:`FPARAM_NAMES`, ipar: :data:`IPARAM_NAMES`, reg: r_i of −r δ (zeros for
    the open chute), post: ``post[0]`` accumulates the z0 removed by :func:`clip_negative`,
    tmp: work array of shape (6, n). The sub-step sequence is a pure function of the
    state, so a run resumed at an outer step reproduces the uninterrupted run exactly.
    """
    dx = fpar[0]
    mu = fpar[1]
    beta = fpar[2]
    omega = fpar[3]
    safety = fpar[4]
    lo_val = fpar[5]
    hi_val = fpar[6]
    amp = fpar[7]
    noise_dt = fpar[8]
    conv = ipar[0]
    lo_kind = ipar[1]
    hi_kind = ipar[2]
    splitting = ipar[3]
    seed = ipar[4]
    inv_dx = 1.0 / dx
    c = mu * beta / 3.0
    dirichlet = lo_kind == VALUE or hi_kind == VALUE
    z0 = data[0]
    sub = 0
    t = t_start
    for s in range(steps):
        t = t_start + s * dt
        remaining = dt
        while remaining > 0.0:
            h = _bound_and_cache(data, inv_dx, mu, beta, conv, dirichlet, safety, tmp, splitting)
            if h >= remaining * (1.0 - 1e-12):
                h = remaining
            if splitting == 2:
                forward_backward_substep(
                    data, h, inv_dx, c, omega, reg, tmp, lo_kind, lo_val, hi_kind, hi_val, dx
                )
            elif splitting == 1:
                strang_substep(
                    data, h, dx, mu, c, conv, lo_kind, lo_val, hi_kind, hi_val, omega, reg, tmp
                )
            else:
                gl, gr = ghosts(z0, lo_kind, lo_val, hi_kind, hi_val, dx)
                lie_substep(data, h, gl, gr, inv_dx, c, omega, reg, tmp)
            remaining -= h
            sub += 1
        if amp > 0.0:
            add_reflected_noise(z0, t, noise_dt, amp, seed)
        post[0] += clip_negative(z0)
    return t + dt, sub
