"""A tiny model and scene for the infrastructure tests (storage, resume, sweeps, CLI).

ToyReactionPDE: a 1D diffusion–reaction field u(x, t) coupled to a scalar ODE s(t)
carried as a uniform field (the way pde-granular models carry boundary-stress ODEs):

    ∂t u = D ∂x² u + u (1 − u) (u − s) + noise·ξ(x, t)
    ds/dt = k (⟨u⟩ − s)

with no-flux boundaries. ξ is drawn per step from ``step_seed(seed, t)`` (the resume
contract of pde_granular.runner). Importing this module also registers the scene
``infra_toy`` (used by the sweep tests; workers import it via ``--import``).
"""

from __future__ import annotations

import functools
import math

import numba
import numpy as np
import pde

from pde_granular.errors import ParameterError, check_positive
from pde_granular.pdes.base import GranularPDE
from pde_granular.runner import initial_state_or, run_info, simulate, step_seed
from pde_granular.scenes.registry import SCENES, scene


class ToyReactionPDE(GranularPDE):
    """u_t = D u_xx + u(1-u)(u-s) + noise ξ;  s_t = k(<u> - s)  (test model)."""

    field_names = ("u", "s")

    def __init__(
        self,
        D: float = 1.0,
        k: float = 0.5,
        noise: float = 0.0,
        seed: int = 0,
        stream: bool = False,
    ):
        super().__init__()
        self.D = check_positive("D", D)
        self.k = check_positive("k", k, allow_zero=True)
        self.noise = float(noise)
        self.seed = int(seed)
        # stream=True breaks the resume contract on purpose: one generator for the whole
        # run (NumPy path), which restarts from `seed` when the run is resumed
        self.stream = np.random.default_rng(seed) if stream else None
        self._store_spec(D=D, k=k, noise=noise, seed=seed, stream=stream)

    @property
    def expression(self) -> str:
        return "u_t = D u_xx + u(1-u)(u-s) + noise xi; s_t = k(<u>-s)"

    def initial_state(self, grid, amplitude: float = 0.3) -> pde.FieldCollection:
        x = grid.axes_coords[0]
        u = pde.ScalarField(
            grid, 0.5 + amplitude * np.cos(np.pi * x / grid.axes_bounds[0][1]), label="u"
        )
        s = pde.ScalarField(grid, 0.3, label="s")
        return pde.FieldCollection([u, s])

    def check_state(self, state):
        if np.max(np.abs(state[0].data)) > 50:
            return "u left [-50, 50]"
        return None

    def evolution_rate(self, state, t=0):
        # plain NumPy (no py-pde operator: those are compiled for every new grid, ~2 s)
        u, s = state
        data = u.data
        padded = np.pad(data, 1, mode="edge")  # no flux: ghost cell = edge cell
        lap = np.zeros_like(data)
        for axis, dx in enumerate(u.grid.discretization):
            lo = [slice(1, -1)] * data.ndim
            hi = list(lo)
            lo[axis], hi[axis] = slice(0, -2), slice(2, None)
            lap += (padded[tuple(lo)] - 2 * data + padded[tuple(hi)]) / dx**2
        rate_u = u.copy()
        rate_u.data[...] = self.D * lap + data * (1 - data) * (data - s.data)
        if self.noise:
            rng = self.stream or np.random.default_rng(int(step_seed(self.seed, t)))
            rate_u.data += self.noise * rng.standard_normal(u.data.shape)
        rate_s = s.copy()
        rate_s.data[...] = self.k * (data.mean() - s.data)
        return pde.FieldCollection([rate_u, rate_s])

    def make_evolution_rate(self, state, backend):
        dx = state.grid.discretization[0]
        D, k, noise, seed = self.D, self.k, self.noise, self.seed
        return _make_rhs(D, k, noise, seed, dx)


@functools.lru_cache(maxsize=32)
def _make_rhs(D, k, noise, seed, dx):  # cached: a resumed model compiles nothing new
    inv = D / dx**2

    @numba.njit
    def rhs(data, t):
        u = data[0]
        s = data[1, 0]
        n = u.size
        out = np.empty_like(data)
        for i in range(n):
            left = u[i - 1] if i > 0 else u[i]
            right = u[i + 1] if i < n - 1 else u[i]
            out[0, i] = inv * (left - 2 * u[i] + right) + u[i] * (1 - u[i]) * (u[i] - s)
        if noise != 0:
            np.random.seed(step_seed(seed, t))
            for i in range(n):
                out[0, i] += noise * np.random.standard_normal()
        out[1, :] = k * (u.mean() - s)
        return out

    return rhs


def make_grid(n: int = 32, L: float = 8.0):
    return pde.CartesianGrid([(0, L)], [n])


if "infra_toy" not in SCENES:

    @scene(
        "infra_toy",
        "test scene of the infrastructure tests (ToyReactionPDE)",
        defaults=dict(D=1.0, k=0.5, n=16, L=8.0, dt=0.01, t_end=1.0, fail=False, seed=0),
        quick=dict(t_end=0.5),
        figure="(test)",
        caption="no caption",
        paper="nothing (test)",
        parameter_help=dict(
            D="diffusion coefficient D of u",
            k="relaxation rate k of s toward the mean of u",
            n="grid cells",
            fail="raise a ParameterError on purpose (tests of failing points)",
        ),
    )
    def infra_toy(p, ctx):
        if p["fail"]:
            raise ParameterError("fail=True: this point fails on purpose")
        grid = make_grid(p["n"], p["L"])
        eq = ToyReactionPDE(D=p["D"], k=p["k"], seed=p["seed"])
        state = initial_state_or(ctx, eq.initial_state(grid))
        final, _ = simulate(
            eq,
            state,
            p["t_end"],
            dt=p["dt"],
            backend="numpy",
            storage=ctx.out,
            store_interval=p["t_end"] / 4,
            info=run_info(ctx.scene_name, p),
            quiet=ctx.quiet,
        )
        u, s = final
        # a non-ASCII note and a non-finite number, as real scenes report them (sweep
        # tables must be UTF-8 and strict JSON)
        return {
            "mean_u": float(u.average),
            "s": float(s.data[0]),
            "start_u0": float(state[0].data[0]),
            "error_estimate": 0.0,
            "note": "|u − ū| at δ = 0",
            "growth_rate": math.nan,
        }


def sigkill_when(proc, ready, timeout: float = 300.0) -> None:
    """SIGKILL the subprocess `proc` as soon as ``ready()`` is true (polled)."""
    import time

    deadline = time.time() + timeout
    try:
        while not ready() and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        proc.kill()  # SIGKILL
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
