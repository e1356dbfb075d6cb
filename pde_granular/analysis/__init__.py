"""Measurement science shared by every scene: verdicts against references, regime labels
from stated criteria, Richardson error estimates, and the coverage check of the error
estimates.

    verdict    ``check(...)`` records a simulated value beside its reference with a status
               (``agrees`` / ``disagrees`` / ``undetermined``); ``attach_checks``
    regime     ``classify_regime(...)``: steady / periodic / avalanches / rest /
               undetermined, with the reason
    richardson ``richardson_error(coarse, fine, order)``
    coverage   runs the scenes' coverage points and tabulates estimate / true error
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
