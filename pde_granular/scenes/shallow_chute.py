"""Scenes of the shallow chute (Sec. III B–D): the A–h system of Eqs. (A1), (conser).

chute-flux       1D chute fed by a fixed influx J: steady flow or periodic avalanches,
                 with sweep=1 the hysteresis in J and T0(J)             Fig. aval_fl
avalanche-1d     1D evolution of a localized perturbation: downhill or uphill avalanche,
                 front speeds                                           Fig. 7
velocity-gap     uphill front speed vs δ and its cutoff V0              Fig. 9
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

from ..closures import growth_rate  # noqa: E402
from ..errors import ParameterError, SimulationBlowUp, check_positive, check_range  # noqa: E402
from ..runner import initial_state_or, run_info, simulate  # noqa: E402
from ..shallow_chute import ShallowChutePDE  # noqa: E402
from ..sweep import parallel_map  # noqa: E402
from ..theory.chute import (HD_DELTA_MIN, transition_thickness,  # noqa: E402
                             uphill_front_amplitude, velocity_gap_small_alpha)
from ..theory.travelling_front import (uphill_front, uphill_front_existence_limit,  # noqa: E402
                                       uphill_front_existence_line)
from .registry import scene  # noqa: E402

PRESETS_2D = {
    # dt at the paper's grid (dx = 1/3); the uphill avalanche piles up h ≈ 26 at its front,
    # which needs half the step for the advective CFL condition
    "triangular": dict(alpha=0.15, beta=0.25, delta=1.2, h0=3.0, t_end=250.0, dt=0.025,
                       snapshots=(50.0, 200.0, 250.0)),  # Fig. 4, point A of Fig. stab
    "uphill": dict(alpha=0.05, beta=0.25, delta=1.07, h0=5.5, t_end=180.0, dt=0.0125,
                   snapshots=(40.0, 100.0, 180.0)),  # Fig. 5, point B of Fig. stab
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path, dpi=120):
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    _plt().close(fig)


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
# 6.1e-3 at dx = 2, 1, 0.5, 0.25 (scripts/work_precision_chute.py). So a run at dx/2
# differs from the run at dx by about *half* the latter's error: the error estimate of a
# value computed at dx from the same computation at dx/2 is 2·|Δ| (Richardson, order 1).
UPWIND_ORDER = 1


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
        if xd[i] >= L - margin or (i > 0 and np.isfinite(xd[i - 1]) and xd[i] < xd[i - 1] - 2.0
                                   and xd[i - 1] > L - 4 * margin):
            stop = i
            break
    ok[stop:] = False
    return ok


def _front_run_1d(*, delta, h0, alpha, beta, alpha_bar, L, dx, dt, t_end, x0, bump, width,
                  level, storage=None, info=None, quiet=True, n_snap=0, v_min=0.05):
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
        snaps = pde.trackers.DataTracker(lambda s: s[1].data.copy(),
                                         interrupts=list(np.linspace(0, t_end, n_snap + 1)[1:]))
        trackers.append(snaps)
    _, _, dt = _simulate_retry(eq, state, t_end, dt=dt, trackers=trackers, storage=storage,
                               info=info, quiet=quiet)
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
    out = dict(kind=kind, uphill_front_speed=vu, uphill_front_speed_error=eu,
               downhill_front_speed=vd, downhill_front_speed_error=ed, dt=dt, dx=grid.discretization[0])
    if snaps is not None:
        out["snapshots"] = (list(snaps.times), grid.axes_coords[0], list(snaps.data))
    return out


_FRONT_DEFAULTS = dict(h0=5.5, alpha=0.05, beta=0.25, alpha_bar=0.0, L=800.0, dx=0.5, dt=0.01,
                       t_end=200.0, x0=300.0, bump=1.0, bump_width=5.0, level=0.1, v_min=0.05)


def _app_c_check(p):
    """The App. C small-α prediction (Eqs. V4, v5, delta3) at the scene's α, β, h0, or why
    it does not apply (the paper's α=0.05, h0=5.5 is far outside its range, NOTES 6;
    scripts/velocity_gap_small_alpha.py compares it with simulations where it applies)."""
    try:
        c = velocity_gap_small_alpha(p["alpha"], p["beta"], p["h0"])
    except ParameterError as err:
        return {"applicable": False, "reason": str(err)}
    return {"applicable": True, "V0": c["V0"], "delta_threshold": c["delta_threshold"],
            "validity_parameter": c["validity_parameter"]}


def _front_point(kw):
    """One 1D front run (module level, so that Dask workers can run it)."""
    return _front_run_1d(**kw)


def _front_kwargs(p, **over):
    kw = dict(delta=p.get("delta"), h0=p.get("h0"), alpha=p["alpha"], beta=p["beta"],
              alpha_bar=p["alpha_bar"], L=p["L"], dx=p["dx"], dt=p["dt"], t_end=p["t_end"],
              x0=p["x0"], bump=p["bump"], width=p["bump_width"], level=p["level"],
              v_min=p.get("v_min", 0.05))
    kw.update(over)
    return kw


@scene("avalanche-1d", "1D avalanche from a localized perturbation: downhill or uphill, front speeds",
       defaults=dict(delta=1.07, **_FRONT_DEFAULTS),
       quick=dict(L=600.0, dx=1.0, dt=0.02, t_end=150.0),
       figure="Fig. 7",
       caption="1D evolution of a localized perturbation in a long shallow chute for two values "
               "of δ, (a) δ=1.02; (b) δ=1.07. Height profiles at 10 consecutive moments of time "
               "for h0=5.5, α=0.05, β=0.25. Secondary avalanches are seen on panel (a).",
       paper="δ=1.02: downhill avalanche (growing in height as it goes); δ=1.07: the fluidized "
             "region also grows uphill; the uphill front is a travelling wave with V > V0 ≈ 0.35.")
def avalanche_1d(p, ctx):
    check_range("delta", p["delta"], 0.0, 3.0)
    check_positive("h0", p["h0"])
    res = _front_run_1d(**_front_kwargs(p), storage=ctx.out,
                        info=run_info(ctx.scene_name, p), quiet=ctx.quiet, n_snap=10)
    # error estimate: the same run at dx/2 (dt/4 keeps dt/dx² fixed)
    fine = _front_run_1d(**_front_kwargs(p, dx=p["dx"] / 2, dt=res["dt"] / 4))
    key = "uphill_front_speed" if res["kind"] == "uphill" else "downhill_front_speed"
    err = _error_from_finer(res[key], fine[key])
    tw = math.nan  # the exact speed of the travelling uphill front into h0 (BVP)
    if res["kind"] == "uphill" and p["alpha_bar"] == 0:
        f = uphill_front(p["alpha"], p["beta"], p["delta"], p["h0"])
        tw = f.V if f is not None else math.nan
    path = ctx.figure_path("avalanche_1d.png")
    if path is not None:
        plt = _plt()
        times, x, hs = res["snapshots"]
        fig, ax = plt.subplots(figsize=(7, 4))
        for k, (t, h) in enumerate(zip(times, hs)):
            ax.plot(x, h + 0.0 * k, lw=1, color=plt.cm.viridis(k / max(len(hs) - 1, 1)),
                    label=f"t={t:.0f}" if k in (0, len(hs) - 1) else None)
        ax.set_xlabel("x (downhill)")
        ax.set_ylabel("h")
        ax.set_title(f"δ={p['delta']:g}, h0={p['h0']:g}, α={p['alpha']:g}, β={p['beta']:g}: "
                     f"{res['kind']} avalanche")
        ax.legend()
        _save(fig, path, 120)
    return {"kind": res["kind"], "uphill_front_speed": res["uphill_front_speed"],
            "downhill_front_speed": res["downhill_front_speed"],
            "uphill_front_speed_fit_error": res["uphill_front_speed_error"],
            "error_estimate": err,
            "error_estimate_of": key + " (2×|Δ| to the run at dx/2, dt/4: first order)",
            "uphill_front_speed_travelling_wave": tw,
            "error_vs_travelling_wave": abs(res["uphill_front_speed"] - tw),
            "dx": res["dx"], "dt": res["dt"]}


@scene("velocity-gap", "uphill front speed vs δ at h0=5.5, α=0.05, β=0.25; cutoff V0",
       defaults=dict(deltas=[1.03, 1.04, 1.05, 1.06, 1.07, 1.08, 1.1, 1.12, 1.15], bisect=4,
                     workers=0, scheduler="",
                     **{**_FRONT_DEFAULTS, "L": 1000.0, "x0": 750.0, "t_end": 400.0}),
       quick=dict(deltas=[1.04, 1.06, 1.08, 1.1], bisect=2, dx=1.0, dt=0.02, t_end=300.0,
                  L=800.0, x0=600.0),
       figure="Fig. 9",
       caption="The velocity of uphill front vs δ for h0=5.5, α=0.05, β=0.25. The cutoff value "
               "of velocity V0 ≈ 0.35.",
       paper="V0 ≈ 0.35 (the uphill front speed stays finite at the transition: a velocity gap)")
def velocity_gap(p, ctx):
    deltas = sorted(float(d) for d in p["deltas"])
    if len(deltas) < 2:
        raise ParameterError("deltas needs at least two values")
    runs = {}

    def run(d, **over):
        r = _front_run_1d(**_front_kwargs(p, delta=d, **over))
        return r

    # the first scan over δ is a set of independent runs: on Dask (parallel_map)
    scan = parallel_map(_front_point, [_front_kwargs(p, delta=d) for d in deltas],
                        workers=p["workers"], scheduler=p["scheduler"])
    runs.update(zip(deltas, scan))
    up = [d for d in deltas if runs[d]["kind"] == "uphill"]
    down = [d for d in deltas if runs[d]["kind"] != "uphill" and (not up or d < up[0])]
    V0 = d_thr = d_err = math.nan
    err = math.nan
    if up and down:
        lo, hi = max(down), min(up)
        for _ in range(int(p["bisect"])):
            mid = 0.5 * (lo + hi)
            runs[mid] = run(mid)
            if runs[mid]["kind"] == "uphill":
                hi = mid
            else:
                lo = mid
        d_thr, d_err = 0.5 * (lo + hi), 0.5 * (hi - lo)
        V0 = runs[hi]["uphill_front_speed"]
        # error estimate: the same threshold search at dx/2, dt/4 (bracket widened until
        # it brackets the fine-grid threshold)
        fine = dict(dx=p["dx"] / 2, dt=runs[hi]["dt"] / 4)
        flo, fhi = lo - 2 * d_err, hi + 2 * d_err
        for _ in range(4):
            if run(flo, **fine)["kind"] == "uphill":
                flo -= 4 * d_err
            elif run(fhi, **fine)["kind"] != "uphill":
                fhi += 4 * d_err
            else:
                break
        rf = None
        for _ in range(int(p["bisect"]) + 1):
            mid = 0.5 * (flo + fhi)
            r = run(mid, **fine)
            if r["kind"] == "uphill":
                fhi, rf = mid, r
            else:
                flo = mid
        if rf is None:
            rf = run(fhi, **fine)
        err = (_error_from_finer(V0, rf["uphill_front_speed"])
               + _error_from_finer(d_thr, 0.5 * (flo + fhi)))
    ds = sorted(runs)
    speeds = [runs[d]["uphill_front_speed"] if runs[d]["kind"] == "uphill" else math.nan for d in ds]
    tw, branch = _travelling_wave_check(p)
    path = ctx.figure_path("velocity_gap.png")
    if path is not None:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.plot(ds, speeds, "o-", label="1D A–h runs")
        if branch is not None:
            ax.plot(branch[1], branch[0], "-", lw=0.8, color="C2",
                    label=f"travelling-wave BVP: V0={tw['V0']:.3f}")
        if np.isfinite(V0):
            ax.axhline(V0, ls=":", color="k", label=f"V0={V0:.3f}")
            ax.axvline(d_thr, ls="--", color="gray", label=f"δ_thr={d_thr:.4f}")
        ax.legend(fontsize=8)
        ax.set_xlabel("δ")
        ax.set_ylabel("uphill front speed V")
        ax.set_title(f"h0={p['h0']:g}, α={p['alpha']:g}, β={p['beta']:g}")
        _save(fig, path, 120)
    return {"delta": ds, "front_speed": speeds, "V0": V0, "delta_threshold": d_thr,
            "delta_threshold_error": d_err, "app_c_check": _app_c_check(p),
            "travelling_wave": tw,
            "error_estimate": err,
            "error_estimate_of": "2(|ΔV0| + |Δδ_threshold|) between the search at dx and at "
                                 "dx/2, dt/4 (first order)"}


def _travelling_wave_check(p):
    """The exact cutoff of the continuum model at the scene's α, β, h0: the fold (V0,
    δ_threshold) of the branch of travelling uphill fronts (SciPy BVP,
    pde_granular.theory.travelling_front), independent of the time stepper. Returns (dict,
    branch (V, δ0) or None); the dict says why it is missing if it is (ᾱ ≠ 0: the BVP has
    no convective term; or no fold found)."""
    if p["alpha_bar"] != 0:
        return {"available": False, "reason": "alpha_bar != 0 (the BVP has no ᾱ term)"}, None
    t0 = time.perf_counter()
    try:
        r = uphill_front_existence_limit(p["alpha"], p["beta"], h0=p["h0"])
    except ParameterError as err:
        return {"available": False, "reason": str(err)}, None
    return ({"available": True, "V0": r["V0"], "delta_threshold": r["value"],
             "delta_threshold_error": r["value_error"],
             "wall_time_s": time.perf_counter() - t0}, r["branch"])


# --- chute fed with a fixed flux -------------------------------------------------------

def _flux_eq(p, J):
    return ShallowChutePDE(alpha=p["alpha"], beta=p["beta"], delta0=p["delta"], influx=J,
                           source=p["source"])


def _flux_run(p, J, state, t0, t1, dt, *, storage=None, info=None, quiet=True):
    eq = _flux_eq(p, J)
    tr = AvalancheTracker(eq.outflux, threshold=0.1 * J if J > 0 else 1e-3,
                          off_threshold=0.05 * J if J > 0 else 5e-4, mass=eq.mass,
                          interrupts=p["sample_interval"])
    state, _ = simulate(eq, state, t1, t_start=t0, dt=dt, trackers=[tr], storage=storage,
                        info=info, quiet=quiet)
    return state, tr, eq


def _balance(p, J, state, t0, dt, n_steps=200):
    """Exact discrete mass balance over `n_steps` Euler steps sampled at every step:
    |M_end − M_start − dt Σ_k (J − F_out,k)| / M_start (round-off for a conservative
    scheme)."""
    eq = _flux_eq(p, J)
    fl = []
    tr = pde.trackers.CallbackTracker(lambda s, t: fl.append(eq.outflux(s)),
                                      interrupts=ConstantInterrupts(dt))
    m0 = eq.mass(state)
    Ly = 1.0
    final = eq.solve(state, t_range=(t0, t0 + n_steps * dt), dt=dt, solver="euler",
                     backend="numba", tracker=[tr])
    fl = np.asarray(fl[:n_steps])
    m1 = eq.mass(final)
    return abs(m1 - m0 - dt * Ly * np.sum(J - fl)) / m0, len(fl)


@scene("chute-flux", "1D chute with fixed influx J: steady flow or periodic avalanches (sweep=1: hysteresis, T0(J))",
       defaults=dict(J=0.4, alpha=0.025, beta=3.15, delta=1.0, L=500.0, N=1000, h0=3.0, dt=0.05,
                     t_end=3000.0, source=1e-6, sample_interval=0.5, sweep=False,
                     J_min=0.1, J_max=0.7, n_J=7, t_per_J=2500.0,
                     T0_law_J=[0.1, 0.05, 0.03], T0_law_intervals=3, T0_law_t_max=60000.0,
                     workers=0, scheduler=""),
       quick=dict(t_end=1200.0, N=500, dt=0.1, n_J=4, t_per_J=1200.0, J_min=0.2,
                  T0_law_J=[0.1, 0.05]),
       figure="Fig. aval_fl",
       caption="Space-time surfaces showing the 1D evolution of height h in a shallow chute for "
               "two values of the fixed supplied flux J=0.6 (a) and J=0.4 (b); α=0.025, β=3.15, "
               "δ=1, L=500, N=1000, initial A=0, h=3.",
       paper="J=0.6: steady flow (after transients); J=0.4: periodic avalanches; T0 ∝ 1/J as "
             "J→0; abrupt hysteretic transition from avalanches to steady flow as J increases.")
def chute_flux(p, ctx):
    check_positive("J", p["J"], allow_zero=True)
    L, N = p["L"], int(p["N"])
    grid = ShallowChutePDE.make_grid(L, N)
    dx = grid.discretization[0]
    dt = _safe_dt(p["dt"], dx, 1)
    if p["sweep"]:
        return _chute_flux_sweep(p, ctx, grid, dt)
    J = p["J"]
    eq = _flux_eq(p, J)
    state = initial_state_or(ctx, eq.initial_state(grid, p["h0"]))  # continuation sweeps
    t_end = p["t_end"]
    hist = pde.trackers.DataTracker(lambda s: s[1].data.copy(), interrupts=t_end / 300)
    tr = AvalancheTracker(eq.outflux, threshold=0.1 * J, off_threshold=0.05 * J, mass=eq.mass,
                          interrupts=p["sample_interval"])
    m0 = eq.mass(state)
    final, _ = simulate(eq, state, t_end, dt=dt, trackers=[tr, hist], storage=ctx.out,
                        info=run_info(ctx.scene_name, p), quiet=ctx.quiet)
    t_min = t_end / 3
    T0, T0_std = tr.period(t_min)
    regime = tr.regime(t_min)
    n_av = int(tr.onsets(t_min).size)
    # a steady chute passes its influx on: if the mean outflux over the analysed window is
    # far below J the chute is still loading (at J ≲ 0.06 the first avalanche comes only
    # after ~2500, notes/issue-3-T0.md) and "steady" would be wrong
    win = np.asarray(tr.times) >= t_min
    outflux_mean = float(np.mean(np.asarray(tr.values)[win])) if win.any() else math.nan
    # likewise one avalanche in the window is no steady flow, but no period either
    if regime == "steady" and (n_av >= 1 or not outflux_mean >= 0.5 * J):
        regime = "undetermined"  # raise t_end (T0 ∝ J^-2 here: T0(0.05) ≈ 2600)
    # mass balance over the whole run from the sampled outflux (limited by the sampling)
    tt = np.asarray(tr.times)
    out = np.asarray(tr.values)
    sampled = abs(eq.mass(final) - m0 - (J * t_end - np.trapezoid(out, tt))) / m0
    exact, _ = _balance(p, J, final, t_end, dt)
    # error estimate: period at dx/2, dt/4
    # error estimate: the same run at dx/2, dt/4 — the period (avalanches) or the mean
    # final thickness (steady flow)
    pf = dict(p, N=2 * N)
    gf = ShallowChutePDE.make_grid(L, 2 * N)
    final_f, trf, _ = _flux_run(pf, J, _flux_eq(pf, J).initial_state(gf, p["h0"]), 0.0, t_end,
                                dt / 4)
    if regime == "avalanches":
        err, err_of = _error_from_finer(T0, trf.period(t_min)[0]), "avalanche_period"
    else:
        err = _error_from_finer(final[1].average, final_f[1].average)
        err_of = "mean thickness of the steady layer"
    path = ctx.figure_path("chute_flux.png")
    if path is not None:
        plt = _plt()
        H = np.array(hist.data)
        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        ax[0].imshow(H, aspect="auto", origin="lower", cmap="gray",
                     extent=[0, L, hist.times[0], hist.times[-1]])
        ax[0].set_xlabel("x")
        ax[0].set_ylabel("t")
        ax[0].set_title(f"h(x,t), J={J:g}")
        ax[1].plot(tr.times, tr.values, lw=0.8)
        ax[1].set_xlabel("t")
        ax[1].set_ylabel("outflux at x=L")
        ax[1].set_title(f"{regime}, T0={T0:.1f}")
        _save(fig, path, 120)
    # the onsets are resolved to the sampling interval: the period is not known better
    T0_err = max(T0_std, 0.5 * p["sample_interval"]) if np.isfinite(T0_std) else T0_std
    return {"regime": regime, "avalanche_period": T0, "avalanche_period_error": T0_err,
            "n_avalanches": n_av, "outflux_mean": outflux_mean, "mass_balance_error": exact,
            "mass_balance_error_sampled": sampled, "error_estimate": err,
            "error_estimate_of": err_of + " (2×|Δ| to the run at dx/2, dt/4: first order)",
            "mean_thickness": final[1].average}


def _period_law_point(point):
    """T0 at one small J from a fresh chute, run until `n_intervals` avalanche intervals
    after the start-up one are seen (or `t_max`). At small J the first avalanche comes
    after ~T0 and T0 grows fast, so a fixed t_end cannot measure it (notes/issue-3-T0.md).
    Module level, for Dask. Returns (T0, std, intervals used, t reached)."""
    p, J, N, dt = point
    from pde.trackers.base import FinishedSimulation

    grid = ShallowChutePDE.make_grid(p["L"], N)
    eq = _flux_eq(p, J)
    tr = AvalancheTracker(eq.outflux, threshold=0.1 * J, off_threshold=0.05 * J,
                          mass=eq.mass, interrupts=p["sample_interval"])
    need = int(p["T0_law_intervals"]) + 2  # onsets: start-up + first interval + n

    def enough(state, t):
        if tr.onsets().size >= need:
            raise FinishedSimulation("enough avalanches")

    stop = pde.trackers.CallbackTracker(enough, interrupts=50.0)
    final, _ = simulate(eq, eq.initial_state(grid, p["h0"]), p["T0_law_t_max"], dt=dt,
                        trackers=[tr, stop], quiet=True)
    on = tr.onsets()
    iv = np.diff(on)[1:]  # drop the interval that ends the start-up avalanche
    if iv.size == 0:
        return math.nan, math.nan, 0, float(tr.times[-1]) if tr.times else 0.0
    return float(iv.mean()), float(iv.std()), int(iv.size), float(tr.times[-1])


def _period_law(p, N, dt):
    """T0(J) at the small fluxes of `T0_law_J`: the exponent k of T0 ∝ J^−k (least squares
    over all of them; the paper says k = 1), the local exponents between neighbours, and
    T0 at half the resolution (the error estimate). At dx = 0.5 and J = 0.05 the cycle
    alternates between two intervals (notes/issue-3-T0.md §5): hence the fit over all J."""
    Js = [float(J) for J in p["T0_law_J"]]
    pts = [(dict(p), J, N, dt) for J in Js] + [(dict(p), J, N // 2, 2 * dt) for J in Js]
    res = parallel_map(_period_law_point, pts, workers=p["workers"], scheduler=p["scheduler"])
    fine, coarse = res[:len(Js)], res[len(Js):]
    T0 = [r[0] for r in fine]
    expo = [-math.log(T0[i + 1] / T0[i]) / math.log(Js[i + 1] / Js[i])
            for i in range(len(Js) - 1)]
    ok = [i for i, t in enumerate(T0) if np.isfinite(t)]
    slope = (-float(np.polyfit(np.log([Js[i] for i in ok]), np.log([T0[i] for i in ok]), 1)[0])
             if len(ok) >= 2 else math.nan)
    return {"J": Js, "T0": T0, "T0_std": [r[1] for r in fine], "exponent": slope,
            "J_T0": [J * t for J, t in zip(Js, T0)], "n_intervals": [r[2] for r in fine],
            "T0_half_resolution": [r[0] for r in coarse],
            "local_exponents": expo}


def _chute_flux_sweep(p, ctx, grid, dt):
    Js = list(np.linspace(p["J_min"], p["J_max"], int(p["n_J"])))
    seq = [("up", J) for J in Js] + [("down", J) for J in Js[-2::-1]]
    state = _flux_eq(p, Js[0]).initial_state(grid, p["h0"])
    t = 0.0
    T = p["t_per_J"]
    rec = {"up": [], "down": []}
    for direction, J in seq:
        state, tr, _ = _flux_run(p, J, state, t, t + T, dt)
        t_min = t + T / 3
        T0, T0s = tr.period(t_min)
        rec[direction].append((J, tr.regime(t_min), T0, T0s))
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
    path = ctx.figure_path("chute_flux_sweep.png")
    if path is not None and pts:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(5, 4))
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
        _save(fig, path, 120)
    return {"J_onset_up": J_up, "J_onset_down": J_down,
            "J_up": [q[0] for q in up], "regime_up": [q[1] for q in up],
            "T0_up": [q[2] for q in up], "J_down": [q[0] for q in down],
            "regime_down": [q[1] for q in down], "T0_down": [q[2] for q in down],
            "T0_exponent": k, "T0_law": law,
            "T0_exponent_small_J": law["exponent"] if law else math.nan,
            "error_estimate": dJ,
            "error_estimate_of": "J_onset_up/J_onset_down (resolution of the J grid); "
                                 "T0_law: see T0_half_resolution"}


# --- 2D avalanches -----------------------------------------------------------------------

def opening_angle(h, x, y, h0, x_start, x_front, drop=0.02):
    """Opening angle ψ (degrees) of the track where h < (1−drop)·h0: the width W(x) of
    that region (along y) is fitted linearly between 15 % and 75 % of the way from
    x_start to x_front (the rear edge of the active zone), ψ = 2 atan(dW/dx / 2).
    NaN if the track is too short (e.g. uphill avalanches) or fills the periodic width
    (≥ 95 % of Ly in the fitted range)."""
    dy = y[1] - y[0]
    W = (h < (1 - drop) * h0).sum(axis=1) * dy
    a = x_start + 0.15 * (x_front - x_start)
    b = x_start + 0.75 * (x_front - x_start)
    sel = (x >= a) & (x <= b) & (W > 0)
    if sel.sum() < 5:
        return math.nan, math.nan
    if W[sel].max() >= 0.95 * len(y) * dy:  # the track fills the periodic width: no angle
        return math.nan, math.nan
    coef, cov = np.polyfit(x[sel], W[sel], 1, cov=True)
    slope, se = coef[0], math.sqrt(cov[0, 0])
    psi = math.degrees(2 * math.atan(slope / 2))
    return psi, math.degrees(2 * se / (4 + slope**2) * 2)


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


def _run_2d(q, *, Nx, Ny, dt, t_end, snapshots=(), storage=None, info=None, quiet=True,
            threads=1):
    eq = ShallowChutePDE(alpha=q["alpha"], beta=q["beta"], delta0=q["delta"],
                         alpha_bar=q.get("alpha_bar", 0.0), threads=threads,
                         precision=q.get("precision", "double"))
    grid = ShallowChutePDE.make_grid(q["Lx"], Nx, q["Ly"], Ny)
    x0 = q["Lx"] / 4
    state = eq.initial_state(grid, q["h0"], bump_amplitude=q["bump"], bump_width=q["bump_width"],
                             bump_position=(x0, q["Ly"] / 2))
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
    final, _, dt = _simulate_retry(eq, state, t_end, dt=dt, trackers=trackers, storage=storage,
                                   info=info, quiet=quiet)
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
    psi, psi_err = opening_angle(final[1].data, x, y, q["h0"], x0 + 2 * q["bump_width"], xr)
    kind = avalanche_kind(q["h0"], q["delta"], final[0].data, vu, vd, q["level"])
    if kind in ("unstable-layer", "none"):  # no avalanche track: no angle
        psi = psi_err = math.nan
    return dict(kind=kind, opening_angle_deg=psi, opening_angle_fit_error=psi_err,
                uphill_front_speed=vu, downhill_front_speed=vd, wall=wall, dt=dt,
                snaps=snaps, grid=grid, final=final, track=(t, xu, xd))


def _threads(p):
    """The scene's `threads` parameter: 'auto' (ShallowChutePDE's default) or an int."""
    t = p["threads"]
    return t if t == "auto" else int(t)


def _resolve_preset(p):
    if p["preset"] not in PRESETS_2D:
        raise ParameterError(f"unknown preset {p['preset']!r}; allowed: {', '.join(PRESETS_2D)}")
    q = dict(PRESETS_2D[p["preset"]])
    for k in ("alpha", "beta", "delta", "h0", "t_end"):
        if p.get(k) is not None:
            q[k] = float(p[k])
    check_positive("alpha", q["alpha"])
    check_positive("beta", q["beta"], allow_zero=True)
    check_positive("h0", q["h0"])
    q.update(Lx=p["Lx"], Ly=p["Ly"], bump=p["bump"], bump_width=p["bump_width"],
             level=p["level"], alpha_bar=p["alpha_bar"], precision=p["precision"])
    scale = q["t_end"] / PRESETS_2D[p["preset"]]["t_end"]
    q["snapshots"] = tuple(s * scale for s in q["snapshots"])
    return q


@scene("avalanche-2d", "2D avalanche on a 400×200 chute: triangular (Fig. 4) or uphill (Fig. 5)",
       defaults=dict(preset="triangular", alpha=None, beta=None, delta=None, h0=None,
                     t_end=None, alpha_bar=0.0, Lx=400.0, Ly=200.0, Nx=1200, Ny=600, dt=None,
                     bump=1.0, bump_width=5.0, level=0.1, threads="auto", precision="double"),
       quick=dict(Nx=300, Ny=150),
       figure="Figs. 4, 5",
       caption="Fig. 4: grey-coded h of a triangular avalanche at t=50, 200, 250 (α=0.15, β=0.25, "
               "δ=1.2, h0=3, point A of Fig. stab). Fig. 5: uphill avalanche at t=40, 100, 180 "
               "(α=0.05, β=0.25, δ=1.07, h0=5.5, point B); a small secondary avalanche in (c).",
       paper="triangular: the avalanche propagates only downhill and leaves a triangular track "
             "of opening angle ψ where h < h0, with h > h0 at its front; uphill: the avalanche "
             "also propagates uphill, the whole zone is in motion, secondary avalanches.")
def avalanche_2d(p, ctx):
    q = _resolve_preset(p)
    Nx, Ny = int(p["Nx"]), int(p["Ny"])
    # dt: given, or the preset's paper-grid step scaled with dx (CFL-limited)
    dt = p["dt"] if p["dt"] is not None else q["dt"] * (q["Lx"] / Nx) / (400.0 / 1200)
    res = _run_2d(q, Nx=Nx, Ny=Ny, dt=dt, t_end=q["t_end"], snapshots=q["snapshots"],
                  storage=ctx.out, info=run_info(ctx.scene_name, p), quiet=ctx.quiet,
                  threads=_threads(p))
    coarse = _run_2d(q, Nx=Nx // 2, Ny=Ny // 2, dt=2 * res["dt"], t_end=q["t_end"],
                     threads=_threads(p))
    key = "opening_angle_deg" if res["kind"] == "triangular" else "uphill_front_speed"
    err = abs(res[key] - coarse[key])
    path = ctx.figure_path(f"avalanche_2d_{p['preset']}.png")
    if path is not None and res["snaps"] is not None:
        plt = _plt()
        snaps = res["snaps"]
        n = len(snaps.data)
        fig, axs = plt.subplots(n, 1, figsize=(6, 3 * n), squeeze=False)
        lo = min(float(d[1].min()) for d in snaps.data)
        hi = max(float(d[1].max()) for d in snaps.data)
        for ax, t, d in zip(axs[:, 0], snaps.times, snaps.data):  # one grey scale for all
            ax.imshow(d[1].T, origin="lower", cmap="gray", extent=[0, q["Lx"], 0, q["Ly"]],
                      vmin=lo, vmax=hi)
            ax.set_title(f"h at t={t:g}")
        fig.suptitle(f"{res['kind']} avalanche: α={q['alpha']:g}, β={q['beta']:g}, "
                     f"δ={q['delta']:g}, h0={q['h0']:g}")
        _save(fig, path, 110)
    return {"kind": res["kind"], "opening_angle_deg": res["opening_angle_deg"],
            "uphill_front_speed": res["uphill_front_speed"],
            "downhill_front_speed": res["downhill_front_speed"], "error_estimate": err,
            "error_estimate_of": key + " (difference to the run at half resolution)",
            "wall_time_s": res["wall"], "dt": res["dt"]}


def _opening_angle_point(point):
    """ψ at one δ and its difference to half resolution (module level, for Dask)."""
    q, Nx, Ny, dt, t_end = point
    r = _run_2d(q, Nx=Nx, Ny=Ny, dt=dt, t_end=t_end)
    c = _run_2d(q, Nx=Nx // 2, Ny=Ny // 2, dt=2 * r["dt"], t_end=t_end)
    return r["opening_angle_deg"], r["kind"], abs(r["opening_angle_deg"] - c["opening_angle_deg"])


@scene("opening-angle", "opening angle ψ of triangular avalanches vs δ (β=0.25, α=0.015)",
       defaults=dict(deltas=[1.13, 1.15, 1.17, 1.2, 1.22], alpha=0.015, beta=0.25, h0=3.0,
                     t_end=250.0, Lx=400.0, Ly=200.0, Nx=1200, Ny=600, dt=0.025, bump=1.0,
                     bump_width=5.0, level=0.1, alpha_bar=0.0, workers=0, scheduler="",
                     precision="double"),
       quick=dict(deltas=[1.15, 1.2], Nx=200, Ny=100, dt=0.15, t_end=250.0),
       figure="inset of Fig. stab", caption="Inset: ψ (in degrees) vs δ for β=0.25 and α=0.015.",
       paper="ψ(δ) of the triangular track (the inset's numbers are not given in the text)")
def opening_angle_scene(p, ctx):
    points = []
    for d in p["deltas"]:
        q = dict(alpha=p["alpha"], beta=p["beta"], delta=float(d), h0=p["h0"], Lx=p["Lx"],
                 Ly=p["Ly"], bump=p["bump"], bump_width=p["bump_width"], level=p["level"],
                 alpha_bar=p["alpha_bar"], precision=p["precision"])
        points.append((q, int(p["Nx"]), int(p["Ny"]), p["dt"], p["t_end"]))
    res = parallel_map(_opening_angle_point, points, workers=p["workers"],
                       scheduler=p["scheduler"])
    out_d = [float(d) for d in p["deltas"]]
    out_psi = [r[0] for r in res]
    kinds = [r[1] for r in res]
    errs = [r[2] for r in res]
    path = ctx.figure_path("opening_angle.png")
    if path is not None:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(4.5, 3.5))
        ax.errorbar(out_d, out_psi, yerr=errs, fmt="o-")
        ax.set_xlabel("δ")
        ax.set_ylabel("ψ (degrees)")
        ax.set_title(f"β={p['beta']:g}, α={p['alpha']:g}, h0={p['h0']:g}")
        _save(fig, path, 120)
    return {"delta": out_d, "opening_angle_deg": out_psi, "kind": kinds,
            "error_estimate": _max_finite(errs),
            "error_estimate_of": "opening_angle_deg (max difference to half resolution)"}


# --- transition line ---------------------------------------------------------------------
#
# The triangular/uphill boundary at fixed δ is the smallest h0 for which the rear (uphill)
# edge of the avalanche started by a localized perturbation keeps climbing. Because of the
# velocity gap (Fig. 9) the uphill speed jumps from <= 0 to V0 > 0 there, so each run is
# classified by the late-time speed of its rear edge, and h0 is bisected.
#
# Why the old version returned NaN for β=3.15, α=0.025 at δ <= 1 (see notes/issue-3-fig8.md):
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
    "stab": dict(alpha=0.05, beta=0.25, deltas=[1.0, 1.05, 1.1, 1.15, 1.2], bump=1.0,
                 bump_width=5.0, check_deltas=[1.05], check_bump=1.5, check_bump_width=10.0,
                 bvp_deltas=[0.9, 0.95, 1.0, 1.05, 1.1, 1.15]),
    # Fig. 8 (dot-dashed line): β=3.15, α=0.025 (μ=0.2). A perturbation of amplitude 1
    # and width 5 decays in the subcritical layer at this β (see above): use 2 and 40.
    # (A still larger one, 3 and 80, reaches the outflow end at x = L and is not used.)
    "fig8": dict(alpha=0.025, beta=3.15, deltas=[0.65, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2], bump=2.0,
                 bump_width=40.0, check_deltas=[0.65, 0.8], check_bump=1.0, check_bump_width=20.0,
                 bvp_deltas=[0.58, 0.6, 0.62, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0, 1.1, 1.2]),
}
TRANSITION_CHECKS = ("resolution", "perturbation", "duration")
TRIGGERS = ("bump", "front")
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
    eq = ShallowChutePDE(alpha=kw["alpha"], beta=kw["beta"], delta0=kw["delta"],
                         alpha_bar=kw["alpha_bar"])
    grid = ShallowChutePDE.make_grid(kw["L"], N)
    if kw.get("trigger", "bump") == "front":  # the layer below x0 fluidized (A = A3)
        try:
            amp = uphill_front_amplitude(kw["delta"], kw["h0"])
        except ParameterError:
            amp = 1.0
        state = eq.initial_state(grid, kw["h0"], front_amplitude=amp, front_position=kw["x0"],
                                 front_width=kw.get("front_width", FRONT_TRIGGER_WIDTH))
    else:
        state = eq.initial_state(grid, kw["h0"], bump_amplitude=kw["bump"],
                                 bump_position=kw["x0"], bump_width=kw["width"])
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
    return dict(kind=kind, rear_speed=v, rear_speed_error=err,
                t_stop=float(t[-1]) if t.size else 0.0, outcome=tr.outcome or "t_end", dt=dt)


def _is_uphill(p, delta, h0, **over):
    """Whether a perturbation of a layer h0 at δ gives an uphill avalanche (one run)."""
    kw = _front_kwargs(p, delta=delta, h0=h0, trigger=p.get("trigger", "bump"))
    kw.update(over)
    return _rear_edge_run(kw)["kind"] == "uphill"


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

    res = dict(h=math.nan, error=math.nan, lo=math.nan, hi=math.nan, h_infinite_viscosity=iv,
               h_single_mode=sm, h_c=hc)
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
                    return dict(res, h=0.99 * hc, error=0.01 * hc, lo=0.98 * hc, hi=hc,
                                status="merges-with-h_c", n_runs=len(runs))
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
    return dict(res, h=0.5 * (lo + hi), error=0.5 * (hi - lo), lo=lo, hi=hi,
                status="bracketed", n_runs=len(runs))


def _front_existence(p, deltas):
    """The existence limit of the uphill front (SciPy BVP, the fold of the branch of
    travelling fronts; pde_granular.theory.travelling_front) at the scene's deltas and
    bvp_deltas, if `bvp` (and ᾱ = 0: the BVP has no convective term). Returns (line dict
    or None, scene keys: h_front_existence, …_error, V0_front_existence at `deltas`,
    front_existence = the whole line with its status per δ and wall time)."""
    nan = [math.nan] * len(deltas)
    if not int(p["bvp"]) or p["alpha_bar"] != 0:
        why = "bvp=0" if not int(p["bvp"]) else "alpha_bar != 0 (the BVP has no ᾱ term)"
        return None, {"h_front_existence": nan, "h_front_existence_error": nan,
                      "V0_front_existence": nan, "front_existence": {"available": False,
                                                                     "reason": why}}
    t0 = time.perf_counter()
    ds = sorted(set(deltas) | set(p["bvp_deltas"]))
    line = uphill_front_existence_line(p["alpha"], p["beta"], ds)
    at = {d: k for k, d in enumerate(line["delta"])}
    line = dict(line, available=True, wall_time_s=time.perf_counter() - t0)
    return line, {"h_front_existence": [line["h"][at[d]] for d in deltas],
                  "h_front_existence_error": [line["h_error"][at[d]] for d in deltas],
                  "V0_front_existence": [line["V0"][at[d]] for d in deltas],
                  "front_existence": line}


def _resolve_transition(p):
    if p["preset"] not in TRANSITION_PRESETS:
        raise ParameterError(f"unknown preset {p['preset']!r}; allowed: "
                             f"{', '.join(TRANSITION_PRESETS)}")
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
    for d in q["deltas"] + q["check_deltas"] + q["bvp_deltas"]:
        check_range("deltas", d, 0.56, 1.99)  # Eq. (int6) has a root for δ > ½ (NOTES 7)
    checks = [c for c in str(q["checks"]).replace(" ", "").split("+") if c]
    for c in checks:
        if c not in TRANSITION_CHECKS:
            raise ParameterError(f"unknown check {c!r} in checks={q['checks']!r}; allowed: "
                                 f"{'+'.join(TRANSITION_CHECKS)} (joined by '+') or ''")
    q["checks"] = checks
    return q


_TL_DEFAULTS = dict(preset="stab", deltas=[], alpha=None, beta=None, alpha_bar=0.0,
                    bump=None, bump_width=None, check_bump=None, check_bump_width=None,
                    bisect=12, h_tol=0.005, check_h_tol=0.001, step=1.1,
                    h_max_factor=4.0, v_min=0.1, L=1000.0, dx=0.5, dt=0.01, t_end=400.0,
                    x0=750.0, level=0.1, check_deltas=[],
                    checks="resolution+perturbation+duration", workers=0, scheduler="",
                    trigger="bump", bvp=1, bvp_deltas=[])
_TL_QUICK = dict(deltas=[1.0, 1.1], h_tol=0.02, check_h_tol=0.005, dx=1.0, dt=0.02,
                 t_end=250.0, L=700.0, x0=525.0, checks="resolution", bvp_deltas=[1.0, 1.1])


@scene("transition-line-fig8", "Fig. 8: triangular/uphill boundary for β=3.15, α=0.025 (= transition-line preset=fig8)",
       defaults=dict(_TL_DEFAULTS, preset="fig8"),
       quick=dict(_TL_QUICK, deltas=[0.8, 1.0], check_deltas=[0.8], bvp_deltas=[0.8, 1.0]),
       figure="Fig. 8",
       caption="Comparison of theoretical and experimental phase diagrams; dot-dashed: the "
               "boundary between triangular and uphill avalanches for β=3.15, α=0.025 (μ=0.2); "
               "dotted: the transition curve in the infinite viscosity limit.",
       paper="the finite-α line (β=3.15, α=0.025) lies close above the dotted α→0 line "
             "(Eq. int6) over the experimental range (no numbers in the text).")
@scene("transition-line", "triangular/uphill boundary h(δ) from 1D A–h runs vs the α→0 lines (Eqs. int6, hd)",
       defaults=_TL_DEFAULTS, quick=_TL_QUICK,
       figure="Figs. stab, 8",
       caption="Fig. stab dot-dashed/circles: transition line triangular→uphill from the A–h "
               "model for β=0.25, α=0.05 (μ=0.4); Fig. 8: the same for β=3.15, α=0.025 beside "
               "the infinite-viscosity line (dotted).",
       paper="the finite-α line lies above the α→0 (infinite-viscosity) line, which is its lower "
             "bound; both lie between h_s and h_c. Fig. 8 (preset fig8): the finite-α line "
             "(β=3.15, α=0.025) lies close above the dotted α→0 line over the experimental range.")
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
    res = parallel_map(_transition_point, [(p, d) for d in deltas],
                       workers=p["workers"], scheduler=p["scheduler"])
    wall_main = time.perf_counter() - t0
    h_fin = [r["h"] for r in res]
    h_fin_err = [r["error"] for r in res]
    # checks at each of check_deltas: the same bisection with one change, started from the
    # result there and bisected to the finer tolerance check_h_tol (as is a reference
    # bisection), so that the change is resolved and not hidden by the bisection step
    over = {"resolution": dict(dx=p["dx"] / 2, dt=p["dt"] / 2),
            "perturbation": (dict(bump=p["check_bump"], width=p["check_bump_width"])
                             if p["trigger"] == "bump" else
                             dict(front_width=4 * FRONT_TRIGGER_WIDTH)),
            "duration": dict(t_end=1.5 * p["t_end"])}
    t1 = time.perf_counter()
    checks = {c: [] for c in p["checks"]}
    rel2_at = {}
    if p["checks"]:
        pc = dict(p, h_tol=p["check_h_tol"])
        names = ["reference"] + p["checks"]
        for dc in p["check_deltas"]:
            start = res[deltas.index(dc)]["h"] if dc in deltas else None
            chk = parallel_map(_transition_point, [(pc, dc, over.get(c, {}), start)
                                                   for c in names],
                               workers=p["workers"], scheduler=p["scheduler"])
            ref = chk[0]
            rel2_at[dc] = 0.0
            for c, r in zip(names[1:], chk[1:]):
                diff = abs(r["h"] - ref["h"])
                checks[c].append(dict(delta=dc, change=over[c], h=ref["h"], h_error=ref["error"],
                                      h_changed=r["h"], h_changed_error=r["error"],
                                      difference=diff, relative_difference=diff / ref["h"],
                                      status=r["status"]))
                # the resolution check's change is half the error at dx (first order)
                scale = 2 ** UPWIND_ORDER / (2 ** UPWIND_ORDER - 1) if c == "resolution" else 1
                rel2_at[dc] += (scale * diff / ref["h"]) ** 2
    wall_checks = time.perf_counter() - t1
    # total error of each point: bisection half-width and the relative changes of the
    # checks at the nearest of check_deltas (scaled to h; the resolution change ×2, first
    # order), added in quadrature
    h_tot = []
    for d, h, e in zip(deltas, h_fin, h_fin_err):
        rel2 = rel2_at[min(rel2_at, key=lambda c: abs(c - d))] if rel2_at else 0.0
        h_tot.append(math.sqrt(e * e + rel2 * h * h))
    fe, fe_keys = _front_existence(p, deltas)
    path = ctx.figure_path("transition_line.png")
    if path is not None:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        if fe is not None:
            ax.plot(fe["delta"], fe["h"], "s-", ms=3, lw=1, color="C5",
                    label="front existence limit (BVP)")
        # Eq. (int6) costs ~0.2 s per point: 25 points, denser near δ = ½
        dd = 0.5 + np.geomspace(0.06, 1.1, 25)
        ax.plot(dd, [transition_thickness(x, "infinite-viscosity") for x in dd], ":",
                label="α→0, Eq. (int6)")
        ax.plot(dd, [transition_thickness(x, "single-mode") for x in dd], "-.", lw=0.8,
                label="α→0 single mode, Eq. (hd)")
        d1 = np.linspace(1.001, 1.6, 200)
        ax.plot(d1, np.pi / (2 * np.sqrt(d1 - 1)), "--", label="h_c (stab1)")
        if h_s_of is not None:
            ax.plot(dd, [h_s_of(x) for x in dd], "-", label="h_s (hmin)")
        ax.errorbar(deltas, h_fin, yerr=h_tot, fmt="o-.",
                    label=f"A–h runs α={p['alpha']:g}, β={p['beta']:g}")
        ax.set_ylim(0, 12)
        ax.set_xlim(0.55, 1.6)
        ax.set_xlabel("δ")
        ax.set_ylabel("h")
        ax.legend(fontsize=8)
        ax.set_title(f"triangular/uphill transition, β={p['beta']:g}, α={p['alpha']:g}")
        _save(fig, path, 120)
    errs = h_tot + [c["difference"] for cs in checks.values() for c in cs]
    return {**fe_keys, "delta": deltas, "h_finite_alpha": h_fin, "h_finite_alpha_error": h_fin_err,
            "h_finite_alpha_total_error": h_tot,
            "h_infinite_viscosity": [r["h_infinite_viscosity"] for r in res],
            "h_single_mode": [r["h_single_mode"] for r in res],
            "h_c": [r["h_c"] for r in res], "status": [r["status"] for r in res],
            "n_runs": [r["n_runs"] for r in res], "checks": checks,
            "alpha": p["alpha"], "beta": p["beta"], "bump": p["bump"],
            "bump_width": p["bump_width"],
            "wall_time_line_s": wall_main, "wall_time_checks_s": wall_checks,
            "error_estimate": _max_finite(errs),
            "error_estimate_of": "h_finite_alpha: max of h_finite_alpha_total_error (bisection "
                                 "half-width ⊕ relative changes under the checks at "
                                 "the nearest of check_deltas: dx/2 and dt/2 (×2, first order), other perturbation, 1.5× t_end)"}
