"""Plot of a stored (or in-memory) :class:`~.branch.Branch`: parameter against the norm
or an observable, stable parts solid, unstable parts dashed, special points marked."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ParameterError
from .branch import Branch

__all__ = ["plot_branch"]

_MARKERS = {"fold": ("rs", "fold"), "hopf": ("k^", "Hopf"), "orbit-fold": ("mD", "orbit fold")}


def plot_branch(
    path_or_branch, out_png, *, y: str = "norm", extra=(), title: str | None = None, dpi: int = 120
) -> Path:
    """Draw a branch (a Branch, or the path of an HDF5 file written by
    :meth:`Branch.save`) and more branches in `extra` (e.g. the orbit branch beside the
    steady branch, or paths) on one axis; write `out_png` and return its path.

    `y`: "norm" or the name of an observable present in every branch (a branch without
    it is drawn with its norm). Stability from ``n_unstable`` (0: stable, solid;
    > 0: unstable, dashed; < 0: not computed, dotted). Special points are marked and
    labelled with their parameter value.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    branches = [_as_branch(b) for b in (path_or_branch, *extra)]
    fig, ax = plt.subplots(figsize=(6, 4))
    try:
        for k, br in enumerate(branches):
            p = np.asarray(br.param, float)
            v = np.asarray(
                br.observables[y] if y != "norm" and y in br.observables else br.norm, float
            )
            nun = np.asarray(br.n_unstable)
            c = f"C{k}"
            name = br.info.get("description", br.param_name) if isinstance(br.info, dict) else ""
            short = (name[:40] + "…") if len(name) > 41 else name
            for mask, ls, lab in (
                (nun == 0, "-", "stable"),
                (nun > 0, "--", "unstable"),
                (nun < 0, ":", ""),
            ):
                if np.any(mask):
                    # keep the line connected across one point of each part
                    m = mask | np.concatenate([mask[1:], [False]])
                    ax.plot(
                        np.where(m, p, np.nan),
                        np.where(m, v, np.nan),
                        c + ls,
                        lw=1.5,
                        label=f"{short} {lab}".strip(),
                    )
            for sp_ in br.special:
                mk, lab = _MARKERS.get(sp_.kind, ("ko", sp_.kind))
                yv = sp_.norm if y == "norm" else sp_.observables.get(y, np.nan)
                if not np.isfinite(yv):
                    yv = np.interp(sp_.param, p[np.argsort(p)], v[np.argsort(p)])
                ax.plot([sp_.param], [yv], mk, ms=6, label=f"{lab} {br.param_name}={sp_.param:.6g}")
        ax.set(xlabel=branches[0].param_name, ylabel=y, title=title or "")
        ax.legend(fontsize=6)
        out = Path(out_png)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
    return out


def _as_branch(obj) -> Branch:
    if isinstance(obj, Branch):
        return obj
    path = Path(obj)
    if not path.is_file():
        raise ParameterError(f"branch file {str(path)!r} does not exist")
    return Branch.load(path)
