"""Couette flow with the boundary-stress ODE (Sec. V A), step by step.

    python scripts/examples/couette.py            # W=2: stick-slip; then W=5: sliding
    python scripts/examples/couette.py --tiny     # seconds (used by the tests)

1. Build the model: ρ on −L<z<0 plus the global stress S carried as a uniform field.
2. Attach a StickSlipTracker (V(0,t) and S(t) on the fly); label the regime with the
   shared classifier (pde_granular.analysis.classify_regime) and take the period from the
   slips (V(0) crossing W upwards, trackers.level_crossings).
3. Run with the default stiff solver (SciPy BDF that is not restarted at every
   tracker interrupt, with the model's exact sparse Jacobian) and store the trajectory
   crash-safely, incl. S.
4. Reload the last stored frame, rebuild the model from the stored spec and continue.
5. Compare with the exact stationary S(W) and write PNGs.
"""

# %% imports

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from pde.storage import FileStorage  # noqa: E402

from pde_granular import CouettePDE  # noqa: E402
from pde_granular.analysis import classify_regime  # noqa: E402
from pde_granular.pdes.base import GranularPDE  # noqa: E402
from pde_granular.pdes.couette import BDF_ATOL  # noqa: E402
from pde_granular.runner import read_attributes, simulate  # noqa: E402
from pde_granular.theory.couette import couette_stationary_stress  # noqa: E402
from pde_granular.trackers import StickSlipTracker  # noqa: E402
from pde_granular.trackers.stick_slip import level_crossings  # noqa: E402


# %% the example, as one function (run with --tiny for a few seconds)
def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument(
        "--outdir", "--out", dest="outdir", type=Path, default=Path("out/example_couette")
    )
    args = ap.parse_args(argv)
    dz, t_end = (0.5, 250.0) if args.tiny else (0.25, 1500.0)
    args.outdir.mkdir(parents=True, exist_ok=True)
    solver = dict(solver="scipy-continuous", method="BDF", rtol=1e-7, atol=BDF_ATOL)

    # --- stick-slip at W=2 ------------------------------------------------------------
    eq = CouettePDE(W=2.0, S0=0.1, Gamma=0.01)
    grid = eq.make_grid(L=eq.required_length(), dz=dz)  # L from the decay length
    state = eq.initial_state(grid, S=1.0)  # solid, stress near threshold
    tracker = StickSlipTracker.for_model(eq, interrupts=0.25)
    path = args.outdir / "couette.h5"
    state, _ = simulate(
        eq, state, t_end=t_end / 2, trackers=[tracker], storage=path, store_interval=5.0, **solver
    )
    # resume from the stored file: the model and S come back from the file
    eq2 = GranularPDE.from_spec(read_attributes(path)["model"])
    last = FileStorage(path, write_mode="readonly")[-1]
    print(f"stored S = {eq2.get_scalars(last)['S']:.6f} (live {eq.get_scalars(state)['S']:.6f})")
    state, _ = simulate(eq2, last, t_start=t_end / 2, t_end=t_end, trackers=[tracker], **solver)
    s = tracker.summary()
    verdict = classify_regime(
        tracker.times, {"S": tracker.S, "V0": tracker.V0}, periodic_label="stick-slip"
    )
    slips = level_crossings(tracker.times, tracker.V0, 2.0)
    period = (slips[-1] - slips[-2]) if slips.size >= 2 else float("nan")
    print(
        f"W=2: regime {verdict.label} ({verdict.reason}); last period {period:.3f}, "
        f"V0 in [{s['V0_min']:.3g}, {s['V0_max']:.3g}], S in [{s['S_min']:.3f}, {s['S_max']:.3f}]"
    )
    s["regime_verdict"] = verdict.label
    fig, ax = plt.subplots(2, 1, sharex=True, figsize=(6, 4))
    ax[0].plot(tracker.times, tracker.S)
    ax[0].set_ylabel("S")
    ax[1].plot(tracker.times, tracker.V0)
    ax[1].set(xlabel="t", ylabel="V(0)")
    fig.savefig(args.outdir / "oscill.png", dpi=100)
    plt.close(fig)

    # --- steady sliding at W=5 --------------------------------------------------------
    eq = CouettePDE(W=5.0, S0=0.1, Gamma=0.01)
    grid = eq.make_grid(L=eq.required_length(), dz=dz)
    state, _ = simulate(eq, eq.initial_state(grid, S=1.0), t_end=t_end, **solver)
    S, S_th = eq.get_scalars(state)["S"], couette_stationary_stress(5.0, 0.1)
    print(f"W=5: S = {S:.7f}, exact stationary {S_th:.7f}, error {abs(S - S_th):.2e}")
    z = grid.axes_coords[0]
    fig, ax = plt.subplots(1, 2, figsize=(7, 3))
    ax[0].plot(z, eq.rho(state))
    ax[0].set(xlabel="z", ylabel="ρ")
    ax[1].plot(z, eq.velocity_profile(state))
    ax[1].set(xlabel="z", ylabel="V")
    fig.tight_layout()
    fig.savefig(args.outdir / "shear.png", dpi=100)
    plt.close(fig)
    return s, abs(S - S_th)


# %% run it
if __name__ == "__main__":
    main()
