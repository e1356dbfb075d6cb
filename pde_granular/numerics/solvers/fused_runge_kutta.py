"""Fixed-step classical Runge–Kutta whose steps are a model's fused compiled kernel.

``solver="fused-runge-kutta"``: see :class:`FusedRungeKuttaSolver`. The protocol it needs
from the PDE is ``make_fused_rk4_steps(state, dt) -> advance(state_data, steps)``
(`steps` in-place RK4 steps in py-pde's arithmetic, one compiled call) and optionally
``check_step`` as for :mod:`.fused_euler`; with ``adaptive=True``,
``make_fused_rkf45_stepper(state)`` (py-pde's adaptive Runge–Kutta–Fehlberg stepping,
one compiled call per tracker interval).
:class:`~pde_granular.pdes.order_parameter.OrderParameterPDE` has it (1D, constant BCs),
and its ``solve(..., solver="runge-kutta", dt=dt)`` runs this solver: py-pde's RK4 builds
and compiles its stepper and the model's right-hand side afresh for every solve
(≈ 1.7 s each), this one loads a kernel compiled once and cached on disk.
"""

from __future__ import annotations

import numpy as np
from pde.solvers import RungeKuttaSolver
from pde.tools.math import OnlineStatistics

from .fused_euler import fused_stepper

__all__ = ["FusedRungeKuttaSolver"]


class FusedRungeKuttaSolver(RungeKuttaSolver):
    """Fixed-step classical RK4 (py-pde's ``"runge-kutta"`` with a fixed dt, the same
    arithmetic: results agree to round-off) whose steps between two tracker interrupts run
    in one cached compiled call. Needs a fixed ``dt`` and a PDE with
    ``make_fused_rk4_steps``."""

    name = "fused-runge-kutta"

    def make_stepper(self, state, dt=None):
        if not self.adaptive:
            return fused_stepper(self, state, dt, "make_fused_rk4_steps")
        return self._adaptive_stepper(state, self.dt_default if dt is None else dt)

    def _adaptive_stepper(self, state, dt):
        """py-pde's adaptive Runge–Kutta–Fehlberg stepper (its error estimate, step
        acceptance and ``adjust_dt``; the same steps to round-off), each tracker interval
        one call of the model's ``make_fused_rkf45_stepper(state)``."""
        make = getattr(self.pde, "make_fused_rkf45_stepper", None)
        if self.pde.is_sde or make is None:
            raise ValueError(
                f"solver {self.name!r} with adaptive=True needs a deterministic PDE with "
                f"make_fused_rkf45_stepper; {type(self.pde).__name__} has none"
            )
        self._select_backend(state)
        advance = make(state)
        stats = np.array([0.0, 0.0, 0.0, np.inf, -np.inf])  # count, mean, M2, min, max
        record = OnlineStatistics()
        self.info.update(
            dt=float(dt), steps=0, dt_adaptive=True, stochastic=False, post_step_data=None
        )
        self.info["dt_statistics"] = record
        tolerance, dt_min, dt_max = float(self.tolerance), float(self.dt_min), float(self.dt_max)

        def stepper(state, t_start: float, t_end: float) -> float:
            t, dt_next, steps, status = advance(
                state.data, t_start, t_end, self.info["dt"], tolerance, dt_min, dt_max, stats
            )
            self.info["steps"] += int(steps)
            record.count, record.mean, record._mean2 = int(stats[0]), stats[1], stats[2]
            record.min, record.max = stats[3], stats[4]
            if status == 2:  # py-pde's messages
                raise RuntimeError(f"Encountered NaN even though dt < {dt_min}")
            if status == 1:
                raise RuntimeError(f"Time step below {dt_min}")
            self.info["dt"] = float(dt_next)
            return float(t)

        return stepper
