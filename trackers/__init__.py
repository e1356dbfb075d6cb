"""On-the-fly trackers for pde-granular runs (composable with py-pde's own trackers).

FrontTracker            position and speed of a level set (fronts of ρ, A, z0)
RearEdgeTracker         the rear edge of an avalanche, ending the run once its fate is clear
AvalancheTracker        avalanche events, period and regime (chute, drum)
DrumHysteresisTracker   extrema of z0 at the drum centre (Fig. drum2)
StickSlipTracker        extrema of V(0,t) and S(t) in Couette flow (Fig. bifurc)
"""

from .avalanche import AvalancheTracker
from .drum import DrumHysteresisTracker
from .front import (
    FrontTracker,
    RearEdgeTracker,
    RefinedEstimate,
    fit_speed,
    level_crossing,
    richardson_three_level,
    speed_by_refinement,
)
from .stick_slip import StickSlipTracker

__all__ = [
    "FrontTracker",
    "RearEdgeTracker",
    "fit_speed",
    "level_crossing",
    "speed_by_refinement",
    "richardson_three_level",
    "RefinedEstimate",
    "AvalancheTracker",
    "DrumHysteresisTracker",
    "StickSlipTracker",
]
