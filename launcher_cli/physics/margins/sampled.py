"""Batched margins of sampled loops without building them: the zero-order-hold equivalent of
a continuous plant in closed modal form, in series with a discrete controller, on a compiled
crossing kernel; see :mod:`launcher_cli.physics.margins`.

ZOH with a fractional delay (derivation; Franklin, Powell and Workman, Digital Control of
Dynamic Systems, sec. 4.3.4, for the state-space form it reproduces).  The plant
``P(s) = sum_k r_k / (s - lambda_k)`` (strictly proper) is driven by ``u`` held over each
sample ``[kT, (k+1)T)`` and delayed by ``tau = m T + theta``, ``0 <= theta < T``; its output
is read at ``nT``.  The response to the pulse ``u(0) = 1`` is
``h[n] = sum_k r_k int e^(lambda_k (nT - s)) ds`` over ``s`` in ``[tau, tau + T)`` up to
``nT``: zero for ``n <= m``; ``r (e^(lambda (T - theta)) - 1) / lambda`` at ``n = m + 1``
(the part ``[tau, (m + 1) T)``); ``r e^(lambda (T - theta)) (e^(lambda T) - 1) / lambda
p^(n - m - 2)`` for ``n >= m + 2``, ``p = e^(lambda T)``.  Its z-transform is

    ``G_d(z) = z^-(m+1) [a0 + sum_k b_k / (z - p_k)]``,
    ``a0 = sum_k r_k (T - theta) phi1(lambda_k (T - theta))``,
    ``b_k = r_k e^(lambda_k (T - theta)) T phi1(lambda_k T)``

with ``phi1(x) = (e^x - 1) / x`` (= 1 at 0, evaluated through ``expm1``, so a pole at or
near zero is exact).  ``b_k = a1_k p_k`` with ``a1 = r (1 - e^(-lambda T))
e^(lambda (T - theta)) / lambda``.

Series with the controller ``K_i(z) = D_i + sum_j c_ij / (z - q_j)`` (one per plant output
i, the ``discrete_controller`` realisation): partial fractions of
``L~(z) = sum_i K_i(z) G~_i(z)`` have the poles ``p_k`` (residue
``sum_i b_ik K_i(p_k)``) and ``q_j`` (residue ``sum_i c_ij G~_i(q_j)``) and the constant
``sum_i D_i a0_i``; ``L(z) = z^-(m+1) L~(z)``.  On the unit circle ``z = e^(j w T)`` the
delay is the pure phase ``-w T (m + 1)``.

Ill-conditioned cases (the plant's or controller's eigenvector matrix with condition
above ``cond_limit``, a controller pole within ``1e-8`` of a plant pole: repeated poles
or a near pole-zero cancellation the partial fractions cannot carry) are flagged in
``ill_conditioned``: their numbers are not to be used (the caller evaluates them exactly).

Closed-loop stability: the eigenvalues of ``x(k+1) = diag(P) x + g d_(m+1)``,
``d_1(k+1) = -(h x + D d_(m+1))``, ``d_(j+1)(k+1) = d_j(k)`` (the modal realisation of
``L`` with its ``m + 1`` delay states, ``g h = R`` balanced), unstable where
``|z| > 1 + 1e-9 max(1, max |P|)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from launcher_cli.physics.margins.classify import classify
from launcher_cli.physics.margins.common import T_BATCH, MarginsError, threaded
from launcher_cli.physics.margins.crossings import padded_crossings, phase_360
from launcher_cli.physics.margins.scan import eval_sampled, scan_crossings

__all__ = ["zoh_modal", "batch_sampled_margins"]

N_BASE_SAMPLED = 128           # log-spaced base points over [lo, pi / T)


def _phi1(x: np.ndarray) -> np.ndarray:
    """``(e^x - 1) / x`` for complex ``x`` (1 at 0), accurate near 0 through ``expm1``."""
    x = np.asarray(x, dtype=complex)
    re, im = x.real, x.imag
    # expm1(a + jb) = expm1(a) cos b - 2 sin^2(b / 2) + j e^a sin b, no cancellation
    num = (np.expm1(re) * np.cos(im) - 2.0 * np.sin(0.5 * im) ** 2
           + 1j * np.exp(re) * np.sin(im))
    small = np.abs(x) < 1e-300
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / np.where(small, 1.0, x)
    return np.where(small, 1.0 + 0j, out)


def zoh_modal(lam: np.ndarray, res: np.ndarray, dt: float, delay: np.ndarray | float
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The zero-order-hold equivalent of a modal plant with a delay, in closed form.

    Parameters
    ----------
    lam : numpy.ndarray
        Continuous poles (..., n) [1/s].
    res : numpy.ndarray
        Residues (..., n_out, n) of ``P(s) = sum_k res_k / (s - lam_k)`` (strictly proper).
    dt : float
        Sample period T [s].
    delay : float or numpy.ndarray
        Pure input delay tau >= 0 [s] (scalar or shape ``lam.shape[:-1]``).

    Returns
    -------
    p : numpy.ndarray
        Discrete poles ``e^(lam T)`` (..., n).
    a0 : numpy.ndarray
        Constant term (..., n_out) of ``G~(z) = a0 + sum_k b_k / (z - p_k)``.
    b : numpy.ndarray
        Residues (..., n_out, n); ``G_d(z) = z^-(m+1) G~(z)``.
    m1 : numpy.ndarray
        ``m + 1`` [samples] (integer, shape of the batch), ``m = floor(tau / T)``.
    """
    lam = np.asarray(lam, dtype=complex)
    res = np.asarray(res, dtype=complex)
    tau = np.broadcast_to(np.asarray(delay, dtype=float), lam.shape[:-1])
    if np.any(tau < 0) or not np.all(np.isfinite(tau)):
        raise ValueError("the delay must be finite and >= 0")
    m = np.floor(tau / dt + 1e-12)
    theta = np.maximum(tau - m * dt, 0.0)[..., None]            # (..., 1)
    rest = dt - theta
    p = np.exp(lam * dt)
    a0 = (res * (rest * _phi1(lam * rest))[..., None, :]).sum(axis=-1)
    b = res * (np.exp(lam * rest) * dt * _phi1(lam * dt))[..., None, :]
    return p, a0, b, m.astype(np.int64) + 1


@njit(cache=True, nogil=True)
def _dmag(pz, rz, d, dt, w):  # pragma: no cover - compiled
    """``|d + sum r / (z - p)|`` at ``z = e^(jwT)``, in real arithmetic (``r conj(z - p) /
    |z - p|^2``: no complex division, whose scaling branches cost twice as much)."""
    zr, zi = math.cos(w * dt), math.sin(w * dt)
    gr, gi = d.real, d.imag
    for k in range(pz.shape[0]):
        er, ei = zr - pz[k].real, zi - pz[k].imag
        q = 1.0 / (er * er + ei * ei)
        rr, ri = rz[k].real, rz[k].imag
        gr += (rr * er + ri * ei) * q
        gi += (ri * er - rr * ei) * q
    return math.hypot(gr, gi)


@njit(cache=True, nogil=True)
def _dmag2(pz, rz, d, dt, w):  # pragma: no cover - compiled
    """``F = |G~|^2`` at ``z = e^(jwT)`` and its first two derivatives in ``w``, ``G~ = d +
    sum r / (z - p)``: with ``S_n = sum r / (z - p)^n``, ``G~' = -jTz S_2`` and ``G~'' =
    T^2 z S_2 - 2 T^2 z^2 S_3``; ``F' = 2 Re(conj(G~) G~')``, ``F'' = 2 (|G~'|^2 +
    Re(conj(G~) G~''))``."""
    z = complex(math.cos(w * dt), math.sin(w * dt))
    g = d + 0j
    s2 = 0j
    s3 = 0j
    for k in range(pz.shape[0]):
        e = z - pz[k]
        q = 1.0 / (e.real * e.real + e.imag * e.imag)
        inv = complex(e.real * q, -e.imag * q)
        t = rz[k] * inv
        g += t
        t = t * inv
        s2 += t
        s3 += t * inv
    jtz = complex(0.0, dt) * z
    g1 = -jtz * s2
    g2 = dt * dt * z * (s2 - 2.0 * z * s3)
    gc = g.conjugate()
    f1 = 2.0 * (gc * g1).real
    f2 = 2.0 * ((g1.real * g1.real + g1.imag * g1.imag) + (gc * g2).real)
    return g.real * g.real + g.imag * g.imag, f1, f2


@njit(cache=True, nogil=True)
def _dpeak(pk, rk, dd, dt, x, lo, hi):  # pragma: no cover - compiled
    """The local maximum of ``|G~|`` in ``(lo, hi)`` reached from the sample ``x`` (higher
    than the samples ``lo`` and ``hi``, its neighbours): each step is Newton's on ``1 / F``,
    ``F = |G~|^2``, from the highest point so far (``x + F F' / (2 F'^2 - F F'')``; exact in
    one step on a lone resonance, ``1 / F`` a parabola), halving the bracket on the side
    ``F'`` points to where that step leaves it or ``1 / F`` is not convex there; a lower point
    narrows the bracket on its side (the bracket always holds the highest point), to a step
    of ``1e-13 x``.  Returns the highest value of ``|G~|`` met and its frequency."""
    fb, f1, f2 = _dmag2(pk, rk, dd, dt, x)
    wb = x
    for _ in range(100):
        if f1 == 0.0:
            break
        den = 2.0 * f1 * f1 - fb * f2
        xn = wb + f1 * fb / den if den > 0.0 else lo - 1.0
        if not (xn > lo and xn < hi):
            xn = 0.5 * (wb + (hi if f1 > 0.0 else lo))
        if abs(xn - wb) <= 1e-13 * abs(wb):
            break
        f, g1, g2 = _dmag2(pk, rk, dd, dt, xn)
        if f > fb:
            if xn > wb:
                lo = wb
            else:
                hi = wb
            fb, f1, f2, wb = f, g1, g2, xn
        elif xn > wb:
            hi = xn
        else:
            lo = xn
        if hi - lo <= 1e-13 * abs(hi):
            break
    return math.sqrt(fb), wb


@njit(cache=True, nogil=True)
def _climb(pk, rk, dd, dt, xs, vs, cnt, blo, bhi, open_lo, open_hi, best, wbest
           ):  # pragma: no cover - compiled
    """From every local maximum of the samples ``|G~(xs[i])| = vs[i]`` (``i < cnt``,
    ascending in ``[blo, bhi]``) to the local maximum of ``|G~|`` between its neighbours
    (the band's end beyond the first or last sample).  ``open_lo`` / ``open_hi``: the
    samples go on below / above the first / last one outside this set (a resonance's
    pattern, not cut by the band): that end sample is not a start (the function may rise
    beyond it, towards another resonance that has its own search).  ``best`` / ``wbest``:
    the highest so far."""
    for i in range(cnt):
        if (i > 0 and vs[i - 1] >= vs[i]) or (i + 1 < cnt and vs[i + 1] > vs[i]):
            continue
        if (i == 0 and open_lo) or (i == cnt - 1 and open_hi):
            continue
        b1, w1 = _dpeak(pk, rk, dd, dt, xs[i], xs[i - 1] if i > 0 else blo,
                        xs[i + 1] if i + 1 < cnt else bhi)
        if b1 > best:
            best, wbest = b1, w1
    return best, wbest


@njit(cache=True, nogil=True)
def _sampled_kernel(pz, rz, d, nd, dt, lo, tb, nbase, maxc, mode_w, band, tol
                    ):  # pragma: no cover - compiled
    nl, n = pz.shape
    nm = mode_w.shape[1]
    wg = np.full((nl, maxc), np.nan)
    lg = np.full((nl, maxc), np.nan + 0j)
    wp = np.full((nl, maxc), np.nan)
    lp = np.full((nl, maxc), np.nan + 0j)
    ng = np.zeros(nl, np.int64)
    npc = np.zeros(nl, np.int64)
    overflow = np.zeros(nl, np.bool_)
    lost = np.zeros(nl, np.bool_)
    peaks = np.full((nl, nm), np.nan)
    stack_a = np.empty(64)
    stack_b = np.empty(64)
    px = np.empty(max(48, tb.shape[0]))
    pv = np.empty(max(48, tb.shape[0]))
    w_ny = math.pi / dt
    for il in range(nl):
        pk, rk, dd, ndl = pz[il], rz[il], d[il], nd[il]
        # continuous equivalents of the poles: sigma, omega_d in (0, pi / T]
        sc = np.empty(n, np.complex128)
        for k in range(n):
            if abs(pk[k]) > 0:
                sc[k] = np.log(pk[k]) / dt
            else:
                sc[k] = complex(-np.inf, 0.0)
        lg0, lg1 = math.log(lo[il]), math.log(w_ny)
        cnt = nbase
        for k in range(n):
            if sc[k].imag > 0 and -sc[k].real <= 0.5 * sc[k].imag:
                cnt += tb.shape[0]
        grid = np.empty(cnt)
        j = 0
        for i in range(nbase):
            grid[j] = math.exp(lg0 + (lg1 - lg0) * i / nbase)      # below pi / T
            j += 1
        for k in range(n):
            if sc[k].imag > 0 and -sc[k].real <= 0.5 * sc[k].imag:
                sig = max(abs(sc[k].real), 1e-12 * sc[k].imag)
                for t in tb:
                    x = sc[k].imag + t * sig
                    grid[j] = min(max(x, lo[il]), w_ny * (1.0 - 1e-12))
                    j += 1
        grid = np.unique(grid)
        m = grid.shape[0]
        lv = np.empty(m, np.complex128)
        dl = np.empty(m, np.complex128)
        for i in range(m):
            lv[i], dl[i] = eval_sampled(pk, rk, dd, dt, ndl, grid[i])
        # phase crossings at 0 (z = 1) and at pi / T (z = -1) where L is real negative
        sing0 = False
        singe = False
        l0 = dd + 0j
        le = dd + 0j
        for k in range(n):
            if abs(pk[k] - 1.0) <= tol[il]:
                sing0 = True
            else:
                l0 += rk[k] / (1.0 - pk[k])
            if abs(pk[k] + 1.0) <= tol[il]:
                singe = True
            else:
                le += rk[k] / (-1.0 - pk[k])
        if ndl % 2 == 1:
            le = -le
        if not sing0 and l0.real < 0:
            wp[il, 0] = 0.0
            lp[il, 0] = l0.real + 0j
            npc[il] = 1
        ng[il], npc[il], ov, ls = scan_crossings(1, pk, rk, dd, dt, ndl, grid, lv, dl, wg[il],
                                                  lg[il], ng[il], wp[il], lp[il], npc[il],
                                                  maxc, stack_a, stack_b)
        overflow[il] |= ov
        lost[il] |= ls
        if not singe and le.real < 0:
            if npc[il] < maxc:
                wp[il, npc[il]] = w_ny
                lp[il, npc[il]] = le.real + 0j
                npc[il] += 1
            else:
                overflow[il] = True
        # mode peaks: max |L| over each band [w / (1 + band), min(w (1 + band), top)],
        # top 1.5 x the Nyquist frequency (as the exact engine), on 48 log points plus the
        # images 2 pi k / T +- omega_d (+ t sigma) of every lightly damped pole; from every
        # local maximum of those samples, Newton on d|L|^2/dw between its neighbours
        # (_climb): the highest local maximum met
        wtop = 1.5 * w_ny
        for jm in range(nm):
            wm = mode_w[il, jm]
            if not np.isfinite(wm):
                continue
            blo, bhi = wm / (1.0 + band), min(wm * (1.0 + band), wtop)
            if not bhi > blo:
                continue
            best, wbest = -1.0, blo
            for i in range(48):
                px[i] = blo * math.exp(math.log(bhi / blo) * i / 47)
                pv[i] = _dmag(pk, rk, dd, dt, px[i])
            best, wbest = _climb(pk, rk, dd, dt, px, pv, 48, blo, bhi, False, False, best,
                                 wbest)
            ws = 2.0 * math.pi / dt
            for k in range(n):
                if not (sc[k].imag > 0 and -sc[k].real <= 0.5 * sc[k].imag):
                    continue
                sig = max(abs(sc[k].real), 1e-12 * sc[k].imag)
                kmax = int(bhi / ws) + 1
                for kk in range(kmax + 1):
                    for sgn in (-1.0, 1.0):
                        cen = kk * ws + sgn * sc[k].imag
                        if cen < blo - 24 * sig or cen > bhi + 24 * sig:
                            continue
                        # every resonance (image) its own local search: the highest one
                        # need not be the best point of a coarse grid
                        cnt = 0
                        for t in tb:
                            x = cen + t * sig
                            if blo <= x <= bhi:
                                px[cnt] = x
                                pv[cnt] = _dmag(pk, rk, dd, dt, x)
                                cnt += 1
                        best, wbest = _climb(pk, rk, dd, dt, px, pv, cnt, blo, bhi,
                                             cen + tb[0] * sig >= blo,
                                             cen + tb[-1] * sig <= bhi, best, wbest)
            peaks[il, jm] = 20.0 * math.log10(best) if best > 0 else -np.inf
    return wg, lg, ng, wp, lp, npc, overflow, lost, peaks


def _modal(a: np.ndarray, b: np.ndarray, c: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poles, residues (nl, n_out, n) and eigenvector-matrix condition of stacked systems."""
    n = a.shape[1]
    if n == 0:
        nl = a.shape[0]
        return (np.zeros((nl, 0), complex), np.zeros((nl, c.shape[1], b.shape[2], 0), complex),
                np.ones(nl))
    lam, vec = np.linalg.eig(a)
    lam, vec = lam.astype(complex), vec.astype(complex)
    cond = np.linalg.cond(vec)
    cond = np.where(np.isfinite(cond), cond, np.inf)
    try:
        wb = np.linalg.solve(vec, b.astype(complex))                 # (nl, n, n_in)
    except np.linalg.LinAlgError:
        wb = np.full(b.shape, np.nan + 0j)
        cond = np.full(a.shape[0], np.inf)
    cv = c.astype(complex) @ vec                                     # (nl, n_out, n)
    # res[l, o, i, k] = cv[l, o, k] wb[l, k, i]
    res = cv[:, :, None, :] * np.swapaxes(wb, 1, 2)[:, None, :, :]
    return lam, res, cond


def batch_sampled_margins(A: np.ndarray, B: np.ndarray, C: np.ndarray, delay: np.ndarray,
                          dt: float, Ak: np.ndarray, Bk: np.ndarray, Ck: np.ndarray,
                          Dk: np.ndarray, *, mode_omega: np.ndarray | None = None,
                          band: float = 0.25, max_crossings: int = 64,
                          cond_limit: float = 1e8, workers: int | None = None,
                          closed_loop: bool = True) -> dict[str, np.ndarray]:
    """Crossings, classified margins, mode peaks and closed-loop stability of many sampled
    loops: a continuous plant through a zero-order hold, then a discrete controller.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Continuous plants (n_loops, n, n), (n_loops, n, 1), (n_loops, n_out, n): the
        command to the sensed outputs (strictly proper, SI).
    delay : numpy.ndarray
        Pure input delay of each plant (n_loops,) [s].
    dt : float
        Sample period [s].
    Ak, Bk, Ck, Dk : numpy.ndarray
        Discrete controllers (n_loops, nk, nk), (n_loops, nk, n_out), (n_loops, 1, nk),
        (n_loops, 1, n_out): the sampled outputs to the command (negative feedback,
        ``L = K G``).
    mode_omega : numpy.ndarray, optional
        Mode frequencies (n_loops, n_modes) [rad/s] (NaN: absent) for the classification
        bands and the peaks.
    band : float
        Relative half-width of a mode band [1].
    max_crossings : int
        Padding width of the crossing arrays.
    cond_limit : float
        Largest eigenvector-matrix condition number accepted [1].
    workers : int, optional
        Threads sharing the loops (default: the machine's cores).
    closed_loop : bool
        Count the closed-loop eigenvalues (False: ``n_unstable`` and ``marginal`` are -1,
        for a caller that judges stability on another loop; a quarter of the work saved).

    Returns
    -------
    dict[str, numpy.ndarray]
        As :func:`~launcher_cli.physics.margins.batch_margins` (``wc``, ``pm``, ``dm``,
        ``w180``, ``gm``, ``n_gain``, ``n_phase``, the sources and the classified margins
        ``aero_gain_margin``, ``rigid_gain_margin`` [dB], ``phase_margin`` [deg],
        ``delay_margin``, ``rigid_delay_margin`` [s], ``crossover_omega`` [rad/s]),
        ``mode_peak_gain_db`` and ``mode_phase_margin_deg`` (n_loops, n_modes) [dB, deg],
        ``n_unstable`` (closed-loop eigenvalues with ``|z| > 1 + tol``), ``marginal``
        (``||z| - 1| <= tol``) and ``ill_conditioned`` (bool: the numbers of that loop are
        not valid; evaluate it exactly).  Crossings on ``[0, pi / T]``, delay margins in
        seconds.
    """
    a = np.asarray(A, dtype=float)
    b = np.asarray(B, dtype=float)
    c = np.asarray(C, dtype=float)
    nl = a.shape[0]
    tau = np.broadcast_to(np.asarray(delay, dtype=float), (nl,)).copy()
    ak, bk = np.asarray(Ak, dtype=float), np.asarray(Bk, dtype=float)
    ck, dk = np.asarray(Ck, dtype=float), np.asarray(Dk, dtype=float)
    ak, bk, ck, dk = (np.broadcast_to(x, (nl,) + x.shape[-2:]) for x in (ak, bk, ck, dk))
    shared_k = nl > 0 and all(x.strides[0] == 0 for x in (ak, bk, ck, dk))
    mw = (np.zeros((nl, 0)) if mode_omega is None
          else np.asarray(mode_omega, dtype=float).reshape(nl, -1))

    def core(k: slice) -> tuple[np.ndarray, ...]:
        lam, res, cond_p = _modal(a[k], b[k], c[k])
        res = res[:, :, 0, :]                                      # (nl, n_out, n)
        p, a0, bb, nd = zoh_modal(lam, res, dt, tau[k])
        if shared_k:
            # one controller for every loop: its modal form once
            q1, rc1, ck1 = _modal(ak[:1], bk[:1], ck[:1])
            nk_ = p.shape[0]
            q, rc = np.repeat(q1, nk_, axis=0), np.repeat(rc1, nk_, axis=0)
            cond_k = np.repeat(ck1, nk_, axis=0)
        else:
            q, rc, cond_k = _modal(ak[k], bk[k], ck[k])
        rc = rc[:, 0, :, :]                                        # (nl, n_out, nk)
        d_k = dk[k][:, 0, :]                                       # (nl, n_out)
        with np.errstate(divide="ignore", invalid="ignore"):
            # K_i at the plant poles, G~_i at the controller poles
            kp = d_k[:, :, None] + (rc[:, :, :, None] / (p[:, None, None, :]
                                                         - q[:, None, :, None])).sum(axis=2)
            gq = a0[:, :, None] + (bb[:, :, None, :] / (q[:, None, :, None]
                                                        - p[:, None, None, :])).sum(axis=3)
            r_p = (bb * kp).sum(axis=1)                           # (nl, n)
            r_q = (rc * gq).sum(axis=1)                           # (nl, nk)
        d0 = (d_k * a0).sum(axis=1)
        pz = np.concatenate([p, q], axis=1)
        rz = np.concatenate([r_p, r_q], axis=1)
        big = np.maximum(1.0, np.abs(pz).max(axis=1, initial=0.0))
        sep = (np.abs(p[:, :, None] - q[:, None, :]).min(axis=(1, 2), initial=np.inf)
               if p.shape[1] and q.shape[1] else np.full(pz.shape[0], np.inf))
        bad = ((cond_p > cond_limit) | (cond_k > cond_limit) | (sep < 1e-8 * big)
               | ~np.isfinite(rz).all(axis=1) | ~np.isfinite(d0))
        rz = np.where(bad[:, None], 0.0, rz)
        d0 = np.where(bad, 0.5, d0.real).astype(complex)      # |L| = 1/2: no crossing
        tol = 1e-9 * big
        # search range: a tenth of the smallest nonzero continuous-equivalent pole, at most
        # a ten-thousandth of the Nyquist frequency (as discrete_loop_margins)
        w_ny = math.pi / dt
        with np.errstate(divide="ignore", invalid="ignore"):
            sc = np.abs(np.log(np.where(pz != 0, pz, np.nan)) / dt)
        feats = np.where(np.isfinite(sc) & (sc > 1e-9 * np.maximum(1.0, np.nanmax(
            np.where(np.isfinite(sc), sc, np.nan), axis=1, initial=0.0))[:, None]), sc,
            np.inf)
        lo = np.minimum(feats.min(axis=1, initial=np.inf) / 10, w_ny / 1e4)
        out = _sampled_kernel(pz, rz, d0, nd, dt, lo, T_BATCH, N_BASE_SAMPLED,
                              max_crossings, mw[k], band, tol)
        if closed_loop:
            n_uns, marg = _closed_loop(pz, rz, d0, nd, tol)
        else:
            n_uns = marg = np.full(pz.shape[0], -1, np.int64)
        return (*out, n_uns, marg, bad)

    (wg, lg, ng, wp, lp, npc, over, lost, peaks, n_uns, marg, bad) = threaded(core, nl,
                                                                              workers, 32)
    if (over & ~bad).any():
        raise MarginsError(f"more than {max_crossings} crossings in sampled loop(s) "
                           f"{np.nonzero(over & ~bad)[0][:5].tolist()}: raise max_crossings")
    if (lost & ~bad).any():
        raise MarginsError(f"a crossing lost in refinement in sampled loop(s) "
                           f"{np.nonzero(lost & ~bad)[0][:5].tolist()}")
    x = padded_crossings(wg, lg, ng, wp, lp, npc)
    wg, lp, pm, dm, wp, gdb_p = x["wc"], x["phase_lv"], x["pm"], x["dm"], x["w180"], x[
        "phase_gain_db"]
    with np.errstate(invalid="ignore", divide="ignore"):
        cls = classify(wg, pm, dm, wp, gdb_p, mw.reshape(nl, 1, -1), None, band)
        mpm = np.full(mw.shape, np.nan)
        for j in range(mw.shape[1]):
            inb = np.abs(np.log(wg / mw[:, j:j + 1])) <= np.log1p(band)
            sel = np.where(np.isfinite(pm) & inb, np.abs(pm), np.inf).min(axis=1)
            mpm[:, j] = np.where(np.isfinite(sel), sel, np.nan)
    return {"n_gain": ng, "n_phase": npc, "wc": wg, "pm": pm, "dm": dm,
            "gain_phase_deg": x["gain_phase_deg"], "gain_gain_db": x["gain_gain_db"],
            "w180": wp, "gm": -gdb_p, "phase_gain_db": gdb_p, "phase_phase_deg": phase_360(lp),
            "mode_peak_gain_db": peaks, "mode_phase_margin_deg": mpm,
            "n_unstable": n_uns, "marginal": marg, "ill_conditioned": bad, **cls}


def _closed_loop(pz: np.ndarray, rz: np.ndarray, d0: np.ndarray, nd: np.ndarray,
                 tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unstable and marginal closed-loop eigenvalue counts of the modal realisations
    (grouped by delay length and by the number of complex pole pairs, one batched
    eigenvalue call per group).

    The poles of a real loop come in exact conjugate pairs (the eigenvalues of real
    matrices, through ``exp``): each pair ``(p, conj p)`` with the residue ``r`` of its
    upper member is realised as the real block ``[[Re p, -Im p], [Im p, Re p]]`` (input
    ``(s, 0)``, output ``2 (Re r, -Im r) / s``, ``s = sqrt |r|``), a real pole by itself,
    so the closed-loop matrix is real and its eigenvalues cost a quarter of the complex
    one's.  A loop whose poles are not so paired is realised in complex form."""
    nl, n = pz.shape
    n_uns = np.zeros(nl, np.int64)
    marg = np.zeros(nl, np.int64)
    up, lo = pz.imag > 0, pz.imag < 0
    n_up = up.sum(axis=1)
    paired = n_up == lo.sum(axis=1)
    for cnt in np.unique(n_up[paired]):
        rows = np.nonzero(paired & (n_up == cnt))[0]
        k_up = int(cnt)
        p_up = pz[rows][up[rows]].reshape(rows.size, k_up)
        p_lo = pz[rows][lo[rows]].reshape(rows.size, k_up)
        real = ~(up[rows] | lo[rows])
        ok = (np.sort(p_up, axis=1) == np.sort(np.conj(p_lo), axis=1)).all(axis=1)
        r_re = rz[rows][real].reshape(rows.size, n - 2 * k_up)
        ok &= (np.abs(r_re.imag) <= 1e-8 * np.abs(r_re)).all(axis=1) | (r_re.size == 0)
        paired[rows[~ok]] = False
    for m1 in np.unique(nd):
        # complex form: the loops not paired
        sel = np.nonzero((nd == m1) & ~paired)[0]
        k = int(m1)
        if sel.size:
            acl = np.zeros((sel.size, n + k, n + k), complex)
            idx = np.arange(n)
            acl[:, idx, idx] = pz[sel]
            scale = np.sqrt(np.abs(rz[sel]))
            g = np.where(scale > 0, scale, 1.0)
            h = np.where(scale > 0, rz[sel] / g, 0.0)
            _close(acl, g, h, d0[sel], n, k)
            _count(np.abs(np.linalg.eigvals(acl)), tol[sel], sel, n_uns, marg)
        for cnt in np.unique(n_up[(nd == m1) & paired]):
            sel = np.nonzero((nd == m1) & paired & (n_up == cnt))[0]
            ku = int(cnt)
            nr = n - 2 * ku
            pu = pz[sel][up[sel]].reshape(sel.size, ku)
            ru = rz[sel][up[sel]].reshape(sel.size, ku)
            real = ~(up[sel] | lo[sel])
            pr = pz[sel][real].reshape(sel.size, nr).real
            rr = rz[sel][real].reshape(sel.size, nr).real
            acl_r = np.zeros((sel.size, n + k, n + k))
            g = np.zeros((sel.size, n))
            h = np.zeros((sel.size, n))
            i0, i1 = 2 * np.arange(ku), 2 * np.arange(ku) + 1
            acl_r[:, i0, i0], acl_r[:, i1, i1] = pu.real, pu.real
            acl_r[:, i0, i1], acl_r[:, i1, i0] = -pu.imag, pu.imag
            su = np.sqrt(np.abs(ru))
            su = np.where(su > 0, su, 1.0)
            g[:, i0] = su
            h[:, i0], h[:, i1] = 2 * ru.real / su, -2 * ru.imag / su
            ir = 2 * ku + np.arange(nr)
            acl_r[:, ir, ir] = pr
            sr = np.sqrt(np.abs(rr))
            sr = np.where(sr > 0, sr, 1.0)
            g[:, ir], h[:, ir] = sr, rr / sr
            _close(acl_r, g, h, d0[sel].real, n, k)
            _count(np.abs(np.linalg.eigvals(acl_r)), tol[sel], sel, n_uns, marg)
    return n_uns, marg


def _close(acl: np.ndarray, g: np.ndarray, h: np.ndarray, d0: np.ndarray, n: int, k: int
           ) -> None:
    """Close the loop in place: ``x(k+1) = A x + g d_(m+1)``, ``d_1(k+1) = -(h x + D
    d_(m+1))``, ``d_(j+1)(k+1) = d_j(k)`` (``A`` already in ``acl[:, :n, :n]``)."""
    last = n + k - 1                                    # d_(m+1)
    acl[:, :n, last] = g
    acl[:, n, :n] = -h
    acl[:, n, last] += -d0
    for j in range(1, k):
        acl[:, n + j, n + j - 1] = 1.0


def _count(mag: np.ndarray, tol: np.ndarray, sel: np.ndarray, n_uns: np.ndarray,
           marg: np.ndarray) -> None:
    t = tol[:, None]
    n_uns[sel] = (mag > 1 + t).sum(axis=1)
    marg[sel] = (np.abs(mag - 1) <= t).sum(axis=1)
