"""A tracker that draws the run as it goes: profile and kymograph (1D), snapshot (2D);
a window where there is a display, PNG frames otherwise, assembled into an mp4 with ffmpeg.

Used by ``pde-granular run --live`` / ``--movie`` (through ``simulate(..., live=True)``).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
from pde.trackers.base import TrackerBase

__all__ = ["LivePlotTracker", "has_display", "frames_to_movie", "ffmpeg_executable"]


def has_display() -> bool:
    """True when matplotlib can open windows (interactive backend and a display)."""
    import matplotlib

    backend = matplotlib.get_backend().lower()
    if backend in ("agg", "pdf", "ps", "svg", "cairo", "template") or "inline" in backend:
        return False
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    return True


def _pyplot():
    import matplotlib

    if not has_display():
        matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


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
        print(
            f"pde-granular: cannot write the movie {movie}: the ffmpeg program is not "
            f"installed (`apt-get install ffmpeg`, or `pip install imageio-ffmpeg`). "
            f"The frames are in {frames_dir}/ "
            f"(frame_*.png); run `ffmpeg -framerate {fps} -i {frames_dir}/frame_%05d.png "
            f"-pix_fmt yuv420p {movie}` once ffmpeg is available.",
            file=sys.stderr,
        )
        return None
    movie = Path(movie)
    movie.parent.mkdir(parents=True, exist_ok=True)
    cmd = [
        ffmpeg,
        "-y",
        "-loglevel",
        "error",
        "-framerate",
        str(fps),
        "-i",
        str(frames_dir / "frame_%05d.png"),
        "-vf",
        "pad=ceil(iw/2)*2:ceil(ih/2)*2",
        "-pix_fmt",
        "yuv420p",
        str(movie),
    ]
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

    It draws, it does not record: :meth:`series` is empty (the profiles of the kymograph
    are kept for the figure only; the stored trajectory has the states).
    """

    def __init__(
        self, interrupts=1.0, *, frames_dir=None, movie=None, interactive=None, title: str = ""
    ):
        super().__init__(interrupts=interrupts)
        self.movie = Path(movie) if movie else None
        if frames_dir is None:
            frames_dir = (
                self.movie.with_name(self.movie.stem + "_frames")
                if self.movie
                else Path("live_frames")
            )
        self.frames_dir = Path(frames_dir)
        self.interactive = has_display() if interactive is None else interactive
        self.write_frames = self.movie is not None or not self.interactive
        self.title = title
        self.n_frames = 0
        self._fig = None
        self._cbar = None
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
            others = [
                g
                for g in (list(field) if hasattr(field, "fields") else [field])
                if g is not f and np.ptp(g.data) > 0
            ]
            axes[0].plot(x, f.data, label=label)
            for g in others:  # the other spatial fields of the state, for context
                axes[0].plot(x, g.data, label=g.label, lw=1)
            if others:
                axes[0].legend(fontsize=8)
            axes[0].set_ylabel("" if others else label)
            axes[0].set_xlabel(f.grid.axes[0])
            axes[0].set_title(f"{self.title} t={t:.4g} (kymograph: {label})")
            if len(self._rows) > 1:
                image = axes[1].imshow(
                    np.array(self._rows),
                    origin="lower",
                    aspect="auto",
                    extent=[*f.grid.axes_bounds[0], self._times[0], self._times[-1]],
                )
                self._colorbar(fig, axes[1], image, label)
            axes[1].set_xlabel(f.grid.axes[0])
            axes[1].set_ylabel("t")
        else:
            data = f.data if f.data.ndim == 2 else f.data[..., f.data.shape[-1] // 2]
            b = f.grid.axes_bounds
            image = axes[0].imshow(data.T, origin="lower", aspect="auto", extent=[*b[0], *b[1]])
            axes[0].set_xlabel(f.grid.axes[0])
            axes[0].set_ylabel(f.grid.axes[1])
            axes[0].set_title(f"{self.title} {label}, t={t:.4g}")
            self._colorbar(fig, axes[0], image, label)
        if self.write_frames:
            fig.tight_layout()
            fig.savefig(self.frames_dir / f"frame_{self.n_frames:05d}.png", dpi=80)
        if self.interactive:
            plt.pause(0.001)
        self.n_frames += 1

    def _colorbar(self, fig, ax, image, label) -> None:
        """One colorbar per figure, following the newest image."""
        if self._cbar is None:
            self._cbar = fig.colorbar(image, ax=ax, label=label)
        else:
            self._cbar.update_normal(image)

    def series(self) -> dict[str, np.ndarray]:
        """No time series (the tracker protocol: ``{}``)."""
        return {}

    def close(self) -> Path | None:
        """Close the figure; assemble the movie if one was asked for."""
        if self._fig is not None:
            self._plt.close(self._fig)
            self._fig = self._cbar = None
        if self.movie is not None and self.n_frames:
            return frames_to_movie(self.frames_dir, self.movie)
        return None
