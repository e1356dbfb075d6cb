"""Sec. V: Couette flow with the boundary stress ODE (2D), and 3D vertical-plate shear.

Scenes: couette, couette-stress (Fig. SW), couette-bifurcation (Fig. bifurc), shear-3d.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..couette import BDF_ATOL, CouetteLogPDE, CouettePDE
from ..errors import ParameterError
from ..runner import initial_state_or, run_info, simulate
from .registry import scene

_COUETTE_PAPER = dict(S0=0.1, Gamma=0.01)


def _couette_class(p):
    """form="log": w = ln(1−ρ) (CouetteLogPDE, fast with BDF at small Γ); "u": u = 1−ρ
    (CouettePDE); "auto": log for the scipy solvers, u for the explicit ones."""
    form = p.get("form", "auto")
    if form == "auto":
        form = "log" if p["solver"] in ("scipy", "scipy-continuous") else "u"
    if form not in ("u", "log"):
        raise ParameterError(f"form={form!r} must be 'auto', 'u' or 'log'")
    return CouetteLogPDE if form == "log" else CouettePDE


def _couette_eq_grid(p, W=None):
    cls = _couette_class(p)
    eq = cls(W=p["W"] if W is None else W, S0=p["S0"], Gamma=p["Gamma"], eta=p["eta"])
    L = p["L"] if p["L"] > 0 else math.ceil(eq.required_length(1e-8))
    grid = eq.make_grid(L, p["dz"])
    eq.check_length(grid)
    return eq, grid


def _solver_kwargs(p, eq=None, grid=None):
    if p["solver"] in ("scipy", "scipy-continuous"):
        # u form: pure relative tolerance (BDF_ATOL); log form: absolute on w = relative on u
        log = eq is not None and isinstance(eq, CouetteLogPDE)
        return dict(solver=p["solver"], method="BDF", rtol=p["rtol"],
                    atol=p["rtol"] if log else BDF_ATOL)
    if p["solver"] == "runge-kutta-adaptive":
        return dict(solver="runge-kutta", adaptive=True, tolerance=p["rtol"], dt=1e-3)
    dt = p["dt"] if p["dt"] > 0 else 0.4 * p["dz"] ** 2
    if eq is not None:
        eq.check_dt(dt, grid, p["solver"])
    return dict(solver=p["solver"], dt=dt)


def _run_couette(p, ctx, *, dz=None, store=True):
    """One Couette run; returns (eq, grid, final state, tracker summary, tracker)."""
    from trackers.stick_slip import StickSlipTracker

    q = dict(p)
    if dz is not None:
        q["dz"] = dz
    eq, grid = _couette_eq_grid(q)
    state = eq.make_initial_state(grid, kind=q["init"], S=q["S_init"] if q["init"] == "solid" else None)
    if store:
        state = initial_state_or(ctx, state)  # continuation sweeps (pde-granular sweep)
    tr = StickSlipTracker.for_model(eq, interrupts=q["sample"], transient=q["transient"])
    final, info = simulate(eq, state, t_end=q["t_end"], trackers=[tr],
                           storage=ctx.out if store else None,
                           info=run_info(ctx.scene_name, p) if store else None,
                           quiet=True if not store else ctx.quiet, **_solver_kwargs(q, eq, grid))
    return eq, grid, final, tr.summary(), tr


_COUETTE_DEFAULTS = dict(W=2.0, S0=0.1, Gamma=0.01, eta=0.0, L=0.0, dz=0.25, t_end=2000.0,
                         sample=0.25, transient=0.5, solver="scipy-continuous", rtol=1e-7,
                         dt=0.0, init="solid", S_init=1.0, error_run=True, form="auto")


@scene("couette", "Couette flow with the boundary-stress ODE: sliding or stick-slip at pulling speed W",
       defaults=_COUETTE_DEFAULTS, quick=dict(dz=0.5, t_end=700.0),
       figure="Figs. shear, oscill",
       caption="Fig. shear: profiles ρ(z), V(z) for S0=0.1, Γ=0.01, W=5. Fig. oscill: "
               "relaxation oscillations of σxz and V(0) for S0=0.1, Γ=0.01, W=2.",
       paper="stationary near-surface shear flow at large W, equal to Eq. (dip) with "
             "δ=S²−S0²; relaxation (stick-slip) oscillations at small W (W=2)")
def couette(p, ctx):
    from ..theory.couette import couette_stationary_profile, couette_stationary_stress

    t0 = time.perf_counter()
    eq, grid, final, s, tr = _run_couette(p, ctx)
    wall = time.perf_counter() - t0
    res = {"regime": s["regime"], "S_mean": s["S_mean"], "V0_min": s["V0_min"],
           "V0_max": s["V0_max"], "S_min": s["S_min"], "S_max": s["S_max"],
           "L": -grid.axes_bounds[0][0], "wall_time_s": wall}
    z = grid.axes_coords[0]
    S_th = couette_stationary_stress(p["W"], p["S0"]) if p["W"] > 0 else math.nan
    if s["regime"] == "steady":
        res["S_stationary_theory"] = S_th
        err = abs(s["S_mean"] - S_th)
        res["error_estimate"] = err
        res["error_note"] = "|S_mean − exact stationary S(W)| (discretisation dz, depth L, tolerance)"
    else:
        res["period"] = s["period"]
        res["n_periods"] = s["n_periods"]
        res["V0_extrema"] = s["V0_extrema"][:40]
        err = math.nan
        if p["error_run"]:
            # 2nd order in dz: error(dz) ≈ |X(dz) − X(2dz)| / 3 (Richardson); depth L:
            # |X(2dz, L) − X(2dz, 1.5L)| (the slip fronts reach deep into the layer)
            L = -grid.axes_bounds[0][0]
            _, _, _, s2, _ = _run_couette(p, ctx, dz=2 * p["dz"], store=False)
            _, _, _, s3, _ = _run_couette(dict(p, L=1.5 * L), ctx, dz=2 * p["dz"], store=False)
            keys = ("period", "V0_max", "S_mean")
            errs = {k: abs(s[k] - s2[k]) / 3 + abs(s2[k] - s3[k]) for k in keys}
            res["error_details"] = {"dz": {k: abs(s[k] - s2[k]) / 3 for k in keys},
                                    "L": {k: abs(s2[k] - s3[k]) for k in keys}}
            err = errs["period"] / s["period"] if s["period"] == s["period"] else math.nan
            res["error_note"] = ("relative error of the period: Richardson from a run at 2·dz "
                                 "plus the change with 1.5·L")
        res["error_estimate"] = err
    path = ctx.figure_path("couette_profiles.png")
    if path is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(8, 3.5))
        ax[0].plot(z, eq.rho(final), label="simulation")
        ax[1].plot(z, eq.velocity_profile(final), label="simulation")
        if s["regime"] == "steady":
            ax[0].plot(z, couette_stationary_profile(z, S_th, p["S0"]), "--", label="Eq. (dip)")
        ax[0].set(xlabel="z", ylabel="ρ", xlim=(max(z[0], -40), 0))
        ax[1].set(xlabel="z", ylabel="V", xlim=(max(z[0], -40), 0))
        ax[0].legend()
        fig.suptitle(f"Couette flow, W={p['W']:g}, S0={p['S0']:g}, Γ={p['Gamma']:g} (t={p['t_end']:g})")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        path2 = ctx.figure_path("couette_timeseries.png")
        fig, ax = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        ax[0].plot(tr.times, tr.S)
        ax[0].set_ylabel("S")
        ax[1].plot(tr.times, tr.V0)
        ax[1].set(xlabel="t", ylabel="V(0)")
        fig.suptitle(f"W={p['W']:g}: {s['regime']}")
        fig.tight_layout()
        fig.savefig(path2, dpi=120)
        plt.close(fig)
    return res


# ----------------------------------------------------------------- sweeps (shared)
_SWEEP_CACHE: dict = {}
_SWEEP_KEYS = ("S0", "Gamma", "eta", "L", "dz", "W_min", "W_max", "W_step", "t_end", "sample",
               "transient", "solver", "rtol", "dt", "S_init", "form")


def _sweep(p, ctx):
    """W swept up then down with continuation; per W: regime, extrema of V0, S mean.

    Memoised per process on the parameters, so couette-stress and couette-bifurcation
    (same sweep) share one computation in a `reproduce` run.
    """
    key = tuple(p[k] for k in _SWEEP_KEYS)
    reused = key in _SWEEP_CACHE
    if not reused:
        t0 = time.perf_counter()
        result = _sweep_compute(p, ctx)
        _SWEEP_CACHE[key] = (result, time.perf_counter() - t0)
    result, wall = _SWEEP_CACHE[key]
    return result, {"sweep_wall_time_s": wall, "sweep_shared": reused}


def _with_sweep_cost(res, cost, t_start):
    """Report the sweep's cost: a scene that reused the other scene's sweep still
    reports what the sweep took (its own time plus the shared sweep's)."""
    res.update(cost)
    own = time.perf_counter() - t_start
    res["wall_time_s"] = own + (cost["sweep_wall_time_s"] if cost["sweep_shared"] else 0.0)
    return res


def _sweep_compute(p, ctx):
    from trackers.stick_slip import StickSlipTracker

    Ws = np.round(np.arange(p["W_min"], p["W_max"] + 1e-9, p["W_step"]), 10)
    q = dict(p, W=float(Ws.max()), L=p["L"])
    eq0, grid = _couette_eq_grid(q)
    out = {}
    for direction, seq in (("up", Ws), ("down", Ws[::-1])):
        state = None
        rows = []
        for W in seq:
            eq = _couette_class(p)(W=float(W), S0=p["S0"], Gamma=p["Gamma"], eta=p["eta"])
            if state is None:
                state = (eq.make_initial_state(grid, S=p["S_init"]) if direction == "up"
                         else eq.make_initial_state(grid, kind="stationary"))
            tr = StickSlipTracker.for_model(eq, interrupts=p["sample"], transient=p["transient"])
            state, _ = simulate(eq, state, t_end=p["t_end"], trackers=[tr], quiet=True,
                                **_solver_kwargs(p, eq, grid))
            s = tr.summary()
            ext = s["V0_extrema"] if s["regime"] != "steady" else [s["V0_mean"]]
            rows.append(dict(W=float(W), regime=s["regime"], S_mean=s["S_mean"],
                             S_min=s["S_min"], S_max=s["S_max"], V0_min=s["V0_min"],
                             V0_max=s["V0_max"], V0_extrema=[float(x) for x in ext[:60]],
                             period=s["period"]))
        out[direction] = sorted(rows, key=lambda r: r["W"])
    return Ws, out, grid


_SWEEP_DEFAULTS = dict(S0=0.1, Gamma=0.01, eta=0.0, L=0.0, dz=0.25, W_min=1.0, W_max=5.0,
                       W_step=0.1, t_end=1500.0, sample=0.25, transient=0.5,
                       solver="scipy-continuous", rtol=1e-7, dt=0.0, S_init=1.0, form="auto")
_SWEEP_QUICK = dict(dz=0.5, W_min=2.0, W_max=4.25, W_step=0.25, t_end=600.0)  # t_end: run time per W


def _oscillating(r):
    return r["regime"] in ("stick-slip", "growing")


def hopf_point(S0=0.1, Gamma=0.01, L=60.0, dz=0.25, W_bracket=(1.5, 6.0)):
    """W where the discrete stationary sliding state loses linear stability (largest
    real part of the eigenvalues of the reduced Jacobian crosses 0; brentq in W).

    The steady state is found by Newton (scipy.optimize.root, exact Jacobian) from Eq.
    (dip); an independent check of the lower edge of the bistable range.
    """
    from scipy.optimize import brentq, root

    def growth(W):
        eq = CouettePDE(W=W, S0=S0, Gamma=Gamma)
        grid = eq.make_grid(L, dz)
        st = eq.make_initial_state(grid, kind="stationary")
        f = eq.make_reduced_rhs(st)
        J = eq.make_reduced_jacobian(st)
        sol = root(lambda y: f(0, y), eq.compress(st.data), jac=lambda y: J(0, y).toarray(),
                   method="hybr", tol=1e-13)
        lam = np.linalg.eigvals(J(0, sol.x).toarray())
        return float(lam.real.max())

    a, b = W_bracket
    ga, gb = growth(a), growth(b)
    if not (ga > 0 > gb):
        return math.nan
    return brentq(growth, a, b, xtol=1e-4)


@scene("couette-bifurcation", "Fig. bifurc: extrema of V(0) vs W, swept up and down with continuation",
       defaults=_SWEEP_DEFAULTS, quick=_SWEEP_QUICK, figure="Fig. bifurc",
       caption="Bifurcation diagram from stationary shear flow to relaxation oscillations: "
               "extrema of V(t) vs W for S0=0.1, Γ=0.01. Periodic oscillations coexist "
               "with steady sliding for 2.6<W<3.6.",
       paper="subcritical transition with hysteresis; oscillations coexist with sliding for 2.6 < W < 3.6")
def couette_bifurcation(p, ctx):
    t_start = time.perf_counter()
    (Ws, out, grid), cost = _sweep(p, ctx)
    up, down = out["up"], out["down"]
    # upper edge: the largest W still oscillating on the way up; lower edge: the
    # smallest W still sliding on the way down
    osc_up = [r["W"] for r in up if _oscillating(r)]
    steady_down = [r["W"] for r in down if r["regime"] in ("steady", "decaying")]
    W_high = max(osc_up) if osc_up else math.nan
    low_candidates = []
    for r in sorted(down, key=lambda r: -r["W"]):
        if r["regime"] in ("steady", "decaying"):
            low_candidates.append(r["W"])
        else:
            break
    W_low = min(low_candidates) if low_candidates else math.nan
    W_hopf = hopf_point(p["S0"], p["Gamma"], L=-grid.axes_bounds[0][0], dz=p["dz"])
    res = {"W": Ws.tolist(),
           "V0_extrema_up": [r["V0_extrema"] for r in up],
           "V0_extrema_down": [r["V0_extrema"] for r in down],
           "regime_up": [r["regime"] for r in up], "regime_down": [r["regime"] for r in down],
           "W_bistable_low": W_low, "W_bistable_high": W_high,
           "W_hopf_linear": W_hopf,
           "W_bistable_paper": [2.6, 3.6],
           "error_estimate": p["W_step"] / 2,
           "error_note": "edges resolved to ±W_step/2; W_hopf_linear (eigenvalues of the "
                         "discrete steady state) is the exact lower edge of the discrete model"}
    path = ctx.figure_path("couette_bifurcation.png")
    if path is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4))
        for rows, m, c, lab in ((up, "o", "C0", "W increasing"), (down, "x", "C3", "W decreasing")):
            for i, r in enumerate(rows):
                ax.plot([r["W"]] * len(r["V0_extrema"]), r["V0_extrema"], m, color=c, ms=4,
                        label=lab if i == 0 else None)
        if W_hopf == W_hopf:
            ax.axvline(W_hopf, ls=":", color="k", label=f"linear instability W={W_hopf:.3f}")
        ax.axvspan(2.6, 3.6, color="0.9", label="paper: bistable 2.6–3.6")
        ax.set(xlabel="W", ylabel="extrema of V(0,t)", yscale="symlog")
        ax.legend(fontsize=7, loc="center left")
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return _with_sweep_cost(res, cost, t_start)


@scene("couette-stress", "Fig. SW: boundary stress S vs pulling speed W, simulations vs exact curve",
       defaults=_SWEEP_DEFAULTS, quick=_SWEEP_QUICK, figure="Fig. SW",
       caption="Dependence of the normalized shear stress S on the pulling speed W for "
               "S0=0.1, Γ=0.01 (circles); solid line: solution (lvl) for stationary flow.",
       paper="S decreases with W towards √(½+S0²)=0.714; non-unique because of the "
             "hysteretic stick-slip/sliding transition; 'weak dependence down to W≈0.5' "
             "(NOTES.md item 1: only for W ≳ 3)")
def couette_stress(p, ctx):
    from ..theory.couette import couette_asymptote_stress, couette_stationary_stress

    t_start = time.perf_counter()
    (Ws, out, grid), cost = _sweep(p, ctx)
    S_exact = couette_stationary_stress(Ws, p["S0"])
    S_asym = couette_asymptote_stress(Ws, p["S0"])
    res = {"W": Ws.tolist(), "S_up": [r["S_mean"] for r in out["up"]],
           "S_down": [r["S_mean"] for r in out["down"]],
           "regime_up": [r["regime"] for r in out["up"]],
           "regime_down": [r["regime"] for r in out["down"]],
           "S_exact": S_exact.tolist(), "S_asymptote": S_asym.tolist(),
           "S_limit": math.sqrt(0.5 + p["S0"] ** 2)}
    errs = [abs(r["S_mean"] - S_exact[i]) for d in ("up", "down")
            for i, r in enumerate(out[d]) if r["regime"] == "steady"]
    res["error_estimate"] = max(errs) if errs else math.nan
    res["error_note"] = "max |S_sim − S_exact| over the steady runs"
    path = ctx.figure_path("couette_stress.png")
    if path is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        Wf = np.linspace(0.02, max(Ws.max(), 6), 300)
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(Wf, couette_stationary_stress(Wf, p["S0"]), "k-", label="exact stationary S(W)")
        ax.plot(Wf[Wf > 1.5], couette_asymptote_stress(Wf[Wf > 1.5], p["S0"]), "k--",
                label="corrected asymptote")
        ax.plot(Ws, res["S_up"], "o", mfc="none", label="simulation, W up")
        ax.plot(Ws, res["S_down"], "x", label="simulation, W down")
        ax.axhline(res["S_limit"], color="0.6", lw=0.8)
        ax.set(xlabel="W", ylabel="S (time average)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return _with_sweep_cost(res, cost, t_start)


# ----------------------------------------------------------------- 3D shear
def _gaussian_fit(s, logu):
    """Fit ln(1−ρ) = a − b s − c s² (s = distance into the solid); returns (b, c)."""
    c2, c1, _ = np.polyfit(s, logu, 2)
    return -c1, -c2


def _shear3d_run(p, dz):
    from ..vertical_shear import VerticalShearPDE

    eq = VerticalShearPDE(L=p["L"], c0=p["c0"], sigma_xy=p["sigma_xy"], phi0=p["phi0"],
                          phi1=p["phi1"], g=p["g"])
    grid = eq.make_grid(dz)
    state = eq.make_initial_state(grid)
    final, _ = simulate(eq, state, t_end=p["t_end"], solver="scipy", method="BDF",
                        rtol=1e-10, atol=1e-14, jac_sparsity=eq.jac_sparsity(state), quiet=True)
    y = grid.axes_coords[0]
    rho = final.data
    u = 1.0 - rho
    from trackers.front import level_crossing

    yf = level_crossing(y, rho, 0.5, which="last")
    mask = (y < yf) & (u < p["u_fit_max"]) & (u > p["u_fit_min"])
    if not math.isfinite(yf) or mask.sum() < 5:
        return dict(eq=eq, y=y, rho=rho, v=eq.velocity_profile(final), yf=math.nan,
                    solid=True, max_u=float(u.max()))
    s = yf - y[mask]
    b, c = _gaussian_fit(s, np.log(u[mask]))
    half = s <= s.min() + 0.5 * (s.max() - s.min())
    _, c_half = _gaussian_fit(s[half], np.log(u[mask][half]))
    v = eq.velocity_profile(final)
    bv, cv = _gaussian_fit(s, np.log(v[mask]))
    # WKB exponent −∫_y^{y_f} √(1−δ) over the same range, fitted the same way
    yy = np.linspace(yf - s.max(), yf, 4001)
    root = np.sqrt(np.maximum(1.0 - eq.delta(yy), 0.0))
    Phi = -np.concatenate([[0.0], np.cumsum(0.5 * (root[1:] + root[:-1]) * np.diff(yy))])
    Phi = Phi[-1] - Phi  # −∫_y^{y_f}
    sw = yf - yy
    win = sw >= s.min()
    _, c_wkb_exp = _gaussian_fit(sw[win], Phi[win])
    # with the first-order WKB amplitude (1−δ)^{−1/4}
    amp = -0.25 * np.log(np.maximum(1.0 - eq.delta(yy), 1e-300))
    _, c_wkb_range = _gaussian_fit(sw[win], (Phi + amp)[win])
    return dict(c_wkb_exp=c_wkb_exp, eq=eq, y=y, rho=rho, v=v, yf=yf, b=b, c=c, c_half=c_half, cv=cv,
                c_wkb_range=c_wkb_range, state=final, s_range=(float(s.min()), float(s.max())),
                rate=float(np.abs(eq.evolution_rate(final).data).max()))


@scene("shear-3d", "3D shear between vertical plates: Gaussian tail of ρ and v near the moving wall",
       defaults=dict(L=100.0, c0=2.0, sigma_xy=10.0, phi0=0.5, phi1=0.6, g=1.0, dz=0.05,
                     t_end=400.0, u_fit_min=1e-9, u_fit_max=1e-3),
       quick=dict(dz=0.1),
       figure="Sec. V B (no figure)",
       caption="1−ρ ∝ exp[√(1−δ(0)) y − δ'(0) y²/(4√(1−δ(0)))]: Gaussian correction in 3D",
       paper="Gaussian correction to the exponential velocity profile with coefficient "
             "δ'/(4√(1−δ)), independent of the shear rate to first order (no numbers)")
def shear_3d(p, ctx):
    from ..theory.couette import wkb_gaussian_coefficient

    r = _shear3d_run(p, p["dz"])
    eq = r["eq"]
    if r.get("solid"):
        # the fluidized layer did not survive: the region with δ > ½ next to the wall is
        # too thin to hold a stationary fluid layer, and the gap relaxed to solid
        return {"front_position": math.nan, "gaussian_coefficient": math.nan,
                "wkb_coefficient": math.nan, "delta_at_wall": float(eq.delta(0.0)),
                "regime": "solid", "max_fluidity": r["max_u"], "error_estimate": math.nan,
                "error_note": "no fluid layer: nothing to fit"}
    r2 = _shear3d_run(p, 2 * p["dz"])
    d_f, dd_f = float(eq.delta(r["yf"])), float(eq.ddelta(r["yf"]))
    c_wkb = wkb_gaussian_coefficient(d_f, dd_f)
    c_wall = wkb_gaussian_coefficient(float(eq.delta(0.0)), float(eq.ddelta(0.0)))
    res = {"regime": "fluidized wall layer", "front_position": r["yf"], "delta_at_front": d_f, "delta_at_wall": float(eq.delta(0.0)),
           "gaussian_coefficient": r["c"], "gaussian_coefficient_velocity": r["cv"],
           "linear_coefficient": r["b"], "linear_coefficient_wkb": math.sqrt(1 - d_f),
           "wkb_coefficient": c_wkb, "wkb_coefficient_fit_range": r["c_wkb_range"],
           "wkb_coefficient_fit_range_exponent_only": r["c_wkb_exp"],
           "wkb_coefficient_at_wall": c_wall, "fit_range_s": r["s_range"],
           "fit_range_spread": abs(r["c"] - r["c_half"]), "max_rate_final": r["rate"],
           # 2nd order in dz: Richardson error estimate from the run at 2·dz
           "error_estimate": abs(r["c"] - r2["c"]) / 3,
           "error_note": "error of gaussian_coefficient: |c(dz) − c(2dz)|/3 (Richardson)"}
    path = ctx.figure_path("shear3d_profiles.png")
    if path is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        y = r["y"]
        keep = y > -40
        fig, ax = plt.subplots(1, 3, figsize=(11, 3.5))
        ax[0].plot(y[keep], r["rho"][keep])
        ax[0].axvline(r["yf"], ls=":", color="k")
        ax[0].set(xlabel="y", ylabel="ρ")
        ax[1].plot(y[keep], r["v"][keep])
        ax[1].set(xlabel="y", ylabel="v(y) − v(−L)")
        s = r["yf"] - y
        m = (s > 0) & (1 - r["rho"] > 1e-14) & keep
        ax[2].semilogy(s[m], 1 - r["rho"][m], label="1−ρ (simulation)")
        b, c = r["b"], r["c"]
        i0 = np.argmin(np.abs(s - r["s_range"][0]))
        ref = (1 - r["rho"][i0]) * np.exp(-b * (s[m] - s[i0]) - c * (s[m] ** 2 - s[i0] ** 2))
        ax[2].semilogy(s[m], ref, "--", label=f"fit c={c:.4f}; WKB same window {r['c_wkb_range']:.4f}, "
                             f"local at front {c_wkb:.4f}")
        ax[2].set(xlabel="distance from front y_f − y", ylabel="1−ρ")
        ax[2].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return res
