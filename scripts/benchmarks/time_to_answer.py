"""Time to answer: the whole ``pde-granular run SCENE --quick`` process, warm.

Runs the command and ``python -c "import pde"`` alternately, `repeat` times each, in
fresh processes (one warm-up run first, so numba's on-disk cache is filled), and prints
the median wall time of each and their ratio. The ratio is what to compare between
machines or under load: the absolute numbers scale with the machine's speed and load,
the ratio much less. ``--importtime`` also prints the slowest imports of one run
(``python -X importtime``).

    python scripts/benchmarks/time_to_answer.py                # front, 5 repeats
    python scripts/benchmarks/time_to_answer.py --scene couette --repeat 3 --importtime
    python scripts/benchmarks/time_to_answer.py --compare /path/to/other/checkout

``--compare SRC`` also runs the command with ``PYTHONPATH=SRC`` (another checkout of the
package, e.g. before a change), interleaved with the others: a before/after ratio
measured side by side under the same load.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time

#: CPU seconds (user + system) of each timed child, in the order of the `wall` calls
CPU: list[float] = []


def wall(cmd: list[str], src: str | None = None) -> float:
    """Wall time of `cmd` in a fresh process (its CPU time is appended to :data:`CPU`)."""
    env = dict(os.environ, PYTHONPATH=src) if src else None
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    elapsed = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    CPU.append(after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return elapsed


def slowest_imports(cmd: list[str], top: int = 15) -> list[tuple[int, str]]:
    """(cumulative µs, module) of the `top` slowest top-level imports of `cmd`."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", *cmd[1:]],
        capture_output=True,
        text=True,
        check=True,
    )
    rows = []
    for line in proc.stderr.splitlines():
        if not line.startswith("import time:") or "cumulative" in line:
            continue
        _, cumulative, name = line.split("|")
        if name.startswith("  "):  # nested import: counted in its parent
            continue
        rows.append((int(cumulative), name.strip()))
    return sorted(rows, reverse=True)[:top]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="front")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--importtime", action="store_true", help="list the slowest imports")
    ap.add_argument("--compare", metavar="SRC", help="also time the checkout at SRC")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as out:
        run = [sys.executable, "-m", "pde_granular.cli", "run", args.scene, "--quick"]
        run += ["--quiet", "--json", "--outdir", out]
        ref = [sys.executable, "-c", "import pde"]
        wall(run)  # warm-up: numba's cache, the OS file cache
        if args.compare:
            wall(run, args.compare)
        runs, refs, others = [], [], []
        cpu_runs, cpu_others = [], []
        for _ in range(args.repeat):
            runs.append(wall(run))
            cpu_runs.append(CPU[-1])
            refs.append(wall(ref))
            if args.compare:
                others.append(wall(run, args.compare))
                cpu_others.append(CPU[-1])
        if args.importtime:
            for us, name in slowest_imports(run):
                print(f"  {us / 1e6:7.3f} s  {name}")
    t_run, t_ref = statistics.median(runs), statistics.median(refs)
    print(
        f"run {args.scene} --quick: median {t_run:.2f} s of {args.repeat} ({min(runs):.2f}–{max(runs):.2f})"
    )
    print(f"import pde:         median {t_ref:.2f} s ({min(refs):.2f}–{max(refs):.2f})")
    print(f"ratio run / import pde: {t_run / t_ref:.2f}")
    print(f"CPU time of the run: median {statistics.median(cpu_runs):.2f} s")
    if others:
        t_other = statistics.median(others)
        print(
            f"run with PYTHONPATH={args.compare}: median {t_other:.2f} s "
            f"({min(others):.2f}–{max(others):.2f}); ratio to import pde {t_other / t_ref:.2f}, "
            f"this checkout / that one {t_run / t_other:.2f}; its CPU time: median "
            f"{statistics.median(cpu_others):.2f} s"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
