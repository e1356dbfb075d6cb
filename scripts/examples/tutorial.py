# %% [markdown]
# # Tutorial: from a model to a figure, through a stored run
#
# A solid/fluid front of the order-parameter equation, Eq. (op-eq1a) of Aranson &
# Tsimring (2002),
#
#     ∂t ρ = ∂z² ρ + ρ(1 − ρ)(ρ − δ),
#
# moves towards the fluid (ρ = 0) at the speed V = (1 − 2δ)/√2 (Sec. II): for δ < ½ the
# solid phase invades the fluid. This tutorial goes
#
# model → run with a live plot → stored run (crash-safe HDF5) → xarray analysis → figure,
#
# and measures V from the stored file alone. It runs as a script
# (`python scripts/examples/tutorial.py [--tiny] [--out DIR]`) and opens as a notebook
# with jupytext (`jupytext --to notebook scripts/examples/tutorial.py`); each `# %%` is a
# cell. Without a display the live plot writes PNG frames into `DIR/live_frames/`.

# %%
import argparse
import math
import sys
from pathlib import Path

import matplotlib
import numpy as np

import pde_granular
from pde_granular import OrderParameterPDE
from pde_granular.plotting import style
from pde_granular.runner import run_info, simulate
from pde_granular.storage import SafeFileStorage
from pde_granular.trackers import FrontTracker
from pde_granular.trackers.live_plot import LivePlotTracker

if "ipykernel" in sys.modules:  # in a notebook: the default settings
    sys.argv = sys.argv[:1]
ap = argparse.ArgumentParser(description="model → live run → stored run → xarray → figure")
ap.add_argument("--tiny", action="store_true", help="small and short (seconds; for tests)")
ap.add_argument("--out", type=Path, default=Path("out/tutorial"))
args = ap.parse_args()
args.out.mkdir(parents=True, exist_ok=True)

# %% [markdown]
# ## 1. The model and its grid
#
# `make_grid(h=..., dz=...)` gives the layer z ∈ [−h, 0]; the model's default boundary
# conditions are ρ = 1 at the bottom and ρ_z = 0 at the free surface (`eq.bc_for(grid)`
# says what is applied). The `"front"` initial state is the exact front profile,
# solid below `position`.

# %%
delta = 0.3
h, dz, t_end = (30.0, 0.5, 12.0) if args.tiny else (80.0, 0.125, 100.0)
eq = OrderParameterPDE(delta=delta)
grid = eq.make_grid(h=h, dz=dz)
state = eq.initial_state(grid, "front", position=-0.8 * h)
dt = 0.5 * eq.stable_dt(grid)
print(eq.expression)
print("boundary conditions:", eq.bc_for(grid))
print(f"V = (1 − 2δ)/√2 = {(1 - 2 * delta) / math.sqrt(2):.6f}; dt = {dt:.4g}")

# %% [markdown]
# ## 2. Run with a live plot, stored as it goes
#
# Trackers are py-pde trackers: `FrontTracker` records where ρ crosses ½;
# `LivePlotTracker` draws profile and kymograph so far (a window where there is a display,
# PNG frames otherwise). `SafeFileStorage` writes the trajectory crash-safely (the file is
# closed between frames) together with the run's parameters and versions.

# %%
path = args.out / "tutorial_front.h5"
front = FrontTracker(0.5, interrupts=t_end / 100)
live = LivePlotTracker(
    interrupts=t_end / 4,
    frames_dir=args.out / "live_frames",
    interactive=None if matplotlib.get_backend().lower() != "agg" else False,
    title=f"front, δ = {delta}",
)
storage = SafeFileStorage(path, info=run_info("tutorial-front", {"delta": delta, "h": h}))
final, info = simulate(
    eq,
    state,
    t_end,
    dt=dt,
    trackers=[front, live],
    storage=storage,
    store_interval=t_end / 40,
)
print(f"stored {path} ({path.stat().st_size / 1e3:.0f} kB); live frames: {live.n_frames}")

# %% [markdown]
# ## 3. The stored run as data
#
# `pde_granular.open_run(path)` reads the file back: `times`, `fields` (py-pde fields),
# `trackers` (their series), `params`, `attrs`. `.to_xarray()` makes an `xarray.Dataset`
# with the grid's coordinate (`z`), the field `rho` on (time, z) and the trackers' series
# on their own time axes — ready for any xarray analysis.

# %%
run = pde_granular.open_run(path)
print(run)
ds = run.to_xarray()
print(ds)

# %% [markdown]
# ## 4. Analysis with xarray: the front position and its speed
#
# The front is where ρ crosses ½. From the stored field: the position of the crossing
# at each stored time (linear interpolation between cells), and its speed by a linear
# fit over the second half of the run (the first part relaxes the initial profile).

# %%
rho = ds["rho"]
zname = rho.dims[-1]
z = ds[zname].values


def crossing(profile: np.ndarray) -> float:
    """z where the profile crosses ½ from solid (below) to fluid (above)."""
    i = np.flatnonzero((profile[:-1] >= 0.5) & (profile[1:] < 0.5))
    if i.size == 0:
        return math.nan
    k = i[-1]
    return float(z[k] + (0.5 - profile[k]) * (z[k + 1] - z[k]) / (profile[k + 1] - profile[k]))


positions = np.array([crossing(p) for p in rho.values])
t = ds["time"].values
late = (t >= 0.5 * t[-1]) & np.isfinite(positions)
speed = float(np.polyfit(t[late], positions[late], 1)[0])
exact = (1 - 2 * delta) / math.sqrt(2)
print(
    f"front speed from the stored field: {speed:.5f} (closed form {exact:.5f}; "
    f"difference {abs(speed - exact):.1e}: the grid error, O(dz²), and the relaxation "
    "of the initial profile within the fit window)"
)
# the FrontTracker's series are in the same Dataset, on their own time axis
tracked = ds["FrontTracker_positions"]
print(f"FrontTracker: {tracked.size} samples, last position {float(tracked[-1]):.3f}")

# %% [markdown]
# ## 5. A figure in the package's style
#
# `pde_granular.plotting.style()` is the style every scene's figure is drawn in.

# %%
with style():
    import matplotlib.pyplot as plt

    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(8.0, 3.4))
    img = rho.plot.imshow(ax=ax0, x=zname, y="time", cmap="viridis", add_colorbar=False)
    fig.colorbar(img, ax=ax0, label="order parameter ρ")
    ax0.plot(positions, t, "w--", lw=1, label="ρ = ½")
    ax0.set_xlabel(f"{zname} (grain sizes l)")
    ax0.set_ylabel("time t (τ)")
    ax0.set_title("stored field ρ(z, t)")
    ax0.legend(loc="lower right")
    ax1.plot(
        ds["FrontTracker_time"], tracked, "-", color="0.6", lw=3, label="FrontTracker (stored)"
    )
    ax1.plot(t, positions, ".", label="from the stored field ρ")
    ax1.plot(t, positions[late][0] + exact * (t - t[late][0]), "k-", lw=0.8, label="V = (1−2δ)/√2")
    ax1.set_xlabel("time t (τ)")
    ax1.set_ylabel("front position z (l)")
    ax1.set_title(f"speed {speed:.4f} vs {exact:.4f}")
    ax1.legend()
    fig.tight_layout()
    figure = args.out / "tutorial_front.png"
    fig.savefig(figure)
    plt.close(fig)
print(f"wrote {figure}")
