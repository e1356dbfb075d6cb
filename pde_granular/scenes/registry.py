"""The scene registry: named, parameterised reproductions of the paper's results.

A scene is a short function ``scene(p, ctx) -> dict`` that builds grid, state and PDE
with only the terms it needs, runs it and returns the measured quantities together
with their numerical error estimate. Register it with the :func:`scene` decorator:

    @scene("front", "1D solid/fluid front of Eq. (op-eq1a) vs V=(1-2δ)/√2",
           defaults=dict(delta=0.3, L=100.0, dz=0.25, t_end=60.0),
           quick=dict(L=60.0), figure="Sec. II")
    def front(p, ctx):
        ...
        return {"front_speed": v, "front_speed_theory": v0, "error_estimate": err}

The registry validates parameters before any work (unknown names and wrong types are
errors naming the allowed keys; ``limits=`` gives each numeric parameter its allowed
range), measures ``wall_time_s`` and checks that every result reports an
``error_estimate``. A scene with an exact or independent reference returns its verdicts
(``checks``, ``status``; see :mod:`pde_granular.analysis.verdict`); a ``disagrees`` is
printed on stderr. ``coverage=`` lists parameter points at which the coverage check
(:mod:`pde_granular.analysis.coverage`) compares the error estimates with the true
errors. Results are strict JSON: a non-finite number becomes ``null`` and its key is
listed in ``nonfinite`` with the value it had.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..paper_values import notes_for
from ..serialization import summarise_nonfinite, to_jsonable

__all__ = [
    "Scene",
    "RunContext",
    "Limit",
    "CoveragePoint",
    "scene",
    "SCENES",
    "get_scene",
    "run_scene",
    "run_scene_recorded",
    "parse_assignment",
    "PARAMETER_GLOSSARY",
    "parameter_meanings",
]


@dataclasses.dataclass(frozen=True)
class Limit:
    """Allowed range of a numeric scene parameter (checked before the scene runs).

    ``integer=True`` also requires an integer; for list parameters every element is
    checked; ``allow=`` lists extra values accepted outside the range (e.g. 0 = "off").
    """

    low: float = -math.inf
    high: float = math.inf
    low_inclusive: bool = True
    high_inclusive: bool = True
    integer: bool = False
    why: str = ""
    allow: tuple = ()

    def describe(self) -> str:
        lb = "[" if self.low_inclusive else "("
        hb = "]" if self.high_inclusive else ")"
        text = f"{lb}{self.low:g}, {self.high:g}{hb}"
        if self.integer:
            text = "integer in " + text
        if self.allow:
            text += " or " + ", ".join(repr(a) for a in self.allow)
        return text

    def validate(self, scene_name: str, key: str, value) -> None:
        values = value if isinstance(value, (list, tuple)) else [value]
        for v in values:
            if v in self.allow:
                continue
            ok = isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            if ok:
                x = float(v)
                ok = math.isfinite(x) or (x == self.high == math.inf)
                ok = ok and (x >= self.low if self.low_inclusive else x > self.low)
                ok = ok and (x <= self.high if self.high_inclusive else x < self.high)
                ok = ok and (not self.integer or float(x).is_integer())
            if not ok:
                extra = f" ({self.why})" if self.why else ""
                raise ParameterError(
                    f"{scene_name}: parameter {key}={v!r} is outside the "
                    f"allowed range {self.describe()}{extra}"
                )


@dataclasses.dataclass(frozen=True)
class CoveragePoint:
    """A parameter point at which the coverage check runs a scene.

    ``quick`` runs it at the scene's quick settings (before `params`); ``slow`` puts it
    behind the ``slow`` test marker; ``floor`` is the absolute error below which the
    estimate need not be within 10× of the true error.
    """

    params: dict
    quick: bool = True
    slow: bool = False
    floor: float = 0.0
    label: str = ""


@dataclasses.dataclass
class RunContext:
    """What a scene needs to know about how it is run (not about the physics).

    Attributes:
        outdir: folder for figures (created on demand); None = write no figures
        out: path of an HDF5 file to store the trajectory in (None = do not store)
        quiet: suppress progress output

    The live plot and movie of ``pde-granular run --live/--movie`` are run options
    (:class:`pde_granular.run_options.RunOptions`, given by :func:`run_scene_recorded`).
    """

    outdir: Path | None = None
    out: Path | None = None
    quiet: bool = False
    scene_name: str = ""
    params: dict = dataclasses.field(default_factory=dict)
    #: continuation sweeps: the state to start from (a py-pde field) or a stored
    #: trajectory (its last frame); scenes honour it with
    #: ``state = pde_granular.runner.initial_state_or(ctx, default_state)``
    initial_state: Any = None
    initial_state_path: Path | None = None
    #: figures that failed to draw (the result is kept; ``run_scene`` reports them)
    figure_errors: list = dataclasses.field(default_factory=list)

    def figure_path(self, name: str) -> Path | None:
        """Path for a figure file called `name` (None if figures are disabled)."""
        if self.outdir is None:
            return None
        self.outdir = Path(self.outdir)
        self.outdir.mkdir(parents=True, exist_ok=True)
        return self.outdir / name

    def save_figure(
        self, name: str, draw, *, nrows: int = 1, ncols: int = 1, figsize=(6.0, 4.0), dpi: int = 110
    ) -> Path | None:
        """Draw a figure with ``draw(fig, axes)`` and save it as `name` (PNG, Agg).

        The figure is drawn in the package's one matplotlib style
        (:func:`pde_granular.plotting.style`: fonts, sizes, grid) and laid out tightly.

        Does nothing (returns None) when figures are disabled (``outdir`` is None). A
        figure that fails to draw is a warning (kept in ``figure_errors`` and in the
        result's ``figure_errors``), never a lost result: scenes compute and return their
        numbers first and draw with this method.
        """
        path = self.figure_path(name)
        if path is None:
            return None
        _wait_for_prefetch()  # never import matplotlib in two threads at once
        # a pyplot-free Agg figure: no GUI backend, no global figure registry, and no
        # import of pyplot (≈1 s) for scenes whose only figure this is
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from ..plotting import style, tight_layout

        try:
            with style():
                fig = Figure(figsize=figsize)
                FigureCanvasAgg(fig)
                axes = fig.subplots(nrows, ncols, squeeze=False)
                draw(fig, axes.ravel() if axes.size > 1 else axes[0, 0])
                tight_layout(fig)
                fig.savefig(path, dpi=dpi)
        except Exception as err:  # noqa: BLE001 - a figure must never lose a result
            self.figure_errors.append(f"{name}: {type(err).__name__}: {err}")
            warnings.warn(f"figure {name} could not be drawn: {err}", RuntimeWarning, stacklevel=2)
            return None
        return path


@dataclasses.dataclass
class Scene:
    name: str
    func: Callable[[dict, RunContext], dict]
    description: str
    defaults: dict
    quick: dict
    figure: str = ""
    caption: str = ""
    paper: str = ""  # what the paper reports, for the reproduction report
    time_dependent: bool = True
    notes: tuple = ()  # items of docs/paper-notes.md (corrections) this scene relies on
    limits: dict = dataclasses.field(default_factory=dict)  # parameter -> Limit
    coverage: tuple = ()  # CoveragePoint records for the coverage check
    parameter_help: dict = dataclasses.field(default_factory=dict)  # parameter -> meaning

    def resolve(self, overrides: dict | None = None, *, quick: bool = False) -> dict:
        """Defaults, then quick settings, then user overrides (validated)."""
        p = dict(self.defaults)
        if quick:
            p.update(self.quick)
        for key, value in (overrides or {}).items():
            if key not in self.defaults:
                allowed = ", ".join(sorted(self.defaults))
                raise ParameterError(
                    f"unknown parameter {key!r} for scene {self.name!r}; allowed: {allowed}"
                )
            p[key] = _coerce(self.name, key, value, self.defaults[key])
        for key, limit in self.limits.items():
            if key in p and p[key] is not None:
                limit.validate(self.name, key, p[key])
        return p


SCENES: dict[str, Scene] = {}


def scene(
    name: str,
    description: str,
    *,
    defaults: dict,
    quick: dict | None = None,
    figure: str = "",
    caption: str = "",
    paper: str = "",
    time_dependent: bool = True,
    notes: tuple | None = None,
    limits: dict | None = None,
    coverage=(),
    parameter_help: dict | None = None,
):
    """Decorator registering a scene function under `name`.

    `notes` lists the items of ``docs/paper-notes.md`` (corrections to the paper) the
    scene relies on; by default those of :data:`pde_granular.paper_values.SCENE_NOTES`.
    `limits` maps parameter names to :class:`Limit` (or ``(low, high)`` tuples,
    inclusive); `coverage` is a sequence of :class:`CoveragePoint` (or plain parameter
    dicts); `parameter_help` maps parameter names to one line of meaning (see
    :func:`parameter_meanings`).
    """
    lim = {k: (v if isinstance(v, Limit) else Limit(*v)) for k, v in (limits or {}).items()}
    cov = tuple(c if isinstance(c, CoveragePoint) else CoveragePoint(dict(c)) for c in coverage)

    def register(func):
        if name in SCENES:
            raise RuntimeError(f"scene {name!r} registered twice")
        for key in quick or {}:
            if key not in defaults:
                raise RuntimeError(f"scene {name!r}: quick key {key!r} not in defaults")
        if time_dependent and "t_end" not in defaults:
            raise RuntimeError(f"time-dependent scene {name!r} must accept t_end")
        for key in lim:
            if key not in defaults:
                raise RuntimeError(f"scene {name!r}: limit for unknown parameter {key!r}")
        for key in parameter_help or {}:
            if key not in defaults:
                raise RuntimeError(f"scene {name!r}: help for unknown parameter {key!r}")
        for point in cov:
            for key in point.params:
                if key not in defaults:
                    raise RuntimeError(f"scene {name!r}: coverage key {key!r} not in defaults")
        SCENES[name] = Scene(
            name,
            func,
            description,
            dict(defaults),
            dict(quick or {}),
            figure,
            caption,
            paper,
            time_dependent,
            tuple(notes_for(name) if notes is None else notes),
            lim,
            cov,
            dict(parameter_help or {}),
        )
        return func

    return register


#: meanings of parameter names that mean the same in every scene that has them (lengths in
#: grain sizes l, times in τ: the paper's scaled units); a scene whose parameter means
#: something else says so in :data:`pde_granular.scenes.parameter_help.SCENE_PARAMETER_HELP`
PARAMETER_GLOSSARY = {
    "t_end": "end time of the run (τ)",
    "dt": "fixed time step (explicit solvers: checked against the model's stability limit)",
    "dx": "grid spacing along x (grain sizes)",
    "dz": "grid spacing along z, across the layer (grain sizes)",
    "L": "length (or depth) of the domain (grain sizes)",
    "solver": "time stepper (a name of pde_granular.numerics.solvers.SOLVERS)",
    "scheme": "spatial scheme of the model (first-order / second-order)",
    "splitting": "sub-step scheme of the deep-layer-euler solver (lie, strang or forward-backward; the drum scene also auto: forward-backward where steady flow is expected, else lie)",
    "tol": "tolerance of the adaptive solver or of the measurement",
    "rtol": "relative tolerance of the adaptive solver",
    "seed": "seed of the random numbers (a run is a function of it)",
    "workers": "parallel worker processes (0 or 1: in this process)",
    "scheduler": "address of a dask-distributed scheduler (empty: local)",
    "refine": "also run at half the resolution to estimate the error",
    "sample_interval": "time between samples of the trackers (τ)",
}


def _docstring_arguments(obj) -> dict:
    """``name: meaning`` lines of the Parameters/Args sections of `obj`'s docstrings."""
    import inspect
    import re

    out: dict = {}
    for doc in (inspect.getdoc(obj), inspect.getdoc(getattr(obj, "__init__", None))):
        for line in (doc or "").splitlines():
            m = re.match(r"^\s{2,8}(\w+)(?: \([^)]*\))?: (\S.*)$", line)
            if m:
                out.setdefault(m.group(1), m.group(2).strip())
    return out


def parameter_meanings(sc) -> dict:
    """One line of meaning for each parameter of scene `sc` (None where none is written),
    from the first source that has one: the scene decorator's ``parameter_help``, the
    scene's entry of :data:`~pde_granular.scenes.parameter_help.SCENE_PARAMETER_HELP`, a
    ``name: meaning`` line of the scene function's docstring, :data:`PARAMETER_GLOSSARY`.
    (The models' docstrings are not used: a scene's ``L`` or ``h`` need not be the
    model's.)"""
    from .parameter_help import SCENE_PARAMETER_HELP

    sources = [
        dict(getattr(sc, "parameter_help", None) or {}),
        SCENE_PARAMETER_HELP.get(getattr(sc, "name", ""), {}),
        _docstring_arguments(sc.func),
        PARAMETER_GLOSSARY,
    ]
    return {key: next((src[key] for src in sources if src.get(key)), None) for key in sc.defaults}


def get_scene(name: str) -> Scene:
    """The registered scene `name`. Only the module that registers it is imported
    (:data:`pde_granular.scenes.SCENE_INDEX`: one scene answers without importing every
    model); a name not in the index loads all scene modules before it is refused."""
    if name not in SCENES:
        from . import SCENE_INDEX

        module = SCENE_INDEX.get(name)
        if module is not None:
            import importlib

            importlib.import_module(f"{__package__}.{module}")
    if name not in SCENES:
        from . import load_all

        load_all()
    if name not in SCENES:
        raise ParameterError(f"unknown scene {name!r}; available: {', '.join(sorted(SCENES))}")
    return SCENES[name]


def _prefetch_figure_modules():
    """Import matplotlib's figure and Agg canvas in a background thread while the scene
    computes (compiled loops that release the GIL, file reads), so that
    :meth:`RunContext.save_figure` finds them loaded. ``save_figure`` and the end of
    :func:`run_scene` wait for the thread (:func:`_wait_for_prefetch`): matplotlib is never
    imported by two threads at once, and no thread is left when the process ends.
    Returns the thread (None if they are loaded already)."""
    import threading

    if "matplotlib.backends.backend_agg" in sys.modules:
        return None

    def load():
        try:
            import matplotlib.backends.backend_agg  # noqa: F401
            import matplotlib.figure  # noqa: F401
        except Exception:  # noqa: BLE001 - save_figure imports (and reports) it again
            pass

    thread = threading.Thread(target=load, name="prefetch-matplotlib", daemon=True)
    _PREFETCH.append(thread)
    thread.start()
    return thread


#: the running prefetch threads (:func:`_prefetch_figure_modules`)
_PREFETCH: list = []


def _wait_for_prefetch() -> None:
    while _PREFETCH:
        _PREFETCH.pop().join()


def run_scene(
    name: str, overrides: dict | None = None, ctx: RunContext | None = None, *, quick: bool = False
) -> dict:
    """Run scene `name` with parameter `overrides` and return its result dict.

    The result always holds ``scene``, ``params``, ``wall_time_s`` (the time this call
    took) and ``error_estimate``.
    """
    sc = get_scene(name)
    p = sc.resolve(overrides, quick=quick)
    ctx = ctx or RunContext()
    ctx.scene_name = name
    ctx.params = dict(p)
    prefetch = _prefetch_figure_modules() if ctx.outdir is not None else None
    t0 = time.perf_counter()
    try:
        result = sc.func(p, ctx)
    finally:
        if prefetch is not None:
            _wait_for_prefetch()  # no thread left importing when the process ends
    wall = time.perf_counter() - t0
    if "error_estimate" not in result:
        raise RuntimeError(f"scene {name!r} returned no error_estimate")
    # the scene's own wall time, measured here: everything the call did (checks and
    # figures included); work it reused from an earlier scene in the same process is
    # not in it (such a scene says so with ``<part>_shared`` and ``<part>_wall_time_s``)
    result["wall_time_s"] = wall
    if ctx.figure_errors:
        result["figure_errors"] = list(ctx.figure_errors)
    out = {"scene": name, "params": p}
    out.update(result)
    nonfinite: dict = {}
    out = to_jsonable(out, nonfinite)
    if nonfinite:
        out["nonfinite"] = summarise_nonfinite(nonfinite)
    for rec in out.get("checks", []):
        if rec.get("status") == "disagrees":
            why = rec.get("reason", "")
            if rec.get("explanation"):
                why += f" — explained: {rec['explanation']}"
            print(
                f"pde-granular: {name}: {rec['quantity']} disagrees with its reference "
                f"({rec.get('source') or 'reference'}): {why}",
                file=sys.stderr,
            )
    return out


def run_scene_recorded(
    name: str, overrides: dict | None = None, ctx=None, *, quick: bool = False, **options
) -> dict:
    """``run_scene`` with :func:`run_options`: every trajectory the scene stores gets
    the scene name, its resolved parameters, seed and versions as attributes, even if the
    scene passes no ``info``; `options` are further run options (``live``, ``movie``, …)."""
    from ..run_options import run_info, run_options

    params = get_scene(name).resolve(overrides, quick=quick)
    with run_options(info=run_info(name, params), **options):
        return run_scene(name, overrides, ctx, quick=quick)


def parse_assignment(text: str) -> tuple[str, Any]:
    """Parse ``key=value`` from the command line (value: int, float, bool or string)."""
    if "=" not in text:
        raise ParameterError(f"--set expects key=value, got {text!r}")
    key, value = text.split("=", 1)
    return key.strip(), value.strip()


def _coerce(scene_name: str, key: str, value, default):
    """Convert a (possibly string) value to the type of the default."""
    if not isinstance(value, str):
        if isinstance(default, bool) and not isinstance(value, (bool, int, np.integer)):
            raise ParameterError(f"{scene_name}: parameter {key} must be a boolean, got {value!r}")
        return value
    text = value
    try:
        if isinstance(default, bool):
            if text.lower() in ("1", "true", "yes", "on"):
                return True
            if text.lower() in ("0", "false", "no", "off"):
                return False
            raise ValueError
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float) or default is None:
            return float(text)
        if isinstance(default, (list, tuple)):
            return [float(x) for x in text.strip().strip("[]").split(",") if x.strip()]
    except ValueError:
        kind = type(default).__name__ if default is not None else "float"
        raise ParameterError(
            f"{scene_name}: parameter {key} must be of type {kind}, got {text!r}"
        ) from None
    return text
