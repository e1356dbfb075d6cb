"""Pictures of stored and running simulations.

* :func:`plot_trajectory` (``pde-granular plot FILE.h5``): kymographs (space–time plots
  like the paper's Fig. aval_fl) for 1D runs, snapshots for 2D runs, time series for
  uniform fields (the scalar ODE variables) and for stored tracker data.
* :func:`style` — the package's one matplotlib style (fonts, sizes, dpi, grid), applied
  by ``RunContext.save_figure`` to every scene's figure and by the report's own figures;
  :func:`tight_layout` lays a figure out without warnings.
* :func:`plot_work_precision`: error against wall time per (scheme, solver), log-log.
* :class:`LivePlotTracker` (``--live``, ``--movie``): a py-pde tracker that updates the
  run's natural picture (1D: profile and kymograph so far; 2D: snapshot). Interactive
  when a display exists, otherwise PNG frames; an mp4 is assembled with ffmpeg when it
  is installed (a clear message says where the frames are when it is not).
"""

from __future__ import annotations

import contextlib
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np

from pde_granular.trackers.live_plot import _pyplot

__all__ = [
    "plot_trajectory",
    "plot_sweep",
    "plot_work_precision",
    "field_labels",
    "style",
    "tight_layout",
    "STYLE",
]

#: the package's matplotlib style (rcParams): one font family and size scale for every
#: figure, a light grid, colour-blind-safe default colours, 150 dpi when saved
STYLE = {
    "font.family": "DejaVu Sans",
    "font.size": 9.0,
    "axes.titlesize": 9.5,
    "axes.labelsize": 9.0,
    "xtick.labelsize": 8.0,
    "ytick.labelsize": 8.0,
    "legend.fontsize": 7.5,
    "legend.framealpha": 0.85,
    "figure.titlesize": 10.0,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "grid.linewidth": 0.5,
    "lines.linewidth": 1.3,
    "lines.markersize": 4.0,
    "image.cmap": "viridis",
    "axes.prop_cycle": None,  # filled in by style(): the tab10 colour cycle
    "figure.dpi": 100.0,
    "savefig.dpi": 150.0,
    "savefig.bbox": "standard",
}


@contextlib.contextmanager
def style():
    """Context in which figures are drawn in the package's style (:data:`STYLE`).

    ``with pde_granular.plotting.style(): fig, ax = plt.subplots(); ...``. A figure keeps
    the style it was created with only for what is drawn inside the context."""
    import matplotlib as mpl
    from cycler import cycler

    params = dict(STYLE)
    params["axes.prop_cycle"] = cycler(color=mpl.colormaps["tab10"].colors)
    with mpl.rc_context(params):
        yield


def tight_layout(fig) -> None:
    """``fig.tight_layout()`` unless the figure uses another layout engine (constrained
    layout, colorbars placed by hand): then its own engine lays it out."""
    engine = fig.get_layout_engine() if hasattr(fig, "get_layout_engine") else None
    if engine is not None and type(engine).__name__ != "PlaceHolderLayoutEngine":
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout()


def field_labels(state) -> list[str]:
    fields = list(state) if hasattr(state, "fields") else [state]
    return [f.label or f"field {i}" for i, f in enumerate(fields)]


def _components(data: np.ndarray, collection: bool) -> list[np.ndarray]:
    """Split frame data (n_t, [n_fields,] *grid) into per-field arrays (n_t, *grid)."""
    if collection:
        return [data[:, i] for i in range(data.shape[1])]
    return [data]


def _is_uniform(arr: np.ndarray) -> bool:
    flat = arr.reshape(arr.shape[0], -1)
    scale = max(float(np.nanmax(np.abs(flat))), 1e-300)
    return bool(np.nanmax(np.ptp(flat, axis=1)) <= 1e-12 * scale)


def plot_trajectory(path, out=None, *, max_snapshots: int = 4) -> list[Path]:
    """Draw the run stored in `path`; return the PNG files written.

    `out`: a PNG path (its stem is used for the companion files) or a folder; default:
    beside the HDF5 file.
    """
    with style():
        return _plot_trajectory(path, out, max_snapshots=max_snapshots)


def _plot_trajectory(path, out=None, *, max_snapshots: int = 4) -> list[Path]:
    from .storage import open_trajectory, read_attributes, read_trackers, verify_trajectory

    path = Path(path)
    verify_trajectory(path)  # a damaged file is a clear error, not a traceback mid-figure
    store = open_trajectory(path)
    n = len(store)
    attrs = read_attributes(path)
    base = _base_path(path, out)
    plt = _pyplot()
    written: list[Path] = []
    title = f"{attrs.get('scene') or path.name}"
    if n:
        times = np.asarray(store.times[:n])
        data = np.asarray(store.data[:n])
        state0 = store[0]
        collection = hasattr(state0, "fields")
        labels = field_labels(state0)
        comps = _components(data, collection)
        grid = state0.grid
        uniform = [_is_uniform(c) for c in comps]
        spatial = [i for i, u in enumerate(uniform) if not u]
        scalars = [i for i, u in enumerate(uniform) if u]
        if spatial and grid.dim == 1:
            fig, axes = plt.subplots(
                1, len(spatial), figsize=(4.5 * len(spatial), 4), squeeze=False
            )
            for ax, i in zip(axes[0], spatial):
                img = ax.imshow(
                    comps[i],
                    origin="lower",
                    aspect="auto",
                    cmap="viridis",
                    extent=[*grid.axes_bounds[0], times[0], times[-1]],
                )
                fig.colorbar(img, ax=ax, label=labels[i])
                ax.set_xlabel(grid.axes[0])
                ax.set_ylabel("t")
                ax.set_title(f"{labels[i]}(x, t)")
            fig.suptitle(f"{title}: kymograph ({n} frames)")
            fig.tight_layout()
            written.append(_save(fig, base, "_kymograph.png", plt))
        elif spatial:
            idx = np.unique(np.linspace(0, n - 1, min(max_snapshots, n)).round().astype(int))
            fig, axes = plt.subplots(
                len(spatial),
                len(idx),
                squeeze=False,
                layout="constrained",
                figsize=(3.2 * len(idx), 2.8 * len(spatial)),
            )
            bounds = grid.axes_bounds
            for r, i in enumerate(spatial):
                arr = comps[i]
                vmin, vmax = float(np.nanmin(arr)), float(np.nanmax(arr))
                for c, k in enumerate(idx):
                    frame = arr[k]
                    if frame.ndim > 2:  # 3D: middle slice
                        frame = frame[..., frame.shape[-1] // 2]
                    ax = axes[r][c]
                    img = ax.imshow(
                        frame.T,
                        origin="lower",
                        vmin=vmin,
                        vmax=vmax,
                        cmap="viridis",
                        extent=[*bounds[0], *bounds[1]],
                        aspect="auto",
                    )
                    ax.set_title(f"{labels[i]}, t={times[k]:.4g}", fontsize=9)
                fig.colorbar(img, ax=list(axes[r]), shrink=0.8)
            fig.suptitle(f"{title}: snapshots")
            written.append(_save(fig, base, "_snapshots.png", plt))
        if scalars:
            fig, ax = plt.subplots(figsize=(5, 3.5))
            for i in scalars:
                ax.plot(times, comps[i].reshape(n, -1)[:, 0], label=labels[i])
            ax.set_xlabel("t")
            ax.legend()
            ax.set_title(f"{title}: scalar variables")
            fig.tight_layout()
            written.append(_save(fig, base, "_scalars.png", plt))
    store.close()
    trackers = read_trackers(path)
    if trackers:
        series = [
            (name, key, d["times"], v)
            for name, d in trackers.items()
            for key, v in d.items()
            if key != "times" and len(v) == len(d["times"]) and v.ndim <= 2
        ]
        if series:
            fig, axes = plt.subplots(len(series), 1, figsize=(5, 2.5 * len(series)), squeeze=False)
            for ax, (name, key, t, v) in zip(axes[:, 0], series):
                ax.plot(t, v, ".-")
                ax.set_ylabel(key)
                ax.set_title(name, fontsize=9)
            axes[-1, 0].set_xlabel("t")
            fig.tight_layout()
            written.append(_save(fig, base, "_trackers.png", plt))
    if not written:
        print(f"{path}: nothing to plot (no frames, no tracker data)", file=sys.stderr)
    return written


def plot_sweep(path, rows: list[dict], out=None, *, title: str = "") -> list[Path]:
    """Scalar results of a sweep (``sweep.h5``) vs its first varied parameter, one panel
    per result, one line per value of the other parameters; failed points left out."""
    with style():
        return _plot_sweep(path, rows, out, title=title)


def _plot_sweep(path, rows: list[dict], out=None, *, title: str = "") -> list[Path]:
    path = Path(path)
    ok = [r for r in rows if r.get("status") == "ok"]
    if not ok:
        print(f"{path}: no successful point to plot", file=sys.stderr)
        return []
    num = lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)  # noqa: E731
    keys = list(ok[0])
    # rows are laid out as: id, the parameters of the grid, status, the results
    params = keys[1 : keys.index("status")] if "status" in keys else []
    varied = [k for k in params if len({repr(r.get(k)) for r in ok}) > 1 and num(ok[0].get(k))]
    if not varied:
        print(f"{path}: no numeric parameter varies", file=sys.stderr)
        return []
    x_key = varied[0]
    skip = {"id", "status", "error", "continued", "wall_time_s", "error_estimate", *params}
    results = [k for k in keys if k not in skip and all(num(r.get(k)) for r in ok)]
    suffixes = ("_theory", "_paper", "_closed_form", "_reference", "_expected")
    refs = {k: [k + sfx for sfx in suffixes if k + sfx in results] for k in results}
    results = [k for k in results if not any(k in v for v in refs.values())]
    others = varied[1:]
    base = _base_path(path, out)
    plt = _pyplot()
    n = max(len(results), 1)
    fig, axes = plt.subplots(
        n, 1, figsize=(5.5, 2.2 * n + 0.6), squeeze=False, layout="constrained"
    )
    groups: dict = {}
    for r in ok:
        groups.setdefault(tuple(r.get(k) for k in others), []).append(r)
    for ax, res in zip(axes[:, 0], results or [None]):
        for gkey, grp in groups.items():
            lab = ", ".join(f"{k}={v}" for k, v in zip(others, gkey)) or None
            xs = [r[x_key] for r in grp]
            ys = [r[res] for r in grp] if res else [0] * len(grp)
            err = [r.get("error_estimate") for r in grp]
            (line,) = ax.plot(xs, ys, "o-", label=lab)
            for ref in refs.get(res, []) if res else []:  # theory/paper values, dashed
                ax.plot(
                    xs,
                    [r[ref] for r in grp],
                    "--",
                    color=line.get_color(),
                    label=f"{ref}" + (f" ({lab})" if lab else ""),
                )
            if res and all(num(e) for e in err) and len(results) == 1:
                ax.errorbar(xs, ys, yerr=err, fmt="none", ecolor="gray")
        ax.set_ylabel(res or "")
        if others or refs.get(res):
            ax.legend(fontsize=7)
    axes[-1, 0].set_xlabel(x_key)
    fig.suptitle(f"sweep {title}".strip())
    return [_save(fig, base, "_sweep.png", plt)]


def plot_work_precision(rows: list[dict], path, *, title: str = "") -> Path | None:
    """Error against wall time, log-log, one line per (scheme, solver) through its
    resolutions; the Pareto-best points (no other point both faster and more accurate)
    ringed. `rows` as a scene's ``work_precision`` result; points without a positive
    error or time are left out. Returns the PNG written (None if nothing to draw)."""
    ok = [r for r in rows if _positive(r.get("wall_s")) and _positive(r.get("error"))]
    if not ok:
        return None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plt = _pyplot()
    with style():
        fig, ax = plt.subplots(figsize=(6.0, 4.2))
        groups: dict = {}
        for r in ok:
            groups.setdefault((str(r.get("scheme", "")), str(r.get("solver", ""))), []).append(r)
        for (scheme, solver), grp in sorted(groups.items()):
            grp = sorted(grp, key=lambda r: float(r["wall_s"]))
            label = " / ".join(x for x in (scheme, solver) if x) or "runs"
            ax.loglog(
                [float(r["wall_s"]) for r in grp],
                [float(r["error"]) for r in grp],
                "o-",
                label=label,
            )
        best = pareto_front(ok)
        ax.loglog(
            [float(r["wall_s"]) for r in best],
            [float(r["error"]) for r in best],
            "o",
            mfc="none",
            mec="k",
            ms=9,
            label="Pareto-best",
        )
        refs = sorted({str(r.get("reference", "")) for r in ok if r.get("reference")})
        ax.set_xlabel("wall time per run (s)")
        units = sorted({str(r["units"]) for r in ok if r.get("units")})
        ax.set_ylabel(
            "error against the reference"
            + (f" ({units[0]})" if len(units) == 1 else "")
            + (" (see table)" if len(refs) > 1 else "")
        )
        if len(refs) == 1:
            text = f"{title}: error vs {refs[0]}" if title else f"error vs {refs[0]}"
            # long references wrap instead of running off both sides of the axes
            ax.set_title(textwrap.fill(text, 72), fontsize=8.5)
        elif title:
            ax.set_title(title)
        ax.legend()
        tight_layout(fig)
        fig.savefig(path)
        plt.close(fig)
    return path


def pareto_front(rows: list[dict]) -> list[dict]:
    """The work–precision points no other point beats in both wall time and error
    (sorted by wall time; rows with a non-positive or missing error/time are ignored)."""
    ok = sorted(
        (r for r in rows if _positive(r.get("wall_s")) and _positive(r.get("error"))),
        key=lambda r: (float(r["wall_s"]), float(r["error"])),
    )
    front, best_error = [], float("inf")
    for r in ok:
        if float(r["error"]) < best_error:
            front.append(r)
            best_error = float(r["error"])
    return front


def best_per_target(rows: list[dict], targets=None) -> list[dict]:
    """For each target error, the fastest run whose error is at most the target:
    ``[{"target": t, "row": row or None}]``. Default targets: the decades from the
    largest to the smallest error reached."""
    front = pareto_front(rows)
    if targets is None:
        if not front:
            return []
        hi = int(np.ceil(np.log10(max(float(r["error"]) for r in front))))
        lo = int(np.floor(np.log10(min(float(r["error"]) for r in front))))
        targets = [10.0**k for k in range(hi, lo, -1)]
    out = []
    for t in targets:
        fit = [r for r in front if float(r["error"]) <= t]
        out.append({"target": float(t), "row": fit[0] if fit else None})
    return out


def _positive(x) -> bool:
    try:
        return float(x) > 0 and np.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _base_path(path: Path, out) -> Path:
    """Stem for the PNGs of `path`: beside it, in folder `out`, or `out`'s stem."""
    if out is None:
        return path.with_suffix("")
    out = Path(out)
    base = out / path.stem if out.is_dir() or not out.suffix else out.with_suffix("")
    base.parent.mkdir(parents=True, exist_ok=True)
    return base


def _save(fig, base: Path, suffix: str, plt) -> Path:
    p = Path(str(base) + suffix)
    fig.savefig(p)
    plt.close(fig)
    return p


def draw_work_precision(ax, rows: list[dict], *, ylabel: str, title: str = "") -> None:
    """Error against wall time on `ax` (log-log), one line per solver in the order of
    `rows`, the resolution of each point of the first solver written beside it (the
    scenes' own work–precision figures; the report draws its page with
    :func:`plot_work_precision`)."""
    solvers = list(dict.fromkeys(r["solver"] for r in rows))
    for solver in solvers:
        sel = [r for r in rows if r["solver"] == solver]
        ax.loglog([r["wall_s"] for r in sel], [r["error"] for r in sel], "o-", label=solver)
        for r in sel if solver == solvers[0] else ():  # resolutions labelled once
            ax.annotate(
                f"dz={r['resolution']:g}",
                (r["wall_s"], r["error"]),
                xytext=(4, 2),
                textcoords="offset points",
                fontsize=7,
            )
    ax.set_xlabel("wall time of the run (s)")
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=7)
