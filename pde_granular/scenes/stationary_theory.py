"""Scenes of the stationary chute theory (Sec. III A); no time integration.

stability-diagram  h_c(δ) (Eq. stab1) and the existence limit h_s(δ) (Eq. hmin), Fig. stab
flux-thickness     h(J/μ) at several δ with the fold line, inset δ(J) of the deep layer,
                   Fig. h_j
velocity-profile   v(z)/v(0) of the deep layer (Eqs. dip, vel) and its exponential tail,
                   theoretical curves of Fig. nasuno
"""

from __future__ import annotations

import math
import os
import warnings

import numpy as np
from scipy import integrate, optimize

os.environ.setdefault("MPLBACKEND", "Agg")

from ..analysis import attach_checks, check  # noqa: E402
from ..analysis.richardson import richardson_three_level  # noqa: E402
from ..errors import ParameterError  # noqa: E402
from ..theory import stationary as st  # noqa: E402
from .registry import CoveragePoint, Limit, scene  # noqa: E402

EPS = np.finfo(float).eps


def _h_reference(delta, tau):
    """Independent h(ρ0) of Eq. (hmin) (see :func:`_h_reference_with_error`)."""
    return _h_reference_with_error(delta, tau)[0]


def _plain_integrand(delta, rho0, u0):
    """f(s) with h = ∫_0^1 f ds: the plainly written integrand of Eq. (hmin), polynomial
    division Q = (P(ρ)−P(ρ0))/(ρ−ρ0) and ρ = ρ0 + (1−ρ0)s² (no factorisation)."""
    a = -2.0 * (delta + 1.0) / 3.0
    # ρ(s) reaches exactly 1 at s = 1 when ρ0 > ½ (ρ0 + u0 may differ from 1 by an ulp,
    # which shifts the end point: ~ulp/√ΔP, large where ΔP is small, δ → 2 with ρ0 → 1)
    near_one = rho0 > 0.5

    def f(s):
        r = 1.0 - u0 * (1.0 - s * s) if near_one else rho0 + u0 * s * s
        Q = (
            0.5 * (r**3 + r * r * rho0 + r * rho0**2 + rho0**3)
            + a * (r * r + r * rho0 + rho0**2)
            + delta * (r + rho0)
        )
        return 2.0 * math.sqrt(u0 / Q)

    return f


def _h_reference_with_error(delta, tau):
    """(h, its error) at the logit surface coordinate τ, independent of the package's
    quadrature: SciPy's adaptive `quad` on the plain integrand with break points at the
    saddle peaks. Near ρ = 1 the plain Q is a difference of O(1) terms equal to
    ΔP = P(1) − P(ρ0) → (δ−½)/3, so its round-off is ~ε/ΔP: the error is quad's own
    estimate plus 50 ε h/ΔP. Where that exceeds 1e-11 h (ΔP ≲ 1e-3) the reference is
    mpmath's tanh-sinh quadrature at 30 digits (error: its own estimate, at least 1e-14 h).
    (Measured at δ = ½+1e-6: quad is off by 1.4e-10 while it claims 1.6e-11.)"""
    rho0, u0, _ = (float(v[0]) for v in st._surface(delta, np.array([tau])))
    dP = (delta - 0.5) / 3.0 - (
        0.5 * rho0**4 - 2.0 * (delta + 1.0) * rho0**3 / 3.0 + delta * rho0**2
    )
    h_guess = float(st._h_of_tau(delta, np.array([tau]))[0])
    roundoff = 50.0 * EPS * h_guess / max(abs(dP), 1e-300)
    if roundoff > 1e-11 * h_guess:
        import mpmath as mp

        with mp.workdps(30):
            d = mp.mpf(delta)
            # ρ0 + (1−ρ0) = 1 exactly: the more precise of the two defines the other
            if rho0 > 0.5:
                u = mp.mpf(u0)
                r0 = 1 - u
            else:
                r0 = mp.mpf(rho0)
                u = 1 - r0

            def Q(r):
                return (
                    (r**3 + r * r * r0 + r * r0 * r0 + r0**3) / 2
                    - 2 * (d + 1) / 3 * (r * r + r * r0 + r0 * r0)
                    + d * (r + r0)
                )

            pts = [
                mp.mpf(x)
                for x in (
                    "1e-6",
                    "1e-5",
                    "1e-4",
                    "1e-3",
                    "0.01",
                    "0.1",
                    "0.5",
                    "0.9",
                    "0.99",
                    "0.999",
                    "0.9999",
                )
            ]
            val, err = mp.quad(
                lambda s: 2 * mp.sqrt(u) / mp.sqrt(Q(r0 + u * s * s)), [0, *pts, 1], error=True
            )
        return float(val), max(float(err), 1e-14 * float(val))
    f = _plain_integrand(delta, rho0, u0)
    pts = sorted(
        {min(max(x, 1e-12), 1 - 1e-12) for x in (1e-6, 1e-4, 1e-2, 0.5, 1 - 1e-2, 1 - 1e-4)}
    )
    with warnings.catch_warnings():  # quad flags round-off at epsrel=1e-13; result checked
        warnings.simplefilter("ignore", integrate.IntegrationWarning)  # against mpmath
        val, qerr = integrate.quad(f, 0.0, 1.0, points=pts, epsabs=0.0, epsrel=1e-13, limit=500)
    return val, qerr + roundoff


def _flux_reference_with_error(delta, tau):
    """(J/μ, its error) of the stationary profile with surface coordinate τ, independent of
    the package's ODE integration: J = ∫_0^1 ζ(s)²(1−ρ(s)) f(s) ds with the depth
    ζ(s) = ∫_0^s f, f the plain integrand of Eq. (hmin) (nested adaptive `quad`).
    Error: quad's estimates plus the round-off bound of the plain integrand (as
    :func:`_h_reference_with_error`); for δ−½ ≲ 1e-3 that bound is large and honest."""
    rho0, u0, _ = (float(v[0]) for v in st._surface(delta, np.array([tau])))
    f = _plain_integrand(delta, rho0, u0)
    dP = (delta - 0.5) / 3.0 - (
        0.5 * rho0**4 - 2.0 * (delta + 1.0) * rho0**3 / 3.0 + delta * rho0**2
    )
    pts = sorted(
        {min(max(x, 1e-12), 1 - 1e-12) for x in (1e-6, 1e-4, 1e-2, 0.5, 1 - 1e-2, 1 - 1e-4)}
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        inner_err = [0.0]

        def depth(s):
            v, e = integrate.quad(
                f,
                0.0,
                s,
                points=[x for x in pts if x < s] or None,
                epsabs=0.0,
                epsrel=1e-12,
                limit=200,
            )
            inner_err[0] = max(inner_err[0], e / max(v, 1e-300))
            return v

        J, qerr = integrate.quad(
            lambda s: depth(s) ** 2 * u0 * (1.0 - s * s) * f(s),
            0.0,
            1.0,
            points=pts,
            epsabs=0.0,
            epsrel=1e-11,
            limit=200,
        )
    rel = 2.0 * inner_err[0] + 100.0 * EPS / max(abs(dP), 1e-300)
    return J, qerr + rel * abs(J)


def _log_law_constant():
    """C in h_s = −√2 ln(δ−½) + C + O(√(δ−½)), Richardson-extrapolated from
    ε = 1e-10 and 1e-12 (the correction is ∝ √ε, measured)."""
    d1, d2 = 0.5 + 1e-10, 0.5 + 1e-12
    e1, e2 = d1 - 0.5, d2 - 0.5  # exact in floating point (not 1e-10, 1e-12)
    c1 = st.existence_thickness(d1) + SQ2 * math.log(e1)
    c2 = st.existence_thickness(d2) + SQ2 * math.log(e2)
    r = math.sqrt(e1 / e2)
    return (r * c2 - c1) / (r - 1.0), abs(c2 - c1) / (r - 1.0)


SQ2 = math.sqrt(2.0)


# --------------------------------------------------------------------------------------
@scene(
    "stability-diagram",
    "h_c(δ) (Eq. stab1) and existence limit h_s(δ) (Eq. hmin) of chute flows",
    defaults=dict(
        delta_max=3.0,
        n_delta=200,
        check_deltas=[0.500001, 0.51, 0.6, 0.75, 0.9, 0.999999, 1.3, 1.9],
    ),
    quick=dict(n_delta=60),
    time_dependent=False,
    figure="Fig. stab",
    caption="Stability diagram. Dashed line shows neutral curve (stab1), "
    "solid line shows the existence limit of fluidized state (hmin).",
    paper="h_c = π/(2√(δ−1)); h_s → h_c for large δ (exactly for δ ≥ 2, paper-notes); "
    "h_s = −√2 log(δ−1/2) + const for δ → 1/2; bistable band h_s < h < h_c",
    limits=dict(
        delta_max=Limit(1.0, 100.0, low_inclusive=False, why="upper end of the δ axis"),
        n_delta=Limit(10, 5000, integer=True, why="points on the δ axis"),
        check_deltas=Limit(
            0.5,
            2.0,
            low_inclusive=False,
            high_inclusive=False,
            why="h_s is a minimum over ρ(0) for ½ < δ < 2 (= h_c above)",
        ),
    ),
    coverage=[
        CoveragePoint(dict(check_deltas=[0.500001, 0.51]), floor=1e-11, label="delta->1/2"),
        CoveragePoint(dict(check_deltas=[0.999999, 1.000001]), floor=1e-11, label="delta->1"),
        CoveragePoint(
            dict(check_deltas=[0.75, 1.3, 1.999]), floor=1e-11, label="delta=0.75,1.3,1.999"
        ),
    ],
)
def stability_diagram(p, ctx):
    """h_s(δ), h_c(δ); verdicts: h_s at `check_deltas` against the independent quadrature
    (:func:`_h_reference_with_error`), with the package's own estimate (Gauss–Legendre
    32×4 against 48×8 nodes at the minimiser, plus round-off)."""
    dmax = p["delta_max"]
    n = int(p["n_delta"])
    check_deltas = [float(d) for d in np.atleast_1d(p["check_deltas"])]
    if not 1 <= len(check_deltas) <= 20:
        raise ParameterError(f"check_deltas: give 1 to 20 values, got {len(check_deltas)}")
    n1 = n // 2
    delta = np.concatenate(
        [0.5 + np.geomspace(1e-4, 0.5, n1, endpoint=False), np.linspace(1.0, dmax, n - n1)]
    )
    h_s = st.existence_thickness(delta)
    h_c = np.full_like(delta, np.nan)
    h_c[delta > 1] = st.neutral_thickness(delta[delta > 1])
    C, C_err = _log_law_constant()
    recs, rel = [], []
    for d in check_deltas:
        hs, ts = st._h_min(d)
        h_fine = float(st._h_of_tau(d, np.array([ts]), n=48, panels=8)[0])
        err = abs(h_fine - hs) + 8.0 * EPS * hs
        ref, ref_err = _h_reference_with_error(d, ts)
        recs.append(
            check(
                f"h_s(delta={d:.7g})",
                hs,
                ref,
                err,
                reference_error=ref_err,
                source="independent quadrature of Eq. (hmin) (SciPy quad; mpmath near δ=½)",
                floor=1e-12 * hs,
            )
        )
        rel.append(err / hs)
    result = {
        "delta": delta,
        "h_c": h_c,
        "h_s": h_s,
        "log_law_constant": C,
        "log_law_constant_error": C_err,
        "log_law_constant_sqrt2_ln12": SQ2 * math.log(12.0),  # observed: C = √2 ln 12
        "h_s_at_delta_2": float(st.existence_thickness(2.0)),
        "check_deltas": check_deltas,
        "error_estimate": max(rel),
        "error_note": "relative: Gauss–Legendre 32×4 against 48×8 nodes at the minimiser plus "
        "round-off, the largest over check_deltas",
    }
    attach_checks(result, *recs)

    def draw(fig, ax):
        ax.plot(delta, h_s, "k-", label="$h_s$ (existence limit, Eq. hmin)")
        ax.plot(delta, h_c, "k--", label="$h_c$ (neutral curve, Eq. stab1)")
        dl = delta[delta < 0.62]
        ax.plot(
            dl,
            -SQ2 * np.log(dl - 0.5) + C,
            ":",
            color="gray",
            label=rf"$-\sqrt{{2}}\ln(\delta-1/2)+{C:.4f}$",
        )
        ax.set(
            xlabel=r"$\delta$",
            ylabel="layer thickness h (grain sizes l)",
            ylim=(0, 12),
            xlim=(0.5, dmax),
        )
        ax.text(0.6, 1.0, "static only", fontsize=8)
        ax.text(1.6, 8.0, "flow", fontsize=8)
        ax.annotate(
            "bistable",
            xy=(1.22, 3.05),
            xytext=(1.35, 5.0),
            fontsize=8,
            arrowprops=dict(arrowstyle="->", lw=0.6),
        )
        ax.legend(fontsize=8)

    ctx.save_figure("stability_diagram.png", draw, figsize=(5.5, 4), dpi=120)
    return result


# --------------------------------------------------------------------------------------
@scene(
    "flux-thickness",
    "h(J/μ) of stationary chute flows at several δ; inset δ(J) of the deep layer",
    defaults=dict(
        deltas=[0.55, 0.6, 0.7, 0.8, 0.9, 1.1], h_max=25.0, n=60, n_fold=40, n_envelope=8
    ),
    quick=dict(n=20, n_fold=15, n_envelope=3),
    time_dependent=False,
    figure="Fig. h_j",
    caption="Thickness of the stationary flow h as a function of supplied "
    "granular flux J/μ at several δ. Dashed: unstable parts. Thick dashed: stability exchange "
    "line ∂J/∂h=0. Inset: δ vs J/μ for the infinitely deep chute, Eq. (dip); the branch below "
    "the dashed line dJ/dδ=0 is unstable.",
    paper="two branches h(J) for fixed J meeting at h_s; lower branch stable; deep layer: "
    "J ~ 1/√(1−δ) for δ→1, J ~ |log(δ−1/2)|³ for δ→1/2, minimum J_c at δ_c ≈ 0.72 "
    "(0.7283…, paper-notes)",
    limits=dict(
        deltas=Limit(0.5, 100.0, low_inclusive=False, why="stationary flows exist only for δ > ½"),
        h_max=Limit(0.0, 200.0, low_inclusive=False, why="largest thickness shown"),
        n=Limit(5, 2000, integer=True, why="points per branch"),
        n_fold=Limit(5, 2000, integer=True, why="points on the fold line"),
        n_envelope=Limit(0, 100, integer=True, why="points on the envelope"),
    ),
    coverage=[
        CoveragePoint(
            dict(deltas=[0.55, 0.6], n=5, n_fold=5, n_envelope=0),
            floor=1e-11,
            label="delta=0.55,0.6",
        ),
        CoveragePoint(
            dict(deltas=[0.500001], h_max=25.0, n=5, n_fold=5, n_envelope=0),
            floor=1e-11,
            label="delta=1/2+1e-6",
        ),
        CoveragePoint(
            dict(deltas=[0.999999, 1.5, 1.999], n=5, n_fold=5, n_envelope=0),
            floor=1e-11,
            label="delta=1-1e-6,1.5,1.999",
        ),
    ],
)
def flux_thickness(p, ctx):
    deltas = [float(d) for d in np.atleast_1d(p["deltas"])]
    if not 1 <= len(deltas) <= 20:
        raise ParameterError(f"deltas: give 1 to 20 values, got {len(deltas)}")
    h_max = p["h_max"]
    n, n_fold, n_env = int(p["n"]), int(p["n_fold"]), int(p["n_envelope"])
    for d in deltas:  # before any work: every curve must reach past its fold
        hs = float(st.existence_thickness(d))
        if h_max <= hs * (1 + 1e-9):
            raise ParameterError(f"h_max={h_max:g} must exceed h_s={hs:.6g} of delta={d:g}")
    curves = []
    Jc, dc = st.deep_layer_critical_flux()
    for d in deltas:
        c = st.flux_thickness_curve(d, h_max=h_max, n=n)
        # upper branch: stable above its tangent point with the envelope (δ_c < δ < 1)
        h_e = st.flux_envelope(d)[0] if dc + 0.005 < d < 0.99 else None
        curves.append(
            {
                "delta": d,
                "h_s": c["h_s"],
                "flux_s": c["flux_s"],
                "h_c": c["h_c"],
                "deep_flux": c["deep_flux"],
                "lower_h": c["lower"]["h"],
                "lower_flux_over_mu": c["lower"]["flux_over_mu"],
                "upper_h": None if c["upper"] is None else c["upper"]["h"],
                "upper_flux_over_mu": None if c["upper"] is None else c["upper"]["flux_over_mu"],
                "upper_stable_above_h": h_e,
            }
        )
    # stability exchange line ∂J/∂h = 0: the folds (J_s(δ), h_s(δ))
    fold_delta = 0.5 + np.geomspace(0.02, 1.45, n_fold)
    fold_h, fold_J = [], []
    for d in fold_delta:
        hs, ts = st._h_min(float(d))
        rho0, u0, R0 = (float(v[0]) for v in st._surface(float(d), np.array([ts])))
        fold_h.append(hs)
        fold_J.append(st._integrate(float(d), hs, rho0, u0, R0, True, 1e-11, 3)[3])
    # envelope ∂J/∂δ = 0: tangent points on the upper branches (δ_c < δ < 1)
    env_delta = np.linspace(0.745, 0.95, n_env) if n_env > 1 else np.array([0.8] * n_env)
    env = [st.flux_envelope(float(d)) for d in env_delta]
    env_h = [e[0] for e in env]
    env_J = [e[1] for e in env]
    env_err = max([e[2] / e[0] for e in env], default=0.0)
    # inset: deep layer
    inset_delta = np.concatenate([0.5 + np.geomspace(1e-3, 0.2, 60), np.linspace(0.701, 0.995, 60)])
    inset_J = st.deep_layer_flux(inset_delta)
    # verdicts, each against an independent computation:
    # (i) J/μ at the fold of each curve (½ < δ < 2) against the nested quadrature of the
    #     plain first integral; own estimate: the change against a run at rtol 1e-13
    # (ii) the deep-layer flux, closed form of Eq. (dip), against adaptive quad of z²(1−ρ)
    # (iii) J_c and δ_c against a bounded minimisation of the quadrature flux
    recs, rels = [], []
    for c in curves:
        d = c["delta"]
        if d >= 2.0:
            continue
        hs, ts = st._h_min(d)
        rho0, u0, R0 = (float(v[0]) for v in st._surface(d, np.array([ts])))
        J13 = st._integrate(d, hs, rho0, u0, R0, True, 1e-13, 3)[3]
        err = 1.25 * abs(J13 - c["flux_s"]) + 1e-13 * abs(J13)
        ref, ref_err = _flux_reference_with_error(d, ts)
        recs.append(
            check(
                f"flux_s(delta={d:.7g})",
                c["flux_s"],
                ref,
                err,
                reference_error=ref_err,
                source="nested quadrature of the first integral of Eq. (op-eq1)",
                floor=1e-12 * abs(ref),
            )
        )
        rels.append(err / abs(J13))
    deep_deltas = sorted({0.55, dc, 0.95, *[d for d in deltas if 0.5 < d < 1.0]})
    for d in deep_deltas:
        Jq, Jq_err = _deep_flux_quad(d)
        J = float(st.deep_layer_flux(d))
        err = _deep_flux_roundoff(d) * J
        recs.append(
            check(
                f"deep_flux(delta={d:.7g})",
                J,
                Jq,
                err,
                reference_error=Jq_err,
                source="adaptive quadrature of z²(1−ρ), Eqs. (j), (dip)",
                floor=1e-12 * abs(Jq),
            )
        )
        rels.append(err / J)
    (Jc_ref, Jc_ref_err), (dc_ref, dc_ref_err) = _critical_flux_reference()
    recs.append(
        check(
            "critical_flux_over_mu",
            Jc,
            Jc_ref,
            1e-13 * Jc,
            reference_error=Jc_ref_err,
            source="bounded minimisation of the quadrature deep-layer flux",
            floor=1e-12 * Jc,
        )
    )
    recs.append(
        check(
            "critical_delta",
            dc,
            dc_ref,
            1e-12,
            reference_error=dc_ref_err,
            source="bounded minimisation of the quadrature deep-layer flux",
            floor=1e-9,
        )
    )
    curve_err = max(rels)
    result = {
        "curves": curves,
        "fold_delta": fold_delta,
        "fold_h": fold_h,
        "fold_flux_over_mu": fold_J,
        "inset_delta": inset_delta,
        "inset_flux_over_mu": inset_J,
        "envelope_delta": env_delta,
        "envelope_h": env_h,
        "envelope_flux_over_mu": env_J,
        "envelope_error_estimate": env_err,
        "critical_flux_over_mu": Jc,
        "critical_delta": dc,
        "curve_error_estimate": curve_err,
        "error_estimate": max(curve_err, env_err),
        "error_note": "relative; curves: J/μ at the folds against rtol 1e-13, deep flux: round-off "
        "of the closed form; envelope: steps eta and 2 eta of ∂J/∂δ (no independent "
        "reference, no verdict)",
    }
    attach_checks(result, *recs)

    def draw(fig, ax):
        for c in curves:  # the δ of each curve in the legend (labels on the curves overlap)
            (line,) = ax.plot(
                c["lower_flux_over_mu"], c["lower_h"], "-", label=f"δ = {c['delta']:g}"
            )
            if c["upper_h"] is not None:
                uh, uj = np.asarray(c["upper_h"]), np.asarray(c["upper_flux_over_mu"])
                he = c["upper_stable_above_h"] if c["upper_stable_above_h"] is not None else np.inf
                ax.plot(uj[uh <= he], uh[uh <= he], "--", color=line.get_color())
                if np.any(uh > he):
                    ax.plot(uj[uh >= he], uh[uh >= he], "-", color=line.get_color())
        ax.plot(fold_J, fold_h, "k--", lw=2, label=r"$\partial J/\partial h=0$ (fold)")
        if env_h:
            ax.plot(env_J, env_h, "k-", lw=2.5, label=r"envelope $\partial J/\partial\delta=0$")
        ax.set(
            xscale="log",
            xlabel=r"$J/\mu$  ($l^3$)",
            ylabel="layer thickness h (l)",
            ylim=(0, h_max),
            xlim=(0.1, None),
        )
        ax.legend(fontsize=7, loc="lower right", ncol=2)
        # top left, clear of the curves (they rise near J/μ ≈ 20–40 and beyond)
        ins = ax.inset_axes([0.09, 0.63, 0.27, 0.32])
        lower = inset_delta < dc
        ins.plot(inset_J[~lower], inset_delta[~lower], "k-")
        ins.plot(inset_J[lower], inset_delta[lower], "k:")
        ins.axhline(dc, ls="--", color="gray", lw=0.8)
        ins.plot([Jc], [dc], "ko", ms=3)
        ins.set_xscale("log")
        ins.set_xlim(10, 1e4)
        ins.set_xlabel(r"$J/\mu$  ($l^3$)", fontsize=7)
        ins.set_ylabel(r"$\delta$", fontsize=7)
        ins.tick_params(labelsize=6)
        ins.text(
            Jc * 1.8, dc - 0.08, rf"$J_c/\mu$={Jc:.2f}" "\n" rf"$\delta_c$={dc:.4f}", fontsize=6
        )

    ctx.save_figure("flux_thickness.png", draw, figsize=(6, 4.5), dpi=120)
    return result


def _deep_flux_quad(d):
    """J/μ of the deep layer by adaptive quad of z²(1−ρ) on [−Z, 0] (Z = 80 d_s past the
    fluid plateau, e^{−80} negligible), break points at the end of the plateau; (value,
    quad's error estimate)."""
    ds = float(st.decay_length(d))
    zf = 4.0 * abs(math.log(d - 0.5)) * SQ2 + 1.0
    pts = [-zf, -zf - ds, -zf - 5 * ds, -zf - 20 * ds]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", integrate.IntegrationWarning)
        val, err = integrate.quad(
            lambda z: z * z * st.deep_layer_profile(z, d, complement=True),
            -zf - 80 * ds,
            0.0,
            points=pts,
            epsabs=0.0,
            epsrel=1e-13,
            limit=1000,
        )
    return val, err + 1e-14 * abs(val)


def _deep_flux_roundoff(d):
    """Relative round-off bound of the closed form J = √2 t(π²+t²)/(3(1−δ)),
    t = 2 artanh x: the relative error of t is ε(1 + x/((1−x²) artanh x)) (artanh
    amplifies the error of x near 1, δ → ½), J's sensitivity to t at most 3; bound 4×."""
    A, B, k = st._deep_consts(d)
    x = 3.0 * k / (SQ2 * (A + B))
    return 4.0 * EPS * (3.0 + 3.0 * x / ((1.0 - x * x) * math.atanh(x)))


def _critical_flux_reference():
    """((J_c, error), (δ_c, error)) from a bounded minimisation of the quadrature flux
    :func:`_deep_flux_quad` (no closed form, no derivative). δ_c's error follows from the
    flatness of the minimum: √(2 σ J/J''), σ the relative noise of the quadrature values."""
    f = lambda d: _deep_flux_quad(d)[0]  # noqa: E731
    res = optimize.minimize_scalar(f, bounds=(0.65, 0.8), method="bounded", options={"xatol": 1e-9})
    d0, J0 = float(res.x), float(res.fun)
    step = 1e-3
    curv = (f(d0 + step) - 2 * J0 + f(d0 - step)) / step**2
    sigma = 1e-13
    d_err = math.sqrt(2.0 * sigma * J0 / abs(curv)) + 1e-9
    return (J0, 2 * sigma * J0 + 0.5 * abs(curv) * 1e-18), (d0, d_err)


# --------------------------------------------------------------------------------------
def _deep_velocity(delta, dz, depth_factor=60.0):
    """v(z)/μ of the deep layer on z ∈ [−Z, 0] (uniform dz), no slip at −Z ≈ −∞."""
    ds = st.decay_length(delta)
    Z = depth_factor * ds + 4.0 * abs(math.log(delta - 0.5))
    n = 2 * int(round(Z / (2 * dz)))  # even: composite Simpson up to the surface
    z = np.linspace(-n * dz, 0.0, n + 1)
    w = st.deep_layer_profile(z, delta, complement=True)
    return z, st.velocity_profile(z, None, 1.0, one_minus_rho=w)


def _fit_tail(z, v, lo, hi):
    """Fit log v = log C + log(1+|z|/d) − |z|/d (paper-notes item 10) and a pure exponential
    log v = log C − |z|/d over the window lo ≥ v/v(0) ≥ hi; returns (d, d_pure_exp, C/v(0))."""
    r = v / v[-1]
    m = (r <= lo) & (r >= hi)
    if m.sum() < 5:
        raise ParameterError("velocity tail window holds fewer than 5 points; decrease dz")
    a, y = np.abs(z[m]), np.log(v[m])

    def model(a, logC, d):
        return logC + np.log1p(a / d) - a / d

    d0 = -1.0 / np.polyfit(a, y, 1)[0]
    (logC, d), _ = optimize.curve_fit(model, a, y, p0=(y[0] + a[0] / d0, d0))
    return float(d), float(d0), float(np.exp(logC) / v[-1])


@scene(
    "velocity-profile",
    "deep-layer velocity v(z)/v(0) (Eqs. dip, vel) and its decay length",
    defaults=dict(delta=0.51, delta2=0.8, dz=0.01),
    quick=dict(dz=0.02),
    time_dependent=False,
    figure="Fig. nasuno",
    caption="Stationary velocity profiles v(z) vs the distance from free "
    "surface z/d ... Solid lines show theoretical results for two different values of δ.",
    paper="exponential tail v ~ exp(−|z|/d_s), d_s = 1/√(1−δ); on the lower branch δ → 1/2, "
    "d_s = √2 l ≈ l/0.707 (experiment d/0.72, so l = d); the upper branch δ > 0.72 gives "
    "longer decay lengths",
    limits=dict(
        delta=Limit(
            0.5,
            1.0,
            low_inclusive=False,
            high_inclusive=False,
            why="the deep-layer solution Eq. (dip) exists only for ½ < δ < 1",
        ),
        delta2=Limit(
            0.5,
            1.0,
            low_inclusive=False,
            high_inclusive=False,
            why="the deep-layer solution Eq. (dip) exists only for ½ < δ < 1",
        ),
        dz=Limit(0.0, 0.1, low_inclusive=False, why="the tail fit needs dz <= 0.1 l"),
    ),
    coverage=[
        CoveragePoint(dict(), floor=1e-12, label="delta=0.51,0.8"),
        CoveragePoint(dict(delta=0.500001, delta2=0.95), floor=1e-12, label="delta=1/2+1e-6,0.95"),
        CoveragePoint(dict(delta=0.6, delta2=0.99), floor=1e-12, label="delta=0.6,0.99"),
        CoveragePoint(
            dict(delta=0.6, delta2=0.999999), floor=1e-12, slow=True, label="delta=0.6,1-1e-6"
        ),
    ],
)
def velocity_profile_scene(p, ctx):
    """Deep-layer velocity profiles at δ and δ2. Verdicts: the fitted decay length against
    d_s = 1/√(1−δ) (error: the fit's bias, Richardson over the tail windows with upper
    edges 1e-4, 1e-5, 1e-6 of v/v(0) and the measured order, plus the change on 2dz) and
    v(0)/μ (cumulative Simpson) against adaptive quad (error: Richardson over dz, 2dz, 4dz
    with the measured order)."""
    delta, delta2, dz = p["delta"], p["delta2"], p["dz"]
    out, curves, recs = {}, {}, []
    for key, d in (("", delta), ("2", delta2)):
        z, v = _deep_velocity(d, dz)
        z2, v2 = _deep_velocity(d, 2 * dz)
        z4, v4 = _deep_velocity(d, 4 * dz)
        ds = float(st.decay_length(d))
        fit, fit_exp, amp = _fit_tail(z, v, 1e-6, 1e-12)
        wins = [_fit_tail(z, v, 10.0 ** (-4 - k), 10.0 ** (-10 - k))[0] for k in range(3)]
        bias = richardson_three_level(wins, ratio=10.0)  # the fit's bias ∝ (upper edge)^p
        fit_c = _fit_tail(z2, v2, 1e-6, 1e-12)[0]  # coarser grid
        fit_err = bias.error + abs(fit - fit_c)
        sv = richardson_three_level([v4[-1], v2[-1], v[-1]], noise=4 * EPS * abs(v[-1]))
        # v(0)/μ = ∫|z|(1−ρ)dz by adaptive quadrature (independent of the grid)
        v0_ref, v0_qerr = integrate.quad(
            lambda s: -s * st.deep_layer_profile(s, d, complement=True),
            -np.inf,
            0.0,
            epsabs=0.0,
            epsrel=1e-12,
            limit=200,
        )
        out[f"decay_length{key}"] = ds
        out[f"fitted_decay_length{key}"] = fit
        out[f"fitted_decay_length_pure_exponential{key}"] = fit_exp
        out[f"fit_error_estimate{key}"] = fit_err
        out[f"fit_window_order{key}"] = bias.order
        out[f"surface_velocity_over_mu{key}"] = float(v[-1])
        out[f"surface_velocity_error{key}"] = sv.error / abs(v[-1])  # relative
        out[f"surface_velocity_order{key}"] = sv.order
        recs.append(
            check(
                f"fitted_decay_length{key}",
                fit,
                ds,
                fit_err,
                reference_error=4 * EPS * ds,
                units="l",
                source="d_s = 1/√(1−δ), linearisation about ρ=1 (Sec. III A)",
                floor=1e-12 * ds,
            )
        )
        recs.append(
            check(
                f"surface_velocity_over_mu{key}",
                float(v[-1]),
                v0_ref,
                sv.error,
                reference_error=v0_qerr + 4 * EPS * v0_ref,
                units="l²",
                source="adaptive quadrature of |z|(1−ρ), Eqs. (vel), (dip)",
                floor=1e-12 * v0_ref,
            )
        )
        curves[d] = (z, v, fit, amp)
    out["delta"], out["delta2"] = delta, delta2
    out["error_estimate"] = max(
        out["fit_error_estimate"] / out["decay_length"],
        out["fit_error_estimate2"] / out["decay_length2"],
        out["surface_velocity_error"],
        out["surface_velocity_error2"],
    )
    out["error_note"] = "relative, the largest of the decay-length fits and surface velocities"
    m = curves[delta][0] >= -12.0
    out["z"] = curves[delta][0][m][:: max(1, int(0.1 / dz))]
    out["v_over_v0"] = (curves[delta][1] / curves[delta][1][-1])[m][:: max(1, int(0.1 / dz))]
    attach_checks(out, *recs)

    def draw(fig, axes):
        a1, a2 = axes
        for d, (z, v, fit, amp) in curves.items():
            sel = z >= -25
            (ln,) = a1.plot(-z[sel], v[sel] / v[-1], label=f"δ={d:g}")
            a2.semilogy(-z[sel], v[sel] / v[-1], color=ln.get_color(), label=f"δ={d:g}")
            a = -z[sel]
            a2.semilogy(
                a,
                amp * (1 + a / fit) * np.exp(-a / fit),
                ":",
                color="k",
                lw=0.8,
                label=f"fit C(1+|z|/d)exp(−|z|/d), d={fit:.4f}",
            )
        a1.set(xlabel="depth −z (units of l)", ylabel="v(z)/v(0)", xlim=(0, 12))
        a2.set(xlabel="depth −z (units of l)", ylabel="v(z)/v(0)", ylim=(1e-8, 2))
        a1.legend(fontsize=8)
        a2.legend(fontsize=7)

    ctx.save_figure("velocity_profile.png", draw, ncols=2, figsize=(9, 3.6), dpi=120)
    return out
