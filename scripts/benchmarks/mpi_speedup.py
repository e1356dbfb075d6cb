"""Speed-up of a distributed run on N MPI ranks over the serial run of the same problem.

The problem is the 2D order-parameter model (Eq. op-eq1a) on an (x, z) grid with ρ = 1
at the bottom, ρ_z = 0 at the surface and ρ_x = 0 at the ends, explicit Euler at a fixed
step. In one run (so that machine load affects both alike; with --repeats the variants
alternate) it steps

  (s) the serial run: py-pde's Euler with the model's compiled right-hand side, one
      process (``run_with_mpiexec(..., n=0)``),
  (m) the same on ``mpiexec -n N`` with ``solver="explicit_mpi"``, split over x with the
      columns whole (:func:`pde_granular.distributed.surface_decomposition`),

  (c) with --capacity, N serial runs of the problem cut by N in x (nx/N columns each) at
      the same time in N processes (``mpiexec -n N``, no exchange): the speed-up the
      machine gives N processes at that moment (on a loaded machine it is below N, and
      (m) cannot beat it),

and prints cell-steps per second of each (wall time from the end of the first tracker
interval to the end of the run: compiling, which every solve repeats on every rank, is
not counted, the ghost exchange and the field gathers at the tracker intervals are), the
speed-up m/s and the largest difference of the two final states. Each process runs with
NUMBA_NUM_THREADS=1, so N ranks use N cores.

    python scripts/benchmarks/mpi_speedup.py [--nx 1024 --nz 64] [--steps 2000] [-n 2] [--repeats 1] [--capacity]

Needs the optional extra: pip install ".[mpi]".
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from pde import ScalarField

from pde_granular.distributed import run_with_mpiexec
from pde_granular.pdes.order_parameter import OrderParameterPDE


def problem(nx: int, nz: int, dx: float = 0.5):
    """The benchmark problem: model, initial state and the explicit step."""
    eq = OrderParameterPDE(delta=0.5)
    grid = eq.make_grid(h=nz * dx, dz=dx, width=nx * dx, dx=dx, periodic=False)
    x, z = grid.cell_coords[..., 0], grid.cell_coords[..., 1]
    rho = 0.5 + 0.3 * np.sin(6 * np.pi * x / (nx * dx)) * np.cos(np.pi * z / (2 * nz * dx))
    return eq, ScalarField(grid, rho), eq.stable_dt(grid)


def _capacity(args, env) -> float:
    """Variant (c): cell-steps/s of N processes each stepping the problem cut by N in x
    serially at the same time (``mpiexec -n N``, no exchange; they wait for each other
    at the tracker intervals, so the slowest sets the pace)."""
    eq, part, dt = problem(args.nx // args.ranks, args.nz)
    _, info = run_with_mpiexec(
        eq, part, args.steps * dt, dt, n=args.ranks, independent=True, env=env, timeout=3600
    )
    steps = info["timed_t"] / dt
    return args.ranks * part.grid.num_cells * steps / info["timed_wall_s"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nx", type=int, default=1024)
    ap.add_argument("--nz", type=int, default=64)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("-n", "--ranks", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--capacity", action="store_true", help="also run variant (c)")
    args = ap.parse_args(argv)
    eq, state, dt = problem(args.nx, args.nz)
    t_range = args.steps * dt
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    cells = state.grid.num_cells
    rates: dict[str, list[float]] = {"serial": [], f"mpi-{args.ranks}": []}
    finals = {}
    for _ in range(args.repeats):
        for name, n in (("serial", 0), (f"mpi-{args.ranks}", args.ranks)):
            final, info = run_with_mpiexec(eq, state, t_range, dt, n=n, env=env, timeout=3600)
            steps = info["timed_t"] / dt
            rates[name].append(cells * steps / info["timed_wall_s"])
            finals[name] = final.data
            print(
                f"{name:>8}: {cells} cells, {steps:.0f} timed steps in "
                f"{info['timed_wall_s']:.3f} s -> {rates[name][-1]:.3e} cell-steps/s "
                f"(decomposition {info['decomposition']})",
                flush=True,
            )
        if args.capacity:
            rates.setdefault("capacity", []).append(_capacity(args, env))
            print(
                f"capacity: {rates['capacity'][-1]:.3e} cell-steps/s (the parts stepped at once, no exchange)"
            )
    best = {k: max(v) for k, v in rates.items()}
    speedup = best[f"mpi-{args.ranks}"] / best["serial"]
    diff = float(np.max(np.abs(finals["serial"] - finals[f"mpi-{args.ranks}"])))
    print(f"speed-up on {args.ranks} ranks (best of {args.repeats}): {speedup:.2f}")
    if args.capacity:
        print(f"capacity of {args.ranks} processes now: {best['capacity'] / best['serial']:.2f}")
    print(f"max |serial - mpi| of the final state: {diff:.2e}")
    return {"rates": rates, "speedup": speedup, "max_difference": diff}


if __name__ == "__main__":
    main()
