"""Work–precision of the order-parameter scenes: error against wall time.

For the `front` scene (error against V = (1−2δ)/√2) and the `stationary-flow` scene
(error of J/μ against the stationary theory, an independent SciPy computation) over
grid spacing dz and solver: fixed-step Euler (dt = 0.9·dz²/2), adaptive Runge–Kutta
(RKF45, tolerance ∝ dz²) and SciPy BDF. Prints a table and writes a log-log PNG.

    python scripts/studies/work_precision.py            # full table (a few minutes)
    python scripts/studies/work_precision.py --quick    # two spacings per solver
"""

import argparse
import math
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from pde_granular.scenes.order_parameter import relax_layer, run_front  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--quick", action="store_true")
ap.add_argument("--out", type=Path, default=Path("out/work_precision"))
args = ap.parse_args()
args.out.mkdir(parents=True, exist_ok=True)

SOLVERS = ["euler", "runge-kutta", "scipy"]
rows = []

# --- front: δ = 0.3, L = 100, t_end = 40 --------------------------------------------
delta = 0.3
V = (1 - 2 * delta) / math.sqrt(2)
dzs = [0.5, 0.25] if args.quick else [1.0, 0.5, 0.25, 0.125]
for solver in SOLVERS:
    for dz in dzs:
        t0 = time.perf_counter()
        v, fit, _, _ = run_front(delta, 100.0, dz, 40.0, solver=solver, tol=1e-3 * dz**2)
        rows.append(("front", solver, dz, abs(v - V), time.perf_counter() - t0))
        print(
            f"front  {solver:12s} dz={dz:<6g} error={rows[-1][3]:.3e}  wall={rows[-1][4]:.2f} s",
            flush=True,
        )

# --- stationary flow: δ = 1.1, h = 6 ---------------------------------------------------
from pde_granular.theory import stationary_profiles  # noqa: E402

d2, h = 1.1, 6.0
J_th = [s.flux_over_mu for s in stationary_profiles(d2, h) if s.stable][0]
dzs = [0.2, 0.1] if args.quick else [0.4, 0.2, 0.1, 0.05]
for solver in SOLVERS:
    for dz in dzs:
        t0 = time.perf_counter()
        J, rho0, _, _ = relax_layer(d2, h, dz, 200.0, solver=solver, tol=1e-4 * dz**2)
        rows.append(("stationary-flow", solver, dz, abs(J - J_th), time.perf_counter() - t0))
        print(
            f"stationary-flow {solver:12s} dz={dz:<6g} error={rows[-1][3]:.3e}  wall={rows[-1][4]:.2f} s",
            flush=True,
        )

# --- table and figure -----------------------------------------------------------------
lines = ["| scene | solver | dz | error | wall time (s) |", "|---|---|---|---|---|"]
lines += [f"| {s} | {sol} | {dz:g} | {e:.3e} | {w:.2f} |" for s, sol, dz, e, w in rows]
table = "\n".join(lines)
print(table)
(args.out / "work_precision.md").write_text(table + "\n")

fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
for ax, name in zip(axes, ["front", "stationary-flow"]):
    for solver, marker in zip(SOLVERS, "os^"):
        pts = [(w, e) for s, sol, dz, e, w in rows if s == name and sol == solver]
        if pts:
            w, e = zip(*pts)
            ax.loglog(w, e, marker + "-", label=solver)
    ax.set(
        xlabel="wall time (s, compile included)", ylabel="error vs closed form / theory", title=name
    )
    ax.legend()
fig.tight_layout()
fig.savefig(args.out / "work_precision.png", dpi=110)
print("wrote", args.out / "work_precision.png")
