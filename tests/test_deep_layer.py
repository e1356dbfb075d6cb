"""DeepLayerPDE: Eqs. (z0) and (delta), the sub-cycled Euler solver, scene keys."""

import math

import numpy as np
import pytest
from pde import CartesianGrid, FieldCollection, ScalarField

from pde_granular import DeepLayerPDE, ParameterError
from pde_granular.closures import source_F
from pde_granular.pdes.deep_layer import positivity_dt


def _state(eq, n=64, L=64.0, seed=1):
    rng = np.random.default_rng(seed)
    grid = eq.make_grid(L=L, dx=L / n)
    x = grid.axes_coords[0]
    z0 = 4 * np.exp(-(((x - L / 2) / 6) ** 2)) + rng.uniform(0, 1e-3, x.size)
    z0[::7] = 0.0  # exact zeros (F/z0 limit)
    d = 0.75 + 0.2 * np.sin(2 * np.pi * x / L)
    return FieldCollection([ScalarField(grid, z0), ScalarField(grid, d)])


@pytest.mark.parametrize("convection", ["G1", "definition", "none"])
@pytest.mark.parametrize("bc", ["neumann", "periodic"])
def test_rhs_numpy_matches_numba(convection, bc):
    eq = DeepLayerPDE(convection=convection, bc=bc)
    st = _state(eq)
    eq.check_rhs_consistency(eq.make_pde_rhs(st, backend="numba"), st)


def test_delta_equation_conserves_integral_closed_ends():
    # flux form: with ∂x z0 = 0 = ∂x J at both ends, Σ δ dx is constant (round-off only)
    eq = DeepLayerPDE()
    st = _state(eq, n=128, L=128.0)
    before = st[1].integral
    final = eq.solve(
        st, t_range=20.0, dt=0.05, solver="deep-layer-euler", backend="numba", tracker=None
    )
    assert abs(final[1].integral - before) < 1e-11 * abs(before)


def test_quiescent_decay_keeps_relative_accuracy_at_1e20():
    # uniform z0 = 1e-20, δ uniform: ∂x² f = 0, so δ stays and z0' = F(z0, δ) = (δ−1) z0 to
    # relative 1e-20; exact z0(t) = 1e-20 e^{(δ−1)t}. The exponential-Euler reaction step
    # is exact for this: measured relative error ~1e-15 (plain Euler at dt = 0.1 would be
    # off by 25 %).
    eq = DeepLayerPDE(bc="periodic")
    grid = eq.make_grid(L=32.0, dx=1.0)
    st = FieldCollection([ScalarField(grid, 1e-20), ScalarField(grid, 0.5)])
    final = eq.solve(
        st, t_range=20.0, dt=0.1, solver="deep-layer-euler", backend="numba", tracker=None
    )
    exact = 1e-20 * math.exp(-0.5 * 20.0)
    assert np.all(final[0].data > 0)
    assert np.max(np.abs(final[0].data / exact - 1)) < 1e-12


def test_quiescent_mode_decay_converges_first_order():
    # z0 = ε(1 + ½ cos kx), ε = 1e-20: linear problem; the cos mode decays at
    # (δ − 1 − k_d²) with the discrete k_d² = (2 − 2 cos k dx)/dx². Error ∝ dt (the
    # mean mode is exact, see above).
    eq = DeepLayerPDE(bc="periodic")
    grid = eq.make_grid(L=32.0, dx=1.0)
    x = grid.axes_coords[0]
    k = 2 * math.pi / 32.0
    z0 = 1e-20 * (1 + 0.5 * np.cos(k * x))
    st = FieldCollection([ScalarField(grid, z0), ScalarField(grid, 0.5)])
    kd2 = 2 - 2 * math.cos(k)
    T = 20.0
    errs = []
    for dt in (0.1, 0.05):  # both below the sub-step bound (≈0.108 here)
        f = eq.solve(
            st, t_range=T, dt=dt, solver="deep-layer-euler", backend="numba", tracker=None
        )[0].data
        amp = 2 * np.mean(f * np.cos(k * x))
        exact = 0.5e-20 * math.exp((0.5 - 1 - kd2) * T)
        errs.append(abs(amp / exact - 1))
    # leading error of the split step: T·dt·k_d²·|δ−1| = 20·0.1·0.0384·0.5 ≈ 0.038
    assert errs[0] < 1.2 * T * 0.1 * kd2 * 0.5
    assert 1.7 < errs[0] / errs[1] < 2.3


def test_positivity_without_clipping_in_a_hard_case():
    # steep z0 step next to z0 = 0 and δ = −1 (strong decay, F/z0 ≈ −2): the sub-steps
    # keep every update weight non-negative, so nothing is ever clipped
    eq = DeepLayerPDE()
    grid = eq.make_grid(L=40.0, dx=0.25)
    x = grid.axes_coords[0]
    z0 = np.where(np.abs(x - 20) < 3, 8.0, 0.0)
    st = FieldCollection([ScalarField(grid, z0), ScalarField(grid, -1.0)])
    final, info = eq.solve(
        st,
        t_range=15.0,
        dt=0.2,
        solver="deep-layer-euler",
        backend="numba",
        tracker=None,
        ret_info=True,
    )
    assert np.all(final[0].data >= 0)
    assert info["solver"]["post_step_data"][0] == 0.0
    assert final[0].data.max() < 1e-3  # decayed


def test_plain_euler_too_large_dt_rejected_and_bound_formula():
    eq = DeepLayerPDE(z0_bound=8.0)
    grid = eq.make_grid(L=40.0, dx=0.5)
    bound = eq.stable_dt(grid)
    assert bound == pytest.approx(positivity_dt(0.5, 0.2, 3.15, 8.0, dirichlet=False))
    # the δ bound dx²/(2 c f'(z0_max)) is the binding one here
    c = 0.2 * 3.15 / 3
    assert bound == pytest.approx(0.25 / (2 * c * (3 * 64 + 2 * math.pi**2)))
    eq.check_dt(0.9 * bound, grid)
    with pytest.raises(ParameterError, match="dt"):
        eq.check_dt(1.1 * bound, grid)


def test_source_matches_closure_in_uniform_state():
    # no gradients: z0_t = F(z0, δ) exactly, δ_t = 0
    eq = DeepLayerPDE(bc="periodic")
    grid = CartesianGrid([[0, 10]], 10, periodic=True)
    st = FieldCollection([ScalarField(grid, 2.5), ScalarField(grid, 0.8)])
    r = eq.evolution_rate(st)
    assert np.allclose(r[0].data, float(source_F(2.5, 0.8)), rtol=1e-14)
    assert np.allclose(r[1].data, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        (dict(mu=0.0), "mu"),
        (dict(mu=-1.0), "mu"),
        (dict(beta=0.0), "beta"),
        (dict(beta=float("nan")), "beta"),
        (dict(convection="tanh"), "convection"),
        (dict(bc="robin"), "bc"),
        (dict(bc={"curvature": 1.0}), "bc"),
        (dict(splitting="euler"), "splitting"),
        (dict(z0_bound=0.0), "z0_bound"),
    ],
)
def test_bad_parameters(kwargs, name):
    with pytest.raises(ParameterError, match=name):
        DeepLayerPDE(**kwargs)


def test_check_state_flags_negative_depth():
    eq = DeepLayerPDE()
    st = _state(eq)
    assert eq.check_state(st) is None
    st[0].data[3] = -1e-30
    assert "negative" in eq.check_state(st)


def test_deep_avalanche_scene_keys(tmp_path):
    from pde_granular.scenes import RunContext, run_scene

    res = run_scene(
        "deep-avalanche",
        {"L": 500.0, "bump_x": 240.0, "t_end": 15.0},
        RunContext(outdir=tmp_path, quiet=True),
        quick=True,
    )
    for key in (
        "uphill_front_speed",
        "downhill_front_speed",
        "wake_delta",
        "error_estimate",
        "wall_time_s",
        "wake_delta_series",
        "wake_delta_limit",
        "checks",
        "status",
    ):
        assert key in res
    # both fronts move away from the perturbation; the wake slope is reduced below δ0
    assert res["uphill_front_speed"] > 0 and res["downhill_front_speed"] > 0
    assert 0.5 < res["wake_delta"] < 0.75
    # at t = 15 the wake slope is still rising toward its overshoot: no limit yet
    (rec,) = res["checks"]
    assert rec["status"] == "undetermined" and "overshoot" in rec["reason"]
    assert (tmp_path / "deep_aval.png").exists()
    with pytest.raises(ParameterError, match="bump_x"):
        run_scene("deep-avalanche", {"bump_x": -5.0}, RunContext(quiet=True), quick=True)


def test_wake_trend_extrapolates_a_geometric_tail():
    from pde_granular.scenes.deep_layer import wake_trend

    t = np.arange(0.0, 90.0, 0.5)
    # δ_w = 0.58 + 0.1 e^{−t/10}: Aitken is exact for a geometric sequence
    lim, err, slope, why = wake_trend(t, 0.58 + 0.1 * np.exp(-t / 10), 9.0)
    assert why == "" and lim == pytest.approx(0.58, abs=1e-12) and err < 1e-4
    # a slower, non-geometric approach (power law): the error bounds the true distance
    d = 0.58 + 0.5 / (1 + t) ** 1.5
    lim, err, slope, why = wake_trend(t, d, 9.0)
    assert why == "" and abs(lim - 0.58) <= err
    # a plateau with small fluctuations: its last value, error the fluctuations
    rng = np.random.default_rng(0)
    d = 0.583 + 2e-4 * rng.standard_normal(t.size)
    lim, err, slope, why = wake_trend(t, d, 9.0)
    assert why == "" and abs(lim - 0.583) <= err < 5e-3
    # still changing by more than PLATEAU_TOL and not geometric: NaN and the reason
    lim, err, slope, why = wake_trend(t, 0.5 + 0.004 * t * np.sin(t / 4) ** 2, 9.0)
    assert math.isnan(lim) and "not converging" in why


@pytest.mark.slow
def test_deep_avalanche_wake_settles_above_one_half():
    # the paper: the wake slope "approaches the equilibrium value 1/2". In this model it
    # settles on a plateau δ_w ≈ 0.58 where z0 grows uniformly at √2(δ_w − ½) (Eq. Fz): the
    # check disagrees with ½ and says why; the growth relation holds to 1 %
    from pde_granular.scenes import RunContext, run_scene

    res = run_scene("deep-avalanche", {}, RunContext(quiet=True), quick=True)
    (rec,) = res["checks"]
    assert rec["status"] == "disagrees" and "does not relax" in rec["explanation"]
    assert 0.55 < res["wake_delta_limit"] < 0.62
    assert res["wake_delta_limit_error"] < 0.02
    assert res["wake_depth_growth_rate"] == pytest.approx(res["wake_growth_rate_from_F"], rel=0.01)
    assert res["wake_delta_max"] > res["wake_delta_limit"] + 0.03  # the overshoot


def test_example_script_tiny(tmp_path):
    import runpy

    mod = runpy.run_path("scripts/examples/deep_layer.py")
    v_up, v_down = mod["main"](["--tiny", "--out", str(tmp_path)])
    assert v_up > 0 and v_down > 0
    assert (tmp_path / "deep_layer.png").exists() and (tmp_path / "deep_layer.h5").exists()


def test_front_ripple_measures_only_the_two_cell_mode():
    from pde_granular.scenes.deep_layer import front_ripple

    x = np.arange(0.0, 200.0, 0.5) + 0.25
    # a resolved plateau between two fronts, with a broad physical bump on it: no ripple
    z = 10.0 / (1 + np.exp(-(x - 50) / 2)) / (1 + np.exp((x - 150) / 2))
    z += 0.5 * np.exp(-(((x - 70) / 8) ** 2))
    up, down = front_ripple(x, z)
    assert up < 1e-3 and down < 1e-3
    # the same with a decaying checkerboard behind the uphill front (the grid-scale ripple
    # of an unresolved front): the measure is of the order of its total variation relative
    # to max z0 (less the part that rides on the rising edge without reversing it)
    behind = (x > 52) & (x < 80)
    wiggle = np.where(behind, 0.5 * (-1.0) ** np.arange(x.size) * np.exp(-(x - 52) / 5), 0.0)
    up2, down2 = front_ripple(x, z + wiggle)
    tv = np.abs(np.diff(wiggle[behind])).sum() / (z + wiggle).max()
    assert 0.5 * tv < up2 <= tv and down2 < 1e-3
    assert all(math.isnan(v) for v in front_ripple(x, np.zeros_like(x)))


@pytest.mark.slow
def test_front_ripple_vanishes_when_the_front_is_resolved():
    """The fronts of the deep avalanche are steeper than a cell at dx ≥ 0.5 and shed a
    two-cell ripple of z0 (and δ); it is a property of the grid, not of the model: it
    falls by ≥ 5× per halving of dx and is below 1 % of z0 once the front is resolved
    (t = 60, z0 ≈ 10: 0.74/0.96 at dx = 1, 0.09/0.16 at dx = 0.5)."""
    from pde_granular.scenes.deep_layer import front_ripple

    def ripple(dx, splitting="lie"):
        eq = DeepLayerPDE(mu=0.2, beta=3.15, splitting=splitting)
        grid = eq.make_grid(L=1000.0, dx=dx)
        st = eq.initial_state(
            grid,
            delta0=0.75,
            z0_background=1e-6,
            bump_amplitude=5.0,
            bump_x=480.0,
            bump_width=20.0,
        )
        f = eq.solve(st, t_range=60.0, dt=0.05, solver="deep-layer-euler", tracker=None)
        return np.array(front_ripple(grid.axes_coords[0], f[0].data))

    r1, r2 = ripple(1.0), ripple(0.5)
    assert np.all(r1 > 0.3)  # the ripple is there at the quick grid
    assert np.all(r2 < r1 / 4)
    r4 = ripple(0.25)
    assert np.all(r4 < 0.01), r4
