"""Periodic orbits of u' = F(u; p) by single shooting: Newton, pseudo-arclength
continuation from a Hopf point, Floquet multipliers, and the orbit branch's folds.

Unknowns X = (u0, T, p) (state on the orbit, period, parameter). The shooting residual

    G(u0, T, p) = [ φ(T; u0, p) − u0 ;  f_refᵀ (u0 − u_ref) ] = 0

(φ the flow of F; the second row is the phase condition: u0 lies on the hyperplane
through a reference point u_ref normal to the flow there, f_ref = F(u_ref, p_ref)) has
the Jacobian [[M − I, F(φ_T), φ_p], [f_refᵀ, 0, 0]], where the monodromy matrix
M = ∂φ/∂u0 and φ_p = ∂φ/∂p come from the variational equations

    Φ' = F_u(u(t)) Φ,  Φ(0) = I;     v' = F_u v + F_p,  v(0) = 0,

u(t) is integrated by SciPy's ``solve_ivp`` (BDF by default: the models are stiff)
with the problem's Jacobian; Φ and v by a fourth-order Magnus integrator on the
solver's own steps with u(t) from its dense output (matrix exponentials: exact for the
stiff decaying modes). Integrating them inside ``solve_ivp`` with error control
(``variational="augmented"``, n² + 2n unknowns) is available as a check; it costs an
LU of the n(n+2) system per Jacobian update (≈ 60× the Magnus cost at n = 81).

Pseudo-arclength continuation in (u0, T, p) as in :mod:`.arclength` (weights 1/n on
u0, 1/T_scale² on T, 1/p_scale² on p). The first orbit is found from a Hopf point
(u_H, p_H, ω): predictor u_H + ε a, T = 2π/ω, p = p_H, where a + ib is the critical
eigenvector (phase chosen so that a ⊥ b), with the arclength condition along a made
orthogonal to the steady branch's tangent du_ss/dp (so that Newton cannot slide back
onto the steady state, which solves the shooting equations for every T).

Floquet multipliers are the eigenvalues of M; the trivial one (eigenvector along
F(u0)) is excluded from the stability count. Folds of the orbit branch (t_p changes
sign) are located by Brent's method on t_p(σ) between two branch points, as the folds
of steady branches (:mod:`.bifurcations`).
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import scipy.sparse as sp
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import brentq

from ..errors import ParameterError
from .branch import Branch, SpecialPoint

__all__ = [
    "FlowResult",
    "OrbitSettings",
    "PeriodicOrbit",
    "Shooting",
    "floquet",
    "hopf_start",
    "orbit_branch_dict",
    "orbit_continuation",
    "orbit_fold_by_period",
    "shoot",
    "shoot_at_period",
]


@dataclasses.dataclass
class FlowResult:
    """φ(T; u0, p) with its derivatives (when computed with the variational equations)
    and samples of the trajectory at ``t`` (columns of ``y``)."""

    yT: np.ndarray
    M: np.ndarray | None
    dp: np.ndarray | None
    fT: np.ndarray
    t: np.ndarray
    y: np.ndarray
    nfev: int


@dataclasses.dataclass
class PeriodicOrbit:
    """A converged periodic orbit: a point u0 on it, its period T, the parameter p, the
    Floquet multipliers (descending |μ|), the index of the trivial multiplier, and the
    number of multipliers outside the unit circle (trivial excluded)."""

    u0: np.ndarray
    T: float
    p: float
    multipliers: np.ndarray
    trivial: int
    n_unstable: int
    residual: float
    flow: FlowResult = dataclasses.field(repr=False, default=None)

    @property
    def stable(self) -> bool:
        return self.n_unstable == 0


def floquet(M, f0, tol: float = 1e-6):
    """(multipliers sorted by descending |μ|, index of the trivial one, number unstable).

    The trivial multiplier is the one whose eigenvector is most parallel to the flow
    direction f0 = F(u0); `tol` is the margin for |μ| > 1 (integration error)."""
    lam, V = np.linalg.eig(np.asarray(M, float))
    order = np.argsort(-np.abs(lam))
    lam, V = lam[order], V[:, order]
    fn = np.asarray(f0, float) / max(np.linalg.norm(f0), 1e-300)
    align = np.abs(V.conj().T @ fn) / np.maximum(np.linalg.norm(V, axis=0), 1e-300)
    align = np.where(np.abs(lam - 1.0) < 0.1, align, -1.0)  # trivial μ ≈ 1
    k = int(np.argmax(align)) if align.max() > 0 else int(np.argmin(np.abs(lam - 1.0)))
    others = np.delete(np.abs(lam), k)
    return lam, k, int(np.sum(others > 1.0 + tol))


class Shooting:
    """Flows of a :class:`~.problem.SteadyProblem` with its variational equations.

    Args:
        problem: the SteadyProblem (its residual is the ODE right-hand side)
        method: ``solve_ivp`` method ("BDF", "Radau", "LSODA", "DOP853", ...)
        rtol, atol: integration tolerances of u
        n_samples: trajectory samples returned per flow (for observables along the orbit)
        variational: "magnus" (default: M and ∂φ/∂p by a fourth-order Magnus integrator
            on the solver's steps, :meth:`_magnus`) or "augmented" (the variational
            equations integrated with u by solve_ivp, with error control; n² + 2n
            unknowns, several times slower for n ≈ 100)
        substeps: Magnus steps per solver step
    """

    def __init__(
        self,
        problem,
        *,
        method: str = "BDF",
        rtol: float = 1e-9,
        atol: float = 1e-9,
        n_samples: int = 200,
        variational: str = "magnus",
        substeps: int = 1,
    ):
        if not 0 < rtol < 1 or not atol > 0:
            raise ParameterError(f"need 0 < rtol < 1 and atol > 0 (rtol={rtol!r}, atol={atol!r})")
        if variational not in ("magnus", "augmented"):
            raise ParameterError(f"variational={variational!r} must be 'magnus' or 'augmented'")
        if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
            raise ParameterError(f"substeps={substeps!r} must be an integer >= 1")
        self.variational = variational
        self.substeps = int(substeps)
        self.pb = problem
        self.method = method
        self.rtol, self.atol = float(rtol), float(atol)
        self.n_samples = int(n_samples)
        self.nflows = 0

    def flow(self, u0, T: float, p: float, *, variational: bool = True) -> FlowResult:
        """φ(T; u0, p); with `variational` also M = ∂φ/∂u0 and ∂φ/∂p (see the class doc)."""
        pb = self.pb
        u0 = np.asarray(u0, float)
        if not T > 0:
            raise ParameterError(f"period T={T!r} must be > 0")
        if variational and self.variational == "augmented":
            return self._flow_augmented(u0, T, p)
        implicit = self.method in ("BDF", "Radau", "LSODA")
        # samples on [0, T] (the last one is the end point, dropped from orbit statistics)
        t_eval = np.linspace(0.0, T, self.n_samples + 1)
        kw = dict(jac=lambda t, y: pb.J(y, p)) if implicit else {}
        with np.errstate(over="ignore", invalid="ignore"):
            sol = solve_ivp(
                lambda t, y: pb.F(y, p),
                (0.0, float(T)),
                u0,
                method=self.method,
                rtol=self.rtol,
                atol=self.atol,
                dense_output=variational,
                **kw,
            )
        self.nflows += 1
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            raise FloatingPointError(f"integration failed at p={p:.8g}, T={T:.6g}: {sol.message}")
        yT = sol.y[:, -1]
        M = dp = None
        if variational:
            M, dp = self._magnus(sol, p)
        Y = (
            sol.sol(t_eval)
            if variational
            else np.array([np.interp(t_eval, sol.t, row) for row in sol.y])
        )
        Y[:, 0], Y[:, -1] = u0, yT
        return FlowResult(yT=yT, M=M, dp=dp, fT=pb.F(yT, p), t=t_eval, y=Y, nfev=int(sol.nfev))

    def _magnus(self, sol, p):
        """Fourth-order Magnus integrator of the augmented variational equation
        Ψ' = A(t) Ψ, A = [[F_u, F_p], [0, 0]], on the integrator's own steps (each split in
        `substeps`), with u(t) from its dense output: Ψ ← expm(Ω) Ψ,
        Ω = h/2 (A₁ + A₂) + (√3/12) h² [A₂, A₁] at the two Gauss points. expm is exact for
        the decaying stiff modes (L-stable), so the monodromy keeps their multipliers ≈ 0."""
        pb = self.pb
        n = pb.n
        c1, c2 = 0.5 - math.sqrt(3) / 6, 0.5 + math.sqrt(3) / 6
        Psi = np.eye(n + 1)
        A1 = np.zeros((n + 1, n + 1))
        A2 = np.zeros((n + 1, n + 1))
        ts = sol.t
        if self.substeps > 1:
            ts = np.concatenate(
                [
                    np.linspace(a, b, self.substeps, endpoint=False)
                    for a, b in itertools.pairwise(ts)
                ]
                + [ts[-1:]]
            )
        for a, b in itertools.pairwise(ts):
            h = b - a
            if h <= 0:
                continue
            for A, c in ((A1, c1), (A2, c2)):
                y = sol.sol(a + c * h)
                J = pb.J(y, p)
                A[:n, :n] = J.toarray() if sp.issparse(J) else J
                A[:n, n] = pb.Fp(y, p)
            Om = 0.5 * h * (A1 + A2) + (math.sqrt(3) / 12) * h * h * (A2 @ A1 - A1 @ A2)
            Psi = expm(Om) @ Psi
        return Psi[:n, :n].copy(), Psi[:n, n].copy()

    def _flow_augmented(self, u0, T, p) -> FlowResult:
        """The variational equations integrated with u by solve_ivp (n² + 2n unknowns,
        block-diagonal sparse Jacobian): error control on Φ too; slower."""
        pb = self.pb
        n = pb.n
        nb = n + 2  # blocks: u, the n columns of Φ, v
        implicit = self.method in ("BDF", "Radau", "LSODA")
        t_eval = np.linspace(0.0, T, self.n_samples + 1)
        # the analytic Jacobian as given (dense or sparse): no CSC conversion per call
        Jfun = pb.jacobian if pb.jacobian is not None else pb.J

        def rhs(t, Z):
            y = Z[:n]
            J = Jfun(y, p)
            P = Z[n:].reshape(n + 1, n).T  # columns of Φ, then v
            D = np.asarray(J @ P)
            D[:, n] += pb.Fp(y, p)
            return np.concatenate([pb.F(y, p), D.T.ravel()])

        def jac(t, Z):
            return sp.kron(sp.identity(nb, format="csc"), pb.J(Z[:n], p), format="csc")

        P0 = np.zeros((n + 1, n))
        P0[:n] = np.eye(n)
        Z0 = np.concatenate([u0, P0.ravel()])
        kw = dict(jac=jac) if implicit else {}
        with np.errstate(over="ignore", invalid="ignore"):
            sol = solve_ivp(
                rhs,
                (0.0, float(T)),
                Z0,
                method=self.method,
                rtol=self.rtol,
                atol=self.atol,
                t_eval=t_eval,
                **kw,
            )
        self.nflows += 1
        if sol.status != 0 or not np.all(np.isfinite(sol.y[:, -1])):
            raise FloatingPointError(f"integration failed at p={p:.8g}, T={T:.6g}: {sol.message}")
        ZT = sol.y[:, -1]
        yT = ZT[:n]
        P = ZT[n:].reshape(n + 1, n).T
        return FlowResult(
            yT=yT,
            M=P[:, :n].copy(),
            dp=P[:, n].copy(),
            fT=pb.F(yT, p),
            t=sol.t,
            y=sol.y[:n],
            nfev=int(sol.nfev),
        )


# ====================================================================== continuation
@dataclasses.dataclass
class OrbitSettings:
    """Step control and tolerances of :func:`orbit_continuation`."""

    ds: float = 0.05
    ds_min: float = 1e-5
    ds_max: float = 0.5
    max_steps: int = 60
    p_min: float = -math.inf
    p_max: float = math.inf
    T_max: float = math.inf
    amplitude: float = 1e-2  # weighted RMS of the first orbit's displacement from u_H
    T_scale: float = 0.0  # 0: the Hopf period
    newton_tol: float = 1e-8  # max |G|
    newton_maxiter: int = 15
    max_angle: float = 0.4
    max_correction: float = 0.4
    locate_xtol: float = 1e-9
    stop_after_folds: int = 0  # stop after this many orbit folds (0: never)
    steps_after_fold: int = 2  # with stop_after_folds: steps past the last fold
    floquet_tol: float = 1e-6
    keep_orbits: bool = True


class _OrbitStepper:
    def __init__(self, shooting: Shooting, s: OrbitSettings, T_scale: float):
        self.sh = shooting
        self.pb = shooting.pb
        self.s = s
        n = self.pb.n
        self.w = np.concatenate(
            [np.full(n, 1.0 / n), [1.0 / T_scale**2, 1.0 / self.pb.param_scale**2]]
        )

    def dot(self, a, b) -> float:
        return float(np.sum(self.w * a * b))

    def system(self, X, ref, *, variational: bool = True):
        """(G, G_X, flow) at X = (u0, T, p) with the phase reference ref = (u_ref, f_ref);
        G_X is None without `variational`."""
        n = self.pb.n
        u0, T, p = X[:n], X[n], X[n + 1]
        fl = self.sh.flow(u0, T, p, variational=variational)
        u_ref, f_ref = ref
        G = np.concatenate([fl.yT - u0, [f_ref @ (u0 - u_ref)]])
        if not variational:
            return G, None, fl
        GX = np.zeros((n + 1, n + 2))
        GX[:n, :n] = fl.M - np.eye(n)
        GX[:n, n] = fl.fT
        GX[:n, n + 1] = fl.dp
        GX[n, :n] = f_ref
        return G, GX, fl

    def tangent(self, GX, t_prev, f_phase=None):
        """Unit null vector of G_X oriented like t_prev. `f_phase` replaces the phase row
        (the tangent for the next step, whose phase condition passes through this point)."""
        if f_phase is not None:
            GX = GX.copy()
            GX[self.pb.n, : self.pb.n] = f_phase
        A = np.vstack([GX, self.w * t_prev])
        rhs = np.zeros(A.shape[0])
        rhs[-1] = 1.0
        t = np.linalg.solve(A, rhs)
        return t / math.sqrt(self.dot(t, t))

    def correct(self, X0, t0, ds, ref, GX0=None):
        """Newton on [G; arclength] from the predictor X0 + ds·t0. With `GX0` (the
        Jacobian at a nearby point) a chord iteration: plain flows, the Jacobian kept
        (its phase row replaced by ref's), refreshed by a variational flow if the
        residual stops shrinking. The converged point gets its own variational flow.
        Returns (X, G_X, flow, converged, iterations)."""
        X = X0 + ds * t0
        s = self.s
        n = self.pb.n
        A = None
        if GX0 is not None:
            GX0 = GX0.copy()
            GX0[n, :n] = ref[1]
            A = np.vstack([GX0, self.w * t0])
        r_prev = math.inf
        for k in range(1, s.newton_maxiter + 1):
            if not X[-2] > 0 or (math.isfinite(s.T_max) and X[-2] > 4 * s.T_max):
                return X, None, None, False, k
            try:
                G, GX, fl = self.system(X, ref, variational=A is None)
                r = float(np.max(np.abs(G)))
                if r <= s.newton_tol:
                    if GX is None:
                        G, GX, fl = self.system(X, ref)
                    return X, GX, fl, True, k
                if GX is None and r > 0.2 * r_prev:  # chord too slow: refresh
                    G, GX, fl = self.system(X, ref)
                if GX is not None:
                    A = np.vstack([GX, self.w * t0])
            except (FloatingPointError, ParameterError, np.linalg.LinAlgError):
                return X, None, None, False, k
            r_prev = r
            N = self.dot(t0, X - X0) - ds
            try:
                dX = np.linalg.solve(A, -np.concatenate([G, [N]]))
            except np.linalg.LinAlgError:
                return X, None, None, False, k
            X = X + dX
        return X, None, None, False, s.newton_maxiter


def hopf_start(problem, hopf, *, u=None, p=None, omega=None):
    """(u_H, p_H, ω, a, b) at a Hopf point: `hopf` is a SpecialPoint (kind "hopf") or None
    with u, p, omega given. a + ib is the eigenvector of F_u for iω with the phase that
    makes a ⊥ b and |a| ≥ |b| (dense eigen-solve near iω)."""
    if hopf is not None:
        u, p, omega = hopf.u, hopf.param, hopf.frequency
    u = np.asarray(u, float)
    J = problem.J(u, p)
    A = J.toarray() if sp.issparse(J) else np.asarray(J, float)
    lam, V = np.linalg.eig(A)
    k = int(np.argmin(np.abs(lam - 1j * abs(omega))))
    omega = float(lam[k].imag)
    v = V[:, k]
    # phase φ maximising |Re(e^{iφ} v)|: a ⊥ b there
    aa, bb, ab = (
        float(np.dot(v.real, v.real)),
        float(np.dot(v.imag, v.imag)),
        float(np.dot(v.real, v.imag)),
    )
    phi = 0.5 * math.atan2(-2 * ab, aa - bb)
    v = v * np.exp(1j * phi)
    return u, float(p), omega, v.real.copy(), v.imag.copy()


def orbit_continuation(
    problem,
    hopf=None,
    *,
    u=None,
    p=None,
    omega=None,
    direction: int = 0,
    shooting: Shooting | None = None,
    settings: OrbitSettings | None = None,
    start_orbit: PeriodicOrbit | None = None,
    **overrides,
) -> Branch:
    """Continue the periodic orbits born at a Hopf point (or through `start_orbit`).

    `hopf`: a SpecialPoint of kind "hopf" (from a steady continuation), or u/p/omega.
    `direction`: 0 lets the first orbit choose (the orbit branch leaves the Hopf point
    on the side where the orbits exist); ±1 orients the continuation in p after the
    first orbit. Returns a :class:`Branch` with param = p, norm = RMS deviation of the
    orbit from its mean, observables "period" and "<name>_min"/"<name>_max" of the
    problem's observables along the orbit, eigenvalues = Floquet multipliers (trivial
    one removed), n_unstable = multipliers outside the unit circle; folds of the orbit
    branch are special points of kind "orbit-fold". ``branch.info["orbits"]`` holds the
    :class:`PeriodicOrbit` objects when ``keep_orbits``.
    """
    s = dataclasses.replace(settings or OrbitSettings(), **overrides)
    if not 0 < s.ds_min <= abs(s.ds) <= s.ds_max:
        raise ParameterError(f"need 0 < ds_min <= |ds| <= ds_max (ds={s.ds:g})")
    if direction not in (-1, 0, 1):
        raise ParameterError(f"direction={direction!r} must be -1, 0 or +1")
    sh = shooting or Shooting(problem)
    pb = problem
    n = pb.n
    if start_orbit is None:
        uH, pH, om, a, _b = hopf_start(pb, hopf, u=u, p=p, omega=omega)
        if not om > 0:
            raise ParameterError(f"Hopf frequency {om!r} must be > 0")
        TH = 2 * math.pi / om
        T_scale = s.T_scale or TH
        st = _OrbitStepper(sh, s, T_scale)
        # the steady branch's tangent direction du/dp = −F_u⁻¹ F_p, removed from a
        J = pb.J(uH, pH)
        Jd = J.toarray() if sp.issparse(J) else np.asarray(J)
        dudp = -np.linalg.solve(Jd, pb.Fp(uH, pH))
        a_perp = a - (a @ dudp) / max(dudp @ dudp, 1e-300) * dudp
        t0 = np.concatenate([a_perp, [0.0, 0.0]])
        t0 /= math.sqrt(st.dot(t0, t0))
        X0 = np.concatenate([uH, [TH, pH]])
        eps = s.amplitude
        y_pred = uH + eps * t0[:n]
        ref = (y_pred, pb.F(y_pred, pH))
        X, GX, fl, ok, _ = st.correct(X0, t0, eps, ref)
        if not ok:
            raise RuntimeError(
                f"no periodic orbit of amplitude {eps:g} found next to the Hopf "
                f"point {pb.param_name}={pH:.8g} (reduce `amplitude`)"
            )
        tX = st.tangent(GX, t0, pb.F(X[:n], X[-1]))
        if direction and np.sign(tX[-1]) != direction:
            tX = -tX
    else:
        T_scale = s.T_scale or start_orbit.T
        st = _OrbitStepper(sh, s, T_scale)
        X = np.concatenate([start_orbit.u0, [start_orbit.T, start_orbit.p]])
        ref = (start_orbit.u0, pb.F(start_orbit.u0, start_orbit.p))
        _G, GX, fl = st.system(X, ref)
        t_guess = np.zeros(n + 2)
        t_guess[-1] = direction or 1
        tX = st.tangent(GX, t_guess, ref[1])
        if direction and np.sign(tX[-1]) != direction:
            tX = -tX
        pH = start_orbit.p

    def make_orbit(X, fl):
        lam, k, nun = floquet(fl.M, pb.F(X[:n], X[-1]), s.floquet_tol)
        return PeriodicOrbit(
            u0=X[:n].copy(),
            T=float(X[n]),
            p=float(X[-1]),
            multipliers=lam,
            trivial=k,
            n_unstable=nun,
            residual=float(np.max(np.abs(fl.yT - X[:n]))),
            flow=fl,
        )

    orbits = [make_orbit(X, fl)]
    tps = [float(tX[-1])]
    special = []
    ds = abs(s.ds)
    stop = "max_steps"
    cur = (X, tX, ref)
    GX_cur = GX
    since_fold = None
    for _step in range(s.max_steps):
        X0, t0, _ = cur
        ref = (X0[:n].copy(), pb.F(X0[:n], X0[-1]))
        while True:
            Xn, GXn, fln, ok, its = st.correct(X0, t0, ds, ref, GX_cur)
            if ok:
                tn = st.tangent(GXn, t0, pb.F(Xn[:n], Xn[-1]))
                d = Xn - X0 - ds * t0
                dist = math.sqrt(st.dot(d, d))
                if (
                    st.dot(tn, t0) >= math.cos(s.max_angle) and dist <= s.max_correction * ds
                ) or ds <= s.ds_min:
                    break
                ok = False
            ds *= 0.5
            if ds < s.ds_min:
                break
        if not ok:
            stop = f"orbit corrector failed at {pb.param_name}={X0[-1]:.8g} (ds < ds_min)"
            break
        if t0[-1] * tn[-1] < 0:
            special.append(
                _locate_orbit_fold(st, X0, t0, ds, ref, len(orbits) - 1, make_orbit, GX_cur)
            )
            since_fold = 0
        orbits.append(make_orbit(Xn, fln))
        tps.append(float(tn[-1]))
        cur = (Xn, tn, ref)
        GX_cur = GXn
        if its <= 4:
            ds = min(ds * 1.5, s.ds_max)
        elif its >= 8:
            ds = max(ds * 0.6, s.ds_min)
        if not s.p_min <= Xn[-1] <= s.p_max:
            stop = f"{pb.param_name} left [{s.p_min:g}, {s.p_max:g}]"
            break
        if Xn[n] > s.T_max:
            stop = f"period {Xn[n]:.6g} > T_max={s.T_max:g}"
            break
        if since_fold is not None:
            if (
                s.stop_after_folds
                and len(special) >= s.stop_after_folds
                and since_fold >= s.steps_after_fold
            ):
                stop = f"{len(special)} orbit fold(s) found"
                break
            since_fold += 1
    return _orbit_branch(pb, orbits, tps, special, stop, s, pH, sh)


def _orbit_observables(pb, orbit):
    """RMS deviation from the orbit mean and min/max of the observables along it."""
    Y = orbit.flow.y[:, :-1]  # samples on [0, T)
    mean = Y.mean(axis=1, keepdims=True)
    amp = float(np.sqrt(np.mean(np.mean((Y - mean) ** 2, axis=0))))
    obs = {"period": orbit.T}
    for name in pb.observables:
        vals = np.array([pb.observables[name](Y[:, j], orbit.p) for j in range(Y.shape[1])])
        obs[f"{name}_min"] = float(vals.min())
        obs[f"{name}_max"] = float(vals.max())
    return amp, obs


def _orbit_branch(pb, orbits, tps, special, stop, s, pH, sh):
    k = max((len(o.multipliers) for o in orbits), default=1) - 1
    eig = np.full((len(orbits), max(k, 1)), np.nan + 0j)
    amps, obs = [], []
    for i, o in enumerate(orbits):
        lam = np.delete(o.multipliers, o.trivial)
        eig[i, : lam.size] = lam
        a, ob = _orbit_observables(pb, o)
        amps.append(a)
        obs.append(ob)
    names = list(obs[0]) if obs else ["period"]
    info = {
        "description": f"periodic orbits (shooting) of: {pb.description}",
        "n": pb.n,
        "hopf_param": pH,
        "method": sh.method,
        "rtol": sh.rtol,
        "atol": sh.atol,
        "newton_tol": s.newton_tol,
        "flows": sh.nflows,
        "trivial_multiplier_error": [float(abs(o.multipliers[o.trivial] - 1.0)) for o in orbits],
    }
    br = Branch(
        param_name=pb.param_name,
        param=np.array([o.p for o in orbits]),
        norm=np.array(amps),
        observables={k_: np.array([ob[k_] for ob in obs]) for k_ in names},
        eigenvalues=eig,
        n_unstable=np.array([o.n_unstable for o in orbits]),
        tangent_p=np.array(tps),
        special=sorted(special, key=lambda q: q.index),
        states=np.array([np.concatenate([o.u0, [o.T]]) for o in orbits]),
        info=info,
        stop_reason=stop,
    )
    if s.keep_orbits:
        br.info["orbits"] = orbits  # not JSON: removed by orbit_branch_dict
    return br


def _locate_orbit_fold(st, X0, t0, ds, ref, index, make_orbit, GX0=None) -> SpecialPoint:
    """Brent's method on t_p(σ) for σ ∈ [0, ds] from the branch point X0 (see module doc).
    t0 is X0's tangent computed with the phase row of `ref` (through X0), so t_p(0) =
    t0[-1] needs no flow; the orbit at σ = 0 is only computed if the root is there."""
    cache = {0.0: (X0, t0, None)}

    def point(sig):
        if sig not in cache:
            if sig == 0.0:
                _G, GX, fl = st.system(X0, ref)
                X = X0
            else:
                X, GX, fl, ok, _ = st.correct(X0, t0, sig, ref, GX0)
                if not ok:
                    raise RuntimeError(f"orbit corrector failed at σ={sig:g} while locating a fold")
            cache[sig] = (X, st.tangent(GX, t0), fl)
        return cache[sig]

    def tp(sig):
        return point(sig)[1][-1]

    xtol = st.s.locate_xtol
    root = brentq(tp, 0.0, float(ds), xtol=xtol, rtol=4 * np.finfo(float).eps)
    X, tX, fl = point(root)
    if fl is None:  # the root at σ = 0: the orbit's own variational flow
        _G, _GX, fl = st.system(X0, ref)
    orb = make_orbit(X, fl)
    amp, obs = _orbit_observables(st.pb, orb)
    # p(σ) is extremal at the root: its error is ~ curvature × xtol², below the
    # integration error; report the change of p over the final bracket
    tol = abs(tX[-1]) * xtol + xtol**2
    return SpecialPoint(
        kind="orbit-fold",
        param=float(X[-1]),
        index=index,
        norm=amp,
        frequency=2 * math.pi / float(X[-2]),
        observables=obs,
        tolerance=float(tol),
        eigenvalues=np.delete(orb.multipliers, orb.trivial),
        u=np.array(X[:-1]),
    )


def orbit_branch_dict(branch: Branch) -> dict:
    """``branch.to_dict()`` without the in-memory orbit objects; the leading "eigenvalue"
    columns are the largest nontrivial Floquet multipliers."""
    info = dict(branch.info)
    orbits = info.pop("orbits", None)
    b2 = dataclasses.replace(branch, info=info)
    d = b2.to_dict()
    if orbits is not None:
        d["max_abs_multiplier"] = [
            float(np.max(np.abs(np.delete(o.multipliers, o.trivial))))
            if len(o.multipliers) > 1
            else None
            for o in orbits
        ]
    return d


def shoot(
    problem,
    u0,
    T,
    p,
    *,
    shooting: Shooting | None = None,
    tol: float = 1e-8,
    maxiter: int = 12,
    floquet_tol: float = 1e-6,
) -> PeriodicOrbit:
    """Newton for the periodic orbit at fixed p from the guess (u0, T) (phase condition
    through the guess). Raises RuntimeError if it does not converge."""
    sh = shooting or Shooting(problem)
    pb = problem
    n = pb.n
    u = np.array(u0, float)
    T = float(T)
    ref = (u.copy(), pb.F(u, p))
    for _ in range(maxiter):
        fl = sh.flow(u, T, p)
        G = np.concatenate([fl.yT - u, [ref[1] @ (u - ref[0])]])
        if float(np.max(np.abs(G))) <= tol:
            lam, k, nun = floquet(fl.M, pb.F(u, p), floquet_tol)
            return PeriodicOrbit(
                u0=u,
                T=T,
                p=float(p),
                multipliers=lam,
                trivial=k,
                n_unstable=nun,
                residual=float(np.max(np.abs(G[:n]))),
                flow=fl,
            )
        A = np.zeros((n + 1, n + 1))
        A[:n, :n] = fl.M - np.eye(n)
        A[:n, n] = fl.fT
        A[n, :n] = ref[1]
        d = np.linalg.solve(A, -G)
        u = u + d[:n]
        T = T + d[n]
        if not T > 0:
            break
    raise RuntimeError(
        f"shooting did not converge at {pb.param_name}={p:.8g} (|G| = "
        f"{float(np.max(np.abs(G))):.3g})"
    )


def shoot_at_period(
    problem,
    u0,
    T: float,
    p: float,
    *,
    shooting: Shooting | None = None,
    tol: float = 1e-7,
    maxiter: int = 60,
    rdiff: float = 1e-6,
):
    """The periodic orbit of period `T` (fixed) with the parameter as unknown: Newton–Krylov
    (SciPy's ``newton_krylov``, LGMRES, Jacobian–vector products by finite differences of
    plain flows) on X = (u0, p) with G = [φ(T; u0, p) − u0; f_refᵀ(u0 − u_ref)], the phase
    through the guess. No variational equations: each Krylov vector costs one flow, which
    for large n (hundreds of unknowns) is far cheaper than the monodromy matrix. Near an
    orbit fold in p the period is a regular parameter of the branch (T' ≠ 0) while p is
    not. Returns (u0, p, max |G|); raises RuntimeError if Newton–Krylov fails."""
    from scipy.optimize import NoConvergence, newton_krylov

    sh = shooting or Shooting(problem)
    n = problem.n
    u_ref = np.array(u0, float)
    f_ref = problem.F(u_ref, p)
    f_ref = f_ref / max(np.linalg.norm(f_ref), 1e-300)

    def G(X):
        fl = sh.flow(X[:n], T, X[n], variational=False)
        return np.concatenate([fl.yT - X[:n], [f_ref @ (X[:n] - u_ref)]])

    X0 = np.concatenate([u_ref, [float(p)]])
    try:
        X = newton_krylov(
            G, X0, f_tol=tol, maxiter=maxiter, method="lgmres", rdiff=rdiff, verbose=False
        )
    except (NoConvergence, FloatingPointError, ValueError) as exc:
        raise RuntimeError(
            f"shooting at fixed period T={T:.6g} did not converge from "
            f"{problem.param_name}={p:.8g} in {maxiter} Newton-Krylov iterations "
            f"({type(exc).__name__})"
        ) from None
    return X[:n], float(X[n]), float(np.max(np.abs(G(X))))


def orbit_fold_by_period(
    problem,
    u0,
    T0: float,
    p0: float,
    *,
    dT: float,
    shooting: Shooting | None = None,
    tol: float = 1e-7,
) -> SpecialPoint:
    """An orbit fold in p located without the monodromy matrix: the orbits at the fixed
    periods T0 − dT, T0, T0 + dT (:func:`shoot_at_period`, each from the previous one)
    give p(T), extremal at the fold; the parabola through the three points gives its
    vertex T*, the orbit at T* is computed, and the fold is the extremum of the cubic
    through the four orbits. Tolerance: |cubic − parabola extremum| (the fit error)
    plus the final Newton residual. For large systems where the continuation's
    variational flows dominate the cost."""
    sh = shooting or Shooting(problem)
    u, p = np.array(u0, float), float(p0)
    Ts, ps = [], []
    for T in (T0 - dT, T0, T0 + dT):
        u, p, _res = shoot_at_period(problem, u, T, p, shooting=sh, tol=tol)
        Ts.append(T), ps.append(p)
    a, b, c = np.polyfit(np.array(Ts) - T0, ps, 2)
    if not a < 0 and not a > 0:
        raise RuntimeError("p(T) is flat: no fold between the three periods")
    T_star = T0 - b / (2 * a)
    p_par = float(np.polyval([a, b, c], T_star - T0))
    u, p_at, res = shoot_at_period(problem, u, T_star, p, shooting=sh, tol=tol)
    # the cubic through the four orbits: its extremum near T* is the fold; its change
    # from the parabola's vertex is the fit error
    Ts4, ps4 = np.array([*Ts, T_star]) - T0, np.array([*ps, p_at])
    cub = np.polyfit(Ts4, ps4, 3)
    crit = np.roots(np.polyder(cub))
    crit = crit[np.isreal(crit)].real
    if crit.size:
        tc = float(crit[np.argmin(np.abs(crit - (T_star - T0)))])
        p_star, T_fold = float(np.polyval(cub, tc)), T0 + tc
    else:
        p_star, T_fold = p_par, T_star
    tol_fit = abs(p_star - p_par)
    return SpecialPoint(
        kind="orbit-fold",
        param=p_star,
        index=-1,
        frequency=2 * math.pi / float(T_fold),
        observables={
            "param_parabola": p_par,
            "param_at_vertex_period": p_at,
            "periods": [*Ts, T_star],
            "params": [*ps, p_at],
        },
        tolerance=float(tol_fit + res),
        u=np.concatenate([u, [T_star]]),
    )
