"""Stationary theory of the order-parameter (OP) model, Sec. II–III A of Aranson &
Tsimring, PRE 65, 061303 (2002); corrections from ``docs/paper-notes.md``.

All lengths are in units of the OP length l, Eq. (op-eq1a). The stationary OP equation
of a chute layer −h < z < 0 is (Eq. op-eq1 with ∂tρ = 0)

    0 = ρ_zz + ρ(1−ρ)(ρ−δ),      ρ(−h) = 1,   ρ_z(0) = 0.

Its first integral is ρ_z² = P(ρ) − P(ρ0) with P(ρ) = ρ⁴/2 − 2(δ+1)ρ³/3 + δρ² and
ρ0 = ρ(0), so that the thickness of the layer with surface value ρ0 is

    h(ρ0) = ∫_{ρ0}^{1} dρ / √(P(ρ) − P(ρ0))                       (Eq. hmin)

Numerics (h to ~1e-15, profiles/J to ~1e-11 relative; see notes/stationary-theory.md):

* P(ρ) − P(ρ0) is never formed as a difference. Near ρ0 we use its Taylor polynomial
  (ρ−ρ0)·[P'(ρ0) + P''(ρ0)x/2 + P'''(ρ0)x²/6 + x³/2], x = ρ−ρ0, with P'(ρ0) =
  2ρ0(1−ρ0)(δ−ρ0) as a product; near ρ = 1 we use the exact factorisation
  P(ρ) − P(1) = (1−ρ)² R(ρ), R(ρ) = ½(ρ−ρ*)(ρ+q), whose two terms have the same sign.
  ρ* (the turning point of the separatrix of the saddle ρ=1 for ½<δ<1) and 1−ρ* are
  computed without cancellation.
* The surface value is parametrised by a logit coordinate τ: ρ0 = S·y with
  y = 1/(1+e^{−τ}) and 1−y = 1/(1+e^{τ}) both exact (S = ρ* for δ<1, S = 1 for δ≥1),
  so both ends of the range — ρ0 → 0 (lower branch, deep flows) and ρ0 → ρ* resp.
  ρ0 → 1 (upper branch) — keep full relative precision.
* The inverse-square-root endpoint singularity is removed by ρ = ρ0 + (1−ρ0)s², and the
  logarithmic near-singularities at the two saddles (ρ=0 and ρ=1, which make
  h_s ∝ −√2 ln(δ−½)) by sinh maps s = w sinh t whose width w is the width of the peak;
  the remaining smooth integrand is integrated by composite Gauss–Legendre quadrature.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import numpy as np
from scipy import integrate, optimize, special

from ..errors import ParameterError, check_finite, check_positive, check_range

__all__ = [
    "front_speed",
    "neutral_thickness",
    "existence_thickness",
    "thickness_of_surface_value",
    "StationaryProfile",
    "stationary_profiles",
    "flux_thickness_curve",
    "flux_envelope",
    "deep_layer_profile",
    "deep_layer_flux",
    "deep_layer_critical_flux",
    "decay_length",
    "velocity_profile",
]

SQRT2 = math.sqrt(2.0)
_TAU_MAX = 700.0  # logit range: y = e^{-700} ~ 1e-304 is the smallest surface value used


# --------------------------------------------------------------------------------------
# input checks
def _check_array(name, value, low, high, *, low_inclusive=True, high_inclusive=True, why=""):
    """Array version of `check_range`: returns (float array, was_scalar)."""
    arr = np.asarray(value)
    if arr.dtype == object or arr.dtype.kind not in "biuf" or arr.dtype.kind == "b":
        if arr.ndim == 0:
            check_finite(name, value)  # raises with the standard message
        raise ParameterError(
            f"{name} must be a real number or an array of real numbers, got {value!r}"
        )
    arr = arr.astype(float)
    high_inclusive = high_inclusive and high != math.inf
    flat = arr.ravel()
    for v in flat:
        check_range(
            name,
            float(v),
            low,
            high,
            low_inclusive=low_inclusive,
            high_inclusive=high_inclusive,
            why=why,
        )
    return arr, arr.ndim == 0


def _out(arr, scalar):
    return float(arr) if scalar else arr


# --------------------------------------------------------------------------------------
# Sec. II and Eq. (stab1)
def front_speed(delta):
    """Speed of the solid/fluid front of Eq. (op-eq1a), Sec. II: V = (1 − 2δ)/√2.

    V > 0 means the front moves toward the fluid phase ρ = 0 (the solid invades, δ < ½);
    for δ > ½ the fluid invades the solid. The front connects two linearly stable
    uniform phases only for 0 < δ < 1 (ρ=0 is unstable for δ < 0, ρ=1 for δ > 1), so
    this is the allowed range (open interval).
    """
    d, sc = _check_array(
        "delta",
        delta,
        0.0,
        1.0,
        low_inclusive=False,
        high_inclusive=False,
        why="both phases rho=0 and rho=1 are linearly stable only for 0<delta<1",
    )
    return _out((1.0 - 2.0 * d) / SQRT2, sc)


def neutral_thickness(delta):
    """Neutral curve of the static state ρ = 1, Eq. (stab1): h_c = π / (2√(δ−1)).

    From the growth rate λ(h) = δ − 1 − π²/(4h²) of the mode 1 − ρ ∝ cos(πz/2h),
    Eq. (lambda0). Defined for δ > 1 (for δ ≤ 1 the static state is stable at any h).
    """
    d, sc = _check_array(
        "delta",
        delta,
        1.0,
        math.inf,
        low_inclusive=False,
        why="the static state rho=1 loses stability only for delta>1",
    )
    return _out(math.pi / (2.0 * np.sqrt(d - 1.0)), sc)


# --------------------------------------------------------------------------------------
# the quadrature of Eq. (hmin)
@dataclasses.dataclass(frozen=True)
class _Consts:
    delta: float
    e: float  # 2δ − 1
    rs: float  # ρ*: root of R (turning point of the separatrix of ρ=1), > 1 for δ > 1
    q: float  # R(ρ) = ½ (ρ − ρ*)(ρ + q)
    c1: float  # 1 − ρ*, computed without cancellation
    S: float  # ρ0 = S·y


@lru_cache(maxsize=256)
def _consts(delta: float) -> _Consts:
    e = 2.0 * delta - 1.0
    rs = e / 3.0 + math.sqrt(e * e / 9.0 + e / 3.0)
    q = e / (3.0 * rs)
    c1 = 2.0 * (1.0 - delta) / (1.0 + q)  # from R(1) = 1 − δ = ½ (1 − ρ*)(1 + q)
    return _Consts(delta, e, rs, q, c1, rs if delta < 1.0 else 1.0)


def _surface(delta, tau):
    """(ρ0, 1−ρ0, R(ρ0)) at logit coordinate τ, each with full relative precision."""
    c = _consts(delta)
    tau = np.asarray(tau, dtype=float)
    y, ym = special.expit(tau), special.expit(-tau)  # both with full relative precision
    rho0 = c.S * y
    if delta < 1.0:
        u0 = c.c1 + c.S * ym
        R0 = -0.5 * c.S * ym * (rho0 + c.q)
    else:
        u0 = ym
        R0 = 0.5 * (c.c1 - ym) * (rho0 + c.q)
    return rho0, u0, R0


_GL_CACHE: dict = {}


def _gl(n):
    if n not in _GL_CACHE:
        _GL_CACHE[n] = np.polynomial.legendre.leggauss(n)
    return _GL_CACHE[n]


def _sinh_half(width, ffunc, n, panels):
    """∫_0^{1/2} f(s) ds with s = w sinh(t); `ffunc(s)` vectorised, width shape (m,)."""
    x, wts = _gl(n)
    tmax = np.arcsinh(0.5 / width)  # (m,)
    edges = np.linspace(0.0, 1.0, panels + 1)
    total = np.zeros_like(width)
    for a, b in zip(edges[:-1], edges[1:]):
        t = (a + (b - a) * 0.5 * (x + 1.0))[None, :] * tmax[:, None]  # (m, n)
        s = width[:, None] * np.sinh(t)
        jac = width[:, None] * np.cosh(t) * tmax[:, None] * (b - a) * 0.5
        total += np.sum(ffunc(s) * jac * wts[None, :], axis=1)
    return total


def _h_of_tau(delta, tau, n=32, panels=4):
    """h(ρ0(τ)) of Eq. (hmin), vectorised over τ."""
    c = _consts(delta)
    rho0, u0, R0 = _surface(delta, np.atleast_1d(tau))
    # δ − ρ0 without cancellation: δ − ρ* = (1−δ)(1−q)/(1+q) for δ < 1, δ − 1 for δ ≥ 1
    if delta < 1.0:
        d_minus = (1.0 - delta) * (1.0 - c.q) / (1.0 + c.q) + c.S * special.expit(
            -np.atleast_1d(tau)
        )
    else:
        d_minus = (delta - 1.0) + u0
    P1 = 2.0 * rho0 * u0 * d_minus  # P'(ρ0) > 0
    P2 = 6.0 * rho0**2 - 4.0 * (delta + 1.0) * rho0 + 2.0 * delta
    P3 = 2.0 * rho0 - 2.0 * (delta + 1.0) / 3.0
    r0, uu0, RR0, p1, p2, p3 = (v[:, None] for v in (rho0, u0, R0, P1, P2, P3))

    def f_low(s):  # s in [0, 1/2]: Taylor form about ρ0
        x = uu0 * s * s
        Q = p1 + x * (0.5 * p2 + x * (p3 + 0.5 * x))
        return 2.0 * np.sqrt(uu0 / Q)

    def f_high(sig):  # σ = 1 − s in [0, 1/2]: factorised form about ρ = 1
        u = uu0 * sig * (2.0 - sig)
        rho = 1.0 - u
        Q = u * u * (0.5 * (rho + r0) - c.e / 3.0) - (u + uu0) * RR0
        return 2.0 * np.sqrt(uu0 / Q)

    w0 = np.sqrt(P1 / np.maximum(0.5 * np.abs(P2) * u0, 1e-300))
    w0 = np.clip(w0, 1e-300, 10.0)
    gam = np.maximum(np.abs(0.5 * (1.0 + rho0) - c.e / 3.0), 1e-3)
    w1 = np.sqrt(-R0 / (gam * 4.0 * u0))
    w1 = np.clip(w1, 1e-300, 10.0)
    with np.errstate(over="ignore", divide="ignore"):
        return _sinh_half(w0, f_low, n, panels) + _sinh_half(w1, f_high, n, panels)


def _check_delta_flow(delta):
    return check_range(
        "delta",
        delta,
        0.5,
        math.inf,
        low_inclusive=False,
        high_inclusive=False,
        why="stationary flows (Eq. hmin) exist only for delta>1/2",
    )


def thickness_of_surface_value(rho0, delta):
    """Thickness h(ρ0) of the stationary layer whose surface value is ρ(0) = ρ0,
    Eq. (hmin) without the minimisation: h = ∫_{ρ0}^1 dρ/√(P(ρ)−P(ρ0)),
    P(ρ) = ρ⁴/2 − 2(δ+1)ρ³/3 + δρ².

    Allowed: δ > ½ and 0 < ρ0 < ρ* for ½ < δ < 1 (ρ* is where the separatrix of the
    saddle ρ = 1 turns, P(ρ*) = P(1)), 0 < ρ0 < 1 for δ ≥ 1. Accepts arrays of ρ0.
    (For ρ0 close to ρ* resp. 1 use the internal logit parametrisation: a ρ0 given as
    a float cannot resolve the distance to ρ*.)
    """
    delta = _check_delta_flow(delta)
    c = _consts(delta)
    r, sc = _check_array(
        "rho0",
        rho0,
        0.0,
        c.S,
        low_inclusive=False,
        high_inclusive=False,
        why=f"surface values of flows reaching rho=1 at the bottom for delta={delta:g}",
    )
    y = r.ravel() / c.S
    tau = np.log(y) - np.log1p(-y)
    return _out(_h_of_tau(delta, tau).reshape(r.shape), sc)


@lru_cache(maxsize=1024)
def _h_min(delta):
    """(h_s, τ_s): minimum of h over the surface value, Eq. (hmin)."""
    grid = np.linspace(-60.0, 60.0, 121)
    hs = _h_of_tau(delta, grid)
    i = int(np.argmin(hs))
    if i == len(grid) - 1:  # minimum at ρ0 → 1 (δ ≥ 2 or numerically there)
        return min(float(hs[i]), neutral_thickness(delta) if delta > 1 else math.inf), math.inf
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    res = optimize.minimize_scalar(
        lambda t: float(_h_of_tau(delta, t)[0]),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-11},
    )
    return float(res.fun), float(res.x)


def existence_thickness(delta):
    """Existence limit h_s(δ) of stationary flows, Eq. (hmin):

        h_s = min_{ρ0} ∫_{ρ0}^1 dρ / √(ρ⁴/2 − 2(δ+1)ρ³/3 + δρ² − c(ρ0)),
        c(ρ0) = ρ0⁴/2 − 2(δ+1)ρ0³/3 + δρ0².

    Allowed δ > ½ (open: h_s → ∞ like −√2 ln(δ−½) as δ → ½⁺, and for δ ≤ ½ no flow
    reaches ρ = 1 at the bottom). For δ ≥ 2, h_s = h_c = π/(2√(δ−1)) exactly (paper-notes:
    h(ρ0) then decreases monotonically to h_c as ρ0 → 1). Measured accuracy ≤ 4e-16
    relative against mpmath (50 digits) at the minimiser, also at δ = ½ + 1e-6 and
    1 − 1e-6 (tests/test_theory_stationary.py). Asymptotically (found numerically, to
    2e-12): h_s = √2 ln(12/(δ−½)) + O(√(δ−½)). About 5–30 ms per δ. Accepts arrays.
    """
    d, sc = _check_array(
        "delta",
        delta,
        0.5,
        math.inf,
        low_inclusive=False,
        why="stationary flows (Eq. hmin) exist only for delta>1/2",
    )
    out = np.empty(d.shape)
    for idx, dv in np.ndenumerate(d):
        out[idx] = math.pi / (2.0 * math.sqrt(dv - 1.0)) if dv >= 2.0 else _h_min(float(dv))[0]
    return _out(out, sc)


# --------------------------------------------------------------------------------------
# stationary profiles, Eq. (op-eq1) and (j)
@dataclasses.dataclass
class StationaryProfile:
    """One stationary solution of Eq. (op-eq1) on −h < z < 0.

    Attributes:
        z: sample points from −h to 0 (increasing)
        rho: ρ(z)
        one_minus_rho: 1 − ρ(z), integrated as its own variable (no cancellation)
        rho_surface: ρ(0)
        flux_over_mu: J/μ = ∫ z² (1−ρ) dz, Eq. (j)
        stable: True on the lower branch (smaller ρ(0), larger J), the free-energy
            minimum (Sec. III A, paper-notes)
        h: layer thickness
        branch: "lower" or "upper"
        error_estimate: |thickness from the ODE integration − h| / h plus the relative
            change of J/μ against a run at rtol/100 — an estimate of the relative error
            of the profile and of J
    """

    z: np.ndarray
    rho: np.ndarray
    one_minus_rho: np.ndarray
    rho_surface: float
    flux_over_mu: float
    stable: bool
    h: float
    branch: str
    error_estimate: float

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def _rhs(_, y, delta):
    # y = [ρ, w=1−ρ, ρ', w', J]; derivative along the integration variable ζ
    rho, w = y[0], y[1]
    f = rho * w * (delta - rho)  # ρ'' = ρ(1−ρ)(δ−ρ); w'' = −ρ''
    return [y[2], y[3], f, -f, 0.0]


def _integrate(delta, h, rho0, u0, R0, from_top, rtol, npts):
    """Integrate the profile as an IVP; returns (z, rho, w, J, h_ode)."""
    if from_top:
        # ζ = −z (depth) from the surface; ρ(0)=ρ0, ρ'(0)=0; stop at w=0
        y0 = [rho0, u0, 0.0, 0.0, 0.0]
        scale = min(rho0, u0)

        def rhs(zeta, y):
            r = _rhs(zeta, y, delta)
            r[4] = zeta * zeta * y[1]
            return r

        def bottom(zeta, y):
            return y[1]

        bottom.terminal, bottom.direction = True, -1
        events = bottom
    else:
        # ζ = z + h (height) from the bottom: ρ=1, w=0, w' = √(P(1)−P(ρ0)) = u0√(−R0)
        slope = u0 * math.sqrt(-R0)
        y0 = [1.0, 0.0, -slope, slope, 0.0]
        scale = min(slope, rho0)

        def rhs(zeta, y):
            r = _rhs(zeta, y, delta)
            r[4] = (zeta - h) ** 2 * y[1]
            return r

        def top(zeta, y):
            return y[3]

        top.terminal, top.direction = True, -1
        events = top
    atol = [rtol * scale] * 4 + [rtol * 1e-3 * u0 * min(h, 1.0) ** 3]
    sol = integrate.solve_ivp(
        rhs,
        (0.0, 3.0 * h + 10.0),
        y0,
        method="DOP853",
        rtol=rtol,
        atol=atol,
        events=events,
        dense_output=True,
    )
    if sol.status != 1:
        raise RuntimeError(f"stationary profile integration did not reach its end: {sol.message}")
    h_ode = float(sol.t_events[0][0])
    J = float(sol.y_events[0][0][4])
    zeta = np.linspace(0.0, h_ode, npts)
    Y = sol.sol(zeta)
    if from_top:
        z = -zeta[::-1]
        rho, w = Y[0][::-1], Y[1][::-1]
    else:
        z = zeta - h_ode
        rho, w = Y[0], Y[1]
    w = np.maximum(w, 0.0)
    return z, rho, w, J, h_ode


def _branch_roots(delta, h):
    """[(τ, branch)] with h(τ) = h."""
    hs, ts = _h_min(delta) if delta < 2.0 else (neutral_thickness(delta), math.inf)
    roots = []
    if h <= hs:
        return roots, hs

    def g(t):
        return float(_h_of_tau(delta, t)[0]) - h

    lo_edge = -_TAU_MAX
    hi_low = ts if math.isfinite(ts) else 60.0
    if g(lo_edge) < 0:
        raise ParameterError(
            f"h={h:g} is too large: the lower-branch surface value rho(0) would be below 1e-304 "
            f"(allowed h < {g(lo_edge) + h:.4g} for delta={delta:g})"
        )
    if math.isfinite(ts) or g(hi_low) < 0:
        t_low = optimize.brentq(g, lo_edge, hi_low, xtol=1e-13, rtol=1e-15)
        roots.append((t_low, "lower"))
    if math.isfinite(ts):
        hi_edge = _TAU_MAX if delta < 1.0 else 60.0  # δ ≥ 1: h(τ=60) = h_c to ~1e-50
        g_hi = g(hi_edge)
        if g_hi > 0:
            t_up = optimize.brentq(g, ts, hi_edge, xtol=1e-13, rtol=1e-15)
            roots.append((t_up, "upper"))
        elif delta < 1.0:
            raise ParameterError(
                f"h={h:g} is too large: the upper-branch surface value would be within 1e-304 of "
                f"its limit (allowed h < {g_hi + h:.4g} for delta={delta:g})"
            )
    return roots, hs


def stationary_profiles(delta, h, npts: int = 401, rtol: float = 1e-12):
    """All non-trivial stationary solutions of Eq. (op-eq1) on −h < z < 0,

        0 = ρ_zz + ρ(1−ρ)(ρ−δ),   ρ(−h) = 1,   ρ_z(0) = 0,

    with their flux J/μ = ∫_{−h}^0 z²(1−ρ) dz, Eq. (j), as a list of
    :class:`StationaryProfile` sorted by ρ(0) (the lower, stable branch first).

    Solutions are the roots ρ0 of h(ρ0) = h, Eq. (hmin) (up to two: for h_s < h < h_c
    resp. h > h_s for δ < 1 there are two; for δ > 1 and h > h_c only the lower one;
    for δ ≥ 2 one for h > h_c; none for h ≤ h_s). Only monotone profiles with 0 ≤ ρ ≤ 1
    are returned: for δ > 1 and h > 3h_c, orbits around the centre ρ = 1 that overshoot
    to ρ > 1 also satisfy the boundary conditions, but they are unphysical (ρ ≤ 1) and
    unstable. The trivial solution ρ ≡ 1 is not listed.

    Each profile is integrated as an initial-value problem (DOP853) from the end that
    does not lie near a saddle point, with 1−ρ as its own variable; J comes from the
    same integration. Allowed: δ > ½, 0 < h (and not so large that ρ(0) underflows).
    """
    delta = _check_delta_flow(delta)
    h = check_positive("h", h)
    if isinstance(npts, bool) or not isinstance(npts, (int, np.integer)) or npts < 3:
        raise ParameterError(f"npts must be an integer >= 3, got {npts!r}")
    rtol = check_range("rtol", rtol, 1e-13, 1e-4)
    roots, _ = _branch_roots(delta, h)
    out = []
    for tau, branch in roots:
        rho0, u0, R0 = (float(v[0]) for v in _surface(delta, np.array([tau])))
        from_top = branch == "lower" or delta >= 1.0
        z, rho, w, J, h_ode = _integrate(delta, h, rho0, u0, R0, from_top, rtol, npts)
        rtol2 = max(rtol / 100.0, 1e-13) if rtol > 1e-13 else 1e-11  # comparison run
        J2 = _integrate(delta, h, rho0, u0, R0, from_top, rtol2, 3)[3]
        err = abs(h_ode - h) / h + abs(J2 - J) / max(abs(J), 1e-300)
        out.append(
            StationaryProfile(
                z=z,
                rho=rho,
                one_minus_rho=w,
                rho_surface=rho0,
                flux_over_mu=J,
                stable=branch == "lower",
                h=h,
                branch=branch,
                error_estimate=err,
            )
        )
    out.sort(key=lambda p: p.rho_surface)
    return out


def flux_thickness_curve(delta, h_max: float = 20.0, n: int = 60, rtol: float = 1e-10):
    """Thickness h against flux J/μ of the stationary flows at fixed δ (Fig. h_j).

    Both branches of h(J), parametrised by the surface value ρ(0): h from Eq. (hmin),
    J/μ = ∫ z²(1−ρ) dz from Eq. (j). They meet at the fold h = h_s (where dJ/dh = 0).
    The lower branch (flow through the whole layer, larger J) is stable; the upper one
    (near-surface flow) is unstable at fixed h (Sec. III A). For ½ < δ < 1 the upper
    branch tends, as h → ∞, to the deep-layer flux of Eq. (dip) (`deep_flux`); for
    1 < δ < 2 it ends at (h_c, J=0) where it bifurcates from ρ ≡ 1; for δ ≥ 2 there is a
    single branch from (h_c, 0).

    Returns a dict with ``delta``, ``h_s``, ``flux_s`` (J/μ at the fold), ``h_c``
    (None for δ ≤ 1), ``deep_flux`` (None for δ ≥ 1), and per branch ``lower``/``upper``
    dicts of arrays ``h``, ``flux_over_mu``, ``rho_surface`` (ordered from the fold
    outward). Allowed: δ > ½; h_s < h_max ≤ 200; 5 ≤ n ≤ 2000.
    """
    delta = _check_delta_flow(delta)
    h_max = check_range("h_max", h_max, 0.0, 200.0, low_inclusive=False)
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 5 <= n <= 2000:
        raise ParameterError(f"n must be an integer in [5, 2000], got {n!r}")
    rtol = check_range("rtol", rtol, 1e-13, 1e-4)
    if delta < 2.0:
        hs, ts = _h_min(delta)
    else:
        hs, ts = neutral_thickness(delta), math.inf
    if h_max <= hs * (1 + 1e-9):
        raise ParameterError(f"h_max={h_max:g} must exceed h_s={hs:.6g} for delta={delta:g}")
    hc = neutral_thickness(delta) if delta > 1.0 else None

    def g(t):
        return float(_h_of_tau(delta, t)[0]) - h_max

    def branch(taus):
        hh, jj, rr = [], [], []
        for t in taus:
            rho0, u0, R0 = (float(v[0]) for v in _surface(delta, np.array([t])))
            hq = float(_h_of_tau(delta, t)[0])
            from_top = t <= ts or delta >= 1.0
            J = _integrate(delta, hq, rho0, u0, R0, from_top, rtol, 3)[3]
            hh.append(hq), jj.append(J), rr.append(rho0)
        return {"h": np.array(hh), "flux_over_mu": np.array(jj), "rho_surface": np.array(rr)}

    t_fold = ts if math.isfinite(ts) else 10.0  # δ ≥ 2: start where 1−ρ0 ~ 5e-5
    t_lo = optimize.brentq(g, -_TAU_MAX, t_fold, xtol=1e-10) if g(-_TAU_MAX) > 0 else -_TAU_MAX
    lower = branch(np.linspace(t_fold, t_lo, n))
    upper = None
    if delta < 1.0:
        t_hi = optimize.brentq(g, ts, _TAU_MAX, xtol=1e-10)
        upper = branch(np.linspace(ts, t_hi, n))
    elif math.isfinite(ts):  # 1 ≤ δ < 2: up to the bifurcation point (h_c, 0)
        upper = branch(np.linspace(ts, ts + 10.0, n))  # 1−ρ0 shrinks by e^-10
    if upper is not None and hc is not None:
        for key, val in (("h", hc), ("flux_over_mu", 0.0), ("rho_surface", 1.0)):
            upper[key] = np.append(upper[key], val)
    if not math.isfinite(ts):  # δ ≥ 2: the single branch starts at (h_c, 0)
        for key, val in (("h", hc), ("flux_over_mu", 0.0), ("rho_surface", 1.0)):
            lower[key] = np.insert(lower[key], 0, val)
    return {
        "delta": delta,
        "h_s": hs,
        "flux_s": float(lower["flux_over_mu"][0]),
        "h_c": hc,
        "deep_flux": deep_layer_flux(delta) if delta < 1.0 else None,
        "lower": lower,
        "upper": upper,
    }


def _upper_flux(delta, h, rtol=1e-12):
    """J/μ of the upper-branch stationary flow (δ < 1) of thickness h."""
    hs, ts = _h_min(delta)
    if h <= hs:
        raise ParameterError(
            f"h={h:g} is below h_s={hs:.6g}: no stationary flow at delta={delta:g}"
        )
    t_up = optimize.brentq(
        lambda t: float(_h_of_tau(delta, t)[0]) - h, ts, _TAU_MAX, xtol=1e-13, rtol=1e-15
    )
    rho0, u0, R0 = (float(v[0]) for v in _surface(delta, np.array([t_up])))
    return _integrate(delta, h, rho0, u0, R0, False, rtol, 3)[3]


def flux_envelope(delta, eta: float = 1e-4):
    """Tangent point (h_e, J_e/μ) of the upper branch h(J) at this δ with the envelope
    of the family of curves h(J; δ), i.e. where ∂J(h, δ)/∂δ = 0 at fixed h (thick line
    of Fig. h_j). Above it (h > h_e, ∂J/∂δ > 0) the near-surface flow is stable against
    slope perturbations, ∂tδ1 = β (∂J/∂δ) ∂x²δ1; below it, it is not (Sec. III A).

    ∂J/∂δ by central differences of step `eta` (J integrated to rtol 1e-12), the root in
    h by Brent's method between 1.05 h_s (∂J/∂δ < 0) and h = 200, where ∂J/∂δ equals the
    deep-layer derivative to e^{−200/d_s}. Exists for δ_c < δ < 1 (δ_c of
    `deep_layer_critical_flux`; for δ < δ_c the whole upper branch has ∂J/∂δ < 0).
    Returns (h_e, J_e/μ, error estimate of h_e from steps eta and 2 eta).
    """
    _, dc = deep_layer_critical_flux()
    delta = check_range(
        "delta",
        delta,
        dc,
        1.0,
        low_inclusive=False,
        high_inclusive=False,
        why="the envelope touches the upper branches only for delta_c<delta<1",
    )
    eta = check_range("eta", eta, 1e-7, 1e-2)
    eta = min(eta, 0.25 * (delta - dc), 0.25 * (1.0 - delta))

    def dJ(h, e):
        return (_upper_flux(delta + e, h) - _upper_flux(delta - e, h)) / (2 * e)

    lo = 1.05 * _h_min(delta + eta)[0] if delta + eta < 1 else 1.05 * _h_min(delta)[0]
    lo = max(lo, 1.05 * _h_min(delta - eta)[0])
    hi = 200.0
    if not (dJ(lo, eta) < 0 < dJ(hi, eta)):
        raise ParameterError(
            f"delta={delta:g}: no envelope point found for h in [{lo:.4g}, {hi:g}] "
            "(delta too close to delta_c or to 1)"
        )
    h_e = optimize.brentq(lambda h: dJ(h, eta), lo, hi, xtol=1e-7)
    h_e2 = optimize.brentq(lambda h: dJ(h, 2 * eta), 0.95 * h_e, 1.05 * h_e, xtol=1e-7)
    return h_e, _upper_flux(delta, h_e), abs(h_e2 - h_e) / 3.0


# --------------------------------------------------------------------------------------
# the infinitely deep layer, Eq. (dip)
def _check_delta_deep(delta):
    return _check_array(
        "delta",
        delta,
        0.5,
        1.0,
        low_inclusive=False,
        high_inclusive=False,
        why="the deep-layer solution Eq. (dip) exists only for 1/2<delta<1",
    )


def _deep_consts(d):
    A = np.sqrt((d + 1.0) * (d - 0.5))
    B = 2.0 - d
    k = np.sqrt(1.0 - d)
    return A, B, k


def deep_layer_profile(z, delta, complement: bool = False):
    """Order parameter of the infinitely deep layer, Eq. (dip):

        ρ = [√((δ+1)(δ−½)) cosh(z√(1−δ)) + 2δ − 1] / [√((δ+1)(δ−½)) cosh(z√(1−δ)) + 2 − δ],

    the separatrix of the saddle ρ=1 with ρ_z(0) = 0, ρ(−∞) = 1. Evaluated in terms of
    E = exp(−√(1−δ)|z|) (no overflow); with ``complement=True`` it returns
    1 − ρ = 6(1−δ)E / [√((δ+1)(δ−½))(1+E²) + 2(2−δ)E] directly (no cancellation in the
    exponentially small tail). Allowed: ½ < δ < 1 (scalar), z ≤ 0 (array).
    """
    delta = float(_check_delta_deep(delta)[0])
    zz, sc = _check_array(
        "z", z, -math.inf, 0.0, why="the layer is z<=0 with the free surface at z=0"
    )
    A, B, k = _deep_consts(delta)
    E = np.exp(-k * np.abs(zz))
    den = A * (1.0 + E * E) + 2.0 * B * E
    if complement:
        val = 6.0 * (1.0 - delta) * E / den
    else:
        val = (A * (1.0 + E * E) + 2.0 * (2.0 * delta - 1.0) * E) / den
    return _out(val, sc)


def _deep_tau(d):
    A, B, k = _deep_consts(d)
    # τ = arccosh(B/A), written as 2 artanh(√((B−A)/(B+A))) with B²−A² = 9(1−δ)/2
    return 2.0 * np.arctanh(3.0 * k / (SQRT2 * (A + B)))


def _deep_flux(d):
    t = _deep_tau(d)
    return SQRT2 * t * (math.pi**2 + t * t) / (3.0 * (1.0 - d))


def deep_layer_flux(delta):
    """Flux J/μ = ∫_{−∞}^0 z²(1−ρ) dz of the deep layer, Eqs. (j) and (dip).

    Closed form (from ∫_0^∞ x² dx/(cosh x + cosh t) = t(π²+t²)/(3 sinh t)):

        J/μ = √2 t (π² + t²) / (3(1−δ)),   t = arccosh[(2−δ)/√((δ+1)(δ−½))],

    (and ∫(1−ρ)dz = √2 t, paper-notes). J ∝ |ln(δ−½)|³ for δ → ½⁺ and ∝ 1/√(1−δ) for
    δ → 1⁻ (Eq. jvsd). Allowed: ½ < δ < 1; accepts arrays.
    """
    d, sc = _check_delta_deep(delta)
    return _out(_deep_flux(d), sc)


@lru_cache(maxsize=1)
def deep_layer_critical_flux():
    """Minimum flux (J_c/μ, δ_c) of the deep-layer solution Eq. (dip): below J_c no
    stationary deep flow exists (Sec. III A, inset of Fig. h_j); the branch δ > δ_c
    (dJ/dδ > 0) is the stable one. δ_c = 0.7283… (paper-notes item 10). dJ/dδ = 0 is solved
    with a complex-step derivative (exact to round-off) and Brent's method.
    """
    hstep = 1e-30

    def dJ(d):
        return float(np.imag(_deep_flux(complex(d, hstep))) / hstep)

    dc = optimize.brentq(dJ, 0.6, 0.9, xtol=1e-15, rtol=1e-15)
    return float(_deep_flux(dc)), float(dc)


def decay_length(delta):
    """Decay length d_s = 1/√(1−δ) of 1 − ρ (and, up to an algebraic prefactor, of the
    velocity) into the solid, from the linearisation of Eq. (op-eq1) about ρ = 1
    (Sec. III A; the velocity tail is ∝ (1+|z|/d_s) e^{−|z|/d_s}, paper-notes item 10).
    Allowed: ½ < δ < 1 (the deep-layer flow, Eq. dip); accepts arrays.
    """
    d, sc = _check_delta_deep(delta)
    return _out(1.0 / np.sqrt(1.0 - d), sc)


# --------------------------------------------------------------------------------------
# velocity, Eq. (vel)
def velocity_profile(z, rho, mu, *, one_minus_rho=None):
    """Downhill velocity of a stationary flow from Eq. (vel):

        ∂v_x/∂z = −μ (1−ρ) z,   v_x = 0 at the lowest z (no slip at the bottom),

    i.e. v_x(z) = μ ∫_{z_min}^{z} (1−ρ(z')) |z'| dz' for z ≤ 0, for any sampled ρ(z)
    (a stationary profile on −h<z<0, or a deep layer sampled from a depth where 1−ρ is
    negligible — that depth then acts as −∞). Integrated with the cumulative Simpson
    rule (error O(dz⁴) for smooth ρ). Pass ``one_minus_rho`` instead of ``rho`` (rho may
    then be None) to avoid cancellation where ρ ≈ 1.

    Args:
        z: strictly increasing sample points, z ≤ 0, at least 3
        rho: ρ(z), same shape, values in [0, 1]
        mu: μ = g sin φ / η > 0
    """
    zz = np.asarray(z, dtype=float) if np.asarray(z).dtype.kind in "iuf" else None
    if zz is None or zz.ndim != 1 or zz.size < 3:
        raise ParameterError(f"z must be a 1D array of at least 3 real numbers, got {z!r}")
    if not np.all(np.isfinite(zz)) or np.any(np.diff(zz) <= 0):
        raise ParameterError("z must be finite and strictly increasing (bottom first)")
    if np.any(zz > 1e-12 * max(1.0, abs(zz[0]))):
        raise ParameterError(f"z must be <= 0 (free surface at z=0), got max(z)={zz.max():g}")
    mu = check_positive("mu", mu)
    if one_minus_rho is not None:
        w = np.asarray(one_minus_rho, dtype=float)
        name = "one_minus_rho"
    else:
        if rho is None:
            raise ParameterError("give rho or one_minus_rho")
        w = 1.0 - np.asarray(rho, dtype=float)
        name = "rho"
    if w.shape != zz.shape:
        raise ParameterError(f"{name} must have the shape of z {zz.shape}, got {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < -1e-12) or np.any(w > 1 + 1e-12):
        raise ParameterError(f"{name} must be finite with 0 <= rho <= 1")
    integrand = -mu * w * zz
    return integrate.cumulative_simpson(integrand, x=zz, initial=0.0)
