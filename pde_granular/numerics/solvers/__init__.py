"""Time steppers of the package, each registered with py-pde under its name, so that
``eq.solve(state, t_range, dt, solver=NAME)`` works for every name below.

One list of names (:data:`SOLVERS`) is the only place they are written; the runner, the
scenes and the CLI read it. Importing this package registers them all.
"""

from __future__ import annotations

# name -> (kind, one line). kind: "explicit-fixed" steps at a fixed dt that must respect
# the model's explicit limit (checked with ``eq.check_dt``); "adaptive" chooses its own
# steps; "implicit" is unconditionally stable in the linear sense.
SOLVERS: dict[str, tuple[str, str]] = {
    "euler": ("explicit-fixed", "py-pde's forward Euler"),
    "explicit": ("explicit-fixed", "py-pde's explicit stepper (Euler unless scheme= is given)"),
    "runge-kutta": ("explicit-fixed", "py-pde's RK4 (adaptive=True: RKF45)"),
    "adams-bashforth": ("explicit-fixed", "py-pde's AB2"),
    "implicit": ("implicit", "py-pde's backward Euler (fixed-point iterations)"),
    "crank-nicolson": ("implicit", "py-pde's Crank–Nicolson (fixed-point iterations)"),
    "scipy": ("adaptive", "SciPy's solve_ivp through py-pde (BDF, Radau, LSODA, RK45, ...)"),
    "scipy-continuous": (
        "adaptive",
        "one SciPy integrator kept across tracker interrupts (checkpointable)",
    ),
    "deep-layer-euler": (
        "explicit-fixed",
        "sub-cycled, positivity-preserving Euler of the deep-layer / drum models",
    ),
    "chute-fused-euler": (
        "explicit-fixed",
        "fused compiled Euler steps of the shallow-chute model (what its solver='euler' runs)",
    ),
    "scipy-kernel": (
        "adaptive",
        "py-pde's scipy solver on cached kernels (what OrderParameterPDE's solver='scipy' runs in 1D)",
    ),
    "fused-runge-kutta": (
        "explicit-fixed",
        "fused compiled RK4 steps (what OrderParameterPDE's solver='runge-kutta' runs in 1D)",
    ),
}

SCIPY_SOLVERS = frozenset(n for n in SOLVERS if n.startswith("scipy"))


def is_explicit_fixed(name: str) -> bool:
    """True for solvers that take a fixed dt bound by an explicit stability limit."""
    return SOLVERS.get(name, ("", ""))[0] == "explicit-fixed"


def register_all() -> None:
    """Import every solver module of the package (registration is by subclassing)."""
    from importlib import import_module

    for mod in _MODULES:
        import_module(f"{__name__}.{mod}")


# module per solver (filled as solvers move here from the model files)
_MODULES: tuple[str, ...] = (
    "continuous_scipy",
    "fused_euler",
    "fused_runge_kutta",
    "kernel_scipy",
    "subcycled_euler",
)
