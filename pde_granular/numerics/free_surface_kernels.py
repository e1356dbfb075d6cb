"""Compiled kernels of the order-parameter chute with a free surface.

The model (``pde_granular.pdes.free_surface_chute``) lives on a terrain-following grid
(x, ξ), ξ = ζ/h ∈ [0, 1] the height ζ above the bottom over the local thickness h(x, t).
Arrays here are C-contiguous (nx, nz): ``R[i, j]`` is ρ at (x_i, ξ_j), ``H[i]`` the
thickness of column i. Ghost cells follow the package's one vocabulary
(:mod:`pde_granular.numerics.stencils`: VALUE / DERIVATIVE / PERIODIC); the x axis of R
and H shares one kind (periodic or derivative 0), the ξ axis of R has its own two sides
(ρ = 1 at the bottom, ρ_ξ = 0 at the surface by default).

Kernels:

``column_integrals``  I_i = ∫_0^1 (1−ρ)(1−ξ)² dξ (midpoint rule, second order), so that the
                      flux of Eq. (j) is J_i = μ h_i³ I_i
``column_velocity``   v_x(ξ_j) = μ h² ∫_0^{ξ_j} (1−ρ)(1−ξ') dξ' of Eq. (vel) (no slip at ξ=0)
``face_fluxes``       donor-cell faces F_{i+½} = J_i (J ≥ 0 flows downhill), inlet J_in,
                      outlet closed (0) or free (J_{N−1}), or periodic; ``order=2``: MUSCL
                      faces F_{i+½} = J_i + ½σ_i, σ_i = vanleer(J_i − J_{i−1}, J_{i+1} − J_i)
``layer_rate``        the right-hand side of ρ (the mapped Laplacian + reaction + the ∂t|ξ
                      correction) and of h (−∂x J, flux form) in one pass
``euler_steps``       n fused explicit steps of ``layer_rate`` (in place): forward Euler
                      (``order=1``) or the SSP-RK2 (Heun) step (``order=2``)

Orders (the model's ``scheme``): ``order=1`` is the donor cell + forward Euler
("central-donor-cell", first order in dx for the h flux); ``order=2`` ("second-order")
extrapolates the upwind column's flux J to the face with a van Leer limited slope (MUSCL,
the limiter of :mod:`pde_granular.numerics.chute_kernels`) and steps with SSP-RK2, as the
A–h chute's second-order scheme. Both are in flux form: Σ h dx changes only by the
boundary faces. The end cells have zero slope at a true inlet/outlet (their ghost
columns repeat them); a periodic wrap uses the slope of the wrapped column.

Columns are independent given their x neighbours, so ``layer_rate`` runs its outer loop
over columns with ``numba.prange`` (``parallel=True``).
"""

from __future__ import annotations

import numba
import numpy as np

from .chute_kernels import _vanleer
from .stencils import DERIVATIVE, PERIODIC, VALUE, ghost

__all__ = [
    "column_integrals",
    "column_velocity",
    "face_fluxes",
    "layer_rate",
    "euler_steps",
    "convection_fields",
    "padded_h_rate",
    "padded_layer_rate",
    "padded_layer_rate_3d",
    "euler_steps_3d",
    "column_limits",
    "OUTLET_CLOSED",
    "OUTLET_FREE",
    "OUTLETS_SEAM",
]

OUTLET_CLOSED = 0
OUTLET_FREE = 1
#: the x side of a subdomain that is a seam (MPI neighbour) or a periodic wrap: the
#: donor-cell flux of the last column crosses it (``padded_h_rate``'s `outlet`)
OUTLETS_SEAM = -1

_OPT = dict(cache=True, error_model="numpy")


@numba.njit(**_OPT)
def column_integrals(R, out):
    """I_i = Σ_j (1 − R_ij)(1 − ξ_j)² dξ, ξ_j = (j + ½)/nz: ∫_0^1 (1−ρ)(1−ξ)² dξ."""
    nx, nz = R.shape
    dxi = 1.0 / nz
    for i in range(nx):
        s = 0.0
        for j in range(nz):
            d = 1.0 - (j + 0.5) * dxi
            s += (1.0 - R[i, j]) * d * d
        out[i] = s * dxi
    return out


@numba.njit(**_OPT)
def column_velocity(R, H, mu, out):
    """v_x at the cell centres from ∂ζ v = μ (1−ρ)(h − ζ), v(0) = 0 (Eq. vel):
    v(ξ_j) = μ h² [Σ_{k<j} (1−R_k)(1−ξ_k) dξ + (1−R_j) ∫_{ξ_j−dξ/2}^{ξ_j} (1−ξ') dξ']."""
    nx, nz = R.shape
    dxi = 1.0 / nz
    for i in range(nx):
        s = 0.0
        c = mu * H[i] * H[i]
        for j in range(nz):
            xi = (j + 0.5) * dxi
            w = 1.0 - R[i, j]
            half = 0.5 * dxi * (1.0 - xi + 0.25 * dxi)  # ∫ (1−ξ') over the lower half cell
            out[i, j] = c * (s + w * half)
            s += w * (1.0 - xi) * dxi
    return out


@numba.njit(cache=True, error_model="numpy", inline="always")
def _muscl(jm, j0, jp):
    """Face value right of a column with flux j0 (neighbours jm, jp): the upwind value
    (J ≥ 0 flows downhill) extrapolated with the van Leer limited slope."""
    return j0 + 0.5 * _vanleer(j0 - jm, jp - j0, 0.0, 2.0)


@numba.njit(**_OPT)
def face_fluxes(J, x_kind, J_in, outlet, F, order):
    """Face fluxes F_{i+½}, i = −1 … nx−1 (F has nx + 1 entries): the flux of Eq. (j) is
    ≥ 0 (downhill), so the upwind value is the cell above (to the left): the donor value
    J_i (``order=1``) or its MUSCL extrapolation J_i + ½σ_i (``order=2``; the neighbour
    beyond an end is the end cell itself, or the wrapped one if periodic). Periodic:
    F_{−½} = F_{nx−½}; else F_{−½} = J_in and F_{nx−½} = 0 (closed outlet) or the last
    column's face value (free outflow; = J_{nx−1}, its slope is 0)."""
    nx = J.shape[0]
    periodic = x_kind == PERIODIC
    for i in range(nx):
        if order == 2:
            if i > 0:
                jm = J[i - 1]
            else:
                jm = J[nx - 1] if periodic else J[0]
            if i < nx - 1:
                jp = J[i + 1]
            else:
                jp = J[0] if periodic else J[nx - 1]
            F[i + 1] = _muscl(jm, J[i], jp)
        else:
            F[i + 1] = J[i]
    if periodic:
        F[0] = F[nx]
    else:
        F[0] = J_in
        if outlet != OUTLET_FREE:
            F[nx] = 0.0
    return F


@numba.njit(cache=True, inline="always")
def _neighbours(i, nx, x_kind):
    """x neighbours (im, ip) of column i: ghost columns by the x rule (derivative 0
    copies the end column, periodic wraps)."""
    im = i - 1
    ip = i + 1
    if i == 0:
        im = nx - 1 if x_kind == PERIODIC else 0
    if i == nx - 1:
        ip = 0 if x_kind == PERIODIC else nx - 1
    return im, ip


@numba.njit(cache=True, error_model="numpy", inline="always")
def _column_rate(
    im,
    i,
    ip,
    io,
    R,
    H,
    outH,
    dx,
    x_kind,
    lo_kind,
    lo_val,
    hi_kind,
    hi_val,
    delta0,
    beta,
    mapping,
    outR,
    V,
    Q,
    conv,
):
    """Rate of ρ in column i with x neighbours im, ip (the mapped operator of
    :func:`layer_rate`), written to row io of outR; outH[io] holds h_t; with `conv`,
    minus the convective term V R_x − (Q_x/h) R_ξ (upwind; V, Q from
    :func:`convection_fields`). x_kind is unused here (the caller resolves im, ip)."""
    nz = R.shape[1]
    dxi = 1.0 / nz
    inv_dx2 = 1.0 / (dx * dx)
    inv_dxi2 = 1.0 / (dxi * dxi)
    inv_2dxi = 0.5 / dxi
    inv_4dxdxi = 0.25 / (dx * dxi)
    h = H[i]
    hx = (H[ip] - H[im]) * 0.5 / dx
    hxx = (H[ip] - 2.0 * h + H[im]) * inv_dx2
    delta = delta0 - beta * hx
    if mapping:
        a = hx / h
        b = hxx / h
        ht = outH[io] / h
    else:
        a = 0.0
        b = 0.0
        ht = 0.0
    czz = 1.0 / (h * h)
    for j in range(nz):
        xi = (j + 0.5) * dxi
        c = R[i, j]
        # ξ neighbours of the three columns im, i, ip (ghosts by the ξ rule)
        if j == 0:
            dn = ghost(c, R[i, nz - 1], lo_kind, lo_val, dxi)
            dnm = ghost(R[im, 0], R[im, nz - 1], lo_kind, lo_val, dxi)
            dnp = ghost(R[ip, 0], R[ip, nz - 1], lo_kind, lo_val, dxi)
        else:
            dn = R[i, j - 1]
            dnm = R[im, j - 1]
            dnp = R[ip, j - 1]
        if j == nz - 1:
            up = ghost(c, R[i, 0], hi_kind, hi_val, dxi)
            upm = ghost(R[im, nz - 1], R[im, 0], hi_kind, hi_val, dxi)
            upp = ghost(R[ip, nz - 1], R[ip, 0], hi_kind, hi_val, dxi)
        else:
            up = R[i, j + 1]
            upm = R[im, j + 1]
            upp = R[ip, j + 1]
        r_xx = (R[im, j] - 2.0 * c + R[ip, j]) * inv_dx2
        r_zz = (dn - 2.0 * c + up) * inv_dxi2
        r_z = (up - dn) * inv_2dxi
        r_xz = ((upp - dnp) - (upm - dnm)) * inv_4dxdxi
        lap = (
            r_xx
            - 2.0 * xi * a * r_xz
            + (czz + xi * xi * a * a) * r_zz
            + xi * (2.0 * a * a - b) * r_z
        )
        r = lap + c * (1.0 - c) * (c - delta) + xi * ht * r_z
        if conv:
            v = V[i, j]
            rx = (c - R[im, j]) / dx if v > 0.0 else (R[ip, j] - c) / dx
            w = -(Q[ip, j] - Q[im, j]) * 0.5 / dx / h
            rz = (c - dn) / dxi if w > 0.0 else (up - c) / dxi
            r -= v * rx + w * rz
        outR[io, j] = r


@numba.njit(**_OPT)
def convection_fields(R, H, mu, V, Q):
    """V = v_x (Eq. vel) and Q = ∫_0^ζ v_x dζ' = h∫_0^ξ V dξ' at the cell centres (the
    partial flux below each cell centre; Q → J at the surface)."""
    nx, nz = R.shape
    dxi = 1.0 / nz
    column_velocity(R, H, mu, V)
    for i in range(nx):
        s = 0.0
        for j in range(nz):
            Q[i, j] = H[i] * (s + 0.5 * dxi * V[i, j])
            s += dxi * V[i, j]
    return V, Q


@numba.njit(**_OPT)
def _h_rate(R, H, dx, x_kind, mu, J_in, outlet, order, I, J, F, outH):
    """h_t = −(F_{i+½} − F_{i−½})/dx from the column integrals (scratch I, J, F)."""
    nx = H.shape[0]
    column_integrals(R, I)
    for i in range(nx):
        J[i] = mu * H[i] * H[i] * H[i] * I[i]
    face_fluxes(J, x_kind, J_in, outlet, F, order)
    for i in range(nx):
        outH[i] = -(F[i + 1] - F[i]) / dx


@numba.njit(cache=True, error_model="numpy", parallel=True)
def layer_rate(
    R,
    H,
    dx,
    x_kind,
    lo_kind,
    lo_val,
    hi_kind,
    hi_val,
    delta0,
    beta,
    mu,
    J_in,
    outlet,
    convection,
    order,
    mapping,
    outR,
    outH,
):
    """Right-hand sides (outR, outH) of the free-surface chute at (R, H).

    With a = h_x/h, b = h_xx/h per column (central differences; x ghosts of h by
    `x_kind`: derivative 0 or periodic):

        ∂t ρ|ξ = ρ_xx − 2ξ a ρ_xξ + (1/h² + ξ² a²) ρ_ξξ + ξ (2a² − b) ρ_ξ
                 + ρ(1−ρ)(ρ−δ) + ξ (h_t/h) ρ_ξ,       δ = δ0 − β h_x
        ∂t h    = −(F_{i+½} − F_{i−½})/dx,           J = μ h³ ∫(1−ρ)(1−ξ)² dξ

    (faces by :func:`face_fluxes` of `order`).

    `convection` = 1 adds −(v_x ρ_x + v_ζ ρ_ζ) of Eq. (op-eq1a), which in ξ is
    −V R_x + (Q_x/h) R_ξ (v_ζ from incompressibility; upwind differences).
    `mapping` = 0 drops the metric terms (a, b and the h_t correction), i.e. treats
    the layer as if flat: used by the tests only. Columns in parallel (prange).
    Returns (outR, outH)."""
    nx = H.shape[0]
    _h_rate(
        R, H, dx, x_kind, mu, J_in, outlet, order, np.empty(nx), np.empty(nx), np.empty(nx + 1),
        outH,
    )  # fmt: skip
    V = np.empty_like(R)
    Q = np.empty_like(R)
    if convection:
        convection_fields(R, H, mu, V, Q)
    for i in numba.prange(nx):
        im, ip = _neighbours(i, nx, x_kind)
        _column_rate(
            im, i, ip, i, R, H, outH, dx, x_kind, lo_kind, lo_val, hi_kind, hi_val, delta0, beta, mapping,
            outR, V, Q, convection,
        )  # fmt: skip
    return outR, outH


@numba.njit(**_OPT)
def padded_h_rate(Rp, Hp, dx, mu, J_in, inlet, outlet, order, outH):
    """h_t = −∂x J (flux form) on x-padded columns: `Rp` (nx+2, ..., nz) and `Hp`
    (nx+2, ...) hold one ghost column on each x side (from py-pde's ghost-cell setter:
    a periodic wrap, a zero-derivative copy or an MPI neighbour's column). Face k
    (between padded columns k and k+1) carries the donor value J of column k; the
    first face carries `J_in` where `inlet` = 1 (a true inlet boundary, not a wrap or an
    MPI seam), the last face 0 where `outlet` = OUTLET_CLOSED at a true outlet boundary
    (``OUTLETS_SEAM``: a wrap or a seam, the donor value). ``order=2``: MUSCL face values
    (:func:`face_fluxes`) on the interior faces; the first face, if not an inlet, takes
    the value of the last interior face — right for a periodic wrap on one process (the
    ghost column is the last column), *not* for an MPI seam (it would need two ghost
    columns; the model refuses order 2 there). Works for 2D (nx+2, nz) and, row by row
    along y, 3D (nx+2, ny+2, nz) padding (outH then (nx, ny))."""
    if Rp.ndim == 2:
        R3 = Rp.reshape((Rp.shape[0], 1, Rp.shape[1]))
        H2 = Hp.reshape((Hp.shape[0], 1))
        o2 = outH.reshape((outH.shape[0], 1))
        off = 0
    else:
        R3 = Rp
        H2 = Hp
        o2 = outH
        off = 1
    nxp = R3.shape[0]
    nz = R3.shape[2]
    ny = o2.shape[1]
    dxi = 1.0 / nz
    F = np.empty(nxp - 1)
    Jp = np.empty(nxp)
    for jy in range(ny):
        jj = jy + off
        for k in range(nxp if order == 2 else nxp - 1):
            s = 0.0
            for j in range(nz):
                d = 1.0 - (j + 0.5) * dxi
                s += (1.0 - R3[k, jj, j]) * d * d
            h = H2[k, jj]
            Jp[k] = mu * h * h * h * (s * dxi)
        if order == 2:
            for k in range(1, nxp - 1):
                F[k] = _muscl(Jp[k - 1], Jp[k], Jp[k + 1])
            F[0] = F[nxp - 2]  # a wrap: the ghost column is the last column
        else:
            for k in range(nxp - 1):
                F[k] = Jp[k]
        if inlet:
            F[0] = J_in
        if outlet == OUTLET_CLOSED:
            F[nxp - 2] = 0.0
        for i in range(nxp - 2):
            o2[i, jy] = -(F[i + 1] - F[i]) / dx
    return outH


@numba.njit(cache=True, error_model="numpy", parallel=True)
def padded_layer_rate(
    Rp, Hp, dx, lo_kind, lo_val, hi_kind, hi_val, delta0, beta, mu, J_in, inlet, outlet,
    convection, order, outR, outH,
):  # fmt: skip
    """:func:`layer_rate` on x-padded columns (`Rp` (nx+2, nz), `Hp` (nx+2,), ghost
    columns set by the caller, e.g. py-pde's ghost-cell setter, so that an MPI
    decomposition over x supplies its neighbours' columns); `inlet`, `outlet` as in
    :func:`padded_h_rate`. The same arithmetic as :func:`layer_rate` (round-off equal
    on one process). Returns (outR (nx, nz), outH (nx,))."""
    nx = outH.shape[0]
    padded_h_rate(Rp, Hp, dx, mu, J_in, inlet, outlet, order, outH)
    hp = np.empty(nx + 2)  # h_t on the padded index (ghost entries unused)
    hp[0] = 0.0
    hp[nx + 1] = 0.0
    for i in range(nx):
        hp[i + 1] = outH[i]
    V = np.empty_like(Rp)
    Q = np.empty_like(Rp)
    if convection:
        convection_fields(Rp, Hp, mu, V, Q)
    outp = np.empty_like(Rp)
    for i in numba.prange(nx):
        _column_rate(
            i, i + 1, i + 2, i + 1, Rp, Hp, hp, dx, 0, lo_kind, lo_val, hi_kind, hi_val,
            delta0, beta, 1, outp, V, Q, convection,
        )  # fmt: skip
    for i in range(nx):
        for j in range(outR.shape[1]):
            outR[i, j] = outp[i + 1, j]
    return outR, outH


@numba.njit(cache=True, error_model="numpy", parallel=True)
def padded_layer_rate_3d(
    Rp, Hp, dx, dy, lo_kind, lo_val, hi_kind, hi_val, delta0, beta, mu, J_in, inlet,
    outlet, order, outR, outH,
):  # fmt: skip
    """Right-hand sides on the (x, y, ξ) grid from x- and y-padded columns `Rp`
    (nx+2, ny+2, nz) and `Hp` (nx+2, ny+2) (ghosts set by the caller):

        ∂t ρ|ξ = ρ_xx + ρ_yy − 2ξ(a ρ_xξ + c ρ_yξ) + (1/h² + ξ²(a² + c²)) ρ_ξξ
                 + ξ(2(a² + c²) − b) ρ_ξ + ρ(1−ρ)(ρ−δ) + ξ (h_t/h) ρ_ξ,
        a = h_x/h, c = h_y/h, b = (h_xx + h_yy)/h,  δ = δ0 − β h_x,
        ∂t h = −∂x J (Eq. mass as printed: no lateral flux), faces as
               :func:`padded_h_rate` (of `order`).

    Columns (x_i, y_j) in parallel over x. Returns (outR (nx, ny, nz), outH (nx, ny))."""
    nx, ny, nz = outR.shape
    padded_h_rate(Rp, Hp, dx, mu, J_in, inlet, outlet, order, outH)
    dxi = 1.0 / nz
    inv_dx2 = 1.0 / (dx * dx)
    inv_dy2 = 1.0 / (dy * dy)
    inv_dxi2 = 1.0 / (dxi * dxi)
    inv_2dxi = 0.5 / dxi
    inv_4dxdxi = 0.25 / (dx * dxi)
    inv_4dydxi = 0.25 / (dy * dxi)
    for i0 in numba.prange(nx):
        i = i0 + 1
        for j0 in range(ny):
            jy = j0 + 1
            h = Hp[i, jy]
            hx = (Hp[i + 1, jy] - Hp[i - 1, jy]) * 0.5 / dx
            hy = (Hp[i, jy + 1] - Hp[i, jy - 1]) * 0.5 / dy
            hxx = (Hp[i + 1, jy] - 2.0 * h + Hp[i - 1, jy]) * inv_dx2
            hyy = (Hp[i, jy + 1] - 2.0 * h + Hp[i, jy - 1]) * inv_dy2
            delta = delta0 - beta * hx
            a = hx / h
            c2 = hy / h
            b = (hxx + hyy) / h
            ht = outH[i0, j0] / h
            czz = 1.0 / (h * h)
            g2 = a * a + c2 * c2
            for k in range(nz):
                xi = (k + 0.5) * dxi
                c = Rp[i, jy, k]
                if k == 0:
                    dn = ghost(c, Rp[i, jy, nz - 1], lo_kind, lo_val, dxi)
                    dxm = ghost(Rp[i - 1, jy, 0], Rp[i - 1, jy, nz - 1], lo_kind, lo_val, dxi)
                    dxp = ghost(Rp[i + 1, jy, 0], Rp[i + 1, jy, nz - 1], lo_kind, lo_val, dxi)
                    dym = ghost(Rp[i, jy - 1, 0], Rp[i, jy - 1, nz - 1], lo_kind, lo_val, dxi)
                    dyp = ghost(Rp[i, jy + 1, 0], Rp[i, jy + 1, nz - 1], lo_kind, lo_val, dxi)
                else:
                    dn = Rp[i, jy, k - 1]
                    dxm = Rp[i - 1, jy, k - 1]
                    dxp = Rp[i + 1, jy, k - 1]
                    dym = Rp[i, jy - 1, k - 1]
                    dyp = Rp[i, jy + 1, k - 1]
                if k == nz - 1:
                    up = ghost(c, Rp[i, jy, 0], hi_kind, hi_val, dxi)
                    uxm = ghost(Rp[i - 1, jy, nz - 1], Rp[i - 1, jy, 0], hi_kind, hi_val, dxi)
                    uxp = ghost(Rp[i + 1, jy, nz - 1], Rp[i + 1, jy, 0], hi_kind, hi_val, dxi)
                    uym = ghost(Rp[i, jy - 1, nz - 1], Rp[i, jy - 1, 0], hi_kind, hi_val, dxi)
                    uyp = ghost(Rp[i, jy + 1, nz - 1], Rp[i, jy + 1, 0], hi_kind, hi_val, dxi)
                else:
                    up = Rp[i, jy, k + 1]
                    uxm = Rp[i - 1, jy, k + 1]
                    uxp = Rp[i + 1, jy, k + 1]
                    uym = Rp[i, jy - 1, k + 1]
                    uyp = Rp[i, jy + 1, k + 1]
                r_xx = (Rp[i - 1, jy, k] - 2.0 * c + Rp[i + 1, jy, k]) * inv_dx2
                r_yy = (Rp[i, jy - 1, k] - 2.0 * c + Rp[i, jy + 1, k]) * inv_dy2
                r_zz = (dn - 2.0 * c + up) * inv_dxi2
                r_z = (up - dn) * inv_2dxi
                r_xz = ((uxp - dxp) - (uxm - dxm)) * inv_4dxdxi
                r_yz = ((uyp - dyp) - (uym - dym)) * inv_4dydxi
                lap = (
                    r_xx
                    + r_yy
                    - 2.0 * xi * (a * r_xz + c2 * r_yz)
                    + (czz + xi * xi * g2) * r_zz
                    + xi * (2.0 * g2 - b) * r_z
                )
                outR[i0, j0, k] = lap + c * (1.0 - c) * (c - delta) + xi * ht * r_z
    return outR, outH


@numba.njit(cache=True, error_model="numpy")
def euler_steps_3d(
    R, H, n, dt, dx, dy, x_periodic, y_periodic, lo_kind, lo_val, hi_kind, hi_val, delta0,
    beta, mu, J_in, outlet, order,
):  # fmt: skip
    """`n` fused explicit steps of :func:`padded_layer_rate_3d` on (R (nx, ny, nz),
    H (nx, ny)), in place: forward Euler (``order=1``) or SSP-RK2 (Heun, ``order=2``,
    with the MUSCL h flux); the padded copies are refilled every stage (x and y ghosts: a
    periodic wrap or a zero-gradient copy; inlet J_in and `outlet` at the x ends unless x
    is periodic). Scratch allocated once."""
    nx, ny, nz = R.shape
    Rp = np.empty((nx + 2, ny + 2, nz))
    Hp = np.empty((nx + 2, ny + 2))
    rR = np.empty_like(R)
    rH = np.empty_like(H)
    stages = 2 if order == 2 else 1
    R0 = np.empty_like(R) if stages == 2 else rR
    H0 = np.empty_like(H) if stages == 2 else rH
    inlet = 0 if x_periodic else 1
    out_code = OUTLETS_SEAM if x_periodic else outlet
    for it in range(n * stages):
        stage = it % stages
        if stage == 0 and stages == 2:
            R0[...] = R
            H0[...] = H
        for i in range(nx + 2):
            si = i - 1
            if i == 0:
                si = nx - 1 if x_periodic else 0
            elif i == nx + 1:
                si = 0 if x_periodic else nx - 1
            for j in range(ny + 2):
                sj = j - 1
                if j == 0:
                    sj = ny - 1 if y_periodic else 0
                elif j == ny + 1:
                    sj = 0 if y_periodic else ny - 1
                Hp[i, j] = H[si, sj]
                for k in range(nz):
                    Rp[i, j, k] = R[si, sj, k]
        padded_layer_rate_3d(
            Rp, Hp, dx, dy, lo_kind, lo_val, hi_kind, hi_val, delta0, beta, mu, J_in, inlet,
            out_code, order, rR, rH,
        )  # fmt: skip
        if stage == 0:
            for i in range(nx):
                for j in range(ny):
                    H[i, j] += dt * rH[i, j]
                    for k in range(nz):
                        R[i, j, k] += dt * rR[i, j, k]
        else:  # Heun: the mean of the start and of the Euler step from the predictor
            for i in range(nx):
                for j in range(ny):
                    H[i, j] = 0.5 * (H0[i, j] + H[i, j] + dt * rH[i, j])
                    for k in range(nz):
                        R[i, j, k] = 0.5 * (R0[i, j, k] + R[i, j, k] + dt * rR[i, j, k])
    return R, H


@numba.njit(cache=True, error_model="numpy")
def euler_steps(
    R,
    H,
    n,
    dt,
    dx,
    x_kind,
    lo_kind,
    lo_val,
    hi_kind,
    hi_val,
    delta0,
    beta,
    mu,
    J_in,
    outlet,
    convection,
    order,
):
    """`n` fused explicit steps of :func:`layer_rate` on (R, H), in place: forward Euler
    (``order=1``) or SSP-RK2 (Heun, ``order=2``, with the MUSCL h flux). One thread; the
    scratch arrays are allocated once."""
    nx, nz = R.shape
    rR = np.empty_like(R)
    rH = np.empty_like(H)
    I = np.empty(nx)
    J = np.empty(nx)
    F = np.empty(nx + 1)
    V = np.empty_like(R)
    Q = np.empty_like(R)
    stages = 2 if order == 2 else 1
    R0 = np.empty_like(R) if stages == 2 else rR
    H0 = np.empty_like(H) if stages == 2 else rH
    for it in range(n * stages):
        stage = it % stages
        if stage == 0 and stages == 2:
            R0[...] = R
            H0[...] = H
        _h_rate(R, H, dx, x_kind, mu, J_in, outlet, order, I, J, F, rH)
        if convection:
            convection_fields(R, H, mu, V, Q)
        for i in range(nx):
            im, ip = _neighbours(i, nx, x_kind)
            _column_rate(
                im, i, ip, i, R, H, rH, dx, x_kind, lo_kind, lo_val, hi_kind, hi_val, delta0, beta, 1, rR,
                V, Q, convection,
            )  # fmt: skip
        if stage == 0:
            for i in range(nx):
                H[i] += dt * rH[i]
                for j in range(nz):
                    R[i, j] += dt * rR[i, j]
        else:  # Heun: the mean of the start and of the Euler step from the predictor
            for i in range(nx):
                H[i] = 0.5 * (H0[i] + H[i] + dt * rH[i])
                for j in range(nz):
                    R[i, j] = 0.5 * (R0[i, j] + R[i, j] + dt * rR[i, j])
    return R, H


@numba.njit(**_OPT)
def column_limits(H, dx):
    """(min h, max h, max |h_x|, max (1 + h_x²)/h², max 2|h_x|/h) over the columns `H`
    (nx,), h_x as ``np.gradient(H, dx)`` (central inside, one-sided at the ends; the same
    arithmetic, so the step limit built from it is bit-for-bit the NumPy one): the
    coefficients of the explicit step limit, without NumPy's per-call overhead (it is
    re-evaluated every few steps)."""
    n = H.shape[0]
    hmin = H[0]
    hmax = H[0]
    gmax = 0.0
    cmax = 0.0
    bmax = 0.0
    for i in range(n):
        h = H[i]
        if n == 1:
            g = 0.0
        elif i == 0:
            g = abs((H[1] - H[0]) / dx)
        elif i == n - 1:
            g = abs((H[n - 1] - H[n - 2]) / dx)
        else:
            g = abs((H[i + 1] - H[i - 1]) / (2.0 * dx))
        hmin = min(hmin, h)
        hmax = max(hmax, h)
        gmax = max(gmax, g)
        cmax = max(cmax, (1.0 + g * g) / (h * h))
        bmax = max(bmax, 2.0 * g / h)
    return hmin, hmax, gmax, cmax, bmax


# kinds re-exported for the model's documentation of its x axis
X_KINDS = {"derivative": DERIVATIVE, "periodic": PERIODIC, "value": VALUE}
