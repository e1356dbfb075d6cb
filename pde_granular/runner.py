"""Running a model: solver, trackers, guarded against blow-up, stored crash-safely, resumable.

:func:`simulate` is the one place where scenes (and users) hand a PDE to py-pde:

    state, info = simulate(eq, state, t_end=100, dt=0.01, trackers=[front],
                           storage="run.h5", store_interval=1.0,
                           info=run_info("front", p))

* a :class:`BlowUpGuard` checks the state (finite, plus the model's own physical
  check ``eq.check_state(state) -> str | None``) and stops the run with a
  :class:`~pde_granular.errors.SimulationBlowUp` that carries the last good state;
* trajectories go to a :class:`SafeFileStorage` (the py-pde ``FileStorage`` layout:
  datasets ``data`` and ``times``, JSON attributes; readable with plain h5py and with
  ``pde.FileStorage(path, write_mode="readonly")``), which is closed between frames, so
  a run killed at any moment (SIGKILL included) leaves a readable file with every frame
  written so far; after an exception or a NaN the file keeps its attributes, the last
  good state and ``status`` = ``"blew_up"``/``"failed"``;
* a progress bar (tqdm) appears when a run lasts more than ~2 s (environment variable
  ``PDE_GRANULAR_PROGRESS_DELAY``), unless ``quiet`` (the CLI's ``--quiet``/``--json``);
* ``live=True`` (or :func:`run_options`, which the CLI sets for ``--live``/``--movie``)
  adds a :class:`~pde_granular.plotting.LivePlotTracker`.

Stored attributes (all JSON): ``scene``, ``params``, ``seed``, ``versions``, ``created``,
``model`` (``GranularPDE.spec()``), ``solver`` (name, dt, backend, scalar kwargs, store
and guard intervals), ``t_range``, ``status`` (``running``/``finished``/``blew_up``/
``failed``/``stopped``), ``field_attributes`` (py-pde, grid and labels), and after a
resume ``resumed`` (list of restart times). Tracker data with ``times`` go to the group
``trackers/<ClassName>`` when the run ends (see :func:`read_trackers`).

Resume contract (:func:`resume`, ``pde-granular resume FILE.h5 [--t-end T]``)
----------------------------------------------------------------------------
A stored run is continued from its last frame with the model rebuilt from the stored
``model`` spec and the stored solver settings. For model authors this means:

1. **Everything that evolves is in the state.** Scalar ODE variables are uniform fields
   in the ``FieldCollection`` (see the py-pde notes), so they are stored and restored
   with every frame. Anything kept outside the state (post-step-hook data, caches) is
   *not* restored.
2. **The constructor arguments are the model.** Call ``self._store_spec(...)`` with every
   argument needed to rebuild it (``GranularPDE.from_spec``); they must be JSON-able
   (arrays and fields are converted).
3. **Noise is a function of (seed, time), not of a stream position.** A model that draws
   random numbers takes a ``seed`` constructor argument (stored in its spec, and in the
   ``seed`` attribute) and draws the numbers of the step starting at time ``t`` from a
   generator seeded with ``step_seed(seed, t)`` (an ``njit``-able helper here), e.g.
   ``np.random.seed(step_seed(seed, t))`` at the top of the compiled ``rhs`` (Euler), or
   ``np.random.default_rng(step_seed(seed, t))`` in NumPy code. A resumed run then draws
   exactly the numbers the uninterrupted run drew. py-pde's own ``noise=`` option uses one
   global stream that restarts on resume: it is *not* resume-reproducible (``resume``
   warns about it).
4. Fixed-step solvers resume to the uninterrupted answer up to round-off (the step grid
   is the same); adaptive and SciPy solvers restart their step-size control, so they
   agree only to their tolerance. Only scalar solver keyword arguments are stored
   (``jac_sparsity`` is not: a resumed SciPy run works without it, more slowly).
   Trackers are not stored: a resumed run has only the guard and the storage (tracker
   series stored by the first run stay in the file).

Scene contract (sweeps, ``pde-granular sweep --continuation``)
--------------------------------------------------------------
* pass ``storage=ctx.out`` to :func:`simulate` for the main run (the sweep stores each
  point there and hands its last frame to the next point);
* start from ``state = initial_state_or(ctx, my_initial_state)``, which returns the
  state given by a continuation sweep (``ctx.initial_state`` or
  ``ctx.initial_state_path``) when it fits the grid, else ``my_initial_state``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time
import warnings
from pathlib import Path

import numba
import numpy as np
import pde
from pde.storage.file import FileStorage
from pde.tools.misc import hdf_write_attributes
from pde.trackers.base import TrackerBase
from pde.storage.base import StorageTracker
from pde.trackers.interrupts import ConstantInterrupts

from .errors import GranularError, ParameterError, SimulationBlowUp

__all__ = ["simulate", "resume", "BlowUpGuard", "SafeFileStorage", "run_info",
           "package_versions", "read_attributes", "read_trackers", "open_trajectory",
           "run_options", "run_scene_recorded", "initial_state_or", "step_seed", "check_resume"]

# options set by the command line (``--live``/``--movie``) for every simulate() call of a
# scene; a scene does not need to pass them (see run_options)
RUN_OPTIONS: dict = {"live": False, "movie": None, "frames_dir": None, "progress": None,
                     "info": None}


@contextlib.contextmanager
def run_options(**options):
    """Temporarily set defaults for :func:`simulate` (``live``, ``movie``, ``frames_dir``,
    ``progress``, ``info`` = default stored attributes): the CLI wraps a scene in
    ``with run_options(live=True): ...`` (see :func:`run_scene_recorded`)."""
    unknown = set(options) - set(RUN_OPTIONS)
    if unknown:
        raise ParameterError(f"unknown run option(s) {sorted(unknown)}; allowed: {sorted(RUN_OPTIONS)}")
    old = dict(RUN_OPTIONS)
    RUN_OPTIONS.update(options)
    try:
        yield RUN_OPTIONS
    finally:
        RUN_OPTIONS.clear()
        RUN_OPTIONS.update(old)


def package_versions() -> dict:
    import scipy

    from . import __version__

    return {"pde_granular": __version__, "py-pde": pde.__version__, "numba": numba.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__,
            "python": sys.version.split()[0]}


def run_info(scene: str = "", params: dict | None = None, **extra) -> dict:
    """Attributes stored with every trajectory: scene, parameters, seed, versions, extras.

    The seed is taken from ``extra["seed"]``, else from ``params["seed"]`` (None if the
    run is deterministic).
    """
    from .scenes.registry import _jsonable

    params = dict(params or {})
    seed = extra.pop("seed", params.get("seed"))
    info = {"scene": scene, "params": _jsonable(params), "seed": _jsonable(seed),
            "versions": package_versions(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    info.update(_jsonable(extra))
    return info


@numba.njit(cache=True)
def step_seed(seed, t):
    """Deterministic 31-bit seed for the random numbers of the step starting at time `t`.

    Combines `seed` with `t` quantised to 1e-9 (splitmix64 hash), so that a resumed run
    (which restarts at exactly a stored time) draws the same numbers as the uninterrupted
    one. Usable in NumPy and in numba-compiled code.
    """
    n = np.int64(np.round(t * 1e9))
    z = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(n)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return np.int64(z & np.uint64(0x7FFFFFFF))


class SafeFileStorage(FileStorage):
    """py-pde ``FileStorage`` that survives being killed.

    * The file is closed between frames (py-pde ``keep_opened=False``): after each frame
      the HDF5 file is complete on disk, so a SIGKILL leaves a readable file with every
      frame written before it (tested by killing a run with ``kill -9``).
    * The attributes are written when writing starts (``status="running"``), so a run
      stopped by an exception still leaves a file whose grid can be reloaded; the frame
      count attribute (``data_length``) is kept current with every frame (py-pde reads
      ``min(len(times), data_length)`` frames).
    * A frame whose time is not later than the last stored one is dropped: py-pde 0.59
      stores the restart time twice when continuing a run in ``append`` mode.
    * It fixes py-pde 0.59's ``end_writing`` with ``keep_opened=False`` (which writes to
      the already closed file and raises ``AttributeError``).
    """

    def __init__(self, filename, *, info: dict | None = None, write_mode: str = "truncate_once",
                 compression: bool = True):
        info = dict(info or {})
        super().__init__(filename, info=dict(info), write_mode=write_mode, max_length=None,
                         compression=compression, keep_opened=False)
        if write_mode.startswith("truncate"):
            # py-pde read an old file of the same name: forget its attributes and shape
            self.close()
            self.info = info
            self._data_shape = None
            self._dtype = None
        else:
            self.info.update(info)

    #: how long (s) to wait for another process (e.g. ``pde-granular show``) that holds
    #: the HDF5 file lock, before giving up
    lock_timeout: float = 30.0

    def _open(self, mode="reading", info=None):
        """py-pde's ``_open``, retried while another process holds the HDF5 file lock."""
        deadline = time.monotonic() + self.lock_timeout
        while True:
            try:
                return super()._open(mode, info)
            except OSError as err:
                if "lock" not in str(err).lower() or time.monotonic() > deadline:
                    raise
                self._file = None
                time.sleep(0.05)

    # -- writing ---------------------------------------------------------------------
    # NB: py-pde reloads the file's attributes into ``self.info`` whenever it reopens the
    # file, so in-memory updates must be written while the file is open.
    def start_writing(self, field, info=None) -> None:
        mine = dict(self.info)
        for key, value in (info or {}).items():  # py-pde's diagnostics: keep our keys
            mine[key if key not in mine else f"pypde_{key}"] = value
        mine["status"] = "running"
        super().start_writing(field, mine)
        self._file.flush()
        self.close()

    def _append_data(self, data, time: float) -> None:
        self._open("appending")
        n = min(self._times.shape[0], self._data.shape[0])
        if n > 0 and time is not None and time <= float(self._times[n - 1]) + 1e-12 * max(1.0, abs(time)):
            self.close()  # duplicate restart frame (py-pde append mode)
            return
        if time is None:
            time = float(self._times[n - 1]) + 1 if n else 0.0
        self._data.resize((n + 1, *self._data.shape[1:]))
        self._data[n] = data
        self._times.resize((n + 1,))
        self._times[n] = time
        self._data_length = n + 1
        self.info["data_length"] = n + 1
        self._file.attrs["data_length"] = json.dumps(n + 1)
        self.close()

    def end_writing(self) -> None:
        if not self._is_writing:
            return
        mine = dict(self.info)
        self._open("appending")
        self.info.update(mine)
        if self.info.get("status") == "running":
            self.info["status"] = "finished"
        super().end_writing()

    def append_state(self, state, t: float) -> None:
        """Append one frame outside a running simulation (e.g. the last good state)."""
        if self._data_shape is None:
            self._data_shape = state.data.shape
            self._dtype = state.data.dtype
            self.info["field_attributes"] = state.attributes_serialized
            if not self.filename.exists():
                self._open("writing")
                self.close()
        self._append_data(state.data, t)
        self.write_attributes()

    def write_attributes(self, **updates) -> None:
        """Update attributes (JSON) in the file, e.g. ``status``."""
        self._open("appending")
        self.info.update(updates)
        hdf_write_attributes(self._file, self.info)
        self.close()

    def write_trackers(self, trackers) -> None:
        """Store the time series of trackers that have a ``times`` list."""
        series = {}
        for tr in trackers:
            data = tracker_series(tr)
            if data:
                name = type(tr).__name__
                k, base = 1, name
                while name in series:
                    k += 1
                    name = f"{base}_{k}"
                series[name] = data
        if not series:
            return
        self._open("appending")
        grp = self._file.require_group("trackers")
        for name, data in series.items():
            if name in grp:
                old = {key: np.asarray(grp[name][key]) for key in grp[name]}
                del grp[name]
                if set(old) == set(data):  # resumed run: append to the stored series
                    t_last = old["times"][-1] if len(old["times"]) else -math.inf
                    keep = np.asarray(data["times"]) > t_last + 1e-12
                    data = {k: np.concatenate([old[k], np.asarray(v)[keep]]) for k, v in data.items()}
            g = grp.create_group(name)
            for key, values in data.items():
                g.create_dataset(key, data=np.asarray(values))
        self.close()


def tracker_series(tracker) -> dict:
    """``{"times": ..., name: values}`` for the numeric list attributes of a tracker that
    have the same length as its ``times`` (FrontTracker: ``positions``) and hold scalars
    or short vectors per time (not whole fields), else ``{}``."""
    times = getattr(tracker, "times", None)
    if not isinstance(times, (list, np.ndarray)) or len(times) == 0:
        return {}
    out = {"times": np.asarray(times, float)}
    for key, value in vars(tracker).items():
        if key == "times" or key.startswith("_") or not isinstance(value, (list, np.ndarray)):
            continue
        if len(value) != len(times):
            continue
        try:
            arr = np.asarray(value, float)
        except (TypeError, ValueError):
            continue
        if arr.ndim == 1 or (arr.ndim == 2 and arr.shape[1] <= 16):  # no stored fields
            out[key] = arr
    return out


class _Progress:
    """tqdm bar over simulation time that only appears after `delay` wall seconds."""

    def __init__(self, t_start, t_end, delay: float | None = None, desc: str = ""):
        from tqdm import tqdm

        if delay is None:  # seconds before the bar appears (env var for tests/impatient users)
            delay = float(os.environ.get("PDE_GRANULAR_PROGRESS_DELAY", "2"))

        self.t0 = t_start
        self.bar = tqdm(total=t_end - t_start, delay=delay, desc=desc, unit="t",
                        bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} [{elapsed}<{remaining}]",
                        file=sys.stderr, leave=False)

    def update(self, t):
        self.bar.n = min(max(t - self.t0, 0.0), self.bar.total)
        self.bar.refresh() if self.bar.n else None

    def close(self):
        self.bar.close()


class BlowUpGuard(TrackerBase):
    """Stop a run when its state stops being finite or physical; keep the last good state.

    Args:
        check: optional ``check(state) -> str | None`` returning an error message when
            the state is unphysical (e.g. a negative thickness)
        bound: |values| above this count as a blow-up
        interrupts: how often to check (simulation time)
        progress: optional object with ``update(t)`` called at every check (the progress
            bar rides on the guard, so it adds no interrupts that could change the steps)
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
        if not np.all(np.isfinite(data)):
            msg = f"the state became non-finite (NaN/inf) at t={t:g}"
        elif np.max(np.abs(data)) > self.bound:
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
        self.last_good = field.copy()
        self.t_last_good = t
        if self.progress is not None:
            self.progress.update(t)

    def handle(self, field, t):
        self._test(field, t)


class _GuardedStorageTracker(StorageTracker):
    """Storage tracker that writes a frame only after the guard has passed it, so a
    blown-up or unphysical state never enters the file (the last stored frame is the
    last good state)."""

    def __init__(self, storage, guard: BlowUpGuard, *, interrupts):
        super().__init__(storage, interrupts=interrupts)
        self.guard = guard

    def handle(self, field, t):
        if self.guard.failure is not None:
            return
        self.guard._test(field, t)  # raises StopIteration (run stops) if the state is bad
        super().handle(field, t)


def _aligned(interval: float, dt: float | None) -> float:
    """`interval` rounded to a whole number of fixed steps (at least one step)."""
    if not dt:
        return interval
    return max(round(interval / dt), 1) * dt


def simulate(eq, state, t_end: float, *, dt: float | None = None, t_start: float = 0.0,
             solver: str = "euler", backend: str = "numba", trackers=(),
             storage: str | Path | SafeFileStorage | None = None, store_interval: float | None = None,
             info: dict | None = None, quiet: bool = True, guard_interval: float | None = None,
             live: bool | None = None, movie=None, **solver_kwargs):
    """Solve `eq` from `state` over [t_start, t_end] with guards, trackers and storage.

    Returns ``(final_state, solver_info)``. Raises
    :class:`~pde_granular.errors.SimulationBlowUp` (with the last good state, which is
    also appended to the storage) if the run produced a NaN/inf or an unphysical state.
    Any other exception leaves the stored file with ``status="failed"`` and is re-raised.

    `storage`: a path (a new file) or a :class:`SafeFileStorage` (``write_mode="append"``
    continues a file; frames then continue on the stored time grid). `live`/`movie`:
    live plot / mp4 of it (default from :func:`run_options`).
    """
    if not t_end > t_start:
        raise ParameterError(f"t_end={t_end:g} must be larger than the start time {t_start:g}")
    span = t_end - t_start
    fixed_dt = dt if (dt and not solver_kwargs.get("adaptive") and solver not in ("scipy",)) else None
    guard_interval = _aligned(guard_interval or max(span / 200, (dt or 0) * 10, 1e-9), fixed_dt)
    progress = None
    if not quiet and RUN_OPTIONS.get("progress") is not False:
        progress = _Progress(t_start, t_end, desc=type(eq).__name__)
    guard = BlowUpGuard(getattr(eq, "check_state", None), interrupts=guard_interval,
                        progress=progress)
    all_trackers = [guard, *trackers]
    store = None
    if storage is not None:
        info = dict(info or {})
        for key, value in (RUN_OPTIONS.get("info") or {}).items():
            if info.get(key) in (None, "", {}):
                info[key] = value
        if hasattr(eq, "spec"):
            info.setdefault("model", eq.spec())
            if "seed" not in info or info["seed"] is None:
                seed = info["model"].get("kwargs", {}).get("seed")
                if seed is not None:
                    info["seed"] = seed
        store_interval = store_interval or span / 100
        info.setdefault("solver", {"name": solver, "dt": dt, "backend": backend,
                                   "store_interval": store_interval,
                                   "guard_interval": guard_interval,
                                   "kwargs": {k: v for k, v in solver_kwargs.items()
                                              if isinstance(v, (int, float, str, bool))}})
        info.setdefault("t_range", [t_start, t_end])
        if isinstance(storage, SafeFileStorage):
            store = storage
            store.info.update(info)
        else:
            store = SafeFileStorage(storage, info=info)
        interrupts = ConstantInterrupts(store_interval)
        if store.write_mode == "append":
            times = _stored_times(store)
            if times:
                # continue the *ideal* frame grid t0 + k·interval after the last frame (a
                # stored time is the nearest solver step, off the grid by up to dt/2)
                t0 = float((store.info.get("t_range") or [times[0]])[0])
                k = math.floor((times[-1] - t0) / store_interval + 0.5) + 1
                interrupts = ConstantInterrupts(store_interval, t_start=t0 + k * store_interval)
        all_trackers.append(_GuardedStorageTracker(store, guard, interrupts=interrupts))
    live = RUN_OPTIONS.get("live") if live is None else live
    movie = RUN_OPTIONS.get("movie") if movie is None else movie
    live_tracker = None
    if live or movie:
        from .plotting import LivePlotTracker

        live_tracker = LivePlotTracker(interrupts=_aligned(max(span / 100, 1e-9), fixed_dt), movie=movie,
                                       frames_dir=RUN_OPTIONS.get("frames_dir"),
                                       title=type(eq).__name__)
        all_trackers.append(live_tracker)
    try:
        final = eq.solve(state, t_range=(t_start, t_end), dt=dt, tracker=all_trackers,
                         backend=backend, solver=solver, ret_info=True, **solver_kwargs)
    except BaseException as err:
        if store is not None:
            _save_after_failure(store, guard, f"failed: {type(err).__name__}: {err}")
        raise
    finally:
        if progress is not None:
            progress.close()
        if live_tracker is not None:
            live_tracker.close()
    final, sinfo = final if isinstance(final, tuple) else (final, {})
    if store is not None:
        store.write_trackers(trackers)
    if guard.failure is not None:
        if store is not None:
            _save_after_failure(store, guard, f"blew_up: {guard.failure}")
        name = type(eq).__name__
        raise SimulationBlowUp(
            f"{name}: {guard.failure}; the run was stopped and the last good state "
            f"(t={guard.t_last_good:g}) was kept", t=guard.t_failure,
            last_good_state=guard.last_good, t_last_good=guard.t_last_good)
    controller = sinfo.get("controller", {}) if isinstance(sinfo, dict) else {}
    if controller and not controller.get("successful", True):
        if store is not None:
            store.write_attributes(status=f"stopped: {controller.get('stop_reason')}")
        raise SimulationBlowUp(f"{type(eq).__name__}: run stopped: {controller.get('stop_reason')}",
                               t=controller.get("t_final", math.nan),
                               last_good_state=guard.last_good, t_last_good=guard.t_last_good)
    return final, sinfo


def run_scene_recorded(name: str, overrides: dict | None = None, ctx=None, *, quick: bool = False,
                       **options) -> dict:
    """``scenes.run_scene`` with :func:`run_options`: every trajectory the scene stores gets
    the scene name, its resolved parameters, seed and versions as attributes, even if the
    scene passes no ``info``; `options` are further run options (``live``, ``movie``, …)."""
    from .scenes import get_scene, run_scene

    params = get_scene(name).resolve(overrides, quick=quick)
    with run_options(info=run_info(name, params), **options):
        return run_scene(name, overrides, ctx, quick=quick)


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
        warnings.warn(f"could not finalise {store.filename}: {err}")


def _stored_times(store) -> list:
    path = store.filename if hasattr(store, "filename") else store
    try:
        with _h5_read(path) as f:
            n = len(f["times"])
            if "data_length" in f.attrs:
                n = min(n, json.loads(f.attrs["data_length"]))
            return list(f["times"][:n])
    except (OSError, KeyError):
        return []


# -- reading ---------------------------------------------------------------------------
def _retry_locked(func, timeout: float = 30.0):
    """Call `func`, retrying while another process holds the HDF5 file lock (a run writing
    its next frame holds it for milliseconds)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return func()
        except OSError as err:
            if "lock" not in str(err).lower() or time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def _h5_read(path):
    import h5py

    return _retry_locked(lambda: h5py.File(path, "r"))


def read_attributes(path) -> dict:
    """Attributes of a stored trajectory, decoded from JSON."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"no such trajectory file: {path}")
    out = {}
    try:
        f = _h5_read(path)
    except OSError as err:
        raise GranularError(f"{path} is not a readable HDF5 file: {err}") from err
    with f:
        for k, v in f.attrs.items():
            try:
                out[k] = json.loads(v)
            except (TypeError, ValueError):
                out[k] = v.tolist() if hasattr(v, "tolist") else v
    return out


def read_trackers(path) -> dict:
    """``{tracker_name: {"times": array, quantity: array, ...}}`` stored with a run."""
    out = {}
    with _h5_read(path) as f:
        if "trackers" in f:
            for name, grp in f["trackers"].items():
                out[name] = {k: np.asarray(v) for k, v in grp.items()}
    return out


def open_trajectory(path) -> FileStorage:
    """The stored run as a read-only py-pde ``FileStorage`` (``len``, ``times``,
    ``storage[i]`` → field, ``storage.items()``); keep a reference while using it."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"no such trajectory file: {path}")
    def _open():
        store = FileStorage(path, write_mode="readonly")
        store._open("reading")
        return store

    try:
        store = _retry_locked(_open)
    except (OSError, KeyError) as err:
        raise GranularError(f"{path} is not a readable pde-granular/py-pde trajectory: {err}") from err
    return store


def initial_state_or(ctx, default):
    """The initial state a sweep (continuation) hands to a scene, else `default`.

    Scenes that can start from a given state call
    ``state = initial_state_or(ctx, my_initial_state)``. ``ctx.initial_state`` may be a
    py-pde field or the path of a stored trajectory (its last frame is used); it is used
    only when it is compatible (same grid and data shape) with `default`.
    """
    given = getattr(ctx, "initial_state", None)
    if given is None:
        path = getattr(ctx, "initial_state_path", None)
        if path is None:
            return default
        given = path
    if isinstance(given, (str, Path)):
        store = open_trajectory(given)
        given = store[-1] if len(store) else None
        store.close()
        if given is None:
            return default
    if given.data.shape != default.data.shape or given.grid != default.grid:
        warnings.warn("the given initial state does not fit this run (grid or fields differ); "
                      "using the scene's own initial state")
        return default
    out = default.copy()
    out.data[...] = given.data
    return out


def resume(path, t_end: float | None = None, *, quiet: bool = True, backend: str | None = None):
    """Continue the run stored in `path` from its last frame to `t_end` (default: the
    stored end time). Frames are appended to the same file. Returns ``(state, info)``.

    See the module docstring for what a model must do to be resumable.
    """
    from .model_base import GranularPDE

    path = Path(path)
    attrs = read_attributes(path)
    if "model" not in attrs:
        raise GranularError(f"{path} holds no model spec (attribute 'model'): it cannot be resumed")
    store = open_trajectory(path)
    n = len(store)
    if n == 0:
        store.close()
        raise GranularError(f"{path} holds no frame to resume from")
    state = store[n - 1]
    t_last = float(store.times[n - 1])
    store.close()
    solver = dict(attrs.get("solver") or {})
    t_range = list(attrs.get("t_range") or [0.0, t_last])
    t_end = float(t_range[1] if t_end is None else t_end)
    if not t_end > t_last + 1e-12:
        raise ParameterError(f"t_end={t_end:g} must be larger than the last stored time "
                             f"{t_last:g} (the run is complete; give a larger --t-end)")
    eq = GranularPDE.from_spec(attrs["model"])
    if getattr(eq, "is_sde", False):
        warnings.warn("this model uses py-pde's built-in noise, whose random stream restarts "
                      "on resume: the continued run is not the uninterrupted one (use "
                      "step_seed, see pde_granular.runner)")
    resumed = list(attrs.get("resumed") or [])
    resumed.append({"t": t_last, "at": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    info = {"t_range": [t_range[0], t_end], "resumed": resumed, "status": "running"}
    storage = SafeFileStorage(path, write_mode="append", info=info)
    return simulate(eq, state, t_end, t_start=t_last, dt=solver.get("dt"),
                    solver=solver.get("name", "euler"),
                    backend=backend or solver.get("backend", "numba"),
                    storage=storage, store_interval=solver.get("store_interval"),
                    guard_interval=solver.get("guard_interval"), quiet=quiet, info=info,
                    **dict(solver.get("kwargs") or {}))


def check_resume(path, *, fraction: float = 0.5, workdir=None) -> dict:
    """Check that the run stored in `path` is resumable: copy it, cut the copy after
    `fraction` of its frames, resume the copy to the stored end time and compare every
    frame with the original. Returns ``{"frames", "cut_at", "max_abs_diff",
    "max_time_diff", "resumed_frames", "tolerance", "ok"}``; the original is not touched.
    `tolerance` is 1e-10 for fixed-step solvers and 1e3·rtol·max|state| for adaptive
    ones (whose step-size control restarts on resume).

    For model authors: 0.0 (fixed-step solvers) means the model keeps its whole evolving
    state in the fields and its noise, if any, follows the resume contract.
    """
    import shutil
    import tempfile

    import h5py

    path = Path(path)
    attrs = read_attributes(path)
    src = open_trajectory(path)
    n = len(src)
    if n < 3:
        src.close()
        raise GranularError(f"{path}: {n} frames; at least 3 are needed to check a resume")
    times, data = np.asarray(src.times[:n]), np.asarray(src.data[:n])
    src.close()
    cut = min(max(int(round(n * fraction)), 1), n - 2)
    with tempfile.TemporaryDirectory(dir=workdir) as tmp:
        copy = Path(tmp) / path.name
        shutil.copy(path, copy)
        with h5py.File(copy, "a") as f:
            f["data"].resize((cut + 1, *f["data"].shape[1:]))
            f["times"].resize((cut + 1,))
            f.attrs["data_length"] = json.dumps(cut + 1)
            f.attrs["status"] = json.dumps("running")
            if "trackers" in f:
                del f["trackers"]
        t_end = (attrs.get("t_range") or [0.0, float(times[-1])])[1]
        resume(copy, t_end, quiet=True)
        res = open_trajectory(copy)
        m = len(res)
        rt, rd = np.asarray(res.times[:m]), np.asarray(res.data[:m])
        res.close()
    k = min(m, n)
    solver = attrs.get("solver") or {}
    kw = solver.get("kwargs") or {}
    rtol = kw.get("rtol", kw.get("tolerance"))
    if solver.get("dt") and not kw.get("adaptive") and rtol is None:
        expected = 1e-10  # fixed steps: the same steps, round-off only
    else:  # adaptive/implicit: the step-size control restarts; agreement to tolerance
        expected = 1e3 * float(rtol or 1e-6) * max(1.0, float(np.max(np.abs(data))))
    diff = float(np.max(np.abs(rd[:k] - data[:k])))
    return {"frames": n, "cut_at": float(times[cut]), "resumed_frames": m,
            "max_abs_diff": diff, "max_time_diff": float(np.max(np.abs(rt[:k] - times[:k]))),
            "tolerance": expected, "ok": bool(m == n and diff <= expected)}
