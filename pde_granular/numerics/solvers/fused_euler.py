"""Fixed-step explicit Euler whose steps are a model's fused compiled kernel.

``solver="chute-fused-euler"``: see :class:`FusedEulerSolver`. The protocol it needs from
the PDE is one method, ``make_fused_euler_steps(state, dt) -> advance(state_data, steps)``
(``advance`` performs `steps` in-place Euler steps ``data += dt·rate(data)`` of the
model's scheme in one compiled call), and optionally ``check_step(state, dt) -> str | None``
(a stability condition of the step on the current state, e.g. an advective CFL number,
checked after every compiled call: a message stops the run with a ``RuntimeError`` naming
the unstable step size, which :func:`pde_granular.runner.simulate` turns into a
``SimulationBlowUp`` keeping the last good state); :class:`~pde_granular.pdes.shallow_chute.ShallowChutePDE`
has it, and its ``solve(..., solver="euler", dt=dt)`` runs this solver.
"""

from __future__ import annotations

from pde.solvers import EulerSolver

__all__ = ["FusedEulerSolver", "fused_stepper"]


class FusedEulerSolver(EulerSolver):
    """Fixed-step explicit Euler whose steps are the model's fused compiled kernel.

    The same scheme as py-pde's Euler step ``state += dt * rhs(state)`` (results agree to
    round-off, see the tests), but all the steps between two tracker interrupts run in one
    compiled call without temporaries. py-pde's controller, trackers and storage are used
    unchanged; ``info["steps"]`` counts the steps as usual. Needs a fixed ``dt`` (not
    adaptive) and a PDE with ``make_fused_euler_steps``.
    """

    name = "chute-fused-euler"

    def make_stepper(self, state, dt=None):
        return fused_stepper(self, state, dt, "make_fused_euler_steps")


def fused_stepper(solver, state, dt, protocol: str):
    """The stepper of a fused fixed-step solver: the PDE's ``protocol(state, dt)`` gives
    ``advance(data, steps)``, which runs all the steps between two tracker interrupts in
    one compiled call; ``check_step`` (optional) is checked after each call."""
    if dt is None or solver.adaptive:
        raise ValueError(f"solver {solver.name!r} needs a fixed dt (adaptive=False)")
    if solver.pde.is_sde or not hasattr(solver.pde, protocol):
        raise ValueError(
            f"solver {solver.name!r} needs a deterministic PDE with {protocol}; "
            f"{type(solver.pde).__name__} has none"
        )
    dt = float(dt)
    solver.info.update(dt=dt, steps=0, dt_adaptive=False, stochastic=False, post_step_data=None)
    solver._select_backend(state)
    advance = getattr(solver.pde, protocol)(state, dt)
    check_step = getattr(solver.pde, "check_step", None)

    def stepper(state, t_start: float, t_end: float) -> float:
        steps = max(1, round((t_end - t_start) / dt))
        advance(state.data, steps)
        solver.info["steps"] += steps
        if check_step is not None:
            msg = check_step(state, dt)
            if msg:
                raise RuntimeError(f"{msg} (the explicit step size dt={dt:g} is unstable)")
        return t_start + (steps - 1) * dt + dt  # the same float as py-pde's loop

    return stepper
