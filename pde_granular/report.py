"""``pde-granular reproduce``: run every scene and write a report with figures.

Writes ``OUTDIR/index.md`` and the same as a static page ``OUTDIR/index.html`` — per scene: the paper's figure caption, our figure(s), what
the paper reports beside our numbers (with the reference value, e.g. a closed form, next
to each number when the scene returns ``<key>_theory``/``<key>_paper``), our error
estimates and wall times, every verdict against an exact or independent reference
(``agrees`` / ``disagrees`` / ``undetermined``, with the explanation of an understood
disagreement), the coverage table of the error estimates, and the items of
``docs/paper-notes.md`` where the paper is corrected — plus ``OUTDIR/summary.json``
(strict JSON), ``OUTDIR/coverage.json`` and the figures in ``OUTDIR/<scene>/``. A failing scene is
reported and does not stop the others. In quick mode each scene's trajectory is also
stored (``OUTDIR/<scene>/trajectory.h5``, viewable with ``pde-granular show/plot``) and
drawn when the scene makes no figure of its own.
"""

from __future__ import annotations

import json
import os
import re
import time
import traceback
from pathlib import Path

from .errors import ParameterError
from .scenes import load_all
from .scenes.registry import RunContext, run_scene_recorded
from .serialization import to_jsonable

__all__ = ["reproduce", "load_notes", "notes_for_scene", "NOTES_BY_MODULE", "NOTES_BY_NAME"]

_SKIP_KEYS = {"scene", "params", "figures", "trajectory", "checks"}
_REF_SUFFIXES = ("_theory", "_paper", "_closed_form", "_reference", "_expected")

#: paper-notes items (numbers of its "Typos and errors" list) that concern each scene module
NOTES_BY_MODULE = {
    "order_parameter": [10],
    "stationary_theory": [7, 8, 10],
    "shallow_chute": [5, 6, 7, 8, 11],
    "deep_layer": [2, 3, 4, 10],
    "shear": [1, 9, 10],
}
#: finer mapping by a word in the scene name (used instead of the module list when it matches)
NOTES_BY_NAME = {
    "drum": [2],
    "deep-avalanche": [3, 4, 10],
    "velocity-profile": [10],
    "stability": [7, 8],
    "transition": [7, 8, 14],
    "gap": [5, 6, 11, 12],
    "chute-flux": [13],
    "uphill": [5, 6, 11],
    "front": [10],
    "couette": [1, 10],
    "shear-3d": [9],
    "vertical": [9],
}


def _notes_path() -> Path | None:
    env = os.environ.get("PDE_GRANULAR_NOTES")
    root = Path(__file__).resolve().parent.parent
    for cand in ([Path(env)] if env else []) + [root / "docs" / "paper-notes.md"]:
        if cand.is_file():
            return cand
    return None


def load_notes(path=None) -> dict[int, str]:
    """The numbered items of the paper notes' corrections list (docs/paper-notes.md):
    ``{number: text}``."""
    path = Path(path) if path else _notes_path()
    if path is None or not path.is_file():
        return {}
    items: dict[int, str] = {}
    current = None
    for line in path.read_text().splitlines():
        m = re.match(r"^(\d+)\.\s+(.*)", line)
        if m:
            current = int(m.group(1))
            items[current] = m.group(2).strip()
        elif current is not None and line.startswith("   ") and line.strip():
            items[current] += " " + line.strip()
        elif line.startswith("#"):
            current = None
    return items


def notes_for_scene(sc) -> list[int]:
    """Paper-notes item numbers relevant to a scene (``Scene.notes`` if the registry has it)."""
    own = getattr(sc, "notes", None)
    if own:
        return list(own)
    for word, items in NOTES_BY_NAME.items():
        if word in sc.name:
            return items
    module = sc.func.__module__.rsplit(".", 1)[-1]
    return NOTES_BY_MODULE.get(module, [])


def _short(value, n=6):
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, float):
        return f"{value:.6g}"
    if isinstance(value, list):
        if len(value) > n:
            return f"[{len(value)} values: {_short(value[0])} … {_short(value[-1])}]"
        return "[" + ", ".join(_short(v) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{"
            + ", ".join(f"{k}: {_short(v)}" for k, v in list(value.items())[:n])
            + (", …" if len(value) > n else "")
            + "}"
        )
    return "—" if value is None else str(value)


def _rows(res: dict):
    """(quantity, ours, reference, difference) rows; a reference is ``<key>_theory`` etc."""
    refs = {base + s for base in res for s in _REF_SUFFIXES if base + s in res}
    used = set()
    rows = []
    for key, value in res.items():
        if key in _SKIP_KEYS or key in refs:
            continue
        ref_key = next((key + s for s in _REF_SUFFIXES if key + s in res), None)
        ref = res.get(ref_key) if ref_key else None
        diff = ""
        if (
            isinstance(ref, (int, float))
            and isinstance(value, (int, float))
            and not isinstance(value, bool)
        ):
            diff = _short(abs(value - ref))
        if ref_key:
            used.add(ref_key)
        rows.append(
            (key, _short(value), "" if ref_key is None else f"{_short(ref)} ({ref_key})", diff)
        )
    return rows


def reproduce(
    outdir: Path,
    quick: bool = False,
    only=None,
    quiet: bool = False,
    store: bool | None = None,
    coverage: bool = True,
) -> int:
    """Run the scenes (all, or `only`) and write the report; 1 if any scene failed.

    With `coverage`, the fast coverage points of the reproduced scenes run too and their
    table (estimate against true error) goes into the report.
    """
    outdir = Path(outdir)
    scenes = load_all()
    names = sorted(scenes) if not only else list(only)
    unknown = [n for n in names if n not in scenes]
    if unknown:
        raise ParameterError(
            f"unknown scene(s) {', '.join(map(repr, unknown))}; available: "
            f"{', '.join(sorted(scenes))}"
        )
    outdir.mkdir(parents=True, exist_ok=True)
    store = quick if store is None else store
    results, failures = {}, {}
    t_all = time.perf_counter()
    for name in names:
        sc = scenes.get(name)
        if sc is None:
            failures[name] = f"unknown scene {name!r}; available: {', '.join(sorted(scenes))}"
            continue
        if not quiet:
            print(f"[reproduce] {name} …", flush=True)
        figdir = outdir / name
        figdir.mkdir(parents=True, exist_ok=True)
        for old in figdir.glob("*.png"):
            old.unlink()
        traj = figdir / "trajectory.h5"
        if traj.exists():
            traj.unlink()
        ctx = RunContext(
            outdir=figdir, out=traj if (store and sc.time_dependent) else None, quiet=True
        )
        t0 = time.perf_counter()
        try:
            res = run_scene_recorded(name, {}, ctx, quick=quick)
        except Exception as err:  # a failing scene must not lose the others
            failures[name] = f"{type(err).__name__}: {err}"
            (outdir / f"{name}.error.txt").write_text(traceback.format_exc())
            if not quiet:
                print(f"[reproduce] {name} FAILED: {err}", flush=True)
            continue
        figs = sorted(figdir.glob("*.png"))
        if traj.is_file():
            res["trajectory"] = str(traj.relative_to(outdir))
            if not figs:
                try:
                    from .plotting import plot_trajectory

                    figs = plot_trajectory(traj, figdir)
                except Exception as err:  # noqa: BLE001 - a figure must not fail the report
                    res["plot_error"] = str(err)
        res["figures"] = [str(Path(p).relative_to(outdir)) for p in figs]
        results[name] = res
        if not quiet:
            print(
                f"[reproduce] {name} done in {time.perf_counter() - t0:.1f} s "
                f"(error estimate {_short(res.get('error_estimate'))})",
                flush=True,
            )
    cov_rows = None
    if coverage:
        from .coverage import coverage_table, write_table

        if not quiet:
            print("[reproduce] coverage of the error estimates …", flush=True)
        t_cov = time.perf_counter()
        cov_rows = coverage_table(slow=False, only=set(names))
        write_table(cov_rows, outdir)
        if not quiet:
            n_bad = sum(not r["passed"] for r in cov_rows)
            print(
                f"[reproduce] coverage: {len(cov_rows)} checks, {n_bad} failed "
                f"({time.perf_counter() - t_cov:.0f} s)",
                flush=True,
            )
    total = time.perf_counter() - t_all
    summary = {
        "quick": quick,
        "results": results,
        "failures": failures,
        "statuses": {n: _scene_status(r) for n, r in results.items()},
        "coverage": cov_rows,
        "total_wall_time_s": total,
    }
    (outdir / "summary.json").write_text(
        json.dumps(to_jsonable(summary), indent=1, allow_nan=False)
    )
    _write_index(outdir, scenes, names, results, failures, quick, total, cov_rows)
    from .report_html import write_html

    write_html(outdir / "index.md")
    if not quiet:
        print(
            f"[reproduce] wrote {outdir / 'index.md'} ({len(results)} scenes, "
            f"{len(failures)} failed, {total:.0f} s)"
        )
    return 1 if failures else 0


def _scene_status(res: dict) -> str:
    """The scene's status for the report: ``agrees``, ``disagrees``, ``disagrees
    (explained)`` when every disagreeing check carries an explanation, ``undetermined``,
    or ``no reference``."""
    checks = res.get("checks") or []
    status = res.get("status")
    if not checks or not status:
        regime = res.get("regime")
        return "undetermined" if regime == "undetermined" else "no reference"
    if status == "disagrees":
        bad = [c for c in checks if c.get("status") == "disagrees"]
        if all(c.get("explanation") for c in bad):
            return "disagrees (explained)"
    return status


def _check_rows(res: dict) -> list[str]:
    """Markdown rows of the scene's verdicts."""
    out = []
    for c in res.get("checks") or []:
        ours = f"{_short(c.get('value'))} ± {_short(c.get('error'))}"
        if c.get("units"):
            ours += f" {c['units']}"
        ref = _short(c.get("reference"))
        if c.get("reference_error"):
            ref += f" ± {_short(c.get('reference_error'))}"
        status = c.get("status", "")
        why = c.get("explanation") or c.get("reason") or ""
        if c.get("explanation") and status == "disagrees":
            status = "disagrees (explained)"
        out.append(
            f"| {_cell(c.get('quantity'))} | {_cell(ours)} | {_cell(ref)} | "
            f"{_cell(c.get('source', ''))} | {_short(c.get('true_error'))} | "
            f"**{status}** | {_cell(why)} |"
        )
    return out


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _write_index(outdir, scenes, names, results, failures, quick, total, cov_rows=None):
    from .runner import package_versions

    notes = load_notes()
    versions = ", ".join(f"{k} {v}" for k, v in package_versions().items())
    lines = [
        "# pde-granular — reproduction of Aranson & Tsimring, PRE 65, 061303 (2002)",
        "",
        f"Mode: **{'quick' if quick else 'full (paper resolution)'}**; "
        f"{len(results)} scenes ran, {len(failures)} failed; total wall time {total:.0f} s; "
        f"generated {time.strftime('%Y-%m-%d %H:%M %Z')} with {versions}.",
        "",
        "Regenerate with `pde-granular reproduce"
        + (" --quick" if quick else "")
        + f" --outdir {outdir.name}`. Numbers are ours unless marked as the paper's; "
        "*error estimate* is each scene's own numerical error estimate (e.g. the "
        "difference to a run at half the grid spacing).",
        "",
        "*status* is the verdict of the scene's numbers against its exact or independent "
        "references: `agrees` when every difference is within the error estimate (plus "
        "the reference's own error), `disagrees` otherwise (`explained` when the scene "
        "states why, see its section), `undetermined` when a run could not decide.",
        "",
        "| scene | paper | the paper reports | error estimate | status | wall time (s) |",
        "|---|---|---|---|---|---|",
    ]
    for name in names:
        sc = scenes.get(name)
        if name in results:
            res = results[name]
            lines.append(
                f"| [{name}](#{name}) | {_cell(sc.figure)} | {_cell(_clip(sc.paper, 90))} | "
                f"{_short(res.get('error_estimate'))} | {_scene_status(res)} | "
                f"{res.get('wall_time_s') or float('nan'):.2f} |"
            )
        else:
            lines.append(
                f"| {name} | {_cell(sc.figure if sc else '')} | **FAILED**: "
                f"{_cell(_clip(failures.get(name, ''), 120))} | | | |"
            )
    lines.append("")
    if cov_rows is not None:
        from .coverage import UPPER_FACTOR, format_table

        n_bad = sum(not r["passed"] for r in cov_rows)
        lines += [
            "## Coverage of the error estimates",
            "",
            "At each coverage point of a scene (its extreme parameters included) the "
            "error estimate must bound the true error against the reference and be at "
            f"most {UPPER_FACTOR:g}× it (plus a round-off floor). "
            f"{len(cov_rows)} checks, {n_bad} failed; regenerate with "
            "`python -m pytest tests/test_coverage.py` (slow points: `-m slow`).",
            "",
            format_table(cov_rows),
            "",
        ]
    for name in names:
        sc = scenes.get(name)
        if sc is None:
            continue
        lines += [f"## {name}", "", f"{sc.description}", ""]
        if sc.caption:
            lines += [f"**Paper, {sc.figure}:** {sc.caption}", ""]
        if sc.paper:
            lines += [f"**The paper reports:** {sc.paper}", ""]
        if name in failures:
            lines += [f"**FAILED:** `{failures[name]}` (traceback in `{name}.error.txt`)", ""]
        else:
            res = results[name]
            if res.get("checks"):
                lines += [
                    f"**Verdicts** (status: {_scene_status(res)}):",
                    "",
                    "| quantity | ours ± estimate | reference | source | |difference| | "
                    "status | explanation / reason |",
                    "|---|---|---|---|---|---|---|",
                ]
                lines += _check_rows(res)
                lines.append("")
            if res.get("regime"):
                lines += [f"**Regime:** {res['regime']} — {res.get('regime_reason', '')}", ""]
            lines += ["| quantity | ours | reference | difference |", "|---|---|---|---|"]
            for row in _rows(res):
                lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
            params = res.get("params", {})
            lines += [
                "",
                f"Parameters: `{json.dumps(params)}` — rerun with "
                f"`pde-granular run {name}{' --quick' if quick else ''} --out {name}.h5`",
                "",
            ]
            for fig in res.get("figures", []):
                lines.append(f"![{name}]({fig})")
            if res.get("trajectory"):
                lines += [
                    "",
                    f"Trajectory: `{res['trajectory']}` (`pde-granular show|plot|resume`)",
                ]
            lines.append("")
        items = [i for i in notes_for_scene(sc) if i in notes]
        if items:
            lines += [
                "**Corrections to the paper used here** (items of `docs/paper-notes.md`):",
                "",
            ]
            lines += [f"- ({i}) {notes[i]}" for i in items]
            lines.append("")
    (outdir / "index.md").write_text("\n".join(lines))


def _clip(text: str, n: int) -> str:
    text = str(text or "")
    return text if len(text) <= n else text[: n - 1] + "…"
