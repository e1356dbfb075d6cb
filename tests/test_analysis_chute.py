"""The measurement science of the chute scenes (pde_granular.analysis: extrema, fronts,
opening_angle, avalanche_kind, retry; the front trackers) against synthetic data with
known answers: a parabola of known vertex, a cubic profile of known crossing, fronts
moving at a known speed or decelerating through the ghost of a saddle-node of known
fold speed, a wedge of known opening angle."""

import math

import numpy as np
import pytest
from pde import CartesianGrid, FieldCollection, ScalarField
from pde.trackers.base import FinishedSimulation

from pde_granular.analysis.avalanche_kind import avalanche_kind
from pde_granular.analysis.extrema import parabola_vertex
from pde_granular.analysis.fronts import (
    FrontFate,
    before_exit,
    bisect_threshold,
    fold_richardson,
    fold_threshold,
    ghost_vertex,
    rear_edge_position,
    refined,
    scheme_order,
    window_speeds,
)
from pde_granular.analysis.opening_angle import opening_angle, track_saturation, track_width
from pde_granular.analysis.retry import retry_halving_dt
from pde_granular.errors import ParameterError, SimulationBlowUp
from pde_granular.trackers import AvalancheTracker, FrontTracker, RearEdgeTracker

# --- extremum ---------------------------------------------------------------------------


def test_parabola_vertex_is_exact_for_a_parabola_at_large_abscissae():
    x = 1e6 + np.array([0.0, 0.7, 1.5, 2.0, 3.1])  # late times: cancellation without a shift
    y = 3.0 - 2.0 * (x - (1e6 + 1.3)) ** 2
    xv, yv, curv = parabola_vertex(x, y)
    assert xv == pytest.approx(1e6 + 1.3, abs=1e-7)
    assert yv == pytest.approx(3.0, abs=1e-7)
    assert curv == pytest.approx(-4.0, rel=1e-7)
    # three points: the parabola through them
    xv, yv, _ = parabola_vertex([0.0, 1.0, 2.0], [1.0, 2.0, 1.0])
    assert (xv, yv) == pytest.approx((1.0, 2.0))


def test_parabola_vertex_nan_without_an_extremum_inside():
    assert all(math.isnan(v) for v in parabola_vertex([0, 1, 2], [0, 1, 2]))  # a line
    assert all(math.isnan(v) for v in parabola_vertex([0, 1, 2], [0, 1, 4]))  # vertex at x<0
    assert all(math.isnan(v) for v in parabola_vertex([0, 1], [0, 1]))  # too few
    xv, _, _ = parabola_vertex([0, 1, 2], [0, 1, 4], inside=False)
    assert xv == pytest.approx(0.0)


# --- rear edge, speeds --------------------------------------------------------------------


@pytest.mark.parametrize("x_star", [30.0, 30.37, 30.999])
def test_rear_edge_position_is_exact_for_a_cubic_profile(x_star):
    # a monotone cubic A(x) = level + (x − x*)/4 + (x − x*)³/400 (clipped at 0 far
    # uphill): the cubic through the 4 cells around the crossing is A itself, so the
    # edge is exact (a linear interpolation is off by O(dx²·A''))
    x = np.arange(0.0, 60.0, 1.0) + 0.5
    level = 1.0
    A = level + (x - x_star) / 4 + (x - x_star) ** 3 / 400
    A = np.where(A > 0, A, 0.0)
    assert rear_edge_position(A, x, level) == pytest.approx(x_star, abs=1e-10)
    assert math.isnan(rear_edge_position(np.zeros_like(x), x, level))


def test_window_speeds_of_a_front_at_constant_speed():
    T = np.arange(0.0, 400.0, 2.0)
    X = 900.0 - 0.37 * T
    v1, v2 = window_speeds(T, X, len(T) - 1, 50)
    assert v1 == pytest.approx(0.37, rel=1e-12) and v2 == pytest.approx(0.37, rel=1e-12)


def test_before_exit_cuts_the_track_when_the_downhill_front_leaves():
    t = np.arange(10.0)
    xd = np.array([100, 200, 300, 380, 395, 399, 50, 60, 70, 80], float)
    xu = np.full(10, 10.0)
    ok = before_exit(t, xu, xd, 400.0, 10.0)
    assert ok.tolist() == [True] * 4 + [False] * 6


# --- the fate of a front ------------------------------------------------------------------


def _feed(fate, T, X, a_max=1.0):
    for t, x in zip(T[1:], X[1:]):
        if fate.add(t, x, a_max) is not None:
            break
    return fate.result()


def test_front_at_constant_speed_converges_to_that_speed():
    T = np.arange(0.0, 2000.0, 2.0)
    X = 2000.0 - 0.481 * T
    r = _feed(FrontFate(X[0], samples_per_window=50, accel_tol=1e-6, level=0.1), T, X)
    assert r["outcome"] == "converged" and r["kind"] == "uphill"
    assert r["speed"] == pytest.approx(0.481, rel=1e-10)


def test_front_that_retreats_or_dies_out_collapsed():
    T = np.arange(0.0, 600.0, 2.0)
    X = 1000.0 - 0.5 * T + np.where(T > 100, 0.8 * (T - 100), 0.0)
    r = _feed(FrontFate(X[0], samples_per_window=50, accel_tol=1e-6, level=0.1), T, X)
    assert r["outcome"] == "collapsed" and r["kind"] == "not-uphill"
    fate = FrontFate(1000.0, samples_per_window=50, accel_tol=1e-6, level=0.1)
    assert fate.add(2.0, 999.0, 0.01) == "collapsed"  # max A < level/4


def _ghost_track(V0, eps, b, t0, T):
    """Rear edge of a front just below the fold: V' = −eps − b (V − V0)², i.e.
    V = V0 − √(eps/b) tan(√(eps b)(t − t0)); x = −∫V dt."""
    k = math.sqrt(eps * b)
    s = math.sqrt(eps / b)
    # ∫ tan(k(t − t0)) dt = −ln|cos(k(t − t0))|/k
    return 5000.0 - (V0 * T + s * np.log(np.abs(np.cos(k * (T - t0)))) / k)


def test_ghost_of_the_fold_is_not_uphill_and_its_vertex_is_the_fold_speed():
    V0, eps, b = 0.36, 2e-6, 0.5
    t0 = 1000.0  # the slowest deceleration (|V'| = eps, at V = V0)
    # past the vertex the deceleration eps + b (V − V0)² exceeds 2 eps at t − t0 = π/4k
    # (1785), before the collapse at t0 + π/(2k) = 2571 (k = √(eps b))
    T = np.arange(0.0, 2450.0, 2.0)
    X = _ghost_track(V0, eps, b, t0, T)
    r = _feed(FrontFate(X[0], samples_per_window=50, accel_tol=1e-6, level=0.1), T, X)
    assert r["outcome"] == "ghost" and r["kind"] == "not-uphill"
    assert abs(r["vertex_acceleration"]) == pytest.approx(eps, rel=0.05)
    assert ghost_vertex(r) == pytest.approx(V0, rel=2e-3)
    # an uphill run has no ghost
    assert math.isnan(ghost_vertex(dict(r, kind="uphill")))


def test_fold_threshold_brackets_a_known_threshold():
    thr = 1.0523

    def run(d):
        up = d > thr
        return dict(
            delta=d,
            kind="uphill" if up else "not-uphill",
            outcome="converged" if up else "collapsed",
            speed=0.4 if up else math.nan,
            t_stop=1.0,
            history=[],
            vertex_speed=math.nan,
            vertex_acceleration=math.nan,
        )

    r = fold_threshold(run, 1.03, 1.08, 1e-4)
    assert r["lo"] <= thr <= r["hi"] and r["half_width"] <= 1e-4
    assert r["delta_threshold"] == pytest.approx(thr, abs=1e-4)
    # the bracket is moved outwards when an end is on the wrong side
    r = fold_threshold(run, 1.06, 1.07, 1e-4)
    assert r["lo"] <= thr <= r["hi"]
    b = bisect_threshold(lambda d: d > thr, 1.0, 1.01, tol=1e-5, step=0.02)
    assert b["lo"] <= thr <= b["hi"] and b["hi"] - b["lo"] <= 1e-5
    with pytest.raises(ValueError, match="bracket"):
        bisect_threshold(lambda d: True, 1.0, 1.1, tol=1e-3, step=0.1)


# --- Richardson bounds ----------------------------------------------------------------------


def test_refined_bounds_first_and_second_order_errors():
    # first order, x(h) = 1 + 0.3 h − 0.02 h² at h = 4, 2, 1 (measured order 0.76)
    x = [1 + 0.3 * h - 0.02 * h * h for h in (4.0, 2.0, 1.0)]
    r = refined(x, order=scheme_order("first-order"))
    true = abs(x[-1] - 1.0)
    assert true <= r["error"] <= 10 * true
    assert r["order"] == pytest.approx(math.log2((x[1] - x[0]) / (x[2] - x[1])))
    # second order, x(h) = 2 + 0.1 h²: exact with the measured order 2
    x = [2 + 0.1 * h * h for h in (4.0, 2.0, 1.0)]
    r = refined(x, order=scheme_order("second-order"))
    assert r["order"] == pytest.approx(2.0) and r["extrapolated"] == pytest.approx(2.0)
    assert abs(x[-1] - 2.0) <= r["error"] <= 2 * abs(x[-1] - 2.0)
    # a measured order above the scheme's (pre-asymptotic): the scheme's order is used
    r = refined(x, order=1.0)
    assert r["order_used"] == 1.0 and r["error"] == pytest.approx(1.25 * abs(x[2] - x[1]))
    # the values' own uncertainties lower the order used, and the finest one is added
    r2 = refined(x, (0.0, 0.0, 0.01), order=2.0)
    assert r2["order_used"] < 2.0 and r2["error"] > refined(x, order=2.0)["error"] + 0.01


def test_fold_richardson_needs_three_levels():
    lv = dict(delta_threshold=1.05, half_width=1e-5, V0=0.36, V0_spread=1e-4, note="")
    assert "reason" in fold_richardson([lv, dict(lv, delta_threshold=math.nan)], 1e-6)
    levels = [
        dict(lv, delta_threshold=1.05 - 0.004 * h, V0=0.36 + 0.01 * h) for h in (4.0, 2.0, 1.0)
    ]
    r = fold_richardson(levels, 1e-6)
    assert r["order"] == pytest.approx(1.0)
    assert r["delta_threshold_error"] >= abs(levels[-1]["delta_threshold"] - 1.05)
    assert r["V0_error"] >= 0.01


# --- opening angle, avalanche kind --------------------------------------------------------------


@pytest.mark.parametrize("psi", [25.0, 40.0, 70.0])
def test_opening_angle_of_a_wedge(psi):
    # h = h0 − 0.1 h0 · max(0, 1 − |y − yc|/w(x)), w = k (x − xs): the set h < 0.98 h0 is
    # |y − yc| < 0.8 w(x), a wedge of full width 1.6 k (x − xs), i.e. ψ = 2 atan(0.8 k)
    h0, xs, xf = 3.0, 50.0, 300.0
    k = math.tan(math.radians(psi / 2)) / 0.8
    x = np.arange(0.0, 400.0, 1.0) + 0.5
    y = np.arange(0.0, 400.0, 0.5) + 0.25
    X, Y = np.meshgrid(x, y, indexing="ij")
    w = np.where((X > xs) & (X < xf), k * (X - xs), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tent = np.where(w > 0, np.maximum(0.0, 1.0 - np.abs(Y - 200.0) / w), 0.0)
    h = h0 - 0.1 * h0 * tent
    W = track_width(h, y[1] - y[0], 0.98 * h0)
    inside = (x > xs + 10) & (x < xf - 10)
    assert W[inside] == pytest.approx(1.6 * k * (x[inside] - xs), abs=1e-9)
    got, fit_err, why = opening_angle(h, x, y, h0, xs, xf)
    assert why == "" and got == pytest.approx(psi, abs=1e-6) and fit_err < 1e-6
    # a stretch too short for a fit
    assert math.isnan(opening_angle(h, x, y, h0, xs, xs + 4.0)[0])


def test_track_saturation_names_the_cut():
    x = np.arange(0.0, 100.0) + 0.5
    y = np.arange(0.0, 50.0) + 0.5
    h = np.full((100, 50), 3.0)
    A = np.zeros((100, 50))
    track = (np.array([0.0, 1.0]), np.array([60.0, 60.0]), np.array([80.0, 90.0]))
    assert track_saturation(A, h, x, y, track, h0=3.0, Lx=100.0, level=0.1) == ""
    h[40, :] = 1.0  # a depleted row across the whole periodic width
    assert "periodic" in track_saturation(A, h, x, y, track, h0=3.0, Lx=100.0, level=0.1)
    end = (track[0], np.array([60.0, 95.0]), track[2])
    assert "outflow end" in track_saturation(
        A, np.full((100, 50), 3.0), x, y, end, h0=3.0, Lx=100.0, level=0.1
    )


def test_avalanche_kind():
    A = np.zeros(10)
    # h_c(δ=1.2) = π/(2√0.2) = 3.51: a layer of 4 is linearly unstable
    assert avalanche_kind(4.0, 1.2, A, 0.3, 0.5, 0.1) == "unstable-layer"
    assert avalanche_kind(3.0, 1.2, A, math.nan, math.nan, 0.1) == "none"
    assert avalanche_kind(3.0, 1.2, A + 1, 0.3, 0.5, 0.1) == "uphill"
    assert avalanche_kind(3.0, 1.2, A + 1, 0.01, 0.5, 0.1) == "triangular"


# --- retry ------------------------------------------------------------------------------------


def test_retry_halves_dt_until_the_run_passes():
    calls, resets = [], []

    def run(dt):
        calls.append(dt)
        if dt > 0.1:
            raise SimulationBlowUp("the advective CFL number 1.3 > 1", t=1.0)
        return "done"

    out, dt = retry_halving_dt(run, 0.5, retries=3, on_retry=lambda: resets.append(1))
    assert out == "done" and dt == 0.0625 and calls == [0.5, 0.25, 0.125, 0.0625]
    assert len(resets) == 3
    with pytest.raises(SimulationBlowUp):
        retry_halving_dt(run, 0.5, retries=2)

    def bad(dt):
        raise SimulationBlowUp("h <= 0", t=1.0)

    with pytest.raises(SimulationBlowUp, match="h <= 0"):
        retry_halving_dt(bad, 0.5)


# --- trackers: explicit series, reset, the rear-edge stop -------------------------------------


def _state(grid, x_edge, amp=1.0):
    x = grid.axes_coords[0]
    A = amp * 0.5 * (1 + np.tanh((x - x_edge) / 3.0))
    return FieldCollection([ScalarField(grid, A), ScalarField(grid, np.full(x.shape, 5.0))])


def test_front_trackers_series_and_the_rear_edge_stop():
    grid = CartesianGrid([[0.0, 200.0]], 400)
    ft = FrontTracker(0.5, field=0, which="first")
    for t, xe in ((0.0, 150.0), (1.0, 149.5)):
        ft.handle(_state(grid, xe), t)
    s = ft.series()
    assert s["times"].tolist() == [0.0, 1.0]
    assert s["positions"] == pytest.approx([150.0, 149.5], abs=1e-2)
    ft.reset()
    assert ft.series()["times"].size == 0

    tr = RearEdgeTracker(0.5, 20.0)
    tr.handle(_state(grid, 100.0), 0.0)
    assert tr.outcome is None
    with pytest.raises(FinishedSimulation):
        tr.handle(_state(grid, 15.0), 1.0)
    assert tr.outcome == "top"
    tr = RearEdgeTracker(0.5, 20.0)
    with pytest.raises(FinishedSimulation):
        tr.handle(_state(grid, 100.0, amp=0.1), 0.0)  # max A < level/4
    assert tr.outcome == "decayed"
    tr = RearEdgeTracker(0.5, 20.0, retreat=10.0)
    tr.handle(_state(grid, 100.0), 0.0)
    with pytest.raises(FinishedSimulation):
        tr.handle(_state(grid, 115.0), 1.0)
    assert tr.outcome == "retreat"


def test_avalanche_tracker_series_and_reset():
    tr = AvalancheTracker(lambda s: s, threshold=0.5)
    for t, v in enumerate([0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0]):
        tr.handle(v, float(t))
    s = tr.series()
    assert s["times"].tolist() == list(range(7)) and s["values"][1] == 1.0
    assert tr.onsets().tolist() == [1.0, 5.0]
    tr.reset()
    assert tr.series()["times"].size == 0 and not tr.events and tr.open_event is None
    assert AvalancheTracker(lambda s: s, threshold=0.5, keep_history=False).series() == {}


# --- the chute scenes' scheme option and work–precision -------------------------------------


def test_scheme_option_reaches_the_model():
    from pde_granular.scenes.shallow_chute import DEFAULT_SCHEME, chute_pde

    assert chute_pde(alpha=0.05, scheme=None).scheme == DEFAULT_SCHEME
    assert chute_pde(alpha=0.05, scheme="second-order").scheme == "second-order"
    with pytest.raises(ParameterError, match="scheme"):
        chute_pde(alpha=0.05, scheme="third-order")


def test_work_precision_second_order_beats_first_order(tmp_path):
    # each point an actual run against the travelling-wave BVP: at the same dx the
    # second-order scheme's front speed error is smaller (measured 3.4e-2 vs 6.7e-3 at
    # dx=2, 2.1e-2 vs 2.0e-3 at dx=1)
    from pde_granular.scenes import shallow_chute  # noqa: F401 - registers the scene
    from pde_granular.scenes.registry import SCENES, RunContext

    sc = SCENES["work-precision-chute"]
    res = sc.func(sc.resolve(dict(dxs=[2.0, 1.0]), quick=True), RunContext(outdir=tmp_path))
    rows = res["work_precision"]
    assert {r["scheme"] for r in rows} == {"first-order", "second-order"}
    for r in rows:
        assert r["wall_s"] > 0 and r["outcome"] == "converged" and "BVP" in r["reference"]
    by = {(r["scheme"], r["resolution"]): r["error"] for r in rows}
    for dx in (2.0, 1.0):
        assert by[("second-order", dx)] < 0.5 * by[("first-order", dx)]
    assert by[("first-order", 1.0)] < by[("first-order", 2.0)]
    assert (tmp_path / "work_precision_chute.png").exists()


def test_fold_speed_converges_no_faster_than_its_threshold():
    """V0 is read at the threshold the bisections found: speeds that look second order at
    a first-order threshold get the threshold's order (the second-order chute's
    velocity-gap runs: V0 orders 2.3, δ_thr 0.93, true V0 error 2.4× the order-2
    estimate)."""
    lv = dict(half_width=1e-7, V0_spread=1e-7, note="")
    levels = [
        dict(lv, delta_threshold=1.05 - 0.004 * h, V0=0.36 - 0.002 * h * h) for h in (4.0, 2.0, 1.0)
    ]
    r2 = fold_richardson(levels, 1e-9, order=2.0)
    assert r2["order_used"] == pytest.approx(1.0, rel=1e-3)  # the threshold: first order
    # the order-1 Richardson estimate of the finest V0, not the order-2 one (3× smaller)
    d2 = abs(levels[2]["V0"] - levels[1]["V0"])
    assert r2["V0_error"] >= d2 / (2.0**1 - 1)
