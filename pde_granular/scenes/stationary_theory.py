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

from ..errors import ParameterError, check_positive, check_range  # noqa: E402
from ..theory import stationary as st  # noqa: E402
from .registry import scene  # noqa: E402


def _h_reference(delta, tau):
    """Independent h(ρ0) of Eq. (hmin): SciPy's adaptive `quad` on the plainly written
    integrand (polynomial division (P(ρ)−P(ρ0))/(ρ−ρ0), substitution ρ = ρ0 + (1−ρ0)s²),
    with break points at the saddle peaks. Used as the scenes' error estimate."""
    rho0, u0, _ = (float(v[0]) for v in st._surface(delta, np.array([tau])))
    a = -2.0 * (delta + 1.0) / 3.0

    def f(s):
        r = rho0 + u0 * s * s
        Q = 0.5 * (r**3 + r * r * rho0 + r * rho0**2 + rho0**3) + a * (r * r + r * rho0 + rho0**2) \
            + delta * (r + rho0)
        return 2.0 * math.sqrt(u0 / Q)

    pts = sorted({min(max(x, 1e-12), 1 - 1e-12) for x in (1e-6, 1e-4, 1e-2, 0.5, 1 - 1e-2, 1 - 1e-4)})
    with warnings.catch_warnings():  # quad flags round-off at epsrel=1e-13; result checked
        warnings.simplefilter("ignore", integrate.IntegrationWarning)  # against mpmath
        val, _ = integrate.quad(f, 0.0, 1.0, points=pts, epsabs=0.0, epsrel=1e-13, limit=500)
    return val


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
@scene("stability-diagram", "h_c(δ) (Eq. stab1) and existence limit h_s(δ) (Eq. hmin) of chute flows",
       defaults=dict(delta_max=3.0, n_delta=200), quick=dict(n_delta=60), time_dependent=False,
       figure="Fig. stab", caption="Stability diagram. Dashed line shows neutral curve (stab1), "
       "solid line shows the existence limit of fluidized state (hmin).",
       paper="h_c = π/(2√(δ−1)); h_s → h_c for large δ (exactly for δ ≥ 2, NOTES.md); "
       "h_s = −√2 log(δ−1/2) + const for δ → 1/2; bistable band h_s < h < h_c")
def stability_diagram(p, ctx):
    dmax = check_range("delta_max", p["delta_max"], 1.0, 100.0, low_inclusive=False)
    n = p["n_delta"]
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 10 <= n <= 5000:
        raise ParameterError(f"n_delta must be an integer in [10, 5000], got {n!r}")
    n1 = n // 2
    delta = np.concatenate([0.5 + np.geomspace(1e-4, 0.5, n1, endpoint=False),
                            np.linspace(1.0, dmax, n - n1)])
    h_s = st.existence_thickness(delta)
    h_c = np.full_like(delta, np.nan)
    h_c[delta > 1] = st.neutral_thickness(delta[delta > 1])
    C, C_err = _log_law_constant()
    # error estimate: h at the minimiser from the independent adaptive quadrature
    errs = []
    for d in (0.5 + 1e-4, 0.51, 0.6, 0.75, 0.9, 1.0, 1.3, 1.9):
        if d > dmax:
            continue
        hs, ts = st._h_min(d)
        errs.append(abs(_h_reference(d, ts) - hs) / hs)
    path = ctx.figure_path("stability_diagram.png")
    if path is not None:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5.5, 4))
        ax.plot(delta, h_s, "k-", label="$h_s$ (existence limit, Eq. hmin)")
        ax.plot(delta, h_c, "k--", label="$h_c$ (neutral curve, Eq. stab1)")
        dl = delta[delta < 0.62]
        ax.plot(dl, -SQ2 * np.log(dl - 0.5) + C, ":", color="gray",
                label=rf"$-\sqrt{{2}}\ln(\delta-1/2)+{C:.4f}$")
        ax.set(xlabel=r"$\delta$", ylabel="h", ylim=(0, 12), xlim=(0.5, dmax))
        ax.text(0.6, 1.0, "static only", fontsize=8)
        ax.text(1.6, 8.0, "flow", fontsize=8)
        ax.text(1.12, 3.0, "bistable", fontsize=8, rotation=-60)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return {
        "delta": delta,
        "h_c": h_c,
        "h_s": h_s,
        "log_law_constant": C,
        "log_law_constant_error": C_err,
        "log_law_constant_sqrt2_ln12": SQ2 * math.log(12.0),  # observed: C = √2 ln 12
        "h_s_at_delta_2": float(st.existence_thickness(2.0)),
        "error_estimate": max(errs) if errs else 0.0,
    }


# --------------------------------------------------------------------------------------
@scene("flux-thickness", "h(J/μ) of stationary chute flows at several δ; inset δ(J) of the deep layer",
       defaults=dict(deltas=[0.55, 0.6, 0.7, 0.8, 0.9, 1.1], h_max=25.0, n=60, n_fold=40,
                     n_envelope=8),
       quick=dict(n=20, n_fold=15, n_envelope=3), time_dependent=False,
       figure="Fig. h_j", caption="Thickness of the stationary flow h as a function of supplied "
       "granular flux J/μ at several δ. Dashed: unstable parts. Thick dashed: stability exchange "
       "line ∂J/∂h=0. Inset: δ vs J/μ for the infinitely deep chute, Eq. (dip); the branch below "
       "the dashed line dJ/dδ=0 is unstable.",
       paper="two branches h(J) for fixed J meeting at h_s; lower branch stable; deep layer: "
       "J ~ 1/√(1−δ) for δ→1, J ~ |log(δ−1/2)|³ for δ→1/2, minimum J_c at δ_c ≈ 0.72 "
       "(0.7283…, NOTES.md)")
def flux_thickness(p, ctx):
    deltas = [st._check_delta_flow(d) for d in np.atleast_1d(p["deltas"])]
    if not 1 <= len(deltas) <= 20:
        raise ParameterError(f"deltas: give 1 to 20 values, got {len(deltas)}")
    h_max = check_range("h_max", p["h_max"], 0.0, 200.0, low_inclusive=False)
    n, n_fold, n_env = int(p["n"]), int(p["n_fold"]), int(p["n_envelope"])
    if not 0 <= n_env <= 100:
        raise ParameterError(f"n_envelope must be in [0, 100], got {n_env}")
    if not 5 <= n_fold <= 2000:
        raise ParameterError(f"n_fold must be in [5, 2000], got {n_fold}")
    curves = []
    Jc, dc = st.deep_layer_critical_flux()
    for d in deltas:
        c = st.flux_thickness_curve(d, h_max=h_max, n=n)
        # upper branch: stable above its tangent point with the envelope (δ_c < δ < 1)
        h_e = st.flux_envelope(d)[0] if dc + 0.005 < d < 0.99 else None
        curves.append({
            "delta": d, "h_s": c["h_s"], "flux_s": c["flux_s"], "h_c": c["h_c"],
            "deep_flux": c["deep_flux"],
            "lower_h": c["lower"]["h"], "lower_flux_over_mu": c["lower"]["flux_over_mu"],
            "upper_h": None if c["upper"] is None else c["upper"]["h"],
            "upper_flux_over_mu": None if c["upper"] is None else c["upper"]["flux_over_mu"],
            "upper_stable_above_h": h_e,
        })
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
    # error estimates: (i) J of two curve points recomputed at rtol 1e-13 and compared with
    # solve_bvp-free closed form where available (upper branch at large h → deep flux is
    # exponentially close only for h → ∞, so use the ODE tolerance check); (ii) deep flux
    # closed form vs adaptive quadrature of z²(1−ρ)
    err = 0.0
    for c in curves[:2]:
        d = c["delta"]
        hs, ts = st._h_min(d)
        rho0, u0, R0 = (float(v[0]) for v in st._surface(d, np.array([ts])))
        J13 = st._integrate(d, hs, rho0, u0, R0, True, 1e-13, 3)[3]
        err = max(err, abs(J13 - c["flux_s"]) / J13)
    for d in (0.55, dc, 0.95):
        Jq = integrate.quad(lambda z: z * z * st.deep_layer_profile(z, d, complement=True),
                            -np.inf, 0.0, epsabs=0.0, epsrel=1e-12, limit=200)[0]
        err = max(err, abs(Jq - st.deep_layer_flux(d)) / Jq)
    path = ctx.figure_path("flux_thickness.png")
    if path is not None:
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 4.5))
        for c in curves:
            (line,) = ax.plot(c["lower_flux_over_mu"], c["lower_h"], "-")
            if c["upper_h"] is not None:
                uh, uj = np.asarray(c["upper_h"]), np.asarray(c["upper_flux_over_mu"])
                he = c["upper_stable_above_h"] if c["upper_stable_above_h"] is not None else np.inf
                ax.plot(uj[uh <= he], uh[uh <= he], "--", color=line.get_color())
                if np.any(uh > he):
                    ax.plot(uj[uh >= he], uh[uh >= he], "-", color=line.get_color())
            ax.annotate(f"{c['delta']:g}", (c["flux_s"], c["h_s"]), fontsize=7,
                        xytext=(-14, -8), textcoords="offset points", color=line.get_color())
        ax.plot(fold_J, fold_h, "k--", lw=2, label=r"$\partial J/\partial h=0$ (fold)")
        if env_h:
            ax.plot(env_J, env_h, "k-", lw=2.5, label=r"envelope $\partial J/\partial\delta=0$")
        ax.set(xscale="log", xlabel=r"$J/\mu$", ylabel="h", ylim=(0, h_max), xlim=(0.1, None))
        ax.legend(fontsize=8, loc="lower right")
        ins = ax.inset_axes([0.08, 0.55, 0.38, 0.4])
        lower = inset_delta < dc
        ins.plot(inset_J[~lower], inset_delta[~lower], "k-")
        ins.plot(inset_J[lower], inset_delta[lower], "k:")
        ins.axhline(dc, ls="--", color="gray", lw=0.8)
        ins.plot([Jc], [dc], "ko", ms=3)
        ins.set_xscale("log")
        ins.set_xlim(10, 1e4)
        ins.set_xlabel(r"$J/\mu$", fontsize=7)
        ins.set_ylabel(r"$\delta$", fontsize=7)
        ins.tick_params(labelsize=6)
        ins.text(Jc * 1.1, dc - 0.06, rf"$J_c/\mu$={Jc:.2f}, $\delta_c$={dc:.4f}", fontsize=6)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return {
        "curves": curves,
        "fold_delta": fold_delta, "fold_h": fold_h, "fold_flux_over_mu": fold_J,
        "inset_delta": inset_delta, "inset_flux_over_mu": inset_J,
        "envelope_delta": env_delta, "envelope_h": env_h, "envelope_flux_over_mu": env_J,
        "envelope_error_estimate": env_err,
        "critical_flux_over_mu": Jc, "critical_delta": dc,
        "curve_error_estimate": err,
        "error_estimate": max(err, env_err),
    }


# --------------------------------------------------------------------------------------
def _deep_velocity(delta, dz, depth_factor=60.0):
    """v(z)/μ of the deep layer on z ∈ [−Z, 0] (uniform dz), no slip at −Z ≈ −∞."""
    ds = st.decay_length(delta)
    Z = depth_factor * ds + 4.0 * abs(math.log(delta - 0.5))
    n = int(round(Z / dz))
    z = np.linspace(-n * dz, 0.0, n + 1)
    w = st.deep_layer_profile(z, delta, complement=True)
    return z, st.velocity_profile(z, None, 1.0, one_minus_rho=w)


def _fit_tail(z, v, lo, hi):
    """Fit log v = log C + log(1+|z|/d) − |z|/d (NOTES.md item 10) and a pure exponential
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


@scene("velocity-profile", "deep-layer velocity v(z)/v(0) (Eqs. dip, vel) and its decay length",
       defaults=dict(delta=0.51, delta2=0.8, dz=0.01), quick=dict(dz=0.02), time_dependent=False,
       figure="Fig. nasuno", caption="Stationary velocity profiles v(z) vs the distance from free "
       "surface z/d ... Solid lines show theoretical results for two different values of δ.",
       paper="exponential tail v ~ exp(−|z|/d_s), d_s = 1/√(1−δ); on the lower branch δ → 1/2, "
       "d_s = √2 l ≈ l/0.707 (experiment d/0.72, so l = d); the upper branch δ > 0.72 gives "
       "longer decay lengths")
def velocity_profile_scene(p, ctx):
    delta = float(st._check_delta_deep(p["delta"])[0])
    delta2 = float(st._check_delta_deep(p["delta2"])[0])
    dz = check_positive("dz", p["dz"])
    check_range("dz", dz, 0.0, 0.1, why="the tail fit needs dz <= 0.1 l")
    out = {}
    curves = {}
    for key, d in (("", delta), ("2", delta2)):
        z, v = _deep_velocity(d, dz)
        z2, v2 = _deep_velocity(d, 2 * dz)
        ds = st.decay_length(d)
        fit, fit_exp, amp = _fit_tail(z, v, 1e-6, 1e-12)
        fit_b = _fit_tail(z, v, 1e-4, 1e-9)[0]  # another window
        fit_c = _fit_tail(z2, v2, 1e-6, 1e-12)[0]  # coarser grid
        # v(0)/μ = ∫|z|(1−ρ)dz by adaptive quadrature (independent of the grid)
        v0_ref = integrate.quad(lambda s: -s * st.deep_layer_profile(s, d, complement=True),
                                -np.inf, 0.0, epsabs=0.0, epsrel=1e-12, limit=200)[0]
        out[f"decay_length{key}"] = ds
        out[f"fitted_decay_length{key}"] = fit
        out[f"fitted_decay_length_pure_exponential{key}"] = fit_exp
        out[f"fit_error_estimate{key}"] = abs(fit - fit_b) + abs(fit - fit_c)
        out[f"surface_velocity_over_mu{key}"] = float(v[-1])
        out[f"surface_velocity_error{key}"] = abs(v[-1] - v0_ref) / v0_ref
        curves[d] = (z, v, fit, amp)
    out["delta"], out["delta2"] = delta, delta2
    out["error_estimate"] = out["fit_error_estimate"] + out["surface_velocity_error"]
    m = curves[delta][0] >= -12.0
    out["z"] = curves[delta][0][m][::max(1, int(0.1 / dz))]
    out["v_over_v0"] = (curves[delta][1] / curves[delta][1][-1])[m][::max(1, int(0.1 / dz))]
    path = ctx.figure_path("velocity_profile.png")
    if path is not None:
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
        for d, (z, v, fit, amp) in curves.items():
            sel = z >= -25
            (ln,) = a1.plot(-z[sel], v[sel] / v[-1], label=f"δ={d:g}")
            a2.semilogy(-z[sel], v[sel] / v[-1], color=ln.get_color(), label=f"δ={d:g}")
            a = -z[sel]
            a2.semilogy(a, amp * (1 + a / fit) * np.exp(-a / fit), ":", color="k", lw=0.8,
                        label=f"fit C(1+|z|/d)exp(−|z|/d), d={fit:.4f}")
        a1.set(xlabel="depth −z (units of l)", ylabel="v(z)/v(0)", xlim=(0, 12))
        a2.set(xlabel="depth −z", ylabel="v(z)/v(0)", ylim=(1e-8, 2))
        a1.legend(fontsize=8)
        a2.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
    return out
