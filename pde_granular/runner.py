"""Running a model: solver, trackers, guarded against blow-up, stored crash-safely, resumable.

:func:`simulate` is the one place where scenes (and users) hand a PDE to py-pde:

    state, info = simulate(eq, state, t_end=100, dt=0.01, trackers=[front],
                           storage="run.h5", store_interval=1.0,
                           info=run_info("front", p))

* the input is checked before any work: ``t_start``/``t_end`` finite with
  ``t_end > t_start``; ``dt``, ``store_interval``, ``guard_interval`` finite and > 0
  when given; for an explicit fixed-step solver (``euler``, ``runge-kutta``,
  ``adams-bashforth``, ``explicit``) ``dt`` is checked against the model's stability
  limit (``eq.check_dt``, see :meth:`~pde_granular.pdes.base.GranularPDE.check_dt`):
  a :class:`~pde_granular.errors.ParameterError` naming dt and the limit, never a
  hang or a blown-up state;
* a :class:`BlowUpGuard` checks the state (finite, |value| ≤ 1e12, plus the model's
  own physical check ``eq.check_state(state) -> str | None``) at least every
  ``GUARD_MAX_STEPS`` = 100 fixed steps (adaptive solvers: every 1/200 of the run) and
  at the end, and stops the run with a :class:`~pde_granular.errors.SimulationBlowUp`
  that carries the last good state; a solver that fails on a NaN raises the same;
* trajectories go to a :class:`SafeFileStorage` (the py-pde ``FileStorage`` layout:
  datasets ``data`` and ``times``, JSON attributes; readable with plain h5py and with
  ``pde.FileStorage(path, write_mode="readonly")``), which is closed between frames, so
  a run killed at any moment (SIGKILL included) leaves a readable file with every frame
  written so far; every dataset carries HDF5 Fletcher-32 checksums, so damaged bytes
  are detected when read (:func:`verify_trajectory`); after an exception or a NaN the
  file keeps its attributes, the last good state and ``status`` = ``"blew_up"``/
  ``"failed"``; the last frame is the state at ``t_end``;
* a progress bar (tqdm) appears when a run lasts more than ~2 s (environment variable
  ``PDE_GRANULAR_PROGRESS_DELAY``), unless ``quiet`` (the CLI's ``--quiet``/``--json``);
* ``live=True`` adds a :class:`~pde_granular.trackers.live_plot.LivePlotTracker`; the
  options that are not the physics (live plot, movie, progress bar, default stored
  attributes) come as one :class:`~pde_granular.run_options.RunOptions` object,
  ``options=``, whose default is the one the CLI sets around a whole scene
  (:func:`~pde_granular.run_options.run_options`).

Where the other parts live: the file format and its readers in :mod:`pde_granular.storage`,
the checkpoint format in :mod:`pde_granular.checkpoint`, the progress bar in
:mod:`pde_granular.progress`, run options, stored run attributes (:func:`run_info`) and
the continuation hand-over (:func:`initial_state_or`) in :mod:`pde_granular.run_options`
(also importable from here), the solver names in :mod:`pde_granular.numerics.solvers`.

Stored attributes (all strict JSON): ``scene``, ``params``, ``seed``, ``versions``,
``created``, ``model`` (``GranularPDE.spec()``), ``solver`` (name, dt, backend, scalar
kwargs, store and guard intervals), ``t_range``, ``status`` (``running``/``finished``/
``blew_up``/``failed``/``stopped``), ``field_attributes`` (py-pde, grid and labels),
and after a resume ``resumed`` (list of restart times). Groups: ``trackers/<Name>``
(the time series of every tracker with ``times``, written with each frame, see
:func:`read_trackers`), ``checkpoints/<frame>`` (what a resume from that frame needs,
see below) and ``solver_arrays`` (array-valued solver options such as
``jac_sparsity``).

Resume contract (:func:`resume`, ``pde-granular resume FILE.h5 [--t-end T]``)
----------------------------------------------------------------------------
A stored run is continued from its last frame with the model rebuilt from the stored
``model`` spec, the stored solver settings, the solver's own state and the trackers as
they were at that frame. A resumed run is the same run: its frames, tracker series and
final state equal those of the uninterrupted run (measured: 0.0 for fixed steps and
for SciPy's BDF/Radau/RK45 under ``scipy-continuous``, ≤ 1e-10 required by the tests).
With each frame the storage writes a checkpoint:

* the solver's state: for ``scipy-continuous`` the whole state of the SciPy
  integrator (t, y, step size, order, difference table, Jacobian, the matrices of its
  LU factors, ...; see :class:`~pde_granular.numerics.solvers.continuous_scipy.ContinuousScipySolver`), for
  py-pde's adaptive solvers their current dt; fixed-step solvers need nothing;
* the interrupt times of every tracker (adaptive py-pde solvers shorten the step that
  ends at an interrupt, so the interrupt times are part of the run);
* the state of every tracker that can be rebuilt: its attributes as JSON, with its
  time series referring to the stored ``trackers/<Name>`` series (a resumed run's
  trackers continue them; ``StickSlipTracker.summary()`` after a resume covers the
  whole run).

For model and tracker authors this means:

1. **Everything that evolves is in the state.** Scalar ODE variables are uniform fields
   in the ``FieldCollection``, so they are stored and restored with every frame.
   Anything kept outside the state (post-step-hook data, caches) is *not* restored.
2. **The constructor arguments are the model.** Call ``self._store_spec(...)`` with every
   argument needed to rebuild it (``GranularPDE.from_spec``); they must be JSON-able
   (arrays and fields are converted).
3. **Noise is a function of (seed, time), not of a stream position.** A model that draws
   random numbers takes a ``seed`` constructor argument (stored in its spec, and in the
   ``seed`` attribute) and draws the numbers of the step starting at time ``t`` from a
   generator seeded with ``step_seed(seed, t)`` (an ``njit``-able helper here). py-pde's
   own ``noise=`` option uses one global stream that restarts on resume: it is *not*
   resume-reproducible (``resume`` warns about it).
4. **A tracker is rebuilt when its attributes are data**: numbers, strings, lists,
   arrays, dicts, dataclass objects, py-pde interrupts, other trackers, and callables
   that are the model's methods, module-level functions or ``functools.partial`` of
   these (e.g. ``partial(scalar_of, eq, "S")``). A lambda or local function cannot be
   stored: such a tracker keeps only its interrupt times on resume (a warning names it;
   its series stop at the restart).
5. The exceptions: SciPy's LSODA keeps its state in Fortran work arrays that are not
   exposed, so ``scipy-continuous`` with ``method="LSODA"`` restarts its step-size
   control on resume (agreement to its tolerance; ``resume`` warns). Decoding a
   checkpoint imports the modules it names (as the model spec does) and sets
   attributes; it never unpickles code.

Scene contract (sweeps, ``pde-granular sweep --continuation``)
--------------------------------------------------------------
* pass ``storage=ctx.out`` to :func:`simulate` for the main run (the sweep stores each
  point there and hands its last frame to the next point);
* start from ``state = initial_state_or(ctx, my_initial_state)``, which returns the
  state given by a continuation sweep (``ctx.initial_state`` or
  ``ctx.initial_state_path``) when it fits the grid, else ``my_initial_state``.
"""

from __future__ import annotations

import inspect
import json
import math
import time
import warnings
from pathlib import Path

import numba
import numpy as np
from pde.storage.base import StorageTracker
from pde.trackers.base import TrackerBase
from pde.trackers.interrupts import ConstantInterrupts

from .checkpoint import (
    NotRestorable,
    ResumedInterrupts,
    decode,
    encode,
    import_ref,
    interrupt_next,
    join_arrays,
    prepare_append,
    read_checkpoint,
    ref_of,
    split_arrays,
)
from .errors import GranularError, ParameterError, SimulationBlowUp, check_finite, check_step
from .numerics.noise import splitmix64
from .numerics.solvers import SCIPY_SOLVERS, is_explicit_fixed
from .progress import ProgressBar
from .run_options import (
    RunOptions,
    current_run_options,
    initial_state_or,
    package_versions,
    run_info,
    run_options,
)
from .serialization import dumps_json
from .storage import (
    SafeFileStorage,
    _h5_read,
    _retry_locked,
    _stored_times,
    open_trajectory,
    read_attributes,
    read_trackers,
    tracker_series,
    verify_trajectory,
)

__all__ = [
    "simulate",
    "resume",
    "check_resume",
    "check_model_dt",
    "BlowUpGuard",
    "step_seed",
    "GUARD_MAX_STEPS",
    # defined in pde_granular.run_options / .storage / .serialization, named here too
    # because scenes and scripts import them with simulate
    "RunOptions",
    "run_options",
    "run_info",
    "package_versions",
    "initial_state_or",
    "SafeFileStorage",
    "read_attributes",
    "read_trackers",
    "open_trajectory",
    "verify_trajectory",
    "dumps_json",
]

#: the blow-up guard checks a fixed-step run at least every this many steps, so the last
#: good state it keeps is never more than this many steps old
GUARD_MAX_STEPS = 100

#: besides the newest, about this many checkpoints per run stay in the file (evenly
#: spaced frames), for ``resume --check`` and for restarts from an earlier frame
CHECKPOINTS_KEPT = 8


@numba.njit(cache=True)
def step_seed(seed, t):
    """Deterministic 31-bit seed for the random numbers of the step starting at time `t`.

    Combines `seed` with `t` quantised to 1e-9 (splitmix64 hash), so that a resumed run
    (which restarts at exactly a stored time) draws the same numbers as the uninterrupted
    one. Usable in NumPy and in numba-compiled code.
    """
    n = np.int64(np.round(t * 1e9))
    gamma = np.uint64(0x9E3779B97F4A7C15)
    # splitmix64 adds gamma itself: its input is seed·gamma + n − gamma (mod 2⁶⁴)
    z = splitmix64(np.uint64(seed) * gamma + np.uint64(n) - gamma)
    return np.int64(z & np.uint64(0x7FFFFFFF))


def _skips(tracker, t) -> bool:
    """Whether `tracker` skips its call at `t` (see :class:`~pde_granular.checkpoint.ResumedInterrupts`)."""
    interrupt = getattr(tracker, "interrupt", None)
    return isinstance(interrupt, ResumedInterrupts) and interrupt.skip_at == t


class _ResumedTracker(TrackerBase):
    """A rebuilt tracker as py-pde sees it in a resumed run: it forwards everything to
    the tracker, except the call at the restart time that it already had (see
    :class:`~pde_granular.checkpoint.ResumedInterrupts`)."""

    def __init__(self, inner):  # noqa: D107 - no TrackerBase.__init__: the interrupt is inner's
        self.inner = inner

    @property
    def interrupt(self):
        return self.inner.interrupt

    @interrupt.setter
    def interrupt(self, value):
        self.inner.interrupt = value

    def initialize(self, field, info=None):
        return self.inner.initialize(field, info)

    def handle(self, field, t):
        if not _skips(self.inner, t):
            self.inner.handle(field, t)

    def finalize(self, info=None):
        return self.inner.finalize(info)


class _PhantomTracker(TrackerBase):
    """Stands in, on resume, for a tracker that could not be rebuilt: it keeps the
    tracker's interrupt times (adaptive steps end at interrupts) and does nothing."""

    def __init__(self, interrupts, *, original: str = "", reason: str = ""):
        super().__init__(interrupts=interrupts)
        self.original = original
        self.reason = reason

    def handle(self, field, t):
        pass


# -- storage -----------------------------------------------------------------------------
class _SeriesState:
    """Where the next rows of one tracker's series go: tracker row `written` is file
    row `file_len`; rows at times ≤ `t_floor` are already in the file."""

    def __init__(self, file_len: int = 0, written: int = 0, t_floor: float = -math.inf):
        self.file_len, self.written, self.t_floor = file_len, written, t_floor


def _solver_checkpoint(solver_info) -> dict:
    """The state a solver needs to continue exactly (see the module docstring)."""
    if not isinstance(solver_info, dict):
        return {"kind": "stateless"}
    key = solver_info.get("checkpoint_key")
    if key is not None:
        from .numerics.solvers.continuous_scipy import checkpoint_source

        source = checkpoint_source(key)
        if source is not None:
            return source.checkpoint()
    if solver_info.get("dt_adaptive"):
        return {"kind": "adaptive-dt", "dt": float(solver_info["dt"])}
    return {"kind": "stateless"}


class _RunRecorder:
    """What the storage writes with each frame besides the state: the new rows of the
    trackers' series and the checkpoint (solver state, interrupts, tracker states)."""

    def __init__(self, eq, roster: list, series: dict, keep_every: int = 1):
        self.eq = eq
        self.roster = roster  # [role, name, tracker] in the order py-pde calls them
        self.series = series  # name -> _SeriesState
        self.keep_every = keep_every  # checkpoints kept: every keep_every-th frame, newest
        self.solver_info = None

    def pending_series(self):
        out, commits, lens = {}, [], {}
        for role, name, tr in self.roster:
            if role != "user" or isinstance(tr, _PhantomTracker):
                continue
            data = tracker_series(tr)
            st = self.series.setdefault(name, _SeriesState())
            lens[name] = st.file_len
            if not data:
                continue
            n = len(data["times"])
            if n <= st.written:
                continue
            keep = data["times"][st.written : n] > st.t_floor
            m = int(np.count_nonzero(keep))
            if m:
                out[name] = {
                    k: (st.file_len, np.asarray(v[st.written : n])[keep]) for k, v in data.items()
                }
            commits.append((st, n, m))
            lens[name] = st.file_len + m
        return out, commits, lens

    @staticmethod
    def commit(commits) -> None:
        for st, n, m in commits:
            st.written = n
            st.file_len += m

    def tracker_state(self, tr, series_len: int) -> dict:
        keys = set(tracker_series(tr))
        state = {}
        for k, v in vars(tr).items():
            if k == "interrupt":
                continue
            if k in keys:
                state[k] = {
                    "__series__": k,
                    "kind": "ndarray" if isinstance(v, np.ndarray) else "list",
                }
            else:
                state[k] = encode(v, self.eq)
        return {"vars": state, "series_len": int(series_len)}

    def checkpoint(self, t: float, lens: dict):
        arrays: dict = {}
        solver = split_arrays(_solver_checkpoint(self.solver_info), arrays)
        entries = []
        for role, name, tr in self.roster:
            interrupt = getattr(tr, "interrupt", None)
            entry = {
                "role": role,
                "name": name,
                "t_next": interrupt_next(interrupt),
                "class": ref_of(type(tr)) or type(tr).__qualname__,
            }
            try:
                entry["interrupt"] = encode(interrupt)
            except NotRestorable:
                entry["interrupt"] = None
            if isinstance(tr, _PhantomTracker):
                entry.update({"class": tr.original, "state": None, "reason": tr.reason})
            elif role == "user":
                try:
                    entry["state"] = self.tracker_state(tr, lens.get(name, 0))
                except NotRestorable as err:
                    entry.update(state=None, reason=str(err))
            entries.append(entry)
        meta = {"version": 1, "t": float(t), "solver": solver, "trackers": entries}
        return meta, arrays


class BlowUpGuard(TrackerBase):
    """Stop a run when its state stops being finite or physical; keep the last good state.

    Args:
        check: optional ``check(state) -> str | None`` returning an error message when
            the state is unphysical (e.g. a negative thickness)
        bound: |values| above this count as a blow-up
        interrupts: how often to check (simulation time)
        progress: optional object with ``update(t)`` called at every check (the progress
            bar rides on the guard, so it adds no interrupts that could change the steps)

    A check costs a min and a max over the state (NaN propagates through both), the
    model's check and a copy into a preallocated buffer.
    """

    def __init__(self, check=None, *, bound: float = 1e12, interrupts=1.0, progress=None):
        super().__init__(interrupts=interrupts)
        self.check = check
        self.bound = bound
        self.progress = progress
        self.last_good = None
        self.t_last_good = None
        self.failure: str | None = None
        self.t_failure: float | None = None

    def initialize(self, field, info=None):
        t = float(info.get("controller", {}).get("t_start", 0.0)) if isinstance(info, dict) else 0.0
        self._test(field, t, initial=True)
        return super().initialize(field, info)

    def _test(self, field, t, initial=False):
        data = field.data
        msg = None
        with np.errstate(invalid="ignore"):
            if np.iscomplexobj(data):
                lo, hi = 0.0, float(np.max(np.abs(data)))
            else:
                lo, hi = float(data.min()), float(data.max())
        if not (math.isfinite(lo) and math.isfinite(hi)):
            msg = f"the state became non-finite (NaN/inf) at t={t:g}"
        elif max(-lo, hi) > self.bound:
            msg = f"the state blew up (|value| > {self.bound:g}) at t={t:g}"
        elif self.check is not None:
            reason = self.check(field)
            if reason:
                msg = f"{reason} at t={t:g}"
        if msg:
            if initial:
                raise ParameterError(f"invalid initial state: {msg}")
            self.failure, self.t_failure = msg, t
            raise StopIteration(msg)
        if self.last_good is None or self.last_good.data.shape != data.shape:
            self.last_good = field.copy()
        else:
            self.last_good.data[...] = data
        self.t_last_good = t
        if self.progress is not None:
            self.progress.update(t)

    def handle(self, field, t):
        if not _skips(self, t):
            self._test(field, t)


class _GuardedStorageTracker(StorageTracker):
    """Storage tracker that writes a frame only after the guard has passed it, so a
    blown-up or unphysical state never enters the file (the last stored frame is the
    last good state); with each frame it writes the recorder's extras, and at the end
    the final state (so the last frame is the state at ``t_end``)."""

    def __init__(
        self,
        storage,
        guard: BlowUpGuard,
        *,
        interrupts,
        recorder=None,
        fixed_dt: float | None = None,
    ):
        super().__init__(storage, interrupts=interrupts)
        self.guard = guard
        self.recorder = recorder
        self.fixed_dt = fixed_dt
        self._state = None
        self._t_frame = -math.inf  # time of the last frame in the file

    def initialize(self, field, info=None):
        self._state = field  # the controller's state object, advanced in place
        if self.recorder is not None and isinstance(info, dict):
            self.recorder.solver_info = info.get("solver")
        return super().initialize(field, info)

    def handle(self, field, t):
        if self.guard.failure is not None:
            return
        self.guard._test(field, t)  # raises StopIteration (run stops) if the state is bad
        self._store(field, t)

    def _store(self, field, t):
        extras, commits = None, None
        if self.recorder is not None:
            series, commits, lens = self.recorder.pending_series()
            extras = {
                "series": series,
                "checkpoint": self.recorder.checkpoint(t, lens),
                "keep_every": self.recorder.keep_every,
            }
        if self.storage.append_frame(field, float(t), extras) and commits:
            self.recorder.commit(commits)
        self._t_frame = max(self._t_frame, float(t))

    def finalize(self, info=None):
        ctrl = info.get("controller", {}) if isinstance(info, dict) else {}
        t = ctrl.get("t_final")
        if (
            self.guard.failure is None
            and ctrl.get("successful")
            and self._state is not None
            and t is not None
        ):
            try:
                self.guard._test(self._state, t)  # the final state is checked too
            except StopIteration:
                pass
            else:
                # the last frame is the final state, unless a frame was stored one fixed
                # step before it (the storage fires within half a step before its time,
                # and py-pde then takes one more step past t_end − 1e-6·dt)
                gap = max(1e-12 * max(1.0, abs(t)), (1 + 1e-6) * (self.fixed_dt or 0.0))
                if t > self._t_frame + gap:
                    self._store(self._state, t)
        super().finalize(info)


def _aligned(interval: float, dt: float | None) -> float:
    """`interval` rounded to a whole number of fixed steps (at least one step)."""
    if not dt:
        return interval
    return max(round(interval / dt), 1) * dt


def _is_explicit_fixed(solver, dt, solver_kwargs) -> bool:
    return (
        isinstance(solver, str)
        and is_explicit_fixed(solver)
        and dt is not None
        and not solver_kwargs.get("adaptive", False)
    )


def check_model_dt(eq, dt: float, state, solver: str = "euler") -> float:
    """Check a fixed explicit step `dt` against the model's stability limit: calls
    ``eq.check_dt(dt, state.grid, solver=solver)``
    (:meth:`~pde_granular.pdes.base.GranularPDE.check_dt`), which raises
    :class:`~pde_granular.errors.ParameterError` naming dt and the limit. Models
    without the hook (plain py-pde PDEs), and solvers that are not explicit fixed-step
    (:func:`~pde_granular.numerics.solvers.is_explicit_fixed`), are not checked."""
    check = getattr(eq, "check_dt", None)
    if check is None or not (isinstance(solver, str) and is_explicit_fixed(solver)):
        return dt
    names = list(inspect.signature(check).parameters)
    if names[:2] != ["dt", "grid"]:  # TODO(remove): the old (dt, dx, z0_max, delta_min)
        return _check_dt_by_bounds(eq, check, dt, state, solver)
    return check(dt, state.grid, solver=solver)


def _check_dt_by_bounds(eq, check, dt, state, solver):
    """The deep-layer model's former ``check_dt(dt, dx, z0_max, delta_min)``: `dx` the
    smallest spacing, ``<field>_max``/``<field>_min`` from `state`. TODO(remove) once
    every model has ``check_dt(dt, grid, solver=...)``."""
    params = inspect.signature(check).parameters
    labels = list(getattr(eq, "field_names", ()) or [])
    fields = list(state) if hasattr(state, "fields") else [state]
    values = {"dx": float(min(state.grid.discretization)), "grid": state.grid, "solver": solver}
    for i, f in enumerate(fields):
        label = f.label or (labels[i] if i < len(labels) else f"field{i}")
        values[f"{label}_max"] = float(np.max(f.data))
        values[f"{label}_min"] = float(np.min(f.data))
    args = {}
    for name, par in list(params.items())[1:]:
        if name in values:
            args[name] = values[name]
        elif par.default is inspect.Parameter.empty:
            warnings.warn(
                f"{type(eq).__name__}.check_dt needs {name!r}, which simulate "
                "cannot provide: the time step was not checked",
                stacklevel=3,
            )
            return dt
    return check(dt, **args)


def _nan_failure(err: BaseException) -> bool:
    """A solver error that means the state became NaN or the step size collapsed."""
    if not isinstance(err, (RuntimeError, FloatingPointError)):
        return False
    msg = str(err)
    return "NaN" in msg or "Not-A-Number" in msg or "step size" in msg.lower() or "dt < " in msg


def simulate(
    eq,
    state,
    t_end: float,
    *,
    dt: float | None = None,
    t_start: float = 0.0,
    solver: str = "euler",
    backend: str = "numba",
    trackers=(),
    storage: str | Path | SafeFileStorage | None = None,
    store_interval: float | None = None,
    info: dict | None = None,
    quiet: bool = True,
    guard_interval: float | None = None,
    live: bool | None = None,
    movie=None,
    options: RunOptions | None = None,
    _restore: dict | None = None,
    **solver_kwargs,
):
    """Solve `eq` from `state` over [t_start, t_end] with guards, trackers and storage.

    Returns ``(final_state, solver_info)``. Raises
    :class:`~pde_granular.errors.ParameterError` before any work for bad times or a
    step above the model's stability limit, and
    :class:`~pde_granular.errors.SimulationBlowUp` (with the last good state, which is
    also appended to the storage) if the run produced a NaN/inf or an unphysical state.
    Any other exception leaves the stored file with ``status="failed"`` and is re-raised.

    `storage`: a path (a new file) or a :class:`SafeFileStorage` (``write_mode="append"``
    continues a file; frames then continue on the stored time grid). `live`/`movie`:
    live plot / mp4 of it. `options`: :class:`~pde_granular.run_options.RunOptions`
    (live plot, movie, progress bar, default stored attributes); default: the options in
    force (:func:`~pde_granular.run_options.run_options`, set by the command line).
    """
    opts = options if options is not None else current_run_options()
    t_start = check_finite("t_start", t_start)
    t_end = check_finite("t_end", t_end)
    if not t_end > t_start:
        raise ParameterError(f"t_end={t_end:g} must be larger than the start time {t_start:g}")
    if dt is not None:
        dt = check_step("dt", dt)
    if store_interval is not None:
        store_interval = check_step("store_interval", store_interval)
    if guard_interval is not None:
        guard_interval = check_step("guard_interval", guard_interval)
    if _is_explicit_fixed(solver, dt, solver_kwargs):
        check_model_dt(eq, dt, state, solver)
    span = t_end - t_start
    fixed_dt = (
        dt if (dt and not solver_kwargs.get("adaptive") and solver not in SCIPY_SOLVERS) else None
    )
    if guard_interval is None:
        guard_interval = (
            min(max(span / 200, 10 * fixed_dt), GUARD_MAX_STEPS * fixed_dt)
            if fixed_dt
            else span / 200
        )
    guard_interval = _aligned(max(guard_interval, 1e-12), fixed_dt)
    restore = _restore or {}
    progress = None
    if not quiet and opts.progress is not False:
        progress = ProgressBar(t_start, t_end, desc=type(eq).__name__)
    guard = BlowUpGuard(
        getattr(eq, "check_state", None),
        interrupts=restore.get("guard") or guard_interval,
        progress=progress,
    )
    user = list(trackers)
    names = dict(restore.get("names") or {})
    taken = set(names.values())
    for tr in user:
        if id(tr) in names:
            continue
        base = name = type(tr).__name__
        k = 1
        while name in taken:
            k += 1
            name = f"{base}_{k}"
        names[id(tr)] = name
        taken.add(name)
    roster = [["guard", "guard", guard]] + [["user", names[id(tr)], tr] for tr in user]
    all_trackers = [
        guard,
        *(
            _ResumedTracker(tr)
            if isinstance(getattr(tr, "interrupt", None), ResumedInterrupts)
            else tr
            for tr in user
        ),
    ]
    store = None
    if storage is not None:
        info = dict(info or {})
        for key, value in (opts.info or {}).items():
            if info.get(key) in (None, "", {}):
                info[key] = value
        if hasattr(eq, "spec"):
            info.setdefault("model", eq.spec())
            if "seed" not in info or info["seed"] is None:
                seed = info["model"].get("kwargs", {}).get("seed")
                if seed is not None:
                    info["seed"] = seed
        store_interval = store_interval or span / 100
        scalar_kw = {
            k: v
            for k, v in solver_kwargs.items()
            if isinstance(v, (int, float, str, bool)) and k != "restart"
        }
        array_kw = {
            k: v
            for k, v in solver_kwargs.items()
            if k not in scalar_kw
            and k != "restart"
            and (isinstance(v, np.ndarray) or hasattr(v, "tocsc"))
        }
        info.setdefault(
            "solver",
            {
                "name": solver if isinstance(solver, str) else getattr(solver, "name", str(solver)),
                "dt": dt,
                "backend": backend,
                "store_interval": store_interval,
                "guard_interval": guard_interval,
                "kwargs": scalar_kw,
            },
        )
        info.setdefault("t_range", [t_start, t_end])
        if isinstance(storage, SafeFileStorage):
            store = storage
            store.info.update(info)
        else:
            store = SafeFileStorage(storage, info=info)
        if array_kw:
            arrays: dict = {}
            store._solver_arrays = (split_arrays(array_kw, arrays), arrays)
        interrupts = restore.get("storage") or ConstantInterrupts(store_interval)
        series = dict(restore.get("series") or {})
        if store.write_mode == "append" and not restore.get("storage"):
            times = _stored_times(store)
            if times:
                # continue the *ideal* frame grid t0 + k·interval after the last frame (a
                # stored time is the nearest solver step, off the grid by up to dt/2)
                t0 = float((store.info.get("t_range") or [times[0]])[0])
                k = math.floor((times[-1] - t0) / store_interval + 0.5) + 1
                interrupts = ConstantInterrupts(store_interval, t_start=t0 + k * store_interval)
            stored = read_trackers(store.filename) if store.filename.is_file() else {}
            for name in names.values():
                if name in stored and name not in series and "times" in stored[name]:
                    old = stored[name]["times"]
                    series[name] = _SeriesState(
                        len(old), 0, float(old[-1]) if len(old) else -math.inf
                    )
        frames = span / store_interval
        recorder = _RunRecorder(
            eq, roster, series, keep_every=max(1, math.ceil(frames / CHECKPOINTS_KEPT))
        )
        st_tracker = _GuardedStorageTracker(
            store, guard, interrupts=interrupts, recorder=recorder, fixed_dt=fixed_dt
        )
        all_trackers.append(st_tracker)
        roster.append(["storage", "storage", st_tracker])
    live = opts.live if live is None else live
    movie = opts.movie if movie is None else movie
    live_tracker = None
    if live or movie:
        from .trackers.live_plot import LivePlotTracker

        live_tracker = LivePlotTracker(
            interrupts=_aligned(max(span / 100, 1e-9), fixed_dt),
            movie=movie,
            frames_dir=opts.frames_dir,
            title=type(eq).__name__,
        )
        all_trackers.append(live_tracker)
        roster.append(["live", "live", live_tracker])
    for phantom in restore.get("tail") or ():
        all_trackers.append(phantom)
        roster.append(["other", "other", phantom])
    try:
        final = eq.solve(
            state,
            t_range=(t_start, t_end),
            dt=dt,
            tracker=all_trackers,
            backend=backend,
            solver=solver,
            ret_info=True,
            **solver_kwargs,
        )
    except BaseException as err:
        if store is not None:
            _save_after_failure(store, guard, f"failed: {type(err).__name__}: {err}")
        if progress is not None:
            progress.close()
        if live_tracker is not None:
            live_tracker.close()
        if _nan_failure(err) and guard.t_last_good is not None:
            raise SimulationBlowUp(
                f"{type(eq).__name__}: the solver failed ({err}); the run was stopped and the "
                f"last good state (t={guard.t_last_good:g}) was kept",
                t=math.nan,
                last_good_state=guard.last_good,
                t_last_good=guard.t_last_good,
            ) from err
        raise
    final, sinfo = final if isinstance(final, tuple) else (final, {})
    controller = sinfo.get("controller", {}) if isinstance(sinfo, dict) else {}
    if guard.failure is None and controller.get("successful", True):
        try:  # the final state (checked by the storage tracker already if there is one)
            guard._test(final, float(controller.get("t_final", t_end)))
        except StopIteration:
            pass
    if progress is not None:
        if guard.failure is None and controller.get("successful", True):
            progress.update(t_end, force=True)
        progress.close()
    if live_tracker is not None:
        live_tracker.close()
    if guard.failure is not None:
        if store is not None:
            _save_after_failure(store, guard, f"blew_up: {guard.failure}")
        name = type(eq).__name__
        raise SimulationBlowUp(
            f"{name}: {guard.failure}; the run was stopped and the last good state "
            f"(t={guard.t_last_good:g}) was kept",
            t=guard.t_failure,
            last_good_state=guard.last_good,
            t_last_good=guard.t_last_good,
        )
    if controller and not controller.get("successful", True):
        reason = controller.get("stop_reason")
        if store is not None:
            store.write_attributes(status=f"stopped: {reason}")
        if reason == "User interrupted simulation":
            raise KeyboardInterrupt(reason)
        raise SimulationBlowUp(
            f"{type(eq).__name__}: run stopped: {reason}",
            t=controller.get("t_final", math.nan),
            last_good_state=guard.last_good,
            t_last_good=guard.t_last_good,
        )
    return final, sinfo


def _save_after_failure(store: SafeFileStorage, guard: BlowUpGuard, status: str) -> None:
    try:
        if guard.last_good is not None:
            times = _stored_times(store)
            if not times or guard.t_last_good > times[-1] + 1e-12:
                store.append_state(guard.last_good, guard.t_last_good)
        store._is_writing = False
        if store.filename.exists():
            store.write_attributes(status=status)
    except Exception as err:  # never hide the original error
        warnings.warn(f"could not finalise {store.filename}: {err}", stacklevel=2)


def _rebuild_trackers(meta, eq, stored_series: dict, path) -> tuple[dict, list, bool]:
    """The ``_restore`` argument of :func:`simulate` from a checkpoint; also the list of
    restored user trackers and whether every tracker came back with its state."""
    restore = {"names": {}, "series": {}, "tail": []}
    user, complete = [], True
    t_restart = float(meta["t"])
    handled = True  # the trackers before the storage had their call at the restart time
    for entry in meta.get("trackers", []):
        role = entry.get("role")
        if role == "storage":
            handled = False
        interrupt = None
        if entry.get("interrupt") is not None:
            try:
                interrupt = ResumedInterrupts(
                    decode(entry["interrupt"]), entry.get("t_next"), t_restart if handled else None
                )
            except Exception:  # noqa: BLE001
                interrupt = None
        if role in ("guard", "storage"):
            restore[role] = interrupt
            continue
        tracker, reason = None, entry.get("reason") or ""
        state = entry.get("state")
        if role == "user" and state is not None:
            name = entry["name"]
            n = int(state.get("series_len", 0))
            series = {k: np.asarray(v)[:n] for k, v in (stored_series.get(name) or {}).items()}
            try:
                cls = import_ref(entry["class"])
                tracker = cls.__new__(cls)
                tracker.__dict__.update(
                    {k: decode(x, eq, series) for k, x in state["vars"].items()}
                )
                tracker.interrupt = interrupt if interrupt is not None else ConstantInterrupts(1.0)
                restore["series"][name] = _SeriesState(n, len(getattr(tracker, "times", []) or []))
            except Exception as err:  # noqa: BLE001
                tracker, reason = None, f"{type(err).__name__}: {err}"
        if tracker is None:
            complete = False
            tracker = _PhantomTracker(
                interrupt if interrupt is not None else math.inf,
                original=str(entry.get("class")),
                reason=reason,
            )
            if role == "user":
                warnings.warn(
                    f"{path}: tracker {entry.get('name')} ({entry.get('class')}) could "
                    f"not be rebuilt ({reason or 'no state stored'}): its series stop at "
                    "the restart, its interrupt times are kept",
                    stacklevel=2,
                )
        if role == "user":
            restore["names"][id(tracker)] = entry["name"]
            user.append(tracker)
        else:  # the live plot of the first run, ...: keep its interrupt times
            restore["tail"].append(tracker)
    return restore, user, complete


def resume(path, t_end: float | None = None, *, quiet: bool = True, backend: str | None = None):
    """Continue the run stored in `path` from its last frame to `t_end` (default: the
    stored end time). Frames are appended to the same file. Returns ``(state, info)``;
    ``info["resume"]`` says whether the solver state and every tracker came back
    (``"exact"``) and lists what did not.

    The file is read back completely first (:func:`verify_trajectory`): a damaged file
    raises :class:`~pde_granular.errors.CorruptedFileError` and nothing is appended. A
    run that already reaches `t_end` is complete: nothing is done and
    ``info["complete"]`` is True. See the module docstring for the resume contract.
    """
    import h5py

    from .pdes.base import GranularPDE

    path = Path(path)
    attrs = read_attributes(path)
    if "model" not in attrs:
        raise GranularError(f"{path} holds no model spec (attribute 'model'): it cannot be resumed")
    if t_end is not None:
        t_end = check_finite("t_end", t_end)
    checked = verify_trajectory(path)
    n = checked["frames"]
    if n == 0:
        raise GranularError(f"{path} holds no frame to resume from")
    store = open_trajectory(path)
    try:
        state = store[n - 1]
        t_last = float(store.times[n - 1])
    finally:
        store.close()
    with _h5_read(path) as f:
        ck = read_checkpoint(f, n - 1)
        stored_series = (
            {name: {k: np.asarray(v) for k, v in g.items()} for name, g in f["trackers"].items()}
            if "trackers" in f
            else {}
        )
        array_kw = {}
        if "solver_arrays" in f:
            grp = f["solver_arrays"]
            array_kw = join_arrays(
                json.loads(grp.attrs["kwargs"]), {k: np.asarray(grp[k][()]) for k in grp}
            )
    solver = dict(attrs.get("solver") or {})
    t_range = list(attrs.get("t_range") or [0.0, t_last])
    if t_end is None:
        t_end = float(t_range[1])
    tol = 1e-9 * max(1.0, abs(t_end))
    kw = solver.get("kwargs") or {}
    if solver.get("dt") and not kw.get("adaptive") and solver.get("name") not in SCIPY_SOLVERS:
        tol = max(tol, 0.5 * float(solver["dt"]))  # fixed steps end within half a step
    if t_end < t_last - tol:
        raise ParameterError(
            f"t_end={t_end:g} is before the last stored time {t_last:g}: the "
            "stored run already goes further (give a larger --t-end)"
        )
    if t_end <= t_last + tol:
        if attrs.get("status") == "running":  # killed after its last frame
            with _retry_locked(lambda: h5py.File(path, "a")) as f:
                f.attrs["status"] = json.dumps("finished")
        return state, {"complete": True, "t_final": t_last, "frames": n}
    try:
        eq = GranularPDE.from_spec(attrs["model"])
    except (ImportError, AttributeError, TypeError) as err:
        raise GranularError(
            f"{path}: the model {attrs['model'].get('class')!r} cannot be rebuilt "
            f"({type(err).__name__}: {err}); is the module that defines it "
            "importable?"
        ) from err
    if getattr(eq, "is_sde", False):
        warnings.warn(
            "this model uses py-pde's built-in noise, whose random stream restarts "
            "on resume: the continued run is not the uninterrupted one (use "
            "step_seed, see pde_granular.runner)",
            stacklevel=2,
        )
    kwargs = dict(solver.get("kwargs") or {})
    kwargs.update(array_kw)
    dt = solver.get("dt")
    notes, restore, user = [], None, []
    if ck is None:
        notes.append(
            "no checkpoint stored with the last frame (an older file, or a frame "
            "appended after a failure): solver and trackers restart"
        )
    else:
        meta, arrays = ck
        t_last = float(meta.get("t", t_last))
        restore, user, complete = _rebuild_trackers(meta, eq, stored_series, path)
        if not complete:
            notes.append("a tracker could not be rebuilt (its interrupt times are kept)")
        sol = join_arrays(meta.get("solver") or {}, arrays)
        kind = sol.get("kind")
        if kind == "adaptive-dt":
            dt = float(sol["dt"])
        elif kind == "scipy-continuous":
            if sol.get("unsupported"):
                notes.append(sol["unsupported"])
                warnings.warn(f"{path}: {sol['unsupported']}", stacklevel=2)
            else:
                kwargs["restart"] = sol
    resumed = list(attrs.get("resumed") or [])
    resumed.append({"t": t_last, "at": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    params = dict(attrs.get("params") or {})
    if "t_end" in params:
        params["t_end"] = t_end
    info = {
        "t_range": [t_range[0], t_end],
        "resumed": resumed,
        "status": "running",
        "solver": solver,
        "params": params,
    }
    prepare_append(path, n, t_last, ck[0] if ck else None)
    storage = SafeFileStorage(path, write_mode="append", info=info)
    final, sinfo = simulate(
        eq,
        state,
        t_end,
        t_start=t_last,
        dt=dt,
        solver=solver.get("name", "euler"),
        backend=backend or solver.get("backend", "numba"),
        trackers=user,
        storage=storage,
        store_interval=solver.get("store_interval"),
        guard_interval=solver.get("guard_interval"),
        quiet=quiet,
        info=info,
        _restore=restore,
        **kwargs,
    )
    sinfo = dict(sinfo) if isinstance(sinfo, dict) else {}
    sinfo["resume"] = {
        "exact": not notes,
        "notes": notes,
        "trackers": [type(t).__name__ for t in user],
    }
    return final, sinfo


def check_resume(path, *, fraction: float = 0.5, workdir=None) -> dict:
    """Check that the run stored in `path` is resumable: copy it, cut the copy after
    `fraction` of its frames, resume the copy to the stored end time and compare every
    frame and every tracker series with the original. Returns ``{"frames", "cut_at",
    "max_abs_diff", "max_time_diff", "max_tracker_diff", "resumed_frames", "tolerance",
    "exact", "ok"}``; the original is not touched. `tolerance` is 1e-10 when the cut
    frame has a complete checkpoint (solver state and trackers, see the module
    docstring), else 1e3·rtol·max|state| (the step-size control restarts).

    For model authors: 0.0 means the model keeps its whole evolving state in the fields
    and its noise, if any, follows the resume contract.
    """
    import shutil
    import tempfile

    import h5py

    path = Path(path)
    attrs = read_attributes(path)
    verify_trajectory(path)
    src = open_trajectory(path)
    n = len(src)
    if n < 3:
        src.close()
        raise GranularError(f"{path}: {n} frames; at least 3 are needed to check a resume")
    times, data = np.asarray(src.times[:n]), np.asarray(src.data[:n])
    src.close()
    original_series = read_trackers(path)
    cut = min(max(int(round(n * fraction)), 1), n - 2)
    with _h5_read(path) as f:  # cut at the stored checkpoint nearest to the fraction
        kept = sorted(
            int(k)
            for k in (f["checkpoints"] if "checkpoints" in f else ())
            if k.isdigit() and 1 <= int(k) <= n - 2
        )
    if kept:
        cut = min(kept, key=lambda k: (abs(k - n * fraction), k))
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        copy = Path(tmp) / path.name
        shutil.copy(path, copy)
        with h5py.File(copy, "a") as f:
            f["data"].resize((cut + 1, *f["data"].shape[1:]))
            f["times"].resize((cut + 1,))
            f.attrs["data_length"] = json.dumps(cut + 1)
            f.attrs["status"] = json.dumps("running")
        t_end = (attrs.get("t_range") or [0.0, float(times[-1])])[1]
        _, rinfo = resume(copy, t_end, quiet=True)
        res = open_trajectory(copy)
        m = len(res)
        rt, rd = np.asarray(res.times[:m]), np.asarray(res.data[:m])
        res.close()
        resumed_series = read_trackers(copy)
    k = min(m, n)
    exact = bool(rinfo.get("resume", {}).get("exact"))
    solver = attrs.get("solver") or {}
    kw = solver.get("kwargs") or {}
    rtol = kw.get("rtol", kw.get("tolerance"))
    if exact or (solver.get("dt") and not kw.get("adaptive") and rtol is None):
        expected = 1e-10  # the same steps: round-off only
    else:  # the step-size control restarts; agreement to tolerance
        expected = 1e3 * float(rtol or 1e-6) * max(1.0, float(np.max(np.abs(data))))
    diff = float(np.max(np.abs(rd[:k] - data[:k])))
    tdiff = 0.0
    for name, cols in original_series.items():
        other = resumed_series.get(name, {})
        for key, values in cols.items():
            if key not in other or other[key].shape != values.shape:
                tdiff = math.inf
                continue
            a, b = np.asarray(other[key], float), np.asarray(values, float)
            if np.any(np.isnan(a) != np.isnan(b)):
                tdiff = math.inf
            elif values.size:
                ok = ~np.isnan(a)
                tdiff = max(tdiff, float(np.max(np.abs(a[ok] - b[ok]), initial=0.0)))
    return {
        "frames": n,
        "cut_at": float(times[cut]),
        "resumed_frames": m,
        "max_abs_diff": diff,
        "max_time_diff": float(np.max(np.abs(rt[:k] - times[:k]))),
        "max_tracker_diff": tdiff,
        "tolerance": expected,
        "exact": exact,
        "ok": bool(m == n and diff <= expected and tdiff <= expected),
    }
