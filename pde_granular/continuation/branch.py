"""The result of a continuation: a :class:`Branch` of solutions with its stability and
special points (folds, Hopf points), storable in HDF5 and as a plain dict (JSON)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np

__all__ = ["Branch", "SpecialPoint"]


@dataclasses.dataclass
class SpecialPoint:
    """A located bifurcation point on a branch.

    Attributes:
        kind: "fold" (limit point, t_p = 0), "hopf" (a complex pair crosses the
            imaginary axis), "branch-end", or an orbit kind ("orbit-fold", ...)
        param: parameter value at the point
        index: index of the branch point just before it
        norm: norm of the state at the point
        frequency: Im λ of the crossing pair (Hopf), else None
        observables: observable values at the point
        tolerance: the location tolerance achieved in the parameter
        eigenvalues: leading eigenvalues at the point
        u: the state at the point (not written by :meth:`Branch.to_dict`)
    """

    kind: str
    param: float
    index: int
    norm: float = float("nan")
    frequency: float | None = None
    observables: dict = dataclasses.field(default_factory=dict)
    tolerance: float = float("nan")
    eigenvalues: np.ndarray | None = None
    u: np.ndarray | None = None

    def to_dict(self) -> dict:
        d = {
            "kind": self.kind,
            "param": self.param,
            "index": self.index,
            "norm": self.norm,
            "frequency": self.frequency,
            "observables": dict(self.observables),
            "tolerance": self.tolerance,
        }
        if self.eigenvalues is not None:
            lam = np.asarray(self.eigenvalues)
            d["eigenvalues_real"] = lam.real.tolist()
            d["eigenvalues_imag"] = lam.imag.tolist()
        return d


@dataclasses.dataclass
class Branch:
    """Points (u_i, p_i) of a solution branch, ordered along its arclength.

    Attributes:
        param_name: the continuation parameter
        param: p_i
        norm: the problem's norm of u_i
        observables: {name: array over the points}
        eigenvalues: (n_points, k) leading eigenvalues (NaN-padded), descending Re
        n_unstable: number of eigenvalues with Re > 0 at each point
        tangent_p: parameter component of the unit tangent (changes sign at folds)
        special: located special points
        states: u_i (kept in memory and in HDF5; not in :meth:`to_dict`)
        info: free-form metadata (model, grid, tolerances)
        stop_reason: why the continuation ended
    """

    param_name: str
    param: np.ndarray
    norm: np.ndarray
    observables: dict
    eigenvalues: np.ndarray
    n_unstable: np.ndarray
    tangent_p: np.ndarray
    special: list
    states: np.ndarray | None = None
    info: dict = dataclasses.field(default_factory=dict)
    stop_reason: str = ""

    # ------------------------------------------------------------------ views
    @property
    def stable(self) -> np.ndarray:
        return np.asarray(self.n_unstable) == 0

    def __len__(self) -> int:
        return len(self.param)

    def points(self, kind: str) -> list:
        return [s for s in self.special if s.kind == kind]

    def first(self, kind: str) -> SpecialPoint | None:
        pts = self.points(kind)
        return pts[0] if pts else None

    # ------------------------------------------------------------------ I/O
    def to_dict(self, *, states: bool = False) -> dict:
        lam = np.asarray(self.eigenvalues)
        d = {
            "param_name": self.param_name,
            "param": np.asarray(self.param).tolist(),
            "norm": np.asarray(self.norm).tolist(),
            "observables": {k: np.asarray(v).tolist() for k, v in self.observables.items()},
            "stable": self.stable.tolist(),
            "n_unstable": np.asarray(self.n_unstable).tolist(),
            "tangent_p": np.asarray(self.tangent_p).tolist(),
            "leading_eigenvalue_real": lam[:, 0].real.tolist() if lam.size else [],
            "leading_eigenvalue_imag": lam[:, 0].imag.tolist() if lam.size else [],
            "special": [s.to_dict() for s in self.special],
            "info": self.info,
            "stop_reason": self.stop_reason,
        }
        if states and self.states is not None:
            d["states"] = np.asarray(self.states).tolist()
        return d

    def save(self, path) -> Path:
        """Write the branch to an HDF5 file (group ``branch``)."""
        import h5py

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(path, "w") as f:
            g = f.create_group("branch")
            g.attrs["param_name"] = self.param_name
            g.attrs["stop_reason"] = self.stop_reason
            g.attrs["info"] = json.dumps(self.info, default=_json_default)
            g["param"] = np.asarray(self.param, float)
            g["norm"] = np.asarray(self.norm, float)
            g["eigenvalues"] = np.asarray(self.eigenvalues, complex)
            g["n_unstable"] = np.asarray(self.n_unstable, int)
            g["tangent_p"] = np.asarray(self.tangent_p, float)
            if self.states is not None:
                g["states"] = np.asarray(self.states, float)
            go = g.create_group("observables")
            for k, v in self.observables.items():
                go[k] = np.asarray(v, float)
            gs = g.create_group("special")
            for i, s in enumerate(self.special):
                gi = gs.create_group(f"{i:04d}")
                meta = s.to_dict()
                meta.pop("eigenvalues_real", None)
                meta.pop("eigenvalues_imag", None)
                gi.attrs["meta"] = json.dumps(meta, default=_json_default)
                if s.eigenvalues is not None:
                    gi["eigenvalues"] = np.asarray(s.eigenvalues, complex)
                if s.u is not None:
                    gi["u"] = np.asarray(s.u, float)
        return path

    @classmethod
    def load(cls, path) -> Branch:
        import h5py

        with h5py.File(path, "r") as f:
            g = f["branch"]
            special = []
            for key in sorted(g["special"]):
                gi = g["special"][key]
                meta = json.loads(gi.attrs["meta"])
                special.append(
                    SpecialPoint(
                        kind=meta["kind"],
                        param=meta["param"],
                        index=meta["index"],
                        norm=meta["norm"],
                        frequency=meta["frequency"],
                        observables=meta["observables"],
                        tolerance=meta["tolerance"],
                        eigenvalues=gi["eigenvalues"][()] if "eigenvalues" in gi else None,
                        u=gi["u"][()] if "u" in gi else None,
                    )
                )
            return cls(
                param_name=str(g.attrs["param_name"]),
                param=g["param"][()],
                norm=g["norm"][()],
                observables={k: g["observables"][k][()] for k in g["observables"]},
                eigenvalues=g["eigenvalues"][()],
                n_unstable=g["n_unstable"][()],
                tangent_p=g["tangent_p"][()],
                special=special,
                states=g["states"][()] if "states" in g else None,
                info=json.loads(g.attrs["info"]),
                stop_reason=str(g.attrs["stop_reason"]),
            )


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.floating, np.integer)):
        return obj.item()
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return str(obj)
