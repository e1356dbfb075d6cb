"""Crash-safe trajectory files and their readers (py-pde's ``FileStorage`` layout).

* :class:`SafeFileStorage` — the file is closed between frames, so a run killed at any
  moment leaves every frame written so far; datasets carry HDF5 Fletcher-32 checksums;
  attributes (scene, parameters, model spec, solver) are written when writing starts.
* Readers: :func:`read_attributes`, :func:`read_trackers`, :func:`open_trajectory`,
  :func:`verify_trajectory` (reads the whole file back and fails with
  :class:`~pde_granular.errors.CorruptedFileError` on a damaged one).
* :func:`tracker_series` — the time series a tracker records (its ``series()``).

Simulation, the blow-up guard and resume are in :mod:`pde_granular.runner`.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
from pde.storage.file import FileStorage
from pde.tools.misc import hdf_write_attributes

from .errors import CorruptedFileError, GranularError, ParameterError
from .serialization import jsonable

__all__ = [
    "SafeFileStorage",
    "tracker_series",
    "read_attributes",
    "read_trackers",
    "open_trajectory",
    "verify_trajectory",
]


def _is_lock_error(err: BaseException) -> bool:
    """Whether an HDF5 open failed because another process holds the file lock (and
    not, say, because the file is truncated: "sblock" contains "lock")."""
    if isinstance(err, BlockingIOError):
        return True
    msg = str(err).lower()
    return "unable to lock file" in msg or "resource temporarily unavailable" in msg


def _checked_dataset(group, name, arr):
    """A dataset with Fletcher-32 checksums (chunked) holding `arr`."""
    arr = np.asarray(arr)
    if arr.ndim > 0 and arr.size > 0:
        return group.create_dataset(name, data=arr, chunks=True, fletcher32=True)
    return group.create_dataset(name, data=arr)


def _write_rows(group, key, start: int, rows) -> None:
    """Write `rows` at rows ``start…`` of the resizable, checksummed dataset `key`."""
    rows = np.asarray(rows)
    if rows.dtype.kind not in "biuf":
        rows = rows.astype(float)
    tail = rows.shape[1:]
    if key in group:
        ds = group[key]
        if ds.shape[1:] != tail:
            return  # the shape of this quantity changed: keep what is stored
        if ds.maxshape[0] is not None:  # an old, fixed-size dataset: make it resizable
            old = np.asarray(ds[:start])
            del group[key]
            ds = group.create_dataset(
                key, data=old, maxshape=(None, *tail), chunks=(256, *tail), fletcher32=True
            )
    else:
        ds = group.create_dataset(
            key,
            shape=(0, *tail),
            maxshape=(None, *tail),
            dtype=rows.dtype,
            chunks=(256, *tail),
            fletcher32=True,
        )
    ds.resize((start + len(rows), *tail))
    if len(rows):
        ds[start : start + len(rows)] = rows


_NONFINITE = "__nonfinite__"


def _tag_nonfinite(obj):
    """Non-finite floats as ``{"__nonfinite__": "nan" | "inf" | "-inf"}`` (strict JSON
    that round-trips: a tracker's state may hold ``-inf`` or NaN)."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return {_NONFINITE: repr(obj)}
    if isinstance(obj, dict):
        return {k: _tag_nonfinite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_tag_nonfinite(v) for v in obj]
    return obj


def _untag_nonfinite(obj):
    if isinstance(obj, dict):
        if len(obj) == 1 and _NONFINITE in obj:
            return float(obj[_NONFINITE])
        return {k: _untag_nonfinite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_untag_nonfinite(v) for v in obj]
    return obj


def _checkpoint_blob(meta: dict, arrays: dict) -> np.ndarray:
    """One checkpoint as one byte array (one dataset: HDF5 pays ~1 kB and a write per
    dataset): 8 bytes = length of the JSON header, the strict-JSON header (with the
    ``layout`` of the arrays: dtype, byte offset, shape), then the raw array bytes."""
    layout, parts, offset = {}, [], 0
    for name, arr in arrays.items():
        arr = np.ascontiguousarray(arr)
        layout[name] = [arr.dtype.str, offset, list(arr.shape)]
        parts.append(arr.tobytes())
        offset += arr.nbytes
    head = json.dumps(_tag_nonfinite({**meta, "layout": layout}), allow_nan=False).encode("utf-8")
    return np.frombuffer(len(head).to_bytes(8, "little") + head + b"".join(parts), dtype=np.uint8)


def _read_blob(blob) -> tuple[dict, dict]:
    """Inverse of :func:`_checkpoint_blob`: ``(meta, arrays)``."""
    raw = np.asarray(blob, dtype=np.uint8).tobytes()
    n = int.from_bytes(raw[:8], "little")
    meta = _untag_nonfinite(json.loads(raw[8 : 8 + n].decode("utf-8")))
    body = raw[8 + n :]
    arrays = {}
    for name, (dtype, offset, shape) in (meta.get("layout") or {}).items():
        dt = np.dtype(dtype)
        count = int(np.prod(shape)) if shape else 1
        arrays[name] = (
            np.frombuffer(body, dtype=dt, count=count, offset=offset).reshape(shape).copy()
        )
    return meta, arrays


class SafeFileStorage(FileStorage):
    """py-pde ``FileStorage`` that survives being killed and detects damaged bytes.

    * The file is closed between frames (py-pde ``keep_opened=False``): after each frame
      the HDF5 file is complete on disk, so a SIGKILL leaves a readable file with every
      frame written before it (tested by killing a run with ``kill -9``).
    * Every dataset it creates has HDF5 Fletcher-32 checksums: a damaged chunk is an
      error when read (:func:`verify_trajectory`), never silently wrong numbers.
    * The attributes are written when writing starts (``status="running"``), so a run
      stopped by an exception still leaves a file whose grid can be reloaded; the frame
      count attribute (``data_length``) is kept current with every frame (py-pde reads
      ``min(len(times), data_length)`` frames). Attributes are strict JSON.
    * A frame whose time is not later than the last stored one is dropped: py-pde 0.59
      stores the restart time twice when continuing a run in ``append`` mode.
    * With each frame written by :func:`simulate` it also writes the trackers' new
      series rows and the checkpoint of that frame (see the module docstring).
    * It fixes py-pde 0.59's ``end_writing`` with ``keep_opened=False`` (which writes to
      the already closed file and raises ``AttributeError``).
    """

    def __init__(
        self,
        filename,
        *,
        info: dict | None = None,
        write_mode: str = "truncate_once",
        compression: bool = True,
    ):
        info = dict(info or {})
        self._pending = None
        self._written = False
        self._solver_arrays = None
        self._last_checkpoint = None
        super().__init__(
            filename,
            info=dict(info),
            write_mode=write_mode,
            max_length=None,
            compression=compression,
            keep_opened=False,
        )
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
        """py-pde's ``_open``, retried while another process holds the HDF5 file lock; a
        new file tracks its free space from one opening to the next (deleted checkpoints are
        reused)."""
        deadline = time.monotonic() + self.lock_timeout
        while True:
            try:
                if mode == "writing":
                    return self._open_new(info)
                return super()._open(mode, info)
            except OSError as err:
                if not _is_lock_error(err) or time.monotonic() > deadline:
                    raise
                self._file = None
                time.sleep(0.05)

    def _open_new(self, info=None) -> None:
        """py-pde's "writing" mode, creating the file with persistent free-space
        management (HDF5 ≥ 1.10)."""
        import h5py

        if self._is_writing:
            raise RuntimeError("Currently writing data, so mode cannot be switched")
        if self._file:
            self.close()
        else:
            self.filename.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._file = h5py.File(
                self.filename, "w", fs_strategy="fsm", fs_persist=True, fs_threshold=1
            )
        except (TypeError, ValueError):  # an old HDF5 library
            self._file = h5py.File(self.filename, "w")
        self._times = self._create_hdf_dataset("times")
        self._data = self._create_hdf_dataset("data", self.data_shape, dtype=self._dtype)
        if info:
            self.info.update(info)
        self._data_length = 0

    def _create_hdf_dataset(self, name, shape=(), dtype=np.double):
        """py-pde's datasets (``times``, ``data``), resizable, with checksums."""
        chunks = (1, *shape) if shape else (256,)
        kwargs = {"chunks": chunks, "fletcher32": True}
        if self.compression:
            kwargs["compression"] = "gzip"
        return self._file.create_dataset(
            name, shape=(0, *shape), dtype=dtype, maxshape=(None, *shape), **kwargs
        )

    # -- writing ---------------------------------------------------------------------
    # NB: py-pde reloads the file's attributes into ``self.info`` whenever it reopens the
    # file, so in-memory updates must be written while the file is open.
    def start_writing(self, field, info=None) -> None:
        mine = dict(self.info)
        for key, value in (info or {}).items():  # py-pde's diagnostics: keep our keys
            mine[key if key not in mine else f"pypde_{key}"] = value
        mine["status"] = "running"
        super().start_writing(field, jsonable(mine))
        if self._solver_arrays and "solver_arrays" not in self._file:
            meta, arrays = self._solver_arrays
            grp = self._file.create_group("solver_arrays")
            for key, arr in arrays.items():
                _checked_dataset(grp, key, arr)
            grp.attrs["kwargs"] = json.dumps(meta, allow_nan=False)
        self._file.flush()
        self.close()

    def append_frame(self, field, t: float, extras: dict | None = None) -> bool:
        """Append a frame and, in the same write, `extras` (``"series"``: tracker rows,
        ``"checkpoint"``: ``(meta, arrays)``); False if the frame was a duplicate."""
        self._pending = extras
        self._written = False
        try:
            self.append(field, t)
        finally:
            self._pending = None
        return self._written

    def _append_data(self, data, time: float) -> None:
        self._open("appending")
        try:
            n = min(self._times.shape[0], self._data.shape[0])
            if (
                n > 0
                and time is not None
                and time <= float(self._times[n - 1]) + 1e-12 * max(1.0, abs(time))
            ):
                return  # duplicate restart frame (py-pde append mode)
            if time is None:
                time = float(self._times[n - 1]) + 1 if n else 0.0
            if self._pending:
                self._write_extras(n, self._pending)
            self._data.resize((n + 1, *self._data.shape[1:]))
            self._data[n] = data
            self._times.resize((n + 1,))
            self._times[n] = time
            self._data_length = n + 1
            self.info["data_length"] = n + 1
            self._file.attrs["data_length"] = json.dumps(n + 1)
            self._written = True
        finally:
            self.close()

    def _write_extras(self, n: int, extras: dict) -> None:
        f = self._file
        series = extras.get("series") or {}
        if series:
            grp = f.require_group("trackers")
            for name, cols in series.items():
                g = grp.require_group(name)
                for key, (start, rows) in cols.items():
                    _write_rows(g, key, start, rows)
        ck = extras.get("checkpoint")
        if ck is not None:
            meta, arrays = ck
            cg = f.require_group("checkpoints")
            key = f"{n:06d}"
            if key in cg:
                del cg[key]
            _checked_dataset(cg, key, _checkpoint_blob({**meta, "frame": n}, arrays))
            # keep the checkpoint of every `keep_every`-th frame (for resume --check) and
            # of the newest frame; the previous one of this run goes
            keep = max(1, int(extras.get("keep_every", 1)))
            prev = self._last_checkpoint
            if prev is not None and prev != n and prev % keep and f"{prev:06d}" in cg:
                del cg[f"{prev:06d}"]
            self._last_checkpoint = n

    def end_writing(self) -> None:
        if not self._is_writing:
            return
        mine = dict(self.info)
        self._open("appending")
        self.info.update(mine)
        if self.info.get("status") == "running":
            self.info["status"] = "finished"
        self.info = jsonable(self.info)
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
        """Update attributes (strict JSON) in the file, e.g. ``status``."""
        self._open("appending")
        try:
            self.info.update(updates)
            self.info = jsonable(self.info)
            hdf_write_attributes(self._file, self.info)
        finally:
            self.close()


def tracker_series(tracker) -> dict:
    """The time series a tracker records, as stored in ``trackers/<Name>``.

    A tracker says what it records through its ``series()`` method (the tracker protocol
    of :mod:`pde_granular.trackers`): ``{"times": ..., name: values, ...}`` with 1D
    arrays, or 2D arrays of at most 16 columns, as long as ``times``; ``{}`` when it
    records no time series. py-pde's :class:`~pde.trackers.DataTracker` gives its
    ``times`` and ``data`` when the data are numbers or short vectors per time. Any other
    tracker records nothing here. Entries that break the protocol (not numeric, not as
    long as ``times``, whole fields per time) raise ``GranularError``: the stored file
    holds what the tracker says, or the run says why not.
    """
    series = getattr(tracker, "series", None)
    if callable(series):
        data = series()
        strict = True
    elif _is_data_tracker(tracker):
        data = {"times": tracker.times, "data": tracker.data}
        strict = False  # py-pde's data may be anything: stored only when it fits
    else:
        return {}
    if not data or len(data.get("times", ())) == 0:
        return {}
    times = np.asarray(data["times"], float)
    out = {"times": times}
    for key, values in data.items():
        if key == "times":
            continue
        try:
            arr = np.asarray(values, float)
        except (TypeError, ValueError):
            arr = None
        ok = (
            arr is not None
            and arr.ndim in (1, 2)
            and len(arr) == len(times)
            and (arr.ndim == 1 or (arr.ndim == 2 and arr.shape[1] <= 16))
        )
        if ok:
            out[key] = arr
        elif strict:
            raise GranularError(
                f"{type(tracker).__name__}.series()[{key!r}] is not a numeric 1D array, or "
                f"2D with at most 16 columns, of length len(times) = {len(times)}"
            )
    return out


def _is_data_tracker(tracker) -> bool:
    from pde.trackers import DataTracker

    return isinstance(tracker, DataTracker)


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
    its next frame holds it for milliseconds); any other error is raised at once."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return func()
        except OSError as err:
            if not _is_lock_error(err) or time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def _h5_read(path):
    import h5py

    return _retry_locked(lambda: h5py.File(path, "r"))


def _open_h5(path):
    """The HDF5 file `path` opened for reading; ParameterError if it does not exist,
    CorruptedFileError if it cannot be opened (truncated, damaged, not HDF5)."""
    path = Path(path)
    if not path.is_file():
        raise ParameterError(f"no such trajectory file: {path}")
    try:
        return _h5_read(path)
    except OSError as err:
        raise CorruptedFileError(
            f"{path} is not a readable HDF5 file (truncated, damaged or not HDF5): {err}"
        ) from err


def read_attributes(path) -> dict:
    """Attributes of a stored trajectory, decoded from JSON."""
    path = Path(path)
    out = {}
    with _open_h5(path) as f:
        try:
            items = list(f.attrs.items())
        except OSError as err:
            raise CorruptedFileError(f"{path}: the attributes cannot be read: {err}") from err
        for k, v in items:
            try:
                out[k] = json.loads(v)
            except (TypeError, ValueError):
                out[k] = v.tolist() if hasattr(v, "tolist") else v
    return out


def read_trackers(path) -> dict:
    """``{tracker_name: {"times": array, quantity: array, ...}}`` stored with a run."""
    out = {}
    with _open_h5(path) as f:
        try:
            if "trackers" in f:
                for name, grp in f["trackers"].items():
                    out[name] = {k: np.asarray(v) for k, v in grp.items()}
        except OSError as err:
            raise CorruptedFileError(f"{path}: the tracker series are damaged: {err}") from err
    return out


def open_trajectory(path) -> FileStorage:
    """The stored run as a read-only py-pde ``FileStorage`` (``len``, ``times``,
    ``storage[i]`` → field, ``storage.items()``); keep a reference while using it."""
    path = Path(path)
    with _open_h5(path) as f:
        if "times" not in f or "data" not in f:
            raise GranularError(
                f"{path} is not a readable pde-granular/py-pde trajectory "
                f"(no 'times' and 'data' datasets)"
            )

    def _open():
        store = FileStorage(path, write_mode="readonly")
        store._open("reading")
        return store

    try:
        store = _retry_locked(_open)
    except OSError as err:
        raise CorruptedFileError(
            f"{path} is not a readable pde-granular/py-pde trajectory: {err}"
        ) from err
    except (KeyError, ValueError) as err:
        raise GranularError(
            f"{path} is not a readable pde-granular/py-pde trajectory: {err}"
        ) from err
    return store


def verify_trajectory(path, *, block_bytes: int = 1 << 26) -> dict:
    """Read every stored byte of a trajectory back and check it.

    Reads all frames (in blocks of ~64 MB), times, attributes (JSON), tracker series,
    checkpoints and solver arrays. HDF5 verifies each chunk's Fletcher-32 checksum
    (files written by :class:`SafeFileStorage`) and gzip fails on damaged compressed
    chunks; the times must be finite and increasing. Raises
    :class:`~pde_granular.errors.CorruptedFileError` naming what is damaged, else
    returns ``{"frames", "t_last", "checksums"}``. (Files without checksums and
    without compression can hide damaged bytes inside the numbers.)
    """
    import h5py

    path = Path(path)
    where = "the attributes"
    with _open_h5(path) as f:
        try:
            for k, v in f.attrs.items():
                try:
                    json.loads(v)
                except (TypeError, ValueError) as err:
                    raise CorruptedFileError(
                        f"{path}: attribute {k!r} is not the JSON written ({err})"
                    ) from None
            if "times" not in f or "data" not in f:
                raise GranularError(
                    f"{path} is not a readable pde-granular/py-pde trajectory "
                    "(no 'times' and 'data' datasets)"
                )
            n = min(len(f["times"]), len(f["data"]))
            if "data_length" in f.attrs:
                n = min(n, int(json.loads(f.attrs["data_length"])))
            where = "the times"
            times = np.asarray(f["times"][:n])
            data = f["data"]
            where = "the frames"
            per = max(1, block_bytes // max(1, data.dtype.itemsize * int(np.prod(data.shape[1:]))))
            for i in range(0, n, per):
                block = np.asarray(data[i : min(n, i + per)])
                del block
            checked = [data.fletcher32]

            def visit(name, obj):
                nonlocal where
                if isinstance(obj, h5py.Dataset) and name not in ("times", "data"):
                    where = name
                    np.asarray(obj[()])
                    if obj.ndim and obj.size:  # (scalars and empty arrays are not chunked)
                        checked.append(obj.fletcher32)
                    if name.startswith("checkpoints/"):
                        _read_blob(obj[()])
                for key in obj.attrs:
                    where = f"{name} (attribute {key})"
                    value = obj.attrs[key]
                    if key in ("kwargs", "record"):
                        json.loads(value)

            f.visititems(visit)
        except CorruptedFileError:
            raise
        except (OSError, ValueError) as err:
            raise CorruptedFileError(
                f"{path} is damaged ({where}): {err}; nothing was appended"
            ) from err
    if n and (not np.all(np.isfinite(times)) or np.any(np.diff(times) <= 0)):
        raise CorruptedFileError(f"{path} is damaged: its times are not finite and increasing")
    return {
        "frames": int(n),
        "t_last": float(times[-1]) if n else math.nan,
        "checksums": bool(all(checked)),
    }
