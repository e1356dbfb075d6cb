"""The checkpoint format: what a stored frame needs to be continued exactly.

With each frame, :func:`pde_granular.runner.simulate` writes a checkpoint
(``checkpoints/<frame>`` in the trajectory file, see :mod:`pde_granular.storage`): the
solver's state, the interrupt times of every tracker and the state of every tracker
that can be rebuilt. This module is the format: :func:`encode`/:func:`decode` write
Python objects as JSON data (numbers, arrays, dataclasses, py-pde interrupts and
trackers, the model's methods, module-level functions and ``functools.partial``; never
pickled code), :func:`split_arrays`/:func:`join_arrays` put the arrays and sparse
matrices of a solver state into datasets, :func:`read_checkpoint` reads the checkpoint
of a frame, :func:`prepare_append` cuts a file back to a frame before a resume appends
to it. The resume contract is documented in :mod:`pde_granular.runner`.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import inspect
import json
import math

import numpy as np
from pde.trackers.base import TrackerBase
from pde.trackers.interrupts import FixedInterrupts, InterruptsBase

from .errors import GranularError
from .storage import _read_blob, _retry_locked

__all__ = [
    "NotRestorable",
    "ResumedInterrupts",
    "encode",
    "decode",
    "split_arrays",
    "join_arrays",
    "import_ref",
    "ref_of",
    "interrupt_next",
    "read_checkpoint",
    "prepare_append",
]

#: module prefixes of stored references that moved (files written before the trackers
#: were installed as ``pde_granular.trackers`` name ``trackers.front:FrontTracker``)
_MOVED = {"trackers.": "pde_granular.trackers.", "trackers:": "pde_granular.trackers:"}


class NotRestorable(Exception):
    """A tracker attribute that cannot be written as data (e.g. a lambda)."""


def import_ref(ref: str):
    """The object named by ``"module:qualname"`` (imported); a module that moved
    (:data:`_MOVED`) is found under its new name when the old one is gone."""
    try:
        return _resolve(ref)
    except ModuleNotFoundError:
        for old, new in _MOVED.items():
            if ref.startswith(old):
                return _resolve(new + ref[len(old) :])
        raise


def _resolve(ref: str):
    module, _, qual = ref.partition(":")
    obj = importlib.import_module(module)
    for part in qual.split("."):
        obj = getattr(obj, part)
    return obj


def ref_of(obj) -> str | None:
    """``"module:qualname"`` of an importable module-level function or class, else None."""
    module = getattr(obj, "__module__", None)
    qual = getattr(obj, "__qualname__", None)
    if not module or not qual or "<" in qual:
        return None
    try:
        found = _resolve(f"{module}:{qual}")
    except Exception:  # noqa: BLE001
        return None
    return f"{module}:{qual}" if found is obj else None


def _plain_numbers(v: list) -> bool:
    """True for a list of exact ints and finite floats (what :func:`encode` returns
    unchanged element by element), so that it is copied in one step."""
    return all(type(x) is int or (type(x) is float and math.isfinite(x)) for x in v)


def encode(v, eq=None, depth: int = 0):
    """JSON form of tracker state (the resume contract of :mod:`pde_granular.runner`, item 4)."""
    from .pdes.base import GranularPDE

    if depth > 30:
        raise NotRestorable("nested too deeply")
    if v is None or isinstance(v, (bool, str)):
        return v
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else {"__float__": repr(f)}
    if isinstance(v, np.ndarray):
        if v.dtype.kind not in "biuf":
            raise NotRestorable(f"an array of dtype {v.dtype}")
        return {
            "__ndarray__": encode(v.tolist(), eq, depth + 1),
            "dtype": v.dtype.str,
            "shape": list(v.shape),
        }
    if isinstance(v, list):
        if _plain_numbers(v):  # the long sample lists of trackers: same output, no recursion
            return list(v)
        return [encode(x, eq, depth + 1) for x in v]
    if isinstance(v, tuple):
        return {"__tuple__": [encode(x, eq, depth + 1) for x in v]}
    if isinstance(v, dict):
        return {
            "__dict__": [[encode(k, eq, depth + 1), encode(x, eq, depth + 1)] for k, x in v.items()]
        }
    if eq is not None and v is eq:
        return {"__model__": True}
    if isinstance(v, GranularPDE):
        return {"__model_spec__": v.spec()}
    if inspect.ismethod(v):
        if eq is not None and v.__self__ is eq:
            return {"__model_method__": v.__name__}
        return {"__method__": v.__name__, "self": encode(v.__self__, eq, depth + 1)}
    if isinstance(v, functools.partial):
        return {
            "__partial__": encode(v.func, eq, depth + 1),
            "args": [encode(a, eq, depth + 1) for a in v.args],
            "keywords": encode(dict(v.keywords), eq, depth + 1),
        }
    if isinstance(v, ResumedInterrupts):
        return encode(v.inner, eq, depth)
    if isinstance(v, (TrackerBase, InterruptsBase)) or (
        dataclasses.is_dataclass(v) and not isinstance(v, type)
    ):
        ref = ref_of(type(v))
        if ref is None or not hasattr(v, "__dict__"):
            raise NotRestorable(f"{type(v).__qualname__} is not an importable class")
        return {
            "__object__": ref,
            "vars": {k: encode(x, eq, depth + 1) for k, x in vars(v).items()},
        }
    if callable(v):
        ref = ref_of(v)
        if ref is not None:
            return {"__ref__": ref}
        raise NotRestorable(
            f"{getattr(v, '__qualname__', repr(v))} is a lambda or a local "
            "function (use a module-level function or functools.partial)"
        )
    raise NotRestorable(f"a value of type {type(v).__name__}")


def decode(v, eq=None, series: dict | None = None):
    """Inverse of :func:`encode`; ``{"__series__": key}`` is taken from `series`."""
    from .pdes.base import GranularPDE

    if isinstance(v, list):
        return [decode(x, eq, series) for x in v]
    if not isinstance(v, dict):
        return v
    if "__float__" in v:
        return float(v["__float__"])
    if "__ndarray__" in v:
        return np.asarray(decode(v["__ndarray__"], eq, series), dtype=np.dtype(v["dtype"])).reshape(
            v["shape"]
        )
    if "__tuple__" in v:
        return tuple(decode(x, eq, series) for x in v["__tuple__"])
    if "__dict__" in v:
        return {decode(k, eq, series): decode(x, eq, series) for k, x in v["__dict__"]}
    if "__series__" in v:
        values = np.asarray((series or {})[v["__series__"]])
        return values if v.get("kind") == "ndarray" else values.tolist()
    if "__model__" in v:
        return eq
    if "__model_spec__" in v:
        return GranularPDE.from_spec(v["__model_spec__"])
    if "__model_method__" in v:
        return getattr(eq, v["__model_method__"])
    if "__method__" in v:
        return getattr(decode(v["self"], eq, series), v["__method__"])
    if "__partial__" in v:
        return functools.partial(
            decode(v["__partial__"], eq, series),
            *decode(v["args"], eq, series),
            **decode(v["keywords"], eq, series),
        )
    if "__ref__" in v:
        return import_ref(v["__ref__"])
    if "__object__" in v:
        cls = import_ref(v["__object__"])
        obj = cls.__new__(cls)
        obj.__dict__.update({k: decode(x, eq, series) for k, x in v["vars"].items()})
        return obj
    raise GranularError(f"unknown checkpoint entry {sorted(v)}")


def split_arrays(obj, arrays: dict):
    """JSON form of a solver state; arrays and sparse matrices go to `arrays` (datasets)."""
    import scipy.sparse as sp

    if isinstance(obj, dict):
        return {str(k): split_arrays(v, arrays) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [split_arrays(v, arrays) for v in obj]
    if isinstance(obj, np.ndarray):
        key = f"a{len(arrays)}"
        arrays[key] = obj
        return {"__array__": key}
    if sp.issparse(obj):
        return {
            "__sparse__": type(obj).__name__,
            "shape": list(obj.shape),
            "data": split_arrays(obj.data, arrays),
            "indices": split_arrays(obj.indices, arrays),
            "indptr": split_arrays(obj.indptr, arrays),
        }
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else {"__float__": repr(f)}
    return obj


def join_arrays(obj, arrays):
    """Inverse of :func:`split_arrays` (`arrays`: mapping name → array)."""
    import scipy.sparse as sp

    if isinstance(obj, list):
        return [join_arrays(v, arrays) for v in obj]
    if not isinstance(obj, dict):
        return obj
    if "__array__" in obj:
        return np.asarray(arrays[obj["__array__"]])
    if "__float__" in obj:
        return float(obj["__float__"])
    if "__sparse__" in obj:
        cls = getattr(sp, obj["__sparse__"])
        return cls(
            (
                join_arrays(obj["data"], arrays),
                join_arrays(obj["indices"], arrays),
                join_arrays(obj["indptr"], arrays),
            ),
            shape=tuple(obj["shape"]),
        )
    return {k: join_arrays(v, arrays) for k, v in obj.items()}


class ResumedInterrupts(InterruptsBase):
    """The interrupts of a tracker restored from a checkpoint: the first interrupt is the
    stored next time (not the start of the resumed run), then the stored schedule goes
    on exactly as in the uninterrupted run.

    `skip_at`: the restart time, for a tracker that py-pde had already handled at that
    time before the checkpoint was taken (those called before the storage). py-pde calls
    a tracker whose next time is within half a step of the current time, so at the
    restart it would call such a tracker a second time and move its schedule on; instead
    its call at `skip_at` is skipped (:func:`pde_granular.runner._skips`) and its schedule kept."""

    def __init__(self, inner: InterruptsBase, t_next: float | None, skip_at: float | None = None):
        self.inner = inner
        self.t_next = t_next
        self.skip_at = skip_at

    @property
    def dt(self):
        return self.inner.dt

    def copy(self):
        return ResumedInterrupts(self.inner.copy(), self.t_next, self.skip_at)

    def initialize(self, t: float) -> float:
        if self.t_next is None:
            return self.inner.initialize(t)
        return self.t_next

    def next(self, t: float) -> float:
        if self.skip_at is not None and t == self.skip_at:
            self.skip_at = None
            return self.t_next
        self.skip_at = None
        return self.inner.next(t)


def interrupt_next(interrupt) -> float | None:
    """The time at which the controller calls a tracker with this interrupt next."""
    if isinstance(interrupt, ResumedInterrupts):
        interrupt = interrupt.inner
    if isinstance(interrupt, FixedInterrupts):
        i = getattr(interrupt, "_index", None)
        if i is None:
            return None
        return float(interrupt.interrupts[i]) if 0 <= i < len(interrupt.interrupts) else math.inf
    t = getattr(interrupt, "_t_next", None)
    return None if t is None else float(t)


def read_checkpoint(f, frame: int):
    """``(meta, arrays)`` of the checkpoint stored with `frame`, or None."""
    key = f"checkpoints/{frame:06d}"
    if key not in f:
        return None
    meta, arrays = _read_blob(f[key][()])
    if meta.get("version") != 1 or meta.get("frame") != frame:
        return None
    return meta, arrays


def prepare_append(path, n: int, t_last: float, meta) -> None:
    """Drop what lies beyond frame `n` − 1 at `t_last` (frames, checkpoints and tracker
    rows of a run killed between two writes, or cut by :func:`pde_granular.runner.check_resume`) before
    appending: a rebuilt tracker's series are cut to their length at the checkpoint,
    the others to their rows at times ≤ `t_last`."""
    import h5py

    lengths = {}
    for entry in (meta or {}).get("trackers", []):
        if entry.get("state") is not None:
            lengths[entry.get("name")] = int(entry["state"].get("series_len", 0))
    with _retry_locked(lambda: h5py.File(path, "a")) as f:
        for key in ("data", "times"):
            if f[key].shape[0] > n:
                f[key].resize((n, *f[key].shape[1:]))
        f.attrs["data_length"] = json.dumps(n)
        if "checkpoints" in f:
            for key in list(f["checkpoints"]):
                if not key.isdigit() or int(key) >= n:
                    del f["checkpoints"][key]
        for name, grp in f["trackers"].items() if "trackers" in f else ():
            if name in lengths:
                m = lengths[name]
            elif "times" in grp:
                m = int(np.count_nonzero(np.asarray(grp["times"]) <= t_last + 1e-12))
            else:
                continue
            for ds in grp.values():
                if ds.shape[0] > m and ds.maxshape[0] is None:
                    ds.resize((m, *ds.shape[1:]))
