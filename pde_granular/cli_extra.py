"""Further ``pde-granular`` commands:

    pde-granular resume FILE.h5 [--t-end T] [--quiet]      continue a stored run
    pde-granular resume FILE.h5 --check                     is this run resumable exactly?
    pde-granular show FILE.h5 [--json]                      what a trajectory (or sweep.h5) holds
    pde-granular plot FILE.h5 [--out PNG|DIR]               kymograph / snapshots / series;
                                                            for sweep.h5: results vs parameter;
                                                            for a *_branch.h5: the branch
    pde-granular sweep SCENE --grid key=start:stop:num ... [--set k=v] [--continuation|--back]
                       [--scheduler ADDRESS] [--workers N] [--out DIR] [--quick]
                       [--import MODULE] [--figures] [--json] [--quiet]

Numeric options are checked before any work (``--t-end`` finite, ``--workers`` ≥ 1, grid
values finite); exit codes as documented in :mod:`pde_granular.cli`.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from .errors import ParameterError, check_finite


def _dumps(obj) -> str:
    from .serialization import dumps_json

    return dumps_json(obj)


HANDLERS: dict = {}


def add_commands(sub) -> None:
    """Register extra subcommands on the argparse `sub` parsers object."""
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
    p.add_argument(
        "--set",
        dest="assign",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fixed parameter override (repeatable)",
    )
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
    if _is_branch_file(args.file):  # a continuation branch (``*_branch.h5``)
        from .continuation import plot_branch

        out = Path(args.out) if args.out else Path(args.file).with_suffix(".png")
        if out.is_dir():
            out = out / (Path(args.file).stem + ".png")
        print(plot_branch(args.file, out))
        return 0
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


def cmd_plot(args) -> int:
    from .plotting import plot_sweep, plot_trajectory

    if _is_branch_file(args.file):  # a continuation branch (``*_branch.h5``)
        from .continuation import plot_branch

        out = Path(args.out) if args.out else Path(args.file).with_suffix(".png")
        if out.is_dir():
            out = out / (Path(args.file).stem + ".png")
        print(plot_branch(args.file, out))
        return 0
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


HANDLERS.update(
    {
        "resume": cmd_resume,
        "show": cmd_show,
        "plot": cmd_plot,
        "sweep": cmd_sweep,
        "export": cmd_export,
        "coverage": cmd_coverage,
    }
)
