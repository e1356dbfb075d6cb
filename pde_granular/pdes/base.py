"""The one model interface of pde-granular (every model is a py-pde ``PDEBase`` subclass).

Every model of :mod:`pde_granular.pdes` implements the methods below with these names and
signatures; ``tests/test_model_interface.py`` checks each of them for every model.

``field_names``
    Class attribute: the order of the fields in the state (a ``FieldCollection``'s
    fields, or one name for a ``ScalarField`` state).
``bc``
    The boundary conditions that are applied, in py-pde's vocabulary (``{"x-": {"value":
    1}, "x+": {"derivative": 0}, ...}`` or instances of the package's custom BC classes
    for the paper's special conditions). Each model documents its defaults; ``eq.bc``
    always says what its NumPy and compiled right-hand sides do.
``make_grid(**resolution) -> grid``
    The model's grid; every argument is keyword-only with a default, so
    ``eq.make_grid()`` gives a usable grid for every model.
``initial_state(grid, kind="default", **options) -> state``
    The initial states the paper uses; ``initial_kinds`` (class attribute) lists the
    accepted `kind` names, the first being the default.
``stable_dt(grid) -> float``
    The explicit stability limit of the model's fixed-step path on `grid` (``math.inf``
    where there is none).
``check_dt(dt, grid, solver="euler") -> float``
    Refuses (``ParameterError``) a fixed step beyond ``stable_dt`` for an explicit
    fixed-step solver before any work; returns `dt`. Called by the runner.
``jacobian_sparsity(state) -> scipy.sparse matrix | None``
    The sparsity pattern of d(rate)/d(state) on the flattened state, for implicit SciPy
    solvers and for Newton/continuation (``None``: dense).
``fused_solver(state, solver, dt, backend, **kwargs) -> str | None``
    The model's hook into :meth:`GranularPDE.solve`: the name of a registered solver
    (:data:`pde_granular.numerics.solvers.SOLVERS`) that runs the asked `solver` with
    the same scheme in fewer compiled calls (e.g. ``"chute-fused-euler"`` for
    ``solver="euler"`` with a fixed dt), or ``None`` to run `solver` as asked; it may
    refuse (``ParameterError``) a combination the model cannot run. ``solve`` then runs
    the named solver on the numba backend with ``adaptive=False``. Models with
    ``solve_checks_dt = True`` also have a fixed dt of an explicit fixed-step solver
    checked by ``check_dt`` in ``solve`` (the runner checks it for every model).
``check_state(state) -> str | None``
    The model's physical sanity check (e.g. a negative thickness), called by the run
    guard; finite-ness is checked for all models.
``spec() / from_spec(spec)``
    The model's class and constructor parameters as a JSON-serialisable dict, stored
    with every trajectory so that a stored run can be rebuilt and resumed. Subclasses
    call ``self._store_spec(name=value, ...)`` in ``__init__`` with every constructor
    argument needed to rebuild them.

Each model also has ``evolution_rate`` (NumPy, the readable reference) and
``make_evolution_rate`` (compiled), checked against each other in the tests.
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
    """Base class of the models; the interface is documented in the module docstring."""

    field_names: tuple[str, ...] = ()
    initial_kinds: tuple[str, ...] = ("default",)
    #: :meth:`solve` refuses (:meth:`check_dt`) a fixed dt of an explicit fixed-step
    #: solver beyond the stability limit before any work
    solve_checks_dt: bool = True
    #: arguments added to the model after stored runs already existed, with the value a
    #: spec without them meant (e.g. the scheme before a new default): :meth:`from_spec`
    #: fills them in, so an old file resumes with the numerics it was written with
    spec_defaults_before: dict = {}

    def make_grid(self, **resolution):
        """The model's grid (keyword-only arguments with defaults; override)."""
        raise NotImplementedError(f"{type(self).__name__}.make_grid")

    def initial_state(self, grid, kind: str = "default", **options):
        """An initial state of `kind` (one of ``initial_kinds``) on `grid` (override)."""
        raise NotImplementedError(f"{type(self).__name__}.initial_state")

    def stable_dt(self, grid) -> float:
        """Explicit stability limit of the fixed-step path on `grid` (override)."""
        return float("inf")

    def jacobian_sparsity(self, state):
        """Sparsity pattern of the Jacobian on the flattened state, or None (dense)."""
        return None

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
        kwargs = _from_json(spec.get("kwargs", {}))
        # a spec written before an argument existed meant the behaviour of that time
        return cls(**{**cls.spec_defaults_before, **kwargs})

    def check_state(self, state) -> str | None:  # noqa: D401 - hook
        """Return a message if `state` is unphysical, else None (override)."""
        return None

    def check_dt(self, dt: float, grid, solver: str = "euler") -> float:  # noqa: D401 - hook
        """Check a fixed time step `dt` of an explicit solver on `grid`; return it.

        :func:`pde_granular.runner.simulate` calls this hook before a run with an
        explicit fixed-step solver (``euler``, ``runge-kutta``, ``adams-bashforth``,
        ``explicit``) and raises the :class:`~pde_granular.errors.ParameterError` it
        raises: a step above the stability limit is refused before any work instead of
        returning a blown-up state. The default requires a finite dt > 0 and
        dt ≤ ``stable_dt(grid)``; models change :meth:`stable_dt`, not this method.
        """
        from ..errors import ParameterError

        if (
            isinstance(dt, bool)
            or not isinstance(dt, (int, float, np.floating, np.integer))
            or not np.isfinite(dt)
            or dt <= 0
        ):
            raise ParameterError(f"dt={dt!r} must be a finite number > 0")
        from ..numerics.solvers import is_explicit_fixed

        if not is_explicit_fixed(solver):  # adaptive and implicit solvers choose their steps
            return float(dt)
        lim = float(self.stable_dt(grid))
        if dt > lim * (1 + 1e-12):
            raise ParameterError(
                f"dt={dt:g} exceeds the explicit stability limit "
                f"{lim:g} of {type(self).__name__} on this grid (solver {solver!r})"
            )
        return float(dt)

    def fused_solver(self, state, solver, dt, backend, **kwargs) -> str | None:
        """The registered solver that runs `solver` faster with the same scheme, or None
        (run `solver` as asked); may raise ``ParameterError`` (hook of :meth:`solve`)."""
        return None

    def solve(
        self,
        state,
        t_range,
        dt=None,
        tracker="auto",
        *,
        backend="auto",
        solver="euler",
        ret_info=False,
        **kwargs,
    ):
        """py-pde's ``solve`` (every name of
        :data:`pde_granular.numerics.solvers.SOLVERS` is registered), with the model's
        fused path: when :meth:`fused_solver` names a solver, that solver runs (numba
        backend, ``adaptive=False``; the same scheme as `solver`). With
        ``solve_checks_dt`` a fixed dt of an explicit fixed-step solver is checked by
        :meth:`check_dt` first (not with ``adaptive=True``: there dt is the first trial
        step, which the error control shortens)."""
        from ..numerics.solvers import is_explicit_fixed, register_all

        if isinstance(solver, str) and solver not in _registered_solver_names():
            register_all()  # the package's solvers (imported on first use by name)
        fused = self.fused_solver(state, solver, dt, backend, **kwargs)
        if (
            self.solve_checks_dt
            and dt is not None
            and not kwargs.get("adaptive", False)  # then dt is only the first step
            and (is_explicit_fixed(solver) or solver in _PYPDE_EXPLICIT_ALIASES)
        ):
            dt = self.check_dt(dt, state.grid, solver)
        if fused is not None:
            solver = fused
            backend = "numba"
            if is_explicit_fixed(fused):
                kwargs.setdefault("adaptive", False)
        return super().solve(
            state,
            t_range,
            dt=dt,
            tracker=tracker,
            backend=backend,
            solver=solver,
            ret_info=ret_info,
            **kwargs,
        )


#: py-pde's further names of explicit fixed-step solvers (not in ``SOLVERS``)
_PYPDE_EXPLICIT_ALIASES = ("rk", "explicit_mpi")


def _registered_solver_names():
    from pde.solvers.base import registered_solvers

    return registered_solvers()
