"""Example: the rotating drum (Sec. IV C): avalanches at small Ω, steady flow at large Ω.

    ∂t z0 = ∂s² z0 + F(z0, δ) − μ G(z0) ∂s z0,           z0(±s0) = 0
    ∂t δ  = Ω + ∂s² J − (1 − ζ(s)) δ,  J = (μβ/3) f(z0),  ζ = tanh(ζ0 (s0 − |s|))

(the wall regularization −(1−ζ)δ follows paper-notes item 2; regularization="printed"
gives the paper's printed −ζδ). We run two rotation rates with a DrumHysteresisTracker
(extrema of z0 at the centre, δ at the centre, period), let the package's one regime
classifier decide steady / avalanches / undetermined (with its reason), and compare the
steady profile with the SciPy BVP of the steady equations and with Eq. (jj),
J = Ω(s0² − s²)/2 (which neglects the wall term).

    python scripts/examples/drum.py [--tiny] [--out DIR]
"""

# %% imports (a percent-format script: runs as is, opens as a notebook with jupytext)
import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from pde_granular import RotatingDrumPDE  # noqa: E402
from pde_granular.runner import SafeFileStorage, simulate  # noqa: E402
from pde_granular.scenes.deep_layer import DRUM_DEFAULTS, classify_drum, drum_tracker  # noqa: E402
from pde_granular.theory.drum import steady_drum_bvp, steady_drum_profile  # noqa: E402


# %% the run
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="small, seconds-long run (for tests)")
    ap.add_argument("--out", type=Path, default=Path("out/example_drum"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    # tiny: a small drum (s0 = 30) whose avalanches (Ω = 0.05, period ≈ 80) and steady
    # flow (Ω = 0.3, relaxation time ≈ 80) are decided within 800 time units
    if args.tiny:
        s0, t_end, runs = 30.0, 800.0, ((0.05, "rest"), (0.3, "theory"))
    else:
        s0, t_end, runs = 100.0, 8000.0, ((0.004, "rest"), (0.05, "theory"))

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6))
    results = {}
    for omega, init in runs:
        eq = RotatingDrumPDE(omega=omega, mu=0.2, beta=3.15, s0=s0, zeta0=0.2)
        state = eq.initial_state(eq.make_grid(dx=1.0), init)  # "theory": start on Eq. (jj)
        # z0(0, t) and δ(0, t), sampled every 0.5
        tr = drum_tracker(dict(DRUM_DEFAULTS, avalanche_threshold=1.0, sample_interval=0.5))
        store = SafeFileStorage(args.out / f"drum_{omega:g}.h5")
        final, _ = simulate(
            eq,
            state,
            t_end,
            dt=0.1,
            solver="deep-layer-euler",
            trackers=[tr],
            storage=store,
            store_interval=t_end / 20,
        )
        verdict, info = classify_drum(eq, tr, final)  # the shared classifier
        mean, std = tr.period(t_end / 2)
        results[omega] = verdict.label
        print(
            f"Ω={omega:g}: {verdict.label} ({verdict.reason}); period {mean:.4g} ± {std:.2g}; "
            f"z0(0) = {eq.center_value(final):.4g}"
        )
        a1.semilogy(tr.times, [max(v, 1e-300) for v in tr.values], lw=0.8, label=f"Ω={omega:g}")
        s = final.grid.axes_coords[0]
        a2.plot(s, final[0].data, label=f"Ω={omega:g} ({verdict.label}, t={t_end:g})")
        if verdict.label == "steady":
            bvp = steady_drum_bvp(omega, s0)
            print(
                f"   steady z0(0): run {eq.center_value(final):.6g}, BVP {bvp.center:.6g}, "
                f"Eq. (jj) {float(steady_drum_profile(0.0, omega, s0)):.6g}"
            )
            a2.plot(s, bvp.z0_at(s), "k:", label="steady BVP (with the wall term)")
            a2.plot(s, steady_drum_profile(s, omega, s0), "k--", lw=0.7, label="Eq. (jj), full f")
    a1.set_xlabel("t (dimensionless)")
    a1.set_ylabel("$z_0(0, t)$ (dimensionless)")
    a1.legend(fontsize=7)
    a2.set_xlabel("s (along the free surface, dimensionless)")
    a2.set_ylabel("fluidized depth $z_0(s)$ (dimensionless)")
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "drum.png", dpi=100)
    print("wrote", args.out / "drum.png")
    return results


# %% run as a script
if __name__ == "__main__":
    main()
