"""Scenes of Sec. IV: deep avalanches (Fig. deep_aval) and the rotating drum
(Figs. drum2, drum2a, drum4).

All runs use :class:`~pde_granular.numerics.solvers.subcycled_euler.SubcycledEulerSolver` (py-pde name
``"deep-layer-euler"``): a fixed outer step ``dt`` (seen by trackers, storage and the
drum noise) split into state-dependent explicit sub-steps that keep z0 ≥ 0 and δ stable;
every scene takes ``--set splitting=lie|strang|forward-backward`` (first / second / first
order in the sub-step; forward-backward takes the δ flux from the updated z0 and needs
~10× fewer sub-steps in deep layers,
default ``pdes.deep_layer.DEFAULT_SPLITTING``). ``work-precision-drum`` measures error
against wall time for both.
The drum is slow (Ω ~ 0.01, avalanche periods ~ 10²–10³): the default run lengths are
several periods; the quick settings shorten runs and coarsen grids (documented in each
scene).

Finding of this implementation (see notes/drum.md): with F evaluated accurately the
steady drum flow is linearly unstable for small Ω (the bulk branch δ*(z0) of F = 0 has
∂F/∂z0 > 0, stabilised only by the δ flux at wavenumbers k² > ∂F/∂z0): the leading
eigenvalue of the linearized equations at the steady state crosses Re λ = 0 at the Hopf
threshold Ω_H = 0.0295 for s0 = 100 (0.065 for s0 = 50; dx = 1), so the model avalanches
at the paper's Ω = 0.004–0.005 and flows steadily only above Ω_H.

Regime labels come from the shared classifier (:func:`classify_drum`); steady profiles
are checked against the SciPy BVP of the full steady equations
(:func:`pde_granular.theory.drum.steady_drum_bvp`) and against Eq. (jj), which neglects
the wall regularization (its distance from the BVP is its reference error).
"""

from __future__ import annotations

import math

import numpy as np

from ..analysis import attach_checks, check, richardson_error
from ..errors import ParameterError
from ..pdes.deep_layer import DEFAULT_SPLITTING, SPLITTINGS, DeepLayerPDE
from ..pdes.rotating_drum import RotatingDrumPDE, hopf_threshold, steady_from_theory
from ..runner import initial_state_or, run_info, simulate
from ..theory.drum import (
    cube_root_profile,
    steady_drum_bvp,
    steady_drum_flux,
    steady_drum_profile,
)
from .registry import CoveragePoint, Limit, scene

__all__ = [
    "front_ripple",
    "stepper_fixed_point_error",
    "run_drum",
    "drum_state",
    "drum_tracker",
    "classify_drum",
    "rotation_time",
    "steady_drum_checks",
    "wall_corrected_flux",
    "wake_trend",
]

SOLVER = "deep-layer-euler"


# ---------------------------------------------------------------------------------------
# deep-avalanche
# ---------------------------------------------------------------------------------------


class _WakeTracker:
    """δ and z0 averaged over the middle 60 % of the fluidized region (z0 > level) and
    the positions of its two edges, at every call (a CallbackTracker target)."""

    def __init__(self, level):
        self.level = level
        self.rows = []  # (t, delta_wake, z0_wake, x_first, x_last)

    def add(self, state, t):
        z0 = np.asarray(state[0].data)
        d = np.asarray(state[1].data)
        x = state.grid.axes_coords[0]
        on = np.nonzero(z0 > self.level)[0]
        if on.size == 0 or on[-1] - on[0] <= 10:
            return
        i0, i1 = on[0], on[-1]
        m = (i1 - i0) // 5
        mid = slice(i0 + m, i1 - m + 1)
        self.rows.append(
            (float(t), float(np.mean(d[mid])), float(np.mean(z0[mid])), float(x[i0]), float(x[i1]))
        )

    def arrays(self):
        a = np.array(self.rows, float).reshape(-1, 5)
        return {k: a[:, i] for i, k in enumerate(("t", "delta", "z0", "x_first", "x_last"))}


def _run_deep(p, dx, ctx=None, store=False):
    from pde.trackers import CallbackTracker

    from ..trackers import FrontTracker

    eq = DeepLayerPDE(
        mu=p["mu"], beta=p["beta"], convection=p["convection"], splitting=p["splitting"]
    )
    grid = eq.make_grid(L=p["L"], dx=dx)
    state = eq.initial_state(
        grid,
        delta0=p["delta0"],
        z0_background=p["z0_background"],
        bump_amplitude=p["bump_amplitude"],
        bump_x=p["bump_x"],
        bump_width=p["bump_width"],
    )
    interval = p["sample_interval"]
    up = FrontTracker(p["front_level"], field=0, which="first", interrupts=interval)
    down = FrontTracker(p["front_level"], field=0, which="last", interrupts=interval)
    wake = _WakeTracker(p["front_level"])
    frames = []
    snap = CallbackTracker(
        lambda s, t: frames.append((t, s.copy())),
        interrupts=p["t_end"] / max(p["n_profiles"] - 1, 1),
    )
    final, info = simulate(
        eq,
        state,
        p["t_end"],
        dt=p["dt"],
        solver=SOLVER,
        trackers=[up, down, snap, CallbackTracker(wake.add, interrupts=interval)],
        storage=ctx.out if (store and ctx is not None) else None,
        info=run_info(ctx.scene_name if ctx else "deep-avalanche", p),
        quiet=True if ctx is None else ctx.quiet,
    )
    t_min = p["t_end"] * p["fit_after"]
    v_up, e_up = up.speed(fit_fraction=1.0, t_min=t_min)
    v_down, e_down = down.speed(fit_fraction=1.0, t_min=t_min)
    x = grid.axes_coords[0]
    w = wake.arrays()
    return {
        "eq": eq,
        "final": final,
        "frames": frames,
        "v_up": -v_up,
        "v_down": v_down,
        "fit_err": max(e_up, e_down),
        "x": x,
        "wake": w,
        "wake_final": float(w["delta"][-1]) if w["t"].size else math.nan,
        "clipped": float(np.sum(info.get("solver", {}).get("post_step_data", [0.0]))),
    }


def front_ripple(x, z0, level: float = 1.0, width: float = 40.0) -> tuple[float, float]:
    """Grid-scale ripple of z0 at the uphill (first) and downhill (last) front: over the
    window from 5 cells outside the front (z0 = `level`) to `width` into the fluidized
    region, the total variation of z0 that the [1, 2, 1]/4 filter removes (it annihilates
    the two-cell mode and keeps monotone parts and broad extrema), relative to max z0 in
    the window. 0 for a resolved front; NaN without a fluidized region."""
    z = np.asarray(z0, float)
    dx = float(x[1] - x[0])
    on = np.nonzero(z > level)[0]
    if on.size == 0:
        return math.nan, math.nan
    m = max(int(round(width / dx)), 4)
    out = []
    for a, b in ((on[0] - 5, on[0] + m), (on[-1] - m, on[-1] + 6)):
        w = z[max(a, 0) : min(b, z.size)]
        if w.size < 5:
            out.append(math.nan)
            continue
        smooth = 0.25 * (w[:-2] + 2.0 * w[1:-1] + w[2:])
        tv = np.abs(np.diff(w[1:-1])).sum()
        out.append(float((tv - np.abs(np.diff(smooth)).sum()) / w.max()))
    return out[0], out[1]


#: changes of δ_w below this over a trend spacing count as a plateau (coarse grids, dx = 2,
#: make δ_w fluctuate by ~0.01 around it)
PLATEAU_TOL = 0.05


def wake_trend(t, delta, spacing):
    """Limit of the wake slope δ_w(t) for t → ∞ from its tail.

    Aitken's Δ² on δ_w at t_end − 2Δ, t_end − Δ, t_end (Δ = `spacing`) and again with
    Δ/2; the limit is the Δ/2 value, its error the larger of the difference of the two
    extrapolations and the remaining change |limit − δ_w(t_end)|. A tail whose changes do
    not shrink geometrically (ratio outside (0, 1)) is a plateau if every change is below
    PLATEAU_TOL (limit δ_w(t_end), error the sum of the changes over the last two
    spacings), else the limit is NaN with the reason. Returns (limit, error, slope at the
    end, reason)."""
    t = np.asarray(t, float)
    d = np.asarray(delta, float)
    if t.size < 8 or t[-1] - t[0] < 2 * spacing:
        return math.nan, math.nan, math.nan, "the wake was sampled over less than 2 spacings"

    def aitken(h):
        y1, y2, y3 = np.interp([t[-1] - 2 * h, t[-1] - h, t[-1]], t, d)
        d1, d2 = y2 - y1, y3 - y2
        if abs(d1) < 1e-12 or abs(d2) < 1e-12 * max(1.0, abs(y3)):
            return y3, 0.0
        r = d2 / d1
        if not 0.0 < r < 1.0:
            return math.nan, r
        return y3 + d2 * r / (1.0 - r), r

    far, r1 = aitken(spacing)
    near, r2 = aitken(0.5 * spacing)
    tail = t >= t[-1] - spacing
    slope = float(np.polyfit(t[tail], d[tail], 1)[0]) if tail.sum() > 2 else math.nan
    if not (math.isfinite(far) and math.isfinite(near)):
        y = np.interp([t[-1] - 2 * spacing, t[-1] - spacing, t[-1]], t, d)
        steps = np.abs(np.diff(y))
        if steps.max() <= PLATEAU_TOL:
            # a plateau with small non-monotone changes: the limit is the last value, its
            # error the changes over the last two spacings
            return float(y[-1]), float(steps.sum()), slope, ""
        return (
            math.nan,
            math.nan,
            slope,
            f"δ_w(t) is not converging geometrically over the last {2 * spacing:g} time units "
            f"(ratios of successive changes {r1:.3g}, {r2:.3g}; slope {slope:.3g} at the end): "
            "run longer",
        )
    err = max(abs(far - near), abs(near - d[-1]))
    return near, err, slope, ""


_DEEP_LIMITS = dict(
    delta0=Limit(0.0, 3.0, why="initial slope parameter δ0 (0.5 < δ0 < 1: metastable layer)"),
    mu=Limit(0.0, 10.0, low_inclusive=False, why="μ > 0"),
    beta=Limit(0.0, 100.0, low_inclusive=False, why="β > 0"),
    L=Limit(20.0, 1e5, why="chute length"),
    dx=Limit(0.0, 10.0, low_inclusive=False, why="grid spacing"),
    dt=Limit(0.0, 1.0, low_inclusive=False, why="outer time step (sub-steps adapt inside)"),
    t_end=Limit(0.0, 1e6, low_inclusive=False, why="run length"),
    bump_amplitude=Limit(0.0, 100.0, why="z0 of the triggering bump"),
    bump_width=Limit(0.0, 1e4, low_inclusive=False, why="width of the bump"),
    z0_background=Limit(0.0, 1.0, why="fluidized depth of the unperturbed layer"),
    front_level=Limit(0.0, 100.0, low_inclusive=False, why="z0 level that marks a front"),
    sample_interval=Limit(0.0, 100.0, low_inclusive=False, why="sampling interval"),
    fit_after=Limit(0.0, 1.0, high_inclusive=False, why="fraction of the run before the fits"),
    n_profiles=Limit(2, 1000, integer=True, why="number of stored profiles"),
    check_dx_factor=Limit(0.0, 4.0, low_inclusive=False, why="check-run grid factor ≠ 1"),
    trend_spacing=Limit(
        0.0,
        0.5,
        low_inclusive=False,
        why="fraction of t_end between the samples of the wake extrapolation",
    ),
)


@scene(
    "deep-avalanche",
    "Avalanche in a deep layer, Eqs. (z0),(delta): uphill/downhill fronts, wake slope",
    defaults=dict(
        delta0=0.75,
        mu=0.2,
        beta=3.15,
        L=1000.0,
        dx=0.5,
        dt=0.05,
        t_end=90.0,
        bump_x=480.0,
        bump_amplitude=5.0,
        bump_width=20.0,
        z0_background=1e-6,
        front_level=1.0,
        convection="G1",
        sample_interval=0.5,
        fit_after=0.3,
        n_profiles=7,
        check_dx_factor=2.0,
        trend_spacing=0.1,
        splitting=DEFAULT_SPLITTING,
    ),
    quick=dict(dx=1.0, t_end=90.0, check_dx_factor=2.0),
    figure="Fig. deep_aval",
    caption="Evolution of a free surface profile during an avalanche within a simplified "
    "model (z0),(delta) for δ0=0.75, μ=0.2, β=3.15 [...]. In the wake of the "
    "avalanche the slope of the free surface is reduced and approaches the "
    "equilibrium value 1/2.",
    paper="Avalanche from a localized perturbation at x=480 propagates both uphill and "
    "downhill; in the wake the slope approaches the equilibrium value 1/2 "
    "(no front speeds given).",
    limits=_DEEP_LIMITS,
)
def deep_avalanche(p, ctx):
    """Both fronts are followed at the level z0 = front_level; speeds are straight-line
    fits after fit_after·t_end (the fronts accelerate slowly as z0 grows behind them:
    `front_speed_spread` is the difference of the speeds fitted to the two halves of the
    window). error_estimate: the largest change of a front speed between dx and
    check_dx_factor·dx.

    Wake slope δ_w(t): mean δ over the middle 60 % of the fluidized region, sampled every
    sample_interval (``wake_delta_series``). Its limit t → ∞ (:func:`wake_trend`, Aitken
    extrapolation of the tail; error = extrapolation spread + remaining change + grid
    change, Richardson at first order) is checked against the paper's ½. In this model
    δ_w does not reach ½: after an overshoot it settles on a plateau (0.583 at dx = 0.5,
    0.582 at dx = 1, reached by t ≈ 80), where z0 grows uniformly at √2(δ_w − ½) (Eq. Fz,
    z0 ≫ 1) and a uniform z0 leaves δ unchanged (∂x² f = 0); the check carries that
    explanation with the measured numbers."""
    if p["bump_x"] <= 0 or p["bump_x"] >= p["L"]:
        raise ParameterError(f"bump_x={p['bump_x']:g} must lie inside (0, L={p['L']:g})")
    if p["check_dx_factor"] == 1.0:
        raise ParameterError("check_dx_factor=1 gives no independent check run; use e.g. 2")
    if p["convection"] not in ("G1", "definition", "none"):
        raise ParameterError(f"convection={p['convection']!r} must be 'G1', 'definition' or 'none'")
    _check_splitting(p)
    if p["dx"] > p["L"] / 20 or p["dx"] * p["check_dx_factor"] > p["L"] / 20:
        raise ParameterError(
            f"dx={p['dx']:g} (and check_dx_factor·dx) must be ≤ L/20 = {p['L'] / 20:g}"
        )
    if p["sample_interval"] > p["t_end"] / 10:
        raise ParameterError(f"sample_interval={p['sample_interval']:g} must be ≤ t_end/10")
    r = _run_deep(p, p["dx"], ctx, store=True)
    r2 = _run_deep(p, p["dx"] * p["check_dx_factor"])
    err = max(abs(r["v_up"] - r2["v_up"]), abs(r["v_down"] - r2["v_down"]))
    spacing = p["trend_spacing"] * p["t_end"]
    w, w2 = r["wake"], r2["wake"]
    x0, x1 = float(r["x"][0]), float(r["x"][-1])
    reason = ""
    if w["t"].size and (
        w["x_first"].min() <= x0 + 10 * p["dx"] or w["x_last"].max() >= x1 - 10 * p["dx"]
    ):
        reason = (
            "a front reached an end of the chute: the wake is no longer that of a free avalanche"
        )
    lim, lim_err, slope, why = wake_trend(w["t"], w["delta"], spacing)
    lim2, lim_err2, _, why2 = wake_trend(w2["t"], w2["delta"], spacing)
    # the overshoot: the largest δ_w after its first minimum (the initial collapse); the
    # extrapolation needs the tail after it
    i_min = int(np.argmin(w["delta"])) if w["t"].size else 0
    i_peak = i_min + int(np.argmax(w["delta"][i_min:])) if w["t"].size else 0
    if w["t"].size and w["t"][i_peak] > w["t"][-1] - 2 * spacing:
        why = (
            f"δ_w(t) has not passed its overshoot (maximum {w['delta'][i_peak]:.3g} at "
            f"t = {w['t'][i_peak]:.3g}, within the last {2 * spacing:g} time units): run longer"
        )
    reason = reason or why or why2
    f = p["check_dx_factor"]
    if math.isfinite(lim) and math.isfinite(lim2):
        grid = (
            richardson_error(lim, lim2, 1.0, ratio=1.0 / f, of="coarse")
            if f < 1
            else richardson_error(lim2, lim, 1.0, ratio=f, of="fine")
        )
    else:
        grid = math.nan
    lim_total = lim_err + grid
    # uniform-wake relation of the large-z0 limit F → √2(δ − ½): dz0/dt = √2(δ_w − ½)
    tail = w["t"] >= w["t"][-1] - spacing if w["t"].size else np.zeros(0, bool)
    growth = float(np.polyfit(w["t"][tail], w["z0"][tail], 1)[0]) if tail.sum() > 2 else math.nan
    growth_F = math.sqrt(2.0) * (w["delta"][-1] - 0.5) if w["t"].size else math.nan
    expl = (
        f"in this model the wake slope does not relax to ½: after its overshoot "
        f"(δ_w max {w['delta'][i_peak]:.3g} at t = {w['t'][i_peak]:.3g}) δ_w(t) settles at "
        f"{lim:.4g} ± {lim_total:.2g} (slope {slope:.2g} at t_end), where the fluidized depth "
        f"grows uniformly at dz0/dt = {growth:.4g} ≈ √2(δ_w − ½) = {growth_F:.4g} (large-z0 "
        f"limit of F, Eq. Fz) and a uniform z0 leaves δ unchanged (∂x² f = 0). The paper's "
        f"'approaches 1/2' holds only as the reduction from δ0 = {p['delta0']:g} toward ½"
        if w["t"].size
        else ""
    )
    if not abs(lim - 0.5) > lim_total:
        expl = ""
    rec = check(
        "wake_delta_limit",
        lim,
        0.5,
        lim_total,
        units="",
        source="paper (Fig. deep_aval caption): 'approaches the equilibrium value 1/2' "
        "(δ of F(z0, δ) = 0 for z0 → ∞)",
        reason=reason,
        explanation=expl,
    )
    z0 = r["final"][0].data
    step = max(1, w["t"].size // 200)
    res = {
        "uphill_front_speed": r["v_up"],
        "downhill_front_speed": r["v_down"],
        "wake_delta": r["wake_final"],
        "wake_delta_check": r2["wake_final"],
        "wake_delta_limit": lim,
        "wake_delta_limit_error": lim_total,
        "wake_delta_limit_check": lim2,
        "wake_delta_slope_end": slope,
        "wake_delta_max": float(w["delta"][i_peak]) if w["t"].size else math.nan,
        "wake_delta_series": {
            "t": w["t"][::step],
            "delta": w["delta"][::step],
            "z0": w["z0"][::step],
        },
        "wake_depth_growth_rate": growth,
        "wake_growth_rate_from_F": growth_F,
        "uphill_front_speed_check": r2["v_up"],
        "downhill_front_speed_check": r2["v_down"],
        "check_dx": p["dx"] * p["check_dx_factor"],
        "z0_max_final": float(z0.max()),
        "front_ripple": list(front_ripple(r["x"], z0, p["front_level"])),
        "front_ripple_check": list(front_ripple(r2["x"], r2["final"][0].data, p["front_level"])),
        "z0_clipped": r["clipped"],
        "front_speed_spread": r["fit_err"],
        "error_estimate": err,
    }
    attach_checks(res, rec)
    ctx.save_figure(
        "deep_aval.png", lambda fig, axes: _draw_deep(axes, r, p), nrows=3, figsize=(7, 9)
    )
    return res


def _draw_deep(axes, r, p):
    """Top: the fluidized depth z0(x) at the stored times (the avalanche itself: two
    fronts running up- and downhill); middle: the surface height change h(x, t) − h(0, t)
    it leaves behind; bottom: the wake slope δ_w(t) against the paper's ½."""
    ax1, ax2, ax3 = axes
    eq = r["eq"]
    x = r["x"]
    for t, st in r["frames"]:
        ax1.plot(x, st[0].data, lw=1, label=f"t = {t:.0f}")
        h = eq.surface_height(st, p["delta0"])
        ax2.plot(x, h - h[0], lw=1)
    ax1.set_xlabel("x (along the chute, downhill →; dimensionless)")
    ax1.set_ylabel("fluidized depth $z_0(x, t)$ (dimensionless)")
    ax1.set_title(
        f"avalanche from a bump at x = {p['bump_x']:g} (δ0 = {p['delta0']}, μ = {p['mu']}, "
        f"β = {p['beta']})",
        fontsize=9,
    )
    top = max(float(np.max(st[0].data)) for _, st in r["frames"]) if r["frames"] else 1.0
    ax1.set_ylim(-0.05 * top, 1.35 * top)  # room for the legend above the profiles
    ax1.legend(fontsize=7, ncol=4, loc="upper center")
    rip = front_ripple(x, r["final"][0].data, p["front_level"])
    if max(rip) > 0.01:  # say on the figure what the wiggles at the fronts are
        ax1.set_ylim(-0.05 * top, 1.55 * top)
        ax1.text(
            0.5,
            0.82,
            f"wiggles at the fronts: the two-cell ripple of fronts steeper than a cell at "
            f"dx = {p['dx']:g}\n(front_ripple {rip[0]:.2g} / {rip[1]:.2g} at t_end); it "
            "vanishes as dx → 0 (< 0.05 at dx = 0.25)",
            transform=ax1.transAxes,
            ha="center",
            va="top",
            fontsize=7,
            color="0.3",
        )
    ax2.set_xlabel("x (along the chute, downhill →; dimensionless)")
    ax2.set_ylabel("surface height $h(x,t) - h(0,t)$ (dimensionless)")
    ax2.set_title(
        "surface left behind, from $\\partial_x h = -(\\delta-\\delta_0)/\\beta$", fontsize=9
    )
    w = r["wake"]
    ax3.plot(w["t"], w["delta"], label="wake slope $\\delta_w(t)$")
    ax3.axhline(0.5, color="k", ls=":", label="½ (paper)")
    ax3.set_xlabel("t (dimensionless)")
    ax3.set_ylabel("δ in the wake (dimensionless)")
    ax3.legend(fontsize=7)


# ---------------------------------------------------------------------------------------
# rotating drum
# ---------------------------------------------------------------------------------------

#: drum regime classification (DrumHysteresisTracker.classify): z0 below REST_LEVEL counts
#: as no flow; avalanche periods may spread by PERIOD_TOL (the drum's timing is irregular
#: by ~10 %, the paper: "not strictly periodic")
REST_LEVEL = 1e-6
PERIOD_TOL = 0.5
#: formal (asymptotic) order in dx of the steady drum depth: first-order upwind convection.
#: Measured against the SciPy BVP (discrete steady states by Newton, dx = 2 … 0.125): the
#: local orders tend to 1, from above for moderate z0 (s0 = 50, Ω = 0.1: 1.75, 1.31, 1.07,
#: 1.00) and from below for deep layers (s0 = 30, Ω = 0.5: 0.81, 0.92, 1.00, 0.98). The
#: grid error is estimated with p = min(order measured on dx, f·dx, f²·dx; STEADY_ORDER).
STEADY_ORDER = 1.0


def drum_state(eq: RotatingDrumPDE, dx: float, init: str = "theory"):
    """Initial drum state: ``"theory"`` = the steady profile of Eq. (jj) with δ from
    F(z0, δ) = 0; ``"rest"`` = δ = 0.9, z0 = 1e-3 cos(πs/2s0)."""
    if init not in eq.initial_kinds:
        raise ParameterError(f"init={init!r} must be 'theory' or 'rest'")
    grid = eq.make_grid(dx=dx)
    if init == "rest":
        return eq.initial_state(grid, "rest", delta=0.9, z0=1e-3)
    return eq.initial_state(grid, "theory")


def _drum_eq(p, omega):
    return RotatingDrumPDE(
        omega=omega,
        mu=p["mu"],
        beta=p["beta"],
        s0=p["s0"],
        zeta0=p["zeta0"],
        regularization=p["regularization"],
        convection=p["convection"],
        noise=p["noise"],
        seed=p["seed"],
        noise_dt=p["dt"] if p["noise"] > 0 else None,
        splitting=p["splitting"],
    )


def _delta_center(state) -> float:
    from ..trackers.drum import centre_value

    return centre_value(state, 1)


def drum_tracker(p):
    """DrumHysteresisTracker of z0(0, t) that also records δ(0, t) (``delta_center``)."""
    from ..trackers import DrumHysteresisTracker

    return DrumHysteresisTracker(
        threshold=p["avalanche_threshold"],
        interrupts=p["sample_interval"],
        aux={"delta_center": _delta_center},
    )


def run_drum(eq, state, t_start, t_end, p, ctx=None, store=False, extra_trackers=(), tracker=None):
    """Run the drum from `state` over [t_start, t_end] with a DrumHysteresisTracker
    (a new one from :func:`drum_tracker`, or `tracker`); returns (final, tracker)."""
    tr = tracker if tracker is not None else drum_tracker(p)
    final, info = simulate(
        eq,
        state,
        t_end,
        t_start=t_start,
        dt=p["dt"],
        solver=SOLVER,
        trackers=[tr, *extra_trackers],
        storage=ctx.out if (store and ctx is not None) else None,
        info=run_info(ctx.scene_name if ctx else "drum", p),
        quiet=True if ctx is None else ctx.quiet,
    )
    return final, tr


def wall_corrected_flux(s, delta, reg, omega, s0):
    """Steady flux with the wall regularization: J'' = −Ω + r δ, J(±s0) = 0, i.e.
    J = Ω(s0² − s²)/2 − ∫ g(s, s') r(s') δ(s') ds' with the Dirichlet Green's function
    g = (s0 − max(s,s'))(s0 + min(s,s'))/(2 s0) (midpoint rule on the cells)."""
    ds = s[1] - s[0]
    S, Sp = np.meshgrid(s, s, indexing="ij")
    g = (s0 - np.maximum(S, Sp)) * (s0 + np.minimum(S, Sp)) / (2 * s0)
    return steady_drum_flux(s, omega, s0) - g @ (reg * delta) * ds


def rotation_time(omega: float, delta_center) -> float:
    """τ_Ω = (1 − min δ(0, t))/Ω (at least ½/Ω): the time δ at the centre needs to climb
    from its lowest value back to the onset slope δ = 1 at the rotation rate Ω (the
    quiescent phase between avalanches; the avalanche period is about this plus the
    overshoot of δ above 1)."""
    d = np.asarray(delta_center, float)
    low = float(np.min(d)) if d.size else 0.5
    return max(1.0 - low, 0.5) / omega


def classify_drum(eq, tr, final, t_min: float = -math.inf) -> tuple:
    """The drum's regime verdict, by the shared classifier
    (:func:`pde_granular.analysis.classify_regime`) on z0 and δ at the centre:

    * ``steady``: both flat over the last 25 % of the run (relative drift ≤ 1e-3), a
      converged discrete steady state (Newton from the final state) that is linearly
      stable, and a run of ≥ 3 of the slower of its relaxation time 1/|Re λ1| and the
      rotation time τ_Ω (:func:`rotation_time`);
    * ``avalanches``: ≥ 3 avalanche cycles in the second half (periods spread ≤ 50 %) and
      a run ≥ 3 τ_Ω;
    * ``rest``: flat, with z0 ≤ 1e-6;
    * otherwise ``undetermined`` with the reason.

    Returns ``(verdict, info)`` with info keys ``rotation_time``,
    and when steady ``steady_state`` (Newton), ``growth_rate`` (Re λ1 < 0),
    ``frequency`` (|Im λ1|), ``relaxation_time`` (1/|Re λ1|)."""
    t = np.asarray(tr.times)
    d = np.asarray(tr.aux_values["delta_center"])[t >= t_min]
    tau = rotation_time(eq.omega, d)
    kw = dict(rest_level=REST_LEVEL, period_tol=PERIOD_TOL)
    verdict = tr.classify(t_min, timescale=tau, **kw)
    info = {"rotation_time": tau}
    if verdict.label == "avalanches":
        _oscillation_or_avalanches(verdict, tr, t_min)
    if verdict.label != "steady":
        return verdict, info
    steady, newton = eq.steady_state(final)
    if not newton["converged"]:
        verdict.label = "undetermined"
        verdict.reason = (
            f"flat over the end of the run, but Newton found no discrete steady "
            f"state near it (residual {newton['residual']:.2g})"
        )
        return verdict, info
    lam = complex(eq.leading_eigenvalues(steady, 1)[0])
    info.update(steady_state=steady, growth_rate=lam.real, frequency=abs(lam.imag))
    if lam.real >= 0:
        verdict.label = "undetermined"
        verdict.reason = (
            f"flat over the end of the run, but its steady state is linearly "
            f"unstable (Re λ1 = {lam.real:.3g}): the run has not left it yet"
        )
        return verdict, info
    info["relaxation_time"] = 1.0 / abs(lam.real)
    verdict = tr.classify(t_min, timescale=max(tau, info["relaxation_time"]), **kw)
    return verdict, info


def _oscillation_or_avalanches(verdict, tr, t_min):
    """An avalanche regime needs the flow to stop between avalanches: z0(0) must fall
    below the tracker's off threshold in the second half of the run. A regular
    oscillation that never stops is a decaying approach to the steady state (relabelled
    ``undetermined``, with the run length that would reach the drift tolerance) or a
    sustained ``periodic`` flow."""
    t = np.asarray(tr.times)
    t = t[t >= t_min]
    z = np.asarray(tr.values)[-t.size :]
    T = t[-1] - t[0]
    second = t >= t[0] + 0.5 * T
    off = tr.avalanches.off_threshold
    if z[second].min() <= off:
        return
    late = t >= t[-1] - 0.25 * T
    prev = (t >= t[-1] - 0.5 * T) & ~late
    a_late, a_prev = float(np.ptp(z[late])), float(np.ptp(z[prev]))
    period = verdict.period
    if a_late < 0.9 * a_prev:
        rate = math.log(a_prev / max(a_late, 1e-300)) / (0.25 * T)
        scale = max(float(np.max(np.abs(z))), 1e-12)
        extra = max(math.log(a_late / (1e-3 * scale)), 0.0) / rate
        verdict.label = "undetermined"
        verdict.reason = (
            f"z0(0) oscillates with period {period:.4g} without stopping (min "
            f"{z[second].min():.3g} > {off:g}) and the oscillation decays "
            f"(peak-to-peak {a_prev:.3g} → {a_late:.3g}, rate {rate:.3g}): the "
            f"flow approaches a steady state but has not reached it; a run of "
            f"about t_end = {t[-1] + extra + 0.25 * T:.4g} would reach the "
            f"drift tolerance 1e-3"
        )
    else:
        verdict.label = "periodic"
        verdict.reason = (
            f"sustained oscillation of z0(0) with period {period:.4g} that never "
            f"stops (min {z[second].min():.3g} > {off:g}; peak-to-peak "
            f"{a_prev:.3g} → {a_late:.3g}): continuous, unsteady flow"
        )


def stepper_fixed_point_error(eq, steady, splitting: str, dt: float, t_range: float) -> float:
    """max |run − `steady`| after `t_range` of ``deep-layer-euler`` from the discrete
    steady state `steady`, one sub-step per outer step dt (safety 1; dt below the
    sub-step bound): the stepper's own fixed point differs from `steady` by its
    time-splitting error."""
    f = eq.solve(
        steady,
        t_range=t_range,
        dt=dt,
        solver=SOLVER,
        tracker=None,
        safety=1.0,
        splitting=splitting,
    )
    return float(np.max(np.abs(f.data - steady.data)))


def _steady_growth_rate(eq, dx):
    """Re λ1, |Im λ1| of the discrete steady state at this Ω (Newton from the SciPy BVP;
    NaN if there is none)."""
    try:
        st, info = steady_from_theory(eq, dx)
    except ParameterError:
        return math.nan, math.nan
    if not info["converged"]:
        return math.nan, math.nan
    lam = complex(eq.leading_eigenvalues(st, 1)[0])
    return lam.real, abs(lam.imag)


def _check_grid_state(eq, steady, dx):
    """Discrete steady state on the grid of spacing `dx` (Newton from `steady`,
    interpolated)."""
    grid = eq.make_grid(dx=dx)
    s2 = grid.axes_coords[0]
    s = steady.grid.axes_coords[0]
    guess = eq.initial_state(grid)
    guess[0].data[:] = np.interp(s2, s, steady[0].data)
    guess[1].data[:] = np.interp(s2, s, steady[1].data)
    st2, info = eq.steady_state(guess)
    if not info["converged"]:
        raise ParameterError(
            f"no discrete steady state on the check grid dx={dx:g} "
            f"(residual {info['residual']:.2g})"
        )
    return st2


def _spline_on(state, s, s0):
    """z0 of `state` at the points `s` (cubic spline through z0(±s0) = 0 and the cells)."""
    from scipy.interpolate import CubicSpline

    x = state.grid.axes_coords[0]
    return CubicSpline(np.r_[-s0, x, s0], np.r_[0.0, state[0].data, 0.0])(s)


def _richardson(value_dx, value_check, factor, order=STEADY_ORDER):
    """Error of the dx value from the check run at dx·factor (at the given order)."""
    if factor < 1:
        return richardson_error(value_dx, value_check, order, ratio=1.0 / factor, of="coarse")
    return richardson_error(value_check, value_dx, order, ratio=factor, of="fine")


def measured_order(d1, d2, factor):
    """Order p from the changes d1 (dx → f·dx) and d2 (f·dx → f²·dx), capped at the
    formal order STEADY_ORDER (a pre-asymptotic order above it would shrink the
    estimate; below it, it widens it); NaN-safe (STEADY_ORDER when undefined)."""
    d1, d2 = abs(d1), abs(d2)
    if not (d1 > 0 and d2 > 0):
        return STEADY_ORDER
    p = math.log(d1 / d2) / math.log(1.0 / factor)
    return min(max(p, 0.25), STEADY_ORDER)


def steady_drum_checks(eq, final, steady, p, *, label: str = "", bvp=None) -> tuple:
    """Verdicts of a steady drum run against the SciPy BVP of the steady equations.

    Error estimate of z0(0) (and of the profile, max over the bulk |s| ≤ 0.8 s0) = grid error (Richardson
    from the discrete steady states at dx and f·dx, f = check_dx_factor, with the order
    measured from dx, f·dx, f²·dx and capped at STEADY_ORDER: :func:`measured_order`)
    + |run − discrete steady state at dx| (what the run has not yet relaxed, plus the
    splitting error of the sub-steps: measured 8.5e-6 at dx = 1, safety 0.9, halving with
    the safety factor — the outer dt does not enter). Returns (checks, numbers)."""
    f = p["check_dx_factor"]
    st2 = _check_grid_state(eq, steady, p["dx"] * f)
    st4 = _check_grid_state(eq, st2, p["dx"] * f * f)
    s = final.grid.axes_coords[0]
    z_run = np.asarray(final[0].data)
    z_n = np.asarray(steady[0].data)
    zc_run, zc_n = eq.center_value(final), eq.center_value(steady)
    zc_2, zc_4 = eq.center_value(st2), eq.center_value(st4)
    order = measured_order(zc_n - zc_2, zc_2 - zc_4, f)
    err_grid = _richardson(zc_n, zc_2, f, order)
    err_run = abs(zc_run - zc_n)
    err = err_grid + err_run
    # the profile in the bulk |s| ≤ 0.8 s0 (in the wall layers, width 1/ζ0, the max-norm
    # error does not converge monotonically at these dx); finer grids enter by cubic
    # splines through z0(±s0) = 0 (linear interpolation would add O(dx²) errors as large
    # as the differences measured)
    bulk = np.abs(s) <= 0.8 * eq.s0
    z2_on, z4_on = _spline_on(st2, s, eq.s0), _spline_on(st4, s, eq.s0)
    dprof1 = float(np.max(np.abs(z_n - z2_on)[bulk]))
    order_prof = measured_order(dprof1, float(np.max(np.abs(z2_on - z4_on)[bulk])), f)
    prof_grid = _richardson(0.0, dprof1, f, order_prof)
    prof_run = float(np.max(np.abs(z_run - z_n)[bulk]))
    err_prof = prof_grid + prof_run
    if bvp is None:
        bvp = steady_drum_bvp(
            eq.omega,
            eq.s0,
            eq.mu,
            eq.beta,
            eq.zeta0,
            regularization=eq.regularization,
            convection=eq.convection,
        )
    z_ref = bvp.z0_at(s)
    jj = float(steady_drum_profile(0.0, eq.omega, eq.s0, eq.mu, eq.beta))
    wall_term = abs(jj - bvp.center)
    sfx = f"[{label}]" if label else ""
    src = "theory.drum.steady_drum_bvp (SciPy solve_bvp of the steady Eqs. z00, delta0)"
    checks = [
        check(
            "z0_center" + sfx,
            zc_run,
            bvp.center,
            err,
            reference_error=bvp.reference_error,
            source=src,
            floor=1e-6,
        ),
        check(
            "z0_bulk_profile_max_deviation" + sfx,
            float(np.max(np.abs(z_run - z_ref)[bulk])),
            0.0,
            err_prof,
            reference_error=bvp.reference_error,
            source=src + ", max over |s| ≤ 0.8 s0",
            floor=1e-6,
        ),
        check(
            "z0_center_eq_jj" + sfx,
            zc_run,
            jj,
            err,
            reference_error=wall_term,
            source="theory.drum.steady_drum_profile: Eq. (jj) with the full f",
            explanation=(
                f"Eq. (jj), J = Ω(s0²−s²)/2, is the bulk balance without the wall "
                f"regularization −(1−ζ)δ; the model's exact steady state (BVP) has "
                f"z0(0) = {bvp.center:.5g}, Eq. (jj) {jj:.5g} "
                f"({100 * (jj / bvp.center - 1):+.2g} %): that difference "
                f"({wall_term:.3g}) is Eq. (jj)'s own error as a prediction of this "
                f"model and is its reference_error"
            ),
        ),
    ]
    numbers = {
        "z0_center_bvp": bvp.center,
        "z0_center_steady_dx": zc_n,
        "z0_center_steady_check_dx": zc_2,
        "z0_center_steady_check_dx2": zc_4,
        "grid_order": order,
        "grid_order_profile": order_prof,
        "error_grid": err_grid,
        "error_relaxation": err_run,
        "z0_profile_bvp": {"s": s, "z0": z_ref},
        "z0_center_error_estimate": err,
        "z0_profile_error_estimate": err_prof,
        "eq_jj_minus_bvp_center": jj - bvp.center,
    }
    return checks, numbers


DRUM_DEFAULTS = dict(
    mu=0.2,
    beta=3.15,
    s0=100.0,
    zeta0=0.2,
    dx=1.0,
    dt=0.1,
    regularization="walls",
    convection="G1",
    noise=0.0,
    seed=0,
    avalanche_threshold=1.0,
    sample_interval=0.5,
    discard_fraction=0.5,
    splitting=DEFAULT_SPLITTING,
)

DRUM_LIMITS = dict(
    mu=Limit(0.0, 10.0, low_inclusive=False, why="friction coefficient μ > 0"),
    beta=Limit(0.0, 100.0, low_inclusive=False, why="β > 0"),
    s0=Limit(
        10.0,
        2000.0,
        why="half-length of the free surface; ≥ 10 so that the wall "
        "layers (width 1/ζ0) do not fill the drum",
    ),
    zeta0=Limit(0.01, 10.0, why="wall-layer steepness ζ0 of ζ = tanh(ζ0(s0−|s|))"),
    dx=Limit(
        0.0,
        2.0,
        low_inclusive=False,
        why="grid spacing; ≤ 2 (the wall layer 1/ζ0 = 5 must be resolved, dx ≤ 1 recommended)",
    ),
    dt=Limit(0.0, 1.0, low_inclusive=False, why="outer time step (sub-steps adapt inside)"),
    noise=Limit(0.0, 1.0, why="noise amplitude ≥ 0"),
    seed=Limit(0, 2**63 - 1, integer=True, why="non-negative integer seed"),
    avalanche_threshold=Limit(0.0, 1e3, low_inclusive=False, why="z0 level of an avalanche"),
    sample_interval=Limit(0.0, 100.0, low_inclusive=False, why="sampling interval of z0(0,t)"),
    discard_fraction=Limit(
        0.0, 1.0, high_inclusive=False, why="fraction of the run discarded before averaging periods"
    ),
    t_end=Limit(0.0, 1e7, low_inclusive=False, why="run length"),
)
_OMEGA = Limit(0.0, 1.0, low_inclusive=False, why="rotation rate Ω must be positive and small")
_FACTOR = Limit(0.0, 4.0, low_inclusive=False, why="check-run refinement factor ≠ 1")
_REFINE = Limit(
    0.1,
    1.0,
    high_inclusive=False,
    why="the check grids are check_dx_factor·dx and check_dx_factor²·dx (finer)",
)


def _check_splitting(p, auto=False):
    allowed = (*SPLITTINGS, "auto") if auto else SPLITTINGS
    if p["splitting"] not in allowed:
        raise ParameterError(
            f"splitting={p['splitting']!r} must be one of {', '.join(allowed)} "
            "(the sub-step scheme: lie and forward-backward first order, strang second "
            "order)"
        )


def _validate_common(p, factor_key=None, auto_splitting=False):
    """Checks beyond the per-parameter limits (before any work)."""
    if factor_key is not None and p[factor_key] == 1.0:
        raise ParameterError(f"{factor_key}=1 gives no independent check run; use e.g. 0.5")
    if p["sample_interval"] > p["t_end"] / 8:
        raise ParameterError(
            f"sample_interval={p['sample_interval']:g} must be ≤ t_end/8 = "
            f"{p['t_end'] / 8:g} (the regime needs a sampled time series)"
        )
    if p["regularization"] not in ("walls", "printed", "none"):
        raise ParameterError(
            f"regularization={p['regularization']!r} must be 'walls', 'printed' or 'none'"
        )
    if p["convection"] not in ("G1", "definition", "none"):
        raise ParameterError(f"convection={p['convection']!r} must be 'G1', 'definition' or 'none'")
    _check_splitting(p, auto_splitting)
    if p.get("init", "theory") not in ("theory", "rest"):
        raise ParameterError(f"init={p['init']!r} must be 'theory' or 'rest'")


def _regime_keys(verdict, info):
    out = {
        "regime": verdict.label,
        "regime_reason": verdict.reason,
        "regime_timescale": verdict.timescale,
        "rotation_time": info.get("rotation_time"),
    }
    for key in ("growth_rate", "frequency", "relaxation_time"):
        if key in info:
            out["steady_state_" + key] = info[key]
    return out


#: sub-step scheme of the `drum` scene: "auto" = forward-backward (δ flux from the updated
#: z0: ~7× fewer sub-steps than Lie at z0(0) ≈ 10, bound ∝ dx instead of dx²) when steady
#: flow is expected (init = theory, no noise, wall regularization, the discrete steady
#: state at Ω linearly stable), else Lie; a forward-backward run that does not end steady
#: is repeated with Lie. Its larger time error (first order, the same constant per unit
#: sub-step as Lie) is measured against the discrete steady state (Newton) and is part of
#: the estimate; in avalanches it is not (period 188.6 against Lie's 168.2 at s0 = 50,
#: Ω = 0.02), hence Lie there. s0 = 100, Ω = 0.05: z0(0) 9.879358 vs BVP 9.880253,
#: estimate 1.28e-3 (Lie: 9.879398, 1.32e-3), solve 6× faster (notes/drum.md)
DRUM_SPLITTING = "auto"


def _auto_splitting(p) -> str:
    """The sub-step scheme of ``splitting="auto"`` (see :data:`DRUM_SPLITTING`)."""
    if p["init"] != "theory" or p["noise"] > 0 or p["regularization"] != "walls":
        return "lie"
    g, _ = _steady_growth_rate(_drum_eq(dict(p, splitting="lie"), p["omega"]), p["dx"])
    return "forward-backward" if math.isfinite(g) and g < 0 else "lie"


@scene(
    "drum",
    "Rotating drum, Eqs. (z00),(delta0): regime, avalanche period, steady profile "
    "vs the steady BVP and Eq. (jj)",
    defaults=dict(
        DRUM_DEFAULTS,
        omega=0.05,
        t_end=8000.0,
        init="theory",
        check_dx_factor=0.5,
        splitting=DRUM_SPLITTING,
    ),
    quick=dict(s0=50.0, omega=0.1, t_end=2500.0),
    figure="Fig. drum4",
    caption="Width of fluidized layer z0 vs s in the stationary flow regime.",
    paper="Steady flow for larger Ω with J = Ω(s0²−s²)/2 (Eq. jj), z0 ∝ Ω^{1/3}(s0²−s²)^{1/3} "
    "far from the edges; avalanches separated by quiescent states (z0 down to 1e-20) "
    "at small Ω; profiles shown for Ω = 0.004–0.005, s0 = 100.",
    limits=dict(DRUM_LIMITS, omega=_OMEGA, check_dx_factor=_REFINE),
    coverage=[
        CoveragePoint(
            dict(s0=20.0, omega=0.3, t_end=800.0),
            quick=True,
            floor=1e-5,
            label="s0=20,Omega=0.3 (small drum)",
        ),
        CoveragePoint(
            dict(s0=30.0, omega=0.3, t_end=1500.0),
            quick=True,
            floor=1e-5,
            label="s0=30,Omega=0.3 (deep layer, stiff delta flux)",
        ),
        CoveragePoint(
            dict(s0=30.0, omega=0.12, t_end=3000.0),
            quick=True,
            floor=1e-5,
            label="s0=30,Omega=0.12 (shallower, z0(0) = 5)",
        ),
        CoveragePoint(
            dict(), quick=True, slow=True, floor=1e-5, label="s0=50,Omega=0.1 (quick settings)"
        ),
        CoveragePoint(
            dict(s0=50.0, omega=0.075, t_end=8000.0),
            quick=True,
            slow=True,
            floor=1e-5,
            label="s0=50,Omega=0.075 (near the Hopf threshold 0.062)",
        ),
        CoveragePoint(
            dict(), quick=False, slow=True, floor=1e-5, label="s0=100,Omega=0.05 (full settings)"
        ),
    ],
)
def drum(p, ctx):
    """Default Ω = 0.05 (steady in this model for s0 = 100; the paper's Ω = 0.004 avalanches
    here, see the module docstring). Starts from the Eq. (jj) profile (init='theory').
    Regime: :func:`classify_drum`.

    Steady regime: checks of z0(0) and of the profile against the SciPy BVP of the steady
    equations (with the wall term), and of z0(0) against Eq. (jj) (whose reference_error is
    its distance from the BVP: Eq. (jj) neglects the wall term). error_estimate: the
    z0(0) estimate of :func:`steady_drum_checks` (grid by Richardson with the measured
    order, relaxation and splitting measured against the discrete steady state).
    Avalanche regime: avalanche period; error_estimate: the period change at
    check_dx_factor·dx (Richardson, first order) plus its standard error plus the onset
    resolution sample_interval/(n−1); no reference (checks undetermined, with the growth
    rate of the unstable steady state).
    """
    _validate_common(p, "check_dx_factor", auto_splitting=True)
    split = p["splitting"]
    if split == "auto":
        p = dict(p, splitting=_auto_splitting(p))
    eq = _drum_eq(p, p["omega"])
    state = drum_state(eq, p["dx"], p["init"])
    state = initial_state_or(ctx, state)  # continuation sweeps (pde-granular sweep)
    final, tr = run_drum(eq, state, 0.0, p["t_end"], p, ctx, store=True)
    verdict, info = classify_drum(eq, tr, final)
    if split == "auto" and p["splitting"] != "lie" and verdict.label != "steady":
        # not steady after all: the forward-backward time error is measured only against
        # a steady state, so the run is repeated with Lie sub-steps (and stored again)
        p = dict(p, splitting="lie")
        eq = _drum_eq(p, p["omega"])
        final, tr = run_drum(eq, state, 0.0, p["t_end"], p, ctx, store=True)
        verdict, info = classify_drum(eq, tr, final)
    t_min = p["t_end"] * p["discard_fraction"]
    s = final.grid.axes_coords[0]
    z0 = np.asarray(final[0].data)
    theory = steady_drum_profile(s, p["omega"], p["s0"], p["mu"], p["beta"])
    period, period_std = tr.period(t_min)
    res = {
        **_regime_keys(verdict, info),
        "avalanche_period": period,
        "avalanche_period_std": period_std,
        "irregularity": tr.irregularity(t_min),
        "z0_center": eq.center_value(final),
        "z0_min": float(z0.min()),
        "z0_profile": {"s": s, "z0": z0},
        "z0_profile_theory": {"s": s, "z0": theory},
        "z0_center_theory": float(
            steady_drum_profile(0.0, p["omega"], p["s0"], p["mu"], p["beta"])
        ),
        "z0_center_cube_root_law": float(
            cube_root_profile(0.0, p["omega"], p["s0"], p["mu"], p["beta"])
        ),
        "check_dx": p["dx"] * p["check_dx_factor"],
        "splitting_used": p["splitting"],
    }
    checks = []
    if verdict.label == "steady" and p["regularization"] != "none":
        checks, numbers = steady_drum_checks(eq, final, info["steady_state"], p)
        res.update(numbers)
        c = p["mu"] * p["beta"] / 3.0
        J = c * z0 * (z0**2 + 2 * math.pi**2)
        Jw = wall_corrected_flux(
            s, np.asarray(final[1].data), eq.regularization_rate(s), p["omega"], p["s0"]
        )
        bulk = np.abs(s) <= 0.8 * p["s0"]
        res.update(
            {
                "jj_max_deviation_bulk": float(np.max(np.abs(z0 - theory)[bulk])),
                "flux_vs_wall_corrected_max_rel": float(
                    np.max(np.abs(J - Jw)) / (0.5 * p["omega"] * p["s0"] ** 2)
                ),
            }
        )
        err = numbers["z0_center_error_estimate"]
    else:
        why = (
            f"regime {verdict.label} ({verdict.reason}): Eq. (jj) and the steady BVP "
            "describe steady flow only"
        )
        if p["regularization"] == "none":
            why = "regularization='none' has no steady state regular at the walls"
        if verdict.label != "steady" and p["regularization"] == "walls":
            g, w = _steady_growth_rate(eq, p["dx"])
            res["steady_state_growth_rate"], res["steady_state_frequency"] = g, w
            if math.isfinite(g) and g > 0:
                why += (
                    f"; the steady state at this Ω is linearly unstable (Re λ1 = {g:.3g}, "
                    f"|Im λ1| = {w:.3g}): this model flows steadily only above its Hopf "
                    "threshold (drum-profile reports it)"
                )
        checks = [
            check(
                "z0_center",
                res["z0_center"],
                res["z0_center_theory"],
                math.nan,
                reason=why,
                source="theory.drum.steady_drum_bvp",
            )
        ]
        err = math.nan
        if verdict.label == "avalanches":
            p2 = dict(p, dx=p["dx"] * p["check_dx_factor"])
            eq2 = _drum_eq(p2, p["omega"])
            _, tr2 = run_drum(eq2, drum_state(eq2, p2["dx"], p["init"]), 0.0, p["t_end"], p2)
            per2, _ = tr2.period(t_min)
            n_av = tr.avalanches.onsets(t_min).size
            res["avalanche_period_check"] = per2
            if math.isfinite(period) and math.isfinite(per2):
                stat = (
                    period_std / math.sqrt(max(n_av - 1, 1)) if math.isfinite(period_std) else 0.0
                )
                # onsets are resolved to the sampling interval: the mean of n−1 intervals
                # to sample_interval/(n−1)
                resolution = p["sample_interval"] / max(n_av - 1, 1)
                err = _richardson(period, per2, p["check_dx_factor"]) + stat + resolution
                res["avalanche_period_error_parts"] = {
                    "grid": _richardson(period, per2, p["check_dx_factor"]),
                    "statistical": stat,
                    "sampling": resolution,
                }
    res["error_estimate"] = err
    attach_checks(res, *checks)

    def draw(fig, ax):
        ax.plot(s, z0, label=f"model, t={p['t_end']:g} ({verdict.label})")
        ax.plot(s, theory, "--", label="Eq. (jj) with full f")
        if "z0_profile_bvp" in res:
            ax.plot(s, res["z0_profile_bvp"]["z0"], ":", label="steady BVP (with wall term)")
        ax.plot(
            s,
            cube_root_profile(s, p["omega"], p["s0"], p["mu"], p["beta"]),
            "-.",
            lw=0.8,
            label="cube-root law",
        )
        ax.set_xlabel("s (along the free surface, dimensionless)")
        ax.set_ylabel("fluidized depth $z_0(s)$ (dimensionless)")
        ax.set_title(f"drum Ω={p['omega']:g}, s0={p['s0']:g}", fontsize=9)
        ax.legend(fontsize=8)

    ctx.save_figure("drum_profile.png", draw)
    return res


def _sweep(p, omegas, state, t0, ctx):
    """Continuation over `omegas`: each run starts from the last state of the previous."""
    out = []
    t = t0
    for om in omegas:
        eq = _drum_eq(p, om)
        final, tr = run_drum(eq, state, t, t + p["t_end"], p, ctx)
        verdict, info = classify_drum(eq, tr, final, t)
        t_min = t + p["discard_fraction"] * p["t_end"]
        period, _ = tr.period(t_min)
        out.append(
            {
                "omega": om,
                **_regime_keys(verdict, info),
                "period": period,
                "irregularity": tr.irregularity(t_min),
                "extrema": tr.extrema_values(t_min).tolist(),
            }
        )
        state = final
        t += p["t_end"]
    return out, state, t


@scene(
    "drum-hysteresis",
    "Ω swept up then down with continuation: hysteresis loop of the drum",
    defaults=dict(
        DRUM_DEFAULTS, omega_min=0.01, omega_max=0.12, n_omega=12, t_end=3000.0, init="rest"
    ),
    quick=dict(s0=20.0, omega_min=0.05, omega_max=0.35, n_omega=4, t_end=800.0),
    figure="Fig. drum2",
    caption="Bifurcation diagram for rotating drum [...] μ=0.2, β=3.15, s0=100. The symbols "
    "show z0 at the center of the drum at the moments of time corresponding to "
    "dz0/dt=0, • increase of Ω, □ decrease of Ω. The arrows illustrate the "
    "hysteretic transition between stationary and avalanche flow.",
    paper="Hysteretic transition between avalanches (low Ω) and steady flow (higher Ω); "
    "steady profiles shown at Ω = 0.004–0.005 (transition values not stated).",
    limits=dict(
        DRUM_LIMITS,
        omega_min=_OMEGA,
        omega_max=_OMEGA,
        n_omega=Limit(2, 200, integer=True, why="number of Ω values"),
    ),
)
def drum_hysteresis(p, ctx):
    """n_omega values between omega_min and omega_max, up then down; each run lasts
    t_end (continuation from the previous run's final state); regime of each run by
    :func:`classify_drum` over that run. omega_to_steady:
    first Ω of the up sweep labelled steady; omega_to_avalanches: first Ω of the down
    sweep labelled avalanches (None if none; undetermined runs are not counted);
    hysteresis: True only if at some Ω the up sweep avalanches and the down sweep flows
    steadily (``bistable_omegas``). error_estimate: the Ω spacing (the transitions are only
    bracketed to it). Quick: a small drum (s0 = 20, Hopf threshold 0.147) whose steady
    states relax within the 800 time units per Ω."""
    _validate_common(p)
    if not p["omega_min"] < p["omega_max"]:
        raise ParameterError("need 0 < omega_min < omega_max")
    omegas = [
        round(float(w), 12) for w in np.linspace(p["omega_min"], p["omega_max"], p["n_omega"])
    ]
    eq0 = _drum_eq(p, omegas[0])
    state = drum_state(eq0, p["dx"], p["init"])
    up, state, t = _sweep(p, omegas, state, 0.0, ctx)
    down, state, t = _sweep(p, omegas[::-1], state, t, ctx)
    om_steady = next((r["omega"] for r in up if r["regime"] == "steady"), None)
    om_aval = next((r["omega"] for r in down if r["regime"] == "avalanches"), None)
    # bistability: an Ω at which the up sweep avalanches and the down sweep flows steadily
    down_by = {r["omega"]: r["regime"] for r in down}
    bistable = [
        r["omega"] for r in up if {r["regime"], down_by[r["omega"]]} == {"avalanches", "steady"}
    ]
    d_om = omegas[1] - omegas[0]
    undetermined = [
        (d, r["omega"])
        for d, rs in (("up", up), ("down", down))
        for r in rs
        if r["regime"] == "undetermined"
    ]

    def draw(fig, ax):
        # both sweeps at the true Ω (• up, □ down, as in the paper); the extrema of a run
        # whose regime is undetermined (a transient that has not settled, e.g. a large
        # decaying oscillation) are drawn in grey and named in the legend
        unsettled = []
        for rs, marker, colour, ms, sweep in (
            (up, "o", "k", 3, "↑"),
            (down, "s", "C3", 6, "↓"),
        ):
            for r in rs:
                e = np.asarray(r["extrema"])
                if r["regime"] == "undetermined":
                    unsettled.append(f"{r['omega']:g} {sweep}")
                    ax.plot(np.full(e.size, r["omega"]), e, marker, color="0.7", mfc="none", ms=ms)
                    continue
                kw = dict(mfc="none", mew=1.2) if marker == "s" else {}
                ax.plot(np.full(e.size, r["omega"]), e, marker, color=colour, ms=ms, **kw)
        ax.plot([], [], "o", color="k", ms=3, label="Ω increasing")
        ax.plot([], [], "s", mfc="none", mew=1.2, color="C3", ms=6, label="Ω decreasing")
        if unsettled:
            ax.plot(
                [],
                [],
                "o",
                color="0.7",
                mfc="none",
                label="regime undetermined (transient, not settled): Ω = " + ", ".join(unsettled),
            )
        if math.isfinite(hopf.get("omega_hopf", math.nan)):
            ax.axvline(
                hopf["omega_hopf"],
                color="C2",
                ls="--",
                lw=1,
                label=f"Hopf point $\\Omega_c$ = {hopf['omega_hopf']:.3g} (linear stability)",
            )
        ax.set_xlabel("rotation rate Ω (dimensionless)")
        ax.set_ylabel("fluidized depth $z_0(s=0)$ at $dz_0/dt = 0$ (dimensionless)")
        fmt = lambda w: "none" if w is None else f"{w:g}"  # noqa: E731
        ax.set_title(
            f"drum s0={p['s0']:g}: to steady at Ω={fmt(om_steady)}, "
            f"to avalanches at Ω={fmt(om_aval)}",
            fontsize=9,
        )
        ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2)

    res = {
        "omega": omegas,
        "z0_extrema_up": [r["extrema"] for r in up],
        "z0_extrema_down": [r["extrema"] for r in down[::-1]],
        "regimes_up": [r["regime"] for r in up],
        "regimes_down": [r["regime"] for r in down[::-1]],
        "regime_reasons_up": [r["regime_reason"] for r in up],
        "regime_reasons_down": [r["regime_reason"] for r in down[::-1]],
        "periods_up": [r["period"] for r in up],
        "periods_down": [r["period"] for r in down[::-1]],
        "omega_to_steady": om_steady,
        "omega_to_avalanches": om_aval,
        "undetermined_runs": undetermined,
        "bistable_omegas": bistable,
        "hysteresis": bool(bistable),
        "hysteresis_reason": (
            f"avalanches on the way up and steady flow on the way down at "
            f"Ω = {', '.join(f'{w:g}' for w in bistable)}"
            if bistable
            else "no Ω with avalanches on the up sweep and steady flow on the "
            "down sweep" + (" (some runs undetermined: lengthen t_end)" if undetermined else "")
        ),
        "error_estimate": d_om,
    }
    # the Hopf line Ω_c: where the steady branch loses stability (linear stability of the
    # discrete steady states, pde_granular.pdes.rotating_drum.hopf_threshold)
    hopf = {}
    if p["regularization"] == "walls":
        try:
            hopf = drum_hopf(p)
        except ParameterError as e:
            hopf = {"omega_hopf": math.nan, "reason": str(e)}
        res["omega_hopf"] = hopf.get("omega_hopf", math.nan)
        res["omega_hopf_bracket"] = list(hopf.get("bracket", ()))
    ctx.save_figure("drum2.png", draw, figsize=(6, 5.2))
    return res


@scene(
    "drum-timeseries",
    "z0 at the drum centre vs time for three Ω in the avalanche regime",
    defaults=dict(
        DRUM_DEFAULTS, omegas=[0.004, 0.01, 0.02], t_end=8000.0, init="rest", check_dt_factor=0.5
    ),
    quick=dict(s0=50.0, omegas=[0.01, 0.02, 0.04], t_end=3000.0, check_dt_factor=2.0),
    figure="Fig. drum2a",
    caption="The width of fluidized layer z0 vs time at the center of the drum in the "
    "regime of avalanche flow for three different values of Ω.",
    paper="Avalanches separated by quiescent states (z0 as small as 1e-20); at low Ω the "
    "timing is not strictly periodic (attributed to noise amplification) but has a "
    "well-defined characteristic time.",
    limits=dict(DRUM_LIMITS, omegas=_OMEGA, check_dt_factor=_FACTOR),
)
def drum_timeseries(p, ctx):
    """For each Ω: the sampled z0(0, t), regime (:func:`classify_drum`), avalanche period (mean, std),
    irregularity (std/mean) and the smallest z0 reached (positive and finite: the
    exponential-Euler reaction step keeps the quiescent decay exact down to 1e-300).
    error_estimate: largest change of a mean period when the outer step dt is changed by
    check_dt_factor (the noise, if any, is tied to dt, so this also measures noise
    sensitivity)."""
    _validate_common(p, "check_dt_factor")
    if not p["omegas"]:
        raise ParameterError("omegas must list at least one rotation rate")
    series = []
    err = 0.0
    for om in p["omegas"]:
        eq = _drum_eq(p, om)
        final, tr = run_drum(eq, drum_state(eq, p["dx"], p["init"]), 0.0, p["t_end"], p, ctx)
        verdict, info = classify_drum(eq, tr, final)
        t_min = p["discard_fraction"] * p["t_end"]
        mean, std = tr.period(t_min)
        p2 = dict(p, dt=p["dt"] * p["check_dt_factor"])
        eq2 = _drum_eq(p2, om)
        _, tr2 = run_drum(eq2, drum_state(eq2, p["dx"], p["init"]), 0.0, p["t_end"], p2)
        m2, _ = tr2.period(t_min)
        if math.isfinite(mean) and math.isfinite(m2):
            err = max(err, abs(mean - m2))
        vals = np.asarray(tr.values)
        late = vals[np.asarray(tr.times) >= t_min]
        series.append(
            {
                "omega": om,
                "t": tr.times,
                "z0_center": vals.tolist(),
                **_regime_keys(verdict, info),
                "period": mean,
                "period_std": std,
                "period_check": m2,
                "irregularity": tr.irregularity(t_min),
                "z0_min": float(late.min()),
                "z0_min_positive": bool(late.min() > 0),
                "z0_final_min": float(np.min(final[0].data)),
            }
        )

    def draw(fig, axes):
        axes = np.atleast_1d(axes)
        for ax, r in zip(axes, series):
            ax.semilogy(r["t"], np.maximum(r["z0_center"], 1e-300), lw=0.8)
            ax.set_ylabel("fluidized depth $z_0(0,t)$ (dimensionless)")
            ax.set_title(
                f"Ω={r['omega']:g} ({r['regime']}): period {r['period']:.4g} "
                f"± {r['period_std']:.2g}",
                fontsize=8,
            )
        axes[-1].set_xlabel("t (dimensionless)")

    ctx.save_figure("drum2a.png", draw, nrows=len(series), figsize=(7, 2.2 * len(series)))
    return {
        "series": series,
        "periods": [r["period"] for r in series],
        "regimes": [r["regime"] for r in series],
        "irregularity": [r["irregularity"] for r in series],
        "error_estimate": err,
    }


class _TimeMean:
    """Running time mean of z0 after t_min (for CallbackTracker)."""

    def __init__(self, t_min):
        self.t_min, self.n, self.sum = t_min, 0, None

    def add(self, state, t):
        if t >= self.t_min:
            self.n += 1
            z = np.asarray(state[0].data)
            self.sum = z.copy() if self.sum is None else self.sum + z

    def mean(self):
        return self.sum / self.n if self.n else math.nan


def drum_hopf(p, rtol=0.01):
    """Hopf threshold Ω_H of the steady drum flow for the scene's parameters (bisection on
    the leading eigenvalue of the linearized semi-discrete equations, bracket [1e-3, 0.5])."""
    kw = dict(
        mu=p["mu"],
        beta=p["beta"],
        s0=p["s0"],
        zeta0=p["zeta0"],
        regularization=p["regularization"],
        convection=p["convection"],
    )
    return hopf_threshold(1e-3, 0.5, dx=p["dx"], rtol=rtol, **kw)


@scene(
    "drum-profile",
    "Fluidized depth z0(s) in the drum for several Ω vs the steady BVP and Eq. (jj)",
    defaults=dict(
        DRUM_DEFAULTS,
        omegas=[0.004, 0.0045, 0.005],
        omegas_steady=[0.05, 0.075, 0.1],
        t_end=8000.0,
        init="theory",
        check_dx_factor=0.5,
        hopf=True,
    ),
    quick=dict(s0=50.0, omegas=[0.004], omegas_steady=[0.1], t_end=2500.0),
    figure="Fig. drum4",
    caption="Width of fluidized layer z0 vs s in the stationary flow regime for "
    "Ω = 0.004; 0.0045; 0.005.",
    paper="z0(s) practically symmetric about the centre, increasing with Ω, "
    "z0 ∝ Ω^{1/3}(s0²−s²)^{1/3} away from the edges.",
    limits=dict(DRUM_LIMITS, omegas=_OMEGA, omegas_steady=_OMEGA, check_dx_factor=_REFINE),
    coverage=[
        CoveragePoint(
            dict(s0=20.0, omegas=[], omegas_steady=[0.3], hopf=False, t_end=800.0),
            quick=True,
            floor=1e-5,
            label="s0=20,Omega=0.3 (small drum)",
        ),
        CoveragePoint(
            dict(s0=20.0, omegas=[], omegas_steady=[1.0], hopf=False, t_end=800.0),
            quick=True,
            floor=1e-5,
            label="s0=20,Omega=1 (largest Omega, z0(0) = 8)",
        ),
        CoveragePoint(
            dict(s0=30.0, omegas=[], omegas_steady=[0.5], hopf=False, t_end=1500.0),
            quick=True,
            floor=1e-5,
            label="s0=30,Omega=0.5 (deep layer, z0(0) = 9.5)",
        ),
        CoveragePoint(
            dict(s0=50.0, omegas=[], omegas_steady=[0.2], hopf=False, t_end=2500.0),
            quick=True,
            slow=True,
            floor=1e-5,
            label="s0=50,Omega=0.2",
        ),
    ],
)
def drum_profile(p, ctx):
    """Each Ω starts from the Eq. (jj) profile and runs t_end; regime by
    :func:`classify_drum`.

    Only runs the classifier labels steady are compared (with the checks of the `drum`
    scene: the SciPy BVP of the steady equations and Eq. (jj)); the others report their
    regime, the time-mean profile over the second half (not compared: a time mean of
    avalanches is not a steady profile) and the growth rate of their (unstable) steady
    state. With hopf=True the Hopf threshold Ω_H of the steady flow is computed for these
    parameters: in this model the paper's Ω = 0.004–0.005 lie below it (Ω_H ≈ 0.0295 at
    s0 = 100, dx = 1) and avalanche. error_estimate: the largest z0(0) estimate of the
    steady runs."""
    from pde.trackers import CallbackTracker

    _validate_common(p, "check_dx_factor")
    om_all = list(p["omegas"]) + list(p["omegas_steady"])
    if not om_all:
        raise ParameterError("omegas and omegas_steady are both empty")
    profiles = []
    checks = []
    err = 0.0
    for om in om_all:
        eq = _drum_eq(p, om)
        t_min = p["discard_fraction"] * p["t_end"]
        acc = _TimeMean(t_min)
        mean_tr = CallbackTracker(acc.add, interrupts=p["sample_interval"] * 4)
        final, tr = run_drum(
            eq,
            drum_state(eq, p["dx"], p["init"]),
            0.0,
            p["t_end"],
            p,
            ctx,
            extra_trackers=[mean_tr],
        )
        verdict, info = classify_drum(eq, tr, final)
        s = final.grid.axes_coords[0]
        z = np.asarray(final[0].data).copy()
        rec = {
            "omega": om,
            **_regime_keys(verdict, info),
            "s": s,
            "z0": z,
            "z0_theory": steady_drum_profile(s, om, p["s0"], p["mu"], p["beta"]),
            "z0_center": float(np.interp(0.0, s, z)),
            "z0_center_theory": float(steady_drum_profile(0.0, om, p["s0"], p["mu"], p["beta"])),
            "compared": False,
        }
        if verdict.label == "steady" and p["regularization"] != "none":
            cks, numbers = steady_drum_checks(
                eq, final, info["steady_state"], p, label=f"Omega={om:g}"
            )
            checks += cks
            rec.update(
                {
                    k: numbers[k]
                    for k in (
                        "z0_center_bvp",
                        "z0_center_error_estimate",
                        "z0_profile_error_estimate",
                        "error_grid",
                        "error_relaxation",
                    )
                }
            )
            rec["z0_bvp"] = numbers["z0_profile_bvp"]["z0"]
            rec["asymmetry"] = float(np.max(np.abs(z - z[::-1])) / max(z.max(), 1e-300))
            rec["compared"] = True
            err = max(err, numbers["z0_center_error_estimate"])
        else:
            rec["z0_time_mean"] = acc.mean()
            if verdict.label != "steady" and p["regularization"] == "walls":
                g, w = _steady_growth_rate(eq, p["dx"])
                rec["steady_state_growth_rate"], rec["steady_state_frequency"] = g, w
        profiles.append(rec)
    res = {
        "profiles": profiles,
        "omegas": [r["omega"] for r in profiles],
        "regimes": [r["regime"] for r in profiles],
        "compared_omegas": [r["omega"] for r in profiles if r["compared"]],
    }
    skipped = [r for r in profiles if not r["compared"]]
    if p["hopf"] and p["regularization"] == "walls":
        try:
            h = drum_hopf(p)
            res.update(
                {
                    "omega_hopf": h["omega_hopf"],
                    "omega_hopf_bracket": list(h["bracket"]),
                    "hopf_frequency": h["frequency"],
                }
            )
        except ParameterError as e:
            res["omega_hopf"] = math.nan
            res["omega_hopf_reason"] = str(e)
    note = []
    if skipped:
        txt = ", ".join(
            f"Ω={r['omega']:g} ({r['regime']}"
            + (
                f", steady state unstable: Re λ1 = {r['steady_state_growth_rate']:.3g}"
                if math.isfinite(r.get("steady_state_growth_rate", math.nan))
                and r["steady_state_growth_rate"] > 0
                else ""
            )
            + ")"
            for r in skipped
        )
        note.append(f"not compared with Eq. (jj) / the steady BVP (not steady): {txt}")
    if math.isfinite(res.get("omega_hopf", math.nan)):
        note.append(
            f"in this model steady drum flow needs Ω above the Hopf threshold "
            f"Ω_H = {res['omega_hopf']:.3g} (s0 = {p['s0']:g}, dx = {p['dx']:g}; leading "
            f"eigenvalue of the linearized equations at the steady state crosses "
            f"Re λ = 0)"
            + ("" if p["s0"] == 100.0 else "; at the paper's s0 = 100 it is Ω_H = 0.0295 (dx = 1)")
            + "; the paper's Ω = 0.004–0.005 lie below it and avalanche"
        )
    res["note"] = "; ".join(note)
    res["error_estimate"] = err if checks else math.nan
    if checks:
        attach_checks(res, *checks)
    else:
        attach_checks(
            res,
            check(
                "z0_center",
                math.nan,
                math.nan,
                math.nan,
                reason="no run reached a steady state: nothing to compare",
            ),
        )

    def draw(fig, ax):
        for i, r in enumerate(profiles):
            if r["compared"]:
                ax.plot(r["s"], r["z0"], "-", color=f"C{i}", label=f"Ω={r['omega']:g} (steady)")
                ax.plot(r["s"], r["z0_bvp"], ":", color="k", lw=0.8)
            else:
                ax.plot(
                    r["s"],
                    r["z0_time_mean"],
                    "-.",
                    color=f"C{i}",
                    label=f"Ω={r['omega']:g} ({r['regime']}, time mean, not compared)",
                )
            ax.plot(r["s"], r["z0_theory"], "--", color=f"C{i}", lw=0.8)
        ax.set_xlabel("s (along the free surface, dimensionless)")
        ax.set_ylabel("fluidized depth $z_0(s)$ (dimensionless)")
        ax.set_title("drum profiles (dashed: Eq. (jj) with full f; dotted: steady BVP)", fontsize=9)
        ax.legend(fontsize=7)

    ctx.save_figure("drum4.png", draw, figsize=(6.5, 4.5))
    return res


# ---------------------------------------------------------------------------------------
# work–precision of the drum's steady profile
# ---------------------------------------------------------------------------------------


@scene(
    "work-precision-drum",
    "Error against wall time of the drum's steady depth z0(0): Lie/Strang/forward-backward "
    "sub-steps × "
    "step size × grid, and SciPy's BDF",
    defaults=dict(
        mu=0.2,
        beta=3.15,
        s0=20.0,
        zeta0=0.2,
        omega=0.3,
        dxs=[1.0, 0.5],
        safeties=[0.9, 0.45, 0.225],
        t_end=800.0,
        dt=0.1,
        scipy=True,
    ),
    quick=dict(dxs=[1.0], safeties=[0.9, 0.45], scipy=False),
    paper="No paper figure: error against run time of the steady drum flow (Eq. jj regime).",
    limits=dict(
        mu=DRUM_LIMITS["mu"],
        beta=DRUM_LIMITS["beta"],
        s0=DRUM_LIMITS["s0"],
        zeta0=DRUM_LIMITS["zeta0"],
        omega=_OMEGA,
        dxs=DRUM_LIMITS["dx"],
        safeties=Limit(0.0, 1.0, low_inclusive=False, why="sub-step safety factor in (0, 1]"),
        t_end=DRUM_LIMITS["t_end"],
        dt=DRUM_LIMITS["dt"],
    ),
)
def work_precision_drum(p, ctx):
    """Each point an actual run from the Eq. (jj) profile to t_end (steady for the
    defaults: s0 = 20, Ω = 0.3 lies above the Hopf threshold 0.147), timed around the
    solve (compilation excluded: a warm-up run first). error: |z0(0) − z0(0) of the
    SciPy BVP of the steady equations| (theory.drum.steady_drum_bvp, an independent
    reference), which holds the grid error (first-order upwind) and the time-splitting
    error; ``error_time``: the distance from the discrete steady state on the same grid
    (Newton), the time-stepping part alone (first order in the sub-step for Lie, second
    for Strang). The sub-step is safety × the state's positivity/stability bound, so the
    resolution is (dx, safety). error_estimate: the smallest error reached."""
    if not p["dxs"] or not p["safeties"]:
        raise ParameterError("dxs and safeties must each list at least one value")
    if p["t_end"] < 100 * p["dt"]:
        raise ParameterError("t_end must be at least 100 outer steps dt")
    import time

    kw = dict(mu=p["mu"], beta=p["beta"], s0=p["s0"], zeta0=p["zeta0"])
    bvp = steady_drum_bvp(p["omega"], p["s0"], p["mu"], p["beta"], p["zeta0"])
    ref = f"theory.drum.steady_drum_bvp z0(0) = {bvp.center:.8g} (SciPy solve_bvp)"
    rows = []
    for dx in p["dxs"]:
        eq = RotatingDrumPDE(omega=p["omega"], **kw)
        steady, info = steady_from_theory(eq, dx)
        z_discrete = eq.center_value(steady) if info["converged"] else math.nan
        st = eq.initial_state(eq.make_grid(dx=dx), "theory")
        eq.solve(st, t_range=p["dt"], dt=p["dt"], solver=SOLVER, tracker=None)  # warm-up
        for split in SPLITTINGS:
            for safety in p["safeties"]:
                t0 = time.perf_counter()
                f = eq.solve(
                    st,
                    t_range=p["t_end"],
                    dt=p["dt"],
                    solver=SOLVER,
                    tracker=None,
                    safety=safety,
                    splitting=split,
                )
                wall = time.perf_counter() - t0
                zc = eq.center_value(f)
                rows.append(
                    {
                        "scheme": split,
                        "solver": SOLVER,
                        "resolution": f"dx={dx:g}, safety={safety:g}",
                        "wall_s": wall,
                        "error": abs(zc - bvp.center),
                        "error_time": abs(zc - z_discrete),
                        "reference": ref,
                    }
                )
        if p["scipy"]:
            t0 = time.perf_counter()
            try:
                f = eq.solve(
                    st,
                    t_range=p["t_end"],
                    dt=p["dt"],
                    solver="scipy",
                    method="BDF",
                    rtol=1e-8,
                    atol=1e-10,
                    tracker=None,
                )
                zc = eq.center_value(f)
            except Exception as err:  # noqa: BLE001 - reported in the row
                zc = math.nan
                ctx_note = f"{type(err).__name__}: {err}"
            else:
                ctx_note = ""
            rows.append(
                {
                    "scheme": "method of lines",
                    "solver": "scipy BDF (rtol 1e-8, atol 1e-10)",
                    "resolution": f"dx={dx:g}",
                    "wall_s": time.perf_counter() - t0,
                    "error": abs(zc - bvp.center),
                    "error_time": abs(zc - z_discrete),
                    "reference": ref,
                    **({"note": ctx_note} if ctx_note else {}),
                }
            )

    def draw(fig, ax):
        for i, (scheme, marker) in enumerate(
            (("lie", "o"), ("strang", "s"), ("method of lines", "^"), ("forward-backward", "D"))
        ):
            sel = [r for r in rows if r["scheme"] == scheme and math.isfinite(r["error"])]
            if sel:
                ax.loglog(
                    [r["wall_s"] for r in sel],
                    [r["error"] for r in sel],
                    marker,
                    color=f"C{i}",
                    label=f"{scheme}: vs steady BVP",
                )
                ax.loglog(
                    [r["wall_s"] for r in sel],
                    [max(r["error_time"], 1e-16) for r in sel],
                    marker,
                    mfc="none",
                    color=f"C{i}",
                    label=f"{scheme}: vs discrete steady state",
                )
        from matplotlib import ticker as mpl_ticker

        ax.xaxis.set_minor_formatter(mpl_ticker.NullFormatter())  # minor labels overlap
        ax.set_xlabel("wall time of the solve (s)")
        ax.set_ylabel("error of $z_0(0)$ (dimensionless)")
        ax.set_title(
            f"drum s0 = {p['s0']:g}, Ω = {p['omega']:g}, t_end = {p['t_end']:g}", fontsize=9
        )
        ax.legend(fontsize=7)

    ctx.save_figure("work_precision_drum.png", draw, figsize=(6.5, 4.5))
    errs = [r["error"] for r in rows if math.isfinite(r["error"])]
    return {
        "work_precision": rows,
        "z0_center_bvp": bvp.center,
        "error_estimate": min(errs) if errs else math.nan,
    }
