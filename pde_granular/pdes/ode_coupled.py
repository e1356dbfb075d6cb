"""A PDE coupled to global ODE variables, for every py-pde solver (reusable piece).

py-pde has no scalar ODE variables evolved together with fields (upstream issue #533).
:class:`ODECoupledPDE` carries each global scalar (e.g. the boundary stress S of
Couette flow) as a *uniform* ``ScalarField`` in the state ``FieldCollection``:

    state = [field_1, ..., field_nf, scalar_1, ..., scalar_ns]      (all on one grid)

The rate of a scalar field is the same number in every cell, so the field stays uniform
under every solver (Euler, fixed and adaptive Runge–Kutta, Adams–Bashforth, SciPy's
BDF/Radau/LSODA), and the scalars are automatically part of what is stored by py-pde
storages and restored when a run is resumed from a stored frame. Scalars are read from
the first cell of their field; integrals over the grid use
``grid.make_integrator(backend=...)`` (all-reduced under MPI).

Keeping the scalar outside the state and updating it in a post-step hook is wrong with
adaptive steps (the hook gets no dt), is skipped by the SciPy solver and is not stored
(py-pde 0.59 behaviour) — hence this design.

A subclass declares ``pde_fields`` and ``ode_scalars`` (names, in state order) and
implements

* ``field_rates(fields, scalars, t) -> list[ScalarField]`` and
  ``scalar_rates(fields, scalars, t) -> sequence[float]`` (NumPy reference), and
* ``make_field_rates(state, backend)`` returning a jitted
  ``f(field_data, scalars, t, out)`` that writes the field rates into ``out``
  (shape ``(nf, *grid.shape)``), and ``make_scalar_rates(state, backend)`` returning
  a jitted ``g(field_data, scalars, t) -> ndarray(ns)``.

:meth:`ODECoupledPDE.evolution_rate` and :meth:`ODECoupledPDE.make_evolution_rate`
compose these into the rates of the whole collection.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numba
import numpy as np
from pde import FieldCollection, ScalarField

from ..numerics.solvers import continuous_scipy as _continuous_scipy  # noqa: F401 - registers
from .base import GranularPDE

__all__ = ["ODECoupledPDE"]


class ODECoupledPDE(GranularPDE):
    """Base class of PDEs whose state also holds global ODE scalars (see module doc)."""

    pde_fields: tuple[str, ...] = ()
    ode_scalars: tuple[str, ...] = ()

    # ----------------------------------------------------------------- state helpers
    @property
    def n_fields(self) -> int:
        return len(self.pde_fields)

    @property
    def n_scalars(self) -> int:
        return len(self.ode_scalars)

    def make_state(
        self, grid, fields: Sequence, scalars: Mapping[str, float] | Sequence[float]
    ) -> FieldCollection:
        """State collection from field data (fields, arrays or numbers) and scalar values."""
        if len(fields) != self.n_fields:
            raise ValueError(
                f"expected {self.n_fields} fields {self.pde_fields}, got {len(fields)}"
            )
        values = self._scalar_values(scalars)
        out = []
        for name, f in zip(self.pde_fields, fields):
            data = f.data if isinstance(f, ScalarField) else f
            out.append(
                ScalarField(grid, np.array(np.broadcast_to(data, grid.shape), float), label=name)
            )
        for name, v in zip(self.ode_scalars, values):
            out.append(ScalarField(grid, float(v), label=name))
        return FieldCollection(out)

    def _scalar_values(self, scalars) -> list[float]:
        if isinstance(scalars, Mapping):
            missing = [n for n in self.ode_scalars if n not in scalars]
            if missing:
                raise ValueError(f"missing ODE scalar value(s) {missing}")
            return [float(scalars[n]) for n in self.ode_scalars]
        values = [float(v) for v in scalars]
        if len(values) != self.n_scalars:
            raise ValueError(f"expected {self.n_scalars} scalars {self.ode_scalars}")
        return values

    def get_scalars(self, state) -> dict[str, float]:
        """Values of the ODE scalars in `state` (a collection or its data array)."""
        data = state.data if hasattr(state, "data") else np.asarray(state)
        nf = self.n_fields
        return {n: float(data[nf + k].flat[0]) for k, n in enumerate(self.ode_scalars)}

    def set_scalars(self, state, **values) -> None:
        """Overwrite ODE scalars in `state` in place (e.g. for continuation)."""
        for k, n in enumerate(self.ode_scalars):
            if n in values:
                state.data[self.n_fields + k] = float(values[n])

    def get_fields(self, state) -> list:
        """The PDE fields of `state` (views)."""
        return [state[i] for i in range(self.n_fields)]

    def scalar_nonuniformity(self, state) -> float:
        """Largest spread of a scalar field over the grid (0 for a valid state)."""
        data = state.data
        nf = self.n_fields
        return max((float(np.ptp(data[nf + k])) for k in range(self.n_scalars)), default=0.0)

    def check_scalars_uniform(self, state, tol: float = 1e-8) -> str | None:
        spread = self.scalar_nonuniformity(state)
        scale = 1.0 + max((abs(v) for v in self.get_scalars(state).values()), default=0.0)
        if spread > tol * scale:
            return f"ODE scalar fields are not uniform (spread {spread:.3g})"
        return None

    def check_state(self, state) -> str | None:
        return self.check_scalars_uniform(state)

    def compress(self, data: np.ndarray) -> np.ndarray:
        """Reduced vector [field values..., one value per scalar] of a state array."""
        nf = self.n_fields
        return np.concatenate(
            [data[:nf].ravel(), [data[nf + k].flat[0] for k in range(self.n_scalars)]]
        )

    def expand(self, y: np.ndarray, shape, out: np.ndarray | None = None) -> np.ndarray:
        """Inverse of :meth:`compress` (scalars broadcast to uniform fields), into `out`
        (an array of `shape`) if given."""
        nf, ns = self.n_fields, self.n_scalars
        m = math.prod(shape[1:])
        if out is None:
            out = np.empty(shape)
        out[:nf] = y[: nf * m].reshape((nf,) + tuple(shape[1:]))
        for k in range(ns):
            out[nf + k] = y[nf * m + k]
        return out

    def make_reduced_rhs(self, state):
        """Optional: a Python-level ``f(t, y_reduced)`` calling module-level cached
        kernels; ``ContinuousScipySolver`` then skips py-pde's per-solve compilation
        (the SciPy integrators call the right-hand side from Python anyway). None = use
        the compiled rates of :meth:`make_evolution_rate`."""
        return None

    def make_reduced_jacobian(self, state):
        """Optional: ``jac(t, y_reduced)`` (dense or sparse) of the reduced system
        used by ``ContinuousScipySolver``; None = finite differences."""
        return None

    # -------------------------------------------------------------- subclass interface
    def field_rates(self, fields: list, scalars: dict, t: float) -> list:  # pragma: no cover
        raise NotImplementedError

    def scalar_rates(
        self, fields: list, scalars: dict, t: float
    ) -> Sequence[float]:  # pragma: no cover
        raise NotImplementedError

    def make_field_rates(self, state, backend):  # pragma: no cover
        raise NotImplementedError

    def make_scalar_rates(self, state, backend):  # pragma: no cover
        raise NotImplementedError

    # ------------------------------------------------------------------- composition
    def evolution_rate(self, state, t: float = 0):
        fields = self.get_fields(state)
        scalars = self.get_scalars(state)
        frates = self.field_rates(fields, scalars, t)
        srates = self.scalar_rates(fields, scalars, t)
        grid = state.grid
        out = [
            ScalarField(
                grid,
                np.asarray(r.data if hasattr(r, "data") else r, float) * np.ones(grid.shape),
                label=n,
            )
            for n, r in zip(self.pde_fields, frates)
        ]
        out += [ScalarField(grid, float(r), label=n) for n, r in zip(self.ode_scalars, srates)]
        return FieldCollection(out)

    def make_evolution_rate(self, state, backend):
        nf, ns = self.n_fields, self.n_scalars
        field_rates = _jit(self.make_field_rates(state, backend))
        scalar_rates = _jit(self.make_scalar_rates(state, backend))

        def rhs(state_data, t=0):
            out = np.empty_like(state_data)
            sc = np.empty(ns)
            for k in range(ns):
                sc[k] = state_data[nf + k].ravel()[0]
            field_rates(state_data[:nf], sc, t, out[:nf])
            r = scalar_rates(state_data[:nf], sc, t)
            for k in range(ns):
                out[nf + k][:] = r[k]
            return out

        return rhs


def _jit(func):
    """Jit `func` unless it already is a numba dispatcher."""
    if isinstance(func, numba.core.registry.CPUDispatcher):
        return func
    return numba.njit(func)
