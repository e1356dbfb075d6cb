"""Scenes of the order-parameter equation (Sec. II and III A).

front            a 1D solid/fluid front; its speed against V = (1 − 2δ)/√2
stationary-flow  a chute layer relaxed in time to its stationary flow; J/μ and ρ(0)
                 against the stationary theory (the stable, lower branch)
"""

from __future__ import annotations

import math

import numpy as np
import pde

from trackers.front import FrontTracker

from ..errors import ParameterError, check_positive, check_range
from ..order_parameter import FRONT_WIDTH, OrderParameterPDE
from ..runner import initial_state_or, run_info, simulate
from .registry import scene

SOLVERS = ("euler", "runge-kutta", "scipy")


def _solver_args(name: str, eq, grid, dt: float, tol: float) -> dict:
    """dt / tolerances for the solvers compared in the work-precision study."""
    if name not in SOLVERS:
        raise ParameterError(f"solver={name!r} unknown; allowed: {', '.join(SOLVERS)}")
    if name == "euler":
        dt = dt or eq.stable_dt(grid)
        eq.check_dt(dt, grid)
        return {"solver": "euler", "dt": dt}
    if name == "runge-kutta":
        return {"solver": "runge-kutta", "dt": dt or eq.stable_dt(grid), "adaptive": True, "tolerance": tol}
    return {"solver": "scipy", "dt": None, "method": "BDF", "rtol": tol, "atol": tol * 1e-2,
            "jac_sparsity": eq.jacobian_sparsity(grid)}


def _storage(ctx, suffix=""):
    if ctx.out is None:
        return None
    return ctx.out if not suffix else ctx.out.with_name(ctx.out.stem + suffix + ctx.out.suffix)


# ----------------------------------------------------------------------------------
def run_front(delta: float, L: float, dz: float, t_end: float, *, solver="euler", dt=0.0,
              tol=1e-6, quiet=True, storage=None, info=None, ctx=None):
    """Run one 1D front and return (speed, fit uncertainty, tracker, final state)."""
    V = (1 - 2 * delta) / math.sqrt(2)
    travel = abs(V) * t_end
    room = L / 2 - 3 * FRONT_WIDTH
    if travel > room:
        raise ParameterError(
            f"L={L:g} too short: a front moving at |V|={abs(V):.3g} for t_end={t_end:g} travels "
            f"{travel:.3g}, but only {room:.3g} is available; use L >= {2 * (travel + 3 * FRONT_WIDTH):.3g}")
    n = int(round(L / dz))
    grid = pde.CartesianGrid([[0.0, L]], n)
    eq = OrderParameterPDE(delta=delta, bc={"x-": {"derivative": 0.0}, "x+": {"derivative": 0.0}})
    start = L / 4 if V >= 0 else 3 * L / 4
    state = eq.initial_state(grid, "front", position=start)
    if ctx is not None:
        state = initial_state_or(ctx, state)  # continuation sweeps
    tracker = FrontTracker(0.5, interrupts=t_end / 100)
    args = _solver_args(solver, eq, grid, dt, tol)
    final, _ = simulate(eq, state, t_end, trackers=[tracker], quiet=quiet, storage=storage,
                        info=info, **args)
    v, err = tracker.speed(fit_fraction=0.5)
    return v, err, tracker, final


@scene("front", "1D solid/fluid front of Eq. (op-eq1a); speed vs V=(1-2δ)/√2",
       defaults=dict(delta=0.3, L=120.0, dz=0.25, t_end=60.0, solver="euler", dt=0.0, tol=1e-6,
                     refine=True),
       quick=dict(L=100.0, t_end=40.0),
       figure="Sec. II", caption="The speed of the front in the direction of ρ=0 is "
       "V=(1−2δ)/√2; at δ=1/2 both phases co-exist.",
       paper="V = (1−2δ)/√2 (closed form)")
def front_scene(p, ctx):
    delta = check_range("delta", p["delta"], 0.0, 1.0, low_inclusive=False, high_inclusive=False,
                        why="both phases must be linearly stable for a front")
    L = check_positive("L", p["L"])
    dz = check_positive("dz", p["dz"])
    t_end = check_positive("t_end", p["t_end"])
    info = run_info(ctx.scene_name, p)
    v, fit_err, tracker, final = run_front(delta, L, dz, t_end, solver=p["solver"], dt=p["dt"],
                                           tol=p["tol"], quiet=ctx.quiet, storage=_storage(ctx),
                                           info=info, ctx=ctx)
    theory = (1 - 2 * delta) / math.sqrt(2)
    result = {"front_speed": v, "front_speed_theory": theory}
    if p["refine"]:
        # the same run at half the grid spacing (dt ∝ dx² for Euler): the difference
        # bounds the discretisation error of the coarser run (second-order scheme)
        v2, fit2, _, _ = run_front(delta, L, dz / 2, t_end, solver=p["solver"],
                                   dt=p["dt"] / 4, tol=p["tol"] / 4, quiet=True)
        result.update(front_speed=v2, front_speed_coarse=v,
                      error_estimate=abs(v2 - v) + fit2, fit_uncertainty=fit2)
    else:
        result.update(error_estimate=fit_err, fit_uncertainty=fit_err)
    result["error_vs_theory"] = abs(result["front_speed"] - theory)
    def draw(fig, axes):
        a1, a2 = axes
        a1.plot(final.grid.axes_coords[0], final.data, label=f"t={t_end:g}")
        a1.set(xlabel="x", ylabel="ρ", title=f"front, δ={delta:g}")
        t = np.asarray(tracker.times)
        a2.plot(t, tracker.positions, ".", ms=3, label="simulation")
        a2.plot(t, tracker.positions[0] + theory * t, "k--", label="V=(1−2δ)/√2")
        a2.set(xlabel="t", ylabel="front position (ρ=½)")
        a2.legend()

    ctx.save_figure("front.png", draw, ncols=2, figsize=(9, 3.4))
    return result


# ----------------------------------------------------------------------------------
def surface_value(rho: np.ndarray) -> float:
    """ρ(0) from the two cells below a ρ_z = 0 surface: ρ ≈ ρ0 + a z² ⇒ ρ0 = (9ρ_N − ρ_{N−1})/8."""
    return float((9 * rho[-1] - rho[-2]) / 8)


def relax_layer(delta: float, h: float, dz: float, t_end: float, *, solver="euler", dt=0.0,
                tol=1e-6, quiet=True, storage=None, info=None, initial="fluid", ctx=None):
    """Relax a 1D layer −h<z<0 (ρ(−h)=1, ρ_z(0)=0) in time; return (J/μ, ρ(0), final, track)."""
    n = int(round(h / dz))
    grid = pde.CartesianGrid([[-h, 0.0]], n)
    eq = OrderParameterPDE(delta=delta)
    state = eq.initial_state(grid, initial)
    if ctx is not None:
        state = initial_state_or(ctx, state)  # continuation sweeps
    z = grid.axes_coords[0]
    track = pde.trackers.CallbackTracker(
        lambda s, t: track_data.append((t, float(np.sum(z**2 * (1 - s.data)) * dz))),
        interrupts=t_end / 50)
    track_data: list = []
    args = _solver_args(solver, eq, grid, dt, tol)
    final, _ = simulate(eq, state, t_end, trackers=[track], quiet=quiet, storage=storage,
                        info=info, **args)
    J = float(np.sum(z**2 * (1 - final.data)) * dz)  # midpoint rule, Eq. (j)
    return J, surface_value(final.data), final, track_data


@scene("stationary-flow", "chute layer relaxed to its stationary flow; J/μ and ρ(0) vs theory",
       defaults=dict(delta=1.1, h=6.0, dz=0.1, t_end=300.0, solver="euler", dt=0.0, tol=1e-7,
                     refine=True),
       quick=dict(t_end=200.0),
       figure="Fig. h_j", caption="Thickness of the stationary flow h as a function of "
       "supplied granular flux J/μ at several δ.",
       paper="J/μ = ∫z²(1−ρ)dz of the stationary solution (lower branch stable)")
def stationary_flow_scene(p, ctx):
    delta = check_range("delta", p["delta"], 0.5, math.inf, low_inclusive=False,
                        why="no stationary flow exists for δ ≤ ½")
    h = check_positive("h", p["h"])
    dz = check_positive("dz", p["dz"])
    t_end = check_positive("t_end", p["t_end"])
    from ..theory import stationary_profiles

    profiles = [s for s in stationary_profiles(delta, h)]
    stable = [s for s in profiles if _get(s, "stable")]
    if not stable:
        raise ParameterError(
            f"h={h:g} has no stationary flow at delta={delta:g} (h must exceed the existence "
            f"thickness h_s(δ), Eq. hmin)")
    J_th = float(_get(stable[0], "flux_over_mu"))
    rho0_th = float(_get(stable[0], "rho_surface"))
    info = run_info(ctx.scene_name, p)
    J, rho0, final, track = relax_layer(delta, h, dz, t_end, solver=p["solver"], dt=p["dt"],
                                        tol=p["tol"], quiet=ctx.quiet, storage=_storage(ctx), info=info,
                                        ctx=ctx)
    # relaxation error: change of J over the last fifth of the run
    Js = [j for t, j in track if t >= 0.8 * t_end]
    relax_err = (max(Js) - min(Js)) if len(Js) > 1 else math.inf
    result = {"flux_over_mu": J, "rho_surface": rho0, "flux_over_mu_theory": J_th,
              "rho_surface_theory": rho0_th, "relaxation_error": relax_err}
    if p["refine"]:
        J2, rho02, final2, track2 = relax_layer(delta, h, dz / 2, t_end, solver=p["solver"],
                                                dt=p["dt"] / 4, tol=p["tol"] / 4)
        result.update(flux_over_mu=J2, rho_surface=rho02, flux_over_mu_coarse=J,
                      rho_surface_coarse=rho0,
                      error_estimate=abs(J2 - J) + relax_err,
                      rho_surface_error_estimate=abs(rho02 - rho0) + relax_err)
        final = final2
    else:
        result.update(error_estimate=relax_err, rho_surface_error_estimate=relax_err)
    result["error_vs_theory"] = abs(result["flux_over_mu"] - J_th)
    def draw(fig, axes):
        a1, a2 = axes
        a1.plot(final.data, final.grid.axes_coords[0], label="relaxed (py-pde)")
        for s in profiles:
            a1.plot(_get(s, "rho"), _get(s, "z"), "--" if _get(s, "stable") else ":",
                    label=("stable" if _get(s, "stable") else "unstable") + " stationary solution")
        a1.set(xlabel="ρ", ylabel="z", title=f"δ={delta:g}, h={h:g}")
        a1.legend(fontsize=7)
        t, j = zip(*track) if track else ([], [])
        a2.plot(t, j, label="J/μ(t)")
        a2.axhline(J_th, color="k", ls="--", label="theory (lower branch)")
        a2.set(xlabel="t", ylabel="J/μ")
        a2.legend(fontsize=7)

    ctx.save_figure("stationary_flow.png", draw, ncols=2, figsize=(9, 3.4))
    return result


def _get(obj, key):
    """Field of a stationary-profile record (dict or attribute object)."""
    return obj[key] if isinstance(obj, dict) else getattr(obj, key)
