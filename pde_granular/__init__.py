"""pde-granular: the continuum theory of partially fluidized granular flows.

Aranson & Tsimring, "Continuum theory of partially fluidized granular flows",
Phys. Rev. E 65, 061303 (2002), implemented on py-pde.

Models (one per file, named after the physics):
    OrderParameterPDE   Eq. (op-eq1a)                              order_parameter.py
    ShallowChutePDE     Eqs. (A1), (conser), (beta)                shallow_chute.py
    DeepLayerPDE        Eqs. (z0), (delta)                         deep_layer.py
    RotatingDrumPDE     Eqs. (z00), (delta0)                       rotating_drum.py
    CouettePDE          Eqs. (op-eq_couette1), (v1), (sigma3)      couette.py
    VerticalShearPDE    Eqs. (op-eq1), (mcc)                       vertical_shear.py
"""

from .errors import GranularError, ParameterError, SimulationBlowUp  # noqa: E402
from .pdes.couette import CouettePDE  # noqa: E402  Sec. V A
from .pdes.deep_layer import DeepLayerPDE  # noqa: E402  Sec. IV A
from .pdes.order_parameter import OrderParameterPDE  # noqa: E402  Sec. II–III A
from .pdes.rotating_drum import RotatingDrumPDE  # noqa: E402  Sec. IV C
from .pdes.shallow_chute import ShallowChutePDE  # noqa: E402  Sec. III B–D
from .pdes.vertical_shear import VerticalShearPDE  # noqa: E402  Sec. V B
from .version import __version__  # noqa: E402,F401

__all__ = [
    "GranularError",
    "ParameterError",
    "SimulationBlowUp",
    "OrderParameterPDE",
    "ShallowChutePDE",
    "DeepLayerPDE",
    "RotatingDrumPDE",
    "CouettePDE",
    "VerticalShearPDE",
    "open_run",
]


def __getattr__(name):  # lazy: the stored-run reader imports the storage layer
    if name == "open_run":
        from .rundata import open_run

        return open_run
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
