"""Spontaneous fluidization of a granular layer on a chute (Sec. III A).

What this demonstrates
----------------------
A static layer (ρ = 1) of thickness h on an incline is linearly unstable when
h > h_c(δ) = π/(2√(δ−1)) (Eq. stab1). We perturb it with the most dangerous mode
ρ = 1 − a cos(πz/2h), watch the fluidized zone (ρ < ½) open from the free surface,
and compare the relaxed flux J/μ = ∫ z²(1−ρ) dz (Eq. j) with the stationary theory.

grid → model → trackers → run (stored to HDF5) → analysis from the file → figure.

    python scripts/examples/order_parameter.py            # h = 6, δ = 1.1
    python scripts/examples/order_parameter.py --tiny     # seconds, for the tests
"""

# %% imports
import argparse
import math
from pathlib import Path

import matplotlib
import numpy as np
import pde

from pde_granular import OrderParameterPDE
from pde_granular.runner import SafeFileStorage, run_info, simulate
from pde_granular.trackers import FrontTracker

ap = argparse.ArgumentParser(
    description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
)
ap.add_argument("--tiny", action="store_true", help="small and short (for tests)")
ap.add_argument("--out", type=Path, default=Path("out/example_order_parameter"))
args = ap.parse_args()
args.out.mkdir(parents=True, exist_ok=True)

# %% parameters
delta, h = 1.1, 6.0
dz, t_end = (0.2, 20.0) if args.tiny else (0.05, 150.0)
print(f"h = {h}, δ = {delta}: h_c = {math.pi / (2 * math.sqrt(delta - 1)):.3f} (flows if h > h_c)")

# %% grid and model: z ∈ [−h, 0]; ρ = 1 at the bottom, ρ_z = 0 at the surface
grid = pde.CartesianGrid([[-h, 0.0]], int(round(h / dz)))
eq = OrderParameterPDE(delta=delta)
state = eq.initial_state(grid, "mode", amplitude=0.05)
print("model:", eq.expression)

# %% trackers: the depth of the fluidized zone (last crossing of ρ = ½ from below)
front = FrontTracker(0.5, which="last", interrupts=t_end / 200)
plot = (
    pde.PlotTracker(interrupts=t_end / 4, output_file=str(args.out / "live.png"), show=False)
    if matplotlib.get_backend().lower() == "agg"
    else pde.PlotTracker(interrupts=t_end / 20)
)

# %% run, storing the trajectory crash-safely
path = args.out / "trajectory.h5"
storage = SafeFileStorage(path, info=run_info("example-order-parameter", {"delta": delta, "h": h}))
final, info = simulate(
    eq,
    state,
    t_end,
    dt=eq.stable_dt(grid),
    trackers=[front, plot],
    storage=storage,
    store_interval=t_end / 100,
)

# %% analysis, from the stored file alone
stored = pde.FileStorage(path, write_mode="readonly")
z = stored.grid.axes_coords[0]
J = np.array([np.sum(z**2 * (1 - f.data)) * dz for f in stored])
print(f"stored {len(stored)} frames; J/μ(t_end) = {J[-1]:.5f}")
# how far the run is from its stationary state, and the grid error of that state: the
# stationary state of the discrete equations nearest to the final state (Newton), its
# decay rate γ, and the same state on dz/2 and dz/4 (the scheme is second order in dz)
fp, newton = eq.stationary_state(final)
near = (
    newton["converged"]
    and newton["first_step"] <= 0.1
    and newton["decay_rate"] > 0
    and np.all((fp.data > -1e-9) & (fp.data < 1 + 1e-9))
)
estimate = None
if not near:
    print(
        "not yet near a stable stationary state (Newton from the final state: first step "
        f"{newton['first_step']:.2g}): run longer for an error estimate"
    )
else:
    J_star = float(np.sum(z**2 * (1 - fp.data)) * dz)
    print(
        f"relaxation still to come: ΔJ/μ = {J_star - J[-1]:.2e} "
        f"(decay rate γ = {newton['decay_rate']:.3f}, run length {t_end:g} = "
        f"{t_end * newton['decay_rate']:.0f}/γ)"
    )
    Js = [J_star]
    for k in (1, 2):
        g_k = pde.CartesianGrid([[-h, 0.0]], grid.shape[0] * 2**k)
        z_k = g_k.axes_coords[0]
        s_k = pde.ScalarField(g_k, np.interp(z_k, z, fp.data, left=1.0))
        Js.append(float(np.sum(z_k**2 * (1 - eq.stationary_state(s_k)[0].data)) * dz / 2**k))
    p = math.log2(abs(Js[0] - Js[1]) / abs(Js[1] - Js[2]))
    grid_err = abs(Js[0] - Js[1]) * 2**p / (2**p - 1)
    estimate = grid_err + abs(J_star - J[-1])
    print(f"grid error of J/μ on dz = {dz:g}: {grid_err:.2e} (measured order {p:.2f})")
try:
    from pde_granular.theory import stationary_profiles

    J_th = [s.flux_over_mu for s in stationary_profiles(delta, h) if s.stable][0]
    print(
        f"stationary theory (stable branch): J/μ = {J_th:.5f}; difference {abs(J[-1] - J_th):.2e}"
        + (f", estimate {estimate:.2e} (grid + relaxation)" if estimate is not None else "")
    )
except (ImportError, IndexError):
    J_th = None

import matplotlib.pyplot as plt  # noqa: E402

fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.4))
a1.imshow(
    np.array(stored.data).T,
    origin="lower",
    aspect="auto",
    cmap="viridis",
    extent=[stored.times[0], stored.times[-1], -h, 0],
)
a1.set(xlabel="t", ylabel="z", title="ρ(z, t)")
a2.plot(np.asarray(stored.times), J, label="J/μ(t)")
if J_th is not None:
    a2.axhline(J_th, ls="--", color="k", label="stationary theory")
a2.set(xlabel="t", ylabel="J/μ")
a2.legend()
fig.tight_layout()
fig.savefig(args.out / "example_order_parameter.png", dpi=110)
print("wrote", args.out / "example_order_parameter.png")
