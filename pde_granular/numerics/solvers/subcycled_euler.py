"""Sub-cycled, positivity-preserving Euler for the z0–δ models (py-pde name
``"deep-layer-euler"``).

Each outer step `dt` (the step that trackers, storage and the drum noise see) is split
into sub-steps h ≤ the state-dependent bound of
:func:`~pde_granular.numerics.deep_layer_kernels.stable_substep`, each a first-order
(``"lie"``, ``"forward-backward"``) or second-order (``"strang"``) split step
(:mod:`pde_granular.numerics.deep_layer_kernels`): z0 ≥ 0 and stability hold by
construction, quiescent phases (z0 ~ 1e-20) keep their relative accuracy and run at the
outer step, avalanches take as many sub-steps as they need.

All outer steps between two tracker interrupts run inside one compiled call
(:func:`~pde_granular.numerics.deep_layer_kernels.run_outer_steps`), whose model
parameters are runtime arguments: it is compiled once and cached on disk, so a second
solve, another instance or another grid compiles nothing.
"""

from __future__ import annotations

import numpy as np
from pde.solvers.base import SolverBase

from ...errors import ParameterError
from ..deep_layer_kernels import SPLITTINGS, run_outer_steps

__all__ = ["SubcycledEulerSolver"]


class SubcycledEulerSolver(SolverBase):
    """Fixed outer step, state-dependent positivity-preserving sub-steps inside.

    Parameters:
        pde: a model with ``subcycled_arguments(state, safety, splitting)`` (returning
            the float and integer parameter vectors and the regularization rates of
            :func:`~pde_granular.numerics.deep_layer_kernels.run_outer_steps`):
            :class:`~pde_granular.pdes.deep_layer.DeepLayerPDE`,
            :class:`~pde_granular.pdes.rotating_drum.RotatingDrumPDE`
        backend: accepted for py-pde's interface; the loop is always compiled (numba)
        safety: sub-steps are `safety` × the positivity/stability bound, in (0, 1]
        splitting: ``"lie"``, ``"forward-backward"`` (first order) or ``"strang"``
            (second order); ``None`` takes the model's ``splitting``

    ``info["steps"]`` counts outer steps, ``info["substeps"]`` sub-steps,
    ``info["post_step_data"][0]`` the z0 removed by the safety net (0 in every tested
    run). The sub-step sequence is a pure function of the state, so a run resumed at an
    outer step reproduces the uninterrupted run exactly.
    """

    name = "deep-layer-euler"

    def __init__(
        self,
        pde,
        *,
        backend="auto",
        safety: float = 0.9,
        splitting: str | None = None,
        **kwargs,
    ):
        kwargs.pop("adaptive", None)
        if kwargs:
            raise ParameterError(f"deep-layer-euler: unknown options {sorted(kwargs)}")
        if not hasattr(pde, "subcycled_arguments"):
            raise ParameterError(
                f"deep-layer-euler needs a z0–δ model (DeepLayerPDE, RotatingDrumPDE), "
                f"got {type(pde).__name__}"
            )
        super().__init__(pde, backend=backend)
        if not 0 < safety <= 1:
            raise ParameterError(f"safety={safety:g} must be in (0, 1]")
        if splitting is not None and splitting not in SPLITTINGS:
            raise ParameterError(f"splitting={splitting!r} must be one of {', '.join(SPLITTINGS)}")
        self.safety = float(safety)
        self.splitting = splitting

    def make_stepper(self, state, dt: float | None = None):
        """``stepper(state, t_start, t_end) -> t_last``: round((t_end − t_start)/dt)
        outer steps (at least one) in one compiled call."""
        if dt is None or not dt > 0:
            raise ParameterError("deep-layer-euler needs a fixed outer step dt > 0")
        dt = float(dt)
        self.info["dt"] = dt
        self.info["steps"] = 0
        self.info["substeps"] = 0
        self.info["dt_adaptive"] = False
        self.info["stochastic"] = False
        self.info["backend"] = "numba"
        splitting = self.splitting or getattr(self.pde, "splitting", "lie")
        self.info["splitting"] = splitting
        fpar, ipar, reg = self.pde.subcycled_arguments(state, self.safety, splitting)
        post = np.zeros(1)
        self.info["post_step_data"] = post
        tmp = np.empty((6, state.grid.shape[0]))

        def stepper(st, t_start: float, t_end: float) -> float:
            steps = max(1, round((t_end - t_start) / dt))
            t_last, sub = run_outer_steps(st.data, t_start, steps, dt, fpar, ipar, reg, post, tmp)
            self.info["steps"] += steps
            self.info["substeps"] += int(sub)
            return float(t_last)

        return stepper
