"""Speed of the 2D A–h system on the paper's 1200×600 grid (Figs. 4, 5).

In one run (so that machine load affects all variants alike) it steps
  (a) ShallowChutePDE via the user path eq.solve(state, t_range, dt, solver="euler",
      backend="numba") — which uses the class's fused in-place Euler step,
  (b) the same ShallowChutePDE with fused=False (py-pde's Euler: state += dt*rhs),
  (c) the same equations as py-pde's generic pde.PDE string expressions,
and prints cell-steps per second, their ratios, and compile time separately
(compile = wall time of a 1-step solve; every solve recompiles). With --fig4 it then times
the full triangular avalanche of Fig. 4 (t = 250, dt = 0.025) through eq.solve, compile
included.

    python scripts/benchmark_shallow_chute.py [--steps 200] [--fig4] [--nx 1200 --ny 600]
"""

from __future__ import annotations

import argparse
import time

import numba
import pde

from pde_granular import ShallowChutePDE

PAR = dict(alpha=0.15, beta=0.25, delta0=1.2)  # Fig. 4
H0 = 3.0


def generic_pde():
    d = f"({PAR['delta0']} - {PAR['beta']}*d_dx(h))"
    rhs = {
        "A": f"({d} - 1 - pi**2/(4*h**2))*A + laplace(A) + 8*(2 - {d})/(3*pi)*A**2 - 0.75*A**3",
        "h": f"-{PAR['alpha']}*d_dx(h**3*A)",
    }
    return pde.PDE(rhs, bc={"x": {"derivative": 0}, "y": "periodic"})


def measure(name, eq, state, steps, dt):
    """Compile time and steady cost per step from ONE solve: a callback records the wall
    clock at t=0 (after compilation), after the first step and at the end."""
    stamps = []
    tr = pde.trackers.CallbackTracker(
        lambda s, t: stamps.append((time.perf_counter(), time.process_time())),
        interrupts=[0.0, dt, steps * dt])
    t0 = time.perf_counter()
    eq.solve(state.copy(), t_range=steps * dt, dt=dt, solver="euler", backend="numba",
             tracker=[tr])
    compile_s = stamps[0][0] - t0
    per_step = (stamps[-1][0] - stamps[1][0]) / (steps - 1)
    cpu_step = (stamps[-1][1] - stamps[1][1]) / (steps - 1)
    rate = state.grid.num_cells / per_step
    print(f"{name:<34} compile {compile_s:6.2f} s   {per_step * 1e3:9.2f} ms/step wall "
          f"({cpu_step * 1e3:8.2f} ms CPU)   {rate / 1e6:8.2f} Mcell-steps/s", flush=True)
    return rate, compile_s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=1200)
    ap.add_argument("--ny", type=int, default=600)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--generic-steps", type=int, default=20)
    ap.add_argument("--dt", type=float, default=0.025)
    ap.add_argument("--fig4", action="store_true", help="also time Fig. 4 to t=250")
    ap.add_argument("--threads", default="auto",
                    help="threads of the fused step for (a) and --fig4 (default: the class "
                         "default 'auto' = py-pde's multithreading policy)")
    ap.add_argument("--repeat", type=int, default=2,
                    help="measure (a) and (c) this many times, alternating (load noise)")
    args = ap.parse_args(argv)
    threads = args.threads if args.threads == "auto" else int(args.threads)

    grid = ShallowChutePDE.make_grid(400.0, args.nx, 200.0, args.ny)
    eq = ShallowChutePDE(**PAR, threads=threads)
    state = eq.initial_state(grid, H0, bump_amplitude=1.0, bump_width=5.0)
    # develop an avalanche first so that all terms are active (A ≠ 0 on part of the grid)
    state = eq.solve(state, t_range=20 * args.dt, dt=args.dt, solver="euler", backend="numba",
                     tracker=None)
    print(f"grid {args.nx}×{args.ny} = {grid.num_cells} cells, dt={args.dt}; "
          f"pde {pde.__version__}; numba threads {numba.get_num_threads()}; py-pde "
          f"multithreading '{pde.config['backend.numba.multithreading']}'")
    gen_state = pde.FieldCollection([pde.ScalarField(grid, state[0].data, label="A"),
                                     pde.ScalarField(grid, state[1].data, label="h")])
    gen_eq = generic_pde()
    n_thr = eq.threads_for(grid)
    serial_eq = ShallowChutePDE(**PAR, threads=1)
    fused, generic, serial = [], [], []
    for _ in range(max(1, args.repeat)):
        fused.append(measure(f"(a) ShallowChutePDE fused, threads={args.threads}→{n_thr}", eq,
                             state, args.steps, args.dt)[0])
        serial.append(measure("(a1) ShallowChutePDE fused, threads=1", serial_eq, state,
                              args.steps, args.dt)[0])
        generic.append(measure("(c) generic pde.PDE strings", gen_eq, gen_state,
                               args.generic_steps, args.dt)[0])
    unfused, _ = measure("(b) ShallowChutePDE, py-pde Euler", ShallowChutePDE(**PAR, fused=False),
                         state, max(args.steps // 4, 5), args.dt)
    f, g, s1 = max(fused), max(generic), max(serial)  # best of the repeats for each
    print(f"ratio (a)/(c) = {f / g:.1f}×  [each repeat: "
          f"{', '.join(f'{a / c:.1f}' for a, c in zip(fused, generic))}]   "
          f"(a1)/(c) = {s1 / g:.1f}×   (a)/(a1) = {f / s1:.2f}×   (a)/(b) = {f / unfused:.1f}×   "
          f"(b)/(c) = {unfused / g:.1f}×   (target (a)/(c) >= 30×)")
    if args.fig4:
        s0 = eq.initial_state(grid, H0, bump_amplitude=1.0, bump_width=5.0)
        t0, c0 = time.perf_counter(), time.process_time()
        final = eq.solve(s0, t_range=250.0, dt=args.dt, solver="euler", backend="numba",
                         tracker=None)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        print(f"Fig. 4 (t=250, {int(round(250 / args.dt))} steps, threads={args.threads}→{n_thr}) "
              f"via eq.solve: {wall:.1f} s wall, "
              f"{cpu:.1f} s CPU of this process, incl. compile (target <= 45 s wall); "
              f"max h = {final[1].data.max():.3f}")
    try:
        import os

        print(f"load average during the run: {os.getloadavg()}")
    except OSError:  # pragma: no cover
        pass


if __name__ == "__main__":
    main()
