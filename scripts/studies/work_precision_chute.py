"""Work–precision of the shallow-chute scenes: error versus wall time over dx, dt, solver.

Two observables:
  * the uphill front speed of `avalanche-1d` (δ=1.07, h0=5.5, α=0.05, β=0.25; Fig. 7b),
  * the avalanche period T0 of `chute-flux` (J=0.4, α=0.025, β=3.15, δ=1; Fig. aval_fl).
Each is computed on a ladder of grids (dx) with dt ∝ dx² (CFL-capped; Euler = the fused
step) and, for
the front speed, also with py-pde's RK4 ("runge-kutta") at the same dt. The front speed's
error is against the exact speed of the travelling front of the same equations (SciPy
BVP, ``pde_granular.theory.uphill_front``, independent of the time stepper); the
period's against a Richardson-extrapolated reference from the two finest Euler runs
(first order in dx: upwind fluxes), which is printed for the front speed too.
Prints a table and writes a log-log PNG.

    python scripts/studies/work_precision_chute.py [--tiny] [--outdir DIR]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pde_granular import ShallowChutePDE  # noqa: E402
from pde_granular.runner import simulate  # noqa: E402
from pde_granular.theory import uphill_front  # noqa: E402
from trackers import AvalancheTracker, FrontTracker  # noqa: E402


def front_speed(dx, dt, solver, L=600.0, t_end=150.0):
    eq = ShallowChutePDE(alpha=0.05, beta=0.25, delta0=1.07)
    grid = ShallowChutePDE.make_grid(L, int(round(L / dx)))
    s = eq.initial_state(grid, 5.5, bump_amplitude=1.0, bump_width=5.0, bump_position=0.6 * L)
    up = FrontTracker(0.1, field=0, which="first", interrupts=1.0)
    t0 = time.perf_counter()
    simulate(eq, s, t_end, dt=dt, solver=solver, trackers=[up])
    wall = time.perf_counter() - t0
    return -up.speed(t_min=t_end / 3)[0], wall


def flux_period(dx, dt, L=500.0, t_end=2000.0):
    eq = ShallowChutePDE(alpha=0.025, beta=3.15, delta0=1.0, influx=0.4, source=1e-6)
    grid = ShallowChutePDE.make_grid(L, int(round(L / dx)))
    s = eq.initial_state(grid, 3.0)
    tr = AvalancheTracker(eq.outflux, threshold=0.04, off_threshold=0.02, interrupts=0.25)
    t0 = time.perf_counter()
    simulate(eq, s, t_end, dt=dt, trackers=[tr])
    wall = time.perf_counter() - t0
    return tr.period(t_min=t_end / 3)[0], wall


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--out", "--outdir", dest="outdir", type=Path, default=Path("out"))
    args = ap.parse_args(argv)
    args.outdir.mkdir(parents=True, exist_ok=True)
    dxs = [2.0, 1.0] if args.tiny else [2.0, 1.0, 0.5, 0.25]
    fkw = dict(L=300.0, t_end=60.0) if args.tiny else {}
    pkw = dict(t_end=1000.0) if args.tiny else {}

    rows = []  # (observable, method, dx, dt, value, wall)
    for dx in dxs:
        # dt ∝ dx² (0.16 × the diffusion limit), capped by the advective CFL condition
        dt = min(0.08 * dx * dx, 0.02 * dx)
        v, w = front_speed(dx, dt, "euler", **fkw)
        rows.append(("front speed", "euler", dx, dt, v, w))
        v, w = front_speed(dx, 2 * dt, "runge-kutta", **fkw)
        rows.append(("front speed", "rk4", dx, 2 * dt, v, w))
        dtp = min(0.16 * dx * dx, 0.2 * dx)
        T, w = flux_period(dx, dtp, **pkw)
        rows.append(("flux period", "euler", dx, dtp, T, w))

    fig, axs = plt.subplots(1, 2, figsize=(10, 4))
    print(
        f"{'observable':<12} {'method':<6} {'dx':>6} {'dt':>8} {'value':>12} {'error':>10} "
        f"{'wall s':>8}"
    )
    for ax, obs in zip(axs, ("front speed", "flux period")):
        eul = [r for r in rows if r[0] == obs and r[1] == "euler"]
        # first-order Richardson extrapolation from the two finest Euler runs
        (dx1, v1), (dx2, v2) = [(r[2], r[4]) for r in eul[-2:]]
        ref = v2 + (v2 - v1) * dx2 / (dx1 - dx2)
        if obs == "front speed":  # the exact travelling front (BVP) is the reference
            exact = uphill_front(0.05, 0.25, 1.07, 5.5).V
            print(f"front speed: BVP {exact:.6f}, Richardson from dx={dx1:g},{dx2:g}: {ref:.6f}")
            ref = exact
        for method in ("euler", "rk4"):
            sel = [r for r in rows if r[0] == obs and r[1] == method]
            if not sel:
                continue
            err = [abs(r[4] - ref) for r in sel]
            for r, e in zip(sel, err):
                print(
                    f"{obs:<12} {method:<6} {r[2]:6.3f} {r[3]:8.4f} {r[4]:12.6f} {e:10.2e} "
                    f"{r[5]:8.2f}"
                )
            ax.loglog([r[5] for r in sel], np.maximum(err, 1e-16), "o-", label=method)
        ax.set_xlabel("wall time (s)")
        ax.set_ylabel(f"|{obs} − reference|")
        ax.set_title(f"{obs}: reference {ref:.5g}")
        ax.legend()
    fig.tight_layout()
    path = args.outdir / "work_precision_chute.png"
    fig.savefig(path, dpi=110)
    print("wrote", path)


if __name__ == "__main__":
    main()
