"""App. C small-α velocity gap (Eqs. V4, v5, delta3) against 1D A–h simulations.

The simulations are the package's `stopped_front_run` (ShallowChutePDE + RearEdgeTracker);
the exact reference is the travelling-front BVP of the same model
(pde_granular.theory.travelling_front). Tolerances are set from the errors measured in
notes/velocity-gap-small-alpha.md (see the comments).
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from pde_granular.analysis.fronts import bisect_threshold
from pde_granular.errors import ParameterError
from pde_granular.scenes.shallow_chute import stopped_front_run
from pde_granular.theory.chute import velocity_gap_small_alpha
from pde_granular.theory.travelling_front import (
    alpha0_front_speed,
    uphill_front,
    uphill_front_branch,
    uphill_front_existence_limit,
)

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "studies" / "velocity_gap_small_alpha.py"


def run_params(alpha, beta, h0, dx=1.0, L=300.0, t_factor=1.0):
    """Chute length and run time: long enough for a front at the App. C cutoff speed V0
    to travel t_factor·L before t_max."""
    th = velocity_gap_small_alpha(alpha, beta, h0, check_validity=False)
    return dict(L=L, t_max=t_factor * L / max(th["V0"], 1e-3), dx=dx)


def threshold(alpha, beta, h0, *, rel_tol, scheme=None, **res):
    """δ_thr bisected between δ* and δ_thr(App. C) + gap with the simulations."""
    th = velocity_gap_small_alpha(alpha, beta, h0)
    gap = th["delta_threshold"] - th["delta_star"]
    kw = run_params(alpha, beta, h0, **res)
    runs = {}

    def uphill(d):
        runs[d] = stopped_front_run(alpha, beta, h0, d, scheme=scheme, **kw)
        return runs[d]["kind"] == "uphill"

    b = bisect_threshold(
        uphill, th["delta_star"], th["delta_threshold"] + gap, tol=rel_tol * gap, step=gap
    )
    return dict(b, run_hi=runs[b["hi"]])


ALPHA, BETA, H0 = 1e-4, 0.25, 2.0  # √α·h0² = 0.04: inside the App. C validity range
COARSE = dict(dx=1.0, L=300.0, t_factor=1.0)


def test_alpha0_front_speed_matches_simulation():
    """The measurement pipeline against an exact closed form: at α → 0 (α = 1e-9, h
    frozen) the uphill front of Eq. (A1) is the Nagumo front, c0 = √(3/8)(A3 − 2A2).
    Measured: dx=1 gives c0 within 1.5 %, dx=0.5 within 0.4 % (2nd order in dx);
    tolerance 3 %."""
    d = 1.59
    c0 = alpha0_front_speed(d, H0)
    r = stopped_front_run(1e-9, BETA, H0, d, dx=1.0, L=300.0, t_max=250.0 / c0)
    assert r["kind"] == "uphill"
    assert r["speed"] == pytest.approx(c0, rel=0.03)


def test_velocity_gap_exists():
    """Halfway between δ* and the App. C threshold the α = 0 front would invade the
    static layer (c0 ≈ 0.036 > 0), but with α = 1e-4 no uphill front propagates; at twice
    the App. C gap it does, faster than the App. C cutoff V0 = 0.0398."""
    th = velocity_gap_small_alpha(ALPHA, BETA, H0)
    gap = th["delta_threshold"] - th["delta_star"]
    kw = run_params(ALPHA, BETA, H0, **COARSE)
    below = stopped_front_run(ALPHA, BETA, H0, th["delta_star"] + 0.5 * gap, **kw)
    above = stopped_front_run(ALPHA, BETA, H0, th["delta_star"] + 2.0 * gap, **kw)
    assert alpha0_front_speed(th["delta_star"] + 0.5 * gap, H0) > 0.03
    assert below["kind"] == "no-uphill"
    assert above["kind"] == "uphill" and above["speed"] > th["V0"]


def test_threshold_matches_app_c():
    """δ_thr from a coarse simulation (dx=1, L=300, bisection to 10 % of the gap) versus
    Eq. (delta3). Measured (notes/velocity-gap-small-alpha.md): this coarse search gives a gap
    δ_thr − δ* 3.2 % below App. C (its bracket half-width is 3 % of the gap; the exact
    fold of the continuum model is 1.2 % above App. C); tolerance 10 %. First-order
    scheme, whose numbers these are (with the second-order default the gap passes too, but
    the bisection's last uphill run lands farther from the fold: 0.0466)."""
    th = velocity_gap_small_alpha(ALPHA, BETA, H0)
    thr = threshold(ALPHA, BETA, H0, rel_tol=0.1, scheme="first-order", **COARSE)
    gap_sim = thr["threshold"] - th["delta_star"]
    gap_th = th["delta_threshold"] - th["delta_star"]
    assert gap_sim == pytest.approx(gap_th, rel=0.10)
    # the slowest propagating front found is faster than the exact V0 = 0.0350 (BVP) and
    # within 15 % of it (measured 0.0376: the square-root approach to the fold)
    assert 0.0350 < thr["run_hi"]["speed"] < 1.15 * 0.0350


def test_travelling_front_bvp_matches_simulation():
    """The travelling-front BVP of the same model (independent of the time stepper)
    against a simulated front well above the threshold: the BVP δ0 at the simulated speed
    equals the simulated δ. Measured: V_sim(dx=0.5) − V_BVP = 1.3e-4 at δ = 1.5916
    (0.12 %), i.e. |Δδ| = |ΔV|/(dV/dδ) ≈ 1.6e-5; dx = 1 (4× the dx² error) gives
    a few times that (the dx² error is 4× larger, plus the fit error of the short run);
    tolerance 5e-4 in δ (8 % of the gap)."""
    d = 1.5916
    kw = run_params(ALPHA, BETA, H0, **COARSE)
    r = stopped_front_run(ALPHA, BETA, H0, d, **kw)
    assert r["kind"] == "uphill"
    # the BVP front at δ, continued (at fixed h0, δ0 the unknown) to the simulated speed
    start = uphill_front(ALPHA, BETA, d, H0)
    (f,) = uphill_front_branch(ALPHA, BETA, [r["speed"]], start, h0=H0)
    assert f is not None
    assert f.delta0 == pytest.approx(d, abs=5e-4)


def test_bad_inputs():
    with pytest.raises(ParameterError, match="alpha"):
        velocity_gap_small_alpha(-1e-4, BETA, H0)
    with pytest.raises(ParameterError, match="h0"):
        velocity_gap_small_alpha(ALPHA, BETA, 0.0)
    with pytest.raises(ParameterError, match="sqrt"):
        velocity_gap_small_alpha(1e-2, BETA, 3.0)  # √α·h0² = 0.9: outside the range
    with pytest.raises(ParameterError, match="dt"):
        stopped_front_run(ALPHA, BETA, H0, 1.59, dx=0.5, dt=0.2, L=100.0, t_max=10.0)


def test_script_runs_tiny(tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--tiny", "--out", str(tmp_path)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    assert (tmp_path / "velocity_gap_small_alpha.png").exists()
    assert "δ_thr" in proc.stdout


@pytest.mark.slow
def test_threshold_converges_in_dx():
    """dx = 0.5 and 0.25 (dt/dx² fixed): the thresholds agree within their bisection
    brackets plus the measured dx error, and both agree with App. C within the measured
    deviation (notes/velocity-gap-small-alpha.md)."""
    th = velocity_gap_small_alpha(ALPHA, BETA, H0)
    gap_th = th["delta_threshold"] - th["delta_star"]
    res = [
        threshold(ALPHA, BETA, H0, rel_tol=0.02, dx=dx, L=800.0, t_factor=1.3) for dx in (0.5, 0.25)
    ]
    assert abs(res[0]["threshold"] - res[1]["threshold"]) < 0.03 * gap_th
    for r in res:
        assert r["threshold"] - th["delta_star"] == pytest.approx(gap_th, rel=0.06)


@pytest.mark.slow
def test_app_c_is_the_small_alpha_limit():
    """App. C against the exact fold of the continuum travelling-front problem (BVP):
    the relative errors of the gap δ_thr − δ* and of V0 shrink as α → 0 (leading order
    in √α). Measured (notes/velocity-gap-small-alpha.md): V0 error 13.9 % at α = 1e-4, 1.3 % at
    α = 1e-6 (BVP converged to < 0.3 % in V0)."""
    errs = []
    for a in (1e-4, 1e-6):
        th = velocity_gap_small_alpha(a, BETA, H0)
        seed = th["delta_star"] + 2.0 * (th["delta_threshold"] - th["delta_star"])
        fold = uphill_front_existence_limit(a, BETA, h0=H0, seed=seed)
        v0, d_thr = fold["V0"], fold["value"]
        errs.append(
            (
                abs(th["V0"] - v0) / v0,
                abs(th["delta_threshold"] - d_thr) / (d_thr - th["delta_star"]),
            )
        )
    assert errs[1][0] < 0.5 * errs[0][0]
    assert errs[1][0] < 0.03
