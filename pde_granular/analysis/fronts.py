"""Fronts of the shallow chute: where the rear edge of an avalanche is, how fast it climbs,
whether it is a travelling uphill front or the ghost of the fold, and the threshold
between the two (Sec. III C–D, Figs. 7, 9).

    rear_edge_position  the uphill (first) crossing A = level, sub-cell (cubic)
    before_exit         the samples before the downhill front leaves the chute
    window_speeds       least-squares speeds over two consecutive windows
    FrontFate           the decision of a long run: converged / collapsed / ghost
    fold_threshold      bisection of the threshold between not-uphill and uphill runs
    ghost_vertex        the fold speed from the slowest deceleration of a ghost
    fold_speed          V0 extrapolated from the two ghosts nearest the fold
    refined             Richardson error (analysis.richardson.richardson_error) of values
                        at 4h, 2h, h, with the order measured from them (lowered to what
                        their own uncertainties allow, capped at the scheme's order)
    fold_richardson     threshold and fold speed from the bisections at 2·dx, dx, dx/2

Near the threshold δ_thr the uphill front passes the fold of its branch (a saddle-node):
just below it a front climbs for a long time at nearly the fold speed V0 and only then
collapses (the fold's "ghost": the passage takes π/√(ab|δ − δ_thr|)); just above it the
front relaxes to the stable speed V+ > V0 at the rate 2√(ab(δ − δ_thr)). A run of fixed
length therefore counts ghosts as uphill; :class:`FrontFate` decides a run by the
deceleration of its rear edge instead.
"""

from __future__ import annotations

import math

import numpy as np

from .extrema import parabola_vertex
from .richardson import richardson_error

__all__ = [
    "FOLD_WINDOW",
    "FOLD_SAMPLE",
    "RICHARDSON_SAFETY",
    "rear_edge_position",
    "before_exit",
    "window_speeds",
    "FrontFate",
    "fold_threshold",
    "bisect_threshold",
    "ghost_vertex",
    "fold_speed",
    "refined",
    "fold_richardson",
    "scheme_order",
]

FOLD_WINDOW = 100.0  # W: the speed is compared over consecutive windows of this length
FOLD_SAMPLE = 2.0  # sampling interval of the rear edge

#: safety factor of the Richardson estimates (the grid-convergence index for three grids):
#: the measured orders rise towards 1 from below (the uphill threshold of velocity-gap:
#: 0.94, 0.98, 0.99, 1.0 from dx = 2 … 0.125), so the differences beyond the finest run
#: shrink a little less than the measured order says
RICHARDSON_SAFETY = 1.25

#: formal order in dx of the chute's schemes (ShallowChutePDE(scheme=...)): the cap of a
#: measured order (a larger one is a pre-asymptotic accident and would shrink the bound)
_SCHEME_ORDERS = {"first-order": 1.0, "second-order": 2.0}


def scheme_order(scheme: str | None) -> float:
    """Formal order in dx of a ShallowChutePDE scheme (None: the model's default scheme;
    1 for an unknown name, the conservative cap)."""
    if scheme is None:
        from ..pdes.shallow_chute import DEFAULT_SCHEME

        scheme = DEFAULT_SCHEME
    return _SCHEME_ORDERS.get(scheme, 1.0)


def rear_edge_position(A, x, level: float) -> float:
    """Uphill (first) crossing of A = level, from the cubic through the 4 cells around
    it (a linear interpolation locks the edge to the grid: its speed over a window of
    100 then wobbles by ~1e-3 at dx = 1); NaN if A nowhere exceeds `level`. Exact for a
    cubic profile."""
    A = np.asarray(A)
    above = np.nonzero(A > level)[0]
    if above.size == 0:
        return math.nan
    i = int(above[0])
    if i == 0:
        return float(x[0])
    xl = float(x[i - 1] + (level - A[i - 1]) / (A[i] - A[i - 1]) * (x[i] - x[i - 1]))
    if i < 2 or i + 1 >= A.size:
        return xl
    dx = x[1] - x[0]
    s = (xl - x[i - 1]) / dx  # in [0, 1]: Newton on the cubic through cells i−2 … i+1
    a0, a1, a2, a3 = A[i - 2], A[i - 1], A[i], A[i + 1]
    for _ in range(4):
        # Lagrange cubic in u = s + 1 at nodes 0, 1, 2, 3
        u = s + 1.0
        f = (
            -a0 * (u - 1) * (u - 2) * (u - 3) / 6
            + a1 * u * (u - 2) * (u - 3) / 2
            - a2 * u * (u - 1) * (u - 3) / 2
            + a3 * u * (u - 1) * (u - 2) / 6
        ) - level
        fp = (
            -a0 * ((u - 2) * (u - 3) + (u - 1) * (u - 3) + (u - 1) * (u - 2)) / 6
            + a1 * ((u - 2) * (u - 3) + u * (u - 3) + u * (u - 2)) / 2
            - a2 * ((u - 1) * (u - 3) + u * (u - 3) + u * (u - 1)) / 2
            + a3 * ((u - 1) * (u - 2) + u * (u - 2) + u * (u - 1)) / 6
        )
        if fp <= 0:
            return xl
        s = min(max(s - f / fp, 0.0), 1.0)
    return float(x[i - 1] + s * dx)


def before_exit(t, xu, xd, L: float, margin: float) -> np.ndarray:
    """Mask of the samples before the downhill front leaves the chute [0, L]: the first
    sample with xd >= L − margin, or where xd jumps back from near the end (the last
    crossing of the profile then is the rear edge), ends the valid track; samples where
    either front is NaN are not valid."""
    xu, xd = np.asarray(xu, float), np.asarray(xd, float)
    ok = np.isfinite(xu) & np.isfinite(xd)
    stop = len(t)
    for i in range(len(t)):
        if not np.isfinite(xd[i]):
            continue
        if xd[i] >= L - margin or (
            i > 0
            and np.isfinite(xd[i - 1])
            and xd[i] < xd[i - 1] - 2.0
            and xd[i - 1] > L - 4 * margin
        ):
            stop = i
            break
    ok[stop:] = False
    return ok


def window_speeds(T, X, k: int, w: int) -> tuple[float, float]:
    """Least-squares uphill speeds (−dX/dt) over the windows of w samples before sample
    k and before that (a fit averages the rest of the grid-locking wobble)."""
    T, X = np.asarray(T[k - 2 * w : k + 1]), np.asarray(X[k - 2 * w : k + 1])
    v1 = -np.polyfit(T[: w + 1], X[: w + 1], 1)[0]
    v2 = -np.polyfit(T[w:], X[w:], 1)[0]
    return float(v1), float(v2)


class FrontFate:
    """The fate of the rear edge of an avalanche in a long run, decided on the fly.

    Feed it the samples (t, x of the rear edge, max A) with :meth:`add`; it returns the
    outcome once the front is decided, else None. Every half window (after 3 windows of
    start-up) the least-squares speeds v1, v2 of the rear edge over the last two windows
    W (:func:`window_speeds`) give its acceleration (v2 − v1)/W. Outcomes:

    * ``converged`` (uphill): |acceleration| ≤ accel_tol and not growing, twice in a row;
    * ``collapsed`` (not uphill): the rear edge retreats by `retreat` or A dies out
      (max A < level/4, or no crossing);
    * ``ghost`` (not uphill): the front decelerates without a break since the start-up
      and its deceleration, after passing a minimum m, has grown to more than 2m and
      m + accel_tol, twice in a row — past the fold's ghost, where a front only slows
      down to its collapse (near the fold the front obeys the saddle-node
      V' = c − b(V − V0)²: above the fold |V'| falls monotonically to 0, below it has its
      minimum |c| > 0 at V = V0);
    * ``t_max`` when the run ends undecided (the default of :meth:`result`).

    Args:
        x0: the rear edge at t = 0
        samples_per_window: w, the number of samples in a window W
        accel_tol: the convergence tolerance of the acceleration
        level: the level of A that defines the edge
        window: W (default FOLD_WINDOW)
        retreat: distance downhill from its most uphill position that counts as collapse
    """

    def __init__(
        self,
        x0: float,
        *,
        samples_per_window: int,
        accel_tol: float,
        level: float,
        window: float = FOLD_WINDOW,
        retreat: float = 20.0,
    ):
        self.T = [0.0]
        self.X = [float(x0)]
        self.w = int(samples_per_window)
        self.accel_tol = float(accel_tol)
        self.level = float(level)
        self.window = float(window)
        self.retreat = float(retreat)
        self.history: list[tuple[float, float, float]] = []  # (t at the join, speed, acc)
        self.outcome = "t_max"
        self._conv = self._grow = 0
        self._monotone, self._m_min = True, math.inf

    def add(self, t: float, x: float, a_max: float) -> str | None:
        """One sample: time, rear-edge position (absolute), max A. Returns the outcome if
        the front is decided by it, else None."""
        self.T.append(float(t))
        self.X.append(float(x))
        if not np.isfinite(x) or float(a_max) < 0.25 * self.level:
            self.outcome = "collapsed"
            return self.outcome
        if self.X[-1] > np.nanmin(self.X) + self.retreat:  # the rear edge retreats downhill
            self.outcome = "collapsed"
            return self.outcome
        k, w = len(self.T) - 1, self.w
        if k >= 3 * w and k % (w // 2) == 0:
            v1, v2 = window_speeds(self.T, self.X, k, w)
            acc = (v2 - v1) / self.window
            hist = self.history
            prev = abs(hist[-1][2]) if hist else math.inf
            hist.append((t - self.window, 0.5 * (v1 + v2), acc))  # at the windows' join
            ok = abs(acc) <= self.accel_tol and abs(acc) <= prev and v2 > 0
            self._conv = self._conv + 1 if ok else 0
            if self._conv >= 2:
                self.outcome = "converged"
                return self.outcome
            self._monotone = self._monotone and acc < 0
            self._m_min = min(self._m_min, abs(acc))
            m = self._m_min
            grows = self._monotone and abs(acc) > 2 * m and abs(acc) > m + self.accel_tol
            self._grow = self._grow + 1 if grows else 0
            if self._grow >= 2:
                self.outcome = "ghost"
                return self.outcome
        return None

    def result(self) -> dict:
        """kind ('uphill' | 'not-uphill' | 'undetermined'), outcome, speed (the mean of
        v1, v2 at the end or, if collapsed, before the collapse began), acceleration,
        vertex_speed / vertex_acceleration (where the deceleration was smallest: for a
        front just below the threshold the fold speed V0 and the vertex rate c), history."""
        T, X, hist = np.asarray(self.T), np.asarray(self.X), self.history
        speed = acc = math.nan
        if self.outcome == "collapsed":  # the last check before the collapse began
            k_top = int(np.argmin(np.where(np.isfinite(X), X, np.inf)))
            before = [hh for hh in hist if hh[0] <= T[k_top]]
            if before:
                speed, acc = before[-1][1], before[-1][2]
        elif hist:
            speed, acc = hist[-1][1], hist[-1][2]
        vertex = vertex_acc = math.nan
        if hist:
            j = int(np.argmin([abs(hh[2]) for hh in hist]))
            vertex, vertex_acc = float(hist[j][1]), float(hist[j][2])
        kind = {"converged": "uphill", "collapsed": "not-uphill", "ghost": "not-uphill"}.get(
            self.outcome, "undetermined"
        )
        return dict(
            kind=kind,
            outcome=self.outcome,
            speed=speed,
            acceleration=acc,
            vertex_speed=vertex,
            vertex_acceleration=vertex_acc,
            history=hist,
        )


_RUN_KEYS = ("delta", "kind", "outcome", "speed", "t_stop")


def fold_threshold(run, lo: float, hi: float, tol: float, max_expand: int = 6) -> dict:
    """Bisection of the threshold between `lo` (not uphill) and `hi` (uphill) with
    ``run(delta) -> dict`` (kind 'uphill' | 'not-uphill' | 'undetermined', plus delta,
    outcome, speed, t_stop, history, vertex_speed, vertex_acceleration), each end first
    checked by a run and moved outwards (by the bracket width, doubling) until it is on
    its side. Stops at hi − lo ≤ 2·tol or at an undetermined run (its δ is then within
    the run's reach of the threshold, inside the bracket). Returns dict(delta_threshold,
    half_width, lo, hi, V0 (:func:`fold_speed` of the runs), V0_spread, V_plus (the speed
    at hi), n_runs, note, runs)."""
    runs = {}

    def kind(d):
        if d not in runs:
            runs[d] = run(d)
        return runs[d]["kind"]

    width = max(hi - lo, 4 * tol)
    for _ in range(max_expand):
        k = kind(lo)
        if k == "not-uphill":
            break
        hi = lo if k == "uphill" else hi
        lo -= width
        width *= 2
    else:
        return _fold_fail(runs, f"no run below the threshold found down to δ={lo:.6g}")
    width = max(hi - lo, 4 * tol)
    for _ in range(max_expand):
        k = kind(hi)
        if k == "uphill":
            break
        lo = hi if k == "not-uphill" else lo
        hi += width
        width *= 2
    else:
        return _fold_fail(runs, f"no converged uphill front found up to δ={hi:.6g}")
    reason = ""
    while hi - lo > 2 * tol:
        mid = 0.5 * (lo + hi)
        k = kind(mid)
        if k == "uphill":
            hi = mid
        elif k == "not-uphill":
            lo = mid
        else:  # mid is within the runs' reach of the threshold: decide mid ± 2·tol
            s = 2 * tol
            kl, kh = kind(mid - s), kind(mid + s)
            if kl == "uphill":
                hi = mid - s
                continue
            if kh == "not-uphill":
                lo = mid + s
                continue
            lo = mid - s if kl == "not-uphill" else lo
            hi = mid + s if kh == "uphill" else hi
            reason = (
                f"the run at δ={mid:.7g} was not decided by t_max (it lies within the "
                f"runs' reach of the threshold): bracket [{lo:.7g}, {hi:.7g}]"
            )
            break
    V0, spread = fold_speed(runs.values())
    keys = _RUN_KEYS + ("vertex_speed", "vertex_acceleration")
    return {
        "delta_threshold": 0.5 * (lo + hi),
        "half_width": 0.5 * (hi - lo),
        "lo": lo,
        "hi": hi,
        "V0": V0,
        "V0_spread": spread,
        "V_plus": runs[hi]["speed"],
        "n_runs": len(runs),
        "note": reason,
        "runs": [{k: r[k] for k in keys} for r in sorted(runs.values(), key=lambda r: r["delta"])],
    }


def bisect_threshold(is_above, lo: float, hi: float, *, tol: float, step: float) -> dict:
    """The threshold of a yes/no property of runs, ``is_above(x) -> bool`` (e.g. "an
    uphill front propagates at δ = x"), false at `lo`: `hi` is moved up by `step` until
    it is true there, then [lo, hi] is bisected to hi − lo ≤ `tol`. Raises ValueError if
    the property holds at `lo` (the bracket is wrong). Returns dict(lo, hi, threshold
    (the midpoint), half_width, n_runs)."""
    if not (tol > 0 and step > 0):
        raise ValueError("tol and step must be > 0")
    n = 0
    while not is_above(hi):
        lo, hi, n = hi, hi + step, n + 1
    n += 1
    if is_above(lo):
        raise ValueError(f"the property holds at the lower end {lo!r}: the bracket is wrong")
    n += 1
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        n += 1
        if is_above(mid):
            hi = mid
        else:
            lo = mid
    return {
        "lo": lo,
        "hi": hi,
        "threshold": 0.5 * (lo + hi),
        "half_width": 0.5 * (hi - lo),
        "n_runs": n,
    }


def _fold_fail(runs, why):
    nan = math.nan
    return {
        "delta_threshold": nan,
        "half_width": nan,
        "lo": nan,
        "hi": nan,
        "V0": nan,
        "V0_spread": nan,
        "V_plus": nan,
        "n_runs": len(runs),
        "note": why,
        "runs": [
            {k: r[k] for k in _RUN_KEYS} for r in sorted(runs.values(), key=lambda r: r["delta"])
        ],
    }


def ghost_vertex(r: dict) -> float:
    """The speed where the deceleration of a not-uphill run was smallest (the fold's
    ghost): the vertex (:func:`~pde_granular.analysis.extrema.parabola_vertex`) of the
    parabola through the checks of its history with |acceleration| ≤ 1.5× the smallest
    one (≥ 5 of them, a maximum of the acceleration inside their speeds), or that check's
    speed. NaN for an uphill run or a history shorter than 3 decelerating checks."""
    hist = [h for h in r.get("history", []) if h[2] < 0]
    if r.get("kind") != "not-uphill" or len(hist) < 3:
        return math.nan
    V = np.array([h[1] for h in hist])
    D = np.array([h[2] for h in hist])
    j = int(np.argmax(D))
    sel = np.abs(D) <= 1.5 * abs(D[j])
    if sel.sum() >= 5:
        v, _, curv = parabola_vertex(V[sel], D[sel])
        if math.isfinite(v) and curv < 0:
            return v
    return float(V[j])


def fold_speed(runs) -> tuple[float, float]:
    """The fold speed V0 from the ghosts of the runs below the threshold: the vertex of
    the run nearest the fold (the smallest vertex deceleration c). A vertex moves with the
    distance to the fold, δ_thr − δ ∝ c (higher orders of the saddle-node), so V0 is
    extrapolated linearly in c to c = 0 from the two nearest ghosts, and the change from
    the nearest ghost's vertex is its spread. (V0, spread), NaN if fewer than two
    ghosts."""
    ghosts = []
    for r in runs:
        v = ghost_vertex(r)
        c = abs(r.get("vertex_acceleration", math.nan))
        if math.isfinite(v) and math.isfinite(c) and r.get("outcome") == "ghost":
            ghosts.append((c, v))
    ghosts.sort()
    if len(ghosts) < 2:
        return (ghosts[0][1], math.nan) if ghosts else (math.nan, math.nan)
    (c1, v1), (c2, v2) = ghosts[:2]
    if c2 <= c1:
        return v1, abs(v2 - v1)
    v0 = v1 - (v2 - v1) * c1 / (c2 - c1)
    return float(v0), float(abs(v0 - v1))


def refined(values, errors=(0.0, 0.0, 0.0), *, order: float = 1.0) -> dict:
    """Error of the finest of three values at spacings 4h, 2h, h (coarse to fine) with the
    order of convergence measured from them, made robust to the values' own
    uncertainties `errors` (bisection half-widths, spreads, fit errors; coarse to fine).

    The measured order p = log2(|d1|/|d2|) (d1 = x(2h) − x(4h), d2 = x(h) − x(2h)) is
    lowered to the smallest order the values allow within their uncertainties,
    log2((|d1| − e1 − e2)/(|d2| + e2 + e3)), and kept in [0.25, `order`] (`order`: the
    scheme's formal order, :func:`scheme_order`; a measured order above it is a
    pre-asymptotic accident and would shrink the estimate). The error is then the ONE
    Richardson estimate of the finest value, analysis.richardson.richardson_error(x(2h),
    x(h), p) = |d2|/(2^p − 1), times RICHARDSON_SAFETY, plus its own uncertainty e3.

    Returns dict(value, error, order (measured, unlowered), order_used, extrapolated
    (with the measured order))."""
    x = [float(v) for v in values]
    e = [float(v) if math.isfinite(v) else 0.0 for v in errors]
    d1, d2 = abs(x[1] - x[0]), abs(x[2] - x[1])
    nan = math.nan
    if not (math.isfinite(d1) and math.isfinite(d2)):
        return {"value": x[2], "error": nan, "order": nan, "order_used": nan, "extrapolated": nan}
    lo1, hi2 = max(d1 - e[0] - e[1], 0.0), d2 + e[1] + e[2]
    p_low = math.log2(lo1 / hi2) if lo1 > 0 and hi2 > 0 else 0.0
    p_meas = math.log2(d1 / d2) if d1 > 0 and d2 > 0 else nan
    p = min(max(p_low, 0.25), float(order))  # below 0.25 the estimate is meaningless anyway
    ext = x[2] + (x[2] - x[1]) / (2**p_meas - 1) if math.isfinite(p_meas) and p_meas > 0 else nan
    err = richardson_error(x[1], x[2], p, of="fine", safety=RICHARDSON_SAFETY) + e[2]
    return {"value": x[2], "error": err, "order": p_meas, "order_used": p, "extrapolated": ext}


def fold_richardson(levels, accel_tol: float, *, order: float = 1.0) -> dict:
    """Simulated threshold and fold speed from the bisections (:func:`fold_threshold`) at
    2·dx, dx, dx/2: :func:`refined` of the three levels (errors: bracket half-widths,
    ghost spreads); for δ also the classification reach accel_tol / a (a ≥ 0.2: the
    smallest vertex rate per unit δ measured, notes/shallow-chute.md); V0 with at most
    the order used for the threshold it is read at. Fewer than three decided levels give
    only the reason."""
    ok = [lv for lv in levels if math.isfinite(lv["delta_threshold"])]
    if len(ok) < 3:
        why = next((lv["note"] for lv in levels if lv["note"]), "")
        return {"reason": f"the threshold was found at {len(ok)} of 3 resolutions: {why}"}
    d = refined([lv["delta_threshold"] for lv in ok], [lv["half_width"] for lv in ok], order=order)
    # V0 is read at the threshold these bisections found: its error cannot converge
    # faster than that threshold's (the speeds alone can look higher order while the
    # threshold they sit at converges at first order — measured with the second-order
    # scheme: V0 orders 2.3 against 0.93 for δ_thr, and V0's true error 4.1e-4 against
    # 1.7e-4 estimated at order 2)
    v_order = min(order, d["order_used"]) if math.isfinite(d["order_used"]) else order
    v = refined([lv["V0"] for lv in ok], [lv["V0_spread"] for lv in ok], order=v_order)
    return {
        "delta_threshold": d["value"],
        "delta_threshold_error": d["error"] + accel_tol / 0.2,
        "order": d["order"],
        "order_used": d["order_used"],
        "delta_threshold_extrapolated": d["extrapolated"],
        "V0": v["value"],
        "V0_error": v["error"],
        "V0_order": v["order"],
    }
