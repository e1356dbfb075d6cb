"""The uphill travelling front of the A–h model (:mod:`pde_granular.theory.travelling_front`)
as a :class:`~.branch.Branch`, so its existence limit is reported like every other
boundary: a branch of fronts parametrised by their speed V, with param = the unknown of
the BVP (h0 at fixed δ0, or δ0 at fixed h0) and a SpecialPoint of kind "fold" at its
minimum (the thinnest layer / smallest δ0 that carries a front; its speed V0 there is
the velocity gap).
"""

from __future__ import annotations

import math

import numpy as np

from .branch import Branch, SpecialPoint

__all__ = ["front_branch"]


def front_branch(
    alpha: float, beta: float, *, delta0: float | None = None, h0: float | None = None, **kw
) -> Branch:
    """The branch of uphill fronts and its fold, from
    :func:`~pde_granular.theory.travelling_front.uphill_front_existence_limit` (SciPy's
    BVP solver continued in V; the fold refined by parabolas on finer V grids).

    Give `delta0` (the fold is in h0) or `h0` (the fold is in δ0); `kw` go to the BVP
    continuation (seed, step, X, n, a_left, tol). The branch points are the coarse V scan
    (param = h0 or δ0, observable "V"); ``special[0]`` is the fold with tolerance = the
    theory's value_error (refinement ⊕ domain change) and observables V0 and V0_error.
    The fronts are not stable states of a gradient problem: ``n_unstable`` is −1
    (not computed) and ``eigenvalues`` is empty.
    """
    from ..theory.travelling_front import uphill_front_existence_limit

    lim = uphill_front_existence_limit(alpha, beta, delta0=delta0, h0=h0, **kw)
    V, vals = (np.asarray(a, float) for a in lim["branch"])
    key = lim["unknown"]
    i = int(np.argmin(vals))
    fold = SpecialPoint(
        kind="fold",
        param=float(lim["value"]),
        index=max(i - 1, 0),
        norm=float(lim["V0"]),
        observables={"V": float(lim["V0"]), "V0_error": float(lim["V0_error"])},
        tolerance=float(lim["value_error"]),
    )
    tp = np.gradient(vals) if vals.size > 1 else np.zeros_like(vals)
    fixed = {"delta0": delta0} if delta0 is not None else {"h0": h0}
    return Branch(
        param_name=key,
        param=vals,
        norm=V,
        observables={"V": V},
        eigenvalues=np.full((vals.size, 1), np.nan + 0j),
        n_unstable=np.full(vals.size, -1),
        tangent_p=-np.sign(tp) if vals.size else tp,
        special=[fold],
        info={
            "description": f"uphill travelling fronts (A-h model, alpha={alpha:g}, "
            f"beta={beta:g}, {key} unknown), parametrised by V",
            "alpha": alpha,
            "beta": beta,
            **fixed,
            "refinement_change": lim["refinement_change"],
            "domain_change": lim["domain_change"],
            "V0": float(lim["V0"]),
            "V0_error": float(lim["V0_error"]),
        },
        stop_reason="passed the minimum of the unknown"
        if math.isfinite(lim["value"])
        else "no fold",
    )
