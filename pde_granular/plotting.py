"""Pictures of stored and running simulations.

* :func:`plot_trajectory` (``pde-granular plot FILE.h5``): kymographs (space–time plots
  like the paper's Fig. aval_fl) for 1D runs, snapshots for 2D runs, time series for
  uniform fields (the scalar ODE variables) and for stored tracker data.
* :class:`LivePlotTracker` (``--live``, ``--movie``): a py-pde tracker that updates the
  run's natural picture (1D: profile and kymograph so far; 2D: snapshot). Interactive
  when a display exists, otherwise PNG frames; an mp4 is assembled with ffmpeg when it
  is installed (a clear message says where the frames are when it is not).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from trackers.live_plot import _pyplot

__all__ = ["plot_trajectory", "plot_sweep", "field_labels"]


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
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p
