"""The command line: show, plot, resume, sweep, run --live/--movie, progress, input checks
and exit codes (0 done, 1 something failed, 2 bad input, 3 blow-up, 4 damaged file)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pde
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import infra_models  # noqa: E402,F401  (registers the scene infra_toy)
from infra_models import ToyReactionPDE, make_grid, sigkill_when  # noqa: E402

from pde_granular.cli import main  # noqa: E402
from pde_granular.runner import open_trajectory, run_info, simulate  # noqa: E402
from pde_granular.trackers import FrontTracker  # noqa: E402


def _stored_run(path, t_end=1.0, trackers=()):
    eq = ToyReactionPDE(seed=5)
    state = eq.initial_state(make_grid())
    return simulate(
        eq,
        state,
        t_end,
        dt=0.01,
        backend="numpy",
        storage=path,
        store_interval=0.1,
        trackers=list(trackers),
        info=run_info("toy", {"D": 1.0}, seed=5),
    )


def test_run_show_resume_plot(tmp_path, capsys):
    out = tmp_path / "toy.h5"
    assert (
        main(
            [
                "run",
                "infra_toy",
                "--set",
                "t_end=0.5",
                "--out",
                str(out),
                "--json",
                "--outdir",
                str(tmp_path),
            ]
        )
        == 0
    )
    res = json.loads(capsys.readouterr().out)
    assert res["scene"] == "infra_toy" and res["params"]["t_end"] == 0.5
    assert main(["show", str(out)]) == 0
    text = capsys.readouterr().out
    assert "5 frames" in text and "status finished" in text and "scene: infra_toy" in text
    assert "field s" in text and "scalar variable" in text and "ToyReactionPDE" in text
    assert main(["resume", str(out), "--t-end", "1.0", "--quiet"]) == 0
    assert "up to t=1" in capsys.readouterr().out
    # the resumed file equals a direct run to t=1 (same steps)
    direct, _ = simulate(
        ToyReactionPDE(),
        ToyReactionPDE().initial_state(make_grid(16)),
        1.0,
        dt=0.01,
        backend="numpy",
    )
    store = open_trajectory(out)
    np.testing.assert_allclose(store[-1].data, direct.data, rtol=0, atol=1e-12)
    assert main(["show", str(out), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["frames"] == 5 + 4 and d["resumed"][0]["t"] == 0.5 and d["seed"] == 0
    assert main(["plot", str(out), "--out", str(tmp_path / "pics")]) == 0
    files = [Path(p) for p in capsys.readouterr().out.split()]
    assert {p.name for p in files} == {"toy_kymograph.png", "toy_scalars.png"}
    assert all(p.stat().st_size > 5000 for p in files)


def test_resume_check(tmp_path, capsys):
    path = tmp_path / "c.h5"
    _stored_run(path)
    before = path.read_bytes()
    assert main(["resume", str(path), "--check", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["frames"] == r["resumed_frames"] == 11 and r["max_abs_diff"] == 0.0
    assert path.read_bytes() == before  # the original is untouched
    # a model that breaks the contract (one random stream, restarted on resume) is caught
    eq = ToyReactionPDE(noise=0.2, stream=True)
    simulate(
        eq,
        eq.initial_state(make_grid()),
        1.0,
        dt=0.01,
        backend="numpy",
        storage=tmp_path / "bad.h5",
        store_interval=0.1,
    )
    assert main(["resume", str(tmp_path / "bad.h5"), "--check"]) == 1
    assert "NOT RESUMABLE" in capsys.readouterr().out


def test_plot_tracker_series_and_2d_snapshots(tmp_path):
    from pde_granular.plotting import plot_trajectory

    path = tmp_path / "front.h5"
    _stored_run(path, trackers=[FrontTracker(0.5, field="u", interrupts=0.1)])
    names = {p.name for p in plot_trajectory(path)}
    assert names == {"front_kymograph.png", "front_scalars.png", "front_trackers.png"}
    # a 2D run (NumPy path of the same model) gives snapshots
    grid = pde.CartesianGrid([(0, 4), (0, 4)], [8, 8])
    u = pde.ScalarField.from_expression(grid, "0.5 + 0.3*cos(x)*cos(y)", label="u")
    s = pde.ScalarField(grid, 0.3, label="s")
    simulate(
        ToyReactionPDE(),
        pde.FieldCollection([u, s]),
        0.2,
        dt=0.01,
        backend="numpy",
        storage=tmp_path / "two.h5",
        store_interval=0.05,
    )
    names = {p.name for p in plot_trajectory(tmp_path / "two.h5")}
    assert names == {"two_snapshots.png", "two_scalars.png"}


def test_show_errors(tmp_path, capsys):
    assert main(["show", str(tmp_path / "missing.h5")]) == 2
    assert "no such trajectory file" in capsys.readouterr().err
    bad = tmp_path / "bad.h5"
    with h5py.File(bad, "w") as f:
        f["x"] = 1
    assert main(["show", str(bad)]) == 2
    assert "not a readable" in capsys.readouterr().err
    plain = tmp_path / "plain.h5"  # a py-pde file without our attributes cannot be resumed
    storage = pde.FileStorage(plain)
    pde.DiffusionPDE().solve(
        pde.ScalarField(make_grid(), 1.0),
        0.1,
        dt=0.01,
        tracker=storage.tracker(0.05),
        backend="numpy",
    )
    assert main(["resume", str(plain)]) == 2
    assert "no model spec" in capsys.readouterr().err
    # a model whose module is not importable: a clear error, not a traceback
    gone = tmp_path / "gone.h5"
    _stored_run(gone, t_end=0.2)
    with h5py.File(gone, "a") as f:
        f.attrs["model"] = json.dumps({"class": "no_such_module.Model", "kwargs": {}})
    assert main(["resume", str(gone), "--t-end", "1"]) == 2
    assert "cannot be rebuilt" in capsys.readouterr().err


def test_progress_bar_and_quiet(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PDE_GRANULAR_PROGRESS_DELAY", "0")
    eq = ToyReactionPDE()
    state = eq.initial_state(make_grid())
    simulate(eq, state, 0.5, dt=0.01, backend="numpy", quiet=False)
    assert "t=0.5/0.5" in capsys.readouterr().err
    simulate(eq, state, 0.5, dt=0.01, backend="numpy", quiet=True)
    assert capsys.readouterr().err == ""
    assert (
        main(["run", "infra_toy", "--set", "t_end=0.3", "--json", "--outdir", str(tmp_path)]) == 0
    )
    captured = capsys.readouterr()
    json.loads(captured.out)  # --json: one JSON object, no progress output
    assert "t=" not in captured.err


def test_live_frames_headless_and_movie_message(tmp_path, capsys):
    assert (
        main(
            [
                "run",
                "infra_toy",
                "--set",
                "t_end=0.1",
                "--live",
                "--quiet",
                "--outdir",
                str(tmp_path),
            ]
        )
        == 0
    )
    frames = sorted((tmp_path / "live").glob("frame_*.png"))
    assert len(frames) == 11  # every 1 % of the run, but at most once per step (dt = 0.01)
    movie = tmp_path / "m.mp4"
    assert (
        main(
            [
                "run",
                "infra_toy",
                "--set",
                "t_end=0.05",
                "--movie",
                str(movie),
                "--quiet",
                "--outdir",
                str(tmp_path),
            ]
        )
        == 0
    )
    err = capsys.readouterr().err
    from pde_granular.trackers.live_plot import ffmpeg_executable

    if ffmpeg_executable():
        assert movie.stat().st_size > 0
    else:  # no ffmpeg on this machine: a clear message, frames kept
        assert "ffmpeg program is not installed" in err and "m_frames" in err
        assert list((tmp_path / "m_frames").glob("frame_*.png"))


def test_sweep_command_local_cluster(tmp_path, capsys):
    out = tmp_path / "sw"
    args = [
        "sweep",
        "infra_toy",
        "--grid",
        "D=0.5,1.0",
        "--set",
        "t_end=0.2",
        "--workers",
        "1",
        "--import",
        "infra_models",
        "--out",
        str(out),
        "--json",
    ]
    assert main(args) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["points"] == 2 and s["ran"] == 2 and not s["failed"]
    assert main(args) == 0  # restart: nothing left to do, no cluster started
    s = json.loads(capsys.readouterr().out)
    assert s["ran"] == 0 and s["skipped"] == 2
    assert main(["show", str(out / "sweep.h5")]) == 0
    text = capsys.readouterr().out
    assert "sweep of scene infra_toy, 2 points (2 ok)" in text and "mean_u" in text
    assert main(["plot", str(out / "sweep.h5"), "--out", str(tmp_path)]) == 0
    png = Path(capsys.readouterr().out.strip())
    assert png.name == "sweep_sweep.png" and png.stat().st_size > 5000
    assert (
        main(
            [
                "sweep",
                "infra_toy",
                "--grid",
                "bogus=1,2",
                "--import",
                "infra_models",
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "unknown parameter 'bogus'" in capsys.readouterr().err


def test_entry_point_installed():
    exe = shutil.which("pde-granular")
    if exe is None:
        pytest.skip("pde-granular entry point not on PATH")
    out = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0
    for cmd in ("resume", "show", "plot", "sweep", "reproduce"):
        assert cmd in out.stdout


def test_reproduce_report(tmp_path, capsys):
    import re

    from pde_granular.report import _notes_path, load_notes, notes_for_scene
    from pde_granular.scenes import get_scene

    out = tmp_path / "rep"
    # an unknown scene is rejected before any work (formerly: the others ran first)
    rc = main(
        [
            "reproduce",
            "--quick",
            "--quiet",
            "--outdir",
            str(out),
            "--only",
            "infra_toy",
            "no-such-scene",
        ]
    )
    assert rc == 2 and not out.exists()
    assert "unknown scene(s) 'no-such-scene'" in capsys.readouterr().err
    rc = main(["reproduce", "--quick", "--quiet", "--outdir", str(out), "--only", "infra_toy"])
    assert rc == 0
    index = (out / "index.md").read_text()
    assert "| [infra_toy](#infra_toy) | (test) | nothing (test) |" in index
    assert "**Paper, (test):** no caption" in index
    assert "![infra_toy](infra_toy/trajectory_kymograph.png)" in index  # figure from the trajectory
    assert (out / "infra_toy" / "trajectory_kymograph.png").stat().st_size > 5000
    assert "| mean_u |" in index and "wall time" in index
    summary = json.loads(
        (out / "summary.json").read_text(),
        parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"),
    )
    assert summary["results"]["infra_toy"]["params"]["t_end"] == 0.5  # the quick setting
    # the numbered corrections of docs/paper-notes.md, counted independently of the parser
    text = _notes_path().read_text()
    numbers = [int(m) for m in re.findall(r"^(\d+)\.\s", text, flags=re.M)]
    notes = load_notes()
    assert sorted(notes) == numbers == list(range(1, len(numbers) + 1)) and len(notes) >= 11
    assert "Rotating drum" in notes[2]
    assert notes_for_scene(get_scene("drum")) == [2]


@pytest.mark.slow
def test_front_scene_killed_then_resumed_from_the_command_line(tmp_path):
    """End to end with the `front` scene (OrderParameterPDE, numba): kill -9 the
    `pde-granular run` process mid-run, resume the file, compare with an uninterrupted run."""
    common = [
        "--set",
        "refine=false",
        "--set",
        "L=100",
        "--set",
        "t_end=40",
        "--set",
        "dz=0.02",
        "--quiet",
        "--outdir",
        str(tmp_path),
    ]
    path = tmp_path / "front.h5"
    proc = subprocess.Popen(
        [sys.executable, "-m", "pde_granular.cli", "run", "front", "--out", str(path), *common]
    )

    def ten_frames():
        try:
            with h5py.File(path, "r") as f:
                return len(f["times"]) >= 10
        except (OSError, KeyError):
            return False  # not created yet, or locked while a frame is written

    sigkill_when(proc, ten_frames)
    store = open_trajectory(path)
    n_killed = len(store)
    assert 10 <= n_killed < 101
    store.close()
    assert main(["resume", str(path), "--quiet"]) == 0
    assert main(["run", "front", "--out", str(tmp_path / "full.h5"), *common]) == 0
    a, b = open_trajectory(tmp_path / "full.h5"), open_trajectory(path)
    assert len(a) == len(b) == 101
    np.testing.assert_allclose(b.times[:], a.times[:], rtol=0, atol=1e-9)
    np.testing.assert_allclose(b.data[:], a.data[:], rtol=0, atol=1e-12)


def test_movie_calls_ffmpeg_with_the_frames(tmp_path, monkeypatch):
    """frames_to_movie hands the PNG frames to an ffmpeg on PATH (a stand-in script here,
    since ffmpeg is not installed: it records its arguments and writes the output file)."""
    from pde_granular.trackers.live_plot import frames_to_movie

    fake = tmp_path / "bin" / "ffmpeg"
    fake.parent.mkdir()
    fake.write_text(
        '#!/bin/sh\necho "$@" > "$(dirname "$0")/args"\nfor a; do last="$a"; done\n'
        'echo movie > "$last"\n'
    )
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}:" + __import__("os").environ["PATH"])
    (tmp_path / "frames").mkdir()
    movie = frames_to_movie(tmp_path / "frames", tmp_path / "out.mp4", fps=5)
    assert movie == tmp_path / "out.mp4" and movie.read_text() == "movie\n"
    args = (fake.parent / "args").read_text()
    assert "-framerate 5" in args and "frame_%05d.png" in args and "yuv420p" in args


def test_run_options_fill_attributes_of_scenes_that_pass_no_info(tmp_path):
    from pde_granular.runner import read_attributes, run_options

    eq = ToyReactionPDE()
    with run_options(info=run_info("some-scene", {"a": 1}, seed=4)):
        simulate(
            eq,
            eq.initial_state(make_grid()),
            0.1,
            dt=0.01,
            backend="numpy",
            storage=tmp_path / "x.h5",
        )
    attrs = read_attributes(tmp_path / "x.h5")
    assert attrs["scene"] == "some-scene" and attrs["params"] == {"a": 1} and attrs["seed"] == 4


def _strict(text):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"not strict JSON: {c}"))


def test_numeric_options_are_checked_before_any_work(tmp_path, capsys):
    path = tmp_path / "r.h5"
    _stored_run(path, t_end=0.5)
    before = path.read_bytes()
    # --t-end inf: formerly a TypeError traceback; nan: "must be larger than the last time"
    for value in ("inf", "nan", "-inf"):
        assert main(["resume", str(path), f"--t-end={value}"]) == 2
        assert "--t-end must be finite" in capsys.readouterr().err
    assert main(["resume", str(path), "--t-end", "0.2"]) == 2  # before the stored end
    assert "before the last stored time" in capsys.readouterr().err
    assert path.read_bytes() == before
    out = tmp_path / "sw"
    for args, message in (
        (["--workers", "0"], "--workers=0 must be >= 1"),
        (["--grid", "D=nan:1:3"], "finite"),
    ):
        grid = [] if "--grid" in args else ["--grid", "D=0.5,1.0"]
        assert (
            main(
                ["sweep", "infra_toy", *grid, *args, "--import", "infra_models", "--out", str(out)]
            )
            == 2
        )
        assert message in capsys.readouterr().err
    assert not out.exists()


def test_resume_of_a_complete_run_exits_0(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("PDE_GRANULAR_PROGRESS_DELAY", "0")
    path = tmp_path / "c.h5"
    _stored_run(path, t_end=0.5)
    assert main(["resume", str(path)]) == 0
    assert "the run is complete (6 frames up to t=0.5); nothing to do" in capsys.readouterr().out
    assert main(["resume", str(path), "--json"]) == 0
    assert _strict(capsys.readouterr().out)["complete"] is True
    # continued: the progress bar runs to the new end (0.5 → 0.75: 0.25 of 0.25)
    assert main(["resume", str(path), "--t-end", "0.75"]) == 0
    captured = capsys.readouterr()
    assert "up to t=0.75" in captured.out and "t=0.25/0.25" in captured.err


def test_exit_codes_blow_up_and_damaged_file(tmp_path, capsys):
    from pde_granular.cli import EXIT_BAD_INPUT, EXIT_BLOW_UP, EXIT_DAMAGED_FILE, exit_code
    from pde_granular.errors import CorruptedFileError, ParameterError, SimulationBlowUp

    assert (EXIT_BAD_INPUT, EXIT_BLOW_UP, EXIT_DAMAGED_FILE) == (2, 3, 4)
    assert exit_code(ParameterError("x")) == 2 and exit_code(CorruptedFileError("x")) == 4
    assert exit_code(SimulationBlowUp("x", t=1.0)) == 3
    # dt = 0.2 > dx²/2 = 0.125 (n=16, L=8; growth ×2.2 per step from round-off): the toy
    # model has no check_dt, the guard stops it
    out = tmp_path / "b.h5"
    assert (
        main(
            [
                "run",
                "infra_toy",
                "--set",
                "dt=0.2",
                "--set",
                "t_end=20",
                "--out",
                str(out),
                "--quiet",
                "--outdir",
                str(tmp_path),
            ]
        )
        == 3
    )
    assert "the run was stopped and the last good state" in capsys.readouterr().err
    assert main(["show", str(out)]) == 0
    assert "status blew_up" in capsys.readouterr().out
    # damaged bytes inside a frame: show, plot and resume all refuse with 4
    good = tmp_path / "g.h5"
    _stored_run(good)
    with h5py.File(good, "r") as f:
        chunk = f["data"].id.get_chunk_info(3)
    raw = bytearray(good.read_bytes())
    raw[chunk.byte_offset : chunk.byte_offset + 8] = b"\x00\xff" * 4
    good.write_bytes(bytes(raw))
    for args in (
        ["show", str(good)],
        ["plot", str(good), "--out", str(tmp_path)],
        ["resume", str(good), "--t-end", "2"],
    ):
        assert main(args) == 4, args
        assert "damaged" in capsys.readouterr().err
    assert good.read_bytes() == bytes(raw)


def test_run_json_is_strict(tmp_path, capsys):
    assert (
        main(
            [
                "run",
                "infra_toy",
                "--set",
                "t_end=0.1",
                "--json",
                "--quiet",
                "--outdir",
                str(tmp_path),
            ]
        )
        == 0
    )
    res = _strict(capsys.readouterr().out)
    assert res["growth_rate"] is None and res["nonfinite"]["growth_rate"] == "nan"
    assert res["note"] == "|u − ū| at δ = 0"


def test_list_scene_prints_every_parameter_with_its_range():
    """`pde-granular list SCENE`: every parameter with default, type and allowed range."""
    import contextlib
    import io

    from pde_granular.cli import main
    from pde_granular.scenes import load_all

    sc = load_all()["stationary-flow"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["list", "stationary-flow"]) == 0
    text = buf.getvalue()
    for key in sc.defaults:
        assert f"  {key} " in text
    assert sc.limits["dz"].describe() in text
    lines = text.splitlines()
    dt_line = next(i for i, line in enumerate(lines) if line.startswith("  dt "))
    assert "fixed time step" in lines[dt_line + 1]  # one line of meaning below it
    assert main(["list", "no-such-scene"]) == 2


def test_parameter_meanings_come_from_the_scene_first():
    import types

    from pde_granular.cli import parameter_meanings

    def func(p, ctx):
        """A scene.

        Parameters:
            h: depth of the layer in grains
            dt (float): the scene's own step
        """

    sc = types.SimpleNamespace(
        func=func, defaults={"h": 1.0, "dt": 0.1, "L": 2.0, "odd": 0}, parameter_help={}
    )
    m = parameter_meanings(sc)
    assert m["h"] == "depth of the layer in grains"
    assert m["dt"] == "the scene's own step"  # the scene's text before the shared one
    assert m["L"].startswith("length")  # shared run parameter
    assert m["odd"] is None  # nothing written: nothing invented
    sc.parameter_help = {"odd": "an odd one"}
    assert parameter_meanings(sc)["odd"] == "an odd one"


def test_every_parameter_of_every_scene_has_a_meaning():
    """`pde-granular list SCENE` prints one line of meaning under every parameter of every
    registered scene (decorator help, the per-scene table, the docstring or the shared
    glossary); the per-scene table names only registered scenes."""
    from pde_granular.scenes import load_all
    from pde_granular.scenes.parameter_help import SCENE_PARAMETER_HELP
    from pde_granular.scenes.registry import parameter_meanings

    scenes = load_all()
    missing = [
        f"{name}.{key}"
        for name, sc in sorted(scenes.items())
        for key, meaning in parameter_meanings(sc).items()
        if not (meaning and meaning.strip())
    ]
    assert not missing, f"parameters without a meaning: {missing}"
    assert set(SCENE_PARAMETER_HELP) <= set(scenes), set(SCENE_PARAMETER_HELP) - set(scenes)


def test_list_prints_a_meaning_under_every_parameter(capsys):
    from pde_granular.scenes import load_all

    sc = load_all()["couette"]
    assert main(["list", "couette"]) == 0
    lines = capsys.readouterr().out.splitlines()
    for key in sc.defaults:
        i = next(i for i, line in enumerate(lines) if line.startswith(f"  {key} "))
        below = lines[i + 1]
        assert below.startswith("  " + " " * len(key)) and below.strip(), (key, below)


def test_decorator_parameter_help_comes_first():
    from pde_granular.scenes.registry import SCENES, parameter_meanings, scene

    @scene(
        "parameter-help-probe",
        "probe",
        defaults=dict(dt=0.1, t_end=1.0),
        parameter_help={"dt": "the probe's own step"},
    )
    def probe(p, ctx):
        return {"error_estimate": 0.0}

    try:
        m = parameter_meanings(SCENES["parameter-help-probe"])
        assert m["dt"] == "the probe's own step" and m["t_end"].startswith("end time")
        with pytest.raises(RuntimeError, match="unknown parameter 'nope'"):
            scene(
                "parameter-help-bad", "x", defaults=dict(t_end=1.0), parameter_help={"nope": "?"}
            )(probe)
    finally:
        SCENES.pop("parameter-help-probe", None)


def test_scene_index_names_the_module_that_registers_each_scene():
    """``get_scene`` imports only the module of SCENE_INDEX; every registered scene is
    listed there with the module whose function it runs."""
    from pde_granular.scenes import SCENE_INDEX, load_all

    registered = {
        name: sc.func.__module__.rsplit(".", 1)[-1]
        for name, sc in load_all().items()
        if sc.func.__module__.startswith("pde_granular.scenes.")  # not the tests' own scenes
    }
    assert SCENE_INDEX == {n: m for n, m in registered.items() if n in SCENE_INDEX}
    assert set(registered) <= set(SCENE_INDEX), set(registered) - set(SCENE_INDEX)
