"""Work–precision of the stationary theory (scenes stability-diagram, flux-thickness,
velocity-profile): error against wall time.

1. h(ρ0) of Eq. (hmin) at the minimiser (i.e. h_s): composite Gauss–Legendre after the
   sinh maps (nodes per panel × panels) against mpmath (50 digits); and SciPy's adaptive
   `quad` on the plain integrand for comparison.
2. J/μ of a stationary profile (Eq. j): DOP853 tolerance rtol against rtol = 1e-13.
3. The decay length fitted to the deep-layer velocity tail (velocity-profile) against
   d_s = 1/√(1−δ), over the grid spacing dz.

    python scripts/studies/work_precision_theory.py            # full table (~1 min)
    python scripts/studies/work_precision_theory.py --tiny     # a few seconds
"""

import argparse
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mpmath as mp  # noqa: E402
import numpy as np  # noqa: E402

from pde_granular.scenes import stationary_theory as sc  # noqa: E402
from pde_granular.theory import decay_length  # noqa: E402
from pde_granular.theory import stationary as st  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--tiny", action="store_true")
ap.add_argument("--out", type=Path, default=Path("out/work_precision_theory"))
args = ap.parse_args()
args.out.mkdir(parents=True, exist_ok=True)


def timed(f, reps=1):
    t0 = time.perf_counter()
    for _ in range(reps):
        val = f()
    return val, (time.perf_counter() - t0) / reps


def mp_h(rho0, delta, dps=50):
    mp.mp.dps = dps
    d, r0 = mp.mpf(delta), mp.mpf(rho0)

    def Q(r):
        return (
            (r**3 + r * r * r0 + r * r0 * r0 + r0**3) / 2
            - 2 * (d + 1) / 3 * (r * r + r * r0 + r0 * r0)
            + d * (r + r0)
        )

    return float(
        mp.quad(
            lambda s: 2 * mp.sqrt(1 - r0) / mp.sqrt(Q(r0 + (1 - r0) * s * s)),
            [0, mp.mpf("1e-4"), mp.mpf("0.01"), 0.5, mp.mpf("0.99"), 1],
        )
    )


rows = []
# --- 1. h at the minimiser -----------------------------------------------------------
deltas = [0.5 + 1e-6, 0.75] if args.tiny else [0.5 + 1e-6, 0.6, 0.75, 0.95, 1.5]
settings = (
    [(4, 1), (8, 2), (16, 4)] if args.tiny else [(4, 1), (8, 1), (8, 2), (16, 2), (16, 4), (32, 4)]
)
for d in deltas:
    hs, ts = st._h_min(d)
    rho_s = float(st._surface(d, np.array([ts]))[0][0])
    ref = mp_h(rho_s, d)
    for n, panels in settings:
        val, wall = timed(lambda: st._h_of_tau(d, ts, n=n, panels=panels)[0], reps=20)
        rows.append(("h_s GL", f"delta={d:.7g} n={n}x{panels}", abs(val - ref) / ref, wall))
    val, wall = timed(lambda: sc._h_reference(d, ts), reps=3)
    rows.append(("h_s scipy.quad", f"delta={d:.7g}", abs(val - ref) / ref, wall))

# --- 2. J of a profile against rtol ----------------------------------------------------
cases = [(0.7, 8.0)] if args.tiny else [(0.7, 8.0), (0.5 + 1e-6, 25.0), (1.5, 2.15)]
for d, h in cases:
    for k, p_ref in enumerate(st.stationary_profiles(d, h, npts=3, rtol=1e-13)):
        for rtol in [1e-6, 1e-9] if args.tiny else [1e-6, 1e-8, 1e-10, 1e-12]:
            p, wall = timed(lambda: st.stationary_profiles(d, h, npts=3, rtol=rtol)[k])
            rows.append(
                (
                    "J/mu IVP",
                    f"delta={d:.7g} h={h:g} {p_ref.branch} rtol={rtol:g}",
                    abs(p.flux_over_mu - p_ref.flux_over_mu) / p_ref.flux_over_mu,
                    wall,
                )
            )

# --- 3. decay length from the velocity tail ---------------------------------------------
d = 0.6
for dz in [0.1, 0.05] if args.tiny else [0.1, 0.05, 0.02, 0.01, 0.005]:
    (z, v), wall = timed(lambda: sc._deep_velocity(d, dz))
    fit, _, _ = sc._fit_tail(z, v, 1e-6, 1e-12)
    rows.append(
        ("d_s fit", f"delta={d} dz={dz:g}", abs(fit - decay_length(d)) / decay_length(d), wall)
    )

print(f"{'quantity':16s} {'setting':42s} {'rel. error':>11s} {'wall [s]':>10s}")
for q, s, e, w in rows:
    print(f"{q:16s} {s:42s} {e:11.2e} {w:10.2e}")

fig, ax = plt.subplots(figsize=(6, 4.5))
for q, marker in (("h_s GL", "o"), ("h_s scipy.quad", "s"), ("J/mu IVP", "^"), ("d_s fit", "v")):
    pts = [(w, max(e, 1e-17)) for qq, _, e, w in rows if qq == q]
    if pts:
        ax.loglog(*zip(*pts), marker, label=q, alpha=0.8)
ax.set(
    xlabel="wall time per evaluation [s]",
    ylabel="relative error",
    title="stationary theory: work–precision",
)
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(args.out / "work_precision_theory.png", dpi=110)
print("wrote", args.out / "work_precision_theory.png")
