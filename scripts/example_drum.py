"""Example: the rotating drum (Sec. IV C): avalanches at small Ω, steady flow at large Ω.

    ∂t z0 = ∂s² z0 + F(z0, δ) − μ G(z0) ∂s z0,           z0(±s0) = 0
    ∂t δ  = Ω + ∂s² J − (1 − ζ(s)) δ,  J = (μβ/3) f(z0),  ζ = tanh(ζ0 (s0 − |s|))

(the wall regularization −(1−ζ)δ follows NOTES.md item 2; regularization="printed"
gives the paper's printed −ζδ). We run two rotation rates with a DrumHysteresisTracker
(extrema of z0 at the centre, regime, period) and compare the steady profile with
Eq. (jj), J = Ω(s0² − s²)/2.

    python scripts/example_drum.py [--tiny] [--out DIR]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from pde_granular import RotatingDrumPDE  # noqa: E402
from pde_granular.runner import SafeFileStorage, simulate  # noqa: E402
from pde_granular.scenes.deep_layer import drum_state  # noqa: E402
from pde_granular.theory.drum import steady_drum_profile  # noqa: E402
from trackers import DrumHysteresisTracker  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tiny", action="store_true", help="small, seconds-long run (for tests)")
    ap.add_argument("--out", type=Path, default=Path("out/example_drum"))
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    s0, t_end = (50.0, 400.0) if args.tiny else (100.0, 6000.0)

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6))
    results = {}
    for omega, init in ((0.004, "rest"), (0.1 if args.tiny else 0.05, "theory")):
        eq = RotatingDrumPDE(omega=omega, mu=0.2, beta=3.15, s0=s0, zeta0=0.2)
        state = drum_state(eq, dx=1.0, init=init)  # "theory": start on Eq. (jj)
        tr = DrumHysteresisTracker(threshold=1.0, interrupts=0.5)
        store = SafeFileStorage(args.out / f"drum_{omega:g}.h5")
        final, _ = simulate(eq, state, t_end, dt=0.1, solver="deep-layer-euler",
                            trackers=[tr], storage=store, store_interval=t_end / 20)
        t_min = 0.0 if args.tiny else t_end / 2  # tiny: too short for a window
        regime = tr.regime(t_min)
        mean, std = tr.period(t_min)
        results[omega] = regime
        print(f"Ω={omega:g}: {regime}; period {mean:.4g} ± {std:.2g}; "
              f"z0(0) = {eq.center_value(final):.4g}")
        a1.semilogy(tr.times, [max(v, 1e-300) for v in tr.values], lw=0.8, label=f"Ω={omega:g}")
        s = final.grid.axes_coords[0]
        a2.plot(s, final[0].data, label=f"Ω={omega:g} ({regime}, t={t_end:g})")
        if regime == "steady":
            a2.plot(s, steady_drum_profile(s, omega, s0), "k:", label="Eq. (jj), full f")
    a1.set_xlabel("t")
    a1.set_ylabel("$z_0(0, t)$")
    a1.legend(fontsize=7)
    a2.set_xlabel("s")
    a2.set_ylabel("$z_0$")
    a2.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(args.out / "drum.png", dpi=100)
    print("wrote", args.out / "drum.png")
    return results


if __name__ == "__main__":
    main()
