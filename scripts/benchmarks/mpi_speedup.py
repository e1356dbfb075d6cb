"""Speed-up of a distributed run on N MPI ranks over the serial run of the same problem.

The problem (``--model``) is

  op      the 2D order-parameter model (Eq. op-eq1a) on an (x, z) grid with ρ = 1 at the
          bottom, ρ_z = 0 at the surface and ρ_x = 0 at the ends (nx × nz cells);
  fs2d    the order-parameter chute with a free surface (FreeSurfaceChutePDE) on its
          (x, ξ) grid, nx × nz cells: a static layer h0 = 5.5 at δ0 = 1.07 with an
          avalanche seed in the middle, free outflow;
  fs3d    the same on the (x, y, ξ) grid, nx × ny × nz cells, y periodic: decomposed
          over the surface directions (x, or x and y), every column (ξ) whole on one
          rank, the h flux and the ghost columns crossing the cut,

explicit Euler at a fixed step. In one run (so that machine load affects both alike; with --repeats the variants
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

    python scripts/benchmarks/mpi_speedup.py [--model op] [--nx 1024 --nz 64] [--ny 64]
        [--steps 2000] [-n 2] [--repeats 1] [--capacity]

e.g. a ~10⁶-cell 3D chute: ``--model fs3d --nx 512 --ny 128 --nz 16 --steps 400
--repeats 2 --capacity``.

Needs the optional extra: pip install ".[mpi]".
"""

from __future__ import annotations

import argparse
import os

import numpy as np
from pde import ScalarField

from pde_granular.distributed import run_with_mpiexec
from pde_granular.pdes.free_surface_chute import FreeSurfaceChutePDE
from pde_granular.pdes.order_parameter import OrderParameterPDE

MODELS = ("op", "fs2d", "fs3d")


def problem(nx: int, nz: int, dx: float = 0.5, *, model: str = "op", ny: int = 64):
    """The benchmark problem `model` (module docstring): model, initial state, step."""
    if model == "op":
        eq = OrderParameterPDE(delta=0.5)
        grid = eq.make_grid(h=nz * dx, dz=dx, width=nx * dx, dx=dx, periodic=False)
        x, z = grid.cell_coords[..., 0], grid.cell_coords[..., 1]
        rho = 0.5 + 0.3 * np.sin(6 * np.pi * x / (nx * dx)) * np.cos(np.pi * z / (2 * nz * dx))
        return eq, ScalarField(grid, rho), eq.stable_dt(grid)
    if model not in MODELS:
        raise SystemExit(f"--model {model!r}: one of {', '.join(MODELS)}")
    # the step limit is computed for h in [h_min, h_max] (stable_dt without a state)
    eq = FreeSurfaceChutePDE(delta0=1.07, beta=0.25, mu=0.4, outlet="free", h_min=4.0, h_max=8.0)
    L, dx_fs = nx * 1.0, 1.0  # the scenes' surface resolution, dx = 1 grain size
    if model == "fs2d":
        grid = eq.make_grid(L=L, nx=nx, nz=nz)
    else:
        grid = eq.make_grid(L=L, nx=nx, nz=nz, W=ny * dx_fs, ny=ny, periodic_y=True)
    state = eq.initial_state(grid, "static", h0=5.5, bump=0.5, bump_width=5.0, bump_position=L / 2)
    return eq, state, eq.stable_dt(grid)


def _capacity(args, env) -> float:
    """Variant (c): cell-steps/s of N processes each stepping the problem cut by N in x
    serially at the same time (``mpiexec -n N``, no exchange; they wait for each other
    at the tracker intervals, so the slowest sets the pace)."""
    eq, part, dt = problem(args.nx // args.ranks, args.nz, model=args.model, ny=args.ny)
    _, info = run_with_mpiexec(
        eq, part, args.steps * dt, dt, n=args.ranks, independent=True, env=env, timeout=3600
    )
    steps = info["timed_t"] / dt
    return args.ranks * part.grid.num_cells * steps / info["timed_wall_s"]


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", choices=MODELS, default="op")
    ap.add_argument("--nx", type=int, default=1024)
    ap.add_argument("--ny", type=int, default=64, help="y cells (fs3d)")
    ap.add_argument("--nz", type=int, default=64)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("-n", "--ranks", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--capacity", action="store_true", help="also run variant (c)")
    args = ap.parse_args(argv)
    eq, state, dt = problem(args.nx, args.nz, model=args.model, ny=args.ny)
    print(f"model {args.model}: grid {state.grid.shape}, dt = {dt:.4g}", flush=True)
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
    change = float(np.max(np.abs(finals["serial"] - state.data)))
    print(f"max |serial - mpi| of the final state: {diff:.2e} (the run changed it by {change:.2e})")
    return {"rates": rates, "speedup": speedup, "max_difference": diff}


if __name__ == "__main__":
    main()
