"""Error estimates from runs at two resolutions (Richardson)."""

from __future__ import annotations

__all__ = ["richardson_error"]


def richardson_error(
    coarse: float,
    fine: float,
    order: float,
    *,
    ratio: float = 2.0,
    of: str = "fine",
    safety: float = 1.0,
) -> float:
    """Error estimate from a run at spacing Δ (`coarse`) and Δ/`ratio` (`fine`).

    For an error C Δ^p, the fine run's error is |fine − coarse| / (ratio^p − 1) and the
    coarse run's error ratio^p times that. `order` is the *measured* order p of the
    scheme for this quantity; `safety` ≥ 1 widens the estimate for a pre-asymptotic
    regime.

    Args:
        of: ``"fine"`` or ``"coarse"``: whose error to return
    """
    if order <= 0 or ratio <= 1:
        raise ValueError("order must be > 0 and ratio > 1")
    diff = abs(fine - coarse)
    k = ratio**order
    err_fine = diff / (k - 1.0)
    err = err_fine if of == "fine" else err_fine * k
    return safety * err
