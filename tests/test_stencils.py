"""The ghost-cell vocabulary of numerics/stencils.py against py-pde's own operators."""

from __future__ import annotations

import numpy as np
import pde
import pytest

from pde_granular.numerics.stencils import (
    DERIVATIVE,
    PERIODIC,
    VALUE,
    bc_codes,
    flux_divergence_1d,
    laplace_1d,
    pad_1d,
    upwind_difference,
)

_CASES = [
    ({"x-": {"value": 1.0}, "x+": {"derivative": 0.0}}, False, (VALUE, 1.0, DERIVATIVE, 0.0)),
    ({"x-": {"derivative": -0.3}, "x+": {"value": 0.25}}, False, (DERIVATIVE, -0.3, VALUE, 0.25)),
    ({"x-": {"value": 0.0}, "x+": {"value": -2.0}}, False, (VALUE, 0.0, VALUE, -2.0)),
    ("periodic", True, (PERIODIC, 0.0, PERIODIC, 0.0)),
]


def _field(periodic: bool, n: int = 37):
    grid = pde.CartesianGrid([[-3.0, 4.0]], n, periodic=periodic)
    x = grid.axes_coords[0]
    return pde.ScalarField(grid, np.sin(1.3 * x) + 0.2 * x**2)


@pytest.mark.parametrize(("bc", "periodic", "codes"), _CASES)
def test_bc_codes_translate_pypde_conditions(bc, periodic, codes):
    field = _field(periodic)
    assert bc_codes(field.grid, bc) == pytest.approx(codes)


@pytest.mark.parametrize(("bc", "periodic", "codes"), _CASES)
def test_padded_laplacian_equals_pypde_laplace(bc, periodic, codes):
    """pad_1d + laplace_1d give py-pde's field.laplace(bc) to round-off, and the ghost
    cells are those py-pde writes itself."""
    field = _field(periodic)
    n = field.grid.shape[0]
    dx = field.grid.discretization[0]
    full = pad_1d(field.data.copy(), *codes, dx, np.empty(n + 2))
    ours = laplace_1d(full, dx, np.empty(n))
    ref = field.laplace(bc=bc).data
    scale = np.max(np.abs(ref))
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-12 * scale)
    ghosted = field.copy()
    ghosted.set_ghost_cells(bc=bc)
    np.testing.assert_allclose(full, ghosted._data_full, rtol=0, atol=1e-13)


def test_non_constant_condition_is_refused():
    field = _field(False)
    with pytest.raises(ValueError, match="constant"):
        bc_codes(field.grid, {"x-": {"value_expression": "sin(t)"}, "x+": {"derivative": 0}})


def test_upwind_difference_is_first_order_and_picks_the_upwind_side():
    """Upwind v·∂x u: the backward difference for v > 0, the forward one for v < 0; the
    error of ∂x sin at x = 0.4 falls by 2 when dx is halved."""
    assert upwind_difference(1.0, 3.0, 10.0, 2.0, 0.5) == pytest.approx(4.0)
    assert upwind_difference(1.0, 3.0, 10.0, -2.0, 0.5) == pytest.approx(14.0)
    errs = []
    for dx in (0.02, 0.01, 0.005):
        x = 0.4
        d = upwind_difference(np.sin(x - dx), np.sin(x), np.sin(x + dx), 1.0, dx)
        errs.append(abs(d - np.cos(x)))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all(np.abs(ratios - 2.0) < 0.1)


def test_flux_divergence_conserves_the_integral():
    rng = np.random.default_rng(3)
    flux = rng.normal(size=21)
    dx = 0.3
    div = flux_divergence_1d(flux, dx, np.empty(20))
    assert np.sum(div) * dx == pytest.approx(flux[-1] - flux[0], abs=1e-13)
