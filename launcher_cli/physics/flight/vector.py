"""Small 3-vector kernels (numba) of the compiled flight: norm, cross product, scaling,
linear combination, clipping and the right-handed frame of the guidance laws.

Written out element by element: the arithmetic of numpy's array expressions (the same
operation order, IEEE division as numpy's), without numba compiling a ufunc kernel for each
expression (those kernels were much of the cold compile time).  Plain Python on numpy
arrays too (``.py_func``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["norm3", "cross3", "div3", "comb2", "clip", "frame"]


@njit(cache=True)
def norm3(a):  # pragma: no cover - compiled
    """Euclidean norm of a 3-vector (the unit of ``a``)."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


@njit(cache=True)
def cross3(a, b):  # pragma: no cover - compiled
    """Cross product ``a x b`` of two 3-vectors."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@njit(cache=True, error_model="numpy")
def div3(a, d):  # pragma: no cover - compiled
    """``a / d`` for a 3-vector ``a`` and a scalar ``d`` (IEEE: a zero ``d`` gives inf)."""
    return np.array([a[0] / d, a[1] / d, a[2] / d])


@njit(cache=True)
def comb2(a, u, b, v):  # pragma: no cover - compiled
    """``a u + b v`` for scalars ``a``, ``b`` and 3-vectors ``u``, ``v``."""
    return np.array([a * u[0] + b * v[0], a * u[1] + b * v[1], a * u[2] + b * v[2]])


@njit(cache=True)
def clip(x, lo, hi):  # pragma: no cover - compiled
    """``x`` held within [lo, hi] (``np.clip`` of a scalar)."""
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True)
def frame(x, y_hint):  # pragma: no cover - compiled
    """Right-handed frame (3x3, columns) with x along ``x`` and y the part of ``y_hint``
    normal to it (:func:`launcher_cli.physics.flight.guidance.frame`, compiled)."""
    x = div3(x, norm3(x))
    d = y_hint[0] * x[0] + y_hint[1] * x[1] + y_hint[2] * x[2]
    y = np.array([y_hint[0] - d * x[0], y_hint[1] - d * x[1], y_hint[2] - d * x[2]])
    y = div3(y, norm3(y))
    z = cross3(x, y)
    c = np.empty((3, 3))
    for i in range(3):
        c[i, 0], c[i, 1], c[i, 2] = x[i], y[i], z[i]
    return c
