"""Scenes of the triangular/uphill transition line of the shallow chute (Figs. stab, 8).

transition-line       triangular/uphill boundary h(δ) from 1D runs vs the α→0 lines
                      of App. B (Eqs. int6, hd), with h_c and h_s        Figs. stab, 8
transition-line-fig8  the same with the preset of Fig. 8 (β=3.15, α=0.025)
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..analysis import attach_checks, check
from ..analysis.fronts import (
    FOLD_WINDOW,
    RICHARDSON_SAFETY,
)
from ..errors import ParameterError, check_positive, check_range
from ..parallel import parallel_map
from ..pdes.shallow_chute import ShallowChutePDE
from ..theory.chute import (
    HD_DELTA_MIN,
    transition_thickness,
    uphill_front_amplitude,
)
from ..theory.travelling_front import (
    uphill_front_existence_line,
)
from ..trackers import RearEdgeTracker
from ..trackers.front import fit_speed
from .registry import CoveragePoint, Limit, scene
from .shallow_chute import (
    FRONT_FOLD_ORDER,
    FRONT_TRIGGER_WIDTH,
    THRESHOLD_SCHEME,
    _check_scheme,
    _fold_run,
    _front_kwargs,
    _max_finite,
    _safe_dt,
    _simulate_retry,
    chute_pde,
)

# --- transition line ---------------------------------------------------------------------
#
# The triangular/uphill boundary at fixed δ is the smallest h0 for which the rear (uphill)
# edge of the avalanche started by a localized perturbation keeps climbing. Because of the
# velocity gap (Fig. 9) the uphill speed jumps from <= 0 to V0 > 0 there, so each run is
# classified by the late-time speed of its rear edge, and h0 is bisected.
#
# Why the old version returned NaN for β=3.15, α=0.025 at δ <= 1 (see notes/transition-line-fig8.md):
# for δ <= 1 there is no h_c, so the upper bracket was 3·h_int6 (10.2 at δ=1): there the
# uphill front is fast (≈ 2.6), reaches the top of the chute before t_end, and the speed
# fit over the last half of the track (mostly after the front had left) was noise
# (0.23 ± 2.4), so the run was called 'downhill' and the bracket rejected. In addition the
# old bump (amplitude 1, width 5) often decays in this linearly stable layer (δ < 1) at
# large β even where a larger perturbation climbs: at δ=0.8 it puts the line at 6.27
# instead of 5.73 (dx=0.5).
# Here the run stops when the rear edge reaches the top (then it is uphill), the speed is
# fitted over the last third of the run only, the upper bracket is found by stepping up
# from the α→0 line (Eq. int6) instead of a fixed multiple, and the Fig. 8 preset uses a
# wider, stronger perturbation; the result is checked against dx/2 (and dt/2), against
# another perturbation and against a 1.5× longer run.

TRANSITION_PRESETS = {
    # Fig. stab (dot-dashed line, circles): β=0.25, α=0.05 (μ=0.4)
    "stab": dict(
        alpha=0.05,
        beta=0.25,
        deltas=[1.0, 1.05, 1.1, 1.15, 1.2],
        bump=1.0,
        bump_width=5.0,
        check_deltas=[1.05],
        check_bump=1.5,
        check_bump_width=10.0,
        bvp_deltas=[0.9, 0.95, 1.0, 1.05, 1.1, 1.15],
        window=300.0,
    ),
    # Fig. 8 (dot-dashed line): β=3.15, α=0.025 (μ=0.2). A perturbation of amplitude 1
    # and width 5 decays in the subcritical layer at this β (see above): use 2 and 40.
    # (A still larger one, 3 and 80, reaches the outflow end at x = L and is not used.)
    "fig8": dict(
        alpha=0.025,
        beta=3.15,
        deltas=[0.65, 0.7, 0.8, 0.9, 1.0, 1.1, 1.2],
        bump=2.0,
        bump_width=40.0,
        check_deltas=[0.65, 0.8],
        check_bump=1.0,
        check_bump_width=20.0,
        bvp_deltas=[0.58, 0.6, 0.62, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0, 1.1, 1.2],
        window=600.0,
    ),  # the bump (±3 widths) must fit between the top and x0
}
TRANSITION_CHECKS = ("resolution", "perturbation", "duration")
TRIGGERS = ("bump", "front")
DECISIONS = ("deceleration", "fixed")  # how a run is called uphill (`_is_uphill`)


def _rear_edge_run(kw):
    """One 1D run for the transition line (module level, for Dask).

    kw: delta, h0, alpha, beta, alpha_bar, L, dx, dt, t_end, x0, bump, width, level, v_min
    and optionally trigger: 'bump' (default; a Gaussian of A, height bump, width `width`, at
    x0) or 'front' (A = A3(δ, h0)·½[1 + tanh((x − x0)/w)], w = front_width, default 5:
    an avalanche's rear edge; it climbs wherever a stable uphill front exists, i.e. down
    to the existence limit of the travelling-wave BVP or just above it).
    Returns dict(kind='uphill' | 'triangular' | 'none', rear_speed (>0 = uphill),
    rear_speed_error, t_stop, outcome). 'uphill': the rear edge reached the top of the
    chute, or climbs at > max(v_min, 3·error) over the last third of the run;
    'triangular': a fluidized region persists but its rear edge does not climb;
    'none': no fluidized region left (it decayed, or the avalanche flowed out at x = L).
    """
    N = int(round(kw["L"] / kw["dx"]))
    eq = chute_pde(
        alpha=kw["alpha"],
        beta=kw["beta"],
        delta0=kw["delta"],
        alpha_bar=kw["alpha_bar"],
        scheme=kw.get("scheme"),
    )
    grid = ShallowChutePDE.make_grid(L=kw["L"], N=N)
    if kw.get("trigger", "bump") == "front":  # the layer below x0 fluidized (A = A3)
        try:
            amp = uphill_front_amplitude(kw["delta"], kw["h0"])
        except ParameterError:
            amp = 1.0
        state = eq.initial_state(
            grid,
            h0=kw["h0"],
            front_amplitude=amp,
            front_position=kw["x0"],
            front_width=kw.get("front_width", FRONT_TRIGGER_WIDTH),
        )
    else:
        state = eq.initial_state(
            grid,
            h0=kw["h0"],
            bump_amplitude=kw["bump"],
            bump_position=kw["x0"],
            bump_width=kw["width"],
        )
    dt = _safe_dt(kw["dt"], grid.discretization[0], 1)
    t_end = float(kw["t_end"])
    margin = max(20.0, 2 * kw["width"])
    # ends the run when the edge reaches the top (uphill) or max A < level/4 (decayed)
    tr = RearEdgeTracker(kw["level"], margin, interrupts=max(t_end / 300, dt))
    _, _, dt = _simulate_retry(eq, state, t_end, dt=dt, trackers=[tr])
    t = np.asarray(tr.times)
    x = np.asarray(tr.positions)
    v = err = math.nan
    if tr.outcome == "top":
        kind = "uphill"
    elif tr.outcome == "decayed":
        kind = "none"
    else:
        late = (t >= 2.0 / 3.0 * t_end) & np.isfinite(x)
        if late.sum() < 8:
            kind = "none"
        else:
            v, err = fit_speed(t[late], -x[late], 1.0)
            kind = "uphill" if v > max(kw["v_min"], 3 * err) else "triangular"
    return dict(
        kind=kind,
        rear_speed=v,
        rear_speed_error=err,
        t_stop=float(t[-1]) if t.size else 0.0,
        outcome=tr.outcome or "t_end",
        dt=dt,
    )


def _is_uphill(p, delta, h0, **over):
    """Whether a perturbation of a layer h0 at δ gives an uphill avalanche (one run).

    decide='deceleration' (default): a `_fold_run` in a window moving with the front,
    until it has converged (uphill) or collapsed / passed the fold's ghost (not uphill),
    capped at t_end (a run still climbing then counts as uphill and is recorded in
    `undecided` of `p`, if given). decide='fixed': `_rear_edge_run`, the rear edge's
    speed over the last third of a chute of length L at t_end (counts fronts that
    collapse after t_end as uphill: the ghost of the fold)."""
    kw = _front_kwargs(p, delta=delta, h0=h0, trigger=p.get("trigger", "bump"))
    kw.update(over)
    if p.get("decide", "fixed") == "fixed":
        return _rear_edge_run(kw)["kind"] == "uphill"
    kw.update(window=p["window"], t_max=kw["t_end"], accel_tol=p["accel_tol"])
    r = _fold_run(kw)
    if r["kind"] == "undetermined" and isinstance(p.get("undecided"), list):
        p["undecided"].append((float(delta), float(h0)))
    return r["kind"] != "not-uphill"


def _transition_point(point):
    """Transition thickness at one δ (module level, for Dask): step from a starting
    guess (default: the α→0 line, Eq. int6) by factors of `step` until the uphill /
    not-uphill change is bracketed, then bisect to a relative half-width `h_tol`.

    point = (p, delta[, over[, guess]]), `over` overrides run parameters (dx, dt, bump,
    ...). Returns dict(h, error (bisection half-width), status, n_runs, lo, hi,
    h_infinite_viscosity, h_single_mode, h_c). status: 'bracketed', 'merges-with-h_c'
    (no uphill run below 0.98 h_c; the line lies in [0.98, 1] h_c), 'uphill-at-lower-limit'
    or 'no-uphill-below-upper-limit' (both give NaN)."""
    p, d, *rest = point
    p = dict(p, undecided=[])  # runs not decided by t_end (decide='deceleration')
    over = dict(rest[0]) if rest else {}
    guess = rest[1] if len(rest) > 1 else None
    iv = transition_thickness(d, "infinite-viscosity")
    sm = transition_thickness(d, "single-mode") if d > HD_DELTA_MIN else math.nan
    hc = math.pi / (2 * math.sqrt(d - 1)) if d > 1 else math.inf
    # above h_c the static layer is linearly unstable, the front into it always climbs:
    # the line lies below h_c. Without h_c (δ <= 1) search up to h_max_factor·h_int6
    h_top = 0.98 * hc if math.isfinite(hc) else float(p["h_max_factor"]) * iv
    h_bottom = 0.5 * iv
    f = float(p["step"])
    runs = {}

    def up(h):
        if h not in runs:
            runs[h] = _is_uphill(p, d, h, **over)
        return runs[h]

    res = dict(
        h=math.nan,
        error=math.nan,
        lo=math.nan,
        hi=math.nan,
        h_infinite_viscosity=iv,
        h_single_mode=sm,
        h_c=hc,
    )
    h = min(guess if guess and math.isfinite(guess) else iv, h_top)
    if up(h):
        hi, lo = h, h / f
        while up(lo):
            hi, lo = lo, lo / f
            if lo < h_bottom:
                return dict(res, status="uphill-at-lower-limit", n_runs=len(runs))
    else:
        lo, hi = h, min(h * f, h_top)
        while not up(hi):
            if hi >= h_top:
                if math.isfinite(hc):
                    return dict(
                        res,
                        h=0.99 * hc,
                        error=0.01 * hc,
                        lo=0.98 * hc,
                        hi=hc,
                        status="merges-with-h_c",
                        n_runs=len(runs),
                    )
                return dict(res, status="no-uphill-below-upper-limit", n_runs=len(runs))
            lo, hi = hi, min(hi * f, h_top)
    for _ in range(int(p["bisect"])):
        if 0.5 * (hi - lo) <= float(p["h_tol"]) * 0.5 * (hi + lo):
            break
        mid = 0.5 * (lo + hi)
        if up(mid):
            hi = mid
        else:
            lo = mid
    und = [h for _, h in p["undecided"]]
    return dict(
        res,
        h=0.5 * (lo + hi),
        error=0.5 * (hi - lo),
        lo=lo,
        hi=hi,
        status="bracketed",
        n_runs=len(runs),
        undecided=und,
        hi_undecided=hi in und,
    )


def _front_existence(p, deltas):
    """The existence limit of the uphill front (SciPy BVP, the fold of the branch of
    travelling fronts; pde_granular.theory.travelling_front) at the scene's deltas and
    bvp_deltas, if `bvp` (and ᾱ = 0: the BVP has no convective term). Returns (line dict
    or None, scene keys: h_front_existence, …_error, V0_front_existence at `deltas`,
    front_existence = the whole line with its status per δ and wall time)."""
    nan = [math.nan] * len(deltas)
    if not int(p["bvp"]) or p["alpha_bar"] != 0:
        why = "bvp=0" if not int(p["bvp"]) else "alpha_bar != 0 (the BVP has no ᾱ term)"
        return None, {
            "h_front_existence": nan,
            "h_front_existence_error": nan,
            "V0_front_existence": nan,
            "front_existence": {"available": False, "reason": why},
        }
    t0 = time.perf_counter()
    ds = sorted(set(deltas) | set(p["bvp_deltas"]))
    line = uphill_front_existence_line(p["alpha"], p["beta"], ds)
    at = {d: k for k, d in enumerate(line["delta"])}
    line = dict(line, available=True, wall_time_s=time.perf_counter() - t0)
    return line, {
        "h_front_existence": [line["h"][at[d]] for d in deltas],
        "h_front_existence_error": [line["h_error"][at[d]] for d in deltas],
        "V0_front_existence": [line["V0"][at[d]] for d in deltas],
        "front_existence": line,
    }


def _resolve_transition(p):
    if p["preset"] not in TRANSITION_PRESETS:
        raise ParameterError(
            f"unknown preset {p['preset']!r}; allowed: {', '.join(TRANSITION_PRESETS)}"
        )
    q = dict(p)
    pre = TRANSITION_PRESETS[p["preset"]]
    for k, v in pre.items():
        if q.get(k) in (None, []):
            q[k] = v
    q["deltas"] = [float(d) for d in q["deltas"]]
    check_positive("alpha", q["alpha"])
    check_positive("beta", q["beta"], allow_zero=True)
    check_positive("bump", q["bump"])
    check_positive("bump_width", q["bump_width"])
    check_range("step", q["step"], 1.01, 2.0)
    check_range("h_tol", q["h_tol"], 1e-4, 0.5)
    check_range("check_h_tol", q["check_h_tol"], 1e-4, 0.5)
    check_positive("check_bump", q["check_bump"])
    check_positive("check_bump_width", q["check_bump_width"])
    check_range("h_max_factor", q["h_max_factor"], 1.0, 20.0)
    check_positive("v_min", q["v_min"])
    q["check_deltas"] = [float(d) for d in q["check_deltas"]]
    q["bvp_deltas"] = [float(d) for d in q["bvp_deltas"]]
    if q["trigger"] not in TRIGGERS:
        raise ParameterError(f"unknown trigger {q['trigger']!r}; allowed: {', '.join(TRIGGERS)}")
    if q["decide"] not in DECISIONS:
        raise ParameterError(f"unknown decide={q['decide']!r}; allowed: {', '.join(DECISIONS)}")
    for d in q["deltas"] + q["check_deltas"] + q["bvp_deltas"]:
        # Eq. (int6) has a root for δ > ½ (docs/paper-notes.md item 7)
        check_range("deltas", d, 0.56, 1.99)
    checks = [c for c in str(q["checks"]).replace(" ", "").split("+") if c]
    for c in checks:
        if c not in TRANSITION_CHECKS:
            raise ParameterError(
                f"unknown check {c!r} in checks={q['checks']!r}; allowed: "
                f"{'+'.join(TRANSITION_CHECKS)} (joined by '+') or ''"
            )
    q["checks"] = checks
    q["scheme"] = _check_scheme(q["scheme"])
    return q


_TL_DEFAULTS = dict(
    preset="stab",
    deltas=[],
    alpha=None,
    beta=None,
    alpha_bar=0.0,
    bump=None,
    bump_width=None,
    check_bump=None,
    check_bump_width=None,
    bisect=12,
    h_tol=0.005,
    check_h_tol=0.001,
    step=1.1,
    h_max_factor=4.0,
    v_min=0.1,
    L=1000.0,
    dx=0.5,
    dt=0.01,
    t_end=5000.0,
    x0=750.0,
    level=0.1,
    check_deltas=[],
    checks="resolution+perturbation",
    workers=0,
    scheduler="",
    trigger="bump",
    bvp=1,
    bvp_deltas=[],
    decide="deceleration",
    window=None,
    accel_tol=1e-6,
    alpha0_check=1,
    scheme=THRESHOLD_SCHEME,
)
_TL_QUICK = dict(
    deltas=[1.0, 1.1],
    h_tol=0.005,
    check_h_tol=0.002,
    dx=1.0,
    dt=0.02,
    t_end=4000.0,
    L=700.0,
    x0=525.0,
    checks="resolution",
    bvp_deltas=[1.0, 1.1],
)
_TL_LIMITS = dict(
    deltas=Limit(
        0.56, 1.99, why="Eq. (int6) has a root for δ > ½ (docs/paper-notes.md item 7); c(δ) > 0"
    ),
    check_deltas=Limit(0.56, 1.99),
    bvp_deltas=Limit(0.56, 1.99),
    alpha=Limit(0.0, 10.0, low_inclusive=False),
    beta=Limit(0.0, 100.0),
    alpha_bar=Limit(0.0, 10.0),
    bump=Limit(0.0, 10.0, low_inclusive=False),
    bump_width=Limit(0.5, 100.0),
    check_bump=Limit(0.0, 10.0, low_inclusive=False),
    check_bump_width=Limit(0.5, 100.0),
    bisect=Limit(1, 100, integer=True),
    h_tol=Limit(1e-4, 0.5),
    check_h_tol=Limit(1e-4, 0.5),
    step=Limit(1.01, 2.0),
    h_max_factor=Limit(1.0, 20.0),
    v_min=Limit(0.0, 10.0, low_inclusive=False),
    L=Limit(50.0, 1e5),
    dx=Limit(0.05, 4.0, why="the resolution check runs at dx/2"),
    dt=Limit(0.0, 1.0, low_inclusive=False, why="also ≤ 0.9 dx²/2 (capped there)"),
    t_end=Limit(4 * FOLD_WINDOW, 1e6, why="decide='deceleration' needs ≥ 3 windows of 100"),
    x0=Limit(0.0, 1e5),
    level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
    workers=Limit(0, 64, integer=True),
    bvp=Limit(0, 1, integer=True),
    window=Limit(100.0, 1e5),
    accel_tol=Limit(0.0, 1e-3, low_inclusive=False),
    alpha0_check=Limit(0, 1, integer=True),
)


def _tl_coverage(preset_deltas, **extra):
    """Coverage points of the transition line: one δ each, against the BVP existence
    limit (the α → 0 check, an understood disagreement, is off), bisected finely so that
    the estimate is the resolution error, not the bracket."""
    return [
        CoveragePoint(
            dict(
                deltas=[d],
                check_deltas=[d],
                bvp_deltas=[d],
                alpha0_check=0,
                h_tol=0.001,
                check_h_tol=0.001,
                workers=1,
                **extra,
            ),
            quick=True,
            slow=True,
            label=f"delta={d:g}" + "".join(f",{k}={v}" for k, v in extra.items()),
        )
        for d in preset_deltas
    ]


@scene(
    "transition-line-fig8",
    "Fig. 8: triangular/uphill boundary for β=3.15, α=0.025 (= transition-line preset=fig8)",
    defaults=dict(_TL_DEFAULTS, preset="fig8"),
    quick=dict(_TL_QUICK, deltas=[0.8, 1.0], check_deltas=[0.8], bvp_deltas=[0.8, 1.0]),
    limits=_TL_LIMITS,
    coverage=_tl_coverage([0.9, 1.0, 1.2], trigger="front"),
    figure="Fig. 8",
    caption="Comparison of theoretical and experimental phase diagrams; dot-dashed: the "
    "boundary between triangular and uphill avalanches for β=3.15, α=0.025 (μ=0.2); "
    "dotted: the transition curve in the infinite viscosity limit.",
    paper="the finite-α line (β=3.15, α=0.025) lies close above the dotted α→0 line "
    "(Eq. int6) over the experimental range (no numbers in the text).",
)
@scene(
    "transition-line",
    "triangular/uphill boundary h(δ) from 1D A–h runs vs the α→0 lines (Eqs. int6, hd)",
    defaults=_TL_DEFAULTS,
    quick=_TL_QUICK,
    limits=_TL_LIMITS,
    coverage=_tl_coverage([1.0, 1.05, 1.1]),
    figure="Figs. stab, 8",
    caption="Fig. stab dot-dashed/circles: transition line triangular→uphill from the A–h "
    "model for β=0.25, α=0.05 (μ=0.4); Fig. 8: the same for β=3.15, α=0.025 beside "
    "the infinite-viscosity line (dotted).",
    paper="the finite-α line lies above the α→0 (infinite-viscosity) line, which is its lower "
    "bound; both lie between h_s and h_c. Fig. 8 (preset fig8): the finite-α line "
    "(β=3.15, α=0.025) lies close above the dotted α→0 line over the experimental range.",
)
def transition_line(p, ctx):
    """preset 'stab' (Fig. stab: β=0.25, α=0.05) or 'fig8' (Fig. 8: β=3.15, α=0.025);
    alpha, beta, deltas, bump, bump_width, check_deltas, check_bump, check_bump_width
    override the preset. trigger: 'bump' (the paper's localized perturbation) or 'front'
    (the layer below x0 fluidized). checks: any of resolution (dx/2 and dt/2),
    perturbation (bump check_bump, width check_bump_width; for trigger='front' a 4× wider
    front), duration (1.5× t_end), joined by '+'; each is a bisection at each of
    check_deltas to check_h_tol, compared with a reference bisection there. bvp=1 adds
    the existence limit of the uphill front (travelling-wave BVP) at deltas ∪ bvp_deltas."""
    try:
        from ..theory.stationary import existence_thickness as h_s_of
    except ImportError:  # pragma: no cover - provided by the stationary theory
        h_s_of = None
    p = _resolve_transition(p)
    deltas = p["deltas"]
    t0 = time.perf_counter()
    res = parallel_map(
        _transition_point, [(p, d) for d in deltas], workers=p["workers"], scheduler=p["scheduler"]
    )
    wall_main = time.perf_counter() - t0
    h_fin = [r["h"] for r in res]
    h_fin_err = [r["error"] for r in res]
    # checks at each of check_deltas: the same bisection with one change, started from the
    # result there and bisected to the finer tolerance check_h_tol (as is a reference
    # bisection), so that the change is resolved and not hidden by the bisection step
    over = {
        "resolution": dict(dx=p["dx"] / 2, dt=p["dt"] / 2),
        "perturbation": (
            dict(bump=p["check_bump"], width=p["check_bump_width"])
            if p["trigger"] == "bump"
            else dict(front_width=4 * FRONT_TRIGGER_WIDTH)
        ),
        "duration": dict(t_end=1.5 * p["t_end"]),
    }
    t1 = time.perf_counter()
    sens = {c: [] for c in p["checks"]}
    rel2_at = {}
    if p["checks"]:
        pc = dict(p, h_tol=p["check_h_tol"])
        names = ["reference"] + p["checks"]
        for dc in p["check_deltas"]:
            start = res[deltas.index(dc)]["h"] if dc in deltas else None
            chk = parallel_map(
                _transition_point,
                [(pc, dc, over.get(c, {}), start) for c in names],
                workers=p["workers"],
                scheduler=p["scheduler"],
            )
            ref = chk[0]
            rel2_at[dc] = 0.0
            for c, r in zip(names[1:], chk[1:]):
                diff = abs(r["h"] - ref["h"])
                sens[c].append(
                    dict(
                        delta=dc,
                        change=over[c],
                        h=ref["h"],
                        h_error=ref["error"],
                        h_changed=r["h"],
                        h_changed_error=r["error"],
                        difference=diff,
                        relative_difference=diff / ref["h"],
                        bracket_status=r["status"],
                    )
                )
                # the resolution change dx → dx/2 is the Richardson estimate's |Δ|: the error
                # at dx is |Δ|·2^p/(2^p − 1) (p = FRONT_FOLD_ORDER, measured), × the safety;
                # |Δ| is known only to the two bisection half-widths: the largest one counts
                if c == "resolution":
                    k = 2.0**FRONT_FOLD_ORDER
                    scale = RICHARDSON_SAFETY * k / (k - 1.0)
                    diff_max = diff + ref["error"] + r["error"]
                else:
                    scale, diff_max = 1.0, diff
                rel2_at[dc] += (scale * diff_max / ref["h"]) ** 2
    wall_checks = time.perf_counter() - t1
    # total error of each point: bisection half-width and the relative changes of the
    # checks at the nearest of check_deltas (scaled to h; the resolution change by the
    # Richardson factor), added in quadrature
    h_tot = []
    for d, h, e in zip(deltas, h_fin, h_fin_err):
        rel2 = rel2_at[min(rel2_at, key=lambda c: abs(c - d))] if rel2_at else 0.0
        h_tot.append(math.sqrt(e * e + rel2 * h * h))
    fe, fe_keys = _front_existence(p, deltas)
    verdicts = _transition_verdicts(p, deltas, res, h_fin, h_tot, fe_keys, bool(rel2_at))

    def draw(fig, ax):
        if fe is not None:
            ax.plot(
                fe["delta"],
                fe["h"],
                "s-",
                ms=3,
                lw=1,
                color="C5",
                label="front existence limit (BVP)",
            )
        # Eq. (int6) costs ~0.2 s per point: 25 points, denser near δ = ½
        dd = 0.5 + np.geomspace(0.06, 1.1, 25)
        ax.plot(
            dd,
            [transition_thickness(x, "infinite-viscosity") for x in dd],
            ":",
            label="α→0, Eq. (int6)",
        )
        ax.plot(
            dd,
            [transition_thickness(x, "single-mode") for x in dd],
            "-.",
            lw=0.8,
            label="α→0 single mode, Eq. (hd)",
        )
        d1 = np.linspace(1.001, 1.6, 200)
        ax.plot(d1, np.pi / (2 * np.sqrt(d1 - 1)), "--", label="h_c (stab1)")
        if h_s_of is not None:
            ax.plot(dd, [h_s_of(x) for x in dd], "-", label="h_s (hmin)")
        ax.errorbar(
            deltas,
            h_fin,
            yerr=h_tot,
            fmt="o-.",
            label=f"A–h runs α={p['alpha']:g}, β={p['beta']:g}",
        )
        ax.set_ylim(0, 12)
        ax.set_xlim(0.55, 1.6)
        ax.set_xlabel("δ")
        ax.set_ylabel("layer thickness h / l")
        ax.legend(fontsize=8)
        ax.set_title(f"triangular/uphill transition, β={p['beta']:g}, α={p['alpha']:g}")

    ctx.save_figure("transition_line.png", draw, figsize=(5.5, 4.5))
    errs = h_tot + [c["difference"] for cs in sens.values() for c in cs]
    out = {
        **fe_keys,
        "delta": deltas,
        "h_finite_alpha": h_fin,
        "h_finite_alpha_error": h_fin_err,
        "h_finite_alpha_total_error": h_tot,
        "h_infinite_viscosity": [r["h_infinite_viscosity"] for r in res],
        "h_single_mode": [r["h_single_mode"] for r in res],
        "h_c": [r["h_c"] for r in res],
        "bracket_status": [r["status"] for r in res],
        "n_runs": [r["n_runs"] for r in res],
        "undecided_runs": [len(r.get("undecided", [])) for r in res],
        "sensitivity": sens,
        "alpha": p["alpha"],
        "beta": p["beta"],
        "bump": p["bump"],
        "bump_width": p["bump_width"],
        "trigger": p["trigger"],
        "decide": p["decide"],
        "wall_time_line_s": wall_main,
        "wall_time_checks_s": wall_checks,
        "error_estimate": _max_finite(errs),
        "error_estimate_of": "h_finite_alpha: max of h_finite_alpha_total_error (bisection "
        "half-width ⊕ relative changes under the checks at the nearest "
        "of check_deltas: dx/2 and dt/2 (Richardson factor, measured "
        "order), other perturbation, 1.5× t_end)",
    }
    attach_checks(out, *verdicts)
    return out


def _transition_verdicts(p, deltas, res, h_fin, h_tot, fe_keys, have_checks):
    """The verdicts of the transition line at each δ: against the existence limit of the
    uphill front (the travelling-wave BVP; the sharp line of the continuum model) and,
    with alpha0_check, against the α → 0 line Eq. (int6) (an understood disagreement at
    finite α: its explanation gives the numbers)."""
    out = []
    hb = fe_keys.get("h_front_existence", [])
    hbe = fe_keys.get("h_front_existence_error", [])
    src = "theory.travelling_front.uphill_front_existence_line (BVP fold at fixed δ)"
    for k, (d, r) in enumerate(zip(deltas, res)):
        why = ""
        if r["status"] != "bracketed":
            why = f"the runs' line at δ={d:g} is {r['status']}"
        elif not have_checks:
            why = "no resolution check (checks='' ): the error estimate is the bisection only"
        elif r.get("hi_undecided"):
            why = (
                f"the run at the upper bracket h={r['hi']:.5g} was not decided by "
                f"t_end={p['t_end']:g}"
            )
        name = f"h_finite_alpha[delta={d:g}]"
        ref = hb[k] if k < len(hb) else math.nan
        rec = check(
            name,
            h_fin[k],
            ref,
            h_tot[k],
            reference_error=hbe[k] if k < len(hbe) and math.isfinite(hbe[k]) else 0.0,
            source=src,
            reason=why or ("" if math.isfinite(ref) else "no BVP existence limit at this δ"),
        )
        if rec["status"] == "disagrees" and h_fin[k] > ref:
            if p["trigger"] == "bump":
                rec["explanation"] = (
                    f"the bump ({p['bump']:g}, width {p['bump_width']:g}) line is a "
                    f"nucleation threshold, a different quantity from the existence limit: "
                    f"between the two, fronts exist and climb (started from a front, "
                    f"trigger='front', runs climb down to the limit: δ=1.0 3.916, 3.940, "
                    f"3.951 at dx=1, 0.5, 0.25 → 3.963 vs the BVP 3.960 at β=3.15, "
                    f"α=0.025), but this bump does not start one (at δ=0.8 the bump line is "
                    f"5.726 at dx=0.5 vs the limit 5.492: +4.3 %, growing as dx → 0); "
                    f"notes/shallow-chute.md"
                )
            elif d <= 0.85:
                rec["explanation"] = (
                    "at δ ≲ 0.8 the fronts just above the fold are unstable: the limit of "
                    "stable fronts lies above the existence limit (δ=0.8: 5.431, 5.480, "
                    "5.505 at dx=1, 0.5, 0.25 → 5.53, +0.7 % above the BVP 5.492; "
                    "+1.1…1.4 % at δ ≤ 0.7); notes/shallow-chute.md"
                )
        out.append(rec)
        if int(p["alpha0_check"]):
            iv = r["h_infinite_viscosity"]
            a = float(p["alpha"])
            bvp_here = (
                f"the exact existence limit of the continuum model at this α (BVP) "
                f"is {ref:.4g}, {100 * (ref / iv - 1):.1f} % above Eq. int6"
                if math.isfinite(ref)
                else ""
            )
            out.append(
                check(
                    f"h_finite_alpha_vs_alpha0[delta={d:g}]",
                    h_fin[k],
                    iv,
                    h_tot[k],
                    source="theory.chute.transition_thickness (Eq. int6, α → 0)",
                    reason="" if r["status"] == "bracketed" else why,
                    explanation=(
                        f"α={a:g} is not α → 0: the runs' line is {h_fin[k]:.4g}, "
                        f"{100 * (h_fin[k] / iv - 1):.1f} % above Eq. int6 ({iv:.4g}); "
                        f"{bvp_here}{'; ' if bvp_here else ''}the line approaches α → 0 as √α "
                        f"(App. C: the velocity gap is O(√α)): at δ=1, β=3.15 the runs give "
                        f"h − h_hd = 0.18, 0.29, 0.61 at α = 0.0025, 0.00625, 0.025 (≈ 3.6–3.8 √α; "
                        f"their √α extrapolation 3.396 ± 0.034 is Eq. hd, 3.3997), while "
                        f"resolution (dx 0.5 → 0.25: +0.3 %), run length (t_end 400 → 600, or "
                        f"until decided: ≤ 0.1 %) and trigger (bump vs front: 1.8 %) move it by "
                        f"≤ 2 %; notes/shallow-chute.md"
                    ),
                )
            )
    return out
