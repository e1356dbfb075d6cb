"""On-the-fly trackers for pde-granular runs (composable with py-pde's own trackers).

FrontTracker            position and speed of a level set (fronts of ρ, A, z0)
AvalancheTracker        avalanche events, period and regime (chute, drum)
DrumHysteresisTracker   extrema of z0 at the drum centre (Fig. drum2)
StickSlipTracker        extrema of V(0,t) and S(t) in Couette flow (Fig. bifurc)
"""

from .front import FrontTracker, fit_speed, level_crossing

__all__ = ["FrontTracker", "fit_speed", "level_crossing"]

try:
    from .avalanche import AvalancheTracker  # noqa: F401

    __all__.append("AvalancheTracker")
except ModuleNotFoundError as _e:  # pragma: no cover - not written yet
    if not _e.name.startswith(__name__):
        raise
    pass
try:
    from .drum import DrumHysteresisTracker  # noqa: F401

    __all__.append("DrumHysteresisTracker")
except ModuleNotFoundError as _e:  # pragma: no cover
    if not _e.name.startswith(__name__):
        raise
    pass
try:
    from .stick_slip import StickSlipTracker  # noqa: F401

    __all__.append("StickSlipTracker")
except ModuleNotFoundError as _e:  # pragma: no cover
    if not _e.name.startswith(__name__):
        raise
    pass
