"""The one event rule of every integration: the first zero crossing of a signal on the grid,
interpolated linearly inside its step (no step-size-dependent event logic).

A "falling" crossing is the first grid point k >= 1 with g_{k-1} > 0 >= g_k ("rising": the same
of -g); inside the step the signal's chord is zero at the fraction s = g_{k-1} / (g_{k-1} - g_k),
so the event time is t_{k-1} + s (t_k - t_{k-1}) and every quantity read there is the same chord
of its grid values. Non-finite values never cross. Used by the simulators (lift-off, Eq. 35),
the shooting maps of ``musclesim.ocp`` (EventTime) and their engines; the compiled C loops
(``musclesim.native``) apply the same rule to a falling signal.
"""

from __future__ import annotations

import numpy as np


def first_crossing(sig: np.ndarray, direction: str = "falling") -> tuple[np.ndarray, np.ndarray]:
    """First zero crossing of each column of ``sig`` (N + 1, B) on the grid.

    Returns (k, s): the grid point k (1..N) that ends the crossing step, -1 where the column
    does not cross, and the fraction s in [0, 1] of the step at which the linear interpolant
    of the signal is zero (NaN where there is no crossing).
    """
    g = np.asarray(sig, float)
    g = g if direction == "falling" else -g
    with np.errstate(invalid="ignore"):
        hit = (g[:-1] > 0) & (g[1:] <= 0)
    found = hit.any(axis=0)
    k = np.where(found, np.argmax(hit, axis=0) + 1, -1)
    s = np.full(g.shape[1], np.nan)
    cols = np.flatnonzero(found)
    if cols.size:
        g0, g1 = g[k[cols] - 1, cols], g[k[cols], cols]
        s[cols] = g0 / (g0 - g1)
    return k, s


def crossing(sig: np.ndarray, direction: str = "falling") -> tuple[int, float] | None:
    """(k, s) of the first crossing of one signal (N + 1,) (:func:`first_crossing`), or None."""
    k, s = first_crossing(np.asarray(sig, float)[:, None], direction)
    return None if k[0] < 0 else (int(k[0]), float(s[0]))
