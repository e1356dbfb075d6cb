"""The paper's models, one py-pde PDE class per file (as py-pde's ``pde/pdes/``).

    base.py             GranularPDE: the one model interface (documented there)
    ode_coupled.py      ODECoupledPDE: fields coupled to ODE scalars
    order_parameter.py  OrderParameterPDE   Eq. (op-eq1a)                 Sec. II–III A
    vertical_shear.py   VerticalShearPDE    Eqs. (op-eq1), (mcc)          Sec. V B
    shallow_chute.py    ShallowChutePDE     Eqs. (A1), (conser), (beta)   Sec. III B–D
    deep_layer.py       DeepLayerPDE        Eqs. (z0), (delta)            Sec. IV A
    rotating_drum.py    RotatingDrumPDE     Eqs. (z00), (delta0)          Sec. IV C
    free_surface_chute.py FreeSurfaceChutePDE  Eqs. (op-eq1), (vel), (j), (mass)  Sec. III
    couette.py          CouettePDE          Eqs. (op-eq_couette1), (v1), (sigma3)  Sec. V A

The classes are imported lazily (``from pde_granular.pdes import CouettePDE``) so that
importing the package does not compile or import what a caller does not use.
"""

_CLASSES = {
    "GranularPDE": "base",
    "ODECoupledPDE": "ode_coupled",
    "OrderParameterPDE": "order_parameter",
    "VerticalShearPDE": "vertical_shear",
    "ShallowChutePDE": "shallow_chute",
    "DeepLayerPDE": "deep_layer",
    "RotatingDrumPDE": "rotating_drum",
    "CouettePDE": "couette",
    "CouetteLogPDE": "couette",
    "FreeSurfaceChutePDE": "free_surface_chute",
}

__all__ = list(_CLASSES)


def __getattr__(name):
    if name in _CLASSES:
        from importlib import import_module

        return getattr(import_module(f"{__name__}.{_CLASSES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
