"""3D shear between two vertical plates: OP equation with δ(y) from Mohr–Coulomb (Sec. V B)."""

from __future__ import annotations

import math

import numpy as np
from pde import CartesianGrid, ScalarField

from ..closures import mohr_coulomb_delta_3d
from ..errors import ParameterError, check_positive, check_range
from .order_parameter import OrderParameterPDE

__all__ = ["VerticalShearPDE"]


class VerticalShearPDE(OrderParameterPDE):
    r"""Order parameter across the gap between two vertical plates (Sec. V B).

    .. math::
        ρ_t = ρ_{yy} + ρ(1−ρ)(ρ − δ(y)),\qquad
        δ(y) = \frac{1}{φ_1²−φ_0²}\Big[\frac{g²(y+L)² + σ_{xy}²}{P² − g²(y+L)² − σ_{xy}²} − φ_0²\Big]

    (Eq. mcc, from φ = (σ1−σ3)/(2√(σ1σ3)), Eq. mcc3, with σ_{1,3} = P ± √(g²(y+L)²+σxy²),
    all diagonal stresses = P, σ_yz = −g(y+L) carrying the weight). The plates are at
    y = 0 (moving) and y = −2L; δ is symmetric about the mid-plane y = −L, so the
    half-gap −L < y < 0 is solved with ρ_y = 0 at the moving wall and at the mid-plane
    (symmetry). The velocity relative to the solid core follows from σ_xy = η v_y + ρσ_xy
    (η = 1): v(y) − v(−L) = σ_xy ∫_{−L}^y (1−ρ) dy'. Near the wall, 1−ρ decays into the
    solid as exp[−∫ √(1−δ)] (WKB, paper-notes item 9: for 1−ρ), i.e. with the Gaussian
    coefficient δ'(y_f)/(4√(1−δ(y_f))) at the fluid/solid front y_f where the tail starts.

    ``VerticalShearPDE(L=100, c0=2, sigma_xy=10, phi0=0.5, phi1=0.6, g=1, P=None)``

    The :class:`~pde_granular.pdes.order_parameter.OrderParameterPDE` on the 1D half gap
    with the field δ(y) of Eq. (mcc) on the grid of the state and ``bc`` = ρ_y = 0 at both
    ends (``{"x-": {"derivative": 0}, "x+": {"derivative": 0}}``; the grid's axis is y):
    its right-hand sides, kernels and fused Euler loop, nothing of its own.

    State (``field_names``): ``rho``.

    Parameters:
        L: half gap width (plates at y=0 and y=−2L)
        c0: P = c0·g·L (Janssen saturation; c0 > 1) — or give `P` directly
        sigma_xy: the shear stress σ_xy (set by the wall speed)
        phi0, phi1: tangents of the dynamic and static repose angles (φ0 < φ1)
        g: gravity (sets the stress unit)
        P: the pressure (overrides c0)
    """

    field_names = ("rho",)

    def __init__(
        self,
        L: float = 100.0,
        c0: float = 2.0,
        sigma_xy: float = 10.0,
        phi0: float = 0.5,
        phi1: float = 0.6,
        g: float = 1.0,
        P: float | None = None,
    ):
        """Shear between vertical plates (see the class docstring)."""
        super().__init__(
            delta=0.0, bc={"x-": {"derivative": 0.0}, "x+": {"derivative": 0.0}}, max_dx=math.inf
        )
        self.L = check_positive("L", L)
        self.g = check_positive("g", g)
        self.sigma_xy = check_positive("sigma_xy", sigma_xy, allow_zero=True)
        self.phi0 = check_positive("phi0", phi0)
        self.phi1 = check_range(
            "phi1", phi1, self.phi0, math.inf, low_inclusive=False, why="phi1 must exceed phi0"
        )
        if P is None:
            self.c0 = check_range("c0", c0, 1.0, math.inf, low_inclusive=False)
            self.P = self.c0 * self.g * self.L
        else:
            self.P = check_positive("P", P)
            self.c0 = self.P / (self.g * self.L)
        tau_max = math.hypot(self.g * self.L, self.sigma_xy)
        if not self.P > tau_max:
            raise ParameterError(
                f"P={self.P:g} (c0={self.c0:g}) must exceed sqrt(g²L²+sigma_xy²)={tau_max:g}: "
                "otherwise the minor principal stress σ3 is not positive at the walls (Eq. mcc)"
            )
        self._store_spec(
            L=self.L,
            c0=self.c0,
            sigma_xy=self.sigma_xy,
            phi0=self.phi0,
            phi1=self.phi1,
            g=self.g,
            P=self.P,
        )

    @property
    def expression(self) -> str:
        return "d_t rho = laplace(rho) + rho*(1-rho)*(rho - delta(y))"

    # ------------------------------------------------------------------ geometry
    def make_grid(self, *, dz: float = 0.5) -> CartesianGrid:
        """The half gap −L < y < 0 with spacing ≈ `dz` (at least 8 cells)."""
        dz = check_positive("dz", dz)
        n = max(int(round(self.L / dz)), 8)
        return CartesianGrid([[-self.L, 0.0]], n)

    def delta_at(self, y):
        """δ(y) of Eq. (mcc) (closures.mohr_coulomb_delta_3d)."""
        y = np.asarray(y, float)
        return mohr_coulomb_delta_3d(y, self.P, self.sigma_xy, self.phi0, self.phi1, self.L, self.g)

    def ddelta(self, y):
        """dδ/dy (analytic): (2g²(y+L) P²/(P²−τ²)²)/(φ1²−φ0²)."""
        y = np.asarray(y, float)
        tau2 = self.g**2 * (y + self.L) ** 2 + self.sigma_xy**2
        return (
            2
            * self.g**2
            * (y + self.L)
            * self.P**2
            / (self.P**2 - tau2) ** 2
            / (self.phi1**2 - self.phi0**2)
        )

    initial_kinds = ("wall",)

    def initial_state(self, grid, kind: str = "wall", *, width: float = 3.0) -> ScalarField:
        """kind="wall": ρ = 1 − 0.9·exp(y/width), fluidized next to the moving wall, solid
        inside."""
        if kind not in ("wall", "default"):
            raise ParameterError(f"kind={kind!r} unknown; allowed: {', '.join(self.initial_kinds)}")
        y = grid.axes_coords[0]
        return ScalarField(
            grid, 1.0 - 0.9 * np.exp(y / check_positive("width", width)), label="rho"
        )

    def check_state(self, state) -> str | None:
        r = state.data
        if r.min() < -1e-6 or r.max() > 1 + 1e-6:
            return f"rho left [0, 1] (min {r.min():.3g}, max {r.max():.3g})"
        return None

    # ------------------------------------------------------------------ δ(y) field
    def _delta_array(self, grid) -> np.ndarray:
        return np.ascontiguousarray(self.delta_at(grid.axes_coords[0]), dtype=float)

    # ------------------------------------------------------------------ analysis
    def velocity_profile(self, state) -> np.ndarray:
        """v(y) − v(−L) = σ_xy ∫_{−L}^y (1−ρ) (cell centres, η=1)."""
        u = 1.0 - state.data
        dz = state.grid.discretization[0]
        return self.sigma_xy * (np.cumsum(u) - 0.5 * u) * dz
