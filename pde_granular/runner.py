"""Running a model: solver, trackers, guarded against blow-up, stored crash-safely.

:func:`simulate` is the one place where scenes (and users) hand a PDE to py-pde:

    state, info = simulate(eq, state, t_end=100, dt=0.01, trackers=[front],
                           storage="run.h5", store_interval=1.0, params=p)

* a :class:`BlowUpGuard` checks the state (finite, plus the model's own physical
  check ``eq.check_state(state) -> str | None`` if it has one) and stops the run with a
  :class:`~pde_granular.errors.SimulationBlowUp` that carries the last good state;
* trajectories go to a :class:`SafeFileStorage` (py-pde ``FileStorage`` layout:
  datasets ``data`` and ``times``, attributes as JSON) that is opened and closed for
  every frame, so a run killed at any moment leaves a readable file, and the last
  good state is appended when a run blows up;
* a progress bar (tqdm, via py-pde's ``ProgressTracker``) unless ``quiet``.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import pde
from pde.storage.file import FileStorage
from pde.tools.output import get_progress_bar_class
from pde.trackers.base import TrackerBase

from .errors import ParameterError, SimulationBlowUp

__all__ = ["simulate", "BlowUpGuard", "SafeFileStorage", "run_info", "package_versions"]


def package_versions() -> dict:
    import numba
    import scipy

    from . import __version__

    return {"pde_granular": __version__, "py-pde": pde.__version__, "numba": numba.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__}


def run_info(scene: str = "", params: dict | None = None, **extra) -> dict:
    """Attributes stored with every trajectory: scene, parameters, versions, extras."""
    from .scenes.registry import _jsonable

    info = {"scene": scene, "params": _jsonable(dict(params or {})),
            "versions": package_versions(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    info.update(_jsonable(extra))
    return info


class SafeFileStorage(FileStorage):
    """py-pde ``FileStorage`` that survives being killed.

    The file is opened and closed for every frame (``keep_opened=False``): after each
    frame the HDF5 file is complete on disk, so a SIGKILL loses at most the frame being
    written. The attributes are written when writing starts (so an exception mid-run
    leaves a reloadable file) and again at the end. It fixes py-pde 0.59's
    ``end_writing`` with ``keep_opened=False`` (which writes to the already closed file
    and raises ``AttributeError``).
    """

    def __init__(self, filename, *, info: dict | None = None, write_mode: str = "truncate_once",
                 compression: bool = True):
        super().__init__(filename, info=info, write_mode=write_mode, max_length=None,
                         compression=compression, keep_opened=False)

    def end_writing(self) -> None:
        if not self._is_writing:
            return
        self._open("appending")
        super().end_writing()

    def append_state(self, state, t: float) -> None:
        """Append one frame outside a running simulation (e.g. the last good state)."""
        self._open("appending")
        self._append_data(state.data, t)
        from pde.tools.misc import hdf_write_attributes

        self._open("appending")
        hdf_write_attributes(self._file, self.info)
        self.close()


class BlowUpGuard(TrackerBase):
    """Stop a run when its state stops being finite or physical; keep the last good state.

    Args:
        check: optional ``check(state) -> str | None`` returning an error message when
            the state is unphysical (e.g. a negative thickness)
        bound: |values| above this count as a blow-up
        interrupts: how often to check (simulation time)
    """

    def __init__(self, check=None, *, bound: float = 1e12, interrupts=1.0):
        super().__init__(interrupts=interrupts)
        self.check = check
        self.bound = bound
        self.last_good = None
        self.t_last_good = None
        self.failure: str | None = None
        self.t_failure: float | None = None

    def initialize(self, field, info=None):
        self._test(field, 0.0, initial=True)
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

    def handle(self, field, t):
        self._test(field, t)


def simulate(eq, state, t_end: float, *, dt: float | None = None, t_start: float = 0.0,
             solver: str = "euler", backend: str = "numba", trackers=(),
             storage: str | Path | SafeFileStorage | None = None, store_interval: float | None = None,
             info: dict | None = None, quiet: bool = True, guard_interval: float | None = None,
             **solver_kwargs):
    """Solve `eq` from `state` over [t_start, t_end] with guards, trackers and storage.

    Returns ``(final_state, solver_info)``. Raises
    :class:`~pde_granular.errors.SimulationBlowUp` (with the last good state, which is
    also appended to the storage) if the run produced a NaN/inf or an unphysical state.
    """
    if not t_end > t_start:
        raise ParameterError(f"t_end={t_end:g} must be larger than the start time {t_start:g}")
    span = t_end - t_start
    guard = BlowUpGuard(getattr(eq, "check_state", None),
                        interrupts=guard_interval or max(span / 200, (dt or 0) * 10, 1e-9))
    all_trackers = [guard, *trackers]
    store = None
    if storage is not None:
        info = dict(info or {})
        if hasattr(eq, "spec"):
            info.setdefault("model", eq.spec())
        info.setdefault("solver", {"name": solver, "dt": dt, "backend": backend,
                                   "kwargs": {k: v for k, v in solver_kwargs.items()
                                              if isinstance(v, (int, float, str, bool))}})
        info.setdefault("t_range", [t_start, t_end])
        store = storage if isinstance(storage, SafeFileStorage) else SafeFileStorage(storage, info=info)
        if info and isinstance(storage, SafeFileStorage):
            store.info.update(info)
        all_trackers.append(store.tracker(interrupts=store_interval or span / 100))
    if not quiet:
        all_trackers.append(pde.trackers.ProgressTracker(interrupts=max(span / 100, 1e-9)))
    t_range = (t_start, t_end)
    final = eq.solve(state, t_range=t_range, dt=dt, tracker=all_trackers, backend=backend,
                     solver=solver, ret_info=True, **solver_kwargs)
    final, sinfo = final if isinstance(final, tuple) else (final, {})
    if guard.failure is not None:
        if store is not None and guard.last_good is not None:
            times = _stored_times(store)
            if not times or guard.t_last_good > times[-1] + 1e-12:
                store.append_state(guard.last_good, guard.t_last_good)
        name = type(eq).__name__
        raise SimulationBlowUp(
            f"{name}: {guard.failure}; the run was stopped and the last good state "
            f"(t={guard.t_last_good:g}) was kept", t=guard.t_failure,
            last_good_state=guard.last_good, t_last_good=guard.t_last_good)
    controller = sinfo.get("controller", {}) if isinstance(sinfo, dict) else {}
    if controller and not controller.get("successful", True):
        raise SimulationBlowUp(f"{type(eq).__name__}: run stopped: {controller.get('stop_reason')}",
                               t=controller.get("t_final", math.nan),
                               last_good_state=guard.last_good, t_last_good=guard.t_last_good)
    return final, sinfo


def _stored_times(store: FileStorage) -> list:
    import h5py

    try:
        with h5py.File(store.filename, "r") as f:
            return list(f["times"][:])
    except (OSError, KeyError):
        return []


def read_attributes(path) -> dict:
    """Attributes of a stored trajectory, decoded from JSON."""
    import h5py

    with h5py.File(path, "r") as f:
        return {k: json.loads(v) for k, v in f.attrs.items()}
