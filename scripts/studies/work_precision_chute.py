"""Work–precision of the shallow-chute A–h model: front-speed error against wall time for
both schemes (``ShallowChutePDE(scheme="first-order" | "second-order")``).

The observable is the speed of the uphill rear edge (A = 0.1) of a front-triggered 1D
avalanche (δ = 0.8, h0 = 6, α = 0.025, β = 3.15: Fig. 8 parameters; L = 1000, the edge starts
at x = 750, speed between t = 250 and 300), run with the fused step (``solver="euler"``:
forward Euler for the first-order scheme, SSP-RK2 for the second-order one) at
dt = min(0.01, 0.4 dx²). Its error is against the exact speed of the travelling front of
the same equations (SciPy BVP, ``pde_granular.theory.uphill_front``, independent of the
time stepper). Prints one row per run, the measured orders, and the wall time each scheme
needs for a relative error of 1e-3 (interpolated between measured runs, or extrapolated
with the measured order and cost exponent when the runs do not reach it — marked so).

Reusable: :func:`front_speed_point` (one run → one work–precision point) and
:func:`time_to_error` (the wall time for a target error from a list of points).

    python scripts/studies/work_precision_chute.py [--tiny] [--fine]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pde_granular import ShallowChutePDE
from pde_granular.theory import uphill_front

FIG8 = dict(alpha=0.025, beta=3.15, delta0=0.8)
H0 = 6.0
REFERENCE = "exact travelling-front speed (SciPy BVP, theory.uphill_front)"


def front_speed_point(
    scheme: str,
    dx: float,
    *,
    dt: float | None = None,
    L: float = 1000.0,
    x_front: float = 750.0,
    t1: float = 250.0,
    t2: float = 300.0,
    threads: int = 1,
) -> dict:
    """One run of the front-triggered avalanche with `scheme` on a grid of spacing `dx`.

    Returns a work–precision point ``{"scheme", "solver", "resolution", "dt", "wall_s",
    "value", "error", "reference"}``: the uphill edge speed between `t1` and `t2`, its
    relative error against the BVP speed, and the wall time of the two solves (compiled
    kernels cached on disk; the first call of a process also loads them)."""
    eq = ShallowChutePDE(**FIG8, scheme=scheme, threads=threads)
    grid = ShallowChutePDE.make_grid(L=L, N=int(round(L / dx)))
    x = grid.axes_coords[0]
    state = eq.initial_state(grid, "front", h0=H0, front_position=x_front)
    dt = min(0.01, 0.4 * dx * dx) if dt is None else dt

    def edge(A):
        i = int(np.argmax(A > 0.1))
        return x[i - 1] + (0.1 - A[i - 1]) / (A[i] - A[i - 1]) * (x[i] - x[i - 1])

    t0 = time.perf_counter()
    r1 = eq.solve(state, t_range=t1, dt=dt, solver="euler", tracker=None)
    r2 = eq.solve(r1, t_range=t2 - t1, dt=dt, solver="euler", tracker=None)
    wall = time.perf_counter() - t0
    v = (edge(r1[0].data) - edge(r2[0].data)) / (t2 - t1)
    V = uphill_front(FIG8["alpha"], FIG8["beta"], FIG8["delta0"], H0).V
    return {
        "scheme": scheme,
        "solver": "euler" if scheme == "first-order" else "ssp-rk2",
        "resolution": dx,
        "dt": dt,
        "wall_s": wall,
        "value": v,
        "error": abs(v - V) / V,
        "reference": REFERENCE,
    }


def default_dt(dx: float) -> float:
    """The time step of the runs: dt = min(0.01, 0.4 dx²)."""
    return min(0.01, 0.4 * dx * dx)


def time_to_error(points: list[dict], target: float, dt_of=default_dt) -> tuple[float, str]:
    """(wall s, how) for relative error `target` from points of one scheme: log-log
    interpolation between the two runs that bracket it, else extrapolation: the dx that
    the two finest runs' measured order p gives (error ∝ dx^p), at the finest run's wall
    time per cell-step times the cell-steps (L/dx)·(t/dt_of(dx)) of that grid."""
    pts = sorted(points, key=lambda p: -p["resolution"])
    for a, b in zip(pts, pts[1:]):
        if a["error"] >= target >= b["error"]:
            w = np.interp(
                np.log(target),
                [np.log(b["error"]), np.log(a["error"])],
                [np.log(b["wall_s"]), np.log(a["wall_s"])],
            )
            return float(np.exp(w)), "interpolated"
    a, b = pts[-2], pts[-1]
    p = np.log(a["error"] / b["error"]) / np.log(a["resolution"] / b["resolution"])
    dx = b["resolution"] * (target / b["error"]) ** (1 / p)
    wall = b["wall_s"] * (b["resolution"] / dx) * (b["dt"] / dt_of(dx))
    return float(wall), f"extrapolated: order {p:.2f} gives dx ≈ {dx:.3g}, dt = {dt_of(dx):.3g}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="coarse grids only (seconds)")
    ap.add_argument("--fine", action="store_true", help="add dx = 0.0625 (first order)")
    args = ap.parse_args(argv)
    ladders = {
        "second-order": [1.0, 0.5] if args.tiny else [1.0, 0.5, 0.25, 0.125],
        "first-order": [1.0, 0.5]
        if args.tiny
        else [1.0, 0.5, 0.25, 0.125] + ([0.0625] if args.fine else []),
    }
    front_speed_point("first-order", 2.0, t1=10.0, t2=20.0)  # load the cached kernels
    front_speed_point("second-order", 2.0, t1=10.0, t2=20.0)
    print(f"reference: {REFERENCE}")
    print(f"{'scheme':<13} {'dx':>7} {'dt':>8} {'speed':>10} {'rel. error':>11} {'wall s':>8}")
    results = {}
    for scheme, dxs in ladders.items():
        pts = []
        for dx in dxs:
            p = front_speed_point(scheme, dx)
            pts.append(p)
            print(
                f"{scheme:<13} {dx:7.4f} {p['dt']:8.5f} {p['value']:10.6f} {p['error']:11.3e} "
                f"{p['wall_s']:8.2f}",
                flush=True,
            )
        orders = [np.log2(a["error"] / b["error"]) for a, b in zip(pts, pts[1:])]
        print(f"{scheme}: measured orders {', '.join(f'{o:.2f}' for o in orders)}")
        results[scheme] = pts
    target = 1e-3
    t = {s: time_to_error(pts, target) for s, pts in results.items()}
    for s, (w, how) in t.items():
        print(f"wall time to a relative error {target:g}, {s}: {w:.3g} s ({how})")
    print(f"ratio first/second order: {t['first-order'][0] / t['second-order'][0]:.3g}×")


if __name__ == "__main__":
    main()
