"""FreeSurfaceChutePDE (Eqs. op-eq1, vel, j, mass, beta in a terrain-following layer):
independent references for the mapped operator, the linear growth rates, mass
conservation and the relaxed stationary flows."""

import math

import numpy as np
import pde
import pytest
import sympy as sp

from pde_granular.analysis import richardson_three_level
from pde_granular.errors import ParameterError
from pde_granular.pdes.free_surface_chute import SCHEMES, FreeSurfaceChutePDE
from pde_granular.pdes.order_parameter import OrderParameterPDE
from pde_granular.theory.stationary import stationary_profiles


def _perturbed(eq, grid, seed=1):
    st = eq.initial_state(grid, "static", h0=5.0, bump=0.5, bump_width=5.0)
    n = grid.shape[0]
    st[1].data[:] += 0.3 * np.sin(np.linspace(0, 2 * np.pi, n + 1)[:-1])[:, None]
    rng = np.random.default_rng(seed)
    st[0].data[:] = np.clip(st[0].data - 0.2 * rng.random(grid.shape), 0, 1)
    return st


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("periodic", [False, True])
def test_numpy_and_compiled_rates_agree(periodic, scheme):
    """The NumPy reference (py-pde ghost cells, array slices) and the cached compiled
    kernel agree to round-off on a non-flat, perturbed layer with influx and free
    outflow, for both h-flux schemes."""
    eq = FreeSurfaceChutePDE(delta0=1.2, beta=0.25, mu=0.4, J_in=0.01, outlet="free", scheme=scheme)
    grid = eq.make_grid(L=50.0, nx=25, nz=8, periodic=periodic)
    st = _perturbed(eq, grid)
    a = eq.evolution_rate(st)
    rR, rH = eq.rate_arrays(*eq.columns(st), grid)
    assert np.max(np.abs(a[0].data - rR)) < 1e-12
    assert np.max(np.abs(a[1].data - rH[:, None])) < 1e-12
    assert np.all(a[1].data == a[1].data[:, :1])  # h rate constant along ξ


@pytest.mark.slow  # py-pde compiles its wrapper around the kernel (~10–25 s)
@pytest.mark.parametrize("scheme", SCHEMES)
def test_make_evolution_rate_through_py_pde_backend(scheme):
    """make_evolution_rate through py-pde's numba backend equals the NumPy rate."""
    eq = FreeSurfaceChutePDE(delta0=1.2, beta=0.25, mu=0.4, J_in=0.01, outlet="free", scheme=scheme)
    grid = eq.make_grid(L=50.0, nx=25, nz=8)
    st = _perturbed(eq, grid)
    b = eq.make_pde_rhs(st, backend="numba")(st.data, 0.0)
    assert np.max(np.abs(eq.evolution_rate(st).data - b)) < 1e-12
    assert np.all(b[1] == b[1][:, :1])


def test_flat_layer_equals_untransformed_op_equation():
    """On a flat fixed layer (μ = 0: h does not move) the mapped operator is the plain
    OP equation on the physical (x, z) grid with dz = h dξ: OrderParameterPDE's rate."""
    h, L, nx, nz = 4.0, 20.0, 10, 12
    eq = FreeSurfaceChutePDE(delta0=0.9, beta=0.25, mu=1e-300)
    grid = eq.make_grid(L=L, nx=nx, nz=nz)
    st = _perturbed(eq, grid, seed=2)
    st[1].data[:] = h
    rate = eq.evolution_rate(st)[0].data
    g2 = pde.CartesianGrid([[0, L], [-h, 0]], [nx, nz])
    ref = (
        OrderParameterPDE(delta=0.9, max_dx=3.0)
        .evolution_rate(pde.ScalarField(g2, st[0].data))
        .data
    )
    assert np.max(np.abs(rate - ref)) < 1e-12


def _mapped_laplacian_error(nx, nz, mapping=True):
    """Max error of the mapped Laplacian against ∇²ρ computed symbolically in the
    physical coordinates for ρ = 1 − A(x) sin(πζ/2h(x)) on a fixed wavy layer."""
    x, z = sp.symbols("x z")
    L = 40.0
    h = 5 + 0.8 * sp.sin(2 * sp.pi * x / L)
    A = 0.3 + 0.2 * sp.cos(2 * sp.pi * x / L)
    rho = 1 - A * sp.sin(sp.pi * z / (2 * h))
    lap = sp.lambdify((x, z), sp.diff(rho, x, 2) + sp.diff(rho, z, 2), "numpy")
    f_rho = sp.lambdify((x, z), rho, "numpy")
    f_h = sp.lambdify(x, h, "numpy")
    eq = FreeSurfaceChutePDE(delta0=0.0, beta=0.0, mu=1e-300)
    grid = eq.make_grid(L=L, nx=nx, nz=nz, periodic=True)
    X, XI = grid.cell_coords[..., 0], grid.cell_coords[..., 1]
    H = f_h(grid.axes_coords[0])
    Z = XI * H[:, None]
    R = f_rho(X, Z)
    rR, _ = eq.rate_arrays(R, H, grid, mapping=mapping)
    reaction = R * (1 - R) * R  # δ = 0
    return float(np.max(np.abs(rR - reaction - lap(X, Z))))


def test_mapped_laplacian_converges_to_the_untransformed_operator():
    """Second-order convergence of the mapped operator to ∇²ρ in (x, ζ) on a wavy layer
    (all metric terms active); without the metric terms it does not converge."""
    e1 = _mapped_laplacian_error(32, 16)
    e2 = _mapped_laplacian_error(64, 32)
    order = math.log2(e1 / e2)
    assert 1.8 < order < 2.3, (e1, e2)
    assert e2 < 2e-4
    assert _mapped_laplacian_error(64, 32, mapping=False) > 50 * e2


def _measured_growth(delta, h, k, growing, nx=128, nz=32, L=40.0, dt=0.005):
    eq = FreeSurfaceChutePDE(delta0=delta, beta=0.25, mu=0.4, h_min=h / 2, h_max=2 * h)
    grid = eq.make_grid(L=L, nx=nx, nz=nz, periodic=True)
    st = eq.initial_state(grid, "mode", h0=h, amplitude=1e-10 if growing else 1e-6, wavenumber=k)
    mode = (1.0 - st[0].data).copy()

    def proj(s):
        return float(np.sum((1.0 - s[0].data) * mode))

    _, snaps, dt = eq.run_fused(st, 30.0 if growing else 10.0, dt=dt, chunks=2)
    (t1, s1), (t2, s2) = snaps
    g = (proj(s2) / proj(s1)) ** (dt / (t2 - t1))  # Euler amplification per step
    return (g - 1.0) / dt  # eigenvalue of the semi-discrete operator


@pytest.mark.parametrize("delta,h,n", [(1.2, 5.0, 0), (1.5, 5.0, 1), (1.5, 5.0, 2), (0.8, 3.0, 1)])
def test_static_layer_growth_rates(delta, h, n):
    """λ(k) = δ − 1 − π²/(4h²) − k² (Eq. lambda0 with an x-mode, k = 2πn/L) from short
    runs of the full model (amplitude 1e-10 growing, 1e-6 decaying: mass coupling and
    δ(h_x) enter only at second order), to 1e-3 relative."""
    k = 2 * math.pi * n / 40.0
    lam = delta - 1 - math.pi**2 / (4 * h * h) - k * k
    got = _measured_growth(delta, h, k, lam > 0)
    assert abs(got - lam) <= 1e-3 * abs(lam), (got, lam)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_mass_closed_chute_and_inlet_balance(scheme):
    """Σ h dx is conserved to round-off in a closed chute during an avalanche, and with
    an influx J_in at x = 0 it grows by exactly J_in·t (both h-flux schemes)."""
    for J_in in (0.0, 0.3):
        eq = FreeSurfaceChutePDE(
            delta0=1.2, beta=0.25, mu=0.4, J_in=J_in, outlet="closed", h_min=1.0, h_max=50.0,
            scheme=scheme,
        )  # fmt: skip
        grid = eq.make_grid(L=60.0, nx=60, nz=8)
        st = eq.initial_state(grid, "static", h0=5.0, bump=0.8, bump_width=4.0)
        m0 = eq.mass(st)
        fin, _, _ = eq.run_fused(st, 30.0, chunks=30)
        moved = np.max(np.abs(fin[1].data - 5.0))
        assert moved > 1e-3  # the layer did flow
        assert abs(eq.mass(fin) - m0 - J_in * 30.0) <= 1e-12 * m0


@pytest.mark.parametrize("delta,h,start", [(0.8, 6.0, "fluid"), (1.3, 4.0, "solid")])
def test_uniform_layer_relaxes_to_the_stationary_flow(delta, h, start):
    """J/μ and ρ(0) of a relaxed uniform layer converge to theory.stationary_profiles
    (lower branch) with the measured order ≈ 2, and the Richardson error of the finest
    grid bounds the true error. δ < 1 from the fluidized start, δ > 1 (h > h_c) from the
    solid with a perturbation."""
    prof = stationary_profiles(delta, h)[0]
    eq = FreeSurfaceChutePDE(delta0=delta, beta=0.25, mu=0.4, h_min=h / 2, h_max=2 * h)
    J, r0 = [], []
    for nz in (16, 32, 64):
        grid = eq.make_grid(L=1.0, nx=1, nz=nz, periodic=True)
        st = eq.initial_state(grid, start, h0=h, amplitude=0.05)
        fin, snaps, _ = eq.run_fused(st, 300.0, chunks=3)
        assert abs(eq.flux(snaps[-1][1])[0] - eq.flux(snaps[-2][1])[0]) < 1e-10
        J.append(eq.flux(fin)[0] / eq.mu)
        r0.append(eq.surface_value(fin)[0])
    for vals, ref in ((J, prof.flux_over_mu), (r0, prof.rho_surface)):
        est = richardson_three_level(vals)
        assert 1.8 < est.order < 2.2, est
        assert abs(est.value - ref) <= est.error
        assert abs(est.extrapolated - ref) < 0.1 * abs(est.value - ref)


def test_bad_input_is_refused():
    with pytest.raises(ParameterError, match="mu"):
        FreeSurfaceChutePDE(mu=-1.0)
    with pytest.raises(ParameterError, match="outlet"):
        FreeSurfaceChutePDE(outlet="open")
    with pytest.raises(ParameterError, match="scheme"):
        FreeSurfaceChutePDE(scheme="upwind")
    eq = FreeSurfaceChutePDE()
    with pytest.raises(ParameterError, match="kind"):
        eq.initial_state(eq.make_grid(), "wave")
    with pytest.raises(ParameterError, match="ξ"):
        eq.initial_state(pde.CartesianGrid([[0, 1], [0, 2]], [4, 4]))


def test_spec_round_trip_and_state_check():
    eq = FreeSurfaceChutePDE(delta0=1.1, beta=0.3, mu=0.5, J_in=0.1, outlet="free")
    eq2 = FreeSurfaceChutePDE.from_spec(eq.spec())
    assert eq2.spec() == eq.spec()
    grid = eq.make_grid(L=20.0, nx=10, nz=4)
    st = eq.initial_state(grid, "fluid", h0=3.0)
    assert eq.check_state(st) is None
    st[1].data[0, 1] += 0.1
    assert "constant along" in eq.check_state(st)
    assert eq.jacobian_sparsity(st).shape == (2 * st.data[0].size,) * 2


def test_flow_scene_agrees_and_refuses_thin_layers():
    """free-surface-flow: both verdicts agree (Richardson error ≥ true error) at a
    coarse setting; a layer below h_s is refused before any work."""
    from pde_granular.scenes import RunContext, run_scene

    res = run_scene("free-surface-flow", {"nz": 8, "delta": 1.3, "h": 4.0}, RunContext())
    assert res["status"] == "agrees", res["checks"]
    assert res["start"] == "solid"
    assert abs(res["flux_over_mu"] - res["flux_over_mu_theory"]) <= res["error_estimate"]
    assert res["mass_drift"] < 1e-14
    with pytest.raises(ParameterError, match="h_s"):
        run_scene("free-surface-flow", {"delta": 0.8, "h": 3.0}, RunContext())


@pytest.mark.slow
def test_avalanche_scene_uphill_and_downhill():
    """Fig. 7's two cases with the full model: δ = 1.07 climbs uphill (rear-edge speed
    positive and above the refined run's error), δ = 1.02 goes downhill only; the
    refined run (dx/2, 2nz) gives the same kinds."""
    from pde_granular.scenes import RunContext, run_scene

    up = run_scene("free-surface-avalanche-1d", {}, RunContext(), quick=True)
    assert up["kind"] == up["kind_refined"] == "uphill"
    assert up["uphill_front_speed"] > 3 * up["error_estimate"]
    down = run_scene("free-surface-avalanche-1d", {"delta": 1.02}, RunContext(), quick=True)
    assert down["kind"] == down["kind_refined"] == "downhill"
    # the downhill front speed has no grid limit (notes/free-surface-chute.md): no
    # number is promised for it
    assert up["error_status"] == "estimated"
    assert down["error_status"] == "undetermined" and "grid limit" in down["error_reason"]
    assert down["error_estimate"] is None or math.isnan(down["error_estimate"])  # no number


@pytest.mark.slow
def test_transition_line_scene_between_h_s_and_h_c():
    """The full-model triangular/uphill boundary lies above the α → 0 line (Eq. int6) and
    h_s, and below h_c where h_c is finite (Fig. stab)."""
    from pde_granular.scenes import RunContext, run_scene

    res = run_scene("free-surface-transition-line", {}, RunContext(), quick=True)
    for d, h, iv, hs, hc in zip(
        res["delta"], res["h_full"], res["h_infinite_viscosity"], res["h_s"], res["h_c"]
    ):
        assert hs < iv < h, d
        assert hc is None or h < hc, d


def test_projection_follows_the_single_mode_amplitude_near_onset():
    """Near onset (δ = 1.9, h = 1.05 h_c, where Eq. A1's expansion holds: (2−δ)A² ~ A³)
    the projection A = 2∫(1−ρ) sin(πξ/2) dξ of a uniform layer evolves as the A–h
    amplitude dA/dt = λA + 8(2−δ)/(3π) A² − ¾A³ (SciPy), from growth to saturation."""
    from scipy.integrate import solve_ivp

    from pde_granular.closures import growth_rate, quadratic_coefficient

    d = 1.9
    h = 1.05 * math.pi / (2 * math.sqrt(d - 1))
    eq = FreeSurfaceChutePDE(delta0=d, beta=0.25, mu=0.4, h_min=h / 2, h_max=2 * h)
    grid = eq.make_grid(L=1.0, nx=1, nz=32, periodic=True)
    st = eq.initial_state(grid, "solid", h0=h, amplitude=0.01)
    lam, c = float(growth_rate(h, d)), float(quadratic_coefficient(d))
    _, snaps, _ = eq.run_fused(st, 130.0, chunks=13)
    a0 = float(eq.mode_amplitude(st)[0])
    ts = [t for t, _ in snaps]
    ode = solve_ivp(
        lambda t, A: lam * A + c * A * A - 0.75 * A**3, (0, ts[-1]), [a0], t_eval=ts, rtol=1e-10
    )
    full = np.array([eq.mode_amplitude(s)[0] for _, s in snaps])
    assert full[-1] > 10 * a0  # it grew to saturation
    assert np.max(np.abs(full - ode.y[0])) < 0.01 * ode.y[0][-1]


@pytest.mark.parametrize("periodic", [False, True])
def test_convection_option_numpy_and_compiled_agree(periodic):
    """The optional convective term (Eq. op-eq1a): NumPy reference and kernel agree on a
    perturbed wavy layer; on a uniform layer it vanishes (V R_x = 0, Q_x = 0), so the
    stationary flows are those without it."""
    eq = FreeSurfaceChutePDE(
        delta0=1.2, beta=0.25, mu=0.4, J_in=0.01, outlet="free", convection=True
    )
    grid = eq.make_grid(L=50.0, nx=25, nz=8, periodic=periodic)
    st = _perturbed(eq, grid)
    a = eq.evolution_rate(st)
    rR, rH = eq.rate_arrays(*eq.columns(st), grid)
    assert np.max(np.abs(a[0].data - rR)) < 1e-12
    plain = FreeSurfaceChutePDE(delta0=1.2, beta=0.25, mu=0.4, J_in=0.01, outlet="free")
    assert np.max(np.abs(plain.evolution_rate(st)[0].data - rR)) > 1e-3  # it does something
    flat = eq.initial_state(eq.make_grid(L=4.0, nx=4, nz=8, periodic=True), "fluid", h0=5.0)
    np.testing.assert_array_equal(eq.evolution_rate(flat).data, plain.evolution_rate(flat).data)
    fin, _, _ = eq.run_fused(flat, 5.0)  # the fused step with convection runs
    assert np.all(np.isfinite(fin.data))


def test_convection_projects_on_the_single_mode_term():
    """For 1 − ρ = A(x) sin(πξ/2) with small, slowly varying A on a flat layer, the
    projection of the convective rate on the mode is −ᾱ h² A ∂x A of Eq. (A1), ᾱ =
    μ(3π²−16)/(3π³) (closures.alpha_bar_from_mu; it needs both v_x ρ_x and v_z ρ_z):
    first-order convergence (upwind) to it."""
    from pde_granular.closures import alpha_bar_from_mu

    mu, h, L = 0.4, 3.0, 200.0
    errs = []
    for nx, nz in ((400, 32), (800, 64)):
        kw = dict(delta0=1.0, beta=0.0, mu=mu)
        conv = FreeSurfaceChutePDE(**kw, convection=True)
        grid = conv.make_grid(L=L, nx=nx, nz=nz, periodic=True)
        x, xi = grid.cell_coords[..., 0], grid.cell_coords[..., 1]
        A = 0.01 * (1 + 0.5 * np.sin(2 * np.pi * x / L))
        R, H = 1 - A * np.sin(np.pi * xi / 2), np.full(nx, h)
        d = conv.rate_arrays(R, H, grid)[0] - FreeSurfaceChutePDE(**kw).rate_arrays(R, H, grid)[0]
        A_t = -2 * np.sum(d * np.sin(np.pi * xi / 2), axis=1) / nz
        A_x = 0.01 * 0.5 * (2 * np.pi / L) * np.cos(2 * np.pi * x[:, 0] / L)
        pred = -float(alpha_bar_from_mu(mu)) * h * h * A[:, 0] * A_x
        errs.append(np.max(np.abs(A_t - pred)) / np.max(np.abs(pred)))
    assert errs[1] < 0.015 and 1.7 < errs[0] / errs[1] < 2.3, errs


# -- decomposition over x (py-pde's ghost-cell setter, explicit_mpi) and the 3D grid --------


@pytest.mark.parametrize("periodic,outlet", [(False, "closed"), (False, "free"), (True, "closed")])
def test_split_domain_with_seam_ghosts_equals_the_whole(periodic, outlet):
    """What explicit_mpi does over x, without MPI: two subdomains whose ghost columns are
    the neighbour's end columns (a seam: no J_in, no closed outlet there) give the rate of
    the whole chute to round-off, and the seam flux is the same on both sides (mass)."""
    from pde_granular.numerics.free_surface_kernels import OUTLETS_SEAM, padded_layer_rate

    eq = FreeSurfaceChutePDE(delta0=1.2, beta=0.25, mu=0.4, J_in=0.05, outlet=outlet)
    grid = eq.make_grid(L=50.0, nx=24, nz=8, periodic=periodic)
    st = _perturbed(eq, grid)
    R, H = eq.columns(st)
    whole = eq.evolution_rate(st)
    m = 10  # uneven split
    _, lk, lv, hk, hv = eq._codes(grid)
    parts = []
    for lo, hi in ((0, m), (m, 24)):
        idx = np.arange(lo - 1, hi + 1)
        first, last = lo == 0, hi == 24
        if periodic:
            idx %= 24
        else:
            idx = np.clip(idx, 0, 23)
        inlet = 1 if (first and not periodic) else 0
        out_code = {"closed": 0, "free": 1}[outlet] if (last and not periodic) else OUTLETS_SEAM
        rR, rH = np.empty((hi - lo, 8)), np.empty(hi - lo)
        padded_layer_rate(
            np.ascontiguousarray(R[idx]), np.ascontiguousarray(H[idx]), grid.discretization[0],
            lk, lv, hk, hv, 1.2, 0.25, 0.4, 0.05, inlet, out_code, 0, 1, rR, rH,
        )  # fmt: skip
        parts.append((rR, rH))
    rR = np.concatenate([p[0] for p in parts])
    rH = np.concatenate([p[1] for p in parts])
    assert np.max(np.abs(rR - whole[0].data)) < 1e-12
    assert np.max(np.abs(rH - whole[1].data[:, 0])) < 1e-12


def _state3(eq, grid, seed=3):
    st = eq.initial_state(grid, "static", h0=5.0, bump=0.6, bump_width=4.0)
    x, y = grid.cell_coords[..., 0], grid.cell_coords[..., 1]
    L, W = (b[1] for b in grid.axes_bounds[:2])
    st[1].data[:] = 5 + 0.5 * np.sin(2 * np.pi * x[..., :1] / L) * (
        1 + 0.4 * np.cos(2 * np.pi * y[..., :1] / W)
    )
    rng = np.random.default_rng(seed)
    st[0].data[:] = np.clip(st[0].data - 0.2 * rng.random(grid.shape), 0, 1)
    return st


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize(
    "periodic,periodic_y,outlet",
    [(False, True, "free"), (True, True, "closed"), (False, False, "closed")],
)
def test_3d_numpy_and_compiled_rates_agree(periodic, periodic_y, outlet, scheme):
    """(x, y, ξ): the NumPy reference (py-pde ghost cells) and the compiled kernel agree
    to round-off on a layer wavy in x and y, perturbed, with influx (both schemes)."""
    eq = FreeSurfaceChutePDE(delta0=1.1, beta=0.25, mu=0.4, J_in=0.02, outlet=outlet, scheme=scheme)
    grid = eq.make_grid(L=40.0, nx=14, nz=6, W=20.0, ny=6, periodic=periodic, periodic_y=periodic_y)
    st = _state3(eq, grid)
    a = eq.evolution_rate(st)
    rR, rH = eq.rate_arrays(*eq.columns(st), grid)
    assert np.max(np.abs(a[0].data - rR)) < 1e-12
    assert np.max(np.abs(a[1].data - rH[..., None])) < 1e-12


@pytest.mark.parametrize("periodic", [False, True])
def test_3d_on_a_y_uniform_state_equals_the_2d_model(periodic):
    """A y-uniform (x, y, ξ) state evolves as the (x, ξ) model: rates (NumPy and
    compiled) and a short fused run with an avalanche, to round-off."""
    eq = FreeSurfaceChutePDE(delta0=1.07, beta=0.25, mu=0.4, J_in=0.01, outlet="free")
    g2 = eq.make_grid(L=40.0, nx=20, nz=6, periodic=periodic)
    g3 = eq.make_grid(L=40.0, nx=20, nz=6, W=8.0, ny=3, periodic=periodic)
    s2 = _perturbed(eq, g2)
    s3 = eq.initial_state(g3, h0=5.0)
    for k in range(2):
        s3[k].data[:] = s2[k].data[:, None, :]
    r2 = eq.evolution_rate(s2).data[:, :, None, :]
    assert np.max(np.abs(eq.evolution_rate(s3).data - r2)) < 1e-12
    rR, rH = eq.rate_arrays(*eq.columns(s3), g3)
    assert np.max(np.abs(rR - r2[0])) < 1e-12
    f2, _, _ = eq.run_fused(s2, 1.0, dt=0.005)
    f3, _, _ = eq.run_fused(s3, 1.0, dt=0.005)
    assert np.max(np.abs(f3.data - f2.data[:, :, None, :])) < 1e-12
    assert np.max(np.abs(f2[1].data - 5.0)) > 1e-4  # the layer moved


def _mapped_laplacian_error_3d(n, nz):
    """Max error of the 3D mapped Laplacian against ∇²ρ in (x, y, ζ) computed
    symbolically for ρ = 1 − A(x, y) sin(πζ/2h(x, y)) on a fixed layer wavy in x and y."""
    x, y, z = sp.symbols("x y z")
    L, W = 40.0, 20.0
    h = 5 + 0.8 * sp.sin(2 * sp.pi * x / L) + 0.6 * sp.cos(2 * sp.pi * y / W)
    A = 0.3 + 0.2 * sp.cos(2 * sp.pi * x / L) * sp.sin(2 * sp.pi * y / W)
    rho = 1 - A * sp.sin(sp.pi * z / (2 * h))
    lap = sp.lambdify((x, y, z), sum(sp.diff(rho, v, 2) for v in (x, y, z)), "numpy")
    f_rho = sp.lambdify((x, y, z), rho, "numpy")
    f_h = sp.lambdify((x, y), h, "numpy")
    eq = FreeSurfaceChutePDE(delta0=0.0, beta=0.0, mu=1e-300)
    grid = eq.make_grid(L=L, nx=n, nz=nz, W=W, ny=n // 2, periodic=True)
    X, Y, XI = (grid.cell_coords[..., k] for k in range(3))
    H = f_h(X[..., 0], Y[..., 0])
    Z = XI * H[..., None]
    R = f_rho(X, Y, Z)
    rR, _ = eq.rate_arrays(R, H, grid)
    return float(np.max(np.abs(rR - R * (1 - R) * R - lap(X, Y, Z))))


def test_3d_mapped_laplacian_converges_to_the_untransformed_operator():
    """The metric terms in x and y: second-order convergence to the symbolic ∇²ρ."""
    e1 = _mapped_laplacian_error_3d(16, 8)
    e2 = _mapped_laplacian_error_3d(32, 16)
    order = math.log2(e1 / e2)
    assert 1.8 < order < 2.3, (e1, e2)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_3d_mass_closed_chute(scheme):
    """Σ h dx dy is conserved to round-off in a closed 3D chute during an avalanche (Eq.
    mass with the x flux only), and with J_in it grows by exactly J_in·W·t."""
    for J_in in (0.0, 0.2):
        eq = FreeSurfaceChutePDE(
            delta0=1.2, beta=0.25, mu=0.4, J_in=J_in, h_max=50.0, scheme=scheme
        )
        grid = eq.make_grid(L=30.0, nx=30, nz=6, W=10.0, ny=5)
        st = eq.initial_state(grid, "static", h0=5.0, bump=0.8, bump_width=3.0)
        m0 = eq.mass(st)
        fin, _, _ = eq.run_fused(st, 5.0, chunks=2)
        assert np.max(np.abs(fin[1].data - 5.0)) > 1e-3
        assert abs(eq.mass(fin) - m0 - J_in * 10.0 * 5.0) <= 1e-12 * m0


@pytest.mark.slow  # py-pde compiles its wrapper and the ghost-cell setters (~20–40 s)
def test_make_evolution_rate_3d_and_solver_through_py_pde_backend():
    """make_evolution_rate (ghost cells from py-pde's setter) equals the NumPy rate in
    2D and 3D; py-pde's Euler solver equals run_fused."""
    eq = FreeSurfaceChutePDE(delta0=1.1, beta=0.25, mu=0.4, J_in=0.02, outlet="free")
    grid = eq.make_grid(L=40.0, nx=14, nz=6, W=20.0, ny=6)
    st = _state3(eq, grid)
    b = eq.make_pde_rhs(st, backend="numba")(st.data, 0.0)
    assert np.max(np.abs(eq.evolution_rate(st).data - b)) < 1e-12
    sol = eq.solve(st, t_range=0.1, dt=0.005, solver="euler", backend="numba", tracker=None)
    ref, _, _ = eq.run_fused(st, 0.1, dt=0.005)
    assert np.max(np.abs(sol.data - ref.data)) < 1e-12


def test_avalanche_3d_scene_kinds_on_a_small_chute():
    """free-surface-avalanche-3d on a small chute: point A of Fig. stab (δ = 1.2, h0 = 3)
    gives a triangular avalanche (rear edge moving downhill), point B (δ = 1.07, h0 =
    5.5) an uphill one, in the full model and the A–h run alike; one resolution: the
    errors are undetermined with a reason; bad input refused before any work."""
    from pde_granular.scenes import RunContext, run_scene

    small = {"Lx": 80.0, "Ly": 40.0, "dx": 2.0, "nz": 4, "t_end": 25.0, "refine": 0}
    small.update(up_Lx=80.0, up_Ly=40.0, up_t_end=25.0)
    res = run_scene("free-surface-avalanche-3d", small, RunContext())
    assert res["triangular"]["kind"] == res["triangular"]["kind_A_h"] == "triangular"
    assert res["uphill"]["kind"] == res["uphill"]["kind_A_h"] == "uphill"
    assert res["uphill"]["uphill_front_speed"] > 0.1
    assert res["triangular"]["uphill_front_speed"] < 0
    assert res["uphill"]["opening_angle_reason"].startswith("not defined (uphill)")
    assert res["error_status"] == "undetermined" and "one resolution" in res["error_reason"]
    for kind in ("triangular", "uphill"):  # the speeds are measured inside the window
        assert 0 < res[kind]["measurement_window_end"] <= 25.0
    with pytest.raises(ParameterError, match="bump_width"):
        run_scene("free-surface-avalanche-3d", {"Ly": 20.0, "bump_width": 6.0}, RunContext())


@pytest.mark.parametrize("ndim", [2, 3])
def test_second_order_fused_step_is_heun_of_the_numpy_rate(ndim):
    """scheme="second-order": the fused compiled step (run_fused) equals SSP-RK2 (Heun)
    written here with the NumPy evolution_rate (MUSCL faces), step for step."""
    eq = FreeSurfaceChutePDE(
        delta0=1.2, beta=0.25, mu=0.4, J_in=0.02, outlet="free", scheme="second-order"
    )
    if ndim == 2:
        grid = eq.make_grid(L=50.0, nx=25, nz=8)
        st = _perturbed(eq, grid)
    else:
        grid = eq.make_grid(L=40.0, nx=14, nz=6, W=20.0, ny=6)
        st = _state3(eq, grid)
    dt = 0.5 * eq.stable_dt(grid, st)
    n = 6
    fin, _, used = eq.run_fused(st, n * dt, dt=dt)
    assert used == pytest.approx(dt, rel=1e-12)
    work = st.copy()

    def rate(data):
        work.data[:] = data
        return eq.evolution_rate(work).data

    u = st.data.copy()
    for _ in range(n):
        u1 = u + dt * rate(u)
        u = 0.5 * (u + u1 + dt * rate(u1))
    assert np.max(np.abs(u - st.data)) > 1e-4  # the layer moved
    assert np.max(np.abs(fin.data - u)) < 1e-12


def test_muscl_h_flux_is_second_order_on_a_smooth_layer():
    """−∂x J on a smooth periodic layer h = 5 + 0.5 sin(2πx/L) with ρ(ξ) the same in
    every column, so that J = μ I h³ exactly (I the column integral): the h rate against
    −3μ I h² h_x converges with order ≈ 1 (donor cell) and ≈ 2 (MUSCL, L1 norm)."""
    L = 40.0
    orders = {}
    for scheme in SCHEMES:
        errs = []
        for nx in (40, 80, 160):
            eq = FreeSurfaceChutePDE(delta0=1.2, beta=0.25, mu=0.4, scheme=scheme)
            grid = eq.make_grid(L=L, nx=nx, nz=8, periodic=True)
            st = eq.initial_state(grid, "solid", h0=5.0, amplitude=0.3)
            x = grid.axes_coords[0]
            h = 5 + 0.5 * np.sin(2 * np.pi * x / L)
            st[1].data[:] = h[:, None]
            R, H = eq.columns(st)
            I = float(np.mean((1 - R[0]) * (1 - grid.axes_coords[1]) ** 2))
            hx = 0.5 * 2 * np.pi / L * np.cos(2 * np.pi * x / L)
            exact = -3 * eq.mu * I * h**2 * hx
            _, rH = eq.rate_arrays(R, H, grid)
            errs.append(float(np.mean(np.abs(rH - exact))))
        orders[scheme] = math.log2(errs[1] / errs[2])
    assert 0.8 < orders["central-donor-cell"] < 1.2, orders
    assert 1.8 < orders["second-order"] < 2.3, orders


def test_work_precision_scene_has_both_h_flux_schemes():
    """work-precision-free-surface: actual runs of both h-flux schemes on the travelling
    h wave; against the finest run the MUSCL + SSP-RK2 points converge faster (observed
    order > 1.4 vs < 1.2 for the donor cell) and are more accurate at equal nx."""
    from pde_granular.scenes import RunContext, run_scene

    res = run_scene(
        "work-precision-free-surface", {"nzs": [8], "wave_nxs": [15, 30, 60]}, RunContext()
    )
    wave = {}
    for r in res["work_precision"]:
        assert r["wall_s"] > 0 and r["error"] > 0 and r["reference"]
        if "wave" in r["quantity"]:
            wave.setdefault(r["scheme"], []).append(r["error"])
    assert set(wave) == set(SCHEMES)
    dc, so = wave["central-donor-cell"], wave["second-order"]
    assert all(b < a for a, b in zip(dc, so))
    assert math.log2(so[1] / so[2]) > 1.4 and math.log2(dc[1] / dc[2]) < 1.2
