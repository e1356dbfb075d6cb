"""Shallow-chute theory: uphill fronts, the triangular/uphill transition line, the
velocity gap (Sec. III C–D and Appendices B–C of Aranson & Tsimring 2002).

Corrections of ``docs/paper-notes.md`` used here:

* item 5: Eq. (frnt0) and App. C use, under the name A∞, the *middle* root
  A2 = A3/2 of λ + cA − ¾A² = 0; Eq. (A_infty) is the larger root A3 (far field).
  :func:`uphill_front_amplitude` returns A3 by default (``root="middle"`` gives A2); the
  App. C coefficients a1, a2, a3 are evaluated with A2.
* item 6: App. C is valid only for √α·h0² ≪ 1 (:func:`velocity_gap_small_alpha` reports
  this parameter and refuses values above ``max_validity`` unless told otherwise).
* item 7: Eq. (int6) is solved on the lower (stable, smaller ρ(0)) branch; its large-h
  form is h ≈ 1/(√2 ε) + (1/√2) ln(1/ε) + O(1), ε = δ − ½ (not Eq. estB).
* item 8: Eq. (hd) (printed with a stray ".") has a real solution only for
  δ > 0.5535…; it agrees with Eq. (int6) within 1 % only for δ ≳ 0.7.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import integrate, optimize

from ..closures import growth_rate, quadratic_coefficient
from ..errors import ParameterError, check_positive, check_range

__all__ = [
    "uphill_front_amplitude",
    "transition_thickness",
    "transition_delta_single_mode",
    "single_mode_front_profile",
    "velocity_gap_small_alpha",
    "HD_DELTA_MIN",
    "INT6_DELTA_MIN",
]

_C2 = (2.0 / 3.0) * (16.0 / (9.0 * math.pi)) ** 2  # coefficient of (2−δ)² in Eq. (cond0)


def uphill_front_amplitude(delta: float, h0: float, root: str = "upper") -> float:
    """Far-field amplitude of the uphill front, Eq. (A_infty).

    The nonzero roots of λ(h0, δ) + c A − ¾A² = 0 (c = 8(2−δ)/(3π), Eq. A1) are
    A = 16(2−δ)/(9π) ± √[(16(2−δ)/(9π))² + (4/3)λ]. ``root="upper"`` (default) is Eq.
    (A_infty), the stable fluidized state A3; ``root="middle"`` is A2, the quantity that
    Eq. (frnt0) and Appendix C call A∞ (paper-notes item 5).

    Raises ParameterError if no fluidized state exists (negative discriminant, i.e. h0
    below the single-mode existence limit), or for the middle root if λ > 0 (then A2 < 0).
    """
    delta = check_range("delta", delta, -10.0, 10.0)
    h0 = check_positive("h0", h0)
    if root not in ("upper", "middle"):
        raise ParameterError(f"root must be 'upper' or 'middle', got {root!r}")
    b = 2.0 / 3.0 * float(quadratic_coefficient(delta))  # 16(2−δ)/(9π)
    lam = float(growth_rate(h0, delta))
    disc = b * b + 4.0 / 3.0 * lam
    if disc < 0.0:
        raise ParameterError(
            f"no fluidized single-mode state for delta={delta:g}, h0={h0:g}: the discriminant "
            f"(16(2-δ)/9π)² + 4λ/3 = {disc:g} < 0 (h0 is below the existence limit)"
        )
    if root == "upper":
        return b + math.sqrt(disc)
    a2 = b - math.sqrt(disc)
    if a2 < 0.0:
        raise ParameterError(
            f"the middle root is negative for delta={delta:g}, h0={h0:g} "
            f"(λ={lam:g} > 0: the static layer is linearly unstable)"
        )
    return a2


HD_DELTA_MIN = float(
    # smallest δ with a real Eq. (hd): δ − 1 + C2 (2−δ)² = 0, the root below 2
    ((4 * _C2 - 1) + math.sqrt((4 * _C2 - 1) ** 2 - 4 * _C2 * (4 * _C2 - 1))) / (2 * _C2)
)


def transition_delta_single_mode(h0: float) -> float:
    """δ*(h0) on the α → 0 transition line of the single-mode model, Eq. (cond0).

    Solves δ − 1 − π²/(4h0²) + (2/3)(16(2−δ)/(9π))² = 0 for δ (the root below 2); the
    inverse of :func:`transition_thickness` with ``method="single-mode"``.
    """
    h0 = check_positive("h0", h0)
    # C2 δ² − (4C2 − 1) δ + (4C2 − 1 − π²/(4h0²)) = 0
    a, b, c = _C2, -(4 * _C2 - 1), 4 * _C2 - 1 - math.pi**2 / (4 * h0 * h0)
    disc = b * b - 4 * a * c
    return float((-b + math.sqrt(disc)) / (2 * a))


def single_mode_front_profile(x, delta: float, h0: float) -> np.ndarray:
    """Stationary (V = 0) front of Eq. (A1) on the line (cond0), Eq. (frnt0) corrected
    (paper-notes item 5): A0 = A2 [1 + tanh(√(3/8) A2 x)], A2 = A3/2."""
    a2 = uphill_front_amplitude(delta, h0, root="middle")
    return a2 * (1.0 + np.tanh(math.sqrt(3.0 / 8.0) * a2 * np.asarray(x, float)))


# --- Eq. (int6): the infinite-viscosity transition line --------------------------------


def _U(rho, delta):
    return 0.5 * rho**4 - 2.0 / 3.0 * (delta + 1.0) * rho**3 + delta * rho**2


def _int_h_and_I(rho0: float, delta: float, parts: str = "hI") -> tuple[float, float]:
    """h(ρ0) = ∫_{ρ0}^1 dρ/√(U−C) (Eq. hmin without the min) and the left side of Eq.
    (int6), I = ∫ (2U − C − U(1)) dz = ∫_{ρ0}^1 (2U − C − U(1))/√(U−C) dρ, C = U(ρ0);
    `parts` "h" or "I" computes only that one (the other is NaN).

    Substituting ρ = ρ0 cosh s and factoring U(ρ) − U(ρ0) = (ρ−ρ0) Q(ρ, ρ0) gives the
    smooth integrand √(2ρ0) cosh(s/2)/√Q on [0, arccosh(1/ρ0)], accurate also for the
    exponentially small ρ0 of thick layers (δ → 1/2)."""
    C = _U(rho0, delta)
    U1 = _U(1.0, delta)
    s_max = math.acosh(1.0 / rho0)
    pref = math.sqrt(2.0 * rho0)
    a = 2.0 / 3.0 * (delta + 1.0)

    def fh(s):
        r = rho0 * math.cosh(s)
        Q = (
            delta * (r + rho0)
            - a * (r * r + r * rho0 + rho0 * rho0)
            + 0.5 * (r + rho0) * (r * r + rho0 * rho0)
        )
        return pref * math.cosh(0.5 * s) / math.sqrt(Q)

    def fI(s):
        r = rho0 * math.cosh(s)
        return fh(s) * (2.0 * _U(r, delta) - C - U1)

    kw = dict(epsabs=1e-12, epsrel=1e-11, limit=400)
    h = integrate.quad(fh, 0.0, s_max, **kw)[0] if "h" in parts else math.nan
    I = integrate.quad(fI, 0.0, s_max, **kw)[0] if "I" in parts else math.nan
    return h, I


def _rho0_range(delta: float) -> tuple[float, float]:
    """Admissible surface values ρ0: U(ρ) > U(ρ0) on (ρ0, 1]."""
    if delta >= 1.0:
        return 0.0, 1.0
    # 1/2 < δ < 1: U rises on (0, δ) and falls on (δ, 1): need U(ρ0) < U(1), ρ0 < δ
    U1 = _U(1.0, delta)
    rc = optimize.brentq(lambda r: _U(r, delta) - U1, 1e-12, delta, xtol=1e-15)
    return 0.0, rc


def _transition_int6(delta: float) -> float:
    lo, hi = _rho0_range(delta)
    # the minimum of h(ρ0) (h_s) separates the lower (small ρ0, stable) and upper branches
    res = optimize.minimize_scalar(
        lambda q: _int_h_and_I(10.0**q, delta, "h")[0],
        bounds=(-6.0, math.log10(hi * (1 - 1e-9))),
        method="bounded",
        options={"xatol": 1e-9},
    )
    q_min = float(res.x)

    def I_of(q):
        return _int_h_and_I(10.0**q, delta, "I")[1]

    # the root of I on the lower branch nearest to h_s: the last sign change on a grid of
    # 141 points in log10 ρ0 from −280 to q_min, scanned down from q_min (the root is
    # usually within a few points of it; near δ = ½ it lies at ρ0 ~ 1e-280)
    qs = np.linspace(-280.0, q_min, 141)
    k, upper = None, I_of(qs[-1])
    for j in range(len(qs) - 2, -1, -1):
        lower = I_of(qs[j])
        if np.sign(lower) * np.sign(upper) <= 0:
            k = j
            break
        upper = lower
    if k is None:
        raise ParameterError(f"Eq. (int6) has no root on the lower branch for delta={delta:g}")
    q = optimize.brentq(I_of, qs[k], qs[k + 1], xtol=1e-13)
    return _int_h_and_I(10.0**q, delta, "h")[0]


INT6_DELTA_MIN = 0.501  # smallest δ for Eq. (int6) here (ρ(0) ~ 1e-280 at h ≈ 700)


def transition_thickness(delta: float, method: str = "infinite-viscosity") -> float:
    """Layer thickness h on the α → 0 triangular/uphill transition line at slope δ.

    method:
        ``"infinite-viscosity"``: Eq. (int6) of Appendix B (solvability of a V = 0 front
            of the full order-parameter equation, h constant), on the lower branch
            (paper-notes item 7). Computed for 0.501 <= δ < 2 (h up to ≈ 700).
        ``"single-mode"``: Eq. (hd), h = (π/2)/√(δ − 1 + (2/3)(16(2−δ)/(9π))²), real only
            for δ > HD_DELTA_MIN ≈ 0.5535 (paper-notes item 8).
    """
    if method == "single-mode":
        delta = check_range(
            "delta",
            delta,
            HD_DELTA_MIN,
            2.0,
            low_inclusive=False,
            why="Eq. (hd) has a real solution only there",
        )
        return float(math.pi / 2 / math.sqrt(delta - 1 + _C2 * (2 - delta) ** 2))
    if method == "infinite-viscosity":
        delta = check_range(
            "delta",
            delta,
            INT6_DELTA_MIN,
            2.0,
            high_inclusive=False,
            why="V = 0 fronts exist for δ > 1/2; below 0.501 (h > 700) the "
            "surface value ρ(0) underflows: use h ≈ 1/(√2 ε) + ln(1/ε)/√2 "
            "+ 1.93, ε = δ − 1/2",
        )
        return float(_transition_int6(delta))
    raise ParameterError(f"method must be 'infinite-viscosity' or 'single-mode', got {method!r}")


# --- Appendix C: the small-α velocity gap ------------------------------------------------


def velocity_gap_small_alpha(
    alpha: float,
    beta: float,
    h0: float,
    delta: float | None = None,
    *,
    max_validity: float = 0.3,
    check_validity: bool = True,
) -> dict:
    """Uphill front speed for small α, Appendix C, Eqs. (V4), (v5), (delta3).

    With δ* = δ*(h0) from Eq. (cond0) (:func:`transition_delta_single_mode`) and, per
    paper-notes item 5, A2 = A3/2 in the closed forms
    a1 = √(2/3) A2³,  a2 = A2³ (4π²/3 + 16β√6 h0³ A2²/(15π) − β√6 h0³ A2/3),
    a3 = 2A2² − 64 A2³/(9π),  d1 = a3/a1,  d2 = a2/a1:
    V² − δ̃ d1 V + α d2 = 0 (δ̃ = δ − δ*), so the cutoff speed is V0 = √(α d2) at
    δ_threshold = δ* + 2√(α d2)/d1, and above it V = d1δ̃/2 + √((d1δ̃)²/4 − α d2).

    Validity (paper-notes item 6): the expansion needs √α·h0² ≪ 1; returned as
    ``validity_parameter`` and, with `check_validity`, values above `max_validity` raise
    ParameterError (at the paper's α=0.05, h0=5.5 it is 6.8: use simulations there).

    Returns a dict with delta_star, A2, a1, a2, a3, d1, d2, V0, delta_threshold,
    validity_parameter and, if `delta` is given, V (NaN below the threshold).
    """
    alpha = check_positive("alpha", alpha)
    beta = check_positive("beta", beta, allow_zero=True)
    h0 = check_positive("h0", h0)
    validity = math.sqrt(alpha) * h0**2
    if check_validity and validity > max_validity:
        raise ParameterError(
            f"App. C needs sqrt(alpha)*h0**2 << 1; got {validity:.3g} > {max_validity:g} "
            f"(alpha={alpha:g}, h0={h0:g}); the small-alpha expansion does not apply"
        )
    ds = transition_delta_single_mode(h0)
    A2 = uphill_front_amplitude(ds, h0, root="middle")
    s6 = math.sqrt(6.0)
    a1 = math.sqrt(2.0 / 3.0) * A2**3
    a2 = A2**3 * (
        4 * math.pi**2 / 3
        + 16 * beta * s6 * h0**3 * A2**2 / (15 * math.pi)
        - beta * s6 * h0**3 * A2 / 3
    )
    a3 = 2 * A2**2 - 64 * A2**3 / (9 * math.pi)
    d1, d2 = a3 / a1, a2 / a1
    out = {
        "delta_star": ds,
        "A2": A2,
        "a1": a1,
        "a2": a2,
        "a3": a3,
        "d1": d1,
        "d2": d2,
        "validity_parameter": validity,
    }
    if d2 > 0:
        out["V0"] = math.sqrt(alpha * d2)
        out["delta_threshold"] = ds + 2 * math.sqrt(alpha * d2) / d1
    else:  # no gap: the solvability condition has a real root for every δ̃
        out["V0"] = 0.0
        out["delta_threshold"] = ds
    if delta is not None:
        delta = check_range("delta", delta, -10, 10)
        dt_ = delta - ds
        disc = (d1 * dt_) ** 2 / 4 - alpha * d2
        out["V"] = d1 * dt_ / 2 + math.sqrt(disc) if disc >= 0 and d1 * dt_ > 0 else math.nan
    return out
