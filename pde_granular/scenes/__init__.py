"""Scenes: one module per part of the paper; each registers its scenes on import.

Modules (each owned by the physics it reproduces):
    order_parameter  Sec. II–III A: OP fronts and relaxed stationary chute flows
    stationary_theory Sec. III A: stability diagram, flux–thickness curves, velocity profiles
    shallow_chute    Sec. III B–D: A–h system, avalanches, velocity gap, transition lines
    deep_layer       Sec. IV: z0–δ system, deep avalanches, rotating drum
    shear            Sec. V: Couette flow with the boundary stress ODE, 3D shear
"""

from __future__ import annotations

import importlib

from .registry import SCENES, RunContext, Scene, get_scene, run_scene, scene

__all__ = ["SCENES", "RunContext", "Scene", "get_scene", "run_scene", "scene", "load_all"]

SCENE_MODULES = (
    "order_parameter",
    "stationary_theory",
    "shallow_chute",
    "deep_layer",
    "shear",
    "bifurcation",
)


def load_all() -> dict:
    """Import every scene module (registering its scenes) and return the registry."""
    for mod in SCENE_MODULES:
        importlib.import_module(f"{__name__}.{mod}")
    return SCENES
