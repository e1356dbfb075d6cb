"""Numerical substrate shared by every model: one ghost-cell vocabulary and stencils
(:mod:`.stencils`), the time steppers registered with py-pde by name (:mod:`.solvers`).

Imports go down only: ``pdes`` uses ``numerics``; ``numerics`` knows nothing of models
except through the small protocols documented in each solver.
"""
