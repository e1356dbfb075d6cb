"""Storage, crash safety, resume and sweeps (issue 6).

The model is tests/infra_models.ToyReactionPDE (a 1D field plus a scalar ODE variable
carried as a uniform field, optional seeded noise). Fixed-step Euler on the same step
grid is deterministic, so "resume equals the uninterrupted run" is checked to 1e-12
(measured: exactly 0.0).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pde
import pytest
from pde.trackers.base import TrackerBase

sys.path.insert(0, str(Path(__file__).parent))
from infra_models import ToyReactionPDE, make_grid, sigkill_when  # noqa: E402

from pde_granular.errors import ParameterError, SimulationBlowUp  # noqa: E402
from pde_granular.runner import (SafeFileStorage, initial_state_or, open_trajectory,  # noqa: E402
                                 read_attributes, read_trackers, resume, run_info, simulate,
                                 step_seed)
from trackers import FrontTracker  # noqa: E402

HERE = Path(__file__).parent


def _run(path, t_end, *, noise=0.0, backend="numpy", info=None, **kw):
    eq = ToyReactionPDE(noise=noise, seed=11)
    state = eq.initial_state(make_grid())
    return simulate(eq, state, t_end, dt=0.01, backend=backend, storage=path,
                    store_interval=0.25, info=info, **kw)


def test_attributes_readable_with_h5py_and_pypde(tmp_path):
    path = tmp_path / "run.h5"
    front = FrontTracker(0.5, field="u", interrupts=0.1)
    _run(path, 1.0, info=run_info("toy", {"D": 1.0, "seed": 11}), trackers=[front])
    with h5py.File(path, "r") as f:  # plain h5py
        assert f["data"].shape == (5, 2, 32)
        np.testing.assert_allclose(f["times"][:], [0, 0.25, 0.5, 0.75, 1.0])
        attrs = {k: json.loads(v) for k, v in f.attrs.items()}
    assert attrs["scene"] == "toy" and attrs["params"]["D"] == 1.0 and attrs["seed"] == 11
    assert attrs["versions"]["py-pde"] == pde.__version__
    assert attrs["model"]["class"].endswith("ToyReactionPDE")
    assert attrs["solver"]["name"] == "euler" and attrs["solver"]["dt"] == 0.01
    assert attrs["status"] == "finished"
    store = pde.FileStorage(path, write_mode="readonly")  # as py-pde fields
    last = store[-1]
    assert [f.label for f in last] == ["u", "s"]
    assert len(store) == 5
    tr = read_trackers(path)["FrontTracker"]
    assert len(tr["times"]) == len(tr["positions"]) == 11


def test_truncate_forgets_an_old_file(tmp_path):
    path = tmp_path / "run.h5"
    _run(path, 1.0, info={"scene": "old", "marker": 1})
    _run(path, 0.5, info={"scene": "new"})
    attrs = read_attributes(path)
    assert attrs["scene"] == "new" and "marker" not in attrs
    assert attrs["solver"]["name"] == "euler"
    assert len(open_trajectory(path)) == 3


@pytest.mark.parametrize("backend,noise", [("numpy", 0.0), ("numpy", 0.2), ("numba", 0.2)])
def test_resume_equals_uninterrupted_run(tmp_path, backend, noise):
    full, _ = _run(tmp_path / "full.h5", 2.0, noise=noise, backend=backend)
    _run(tmp_path / "part.h5", 1.0, noise=noise, backend=backend, info={"t_range": [0, 2.0]})
    resumed, _ = resume(tmp_path / "part.h5")
    # identical steps: equal to round-off (measured 0.0), scalar ODE state s included
    np.testing.assert_allclose(resumed.data, full.data, rtol=0, atol=1e-12)
    a, b = open_trajectory(tmp_path / "full.h5"), open_trajectory(tmp_path / "part.h5")
    np.testing.assert_array_equal(a.times[:], b.times[:])  # restart time not stored twice
    np.testing.assert_allclose(b.data[:], a.data[:], rtol=0, atol=1e-12)
    attrs = read_attributes(tmp_path / "part.h5")
    assert attrs["status"] == "finished" and attrs["resumed"][0]["t"] == 1.0
    if noise:  # the noise really acts: the noiseless run differs
        quiet, _ = _run(tmp_path / "q.h5", 2.0, backend=backend)
        assert np.abs(quiet.data - full.data).max() > 1e-3


def test_resume_with_new_end_time_and_errors(tmp_path):
    path = tmp_path / "r.h5"
    _run(path, 1.0)
    with pytest.raises(ParameterError, match="t_end"):
        resume(path)  # already complete
    full, _ = _run(tmp_path / "f.h5", 1.5)
    res, _ = resume(path, 1.5)
    np.testing.assert_allclose(res.data, full.data, rtol=0, atol=1e-12)
    assert read_attributes(path)["t_range"] == [0.0, 1.5]


def _writer_script(tmp_path):
    script = tmp_path / "writer.py"
    script.write_text(f"""
import sys
sys.path.insert(0, {str(HERE)!r})
from pde.trackers.base import TrackerBase
from infra_models import ToyReactionPDE, make_grid
from pde_granular.runner import simulate, run_info

class Say(TrackerBase):
    def handle(self, field, t):
        print(f"t={{t}}", flush=True)

eq = ToyReactionPDE(noise=0.2, seed=11)
state = eq.initial_state(make_grid())
simulate(eq, state, float(sys.argv[2]), dt=0.01, backend="numpy", storage=sys.argv[1],
         store_interval=0.25, trackers=[Say(interrupts=0.25)],
         info=run_info("kill-test", {{"seed": 11}}))
print("done", flush=True)
""")
    return script


def test_sigkill_leaves_readable_file_and_resume_matches(tmp_path):
    """kill -9 a real run mid-way; the file has every frame so far and resumes exactly."""
    path = tmp_path / "killed.h5"
    t_end = 200.0  # ~10 s at full speed: it is killed long before the end
    proc = subprocess.Popen([sys.executable, str(_writer_script(tmp_path)), str(path), str(t_end)],
                            stdout=subprocess.PIPE, text=True)
    # user trackers run before the storage tracker: after the 6th line (t=1.25) the
    # frames t=0 … 1.0 are on disk
    seen = []
    sigkill_when(proc, lambda: len(seen) >= 6 or seen.append(proc.stdout.readline()))
    assert all(s.startswith("t=") for s in seen), seen
    store = open_trajectory(path)
    n = len(store)
    assert n >= 5
    times = np.asarray(store.times[:n])
    np.testing.assert_allclose(times, 0.25 * np.arange(n))
    assert store[n - 1].data.shape == (2, 32)
    store.close()
    attrs = read_attributes(path)
    assert attrs["status"] == "running" and attrs["seed"] == 11  # killed: never finished
    t_stop = times[-1] + 0.5
    res, _ = resume(path, t_stop)
    full, _ = _run(tmp_path / "full.h5", t_stop, noise=0.2)
    np.testing.assert_allclose(res.data, full.data, rtol=0, atol=1e-12)
    b, a = open_trajectory(path), open_trajectory(tmp_path / "full.h5")
    np.testing.assert_allclose(b.times[:], a.times[:], rtol=0, atol=1e-12)
    np.testing.assert_allclose(b.data[:], a.data[:], rtol=0, atol=1e-12)


class _HoldFile(TrackerBase):
    """At t=0.5, let another process open the trajectory (as `pde-granular show` would)
    and keep it (and its HDF5 file lock) for 1 s while the run goes on."""

    def __init__(self, path):
        super().__init__(interrupts=0.5)
        self.path, self.proc = path, None

    def handle(self, field, t):
        if self.proc is None and t >= 0.5:
            code = ("import h5py, sys, time; f = h5py.File(sys.argv[1], 'r'); "
                    "print('open', flush=True); time.sleep(1.0)")
            self.proc = subprocess.Popen([sys.executable, "-c", code, str(self.path)],
                                         stdout=subprocess.PIPE, text=True)
            assert self.proc.stdout.readline().strip() == "open"


def test_run_waits_for_a_reader_holding_the_file_lock(tmp_path):
    path = tmp_path / "locked.h5"
    hold = _HoldFile(path)
    _run(path, 1.0, trackers=[hold])  # without the retry: BlockingIOError "unable to lock file"
    hold.proc.wait(timeout=10)
    store = open_trajectory(path)
    np.testing.assert_allclose(store.times[:], [0, 0.25, 0.5, 0.75, 1.0])
    assert read_attributes(path)["status"] == "finished"


def test_blowup_keeps_attributes_and_last_good_state(tmp_path):
    path = tmp_path / "nan.h5"
    eq = ToyReactionPDE(D=1.0)
    state = eq.initial_state(make_grid())
    # dt = 0.2 > dx²/2 = 0.03: explicit diffusion is unstable and grows without bound
    with pytest.raises(SimulationBlowUp) as info:
        simulate(eq, state, 50.0, dt=0.2, backend="numpy", storage=path, store_interval=10.0,
                 guard_interval=0.2, info=run_info("toy", {"dt": 0.2}))
    err = info.value
    assert err.last_good_state is not None and err.t_last_good < err.t
    attrs = read_attributes(path)
    assert attrs["status"].startswith("blew_up") and attrs["params"] == {"dt": 0.2}
    store = open_trajectory(path)
    assert float(store.times[-1]) == pytest.approx(err.t_last_good)
    np.testing.assert_array_equal(store[-1].data, err.last_good_state.data)


class _Boom(TrackerBase):
    def handle(self, field, t):
        if t >= 0.5:
            raise RuntimeError("boom")


def test_exception_leaves_attributes_and_frames(tmp_path):
    path = tmp_path / "exc.h5"
    with pytest.raises(RuntimeError, match="boom"):
        _run(path, 2.0, info=run_info("toy", {}), trackers=[_Boom(interrupts=0.5)])
    attrs = read_attributes(path)
    assert attrs["status"].startswith("failed") and "boom" in attrs["status"]
    store = open_trajectory(path)
    assert len(store) >= 2 and [f.label for f in store[-1]] == ["u", "s"]


def test_step_seed_and_safe_storage_dedupes_restart_frame(tmp_path):
    assert step_seed(1, 0.5) == step_seed(1, 0.5 + 1e-13)
    assert len({step_seed(1, 0.01 * k) for k in range(1000)}) == 1000
    assert step_seed(1, 0.5) != step_seed(2, 0.5)
    state = ToyReactionPDE().initial_state(make_grid())
    st = SafeFileStorage(tmp_path / "d.h5")
    st.start_writing(state)
    st.append(state, 0.0)
    st.append(state, 1.0)
    st.append(state, 1.0)  # the restart frame py-pde 0.59 would store twice
    st.end_writing()
    stored = open_trajectory(tmp_path / "d.h5")  # keep the reference while reading
    assert list(stored.times[:]) == [0.0, 1.0]


def test_tracker_series_keeps_scalars_not_fields():
    from pde_granular.runner import tracker_series

    class Fake:
        pass

    tr = Fake()
    tr.times = [0.0, 1.0, 2.0]
    tr.positions = [1.0, 2.0, 4.0]
    tr.extrema = [[0, 1], [1, 2], [2, 3]]  # short vectors per time: kept
    tr.data = [np.zeros((2, 300))] * 3  # whole fields per time: not duplicated in the file
    tr.labels = ["a", "b", "c"]  # not numeric
    out = tracker_series(tr)
    assert set(out) == {"times", "positions", "extrema"}
    np.testing.assert_array_equal(out["positions"], [1.0, 2.0, 4.0])


def test_initial_state_or(tmp_path):
    class Ctx:
        pass

    eq = ToyReactionPDE()
    default = eq.initial_state(make_grid())
    ctx = Ctx()
    assert initial_state_or(ctx, default) is default
    final, _ = _run(tmp_path / "a.h5", 0.5)
    ctx.initial_state_path = tmp_path / "a.h5"
    got = initial_state_or(ctx, default)
    np.testing.assert_array_equal(got.data, final.data)
    ctx.initial_state_path = None
    ctx.initial_state = ToyReactionPDE().initial_state(make_grid(16))
    with pytest.warns(UserWarning, match="does not fit"):
        assert initial_state_or(ctx, default) is default


# -- sweeps on a local Dask cluster ----------------------------------------------------
@pytest.fixture(scope="module")
def dask_client():
    from dask.distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_sweep_on_dask_restarts_without_redoing_points(tmp_path, dask_client):
    from pde_granular.sweep import run_sweep

    out = tmp_path / "sw"
    kw = dict(imports=["infra_models"], client=dask_client, fixed={"t_end": 0.4})
    s1 = run_sweep("infra_toy", ["D=0.5:1.5:3", "fail=false,true"], out, **kw)
    assert s1["points"] == 6 and s1["ran"] == 6 and s1["skipped"] == 0
    assert len(s1["failed"]) == 3 and all("on purpose" in f["error"] for f in s1["failed"])
    rows = json.loads((out / "sweep.json").read_text())["rows"]
    ok = [r for r in rows if r["status"] == "ok"]
    assert [r["D"] for r in ok] == [0.5, 1.0, 1.5]
    # each point is an ordinary stored run: compare with a direct computation
    direct, _ = simulate(ToyReactionPDE(D=1.0, seed=0), ToyReactionPDE().initial_state(make_grid(16)),
                         0.4, dt=0.01, backend="numpy")
    assert ok[1]["mean_u"] == pytest.approx(float(direct[0].average), abs=1e-12)
    header = (out / "sweep.csv").read_text().splitlines()[0].split(",")
    assert {"D", "fail", "status", "mean_u", "s"} <= set(header)
    with h5py.File(out / "sweep.h5", "r") as f:
        assert len(f["points"]) == 6 and "data" in f["points"][ok[0]["id"]]
        np.testing.assert_allclose(f["table"]["D"][:], [0.5, 0.5, 1.0, 1.0, 1.5, 1.5])
    mtimes = {p.name: p.stat().st_mtime_ns for p in (out / "points").glob("*.json")}
    s2 = run_sweep("infra_toy", ["D=0.5:1.5:3", "fail=false,true"], out, **kw)
    assert s2["skipped"] == 3 and s2["ran"] == 3  # only the failed ones are retried
    for r in ok:
        assert (out / "points" / f"{r['id']}.json").stat().st_mtime_ns == mtimes[f"{r['id']}.json"]


def test_continuation_sweep_runs_in_order_from_previous_state(tmp_path, dask_client):
    from pde_granular.sweep import run_sweep

    out = tmp_path / "cont"
    # connect by address (as with --scheduler) to the already running cluster; there and
    # back again (k = 0.2, 0.4, 0.6, 0.4, 0.2), as for a hysteresis loop
    s = run_sweep("infra_toy", ["k=0.2:0.6:3"], out, imports=["infra_models"], back=True,
                  scheduler=dask_client.scheduler.address, fixed={"t_end": 0.3})
    rows = s["rows"]
    assert [r["k"] for r in rows] == pytest.approx([0.2, 0.4, 0.6, 0.4, 0.2])
    assert [r["status"] for r in rows] == ["ok"] * 5
    assert all(r["continued"] for r in rows[1:])
    for prev, row in zip(rows, rows[1:]):
        with h5py.File(out / "points" / f"{prev['id']}.h5", "r") as f:
            last_u0 = f["data"][-1][0, 0]
        assert row["start_u0"] == pytest.approx(last_u0, abs=1e-15)
    # independent check: the chain equals sequential runs by hand
    st = ToyReactionPDE().initial_state(make_grid(16))
    for k, row in zip((0.2, 0.4, 0.6, 0.4, 0.2), rows):
        st, _ = simulate(ToyReactionPDE(k=k), st, 0.3, dt=0.01, backend="numpy")
        assert row["mean_u"] == pytest.approx(float(st[0].average), abs=1e-12)
        assert row["s"] == pytest.approx(float(st[1].data[0]), abs=1e-12)


def test_sweep_bad_grid():
    from pde_granular.sweep import parse_grid, grid_points

    with pytest.raises(ParameterError, match="start:stop:num"):
        parse_grid("D=1:2")
    with pytest.raises(ParameterError, match="number of points must be >= 1"):
        parse_grid("D=1:2:0")
    import infra_models  # noqa: F401

    with pytest.raises(ParameterError, match="unknown parameter 'nope'"):
        grid_points("infra_toy", [parse_grid("nope=1,2")])


def test_resume_order_parameter_model(tmp_path):
    """The lead's OrderParameterPDE (Eq. op-eq1a) resumes to the uninterrupted answer."""
    from pde_granular.order_parameter import OrderParameterPDE

    grid = pde.CartesianGrid([[0.0, 40.0]], 80)
    bc = {"x-": {"derivative": 0.0}, "x+": {"derivative": 0.0}}
    eq = OrderParameterPDE(delta=0.3, bc=bc)
    state = eq.initial_state(grid, "front", position=10.0)
    dt = eq.stable_dt(grid)
    # NumPy backend: three numba compilations would cost ~20 s here (the compiled path is
    # covered by the ToyReactionPDE test); resume reuses the stored backend
    kw = dict(dt=dt, backend="numpy", store_interval=0.5)
    full, _ = simulate(eq, state, 4.0, storage=tmp_path / "full.h5", **kw)
    simulate(eq, state, 2.0, storage=tmp_path / "part.h5", info={"t_range": [0.0, 4.0]}, **kw)
    resumed, _ = resume(tmp_path / "part.h5")
    np.testing.assert_allclose(resumed.data, full.data, rtol=0, atol=1e-12)
    a, b = open_trajectory(tmp_path / "full.h5"), open_trajectory(tmp_path / "part.h5")
    np.testing.assert_allclose(b.times[:], a.times[:], rtol=0, atol=1e-12)
