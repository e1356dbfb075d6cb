"""py-pde's SciPy solver on a right-hand side whose kernels are compiled once.

``solver="scipy-kernel"``: see :class:`KernelScipySolver`. The protocol it needs from the
PDE is ``make_kernel_rhs(state) -> rhs(state_data, t)``: a plain Python function that
calls numba kernels compiled once and cached on disk, with the model parameters as
arguments. py-pde's ``"scipy"`` compiles the model's ``make_evolution_rate`` closure
afresh for every solve (≈ 0.25 s for the 1D order-parameter model on an idle machine);
SciPy calls the right-hand side from Python either way, so nothing is lost by calling
the cached kernel from Python instead.
:class:`~pde_granular.pdes.order_parameter.OrderParameterPDE` has it (1D, constant BCs),
and its ``solve(..., solver="scipy")`` runs this solver.
"""

from __future__ import annotations

from pde.solvers.scipy import ScipySolver

__all__ = ["KernelScipySolver"]


class _KernelBackend:
    """py-pde's backend with ``make_pde_rhs`` replaced by the model's kernel right-hand
    side (every other attribute is the backend's own)."""

    def __init__(self, backend, make_kernel_rhs):
        self._backend = backend
        self._make_kernel_rhs = make_kernel_rhs

    def make_pde_rhs(self, eq, state):
        return self._make_kernel_rhs(state)

    def __getattr__(self, name):
        return getattr(self._backend, name)


class KernelScipySolver(ScipySolver):
    """py-pde's ``"scipy"`` solver (``solve_ivp`` between tracker interrupts, the same
    arguments: ``method``, ``rtol``, ``atol``, ...) on the model's
    ``make_kernel_rhs(state)``: the same right-hand side (the same kernel), nothing
    compiled per solve."""

    name = "scipy-kernel"

    def _select_backend(self, state, **kwargs):
        super()._select_backend(state, **kwargs)
        make = getattr(self.pde, "make_kernel_rhs", None)
        if make is None:
            raise ValueError(
                f"solver {self.name!r} needs a PDE with make_kernel_rhs; "
                f"{type(self.pde).__name__} has none"
            )
        if not isinstance(self._backend, _KernelBackend):
            self._backend = _KernelBackend(self._backend, make)
