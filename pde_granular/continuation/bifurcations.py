"""Detection and location of folds and Hopf points along a branch.

Between two consecutive branch points (u0, p0, t0) and (u1, p1) a distance Δs apart,
points at arclength σ ∈ [0, Δs] from the first are computed by the corrector of
:class:`~.arclength.ArclengthStepper` (predictor along t0), and a test function of σ
is driven to zero:

* fold: ψ_F(σ) = t_p(σ), the parameter component of the unit tangent. It changes sign
  linearly at a fold, where p(σ) is extremal, so the parameter of the fold is located
  to ≈ κ·xtol² (κ the curvature) — to rounding error in practice.
* Hopf: ψ_H(σ) = Re λ_c(σ) of the complex eigenvalue pair nearest the imaginary axis.
  First the bracket is narrowed by bisection on the *number* of unstable complex
  eigenvalues (robust when several pairs are present), then ψ_H is solved by Brent's
  method. The frequency is Im λ_c at the root.

The location tolerance reported is the bracket width in p after Brent's method plus
the corrector tolerance.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .branch import SpecialPoint

__all__ = ["complex_unstable", "fold_test", "hopf_in_parameter", "hopf_test", "locate_between"]


def complex_unstable(lam, im_tol: float = 1e-7) -> int:
    """Number of eigenvalues with Re > 0 and |Im| > im_tol."""
    lam = np.asarray(lam)
    lam = lam[np.isfinite(lam)]
    return int(np.sum((lam.real > 0) & (np.abs(lam.imag) > im_tol)))


def hopf_test(lam, im_tol: float = 1e-7):
    """(Re λ_c, Im λ_c) of the complex eigenvalue (Im > im_tol) nearest the imaginary
    axis; (nan, nan) if there is none."""
    lam = np.asarray(lam)
    lam = lam[np.isfinite(lam)]
    c = lam[lam.imag > im_tol]
    if c.size == 0:
        return math.nan, math.nan
    i = int(np.argmin(np.abs(c.real)))
    return float(c[i].real), float(c[i].imag)


def fold_test(tp) -> float:
    return float(tp)


def locate_between(st, kind: str, prev, ds: float, index: int) -> SpecialPoint:
    """Locate a fold or Hopf point between `prev` = (u0, p0, tu0, tp0, λ0) and the point
    at arclength `ds` from it (see module doc)."""
    u0, p0, tu0, tp0, _lam0 = prev
    pb = st.pb
    cache = {}

    def point(sig):
        if sig in cache:
            return cache[sig]
        if sig == 0.0:
            u, p = u0, p0
        else:
            u, p, _ok, _ = st.correct(u0, p0, tu0, tp0, sig)
        J = pb.J(u, p)
        out = {"u": u, "p": p, "J": J}
        cache[sig] = out
        return out

    def tangent_p(sig):
        q = point(sig)
        if "tp" not in q:
            q["tu"], q["tp"] = st.tangent(q["u"], q["p"], tu0, tp0, q["J"])
        return q["tp"]

    def eig(sig):
        q = point(sig)
        if "lam" not in q:
            q["lam"] = st.eigen(q["u"], q["p"], q["J"])
        return q["lam"]

    xtol = st.s.locate_xtol
    a, b = 0.0, float(ds)
    freq = None
    if kind == "fold":
        fa, fb = tangent_p(a), tangent_p(b)
        if fa * fb < 0:
            root = brentq(tangent_p, a, b, xtol=xtol, rtol=4 * np.finfo(float).eps)
        else:  # pragma: no cover - detection guarantees a sign change
            root = 0.5 * (a + b)
        width = xtol
    else:
        na = complex_unstable(eig(a), st.s.im_tol)
        # bisection on the count until the bracket is small
        for _ in range(60):
            if b - a <= 1e-3 * ds:
                break
            m = 0.5 * (a + b)
            if complex_unstable(eig(m), st.s.im_tol) == na:
                a = m
            else:
                b = m

        def psi(sig):
            return hopf_test(eig(sig), st.s.im_tol)[0]

        fa, fb = psi(a), psi(b)
        if np.isfinite(fa) and np.isfinite(fb) and fa * fb < 0:
            root = brentq(psi, a, b, xtol=xtol, rtol=4 * np.finfo(float).eps)
            width = xtol
        else:
            root = 0.5 * (a + b)
            width = b - a
        freq = abs(hopf_test(eig(root), st.s.im_tol)[1])
    q = point(root)
    lam = eig(root)
    tp = tangent_p(root) if kind == "fold" else (q.get("tp") if "tp" in q else tangent_p(root))
    tol = abs(tp) * width + (width**2 if kind == "fold" else 0.0)
    return SpecialPoint(
        kind=kind,
        param=float(q["p"]),
        index=index,
        norm=pb.measure_norm(q["u"]),
        frequency=freq,
        observables=pb.measure(q["u"], q["p"]),
        tolerance=float(tol),
        eigenvalues=np.asarray(lam),
        u=np.array(q["u"]),
    )


def hopf_in_parameter(
    problem,
    u_guess,
    p_lo: float,
    p_hi: float,
    *,
    n_eig: int = 10,
    sigma=0.0,
    xtol: float = 1e-10,
    im_tol: float = 1e-7,
    method: str = "auto",
    newton_tol: float = 1e-10,
    keep: str = "hi",
) -> SpecialPoint:
    """Locate a Hopf point in p ∈ [p_lo, p_hi] on a branch that is a graph over p
    (no fold in the bracket): Newton at fixed p (started from the last solution),
    bisection on the number of unstable complex eigenvalues, then Brent's method on
    ψ_H(p) = Re λ_c. Cheaper than a continuation for refining a Hopf point found on a
    coarser grid. The bisection keeps the count of the `keep` end ("hi" or "lo"), so with
    several Hopf points in the bracket it converges to one bordering that end's region;
    Brent's test function there is the real part of the pair that crosses (with 2m
    unstable complex eigenvalues on the stable side: the (m+1)-th rightmost pair).
    Raises ValueError if the bracket holds no change of that number."""
    from .newton import newton
    from .stability import leading_eigenvalues

    last = {"u": np.asarray(u_guess, float)}
    cache = {}

    def at(p):
        if p in cache:
            return cache[p]
        res = newton(problem, last["u"], p, tol=newton_tol)
        if not res.converged:
            raise ValueError(f"Newton failed at {problem.param_name}={p:.10g}: {res.message}")
        last["u"] = res.u
        lam = leading_eigenvalues(problem.J(res.u, p), n_eig, sigma=sigma, method=method)
        cache[p] = (res.u, lam)
        return cache[p]

    a, b = float(p_lo), float(p_hi)
    na, nb = complex_unstable(at(a)[1], im_tol), complex_unstable(at(b)[1], im_tol)
    if na == nb:
        raise ValueError(
            f"no Hopf point between {problem.param_name}={a:g} and {b:g} "
            f"({na} unstable complex eigenvalues at both ends)"
        )
    width0 = b - a
    while b - a > 1e-3 * width0:
        m = 0.5 * (a + b)
        nm = complex_unstable(at(m)[1], im_tol)
        if keep == "hi":
            if nm == nb:
                b = m
            else:
                a = m
        elif nm == na:
            a = m
        else:
            b = m

    # the pair that crosses between counts 2m and 2m + 2 is the (m+1)-th rightmost complex
    # pair: its real part is the test function (continuous through the crossing even when
    # another pair lies as close to the axis)
    m = min(complex_unstable(at(a)[1], im_tol), complex_unstable(at(b)[1], im_tol)) // 2

    def pair(p):
        lam = np.asarray(at(p)[1])
        lam = lam[np.isfinite(lam)]
        c = lam[lam.imag > im_tol]
        if c.size <= m:
            return math.nan, math.nan
        c = c[np.argsort(-c.real)]
        return float(c[m].real), float(c[m].imag)

    def psi(p):
        return pair(p)[0]

    fa, fb = psi(a), psi(b)
    if np.isfinite(fa) and np.isfinite(fb) and fa * fb < 0:
        root = brentq(psi, a, b, xtol=xtol, rtol=4 * np.finfo(float).eps)
        tol = xtol
    else:
        root, tol = 0.5 * (a + b), 0.5 * (b - a)
    u, lam = at(root)
    return SpecialPoint(
        kind="hopf",
        param=float(root),
        index=-1,
        norm=problem.measure_norm(u),
        frequency=abs(pair(root)[1]),
        observables=problem.measure(u, root),
        tolerance=float(tol),
        eigenvalues=np.asarray(lam),
        u=np.array(u),
    )
