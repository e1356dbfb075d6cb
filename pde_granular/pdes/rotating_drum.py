"""Flow in a rotating drum: the z0–δ system on −s0 < s < s0 with rotation Ω.

Sec. IV C of Aranson & Tsimring, PRE 65, 061303 (2002); see :class:`RotatingDrumPDE`.
"""

from __future__ import annotations

import math

import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField

from ..closures import flux_coefficient, flux_f
from ..errors import ParameterError, check_positive, check_range
from ..numerics import deep_layer_kernels as _k
from ..numerics.noise import add_reflected_noise
from .deep_layer import CONVECTION_FORMS, DEFAULT_SPLITTING, DeepLayerPDE

__all__ = ["RotatingDrumPDE", "REGULARIZATION_FORMS", "hopf_threshold"]

#: wall regularization forms: 'walls' −(1−ζ)δ (paper-notes item 2, default), 'printed' −ζδ
REGULARIZATION_FORMS = {"walls": 0, "printed": 1, "none": 2}


class RotatingDrumPDE(DeepLayerPDE):
    r"""Rotating drum: fluidized depth z0(s, t) and slope parameter δ(s, t), |s| < s0.

    Eqs. (z00) and (delta0) of Sec. IV C with the wall regularization:

    .. math::
        \partial_t z_0 &= \partial_s^2 z_0 + F(z_0, \delta) - \bar v\,\partial_s z_0,
            \qquad \bar v = \mu G(z_0) \\
        \partial_t \delta &= \Omega + \partial_s^2 J - r(s)\,\delta,
            \qquad J = \frac{\mu\beta}{3} f(z_0)

    with z0 = 0 at the walls s = ±s0 (so J = 0 there: no mass flux through the walls),
    F of Eq. (F1), G of Eq. (G1), f(z0) = z0(z0² + 2π²) of Eq. (ff) and
    ζ(s) = tanh(ζ0 (s0 − |s|)). In the steady bulk J = Ω(s0² − s²)/2 (Eq. jj), see
    :func:`pde_granular.theory.drum.steady_drum_profile`.

    Parameters:
        omega: rotation rate Ω, in (0, 1) (paper: 0.004–0.005)
        mu: friction coefficient μ > 0 (paper: 0.2)
        beta: β > 0 (paper: 3.15)
        s0: half-length of the free surface (paper: 100)
        zeta0: steepness ζ0 of the wall layers (default 0.2)
        regularization: r(s) of −r(s)δ: ``"walls"`` (default, paper-notes item 2)
            r = 1 − ζ(s), acting only near the walls; ``"printed"`` r = ζ(s) as printed
            in the paper (acts in the bulk and swamps Ω); ``"none"``
        convection: ``"G1"`` (default), ``"definition"`` (paper-notes item 4), ``"none"``
        noise: amplitude of additive noise on z0 (default 0: none). After every step
            z0_i ← |z0_i + noise·√dt·ξ| with ξ(seed, n, i) a standard normal number that
            depends only on ``seed``, the step index n = round(t/``noise_dt``) and the
            cell (:func:`pde_granular.numerics.noise.counter_normal`): a resumed run
            draws the same numbers as the uninterrupted one; the reflection at 0 keeps
            z0 ≥ 0
        seed: non-negative integer seed of the noise
        noise_dt: the fixed time step the noise is drawn for (required when noise > 0)
        bc: boundary condition of z0 at the walls in py-pde's vocabulary; default
            ``{"value": 0}`` on both walls (z0 = 0, so J = 0: no mass flux). δ has no
            condition of its own (its face flux uses z0's ghost cell)
        splitting: ``"lie"`` / ``"strang"`` / ``"forward-backward"``, the sub-step
            scheme of the ``"deep-layer-euler"`` solver (default
            :data:`DEFAULT_SPLITTING`)
        z0_bound: the largest z0 for which :meth:`stable_dt` (plain explicit Euler) is
            computed (default 10)

    Numerics as :class:`~pde_granular.pdes.deep_layer.DeepLayerPDE` (flux form for δ,
    upwind convection, z0 ≥ 0 by the sub-cycled solver). Fields (``field_names``):
    ``z0``, ``delta``. Initial states (``initial_kinds``): ``"rest"`` (default: δ = 0.9,
    z0 = 1e-3 cos(πs/2s0)), ``"theory"`` (the steady profile of Eq. jj).
    """

    field_names = ("z0", "delta")
    initial_kinds = ("rest", "theory")

    def __init__(
        self,
        omega: float = 0.004,
        mu: float = 0.2,
        beta: float = 3.15,
        *,
        s0: float = 100.0,
        zeta0: float = 0.2,
        regularization: str = "walls",
        convection: str = "G1",
        noise: float = 0.0,
        seed: int = 0,
        noise_dt: float | None = None,
        bc="default",
        splitting: str = DEFAULT_SPLITTING,
        z0_bound: float = 10.0,
    ):
        """Drum model; the parameters are documented on the class."""
        super().__init__(
            mu=mu,
            beta=beta,
            convection=convection,
            bc=bc,
            splitting=splitting,
            z0_bound=z0_bound,
        )
        if self._periodic:
            raise ParameterError("bc='periodic' makes no sense for the drum (it has walls)")
        self.omega = check_range(
            "omega",
            omega,
            0.0,
            1.0,
            low_inclusive=False,
            why="rotation rate Ω must be positive and small",
        )
        self.s0 = check_positive("s0", s0)
        self.zeta0 = check_positive("zeta0", zeta0)
        if regularization not in REGULARIZATION_FORMS:
            raise ParameterError(
                f"regularization={regularization!r} must be one of "
                f"{', '.join(REGULARIZATION_FORMS)}"
            )
        self.regularization = regularization
        self.noise = check_positive("noise", noise, allow_zero=True)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
        self.seed = int(seed)
        if self.noise > 0:
            if noise_dt is None:
                raise ParameterError("noise_dt (the fixed time step) is required when noise > 0")
            noise_dt = check_positive("noise_dt", noise_dt)
        self.noise_dt = noise_dt
        self._store_spec(
            omega=self.omega,
            mu=self.mu,
            beta=self.beta,
            s0=self.s0,
            zeta0=self.zeta0,
            regularization=regularization,
            convection=convection,
            noise=self.noise,
            seed=self.seed,
            noise_dt=noise_dt,
            bc=self.bc,
            splitting=self.splitting,
            z0_bound=self.z0_bound,
        )

    @staticmethod
    def _default_bc():
        return {"value": 0.0}

    @property
    def expression(self) -> str:
        g = {"G1": "G1(z0)", "definition": "G_def(z0)", "none": "0"}[self.convection]
        r = {"walls": "(1 - zeta(s))", "printed": "zeta(s)", "none": "0"}[self.regularization]
        return (
            f"d_t z0 = lap(z0) + F(z0, delta) - {self.mu:g}*{g}*d_s z0; "
            f"d_t delta = {self.omega:g} + lap({self.mu * self.beta / 3:g}*z0*(z0^2+2 pi^2))"
            f" - {r}*delta; zeta = tanh({self.zeta0:g}*({self.s0:g} - |s|)); bc(z0) {self.bc}"
        )

    # -- grid, states -----------------------------------------------------------------
    def make_grid(self, *, L: float | None = None, dx: float = 1.0) -> CartesianGrid:
        """Cell-centred grid on [−s0, s0] with spacing close to `dx` (at least 8 cells).
        `L`, if given, must be the drum's length 2 s0."""
        dx = check_positive("dx", dx)
        if L is not None and not math.isclose(L, 2 * self.s0):
            raise ParameterError(f"L={L:g} must be the drum's length 2 s0 = {2 * self.s0:g}")
        n = max(int(round(2 * self.s0 / dx)), 8)
        return CartesianGrid([[-self.s0, self.s0]], n)

    def regularization_rate(self, s: np.ndarray) -> np.ndarray:
        """r(s) of the regularization term −r(s)δ."""
        zeta = np.tanh(self.zeta0 * (self.s0 - np.abs(s)))
        if self.regularization == "walls":
            return 1.0 - zeta
        if self.regularization == "printed":
            return zeta
        return np.zeros_like(s)

    def initial_state(self, grid: CartesianGrid, kind: str = "rest", **options) -> FieldCollection:
        """Initial state of `kind` on `grid`.

        ``"rest"`` (default): uniform slope ``delta`` (0.9) and a small fluidized depth
        ``z0`` (1e-3) shaped to vanish at the walls, z0 cos(πs/2s0).
        ``"theory"``: the steady profile of Eq. (jj) with the full f
        (:func:`pde_granular.theory.drum.steady_drum_profile`) and δ from F(z0, δ) = 0
        (clipped to [0, 1.5]); no options.
        """
        if kind not in self.initial_kinds:
            raise ParameterError(f"kind={kind!r} must be one of {', '.join(self.initial_kinds)}")
        allowed = {"delta", "z0"} if kind == "rest" else set()
        unknown = set(options) - allowed
        if unknown:
            raise ParameterError(
                f"unknown options {sorted(unknown)} for kind {kind!r} (allowed: {sorted(allowed)})"
            )
        s = grid.axes_coords[0]
        if kind == "theory":
            from ..theory.drum import steady_delta, steady_drum_profile

            prof = steady_drum_profile(s, self.omega, self.s0, self.mu, self.beta)
            delta = np.clip(steady_delta(np.maximum(prof, 1e-12)), 0.0, 1.5)
        else:
            z0 = options.get("z0", 1e-3)
            check_positive("z0", z0, allow_zero=True)
            prof = z0 * np.cos(0.5 * np.pi * s / self.s0)
            delta = np.full_like(s, float(options.get("delta", 0.9)))
        return FieldCollection(
            [
                ScalarField(grid, prof, label="z0"),
                ScalarField(grid, delta, label="delta"),
            ]
        )

    def wall_flux(self, state) -> tuple[float, float]:
        """Mass flux J on the two wall faces (0 by construction: f is odd and the
        ghost value is −z0)."""
        z0 = np.asarray(state[0].data)
        c = float(flux_coefficient(self.mu, self.beta))
        return (
            0.5 * c * (flux_f(z0[0]) + flux_f(-z0[0])),
            0.5 * c * (flux_f(z0[-1]) + flux_f(-z0[-1])),
        )

    def center_value(self, state) -> float:
        """z0 at the drum centre s = 0 (linear interpolation)."""
        s = state.grid.axes_coords[0]
        return float(np.interp(0.0, s, np.asarray(state[0].data)))

    # -- steady states and their linear stability -----------------------------------
    def _discrete_rhs(self, grid):
        """rates(y) of the semi-discrete equations (the compiled kernel of
        :meth:`make_evolution_rate`) for a flat vector y = (z0, δ)."""
        n = grid.shape[0]
        dx = float(grid.discretization[0])
        c = float(flux_coefficient(self.mu, self.beta))
        conv = CONVECTION_FORMS[self.convection]
        lo, lo_val, hi, hi_val = self.bc_codes(grid)
        reg = np.ascontiguousarray(self.regularization_rate(grid.axes_coords[0]), dtype=float)
        out = np.empty((2, n))

        def rates(y):
            _k.rhs_kernel(
                np.ascontiguousarray(y.reshape(2, n)),
                dx,
                self.mu,
                c,
                conv,
                lo,
                lo_val,
                hi,
                hi_val,
                self.omega,
                reg,
                out,
            )
            return out.ravel().copy()

        return rates

    def jacobian(self, state):
        """Sparse Jacobian of the semi-discrete rates at `state` (central differences,
        4 colour groups: rates of cell i depend on z0 at i−1, i, i+1 and on δ at i)."""
        from scipy import sparse

        grid = state.grid
        n = grid.shape[0]
        rates = self._discrete_rhs(grid)
        y = np.concatenate([np.asarray(state[0].data, float), np.asarray(state[1].data, float)])
        rows, cols, vals = [], [], []
        idx = np.arange(n)
        groups = [(0, k) for k in range(3)] + [(1, 0)]
        for field, k in groups:
            members = idx[idx % 3 == k] if field == 0 else idx
            h = 1e-6 * np.maximum(1.0, np.abs(y[field * n + members]))
            yp, ym = y.copy(), y.copy()
            yp[field * n + members] += h
            ym[field * n + members] -= h
            diff = rates(yp) - rates(ym)
            step = np.zeros(n)
            step[members] = 2.0 * h
            for row_field in (0, 1):
                for off in (-1, 0, 1) if field == 0 else (0,):
                    j = idx[(idx % 3 == k) if field == 0 else slice(None)]
                    i = j + off
                    ok = (i >= 0) & (i < n)
                    i, j = i[ok], j[ok]
                    rows.append(row_field * n + i)
                    cols.append(field * n + j)
                    vals.append(diff[row_field * n + i] / step[j])
        return sparse.csr_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
            shape=(2 * n, 2 * n),
        )

    def steady_state(self, state, *, tol: float = 1e-11, max_iter: int = 40):
        """Steady state of the semi-discrete equations (all rates 0) by Newton's method
        from `state`; returns ``(state, info)`` with ``info = {"residual", "iterations",
        "converged"}``. The time stepper's own fixed point differs from it by the
        splitting error of the sub-steps (measured 5e-5 in z0 at dx = 1)."""
        from scipy.sparse.linalg import spsolve

        grid = state.grid
        n = grid.shape[0]
        rates = self._discrete_rhs(grid)
        y = np.concatenate([np.asarray(state[0].data, float), np.asarray(state[1].data, float)])
        res = rates(y)
        norm = float(np.max(np.abs(res)))
        it = 0
        while norm > tol and it < max_iter:
            st = self.initial_state(grid)
            st[0].data[:] = y[:n]
            st[1].data[:] = y[n:]
            step = spsolve(self.jacobian(st).tocsc(), -res)
            lam = 1.0
            while lam > 1e-4:  # damped: accept the first step that lowers the residual
                y_new = y + lam * step
                res_new = rates(y_new)
                n_new = float(np.max(np.abs(res_new)))
                if np.all(np.isfinite(res_new)) and n_new < norm:
                    break
                lam *= 0.5
            else:
                break
            y, res, norm = y_new, res_new, n_new
            it += 1
        out = self.initial_state(grid)
        out[0].data[:] = y[:n]
        out[1].data[:] = y[n:]
        return out, {"residual": norm, "iterations": it, "converged": bool(norm <= tol)}

    def leading_eigenvalues(self, state, k: int = 3) -> np.ndarray:
        """The `k` eigenvalues of largest real part of the Jacobian at `state` (dense
        eigen-decomposition; a steady state is linearly stable iff all Re λ < 0)."""
        ev = np.linalg.eigvals(self.jacobian(state).toarray())
        return ev[np.argsort(-ev.real)][:k]

    # -- right-hand side --------------------------------------------------------------
    def _outer_args(self, state):
        return self.omega, self.regularization_rate(state.grid.axes_coords[0])

    def _noise_args(self):
        return self.noise, (self.noise_dt if self.noise_dt is not None else 1.0), self.seed

    def make_post_step_hook(self, state, backend="numba"):
        """Noise (if any), then the z0 ≥ 0 safety net (clipped amount in data[0]); for
        solvers other than ``deep-layer-euler``, which does both in its compiled loop."""
        amp, ndt, seed = self._noise_args()
        clip_negative = _k.clip_negative

        def hook(state_data, t, post_step_data):
            if amp > 0.0:
                add_reflected_noise(state_data[0], t, ndt, amp, seed)
            post_step_data[0] += clip_negative(state_data[0])
            return state_data, post_step_data

        return hook, np.zeros(1)


def _model_like(eq: RotatingDrumPDE, omega: float) -> RotatingDrumPDE:
    kw = dict(eq.spec()["kwargs"])
    kw.update(omega=float(omega), noise=0.0, noise_dt=None)
    return RotatingDrumPDE(**kw)


def _continue_steady(eq_from, state, eq_to, max_step=0.15, tol=1e-11):
    """Newton continuation of a discrete steady state from eq_from.omega to eq_to.omega in
    relative Ω steps ≤ `max_step`. Returns (state, info) at eq_to.omega."""
    om0, om1 = eq_from.omega, eq_to.omega
    n = max(1, math.ceil(abs(math.log(om1 / om0)) / math.log1p(max_step)))
    info = {"converged": True, "residual": 0.0, "iterations": 0}
    for k in range(1, n + 1):
        om = om0 * (om1 / om0) ** (k / n)
        eq = eq_to if k == n else _model_like(eq_to, om)
        guess = eq.initial_state(state.grid)
        guess[0].data[:] = state[0].data
        guess[1].data[:] = state[1].data
        state, info = eq.steady_state(guess, tol=tol)
        if not info["converged"]:
            info["omega_failed"] = om
            break
    return state, info


def steady_from_theory(eq: RotatingDrumPDE, dx: float, *, tol: float = 1e-11, bvp=None):
    """The discrete steady state on the grid of spacing `dx`: Newton from the SciPy BVP
    solution (:func:`pde_granular.theory.drum.steady_drum_bvp`, or the given `bvp`). Works
    on either side of the Hopf threshold (Newton does not care about stability). The BVP
    is solved directly when Eq. (jj) gives z0(0) ≥ 6 (it converges from that guess for
    deep layers; at small Ω, with z0 ~ 1e-6 near the walls, it often does not): else at
    the Ω where z0(0) = 6 (or 2^k times it), and the branch is continued in Ω to eq.omega
    by Newton in steps ≤ 15 %. Returns (state, info); info["omega_start"] is where the
    branch started."""
    from ..theory.drum import steady_drum_bvp

    grid = eq.make_grid(dx=dx)
    s = grid.axes_coords[0]
    start = eq
    if bvp is None:
        # candidates: Ω itself, then the Ω at which Eq. (jj) gives z0(0) = 6 (the BVP
        # converges from its Eq. (jj) guess for deep enough layers), then doublings
        c = float(flux_coefficient(eq.mu, eq.beta))
        om_deep = 2.0 * c * 6.0 * (36.0 + 2.0 * math.pi**2) / eq.s0**2
        candidates = ([eq.omega] if eq.omega >= om_deep else []) + [
            om_deep * 2.0**k for k in range(6) if om_deep * 2.0**k > eq.omega
        ]
        for om in candidates:
            if om > 1.0:
                break
            try:
                bvp = steady_drum_bvp(
                    om,
                    eq.s0,
                    eq.mu,
                    eq.beta,
                    eq.zeta0,
                    refine=False,
                    regularization=eq.regularization,
                    convection=eq.convection,
                )
                break
            except ParameterError:
                continue
        if bvp is None:
            raise ParameterError(
                f"steady_drum_bvp converged for none of Ω = "
                f"{', '.join(f'{o:.3g}' for o in candidates)}"
            )
        start = eq if om == eq.omega else _model_like(eq, om)
    st = start.initial_state(grid)
    st[0].data[:] = bvp.z0_at(s)
    st[1].data[:] = bvp.delta_at(s)
    st, info = start.steady_state(st, tol=tol)
    if start is not eq and info["converged"]:
        st, info = _continue_steady(start, st, eq, tol=tol)
    info["omega_start"] = start.omega
    return st, info


def hopf_threshold(
    omega_low: float, omega_high: float, *, dx: float = 1.0, rtol: float = 1e-3, **model_kwargs
) -> dict:
    """Rotation rate Ω_H at which the steady drum flow loses stability (the leading
    eigenvalue of the linearized semi-discrete equations crosses Re λ = 0).

    The steady branch is followed down from `omega_high` (stable there) by Newton
    continuation in Ω steps of 15 % until Re λ1 > 0 (at most down to `omega_low`), then
    the crossing is bisected to the relative width `rtol` and interpolated linearly.
    Returns ``{"omega_hopf", "bracket", "growth_low", "growth_high", "frequency"}``
    (Re λ1 at the final bracket ends, |Im λ1| there). Raises ParameterError if the
    branch is unstable at `omega_high` or stable down to `omega_low`.
    """
    lo, hi = float(omega_low), float(omega_high)
    if not 0 < lo < hi:
        raise ParameterError("need 0 < omega_low < omega_high")
    eq_hi = RotatingDrumPDE(omega=hi, **model_kwargs)
    st_hi, info = steady_from_theory(eq_hi, dx)
    if not info["converged"]:
        raise ParameterError(f"no discrete steady state found at omega={hi:g}")
    g_hi = complex(eq_hi.leading_eigenvalues(st_hi, 1)[0])
    if g_hi.real >= 0:
        raise ParameterError(
            f"the steady drum flow is unstable at omega_high={hi:g} (Re λ1 = {g_hi.real:.3g})"
        )
    # walk down
    while True:
        om = hi / 1.15
        if om < lo:
            raise ParameterError(f"the steady drum flow is stable down to omega_low={lo:g}")
        eq = _model_like(eq_hi, om)
        st, info = _continue_steady(eq_hi, st_hi, eq)
        if not info["converged"]:
            raise ParameterError(f"steady branch lost at omega={om:g}")
        g = complex(eq.leading_eigenvalues(st, 1)[0])
        if g.real > 0:
            lo_om, g_lo = om, g
            break
        hi, g_hi, st_hi, eq_hi = om, g, st, eq
    while hi - lo_om > rtol * hi:
        mid = 0.5 * (lo_om + hi)
        eq = _model_like(eq_hi, mid)
        st, info = _continue_steady(eq_hi, st_hi, eq)
        if not info["converged"]:
            raise ParameterError(f"steady branch lost at omega={mid:g}")
        g = complex(eq.leading_eigenvalues(st, 1)[0])
        if g.real > 0:
            lo_om, g_lo = mid, g
        else:
            hi, g_hi, st_hi, eq_hi = mid, g, st, eq
    om = lo_om + (hi - lo_om) * g_lo.real / (g_lo.real - g_hi.real)
    return {
        "omega_hopf": om,
        "bracket": (lo_om, hi),
        "growth_low": g_lo.real,
        "growth_high": g_hi.real,
        "frequency": float(0.5 * (abs(g_lo.imag) + abs(g_hi.imag))),
    }
