"""Batch margins of many same-size loops: eigen-decomposition and a compiled crossing kernel,
and the batched closed-loop pole count; see :mod:`launcher_cli.physics.margins`.

Over 300 lines: one compiled kernel and its two numba helpers, kept with the entry point
that feeds them."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from launcher_cli.physics.margins.classify import classify
from launcher_cli.physics.margins.common import (
    LOW_SPAN,
    N_BASE_BATCH,
    T_BATCH,
    MarginsError,
    threaded,
)
from launcher_cli.physics.margins.crossings import padded_crossings, phase_360
from launcher_cli.physics.margins.scan import eval_continuous, scan_crossings
from launcher_cli.physics.margins.stability import pade_ss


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
            lv[i], dl[i] = eval_continuous(lm, rs, dd, tt, grid[i])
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
        ng[il], npc[il], ov, _ = scan_crossings(0, lm, rs, complex(dd), tt, 0, grid, lv, dl,
                                                 wg[il], lg[il], ng[il], wp[il], lp[il],
                                                 npc[il], maxc, stack_a, stack_b)
        overflow[il] |= ov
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

    wg, lg, ng, wp, lp, npc, over, lam, res, hi = threaded(core, nl, workers, 64)
    if over.any():
        raise MarginsError(f"more than {max_crossings} crossings in loop(s) "
                           f"{np.nonzero(over)[0][:5].tolist()}: raise max_crossings")
    x = padded_crossings(wg, lg, ng, wp, lp, npc)
    wg, lp, pm, dm, wp, gdb_p = x["wc"], x["phase_lv"], x["pm"], x["dm"], x["w180"], x[
        "phase_gain_db"]
    with np.errstate(invalid="ignore", divide="ignore"):
        if mode_omega is not None:
            mode_w = np.asarray(mode_omega, dtype=float).reshape(nl, 1, -1)
        else:
            mode_w = np.array(list((modes or {}).values()), dtype=float)
        cls = classify(wg, pm, dm, wp, gdb_p, mode_w, rigid_crossover, band)
    out = {"n_gain": ng, "n_phase": npc, "wc": wg, "pm": pm, "dm": dm,
           "gain_phase_deg": x["gain_phase_deg"], "gain_gain_db": x["gain_gain_db"],
           "w180": wp, "gm": -gdb_p, "phase_gain_db": gdb_p, "phase_phase_deg": phase_360(lp),
           **cls}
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
