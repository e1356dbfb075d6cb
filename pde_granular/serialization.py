"""Strict JSON (RFC 8259) of results, attributes and tables.

NumPy scalars and arrays become Python numbers and lists; a non-finite float becomes
``null`` and its path is recorded with the value it had (``"nan"``, ``"inf"``), so that a
reader knows why a number is missing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["to_jsonable", "jsonable", "dumps_json", "summarise_nonfinite"]


def summarise_nonfinite(paths: dict) -> dict:
    """``{"h_c[0]": "nan", "h_c[1]": "nan", "x": "inf"}`` → ``{"h_c": "nan at 2 entries",
    "x": "inf"}``: one entry per key, array elements counted."""
    out: dict = {}
    for path, value in paths.items():
        key = path.split("[", 1)[0]
        if key == path:
            out[key] = value
        else:
            kinds, n = out.get(key, ("", 0)) if isinstance(out.get(key), tuple) else ("", 0)
            kinds = ",".join(sorted(set(filter(None, kinds.split(",") + [value]))))
            out[key] = (kinds, n + 1)
    return {k: (f"{v[0]} at {v[1]} entries" if isinstance(v, tuple) else v) for k, v in out.items()}


def to_jsonable(obj, nonfinite: dict | None = None, path: str = ""):
    """Convert NumPy types and arrays to strict-JSON Python objects.

    Non-finite floats become None; their paths and values (``"inf"``, ``"-inf"``,
    ``"nan"``) are collected in `nonfinite` when given.
    """
    if isinstance(obj, dict):
        return {
            str(k): to_jsonable(v, nonfinite, f"{path}.{k}" if path else str(k))
            for k, v in obj.items()
        }
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, nonfinite, f"{path}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), nonfinite, path)
    if isinstance(obj, (np.floating,)):
        return to_jsonable(float(obj), nonfinite, path)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, float) and not math.isfinite(obj):
        if nonfinite is not None:
            nonfinite[path] = str(obj)
        return None
    return obj


def _json_default(obj):
    return str(obj)


def jsonable(obj, nonfinite: dict | None = None):
    """`obj` as strict-JSON Python objects (NumPy types converted, non-finite → None)."""
    return to_jsonable(obj, nonfinite)


def dumps_json(obj, **kwargs) -> str:
    """Strict JSON (RFC 8259, ``allow_nan=False``) of `obj`.

    Non-finite numbers become ``null``; for a dict, their paths and values (the reason:
    ``"nan"``, ``"inf"``, ``"-inf"``) are listed under the key ``"nonfinite"``. Objects
    JSON does not know are written as their ``str``.
    """
    nonfinite: dict = {}
    clean = jsonable(obj, nonfinite)
    if nonfinite and isinstance(clean, dict):
        merged = clean.get("nonfinite") if isinstance(clean.get("nonfinite"), dict) else {}
        clean["nonfinite"] = {**merged, **nonfinite}
    return json.dumps(clean, allow_nan=False, default=_json_default, **kwargs)
