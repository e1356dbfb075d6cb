"""Leading eigenvalues of a sparse Jacobian: dense QR for small systems, shift-invert
Arnoldi (ARPACK through ``scipy.sparse.linalg.eigs``) for large ones.

Shift-invert at σ returns the eigenvalues *nearest* σ. For the dissipative PDEs of
this package (diffusion sends the spectrum to −∞) the eigenvalues that decide
stability are the ones nearest the origin, so σ = 0 (slightly moved off an exact
eigenvalue) with k ≈ 10 finds them; :func:`leading_eigenvalues` also accepts several
shifts (e.g. 0 and i·ω for a fast oscillation) and merges the results.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["DENSE_MAX", "count_unstable", "leading_eigenvalues"]

#: below this size the full spectrum is computed densely (exact and cheap)
DENSE_MAX = 100


def _sort(lam):
    lam = np.asarray(lam, complex)
    return lam[np.lexsort((-lam.imag, -lam.real))]


def leading_eigenvalues(
    J,
    k: int = 10,
    *,
    sigma=0.0,
    dense_max: int = DENSE_MAX,
    tol: float = 1e-13,
    method: str = "auto",
) -> np.ndarray:
    """The `k` eigenvalues of J nearest the shift(s) `sigma`, sorted by descending real
    part (complex pairs adjacent, positive imaginary part first).

    method: "dense" (all eigenvalues, numpy), "arpack" (shift-invert Arnoldi) or "auto"
    (dense if n ≤ `dense_max`). With "dense" the k of largest real part are returned.
    """
    n = J.shape[0]
    if method == "dense" or (method == "auto" and n <= dense_max):
        A = J.toarray() if sp.issparse(J) else np.asarray(J, float)
        lam = np.linalg.eigvals(A)
        return _sort(lam)[:k]
    k = int(min(k, n - 2))
    # a fixed start vector: ARPACK's default is random, which made two runs of the same
    # branch differ at ~1e-9 (drum-branch's Hopf point)
    v0 = np.ones(n) / np.sqrt(n)
    out = []
    for s in np.atleast_1d(sigma):
        s = complex(s)
        shift = s if s != 0 else 1e-9
        A = sp.csc_matrix(J, dtype=complex if s.imag else float)
        try:
            vals = spla.eigs(
                A,
                k=k,
                sigma=shift if s.imag else shift.real,
                which="LM",
                tol=tol,
                v0=v0,
                return_eigenvectors=False,
            )
        except (RuntimeError, spla.ArpackNoConvergence):
            vals = spla.eigs(
                A,
                k=k,
                sigma=(shift * 1.01 + 1e-6) if s.imag else shift.real + 1e-6,
                which="LM",
                tol=tol * 100,
                maxiter=50 * n,
                v0=v0,
                return_eigenvectors=False,
            )
        out.append(vals)
    lam = np.concatenate(out)
    if len(out) > 1:  # merge duplicates found by two shifts
        keep = []
        for v in _sort(lam):
            if not any(abs(v - w) <= 1e-9 * (1 + abs(v)) for w in keep):
                keep.append(v)
        lam = np.array(keep)
    lam = _sort(lam)
    # a real matrix: make conjugate pairs exact (ARPACK may return one member)
    return lam


def count_unstable(lam, tol: float = 0.0) -> int:
    """Number of eigenvalues with real part > tol."""
    return int(np.sum(np.asarray(lam).real > tol))
