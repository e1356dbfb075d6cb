"""Scenes of the shallow chute (Sec. III B–D): the A–h system of Eqs. (A1), (conser).

chute-flux       1D chute fed by a fixed influx J: steady flow or periodic avalanches,
                 with sweep=1 the hysteresis in J and T0(J)             Fig. aval_fl
avalanche-1d     1D evolution of a localized perturbation: downhill or uphill avalanche,
                 front speeds                                           Fig. 7
velocity-gap     uphill front speed vs δ and its cutoff V0 (the travelling-wave
                 fold, beside the threshold of long runs at three resolutions) Fig. 9
avalanche-2d     2D triangular (preset triangular) or uphill (preset uphill) avalanche,
                 opening angle, front speeds, grey-coded h snapshots    Figs. 4, 5
opening-angle    ψ(δ) of triangular avalanches (β=0.25, α=0.015)        inset of Fig. stab
transition-line  triangular/uphill boundary h(δ) from 1D runs vs the α→0 lines
                 of App. B (Eqs. int6, hd), with h_c and h_s            Figs. stab, 8
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")

import pde  # noqa: E402
from pde.trackers.interrupts import ConstantInterrupts  # noqa: E402

from trackers import AvalancheTracker, FrontTracker  # noqa: E402
from trackers.front import fit_speed  # noqa: E402

from ..analysis import attach_checks, check, classify_regime, richardson_error  # noqa: E402
from ..closures import growth_rate  # noqa: E402
from ..errors import ParameterError, SimulationBlowUp, check_positive, check_range  # noqa: E402
from ..parallel import parallel_map  # noqa: E402
from ..pdes.shallow_chute import ShallowChutePDE  # noqa: E402
from ..runner import initial_state_or, run_info, simulate  # noqa: E402
from ..theory.chute import (  # noqa: E402
    HD_DELTA_MIN,
    transition_thickness,
    uphill_front_amplitude,
    velocity_gap_small_alpha,
)
from ..theory.travelling_front import (  # noqa: E402
    uphill_front,
    uphill_front_existence_limit,
    uphill_front_existence_line,
)
from .registry import CoveragePoint, Limit, scene  # noqa: E402

PRESETS_2D = {
    # dt at the paper's grid (dx = 1/3); the uphill avalanche piles up h ≈ 26 at its front,
    # which needs half the step for the advective CFL condition
    "triangular": dict(
        alpha=0.15,
        beta=0.25,
        delta=1.2,
        h0=3.0,
        t_end=250.0,
        dt=0.025,
        snapshots=(50.0, 200.0, 250.0),
    ),  # Fig. 4, point A of Fig. stab
    "uphill": dict(
        alpha=0.05,
        beta=0.25,
        delta=1.07,
        h0=5.5,
        t_end=180.0,
        dt=0.0125,
        snapshots=(40.0, 100.0, 180.0),
    ),  # Fig. 5, point B of Fig. stab
}


def _thickness_copy(state):
    """The thickness field h of an A–h state (a module-level function: trackers built on
    it can be rebuilt when a stored run is resumed)."""
    return state[1].data.copy()


def _max_finite(values):
    finite = [v for v in values if np.isfinite(v)]
    return max(finite) if finite else math.nan


def _safe_dt(dt, dx, dim, alpha=None, h_max=None):
    """dt limited by 0.9 × the diffusion limit dx²/(2·dim). (The advective CFL condition is
    checked during the run by ShallowChutePDE.check_state; see `_simulate_retry`.)"""
    return min(dt, 0.9 * dx * dx / (2 * dim))


def _simulate_retry(eq, state, t_end, *, dt, retries=3, **kw):
    """`simulate`, retried with dt/2 (up to `retries` times) when the run stops with an
    advective CFL violation or a NaN. Returns (final, info, dt_used)."""
    for k in range(retries + 1):
        try:
            final, info = simulate(eq, state, t_end, dt=dt, **kw)
            return final, info, dt
        except SimulationBlowUp as err:
            if k == retries or not ("CFL" in str(err) or "finite" in str(err)):
                raise
            dt /= 2
            for tr in kw.get("trackers", ()):
                _reset_tracker(tr)
    raise AssertionError  # pragma: no cover


def _reset_tracker(tr):
    for name in ("times", "positions", "values", "events", "data"):
        if isinstance(getattr(tr, name, None), list):
            getattr(tr, name).clear()
    if hasattr(tr, "open_event"):
        tr.open_event = None
        tr._last = None


# The A–h runs are first order in dx (donor-cell upwind fluxes). Measured against the
# exact travelling front (SciPy BVP): uphill front speed errors 3.4e-2, 2.1e-2, 1.1e-2,
# 6.1e-3 at dx = 2, 1, 0.5, 0.25 (scripts/studies/work_precision_chute.py). So a run at dx/2
# differs from the run at dx by about *half* the latter's error: the error estimate of a
# value computed at dx from the same computation at dx/2 is 2·|Δ| (Richardson, order 1).
UPWIND_ORDER = 1
# Richardson estimates from three resolutions (`richardson3`) are widened by this factor:
# the measured orders rise towards 1 from below (the uphill threshold of velocity-gap:
# 0.94, 0.98, 0.99, 1.0 from dx = 2 … 0.125; notes/shallow-chute.md), so the differences
# beyond the finest run shrink a little less than the measured order says
RICHARDSON_SAFETY = 1.25
# the order of the fold of the uphill fronts in dx (velocity-gap's threshold in δ: 0.94,
# 0.98, 0.99, 1.0; transition-line's in h: 1.0, 1.0 (stab, bump), 1.0, 1.0 (Fig. 8,
# front)): a conservative value for Richardson estimates from two resolutions
FRONT_FOLD_ORDER = 0.9


def _error_from_finer(value, finer, order=UPWIND_ORDER):
    """Error estimate of `value` (at dx) from the same quantity at dx/2 (Richardson)."""
    return abs(value - finer) * 2**order / (2**order - 1)


# --- 1D avalanche from a localized perturbation ---------------------------------------


def _before_exit(t, xu, xd, L, margin):
    """Mask of the samples before the downhill front leaves the chute: the first sample
    with xd >= L − margin, or where xd jumps back from near the end (the last crossing of
    the profile then is the rear edge), ends the valid track."""
    ok = np.isfinite(xu) & np.isfinite(xd)
    stop = len(t)
    for i in range(len(t)):
        if not np.isfinite(xd[i]):
            continue
        if xd[i] >= L - margin or (
            i > 0
            and np.isfinite(xd[i - 1])
            and xd[i] < xd[i - 1] - 2.0
            and xd[i - 1] > L - 4 * margin
        ):
            stop = i
            break
    ok[stop:] = False
    return ok


def _front_run_1d(
    *,
    delta,
    h0,
    alpha,
    beta,
    alpha_bar,
    L,
    dx,
    dt,
    t_end,
    x0,
    bump,
    width,
    level,
    storage=None,
    info=None,
    quiet=True,
    n_snap=0,
    v_min=0.05,
):
    """Run the 1D A–h system from a static layer with a bump of A at x0; measure fronts.

    Returns dict: kind ('uphill' | 'downhill' | 'none'), uphill_front_speed (>0: the rear
    edge of the fluidized region moves uphill), downhill_front_speed, their fit
    uncertainties, snapshots (times, x, h profiles) and the model. A rear edge climbing
    slower than `v_min` (or than 3× its fit uncertainty) counts as not moving (at small α
    the slowest uphill fronts are slower than the default 0.05: lower it there).
    """
    N = int(round(L / dx))
    eq = ShallowChutePDE(alpha=alpha, beta=beta, delta0=delta, alpha_bar=alpha_bar)
    grid = ShallowChutePDE.make_grid(L, N)
    state = eq.initial_state(grid, h0, bump_amplitude=bump, bump_position=x0, bump_width=width)
    dt = _safe_dt(dt, grid.discretization[0], 1)
    interval = max(t_end / 200, dt)
    up = FrontTracker(level, field=0, which="first", interrupts=interval)
    dn = FrontTracker(level, field=0, which="last", interrupts=interval)
    trackers = [up, dn]
    snaps = None
    if n_snap:
        snaps = pde.trackers.DataTracker(
            _thickness_copy, interrupts=list(np.linspace(0, t_end, n_snap + 1)[1:])
        )
        trackers.append(snaps)
    _, _, dt = _simulate_retry(
        eq, state, t_end, dt=dt, trackers=trackers, storage=storage, info=info, quiet=quiet
    )
    t = np.asarray(up.times)
    xu = np.asarray(up.positions)
    xd = np.asarray(dn.positions)
    margin = max(20.0, 4 * width)
    # the uphill edge is followed until it reaches the top of the chute (then the
    # fluidized region has invaded the whole layer above x0: uphill, whatever the fit of a
    # short track says); the downhill front until it leaves at the bottom
    top = np.isfinite(xu) & (xu <= margin)
    t_top = float(t[top][0]) if top.any() else math.inf
    t_fit = 0.2 * min(t_end, t_top)
    ok_u = np.isfinite(xu) & (xu > margin) & (t > t_fit) & (t < t_top)
    ok_d = _before_exit(t, xu, xd, L, margin) & (t > 0.2 * t_end)
    vu = vd = eu = ed = math.nan
    if ok_u.sum() >= 8:
        vu, eu = fit_speed(t[ok_u], -xu[ok_u], 0.5)
    if ok_d.sum() >= 8:
        vd, ed = fit_speed(t[ok_d], xd[ok_d], 0.5)
    if top.any():
        kind = "uphill"
    elif ok_u.sum() < 8:
        kind = "none"  # the perturbation decayed (no fluidized region left to follow)
    else:
        kind = "uphill" if np.isfinite(vu) and vu > max(v_min, 3 * eu) else "downhill"
    out = dict(
        kind=kind,
        uphill_front_speed=vu,
        uphill_front_speed_error=eu,
        downhill_front_speed=vd,
        downhill_front_speed_error=ed,
        dt=dt,
        dx=grid.discretization[0],
    )
    if snaps is not None:
        out["snapshots"] = (list(snaps.times), grid.axes_coords[0], list(snaps.data))
    return out


_FRONT_DEFAULTS = dict(
    h0=5.5,
    alpha=0.05,
    beta=0.25,
    alpha_bar=0.0,
    L=800.0,
    dx=0.5,
    dt=0.01,
    t_end=200.0,
    x0=300.0,
    bump=1.0,
    bump_width=5.0,
    level=0.1,
    v_min=0.05,
)


def _app_c_check(p):
    """The App. C small-α prediction (Eqs. V4, v5, delta3) at the scene's α, β, h0, or why
    it does not apply (the paper's α=0.05, h0=5.5 is far outside its range, NOTES 6;
    scripts/studies/velocity_gap_small_alpha.py compares it with simulations where it applies)."""
    try:
        c = velocity_gap_small_alpha(p["alpha"], p["beta"], p["h0"])
    except ParameterError as err:
        return {"applicable": False, "reason": str(err)}
    return {
        "applicable": True,
        "V0": c["V0"],
        "delta_threshold": c["delta_threshold"],
        "validity_parameter": c["validity_parameter"],
    }


def _front_point(kw):
    """One 1D front run (module level, so that Dask workers can run it)."""
    return _front_run_1d(**kw)


def _front_kwargs(p, **over):
    kw = dict(
        delta=p.get("delta"),
        h0=p.get("h0"),
        alpha=p["alpha"],
        beta=p["beta"],
        alpha_bar=p["alpha_bar"],
        L=p["L"],
        dx=p["dx"],
        dt=p["dt"],
        t_end=p["t_end"],
        x0=p["x0"],
        bump=p["bump"],
        width=p["bump_width"],
        level=p["level"],
        v_min=p.get("v_min", 0.05),
    )
    kw.update(over)
    return kw


FOLD_WINDOW = 100.0  # W: the speed is compared over consecutive windows of this length
FOLD_SAMPLE = 2.0  # sampling interval of the rear edge

#: accuracy of the travelling-wave BVP speed (uphill_front, X=150, n=1500, tol=1e-6): its
#: change on a 2× longer domain with 2× the points and tol=1e-8 is ≤ 1.3e-7 at the four
#: coverage points of avalanche-1d (notes/shallow-chute.md)
BVP_SPEED_ERROR = 1e-6

_A1D_LIMITS = dict(
    delta=Limit(0.0, 3.0),
    h0=Limit(0.0, 100.0, low_inclusive=False),
    alpha=Limit(0.0, 10.0, low_inclusive=False),
    beta=Limit(0.0, 100.0),
    alpha_bar=Limit(0.0, 10.0),
    L=Limit(50.0, 1e5),
    dx=Limit(0.05, 4.0, why="the error needs runs at 2·dx and dx/2"),
    dt=Limit(0.0, 1.0, low_inclusive=False, why="also ≤ 0.9 dx²/2 (capped there)"),
    t_end=Limit(0.0, 1e6, low_inclusive=False),
    x0=Limit(0.0, 1e5),
    bump=Limit(0.0, 10.0, low_inclusive=False),
    bump_width=Limit(0.5, 50.0),
    level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
    v_min=Limit(0.0, 10.0),
    speed_t_max=Limit(4 * FOLD_WINDOW, 1e6),
    window=Limit(100.0, 1e5),
)


@scene(
    "avalanche-1d",
    "1D avalanche from a localized perturbation: downhill or uphill, front speeds",
    defaults=dict(delta=1.07, **_FRONT_DEFAULTS, speed_t_max=5000.0, window=300.0),
    quick=dict(L=600.0, dx=1.0, dt=0.02, t_end=150.0),
    limits=_A1D_LIMITS,
    coverage=[
        CoveragePoint(dict(), quick=True, label="delta=1.07,h0=5.5 (Fig. 7b)"),
        CoveragePoint(dict(h0=5.9), quick=True, label="h0=5.9 just below h_c=5.94 (delta=1.07)"),
        CoveragePoint(
            dict(alpha=0.1, delta=1.0, h0=9.5),
            quick=True,
            label="alpha=0.1,delta=1,h0=9.5: large α h² advection (9)",
        ),
        CoveragePoint(
            dict(delta=1.1, h0=4.95),
            quick=True,
            label="delta=1.1,h0=4.95: just below h_c=4.97, 2 % above the fold",
        ),
    ],
    figure="Fig. 7",
    caption="1D evolution of a localized perturbation in a long shallow chute for two values "
    "of δ, (a) δ=1.02; (b) δ=1.07. Height profiles at 10 consecutive moments of time "
    "for h0=5.5, α=0.05, β=0.25. Secondary avalanches are seen on panel (a).",
    paper="δ=1.02: downhill avalanche (growing in height as it goes); δ=1.07: the fluidized "
    "region also grows uphill; the uphill front is a travelling wave with V > V0 ≈ 0.35.",
)
def avalanche_1d(p, ctx):
    """kind and the figure from the run at dx (the paper's set-up). Uphill: the speed of
    the travelling front, from runs at 2·dx, dx, dx/2 (dt ∝ dx) in a window that moves
    with the front until its speed has converged (`_fold_run`), at dx/2 with the
    Richardson error (measured order), checked against the travelling-wave BVP speed.
    Downhill: the downhill front speed at dx, its error from the run at dx/2."""
    check_range(
        "x0",
        p["x0"],
        0.0,
        p["L"],
        low_inclusive=False,
        high_inclusive=False,
        why="the bump must lie on the chute [0, L]",
    )
    check_range(
        "dt",
        p["dt"],
        0.0,
        0.9 * p["dx"] ** 2 / 2,
        low_inclusive=False,
        why="the explicit diffusion limit 0.9·dx²/2 at the scene's dx",
    )
    res = _front_run_1d(
        **_front_kwargs(p),
        storage=ctx.out,
        info=run_info(ctx.scene_name, p),
        quiet=ctx.quiet,
        n_snap=10,
    )
    checks, levels, tw = [], [], math.nan
    if res["kind"] == "uphill":
        key = "uphill_front_speed"
        for f in (2.0, 1.0, 0.5):
            dxl = p["dx"] * f
            levels.append(
                _fold_run(
                    dict(
                        delta=p["delta"],
                        h0=p["h0"],
                        alpha=p["alpha"],
                        beta=p["beta"],
                        alpha_bar=p["alpha_bar"],
                        dx=dxl,
                        dt=min(p["dt"] * f, 0.9 * dxl * dxl / 2),
                        window=p["window"],
                        bump=p["bump"],
                        width=p["bump_width"],
                        level=p["level"],
                        t_max=p["speed_t_max"],
                        accel_tol=1e-6,
                    )
                )
            )
        speeds = [lv["speed"] if lv["kind"] == "uphill" else math.nan for lv in levels]
        why = (
            ""
            if all(lv["outcome"] == "converged" for lv in levels)
            else "the front speed did not converge at every resolution: "
            + ", ".join(
                f"dx={p['dx'] * f:g}: {lv['outcome']}" for f, lv in zip((2, 1, 0.5), levels)
            )
        )
        rich = (
            richardson3(speeds)
            if not why
            else {"value": speeds[-1], "error": math.nan, "order": math.nan}
        )
        value, err = rich["value"], rich["error"]
        of = (
            "uphill_front_speed: the converged speed at dx/2, Richardson error from 2·dx, "
            "dx, dx/2 with the measured order"
        )
        if p["alpha_bar"] == 0:
            f1 = uphill_front(p["alpha"], p["beta"], p["delta"], p["h0"])
            tw = f1.V if f1 is not None else math.nan
            checks.append(
                check(
                    "uphill_front_speed",
                    value,
                    tw,
                    err,
                    reference_error=BVP_SPEED_ERROR,
                    source="theory.travelling_front.uphill_front (BVP)",
                    reason=why
                    or ("" if f1 is not None else "the travelling-wave BVP found no front"),
                )
            )
    else:
        key = "downhill_front_speed"
        fine = _front_run_1d(**_front_kwargs(p, dx=p["dx"] / 2, dt=res["dt"] / 2))
        value = res[key]
        err = richardson_error(
            res[key], fine[key], UPWIND_ORDER, of="coarse", safety=RICHARDSON_SAFETY
        )
        of = (
            "downhill_front_speed at dx (Richardson from dx/2, first order; no reference: "
            "the downhill front accelerates, its speed depends on the fit window)"
        )
        rich = {}

    def draw(fig, ax):
        times, x, hs = res["snapshots"]
        for k, (t, h) in enumerate(zip(times, hs)):
            ax.plot(
                x,
                h,
                lw=1,
                color=matplotlib_cm_viridis(k / max(len(hs) - 1, 1)),
                label=f"t={t:.0f}" if k in (0, len(hs) - 1) else None,
            )
        ax.set_xlabel("x (downhill)")
        ax.set_ylabel("h")
        ax.set_title(
            f"δ={p['delta']:g}, h0={p['h0']:g}, α={p['alpha']:g}, β={p['beta']:g}: "
            f"{res['kind']} avalanche"
        )
        ax.legend()

    ctx.save_figure("avalanche_1d.png", draw, figsize=(7, 4))
    out = {
        "kind": res["kind"],
        key: value,
        "uphill_front_speed_at_dx": res["uphill_front_speed"],
        "downhill_front_speed": res["downhill_front_speed"],
        "uphill_front_speed_fit_error": res["uphill_front_speed_error"],
        "speed_by_dx": [
            {
                "dx": p["dx"] * f,
                "outcome": lv["outcome"],
                "speed": lv["speed"],
                "t_stop": lv["t_stop"],
            }
            for f, lv in zip((2, 1, 0.5), levels)
        ],
        "speed_order": rich.get("order", math.nan),
        "error_estimate": err,
        "error_estimate_of": of,
        "uphill_front_speed_travelling_wave": tw,
        "dx": res["dx"],
        "dt": res["dt"],
    }
    attach_checks(out, *checks)
    return out


def matplotlib_cm_viridis(x):
    import matplotlib

    return matplotlib.colormaps["viridis"](x)


_VG_DEFAULTS = dict(
    deltas=[1.03, 1.04, 1.05, 1.06, 1.07, 1.08, 1.1, 1.12, 1.15],
    h0=5.5,
    alpha=0.05,
    beta=0.25,
    alpha_bar=0.0,
    dx=0.5,
    dt=0.01,
    window=300.0,
    t_end=5000.0,
    bump=1.0,
    bump_width=5.0,
    level=0.1,
    delta_tol=2e-5,
    accel_tol=1e-6,
    workers=0,
    scheduler="",
)


@scene(
    "velocity-gap",
    "uphill front speed vs δ at h0=5.5, α=0.05, β=0.25; cutoff V0 (the "
    "travelling-wave fold, beside the threshold of long 1D runs at three resolutions)",
    defaults=_VG_DEFAULTS,
    quick=dict(deltas=[1.04, 1.06, 1.08, 1.1], dx=1.0, dt=0.02, delta_tol=1e-4, t_end=4000.0),
    limits=dict(
        deltas=Limit(
            0.5,
            2.0,
            low_inclusive=False,
            high_inclusive=False,
            why="uphill fronts need δ in (½, 2): a fluidized state and c(δ) > 0",
        ),
        h0=Limit(0.0, 100.0, low_inclusive=False),
        alpha=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0),
        alpha_bar=Limit(0.0, 10.0),
        dx=Limit(
            0.05,
            4.0,
            why="the front (width ≈ 5) needs cells ≤ 4; dx/2 runs below 0.05 are too costly",
        ),
        dt=Limit(0.0, 1.0, low_inclusive=False, why="also ≤ 0.9 dx²/2 (checked per run)"),
        window=Limit(
            100.0,
            1e5,
            why="the moving window must hold the front, its trigger "
            "100 above the outflow and the flowing layer behind",
        ),
        t_end=Limit(4 * FOLD_WINDOW, 1e6, why="runs are decided after ≥ 3 windows of 100"),
        bump=Limit(0.0, 10.0, low_inclusive=False),
        bump_width=Limit(0.5, 50.0),
        level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        delta_tol=Limit(1e-6, 0.01),
        accel_tol=Limit(0.0, 1e-3, low_inclusive=False),
        workers=Limit(0, 64, integer=True),
    ),
    coverage=[
        CoveragePoint(dict(workers=1), quick=True, slow=True, label="h0=5.5,alpha=0.05 (Fig. 9)"),
        CoveragePoint(
            dict(h0=7.0, deltas=[0.95, 0.97, 0.99, 1.01, 1.04], workers=1),
            quick=True,
            slow=True,
            label="h0=7 (BVP fold δ=0.9831, V0=0.3575)",
        ),
        CoveragePoint(
            dict(h0=9.0, deltas=[0.88, 0.9, 0.92, 0.94, 0.97, 1.0], workers=1),
            quick=True,
            slow=True,
            label="h0=9: α h² = 4 (large advection; BVP fold δ=0.9177)",
        ),
    ],
    figure="Fig. 9",
    caption="The velocity of uphill front vs δ for h0=5.5, α=0.05, β=0.25. The cutoff value "
    "of velocity V0 ≈ 0.35.",
    paper="V0 ≈ 0.35 (the uphill front speed stays finite at the transition: a velocity gap)",
)
def velocity_gap(p, ctx):
    """The uphill front speed V(δ) of Fig. 9 and its cutoff V0 at the threshold δ_thr.

    Headline (V0, delta_threshold): the fold of the branch of travelling uphill fronts
    (SciPy BVP, theory.travelling_front), with its own numerical error. Beside it, the
    same two numbers from the time-dependent model (``*_simulated``): the threshold is
    bisected with long runs that are decided by the front's deceleration (`_fold_run`;
    a run of fixed length counts the fold's ghost as uphill), at dx, dx/2 and 2·dx (dt
    scaled with dx: both errors are first order), and its error is the Richardson
    estimate from the two finest with the order measured from all three; V0_simulated is
    the speed of the slowest deceleration (the ghost) just below the threshold. The
    checks compare the simulated pair with the BVP pair."""
    deltas = sorted(float(d) for d in p["deltas"])
    if len(deltas) < 2:
        raise ParameterError("velocity-gap: deltas needs at least two values")
    check_range(
        "dt",
        p["dt"],
        0.0,
        0.9 * p["dx"] ** 2 / 2,
        low_inclusive=False,
        why="the explicit diffusion limit 0.9·dx²/2 at the scene's dx",
    )

    def kw(d, level_dx, level_dt):
        return dict(
            delta=d,
            h0=p["h0"],
            alpha=p["alpha"],
            beta=p["beta"],
            alpha_bar=p["alpha_bar"],
            dx=level_dx,
            dt=level_dt,
            window=p["window"],
            bump=p["bump"],
            width=p["bump_width"],
            level=p["level"],
            t_max=p["t_end"],
            accel_tol=p["accel_tol"],
        )

    # Fig. 9: the speed each front converges to (NaN where no uphill front), at dx
    scan = parallel_map(
        _fold_run,
        [kw(d, p["dx"], p["dt"]) for d in deltas],
        workers=p["workers"],
        scheduler=p["scheduler"],
    )
    speeds = [r["speed"] if r["kind"] == "uphill" else math.nan for r in scan]
    kinds = [r["kind"] for r in scan]
    up = [d for d, r in zip(deltas, scan) if r["kind"] == "uphill"]
    down = [d for d, r in zip(deltas, scan) if r["kind"] == "not-uphill" and (not up or d < up[0])]
    levels, sim = [], {}
    if up and down:
        # 2·dx first (cheap), then dx, then dx/2, each bracket seeded by the previous
        # threshold (it moves up as dx → 0: first order) and checked by its own runs
        lo, hi = max(down), min(up)
        for f in (2.0, 1.0, 0.5):
            dxl, dtl = p["dx"] * f, min(p["dt"] * f, 0.9 * (p["dx"] * f) ** 2 / 2)
            r = _fold_threshold(lambda d: _fold_run(kw(d, dxl, dtl)), lo, hi, p["delta_tol"])
            r.update(dx=dxl, dt=dtl)
            levels.append(r)
            if not math.isfinite(r["delta_threshold"]):
                break
            if len(levels) == 1:  # the next threshold lies above this one
                lo = r["lo"] - 2 * p["delta_tol"]
            else:  # first order: the next one ≈ this one + half the last change
                step = r["delta_threshold"] - levels[-2]["delta_threshold"]
                lo = r["delta_threshold"] + 0.25 * step - 2 * p["delta_tol"]
                hi = r["delta_threshold"] + 0.8 * step + 2 * p["delta_tol"]
        sim = _fold_richardson(levels, p["accel_tol"])
    # the BVP branch is followed from a δ where the runs found a front (faster than
    # from its default seeds far above the threshold)
    seeds = [d for d in up if d >= min(up) + 0.005]
    tw, branch = _travelling_wave_check(p, seed=seeds[0] if seeds else None)
    d_sim, d_err = sim.get("delta_threshold", math.nan), sim.get("delta_threshold_error", math.nan)
    V_sim, V_err = sim.get("V0", math.nan), sim.get("V0_error", math.nan)
    why = sim.get(
        "reason",
        ""
        if levels
        else "the scan has no not-uphill/uphill pair: extend deltas across the threshold",
    )
    src = "theory.travelling_front.uphill_front_existence_limit (fold at fixed h0)"
    checks = []
    if tw.get("available"):
        checks = [
            check(
                "delta_threshold_simulated",
                d_sim,
                tw["delta_threshold"],
                d_err,
                reference_error=tw["delta_threshold_error"],
                source=src,
                reason=why,
            ),
            check(
                "V0_simulated",
                V_sim,
                tw["V0"],
                V_err,
                reference_error=tw["V0_error"],
                source=src,
                reason=why,
            ),
        ]
        V0, V0_err = tw["V0"], tw["V0_error"]
        d_thr, d_thr_err = tw["delta_threshold"], tw["delta_threshold_error"]
        of = "V0: the travelling-wave BVP fold (its refinement ⊕ domain change)"
    else:
        checks = [
            check(
                "delta_threshold_simulated",
                d_sim,
                math.nan,
                d_err,
                reason=f"no BVP reference: {tw.get('reason', '')}",
            )
        ]
        V0, V0_err, d_thr, d_thr_err = V_sim, V_err, d_sim, d_err
        of = "V0: the simulated fold speed (Richardson over dx, measured order)"
    res = {
        "delta": deltas,
        "front_speed": speeds,
        "kind": kinds,
        "V0": V0,
        "V0_error": V0_err,
        "delta_threshold": d_thr,
        "delta_threshold_error": d_thr_err,
        "V0_simulated": V_sim,
        "V0_simulated_error": V_err,
        "delta_threshold_simulated": d_sim,
        "delta_threshold_simulated_error": d_err,
        "delta_threshold_extrapolated": sim.get("delta_threshold_extrapolated", math.nan),
        "convergence_order": sim.get("order", math.nan),
        "threshold_by_dx": [{k: v for k, v in lv.items() if k != "runs"} for lv in levels],
        "threshold_runs": [lv["runs"] for lv in levels],
        "app_c_check": _app_c_check(p),
        "travelling_wave": tw,
        "error_estimate": V0_err,
        "error_estimate_of": of,
    }
    attach_checks(res, *checks)

    def draw(fig, ax):
        ax.plot(deltas, speeds, "o", label="1D A–h runs (converged speed)")
        if branch is not None:
            ax.plot(
                branch[1],
                branch[0],
                "-",
                lw=0.8,
                color="C2",
                label=f"travelling-wave BVP: V0={tw['V0']:.4f}",
            )
        if math.isfinite(V_sim):
            ax.errorbar(
                [d_sim],
                [V_sim],
                xerr=[d_err],
                yerr=[V_err],
                fmt="s",
                color="C3",
                label=f"runs' threshold: V0={V_sim:.4f}",
            )
        ax.legend(fontsize=8)
        ax.set_xlabel("δ")
        ax.set_ylabel("uphill front speed V")
        ax.set_title(f"h0={p['h0']:g}, α={p['alpha']:g}, β={p['beta']:g}")

    ctx.save_figure("velocity_gap.png", draw, figsize=(5, 4))
    return res


def _fold_threshold(run, lo, hi, tol, max_expand=6):
    """Bisection of the threshold between `lo` (not uphill) and `hi` (uphill) with
    ``run(delta)`` (a `_fold_run`), each end first checked by a run and moved outwards
    (by the bracket width, doubling) until it is on its side. Stops at hi − lo ≤ 2·tol
    or at an undetermined run (its δ is then within the run's reach of the threshold,
    inside the bracket). Returns dict(delta_threshold, half_width, lo, hi, V0 (the ghost
    vertex speed of the run at lo), V0_spread, V_plus (converged speed at hi), n_runs,
    runs, reason)."""
    runs = {}

    def kind(d):
        if d not in runs:
            runs[d] = run(d)
        return runs[d]["kind"]

    width = max(hi - lo, 4 * tol)
    for _ in range(max_expand):
        k = kind(lo)
        if k == "not-uphill":
            break
        hi = lo if k == "uphill" else hi
        lo -= width
        width *= 2
    else:
        return _fold_fail(runs, f"no run below the threshold found down to δ={lo:.6g}")
    width = max(hi - lo, 4 * tol)
    for _ in range(max_expand):
        k = kind(hi)
        if k == "uphill":
            break
        lo = hi if k == "not-uphill" else lo
        hi += width
        width *= 2
    else:
        return _fold_fail(runs, f"no converged uphill front found up to δ={hi:.6g}")
    reason = ""
    while hi - lo > 2 * tol:
        mid = 0.5 * (lo + hi)
        k = kind(mid)
        if k == "uphill":
            hi = mid
        elif k == "not-uphill":
            lo = mid
        else:  # mid is within the runs' reach of the threshold: decide mid ± 2·tol
            s = 2 * tol
            kl, kh = kind(mid - s), kind(mid + s)
            if kl == "uphill":
                hi = mid - s
                continue
            if kh == "not-uphill":
                lo = mid + s
                continue
            lo = mid - s if kl == "not-uphill" else lo
            hi = mid + s if kh == "uphill" else hi
            reason = (
                f"the run at δ={mid:.7g} was not decided by t_max (it lies within the "
                f"runs' reach of the threshold): bracket [{lo:.7g}, {hi:.7g}]"
            )
            break
    V0, spread = _fold_speed(runs.values())
    return {
        "delta_threshold": 0.5 * (lo + hi),
        "half_width": 0.5 * (hi - lo),
        "lo": lo,
        "hi": hi,
        "V0": V0,
        "V0_spread": spread,
        "V_plus": runs[hi]["speed"],
        "n_runs": len(runs),
        "note": reason,
        "runs": [
            {
                k: r[k]
                for k in (
                    "delta",
                    "kind",
                    "outcome",
                    "speed",
                    "t_stop",
                    "vertex_speed",
                    "vertex_acceleration",
                )
            }
            for r in sorted(runs.values(), key=lambda r: r["delta"])
        ],
    }


def _fold_fail(runs, why):
    return {
        "delta_threshold": math.nan,
        "half_width": math.nan,
        "lo": math.nan,
        "hi": math.nan,
        "V0": math.nan,
        "V0_spread": math.nan,
        "V_plus": math.nan,
        "n_runs": len(runs),
        "note": why,
        "runs": [
            {k: r[k] for k in ("delta", "kind", "outcome", "speed", "t_stop")}
            for r in sorted(runs.values(), key=lambda r: r["delta"])
        ],
    }


def _ghost_vertex(r):
    """The speed where the deceleration of a not-uphill run was smallest (the fold's
    ghost): the vertex of a parabola through the checks with |acceleration| ≤ 1.5× the
    smallest one, or that check's speed. NaN for an uphill run or a short history."""
    hist = [h for h in r.get("history", []) if h[2] < 0]
    if r.get("kind") != "not-uphill" or len(hist) < 3:
        return math.nan
    V = np.array([h[1] for h in hist])
    D = np.array([h[2] for h in hist])
    j = int(np.argmax(D))
    sel = np.abs(D) <= 1.5 * abs(D[j])
    if sel.sum() >= 5:
        c2, c1, _ = np.polyfit(V[sel], D[sel], 2)
        if c2 < 0 and V[sel].min() <= -c1 / (2 * c2) <= V[sel].max():
            return float(-c1 / (2 * c2))
    return float(V[j])


def _fold_speed(runs):
    """The fold speed V0 from the ghosts of the runs below the threshold: the vertex of
    the run nearest the fold (the smallest vertex deceleration c). A vertex moves with the
    distance to the fold, δ_thr − δ ∝ c (higher orders of the saddle-node), so
    V0 is extrapolated linearly in c to c = 0 from the two nearest ghosts, and the
    change from the nearest ghost's vertex is its spread. (V0, spread), NaN if fewer than
    two ghosts."""
    ghosts = []
    for r in runs:
        v = _ghost_vertex(r)
        c = abs(r.get("vertex_acceleration", math.nan))
        if math.isfinite(v) and math.isfinite(c) and r.get("outcome") == "ghost":
            ghosts.append((c, v))
    ghosts.sort()
    if len(ghosts) < 2:
        return (ghosts[0][1], math.nan) if ghosts else (math.nan, math.nan)
    (c1, v1), (c2, v2) = ghosts[:2]
    if c2 <= c1:
        return v1, abs(v2 - v1)
    v0 = v1 - (v2 - v1) * c1 / (c2 - c1)
    return float(v0), float(abs(v0 - v1))


def richardson3(
    values, errors=(0.0, 0.0, 0.0), *, safety=RICHARDSON_SAFETY, max_order=UPWIND_ORDER
):
    """Error of the finest of three values at spacings 4h, 2h, h (coarse to fine), with
    the order of convergence measured from them.

    The estimate is |x(2h) − x(h)| / (2^p − 1) (the rest of a geometric series of
    differences), × `safety`, plus the finest value's own uncertainty; p is the smallest
    order the three values allow within their own uncertainties `errors` (bisection
    half-widths, spreads): log2((d1 − e1 − e2) / (d2 + e2 + e3)), kept in
    [0.25, max_order] — a measured order above the scheme's own (1, upwind) is a
    pre-asymptotic accident and would make the estimate too small.
    Returns dict(value, error, order (measured), order_used, extrapolated (with the
    measured order))."""
    x = [float(v) for v in values]
    e = [float(v) if math.isfinite(v) else 0.0 for v in errors]
    d1, d2 = abs(x[1] - x[0]), abs(x[2] - x[1])
    if not (math.isfinite(d1) and math.isfinite(d2)):
        return {
            "value": x[2],
            "error": math.nan,
            "order": math.nan,
            "order_used": math.nan,
            "extrapolated": math.nan,
        }
    lo1, hi2 = max(d1 - e[0] - e[1], 0.0), d2 + e[1] + e[2]
    p_low = math.log2(lo1 / hi2) if lo1 > 0 and hi2 > 0 else 0.0
    p_meas = math.log2(d1 / d2) if d1 > 0 and d2 > 0 else math.nan
    p = min(max(p_low, 0.25), max_order)  # below 0.25 the estimate is meaningless anyway
    ext = (
        x[2] + (x[2] - x[1]) / (2**p_meas - 1) if math.isfinite(p_meas) and p_meas > 0 else math.nan
    )
    return {
        "value": x[2],
        "error": safety * d2 / (2**p - 1) + e[2],
        "order": p_meas,
        "order_used": p,
        "extrapolated": ext,
    }


def _fold_richardson(levels, accel_tol):
    """Simulated threshold and fold speed from the bisections at 2·dx, dx, dx/2:
    `richardson3` of the three levels (errors: bracket half-widths, ghost spreads); for
    δ also the classification reach accel_tol / a (a ≥ 0.2: the smallest vertex rate
    per unit δ measured, notes/shallow-chute.md). Fewer than three decided levels give
    NaN with the reason."""
    ok = [lv for lv in levels if math.isfinite(lv["delta_threshold"])]
    if len(ok) < 3:
        why = next((lv["note"] for lv in levels if lv["note"]), "")
        return {"reason": f"the threshold was found at {len(ok)} of 3 resolutions: {why}"}
    d = richardson3([lv["delta_threshold"] for lv in ok], [lv["half_width"] for lv in ok])
    v = richardson3([lv["V0"] for lv in ok], [lv["V0_spread"] for lv in ok])
    return {
        "delta_threshold": d["value"],
        "delta_threshold_error": d["error"] + accel_tol / 0.2,
        "order": d["order"],
        "order_used": d["order_used"],
        "delta_threshold_extrapolated": d["extrapolated"],
        "V0": v["value"],
        "V0_error": v["error"],
        "V0_order": v["order"],
    }


def _travelling_wave_check(p, seed=None):
    """The exact cutoff of the continuum model at the scene's α, β, h0: the fold (V0,
    δ_threshold) of the branch of travelling uphill fronts (SciPy BVP,
    pde_granular.theory.travelling_front), independent of the time stepper. `seed`: a δ0
    where the runs found an uphill front (the branch is followed from there; default:
    the BVP's own seeds). Returns (dict, branch (V, δ0) or None); the dict says why it
    is missing if it is (ᾱ ≠ 0: the BVP has no convective term; or no fold found)."""
    if p["alpha_bar"] != 0:
        return {"available": False, "reason": "alpha_bar != 0 (the BVP has no ᾱ term)"}, None
    t0 = time.perf_counter()
    r = None
    for sd in [seed, None] if seed is not None else [None]:
        try:
            r = uphill_front_existence_limit(p["alpha"], p["beta"], h0=p["h0"], seed=sd)
            break
        except ParameterError as err:
            why = str(err)
    if r is None:
        return {"available": False, "reason": why}, None
    return (
        {
            "available": True,
            "V0": r["V0"],
            "V0_error": r["V0_error"],
            "delta_threshold": r["value"],
            "delta_threshold_error": r["value_error"],
            "wall_time_s": time.perf_counter() - t0,
        },
        r["branch"],
    )


# --- the threshold of uphill fronts from long runs in a moving window -------------------
#
# Near the threshold δ_thr the uphill front passes the fold of its branch (a saddle-node):
# just below it a front climbs for a long time at nearly the fold speed V0 and only then
# collapses (the fold's "ghost": the passage takes π/√(ab|δ − δ_thr|), ≈ 900 time units
# at δ_thr − 3e-4 for Fig. 9's parameters); just above it the front relaxes to the stable
# speed V+ > V0 at the rate 2√(ab(δ − δ_thr)). A run of fixed length therefore counts
# ghosts as uphill (the old scene at t = 400: δ_thr 2e-3 too low). Here each run goes on
# in a window that moves with the front until the front is decided: it *collapsed* (not
# uphill) or it *converged* — its speed changed by less than `accel_tol`·W over each of
# two windows W in a row. A ghost decelerates at least at its vertex rate a|δ − δ_thr|
# (a ≈ 0.3 here), so a ghost passes the convergence test only within accel_tol/a of the
# threshold (3e-6 for accel_tol = 1e-6). A run that is neither at t_max is undetermined.


def _rear_edge(A, x, level):
    """Uphill (first) crossing of A = level, from the cubic through the 4 cells around
    it (a linear interpolation locks the edge to the grid: its speed over a window of
    100 then wobbles by ~1e-3 at dx = 1); NaN if A nowhere exceeds `level`."""
    above = np.nonzero(A > level)[0]
    if above.size == 0:
        return math.nan
    i = int(above[0])
    if i == 0:
        return float(x[0])
    xl = float(x[i - 1] + (level - A[i - 1]) / (A[i] - A[i - 1]) * (x[i] - x[i - 1]))
    if i < 2 or i + 1 >= A.size:
        return xl
    dx = x[1] - x[0]
    s = (xl - x[i - 1]) / dx  # in [0, 1]: Newton on the cubic through cells i−2 … i+1
    a0, a1, a2, a3 = A[i - 2], A[i - 1], A[i], A[i + 1]
    for _ in range(4):
        # Lagrange cubic in u = s + 1 at nodes 0, 1, 2, 3
        u = s + 1.0
        f = (
            -a0 * (u - 1) * (u - 2) * (u - 3) / 6
            + a1 * u * (u - 2) * (u - 3) / 2
            - a2 * u * (u - 1) * (u - 3) / 2
            + a3 * u * (u - 1) * (u - 2) / 6
        ) - level
        fp = (
            -a0 * ((u - 2) * (u - 3) + (u - 1) * (u - 3) + (u - 1) * (u - 2)) / 6
            + a1 * ((u - 2) * (u - 3) + u * (u - 3) + u * (u - 2)) / 2
            - a2 * ((u - 1) * (u - 3) + u * (u - 3) + u * (u - 1)) / 2
            + a3 * ((u - 1) * (u - 2) + u * (u - 2) + u * (u - 1)) / 6
        )
        if fp <= 0:
            return xl
        s = min(max(s - f / fp, 0.0), 1.0)
    return float(x[i - 1] + s * dx)


def _fold_run(kw, retries=3):
    """`_fold_run_once`, retried with dt/2 (up to `retries` times) when a step breaks the
    advective CFL condition (a thick pile behind a fast front)."""
    for k in range(retries + 1):
        try:
            return _fold_run_once(kw)
        except SimulationBlowUp as err:
            if k == retries or "CFL" not in str(err):
                raise
            kw = dict(kw, dt=kw["dt"] / 2)
    raise AssertionError  # pragma: no cover


def _fold_run_once(kw):
    """One long 1D run of a bump-triggered avalanche in a window moving with its rear edge
    (module level, for Dask).

    kw: delta, h0, alpha, beta, alpha_bar, dx, dt, window (chute length), bump, width,
    level, t_max, accel_tol, optionally trigger ('bump', default, or 'front', as in
    `_rear_edge_run`) and front_width. The trigger sits max(100, 3·width) above the
    outflow end; whenever the rear
    edge is less than a third of the window from the top the state is shifted downhill
    by a third of the window (the top refilled with the static layer h0, A = 0; what is
    cut off at the bottom is the uniform flowing layer behind the front, which leaves
    through the free outflow anyway: the speed is the one of a 1000-long chute to 1e-12).

    Every half window (after 3 windows of start-up) the least-squares speeds v1, v2 of
    the rear edge over the last two windows W give its acceleration (v2 − v1)/W. The run
    stops when the front is decided:

    * ``converged`` (uphill): |acceleration| ≤ accel_tol and not growing, twice in a row;
    * ``collapsed`` (not uphill): the rear edge retreats by 20 or A dies out;
    * ``ghost`` (not uphill): the front decelerates without a break since the start-up
      and its deceleration, after passing a minimum m, has grown to more than 2m and
      m + accel_tol, twice in a row — past the fold's ghost, where a front only speeds
      down to its collapse (near the fold the front's dynamics is the saddle-node
      V' = c − b(V − V0)²: above the fold |V'| falls monotonically to 0, below it has its
      minimum |c| > 0 at V = V0);
    * ``t_max`` otherwise (undetermined).

    Returns dict(kind: 'uphill' | 'not-uphill' | 'undetermined', outcome, speed (the
    mean of v1, v2 at the end or, if collapsed, before the collapse began), acceleration,
    t_stop, vertex_speed / vertex_acceleration (where the deceleration was smallest: for
    a front just below the threshold the fold speed V0 and the vertex rate c), history
    (t, speed, acceleration at the checks, t at the join of the two windows))."""
    L, dx = float(kw["window"]), float(kw["dx"])
    N = int(round(L / dx))
    eq = ShallowChutePDE(
        alpha=kw["alpha"],
        beta=kw["beta"],
        delta0=kw["delta"],
        alpha_bar=kw.get("alpha_bar", 0.0),
        threads=1,
    )
    grid = ShallowChutePDE.make_grid(L, N)
    x = grid.axes_coords[0]
    h0, level = float(kw["h0"]), float(kw["level"])
    x_trigger = L - max(100.0, 3.0 * float(kw["width"]))
    if kw.get("trigger", "bump") == "front":  # the layer below x_trigger fluidized (A = A3)
        try:
            amp = uphill_front_amplitude(kw["delta"], h0)
        except ParameterError:
            amp = 1.0
        state = eq.initial_state(
            grid,
            h0,
            front_amplitude=amp,
            front_position=x_trigger,
            front_width=kw.get("front_width", FRONT_TRIGGER_WIDTH),
        )
    else:
        state = eq.initial_state(
            grid, h0, bump_amplitude=kw["bump"], bump_position=x_trigger, bump_width=kw["width"]
        )
    dt = _safe_dt(kw["dt"], grid.discretization[0], 1)
    eq._dt = dt  # the advective CFL check of check_state
    advance = eq.make_fused_euler_steps(state, dt)
    n = max(1, int(round(FOLD_SAMPLE / dt)))
    ts = n * dt
    w = int(round(FOLD_WINDOW / ts))  # samples per window
    t_max, accel_tol = float(kw["t_max"]), float(kw["accel_tol"])
    shift = int(round(L / 3 / dx))
    offset, t = 0.0, 0.0
    T, X = [0.0], [_rear_edge(state.data[0], x, level)]
    hist = []  # (t, v2, acc) at the checks
    outcome, conv, grow = "t_max", 0, 0
    monotone, m_min = True, math.inf
    while t < t_max - 1e-9:
        advance(state.data, n)
        t += ts
        bad = eq.check_state(state)
        if bad:
            raise SimulationBlowUp(f"fold run at delta={kw['delta']:g}: {bad}", t=t)
        A = state.data[0]
        xr = _rear_edge(A, x, level)
        T.append(t)
        X.append(xr + offset)
        if not np.isfinite(xr) or float(A.max()) < 0.25 * level:
            outcome = "collapsed"
            break
        if X[-1] > np.nanmin(X) + 20.0:  # the rear edge retreats downhill
            outcome = "collapsed"
            break
        if xr < L / 3:
            state.data[:, shift:] = state.data[:, :-shift].copy()
            state.data[0, :shift] = 0.0
            state.data[1, :shift] = h0
            offset -= shift * dx
        k = len(T) - 1
        if k >= 3 * w and k % (w // 2) == 0:
            v1, v2 = _window_speeds(T, X, k, w)
            acc = (v2 - v1) / FOLD_WINDOW
            prev = abs(hist[-1][2]) if hist else math.inf
            hist.append((t - FOLD_WINDOW, 0.5 * (v1 + v2), acc))  # at the windows' join
            conv = conv + 1 if (abs(acc) <= accel_tol and abs(acc) <= prev and v2 > 0) else 0
            if conv >= 2:
                outcome = "converged"
                break
            monotone = monotone and acc < 0
            m_min = min(m_min, abs(acc))
            grow = (
                grow + 1
                if (monotone and abs(acc) > 2 * m_min and abs(acc) > m_min + accel_tol)
                else 0
            )
            if grow >= 2:
                outcome = "ghost"
                break
    T, X = np.asarray(T), np.asarray(X)
    speed = acc = math.nan
    if outcome == "collapsed":  # the last check before the collapse began
        k_top = int(np.argmin(np.where(np.isfinite(X), X, np.inf)))
        before = [hh for hh in hist if hh[0] <= T[k_top]]
        if before:
            speed, acc = before[-1][1], before[-1][2]
    elif hist:
        speed, acc = hist[-1][1], hist[-1][2]
    vertex = vertex_acc = math.nan
    if hist:
        j = int(np.argmin([abs(hh[2]) for hh in hist]))
        vertex, vertex_acc = float(hist[j][1]), float(hist[j][2])
    kind = {"converged": "uphill", "collapsed": "not-uphill", "ghost": "not-uphill"}.get(
        outcome, "undetermined"
    )
    return dict(
        kind=kind,
        outcome=outcome,
        speed=speed,
        acceleration=acc,
        t_stop=float(t),
        vertex_speed=vertex,
        vertex_acceleration=vertex_acc,
        dt=dt,
        dx=dx,
        delta=float(kw["delta"]),
        history=hist,
    )


def _window_speeds(T, X, k, w):
    """Least-squares uphill speeds over the windows of w samples before sample k and
    before that (a fit averages the rest of the grid-locking wobble)."""
    T, X = np.asarray(T[k - 2 * w : k + 1]), np.asarray(X[k - 2 * w : k + 1])
    v1 = -np.polyfit(T[: w + 1], X[: w + 1], 1)[0]
    v2 = -np.polyfit(T[w:], X[w:], 1)[0]
    return float(v1), float(v2)


# --- chute fed with a fixed flux -------------------------------------------------------


def _flux_eq(p, J):
    return ShallowChutePDE(
        alpha=p["alpha"], beta=p["beta"], delta0=p["delta"], influx=J, source=p["source"]
    )


def _flux_run(p, J, state, t0, t1, dt, *, storage=None, info=None, quiet=True, extra=()):
    """Run the fed chute from `state` over [t0, t1]; returns (state, AvalancheTracker of
    the outflux, eq, mean thickness at the tracker's times)."""
    eq = _flux_eq(p, J)
    tr = AvalancheTracker(
        eq.outflux,
        threshold=0.1 * J if J > 0 else 1e-3,
        off_threshold=0.05 * J if J > 0 else 5e-4,
        mass=eq.mass,
        interrupts=p["sample_interval"],
    )
    hbar = []
    hb = pde.trackers.CallbackTracker(
        lambda s, t: hbar.append(float(s[1].average)), interrupts=p["sample_interval"]
    )
    state, _ = simulate(
        eq,
        state,
        t1,
        t_start=t0,
        dt=dt,
        trackers=[tr, hb, *extra],
        storage=storage,
        info=info,
        quiet=quiet,
    )
    n = min(len(hbar), len(tr.times))
    return state, tr, eq, np.asarray(hbar[:n])


def _flux_regime(tr, hbar, J, L, t_from=-math.inf):
    """The shared classifier (analysis.classify_regime) on the outflux at x = L (primary)
    and the mean thickness of a fed chute, from `t_from` on. Time scale: the transit time
    L/c of the kinematic wave c ≈ 3J/h̄ (the flux α h³ A at fixed A); a steady label needs
    three of them, avalanches three regular cycles in the second half."""
    t = np.asarray(tr.times[: hbar.size])
    f = np.asarray(tr.values[: hbar.size])
    sel = t >= t_from
    t, f, h = t[sel], f[sel], hbar[sel]
    scale = L * float(h[-1]) / (3.0 * J) if J > 0 and h.size else None
    return classify_regime(
        t,
        {"outflux": f, "mean_thickness": h},
        timescale=scale,
        periodic_label="avalanches",
        activity=f,
        rest_level=(1e-3 * J if J > 0 else 1e-9),
    )


def _flux_level(point):
    """One fed-chute run at N cells (module level, for Dask): (regime verdict as dict,
    period, period spread (ptp), mean thickness at the end, outflux mean over the
    second half)."""
    p, J, N, dt = point
    grid = ShallowChutePDE.make_grid(p["L"], N)
    final, tr, eq, hbar = _flux_run(
        p, J, _flux_eq(p, J).initial_state(grid, p["h0"]), 0.0, p["t_end"], dt
    )
    v = _flux_regime(tr, hbar, J, p["L"])
    return dict(
        N=N,
        dt=dt,
        regime=v.label,
        regime_reason=v.reason,
        period=v.period,
        period_spread=(v.period * v.period_spread if v.period else math.nan),
        cycles=v.cycles,
        mean_thickness=float(final[1].average),
    )


def _balance(p, J, state, t0, dt, n_steps=200):
    """Exact discrete mass balance over `n_steps` Euler steps sampled at every step:
    |M_end − M_start − dt Σ_k (J − F_out,k)| / M_start (round-off for a conservative
    scheme)."""
    eq = _flux_eq(p, J)
    fl = []
    tr = pde.trackers.CallbackTracker(
        lambda s, t: fl.append(eq.outflux(s)), interrupts=ConstantInterrupts(dt)
    )
    m0 = eq.mass(state)
    Ly = 1.0
    final = eq.solve(
        state, t_range=(t0, t0 + n_steps * dt), dt=dt, solver="euler", backend="numba", tracker=[tr]
    )
    fl = np.asarray(fl[:n_steps])
    m1 = eq.mass(final)
    return abs(m1 - m0 - dt * Ly * np.sum(J - fl)) / m0, len(fl)


@scene(
    "chute-flux",
    "1D chute with fixed influx J: steady flow or periodic avalanches (sweep=1: hysteresis, T0(J))",
    defaults=dict(
        J=0.4,
        alpha=0.025,
        beta=3.15,
        delta=1.0,
        L=500.0,
        N=1000,
        h0=3.0,
        dt=0.05,
        t_end=3000.0,
        source=1e-6,
        sample_interval=0.5,
        sweep=False,
        J_min=0.1,
        J_max=0.7,
        n_J=7,
        t_per_J=3500.0,
        T0_law_J=[0.1, 0.05, 0.03],
        T0_law_intervals=3,
        T0_law_t_max=60000.0,
        workers=0,
        scheduler="",
    ),
    quick=dict(t_end=1500.0, N=500, dt=0.1, n_J=4, J_min=0.2, T0_law_J=[0.1, 0.05]),
    limits=dict(
        J=Limit(0.0, 10.0, why="the influx α h³ A at x = 0"),
        alpha=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0),
        delta=Limit(-10.0, 10.0),
        L=Limit(10.0, 1e5),
        N=Limit(8, 1e6, integer=True, why="the error needs runs at N/2 and 2N"),
        h0=Limit(0.0, 100.0, low_inclusive=False),
        dt=Limit(0.0, 10.0, low_inclusive=False, why="also ≤ 0.9 dx²/2 (it is capped there)"),
        t_end=Limit(0.0, 1e7, low_inclusive=False),
        source=Limit(0.0, 1.0),
        sample_interval=Limit(0.0, 100.0, low_inclusive=False),
        J_min=Limit(0.0, 10.0),
        J_max=Limit(0.0, 10.0),
        n_J=Limit(1, 1000, integer=True),
        t_per_J=Limit(0.0, 1e7, low_inclusive=False),
        T0_law_J=Limit(0.0, 10.0, low_inclusive=False),
        T0_law_intervals=Limit(1, 1000, integer=True),
        T0_law_t_max=Limit(0.0, 1e8, low_inclusive=False),
        workers=Limit(0, 64, integer=True),
    ),
    figure="Fig. aval_fl",
    caption="Space-time surfaces showing the 1D evolution of height h in a shallow chute for "
    "two values of the fixed supplied flux J=0.6 (a) and J=0.4 (b); α=0.025, β=3.15, "
    "δ=1, L=500, N=1000, initial A=0, h=3.",
    paper="J=0.6: steady flow (after transients); J=0.4: periodic avalanches; T0 ∝ 1/J as "
    "J→0; abrupt hysteretic transition from avalanches to steady flow as J increases.",
)
def chute_flux(p, ctx):
    """regime: the shared classifier on the outflux and the mean thickness (periods from
    the second half of the run only: the start-up intervals, e.g. 220 then 151.5 before
    154 at N=500, are not averaged in). avalanche_period: at 2N cells (the finest run),
    its error the Richardson estimate from N/2, N, 2N with the measured order ⊕ the
    spread of its periods (a bound on what is left of the transient)."""
    L, N = p["L"], int(p["N"])
    grid = ShallowChutePDE.make_grid(L, N)
    dx = grid.discretization[0]
    dt = _safe_dt(p["dt"], dx, 1)
    if p["sweep"]:
        if not p["J_max"] > p["J_min"]:
            raise ParameterError(
                f"chute-flux: J_max={p['J_max']:g} must exceed J_min={p['J_min']:g}"
            )
        return _chute_flux_sweep(p, ctx, grid, dt)
    J = p["J"]
    eq = _flux_eq(p, J)
    state = initial_state_or(ctx, eq.initial_state(grid, p["h0"]))  # continuation sweeps
    t_end = p["t_end"]
    hist = pde.trackers.DataTracker(_thickness_copy, interrupts=t_end / 300)
    m0 = eq.mass(state)
    final, tr, eq, hbar = _flux_run(
        p,
        J,
        state,
        0.0,
        t_end,
        dt,
        storage=ctx.out,
        info=run_info(ctx.scene_name, p),
        quiet=ctx.quiet,
        extra=(hist,),
    )
    verdict = _flux_regime(tr, hbar, J, L)
    regime, reason = verdict.label, verdict.reason
    tt = np.asarray(tr.times)
    out = np.asarray(tr.values)
    second = tt >= 0.5 * t_end
    outflux_mean = float(np.mean(out[second])) if second.any() else math.nan
    if regime == "steady" and not outflux_mean >= 0.5 * J:
        regime = "undetermined"  # a flat outflux far below J: the chute is still loading
        reason += f"; but the outflux {outflux_mean:.3g} is below J/2 (still loading)"
    n_av = int(tr.onsets(0.5 * t_end).size)
    # mass balance over the whole run from the sampled outflux (limited by the sampling)
    sampled = abs(eq.mass(final) - m0 - (J * t_end - np.trapezoid(out, tt))) / m0
    exact, _ = _balance(p, J, final, t_end, dt)
    # the same run at N/2 (dt·4, capped at the diffusion limit) and 2N (dt/4)
    pts = [(dict(p), J, N // 2, _safe_dt(4 * dt, L / (N // 2), 1)), (dict(p), J, 2 * N, dt / 4)]
    coarse, fine = parallel_map(_flux_level, pts, workers=p["workers"], scheduler=p["scheduler"])
    here = dict(
        N=N,
        dt=dt,
        regime=verdict.label,
        period=verdict.period,
        period_spread=(verdict.period * verdict.period_spread if verdict.period else math.nan),
        mean_thickness=float(final[1].average),
    )
    lv = [coarse, here, fine]
    T0 = T0_err = math.nan
    if all(x["regime"] == "avalanches" for x in lv):
        rich = richardson3([x["period"] for x in lv], [x["period_spread"] for x in lv])
        T0, T0_err = rich["value"], rich["error"]
        err, err_of = (
            T0_err,
            (
                "avalanche_period (at 2N: Richardson from N/2, N, 2N with the "
                "measured order ⊕ the spread of its periods)"
            ),
        )
    elif all(x["regime"] in ("steady", "rest") for x in lv):
        rich = richardson3([x["mean_thickness"] for x in lv])
        err, err_of = rich["error"], "mean_thickness (at 2N: Richardson from N/2, N, 2N)"
    else:
        rich = {}
        err = math.nan
        err_of = (
            "undetermined: the regime is "
            + "/".join(x["regime"] for x in lv)
            + f" at N/2, N, 2N ({reason})"
        )

    def draw(fig, ax):
        H = np.array(hist.data)
        ax[0].imshow(
            H,
            aspect="auto",
            origin="lower",
            cmap="gray",
            extent=[0, L, hist.times[0], hist.times[-1]],
        )
        ax[0].set_xlabel("x")
        ax[0].set_ylabel("t")
        ax[0].set_title(f"h(x,t), J={J:g}")
        ax[1].plot(tr.times, tr.values, lw=0.8)
        ax[1].set_xlabel("t")
        ax[1].set_ylabel("outflux at x=L")
        ax[1].set_title(f"{regime}, T0={T0:.1f}")

    ctx.save_figure("chute_flux.png", draw, ncols=2, figsize=(10, 4))
    return {
        "regime": regime,
        "regime_reason": reason,
        "avalanche_period": T0,
        "avalanche_period_error": T0_err,
        "avalanche_period_at_N": verdict.period,
        "period_order": rich.get("order", math.nan),
        "by_resolution": lv,
        "n_avalanches": n_av,
        "cycles": verdict.cycles,
        "outflux_mean": outflux_mean,
        "mass_balance_error": exact,
        "mass_balance_error_sampled": sampled,
        "error_estimate": err,
        "error_estimate_of": err_of,
        "mean_thickness": final[1].average,
    }


def _period_law_point(point):
    """T0 at one small J from a fresh chute, run until `n_intervals` avalanche intervals
    after the start-up one are seen (or `t_max`). At small J the first avalanche comes
    after ~T0 and T0 grows fast, so a fixed t_end cannot measure it (notes/chute-flux-period.md).
    Module level, for Dask. Returns (T0, std, intervals used, t reached)."""
    p, J, N, dt = point
    from pde.trackers.base import FinishedSimulation

    grid = ShallowChutePDE.make_grid(p["L"], N)
    eq = _flux_eq(p, J)
    tr = AvalancheTracker(
        eq.outflux,
        threshold=0.1 * J,
        off_threshold=0.05 * J,
        mass=eq.mass,
        interrupts=p["sample_interval"],
    )
    need = int(p["T0_law_intervals"]) + 2  # onsets: start-up + first interval + n

    def enough(state, t):
        if tr.onsets().size >= need:
            raise FinishedSimulation("enough avalanches")

    stop = pde.trackers.CallbackTracker(enough, interrupts=50.0)
    final, _ = simulate(
        eq,
        eq.initial_state(grid, p["h0"]),
        p["T0_law_t_max"],
        dt=dt,
        trackers=[tr, stop],
        quiet=True,
    )
    on = tr.onsets()
    iv = np.diff(on)[1:]  # drop the interval that ends the start-up avalanche
    if iv.size == 0:
        return math.nan, math.nan, 0, float(tr.times[-1]) if tr.times else 0.0
    return float(iv.mean()), float(iv.std()), int(iv.size), float(tr.times[-1])


def _period_law(p, N, dt):
    """T0(J) at the small fluxes of `T0_law_J`: the exponent k of T0 ∝ J^−k (least squares
    over all of them; the paper says k = 1), the local exponents between neighbours, and
    T0 at half the resolution (the error estimate). At dx = 0.5 and J = 0.05 the cycle
    alternates between two intervals (notes/chute-flux-period.md §5): hence the fit over all J."""
    Js = [float(J) for J in p["T0_law_J"]]
    pts = [(dict(p), J, N, dt) for J in Js] + [(dict(p), J, N // 2, 2 * dt) for J in Js]
    res = parallel_map(_period_law_point, pts, workers=p["workers"], scheduler=p["scheduler"])
    fine, coarse = res[: len(Js)], res[len(Js) :]
    T0 = [r[0] for r in fine]
    expo = [-math.log(T0[i + 1] / T0[i]) / math.log(Js[i + 1] / Js[i]) for i in range(len(Js) - 1)]
    ok = [i for i, t in enumerate(T0) if np.isfinite(t)]
    slope = (
        -float(np.polyfit(np.log([Js[i] for i in ok]), np.log([T0[i] for i in ok]), 1)[0])
        if len(ok) >= 2
        else math.nan
    )
    return {
        "J": Js,
        "T0": T0,
        "T0_std": [r[1] for r in fine],
        "exponent": slope,
        "J_T0": [J * t for J, t in zip(Js, T0)],
        "n_intervals": [r[2] for r in fine],
        "T0_half_resolution": [r[0] for r in coarse],
        "local_exponents": expo,
    }


def _chute_flux_sweep(p, ctx, grid, dt):
    Js = list(np.linspace(p["J_min"], p["J_max"], int(p["n_J"])))
    seq = [("up", J) for J in Js] + [("down", J) for J in Js[-2::-1]]
    state = _flux_eq(p, Js[0]).initial_state(grid, p["h0"])
    t = 0.0
    T = p["t_per_J"]
    rec = {"up": [], "down": []}
    reasons = {"up": [], "down": []}
    for direction, J in seq:
        state, tr, _, hbar = _flux_run(p, J, state, t, t + T, dt)
        v = _flux_regime(tr, hbar, J, p["L"])  # the shared classifier, per J segment
        T0 = v.period if v.label == "avalanches" else math.nan
        T0s = v.period * v.period_spread if v.label == "avalanches" else math.nan
        rec[direction].append((J, v.label, T0, T0s))
        reasons[direction].append(v.reason)
        t += T
    up, down = rec["up"], rec["down"]
    J_up = next((J for J, r, *_ in up if r == "steady"), math.nan)
    J_down = next((J for J, r, *_ in down if r == "avalanches"), math.nan)
    # T0 ∝ J^−k from the avalanche points of the upward sweep (smallest J)
    pts = [(J, T0) for J, r, T0, _ in up if r == "avalanches" and np.isfinite(T0)]
    k = math.nan
    if len(pts) >= 2:
        jj, tt = np.log([q[0] for q in pts]), np.log([q[1] for q in pts])
        k = -float(np.polyfit(jj[:3], tt[:3], 1)[0])
    dJ = Js[1] - Js[0] if len(Js) > 1 else math.nan
    law = _period_law(p, grid.shape[0], dt) if p["T0_law_J"] else None

    def draw(fig, ax):
        for d, m in (("up", "o-"), ("down", "s--")):
            x = [J for J, r, T0, _ in rec[d] if r == "avalanches"]
            y = [T0 for J, r, T0, _ in rec[d] if r == "avalanches"]
            ax.loglog(x, y, m, label=f"J {d}")
        if law is not None:
            ax.loglog(law["J"], law["T0"], "D", label="small J, run to 4+ intervals")
        jj = np.array(sorted([q[0] for q in pts] + (law["J"] if law else [])))
        ax.loglog(jj, pts[0][1] * pts[0][0] / jj, "k:", label="∝ 1/J (paper)")
        ax.loglog(jj, pts[0][1] * pts[0][0] ** 2 / jj**2, "k--", lw=0.8, label="∝ 1/J²")
        ax.set_xlabel("J")
        ax.set_ylabel("T0")
        ax.legend(fontsize=8)

    if pts:
        ctx.save_figure("chute_flux_sweep.png", draw, figsize=(5, 4))
    return {
        "J_onset_up": J_up,
        "J_onset_down": J_down,
        "J_up": [q[0] for q in up],
        "regime_up": [q[1] for q in up],
        "T0_up": [q[2] for q in up],
        "J_down": [q[0] for q in down],
        "regime_down": [q[1] for q in down],
        "T0_down": [q[2] for q in down],
        "regime_reason_up": reasons["up"],
        "regime_reason_down": reasons["down"],
        "T0_spread_up": [q[3] for q in up],
        "T0_spread_down": [q[3] for q in down],
        "T0_exponent": k,
        "T0_law": law,
        "T0_exponent_small_J": law["exponent"] if law else math.nan,
        "error_estimate": dJ,
        "error_estimate_of": "J_onset_up/J_onset_down (resolution of the J grid); "
        "T0_law: see T0_half_resolution",
    }


# --- 2D avalanches -----------------------------------------------------------------------


def track_width(field, dy, threshold, below=True):
    """Width along y (periodic) of the set field < threshold (or > with below=False) in
    every row x, with sub-cell resolution: between two neighbouring cells the crossing is
    placed by linear interpolation (counting whole cells quantises W to 2·dy steps, which
    locked the fitted slope of a 90° track at exactly 2, i.e. ψ = 90.0° on every grid)."""
    f = np.asarray(field, float)
    g = (threshold - f) if below else (f - threshold)  # > 0 inside the set
    a, b = g, np.roll(g, -1, axis=1)  # the segment between cell j and j+1 (periodic)
    inside = np.where((a > 0) & (b > 0), 1.0, 0.0)
    cross = (a > 0) != (b > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(a > 0, a / (a - b), b / (b - a))
    inside = np.where(cross, frac, inside)
    return inside.sum(axis=1) * dy


def opening_angle(h, x, y, h0, x_start, x_front, drop=0.02):
    """Opening angle ψ (degrees) of the track where h < (1−drop)·h0: the width W(x) of
    that region (along y, `track_width`) is fitted linearly between 15 % and 75 % of the
    way from x_start to x_front (the rear edge of the active zone), ψ = 2 atan(dW/dx / 2).
    Returns (ψ, fit error, why): NaN with the reason if the fitted stretch is shorter than
    5 cells or the track fills the periodic width (≥ 95 % of Ly there)."""
    dy = y[1] - y[0]
    W = track_width(h, dy, (1 - drop) * h0)
    a = x_start + 0.15 * (x_front - x_start)
    b = x_start + 0.75 * (x_front - x_start)
    sel = (x >= a) & (x <= b) & (W > 0)
    if sel.sum() < 5:
        return (
            math.nan,
            math.nan,
            (f"the track between x={a:.4g} and {b:.4g} spans fewer than 5 cells"),
        )
    if W[sel].max() >= 0.95 * len(y) * dy:
        return math.nan, math.nan, "the track fills the periodic width in the fitted range"
    coef, cov = np.polyfit(x[sel], W[sel], 1, cov=True)
    slope, se = coef[0], math.sqrt(cov[0, 0])
    psi = math.degrees(2 * math.atan(slope / 2))
    return psi, math.degrees(2 * se / (4 + slope**2) * 2), ""


#: a track whose lateral extent reaches this fraction of the periodic width Ly feels its
#: periodic images (measured at δ=1.2, α=0.015: ψ changes by … when Ly is doubled at
#: 0.79 Ly; notes/shallow-chute.md)
TRACK_SIDE_FRACTION = 0.9


def track_saturation(final, grid, track, q, level):
    """Why the avalanche's track is cut by the domain ('' if it is not): its lateral
    extent (depleted region h < 0.98 h0 or active zone A > level) reaching
    TRACK_SIDE_FRACTION of the periodic width, or the track itself reaching the outflow
    end: the rear edge of the active zone (where the measured track ends) within 10 of
    x = Lx, or the active zone gone at the end of the run (then its track runs out at the
    end). The downhill front leaving the chute does not cut the track behind it."""
    x, y = grid.axes_coords
    dy = y[1] - y[0]
    Ly = len(y) * dy
    w = max(
        float(track_width(final[1].data, dy, 0.98 * q["h0"]).max()),
        float(track_width(final[0].data, dy, level, below=False).max()),
    )
    why = []
    if w >= TRACK_SIDE_FRACTION * Ly:
        why.append(
            f"the track is {w:.4g} wide, ≥ {TRACK_SIDE_FRACTION:g} of the periodic "
            f"width Ly={Ly:g} (it meets its periodic images)"
        )
    t, xu, xd = track
    if xu.size and (not np.isfinite(xu[-1]) or float(xu[-1]) >= q["Lx"] - 10.0):
        why.append(
            f"the track reaches the outflow end x={q['Lx']:g} (the active zone "
            f"{'left the chute' if not np.isfinite(xu[-1]) else 'is at its end'})"
        )
    return "; ".join(why)


def avalanche_kind(h0, delta, A_final, v_up, v_down, level):
    """Kind of a 2D avalanche run started by a local perturbation of a static layer h0:

    * ``"unstable-layer"``: λ(h0, δ) > 0, the static layer itself is linearly unstable
      (h0 above the neutral curve h_c(δ), Eq. stab1): it fluidizes everywhere, there is
      no avalanche track and no opening angle;
    * ``"none"``: the perturbation decayed (max A < level at the end and no downhill
      front was tracked), e.g. below the existence limit h_s(δ);
    * ``"uphill"``: the rear edge climbs (uphill front speed > 0.05);
    * ``"triangular"``: otherwise (the avalanche moves only downhill)."""
    if growth_rate(h0, delta) > 0:
        return "unstable-layer"
    if float(np.max(A_final)) < level and not np.isfinite(v_down):
        return "none"
    return "uphill" if (np.isfinite(v_up) and v_up > 0.05) else "triangular"


def _run_2d(q, *, Nx, Ny, dt, t_end, snapshots=(), storage=None, info=None, quiet=True, threads=1):
    eq = ShallowChutePDE(
        alpha=q["alpha"],
        beta=q["beta"],
        delta0=q["delta"],
        alpha_bar=q.get("alpha_bar", 0.0),
        threads=threads,
        precision=q.get("precision", "double"),
    )
    grid = ShallowChutePDE.make_grid(q["Lx"], Nx, q["Ly"], Ny)
    x0 = q["Lx"] / 4
    state = eq.initial_state(
        grid,
        q["h0"],
        bump_amplitude=q["bump"],
        bump_width=q["bump_width"],
        bump_position=(x0, q["Ly"] / 2),
    )
    dt = _safe_dt(dt, min(grid.discretization), 2)
    interval = max(t_end / 100, dt)
    up = FrontTracker(q["level"], field=0, which="first", reduce="max", interrupts=interval)
    dn = FrontTracker(q["level"], field=0, which="last", reduce="max", interrupts=interval)
    trackers = [up, dn]
    snaps = None
    if snapshots:
        snaps = pde.trackers.DataTracker(lambda s: s.data.copy(), interrupts=list(snapshots))
        trackers.append(snaps)
    t0 = time.perf_counter()
    final, _, dt = _simulate_retry(
        eq, state, t_end, dt=dt, trackers=trackers, storage=storage, info=info, quiet=quiet
    )
    wall = time.perf_counter() - t0
    t = np.asarray(up.times)
    xu, xd = np.asarray(up.positions), np.asarray(dn.positions)
    Lx = q["Lx"]
    ok_u = np.isfinite(xu) & (xu > 10) & (t > 0.2 * t_end)
    ok_d = _before_exit(t, xu, xd, Lx, 10.0) & (t > 0.2 * t_end)
    vu = fit_speed(t[ok_u], -xu[ok_u], 0.5)[0] if ok_u.sum() >= 8 else math.nan
    vd = fit_speed(t[ok_d], xd[ok_d], 0.5)[0] if ok_d.sum() >= 8 else math.nan
    x, y = grid.axes_coords
    # the track is the region the avalanche has left behind: from the trigger point to
    # the rear (uphill) edge of the active zone (where A > level)
    xr = xu[np.isfinite(xu)][-1] if np.isfinite(xu).any() else Lx
    psi, psi_err, why = opening_angle(final[1].data, x, y, q["h0"], x0 + 2 * q["bump_width"], xr)
    kind = avalanche_kind(q["h0"], q["delta"], final[0].data, vu, vd, q["level"])
    saturated = track_saturation(final, grid, (t, xu, xd), q, q["level"])
    if kind in ("unstable-layer", "none"):  # no avalanche track: no angle
        psi = psi_err = math.nan
        why = f"no avalanche track ({kind})"
    elif saturated:
        psi = psi_err = math.nan
        why = saturated
    return dict(
        kind=kind,
        opening_angle_deg=psi,
        opening_angle_fit_error=psi_err,
        opening_angle_reason=why,
        saturated=saturated,
        uphill_front_speed=vu,
        downhill_front_speed=vd,
        wall=wall,
        dt=dt,
        snaps=snaps,
        grid=grid,
        final=final,
        track=(t, xu, xd),
    )


def _threads(p):
    """The scene's `threads` parameter: 'auto' (ShallowChutePDE's default) or an int."""
    t = p["threads"]
    return t if t == "auto" else int(t)


def _check_precision(p):
    from ..pdes.shallow_chute import PRECISIONS

    if p["precision"] not in PRECISIONS:
        raise ParameterError(
            f"precision must be one of {sorted(PRECISIONS)}, got {p['precision']!r}"
        )


def _resolve_preset(p):
    if p["preset"] not in PRESETS_2D:
        raise ParameterError(f"unknown preset {p['preset']!r}; allowed: {', '.join(PRESETS_2D)}")
    _check_precision(p)
    q = dict(PRESETS_2D[p["preset"]])
    for k in ("alpha", "beta", "delta", "h0", "t_end"):
        if p.get(k) is not None:
            q[k] = float(p[k])
    check_positive("alpha", q["alpha"])
    check_positive("beta", q["beta"], allow_zero=True)
    check_positive("h0", q["h0"])
    q.update(
        Lx=p["Lx"],
        Ly=p["Ly"],
        bump=p["bump"],
        bump_width=p["bump_width"],
        level=p["level"],
        alpha_bar=p["alpha_bar"],
        precision=p["precision"],
    )
    scale = q["t_end"] / PRESETS_2D[p["preset"]]["t_end"]
    q["snapshots"] = tuple(s * scale for s in q["snapshots"])
    return q


@scene(
    "avalanche-2d",
    "2D avalanche on a 400×200 chute: triangular (Fig. 4) or uphill (Fig. 5)",
    defaults=dict(
        preset="triangular",
        alpha=None,
        beta=None,
        delta=None,
        h0=None,
        t_end=None,
        alpha_bar=0.0,
        Lx=400.0,
        Ly=200.0,
        Nx=1200,
        Ny=600,
        dt=None,
        bump=1.0,
        bump_width=5.0,
        level=0.1,
        threads="auto",
        precision="double",
    ),
    quick=dict(Nx=300, Ny=150),
    limits=dict(
        alpha=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0),
        delta=Limit(-10.0, 10.0),
        h0=Limit(0.0, 100.0, low_inclusive=False),
        t_end=Limit(0.0, 1e6, low_inclusive=False),
        alpha_bar=Limit(0.0, 10.0),
        Lx=Limit(10.0, 1e5),
        Ly=Limit(1.0, 1e5),
        Nx=Limit(32, 1e5, integer=True, why="the error needs runs at Nx/2 and Nx/4"),
        Ny=Limit(8, 1e5, integer=True, why="the error needs runs at Ny/2 and Ny/4"),
        dt=Limit(0.0, 10.0, low_inclusive=False),
        bump=Limit(0.0, 10.0, low_inclusive=False),
        bump_width=Limit(0.1, 1e3),
        level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        threads=Limit(1, 64, integer=True, allow=("auto",)),
    ),
    figure="Figs. 4, 5",
    caption="Fig. 4: grey-coded h of a triangular avalanche at t=50, 200, 250 (α=0.15, β=0.25, "
    "δ=1.2, h0=3, point A of Fig. stab). Fig. 5: uphill avalanche at t=40, 100, 180 "
    "(α=0.05, β=0.25, δ=1.07, h0=5.5, point B); a small secondary avalanche in (c).",
    paper="triangular: the avalanche propagates only downhill and leaves a triangular track "
    "of opening angle ψ where h < h0, with h > h0 at its front; uphill: the avalanche "
    "also propagates uphill, the whole zone is in motion, secondary avalanches.",
)
def avalanche_2d(p, ctx):
    q = _resolve_preset(p)
    Nx, Ny = int(p["Nx"]), int(p["Ny"])
    # dt: given, or the preset's paper-grid step scaled with dx (CFL-limited)
    dt = p["dt"] if p["dt"] is not None else q["dt"] * (q["Lx"] / Nx) / (400.0 / 1200)
    res = _run_2d(
        q,
        Nx=Nx,
        Ny=Ny,
        dt=dt,
        t_end=q["t_end"],
        snapshots=q["snapshots"],
        storage=ctx.out,
        info=run_info(ctx.scene_name, p),
        quiet=ctx.quiet,
        threads=_threads(p),
    )
    runs = [res]
    for f in (2, 4):  # the error: the same run at 1/2 and 1/4 of the resolution
        if Nx // f >= 8 and Ny // f >= 4:
            runs.insert(
                0,
                _run_2d(
                    q,
                    Nx=Nx // f,
                    Ny=Ny // f,
                    dt=f * res["dt"],
                    t_end=q["t_end"],
                    threads=_threads(p),
                ),
            )
    if res["kind"] == "triangular":
        key = "opening_angle_deg"
        _, err = _angle_error(runs)
        of = (
            "opening_angle_deg (Richardson from 1/4, 1/2 and full resolution, measured "
            "order, ⊕ the fit's error)"
        )
    else:
        key = "uphill_front_speed"
        v = [r[key] for r in runs]
        err = (
            richardson3(v)["error"]
            if len(v) == 3 and all(map(math.isfinite, v))
            else richardson_error(v[-2], v[-1], UPWIND_ORDER, safety=RICHARDSON_SAFETY)
            if len(v) >= 2
            else math.nan
        )
        of = "uphill_front_speed (Richardson from 1/4, 1/2 and full resolution)"

    def draw(fig, axs):
        snaps = res["snaps"]
        lo = min(float(d[1].min()) for d in snaps.data)
        hi = max(float(d[1].max()) for d in snaps.data)
        for ax, t, d in zip(np.atleast_1d(axs), snaps.times, snaps.data):  # one grey scale
            ax.imshow(
                d[1].T,
                origin="lower",
                cmap="gray",
                extent=[0, q["Lx"], 0, q["Ly"]],
                vmin=lo,
                vmax=hi,
            )
            ax.set_title(f"h at t={t:g}")
        fig.suptitle(
            f"{res['kind']} avalanche: α={q['alpha']:g}, β={q['beta']:g}, "
            f"δ={q['delta']:g}, h0={q['h0']:g}"
        )

    if res["snaps"] is not None and res["snaps"].data:
        n = len(res["snaps"].data)
        ctx.save_figure(f"avalanche_2d_{p['preset']}.png", draw, nrows=n, figsize=(6, 3 * n))
    return {
        "kind": res["kind"],
        "opening_angle_deg": res["opening_angle_deg"],
        "opening_angle_reason": res["opening_angle_reason"],
        "uphill_front_speed": res["uphill_front_speed"],
        "downhill_front_speed": res["downhill_front_speed"],
        "error_estimate": err,
        "error_estimate_of": of,
        "wall_time_s": res["wall"],
        "dt": res["dt"],
    }


#: the smallest order of convergence of ψ measured (first-order scheme): 0.87 at δ=1.2 and
#: 1.11 at δ=1.15 (α=0.015, 150×75, 300×150, 600×300; notes/shallow-chute.md); used when
#: only two resolutions give an angle
ANGLE_ORDER_MIN = 0.87


def _angle_error(runs):
    """(ψ at the finest of `runs` (coarse to fine, spacing halved each), its error): the
    Richardson estimate with the measured order (`richardson3`, three angles) or with
    ANGLE_ORDER_MIN (two), plus the finest fit's own error; NaN if fewer than two."""
    psi = [r["opening_angle_deg"] for r in runs]
    fit = [r["opening_angle_fit_error"] for r in runs]
    ok = [i for i, v in enumerate(psi) if math.isfinite(v)]
    if not math.isfinite(psi[-1]):
        return math.nan, math.nan
    if len(ok) == 3:
        return psi[-1], richardson3(psi, fit)["error"]
    if len(runs) >= 2 and math.isfinite(psi[-2]):
        return psi[-1], (
            richardson_error(psi[-2], psi[-1], ANGLE_ORDER_MIN, safety=RICHARDSON_SAFETY) + fit[-1]
        )
    return psi[-1], math.nan


def _opening_angle_point(point):
    """ψ at one δ with its error from the runs at 1/2 and 1/4 of the resolution (module
    level, for Dask). A track cut by the domain (`track_saturation`) is run once more on
    a domain twice as wide (side) or 1.5× as long (end); if it is still cut, ψ is NaN with
    the reason. Returns dict(psi, error, kind, reason, Lx, Ly)."""
    q, Nx, Ny, dt, t_end = point
    q = dict(q)
    r = _run_2d(q, Nx=Nx, Ny=Ny, dt=dt, t_end=t_end)
    note = ""
    if r["kind"] == "triangular" and r["saturated"]:
        note = f"domain enlarged: {r['saturated']}"
        if "periodic width" in r["saturated"]:
            q["Ly"], Ny = 2 * q["Ly"], 2 * Ny
        if "outflow end" in r["saturated"]:  # a longer chute (same dx)
            q["Lx"], Nx = 1.5 * q["Lx"], int(round(1.5 * Nx))
        r = _run_2d(q, Nx=Nx, Ny=Ny, dt=dt, t_end=t_end)
    runs = [r]
    if math.isfinite(r["opening_angle_deg"]):
        for f in (2, 4):
            if Nx // f >= 8 and Ny // f >= 4:
                runs.insert(0, _run_2d(q, Nx=Nx // f, Ny=Ny // f, dt=f * r["dt"], t_end=t_end))
    psi, err = _angle_error(runs)
    reason = "; ".join(s for s in (note, r["opening_angle_reason"]) if s)
    return dict(psi=psi, error=err, kind=r["kind"], reason=reason, Lx=q["Lx"], Ly=q["Ly"])


@scene(
    "opening-angle",
    "opening angle ψ of triangular avalanches vs δ (β=0.25, α=0.015)",
    defaults=dict(
        deltas=[1.13, 1.15, 1.17, 1.2, 1.22],
        alpha=0.015,
        beta=0.25,
        h0=3.0,
        t_end=250.0,
        Lx=400.0,
        Ly=200.0,
        Nx=1200,
        Ny=600,
        dt=0.025,
        bump=1.0,
        bump_width=5.0,
        level=0.1,
        alpha_bar=0.0,
        workers=0,
        scheduler="",
        precision="double",
    ),
    quick=dict(deltas=[1.15, 1.2], Nx=200, Ny=100, dt=0.15, t_end=250.0),
    limits=dict(
        deltas=Limit(-10.0, 10.0),
        alpha=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0),
        h0=Limit(0.0, 100.0, low_inclusive=False),
        t_end=Limit(0.0, 1e6, low_inclusive=False),
        Lx=Limit(10.0, 1e5),
        Ly=Limit(1.0, 1e5),
        Nx=Limit(32, 1e5, integer=True, why="the error needs runs at Nx/2 and Nx/4"),
        Ny=Limit(8, 1e5, integer=True, why="the error needs runs at Ny/2 and Ny/4"),
        dt=Limit(0.0, 10.0, low_inclusive=False),
        bump=Limit(0.0, 10.0, low_inclusive=False),
        bump_width=Limit(0.1, 1e3),
        level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        alpha_bar=Limit(0.0, 10.0),
        workers=Limit(0, 64, integer=True),
    ),
    figure="inset of Fig. stab",
    caption="Inset: ψ (in degrees) vs δ for β=0.25 and α=0.015.",
    paper="ψ(δ) of the triangular track (the inset's numbers are not given in the text)",
)
def opening_angle_scene(p, ctx):
    _check_precision(p)
    points = []
    for d in p["deltas"]:
        q = dict(
            alpha=p["alpha"],
            beta=p["beta"],
            delta=float(d),
            h0=p["h0"],
            Lx=p["Lx"],
            Ly=p["Ly"],
            bump=p["bump"],
            bump_width=p["bump_width"],
            level=p["level"],
            alpha_bar=p["alpha_bar"],
            precision=p["precision"],
        )
        points.append((q, int(p["Nx"]), int(p["Ny"]), p["dt"], p["t_end"]))
    res = parallel_map(_opening_angle_point, points, workers=p["workers"], scheduler=p["scheduler"])
    out_d = [float(d) for d in p["deltas"]]
    out_psi = [r["psi"] for r in res]
    errs = [r["error"] for r in res]

    def draw(fig, ax):
        ax.errorbar(out_d, out_psi, yerr=errs, fmt="o-")
        ax.set_xlabel("δ")
        ax.set_ylabel("ψ (degrees)")
        ax.set_title(f"β={p['beta']:g}, α={p['alpha']:g}, h0={p['h0']:g}")

    ctx.save_figure("opening_angle.png", draw, figsize=(4.5, 3.5))
    return {
        "delta": out_d,
        "opening_angle_deg": out_psi,
        "opening_angle_error": errs,
        "kind": [r["kind"] for r in res],
        "opening_angle_reason": [r["reason"] for r in res],
        "domain": [[r["Lx"], r["Ly"]] for r in res],
        "error_estimate": _max_finite(errs),
        "error_estimate_of": "opening_angle_deg (the largest of opening_angle_error: "
        "Richardson from 1/4, 1/2 and full resolution with the "
        "measured order ⊕ the fit's error; NaN where the track was "
        "cut by the domain, see opening_angle_reason)",
    }


# --- transition line ---------------------------------------------------------------------
#
# The triangular/uphill boundary at fixed δ is the smallest h0 for which the rear (uphill)
# edge of the avalanche started by a localized perturbation keeps climbing. Because of the
# velocity gap (Fig. 9) the uphill speed jumps from <= 0 to V0 > 0 there, so each run is
# classified by the late-time speed of its rear edge, and h0 is bisected.
#
# Why the old version returned NaN for β=3.15, α=0.025 at δ <= 1 (see notes/transition-line-fig8.md):
# for δ <= 1 there is no h_c, so the upper bracket was 3·h_int6 (10.2 at δ=1): there the
# uphill front is fast (≈ 2.6), reaches the top of the chute before t_end, and the speed
# fit over the last half of the track (mostly after the front had left) was noise
# (0.23 ± 2.4), so the run was called 'downhill' and the bracket rejected. In addition the
# old bump (amplitude 1, width 5) often decays in this linearly stable layer (δ < 1) at
# large β even where a larger perturbation climbs: at δ=0.8 it puts the line at 6.27
# instead of 5.73 (dx=0.5).
# Here the run stops when the rear edge reaches the top (then it is uphill), the speed is
# fitted over the last third of the run only, the upper bracket is found by stepping up
# from the α→0 line (Eq. int6) instead of a fixed multiple, and the Fig. 8 preset uses a
# wider, stronger perturbation; the result is checked against dx/2 (and dt/2), against
# another perturbation and against a 1.5× longer run.

TRANSITION_PRESETS = {
    # Fig. stab (dot-dashed line, circles): β=0.25, α=0.05 (μ=0.4)
    "stab": dict(
        alpha=0.05,
        beta=0.25,
        deltas=[1.0, 1.05, 1.1, 1.15, 1.2],
        bump=1.0,
        bump_width=5.0,
        check_deltas=[1.05],
        check_bump=1.5,
        check_bump_width=10.0,
        bvp_deltas=[0.9, 0.95, 1.0, 1.05, 1.1, 1.15],
        window=300.0,
    ),
    # Fig. 8 (dot-dashed line): β=3.15, α=0.025 (μ=0.2). A perturbation of amplitude 1
    # and width 5 decays in the subcritical layer at this β (see above): use 2 and 40.
    # (A still larger one, 3 and 80, reaches the outflow end at x = L and is not used.)
    "fig8": dict(
        alpha=0.025,
        beta=3.15,
        deltas=[0.65, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2],
        bump=2.0,
        bump_width=40.0,
        check_deltas=[0.65, 0.8],
        check_bump=1.0,
        check_bump_width=20.0,
        bvp_deltas=[0.58, 0.6, 0.62, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0, 1.1, 1.2],
        window=600.0,
    ),  # the bump (±3 widths) must fit between the top and x0
}
TRANSITION_CHECKS = ("resolution", "perturbation", "duration")
TRIGGERS = ("bump", "front")
DECISIONS = ("deceleration", "fixed")  # how a run is called uphill (`_is_uphill`)
FRONT_TRIGGER_WIDTH = 5.0  # width of the tanh step of trigger='front' (its check: 4×)


class _RearEdgeTracker(FrontTracker):
    """FrontTracker of the uphill (first) crossing of A = level that ends the run once the
    crossing reaches x <= margin (the front arrived at the top: uphill) or max A fell below
    level/4 (no fluidized region left: it decayed or flowed out at x = L)."""

    def __init__(self, level, margin, interrupts):
        super().__init__(level, field=0, which="first", interrupts=interrupts)
        self.margin = float(margin)
        self.outcome = None

    def handle(self, state, t):
        super().handle(state, t)
        x = self.positions[-1]
        if np.isfinite(x) and x <= self.margin:
            self.outcome = "top"
        elif float(state[0].data.max()) < 0.25 * self.level:
            self.outcome = "decayed"
        if self.outcome is not None:
            from pde.trackers.base import FinishedSimulation

            raise FinishedSimulation(self.outcome)


def _rear_edge_run(kw):
    """One 1D run for the transition line (module level, for Dask).

    kw: delta, h0, alpha, beta, alpha_bar, L, dx, dt, t_end, x0, bump, width, level, v_min
    and optionally trigger: 'bump' (default; a Gaussian of A, height bump, width `width`, at
    x0) or 'front' (A = A3(δ, h0)·½[1 + tanh((x − x0)/w)], w = front_width, default 5:
    an avalanche's rear edge; it climbs wherever a stable uphill front exists, i.e. down
    to the existence limit of the travelling-wave BVP or just above it).
    Returns dict(kind='uphill' | 'triangular' | 'none', rear_speed (>0 = uphill),
    rear_speed_error, t_stop, outcome). 'uphill': the rear edge reached the top of the
    chute, or climbs at > max(v_min, 3·error) over the last third of the run;
    'triangular': a fluidized region persists but its rear edge does not climb;
    'none': no fluidized region left (it decayed, or the avalanche flowed out at x = L).
    """
    N = int(round(kw["L"] / kw["dx"]))
    eq = ShallowChutePDE(
        alpha=kw["alpha"], beta=kw["beta"], delta0=kw["delta"], alpha_bar=kw["alpha_bar"]
    )
    grid = ShallowChutePDE.make_grid(kw["L"], N)
    if kw.get("trigger", "bump") == "front":  # the layer below x0 fluidized (A = A3)
        try:
            amp = uphill_front_amplitude(kw["delta"], kw["h0"])
        except ParameterError:
            amp = 1.0
        state = eq.initial_state(
            grid,
            kw["h0"],
            front_amplitude=amp,
            front_position=kw["x0"],
            front_width=kw.get("front_width", FRONT_TRIGGER_WIDTH),
        )
    else:
        state = eq.initial_state(
            grid,
            kw["h0"],
            bump_amplitude=kw["bump"],
            bump_position=kw["x0"],
            bump_width=kw["width"],
        )
    dt = _safe_dt(kw["dt"], grid.discretization[0], 1)
    t_end = float(kw["t_end"])
    margin = max(20.0, 2 * kw["width"])
    tr = _RearEdgeTracker(kw["level"], margin, interrupts=max(t_end / 300, dt))
    _, _, dt = _simulate_retry(eq, state, t_end, dt=dt, trackers=[tr])
    t = np.asarray(tr.times)
    x = np.asarray(tr.positions)
    v = err = math.nan
    if tr.outcome == "top":
        kind = "uphill"
    elif tr.outcome == "decayed":
        kind = "none"
    else:
        late = (t >= 2.0 / 3.0 * t_end) & np.isfinite(x)
        if late.sum() < 8:
            kind = "none"
        else:
            v, err = fit_speed(t[late], -x[late], 1.0)
            kind = "uphill" if v > max(kw["v_min"], 3 * err) else "triangular"
    return dict(
        kind=kind,
        rear_speed=v,
        rear_speed_error=err,
        t_stop=float(t[-1]) if t.size else 0.0,
        outcome=tr.outcome or "t_end",
        dt=dt,
    )


def _is_uphill(p, delta, h0, **over):
    """Whether a perturbation of a layer h0 at δ gives an uphill avalanche (one run).

    decide='deceleration' (default): a `_fold_run` in a window moving with the front,
    until it has converged (uphill) or collapsed / passed the fold's ghost (not uphill),
    capped at t_end (a run still climbing then counts as uphill and is recorded in
    `undecided` of `p`, if given). decide='fixed': `_rear_edge_run`, the rear edge's
    speed over the last third of a chute of length L at t_end (counts fronts that
    collapse after t_end as uphill: the ghost of the fold)."""
    kw = _front_kwargs(p, delta=delta, h0=h0, trigger=p.get("trigger", "bump"))
    kw.update(over)
    if p.get("decide", "fixed") == "fixed":
        return _rear_edge_run(kw)["kind"] == "uphill"
    kw.update(window=p["window"], t_max=kw["t_end"], accel_tol=p["accel_tol"])
    r = _fold_run(kw)
    if r["kind"] == "undetermined" and isinstance(p.get("undecided"), list):
        p["undecided"].append((float(delta), float(h0)))
    return r["kind"] != "not-uphill"


def _transition_point(point):
    """Transition thickness at one δ (module level, for Dask): step from a starting
    guess (default: the α→0 line, Eq. int6) by factors of `step` until the uphill /
    not-uphill change is bracketed, then bisect to a relative half-width `h_tol`.

    point = (p, delta[, over[, guess]]), `over` overrides run parameters (dx, dt, bump,
    ...). Returns dict(h, error (bisection half-width), status, n_runs, lo, hi,
    h_infinite_viscosity, h_single_mode, h_c). status: 'bracketed', 'merges-with-h_c'
    (no uphill run below 0.98 h_c; the line lies in [0.98, 1] h_c), 'uphill-at-lower-limit'
    or 'no-uphill-below-upper-limit' (both give NaN)."""
    p, d, *rest = point
    p = dict(p, undecided=[])  # runs not decided by t_end (decide='deceleration')
    over = dict(rest[0]) if rest else {}
    guess = rest[1] if len(rest) > 1 else None
    iv = transition_thickness(d, "infinite-viscosity")
    sm = transition_thickness(d, "single-mode") if d > HD_DELTA_MIN else math.nan
    hc = math.pi / (2 * math.sqrt(d - 1)) if d > 1 else math.inf
    # above h_c the static layer is linearly unstable, the front into it always climbs:
    # the line lies below h_c. Without h_c (δ <= 1) search up to h_max_factor·h_int6
    h_top = 0.98 * hc if math.isfinite(hc) else float(p["h_max_factor"]) * iv
    h_bottom = 0.5 * iv
    f = float(p["step"])
    runs = {}

    def up(h):
        if h not in runs:
            runs[h] = _is_uphill(p, d, h, **over)
        return runs[h]

    res = dict(
        h=math.nan,
        error=math.nan,
        lo=math.nan,
        hi=math.nan,
        h_infinite_viscosity=iv,
        h_single_mode=sm,
        h_c=hc,
    )
    h = min(guess if guess and math.isfinite(guess) else iv, h_top)
    if up(h):
        hi, lo = h, h / f
        while up(lo):
            hi, lo = lo, lo / f
            if lo < h_bottom:
                return dict(res, status="uphill-at-lower-limit", n_runs=len(runs))
    else:
        lo, hi = h, min(h * f, h_top)
        while not up(hi):
            if hi >= h_top:
                if math.isfinite(hc):
                    return dict(
                        res,
                        h=0.99 * hc,
                        error=0.01 * hc,
                        lo=0.98 * hc,
                        hi=hc,
                        status="merges-with-h_c",
                        n_runs=len(runs),
                    )
                return dict(res, status="no-uphill-below-upper-limit", n_runs=len(runs))
            lo, hi = hi, min(hi * f, h_top)
    for _ in range(int(p["bisect"])):
        if 0.5 * (hi - lo) <= float(p["h_tol"]) * 0.5 * (hi + lo):
            break
        mid = 0.5 * (lo + hi)
        if up(mid):
            hi = mid
        else:
            lo = mid
    und = [h for _, h in p["undecided"]]
    return dict(
        res,
        h=0.5 * (lo + hi),
        error=0.5 * (hi - lo),
        lo=lo,
        hi=hi,
        status="bracketed",
        n_runs=len(runs),
        undecided=und,
        hi_undecided=hi in und,
    )


def _front_existence(p, deltas):
    """The existence limit of the uphill front (SciPy BVP, the fold of the branch of
    travelling fronts; pde_granular.theory.travelling_front) at the scene's deltas and
    bvp_deltas, if `bvp` (and ᾱ = 0: the BVP has no convective term). Returns (line dict
    or None, scene keys: h_front_existence, …_error, V0_front_existence at `deltas`,
    front_existence = the whole line with its status per δ and wall time)."""
    nan = [math.nan] * len(deltas)
    if not int(p["bvp"]) or p["alpha_bar"] != 0:
        why = "bvp=0" if not int(p["bvp"]) else "alpha_bar != 0 (the BVP has no ᾱ term)"
        return None, {
            "h_front_existence": nan,
            "h_front_existence_error": nan,
            "V0_front_existence": nan,
            "front_existence": {"available": False, "reason": why},
        }
    t0 = time.perf_counter()
    ds = sorted(set(deltas) | set(p["bvp_deltas"]))
    line = uphill_front_existence_line(p["alpha"], p["beta"], ds)
    at = {d: k for k, d in enumerate(line["delta"])}
    line = dict(line, available=True, wall_time_s=time.perf_counter() - t0)
    return line, {
        "h_front_existence": [line["h"][at[d]] for d in deltas],
        "h_front_existence_error": [line["h_error"][at[d]] for d in deltas],
        "V0_front_existence": [line["V0"][at[d]] for d in deltas],
        "front_existence": line,
    }


def _resolve_transition(p):
    if p["preset"] not in TRANSITION_PRESETS:
        raise ParameterError(
            f"unknown preset {p['preset']!r}; allowed: {', '.join(TRANSITION_PRESETS)}"
        )
    q = dict(p)
    pre = TRANSITION_PRESETS[p["preset"]]
    for k, v in pre.items():
        if q.get(k) in (None, []):
            q[k] = v
    q["deltas"] = [float(d) for d in q["deltas"]]
    check_positive("alpha", q["alpha"])
    check_positive("beta", q["beta"], allow_zero=True)
    check_positive("bump", q["bump"])
    check_positive("bump_width", q["bump_width"])
    check_range("step", q["step"], 1.01, 2.0)
    check_range("h_tol", q["h_tol"], 1e-4, 0.5)
    check_range("check_h_tol", q["check_h_tol"], 1e-4, 0.5)
    check_positive("check_bump", q["check_bump"])
    check_positive("check_bump_width", q["check_bump_width"])
    check_range("h_max_factor", q["h_max_factor"], 1.0, 20.0)
    check_positive("v_min", q["v_min"])
    q["check_deltas"] = [float(d) for d in q["check_deltas"]]
    q["bvp_deltas"] = [float(d) for d in q["bvp_deltas"]]
    if q["trigger"] not in TRIGGERS:
        raise ParameterError(f"unknown trigger {q['trigger']!r}; allowed: {', '.join(TRIGGERS)}")
    if q["decide"] not in DECISIONS:
        raise ParameterError(f"unknown decide={q['decide']!r}; allowed: {', '.join(DECISIONS)}")
    for d in q["deltas"] + q["check_deltas"] + q["bvp_deltas"]:
        check_range("deltas", d, 0.56, 1.99)  # Eq. (int6) has a root for δ > ½ (NOTES 7)
    checks = [c for c in str(q["checks"]).replace(" ", "").split("+") if c]
    for c in checks:
        if c not in TRANSITION_CHECKS:
            raise ParameterError(
                f"unknown check {c!r} in checks={q['checks']!r}; allowed: "
                f"{'+'.join(TRANSITION_CHECKS)} (joined by '+') or ''"
            )
    q["checks"] = checks
    return q


_TL_DEFAULTS = dict(
    preset="stab",
    deltas=[],
    alpha=None,
    beta=None,
    alpha_bar=0.0,
    bump=None,
    bump_width=None,
    check_bump=None,
    check_bump_width=None,
    bisect=12,
    h_tol=0.005,
    check_h_tol=0.001,
    step=1.1,
    h_max_factor=4.0,
    v_min=0.1,
    L=1000.0,
    dx=0.5,
    dt=0.01,
    t_end=5000.0,
    x0=750.0,
    level=0.1,
    check_deltas=[],
    checks="resolution+perturbation",
    workers=0,
    scheduler="",
    trigger="bump",
    bvp=1,
    bvp_deltas=[],
    decide="deceleration",
    window=None,
    accel_tol=1e-6,
    alpha0_check=1,
)
_TL_QUICK = dict(
    deltas=[1.0, 1.1],
    h_tol=0.005,
    check_h_tol=0.002,
    dx=1.0,
    dt=0.02,
    t_end=4000.0,
    L=700.0,
    x0=525.0,
    checks="resolution",
    bvp_deltas=[1.0, 1.1],
)
_TL_LIMITS = dict(
    deltas=Limit(0.56, 1.99, why="Eq. (int6) has a root for δ > ½ (NOTES 7); c(δ) > 0"),
    check_deltas=Limit(0.56, 1.99),
    bvp_deltas=Limit(0.56, 1.99),
    alpha=Limit(0.0, 10.0, low_inclusive=False),
    beta=Limit(0.0, 100.0),
    alpha_bar=Limit(0.0, 10.0),
    bump=Limit(0.0, 10.0, low_inclusive=False),
    bump_width=Limit(0.5, 100.0),
    check_bump=Limit(0.0, 10.0, low_inclusive=False),
    check_bump_width=Limit(0.5, 100.0),
    bisect=Limit(1, 100, integer=True),
    h_tol=Limit(1e-4, 0.5),
    check_h_tol=Limit(1e-4, 0.5),
    step=Limit(1.01, 2.0),
    h_max_factor=Limit(1.0, 20.0),
    v_min=Limit(0.0, 10.0, low_inclusive=False),
    L=Limit(50.0, 1e5),
    dx=Limit(0.05, 4.0, why="the resolution check runs at dx/2"),
    dt=Limit(0.0, 1.0, low_inclusive=False, why="also ≤ 0.9 dx²/2 (capped there)"),
    t_end=Limit(4 * FOLD_WINDOW, 1e6, why="decide='deceleration' needs ≥ 3 windows of 100"),
    x0=Limit(0.0, 1e5),
    level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
    workers=Limit(0, 64, integer=True),
    bvp=Limit(0, 1, integer=True),
    window=Limit(100.0, 1e5),
    accel_tol=Limit(0.0, 1e-3, low_inclusive=False),
    alpha0_check=Limit(0, 1, integer=True),
)


def _tl_coverage(preset_deltas, **extra):
    """Coverage points of the transition line: one δ each, against the BVP existence
    limit (the α → 0 check, an understood disagreement, is off), bisected finely so that
    the estimate is the resolution error, not the bracket."""
    return [
        CoveragePoint(
            dict(
                deltas=[d],
                check_deltas=[d],
                bvp_deltas=[d],
                alpha0_check=0,
                h_tol=0.001,
                check_h_tol=0.001,
                workers=1,
                **extra,
            ),
            quick=True,
            slow=True,
            label=f"delta={d:g}" + "".join(f",{k}={v}" for k, v in extra.items()),
        )
        for d in preset_deltas
    ]


@scene(
    "transition-line-fig8",
    "Fig. 8: triangular/uphill boundary for β=3.15, α=0.025 (= transition-line preset=fig8)",
    defaults=dict(_TL_DEFAULTS, preset="fig8"),
    quick=dict(_TL_QUICK, deltas=[0.8, 1.0], check_deltas=[0.8], bvp_deltas=[0.8, 1.0]),
    limits=_TL_LIMITS,
    coverage=_tl_coverage([0.9, 1.0, 1.2], trigger="front"),
    figure="Fig. 8",
    caption="Comparison of theoretical and experimental phase diagrams; dot-dashed: the "
    "boundary between triangular and uphill avalanches for β=3.15, α=0.025 (μ=0.2); "
    "dotted: the transition curve in the infinite viscosity limit.",
    paper="the finite-α line (β=3.15, α=0.025) lies close above the dotted α→0 line "
    "(Eq. int6) over the experimental range (no numbers in the text).",
)
@scene(
    "transition-line",
    "triangular/uphill boundary h(δ) from 1D A–h runs vs the α→0 lines (Eqs. int6, hd)",
    defaults=_TL_DEFAULTS,
    quick=_TL_QUICK,
    limits=_TL_LIMITS,
    coverage=_tl_coverage([1.0, 1.05, 1.1]),
    figure="Figs. stab, 8",
    caption="Fig. stab dot-dashed/circles: transition line triangular→uphill from the A–h "
    "model for β=0.25, α=0.05 (μ=0.4); Fig. 8: the same for β=3.15, α=0.025 beside "
    "the infinite-viscosity line (dotted).",
    paper="the finite-α line lies above the α→0 (infinite-viscosity) line, which is its lower "
    "bound; both lie between h_s and h_c. Fig. 8 (preset fig8): the finite-α line "
    "(β=3.15, α=0.025) lies close above the dotted α→0 line over the experimental range.",
)
def transition_line(p, ctx):
    """preset 'stab' (Fig. stab: β=0.25, α=0.05) or 'fig8' (Fig. 8: β=3.15, α=0.025);
    alpha, beta, deltas, bump, bump_width, check_deltas, check_bump, check_bump_width
    override the preset. trigger: 'bump' (the paper's localized perturbation) or 'front'
    (the layer below x0 fluidized). checks: any of resolution (dx/2 and dt/2),
    perturbation (bump check_bump, width check_bump_width; for trigger='front' a 4× wider
    front), duration (1.5× t_end), joined by '+'; each is a bisection at each of
    check_deltas to check_h_tol, compared with a reference bisection there. bvp=1 adds
    the existence limit of the uphill front (travelling-wave BVP) at deltas ∪ bvp_deltas."""
    try:
        from ..theory.stationary import existence_thickness as h_s_of
    except ImportError:  # pragma: no cover - provided by the stationary theory
        h_s_of = None
    p = _resolve_transition(p)
    deltas = p["deltas"]
    t0 = time.perf_counter()
    res = parallel_map(
        _transition_point, [(p, d) for d in deltas], workers=p["workers"], scheduler=p["scheduler"]
    )
    wall_main = time.perf_counter() - t0
    h_fin = [r["h"] for r in res]
    h_fin_err = [r["error"] for r in res]
    # checks at each of check_deltas: the same bisection with one change, started from the
    # result there and bisected to the finer tolerance check_h_tol (as is a reference
    # bisection), so that the change is resolved and not hidden by the bisection step
    over = {
        "resolution": dict(dx=p["dx"] / 2, dt=p["dt"] / 2),
        "perturbation": (
            dict(bump=p["check_bump"], width=p["check_bump_width"])
            if p["trigger"] == "bump"
            else dict(front_width=4 * FRONT_TRIGGER_WIDTH)
        ),
        "duration": dict(t_end=1.5 * p["t_end"]),
    }
    t1 = time.perf_counter()
    sens = {c: [] for c in p["checks"]}
    rel2_at = {}
    if p["checks"]:
        pc = dict(p, h_tol=p["check_h_tol"])
        names = ["reference"] + p["checks"]
        for dc in p["check_deltas"]:
            start = res[deltas.index(dc)]["h"] if dc in deltas else None
            chk = parallel_map(
                _transition_point,
                [(pc, dc, over.get(c, {}), start) for c in names],
                workers=p["workers"],
                scheduler=p["scheduler"],
            )
            ref = chk[0]
            rel2_at[dc] = 0.0
            for c, r in zip(names[1:], chk[1:]):
                diff = abs(r["h"] - ref["h"])
                sens[c].append(
                    dict(
                        delta=dc,
                        change=over[c],
                        h=ref["h"],
                        h_error=ref["error"],
                        h_changed=r["h"],
                        h_changed_error=r["error"],
                        difference=diff,
                        relative_difference=diff / ref["h"],
                        bracket_status=r["status"],
                    )
                )
                # the resolution change dx → dx/2 is the Richardson estimate's |Δ|: the error
                # at dx is |Δ|·2^p/(2^p − 1) (p = FRONT_FOLD_ORDER, measured), × the safety;
                # |Δ| is known only to the two bisection half-widths: the largest one counts
                if c == "resolution":
                    k = 2.0**FRONT_FOLD_ORDER
                    scale = RICHARDSON_SAFETY * k / (k - 1.0)
                    diff_max = diff + ref["error"] + r["error"]
                else:
                    scale, diff_max = 1.0, diff
                rel2_at[dc] += (scale * diff_max / ref["h"]) ** 2
    wall_checks = time.perf_counter() - t1
    # total error of each point: bisection half-width and the relative changes of the
    # checks at the nearest of check_deltas (scaled to h; the resolution change by the
    # Richardson factor), added in quadrature
    h_tot = []
    for d, h, e in zip(deltas, h_fin, h_fin_err):
        rel2 = rel2_at[min(rel2_at, key=lambda c: abs(c - d))] if rel2_at else 0.0
        h_tot.append(math.sqrt(e * e + rel2 * h * h))
    fe, fe_keys = _front_existence(p, deltas)
    verdicts = _transition_verdicts(p, deltas, res, h_fin, h_tot, fe_keys, bool(rel2_at))

    def draw(fig, ax):
        if fe is not None:
            ax.plot(
                fe["delta"],
                fe["h"],
                "s-",
                ms=3,
                lw=1,
                color="C5",
                label="front existence limit (BVP)",
            )
        # Eq. (int6) costs ~0.2 s per point: 25 points, denser near δ = ½
        dd = 0.5 + np.geomspace(0.06, 1.1, 25)
        ax.plot(
            dd,
            [transition_thickness(x, "infinite-viscosity") for x in dd],
            ":",
            label="α→0, Eq. (int6)",
        )
        ax.plot(
            dd,
            [transition_thickness(x, "single-mode") for x in dd],
            "-.",
            lw=0.8,
            label="α→0 single mode, Eq. (hd)",
        )
        d1 = np.linspace(1.001, 1.6, 200)
        ax.plot(d1, np.pi / (2 * np.sqrt(d1 - 1)), "--", label="h_c (stab1)")
        if h_s_of is not None:
            ax.plot(dd, [h_s_of(x) for x in dd], "-", label="h_s (hmin)")
        ax.errorbar(
            deltas,
            h_fin,
            yerr=h_tot,
            fmt="o-.",
            label=f"A–h runs α={p['alpha']:g}, β={p['beta']:g}",
        )
        ax.set_ylim(0, 12)
        ax.set_xlim(0.55, 1.6)
        ax.set_xlabel("δ")
        ax.set_ylabel("h")
        ax.legend(fontsize=8)
        ax.set_title(f"triangular/uphill transition, β={p['beta']:g}, α={p['alpha']:g}")

    ctx.save_figure("transition_line.png", draw, figsize=(5.5, 4.5))
    errs = h_tot + [c["difference"] for cs in sens.values() for c in cs]
    out = {
        **fe_keys,
        "delta": deltas,
        "h_finite_alpha": h_fin,
        "h_finite_alpha_error": h_fin_err,
        "h_finite_alpha_total_error": h_tot,
        "h_infinite_viscosity": [r["h_infinite_viscosity"] for r in res],
        "h_single_mode": [r["h_single_mode"] for r in res],
        "h_c": [r["h_c"] for r in res],
        "bracket_status": [r["status"] for r in res],
        "n_runs": [r["n_runs"] for r in res],
        "undecided_runs": [len(r.get("undecided", [])) for r in res],
        "sensitivity": sens,
        "alpha": p["alpha"],
        "beta": p["beta"],
        "bump": p["bump"],
        "bump_width": p["bump_width"],
        "trigger": p["trigger"],
        "decide": p["decide"],
        "wall_time_line_s": wall_main,
        "wall_time_checks_s": wall_checks,
        "error_estimate": _max_finite(errs),
        "error_estimate_of": "h_finite_alpha: max of h_finite_alpha_total_error (bisection "
        "half-width ⊕ relative changes under the checks at the nearest "
        "of check_deltas: dx/2 and dt/2 (Richardson factor, measured "
        "order), other perturbation, 1.5× t_end)",
    }
    attach_checks(out, *verdicts)
    return out


def _transition_verdicts(p, deltas, res, h_fin, h_tot, fe_keys, have_checks):
    """The verdicts of the transition line at each δ: against the existence limit of the
    uphill front (the travelling-wave BVP; the sharp line of the continuum model) and,
    with alpha0_check, against the α → 0 line Eq. (int6) (an understood disagreement at
    finite α: its explanation gives the numbers)."""
    out = []
    hb = fe_keys.get("h_front_existence", [])
    hbe = fe_keys.get("h_front_existence_error", [])
    src = "theory.travelling_front.uphill_front_existence_line (BVP fold at fixed δ)"
    for k, (d, r) in enumerate(zip(deltas, res)):
        why = ""
        if r["status"] != "bracketed":
            why = f"the runs' line at δ={d:g} is {r['status']}"
        elif not have_checks:
            why = "no resolution check (checks='' ): the error estimate is the bisection only"
        elif r.get("hi_undecided"):
            why = (
                f"the run at the upper bracket h={r['hi']:.5g} was not decided by "
                f"t_end={p['t_end']:g}"
            )
        name = f"h_finite_alpha[delta={d:g}]"
        ref = hb[k] if k < len(hb) else math.nan
        rec = check(
            name,
            h_fin[k],
            ref,
            h_tot[k],
            reference_error=hbe[k] if k < len(hbe) and math.isfinite(hbe[k]) else 0.0,
            source=src,
            reason=why or ("" if math.isfinite(ref) else "no BVP existence limit at this δ"),
        )
        if rec["status"] == "disagrees" and h_fin[k] > ref:
            if p["trigger"] == "bump":
                rec["explanation"] = (
                    f"the bump ({p['bump']:g}, width {p['bump_width']:g}) line is a "
                    f"nucleation threshold, a different quantity from the existence limit: "
                    f"between the two, fronts exist and climb (started from a front, "
                    f"trigger='front', runs climb down to the limit: δ=1.0 3.916, 3.940, "
                    f"3.951 at dx=1, 0.5, 0.25 → 3.963 vs the BVP 3.960 at β=3.15, "
                    f"α=0.025), but this bump does not start one (at δ=0.8 the bump line is "
                    f"5.726 at dx=0.5 vs the limit 5.492: +4.3 %, growing as dx → 0); "
                    f"notes/shallow-chute.md"
                )
            elif d <= 0.85:
                rec["explanation"] = (
                    "at δ ≲ 0.8 the fronts just above the fold are unstable: the limit of "
                    "stable fronts lies above the existence limit (δ=0.8: 5.431, 5.480, "
                    "5.505 at dx=1, 0.5, 0.25 → 5.53, +0.7 % above the BVP 5.492; "
                    "+1.1…1.4 % at δ ≤ 0.7); notes/shallow-chute.md"
                )
        out.append(rec)
        if int(p["alpha0_check"]):
            iv = r["h_infinite_viscosity"]
            a = float(p["alpha"])
            bvp_here = (
                f"the exact existence limit of the continuum model at this α (BVP) "
                f"is {ref:.4g}, {100 * (ref / iv - 1):.1f} % above Eq. int6"
                if math.isfinite(ref)
                else ""
            )
            out.append(
                check(
                    f"h_finite_alpha_vs_alpha0[delta={d:g}]",
                    h_fin[k],
                    iv,
                    h_tot[k],
                    source="theory.chute.transition_thickness (Eq. int6, α → 0)",
                    reason="" if r["status"] == "bracketed" else why,
                    explanation=(
                        f"α={a:g} is not α → 0: the runs' line is {h_fin[k]:.4g}, "
                        f"{100 * (h_fin[k] / iv - 1):.1f} % above Eq. int6 ({iv:.4g}); "
                        f"{bvp_here}{'; ' if bvp_here else ''}the line approaches α → 0 as √α "
                        f"(App. C: the velocity gap is O(√α)): at δ=1, β=3.15 the runs give "
                        f"h − h_hd = 0.18, 0.29, 0.61 at α = 0.0025, 0.00625, 0.025 (≈ 3.6–3.8 √α; "
                        f"their √α extrapolation 3.396 ± 0.034 is Eq. hd, 3.3997), while "
                        f"resolution (dx 0.5 → 0.25: +0.3 %), run length (t_end 400 → 600, or "
                        f"until decided: ≤ 0.1 %) and trigger (bump vs front: 1.8 %) move it by "
                        f"≤ 2 %; notes/shallow-chute.md"
                    ),
                )
            )
    return out
