"""The travelling uphill front of the A–h model (SciPy BVP, pde_granular.theory.travelling_front)
against the time-dependent simulations of the same model and against the α → 0 closed
forms of the paper (Eq. hd / cond0). The measured numbers are in
notes/transition-line-fig8.md ("The existence limit of the uphill front").
"""

from __future__ import annotations

import numpy as np
import pytest

from pde_granular import ShallowChutePDE
from pde_granular.analysis.fronts import rear_edge_position
from pde_granular.errors import ParameterError
from pde_granular.scenes import chute_transition as sc
from pde_granular.theory.chute import transition_delta_single_mode, transition_thickness
from pde_granular.theory.travelling_front import (
    far_field,
    uphill_front,
    uphill_front_existence_limit,
)

FIG8 = dict(alpha=0.025, beta=3.15)


def _rear_edge_speed(delta, h0, dx, t1=250.0, t2=300.0):
    """Speed of the rear edge (A = 0.1, uphill; analysis.fronts.rear_edge_position) of a
    1D avalanche started by a front trigger, between t1 and t2 (L = 1000, the edge starts
    at x = 750)."""
    eq = ShallowChutePDE(**FIG8, delta0=delta)
    grid = ShallowChutePDE.make_grid(L=1000.0, N=int(round(1000.0 / dx)))
    x = grid.axes_coords[0]
    s = eq.initial_state(grid, h0=h0, front_amplitude=1.0, front_position=750.0)
    dt = min(0.01, 0.4 * dx * dx)
    r1 = eq.solve(s, t_range=t1, dt=dt, solver="euler", backend="numba", tracker=None)
    r2 = eq.solve(r1, t_range=t2 - t1, dt=dt, solver="euler", backend="numba", tracker=None)
    x1 = rear_edge_position(r1[0].data, x, 0.1)
    x2 = rear_edge_position(r2[0].data, x, 0.1)
    return (x1 - x2) / (t2 - t1)


def test_front_speed_is_the_limit_of_the_simulations():
    # δ=0.8, h0=6 (Fig. 8 parameters): simulated speeds 1.2042 (dx=0.5), 1.1762 (0.25),
    # 1.1637 (0.125) converge at first order (upwind fluxes) to the BVP speed 1.152; the
    # test asks that dx=0.25 is nearer than dx=0.5 and within 3 % (measured 2.1 %)
    f = uphill_front(**FIG8, delta0=0.8, h0=6.0)
    v_half, v_quarter = (_rear_edge_speed(0.8, 6.0, dx) for dx in (0.5, 0.25))
    assert abs(v_quarter - f.V) < 0.6 * abs(v_half - f.V)
    assert v_quarter == pytest.approx(f.V, rel=0.03)
    # the far field: the flux balance V(h∞ − h0) = −α h∞³ A∞ and a fluidized root there
    assert f.V * (f.h_inf - 6.0) == pytest.approx(-FIG8["alpha"] * f.h_inf**3 * f.A_inf, rel=1e-9)
    assert far_field(0.8, 6.0, FIG8["alpha"] / f.V)[2]


@pytest.mark.parametrize("delta", [0.8, 1.0])
def test_front_triggered_runs_climb_exactly_above_the_existence_limit(delta):
    # the fold of the branch of fronts is the thinnest layer a front can climb into; the
    # 1D runs started from a front (transition-line trigger='front') bisect to 5.4966
    # (δ=0.8) and 3.9454 (δ=1.0) at dx=0.25 against the BVP 5.4921 and 3.9602 (+0.08 %,
    # −0.37 %; dx=0.5: −0.22 %, −0.67 %): at ±1.5 % of the BVP value the runs must be
    # on the right side
    h_fold = uphill_front_existence_limit(**FIG8, delta0=delta)["value"]
    p = sc._resolve_transition(
        dict(sc._TL_DEFAULTS, preset="fig8", trigger="front", dx=0.25, dt=0.01)
    )
    assert sc._is_uphill(p, delta, 1.015 * h_fold)
    assert not sc._is_uphill(p, delta, 0.985 * h_fold)


def test_existence_limit_tends_to_the_single_mode_line_as_alpha_to_0():
    # App. C: the gap closes as √α, so h_fold − h_hd ∝ √α. Measured at δ=1.0, β=0.25:
    # h_fold − h_hd = 0.3163, 0.1515, 0.0740 for α = 1e-3, 2.5e-4, 6.25e-5 (ratios 2.09,
    # 2.05 for √4 = 2); the √α (Richardson) extrapolation of the last two is h_hd − 0.0035.
    # (At β=3.15 the approach is not monotone: +0.051, −0.0002, −0.020 — notes.)
    h_hd = transition_thickness(1.0, "single-mode")
    d = [
        uphill_front_existence_limit(a, 0.25, delta0=1.0)["value"] - h_hd for a in (2.5e-4, 6.25e-5)
    ]
    assert d[0] > d[1] > 0
    assert d[0] / d[1] == pytest.approx(2.0, rel=0.1)
    assert 2 * d[1] - d[0] == pytest.approx(0.0, abs=0.1 * d[1])


def test_fixed_thickness_gives_the_velocity_gap_of_fig9():
    # Fig. 9 (h0=5.5, α=0.05, β=0.25): the fold in δ0 at fixed h0 is the velocity gap;
    # the paper reads V0 ≈ 0.35, the BVP gives 0.3558 at δ_thr = 1.05632, just above
    # δ*(h0) of Eq. (cond0) = α → 0
    r = uphill_front_existence_limit(0.05, 0.25, h0=5.5, seed=1.09)  # the default seeds: 4× slower
    assert r["unknown"] == "delta0"
    assert r["V0"] == pytest.approx(0.35, abs=0.02)
    assert r["value"] > transition_delta_single_mode(5.5)
    assert r["value_error"] < 1e-4


def test_bad_inputs():
    with pytest.raises(ParameterError, match="delta0"):
        uphill_front_existence_limit(0.025, 3.15, delta0=0.4)
    with pytest.raises(ParameterError, match="exactly one"):
        uphill_front_existence_limit(0.025, 3.15, delta0=0.8, h0=5.0)
    with pytest.raises(ParameterError, match="alpha"):
        uphill_front_existence_limit(-0.1, 3.15, delta0=0.8)
    with pytest.raises(ParameterError, match="seed"):
        uphill_front_existence_limit(0.025, 3.15, delta0=0.8, seed=2.0)  # below the line
    assert uphill_front(0.025, 3.15, 0.8, 3.0) is None  # far below the line: no front
    with pytest.raises(ParameterError, match="X"):
        uphill_front(0.025, 3.15, 0.8, 6.0, X=5.0)
    with pytest.raises(ParameterError, match="h0"):
        uphill_front(0.025, 3.15, 0.8, -1.0)
    with pytest.raises(ParameterError, match="trigger"):
        sc._resolve_transition(dict(sc._TL_DEFAULTS, trigger="kick"))


def test_h_behind_solves_the_flux_balance():
    # h(A) of Eq. (front2), h − h0 + q h³ A = 0: the Newton iteration stops once converged
    # (a fixed 60 steps were 80 % of a BVP's time); the root must satisfy the balance to
    # round-off and equal 60 full Newton steps
    from pde_granular.theory.travelling_front import h_behind

    A = np.linspace(0.0, 2.5, 101)
    for h0, q in ((5.5, 0.05 / 0.35), (3.0, 0.025 / 1.2), (9.5, 0.1 / 0.6)):
        h = h_behind(A, h0, q)
        assert np.abs(h - h0 + q * h**3 * A).max() < 1e-12 * h0
        ref = np.full_like(A, h0)
        for _ in range(60):
            ref = ref - (ref - h0 + q * ref**3 * A) / (1.0 + 3.0 * q * ref**2 * A)
        np.testing.assert_allclose(h, ref, rtol=1e-14)


def test_fold_speed_has_its_own_error():
    # the fold of Fig. 9 (h0=5.5): V0 and its numerical error (refinement ⊕ 2× domain);
    # two different seeds of the branch give the same fold within those errors
    a = uphill_front_existence_limit(0.05, 0.25, h0=5.5, seed=1.07)
    b = uphill_front_existence_limit(0.05, 0.25, h0=5.5, seed=1.1)
    assert 0 < a["V0_error"] < 1e-3 and 0 < a["value_error"] < 1e-5
    assert abs(a["V0"] - b["V0"]) <= a["V0_error"] + b["V0_error"]
    assert abs(a["value"] - b["value"]) <= a["value_error"] + b["value_error"]
