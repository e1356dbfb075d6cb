"""Compile once: a second solve in the same process, by a new model instance with other
parameter values, compiles nothing (numba's compile events are counted).

The paths are those the scenes run: the fused Euler and Runge–Kutta loops and the SciPy
right-hand side of the OP model, the chute's fused Euler, the deep-layer / drum sub-cycled Euler, Couette's
continuous SciPy integrator on the reduced system, and the free-surface chute's fused
stepper. Their kernels take the model parameters as arguments and are cached on disk, so
the first solve loads (or, on a cold cache, compiles) them and every later solve reuses
them; a kernel that captured a parameter as a compiled constant would compile again
here. (py-pde's own steppers — ``runge-kutta`` on other grids, ``scipy``, adaptive ones —
build and compile closures per solve; notes/package-layout.md lists what each compiles.)
"""

from __future__ import annotations

import warnings

import pytest
from numba.core import event


class _CompileCounter(event.Listener):
    def __init__(self):
        self.names: list[str] = []

    def on_start(self, ev):
        disp = ev.data.get("dispatcher")
        self.names.append(getattr(getattr(disp, "py_func", None), "__qualname__", "?"))

    def on_end(self, ev):
        pass


def _compiled_during(fn) -> list[str]:
    counter = _CompileCounter()
    with event.install_listener("numba:compile", counter), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fn()
    return counter.names


def _op(solver):
    from pde import CartesianGrid, ScalarField

    from pde_granular import OrderParameterPDE

    def run(delta):
        eq = OrderParameterPDE(delta=delta)
        state = ScalarField(CartesianGrid([[0, 10]], 40), 0.6)
        dt = None if solver == "scipy" else 0.01
        adaptive = {"adaptive": True} if solver == "adaptive runge-kutta" else {}
        name = "runge-kutta" if adaptive else solver
        eq.solve(state, t_range=0.2, dt=dt, solver=name, tracker=None, **adaptive)

    return run


def _chute(alpha):
    from pde_granular import ShallowChutePDE

    eq = ShallowChutePDE(alpha=alpha)
    state = eq.initial_state(eq.make_grid(L=20.0, N=16))
    eq.solve(state, t_range=0.2, dt=0.01, solver="euler", tracker=None)


def _deep(model):
    def run(value):
        from pde_granular import DeepLayerPDE, RotatingDrumPDE

        eq = DeepLayerPDE(mu=value) if model == "deep" else RotatingDrumPDE(omega=value)
        grid = eq.make_grid(L=20.0, dx=1.0) if model == "deep" else eq.make_grid(dx=10.0)
        state = eq.initial_state(grid)
        eq.solve(state, t_range=0.2, dt=0.01, solver="deep-layer-euler", tracker=None)

    return run


def _couette(W):
    from pde_granular import CouettePDE

    eq = CouettePDE(W=W)
    state = eq.initial_state(eq.make_grid(L=8.0, dz=0.5))
    eq.solve(state, t_range=0.5, solver="scipy-continuous", tracker=None)


def _free_surface(delta0):
    from pde_granular.pdes.free_surface_chute import FreeSurfaceChutePDE

    eq = FreeSurfaceChutePDE(delta0=delta0, beta=0.25, mu=0.4)
    grid = eq.make_grid(L=20.0, nx=10, nz=4)
    state = eq.initial_state(grid, "static", h0=5.5, bump=0.5, bump_width=3.0, bump_position=10.0)
    eq.run_fused(state, 0.2)


CASES = {
    "order-parameter euler": (_op("euler"), 0.4, 0.45),
    "order-parameter runge-kutta": (_op("runge-kutta"), 0.4, 0.45),
    "order-parameter adaptive runge-kutta": (_op("adaptive runge-kutta"), 0.4, 0.45),
    "order-parameter scipy": (_op("scipy"), 0.4, 0.45),
    "shallow chute euler": (_chute, 0.05, 0.07),
    "deep layer": (_deep("deep"), 0.2, 0.25),
    "rotating drum": (_deep("drum"), 0.05, 0.07),
    "couette scipy-continuous": (_couette, 2.0, 2.5),
    "free-surface chute fused": (_free_surface, 1.07, 1.02),
}


@pytest.mark.parametrize("case", list(CASES))
def test_second_solve_compiles_nothing(case):
    run, first, second = CASES[case]
    _compiled_during(lambda: run(first))  # loads the cache (compiles it when cold)
    again = _compiled_during(lambda: run(second))
    assert again == [], f"{case}: a second solve compiled {again}"
