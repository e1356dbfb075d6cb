"""The analysis layer: verdicts, the regime classifier and Richardson errors, on series
whose answer is known by construction."""

import math

import numpy as np
import pytest

from pde_granular.analysis import attach_checks, check, classify_regime, richardson_error

T = np.linspace(0.0, 700.0, 7001)


def test_check_statuses():
    assert check("x", 1.0, 1.05, 0.1)["status"] == "agrees"
    rec = check("x", 1.0, 1.5, 0.1)
    assert rec["status"] == "disagrees" and "exceeds" in rec["reason"]
    assert check("x", 1.0, 1.15, 0.1, reference_error=0.06)["status"] == "agrees"
    assert check("x", math.nan, 1.0, 0.1)["status"] == "undetermined"
    assert check("x", 1.0, 1.0, math.inf)["status"] == "undetermined"
    assert check("x", 1.0, 1.0, 0.1, reason="not relaxed")["status"] == "undetermined"
    res = attach_checks({}, check("a", 1, 1, 0.1), check("b", 1, 2, 0.1))
    assert res["status"] == "disagrees" and len(res["checks"]) == 2
    res = attach_checks({}, check("a", 1, 1, 0.1), check("b", math.nan, 2, 0.1))
    assert res["status"] == "undetermined"


def test_ramp_is_not_steady():
    """A stress ramping over a run shorter than its period (the Couette Γ=1e-3 case)."""
    v = classify_regime(T, {"S": 0.76 + 0.7 * T / 700})
    assert v.label == "undetermined" and "not steady" in v.reason


def test_relaxed_run_is_steady_only_when_long_enough():
    y = 1 + np.exp(-T / 20)
    assert classify_regime(T, {"y": y}, timescale=20).label == "steady"
    v = classify_regime(T, {"y": y}, timescale=300)
    assert v.label == "undetermined" and "shorter" in v.reason


def test_periodic_damped_and_irregular():
    assert (
        classify_regime(T, {"S": np.sin(2 * np.pi * T / 50)}, periodic_label="stick-slip").label
        == "stick-slip"
    )
    damped = np.exp(-T / 300) * np.sin(2 * np.pi * T / 50)
    v = classify_regime(T, {"S": damped}, amplitude_tol=0.1)
    assert v.label == "undetermined" and "decays" in v.reason
    v = classify_regime(T, {"S": damped})  # not tested, but recorded
    assert v.label == "periodic" and v.decay == pytest.approx(
        np.exp(-250 / 300), rel=0.05
    )  # 5 periods apart
    chirp = np.sin(2 * np.pi * (T / 20 + (T / 200) ** 2))
    assert classify_regime(T, {"S": chirp}).label == "undetermined"
    v = classify_regime(T, {"S": np.sin(2 * np.pi * T / 50)})
    assert v.period == pytest.approx(50, rel=1e-3)


def test_rest_needs_every_observable_flat():
    z0 = np.full_like(T, 1e-25)
    flat = np.full_like(T, 0.8)
    assert (
        classify_regime(T, {"z0": z0, "delta": flat}, activity=z0, rest_level=1e-6).label == "rest"
    )
    climbing = 0.8 + 0.004 * T  # δ climbs while z0 ≈ 0: a quiescent phase, not rest
    assert (
        classify_regime(T, {"z0": z0, "delta": climbing}, activity=z0, rest_level=1e-6).label
        == "undetermined"
    )


def test_richardson_error_is_exact_for_a_power_law():
    exact, C, p = 2.0, 0.3, 2.0
    coarse, fine = exact + C * 0.1**p, exact + C * 0.05**p
    assert richardson_error(coarse, fine, p) == pytest.approx(abs(fine - exact), rel=1e-12)
    assert richardson_error(coarse, fine, p, of="coarse") == pytest.approx(
        abs(coarse - exact), rel=1e-12
    )
    with pytest.raises(ValueError):
        richardson_error(1, 2, 0)
