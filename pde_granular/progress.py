"""The progress bar of a run (tqdm over simulation time, on stderr).

It appears only after a delay (2 s, environment variable ``PDE_GRANULAR_PROGRESS_DELAY``),
so short runs print nothing; :func:`pde_granular.runner.simulate` shows it unless
``quiet`` (the CLI's ``--quiet``/``--json``) or ``RunOptions(progress=False)``.
"""

from __future__ import annotations

import math
import os
import sys
import time

__all__ = ["ProgressBar"]


class ProgressBar:
    """tqdm bar over simulation time that only appears after `delay` wall seconds."""

    def __init__(self, t_start, t_end, delay: float | None = None, desc: str = ""):
        from tqdm import tqdm

        if delay is None:  # seconds before the bar appears (env var for tests/impatient users)
            delay = float(os.environ.get("PDE_GRANULAR_PROGRESS_DELAY", "2"))

        self.t0 = t_start
        self._last = -math.inf
        self.bar = tqdm(
            total=t_end - t_start,
            delay=delay,
            desc=desc,
            unit="t",
            bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} [{elapsed}<{remaining}]",
            file=sys.stderr,
            leave=False,
        )

    def update(self, t, force: bool = False):
        now = time.monotonic()
        if not force and now - self._last < 0.1:  # the guard may call this every 100 steps
            return
        self._last = now
        self.bar.n = min(max(t - self.t0, 0.0), self.bar.total)
        self.bar.refresh() if self.bar.n else None

    def close(self):
        self.bar.close()
