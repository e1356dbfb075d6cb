"""Bifurcation analysis of the discretised models (continuation, stability, folds, Hopf).

chute-branch    the stationary OP chute branch at fixed δ through its fold h_s (Eq. hmin)
couette-branch  the Couette sliding branch against W, its Hopf point W_H, the stick-slip
                orbits continued from it, their fold W_fold: the bistable window
drum-branch     the drum's steady flow against Ω and its Hopf point Ω_c; Ω_c(s0), Ω_c(ζ0)

Every boundary is computed on the discretised model (pde_granular.continuation) on
several grids; its error estimate is Richardson's with the order measured from three
grids (ratio 2), widened by ``SAFETY`` (:func:`pde_granular.continuation.boundaries.
grid_convergence`). One-grid versions for figures: ``pde_granular.continuation.
couette_boundaries`` and ``drum_hopf``.
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis import attach_checks, check, richardson_error
from ..continuation.boundaries import (
    SAFETY,
    couette_orbit_branch,
    couette_refine_orbit_fold,
    grid_convergence,
)
from ..errors import ParameterError
from .registry import CoveragePoint, Limit, scene


def _highest_hopf_below(
    pb, u0, p_start: float, p_min: float, *, ds: float, max_steps: int, what: str
):
    """Continue `pb` from (u0, p_start) down to p_min; return the branch and its Hopf point
    of largest parameter (a RuntimeError naming the range when there is none)."""
    from ..continuation import continuation

    br = continuation(
        pb, u0, p_start, direction=-1, ds=ds, ds_max=0.3, p_min=p_min, max_steps=max_steps
    )
    hopfs = br.points("hopf")
    if not hopfs:
        raise RuntimeError(
            f"no Hopf point on {what} in [{p_min:g}, {p_start:g}] (stop: {br.stop_reason})"
        )
    return br, max(hopfs, key=lambda s: s.param)


def _save_branch(ctx, branch, name):
    if ctx.outdir is None:
        return None
    path = ctx.figure_path(name)
    return str(branch.save(path))


# ===================================================================== chute-branch
def _chute_one(delta, n, h_start, h_check, theory_lower):
    from ..continuation import continuation, newton
    from ..continuation.adapters import chute_problem
    from ..continuation.stability import leading_eigenvalues

    pb = chute_problem(delta, n)
    xi = -1.0 + (np.arange(n) + 0.5) / n
    u0 = np.interp(xi * h_start, theory_lower.z, theory_lower.rho)

    def stop(u, h):
        return "upper branch reached rho == 1" if u[-1] > 1.0 - 1e-4 else None

    br = continuation(
        pb,
        u0,
        h_start,
        direction=-1,
        ds=0.1,
        ds_max=0.5,
        p_max=h_start * (1 + 1e-9),
        max_steps=600,
        stop=stop,
    )
    fold = br.first("fold")
    out = {"branch": br, "fold": fold}
    if fold is None:
        return out
    k = fold.index
    lower = slice(0, k + 1)
    upper = slice(k + 1, len(br))
    out["lower_stable"] = bool(np.all(br.n_unstable[lower] == 0))
    # past h_c (1 < δ < 2) the continuation crosses ρ ≡ 1 (a transcritical point) onto
    # profiles with ρ > 1: those points are not part of the physical upper branch
    phys = br.observables["rho_surface"][upper] < 1.0
    out["upper_unstable_one"] = bool(np.all(br.n_unstable[upper][phys] == 1))
    # J/μ at h_check on both branches: Newton at fixed h from the nearest branch point
    for name, sl in (("lower", lower), ("upper", upper)):
        hs_ = br.param[sl]
        if hs_.size == 0 or not (hs_.min() <= h_check <= hs_.max()):
            out[f"flux_{name}"] = math.nan
            continue
        i = int(np.argmin(np.abs(hs_ - h_check))) + sl.start
        res = newton(pb, br.states[i], h_check, tol=1e-12)
        out[f"flux_{name}"] = (
            pb.measure(res.u, h_check)["flux_over_mu"] if res.converged else math.nan
        )
    lam = leading_eigenvalues(pb.J(np.ones(n), h_check), 4, method="dense" if n <= 400 else "auto")
    out["static_eigenvalue"] = float(lam[0].real)
    return out


def _minimiser_error(delta, rho_s, hs):
    """Accuracy of the surface value at the minimum of h(ρ0) (Eq. hmin): a minimiser of
    a function known to relative accuracy ε ≈ 4e-16 is determined only to
    √(2ε h_s / |h''|); h'' by central differences (flat near δ = 2, where the fold
    disappears)."""
    from ..theory import thickness_of_surface_value

    e = 1e-3 * min(rho_s, 1.0 - rho_s)
    hpp = (
        thickness_of_surface_value(rho_s + e, delta)
        - 2 * hs
        + thickness_of_surface_value(rho_s - e, delta)
    ) / e**2
    return float(max(math.sqrt(2 * 4e-16 * hs / max(abs(hpp), 1e-300)), 1e-11))


_CHUTE_COVERAGE = [
    CoveragePoint(dict(delta=0.8), quick=True, floor=1e-9, label="delta=0.8"),
    CoveragePoint(dict(delta=1.5), quick=True, floor=1e-9, label="delta=1.5 (fold below h_c)"),
    CoveragePoint(
        dict(delta=0.5 + 1e-3, n=40), quick=True, slow=True, floor=1e-9, label="delta=1/2+1e-3"
    ),
    CoveragePoint(dict(delta=1.0 - 1e-6), quick=True, floor=1e-9, label="delta=1-1e-6"),
]


@scene(
    "chute-branch",
    "stationary OP chute branch at fixed δ continued in h through its fold h_s (discretised PDE)",
    defaults=dict(delta=0.8, n=40, levels=3, h_start=0.0, h_check=0.0),
    quick=dict(n=20),
    figure="Fig. h_j",
    caption="Thickness h of the stationary flow against J/μ: the lower "
    "branch is stable, the upper (dashed) unstable; they meet at the existence limit h_s.",
    paper="h_s from Eq. (hmin); lower branch stable, upper unstable (Sec. III A)",
    time_dependent=False,
    limits=dict(
        delta=Limit(
            0.5,
            2.0,
            low_inclusive=False,
            high_inclusive=False,
            why="the fold h_s < h_c exists for 1/2 < delta < 2",
        ),
        n=Limit(8, 4000, integer=True, why="cells across the layer (coarsest grid)"),
        levels=Limit(3, 6, integer=True, why="grids n, 2n, 4n, ... for the order"),
        h_start=Limit(0.0, 200.0, why="0 = twice h_s"),
        h_check=Limit(0.0, 200.0, why="0 = automatic"),
    ),
    coverage=_CHUTE_COVERAGE,
)
def chute_branch(p, ctx):
    """error_estimate: Richardson error of the fold thickness on the finest grid with
    the order measured from the three finest grids (×2); location tolerance ~1e-20."""
    from ..theory import (
        existence_thickness,
        flux_thickness_curve,
        neutral_thickness,
        stationary_profiles,
    )

    delta = float(p["delta"])
    hs = float(existence_thickness(delta))
    hc = float(neutral_thickness(delta)) if delta > 1 else math.inf
    h_start = p["h_start"] or 2.0 * hs
    if h_start <= hs:
        raise ParameterError(f"h_start={h_start:g} must exceed h_s={hs:.6g} (delta={delta:g})")
    h_check = p["h_check"] or (0.5 * (hs + hc) if delta > 1 else 1.3 * hs)
    if not hs < h_check < min(hc, h_start):
        raise ParameterError(
            f"h_check={h_check:g} must lie in (h_s, min(h_c, h_start)) = "
            f"({hs:.6g}, {min(hc, h_start):.6g})"
        )
    ns = [int(p["n"]) * 2**k for k in range(int(p["levels"]))]
    if h_start / ns[0] > 1.0:
        raise ParameterError(
            f"n={ns[0]} too coarse: dz = h_start/n = {h_start / ns[0]:.3g} > 1 "
            f"(the model's max_dx); use n >= {math.ceil(h_start)}"
        )
    theory_lower = stationary_profiles(delta, h_start)[0]
    runs = [_chute_one(delta, n, h_start, h_check, theory_lower) for n in ns]
    if any(r["fold"] is None for r in runs):
        missing = [n for n, r in zip(ns, runs) if r["fold"] is None]
        raise RuntimeError(
            f"no fold found on the grids n={missing} (stop: {runs[0]['branch'].stop_reason})"
        )
    conv = {
        "fold_h": grid_convergence([r["fold"].param for r in runs]),
        "fold_rho_surface": grid_convergence([r["fold"].observables["rho_surface"] for r in runs]),
        "fold_flux_over_mu": grid_convergence(
            [r["fold"].observables["flux_over_mu"] for r in runs]
        ),
        "flux_over_mu_lower": grid_convergence([r["flux_lower"] for r in runs]),
        "static_eigenvalue": grid_convergence([r["static_eigenvalue"] for r in runs]),
    }
    has_upper = all(math.isfinite(r["flux_upper"]) for r in runs)
    if has_upper:
        conv["flux_over_mu_upper"] = grid_convergence([r["flux_upper"] for r in runs])
    fine = runs[-1]
    loc_tol = max(r["fold"].tolerance for r in runs)
    curve = flux_thickness_curve(delta, h_max=h_start, n=60)
    profs = stationary_profiles(delta, h_check)
    rho_s = float(curve["lower"]["rho_surface"][0])
    ref = {
        "fold_h": (hs, 1e-13 * hs, "theory.existence_thickness (Eq. hmin)"),
        "fold_rho_surface": (
            rho_s,
            _minimiser_error(delta, rho_s, hs),
            "theory.flux_thickness_curve (surface value at the fold)",
        ),
        "fold_flux_over_mu": (
            float(curve["flux_s"]),
            1e-9 * float(curve["flux_s"]),
            "theory.flux_thickness_curve (flux_s)",
        ),
        "flux_over_mu_lower": (
            float(profs[0].flux_over_mu),
            float(profs[0].error_estimate * profs[0].flux_over_mu),
            "theory.stationary_profiles (lower branch)",
        ),
        "static_eigenvalue": (
            delta - 1.0 - math.pi**2 / (4.0 * h_check**2),
            0.0,
            "λ = δ − 1 − π²/(4h²) of ρ ≡ 1",
        ),
    }
    if has_upper and len(profs) > 1:
        ref["flux_over_mu_upper"] = (
            float(profs[1].flux_over_mu),
            float(profs[1].error_estimate * profs[1].flux_over_mu),
            "theory.stationary_profiles (upper branch)",
        )
    result = {
        "fold_h": conv["fold_h"]["values"][-1],
        "fold_rho_surface": conv["fold_rho_surface"]["values"][-1],
        "fold_flux_over_mu": conv["fold_flux_over_mu"]["values"][-1],
        "flux_over_mu_lower": conv["flux_over_mu_lower"]["values"][-1],
        "flux_over_mu_upper": conv["flux_over_mu_upper"]["values"][-1] if has_upper else None,
        "static_eigenvalue": conv["static_eigenvalue"]["values"][-1],
        "h_check": h_check,
        "h_start": h_start,
        "grids_n": ns,
        "grid_spacing_at_fold": [r["fold"].param / n for r, n in zip(runs, ns)],
        "convergence": {k: {kk: vv for kk, vv in c.items()} for k, c in conv.items()},
        "measured_order_fold_h": conv["fold_h"]["order"],
        "fold_h_theory": hs,
        "h_c": hc if math.isfinite(hc) else None,
        "lower_branch_stable": all(r["lower_stable"] for r in runs),
        "upper_branch_unstable": all(r["upper_unstable_one"] for r in runs),
        "branch": fine["branch"].to_dict(),
        "error_estimate": conv["fold_h"]["error"] + loc_tol,
    }
    recs = []
    for key, (refv, referr, src) in ref.items():
        err = conv[key]["error"] + (loc_tol if key == "fold_h" else 0.0)
        result[f"{key}_error_estimate"] = err
        recs.append(
            check(
                key,
                result[key],
                refv,
                err,
                reference_error=referr,
                source=src,
                floor=1e-9 * max(1.0, abs(refv)),
            )
        )
    stab_reason = (
        ""
        if (result["lower_branch_stable"] and result["upper_branch_unstable"])
        else "stability along the branch is not lower-stable / upper-one-unstable"
    )
    recs.append(
        check(
            "upper_branch_unstable_count",
            1.0 if result["upper_branch_unstable"] else 0.0,
            1.0,
            0.0,
            source="Sec. III A: lower branch stable, upper unstable",
            reason=stab_reason,
        )
    )
    attach_checks(result, *recs)
    br = fine["branch"]
    fold = fine["fold"]
    result["branch_file"] = _save_branch(ctx, br, "chute_branch.h5")

    def draw(fig, ax):
        J = br.observables["flux_over_mu"]
        st = br.stable
        ax.plot(
            np.where(st, J, np.nan),
            np.where(st, br.param, np.nan),
            "C0-",
            label="stable (discrete)",
        )
        ax.plot(
            np.where(~st, J, np.nan),
            np.where(~st, br.param, np.nan),
            "C0--",
            label="unstable (discrete)",
        )
        for part in ("lower", "upper"):
            c = curve.get(part)
            if c is not None:
                ax.plot(
                    c["flux_over_mu"],
                    c["h"],
                    "k:",
                    lw=1,
                    label="theory" if part == "lower" else None,
                )
        ax.plot(
            [fold.observables["flux_over_mu"]],
            [fold.param],
            "ro",
            ms=4,
            label=f"fold h={fold.param:.6f} (h_s={hs:.6f})",
        )
        ax.set(
            xlabel=r"$J/\mu$  ($l^3$)",
            ylabel="layer thickness h (l)",
            title=f"chute branch, δ={delta:g}, n={ns[-1]}",
        )
        ax.legend(fontsize=7)

    ctx.save_figure("chute_branch.png", draw)
    return result


# ===================================================================== couette-branch
_COUETTE_COVERAGE = [
    CoveragePoint(dict(orbit_levels=0), quick=True, floor=1e-4, label="S0=0.1, Gamma=0.01"),
    CoveragePoint(dict(Gamma=1e-3, orbit_levels=0), quick=True, floor=1e-4, label="Gamma=1e-3"),
    CoveragePoint(dict(S0=0.2, orbit_levels=0), quick=True, floor=1e-4, label="S0=0.2"),
    CoveragePoint(
        dict(),
        quick=False,
        slow=True,
        floor=1e-4,
        label="S0=0.1, Gamma=0.01 with the orbit fold on 4 grids",
    ),
]

#: the time-stepping sweep of the couette-bifurcation scene (dz = 0.25, W step 0.1,
#: t = 1500 per W): stick-slip up to W = 3.6 on the way up, decaying at 3.7; on the way
#: down steady to 3.0 and stick-slip from 2.9 (the lower edge 2.88-3.0 with other sweeps)
_SWEEP_HIGH, _SWEEP_HIGH_ERR = 3.65, 0.05
#: the couette-bifurcation scene's result keys (time-stepping sweeps up and down in W)
_SWEEP_VALUES = {
    "full (dz=0.25, W_step=0.1, t_end=1500)": {
        "W_bistable_low": 3.0,
        "W_bistable_high": 3.6,
        "W_sliding_edge": 2.95,
        "error_estimate": 0.05,
    },
    "quick (dz=0.5, W_step=0.25, t_end=600)": {
        "W_bistable_low": 3.0,
        "W_bistable_high": 3.5,
        "W_sliding_edge": 2.875,
        "error_estimate": 0.125,
    },
}


def _strip_orbits(branch):
    """The branch without the in-memory PeriodicOrbit objects (for HDF5 and JSON)."""
    import dataclasses

    info = {k: v for k, v in branch.info.items() if k != "orbits"}
    return dataclasses.replace(branch, info=info)


def _couette_orbits(p, W_H_coarse, S0, Gamma, L, order_hopf=None):
    """Orbit branch on the coarsest orbit grid, its fold refined on the finer ones, the
    integration-tolerance and depth checks; returns a dict of results. With two orbit
    grids the order of W_fold cannot be measured: the Richardson estimate then uses
    `order_hopf`, the order measured for W_H on three grids of the same discretisation
    (the same second-order stencil)."""
    levels = int(p["orbit_levels"])
    odzs = [p["orbit_dz"] / 2**k for k in range(levels)]
    rtol = p["orbit_rtol"]
    ob, hl = couette_orbit_branch(S0, Gamma, L, odzs[0], W_H_coarse, rtol=rtol)
    f0 = ob.first("orbit-fold")
    # criticality: the first orbits lie where the steady state is stable (W > W_H) and
    # are unstable -> subcritical; on the unstable side (W < W_H) and stable -> super
    first_side = float(ob.param[1] - hl.param) if len(ob) > 1 else float(ob.param[0] - hl.param)
    crit = "subcritical" if first_side > 0 else "supercritical"
    out = {
        "orbit_branch": ob,
        "criticality": crit,
        "orbit_hopf_W_coarse": hl.param,
        "first_orbits_unstable": bool(ob.n_unstable[0] >= 1),
        "orbit_grids_dz": odzs,
    }
    if f0 is None:
        out["orbit_fold"] = None
        out["orbit_note"] = f"no orbit fold found (stop: {ob.stop_reason})"
        return out
    folds = [f0]
    prev, pdz = f0, odzs[0]
    methods = ["continuation"]
    for dz in odzs[1:]:
        method = "period" if dz < p["orbit_period_method_dz"] else "continuation"
        methods.append(method)
        f = couette_refine_orbit_fold(S0, Gamma, L, dz, prev, L, pdz, rtol=rtol, method=method)
        folds.append(f)
        prev, pdz = f, dz
    Wf = [f.param for f in folds]
    Tf = [2 * math.pi / f.frequency for f in folds]
    out.update(
        orbit_fold_W_grids=Wf,
        orbit_fold_period_grids=Tf,
        orbit_fold=folds[-1],
        orbit_fold_methods=methods,
        orbit_fold_tolerances=[f.tolerance for f in folds],
    )
    if len(Wf) >= 3:
        cW, cT = grid_convergence(Wf), grid_convergence(Tf)
        out.update(conv_W=cW, conv_T=cT, grid_err_W=cW["error"], grid_err_T=cT["error"])
    elif len(Wf) == 2 and order_hopf:
        eW = richardson_error(Wf[0], Wf[1], order_hopf, safety=SAFETY)
        eT = richardson_error(Tf[0], Tf[1], order_hopf, safety=SAFETY)
        out.update(
            grid_err_W=eW,
            grid_err_T=eT,
            orbit_fold_order_source="order of W_H measured on three grids (same stencil)",
            orbit_note=f"two orbit grids: Richardson with the order {order_hopf:.3f} "
            "measured for W_H (x2); the fold's own order needs orbit_levels >= 3",
        )
    elif len(Wf) == 2:  # no order at all: the whole last difference (> the error for p > 1)
        out.update(
            grid_err_W=abs(Wf[1] - Wf[0]),
            grid_err_T=abs(Tf[1] - Tf[0]),
            orbit_note="two orbit grids: error = last difference, order not measured",
        )
    else:
        out.update(
            grid_err_W=None,
            grid_err_T=None,
            orbit_note="one orbit grid: no grid error estimate (run with orbit_levels >= 2)",
        )
    if p["orbit_checks"] and levels >= 1:
        # integration tolerance: the coarsest fold again with rtol/10
        fr = couette_refine_orbit_fold(S0, Gamma, L, odzs[0], f0, L, odzs[0], rtol=rtol / 10)
        # depth of the layer: the whole orbit branch at L·L_factor on the coarsest grid
        obL, _ = couette_orbit_branch(S0, Gamma, L * p["L_factor"], odzs[0], W_H_coarse, rtol=rtol)
        fL = obL.first("orbit-fold")
        out.update(
            rtol_err_W=abs(fr.param - f0.param),
            rtol_err_T=abs(2 * math.pi / fr.frequency - Tf[0]),
            depth_err_W=abs(fL.param - f0.param) if fL else math.nan,
            depth_err_T=abs(2 * math.pi / fL.frequency - Tf[0]) if fL else math.nan,
        )
    return out


@scene(
    "couette-branch",
    "Couette sliding branch against W: Hopf point W_H, stick-slip orbit fold, bistable window",
    defaults=dict(
        S0=0.1,
        Gamma=0.01,
        L=40.0,
        dz=0.5,
        levels=3,
        W_start=5.0,
        W_min=2.0,
        L_factor=1.5,
        orbit_dz=1.0,
        orbit_levels=4,
        orbit_rtol=1e-8,
        orbit_checks=True,
        orbit_period_method_dz=0.2,
    ),
    # quick: the fold on the orbit grids dz = 1 (continuation from W_H) and 0.5 (at fixed
    # periods by Newton-Krylov, plain flows only; it agrees with the continuation through
    # the fold to 2.2e-7), integrated at rtol 1e-7 (the folds move by 1.5e-7 and 2e-9
    # against rtol 1e-8: 4e4 times below the grid estimate); half the CPU time of
    # rtol 1e-8 with continuation on both grids
    quick=dict(orbit_levels=2, orbit_checks=False, orbit_period_method_dz=0.6, orbit_rtol=1e-7),
    figure="Fig. bifurc",
    caption="Sliding branch S(W) with its stability; the Hopf point "
    "W_H is the lower edge of the bistable range. The periodic (stick-slip) orbits: the "
    "maximum and minimum of S along each orbit, unstable from W_H to the orbit fold, "
    "stable past it; the continuation stops a few steps past the fold, so the stable "
    "branch is drawn only near it (it continues to lower W).",
    paper="subcritical transition; oscillations coexist with sliding for 2.6 < W < 3.6",
    time_dependent=False,
    limits=dict(
        S0=Limit(0.0, 1.0),
        Gamma=Limit(0.0, 10.0, low_inclusive=False),
        L=Limit(10.0, 1000.0),
        dz=Limit(0.0, 1.0, low_inclusive=False),
        levels=Limit(3, 5, integer=True),
        W_start=Limit(0.5, 50.0),
        W_min=Limit(0.1, 50.0),
        L_factor=Limit(1.0, 4.0, low_inclusive=False),
        orbit_dz=Limit(
            0.0, 2.0, low_inclusive=False, why="coarsest grid of the periodic-orbit continuation"
        ),
        orbit_levels=Limit(
            0, 4, integer=True, why="orbit grids orbit_dz, orbit_dz/2, ... (0: no orbits)"
        ),
        orbit_rtol=Limit(1e-12, 1e-5, why="integration tolerance of the shooting"),
        orbit_period_method_dz=Limit(
            0.0,
            2.0,
            why="orbit grids finer than this locate the fold at fixed periods by "
            "Newton-Krylov (no monodromy matrix)",
        ),
    ),
    coverage=_COUETTE_COVERAGE,
)
def couette_branch(p, ctx):
    """error_estimate: Richardson error of W_H in dz (order measured from three grids,
    ×2) plus |W_H(L·L_factor) − W_H(L)| on the coarsest grid (the depth of the layer).

    Periodic orbits (orbit_levels > 0): the stick-slip orbits are continued from the
    Hopf point on the grid orbit_dz by shooting (:mod:`pde_granular.continuation.periodic`),
    their fold W_fold refined on orbit_dz/2, orbit_dz/4, ... (grids finer than
    orbit_period_method_dz at fixed periods by Newton–Krylov); bistable_window =
    [W_H, W_fold] with errors (W_fold: Richardson with the order measured on the three
    finest orbit grids ×2 — with two orbit grids (quick) the order measured for W_H —
    plus the change with rtol/10 and with L·L_factor on the coarsest orbit grid when
    orbit_checks, plus the location tolerances)."""
    from ..continuation.adapters import couette_problem
    from ..continuation.bifurcations import hopf_in_parameter
    from ..continuation.periodic import orbit_branch_dict

    if not p["W_min"] < p["W_start"]:
        raise ParameterError(f"need W_min={p['W_min']:g} < W_start={p['W_start']:g}")
    S0, Gamma, L = p["S0"], p["Gamma"], p["L"]
    dzs = [p["dz"] / 2**k for k in range(int(p["levels"]))]
    pb, _grid, start = couette_problem(S0, Gamma, L, dzs[0])
    br, h0 = _highest_hopf_below(
        pb,
        start(p["W_start"]),
        p["W_start"],
        p["W_min"],
        ds=0.1,
        max_steps=400,
        what="the sliding branch (W)",
    )
    Ws, freqs, tols = [h0.param], [h0.frequency], [h0.tolerance]
    for dz in dzs[1:]:
        pbf, _, startf = couette_problem(S0, Gamma, L, dz)
        hp = hopf_in_parameter(pbf, startf(Ws[-1]), Ws[-1] - 0.05, Ws[-1] + 0.05)
        Ws.append(hp.param), freqs.append(hp.frequency), tols.append(hp.tolerance)
    pbL, _, startL = couette_problem(S0, Gamma, L * p["L_factor"], dzs[0])
    hL = hopf_in_parameter(pbL, startL(Ws[0]), Ws[0] - 0.05, Ws[0] + 0.05)
    cW, cf = grid_convergence(Ws), grid_convergence(freqs)
    L_err_W, L_err_f = abs(hL.param - Ws[0]), abs(hL.frequency - freqs[0])
    err_W = cW["error"] + L_err_W + max(tols)
    err_f = cf["error"] + L_err_f + 1e-9
    # an independent computation of the same discrete Hopf point (coarsest grid):
    # scipy's hybrid Newton, dense eigenvalues, brentq to 1e-4 in W
    from .shear import hopf_point

    W_ref = hopf_point(S0, Gamma, L=L, dz=dzs[0], W_bracket=(Ws[0] - 0.2, Ws[0] + 0.2))
    result = {
        "hopf_W": Ws[-1],
        "hopf_frequency": freqs[-1],
        "hopf_period": 2 * math.pi / freqs[-1],
        "hopf_W_error_estimate": err_W,
        "hopf_frequency_error_estimate": err_f,
        "hopf_W_coarsest": Ws[0],
        "hopf_W_depth_check": hL.param,
        "grids_dz": dzs,
        "convergence": {"hopf_W": cW, "hopf_frequency": cf},
        "measured_order_hopf_W": cW["order"],
        "stress_at_hopf": h0.observables["S"],
        "bistable_window": None,
        "bistable_window_note": "orbits not computed (orbit_levels=0); the lower edge is hopf_W "
        "(the steady branch is stable for W > W_H); paper: 2.6–3.6",
        "W_bistable_paper": [2.6, 3.6],
        "branch": br.to_dict(),
        "error_estimate": err_W,
    }
    recs = [
        check(
            "hopf_W_coarsest",
            Ws[0],
            W_ref,
            tols[0],
            reference_error=1e-4,
            source="scenes.shear.hopf_point (same grid; brentq xtol 1e-4)",
            floor=1e-4,
        )
    ]
    orb = None
    if int(p["orbit_levels"]) > 0:
        orb = _couette_orbits(p, Ws[0], S0, Gamma, L, order_hopf=cW["order"])
        fold = orb.get("orbit_fold")
        result.update(
            criticality=orb["criticality"],
            first_orbits_unstable=orb["first_orbits_unstable"],
            orbit_grids_dz=orb["orbit_grids_dz"],
            orbit_branch=orbit_branch_dict(orb["orbit_branch"]),
        )
        if fold is not None:
            Wf, Tf = orb["orbit_fold_W_grids"], orb["orbit_fold_period_grids"]
            extra = [orb.get(k, 0.0) for k in ("rtol_err_W", "depth_err_W")]
            err_fold = (
                orb["grid_err_W"] + sum(extra) + max(orb["orbit_fold_tolerances"])
                if orb["grid_err_W"] is not None
                else None
            )
            err_T = (
                orb["grid_err_T"] + orb.get("rtol_err_T", 0.0) + orb.get("depth_err_T", 0.0)
                if orb["grid_err_T"] is not None
                else None
            )
            result.update(
                orbit_fold_W=Wf[-1],
                orbit_fold_W_error_estimate=err_fold,
                orbit_fold_period=Tf[-1],
                orbit_fold_period_error_estimate=err_T,
                orbit_fold_W_grids=Wf,
                orbit_fold_period_grids=Tf,
                orbit_fold_methods=orb["orbit_fold_methods"],
                orbit_fold_tolerances=orb["orbit_fold_tolerances"],
                orbit_fold_convergence={"W": orb.get("conv_W"), "period": orb.get("conv_T")},
                measured_order_orbit_fold_W=(orb.get("conv_W") or {}).get("order"),
                orbit_fold_error_parts={
                    k: orb.get(k) for k in ("grid_err_W", "rtol_err_W", "depth_err_W")
                },
                bistable_window=[Ws[-1], Wf[-1]],
                bistable_window_error=[err_W, err_fold],
                bistable_window_note="[W_H, W_fold]: the sliding state is stable for W > W_H; "
                "the subcritical Hopf point sheds unstable orbits that "
                "turn at the fold W_fold into the stable stick-slip cycle",
                W_bistable_sweep=_SWEEP_VALUES,
                orbit_fold_note=orb.get("orbit_note", ""),
                orbit_fold_order_source=orb.get(
                    "orbit_fold_order_source", "measured on the three finest orbit grids"
                ),
            )
            reason = "" if err_fold is not None else orb.get("orbit_note", "no grid error")
            recs.append(
                check(
                    "orbit_fold_W_vs_sweep",
                    Wf[-1],
                    _SWEEP_HIGH,
                    err_fold if err_fold is not None else 0.0,
                    reference_error=_SWEEP_HIGH_ERR,
                    source="couette-bifurcation sweep (dz=0.25, W step 0.1: "
                    "stick-slip at 3.6, decaying at 3.7)",
                    reason=reason,
                    floor=1e-4,
                )
            )
        else:
            result["bistable_window_note"] = orb.get("orbit_note")
    attach_checks(result, *recs)
    result["branch_file"] = _save_branch(ctx, br, "couette_branch.h5")
    if orb is not None:
        result["orbit_branch_file"] = _save_branch(
            ctx, _strip_orbits(orb["orbit_branch"]), "couette_orbit_branch.h5"
        )

    def draw(fig, ax):
        st = br.stable
        S = br.observables["S"]
        ax.plot(np.where(st, br.param, np.nan), np.where(st, S, np.nan), "C0-", label="stable")
        un = ~st | np.concatenate([~st[1:], [False]])  # drawn from the last stable point
        ax.plot(np.where(un, br.param, np.nan), np.where(un, S, np.nan), "C3--", label="unstable")
        ax.axvline(Ws[-1], color="k", ls=":", label=f"Hopf W_H={Ws[-1]:.5f}")
        ax.axvspan(2.6, 3.6, color="0.9", label="paper: bistable 2.6–3.6")
        if orb is not None:
            ob = orb["orbit_branch"]
            ost = ob.stable
            # the continuation stops a few steps past the orbit fold: the stable
            # stick-slip branch is drawn only there (it continues to lower W)
            n_past = int(np.sum(ost))
            for key_ in ("S_max", "S_min"):
                v_ = ob.observables[key_]
                ax.plot(
                    np.where(ost, ob.param, np.nan),
                    np.where(ost, v_, np.nan),
                    "C2-",
                    marker=".",
                    label=f"stable orbits: S max / min (continued only {n_past} steps "
                    "past the fold; the branch goes on to lower W)"
                    if key_ == "S_max"
                    else None,
                )
                ax.plot(
                    np.where(~ost, ob.param, np.nan),
                    np.where(~ost, v_, np.nan),
                    "C1--",
                    label="unstable orbits: S max / min" if key_ == "S_max" else None,
                )
            if orb.get("orbit_fold") is not None:
                ax.axvline(
                    orb["orbit_fold_W_grids"][-1],
                    color="m",
                    ls=":",
                    label=f"orbit fold W={orb['orbit_fold_W_grids'][-1]:.5f}",
                )
            win = result.get("bistable_window")
            if win is not None:
                ax.axvspan(*win, color="C2", alpha=0.12, label="bistable window (computed)")
        ax.set(
            xlabel="pulling speed W (model units)",
            ylabel="shear stress S (model units)",
            title=f"Couette S0={S0:g}, Γ={Gamma:g}: sliding state and stick-slip orbits",
        )
        # below the axes: inside, the legend hid the orbit branch
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)

    ctx.save_figure("couette_branch.png", draw, figsize=(7.5, 6.5))
    return result


# ===================================================================== drum-branch
@scene(
    "drum-branch",
    "drum steady flow against Ω: Hopf point Ω_c (loss of steady flow) and its frequency; Ω_c(s0)",
    defaults=dict(
        s0=100.0,
        mu=0.2,
        beta=3.15,
        zeta0=0.2,
        dx=0.5,
        dx_detect=2.0,
        levels=3,
        omega_start=0.08,
        omega_min=0.01,
        s0_scan=[50.0, 100.0, 200.0],
        zeta0_scan=[0.1, 0.2, 0.4],
    ),
    quick=dict(s0_scan=[], zeta0_scan=[]),
    figure="Fig. drum2",
    caption="Steady drum flow z0(0) against Ω with its stability; below "
    "the Hopf point Ω_c the steady flow is unstable (avalanches).",
    paper="hysteretic transition between avalanches (low Ω) and steady flow; profiles shown "
    "at Ω = 0.004–0.005, s0 = 100",
    time_dependent=False,
    limits=dict(
        s0=Limit(10.0, 1000.0),
        mu=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0, low_inclusive=False),
        zeta0=Limit(0.0, 10.0, low_inclusive=False),
        dx=Limit(0.0, 5.0, low_inclusive=False),
        dx_detect=Limit(0.0, 5.0, low_inclusive=False),
        levels=Limit(3, 5, integer=True),
        omega_start=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        omega_min=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        s0_scan=Limit(10.0, 1000.0),
        zeta0_scan=Limit(
            0.0, 10.0, low_inclusive=False, why="wall-friction coefficients of the Ω_c(ζ0) scan"
        ),
    ),
)
def drum_branch(p, ctx):
    """The branch is continued on the grid dx_detect (Hopf points detected there), Ω_c is
    then refined on dx, dx/2, dx/4 (Newton at fixed Ω started from the previous grid's
    Hopf state interpolated in s, Brent on Re λ; :func:`~pde_granular.continuation.
    boundaries.drum_hopf`).
    error_estimate: Richardson error of Ω_c in dx (order measured from those three grids,
    ×2) plus the location tolerance. The upwind convection makes the scheme first order,
    asymptotic only for dx ≲ 0.5 (the wall layer of ζ has width 1/ζ0 = 5). Ω_c(s0) of
    ``s0_scan`` and Ω_c(ζ0) of ``zeta0_scan`` (at s0): the same three grids, each with
    its own measured order."""
    from ..continuation import newton
    from ..continuation.adapters import drum_problem
    from ..continuation.boundaries import drum_hopf
    from ..continuation.stability import leading_eigenvalues

    if not p["omega_min"] < p["omega_start"]:
        raise ParameterError(
            f"need omega_min={p['omega_min']:g} < omega_start={p['omega_start']:g}"
        )
    kw = dict(mu=p["mu"], beta=p["beta"], zeta0=p["zeta0"])
    dxs = [p["dx"] / 2**k for k in range(int(p["levels"]))]
    pb, grid, start = drum_problem(s0=p["s0"], dx=p["dx_detect"], **kw)

    r0 = newton(pb, start(p["omega_start"]), p["omega_start"])
    if not r0.converged:
        raise RuntimeError(f"no steady drum flow found at omega={p['omega_start']:g}")
    br, h0 = _highest_hopf_below(
        pb,
        r0.u,
        p["omega_start"],
        p["omega_min"],
        ds=0.05,
        max_steps=300,
        what="the steady drum branch (omega)",
    )
    # the shift-invert eigenvalues see only the k nearest 0: check the full spectrum at
    # the Hopf point on the coarsest grid (no other eigenvalue in the right half plane)
    lam_all = leading_eigenvalues(pb.J(h0.u, h0.param), 2 * pb.n, method="dense")
    lam_others = lam_all[np.abs(lam_all.imag - h0.frequency) > 1e-6 * (1 + h0.frequency)]
    lam_others = lam_others[np.abs(lam_others.imag + h0.frequency) > 1e-6 * (1 + h0.frequency)]

    def chain(s0, kwz, first):
        """Ω_c on the grids dxs, each from the previous grid's Hopf state."""
        out, guess = [], first
        for dx in dxs:
            hp = drum_hopf(s0, dx=dx, guess=guess, **kwz)
            out.append(hp)
            guess = (hp.param, hp.u, drum_problem(s0=s0, dx=dx, **kwz)[1].axes_coords[0])
        return out

    hps = chain(p["s0"], kw, (h0.param, h0.u, grid.axes_coords[0]))
    om = [h.param for h in hps]
    fr = [h.frequency for h in hps]
    tol = [h.tolerance for h in hps]
    c_om, c_fr = grid_convergence(om), grid_convergence(fr)
    err_om = c_om["error"] + max(tol)
    result = {
        "hopf_omega": om[-1],
        "hopf_frequency": fr[-1],
        "hopf_period": 2 * math.pi / fr[-1],
        "hopf_omega_error_estimate": err_om,
        "hopf_frequency_error_estimate": c_fr["error"] + 1e-9,
        "grids_dx": dxs,
        "convergence": {"hopf_omega": c_om, "hopf_frequency": c_fr},
        "measured_order_hopf_omega": c_om["order"],
        "z0_center_at_hopf": h0.observables["z0_center"],
        "max_real_other_eigenvalues_at_hopf": float(lam_others.real.max())
        if lam_others.size
        else None,
        "hopf_points_detect_grid": [s.param for s in br.points("hopf")],
        "hopf_omega_detect_grid": h0.param,
        "branch": br.to_dict(),
        "error_estimate": err_om,
    }

    def scan_point(s0, kwz):
        first = drum_hopf(s0, dx=p["dx_detect"], **kwz)
        g = drum_problem(s0=s0, dx=p["dx_detect"], **kwz)[1]
        hs = chain(s0, kwz, (first.param, first.u, g.axes_coords[0]))
        c = grid_convergence([h.param for h in hs])
        return {
            "hopf_omega": hs[-1].param,
            "hopf_omega_grids": c["values"],
            "hopf_frequency": hs[-1].frequency,
            "measured_order": c["order"],
            "error_estimate": c["error"] + max(h.tolerance for h in hs),
            "hopf_omega_detect_grid": first.param,
            "note": c["note"],
        }

    scan = []
    for s0 in p["s0_scan"]:
        try:
            scan.append({"s0": float(s0), **scan_point(float(s0), kw)})
        except (ValueError, RuntimeError) as e:
            scan.append({"s0": float(s0), "hopf_omega": None, "error": str(e)})
    result["hopf_omega_vs_s0"] = scan
    zscan = []
    for z0 in p["zeta0_scan"]:
        try:
            zscan.append({"zeta0": float(z0), **scan_point(p["s0"], dict(kw, zeta0=float(z0)))})
        except (ValueError, RuntimeError) as e:
            zscan.append({"zeta0": float(z0), "hopf_omega": None, "error": str(e)})
    result["hopf_omega_vs_zeta0"] = zscan
    result["branch_file"] = _save_branch(ctx, br, "drum_branch.h5")

    def draw(fig, ax):
        from matplotlib import ticker as mpl_ticker

        st = br.stable
        z = br.observables["z0_center"]
        ax.plot(
            np.where(st, br.param, np.nan),
            np.where(st, z, np.nan),
            "C0-",
            label="stable steady flow",
        )
        # the unstable part drawn from the last stable point on (no gap at the Hopf point)
        un = ~st | np.concatenate([~st[1:], [False]])
        ax.plot(np.where(un, br.param, np.nan), np.where(un, z, np.nan), "C3--", label="unstable")
        ax.plot(
            [h0.param],
            [h0.observables["z0_center"]],
            "ko",
            ms=4,
            label=f"Hopf on dx={p['dx_detect']:g}",
        )
        ax.axvline(
            om[-1],
            color="k",
            ls=":",
            label=f"Hopf Ω_c={om[-1]:.5f} ± {err_om:.1g} (dx={dxs[-1]:g})",
        )
        ax.axvspan(0.004, 0.005, color="0.85", label="Fig. drum4 rates Ω = 0.004–0.005")
        ax.set(
            xlabel="rotation rate Ω (dimensionless)",
            ylabel="fluidized depth $z_0(s=0)$ (dimensionless)",
            xscale="log",
            title=f"drum steady flow, s0={p['s0']:g}, ζ0={p['zeta0']:g}",
        )
        # plain labels at chosen ticks (the log axis' minor labels overlap at 3e-2, 4e-2)
        lo, hi = ax.get_xlim()
        ticks = [t for t in (0.002, 0.004, 0.01, 0.02, 0.04, 0.1, 0.2, 0.4, 1.0) if lo <= t <= hi]
        ax.set_xticks(ticks, [f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_formatter(mpl_ticker.NullFormatter())
        ax.legend(fontsize=7)

    ctx.save_figure("drum_branch.png", draw)
    return result
