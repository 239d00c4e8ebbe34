"""Discrete SDRE control with fast output sampling (FOS), batched over cases.

Every function accepts stacked matrices with leading batch dimensions, so many Monte Carlo
cases advance together.

- Zero-order hold at the fast rate Delta = T/N by one exponential of the augmented matrix
  ``E = expm([[A, B], [0, 0]] Delta) = [[g, h], [0, I]]`` (REFERENCES.md, C-SDRE: Eqs.
  27-28); its powers ``E^j = [[g^j, sum_{i<j} g^i h], [0, I]]`` give the FOS blocks and
  ``E^N = [[G, H], [0, I]]`` the slow rate T, so one exponential serves both rates.
- The discrete algebraic Riccati equation ``P = G'PG - G'PH (R + H'PH)^-1 H'PG + Q`` and the
  gain ``K = (R + H'PH)^-1 H'PG`` (REFERENCES.md, C-SDRE, replacing the paper's Eqs.
  29-30) by Hewer's Newton iteration (IEEE TAC 16, 1971), warm-started from the previous
  step's gain: each step solves the Stein equation ``P = Acl' P Acl + Q + K'RK`` by its
  Kronecker form.  With Q > 0, a positive-definite P certifies that ``Acl = G - HK`` is
  Schur stable (discrete Lyapunov theorem), hence that (G, H) is stabilisable at that
  point.  Otherwise, or from a cold start, SLICOT's SB02OD (slycot) or scipy's solver gives
  the stabilising solution.
- Integral action: a model augmented with integral states (last, not measured) passes
  through the same exponential; FOS rebuilds the first ``C.shape[-1]`` states from the
  upper-left blocks (the augmented model is block triangular, so they are the plant's).
- FOS (REFERENCES.md, C-FOS: Eqs. 31-38): ``C0 = [C; Cg; ...; Cg^(N-1)]``, ``D0 = [0; Ch; ...;
  C sum_{j<N-1} g^j h]``, ``Ly = G (C0'C0)^-1 C0'``, ``Lu = H - Ly D0``; the state at kT from
  the N output samples of the previous interval and the previous control.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesv as _dgesv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

__all__ = ["expm_small", "zoh_fast_slow", "FosMatrices", "fos_gains", "dare",
           "dare_newton", "gain", "riccati_residual", "observability_index",
           "uncontrollable_unstable", "SdreFailure"]

F = NDArray[np.float64]


class SdreFailure(ArithmeticError):
    """The Riccati equation has no stabilising solution or the FOS matrix is rank deficient."""


_TAYLOR = 1.0 / np.array([float(np.prod(np.arange(1, k + 1))) for k in range(13)])


def expm_small(m: F) -> F:
    """Matrix exponential of small (stacked) matrices: Taylor degree 12 after scaling to
    inf-norm <= 1/4 and squaring back (truncation error < 3e-18 relative), the polynomial
    evaluated by Paterson-Stockmeyer (six products).

    Valid for any norm; fast for the 5x5 augmented matrices of a control step, where
    ``scipy.linalg.expm``'s Pade machinery costs more than the arithmetic.
    """
    norm = float(np.max(np.sum(np.abs(m), axis=-1)))
    s = max(0, int(np.ceil(np.log2(norm / 0.25)))) if norm > 0.25 else 0
    x = m / (2.0**s)
    eye = np.eye(m.shape[-1])
    x2 = x @ x
    x3 = x2 @ x
    x4 = x2 @ x2
    c = _TAYLOR
    e = c[12] * x4 + c[11] * x3 + c[10] * x2 + c[9] * x + c[8] * eye
    e = e @ x4 + (c[7] * x3 + c[6] * x2 + c[5] * x + c[4] * eye)
    e = e @ x4 + (c[3] * x3 + c[2] * x2 + x + eye)
    for _ in range(s):
        e = e @ e
    return e


@dataclass(frozen=True)
class FosMatrices:
    g: F     # (..., n, n) fast-rate transition
    h: F     # (..., n, m)
    G: F     # (..., n, n) slow rate T
    H: F     # (..., n, m)
    C0: F    # (..., N p, n)
    D0: F    # (..., N p, m)


def zoh_fast_slow(a: F, b: F, c: F, delta: float, n_sub: int) -> FosMatrices:
    """ZOH at Delta and T = N Delta from one augmented exponential, with the FOS blocks."""
    n, m = a.shape[-1], b.shape[-1]
    nf = c.shape[-1]            # FOS rebuilds the first nf states (the rest: integral states)
    batch = a.shape[:-2]
    aug = np.zeros(batch + (n + m, n + m))
    aug[..., :n, :n] = a * delta
    aug[..., :n, n:] = b * delta
    e = expm_small(aug)
    g, h = e[..., :n, :n], e[..., :n, n:]
    p = c.shape[-2]
    # rows [C g^j, C sum_{i<j} g^i h] = [C, 0] E^j: one product per sample
    rows = np.empty(batch + (n_sub * p, n + m))
    row = np.zeros(batch + (p, n + m))
    row[..., :nf] = c
    for j in range(n_sub):
        rows[..., j * p:(j + 1) * p, :] = row
        row = row @ e
    en = _power(e, n_sub)
    return FosMatrices(g, h, en[..., :n, :n], en[..., :n, n:], rows[..., :nf], rows[..., n:])


def _power(e: F, k: int) -> F:
    """e^k by binary powering (k >= 1)."""
    out = None
    base = e
    while k:
        if k & 1:
            out = base if out is None else out @ base
        k >>= 1
        if k:
            base = base @ base
    assert out is not None
    return out


def observability_index(g: F, c: F, n_max: int = 64) -> int:
    """Smallest N with rank [C; Cg; ...; Cg^(N-1)] = n (the pair's observability index);
    raises SdreFailure when (g, C) is unobservable."""
    n = g.shape[0]
    rows = [c]
    for k in range(1, min(n_max, n) + 1):
        o = np.vstack(rows)
        sv = np.linalg.svd(o, compute_uv=False)
        if len(sv) >= n and sv[n - 1] > 1e-10 * sv[0]:
            return k
        rows.append(rows[-1] @ g)
    raise SdreFailure("(g, C) is not observable: the measured outputs do not determine "
                      "the state")


def fos_gains(fm: FosMatrices) -> tuple[F, F]:
    """``Ly = G (C0'C0)^-1 C0'`` and ``Lu = H - Ly D0`` (stacked), for the first
    ``C0.shape[-1]`` states (G, H of a model augmented with integral states are cut)."""
    c0 = fm.C0
    n = c0.shape[-1]
    fm = FosMatrices(fm.g, fm.h, fm.G[..., :n, :n], fm.H[..., :n, :], c0, fm.D0)
    if c0.ndim == 2 and c0.shape[0] >= n:
        gram = c0.T @ c0
        chol, info = _dpotrf(gram, lower=1)
        piv = np.abs(np.diag(chol))
        if info != 0 or piv.min() <= 1e-7 * piv.max():
            raise SdreFailure("C0 has no full column rank: N is below the observability "
                              "index")
        pinv, _ = _dpotrs(chol, c0.T, lower=1)
        ly = fm.G @ pinv
        return ly, fm.H - ly @ fm.D0
    c0t = np.swapaxes(c0, -1, -2)
    gram = c0t @ c0
    # rank test on the Cholesky pivots of C0'C0: (sigma_min / sigma_max)^2 ~ pivot ratio
    try:
        chol = np.linalg.cholesky(gram)
        piv = np.abs(np.diagonal(chol, axis1=-2, axis2=-1))
        full = c0.shape[-2] >= n and bool(np.all(piv.min(axis=-1) > 1e-7 * piv.max(axis=-1)))
    except np.linalg.LinAlgError:
        full = False
    if not full:
        raise SdreFailure("C0 has no full column rank: N is below the observability index")
    pinv = np.linalg.solve(gram, c0t)
    ly = fm.G @ pinv
    return ly, fm.H - ly @ fm.D0


def gain(g: F, h: F, r: F, p: F) -> F:
    """``K = (R + H'PH)^-1 H'PG`` (stacked)."""
    ht = np.swapaxes(h, -1, -2)
    return np.asarray(np.linalg.solve(r + ht @ p @ h, ht @ p @ g), dtype=float)


def riccati_residual(g: F, h: F, q: F, r: F, p: F, k: F | None = None) -> F:
    """Relative residual ``||P - G'PG + G'PH (R + H'PH)^-1 H'PG - Q|| / ||P||``
    (``k``, the gain of this P, saves its solve)."""
    gt = np.swapaxes(g, -1, -2)
    if k is None:
        k = gain(g, h, r, p)
    pg = p @ g
    res = p - gt @ (pg - p @ h @ k) - q
    return np.asarray(np.sqrt(np.sum(res * res, axis=(-2, -1)) / np.sum(p * p, axis=(-2, -1))),
                      dtype=float)


def dare(g: F, h: F, q: F, r: F) -> F:
    """Stabilising DARE solution, one case: SLICOT SB02OD through slycot, else scipy."""
    try:
        from slycot import sb02od

        n, m = h.shape
        out = sb02od(n, m, g, h, q, r, "D")
        p = np.asarray(out[0])
    except ImportError:  # pragma: no cover - slycot is a dependency
        p = sla.solve_discrete_are(g, h, q, r)
    except Exception as exc:     # slycot raises its own error classes
        raise SdreFailure(f"the Riccati equation has no stabilising solution ({exc})") \
            from None
    return 0.5 * (p + p.T)


def dare_newton(g: F, h: F, q: F, r: F, k0: F, tol: float = 1e-6,
                max_iter: int = 12) -> tuple[F, F, NDArray[np.bool_]]:
    """Hewer's Newton iteration from gains ``k0`` (stacked); returns P, K, converged.

    Stops when the relative gain step is below ``tol``: the iteration converges
    quadratically, so the gain's error is then of order ``tol^2`` (1e-12 by default; the
    benchmark checks the gains against scipy's solver to 1e-9).  ``converged`` is False
    where the iteration did not settle or P is not positive definite (then ``k0`` was not
    stabilising: fall back to :func:`dare`).
    """
    n = g.shape[-1]
    batch = g.shape[:-2]
    if not batch:
        return _dare_newton_2d(g, h, q, r, k0, tol, max_iter)
    eye = np.eye(n * n)
    k = k0
    p = np.zeros(g.shape)
    step = np.full(batch, np.inf)
    for _ in range(max_iter):
        acl = g - h @ k
        at = np.swapaxes(acl, -1, -2)
        w = q + np.swapaxes(k, -1, -2) @ r @ k
        if batch:
            kron = np.einsum("...ij,...kl->...ikjl", at, at).reshape(batch + (n * n, n * n))
        else:
            kron = np.kron(at, at)
        # vec(P) row-major: P = Acl' P Acl + W  <=>  (I - Acl' (x) Acl') vec(P) = vec(W)
        vec = np.linalg.solve(eye - kron, w.reshape(batch + (n * n, 1)))
        p = vec.reshape(g.shape)
        p = 0.5 * (p + np.swapaxes(p, -1, -2))
        k_new = gain(g, h, r, p)
        step = np.max(np.abs(k_new - k), axis=(-2, -1)) / np.maximum(
            np.max(np.abs(k_new), axis=(-2, -1)), 1e-300)
        k = k_new
        if np.all(step < tol):
            break
    ok = np.asarray(step < tol)
    # positive definiteness certifies a stabilising solution when Q > 0
    try:
        np.linalg.cholesky(p)
    except np.linalg.LinAlgError:
        ok = ok & (np.linalg.eigvalsh(p)[..., 0] > 0)
    return p, k, ok


def _dare_newton_2d(g: F, h: F, q: F, r: F, k0: F, tol: float, max_iter: int
                    ) -> tuple[F, F, NDArray[np.bool_]]:
    """The single-case Newton iteration with LAPACK's dgesv called directly (the numpy
    wrappers cost more than the 16 x 16 solve itself)."""
    n = g.shape[0]
    eye = np.eye(n * n)
    ht = h.T
    k = k0
    p = np.zeros_like(g)
    step = np.inf
    for _ in range(max_iter):
        at = (g - h @ k).T
        kron = (at[:, None, :, None] * at[None, :, None, :]).reshape(n * n, n * n)
        w = q + k.T @ r @ k
        _, _, vec, info = _dgesv(eye - kron, w.reshape(n * n, 1))
        if info != 0:
            return p, k, np.asarray(False)
        p = vec.reshape(n, n)
        p = 0.5 * (p + p.T)
        hp = ht @ p
        _, _, k_new, info = _dgesv(r + hp @ h, hp @ g)
        if info != 0:
            return p, k, np.asarray(False)
        step = float(np.max(np.abs(k_new - k)) / max(float(np.max(np.abs(k_new))), 1e-300))
        k = k_new
        if step < tol:
            break
    ok = step < tol
    if ok:
        _, info = _dpotrf(p)
        ok = info == 0
    return p, k, np.asarray(ok)


def uncontrollable_unstable(g: F, h: F, tol: float = 1e-9) -> list[complex]:
    """Eigenvalues of g with |lambda| >= 1 that H cannot reach (PBH rank test)."""
    out = []
    n = g.shape[0]
    for lam in np.linalg.eigvals(g):
        if abs(lam) >= 1.0 - 1e-12:
            m = np.hstack([g - lam * np.eye(n), h])
            sv = np.linalg.svd(m, compute_uv=False)
            if sv[-1] < tol * max(sv[0], 1.0):
                out.append(complex(lam))
    return out
