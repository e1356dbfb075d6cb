"""Scenes of Sec. IV: deep avalanches (Fig. deep_aval) and the rotating drum
(Figs. drum2, drum2a, drum4).

All runs use :class:`~pde_granular.deep_layer.SubcycledEulerSolver` (py-pde name
``"deep-layer-euler"``): a fixed outer step ``dt`` (seen by trackers, storage and the
drum noise) split into state-dependent explicit sub-steps that keep z0 ≥ 0 and δ stable.
The drum is slow (Ω ~ 0.01, avalanche periods ~ 10²–10³): the default run lengths are
several periods; the quick settings shorten runs and coarsen grids (documented in each
scene).

Finding of this implementation (see notes/issue-4.md): with F evaluated accurately the
steady drum flow of Eq. (jj) is linearly unstable for small Ω (the bulk branch
δ*(z0) of F = 0 has ∂F/∂z0 > 0, stabilised only by the δ flux at wavenumbers
k² > ∂F/∂z0), so for s0 = 100 the model avalanches at the paper's Ω = 0.004–0.005 and
flows steadily only for Ω ≳ 0.03.
"""

from __future__ import annotations

import math

import numpy as np

from ..deep_layer import DeepLayerPDE
from ..errors import ParameterError
from ..rotating_drum import RotatingDrumPDE
from ..runner import initial_state_or, run_info, simulate
from ..theory.drum import cube_root_profile, steady_drum_flux, steady_drum_profile, steady_delta
from .registry import scene

__all__ = ["run_drum", "drum_state", "wall_corrected_flux"]

SOLVER = "deep-layer-euler"


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


# ---------------------------------------------------------------------------------------
# deep-avalanche
# ---------------------------------------------------------------------------------------

def _run_deep(p, dx, ctx=None, store=False):
    from trackers import FrontTracker

    eq = DeepLayerPDE(mu=p["mu"], beta=p["beta"], convection=p["convection"])
    grid = eq.make_grid(p["L"], dx)
    state = eq.initial_state(grid, delta0=p["delta0"], z0_background=p["z0_background"],
                             bump_amplitude=p["bump_amplitude"], bump_x=p["bump_x"],
                             bump_width=p["bump_width"])
    interval = p["sample_interval"]
    up = FrontTracker(p["front_level"], field=0, which="first", interrupts=interval)
    down = FrontTracker(p["front_level"], field=0, which="last", interrupts=interval)
    frames = []

    from pde.trackers import CallbackTracker

    snap = CallbackTracker(lambda s, t: frames.append((t, s.copy())),
                           interrupts=p["t_end"] / max(p["n_profiles"] - 1, 1))
    final, info = simulate(eq, state, p["t_end"], dt=p["dt"], solver=SOLVER,
                           trackers=[up, down, snap],
                           storage=ctx.out if (store and ctx is not None) else None,
                           info=run_info(ctx.scene_name if ctx else "deep-avalanche", p),
                           quiet=True if ctx is None else ctx.quiet)
    t_min = p["t_end"] * p["fit_after"]
    v_up, e_up = up.speed(fit_fraction=1.0, t_min=t_min)
    v_down, e_down = down.speed(fit_fraction=1.0, t_min=t_min)
    x = grid.axes_coords[0]
    z0 = final[0].data
    d = final[1].data
    on = np.nonzero(z0 > p["front_level"])[0]
    if on.size:
        i0, i1 = on[0], on[-1]
        m = (i1 - i0) // 5
        wake = float(np.mean(d[i0 + m:i1 - m + 1])) if i1 - i0 > 10 else math.nan
    else:
        wake = math.nan
    return {"eq": eq, "final": final, "frames": frames, "v_up": -v_up, "v_down": v_down,
            "fit_err": max(e_up, e_down), "wake": wake, "x": x,
            "clipped": float(np.sum(info.get("solver", {}).get("post_step_data", [0.0])))}


@scene("deep-avalanche",
       "Avalanche in a deep layer, Eqs. (z0),(delta): uphill/downhill fronts, wake slope",
       defaults=dict(delta0=0.75, mu=0.2, beta=3.15, L=1000.0, dx=0.5, dt=0.05, t_end=60.0,
                     bump_x=480.0, bump_amplitude=5.0, bump_width=20.0, z0_background=1e-6,
                     front_level=1.0, convection="G1", sample_interval=0.5, fit_after=0.3,
                     n_profiles=7, check_dx_factor=0.5),
       quick=dict(L=700.0, dx=1.0, t_end=30.0, check_dx_factor=2.0),
       figure="Fig. deep_aval",
       caption="Evolution of a free surface profile during an avalanche within a simplified "
               "model (z0),(delta) for δ0=0.75, μ=0.2, β=3.15 [...]. In the wake of the "
               "avalanche the slope of the free surface is reduced and approaches the "
               "equilibrium value 1/2.",
       paper="Avalanche from a localized perturbation at x=480 propagates both uphill and "
             "downhill; in the wake the slope approaches the equilibrium value 1/2 "
             "(no front speeds given).")
def deep_avalanche(p, ctx):
    """Both fronts are followed at the level z0 = front_level; speeds are straight-line
    fits after fit_after·t_end (the fronts accelerate slowly as z0 grows behind them:
    `front_speed_spread` is the difference of the speeds fitted to the two halves of the
    window). error_estimate: the largest change of a front speed between dx and
    check_dx_factor·dx."""
    if p["bump_x"] <= 0 or p["bump_x"] >= p["L"]:
        raise ParameterError(f"bump_x={p['bump_x']:g} must lie inside (0, L={p['L']:g})")
    r = _run_deep(p, p["dx"], ctx, store=True)
    r2 = _run_deep(p, p["dx"] * p["check_dx_factor"])
    err = max(abs(r["v_up"] - r2["v_up"]), abs(r["v_down"] - r2["v_down"]))
    path = ctx.figure_path("deep_aval.png")
    if path is not None:
        _plot_deep(path, r, p)
    z0 = r["final"][0].data
    return {"uphill_front_speed": r["v_up"], "downhill_front_speed": r["v_down"],
            "wake_delta": r["wake"], "wake_delta_check": r2["wake"],
            "uphill_front_speed_check": r2["v_up"], "downhill_front_speed_check": r2["v_down"],
            "check_dx": p["dx"] * p["check_dx_factor"], "z0_max_final": float(z0.max()),
            "z0_clipped": r["clipped"], "front_speed_spread": r["fit_err"],
            "error_estimate": err}


def _plot_deep(path, r, p):
    plt = _plt()
    eq = r["eq"]
    x = r["x"]
    # angle of the chute: δ = ½ + β (tan φ − tan φ̃0) with tan φ̃0 = tan 25° (Sec. III E)
    tan_phi = math.tan(math.radians(25.0)) + (p["delta0"] - 0.5) / p["beta"]
    phi = math.atan(tan_phi)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 7))
    for t, st in r["frames"]:
        h = eq.surface_height(st, p["delta0"])
        h = h - h[0]
        xs = x * math.cos(phi) + h * math.sin(phi)
        zs = -x * math.sin(phi) + h * math.cos(phi)
        ax1.plot(xs, zs, lw=1, label=f"t={t:.0f}")
        ax2.plot(x, h, lw=1)
    ax1.set_xlabel("$x_*$")
    ax1.set_ylabel("$z_*$")
    ax1.set_title(f"free surface, rotated by φ={math.degrees(phi):.1f}° "
                  f"(δ0={p['delta0']}, μ={p['mu']}, β={p['beta']})", fontsize=9)
    ax1.legend(fontsize=7)
    ax2.set_xlabel("x (along the chute, downhill →)")
    ax2.set_ylabel("h(x,t) − h(0,t)  [∂x h = −(δ−δ0)/β]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------------------
# rotating drum
# ---------------------------------------------------------------------------------------

def drum_state(eq: RotatingDrumPDE, dx: float, init: str = "theory"):
    """Initial drum state: ``"theory"`` = the steady profile of Eq. (jj) with δ from
    F(z0, δ) = 0; ``"rest"`` = δ = 0.9, z0 = 1e-3 cos(πs/2s0)."""
    grid = eq.make_grid(dx)
    if init == "rest":
        return eq.initial_state(grid, delta=0.9, z0=1e-3)
    if init != "theory":
        raise ParameterError(f"init={init!r} must be 'theory' or 'rest'")
    state = eq.initial_state(grid)
    s = grid.axes_coords[0]
    z0 = steady_drum_profile(s, eq.omega, eq.s0, eq.mu, eq.beta)
    state[0].data[:] = z0
    state[1].data[:] = np.clip(steady_delta(np.maximum(z0, 1e-12)), 0.0, 1.5)
    return state


def _drum_eq(p, omega):
    return RotatingDrumPDE(omega=omega, mu=p["mu"], beta=p["beta"], s0=p["s0"],
                           zeta0=p["zeta0"], regularization=p["regularization"],
                           convection=p["convection"], noise=p["noise"], seed=p["seed"],
                           noise_dt=p["dt"] if p["noise"] > 0 else None)


def run_drum(eq, state, t_start, t_end, p, ctx=None, store=False, extra_trackers=()):
    """Run the drum from `state` over [t_start, t_end] with a DrumHysteresisTracker."""
    from trackers import DrumHysteresisTracker

    tr = DrumHysteresisTracker(threshold=p["avalanche_threshold"],
                               interrupts=p["sample_interval"])
    final, info = simulate(eq, state, t_end, t_start=t_start, dt=p["dt"], solver=SOLVER,
                           trackers=[tr, *extra_trackers],
                           storage=ctx.out if (store and ctx is not None) else None,
                           info=run_info(ctx.scene_name if ctx else "drum", p),
                           quiet=True if ctx is None else ctx.quiet)
    return final, tr


def wall_corrected_flux(s, delta, reg, omega, s0):
    """Steady flux with the wall regularization: J'' = −Ω + r δ, J(±s0) = 0, i.e.
    J = Ω(s0² − s²)/2 − ∫ g(s, s') r(s') δ(s') ds' with the Dirichlet Green's function
    g = (s0 − max(s,s'))(s0 + min(s,s'))/(2 s0) (midpoint rule on the cells)."""
    ds = s[1] - s[0]
    S, Sp = np.meshgrid(s, s, indexing="ij")
    g = (s0 - np.maximum(S, Sp)) * (s0 + np.minimum(S, Sp)) / (2 * s0)
    return steady_drum_flux(s, omega, s0) - g @ (reg * delta) * ds


def _drum_single(p, dx, omega, ctx=None, store=False):
    eq = _drum_eq(p, omega)
    state = drum_state(eq, dx, p["init"])
    if store and ctx is not None:
        state = initial_state_or(ctx, state)  # continuation sweeps (pde-granular sweep)
    final, tr = run_drum(eq, state, 0.0, p["t_end"], p, ctx, store)
    t_min = p["t_end"] * p["discard_fraction"]
    return eq, final, tr, t_min


DRUM_DEFAULTS = dict(mu=0.2, beta=3.15, s0=100.0, zeta0=0.2, dx=1.0, dt=0.1,
                     regularization="walls", convection="G1", noise=0.0, seed=0,
                     avalanche_threshold=1.0, sample_interval=0.5, discard_fraction=0.5)


@scene("drum", "Rotating drum, Eqs. (z00),(delta0): regime, avalanche period, steady profile "
       "vs Eq. (jj)",
       defaults=dict(DRUM_DEFAULTS, omega=0.05, t_end=5000.0, init="theory",
                     check_dx_factor=0.5),
       quick=dict(s0=50.0, omega=0.1, t_end=800.0),
       figure="Fig. drum4",
       caption="Width of fluidized layer z0 vs s in the stationary flow regime.",
       paper="Steady flow for larger Ω with J = Ω(s0²−s²)/2 (Eq. jj), z0 ∝ Ω^{1/3}(s0²−s²)^{1/3} "
             "far from the edges; avalanches separated by quiescent states (z0 down to 1e-20) "
             "at small Ω; profiles shown for Ω = 0.004–0.005, s0 = 100.")
def drum(p, ctx):
    """Default Ω = 0.05 (steady in this model for s0 = 100; the paper's Ω = 0.004 avalanches
    here, see the module docstring). Starts from the Eq. (jj) profile (init='theory').
    error_estimate: steady regime — max |Δz0| over the drum between dx and
    check_dx_factor·dx plus the residual drift of z0(0) over the last 10 % of the run;
    avalanche regime — the change of the mean avalanche period between the two grids."""
    eq, final, tr, t_min = _drum_single(p, p["dx"], p["omega"], ctx, store=True)
    s = final.grid.axes_coords[0]
    z0 = np.asarray(final[0].data)
    theory = steady_drum_profile(s, p["omega"], p["s0"], p["mu"], p["beta"])
    regime = tr.regime(t_min)
    period, period_std = tr.period(t_min)
    eq2, final2, tr2, _ = _drum_single(p, p["dx"] * p["check_dx_factor"], p["omega"])
    res = {"regime": regime, "avalanche_period": period, "avalanche_period_std": period_std,
           "irregularity": tr.irregularity(t_min), "z0_center": eq.center_value(final),
           "z0_profile": {"s": s, "z0": z0},
           "z0_profile_theory": {"s": s, "z0": theory},
           "z0_center_theory": float(steady_drum_profile(0.0, p["omega"], p["s0"], p["mu"],
                                                         p["beta"])),
           "z0_center_cube_root_law": float(cube_root_profile(0.0, p["omega"], p["s0"], p["mu"],
                                                              p["beta"]))}
    if regime == "steady":
        z2 = np.interp(s, final2.grid.axes_coords[0], final2[0].data)
        tt = np.asarray(tr.times)
        vv = np.asarray(tr.values)
        late = vv[tt >= tt[-1] - 0.1 * p["t_end"]]
        drift = float(late.max() - late.min()) if late.size else math.nan
        err = float(np.max(np.abs(z0 - z2))) + drift
        bulk = np.abs(s) <= 0.8 * p["s0"]
        c = p["mu"] * p["beta"] / 3.0
        J = c * z0 * (z0**2 + 2 * math.pi**2)
        Jw = wall_corrected_flux(s, np.asarray(final[1].data), eq.regularization_rate(s),
                                 p["omega"], p["s0"])
        res.update({"jj_max_deviation_bulk": float(np.max(np.abs(z0 - theory)[bulk])),
                    "flux_vs_eq_jj_max_rel_bulk": float(np.max(np.abs(J - steady_drum_flux(
                        s, p["omega"], p["s0"]))[bulk]) / (0.5 * p["omega"] * p["s0"]**2)),
                    "flux_vs_wall_corrected_max_rel": float(np.max(np.abs(J - Jw)) /
                                                            (0.5 * p["omega"] * p["s0"]**2)),
                    "z0_center_check": eq2.center_value(final2), "time_drift": drift})
    else:
        p2, _ = tr2.period(t_min)
        err = abs(period - p2) if math.isfinite(period) and math.isfinite(p2) else math.nan
        res["avalanche_period_check"] = p2
    res["check_dx"] = p["dx"] * p["check_dx_factor"]
    res["error_estimate"] = err
    path = ctx.figure_path("drum_profile.png")
    if path is not None:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(s, z0, label=f"model, t={p['t_end']:g} ({regime})")
        ax.plot(s, theory, "--", label="Eq. (jj) with full f")
        ax.plot(s, cube_root_profile(s, p["omega"], p["s0"], p["mu"], p["beta"]), ":",
                label="cube-root law")
        ax.set_xlabel("s")
        ax.set_ylabel("$z_0$")
        ax.set_title(f"drum Ω={p['omega']:g}, s0={p['s0']:g}", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return res


def _sweep(p, omegas, state, t0, ctx):
    """Continuation over `omegas`: each run starts from the last state of the previous."""
    out = []
    t = t0
    for om in omegas:
        eq = _drum_eq(p, om)
        final, tr = run_drum(eq, state, t, t + p["t_end"], p, ctx)
        t_min = t + p["discard_fraction"] * p["t_end"]
        period, _ = tr.period(t_min)
        out.append({"omega": om, "regime": tr.regime(t_min), "period": period,
                    "irregularity": tr.irregularity(t_min),
                    "extrema": tr.extrema_values(t_min).tolist()})
        state = final
        t += p["t_end"]
    return out, state, t


@scene("drum-hysteresis", "Ω swept up then down with continuation: hysteresis loop of the drum",
       defaults=dict(DRUM_DEFAULTS, omega_min=0.01, omega_max=0.12, n_omega=12,
                     t_end=3000.0, init="rest"),
       quick=dict(s0=50.0, omega_min=0.05, omega_max=0.2, n_omega=4, t_end=600.0),
       figure="Fig. drum2",
       caption="Bifurcation diagram for rotating drum [...] μ=0.2, β=3.15, s0=100. The symbols "
               "show z0 at the center of the drum at the moments of time corresponding to "
               "dz0/dt=0, • increase of Ω, □ decrease of Ω. The arrows illustrate the "
               "hysteretic transition between stationary and avalanche flow.",
       paper="Hysteretic transition between avalanches (low Ω) and steady flow (higher Ω); "
             "steady profiles shown at Ω = 0.004–0.005 (transition values not stated).")
def drum_hysteresis(p, ctx):
    """n_omega values between omega_min and omega_max, up then down; each run lasts
    t_end and the first discard_fraction of it
    is discarded. omega_to_steady: first Ω of the up sweep that flows steadily;
    omega_to_avalanches: first Ω of the down sweep that avalanches (None if none).
    error_estimate: the Ω spacing (the transitions are only bracketed to it)."""
    if not 0 < p["omega_min"] < p["omega_max"]:
        raise ParameterError("need 0 < omega_min < omega_max")
    if p["n_omega"] < 2:
        raise ParameterError(f"n_omega={p['n_omega']} must be >= 2")
    omegas = [round(float(w), 12) for w in np.linspace(p["omega_min"], p["omega_max"],
                                                        p["n_omega"])]
    eq0 = _drum_eq(p, omegas[0])
    state = drum_state(eq0, p["dx"], p["init"])
    up, state, t = _sweep(p, omegas, state, 0.0, ctx)
    down, state, t = _sweep(p, omegas[::-1], state, t, ctx)
    om_steady = next((r["omega"] for r in up if r["regime"] == "steady"), None)
    om_aval = next((r["omega"] for r in down if r["regime"] == "avalanches"), None)
    d_om = omegas[1] - omegas[0]
    path = ctx.figure_path("drum2.png")
    if path is not None:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for r in up:
            e = np.asarray(r["extrema"])
            ax.plot(np.full(e.size, r["omega"] - 0.08 * d_om), e, "o", color="k", ms=3)
        for r in down:
            e = np.asarray(r["extrema"])
            ax.plot(np.full(e.size, r["omega"] + 0.08 * d_om), e, "s", mfc="none", color="C3",
                    ms=4)
        ax.plot([], [], "o", color="k", ms=3, label="Ω increasing")
        ax.plot([], [], "s", mfc="none", color="C3", label="Ω decreasing")
        ax.set_xlabel("Ω")
        ax.set_ylabel("$z_0(s=0)$ at $dz_0/dt = 0$")
        fmt = lambda w: "none" if w is None else f"{w:g}"  # noqa: E731
        ax.set_title(f"drum s0={p['s0']:g}: to steady at Ω={fmt(om_steady)}, "
                     f"to avalanches at Ω={fmt(om_aval)}", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return {"omega": omegas, "z0_extrema_up": [r["extrema"] for r in up],
            "z0_extrema_down": [r["extrema"] for r in down[::-1]],
            "regimes_up": [r["regime"] for r in up],
            "regimes_down": [r["regime"] for r in down[::-1]],
            "periods_up": [r["period"] for r in up], "periods_down": [r["period"] for r in down[::-1]],
            "omega_to_steady": om_steady, "omega_to_avalanches": om_aval,
            "hysteresis": (om_steady is not None and om_aval is not None
                           and om_aval < om_steady),
            "error_estimate": d_om}


@scene("drum-timeseries", "z0 at the drum centre vs time for three Ω in the avalanche regime",
       defaults=dict(DRUM_DEFAULTS, omegas=[0.004, 0.01, 0.02], t_end=8000.0, init="rest",
                     check_dt_factor=0.5),
       quick=dict(s0=50.0, omegas=[0.01, 0.02, 0.04], t_end=1500.0, check_dt_factor=2.0),
       figure="Fig. drum2a",
       caption="The width of fluidized layer z0 vs time at the center of the drum in the "
               "regime of avalanche flow for three different values of Ω.",
       paper="Avalanches separated by quiescent states (z0 as small as 1e-20); at low Ω the "
             "timing is not strictly periodic (attributed to noise amplification) but has a "
             "well-defined characteristic time.")
def drum_timeseries(p, ctx):
    """For each Ω: the sampled z0(0, t), avalanche period (mean, std), irregularity
    (std/mean) and the smallest z0 reached. error_estimate: largest change of a mean
    period when the outer step dt is changed by check_dt_factor (the noise, if any, is
    tied to dt, so this also measures noise sensitivity)."""
    plt = _plt() if ctx.outdir is not None else None
    series = []
    err = 0.0
    for om in p["omegas"]:
        eq = _drum_eq(p, om)
        final, tr = run_drum(eq, drum_state(eq, p["dx"], p["init"]), 0.0, p["t_end"], p, ctx)
        t_min = p["discard_fraction"] * p["t_end"]
        mean, std = tr.period(t_min)
        p2 = dict(p, dt=p["dt"] * p["check_dt_factor"])
        eq2 = _drum_eq(p2, om)
        _, tr2 = run_drum(eq2, drum_state(eq2, p["dx"], p["init"]), 0.0, p["t_end"], p2)
        m2, _ = tr2.period(t_min)
        if math.isfinite(mean) and math.isfinite(m2):
            err = max(err, abs(mean - m2))
        vals = np.asarray(tr.values)
        series.append({"omega": om, "t": tr.times, "z0_center": vals.tolist(),
                       "regime": tr.regime(t_min), "period": mean, "period_std": std,
                       "period_check": m2, "irregularity": tr.irregularity(t_min),
                       "z0_min": float(vals[np.asarray(tr.times) >= t_min].min())})
    path = ctx.figure_path("drum2a.png")
    if path is not None:
        fig, axes = plt.subplots(len(series), 1, figsize=(7, 2.2 * len(series)), sharex=True)
        for ax, r in zip(np.atleast_1d(axes), series):
            ax.plot(r["t"], r["z0_center"], lw=0.8)
            ax.set_ylabel("$z_0(0,t)$")
            ax.set_title(f"Ω={r['omega']:g}: period {r['period']:.4g} ± {r['period_std']:.2g}",
                         fontsize=8)
        np.atleast_1d(axes)[-1].set_xlabel("t")
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return {"series": series, "periods": [r["period"] for r in series],
            "irregularity": [r["irregularity"] for r in series], "error_estimate": err}


class _TimeMean:
    """Running time mean of z0 after t_min (for CallbackTracker)."""

    def __init__(self, t_min):
        self.t_min, self.n, self.sum = t_min, 0, None

    def add(self, state, t):
        if t >= self.t_min:
            self.n += 1
            z = np.asarray(state[0].data)
            self.sum = z.copy() if self.sum is None else self.sum + z

    def mean(self):
        return self.sum / self.n if self.n else math.nan


@scene("drum-profile", "Fluidized depth z0(s) in the drum for several Ω vs Eq. (jj)",
       defaults=dict(DRUM_DEFAULTS, omegas=[0.004, 0.0045, 0.005],
                     omegas_steady=[0.05, 0.075, 0.1], t_end=3000.0, init="theory",
                     check_dx_factor=0.5),
       quick=dict(s0=50.0, omegas=[0.004], omegas_steady=[0.1], t_end=800.0),
       figure="Fig. drum4",
       caption="Width of fluidized layer z0 vs s in the stationary flow regime for "
               "Ω = 0.004; 0.0045; 0.005.",
       paper="z0(s) practically symmetric about the centre, increasing with Ω, "
             "z0 ∝ Ω^{1/3}(s0²−s²)^{1/3} away from the edges.")
def drum_profile(p, ctx):
    """Each Ω starts from the Eq. (jj) profile. Steady runs give their final profile;
    runs that avalanche give the time-averaged profile over the second half (flagged by
    `regime`). error_estimate: max |Δz0| between dx and check_dx_factor·dx over the
    steady runs."""
    profiles = []
    err = 0.0
    for om in list(p["omegas"]) + list(p["omegas_steady"]):
        eq = _drum_eq(p, om)
        from pde.trackers import CallbackTracker

        t_min = p["discard_fraction"] * p["t_end"]
        acc = _TimeMean(t_min)
        mean_tr = CallbackTracker(acc.add, interrupts=p["sample_interval"] * 4)
        final, tr = run_drum(eq, drum_state(eq, p["dx"], p["init"]), 0.0, p["t_end"], p, ctx,
                             extra_trackers=[mean_tr])
        s = final.grid.axes_coords[0]
        regime = tr.regime(t_min)
        z = final[0].data.copy() if regime == "steady" else acc.mean()
        theory = steady_drum_profile(s, om, p["s0"], p["mu"], p["beta"])
        rec = {"omega": om, "regime": regime, "s": s, "z0": z, "z0_theory": theory,
               "z0_center": float(np.interp(0.0, s, z)),
               "z0_center_theory": float(steady_drum_profile(0.0, om, p["s0"], p["mu"], p["beta"])),
               "asymmetry": float(np.max(np.abs(z - z[::-1])) / max(z.max(), 1e-300))}
        if regime == "steady":
            eq2 = _drum_eq(p, om)
            f2, _ = run_drum(eq2, drum_state(eq2, p["dx"] * p["check_dx_factor"], p["init"]),
                             0.0, p["t_end"], p)
            z2 = np.interp(s, f2.grid.axes_coords[0], f2[0].data)
            rec["grid_change"] = float(np.max(np.abs(z - z2)))
            err = max(err, rec["grid_change"])
        profiles.append(rec)
    path = ctx.figure_path("drum4.png")
    if path is not None:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(6.5, 4.5))
        for i, r in enumerate(profiles):
            ls = "-" if r["regime"] == "steady" else "-."
            ax.plot(r["s"], r["z0"], ls, color=f"C{i}",
                    label=f"Ω={r['omega']:g} ({r['regime']}{'' if r['regime'] == 'steady' else ', time mean'})")
            ax.plot(r["s"], r["z0_theory"], ":", color=f"C{i}")
        ax.set_xlabel("s")
        ax.set_ylabel("$z_0$")
        ax.set_title("drum profiles (dotted: Eq. (jj) with full f)", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return {"profiles": profiles, "omegas": [r["omega"] for r in profiles],
            "regimes": [r["regime"] for r in profiles], "error_estimate": err}
