"""What a run is told by its caller, and what a scene needs from a run.

* :class:`RunOptions` — the options the command line sets for every :func:`simulate
  <pde_granular.runner.simulate>` call of a scene (live plot, movie, progress bar,
  default stored attributes). They are passed explicitly: ``simulate(...,
  options=RunOptions(live=True))``, or given to a whole scene with
  ``with run_options(live=True): run_scene(...)``, which makes them the default of every
  ``simulate`` call inside (a context variable, so threads and sweeps do not share it;
  :func:`current_run_options`).
* :func:`run_info` / :func:`package_versions` — the attributes stored with every
  trajectory (scene, parameters, seed, versions, creation time).
* :func:`initial_state_or` — the state a continuation sweep hands to a scene.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import sys
import time
import warnings
from pathlib import Path

from .errors import ParameterError
from .serialization import jsonable

__all__ = [
    "RunOptions",
    "run_options",
    "current_run_options",
    "run_info",
    "package_versions",
    "initial_state_or",
]


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """Options of a run that are not the physics (set by the command line).

    Attributes:
        live: draw the run as it goes (:class:`~pde_granular.trackers.live_plot.LivePlotTracker`)
        movie: write an mp4 of the live frames here (needs ffmpeg)
        frames_dir: folder of the live PNG frames (default: next to the movie, or
            ``live_frames/``)
        progress: False hides the progress bar even when the run is not quiet
        info: attributes stored with every trajectory when the run passes none of its
            own (scene, parameters, seed: see :func:`run_info`)
    """

    live: bool = False
    movie: Path | None = None
    frames_dir: Path | None = None
    progress: bool | None = None
    info: dict | None = None


_DEFAULT = RunOptions()
_CURRENT: contextvars.ContextVar[RunOptions | None] = contextvars.ContextVar(
    "pde_granular_run_options", default=None
)


def current_run_options() -> RunOptions:
    """The options in force (:func:`run_options`), else the defaults."""
    return _CURRENT.get() or _DEFAULT


@contextlib.contextmanager
def run_options(options: RunOptions | None = None, **changes):
    """Make `options` (or the current options with `changes`) the default of every
    :func:`~pde_granular.runner.simulate` call inside the ``with`` block; yields them.

    ``with run_options(live=True): run_scene("front")`` — the CLI's ``--live``
    (see :func:`pde_granular.scenes.registry.run_scene_recorded`). Unknown option names
    are a :class:`~pde_granular.errors.ParameterError`.
    """
    fields = {f.name for f in dataclasses.fields(RunOptions)}
    unknown = set(changes) - fields
    if unknown:
        raise ParameterError(f"unknown run option(s) {sorted(unknown)}; allowed: {sorted(fields)}")
    new = dataclasses.replace(options or current_run_options(), **changes)
    token = _CURRENT.set(new)
    try:
        yield new
    finally:
        _CURRENT.reset(token)


def package_versions() -> dict:
    """Versions of the package and of what computes with it (stored with every run)."""
    import numba
    import numpy as np
    import pde
    import scipy

    from .version import __version__

    return {
        "pde_granular": __version__,
        "py-pde": pde.__version__,
        "numba": numba.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "python": sys.version.split()[0],
    }


def run_info(scene: str = "", params: dict | None = None, **extra) -> dict:
    """Attributes stored with every trajectory: scene, parameters, seed, versions, extras.

    The seed is taken from ``extra["seed"]``, else from ``params["seed"]`` (None if the
    run is deterministic).
    """
    params = dict(params or {})
    seed = extra.pop("seed", params.get("seed"))
    info = {
        "scene": scene,
        "params": jsonable(params),
        "seed": jsonable(seed),
        "versions": package_versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    info.update(jsonable(extra))
    return info


def initial_state_or(ctx, default):
    """The initial state a sweep (continuation) hands to a scene, else `default`.

    Scenes that can start from a given state call
    ``state = initial_state_or(ctx, my_initial_state)``. ``ctx.initial_state`` may be a
    py-pde field or the path of a stored trajectory (its last frame is used); it is used
    only when it is compatible (same grid and data shape) with `default`.
    """
    given = getattr(ctx, "initial_state", None)
    if given is None:
        path = getattr(ctx, "initial_state_path", None)
        if path is None:
            return default
        given = path
    if isinstance(given, (str, Path)):
        from .storage import open_trajectory

        store = open_trajectory(given)
        given = store[-1] if len(store) else None
        store.close()
        if given is None:
            return default
    if given.data.shape != default.data.shape or given.grid != default.grid:
        warnings.warn(
            "the given initial state does not fit this run (grid or fields differ); "
            "using the scene's own initial state",
            stacklevel=2,
        )
        return default
    out = default.copy()
    out.data[...] = given.data
    return out
