"""Scenes of the full order-parameter chute with a free surface (Sec. III without the
single-mode reduction): :class:`~pde_granular.pdes.free_surface_chute.FreeSurfaceChutePDE`.

    free-surface-flow             a uniform layer relaxed to the stationary flow: J/μ, ρ(0)
                                  against theory.stationary_profiles, Richardson in nz
    free-surface-avalanche-1d     (x, z) avalanche from a localized perturbation, downhill
                                  or uphill, front speeds, beside the A–h run (α = α(μ))
    free-surface-avalanche-3d     (x, y, z) triangular and uphill avalanches (Figs. 4/5
                                  setting, scaled): ψ and uphill speed beside the A–h runs
    free-surface-transition-line  Fig. stab's dot-dashed line (μ = 0.4, β = 0.25): the
                                  triangular/uphill boundary h(δ) of the full model beside
                                  the A–h line (α = 0.05), the α → 0 line, h_s and h_c
    work-precision-free-surface   J/μ error against theory vs wall time, per nz
"""

from __future__ import annotations

import functools
import math
import time

import numpy as np

from ..analysis import attach_checks, check, richardson_three_level
from ..closures import alpha_from_mu
from ..errors import ParameterError
from ..pdes.free_surface_chute import DEFAULT_SCHEME as DEFAULT_FS_SCHEME
from ..pdes.free_surface_chute import SCHEMES as FS_SCHEMES
from ..pdes.free_surface_chute import FreeSurfaceChutePDE
from ..pdes.shallow_chute import ShallowChutePDE
from ..theory.chute import transition_thickness as _transition_thickness
from ..theory.stationary import existence_thickness, stationary_profiles
from .registry import CoveragePoint, Limit, scene

# ---------------------------------------------------------------------------------------
# free-surface-flow


def _relax(p, nz):
    """Relax a uniform layer (one periodic column) on nz cells across the depth until J
    and ρ(0) change by ≤ tol (relative) over a chunk t_chunk, or t_end. Returns dict."""
    delta, h = p["delta"], p["h"]
    eq = FreeSurfaceChutePDE(delta0=delta, beta=p["beta"], mu=p["mu"], h_min=h / 2, h_max=2 * h)
    grid = eq.make_grid(L=1.0, nx=1, nz=nz, periodic=True)
    start = p["start"]
    if start == "auto":
        start = "solid" if delta > 1 and h > math.pi / (2 * math.sqrt(delta - 1)) else "fluid"
    state = eq.initial_state(grid, start, h0=h, amplitude=p["amplitude"])
    m0 = eq.mass(state)
    hist, t, dt = [], 0.0, 0.0
    while t < p["t_end"] - 1e-9:
        tc = min(p["t_chunk"], p["t_end"] - t)
        state, _, dtc = eq.run_fused(state, tc, chunks=1)
        dt = max(dt, dtc)
        t += tc
        hist.append((eq.flux(state)[0] / eq.mu, float(eq.surface_value(state)[0])))
        if len(hist) >= 3:
            dj = abs(hist[-1][0] - hist[-2][0])
            dr = abs(hist[-1][1] - hist[-2][1])
            if dj <= p["tol"] * abs(hist[-1][0]) and dr <= p["tol"] * max(hist[-1][1], 1e-300):
                break
    J, r0 = hist[-1]

    def tail(k):  # bound on the remaining change (geometric decay of the chunk changes)
        if len(hist) < 3:
            return math.inf
        c1 = abs(hist[-2][k] - hist[-3][k])
        c2 = abs(hist[-1][k] - hist[-2][k])
        if c2 == 0.0:
            return 0.0
        r = c2 / c1 if c1 > 0 else 1.0
        return c2 * r / (1.0 - r) if r < 0.9 else 10.0 * c2

    return dict(
        flux_over_mu=J,
        rho_surface=r0,
        relax_error_flux=tail(0),
        relax_error_rho=tail(1),
        t_run=t,
        start=start,
        dt=dt,
        mass_drift=abs(eq.mass(state) - m0) / m0,
        state=state,
    )


_FLOW_LIMITS = dict(
    delta=Limit(0.5, 3.0, low_inclusive=False, why="stationary flows exist for δ > ½"),
    h=Limit(0.0, 40.0, low_inclusive=False),
    mu=Limit(0.0, 10.0, low_inclusive=False),
    beta=Limit(0.0, 100.0),
    nz=Limit(4, 256, integer=True, why="the runs use nz, 2nz, 4nz cells across the depth"),
    t_chunk=Limit(1.0, 1e4),
    t_end=Limit(10.0, 1e5),
    tol=Limit(1e-14, 1e-4),
    amplitude=Limit(0.0, 1.0, low_inclusive=False),
)


@scene(
    "free-surface-flow",
    "uniform free-surface OP layer relaxed to the stationary flow: J/μ, ρ(0) vs theory",
    defaults=dict(
        delta=0.8,
        h=6.0,
        mu=0.4,
        beta=0.25,
        nz=32,
        t_chunk=50.0,
        t_end=5000.0,
        tol=1e-12,
        start="auto",
        amplitude=0.05,
    ),
    quick=dict(nz=16),
    limits=_FLOW_LIMITS,
    coverage=[
        CoveragePoint(dict(), label="delta=0.8,h=6 (fluid start)"),
        CoveragePoint(dict(delta=0.6, h=8.0), label="delta=0.6,h=8 near h_s=6.14"),
        CoveragePoint(dict(delta=1.05, h=3.5), label="delta=1.05,h=3.5 bistable (h_s<h<h_c)"),
        CoveragePoint(dict(delta=1.3, h=4.0), label="delta=1.3,h=4 solid start (h>h_c)"),
        CoveragePoint(dict(delta=2.5, h=2.0), label="delta=2.5,h=2 thin layer, large δ"),
    ],
    figure="Fig. h_j",
    caption="Stationary flow of a uniform layer from the full order-parameter model with a "
    "free surface (terrain-following grid), against the stationary theory (Eqs. hmin, j).",
    paper="the lower branch (smaller ρ(0), larger J) is the stable stationary flow (Sec. III A).",
)
def free_surface_flow(p, ctx):
    """J/μ and ρ(0) at nz, 2nz, 4nz across the depth (dt ∝ dξ²), each relaxed until the
    chunk change is ≤ tol; error = Richardson with the measured order (safety 1.25) +
    the relaxation tail, against the lower-branch profile of theory.stationary_profiles."""
    delta, h = p["delta"], p["h"]
    if p["start"] not in ("auto", "fluid", "solid"):
        raise ParameterError(f"start={p['start']!r}; allowed: auto, fluid, solid")
    hs = float(existence_thickness(delta))
    if not h > hs * (1 + 1e-9):
        raise ParameterError(
            f"h={h:g}: no stationary flow at delta={delta:g}; allowed h > h_s = {hs:.6g} (Eq. hmin)"
        )
    runs = [_relax(p, p["nz"] * f) for f in (1, 2, 4)]
    prof = stationary_profiles(delta, h)[0]
    checks, out = [], {}
    static = runs[-1]["flux_over_mu"] < 1e-8
    for key, ref, rkey in (
        ("flux_over_mu", prof.flux_over_mu, "relax_error_flux"),
        ("rho_surface", prof.rho_surface, "relax_error_rho"),
    ):
        vals = [r[key] for r in runs]
        est = richardson_three_level(vals)
        err = est.error + max(r[rkey] for r in runs)
        out[key] = est.value
        out[f"{key}_error"] = err
        out[f"{key}_order"] = est.order
        out[f"{key}_by_nz"] = vals
        out[f"{key}_extrapolated"] = est.extrapolated
        out[f"{key}_theory"] = ref
        why = ""
        if static:
            why = "the layer came to rest (J = 0): the start was not in the flow's basin"
        elif not all(math.isfinite(r[rkey]) for r in runs):
            why = "not relaxed by t_end"
        checks.append(
            check(
                key,
                est.value,
                ref,
                err,
                reference_error=prof.error_estimate * abs(ref),
                source="theory.stationary_profiles (lower branch)",
                reason=why or (est.note and f"Richardson: {est.note}"),
            )
        )
    fin = runs[-1]["state"]

    def draw(fig, ax):
        nzf = fin.grid.shape[1]
        xi = (np.arange(nzf) + 0.5) / nzf
        ax.plot(fin[0].data[0], xi * h, "o", ms=3, label=f"full model, nz={nzf}")
        ax.plot(prof.rho, prof.z + h, "-", label="theory (lower branch)")
        ax.set_xlabel("ρ (dimensionless)")
        ax.set_ylabel("height above the bottom ζ (grain sizes)")
        ax.set_xlim(-0.02, 1.02)
        ax.set_ylim(0, h * 1.05)
        ax.set_title(f"stationary flow δ={delta:g}, h={h:g}")
        ax.legend(fontsize=8)

    ctx.save_figure("free_surface_flow.png", draw, figsize=(5, 4))
    out.update(
        flux_over_mu_theory=prof.flux_over_mu,
        rho_surface_theory=prof.rho_surface,
        h_s=hs,
        start=runs[0]["start"],
        t_run=[r["t_run"] for r in runs],
        dt=[r["dt"] for r in runs],
        mass_drift=max(r["mass_drift"] for r in runs),
        error_estimate=out["flux_over_mu_error"],
        error_estimate_of="flux_over_mu at 4·nz: Richardson from nz, 2nz, 4nz with the "
        "measured order (×1.25) + the relaxation tail",
    )
    attach_checks(out, *checks)
    return out


# ---------------------------------------------------------------------------------------
# avalanches: one run of either model from a static layer with a bump, the rear edge and
# the downhill front of the fluidized region (A > level) over time


def _edges(x, A, level):
    idx = np.nonzero(A > level)[0]
    if idx.size == 0:
        return math.nan, math.nan
    return float(x[idx[0]]), float(x[idx[-1]])


def _fit(t, y):
    """Slope and its standard error of a straight-line fit."""
    if t.size < 4:
        return math.nan, math.nan
    c, cov = np.polyfit(t, y, 1, cov=True)
    return float(c[0]), float(math.sqrt(max(cov[0, 0], 0.0)))


def _avalanche(model, kw, n_frames=150):
    """One 1D avalanche of `model` ("full": FreeSurfaceChutePDE on (x, ξ); "A-h":
    ShallowChutePDE) from a layer h0 with a bump at x0. Returns kind ('uphill',
    'downhill', 'none'), the uphill speed of the rear edge (fit over the last third,
    or up to the top), the downhill front speed (fit over the second half until it
    nears the outlet), the edge tracks and h snapshots."""
    L, dx, t_end = kw["L"], kw["dx"], kw["t_end"]
    nx = int(round(L / dx))
    times = np.linspace(0, t_end, n_frames + 1)[1:]
    rear, front, snaps = [], [], []
    if model == "full":
        eq = FreeSurfaceChutePDE(
            delta0=kw["delta"],
            beta=kw["beta"],
            mu=kw["mu"],
            outlet="free",
            h_min=0.05 * kw["h0"],
            h_max=20 * kw["h0"],
            convection=bool(kw.get("convection", 0)),
            scheme=kw.get("scheme", DEFAULT_FS_SCHEME),
        )
        grid = eq.make_grid(L=L, nx=nx, nz=kw["nz"])
        st = eq.initial_state(
            grid,
            "static",
            h0=kw["h0"],
            bump=kw["bump"],
            bump_position=kw["x0"],
            bump_width=kw["width"],
        )
        x = grid.axes_coords[0]
        _, frames, dt = eq.run_fused(st, t_end, chunks=n_frames)
        for _, s in frames:
            r, f = _edges(x, eq.mode_amplitude(s), kw["level"])
            rear.append(r), front.append(f), snaps.append(s[1].data[:, 0].copy())
    else:
        eq = ShallowChutePDE(
            alpha=kw["alpha"], beta=kw["beta"], delta0=kw["delta"], alpha_bar=0.0, threads=1
        )
        grid = eq.make_grid(L=L, N=nx)
        st = eq.initial_state(
            grid,
            "bump",
            h0=kw["h0"],
            bump_amplitude=kw["bump"],
            bump_position=kw["x0"],
            bump_width=kw["width"],
        )
        x = grid.axes_coords[0]
        dt = min(kw["ah_dt"], 0.9 * dx * dx / 2)
        per = max(int(round(t_end / n_frames / dt)), 1)
        dt = t_end / n_frames / per
        advance = eq.make_fused_euler_steps(st, dt)
        data = st.data
        for _ in range(n_frames):
            advance(data, per)
            if not np.all(np.isfinite(data)):
                raise ParameterError(f"the A–h run blew up at dt={dt:g}; lower ah_dt")
            r, f = _edges(x, data[0], kw["level"])
            rear.append(r), front.append(f), snaps.append(data[1].copy())
    rear, front = np.asarray(rear), np.asarray(front)
    margin = max(10.0, 2 * kw["width"])
    top = np.isfinite(rear) & (rear <= margin)
    t_top = float(times[top][0]) if top.any() else math.inf
    ok = np.isfinite(rear) & (times >= 2.0 / 3.0 * min(t_end, t_top)) & (times <= t_top)
    vu, eu = _fit(times[ok], -rear[ok])
    okd = np.isfinite(front) & (front < L - margin) & (times >= 0.5 * min(t_end, t_top))
    vd, ed = _fit(times[okd], front[okd])
    alive = np.isfinite(rear[-1])
    if top.any() or (alive and np.isfinite(vu) and vu > max(kw["v_min"], 3 * eu)):
        kind = "uphill"
    elif np.isfinite(rear).sum() >= 4:
        kind = "downhill"  # a fluidized region existed; its rear edge did not climb
    else:
        kind = "none"
    return dict(
        kind=kind,
        uphill_front_speed=vu if kind == "uphill" else math.nan,
        uphill_fit_error=eu,
        rear_speed=vu,
        downhill_front_speed=vd,
        downhill_fit_error=ed,
        reached_top=bool(top.any()),
        dt=dt,
        times=times,
        rear=rear,
        front=front,
        x=x,
        snapshots=snaps,
    )


_AV_DEFAULTS = dict(
    delta=1.07,
    h0=5.5,
    mu=0.4,
    beta=0.25,
    L=600.0,
    dx=1.0,
    nz=8,
    t_end=150.0,
    x0=300.0,
    bump=1.0,
    bump_width=5.0,
    level=0.1,
    v_min=0.05,
    ah_dt=0.01,
    convection=0,
    scheme=DEFAULT_FS_SCHEME,
)
_AV_LIMITS = dict(
    delta=Limit(0.5, 2.0),
    h0=Limit(0.5, 30.0),
    mu=Limit(0.0, 5.0, low_inclusive=False),
    beta=Limit(0.0, 10.0),
    L=Limit(50.0, 1e4),
    dx=Limit(0.1, 4.0),
    nz=Limit(4, 128, integer=True),
    t_end=Limit(10.0, 1e5),
    x0=Limit(0.0, 1e4),
    bump=Limit(0.0, 1.0, low_inclusive=False),
    bump_width=Limit(0.5, 50.0),
    level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
    v_min=Limit(0.0, 10.0),
    ah_dt=Limit(0.0, 0.1, low_inclusive=False),
    convection=Limit(0, 1, integer=True, why="1: add v·∇ρ of Eq. (op-eq1a) to the full model"),
)


def _av_kw(p, **over):
    kw = dict(
        delta=p.get("delta"),
        h0=p.get("h0"),
        mu=p["mu"],
        beta=p["beta"],
        alpha=float(alpha_from_mu(p["mu"])),
        L=p["L"],
        dx=p["dx"],
        nz=p["nz"],
        t_end=p["t_end"],
        x0=p["x0"],
        bump=p["bump"],
        width=p["bump_width"],
        level=p["level"],
        v_min=p["v_min"],
        ah_dt=p["ah_dt"],
        convection=p.get("convection", 0),
        scheme=p.get("scheme", DEFAULT_FS_SCHEME),
    )
    kw.update(over)
    return kw


@scene(
    "free-surface-avalanche-1d",
    "(x, z) avalanche of the full OP model from a localized perturbation: downhill or "
    "uphill, front speeds, beside the A–h run with α = α(μ)",
    defaults=_AV_DEFAULTS,
    quick=dict(L=400.0, x0=200.0, t_end=80.0),
    limits=_AV_LIMITS,
    figure="Fig. 7",
    caption="1D evolution of a localized perturbation in a long chute from the full "
    "order-parameter model with a free surface (μ=0.4, β=0.25), beside the A–h system "
    "with α=α(μ)=0.0482.",
    paper="δ=1.02: downhill avalanche; δ=1.07: the fluidized region also grows uphill "
    "(A–h, α=0.05, h0=5.5).",
)
def free_surface_avalanche_1d(p, ctx):
    """kind, uphill (rear-edge) and downhill front speeds of the full model at (dx, nz),
    the error of the main speed from the run at (dx/2, 2nz) (first order: donor-cell
    fluxes; 2|Δ|) plus the fit errors; the A–h run at the same (δ0, h0, β), α = α(μ),
    dx/2 beside it (no verdict: the A–h system is the near-onset reduction, not a
    reference for the fully fluidized avalanche)."""
    if not 0 < p["x0"] < p["L"]:
        raise ParameterError(f"x0={p['x0']:g} must lie on the chute (0, L={p['L']:g})")
    _check_fs_scheme(p["scheme"])
    full = _avalanche("full", _av_kw(p))
    fine = _avalanche("full", _av_kw(p, dx=p["dx"] / 2, nz=2 * p["nz"]))
    ah = _avalanche("A-h", _av_kw(p, dx=p["dx"] / 2))
    key = "uphill_front_speed" if full["kind"] == "uphill" else "downhill_front_speed"
    err_key = "uphill_fit_error" if key == "uphill_front_speed" else "downhill_fit_error"
    v, vf = full[key], fine[key]
    err = 2.0 * abs(vf - v) + full[err_key] + fine[err_key]
    reason = None
    if fine["kind"] != full["kind"]:
        err = math.nan
        reason = f"the refined run gives kind {fine['kind']!r}, the main run {full['kind']!r}"
    elif key == "downhill_front_speed":
        # measured (notes/free-surface-chute.md): the downhill front is a kinematic shock
        # of J ∝ h³ whose slope, and so δ = δ0 − β h_x ahead of it, is set by the grid;
        # its speed keeps changing down to dx = 1/8 with either scheme (1.114, 1.265,
        # 1.387, 1.419), so no grid pair bounds its error
        err = math.nan
        reason = (
            "the downhill front speed has no grid limit in this model (a kinematic shock "
            "of J ∝ h³ steepened to the grid scale, where δ = δ0 − β h_x is evaluated): "
            "it still changes by 0.03–0.15 per halving of dx down to dx = 1/8"
        )

    def draw(fig, axes):
        import matplotlib

        for ax, res, name in ((axes[0], full, "full OP model"), (axes[1], ah, "A–h system")):
            n = len(res["snapshots"])
            for k in range(0, n, max(n // 10, 1)):
                ax.plot(
                    res["x"],
                    res["snapshots"][k],
                    lw=1,
                    color=_viridis(res["times"][k] / p["t_end"]),
                )
            ax.set_xlabel("x downhill (grain sizes)")
            ax.set_ylabel("layer thickness h (grain sizes)")
            ax.set_title(f"{name}: {res['kind']}", fontsize=9)
            sm = matplotlib.cm.ScalarMappable(
                cmap="viridis", norm=matplotlib.colors.Normalize(0, p["t_end"])
            )
            fig.colorbar(sm, ax=ax, label="time (τ)")
        fig.suptitle(
            f"δ0={p['delta']:g}, h0={p['h0']:g}, β={p['beta']:g}, μ={p['mu']:g} "
            f"(α={alpha_from_mu(p['mu']):.4f})",
            fontsize=9,
        )

    ctx.save_figure("free_surface_avalanche_1d.png", draw, ncols=2, figsize=(10, 4))
    out = {
        "kind": full["kind"],
        key: v,
        "uphill_front_speed": full["uphill_front_speed"],
        "downhill_front_speed": full["downhill_front_speed"],
        "kind_refined": fine["kind"],
        f"{key}_refined": vf,
        "kind_A_h": ah["kind"],
        "uphill_front_speed_A_h": ah["uphill_front_speed"],
        "downhill_front_speed_A_h": ah["downhill_front_speed"],
        "alpha": float(alpha_from_mu(p["mu"])),
        "max_thickness": float(np.max(full["snapshots"])),
        "max_thickness_A_h": float(np.max(ah["snapshots"])),
        "dt": full["dt"],
        "error_estimate": err,
        "error_estimate_of": f"{key} at (dx, nz): 2·|change at (dx/2, 2nz)| (first order in "
        "dx) + both fit errors; NaN if the refined run gives another kind or the run is "
        "downhill (see error_reason)",
        "error_status": "estimated" if reason is None else "undetermined",
    }
    if reason is not None:
        out["error_reason"] = reason
    return out


# ---------------------------------------------------------------------------------------
# free-surface-avalanche-3d

_AV3_KINDS = {
    # (δ0, h0) of Figs. 4 and 5 (points A and B of Fig. stab); μ = 0.4 for both
    "triangular": ("tri_delta", "tri_h0", 0.25),
    "uphill": ("up_delta", "up_h0", 0.4),
}


def _check_fs_scheme(scheme):
    if scheme not in FS_SCHEMES:
        raise ParameterError(f"scheme={scheme!r}; allowed: {', '.join(FS_SCHEMES)}")
    return scheme


def _edges_subcell(x, A, level):
    """(rear, front): the uphill and downhill crossings of A = level with sub-cell
    resolution (analysis.fronts.rear_edge_position, and the same on the reversed
    profile); NaN where A nowhere exceeds `level`."""
    from ..analysis.fronts import rear_edge_position

    return rear_edge_position(A, x, level), rear_edge_position(A[::-1], x[::-1], level)


def _lateral_extent(A, h, dy, h0, level):
    """Largest width along y (periodic) of the active zone (A > level) or of the
    depleted track (h < 0.98 h0) over all rows x: what meets the y edges first."""
    from ..analysis.opening_angle import track_width

    return max(
        float(track_width(h, dy, 0.98 * h0).max()),
        float(track_width(A, dy, level, below=False).max()),
    )


def _avalanche_3d(model, q, kind, dx, nz, n_frames=40):
    """One (x, y) avalanche of `model` ("full": FreeSurfaceChutePDE on (x, y, ξ); "A-h":
    ShallowChutePDE on (x, y) with α = α(μ)) from a static layer h0 with a round bump at
    (x0, Ly/2), y periodic, free outflow; the uphill case has its own chute and run time
    (up_Lx, up_Ly, up_t_end). Rear (uphill) and front (downhill) edges of the active zone
    (mode amplitude A > level, max over y) per frame, placed with sub-cell resolution
    (locked to the cells, the fitted speeds of two models moving by less than a cell
    over the window come out equal to 3 digits); the measurement window is the part of
    the run in which the track is clear of the domain: its lateral extent below
    TRACK_SIDE_FRACTION of Ly and the downhill front 10 from the outlet. The uphill speed
    is the fit of −x_rear over the last third of that window, the downhill speed over its
    second half; kind by analysis.avalanche_kind; the opening angle ψ of the depleted
    track (analysis.opening_angle) from x0 + 2w to the final rear edge, NaN with the
    reason when the track is cut by the domain or the avalanche climbs (ψ is defined for
    a triangular track only)."""
    from ..analysis.avalanche_kind import avalanche_kind
    from ..analysis.opening_angle import TRACK_SIDE_FRACTION, opening_angle, track_saturation

    kd, kh, frac = _AV3_KINDS[kind]
    delta, h0 = q[kd], q[kh]
    if kind == "uphill":
        Lx, Ly, t_end = q["up_Lx"], q["up_Ly"], q["up_t_end"]
    else:
        Lx, Ly, t_end = q["Lx"], q["Ly"], q["t_end"]
    w = q["bump_width"]
    nx, ny = int(round(Lx / dx)), int(round(Ly / dx))
    x0 = frac * Lx
    times = np.linspace(0, t_end, n_frames + 1)[1:]
    rear, front, lateral = [], [], []
    t0 = time.perf_counter()
    if model == "full":
        eq = FreeSurfaceChutePDE(
            delta0=delta, beta=q["beta"], mu=q["mu"], outlet="free", h_min=0.05 * h0,
            h_max=20 * h0, scheme=q["scheme"],
        )  # fmt: skip
        grid = eq.make_grid(L=Lx, nx=nx, nz=nz, W=Ly, ny=ny)
        st = eq.initial_state(grid, "static", h0=h0, bump=q["bump"], bump_position=x0, bump_width=w)
        x, y = grid.axes_coords[0], grid.axes_coords[1]

        def fields(f):
            return eq.mode_amplitude(f), f[1].data[..., 0]

        _, frames, dt = eq.run_fused(st, t_end, chunks=n_frames)
        for _, f in frames:
            A_f, h_f = fields(f)
            r, fr = _edges_subcell(x, A_f.max(axis=1), q["level"])
            rear.append(r), front.append(fr)
            lateral.append(_lateral_extent(A_f, h_f, y[1] - y[0], h0, q["level"]))
        A_fin, h_fin = fields(frames[-1][1])
        h_fin = h_fin.copy()
    else:
        eq = ShallowChutePDE(
            alpha=float(alpha_from_mu(q["mu"])), beta=q["beta"], delta0=delta, alpha_bar=0.0,
            threads=1,
        )  # fmt: skip
        grid = eq.make_grid(L=Lx, N=nx, Ly=Ly, Ny=ny)
        st = eq.initial_state(
            grid, "bump", h0=h0, bump_amplitude=q["bump"], bump_position=(x0, Ly / 2),
            bump_width=w,
        )  # fmt: skip
        x, y = grid.axes_coords
        dt = min(q["ah_dt"], 0.9 * dx * dx / 4)
        per = max(int(round(t_end / n_frames / dt)), 1)
        dt = t_end / n_frames / per
        advance = eq.make_fused_euler_steps(st, dt)
        data = st.data
        for _ in range(n_frames):
            advance(data, per)
            if not np.all(np.isfinite(data)):
                raise ParameterError(f"the A–h run blew up at dt={dt:g}; lower ah_dt")
            r, fr = _edges_subcell(x, data[0].max(axis=1), q["level"])
            rear.append(r), front.append(fr)
            lateral.append(_lateral_extent(data[0], data[1], y[1] - y[0], h0, q["level"]))
        A_fin, h_fin = data[0].copy(), data[1].copy()
    wall = time.perf_counter() - t0
    rear, front, lateral = np.asarray(rear), np.asarray(front), np.asarray(lateral)
    # the measurement window: from the start while the track is clear of the domain
    clear = (lateral < TRACK_SIDE_FRACTION * Ly) & ~(np.isfinite(front) & (front >= Lx - 10.0))
    n_clear = int(np.argmin(clear)) if not clear.all() else clear.size
    t_win = float(times[n_clear - 1]) if n_clear else 0.0
    win = np.arange(times.size) < n_clear
    ok = win & np.isfinite(rear) & (times >= 2.0 / 3.0 * t_win)
    vu, eu = _fit(times[ok], -rear[ok])
    okd = win & np.isfinite(front) & (times >= 0.5 * t_win)
    vd, ed = _fit(times[okd], front[okd])
    label = avalanche_kind(h0, delta, A_fin, vu, vd, q["level"])
    xr = float(rear[np.isfinite(rear)][-1]) if np.isfinite(rear).any() else Lx
    psi, psi_err, why = opening_angle(h_fin, x, y, h0, x0 + 2 * w, xr)
    cut = track_saturation(A_fin, h_fin, x, y, (times, rear, front), h0=h0, Lx=Lx, level=q["level"])
    if label in ("unstable-layer", "none"):
        psi = psi_err = math.nan
        why = f"no avalanche track ({label})"
    elif label == "uphill":
        psi = psi_err = math.nan
        why = "not defined (uphill): the track widens behind a climbing rear edge"
    elif cut:
        psi = psi_err = math.nan
        why = cut
    return dict(
        kind=label, delta=delta, h0=h0, opening_angle_deg=psi, opening_angle_fit_error=psi_err,
        opening_angle_reason=why, uphill_front_speed=vu, uphill_fit_error=eu,
        downhill_front_speed=vd, downhill_fit_error=ed, dt=dt, wall_s=wall, x=x, y=y,
        h=h_fin, A=A_fin, times=times, rear=rear, front=front, x0=x0, Lx=Lx, Ly=Ly,
        lateral=lateral, window_end=t_win, clear_to_end=bool(n_clear == times.size),
    )  # fmt: skip


_AV3_DEFAULTS = dict(
    mu=0.4,
    beta=0.25,
    tri_delta=1.2,
    tri_h0=3.0,
    up_delta=1.07,
    up_h0=5.5,
    Lx=150.0,
    Ly=80.0,
    dx=1.25,
    nz=6,
    t_end=80.0,
    up_Lx=150.0,
    up_Ly=80.0,
    up_t_end=50.0,
    bump=1.0,
    bump_width=5.0,
    level=0.1,
    ah_dt=0.01,
    refine=1,
    scheme=DEFAULT_FS_SCHEME,
)
_AV3_LIMITS = dict(
    mu=Limit(0.0, 5.0, low_inclusive=False),
    beta=Limit(0.0, 10.0),
    tri_delta=Limit(0.5, 2.0),
    tri_h0=Limit(0.5, 30.0),
    up_delta=Limit(0.5, 2.0),
    up_h0=Limit(0.5, 30.0),
    Lx=Limit(40.0, 2000.0),
    Ly=Limit(20.0, 1000.0),
    dx=Limit(0.25, 4.0),
    nz=Limit(4, 64, integer=True),
    t_end=Limit(5.0, 1e4),
    up_Lx=Limit(40.0, 2000.0, why="chute length of the uphill case"),
    up_Ly=Limit(20.0, 1000.0, why="periodic width of the uphill case"),
    up_t_end=Limit(5.0, 1e4, why="run time of the uphill case"),
    bump=Limit(0.0, 1.0, low_inclusive=False),
    bump_width=Limit(0.5, 50.0),
    level=Limit(0.0, 1.0, low_inclusive=False, high_inclusive=False),
    ah_dt=Limit(0.0, 0.1, low_inclusive=False),
    refine=Limit(0, 1, integer=True, why="1: a second run at (dx/2, 2nz) for the errors"),
)


@scene(
    "free-surface-avalanche-3d",
    "(x, y, z) triangular and uphill avalanches of the full OP model with a free surface "
    "(Figs. 4/5 setting, scaled): opening angle ψ and uphill speed beside the A–h system "
    "with α = α(μ)",
    defaults=_AV3_DEFAULTS,
    quick=dict(refine=0),
    limits=_AV3_LIMITS,
    figure="Figs. 4, 5",
    caption="Avalanches from a localized perturbation (+) of a static layer in the full "
    "order-parameter model on (x, y, ξ) (μ=0.4, β=0.25; Eq. mass with the x flux only), "
    "beside the A–h system at the same (δ0, h0, β) with α=α(μ)=0.0482: layer thickness "
    "h(x, y) at the end of the run, which is the end of the measurement window (the track "
    "clear of the y edges and the outlet; the uphill case runs to t=50 with the bump at "
    "0.4 Lx). v_up: speed of the rear (uphill) edge of the active zone A > level, placed "
    "with sub-cell resolution (negative: the rear edge moves downhill). At dx=1.25 the two "
    "models' rear speeds differ by 5–6 %, about the full model's resolution error "
    "(2|Δ| to the run at dx/2: 0.018 triangular, 0.024 uphill); read off the cells, as "
    "before, they came out equal "
    "to 3 digits because both edges moved by less than a cell apart over the fit window. "
    "ψ is defined for a triangular track only.",
    paper="Fig. 4 (δ=1.2, h0=3): triangular avalanche with a depleted track of opening "
    "angle ψ; Fig. 5 (δ=1.07, h0=5.5): the avalanche also propagates uphill.",
)
def free_surface_avalanche_3d(p, ctx):
    """Both avalanches (triangular at (tri_delta, tri_h0) on an Lx × Ly chute run to
    t_end, bump at 0.25 Lx; uphill at (up_delta, up_h0) on up_Lx × up_Ly to up_t_end, bump
    at 0.4 up_Lx), y periodic, free outflow; the speeds are measured while the track is
    clear of the y edges and the outlet (``<kind>.clear_of_the_edges`` says whether that
    held to the end). Full model at (dx, nz); with ``refine=1`` also at (dx/2, 2nz): error of ψ
    and of the uphill speed = 2|Δ| (first order: donor-cell h flux) + both fit errors;
    with ``refine=0`` (quick) the error is ``undetermined`` (one resolution cannot give
    it). The A–h run at dx (no verdict: it is the near-onset reduction, not a reference)."""
    _check_fs_scheme(p["scheme"])
    Ly_min = min(p["Ly"], p["up_Ly"])
    if p["bump_width"] * 4 > Ly_min:
        raise ParameterError(
            f"bump_width={p['bump_width']:g}: at most min(Ly, up_Ly)/4 = {Ly_min / 4:g}"
        )
    out, runs = {"alpha": float(alpha_from_mu(p["mu"]))}, {}
    for kind in _AV3_KINDS:
        full = _avalanche_3d("full", p, kind, p["dx"], p["nz"])
        ah = _avalanche_3d("A-h", p, kind, p["dx"], p["nz"])
        fine = None
        if p["refine"]:
            fine = _avalanche_3d("full", p, kind, p["dx"] / 2, 2 * p["nz"])
        runs[kind] = (full, ah)
        res = {
            "kind": full["kind"],
            "kind_A_h": ah["kind"],
            "delta": full["delta"],
            "h0": full["h0"],
            "wall_s": full["wall_s"],
            "dt": full["dt"],
        }
        for key, fit in (
            ("opening_angle_deg", "opening_angle_fit_error"),
            ("uphill_front_speed", "uphill_fit_error"),
        ):
            v = full[key]
            res[key] = v
            res[f"{key}_A_h"] = ah[key]
            res[f"{key}_fit_error"] = full[fit]
            if fine is None:
                res[f"{key}_error"] = "undetermined"
                res[f"{key}_error_reason"] = (
                    f"one resolution (refine=0): the resolution error of the {p['scheme']} "
                    "scheme is not estimated without the run at (dx/2, 2nz)"
                )
            elif fine["kind"] != full["kind"] or not (
                math.isfinite(v) and math.isfinite(fine[key])
            ):
                res[f"{key}_error"] = "undetermined"
                res[f"{key}_error_reason"] = (
                    f"the refined run gives kind {fine['kind']!r} and {key} = {fine[key]:.4g}"
                )
            else:
                res[f"{key}_refined"] = fine[key]
                res[f"{key}_error"] = 2.0 * abs(fine[key] - v) + full[fit] + fine[fit]
        res["opening_angle_reason"] = full["opening_angle_reason"]
        res["opening_angle_reason_A_h"] = ah["opening_angle_reason"]
        res["chute"] = [full["Lx"], full["Ly"]]
        res["measurement_window_end"] = full["window_end"]
        res["measurement_window_end_A_h"] = ah["window_end"]
        res["clear_of_the_edges"] = full["clear_to_end"] and ah["clear_to_end"]
        res["downhill_front_speed"] = full["downhill_front_speed"]
        res["downhill_front_speed_A_h"] = ah["downhill_front_speed"]
        out[kind] = res

    def draw(fig, axes):
        for row, kind in enumerate(_AV3_KINDS):
            for col, (res, name) in enumerate(zip(runs[kind], ("full OP model", "A–h system"))):
                ax = axes[2 * row + col]
                im = ax.pcolormesh(res["x"], res["y"], res["h"].T, shading="auto", cmap="viridis")
                fig.colorbar(im, ax=ax, label="h (grain sizes)")
                ax.plot([res["x0"]], [p["Ly"] / 2], "w+", ms=8)
                ax.set_xlabel("x downhill (grain sizes)")
                ax.set_ylabel("y across (grain sizes)")
                psi = res["opening_angle_deg"]
                if math.isfinite(psi):
                    psi_text = f"ψ={psi:.1f}°"
                elif res["kind"] == "uphill":
                    psi_text = "ψ: not defined (uphill)"
                else:
                    psi_text = "ψ: not measured"
                edge = "" if res["clear_to_end"] else f" (edges reached at t={res['window_end']:g})"
                ax.set_title(
                    f"{name}, δ0={res['delta']:g}, h0={res['h0']:g}, t={res['times'][-1]:g}:\n"
                    f"{res['kind']}, {psi_text}, v_up={res['uphill_front_speed']:.3f}{edge}",
                    fontsize=8,
                )
                ax.set_aspect("equal")

    ctx.save_figure("free_surface_avalanche_3d.png", draw, nrows=2, ncols=2, figsize=(11, 6.5))
    tri, up = out["triangular"], out["uphill"]
    errs = (tri["opening_angle_deg_error"], up["uphill_front_speed_error"])
    if all(isinstance(e, float) for e in errs):
        out["error_estimate"] = errs[0]
        out["error_status"] = "estimated"
    else:
        out["error_estimate"] = math.nan
        out["error_status"] = "undetermined"
        reasons = (
            r[k + "_error_reason"]
            for r, k in ((tri, "opening_angle_deg"), (up, "uphill_front_speed"))
            if isinstance(r[k + "_error"], str)
        )
        out["error_reason"] = "; ".join(dict.fromkeys(reasons))  # each reason once
    out["error_estimate_of"] = (
        "triangular.opening_angle_deg (degrees): 2·|change at (dx/2, 2nz)| + both fit "
        "errors; per quantity in <kind>.<quantity>_error (uphill.uphill_front_speed_error)"
    )
    return out


def _viridis(x):
    import matplotlib

    return matplotlib.colormaps["viridis"](x)


# ---------------------------------------------------------------------------------------
# free-surface-transition-line


def _uphill(model, p, delta, h, **over):
    kw = _av_kw(p, delta=delta, h0=h, **over)
    if model == "A-h":
        kw["alpha"] = p["ah_alpha"]
    return _avalanche(model, kw, n_frames=60)["kind"] == "uphill"


@functools.lru_cache(maxsize=256)
def _h_int6(delta: float) -> float:
    """The α → 0 transition thickness of Eq. (int6) (theory.chute.transition_thickness,
    infinite viscosity), cached: each evaluation is two adaptive quadratures inside a root
    search (~0.4 s), and the scene asks for the same δ several times."""
    return _transition_thickness(float(delta), "infinite-viscosity")


def _bisect(model, p, delta, lo, hi, tol, **over):
    """The transition thickness at δ between `lo` and `hi` (widened by ×1.25 until the
    kind changes across it, within [h_int6/2, min(0.98 h_c, h_max_factor·h_int6)]), then
    bisected to relative half-width `tol`; returns dict(h, error, lo, hi, status,
    n_runs). If the decisions at `lo` and `hi` already differ and (hi − lo)/(hi + lo)
    ≤ tol, that takes two runs."""
    hc = math.pi / (2 * math.sqrt(delta - 1)) if delta > 1 else math.inf
    iv = _h_int6(delta)
    h_top = min(0.98 * hc, p["h_max_factor"] * iv)
    h_bottom = 0.5 * iv
    runs = {}
    nan = dict(h=math.nan, error=math.nan, lo=math.nan, hi=math.nan)

    def up(h):
        if h not in runs:
            runs[h] = _uphill(model, p, delta, h, **over)
        return runs[h]

    lo, hi = max(lo, h_bottom), min(hi, h_top)
    while up(lo):
        if lo <= h_bottom:
            return dict(nan, status="uphill-at-lower-limit", n_runs=len(runs))
        hi, lo = lo, max(lo / 1.25, h_bottom)
    while not up(hi):
        if hi >= h_top:
            status = "merges-with-h_c" if math.isfinite(hc) and h_top >= 0.98 * hc else "no-uphill"
            return dict(nan, status=status, n_runs=len(runs))
        lo, hi = hi, min(hi * 1.25, h_top)
    while 0.5 * (hi - lo) > tol * 0.5 * (hi + lo) * (1 + 1e-9):
        mid = 0.5 * (lo + hi)
        if up(mid):
            hi = mid
        else:
            lo = mid
    return dict(
        h=0.5 * (lo + hi), error=0.5 * (hi - lo), lo=lo, hi=hi, status="bracketed", n_runs=len(runs)
    )


_TL_DEFAULTS = dict(
    deltas=[1.0, 1.05, 1.1],
    mu=0.4,
    beta=0.25,
    ah_alpha=0.05,
    L=300.0,
    x0=200.0,
    dx=1.0,
    nz=8,
    t_end=300.0,
    bump=1.0,
    bump_width=5.0,
    level=0.1,
    v_min=0.1,
    ah_dt=0.01,
    h_tol=0.01,
    check_delta=1.05,
    h_max_factor=3.0,
)
_TL_LIMITS = dict(
    {k: _AV_LIMITS[k] for k in ("mu", "beta", "x0", "bump", "bump_width", "level", "ah_dt")},
    deltas=Limit(0.6, 1.5),
    ah_alpha=Limit(0.0, 1.0, low_inclusive=False),
    L=Limit(100.0, 1e4),
    dx=Limit(0.1, 4.0),
    nz=Limit(4, 64, integer=True),
    t_end=Limit(50.0, 1e5),
    v_min=Limit(0.0, 10.0, low_inclusive=False),
    h_tol=Limit(1e-3, 0.2),
    check_delta=Limit(0.6, 1.5, allow=(0.0,)),
    h_max_factor=Limit(1.0, 10.0),
)


@scene(
    "free-surface-transition-line",
    "Fig. stab dot-dashed line: triangular/uphill boundary h(δ) of the full OP model "
    "(μ=0.4, β=0.25) beside the A–h line (α=0.05), the α→0 line, h_s and h_c",
    defaults=_TL_DEFAULTS,
    quick=dict(deltas=[1.0, 1.1], check_delta=1.1, h_tol=0.02, L=250.0, x0=170.0, t_end=250.0),
    limits=_TL_LIMITS,
    figure="Fig. stab",
    caption="Fig. stab: the transition line from triangular to uphill avalanches obtained "
    "from the solution of Eqs. (op-eq1), (mass) for μ = 0.4, β = 0.25 (dot-dashed), beside "
    "the A–h result (circles, α = 0.05), the α → 0 line (Eq. int6), h_s (Eq. hmin) and h_c "
    "(Eq. stab1).",
    paper="the full-model line (dot-dashed) lies beside the A–h circles, between h_s and h_c "
    "(no numbers in the text).",
)
def free_surface_transition_line(p, ctx):
    """At each δ a bisection in h0 of one-run decisions (uphill: the rear edge of the
    fluidized region climbs at > v_min or reaches the top; the bump at x0 as in the A–h
    scenes) for the full model (dx, nz) and the A–h system (α = ah_alpha, dx/2), to
    relative half-width h_tol. Error bars of the full line: the bracket ⊕ the resolution
    change (dx/2, 2nz; ×2, first order) ⊕ the run-time change (1.5 t_end), both measured
    at check_delta (0: no checks) and applied relatively at every δ."""
    deltas = [float(d) for d in p["deltas"]]
    if not deltas:
        raise ParameterError("deltas must list at least one δ in [0.6, 1.5]")
    if not 0 < p["x0"] < p["L"]:
        raise ParameterError(f"x0={p['x0']:g} must lie on the chute (0, L={p['L']:g})")
    t0 = time.perf_counter()
    full, ah = [], []
    for d in deltas:  # the A–h line first (cheap); the full model starts from its bracket
        iv = _h_int6(d)
        ah.append(_bisect("A-h", p, d, iv, 1.25 * iv, p["h_tol"], dx=p["dx"] / 2))
        g = ah[-1]["h"] if ah[-1]["status"] == "bracketed" else 1.1 * iv
        full.append(_bisect("full", p, d, g / (1 + p["h_tol"]), g * (1 + p["h_tol"]), p["h_tol"]))
    wall_line = time.perf_counter() - t0
    sens = {}
    rel2 = 0.0
    cd = float(p["check_delta"])
    if cd:
        # the same decisions under a change at the ends of the base bracket mean the line
        # moved by less than the bracket; where a decision flips, the bracket is widened
        k = deltas.index(cd) if cd in deltas else None
        iv = _h_int6(cd)
        base = full[k] if k is not None else _bisect("full", p, cd, iv, 1.25 * iv, p["h_tol"])
        if base["status"] == "bracketed":
            hb, rel_tol = base["h"], base["error"] / base["h"]
            for name, over, factor in (
                ("resolution", dict(dx=p["dx"] / 2, nz=2 * p["nz"]), 2.0),
                ("duration", dict(t_end=1.5 * p["t_end"]), 1.0),
            ):
                r = _bisect("full", p, cd, base["lo"], base["hi"], rel_tol, **over)
                diff = abs(r["h"] - hb) if r["status"] == "bracketed" else math.nan
                sens[name] = dict(
                    delta=cd,
                    h=hb,
                    h_changed=r["h"],
                    change=over,
                    difference=diff,
                    bound=diff + base["error"] + r["error"],
                    n_runs=r["n_runs"],
                )
                rel2 += (factor * (diff + base["error"] + r["error"]) / hb) ** 2
    wall_checks = time.perf_counter() - t0 - wall_line
    h_full = [r["h"] for r in full]
    h_err = [math.sqrt(r["error"] ** 2 + rel2 * r["h"] ** 2) for r in full]
    h_ah = [r["h"] for r in ah]
    h_iv = [_h_int6(d) for d in deltas]
    h_s = [float(existence_thickness(d)) for d in deltas]
    h_c = [math.pi / (2 * math.sqrt(d - 1)) if d > 1 else math.inf for d in deltas]

    def draw(fig, ax):
        dd = 0.5 + np.geomspace(0.1, 1.0, 12)  # a smooth line; 0.36 s per point
        ax.plot(
            dd,
            [_h_int6(x) for x in dd],
            ":",
            label="α→0, Eq. (int6)",
        )
        d1 = np.linspace(1.001, 1.5, 200)
        ax.plot(d1, np.pi / (2 * np.sqrt(d1 - 1)), "--", label="h_c (stab1)")
        ax.plot(dd, [existence_thickness(x) for x in dd], "-", lw=0.8, label="h_s (hmin)")
        ax.plot(deltas, h_ah, "o", ms=9, mfc="none", label=f"A–h runs, α={p['ah_alpha']:g}")
        ax.errorbar(
            deltas, h_full, yerr=h_err, fmt="s-.", ms=4, capsize=3,
            label=f"full OP model, μ={p['mu']:g}, β={p['beta']:g}",
        )  # fmt: skip
        ax.set_xlim(0.6, 1.5)
        ax.set_ylim(0, 12)
        ax.set_xlabel("δ (dimensionless slope parameter)")
        ax.set_ylabel("layer thickness h (grain sizes)")
        ax.set_title("triangular (below) / uphill (above) avalanches", fontsize=9)
        ax.legend(fontsize=7)

    ctx.save_figure("free_surface_transition_line.png", draw, figsize=(5.5, 4.5))
    finite = [e for e in h_err if math.isfinite(e)]
    return {
        "delta": deltas,
        "h_full": h_full,
        "h_full_error": h_err,
        "h_full_status": [r["status"] for r in full],
        "h_A_h": h_ah,
        "h_A_h_bracket": [r["error"] for r in ah],
        "h_A_h_status": [r["status"] for r in ah],
        "h_infinite_viscosity": h_iv,
        "h_s": h_s,
        "h_c": h_c,
        "n_runs_full": [r["n_runs"] for r in full],
        "sensitivity": sens,
        "wall_time_line_s": wall_line,
        "wall_time_checks_s": wall_checks,
        "error_estimate": max(finite) if finite and cd else math.nan,
        "error_estimate_of": "h_full: max over δ of the bracket half-width ⊕ the relative "
        "changes under dx/2 & 2nz (×2, first order) and 1.5·t_end at check_delta",
    }


# ---------------------------------------------------------------------------------------
# work–precision


def _wave_run(p, scheme, nx):
    """The h wave of the work–precision scene: a periodic fluidized layer h = h + a
    sin(2πx/L) (ρ from the uniform fluid start), run to wave_t_end with `scheme` at nx
    columns. Returns (final h per column, wall time)."""
    eq = FreeSurfaceChutePDE(
        delta0=p["delta"], beta=0.25, mu=p["mu"], h_min=p["h"] / 2, h_max=2 * p["h"],
        scheme=scheme,
    )  # fmt: skip
    L = p["wave_L"]
    grid = eq.make_grid(L=L, nx=nx, nz=p["wave_nz"], periodic=True)
    st = eq.initial_state(grid, "fluid", h0=p["h"])
    x = grid.axes_coords[0]
    st[1].data[:] = (p["h"] + p["wave_amplitude"] * np.sin(2 * np.pi * x / L))[:, None]
    t0 = time.perf_counter()
    fin, _, _ = eq.run_fused(st, p["wave_t_end"])
    return eq.columns(fin)[1], time.perf_counter() - t0


_WP_DEFAULTS = dict(
    delta=0.8, h=6.0, mu=0.4, nzs=[8, 16, 32, 64], t_end=200.0,
    wave_nxs=[15, 30, 60, 120], wave_nz=8, wave_L=60.0, wave_amplitude=0.3, wave_t_end=5.0,
)  # fmt: skip


@scene(
    "work-precision-free-surface",
    "free-surface OP layer: error vs wall time of the stationary flux J/μ against theory "
    "(per nz) and of a travelling h wave against the finest run (per nx, both h-flux "
    "schemes)",
    defaults=_WP_DEFAULTS,
    quick=dict(nzs=[8, 16, 32], wave_nxs=[15, 30, 60]),
    limits=dict(
        delta=Limit(0.5, 3.0, low_inclusive=False),
        h=Limit(0.0, 40.0, low_inclusive=False),
        mu=Limit(0.0, 10.0, low_inclusive=False),
        nzs=Limit(4, 256, integer=True),
        t_end=Limit(10.0, 1e5),
        wave_nxs=Limit(4, 2000, integer=True, why="x columns of the h-wave runs"),
        wave_nz=Limit(4, 64, integer=True, why="ξ cells of the h-wave runs"),
        wave_L=Limit(10.0, 1000.0, why="periodic length of the h wave"),
        wave_amplitude=Limit(0.0, 1.0, low_inclusive=False, why="h-wave amplitude"),
        wave_t_end=Limit(0.5, 50.0, why="h-wave run time (before it steepens)"),
    ),
    figure="(work–precision)",
    caption="Left: error of J/μ of the relaxed uniform free-surface layer against "
    "theory.stationary_profiles vs the wall time of the run, per nz. Right: error of h "
    "(mean over the chute) of a travelling kinematic wave h = 6 + 0.3 sin(2πx/60) on a "
    "fluidized layer (δ0 = 0.8) at t = 5 against the finest run (second-order scheme, "
    "4× the finest nx), per nx, for the donor-cell + Euler and the MUSCL + SSP-RK2 h flux.",
)
def work_precision_free_surface(p, ctx):
    """Points of two kinds. (1) One relaxation of a uniform column (fluid start) over
    t_end with the fused step at its stable limit, per nz; error against the lower-branch
    J/μ of theory.stationary_profiles (the h flux plays no part: a uniform layer).
    (2) The h wave (:func:`_wave_run`) per nx and scheme; error: mean |h − h_ref| with
    h_ref the run at 4 × max(wave_nxs) columns with the second-order scheme averaged over
    each coarse cell (finite volumes). A first run of each kind warms the caches."""
    delta, h = p["delta"], p["h"]
    hs = float(existence_thickness(delta))
    if not h > hs:
        raise ParameterError(f"h={h:g} must exceed h_s={hs:.6g} at delta={delta:g}")
    ref = stationary_profiles(delta, h)[0].flux_over_mu
    eq = FreeSurfaceChutePDE(delta0=delta, beta=0.25, mu=p["mu"], h_min=h / 2, h_max=2 * h)
    rows = []
    nzs = sorted(int(n) for n in p["nzs"])
    for k, nz in enumerate([nzs[0]] + nzs):
        grid = eq.make_grid(L=1.0, nx=1, nz=nz, periodic=True)
        st = eq.initial_state(grid, "fluid", h0=h)
        t0 = time.perf_counter()
        fin, _, _ = eq.run_fused(st, p["t_end"])
        wall = time.perf_counter() - t0
        if k == 0:
            continue  # warm-up
        rows.append(
            {
                "scheme": DEFAULT_FS_SCHEME,
                "solver": "fused-euler (uniform-layer J/μ)",
                "resolution": nz,
                "wall_s": wall,
                "error": abs(eq.flux(fin)[0] / eq.mu - ref),
                "reference": "theory.stationary_profiles J/μ (lower branch)",
                "quantity": "J/μ of the relaxed uniform layer",
            }
        )
    nxs = sorted(int(n) for n in p["wave_nxs"])
    n_ref = 4 * nxs[-1]
    _wave_run(p, "second-order", nxs[0])  # warm-up
    h_ref, _ = _wave_run(p, "second-order", n_ref)
    # the solver labels name the quantity too: the report groups points by (scheme, solver)
    solvers = {
        "central-donor-cell": "fused-euler (h wave)",
        "second-order": "fused-ssp-rk2 (h wave)",
    }
    for scheme, solver in solvers.items():
        for nx in nxs:
            h_nx, wall = _wave_run(p, scheme, nx)
            block = h_ref.reshape(nx, n_ref // nx).mean(axis=1)
            rows.append(
                {
                    "scheme": scheme,
                    "solver": solver,
                    "resolution": nx,
                    "wall_s": wall,
                    "error": float(np.mean(np.abs(h_nx - block))),
                    "reference": f"the finest run (second-order, nx={n_ref}, same nz)",
                    "quantity": f"h of the travelling wave at t={p['wave_t_end']:g}",
                }
            )

    def draw(fig, axes):
        ax = axes[0]
        flow = [r for r in rows if "J/μ" in r["quantity"]]
        ax.loglog([r["wall_s"] for r in flow], [r["error"] for r in flow], "o-")
        for r in flow:
            ax.annotate(f"nz={r['resolution']}", (r["wall_s"], r["error"]), fontsize=7)
        ax.set_xlabel("wall time of the run (s)")
        ax.set_ylabel("|J/μ − theory| (grain sizes³)")
        ax.set_title(f"stationary layer δ={delta:g}, h={h:g}", fontsize=9)
        ax = axes[1]
        for scheme, mark in zip(solvers, ("s-", "o-")):
            pts = [r for r in rows if r["scheme"] == scheme and "wave" in r["quantity"]]
            ax.loglog([r["wall_s"] for r in pts], [r["error"] for r in pts], mark, label=scheme)
            for r in pts:
                ax.annotate(f"nx={r['resolution']}", (r["wall_s"], r["error"]), fontsize=7)
        ax.set_xlabel("wall time of the run (s)")
        ax.set_ylabel("mean |h − h_ref| (grain sizes)")
        ax.set_title(f"h wave, t={p['wave_t_end']:g}, nz={p['wave_nz']}", fontsize=9)
        ax.legend(fontsize=7)

    ctx.save_figure("work_precision_free_surface.png", draw, ncols=2, figsize=(10, 4))
    return {
        "work_precision": rows,
        "flux_over_mu_theory": ref,
        "error_estimate": 0.0,
        "error_estimate_of": "the reference J/μ (theory, ~1e-11 relative) of the flow points; "
        "the wave points are measured against the finest run (self-convergence)",
    }
