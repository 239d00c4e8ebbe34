"""Compiled (numba) kernels on symmetric banded matrices, for the beam eigen-solver.

Storage: the upper band by rows of the column, ``ab[j, d] = A[j - d, j]`` (``d = 0..u``,
``u`` the half-bandwidth; node-ordered beam dofs give u = 3), so that each column's band is
contiguous.  Vectors come in blocks ``(n, r)``, row-major, so the innermost loops run over
the r columns of a block together.

- :func:`csc_upper_band`: the band of a CSC matrix (duplicates summed).
- :func:`band_cholesky`: ``A = U'U`` (``c[j, d] = U[j - d, j]``), O(n u^2); False when A is
  not positive definite.
- :func:`band_solve`: ``(U'U)^-1 B`` for a block B, O(n u r).
- :func:`band_symv`: ``A X`` for a block X, O(n u r).
- :func:`project_out`: a block made M-orthogonal to the rigid vectors.
- :func:`gauss_field`: nodal vectors' fields (curvature, shear strain) at the elements' Gauss
  points, for the strain energy of :func:`launcher_cli.physics.beam.strain_energy_matrix`.
- :func:`beam_function_block`: the solver's start vectors (uniform free-free modes).

Imported on first use by :mod:`launcher_cli.physics.beam`'s solver (numba's import is not
paid by the many modules that only need the beam's data classes).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["csc_upper_band", "csc_half_bandwidth", "band_cholesky", "band_solve", "band_symv",
           "gauss_field", "project_out", "beam_function_block"]


@njit(cache=True)
def csc_upper_band(indptr, indices, data, n, u):  # pragma: no cover - compiled
    """Upper band (half-bandwidth ``u``, at least that of the matrix) of an n x n CSC
    matrix."""
    ab = np.zeros((n, u + 1))
    for j in range(n):
        for p in range(indptr[j], indptr[j + 1]):
            i = indices[p]
            if i <= j:
                ab[j, j - i] += data[p]
    return ab


@njit(cache=True)
def csc_half_bandwidth(indptr, indices, n):  # pragma: no cover - compiled
    """max(j - i) over the stored entries (i, j), i <= j, of an n x n CSC matrix."""
    u = 0
    for j in range(n):
        for p in range(indptr[j], indptr[j + 1]):
            d = j - indices[p]
            if d > u:
                u = d
    return u


@njit(cache=True)
def band_cholesky(ab):  # pragma: no cover - compiled
    """Upper Cholesky factor of the band ``ab``; (c, True), or (c, False) when a pivot is
    not positive (A not positive definite)."""
    n, u1 = ab.shape
    u = u1 - 1
    c = np.zeros((n, u1))
    for j in range(n):
        lo = max(0, j - u)
        # U[i, j] = (A[i, j] - sum_{t < i} U[t, i] U[t, j]) / U[i, i],  i = lo..j-1
        for i in range(lo, j):
            s = ab[j, j - i]
            for t in range(max(lo, i - u), i):
                s -= c[i, i - t] * c[j, j - t]
            c[j, j - i] = s / c[i, 0]
        s = ab[j, 0]
        for t in range(lo, j):
            s -= c[j, j - t] * c[j, j - t]
        if not s > 0.0:
            return c, False
        c[j, 0] = np.sqrt(s)
    return c, True


@njit(cache=True)
def band_solve(c, b):  # pragma: no cover - compiled
    """``x = (U'U)^-1 b`` for a block b (n, r), U from :func:`band_cholesky`."""
    n, u1 = c.shape
    u = u1 - 1
    r = b.shape[1]
    x = b.copy()
    for i in range(n):                 # U' y = b
        for t in range(max(0, i - u), i):
            f = c[i, i - t]
            for j in range(r):
                x[i, j] -= f * x[t, j]
        inv = 1.0 / c[i, 0]
        for j in range(r):
            x[i, j] *= inv
    for i in range(n - 1, -1, -1):     # U x = y
        for t in range(i + 1, min(n, i + u + 1)):
            f = c[t, t - i]
            for j in range(r):
                x[i, j] -= f * x[t, j]
        inv = 1.0 / c[i, 0]
        for j in range(r):
            x[i, j] *= inv
    return x


@njit(cache=True)
def band_symv(ab, x):  # pragma: no cover - compiled
    """``A x`` for the symmetric band ``ab`` and a block x (n, r)."""
    n, u1 = ab.shape
    r = x.shape[1]
    y = np.zeros((n, r))
    for j in range(n):
        a = ab[j, 0]
        for q in range(r):
            y[j, q] += a * x[j, q]
        for d in range(1, min(u1, j + 1)):
            i = j - d
            a = ab[j, d]
            for q in range(r):
                y[i, q] += a * x[j, q]
                y[j, q] += a * x[i, q]
    return y


@njit(cache=True)
def gauss_field(shape, v, scale):  # pragma: no cover - compiled
    """``out[e * n_g + g, k] = scale[e, g] sum_i shape[e, g, i] v[2 e + i, k]``: a field of
    the nodal vectors v (n_dof, k) (dofs w, theta per node) at the Gauss points of the
    elements, from the element shape functions shape (n_e, n_g, 4), scaled."""
    n_e, n_g, n_s = shape.shape
    k = v.shape[1]
    out = np.zeros((n_e * n_g, k))
    for e in range(n_e):
        for g in range(n_g):
            row = e * n_g + g
            for i in range(n_s):
                a = shape[e, g, i]
                d = 2 * e + i
                for q in range(k):
                    out[row, q] += a * v[d, q]
            f = scale[e, g]
            for q in range(k):
                out[row, q] *= f
    return out


@njit(cache=True)
def project_out(a, r, mr, g, copy):  # pragma: no cover - compiled
    """``a - r g^-1 (mr' a)``: the block a (n, k) made orthogonal to the columns of r (n, 2)
    in the inner product of which ``mr = M r`` and ``g = r' M r`` (2 x 2) are the parts;
    in place unless ``copy``."""
    n, k = a.shape
    nr = r.shape[1]
    c = np.zeros((nr, k))
    for i in range(n):
        for t in range(nr):
            f = mr[i, t]
            for q in range(k):
                c[t, q] += f * a[i, q]
    d = np.linalg.solve(g, c) if nr != 2 else _solve2(g, c)
    out = a.copy() if copy else a
    for i in range(n):
        for t in range(nr):
            f = r[i, t]
            for q in range(k):
                out[i, q] -= f * d[t, q]
    return out


@njit(cache=True)
def _solve2(g, c):  # pragma: no cover - compiled
    """g^-1 c for a 2 x 2 g (Cramer's rule; g is the rigid vectors' mass matrix)."""
    det = g[0, 0] * g[1, 1] - g[0, 1] * g[1, 0]
    out = np.empty_like(c)
    for q in range(c.shape[1]):
        out[0, q] = (g[1, 1] * c[0, q] - g[0, 1] * c[1, q]) / det
        out[1, q] = (g[0, 0] * c[1, q] - g[1, 0] * c[0, q]) / det
    return out


@njit(cache=True)
def beam_function_block(s, length, p):  # pragma: no cover - compiled
    """Start vectors: the first p free-free modes of a uniform beam, ``w = cos bx - sig sin
    bx + A e^(-bx) + B e^(-b(L - x))`` (the exact mode with its growing exponentials
    rewritten as decaying ones, so any order is representable), ``theta = dw/dx``, at the
    nodes (s = (x - x0) / length), block (2 n_nodes, p).  The wavenumbers are the asymptotic
    roots ``b L = (j + 1/2) pi`` (j = 1..p; the first is 0.4 % below the exact root): a start,
    not a solution, but one with a free beam's end conditions (no moment, no shear), which
    the cosines of a slope-free end lack.  cos, sin and the exponentials advance by rotation
    and multiplication from mode to mode (round-off ~ j eps)."""
    n = s.shape[0]
    out = np.empty((2 * n, p))
    sig = np.empty(p)
    amp = np.empty(p)
    bamp = np.empty(p)
    for q in range(p):
        bl = (q + 1.5) * np.pi
        sb, cb, eb = np.sin(bl), np.cos(bl), np.exp(-bl)
        d = 1.0 - eb * eb - 2.0 * sb * eb          # (sinh bL - sin bL) 2 e^(-bL)
        sig[q] = (1.0 + eb * eb - 2.0 * cb * eb) / d
        amp[q] = 0.5 * (1.0 + sig[q])
        bamp[q] = (cb - sb - eb) / d
    for i in range(n):
        t = np.pi * s[i]
        c1, s1 = np.cos(t), np.sin(t)
        e1, f1 = np.exp(-t), np.exp(-np.pi * (1.0 - s[i]))
        cj, sj = np.cos(0.5 * t), np.sin(0.5 * t)
        ej, fj = np.exp(-0.5 * t), np.exp(-0.5 * np.pi * (1.0 - s[i]))
        for q in range(p):
            cj, sj = cj * c1 - sj * s1, sj * c1 + cj * s1
            ej *= e1
            fj *= f1
            b = (q + 1.5) * np.pi / length
            out[2 * i, q] = cj - sig[q] * sj + amp[q] * ej + bamp[q] * fj
            out[2 * i + 1, q] = b * (-sj - sig[q] * cj - amp[q] * ej + bamp[q] * fj)
    return out
