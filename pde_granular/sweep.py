"""Parameter sweeps of a scene on Dask (``pde-granular sweep``).

    pde-granular sweep SCENE --grid delta=0.6:1.2:7 --grid h0=2:4:3 [--set key=value ...]
                       [--scheduler tcp://host:8786] [--workers N] [--continuation]
                       [--back] [--quick] [--out DIR] [--import MODULE ...]

* ``--grid key=start:stop:num`` (``numpy.linspace``; start > stop sweeps downwards) or
  ``key=v1,v2,...``; several grids form their Cartesian product (first key outermost).
* Independent points run in parallel on a Dask cluster: a ``LocalCluster`` (processes,
  one thread each, at most 2 workers by default) or ``--scheduler ADDRESS`` of a running
  dask-distributed scheduler (workers must have pde-granular installed).
* ``--continuation`` (``--back``: there and back again, for hysteresis loops) runs the
  points in order, each starting from the final state of the
  previous one (hysteresis, bifurcation diagrams). The scene receives it as
  ``ctx.initial_state_path`` (a stored trajectory; its last frame) and honours it by
  ``state = runner.initial_state_or(ctx, default_state)``. Each point's trajectory is
  stored (``ctx.out``); the result records ``continued_from`` and whether the scene
  actually started from that state (``continued``).
* Every point writes ``DIR/points/<id>.json`` (and ``<id>.h5``) as soon as it finishes; a
  failed point is recorded with its error and does not stop the others. Restarting the
  same command skips points already done (failed points are retried). A point is keyed
  by its *fully resolved* parameters (defaults, ``--quick`` settings, ``--set`` and the
  grid values) and, in a continuation, by the key of the point it starts from: a point
  computed with ``--quick`` is never reused by a run without it.
* All text is UTF-8 and all JSON strict (non-finite numbers are ``null``, listed under
  ``"nonfinite"``); the tables are written to temporary files and renamed, so a failure
  leaves no ``*.tmp`` behind.
* Gathered results: ``DIR/sweep.csv`` and ``DIR/sweep.json`` (one row per point:
  parameters, scalar results, status, wall time) and ``DIR/sweep.h5`` (the table plus
  every point's trajectory under ``points/<id>``).
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from .errors import ParameterError
from .parallel import _client, parallel_map

__all__ = [
    "parse_grid",
    "grid_points",
    "run_sweep",
    "run_point",
    "point_id",
    "point_key",
    "parallel_map",
]


def parse_grid(text: str) -> tuple[str, list]:
    """``key=start:stop:num`` or ``key=v1,v2,...`` → (key, values)."""
    if "=" not in text:
        raise ParameterError(f"--grid expects key=start:stop:num or key=v1,v2,..., got {text!r}")
    key, spec = (s.strip() for s in text.split("=", 1))
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            start, stop, num = float(parts[0]), float(parts[1]), int(parts[2])
            if not (math.isfinite(start) and math.isfinite(stop)):
                raise ParameterError(f"--grid {key}: start and stop must be finite, got {spec!r}")
            values = [float(v) for v in np.linspace(start, stop, max(num, 0))]
        else:
            values = [_number(v) for v in spec.split(",") if v.strip()]
            bad = [v for v in values if isinstance(v, float) and not math.isfinite(v)]
            if bad:
                raise ParameterError(f"--grid {key}: values must be finite, got {bad}")
    except ValueError as err:
        if isinstance(err, ParameterError):
            raise
        raise ParameterError(
            f"--grid {key}: cannot parse {spec!r} (use start:stop:num or a comma-separated list)"
        ) from None
    if not values:
        raise ParameterError(f"--grid {key}: no values (the number of points must be >= 1)")
    return key, values


def _number(text: str):
    text = text.strip()
    try:
        return int(text)
    except ValueError:
        try:
            return float(text)
        except ValueError:
            return text


def grid_points(
    scene_name: str, grids: list[tuple[str, list]], fixed: dict | None = None
) -> list[dict]:
    """Cartesian product of the grids as override dicts (validated against the scene)."""
    from .scenes import get_scene

    sc = get_scene(scene_name)
    keys = [k for k, _ in grids]
    if len(set(keys)) != len(keys):
        raise ParameterError(f"--grid: a parameter appears twice: {keys}")
    points = []
    for combo in itertools.product(*(vals for _, vals in grids)):
        over = dict(fixed or {})
        for key, value in zip(keys, combo):
            default = sc.defaults.get(key)
            if (
                isinstance(default, int)
                and not isinstance(default, bool)
                and float(value).is_integer()
            ):
                value = int(value)
            over[key] = value
        sc.resolve(over)  # raises ParameterError naming unknown/ill-typed parameters
        points.append(over)
    return points


def point_key(scene_name: str, resolved: dict, previous: str | None = None) -> str:
    """Digest of what a point computes: the scene, its fully resolved parameters and (in
    a continuation) the key of the point whose final state it starts from."""
    from .serialization import dumps_json

    text = dumps_json({"scene": scene_name, "params": resolved, "from": previous}, sort_keys=True)
    return hashlib.sha1(text.encode("utf-8")).hexdigest()


def point_id(index: int, key) -> str:
    """File name of a point: its index and the first 8 digits of its key (a
    :func:`point_key`, or any JSON-able description of the point)."""
    if not isinstance(key, str):
        key = hashlib.sha1(json.dumps(key, sort_keys=True, default=str).encode("utf-8")).hexdigest()
    return f"p{index:04d}-{key[:8]}"


def _write_json(path: Path, obj) -> None:
    from .serialization import dumps_json

    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        tmp.write_text(dumps_json(obj, indent=1, ensure_ascii=False), encoding="utf-8")
        os.replace(tmp, path)  # atomic: a killed sweep never leaves a half-written record
    finally:
        tmp.unlink(missing_ok=True)


def run_point(
    scene_name: str,
    overrides: dict,
    outdir: str,
    pid: str,
    *,
    quick: bool = False,
    imports=(),
    sys_path=(),
    previous=None,
    figures: bool = False,
    param_key: str | None = None,
) -> dict:
    """Run one sweep point (in a Dask worker); never raises: failures are recorded.

    `previous`: for continuation, the record of the previous point (or a path): its final
    state is this point's initial state.
    """
    for p in sys_path:
        if p not in sys.path:
            sys.path.append(p)
    import importlib

    from .scenes.registry import RunContext, run_scene_recorded

    outdir = Path(outdir)
    pdir = outdir / "points"
    pdir.mkdir(parents=True, exist_ok=True)
    h5 = pdir / f"{pid}.h5"
    record = {
        "id": pid,
        "scene": scene_name,
        "overrides": overrides,
        "status": "running",
        "key": param_key,
        "quick": bool(quick),
    }
    t0 = time.perf_counter()
    try:
        for mod in imports:
            importlib.import_module(mod)
        ctx = RunContext(outdir=(pdir / pid) if figures else None, out=h5, quiet=True)
        start_path = None
        if isinstance(previous, dict):
            start_path = previous.get("final_state_path") or previous.get("continued_from")
        elif previous:
            start_path = str(previous)
        if start_path:
            ctx.initial_state_path = start_path  # RunContext field proposed to the registry
            record["continued_from"] = start_path
        result = run_scene_recorded(scene_name, overrides, ctx, quick=quick)
        record.update(status="ok", result=result)
        if h5.is_file():
            record["final_state_path"] = str(h5)
            if start_path:
                record["continued"] = _starts_from(h5, start_path)
        elif start_path:  # nothing stored: pass the previous state on
            record["continued"] = False
    except BaseException as err:  # noqa: BLE001 - a failed point must not lose the others
        record.update(
            status="failed", error=f"{type(err).__name__}: {err}", traceback=traceback.format_exc()
        )
        if start_path := record.get("continued_from"):
            record["final_state_path"] = start_path  # the next point starts from the last good one
        if isinstance(err, KeyboardInterrupt):
            raise
    record["wall_time_s"] = time.perf_counter() - t0
    from .serialization import to_jsonable

    record = to_jsonable(record)
    _write_json(pdir / f"{pid}.json", record)
    return record


def _starts_from(h5, start_path) -> bool:
    """Whether the first stored frame of `h5` equals the last frame of `start_path`."""
    from .storage import open_trajectory

    try:
        a, b = open_trajectory(h5), open_trajectory(start_path)
        first, last = np.asarray(a.data[0]), np.asarray(b.data[len(b) - 1])
        a.close(), b.close()
        return bool(first.shape == last.shape and np.allclose(first, last, rtol=0, atol=1e-14))
    except Exception:  # noqa: BLE001
        return False


def _load_done(pdir: Path, pid: str, key: str):
    """The record of a finished point computed with exactly the parameters of `key`."""
    path = pdir / f"{pid}.json"
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError):
        return None
    if rec.get("status") == "ok" and rec.get("key") == key:
        return rec
    return None


def run_sweep(
    scene_name: str,
    grids,
    outdir,
    *,
    fixed: dict | None = None,
    scheduler=None,
    n_workers=None,
    continuation: bool = False,
    back: bool = False,
    quick: bool = False,
    imports=(),
    figures: bool = False,
    quiet: bool = True,
    client=None,
) -> dict:
    """Run the sweep; return ``{"points": n, "ran": k, "skipped": s, "failed": [...],
    "csv": path, "json": path, "h5": path, "rows": [...]}``.

    `back`: a continuation sweep that returns from the last point to the first (the
    points of the way back are separate rows: hysteresis loops)."""
    import importlib

    for mod in imports:
        importlib.import_module(mod)
    grids = [parse_grid(g) if isinstance(g, str) else g for g in grids]
    points = grid_points(scene_name, grids, fixed)
    if back:
        continuation = True
        points = points + points[-2::-1]
    from .scenes import get_scene

    sc = get_scene(scene_name)
    outdir = Path(outdir)
    pdir = outdir / "points"
    pdir.mkdir(parents=True, exist_ok=True)
    keys, prev = [], None
    for over in points:  # keyed by the resolved parameters (and the chain, in a continuation)
        keys.append(
            point_key(scene_name, sc.resolve(over, quick=quick), prev if continuation else None)
        )
        prev = keys[-1]
    ids = [point_id(i, k) for i, k in enumerate(keys)]
    key_of = dict(zip(ids, keys))
    overrides_of = dict(zip(ids, points))
    records: dict[str, dict] = {}
    todo = []
    for pid, over in zip(ids, points):
        rec = _load_done(pdir, pid, key_of[pid])
        if rec is not None:
            records[pid] = rec
        else:
            todo.append((pid, over))
    _write_json(
        outdir / "sweep_spec.json",
        {
            "scene": scene_name,
            "grids": grids,
            "fixed": fixed or {},
            "continuation": continuation,
            "back": back,
            "quick": quick,
            "points": overrides_of,
        },
    )
    skipped = len(records)
    if not quiet:
        print(
            f"[sweep] {scene_name}: {len(points)} points, {skipped} already done, "
            f"{len(todo)} to run{' in order (continuation)' if continuation else ''}",
            flush=True,
        )
    common = dict(quick=quick, imports=tuple(imports), sys_path=tuple(sys.path), figures=figures)
    if todo:
        own = client is None
        cluster = None
        if own:
            client, cluster = _client(scheduler, n_workers)
        try:
            from dask.distributed import as_completed

            futures = {}
            if continuation:
                prev = None
                for pid, over in zip(ids, points):
                    if pid in records:
                        prev = records[pid]
                        continue
                    fut = client.submit(
                        run_point,
                        scene_name,
                        over,
                        str(outdir),
                        pid,
                        previous=prev,
                        pure=False,
                        key=f"sweep-{pid}-{time.time_ns()}",
                        param_key=key_of[pid],
                        **common,
                    )
                    futures[fut] = pid
                    prev = fut
            else:
                for pid, over in todo:
                    fut = client.submit(
                        run_point,
                        scene_name,
                        over,
                        str(outdir),
                        pid,
                        pure=False,
                        key=f"sweep-{pid}-{time.time_ns()}",
                        param_key=key_of[pid],
                        **common,
                    )
                    futures[fut] = pid
            for fut in as_completed(list(futures)):
                pid = futures[fut]
                try:
                    rec = fut.result()
                except Exception as err:  # worker died etc.
                    rec = {
                        "id": pid,
                        "scene": scene_name,
                        "status": "failed",
                        "overrides": overrides_of[pid],
                        "key": key_of[pid],
                        "error": f"{type(err).__name__}: {err}",
                    }
                    _write_json(pdir / f"{pid}.json", rec)
                records[pid] = rec
                if not quiet:
                    msg = (
                        rec.get("error", "")
                        if rec["status"] != "ok"
                        else f"{rec.get('wall_time_s', math.nan):.1f} s"
                    )
                    print(f"[sweep] {pid} {rec['overrides']}: {rec['status']} {msg}", flush=True)
        finally:
            if own:
                client.close()
                if cluster is not None:
                    cluster.close()
    rows = [_row(records[pid], points[i]) for i, pid in enumerate(ids) if pid in records]
    paths = _write_outputs(outdir, scene_name, ids, records, rows)
    failed = [
        {"id": pid, "overrides": records[pid].get("overrides"), "error": records[pid].get("error")}
        for pid in ids
        if pid in records and records[pid]["status"] != "ok"
    ]
    if not quiet:
        print(
            f"[sweep] wrote {paths['csv']}, {paths['h5']} ({len(points) - len(failed)} ok, "
            f"{len(failed)} failed)",
            flush=True,
        )
    return {
        "points": len(points),
        "ran": len(todo),
        "skipped": skipped,
        "failed": failed,
        "rows": rows,
        **paths,
    }


def _row(rec: dict, over: dict) -> dict:
    res = rec.get("result") or {}
    params = res.get("params") or {}
    row = {
        "id": rec["id"],
        **{k: params.get(k, v) for k, v in over.items()},
        "status": rec["status"],
    }
    for key, value in res.items():
        if key in ("scene", "params") or key in over:
            continue
        # "status" is the point's (ok/failed); the scene's verdict goes to "scene_status"
        row["scene_status" if key == "status" else key] = value
    if "continued" in rec:
        row["continued"] = rec["continued"]
    if rec["status"] != "ok":
        row["error"] = rec.get("error")
    row.setdefault("wall_time_s", rec.get("wall_time_s"))
    return row


def _write_outputs(outdir: Path, scene_name: str, ids, records, rows) -> dict:
    import h5py

    _write_json(outdir / "sweep.json", {"scene": scene_name, "rows": rows})
    scalar_keys: list[str] = []
    for row in rows:
        for k, v in row.items():
            if k not in scalar_keys and not isinstance(v, (list, dict)):
                scalar_keys.append(k)
    from .serialization import dumps_json

    csv_path = outdir / "sweep.csv"
    tmp_csv = outdir / "sweep.csv.tmp"
    try:
        with open(tmp_csv, "w", newline="", encoding="utf-8") as fh:
            w = csv.DictWriter(fh, fieldnames=scalar_keys, extrasaction="ignore")
            w.writeheader()
            for row in rows:
                w.writerow({k: "" if row.get(k) is None else row.get(k) for k in scalar_keys})
        os.replace(tmp_csv, csv_path)
    finally:
        tmp_csv.unlink(missing_ok=True)
    h5_path = outdir / "sweep.h5"
    tmp = outdir / "sweep.h5.tmp"
    text = h5py.string_dtype("utf-8")
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["scene"] = dumps_json(scene_name)
            f.attrs["rows"] = dumps_json(rows)
            tab = f.create_group("table")
            for k in scalar_keys:
                vals = [row.get(k) for row in rows]
                if all(isinstance(v, (int, float, bool)) or v is None for v in vals):
                    tab.create_dataset(
                        k, data=np.array([np.nan if v is None else float(v) for v in vals])
                    )
                else:  # UTF-8 strings ("−", "δ", … in notes)
                    tab.create_dataset(
                        k, data=["" if v is None else str(v) for v in vals], dtype=text
                    )
            pts = f.create_group("points")
            for pid in ids:
                rec = records.get(pid)
                if rec is None:
                    continue
                g = pts.create_group(pid)
                g.attrs["record"] = dumps_json({k: v for k, v in rec.items() if k != "traceback"})
                src = outdir / "points" / f"{pid}.h5"
                if src.is_file():
                    try:
                        with h5py.File(src, "r") as s:
                            for name in s:
                                s.copy(name, g)
                            for k, v in s.attrs.items():
                                g.attrs[k] = v
                    except OSError as err:
                        g.attrs["copy_error"] = str(err)
        os.replace(tmp, h5_path)
    finally:
        tmp.unlink(missing_ok=True)
    return {"csv": str(csv_path), "json": str(outdir / "sweep.json"), "h5": str(h5_path)}
