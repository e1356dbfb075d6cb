"""One ghost-cell vocabulary and the stencils built on it.

Every compiled kernel of the package that needs a boundary value on a cell-centred
py-pde grid takes it in this vocabulary, translated once from py-pde's own boundary
conditions by :func:`bc_codes`:

=========  =====  ============================================================
kind       code   ghost cell u_g beside the boundary cell u_b (spacing dx)
=========  =====  ============================================================
value      0      u_g = 2·value − u_b               (py-pde ``{"value": v}``)
derivative 1      u_g = u_b + dx·value              (outward normal derivative,
                                                    py-pde ``{"derivative": g}``)
periodic   2      u_g = the cell on the far side    (grid built periodic)
=========  =====  ============================================================

These are exactly the ghost values py-pde itself writes for these conditions
(second-order accurate at the face), so a NumPy ``evolution_rate`` built from
``field.laplace(bc)`` and a compiled kernel built from this module agree to round-off
(tested in ``tests/test_stencils.py``).

Conditions that are not constant values or derivatives (the influx J at a chute inlet,
the moving Couette plate whose stress obeys a boundary ODE) are custom py-pde BC classes
beside their models; their kernels still receive the resulting *ghost rule* in this
vocabulary.
"""

from __future__ import annotations

import math

import numba
import numpy as np

VALUE = 0
DERIVATIVE = 1
PERIODIC = 2

KIND_NAMES = {VALUE: "value", DERIVATIVE: "derivative", PERIODIC: "periodic"}


def bc_codes(grid, bc, axis: int = 0) -> tuple[int, float, int, float]:
    """``(lo_kind, lo_value, hi_kind, hi_value)`` of `bc` (py-pde vocabulary) on `axis`.

    Raises ``ValueError`` when a side is not a constant value or derivative (or
    periodic): such conditions need their own BC class and kernel argument.
    """
    from pde.grids.boundaries.local import DirichletBC, NeumannBC

    if grid.periodic[axis]:
        return PERIODIC, 0.0, PERIODIC, 0.0
    bcs = grid.get_boundary_conditions(bc)
    out: list = []
    for side, b in (("low", bcs[axis].low), ("high", bcs[axis].high)):
        if type(b) is DirichletBC:
            kind = VALUE
        elif type(b) is NeumannBC:
            kind = DERIVATIVE
        else:
            raise ValueError(
                f"axis {axis} {side} side: {b!r} is not a constant value or derivative; "
                "give it a BC class of its own"
            )
        if b.value_is_linked or np.ndim(b.value) != 0 or not math.isfinite(float(b.value)):
            raise ValueError(f"axis {axis} {side} side: the value must be one finite number")
        out += [kind, float(b.value)]
    return tuple(out)  # type: ignore[return-value]


@numba.njit(cache=True, inline="always")
def ghost(boundary_cell, far_cell, kind, value, dx):
    """Ghost value beside `boundary_cell` (see the module table); `far_cell` is the cell
    at the other end of the axis (used when periodic)."""
    if kind == VALUE:
        return 2.0 * value - boundary_cell
    if kind == DERIVATIVE:
        return boundary_cell + dx * value
    return far_cell


@numba.njit(cache=True)
def pad_1d(u, lo_kind, lo_val, hi_kind, hi_val, dx, full):
    """Copy `u` (n cells) into `full` (n + 2) and set both ghost cells."""
    n = u.shape[0]
    for i in range(n):
        full[i + 1] = u[i]
    full[0] = ghost(u[0], u[n - 1], lo_kind, lo_val, dx)
    full[n + 1] = ghost(u[n - 1], u[0], hi_kind, hi_val, dx)
    return full


@numba.njit(cache=True)
def laplace_1d(full, dx, out):
    """Three-point Laplacian of a padded array (n + 2 → n)."""
    n = out.shape[0]
    inv2 = 1.0 / (dx * dx)
    for i in range(n):
        out[i] = (full[i] - 2.0 * full[i + 1] + full[i + 2]) * inv2
    return out


@numba.njit(cache=True, inline="always")
def upwind_difference(left, centre, right, velocity, dx):
    """First-order upwind ∂x u at a cell for advection speed `velocity` (v ∂x u)."""
    if velocity > 0.0:
        return (centre - left) / dx
    return (right - centre) / dx


@numba.njit(cache=True)
def flux_divergence_1d(face_flux, dx, out):
    """(F_{i+½} − F_{i−½})/dx for n cells from n + 1 face fluxes: the flux form that
    conserves the integral to round-off (the boundary faces carry the boundary flux)."""
    n = out.shape[0]
    inv = 1.0 / dx
    for i in range(n):
        out[i] = (face_flux[i + 1] - face_flux[i]) * inv
    return out
