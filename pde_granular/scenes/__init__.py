"""Scenes: one module per part of the paper; each registers its scenes on import.

Modules (each owned by the physics it reproduces):
    order_parameter  Sec. II–III A: OP fronts and relaxed stationary chute flows
    stationary_theory Sec. III A: stability diagram, flux–thickness curves, velocity profiles
    shallow_chute    Sec. III B–C: A–h system, 1D avalanches, velocity gap, work–precision
    chute_flux       Sec. III C: the chute fed by a fixed influx (Fig. aval_fl)
    chute_avalanches_2d Sec. III D: 2D avalanches, opening angle (Figs. 4, 5)
    chute_transition Sec. III D: triangular/uphill transition lines (Figs. stab, 8)
    deep_layer       Sec. IV: z0–δ system, deep avalanches, rotating drum
    shear            Sec. V: Couette flow with the boundary stress ODE, 3D shear
    free_surface     Sec. III: the full OP chute with a free surface (flow, avalanches, Fig. stab)
"""

from __future__ import annotations

import importlib

from .registry import SCENES, RunContext, Scene, get_scene, run_scene, scene

__all__ = ["SCENES", "RunContext", "Scene", "get_scene", "run_scene", "scene", "load_all"]

SCENE_MODULES = (
    "order_parameter",
    "stationary_theory",
    "shallow_chute",
    "chute_flux",
    "chute_avalanches_2d",
    "chute_transition",
    "deep_layer",
    "shear",
    "bifurcation",
    "free_surface",
)

#: where each scene is registered, so that running one scene imports one module (checked
#: against the registry by ``tests/test_cli.py``); a scene missing here still works
#: through :func:`load_all`
SCENE_INDEX = {
    "front": "order_parameter",
    "stationary-flow": "order_parameter",
    "work-precision-order-parameter": "order_parameter",
    "stability-diagram": "stationary_theory",
    "flux-thickness": "stationary_theory",
    "velocity-profile": "stationary_theory",
    "avalanche-1d": "shallow_chute",
    "velocity-gap": "shallow_chute",
    "work-precision-chute": "shallow_chute",
    "chute-flux": "chute_flux",
    "avalanche-2d": "chute_avalanches_2d",
    "opening-angle": "chute_avalanches_2d",
    "transition-line": "chute_transition",
    "transition-line-fig8": "chute_transition",
    "deep-avalanche": "deep_layer",
    "drum": "deep_layer",
    "drum-hysteresis": "deep_layer",
    "drum-timeseries": "deep_layer",
    "drum-profile": "deep_layer",
    "work-precision-drum": "deep_layer",
    "couette": "shear",
    "couette-stress": "shear",
    "couette-bifurcation": "shear",
    "shear-3d": "shear",
    "work-precision-couette": "shear",
    "chute-branch": "bifurcation",
    "couette-branch": "bifurcation",
    "drum-branch": "bifurcation",
    "free-surface-flow": "free_surface",
    "free-surface-avalanche-1d": "free_surface",
    "free-surface-avalanche-3d": "free_surface",
    "free-surface-transition-line": "free_surface",
    "work-precision-free-surface": "free_surface",
}


def load_all() -> dict:
    """Import every scene module (registering its scenes) and return the registry."""
    for mod in SCENE_MODULES:
        importlib.import_module(f"{__name__}.{mod}")
    return SCENES
