"""Frequency response of a SISO state-space loop (Hessenberg solve, modal sums) and its
transmission zeros; see :mod:`launcher_cli.physics.margins` (Method, *Evaluation*)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import scipy.linalg as sla
from numba import njit

from launcher_cli.physics.margins.common import _MODAL_COND, _MODAL_POINTS


def abcd(loop: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """(A, B, C, D, dt) as float arrays from a StateSpace, TransferFunction or tuple."""
    if isinstance(loop, tuple | list):
        a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float)) for x in loop)
        dt = 0.0
    else:
        import control

        sys = control.ss(loop) if isinstance(loop, control.TransferFunction) else loop
        a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=float))
                      for x in (sys.A, sys.B, sys.C, sys.D))
        dt = 0.0 if sys.dt is None or sys.dt is False else float(sys.dt)
    n = a.shape[0]
    if a.size == 0:
        a, b, c = np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
        n = 0
    if a.shape != (n, n) or b.shape != (n, 1) or c.shape != (1, n) or d.shape != (1, 1):
        raise ValueError(f"loop must be SISO: A {a.shape}, B {b.shape}, C {c.shape}, "
                         f"D {d.shape}")
    if not all(np.isfinite(x).all() for x in (a, b, c, d)):
        raise ValueError("loop matrices must be finite")
    return a, b, c, d, dt


class HessResponse:
    """``C (sI - A)^-1 B + D`` at many complex ``s`` through the Hessenberg form of ``A``."""

    def __init__(self, a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> None:
        self.n = a.shape[0]
        self.modal: tuple[np.ndarray, np.ndarray] | None = None
        if self.n:
            h, q = sla.hessenberg(a, calc_q=True)
            self.h = np.triu(h, -1)
            self.b = (q.T @ b[:, 0]).astype(complex)
            self.c = (c[0] @ q).astype(complex)
            # where the eigenvectors are well conditioned (relative error ~ cond(V) eps), the
            # few-point calls of the root refinement use the modal sum, O(n) per frequency
            lam, vec = np.linalg.eig(a)
            if np.all(np.isfinite(vec)) and np.linalg.cond(vec) < _MODAL_COND:
                self.modal = (lam, (c[0] @ vec) * np.linalg.solve(vec, b[:, 0]))
        self.d = float(d[0, 0])

    def __call__(self, s: np.ndarray) -> np.ndarray:
        s = np.asarray(s, dtype=complex)
        flat = s.ravel()
        out = np.empty(flat.shape, complex)
        if self.n == 0:
            out[:] = self.d
            return out.reshape(s.shape)
        if self.modal is not None and flat.size <= _MODAL_POINTS:
            lam, res = self.modal
            with np.errstate(divide="ignore", invalid="ignore"):
                return (np.sum(res[None, :] / (flat[:, None] - lam[None, :]), axis=1)
                        + self.d).reshape(s.shape)
        return self._solve(flat).reshape(s.shape)

    def _solve(self, s: np.ndarray) -> np.ndarray:
        return _hess_solve(self.h, self.b, self.c, self.d, np.ascontiguousarray(s))


@njit(cache=True, nogil=True, error_model="numpy")
def _hess_solve(h, b, c, d, s):  # pragma: no cover - compiled
    """``c (s I - h)^-1 b + d`` for upper Hessenberg ``h`` at each ``s``: Gaussian elimination
    of the one subdiagonal with partial pivoting between neighbouring rows, then back
    substitution, O(n^2) per frequency."""
    n, m = h.shape[0], s.shape[0]
    out = np.empty(m, np.complex128)
    mat = np.empty((n, n), np.complex128)
    rhs = np.empty(n, np.complex128)
    x = np.empty(n, np.complex128)
    for i in range(m):
        for r in range(n):
            rhs[r] = b[r]
            for q in range(n):
                mat[r, q] = -h[r, q]
            mat[r, r] += s[i]
        for k in range(n - 1):
            if abs(mat[k + 1, k]) > abs(mat[k, k]):
                for q in range(k, n):
                    t = mat[k, q]
                    mat[k, q] = mat[k + 1, q]
                    mat[k + 1, q] = t
                t = rhs[k]
                rhs[k] = rhs[k + 1]
                rhs[k + 1] = t
            if mat[k, k] == 0:      # then mat[k + 1, k] is 0 too: nothing to eliminate
                continue
            l = mat[k + 1, k] / mat[k, k]
            for q in range(k + 1, n):
                mat[k + 1, q] -= l * mat[k, q]
            rhs[k + 1] -= l * rhs[k]
        acc_out = d + 0j
        for k in range(n - 1, -1, -1):
            if mat[k, k] == 0:          # s is a pole: numba raises on a complex 0 division
                acc_out = complex(math.inf, math.nan)
                break
            acc = rhs[k]
            for q in range(k + 1, n):
                acc -= mat[k, q] * x[q]
            x[k] = acc / mat[k, k]
            acc_out += x[k] * c[k]
        out[i] = acc_out
    return out


def frequency_response(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                       omega: np.ndarray, delay: float = 0.0) -> np.ndarray:
    """Frequency response ``L(j omega) = (C (j omega I - A)^-1 B + D) e^(-j omega delay)``.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        SISO state-space matrices, (n, n), (n, 1), (1, n), (1, 1) (D may be a scalar).
    omega : numpy.ndarray
        Frequencies [rad/s], any shape.
    delay : float
        Pure delay [s].

    Returns
    -------
    numpy.ndarray
        Complex response, shape of ``omega``.  Computed by a Hessenberg reduction of ``A``
        and one O(n^2) elimination per frequency (exact for lightly damped modes).
    """
    a, b, c, d, _ = abcd((A, B, C, D))
    w = np.asarray(omega, dtype=float)
    return HessResponse(a, b, c, d)(1j * w) * np.exp(-1j * w * delay)


def transmission_zeros(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    n = a.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    big = np.block([[a, b], [c, d]])
    e = np.zeros((n + 1, n + 1))
    e[:n, :n] = np.eye(n)
    with np.errstate(all="ignore"):
        z = sla.eigvals(big, e)
    return z[np.isfinite(z) & (np.abs(z) < 1e12)]
