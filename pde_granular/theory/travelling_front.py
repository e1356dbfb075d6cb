"""The uphill travelling front of the A–h model and its existence limit (SciPy BVP).

Sec. III D and App. B–C of Aranson & Tsimring (2002): above the triangular/uphill line
the rear edge of an avalanche climbs as a travelling front into the static layer h0,
leaving a flowing layer (A∞, h∞) behind it. In the co-moving coordinate ξ = x + Vt (the
front moves uphill, to −x, at V > 0) Eq. (conser) integrates to V(h − h0) = −α h³ A
(Eq. front2), so h = h(A) and h' = h_A A' with h_A = −(α/V) h³ / (1 + 3(α/V) h² A), and
Eq. (A1) (ᾱ = 0) becomes the ODE

    A'' = V A' − λ(h, δ) A − c(δ) A² + ¾ A³,    δ = δ0 − β h_A A'    (Eq. beta).

Boundary conditions: A(0) = a_L, A'(0) = μ a_L (the decaying solution ahead of the front,
μ² − Vμ + λ(h0, δ0) = 0) and A(X) = A∞, the fluidized root λ(h∞, δ0) + cA − ¾A² = 0
at h∞ = h(A∞). Two of V, δ0, h0 are given, the third is the BVP's unknown. Along the
branch of fronts parametrised by V, h0(V) (at fixed δ0) has a minimum: no front exists
in a thinner layer. That minimum is the *existence limit of the uphill front* — the
"moving-front existence limit" of the finite-α transition line (Fig. stab dot-dashed,
Fig. 8) — with the cutoff speed V0 (the velocity gap, Fig. 9) at the fold. As α → 0 it
tends to the single-mode line Eq. (cond0)/(hd), as √α where App. C's d2 > 0.

It is the sharp, time-stepper-independent check of the 1D simulations
(notes/transition-line-fig8.md, tests/test_travelling_front.py): runs started from a front
(`transition-line --set trigger=front`) climb down to this limit to their O(dx) upwind
error at δ ≥ 0.8 (Fig. 8's α, β); at δ ≲ 0.7 the fronts just above the fold are
unstable and the stable ones need a layer up to 1.4 % thicker; a localized bump, as in
the paper, needs a thicker layer still (a nucleation threshold above it); runs of finite
length also count slow passages just below the fold (its saddle-node "ghost") as
uphill. At β = 3.15 and δ ≲ 0.64 the limit lies below Eq. (int6) (docs/paper-notes.md
item 14).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba
import numpy as np
from scipy import integrate, optimize

from ..closures import growth_rate, quadratic_coefficient
from ..errors import ParameterError, check_positive, check_range
from .chute import uphill_front_amplitude

__all__ = [
    "UphillFront",
    "NoFrontFound",
    "alpha0_front_speed",
    "uphill_front",
    "uphill_front_branch",
    "uphill_front_existence_limit",
    "uphill_front_existence_line",
]


class NoFrontFound(ParameterError):
    """No uphill front at the seed layer(s) of :func:`uphill_front_existence_limit`."""


@numba.vectorize(cache=True)  # lazy: compiled (or loaded from the cache) at first use
def _h_behind(A, h0, q):
    h = h0
    for _ in range(60):  # converges in <= 10 steps
        step = (h - h0 + q * h * h * h * A) / (1.0 + 3.0 * q * h * h * A)
        h = h - step
        if abs(step) <= 1e-15 * abs(h):
            break
    return h


def h_behind(A, h0, q):
    """h(A) from the flux balance h − h0 + q h³ A = 0 (Eq. front2, q = α/V): Newton from
    h0, element by element, to a step of 1e-15 h (the left side is increasing and convex
    in h for A >= 0: one root, monotone convergence). Compiled: in NumPy it was 60 % of
    the time of a BVP solve."""
    return _h_behind(np.asarray(A, float), float(h0), float(q))


def far_field(delta0, h0, q):
    """(A∞, h∞, exists) behind the front: the stable fluidized root of
    F(A) = λ(h(A), δ0) + c(δ0) A − ¾A² = 0 with h(A) from Eq. (front2) (the largest root,
    where F changes sign from + to −). If there is none (the flowing layer left behind
    would be too thin to flow) `exists` is False and A∞ is the maximum point of F — a
    value that keeps the BVP's boundary condition smooth; such solutions are rejected."""
    c = float(quadratic_coefficient(delta0))
    A = np.linspace(1e-6, 2.0 * c + 2.0, 600)

    def F(a):
        h = h_behind(a, h0, q)
        return growth_rate(h, delta0) + c * a - 0.75 * a * a

    f = F(A)
    down = np.nonzero((f[:-1] > 0) & (f[1:] <= 0))[0]
    if down.size == 0:
        a = float(A[int(np.argmax(f))])
        return a, float(h_behind(a, h0, q)), False
    k = int(down[-1])
    a = optimize.brentq(lambda x: float(F(np.array(x))), A[k], A[k + 1], xtol=1e-14)
    return a, float(h_behind(a, h0, q)), True


def front_problem(alpha, beta, a_left, *, V=None, delta0=None, h0=None):
    """rhs and bc of the travelling-front BVP (module doc) for scipy's solve_bvp, and
    split(p) → (V, δ0, h0). Exactly one of `V`, `delta0`, `h0` is None: that one is the
    BVP's unknown parameter p[0]."""
    given = {"V": V, "delta0": delta0, "h0": h0}
    unknown = [k for k, v in given.items() if v is None]
    if len(unknown) != 1:
        raise ParameterError("give exactly two of V, delta0, h0 (the third is the unknown)")
    unknown = unknown[0]

    def split(p):  # (V, δ0, h0) of the parameter vector
        g = dict(given, **{unknown: float(p[0])})
        return g["V"], g["delta0"], g["h0"]

    def rhs(x, y, p):
        v, d0, h_up = split(p)
        q = alpha / v
        A, Ap = y
        h = h_behind(A, h_up, q)
        d = d0 + beta * q * h**3 / (1.0 + 3.0 * q * h**2 * A) * Ap  # δ0 − β h_A A'
        lam = growth_rate(h, d)  # Eq. (lambda0)
        c = quadratic_coefficient(d)  # 8(2−δ)/(3π), Eq. (A1)
        return np.vstack([Ap, v * Ap - lam * A - c * A * A + 0.75 * A**3])

    memo = {}  # the far field of the last parameter values: solve_bvp's finite-difference
    # Jacobian of bc perturbs ya and yb at fixed p, and each far_field is a root search

    def a_inf(p):
        v, d0, h_up = split(p)
        key = (v, d0, h_up)
        if key not in memo:
            if len(memo) > 8:
                memo.clear()
            memo[key] = far_field(d0, h_up, alpha / v)[0]
        return memo[key]

    def bc(ya, yb, p):
        v, d0, h_up = split(p)
        lam0 = float(growth_rate(h_up, d0))
        mu = 0.5 * (v + math.sqrt(max(v * v - 4.0 * lam0, 1e-14)))
        return np.array([ya[0] - a_left, ya[1] - mu * a_left, yb[0] - a_inf(p)])

    return rhs, bc, split


def _solve_bvp(*args, **kw):
    """scipy.integrate.solve_bvp without the floating-point warnings of its rejected trial
    steps (overflow in a trial far from the branch); failure is reported by `success`."""
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return integrate.solve_bvp(*args, **kw)


def alpha0_front_speed(delta0: float, h0: float) -> float:
    """Exact α = 0 speed of the uphill front at h = h0 (the Nagumo front of the cubic with
    roots 0 < A2 < A3): c0 = √(3/8)(A3 − 2A2), A2 + A3 = 32(2−δ)/(9π) (NaN if no A3)."""
    try:
        A3 = uphill_front_amplitude(delta0, h0)
    except ParameterError:
        return math.nan
    A2 = 4.0 / 3.0 * float(quadratic_coefficient(delta0)) - A3
    return math.sqrt(3.0 / 8.0) * (A3 - 2.0 * A2)


@dataclass
class UphillFront:
    """One travelling front: speed V, the pair (delta0, h0), the far field (A∞, h∞) behind
    it, and the profile (xi, A, h) on the BVP's mesh; `sol` is SciPy's result."""

    V: float
    delta0: float
    h0: float
    A_inf: float
    h_inf: float
    xi: np.ndarray = field(repr=False)
    A: np.ndarray = field(repr=False)
    h: np.ndarray = field(repr=False)
    sol: object = field(repr=False, default=None)


def _result(sol, alpha, split):
    """The UphillFront of a converged BVP, or None if its far field has no fluidized
    state (then it is no front into a flowing layer: see :func:`far_field`)."""
    V, d0, hu = split(sol.p)
    if V <= 0 or hu <= 0:
        return None
    q = alpha / V
    A_inf, h_inf, exists = far_field(d0, hu, q)
    if not exists:
        return None
    return UphillFront(
        V=V,
        delta0=d0,
        h0=hu,
        A_inf=A_inf,
        h_inf=h_inf,
        xi=sol.x,
        A=sol.y[0],
        h=h_behind(np.maximum(sol.y[0], 0.0), hu, q),
        sol=sol,
    )


def uphill_front(alpha, beta, delta0, h0, *, X=150.0, n=1500, a_left=1e-5, tol=1e-6):
    """The travelling uphill front into the static layer h0 at δ0: its speed V and profile
    (an :class:`UphillFront`), by continuation in α from the exact α = 0 front (the tanh
    Nagumo front of speed c0, :func:`alpha0_front_speed`). None if the continuation does
    not reach `alpha` (e.g. no front: the layer is below the existence limit)."""
    check_positive("alpha", alpha)
    check_positive("beta", beta, allow_zero=True)
    check_range("delta0", delta0, 0.5, 2.0, low_inclusive=False, high_inclusive=False)
    check_positive("h0", h0)
    _check_mesh(X, n, a_left, tol)
    c0 = alpha0_front_speed(delta0, h0)
    if not c0 > 0:
        return None
    A3 = uphill_front_amplitude(delta0, h0)
    k = math.sqrt(3.0 / 8.0) * A3 / 2.0
    x = np.linspace(0.0, float(X), int(n))
    x0 = math.log(A3 / a_left) / (2 * k)  # A(0) ≈ a_left
    y = np.vstack([A3 / 2 * (1 + np.tanh(k * (x - x0))), A3 / 2 * k / np.cosh(k * (x - x0)) ** 2])
    p, s = [c0], None
    for a_k in alpha * np.geomspace(1e-3, 1.0, 16):
        rhs, bc, split = front_problem(a_k, beta, a_left, delta0=delta0, h0=h0)
        s = _solve_bvp(rhs, bc, x, y, p=p, tol=tol, max_nodes=50000)
        if not s.success or s.p[0] <= 0:
            return None
        y, p = s.sol(x), s.p
    return _result(s, alpha, split)


def _check_mesh(X, n, a_left, tol):
    """The BVP's domain length X, initial mesh points n, A(0) = a_left and tolerance."""
    check_range("X", X, 20.0, 1e5, why="the domain must hold the front and its far field")
    check_range("n", n, 100, 1e7)
    check_range("a_left", a_left, 1e-12, 1e-2, why="A(0) must be in the linear tail")
    check_range("tol", tol, 1e-12, 1e-3)


def _check(alpha, beta, delta0, h0):
    check_positive("alpha", alpha)
    check_positive("beta", beta, allow_zero=True)
    if (delta0 is None) == (h0 is None):
        raise ParameterError("give exactly one of delta0, h0 (the other is the unknown)")
    if delta0 is not None:
        check_range(
            "delta0",
            delta0,
            0.5,
            2.0,
            low_inclusive=False,
            high_inclusive=False,
            why="uphill fronts need a fluidized state (δ > ½, Eq. int6) and c(δ) > 0",
        )
    if h0 is not None:
        check_positive("h0", h0)


def uphill_front_branch(
    alpha, beta, speeds, start, *, delta0=None, h0=None, X=150.0, n=1500, a_left=1e-5, tol=1e-6
):
    """Fronts at each speed in `speeds` (in order, each continuing the previous one, the
    first continuing `start`, an :class:`UphillFront`): a list of :class:`UphillFront`,
    None where the BVP fails or its far field has no fluidized state. Give `delta0` (h0
    is the unknown) or `h0` (δ0 is)."""
    _check(alpha, beta, delta0, h0)
    _check_mesh(X, n, a_left, tol)
    x = np.linspace(0.0, float(X), int(n))
    unknown = "h0" if delta0 is not None else "delta0"
    out, sol = [], start.sol
    p = [getattr(start, unknown)]
    for V in speeds:
        V = check_positive("speeds", V)
        rhs, bc, split = front_problem(alpha, beta, a_left, V=V, delta0=delta0, h0=h0)
        s = _solve_bvp(rhs, bc, x, sol.sol(np.minimum(x, sol.x[-1])), p=p, tol=tol, max_nodes=50000)
        f = _result(s, alpha, split) if s.success else None
        if f is not None:
            sol, p = s, s.p
        out.append(f)
    return out


def uphill_front_existence_limit(
    alpha,
    beta,
    *,
    delta0=None,
    h0=None,
    seed=None,
    start=None,
    step=0.04,
    X=150.0,
    n=1500,
    a_left=1e-5,
    tol=1e-6,
):
    """The fold of the branch of uphill fronts: the thinnest layer h0 (at fixed `delta0`)
    or the smallest δ0 (at fixed `h0`) in which a front travels, and its speed V0 there.

    The branch starts from the front (:func:`uphill_front`) in a layer well inside the
    uphill region: `seed` = h0 (default: the first of 3, 2.2, 1.7, 1.3× the α → 0 lower
    bound, Eq. int6, capped at 0.98 h_c, where a front is found: from the thickest, since
    an α-continuation that finds no front costs up to 10× one that does) or δ0 (default
    δ*(h0) + 0.1, 0.2, 0.4, Eq. cond0). It is followed in V (along V it is single-valued:
    the fold is in h0 or δ0, not in V) down in geometric steps V → V(1 − `step`) (default
    0.04, halved where the continuation fails) until the unknown has passed its minimum
    by 2 steps — or, if the first front is on the slow side of the fold (a `start` can
    be), up in steps V → V/(1 − `step`); the minimum is then located by parabolas through
    5 points on grids refined twice (×1/5).

    Returns a dict: value (h0 or δ0 at the fold), V0, value_error (the change of the last
    refinement ⊕ the change on a 2× longer BVP domain with 2× the points), V0_error (the
    same for V0), unknown,
    branch (V, value) of the coarse scan, fronts (its :class:`UphillFront`).
    `start` (an :class:`UphillFront`, e.g. the fold of a nearby δ0 or h0) replaces the
    seed: the first front is then the one at start's speed, continued from its profile.
    Raises ParameterError if the seed front does not exist or the fold is not found.
    """
    _check(alpha, beta, delta0, h0)
    from .chute import transition_delta_single_mode, transition_thickness

    key = "h0" if delta0 is not None else "delta0"
    if start is not None:
        seeds = [getattr(start, key)]
        first = uphill_front_branch(
            alpha, beta, [start.V], start, delta0=delta0, h0=h0, X=X, n=n, a_left=a_left, tol=tol
        )[0]
    else:
        if seed is not None:
            seeds = [check_positive("seed", seed)]
        elif delta0 is not None:  # thicker and thicker layers, below h_c (δ0 > 1)
            iv = transition_thickness(delta0, "infinite-viscosity")
            top = 0.98 * math.pi / (2 * math.sqrt(delta0 - 1)) if delta0 > 1 else math.inf
            seeds = sorted({min(f * iv, top) for f in (1.3, 1.7, 2.2, 3.0)}, reverse=True)
        else:
            ds = transition_delta_single_mode(h0)
            seeds = sorted({min(ds + e, 1.95) for e in (0.1, 0.2, 0.4)})
        first = None
        for sd in seeds:
            first = (
                uphill_front(alpha, beta, delta0, sd, X=X, n=n, a_left=a_left, tol=tol)
                if delta0 is not None
                else uphill_front(alpha, beta, sd, h0, X=X, n=n, a_left=a_left, tol=tol)
            )
            if first is not None:
                break
    if first is None:
        raise NoFrontFound(
            f"no uphill front found at the seed(s) {key}="
            f"{', '.join(f'{x:.4g}' for x in seeds)} (alpha={alpha:g}, "
            f"beta={beta:g}): give a seed {key} inside the uphill region"
        )
    f = check_range("step", step, 0.0, 0.5, low_inclusive=False)
    f_min = f / 16
    kw = dict(delta0=delta0, h0=h0, X=X, n=n, a_left=a_left, tol=tol)

    def follow(front, down):
        """The branch from `front` in geometric steps V → V(1 − f) (down) or V/(1 − f)
        (up; the fold speed ranges from O(√α) to O(1)), halved where the continuation
        fails, until the unknown has passed a minimum by 2 steps."""
        g_f = f
        Vs, fronts = [front.V], [front]
        while len(Vs) <= 400:
            V = Vs[-1] * (1.0 - g_f) if down else Vs[-1] / (1.0 - g_f)
            g = uphill_front_branch(alpha, beta, [V], fronts[-1], **kw)[0]
            if g is None:  # the continuation lost the branch, or its far field stopped
                if g_f / 2 < f_min:  # flowing (the slow branch ends there): smaller steps
                    break
                g_f /= 2
                continue
            Vs.append(V)
            fronts.append(g)
            vals = [getattr(x, key) for x in fronts]
            if len(vals) >= 4 and vals[-1] > vals[-2] > vals[-3]:
                break  # passed the minimum by 2 steps
        return Vs, fronts

    Vs, fronts = follow(first, down=True)
    vals = [getattr(g, key) for g in fronts]
    if len(vals) > 1 and int(np.argmin(vals)) == 0:
        # the first front is on the slow side of the fold (e.g. `start`, the fold of a
        # nearby δ0): the minimum lies at larger V
        Vu, fu = follow(first, down=False)
        Vs, fronts = Vu[::-1] + Vs[1:], fu[::-1] + fronts[1:]
    vals = np.array([getattr(g, key) for g in fronts])
    i = int(np.argmin(vals))
    if not 1 <= i <= len(vals) - 2:
        raise ParameterError(
            f"the branch of uphill fronts (alpha={alpha:g}, beta={beta:g}, {key} unknown), "
            f"followed between V={Vs[0]:.4g} and {Vs[-1]:.4g}, has no interior minimum: "
            f"the fold is not resolved (try another seed or step)"
        )
    # 5-point parabolas must stay on the computed part of the branch (V >= Vs[-1])
    dv = min(Vs[i - 1] - Vs[i], 0.5 * (Vs[i] - Vs[-1]))

    def refine(V_center, h_v, start, **over):
        """Parabola through the unknown at 5 speeds V_center + h_v·(2, 1, 0, −1, −2)."""
        Vg = V_center + h_v * np.arange(2, -3, -1)
        sub = uphill_front_branch(alpha, beta, Vg, start, **dict(kw, **over))
        v = np.array([getattr(f, key) if f is not None else math.nan for f in sub])
        if not np.isfinite(v).all():
            return math.nan, math.nan, None
        c2, c1, c0 = np.polyfit(Vg, v, 2)
        return float(-c1 / (2 * c2)), float(c0 - c1 * c1 / (4 * c2)), sub[2]

    V0, val, f0 = refine(Vs[i], dv, fronts[i - 1])
    if not math.isfinite(val):
        raise ParameterError(
            f"the fold of the branch of uphill fronts near V={Vs[i]:.4g} "
            f"could not be refined (alpha={alpha:g}, beta={beta:g})"
        )
    history, v_history = [val], [V0]
    for h_v in (dv / 5, dv / 25):
        V0n, valn, f0n = refine(V0, h_v, f0)
        if not math.isfinite(valn):
            break
        V0, val, f0 = V0n, valn, f0n
        history.append(val)
        v_history.append(V0)
    # the BVP's own discretisation: the same fold on a 2× longer domain with 2× the points
    V02, val2, _ = refine(V0, dv / 25, f0, X=2 * X, n=2 * n)
    err_ref = abs(history[-1] - history[-2]) if len(history) > 1 else math.nan
    err_dom = abs(val2 - val) if math.isfinite(val2) else math.nan
    # the fold speed: a parabola's vertex is less sharp in V than its value in the unknown
    v_ref = abs(v_history[-1] - v_history[-2]) if len(v_history) > 1 else math.nan
    v_dom = abs(V02 - V0) if math.isfinite(V02) else math.nan
    return {
        "value": val,
        "V0": V0,
        "value_error": math.hypot(err_ref, err_dom),
        "V0_error": math.hypot(v_ref, v_dom),
        "refinement_change": err_ref,
        "domain_change": err_dom,
        "unknown": key,
        "branch": (np.array(Vs), vals),
        "fronts": fronts,
        "fold_front": f0,
    }


def uphill_front_existence_line(alpha, beta, deltas, **kw):
    """:func:`uphill_front_existence_limit` at each δ0 of `deltas` (the finite-α
    triangular/uphill line h(δ0) as the existence limit of the uphill front, with its
    speed V0). The points are computed from large to small δ0, each seeded by the fold
    front of the previous one (continuation in δ0; the α-continuation of a fresh seed
    fails near δ0 = ½, where the α = 0 front is very slow) and, if that fails, by the
    default seed. Returns a dict of lists in the order of `deltas`: delta, h, h_error,
    V0, status ('fold' or the reason for NaN)."""
    deltas = [float(d) for d in deltas]
    out = {d: None for d in deltas}
    prev = None
    for d in sorted(set(deltas), reverse=True):
        r, why = None, ""
        for start in [prev, None] if prev is not None else [None]:
            try:
                r = uphill_front_existence_limit(alpha, beta, delta0=d, start=start, **kw)
                break
            except NoFrontFound as err:
                why = (
                    f"no front found up to 0.98 h_c = {0.98 * math.pi / (2 * math.sqrt(d - 1)):.4g}"
                    f": the line merges with h_c"
                    if d > 1
                    else str(err)
                )
            except ParameterError as err:
                why = str(err)
        if r is not None:
            prev = r["fold_front"]
            out[d] = (r["value"], r["value_error"], r["V0"], "fold")
        else:
            out[d] = (math.nan, math.nan, math.nan, why)
    cols = [out[d] for d in deltas]
    return {
        "delta": deltas,
        "h": [c[0] for c in cols],
        "h_error": [c[1] for c in cols],
        "V0": [c[2] for c in cols],
        "status": [c[3] for c in cols],
    }
