"""Sec. V: Couette flow with the boundary stress ODE (2D), and 3D vertical-plate shear.

Scenes: couette, couette-stress (Fig. SW), couette-bifurcation (Fig. bifurc), shear-3d.

Measurement rules of the Couette scenes (notes/couette.md):

* the regime comes from the shared classifier (:func:`pde_granular.analysis.classify_regime`)
  on S(t) and V(0,t), with the relaxation time 1/|Re λ| of the discrete sliding state
  (λ: the slowest eigenvalue of its Jacobian) as the time scale a steady label needs; an
  oscillation with regular periods whose amplitude still decays is ``decaying``, one that
  still grows is ``undetermined``;
* a steady value is S at the end of the run; its error estimate is the sum of the grid
  error (runs or discrete steady states at 2·dz, dz, dz/2: Richardson with the measured
  order), the remaining relaxation |Ṡ|/|λ| (λ at the final state) and the truncation of
  the layer at z = −L; it is checked against the exact stationary S(W).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..analysis import attach_checks, check, classify_regime, richardson_error
from ..analysis.regime import mean_crossings
from ..errors import ParameterError
from ..numerics.solvers import SCIPY_SOLVERS, is_explicit_fixed
from ..pdes.couette import BDF_ATOL, CouetteLogPDE, CouettePDE
from ..runner import initial_state_or, run_info, simulate
from .registry import CoveragePoint, Limit, scene

_COUETTE_PAPER = dict(S0=0.1, Gamma=0.01)
_SOLVERS = (
    "scipy-continuous",
    "scipy",
    "runge-kutta",
    "runge-kutta-adaptive",
    "euler",
    "explicit",
    "adams-bashforth",
)
_S_SOURCE = "theory.couette.couette_stationary_stress (exact stationary S(W), Eq. lvl corrected)"

#: parameter ranges shared by the Couette scenes (validated before any work)
_COUETTE_LIMITS = dict(
    S0=Limit(0.0, 10.0, why="S0 = φ1/√(φ2²−φ1²) ≥ 0"),
    Gamma=Limit(
        1e-4,
        10.0,
        why="spring stiffness Γ = γη > 0; the stick phase lasts ~1/Γ and "
        "its remnant 1−ρ ~ e^(−c/Γ): below 1e-4 beyond a run's reach",
    ),
    eta=Limit(0.0, 1e-3, why="background fluidization source η ≥ 0 (0 = the paper's model)"),
    L=Limit(
        10.0,
        2000.0,
        allow=(0,),
        why="depth of the layer; 0 = from the decay length of "
        "the stationary state at W, at least 6/√Γ",
    ),
    dz=Limit(
        0.02,
        1.0,
        why="dz ≤ 1 resolves the fluid/solid front (width ≈ 2√2) and the "
        "boundary-layer decay length 1/√(1−δ) ≥ √2; the error runs use "
        "dz/2 and 2·dz",
    ),
    t_end=Limit(0.0, 1e6, low_inclusive=False, why="run time (per W in the sweeps)"),
    sample=Limit(
        0.0,
        5.0,
        low_inclusive=False,
        why="sampling interval of S and V(0): it must resolve the slip events, a "
        "few time units long",
    ),
    transient=Limit(
        0.0, 1e6, why="≤ 1: fraction of the run, > 1: time, discarded before the extrema analysis"
    ),
    rtol=Limit(1e-12, 1e-3, why="relative tolerance of the error-controlled solvers"),
    dt=Limit(0.0, 1.0, why="time step of the fixed-step solvers; 0 = 0.4·dz²"),
    S_init=Limit(0.0, 10.0, why="initial boundary stress"),
)


def _validate(p, *, error_runs: bool):
    """Checks of the Couette parameters that a range cannot express (before any work)."""
    if p["solver"] not in _SOLVERS:
        raise ParameterError(f"solver={p['solver']!r} must be one of {', '.join(_SOLVERS)}")
    if p.get("form", "auto") not in ("auto", "u", "log"):
        raise ParameterError(f"form={p['form']!r} must be 'auto', 'u' or 'log'")
    if "init" in p and p["init"] not in ("solid", "stationary"):
        raise ParameterError(f"init={p['init']!r} must be 'solid' or 'stationary'")
    if "init" in p and p["init"] == "stationary" and p["W"] <= 0:
        raise ParameterError("init='stationary' needs W > 0 (no sliding state at W=0)")
    if p["t_end"] < 20 * p["sample"]:
        raise ParameterError(
            f"t_end={p['t_end']:g} must be at least 20 × sample={p['sample']:g} "
            "(the regime needs a record of the run)"
        )
    if p["transient"] > 1 and p["transient"] >= p["t_end"]:
        raise ParameterError(
            f"transient={p['transient']:g} (a time, > 1) must be below t_end={p['t_end']:g}"
        )
    if is_explicit_fixed(p["solver"]) and p["dt"] > 0:
        dz_min = p["dz"] / 2 if error_runs else p["dz"]
        if p["dt"] > dz_min**2 / 2:
            raise ParameterError(
                f"dt={p['dt']:g} exceeds the explicit diffusion limit "
                f"dz²/2={dz_min**2 / 2:g} at dz={dz_min:g}"
                + (" (the error run at dz/2)" if error_runs else "")
            )


def _couette_class(p):
    """form="log": w = ln(1−ρ) (CouetteLogPDE, fast with BDF at small Γ); "u": u = 1−ρ
    (CouettePDE); "auto": log for the scipy solvers, u for the explicit ones."""
    form = p.get("form", "auto")
    if form == "auto":
        form = "log" if p["solver"] in SCIPY_SOLVERS else "u"
    if form not in ("u", "log"):
        raise ParameterError(f"form={form!r} must be 'auto', 'u' or 'log'")
    return CouetteLogPDE if form == "log" else CouettePDE


def _auto_depth(eq) -> float:
    """Layer depth when L=0: where the stationary 1−ρ has fallen to 1e−8, and at least
    6/√Γ: the stick phase lasts ~1/Γ and the fluidity remnant it ends with spreads ~2√t
    into the solid; u=0 at z=−L within that reach shortens the period (Γ=1e−3, W=2,
    dz=0.5: P = 686, 806, 878, 940, 992, 996 at L = 30, 45, 60, 90, 135, 200)."""
    return float(max(math.ceil(eq.required_length(1e-8)), math.ceil(6.0 / math.sqrt(eq.Gamma))))


def _couette_eq_grid(p, W=None):
    cls = _couette_class(p)
    eq = cls(W=p["W"] if W is None else W, S0=p["S0"], Gamma=p["Gamma"], eta=p["eta"])
    L = p["L"] if p["L"] > 0 else _auto_depth(eq)
    grid = eq.make_grid(L=L, dz=p["dz"])
    eq.check_length(grid)
    return eq, grid


def _solver_kwargs(p, eq=None, grid=None):
    if p["solver"] in SCIPY_SOLVERS:
        # u form: pure relative tolerance (BDF_ATOL); log form: absolute on w = relative on u
        log = eq is not None and isinstance(eq, CouetteLogPDE)
        return dict(
            solver=p["solver"], method="BDF", rtol=p["rtol"], atol=p["rtol"] if log else BDF_ATOL
        )
    if p["solver"] == "runge-kutta-adaptive":
        return dict(solver="runge-kutta", adaptive=True, tolerance=p["rtol"], dt=1e-3)
    dt = p["dt"] if p["dt"] > 0 else 0.4 * p["dz"] ** 2
    if eq is not None:
        eq.check_dt(dt, grid, p["solver"])
    return dict(solver=p["solver"], dt=dt)


def _run_couette(p, ctx, *, dz=None, store=True):
    """One Couette run; returns (eq, grid, final state, tracker summary, tracker)."""
    from ..trackers.stick_slip import StickSlipTracker

    q = dict(p)
    if dz is not None:
        q["dz"] = dz
    eq, grid = _couette_eq_grid(q)
    state = eq.initial_state(grid, kind=q["init"], S=q["S_init"] if q["init"] == "solid" else None)
    if store:
        state = initial_state_or(ctx, state)  # continuation sweeps (pde-granular sweep)
    tr = StickSlipTracker.for_model(eq, interrupts=q["sample"], transient=q["transient"])
    final, info = simulate(
        eq,
        state,
        t_end=q["t_end"],
        trackers=[tr],
        storage=ctx.out if store else None,
        info=run_info(ctx.scene_name, p) if store else None,
        quiet=True if not store else ctx.quiet,
        **_solver_kwargs(q, eq, grid),
    )
    return eq, grid, final, tr.summary(), tr


# ----------------------------------------------------------------- measurement helpers
def _sliding_modes(eq, grid):
    """(slowest eigenvalue λ of the discrete sliding state, its S) or (nan, nan)."""
    if eq.W <= 0:
        return complex(math.nan, 0.0), math.nan
    u, S, ok = eq.sliding_state(grid)
    if not ok:
        return complex(math.nan, 0.0), math.nan
    return complex(eq.relaxation_modes(grid, u, S, k=1)[0]), S


def _timescale(p, eq, grid, u_end, S_end):
    """The time scale a steady label needs and the slowest eigenvalue of the sliding state:
    1/|Re λ| of the discrete sliding state (Newton) when it is stable; when Newton fails
    (W ≳ 18 at S0=0.1: δ−½ below the resolution of δ), λ at the final state of the run;
    when sliding is unstable, the loading time of the spring."""
    lam_sl, _ = _sliding_modes(eq, grid)
    if lam_sl.real < 0:
        return 1.0 / abs(lam_sl.real), lam_sl
    if not math.isfinite(lam_sl.real) and eq.W > 0:
        lam_f = complex(eq.relaxation_modes(grid, u_end, S_end, k=1)[0])
        if lam_f.real < 0:
            return 1.0 / abs(lam_f.real), lam_sl
    T = _loading_time(p, eq.W)
    return (T if math.isfinite(T) else None), lam_sl


#: depth error of the stick-slip quantities from runs at L and 1.5·L, extrapolated to a
#: semi-infinite layer assuming a 1/L² dependence (the Dirichlet end shifts the decay rate
#: of the fluidity remnant in the stick phase by (π/2L)²): 1/(1 − (1/1.5)²)
_L_FACTOR = 1.8


def _slip_period(tr, p) -> dict:
    """Period of the stick-slip cycle from the slips: the maxima of S, where V(0) crosses W
    upwards (Ṡ = Γ(W − V0) = 0), refined by cubic interpolation; only slips after the
    transient. Returns ``period``, ``n_periods``, ``slip_times``."""
    from ..trackers.stick_slip import level_crossings

    t = np.asarray(tr.times, float)
    cut = p["transient"] if p["transient"] > 1 else t[0] + p["transient"] * (t[-1] - t[0])
    ts = level_crossings(t, tr.V0, p["W"])
    ts = ts[ts >= cut]
    per = float(np.mean(np.diff(ts))) if ts.size >= 2 else math.nan
    return {"period": per, "n_periods": int(max(ts.size - 1, 0)), "slip_times": ts.tolist()}


def _loading_note(t, S, V, W):
    """Why a run is too short for a label, with the run time it would need: the last
    period between slips (V(0) crossing W upwards) when there are two slips, else how long
    S has been loading without a slip (a lower bound of the period). A label needs ≥ 3
    cycles in the second half of the run: t_end ≳ 8 periods."""
    from ..trackers.stick_slip import level_crossings, local_extrema

    slips = level_crossings(t, V, W) if W > 0 else np.empty(0)
    if slips.size >= 2:
        P = float(slips[-1] - slips[-2])
        return (
            f"; measured period ≈ {P:.4g} (last two slips): a label needs ≥ 3 cycles in "
            f"the second half of the run, t_end ≳ {8 * P:.3g}"
        )
    tM, _, _, _ = local_extrema(t, S, rel_prominence=1e-3)
    t_last = tM[-1] if tM.size else t[0]
    ramp = float(t[-1] - t_last)
    if ramp <= 0.25 * (t[-1] - t[0]):
        return ""
    return (
        f"; S has been loading for {ramp:.4g} time units without a slip (the period is "
        f"longer): a label needs ≥ 3 cycles in the second half of the run, t_end ≳ "
        f"{8 * ramp:.3g}"
    )


def _loading_time(p, W):
    """Time the spring needs to load the stress from the sliding value √(½+S0²) to the
    yield value √(1+S0²) with the layer stuck (Ṡ = ΓW): the shortest stick phase."""
    if W <= 0:
        return math.inf
    return (math.sqrt(1 + p["S0"] ** 2) - math.sqrt(0.5 + p["S0"] ** 2)) / (p["Gamma"] * W)


def _regime(t, S, V, *, timescale, rel_amp_tol=0.02):
    """The shared classifier on (S, V0), then the amplitude of a regular oscillation:
    constant (within `rel_amp_tol` over the second half) → ``stick-slip``; decaying →
    ``decaying`` (towards sliding); growing → ``undetermined``.

    Returns (label, reason, RegimeVerdict, amplitude ratio)."""
    t, S, V = (np.asarray(a, float) for a in (t, S, V))
    # the classifier's own amplitude test (undetermined when the swing decays by more than
    # amplitude_tol) is replaced by the finer one below, which also names a decaying
    # oscillation and catches a growing one
    v = classify_regime(
        t,
        {"S": S, "V0": V},
        timescale=timescale,
        periodic_label="stick-slip",
        activity=V,
        rest_level=1e-9,
        amplitude_tol=1.0,
    )
    ratio = math.nan
    if v.label != "stick-slip":
        return v.label, v.reason, v, ratio
    second = t >= t[0] + 0.5 * (t[-1] - t[0])
    ts, ys = t[second], S[second]
    cr = mean_crossings(ts, ys)
    amps = [float(np.ptp(ys[(ts >= a) & (ts < b)])) for a, b in zip(cr[:-1], cr[1:], strict=True)]
    if len(amps) >= 2 and amps[0] > 0:
        ratio = amps[-1] / amps[0]
    if not math.isfinite(ratio) or abs(ratio - 1.0) <= rel_amp_tol:
        return (
            "stick-slip",
            v.reason + (f"; amplitude of S constant within {rel_amp_tol:g} (ratio {ratio:.4g})"),
            v,
            ratio,
        )
    if ratio < 1.0:
        return (
            "decaying",
            (
                f"regular oscillation (period {v.period:.4g}) whose amplitude of S "
                f"decays by {ratio:.3g} over {len(amps) - 1} cycles of the second "
                "half: converging towards steady sliding, not yet relaxed"
            ),
            v,
            ratio,
        )
    return (
        "undetermined",
        (
            f"oscillation (period {v.period:.4g}) still growing: amplitude of S "
            f"×{ratio:.3g} over {len(amps) - 1} cycles; run longer"
        ),
        v,
        ratio,
    )


#: safety factor of the single-mode extrapolation of the remaining relaxation (exact for
#: one mode: at W=50, Γ=0.01 the unscaled estimate is 1.0003 × the true distance)
_RELAX_SAFETY = 1.25


def _relaxation_error(eq, grid, u, S, t, V, W, Gamma):
    """Remaining distance |S(t_end) − S_∞| of a relaxing run, from the slowest eigenvalue
    λ of the Jacobian at the final state: S − S_∞ = Re(D e^{λ(t−t_end)}) for the slowest
    mode, so Ṡ = Re(λD) and S̈ = Re(λ²D), with Ṡ = Γ(W − V0) and S̈ = −Γ V̇0 from the
    record (second-order one-sided difference), give Re D = S(t_end) − S_∞ (exact for one
    mode; for a real λ, D = Ṡ/λ). Uncertainty of the reconstruction: (|λ|Δt)² × the
    envelope |D| (the difference quotient). Returns (1.25 × (|Re D| + uncertainty), λ)."""
    lam = complex(eq.relaxation_modes(grid, u, S, k=1)[0])
    if not lam.real < 0:
        return math.nan, lam
    t, V = np.asarray(t, float), np.asarray(V, float)
    z = Gamma * (W - V[-1])
    if t.size >= 3:
        dt = t[-1] - t[-2]
        zdot = -Gamma * (3 * V[-1] - 4 * V[-2] + V[-3]) / (2 * dt)
    else:
        dt, zdot = 0.0, 0.0
    a, b = lam.real, lam.imag
    if abs(b) <= 1e-9 * abs(lam):
        D = complex(z / a, 0.0)
    else:
        # [a, −b; a²−b², −2ab] · [Re D, Im D] = [Ṡ, S̈]
        Dr, Di = np.linalg.solve(np.array([[a, -b], [a * a - b * b, -2 * a * b]]), [z, zdot])
        D = complex(Dr, Di)
    unc = (abs(lam) * dt) ** 2 * abs(D)
    return _RELAX_SAFETY * (abs(D.real) + unc), lam


#: safety factor of the three-grid Richardson estimate (Roache's grid convergence index):
#: the asymptotic estimate alone is not a bound (at W=5, dz=0.5 it is 0.2 % below the true
#: error, the next order of the truncation error)
_GRID_SAFETY = 1.25
#: formal order of the finite differences (second order in dz) — the cap of the measured order
_FORMAL_ORDER = 2.0


def _grid_error(x_coarse, x, x_fine, *, of="mid"):
    """Grid error of `x` (spacing h) from values at 2h, h, h/2: Richardson with the
    measured order p = log2(|x(2h)−x(h)| / |x(h)−x(h/2)|) (used within [0.5, 2], 2 the
    formal order of the scheme) times
    the safety factor 1.25; when the differences change sign (oscillatory convergence,
    pre-asymptotic coarse value) the finest pair with order 1; when they do not decrease
    (not in the asymptotic range, or dominated by another error) 2 × the larger one.
    ``of="fine"``: the error of `x_fine` instead (the values then are at 4h, 2h, h).

    Returns (error, measured order, how)."""
    vals = (x_coarse, x, x_fine)
    if not all(v is not None and math.isfinite(v) for v in vals):
        return math.nan, math.nan, "a run at 2·dz, dz or dz/2 gave no value"
    d1, d2 = abs(x_coarse - x), abs(x - x_fine)
    if d2 == 0.0 and d1 == 0.0:
        return 0.0, math.nan, "equal at 2·dz, dz and dz/2"
    if (x_coarse - x) * (x - x_fine) < 0 and d1 > d2:
        # oscillatory convergence: the coarse value is not in the asymptotic range (its
        # error has the other sign), the measured order is meaningless; the finest pair
        # with order 1 (the most conservative for a second-order scheme)
        err = richardson_error(
            x, x_fine, 1.0, of="coarse" if of == "mid" else "fine", safety=_GRID_SAFETY
        )
        return (
            err,
            math.nan,
            (
                "oscillatory convergence (the 2·dz value is pre-asymptotic): "
                "finest pair with order 1"
            ),
        )
    if d1 > d2:
        p = math.log2(d1 / d2) if d2 > 0 else math.inf
        # never above the formal order of the scheme: a larger measured order comes from a
        # pre-asymptotic coarse value (W=3.5, dz=1: 3.5, and the estimate 1.02 × the error)
        p_used = min(max(p, 0.5), _FORMAL_ORDER)
        err = richardson_error(
            x, x_fine, p_used, of="coarse" if of == "mid" else "fine", safety=_GRID_SAFETY
        )
        return (
            err,
            p,
            f"Richardson ×{_GRID_SAFETY:g}, measured order {p:.3g}"
            + ("" if p_used == p else f" (used {p_used:g})"),
        )
    return 2.0 * max(d1, d2), math.nan, "differences do not decrease with dz: 2 × the larger one"


def _depth_error(W, S0, L):
    """Change of the stationary S by the layer's truncation at z = −L (u = 0 there instead
    of the tail of Eq. dip): the fluidized depth ∫(1−ρ) loses ≈ 2(1−ρ(−L))/k (the tail
    beyond −L plus its reduction near −L, k = √(1−δ)), and S·∫(1−ρ) = W moves S by
    S·Δ∫/|dW/dS|."""
    from ..theory.couette import (
        couette_stationary_deficit,
        couette_stationary_dW_dS,
        couette_stationary_state,
    )

    S, eps = couette_stationary_state(W, S0)
    uL = float(couette_stationary_deficit(-L, S, S0, eps=eps))
    dI = 2.0 * uL / math.sqrt(0.5 - eps)
    return S * dI / abs(couette_stationary_dW_dS(W, S0))


def _S_check(quantity, value, W, S0, error, *, reason="", floor=1e-12):
    from ..theory.couette import couette_stationary_stress

    ref = couette_stationary_stress(W, S0) if W > 0 else math.nan
    # the reference: S from ε by brentq in ln ε (xtol 1e-14) — S to round-off
    return check(
        quantity,
        value,
        ref,
        error,
        reference_error=4e-16,
        units="",
        source=_S_SOURCE,
        reason=reason,
        floor=floor,
    )


# ----------------------------------------------------------------- couette
_COUETTE_DEFAULTS = dict(
    W=2.0,
    S0=0.1,
    Gamma=0.01,
    eta=0.0,
    L=0.0,
    dz=0.25,
    t_end=2000.0,
    sample=0.25,
    transient=0.5,
    solver="scipy-continuous",
    rtol=1e-7,
    dt=0.0,
    init="solid",
    S_init=1.0,
    error_run=True,
    form="auto",
)


@scene(
    "couette",
    "Couette flow with the boundary-stress ODE: sliding or stick-slip at pulling speed W",
    defaults=_COUETTE_DEFAULTS,
    quick=dict(dz=0.5, t_end=700.0),
    figure="Figs. shear, oscill",
    caption="Fig. shear: profiles ρ(z), V(z) for S0=0.1, Γ=0.01, W=5. Fig. oscill: "
    "relaxation oscillations of σxz and V(0) for S0=0.1, Γ=0.01, W=2. In the stick-slip "
    "regime the profiles are a snapshot at t_end (the title says in which phase).",
    paper="stationary near-surface shear flow at large W, equal to Eq. (dip) with "
    "δ=S²−S0²; relaxation (stick-slip) oscillations at small W (W=2)",
    notes=(1,),
    limits=dict(
        W=Limit(
            0.0,
            100.0,
            why="pulling speed W ≥ 0; the fluidized layer is ≈ W/S "
            "deep, so L grows with W (≈ 2.9 W)",
        ),
        **_COUETTE_LIMITS,
    ),
    coverage=[
        CoveragePoint(dict(W=5.0, t_end=400.0, sample=0.5), label="W=5"),
        CoveragePoint(dict(W=50.0, t_end=500.0, sample=0.5, dz=1.0), label="W=50, dz=1"),
        CoveragePoint(dict(W=50.0, Gamma=1e-3, sample=0.5), slow=True, label="W=50, Gamma=1e-3"),
        CoveragePoint(
            dict(W=10.0, Gamma=1e-3, t_end=1500.0, sample=0.5), slow=True, label="W=10, Gamma=1e-3"
        ),
        CoveragePoint(dict(W=4.0, dz=1.0, t_end=600.0), slow=True, label="W=4, dz=1 (coarsest)"),
        CoveragePoint(
            dict(W=3.2, init="stationary", t_end=800.0),
            slow=True,
            label="W=3.2 near the loss of stability",
        ),
    ],
)
def couette(p, ctx):
    from ..theory.couette import couette_stationary_profile, couette_stationary_state

    _validate(p, error_runs=p["error_run"])
    _couette_eq_grid(p)  # L, W, S0 … checked before any run
    t0 = time.perf_counter()
    eq, grid, final, s, tr = _run_couette(p, ctx)
    wall = time.perf_counter() - t0
    L = -grid.axes_bounds[0][0]
    t, S, V = (np.asarray(a, float) for a in (tr.times, tr.S, tr.V0))
    tau, lam_sl = _timescale(p, eq, grid, eq._u(final), S[-1])
    label, reason, verdict, amp_ratio = _regime(t, S, V, timescale=tau)
    if label == "undetermined" and verdict.cycles < 3:
        reason += _loading_note(t, S, V, p["W"])
    res = {
        "regime": label,
        "regime_reason": reason,
        "S_final": float(S[-1]),
        "S_mean": s["S_mean"],
        "V0_min": s["V0_min"],
        "V0_max": s["V0_max"],
        "S_min": s["S_min"],
        "S_max": s["S_max"],
        "L": L,
        "wall_time_s": wall,
        "sliding_growth_rate": lam_sl.real,
        "sliding_frequency": abs(lam_sl.imag),
        "regime_timescale": verdict.timescale,
        "amplitude_ratio": amp_ratio,
    }
    S_th, eps_th = couette_stationary_state(p["W"], p["S0"]) if p["W"] > 0 else (math.nan, math.nan)
    res["S_stationary_theory"] = S_th
    err = math.nan
    if label == "steady":
        relax, lam = _relaxation_error(eq, grid, eq._u(final), S[-1], t, V, p["W"], p["Gamma"])
        depth = _depth_error(p["W"], p["S0"], L) if p["W"] > 0 else 0.0
        res.update(relaxation_error=relax, depth_error=depth, final_slowest_rate=lam.real)
        why = ""
        if p["error_run"]:
            ends = {}
            for name, dz in (("2dz", 2 * p["dz"]), ("dz/2", p["dz"] / 2)):
                _, _, _, _, tr2 = _run_couette(p, ctx, dz=dz, store=False)
                lab2, _, _, _ = _regime(tr2.times, tr2.S, tr2.V0, timescale=tau)
                ends[name] = tr2.S[-1] if lab2 == "steady" else math.nan
            grid_err, order, how = _grid_error(ends["2dz"], S[-1], ends["dz/2"])
            res["error_details"] = {
                "dz": grid_err,
                "dz_order": order,
                "dz_method": how,
                "relaxation": relax,
                "L": depth,
                "S_final_2dz": ends["2dz"],
                "S_final_dz_half": ends["dz/2"],
            }
            err = grid_err + relax + depth
            res["error_note"] = (
                "error of S_final: grid (runs at 2·dz and dz/2, "
                + how
                + ") + remaining relaxation |Ṡ|/|λ| + truncation at z=−L"
            )
        else:
            why = "error_run=false: the grid error was not measured"
            res["error_note"] = why
        res["error_estimate"] = err
        attach_checks(res, _S_check("S_final", S[-1], p["W"], p["S0"], err, reason=why))
    elif label == "stick-slip":
        s.update(_slip_period(tr, p))
        res["period"] = s["period"]
        res["n_periods"] = s["n_periods"]
        res["slip_times"] = s["slip_times"]
        res["V0_extrema"] = s["V0_extrema"][:40]
        periods = np.diff(s["slip_times"])
        run_err = (
            abs(float(np.mean(periods)) - float(periods[-1])) if periods.size >= 2 else math.nan
        )
        res["period_spread"] = float(np.ptp(periods)) if periods.size else math.nan
        if p["error_run"]:
            # grid: runs at 2·dz and dz/2 (Richardson with the measured order); depth L:
            # |X(2dz, L) − X(2dz, 1.5L)| (the slip fronts reach deep into the layer);
            # run length: |mean period − last period|

            def other(q, dz):
                _, _, _, s_o, tr_o = _run_couette(q, ctx, dz=dz, store=False)
                s_o.update(_slip_period(tr_o, q))
                return s_o

            runs = {
                name: other(p, dz) for name, dz in (("2dz", 2 * p["dz"]), ("dz/2", p["dz"] / 2))
            }
            s3 = other(dict(p, L=1.5 * L), 2 * p["dz"])
            details = {"dz": {}, "dz_order": {}, "L": {}, "run_length": {"period": run_err}}
            for k in ("period", "V0_max", "S_mean"):
                e, order, _ = _grid_error(runs["2dz"][k], s[k], runs["dz/2"][k])
                details["dz"][k], details["dz_order"][k] = e, order
                # the layer's end at z=−L shifts the decay rate of the stick-phase remnant
                # by (π/2L)²: the change with 1.5·L extrapolated in 1/L² (× 1/(1 − 1/1.5²))
                details["L"][k] = _L_FACTOR * abs(runs["2dz"][k] - s3[k])
            res["error_details"] = details
            abs_err = details["dz"]["period"] + details["L"]["period"] + run_err
            res["period_error"] = abs_err
            err = abs_err / s["period"] if s["period"] == s["period"] else math.nan
            res["error_note"] = (
                "relative error of the period: grid (runs at 2·dz and dz/2, "
                "Richardson with the measured order) + depth (change with "
                "1.5·L, extrapolated in 1/L²) + |mean − last period|"
            )
        else:
            res["error_note"] = "error_run=false: the errors were not measured"
        res["error_estimate"] = err
        res["reference"] = (
            "none: the exact S(W) is the sliding state, linearly unstable here "
            f"(growth rate {lam_sl.real:.3g})"
        )
    else:
        res["error_estimate"] = math.nan
        res["error_note"] = f"regime {label}: nothing relaxed to measure ({reason})"
        if p["W"] > 0 and lam_sl.real < 0:
            attach_checks(
                res,
                _S_check(
                    "S_final", S[-1], p["W"], p["S0"], math.nan, reason=f"regime {label}: {reason}"
                ),
            )

    z = grid.axes_coords[0]
    rho, vel = eq.rho(final), eq.velocity_profile(final)
    steady = label == "steady"
    V_end = float(V[-1]) if len(V) else math.nan
    if label == "stick-slip":
        # the profile is a snapshot of an oscillation: say in which phase of it
        phase = "stick phase" if V_end < p["W"] else "slip"
        snapshot = f"snapshot at t={p['t_end']:g} in the {phase} (V(0)={V_end:.3g} vs W)"
    elif steady:
        snapshot = f"steady sliding (t={p['t_end']:g})"
    else:
        snapshot = f"state at t={p['t_end']:g} (regime {label})"

    def draw_profiles(fig, ax):
        # 1 − ρ on a log axis: readable both in a sliding state and in the stick phase,
        # where ρ differs from 1 by ~1e-8 only
        ax[0].semilogy(z, 1.0 - rho, label="simulation")
        ax[1].plot(z, vel, label="simulation")
        if steady and p["W"] > 0:
            ax[0].semilogy(
                z,
                1.0 - couette_stationary_profile(z, S_th, p["S0"], eps=eps_th),
                "--",
                label="Eq. (dip)",
            )
        for a, ylab in ((ax[0], "1 − ρ"), (ax[1], "V(z)  (l/τ)")):
            a.set(xlabel="z (grain sizes l)", ylabel=ylab, xlim=(max(z[0], -40), 0))
        ax[0].legend()
        fig.suptitle(
            f"Couette flow, W={p['W']:g}, S0={p['S0']:g}, Γ={p['Gamma']:g}: {snapshot}",
            fontsize=10,
        )

    def draw_series(fig, ax):
        ax[0].plot(t, S)
        ax[0].set_ylabel(_S_LABEL)
        ax[1].plot(t, V)
        ax[1].set(xlabel="t (τ)", ylabel="V(0, t)  (l/τ)")
        fig.suptitle(f"W={p['W']:g}: {label}")

    ctx.save_figure("couette_profiles.png", draw_profiles, ncols=2, figsize=(8, 3.5), dpi=120)
    ctx.save_figure("couette_timeseries.png", draw_series, nrows=2, figsize=(7, 5), dpi=120)
    return res


# ----------------------------------------------------------------- sweeps (shared)
#: the axis label of the boundary stress: the paper's S (Sec. V A), scaled by the normal
#: stress and the friction parameters
_S_LABEL = "boundary stress S\n= σxz / (σzz √(φ2² − φ1²))"


_SWEEP_CACHE: dict = {}
_SWEEP_KEYS = (
    "S0",
    "Gamma",
    "eta",
    "L",
    "dz",
    "W_min",
    "W_max",
    "W_step",
    "t_end",
    "sample",
    "transient",
    "solver",
    "rtol",
    "dt",
    "S_init",
    "form",
)


def _sweep(p, ctx):
    """W swept up then down with continuation; per W: regime, extrema of V0, S mean.

    Memoised per process on the parameters, so couette-stress and couette-bifurcation
    (same sweep) share one computation in a `reproduce` run.
    """
    key = tuple(p[k] for k in _SWEEP_KEYS)
    reused = key in _SWEEP_CACHE
    if not reused:
        t0 = time.perf_counter()
        result = _sweep_compute(p, ctx)
        _SWEEP_CACHE[key] = (result, time.perf_counter() - t0)
    result, wall = _SWEEP_CACHE[key]
    return result, {"sweep_wall_time_s": wall, "sweep_shared": reused}


def _with_sweep_cost(res, cost, t_start):
    """Report the sweep's cost: a scene that reused the other scene's sweep still
    reports what the sweep took (its own time plus the shared sweep's)."""
    res.update(cost)
    own = time.perf_counter() - t_start
    res["wall_time_s"] = own + (cost["sweep_wall_time_s"] if cost["sweep_shared"] else 0.0)
    return res


def _sweep_values(p):
    Ws = np.round(np.arange(p["W_min"], p["W_max"] + 1e-9, p["W_step"]), 10)
    return Ws


def _validate_sweep(p):
    _validate(dict(p, W=p["W_max"]), error_runs=False)
    if p["W_min"] > p["W_max"]:
        raise ParameterError(f"W_min={p['W_min']:g} must not exceed W_max={p['W_max']:g}")
    n = int(math.floor((p["W_max"] - p["W_min"]) / p["W_step"] + 1e-9)) + 1
    if n > 1000:
        raise ParameterError(
            f"the sweep W_min..W_max in steps of W_step has {n} values (at most 1000): raise W_step"
        )
    if is_explicit_fixed(p["solver"]) and p["dt"] > 0 and p["dt"] > (p["dz"] / 2) ** 2 / 2:
        raise ParameterError(
            f"dt={p['dt']:g} exceeds the explicit diffusion limit at dz/2 "
            "(the steady states at dz/2 are part of the error estimate)"
        )
    _couette_eq_grid(dict(p, W=p["W_max"]))


def _steady_row_error(p, W, grid, S_end, u_end, t, V):
    """Error budget of a steady row of the sweep: the discrete steady states (Newton) at
    2·dz, dz, dz/2 give the grid error (Richardson, measured order); the run's distance
    from its own discrete steady state is measured directly when Newton converges (else
    |Ṡ|/|λ|); plus the truncation at z = −L."""
    eq = CouettePDE(W=W, S0=p["S0"], Gamma=p["Gamma"], eta=p["eta"])
    L = -grid.axes_bounds[0][0]
    S_N = {}
    for name, dz in (("2dz", 2 * p["dz"]), ("dz", p["dz"]), ("dz/2", p["dz"] / 2)):
        g = grid if name == "dz" else eq.make_grid(L=L, dz=dz)
        _, S_dz, ok = eq.sliding_state(g)
        S_N[name] = S_dz if ok else math.nan
    if all(math.isfinite(v) for v in S_N.values()):
        grid_err, order, how = _grid_error(S_N["2dz"], S_N["dz"], S_N["dz/2"])
        relax, how_r = abs(S_end - S_N["dz"]), "distance from the discrete steady state"
    else:
        # no discrete steady state by Newton (δ−½ below the resolution of δ at large W):
        # runs at 2·dz and dz/2 from Eq. (dip), and the relaxation from |Ṡ|/|λ|
        ends = [_steady_run_end(p, W, L, dz) for dz in (2 * p["dz"], p["dz"] / 2)]
        grid_err, order, how = _grid_error(ends[0], S_end, ends[1])
        how = "runs: " + how
        relax, _ = _relaxation_error(eq, grid, u_end, S_end, t, V, W, p["Gamma"])
        how_r = "|Ṡ|/|λ| at the final state"
    depth = _depth_error(W, p["S0"], L)
    return grid_err + relax + depth, dict(
        dz=grid_err,
        dz_order=order,
        dz_method=how,
        relaxation=relax,
        relaxation_method=how_r,
        L=depth,
        S_discrete_steady=S_N["dz"],
    )


def _steady_run_end(p, W, L, dz):
    """S at the end of a run at W on a grid of spacing `dz` from Eq. (dip) (nan unless
    steady)."""
    from ..trackers.stick_slip import StickSlipTracker

    eq = _couette_class(p)(W=W, S0=p["S0"], Gamma=p["Gamma"], eta=p["eta"])
    g = eq.make_grid(L=L, dz=dz)
    tr = StickSlipTracker.for_model(eq, interrupts=p["sample"], transient=p["transient"])
    final, _ = simulate(
        eq,
        eq.initial_state(g, kind="stationary"),
        t_end=p["t_end"],
        trackers=[tr],
        quiet=True,
        **_solver_kwargs(dict(p, dz=dz), eq, g),
    )
    tau, _ = _timescale(p, eq, g, eq._u(final), tr.S[-1])
    label = _regime(tr.times, tr.S, tr.V0, timescale=tau)[0]
    return float(tr.S[-1]) if label == "steady" else math.nan


def _sweep_compute(p, ctx):
    from ..trackers.stick_slip import StickSlipTracker

    Ws = _sweep_values(p)
    q = dict(p, W=float(Ws.max()), L=p["L"])
    eq0, grid = _couette_eq_grid(q)
    out = {}
    for direction, seq in (("up", Ws), ("down", Ws[::-1])):
        state = None
        rows = []
        for W in seq:
            eq = _couette_class(p)(W=float(W), S0=p["S0"], Gamma=p["Gamma"], eta=p["eta"])
            if state is None:
                state = (
                    eq.initial_state(grid, S=p["S_init"])
                    if direction == "up"
                    else eq.initial_state(grid, kind="stationary")
                )
            tr = StickSlipTracker.for_model(eq, interrupts=p["sample"], transient=p["transient"])
            state, _ = simulate(
                eq,
                state,
                t_end=p["t_end"],
                trackers=[tr],
                quiet=True,
                **_solver_kwargs(p, eq, grid),
            )
            s = tr.summary()
            t, S, V = (np.asarray(a, float) for a in (tr.times, tr.S, tr.V0))
            tau, lam_sl = _timescale(p, eq, grid, eq._u(state), float(S[-1]))
            label, reason, _, _ = _regime(t, S, V, timescale=tau)
            ext = s["V0_extrema"] if label != "steady" else [s["V0_mean"]]
            row = dict(
                W=float(W),
                regime=label,
                regime_reason=reason,
                S_mean=s["S_mean"],
                S_final=float(S[-1]),
                S_min=s["S_min"],
                S_max=s["S_max"],
                V0_min=s["V0_min"],
                V0_max=s["V0_max"],
                V0_extrema=[float(x) for x in ext[:60]],
                period=s["period"],
                sliding_growth_rate=lam_sl.real,
            )
            if label == "steady":
                row["S_error"], row["S_error_details"] = _steady_row_error(
                    p, float(W), grid, float(S[-1]), eq._u(state), t, V
                )
            rows.append(row)
        out[direction] = sorted(rows, key=lambda r: r["W"])
    return Ws, out, grid


_SWEEP_DEFAULTS = dict(
    S0=0.1,
    Gamma=0.01,
    eta=0.0,
    L=0.0,
    dz=0.25,
    W_min=1.0,
    W_max=5.0,
    W_step=0.1,
    t_end=1500.0,
    sample=0.25,
    transient=0.5,
    solver="scipy-continuous",
    rtol=1e-7,
    dt=0.0,
    S_init=1.0,
    form="auto",
)
_SWEEP_QUICK = dict(
    dz=0.5, W_min=2.0, W_max=4.25, W_step=0.25, t_end=600.0
)  # t_end: run time per W
_SWEEP_LIMITS = dict(
    W_min=Limit(0.0, 100.0, low_inclusive=False, why="smallest pulling speed"),
    W_max=Limit(0.0, 100.0, low_inclusive=False, why="largest pulling speed"),
    W_step=Limit(1e-3, 10.0, why="step of the sweep in W"),
    **_COUETTE_LIMITS,
)


def _oscillating(r):
    return r["regime"] == "stick-slip"


def _sliding(r):
    return r["regime"] in ("steady", "decaying")


def hopf_point(S0=0.1, Gamma=0.01, L=60.0, dz=0.25, W_bracket=(1.5, 6.0), xtol=1e-4):
    """W where the discrete stationary sliding state loses linear stability (largest
    real part of the eigenvalues of the reduced Jacobian crosses 0; brentq in W).

    The steady state is found by Newton (:meth:`CouettePDE.sliding_state`, exact
    Jacobian) from Eq. (dip); an independent check of the lower edge of the bistable range.
    """
    from scipy.optimize import brentq

    def growth(W):
        eq = CouettePDE(W=W, S0=S0, Gamma=Gamma)
        grid = eq.make_grid(L=L, dz=dz)
        u, S, ok = eq.sliding_state(grid)
        if not ok:
            raise RuntimeError(f"no discrete sliding state found at W={W:g}")
        return float(eq.relaxation_modes(grid, u, S, k=1)[0].real)

    a, b = W_bracket
    ga, gb = growth(a), growth(b)
    if not (ga > 0 > gb):
        return math.nan
    return brentq(growth, a, b, xtol=xtol)


def _symlog_velocity_axis(ax, values) -> None:
    """A symmetric-log y axis for velocities from 0 to O(10): linear below 1, decades
    above, with the ticks 0, 0.5, 1, 2, 5, 10, 20, 50 written as plain numbers."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator

    top = max((v for v in values if math.isfinite(v)), default=1.0)
    ax.set_yscale("symlog", linthresh=1.0, linscale=0.6)
    ticks = [t for t in (0, 0.5, 1, 2, 5, 10, 20, 50, 100, 200) if t <= 1.5 * max(top, 1.0)]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.set_ylim(-0.1, 1.3 * max(top, 1.0))


@scene(
    "couette-bifurcation",
    "Fig. bifurc: extrema of V(0) vs W, swept up and down with continuation",
    defaults=_SWEEP_DEFAULTS,
    quick=_SWEEP_QUICK,
    figure="Fig. bifurc",
    caption="Bifurcation diagram from stationary shear flow to relaxation oscillations: "
    "extrema of V(t) vs W for S0=0.1, Γ=0.01. Periodic oscillations coexist "
    "with steady sliding for 2.6<W<3.6. Open grey symbols: runs not classified as "
    "stick-slip or steady (e.g. a decaying transient on the way up just above the "
    "bistable range): their extrema are those of the transient, not of a limit cycle.",
    paper="subcritical transition with hysteresis; oscillations coexist with sliding for 2.6 < W < 3.6",
    limits=_SWEEP_LIMITS,
    coverage=[
        CoveragePoint(
            dict(W_min=2.5, W_max=3.25, W_step=0.25),
            slow=True,
            floor=0.125,
            label="W 2.5-3.25 step 0.25",
        ),
        CoveragePoint(
            dict(W_min=2.7, W_max=3.1, W_step=0.1),
            slow=True,
            floor=0.05,
            label="W 2.7-3.1 step 0.1",
        ),
        CoveragePoint(
            dict(W_min=2.5, W_max=3.5, W_step=0.25, dz=1.0),
            slow=True,
            floor=0.125,
            label="dz=1, W 2.5-3.5",
        ),
    ],
)
def couette_bifurcation(p, ctx):
    _validate_sweep(p)
    t_start = time.perf_counter()
    (Ws, out, grid), cost = _sweep(p, ctx)
    up, down = out["up"], out["down"]
    # upper edge: the largest W still oscillating on the way up; lower edge: the
    # smallest W still sliding (steady or decaying) on the way down
    osc_up = [r["W"] for r in up if _oscillating(r)]
    W_high = max(osc_up) if osc_up else math.nan
    low_candidates = []
    for r in sorted(down, key=lambda r: -r["W"]):
        if _sliding(r):
            low_candidates.append(r["W"])
        else:
            break
    W_low = min(low_candidates) if low_candidates else math.nan
    L = -grid.axes_bounds[0][0]
    xtol = 1e-4
    try:
        # upper end below W ≈ 18, where δ − ½ of the sliding state leaves double precision
        W_hopf = hopf_point(
            p["S0"],
            p["Gamma"],
            L=L,
            dz=p["dz"],
            xtol=xtol,
            W_bracket=(max(0.05, min(1.5, p["W_min"] / 2)), min(max(6.0, 2 * p["W_max"]), 15.0)),
        )
        hopf_why = "" if math.isfinite(W_hopf) else "sliding does not lose stability in W ≤ 15"
    except RuntimeError as exc:
        W_hopf, hopf_why = math.nan, str(exc)
    # the down sweep brackets the loss of stability of sliding: W_H in (W_low − W_step, W_low]
    bracketed = math.isfinite(W_low) and W_low - p["W_step"] >= p["W_min"] - 1e-9
    W_edge = W_low - p["W_step"] / 2 if bracketed else math.nan
    res = {
        "W": Ws.tolist(),
        "V0_extrema_up": [r["V0_extrema"] for r in up],
        "V0_extrema_down": [r["V0_extrema"] for r in down],
        "regime_up": [r["regime"] for r in up],
        "regime_down": [r["regime"] for r in down],
        "W_bistable_low": W_low,
        "W_bistable_high": W_high,
        "W_sliding_edge": W_edge,
        "W_hopf_linear": W_hopf,
        "W_bistable_paper": [2.6, 3.6],
        "error_estimate": p["W_step"] / 2,
        "error_note": "edges resolved to ±W_step/2 (the lower edge as the midpoint of the "
        "bracket [W_low − W_step, W_low] of the down sweep); W_hopf_linear "
        "(eigenvalues of the discrete steady state at the same dz, L) is the "
        "exact lower edge of the discrete model",
    }
    why = hopf_why or (
        ""
        if bracketed
        else (
            "the down sweep did not bracket the loss of stability of sliding (no non-sliding W "
            "below the last sliding one): extend W_min"
        )
    )
    attach_checks(
        res,
        check(
            "W_sliding_edge",
            W_edge,
            W_hopf,
            p["W_step"] / 2,
            reference_error=xtol,
            source="hopf_point: linear stability of the "
            "discrete sliding state (eigenvalues of its Jacobian)",
            reason=why,
            floor=p["W_step"] / 2,
        ),
    )

    def draw(fig, ax):
        labelled = set()
        for rows, m, c, lab in ((up, "o", "C0", "W increasing"), (down, "x", "C3", "W decreasing")):
            for r in rows:
                # extrema of a sustained cycle (stick-slip) or of a steady run: filled; of a
                # run not classified as either (a decaying transient, too few cycles):
                # open grey symbols, not the extrema of a limit cycle
                cycle = r["regime"] in ("stick-slip", "steady")
                key = (lab, cycle)
                if cycle:
                    style = dict(color=c, ms=4)
                    text = lab
                else:
                    style = dict(color="0.45", mfc="none", ms=5)
                    text = (
                        f"{lab}: regime decaying / undetermined (extrema of the recorded "
                        "transient, not of a limit cycle)"
                    )
                ax.plot(
                    [r["W"]] * len(r["V0_extrema"]),
                    r["V0_extrema"],
                    m,
                    label=text if key not in labelled and r["V0_extrema"] else None,
                    **style,
                )
                if r["V0_extrema"]:
                    labelled.add(key)
        if W_hopf == W_hopf:
            ax.axvline(W_hopf, ls=":", color="k", label=f"Hopf point (linear) W_H={W_hopf:.3f}")
        ax.axvspan(2.6, 3.6, color="0.9", label="paper: bistable 2.6–3.6")
        if math.isfinite(W_low) and math.isfinite(W_high) and W_high >= W_low:
            ax.axvspan(
                W_low - p["W_step"] / 2,
                W_high + p["W_step"] / 2,
                facecolor="none",
                edgecolor=(0.17, 0.63, 0.17, 0.45),
                hatch="//",
                lw=0.0,
                label=f"this sweep: bistable {W_low:g}–{W_high:g} (±{p['W_step'] / 2:g})",
            )
        _symlog_velocity_axis(ax, [v for r in up + down for v in r["V0_extrema"]])
        ax.set(xlabel="pulling speed W (l/τ)", ylabel="extrema of V(0, t)  (l/τ)")
        # below the axes: inside, the legend hid the sweep's points
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=1)

    ctx.save_figure("couette_bifurcation.png", draw, figsize=(6, 6), dpi=120)
    return _with_sweep_cost(res, cost, t_start)


@scene(
    "couette-stress",
    "Fig. SW: boundary stress S vs pulling speed W, simulations vs exact curve",
    defaults=_SWEEP_DEFAULTS,
    quick=_SWEEP_QUICK,
    figure="Fig. SW",
    caption="Dependence of the normalized shear stress S on the pulling speed W for "
    "S0=0.1, Γ=0.01 (circles); solid line: solution (lvl) for stationary flow.",
    paper="S decreases with W towards √(½+S0²)=0.714; non-unique because of the "
    "hysteretic stick-slip/sliding transition; 'weak dependence down to W≈0.5' "
    "(paper-notes item 1: only for W ≳ 3)",
    notes=(1,),
    limits=_SWEEP_LIMITS,
    coverage=[
        CoveragePoint(dict(W_min=5.0, W_max=5.0, W_step=1.0, t_end=300.0, sample=0.5), label="W=5"),
        CoveragePoint(dict(W_min=4.0, W_max=5.0, W_step=1.0), slow=True, label="W 4-5"),
        CoveragePoint(dict(W_min=50.0, W_max=50.0, W_step=1.0), slow=True, label="W=50"),
        CoveragePoint(
            dict(W_min=10.0, W_max=10.0, W_step=1.0, Gamma=1e-3, t_end=1500.0),
            slow=True,
            label="W=10, Gamma=1e-3",
        ),
        CoveragePoint(
            dict(W_min=3.5, W_max=3.5, W_step=1.0, dz=1.0, t_end=1200.0),
            slow=True,
            label="W=3.5, dz=1 (bistable: down branch)",
        ),
    ],
)
def couette_stress(p, ctx):
    from ..theory.couette import couette_asymptote_stress, couette_stationary_stress

    _validate_sweep(p)
    t_start = time.perf_counter()
    (Ws, out, grid), cost = _sweep(p, ctx)
    S_exact = couette_stationary_stress(Ws, p["S0"])
    S_asym = couette_asymptote_stress(Ws, p["S0"])
    res = {
        "W": Ws.tolist(),
        "S_up": [r["S_mean"] for r in out["up"]],
        "S_down": [r["S_mean"] for r in out["down"]],
        "regime_up": [r["regime"] for r in out["up"]],
        "regime_down": [r["regime"] for r in out["down"]],
        "S_exact": S_exact.tolist(),
        "S_asymptote": S_asym.tolist(),
        "S_limit": math.sqrt(0.5 + p["S0"] ** 2),
    }
    recs, errs = [], []
    for d in ("up", "down"):
        for r in out[d]:
            if r["regime"] == "steady":
                recs.append(
                    _S_check(
                        f"S_final[{d}, W={r['W']:g}]", r["S_final"], r["W"], p["S0"], r["S_error"]
                    )
                )
                errs.append(r["S_error"])
    res["S_final_steady"] = {
        d: {f"{r['W']:g}": r["S_final"] for r in out[d] if r["regime"] == "steady"}
        for d in ("up", "down")
    }
    res["S_error_details"] = {
        d: {f"{r['W']:g}": r["S_error_details"] for r in out[d] if r["regime"] == "steady"}
        for d in ("up", "down")
    }
    res["error_estimate"] = max(errs) if errs else math.nan
    res["error_note"] = (
        "largest error estimate of S_final over the steady runs: grid (discrete "
        "steady states at 2·dz, dz, dz/2, Richardson with the measured order) + "
        "distance of the run from its discrete steady state + truncation at z=−L"
    )
    if recs:
        attach_checks(res, *recs)
    else:
        attach_checks(
            res,
            check(
                "S_final",
                math.nan,
                math.nan,
                math.nan,
                source=_S_SOURCE,
                reason="no W of the sweep reached steady sliding",
            ),
        )

    def draw(fig, ax):
        Wf = np.linspace(0.02, max(Ws.max(), 6), 300)
        ax.plot(Wf, couette_stationary_stress(Wf, p["S0"]), "k-", label="exact stationary S(W)")
        ax.plot(
            Wf[Wf > 1.5],
            couette_asymptote_stress(Wf[Wf > 1.5], p["S0"]),
            "k--",
            label="corrected asymptote",
        )
        ax.plot(Ws, res["S_up"], "o", mfc="none", label="simulation, W up")
        ax.plot(Ws, res["S_down"], "x", label="simulation, W down")
        ax.axhline(res["S_limit"], color="0.6", lw=0.8)
        ax.set(xlabel="pulling speed W (l/τ)", ylabel="time-averaged " + _S_LABEL)
        ax.legend(fontsize=8)

    ctx.save_figure("couette_stress.png", draw, figsize=(6, 4), dpi=120)
    return _with_sweep_cost(res, cost, t_start)


# ----------------------------------------------------------------- 3D shear
_SHEAR3D_LIMITS = dict(
    L=Limit(10.0, 1000.0, why="half gap between the plates"),
    c0=Limit(1.0, 1e3, low_inclusive=False, why="P = c0·g·L, c0 > 1 (Janssen)"),
    sigma_xy=Limit(0.0, 1e4, why="shear stress σxy ≥ 0 (also P > √(g²L²+σxy²) is required)"),
    phi0=Limit(0.0, 10.0, low_inclusive=False, why="tangent of the dynamic repose angle"),
    phi1=Limit(0.0, 10.0, low_inclusive=False, why="tangent of the static repose angle (> phi0)"),
    g=Limit(0.0, 1e3, low_inclusive=False, why="gravity (stress unit)"),
    dz=Limit(
        0.005,
        0.5,
        why="dz ≤ 0.5 resolves the fluid/solid front (width ≈ 2√2) and the "
        "tail; the error runs use 2·dz and 4·dz",
    ),
    t_end=Limit(
        50.0,
        1e5,
        why="relaxation time to the steady state (the front mode relaxes "
        "at a rate ≈ 0.01 at the defaults)",
    ),
    u_fit_min=Limit(
        1e-10,
        1e-2,
        why="lower end of the fitted tail 1−ρ: at least 4 decades "
        "above the solver's absolute tolerance 1e-14 on ρ",
    ),
    u_fit_max=Limit(1e-10, 0.1, why="upper end of the fitted tail (linear regime, 1−ρ ≪ 1)"),
)


def _gaussian_fit(s, logu):
    """Fit ln(1−ρ) = a − b s − c s² (s = distance into the solid); returns (b, c)."""
    c2, c1, _ = np.polyfit(s, logu, 2)
    return -c1, -c2


_SHEAR3D_ATOL = 1e-14


def _shear3d_relax(eq, grid, state, t_start, t_end):
    final, _ = simulate(
        eq,
        state,
        t_start=t_start,
        t_end=t_end,
        solver="scipy-continuous",
        method="BDF",
        rtol=1e-10,
        atol=_SHEAR3D_ATOL,
        jac_sparsity=eq.jacobian_sparsity(state),
        quiet=True,
    )
    return final


def _remaining_drift(c_a, c_b, c_end):
    """Remaining change of a quantity converging geometrically, from its values at three
    equally spaced times: d2·r/(1−r), r = d2/d1 (d1 = c_b − c_a, d2 = c_end − c_b),
    r capped at 0.9; |d2| when the changes alternate in sign."""
    d1, d2 = c_b - c_a, c_end - c_b
    if not all(math.isfinite(v) for v in (d1, d2)):
        return math.nan
    if d2 == 0.0:
        return 0.0
    r = d2 / d1 if d1 != 0.0 else math.inf
    if r <= 0:
        return abs(d2)
    r = min(r, 0.9)
    return abs(d2) * r / (1.0 - r)


def _sim_tail_fit(y, rho, p):
    """(b, c, window, yf) of the continuous-window Gaussian fit of a simulated profile
    (cubic spline of ln(1−ρ) through the cell centres of the tail); None without a tail."""
    from scipy.interpolate import CubicSpline

    from ..theory.couette import gaussian_tail_fit
    from ..trackers.front import level_crossing

    u = 1.0 - rho
    yf = level_crossing(y, rho, 0.5, which="last")
    if not math.isfinite(yf):
        return None
    # the contiguous tail below the front down to where 1−ρ falls to u_fit_min/100
    top = int(np.searchsorted(y, yf + 2.0))
    below = np.nonzero(u[:top] <= 1e-2 * p["u_fit_min"])[0]
    start = int(below[-1]) + 1 if below.size else 0
    ys, us = y[start:top], u[start:top]
    if ys[ys < yf].size < 8 or us[0] >= p["u_fit_min"]:
        return None
    out = []
    # the fit and its sensitivity to an absolute error of ρ at the solver's atol (1e-14)
    for shift in (0.0, _SHEAR3D_ATOL):
        spline = CubicSpline(ys, np.log(us + shift))
        try:
            out.append(gaussian_tail_fit(spline, yf, float(ys[0]), p["u_fit_min"], p["u_fit_max"]))
        except (ParameterError, ValueError):
            return None
    (b, c, win), (_, c_shift, _) = out
    return b, c, win, yf, abs(c_shift - c)


def _shear3d_run(p, dz):
    from ..pdes.vertical_shear import VerticalShearPDE

    eq = VerticalShearPDE(
        L=p["L"], c0=p["c0"], sigma_xy=p["sigma_xy"], phi0=p["phi0"], phi1=p["phi1"], g=p["g"]
    )
    grid = eq.make_grid(dz=dz)
    state = eq.initial_state(grid)
    # relax in three legs: the fits at 1/2, 3/4 and the end give the remaining drift
    y = grid.axes_coords[0]
    fits, t0 = [], 0.0
    for frac in (0.5, 0.75, 1.0):
        state = _shear3d_relax(eq, grid, state, t0, frac * p["t_end"])
        t0 = frac * p["t_end"]
        fits.append(_sim_tail_fit(y, state.data, p))
    final = state
    rho = final.data
    u = 1.0 - rho
    fit = fits[-1]
    if fit is None:
        return dict(
            eq=eq,
            y=y,
            rho=rho,
            v=eq.velocity_profile(final),
            yf=math.nan,
            solid=True,
            max_u=float(u.max()),
        )
    b, c, (s_lo, s_hi), yf, c_tol = fit
    c_hist = [f[1] if f is not None else math.nan for f in fits]
    # the same fit on the half of the window nearer the front (spread of c over the tail)
    mask = (y < yf) & (u < p["u_fit_max"]) & (u > p["u_fit_min"])
    s = yf - y[mask]
    half = s <= s.min() + 0.5 * (s.max() - s.min())
    _, c_half = _gaussian_fit(s[half], np.log(u[mask][half]))
    v = eq.velocity_profile(final)
    bv, cv = _gaussian_fit(s, np.log(v[mask]))
    # WKB exponent −∫_y^{y_f} √(1−δ) over the same window, fitted the same way
    yy = np.linspace(yf - s_hi, yf, 4001)
    root = np.sqrt(np.maximum(1.0 - eq.delta_at(yy), 0.0))
    Phi = -np.concatenate([[0.0], np.cumsum(0.5 * (root[1:] + root[:-1]) * np.diff(yy))])
    Phi = Phi[-1] - Phi  # −∫_y^{y_f}
    sw = yf - yy
    win = sw >= s_lo
    _, c_wkb_exp = _gaussian_fit(sw[win], Phi[win])
    # with the first-order WKB amplitude (1−δ)^{−1/4}
    amp = -0.25 * np.log(np.maximum(1.0 - eq.delta_at(yy), 1e-300))
    _, c_wkb_range = _gaussian_fit(sw[win], (Phi + amp)[win])
    return dict(
        c_wkb_exp=c_wkb_exp,
        eq=eq,
        y=y,
        rho=rho,
        v=v,
        yf=yf,
        b=b,
        c=c,
        c_half=c_half,
        cv=cv,
        c_wkb_range=c_wkb_range,
        state=final,
        s_range=(s_lo, s_hi),
        c_history=c_hist,
        c_relax=_remaining_drift(*c_hist),
        c_tol=c_tol,
        rate=float(np.abs(eq.evolution_rate(final).data).max()),
    )


@scene(
    "shear-3d",
    "3D shear between vertical plates: Gaussian tail of ρ and v near the moving wall",
    defaults=dict(
        L=100.0,
        c0=2.0,
        sigma_xy=10.0,
        phi0=0.5,
        phi1=0.6,
        g=1.0,
        dz=0.05,
        t_end=400.0,
        u_fit_min=1e-9,
        u_fit_max=1e-3,
    ),
    quick=dict(dz=0.1),
    figure="Sec. V B (no figure)",
    caption="1−ρ ∝ exp[√(1−δ(0)) y − δ'(0) y²/(4√(1−δ(0)))]: Gaussian correction in 3D",
    paper="Gaussian correction to the exponential velocity profile with coefficient "
    "δ'/(4√(1−δ)), independent of the shear rate to first order (no numbers)",
    notes=(9,),
    limits=_SHEAR3D_LIMITS,
    coverage=[
        CoveragePoint(dict(t_end=300.0), slow=True, label="defaults (quick)"),
        CoveragePoint(dict(sigma_xy=12.0, t_end=300.0), slow=True, label="sigma_xy=12"),
        CoveragePoint(dict(c0=1.8, t_end=300.0), slow=True, label="c0=1.8 (δ > 1 at the wall)"),
        CoveragePoint(
            dict(dz=0.05, u_fit_min=1e-10, u_fit_max=1e-4, t_end=300.0),
            slow=True,
            label="dz=0.05, deeper window",
        ),
    ],
)
def shear_3d(p, ctx):
    from ..pdes.vertical_shear import VerticalShearPDE
    from ..theory.couette import (
        gaussian_tail_fit,
        vertical_shear_stationary_state,
        wkb_gaussian_coefficient,
    )

    if not p["u_fit_max"] >= 10 * p["u_fit_min"]:
        raise ParameterError(
            f"u_fit_max={p['u_fit_max']:g} must be at least 10 × "
            f"u_fit_min={p['u_fit_min']:g} (the fitted window of the tail)"
        )
    # the model's own checks (φ1 > φ0, P > √(g²L²+σxy²)) before any run
    VerticalShearPDE(
        L=p["L"], c0=p["c0"], sigma_xy=p["sigma_xy"], phi0=p["phi0"], phi1=p["phi1"], g=p["g"]
    )
    r = _shear3d_run(p, p["dz"])
    eq = r["eq"]
    if r.get("solid"):
        # the fluidized layer did not survive: the region with δ > ½ next to the wall is
        # too thin to hold a stationary fluid layer, and the gap relaxed to solid
        return {
            "front_position": math.nan,
            "gaussian_coefficient": math.nan,
            "wkb_coefficient": math.nan,
            "delta_at_wall": float(eq.delta_at(0.0)),
            "regime": "solid",
            "regime_reason": f"max 1−ρ = {r['max_u']:.3g} at t_end: no fluid/solid front",
            "max_fluidity": r["max_u"],
            "error_estimate": math.nan,
            "error_note": "no fluid layer: nothing to fit",
        }
    # grid error: runs at 2·dz and 4·dz, Richardson with the measured order for the dz run
    coarse = {m: _shear3d_run(p, m * p["dz"]) for m in (2, 4)}
    c2, c4 = (coarse[m].get("c", math.nan) for m in (2, 4))
    grid_err, order, how = _grid_error(c4, c2, r["c"], of="fine")
    relax, tol_err = r["c_relax"], r["c_tol"]
    err = grid_err + relax + tol_err
    # independent reference: the stationary BVP (collocation, no grid, no time stepping),
    # fitted the same way over its own window; its tolerance effect as reference error
    ref = {}
    for tol in (1e-8, 1e-10):
        try:
            w = vertical_shear_stationary_state(
                eq.delta_at, p["L"], r["y"], 1.0 - r["rho"], tol=tol
            )
            _, c_ref, _ = gaussian_tail_fit(w, w.yf, -p["L"], p["u_fit_min"], p["u_fit_max"])
            ref[tol] = (c_ref, w.yf)
        except (RuntimeError, ParameterError) as exc:
            ref[tol] = (math.nan, math.nan)
            ref["error"] = str(exc)
    c_ref, yf_ref = ref[1e-10]
    ref_err = abs(ref[1e-8][0] - c_ref) + 1e-12
    d_f, dd_f = float(eq.delta_at(r["yf"])), float(eq.ddelta(r["yf"]))
    d_w = float(eq.delta_at(0.0))
    # the local WKB coefficient needs δ < 1 where it is evaluated
    c_wkb = wkb_gaussian_coefficient(d_f, dd_f) if d_f < 1 else math.nan
    c_wkb_wall = wkb_gaussian_coefficient(d_w, float(eq.ddelta(0.0))) if d_w < 1 else math.nan
    res = {
        "regime": "fluidized wall layer",
        "regime_reason": (
            f"steady: max |ρ_t| = {r['rate']:.2g} at t_end; Gaussian coefficient "
            f"{r['c_history'][0]:.6g}, {r['c_history'][1]:.6g}, "
            f"{r['c_history'][2]:.6g} at t_end/2, 3t_end/4, t_end "
            f"(remaining drift {relax:.2g})"
        ),
        "front_position": r["yf"],
        "front_position_exact": yf_ref,
        "delta_at_front": d_f,
        "delta_at_wall": float(eq.delta_at(0.0)),
        "gaussian_coefficient": r["c"],
        "gaussian_coefficient_exact": c_ref,
        "gaussian_coefficient_velocity": r["cv"],
        "linear_coefficient": r["b"],
        "linear_coefficient_wkb": math.sqrt(1 - d_f),
        "wkb_coefficient": c_wkb,
        "wkb_coefficient_fit_range": r["c_wkb_range"],
        "wkb_coefficient_fit_range_exponent_only": r["c_wkb_exp"],
        "wkb_coefficient_at_wall": c_wkb_wall,
        "fit_range_s": r["s_range"],
        "fit_range_spread": abs(r["c"] - r["c_half"]),
        "max_rate_final": r["rate"],
        "wkb_fit_range_minus_exact": r["c_wkb_range"] - c_ref,
        "error_estimate": err,
        "error_details": {
            "dz": grid_err,
            "dz_order": order,
            "dz_method": how,
            "relaxation": relax,
            "tolerance": tol_err,
            "c_2dz": c2,
            "c_4dz": c4,
        },
        "error_note": (
            "error of gaussian_coefficient: grid (runs at 2·dz and 4·dz, "
            + how
            + ") + remaining relaxation (geometric extrapolation of its values at "
            "t_end/2, 3t_end/4, t_end) + the change of the fit by an absolute "
            "error 1e-14 (the solver's atol) of ρ"
        ),
    }
    attach_checks(
        res,
        check(
            "gaussian_coefficient",
            r["c"],
            c_ref,
            err,
            reference_error=ref_err,
            source="theory.couette.vertical_shear_stationary_state (stationary BVP by collocation, "
            "fitted over the same window of 1−ρ)",
            reason=ref.get("error", ""),
            floor=1e-9,
        ),
    )

    y, rho_f, v_f, yf = r["y"], r["rho"], r["v"], r["yf"]

    def draw(fig, ax):
        keep = y > -40
        ax[0].plot(y[keep], rho_f[keep])
        ax[0].axvline(yf, ls=":", color="k")
        ax[0].set(xlabel="y (grain sizes l)", ylabel="ρ")
        ax[1].plot(y[keep], v_f[keep])
        ax[1].set(xlabel="y (l)", ylabel="v(y) − v(−L)  (l/τ)")
        s = yf - y
        m = (s > 0) & (1 - rho_f > 1e-14) & keep
        ax[2].semilogy(s[m], 1 - rho_f[m], label="1−ρ (simulation)")
        b, c = r["b"], r["c"]
        i0 = np.argmin(np.abs(s - r["s_range"][0]))
        ref_line = (1 - rho_f[i0]) * np.exp(-b * (s[m] - s[i0]) - c * (s[m] ** 2 - s[i0] ** 2))
        ax[2].semilogy(
            s[m],
            ref_line,
            "--",
            label=f"Gaussian fit c={c:.5f}\nexact (BVP) {c_ref:.5f}\n"
            f"WKB, same window {r['c_wkb_range']:.5f}",
        )
        ax[2].set(xlabel="distance from the front y_f − y (l)", ylabel="1−ρ")
        ax[2].legend(fontsize=7, loc="lower left")

    ctx.save_figure("shear3d_profiles.png", draw, ncols=3, figsize=(11, 3.5), dpi=120)
    return res


# ----------------------------------------------------------------- work–precision
_WP_COUETTE_SOLVERS = (
    "scipy-continuous-BDF",
    "scipy-continuous-Radau",
    "scipy-BDF",
    "runge-kutta",
    "euler",
    "newton",
)


def _wp_couette_point(p, solver, dz):
    """(S at the end, wall time, note) of one steady Couette run at W from the exact
    stationary state (Eq. dip with the exact S(W)), relaxed to the discrete steady state."""
    explicit = solver in ("runge-kutta", "euler")
    cls = CouettePDE if explicit or solver == "newton" else CouetteLogPDE
    eq = cls(W=p["W"], S0=p["S0"], Gamma=p["Gamma"])
    grid = eq.make_grid(L=p["L"], dz=dz)
    state = eq.initial_state(grid, kind="stationary")
    t0 = time.perf_counter()
    if solver == "newton":
        _, S, ok = eq.sliding_state(grid)
        return (
            (S if ok else math.nan),
            time.perf_counter() - t0,
            "Newton on the discrete steady state",
        )
    if explicit:
        kw = dict(solver=solver, dt=0.4 * dz * dz)
    else:
        name, _, method = solver.rpartition("-")
        kw = dict(solver=name, method=method, rtol=p["rtol"], atol=p["rtol"], dt=None)
    final, _ = simulate(eq, state, p["t_end"], quiet=True, **kw)
    return eq.get_scalars(final)["S"], time.perf_counter() - t0, f"t_end={p['t_end']:g}"


@scene(
    "work-precision-couette",
    "steady boundary stress S error against the exact S(W) vs wall time, per solver and dz",
    defaults=dict(
        W=5.0,
        S0=0.1,
        Gamma=0.01,
        L=60.0,
        t_end=300.0,
        rtol=1e-8,
        dzs=[0.5, 0.25, 0.125],
        explicit_dzs=[0.5],
        solvers=list(_WP_COUETTE_SOLVERS),
    ),
    quick=dict(
        dzs=[0.5, 0.25, 0.1],
        t_end=200.0,
        solvers=["scipy-continuous-BDF", "scipy-continuous-Radau", "runge-kutta", "newton"],
    ),
    limits=dict(
        W=Limit(3.5, 100.0, why="a stable sliding state (W above the Hopf point)"),
        S0=_COUETTE_LIMITS["S0"],
        Gamma=_COUETTE_LIMITS["Gamma"],
        L=_COUETTE_LIMITS["L"],
        t_end=Limit(0.0, 1e5, low_inclusive=False),
        rtol=_COUETTE_LIMITS["rtol"],
        dzs=Limit(0.02, 1.0),
        explicit_dzs=Limit(0.1, 1.0, why="explicit runs take t_end/(0.4·dz²) steps"),
    ),
    figure="(work–precision)",
    caption="Error of the steady boundary stress S of Couette flow (W=5, S0=0.1, Γ=0.01) "
    "against the exact stationary S(W), vs the wall time of the run, per solver and dz; "
    "every run starts from the exact continuum steady state (Eq. dip).",
)
def work_precision_couette(p, ctx):
    """Each point one run: SciPy BDF/Radau through ``scipy-continuous`` (log form, its
    exact sparse Jacobian), py-pde's ``scipy`` BDF (restarted at every interrupt), py-pde's
    fixed-step RK4 and Euler (u form, dt = 0.4·dz²) and Newton on the discrete steady
    state (no time integration); the error of its final S against the exact S(W) (the
    grid error of the second-order scheme, ≈ 1.7e-5·dz², once relaxed). A first run per
    scipy-continuous/Newton solver at the coarsest dz loads the cached kernels; py-pde
    compiles its explicit steppers and the ``scipy`` right-hand side at every solve, which
    stays in their wall time). Quick: without py-pde's ``scipy`` and ``euler`` (their
    compilation dominates; the default runs them)."""
    from ..theory.couette import couette_stationary_stress

    for s in p["solvers"]:
        if s not in _WP_COUETTE_SOLVERS:
            raise ParameterError(f"solver {s!r} unknown; allowed: {', '.join(_WP_COUETTE_SOLVERS)}")
    for dz in p["explicit_dzs"]:
        if dz not in p["dzs"]:
            raise ParameterError(f"explicit_dzs: {dz:g} is not among dzs={p['dzs']}")
    S_ex = couette_stationary_stress(p["W"], p["S0"])
    ref = "exact stationary S(W) (theory.couette.couette_stationary_stress)"
    dzs = sorted((float(d) for d in p["dzs"]), reverse=True)
    rows = []
    for solver in p["solvers"]:
        levels = [d for d in dzs if d in p["explicit_dzs"]] if is_explicit_fixed(solver) else dzs
        if solver.startswith("scipy-continuous") or solver == "newton":
            # cached kernels: load them before the clock runs (py-pde's own solvers
            # compile at every solve, so a warm-up would not change their times)
            _wp_couette_point(dict(p, t_end=min(p["t_end"], 5.0)), solver, levels[0])
        for dz in levels:
            S, wall, note = _wp_couette_point(p, solver, dz)
            rows.append(
                {
                    "scheme": "second-order finite differences",
                    "solver": solver,
                    "resolution": dz,
                    "wall_s": wall,
                    "error": abs(S - S_ex),
                    "reference": ref,
                    "note": note,
                }
            )

    def draw(fig, ax):
        from ..plotting import draw_work_precision

        draw_work_precision(
            ax,
            rows,
            ylabel="|S − S(W)|\n(S = σxz / (σzz √(φ2² − φ1²)))",
            title=f"Couette steady stress, W={p['W']:g}, S0={p['S0']:g}, Γ={p['Gamma']:g}",
        )

    ctx.save_figure("work_precision_couette.png", draw, figsize=(5.8, 4.2))
    return {
        "work_precision": rows,
        "S_stationary_theory": S_ex,
        "error_estimate": 4e-16,
        "error_estimate_of": "the reference S(W) (exact); the errors are measured against it",
    }
