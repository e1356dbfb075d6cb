"""The ``pde-granular`` command.

    pde-granular list
    pde-granular run SCENE [--set key=value ...] [--json] [--out FILE.h5] [--outdir DIR] [--quiet]
    pde-granular reproduce [--quick] [--outdir DIR] [--only SCENE ...]
    pde-granular resume FILE.h5 [--t-end T]
    pde-granular show FILE.h5
    pde-granular plot FILE.h5 [--out PNG]
    pde-granular sweep SCENE --grid key=start:stop:num [...] [--continuation] [--scheduler ADDR]

`run --live` updates a figure during the run (PNG frames in OUTDIR/live/ when there is no
display); `run --movie FILE.mp4` also assembles them with ffmpeg (if installed).

Every JSON output (`--json`, sweep tables, summary files) is strict JSON: a non-finite
number is `null`, and its path and value are listed under "nonfinite".

Exit codes:
    0  done (also: `resume` of a run that is already complete)
    1  done, but something failed: a sweep point or a reproduced scene failed,
       `resume --check` found the run not resumable exactly, `plot` drew nothing
    2  bad input: an unknown scene or parameter, a value outside its range, a bad
       option (also argparse usage errors), a file that is not a trajectory
    3  the simulation blew up: NaN/inf or an unphysical state (the last good state
       is kept in the stored file), or the solver's step size collapsed
    4  a damaged file: truncated, checksum or decompression failure, attributes that
       are not JSON; nothing was appended to it
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import CorruptedFileError, GranularError, ParameterError, SimulationBlowUp
from .scenes import load_all
from .scenes.registry import RunContext, parse_assignment

__all__ = [
    "main",
    "build_parser",
    "exit_code",
    "EXIT_OK",
    "EXIT_FAILURES",
    "EXIT_BAD_INPUT",
    "EXIT_BLOW_UP",
    "EXIT_DAMAGED_FILE",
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
    run.add_argument(
        "--set",
        dest="assign",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a scene parameter (repeatable)",
    )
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
        "--coverage",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="also run the fast coverage points of the reproduced scenes and put "
        "their table in the report (default: yes)",
    )

    # later commands (resume, show, plot, sweep) register themselves here
    from . import cli_extra

    cli_extra.add_commands(sub)
    return ap


def cmd_list(args) -> int:
    scenes = load_all()
    if getattr(args, "scene", None):
        from .scenes.registry import get_scene

        sc = get_scene(args.scene)
        print(f"{sc.name}: {sc.description}" + (f"  [{sc.figure}]" if sc.figure else ""))
        if sc.paper:
            print(f"  the paper: {sc.paper}")
        width = max((len(k) for k in sc.defaults), default=0)
        for key, default in sc.defaults.items():
            kind = "float" if default is None else type(default).__name__
            limit = sc.limits.get(key)
            allowed = limit.describe() if limit is not None else "any"
            if limit is not None and limit.why:
                allowed += f" ({limit.why})"
            quick = f", quick {sc.quick[key]!r}" if key in sc.quick else ""
            print(f"  {key:<{width}}  {kind:<5}  default {default!r}{quick}; allowed {allowed}")
        print(f"  {len(sc.coverage)} coverage points")
        return 0
    width = max(len(n) for n in scenes) if scenes else 0
    for name in sorted(scenes):
        sc = scenes[name]
        fig = f"  [{sc.figure}]" if sc.figure else ""
        print(f"{name:<{width}}  {sc.description}{fig}")
    return 0


def cmd_run(args) -> int:
    overrides = dict(parse_assignment(a) for a in args.assign)
    quiet = args.quiet or args.json
    ctx = RunContext(
        outdir=args.outdir, out=args.out, quiet=quiet, live=args.live, movie=args.movie
    )
    from .scenes.registry import run_scene_recorded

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
    )


def main(argv=None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    handlers = {"list": cmd_list, "run": cmd_run, "reproduce": cmd_reproduce}
    from . import cli_extra

    handlers.update(cli_extra.HANDLERS)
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
