"""Bifurcation analysis of the package's models: continuation of steady states through
folds, their stability, and the location of folds and Hopf points.

    problem      SteadyProblem: F(u; p) on the flat state vector, Jacobian, ∂F/∂p
    jacobian     coloured central finite differences on a sparsity pattern
    newton       Newton's method with sparse LU
    arclength    pseudo-arclength continuation (ContinuationSettings, continuation)
    stability    leading eigenvalues (dense or shift-invert ARPACK)
    bifurcations fold and Hopf test functions and their location
    branch       Branch / SpecialPoint result objects (HDF5, dict)
    adapters     SteadyProblem builders for the package's models
    periodic     periodic orbits by shooting: Newton, continuation from a Hopf point,
                 Floquet multipliers, orbit folds (Shooting, orbit_continuation, shoot)
    fronts       the uphill travelling front's branch and fold as a Branch
    boundaries   one-grid regime boundaries for figures: couette_boundaries (W_H, orbit
                 fold, bistable window), couette_hopf, drum_hopf (Ω_c), grid_convergence
    plot         plot_branch(path_or_branch, out_png)
"""

from .arclength import ContinuationSettings, continuation
from .boundaries import couette_boundaries, couette_hopf, drum_hopf
from .branch import Branch, SpecialPoint
from .newton import newton
from .periodic import OrbitSettings, PeriodicOrbit, Shooting, orbit_continuation, shoot
from .plot import plot_branch
from .problem import SteadyProblem
from .stability import leading_eigenvalues

__all__ = [
    "Branch",
    "ContinuationSettings",
    "OrbitSettings",
    "PeriodicOrbit",
    "Shooting",
    "SpecialPoint",
    "SteadyProblem",
    "continuation",
    "couette_boundaries",
    "couette_hopf",
    "drum_hopf",
    "leading_eigenvalues",
    "newton",
    "orbit_continuation",
    "plot_branch",
    "shoot",
]
