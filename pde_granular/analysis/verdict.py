"""Verdicts: a simulated number beside its exact or independent reference.

The rule (the package's promise about its error estimates): a check *agrees* only when

    |value − reference| ≤ error + reference_error,

where ``error`` is the scene's own estimate of every error it makes (grid, time step,
run length / relaxation, branch) and ``reference_error`` the reference's own accuracy.
Otherwise it *disagrees*, which ``run_scene`` prints on stderr and the report shows.
A check whose value or error could not be measured (a run that has not relaxed, a
missing estimate) is *undetermined*, with the reason.

A scene returns its checks as ``result["checks"]`` (a list of the dicts built by
:func:`check`) and ``result["status"]``, the worst of them (:func:`attach_checks`).
"""

from __future__ import annotations

import math

__all__ = [
    "AGREES",
    "DISAGREES",
    "UNDETERMINED",
    "STATUSES",
    "check",
    "attach_checks",
    "worst_status",
]

AGREES = "agrees"
DISAGREES = "disagrees"
UNDETERMINED = "undetermined"
#: ordered from best to worst
STATUSES = (AGREES, UNDETERMINED, DISAGREES)


def _finite(x) -> bool:
    try:
        return x is not None and math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def check(
    quantity: str,
    value,
    reference,
    error,
    *,
    reference_error: float = 0.0,
    units: str = "",
    source: str = "",
    reason: str = "",
    floor: float = 0.0,
    explanation: str = "",
) -> dict:
    """One verdict record: `value` ± `error` against `reference` ± `reference_error`.

    Args:
        quantity: the result key of the simulated number (e.g. ``"flux_over_mu"``)
        value: the simulated number
        reference: the exact or independent value (closed form, BVP, theory)
        error: the scene's error estimate of `value` (all of its errors)
        reference_error: the accuracy of `reference` itself
        units: units of `value` (time units, degrees, dimensionless …)
        source: where the reference comes from (e.g. ``"theory.stationary_profiles"``)
        reason: set by the scene when the value is known to be unreliable (the check is
            then ``undetermined`` whatever the numbers say)
        floor: absolute error below which the coverage check does not ask the estimate to
            be within 10× of the true error (round-off of the reference and of the value)
        explanation: for a known, understood disagreement (a model property the package
            found, a reference that is not the same quantity): the text, or a link to
            ``docs/paper-notes.md``, shown beside ``disagrees`` in the report

    Returns:
        dict with the arguments, ``true_error`` = |value − reference| and ``status``
    """
    rec = {
        "quantity": quantity,
        "units": units,
        "value": value,
        "reference": reference,
        "error": error,
        "reference_error": reference_error,
        "source": source,
        "floor": floor,
        "explanation": explanation,
    }
    if reason:
        rec.update(status=UNDETERMINED, reason=reason, true_error=None)
        return rec
    if not _finite(value):
        rec.update(
            status=UNDETERMINED,
            reason=f"{quantity} was not measured (value {value!r})",
            true_error=None,
        )
        return rec
    if not _finite(reference):
        rec.update(
            status=UNDETERMINED, reason=f"no reference value ({reference!r})", true_error=None
        )
        return rec
    true = abs(float(value) - float(reference))
    rec["true_error"] = true
    if not _finite(error):
        rec.update(status=UNDETERMINED, reason=f"the error estimate of {quantity} is {error!r}")
        return rec
    bound = float(error) + (float(reference_error) if _finite(reference_error) else 0.0)
    if true <= bound:
        rec.update(status=AGREES, reason="")
    else:
        rec.update(
            status=DISAGREES,
            reason=f"|{quantity} − reference| = {true:.3g} exceeds the error estimate "
            f"{float(error):.3g} + reference error {float(reference_error):.3g}",
        )
    return rec


def worst_status(statuses) -> str | None:
    """The worst of `statuses` (None when there are none)."""
    statuses = [s for s in statuses if s]
    if not statuses:
        return None
    return max(statuses, key=STATUSES.index)


def attach_checks(result: dict, *checks: dict) -> dict:
    """Add `checks` to ``result["checks"]`` and set ``result["status"]`` to the worst."""
    result.setdefault("checks", []).extend(checks)
    result["status"] = worst_status(c["status"] for c in result["checks"])
    return result
