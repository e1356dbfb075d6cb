"""Couette shear flow (Sec. V A) and 3D vertical-plate shear (Sec. V B): closed forms.

Stationary Couette flow: the order parameter is the deep-layer dip profile Eq. (dip)
with δ = S² − S0² (Eq. op-eq_couette1), and the boundary stress ODE (sigma3) is at rest
when W = V(0) = S ∫_{−∞}^0 (1−ρ) dz. With t = arccosh[(2−δ)/√((δ+1)(δ−½))] the integral
is exactly √2·t (paper-notes item 1), so

    W = √2 S arccosh[(2−δ)/√((δ+1)(δ−½))],    ½ < δ < 1,

monotone from W=0 at δ=1 (S=√(1+S0²)) to W→∞ at δ→½ (S→√(½+S0²)). The paper's
large-W asymptote Eq. (lvl) has the wrong argument; the corrected form is
W ≈ −(S/√2) ln[(S² − S0² − ½)/6].

3D shear (Sec. V B): WKB for the linearised OP equation around ρ=1 (for 1−ρ, paper-notes
item 9): 1−ρ ∝ exp[−∫_y^{y_f} √(1−δ(y')) dy'], whose Gaussian coefficient, expanded at
the fluid/solid front y_f (where the tail starts, δ(y_f) ≈ ½), is
δ'(y_f) / (4√(1−δ(y_f))).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..errors import ParameterError, check_positive, check_range

__all__ = [
    "couette_stationary_W",
    "couette_stationary_stress",
    "couette_stationary_eps",
    "couette_stationary_state",
    "couette_stationary_dW_dS",
    "couette_asymptote_W",
    "couette_asymptote_stress",
    "couette_stationary_profile",
    "couette_stationary_deficit",
    "couette_stationary_velocity",
    "couette_required_length",
    "wkb_gaussian_coefficient",
    "vertical_shear_stationary_state",
    "gaussian_tail_fit",
]

_SQRT2 = math.sqrt(2.0)


def _dip_deficit(z, delta):
    """1 − ρ of Eq. (dip) (ρ_z(0)=0, ρ(−∞)=1, ½ < δ < 1, z ≤ 0), no cancellation:
    1−ρ = 6(1−δ)E / [A(1+E²) + 2(2−δ)E], E = exp(−√(1−δ)|z|), A = √((δ+1)(δ−½)).

    Uses ``theory.stationary.deep_layer_profile(z, δ, complement=True)`` (the shared
    implementation of Eq. dip) when it is available, else the same formula here.
    """
    try:
        from .stationary import deep_layer_profile  # type: ignore[attr-defined]
    except ImportError:  # pragma: no cover - shared module not present
        deep_layer_profile = None
    if deep_layer_profile is not None:
        return deep_layer_profile(z, delta, complement=True)
    z = np.asarray(z, float)
    A = math.sqrt((delta + 1.0) * (delta - 0.5))
    E = np.exp(-math.sqrt(1.0 - delta) * np.abs(z))
    return 6.0 * (1.0 - delta) * E / (A * (1.0 + E * E) + 2.0 * (2.0 - delta) * E)


def _dip_profile(z, delta):
    """ρ(z) of Eq. (dip) (see :func:`_dip_deficit`)."""
    return 1.0 - _dip_deficit(z, delta)


def _dip_deficit_eps(z, eps: float):
    """1 − ρ of Eq. (dip) written in ε = δ − ½ (0 < ε < ½), so that ε far below the
    double-precision resolution of δ itself (ε ≈ 6e−43 at W=50) keeps its effect:
    1−ρ = 6(½−ε)E / [A(1+E²) + 2(3/2−ε)E], A = √((3/2+ε)ε), E = exp(−√(½−ε)|z|)."""
    z = np.asarray(z, float)
    A = math.sqrt((1.5 + eps) * eps)
    E = np.exp(-math.sqrt(0.5 - eps) * np.abs(z))
    return 6.0 * (0.5 - eps) * E / (A * (1.0 + E * E) + 2.0 * (1.5 - eps) * E)


def _deficit_integral(delta: float) -> float:
    """∫_{−∞}^0 (1−ρ) dz of Eq. (dip) = √2 arccosh[(2−δ)/√((δ+1)(δ−½))]."""
    return _SQRT2 * math.acosh((2.0 - delta) / math.sqrt((delta + 1.0) * (delta - 0.5)))


def _check_S(S, S0, eps=None):
    """Check S (and, when given, ε = δ − ½ of the same state). With `eps` the state is
    defined by ε, and S may round to its limit √(½+S0²) (ε below the resolution of δ)."""
    S0 = check_positive("S0", S0, allow_zero=True)
    lo, hi = math.sqrt(0.5 + S0 * S0), math.sqrt(1.0 + S0 * S0)
    if eps is not None:
        check_range(
            "eps",
            eps,
            0.0,
            0.5,
            low_inclusive=False,
            why="stationary sliding needs 0 < ε = δ−½ < ½",
        )
        S = check_range("S", S, lo * (1 - 1e-12), hi, why="S must be the stress of the state ε")
        if abs(S * S - S0 * S0 - 0.5 - eps) > 1e-12 * (1 + S * S):
            raise ParameterError(
                f"S={S!r} and eps={eps!r} are not the same state "
                f"(S²−S0²−½ = {S * S - S0 * S0 - 0.5:.3g})"
            )
        return S, S0
    S = check_range(
        "S",
        S,
        lo,
        hi,
        low_inclusive=False,
        why="stationary sliding needs ½ < δ = S²−S0² ≤ 1; for S at its limit "
        "(large W) pass eps = δ−½ from couette_stationary_state(W, S0)",
    )
    return S, S0


def couette_stationary_W(S, S0):
    """Pulling speed W of the stationary sliding state with boundary stress S (exact).

    W = S ∫(1−ρ) dz = √2 S arccosh[(2−δ)/√((δ+1)(δ−½))], δ = S² − S0².
    """
    S, S0 = _check_S(S, S0)
    delta = S * S - S0 * S0
    if delta >= 1.0:
        return 0.0
    return S * _deficit_integral(delta)


def _W_of_eps(eps: float, S0: float) -> float:
    """W(δ−½ = eps) of the stationary relation; eps may be far below double resolution of δ."""
    S = math.sqrt(0.5 + S0 * S0 + eps)
    x = (1.5 - eps) / math.sqrt((1.5 + eps) * eps)
    return _SQRT2 * S * (math.log(x) + math.log1p(math.sqrt(1.0 - 1.0 / (x * x))))


def couette_stationary_eps(W, S0) -> float:
    """ε = δ − ½ = S² − S0² − ½ of the stationary state at pulling speed W > 0.

    Solved in log ε, so that large W (ε ~ 6 exp(−√2 W/S), e.g. 1e−44 at W=50, far below
    the double-precision resolution of δ itself) stays accurate.
    """
    S0 = check_positive("S0", S0, allow_zero=True)
    W = check_positive("W", W)
    lo, hi = -740.0, math.log(0.5)
    if _W_of_eps(math.exp(lo), S0) < W:
        raise ParameterError(
            f"W={W:g} is outside the range of the stationary relation (W < "
            f"{_W_of_eps(math.exp(lo), S0):.4g} in double precision)"
        )
    u = brentq(lambda u: _W_of_eps(math.exp(u), S0) - W, lo, hi, xtol=1e-14, maxiter=300)
    return math.exp(u)


def couette_stationary_state(W, S0) -> tuple[float, float]:
    """(S, ε) of the stationary sliding state at pulling speed W > 0: the boundary stress
    and ε = δ − ½ = S² − S0² − ½ (exact; ε keeps its value where S has rounded to its
    limit √(½+S0²), W ≳ 18 at S0 = 0.1). Pass ε to the profile functions."""
    eps = couette_stationary_eps(W, S0)
    return math.sqrt(0.5 + S0 * S0 + eps), eps


def couette_stationary_dW_dS(W, S0) -> float:
    """dW/dS along the stationary relation at pulling speed W > 0 (exact, from the ε
    form: W(ε) by :func:`couette_stationary_eps`'s relation, dS/dε = 1/(2S)); negative,
    and ≈ −√2 S²/ε for large W. Used to propagate a change of the fluidized depth
    (e.g. by truncating the layer at z=−L) into a change of S."""
    S0 = check_positive("S0", S0, allow_zero=True)
    eps = couette_stationary_eps(W, S0)
    h = 1e-6 * eps
    dW_deps = (_W_of_eps(eps + h, S0) - _W_of_eps(eps - h, S0)) / (2 * h)
    S = math.sqrt(0.5 + S0 * S0 + eps)
    return dW_deps * 2.0 * S


def couette_stationary_stress(W, S0):
    """Exact stationary boundary stress S(W) of Couette flow (inverse of
    :func:`couette_stationary_W`); vectorised over W. S(0)=√(1+S0²), S(∞)=√(½+S0²)."""
    S0 = check_positive("S0", S0, allow_zero=True)
    Ws = np.atleast_1d(np.asarray(W, float))
    out = np.empty_like(Ws)
    for i, w in enumerate(Ws):
        w = check_positive("W", w, allow_zero=True)
        eps = 0.5 if w == 0.0 else couette_stationary_eps(w, S0)
        out[i] = math.sqrt(0.5 + S0 * S0 + eps)
    return out if np.ndim(W) else float(out[0])


def couette_asymptote_W(S, S0):
    """Corrected large-W asymptote (paper-notes item 1, Eq. lvl corrected):
    W ≈ −(S/√2) ln[(S² − S0² − ½)/6], valid for δ → ½."""
    S, S0 = _check_S(S, S0)
    return -(S / _SQRT2) * math.log((S * S - S0 * S0 - 0.5) / 6.0)


def couette_asymptote_stress(W, S0):
    """S(W) from the corrected asymptote, solved for S (vectorised over W > 0).

    In ε = S²−S0²−½: W = −(S/√2) ln(ε/6), solved by brentq in ln ε ∈ (−740, ln 6).
    """
    S0 = check_positive("S0", S0, allow_zero=True)
    Ws = np.atleast_1d(np.asarray(W, float))
    out = np.empty_like(Ws)
    for i, w in enumerate(Ws):
        w = check_positive("W", w)

        def f(u, w=w):
            return -(math.sqrt(0.5 + S0 * S0 + math.exp(u)) / _SQRT2) * (u - math.log(6.0)) - w

        out[i] = math.sqrt(0.5 + S0 * S0 + math.exp(brentq(f, -740.0, math.log(6.0), xtol=1e-14)))
    return out if np.ndim(W) else float(out[0])


def couette_stationary_profile(z, S, S0, *, eps=None):
    """Stationary ρ(z) of Couette flow: Eq. (dip) with δ = S² − S0² (z ≤ 0).

    `eps` = δ − ½ (from :func:`couette_stationary_state`) defines the state where S has
    rounded to its limit (large W)."""
    return 1.0 - couette_stationary_deficit(z, S, S0, eps=eps)


def couette_stationary_deficit(z, S, S0, *, eps=None):
    """1 − ρ(z) of the stationary state (exponentially small tail kept accurately);
    `eps` as in :func:`couette_stationary_profile`."""
    S, S0 = _check_S(S, S0, eps)
    if eps is not None:
        return _dip_deficit_eps(z, eps)
    return _dip_deficit(z, S * S - S0 * S0)


def couette_stationary_velocity(z, S, S0, *, eps=None):
    """Stationary V(z) = S ∫_{−∞}^z (1−ρ) dz' of Eq. (v1), in closed form (z ≤ 0).

    With 1−ρ = c/(A cosh(kz) + B), c = 3(1−δ), B = 2−δ, B² − A² = 9(1−δ)/2:
    ∫_z^0 (1−ρ) = 2√2 artanh(r tanh(k|z|/2)), r = √((B−A)/(B+A)),
    and the total 2√2 artanh(r) = √2 arccosh(B/A) (the relation of paper-notes item 1).
    Written in ε = δ − ½ (given, or S² − S0² − ½) and as one artanh,
    ∫_{−∞}^z (1−ρ) = 2√2 artanh[r(1−t) / ((1−r)(1+r) + r²(1−t))], t = tanh(k|z|/2),
    with 1 − r and 1 − t formed without cancellation: large W (r → 1) and the deep,
    exponentially small tail keep their relative accuracy.
    """
    S, S0 = _check_S(S, S0, eps)
    if eps is None:
        eps = S * S - S0 * S0 - 0.5
    z = np.asarray(z, float)
    A = math.sqrt((1.5 + eps) * eps)
    B = 1.5 - eps
    k = math.sqrt(0.5 - eps)
    r = math.sqrt((B - A) / (B + A))
    one_minus_r = 2.0 * A / (B + A) / (1.0 + r)
    y = k * np.abs(z)
    one_minus_t = 2.0 / (np.exp(np.minimum(y, 1400.0)) + 1.0)  # 1 − tanh(y/2)
    # artanh(x) = ½ ln[(1+x)/(1−x)], x = num/den, 1−x = (1−r)(1+r t)/den
    num = r * one_minus_t
    den = one_minus_r * (1.0 + r) + r * r * one_minus_t
    x = num / den
    with np.errstate(divide="ignore"):
        near_one = 0.5 * (np.log(den + num) - np.log(one_minus_r * (1.0 + r * (1.0 - one_minus_t))))
    art = np.where(x < 0.5, np.arctanh(np.minimum(x, 0.5)), near_one)
    return S * 2.0 * _SQRT2 * art


def couette_required_length(W, S0, tol: float = 1e-8):
    """Depth L at which the stationary 1−ρ of Eq. (dip) has fallen to `tol`.

    1−ρ(−L) = 3(1−δ)/(A cosh(kL)+2−δ) = tol. Truncating the layer at z=−L with ρ=1
    changes V(0) by O(tol/k) (k = √(1−δ), the inverse decay length).
    """
    tol = check_range("tol", tol, 0.0, 1.0, low_inclusive=False, high_inclusive=False)
    W = check_positive("W", W, allow_zero=True)
    if W == 0.0:
        return 0.0
    eps = couette_stationary_eps(W, S0)
    A = math.sqrt((1.5 + eps) * eps)
    k = math.sqrt(0.5 - eps)
    arg = (3.0 * (0.5 - eps) / tol - (1.5 + eps)) / A
    return math.acosh(arg) / k if arg > 1.0 else 0.0


def wkb_gaussian_coefficient(delta_f, ddelta_f):
    """Gaussian coefficient c of 1−ρ ∝ exp[−b s − c s²], s = y_f − y (distance into
    the solid from the front y_f): c = δ'(y_f) / (4√(1−δ(y_f))) (Sec. V B, NOTES item 9)."""
    delta_f = check_range("delta_f", delta_f, high=1.0, high_inclusive=False)
    return ddelta_f / (4.0 * math.sqrt(1.0 - delta_f))


def vertical_shear_stationary_state(delta, L: float, y_guess, u_guess, *, tol: float = 1e-10):
    """The stationary order parameter between vertical plates (Sec. V B) by collocation:
    0 = ρ'' + ρ(1−ρ)(ρ−δ(y)) on −L < y < 0, ρ' = 0 at both ends, solved with SciPy's
    ``solve_bvp`` (residual tolerance `tol`, adaptive mesh) for w = ln(1−ρ):

        w'' = (1−e^w)(1−e^w−δ(y)) − w'²,   w'(−L) = w'(0) = 0,

    so that the exponentially small tail 1−ρ ~ e^(−∫√(1−δ)) (e^(−70) at the mid-plane of
    the default gap) keeps full relative precision. An independent reference for the
    time-stepped finite-difference steady state: no grid, no time stepping.

    Args:
        delta: vectorised δ(y) (e.g. ``VerticalShearPDE.delta``)
        L: half gap (the mid-plane is at y = −L)
        y_guess, u_guess: an initial guess of 1−ρ (e.g. a simulated profile; it selects
            the fluidized branch); values ≤ 1e−12 are continued by the WKB decay
            √(1−δ) into the solid

    Returns:
        a callable ``w(y)`` (the dense solution; ``w(y, 1)`` gives w') with attributes
        ``yf`` (the front where ρ = ½, largest root) and ``mesh_size``.
    """
    from scipy.integrate import solve_bvp

    L = check_positive("L", L)
    tol = check_range("tol", tol, 1e-13, 1e-3)
    y = np.asarray(y_guess, float)
    u = np.asarray(u_guess, float)
    if y.shape != u.shape or y.ndim != 1 or y.size < 8:
        raise ParameterError("y_guess and u_guess must be 1D arrays of the same length (≥ 8)")
    inside = (y > -L) & (y < 0)
    y, u = y[inside], u[inside]
    y = np.concatenate([[-L], y, [0.0]])
    u = np.concatenate([[u[0]], u, [u[-1]]])
    ok = u > 1e-12
    if not ok.any():
        raise ParameterError("the guess has no fluidized layer (1−ρ ≤ 1e−12 everywhere)")
    w = np.where(ok, np.log(np.where(ok, u, 1.0)), 0.0)
    k = np.sqrt(np.maximum(1.0 - np.asarray(delta(y), float), 1e-6))
    i0 = int(np.nonzero(ok)[0][0])
    for i in range(i0 - 1, -1, -1):  # WKB continuation into the solid
        w[i] = w[i + 1] - 0.5 * (k[i] + k[i + 1]) * (y[i + 1] - y[i])
    for i in range(i0, y.size):
        if not ok[i]:
            w[i] = w[i - 1]

    def rhs(x, Y):
        e = np.exp(np.minimum(Y[0], 0.0))
        return np.vstack([Y[1], (1.0 - e) * (1.0 - e - np.asarray(delta(x), float)) - Y[1] ** 2])

    def bc(a, b):
        return np.array([a[1], b[1]])

    sol = solve_bvp(
        rhs, bc, y, np.vstack([w, np.gradient(w, y)]), tol=tol, max_nodes=500000, bc_tol=1e-12
    )
    if sol.status != 0:
        raise RuntimeError(f"solve_bvp did not converge: {sol.message}")

    def wfun(x, nu=0):
        return sol.sol(np.asarray(x, float), nu)[0]

    yy = np.linspace(-L, 0.0, 20001)
    rr = -np.expm1(wfun(yy))
    idx = np.nonzero((rr[:-1] - 0.5) * (rr[1:] - 0.5) <= 0)[0]
    if idx.size:
        i = int(idx[-1])
        wfun.yf = brentq(lambda x: -math.expm1(float(wfun(x))) - 0.5, yy[i], yy[i + 1], xtol=1e-14)
    else:
        wfun.yf = math.nan
    wfun.mesh_size = int(sol.x.size)
    return wfun


def gaussian_tail_fit(lnu, yf: float, y_deep: float, u_min: float, u_max: float, n: int = 4001):
    """Fit ln(1−ρ) = a − b s − c s² (s = y_f − y, the distance from the front into the
    solid) by least squares over the continuous window u_min < 1−ρ < u_max below the
    front (its ends found by root finding on `lnu`, sampled at `n` uniform points).

    Being a functional of the profile, not of the grid cells that fall in the window, it
    converges smoothly (as the profile does) when applied to a finite-difference
    solution through an interpolant. c does not depend on where the origin of s is.

    Args:
        lnu: callable y → ln(1−ρ(y)), increasing towards the front in [y_deep, yf]
        yf: the front position (ρ = ½)
        y_deep: a point below the window (1−ρ < u_min there)

    Returns:
        (b, c, (s_min, s_max)) — the linear and Gaussian coefficients and the window
    """
    lo, hi = math.log(u_min), math.log(u_max)
    if not (lnu(y_deep) < lo < hi < lnu(yf)):
        raise ParameterError(
            f"the window {u_min:g} < 1−ρ < {u_max:g} is not inside the tail "
            f"(1−ρ from {math.exp(lnu(y_deep)):.3g} to {math.exp(lnu(yf)):.3g})"
        )
    y_lo = brentq(lambda y: float(lnu(y)) - lo, y_deep, yf, xtol=1e-13)
    y_hi = brentq(lambda y: float(lnu(y)) - hi, y_lo, yf, xtol=1e-13)
    ys = np.linspace(y_lo, y_hi, n)
    c2, c1, _ = np.polyfit(yf - ys, np.asarray(lnu(ys), float), 2)
    return -c1, -c2, (yf - y_hi, yf - y_lo)
