"""Compiled kernels of the shallow-chute A–h model (Eqs. (A1), (conser), (beta)).

Used by :class:`pde_granular.pdes.shallow_chute.ShallowChutePDE` (its rates and its fused
Euler steps, :mod:`pde_granular.numerics.solvers.fused_euler`); they know nothing of the
model class: every parameter is a runtime argument (the constants vector `kc`, the
`outflow` flag, the `order` of the scheme), so one compilation cached on disk serves every
model instance, grid and parameter set.

Data layout: data[0] = A, data[1] = h, both of shape (nx, ny); 1D runs use ny = 1 and
inv_dy2 = 0. x (axis 0) runs downhill and is not periodic; y (axis 1) is periodic.

Why a padded layout of its own (and not :mod:`.stencils`' 1D helpers): the kernels work on
*padded* C-contiguous copies of A and h, shape (nx+2, ny+2), whose ghost cells hold the
boundary conditions, so that (i) the inner loops over y carry no boundary branches and
LLVM vectorises them, (ii) py-pde's layout-'A' state array (on which numba does not
vectorise) is read once per call, (iii) the same arrays can be float32 (``precision=
"single"``: every constant then comes in the float32 vector `kc`), and (iv) explicit steps
ping-pong between two padded pairs, so rows are independent and the threaded tiling below
needs no barrier inside a round. The ghost rules are those of the stencils vocabulary:
rows 0 and nx+1 are the ``DERIVATIVE`` (value 0) ghosts ``u_g = u_b`` of A and of h (the
model reads them from its py-pde BC objects and refuses anything else), columns 0 and ny+1
the ``PERIODIC`` images; the mass fluxes through the two end faces are the h BC classes'
(a prescribed influx J at x = 0, free outflow or a closed face at x = L).
Cell (i, j) of the chute is padded cell (i+1, j+1).

Row i (fixed x) from the old rows (first order, ``order=1``, radius-1 stencil):
  faces: F_{i+1/2} = α h³ A of the upwind cell (sign of A_i + A_{i+1}); F_{-1/2} = J_in,
         F_{N-1/2} = α h³ A of the last cell if A > 0 (free outflow) or 0 (closed)
  h_t  = −(F_{i+1/2} − F_{i−1/2}) / dx                         (finite volume, Eq. conser)
  δ    = δ0 − β (h_{i+1} − h_{i−1}) / (2dx)                     (Eq. beta)
  A_t  = λ(h,δ) A + ∇²A + c(δ) A² − ¾A³ − ᾱ h² A ∂x A + s       (Eq. A1; ∂x A upwind)

Second order (``order=2``, radius-2 stencil; `_rows2`, `_euler_steps2_1d`): the same
finite-volume form, with MUSCL face values: the interior face flux is the upwind cell's
q = α h³ A extrapolated to the face with a van Leer limited slope,
F_{i+1/2} = q_i + ½σ_i (A_i + A_{i+1} ≥ 0) or q_{i+1} − ½σ_{i+1},
σ_i = vanleer(q_i − q_{i−1}, q_{i+1} − q_i) = 2ab/(a+b) if ab > 0 else 0, and ∂x A of the
convective term is the difference of the upwind MUSCL face values of A (limited slopes of A;
0 in the ghost cells). The boundary cells have zero slope (their ghost neighbours repeat
them), the end faces are the same as in first order. Mass stays exact to round-off (flux
form). Its fused time step is the two-stage SSP-RK2 (Heun, ``stages=2``): with forward
Euler the O(dt) error of the front speed (~1e-3 at dt = 0.01) is as large as the whole
second-order spatial error (measured in ``notes/shallow-chute.md``); ``stages=1`` is kept.

Speed notes (measured, scripts/benchmarks/shallow_chute_step.py): error_model="numpy" is
what lets LLVM vectorise the inner loops — with numba's default ("python") every float
division carries a ZeroDivisionError check and the loop stays scalar. `_rows` uses
fastmath {contract, reassoc, nsz, arcp} (≈10 %; no nnan/ninf, so a NaN still stops the
run); results differ from the strict arithmetic by round-off (≤ 1.3e-15 in 10 steps).
The same kernel runs in float64 or float32 (`precision`): numba types it by its arrays and
by the constants vector `kc`. The same stencil in C (scripts/benchmarks/chute_step_reference.c,
gcc -O3 -march=native) is only 1.1× (double) / 1.25× (single) faster on one core.
"""

from __future__ import annotations

import numba
import numpy as np

from ..closures import _C_QUAD, _PI2_4

__all__ = [
    "A_TINY",
    "A_TINY_OF",
    "PRECISIONS",
    "kernel_constants",
    "rates",
    "euler_steps",
    "euler_steps_1d",
    "euler_steps2_1d",
    "euler_steps_parallel",
    "as_2d",
]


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


@numba.njit(
    cache=True,
    error_model="numpy",
    fastmath={"contract", "reassoc", "nsz", "arcp"},
    inline="always",
)
def _update_row(am, a0, ap, hm, h0, hp, oA, oH, Fl, Fr, kc):
    """One padded row of (A, h) ← c0·old + c1·rate from the old rows i−1, i, i+1 (am … hp)
    and the fluxes through its left/right faces (Fl, Fr): Eqs. (A1) without the
    convective term, (conser) in flux form, (beta) centred. Shared by every scheme."""
    c0, c1, tiny = kc[_K_C0], kc[_K_C1], kc[_K_TINY]
    inv_dx, inv_dx2, inv_dy2 = kc[_K_INV_DX], kc[_K_INV_DX2], kc[_K_INV_DY2]
    beta, delta0, source = kc[_K_BETA], kc[_K_DELTA0], kc[_K_SOURCE]
    half, one, two, three_quarters = kc[_K_HALF], kc[_K_ONE], kc[_K_TWO], kc[_K_THREE_QUARTERS]
    pi2_4, c_quad, zero = kc[_K_PI2_4], kc[_K_C_QUAD], kc[_K_ZERO]
    for j in range(Fl.shape[0]):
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


@numba.njit(
    cache=True,
    error_model="numpy",
    fastmath={"contract", "reassoc", "nsz", "arcp"},
    inline="always",
)
def _update_1d(PA, PH, QA, QH, F, kc):
    """`_update_row` for a whole 1D chute (padded arrays; F[i]: the flux through the face
    between padded cells i and i+1); the y Laplacian is exactly 0 there and left out."""
    nx = PA.shape[0] - 2
    c0, c1, tiny = kc[_K_C0], kc[_K_C1], kc[_K_TINY]
    inv_dx, inv_dx2 = kc[_K_INV_DX], kc[_K_INV_DX2]
    beta, delta0, source = kc[_K_BETA], kc[_K_DELTA0], kc[_K_SOURCE]
    half, one, two, three_quarters = kc[_K_HALF], kc[_K_ONE], kc[_K_TWO], kc[_K_THREE_QUARTERS]
    pi2_4, c_quad, zero = kc[_K_PI2_4], kc[_K_C_QUAD], kc[_K_ZERO]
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


@numba.njit(cache=True, error_model="numpy", inline="always")
def _outlet_faces(a0, q0, Fr, outflow, zero):
    """Fluxes Fr through the end face x = L of the last padded row a0 (q0 = its α h³ A):
    free outflow (the donor cell's flux where A > 0, else 0) or a closed face."""
    if outflow:
        for j in range(Fr.shape[0]):
            Fr[j] = q0[j] if a0[j + 1] > zero else zero
    else:
        for j in range(Fr.shape[0]):
            Fr[j] = zero


@numba.njit(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
def _rows(PA, PH, outA, outH, i0, i1, kc, outflow):
    """Rows i0 … i1−1 of the padded pair (outA, outH) = c0·old + c1·rate, from the padded
    old pair (PA, PH); also sets the periodic y ghosts of those rows.

    All arithmetic is in the dtype of the arrays and of the constants vector `kc` (see
    `kernel_constants`). (c0, c1) = (1, dt) is an Euler step, (0, 1) the rate. New
    |A| < tiny are set to 0 (Euler steps use A_TINY: decaying amplitudes otherwise fill the
    grid with slow subnormal numbers; rates use 0, i.e. no flush). NaN is kept."""
    nx, ny = PA.shape[0] - 2, PA.shape[1] - 2
    c1, tiny = kc[_K_C1], kc[_K_TINY]
    inv_dx = kc[_K_INV_DX]
    alpha, alpha_bar = kc[_K_ALPHA], kc[_K_ALPHA_BAR]
    J_in = kc[_K_J_IN]
    zero = kc[_K_ZERO]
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
        else:
            _outlet_faces(a0, q0, Fr, outflow, zero)
        oA, oH = outA[i + 1], outH[i + 1]
        _update_row(am, a0, ap, hm, h0, hp, oA, oH, Fl, Fr, kc)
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
def rates(A, H, outA, outH, kc, outflow, order):
    """Right-hand side (A_t, h_t) of (nx, ny) arrays into outA, outH (kc: c0=0, c1=1) with
    the scheme of `order` (1 or 2)."""
    nx, ny = A.shape
    PA, PH = _padded(A, H)
    QA, QH = np.empty_like(PA), np.empty_like(PH)
    _step_rows(PA, PH, QA, QH, 0, nx, kc, outflow, order)
    outA[:, :] = QA[1 : nx + 1, 1 : ny + 1]
    outH[:, :] = QH[1 : nx + 1, 1 : ny + 1]


@numba.njit(**_FAST)
def _ghost_rows(P, k, lo, hi, nx):
    """The ∂x = 0 ghost rows of the padded pair P[k:k+2] where the rows [lo, hi) touch the
    chute's ends."""
    if lo == 0:
        P[k, 0] = P[k, 1]
        P[k + 1, 0] = P[k + 1, 1]
    if hi == nx:
        P[k, nx + 1] = P[k, nx]
        P[k + 1, nx + 1] = P[k + 1, nx]


@numba.njit(**_FAST)
def _advance_rows(P, src, dst, mid, lo, hi, kc, outflow, order, stages):
    """One time step of rows [lo, hi) from the padded pair P[src:src+2] into P[dst:dst+2]
    (and their ghost rows at the chute's ends): forward Euler (``stages=1``) or the SSP-RK2
    (Heun) step (``stages=2``, intermediate stage on rows widened by `order` in the pair
    P[mid:mid+2]). Reads the old rows lo − order·stages … hi + order·stages − 1."""
    nx = P.shape[1] - 2
    if stages == 2:
        lo1, hi1 = max(0, lo - order), min(nx, hi + order)
        _step_rows(P[src], P[src + 1], P[mid], P[mid + 1], lo1, hi1, kc, outflow, order)
        _ghost_rows(P, mid, lo1, hi1, nx)
        _step_rows(P[mid], P[mid + 1], P[dst], P[dst + 1], lo, hi, kc, outflow, order)
        half, tiny, zero = kc[_K_HALF], kc[_K_TINY], kc[_K_ZERO]
        for i in range(lo + 1, hi + 1):
            a0, a1, h0, h1 = P[src, i], P[dst, i], P[src + 1, i], P[dst + 1, i]
            for j in range(P.shape[2]):
                v = half * (a0[j] + a1[j])
                a1[j] = zero if abs(v) < tiny else v
                h1[j] = half * (h0[j] + h1[j])
    else:
        _step_rows(P[src], P[src + 1], P[dst], P[dst + 1], lo, hi, kc, outflow, order)
    _ghost_rows(P, dst, lo, hi, nx)


@numba.njit(**_FAST)
def euler_steps(A, H, work, steps, kc, outflow, order, stages):
    """`steps` explicit time steps in place on (nx, ny) arrays (kc: c0=1, c1=dt; the
    arithmetic in the dtype of `work` and `kc`; `order` 1 or 2; `stages` 1 = forward Euler,
    2 = SSP-RK2, see `_advance_rows`).

    `work` (4, nx+2, ny+2) holds the two padded pairs (0, 1) and (2, 3) of the ping-pong
    ((6, ...) for stages=2: the intermediate stage in (4, 5))."""
    nx, ny = A.shape
    _pad_into(A, H, work[0], work[1])
    src, dst = 0, 2
    for _ in range(steps):
        # the same call as the threaded blocks make (bit-identical results)
        _advance_rows(work, src, dst, 4, 0, nx, kc, outflow, order, stages)
        src, dst = dst, src
    A[:, :] = work[src, 1 : nx + 1, 1 : ny + 1]
    H[:, :] = work[src + 1, 1 : nx + 1, 1 : ny + 1]


@numba.njit(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
def euler_steps_1d(A, H, work, steps, kc, outflow):
    """`euler_steps` for a 1D chute (ny = 1): the same stencil and arithmetic as `_rows`,
    written as whole-chute loops over x, which LLVM vectorises (the row kernel's inner
    loops over y have length 1 here and stay scalar; this path is several times faster).

    A, H: (nx,) arrays, updated in place; `work` (5, nx + 2): two padded pairs of the
    ping-pong and the face fluxes. The y Laplacian of `_rows` is exactly 0 for ny = 1
    (its periodic ghosts are the cell itself) and is left out."""
    nx = A.shape[0]
    c1, tiny = kc[_K_C1], kc[_K_TINY]
    inv_dx = kc[_K_INV_DX]
    alpha, alpha_bar = kc[_K_ALPHA], kc[_K_ALPHA_BAR]
    J_in = kc[_K_J_IN]
    zero = kc[_K_ZERO]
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
        _update_1d(PA, PH, QA, QH, F, kc)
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


@numba.njit(cache=True, error_model="numpy", inline="always")
def _vanleer(a, b, zero, two):
    """van Leer limited slope of the one-sided differences a, b: 2ab/(a+b) if ab > 0, else 0,
    written without a branch on the sign: (a|b| + |a|b) / (|a| + |b|) (the guard only
    replaces a zero denominator, where the numerator is 0 too; measured ~4 % less CPU per
    second-order step than the branching form, same result to the last bit in 10 steps)."""
    d = abs(a) + abs(b)
    return (a * abs(b) + abs(a) * b) / (d if d > zero else two)


@numba.njit(cache=True, error_model="numpy", inline="always")
def _q_row(a, h, q, alpha):
    """q = α h³ A of one padded row (interior columns) into q (ny,)."""
    for j in range(q.shape[0]):
        q[j] = alpha * h[j + 1] * h[j + 1] * h[j + 1] * a[j + 1]


@numba.njit(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
def _rows2(PA, PH, outA, outH, i0, i1, kc, outflow):
    """`_rows` with the second-order (MUSCL, van Leer) face fluxes of h and the
    second-order upwind ∂x A of the convective term (module docstring). Reads the old
    rows i0−2 … i1+1 (padded rows i0−1 … i1+2, clipped to the padded array)."""
    nx, ny = PA.shape[0] - 2, PA.shape[1] - 2
    c1, tiny = kc[_K_C1], kc[_K_TINY]
    inv_dx = kc[_K_INV_DX]
    alpha, alpha_bar = kc[_K_ALPHA], kc[_K_ALPHA_BAR]
    J_in = kc[_K_J_IN]
    half, two = kc[_K_HALF], kc[_K_TWO]
    zero = kc[_K_ZERO]
    Fl = np.empty(ny, PA.dtype)
    Fr = np.empty(ny, PA.dtype)
    qm = np.empty(ny, PA.dtype)  # q of cell i−1 (padded row i)
    q0 = np.empty(ny, PA.dtype)  # q of cell i
    qp = np.empty(ny, PA.dtype)  # q of cell i+1
    qq = np.empty(ny, PA.dtype)  # q of cell i+2
    s0 = np.empty(ny, PA.dtype)  # limited slope of q in cell i
    sp = np.empty(ny, PA.dtype)  # ... in cell i+1
    _q_row(PA[i0], PH[i0], qm, alpha)
    _q_row(PA[i0 + 1], PH[i0 + 1], q0, alpha)
    _q_row(PA[i0 + 2], PH[i0 + 2], qp, alpha)
    for j in range(ny):
        s0[j] = _vanleer(q0[j] - qm[j], qp[j] - q0[j], zero, two)
    if i0 == 0:
        for j in range(ny):
            Fl[j] = J_in
    else:  # face i0−1/2 from the old cells i0−2 … i0+1 (same rule as below)
        _q_row(PA[i0 - 1], PH[i0 - 1], qq, alpha)  # q of cell i0−2, used as scratch
        am, a0 = PA[i0], PA[i0 + 1]
        for j in range(ny):
            sm = _vanleer(qm[j] - qq[j], q0[j] - qm[j], zero, two)
            Fl[j] = qm[j] + half * sm if am[j + 1] + a0[j + 1] >= zero else q0[j] - half * s0[j]
    for i in range(i0, i1):
        am, a0, ap = PA[i], PA[i + 1], PA[i + 2]
        hm, h0, hp = PH[i], PH[i + 1], PH[i + 2]
        if i < nx - 1:
            _q_row(PA[i + 3], PH[i + 3], qq, alpha)
            for j in range(ny):
                sp[j] = _vanleer(qp[j] - q0[j], qq[j] - qp[j], zero, two)
            for j in range(ny):
                Fr[j] = (
                    q0[j] + half * s0[j] if a0[j + 1] + ap[j + 1] >= zero else qp[j] - half * sp[j]
                )
        else:
            _outlet_faces(a0, q0, Fr, outflow, zero)
        oA, oH = outA[i + 1], outH[i + 1]
        _update_row(am, a0, ap, hm, h0, hp, oA, oH, Fl, Fr, kc)
        if alpha_bar != zero:  # −ᾱh²A∂xA, ∂xA from the upwind MUSCL face values of A
            for j in range(ny):
                k = j + 1
                a = a0[k]
                u = alpha_bar * h0[k] * h0[k] * a
                sa = _vanleer(a - am[k], ap[k] - a, zero, two)
                if u >= zero:
                    sl = zero if i == 0 else _vanleer(am[k] - PA[i - 1, k], a - am[k], zero, two)
                    dA = (a - am[k]) + half * (sa - sl)
                else:
                    sr = (
                        zero
                        if i == nx - 1
                        else _vanleer(ap[k] - a, PA[i + 3, k] - ap[k], zero, two)
                    )
                    dA = (ap[k] - a) - half * (sr - sa)
                v = oA[k] - c1 * u * dA * inv_dx
                oA[k] = zero if abs(v) < tiny else v
        oA[0], oA[ny + 1] = oA[ny], oA[1]  # periodic y ghosts
        oH[0], oH[ny + 1] = oH[ny], oH[1]
        Fl, Fr = Fr, Fl
        qm, q0, qp, qq = q0, qp, qq, qm
        s0, sp = sp, s0


@numba.njit(**_FAST)
def _step_rows(PA, PH, outA, outH, i0, i1, kc, outflow, order):
    """`_rows` (order 1) or `_rows2` (order 2)."""
    if order == 2:
        _rows2(PA, PH, outA, outH, i0, i1, kc, outflow)
    else:
        _rows(PA, PH, outA, outH, i0, i1, kc, outflow)


@numba.njit(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
def _stage2_1d(PA, PH, QA, QH, F, S, SA, kc, outflow):
    """One Euler stage (QA, QH) = c0·(PA, PH) + c1·rate of the second-order scheme of
    `_rows2` on a padded 1D pair (whole-chute loops; sets the ghosts of (PA, PH))."""
    nx = PA.shape[0] - 2
    c1, tiny = kc[_K_C1], kc[_K_TINY]
    inv_dx = kc[_K_INV_DX]
    alpha, alpha_bar = kc[_K_ALPHA], kc[_K_ALPHA_BAR]
    J_in = kc[_K_J_IN]
    half, two = kc[_K_HALF], kc[_K_TWO]
    zero = kc[_K_ZERO]
    # F[i]: the flux through the face between padded cells i and i+1
    PA[0], PH[0], PA[nx + 1], PH[nx + 1] = PA[1], PH[1], PA[nx], PH[nx]
    for i in range(nx + 2):  # q of each cell (ghosts too), kept in QH until overwritten
        QH[i] = alpha * PH[i] * PH[i] * PH[i] * PA[i]
    for i in range(1, nx + 1):
        S[i] = _vanleer(QH[i] - QH[i - 1], QH[i + 1] - QH[i], zero, two)
    F[0] = J_in
    for i in range(1, nx):
        F[i] = QH[i] + half * S[i] if PA[i] + PA[i + 1] >= zero else QH[i + 1] - half * S[i + 1]
    F[nx] = QH[nx] if (outflow and PA[nx] > zero) else zero
    _update_1d(PA, PH, QA, QH, F, kc)
    if alpha_bar != zero:
        SA[0] = zero
        SA[nx + 1] = zero
        for i in range(1, nx + 1):
            SA[i] = _vanleer(PA[i] - PA[i - 1], PA[i + 1] - PA[i], zero, two)
        for i in range(1, nx + 1):
            a = PA[i]
            u = alpha_bar * PH[i] * PH[i] * a
            if u >= zero:
                dA = (a - PA[i - 1]) + half * (SA[i] - SA[i - 1])
            else:
                dA = (PA[i + 1] - a) - half * (SA[i + 1] - SA[i])
            v = QA[i] - c1 * u * dA * inv_dx
            QA[i] = zero if abs(v) < tiny else v


@numba.njit(cache=True, error_model="numpy", fastmath={"contract", "reassoc", "nsz", "arcp"})
def euler_steps2_1d(A, H, work, steps, kc, outflow, stages):
    """`steps` time steps of the second-order scheme of `_rows2` on a 1D chute
    (whole-chute loops): ``stages=1`` forward Euler, ``stages=2`` the two-stage SSP
    Runge–Kutta (Heun) step u* = u + dt·f(u), u' = ½u + ½(u* + dt·f(u*)).

    `work` (9, nx + 2): two padded pairs, the face fluxes, the limited slopes of q and of A,
    the padded pair of the intermediate stage."""
    nx = A.shape[0]
    half, tiny, zero = kc[_K_HALF], kc[_K_TINY], kc[_K_ZERO]
    F, S, SA = work[4], work[5], work[6]
    for i in range(nx):
        work[0, i + 1] = A[i]
        work[1, i + 1] = H[i]
    src, dst = 0, 2
    for _ in range(steps):
        if stages == 2:
            _stage2_1d(work[src], work[src + 1], work[7], work[8], F, S, SA, kc, outflow)
            _stage2_1d(work[7], work[8], work[dst], work[dst + 1], F, S, SA, kc, outflow)
            for i in range(1, nx + 1):
                v = half * (work[src, i] + work[dst, i])
                work[dst, i] = zero if abs(v) < tiny else v
                work[dst + 1, i] = half * (work[src + 1, i] + work[dst + 1, i])
        else:
            _stage2_1d(work[src], work[src + 1], work[dst], work[dst + 1], F, S, SA, kc, outflow)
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
def _block_round(P, work, A, H, i0, i1, m, cur, kc, outflow, last, publish, order, stages):
    """m Euler steps of block [i0, i1) on its private pairs (starting in P[cur:cur+2]) on a
    row range that shrinks by order·stages rows (the radius of a step) per side and step
    (`_advance_rows`; the intermediate stage in P[4:6]); then
    either the block's rows into (A, H) (`last`) or its `publish` first and last rows into
    the shared pair."""
    nx, ny = A.shape
    src, dst = cur, 2 - cur
    for st in range(1, m + 1):
        r = order * stages
        lo, hi = max(0, i0 - r * (m - st)), min(nx, i1 + r * (m - st))
        _advance_rows(P, src, dst, 4, lo, hi, kc, outflow, order, stages)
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
def euler_steps_parallel(A, H, work, priv, steps, kc, outflow, nblocks, rounds_of, order, stages):
    """`euler_steps` on `nblocks` threads, each owning a block of rows [i0, i1).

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
    the ping-pong logic. A step of `order` and `stages` (`_advance_rows`) has the radius
    R = order·stages rows: halos, fetched and published rows are R times as many
    (`rounds_of` is chosen for that by the caller; ``priv[b]`` has 6 arrays if stages=2)."""
    nx, ny = A.shape
    R = order * stages
    bounds = np.linspace(0, nx, nblocks + 1).astype(np.int64)
    _pad_into(A, H, work[0], work[1])
    halo = min(R * rounds_of, nx)
    for b in numba.prange(nblocks):
        _block_take(priv[b], work, bounds[b], bounds[b + 1], halo)
    cur = 0  # the blocks' current pair in priv[b]: (cur, cur+1)
    done = 0
    while done < steps:
        m = min(rounds_of, steps - done)
        if done > 0:
            for b in numba.prange(nblocks):
                _block_fetch(priv[b], work, bounds[b], bounds[b + 1], R * m, cur)
        last = done + m >= steps
        for b in numba.prange(nblocks):
            _block_round(
                priv[b],
                work,
                A,
                H,
                bounds[b],
                bounds[b + 1],
                m,
                cur,
                kc,
                outflow,
                last,
                R * rounds_of,
                order,
                stages,
            )
        if m % 2 == 1:
            cur = 2 - cur
        done += m


def as_2d(data):
    """Views (A, h) of a state array as (nx, ny) arrays (ny = 1 for a 1D grid)."""
    if data.ndim == 2:
        return data[0].reshape(-1, 1), data[1].reshape(-1, 1)
    return data[0], data[1]
