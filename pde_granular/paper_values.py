"""What the paper reports, number by number, for the reproduction report.

Aranson & Tsimring, PRE 65, 061303 (2002) states few numbers; most of its results are
figures. :data:`PAPER_VALUES` lists, per scene and result key, what the paper says about
a quantity the scene measures: a number in the text or a caption (``kind="text"``), the
paper's formula evaluated at the scene's parameters (``kind="formula"``), a bound or a
window (``relation`` ``>``, ``<``), or a qualitative statement compared word for word
(``relation="is"``). The figures of the source are not available as images, so no value
is a reading off a plot; where the paper gives only a figure the row says so.

The rule for a number written "≈ x" (V0 ≈ 0.35, δ_c ≈ 0.72) or as a window edge
(2.6 < W < 3.6): the paper's value carries half a unit of its last digit as its own
reading error for a window edge (±0.05 for 2.6) and one unit of the last digit for "≈"
(±0.01 for 0.35); a formula carries none. The report compares each row with
:func:`pde_granular.analysis.verdict.check` (``reference_error`` = that tolerance); a
disagreement the package has explained (a correction of the paper, a property of the
model) is ``explained``, with the explanation shown in the scene's section.

:data:`SCENE_NOTES` maps each scene to the items of ``docs/paper-notes.md`` (its list of
corrections to the paper) the scene relies on; the registry uses it as the default of
``@scene(notes=...)``. :data:`DEVIATIONS` lists what the package found that the paper does
not say, per scene, with the notes file where it is measured.
"""

from __future__ import annotations

import dataclasses
import math
import re
from typing import Any

__all__ = [
    "PaperValue",
    "PAPER_VALUES",
    "SCENE_NOTES",
    "DEVIATIONS",
    "paper_values_for",
    "notes_for",
    "lookup",
]


@dataclasses.dataclass(frozen=True)
class PaperValue:
    """One quantity the paper reports beside the scene result it is compared with.

    Attributes:
        scene: scene name
        key: result key of our value (dotted path, ``name[i]`` for list items), or a
            callable ``(params, result) -> (value, error)``
        quantity: what it is, for the table (may use ``{p[...]}`` / ``{r[...]}``)
        units: units of both values ("" = dimensionless)
        paper: the paper's value: a number, a string (``relation="is"``), a tuple of
            accepted strings, or a callable ``(params, result)`` returning one (None when
            the paper says nothing at these parameters)
        relation: ``"="`` (within the errors), ``">"``/``"<"`` (a bound), ``"is"`` (a label)
        tolerance: the paper value's own reading error (see the module docstring)
        kind: ``"text"`` (a number the paper states), ``"formula"`` (the paper's formula
            evaluated at the scene's parameters), ``"label"`` (a qualitative statement)
        where: where in the paper (section, equation, figure caption)
        error_key: result key of our error estimate (default: the scene's check of the
            same quantity, else ``error_estimate`` if `error_of_estimate` says so)
        explanation: why an expected disagreement is understood (shown as ``explained``)
        hint: how to compute the value when the scene's settings do not
    """

    scene: str
    key: Any
    quantity: str
    units: str
    paper: Any
    relation: str = "="
    tolerance: float = 0.0
    kind: str = "text"
    where: str = ""
    error_key: str | None = None
    explanation: str = ""
    hint: str = ""

    def paper_value(self, params: dict, result: dict):
        """The paper's value at the scene's parameters (None: the paper says nothing)."""
        value = self.paper
        if callable(value):
            try:
                value = value(params, result)
            except (KeyError, IndexError, TypeError, ValueError):
                value = None
        return value

    def label(self, params: dict, result: dict) -> str:
        try:
            return self.quantity.format(p=params, r=result)
        except (KeyError, IndexError, AttributeError, ValueError):
            return self.quantity


_MISSING = object()


def lookup(result: dict, key: str, default=None):
    """``result`` at a dotted/indexed path: ``"a.b"``, ``"delta[0]"``, ``"x.y[1]"``."""
    cur: Any = result
    for part in key.split("."):
        name, *idx = part.split("[")
        if name:
            if not isinstance(cur, dict) or name not in cur:
                return default
            cur = cur[name]
        for i in idx:
            try:
                cur = cur[int(i.rstrip("]"))]
            except (IndexError, TypeError, ValueError, KeyError):
                return default
    return cur


def _closest_steady_S(params: dict, result: dict):
    """S at the largest W of the steady runs of the Couette sweep (from the scene's checks
    ``S_final[direction, W=...]``), with its error estimate."""
    best = None
    for rec in result.get("checks") or []:
        m = re.match(r"S_final\[\w+, W=([0-9.eE+-]+)\]", str(rec.get("quantity", "")))
        if m and (best is None or float(m.group(1)) > best[0]):
            best = (float(m.group(1)), rec.get("value"), rec.get("error"))
    if best is None:
        return None, None
    return best[1], best[2]


def _t0_exponent(params: dict, result: dict):
    """k of T0 ∝ J^−k at small J (least squares over ``T0_law``), with the change of k
    at half the resolution as its error."""
    law = result.get("T0_law")
    if not law or law.get("exponent") is None:
        return None, None
    import numpy as np

    J, coarse = law["J"], law.get("T0_half_resolution") or []
    ok = [i for i, t in enumerate(coarse) if t is not None and math.isfinite(t) and t > 0]
    error = None
    if len(ok) >= 2:
        k_coarse = -float(
            np.polyfit(np.log([J[i] for i in ok]), np.log([coarse[i] for i in ok]), 1)[0]
        )
        error = abs(law["exponent"] - k_coarse)
    return law["exponent"], error


def _chute_flux_regime(params: dict, result: dict):
    J = params.get("J")
    if J is None:
        return None
    if abs(J - 0.4) < 1e-9:
        return "avalanches"
    if abs(J - 0.6) < 1e-9:
        return "steady"
    return None


def _couette_regime(params: dict, result: dict):
    W = params.get("W", 0.0)
    if W <= 2.6:
        return "stick-slip"
    if W >= 3.6:
        return ("steady", "sliding")
    return None


def _all_same(key: str):
    def get(params, result):
        values = result.get(key) or []
        if values and all(v == values[0] for v in values):
            return values[0], None
        return (", ".join(map(str, values)) if values else None), None

    return get


_WINDOW = "Fig. bifurc caption: 'oscillations coexist with steady sliding for 2.6 < W < 3.6'"
_COUETTE_EDGE = (
    "the lower edge of this model's bistable window is the subcritical Hopf point of the "
    "sliding state, W_H = 2.8833 ± 0.0004 (converged in dz and depth); the paper's 2.6 "
    "is not a property of the equations as written (notes/bifurcation.md, "
    "notes/shear-flows.md)"
)
_COUETTE_UPPER_EDGE = (
    "the upper edge of this model's bistable window is the fold of the stick-slip orbits, "
    "W_fold = 3.6719 ± 0.0004 (continued from W_H on dz = 1 … 0.125, order 2.0), 2 % above "
    "the paper's 3.6; the paper's value is the last stick-slip point of a time-stepped sweep "
    "written to one decimal, and this package's own sweep (couette-bifurcation, W steps "
    "0.125–0.25) also ends its stick-slip at 3.5–3.6, below the fold by about one W step "
    "(notes/bifurcation.md)"
)
_DRUM_OMEGA = (
    "the steady drum flow of Eqs. (z00), (delta0) is linearly unstable below the Hopf "
    "point Ω_c (0.0295 at s0 = 100, 0.062 at s0 = 50), so the paper's steady profiles at "
    "Ω = 0.004–0.005 are not steady in this model; the paper's Ω probably has another "
    "normalisation (notes/drum.md §4, notes/deep-layer-and-drum.md)"
)
_T0 = (
    "T0 ∝ J⁻² in this model: the fed material forms a creeping heap that avalanches at a "
    "length ∝ J^-1/2 (paper-notes item 13; notes/chute-flux-period.md)"
)


def _avalanche_kind(scene: str) -> PaperValue:
    return PaperValue(
        scene,
        "kind",
        "avalanche at δ = {p[delta]}, h0 = {p[h0]}",
        "",
        lambda p, r: {1.07: "uphill", 1.02: ("downhill", "not-uphill")}.get(round(p["delta"], 4)),
        relation="is",
        kind="label",
        where="Fig. 7 caption and Sec. III C: δ = 1.02 downhill, δ = 1.07 also uphill",
    )


def _decay_length(key: str, param: str) -> PaperValue:
    return PaperValue(
        "velocity-profile",
        key,
        f"velocity decay length d_s at δ = {{p[{param}]}}",
        "l",
        lambda p, r: 1 / math.sqrt(1 - p[param]),
        kind="formula",
        where="Sec. III A, text before Fig. nasuno: d_s = 1/√(1−δ)",
    )


def _v0(key: str, error_key: str, quantity: str) -> PaperValue:
    return PaperValue(
        "velocity-gap",
        key,
        quantity,
        "l/τ",
        0.35,
        tolerance=0.01,
        where="Fig. 9 caption: 'V0 ≈ 0.35'",
        error_key=error_key,
    )


def _transition(scene: str, where: str) -> PaperValue:
    return PaperValue(
        scene,
        "h_finite_alpha[0]",
        "triangular/uphill transition h at δ = {r[delta][0]} (α = {r[alpha]})",
        "l",
        lambda p, r: r["h_infinite_viscosity"][0],
        relation=">",
        kind="formula",
        where=where,
        error_key="h_finite_alpha_total_error[0]",
    )


def _window_edge(scene, key, edge, paper, error_key, what="") -> PaperValue:
    return PaperValue(
        scene,
        key,
        f"{edge} edge of the bistable window{what}",
        "",
        paper,
        tolerance=0.05,
        where=_WINDOW,
        error_key=error_key,
        explanation=_COUETTE_EDGE if edge == "lower" else _COUETTE_UPPER_EDGE,
    )


PAPER_VALUES: tuple[PaperValue, ...] = (
    # ------------------------------------------------------------ Sec. II
    PaperValue(
        "front",
        "front_speed",
        "front speed V at δ = {p[delta]}",
        "l/τ",
        lambda p, r: (1 - 2 * p["delta"]) / math.sqrt(2),
        kind="formula",
        where="Sec. II: V = (1−2δ)/√2",
    ),
    # ------------------------------------------------------------ Sec. III A
    PaperValue(
        "stationary-flow",
        "flux_over_mu",
        "flux J/μ of the relaxed chute layer",
        "l³/τ per μ",
        lambda p, r: r["flux_over_mu_theory"],
        kind="formula",
        where="Eq. (j) on the stationary solution (lower branch), Fig. h_j",
    ),
    PaperValue(
        "stability-diagram",
        lambda p, r: (r.get("h_s_at_delta_2"), 1e-12),
        "existence limit h_s at δ = 2",
        "l",
        math.pi / 2,
        kind="formula",
        where="Sec. III A, Eq. (stab1): h_s → h_c = π/(2√(δ−1)) (equal for δ ≥ 2)",
    ),
    PaperValue(
        "chute-branch",
        "fold_h",
        "fold of the stationary branch h_s at δ = {p[delta]}",
        "l",
        lambda p, r: r["fold_h_theory"],
        kind="formula",
        where="Sec. III A, Eq. (hmin)",
    ),
    PaperValue(
        "chute-branch",
        "lower_branch_stable",
        "the lower branch is stable",
        "",
        True,
        relation="is",
        kind="label",
        where="Sec. III A, Fig. h_j (upper branch dashed)",
    ),
    PaperValue(
        "flux-thickness",
        "critical_delta",
        "δ_c of the deep layer (minimum J_c of J(δ))",
        "",
        0.72,
        tolerance=0.01,
        where="Sec. III A, text after Eq. (jvsd): 'δ > 0.72'; Fig. h_j inset",
    ),
    *(
        _decay_length(key, name)
        for key, name in (("fitted_decay_length", "delta"), ("fitted_decay_length2", "delta2"))
    ),
    # ------------------------------------------------------------ Sec. III B–D
    *(_avalanche_kind(name) for name in ("avalanche-1d", "free-surface-avalanche-1d")),
    PaperValue(
        "avalanche-1d",
        "uphill_front_speed",
        "uphill front speed at δ = {p[delta]}",
        "l/τ",
        0.35,
        relation=">",
        tolerance=0.01,
        where="Sec. III C and Fig. 9: V > V0 ≈ 0.35 for uphill fronts",
        error_key="error_estimate",
    ),
    PaperValue(
        "avalanche-2d",
        "kind",
        "avalanche type ({p[preset]} preset)",
        "",
        lambda p, r: {"triangular": "triangular", "uphill": "uphill"}.get(p["preset"]),
        relation="is",
        kind="label",
        where="Figs. 4 (point A of Fig. stab) and 5 (point B)",
    ),
    _v0("V0", "V0_error", "cutoff speed V0 of uphill fronts (travelling-wave fold)"),
    _v0("V0_simulated", "V0_simulated_error", "cutoff speed V0 from 1D runs at the threshold"),
    PaperValue(
        "chute-flux",
        "regime",
        "regime at J = {p[J]}",
        "",
        _chute_flux_regime,
        relation="is",
        kind="label",
        where="Fig. aval_fl caption: J = 0.6 steady, J = 0.4 periodic avalanches",
    ),
    PaperValue(
        "chute-flux",
        _t0_exponent,
        "exponent k of the avalanche period T0 ∝ J^−k as J → 0",
        "",
        1.0,
        where="Sec. III A: 'T0 ∼ J^{-1}'",
        explanation=_T0,
        hint="computed with --set sweep=1",
    ),
    _transition(
        "transition-line", "Fig. stab and App. B: the α → 0 line (Eq. int6) is the lower bound"
    ),
    _transition(
        "transition-line-fig8", "Fig. 8: the line lies close above the dotted α → 0 line (Eq. int6)"
    ),
    # ------------------------------------------------------------ Sec. IV
    PaperValue(
        "deep-avalanche",
        "wake_delta_limit",
        "slope δ in the wake of the avalanche",
        "",
        0.5,
        where="Fig. deep_aval caption: 'approaches the equilibrium value 1/2'",
        error_key="wake_delta_limit_error",
        explanation=(
            "behind the avalanche the fluidized depth grows uniformly at √2(δ − ½), so "
            "nothing lowers δ further: the wake slope settles at 0.582 (dx = 1; 0.583 at "
            "dx = 0.5) in this model (notes/drum.md §5)"
        ),
    ),
    PaperValue(
        "drum",
        "z0_center",
        "steady depth z0 at the drum centre, Ω = {p[omega]}, s0 = {p[s0]}",
        "l",
        lambda p, r: r["z0_center_cube_root_law"],
        kind="formula",
        where="Sec. IV C: z0 ∝ Ω^{1/3}(s0² − s²)^{1/3} far from the edges",
        explanation=(
            "the cube-root law is only the large-z0 limit of f(z0) = (3/(μβ))(Ω/2)(s0² − s²);"
            " the steady depth solves the full f (paper-notes item 2) and agrees with the "
            "steady BVP"
        ),
    ),
    PaperValue(
        "drum-profile",
        "regimes[0]",
        "regime at Ω = {p[omegas][0]}, s0 = {p[s0]}",
        "",
        lambda p, r: "steady" if p["omegas"] and 0.004 <= p["omegas"][0] <= 0.005 else None,
        relation="is",
        kind="label",
        where="Fig. drum4: stationary profiles at Ω = 0.004, 0.0045, 0.005",
        explanation=_DRUM_OMEGA,
    ),
    PaperValue(
        "drum-profile",
        lambda p, r: (
            r.get("omega_hopf"),
            abs(r["omega_hopf_bracket"][1] - r["omega_hopf_bracket"][0]) / 2
            if r.get("omega_hopf_bracket")
            else None,
        ),
        "Ω_c below which steady flow is lost (s0 = {p[s0]})",
        "1/τ",
        0.004,
        relation="<",
        where="Fig. drum4: steady profiles at Ω = 0.004–0.005, so Ω_c < 0.004",
        explanation=_DRUM_OMEGA,
    ),
    PaperValue(
        "drum-branch",
        "hopf_omega",
        "Ω_c below which steady flow is lost (s0 = {p[s0]})",
        "1/τ",
        0.004,
        relation="<",
        where="Figs. drum2, drum4 (s0 = 100): steady profiles at Ω = 0.004–0.005",
        error_key="hopf_omega_error_estimate",
        explanation=_DRUM_OMEGA,
    ),
    PaperValue(
        "drum-hysteresis",
        "hysteresis",
        "hysteresis between avalanches and steady flow in Ω",
        "",
        True,
        relation="is",
        kind="label",
        where="Fig. drum2 caption (arrows: the hysteretic transition)",
        explanation=(
            "the quick sweep (s0 = 20, 4 Ω, 800 time units each) decides no Ω both ways; "
            "the full sweep (s0 = 100) finds the loop between Ω = 0.03 and 0.07, an order "
            "of magnitude above the paper's Ω (notes/deep-layer-and-drum.md)"
        ),
    ),
    PaperValue(
        "drum-timeseries",
        _all_same("regimes"),
        "regime of the three runs (Ω = {p[omegas]})",
        "",
        "avalanches",
        relation="is",
        kind="label",
        where="Fig. drum2a: avalanches separated by quiescent states",
    ),
    # ------------------------------------------------------------ Sec. V
    PaperValue(
        "couette",
        "regime",
        "regime at W = {p[W]}",
        "",
        _couette_regime,
        relation="is",
        kind="label",
        where="Fig. oscill (W = 2: relaxation oscillations), Fig. shear (W = 5: sliding)",
    ),
    PaperValue(
        "couette-stress",
        _closest_steady_S,
        "S at the largest W of the steady runs (S decreases towards √(½+S0²))",
        "",
        lambda p, r: math.sqrt(0.5 + p["S0"] ** 2),
        relation=">",
        kind="formula",
        where="Sec. V A, after Eq. (lvl): S → √(1/2 + S0²) = 0.714 as W grows",
    ),
    _window_edge("couette-bifurcation", "W_sliding_edge", "lower", 2.6, "error_estimate"),
    _window_edge("couette-bifurcation", "W_bistable_high", "upper", 3.6, "error_estimate"),
    _window_edge(
        "couette-branch", "hopf_W", "lower", 2.6, "hopf_W_error_estimate", " (Hopf point W_H)"
    ),
    _window_edge(
        "couette-branch",
        "orbit_fold_W",
        "upper",
        3.6,
        "orbit_fold_W_error_estimate",
        " (fold of the stick-slip orbits)",
    ),
)

#: items of docs/paper-notes.md ("Typos and errors" and "Found by this project") each
#: scene relies on; the default of ``@scene(notes=...)``
SCENE_NOTES: dict[str, tuple[int, ...]] = {
    "stationary-flow": (10,),
    "flux-thickness": (10,),
    "velocity-profile": (10,),
    "avalanche-1d": (5, 11),
    "avalanche-2d": (11,),
    "opening-angle": (11,),
    "velocity-gap": (5, 6, 11, 12),
    "chute-flux": (13,),
    "transition-line": (7, 8, 14),
    "transition-line-fig8": (7, 8, 14),
    "deep-avalanche": (3, 4, 10),
    "drum": (2,),
    "drum-profile": (2, 4),
    "drum-hysteresis": (2, 4),
    "drum-timeseries": (2, 4),
    "drum-branch": (2,),
    "couette": (1,),
    "couette-stress": (1,),
    "couette-bifurcation": (1,),
    "couette-branch": (1,),
    "shear-3d": (9,),
}

#: what the package found that the paper does not say: scene -> [(text, where measured)]
DEVIATIONS: dict[str, tuple[tuple[str, str], ...]] = {
    "chute-flux": ((_T0, "notes/chute-flux-period.md, notes/chute-flux-period-readings.md"),),
    "couette-bifurcation": ((_COUETTE_EDGE, "notes/bifurcation.md"),),
    "couette-branch": ((_COUETTE_EDGE, "notes/bifurcation.md"),),
    "couette-stress": (
        (
            "S(W) depends only weakly on W for W ≳ 3, not down to W ≈ 0.5 as the text says; "
            "Eq. (lvl) has the wrong argument (paper-notes item 1)",
            "notes/couette.md",
        ),
    ),
    "drum": ((_DRUM_OMEGA, "notes/drum.md"),),
    "drum-profile": ((_DRUM_OMEGA, "notes/drum.md"),),
    "drum-branch": ((_DRUM_OMEGA, "notes/bifurcation.md"),),
    "drum-hysteresis": ((_DRUM_OMEGA, "notes/deep-layer-and-drum.md"),),
    "deep-avalanche": (
        (
            "the wake slope settles at 0.582, not ½: behind the avalanche z0 grows "
            "uniformly at √2(δ − ½)",
            "notes/drum.md §5",
        ),
    ),
    "transition-line": (
        (
            "at finite α the runs lie above the α → 0 line by App. C's √α correction; "
            "they agree with the existence limit of the travelling uphill front "
            "(paper-notes item 14)",
            "notes/transition-line-fig8.md, notes/trust.md",
        ),
    ),
    "transition-line-fig8": (
        (
            "Eq. (int6) is not a lower bound of uphill avalanches at β = 3.15 for δ ≲ 0.64; "
            "the travelling-front existence limit lies below it (paper-notes item 14)",
            "notes/transition-line-fig8.md",
        ),
    ),
    "velocity-gap": (
        (
            "App. C's small-α expansion does not apply at α = 0.05, h0 = 5.5 "
            "(√α·h0² = 6.8); V0 comes from the travelling-wave BVP and the runs "
            "(paper-notes items 6, 12)",
            "notes/shallow-chute.md, notes/velocity-gap-small-alpha.md",
        ),
    ),
}


def paper_values_for(scene: str) -> list[PaperValue]:
    """The rows of :data:`PAPER_VALUES` of one scene."""
    return [pv for pv in PAPER_VALUES if pv.scene == scene]


def notes_for(scene: str) -> tuple[int, ...]:
    """The paper-notes items a scene relies on (the registry's default for ``notes=``)."""
    return SCENE_NOTES.get(scene, ())


def ours(pv: PaperValue, params: dict, result: dict) -> tuple[Any, Any]:
    """Our value and its error estimate for the row `pv` (None where not computed).

    The error comes from `pv.error_key`, else from the scene's own check of the same
    quantity (``result["checks"]``), else none."""
    if callable(pv.key):
        try:
            return pv.key(params, result)
        except (KeyError, IndexError, TypeError, ValueError):
            return None, None
    value = lookup(result, pv.key, _MISSING)
    error = None
    if pv.error_key:
        error = lookup(result, pv.error_key)
    else:
        for rec in result.get("checks") or []:
            if rec.get("quantity") == pv.key:
                error = rec.get("error")
                if value is _MISSING:
                    value = rec.get("value")
                break
    return (None if value is _MISSING else value), error
