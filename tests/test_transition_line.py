"""The triangular/uphill transition line (scene `transition-line`, Fig. 8 and Fig. stab).

References: the existence limit of the uphill front (travelling-wave BVP,
theory.travelling_front; the sharp line of the continuum model) and the α → 0 line
(Eq. int6, 3.398 at δ=1; the paper's lower bound). Measured (notes/shallow-chute.md):
β=0.25, α=0.05, δ=1.05, bump, runs decided by deceleration: 5.541, 5.573, 5.589 at
dx = 1, 0.5, 0.25 → 5.605 against the BVP 5.608; β=3.15, α=0.025, δ=1.0, front trigger:
3.916, 3.940, 3.951 → 3.963 against 3.960.
"""

import math

import pytest

from pde_granular.errors import ParameterError
from pde_granular.scenes import chute_transition as sc
from pde_granular.scenes import get_scene, run_scene
from pde_granular.scenes.registry import RunContext
from pde_granular.theory.chute import transition_thickness

COARSE = dict(L=700.0, x0=525.0, dx=1.0, dt=0.02, t_end=250.0)  # decide='fixed' runs


def _params(**over):
    p = get_scene("transition-line").resolve(dict(preset="fig8", workers=1, **over))
    return sc._resolve_transition(p)


def _run(h0, delta=1.0, **over):
    p = _params(**dict(COARSE, t_end=400.0))
    kw = sc._front_kwargs(p, delta=delta, h0=h0)
    kw.update(dict(dict(v_min=p["v_min"], t_end=COARSE["t_end"]), **over))
    return sc._rear_edge_run(kw)


def test_classification_either_side_of_the_line():
    # at the α→0 line (a lower bound of the finite-α line) the perturbation dies out ...
    h_iv = transition_thickness(1.0, "infinite-viscosity")
    below = _run(h_iv)
    assert below["kind"] == "none"
    # ... 15 % above the measured line (3.97) the rear edge climbs at a speed beyond the
    # velocity gap cutoff (measured 0.81 at h0=4.11; the gap makes it jump from <= 0)
    above = _run(4.6)
    assert above["kind"] == "uphill"
    assert above["rear_speed"] > 0.5
    # a fast uphill front reaches the top of the chute: still 'uphill' (the old version
    # fitted the track after it had left and called it 'downhill')
    fast = _run(10.0, t_end=500.0)
    assert fast["kind"] == "uphill" and fast["outcome"] == "top"


def test_weak_perturbation_does_not_start_an_avalanche():
    # at δ=0.8 the line is at 5.73 with the Fig. 8 perturbation (2, 40) but at 6.27 with
    # the old one (amplitude 1, width 5; dx=0.5): at h0=6.0 only the former climbs
    # (at dx=1 the old one gives 5.85 ± 0.07: its failure to nucleate is resolution
    # dependent, one more reason not to use it)
    fine = dict(dx=0.5, dt=0.01)
    assert _run(6.0, delta=0.8, **fine)["kind"] == "uphill"
    assert _run(6.0, delta=0.8, bump=1.0, width=5.0, **fine)["kind"] == "none"


@pytest.mark.slow
def test_bracketed_point_converges_to_the_existence_limit():
    # Fig. stab parameters (β=0.25, α=0.05), δ=1.05, bump trigger, runs decided by the
    # front's deceleration: with the first-order scheme the line converges at first order
    # to the existence limit of the uphill front (BVP 5.608; measured 5.541, 5.573 at
    # dx = 1, 0.5: errors 0.067, 0.035). With runs of fixed length (t_end=400) the fold's
    # ghost put it 1.3 % below.
    from pde_granular.theory.travelling_front import uphill_front_existence_limit

    p = sc._resolve_transition(
        get_scene("transition-line").resolve(
            dict(preset="stab", workers=1, dx=1.0, dt=0.02, h_tol=0.0005, scheme="first-order")
        )
    )
    coarse = sc._transition_point((p, 1.05))
    fine = sc._transition_point((p, 1.05, dict(dx=0.5, dt=0.01), coarse["h"]))
    h_bvp = uphill_front_existence_limit(0.05, 0.25, delta0=1.05)["value"]
    for r in (coarse, fine):
        assert r["status"] == "bracketed" and r["lo"] < r["h"] < r["hi"]
        assert r["h"] < h_bvp  # from below: the upwind scheme's fold lies lower
        assert not r["undecided"]
    e1, e2 = h_bvp - coarse["h"], h_bvp - fine["h"]
    assert 1.5 < e1 / e2 < 2.6  # first order
    # the scene's resolution error (Richardson, FRONT_FOLD_ORDER, safety) bounds e2 … e1
    k = 2.0**sc.FRONT_FOLD_ORDER
    est = sc.RICHARDSON_SAFETY * abs(coarse["h"] - fine["h"]) * k / (k - 1)
    assert e1 <= est <= 10 * e1


def test_scene_quick_single_delta_writes_figure(tmp_path):
    res = run_scene(
        "transition-line",
        dict(
            preset="fig8", deltas=[1.1], checks="", check_deltas=[1.1], workers=1, bvp_deltas=[1.1]
        ),
        RunContext(outdir=tmp_path, quiet=True),
        quick=True,
    )
    for key in (
        "delta",
        "h_finite_alpha",
        "h_infinite_viscosity",
        "h_single_mode",
        "h_finite_alpha_error",
        "error_estimate",
        "bracket_status",
        "checks",
        "status",
    ):
        assert key in res
    assert res["bracket_status"] == ["bracketed"]
    h = res["h_finite_alpha"][0]
    # between the α→0 line (3.006) and h_c (4.967)
    assert res["h_infinite_viscosity"][0] < h < res["h_c"][0]
    assert (tmp_path / "transition_line.png").stat().st_size > 1000
    # the existence limit of the uphill front (BVP): above the α→0 line; the bump line at
    # dx=1 lies within 3 % of it (the grid's first-order error plus the nucleation of
    # the bump)
    assert res["front_existence"]["status"] == ["fold"]
    hf = res["h_front_existence"][0]
    assert res["h_infinite_viscosity"][0] < hf and abs(h - hf) < 0.03 * hf
    recs = {c["quantity"]: c for c in res["checks"]}
    # without a resolution check the error is the bisection only: no verdict
    assert recs["h_finite_alpha[delta=1.1]"]["status"] == "undetermined"
    # against α → 0: an understood disagreement, explained with numbers
    a0 = recs["h_finite_alpha_vs_alpha0[delta=1.1]"]
    assert a0["status"] in ("disagrees", "undetermined") and "√α" in a0["explanation"]


def test_alpha0_check_is_an_explained_disagreement():
    # the verdicts alone (no runs): a line 16 % above Eq. int6 with a small error
    # disagrees with the α → 0 line, and the explanation quotes the BVP limit at this α
    p = sc._resolve_transition(
        get_scene("transition-line").resolve(dict(preset="fig8", workers=1, deltas=[1.0]))
    )
    res = [dict(status="bracketed", h_infinite_viscosity=3.3982, hi=4.0, hi_undecided=False)]
    recs = sc._transition_verdicts(
        p,
        [1.0],
        res,
        [3.95],
        [0.02],
        {"h_front_existence": [3.9602], "h_front_existence_error": [1e-5]},
        True,
    )
    by = {r["quantity"]: r for r in recs}
    assert by["h_finite_alpha[delta=1]"]["status"] == "agrees"
    a0 = by["h_finite_alpha_vs_alpha0[delta=1]"]
    assert a0["status"] == "disagrees" and "3.96" in a0["explanation"]
    # a bump line far above the existence limit disagrees: a nucleation threshold
    recs = sc._transition_verdicts(
        dict(p, alpha0_check=0),
        [1.0],
        res,
        [4.2],
        [0.02],
        {"h_front_existence": [3.9602], "h_front_existence_error": [1e-5]},
        True,
    )
    assert len(recs) == 1 and "nucleation" in recs[0]["explanation"]


def test_small_alpha_limit_is_the_single_mode_line():
    """At δ=1 the finite-α line approaches the α→0 single-mode line, Eq. (hd) (3.3997;
    Eq. (int6): 3.3982), as h_α − h_0 ∝ √α (the velocity gap is O(α^½), App. C).
    Measured (dx=0.5): 3.579 ± 0.011 (α=0.0025), 3.685 ± 0.011 (α=0.00625), 4.007 (0.025);
    the √α extrapolation of the first two gives 3.397."""
    p = _params(dx=0.5, dt=0.01, decide="fixed", t_end=400.0)
    a1, a2 = 0.0025, 0.00625
    r1 = sc._transition_point((dict(p, alpha=a1), 1.0))
    r2 = sc._transition_point((dict(p, alpha=a2), 1.0))
    s1, s2 = math.sqrt(a1), math.sqrt(a2)
    h0 = (r1["h"] * s2 - r2["h"] * s1) / (s2 - s1)
    # the bisection half-widths (≈ 0.011 each) propagate to ±0.034 in h0
    err = math.hypot(s2 * r1["error"], s1 * r2["error"]) / (s2 - s1)
    assert r1["h"] < r2["h"]
    assert abs(h0 - transition_thickness(1.0, "single-mode")) < 1.5 * err


@pytest.mark.parametrize(
    "over, name",
    [
        (dict(preset="nope"), "preset"),
        (dict(preset="fig8", checks="resolution+bogus"), "bogus"),
        (dict(preset="fig8", deltas=[0.4]), "deltas"),
        (dict(preset="fig8", step=3.0), "step"),
        (dict(preset="fig8", alpha=-0.1), "alpha"),
    ],
)
def test_bad_parameters(over, name):
    with pytest.raises(ParameterError, match=name):
        run_scene("transition-line", dict(workers=1, **over), quick=True)


@pytest.mark.slow
def test_fig8_line_at_paper_resolution():
    """Fig. 8 line at dx=0.5 (≈ 2 min): above the α→0 line by 5–25 % (measured 9–20 %),
    decreasing with δ, below h_c, converged in dx and perturbation within 1 %. First-order
    scheme, whose numbers these are (second order: the perturbation (1, 20) moves the line
    at δ < 0.8 by 11.7 %, beyond the 6 % measured here; it enters the scene's error)."""
    res = run_scene(
        "transition-line",
        dict(preset="fig8", workers=1, checks="resolution+perturbation", scheme="first-order"),
        quick=False,
    )
    h = res["h_finite_alpha"]
    assert all(s == "bracketed" for s in res["bracket_status"])
    assert all(a > b for a, b in zip(h, h[1:]))
    for hf, hiv, hc in zip(h, res["h_infinite_viscosity"], res["h_c"]):
        assert 1.05 * hiv < hf < 1.25 * hiv
        if hc is None:  # h_c = ∞ for δ ≤ 1 (strict JSON: null, listed as inf)
            assert res["nonfinite"]["h_c"].startswith("inf")
        else:
            assert hf < hc
    # measured at δ=0.8 / 0.65: dx/2 0.3 % / 0.4 %; perturbation (1, 20) 0.4 % / 4.4 %
    for c in res["sensitivity"]["resolution"]:
        assert c["relative_difference"] < 0.01
    for c in res["sensitivity"]["perturbation"]:
        assert c["relative_difference"] < (0.01 if c["delta"] >= 0.8 else 0.06)
