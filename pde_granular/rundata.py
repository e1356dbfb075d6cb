"""A stored run as data: ``open_run("run.h5")`` for notebooks and analysis tools.

    run = pde_granular.open_run("run.h5")
    run.times              # frame times (NumPy array)
    run.fields[-1]         # the last frame as a py-pde field (FieldCollection or ScalarField)
    run.scalars            # ODE scalars of the state (e.g. Couette's S) as time series
    run.trackers           # {tracker: {"times": ..., quantity: ...}}
    run.params, run.attrs  # the scene's parameters; every stored attribute
    ds = run.to_xarray()   # xarray.Dataset with physical coordinate names and units
    run.plot("figures/")   # the package's standard figures of the file

    sweep = pde_granular.rundata.open_sweep("sweep-front/")
    sweep.to_dataframe()   # tidy table, one row per point (pandas)
    sweep.to_xarray()      # one dimension per swept parameter

``to_xarray`` needs the optional ``xarray`` package (``pip install "pde-granular[xarray]"``);
netCDF export (``pde-granular export run.h5 --netcdf run.nc``) also needs ``h5netcdf``.
Every variable carries ``long_name`` and ``units`` attributes; all quantities of the
theory are dimensionless (lengths in grain-size units, times in the units of the
order-parameter relaxation), so ``units`` is ``"1"``. The conventions follow CF
(``Conventions = "CF-1.8"``).
"""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np

from .errors import GranularError

__all__ = ["open_run", "StoredRun", "open_sweep", "SweepTable", "optional_import"]

#: physical names of the grid axes, by model class (py-pde's Cartesian axes are x, y, z)
AXIS_NAMES = {
    "ShallowChutePDE": ("x", "y"),  # downhill, across the chute
    "DeepLayerPDE": ("x",),  # downhill
    "RotatingDrumPDE": ("s",),  # along the free surface, centre at s=0
    "CouettePDE": ("z",),  # across the gap, moving plate at z=0
    "CouetteLogPDE": ("z",),
    "VerticalShearPDE": ("y",),  # between the plates
}

#: long names of the state fields
LONG_NAMES = {
    "rho": "order parameter (1 solid, 0 fluid)",
    "w": "logarithm of the fluid fraction, ln(1 - rho)",
    "A": "amplitude of the fluidized mode",
    "h": "layer thickness",
    "z0": "depth of the fluidized layer",
    "delta": "Mohr-Coulomb control parameter delta (slope)",
    "S": "shear stress at the moving plate",
}


def optional_import(name: str, extra: str):
    """Import an optional dependency or raise a clear error naming the extra to install."""
    try:
        return importlib.import_module(name)
    except ImportError as err:
        raise GranularError(
            f'this needs the optional package {name!r}: pip install "pde-granular[{extra}]" '
            f"(or pip install {name})"
        ) from err


class _Frames:
    """Lazy sequence of the stored frames as py-pde fields."""

    def __init__(self, run: StoredRun):
        self._run = run

    def __len__(self) -> int:
        return len(self._run.times)

    def __getitem__(self, i):
        store = self._run._storage()
        try:
            if isinstance(i, slice):
                return [store[k] for k in range(len(self))[i]]
            return store[int(i)]
        finally:
            store.close()

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]


class StoredRun:
    """A run stored by pde-granular (HDF5, py-pde ``FileStorage`` layout)."""

    def __init__(self, path):
        from .storage import read_attributes, read_trackers

        self.path = Path(path)
        self.attrs: dict = read_attributes(self.path)
        self.params: dict = dict(self.attrs.get("params") or {})
        self.scene: str = self.attrs.get("scene") or ""
        self.trackers: dict = read_trackers(self.path)
        store = self._storage()
        try:
            self.times = np.asarray(store.times, float)
            self.grid = store.grid
            self._data = None
            first = store[0] if len(store) else None
        finally:
            store.close()
        if first is None:
            raise GranularError(f"{self.path} holds no frames")
        self.labels = self._labels(first)
        self.fields = _Frames(self)

    # -- reading ----------------------------------------------------------------------
    def _storage(self):
        from .storage import open_trajectory

        return open_trajectory(self.path)

    @staticmethod
    def _labels(field) -> list[str]:
        if hasattr(field, "fields"):
            return [f.label or f"field{i}" for i, f in enumerate(field.fields)]
        return [field.label or "field"]

    @property
    def model_class(self) -> str:
        return str((self.attrs.get("model") or {}).get("class", "")).rsplit(".", 1)[-1]

    @property
    def ode_scalars(self) -> tuple:
        """Names of the global ODE scalars held in the state (stored as constant fields)."""
        spec = self.attrs.get("model") or {}
        cls = spec.get("class", "")
        if not cls:
            return ()
        module, _, name = cls.rpartition(".")
        try:
            return tuple(getattr(getattr(importlib.import_module(module), name), "ode_scalars", ()))
        except (ImportError, AttributeError):
            return ()

    def data(self) -> np.ndarray:
        """All frames as one array (time first), read once."""
        if self._data is None:
            from .storage import _h5_read

            with _h5_read(self.path) as f:
                self._data = np.asarray(f["data"][: len(self.times)])
        return self._data

    @property
    def scalars(self) -> dict:
        """``{name: values at times}`` for the ODE scalars of the state."""
        names = self.ode_scalars
        if not names:
            return {}
        data = self.data()
        n_fields = len(self.labels) - len(names)
        return {
            n: data[:, n_fields + k].reshape(len(self.times), -1)[:, 0] for k, n in enumerate(names)
        }

    def axis_names(self) -> tuple:
        names = AXIS_NAMES.get(self.model_class)
        if names and len(names) == self.grid.num_axes:
            return names
        bounds = self.grid.axes_bounds
        if self.grid.num_axes == 1 and bounds[0][1] == 0.0 and bounds[0][0] < 0.0:
            return ("z",)  # a layer below its free surface at z = 0
        return tuple(self.grid.axes)

    # -- export -----------------------------------------------------------------------
    def to_xarray(self):
        """The run as an ``xarray.Dataset``: one variable per state field on (time, axes),
        ODE scalars and tracker series as time series, parameters as attributes."""
        xr = optional_import("xarray", "xarray")
        import json

        data = self.data()
        axes = self.axis_names()
        coords = {
            "time": (
                "time",
                self.times,
                {"long_name": "time", "units": "1", "standard_name": "time"},
            )
        }
        for name, values in zip(axes, self.grid.axes_coords):
            coords[name] = (
                name,
                np.asarray(values),
                {
                    "long_name": f"coordinate {name}",
                    "units": "1",
                    "axis": name.upper() if name in "xyz" else "X",
                },
            )
        variables = {}
        scalars = self.ode_scalars
        multi = data.ndim == 2 + self.grid.num_axes
        for k, label in enumerate(self.labels):
            values = data[:, k] if multi else data
            if label in scalars:
                variables[label] = (
                    "time",
                    values.reshape(len(self.times), -1)[:, 0],
                    {"long_name": LONG_NAMES.get(label, label), "units": "1"},
                )
            else:
                variables[label] = (
                    ("time", *axes),
                    values,
                    {"long_name": LONG_NAMES.get(label, label), "units": "1"},
                )
        for tname, series in self.trackers.items():
            t = np.asarray(series.get("times", []), float)
            dim = f"{tname}_time"
            if t.size == 0:
                continue
            coords[dim] = (dim, t, {"long_name": f"times of {tname}", "units": "1"})
            for key, values in series.items():
                if key == "times":
                    continue
                values = np.asarray(values)
                dims = (dim,) + tuple(f"{tname}_{key}_{i}" for i in range(values.ndim - 1))
                variables[f"{tname}_{key}"] = (
                    dims,
                    values,
                    {"long_name": f"{key} ({tname})", "units": "1"},
                )
        attrs = {
            "Conventions": "CF-1.8",
            "title": f"pde-granular run {self.scene}".strip(),
            "source": "pde-granular",
            "scene": self.scene,
            "model": self.model_class,
            "params": json.dumps(self.params),
            "history": f"exported from {self.path.name}",
        }
        for key in ("model", "solver", "versions", "status", "seed"):
            if key in self.attrs:
                attrs[f"run_{key}"] = json.dumps(self.attrs[key])
        for key, value in self.params.items():
            if isinstance(value, (int, float, str)) and not isinstance(value, bool):
                attrs[f"param_{key}"] = value
        return xr.Dataset(variables, coords=coords, attrs=attrs)

    def to_netcdf(self, path) -> Path:
        """Write the run as CF-style netCDF 4 (via h5netcdf)."""
        optional_import("h5netcdf", "xarray")
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp")
        self.to_xarray().to_netcdf(tmp, engine="h5netcdf")
        tmp.replace(path)
        return path

    def plot(self, outdir=None) -> list:
        """Draw the package's standard figures of this run; returns the PNG paths."""
        from .plotting import plot_trajectory

        outdir = Path(outdir) if outdir is not None else self.path.parent
        return plot_trajectory(self.path, outdir)

    def __repr__(self) -> str:
        return (
            f"StoredRun({str(self.path)!r}, scene={self.scene!r}, frames={len(self.times)}, "
            f"fields={self.labels}, trackers={sorted(self.trackers)})"
        )


def open_run(path) -> StoredRun:
    """Open a stored run (see the module docstring)."""
    return StoredRun(path)


class SweepTable:
    """The gathered results of ``pde-granular sweep`` (``DIR/sweep.json``): one row per
    point, the swept parameters named by ``DIR/sweep_spec.json``."""

    def __init__(self, path):
        import json

        path = Path(path)
        folder = path if path.is_dir() else path.parent
        table = folder / "sweep.json"
        if not table.is_file():
            raise GranularError(f"{folder} holds no sweep.json (not a sweep output folder)")
        data = json.loads(table.read_text(encoding="utf-8"))
        spec_path = folder / "sweep_spec.json"
        spec = json.loads(spec_path.read_text(encoding="utf-8")) if spec_path.is_file() else {}
        self.folder = folder
        self.scene: str = data.get("scene", "")
        self.rows: list[dict] = list(data.get("rows", []))
        grids = spec.get("grids") or []
        keys = (
            [str(g).split("=", 1)[0].strip() for g in grids]
            if isinstance(grids, list)
            else list(grids)
        )
        self.swept: list[str] = [k for k in keys if any(k in r for r in self.rows)]

    def columns(self) -> list[str]:
        cols: list[str] = []
        for r in self.rows:
            for k, v in r.items():
                if k not in cols and not isinstance(v, (list, dict)):
                    cols.append(k)
        return cols

    def to_dataframe(self):
        """A tidy pandas DataFrame (one row per point, scalar columns)."""
        pd = optional_import("pandas", "xarray")
        cols = self.columns()
        return pd.DataFrame([{k: r.get(k) for k in cols} for r in self.rows], columns=cols)

    def to_xarray(self):
        """An ``xarray.Dataset`` with one dimension per swept parameter; numeric results
        are variables on that grid (NaN where a point failed or is missing)."""
        xr = optional_import("xarray", "xarray")
        if not self.swept:
            raise GranularError("the sweep names no swept parameters (sweep_spec.json missing)")
        axes = {k: sorted({r[k] for r in self.rows if k in r}) for k in self.swept}
        shape = tuple(len(v) for v in axes.values())
        numeric = [
            c
            for c in self.columns()
            if c not in self.swept
            and all(
                isinstance(r.get(c), (int, float)) and not isinstance(r.get(c), bool)
                for r in self.rows
                if r.get(c) is not None
            )
            and any(r.get(c) is not None for r in self.rows)
        ]
        variables = {}
        for c in numeric:
            arr = np.full(shape, np.nan)
            for r in self.rows:
                if r.get(c) is None:
                    continue
                idx = tuple(axes[k].index(r[k]) for k in self.swept)
                arr[idx] = float(r[c])
            variables[c] = (tuple(self.swept), arr, {"units": "1"})
        coords = {
            k: (k, np.asarray(v), {"long_name": f"swept parameter {k}", "units": "1"})
            for k, v in axes.items()
        }
        return xr.Dataset(
            variables,
            coords=coords,
            attrs={"Conventions": "CF-1.8", "scene": self.scene, "source": "pde-granular sweep"},
        )


def open_sweep(path) -> SweepTable:
    """Open the output folder (or its ``sweep.json``) of ``pde-granular sweep``."""
    return SweepTable(path)
