"""One line of meaning for every scene parameter that the shared glossary
(:data:`pde_granular.scenes.registry.PARAMETER_GLOSSARY`) does not cover, or covers with
a meaning that is not this scene's: ``SCENE_PARAMETER_HELP[scene][parameter]``.

Units: lengths in grain sizes l and times in τ (the paper's scaled units). The registry
merges this table with the scene decorator's own ``parameter_help=`` (which wins) and
the glossary (:func:`pde_granular.scenes.registry.parameter_meanings`);
``tests/test_cli.py`` fails if any parameter of any registered scene has no meaning.
This module imports nothing, so ``pde-granular list SCENE`` stays cheap.
"""

from __future__ import annotations

__all__ = ["SCENE_PARAMETER_HELP"]

# --- shared by the scenes of one model ------------------------------------------------------

#: the A–h system of the shallow chute (Eqs. A1, conser, beta)
_CHUTE = {
    "delta": "δ0, the slope parameter of the unperturbed layer (Eq. beta: δ = δ0 − β ∂x h)",
    "h0": "thickness of the static layer before the perturbation (grain sizes)",
    "alpha": "α of the mass flux α h³ A (Eq. conser; α = 0.12 μ)",
    "beta": "β of δ = δ0 − β ∂x h (Eq. beta)",
    "alpha_bar": "ᾱ of the convective term of Eq. (A1) (0: neglected, as in the paper)",
    "L": "length of the chute along x, downhill (grain sizes)",
    "dx": "grid spacing along the chute (grain sizes)",
    "dt": "time step of the fused Euler step (capped at 0.9·dx²/(2·dim); halved if the "
    "advective CFL check fails)",
    "x0": "position of the triggering perturbation along the chute (grain sizes)",
    "bump": "height of the Gaussian bump of the amplitude A that triggers the avalanche",
    "bump_width": "width of that bump of A (grain sizes)",
    "level": "level of A that marks the edges (uphill/downhill fronts) of the fluidized region",
    "v_min": "a rear edge climbing slower than this (or than 3× its fit error) counts as not "
    "moving uphill (grain sizes per τ)",
    "window": "length of the window that moves with the rear edge in the front-speed runs "
    "(grain sizes)",
    "accel_tol": "a moving-window run has converged when the front's acceleration is below "
    "this (grain sizes per τ²)",
    "precision": "arithmetic of the fused Euler step: double or single (first-order scheme only)",
    "threads": "numba threads of the fused step ('auto': py-pde's policy, or a number)",
    "deltas": "the δ0 values of the layer at which the scene runs",
}

#: the deep-layer z0–δ model and the rotating drum (Eqs. z0, delta, z00, delta0)
_DEEP = {
    "mu": "friction coefficient μ of the deep-layer flux (paper: 0.2)",
    "beta": "β of δ = ½ + β(tan φ − tan φ̃0) (paper: 3.15)",
    "convection": "the convective term of the z0 equation: G1 (Eq. G1), definition (G from "
    "the paper's definitions) or none",
    "dt": "fixed outer step of the sub-cycled deep-layer-euler solver (sub-steps inside keep "
    "z0 ≥ 0 and stability)",
    "sample_interval": "time between samples of the trackers (z0(0, t), fronts)",
}

#: the rotating drum (Sec. IV C)
_DRUM = dict(
    _DEEP,
    s0="half-length s0 of the drum's free surface (grain sizes; paper: 100)",
    zeta0="steepness ζ0 of the wall layers ζ = tanh(ζ0(s0 − |s|))",
    dx="grid spacing along the free surface s (grain sizes)",
    regularization="r(s) of the −r(s)δ term: walls (r = 1 − ζ, near the walls only), "
    "printed (r = ζ, as printed in the paper) or none",
    noise="amplitude of the additive noise on z0 (0: none; drawn from seed, per step)",
    avalanche_threshold="z0 level above which the drum's tracker counts an avalanche",
    discard_fraction="fraction of the run discarded (transient) before periods and means",
    init="initial state: theory (the steady profile of Eq. jj) or rest (δ = 0.9, tiny z0)",
    omega="rotation rate Ω of the drum (per τ; paper: 0.004–0.005)",
)

#: the Couette cell with the boundary stress ODE (Sec. V A)
_COUETTE = {
    "W": "scaled pulling speed W of the spring that drives the plate",
    "S0": "S0 = φ1/√(φ2² − φ1²) of the model's δ(S)",
    "Gamma": "spring stiffness Γ = γη of the plate law Ṡ = Γ(W − V(0))",
    "eta": "background fluidization source η (0: the paper's model)",
    "L": "depth of the granular layer below the plate (grain sizes; 0: where the stationary "
    "1 − ρ falls to 1e-8, at least 6/√Γ)",
    "dz": "grid spacing across the layer (grain sizes)",
    "sample": "time between samples of the stress S and the plate speed V(0) (τ)",
    "transient": "discarded before the stick-slip analysis: ≤ 1 a fraction of the run, > 1 "
    "a time (τ)",
    "dt": "fixed time step of an explicit solver (0: 0.4 dz²; checked against the stability limit)",
    "S_init": "initial stress S of the plate (init='solid')",
    "form": "state variable of the model: u = 1 − ρ, log (w = ln(1 − ρ)) or auto (log for "
    "the SciPy solvers, u otherwise)",
    "W_min": "smallest pulling speed W of the sweep",
    "W_max": "largest pulling speed W of the sweep",
    "W_step": "step of the sweep in W",
    "t_end": "length of the run at each W (τ)",
}

#: the full order-parameter chute with a free surface (Sec. III)
_FREE_SURFACE = {
    "delta": "δ0, the slope parameter of the unperturbed layer",
    "mu": "μ = g sin φ/η of the flux J = μ ∫ (h − ζ)²(1 − ρ) dζ (α = 0.12 μ in the A–h reduction)",
    "beta": "β of δ = δ0 − β ∂x h",
    "nz": "cells across the depth (the mapped coordinate ξ = ζ/h)",
    "dx": "grid spacing along the chute (grain sizes)",
    "h0": "thickness of the static layer before the perturbation (grain sizes)",
    "h": "thickness of the uniform layer (grain sizes)",
    "L": "length of the chute along x (grain sizes)",
    "x0": "position of the triggering bump along the chute (grain sizes)",
    "bump": "height of the bump of the mode amplitude that triggers the avalanche",
    "bump_width": "width of that bump (grain sizes)",
    "level": "level of the mode amplitude A that marks the edges of the fluidized region",
    "v_min": "a rear edge climbing slower than this counts as not moving uphill (grain "
    "sizes per τ)",
    "ah_dt": "time step of the A–h comparison runs (capped at 0.9 dx²/(2·dim))",
    "convection": "1: add the advection v·∇ρ of Eq. (op-eq1a) to the full model; 0: without",
}

# --- per scene ------------------------------------------------------------------------------

_AVALANCHE_1D = dict(
    _CHUTE,
    t_end="length of the fixed-length run (τ)",
    speed_t_max="cap of the moving-window runs that measure the front speed (τ)",
)

_AVALANCHE_2D = dict(
    _CHUTE,
    preset="the paper's case: triangular (Fig. 4, δ0 = 1.2, h0 = 3) or uphill (Fig. 5, "
    "δ0 = 1.07, h0 = 5.5)",
    alpha="α of the mass flux α h³ A (None: the preset's)",
    beta="β of δ = δ0 − β ∂x h (None: the preset's)",
    delta="δ0 of the unperturbed layer (None: the preset's)",
    h0="thickness of the static layer (None: the preset's; grain sizes)",
    t_end="end time of the run (None: the preset's; τ)",
    Lx="length of the chute along x (None: the preset's; grain sizes)",
    Ly="periodic width of the chute across the slope, y (grain sizes)",
    Nx="cells along x (None: Lx · cells_per_l)",
    Ny="cells along y (None: Ly · cells_per_l)",
    cells_per_l="cells per unit length where Nx, Ny are not given (paper: 3)",
    dt="time step (None: the preset's step scaled with the cell size; capped at "
    "0.9·dx²/4, halved if the advective CFL check fails)",
)

_OPENING_ANGLE = dict(
    _CHUTE,
    deltas="the δ0 values at which the opening angle ψ of the track is measured",
    Lx="length of the chute along x (grain sizes)",
    Ly="periodic width of the chute across the slope, y (grain sizes)",
    Nx="cells along x",
    Ny="cells along y",
)

_TRANSITION_LINE = dict(
    _CHUTE,
    preset="the paper's figure: stab (Fig. stab: β = 0.25, α = 0.05) or fig8 (Fig. 8: "
    "β = 3.15, α = 0.025); empty parameters take its values",
    deltas="the δ0 values at which the transition thickness is bisected ([]: the preset's)",
    alpha="α of the mass flux α h³ A (None: the preset's)",
    beta="β of δ = δ0 − β ∂x h (None: the preset's)",
    bump="height of the triggering bump of A (None: the preset's)",
    bump_width="width of the triggering bump (None: the preset's; grain sizes)",
    check_bump="bump height of the 'perturbation' check (None: the preset's)",
    check_bump_width="bump width of the 'perturbation' check (None: the preset's)",
    bisect="largest number of bisection steps per δ0",
    h_tol="the bisection stops at this relative half-width of the h0 bracket",
    check_h_tol="relative half-width the check bisections go to",
    step="factor by which h0 is stepped from the α → 0 line until the change is bracketed",
    h_max_factor="upper end of the search, h_max_factor × the α → 0 line, where there is no "
    "h_c (δ0 ≤ 1)",
    L="length of the chute of the fixed-length runs (decide='fixed'; grain sizes)",
    t_end="length of each run (decide='deceleration': its cap; τ)",
    check_deltas="the δ0 values at which the checks are run ([]: the preset's)",
    checks="the checks, joined by '+': resolution (dx/2, dt/2), perturbation (another "
    "bump), duration (1.5 t_end)",
    trigger="the perturbation: bump (a Gaussian of A) or front (the layer below x0 fluidized)",
    bvp="1: also the existence limit of the uphill front (travelling-wave BVP)",
    bvp_deltas="further δ0 values of that existence limit",
    decide="how a run is called uphill: deceleration (moving window, until decided) or "
    "fixed (rear-edge speed at t_end)",
    window="length of the moving window (None: the preset's; grain sizes)",
    alpha0_check="1: compare with the α → 0 line of Eq. (int6)",
)

_VELOCITY_GAP = dict(
    _CHUTE,
    deltas="the δ0 values of the measured front speeds V(δ0) (Fig. 9)",
    t_end="cap of each moving-window run (τ)",
    delta_tol="tolerance in δ0 of the bisected threshold δ_thr",
)

_WORK_PRECISION_CHUTE = dict(
    _CHUTE,
    dxs="grid spacings of the points (grain sizes)",
    schemes="spatial schemes run at each dx",
    dt_per_dx="time step per grid spacing: dt = dt_per_dx·dx (capped at 0.9 dx²/2)",
    t_end="cap of each moving-window run (τ)",
    scheme="accepted as in every chute scene; unused (all of schemes are run)",
)

_CHUTE_FLUX = dict(
    _CHUTE,
    J="influx J = α h³ A fed through the top face x = 0",
    N="cells along the chute",
    h0="initial thickness of the layer (grain sizes)",
    source="small constant source of A (plays the role of weak noise)",
    sweep="run the sweep in J (up from J_min to J_max, then down) instead of one J",
    J_min="smallest J of the sweep",
    J_max="largest J of the sweep",
    n_J="number of J values of the sweep",
    t_per_J="run time at each J of the sweep (τ)",
    T0_law_J="small fluxes J at which the avalanche period T0(J) is measured (T0 ∝ J^−k)",
    T0_law_intervals="avalanche intervals to see after the start-up one at each of those J",
    T0_law_t_max="cap of each of those runs (τ)",
)

_DEEP_AVALANCHE = dict(
    _DEEP,
    delta0="initial slope parameter δ0 of the layer (½ < δ0 < 1: metastable)",
    L="length of the deep layer along x (grain sizes)",
    dx="grid spacing along x (grain sizes)",
    bump_x="position of the triggering bump of z0 (grain sizes)",
    bump_amplitude="height of the triggering bump of the fluidized depth z0 (grain sizes)",
    bump_width="width of the triggering bump (grain sizes)",
    z0_background="fluidized depth z0 of the unperturbed layer (grain sizes)",
    front_level="level of z0 that marks the fronts (grain sizes)",
    fit_after="fraction of the run before the front speeds are fitted",
    n_profiles="number of stored profiles",
    check_dx_factor="the error check reruns at check_dx_factor·dx",
    trend_spacing="fraction of t_end between the samples of the wake extrapolation",
)

_DRUM_SCENE = dict(
    _DRUM,
    check_dx_factor="the check runs are on check_dx_factor·dx and check_dx_factor²·dx",
)

_DRUM_HYSTERESIS = dict(
    _DRUM,
    omega_min="smallest rotation rate Ω of the sweep",
    omega_max="largest rotation rate Ω of the sweep",
    n_omega="number of Ω values (up, then down)",
    t_end="run time at each Ω (τ)",
)

_DRUM_PROFILE = dict(
    _DRUM,
    omegas="rotation rates Ω whose runs are classified (the paper's avalanching ones)",
    omegas_steady="rotation rates Ω expected to flow steadily (profiles compared)",
    t_end="run time at each Ω (τ)",
    check_dx_factor="the check runs are on check_dx_factor·dx and check_dx_factor²·dx",
    hopf="also compute the Hopf threshold Ω_H of the steady flow (regularization='walls')",
)

_DRUM_TIMESERIES = dict(
    _DRUM,
    omegas="rotation rates Ω, one run each",
    t_end="run time at each Ω (τ)",
    check_dt_factor="the error check reruns with the outer step dt·check_dt_factor",
)

_WORK_PRECISION_DRUM = dict(
    _DRUM,
    s0="half-length s0 of the drum's free surface (grain sizes)",
    dxs="grid spacings of the points (grain sizes)",
    safeties="sub-step safety factors of the deep-layer-euler solver",
    t_end="run time of each point (τ)",
    dt="outer step of the deep-layer-euler solver (and the first step of the SciPy run)",
    scipy="also a point with SciPy's BDF through py-pde",
)

_DRUM_BRANCH = dict(
    _DRUM,
    dx="coarsest grid of the refinement of Ω_c (dx, dx/2, dx/4; grain sizes)",
    dx_detect="grid on which the branch is continued and its Hopf points detected",
    levels="number of grids of the refinement (each halves dx)",
    omega_start="rotation rate Ω at which the continuation starts",
    omega_min="the continuation stops below this Ω",
    s0_scan="half-lengths s0 of the Ω_c(s0) scan",
    zeta0_scan="wall-layer steepnesses ζ0 of the Ω_c(ζ0) scan (at s0)",
)

_COUETTE_SCENE = dict(
    _COUETTE,
    init="initial state: solid (ρ = 1, stress S_init) or stationary (the stationary state at W)",
    error_run="also run on dz/2 and 2·dz for the error estimate",
    t_end="end time of the run (τ)",
)

_COUETTE_SWEEP = dict(
    _COUETTE,
    S_init="initial stress S of the plate at the first W of the up sweep (solid layer)",
    L="depth of the granular layer (grain sizes; 0: where the stationary 1 − ρ at W_max "
    "falls to 1e-8, at least 6/√Γ)",
)

_COUETTE_BRANCH = dict(
    _COUETTE,
    L="depth of the granular layer (grain sizes)",
    dz="coarsest grid of the refinement (dz, dz/2, ...; grain sizes)",
    levels="number of grids of the refinement (each halves dz)",
    W_start="pulling speed W at which the continuation starts (stable sliding)",
    W_min="the continuation stops below this W",
    L_factor="the depth check: W_H again at L·L_factor",
    orbit_dz="coarsest grid of the periodic-orbit continuation",
    orbit_levels="orbit grids orbit_dz, orbit_dz/2, ... (0: no orbits)",
    orbit_rtol="integration tolerance of the shooting",
    orbit_checks="also the checks of the orbit fold (rtol/10, L·L_factor)",
    orbit_period_method_dz="orbit grids finer than this find the fold at fixed periods by "
    "Newton–Krylov",
)

_WORK_PRECISION_COUETTE = dict(
    _COUETTE,
    L="depth of the granular layer (grain sizes)",
    t_end="run time of each point (τ)",
    rtol="relative tolerance of the adaptive solvers",
    dzs="grid spacings of the points (grain sizes)",
    explicit_dzs="grid spacings at which the explicit solvers run (t_end/(0.4 dz²) steps)",
    solvers="solvers of the points (scipy-continuous-BDF, ..., newton: the steady state directly)",
)

_SHEAR_3D = {
    "L": "half gap width: the plates are at y = 0 and y = −2L (grain sizes)",
    "c0": "P = c0·g·L, the pressure of the Janssen saturation (c0 > 1)",
    "sigma_xy": "the shear stress σxy, set by the wall speed",
    "phi0": "tangent of the dynamic repose angle",
    "phi1": "tangent of the static repose angle (> phi0)",
    "g": "gravity (sets the stress unit)",
    "dz": "grid spacing across the gap, along y (grain sizes)",
    "t_end": "end time of the relaxation (τ)",
    "u_fit_min": "lower end of the fitted tail 1 − ρ",
    "u_fit_max": "upper end of the fitted tail 1 − ρ (linear regime, 1 − ρ ≪ 1)",
}

_FRONT = {
    "delta": "δ of Eq. (op-eq1a): the front moves at V = (1 − 2δ)/√2",
    "L": "length of the 1D domain (grain sizes)",
    "dz": "grid spacing (grain sizes)",
    "t_end": "end time of the run (τ)",
    "dt": "fixed time step (0: the model's stable limit; checked against it)",
    "tol": "tolerance of the adaptive solvers (runge-kutta, scipy)",
    "refine": "also run at dz/2 and dz/4: the discretisation error by Richardson",
}

_STATIONARY_FLOW = {
    "delta": "δ of the layer (stationary flows exist for δ > ½)",
    "h": "thickness of the layer (grain sizes)",
    "dz": "grid spacing across the layer (grain sizes)",
    "t_end": "shortest run (τ): it runs on until relaxed",
    "t_max": "cap of the run length (per run; τ)",
    "relax_frac": "remaining relaxation allowed, as a fraction of the grid error",
    "initial": "initial state: fluid, solid or mode (the most dangerous mode)",
    "dt": "fixed time step (0: the model's stable limit; checked against it)",
    "tol": "tolerance of the adaptive solvers (runge-kutta, scipy)",
    "refine": "continue on dz/2 from the relaxed state: the grid error",
}

_WORK_PRECISION_OP = dict(
    _FRONT,
    tol="tolerance of the adaptive solvers (runge-kutta, scipy) at dz = 1; a point at dz "
    "uses tol·dz²",
    dzs="grid spacings of the points (grain sizes)",
    solvers="solvers of the points (euler, runge-kutta, scipy)",
)

_FREE_SURFACE_FLOW = dict(
    _FREE_SURFACE,
    delta="δ of the uniform layer (stationary flows exist for δ > ½)",
    nz="cells across the depth of the finest of the runs (nz, 2nz, 4nz)",
    t_chunk="the relaxation is checked after every chunk of this length (τ)",
    t_end="cap of the relaxation (τ)",
    tol="relaxed when J and ρ(0) change by at most this (relative) over a chunk",
    start="initial state: fluid, solid or auto (solid where the solid layer is unstable)",
    amplitude="1 − ρ = amplitude·sin(πξ/2) of the solid start (unused by the fluid start)",
)

_FREE_SURFACE_AVALANCHE_1D = dict(
    _FREE_SURFACE,
    t_end="length of the run (τ)",
    scheme="h flux and time step of the full model: central-donor-cell or second-order",
)

_FREE_SURFACE_AVALANCHE_3D = dict(
    _FREE_SURFACE,
    tri_delta="δ0 of the triangular avalanche",
    tri_h0="static thickness of the triangular avalanche (grain sizes)",
    up_delta="δ0 of the uphill avalanche",
    up_h0="static thickness of the uphill avalanche (grain sizes)",
    Lx="chute length of the triangular case (grain sizes)",
    Ly="periodic width of the triangular case (grain sizes)",
    t_end="run time of the triangular case (τ)",
    up_Lx="chute length of the uphill case (grain sizes)",
    up_Ly="periodic width of the uphill case (grain sizes)",
    up_t_end="run time of the uphill case (τ)",
    refine="1: also at (dx/2, 2nz) for the error estimate; 0: one resolution (undetermined)",
    scheme="h flux and time step of the full model: central-donor-cell or second-order",
)

_FREE_SURFACE_TRANSITION = dict(
    _FREE_SURFACE,
    deltas="the δ0 values at which the transition thickness is bisected",
    ah_alpha="α of the A–h runs beside the full model",
    t_end="length of each run (τ)",
    h_tol="the bisection stops at this relative half-width of the h0 bracket",
    check_delta="δ0 at which the resolution and run-time checks are measured (0: none)",
    h_max_factor="upper end of the search, h_max_factor × the α → 0 line",
)

_WORK_PRECISION_FREE_SURFACE = dict(
    _FREE_SURFACE,
    delta="δ of the uniform layer of the relaxation points",
    nzs="cells across the depth of the relaxation points",
    t_end="relaxation time of each point (τ)",
    wave_nxs="x columns of the h-wave runs",
    wave_nz="ξ cells of the h-wave runs",
    wave_L="periodic length of the h wave (grain sizes)",
    wave_amplitude="h-wave amplitude (grain sizes)",
    wave_t_end="h-wave run time, before it steepens (τ)",
)

SCENE_PARAMETER_HELP: dict[str, dict[str, str]] = {
    "avalanche-1d": _AVALANCHE_1D,
    "avalanche-2d": _AVALANCHE_2D,
    "opening-angle": _OPENING_ANGLE,
    "transition-line": _TRANSITION_LINE,
    "transition-line-fig8": _TRANSITION_LINE,
    "velocity-gap": _VELOCITY_GAP,
    "work-precision-chute": _WORK_PRECISION_CHUTE,
    "chute-flux": _CHUTE_FLUX,
    "chute-branch": {
        "delta": "δ of the uniform layer",
        "n": "cells across the layer of the coarsest grid",
        "levels": "grids n, 2n, 4n, ... (the order is measured from three)",
        "h_start": "thickness at which the continuation starts (0: twice h_s)",
        "h_check": "thickness of the stability check (0: automatic)",
    },
    "deep-avalanche": _DEEP_AVALANCHE,
    "drum": _DRUM_SCENE,
    "drum-hysteresis": _DRUM_HYSTERESIS,
    "drum-profile": _DRUM_PROFILE,
    "drum-timeseries": _DRUM_TIMESERIES,
    "drum-branch": _DRUM_BRANCH,
    "work-precision-drum": _WORK_PRECISION_DRUM,
    "couette": _COUETTE_SCENE,
    "couette-bifurcation": _COUETTE_SWEEP,
    "couette-stress": _COUETTE_SWEEP,
    "couette-branch": _COUETTE_BRANCH,
    "work-precision-couette": _WORK_PRECISION_COUETTE,
    "shear-3d": _SHEAR_3D,
    "front": _FRONT,
    "stationary-flow": _STATIONARY_FLOW,
    "work-precision-order-parameter": _WORK_PRECISION_OP,
    "flux-thickness": {
        "deltas": "the δ values of the flux–thickness curves",
        "h_max": "largest thickness shown (grain sizes)",
        "n": "points per curve",
        "n_fold": "points on the fold line",
        "n_envelope": "points on the envelope",
    },
    "stability-diagram": {
        "delta_max": "upper end of the δ axis",
        "n_delta": "points on the δ axis",
        "check_deltas": "δ values at which h_s is checked against an independent quadrature",
    },
    "velocity-profile": {
        "delta": "δ of the first deep-layer velocity profile (½ < δ < 1)",
        "delta2": "δ of the second profile (½ < δ < 1)",
        "dz": "grid spacing of the profiles (grain sizes)",
    },
    "free-surface-flow": _FREE_SURFACE_FLOW,
    "free-surface-avalanche-1d": _FREE_SURFACE_AVALANCHE_1D,
    "free-surface-avalanche-3d": _FREE_SURFACE_AVALANCHE_3D,
    "free-surface-transition-line": _FREE_SURFACE_TRANSITION,
    "work-precision-free-surface": _WORK_PRECISION_FREE_SURFACE,
}
