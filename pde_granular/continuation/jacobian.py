"""Sparse Jacobians by coloured finite differences from a sparsity pattern.

Columns of the Jacobian that share no row (structurally orthogonal) can be perturbed
together: one pair of residual evaluations per *colour* instead of per column
(Curtis–Powell–Reid). :func:`color_columns` assigns colours greedily; for a banded
pattern of bandwidth b it needs 2b+1 colours. Central differences with step
ε^{1/3}·max(1, |u_j|) give a Jacobian accurate to ~1e-10 relative for smooth residuals
(forward differences would give ~1e-8, too coarse to locate a Hopf point to 1e-8).

A dense row (an integral over the grid, e.g. Couette's boundary-stress equation) makes
every column conflict: such models should supply their analytic Jacobian instead.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["color_columns", "fd_jacobian", "fd_parameter_derivative"]

_EPS3 = np.finfo(float).eps ** (1.0 / 3.0)


def color_columns(pattern) -> np.ndarray:
    """Greedy colouring: an integer colour per column such that no two columns of one
    colour have a nonzero in the same row of `pattern` (any SciPy sparse matrix or
    dense array)."""
    A = sp.csc_matrix(pattern, dtype=bool)
    A.eliminate_zeros()
    R = A.tocsr()
    n = A.shape[1]
    colors = np.full(n, -1, dtype=np.int64)
    for j in range(n):
        rows = A.indices[A.indptr[j] : A.indptr[j + 1]]
        if rows.size:
            neigh = np.concatenate([R.indices[R.indptr[r] : R.indptr[r + 1]] for r in rows])
            used = set(colors[neigh].tolist())
        else:
            used = set()
        c = 0
        while c in used:
            c += 1
        colors[j] = c
    return colors


def fd_jacobian(fun, u, pattern, colors=None, *, rel_step: float = _EPS3, f0=None) -> sp.csc_matrix:
    """Central-difference Jacobian of ``fun(u) -> ndarray`` on the structure `pattern`.

    Args:
        fun: residual of the flat vector u
        u: the point
        pattern: sparsity pattern (n_out × n); entries outside it are taken as zero
        colors: column colours from :func:`color_columns` (computed if None)
        rel_step: relative step (absolute for |u_j| < 1)
    """
    u = np.asarray(u, float)
    A = sp.csc_matrix(pattern, dtype=bool)
    A.eliminate_zeros()
    if colors is None:
        colors = color_columns(A)
    h = rel_step * np.maximum(1.0, np.abs(u))
    # make the steps exactly representable differences
    h = (u + h) - u
    ncol = int(colors.max()) + 1 if colors.size else 0
    DF = np.empty((ncol, A.shape[0]))
    for g in range(ncol):
        d = np.where(colors == g, h, 0.0)
        DF[g] = np.asarray(fun(u + d), float) - np.asarray(fun(u - d), float)
    rows = A.indices
    cols = np.repeat(np.arange(A.shape[1]), np.diff(A.indptr))
    vals = DF[colors[cols], rows] / (2.0 * h[cols])
    return sp.csc_matrix((vals, (rows, cols)), shape=A.shape)


def fd_parameter_derivative(fun, u, p: float, *, rel_step: float = _EPS3) -> np.ndarray:
    """∂F/∂p by central differences of ``fun(u, p)``."""
    h = rel_step * max(1.0, abs(p))
    h = (p + h) - p
    return (np.asarray(fun(u, p + h), float) - np.asarray(fun(u, p - h), float)) / (2.0 * h)
