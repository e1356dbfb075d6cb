"""Example: an avalanche in a deep granular layer (Sec. IV A, Fig. deep_aval).

The model (Eqs. z0 and delta of Aranson & Tsimring 2002):

    ∂t z0 = ∂x² z0 + F(z0, δ) − μ G(z0) ∂x z0      (depth of the fluidized layer)
    ∂t δ  = (μβ/3) ∂x² f(z0),  f = z0 (z0² + 2π²)   (slope parameter, flux form)

A uniform slope δ0 = 0.75 (static layer metastable: 0.5 < δ0 < 1) is perturbed by a
bump of fluidized depth at x = 480. The avalanche spreads up- and downhill; we follow
both fronts with FrontTrackers, store the trajectory crash-safely, and plot z0 and δ.

    python scripts/examples/deep_layer.py [--tiny] [--out DIR]
"""

# %% imports (a percent-format script: runs as is, opens as a notebook with jupytext)
import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from pde_granular import DeepLayerPDE  # noqa: E402
from pde_granular.runner import SafeFileStorage, simulate  # noqa: E402
from pde_granular.trackers import FrontTracker  # noqa: E402


# %% the run
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="small, seconds-long run (for tests)")
    ap.add_argument("--out", type=Path, default=Path("out/example_deep_layer"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    L, dx, t_end, x_bump = (400.0, 1.0, 12.0, 200.0) if args.tiny else (1000.0, 0.5, 60.0, 480.0)

    # 1. the model: μ, β of the paper; G from the tanh fit Eq. (G1) (the paper's choice;
    #    convection="definition" uses G computed from the paper's definitions instead)
    eq = DeepLayerPDE(mu=0.2, beta=3.15, convection="G1")
    grid = eq.make_grid(L=L, dx=dx)
    state = eq.initial_state(
        grid, delta0=0.75, z0_background=1e-6, bump_amplitude=5.0, bump_x=x_bump, bump_width=20.0
    )

    # 2. trackers: the uphill (first) and downhill (last) crossing of z0 = 1
    up = FrontTracker(1.0, field=0, which="first", interrupts=0.5)
    down = FrontTracker(1.0, field=0, which="last", interrupts=0.5)

    # 3. run: fixed outer step 0.05, positivity-preserving sub-steps inside
    store = SafeFileStorage(args.out / "deep_layer.h5")
    final, info = simulate(
        eq,
        state,
        t_end,
        dt=0.05,
        solver="deep-layer-euler",
        trackers=[up, down],
        storage=store,
        store_interval=t_end / 10,
    )

    # 4. analyse
    v_up, e_up = up.speed(t_min=0.3 * t_end, fit_fraction=1.0)
    v_down, e_down = down.speed(t_min=0.3 * t_end, fit_fraction=1.0)
    print(f"uphill front speed   {-v_up:.3f} ± {e_up:.2g}")
    print(f"downhill front speed {v_down:.3f} ± {e_down:.2g}")
    print(f"max z0 {final[0].data.max():.3f}, min z0 {final[0].data.min():.3g} (never < 0)")

    # 5. plot the stored frames
    x = grid.axes_coords[0]
    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
    for t, st in zip(store.times, store):
        a1.plot(x, st[0].data, lw=0.8)
        a2.plot(x, st[1].data, lw=0.8, label=f"t={t:.0f}")
    a1.set_ylabel("fluidized depth $z_0$ (dimensionless)")
    a2.set_ylabel("slope parameter δ (dimensionless)")
    a2.set_ylim(0, 2)
    a2.set_xlabel("x (downhill →; dimensionless)")
    a2.legend(fontsize=6, ncol=4)
    fig.tight_layout()
    fig.savefig(args.out / "deep_layer.png", dpi=100)
    print("wrote", args.out / "deep_layer.png")
    return -v_up, v_down


# %% run as a script
if __name__ == "__main__":
    main()
