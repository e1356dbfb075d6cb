"""Runs retried with a smaller time step when the explicit step breaks a stability limit
that is only known during the run (the advective CFL condition of the chute behind a
fast front, where the pile is thickest)."""

from __future__ import annotations

from ..errors import SimulationBlowUp

__all__ = ["retry_halving_dt", "RETRYABLE"]

#: words of a SimulationBlowUp message that a smaller step can cure
RETRYABLE = ("CFL", "finite")


def retry_halving_dt(run, dt: float, *, retries: int = 3, retry_on=RETRYABLE, on_retry=None):
    """``run(dt)``, retried with dt/2 (up to `retries` times) when it raises
    SimulationBlowUp whose message contains one of `retry_on`; ``on_retry()`` (if given)
    is called before each retry (e.g. to reset the trackers of the failed run). Returns
    (the result of run, the dt used); re-raises anything else, and the last failure."""
    for k in range(retries + 1):
        try:
            return run(dt), dt
        except SimulationBlowUp as err:
            if k == retries or not any(w in str(err) for w in retry_on):
                raise
            dt /= 2
            if on_retry is not None:
                on_retry()
    raise AssertionError  # pragma: no cover
