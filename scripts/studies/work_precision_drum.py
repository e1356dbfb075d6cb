"""Work-precision of the Sec. IV scenes: error against wall time over dx and the time step.

1. drum (steady profile, s0=50, Ω=0.1 by default, started on Eq. (jj) and run until it
   has relaxed): error of z0(0) and of z0(s) (max over s) against the independent SciPy
   BVP of the steady equations (theory.drum.steady_drum_bvp), the measured order between
   successive dx, and, for comparison, the deviation from the Eq. (jj) profile (a model
   difference: Eq. (jj) omits the wall regularization, so it does not go to zero).
2. deep-avalanche: error of the uphill/downhill front speeds against the finest run.

Each level is run with the sub-cycled explicit solver ("deep-layer-euler") at outer step
dt and sub-step safety factor `safety` (smaller safety = smaller sub-steps).
Prints a table and writes a log-log PNG.

    python scripts/studies/work_precision_drum.py [--tiny] [--out DIR]
"""

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pde_granular import DeepLayerPDE, RotatingDrumPDE  # noqa: E402
from pde_granular.scenes.deep_layer import drum_state  # noqa: E402
from pde_granular.theory.drum import steady_drum_bvp, steady_drum_profile  # noqa: E402
from trackers import FrontTracker  # noqa: E402


def drum_run(dx, safety, s0, omega, t_end):
    eq = RotatingDrumPDE(omega=omega, s0=s0)
    st = drum_state(eq, dx, "theory")
    t0 = time.perf_counter()
    final = eq.solve(
        st,
        t_range=t_end,
        dt=0.1,
        solver="deep-layer-euler",
        backend="numba",
        tracker=None,
        safety=safety,
    )
    return time.perf_counter() - t0, final.grid.axes_coords[0], final[0].data.copy()


def deep_run(dx, safety, L, t_end):
    eq = DeepLayerPDE()
    grid = eq.make_grid(L, dx)
    st = eq.initial_state(grid, delta0=0.75, bump_amplitude=5.0, bump_x=0.48 * L, bump_width=20)
    up = FrontTracker(1.0, field=0, which="first", interrupts=0.5)
    down = FrontTracker(1.0, field=0, which="last", interrupts=0.5)
    t0 = time.perf_counter()
    eq.solve(
        st,
        t_range=t_end,
        dt=0.05,
        solver="deep-layer-euler",
        backend="numba",
        tracker=[up, down],
        safety=safety,
    )
    wall = time.perf_counter() - t0
    return (
        wall,
        -up.speed(t_min=0.3 * t_end, fit_fraction=1)[0],
        down.speed(t_min=0.3 * t_end, fit_fraction=1)[0],
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("out/work_precision_drum"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.tiny:
        s0, omega, t_drum, dxs_drum = 30.0, 0.3, 800.0, [1.0, 0.5]
        L, t_deep, dxs_deep = 300.0, 8.0, [2.0, 1.0]
    else:
        s0, omega, t_drum, dxs_drum = 50.0, 0.1, 3000.0, [1.0, 0.5, 0.25]
        L, t_deep, dxs_deep = 600.0, 30.0, [2.0, 1.0, 0.5, 0.25]
    levels = [(dx, 0.9) for dx in dxs_drum] + [(dxs_drum[-1], 0.45)]
    bvp = steady_drum_bvp(omega, s0)
    print(
        f"drum s0={s0:g} Ω={omega:g} t={t_drum:g}: reference SciPy BVP z0(0) = {bvp.center:.10g} "
        f"(± {bvp.reference_error:.1g})"
    )
    print(
        f"{'dx':>6} {'safety':>6} {'wall s':>8} {'err z0(0)':>10} {'order':>6} {'err max':>10} "
        f"{'vs Eq.jj':>10}"
    )
    drum_rows = []
    for dx, sf in levels:
        wall, s, z = drum_run(dx, sf, s0, omega, t_drum)
        e0 = abs(float(np.interp(0.0, s, z)) - bvp.center)
        emax = float(np.max(np.abs(z - bvp.z0_at(s))))
        jj = float(np.max(np.abs(z - steady_drum_profile(s, omega, s0))))
        prev = drum_rows[-1] if drum_rows and drum_rows[-1][1] == sf else None
        order = np.log(prev[3] / e0) / np.log(prev[0] / dx) if prev and dx != prev[0] else np.nan
        drum_rows.append((dx, sf, wall, e0, emax, jj, order))
        print(f"{dx:6g} {sf:6g} {wall:8.2f} {e0:10.3e} {order:6.2f} {emax:10.3e} {jj:10.3e}")
    deep = [deep_run(dx, 0.9, L, t_deep) for dx in dxs_deep]
    ref_up, ref_down = deep[-1][1], deep[-1][2]
    print(f"deep-avalanche L={L:g} t={t_deep:g}: reference dx={dxs_deep[-1]:g}")
    print(f"{'dx':>6} {'wall s':>8} {'v_up':>8} {'v_down':>8} {'err':>10}")
    deep_rows = []
    for dx, (wall, vu, vd) in zip(dxs_deep[:-1], deep[:-1]):
        err = max(abs(vu - ref_up), abs(vd - ref_down))
        deep_rows.append((dx, wall, err))
        print(f"{dx:6g} {wall:8.2f} {vu:8.4f} {vd:8.4f} {err:10.3e}")
    print(f"{dxs_deep[-1]:6g} {deep[-1][0]:8.2f} {ref_up:8.4f} {ref_down:8.4f}  (reference)")
    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.loglog(
        [r[2] for r in drum_rows],
        [max(r[3], 1e-16) for r in drum_rows],
        "o-",
        label="drum: |z0(0) − BVP|",
    )
    ax.loglog(
        [r[1] for r in deep_rows],
        [max(r[2], 1e-16) for r in deep_rows],
        "s-",
        label="deep avalanche: |Δv| vs finest",
    )
    for r in drum_rows:
        ax.annotate(f"dx={r[0]:g}", (r[2], max(r[3], 1e-16)), fontsize=7)
    for r in deep_rows:
        ax.annotate(f"dx={r[0]:g}", (r[1], max(r[2], 1e-16)), fontsize=7)
    ax.set_xlabel("wall time [s]")
    ax.set_ylabel("error")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out / "work_precision_drum.png", dpi=100)
    print("wrote", args.out / "work_precision_drum.png")
    return drum_rows, deep_rows


if __name__ == "__main__":
    main()
