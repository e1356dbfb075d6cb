"""Shallow granular chute: the single-mode amplitude A and the layer thickness h.

Sec. III B–D of Aranson & Tsimring, PRE 65, 061303 (2002); see :class:`ShallowChutePDE`.
"""

from __future__ import annotations

import numba
import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField
from pde.backends import get_backend
from pde.solvers import EulerSolver

from ..closures import (
    _C_QUAD,
    _PI2_4,
    alpha_bar_from_mu,
    alpha_from_mu,
    growth_rate,
    quadratic_coefficient,
    slope_delta,
)
from ..errors import ParameterError, check_finite, check_positive, check_range
from .base import GranularPDE

__all__ = ["ShallowChutePDE"]


# ---------------------------------------------------------------------------------------
# Compiled kernels (module level, cached). Data layout: data[0] = A, data[1] = h, both of
# shape (nx, ny); 1D runs use ny = 1 and inv_dy2 = 0. x (axis 0) runs downhill and is not
# periodic; y (axis 1) is periodic.
#
# The kernels work on *padded* C-contiguous copies of A and h, shape (nx+2, ny+2), whose
# ghost cells hold the boundary conditions: rows 0 and nx+1 repeat the first/last row
# (Neumann for A, zero-gradient h for δ), columns 0 and ny+1 are the periodic images.
# Cell (i, j) of the chute is padded cell (i+1, j+1). Explicit Euler steps ping-pong between
# two padded pairs (old → new), so every row only reads old data and rows are independent
# (the threaded version, `_euler_steps_parallel`, builds its overlapped tiling on that).
#
# Row i (fixed x) from the old rows i-1, i, i+1 (radius-1 stencil):
#   faces: F_{i+1/2} = α h³ A of the upwind cell (sign of A_i + A_{i+1}); F_{-1/2} = J_in,
#          F_{N-1/2} = α h³ A of the last cell if A > 0 (free outflow) or 0 (closed)
#   h_t  = −(F_{i+1/2} − F_{i−1/2}) / dx                         (finite volume, Eq. conser)
#   δ    = δ0 − β (h_{i+1} − h_{i−1}) / (2dx)                     (Eq. beta)
#   A_t  = λ(h,δ) A + ∇²A + c(δ) A² − ¾A³ − ᾱ h² A ∂x A + s       (Eq. A1; ∂x A upwind)
#
# Speed notes (measured, scripts/benchmarks/shallow_chute_step.py): error_model="numpy" is what
# lets LLVM vectorise the inner loops — with numba's default ("python") every float
# division carries a ZeroDivisionError check and the loop stays scalar. The padded copies
# also avoid py-pde's layout-'A' state array, on which numba does not vectorise. `_rows`
# uses fastmath {contract, reassoc, nsz, arcp} (≈10 %; no nnan/ninf, so a NaN still stops
# the run); results differ from the strict arithmetic by round-off (≤ 1.3e-15 in 10 steps).
# The same kernel runs in float64 or float32 (`precision`): numba types it by its arrays and
# by the constants vector `kc`. The same stencil in C (scripts/benchmarks/chute_step_reference.c, gcc
# -O3 -march=native) is only 1.1× (double) / 1.25× (single) faster on one core.
# ---------------------------------------------------------------------------------------

A_TINY = 1e-100  # |A| below this is set to 0 after each fused Euler step (see class doc)

_FAST = dict(cache=True, error_model="numpy")


@numba.njit(**_FAST)
def _fill_x_ghosts(PA, PH):
    """Neumann ghost rows in x of a padded pair (the first/last row repeated)."""
    n = PA.shape[0] - 1
    PA[0, :] = PA[1, :]
    PH[0, :] = PH[1, :]
    PA[n, :] = PA[n - 1, :]
    PH[n, :] = PH[n - 1, :]


@numba.njit(**_FAST)
def _padded(A, H):
    """Padded C-contiguous copies of A, h with their ghost cells filled."""
    nx, ny = A.shape
    PA = np.empty((nx + 2, ny + 2))
    PH = np.empty((nx + 2, ny + 2))
    _pad_into(A, H, PA, PH)
    return PA, PH


@numba.njit(**_FAST)
def _pad_into(A, H, PA, PH):
    """Copy (nx, ny) arrays A, h into the padded pair and fill all its ghost cells."""
    nx, ny = A.shape
    PA[1 : nx + 1, 1 : ny + 1] = A
    PH[1 : nx + 1, 1 : ny + 1] = H
    for i in range(1, nx + 1):
        PA[i, 0], PA[i, ny + 1] = PA[i, ny], PA[i, 1]
        PH[i, 0], PH[i, ny + 1] = PH[i, ny], PH[i, 1]
    _fill_x_ghosts(PA, PH)


# Constants of `_rows`, passed as one vector `kc` of the working precision: numba types a
# Python float constant as float64 and promotes float32 arithmetic with it to float64, so
# a single-precision step needs every constant as a float32 value (that is why the kernel
# writes λ, c(δ) and δ out instead of calling the closures; the NumPy reference
# `evolution_rate` uses the closures, and the tests compare the two).
(
    _K_C0,
    _K_C1,
    _K_TINY,
    _K_INV_DX,
    _K_INV_DX2,
    _K_INV_DY2,
    _K_ALPHA,
    _K_ALPHA_BAR,
    _K_BETA,
    _K_DELTA0,
    _K_J_IN,
    _K_SOURCE,
    _K_HALF,
    _K_ONE,
    _K_TWO,
    _K_THREE_QUARTERS,
    _K_PI2_4,
    _K_C_QUAD,
    _K_ZERO,
    _K_N,
) = range(20)

PRECISIONS = {"double": np.float64, "single": np.float32}
A_TINY_OF = {"double": A_TINY, "single": 1e-30}  # float32: normal numbers end at 1.2e-38


def kernel_constants(
    dtype, c0, c1, tiny, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, source
):
    """The constants vector `kc` of `_rows` in `dtype` ((c0, c1) as in `_rows`)."""
    kc = np.empty(_K_N, dtype=dtype)
    kc[[_K_C0, _K_C1, _K_TINY, _K_INV_DX, _K_INV_DX2, _K_INV_DY2]] = (
        c0,
        c1,
        tiny,
        1.0 / dx,
        1.0 / dx**2,
        inv_dy2,
    )
    kc[[_K_ALPHA, _K_ALPHA_BAR, _K_BETA, _K_DELTA0, _K_J_IN, _K_SOURCE]] = (
        alpha,
        alpha_bar,
        beta,
        delta0,
        J_in,
        source,
    )
    kc[[_K_HALF, _K_ONE, _K_TWO, _K_THREE_QUARTERS, _K_PI2_4, _K_C_QUAD, _K_ZERO]] = (
        0.5,
        1.0,
        2.0,
        0.75,
        _PI2_4,
        _C_QUAD,
        0.0,
    )
    return kc


@numba.njit(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
def _rows(PA, PH, outA, outH, i0, i1, kc, outflow):
    """Rows i0 … i1−1 of the padded pair (outA, outH) = c0·old + c1·rate, from the padded
    old pair (PA, PH); also sets the periodic y ghosts of those rows.

    All arithmetic is in the dtype of the arrays and of the constants vector `kc` (see
    `kernel_constants`). (c0, c1) = (1, dt) is an Euler step, (0, 1) the rate. New
    |A| < tiny are set to 0 (Euler steps use A_TINY: decaying amplitudes otherwise fill the
    grid with slow subnormal numbers; rates use 0, i.e. no flush). NaN is kept."""
    nx, ny = PA.shape[0] - 2, PA.shape[1] - 2
    c0, c1, tiny = kc[_K_C0], kc[_K_C1], kc[_K_TINY]
    inv_dx, inv_dx2, inv_dy2 = kc[_K_INV_DX], kc[_K_INV_DX2], kc[_K_INV_DY2]
    alpha, alpha_bar, beta, delta0 = kc[_K_ALPHA], kc[_K_ALPHA_BAR], kc[_K_BETA], kc[_K_DELTA0]
    J_in, source = kc[_K_J_IN], kc[_K_SOURCE]
    half, one, two, three_quarters = kc[_K_HALF], kc[_K_ONE], kc[_K_TWO], kc[_K_THREE_QUARTERS]
    pi2_4, c_quad, zero = kc[_K_PI2_4], kc[_K_C_QUAD], kc[_K_ZERO]
    Fl = np.empty(ny, PA.dtype)
    Fr = np.empty(ny, PA.dtype)
    q0 = np.empty(ny, PA.dtype)  # α h³ A of row i
    qp = np.empty(ny, PA.dtype)  # α h³ A of row i+1
    a0, h0 = PA[i0 + 1], PH[i0 + 1]
    for j in range(ny):
        q0[j] = alpha * h0[j + 1] * h0[j + 1] * h0[j + 1] * a0[j + 1]
    if i0 == 0:
        for j in range(ny):
            Fl[j] = J_in
    else:  # face i0−1/2 from the old rows i0−1, i0 (same rule as below)
        am, hm = PA[i0], PH[i0]
        for j in range(ny):
            qm = alpha * hm[j + 1] * hm[j + 1] * hm[j + 1] * am[j + 1]
            Fl[j] = qm if am[j + 1] + a0[j + 1] >= zero else q0[j]
    for i in range(i0, i1):
        am, a0, ap = PA[i], PA[i + 1], PA[i + 2]
        hm, h0, hp = PH[i], PH[i + 1], PH[i + 2]
        if i < nx - 1:
            for j in range(ny):
                qp[j] = alpha * hp[j + 1] * hp[j + 1] * hp[j + 1] * ap[j + 1]
            for j in range(ny):
                Fr[j] = q0[j] if a0[j + 1] + ap[j + 1] >= zero else qp[j]
        elif outflow:
            for j in range(ny):
                Fr[j] = q0[j] if a0[j + 1] > zero else zero
        else:
            for j in range(ny):
                Fr[j] = zero
        oA, oH = outA[i + 1], outH[i + 1]
        for j in range(ny):
            k = j + 1
            a = a0[k]
            h = h0[k]
            d = delta0 - beta * (half * (hp[k] - hm[k]) * inv_dx)  # slope_delta, Eq. (beta)
            lap = (ap[k] - two * a + am[k]) * inv_dx2 + (a0[k + 1] - two * a + a0[k - 1]) * inv_dy2
            lam = d - one - pi2_4 / (h * h)  # growth_rate, Eq. (lambda0)
            cq = c_quad * (two - d)  # quadratic_coefficient, Eq. (A1)
            r = lam * a + lap + cq * a * a - three_quarters * a * a * a + source
            v = c0 * a + c1 * r
            oA[k] = zero if abs(v) < tiny else v
            oH[k] = c0 * h - c1 * (Fr[j] - Fl[j]) * inv_dx
        if alpha_bar != zero:  # convective term −ᾱh²A∂xA (upwind), its own pass: a branch
            for j in range(ny):  # inside the loop above costs 10–20 % even when ᾱ = 0
                k = j + 1
                a = a0[k]
                u = alpha_bar * h0[k] * h0[k] * a
                v = oA[k] - c1 * u * ((a - am[k]) if u >= zero else (ap[k] - a)) * inv_dx
                oA[k] = zero if abs(v) < tiny else v
        oA[0], oA[ny + 1] = oA[ny], oA[1]  # periodic y ghosts
        oH[0], oH[ny + 1] = oH[ny], oH[1]
        Fl, Fr = Fr, Fl
        q0, qp = qp, q0


@numba.njit(**_FAST)
def _rates(A, H, outA, outH, kc, outflow):
    """Right-hand side (A_t, h_t) of (nx, ny) arrays into outA, outH (kc: c0=0, c1=1)."""
    nx, ny = A.shape
    PA, PH = _padded(A, H)
    QA, QH = np.empty_like(PA), np.empty_like(PH)
    _rows(PA, PH, QA, QH, 0, nx, kc, outflow)
    outA[:, :] = QA[1 : nx + 1, 1 : ny + 1]
    outH[:, :] = QH[1 : nx + 1, 1 : ny + 1]


@numba.njit(**_FAST)
def _euler_steps(A, H, work, steps, kc, outflow):
    """`steps` explicit Euler steps A, h += dt·rate, in place on (nx, ny) arrays
    (kc: c0=1, c1=dt; the arithmetic in the dtype of `work` and `kc`).

    `work` (4, nx+2, ny+2) holds the two padded pairs (0, 1) and (2, 3) of the ping-pong."""
    nx, ny = A.shape
    _pad_into(A, H, work[0], work[1])
    src, dst = 0, 2
    for _ in range(steps):
        _rows(work[src], work[src + 1], work[dst], work[dst + 1], 0, nx, kc, outflow)
        _fill_x_ghosts(work[dst], work[dst + 1])
        src, dst = dst, src
    A[:, :] = work[src, 1 : nx + 1, 1 : ny + 1]
    H[:, :] = work[src + 1, 1 : nx + 1, 1 : ny + 1]


@numba.njit(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
def _euler_steps_1d(A, H, work, steps, kc, outflow):
    """`_euler_steps` for a 1D chute (ny = 1): the same stencil and arithmetic as `_rows`,
    written as whole-chute loops over x, which LLVM vectorises (the row kernel's inner
    loops over y have length 1 here and stay scalar; this path is several times faster).

    A, H: (nx,) arrays, updated in place; `work` (5, nx + 2): two padded pairs of the
    ping-pong and the face fluxes. The y Laplacian of `_rows` is exactly 0 for ny = 1
    (its periodic ghosts are the cell itself) and is left out."""
    nx = A.shape[0]
    c0, c1, tiny = kc[_K_C0], kc[_K_C1], kc[_K_TINY]
    inv_dx, inv_dx2 = kc[_K_INV_DX], kc[_K_INV_DX2]
    alpha, alpha_bar, beta, delta0 = kc[_K_ALPHA], kc[_K_ALPHA_BAR], kc[_K_BETA], kc[_K_DELTA0]
    J_in, source = kc[_K_J_IN], kc[_K_SOURCE]
    half, one, two, three_quarters = kc[_K_HALF], kc[_K_ONE], kc[_K_TWO], kc[_K_THREE_QUARTERS]
    pi2_4, c_quad, zero = kc[_K_PI2_4], kc[_K_C_QUAD], kc[_K_ZERO]
    F = work[4]  # F[i]: flux through the face between padded cells i and i+1
    for i in range(nx):
        work[0, i + 1] = A[i]
        work[1, i + 1] = H[i]
    src, dst = 0, 2
    for _ in range(steps):
        PA, PH, QA, QH = work[src], work[src + 1], work[dst], work[dst + 1]
        PA[0], PH[0], PA[nx + 1], PH[nx + 1] = PA[1], PH[1], PA[nx], PH[nx]
        for i in range(1, nx + 1):  # α h³ A of each cell, kept in QH until it is overwritten
            QH[i] = alpha * PH[i] * PH[i] * PH[i] * PA[i]
        F[0] = J_in
        for i in range(1, nx):
            F[i] = QH[i] if PA[i] + PA[i + 1] >= zero else QH[i + 1]
        F[nx] = QH[nx] if (outflow and PA[nx] > zero) else zero
        for i in range(1, nx + 1):
            a = PA[i]
            h = PH[i]
            d = delta0 - beta * (half * (PH[i + 1] - PH[i - 1]) * inv_dx)
            lap = (PA[i + 1] - two * a + PA[i - 1]) * inv_dx2
            lam = d - one - pi2_4 / (h * h)
            cq = c_quad * (two - d)
            r = lam * a + lap + cq * a * a - three_quarters * a * a * a + source
            v = c0 * a + c1 * r
            QA[i] = zero if abs(v) < tiny else v
            QH[i] = c0 * h - c1 * (F[i] - F[i - 1]) * inv_dx
        if alpha_bar != zero:
            for i in range(1, nx + 1):
                a = PA[i]
                u = alpha_bar * PH[i] * PH[i] * a
                v = QA[i] - c1 * u * ((a - PA[i - 1]) if u >= zero else (PA[i + 1] - a)) * inv_dx
                QA[i] = zero if abs(v) < tiny else v
        src, dst = dst, src
    for i in range(nx):
        A[i] = work[src, i + 1]
        H[i] = work[src + 1, i + 1]


@numba.njit(**_FAST)
def _block_take(P, work, i0, i1, halo):
    """Copy rows [i0, i1) plus `halo` rows per side (and ghost rows) of the shared padded
    pair work[0:2] into the block's private pair P[0:2]."""
    nx = work.shape[1] - 2
    r0, r1 = max(0, i0 - halo), min(nx + 2, i1 + halo + 2)
    P[0, r0:r1] = work[0, r0:r1]
    P[1, r0:r1] = work[1, r0:r1]


@numba.njit(**_FAST)
def _block_fetch(P, work, i0, i1, m, cur):
    """The m rows on either side of block [i0, i1) from the shared pair into P[cur:cur+2]."""
    nx = work.shape[1] - 2
    lo, hi = max(1, i0 + 1 - m), min(nx + 1, i1 + 1 + m)  # padded rows
    P[cur, lo : i0 + 1] = work[0, lo : i0 + 1]
    P[cur + 1, lo : i0 + 1] = work[1, lo : i0 + 1]
    P[cur, i1 + 1 : hi] = work[0, i1 + 1 : hi]
    P[cur + 1, i1 + 1 : hi] = work[1, i1 + 1 : hi]


@numba.njit(**_FAST)
def _block_round(P, work, A, H, i0, i1, m, cur, kc, outflow, last, publish):
    """m Euler steps of block [i0, i1) on its private pairs (starting in P[cur:cur+2]) on a
    row range that shrinks by one row per side and step; then either the block's rows
    into (A, H) (`last`) or its `publish` first and last rows into the shared pair."""
    nx, ny = A.shape
    src, dst = cur, 2 - cur
    for st in range(1, m + 1):
        lo, hi = max(0, i0 - (m - st)), min(nx, i1 + (m - st))
        _rows(P[src], P[src + 1], P[dst], P[dst + 1], lo, hi, kc, outflow)
        if lo == 0:  # Neumann ghost rows where the range touches the chute's ends
            P[dst, 0] = P[dst, 1]
            P[dst + 1, 0] = P[dst + 1, 1]
        if hi == nx:
            P[dst, nx + 1] = P[dst, nx]
            P[dst + 1, nx + 1] = P[dst + 1, nx]
        src, dst = dst, src
    if last:
        A[i0:i1, :] = P[src, i0 + 1 : i1 + 1, 1 : ny + 1]
        H[i0:i1, :] = P[src + 1, i0 + 1 : i1 + 1, 1 : ny + 1]
    else:
        k0, k1 = min(i1, i0 + publish), max(i0, i1 - publish)
        work[0, i0 + 1 : k0 + 1] = P[src, i0 + 1 : k0 + 1]
        work[1, i0 + 1 : k0 + 1] = P[src + 1, i0 + 1 : k0 + 1]
        work[0, k1 + 1 : i1 + 1] = P[src, k1 + 1 : i1 + 1]
        work[1, k1 + 1 : i1 + 1] = P[src + 1, k1 + 1 : i1 + 1]


@numba.njit(cache=True, error_model="numpy", parallel=True)
def _euler_steps_parallel(A, H, work, priv, steps, kc, outflow, nblocks, rounds_of):
    """`_euler_steps` on `nblocks` threads, each owning a block of rows [i0, i1).

    Overlapped tiling with halo exchange: every block keeps its rows, plus `rounds_of`
    halo rows on each side, in its own padded ping-pong pair (``priv[b]``) for the whole
    call. A round of m <= rounds_of steps advances that pair m steps on a row range that
    shrinks by one row per side and step (row i needs the old rows i±1, so after m steps
    exactly the block's own rows are exact) — no thread waits for another inside a round.
    Between rounds each block publishes its `rounds_of` first and last rows in the shared
    pair ``work[0:2]`` (`work` needs only that pair) and, after the barrier at the end of the prange, fetches the m rows
    on either side of it from there. Each step's arithmetic is that of `_rows` on the full
    grid, so the result equals the serial one bit for bit (tested); the cost is
    ≈ m/(i1−i0) redundant rows per step and ≤ 4·rounds_of copied rows per block and round.
    (One barrier per step made every step wait for the slowest core — on a shared machine
    4× slower than serial; copying whole blocks every round cost ~5 %.) The prange bodies
    are single calls of serial functions, which keeps numba's parfor analysis away from
    the ping-pong logic."""
    nx, ny = A.shape
    bounds = np.linspace(0, nx, nblocks + 1).astype(np.int64)
    _pad_into(A, H, work[0], work[1])
    halo = min(rounds_of, nx)
    for b in numba.prange(nblocks):
        _block_take(priv[b], work, bounds[b], bounds[b + 1], halo)
    cur = 0  # the blocks' current pair in priv[b]: (cur, cur+1)
    done = 0
    while done < steps:
        m = min(rounds_of, steps - done)
        if done > 0:
            for b in numba.prange(nblocks):
                _block_fetch(priv[b], work, bounds[b], bounds[b + 1], m, cur)
        last = done + m >= steps
        for b in numba.prange(nblocks):
            _block_round(
                priv[b], work, A, H, bounds[b], bounds[b + 1], m, cur, kc, outflow, last, rounds_of
            )
        if m % 2 == 1:
            cur = 2 - cur
        done += m


def _as_2d(data):
    """Views (A, h) of a state array as (nx, ny) arrays (ny = 1 for a 1D grid)."""
    if data.ndim == 2:
        return data[0].reshape(-1, 1), data[1].reshape(-1, 1)
    return data[0], data[1]


class _FusedEulerSolver(EulerSolver):
    """Fixed-step explicit Euler whose steps are the model's fused compiled kernel.

    Used automatically by :meth:`ShallowChutePDE.solve` for ``solver="euler"`` with a
    fixed ``dt`` (what ``eq.solve(state, t_range, dt=dt, solver="euler")`` gives). It is
    the same scheme as py-pde's Euler step ``state += dt * rhs(state)`` (results agree to
    round-off, see the tests), but all the steps between two tracker interrupts run in one
    compiled call without temporaries. py-pde's controller, trackers and storage are used
    unchanged; ``info["steps"]`` counts the steps as usual.
    """

    name = ""  # not registered under a solver name (keeps py-pde's "euler" untouched)

    def make_stepper(self, state, dt=None):
        if dt is None or self.pde.is_sde or self.adaptive:  # pragma: no cover - guarded
            return super().make_stepper(state, dt)
        dt = float(dt)
        self.info.update(dt=dt, steps=0, dt_adaptive=False, stochastic=False, post_step_data=None)
        self._select_backend(state)
        advance = self.pde.make_fused_euler_steps(state, dt)

        def stepper(state, t_start: float, t_end: float) -> float:
            steps = max(1, round((t_end - t_start) / dt))
            advance(state.data, steps)
            self.info["steps"] += steps
            return t_start + (steps - 1) * dt + dt  # the same float as py-pde's loop

        return stepper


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
    With ``solver="euler"`` and a fixed dt, :meth:`solve` runs all steps between two
    tracker interrupts in one compiled call (:meth:`make_fused_euler_steps`: the same
    Euler scheme on padded ping-pong arrays, row blocks on several threads for large
    grids; see ``scripts/benchmarks/shallow_chute_step.py`` for its speed against py-pde's
    generic ``pde.PDE``). That step sets |A| < 1e-100
    (``A_TINY``) to 0: decaying and diffusing amplitudes otherwise fill the grid with
    subnormal numbers, which made the arithmetic ~3× slower; a shift of 1e-100 in A is far
    below round-off of any observable.

    Args:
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
    """

    field_names = ("A", "h")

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
    ):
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
        )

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
        L: float, N: int, Ly: float | None = None, Ny: int | None = None
    ) -> CartesianGrid:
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
        h0: float,
        A0: float = 0.0,
        *,
        bump_amplitude: float = 0.0,
        bump_position=None,
        bump_width: float = 5.0,
        front_amplitude: float = 0.0,
        front_position=None,
        front_width: float = 5.0,
    ) -> FieldCollection:
        """Uniform layer h = h0 with amplitude A0, plus an optional Gaussian bump of A
        (the paper's localized perturbation) of height `bump_amplitude` and width
        `bump_width` at `bump_position` (x or (x, y); default x = L/4, y = Ly/2), and/or
        an optional front: A += `front_amplitude`·½[1 + tanh((x − x_f)/`front_width`)],
        i.e. the layer below x_f = `front_position` (default L/4) fluidized — the
        trigger whose rear edge climbs wherever an uphill front exists
        (:func:`pde_granular.theory.uphill_front_existence_limit`)."""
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
        dx = grid.discretization[0]
        inv_dy2 = 1.0 / grid.discretization[1] ** 2 if grid.dim == 2 else 0.0
        return (
            float(dx),
            float(inv_dy2),
            self.alpha,
            self.alpha_bar,
            self.beta,
            self.delta0,
            self.influx,
            self.outflow,
            self.source,
        )

    def _constants(self, grid, dtype, c0, c1, tiny):
        """(`kc`, outflow): the constants vector of the kernel `_rows` for this model on
        `grid` in `dtype` ((c0, c1) = (0, 1) for the rate, (1, dt) for an Euler step)."""
        dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, outflow, source = self._kernel_args(grid)
        return kernel_constants(
            dtype, c0, c1, tiny, dx, inv_dy2, alpha, alpha_bar, beta, delta0, J_in, source
        ), outflow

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
        rate_A = growth_rate(h, delta) * A + lap + quadratic_coefficient(delta) * A**2 - 0.75 * A**3
        if alpha_bar:
            u = alpha_bar * h**2 * A
            back = (A - Ag[:-2]) / dx
            fwd = (Ag[2:] - A) / dx
            rate_A = rate_A - u * np.where(u >= 0, back, fwd)
        rate_A = rate_A + source
        J = alpha * h**3 * A
        inner = np.where(A[:-1] + A[1:] >= 0, J[:-1], J[1:])
        first = np.full((1, A.shape[1]), J_in)
        last = np.where(A[-1:] > 0, J[-1:], 0.0) if outflow else np.zeros((1, A.shape[1]))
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

        if state.grid.dim == 1:  # (nx,) fields as (nx, 1) arrays (py-pde jits rhs)

            def rhs(state_data, t):
                out = np.empty_like(state_data)
                _rates(
                    state_data[0][:, None],
                    state_data[1][:, None],
                    out[0][:, None],
                    out[1][:, None],
                    kc,
                    outflow,
                )
                return out
        else:

            def rhs(state_data, t):
                out = np.empty_like(state_data)
                _rates(state_data[0], state_data[1], out[0], out[1], kc, outflow)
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
        ``data += dt·rate(data)`` in one compiled call (row blocks on `threads` numba
        threads if threads > 1), computed in `precision` (the state stays float64). This is
        what ``solve(..., solver="euler", dt=dt)`` runs."""
        dtype = PRECISIONS[self.precision]
        kc, outflow = self._constants(state.grid, dtype, 1.0, float(dt), A_TINY_OF[self.precision])
        nblocks = min(self.threads_for(state.grid), state.grid.shape[0])

        nx, ny = (state.grid.shape + (1,))[:2]
        # reused by every call of this stepper: the serial ping-pong needs two padded pairs,
        # the threaded step one shared pair (plus a private ping-pong per block)
        work = np.empty((4 if nblocks == 1 else 2, nx + 2, ny + 2), dtype)
        if nblocks > 1:
            priv = np.empty((nblocks, 4, nx + 2, ny + 2), dtype)
            rounds_of = max(1, min(32, nx // (4 * nblocks)))  # ≤ 25 % redundant rows

        if state.grid.dim == 1 and nblocks == 1:  # whole-chute loops (`_euler_steps_1d`)
            work1 = np.empty((5, nx + 2), dtype)

            def advance(state_data, steps):
                _euler_steps_1d(state_data[0], state_data[1], work1, int(steps), kc, outflow)
                return state_data

            return advance

        def advance(state_data, steps):
            A, H = _as_2d(state_data)
            if nblocks > 1:
                _euler_steps_parallel(A, H, work, priv, int(steps), kc, outflow, nblocks, rounds_of)
            else:
                _euler_steps(A, H, work, int(steps), kc, outflow)
            return state_data

        return advance

    # -- solving ----------------------------------------------------------------------------
    def max_stable_dt(self, grid) -> float:
        """Explicit diffusion limit dx²/(2·dim) of the A equation (smallest spacing)."""
        return float(min(grid.discretization) ** 2 / (2 * grid.dim))

    def solve(
        self,
        state,
        t_range,
        dt=None,
        tracker="auto",
        *,
        backend="auto",
        solver="euler",
        ret_info=False,
        **kwargs,
    ):
        """py-pde ``solve``; validates dt and, for ``solver="euler"`` with a fixed dt on
        the numba backend, uses the fused in-place Euler step (same scheme)."""
        self._check_grid(state.grid)
        if dt is not None and solver in (
            "euler",
            "runge-kutta",
            "rk",
            "explicit",
            "adams-bashforth",
            "explicit_mpi",
        ):
            dt = check_positive("dt", dt)
            lim = self.max_stable_dt(state.grid)
            if dt > lim * (1 + 1e-12):
                raise ParameterError(
                    f"dt={dt:g} exceeds the explicit stability limit "
                    f"dx²/(2·dim)={lim:g} of the A equation"
                )
        self._dt = dt if solver in ("euler", "runge-kutta", "rk", "adams-bashforth") else None
        use_fused = (
            self.fused
            and solver == "euler"
            and dt is not None
            and not kwargs.get("adaptive", False)
            and backend in ("auto", "numba")
        )
        if self.precision != "double" and not use_fused:
            raise ParameterError(
                f"precision={self.precision!r} applies only to the fused explicit Euler step "
                f"(solver='euler' with a fixed dt, fused=True, backend 'auto' or 'numba'); "
                f"got solver={solver!r}, dt={dt!r}, fused={self.fused}, backend={backend!r}. "
                f"Use precision='double' for other solvers"
            )
        if use_fused:
            solver = _FusedEulerSolver
            backend = "numba"
            kwargs.setdefault("adaptive", False)
        return super().solve(
            state,
            t_range,
            dt=dt,
            tracker=tracker,
            backend=backend,
            solver=solver,
            ret_info=ret_info,
            **kwargs,
        )
