"""Regime boundaries of the package's models on one grid, for figures and scenes.

    couette_hopf        W_H of the Couette sliding state (Hopf point) and its frequency
    couette_boundaries  W_H, the stick-slip orbit fold W_fold and the bistable window
    drum_hopf           Ω_c of the rotating drum's steady flow (Hopf point), frequency
    grid_convergence    measured order and Richardson error of ≥ 3 grids (ratio 2)

Each function computes the boundary of the *discretised* model on the grid it is given
(no error estimate: the scenes ``couette-branch`` and ``drum-branch`` refine the grids
and attach the Richardson estimate). Costs on one core: ``couette_hopf`` 1–3 s,
``couette_boundaries`` with orbits 30–60 s at dz = 2 and 1–2 min at dz = 1,
``drum_hopf`` 5–15 s (the detection continuation on dx_detect dominates).
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis import richardson_three_level
from ..errors import ParameterError, check_positive

__all__ = [
    "SAFETY",
    "couette_boundaries",
    "couette_hopf",
    "couette_orbit_branch",
    "couette_refine_orbit_fold",
    "drum_hopf",
    "grid_convergence",
]

#: widening of the Richardson estimate (pre-asymptotic higher-order terms)
SAFETY = 2.0


def grid_convergence(values, ratio: float = 2.0, safety: float = SAFETY) -> dict:
    """Measured order and Richardson error of the finest of ≥ 3 values on grids refined
    by `ratio` (the three finest; :func:`~pde_granular.analysis.richardson_three_level`
    with `safety`). If the differences do not shrink (no asymptotic order), the estimate
    is the sum of the last two differences (no extrapolation)."""
    v = [float(x) for x in values]
    if len(v) < 3:
        raise ParameterError("grid convergence needs at least 3 grids (levels >= 3)")
    d1, d2 = v[-2] - v[-3], v[-1] - v[-2]
    out = {"values": v, "differences": [d1, d2]}
    if d2 == 0.0:
        out.update(order=math.inf, error=0.0, note="finest two grids agree to rounding")
        return out
    est = richardson_three_level(v[-3:], ratio=ratio, safety=safety, order_range=(0.3, 8.0))
    if not est.note:
        out.update(order=est.order, error=est.error, extrapolated=est.extrapolated, note="")
    else:
        out.update(
            order=None,
            error=abs(d1) + abs(d2),
            note=f"differences {d1:.3g}, {d2:.3g} do not shrink: no asymptotic order",
        )
    return out


# ===================================================================== Couette
def couette_hopf(
    S0: float = 0.1,
    Gamma: float = 0.01,
    dz: float = 0.5,
    *,
    L: float = 40.0,
    W_guess: float | None = None,
    W_start: float = 5.0,
    W_min: float = 2.0,
):
    """Hopf point W_H of the Couette sliding state on grid dz (a SpecialPoint: param =
    W_H, frequency = Im λ). With `W_guess`: Newton at fixed W and Brent in W_guess ± 0.1;
    else the largest-W Hopf point of the sliding branch continued from W_start down to
    W_min (the sliding state is stable for W > W_H)."""
    from .adapters import couette_problem
    from .arclength import continuation
    from .bifurcations import hopf_in_parameter

    pb, _grid, start = couette_problem(S0, Gamma, L, dz)
    if W_guess is not None:
        return hopf_in_parameter(pb, start(W_guess), W_guess - 0.1, W_guess + 0.1)
    if not W_min < W_start:
        raise ParameterError(f"need W_min={W_min:g} < W_start={W_start:g}")
    br = continuation(
        pb, start(W_start), W_start, direction=-1, ds=0.1, ds_max=0.3, p_min=W_min, max_steps=400
    )
    hopfs = br.points("hopf")
    if not hopfs:
        raise RuntimeError(f"no Hopf point on the sliding branch in [{W_min:g}, {W_start:g}]")
    return max(hopfs, key=lambda s: s.param)


def couette_orbit_branch(
    S0,
    Gamma,
    L,
    dz,
    W_guess,
    *,
    rtol=1e-8,
    max_steps=40,
    ds_max=0.3,
    locate_xtol=1e-5,
    steps_after_fold=2,
):
    """The stick-slip periodic orbits continued from the Hopf point of the sliding state
    on grid dz (shooting in the log form w = ln u, :func:`couette_log_problem`), up to
    `steps_after_fold` steps past the orbit branch's first fold (located by Brent in the
    arclength to `locate_xtol`: W is extremal there, so its error is ~ xtol²).
    Returns (orbit branch, Hopf point)."""
    from .adapters import couette_log_problem, couette_problem
    from .bifurcations import hopf_in_parameter
    from .periodic import Shooting, orbit_continuation

    pl, _grid, to_log = couette_log_problem(S0, Gamma, L, dz)
    _, _, start = couette_problem(S0, Gamma, L, dz)
    hl = hopf_in_parameter(pl, to_log(start(W_guess)), W_guess - 0.1, W_guess + 0.1)
    sh = Shooting(pl, rtol=rtol, atol=rtol, n_samples=100)
    ob = orbit_continuation(
        pl,
        hl,
        shooting=sh,
        amplitude=0.05,
        ds=0.05,
        ds_max=ds_max,
        max_steps=max_steps,
        stop_after_folds=1,
        steps_after_fold=steps_after_fold,
        newton_tol=100 * rtol,
        locate_xtol=locate_xtol,
    )
    return ob, hl


def couette_refine_orbit_fold(
    S0,
    Gamma,
    L,
    dz,
    fold,
    coarse_L,
    coarse_dz,
    *,
    rtol=1e-8,
    dW=0.02,
    ds=0.05,
    method="continuation",
    dT=0.15,
    relax_periods=3,
    locate_xtol=1e-5,
):
    """The orbit fold on grid (L, dz) from the fold `fold` (SpecialPoint, u = [w, S, T])
    found on the grid (coarse_L, coarse_dz): its orbit interpolated in z (w = ln u is
    smooth), then

    * method="continuation": shot at fixed W = W_fold − dW, continued up in W through
      the fold (monodromy matrices by the Magnus integrator: ~30 s per flow at n = 321),
      the fold located by Brent in the arclength to `locate_xtol` (W is extremal there:
      its error is ~ curvature × xtol², ~1e-12 at 1e-5);
    * method="period": the orbits at the fixed periods T_fold ± dT, T_fold by
      Newton–Krylov on (u0, W) (plain flows only; the start relaxed by
      `relax_periods` periods of integration at W_fold − dW), W(T)'s extremum
      (:func:`~.periodic.orbit_fold_by_period`; integration at rtol/10 for the
      finite-difference Jacobian–vector products). At dz = 0.25 both give the same
      W_fold to 3e-7.

    Returns the located SpecialPoint (kind "orbit-fold")."""
    from ..pdes.couette import CouetteLogPDE
    from .adapters import couette_log_problem, model_grid
    from .periodic import Shooting, orbit_continuation, shoot

    pl, grid, _ = couette_log_problem(S0, Gamma, L, dz)
    gc = model_grid(CouetteLogPDE(W=1.0, S0=S0, Gamma=Gamma), L=coarse_L, dz=coarse_dz)
    zc, zf = gc.axes_coords[0], grid.axes_coords[0]
    nc = zc.size
    w = np.interp(zf, zc, fold.u[:nc])  # beyond the coarse depth: the constant end value
    y0 = np.concatenate([w, [fold.u[nc]]])
    if method == "period":
        from .periodic import orbit_fold_by_period

        shp = Shooting(pl, rtol=rtol / 10, atol=rtol / 10, n_samples=20)
        # relax the interpolated orbit onto the stable stick-slip cycle at W_fold − dW
        # (a few periods of plain integration remove the fast transients of the
        # interpolation, which stall Newton–Krylov)
        y0 = shp.flow(y0, relax_periods * float(fold.u[-1]), fold.param - dW, variational=False).yT
        return orbit_fold_by_period(
            pl, y0, float(fold.u[-1]), fold.param, dT=dT, shooting=shp, tol=10 * rtol
        )
    if method != "continuation":
        raise ParameterError(f"method={method!r} must be 'continuation' or 'period'")
    sh = Shooting(pl, rtol=rtol, atol=rtol, n_samples=100)
    orb = shoot(pl, y0, fold.u[-1], fold.param - dW, shooting=sh, tol=100 * rtol)
    ob = orbit_continuation(
        pl,
        start_orbit=orb,
        direction=+1,
        shooting=sh,
        ds=ds,
        ds_max=0.2,
        max_steps=30,
        stop_after_folds=1,
        steps_after_fold=0,
        newton_tol=100 * rtol,
        locate_xtol=locate_xtol,
    )
    f = ob.first("orbit-fold")
    if f is None:
        raise RuntimeError(
            f"no orbit fold found on the grid dz={dz:g}, L={L:g} near "
            f"W={fold.param:.6g} (stop: {ob.stop_reason})"
        )
    return f


def couette_boundaries(
    S0: float = 0.1,
    Gamma: float = 0.01,
    dz: float = 1.0,
    *,
    L: float = 40.0,
    orbits: bool = True,
    rtol: float = 1e-8,
    W_guess: float | None = None,
) -> dict:
    """The Couette regime boundaries on one grid dz (for figures): ``hopf_W``,
    ``hopf_frequency`` and, with `orbits`, the stick-slip orbit branch's fold
    ``orbit_fold_W`` / ``orbit_fold_period``, the Hopf point's ``criticality`` and
    ``bistable_window`` = [W_H, W_fold] (subcritical: the sliding state is stable for
    W > W_H, the stable stick-slip cycle exists up to W_fold). Grid values without an
    error bar; the converged window with its error is ``couette-branch``'s result.
    Cost (one core): ~2 s without orbits; with orbits 30–60 s at dz = 2, 1–2 min at dz = 1,
    ~4 min at dz = 0.5."""
    dz = check_positive("dz", dz)
    if dz > 2.0:
        raise ParameterError(f"dz={dz:g} must be <= 2 (a coarser grid has no slip front)")
    h = couette_hopf(S0, Gamma, dz, L=L, W_guess=W_guess)
    out = {
        "dz": dz,
        "L": L,
        "hopf_W": h.param,
        "hopf_frequency": h.frequency,
        "hopf_W_tolerance": h.tolerance,
    }
    if not orbits:
        return out
    ob, hl = couette_orbit_branch(S0, Gamma, L, dz, h.param, rtol=rtol)
    f = ob.first("orbit-fold")
    first_side = float(ob.param[min(1, len(ob) - 1)] - hl.param)
    out.update(
        criticality="subcritical" if first_side > 0 else "supercritical",
        first_orbits_unstable=bool(ob.n_unstable[0] >= 1),
        orbit_branch=ob,
        orbit_fold=f,
        orbit_fold_W=f.param if f is not None else None,
        orbit_fold_period=2 * math.pi / f.frequency if f is not None else None,
        bistable_window=[h.param, f.param] if f is not None else None,
    )
    return out


# ===================================================================== rotating drum
def _drum_interp(u, s_from, s_to):
    """A drum state [z0, δ] on the cell centres s_from interpolated onto s_to."""
    n = s_from.size
    return np.concatenate([np.interp(s_to, s_from, u[:n]), np.interp(s_to, s_from, u[n:])])


def _real_unstable(lam, im_tol: float = 1e-7) -> int:
    lam = np.asarray(lam)
    return int(np.sum((lam.real > 0) & (np.abs(lam.imag) <= im_tol)))


def drum_hopf(
    s0: float = 100.0,
    *,
    zeta0: float = 0.2,
    mu: float = 0.2,
    beta: float = 3.15,
    dx: float = 0.5,
    dx_detect: float = 2.0,
    omega_start: float = 0.5,
    omega_min: float = 1e-3,
    guess=None,
    regularization: str = "walls",
    convection: str = "G1",
):
    """Hopf point Ω_c of the rotating drum's steady flow on grid dx (the largest Ω at
    which the steady flow loses stability; a SpecialPoint: param = Ω_c, frequency =
    Im λ, u = the state).

    The steady branch is continued on dx_detect from omega_start (where it is stable)
    down in Ω to its first Hopf point; Ω_c is then refined on dx by Newton at fixed Ω
    started from *that branch's state* interpolated in s, and bisection and Brent on
    Re λ in ±8 % of the coarse value (the upper end moved up until the flow there is
    stable, so that the first loss of stability is bracketed). (Newton from the theory profile ``steady_drum_profile``, which
    ignores ζ0, can converge to another, unstable steady state: at ζ0 = 0.1 this gave
    different "Hopf points" on different grids.) `guess` = (Ω, state, s) of an
    already located Hopf point on another grid (s = its cell centres) skips the
    detection. Raises
    RuntimeError if the located point has a real unstable eigenvalue (not the branch
    that loses stability at a Hopf point)."""
    from .adapters import drum_problem
    from .arclength import continuation
    from .bifurcations import hopf_in_parameter
    from .newton import newton
    from .stability import leading_eigenvalues

    kw = dict(
        s0=s0, mu=mu, beta=beta, zeta0=zeta0, regularization=regularization, convection=convection
    )
    if not 0 < omega_min < omega_start < 1:
        raise ParameterError(f"need 0 < omega_min={omega_min:g} < omega_start={omega_start:g} < 1")
    if guess is None:
        pb, grid, start = drum_problem(dx=dx_detect, **kw)
        r0 = newton(pb, start(omega_start), omega_start)
        if not r0.converged:
            raise RuntimeError(f"no steady drum flow found at omega={omega_start:g}, s0={s0:g}")
        br = continuation(
            pb,
            r0.u,
            omega_start,
            direction=-1,
            ds=0.1,
            ds_max=0.5,
            p_min=omega_min,
            max_steps=300,
            stop_after_special=1,
        )
        hopfs = br.points("hopf")
        if not hopfs:
            raise RuntimeError(
                f"no Hopf point for s0={s0:g}, zeta0={zeta0:g} in [{omega_min:g}, "
                f"{omega_start:g}] (stop: {br.stop_reason})"
            )
        h0 = max(hopfs, key=lambda s: s.param)
        if np.any(br.n_unstable[: h0.index + 1] > 0):
            raise RuntimeError("the steady drum branch is unstable above its first Hopf point")
        guess = (h0.param, h0.u, grid.axes_coords[0])
        if dx == dx_detect:
            return h0
    om, u, s_from = guess
    pbf, gridf, _ = drum_problem(dx=dx, **kw)
    u0 = _drum_interp(np.asarray(u, float), np.asarray(s_from, float), gridf.axes_coords[0])
    # the upper end of the bracket must be stable (else the bisection finds where a
    # second pair crosses): step up by 8 % until it is (ζ0 = 0.4: Ω_c moves by +10 %
    # from dx = 2 to dx = 0.5)
    lo, hi = 0.92 * om, 1.08 * om
    for _ in range(12):
        r = newton(pbf, u0, hi, tol=1e-10)
        if not r.converged:
            raise RuntimeError(f"Newton failed at omega={hi:.6g} (dx={dx:g}): {r.message}")
        u0 = r.u
        if not np.any(leading_eigenvalues(pbf.J(u0, hi), 10).real > 0):
            break
        lo, hi = hi, 1.08 * hi
    else:
        raise RuntimeError(f"no stable steady drum flow found up to omega={hi:.6g}")
    hp = hopf_in_parameter(pbf, u0, lo, hi, keep="hi")
    if _real_unstable(hp.eigenvalues) > 0:
        raise RuntimeError(
            f"the point located at omega={hp.param:.6g} (dx={dx:g}) has a real unstable "
            "eigenvalue: Newton left the steady branch"
        )
    return hp
