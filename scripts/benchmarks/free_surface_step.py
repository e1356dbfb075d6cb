"""Speed of the fused explicit step of the free-surface OP chute, side by side in one run.

Three ways to take the same explicit Euler steps of FreeSurfaceChutePDE on one grid:

    fused      numerics.free_surface_kernels.euler_steps (one compiled loop, ghosts
               inline, scratch allocated once)
    reference  the same stencil written plainly in numba on a padded copy (ghost rows and
               columns filled each step, then one loop) — the textbook kernel
    py-pde     py-pde's Euler solver around make_evolution_rate (compiled right-hand side)

All three are checked to give the same state (round-off), then timed warm; the figure is
cell-steps per second (nx·nz·steps / wall s) and the ratio fused / reference. The machine
may be shared: only the ratios measured in the same run mean something.

The 3D (x, y, ξ) grid (``--ny`` > 0; y periodic) compares, in the same way:

    fused-3d      numerics.free_surface_kernels.euler_steps_3d (what run_fused calls on
                  the 3D grid: ghosts refilled in the compiled loop, then
                  padded_layer_rate_3d)
    reference-3d  the same stencil written plainly in numba on a padded copy, one loop
    py-pde-3d     py-pde's Euler solver around make_evolution_rate (ghost cells from
                  py-pde's setter: the path that explicit_mpi decomposes)

    python scripts/benchmarks/free_surface_step.py [--nx 400] [--nz 16] [--steps 400]
        [--ny 0] [--nx3 64] [--nz3 8] [--steps3 100]
"""

# %%
from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from pde_granular.numerics.free_surface_kernels import OUTLET_CLOSED, euler_steps, euler_steps_3d
from pde_granular.pdes.free_surface_chute import FreeSurfaceChutePDE


@numba.njit(cache=True, error_model="numpy")
def reference_steps(R, H, n, dt, dx, delta0, beta, mu):
    """The same scheme (closed x ends: zero-gradient ghosts, ρ = 1 at ξ = 0, ρ_ξ = 0 at
    ξ = 1, closed outlet, no influx) on a padded array rebuilt every step."""
    nx, nz = R.shape
    dxi = 1.0 / nz
    P = np.empty((nx + 2, nz + 2))
    Hp = np.empty(nx + 2)
    rR = np.empty_like(R)
    rH = np.empty_like(H)
    F = np.empty(nx + 1)
    for _ in range(n):
        P[1:-1, 1:-1] = R
        P[0, 1:-1] = R[0]
        P[-1, 1:-1] = R[-1]
        P[:, 0] = 2.0 - P[:, 1]
        P[:, -1] = P[:, -2]
        Hp[1:-1] = H
        Hp[0] = H[0]
        Hp[-1] = H[-1]
        for i in range(nx):
            s = 0.0
            for j in range(nz):
                d = 1.0 - (j + 0.5) * dxi
                s += (1.0 - R[i, j]) * d * d
            F[i + 1] = mu * H[i] ** 3 * s * dxi
        F[0] = 0.0
        F[nx] = 0.0
        for i in range(nx):
            rH[i] = -(F[i + 1] - F[i]) / dx
        for i in range(nx):
            h = Hp[i + 1]
            hx = (Hp[i + 2] - Hp[i]) / (2 * dx)
            hxx = (Hp[i + 2] - 2 * h + Hp[i]) / dx**2
            a, b, ht = hx / h, hxx / h, rH[i] / h
            delta = delta0 - beta * hx
            for j in range(nz):
                xi = (j + 0.5) * dxi
                c = P[i + 1, j + 1]
                r_xx = (P[i, j + 1] - 2 * c + P[i + 2, j + 1]) / dx**2
                r_zz = (P[i + 1, j] - 2 * c + P[i + 1, j + 2]) / dxi**2
                r_z = (P[i + 1, j + 2] - P[i + 1, j]) / (2 * dxi)
                r_xz = (P[i + 2, j + 2] - P[i + 2, j] - P[i, j + 2] + P[i, j]) / (4 * dx * dxi)
                lap = (
                    r_xx
                    - 2 * xi * a * r_xz
                    + (1 / h**2 + xi * xi * a * a) * r_zz
                    + xi * (2 * a * a - b) * r_z
                )
                rR[i, j] = lap + c * (1 - c) * (c - delta) + xi * ht * r_z
        R += dt * rR
        H += dt * rH
    return R, H


@numba.njit(cache=True, error_model="numpy")
def reference_steps_3d(R, H, n, dt, dx, dy, delta0, beta, mu):
    """The 3D scheme (x: zero-gradient ghosts, closed outlet, no influx; y periodic; ρ = 1
    at ξ = 0, ρ_ξ = 0 at ξ = 1; Eq. mass with the x flux only) on a padded array rebuilt
    every step."""
    nx, ny, nz = R.shape
    dxi = 1.0 / nz
    P = np.empty((nx + 2, ny + 2, nz + 2))
    Hp = np.empty((nx + 2, ny + 2))
    rR = np.empty_like(R)
    rH = np.empty_like(H)
    F = np.empty(nx + 1)
    for _ in range(n):
        P[1:-1, 1:-1, 1:-1] = R
        P[0, 1:-1, 1:-1] = R[0]
        P[-1, 1:-1, 1:-1] = R[-1]
        P[:, 0, :] = P[:, -2, :]
        P[:, -1, :] = P[:, 1, :]
        P[:, :, 0] = 2.0 - P[:, :, 1]
        P[:, :, -1] = P[:, :, -2]
        Hp[1:-1, 1:-1] = H
        Hp[0, 1:-1] = H[0]
        Hp[-1, 1:-1] = H[-1]
        Hp[:, 0] = Hp[:, -2]
        Hp[:, -1] = Hp[:, 1]
        for jy in range(ny):
            for i in range(nx):
                s = 0.0
                for k in range(nz):
                    d = 1.0 - (k + 0.5) * dxi
                    s += (1.0 - R[i, jy, k]) * d * d
                F[i + 1] = mu * H[i, jy] ** 3 * s * dxi
            F[0] = 0.0
            F[nx] = 0.0
            for i in range(nx):
                rH[i, jy] = -(F[i + 1] - F[i]) / dx
        for i in range(nx):
            for jy in range(ny):
                ii, jj = i + 1, jy + 1
                h = Hp[ii, jj]
                hx = (Hp[ii + 1, jj] - Hp[ii - 1, jj]) / (2 * dx)
                hy = (Hp[ii, jj + 1] - Hp[ii, jj - 1]) / (2 * dy)
                hxx = (Hp[ii + 1, jj] - 2 * h + Hp[ii - 1, jj]) / dx**2
                hyy = (Hp[ii, jj + 1] - 2 * h + Hp[ii, jj - 1]) / dy**2
                a, c2, b, ht = hx / h, hy / h, (hxx + hyy) / h, rH[i, jy] / h
                g2 = a * a + c2 * c2
                delta = delta0 - beta * hx
                for k in range(nz):
                    kk = k + 1
                    xi = (k + 0.5) * dxi
                    c = P[ii, jj, kk]
                    r_xx = (P[ii - 1, jj, kk] - 2 * c + P[ii + 1, jj, kk]) / dx**2
                    r_yy = (P[ii, jj - 1, kk] - 2 * c + P[ii, jj + 1, kk]) / dy**2
                    r_zz = (P[ii, jj, kk - 1] - 2 * c + P[ii, jj, kk + 1]) / dxi**2
                    r_z = (P[ii, jj, kk + 1] - P[ii, jj, kk - 1]) / (2 * dxi)
                    r_xz = (
                        P[ii + 1, jj, kk + 1] - P[ii + 1, jj, kk - 1]
                        - P[ii - 1, jj, kk + 1] + P[ii - 1, jj, kk - 1]
                    ) / (4 * dx * dxi)  # fmt: skip
                    r_yz = (
                        P[ii, jj + 1, kk + 1] - P[ii, jj + 1, kk - 1]
                        - P[ii, jj - 1, kk + 1] + P[ii, jj - 1, kk - 1]
                    ) / (4 * dy * dxi)  # fmt: skip
                    lap = (
                        r_xx
                        + r_yy
                        - 2 * xi * (a * r_xz + c2 * r_yz)
                        + (1 / h**2 + xi * xi * g2) * r_zz
                        + xi * (2 * g2 - b) * r_z
                    )
                    rR[i, jy, k] = lap + c * (1 - c) * (c - delta) + xi * ht * r_z
        R += dt * rR
        H += dt * rH
    return R, H


def main(nx=400, nz=16, steps=400, repeat=3):
    # h_min/h_max bracket the layer (h0 = 5.5 with a bump of 1): the grid-wide step limit
    # that eq.solve checks (stable_dt without a state) holds for these thicknesses
    eq = FreeSurfaceChutePDE(delta0=1.07, beta=0.25, mu=0.4, outlet="closed", h_min=4.0, h_max=8.0)
    grid = eq.make_grid(L=float(nx), nx=nx, nz=nz)
    st = eq.initial_state(grid, "static", h0=5.5, bump=1.0, bump_position=nx / 2)
    dt = 0.5 * min(eq.stable_dt(grid, st), eq.stable_dt(grid))
    args = eq._kernel_args(grid)
    R0, H0 = eq.columns(st)

    def fused():
        R, H = R0.copy(), H0.copy()
        euler_steps(R, H, steps, dt, *args)
        return R, H

    def reference():
        R, H = R0.copy(), H0.copy()
        reference_steps(R, H, steps, dt, args[0], eq.delta0, eq.beta, eq.mu)
        return R, H

    def pypde():
        out = eq.solve(st.copy(), t_range=steps * dt, dt=dt, tracker=None, backend="numba")
        return eq.columns(out)

    runs = {"fused": fused, "reference": reference, "py-pde": pypde}
    return _compare(runs, nx * nz * steps, repeat, f"{nx}×{nz}")


def _compare(runs, cells, repeat, size):
    """Warm up every run (compiles), check each against the first (max |Δρ|), time the
    best of `repeat`, print cell-steps/s and the speed ratios; returns the times."""
    results, times = {}, {}
    for name, f in runs.items():
        results[name] = f()  # warm-up (compiles)
        best = np.inf
        for _ in range(repeat):
            t0 = time.perf_counter()
            f()
            best = min(best, time.perf_counter() - t0)
        times[name] = best
    first, *others = runs
    for name in others:
        dR = np.max(np.abs(results[name][0] - results[first][0]))
        print(f"{name:12s} vs {first}: max |Δρ| = {dR:.2e}")
    for name, t in times.items():
        print(f"{name:12s} {t:8.4f} s  {cells / t:10.3e} cell-steps/s  ({size})")
    for name in others:
        print(f"{first} / {name} speed = {times[name] / times[first]:.2f}")
    return times


def main_3d(nx=64, ny=32, nz=8, steps=100, repeat=3):
    """The 3D (x, y, ξ) comparison (module docstring); returns the best wall times."""
    # h_min/h_max bracket the layer (h0 = 5.5 with a bump of 1): the grid-wide step limit
    # that eq.solve checks (stable_dt without a state) holds for these thicknesses
    eq = FreeSurfaceChutePDE(delta0=1.07, beta=0.25, mu=0.4, outlet="closed", h_min=4.0, h_max=8.0)
    grid = eq.make_grid(L=float(nx), nx=nx, nz=nz, W=float(ny), ny=ny)
    st = eq.initial_state(grid, "static", h0=5.5, bump=1.0, bump_position=nx / 2)
    dt = 0.5 * min(eq.stable_dt(grid, st), eq.stable_dt(grid))
    R0, H0 = eq.columns(st)
    dx, dy = grid.discretization[:2]

    _, lk, lv, hk, hv = eq._codes(grid)

    def fused():
        R, H = R0.copy(), H0.copy()
        euler_steps_3d(
            R, H, steps, dt, dx, dy, False, True, lk, lv, hk, hv, eq.delta0, eq.beta, eq.mu,
            0.0, OUTLET_CLOSED, 1,
        )  # fmt: skip
        return R, H

    def reference():
        R, H = R0.copy(), H0.copy()
        reference_steps_3d(R, H, steps, dt, dx, dy, eq.delta0, eq.beta, eq.mu)
        return R, H

    def pypde():
        out = eq.solve(st.copy(), t_range=steps * dt, dt=dt, tracker=None, backend="numba")
        return eq.columns(out)

    runs = {"fused-3d": fused, "reference-3d": reference, "py-pde-3d": pypde}
    return _compare(runs, nx * ny * nz * steps, repeat, f"{nx}×{ny}×{nz}")


# %%
if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=400)
    ap.add_argument("--nz", type=int, default=16)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--ny", type=int, default=32, help="3D: cells along y (0: skip 3D)")
    ap.add_argument("--nx3", type=int, default=64, help="3D: cells along x")
    ap.add_argument("--nz3", type=int, default=8, help="3D: cells along ξ")
    ap.add_argument("--steps3", type=int, default=100, help="3D: steps")
    a = ap.parse_args()
    main(a.nx, a.nz, a.steps)
    if a.ny > 0:
        main_3d(a.nx3, a.ny, a.nz3, a.steps3)
