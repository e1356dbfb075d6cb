"""Measurement science shared by every scene: verdicts against references, regime labels
from stated criteria, Richardson error estimates, and the coverage check of the error
estimates.

    verdict    ``check(...)`` records a simulated value beside its reference with a status
               (``agrees`` / ``disagrees`` / ``undetermined``); ``attach_checks``
    regime     ``classify_regime(...)``: steady / periodic / avalanches / rest /
               undetermined, with the reason
    richardson ``richardson_error(coarse, fine, order)``
    coverage   runs the scenes' coverage points and tabulates estimate / true error

The chute's measurement modules are imported by name (not here: avalanche_kind needs the
compiled closures), e.g. ``from pde_granular.analysis.fronts import FrontFate``:

    extrema    ``parabola_vertex``: the one extremum finder
    fronts     rear edge, front speeds, the fate of a front (FrontFate), the fold threshold
    opening_angle  width and opening angle of an avalanche track, its cut by the domain
    avalanche_kind the kind of a 2D avalanche (triangular / uphill / none / unstable-layer)
    retry      ``retry_halving_dt``: a run retried with dt/2 after a CFL break
"""

from .regime import RegimeVerdict, classify_regime
from .richardson import RefinedEstimate, richardson_error, richardson_three_level
from .verdict import AGREES, DISAGREES, STATUSES, UNDETERMINED, attach_checks, check, worst_status

__all__ = [
    "AGREES",
    "DISAGREES",
    "UNDETERMINED",
    "STATUSES",
    "check",
    "attach_checks",
    "worst_status",
    "classify_regime",
    "richardson_three_level",
    "RefinedEstimate",
    "RegimeVerdict",
    "richardson_error",
]
