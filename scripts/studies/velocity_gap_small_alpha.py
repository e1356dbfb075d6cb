"""Velocity gap at small α: 1D A–h simulations against Appendix C (Eqs. V4, v5, delta3).

Appendix C of Aranson & Tsimring (2002) expands the uphill travelling front of Eqs. (A1),
(conser), (beta) (the single-mode A–h model, ᾱ = 0) in ε = √α around the α = 0 stationary
front on the line (cond0), δ = δ*(h0). The solvability condition gives (Eq. V4)

    V² − δ̃ d1 V + α d2 = 0,       δ̃ = δ − δ*,

so uphill fronts exist only for δ ≥ δ_thr = δ* + 2√(α d2)/d1 (Eq. delta3), with speed
V ≥ V0 = √(α d2) (the "velocity gap"; Eq. v5 is the stable root). The closed forms
(a1, a2, a3 evaluated with the middle root A2, paper-notes item 5; `V1 A0'` in Eq. A3, item
6) are implemented in ``pde_granular.theory.chute.velocity_gap_small_alpha``. There is no
free parameter: this script compares them with direct simulations.

What is simulated (the same run as the `avalanche-1d` / `velocity-gap` scenes): a static
layer h = h0, A = 0 on a chute of length L (x downhill, free outflow at x = L), with a
Gaussian bump of A near the lower end. For δ > δ_thr the fluidized region invades the
static layer uphill; `FrontTracker` follows the first crossing A = level and the speed is
a straight-line fit over the last half of the track (its uncertainty, from
``trackers.front.fit_speed``, includes the difference of the two half-window slopes, i.e.
how far the front still is from steady motion). A run stops when the front reaches the
top of the chute, or when the front has clearly retreated (the fluidized region falls
back downhill: no uphill front, δ < δ_thr).

The threshold δ_thr is bracketed by bisection on the kind of run. The cutoff speed V0 is
extrapolated from fronts just above the threshold: near the fold of the branch of fronts
V = V0 + s·√(δ − δ_thr) + t·(δ − δ_thr), fitted linearly (the speed of the slowest front
found, at the top of the bracket, is only an upper bound: the square root makes it
converge slowly).

What the study shows (notes/velocity-gap-small-alpha.md): at α = 1e-4, h0 = 2, β = 0.25 the
threshold of Eq. (delta3) agrees with the simulations within 1 % of the gap δ_thr − δ*,
but V0 = √(α d2) is 14 % above the exact fold speed (travelling-front BVP, confirmed by
the simulated speeds) and V(δ) of Eq. (v5) is 20–60 % too fast above the threshold:
Eq. (V4) linearizes the α = 0 front speed c0(δ) = √(3/8)(A3 − 2A2) in δ̃, and at h0 = 2
(A2 = 0.16) c0 is linear only for δ̃ ≪ 0.005 ~ the gap itself. App. C is the correct
leading order: its errors shrink as α → 0 (V0: 14 % at α = 1e-4, 4.6 % at 1e-5, 1.3 % at
1e-6).

    python scripts/studies/velocity_gap_small_alpha.py [--tiny] [--out DIR] [--no-validity]
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from pde_granular.analysis.fronts import bisect_threshold
from pde_granular.scenes.shallow_chute import stopped_front_run as front_run
from pde_granular.theory.chute import velocity_gap_small_alpha
from pde_granular.theory.travelling_front import (
    alpha0_front_speed,
    uphill_front,
    uphill_front_existence_limit,
)

# --- theory ---------------------------------------------------------------------------


def app_c(alpha, beta, h0, delta=None):
    """App. C prediction (no validity check: the study goes beyond it on purpose)."""
    return velocity_gap_small_alpha(alpha, beta, h0, delta, check_validity=False)


def v4_with_c0(alpha, beta, h0, delta):
    """Diagnostic: Eq. (V4) with d1·δ̃ replaced by the exact c0(δ) (stable root; NaN if
    none). Same d2 as App. C; no free parameter."""
    d2 = app_c(alpha, beta, h0)["d2"]
    c = alpha0_front_speed(delta, h0)
    disc = c * c / 4 - alpha * d2
    return c / 2 + math.sqrt(disc) if disc >= 0 and c > 0 else math.nan


# --- the travelling front of the same model, exactly (SciPy BVP) ------------------------
#
# pde_granular.theory.travelling_front: the fold of the branch of fronts at fixed h0 is
# (V0, δ_thr) of the continuum model, the exact values App. C approximates.


def tw_fold(alpha, beta, h0):
    """(V0, δ_thr): the fold of the branch of travelling uphill fronts at fixed h0
    (theory.travelling_front.uphill_front_existence_limit, seeded at twice the App. C
    gap above δ*); NaN if the fold is not found."""
    th = app_c(alpha, beta, h0)
    seed = th["delta_star"] + 2.0 * (th["delta_threshold"] - th["delta_star"])
    for sd in (seed, None):
        try:
            r = uphill_front_existence_limit(alpha, beta, h0=h0, seed=sd)
            return float(r["V0"]), float(r["value"])
        except Exception:  # noqa: BLE001 - the BVP may fail: then the next seed
            continue
    return math.nan, math.nan


def tw_speed(alpha, beta, h0, deltas):
    """Speed of the travelling uphill front (theory.travelling_front.uphill_front) at each
    δ (NaN where there is none)."""
    out = []
    for d in deltas:
        f = uphill_front(alpha, beta, d, h0)
        out.append(f.V if f is not None else math.nan)
    return out


# --- simulation (pde_granular.scenes.shallow_chute.stopped_front_run) -------------------


def run_params(alpha, beta, h0, res):
    """Chute length and run time for a parameter set: long enough for a front at the
    App. C cutoff speed V0 to travel ~1.3 L before t_max."""
    th = app_c(alpha, beta, h0)
    L = res.get("L", 800.0)
    t_max = res.get("t_factor", 1.3) * L / max(th["V0"], 1e-3)
    return dict(L=L, t_max=t_max, dx=res["dx"], dt=res.get("dt"), level=res.get("level", 0.1))


def threshold_search(alpha, beta, h0, res, *, rel_tol=0.01, log=print):
    """Bracket δ_thr by bisection (analysis.fronts.bisect_threshold) between δ* (no uphill
    front for α > 0) and a δ where the front propagates. Returns dict(lo, hi, delta_thr,
    delta_thr_err, run_hi, runs)."""
    th = app_c(alpha, beta, h0)
    ds, dth = th["delta_star"], th["delta_threshold"]
    gap = dth - ds
    kw = run_params(alpha, beta, h0, res)
    runs = {}

    def uphill(d):
        if d not in runs:
            runs[d] = front_run(alpha, beta, h0, d, **kw)
        return runs[d]["kind"] == "uphill"

    b = bisect_threshold(uphill, ds, dth + gap, tol=rel_tol * gap, step=gap)
    log(f"    threshold bracket [{b['lo']:.6f}, {b['hi']:.6f}] after {len(runs)} runs")
    return dict(
        lo=b["lo"],
        hi=b["hi"],
        delta_thr=b["threshold"],
        delta_thr_err=b["half_width"],
        run_hi=runs[b["hi"]],
        runs=runs,
    )


def cutoff_speed(alpha, beta, h0, res, thr, fractions=(0.02, 0.04, 0.08, 0.16)):
    """V0 from the simulations. Near the fold of the branch of fronts the stable speed is
    V = V0 + s·√(δ − δ_thr) + t·(δ − δ_thr) + …; with δ_thr from the bisection (both ends
    of its bracket), V0 is the intercept of a linear least-squares fit of the speeds
    measured at δ_thr + f·(δ_thr − δ*), f in `fractions` (and at the bracket's upper
    end). Returns V0 (mean over the two bracket ends), its uncertainty (half their
    difference + the largest fit error of the speeds) and the raw speed at the upper end
    (an upper bound of V0)."""
    th = app_c(alpha, beta, h0)
    gap = th["delta_threshold"] - th["delta_star"]
    kw = run_params(alpha, beta, h0, res)
    dd = [thr["hi"]] + [thr["hi"] + f * gap for f in fractions]
    runs = [thr["run_hi"]] + [front_run(alpha, beta, h0, d, **kw) for d in dd[1:]]
    vv = np.array([r["speed"] for r in runs])
    ee = np.array([r["speed_error"] for r in runs])
    dd = np.array(dd)
    v0s = []
    for dc in (thr["lo"], thr["hi"]):
        m = dd > dc
        eta = dd[m] - dc
        M = np.vstack([np.ones_like(eta), np.sqrt(eta), eta]).T
        v0s.append(float(np.linalg.lstsq(M, vv[m], rcond=None)[0][0]))
    return dict(
        V0=float(np.mean(v0s)),
        V0_err=0.5 * abs(v0s[0] - v0s[1]) + float(np.max(ee)),
        V0_hi=float(vv[0]),
        deltas=list(dd),
        speeds=list(vv),
    )


def curve(alpha, beta, h0, deltas, res):
    """Simulated uphill front speed at each δ (NaN where no uphill front)."""
    kw = run_params(alpha, beta, h0, res)
    out = []
    for d in deltas:
        r = front_run(alpha, beta, h0, d, **kw)
        out.append(r)
    return out


# --- main -----------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="coarse and short (seconds)")
    ap.add_argument("--out", "--outdir", dest="outdir", type=Path, default=Path("out"))
    ap.add_argument("--no-validity", action="store_true", help="skip the validity study")
    ap.add_argument(
        "--skip-resolution",
        action="store_true",
        help="threshold of the main set at the coarse resolution only",
    )
    args = ap.parse_args(argv)
    args.outdir.mkdir(parents=True, exist_ok=True)
    w_start = time.perf_counter()

    # 1. the parameter set inside the validity range √α·h0² ≪ 1 (paper-notes item 6)
    alpha, beta, h0 = 1e-4, 0.25, 2.0
    th = app_c(alpha, beta, h0)
    print(
        f"App. C at α={alpha:g}, β={beta:g}, h0={h0:g}: √α·h0² = {th['validity_parameter']:.3g}, "
        f"δ* = {th['delta_star']:.5f}, A2 = {th['A2']:.4f}, d1 = {th['d1']:.4f}, "
        f"d2 = {th['d2']:.4f}, V0 = {th['V0']:.4f}, δ_thr = {th['delta_threshold']:.5f}"
    )

    # resolutions: coarse, dx halved (dt/4: dt/dx² fixed) and dt halved at coarse dx
    if args.tiny:
        levels = {"coarse": dict(dx=1.0, L=300.0, t_factor=1.0)}
    else:
        levels = {
            "coarse": dict(dx=0.5),
            "dx/2": dict(dx=0.25),
            "dt/2": dict(dx=0.5, dt=0.5 * 0.45 * 0.25),
        }
    gap = th["delta_threshold"] - th["delta_star"]
    rel = (
        np.array([-0.5, 0.5, 0.9, 1.02, 1.1, 1.3, 1.6, 2.0, 3.0, 4.0])
        if not args.tiny
        else np.array([0.5, 1.3, 2.0])
    )
    deltas = [float(th["delta_star"] + r * gap) for r in rel]

    # 2. V(δ) at each resolution
    speeds = {}
    for name, res in levels.items():
        w0 = time.perf_counter()
        runs = curve(alpha, beta, h0, deltas, res)
        speeds[name] = [r["speed"] if r["kind"] == "uphill" else math.nan for r in runs]
        speeds[name + "_fit_err"] = [
            r["speed_error"] if r["kind"] == "uphill" else math.nan for r in runs
        ]
        print(
            f"  V(δ) at {name} (dx={runs[0]['dx']:g}, dt={runs[0]['dt']:g}): "
            f"{time.perf_counter() - w0:.1f} s wall"
        )
    base = np.array(speeds["coarse"])
    num_err = np.zeros_like(base)
    for name in levels:
        if name != "coarse":
            num_err = np.maximum(num_err, np.abs(np.array(speeds[name]) - base))
    num_err = np.maximum(num_err, np.array(speeds["coarse_fit_err"]))
    v_th = [app_c(alpha, beta, h0, d)["V"] for d in deltas]
    v_c0 = [v4_with_c0(alpha, beta, h0, d) for d in deltas]
    c0 = [alpha0_front_speed(d, h0) if d > th["delta_star"] else math.nan for d in deltas]
    w0 = time.perf_counter()
    use_tw = not args.tiny
    v_tw = tw_speed(alpha, beta, h0, deltas) if use_tw else [math.nan] * len(deltas)
    print(f"  travelling-front BVP branch: {time.perf_counter() - w0:.1f} s wall")
    print("\n  δ         (δ−δ*)/gap  V_sim      ±err      V_BVP      V_AppC(v5)  c0-V4     c0(α=0)")
    for k, d in enumerate(deltas):
        print(
            f"  {d:.5f}   {rel[k]:6.2f}   {base[k]:9.5f}  {num_err[k]:8.1e}  {v_tw[k]:9.5f}  "
            f"{v_th[k]:9.5f}  {v_c0[k]:9.5f}  {c0[k]:9.5f}"
        )

    # 3. threshold and cutoff speed: simulation (bisection, coarse; its error from dx/2, dt/2
    #    and a chute twice as long), the exact travelling-front fold (BVP), App. C
    table = []
    study = [(alpha, h0, True)]
    if not args.tiny and not args.no_validity:
        study += [
            (1e-6, 2.0, False),
            (1e-5, 2.0, True),
            (1e-3, 2.0, True),
            (1e-2, 2.0, True),
            ((0.04 / 9) ** 2, 3.0, True),
            ((0.4 / 9) ** 2, 3.0, True),
        ]
    for k, (a, h, do_sim) in enumerate(study):
        t_a = app_c(a, beta, h)
        print(f"\n  threshold α={a:.4g}, h0={h:g} (√α·h0² = {t_a['validity_parameter']:.3g})")
        row = dict(
            alpha=a,
            h0=h,
            validity=t_a["validity_parameter"],
            delta_star=t_a["delta_star"],
            delta_thr_th=t_a["delta_threshold"],
            V0_th=t_a["V0"],
        )
        w0 = time.perf_counter()
        if use_tw:
            row["V0_tw"], row["delta_thr_tw"] = tw_fold(a, beta, h)
        else:
            row["V0_tw"] = row["delta_thr_tw"] = math.nan
        row["wall_tw"] = time.perf_counter() - w0
        if do_sim:
            res_list = [levels["coarse"]]
            if k == 0 and not (args.tiny or args.skip_resolution):
                res_list += [levels["dx/2"], levels["dt/2"], dict(levels["coarse"], L=1600.0)]
            found = []
            w0 = time.perf_counter()
            for res in res_list:
                thr = threshold_search(a, beta, h, res, rel_tol=0.01 if not args.tiny else 0.1)
                cs = cutoff_speed(a, beta, h, res, thr)
                found.append((thr, cs))
                print(
                    f"    sim dx={res['dx']:g} dt={thr['run_hi']['dt']:g} L={res.get('L', 800.0):g}:"
                    f" δ_thr in [{thr['lo']:.6f}, {thr['hi']:.6f}], V0 (extrapolated) = "
                    f"{cs['V0']:.5f} ± {cs['V0_err']:.1e}, speed at the bracket top "
                    f"{cs['V0_hi']:.5f}"
                )
            row["wall_sim"] = time.perf_counter() - w0
            thr, cs = found[0]
            row["delta_thr_sim"] = thr["delta_thr"]
            row["delta_thr_err"] = thr["delta_thr_err"] + max(
                [abs(f[0]["delta_thr"] - thr["delta_thr"]) for f in found[1:]], default=0.0
            )
            row["V0_sim"] = cs["V0"]
            row["V0_hi"] = cs["V0_hi"]
            row["V0_err"] = cs["V0_err"] + max(
                [abs(f[1]["V0"] - cs["V0"]) for f in found[1:]], default=0.0
            )
        else:
            row.update(
                delta_thr_sim=math.nan,
                delta_thr_err=math.nan,
                V0_sim=math.nan,
                V0_hi=math.nan,
                V0_err=math.nan,
                wall_sim=0.0,
            )
        ref_d = row["delta_thr_tw"] if use_tw else row["delta_thr_sim"]
        ref_v = row["V0_tw"] if use_tw else row["V0_sim"]
        g_ref = ref_d - row["delta_star"]
        if not np.isfinite(ref_d):  # BVP fold not found: fall back to the simulation
            ref_d, ref_v = row["delta_thr_sim"], row["V0_sim"]
            g_ref = ref_d - row["delta_star"]
            print("    (BVP fold not found: App. C compared with the simulation)")
        row["gap_rel_err"] = (row["delta_thr_th"] - ref_d) / g_ref
        row["V0_rel_err"] = (row["V0_th"] - ref_v) / ref_v
        row["gap_sim_vs_tw"] = (row["delta_thr_sim"] - ref_d) / g_ref
        table.append(row)
        print(
            f"    δ_thr: sim {row['delta_thr_sim']:.6f} ± {row['delta_thr_err']:.1e}, BVP "
            f"{row['delta_thr_tw']:.6f}, App. C {row['delta_thr_th']:.6f};  V0: sim "
            f"{row['V0_sim']:.5f} ± {row['V0_err']:.1e}, BVP {row['V0_tw']:.5f}, App. C "
            f"{row['V0_th']:.5f}  [BVP {row['wall_tw']:.1f} s, sim {row['wall_sim']:.1f} s]"
        )

    ref = "BVP" if use_tw else "sim"
    print(f"\n  App. C errors relative to the exact fold ({ref}); gap = δ_thr − δ*")
    print(
        "  α          h0  √α·h0²  δ*       δ_thr sim ± err        δ_thr BVP  δ_thr AppC  gap err"
        "   V0 sim ± err        V0 BVP   V0 AppC  V0 err"
    )
    for r in table:
        print(
            f"  {r['alpha']:.3e}  {r['h0']:g}  {r['validity']:.4f}  {r['delta_star']:.5f}  "
            f"{r['delta_thr_sim']:.6f} ± {r['delta_thr_err']:.1e}  {r['delta_thr_tw']:.6f}  "
            f"{r['delta_thr_th']:.6f}  {100 * r['gap_rel_err']:+6.1f} %  "
            f"{r['V0_sim']:.5f} ± {r['V0_err']:.1e}  {r['V0_tw']:.5f}  {r['V0_th']:.5f}  "
            f"{100 * r['V0_rel_err']:+6.1f} %"
        )

    # 4. the universal App. C curve: with r = (δ − δ*)/(δ_thr − δ*), Eq. (v5) is
    #    V/V0 = r + √(r² − 1) for every α, β, h0. If App. C is the correct leading order,
    #    the simulated V/V0 must approach it as α → 0 at fixed r (error O(√α)).
    r_list = [1.1, 1.3, 2.0, 3.0] if not args.tiny else [1.3, 2.0]
    alphas_u = [1e-4, 1e-5, 1e-6] if not (args.tiny or args.no_validity) else [1e-4]
    universal = {}
    print("\n  universal curve V/V0 vs r = (δ−δ*)/(δ_thr−δ*) at h0=2 (App. C: r + √(r²−1))")
    print("  α        " + "".join(f"  r={r:<4g}      " for r in r_list) + "  wall")
    for a in alphas_u:
        t_a = app_c(a, beta, h0)
        g_a = t_a["delta_threshold"] - t_a["delta_star"]
        w0 = time.perf_counter()
        runs = curve(a, beta, h0, [t_a["delta_star"] + r * g_a for r in r_list], levels["coarse"])
        universal[a] = [r["speed"] / t_a["V0"] if r["kind"] == "uphill" else math.nan for r in runs]
        print(
            f"  {a:.0e}  "
            + "".join(f"  {u:7.4f}       " for u in universal[a])
            + f"  {time.perf_counter() - w0:.1f} s"
        )
    print("  App. C   " + "".join(f"  {r + math.sqrt(r * r - 1):7.4f}       " for r in r_list))

    # 5. figure: V vs δ simulated vs App. C (and the c0 diagnostic)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    ax = axes[0]
    dfine = np.linspace(th["delta_star"], deltas[-1], 400)
    ax.plot(dfine, [app_c(alpha, beta, h0, d)["V"] for d in dfine], "k-", label="App. C, Eq. (v5)")
    ax.plot(
        dfine,
        [v4_with_c0(alpha, beta, h0, d) for d in dfine],
        "k:",
        label="Eq. (V4) with exact c0(δ)",
    )
    ax.plot(
        dfine,
        [alpha0_front_speed(d, h0) for d in dfine],
        color="gray",
        lw=0.8,
        label="α = 0 front speed c0(δ)",
    )
    if use_tw:
        ax.plot(deltas, v_tw, "C1^", label="travelling front (BVP)")
    ax.errorbar(deltas, base, yerr=num_err, fmt="o", color="C0", mfc="none", label="simulation")
    r0 = table[0]
    ax.errorbar(
        [r0["delta_thr_sim"]],
        [r0["V0_sim"]],
        xerr=[r0["delta_thr_err"]],
        yerr=[r0["V0_err"]],
        fmt="s",
        color="C3",
        label="sim. threshold (δ_thr, V0)",
    )
    ax.plot([th["delta_threshold"]], [th["V0"]], "kx", ms=9, label="App. C (δ_thr, V0)")
    ax.set_xlabel("δ")
    ax.set_ylabel("uphill front speed V")
    ax.set_title(f"α={alpha:g}, β={beta:g}, h0={h0:g} (√α·h0²={th['validity_parameter']:.2g})")
    ax.legend(fontsize=7)
    ax = axes[1]
    for h in sorted({r["h0"] for r in table}):
        rows = [r for r in table if r["h0"] == h]
        rows.sort(key=lambda r: r["validity"])
        ax.plot(
            [r["validity"] for r in rows],
            [abs(r["gap_rel_err"]) for r in rows],
            "o-",
            label=f"|δ_thr − δ*| rel. error, h0={h:g}",
        )
        ax.plot(
            [r["validity"] for r in rows],
            [abs(r["V0_rel_err"]) for r in rows],
            "s--",
            label=f"|V0| rel. error, h0={h:g}",
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("√α·h0²")
    ax.set_ylabel(f"|App. C − exact| / exact  (exact: {ref})")
    ax.legend(fontsize=7)
    ax = axes[2]
    rr = np.linspace(1.0, max(r_list) * 1.05, 200)
    ax.plot(rr, rr + np.sqrt(rr * rr - 1), "k-", label="App. C: r + √(r²−1)")
    for a, u in universal.items():
        ax.plot(r_list, u, "o--", label=f"simulation α={a:g}")
    ax.set_xlabel("r = (δ − δ*)/(δ_thr − δ*)  [App. C δ_thr]")
    ax.set_ylabel("V / V0  [App. C V0]")
    ax.set_title(f"h0={h0:g}, β={beta:g}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    path = args.outdir / "velocity_gap_small_alpha.png"
    fig.savefig(path, dpi=110)
    print(f"\nwrote {path}; total wall {time.perf_counter() - w_start:.1f} s")
    return dict(
        deltas=deltas,
        speeds=list(base),
        speed_err=list(num_err),
        app_c=v_th,
        table=table,
        universal=universal,
    )


if __name__ == "__main__":
    main()
