"""Work-precision of the Couette scenes: error against wall time over dz, L, solver, tolerance.

    python scripts/studies/work_precision_couette.py            # full table (~5–10 min, 2 cores)
    python scripts/studies/work_precision_couette.py --tiny     # seconds (tests)
    python scripts/studies/work_precision_couette.py --stiff    # also the stiff cases Γ=1e-3

Error of the stationary boundary stress S at W=5 (S0=0.1, Γ=0.01) against the exact
S(W) = root of W = √2 S arccosh[(2−δ)/√((δ+1)(δ−½))] (paper-notes item 1). Stiff cases
(Γ=1e-3): W=50 (sliding; error of S against the exact value) and W=2 (slow–fast stick-
slip; error of the last period, from the slips V(0) = W, against a BDF reference at
rtol=1e-10). Wall times include
py-pde's per-solve compilation where the solver needs it (explicit solvers and the
stock "scipy" solver); "scipy-continuous" calls cached kernels and compiles nothing.
"LOG FORM" rows use CouetteLogPDE (w = ln(1−ρ), the scenes' default with BDF).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

from pde_granular import CouettePDE
from pde_granular.pdes.couette import BDF_ATOL, CouetteLogPDE
from pde_granular.theory.couette import couette_stationary_stress
from pde_granular.trackers import StickSlipTracker
from pde_granular.trackers.stick_slip import level_crossings

S0 = 0.1


def run(W, Gamma, dz, L, t_end, solver, sample=1.0, S_init=1.0, log=False, **kw):
    eq = (CouetteLogPDE if log else CouettePDE)(W=W, S0=S0, Gamma=Gamma)
    grid = eq.make_grid(L=L, dz=dz)
    state = eq.initial_state(grid, S=S_init)
    tr = StickSlipTracker.for_model(eq, interrupts=sample)
    if solver in ("euler", "runge-kutta") and not kw.get("adaptive"):
        kw.setdefault("dt", 0.4 * dz * dz)
        eq.check_dt(kw["dt"], grid, solver)
    t0 = time.perf_counter()
    try:
        final, info = eq.solve(
            state, t_range=t_end, backend="numba", solver=solver, tracker=[tr], ret_info=True, **kw
        )
    except Exception as err:  # noqa: BLE001 - a failing solver is a result here
        return dict(wall=time.perf_counter() - t0, failed=str(err)[:80])
    wall = time.perf_counter() - t0
    s = tr.summary()
    # period from the last two slips (V(0) crossing W upwards, cubic refinement)
    slips = level_crossings(tr.times, tr.V0, W)
    s["period"] = float(slips[-1] - slips[-2]) if slips.size >= 2 else math.nan
    steps = info["solver"].get("steps")
    return dict(wall=wall, S=eq.get_scalars(final)["S"], summary=s, steps=steps, failed=None)


def table(rows, title):
    if not rows:
        return
    print(f"\n## {title}")
    print(f"{'case':48s} {'error':>10s} {'wall [s]':>9s} {'steps':>9s}")
    for name, err, wall, steps in rows:
        e = f"{err:10.2e}" if err == err else "    failed"
        print(f"{name:48s} {e} {wall:9.2f} {str(steps):>9s}")


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--stiff", action="store_true")
    ap.add_argument("--stiff-only", action="store_true", help="only the stiff cases")
    ap.add_argument("--png", type=Path, default=Path("out/work_precision_couette.png"))
    args = ap.parse_args(argv)
    W = 5.0
    S_ex = couette_stationary_stress(W, S0)
    L_auto = CouettePDE(W=W, S0=S0).required_length(1e-8, floor=0.0)
    t_end = 300.0 if args.tiny else 1000.0
    bdf = dict(method="BDF", atol=BDF_ATOL)
    results = {}

    # dz (L = auto, BDF rtol 1e-9)
    dzs = () if args.stiff_only else (1.0, 0.5) if args.tiny else (1.0, 0.5, 0.25, 0.125)
    rows = []
    for dz in dzs:
        r = run(W, 0.01, dz, L_auto, t_end, "scipy-continuous", rtol=1e-9, **bdf)
        rows.append(
            (f"dz={dz:g} L={L_auto:.1f} BDF rtol=1e-9", abs(r["S"] - S_ex), r["wall"], r["steps"])
        )
    table(rows, f"grid spacing (stationary S at W={W:g}, exact {S_ex:.10f})")
    results["dz"] = rows

    # L (dz = 0.125)
    Ls = () if args.stiff_only else (12.0,) if args.tiny else (12.0, 15.0, 20.0, 25.0, L_auto)
    rows = []
    for L in Ls:
        r = run(
            W, 0.01, 0.5 if args.tiny else 0.125, L, t_end, "scipy-continuous", rtol=1e-9, **bdf
        )
        rows.append((f"L={L:.1f}", abs(r["S"] - S_ex), r["wall"], r["steps"]))
    table(rows, "layer depth L (truncation of the tail, ρ=1 at z=−L)")
    results["L"] = rows

    # solvers and tolerances (dz = 0.5 tiny / 0.25)
    dz = 0.5 if args.tiny else 0.25
    cases = [
        ("scipy-continuous BDF rtol=1e-5", "scipy-continuous", dict(rtol=1e-5, **bdf)),
        (
            "LOG FORM scipy-continuous BDF rtol=1e-7",
            "scipy-continuous",
            dict(method="BDF", rtol=1e-7, atol=1e-7, log=True),
        ),
        ("scipy-continuous BDF rtol=1e-7", "scipy-continuous", dict(rtol=1e-7, **bdf)),
        ("scipy-continuous BDF rtol=1e-9", "scipy-continuous", dict(rtol=1e-9, **bdf)),
        (
            "scipy-continuous Radau rtol=1e-7",
            "scipy-continuous",
            dict(method="Radau", rtol=1e-7, atol=BDF_ATOL),
        ),
        ("scipy (py-pde, restarted/50) BDF rtol=1e-7", "scipy", dict(rtol=1e-7, **bdf)),
        ("runge-kutta RK4 dt=0.4dz²", "runge-kutta", {}),
        (
            "runge-kutta adaptive tol=1e-6",
            "runge-kutta",
            dict(adaptive=True, tolerance=1e-6, dt=1e-3),
        ),
        ("euler dt=0.4dz²", "euler", {}),
    ]
    todo = [] if args.stiff_only else cases[1:3] if args.tiny else cases
    rows = []
    for name, solver, kw in todo:
        # the stock "scipy" solver restarts at every interrupt: with interrupts every 1.0
        # it took 422 s here (17841 rhs evaluations); give it interrupts every 50
        r = run(W, 0.01, dz, L_auto, t_end, solver, sample=50.0 if solver == "scipy" else 1.0, **kw)
        err = math.nan if r["failed"] else abs(r["S"] - S_ex)
        rows.append((f"{name} (dz={dz:g})", err, r["wall"], r.get("steps")))
    table(rows, "solvers (error includes the O(dz²) discretisation error)")
    results["solver"] = rows

    if args.stiff or args.stiff_only:
        # py-pde's stock "scipy" solver restarts solve_ivp at every tracker interrupt: it
        # took 422 s (17841 rhs evaluations) for the W=5 case above with interrupts every
        # 1.0 — so here it gets interrupts every 50 time units only (100 restarts)
        rows = []
        L50 = CouettePDE(W=50.0, S0=S0).required_length(1e-8)
        S50 = couette_stationary_stress(50.0, S0)
        for name, solver, kw in cases[1:3] + cases[5:8]:
            sample = 50.0 if solver == "scipy" else 5.0
            r = run(50.0, 1e-3, 0.25, L50, 5000.0, solver, sample=sample, **kw)
            err = math.nan if r["failed"] else abs(r["S"] - S50)
            rows.append((f"W=50 Γ=1e-3: {name}", err, r["wall"], r.get("steps")))
        ref = run(2.0, 1e-3, 0.25, 60.0, 6000.0, "scipy-continuous", sample=0.5, rtol=1e-10, **bdf)
        P_ref = ref["summary"]["period"]
        for name, solver, kw in cases[0:3] + cases[6:7]:
            r = run(2.0, 1e-3, 0.25, 60.0, 6000.0, solver, sample=0.5, **kw)
            err = math.nan if r["failed"] else abs(r["summary"]["period"] - P_ref) / P_ref
            rows.append(
                (f"W=2 Γ=1e-3 (period {P_ref:.2f}): {name}", err, r["wall"], r.get("steps"))
            )
        table(rows, "stiff slow-fast cases (Γ=1e-3); W=2: relative error of the period")
        results["stiff"] = rows

    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        args.png.parent.mkdir(parents=True, exist_ok=True)
        fig, ax = plt.subplots(figsize=(6, 4.5))
        for key, m in (("dz", "o-"), ("L", "s-"), ("solver", "^"), ("stiff", "x")):
            rows = [r for r in results.get(key, []) if r[1] == r[1] and r[1] > 0]
            if rows:
                ax.loglog([r[2] for r in rows], [r[1] for r in rows], m, label=key)
        ax.set(xlabel="wall time [s]", ylabel="error", title="Couette work-precision")
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.png, dpi=110)
        plt.close(fig)
    return results


if __name__ == "__main__":
    main()
