"""Compiled (numba) single-case SDRE-FOS update: the same algorithm as
:func:`launcher_cli.physics.sdre_sim.sdrefos_step`'s warm path, without numpy's per-call
overhead, which dominates for 4 x 4 matrices.

``fast_step(a, b, c, delta, n_sub, q, r, k_guess, n_est, ric, rank_tol)`` returns ``(K,
P, Ly, Lu, status, residual, G, H, Lk)``; FOS rebuilds the first ``n_est`` of the
``c.shape[1]`` states, given the others (known: the modelled actuator's) and the rest
are integral states (see :mod:`launcher_cli.physics.sdre`); the Riccati equation is solved
for the states ``ric`` (indices; K is zero on the others, the scheduling states), ``q``
and ``k_guess`` on those states; ``status`` is 0 on success, 1 when the Newton iteration
did not settle or P is not positive definite (the caller then solves directly), 2 when C0
fails the rank test (``sigma_min / sigma_max <= rank_tol``).
Checked against the numpy implementation in ``tests/test_sdre.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["fast_step"]

_C = np.array([1.0 / float(np.prod(np.arange(1, k + 1))) for k in range(13)])


@njit(cache=True)
def _expm(m: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    k = m.shape[0]
    norm = 0.0
    for i in range(k):
        s = 0.0
        for j in range(k):
            s += abs(m[i, j])
        norm = max(norm, s)
    sq = 0
    while norm > 0.25:
        norm *= 0.5
        sq += 1
    x = m / (2.0**sq)
    eye = np.eye(k)
    x2 = x @ x
    x3 = x2 @ x
    x4 = x2 @ x2
    c = _C
    e = c[12] * x4 + c[11] * x3 + c[10] * x2 + c[9] * x + c[8] * eye
    e = e @ x4 + (c[7] * x3 + c[6] * x2 + c[5] * x + c[4] * eye)
    e = e @ x4 + (c[3] * x3 + c[2] * x2 + x + eye)
    for _ in range(sq):
        e = e @ e
    return e


@njit(cache=True)
def fast_step(a, b, c, delta, n_sub, q, r, k_guess, n_est, ric,
              rank_tol):  # pragma: no cover - compiled
    n_full = a.shape[0]
    m = b.shape[1]
    p_out = c.shape[0]
    nf = c.shape[1]
    nn = n_full
    aug = np.zeros((nn + m, nn + m))
    aug[:nn, :nn] = a * delta
    aug[:nn, nn:] = b * delta
    e = _expm(aug)
    rows = np.empty((n_sub * p_out, nn + m))
    row = np.zeros((p_out, nn + m))
    row[:, :nf] = c
    for j in range(n_sub):
        rows[j * p_out:(j + 1) * p_out, :] = row
        row = row @ e
    en = e.copy()
    for _ in range(n_sub - 1):
        en = en @ e
    g_full = np.ascontiguousarray(en[:nn, :nn])
    h_full = np.ascontiguousarray(en[:nn, nn:])
    c0 = np.ascontiguousarray(rows[:, :nf])
    d0 = np.ascontiguousarray(rows[:, nn:])
    # the Riccati model: the states ric of the slow-rate model
    n = ric.shape[0]
    g = np.empty((n, n))
    h = np.empty((n, m))
    for i in range(n):
        for j in range(n):
            g[i, j] = g_full[ric[i], ric[j]]
        h[i, :] = h_full[ric[i], :]
    # Hewer-Newton from k_guess
    k = k_guess.copy()
    p = np.zeros((n, n))
    eye = np.eye(n * n)
    status = 1
    for _ in range(12):
        acl = g - h @ k
        at = acl.T.copy()
        kron = np.empty((n * n, n * n))
        for i1 in range(n):
            for i2 in range(n):
                for j1 in range(n):
                    for j2 in range(n):
                        kron[i1 * n + i2, j1 * n + j2] = at[i1, j1] * at[i2, j2]
        kt = k.T.copy()
        w = q + kt @ r @ k
        vec = np.linalg.solve(eye - kron, w.reshape(n * n))
        p = vec.reshape(n, n)
        p = 0.5 * (p + p.T)
        hp = h.T.copy() @ p
        # numba's solve returns Fortran order: keep the loop-carried gain C-contiguous
        k_new = np.ascontiguousarray(np.linalg.solve(r + hp @ h, hp @ g))
        step = np.max(np.abs(k_new - k)) / max(np.max(np.abs(k_new)), 1e-300)
        k = k_new
        if step < 1e-6:
            status = 0
            break
    if status == 0:
        # positive definite P: Cholesky by hand (numba's raises on failure)
        lchol = np.zeros((n, n))
        for i in range(n):
            for j in range(i + 1):
                s = p[i, j]
                for t in range(j):
                    s -= lchol[i, t] * lchol[j, t]
                if i == j:
                    if s <= 0.0:
                        status = 1
                        break
                    lchol[i, i] = np.sqrt(s)
                else:
                    lchol[i, j] = s / lchol[j, j]
            if status != 0:
                break
    k_full = np.zeros((m, nn))
    for j in range(n):
        k_full[:, ric[j]] = k[:, j]
    # FOS gains: the first n_est states rebuilt, states n_est..nf known
    c0e = np.ascontiguousarray(c0[:, :n_est])
    c0k = np.ascontiguousarray(c0[:, n_est:])
    ly = np.zeros((nf, n_sub * p_out))
    lu = np.zeros((nf, m))
    lk = np.zeros((nf, nf - n_est))
    if c0e.shape[0] < n_est:
        return k_full, p, ly, lu, 2, np.inf, g_full, h_full, lk
    sv = np.linalg.svd(c0e)[1]
    if not sv[n_est - 1] > rank_tol * sv[0]:
        return k_full, p, ly, lu, 2, np.inf, g_full, h_full, lk
    c0t = c0e.T.copy()
    pinv = np.ascontiguousarray(np.linalg.solve(c0t @ c0e, c0t))
    gf = np.ascontiguousarray(g_full[:nf, :nf])
    ly = np.ascontiguousarray(gf[:, :n_est]) @ pinv
    lu = np.ascontiguousarray(h_full[:nf, :]) - ly @ d0
    lk = np.ascontiguousarray(gf[:, n_est:]) - ly @ c0k
    pg = p @ g
    res = p - g.T.copy() @ (pg - p @ h @ k) - q
    resid = np.sqrt(np.sum(res * res) / np.sum(p * p))
    return k_full, p, ly, lu, status, resid, g_full, h_full, lk
