"""3D vertical-plate shear (Sec. V B): Mohr–Coulomb δ(y), steady state, WKB tail."""

import math

import numpy as np
import pytest

from pde_granular.errors import ParameterError
from pde_granular.pdes.vertical_shear import VerticalShearPDE
from pde_granular.theory.couette import wkb_gaussian_coefficient


def test_delta_matches_principal_stresses():
    """Eq. (mcc) (closure) vs φ=(σ1−σ3)/(2√(σ1σ3)) from the eigenvalues of the stress
    tensor with σxx=σyy=σzz=P, σxy, σyz=−g(y+L) (independent numpy eigvalsh)."""
    eq = VerticalShearPDE(L=50.0, c0=2.5, sigma_xy=7.0, phi0=0.5, phi1=0.65, g=1.3)
    for y in (-50.0, -30.0, -5.0, 0.0):
        syz = -eq.g * (y + eq.L)
        T = np.array([[eq.P, eq.sigma_xy, 0.0], [eq.sigma_xy, eq.P, syz], [0.0, syz, eq.P]])
        lam = np.linalg.eigvalsh(T)
        phi = (lam[-1] - lam[0]) / (2 * math.sqrt(lam[-1] * lam[0]))
        delta = (phi**2 - eq.phi0**2) / (eq.phi1**2 - eq.phi0**2)
        assert float(eq.delta_at(y)) == pytest.approx(delta, rel=1e-12)
        h = 1e-5
        fd = (eq.delta_at(y + h) - eq.delta_at(y - h)) / (2 * h)
        assert float(eq.ddelta(y)) == pytest.approx(float(fd), rel=1e-6)


def test_rhs_consistency():
    eq = VerticalShearPDE(L=30.0, sigma_xy=3.0)
    g = eq.make_grid(dz=0.25)
    st = eq.initial_state(g)
    eq.check_rhs_consistency(eq.make_pde_rhs(st, backend="numba"), st, tol=1e-10)


@pytest.fixture(scope="module")
def steady():
    eq = VerticalShearPDE()  # L=100, c0=2, σxy=10, φ0=0.5, φ1=0.6: δ(0)≈0.80
    g = eq.make_grid(dz=0.1)
    st = eq.initial_state(g)
    res = eq.solve(
        st,
        t_range=400,
        backend="numba",
        solver="scipy",
        method="BDF",
        rtol=1e-10,
        atol=1e-14,
        jac_sparsity=eq.jacobian_sparsity(st),
        tracker=None,
    )
    return eq, g, res


def test_front_sits_where_delta_is_half(steady):
    """The fluid/solid front stops where the front speed (1−2δ)/√2 vanishes (paper-notes
    item 9); measured δ(y_f) = 0.513 (curvature/gradient corrections), tolerance 0.03."""
    from pde_granular.trackers.front import level_crossing

    eq, g, res = steady
    y = g.axes_coords[0]
    assert np.abs(eq.evolution_rate(res).data).max() < 1e-8  # stationary
    yf = level_crossing(y, res.data, 0.5, which="last")
    assert -10 < yf < -1
    assert float(eq.delta_at(yf)) == pytest.approx(0.5, abs=0.03)


def test_tail_follows_wkb(steady):
    """Deep in the solid, 1−ρ ∝ (1−δ)^{−1/4} exp(−∫√(1−δ)) (WKB for the linearised
    equation for 1−ρ), so d ln(1−ρ)/dy = k + δ'/(4k²), k = √(1−δ(y)). Measured 12–21
    units from the front: relative error 8e-4 with the amplitude term (9e-3 without it,
    which is its size); tolerance 3e-3."""
    eq, g, res = steady
    y = g.axes_coords[0]
    u = 1.0 - res.data
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.gradient(np.log(np.where(u > 0, u, np.nan)), y)
    sel = (u < 1e-5) & (u > 1e-10)
    assert sel.sum() > 20
    k = np.sqrt(1.0 - eq.delta_at(y[sel]))
    kk = k + eq.ddelta(y[sel]) / (4 * k**2)
    assert np.abs(slope[sel] / kk - 1).max() < 3e-3
    assert np.abs(slope[sel] / k - 1).max() > 3e-3  # the amplitude term is resolved
    # the WKB Gaussian coefficient is positive (δ decreases into the bulk)
    assert wkb_gaussian_coefficient(0.5, float(eq.ddelta(-3.0))) > 0


def test_bad_parameters():
    with pytest.raises(ParameterError, match="c0"):
        VerticalShearPDE(c0=1.0)
    with pytest.raises(ParameterError, match="phi1"):
        VerticalShearPDE(phi0=0.6, phi1=0.5)
    with pytest.raises(ParameterError, match="P="):
        VerticalShearPDE(c0=1.001, sigma_xy=50.0)
    with pytest.raises(ParameterError, match="L"):
        VerticalShearPDE(L=-1.0)
    with pytest.raises(ParameterError, match="delta_f"):
        wkb_gaussian_coefficient(1.2, 0.1)


def test_gaussian_tail_fit_recovers_an_exact_gaussian():
    """The continuous-window fit returns b, c of ln(1−ρ) = a − b s − c s² exactly and the
    window ends where 1−ρ crosses u_min and u_max."""
    from pde_granular.theory.couette import gaussian_tail_fit

    a, b, c, yf = -1.0, 0.8, 0.012, -3.5

    def lnu(y):
        s = yf - np.asarray(y, float)
        return a - b * s - c * s * s

    b_fit, c_fit, (s_lo, s_hi) = gaussian_tail_fit(lnu, yf, -60.0, 1e-9, 1e-3)
    assert b_fit == pytest.approx(b, rel=1e-10) and c_fit == pytest.approx(c, rel=1e-9)
    assert lnu(yf - s_lo) == pytest.approx(math.log(1e-3), abs=1e-9)
    assert lnu(yf - s_hi) == pytest.approx(math.log(1e-9), abs=1e-9)
    with pytest.raises(ParameterError, match="window"):
        gaussian_tail_fit(lnu, yf, -10.0, 1e-30, 1e-3)


def test_stationary_bvp_matches_the_time_stepped_steady_state(steady):
    """Independent reference of shear-3d: the stationary BVP solved by collocation
    (solve_bvp, in w = ln(1−ρ)) satisfies the ODE and its boundary conditions, and the
    finite-difference steady state (dz=0.1) is within its O(dz²) grid error of it
    (measured max |Δρ| = 5.8e-5, front 1.0e-4 apart)."""
    from pde_granular.theory.couette import vertical_shear_stationary_state
    from pde_granular.trackers.front import level_crossing

    eq, g, res = steady
    y = g.axes_coords[0]
    w = vertical_shear_stationary_state(eq.delta_at, eq.L, y, 1.0 - res.data, tol=1e-10)
    x = np.linspace(-eq.L + 0.5, -0.5, 400)
    h = 1e-3
    wpp = (w(x + h) - 2 * w(x) + w(x - h)) / h**2
    wp = (w(x + h) - w(x - h)) / (2 * h)
    u = np.exp(w(x))
    resid = wpp + wp**2 - (1 - u) * (1 - u - eq.delta_at(x))
    assert np.abs(resid).max() < 1e-5
    assert abs(w(-eq.L, 1)) < 1e-10 and abs(w(0.0, 1)) < 1e-10
    rho_bvp = -np.expm1(w(y))
    assert np.abs(res.data - rho_bvp).max() < 2e-4
    assert abs(level_crossing(y, res.data, 0.5, which="last") - w.yf) < 1e-3


@pytest.mark.slow
def test_shear3d_scene_against_the_bvp():
    """The scene's Gaussian coefficient against the BVP reference: the estimate (grid from
    runs at 2·dz, 4·dz with the measured order, relaxation, tolerance) bounds the true
    error and is within 10× of it (measured 2.2e-5 true, 2.9e-5 estimate at dz=0.1)."""
    from pde_granular.scenes import run_scene

    r = run_scene("shear-3d", {"t_end": 300.0}, quick=True)
    for key in (
        "front_position",
        "gaussian_coefficient",
        "wkb_coefficient",
        "error_estimate",
        "gaussian_coefficient_exact",
        "status",
    ):
        assert key in r, key
    assert -10 < r["front_position"] < -1
    (rec,) = r["checks"]
    assert rec["status"] == "agrees"
    assert rec["true_error"] <= rec["error"] <= 10 * rec["true_error"]
    assert 1.7 < r["error_details"]["dz_order"] < 2.3


def test_is_the_order_parameter_model_with_a_delta_field():
    """VerticalShearPDE = OrderParameterPDE on the half gap with δ(y) and ρ_y = 0 at both
    ends: its rates equal those of the base model given the δ field explicitly."""
    import pde

    from pde_granular.pdes.order_parameter import OrderParameterPDE

    eq = VerticalShearPDE(L=30.0, sigma_xy=3.0)
    g = eq.make_grid(dz=0.5)
    st = eq.initial_state(g)
    base = OrderParameterPDE(
        delta=eq.delta_at(g.axes_coords[0]),
        bc={"x-": {"derivative": 0.0}, "x+": {"derivative": 0.0}},
    )
    assert isinstance(eq, OrderParameterPDE)
    np.testing.assert_array_equal(eq.evolution_rate(st).data, base.evolution_rate(st).data)
    rhs = eq.make_pde_rhs(st, backend="numba")
    np.testing.assert_allclose(rhs(st.data, 0.0), base.evolution_rate(st).data, atol=1e-12)
    assert isinstance(st, pde.ScalarField) and eq.bc == base.bc
