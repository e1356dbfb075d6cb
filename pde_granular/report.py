"""``pde-granular reproduce``: run every scene and write a report with figures.

Writes ``OUTDIR/index.md`` and the same as a static page ``OUTDIR/index.html``:

* a table of the scenes (figure, what the paper reports, status, the scene's own wall
  time — work a scene reuses from another is counted once, where it was done, and marked);
* the table of reproduced quantities, one row per number the paper reports
  (:mod:`pde_granular.paper_values`): the paper's value and where it stands, ours ± our
  error estimate in the same units, and the status (``agrees`` / ``disagrees`` /
  ``explained`` / ``undetermined``, by :func:`pde_granular.analysis.verdict.check`), with a
  link to the explanation; the same table as ``summary.json["quantities"]`` and
  ``summary.csv``;
* per scene: the paper's caption, our figure(s), its quantities, every verdict against an
  exact or independent reference, its work–precision data (a scene result
  ``work_precision``: plot, Pareto-best setting per target error, CSV), the corrections
  to the paper it relies on (linked items of ``docs/paper-notes.md``), the deviations the
  package found, and the exact command to rerun it;
* the coverage table of the error estimates and the list of corrections to the paper.

Also ``OUTDIR/summary.json`` (strict JSON), ``OUTDIR/coverage.json`` and the figures in
``OUTDIR/<scene>/``. A failing scene is reported and does not stop the others. In quick
mode each scene's trajectory is also stored (``OUTDIR/<scene>/trajectory.h5``, viewable
with ``pde-granular show/plot``) and drawn when the scene makes no figure of its own.
The report reads nothing outside the repository.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
import traceback
from pathlib import Path

from .analysis.verdict import AGREES, DISAGREES, UNDETERMINED, check
from .errors import ParameterError
from .paper_values import DEVIATIONS, ours, paper_values_for
from .scenes import load_all
from .scenes.registry import RunContext, run_scene_recorded
from .serialization import to_jsonable

__all__ = [
    "reproduce",
    "load_notes",
    "note_titles",
    "notes_for_scene",
    "quantity_rows",
    "scene_wall_times",
    "work_precision_section",
    "write_quantities_csv",
    "EXPLAINED",
    "QUANTITY_FIELDS",
]

EXPLAINED = "explained"
#: the columns of summary.csv (and the keys of each summary.json["quantities"] object)
QUANTITY_FIELDS = (
    "scene",
    "figure",
    "quantity",
    "key",
    "units",
    "paper",
    "paper_kind",
    "paper_where",
    "relation",
    "paper_tolerance",
    "ours",
    "error",
    "status",
    "checked_against",
    "reason",
    "explanation",
    "wall_time_s",
    "shared_wall_time_s",
    "shared_with",
)

_SKIP_KEYS = {"scene", "params", "figures", "trajectory", "checks", "work_precision"}
_REF_SUFFIXES = ("_theory", "_paper", "_closed_form", "_reference", "_expected")


def _notes_path() -> Path | None:
    """``docs/paper-notes.md`` of this repository (None when the package is installed
    without it)."""
    cand = Path(__file__).resolve().parent.parent / "docs" / "paper-notes.md"
    return cand if cand.is_file() else None


def load_notes(path=None) -> dict[int, str]:
    """The numbered items of the paper notes' corrections list (docs/paper-notes.md):
    ``{number: text}`` (HTML anchors removed)."""
    path = Path(path) if path else _notes_path()
    if path is None or not path.is_file():
        return {}
    items: dict[int, str] = {}
    current = None
    for line in path.read_text().splitlines():
        line = re.sub(r'\s*<a id="[^"]*"></a>', "", line)
        m = re.match(r"^(\d+)\.\s+(.*)", line)
        if m:
            current = int(m.group(1))
            items[current] = m.group(2).strip()
        elif current is not None and line.startswith("   ") and line.strip():
            items[current] += " " + line.strip()
        elif line.startswith("#"):
            current = None
    return items


def note_titles(notes: dict[int, str]) -> dict[int, str]:
    """A short title per paper-notes item: its first sentence (markup removed), clipped."""
    out = {}
    for i, text in notes.items():
        plain = re.sub(r"\*\*|`", "", text).strip()
        end = len(plain)
        for m in re.finditer(r"[.:;]\s", plain):
            before = plain[: m.start()]
            if m.start() >= 20 and not re.search(r"\b(Sec|Eqs?|App|Figs?|Ref|cf)$", before):
                end = m.start()
                break
        title = plain[:end]
        out[i] = _clip(title.rstrip(".:;,"), 100)
    return out


def notes_for_scene(sc) -> list[int]:
    """Paper-notes item numbers a scene relies on (``Scene.notes``, set by the registry
    from ``@scene(notes=...)`` or :data:`pde_granular.paper_values.SCENE_NOTES`)."""
    return list(getattr(sc, "notes", ()) or ())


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


#: scenes that reuse work another scene did earlier in the same process (a process-level
#: cache, e.g. the Couette W sweep of couette-bifurcation that couette-stress reads): with
#: ``jobs > 1`` each group runs in one worker, in this order, so the work is done once.
RUN_TOGETHER: tuple[tuple[str, ...], ...] = (("couette-bifurcation", "couette-stress"),)


def _scene_groups(names: list[str], previous: dict) -> list[list[str]]:
    """`names` as run groups (:data:`RUN_TOGETHER` kept together, in report order), the
    groups that took longest in `previous` (scene -> wall time of an earlier report in
    the same folder) first so that two workers finish close together."""
    groups, seen = [], set()
    for name in names:
        if name in seen:
            continue
        group = next((g for g in RUN_TOGETHER if name in g), (name,))
        members = [n for n in group if n in names and n not in seen]
        seen.update(members)
        groups.append(members)
    return sorted(groups, key=lambda g: -sum(previous.get(n, 0.0) for n in g))


def _previous_wall_times(outdir: Path) -> dict:
    try:
        walls = json.loads((outdir / "summary.json").read_text())["wall_times"]
        return {n: float(w.get("wall_time_s") or 0.0) for n, w in walls.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {}


def _run_group(names, outdir, quick, store) -> list[tuple]:
    """Run the scenes `names` one after the other in this process; for each
    ``(name, result or None, error text or None, traceback text or None, seconds)``."""
    out = []
    scenes = load_all()
    for name in names:
        sc = scenes[name]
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
            out.append((name, None, f"{type(err).__name__}: {err}", traceback.format_exc(), 0.0))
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
        out.append((name, res, None, None, time.perf_counter() - t0))
    return out


def resolve_jobs(jobs) -> int:
    """``jobs`` as a worker count: an int ≥ 1, or ``"auto"`` (the cores this process may
    run on, at most 4); a clear error otherwise."""
    import os

    if jobs in (None, "auto"):
        try:
            cores = len(os.sched_getaffinity(0))
        except (AttributeError, OSError):  # not on Linux
            cores = os.cpu_count() or 1
        return max(1, min(4, cores))
    try:
        n = int(jobs)
    except (TypeError, ValueError):
        n = 0
    if n < 1 or str(jobs).strip() != str(n):
        raise ParameterError(f"jobs must be an integer ≥ 1 or 'auto', got {jobs!r}")
    return n


def _run_groups(groups, outdir, quick, store, jobs, report):
    """Yield the entries of :func:`_run_group` for every group, in `jobs` worker
    processes (:func:`pde_granular.parallel.process_pool`: each with cores // jobs
    threads, so that the workers together use the machine's cores once) or in this
    process for ``jobs == 1``."""
    if jobs <= 1 or len(groups) <= 1:
        for g in groups:
            for name in g:
                report(name)
            yield from _run_group(g, outdir, quick, store)
        return
    from concurrent.futures import as_completed

    from .parallel import process_pool

    with process_pool(jobs) as pool:
        futures = {}
        for g in groups:
            futures[pool.submit(_run_group, g, outdir, quick, store)] = g
            for name in g:
                report(name)
        for fut in as_completed(futures):
            try:
                yield from fut.result()
            except Exception as err:  # noqa: BLE001 - a lost worker loses only its group
                for name in futures[fut]:
                    yield (name, None, f"{type(err).__name__}: {err}", "", 0.0)


def reproduce(
    outdir: Path,
    quick: bool = False,
    only=None,
    quiet: bool = False,
    store: bool | None = None,
    coverage: bool = True,
    jobs=1,
) -> int:
    """Run the scenes (all, or `only`) and write the report; 1 if any scene failed.

    With `coverage`, the fast coverage points of the reproduced scenes run too and their
    table (estimate against true error) goes into the report. `jobs` > 1 (or ``"auto"``)
    runs the scenes in that many worker processes (:func:`_run_groups`); each scene's
    numbers do not depend on it, only the wall times do.
    """
    outdir = Path(outdir)
    jobs = resolve_jobs(jobs)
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
    groups = _scene_groups(names, _previous_wall_times(outdir))

    def started(name):
        if not quiet and jobs == 1:
            print(f"[reproduce] {name} …", flush=True)

    if not quiet and jobs > 1:
        print(f"[reproduce] {len(names)} scenes in {jobs} worker processes …", flush=True)
    for name, res, err, tb, wall in _run_groups(groups, outdir, quick, store, jobs, started):
        if res is None:
            failures[name] = err
            (outdir / f"{name}.error.txt").write_text(tb or err)
            if not quiet:
                print(f"[reproduce] {name} FAILED: {err}", flush=True)
            continue
        results[name] = res
        if not quiet:
            print(
                f"[reproduce] {name} done in {wall:.1f} s "
                f"(error estimate {_short(res.get('error_estimate'))})",
                flush=True,
            )
    cov_rows, cov_wall = None, 0.0
    if coverage:
        from .coverage import coverage_table, write_table

        if not quiet:
            print("[reproduce] coverage of the error estimates …", flush=True)
        t_cov = time.perf_counter()
        cov_rows = coverage_table(slow=False, only=set(names), jobs=jobs)
        write_table(cov_rows, outdir)
        cov_wall = time.perf_counter() - t_cov
        if not quiet:
            n_bad = sum(not r["passed"] for r in cov_rows)
            print(
                f"[reproduce] coverage: {len(cov_rows)} checks, {n_bad} failed ({cov_wall:.0f} s)",
                flush=True,
            )
    report = write_report(
        outdir,
        results,
        failures,
        quick=quick,
        names=names,
        cov_rows=cov_rows,
        coverage_wall_time_s=cov_wall,
        total_wall_time_s=None,
        t_start=t_all,
    )
    if not quiet:
        print(
            f"[reproduce] wrote {outdir / 'index.md'} ({len(results)} scenes, "
            f"{len(failures)} failed, {report['total_wall_time_s']:.0f} s)"
        )
    return 1 if failures else 0


def write_report(
    outdir,
    results: dict,
    failures: dict | None = None,
    *,
    quick: bool = False,
    names=None,
    cov_rows=None,
    coverage_wall_time_s: float = 0.0,
    total_wall_time_s: float | None = None,
    t_start: float | None = None,
) -> dict:
    """Write index.md, index.html, summary.json, summary.csv and the work–precision pages
    for scene `results` (as returned by ``run_scene``); return the summary written.

    `names`: the scenes in report order (default: those of `results` and `failures`);
    the total wall time is `total_wall_time_s`, or the time since `t_start`, or the sum of
    the scenes' and the coverage's."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    failures = dict(failures or {})
    scenes = load_all()
    names = list(names) if names else sorted(set(results) | set(failures))
    walls = scene_wall_times(names, results)
    wp = {}
    for name in names:
        if name in results and results[name].get("work_precision"):
            wp[name] = work_precision_section(name, results[name], outdir)
    rows = quantity_rows(names, results, scenes, walls)
    scenes_wall = sum(w["wall_time_s"] for w in walls.values())
    if total_wall_time_s is None:
        total_wall_time_s = (
            time.perf_counter() - t_start
            if t_start is not None
            else scenes_wall + coverage_wall_time_s
        )
    summary = {
        "quick": quick,
        "results": results,
        "failures": failures,
        "statuses": {n: _scene_status(r) for n, r in results.items()},
        "quantities": rows,
        "wall_times": walls,
        "coverage": cov_rows,
        "scenes_wall_time_s": scenes_wall,
        "coverage_wall_time_s": coverage_wall_time_s,
        "total_wall_time_s": total_wall_time_s,
    }
    (outdir / "summary.json").write_text(
        json.dumps(to_jsonable(summary), indent=1, allow_nan=False)
    )
    write_quantities_csv(rows, outdir / "summary.csv")
    _write_index(outdir, scenes, names, results, failures, quick, summary, rows, walls, wp)
    from .report_html import write_html

    write_html(outdir / "index.md")
    return summary


# ---------------------------------------------------------------- wall times
def scene_wall_times(names, results: dict) -> dict:
    """Each scene's own wall time, and the work it reused from an earlier scene.

    A scene that reuses shared work says so in its result with ``<part>_shared`` (True
    when reused) and ``<part>_wall_time_s`` (what the shared work took where it was
    done). Its ``wall_time_s`` (measured by the registry around the scene call) does not
    contain the reused work; the scene that did it (the earlier one with the same
    ``<part>_wall_time_s`` and ``<part>_shared`` False) carries it. Returns ``{scene:
    {"wall_time_s", "shared_wall_time_s", "shared_with", "shared_part"}}``; summed over the
    scenes, ``wall_time_s`` counts every piece of work once."""
    out: dict = {}
    done: dict = {}  # (part, wall) -> scene that did the work
    for name in names:
        res = results.get(name)
        if res is None:
            continue
        entry = {
            "wall_time_s": _num(res.get("wall_time_s")) or 0.0,
            "shared_wall_time_s": None,
            "shared_with": None,
            "shared_part": None,
        }
        for key, value in res.items():
            if not key.endswith("_shared") or not isinstance(value, bool):
                continue
            part = key[: -len("_shared")]
            wall = _num(res.get(f"{part}_wall_time_s"))
            if wall is None:
                continue
            if value:
                entry.update(
                    shared_wall_time_s=wall,
                    shared_with=done.get((part, wall), "an earlier run in the same process"),
                    shared_part=part,
                )
            else:
                done[(part, wall)] = name
        out[name] = entry
    return out


def _wall_cell(w: dict | None) -> str:
    if not w:
        return ""
    text = f"{w['wall_time_s']:.2f}"
    if w.get("shared_wall_time_s") is not None:
        text += (
            f" (+{w['shared_wall_time_s']:.1f} shared {w['shared_part']}, counted in "
            f"{w['shared_with']})"
        )
    return text


# ---------------------------------------------------------------- quantities
def _num(x):
    if isinstance(x, bool) or x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _compare(pv, value, error, paper) -> dict:
    """The verdict of one row: a number through :func:`analysis.verdict.check` (a bound
    as a one-sided check), a label by equality."""
    where = pv.where or "the paper"
    if value is None:
        reason = "not computed at these settings" + (f" ({pv.hint})" if pv.hint else "")
        return {"status": UNDETERMINED, "reason": reason}
    if pv.relation == "is":
        accepted = paper if isinstance(paper, tuple) else (paper,)
        if isinstance(value, str) and value == UNDETERMINED:
            return {"status": UNDETERMINED, "reason": "the run's regime is undetermined"}
        ok = any(value == a or (isinstance(a, str) and str(value) == a) for a in accepted)
        return {
            "status": AGREES if ok else DISAGREES,
            "reason": "" if ok else f"ours is {value!r}, the paper's {paper!r}",
        }
    v, e, ref = _num(value), _num(error), _num(paper)
    if pv.relation == "=":
        rec = check(
            pv.key if isinstance(pv.key, str) else pv.quantity,
            v if v is not None else value,
            ref,
            e,
            reference_error=pv.tolerance,
            units=pv.units,
            source=where,
        )
        return {"status": rec["status"], "reason": rec.get("reason", "")}
    if v is None or ref is None:
        return {"status": UNDETERMINED, "reason": f"not a number: {value!r} vs {paper!r}"}
    if e is None:
        return {"status": UNDETERMINED, "reason": "no error estimate of our value"}
    sign = 1.0 if pv.relation == ">" else -1.0
    # consistent with the bound if some value within our error satisfies it
    margin = sign * (v - ref) + e + pv.tolerance
    if margin >= 0:
        return {"status": AGREES, "reason": ""}
    return {
        "status": DISAGREES,
        "reason": f"ours {v:.4g} ± {e:.2g} is not {pv.relation} {ref:.4g} (± {pv.tolerance:g})",
    }


def quantity_rows(names, results: dict, scenes: dict | None = None, walls=None) -> list[dict]:
    """One row per quantity the paper reports (see :mod:`pde_granular.paper_values`),
    and one row for each scene for which the paper gives no number (its headline check,
    or its error estimate). Each row has the keys of :data:`QUANTITY_FIELDS`; the scene's
    wall time is on its first row only (so the column sums to the scenes' total)."""
    scenes = scenes if scenes is not None else load_all()
    walls = walls if walls is not None else scene_wall_times(names, results)
    rows: list[dict] = []
    for name in names:
        res = results.get(name)
        if res is None:
            continue
        sc = scenes.get(name)
        figure = getattr(sc, "figure", "") if sc else ""
        params = res.get("params", {})
        scene_rows = []
        for pv in paper_values_for(name):
            paper = pv.paper_value(params, res)
            if paper is None:
                continue  # the paper says nothing at these parameters
            value, error = ours(pv, params, res)
            verdict = _compare(pv, value, error, paper)
            status = verdict["status"]
            explanation = ""
            if status == DISAGREES:
                explanation = pv.explanation or _check_explanation(res, pv.key)
                if explanation:
                    status = EXPLAINED
            scene_rows.append(
                {
                    "scene": name,
                    "figure": figure,
                    "quantity": pv.label(params, res),
                    "key": pv.key if isinstance(pv.key, str) else "",
                    "units": pv.units,
                    "paper": list(paper) if isinstance(paper, tuple) else paper,
                    "paper_kind": pv.kind,
                    "paper_where": pv.where,
                    "relation": pv.relation,
                    "paper_tolerance": pv.tolerance,
                    "ours": value,
                    "error": error,
                    "status": status,
                    "checked_against": "the paper",
                    "reason": verdict.get("reason", ""),
                    "explanation": explanation,
                }
            )
        if not scene_rows:
            scene_rows.append(_headline_row(name, figure, res))
        w = walls.get(name) or {}
        for i, row in enumerate(scene_rows):
            row["wall_time_s"] = w.get("wall_time_s") if i == 0 else None
            row["shared_wall_time_s"] = w.get("shared_wall_time_s") if i == 0 else None
            row["shared_with"] = w.get("shared_with") if i == 0 else None
        rows.extend(scene_rows)
    return [to_jsonable(r) for r in rows]


def _check_explanation(res: dict, key) -> str:
    for rec in res.get("checks") or []:
        if rec.get("quantity") == key and rec.get("explanation"):
            return rec["explanation"]
    return ""


def _headline_row(name: str, figure: str, res: dict) -> dict:
    """The row of a scene for which the paper states no number: its first check (against
    an exact or independent reference), else its error estimate and what it is of."""
    checks = res.get("checks") or []
    status = _scene_status(res)
    status = {
        "disagrees (explained)": EXPLAINED,
        "no reference": UNDETERMINED,
    }.get(status, status)
    if checks:
        c = checks[0]
        more = f" (and {len(checks) - 1} more checks)" if len(checks) > 1 else ""
        explanation = ""
        if status == EXPLAINED:
            explanation = "; ".join(
                x.get("explanation", "") for x in checks if x.get("status") == DISAGREES
            )
        return {
            "scene": name,
            "figure": figure,
            "quantity": str(c.get("quantity")),
            "key": str(c.get("quantity")),
            "units": c.get("units", ""),
            "paper": None,
            "paper_kind": "none",
            "paper_where": "no number in the paper",
            "relation": "=",
            "paper_tolerance": None,
            "ours": c.get("value"),
            "error": c.get("error"),
            "status": status,
            "checked_against": (c.get("source") or "an independent reference") + more,
            "reason": c.get("reason", "") if status != AGREES else "",
            "explanation": explanation,
        }
    of = res.get("error_estimate_of") or res.get("error_note") or ""
    return {
        "scene": name,
        "figure": figure,
        "quantity": _clip(of, 90) if of else "error estimate",
        "key": "error_estimate",
        "units": "",
        "paper": None,
        "paper_kind": "none",
        "paper_where": "no number in the paper",
        "relation": "=",
        "paper_tolerance": None,
        "ours": None,
        "error": res.get("error_estimate"),
        "status": UNDETERMINED,
        "checked_against": "nothing: no reference",
        "reason": res.get("regime_reason", "") or "no exact or independent reference",
        "explanation": "",
    }


def write_quantities_csv(rows: list[dict], path) -> Path:
    """The quantities table as CSV (columns :data:`QUANTITY_FIELDS`; lists as JSON)."""
    path = Path(path)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(QUANTITY_FIELDS), extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(
                {
                    k: (json.dumps(v) if isinstance(v, (list, dict)) else ("" if v is None else v))
                    for k, v in r.items()
                }
            )
    return path


def _fmt(value, error=None) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool) or isinstance(value, str):
        text = str(value)
    elif isinstance(value, (int, float)):
        text = f"{value:.5g}"
    else:
        text = _short(value)
    e = _num(error)
    if e is not None:
        text += f" ± {e:.2g}"
    return text


def _paper_cell(row: dict) -> str:
    p = row["paper"]
    if p is None:
        return "—"
    rel = {"=": "", ">": "> ", "<": "< ", "is": ""}.get(row["relation"], "")
    if isinstance(p, list):
        text = " or ".join(map(str, p))
    elif isinstance(p, (int, float)) and not isinstance(p, bool):
        text = f"{p:.5g}"
        if row.get("paper_tolerance"):
            text = f"≈ {text} (± {row['paper_tolerance']:g})"
    else:
        text = str(p)
    if row["paper_kind"] == "formula":
        text += " (formula)"
    return rel + text


def _status_cell(row: dict) -> str:
    status = row["status"]
    if status == EXPLAINED:
        return f"[{EXPLAINED}](#{_deviation_anchor(row['scene'])})"
    return status


def _deviation_anchor(name: str) -> str:
    from .report_html import slug

    return slug(f"Deviations found in {name}")


def _quantity_table(rows: list[dict], *, scene_column: bool = True) -> list[str]:
    head = "| scene | figure | " if scene_column else "| "
    lines = [
        head + "quantity [units] | the paper | where in the paper | ours ± error | status | "
        "checked against | wall time (s) |",
        "|" + "---|" * (9 if scene_column else 7),
    ]
    for r in rows:
        q = r["quantity"] + (f" [{r['units']}]" if r["units"] else "")
        cells = [
            q,
            _paper_cell(r),
            r["paper_where"],
            _fmt(r["ours"], r["error"]),
            _status_cell(r),
            r["checked_against"],
            ""
            if r["wall_time_s"] is None
            else f"{r['wall_time_s']:.2f}"
            + (" (+shared)" if r.get("shared_wall_time_s") is not None else ""),
        ]
        if scene_column:
            cells = [f"[{r['scene']}](#{r['scene']})", r["figure"], *cells]
        lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
    return lines


# ---------------------------------------------------------------- work–precision
_WP_FIELDS = ("scheme", "solver", "resolution", "wall_s", "error", "reference")


def work_precision_section(name: str, res: dict, outdir) -> list[str]:
    """Markdown of a scene's work–precision data (``res["work_precision"]``): the plot of
    error against wall time per (scheme, solver), the Pareto-best setting per target
    error, and the CSV ``OUTDIR/<scene>/work_precision.csv`` beside it."""

    outdir = Path(outdir)
    rows = [r for r in res.get("work_precision") or [] if isinstance(r, dict)]
    figdir = outdir / name
    figdir.mkdir(parents=True, exist_ok=True)
    csv_path = figdir / "work_precision.csv"
    extra = sorted({k for r in rows for k in r} - set(_WP_FIELDS))
    with csv_path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=[*_WP_FIELDS, *extra], extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in (*_WP_FIELDS, *extra)})
    lines = [
        f"### Work–precision: {name}",
        "",
        f"{len(rows)} runs, each an actual run; error measured against: "
        + (
            "; ".join(sorted({str(r.get("reference", "")) for r in rows if r.get("reference")}))
            or "(not stated)"
        )
        + f". Data: [{name}/work_precision.csv]({name}/work_precision.csv).",
        "",
    ]
    # runs measured against different references measure different quantities: each
    # gets its own plot and Pareto table (ranking them together would compare errors of
    # different things)
    refs = list(dict.fromkeys(str(r.get("reference", "")) for r in rows)) or [""]
    for k, ref in enumerate(refs):
        group = [r for r in rows if str(r.get("reference", "")) == ref]
        if len(refs) > 1:
            lines += [f"#### Against {ref or '(no reference stated)'}", ""]
        lines += _work_precision_group(name, group, figdir, outdir, k)
    return lines


def _work_precision_group(name, rows, figdir, outdir, k) -> list[str]:
    """Plot, Pareto table and count of one group of work–precision runs (one reference);
    the k-th group's plot is ``work_precision.png`` (k = 0) or ``work_precision-<k+1>.png``."""
    from .plotting import best_per_target, pareto_front, plot_work_precision

    lines: list[str] = []
    png = None
    fname = "work_precision.png" if k == 0 else f"work_precision-{k + 1}.png"
    try:
        png = plot_work_precision(rows, figdir / fname, title=name)
    except Exception as err:  # noqa: BLE001 - a figure must not fail the report
        lines += [f"(work–precision plot failed: {err})", ""]
    if png is not None:
        lines += [f"![{name} work–precision]({Path(png).relative_to(outdir)})", ""]
    best = best_per_target(rows)
    if best:
        lines += [
            "Fastest setting per target error (Pareto-best):",
            "",
            "| target error | scheme | solver | resolution | wall time (s) | error |",
            "|---|---|---|---|---|---|",
        ]
        for b in best:
            r = b["row"]
            if r is None:
                lines.append(f"| {b['target']:.0e} | not reached | | | | |")
            else:
                lines.append(
                    f"| {b['target']:.0e} | {_cell(r.get('scheme', ''))} | "
                    f"{_cell(r.get('solver', ''))} | {_cell(_short(r.get('resolution')))} | "
                    f"{float(r['wall_s']):.3g} | {float(r['error']):.2e} |"
                )
        lines.append("")
    n_front = len(pareto_front(rows))
    skipped = len(rows) - sum(
        1 for r in rows if _num(r.get("wall_s")) and _num(r.get("error")) is not None
    )
    lines += [
        f"{n_front} of {len(rows)} runs are Pareto-best (no other run both faster and more "
        "accurate)"
        + (f"; {skipped} runs without a positive error or time are not drawn" if skipped else "")
        + ".",
        "",
    ]
    return lines


# ---------------------------------------------------------------- statuses and index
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
        ours_text = f"{_short(c.get('value'))} ± {_short(c.get('error'))}"
        if c.get("units"):
            ours_text += f" {c['units']}"
        ref = _short(c.get("reference"))
        if c.get("reference_error"):
            ref += f" ± {_short(c.get('reference_error'))}"
        status = c.get("status", "")
        why = c.get("explanation") or c.get("reason") or ""
        if c.get("explanation") and status == "disagrees":
            status = "disagrees (explained)"
        out.append(
            f"| {_cell(c.get('quantity'))} | {_cell(ours_text)} | {_cell(ref)} | "
            f"{_cell(c.get('source', ''))} | {_short(c.get('true_error'))} | "
            f"**{status}** | {_cell(why)} |"
        )
    return out


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _note_anchor(i: int) -> str:
    return f"paper-note-{i}"


def _rerun_command(name: str, sc, quick: bool) -> str:
    cmd = f"pde-granular run {name}{' --quick' if quick else ''} --outdir {name}"
    if sc is not None and sc.time_dependent:
        cmd += f" --out {name}/trajectory.h5"
    return cmd


def _write_index(outdir, scenes, names, results, failures, quick, summary, rows, walls, wp):
    from .runner import package_versions

    notes = load_notes()
    titles = note_titles(notes)
    versions = ", ".join(f"{k} {v}" for k, v in package_versions().items())
    total = summary["total_wall_time_s"]
    counts: dict = {}
    for r in rows:
        counts[r["status"]] = counts.get(r["status"], 0) + 1
    lines = [
        "# pde-granular — reproduction of Aranson & Tsimring, PRE 65, 061303 (2002)",
        "",
        f"Mode: **{'quick' if quick else 'full (paper resolution)'}**; "
        f"{len(results)} scenes ran, {len(failures)} failed; wall time: scenes "
        f"{summary['scenes_wall_time_s']:.0f} s (shared work counted once), coverage "
        f"{summary['coverage_wall_time_s']:.0f} s, total {total:.0f} s; "
        f"generated {time.strftime('%Y-%m-%d %H:%M %Z')} with {versions}.",
        "",
        "Regenerate with `pde-granular reproduce"
        + (" --quick" if quick else "")
        + f" --outdir {outdir.name}`. Numbers are ours unless marked as the paper's; "
        "*error* is each scene's own estimate of every numerical error it makes (grid, "
        "time step, run length), in the units of the quantity.",
        "",
        "*status* of a quantity: `agrees` when our value and the paper's are equal within "
        "our error plus the paper's own reading error (a number written '≈ 0.35' carries "
        "±0.01, a window edge '2.6 < W' ±0.05, a formula none) or satisfy the paper's bound; "
        "`disagrees` otherwise; `explained` when the package knows why (the link leads to "
        "the explanation); `undetermined` when a run could not decide or the quantity was "
        "not computed. Where the paper gives no number, the row shows the scene's first "
        "check against an exact or independent reference.",
        "",
        "## Quantities",
        "",
        f"{len(rows)} quantities: "
        + ", ".join(f"{n} {k}" for k, n in sorted(counts.items()))
        + ". The same table: `summary.csv`, and `summary.json` (`quantities`).",
        "",
        *_quantity_table(rows),
        "",
        "## Scenes",
        "",
        "| scene | paper | the paper reports | status | wall time (s) |",
        "|---|---|---|---|---|",
    ]
    for name in names:
        sc = scenes.get(name)
        if name in results:
            res = results[name]
            lines.append(
                f"| [{name}](#{name}) | {_cell(sc.figure)} | {_cell(_clip(sc.paper, 90))} | "
                f"{_scene_status(res)} | {_cell(_wall_cell(walls.get(name)))} |"
            )
        else:
            lines.append(
                f"| {name} | {_cell(sc.figure if sc else '')} | **FAILED**: "
                f"{_cell(_clip(failures.get(name, ''), 120))} | | |"
            )
    lines += [
        "",
        "Wall time is each scene's own, measured around the scene call (its checks and "
        "figures included). Work one scene reuses from another (the Couette W sweep of "
        "couette-bifurcation and couette-stress) is counted once, in the scene that did "
        "it, and marked `+shared` where it is reused.",
        "",
    ]
    cov_rows = summary.get("coverage")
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
    used_notes: set = set()
    for name in names:
        sc = scenes.get(name)
        if sc is None:
            continue
        lines += [f"## {name}", "", f"{sc.description}", ""]
        if sc.caption:
            lines += [f"**Paper, {sc.figure}:** {sc.caption}", ""]
        if sc.paper:
            lines += [f"**The paper reports:** {sc.paper}", ""]
        scene_rows = [r for r in rows if r["scene"] == name]
        if name in failures:
            lines += [f"**FAILED:** `{failures[name]}` (traceback in `{name}.error.txt`)", ""]
        else:
            res = results[name]
            for fig in res.get("figures", []):
                lines.append(f"![{name}]({fig})")
            if res.get("figures"):
                lines.append("")
            if scene_rows:
                lines += ["**Quantities:**", "", *_quantity_table(scene_rows, scene_column=False)]
                lines.append("")
            if res.get("checks"):
                lines += [
                    f"**Verdicts** against exact or independent references (status: "
                    f"{_scene_status(res)}):",
                    "",
                    "| quantity | ours ± estimate | reference | source | |difference| | "
                    "status | explanation / reason |",
                    "|---|---|---|---|---|---|---|",
                ]
                lines += _check_rows(res)
                lines.append("")
            if res.get("regime"):
                lines += [f"**Regime:** {res['regime']} — {res.get('regime_reason', '')}", ""]
            if name in wp:
                lines += wp[name]
            lines += [
                "All numbers of the result:",
                "",
                "| quantity | ours | reference | difference |",
                "|---|---|---|---|",
            ]
            for row in _rows(res):
                lines.append("| " + " | ".join(_cell(c) for c in row) + " |")
            lines += [
                "",
                f"Wall time: {_wall_cell(walls.get(name))} s. Parameters: "
                f"`{json.dumps(res.get('params', {}))}`.",
                "",
                f"Rerun: `{_rerun_command(name, sc, quick)}`",
                "",
            ]
            if res.get("trajectory"):
                lines += [
                    f"Trajectory: `{res['trajectory']}` (`pde-granular show|plot|resume`; "
                    "in Python `pde_granular.open_run(path).to_xarray()`)",
                    "",
                ]
        items = [i for i in notes_for_scene(sc) if i in notes]
        if items:
            used_notes.update(items)
            lines += ["**Corrections to the paper used here** (`docs/paper-notes.md`):", ""]
            lines += [
                f"- [paper note {i}](#{_note_anchor(i)}): {titles[i]} "
                f"(`docs/paper-notes.md#note-{i}`)"
                for i in items
            ]
            lines.append("")
        devs = list(DEVIATIONS.get(name, ()))
        explained = [r for r in scene_rows if r["status"] == EXPLAINED and r["explanation"]]
        if devs or explained:
            lines += [f"### Deviations found in {name}", ""]
            seen = set()
            for r in explained:
                if r["explanation"] in seen:
                    continue
                seen.add(r["explanation"])
                lines.append(f"- {r['quantity']}: {r['explanation']}")
            for text, where in devs:
                if text not in seen:
                    lines.append(f"- {text} (measured in `{where}`)")
            lines.append("")
    if notes:
        lines += [
            "## Corrections to the paper",
            "",
            "The items of `docs/paper-notes.md` (typos and errors of the paper, each "
            "checked independently from the model equations, and what this project found); "
            "each scene's section lists those it relies on.",
            "",
        ]
        for i in sorted(notes):
            lines += [f"### Paper note {i}", "", f"{notes[i]} (`docs/paper-notes.md#note-{i}`)", ""]
    (outdir / "index.md").write_text("\n".join(lines))


def _clip(text: str, n: int) -> str:
    text = str(text or "")
    return text if len(text) <= n else text[: n - 1] + "…"
