"""The ``pde-granular`` command.

    pde-granular list [SCENE]                               the scenes; a scene's parameters
    pde-granular run SCENE [--set key=value ...] [--quick] [--json] [--out FILE.h5]
                       [--outdir DIR] [--quiet] [--live] [--movie FILE.mp4]
    pde-granular reproduce [--quick] [--outdir DIR] [--only SCENE ...]
    pde-granular resume FILE.h5 [--t-end T] [--quiet]       continue a stored run
    pde-granular resume FILE.h5 --check                     is this run resumable exactly?
    pde-granular show FILE.h5 [--json]                      what a trajectory (or sweep.h5) holds
    pde-granular plot FILE.h5 [--out PNG|DIR]               kymograph / snapshots / series;
                                                            for sweep.h5: results vs parameter;
                                                            for a *_branch.h5: the branch
    pde-granular export FILE.h5|SWEEP_DIR [--netcdf P] [--csv P]
    pde-granular coverage [--only SCENE ...] [--slow] [--outdir DIR]
    pde-granular sweep SCENE --grid key=start:stop:num ... [--set k=v] [--continuation|--back]
                       [--scheduler ADDRESS] [--workers N] [--out DIR] [--quick]
                       [--import MODULE] [--figures] [--json] [--quiet]

`run` writes the scene's figures to ./out/ (``--outdir DIR`` elsewhere) and stores no
trajectory unless ``--out FILE.h5`` is given. `run --live` updates a figure during the run
(PNG frames in OUTDIR/live/ when there is no display); `run --movie FILE.mp4` also
assembles them with ffmpeg (if installed).

Numeric options are checked before any work (``--t-end`` finite, ``--workers`` ≥ 1, grid
values finite). Every JSON output (`--json`, sweep tables, summary files) is strict
JSON: a non-finite number is `null`, and its path and value are listed under "nonfinite".

Exit codes:
    0  done (also: `resume` of a run that is already complete)
    1  done, but something failed: a sweep point or a reproduced scene failed,
       `resume --check` found the run not resumable exactly, `plot` drew nothing,
       a coverage check failed
    2  bad input: an unknown scene or parameter, a value outside its range, a bad
       option (also argparse usage errors), a file that is not a trajectory
    3  the simulation blew up: NaN/inf or an unphysical state (the last good state
       is kept in the stored file), or the solver's step size collapsed
    4  a damaged file: truncated, checksum or decompression failure, attributes that
       are not JSON; nothing was appended to it
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import (
    CorruptedFileError,
    GranularError,
    ParameterError,
    SimulationBlowUp,
    check_finite,
)

# the scenes, the models and py-pde are imported by the commands that need them, so that
# `pde-granular --help`, `show` and `resume --check` start without compiling anything

__all__ = [
    "main",
    "build_parser",
    "exit_code",
    "EXIT_OK",
    "EXIT_FAILURES",
    "EXIT_BAD_INPUT",
    "EXIT_BLOW_UP",
    "EXIT_DAMAGED_FILE",
    "describe",
]

EXIT_OK, EXIT_FAILURES, EXIT_BAD_INPUT, EXIT_BLOW_UP, EXIT_DAMAGED_FILE = 0, 1, 2, 3, 4


def exit_code(err: BaseException) -> int:
    """The documented exit code of an error (see the module docstring)."""
    if isinstance(err, SimulationBlowUp):
        return EXIT_BLOW_UP
    if isinstance(err, CorruptedFileError):
        return EXIT_DAMAGED_FILE
    return EXIT_BAD_INPUT  # ParameterError and the other input errors


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="pde-granular",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = ap.add_subparsers(dest="command", required=True)

    lst = sub.add_parser("list", help="list the scenes; with SCENE: its parameters")
    lst.add_argument(
        "scene", nargs="?", help="print this scene's parameters (default, type, range)"
    )

    run = sub.add_parser("run", help="run one scene")
    run.add_argument("scene")
    _add_set_option(run, "override a scene parameter (repeatable)")
    run.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    run.add_argument("--out", type=Path, help="store the trajectory in this HDF5 file")
    run.add_argument("--outdir", type=Path, default=Path("out"), help="folder for figures")
    run.add_argument("--quick", action="store_true", help="use the scene's quick settings")
    run.add_argument("--quiet", action="store_true", help="no progress output")
    run.add_argument("--live", action="store_true", help="live plot (PNG frames when headless)")
    run.add_argument("--movie", type=Path, help="write an mp4 of the live frames (needs ffmpeg)")

    rep = sub.add_parser("reproduce", help="run every scene and write the reproduction report")
    rep.add_argument("--quick", action="store_true", help="quick defaults (minutes on 2 cores)")
    rep.add_argument("--outdir", type=Path, default=Path("reproduction"))
    rep.add_argument("--only", nargs="*", help="restrict to these scenes")
    rep.add_argument("--quiet", action="store_true")
    rep.add_argument(
        "--store",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="store each scene's trajectory (default: only with --quick)",
    )
    rep.add_argument(
        "--jobs",
        default="auto",
        help="run the scenes (and coverage points) in this many worker processes, or "
        "'auto' (the cores this process may use, at most 4); numbers do not depend on it "
        "(default: auto)",
    )
    rep.add_argument(
        "--coverage",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also run the fast coverage points of the reproduced scenes and put "
        "their table in the report (default: yes)",
    )

    _add_file_and_sweep_commands(sub)
    return ap


def parameter_meanings(sc) -> dict:
    """One line of meaning per parameter of scene `sc`
    (:func:`pde_granular.scenes.registry.parameter_meanings`)."""
    from .scenes.registry import parameter_meanings as meanings

    return meanings(sc)


def cmd_list(args) -> int:
    from .scenes import load_all

    scenes = load_all()
    if getattr(args, "scene", None):
        from .scenes.registry import get_scene

        sc = get_scene(args.scene)
        print(f"{sc.name}: {sc.description}" + (f"  [{sc.figure}]" if sc.figure else ""))
        if sc.paper:
            print(f"  the paper: {sc.paper}")
        meanings = parameter_meanings(sc)
        width = max((len(k) for k in sc.defaults), default=0)
        for key, default in sc.defaults.items():
            kind = "float" if default is None else type(default).__name__
            limit = sc.limits.get(key)
            allowed = limit.describe() if limit is not None else "any"
            if limit is not None and limit.why:
                allowed += f" ({limit.why})"
            quick = f", quick {sc.quick[key]!r}" if key in sc.quick else ""
            print(f"  {key:<{width}}  {kind:<5}  default {default!r}{quick}; allowed {allowed}")
            if meanings[key]:
                print(f"  {'':<{width}}  {meanings[key]}")
        print(f"  {len(sc.coverage)} coverage points")
        return 0
    width = max(len(n) for n in scenes) if scenes else 0
    for name in sorted(scenes):
        sc = scenes[name]
        fig = f"  [{sc.figure}]" if sc.figure else ""
        print(f"{name:<{width}}  {sc.description}{fig}")
    return 0


def cmd_run(args) -> int:
    from .scenes.registry import RunContext, parse_assignment, run_scene_recorded

    overrides = dict(parse_assignment(a) for a in args.assign)
    quiet = args.quiet or args.json
    ctx = RunContext(outdir=args.outdir, out=args.out, quiet=quiet)

    frames = (Path(args.outdir) / "live") if args.live and not args.movie else None
    result = run_scene_recorded(
        args.scene,
        overrides,
        ctx,
        quick=args.quick,
        live=args.live,
        movie=args.movie,
        frames_dir=frames,
    )
    if args.json:
        from .serialization import dumps_json

        print(dumps_json(result))
    else:
        print(format_result(result))
    return 0


def format_result(result: dict, max_list: int = 8) -> str:
    lines = [f"scene {result['scene']}"]
    for key, value in result.items():
        if key in ("scene",):
            continue
        if isinstance(value, list) and len(value) > max_list:
            value = f"[{len(value)} values: {value[0]!r} … {value[-1]!r}]"
        lines.append(f"  {key}: {value}")
    return "\n".join(lines)


def check_scene_names(names) -> None:
    """Reject unknown scene names before any work (ParameterError listing them)."""
    from .scenes import load_all

    scenes = load_all()
    unknown = [n for n in names or () if n not in scenes]
    if unknown:
        raise ParameterError(
            f"unknown scene(s) {', '.join(map(repr, unknown))}; available: "
            f"{', '.join(sorted(scenes))}"
        )


def cmd_reproduce(args) -> int:
    from .report import reproduce

    check_scene_names(args.only)

    return reproduce(
        outdir=args.outdir,
        quick=args.quick,
        only=args.only,
        quiet=args.quiet,
        store=args.store,
        coverage=args.coverage,
        jobs=args.jobs,
    )


def _dumps(obj) -> str:
    from .serialization import dumps_json

    return dumps_json(obj)


def _add_set_option(parser, help: str) -> None:
    parser.add_argument(
        "--set", dest="assign", action="append", default=[], metavar="KEY=VALUE", help=help
    )


def _add_file_and_sweep_commands(sub) -> None:
    """The commands on stored files (resume, show, plot, export), coverage and sweep."""
    p = sub.add_parser("resume", help="continue a stored run (from its last frame)")
    p.add_argument("file", type=Path)
    p.add_argument("--t-end", type=float, help="new end time (default: the stored one)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument(
        "--check",
        action="store_true",
        help="do not continue FILE: resume a copy cut at half its frames and "
        "compare it with FILE (is this model resumable?)",
    )

    p = sub.add_parser("show", help="print what a trajectory file holds")
    p.add_argument("file", type=Path)
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("plot", help="draw a trajectory file (kymograph, snapshots, series)")
    p.add_argument("file", type=Path)
    p.add_argument("--out", type=Path, help="PNG file (stem used) or folder")

    p = sub.add_parser("export", help="export a stored run (netCDF) or a sweep (CSV, netCDF)")
    p.add_argument("file", type=Path, help="trajectory FILE.h5, or a sweep output folder")
    p.add_argument(
        "--netcdf", type=Path, help="write CF-style netCDF 4 here (needs xarray, h5netcdf)"
    )
    p.add_argument("--csv", type=Path, help="sweeps: write the tidy table here")

    p = sub.add_parser("coverage", help="run the coverage points: error estimates vs true errors")
    p.add_argument("--only", nargs="*", help="restrict to these scenes")
    p.add_argument("--slow", action="store_true", help="also the slow points")
    p.add_argument("--outdir", type=Path, default=Path("coverage"))

    p = sub.add_parser("sweep", help="run a scene over a parameter grid on Dask")
    p.add_argument("scene")
    p.add_argument(
        "--grid",
        action="append",
        required=True,
        metavar="KEY=START:STOP:NUM",
        help="parameter values (linspace, or KEY=v1,v2,...); repeatable",
    )
    _add_set_option(p, "fixed parameter override (repeatable)")
    p.add_argument("--scheduler", help="address of a running dask-distributed scheduler")
    p.add_argument("--workers", type=int, help="workers of the local cluster (default ≤ 2)")
    p.add_argument(
        "--continuation",
        action="store_true",
        help="run in order, each point starting from the previous final state",
    )
    p.add_argument(
        "--back", action="store_true", help="continuation there and back again (hysteresis loops)"
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default sweep-SCENE)")
    p.add_argument("--quick", action="store_true")
    p.add_argument("--figures", action="store_true", help="keep each point's figures")
    p.add_argument(
        "--import",
        dest="imports",
        action="append",
        default=[],
        metavar="MODULE",
        help="module registering extra scenes (imported on the workers too)",
    )
    p.add_argument("--json", action="store_true")
    p.add_argument("--quiet", action="store_true")


def cmd_resume(args) -> int:
    from .runner import check_resume, resume
    from .storage import open_trajectory

    if args.t_end is not None:
        check_finite("--t-end", args.t_end)
    if args.check:
        r = check_resume(args.file)
        if args.json:
            print(_dumps(r))
        else:
            print(
                f"{args.file}: resumed from t={r['cut_at']:g}: {r['resumed_frames']}/{r['frames']} "
                f"frames, max |difference| {r['max_abs_diff']:.3g} (times {r['max_time_diff']:.2g}, "
                f"tracker series {r['max_tracker_diff']:.3g}), tolerance {r['tolerance']:.2g}: "
                f"{'OK' if r['ok'] else 'NOT RESUMABLE'}"
            )
        return 0 if r["ok"] else 1

    final, info = resume(args.file, args.t_end, quiet=args.quiet or args.json)
    store = open_trajectory(args.file)
    n, t = len(store), float(store.times[len(store) - 1])
    store.close()
    complete = bool(info.get("complete"))
    notes = (info.get("resume") or {}).get("notes") or []
    if args.json:
        print(
            _dumps(
                {
                    "file": str(args.file),
                    "frames": n,
                    "t_final": t,
                    "complete": complete,
                    "notes": notes,
                }
            )
        )
    elif complete:
        print(
            f"{args.file}: the run is complete ({n} frames up to t={t:g}); nothing to do "
            f"(give a larger --t-end to continue it)"
        )
    else:
        print(f"resumed {args.file}: now {n} frames up to t={t:g}")
        for note in notes:
            print(f"  note: {note}")
    return 0


def describe(path) -> dict:
    """Summary of a trajectory file (what ``show`` prints)."""
    import numpy as np

    from .storage import open_trajectory, read_attributes, read_trackers, verify_trajectory

    attrs = read_attributes(path)
    checked = verify_trajectory(path)  # every byte read back: a damaged file is an error
    store = open_trajectory(path)
    n = len(store)
    out = {
        "file": str(path),
        "checksums": checked["checksums"],
        "status": attrs.get("status", "unknown (not written by pde-granular)"),
        "scene": attrs.get("scene"),
        "params": attrs.get("params"),
        "seed": attrs.get("seed"),
        "model": attrs.get("model"),
        "solver": attrs.get("solver"),
        "t_range": attrs.get("t_range"),
        "frames": n,
        "versions": attrs.get("versions"),
        "created": attrs.get("created"),
        "resumed": attrs.get("resumed"),
    }
    if n:
        times = np.asarray(store.times[:n])
        out["times"] = [float(times[0]), float(times[-1])]
        last = store[n - 1]
        out["grid"] = repr(last.grid)
        fields = list(last) if hasattr(last, "fields") else [last]
        desc = []
        for i, f in enumerate(fields):
            d = np.asarray(f.data)
            entry = {
                "label": f.label or f"field {i}",
                "type": type(f).__name__,
                "min": float(np.min(d)),
                "max": float(np.max(d)),
                "mean": float(np.mean(d)),
            }
            entry["uniform"] = bool(np.ptp(d) == 0)
            desc.append(entry)
        out["fields_at_last_frame"] = desc
    store.close()
    out["trackers"] = {
        name: {k: len(v) for k, v in d.items()} for name, d in read_trackers(path).items()
    }
    return out


def _sweep_rows(path):
    """The rows of a ``sweep.h5`` file (None if `path` is not one)."""
    import h5py

    from .storage import _retry_locked

    try:
        with _retry_locked(lambda: h5py.File(path, "r")) as f:
            if "rows" in f.attrs and "points" in f:
                return json.loads(f.attrs["rows"]), json.loads(f.attrs.get("scene", '""'))
    except OSError:
        pass
    return None


def cmd_show(args) -> int:
    if _is_branch_file(args.file):  # a continuation branch (``*_branch.h5``): its figure
        return _plot_branch_file(args.file, None)
    sweep = _sweep_rows(args.file) if Path(args.file).is_file() else None
    if sweep is not None:
        rows, scene = sweep
        if args.json:
            print(_dumps({"file": str(args.file), "scene": scene, "rows": rows}))
            return 0
        keys = (
            [k for k in rows[0] if all(not isinstance(r.get(k), (list, dict)) for r in rows)]
            if rows
            else []
        )
        print(
            f"{args.file}: sweep of scene {scene}, {len(rows)} points "
            f"({sum(r['status'] == 'ok' for r in rows)} ok)"
        )
        print("  " + "  ".join(f"{k:>12.12}" for k in keys))
        for r in rows:
            print("  " + "  ".join(f"{_fmt(r.get(k)):>12.12}" for k in keys))
        return 0
    d = describe(args.file)
    if args.json:
        print(_dumps(d))
        return 0
    print(
        f"{d['file']}: {d['frames']} frames, status {d['status']}, "
        f"{'checksums verified' if d['checksums'] else 'read back (no checksums stored)'}"
    )
    for key in ("scene", "params", "t_range"):
        if d.get(key) is not None:
            print(f"  {key}: {d[key]}")
    print(
        f"  seed: {d['seed']}" if d.get("seed") is not None else "  seed: none (deterministic run)"
    )
    if d.get("times"):
        print(f"  stored times: {d['times'][0]:g} … {d['times'][1]:g}")
    if d.get("model"):
        print(f"  model: {d['model'].get('class')} {d['model'].get('kwargs')}")
    if d.get("solver"):
        print(f"  solver: {d['solver']}")
    if d.get("grid"):
        print(f"  grid: {d['grid']}")
    for f in d.get("fields_at_last_frame", []):
        if f["uniform"]:
            print(f"  field {f['label']} ({f['type']}, uniform = scalar variable): {f['mean']:.6g}")
        else:
            print(
                f"  field {f['label']} ({f['type']}): min {f['min']:.6g}, max {f['max']:.6g}, "
                f"mean {f['mean']:.6g} at the last frame"
            )
    for name, cols in d.get("trackers", {}).items():
        print(f"  tracker {name}: " + ", ".join(f"{k}[{v}]" for k, v in cols.items()))
    if d.get("resumed"):
        print(f"  resumed at: {[r.get('t') for r in d['resumed']]}")
    if d.get("versions"):
        print("  versions: " + ", ".join(f"{k} {v}" for k, v in d["versions"].items()))
    return 0


def _fmt(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def _is_branch_file(path) -> bool:
    import h5py

    path = Path(path)
    if not path.is_file():
        return False
    try:
        with h5py.File(path, "r") as f:
            return "branch" in f and "data" not in f
    except OSError:
        return False


def _plot_branch_file(path, out) -> int:
    """Draw a continuation branch file (``*_branch.h5``) to `out` (a PNG or a folder)."""
    from .continuation import plot_branch

    out = Path(out) if out else Path(path).with_suffix(".png")
    if out.is_dir():
        out = out / (Path(path).stem + ".png")
    print(plot_branch(path, out))
    return 0


def cmd_plot(args) -> int:
    from .plotting import plot_sweep, plot_trajectory

    if _is_branch_file(args.file):  # a continuation branch (``*_branch.h5``)
        return _plot_branch_file(args.file, args.out)
    sweep = _sweep_rows(args.file) if Path(args.file).is_file() else None
    if sweep is not None:
        files = plot_sweep(args.file, sweep[0], args.out, title=sweep[1])
    else:
        files = plot_trajectory(args.file, args.out)
    for f in files:
        print(f)
    return 0 if files else 1


def cmd_sweep(args) -> int:
    from .scenes.registry import parse_assignment
    from .sweep import run_sweep

    fixed = dict(parse_assignment(a) for a in args.assign)
    if args.workers is not None and args.workers < 1:
        raise ParameterError(f"--workers={args.workers} must be >= 1")
    out = args.out or Path(f"sweep-{args.scene}")
    summary = run_sweep(
        args.scene,
        args.grid,
        out,
        fixed=fixed,
        scheduler=args.scheduler,
        n_workers=args.workers,
        continuation=args.continuation,
        back=args.back,
        quick=args.quick,
        imports=args.imports,
        figures=args.figures,
        quiet=args.quiet or args.json,
    )
    if args.json:
        print(_dumps({k: v for k, v in summary.items() if k != "rows"}))
    elif summary["failed"]:
        for f in summary["failed"]:
            print(f"failed point {f['id']} {f['overrides']}: {f['error']}", file=sys.stderr)
    return 1 if summary["failed"] else 0


def cmd_export(args) -> int:
    from .rundata import open_run, open_sweep

    if not args.netcdf and not args.csv:
        raise ParameterError("export needs --netcdf PATH and/or --csv PATH")
    if args.file.is_dir() or args.file.name == "sweep.json":
        table = open_sweep(args.file)
        if args.csv:
            table.to_dataframe().to_csv(args.csv, index=False)
            print(f"wrote {args.csv} ({len(table.rows)} points)")
        if args.netcdf:
            optional_import_netcdf()
            table.to_xarray().to_netcdf(args.netcdf, engine="h5netcdf")
            print(f"wrote {args.netcdf} (dimensions {', '.join(table.swept)})")
        return 0
    if args.csv:
        raise ParameterError("--csv is for sweep folders; a trajectory exports with --netcdf")
    path = open_run(args.file).to_netcdf(args.netcdf)
    print(f"wrote {path}")
    return 0


def optional_import_netcdf():
    from .rundata import optional_import

    optional_import("h5netcdf", "xarray")


def cmd_coverage(args) -> int:
    from .coverage import coverage_table, format_table, write_table

    rows = coverage_table(
        slow=None if args.slow else False,
        only=args.only,
        progress=lambda pid: print(f"[coverage] {pid}", file=sys.stderr, flush=True),
    )
    js, md = write_table(rows, args.outdir)
    print(format_table(rows))
    bad = sum(not r["passed"] for r in rows)
    print(f"{len(rows)} checks, {bad} failed; wrote {js} and {md}")
    return 1 if bad else 0


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    handlers = {
        "list": cmd_list,
        "run": cmd_run,
        "reproduce": cmd_reproduce,
        "resume": cmd_resume,
        "show": cmd_show,
        "plot": cmd_plot,
        "sweep": cmd_sweep,
        "export": cmd_export,
        "coverage": cmd_coverage,
    }
    try:
        return handlers[args.command](args)
    except GranularError as err:
        print(f"pde-granular: error: {err}", file=sys.stderr)
        return exit_code(err)
    except BrokenPipeError:  # e.g. `pde-granular show F.h5 | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
