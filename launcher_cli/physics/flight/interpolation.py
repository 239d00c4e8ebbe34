"""Table interpolation (numba): ``np.interp`` bit for bit, with one interval search shared
by every column of a table.

:func:`locate` finds the interval, :func:`interp_at` interpolates in it with the arithmetic
of numpy's C code (``arr_interp``: ``slope (x - xp[j]) + fp[j]``, the ends held), so the
compiled tables and the reference's ``np.interp`` agree to the bit (tests/unit/test_trajectory.py
checks it against ``np.interp``).
"""

from __future__ import annotations

import math

from numba import njit

__all__ = ["locate", "interp_at", "interp"]


@njit(cache=True)
def locate(x, xp):  # pragma: no cover - compiled
    """The interval of ``x`` in the increasing nodes ``xp`` for :func:`interp_at`: -1 below
    the first node, n - 1 at or above the last, else the last node at or below ``x``."""
    n = xp.shape[0]
    if x < xp[0]:
        return -1
    if x >= xp[n - 1]:
        return n - 1
    lo, hi = 0, n - 1            # xp[lo] <= x < xp[hi]
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if xp[mid] <= x:
            lo = mid
        else:
            hi = mid
    return lo


@njit(cache=True)
def interp_at(x, xp, fp, j):  # pragma: no cover - compiled
    """``np.interp(x, xp, fp)`` with ``x`` in interval ``j`` (:func:`locate`); ``fp`` in
    its own unit."""
    n = xp.shape[0]
    if j < 0:
        return fp[0]
    if j >= n - 1:
        return fp[n - 1]
    if xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    res = slope * (x - xp[j]) + fp[j]
    if math.isnan(res):
        res = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(res) and fp[j] == fp[j + 1]:
            res = fp[j]
    return res


@njit(cache=True)
def interp(x, xp, fp):  # pragma: no cover - compiled
    """``np.interp(x, xp, fp)`` for a scalar ``x`` (:func:`interp_at`)."""
    return interp_at(x, xp, fp, locate(x, xp))
