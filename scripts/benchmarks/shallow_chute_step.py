"""Speed of the 2D A–h system on the paper's 1200×600 grid (Figs. 4, 5).

In one run (so that machine load affects all variants alike) it steps
  (a) ShallowChutePDE via the user path eq.solve(state, t_range, dt, solver="euler",
      backend="numba") — which uses the class's fused in-place Euler step — in double
      precision (the default) and, as (s), with precision="single" (the same step in float32),
  (a2) the same with scheme="second-order" (the default: MUSCL fluxes + two-stage SSP-RK2
      step); (a), (a1), (s), (b) use scheme="first-order",
  (r) the fused reference: the same first-order stencil written plainly as one numba
      function (all steps in one call, a prange over rows per step, padded ping-pong),
  (r2) the same for the second-order stencil (one prange over rows per stage, every cell
      recomputing the fluxes it needs; the Heun average folded into the second stage),
  (b) the same ShallowChutePDE with fused=False (py-pde's Euler: state += dt*rhs),
  (c) the same equations as py-pde's generic pde.PDE string expressions,
and prints cell-steps per second, their ratios, and compile time separately
(compile = wall time of a 1-step solve; every solve recompiles). With --fig4 it then times
the full triangular avalanche of Fig. 4 (t = 250, dt = 0.025) through eq.solve, compile
included, in both precisions, and prints how far the single-precision h departs from the
double-precision one.

    python scripts/benchmarks/shallow_chute_step.py [--steps 200] [--fig4] [--nx 1200 --ny 600]
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numba
import numpy as np
import pde

from pde_granular import ShallowChutePDE
from pde_granular.numerics import chute_kernels as ck

PAR = dict(alpha=0.15, beta=0.25, delta0=1.2)  # Fig. 4
H0 = 3.0


def generic_pde():
    d = f"({PAR['delta0']} - {PAR['beta']}*d_dx(h))"
    rhs = {
        "A": f"({d} - 1 - pi**2/(4*h**2))*A + laplace(A) + 8*(2 - {d})/(3*pi)*A**2 - 0.75*A**3",
        "h": f"-{PAR['alpha']}*d_dx(h**3*A)",
    }
    return pde.PDE(rhs, bc={"x": {"derivative": 0}, "y": "periodic"})


def c_reference(eq, state, steps, dt, repeat=3):
    """Single-thread ns per cell-step of the package's kernel and of the same stencil in C
    (scripts/benchmarks/chute_step_reference.c, gcc -O3 -march=native -ffast-math), side by side, in
    both precisions, after checking that both give the same state. None if no gcc."""
    gcc = shutil.which("gcc")
    if eq.alpha_bar != 0:  # the C file has no convective term
        print("(C reference skipped: it assumes alpha_bar = 0)")
        return None
    if gcc is None:
        print("(C reference skipped: no gcc)")
        return None
    src = Path(__file__).with_name("chute_step_reference.c")
    A, H = state[0].data, state[1].data
    nx, ny = A.shape
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for prec, dtype, ctype in (
            ("double", np.float64, "double"),
            ("single", np.float32, "float"),
        ):
            lib_path = Path(tmp) / f"ref_{prec}.so"
            subprocess.run(
                [
                    gcc,
                    "-O3",
                    "-march=native",
                    "-ffast-math",
                    "-shared",
                    "-fPIC",
                    f"-DREAL={ctype}",
                    str(src),
                    "-o",
                    str(lib_path),
                ],
                check=True,
            )
            lib = ctypes.CDLL(str(lib_path))
            kc, outflow = eq._constants(state.grid, dtype, 1.0, dt, ck.A_TINY_OF[prec])
            ptr = np.ctypeslib.ndpointer(dtype=dtype, flags="C_CONTIGUOUS")
            lib.euler_steps.argtypes = [
                ctypes.c_int,
                ctypes.c_int,
                ptr,
                ptr,
                ptr,
                ptr,
                ptr,
                ctypes.c_int,
                ctypes.c_int,
            ]
            best_c, best_nb = np.inf, np.inf
            for _ in range(repeat):
                P = [np.ascontiguousarray(x, dtype=dtype) for x in ck._padded(A, H)]
                Q = [x.copy() for x in P]
                t0 = time.perf_counter()
                which = lib.euler_steps(nx, ny, P[0], P[1], Q[0], Q[1], kc, int(outflow), steps)
                best_c = min(best_c, time.perf_counter() - t0)
                ref = (P, Q)[which]
                An, Hn = A.copy(), H.copy()
                work = np.empty((4, nx + 2, ny + 2), dtype)
                ck.euler_steps(An, Hn, work, 1, kc, outflow, 1, 1)  # compile outside the clock
                An, Hn = A.copy(), H.copy()
                t0 = time.perf_counter()
                ck.euler_steps(An, Hn, work, steps, kc, outflow, 1, 1)
                best_nb = min(best_nb, time.perf_counter() - t0)
            diff = max(abs(ref[0][1:-1, 1:-1] - An).max(), abs(ref[1][1:-1, 1:-1] - Hn).max())
            scale = np.finfo(dtype).eps * 1e3
            ns = lambda t: t / steps / (nx * ny) * 1e9  # noqa: E731
            print(
                f"C reference ({prec}, 1 thread, gcc -O3 -march=native -ffast-math): "
                f"{ns(best_c):.2f} ns/cell-step   package kernel, 1 thread: "
                f"{ns(best_nb):.2f} ns/cell-step   (C is {best_nb / best_c:.2f}× faster; "
                f"same state to {diff:.1e}{'' if diff < scale else '  ← MISMATCH'})",
                flush=True,
            )
            out[prec] = (best_c / steps, best_nb / steps)
    return out


@numba.njit(cache=True, parallel=True, error_model="numpy", fastmath=True)
def reference_steps(PA, PH, QA, QH, steps, dt, dx, dy, alpha, beta, delta0):
    """The fused reference: `steps` first-order Euler steps of the 2D A–h system (ᾱ = 0,
    no influx, free outflow) on padded arrays, written plainly: per step a prange over
    rows, each row recomputing both of its face fluxes. Returns the final pair."""
    nx, ny = PA.shape[0] - 2, PA.shape[1] - 2
    c2 = 8.0 / (3.0 * np.pi)
    p4 = np.pi**2 / 4
    for _ in range(steps):
        for j in range(ny + 2):
            PA[0, j], PH[0, j] = PA[1, j], PH[1, j]
            PA[nx + 1, j], PH[nx + 1, j] = PA[nx, j], PH[nx, j]
        for i in numba.prange(1, nx + 1):
            for j in range(1, ny + 1):
                a, h = PA[i, j], PH[i, j]
                q = alpha * h**3 * a
                ql = alpha * PH[i - 1, j] ** 3 * PA[i - 1, j]
                qr = alpha * PH[i + 1, j] ** 3 * PA[i + 1, j]
                fl = 0.0 if i == 1 else (ql if PA[i - 1, j] + a >= 0 else q)
                if i == nx:
                    fr = q if a > 0 else 0.0
                else:
                    fr = q if a + PA[i + 1, j] >= 0 else qr
                d = delta0 - beta * (PH[i + 1, j] - PH[i - 1, j]) / (2 * dx)
                lap = (PA[i + 1, j] - 2 * a + PA[i - 1, j]) / dx**2
                lap += (PA[i, j + 1] - 2 * a + PA[i, j - 1]) / dy**2
                r = (d - 1 - p4 / (h * h)) * a + lap + c2 * (2 - d) * a * a - 0.75 * a**3
                QA[i, j] = a + dt * r
                QH[i, j] = h - dt * (fr - fl) / dx
            QA[i, 0], QA[i, ny + 1] = QA[i, ny], QA[i, 1]
            QH[i, 0], QH[i, ny + 1] = QH[i, ny], QH[i, 1]
        PA, QA = QA, PA
        PH, QH = QH, PH
    return PA, PH


def measure_reference(state, steps, dt, repeat=2, scheme="first-order"):
    """Wall s per step of the fused reference of `scheme` (`reference_steps` or
    `reference_steps2`, compiled outside the clock), best of `repeat`; also its largest
    difference from the package's step of the same scheme."""
    kernel, label, of = {
        "first-order": (reference_steps, "(r) fused numba reference", "(a)"),
        "second-order": (reference_steps2, "(r2) fused numba reference, 2nd order", "(a2)"),
    }[scheme]
    A, H = state[0].data, state[1].data
    dx, dy = state.grid.discretization
    args = (dt, dx, dy, PAR["alpha"], PAR["beta"], PAR["delta0"])
    P = [np.ascontiguousarray(x) for x in ck._padded(A, H)]
    kernel(*[x.copy() for x in P], *[x.copy() for x in P], 1, *args)
    best = np.inf
    for _ in range(repeat):
        PA, PH = (x.copy() for x in P)
        t0 = time.perf_counter()
        RA, RH = kernel(PA, PH, PA.copy(), PH.copy(), steps, *args)
        best = min(best, (time.perf_counter() - t0) / steps)
    eq = ShallowChutePDE(**PAR, threads=1, scheme=scheme)
    pkg = state.copy()
    eq.make_fused_euler_steps(pkg, dt)(pkg.data, steps)
    diff = max(abs(RA[1:-1, 1:-1] - pkg.data[0]).max(), abs(RH[1:-1, 1:-1] - pkg.data[1]).max())
    print(
        f"{label:<34} {best * 1e3:9.2f} ms/step wall   "
        f"{state.grid.num_cells / best / 1e6:8.2f} Mcell-steps/s   (same state as {of} to "
        f"{diff:.1e})",
        flush=True,
    )
    return state.grid.num_cells / best


@numba.njit(inline="always", fastmath=True)
def _ref_slope(qm, q0, qp):
    """van Leer limited slope of the cell with flux values qm, q0, qp (left, own, right)."""
    a, b = q0 - qm, qp - q0
    return 2 * a * b / (a + b) if a * b > 0 else 0.0


@numba.njit(cache=True, parallel=True, error_model="numpy", fastmath=True)
def _reference_stage2(PA, PH, BA, BH, QA, QH, w, dt, dx, dy, alpha, beta, delta0):
    """(QA, QH) = w·(BA, BH) + (1 − w)·((PA, PH) + dt·rate) of the second-order scheme
    (ᾱ = 0, no influx, free outflow), plainly: one prange over rows, every cell
    recomputing the q = α h³ A of its five neighbours and the slopes of three."""
    nx, ny = PA.shape[0] - 2, PA.shape[1] - 2
    c2 = 8.0 / (3.0 * np.pi)
    p4 = np.pi**2 / 4
    for j in range(ny + 2):
        PA[0, j], PH[0, j] = PA[1, j], PH[1, j]
        PA[nx + 1, j], PH[nx + 1, j] = PA[nx, j], PH[nx, j]
    for i in numba.prange(1, nx + 1):
        im2, ip2 = max(i - 2, 0), min(i + 2, nx + 1)
        for j in range(1, ny + 1):
            a, h = PA[i, j], PH[i, j]
            q = alpha * h**3 * a
            qm = alpha * PH[i - 1, j] ** 3 * PA[i - 1, j]
            qp = alpha * PH[i + 1, j] ** 3 * PA[i + 1, j]
            qmm = alpha * PH[im2, j] ** 3 * PA[im2, j]
            qpp = alpha * PH[ip2, j] ** 3 * PA[ip2, j]
            s0 = _ref_slope(qm, q, qp)
            if i == 1:
                fl = 0.0
            elif PA[i - 1, j] + a >= 0:
                fl = qm + 0.5 * _ref_slope(qmm, qm, q)
            else:
                fl = q - 0.5 * s0
            if i == nx:
                fr = q if a > 0 else 0.0
            elif a + PA[i + 1, j] >= 0:
                fr = q + 0.5 * s0
            else:
                fr = qp - 0.5 * _ref_slope(q, qp, qpp)
            d = delta0 - beta * (PH[i + 1, j] - PH[i - 1, j]) / (2 * dx)
            lap = (PA[i + 1, j] - 2 * a + PA[i - 1, j]) / dx**2
            lap += (PA[i, j + 1] - 2 * a + PA[i, j - 1]) / dy**2
            r = (d - 1 - p4 / (h * h)) * a + lap + c2 * (2 - d) * a * a - 0.75 * a**3
            QA[i, j] = w * BA[i, j] + (1 - w) * (a + dt * r)
            QH[i, j] = w * BH[i, j] + (1 - w) * (h - dt * (fr - fl) / dx)
        QA[i, 0], QA[i, ny + 1] = QA[i, ny], QA[i, 1]
        QH[i, 0], QH[i, ny + 1] = QH[i, ny], QH[i, 1]


@numba.njit(cache=True, error_model="numpy", fastmath=True)
def reference_steps2(PA, PH, QA, QH, steps, dt, dx, dy, alpha, beta, delta0):
    """The fused reference of the second-order scheme: `steps` SSP-RK2 (Heun) steps
    u* = u + dt f(u), u' = ½u + ½(u* + dt f(u*)), each stage one `_reference_stage2`
    (the Heun average folded into the second; (QA, QH) the ping-pong pair, as in
    `reference_steps`). Returns the final pair."""
    SA, SH = np.empty_like(PA), np.empty_like(PH)
    for _ in range(steps):
        _reference_stage2(PA, PH, PA, PH, SA, SH, 0.0, dt, dx, dy, alpha, beta, delta0)
        _reference_stage2(SA, SH, PA, PH, QA, QH, 0.5, dt, dx, dy, alpha, beta, delta0)
        PA, QA = QA, PA
        PH, QH = QH, PH
    return PA, PH


def measure(name, eq, state, steps, dt):
    """Compile time and steady cost per step from ONE solve: a callback records the wall
    clock at t=0 (after compilation), after the first step and at the end."""
    stamps = []
    tr = pde.trackers.CallbackTracker(
        lambda s, t: stamps.append((time.perf_counter(), time.process_time())),
        interrupts=[0.0, dt, steps * dt],
    )
    t0 = time.perf_counter()
    eq.solve(state.copy(), t_range=steps * dt, dt=dt, solver="euler", backend="numba", tracker=[tr])
    compile_s = stamps[0][0] - t0
    per_step = (stamps[-1][0] - stamps[1][0]) / (steps - 1)
    cpu_step = (stamps[-1][1] - stamps[1][1]) / (steps - 1)
    rate = state.grid.num_cells / per_step
    print(
        f"{name:<34} compile {compile_s:6.2f} s   {per_step * 1e3:9.2f} ms/step wall "
        f"({cpu_step * 1e3:8.2f} ms CPU)   {rate / 1e6:8.2f} Mcell-steps/s",
        flush=True,
    )
    return rate, compile_s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nx", type=int, default=1200)
    ap.add_argument("--ny", type=int, default=600)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--generic-steps", type=int, default=20)
    ap.add_argument("--dt", type=float, default=0.025)
    ap.add_argument("--fig4", action="store_true", help="also time Fig. 4 to t=250")
    ap.add_argument(
        "--threads",
        default="auto",
        help="threads of the fused step for (a) and --fig4 (default: the class "
        "default 'auto' = py-pde's multithreading policy)",
    )
    ap.add_argument(
        "--no-c-reference",
        action="store_true",
        help="skip the C reference of the same stencil (needs gcc)",
    )
    ap.add_argument(
        "--repeat",
        type=int,
        default=2,
        help="measure (a) and (c) this many times, alternating (load noise)",
    )
    args = ap.parse_args(argv)
    threads = args.threads if args.threads == "auto" else int(args.threads)

    grid = ShallowChutePDE.make_grid(L=400.0, N=args.nx, Ly=200.0, Ny=args.ny)
    eq = ShallowChutePDE(**PAR, threads=threads, scheme="first-order")
    state = eq.initial_state(grid, h0=H0, bump_amplitude=1.0, bump_width=5.0)
    # develop an avalanche first so that all terms are active (A ≠ 0 on part of the grid)
    state = eq.solve(
        state, t_range=20 * args.dt, dt=args.dt, solver="euler", backend="numba", tracker=None
    )
    print(
        f"grid {args.nx}×{args.ny} = {grid.num_cells} cells, dt={args.dt}; "
        f"pde {pde.__version__}; numba threads {numba.get_num_threads()}; py-pde "
        f"multithreading '{pde.config['backend.numba.multithreading']}'"
    )
    gen_state = pde.FieldCollection(
        [
            pde.ScalarField(grid, state[0].data, label="A"),
            pde.ScalarField(grid, state[1].data, label="h"),
        ]
    )
    gen_eq = generic_pde()
    n_thr = eq.threads_for(grid)
    serial_eq = ShallowChutePDE(**PAR, threads=1, scheme="first-order")
    single_eq = ShallowChutePDE(**PAR, threads=threads, precision="single", scheme="first-order")
    second_eq = ShallowChutePDE(**PAR, threads=threads, scheme="second-order")
    fused, generic, serial, single, second, refs, refs2 = [], [], [], [], [], [], []
    for _ in range(max(1, args.repeat)):
        refs.append(measure_reference(state, args.steps, args.dt, repeat=1))
        refs2.append(measure_reference(state, args.steps, args.dt, 1, "second-order"))
        second.append(
            measure(
                f"(a2) same, scheme='second-order', threads→{n_thr}",
                second_eq,
                state,
                args.steps,
                args.dt,
            )[0]
        )
        fused.append(
            measure(
                f"(a) ShallowChutePDE fused, threads={args.threads}→{n_thr}",
                eq,
                state,
                args.steps,
                args.dt,
            )[0]
        )
        single.append(
            measure(
                f"(s) same, precision='single', threads→{n_thr}",
                single_eq,
                state,
                args.steps,
                args.dt,
            )[0]
        )
        serial.append(
            measure("(a1) ShallowChutePDE fused, threads=1", serial_eq, state, args.steps, args.dt)[
                0
            ]
        )
        generic.append(
            measure("(c) generic pde.PDE strings", gen_eq, gen_state, args.generic_steps, args.dt)[
                0
            ]
        )
    unfused, _ = measure(
        "(b) ShallowChutePDE, py-pde Euler",
        ShallowChutePDE(**PAR, fused=False, scheme="first-order"),
        state,
        max(args.steps // 4, 5),
        args.dt,
    )
    f, g, s1, sp = max(fused), max(generic), max(serial), max(single)  # best of the repeats
    f2, r, r2 = max(second), max(refs), max(refs2)
    print(
        f"fraction of the fused reference (r): first order (a) {f / r:.2f}  [each repeat: "
        f"{', '.join(f'{a / b:.2f}' for a, b in zip(fused, refs))}]   second order (a2) "
        f"{f2 / r:.2f}   (a2)/(a) = {f2 / f:.2f} (two stages per step: ≥ 0.5 is the cost of "
        f"the stages alone)   ms/step: (a) {grid.num_cells / f * 1e3:.2f}, (a2) "
        f"{grid.num_cells / f2 * 1e3:.2f}, (r) {grid.num_cells / r * 1e3:.2f}"
    )
    print(
        f"second order against its own fused reference (r2): (a2)/(r2) = {f2 / r2:.2f}  [each "
        f"repeat: {', '.join(f'{a / b:.2f}' for a, b in zip(second, refs2))}]   ms/step: (a2) "
        f"{grid.num_cells / f2 * 1e3:.2f}, (r2) {grid.num_cells / r2 * 1e3:.2f}, (a) "
        f"{grid.num_cells / f * 1e3:.2f} (target (a2)/(r2) >= 0.65)"
    )
    print(
        f"ratio (a)/(c) = {f / g:.1f}×  [each repeat: "
        f"{', '.join(f'{a / c:.1f}' for a, c in zip(fused, generic))}]   "
        f"(s)/(c) = {sp / g:.1f}×  [each repeat: "
        f"{', '.join(f'{a / c:.1f}' for a, c in zip(single, generic))}]   (s)/(a) = {sp / f:.2f}×   "
        f"(a1)/(c) = {s1 / g:.1f}×   (a)/(a1) = {f / s1:.2f}×   (a)/(b) = {f / unfused:.1f}×   "
        f"(b)/(c) = {unfused / g:.1f}×   (target >= 30×)"
    )
    if not args.no_c_reference:
        ref = c_reference(eq, state, max(args.steps // 4, 10), args.dt)
        if ref:
            for prec in ("double", "single"):
                c_step = ref[prec][0]
                if prec == "double":
                    print(
                        f"fraction of the gcc stencil on {n_thr} perfectly scaling thread(s): "
                        f"(a) {(c_step / n_thr) / (grid.num_cells / f):.2f}"
                        f", (a2) {(c_step / n_thr) / (grid.num_cells / f2):.2f} (per step)"
                    )
                print(
                    f"ceiling ({prec}): the C step on 2 perfectly scaling threads would take "
                    f"{c_step / 2 * 1e3:.2f} ms, i.e. at most {2 * grid.num_cells / (g * c_step):.1f}×"
                    f" the generic version (its best: {grid.num_cells / g * 1e3:.2f} ms/step)"
                )
    if args.fig4:
        finals = {}
        for name, model in (("double", eq), ("single", single_eq)):
            s0 = model.initial_state(grid, h0=H0, bump_amplitude=1.0, bump_width=5.0)
            t0, c0 = time.perf_counter(), time.process_time()
            final = model.solve(
                s0, t_range=250.0, dt=args.dt, solver="euler", backend="numba", tracker=None
            )
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            finals[name] = final
            print(
                f"Fig. 4 (t=250, {int(round(250 / args.dt))} steps, precision={name}, "
                f"threads={args.threads}→{n_thr}) via eq.solve: {wall:.1f} s wall, "
                f"{cpu:.1f} s CPU of this process, incl. compile (target <= 45 s wall); "
                f"max h = {final[1].data.max():.4f}"
            )
        dh = abs(finals["single"][1].data - finals["double"][1].data).max()
        dA = abs(finals["single"][0].data - finals["double"][0].data).max()
        dm = abs(finals["single"][1].integral / finals["double"][1].integral - 1)
        print(
            f"single − double at t=250: max|Δh| = {dh:.2e}, max|ΔA| = {dA:.2e}, "
            f"relative mass difference {dm:.1e}"
        )
    try:
        import os

        print(f"load average during the run: {os.getloadavg()}")
    except OSError:  # pragma: no cover
        pass


if __name__ == "__main__":
    main()
