"""Storage, crash safety, input checks, blow-up guard, resume and sweeps.

The toy model is tests/infra_models.ToyReactionPDE (a 1D field plus a scalar ODE variable
carried as a uniform field, optional seeded noise). Fixed-step Euler on the same step
grid is deterministic, so "resume equals the uninterrupted run" is checked to 1e-12
(measured: exactly 0.0); with the integrator's state checkpointed, so are the adaptive
solvers. Real scenes: Couette flow (BDF, scipy-continuous, StickSlipTracker) resumed from
the command line and from a cut file, OrderParameterPDE, and a sweep of the `front` scene.
"""

from __future__ import annotations

import json
import math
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

from pde_granular.errors import CorruptedFileError, ParameterError, SimulationBlowUp  # noqa: E402
from pde_granular.runner import (  # noqa: E402
    SafeFileStorage,
    initial_state_or,
    open_trajectory,
    read_attributes,
    read_trackers,
    resume,
    run_info,
    simulate,
    step_seed,
)
from pde_granular.trackers import FrontTracker  # noqa: E402

HERE = Path(__file__).parent


def _run(path, t_end, *, noise=0.0, backend="numpy", info=None, **kw):
    eq = ToyReactionPDE(noise=noise, seed=11)
    state = eq.initial_state(make_grid())
    return simulate(
        eq,
        state,
        t_end,
        dt=0.01,
        backend=backend,
        storage=path,
        store_interval=0.25,
        info=info,
        **kw,
    )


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
    _run(path, 1.0, info=run_info("toy", {"t_end": 1.0}))
    before = path.read_bytes()
    _, info = resume(path)  # already complete: nothing to do, nothing written
    assert info["complete"] and info["frames"] == 5 and path.read_bytes() == before
    for bad in (0.5, math.inf, math.nan):  # before the stored end, not finite
        with pytest.raises(ParameterError, match="t_end"):
            resume(path, bad)
    assert path.read_bytes() == before
    full, _ = _run(tmp_path / "f.h5", 1.45)
    res, _ = resume(path, 1.45)  # 1.45 is off the stored frame grid (0.25)
    np.testing.assert_allclose(res.data, full.data, rtol=0, atol=1e-12)
    attrs = read_attributes(path)
    assert attrs["t_range"] == [0.0, 1.45] and attrs["params"]["t_end"] == 1.45
    store = open_trajectory(path)  # keep the reference while reading
    times = store.times[:]
    # the frame grid goes on (1.25) and the last frame is the state at t_end
    np.testing.assert_allclose(times[-3:], [1.0, 1.25, 1.45], rtol=0, atol=1e-9)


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
    proc = subprocess.Popen(
        [sys.executable, str(_writer_script(tmp_path)), str(path), str(t_end)],
        stdout=subprocess.PIPE,
        text=True,
    )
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
            code = (
                "import h5py, sys, time; f = h5py.File(sys.argv[1], 'r'); "
                "print('open', flush=True); time.sleep(1.0)"
            )
            self.proc = subprocess.Popen(
                [sys.executable, "-c", code, str(self.path)], stdout=subprocess.PIPE, text=True
            )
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
        simulate(
            eq,
            state,
            50.0,
            dt=0.2,
            backend="numpy",
            storage=path,
            store_interval=10.0,
            guard_interval=0.2,
            info=run_info("toy", {"dt": 0.2}),
        )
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


def test_tracker_series_is_what_the_tracker_says():
    import pde

    from pde_granular.errors import GranularError
    from pde_granular.storage import tracker_series

    class Says:
        def __init__(self, extra=None):
            self.times = [0.0, 1.0, 2.0]
            self.positions = [1.0, 2.0, 4.0]
            self.hidden = [5.0, 6.0, 7.0]  # not in series(): not stored
            self.extra = extra or {}

        def series(self):
            return {"times": self.times, "positions": self.positions, **self.extra}

    out = tracker_series(Says({"extrema": [[0, 1], [1, 2], [2, 3]]}))
    assert set(out) == {"times", "positions", "extrema"}
    np.testing.assert_array_equal(out["positions"], [1.0, 2.0, 4.0])
    assert out["extrema"].shape == (3, 2)
    for bad in (
        {"field": [np.zeros((2, 300))] * 3},  # whole fields per time
        {"labels": ["a", "b", "c"]},  # not numeric
        {"short": [1.0, 2.0]},  # not as long as times
    ):
        with pytest.raises(GranularError, match=next(iter(bad))):
            tracker_series(Says(bad))

    class Silent:  # no series(): records nothing (no guessing from attributes)
        times = [0.0, 1.0]
        positions = [1.0, 2.0]

    assert tracker_series(Silent()) == {}

    data = pde.trackers.DataTracker(lambda s, t: 1.0, interrupts=1.0)
    data.times, data.data = [0.0, 1.0], [3.0, 4.0]
    np.testing.assert_array_equal(tracker_series(data)["data"], [3.0, 4.0])
    data.data = [np.zeros((2, 300))] * 2  # py-pde's own fields: not stored
    assert set(tracker_series(data)) == {"times"}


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

    cluster = LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
    )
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
    direct, _ = simulate(
        ToyReactionPDE(D=1.0, seed=0),
        ToyReactionPDE().initial_state(make_grid(16)),
        0.4,
        dt=0.01,
        backend="numpy",
    )
    assert ok[1]["mean_u"] == pytest.approx(float(direct[0].average), abs=1e-12)
    header = (out / "sweep.csv").read_text(encoding="utf-8").splitlines()[0].split(",")
    assert {"D", "fail", "status", "mean_u", "s", "note"} <= set(header)
    with h5py.File(out / "sweep.h5", "r") as f:
        assert len(f["points"]) == 6 and "data" in f["points"][ok[0]["id"]]
        np.testing.assert_allclose(f["table"]["D"][:], [0.5, 0.5, 1.0, 1.0, 1.5, 1.5])
        # non-ASCII text of a result (formerly UnicodeEncodeError, sweep.h5.tmp left behind)
        notes = [v.decode() if isinstance(v, bytes) else v for v in f["table"]["note"][:]]
        assert notes[0] == "|u − ū| at δ = 0"
        json.loads(f.attrs["rows"], parse_constant=_no_nan)
    assert not list(out.rglob("*.tmp"))
    # strict JSON everywhere: the NaN result is null, and the reason is listed
    for path in [out / "sweep.json", *(out / "points").glob("*.json")]:
        data = json.loads(path.read_text(encoding="utf-8"), parse_constant=_no_nan)
    assert ok[0]["growth_rate"] is None
    rec = json.loads((out / "points" / f"{ok[0]['id']}.json").read_text(encoding="utf-8"))
    assert rec["result"]["nonfinite"]["growth_rate"] == "nan" and data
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
    s = run_sweep(
        "infra_toy",
        ["k=0.2:0.6:3"],
        out,
        imports=["infra_models"],
        back=True,
        scheduler=dask_client.scheduler.address,
        fixed={"t_end": 0.3},
    )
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


def _no_nan(token):
    raise AssertionError(f"not strict JSON: {token}")


def test_sweep_of_a_real_scene_keys_points_by_resolved_parameters(tmp_path, dask_client):
    """The `front` scene swept with --quick, then the same command without it: the quick
    points (L=100, t_end=40) must not be reused for the full settings (L=120, t_end=60).
    Each point's speed is checked against the closed form V = (1 − 2δ)/√2."""
    from pde_granular.sweep import run_sweep

    out = tmp_path / "fronts"
    kw = dict(client=dask_client, fixed={"refine": False, "dz": 0.5})

    def params(summary):
        return [
            json.loads((out / "points" / f"{r['id']}.json").read_text(encoding="utf-8"))["result"][
                "params"
            ]
            for r in summary["rows"]
        ]

    quick = run_sweep("front", ["delta=0.3"], out, quick=True, **kw)
    assert quick["ran"] == 1 and not quick["failed"]
    assert [(p["L"], p["t_end"]) for p in params(quick)] == [(100.0, 40.0)]
    again = run_sweep("front", ["delta=0.3"], out, quick=True, **kw)
    assert again["ran"] == 0 and again["skipped"] == 1  # the same resolved parameters
    full = run_sweep("front", ["delta=0.3"], out, quick=False, **kw)
    assert full["ran"] == 1 and full["skipped"] == 0  # formerly: reused from --quick
    assert [(p["L"], p["t_end"]) for p in params(full)] == [(120.0, 60.0)]
    for row in full["rows"]:
        assert row["status"] == "ok" and "scene_status" in row  # the scene's own verdict
        theory = (1 - 2 * row["delta"]) / math.sqrt(2)
        assert row["front_speed"] == pytest.approx(theory, abs=0.02)  # dz=0.5: a few 1e-3
    assert len(list((out / "points").glob("*.json"))) == 2
    json.loads((out / "sweep.json").read_text(encoding="utf-8"), parse_constant=_no_nan)


def test_sweep_outputs_leave_no_temporary_file_on_failure(tmp_path, monkeypatch):
    import pde_granular.sweep as sw

    rows = [{"id": "p0000-x", "D": 1.0, "status": "ok", "note": "a − b", "r": math.inf}]
    records = {"p0000-x": {"id": "p0000-x", "status": "ok", "note": "δ"}}
    paths = sw._write_outputs(tmp_path, "toy", ["p0000-x"], records, rows)
    assert (
        json.loads(Path(paths["json"]).read_text(encoding="utf-8"), parse_constant=_no_nan)["rows"][
            0
        ]["r"]
        is None
    )
    real_replace = sw.os.replace

    def failing_replace(src, dst):
        if str(dst).endswith("sweep.h5"):
            raise OSError("disk full")
        return real_replace(src, dst)

    monkeypatch.setattr(sw.os, "replace", failing_replace)
    with pytest.raises(OSError, match="disk full"):
        sw._write_outputs(tmp_path, "toy", ["p0000-x"], records, rows)
    assert not list(tmp_path.glob("*.tmp"))


def test_sweep_bad_grid():
    from pde_granular.sweep import grid_points, parse_grid

    with pytest.raises(ParameterError, match="start:stop:num"):
        parse_grid("D=1:2")
    with pytest.raises(ParameterError, match="number of points must be >= 1"):
        parse_grid("D=1:2:0")
    with pytest.raises(ParameterError, match="finite"):
        parse_grid("D=nan:2:3")
    with pytest.raises(ParameterError, match="finite"):
        parse_grid("D=1,inf")
    import infra_models  # noqa: F401

    with pytest.raises(ParameterError, match="unknown parameter 'nope'"):
        grid_points("infra_toy", [parse_grid("nope=1,2")])


def test_resume_order_parameter_model(tmp_path):
    """OrderParameterPDE (Eq. op-eq1a) resumes to the uninterrupted answer."""
    from pde_granular.pdes.order_parameter import OrderParameterPDE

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


# -- input checks and the blow-up guard ------------------------------------------------
def _front_example():
    """The README's Python example: a δ = 0.3 front on x ∈ [0, 120], dx = 0.25."""
    from pde_granular.pdes.order_parameter import OrderParameterPDE

    grid = pde.CartesianGrid([[0, 120]], 480)
    eq = OrderParameterPDE(delta=0.3, bc={"x-": {"derivative": 0}, "x+": {"derivative": 0}})
    return eq, eq.initial_state(grid, "front", position=30.0)


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(t_end=1, dt=-0.01), "dt=-0.01"),  # formerly: an endless loop
        (dict(t_end=1, dt=math.nan), "dt=nan"),  # formerly: cannot convert float NaN to integer
        (dict(t_end=1, dt=0.0), "dt=0"),
        (dict(t_end=math.inf, dt=0.01), "t_end"),
        (dict(t_end=math.nan, dt=0.01), "t_end"),
        (dict(t_end=1, t_start=2, dt=0.01), "t_end=1 must be larger"),
        (dict(t_end=1, dt=0.01, store_interval=-1, storage="x.h5"), "store_interval"),
        (dict(t_end=1, dt=0.01, guard_interval=math.inf), "guard_interval"),
        # above the explicit limit (≤ dx²/2 = 0.25²/2 = 0.03125; formerly: successful, ρ ~ 1e57)
        (dict(t_end=60, dt=10.0), r"dt=10 .*stability limit 0\.0"),
        (dict(t_end=60, dt=0.0313), r"dt=0\.0313 .*stability limit 0\.0"),
    ],
)
def test_simulate_rejects_bad_times_and_unstable_steps_before_any_work(tmp_path, kw, match):
    eq, state = _front_example()
    if "storage" in kw:
        kw["storage"] = tmp_path / kw["storage"]
    with pytest.raises(ParameterError, match=match):
        simulate(eq, state, backend="numpy", **kw)
    assert not list(tmp_path.iterdir())  # nothing written


def test_each_model_limit_is_checked_through_the_hook():
    """simulate checks a fixed explicit step with ``eq.check_dt(dt, grid, solver=...)``:
    below the model's stable_dt it passes, above it stops before any work; implicit and
    adaptive solvers have no such limit."""
    from pde_granular.pdes.couette import CouettePDE
    from pde_granular.pdes.deep_layer import DeepLayerPDE
    from pde_granular.pdes.shallow_chute import ShallowChutePDE
    from pde_granular.runner import check_model_dt

    eq = CouettePDE(W=2.0)
    grid = pde.CartesianGrid([[-20.0, 0.0]], 40)  # dz = 0.5: limit ≤ dz²/2 = 0.125
    state = eq.initial_state(grid)
    lim = eq.stable_dt(grid)
    assert 0 < lim <= 0.125
    assert check_model_dt(eq, 0.99 * lim, state, "euler") == 0.99 * lim
    with pytest.raises(ParameterError, match=f"dt={1.01 * lim:g}"):
        simulate(eq, state, 1.0, dt=1.01 * lim, backend="numpy")
    check_model_dt(eq, 10.0, state, "implicit")
    check_model_dt(eq, 10.0, state, "scipy")
    for model in (DeepLayerPDE(), ShallowChutePDE(alpha=0.05)):
        st = model.initial_state(model.make_grid())
        lim = model.stable_dt(st.grid)
        assert check_model_dt(model, 0.99 * lim, st) == pytest.approx(0.99 * lim)
        with pytest.raises(ParameterError, match="dt="):
            check_model_dt(model, 1.01 * lim, st)


def test_check_dt_in_grid_spacing_and_field_bounds_still_works():
    """The former deep-layer signature check_dt(dt, dx, z0_max, delta_min) gets dx and
    the bounds of the state (kept until no model uses it)."""
    from pde_granular.runner import check_model_dt

    seen = {}

    class OldStyle(ToyReactionPDE):
        def check_dt(self, dt, dx, u_max, u_min):
            seen.update(dx=dx, u_max=u_max, u_min=u_min)
            if dt > dx * dx / 2:
                raise ParameterError(f"dt={dt:g} too large")
            return dt

    eq = OldStyle()
    state = eq.initial_state(make_grid())
    dx = float(state.grid.discretization[0])
    assert check_model_dt(eq, 0.4 * dx * dx, state) == 0.4 * dx * dx
    assert seen == {
        "dx": dx,
        "u_max": float(state[0].data.max()),
        "u_min": float(state[0].data.min()),
    }
    with pytest.raises(ParameterError, match="too large"):
        check_model_dt(eq, dx * dx, state)


def test_guard_is_on_in_the_api_and_checks_the_final_state():
    """5 unstable Euler steps (dt = 0.2 > dx²/2 = 0.03; growth ×11.8 per step): the
    former guard interval max(span/200, 10·dt) = 2 was longer than the run, and simulate
    returned the unphysical state (|u| ≈ 230 > 50) as successful. The final state is
    checked now."""
    eq = ToyReactionPDE(D=1.0)  # no check_dt: only the guard can notice
    state = eq.initial_state(make_grid())
    state.data[0] += 1e-3 * np.cos(np.pi * np.arange(32))  # seed the unstable mode
    with pytest.raises(SimulationBlowUp, match="u left") as info:
        simulate(eq, state, 1.0, dt=0.2, backend="numpy")
    assert info.value.t_last_good == 0.0 and np.array_equal(
        info.value.last_good_state.data, state.data
    )


def test_guard_keeps_a_last_good_state_at_most_100_steps_old():
    """A long unstable run: the former interval (span/200 = 1250 steps here) kept only
    t = 0 as the last good state; now it is at most GUARD_MAX_STEPS steps before the
    failure."""
    from pde_granular.runner import GUARD_MAX_STEPS

    eq = ToyReactionPDE(D=1.0)
    state = eq.initial_state(make_grid())
    state.data[0] += 1e-12 * np.cos(np.pi * np.arange(32))
    dt = 0.035  # amplification |1 − 4 D dt/dx²| = 1.24 per step: ~150 steps to |u| ~ 1
    with pytest.raises(SimulationBlowUp) as info:
        simulate(eq, state, 10000.0, dt=dt, backend="numpy")
    err = info.value
    assert err.t_last_good > 0 and np.all(np.isfinite(err.last_good_state.data))
    assert err.t - err.t_last_good <= GUARD_MAX_STEPS * dt * (1 + 1e-9)
    assert GUARD_MAX_STEPS == 100


def test_strict_json_helper():
    from pde_granular.runner import dumps_json

    text = dumps_json({"a": math.nan, "b": [1.0, -math.inf], "c": np.float64(2.5)})
    assert json.loads(text, parse_constant=_no_nan) == {
        "a": None,
        "b": [1.0, None],
        "c": 2.5,
        "nonfinite": {"a": "nan", "b[1]": "-inf"},
    }


# -- damaged files ---------------------------------------------------------------------
def test_truncated_file_is_an_error_at_once(tmp_path, monkeypatch):
    """A truncated file's error mentions "sblock": it is not a lock held by another
    process, so it must not be retried (formerly: 30 s of retries per open)."""
    import pde_granular.storage as runner

    path = tmp_path / "t.h5"
    _run(path, 1.0)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])

    def no_retry(_):
        raise AssertionError("retried a truncated file as if it were locked")

    monkeypatch.setattr(runner.time, "sleep", no_retry)
    for func in (open_trajectory, read_attributes, resume):
        with pytest.raises(CorruptedFileError, match="truncated"):
            func(path)
    assert runner._is_lock_error(BlockingIOError(11, "unable to lock file"))
    assert not runner._is_lock_error(OSError("truncated file: eof = 1, sblock->base_addr = 0"))


@pytest.mark.parametrize("compression", [True, False])
def test_damaged_bytes_are_detected_and_nothing_is_appended(tmp_path, compression):
    """Bytes overwritten inside a stored frame: the Fletcher-32 checksum (and gzip) fail
    when read back; resume refuses before appending (formerly it said it resumed, then
    show/plot failed)."""
    path = tmp_path / "d.h5"
    eq = ToyReactionPDE()
    simulate(
        eq,
        eq.initial_state(make_grid()),
        1.0,
        dt=0.01,
        backend="numpy",
        storage=SafeFileStorage(path, compression=compression),
        store_interval=0.25,
        info={"t_range": [0.0, 2.0]},
    )
    with h5py.File(path, "r") as f:
        assert f["data"].fletcher32 and f["times"].fletcher32
        chunk = f["data"].id.get_chunk_info(2)
    raw = bytearray(path.read_bytes())
    raw[chunk.byte_offset + 8 : chunk.byte_offset + 16] = b"\x7f" * 8
    path.write_bytes(bytes(raw))
    with pytest.raises(CorruptedFileError, match="damaged .*frames"):
        resume(path)
    assert path.read_bytes() == bytes(raw)  # nothing appended


# -- resume is the same run, for every solver ------------------------------------------
SOLVERS = {  # measured max |difference| after the cut: 0.0 for every one
    "euler": dict(solver="euler", dt=0.01),
    "runge-kutta-adaptive": dict(solver="runge-kutta", dt=0.01, adaptive=True, tolerance=1e-6),
    "scipy-BDF": dict(solver="scipy", method="BDF", rtol=1e-6, atol=1e-8),
    "continuous-BDF": dict(solver="scipy-continuous", method="BDF", rtol=1e-6, atol=1e-8),
    "continuous-Radau": dict(solver="scipy-continuous", method="Radau", rtol=1e-6, atol=1e-8),
    "runge-kutta-fixed": dict(solver="runge-kutta", dt=0.01),
    "euler-adaptive": dict(solver="euler", dt=0.01, adaptive=True, tolerance=1e-5),
    "implicit": dict(solver="implicit", dt=0.02),
    "continuous-RK45": dict(solver="scipy-continuous", method="RK45", rtol=1e-6, atol=1e-8),
    "continuous-DOP853": dict(solver="scipy-continuous", method="DOP853", rtol=1e-7, atol=1e-9),
}


@pytest.mark.parametrize("name", sorted(SOLVERS))
def test_cut_and_resumed_run_equals_the_uninterrupted_one_for_every_solver(tmp_path, name):
    """resume --check: the file is cut at a stored checkpoint (as a SIGKILL leaves it)
    and resumed; every frame and tracker series must equal the original to ≤ 1e-10.
    Without the checkpointed solver state the adaptive solvers differed by their
    tolerance (BDF: 6e-7 on Couette flow); without the restored interrupt times the
    adaptive py-pde steps (shortened at each interrupt) differed by 3e-14."""
    from pde_granular.runner import check_resume

    eq = ToyReactionPDE(k=0.8)
    front = FrontTracker(0.5, field="u", interrupts=0.07)  # interrupts off the frame grid
    simulate(
        eq,
        eq.initial_state(make_grid(16)),
        1.2,
        backend="numpy",
        trackers=[front],
        storage=tmp_path / "run.h5",
        store_interval=0.1,
        guard_interval=0.05,
        **SOLVERS[name],
    )
    r = check_resume(tmp_path / "run.h5")
    assert r["exact"] and r["tolerance"] == 1e-10
    assert r["resumed_frames"] == r["frames"] >= 13
    assert r["max_abs_diff"] <= 1e-10 and r["max_tracker_diff"] <= 1e-10 and r["ok"], r
    assert 0.3 < r["cut_at"] < 0.9


def test_a_tracker_that_cannot_be_stored_is_named_and_keeps_its_interrupts(tmp_path):
    """A lambda cannot be written as data: resume warns, the tracker's series stop at the
    restart, and its interrupt times are kept (the adaptive steps stay those of the
    uninterrupted run: the frames are still equal)."""
    from pde_granular.runner import check_resume

    eq = ToyReactionPDE()
    front = FrontTracker(0.5, field="u", interrupts=0.07)
    front.label_of = lambda state: "u"  # not restorable
    simulate(
        eq,
        eq.initial_state(make_grid(16)),
        1.2,
        backend="numpy",
        trackers=[front],
        storage=tmp_path / "t.h5",
        store_interval=0.1,
        solver="runge-kutta",
        dt=0.01,
        adaptive=True,
        tolerance=1e-6,
    )
    with pytest.warns(UserWarning, match="FrontTracker .*lambda"):
        r = check_resume(tmp_path / "t.h5")
    assert not r["exact"] and r["max_abs_diff"] == 0.0
    assert r["max_tracker_diff"] == math.inf and not r["ok"]  # its series stopped


def test_lsoda_resume_is_flagged_inexact(tmp_path):
    from pde_granular.runner import check_resume

    eq = ToyReactionPDE()
    simulate(
        eq,
        eq.initial_state(make_grid(16)),
        1.0,
        backend="numpy",
        storage=tmp_path / "l.h5",
        store_interval=0.1,
        solver="scipy-continuous",
        method="LSODA",
        rtol=1e-6,
    )
    with pytest.warns(UserWarning, match="LSODA"):
        r = check_resume(tmp_path / "l.h5")
    assert not r["exact"] and r["tolerance"] > 1e-10 and r["ok"]


def test_couette_scene_resumed_from_the_command_line_is_the_uninterrupted_run(tmp_path, capsys):
    """Real adaptive-solver scene: Couette flow at W = 2 (scipy-continuous BDF,
    StickSlipTracker), run to t = 20 and resumed to t = 40, against one run to t = 40.
    Before: final states 3.8e-7 apart, the tracker series stopped at t = 20, params.t_end
    stayed 20."""
    from pde_granular.cli import main
    from pde_granular.runner import check_resume

    common = [
        "--set",
        "W=2",
        "--set",
        "dz=1",
        "--set",
        "error_run=false",
        "--quiet",
        "--outdir",
        str(tmp_path),
    ]
    part, full = tmp_path / "part.h5", tmp_path / "full.h5"
    assert main(["run", "couette", "--set", "t_end=20", "--out", str(part), *common]) == 0
    assert main(["run", "couette", "--set", "t_end=40", "--out", str(full), *common]) == 0
    capsys.readouterr()
    assert main(["resume", str(part), "--t-end", "40", "--quiet"]) == 0
    assert "up to t=40" in capsys.readouterr().out
    a, b = open_trajectory(full), open_trajectory(part)
    assert float(b.times[len(b) - 1]) == pytest.approx(40.0, abs=1e-9)
    # the run to 40 ends at 40 − 8e-14 (py-pde stops within 1e-12 of t_end), so the
    # final states differ by the rate times that: ~5e-14 measured
    np.testing.assert_allclose(b[len(b) - 1].data, a[len(a) - 1].data, rtol=0, atol=1e-10)
    ta, tb = read_trackers(full)["StickSlipTracker"], read_trackers(part)["StickSlipTracker"]
    assert len(tb["times"]) == len(ta["times"]) == 161  # sampled every 0.25 up to 40
    for key in ("times", "V0", "S"):
        np.testing.assert_allclose(tb[key], ta[key], rtol=0, atol=1e-10)
    attrs = read_attributes(part)
    assert attrs["params"]["t_end"] == 40.0 and attrs["status"] == "finished"
    assert attrs["resumed"][0]["t"] == pytest.approx(20.0)
    # resuming a complete run is not an error: exit 0, nothing to do
    assert main(["resume", str(part)]) == 0
    assert "complete" in capsys.readouterr().out
    # and a run cut mid-way (as kill -9 leaves it) resumes exactly
    r = check_resume(full)
    assert r["exact"] and r["max_abs_diff"] == 0.0 and r["max_tracker_diff"] == 0.0


class _NaNAfterHalf(ToyReactionPDE):
    """The toy model whose rate becomes NaN after t = 0.5 (a solver-side failure)."""

    def evolution_rate(self, state, t=0):
        rate = super().evolution_rate(state, t)
        if t > 0.5:
            rate.data[0, 3] = math.nan
        return rate


@pytest.mark.parametrize(
    "kw",
    [
        dict(solver="scipy-continuous", method="BDF"),
        dict(solver="runge-kutta", dt=0.01, adaptive=True),
    ],
)
def test_a_solver_failing_on_nan_is_a_blow_up_with_the_last_good_state(kw):
    eq = _NaNAfterHalf()
    with pytest.raises(SimulationBlowUp, match="NaN") as info:
        simulate(eq, eq.initial_state(make_grid(16)), 2.0, backend="numpy", **kw)
    assert 0.4 < info.value.t_last_good <= 0.5 + 1e-9
    assert np.all(np.isfinite(info.value.last_good_state.data))


def test_checkpoint_blob_round_trips_non_finite_tracker_state():
    """A tracker's checkpointed state may hold -inf or NaN (e.g. 'no crossing yet'): it is
    stored as strict JSON and read back exactly (formerly: the run failed with 'Out of
    range float values are not JSON compliant')."""
    import math

    from pde_granular.storage import _checkpoint_blob, _read_blob

    meta = {"last": -math.inf, "x": [1.0, math.nan, math.inf], "k": {"t": 2.0}}
    back, arrays = _read_blob(_checkpoint_blob(meta, {"a": np.arange(3.0)}))
    assert back["last"] == -math.inf and back["x"][0] == 1.0 and math.isnan(back["x"][1])
    assert back["x"][2] == math.inf and back["k"] == {"t": 2.0}
    np.testing.assert_array_equal(arrays["a"], np.arange(3.0))


# -- comparing two reproduction summaries ----------------------------------------------
def _compare_summaries(*args):
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).parents[1] / "scripts" / "studies" / "compare_summaries.py"
    return subprocess.run(
        [sys.executable, str(script), *map(str, args)], capture_output=True, text=True
    )


def test_compare_summaries_finds_every_difference_beyond_round_off(tmp_path):
    import json

    a = {
        "quick": True,
        "total_wall_time_s": 10.0,
        "results": {
            "front": {
                "speed": 0.5,
                "speed_by_dx": [0.49, 0.495, 0.4975],
                "kind": "uphill",
                "error_estimate_of": "speed at dx=0.25 (order 1.98)",
                "wall_time_s": 3.0,
                "trajectory": "front/trajectory.h5",
                "versions": {"numpy": "2.0"},
                "created": "2026-01-01T00:00:00",
                "missing": None,
            },
            "couette": {"S": 1.0, "only_here": 3},
        },
    }
    b = json.loads(json.dumps(a))
    b["total_wall_time_s"] = 99.0  # not results: ignored
    b["results"]["front"].update(
        wall_time_s=7.0, trajectory="x/y.h5", versions={"numpy": "2.1"}, created="later"
    )
    b["results"]["front"]["speed"] = 0.5 * (1 + 1e-12)  # round-off: ignored
    b["results"]["front"]["error_estimate_of"] = "speed at dx=0.25 (order 1.9800000000001)"
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    same = _compare_summaries(pa, pb)
    assert same.returncode == 0, same.stdout + same.stderr
    assert "no difference" in same.stdout

    b["results"]["front"]["speed_by_dx"][2] = 0.4976  # a number
    b["results"]["front"]["kind"] = "downhill"  # a string
    b["results"]["front"]["missing"] = 1.0  # null against a number
    b["results"]["front"]["error_estimate_of"] = "speed at dx=0.25 (order 1.5)"
    del b["results"]["couette"]["only_here"]  # a key in one file only
    b["results"]["couette"]["new"] = [1, 2]
    pb.write_text(json.dumps(b))
    diff = _compare_summaries(pb, pa)
    assert diff.returncode == 1
    lines = diff.stdout.strip().splitlines()
    assert lines[-1].startswith("6 difference(s)")
    text = "\n".join(lines)
    for path in (
        "results.front.speed_by_dx[2]: 0.4976 vs 0.4975",
        "results.front.kind",
        "results.front.missing",
        "results.front.error_estimate_of",
        "results.couette.only_here: only in B",
        "results.couette.new: only in A",
    ):
        assert path in text, text
    loose = _compare_summaries(pb, pa, "--rtol", "0.5")  # numbers within 50 %: strings remain
    assert loose.returncode == 1 and "speed_by_dx" not in loose.stdout
    bad = _compare_summaries(pa, tmp_path / "nope.json")
    assert bad.returncode == 2


def test_packages_listed_for_the_install_are_the_tree():
    """pyproject lists the packages (setuptools cannot find a renamed folder): every
    package of the tree must be in the list, and the trackers are mapped from trackers/."""
    from pathlib import Path

    tomllib = pytest.importorskip("tomllib")  # Python ≥ 3.11
    root = Path(__file__).resolve().parents[1]
    config = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert config["package-dir"] == {"pde_granular.trackers": "trackers"}
    tree = {
        ".".join(p.parent.relative_to(root).parts)
        for p in (root / "pde_granular").rglob("__init__.py")
        if "trackers" not in p.relative_to(root).parts
    }
    tree.add("pde_granular.trackers")
    assert (root / "trackers" / "__init__.py").is_file()
    assert set(config["packages"]) == tree


def test_checkpoint_references_of_moved_modules_resolve(monkeypatch):
    """Stored files name trackers by the module they were imported from; where that name
    is gone (an install has no top-level ``trackers``), the new name is used."""
    from pde_granular import checkpoint
    from pde_granular.trackers.front import FrontTracker

    monkeypatch.setattr(checkpoint, "_MOVED", {"gone_package.": "pde_granular.trackers."})
    assert checkpoint.import_ref("gone_package.front:FrontTracker") is FrontTracker
    assert checkpoint.ref_of(FrontTracker) == "pde_granular.trackers.front:FrontTracker"
    with pytest.raises(ModuleNotFoundError):
        checkpoint.import_ref("other_gone.front:FrontTracker")
