"""Closed forms and SciPy computations of the paper's stationary theory.

Each function names its equation of Aranson & Tsimring (2002) in its docstring.
Submodules: ``stationary`` (Sec. II–III A), ``chute`` (Sec. III C–D, App. B–C),
``drum`` (Sec. IV), ``couette`` (Sec. V).
"""

from .stationary import *  # noqa: F401,F403
from .stationary import __all__ as _all_stationary

__all__ = list(_all_stationary)

for _mod in ("chute", "drum", "couette"):
    try:
        _m = __import__(f"{__name__}.{_mod}", fromlist=["__all__"])
    except ModuleNotFoundError as _err:  # pragma: no cover - submodule not written yet
        if _err.name != f"{__name__}.{_mod}":
            raise
        continue
    globals().update({k: getattr(_m, k) for k in _m.__all__})
    __all__ += list(_m.__all__)
