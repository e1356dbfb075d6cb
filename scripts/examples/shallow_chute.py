"""Shallow chute, step by step: an uphill avalanche of the A–h model (Fig. 7b).

The model (Eqs. A1, conser, beta of Aranson & Tsimring 2002) is a py-pde PDE class:

    eq = ShallowChutePDE(alpha=0.05, beta=0.25, delta0=1.07)

Its state is a FieldCollection [A, h]. We start from a static layer h0 = 5.5 with a
localized bump of A, follow the uphill and downhill edges of the fluidized region with
FrontTracker, record the outflux with AvalancheTracker, store the trajectory crash-safely
with the project's runner and compare the far-field amplitude with Eq. (A_infty).

    python scripts/examples/shallow_chute.py [--tiny] [--outdir DIR]
"""

# %% imports

from __future__ import annotations

import argparse
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from pde_granular import ShallowChutePDE  # noqa: E402
from pde_granular.runner import SafeFileStorage, simulate  # noqa: E402
from pde_granular.theory import uphill_front_amplitude  # noqa: E402
from pde_granular.trackers import AvalancheTracker, FrontTracker  # noqa: E402


# %% the example, as one function (run with --tiny for a few seconds)
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="small and short (seconds)")
    ap.add_argument("--out", "--outdir", dest="outdir", type=Path, default=Path("out"))
    ap.add_argument(
        "--scheme",
        choices=["first-order", "second-order"],
        default=None,
        help="finite-volume scheme (default: the model's DEFAULT_SCHEME)",
    )
    args = ap.parse_args(argv)
    args.outdir.mkdir(parents=True, exist_ok=True)

    # 1. the model and a grid: 1D chute of length L, x runs downhill
    L, dx, t_end = (300.0, 1.0, 60.0) if args.tiny else (600.0, 0.5, 150.0)
    # scheme="second-order" (MUSCL fluxes + SSP-RK2 steps) reaches a given front-speed
    # error on a much coarser grid than the first-order donor-cell scheme
    eq = ShallowChutePDE(alpha=0.05, beta=0.25, delta0=1.07, scheme=args.scheme)
    grid = ShallowChutePDE.make_grid(L=L, N=int(L / dx))
    print(eq.expression)

    # 2. a static layer with a localized perturbation of A near x = L/2
    h0 = 5.5
    state = eq.initial_state(grid, h0=h0, bump_amplitude=1.0, bump_width=5.0, bump_position=L / 2)

    # 3. trackers: edges of the fluidized region (A = 0.1) and avalanches in the outflux
    up = FrontTracker(0.1, field=0, which="first", interrupts=1.0)
    down = FrontTracker(0.1, field=0, which="last", interrupts=1.0)
    outflow = AvalancheTracker(eq.outflux, threshold=0.05, mass=eq.mass, interrupts=0.5)

    # 4. run with guards (h <= 0, NaN, CFL) and crash-safe storage of the trajectory
    storage = SafeFileStorage(args.outdir / "example_shallow_chute.h5")
    final, info = simulate(
        eq,
        state,
        t_end,
        dt=0.02,
        trackers=[up, down, outflow],
        storage=storage,
        store_interval=t_end / 10,
    )

    # 5. analysis: the uphill front is a travelling wave, its far field is A3 of Eq. (A_infty)
    v_up, err = up.speed(t_min=t_end / 3)
    behind = (grid.axes_coords[0] > up.positions[-1] + 30) & (grid.axes_coords[0] < L / 2)
    a_far = float(np.median(final[0].data[behind]))
    h_far = float(np.median(final[1].data[behind]))
    print(f"uphill front speed V = {-v_up:.4f} ± {err:.1e} (paper: V > V0 ≈ 0.35)")
    print(
        f"behind the uphill front: h = {h_far:.4f}, A = {a_far:.4f}; the fluidized root of "
        f"Eq. (A_infty) at that h: {uphill_front_amplitude(1.07, h_far):.4f}, at h0: "
        f"{uphill_front_amplitude(1.07, h0):.4f} (h_far != h0 for α > 0, NOTES item 10)"
    )
    print(f"outflux avalanches: {len(outflow.events)} events, regime {outflow.regime()}")

    # 6. figure: stored h profiles
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for k, (_t, s) in enumerate(storage.items()):
        ax.plot(grid.axes_coords[0], s[1].data, color=plt.cm.viridis(k / 11), lw=1)
    ax.set_xlabel("x (downhill)")
    ax.set_ylabel("h")
    ax.set_title("uphill avalanche, δ=1.07, h0=5.5, α=0.05, β=0.25")
    fig.tight_layout()
    fig.savefig(args.outdir / "example_shallow_chute.png", dpi=110)
    print("wrote", args.outdir / "example_shallow_chute.png")


# %% run it
if __name__ == "__main__":
    main()
