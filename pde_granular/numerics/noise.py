"""Counter-based random numbers: reproducible noise that survives a resumed run.

A counter-based generator draws the number for (seed, step, cell) from a hash of these
integers alone, with no generator state carried between steps. A run resumed at any
stored step therefore draws exactly the numbers the uninterrupted run would have drawn,
and the compiled time loops can draw them without threading a generator through.

``splitmix64`` is the finaliser of Steele, Lea & Flood's SplitMix64 generator (a
bijective 64-bit mixer); :func:`counter_normal` turns two hashes of (seed, n, i) into a
standard normal number by the Box–Muller transform.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["splitmix64", "counter_normal", "add_reflected_noise"]

_MASK = np.uint64(0xFFFFFFFFFFFFFFFF)


@numba.njit(cache=True)
def splitmix64(x):
    """SplitMix64 step: ``x + golden gamma``, then the 64-bit finaliser (uint64 → uint64)."""
    x = (x + np.uint64(0x9E3779B97F4A7C15)) & _MASK
    z = x
    z = ((z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)) & _MASK
    z = ((z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)) & _MASK
    return z ^ (z >> np.uint64(31))


@numba.njit(cache=True)
def counter_normal(seed, n, i):
    """Standard normal number determined by (seed, n, i) alone (splitmix64 + Box–Muller).

    `seed`, the step index `n` and the cell index `i` are non-negative integers.
    """
    key = splitmix64(np.uint64(seed) * np.uint64(0x100000001B3) + np.uint64(n))
    h1 = splitmix64(key ^ (np.uint64(2 * i + 1) * np.uint64(0xD6E8FEB86659FD93)))
    h2 = splitmix64(h1 ^ np.uint64(0xA5A5A5A5A5A5A5A5))
    u1 = (float(h1 >> np.uint64(11)) + 0.5) / 9007199254740992.0  # (0, 1)
    u2 = float(h2 >> np.uint64(11)) / 9007199254740992.0  # [0, 1)
    return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * u2)


@numba.njit(cache=True)
def add_reflected_noise(u, t, dt, amp, seed):
    """u_i ← |u_i + amp √dt ξ(seed, n, i)| with n = round(t/dt): an Euler–Maruyama
    increment of additive noise, reflected at 0 (keeps a depth non-negative)."""
    n = np.int64(round(t / dt))
    s = amp * math.sqrt(dt)
    for i in range(u.size):
        u[i] = abs(u[i] + s * counter_normal(seed, n, i))
