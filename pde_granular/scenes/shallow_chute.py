"""Scenes of 1D avalanches and uphill fronts on the shallow chute (Sec. III B–C): the
A–h system of Eqs. (A1), (conser), and the runs every chute scene shares.

avalanche-1d          1D evolution of a localized perturbation: downhill or uphill
                      avalanche, front speeds                           Fig. 7
velocity-gap          uphill front speed vs δ and its cutoff V0 (the travelling-wave
                      fold, beside the threshold of long runs at three resolutions) Fig. 9
work-precision-chute  front speed error against the travelling-wave BVP vs wall time,
                      for each scheme and dx

The other chute scenes: chute_flux (chute-flux, Fig. aval_fl), chute_avalanches_2d
(avalanche-2d, opening-angle; Figs. 4, 5), chute_transition (transition-line, Figs. stab,
8). Every chute scene takes ``--set scheme=first-order|second-order`` (default: the
model's DEFAULT_SCHEME). The measurement science (fronts, the fate of a front, the fold
threshold, Richardson bounds, opening angle, avalanche kind) is in pde_granular.analysis.
"""

from __future__ import annotations

import inspect
import math
import time

import numpy as np
import pde

from ..analysis import attach_checks, check, richardson_error
from ..analysis.fronts import (
    FOLD_SAMPLE,
    FOLD_WINDOW,
    RICHARDSON_SAFETY,
    FrontFate,
    before_exit,
    fold_richardson,
    fold_threshold,
    rear_edge_position,
    refined,
    scheme_order,
)
from ..analysis.retry import retry_halving_dt
from ..errors import ParameterError, SimulationBlowUp, check_range
from ..parallel import parallel_map
from ..pdes import shallow_chute as chute_model
from ..pdes.shallow_chute import ShallowChutePDE
from ..runner import run_info, simulate
from ..theory.chute import (
    uphill_front_amplitude,
    velocity_gap_small_alpha,
)
from ..theory.travelling_front import (
    uphill_front,
    uphill_front_existence_limit,
)
from ..trackers import FrontTracker, RearEdgeTracker
from ..trackers.front import fit_speed
from .registry import CoveragePoint, Limit, scene

#: the model's default scheme (ShallowChutePDE(scheme=...)); every chute scene takes
#: `--set scheme=first-order|second-order`
DEFAULT_SCHEME = getattr(chute_model, "DEFAULT_SCHEME", "first-order")
SCHEMES = ("first-order", "second-order")
#: the scheme of the threshold scenes (velocity-gap, transition-line, transition-line-fig8):
#: their thresholds are bisected with runs decided by the front's fate, and the decision
#: time diverges at the existence limit of the uphill front. With the second-order scheme
#: the threshold sits at that limit to ~1e-3, so runs at the bracket are not decided by
#: t_end (transition-line, δ = 1, paper settings: "not decided by t_end = 4000") and the
#: three-level Richardson estimate of the threshold is 55× its true error (velocity-gap:
#: 1.6e-3 against 2.9e-5) — not the ≤ 10× the coverage test asks. Their error estimates
#: were measured and covered with the first-order scheme (slow coverage points), so they
#: keep it by default; `--set scheme=second-order` runs the other (notes/shallow-chute.md).
THRESHOLD_SCHEME = "first-order"


def _model_takes_scheme() -> bool:
    return "scheme" in inspect.signature(ShallowChutePDE.__init__).parameters


def _check_scheme(scheme) -> str:
    """The scene parameter `scheme`: one of SCHEMES, and one the model offers."""
    scheme = DEFAULT_SCHEME if scheme is None else str(scheme)
    if scheme not in SCHEMES:
        raise ParameterError(f"scheme must be one of {', '.join(SCHEMES)}, got {scheme!r}")
    if scheme != "first-order" and not _model_takes_scheme():
        raise ParameterError(
            f"scheme={scheme!r}: this ShallowChutePDE offers only the first-order scheme"
        )
    return scheme


def chute_pde(*, scheme=None, **kw) -> ShallowChutePDE:
    """ShallowChutePDE(**kw) with the scene's `scheme` (passed only when the model takes
    it; before it does, only 'first-order' is accepted)."""
    scheme = _check_scheme(scheme)
    if _model_takes_scheme():
        kw["scheme"] = scheme
    return ShallowChutePDE(**kw)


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


def _reset_trackers(trackers):
    """Forget what the trackers of a failed run recorded: ``reset()`` of the package's
    trackers, the public lists of py-pde's DataTracker."""
    for tr in trackers:
        if hasattr(tr, "reset"):
            tr.reset()
        elif isinstance(tr, pde.trackers.DataTracker):
            tr.times.clear()
            tr.data.clear()


def _simulate_retry(eq, state, t_end, *, dt, retries=3, **kw):
    """`simulate`, retried with dt/2 (analysis.retry, up to `retries` times) when the run
    stops with an advective CFL violation or a NaN. Returns (final, info, dt_used)."""
    trackers = kw.get("trackers", ())
    (final, info), dt = retry_halving_dt(
        lambda d: simulate(eq, state, t_end, dt=d, **kw),
        dt,
        retries=retries,
        on_retry=lambda: _reset_trackers(trackers),
    )
    return final, info, dt


# The first-order A–h runs converge at first order in dx (donor-cell upwind fluxes).
# Measured against the exact travelling front (SciPy BVP): uphill front speed errors
# 3.4e-2, 2.1e-2, 1.1e-2, 6.1e-3 at dx = 2, 1, 0.5, 0.25. So a run at dx/2 differs from
# the run at dx by about *half* the latter's error: the error estimate of a value computed
# at dx from the same computation at dx/2 is 2·|Δ| (Richardson, order 1). Estimates from
# two resolutions keep this order for either scheme (for a second-order scheme it is the
# larger, i.e. safer, estimate); from three, the order is measured (analysis.fronts.refined)
UPWIND_ORDER = 1
# the order of the fold of the uphill fronts in dx (velocity-gap's threshold in δ: 0.94,
# 0.98, 0.99, 1.0; transition-line's in h: 1.0, 1.0 (stab, bump), 1.0, 1.0 (Fig. 8,
# front)): a conservative value for Richardson estimates from two resolutions
FRONT_FOLD_ORDER = 0.9


# --- 1D avalanche from a localized perturbation ---------------------------------------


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
    scheme=None,
):
    """Run the 1D A–h system from a static layer with a bump of A at x0; measure fronts.

    Returns dict: kind ('uphill' | 'downhill' | 'none'), uphill_front_speed (>0: the rear
    edge of the fluidized region moves uphill), downhill_front_speed, their fit
    uncertainties, snapshots (times, x, h profiles) and the model. A rear edge climbing
    slower than `v_min` (or than 3× its fit uncertainty) counts as not moving (at small α
    the slowest uphill fronts are slower than the default 0.05: lower it there).
    """
    N = int(round(L / dx))
    eq = chute_pde(alpha=alpha, beta=beta, delta0=delta, alpha_bar=alpha_bar, scheme=scheme)
    grid = ShallowChutePDE.make_grid(L=L, N=N)
    state = eq.initial_state(grid, h0=h0, bump_amplitude=bump, bump_position=x0, bump_width=width)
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
    ok_d = before_exit(t, xu, xd, L, margin) & (t > 0.2 * t_end)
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


def stopped_front_run(
    alpha,
    beta,
    h0,
    delta,
    *,
    dx=0.5,
    dt=None,
    L=800.0,
    t_max=20000.0,
    level=0.1,
    bump=1.0,
    width=5.0,
    n_samples=400,
    scheme=None,
):
    """One 1D A–h run from a static layer h0 with a bump of A at x0 = L − 60, followed by
    a RearEdgeTracker (A = level) that ends it when the rear edge reaches the top
    (x < 30), when the fluidized region decays (no crossing left) or when the edge
    retreats by 20 (no uphill front). The speed is a straight-line fit
    (trackers.front.fit_speed) over the last half of the track once the front has left
    the bump (x < x0 − 4 width, t > 10 % of the run). dt defaults to 0.9 × the diffusion
    limit dx²/2.

    Returns dict(kind ('uphill' if the edge still climbs at the end, over the last half
    and the last quarter of its track, and the run was not stopped by a decay or a
    retreat; else 'no-uphill'), speed, speed_error, stop ('top' | 'decayed' | 'retreat'
    | 't_end'), t_stop, n_fit, wall, dx, dt)."""
    dt = 0.45 * dx * dx if dt is None else dt
    N = int(round(L / dx))
    x0 = L - 60.0
    eq = chute_pde(alpha=alpha, beta=beta, delta0=delta, scheme=scheme)
    grid = ShallowChutePDE.make_grid(L=L, N=N)
    state = eq.initial_state(grid, h0=h0, bump_amplitude=bump, bump_position=x0, bump_width=width)
    interval = max(round(t_max / n_samples / dt), 1) * dt
    tr = RearEdgeTracker(level, 30.0, retreat=20.0, decay_fraction=1.0, interrupts=interval)
    w0 = time.perf_counter()
    simulate(eq, state, t_max, dt=dt, trackers=[tr])
    wall = time.perf_counter() - w0
    t, x = tr.series()["times"], tr.series()["positions"]
    ok = np.isfinite(x) & (x < x0 - 4 * width) & (t > 0.1 * t[-1])
    v = err = v_last = math.nan
    if ok.sum() >= 8:
        v, err = fit_speed(t[ok], -x[ok], 0.5)
        v_last = fit_speed(t[ok], -x[ok], 0.25)[0]
    stop = tr.outcome or "t_end"
    uphill = stop in ("top", "t_end") and v > 0 and v_last > 0
    return dict(
        kind="uphill" if uphill else "no-uphill",
        speed=v,
        speed_error=err,
        stop=stop,
        t_stop=float(t[-1]),
        n_fit=int(ok.sum()),
        wall=wall,
        dx=dx,
        dt=dt,
    )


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
    scheme=DEFAULT_SCHEME,
)


def _app_c_check(p):
    """The App. C small-α prediction (Eqs. V4, v5, delta3) at the scene's α, β, h0, or why
    it does not apply (the paper's α=0.05, h0=5.5 is far outside its range, docs/paper-notes.md item 6;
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
        scheme=p.get("scheme", DEFAULT_SCHEME),
    )
    kw.update(over)
    return kw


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
    scheme = _check_scheme(p["scheme"])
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
            dtl = min(p["dt"] * f, 0.9 * dxl * dxl / 2)
            levels.append(
                _fold_run(
                    _fold_kwargs(
                        p, dx=dxl, dt=dtl, t_max=p["speed_t_max"], accel_tol=1e-6, scheme=scheme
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
            refined(speeds, order=scheme_order(scheme))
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
        coarse = _front_run_1d(
            **_front_kwargs(p, dx=2 * p["dx"], dt=min(2 * res["dt"], 0.9 * 2 * p["dx"] ** 2))
        )
        value = res[key]
        # the order measured from 2·dx, dx, dx/2 (analysis.fronts.refined: lowered to what
        # the values allow, capped at the scheme's), then the Richardson error of dx
        rich = refined([coarse[key], res[key], fine[key]], order=scheme_order(scheme))
        order_used = rich["order_used"]
        err = (
            richardson_error(res[key], fine[key], order_used, of="coarse", safety=RICHARDSON_SAFETY)
            if math.isfinite(order_used)
            else math.nan
        )
        of = (
            "downhill_front_speed at dx (Richardson from dx/2 with the order measured from "
            "2·dx, dx, dx/2; no reference: the downhill front accelerates, its speed depends "
            "on the fit window)"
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
        ax.set_xlabel("x / l (downhill)")
        ax.set_ylabel("layer thickness h / l")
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


@scene(
    "work-precision-chute",
    "uphill front speed error against the travelling-wave BVP vs wall time, per scheme and dx",
    defaults=dict(
        delta=1.07,
        h0=5.5,
        alpha=0.05,
        beta=0.25,
        dxs=[2.0, 1.0, 0.5, 0.25],
        schemes=list(SCHEMES),
        dt_per_dx=0.02,
        window=300.0,
        t_end=3000.0,
        accel_tol=1e-6,
        scheme=DEFAULT_SCHEME,
    ),
    quick=dict(dxs=[2.0, 1.0, 0.5]),
    limits=dict(
        delta=Limit(0.5, 2.0, low_inclusive=False, high_inclusive=False),
        h0=Limit(0.0, 100.0, low_inclusive=False),
        alpha=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0),
        dxs=Limit(0.05, 4.0),
        dt_per_dx=Limit(0.0, 0.5, low_inclusive=False, why="dt = dt_per_dx·dx, ≤ 0.9 dx²/2"),
        window=Limit(100.0, 1e5),
        t_end=Limit(4 * FOLD_WINDOW, 1e6),
        accel_tol=Limit(0.0, 1e-3, low_inclusive=False),
    ),
    figure="(work–precision)",
    caption="Error of the uphill front speed (Fig. 7b set-up: δ=1.07, h0=5.5, α=0.05, "
    "β=0.25) against the travelling-wave BVP, vs the wall time of the run, for each "
    "scheme of ShallowChutePDE and grid spacing dx (dt ∝ dx).",
)
def work_precision_chute(p, ctx):
    """Each point one moving-window run of the uphill front (`_fold_run`, until its speed
    has converged to accel_tol) with the fused Euler step at dx (dt = dt_per_dx·dx, capped
    at 0.9 dx²/2): its speed against the exact travelling front of the same equations
    (theory.travelling_front.uphill_front, SciPy BVP, accurate to BVP_SPEED_ERROR), and
    the wall time of the run (compilation excluded: a first run per scheme warms the
    cache). `scheme` is unused here (all of `schemes` are run) but accepted as in every
    chute scene. Also: the measured order of each scheme between its two finest dx."""
    _check_scheme(p["scheme"])
    schemes = [_check_scheme(sc) for sc in p["schemes"]]
    dxs = sorted((float(d) for d in p["dxs"]), reverse=True)
    f = uphill_front(p["alpha"], p["beta"], p["delta"], p["h0"])
    if f is None:
        raise ParameterError(
            f"work-precision-chute: no travelling uphill front at delta={p['delta']:g}, "
            f"h0={p['h0']:g} (the reference is missing)"
        )
    ref = "uphill front speed of the travelling-wave BVP (theory.travelling_front.uphill_front)"

    def kw(dx, scheme, t_max):
        dt = min(p["dt_per_dx"] * dx, 0.9 * dx * dx / 2)
        return _fold_kwargs(p, dx=dx, dt=dt, t_max=t_max, scheme=scheme)

    rows, orders = [], {}
    for scheme in schemes:
        _fold_run(kw(dxs[0], scheme, 4 * FOLD_WINDOW))  # compile (cached on disk) first
        errs = []
        for dx in dxs:
            t0 = time.perf_counter()
            r = _fold_run(kw(dx, scheme, p["t_end"]))
            wall = time.perf_counter() - t0
            err = abs(r["speed"] - f.V) if r["outcome"] == "converged" else math.nan
            errs.append(err)
            rows.append(
                {
                    "scheme": scheme,
                    "solver": "chute-fused-euler",
                    "resolution": dx,
                    "wall_s": wall,
                    "error": err,
                    "reference": ref,
                    "dt": r["dt"],
                    "outcome": r["outcome"],
                }
            )
        e1, e2 = errs[-2:] if len(errs) >= 2 else (math.nan, math.nan)
        orders[scheme] = (
            math.log(e1 / e2) / math.log(dxs[-2] / dxs[-1])
            if len(dxs) >= 2 and e1 > 0 and e2 > 0
            else math.nan
        )

    def draw(fig, ax):
        for scheme in schemes:
            sel = [r for r in rows if r["scheme"] == scheme]
            ax.loglog([r["wall_s"] for r in sel], [r["error"] for r in sel], "o-", label=scheme)
            for r in sel:
                ax.annotate(f"dx={r['resolution']:g}", (r["wall_s"], r["error"]), fontsize=7)
        ax.set_xlabel("wall time of the run (s)")
        ax.set_ylabel("|V − V_BVP|  (l/τ)")
        ax.set_title(f"uphill front speed, δ={p['delta']:g}, h0={p['h0']:g}")
        ax.legend(fontsize=8)

    ctx.save_figure("work_precision_chute.png", draw, figsize=(5.5, 4))
    return {
        "work_precision": rows,
        "speed_travelling_wave": f.V,
        "measured_order": orders,
        "error_estimate": BVP_SPEED_ERROR,
        "error_estimate_of": "the reference speed (BVP); the errors are measured against it",
    }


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
    scheme=THRESHOLD_SCHEME,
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
    scheme = _check_scheme(p["scheme"])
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
        return _fold_kwargs(p, delta=d, dx=level_dx, dt=level_dt, scheme=scheme)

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
            r = fold_threshold(lambda d: _fold_run(kw(d, dxl, dtl)), lo, hi, p["delta_tol"])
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
        sim = fold_richardson(levels, p["accel_tol"], order=scheme_order(scheme))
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
        ax.plot(deltas, speeds, "o", label=f"1D A–h runs, dx={p['dx']:g} (converged speed)")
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
        ax.set_ylabel("uphill front speed V  (l/τ)")
        ax.set_title(f"h0={p['h0']:g}, α={p['alpha']:g}, β={p['beta']:g}")

    ctx.save_figure("velocity_gap.png", draw, figsize=(5, 4))
    return res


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


def _fold_kwargs(p, **over):
    """The arguments of `_fold_run` from a scene's parameters (delta, h0, alpha, beta,
    alpha_bar, window, bump, bump_width, level, accel_tol, scheme; t_max = t_end; the
    bump 1 of width 5 and level 0.1 where the scene has none), updated by `over`."""
    kw = dict(
        delta=p.get("delta"),
        h0=p["h0"],
        alpha=p["alpha"],
        beta=p["beta"],
        alpha_bar=p.get("alpha_bar", 0.0),
        window=p["window"],
        bump=p.get("bump", 1.0),
        width=p.get("bump_width", 5.0),
        level=p.get("level", 0.1),
        t_max=p.get("t_end"),
        accel_tol=p.get("accel_tol", 1e-6),
        scheme=p.get("scheme"),
    )
    kw.update(over)
    return kw


def _fold_run(kw, retries=3):
    """`_fold_run_once`, retried with dt/2 (analysis.retry, up to `retries` times) when a
    step breaks the advective CFL condition (a thick pile behind a fast front)."""
    out, _ = retry_halving_dt(
        lambda dt: _fold_run_once(dict(kw, dt=dt)), kw["dt"], retries=retries, retry_on=("CFL",)
    )
    return out


def _fold_run_once(kw):
    """One long 1D run of a bump-triggered avalanche in a window moving with its rear edge
    (module level, for Dask).

    kw: delta, h0, alpha, beta, alpha_bar, dx, dt, window (chute length), bump, width,
    level, t_max, accel_tol, scheme, optionally trigger ('bump', default, or 'front', as
    in `_rear_edge_run`) and front_width. The trigger sits max(100, 3·width) above the
    outflow end; whenever the rear edge is less than a third of the window from the top
    the state is shifted downhill by a third of the window (the top refilled with the
    static layer h0, A = 0; what is cut off at the bottom is the uniform flowing layer
    behind the front, which leaves through the free outflow anyway: the speed is the one
    of a 1000-long chute to 1e-12).

    The rear edge (analysis.fronts.rear_edge_position) is sampled every FOLD_SAMPLE. The
    run stops when the front is decided (analysis.fronts.FrontFate: converged,
    collapsed, ghost; t_max otherwise). Returns FrontFate's result (kind: 'uphill' |
    'not-uphill' | 'undetermined', outcome, speed, acceleration, vertex_speed,
    vertex_acceleration, history) with t_stop, dt, dx, delta."""
    L, dx = float(kw["window"]), float(kw["dx"])
    N = int(round(L / dx))
    eq = chute_pde(
        alpha=kw["alpha"],
        beta=kw["beta"],
        delta0=kw["delta"],
        alpha_bar=kw.get("alpha_bar", 0.0),
        threads=1,
        scheme=kw.get("scheme"),
    )
    grid = ShallowChutePDE.make_grid(L=L, N=N)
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
            h0=h0,
            front_amplitude=amp,
            front_position=x_trigger,
            front_width=kw.get("front_width", FRONT_TRIGGER_WIDTH),
        )
    else:
        state = eq.initial_state(
            grid,
            h0=h0,
            bump_amplitude=kw["bump"],
            bump_position=x_trigger,
            bump_width=kw["width"],
        )
    dt = _safe_dt(kw["dt"], grid.discretization[0], 1)
    advance = eq.make_fused_euler_steps(state, dt)
    n = max(1, int(round(FOLD_SAMPLE / dt)))
    ts = n * dt
    fate = FrontFate(
        rear_edge_position(state.data[0], x, level),
        samples_per_window=int(round(FOLD_WINDOW / ts)),
        accel_tol=float(kw["accel_tol"]),
        level=level,
    )
    t_max = float(kw["t_max"])
    shift = int(round(L / 3 / dx))
    offset, t = 0.0, 0.0
    while t < t_max - 1e-9:
        advance(state.data, n)
        t += ts
        bad = eq.check_state(state, dt)  # with the advective CFL condition
        if bad:
            raise SimulationBlowUp(f"fold run at delta={kw['delta']:g}: {bad}", t=t)
        A = state.data[0]
        xr = rear_edge_position(A, x, level)
        if fate.add(t, xr + offset, float(A.max())) is not None:
            break
        if xr < L / 3:
            state.data[:, shift:] = state.data[:, :-shift].copy()
            state.data[0, :shift] = 0.0
            state.data[1, :shift] = h0
            offset -= shift * dx
    return dict(fate.result(), t_stop=float(t), dt=dt, dx=dx, delta=float(kw["delta"]))


FRONT_TRIGGER_WIDTH = 5.0  # width of the tanh step of trigger='front' (its check: 4×)
