"""Cost of a tracker interrupt on the Couette SciPy path, measured in one run.

    python scripts/benchmarks/couette_interrupts.py [--repeat 5] [--W 3.0]

The run of couette-bifurcation's quick sweep at one W (log form, ``solver=
"scipy-continuous"``, BDF, rtol = 1e-7, dz = 0.5, S0 = 0.1, Γ = 0.01, t = 600, from
S = 1) with the stick-slip tracker sampling every 0.25 and every 5 time units. The
integrator takes the same steps in both (it is not restarted at an interrupt; the
samples come from its dense output, and the script checks that both end on the same
bits), so the difference of the two times over the difference of the sample counts is
the cost of one interrupt: py-pde's controller, the tracker, the run guard and the
solver's state hand-over. Printed: the best of `--repeat` runs of each, side by side,
the cost per interrupt and its share of the 0.25-sampled run.
"""

from __future__ import annotations

import argparse
import time

from pde_granular.pdes.couette import CouetteLogPDE
from pde_granular.runner import simulate
from pde_granular.trackers.stick_slip import StickSlipTracker

S0, GAMMA, L, DZ, T_END, RTOL = 0.1, 0.01, 60.0, 0.5, 600.0, 1e-7


def tracked_run(W: float, sample: float):
    """(wall time, samples, S at the end, integrator steps) of one tracked run."""
    eq = CouetteLogPDE(W=W, S0=S0, Gamma=GAMMA)
    grid = eq.make_grid(L=L, dz=DZ)
    tracker = StickSlipTracker.for_model(eq, interrupts=sample, transient=0.5)
    state = eq.initial_state(grid, S=1.0)
    t0 = time.perf_counter()
    _, info = simulate(
        eq, state, t_end=T_END, trackers=[tracker], quiet=True,
        solver="scipy-continuous", method="BDF", rtol=RTOL, atol=RTOL,
    )  # fmt: skip
    wall = time.perf_counter() - t0
    return wall, len(tracker.times), tracker.S[-1], info["solver"].get("steps")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs of each sampling (best kept)")
    ap.add_argument("--W", type=float, default=3.0, help="pulling speed (3: stick-slip)")
    args = ap.parse_args(argv)
    tracked_run(args.W, 5.0)  # load the cached kernels
    best = {}
    for _ in range(max(args.repeat, 1)):
        for sample in (0.25, 5.0):  # alternating: machine drift affects both alike
            r = tracked_run(args.W, sample)
            if sample not in best or r[0] < best[sample][0]:
                best[sample] = r
    (a, na, Sa, steps_a), (b, nb, Sb, steps_b) = best[0.25], best[5.0]
    print(
        f"Couette W={args.W:g}, t={T_END:g}, BDF rtol={RTOL:g}, dz={DZ:g} (best of {args.repeat})"
    )
    print(f"  samples every 0.25: {a:.3f} s, {na} samples, {steps_a} integrator steps")
    print(f"  samples every 5   : {b:.3f} s, {nb} samples, {steps_b} integrator steps")
    if Sa != Sb:
        print(f"  the two runs end apart (S {Sa!r} vs {Sb!r}): the interrupts changed the steps")
        return 1
    per = (a - b) / (na - nb)
    print(f"  one interrupt: {per * 1e6:.1f} us; {per * na / a:.0%} of the 0.25-sampled run")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
