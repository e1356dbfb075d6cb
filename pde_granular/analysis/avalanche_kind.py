"""The kind of a 2D avalanche of the shallow chute (Figs. 4, 5, Fig. stab)."""

from __future__ import annotations

import numpy as np

from ..closures import growth_rate

__all__ = ["avalanche_kind", "UPHILL_SPEED_MIN"]

#: a rear edge climbing faster than this counts as an uphill front
UPHILL_SPEED_MIN = 0.05


def avalanche_kind(h0: float, delta: float, A_final, v_up: float, v_down: float, level: float):
    """Kind of a 2D avalanche run started by a local perturbation of a static layer h0:

    * ``"unstable-layer"``: λ(h0, δ) > 0, the static layer itself is linearly unstable
      (h0 above the neutral curve h_c(δ), Eq. stab1): it fluidizes everywhere, there is
      no avalanche track and no opening angle;
    * ``"none"``: the perturbation decayed (max A < level at the end and no downhill
      front was tracked), e.g. below the existence limit h_s(δ);
    * ``"uphill"``: the rear edge climbs (uphill front speed > UPHILL_SPEED_MIN);
    * ``"triangular"``: otherwise (the avalanche moves only downhill)."""
    if growth_rate(h0, delta) > 0:
        return "unstable-layer"
    if float(np.max(A_final)) < level and not np.isfinite(v_down):
        return "none"
    return "uphill" if (np.isfinite(v_up) and v_up > UPHILL_SPEED_MIN) else "triangular"
