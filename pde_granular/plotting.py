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

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from pde.trackers.base import TrackerBase

__all__ = ["plot_trajectory", "plot_sweep", "LivePlotTracker", "has_display", "frames_to_movie",
           "field_labels"]


def has_display() -> bool:
    """True when matplotlib can open windows (interactive backend and a display)."""
    import matplotlib

    backend = matplotlib.get_backend().lower()
    if backend in ("agg", "pdf", "ps", "svg", "cairo", "template") or "inline" in backend:
        return False
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False
    return True


def _pyplot():
    import matplotlib

    if not has_display():
        matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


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
    from .runner import open_trajectory, read_attributes, read_trackers, verify_trajectory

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
            fig, axes = plt.subplots(1, len(spatial), figsize=(4.5 * len(spatial), 4), squeeze=False)
            for ax, i in zip(axes[0], spatial):
                img = ax.imshow(comps[i], origin="lower", aspect="auto", cmap="viridis",
                                extent=[*grid.axes_bounds[0], times[0], times[-1]])
                fig.colorbar(img, ax=ax, label=labels[i])
                ax.set_xlabel(grid.axes[0])
                ax.set_ylabel("t")
                ax.set_title(f"{labels[i]}(x, t)")
            fig.suptitle(f"{title}: kymograph ({n} frames)")
            fig.tight_layout()
            written.append(_save(fig, base, "_kymograph.png", plt))
        elif spatial:
            idx = np.unique(np.linspace(0, n - 1, min(max_snapshots, n)).round().astype(int))
            fig, axes = plt.subplots(len(spatial), len(idx), squeeze=False, layout="constrained",
                                     figsize=(3.2 * len(idx), 2.8 * len(spatial)))
            bounds = grid.axes_bounds
            for r, i in enumerate(spatial):
                arr = comps[i]
                vmin, vmax = float(np.nanmin(arr)), float(np.nanmax(arr))
                for c, k in enumerate(idx):
                    frame = arr[k]
                    if frame.ndim > 2:  # 3D: middle slice
                        frame = frame[..., frame.shape[-1] // 2]
                    ax = axes[r][c]
                    img = ax.imshow(frame.T, origin="lower", vmin=vmin, vmax=vmax, cmap="viridis",
                                    extent=[*bounds[0], *bounds[1]], aspect="auto")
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
        series = [(name, key, d["times"], v) for name, d in trackers.items()
                  for key, v in d.items() if key != "times" and len(v) == len(d["times"])
                  and v.ndim <= 2]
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
    params = keys[1:keys.index("status")] if "status" in keys else []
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
    fig, axes = plt.subplots(n, 1, figsize=(5.5, 2.2 * n + 0.6), squeeze=False, layout="constrained")
    groups: dict = {}
    for r in ok:
        groups.setdefault(tuple(r.get(k) for k in others), []).append(r)
    for ax, res in zip(axes[:, 0], results or [None]):
        for gkey, grp in groups.items():
            lab = ", ".join(f"{k}={v}" for k, v in zip(others, gkey)) or None
            xs = [r[x_key] for r in grp]
            ys = [r[res] for r in grp] if res else [0] * len(grp)
            err = [r.get("error_estimate") for r in grp]
            line, = ax.plot(xs, ys, "o-", label=lab)
            for ref in refs.get(res, []) if res else []:  # theory/paper values, dashed
                ax.plot(xs, [r[ref] for r in grp], "--", color=line.get_color(),
                        label=f"{ref}" + (f" ({lab})" if lab else ""))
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


def ffmpeg_executable() -> str | None:
    """The ffmpeg program: on PATH, else the one of the optional ``imageio-ffmpeg`` package."""
    exe = shutil.which("ffmpeg")
    if exe is None:
        try:
            import imageio_ffmpeg

            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except (ImportError, RuntimeError):
            exe = None
    return exe


def frames_to_movie(frames_dir, movie, fps: int = 10) -> Path | None:
    """Assemble ``frame_*.png`` into `movie` with ffmpeg; None (and a message) without it."""
    ffmpeg = ffmpeg_executable()
    frames_dir = Path(frames_dir)
    if ffmpeg is None:
        print(f"pde-granular: cannot write the movie {movie}: the ffmpeg program is not "
              f"installed (`apt-get install ffmpeg`, or `pip install imageio-ffmpeg`). "
              f"The frames are in {frames_dir}/ "
              f"(frame_*.png); run `ffmpeg -framerate {fps} -i {frames_dir}/frame_%05d.png "
              f"-pix_fmt yuv420p {movie}` once ffmpeg is available.", file=sys.stderr)
        return None
    movie = Path(movie)
    movie.parent.mkdir(parents=True, exist_ok=True)
    cmd = [ffmpeg, "-y", "-loglevel", "error", "-framerate", str(fps), "-i",
           str(frames_dir / "frame_%05d.png"), "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2",
           "-pix_fmt", "yuv420p", str(movie)]
    subprocess.run(cmd, check=True)
    return movie


class LivePlotTracker(TrackerBase):
    """Update a figure during a run: profile + kymograph so far (1D), snapshot (2D).

    Args:
        interrupts: how often (simulation time) to draw
        frames_dir: where PNG frames go when there is no display or a movie is wanted
            (default: ``live_frames/``, or ``<movie stem>_frames/``)
        movie: mp4 path, assembled from the frames at the end (needs ffmpeg)
        interactive: force (True/False) a window instead of auto-detection
    """

    def __init__(self, interrupts=1.0, *, frames_dir=None, movie=None, interactive=None,
                 title: str = ""):
        super().__init__(interrupts=interrupts)
        self.movie = Path(movie) if movie else None
        if frames_dir is None:
            frames_dir = (self.movie.with_name(self.movie.stem + "_frames") if self.movie
                          else Path("live_frames"))
        self.frames_dir = Path(frames_dir)
        self.interactive = has_display() if interactive is None else interactive
        self.write_frames = self.movie is not None or not self.interactive
        self.title = title
        self.n_frames = 0
        self._fig = None
        self._rows: list[np.ndarray] = []
        self._times: list[float] = []

    def initialize(self, field, info=None):
        self._plt = _pyplot()
        if self.write_frames:
            self.frames_dir.mkdir(parents=True, exist_ok=True)
            for old in self.frames_dir.glob("frame_*.png"):
                old.unlink()
        if self.interactive:
            self._plt.ion()
        return super().initialize(field, info)

    def _main_field(self, state):
        fields = list(state) if hasattr(state, "fields") else [state]
        for f in fields:  # the first field that is not uniform (not a scalar ODE variable)
            if np.ptp(f.data) > 0:
                return f
        return fields[0]

    def handle(self, field, t):
        plt = self._plt
        f = self._main_field(field)
        label = f.label or "state"
        if self._fig is None:
            if f.grid.dim == 1:
                self._fig, self._axes = plt.subplots(2, 1, figsize=(6, 6))
            else:
                self._fig, ax = plt.subplots(figsize=(6, 4.5))
                self._axes = [ax]
        fig, axes = self._fig, self._axes
        for ax in axes:
            ax.clear()
        if f.grid.dim == 1:
            x = f.grid.axes_coords[0]
            self._rows.append(np.array(f.data, copy=True))
            self._times.append(float(t))
            others = [g for g in (list(field) if hasattr(field, "fields") else [field])
                      if g is not f and np.ptp(g.data) > 0]
            axes[0].plot(x, f.data, label=label)
            for g in others:  # the other spatial fields of the state, for context
                axes[0].plot(x, g.data, label=g.label, lw=1)
            if others:
                axes[0].legend(fontsize=8)
            axes[0].set_ylabel("" if others else label)
            axes[0].set_title(f"{self.title} t={t:.4g} (kymograph: {label})")
            if len(self._rows) > 1:
                axes[1].imshow(np.array(self._rows), origin="lower", aspect="auto",
                               extent=[*f.grid.axes_bounds[0], self._times[0], self._times[-1]])
            axes[1].set_xlabel(f.grid.axes[0])
            axes[1].set_ylabel("t")
        else:
            data = f.data if f.data.ndim == 2 else f.data[..., f.data.shape[-1] // 2]
            b = f.grid.axes_bounds
            axes[0].imshow(data.T, origin="lower", aspect="auto", extent=[*b[0], *b[1]])
            axes[0].set_title(f"{self.title} {label}, t={t:.4g}")
        if self.write_frames:
            fig.savefig(self.frames_dir / f"frame_{self.n_frames:05d}.png", dpi=80)
        if self.interactive:
            plt.pause(0.001)
        self.n_frames += 1

    def close(self) -> Path | None:
        """Close the figure; assemble the movie if one was asked for."""
        if self._fig is not None:
            self._plt.close(self._fig)
            self._fig = None
        if self.movie is not None and self.n_frames:
            return frames_to_movie(self.frames_dir, self.movie)
        return None
