"""Uphill fronts of the A–h model: 1D runs against the travelling-wave BVP.

Four studies, each a few 1D A–h runs (ShallowChutePDE + FrontTracker on the rear edge,
A = 0.1) next to pde_granular.theory.travelling_front:

  speed   δ=0.8, h0=6 (Fig. 8's α=0.025, β=3.15), started from a front: the rear-edge
          speed at dx = 0.5, 0.25, 0.125 converges at first order to the BVP speed;
  ghost   Fig. stab (α=0.05, β=0.25), δ=1.05, bump 1/5 at h0=5.57, just below the BVP
          existence limit (5.608): the rear edge climbs for a long time, slowing down,
          before it collapses (why runs of finite length put the line too low);
  int6    δ=0.6 (Fig. 8's α, β), started from a front, in layers below Eq. (int6)
          (10.37) but above the BVP limit (9.08): the fronts travel steadily;
  collapse δ=0.65, h0=7.83, dx=0.25, started from a front, 0.7 % above the BVP limit
          (7.776): the front climbs for ~100 time units, then the fluidized region
          collapses (no A = 0.1 left: NaN) — the fast branch is unstable near its fold.

The bisections of the front-triggered line are the transition-line scene itself, e.g.
(runs of fixed length, as measured in those notes; the scene's default, decide=deceleration,
runs each front in a moving window until it has converged or collapsed)

    pde-granular run transition-line-fig8 --set trigger=front --set deltas=[0.6,0.65,0.7] \\
        --set decide=fixed --set L=2000 --set x0=1750 --set t_end=1200 --set dx=0.25 \\
        --set h_tol=0.001 --set checks= --set workers=1 --json

    python scripts/studies/uphill_front_checks.py [--tiny] [--only speed|ghost|int6|collapse]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from pde_granular import ShallowChutePDE
from pde_granular.runner import simulate
from pde_granular.theory import (
    transition_thickness,
    uphill_front,
    uphill_front_amplitude,
    uphill_front_existence_limit,
)
from pde_granular.trackers import FrontTracker

FIG8 = dict(alpha=0.025, beta=3.15)
STAB = dict(alpha=0.05, beta=0.25)


def rear_edge(par, delta, h0, *, L, x0, dx, t_end, trigger="front", every=50.0):
    """Rear-edge speeds (>0 = uphill) over consecutive windows of length `every`."""
    eq = ShallowChutePDE(**par, delta0=delta)
    grid = ShallowChutePDE.make_grid(L=L, N=int(round(L / dx)))
    if trigger == "front":
        s = eq.initial_state(
            grid, h0=h0, front_amplitude=uphill_front_amplitude(delta, h0), front_position=x0
        )
    else:
        s = eq.initial_state(grid, h0=h0, bump_amplitude=1.0, bump_width=5.0, bump_position=x0)
    tr = FrontTracker(0.1, field=0, which="first", interrupts=every)
    simulate(eq, s, t_end, dt=min(0.01, 0.4 * dx * dx), trackers=[tr], quiet=True)
    x = np.asarray(tr.positions, float)
    return -np.diff(x) / every


def speed(tiny):
    f = uphill_front(**FIG8, delta0=0.8, h0=6.0)
    print(f"[speed] δ=0.8, h0=6: BVP V = {f.V:.4f}")
    for dx in (0.5, 0.25) if tiny else (0.5, 0.25, 0.125):
        v = rear_edge(FIG8, 0.8, 6.0, L=1000.0, x0=750.0, dx=dx, t_end=300.0)
        print(f"[speed]   dx={dx:<6g} V = {v[-1]:.4f} ({100 * (v[-1] / f.V - 1):+.2f} %)")


def ghost(tiny):
    lim = uphill_front_existence_limit(**STAB, delta0=1.05)["value"]
    h0, T = 5.57, (600.0 if tiny else 2000.0)
    v = rear_edge(STAB, 1.05, h0, L=2000.0, x0=1750.0, dx=0.5, t_end=T, trigger="bump", every=100.0)
    print(
        f"[ghost] δ=1.05, h0={h0} (BVP limit {lim:.4f}): rear-edge speed per 100 time "
        f"units: {' '.join('nan' if not math.isfinite(a) else f'{a:.3f}' for a in v)}"
    )


def int6(tiny):
    iv = transition_thickness(0.6, "infinite-viscosity")
    lim = uphill_front_existence_limit(**FIG8, delta0=0.6)["value"]
    print(f"[int6] δ=0.6: Eq. (int6) {iv:.3f}, BVP existence limit {lim:.3f}")
    for h0 in (9.6,) if tiny else (9.3, 9.6, 10.0):
        v = rear_edge(FIG8, 0.6, h0, L=2000.0, x0=1750.0, dx=0.5, t_end=200.0 if tiny else 800.0)
        print(
            f"[int6]   h0={h0}: rear-edge speed per 50 time units: "
            f"{' '.join(f'{a:.3f}' for a in v)}"
        )


def collapse(tiny):
    lim = uphill_front_existence_limit(**FIG8, delta0=0.65)["value"]
    v = rear_edge(FIG8, 0.65, 7.83, L=2000.0, x0=1750.0, dx=0.5 if tiny else 0.25, t_end=300.0)
    print(
        f"[collapse] δ=0.65, h0=7.83 (BVP limit {lim:.4f}): rear-edge speed per 50 time "
        f"units: {' '.join('nan' if not math.isfinite(a) else f'{a:.3f}' for a in v)}"
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="fewer and shorter runs")
    ap.add_argument("--only", choices=("speed", "ghost", "int6", "collapse"))
    args = ap.parse_args(argv)
    for name, fn in (("speed", speed), ("ghost", ghost), ("int6", int6), ("collapse", collapse)):
        if args.only in (None, name):
            t0 = time.perf_counter()
            fn(args.tiny)
            print(f"[{name}] wall {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
