"""The uphill front two ways: a SciPy travelling-wave BVP and a py-pde simulation (Fig. 8).

Above the triangular/uphill line the rear edge of an avalanche climbs into the static
layer as a travelling front. ``pde_granular.theory`` solves that front directly, as a
boundary-value problem in the co-moving frame, and finds the thinnest layer it can
climb into (the fold of the branch of fronts: the existence limit, with the cutoff speed
V0 of the velocity gap). Here, at Fig. 8's α = 0.025, β = 3.15 and δ = 0.8, we

1. compute the existence limit h_fold and V0 (BVP),
2. solve the front in a layer 5 % thicker (BVP: speed V and profile),
3. simulate the same layer with ShallowChutePDE, started from a front (the layer below
   x0 fluidized), following the rear edge with FrontTracker and storing the trajectory,
4. compare speeds and profiles; the simulation's upwind fluxes make its speed O(dx) fast.

    python scripts/examples/travelling_front.py [--tiny] [--outdir DIR]
"""

# %% imports

from __future__ import annotations

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a script that writes PNG files: no display needed

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pde_granular import ShallowChutePDE  # noqa: E402
from pde_granular.runner import SafeFileStorage, simulate  # noqa: E402
from pde_granular.theory import (  # noqa: E402
    uphill_front,
    uphill_front_amplitude,
    uphill_front_existence_limit,
)
from pde_granular.trackers import FrontTracker  # noqa: E402


# %% the example, as one function (run with --tiny for a few seconds)
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="coarse and short (seconds)")
    ap.add_argument("--out", "--outdir", dest="outdir", type=Path, default=Path("out"))
    args = ap.parse_args(argv)
    args.outdir.mkdir(parents=True, exist_ok=True)
    alpha, beta, delta = 0.025, 3.15, 0.8

    # 1. the existence limit: the thinnest layer an uphill front climbs into
    lim = uphill_front_existence_limit(alpha, beta, delta0=delta)
    print(
        f"existence limit h_fold = {lim['value']:.4f} ± {lim['value_error']:.1e}, "
        f"V0 = {lim['V0']:.4f}"
    )

    # 2. the front in a layer 5 % thicker
    h0 = 1.05 * lim["value"]
    front = uphill_front(alpha, beta, delta, h0)
    print(
        f"BVP front at h0 = {h0:.4f}: V = {front.V:.4f}, behind it A∞ = {front.A_inf:.4f}, "
        f"h∞ = {front.h_inf:.4f}"
    )

    # 3. the simulation: 1D chute, x downhill, the layer below x0 fluidized
    L, dx, t_end = (400.0, 1.0, 100.0) if args.tiny else (1000.0, 0.25, 300.0)
    x0 = L - 150.0
    eq = ShallowChutePDE(alpha=alpha, beta=beta, delta0=delta)
    grid = ShallowChutePDE.make_grid(L=L, N=int(L / dx))
    state = eq.initial_state(
        grid, h0=h0, front_amplitude=uphill_front_amplitude(delta, h0), front_position=x0
    )
    rear = FrontTracker(0.1, field=0, which="first", interrupts=1.0)
    t0 = time.perf_counter()
    final, _ = simulate(
        eq,
        state,
        t_end,
        dt=min(0.01, 0.4 * dx * dx),
        trackers=[rear],
        storage=SafeFileStorage(args.outdir / "example_travelling_front.h5"),
        store_interval=t_end / 10,
    )
    v_sim, err = rear.speed(t_min=t_end / 2)
    v_sim = -v_sim  # x runs downhill: the rear edge moves to −x
    print(
        f"simulation (dx={dx:g}): V = {v_sim:.4f} ± {err:.1e}, "
        f"{100 * (v_sim / front.V - 1):+.1f} % against the BVP; wall {time.perf_counter() - t0:.1f} s"
    )

    # 4. profiles in the co-moving frame, both shifted so that A = 0.1 is at ξ = 0
    x = grid.axes_coords[0]
    A, h = final[0].data, final[1].data
    xe = rear.positions[-1]
    i0 = int(np.argmax(front.A > 0.1))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(x - xe, A, label="A, simulation")
    ax.plot(x - xe, h / h0, label="h/h0, simulation")
    ax.plot(front.xi - front.xi[i0], front.A, "k--", lw=1, label="A, BVP")
    ax.plot(front.xi - front.xi[i0], front.h / h0, "k:", lw=1, label="h/h0, BVP")
    ax.set_xlim(-30, 60)
    ax.set_xlabel("x − x_front  (l, x downhill)")
    ax.set_ylabel("A,  h/h0  (dimensionless)")
    ax.set_title(f"uphill front, δ={delta}, h0={h0:.3f}, α={alpha}, β={beta}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.outdir / "example_travelling_front.png", dpi=110)
    plt.close(fig)


# %% run it
if __name__ == "__main__":
    main()
