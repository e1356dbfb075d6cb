"""Scenes of 2D avalanches on the shallow chute (Sec. III D, Figs. 4, 5, inset of Fig. stab).

avalanche-2d     2D triangular (preset triangular) or uphill (preset uphill) avalanche,
                 opening angle, front speeds, grey-coded h snapshots    Figs. 4, 5
opening-angle    ψ(δ) of triangular avalanches (β=0.25, α=0.015)        inset of Fig. stab

The measurement (track width, opening angle, the cut of the track by the domain, the
kind of avalanche) is in pde_granular.analysis.opening_angle / .avalanche_kind.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pde

from ..analysis import richardson_error
from ..analysis.avalanche_kind import avalanche_kind
from ..analysis.fronts import (
    RICHARDSON_SAFETY,
    before_exit,
    refined,
    scheme_order,
)
from ..analysis.opening_angle import opening_angle, track_saturation
from ..errors import ParameterError, check_positive
from ..parallel import parallel_map
from ..pdes.shallow_chute import ShallowChutePDE
from ..runner import run_info
from ..trackers import FrontTracker
from ..trackers.front import fit_speed
from .registry import Limit, scene
from .shallow_chute import (
    DEFAULT_SCHEME,
    UPWIND_ORDER,
    _check_scheme,
    _max_finite,
    _safe_dt,
    _simulate_retry,
    chute_pde,
)

PRESETS_2D = {
    # dt at the paper's grid (dx = 1/3); the uphill avalanche piles up h ≈ 26 at its front,
    # which needs half the step for the advective CFL condition
    "triangular": dict(
        alpha=0.15,
        beta=0.25,
        delta=1.2,
        h0=3.0,
        t_end=250.0,
        dt=0.025,
        snapshots=(50.0, 200.0, 250.0),
        # the paper's chute is 400 long, but the downhill front reaches x ≈ 440 at t = 250
        # (second order, quick grid): 560 (trigger still at x0 = 100) keeps the front and
        # the track off the outflow end
        Lx=560.0,
        x0=100.0,
    ),  # Fig. 4, point A of Fig. stab
    "uphill": dict(
        alpha=0.05,
        beta=0.25,
        delta=1.07,
        h0=5.5,
        t_end=180.0,
        dt=0.0125,
        snapshots=(40.0, 100.0, 180.0),
        Lx=400.0,
        x0=100.0,
    ),  # Fig. 5, point B of Fig. stab
}


# --- 2D avalanches -----------------------------------------------------------------------


def _run_2d(q, *, Nx, Ny, dt, t_end, snapshots=(), storage=None, info=None, quiet=True, threads=1):
    eq = chute_pde(
        alpha=q["alpha"],
        beta=q["beta"],
        delta0=q["delta"],
        alpha_bar=q.get("alpha_bar", 0.0),
        threads=threads,
        precision=q.get("precision", "double"),
        scheme=q.get("scheme"),
    )
    grid = ShallowChutePDE.make_grid(L=q["Lx"], N=Nx, Ly=q["Ly"], Ny=Ny)
    x0 = q.get("x0", q["Lx"] / 4)
    state = eq.initial_state(
        grid,
        h0=q["h0"],
        bump_amplitude=q["bump"],
        bump_width=q["bump_width"],
        bump_position=(x0, q["Ly"] / 2),
    )
    dt = _safe_dt(dt, min(grid.discretization), 2)
    interval = max(t_end / 100, dt)
    up = FrontTracker(q["level"], field=0, which="first", reduce="max", interrupts=interval)
    dn = FrontTracker(q["level"], field=0, which="last", reduce="max", interrupts=interval)
    trackers = [up, dn]
    snaps = None
    if snapshots:
        snaps = pde.trackers.DataTracker(lambda s: s.data.copy(), interrupts=list(snapshots))
        trackers.append(snaps)
    t0 = time.perf_counter()
    final, _, dt = _simulate_retry(
        eq, state, t_end, dt=dt, trackers=trackers, storage=storage, info=info, quiet=quiet
    )
    wall = time.perf_counter() - t0
    t = np.asarray(up.times)
    xu, xd = np.asarray(up.positions), np.asarray(dn.positions)
    Lx = q["Lx"]
    ok_u = np.isfinite(xu) & (xu > 10) & (t > 0.2 * t_end)
    ok_d = before_exit(t, xu, xd, Lx, 10.0) & (t > 0.2 * t_end)
    vu = fit_speed(t[ok_u], -xu[ok_u], 0.5)[0] if ok_u.sum() >= 8 else math.nan
    vd = fit_speed(t[ok_d], xd[ok_d], 0.5)[0] if ok_d.sum() >= 8 else math.nan
    x, y = grid.axes_coords
    # the track is the region the avalanche has left behind: from the trigger point to
    # the rear (uphill) edge of the active zone (where A > level)
    xr = xu[np.isfinite(xu)][-1] if np.isfinite(xu).any() else Lx
    psi, psi_err, why = opening_angle(final[1].data, x, y, q["h0"], x0 + 2 * q["bump_width"], xr)
    kind = avalanche_kind(q["h0"], q["delta"], final[0].data, vu, vd, q["level"])
    saturated = track_saturation(
        final[0].data, final[1].data, x, y, (t, xu, xd), h0=q["h0"], Lx=Lx, level=q["level"]
    )
    if kind in ("unstable-layer", "none"):  # no avalanche track: no angle
        psi = psi_err = math.nan
        why = f"no avalanche track ({kind})"
    elif saturated:
        psi = psi_err = math.nan
        why = saturated
    return dict(
        kind=kind,
        opening_angle_deg=psi,
        opening_angle_fit_error=psi_err,
        opening_angle_reason=why,
        saturated=saturated,
        uphill_front_speed=vu,
        downhill_front_speed=vd,
        wall=wall,
        dt=dt,
        snaps=snaps,
        grid=grid,
        final=final,
        track=(t, xu, xd),
    )


def _threads(p):
    """The scene's `threads` parameter: 'auto' (ShallowChutePDE's default) or an int."""
    t = p["threads"]
    return t if t == "auto" else int(t)


def _check_precision(p):
    from ..pdes.shallow_chute import PRECISIONS

    if p["precision"] not in PRECISIONS:
        raise ParameterError(
            f"precision must be one of {sorted(PRECISIONS)}, got {p['precision']!r}"
        )


def _resolve_preset(p):
    if p["preset"] not in PRESETS_2D:
        raise ParameterError(f"unknown preset {p['preset']!r}; allowed: {', '.join(PRESETS_2D)}")
    _check_precision(p)
    q = dict(PRESETS_2D[p["preset"]])
    for k in ("alpha", "beta", "delta", "h0", "t_end"):
        if p.get(k) is not None:
            q[k] = float(p[k])
    check_positive("alpha", q["alpha"])
    check_positive("beta", q["beta"], allow_zero=True)
    check_positive("h0", q["h0"])
    q.update(
        Lx=q["Lx"] if p["Lx"] is None else float(p["Lx"]),
        Ly=p["Ly"],
        bump=p["bump"],
        bump_width=p["bump_width"],
        level=p["level"],
        alpha_bar=p["alpha_bar"],
        precision=p["precision"],
        scheme=_check_scheme(p["scheme"]),
    )
    scale = q["t_end"] / PRESETS_2D[p["preset"]]["t_end"]
    q["snapshots"] = tuple(s * scale for s in q["snapshots"])
    return q


@scene(
    "avalanche-2d",
    "2D avalanche on a 560×200 (triangular, Fig. 4) or 400×200 chute (uphill, Fig. 5)",
    defaults=dict(
        preset="triangular",
        alpha=None,
        beta=None,
        delta=None,
        h0=None,
        t_end=None,
        alpha_bar=0.0,
        Lx=None,
        Ly=200.0,
        Nx=None,
        Ny=None,
        cells_per_l=3.0,
        dt=None,
        bump=1.0,
        bump_width=5.0,
        level=0.1,
        threads="auto",
        precision="double",
        scheme=DEFAULT_SCHEME,
    ),
    quick=dict(cells_per_l=0.75),
    limits=dict(
        alpha=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0),
        delta=Limit(-10.0, 10.0),
        h0=Limit(0.0, 100.0, low_inclusive=False),
        t_end=Limit(0.0, 1e6, low_inclusive=False),
        alpha_bar=Limit(0.0, 10.0),
        Lx=Limit(10.0, 1e5),
        Ly=Limit(1.0, 1e5),
        Nx=Limit(32, 1e5, integer=True, why="the error needs runs at Nx/2 and Nx/4"),
        Ny=Limit(8, 1e5, integer=True, why="the error needs runs at Ny/2 and Ny/4"),
        cells_per_l=Limit(
            0.05, 100.0, why="cells per unit length where Nx, Ny are not given (paper: 3)"
        ),
        dt=Limit(0.0, 10.0, low_inclusive=False),
        bump=Limit(0.0, 10.0, low_inclusive=False),
        bump_width=Limit(0.1, 1e3),
        level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        threads=Limit(1, 64, integer=True, allow=("auto",)),
    ),
    figure="Figs. 4, 5",
    caption="Fig. 4: grey-coded h of a triangular avalanche at t=50, 200, 250 (α=0.15, β=0.25, "
    "δ=1.2, h0=3, point A of Fig. stab). Fig. 5: uphill avalanche at t=40, 100, 180 "
    "(α=0.05, β=0.25, δ=1.07, h0=5.5, point B); a small secondary avalanche in (c).",
    paper="triangular: the avalanche propagates only downhill and leaves a triangular track "
    "of opening angle ψ where h < h0, with h > h0 at its front; uphill: the avalanche "
    "also propagates uphill, the whole zone is in motion, secondary avalanches.",
)
def avalanche_2d(p, ctx):
    q = _resolve_preset(p)
    # Nx, Ny: given, or the domain at cells_per_l (3: the paper's 1200×600 on 400×200)
    Nx = int(p["Nx"]) if p["Nx"] is not None else int(round(q["Lx"] * p["cells_per_l"]))
    Ny = int(p["Ny"]) if p["Ny"] is not None else int(round(q["Ly"] * p["cells_per_l"]))
    # dt: given, or the preset's paper-grid step scaled with dx (CFL-limited)
    dt = p["dt"] if p["dt"] is not None else q["dt"] * (q["Lx"] / Nx) / (400.0 / 1200)
    res = _run_2d(
        q,
        Nx=Nx,
        Ny=Ny,
        dt=dt,
        t_end=q["t_end"],
        snapshots=q["snapshots"],
        storage=ctx.out,
        info=run_info(ctx.scene_name, p),
        quiet=ctx.quiet,
        threads=_threads(p),
    )
    runs = [res]
    for f in (2, 4):  # the error: the same run at 1/2 and 1/4 of the resolution
        if Nx // f >= 8 and Ny // f >= 4:
            runs.insert(
                0,
                _run_2d(
                    q,
                    Nx=Nx // f,
                    Ny=Ny // f,
                    dt=f * res["dt"],
                    t_end=q["t_end"],
                    threads=_threads(p),
                ),
            )
    order = scheme_order(q["scheme"])
    if res["kind"] == "triangular":
        key = "opening_angle_deg"
        _, err = _angle_error(runs, order)
        of = (
            "opening_angle_deg (Richardson from 1/4, 1/2 and full resolution, measured "
            "order, ⊕ the fit's error)"
        )
    else:
        key = "uphill_front_speed"
        v = [r[key] for r in runs]
        # no estimate without a measured order (three finite speeds)
        err = (
            refined(v, order=order)["error"]
            if len(v) == 3 and all(map(math.isfinite, v))
            else math.nan
        )
        of = "uphill_front_speed (Richardson from 1/4, 1/2 and full resolution, measured order)"

    def draw(fig, axs):
        snaps = res["snaps"]
        lo = min(float(d[1].min()) for d in snaps.data)
        hi = max(float(d[1].max()) for d in snaps.data)
        axs = np.atleast_1d(axs)
        fig.set_layout_engine("constrained")  # room for the shared colorbar
        for ax, t, d in zip(axs, snaps.times, snaps.data):  # one grey scale
            im = ax.imshow(
                d[1].T,
                origin="lower",
                cmap="gray",
                extent=[0, q["Lx"], 0, q["Ly"]],
                vmin=lo,
                vmax=hi,
            )
            ax.set_title(f"h at t = {t:.0f} τ", fontsize=9)
            ax.set_ylabel("y / l")
            ax.grid(False)
            # the paper's chute is Lx = 400 long with a free outflow at x = Lx: say when
            # the downhill front has reached it (the track behind it is not cut)
            if float(d[1][-1].max()) > 1.02 * q["h0"]:
                ax.annotate(
                    f"front at the outflow end x = {q['Lx']:g}",
                    xy=(q["Lx"], 0.5 * q["Ly"]),
                    xytext=(0.98 * q["Lx"], 0.92 * q["Ly"]),
                    ha="right",
                    va="top",
                    fontsize=7,
                    color="w",
                )
        axs[-1].set_xlabel("x / l (downhill)")
        fig.colorbar(im, ax=list(axs), label="h / l", shrink=0.8)
        fig.suptitle(
            f"{res['kind']} avalanche: α={q['alpha']:g}, β={q['beta']:g}, "
            f"δ={q['delta']:g}, h0={q['h0']:g}",
            fontsize=10,
        )

    if res["snaps"] is not None and res["snaps"].data:
        n = len(res["snaps"].data)
        ctx.save_figure(f"avalanche_2d_{p['preset']}.png", draw, nrows=n, figsize=(6, 3 * n))
    return {
        "kind": res["kind"],
        "opening_angle_deg": res["opening_angle_deg"],
        "opening_angle_reason": res["opening_angle_reason"],
        "uphill_front_speed": res["uphill_front_speed"],
        "downhill_front_speed": res["downhill_front_speed"],
        "error_estimate": err,
        "error_estimate_of": of,
        "wall_time_s": res["wall"],
        "dt": res["dt"],
    }


#: the smallest order of convergence of ψ measured (first-order scheme): 0.87 at δ=1.2 and
#: 1.11 at δ=1.15 (α=0.015, 150×75, 300×150, 600×300; notes/shallow-chute.md); used when
#: only two resolutions give an angle
ANGLE_ORDER_MIN = 0.87


def _angle_error(runs, order=UPWIND_ORDER):
    """(ψ at the finest of `runs` (coarse to fine, spacing halved each), its error): the
    Richardson estimate with the measured order (analysis.fronts.refined, three angles,
    capped at the scheme's `order`) or with ANGLE_ORDER_MIN (two), plus the finest fit's
    own error; NaN if fewer than two."""
    psi = [r["opening_angle_deg"] for r in runs]
    fit = [r["opening_angle_fit_error"] for r in runs]
    ok = [i for i, v in enumerate(psi) if math.isfinite(v)]
    if not math.isfinite(psi[-1]):
        return math.nan, math.nan
    if len(ok) == 3:
        return psi[-1], refined(psi, fit, order=order)["error"]
    if len(runs) >= 2 and math.isfinite(psi[-2]):
        return psi[-1], (
            richardson_error(psi[-2], psi[-1], ANGLE_ORDER_MIN, safety=RICHARDSON_SAFETY) + fit[-1]
        )
    return psi[-1], math.nan


def _opening_angle_point(point):
    """ψ at one δ with its error from the runs at 1/2 and 1/4 of the resolution (module
    level, for Dask). A track cut by the domain (`track_saturation`) is run once more on
    a domain twice as wide (side) or 1.5× as long (end); if it is still cut, ψ is NaN with
    the reason. Returns dict(psi, error, kind, reason, Lx, Ly)."""
    q, Nx, Ny, dt, t_end = point
    q = dict(q)
    r = _run_2d(q, Nx=Nx, Ny=Ny, dt=dt, t_end=t_end)
    note = ""
    if r["kind"] == "triangular" and r["saturated"]:
        note = f"domain enlarged: {r['saturated']}"
        if "periodic width" in r["saturated"]:
            q["Ly"], Ny = 2 * q["Ly"], 2 * Ny
        if "outflow end" in r["saturated"]:  # a longer chute (same dx)
            q["Lx"], Nx = 1.5 * q["Lx"], int(round(1.5 * Nx))
        r = _run_2d(q, Nx=Nx, Ny=Ny, dt=dt, t_end=t_end)
    runs = [r]
    if math.isfinite(r["opening_angle_deg"]):
        for f in (2, 4):
            if Nx // f >= 8 and Ny // f >= 4:
                runs.insert(0, _run_2d(q, Nx=Nx // f, Ny=Ny // f, dt=f * r["dt"], t_end=t_end))
    psi, err = _angle_error(runs, scheme_order(q.get("scheme")))
    reason = "; ".join(s for s in (note, r["opening_angle_reason"]) if s)
    return dict(psi=psi, error=err, kind=r["kind"], reason=reason, Lx=q["Lx"], Ly=q["Ly"])


@scene(
    "opening-angle",
    "opening angle ψ of triangular avalanches vs δ (β=0.25, α=0.015)",
    defaults=dict(
        deltas=[1.13, 1.15, 1.17, 1.2, 1.22],
        alpha=0.015,
        beta=0.25,
        h0=3.0,
        t_end=250.0,
        Lx=400.0,
        Ly=200.0,
        Nx=1200,
        Ny=600,
        dt=0.025,
        bump=1.0,
        bump_width=5.0,
        level=0.1,
        alpha_bar=0.0,
        workers=0,
        scheduler="",
        precision="double",
        scheme=DEFAULT_SCHEME,
    ),
    quick=dict(deltas=[1.15, 1.2], Nx=200, Ny=100, dt=0.15, t_end=250.0),
    limits=dict(
        deltas=Limit(-10.0, 10.0),
        alpha=Limit(0.0, 10.0, low_inclusive=False),
        beta=Limit(0.0, 100.0),
        h0=Limit(0.0, 100.0, low_inclusive=False),
        t_end=Limit(0.0, 1e6, low_inclusive=False),
        Lx=Limit(10.0, 1e5),
        Ly=Limit(1.0, 1e5),
        Nx=Limit(32, 1e5, integer=True, why="the error needs runs at Nx/2 and Nx/4"),
        Ny=Limit(8, 1e5, integer=True, why="the error needs runs at Ny/2 and Ny/4"),
        dt=Limit(0.0, 10.0, low_inclusive=False),
        bump=Limit(0.0, 10.0, low_inclusive=False),
        bump_width=Limit(0.1, 1e3),
        level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
        alpha_bar=Limit(0.0, 10.0),
        workers=Limit(0, 64, integer=True),
    ),
    figure="inset of Fig. stab",
    caption="Inset: ψ (in degrees) vs δ for β=0.25 and α=0.015.",
    paper="ψ(δ) of the triangular track (the inset's numbers are not given in the text)",
)
def opening_angle_scene(p, ctx):
    _check_precision(p)
    scheme = _check_scheme(p["scheme"])
    points = []
    for d in p["deltas"]:
        q = dict(
            alpha=p["alpha"],
            beta=p["beta"],
            delta=float(d),
            h0=p["h0"],
            Lx=p["Lx"],
            Ly=p["Ly"],
            bump=p["bump"],
            bump_width=p["bump_width"],
            level=p["level"],
            alpha_bar=p["alpha_bar"],
            precision=p["precision"],
            scheme=scheme,
        )
        points.append((q, int(p["Nx"]), int(p["Ny"]), p["dt"], p["t_end"]))
    res = parallel_map(_opening_angle_point, points, workers=p["workers"], scheduler=p["scheduler"])
    out_d = [float(d) for d in p["deltas"]]
    out_psi = [r["psi"] for r in res]
    errs = [r["error"] for r in res]

    def draw(fig, ax):
        ax.errorbar(out_d, out_psi, yerr=errs, fmt="o-", capsize=3)
        ax.set_xlabel("δ")
        ax.set_ylabel("opening angle ψ (degrees)")
        ax.set_title(f"β={p['beta']:g}, α={p['alpha']:g}, h0={p['h0']:g}")

    ctx.save_figure("opening_angle.png", draw, figsize=(4.5, 3.5))
    return {
        "delta": out_d,
        "opening_angle_deg": out_psi,
        "opening_angle_error": errs,
        "kind": [r["kind"] for r in res],
        "opening_angle_reason": [r["reason"] for r in res],
        "domain": [[r["Lx"], r["Ly"]] for r in res],
        "error_estimate": _max_finite(errs),
        "error_estimate_of": "opening_angle_deg (the largest of opening_angle_error: "
        "Richardson from 1/4, 1/2 and full resolution with the "
        "measured order ⊕ the fit's error; NaN where the track was "
        "cut by the domain, see opening_angle_reason)",
    }
