"""pde-granular: the continuum theory of partially fluidized granular flows.

Aranson & Tsimring, "Continuum theory of partially fluidized granular flows",
Phys. Rev. E 65, 061303 (2002), implemented on py-pde.
"""

__version__ = "0.1.0"

from .errors import GranularError, ParameterError, SimulationBlowUp  # noqa: E402
from .order_parameter import OrderParameterPDE  # noqa: E402

__all__ = ["GranularError", "ParameterError", "SimulationBlowUp", "OrderParameterPDE"]

# Models of later sections register here when present.
try:  # Sec. III B–D
    from .shallow_chute import ShallowChutePDE  # noqa: F401

    __all__.append("ShallowChutePDE")
except ModuleNotFoundError as _e:  # pragma: no cover - module not written yet
    if not _e.name.startswith(__name__):
        raise
    pass
try:  # Sec. IV
    from .deep_layer import DeepLayerPDE  # noqa: F401
    from .rotating_drum import RotatingDrumPDE  # noqa: F401

    __all__ += ["DeepLayerPDE", "RotatingDrumPDE"]
except ModuleNotFoundError as _e:  # pragma: no cover
    if not _e.name.startswith(__name__):
        raise
    pass
try:  # Sec. V
    from .couette import CouettePDE  # noqa: F401
    from .vertical_shear import VerticalShearPDE  # noqa: F401

    __all__ += ["CouettePDE", "VerticalShearPDE"]
except ModuleNotFoundError as _e:  # pragma: no cover
    if not _e.name.startswith(__name__):
        raise
    pass
