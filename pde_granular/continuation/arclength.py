"""Pseudo-arclength continuation of F(u; p) = 0 in one parameter, through folds.

Keller's method: from a point x0 = (u0, p0) with unit tangent t0 = (t_u, t_p), the next
point solves

    F(u, p) = 0,     N(u, p) = w_u t_u·(u − u0) + w_p t_p (p − p0) − Δs = 0,

by Newton on the bordered Jacobian [[F_u, F_p], [w_u t_uᵀ, w_p t_p]], which stays
regular at a fold (where F_u is singular). The weights of the inner product are
w_u = θ/n and w_p = (1 − θ)/p_scale², so Δs measures an RMS change of the state and
a change of p in units of its scale. The tangent at a new point solves
[[F_u, F_p], [w_u t_{u,0}ᵀ, w_p t_{p,0}]] t = (0, 1) (normalised): its orientation
follows the previous one, so the branch is traversed without turning back at folds,
where t_p changes sign.

At each point the leading eigenvalues of F_u (:mod:`.stability`) give the stability;
sign changes of t_p (folds) and of the number of unstable complex eigenvalues (Hopf
points) between consecutive points are located (:mod:`.bifurcations`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from .branch import Branch
from .newton import newton, solve_sparse
from .stability import leading_eigenvalues

__all__ = ["ArclengthStepper", "ContinuationSettings", "continuation"]


@dataclasses.dataclass
class ContinuationSettings:
    """Step control, tolerances and what to compute along the branch."""

    ds: float = 0.05
    ds_min: float = 1e-7
    ds_max: float = 0.5
    max_steps: int = 400
    p_min: float = -math.inf
    p_max: float = math.inf
    theta: float = 0.5
    newton_tol: float = 1e-10
    newton_maxiter: int = 12
    n_eig: int = 10
    sigma: object = 0.0
    eig_method: str = "auto"
    detect_folds: bool = True
    detect_hopf: bool = True
    locate_xtol: float = 1e-11
    im_tol: float = 1e-7
    keep_states: bool = True
    max_angle: float = 0.3  # largest turn of the tangent per step (radians)
    max_correction: float = 0.3  # largest corrector distance per step, in units of ds
    stop: object = None  # optional callable (u, p) -> str | None
    stop_after_special: int = 0  # stop once this many special points are found (0: never)

    def validate(self):
        if not 0 < self.ds_min <= abs(self.ds) <= self.ds_max:
            raise ParameterError(
                f"need 0 < ds_min={self.ds_min:g} <= |ds|={self.ds:g} <= ds_max={self.ds_max:g}"
            )
        if not 0 < self.theta < 1:
            raise ParameterError(f"theta={self.theta:g} must be in (0, 1)")
        if self.max_steps < 1:
            raise ParameterError(f"max_steps={self.max_steps} must be >= 1")


class ArclengthStepper:
    """Predictor–corrector steps and tangents for one problem (see module doc)."""

    def __init__(self, problem, settings: ContinuationSettings):
        self.pb = problem
        self.s = settings
        self.wu = settings.theta / problem.n
        self.wp = (1.0 - settings.theta) / problem.param_scale**2

    def dot(self, a, alpha, b, beta) -> float:
        return self.wu * float(np.dot(a, b)) + self.wp * alpha * beta

    def _bordered_full(self, J, Fp, tu, tp):
        """[[J, F_p], [w_u t_uᵀ, w_p t_p]] as CSC (built from COO triplets)."""
        n = self.pb.n
        Jc = sp.coo_matrix(J)
        idx = np.arange(n)
        rows = np.concatenate([Jc.row, idx, np.full(n + 1, n)])
        cols = np.concatenate([Jc.col, np.full(n, n), np.arange(n + 1)])
        vals = np.concatenate([Jc.data, Fp, self.wu * tu, [self.wp * tp]])
        return sp.csc_matrix((vals, (rows, cols)), shape=(n + 1, n + 1))

    def tangent(self, u, p, tu0, tp0, J=None):
        """Unit tangent at (u, p), oriented like (tu0, tp0)."""
        J = self.pb.J(u, p) if J is None else J
        Fp = self.pb.Fp(u, p)
        rhs = np.zeros(self.pb.n + 1)
        rhs[-1] = 1.0
        x = solve_sparse(self._bordered_full(J, Fp, tu0, tp0), rhs)
        tu, tp = x[:-1], x[-1]
        nrm = math.sqrt(self.dot(tu, tp, tu, tp))
        return tu / nrm, tp / nrm

    def correct(self, u0, p0, tu, tp, ds):
        """Corrector from the predictor (u0 + ds t_u, p0 + ds t_p); returns
        (u, p, converged, iterations)."""
        u = u0 + ds * tu
        p = p0 + ds * tp
        tol = self.s.newton_tol
        for k in range(1, self.s.newton_maxiter + 1):
            F = self.pb.F(u, p)
            N = self.dot(tu, tp, u - u0, p - p0) - ds
            if not np.all(np.isfinite(F)):
                return u, p, False, k
            J = self.pb.J(u, p)
            Fp = self.pb.Fp(u, p)
            try:
                d = solve_sparse(self._bordered_full(J, Fp, tu, tp), -np.concatenate([F, [N]]))
            except (RuntimeError, np.linalg.LinAlgError):
                return u, p, False, k
            u = u + d[:-1]
            p = p + d[-1]
            small = float(np.max(np.abs(d[:-1]))) <= 1e-12 * (1 + float(np.max(np.abs(u)))) and abs(
                d[-1]
            ) <= 1e-12 * (abs(p) + self.pb.param_scale)
            if small or float(np.max(np.abs(F))) <= tol * 1e-2:
                F = self.pb.F(u, p)
                if float(np.max(np.abs(F))) <= tol:
                    return u, p, True, k
        F = self.pb.F(u, p)
        return u, p, bool(float(np.max(np.abs(F))) <= tol), self.s.newton_maxiter

    def eigen(self, u, p, J=None):
        J = self.pb.J(u, p) if J is None else J
        return leading_eigenvalues(J, self.s.n_eig, sigma=self.s.sigma, method=self.s.eig_method)


def _pad(lam, k):
    out = np.full(k, np.nan + 0j)
    out[: min(k, len(lam))] = lam[:k]
    return out


def continuation(
    problem,
    u0,
    p0: float,
    *,
    direction: int = +1,
    settings: ContinuationSettings | None = None,
    **overrides,
) -> Branch:
    """Continue the solution through (u0, p0) of ``problem`` in its parameter.

    `u0` is first corrected by Newton at fixed p0. `direction` (+1/−1) is the initial
    sign of dp. Keyword overrides set fields of :class:`ContinuationSettings`.
    Returns a :class:`~pde_granular.continuation.branch.Branch` with the located folds
    and Hopf points in ``special``.
    """
    from .bifurcations import complex_unstable, locate_between

    s = dataclasses.replace(settings or ContinuationSettings(), **overrides)
    s.validate()
    if direction not in (1, -1):
        raise ParameterError(f"direction={direction!r} must be +1 or -1")
    st = ArclengthStepper(problem, s)
    res = newton(problem, u0, p0, tol=s.newton_tol)
    if not res.converged:
        raise ParameterError(
            f"the starting guess at {problem.param_name}={p0:g} did not converge "
            f"(Newton residual {res.residual_norm:.3g}: {res.message})"
        )
    u, p = res.u, float(p0)
    tu, tp = st.tangent(u, p, np.zeros(problem.n), float(direction) * problem.param_scale)
    J = problem.J(u, p)
    lam = st.eigen(u, p, J)
    rec = dict(
        param=[p],
        norm=[problem.measure_norm(u)],
        obs=[problem.measure(u, p)],
        eig=[_pad(lam, s.n_eig)],
        nun=[int(np.sum(lam.real > 0))],
        tp=[tp],
        states=[u.copy()],
    )
    special = []
    ds = abs(s.ds)
    stop = "max_steps"
    prev = (u, p, tu, tp, lam)
    for _step in range(s.max_steps):
        u0_, p0_, tu0, tp0, lam0 = prev
        while True:
            un, pn, ok, its = st.correct(u0_, p0_, tu0, tp0, ds)
            if ok:
                # reject steps that turn the tangent by more than max_angle or whose
                # corrector moved far from the predictor (a jump to another branch)
                dist = math.sqrt(
                    st.dot(
                        un - u0_ - ds * tu0,
                        pn - p0_ - ds * tp0,
                        un - u0_ - ds * tu0,
                        pn - p0_ - ds * tp0,
                    )
                )
                Jn = problem.J(un, pn)
                tun, tpn = st.tangent(un, pn, tu0, tp0, Jn)
                cosang = st.dot(tun, tpn, tu0, tp0)
                if (
                    cosang >= math.cos(s.max_angle) and dist <= s.max_correction * ds
                ) or ds <= s.ds_min:
                    break
                ok = False
            ds *= 0.5
            if ds < s.ds_min:
                break
        if not ok:
            stop = f"corrector failed at {problem.param_name}={p0_:.6g} (ds < ds_min)"
            break
        lamn = st.eigen(un, pn, Jn)
        # detection between prev and the new point
        if s.detect_folds and tp0 * tpn < 0:
            special.append(locate_between(st, "fold", prev, ds, len(rec["param"]) - 1))
        if s.detect_hopf and complex_unstable(lam0, s.im_tol) != complex_unstable(lamn, s.im_tol):
            special.append(locate_between(st, "hopf", prev, ds, len(rec["param"]) - 1))
        rec["param"].append(pn)
        rec["norm"].append(problem.measure_norm(un))
        rec["obs"].append(problem.measure(un, pn))
        rec["eig"].append(_pad(lamn, s.n_eig))
        rec["nun"].append(int(np.sum(lamn.real > 0)))
        rec["tp"].append(tpn)
        rec["states"].append(un.copy())
        prev = (un, pn, tun, tpn, lamn)
        if its <= 3:
            ds = min(ds * 1.5, s.ds_max)
        elif its >= 6:
            ds = max(ds * 0.6, s.ds_min)
        if not s.p_min <= pn <= s.p_max:
            stop = f"{problem.param_name} left [{s.p_min:g}, {s.p_max:g}]"
            break
        if s.stop_after_special and len(special) >= s.stop_after_special:
            stop = f"{len(special)} special point(s) found"
            break
        if s.stop is not None:
            msg = s.stop(un, pn)
            if msg:
                stop = str(msg)
                break
    obs = {k: np.array([o[k] for o in rec["obs"]]) for k in problem.observables}
    return Branch(
        param_name=problem.param_name,
        param=np.array(rec["param"]),
        norm=np.array(rec["norm"]),
        observables=obs,
        eigenvalues=np.array(rec["eig"]),
        n_unstable=np.array(rec["nun"]),
        tangent_p=np.array(rec["tp"]),
        special=sorted(special, key=lambda sp_: sp_.index),
        states=np.array(rec["states"]) if s.keep_states else None,
        info={
            "description": problem.description,
            "n": problem.n,
            "theta": s.theta,
            "newton_tol": s.newton_tol,
        },
        stop_reason=stop,
    )
