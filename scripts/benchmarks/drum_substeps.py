"""Sub-steps of the drum: Lie (δ flux from the old z0) against forward-backward (δ flux
from the updated z0), side by side in one process.

For s0 = 100, Ω = 0.05, dx = 1 (the `drum` scene's full setting):

* fixed-point error: max |run − discrete steady state| after relaxing from the Newton
  steady state with one sub-step per outer step (safety = 1), at three step sizes below
  each scheme's bound, and the order measured from them;
* wall time and sub-steps of a run of `--t-end` time units at the scene's outer step
  dt = 0.1 and safety 0.9 (the compilation is done before the clock starts).

    python scripts/benchmarks/drum_substeps.py [--t-end 2000] [--s0 100] [--omega 0.05]
"""

# %%
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from pde_granular.pdes.rotating_drum import RotatingDrumPDE, steady_from_theory
from pde_granular.scenes.deep_layer import stepper_fixed_point_error


def timed_run(eq, state, split, t_end, dt=0.1):
    t0 = time.perf_counter()
    f, info = eq.solve(
        state,
        t_range=t_end,
        dt=dt,
        solver="deep-layer-euler",
        tracker=None,
        safety=0.9,
        splitting=split,
        ret_info=True,
    )
    return time.perf_counter() - t0, int(info["solver"]["substeps"]), f


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=2000.0)
    ap.add_argument("--s0", type=float, default=100.0)
    ap.add_argument("--omega", type=float, default=0.05)
    a = ap.parse_args(argv)
    eq = RotatingDrumPDE(omega=a.omega, s0=a.s0)
    steady, info = steady_from_theory(eq, 1.0)
    assert info["converged"]
    z = float(steady[0].data.max())
    c = eq.mu * eq.beta / 3
    fp = 3 * z * z + 2 * math.pi**2
    h_lie = 1 / (2 * c * fp)
    h_fb = 1 / math.sqrt(2 * c * fp * math.sqrt(2))
    print(f"max z0 = {z:.4f}: sub-step bound lie {h_lie:.4g}, forward-backward {h_fb:.4g}")
    for split, h in (("lie", h_lie), ("forward-backward", h_fb)):
        dts = [0.8 * h / 2**k for k in range(3)]
        e = [stepper_fixed_point_error(eq, steady, split, dt, 100.0) for dt in dts]
        orders = [math.log2(e[k] / e[k + 1]) for k in range(2)]
        print(
            f"{split:17s} fixed-point error at h = "
            + ", ".join(f"{dt:.4g}: {x:.3g}" for dt, x in zip(dts, e))
            + f"  (orders {orders[0]:.2f}, {orders[1]:.2f})"
        )
    start = steady.copy()
    s = start.grid.axes_coords[0]
    start[0].data *= 1 + 1e-3 * np.cos(np.pi * s / (2 * a.s0))
    for split in ("lie", "forward-backward"):  # compile both first
        timed_run(eq, start, split, 0.2)
    res = {}
    for split in ("lie", "forward-backward"):
        w, n, f = timed_run(eq, start, split, a.t_end)
        res[split] = f
        print(f"{split:17s} t_end = {a.t_end:g}: {w:.2f} s wall, {n} sub-steps")
    d = float(np.max(np.abs(res["lie"].data - res["forward-backward"].data)))
    print(f"max |lie − forward-backward| at t_end: {d:.3g}")


if __name__ == "__main__":
    main()
