"""The SciPy solver that keeps one integrator across tracker interrupts.

``solver="scipy-continuous"``: see :class:`ContinuousScipySolver`. Uses only SciPy's
public integrator classes (``scipy.integrate.BDF``, ``Radau``, ...).
"""

from __future__ import annotations

import itertools
import weakref

import numpy as np
from pde.solvers.scipy import ScipySolver, ScipySolverError
from scipy.integrate import BDF, DOP853, LSODA, RK23, RK45, DenseOutput, Radau

__all__ = ["ContinuousScipySolver", "SCIPY_METHODS", "checkpoint_source"]


#: the SciPy integrators ``method=`` may name (the public classes, not SciPy's private
#: table of methods)
SCIPY_METHODS = {
    "BDF": BDF,
    "Radau": Radau,
    "RK23": RK23,
    "RK45": RK45,
    "DOP853": DOP853,
    "LSODA": LSODA,
}

#: attributes of a SciPy integrator that its constructor rebuilds (functions, identity)
_REBUILT = frozenset({"fun", "fun_single", "fun_vectorized", "_fun", "jac", "lu", "solve_lu", "I"})

_SOURCES: weakref.WeakValueDictionary[int, ContinuousScipySolver] = weakref.WeakValueDictionary()
_KEYS = itertools.count(1)


def checkpoint_source(key):
    """The running :class:`ContinuousScipySolver` whose ``info["checkpoint_key"]`` is
    `key` (the run's storage asks it for a checkpoint with every frame), or None."""
    return _SOURCES.get(key)


class ContinuousScipySolver(ScipySolver):
    """SciPy ODE integrator that is *not restarted* at every tracker interrupt.

    py-pde's ``"scipy"`` solver calls ``solve_ivp`` afresh between consecutive tracker
    times, so an implicit method (BDF, Radau) rebuilds its Jacobian, its LU factors and
    its step-size history after every interrupt; with trackers sampling a stick-slip
    cycle every 0.25 time units this made BDF slower than explicit Runge–Kutta. This
    solver (``solver="scipy-continuous"``, same keyword arguments as ``"scipy"``:
    ``method`` (``BDF``, ``Radau``, ``RK23``, ``RK45``, ``DOP853``, ``LSODA`` or an
    ``OdeSolver`` class), ``rtol``, ``atol``, ``jac``, ``jac_sparsity``, ``max_step``,
    ...) keeps one ``scipy.integrate`` stepper object for the whole run and returns the
    state at each interrupt from its dense output; the interrupt times therefore do not
    change its steps. If the state was changed between calls (e.g. a tracker or a
    continuation changed a scalar), the integrator is restarted from it.

    For a model with ODE scalars (:class:`~pde_granular.pdes.ode_coupled.ODECoupledPDE`:
    it has ``compress``/``expand``) it integrates the *reduced* system (the fields plus
    one number per scalar, not the uniform copies), so the Jacobian has a dense row and
    column instead of a dense block: with the model's ``make_reduced_jacobian`` (used
    automatically unless ``jac``/``jac_sparsity`` is given) SuperLU factorises it in
    O(N). ``reduced=False`` integrates the full collection instead.

    Checkpoints (exact resume): :meth:`checkpoint` returns the integrator's whole state
    — every attribute of the SciPy object that is data (t, y, h_abs, order, the
    difference table D, n_equal_steps, the Jacobian J, jac_factor, Radau's dense output
    and Newton guess, RK stages, counters) and, for each LU factorisation it holds, the
    matrix that was factorised (SuperLU objects cannot be stored; the same matrix gives
    the same factors). ``restart=`` (what :func:`pde_granular.runner.resume` passes)
    rebuilds the integrator from such a checkpoint, so the resumed run takes exactly the
    steps of the uninterrupted one. LSODA keeps its state in Fortran work arrays and is
    restarted instead (the checkpoint says so).

    ``info["steps"]`` counts accepted steps; ``info["nfev"]``, ``info["njev"]``,
    ``info["nlu"]`` the right-hand-side, Jacobian and LU evaluations.
    """

    name = "scipy-continuous"

    def __init__(self, pde, *, backend="auto", restart: dict | None = None, **kwargs):
        super().__init__(pde, backend=backend, **kwargs)
        self._restart = restart
        self._holder = None
        self._lu_inputs: dict = {}

    def make_stepper(self, state, dt=None):
        from ...errors import ParameterError

        shape = state.data.shape
        params = dict(self.solver_params)
        method = params.pop("method", "BDF")
        if isinstance(method, str):
            if method not in SCIPY_METHODS:
                raise ParameterError(
                    f"method={method!r} unknown; allowed: {', '.join(SCIPY_METHODS)}"
                )
            cls = SCIPY_METHODS[method]
        else:
            cls = method
        self.info.update(
            dt=dt, steps=0, nfev=0, njev=0, nlu=0, restarts=0, stochastic=False, method=str(method)
        )
        self._select_backend(state)
        backend = self.backend
        eq = self.pde
        reduced = bool(params.pop("reduced", True)) and hasattr(eq, "make_reduced_rhs")
        self.info["reduced"] = bool(reduced)
        if reduced and "jac" not in params and "jac_sparsity" not in params:
            jac = eq.make_reduced_jacobian(state)
            if jac is not None:
                params["jac"] = jac

        fast = eq.make_reduced_rhs(state) if reduced else None
        self.info["compiled_rhs"] = fast is None

        def fun_fast(t, y):
            # no NaN check here: a non-finite value at a Newton trial iterate makes the
            # implicit method reject the step and retry with a smaller one; accepted
            # states are checked by the run guard (runner.BlowUpGuard), and a collapse of
            # the step size ends the run with "failed"
            return fast(t, y)

        def fun(t, y):
            full = eq.expand(y, shape) if reduced else y.reshape(shape)
            value = backend.native_to_numpy(rhs(backend.numpy_to_native(full), t))
            value = np.broadcast_to(value, shape)
            out = eq.compress(value) if reduced else np.ascontiguousarray(value).ravel()
            if not np.all(np.isfinite(out)):
                raise ScipySolverError("Encountered Not-A-Number (NaN) in evolution")
            return out

        if fast is None:
            rhs = backend.make_pde_rhs(eq, state)
        holder = {"integ": None, "last": None, "dense": None}
        self._holder = holder
        self._lu_inputs = {}
        key = next(_KEYS)
        _SOURCES[key] = self
        self.info["checkpoint_key"] = key
        rhs_fun = fun if fast is None else fun_fast

        def new_integrator(y0, t0, first_step=None):
            kw = dict(params)
            if first_step is not None:
                kw["first_step"] = first_step
            elif dt is not None and "first_step" not in kw:
                kw["first_step"] = dt
            integ = cls(rhs_fun, t0, y0, np.inf, **kw)
            self._record_lu(integ)
            return integ

        def start(data, t0):
            y0 = eq.compress(data) if reduced else np.array(data, float).ravel()
            holder["integ"] = new_integrator(y0, t0)
            self.info["restarts"] += 1

        def restore(ck):
            saved = ck["state"]
            integ = new_integrator(np.array(saved["y"]), float(saved["t"]), first_step=1.0)
            self._load_state(integ, saved)
            holder["integ"] = integ
            holder["dense"] = None
            self.info["restarts"] += 1

        def stepper(state, t_start, t_end):
            integ = holder["integ"]
            if (
                integ is None
                or holder["last"] is None
                or not np.array_equal(state.data, holder["last"])
            ):
                if integ is not None:
                    self._sync(integ)  # fold the old integrator's counts into the totals
                start(state.data, t_start)
                integ = holder["integ"]
                holder["dense"] = None
                self._base = (
                    self.info["steps"],
                    self.info["nfev"],
                    self.info["njev"],
                    self.info["nlu"],
                )
            while integ.t < t_end:
                with np.errstate(over="ignore", invalid="ignore"):  # rejected trial iterates
                    msg = integ.step()
                if integ.status == "failed":
                    raise ScipySolverError(f"{method} failed at t={integ.t:g}: {msg}")
                self._live_steps += 1
                holder["dense"] = None
            if integ.t == t_end:
                y = integ.y
            else:  # one interpolant per step, shared by the interrupts inside that step
                if holder["dense"] is None:
                    holder["dense"] = integ.dense_output()
                y = holder["dense"](t_end)
            if reduced:
                eq.expand(y, shape, out=state.data)
            else:
                state.data[...] = y.reshape(shape)
            if holder["last"] is None:
                holder["last"] = state.data.copy()
            else:
                np.copyto(holder["last"], state.data)
            self._sync(integ)
            return t_end

        self._base = (0, 0, 0, 0)
        self._live_steps = 0
        ck = self._restart
        if ck and ck.get("state") is not None:
            if ck.get("method") != getattr(cls, "__name__", None):
                raise ParameterError(
                    f"the checkpoint is of method {ck.get('method')!r}, the run uses {method!r}"
                )
            restore(ck)
            holder["last"] = state.data.copy()  # the stored frame the run continues from
            self._base = (0, 0, 0, 0)
        return stepper

    # -------------------------------------------------------------- checkpoints
    def _record_lu(self, integ) -> None:
        """Wrap the integrator's LU factorisation so that the matrix of every factor it
        holds is known (stored in checkpoints; SuperLU objects cannot be)."""
        orig = getattr(integ, "lu", None)
        if orig is None:
            return
        inputs = self._lu_inputs

        def lu(A):
            matrix = A.copy()  # dense lu_factor overwrites its argument
            result = orig(A)
            # forget factors neither held by the integrator nor among the newest four (a
            # step may compute several before it stores them: Radau's real and complex)
            held = {id(getattr(integ, k, None)) for k in ("LU", "LU_real", "LU_complex")}
            for k in [k for k in list(inputs)[:-3] if k not in held]:
                del inputs[k]
            inputs[id(result)] = (result, matrix)
            return result

        integ.lu = lu

    def checkpoint(self) -> dict:
        """The integrator's state now (see the class docstring); plain data, arrays and
        sparse matrices."""
        holder = self._holder
        integ = holder["integ"] if holder else None
        if integ is None:
            return {
                "kind": "scipy-continuous",
                "state": None,
            }  # not started: a fresh start is exact
        if isinstance(integ, LSODA):
            return {
                "kind": "scipy-continuous",
                "state": None,
                "unsupported": "SciPy's LSODA keeps its state in Fortran work arrays that "
                "are not exposed: the resumed run restarts its step-size "
                "control (agreement to rtol, not exact)",
            }
        from scipy.sparse import issparse

        matrices = {id(r): A for r, A in self._lu_inputs.values()}
        saved = {}
        for k, v in vars(integ).items():
            if k in _REBUILT:
                continue
            if v is not None and id(v) in matrices:
                saved[k] = {"__lu__": matrices[id(v)]}
            elif v is None or isinstance(v, (bool, int, float, str, np.number, np.bool_)):
                saved[k] = v
            elif isinstance(v, np.ndarray) or issparse(v):
                saved[k] = v
            elif isinstance(v, DenseOutput):
                saved[k] = {
                    "__dense__": f"{type(v).__module__}:{type(v).__qualname__}",
                    "vars": dict(vars(v)),
                }
            elif callable(v):
                continue
            else:
                return {
                    "kind": "scipy-continuous",
                    "state": None,
                    "unsupported": f"the {type(integ).__name__} attribute {k!r} "
                    f"({type(v).__name__}) cannot be stored: restart",
                }
        return {"kind": "scipy-continuous", "method": type(integ).__name__, "state": saved}

    @staticmethod
    def _load_state(integ, saved: dict) -> None:
        """Overwrite a freshly built integrator with a checkpoint's state."""
        import importlib

        lus = {}
        for k, v in saved.items():
            if isinstance(v, dict) and "__lu__" in v:
                lus[k] = v["__lu__"]
                continue
            if isinstance(v, dict) and "__dense__" in v:
                module, _, qual = v["__dense__"].partition(":")
                if not module.startswith("scipy.integrate"):
                    raise ValueError(f"unexpected dense-output class {v['__dense__']!r}")
                obj_cls = getattr(importlib.import_module(module), qual)
                obj = obj_cls.__new__(obj_cls)
                obj.__dict__.update(v["vars"])
                v = obj
            current = getattr(integ, k, None)
            if (
                isinstance(v, np.ndarray)
                and isinstance(current, np.ndarray)
                and current.shape == v.shape
                and current.dtype == v.dtype
            ):
                current[...] = v  # in place: keeps views between attributes (DOP853's K)
            else:
                setattr(integ, k, v)
        for k, matrix in lus.items():
            setattr(integ, k, integ.lu(matrix))
        for k in ("nfev", "njev", "nlu"):
            if k in saved:
                setattr(integ, k, saved[k])

    def _sync(self, integ):
        _, f0, j0, l0 = self._base
        self.info["steps"] = self._live_steps
        self.info["nfev"] = f0 + integ.nfev
        self.info["njev"] = j0 + getattr(integ, "njev", 0)
        self.info["nlu"] = l0 + getattr(integ, "nlu", 0)
