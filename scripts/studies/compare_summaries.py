"""Compare two ``summary.json`` files of ``pde-granular reproduce`` number by number.

    python scripts/studies/compare_summaries.py A.json B.json [--rtol 1e-9] [--atol 1e-12]

Walks both files together (dicts by key, lists by index) and prints every difference
beyond round-off: a number with |a − b| > atol + rtol·max(|a|, |b|), a string, bool or
null that differs, a key or list entry present in one file only, a type that differs.
Numbers written inside strings (e.g. an ``error_estimate_of`` sentence) are compared
with the same tolerance. What is not a result is skipped: wall times, timestamps,
versions, file paths, figure lists. Exit status 0 when the files agree, 1 when they
differ, 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys

#: keys whose values are not results of the computation (skipped wherever they occur)
IGNORED_KEYS = {
    "created",
    "versions",
    "version",
    "trajectory",
    "figures",
    "figure_errors",
    "branch_file",
    "orbit_branch_file",
    "outdir",
    "path",
    "file",
    "files",
    "png",
}
_IGNORED_PATTERNS = (
    re.compile(r"wall_time"),  # wall_time_s, total_wall_time_s, sweep_wall_time_s, ...
    re.compile(r"(^|_)wall_s$"),
    re.compile(r"(^|_)(elapsed|timestamp|hostname)(_|$)"),
    re.compile(r"_(file|path|dir)$"),
)
_NUMBER = re.compile(r"[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")


def ignored(key: str) -> bool:
    """Whether a key names something that is not a result (time, version, path)."""
    return key in IGNORED_KEYS or any(p.search(key) for p in _IGNORED_PATTERNS)


def _close(a: float, b: float, rtol: float, atol: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= atol + rtol * max(abs(a), abs(b))


def _strings_agree(a: str, b: str, rtol: float, atol: float) -> bool:
    if a == b:
        return True
    if _NUMBER.sub("#", a) != _NUMBER.sub("#", b):
        return False
    na, nb = _NUMBER.findall(a), _NUMBER.findall(b)
    return all(_close(float(x), float(y), rtol, atol) for x, y in zip(na, nb))


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def compare(a, b, *, rtol: float = 1e-9, atol: float = 1e-12, path: str = "") -> list[str]:
    """The differences between `a` and `b` beyond round-off, one line each."""
    out: list[str] = []
    where = path or "(top)"
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            if ignored(str(key)):
                continue
            sub = f"{path}.{key}" if path else str(key)
            if key not in b:
                out.append(f"{sub}: only in A ({_short(a[key])})")
            elif key not in a:
                out.append(f"{sub}: only in B ({_short(b[key])})")
            else:
                out.extend(compare(a[key], b[key], rtol=rtol, atol=atol, path=sub))
        return out
    if isinstance(a, list) and isinstance(b, list):
        for i, (x, y) in enumerate(zip(a, b)):
            out.extend(compare(x, y, rtol=rtol, atol=atol, path=f"{path}[{i}]"))
        if len(a) != len(b):
            out.append(f"{where}: {len(a)} entries in A, {len(b)} in B")
        return out
    if _is_number(a) and _is_number(b):
        if not _close(float(a), float(b), rtol, atol):
            diff = abs(float(a) - float(b))
            rel = diff / max(abs(float(a)), abs(float(b)))
            out.append(f"{where}: {a!r} vs {b!r} (|Δ| = {diff:.3g}, relative {rel:.3g})")
        return out
    if isinstance(a, str) and isinstance(b, str):
        if not _strings_agree(a, b, rtol, atol):
            out.append(f"{where}: {_short(a)} vs {_short(b)}")
        return out
    if type(a) is not type(b) or a != b:
        out.append(f"{where}: {_short(a)} vs {_short(b)}")
    return out


def _short(v, n: int = 80) -> str:
    text = json.dumps(v) if not isinstance(v, str) else repr(v)
    return text if len(text) <= n else text[: n - 1] + "…"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("a", help="summary.json A")
    ap.add_argument("b", help="summary.json B")
    ap.add_argument("--rtol", type=float, default=1e-9, help="relative tolerance (1e-9)")
    ap.add_argument("--atol", type=float, default=1e-12, help="absolute tolerance (1e-12)")
    args = ap.parse_args(argv)
    if not (args.rtol >= 0 and args.atol >= 0):
        print("compare_summaries: --rtol and --atol must be >= 0", file=sys.stderr)
        return 2
    try:
        with open(args.a) as fa, open(args.b) as fb:
            a, b = json.load(fa), json.load(fb)
    except (OSError, ValueError) as err:
        print(f"compare_summaries: {err}", file=sys.stderr)
        return 2
    diffs = compare(a, b, rtol=args.rtol, atol=args.atol)
    for line in diffs:
        print(line)
    print(
        f"{len(diffs)} difference(s) beyond rtol={args.rtol:g}, atol={args.atol:g}"
        if diffs
        else f"no difference beyond rtol={args.rtol:g}, atol={args.atol:g}"
    )
    return 1 if diffs else 0


if __name__ == "__main__":
    sys.exit(main())
