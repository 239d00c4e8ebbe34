"""Closed-loop stability: Pade delay, closed-loop poles and the Nyquist count; see
:mod:`launcher_cli.physics.margins` (Method, *Stability*)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from launcher_cli.physics.margins.common import MarginsError


def pade_ss(delay: float, order: int) -> tuple[np.ndarray, ...]:
    """State space of the [order/order] Pade approximant of e^(-s delay)."""
    k = np.arange(order + 1)
    fact = np.array([math.factorial(int(i)) for i in range(2 * order + 1)], dtype=float)
    coef = fact[2 * order - k] * fact[order] / (fact[2 * order] * fact[k] * fact[order - k])
    den = coef * delay**k                          # ascending powers of s
    num = coef * (-delay) ** k
    den_d, num_d = den[::-1] / den[-1], num[::-1] / den[-1]  # descending, monic
    n = order
    a = np.zeros((n, n))
    a[0, :] = -den_d[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    dd = num_d[0]
    c = (num_d[1:] - dd * den_d[1:])[None, :]
    return a, b, c, np.array([[dd]])


def series(g: tuple[np.ndarray, ...], p: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
    """u -> g -> p."""
    a1, b1, c1, d1 = g
    a2, b2, c2, d2 = p
    n1, n2 = a1.shape[0], a2.shape[0]
    a = np.block([[a1, np.zeros((n1, n2))], [b2 @ c1, a2]])
    return a, np.vstack([b1, b2 @ d1]), np.hstack([d2 @ c1, c2]), d2 @ d1


def closed_loop_eigs(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray) -> np.ndarray:
    den = 1.0 + d[0, 0]
    if den == 0:
        raise MarginsError("1 + D = 0: the closed loop is not proper")
    return np.linalg.eigvals(a - b @ c / den) if a.size else np.zeros(0, complex)


def nyquist_count(f_contour: Callable[[np.ndarray], np.ndarray], grid: np.ndarray,
                   f_end: complex) -> int:
    """CCW winding of 1 + L about 0 over the whole contour, from its upper half ``grid``.

    ``f_contour(grid)`` is 1 + L on the contour; ``grid[0]`` is the real-axis point
    (omega = 0) and ``f_end`` the value beyond ``grid[-1]`` (omega -> infinity or the
    Nyquist frequency), also real.
    """
    w = np.asarray(grid, dtype=float)
    fv = f_contour(w)
    for _ in range(60):
        dphi = np.abs(np.angle(fv[1:] / fv[:-1]))
        bad = np.nonzero(~(dphi <= np.pi / 4))[0]
        bad = bad[(w[bad + 1] - w[bad]) > 1e-13 * np.maximum(w[bad + 1], 1e-300)]
        if bad.size == 0:
            break
        lo, hi = w[bad], w[bad + 1]
        mid = np.where(lo > 0, np.sqrt(lo * hi), 0.5 * (lo + hi))
        fm = f_contour(mid)
        w = np.insert(w, bad + 1, mid)
        fv = np.insert(fv, bad + 1, fm)
    else:
        raise MarginsError("Nyquist count unresolved: 1 + L passes through 0 on the contour")
    if not np.all(np.isfinite(fv)) or np.any(fv == 0):
        raise MarginsError("Nyquist count unresolved: 1 + L is 0 or infinite on the contour")
    total = float(np.sum(np.angle(fv[1:] / fv[:-1]))) + float(np.angle(f_end / fv[-1]))
    n = total / np.pi
    if abs(n - round(n)) > 0.05:
        raise MarginsError(f"Nyquist count unresolved: winding {n / 2:.3f} turns")
    return int(round(n))


def subdivide(grid: np.ndarray, k: int) -> np.ndarray:
    """``grid`` with ``k - 1`` points inserted in every interval (geometric where > 0)."""
    w = np.asarray(grid, dtype=float)
    t = np.linspace(0.0, 1.0, k + 1)[1:-1]
    lo, hi = w[:-1, None], w[1:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        geo = lo * (hi / lo) ** t
    mid = np.where(lo > 0, geo, lo + (hi - lo) * t)
    return np.unique(np.concatenate([w, mid.ravel()]))


def pole_tol(lam: np.ndarray) -> float:
    return 1e-9 * max(1.0, float(np.abs(lam).max()) if lam.size else 1.0)
