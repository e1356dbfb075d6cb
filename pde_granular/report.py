"""``pde-granular reproduce``: run every scene and write a report with figures.

Writes ``OUTDIR/index.md`` (per scene: the paper's caption, our figure(s), the paper's
numbers beside ours with error estimates and wall times), ``OUTDIR/summary.json`` and
the figures.
"""

from __future__ import annotations

import json
import time
import traceback
from pathlib import Path

from .scenes import load_all, run_scene
from .scenes.registry import RunContext

__all__ = ["reproduce"]

_SKIP_KEYS = {"scene", "params"}


def _short(value, n=6):
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        if len(value) > n:
            return f"[{len(value)} values]"
        return "[" + ", ".join(_short(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{…}"
    return str(value)


def reproduce(outdir: Path, quick: bool = False, only=None, quiet: bool = False) -> int:
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    scenes = load_all()
    names = sorted(scenes) if not only else list(only)
    results, failures = {}, {}
    t_all = time.perf_counter()
    for name in names:
        sc = scenes.get(name)
        if sc is None:
            failures[name] = f"unknown scene {name!r}"
            continue
        if not quiet:
            print(f"[reproduce] {name} …", flush=True)
        figdir = outdir / name
        before = set(figdir.glob("*")) if figdir.exists() else set()
        ctx = RunContext(outdir=figdir, quiet=True)
        t0 = time.perf_counter()
        try:
            res = run_scene(name, {}, ctx, quick=quick)
        except Exception as err:  # a failing scene must not lose the others
            failures[name] = f"{type(err).__name__}: {err}"
            (outdir / f"{name}.error.txt").write_text(traceback.format_exc())
            if not quiet:
                print(f"[reproduce] {name} FAILED: {err}", flush=True)
            continue
        figs = sorted(p for p in figdir.glob("*.png") if p not in before) if figdir.exists() else []
        res["figures"] = [str(p.relative_to(outdir)) for p in figs]
        results[name] = res
        if not quiet:
            print(f"[reproduce] {name} done in {time.perf_counter() - t0:.1f} s "
                  f"(error estimate {_short(res.get('error_estimate'))})", flush=True)
    total = time.perf_counter() - t_all
    (outdir / "summary.json").write_text(json.dumps({"quick": quick, "results": results,
                                                      "failures": failures,
                                                      "total_wall_time_s": total}, indent=1))
    _write_index(outdir, scenes, results, failures, quick, total)
    if not quiet:
        print(f"[reproduce] wrote {outdir / 'index.md'} ({len(results)} scenes, "
              f"{len(failures)} failed, {total:.0f} s)")
    return 1 if failures else 0


def _write_index(outdir, scenes, results, failures, quick, total):
    lines = ["# pde-granular — reproduction of Aranson & Tsimring, PRE 65, 061303 (2002)", "",
             f"Mode: {'quick' if quick else 'full'}; total wall time {total:.0f} s.", "",
             "| scene | paper | error estimate | wall time (s) |", "|---|---|---|---|"]
    for name, res in results.items():
        sc = scenes[name]
        lines.append(f"| [{name}](#{name}) | {sc.figure} | {_short(res.get('error_estimate'))} | "
                     f"{res.get('wall_time_s', float('nan')):.2f} |")
    for name, msg in failures.items():
        lines.append(f"| {name} | FAILED | {msg} | |")
    lines.append("")
    for name, res in results.items():
        sc = scenes[name]
        lines += [f"## {name}", "", f"{sc.description}", ""]
        if sc.caption:
            lines += [f"*Paper ({sc.figure}):* {sc.caption}", ""]
        if sc.paper:
            lines += [f"*The paper reports:* {sc.paper}", ""]
        lines += ["| quantity | ours |", "|---|---|"]
        for key, value in res.items():
            if key in _SKIP_KEYS or key == "figures":
                continue
            lines.append(f"| {key} | {_short(value)} |")
        lines.append("")
        for fig in res.get("figures", []):
            lines.append(f"![{name}]({fig})")
        lines.append("")
    (outdir / "index.md").write_text("\n".join(lines))
