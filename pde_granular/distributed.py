"""Distributed runs of the package's models on py-pde's MPI support (optional extra).

A model run with py-pde's ``solver="explicit_mpi"`` under ``mpiexec -n N`` is cut into
N sub-grids; each rank steps its part and the ranks exchange one layer of ghost cells
through py-pde's boundary-condition machinery (``_MPIBC``) whenever the model's compiled
right-hand side sets its ghost cells with ``backend.make_ghost_cell_setter``. Here the cut
runs over the *surface* (horizontal) directions only: the last grid axis (z, or ξ) is
never split, so every column stays whole on one rank and column integrals need no
communication (:func:`surface_decomposition`).

Two ways to use it:

* inside a script started with ``mpiexec -n 2 python script.py``: build the model and
  state as usual and call :func:`solve_distributed` (the result is on rank 0, ``None``
  on the other ranks);
* from an ordinary (serial) Python process: :func:`run_with_mpiexec` writes the model's
  ``spec()`` and the state to a temporary folder, starts
  ``mpiexec -n N python -m pde_granular.distributed <job>`` and reads the result back.

Which models run correctly this way is listed in :data:`MPI_MODELS` (checked against
the serial run by the tests); the others fill their own ghost cells inside their
compiled kernels and would silently couple a sub-grid to itself instead of to its
neighbour, so :func:`solve_distributed` refuses them.

Requirements (``pip install "pde-granular[mpi]"``): mpi4py, numba-mpi and an MPI
implementation with ``mpiexec`` (the ``mpich`` wheel from PyPI installs ``mpiexec`` into
the environment's ``bin``). :func:`require_mpi` names whatever is missing.
"""

from __future__ import annotations

import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .errors import GranularError, ParameterError

__all__ = [
    "MPI_EXTRA",
    "MPI_MODELS",
    "MPIUnavailable",
    "find_mpiexec",
    "missing_mpi_parts",
    "require_mpi",
    "surface_decomposition",
    "solve_distributed",
    "run_with_mpiexec",
]

#: how to install what distributed runs need
MPI_EXTRA = 'pip install "pde-granular[mpi]"  (mpi4py, numba-mpi, mpich)'

#: models whose compiled right-hand side sets every ghost cell through py-pde's
#: ghost-cell setter, so that ``explicit_mpi`` exchanges the internal boundaries; each is
#: compared with the serial run in tests/test_mpi.py. Value: the grid dimensions checked.
MPI_MODELS = {"OrderParameterPDE": (2,), "FreeSurfaceChutePDE": (2, 3)}

#: what models not in MPI_MODELS need (the error message of solve_distributed)
MPI_REQUIREMENT = (
    "its compiled right-hand side (make_evolution_rate) must set the ghost cells of the "
    "split axes through py-pde's ghost-cell setter (backend.make_ghost_cell_setter of "
    "grid.get_boundary_conditions(bc)) on the local sub-grid instead of filling them "
    "itself (periodic wrap / copy), and take global sums through "
    "grid.make_integrator(backend=backend)"
)


class MPIUnavailable(GranularError, RuntimeError):
    """A distributed run was asked for but a part of the MPI stack is missing."""


def find_mpiexec() -> str | None:
    """Path of ``mpiexec``: on ``PATH``, else beside the running interpreter (the ``bin``
    of a virtual environment that is not activated, where the ``mpich`` wheel puts it)."""
    found = shutil.which("mpiexec")
    if found:
        return found
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() and os.access(here, os.X_OK) else None


def missing_mpi_parts() -> list[str]:
    """Names of the missing parts of the MPI stack (empty when everything is there)."""
    missing = []
    for module, package in (("mpi4py", "mpi4py"), ("numba_mpi", "numba-mpi")):
        if importlib.util.find_spec(module) is None:
            missing.append(f"the Python package {package}")
    if find_mpiexec() is None:
        missing.append("an MPI launcher `mpiexec` (e.g. the mpich wheel)")
    return missing


def require_mpi() -> None:
    """Raise :class:`MPIUnavailable` naming every missing part of the MPI stack."""
    missing = missing_mpi_parts()
    if missing:
        raise MPIUnavailable(
            "distributed runs need " + ", ".join(missing) + f"; install them with {MPI_EXTRA}"
        )


def surface_decomposition(shape, size: int) -> list[int]:
    """Ranks per grid axis for `size` ranks on a grid of `shape`: the last axis (z/ξ,
    the columns) is never split; over the others (x, or x and y) the factorisation of
    `size` with the smallest exchanged surface is chosen, each part keeping ≥ 2 cells.

    >>> surface_decomposition((64, 16), 2)
    [2, 1]
    >>> surface_decomposition((64, 32, 8), 4)
    [2, 2, 1]
    """
    shape = tuple(int(n) for n in shape)
    size = int(size)
    if size < 1:
        raise ParameterError(f"size={size} must be >= 1")
    if len(shape) < 2:
        raise ParameterError(
            "a surface decomposition needs a grid with horizontal axes and a last (column) "
            f"axis; got a {len(shape)}D grid"
        )
    surface = shape[:-1]

    def splits(n_axes, remaining):
        if n_axes == 1:
            yield (remaining,)
            return
        for p in range(1, remaining + 1):
            if remaining % p == 0:
                for rest in splits(n_axes - 1, remaining // p):
                    yield (p, *rest)

    best = None
    for parts in splits(len(surface), size):
        if any(n < 2 * p for n, p in zip(surface, parts)):
            continue
        # cells of the cut faces: a cut normal to axis a has the other surface extents
        cost = sum(
            (p - 1) * int(np.prod([m for b, m in enumerate(surface) if b != a]))
            for a, p in enumerate(parts)
        )
        if best is None or cost < best[0]:
            best = (cost, parts)
    if best is None:
        raise ParameterError(
            f"cannot split the surface {surface} over {size} ranks with >= 2 cells per "
            "rank along each split axis; use fewer ranks or a larger grid"
        )
    return [*best[1], 1]


def _check_model(eq, grid, allow_unverified: bool) -> None:
    name = type(eq).__name__
    dims = MPI_MODELS.get(name)
    if allow_unverified or (dims is not None and grid.num_axes in dims):
        return
    where = f" on a {grid.num_axes}D grid" if dims is not None else ""
    verified = ", ".join(f"{k} {'/'.join(map(str, v))}D" for k, v in MPI_MODELS.items())
    raise ParameterError(
        f"{name}{where} is not verified for distributed runs: {MPI_REQUIREMENT} "
        f"(verified: {verified}); "
        "allow_unverified=True runs it anyway"
    )


def solve_distributed(
    eq,
    state,
    t_range,
    dt: float,
    *,
    tracker=None,
    decomposition=None,
    allow_unverified: bool = False,
    ret_info: bool = False,
):
    """Explicit Euler with fixed `dt` on py-pde's ``explicit_mpi`` solver, decomposed
    over the surface axes (:func:`surface_decomposition` unless `decomposition` is
    given; the last axis must stay whole). Call it on every rank of an ``mpiexec`` run;
    returns the final state on rank 0 and ``None`` on the others (with `ret_info`:
    ``(state, info)``). Without ``mpiexec`` (one process) it runs serially."""
    grid = state.grid
    _check_model(eq, grid, allow_unverified)
    require_mpi()
    from pde.tools import mpi

    if decomposition is None:
        decomposition = surface_decomposition(grid.shape, mpi.size)
    decomposition = [int(d) for d in decomposition]
    if len(decomposition) != grid.num_axes or decomposition[-1] != 1:
        raise ParameterError(
            f"decomposition={decomposition} must give one entry per axis "
            f"({grid.num_axes}) and 1 for the last (column) axis"
        )
    if hasattr(eq, "check_dt"):
        eq.check_dt(dt, grid, solver="explicit_mpi")
    out = eq.solve(
        state,
        t_range=t_range,
        dt=dt,
        tracker=tracker,
        solver="explicit_mpi",
        backend="auto",
        decomposition=decomposition,
        ret_info=True,
    )
    result, info = out if isinstance(out, tuple) else (out, None)
    if not mpi.is_main:
        return (None, None) if ret_info else None
    return (result, info) if ret_info else result


# -- the job protocol of run_with_mpiexec --------------------------------------------------
def _write_state(path: Path, state) -> dict:
    from pde import FieldCollection

    grid = state.grid
    np.save(path / "state.npy", np.asarray(state.data))
    return {
        "bounds": [list(map(float, b)) for b in grid.axes_bounds],
        "shape": [int(n) for n in grid.shape],
        "periodic": [bool(p) for p in grid.periodic],
        "collection": isinstance(state, FieldCollection),
        "labels": [f.label for f in state] if isinstance(state, FieldCollection) else None,
    }


def _read_state(meta: dict, data: np.ndarray):
    from pde import CartesianGrid, FieldCollection, ScalarField

    grid = CartesianGrid(meta["bounds"], meta["shape"], periodic=meta["periodic"])
    if meta["collection"]:
        return FieldCollection(
            [ScalarField(grid, d, label=lab) for d, lab in zip(data, meta["labels"])]
        )
    return ScalarField(grid, data)


def _run_job(job_dir: Path) -> None:
    """Worker: read the job in `job_dir`, run it, write ``result.npy``/``result.json``
    on rank 0 (wall time measured between the first and last timing interval, so that
    compiling is not counted)."""
    from pde import CallbackTracker

    from .pdes.base import GranularPDE

    job = json.loads((job_dir / "job.json").read_text())
    eq = GranularPDE.from_spec(job["spec"])
    state = _read_state(job["state"], np.load(job_dir / "state.npy"))
    stamps: list[tuple[float, float]] = []
    independent = job["solver"] == "euler-every-rank"
    if independent:  # every rank steps its own copy; the stamps wait for all ranks
        from mpi4py import MPI

    def stamp(_state, t):
        if independent:
            MPI.COMM_WORLD.Barrier()
        stamps.append((float(t), time.perf_counter()))

    tracker = CallbackTracker(stamp, interrupts=job["interval"])
    if job["solver"] == "explicit_mpi":
        result, info = solve_distributed(
            eq,
            state,
            job["t_range"],
            job["dt"],
            tracker=tracker,
            allow_unverified=job["allow_unverified"],
            ret_info=True,
        )
    else:
        result, info = eq.solve(
            state,
            t_range=job["t_range"],
            dt=job["dt"],
            tracker=tracker,
            solver="euler",
            backend="numba",
            ret_info=True,
        )
    from pde.tools import mpi

    if result is None or not mpi.is_main:  # not rank 0
        return

    np.save(job_dir / "result.npy", np.asarray(result.data))
    (t0, w0), (t1, w1) = stamps[1], stamps[-1]
    solver_info = info.get("solver", {}) if info else {}
    (job_dir / "result.json").write_text(
        json.dumps(
            {
                "ranks": mpi.size,
                "decomposition": [int(d) for d in solver_info.get("grid_decomposition", [1])],
                "steps": int(solver_info.get("steps", 0)),
                "timed_t": t1 - t0,
                "timed_wall_s": w1 - w0,
            }
        )
    )


def run_with_mpiexec(
    eq,
    state,
    t_range: float,
    dt: float,
    *,
    n: int = 2,
    interval: float | None = None,
    allow_unverified: bool = False,
    independent: bool = False,
    timeout: float = 600.0,
    env: dict | None = None,
):
    """Run ``eq`` from `state` for `t_range` with fixed `dt` on `n` MPI ranks
    (``mpiexec -n n python -m pde_granular.distributed``) from a serial process; ``n=0``
    runs the same job serially (``solver="euler"``, one process, no mpiexec) for
    side-by-side timing. The model must be rebuildable from ``eq.spec()`` and the state a
    ScalarField or FieldCollection on a CartesianGrid.

    Returns ``(final state, info)``; info has ``ranks``, ``decomposition``, ``steps`` and
    ``timed_wall_s`` over ``timed_t`` of model time (from the first tracker interval of
    length `interval`, default t_range/5, to the end: compiling excluded).

    ``independent=True`` (with n ≥ 1): every rank runs the whole job serially on its own
    copy, the ranks waiting for each other at each tracker interval, no ghost exchange —
    the throughput n processes get from the machine at that moment (benchmarks)."""
    if n < 0 or int(n) != n:
        raise ParameterError(f"n={n!r} must be an integer >= 0 (0: serial)")
    if n > 0:
        require_mpi()
    interval = float(t_range) / 5 if interval is None else float(interval)
    with tempfile.TemporaryDirectory(prefix="pde-granular-mpi-") as tmp:
        job_dir = Path(tmp)
        meta = _write_state(job_dir, state)
        job = {
            "spec": eq.spec(),
            "state": meta,
            "t_range": float(t_range),
            "dt": float(dt),
            "interval": interval,
            "solver": "euler"
            if n == 0
            else ("euler-every-rank" if independent else "explicit_mpi"),
            "allow_unverified": bool(allow_unverified),
        }
        (job_dir / "job.json").write_text(json.dumps(job))
        cmd = [sys.executable, "-m", "pde_granular.distributed", str(job_dir)]
        if n > 0:
            cmd = [find_mpiexec(), "-n", str(int(n)), *cmd]
        run_env = dict(os.environ if env is None else env)
        # the launcher's bin first, so that mpiexec finds its helpers (hydra_pmi_proxy)
        run_env["PATH"] = os.pathsep.join(
            [str(Path(sys.executable).parent), run_env.get("PATH", "")]
        )
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=run_env)
        if proc.returncode != 0 or not (job_dir / "result.json").exists():
            raise GranularError(
                f"distributed run {' '.join(cmd)} failed (exit {proc.returncode}):\n"
                f"{proc.stderr[-3000:]}"
            )
        info = json.loads((job_dir / "result.json").read_text())
        result = _read_state(meta, np.load(job_dir / "result.npy"))
    return result, info


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m pde_granular.distributed JOB_DIR (see run_with_mpiexec)")
    _run_job(Path(sys.argv[1]))
