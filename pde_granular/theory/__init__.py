"""Closed forms and SciPy computations of the paper's stationary theory.

Each function names its equation of Aranson & Tsimring (2002) in its docstring.
Submodules: ``stationary`` (Sec. II–III A), ``chute`` (Sec. III C–D, App. B–C),
``travelling_front`` (the travelling uphill front of the A–h model and its existence limit,
a SciPy BVP), ``drum`` (Sec. IV), ``couette`` (Sec. V).
"""

from . import chute, couette, drum, stationary, travelling_front
from .chute import *  # noqa: F401,F403
from .couette import *  # noqa: F401,F403
from .drum import *  # noqa: F401,F403
from .stationary import *  # noqa: F401,F403
from .travelling_front import *  # noqa: F401,F403

__all__ = [
    *stationary.__all__,
    *chute.__all__,
    *travelling_front.__all__,
    *drum.__all__,
    *couette.__all__,
]
