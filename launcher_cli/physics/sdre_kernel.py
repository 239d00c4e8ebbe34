"""Compiled (numba) single-case SDRE-FOS update: the same algorithm as
:func:`launcher_cli.physics.sdre_sim.sdrefos_step`'s warm path, without numpy's per-call
overhead, which dominates for matrices this small.

``fast_step(a, b, c, delta, n_sub, q, r, k_guess, n_est, ric, rank_tol)`` returns ``(K,
P, Ly, Lu, status, residual, G, H, Lk)``; FOS rebuilds the first ``n_est`` of the
``c.shape[1]`` states, given the others (known: the modelled actuator's) and the rest
are integral states (see :mod:`launcher_cli.physics.sdre`); the Riccati equation is solved
for the states ``ric`` (indices; K is zero on the others, the scheduling states), ``q``
and ``k_guess`` on those states; ``status`` is 0 on success, 1 when the Newton iteration
did not settle, P is not positive definite or a solve met an exactly singular matrix (the
caller then solves directly), 2 when C0 fails the rank test (``sigma_min / sigma_max <=
rank_tol``).

Everything is written as explicit loops over the small matrices: numba's ``@`` and
``np.linalg`` call BLAS/LAPACK, whose per-call cost (argument checks, copies to Fortran
order, and a threaded BLAS waking its threads) is larger than a 6 x 6 product, and makes the
step's time depend on how the machine's BLAS is built and threaded.  The Stein equation
of each Newton step is solved for the n (n + 1) / 2 independent entries of the symmetric
P (21 unknowns for 6 states, against 36 for the full Kronecker form), the singular values
of the rank test by one-sided Jacobi rotations (as accurate as LAPACK's SVD).
Checked against the numpy implementation in ``tests/unit/test_sdre.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["fast_step"]

_C = np.array([1.0 / float(np.prod(np.arange(1, k + 1))) for k in range(13)])


@njit(cache=True)
def _mm(a, b):  # pragma: no cover - compiled
    """a @ b by loops (row-major, the innermost loop contiguous)."""
    n, k = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for i in range(n):
        for l in range(k):
            ail = a[i, l]
            if ail != 0.0:
                for j in range(m):
                    out[i, j] += ail * b[l, j]
    return out


@njit(cache=True)
def _mtm(a, b):  # pragma: no cover - compiled
    """a.T @ b by loops."""
    k, n = a.shape
    m = b.shape[1]
    out = np.zeros((n, m))
    for l in range(k):
        for i in range(n):
            ali = a[l, i]
            if ali != 0.0:
                for j in range(m):
                    out[i, j] += ali * b[l, j]
    return out


@njit(cache=True)
def _lu_solve(a, b):  # pragma: no cover - compiled
    """Solve a x = b (b: (n, r)) in place by Gaussian elimination with partial pivoting
    (a and b are overwritten, x is left in b); False when a pivot is exactly zero."""
    n = a.shape[0]
    r = b.shape[1]
    for col in range(n):
        piv = col
        big = abs(a[col, col])
        for i in range(col + 1, n):
            v = abs(a[i, col])
            if v > big:
                big, piv = v, i
        if big == 0.0:
            return False
        if piv != col:
            for j in range(n):
                a[col, j], a[piv, j] = a[piv, j], a[col, j]
            for j in range(r):
                b[col, j], b[piv, j] = b[piv, j], b[col, j]
        inv = 1.0 / a[col, col]
        for i in range(col + 1, n):
            f = a[i, col] * inv
            if f != 0.0:
                a[i, col] = f
                for j in range(col + 1, n):
                    a[i, j] -= f * a[col, j]
                for j in range(r):
                    b[i, j] -= f * b[col, j]
    for col in range(n - 1, -1, -1):
        inv = 1.0 / a[col, col]
        for j in range(r):
            s = b[col, j]
            for t in range(col + 1, n):
                s -= a[col, t] * b[t, j]
            b[col, j] = s * inv
    return True


@njit(cache=True)
def _expm(m: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Taylor degree 12 after scaling to inf-norm <= 1/4, Paterson-Stockmeyer, squaring
    back (the algorithm of :func:`launcher_cli.physics.sdre.expm_small`)."""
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
    x2 = _mm(x, x)
    x3 = _mm(x2, x)
    x4 = _mm(x2, x2)
    c = _C
    e = np.empty((k, k))
    for i in range(k):
        for j in range(k):
            e[i, j] = c[12] * x4[i, j] + c[11] * x3[i, j] + c[10] * x2[i, j] + c[9] * x[i, j]
        e[i, i] += c[8]
    e = _mm(e, x4)
    for i in range(k):
        for j in range(k):
            e[i, j] += c[7] * x3[i, j] + c[6] * x2[i, j] + c[5] * x[i, j]
        e[i, i] += c[4]
    e = _mm(e, x4)
    for i in range(k):
        for j in range(k):
            e[i, j] += c[3] * x3[i, j] + c[2] * x2[i, j] + x[i, j]
        e[i, i] += 1.0
    for _ in range(sq):
        e = _mm(e, e)
    return e


@njit(cache=True)
def _sv_ratio(a):  # pragma: no cover - compiled
    """sigma_min / sigma_max of a (rows >= columns) by one-sided Jacobi rotations."""
    u = a.copy()
    rows, cols = u.shape
    for _ in range(60):
        rotated = False
        for p in range(cols - 1):
            for q in range(p + 1, cols):
                alpha = 0.0
                beta = 0.0
                gamma = 0.0
                for i in range(rows):
                    alpha += u[i, p] * u[i, p]
                    beta += u[i, q] * u[i, q]
                    gamma += u[i, p] * u[i, q]
                if abs(gamma) <= 1e-15 * np.sqrt(alpha * beta) or gamma == 0.0:
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + np.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / np.sqrt(1.0 + t * t)
                sn = cs * t
                for i in range(rows):
                    up = u[i, p]
                    uq = u[i, q]
                    u[i, p] = cs * up - sn * uq
                    u[i, q] = sn * up + cs * uq
        if not rotated:
            break
    smax = 0.0
    smin = np.inf
    for j in range(cols):
        s = 0.0
        for i in range(rows):
            s += u[i, j] * u[i, j]
        s = np.sqrt(s)
        smax = max(smax, s)
        smin = min(smin, s)
    return smin / max(smax, 1e-300)


@njit(cache=True)
def _stein_sym(acl, w):  # pragma: no cover - compiled
    """P = Acl' P Acl + W for symmetric W, on the n (n + 1) / 2 entries P[i, j], i <= j;
    returns (P, solved)."""
    n = acl.shape[0]
    ns = n * (n + 1) // 2
    idx = np.empty((n, n), dtype=np.int64)
    t = 0
    for i in range(n):
        for j in range(i, n):
            idx[i, j] = t
            idx[j, i] = t
            t += 1
    s = np.zeros((ns, ns))
    rhs = np.empty((ns, 1))
    for i in range(n):
        for j in range(i, n):
            row = idx[i, j]
            rhs[row, 0] = w[i, j]
            s[row, row] += 1.0
            # (Acl' P Acl)[i, j] = sum_kl Acl[k, i] P[k, l] Acl[l, j]
            for k in range(n):
                aki = acl[k, i]
                akj = acl[k, j]
                s[row, idx[k, k]] -= aki * akj
                for l in range(k + 1, n):
                    s[row, idx[k, l]] -= aki * acl[l, j] + acl[l, i] * akj
    ok = _lu_solve(s, rhs)
    p = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            p[i, j] = rhs[idx[i, j], 0]
            p[j, i] = p[i, j]
    return p, ok


@njit(cache=True)
def fast_step(a, b, c, delta, n_sub, q, r, k_guess, n_est, ric,
              rank_tol):  # pragma: no cover - compiled
    nn = a.shape[0]
    m = b.shape[1]
    p_out = c.shape[0]
    nf = c.shape[1]
    na = nn + m
    aug = np.zeros((na, na))
    for i in range(nn):
        for j in range(nn):
            aug[i, j] = a[i, j] * delta
        for j in range(m):
            aug[i, nn + j] = b[i, j] * delta
    e = _expm(aug)
    rows = np.empty((n_sub * p_out, na))
    row = np.zeros((p_out, na))
    for i in range(p_out):
        for j in range(nf):
            row[i, j] = c[i, j]
    for j in range(n_sub):
        rows[j * p_out:(j + 1) * p_out, :] = row
        row = _mm(row, e)
    en = e.copy()
    for _ in range(n_sub - 1):
        en = _mm(en, e)
    g_full = np.ascontiguousarray(en[:nn, :nn])
    h_full = np.ascontiguousarray(en[:nn, nn:])
    # the Riccati model: the states ric of the slow-rate model
    n = ric.shape[0]
    g = np.empty((n, n))
    h = np.empty((n, m))
    for i in range(n):
        for j in range(n):
            g[i, j] = g_full[ric[i], ric[j]]
        for j in range(m):
            h[i, j] = h_full[ric[i], j]
    # Hewer-Newton from k_guess
    k = np.ascontiguousarray(k_guess).copy()
    p = np.zeros((n, n))
    status = 1
    for _ in range(12):
        acl = g - _mm(h, k)
        w = q + _mtm(k, _mm(r, k))
        p, solved = _stein_sym(acl, w)
        if not solved:
            break
        hp = _mtm(h, p)                     # H'P (m, n)
        lhs = r + _mm(hp, h)
        k_new = _mm(hp, g)
        if not _lu_solve(lhs, k_new):
            break
        num = 0.0
        den = 0.0
        for i in range(m):
            for j in range(n):
                num = max(num, abs(k_new[i, j] - k[i, j]))
                den = max(den, abs(k_new[i, j]))
        step = num / max(den, 1e-300)
        k = k_new
        if step < 1e-6:
            status = 0
            break
    if status == 0:
        # positive definite P: Cholesky by hand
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
        for i in range(m):
            k_full[i, ric[j]] = k[i, j]
    # FOS gains: the first n_est states rebuilt, states n_est..nf known
    nr = n_sub * p_out
    ly = np.zeros((nf, nr))
    lu = np.zeros((nf, m))
    lk = np.zeros((nf, nf - n_est))
    if nr < n_est:
        return k_full, p, ly, lu, 2, np.inf, g_full, h_full, lk
    c0e = np.ascontiguousarray(rows[:, :n_est])
    if not _sv_ratio(c0e) > rank_tol:
        return k_full, p, ly, lu, 2, np.inf, g_full, h_full, lk
    # Ly = G[:nf, :n_est] (C0e'C0e)^-1 C0e'
    pinv = np.ascontiguousarray(c0e.T)
    if not _lu_solve(_mtm(c0e, c0e), pinv):
        return k_full, p, ly, lu, 2, np.inf, g_full, h_full, lk
    ly = _mm(np.ascontiguousarray(g_full[:nf, :n_est]), pinv)
    lyd = _mm(ly, np.ascontiguousarray(rows[:, nn:]))
    lyk = _mm(ly, np.ascontiguousarray(rows[:, n_est:nf]))
    for i in range(nf):
        for j in range(m):
            lu[i, j] = h_full[i, j] - lyd[i, j]
        for j in range(nf - n_est):
            lk[i, j] = g_full[i, n_est + j] - lyk[i, j]
    # relative Riccati residual of (P, K)
    pg = _mm(p, g)
    inner = pg - _mm(_mm(p, h), k)
    res = p - _mtm(g, inner) - q
    num = 0.0
    den = 0.0
    for i in range(n):
        for j in range(n):
            num += res[i, j] * res[i, j]
            den += p[i, j] * p[i, j]
    resid = np.sqrt(num / den)
    return k_full, p, ly, lu, status, resid, g_full, h_full, lk
