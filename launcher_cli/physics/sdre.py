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
  the N output samples of the previous interval and the previous control.  With known
  states (the modelled actuator's, which the controller propagates from its own commands),
  FOS rebuilds only the first ``n_est`` states: ``C0 = [C0e, C0k]``, ``Ly = G[:, e] (C0e'
  C0e)^-1 C0e'``, ``Lu = H - Ly D0``, ``Lk = G[:, k] - Ly C0k`` and ``x_k = Ly y + Lu u +
  Lk x_known,k-1`` (:func:`fos_gains_partial`).
- One rank tolerance, :data:`RANK_TOL`: the stacked samples determine the rebuilt states
  when ``sigma_min / sigma_max`` of ``C0e`` exceeds it.  The observability index (the
  smallest N that passes), the FOS gains and the compiled kernel all use this one test, so
  an N at or above the index does not then fail in the FOS (and if the N actually used
  fails, it fails with the same test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray
from scipy.linalg.lapack import dgesv as _dgesv
from scipy.linalg.lapack import dpotrf as _dpotrf
from scipy.linalg.lapack import dpotrs as _dpotrs

__all__ = ["expm_small", "zoh_fast_slow", "FosMatrices", "fos_gains", "fos_gains_partial",
           "dare", "dare_newton", "gain", "riccati_residual", "observability_index",
           "fos_index", "uncontrollable_unstable", "SdreFailure", "RANK_TOL", "rank_ratio"]

F = NDArray[np.float64]

#: The one rank tolerance of the stacked output samples: ``sigma_min / sigma_max`` of C0 (its
#: rebuilt-state columns) must exceed it, i.e. cond(C0) < 1e7.  The least squares of FOS
#: amplifies a model error in the samples by up to 1 / sigma_min; beyond 1e7 the estimate is
#: noise (a model error of 1e-9 of the samples already costs 1 %).
RANK_TOL = 1e-7

_RANK_MSG = ("the stacked output samples C0 cannot rebuild the state: sigma_min / sigma_max "
             "= {ratio:.2e} <= {tol:g} (RANK_TOL); N is below the observability index or the "
             "outputs see the state too weakly")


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


def rank_ratio(c0: F) -> F:
    """``sigma_min / sigma_max`` of (stacked) C0; 0 when it has fewer rows than columns.
    Compared with :data:`RANK_TOL` everywhere."""
    if c0.shape[-2] < c0.shape[-1]:
        return np.zeros(c0.shape[:-2])
    sv = np.linalg.svd(c0, compute_uv=False)
    return np.asarray(sv[..., -1] / np.maximum(sv[..., 0], 1e-300), dtype=float)


def observability_index(g: F, c: F, n_max: int = 64, n_est: int | None = None) -> int:
    """Smallest N whose stacked samples ``[C; Cg; ...; Cg^(N-1)]`` pass the rank test of
    :data:`RANK_TOL` on their first ``n_est`` columns (default all: the pair's observability
    index; with known states, that of the rebuilt states given them); raises SdreFailure
    when no N up to ``n_max`` passes (numerically unobservable).  Beyond the state
    dimension the rank no longer grows (Cayley-Hamilton) but the conditioning still does,
    so the search goes on to ``n_max``."""
    n = g.shape[0]
    ne = n if n_est is None else n_est
    rows = [c]
    ratio = 0.0
    for k in range(1, n_max + 1):
        ratio = float(rank_ratio(np.vstack(rows)[:, :ne]))
        if ratio > RANK_TOL:
            return k
        rows.append(rows[-1] @ g)
    raise SdreFailure("(g, C) is not observable at the rank tolerance: " +
                      _RANK_MSG.format(ratio=ratio, tol=RANK_TOL) + f" (N = {n_max})")


def fos_index(a: F, b: F, c: F, period: float, n_est: int | None = None,
              n_max: int = 64) -> int:
    """Smallest number of subintervals N of the period T whose FOS (samples at Delta = T/N)
    passes the rank test of :data:`RANK_TOL` on the first ``n_est`` states: the
    observability index at this T, the N the FOS itself accepts.  (With T fixed, more
    samples shorten Delta: the window, not the count, decides what the outputs see.)
    Raises SdreFailure when no N up to ``n_max`` passes."""
    ne = c.shape[-1] if n_est is None else n_est
    ratio = 0.0
    for k in range(1, n_max + 1):
        ratio = float(rank_ratio(zoh_fast_slow(a, b, c, period / k, k).C0[:, :ne]))
        if ratio > RANK_TOL:
            return k
    raise SdreFailure(f"(g, C) is not observable over one period T = {period:g} s at the "
                      "rank tolerance: " +
                      _RANK_MSG.format(ratio=ratio, tol=RANK_TOL) + f" (N up to {n_max})")


def fos_gains(fm: FosMatrices) -> tuple[F, F]:
    """``Ly = G (C0'C0)^-1 C0'`` and ``Lu = H - Ly D0`` (stacked), for the first
    ``C0.shape[-1]`` states (G, H of a model augmented with integral states are cut)."""
    ly, lu, _ = fos_gains_partial(fm, fm.C0.shape[-1])
    return ly, lu


def fos_gains_partial(fm: FosMatrices, n_est: int) -> tuple[F, F, F]:
    """FOS gains for the first ``n_est`` of the ``nf = C0.shape[-1]`` states, the others
    known: ``x_k[:nf] = Ly y + Lu u + Lk x_{k-1}[n_est:nf]`` with ``Ly = G[:nf, :n_est]
    (C0e'C0e)^-1 C0e'``, ``Lu = H - Ly D0``, ``Lk = G[:nf, n_est:nf] - Ly C0k`` (stacked).
    Raises SdreFailure when C0e fails the rank test of :data:`RANK_TOL`."""
    nf = fm.C0.shape[-1]
    c0e, c0k = fm.C0[..., :n_est], fm.C0[..., n_est:]
    gg, hh = fm.G[..., :nf, :nf], fm.H[..., :nf, :]
    ratio = rank_ratio(c0e)
    if not np.all(ratio > RANK_TOL):
        raise SdreFailure(_RANK_MSG.format(ratio=float(np.min(ratio)), tol=RANK_TOL))
    c0t = np.swapaxes(c0e, -1, -2)
    if c0e.ndim == 2:
        chol, info = _dpotrf(c0t @ c0e, lower=1)
        if info != 0:     # cannot happen after the rank test; kept as a guard
            raise SdreFailure(_RANK_MSG.format(ratio=float(ratio), tol=RANK_TOL))
        pinv, _ = _dpotrs(chol, c0t, lower=1)
    else:
        pinv = np.linalg.solve(c0t @ c0e, c0t)
    ly = gg[..., :, :n_est] @ pinv
    return ly, hh - ly @ fm.D0, gg[..., :, n_est:] - ly @ c0k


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
