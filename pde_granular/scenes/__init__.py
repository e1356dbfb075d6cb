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


def load_all() -> dict:
    """Import every scene module (registering its scenes) and return the registry."""
    for mod in SCENE_MODULES:
        importlib.import_module(f"{__name__}.{mod}")
    return SCENES
