"""Couette W = 5: time to the steady boundary stress S to 2e-7 of the exact S(W).

    python scripts/benchmarks/couette_steady.py            # ~1 min on a loaded 2-core machine
    python scripts/benchmarks/couette_steady.py --no-cold  # in-process part only

Side by side in one run (S0 = 0.1, Γ = 0.01, W = 5, L = 60, start: the exact continuum
steady state, t = 200, rtol = 1e-8; error = |S(t_end) − S(W)| with S(W) the exact
stationary stress of Eq. (dip), docs/paper-notes.md item 1):

* the reference: a NumPy method-of-lines right-hand side written here (u = 1 − ρ, the same
  cell-centred finite differences) and SciPy's BDF with the sparsity pattern of its
  Jacobian (finite differences by SciPy);
* the package's path: ``simulate(..., solver="scipy-continuous")`` on the log form
  (what ``pde-granular run couette --set W=5`` runs), trackers and guard included;
* the package's reduced system straight into SciPy BDF (no py-pde controller);
* Newton on the discrete steady state (``CouettePDE.sliding_state``);

each at dz = 0.25 and 0.1 (the scheme's grid error is 1.72e-5·dz², so 2e-7 needs
dz ≤ 0.108). Solve times are the best of `--repeat` runs (CPU ``process_time`` and
wall); the ratios are what to compare on a shared machine. Then the cold processes:
``python -c "import pde"`` and ``pde-granular run couette`` at W = 5, dz = 0.1 from the
stationary start, without the error runs (wall time of the whole process).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time

import numpy as np

W, S0, GAMMA, L, T_END, RTOL = 5.0, 0.1, 0.01, 60.0, 200.0, 1e-8


def reference_mol(dz):
    """(S_end, cpu, wall) of the NumPy method of lines + SciPy BDF with jac_sparsity."""
    from scipy.integrate import solve_ivp
    from scipy.sparse import lil_matrix

    from pde_granular.pdes.couette import CouettePDE

    eq = CouettePDE(W=W, S0=S0, Gamma=GAMMA)
    grid = eq.make_grid(L=L, dz=dz)
    st = eq.initial_state(grid, kind="stationary")
    n = grid.shape[0]
    h = float(grid.discretization[0])
    y0 = np.concatenate([st[0].data, [eq.get_scalars(st)["S"]]])

    def f(t, y):
        u, S = y[:n], y[n]
        full = np.empty(n + 2)
        full[1:-1] = u
        full[0] = -u[0]  # u = 0 at z = −L
        full[-1] = u[-1]  # u_z = 0 at the plate
        d = S * S - S0 * S0
        out = np.empty(n + 1)
        out[:n] = (full[:-2] - 2 * u + full[2:]) / h**2 - u * (1 - u) * (1 - u - d)
        out[n] = GAMMA * (W - S * u.sum() * h)
        return out

    pat = lil_matrix((n + 1, n + 1), dtype=np.int8)
    for i in range(n):
        for j in (i - 1, i, i + 1):
            if 0 <= j < n:
                pat[i, j] = 1
        pat[i, n] = 1
    pat[n, :] = 1
    c, w = time.process_time(), time.perf_counter()
    sol = solve_ivp(f, (0, T_END), y0, method="BDF", rtol=RTOL, atol=1e-300, jac_sparsity=pat)
    return float(sol.y[n, -1]), time.process_time() - c, time.perf_counter() - w


def package_simulate(dz):
    """The scene's path: simulate(log form, solver="scipy-continuous") with its tracker."""
    from pde_granular.pdes.couette import BDF_ATOL, CouetteLogPDE
    from pde_granular.runner import simulate
    from pde_granular.trackers import StickSlipTracker

    eq = CouetteLogPDE(W=W, S0=S0, Gamma=GAMMA)
    grid = eq.make_grid(L=L, dz=dz)
    st = eq.initial_state(grid, kind="stationary")
    tr = StickSlipTracker.for_model(eq, interrupts=1.0)
    c, w = time.process_time(), time.perf_counter()
    final, _ = simulate(
        eq,
        st,
        t_end=T_END,
        trackers=[tr],
        quiet=True,
        solver="scipy-continuous",
        method="BDF",
        rtol=RTOL,
        atol=max(RTOL, BDF_ATOL),
    )
    return float(eq.get_scalars(final)["S"]), time.process_time() - c, time.perf_counter() - w


def package_reduced(dz):
    """The package's cached kernels and exact sparse Jacobian straight into SciPy BDF."""
    from scipy.integrate import solve_ivp

    from pde_granular.pdes.couette import CouetteLogPDE

    eq = CouetteLogPDE(W=W, S0=S0, Gamma=GAMMA)
    grid = eq.make_grid(L=L, dz=dz)
    st = eq.initial_state(grid, kind="stationary")
    f, J = eq.make_reduced_rhs(st), eq.make_reduced_jacobian(st)
    y0 = eq.compress(st.data)
    c, w = time.process_time(), time.perf_counter()
    sol = solve_ivp(f, (0, T_END), y0, method="BDF", rtol=RTOL, atol=RTOL, jac=J)
    return float(sol.y[-1, -1]), time.process_time() - c, time.perf_counter() - w


def newton(dz):
    from pde_granular.pdes.couette import CouettePDE

    eq = CouettePDE(W=W, S0=S0, Gamma=GAMMA)
    grid = eq.make_grid(L=L, dz=dz)
    c, w = time.process_time(), time.perf_counter()
    _u, S, ok = eq.sliding_state(grid)
    if not ok:
        raise RuntimeError("Newton did not converge")
    return float(S), time.process_time() - c, time.perf_counter() - w


METHODS = {
    "NumPy method of lines + SciPy BDF (jac_sparsity)": reference_mol,
    "package: simulate(scipy-continuous), the scene's path": package_simulate,
    "package: reduced kernels + exact Jacobian, SciPy BDF": package_reduced,
    "package: Newton on the discrete steady state": newton,
}


def cold_processes():
    """Wall times of whole processes (import, scene, figures off)."""
    rows = []
    t = time.perf_counter()
    subprocess.run([sys.executable, "-c", "import pde"], check=True)
    rows.append(("python -c 'import pde'", time.perf_counter() - t, None))
    cmd = [
        sys.executable,
        "-m",
        "pde_granular.cli",
        "run",
        "couette",
        "--json",
        "--quiet",
        "--outdir",
        tempfile.mkdtemp(prefix="couette_steady_"),
    ]
    for k, v in dict(
        W=W, dz=0.1, init="stationary", t_end=T_END, error_run="false", rtol=RTOL, sample=1.0
    ).items():
        cmd += ["--set", f"{k}={v}"]
    t = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - t
    res = json.loads(out)
    rows.append(("pde-granular run couette (W=5, dz=0.1, stationary start)", wall, res))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-cold", action="store_true")
    args = ap.parse_args(argv)
    from pde_granular.theory.couette import couette_stationary_stress

    S_exact = float(couette_stationary_stress(W, S0))
    for fn in METHODS.values():  # warm-up: imports and numba caches
        fn(0.5)
    print(f"Couette W={W:g}, S0={S0:g}, Γ={GAMMA:g}, L={L:g}, t={T_END:g}, rtol={RTOL:g}")
    print(f"exact S(W) = {S_exact:.12f}\n")
    print("| dz | method | abs(S − S(W)) | CPU (s) | wall (s) | CPU / reference |")
    print("|---|---|---|---|---|---|")
    for dz in (0.25, 0.1):
        ref_cpu = None
        for name, fn in METHODS.items():
            best = min((fn(dz) for _ in range(args.repeat)), key=lambda r: r[1])
            S, cpu, wall = best
            ref_cpu = cpu if ref_cpu is None else ref_cpu
            print(
                f"| {dz:g} | {name} | {abs(S - S_exact):.3g} | {cpu:.3f} | {wall:.3f} "
                f"| {cpu / ref_cpu:.2f} |"
            )
    if not args.no_cold:
        print("\ncold processes (wall time of the whole process):")
        for name, wall, res in cold_processes():
            extra = ""
            if res is not None:
                err = abs(res["S_final"] - S_exact)
                extra = f"  S error {err:.3g}, scene's own solve {res['wall_time_s']:.3f} s"
            print(f"  {name}: {wall:.2f} s{extra}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
