"""A steady-state problem F(u; p) = 0 on a flat state vector, for continuation.

:class:`SteadyProblem` bundles the residual (the model's evolution rate as a function
of the flat state and one parameter), its Jacobian (analytic if the model offers one,
else coloured central differences on the sparsity pattern), ∂F/∂p, a norm and named
observables. The adapters in :mod:`pde_granular.continuation.adapters` build one for
each model of the package.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from ..errors import ParameterError
from .jacobian import color_columns, fd_jacobian, fd_parameter_derivative

__all__ = ["SteadyProblem"]


@dataclasses.dataclass
class SteadyProblem:
    """F(u; p) = 0 with u ∈ Rⁿ and a scalar parameter p.

    Attributes:
        residual: ``F(u, p) -> ndarray(n)`` (the steady-state right-hand side)
        n: size of the state vector
        sparsity: structural nonzeros of ∂F/∂u (None: dense)
        jacobian: optional analytic ``J(u, p) -> sparse or dense matrix``
        param_name: name of p (for results)
        param_scale: typical size of p (weights p against u in the arclength)
        norm: ``norm(u) -> float`` reported along a branch (default RMS of u)
        observables: ``{name: f(u, p) -> float}`` recorded along a branch
        dFdp: optional analytic ∂F/∂p ``(u, p) -> ndarray``
        description: text for results
    """

    residual: Callable
    n: int
    sparsity: object = None
    jacobian: Callable | None = None
    param_name: str = "p"
    param_scale: float = 1.0
    norm: Callable | None = None
    observables: dict = dataclasses.field(default_factory=dict)
    dFdp: Callable | None = None
    description: str = ""
    _colors: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def __post_init__(self):
        if self.n < 1:
            raise ParameterError(f"state size n={self.n} must be >= 1")
        if self.sparsity is None:
            self.sparsity = np.ones((self.n, self.n), dtype=bool)
        self.sparsity = sp.csc_matrix(self.sparsity, dtype=bool)
        if self.sparsity.shape != (self.n, self.n):
            raise ParameterError(
                f"sparsity has shape {self.sparsity.shape}, expected {(self.n, self.n)}"
            )
        if not self.param_scale > 0:
            raise ParameterError(f"param_scale={self.param_scale!r} must be > 0")

    def F(self, u, p) -> np.ndarray:
        return np.asarray(self.residual(np.asarray(u, float), float(p)), float)

    def J(self, u, p) -> sp.csc_matrix:
        """∂F/∂u at (u, p) as a CSC matrix."""
        if self.jacobian is not None:
            J = self.jacobian(np.asarray(u, float), float(p))
            return J if isinstance(J, sp.csc_matrix) else sp.csc_matrix(J)
        if self._colors is None:
            self._colors = color_columns(self.sparsity)
        return fd_jacobian(lambda v: self.F(v, p), u, self.sparsity, self._colors)

    def Fp(self, u, p) -> np.ndarray:
        if self.dFdp is not None:
            return np.asarray(self.dFdp(np.asarray(u, float), float(p)), float)
        return fd_parameter_derivative(self.F, u, float(p))

    def measure_norm(self, u) -> float:
        if self.norm is not None:
            return float(self.norm(u))
        return float(np.sqrt(np.mean(np.asarray(u) ** 2)))

    def measure(self, u, p) -> dict:
        return {k: float(f(u, p)) for k, f in self.observables.items()}
