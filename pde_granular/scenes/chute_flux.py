"""Scene of the shallow chute fed with a fixed influx (Sec. III C, Fig. aval_fl).

chute-flux       1D chute fed by a fixed influx J: steady flow or periodic avalanches,
                 with sweep=1 the hysteresis in J and T0(J)             Fig. aval_fl
"""

from __future__ import annotations

import math

import numpy as np
import pde
from pde.trackers.interrupts import ConstantInterrupts

from ..analysis import classify_regime
from ..analysis.fronts import (
    refined,
    scheme_order,
)
from ..errors import ParameterError
from ..parallel import parallel_map
from ..pdes.shallow_chute import ShallowChutePDE
from ..runner import initial_state_or, run_info, simulate
from ..trackers import AvalancheTracker
from .registry import Limit, scene
from .shallow_chute import (
    DEFAULT_SCHEME,
    _check_scheme,
    _safe_dt,
    _thickness_copy,
    chute_pde,
)

# --- chute fed with a fixed flux -------------------------------------------------------


def _flux_eq(p, J):
    return chute_pde(
        alpha=p["alpha"],
        beta=p["beta"],
        delta0=p["delta"],
        influx=J,
        source=p["source"],
        scheme=p.get("scheme"),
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
    grid = ShallowChutePDE.make_grid(L=p["L"], N=N)
    final, tr, eq, hbar = _flux_run(
        p, J, _flux_eq(p, J).initial_state(grid, h0=p["h0"]), 0.0, p["t_end"], dt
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
        scheme=DEFAULT_SCHEME,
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
    scheme = _check_scheme(p["scheme"])
    L, N = p["L"], int(p["N"])
    grid = ShallowChutePDE.make_grid(L=L, N=N)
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
    state = initial_state_or(ctx, eq.initial_state(grid, h0=p["h0"]))  # continuation sweeps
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
        rich = refined(
            [x["period"] for x in lv], [x["period_spread"] for x in lv], order=scheme_order(scheme)
        )
        T0, T0_err = rich["value"], rich["error"]
        err, err_of = (
            T0_err,
            (
                "avalanche_period (at 2N: Richardson from N/2, N, 2N with the "
                "measured order ⊕ the spread of its periods)"
            ),
        )
    elif all(x["regime"] in ("steady", "rest") for x in lv):
        rich = refined([x["mean_thickness"] for x in lv], order=scheme_order(scheme))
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
        fig.set_layout_engine("constrained")  # room for the colorbar
        ax[0].grid(False)
        im = ax[0].imshow(
            H,
            aspect="auto",
            origin="lower",
            cmap="gray",
            extent=[0, L, hist.times[0], hist.times[-1]],
        )
        fig.colorbar(im, ax=ax[0], label="h / l")
        ax[0].set_xlabel("x / l (downhill)")
        ax[0].set_ylabel("t / τ")
        ax[0].set_title(f"h(x, t), J={J:g}")
        ax[1].plot(tr.times, tr.values, lw=0.8)
        ax[1].set_xlabel("t / τ")
        ax[1].set_ylabel("outflux at x = L  (l²/τ)")
        T0_text = f"T0 = {T0:.1f} τ" if math.isfinite(T0) else "no period"
        ax[1].set_title(f"{regime}, {T0_text}")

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

    grid = ShallowChutePDE.make_grid(L=p["L"], N=N)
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
        eq.initial_state(grid, h0=p["h0"]),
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
    state = _flux_eq(p, Js[0]).initial_state(grid, h0=p["h0"])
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
        ax.set_xlabel("influx J  (l²/τ)")
        ax.set_ylabel("avalanche period T0 / τ")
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
