"""Batch margins of many same-size loops: eigen-decomposition and a compiled crossing kernel,
and the batched closed-loop pole count; see :mod:`launcher_cli.physics.margins`.

Over 300 lines: one compiled kernel and its two numba helpers, kept with the entry point
that feeds them."""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from launcher_cli.physics.margins.classify import classify
from launcher_cli.physics.margins.common import LOW_SPAN, N_BASE_BATCH, T_BATCH, MarginsError
from launcher_cli.physics.margins.crossings import delay_margins, phase_360, pm_deg
from launcher_cli.physics.margins.stability import pade_ss


@njit(cache=True, nogil=True)
def _eval1(lam, res, d, tau, w):  # pragma: no cover - compiled
    """L(jw) and d log L / dw from the poles with Im >= 0 (conjugate pairs in real form)."""
    g_re, g_im = d, 0.0
    p_re, p_im = 0.0, 0.0                      # dG/ds
    w2 = w * w
    for k in range(lam.shape[0]):
        al, be = lam[k].real, lam[k].imag
        x, y = res[k].real, res[k].imag
        if be > 0.0:
            # (2x s - 2 Re(r conj(lam))) / (s^2 - 2 al s + |lam|^2) at s = jw
            n_re, n_im = -2.0 * (x * al + y * be), 2.0 * x * w
            q_re, q_im = al * al + be * be - w2, -2.0 * al * w
        elif be == 0.0:
            # x / (s - al) = x (-al - jw) / (al^2 + w^2)
            n_re, n_im = x, 0.0
            q_re, q_im = -al, w
        else:
            continue
        iq = 1.0 / (q_re * q_re + q_im * q_im)
        iq_re, iq_im = q_re * iq, -q_im * iq
        t_re = n_re * iq_re - n_im * iq_im
        t_im = n_re * iq_im + n_im * iq_re
        g_re += t_re
        g_im += t_im
        if be > 0.0:
            # d/ds: (2x - term (2s - 2 al)) / Q
            u_re = 2.0 * x - (t_re * (-2.0 * al) - t_im * (2.0 * w))
            u_im = -(t_re * (2.0 * w) + t_im * (-2.0 * al))
        else:
            # -term / (s - al)
            u_re, u_im = -t_re, -t_im
        p_re += u_re * iq_re - u_im * iq_im
        p_im += u_re * iq_im + u_im * iq_re
    g = complex(g_re, g_im)
    gp = complex(p_re, p_im)
    lv = g if tau == 0.0 else g * complex(math.cos(w * tau), -math.sin(w * tau))
    dlog = 1j * gp / g - 1j * tau
    return lv, dlog


@njit(cache=True, nogil=True)
def _fvals(lv, dlog, which):  # pragma: no cover - compiled
    """f and df/dw: which 0 -> log|L|, 1 -> Im L / |L| (sin arg L)."""
    m = abs(lv)
    if which == 0:
        return math.log(m) if m > 0 else -1e300, dlog.real
    return lv.imag / m, (lv.real / m) * dlog.imag


@njit(cache=True, nogil=True)
def _refine(lam, res, d, tau, a, b, fa, fb, which):  # pragma: no cover - compiled
    """Safeguarded Newton on a bracket [a, b] with fa fb < 0."""
    x = a - fa * (b - a) / (fb - fa)
    if not (x > a and x < b):
        x = 0.5 * (a + b)
    for _ in range(100):
        lv, dl = _eval1(lam, res, d, tau, x)
        f, fd = _fvals(lv, dl, which)
        if f == 0.0:
            return x
        if (f > 0) == (fa > 0):
            a, fa = x, f
        else:
            b, fb = x, f
        xn = x - f / fd if fd != 0.0 else 0.5 * (a + b)
        if not (xn > a and xn < b):
            xn = 0.5 * (a + b)
        if abs(xn - x) <= 1e-15 * abs(x) or b - a <= 4e-16 * b:
            return xn
        x = xn
    return x


@njit(cache=True, nogil=True)
def _batch_kernel(lam, res, d, tau, lo, hi, tb, nbase, maxc):  # pragma: no cover - compiled
    nl, n = lam.shape
    wg = np.full((nl, maxc), np.nan)
    lg = np.full((nl, maxc), np.nan + 0j)
    wp = np.full((nl, maxc), np.nan)
    lp = np.full((nl, maxc), np.nan + 0j)
    ng = np.zeros(nl, np.int64)
    npc = np.zeros(nl, np.int64)
    overflow = np.zeros(nl, np.bool_)
    stack_a = np.empty(64)
    stack_b = np.empty(64)
    for il in range(nl):
        lm, rs, dd, tt = lam[il], res[il], d[il], tau[il]
        # grid: log-spaced base plus points around lightly damped poles
        lg0, lg1 = math.log(lo[il]), math.log(hi[il])
        cnt = nbase
        for k in range(n):
            if lm[k].imag > 0 and -lm[k].real <= 0.5 * lm[k].imag:
                cnt += tb.shape[0]
        grid = np.empty(cnt)
        for i in range(nbase):
            grid[i] = math.exp(lg0 + (lg1 - lg0) * i / (nbase - 1))
        j = nbase
        for k in range(n):
            if lm[k].imag > 0 and -lm[k].real <= 0.5 * lm[k].imag:
                sig = max(abs(lm[k].real), 1e-12 * lm[k].imag)
                for t in tb:
                    x = lm[k].imag + t * sig
                    grid[j] = min(max(x, lo[il]), hi[il])
                    j += 1
        grid = np.unique(grid)
        m = grid.shape[0]
        lv = np.empty(m, np.complex128)
        dl = np.empty(m, np.complex128)
        for i in range(m):
            lv[i], dl[i] = _eval1(lm, rs, dd, tt, grid[i])
        # DC phase crossing
        l0 = dd + 0j
        sing = False
        for k in range(n):
            if abs(lm[k]) <= 1e-9 * max(1.0, abs(lm[k])):
                sing = True
            else:
                l0 += rs[k] / (-lm[k])
        if not sing and l0.real < 0:
            wp[il, 0] = 0.0
            lp[il, 0] = l0.real + 0j
            npc[il] = 1
        for which in range(2):
            for i in range(m - 1):
                stack_a[0], stack_b[0] = grid[i], grid[i + 1]
                top = 1
                fa_i, da_i = _fvals(lv[i], dl[i], which)
                fb_i, db_i = _fvals(lv[i + 1], dl[i + 1], which)
                first = True
                while top > 0:
                    top -= 1
                    a, b = stack_a[top], stack_b[top]
                    if first:
                        fa, da, fb, db = fa_i, da_i, fb_i, db_i
                        first = False
                    else:
                        la, dla = _eval1(lm, rs, dd, tt, a)
                        lb, dlb = _eval1(lm, rs, dd, tt, b)
                        fa, da = _fvals(la, dla, which)
                        fb, db = _fvals(lb, dlb, which)
                    if fb == 0.0:
                        continue                  # counted by the next interval as fa == 0
                    if (fa > 0) != (fb > 0) or fa == 0.0:
                        if fa == 0.0:
                            x = a
                        else:
                            x = _refine(lm, rs, dd, tt, a, b, fa, fb, which)
                        lx, _ = _eval1(lm, rs, dd, tt, x)
                        if which == 0:
                            if abs(abs(lx) - 1.0) < 1e-7:
                                if ng[il] < maxc:
                                    wg[il, ng[il]] = x
                                    lg[il, ng[il]] = lx
                                    ng[il] += 1
                                else:
                                    overflow[il] = True
                        else:
                            if lx.real < 0 and abs(lx.imag) <= 1e-7 * abs(lx):
                                if npc[il] < maxc:
                                    wp[il, npc[il]] = x
                                    lp[il, npc[il]] = lx
                                    npc[il] += 1
                                else:
                                    overflow[il] = True
                        continue
                    # same sign: do the end slopes point to a hidden pair of roots?
                    sgn = 1.0 if fa > 0 else -1.0
                    if sgn * da < 0 and sgn * db > 0 and top < 62 and b - a > 1e-10 * b:
                        xs = (fb - fa + da * a - db * b) / (da - db)
                        ys = fa + da * (xs - a)
                        if sgn * ys < 0:
                            mid = 0.5 * (a + b)
                            stack_a[top], stack_b[top] = mid, b
                            stack_a[top + 1], stack_b[top + 1] = a, mid
                            top += 2
    return wg, lg, ng, wp, lp, npc, overflow


def batch_margins(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                  delay: float | np.ndarray = 0.0,
                  omega: tuple[float, float] | np.ndarray | None = None,
                  *, modes: dict[str, float] | None = None,
                  rigid_crossover: float | None = None, band: float = 0.25,
                  max_crossings: int = 64, mode_omega: np.ndarray | None = None,
                  mode_peaks: bool = False, workers: int | None = None
                  ) -> dict[str, np.ndarray]:
    """Crossings and classified margins of many same-size SISO loops at once.

    Parameters
    ----------
    A, B, C, D : numpy.ndarray
        Stacks (n_loops, n, n), (n_loops, n, 1), (n_loops, 1, n), (n_loops, 1, 1).
    delay : float or numpy.ndarray
        Pure delay [s], scalar or per loop (n_loops,).
    omega : tuple[float, float] or numpy.ndarray, optional
        Search range [rad/s] for every loop, or one per loop (n_loops, 2); default per loop
        ``[min |pole| / 10, 10 max |pole|]`` as :func:`loop_margins`.
    modes, rigid_crossover, band
        Classification as for :func:`loop_margins`.
    max_crossings : int
        Padding width of the crossing arrays.
    workers : int, optional
        Threads sharing the loops (default: the machine's cores; 1: serial).  The
        eigen-decompositions and the compiled kernel release the GIL; the result does not
        depend on the number of threads.
    mode_omega : numpy.ndarray, optional
        Per-loop mode frequencies (n_loops, len(modes)) [rad/s] replacing the values of
        ``modes`` (dispersed loops whose modes sit at different frequencies).
    mode_peaks : bool
        Also return ``mode_peak_gain_db`` (n_loops, n_modes): max ``20 log10 |L|`` over each
        mode's band ``[w / (1 + band), w (1 + band)]`` (capped at 1.5 x the range's top, as
        :func:`loop_margins`) on 48 log-spaced points plus ``omega_d + t sigma`` around every
        lightly damped pole in the band (the resonance peak itself at ``t = 0``), then three
        zooms (41 points over +-1 %, each next 20 times narrower) around the best point; NaN
        where the band is empty.

    Returns
    -------
    dict[str, numpy.ndarray]
        ``n_gain``, ``n_phase`` (n_loops,) counts; NaN-padded (n_loops, max_crossings):
        ``wc`` [rad/s], ``pm`` [deg], ``dm`` [s], ``gain_phase_deg`` of the gain crossings,
        ``w180`` [rad/s], ``gm`` [dB] (= -20 log10 |L|), ``phase_gain_db`` of the phase
        crossings, ``gain_source`` / ``phase_source`` (-1 rigid, -2 drift, k >= 0 the k-th
        entry of ``modes``); per loop the classified ``aero_gain_margin``,
        ``rigid_gain_margin`` [dB], ``phase_margin`` [deg], ``delay_margin`` [s] (every
        gain crossing), ``rigid_delay_margin`` [s] (rigid-band and drift crossings),
        ``crossover_omega`` [rad/s].  Crossings are sorted by frequency.

    Notes
    -----
    One batched eigen-decomposition, residues ``(C V)_k (V^-1 B)_k``, and a compiled kernel
    that scans a log grid with points added around every lightly damped pole, subdivides
    intervals whose end slopes hint at a hidden pair of roots and refines every crossing by
    safeguarded Newton with the analytic derivative.  No stability verdict (use
    :func:`loop_margins` per loop).
    """
    a = np.asarray(A, dtype=float)
    b = np.asarray(B, dtype=float)
    c = np.asarray(C, dtype=float)
    d = np.asarray(D, dtype=float).reshape(a.shape[0])
    nl = a.shape[0]
    tau = np.broadcast_to(np.asarray(delay, dtype=float), (nl,)).copy()
    om = None if omega is None else np.broadcast_to(
        np.asarray(omega, dtype=float), (nl, 2))

    def core(k: slice) -> tuple[np.ndarray, ...]:
        """Eigen-decomposition and compiled scan of the loops ``k`` (both release the GIL)."""
        lam, vec = np.linalg.eig(a[k])
        lam = lam.astype(complex)
        vec = vec.astype(complex)
        wb = np.linalg.solve(vec, b[k].astype(complex))[..., 0]
        cv = (c[k].astype(complex) @ vec)[:, 0, :]
        res = cv * wb
        if om is not None:
            lo, hi = om[k, 0].copy(), om[k, 1].copy()
        else:
            mag = np.abs(lam)
            big = np.maximum(mag.max(axis=1, initial=0.0), 1.0)
            nz = mag > 1e-9 * big[:, None]
            lo = np.where(nz, mag, np.inf).min(axis=1) / LOW_SPAN
            hi = np.where(nz, mag, 0.0).max(axis=1) * 10
            none = ~nz.any(axis=1)
            lo[none], hi[none] = 1e-3, 1e3
        return (*_batch_kernel(lam, res, d[k], tau[k], lo, hi, T_BATCH, N_BASE_BATCH,
                               max_crossings), lam, res, hi)

    n_workers = max(1, min(int(workers or os.cpu_count() or 1), nl // 64 or 1))
    if n_workers == 1:
        parts = [core(slice(0, nl))]
    else:
        edges = np.linspace(0, nl, n_workers + 1).astype(int)
        with ThreadPoolExecutor(n_workers) as pool:
            parts = list(pool.map(core, [slice(int(i), int(j)) for i, j in
                                         zip(edges[:-1], edges[1:], strict=True)]))
    wg, lg, ng, wp, lp, npc, over, lam, res, hi = (np.concatenate([p[i] for p in parts])
                                                   for i in range(10))
    if over.any():
        raise MarginsError(f"more than {max_crossings} crossings in loop(s) "
                           f"{np.nonzero(over)[0][:5].tolist()}: raise max_crossings")
    width = max(int(ng.max(initial=0)), int(npc.max(initial=0)), 1)
    wg, lg, wp, lp = wg[:, :width], lg[:, :width], wp[:, :width], lp[:, :width]
    og = np.argsort(np.where(np.isfinite(wg), wg, np.inf), axis=1)
    op = np.argsort(np.where(np.isfinite(wp), wp, np.inf), axis=1)
    wg, lg = np.take_along_axis(wg, og, 1), np.take_along_axis(lg, og, 1)
    wp, lp = np.take_along_axis(wp, op, 1), np.take_along_axis(lp, op, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ph_g = phase_360(lg)
        pm = pm_deg(ph_g)
        dm = delay_margins(pm, wg)
        gdb_p = 20 * np.log10(np.abs(lp))
        gdb_g = 20 * np.log10(np.abs(lg))
        if mode_omega is not None:
            mode_w = np.asarray(mode_omega, dtype=float).reshape(nl, 1, -1)
        else:
            mode_w = np.array(list((modes or {}).values()), dtype=float)
        cls = classify(wg, pm, dm, wp, gdb_p, mode_w, rigid_crossover, band)
    out = {"n_gain": ng, "n_phase": npc, "wc": wg, "pm": pm, "dm": dm,
           "gain_phase_deg": ph_g, "gain_gain_db": gdb_g, "w180": wp, "gm": -gdb_p,
           "phase_gain_db": gdb_p, "phase_phase_deg": phase_360(lp), **cls}
    if mode_peaks:
        mw = np.broadcast_to(mode_w.reshape(nl if mode_w.ndim == 3 else 1, -1),
                             (nl, mode_w.shape[-1] if mode_w.size else 0))
        out["mode_peak_gain_db"] = _batch_mode_peaks(lam, res, d, mw, band, 1.5 * hi)
    return out


def _batch_mode_peaks(lam: np.ndarray, res: np.ndarray, d: np.ndarray, mode_w: np.ndarray,
                      band: float, top: np.ndarray) -> np.ndarray:
    """Peak ``20 log10 |L|`` in every mode's band from the modal sum (n_loops, n_modes)."""
    nl, nm = mode_w.shape
    out = np.full((nl, nm), np.nan)
    if nm == 0:
        return out
    frac = np.geomspace(1.0 / (1.0 + band), 1.0 + band, 48)
    base = (mode_w[:, :, None] * frac).reshape(nl, -1)              # (nl, nm * 64)
    wd, sig = np.abs(lam.imag), np.abs(lam.real)
    light = (wd > 0) & (sig <= 0.5 * wd)
    adapt = np.where(light[..., None], wd[..., None] + T_BATCH * np.maximum(
        sig, 1e-12 * wd)[..., None], np.nan).reshape(nl, -1)        # (nl, n * 13)
    w = np.concatenate([base, adapt], axis=1)

    def mag_db(x: np.ndarray) -> np.ndarray:
        val = d[:, None] + (res[:, None, :] / (1j * np.nan_to_num(x)[..., None]
                                                - lam[:, None, :])).sum(axis=2)
        return np.asarray(20 * np.log10(np.abs(val)))

    rows = np.arange(nl)
    zoom = np.linspace(-1.0, 1.0, 41)
    with np.errstate(invalid="ignore", divide="ignore"):
        mag = mag_db(w)
        for j in range(nm):
            lo, hi = mode_w[:, j] / (1 + band), np.minimum(mode_w[:, j] * (1 + band), top)
            inb = np.isfinite(w) & (w >= lo[:, None]) & (w <= hi[:, None])
            sel = np.where(inb, mag, -np.inf)
            k = np.argmax(sel, axis=1)
            pk, wk = sel[rows, k], w[rows, k]
            # zoom in three times around the best point (1 %, then 1/20 of the step)
            half = 0.01 * wk
            for _ in range(3):
                x = wk[:, None] + half[:, None] * zoom
                x = np.where((x >= lo[:, None]) & (x <= hi[:, None]), x, np.nan)
                m = np.where(np.isfinite(x), mag_db(x), -np.inf)
                kk = np.argmax(m, axis=1)
                better = m[rows, kk] > pk
                pk = np.where(better, m[rows, kk], pk)
                wk = np.where(better, x[rows, kk], wk)
                half = half / 20.0
            out[:, j] = np.where((hi > lo) & np.isfinite(pk), pk, np.nan)
    return out


def batch_unstable(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
                   delay: float | np.ndarray, order: int) -> np.ndarray:
    """Unstable closed-loop poles (``Re > 1e-9 max(1, |lambda|)``) of many same-size loops,
    the delay by its [order/order] Pade approximant in series (as :func:`loop_margins`,
    but at one given order: the caller chooses it for its band; see ``pade_order``)."""
    a = np.asarray(A, dtype=float)
    nl, n = a.shape[0], a.shape[1]
    tau = np.broadcast_to(np.asarray(delay, dtype=float), (nl,))
    b, c = np.asarray(B, dtype=float), np.asarray(C, dtype=float)
    d0 = np.asarray(D, dtype=float).reshape(nl)
    m = max(int(order), 0)
    # the Pade blocks of each distinct delay (a unit gain with stable dummy states if 0)
    ap_, bp_, cp_, dp_ = (np.zeros((nl, m, m)), np.zeros((nl, m, 1)), np.zeros((nl, 1, m)),
                          np.ones(nl))
    for t in np.unique(tau):
        sel = tau == t
        if m and t > 0:
            pa, pb, pc, pd = pade_ss(float(t), m)
            ap_[sel], bp_[sel], cp_[sel], dp_[sel] = pa, pb, pc, pd[0, 0]
        else:
            ap_[sel] = -np.eye(m)
    # u -> loop -> Pade: A = [[A, 0], [Bp C, Ap]], B = [B; Bp D], C = [Dp C, Cp], D = Dp D
    big = np.zeros((nl, n + m, n + m))
    big[:, :n, :n] = a
    big[:, n:, :n] = bp_ @ c
    big[:, n:, n:] = ap_
    bb = np.concatenate([b, bp_ * d0[:, None, None]], axis=1)
    cc = np.concatenate([dp_[:, None, None] * c, cp_], axis=2)
    dd = dp_ * d0
    if np.any(1.0 + dd == 0):
        raise MarginsError("1 + D = 0: the closed loop is not proper")
    acl = big - bb @ cc / (1.0 + dd)[:, None, None]
    lam = np.linalg.eigvals(acl)
    tol = 1e-9 * np.maximum(1.0, np.abs(lam).max(axis=1))
    return (lam.real > tol[:, None]).sum(axis=1)
