"""Scenes of the order-parameter equation (Sec. II and III A).

front            a 1D solid/fluid front; its speed against V = (1 − 2δ)/√2, with an error
                 bar from runs at dz, dz/2, dz/4 (Richardson, measured order)
stationary-flow  a chute layer relaxed in time to its stationary flow; J/μ and ρ(0)
                 against the stationary theory (the stable, lower branch). The run goes
                 on until it has relaxed (t_end is the minimum, t_max the cap); the
                 branch it reached and its remaining relaxation are measured from the
                 stationary state of the discrete equations nearest to it (Newton), the
                 grid error from those states on dz, dz/2, dz/4 (measured order)
"""

from __future__ import annotations

import math
import time

import numpy as np
import pde
from pde.trackers.base import FinishedSimulation, TrackerBase
from pde.trackers.interrupts import ConstantInterrupts

from ..analysis import attach_checks, check, classify_regime
from ..analysis.richardson import richardson_three_level
from ..errors import ParameterError
from ..pdes.order_parameter import FRONT_WIDTH, OrderParameterPDE
from ..runner import initial_state_or, run_info, simulate
from ..trackers.front import FrontTracker, speed_by_refinement
from .registry import CoveragePoint, Limit, scene

SOLVERS = ("euler", "runge-kutta", "scipy")
INITIAL = ("fluid", "solid", "mode")
#: largest number of cells of the finest run a scene sets up
MAX_CELLS = 200_000


def _solver_args(name: str, eq, grid, dt: float, tol: float) -> dict:
    """dt / tolerances for the solvers compared in the work-precision study."""
    if name not in SOLVERS:
        raise ParameterError(f"solver={name!r} unknown; allowed: {', '.join(SOLVERS)}")
    if name == "euler":
        dt = dt or eq.stable_dt(grid)
        eq.check_dt(dt, grid)
        return {"solver": "euler", "dt": dt}
    if name == "runge-kutta":
        return {
            "solver": "runge-kutta",
            "dt": dt or eq.stable_dt(grid),
            "adaptive": True,
            "tolerance": tol,
        }
    return {
        "solver": "scipy",
        "dt": None,
        "method": "BDF",
        "rtol": tol,
        "atol": tol * 1e-2,
        "jac_sparsity": eq.jacobian_sparsity(pde.ScalarField(grid)),
    }


def _check_solver(name):
    if name not in SOLVERS:
        raise ParameterError(f"solver={name!r} unknown; allowed: {', '.join(SOLVERS)}")


def _storage(ctx, suffix=""):
    if ctx.out is None:
        return None
    return ctx.out if not suffix else ctx.out.with_name(ctx.out.stem + suffix + ctx.out.suffix)


_TIME = dict(
    t_end=Limit(0.0, 1e6, low_inclusive=False, why="simulated time"),
    dt=Limit(
        0.0,
        1.0,
        why="0 = the stable explicit step; else at most the explicit stability limit dz²/2",
    ),
    tol=Limit(0.0, 0.1, low_inclusive=False, why="tolerance of the adaptive solvers"),
)


# ----------------------------------------------------------------------------------
def run_front(
    delta: float,
    L: float,
    dz: float,
    t_end: float,
    *,
    solver="euler",
    dt=0.0,
    tol=1e-6,
    quiet=True,
    storage=None,
    info=None,
    ctx=None,
):
    """Run one 1D front and return (speed, fit uncertainty, tracker, final state).

    The uncertainty is that of the fit only (see :meth:`FrontTracker.speed`); the
    `front` scene adds the discretisation error from runs at dz/2 and dz/4."""
    V = (1 - 2 * delta) / math.sqrt(2)
    travel = abs(V) * t_end
    room = L / 2 - 3 * FRONT_WIDTH
    if travel > room:
        raise ParameterError(
            f"L={L:g} too short: a front moving at |V|={abs(V):.3g} for t_end={t_end:g} travels "
            f"{travel:.3g}, but only {room:.3g} is available; use L >= {2 * (travel + 3 * FRONT_WIDTH):.3g}"
        )
    n = int(round(L / dz))
    grid = pde.CartesianGrid([[0.0, L]], n)
    eq = OrderParameterPDE(delta=delta, bc={"x-": {"derivative": 0.0}, "x+": {"derivative": 0.0}})
    start = L / 4 if V >= 0 else 3 * L / 4
    state = eq.initial_state(grid, "front", position=start)
    if ctx is not None:
        state = initial_state_or(ctx, state)  # continuation sweeps
    tracker = FrontTracker(0.5, interrupts=t_end / 100)
    args = _solver_args(solver, eq, grid, dt, tol)
    final, _ = simulate(
        eq, state, t_end, trackers=[tracker], quiet=quiet, storage=storage, info=info, **args
    )
    v, err = tracker.speed(fit_fraction=0.5)
    return v, err, tracker, final


def wall_interaction_error(tracker, L, fit_fraction=0.5):
    """Bound on the change of the front speed by the ρ_x = 0 walls at x = 0 and L.

    The front's tails decay as e^{−|x|/√2}, so a wall at distance d (an image front at
    2d) changes the speed by ~C e^{−√2 d}; measured at δ = ½ + 1e-6, dz = 0.25:
    C ≈ 8.4 (d = 9–15), less for a front moving away from the wall. Bound:
    12 e^{−√2 d_min}, d_min the smallest distance during the fit window."""
    x = np.asarray(tracker.positions, float)
    x = x[int(round(x.size * (1 - fit_fraction))) :]
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan
    d = float(min(np.min(x), L - np.max(x)))
    return 12.0 * math.exp(-math.sqrt(2.0) * d)


def _front_travel_check(p):
    """L long enough for the front to stay clear of the ends (before any work)."""
    V = (1 - 2 * p["delta"]) / math.sqrt(2)
    room = p["L"] / 2 - 3 * FRONT_WIDTH
    if abs(V) * p["t_end"] > room:
        raise ParameterError(
            f"L={p['L']:g} too short: a front moving at |V|={abs(V):.3g} for t_end={p['t_end']:g} "
            f"travels {abs(V) * p['t_end']:.3g}, but only {room:.3g} is available; use L >= "
            f"{2 * (abs(V) * p['t_end'] + 3 * FRONT_WIDTH):.3g}"
        )
    cells = p["L"] / p["dz"] * (4 if p["refine"] else 1)
    if cells > MAX_CELLS:
        raise ParameterError(
            f"L/dz = {p['L'] / p['dz']:.4g} cells ({cells:.4g} on the finest grid with "
            f"refine) exceeds {MAX_CELLS}; increase dz or decrease L"
        )


@scene(
    "front",
    "1D solid/fluid front of Eq. (op-eq1a); speed vs V=(1-2δ)/√2",
    defaults=dict(
        delta=0.3, L=120.0, dz=0.25, t_end=60.0, solver="euler", dt=0.0, tol=1e-6, refine=True
    ),
    quick=dict(L=100.0, t_end=40.0),
    figure="Sec. II",
    caption="The speed of the front in the direction of ρ=0 is "
    "V=(1−2δ)/√2; at δ=1/2 both phases co-exist.",
    paper="V = (1−2δ)/√2 (closed form)",
    limits=dict(
        delta=Limit(
            0.0,
            1.0,
            low_inclusive=False,
            high_inclusive=False,
            why="both phases must be linearly stable for a front",
        ),
        L=Limit(0.0, 1e5, low_inclusive=False, why="domain length"),
        dz=Limit(
            0.0, 1.0, low_inclusive=False, why="the front has width √8 ≈ 2.8 and needs dz <= 1"
        ),
        **_TIME,
    ),
    coverage=[
        CoveragePoint(dict(delta=0.3, L=60.0, t_end=20.0), label="delta=0.3"),
        CoveragePoint(dict(delta=0.999999, L=60.0, t_end=15.0), label="delta=1-1e-6"),
        CoveragePoint(dict(delta=0.500001, L=60.0, t_end=20.0), floor=1e-8, label="delta=1/2+1e-6"),
        CoveragePoint(dict(delta=0.02, L=80.0, t_end=20.0), slow=True, label="delta=0.02"),
        CoveragePoint(dict(delta=0.3), quick=False, slow=True, label="delta=0.3 full"),
    ],
)
def front_scene(p, ctx):
    """Front speed at dz, dz/2, dz/4; the headline is the finest run, its error the
    Richardson estimate with the measured order plus the fit uncertainty."""
    _check_solver(p["solver"])
    _front_travel_check(p)
    delta, L, dz, t_end = p["delta"], p["L"], p["dz"], p["t_end"]
    info = run_info(ctx.scene_name, p)
    theory = (1 - 2 * delta) / math.sqrt(2)
    finals, fits = {}, {}

    def run(dzk):
        first = dzk == dz
        f = (dzk / dz) ** 2  # Euler: dt ∝ dz²; adaptive: tolerance ∝ dz² as well
        v, e, tr, fin = run_front(
            delta,
            L,
            dzk,
            t_end,
            solver=p["solver"],
            dt=p["dt"] * f,
            tol=p["tol"] * f,
            quiet=ctx.quiet or not first,
            storage=_storage(ctx) if first else None,
            info=info if first else None,
            ctx=ctx if first else None,
        )
        finals[dzk], fits[dzk] = fin, e
        return tr

    result = {"front_speed_theory": theory}
    source = "closed form V=(1−2δ)/√2 (Sec. II)"
    if p["refine"]:
        est, trs = speed_by_refinement(run, dz)
        tracker, final = trs[0], finals[dz]
        wall = wall_interaction_error(trs[-1], L)
        err = est.error + wall
        result.update(
            front_speed=est.value,
            front_speed_levels=list(est.values),
            dz_levels=[dz, dz / 2, dz / 4],
            measured_order=est.order,
            front_speed_extrapolated=est.extrapolated,
            fit_uncertainty=fits[dz / 4],
            grid_error=est.error - fits[dz / 4],
            wall_error=wall,
            error_estimate=err,
            error_note=(
                est.note + "; "
                if est.note
                else f"grid: Richardson over dz, dz/2, dz/4 with the measured order "
                f"{est.order:.3f} (×1.25); "
            )
            + "plus the fit uncertainty of the finest run and the bound 12·exp(−√2 d) "
            "of the pull of the ρ_x=0 walls at the distance d of the front",
        )
        rec = check(
            "front_speed",
            est.value,
            theory,
            err,
            reference_error=1e-15,
            units="l/τ",
            source=source,
            floor=1e-9,
        )
    else:
        v, e, tracker, final = run_front(
            delta,
            L,
            dz,
            t_end,
            solver=p["solver"],
            dt=p["dt"],
            tol=p["tol"],
            quiet=ctx.quiet,
            storage=_storage(ctx),
            info=info,
            ctx=ctx,
        )
        note = (
            "refine=false: only the fit uncertainty is known, not the discretisation "
            "error (run with refine=true for an error bar)"
        )
        result.update(front_speed=v, fit_uncertainty=e, error_estimate=math.nan, error_note=note)
        rec = check("front_speed", v, theory, math.nan, units="l/τ", source=source, reason=note)
    result["error_vs_theory"] = abs(result["front_speed"] - theory)
    attach_checks(result, rec)

    def draw(fig, axes):
        a1, a2 = axes
        a1.plot(final.grid.axes_coords[0], final.data, label=f"t={t_end:g}")
        a1.set(xlabel="x (grain sizes l)", ylabel="ρ", title=f"front, δ={delta:g}")
        t = np.asarray(tracker.times)
        a2.plot(t, tracker.positions, ".", ms=3, label="simulation")
        a2.plot(t, tracker.positions[0] + theory * t, "k--", label="V=(1−2δ)/√2")
        a2.set(xlabel="t (τ)", ylabel="front position ρ=½  (l)")
        a2.legend()

    ctx.save_figure("front.png", draw, ncols=2, figsize=(9, 3.4))
    return result


# ----------------------------------------------------------------------------------
def surface_value(rho: np.ndarray) -> float:
    """ρ(0) from the two cells below a ρ_z = 0 surface: ρ ≈ ρ0 + a z² ⇒ ρ0 = (9ρ_N − ρ_{N−1})/8."""
    return float((9 * rho[-1] - rho[-2]) / 8)


def _cells(h, n):
    dz = h / n
    return -h + dz * (np.arange(n) + 0.5), dz


def _flux(rho, h):
    """J/μ = ∫z²(1−ρ)dz, Eq. (j), midpoint rule on the cell centres."""
    z, dz = _cells(h, rho.size)
    return float(np.sum(z**2 * (1 - rho)) * dz)


def _resample(rho, h, n_new):
    """A cell-centre profile on n cells of [−h, 0] carried to n_new cells (linear
    interpolation through ρ(−h) = 1 and ρ(0) = surface_value)."""
    z, _ = _cells(h, rho.size)
    zz = np.concatenate([[-h], z, [0.0]])
    rr = np.concatenate([[1.0], rho, [surface_value(rho)]])
    return np.interp(_cells(h, n_new)[0], zz, rr)


def relax_layer(
    delta: float,
    h: float,
    dz: float,
    t_end: float,
    *,
    solver="euler",
    dt=0.0,
    tol=1e-6,
    quiet=True,
    storage=None,
    info=None,
    initial="fluid",
    ctx=None,
):
    """Relax a 1D layer −h<z<0 (ρ(−h)=1, ρ_z(0)=0) for a fixed time; return
    (J/μ, ρ(0), final, track). No relaxation check: the `stationary-flow` scene runs
    until relaxed and measures what is left."""
    n = int(round(h / dz))
    grid = pde.CartesianGrid([[-h, 0.0]], n)
    eq = OrderParameterPDE(delta=delta)
    state = eq.initial_state(grid, initial)
    if ctx is not None:
        state = initial_state_or(ctx, state)  # continuation sweeps
    track_data: list = []
    track = pde.trackers.CallbackTracker(
        lambda s, t: track_data.append((t, _flux(s.data, h))), interrupts=t_end / 50
    )
    args = _solver_args(solver, eq, grid, dt, tol)
    final, _ = simulate(
        eq, state, t_end, trackers=[track], quiet=quiet, storage=storage, info=info, **args
    )
    return _flux(final.data, h), surface_value(final.data), final, track_data


class _Stationary:
    """The stationary state of the discrete equations nearest to a profile (Newton)."""

    def __init__(self, eq, grid, h, rho):
        fp, info = eq.stationary_state(pde.ScalarField(grid, rho))
        r = fp.data
        self.rho = r
        self.info = info
        self.ok = bool(info["converged"]) and bool(np.all((r > -1e-9) & (r < 1 + 1e-9)))
        self.gamma = float(info["decay_rate"])
        self.J = _flux(r, h) if self.ok else math.nan
        self.rho0 = surface_value(r) if self.ok else math.nan


def _sequence(delta, h, n, rho):
    """Discrete stationary states on n, 2n, 4n cells from the profile `rho` (n cells):
    (list of _Stationary, J estimate, ρ(0) estimate) for the grid error."""
    states = []
    guess = rho
    for k in range(3):
        nk = n * 2**k
        grid = pde.CartesianGrid([[-h, 0.0]], nk)
        st = _Stationary(
            OrderParameterPDE(delta=delta),
            grid,
            h,
            guess if k == 0 else _resample(states[-1].rho, h, nk),
        )
        states.append(st)
        if not st.ok:
            return states, None, None
    return (
        states,
        richardson_three_level([s.J for s in states], noise=1e-13 * h**3),
        richardson_three_level([s.rho0 for s in states], noise=1e-13),
    )


class _RelaxationMonitor(TrackerBase):
    """Records J/μ(t), ρ(0)(t); from `t_min` on, judges at every interrupt whether the
    run has relaxed (``judge``) and then ends it (FinishedSimulation)."""

    def __init__(self, h, judge, t_min, records, interrupts):
        super().__init__(interrupts=interrupts)
        self.h, self.judge, self.t_min, self.records = h, judge, t_min, records
        self.verdict = None

    def handle(self, field, t):
        rho = np.array(field.data)
        if not self.records or t > self.records[-1][0]:
            self.records.append((float(t), _flux(rho, self.h), surface_value(rho)))
        if t >= self.t_min - 1e-9:
            self.verdict = self.judge(rho, t)
            if self.verdict["relaxed"]:
                raise FinishedSimulation("relaxed")


def _judge_factory(eq, grid, h, records, *, t_origin, t_min_len, tol_J, tol_r, t_max_len):
    """judge(rho, t) → dict: Newton's nearest stationary state, its decay rate, the change
    of J/μ and ρ(0) still to come, the regime of the recorded history, relaxed or not."""

    def judge(rho, t):
        st = _Stationary(eq, grid, h, rho)
        J, r0 = _flux(rho, h), surface_value(rho)
        out = {
            "t": float(t),
            "stationary": st,
            "relaxed": False,
            "remaining_J": math.nan,
            "remaining_rho0": math.nan,
            "decay_rate": st.gamma,
            "regime": None,
        }
        if not st.ok or not st.info["first_step"] <= 0.1:
            out["reason"] = (
                "the state is not yet near a stationary state of the discrete "
                f"equations (Newton from it: first step {st.info['first_step']:.3g}, "
                f"converged {st.info['converged']})"
            )
            return out
        out["remaining_J"], out["remaining_rho0"] = abs(J - st.J), abs(r0 - st.rho0)
        if not st.gamma > 0:
            out["reason"] = (
                f"the nearest stationary state is linearly unstable (largest growth "
                f"rate {-st.gamma:.3g})"
            )
            return out
        t_arr = np.array([r[0] for r in records])
        verdict = classify_regime(
            t_arr,
            {"flux_over_mu": [r[1] for r in records], "rho_surface": [r[2] for r in records]},
            timescale=1.0 / st.gamma,
            min_timescales=3.0,
        )
        out["regime"] = verdict
        missing = []
        if t - t_origin < t_min_len - 1e-9:
            missing.append(f"run length {t - t_origin:.4g} < its minimum {t_min_len:.4g}")
        if out["remaining_J"] > tol_J:
            missing.append(f"J/μ will still change by {out['remaining_J']:.3g} > {tol_J:.3g}")
        if out["remaining_rho0"] > tol_r:
            missing.append(f"ρ(0) will still change by {out['remaining_rho0']:.3g} > {tol_r:.3g}")
        if verdict.label != "steady":
            missing.append(f"regime {verdict.label}: {verdict.reason}")
        out["relaxed"] = not missing
        out["reason"] = "; ".join(missing)
        if missing and t - t_origin >= t_max_len - 1e-9:
            out["reason"] = f"not relaxed at the cap t_max={t_max_len:g}: " + out["reason"]
        return out

    return judge


def _relax_until_steady(
    delta,
    h,
    n,
    state_data,
    p,
    ctx,
    *,
    t_start,
    t_min_len,
    tol_J,
    tol_r,
    records,
    quiet,
    storage=None,
    info=None,
    use_ctx=False,
):
    """One run on n cells from `state_data` until relaxed (≥ t_min_len, ≤ t_max)."""
    grid = pde.CartesianGrid([[-h, 0.0]], n)
    eq = OrderParameterPDE(delta=delta)
    state = pde.ScalarField(grid, state_data, label="rho")
    if use_ctx:
        state = initial_state_or(ctx, state)  # continuation sweeps
    t_max_len = max(p["t_max"], t_min_len)
    judge = _judge_factory(
        eq,
        grid,
        h,
        records,
        t_origin=t_start,
        t_min_len=t_min_len,
        tol_J=tol_J,
        tol_r=tol_r,
        t_max_len=t_max_len,
    )
    every = max(p["t_end"] / 50, 1e-3)
    monitor = _RelaxationMonitor(
        h, judge, t_start + t_min_len, records, interrupts=ConstantInterrupts(every, t_start)
    )
    f = (n / int(round(h / p["dz"]))) ** -2  # dt, tol ∝ dz² relative to the user's dz
    args = _solver_args(p["solver"], eq, grid, p["dt"] * f, p["tol"] * f)
    final, sinfo = simulate(
        eq,
        state,
        t_start + t_max_len,
        t_start=t_start,
        trackers=[monitor],
        quiet=quiet,
        storage=storage,
        info=info,
        store_interval=p["t_end"] / 100 if storage is not None else None,
        **args,
    )
    t_final = (
        float(sinfo.get("controller", {}).get("t_final", t_start + t_max_len))
        if isinstance(sinfo, dict)
        else t_start + t_max_len
    )
    rho = np.array(final.data)
    if not records or t_final > records[-1][0] + 1e-12:
        records.append((t_final, _flux(rho, h), surface_value(rho)))
    verdict = monitor.verdict
    if verdict is None or abs(verdict["t"] - t_final) > 1e-9:
        verdict = judge(rho, t_final)
    return rho, t_final, verdict, eq, grid


def _branch_of(st, lower, upper, tol=1e-7):
    """Which stationary state the discrete stationary state `st` is."""
    if not st.ok:
        return "none"
    if lower is not None and lower.ok and np.max(np.abs(st.rho - lower.rho)) <= tol:
        return "lower"
    if np.max(np.abs(1.0 - st.rho)) <= tol:
        return "solid"
    if upper is not None and upper.ok and np.max(np.abs(st.rho - upper.rho)) <= tol:
        return "upper"
    return "other"


_BRANCH_TEXT = {
    "solid": "the static solid state ρ≡1 (J=0), linearly stable here",
    "upper": "the unstable upper branch of the stationary flows",
    "other": "a stationary state that is not the stable flowing branch",
    "none": "no stationary state (the run had not approached one)",
}


@scene(
    "stationary-flow",
    "chute layer relaxed to its stationary flow; J/μ and ρ(0) vs theory",
    defaults=dict(
        delta=1.1,
        h=6.0,
        dz=0.1,
        t_end=300.0,
        t_max=3000.0,
        relax_frac=0.2,
        initial="fluid",
        solver="euler",
        dt=0.0,
        tol=1e-7,
        refine=True,
    ),
    quick=dict(t_end=200.0),
    figure="Fig. h_j",
    caption="Thickness of the stationary flow h as a function of "
    "supplied granular flux J/μ at several δ.",
    paper="J/μ = ∫z²(1−ρ)dz of the stationary solution (lower branch stable)",
    limits=dict(
        delta=Limit(0.5, 100.0, low_inclusive=False, why="no stationary flow exists for δ ≤ ½"),
        h=Limit(0.0, 200.0, low_inclusive=False, why="layer thickness"),
        dz=Limit(
            0.0, 1.0, low_inclusive=False, why="the order parameter varies on the scale l = 1"
        ),
        t_max=Limit(0.0, 1e6, low_inclusive=False, why="cap of the run length (per run)"),
        relax_frac=Limit(
            0.0,
            1.0,
            low_inclusive=False,
            why="remaining relaxation allowed, as a fraction of the grid error",
        ),
        **_TIME,
    ),
    coverage=[
        CoveragePoint(dict(delta=0.7, h=8.0, t_end=20.0), label="delta=0.7,h=8 fluid start"),
        CoveragePoint(dict(delta=1.1, t_end=20.0, refine=False), label="delta=1.1,h=6"),
        CoveragePoint(
            dict(delta=0.999999, h=4.0, t_end=20.0, refine=False), label="delta=1-1e-6,h=4"
        ),
        CoveragePoint(
            dict(delta=3.0, h=1.1118, dz=0.02), slow=True, label="delta=3,h=1.1118 (near onset)"
        ),
        CoveragePoint(
            dict(delta=0.7, h=4.9310, t_end=20.0), slow=True, label="delta=0.7,h=1.01h_s"
        ),
        CoveragePoint(
            dict(delta=1.5, h=2.2437, dz=0.05, t_end=20.0), slow=True, label="delta=1.5,h=1.01h_c"
        ),
        CoveragePoint(dict(delta=0.55, h=10.0, t_end=50.0), slow=True, label="delta=0.55,h=10"),
        CoveragePoint(
            dict(delta=3.0, h=1.1218, dz=0.02, t_end=50.0, refine=False),
            slow=True,
            label="delta=3,h=1.01h_c",
        ),
    ],
)
def stationary_flow_scene(p, ctx):
    """Relax the layer from `initial` until it has relaxed (t ≥ t_end, and ≥ 3 relaxation
    times, and the change still to come below relax_frac × the grid error), capped at
    t_max; with refine, continue on dz/2 from the relaxed state. Verdicts: J/μ and ρ(0)
    against the stable branch of the stationary theory."""
    from ..theory import stationary_profiles

    _check_solver(p["solver"])
    if p["initial"] not in INITIAL:
        raise ParameterError(f"initial={p['initial']!r} unknown; allowed: {', '.join(INITIAL)}")
    delta, h, dz, t_end = p["delta"], p["h"], p["dz"], p["t_end"]
    n = int(round(h / dz))
    if n < 8:
        raise ParameterError(f"h/dz = {h / dz:.3g}: the layer needs at least 8 cells; decrease dz")
    if 4 * n > MAX_CELLS:
        raise ParameterError(f"h/dz = {n} cells: the grid-error states need 4·h/dz <= {MAX_CELLS}")
    if p["t_max"] < t_end:
        raise ParameterError(
            f"t_max={p['t_max']:g} must be >= t_end={t_end:g} (t_end is the "
            "minimum run length, t_max its cap)"
        )
    profiles = list(stationary_profiles(delta, h))
    stable = [s for s in profiles if s.stable]
    if not stable:
        raise ParameterError(
            f"h={h:g} has no stationary flow at delta={delta:g} (h must exceed the existence "
            f"thickness h_s(δ), Eq. hmin)"
        )
    low = stable[0]
    up = next((s for s in profiles if not s.stable), None)
    J_th, rho0_th = float(low.flux_over_mu), float(low.rho_surface)
    J_th_err = abs(J_th) * float(low.error_estimate)
    rho0_th_err = 1e-12 + abs(rho0_th) * float(low.error_estimate)

    # the stable branch of the discrete equations on n, 2n, 4n cells: its decay rate sets
    # the relaxation time, its grid error the relaxation tolerance
    zc = _cells(h, n)[0]
    lower_seq, J_grid, r_grid = _sequence(delta, h, n, np.interp(zc, low.z, low.rho))
    lower = lower_seq[0]
    upper = None
    if up is not None:
        grid_n = pde.CartesianGrid([[-h, 0.0]], n)
        upper = _Stationary(OrderParameterPDE(delta=delta), grid_n, h, np.interp(zc, up.z, up.rho))
    if J_grid is None or not lower.ok or not lower.gamma > 0:
        raise ParameterError(
            "the stable stationary state of the discrete equations was not found "
            f"(delta={delta:g}, h={h:g}, dz={dz:g}): h is probably within the "
            "grid error of the existence thickness h_s; decrease dz or increase h"
        )
    gamma = lower.gamma
    t_relax = 1.0 / gamma
    t_min = max(t_end, 3.0 * t_relax)
    feasible = t_min <= p["t_max"]
    rf = p["relax_frac"]
    result = {
        "flux_over_mu_theory": J_th,
        "rho_surface_theory": rho0_th,
        "decay_rate": gamma,
        "relaxation_time": t_relax,
        "t_max": p["t_max"],
    }

    eq0 = OrderParameterPDE(delta=delta)
    grid0 = pde.CartesianGrid([[-h, 0.0]], n)
    init = eq0.initial_state(grid0, p["initial"]).data
    records: list = []
    info = run_info(ctx.scene_name, p)
    if feasible:
        rho, t_fin, verdict, eq, grid = _relax_until_steady(
            delta,
            h,
            n,
            init,
            p,
            ctx,
            t_start=0.0,
            t_min_len=t_min,
            tol_J=rf * J_grid.error_of(0) + 1e-13 * h**3,
            tol_r=rf * r_grid.error_of(0) + 1e-13,
            records=records,
            quiet=ctx.quiet,
            storage=_storage(ctx),
            info=info,
            use_ctx=True,
        )
    else:  # relaxing needs longer than the cap: show the dynamics up to t_end only
        p_short = dict(p, t_max=t_end)
        rho, t_fin, verdict, eq, grid = _relax_until_steady(
            delta,
            h,
            n,
            init,
            p_short,
            ctx,
            t_start=0.0,
            t_min_len=t_end,
            tol_J=0.0,
            tol_r=0.0,
            records=records,
            quiet=ctx.quiet,
            storage=_storage(ctx),
            info=info,
            use_ctx=True,
        )
        verdict = dict(
            verdict,
            relaxed=False,
            reason=f"the stable branch relaxes at the rate γ={gamma:.3g} (time "
            f"{t_relax:.3g}): relaxing needs t ≥ 3/γ = {3 * t_relax:.3g} > t_max="
            f"{p['t_max']:g}; raise t_max (the run stopped at t_end={t_end:g})",
        )
    st = verdict["stationary"]
    branch = _branch_of(st, lower, upper)
    level, levels_run = (
        0,
        [
            {
                "dz": h / n,
                "t_final": t_fin,
                "relaxed": verdict["relaxed"],
                "flux_over_mu": _flux(rho, h),
                "rho_surface": surface_value(rho),
                "remaining_flux": verdict["remaining_J"],
                "remaining_rho_surface": verdict["remaining_rho0"],
                "reason": verdict.get("reason", ""),
            }
        ],
    )
    final_rho, final_n = rho, n
    if p["refine"] and verdict["relaxed"] and branch == "lower":
        # continue on dz/2 from the relaxed state (the time axis continues)
        rho2, t_fin2, verdict2, _, _ = _relax_until_steady(
            delta,
            h,
            2 * n,
            _resample(rho, h, 2 * n),
            p,
            ctx,
            t_start=t_fin,
            t_min_len=0.0,
            tol_J=rf * J_grid.error_of(1) + 1e-13 * h**3,
            tol_r=rf * r_grid.error_of(1) + 1e-13,
            records=records,
            quiet=True,
        )
        st2 = verdict2["stationary"]
        branch2 = (
            "lower"
            if (st2.ok and np.max(np.abs(st2.rho - lower_seq[1].rho)) <= 1e-7)
            else _branch_of(st2, None, None)
        )
        levels_run.append(
            {
                "dz": h / (2 * n),
                "t_final": t_fin2,
                "relaxed": verdict2["relaxed"],
                "flux_over_mu": _flux(rho2, h),
                "rho_surface": surface_value(rho2),
                "remaining_flux": verdict2["remaining_J"],
                "remaining_rho_surface": verdict2["remaining_rho0"],
                "reason": verdict2.get("reason", ""),
            }
        )
        level, verdict, branch, final_rho, final_n = 1, verdict2, branch2, rho2, 2 * n
    elif p["refine"]:
        result["refine_note"] = "the run on dz/2 was skipped: the run on dz " + (
            "did not relax" if not verdict["relaxed"] else f"ended on branch {branch!r}"
        )

    # grid error of the state the run is on: its discrete stationary states on n, 2n, 4n
    if branch == "lower":
        Jg, rg = J_grid, r_grid
    elif st.ok:
        _, Jg, rg = _sequence(delta, h, n, st.rho)
    else:
        Jg = rg = None
    run = levels_run[-1]
    J, rho0 = run["flux_over_mu"], run["rho_surface"]
    grid_J = Jg.error_of(level) if Jg is not None else math.nan
    grid_r = rg.error_of(level) if rg is not None else math.nan
    err_J = grid_J + run["remaining_flux"]
    err_r = grid_r + run["remaining_rho_surface"]
    reason = "" if verdict["relaxed"] else "not relaxed: " + verdict.get("reason", "")
    regime = verdict.get("regime")
    result.update(
        flux_over_mu=J,
        rho_surface=rho0,
        branch=branch,
        branch_reason=""
        if branch == "lower"
        else f"the run ended on {_BRANCH_TEXT.get(branch, branch)}, not on the stable flowing branch "
        f"(J/μ={J_th:.6g}, ρ(0)={rho0_th:.4g}) of the theory; initial state {p['initial']!r}",
        relaxed=bool(verdict["relaxed"]),
        relaxation_error=run["remaining_flux"],
        rho_surface_relaxation_error=run["remaining_rho_surface"],
        grid_error=grid_J,
        rho_surface_grid_error=grid_r,
        measured_order=Jg.order if Jg is not None else math.nan,
        rho_surface_measured_order=rg.order if rg is not None else math.nan,
        run_length=run["t_final"],
        runs=levels_run,
        regime=(regime.label if regime is not None else "undetermined"),
        regime_reason=(regime.reason if regime is not None else verdict.get("reason", "")),
        error_estimate=err_J,
        rho_surface_error_estimate=err_r,
        error_note=(
            "grid: Richardson over the discrete stationary states on dz, dz/2, dz/4 with "
            "the measured order (×1.25); relaxation: the change of J/μ still to come, "
            "from the stationary state nearest to the final state (Newton); no time-step "
            "error in a stationary state"
        ),
    )
    if len(levels_run) > 1:
        result.update(
            flux_over_mu_coarse=levels_run[0]["flux_over_mu"],
            rho_surface_coarse=levels_run[0]["rho_surface"],
        )
    result["error_vs_theory"] = abs(J - J_th)
    src = "theory.stationary_profiles (stable, lower branch)"
    recJ = check(
        "flux_over_mu",
        J,
        J_th,
        err_J,
        reference_error=J_th_err,
        source=src,
        reason=reason,
        floor=1e-12 * h**3,
    )
    recr = check(
        "rho_surface",
        rho0,
        rho0_th,
        err_r,
        reference_error=rho0_th_err,
        source=src,
        reason=reason,
        floor=1e-12,
    )
    for rec in (recJ, recr):
        if branch != "lower" and rec["status"] == "disagrees":
            rec["reason"] += "; " + result["branch_reason"]
    attach_checks(result, recJ, recr)

    zf = _cells(h, final_n)[0]

    def draw(fig, axes):
        a1, a2 = axes
        a1.plot(final_rho, zf, label="relaxed (py-pde)")
        for s in profiles:
            a1.plot(
                s.rho,
                s.z,
                "--" if s.stable else ":",
                label=("stable" if s.stable else "unstable") + " stationary solution",
            )
        a1.set(xlabel="ρ", ylabel="z (grain sizes l)", title=f"δ={delta:g}, h={h:g}")
        a1.legend(fontsize=7)
        t = [r[0] for r in records]
        a2.plot(t, [r[1] for r in records], label="J/μ(t)")
        a2.axhline(J_th, color="k", ls="--", label="theory (lower branch)")
        a2.set(xlabel="t (τ)", ylabel="J/μ  (l³)")
        a2.legend(fontsize=7)

    ctx.save_figure("stationary_flow.png", draw, ncols=2, figsize=(9, 3.4))
    return result


# ----------------------------------------------------------------------------------
@scene(
    "work-precision-order-parameter",
    "front speed error against V=(1-2δ)/√2 vs wall time, per solver and dz",
    defaults=dict(
        delta=0.3,
        L=60.0,
        t_end=20.0,
        dzs=[0.5, 0.25, 0.125],
        solvers=list(SOLVERS),
        tol=1e-3,
    ),
    quick=dict(dzs=[0.5, 0.25]),
    limits=dict(
        delta=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        L=Limit(0.0, 1e4, low_inclusive=False),
        t_end=Limit(0.0, 1e4, low_inclusive=False),
        dzs=Limit(0.01, 1.0),
        tol=Limit(0.0, 0.1, low_inclusive=False, why="tolerance of the adaptive solvers at dz=1"),
    ),
    figure="(work–precision)",
    caption="Error of the 1D front speed against the closed form V=(1−2δ)/√2 vs the wall "
    "time of the run, per solver (fixed-step Euler at 0.9·dz²/2, adaptive RKF45 and SciPy "
    "BDF with tolerance tol·dz²) and grid spacing dz; each run in a warm process (one short "
    "run per solver first: kernel loading and py-pde's compilation, recorded as warmup_s).",
)
def work_precision_order_parameter(p, ctx):
    """Each point one front run (:func:`run_front`) at dz with one solver: its fitted
    speed against the closed form, and the wall time of the run in a warm process. A
    short run per solver before the clock runs loads the fused loop's cached kernel
    (Euler) or compiles py-pde's stepper and right-hand side (RK, SciPy); its time is
    each row's ``warmup_s``."""
    for s in p["solvers"]:
        _check_solver(s)
    delta, L, t_end = p["delta"], p["L"], p["t_end"]
    _front_travel_check(dict(p, dz=min(p["dzs"]), refine=False))
    V = (1 - 2 * delta) / math.sqrt(2)
    ref = "closed form V=(1−2δ)/√2 (Sec. II)"
    dzs = sorted((float(d) for d in p["dzs"]), reverse=True)
    rows = []
    for solver in p["solvers"]:
        # one short run per solver before the clock runs: it loads the fused loop's cached
        # kernel (Euler) or compiles py-pde's stepper and the right-hand side (RK, SciPy),
        # so every point is the cost of a solve in a warm process; the warm-up is recorded
        t0 = time.perf_counter()
        run_front(delta, L, dzs[0], min(t_end, 2.0), solver=solver, tol=p["tol"] * dzs[0] ** 2)
        warmup = time.perf_counter() - t0
        for dz in dzs:
            t0 = time.perf_counter()
            v, fit, _, _ = run_front(delta, L, dz, t_end, solver=solver, tol=p["tol"] * dz**2)
            wall = time.perf_counter() - t0
            rows.append(
                {
                    "scheme": "first-order upwind / second-order Laplacian",
                    "solver": solver,
                    "resolution": dz,
                    "wall_s": wall,
                    "error": abs(v - V),
                    "reference": ref,
                    "fit_uncertainty": fit,
                    "warmup_s": warmup,
                }
            )

    def draw(fig, ax):
        from ..plotting import draw_work_precision

        draw_work_precision(
            ax,
            rows,
            ylabel="|V − (1−2δ)/√2|  (l/τ)",
            title=f"OP front speed, δ={delta:g}, t_end={t_end:g}",
        )

    ctx.save_figure("work_precision_order_parameter.png", draw, figsize=(5.5, 4))
    return {
        "work_precision": rows,
        "front_speed_theory": V,
        "error_estimate": 0.0,
        "error_estimate_of": "the reference speed (closed form); the errors are measured "
        "against it",
    }
