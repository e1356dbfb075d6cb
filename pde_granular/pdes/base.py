"""Common base of all pde-granular models (py-pde ``PDEBase`` subclasses).

What it adds to ``pde.PDEBase``:

* ``spec()`` / ``from_spec()``: the model's class and constructor parameters as a
  JSON-serialisable dict. :func:`pde_granular.runner.simulate` stores it with every
  trajectory, so a stored run can be rebuilt and resumed.
* ``check_state(state) -> str | None``: the model's physical sanity check (e.g. a
  negative thickness), called by the run guard; finite-ness is checked for all models.
* ``field_names``: the order of the fields in the state (class attribute).

Subclasses call ``self._store_spec(name=value, ...)`` in ``__init__`` with every
constructor argument needed to rebuild them.
"""

from __future__ import annotations

import importlib

import numpy as np
from pde import PDEBase

__all__ = ["GranularPDE"]


def _to_json(value):
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist()}
    if hasattr(value, "data") and hasattr(value, "grid"):  # a py-pde field
        return {"__ndarray__": np.asarray(value.data).tolist()}
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, dict):
        return {k: _to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_json(v) for v in value]
    return value


def _from_json(value):
    if isinstance(value, dict):
        if set(value) == {"__ndarray__"}:
            return np.asarray(value["__ndarray__"])
        return {k: _from_json(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    return value


class GranularPDE(PDEBase):
    """Base class of the models; see the module docstring."""

    field_names: tuple[str, ...] = ()

    def _store_spec(self, **kwargs) -> None:
        self._spec_kwargs = kwargs

    def spec(self) -> dict:
        """JSON-serialisable description: ``{"class": "module.Class", "kwargs": {...}}``."""
        cls = type(self)
        return {
            "class": f"{cls.__module__}.{cls.__qualname__}",
            "kwargs": _to_json(getattr(self, "_spec_kwargs", {})),
        }

    @staticmethod
    def from_spec(spec: dict) -> GranularPDE:
        """Rebuild a model from :meth:`spec` output."""
        module, _, name = spec["class"].rpartition(".")
        cls = getattr(importlib.import_module(module), name)
        return cls(**_from_json(spec.get("kwargs", {})))

    def check_state(self, state) -> str | None:  # noqa: D401 - hook
        """Return a message if `state` is unphysical, else None (override)."""
        return None

    def check_dt(self, dt: float, grid) -> float:  # noqa: D401 - hook
        """Check a fixed time step `dt` of an explicit solver on `grid`; return it.

        :func:`pde_granular.runner.simulate` calls this hook before a run with an
        explicit fixed-step solver (``euler``, ``runge-kutta``, ``adams-bashforth``,
        ``explicit``) and raises the :class:`~pde_granular.errors.ParameterError` it
        raises: a step above the stability limit is refused before any work instead of
        returning a blown-up state. The default requires a finite dt > 0 and, when the
        model defines ``max_stable_dt(grid)``, dt ≤ that limit. Models override it with
        their own limit (extra optional arguments such as ``solver`` are allowed).
        """
        from ..errors import ParameterError

        if (
            isinstance(dt, bool)
            or not isinstance(dt, (int, float, np.floating, np.integer))
            or not np.isfinite(dt)
            or dt <= 0
        ):
            raise ParameterError(f"dt={dt!r} must be a finite number > 0")
        limit = getattr(self, "max_stable_dt", None)
        if callable(limit):
            lim = float(limit(grid))
            if dt > lim * (1 + 1e-12):
                raise ParameterError(
                    f"dt={dt:g} exceeds the explicit stability limit "
                    f"{lim:g} of {type(self).__name__} on this grid"
                )
        return float(dt)
