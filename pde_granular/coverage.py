"""The coverage check: do the error estimates bound the true errors?

Every scene with an exact or independent reference declares coverage points
(``@scene(..., coverage=[CoveragePoint(...), ...])``, at least three, including the
extreme parameters of its model). At each point the scene runs and every verdict it
returns (``result["checks"]``, :mod:`pde_granular.analysis.verdict`) must satisfy

    |true error| ≤ estimate + reference error      (the estimate is a bound)
    estimate ≤ 10 × |true error| + floor            (and not a uselessly wide one)

where ``floor`` (the larger of the point's and the check's own) covers round-off. A
check that is ``undetermined`` at a coverage point fails: the point must be chosen where
the scene can decide. A ``disagrees`` with an explanation (the reference is a different
quantity, e.g. the α → 0 line beside a run at finite α) is listed as explained and not
counted. ``pde-granular coverage`` prints the table; the reproduction report
and ``tests/test_coverage.py`` use the same functions.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

from .scenes import load_all
from .scenes.registry import CoveragePoint, RunContext, run_scene

__all__ = [
    "coverage_points",
    "run_point",
    "judge",
    "coverage_table",
    "format_table",
    "write_table",
    "UPPER_FACTOR",
]

#: the estimate may be at most this many times the true error (plus the floor)
UPPER_FACTOR = 10.0


def coverage_points(*, slow: bool | None = False, only=None) -> list[tuple[str, CoveragePoint]]:
    """(scene name, point) pairs; `slow`: False = fast points only, True = slow only,
    None = all."""
    scenes = load_all()
    out = []
    for name in sorted(scenes):
        if only and name not in only:
            continue
        for point in scenes[name].coverage:
            if slow is None or point.slow == slow:
                out.append((name, point))
    return out


def point_id(name: str, point: CoveragePoint) -> str:
    label = point.label or ",".join(f"{k}={v}" for k, v in point.params.items())
    return f"{name}[{label}]"


def judge(rec: dict, floor: float = 0.0) -> tuple[bool, float | None, str]:
    """(passed, estimate / true error, reason) for one verdict record."""
    floor = max(floor, float(rec.get("floor") or 0.0))
    if rec.get("status") == "disagrees" and rec.get("explanation"):
        # the reference is not the scene's quantity (e.g. the α → 0 line beside a run at
        # finite α): not a test of the estimate; listed as explained
        true, est = rec.get("true_error"), rec.get("error")
        ratio = float(est) / float(true) if true and est is not None else None
        return True, ratio, f"explained: {rec['explanation']}"
    if rec.get("status") == "undetermined" or rec.get("true_error") is None:
        return False, None, f"undetermined: {rec.get('reason', '')}"
    true, est = float(rec["true_error"]), float(rec["error"])
    ref_err = float(rec.get("reference_error") or 0.0)
    ratio = est / true if true > 0 else math.inf
    if true > est + ref_err:
        return (
            False,
            ratio,
            f"true error {true:.3g} exceeds the estimate {est:.3g} (+{ref_err:.3g})",
        )
    if est > UPPER_FACTOR * true + floor:
        return (
            False,
            ratio,
            (f"estimate {est:.3g} > {UPPER_FACTOR:g} × true error {true:.3g} + floor {floor:.3g}"),
        )
    return True, ratio, ""


def run_point(name: str, point: CoveragePoint) -> list[dict]:
    """Run one coverage point; one row per verdict of the result."""
    t0 = time.perf_counter()
    res = run_scene(name, dict(point.params), RunContext(quiet=True), quick=point.quick)
    wall = time.perf_counter() - t0
    rows = []
    checks = res.get("checks") or []
    if not checks:
        return [
            {
                "scene": name,
                "point": point_id(name, point),
                "quantity": "—",
                "passed": False,
                "reason": "the scene returned no checks",
                "wall_time_s": wall,
            }
        ]
    for rec in checks:
        ok, ratio, reason = judge(rec, point.floor)
        rows.append(
            {
                "scene": name,
                "point": point_id(name, point),
                "params": point.params,
                "quantity": rec["quantity"],
                "units": rec.get("units", ""),
                "value": rec.get("value"),
                "reference": rec.get("reference"),
                "source": rec.get("source", ""),
                "estimate": rec.get("error"),
                "true_error": rec.get("true_error"),
                "ratio": ratio,
                "floor": max(point.floor, float(rec.get("floor") or 0.0)),
                "status": rec.get("status"),
                "passed": ok,
                "reason": reason,
                "wall_time_s": wall,
            }
        )
    return rows


def _run_point_safe(name, point) -> list[dict]:
    try:
        return run_point(name, point)
    except Exception as err:  # noqa: BLE001 - one failing point must not hide the others
        return [
            {
                "scene": name,
                "point": point_id(name, point),
                "quantity": "—",
                "passed": False,
                "reason": f"{type(err).__name__}: {err}",
            }
        ]


def coverage_table(
    *, slow: bool | None = False, only=None, progress=None, jobs: int = 1
) -> list[dict]:
    """Run every coverage point (a failing run is a failed row, not an exception); with
    `jobs` > 1 in that many spawned worker processes (rows in the same order)."""
    points = list(coverage_points(slow=slow, only=only))
    if jobs <= 1 or len(points) <= 1:
        rows = []
        for name, point in points:
            if progress:
                progress(point_id(name, point))
            rows += _run_point_safe(name, point)
        return rows
    from .parallel import process_pool

    with process_pool(jobs) as pool:
        futures = [pool.submit(_run_point_safe, name, point) for name, point in points]
        rows = []
        for (name, point), fut in zip(points, futures):
            if progress:
                progress(point_id(name, point))
            rows += fut.result()
        return rows


def _g(x, fmt=".3g"):
    if x is None:
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "∞"
    return format(x, fmt) if isinstance(x, (int, float)) else str(x)


def format_table(rows: list[dict]) -> str:
    """The coverage table as Markdown."""
    lines = [
        "| point | quantity | ours | reference | estimate | true error | estimate / true | passed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        reason = r.get("reason", "")
        if r.get("passed"):
            ok = "explained" if reason.startswith("explained") else "yes"
        else:
            ok = f"**no**: {reason}"
        lines.append(
            f"| {r['point']} | {r['quantity']} | {_g(r.get('value'), '.6g')} | "
            f"{_g(r.get('reference'), '.6g')} | {_g(r.get('estimate'))} | "
            f"{_g(r.get('true_error'))} | {_g(r.get('ratio'), '.2f')} | {ok} |"
        )
    return "\n".join(lines)


def write_table(rows: list[dict], outdir: Path) -> tuple[Path, Path]:
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    clean = json.loads(json.dumps(rows, default=str).replace("Infinity", "null"))
    js = outdir / "coverage.json"
    js.write_text(json.dumps(clean, indent=1, allow_nan=False))
    md = outdir / "coverage.md"
    md.write_text("# Coverage of the error estimates\n\n" + format_table(rows) + "\n")
    return js, md
