"""Newton's method for F(u; p) = 0 with a sparse Jacobian (SuperLU)."""

from __future__ import annotations

import dataclasses

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["NewtonResult", "newton", "solve_sparse"]


@dataclasses.dataclass
class NewtonResult:
    u: np.ndarray
    converged: bool
    iterations: int
    residual_norm: float
    message: str = ""


def solve_sparse(A, b):
    """Solve A x = b (sparse LU; dense for tiny systems)."""
    A = sp.csc_matrix(A)
    if A.shape[0] <= 3:
        return np.linalg.solve(A.toarray(), b)
    return spla.splu(A).solve(np.asarray(b, float))


def newton(
    problem,
    u0,
    p,
    *,
    tol: float = 1e-10,
    xtol: float = 1e-12,
    maxiter: int = 30,
    damping: bool = True,
) -> NewtonResult:
    """Solve F(u; p) = 0 from `u0` at fixed `p`.

    Converged when ‖F‖∞ ≤ tol·(1 + ‖F(u0)‖∞ scale ignored) — i.e. ‖F‖∞ ≤ tol — or the
    Newton step ‖du‖∞ ≤ xtol·(1 + ‖u‖∞) after at least one step. With `damping` a
    step that increases ‖F‖ is halved (up to 8 times).
    """
    u = np.array(u0, float)
    f = problem.F(u, p)
    r = float(np.max(np.abs(f)))
    for k in range(1, maxiter + 1):
        if not np.isfinite(r):
            return NewtonResult(u, False, k - 1, r, "non-finite residual")
        if r <= tol:
            return NewtonResult(u, True, k - 1, r)
        try:
            du = solve_sparse(problem.J(u, p), -f)
        except (RuntimeError, np.linalg.LinAlgError) as err:
            return NewtonResult(u, False, k - 1, r, f"singular Jacobian: {err}")
        lam = 1.0
        for _ in range(9 if damping else 1):
            un = u + lam * du
            fn = problem.F(un, p)
            rn = float(np.max(np.abs(fn)))
            if np.isfinite(rn) and (rn < r or not damping or lam < 1 / 128):
                break
            lam *= 0.5
        u, f, r = un, fn, rn
        if (
            float(np.max(np.abs(lam * du))) <= xtol * (1.0 + float(np.max(np.abs(u))))
            and r <= 1e3 * tol
        ):
            return NewtonResult(u, True, k, r)
    return NewtonResult(u, r <= tol, maxiter, r, "" if r <= tol else "no convergence")
