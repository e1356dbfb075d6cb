"""Flow in a rotating drum: the z0–δ system on −s0 < s < s0 with rotation Ω.

Sec. IV C of Aranson & Tsimring, PRE 65, 061303 (2002); see :class:`RotatingDrumPDE`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from pde import CartesianGrid, FieldCollection, ScalarField

from .closures import flux_f
from .deep_layer import DeepLayerPDE, clip_negative
from .errors import ParameterError, check_positive, check_range

__all__ = ["RotatingDrumPDE", "REGULARIZATION_FORMS", "counter_normal"]

#: wall regularization forms: 'walls' −(1−ζ)δ (NOTES.md item 2, default), 'printed' −ζδ
REGULARIZATION_FORMS = {"walls": 0, "printed": 1, "none": 2}


# --- reproducible noise: a counter-based generator -------------------------------------
# ξ(seed, n, i) is a standard normal number that depends only on the seed, the step index
# n = round(t/dt) and the cell index i (splitmix64 hash + Box–Muller). A run resumed at any
# step therefore draws exactly the numbers the uninterrupted run would have drawn.
@numba.njit(cache=True)
def _splitmix64(x):
    x = (x + np.uint64(0x9E3779B97F4A7C15)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    z = x
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True)
def counter_normal(seed, n, i):
    """Standard normal number determined by (seed, n, i) alone (splitmix64 + Box–Muller)."""
    key = _splitmix64(np.uint64(seed) * np.uint64(0x100000001B3) + np.uint64(n))
    h1 = _splitmix64(key ^ (np.uint64(2 * i + 1) * np.uint64(0xD6E8FEB86659FD93)))
    h2 = _splitmix64(h1 ^ np.uint64(0xA5A5A5A5A5A5A5A5))
    u1 = (float(h1 >> np.uint64(11)) + 0.5) / 9007199254740992.0  # (0, 1)
    u2 = float(h2 >> np.uint64(11)) / 9007199254740992.0  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@numba.njit(cache=True)
def _drum_noise(z0, t, dt, amp, seed):
    """z0_i ← |z0_i + amp √dt ξ(seed, n, i)| with n = round(t/dt) (reflecting at 0)."""
    n = np.int64(round(t / dt))
    s = amp * math.sqrt(dt)
    for i in range(z0.size):
        z0[i] = abs(z0[i] + s * counter_normal(seed, n, i))


class RotatingDrumPDE(DeepLayerPDE):
    r"""Rotating drum: fluidized depth z0(s, t) and slope parameter δ(s, t), |s| < s0.

    Eqs. (z00) and (delta0) of Sec. IV C with the wall regularization:

    .. math::
        \partial_t z_0 &= \partial_s^2 z_0 + F(z_0, \delta) - \bar v\,\partial_s z_0,
            \qquad \bar v = \mu G(z_0) \\
        \partial_t \delta &= \Omega + \partial_s^2 J - r(s)\,\delta,
            \qquad J = \frac{\mu\beta}{3} f(z_0)

    with z0 = 0 at the walls s = ±s0 (so J = 0 there: no mass flux through the walls),
    F of Eq. (F1), G of Eq. (G1) (``convection="G1"``, default; ``"definition"``: G from
    the paper's definitions, NOTES.md item 4; ``"none"``), f(z0) = z0(z0² + 2π²) of
    Eq. (ff) and ζ(s) = tanh(ζ0 (s0 − |s|)). The regularization r(s) is selectable:
    ``"walls"`` (default, NOTES.md item 2) r = 1 − ζ(s), acting only near the walls;
    ``"printed"`` r = ζ(s) as printed in the paper (acts in the bulk and swamps Ω);
    ``"none"``. In the steady bulk J = Ω(s0² − s²)/2 (Eq. jj), see
    :func:`pde_granular.theory.drum.steady_drum_profile`.

    Optional noise (``noise`` > 0): after every step z0_i ← |z0_i + noise·√dt·ξ| with
    ξ(seed, n, i) a standard normal number that depends only on ``seed``, the step index
    n = round(t/``noise_dt``) and the cell (counter-based generator) — a resumed run
    draws the same numbers as the uninterrupted one. Needs a fixed time step equal to
    ``noise_dt``. The reflection at 0 keeps z0 ≥ 0.

    Numerics as :class:`~pde_granular.deep_layer.DeepLayerPDE` (flux form for δ,
    upwind convection, z0 ≥ 0 for dt ≤ :meth:`max_dt`); the grid is built by
    :meth:`make_grid`. Fields (``field_names``): ``z0``, ``delta``.
    """

    field_names = ("z0", "delta")

    def __init__(self, omega: float = 0.004, mu: float = 0.2, beta: float = 3.15, *,
                 s0: float = 100.0, zeta0: float = 0.2, regularization: str = "walls",
                 convection: str = "G1", noise: float = 0.0, seed: int = 0,
                 noise_dt: float | None = None):
        super().__init__(mu=mu, beta=beta, convection=convection, bc="neumann")
        self.omega = check_range("omega", omega, 0.0, 1.0, low_inclusive=False,
                                 why="rotation rate Ω must be positive and small")
        self.s0 = check_positive("s0", s0)
        self.zeta0 = check_positive("zeta0", zeta0)
        if regularization not in REGULARIZATION_FORMS:
            raise ParameterError(f"regularization={regularization!r} must be one of "
                                 f"{', '.join(REGULARIZATION_FORMS)}")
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
        self._store_spec(omega=self.omega, mu=self.mu, beta=self.beta, s0=self.s0,
                         zeta0=self.zeta0, regularization=regularization,
                         convection=convection, noise=self.noise, seed=self.seed,
                         noise_dt=noise_dt)

    @property
    def _bc_code(self) -> int:
        return 2  # Dirichlet z0 = 0 on the walls

    @property
    def expression(self) -> str:
        g = {"G1": "G1(z0)", "definition": "G_def(z0)", "none": "0"}[self.convection]
        r = {"walls": "(1 - zeta(s))", "printed": "zeta(s)", "none": "0"}[self.regularization]
        return (f"d_t z0 = lap(z0) + F(z0, delta) - {self.mu:g}*{g}*d_s z0; "
                f"d_t delta = {self.omega:g} + lap({self.mu * self.beta / 3:g}*z0*(z0^2+2 pi^2))"
                f" - {r}*delta; zeta = tanh({self.zeta0:g}*({self.s0:g} - |s|)); z0(±{self.s0:g}) = 0")

    # -- grid, states -----------------------------------------------------------------
    def make_grid(self, dx: float) -> CartesianGrid:  # type: ignore[override]
        """Cell-centred grid on [−s0, s0] with spacing close to `dx`."""
        dx = check_positive("dx", dx)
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

    def initial_state(self, grid: CartesianGrid, *, delta: float = 0.9,  # type: ignore[override]
                      z0: float = 1e-3) -> FieldCollection:
        """Uniform slope `delta` and a small fluidized depth `z0` shaped to vanish at
        the walls (z0 cos(πs/2s0))."""
        check_positive("z0", z0, allow_zero=True)
        s = grid.axes_coords[0]
        prof = z0 * np.cos(0.5 * np.pi * s / self.s0)
        return FieldCollection([ScalarField(grid, prof, label="z0"),
                                ScalarField(grid, np.full_like(s, float(delta)), label="delta")])

    def wall_flux(self, state) -> tuple[float, float]:
        """Mass flux J on the two wall faces (0 by construction: f is odd and the
        ghost value is −z0)."""
        z0 = np.asarray(state[0].data)
        c = self.mu * self.beta / 3.0
        return (0.5 * c * (flux_f(z0[0]) + flux_f(-z0[0])),
                0.5 * c * (flux_f(z0[-1]) + flux_f(-z0[-1])))

    def center_value(self, state) -> float:
        """z0 at the drum centre s = 0 (linear interpolation)."""
        s = state.grid.axes_coords[0]
        return float(np.interp(0.0, s, np.asarray(state[0].data)))

    # -- right-hand side --------------------------------------------------------------
    def _outer_args(self, state):
        return self.omega, self.regularization_rate(state.grid.axes_coords[0])

    def make_post_step_hook(self, state, backend="numba"):
        """Noise (if any), then the z0 ≥ 0 safety net (clipped amount in data[0])."""
        amp = self.noise
        seed = self.seed
        ndt = self.noise_dt if self.noise_dt is not None else 1.0

        def hook(state_data, t, post_step_data):
            if amp > 0.0:
                _drum_noise(state_data[0], t, ndt, amp, seed)
            post_step_data[0] += clip_negative(state_data[0])
            return state_data, post_step_data

        return hook, np.zeros(1)
