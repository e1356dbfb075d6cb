"""pde-granular: the continuum theory of partially fluidized granular flows.

Aranson & Tsimring, "Continuum theory of partially fluidized granular flows",
Phys. Rev. E 65, 061303 (2002), implemented on py-pde.

Models (one per file in :mod:`pde_granular.pdes`, named after the physics):
    OrderParameterPDE   Eq. (op-eq1a)                              order_parameter.py
    ShallowChutePDE     Eqs. (A1), (conser), (beta)                shallow_chute.py
    DeepLayerPDE        Eqs. (z0), (delta)                         deep_layer.py
    RotatingDrumPDE     Eqs. (z00), (delta0)                       rotating_drum.py
    CouettePDE          Eqs. (op-eq_couette1), (v1), (sigma3)      couette.py
    VerticalShearPDE    Eqs. (op-eq1), (mcc)                       vertical_shear.py

``from pde_granular import CouettePDE`` works as usual, but the models (and py-pde, numba,
the compiled closures) are imported on first use only: ``import pde_granular`` itself
loads the error classes and the version, so that the command line and a stored-run
reader start quickly.
"""

from .errors import GranularError, ParameterError, SimulationBlowUp
from .version import __version__

# name -> module (relative to this package) that defines it; imported on first access
_LAZY = {
    "OrderParameterPDE": "pdes.order_parameter",  # Sec. II–III A
    "ShallowChutePDE": "pdes.shallow_chute",  # Sec. III B–D
    "DeepLayerPDE": "pdes.deep_layer",  # Sec. IV A
    "RotatingDrumPDE": "pdes.rotating_drum",  # Sec. IV C
    "CouettePDE": "pdes.couette",  # Sec. V A
    "CouetteLogPDE": "pdes.couette",  # Sec. V A, in w = ln(1 − ρ)
    "VerticalShearPDE": "pdes.vertical_shear",  # Sec. V B
    "open_run": "rundata",
}

__all__ = ["GranularError", "ParameterError", "SimulationBlowUp", "__version__", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        from importlib import import_module

        value = getattr(import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
