"""Errors and input validation shared by every model, theory function and scene.

Every check names the parameter and the allowed range, so that bad input gives a clear
message instead of a NaN, a hang or a half-written file.
"""

from __future__ import annotations

import math
from numbers import Real

__all__ = [
    "GranularError",
    "ParameterError",
    "SimulationBlowUp",
    "CorruptedFileError",
    "check_finite",
    "check_range",
    "check_positive",
    "check_step",
]


class GranularError(Exception):
    """Base class of all errors raised by pde-granular."""


class ParameterError(GranularError, ValueError):
    """A parameter is outside the range a model or theory function is valid for."""


class SimulationBlowUp(GranularError, RuntimeError):
    """A run produced a NaN/inf or left its physical range.

    Attributes:
        t: the time of the failure
        last_good_state: the last state that passed the checks (a py-pde field)
        t_last_good: its time
    """

    def __init__(self, message: str, *, t: float, last_good_state=None, t_last_good=None):
        super().__init__(message)
        self.t = t
        self.last_good_state = last_good_state
        self.t_last_good = t_last_good


class CorruptedFileError(GranularError, OSError):
    """A stored file cannot be read back as written: truncated, damaged bytes (an HDF5
    checksum or decompression failure), or attributes that are not the JSON written.
    Nothing is appended to such a file."""


def check_finite(name: str, value) -> float:
    """Return `value` as float, raising `ParameterError` if it is not a finite number."""
    # NumPy's floating and integer types are registered as numbers.Real (no NumPy import
    # here: ``import pde_granular`` stays light); bool and numpy.bool_ are refused
    if isinstance(value, bool) or not isinstance(value, Real) or type(value).__name__ == "bool_":
        raise ParameterError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be finite, got {value}")
    return value


def _fmt(x: float) -> str:
    return "inf" if x == math.inf else ("-inf" if x == -math.inf else f"{x:g}")


def check_range(
    name: str,
    value,
    low: float = -math.inf,
    high: float = math.inf,
    *,
    low_inclusive: bool = True,
    high_inclusive: bool = True,
    why: str = "",
) -> float:
    """Check `low <= value <= high` (inclusivity selectable) and return it as float."""
    value = check_finite(name, value)
    ok_low = value >= low if low_inclusive else value > low
    ok_high = value <= high if high_inclusive else value < high
    if not (ok_low and ok_high):
        lb = "[" if low_inclusive else "("
        hb = "]" if high_inclusive else ")"
        extra = f" ({why})" if why else ""
        raise ParameterError(
            f"{name}={value:g} is outside the allowed range {lb}{_fmt(low)}, {_fmt(high)}{hb}{extra}"
        )
    return value


def check_positive(name: str, value, *, allow_zero: bool = False, why: str = "") -> float:
    """Check that `value` is > 0 (or >= 0 with `allow_zero`)."""
    return check_range(name, value, 0.0, math.inf, low_inclusive=allow_zero, why=why)


def check_step(name: str, value) -> float:
    """A time step or interval: a finite number > 0, returned as float
    (``ParameterError`` "name=value must be a finite number > 0" otherwise)."""
    ok = isinstance(value, Real) and type(value).__name__ != "bool_" and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):
        raise ParameterError(f"{name}={value!r} must be a finite number > 0")
    return float(value)
