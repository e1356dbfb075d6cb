"""Stored runs as data: ``open_run`` and the xarray / netCDF export, for every model.

Each model runs a short trajectory through ``simulate`` into an HDF5 file; the opened run
must give back the stored frames exactly (against plain h5py), the ODE scalars as time
series, the tracker series, and an ``xarray.Dataset`` / netCDF file holding the same
numbers with coordinates and units."""

import h5py
import numpy as np
import pde
import pytest

from pde_granular import (
    CouettePDE,
    DeepLayerPDE,
    OrderParameterPDE,
    RotatingDrumPDE,
    ShallowChutePDE,
    VerticalShearPDE,
    open_run,
)
from pde_granular.errors import GranularError
from pde_granular.runner import SafeFileStorage, simulate


def _op(tmp):
    grid = pde.CartesianGrid([[-6.0, 0.0]], 24)
    eq = OrderParameterPDE(delta=1.1)
    return eq, eq.initial_state(grid, "fluid"), dict(dt=eq.stable_dt(grid)), "z"


def _chute(tmp):
    eq = ShallowChutePDE(alpha=0.05, beta=0.25, delta0=1.07)
    grid = eq.make_grid(L=40.0, N=40)
    return (
        eq,
        eq.initial_state(
            grid, "bump", h0=5.5, bump_amplitude=1.0, bump_width=5.0, bump_position=20.0
        ),
        dict(dt=0.02),
        "x",
    )


def _deep(tmp):
    eq = DeepLayerPDE(mu=0.2, beta=3.15, convection="G1")
    grid = eq.make_grid(L=60.0, dx=1.0)
    state = eq.initial_state(
        grid,
        "bump",
        delta0=0.75,
        z0_background=1e-6,
        bump_amplitude=5.0,
        bump_x=30.0,
        bump_width=10.0,
    )
    return eq, state, dict(dt=0.05, solver="deep-layer-euler"), "x"


def _drum(tmp):
    eq = RotatingDrumPDE(omega=0.05, mu=0.2, beta=3.15, s0=20.0, zeta0=0.2)
    return (
        eq,
        eq.initial_state(eq.make_grid(dx=1.0), "rest", delta=0.9, z0=1e-3),
        dict(dt=0.1, solver="deep-layer-euler"),
        "s",
    )


def _couette(tmp):
    eq = CouettePDE(W=2.0, S0=0.1, Gamma=0.01)
    grid = eq.make_grid(L=eq.required_length(), dz=0.5)
    return (
        eq,
        eq.initial_state(grid, S=1.0),
        dict(dt=None, solver="scipy-continuous", method="BDF", rtol=1e-6, atol=1e-6),
        "z",
    )


def _shear(tmp):
    eq = VerticalShearPDE(L=30.0, sigma_xy=3.0)
    grid = eq.make_grid(dz=0.5)
    return eq, eq.initial_state(grid), dict(dt=0.05), "y"


def _free_surface(tmp):
    from pde_granular.pdes.free_surface_chute import FreeSurfaceChutePDE

    eq = FreeSurfaceChutePDE(delta0=1.07, beta=0.25, mu=0.4)
    grid = eq.make_grid(L=20.0, nx=10, nz=4)
    state = eq.initial_state(grid, kind="static", h0=5.5, bump=0.5, bump_width=3.0)
    return eq, state, dict(dt=0.5 * eq.stable_dt(grid)), "x"


MODELS = {
    "free-surface-chute": _free_surface,
    "order-parameter": _op,
    "shallow-chute": _chute,
    "deep-layer": _deep,
    "rotating-drum": _drum,
    "couette": _couette,
    "vertical-shear": _shear,
}


@pytest.mark.parametrize("model", sorted(MODELS))
def test_open_run_and_xarray(model, tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    eq, state, solver, axis = MODELS[model](tmp_path)
    path = tmp_path / "run.h5"
    tracker = pde.trackers.DataTracker(lambda s, t: float(np.mean(s.data)), interrupts=0.5)
    simulate(
        eq,
        state,
        2.0,
        trackers=[tracker],
        storage=SafeFileStorage(path),
        quiet=True,
        store_interval=0.5,
        **solver,
    )
    run = open_run(path)
    with h5py.File(path, "r") as f:
        data, times = np.asarray(f["data"]), np.asarray(f["times"])
    np.testing.assert_array_equal(run.times, times)
    np.testing.assert_array_equal(run.fields[-1].data, data[-1])
    assert len(run.fields) == len(times) >= 4
    ds = run.to_xarray()
    assert axis in ds.coords and "time" in ds.coords
    assert ds.attrs["Conventions"].startswith("CF")
    for name in ds.data_vars:
        assert ds[name].attrs["units"] == "1" and ds[name].attrs["long_name"]
    scalars = run.ode_scalars
    n_fields = len(run.labels) - len(scalars)
    for k, label in enumerate(run.labels[:n_fields]):
        stored = data[:, k] if data.ndim == 2 + state.grid.num_axes else data
        np.testing.assert_array_equal(ds[label].values, stored)
    for k, name in enumerate(scalars):  # ODE scalars: one number per frame
        np.testing.assert_array_equal(ds[name].values, data[:, n_fields + k, 0])
    nc = run.to_netcdf(tmp_path / "run.nc")
    back = xr.open_dataset(nc, engine="h5netcdf")
    for name in ds.data_vars:
        np.testing.assert_array_equal(back[name].values, ds[name].values)
    back.close()


def test_open_run_rejects_missing_and_broken_files(tmp_path):
    with pytest.raises(GranularError):
        open_run(tmp_path / "nothing.h5")
    bad = tmp_path / "bad.h5"
    bad.write_bytes(b"not an hdf5 file")
    with pytest.raises(GranularError):
        open_run(bad)


def test_sweep_table_to_dataframe_and_xarray(tmp_path):
    """A sweep folder (as `pde-granular sweep` writes it) becomes a tidy table and a
    Dataset with one dimension per swept parameter; a failed point is NaN there."""
    import json

    pytest.importorskip("pandas")
    pytest.importorskip("xarray")
    from pde_granular.rundata import open_sweep

    rows = [
        {"id": f"p{i}{j}", "delta": d, "h": h, "status": "ok", "flux": d * h, "regime": "steady"}
        for i, d in enumerate((0.7, 0.8))
        for j, h in enumerate((5, 6, 7))
    ]
    rows[-1].update(status="failed", flux=None)
    (tmp_path / "sweep.json").write_text(json.dumps({"scene": "stationary-flow", "rows": rows}))
    (tmp_path / "sweep_spec.json").write_text(
        json.dumps({"scene": "stationary-flow", "grids": ["delta=0.7,0.8", "h=5:7:3"]})
    )
    table = open_sweep(tmp_path)
    df = table.to_dataframe()
    assert len(df) == 6 and {"delta", "h", "flux", "regime"} <= set(df.columns)
    ds = table.to_xarray()
    assert ds["flux"].dims == ("delta", "h") and ds["flux"].shape == (2, 3)
    assert ds["flux"].sel(delta=0.8, h=6).item() == pytest.approx(4.8)
    assert np.isnan(ds["flux"].sel(delta=0.8, h=7).item())
    assert "regime" not in ds  # text columns stay in the table


def test_export_command_writes_netcdf(tmp_path):
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    from pde_granular.cli import main

    eq, state, solver, _ = _op(tmp_path)
    path = tmp_path / "run.h5"
    simulate(
        eq, state, 1.0, storage=SafeFileStorage(path), quiet=True, store_interval=0.25, **solver
    )
    assert main(["export", str(path), "--netcdf", str(tmp_path / "run.nc")]) == 0
    ds = xr.open_dataset(tmp_path / "run.nc", engine="h5netcdf")
    assert ds["rho"].dims == ("time", "z") and ds.attrs["Conventions"] == "CF-1.8"
    ds.close()
    assert main(["export", str(path)]) == 2  # nothing asked for: a clear error
